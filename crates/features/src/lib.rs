//! Image features of body silhouettes (Sigal, Balan & Black 2007; Guan et al. 2009),
//! each a documented function of the images:
//!
//! - [`contour`]: the outer contour of the single body blob (imageproc), resampled
//!   by arc length from the topmost point;
//! - [`descriptors`]: scale-aware descriptors — contour points in normalised camera
//!   coordinates (calibrated cameras: absolute size carries height, so it is kept) and
//!   a coarse signed distance transform of the mask;
//! - [`rectify`]: the contour seen again by a canonical camera through the body's
//!   vertical plane at its ground point, so features do not depend on the camera's
//!   distance, height, tilt or lens, nor on where the person stood;
//! - [`shape_context`]: log-polar shape contexts of contour points, vector-quantised
//!   against a k-means codebook into one histogram per view (translation and scale
//!   invariant, as Sigal et al. use them).

pub mod contour;
pub mod descriptors;
pub mod extract;
pub mod rectify;
pub mod shape_context;
