//! Reshaping a person in a photo (Zhou et al. 2010): fit the body (as `estimate`
//! fits one view; [`photo::reshape_photo`] is the whole call), change its semantic attributes, and warp the photo so the
//! person's outline follows the changed body while the background stays put.
//!
//! Data flows: [`edit`] (fitted β → edited β through the semantic map, solved so the
//! standard-pose body measures the asked change) → [`placement`] (the edited body in
//! the photo's fitted pose, camera and ground contact) → [`warp`] (a backward
//! displacement field on a grid from the projected bodies, zero on the background,
//! fold-free; bilinear resampling).

pub mod edit;
pub mod eval;
pub mod photo;
pub mod placement;
pub mod warp;

pub use edit::{Change, Edit, EditError, Measured, edit_shape};
pub use photo::{PhotoReshape, ReshapeOptions, Reshaped, reshape_fitted, reshape_photo};
pub use placement::body_in_photo;
pub use warp::{Field, WarpError, WarpOptions, displacement_field};
