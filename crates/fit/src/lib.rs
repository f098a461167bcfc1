//! Refinement (Balan et al. 2007; Guan et al. 2009): from the regressor's answer,
//! optimise SCAPE shape β and the body's placement until its silhouettes agree with
//! calibrated masks.
//!
//! Data flows: [`linear_body`] (the posed body as an exact linear function of β,
//! placed by a translation and a turn) + [`image_terms`] (signed distance fields and
//! outlines of the masks) → [`refine`] (two-way silhouette energy with the PCA prior,
//! Gauss–Newton / Levenberg–Marquardt alternating with rim correspondences).

pub mod image_terms;
pub mod linear_body;
pub mod refine;

pub use linear_body::LinearBody;
pub use refine::{Fit, FitError, Images, Problem, RefineOptions, Terms, View, refine};
