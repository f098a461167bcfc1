//! Shared helpers of the end-to-end tests.
#![allow(dead_code)]

use bodyshape_body::BodyModel;
use std::sync::OnceLock;

/// The committed default body model (loaded once per test binary).
pub fn model() -> &'static BodyModel {
    static MODEL: OnceLock<BodyModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        BodyModel::load(&bodyshape_body::source_tree_model_path()).expect("assets/makehuman-body.bsb.gz loads")
    })
}

/// The committed default SCAPE model (loaded once per test binary).
pub fn scape() -> &'static bodyshape_scape::ScapeModel {
    static MODEL: OnceLock<bodyshape_scape::ScapeModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scape.bsm.gz");
        bodyshape_scape::ScapeModel::load(&path, model().clone()).expect("assets/scape.bsm.gz loads")
    })
}
