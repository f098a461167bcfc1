//! Inputs the fuzzers once crashed on (fuzz/regressions/<target>/) run through the
//! same library calls as their fuzz target: each must now be answered, not panic.

mod common;

use std::path::Path;

fn inputs(target: &str) -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/regressions").join(target);
    let Ok(entries) = std::fs::read_dir(&dir) else { return Vec::new() };
    entries.flatten().filter_map(|e| std::fs::read(e.path()).ok()).collect()
}

#[test]
fn past_fuzz_crashes_are_refused_cleanly() {
    let mut seen = 0;
    for data in inputs("ply_mesh") {
        seen += 1;
        let _ = bodyshape_geometry::ply::parse_bytes(&data);
        let _ = bodyshape_geometry::ply::parse_mesh(&data);
    }
    for data in inputs("obj_mesh") {
        seen += 1;
        let _ = bodyshape_geometry::obj::parse_bytes(&data);
        let _ = bodyshape_geometry::obj::parse_cloud(&data);
    }
    for data in inputs("camera_json") {
        seen += 1;
        let _ = bodyshape_synth::Rig::from_json_str(&String::from_utf8_lossy(&data));
    }
    for data in inputs("image_mask") {
        seen += 1;
        let _ = bodyshape_segment::image_input::mask_from_bytes(&data, 64, 96);
    }
    // model_files: the first byte picks the reader, the rest is the decompressed file.
    for data in inputs("model_files") {
        seen += 1;
        let Some((&which, rest)) = data.split_first() else { continue };
        let file = bodyshape_geometry::binio::gzip(rest);
        let started = std::time::Instant::now();
        match which % 3 {
            0 => drop(bodyshape_body::BodyModel::from_bytes(&file)),
            1 => drop(bodyshape_scape::ScapeModel::read_file(&file, common::model())),
            _ => drop(bodyshape_learn::regressor::Regressor::from_bytes(&file)),
        }
        assert!(started.elapsed().as_secs_f64() < 1.0, "a model file took over 1 s to read");
    }
    assert!(seen >= 2, "the committed regression inputs are missing");
}
