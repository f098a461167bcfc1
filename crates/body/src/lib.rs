//! The body model: MakeHuman's CC0 body with its macro phenotype model, a skeleton,
//! and rigid / linear blend / dual quaternion skinning.
//!
//! Data flow: [`import::import_wheel`] (anny wheel → [`BodyModel`], done once by
//! `bodyshape assets build`) → [`BodyModel::rest_vertices`] (phenotype → rest mesh) →
//! [`BodyModel::joints`] (mesh → joints, regressed) → [`Skeleton::skinning_transforms`]
//! (pose → `M_j = F_j A_j⁻¹`) → [`skinning::skin`] (→ posed mesh).

pub mod import;
pub mod landmarks;
pub mod model;
pub mod phenotype;
pub mod pose;
pub mod skeleton;
pub mod skinning;

pub use model::{Body, BodyModel, ModelError};
pub use phenotype::Phenotype;
pub use pose::Pose;
pub use skeleton::Skeleton;
pub use skinning::{SkinWeights, Skinning};

/// File name of the default body model under `assets/`.
pub const DEFAULT_MODEL_FILE: &str = "makehuman-body.bsb.gz";

/// Path of the committed default body model in the source tree (for tests and tools
/// that run from the checkout; the CLI embeds the file instead).
pub fn source_tree_model_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets").join(DEFAULT_MODEL_FILE)
}
