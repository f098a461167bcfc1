//! SCAPE (Anguelov et al. 2005) as the lecture notes give it (Eqs. 3.6–3.16):
//! per-triangle deformations `A_t = R_p[t] · S_t(β) · Q_t(θ)` — rigid part rotation,
//! body shape (PCA), pose-dependent non-rigid deformation (linear in the adjacent
//! joints' rotations) — and meshes rebuilt from them by one sparse least-squares solve.
//!
//! Data flow: [`train`] (examples → [`ScapeModel`]) → [`ScapeModel::body`] (β, θ →
//! placed mesh) ; [`eval`] measures it on held-out data.

pub mod eval;
pub mod gradients;
pub mod model;
pub mod parts;
pub mod pose_space;
pub mod rebuild;
pub mod semantic;
pub mod shape_space;
pub mod sparse;
pub mod train;

pub use model::{PoseFactors, ScapeError, ScapeModel};
