//! The feature vector of a set of calibrated views, as the regressors consume it.

use crate::contour::{MaskError, outer_contour};
use crate::descriptors::{contour_descriptor, distance_descriptor};
use bodyshape_synth::Camera;

/// Features of masks seen by calibrated cameras, concatenated view by view: the
/// [`contour_descriptor`] then the [`distance_descriptor`] of the body's outer
/// contour in each (holes inside the body and other blobs do not count).
pub fn mask_features(views: &[(&Camera, &[u8])]) -> Result<Vec<f32>, MaskError> {
    let mut f = Vec::new();
    for (camera, mask) in views {
        let contour = outer_contour(mask, camera.width, camera.height)?;
        f.extend(contour_descriptor(&contour, camera));
        f.extend(distance_descriptor(&contour, camera));
    }
    Ok(f)
}
