//! Test support for the crates' behaviour tests (`crates/*/tests/`): the committed
//! default models under `assets/`, each loaded once per test binary.

use bodyshape_body::BodyModel;
use bodyshape_scape::ScapeModel;
use std::path::PathBuf;
use std::sync::OnceLock;

/// The workspace's `assets/` folder.
pub fn assets() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets")
}

/// The committed default body model.
pub fn model() -> &'static BodyModel {
    static MODEL: OnceLock<BodyModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        BodyModel::load(&bodyshape_body::source_tree_model_path()).expect("assets/makehuman-body.bsb.gz loads")
    })
}

/// The committed default SCAPE model over [`model`].
pub fn scape() -> &'static ScapeModel {
    static MODEL: OnceLock<ScapeModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        ScapeModel::load(&assets().join("scape.bsm.gz"), model().clone()).expect("assets/scape.bsm.gz loads")
    })
}
