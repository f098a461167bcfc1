//! Embeds the committed default body model so the binary runs from any folder.
//! Before the first `bodyshape assets build` there is no model: the binary then
//! says so instead of failing to compile.

fn main() {
    let model = std::path::Path::new("assets/makehuman-body.bsb.gz");
    println!("cargo::rerun-if-changed=assets/makehuman-body.bsb.gz");
    println!("cargo::rustc-check-cfg=cfg(embedded_body_model)");
    if model.exists() {
        println!("cargo::rustc-cfg=embedded_body_model");
    }
    println!("cargo::rerun-if-changed=assets/regressor.bsr.gz");
    println!("cargo::rustc-check-cfg=cfg(embedded_regressor)");
    if std::path::Path::new("assets/regressor.bsr.gz").exists() {
        println!("cargo::rustc-cfg=embedded_regressor");
    }
    println!("cargo::rerun-if-changed=assets/scape.bsm.gz");
    println!("cargo::rustc-check-cfg=cfg(embedded_scape_model)");
    if std::path::Path::new("assets/scape.bsm.gz").exists() {
        println!("cargo::rustc-cfg=embedded_scape_model");
    }
}
