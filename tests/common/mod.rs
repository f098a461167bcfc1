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
