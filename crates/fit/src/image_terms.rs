//! What the pictures give the energy: a signed distance field of each mask and
//! its outline points with outward normals.

use bodyshape_features::contour::{MaskError, outer_contour};
use imageproc::distance_transform::euclidean_squared_distance_transform;
use nalgebra::Vector2;

/// A scalar image `[height × width]` (row-major), sampled bilinearly between pixel
/// centres: signed distances, intensities, distances to edges.
#[derive(Clone, Debug)]
pub struct Field {
    pub width: usize,
    pub height: usize,
    pub values: Vec<f32>,
}

/// Signed distance (px) to a mask's outline, positive inside, sampled at pixel
/// centres: a body pixel holds (distance to the nearest background pixel) − ½, a
/// background pixel −(distance to the nearest body pixel − ½), so the zero level runs
/// along the pixel edges between them.
pub type SignedDistance = Field;

impl Field {
    /// The field of `mask` (`width × height`, > 127 is body), by imageproc's exact
    /// Euclidean distance transform.
    pub fn of_mask(mask: &[u8], width: u32, height: u32) -> Result<Self, MaskError> {
        if mask.len() != (width as usize) * (height as usize) {
            return Err(MaskError::Size { got: mask.len(), width, height });
        }
        let body: Vec<u8> = mask.iter().map(|&m| if m > 127 { 255 } else { 0 }).collect();
        if body.iter().all(|&m| m == 0) {
            return Err(MaskError::Empty);
        }
        let background: Vec<u8> = body.iter().map(|&m| 255 - m).collect();
        let img = |v: Vec<u8>| image::GrayImage::from_raw(width, height, v).ok_or(MaskError::Empty);
        let to_body = euclidean_squared_distance_transform(&img(body.clone())?);
        let to_background = euclidean_squared_distance_transform(&img(background)?);
        let values = body
            .iter()
            .zip(to_body.as_raw().iter().zip(to_background.as_raw()))
            .map(|(&b, (&db, &dg))| if b > 0 { (dg.sqrt() - 0.5) as f32 } else { (0.5 - db.sqrt()) as f32 })
            .collect();
        Ok(Self { width: width as usize, height: height as usize, values })
    }

    /// Bilinear value and gradient (px, px/px) at image point `(u, v)` (pixel
    /// centres at half-integers); clamped at the border.
    pub fn sample(&self, u: f64, v: f64) -> (f64, Vector2<f64>) {
        let x = (u - 0.5).clamp(0.0, (self.width - 1) as f64);
        let y = (v - 0.5).clamp(0.0, (self.height - 1) as f64);
        let (x0, y0) = (
            (x.floor() as usize).min(self.width.saturating_sub(2)),
            (y.floor() as usize).min(self.height.saturating_sub(2)),
        );
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let g = |i: usize, j: usize| self.values[j * self.width + i] as f64;
        let (a, b, c, d) = (g(x0, y0), g(x0 + 1, y0), g(x0, y0 + 1), g(x0 + 1, y0 + 1));
        let value = a * (1.0 - fx) * (1.0 - fy) + b * fx * (1.0 - fy) + c * (1.0 - fx) * fy + d * fx * fy;
        let grad = Vector2::new((b - a) * (1.0 - fy) + (d - c) * fy, (c - a) * (1.0 - fx) + (d - b) * fx);
        (value, grad)
    }
}

/// A point on a mask's outline (px, on the pixel edge) and its outward unit normal.
#[derive(Clone, Copy, Debug)]
pub struct OutlinePoint {
    pub at: Vector2<f64>,
    pub normal: Vector2<f64>,
}

/// Every `step`-th point of the outer contour, moved half a pixel outward onto the
/// pixel edge, with the normal from the field's gradient.
pub fn outline_points(
    mask: &[u8],
    width: u32,
    height: u32,
    field: &SignedDistance,
    step: usize,
) -> Result<Vec<OutlinePoint>, MaskError> {
    let contour = outer_contour(mask, width, height)?;
    Ok(contour
        .iter()
        .step_by(step.max(1))
        .filter_map(|&(u, v)| {
            let (_, g) = field.sample(u, v);
            let n = g.norm();
            (n > 1e-9).then(|| {
                let normal = -g / n;
                OutlinePoint { at: Vector2::new(u, v) + normal * 0.5, normal }
            })
        })
        .collect())
}
