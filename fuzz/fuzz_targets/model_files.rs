//! The model files (body, SCAPE, regressor). The input is the *decompressed* file
//! (gzip is applied here, so the fuzzer explores the format, not deflate), with its
//! first byte choosing the reader; raw bytes also go to the body reader as they are.
#![no_main]
use bodyshape_fuzz as _;
use libfuzzer_sys::fuzz_target;
use std::io::Write;
use std::sync::OnceLock;

fn body() -> &'static bodyshape_body::BodyModel {
    static BODY: OnceLock<bodyshape_body::BodyModel> = OnceLock::new();
    BODY.get_or_init(|| {
        bodyshape_body::BodyModel::load(&bodyshape_body::source_tree_model_path()).expect("assets/ body model")
    })
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    let _ = e.write_all(bytes);
    e.finish().unwrap_or_default()
}

// The body model loads before fuzzing starts: under the sanitizer it takes about a
// second, which libFuzzer would otherwise charge to the first input as a hang.
fuzz_target!(init: { body(); }, |data: &[u8]| {
    let Some((&which, rest)) = data.split_first() else { return };
    let file = gzip(rest);
    match which % 3 {
        0 => {
            let _ = bodyshape_body::BodyModel::from_bytes(&file);
        }
        1 => {
            // The reader and its checks; building the solvers from a checked file is
            // numeric work (about 0.2 s), not parsing.
            let _ = bodyshape_scape::ScapeModel::read_file(&file, body());
        }
        _ => {
            let _ = bodyshape_learn::regressor::Regressor::from_bytes(&file);
        }
    }
    let _ = bodyshape_body::BodyModel::from_bytes(data);
});
