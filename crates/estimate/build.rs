//! Embeds the committed default models (`assets/` at the workspace root) so the
//! library, and every binary built on it, runs from any folder. A checkout without
//! them still compiles: loading the default then says which asset is missing.

fn main() {
    for (file, cfg) in [
        ("makehuman-body.bsb.gz", "embedded_body_model"),
        ("scape.bsm.gz", "embedded_scape_model"),
        ("regressor.bsr.gz", "embedded_regressor"),
    ] {
        let path = format!("../../assets/{file}");
        println!("cargo::rerun-if-changed={path}");
        println!("cargo::rustc-check-cfg=cfg({cfg})");
        if std::path::Path::new(&path).exists() {
            println!("cargo::rustc-cfg={cfg}");
        }
    }
}
