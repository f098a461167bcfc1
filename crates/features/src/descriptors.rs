//! Scale-aware silhouette descriptors for calibrated cameras.
//!
//! With a calibrated camera the silhouette's absolute size and position carry the
//! body's height (the feet stand on y = 0, the camera's pose is known), so these
//! descriptors do not normalise scale or position away.

use crate::contour::{MaskError, outer_contour, resample};
use bodyshape_synth::Camera;
use imageproc::distance_transform::euclidean_squared_distance_transform;

/// Contour points resampled by [`contour_descriptor`].
pub const CONTOUR_POINTS: usize = 64;

/// `[2 × CONTOUR_POINTS]` normalised camera coordinates `((u − cx)/fx, (v − cy)/fy)`
/// of the outer contour resampled by arc length from its topmost point.
pub fn contour_descriptor(mask: &[u8], camera: &Camera) -> Result<Vec<f32>, MaskError> {
    let c = outer_contour(mask, camera.width, camera.height)?;
    Ok(resample(&c, CONTOUR_POINTS)
        .into_iter()
        .flat_map(|(u, v)| [((u - camera.cx) / camera.fx) as f32, ((v - camera.cy) / camera.fy) as f32])
        .collect())
}

/// Grid of [`distance_descriptor`]: columns × rows.
pub const DISTANCE_GRID: (usize, usize) = (12, 20);

/// Signed distance transform of the mask (px, positive inside), sampled at the
/// centres of a [`DISTANCE_GRID`] over the whole image and divided by the focal
/// length (so it reads as a distance at unit depth).
pub fn distance_descriptor(mask: &[u8], camera: &Camera) -> Result<Vec<f32>, MaskError> {
    let (w, h) = (camera.width, camera.height);
    if mask.len() != (w as usize) * (h as usize) {
        return Err(MaskError::Size { got: mask.len(), width: w, height: h });
    }
    let inside: Vec<u8> = mask.iter().map(|&m| if m > 127 { 255 } else { 0 }).collect();
    if inside.iter().all(|&m| m == 0) {
        return Err(MaskError::Empty);
    }
    let outside: Vec<u8> = inside.iter().map(|&m| 255 - m).collect();
    let img_in = image::GrayImage::from_raw(w, h, inside).ok_or(MaskError::Empty)?;
    let img_out = image::GrayImage::from_raw(w, h, outside).ok_or(MaskError::Empty)?;
    // Distance to the nearest foreground pixel of each image.
    let to_body = euclidean_squared_distance_transform(&img_in);
    let to_background = euclidean_squared_distance_transform(&img_out);
    let (gx, gy) = DISTANCE_GRID;
    let mut out = Vec::with_capacity(gx * gy);
    for j in 0..gy {
        for i in 0..gx {
            let x = (((i as f64 + 0.5) / gx as f64) * w as f64) as u32;
            let y = (((j as f64 + 0.5) / gy as f64) * h as f64) as u32;
            let d_out = to_body.get_pixel(x.min(w - 1), y.min(h - 1))[0].sqrt();
            let d_in = to_background.get_pixel(x.min(w - 1), y.min(h - 1))[0].sqrt();
            let signed = if d_out == 0.0 { d_in } else { -d_out };
            out.push((signed / camera.fx) as f32);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        bodyshape_synth::Rig::default_rig().views[0].1.clone()
    }

    fn rect(i0: u32, i1: u32, j0: u32, j1: u32) -> Vec<u8> {
        (0..600 * 1000)
            .map(|k| if (i0..i1).contains(&(k % 600)) && (j0..j1).contains(&(k / 600)) { 255 } else { 0 })
            .collect()
    }

    #[test]
    fn descriptors_keep_size_and_sign() {
        let c = cam();
        let small = contour_descriptor(&rect(250, 350, 300, 700), &c).expect("body");
        let big = contour_descriptor(&rect(200, 400, 200, 800), &c).expect("body");
        assert_eq!(small.len(), 2 * CONTOUR_POINTS);
        // A taller silhouette reaches higher: its top point has the smaller v.
        assert!(big[1] < small[1]);
        let d = distance_descriptor(&rect(200, 400, 200, 800), &c).expect("body");
        assert_eq!(d.len(), DISTANCE_GRID.0 * DISTANCE_GRID.1);
        // Centre cell inside (positive), a corner cell outside (negative).
        assert!(d[(DISTANCE_GRID.1 / 2) * DISTANCE_GRID.0 + DISTANCE_GRID.0 / 2] > 0.0);
        assert!(d[0] < 0.0);
        assert!(matches!(distance_descriptor(&vec![0; 600 * 1000], &c), Err(MaskError::Empty)));
    }
}
