//! The feature vector of a set of calibrated views, as the regressors consume it.

use crate::contour::{MaskError, outer_contour};
use crate::descriptors::{contour_descriptor, distance_descriptor};
use crate::rectify::{Ground, canonical_camera, ground_point, rectify};
use bodyshape_camera::Camera;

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
        let canonical = canonical_camera(&ground);
        let rectified = traced_as_canonical(
            &rectify(&contour, camera, &ground)?,
            &rectify(&moved_along_normals(&contour, 0.5), camera, &ground)?,
        );
        values.extend(contour_descriptor(&rectified, &canonical));
        values.extend(distance_descriptor(&rectified, &canonical));
        grounds.push(ground);
    }
    Ok(MaskFeatures { values, ground: grounds })
}

/// The traced contour runs through the centres of the outermost body pixels, ½ px
/// inside the outline, and the regressors learned it so from the canonical camera's
/// pixels (the training rig's). A picture whose pixels are larger or smaller at the
/// body puts it farther in or less far: each rectified contour point `traced` (px,
/// canonical) is set ½ canonical px in from the rectified outline point `outline`
/// (the same point moved ½ of its own px out, then rectified), along the line
/// between them, so the features read the outline as the canonical camera would
/// have traced it, whatever the picture's resolution. Where the camera is the
/// canonical one the points stay where they are.
fn traced_as_canonical(traced: &[(f64, f64)], outline: &[(f64, f64)]) -> Vec<(f64, f64)> {
    traced
        .iter()
        .zip(outline)
        .map(|(&(tu, tv), &(ou, ov))| {
            let (du, dv) = (tu - ou, tv - ov);
            let len = (du * du + dv * dv).sqrt();
            if len <= 1e-9 { (tu, tv) } else { (ou + 0.5 * du / len, ov + 0.5 * dv / len) }
        })
        .collect()
}

/// The closed polyline `points` (px) with every point moved by `distance` (px; > 0:
/// outward) along its outward unit normal, the normal of the chord between the
/// points `NORMAL_SPAN` before and after it (a traced contour's own steps turn by
/// 45° at a time). Outward is decided by the polyline's orientation (its signed
/// area), so it holds for either tracing direction.
pub fn moved_along_normals(points: &[(f64, f64)], distance: f64) -> Vec<(f64, f64)> {
    /// Points on either side of a point whose chord gives its normal.
    const NORMAL_SPAN: usize = 2;
    let n = points.len();
    if n < 3 {
        return points.to_vec();
    }
    // Shoelace: > 0 when the points run clockwise on the screen (image v down);
    // then the outside lies to the left of the direction of travel.
    let area2: f64 = (0..n)
        .map(|i| {
            let (a, b) = (points[i], points[(i + 1) % n]);
            a.0 * b.1 - b.0 * a.1
        })
        .sum();
    let orientation = if area2 >= 0.0 { 1.0 } else { -1.0 };
    (0..n)
        .map(|i| {
            let (a, b) = (points[(i + n - NORMAL_SPAN % n) % n], points[(i + NORMAL_SPAN) % n]);
            let (tu, tv) = (b.0 - a.0, b.1 - a.1);
            let len = (tu * tu + tv * tv).sqrt();
            if len <= 1e-12 {
                return points[i];
            }
            // The tangent turned a quarter to the outside.
            let (nu, nv) = (tv / len * orientation, -tu / len * orientation);
            (points[i].0 + distance * nu, points[i].1 + distance * nv)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Area (px²) of a closed polyline, by the shoelace formula.
    fn area(points: &[(f64, f64)]) -> f64 {
        let n = points.len();
        (0..n).map(|i| points[i].0 * points[(i + 1) % n].1 - points[(i + 1) % n].0 * points[i].1).sum::<f64>().abs()
            / 2.0
    }

    #[test]
    fn a_square_moved_out_along_its_normals_grows_by_that_margin_either_way_round() {
        // A 40 px square traced clockwise on the screen, one point a pixel.
        let mut square: Vec<(f64, f64)> = Vec::new();
        for k in 0..40 {
            square.push((10.0 + k as f64, 10.0));
        }
        for k in 0..40 {
            square.push((50.0, 10.0 + k as f64));
        }
        for k in 0..40 {
            square.push((50.0 - k as f64, 50.0));
        }
        for k in 0..40 {
            square.push((10.0, 50.0 - k as f64));
        }
        for traced in [square.clone(), square.iter().rev().copied().collect()] {
            let out = moved_along_normals(&traced, 0.5);
            // The top side's middle point moves straight out (up) by ½ px.
            let top = traced.iter().position(|&p| p == (30.0, 10.0)).expect("on the square");
            assert!((out[top].1 - 9.5).abs() < 1e-9 && (out[top].0 - 30.0).abs() < 1e-9, "{:?}", out[top]);
            // The whole: about 41 × 41 (the corners cut).
            let grown = area(&out);
            assert!(grown > 1670.0 && grown < 1681.0, "{grown}");
            let back = moved_along_normals(&out, -0.5);
            assert!((area(&back) - 1600.0).abs() < 2.0, "{}", area(&back));
        }
    }
}
