//! What the pictures give the energy: a signed distance field of each mask and
//! its outline points with outward normals.

use bodyshape_features::contour::{MaskError, outer_contour};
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
    /// The field of `mask` (`width × height`, > 127 is body), by exact Euclidean
    /// distance transforms ([`squared_distances_to`]).
    pub fn of_mask(mask: &[u8], width: u32, height: u32) -> Result<Self, MaskError> {
        let (w, h) = (width as usize, height as usize);
        if mask.len() != w * h {
            return Err(MaskError::Size { got: mask.len(), width, height });
        }
        let is_body: Vec<bool> = mask.iter().map(|&m| m > 127).collect();
        if !is_body.iter().any(|&b| b) {
            return Err(MaskError::Empty);
        }
        let is_background: Vec<bool> = is_body.iter().map(|b| !b).collect();
        let to_body = squared_distances_to(&is_body, w, h);
        let to_background = squared_distances_to(&is_background, w, h);
        let values = is_body
            .iter()
            .zip(to_body.iter().zip(&to_background))
            .map(|(&b, (&db, &dg))| if b { (dg.sqrt() - 0.5) as f32 } else { (0.5 - db.sqrt()) as f32 })
            .collect();
        Ok(Self { width: w, height: h, values })
    }

    /// [`Field::of_mask`] computed only within `margin` px of the body's bounding box,
    /// where it is exact (the box's border ring is background, so no nearest pixel
    /// lies outside it); beyond, the value is ½ − (distance to the box + `margin`),
    /// a bound on the true value's size. Far cheaper when the body is small in the frame.
    pub fn of_mask_near(mask: &[u8], width: u32, height: u32, margin: usize) -> Result<Self, MaskError> {
        let (w, h) = (width as usize, height as usize);
        if mask.len() != w * h {
            return Err(MaskError::Size { got: mask.len(), width, height });
        }
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for (k, _) in mask.iter().enumerate().filter(|(_, m)| **m > 127) {
            let (x, y) = (k % w, k / w);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
        }
        if x0 == usize::MAX {
            return Err(MaskError::Empty);
        }
        let (cx0, cy0) = (x0.saturating_sub(margin), y0.saturating_sub(margin));
        let (cx1, cy1) = ((x1 + margin).min(w - 1), (y1 + margin).min(h - 1));
        let (cw, ch) = (cx1 - cx0 + 1, cy1 - cy0 + 1);
        let crop: Vec<u8> = (cy0..=cy1).flat_map(|y| mask[y * w + cx0..=y * w + cx1].iter().copied()).collect();
        let inner = Self::of_mask(&crop, cw as u32, ch as u32)?;
        // Squared horizontal distance to the box, per column.
        let dx2: Vec<f32> = (0..w)
            .map(|x| {
                let dx = cx0.saturating_sub(x).max(x.saturating_sub(cx1)) as f32;
                dx * dx
            })
            .collect();
        let mut values = vec![0f32; w * h];
        for (y, row) in values.chunks_exact_mut(w).enumerate() {
            let dy = cy0.saturating_sub(y).max(y.saturating_sub(cy1)) as f32;
            for (v, d) in row.iter_mut().zip(&dx2) {
                *v = 0.5 - ((d + dy * dy).sqrt() + margin as f32);
            }
            if (cy0..=cy1).contains(&y) {
                row[cx0..=cx1].copy_from_slice(&inner.values[(y - cy0) * cw..(y - cy0 + 1) * cw]);
            }
        }
        Ok(Self { width: w, height: h, values })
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

/// Squared Euclidean distance (px², exact) from every pixel of a `w × h` grid
/// (row-major) to the nearest pixel where `site` holds; infinite where none does.
/// Separable (Felzenszwalb & Huttenlocher 2012): the vertical distance to the nearest
/// site in each column by two sweeps over the rows, then along each row the lower
/// envelope of the parabolas `(x − q)² + g_q²`. The values equal imageproc's
/// `euclidean_squared_distance_transform` (its first pass walks each column with a
/// stride; refinement makes two of these fields per view every step).
pub fn squared_distances_to(site: &[bool], w: usize, h: usize) -> Vec<f64> {
    debug_assert_eq!(site.len(), w * h, "one site flag per pixel");
    // No site yet: saturating additions keep it so (and the sweeps branch-free).
    const NONE: u32 = u32::MAX;
    let mut vertical = vec![NONE; w * h];
    let mut above = vec![NONE; w];
    for (row, sites) in vertical.chunks_exact_mut(w.max(1)).zip(site.chunks_exact(w.max(1))) {
        for ((v, a), &s) in row.iter_mut().zip(&mut above).zip(sites) {
            *v = if s { 0 } else { a.saturating_add(1) };
            *a = *v;
        }
    }
    let mut below = vec![NONE; w];
    for row in vertical.chunks_exact_mut(w.max(1)).rev() {
        for (v, b) in row.iter_mut().zip(&mut below) {
            *v = (*v).min(b.saturating_add(1));
            *b = *v;
        }
    }
    let mut out = vec![f64::INFINITY; w * h];
    // The envelope's parabolas (their column and height g²) and where each begins.
    let mut apex: Vec<(f64, f64)> = Vec::with_capacity(w);
    let mut begins: Vec<f64> = Vec::with_capacity(w);
    for y in 0..h {
        apex.clear();
        begins.clear();
        for (q, &g) in vertical[y * w..(y + 1) * w].iter().enumerate() {
            if g == NONE {
                continue;
            }
            let (qf, fq) = (q as f64, f64::from(g) * f64::from(g));
            // Where parabola q overtakes the envelope's last one: a ratio of integers
            // with denominator 2(q − v), never within rounding of a whole column
            // unless it is one, so the envelope is exact.
            while let Some(&(vf, fv)) = apex.last() {
                let s = ((fq + qf * qf) - (fv + vf * vf)) / (2.0 * (qf - vf));
                if s > begins[begins.len() - 1] {
                    begins.push(s);
                    break;
                }
                apex.pop();
                begins.pop();
            }
            if apex.is_empty() {
                begins.push(f64::NEG_INFINITY);
            }
            apex.push((qf, fq));
        }
        if apex.is_empty() {
            continue;
        }
        let mut k = 0;
        for (x, o) in out[y * w..(y + 1) * w].iter_mut().enumerate() {
            let xf = x as f64;
            while k + 1 < begins.len() && begins[k + 1] <= xf {
                k += 1;
            }
            let (vf, fv) = apex[k];
            *o = (xf - vf) * (xf - vf) + fv;
        }
    }
    out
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Two blobs in a 120 × 90 frame, one touching the top border.
    fn mask() -> Vec<u8> {
        let (w, h) = (120usize, 90usize);
        let mut m = vec![0u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let a = (x as f64 - 50.0).powi(2) / 400.0 + (y as f64 - 40.0).powi(2) / 100.0 < 1.0;
                let b = (70..80).contains(&x) && y < 12;
                if a || b {
                    m[y * w + x] = 255;
                }
            }
        }
        m
    }

    #[test]
    fn squared_distances_equal_imageprocs() {
        use imageproc::distance_transform::euclidean_squared_distance_transform;
        // Random sites of several densities (a seeded LCG), a blob, one site, none.
        let (w, h) = (120usize, 90usize);
        let mut state = 12345u32;
        let mut cases: Vec<Vec<bool>> = [2u32, 20, 200, 2000]
            .iter()
            .map(|&one_in| {
                (0..w * h)
                    .map(|_| {
                        state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
                        (state >> 8).is_multiple_of(one_in)
                    })
                    .collect()
            })
            .collect();
        let blob: Vec<bool> = mask().iter().map(|&m| m > 127).collect();
        cases.push(blob.iter().map(|b| !b).collect());
        cases.push(blob);
        cases.push((0..w * h).map(|k| k == 3 * w + 60).collect());
        cases.push(vec![false; w * h]);
        for (c, site) in cases.iter().enumerate() {
            let img = image::GrayImage::from_raw(w as u32, h as u32, site.iter().map(|&s| 255 * s as u8).collect())
                .expect("image");
            let theirs = euclidean_squared_distance_transform(&img);
            let ours = squared_distances_to(site, w, h);
            for (k, (a, b)) in ours.iter().zip(theirs.as_raw()).enumerate() {
                assert!(a == b || (a.is_infinite() && b.is_infinite()), "case {c}, pixel {k}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn the_field_near_the_body_is_the_full_one_there() {
        let m = mask();
        let full = Field::of_mask(&m, 120, 90).expect("field");
        let margin = 6;
        let near = Field::of_mask_near(&m, 120, 90, margin).expect("field");
        // Body box: x 31..=79, y 0..=49; exact within the margin around it.
        let mut compared = 0;
        for y in 0..90usize {
            for x in 0..120usize {
                let (f, n) = (full.values[y * 120 + x], near.values[y * 120 + x]);
                if (25..=85).contains(&x) && y <= 55 {
                    assert!((f - n).abs() < 1e-5, "({x}, {y}): {f} vs {n}");
                    compared += 1;
                } else {
                    assert!(n >= f - 1e-5 && n < -(margin as f32), "({x}, {y}): {n} vs true {f}");
                }
            }
        }
        assert!(compared > 3000);
        assert!(Field::of_mask_near(&vec![0; 120 * 90], 120, 90, 6).is_err());
    }
}
