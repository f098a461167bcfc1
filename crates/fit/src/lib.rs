//! Refinement (Balan et al. 2007; Guan et al. 2009): from the regressor's answer,
//! optimise SCAPE shape β, the pose and the body's placement until its silhouettes,
//! and in photos its edges and shading, agree with the calibrated pictures.
//!
//! Data flows: [`linear_body`] (the posed body as an exact linear function of β,
//! placed by a translation and a turn) + [`image_terms`] (signed distance fields and
//! outlines of the masks) + [`photo_terms`] (Canny edge distances, intensities, the
//! light fitted from the model's normals) → [`refine`](mod@refine) (two-way silhouette, edge and
//! shading energy with the priors; Gauss–Newton / Levenberg–Marquardt alternating
//! with correspondences, phases coarse to fine).

mod correspondences;
mod descent;
pub mod energy;
pub mod hand_overlap;
pub mod image_terms;
mod jacobians;
pub mod layout;
pub mod linear_body;
pub mod options;
pub mod photo_terms;
pub mod proposals;
pub mod refine;
pub mod schedule;
#[cfg(test)]
mod tests_refine;
pub mod view;

pub use energy::{Fit, Problem, Terms, iou, outline_moved, reflected_start};
pub use layout::{Layout, Parameter};
pub use linear_body::LinearBody;
pub use options::RefineOptions;
pub use refine::{refine, refine_best};
pub use view::{FitError, Images, View};
