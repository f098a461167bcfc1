//! The feature vector of a set of calibrated views, as the regressors consume it.

use crate::contour::MaskError;
use crate::descriptors::{contour_descriptor, distance_descriptor};
use bodyshape_synth::Camera;

/// Features of masks seen by calibrated cameras, concatenated view by view: the
/// [`contour_descriptor`] then the [`distance_descriptor`] of each.
pub fn mask_features(views: &[(&Camera, &[u8])]) -> Result<Vec<f32>, MaskError> {
    let mut f = Vec::new();
    for (camera, mask) in views {
        f.extend(contour_descriptor(mask, camera)?);
        f.extend(distance_descriptor(mask, camera)?);
    }
    Ok(f)
}
