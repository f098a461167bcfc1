//! The feature vector of a set of calibrated views, as the regressors consume it.

use crate::contour::{MaskError, outer_contour};
use crate::descriptors::{contour_descriptor, distance_descriptor};
use crate::rectify::{Ground, canonical_camera, ground_point, rectify};
use bodyshape_synth::Camera;

/// The features of a set of views and where the body stands in each.
#[derive(Clone, Debug)]
pub struct MaskFeatures {
    /// Concatenated view by view.
    pub values: Vec<f32>,
    /// Ground point per view ([`crate::rectify`]).
    pub ground: Vec<Ground>,
}

/// Features of masks seen by calibrated cameras, concatenated view by view: the
/// [`contour_descriptor`] then the [`distance_descriptor`] of the body's outer
/// contour in each (holes inside the body and other blobs do not count), both of the
/// contour rectified to the view's canonical camera ([`crate::rectify`]).
pub fn mask_features(views: &[(&Camera, &[u8])]) -> Result<MaskFeatures, MaskError> {
    let (mut values, mut grounds) = (Vec::new(), Vec::new());
    for (camera, mask) in views {
        let contour = outer_contour(mask, camera.width, camera.height)?;
        let ground = ground_point(&contour, camera)?;
        let rectified = rectify(&contour, camera, &ground)?;
        let canonical = canonical_camera(&ground);
        values.extend(contour_descriptor(&rectified, &canonical));
        values.extend(distance_descriptor(&rectified, &canonical));
        grounds.push(ground);
    }
    Ok(MaskFeatures { values, ground: grounds })
}
