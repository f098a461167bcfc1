//! What a photo adds to the silhouettes (Guan et al. 2009): its intensity, for the
//! shading term, and the distance to its Canny edges, for the edge term.
//!
//! - **Shading.** Skin is taken to be Lambertian with one albedo under a directional
//!   light plus ambient: a visible, lit point with unit normal `n` (world) has
//!   intensity `I = a + gᵀ n`, `a` the ambient and `g` the light direction scaled by
//!   the albedo. Given the model's normals, `(a, g)` is linear least squares over the
//!   body's pixels ([`estimate_light`]).
//! - **Edges.** Canny edges of the photo's intensity, as a distance field (px).

use crate::image_terms::{Field, SignedDistance, squared_distances_to};
use bodyshape_features::contour::MaskError;
use nalgebra::{Matrix4, Vector3, Vector4};

/// Canny's hysteresis thresholds on the Sobel gradient magnitude of the 0–255
/// intensity (imageproc's scale), after its own Gaussian smoothing.
pub const CANNY_LOW: f32 = 20.0;
pub const CANNY_HIGH: f32 = 50.0;

/// A photo's fields, computed once per fit.
#[derive(Clone, Debug)]
pub struct PhotoFields {
    /// Intensity in [0, 1] at pixel centres (bilinear between).
    pub intensity: Field,
    /// Distance (px) to the nearest Canny edge pixel's centre.
    pub edge_distance: Field,
    /// Number of edge pixels Canny found.
    pub edge_pixels: usize,
}

/// Intensity of RGB pixels: the mean of the three channels (0–255).
pub fn intensity_of_rgb(rgb: &[[u8; 3]]) -> Vec<u8> {
    rgb.iter().map(|p| ((p[0] as u16 + p[1] as u16 + p[2] as u16 + 1) / 3) as u8).collect()
}

/// The fields of a photo's intensity `gray` (`width × height`, 0–255).
pub fn photo_fields(gray: &[u8], width: u32, height: u32) -> Result<PhotoFields, MaskError> {
    if gray.len() != (width as usize) * (height as usize) {
        return Err(MaskError::Size { got: gray.len(), width, height });
    }
    let image = image::GrayImage::from_raw(width, height, gray.to_vec()).ok_or(MaskError::Empty)?;
    let edges = imageproc::edges::canny(&image, CANNY_LOW, CANNY_HIGH);
    let edge_pixels = edges.as_raw().iter().filter(|&&e| e > 0).count();
    let values = if edge_pixels == 0 {
        vec![f32::INFINITY; gray.len()]
    } else {
        let is_edge: Vec<bool> = edges.as_raw().iter().map(|&e| e > 0).collect();
        squared_distances_to(&is_edge, width as usize, height as usize).iter().map(|&d| d.sqrt() as f32).collect()
    };
    let (w, h) = (width as usize, height as usize);
    Ok(PhotoFields {
        intensity: Field { width: w, height: h, values: gray.iter().map(|&g| g as f32 / 255.0).collect() },
        edge_distance: Field { width: w, height: h, values },
        edge_pixels,
    })
}

/// Ambient `a` and scaled light `g` (world frame) of the shading model `I = a + gᵀ n`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    pub ambient: f64,
    pub direction: Vector3<f64>,
}

impl Light {
    /// Predicted intensity of a point with unit normal `n` (world), clamped at the
    /// terminator: `a + max(0, gᵀ n)`.
    pub fn shade(&self, n: &Vector3<f64>) -> f64 {
        self.ambient + self.direction.dot(n).max(0.0)
    }
}

/// Least-squares light of `samples` (intensity in [0, 1], unit normal in the world):
/// `min_(a, g) Σ (a + gᵀ n − I)²` over the lit samples, those with `gᵀ n > 0` under
/// the previous estimate (all at first), three passes. None with fewer than 8 samples
/// or a singular system (all normals alike).
pub fn estimate_light(samples: &[(f64, Vector3<f64>)]) -> Option<Light> {
    let mut light: Option<Light> = None;
    for _ in 0..3 {
        let mut normal = Matrix4::<f64>::zeros();
        let mut rhs = Vector4::<f64>::zeros();
        let mut used = 0usize;
        for (i, n) in samples {
            if light.is_some_and(|l| l.direction.dot(n) <= 0.0) {
                continue;
            }
            let x = Vector4::new(1.0, n.x, n.y, n.z);
            normal += x * x.transpose();
            rhs += x * *i;
            used += 1;
        }
        if used < 8 {
            return light;
        }
        let c = normal.cholesky()?.solve(&rhs);
        light = Some(Light { ambient: c[0], direction: Vector3::new(c[1], c[2], c[3]) });
    }
    light
}

/// The shading the model predicts in a view: `light.shade(n)` per covered pixel of
/// camera-frame normals `normals` (rotated to the world by `camera_to_world`); zero
/// where nothing is covered.
pub fn predicted_shading(
    normals: &[[f32; 3]],
    covered: &[bool],
    camera_to_world: &nalgebra::Matrix3<f64>,
    light: &Light,
    width: usize,
    height: usize,
) -> Field {
    let values = normals
        .iter()
        .zip(covered)
        .map(|(n, &c)| {
            if !c {
                return 0.0;
            }
            let n = camera_to_world * Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
            light.shade(&n) as f32
        })
        .collect();
    Field { width, height, values }
}

/// Whether a point is at least `margin` px inside both silhouettes.
pub fn well_inside(image: &SignedDistance, model: &SignedDistance, u: f64, v: f64, margin: f64) -> bool {
    image.sample(u, v).0 > margin && model.sample(u, v).0 > margin
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn light_is_recovered_from_lit_and_shadowed_normals() {
        let truth = Light { ambient: 0.2, direction: Vector3::new(0.3, 0.5, 0.2) };
        let samples: Vec<(f64, Vector3<f64>)> = (0..200)
            .map(|k| {
                let (a, b) = (k as f64 * 0.37, k as f64 * 0.11);
                let n = Vector3::new(a.cos() * b.sin(), b.cos(), a.sin() * b.sin()).normalize();
                (truth.shade(&n), n)
            })
            .collect();
        let l = estimate_light(&samples).expect("estimates");
        assert!((l.ambient - truth.ambient).abs() < 1e-9, "{l:?}");
        assert!((l.direction - truth.direction).norm() < 1e-9, "{l:?}");
    }

    #[test]
    fn edge_distance_is_zero_on_a_step_and_grows_away() {
        let (w, h) = (40u32, 30u32);
        let gray: Vec<u8> = (0..w * h).map(|k| if k % w < 20 { 40 } else { 200 }).collect();
        let f = photo_fields(&gray, w, h).expect("fields");
        assert!(f.edge_pixels > 0);
        let at = |u: f64| f.edge_distance.sample(u, 15.5).0;
        assert!(at(20.0) < 1.0, "{}", at(20.0));
        assert!(at(30.5) > 8.0, "{}", at(30.5));
        assert!(matches!(photo_fields(&gray[1..], w, h), Err(MaskError::Size { .. })));
    }
}
