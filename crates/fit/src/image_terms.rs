//! What the pictures give the energy: a signed distance field of each mask and
//! its outline points with outward normals.

use bodyshape_features::contour::{MaskError, outer_contour};
use nalgebra::Vector2;
use rayon::prelude::*;

/// Pixels per parallel task where every pixel is visited.
const PIXEL_BLOCK: usize = 16_384;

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
    /// The field of `mask` (`width × height`, > 127 is body), by an exact Euclidean
    /// distance transform (`squared_distances_to_other`).
    pub fn of_mask(mask: &[u8], width: u32, height: u32) -> Result<Self, MaskError> {
        let (w, h) = (width as usize, height as usize);
        if mask.len() != w * h {
            return Err(MaskError::Size { got: mask.len(), width, height });
        }
        if !mask.iter().any(|&m| m > 127) {
            return Err(MaskError::Empty);
        }
        let to_other = squared_distances_to_other(mask, w, h);
        let values = mask
            .par_iter()
            .with_min_len(PIXEL_BLOCK)
            .zip(&to_other)
            .map(
                |(&m, &d)| {
                    if m > 127 { (f64::from(d).sqrt() - 0.5) as f32 } else { (0.5 - f64::from(d).sqrt()) as f32 }
                },
            )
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
        values.par_chunks_exact_mut(w).enumerate().for_each(|(y, row)| {
            let dy = cy0.saturating_sub(y).max(y.saturating_sub(cy1)) as f32;
            for (v, d) in row.iter_mut().zip(&dx2) {
                *v = 0.5 - ((d + dy * dy).sqrt() + margin as f32);
            }
            if (cy0..=cy1).contains(&y) {
                row[cx0..=cx1].copy_from_slice(&inner.values[(y - cy0) * cw..(y - cy0 + 1) * cw]);
            }
        });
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

/// No site in a pixel's column (vertical pass) or in the whole grid (result).
const NO_SITE: u32 = u32::MAX;

/// Squared Euclidean distance (px², exact) from every pixel of a `w × h` grid
/// (row-major) to the nearest pixel where `site` holds; infinite where none does.
/// The values equal imageproc's `euclidean_squared_distance_transform`; see
/// `squared_distances_where` for the method.
pub fn squared_distances_to(site: &[bool], w: usize, h: usize) -> Vec<f64> {
    debug_assert_eq!(site.len(), w * h, "one site flag per pixel");
    squared_distances_where(w, h, |k| site[k])
        .into_iter()
        .map(|d| if d == NO_SITE { f64::INFINITY } else { f64::from(d) })
        .collect()
}

/// Squared Euclidean distance (px², exact integers) from every pixel `k` of a
/// `w × h` grid (row-major) to the nearest pixel where `is_site(k)`; [`NO_SITE`]
/// where none does (and, saturated, beyond 65 535 px). Separable (Meijster et al.
/// 2000): the vertical distance `g` to the nearest site in each column by two sweeps
/// over the rows, then along each row the lower envelope of the parabolas
/// `(x − q)² + g_q²` ([`lower_envelope_of_run`]), in integer arithmetic, so no
/// rounding enters.
fn squared_distances_where(w: usize, h: usize, is_site: impl Fn(usize) -> bool) -> Vec<u32> {
    let mut vertical = vec![NO_SITE; w * h];
    let mut above = vec![NO_SITE; w];
    for (y, row) in vertical.chunks_exact_mut(w.max(1)).enumerate() {
        for (x, (v, a)) in row.iter_mut().zip(&mut above).enumerate() {
            // Saturating: no site yet stays so (and the sweep branch-free).
            *v = if is_site(y * w + x) { 0 } else { a.saturating_add(1) };
            *a = *v;
        }
    }
    let mut below = vec![NO_SITE; w];
    for row in vertical.chunks_exact_mut(w.max(1)).rev() {
        for (v, b) in row.iter_mut().zip(&mut below) {
            *v = (*v).min(b.saturating_add(1));
            *b = *v;
        }
    }
    // Each row on its own, in parallel: one run of every column.
    let scratch = || (Vec::<(i64, i64)>::with_capacity(w), Vec::<i64>::with_capacity(w));
    vertical.par_chunks_mut(w.max(1)).for_each_init(scratch, |(apex, begins), row| {
        lower_envelope_of_run(row, 0, row.len() - 1, apex, begins);
    });
    vertical
}

/// Squared Euclidean distance (px², exact integers) from every pixel of a mask
/// (`w × h`, row-major, > 127 is body) to the nearest pixel of the other kind: a body
/// pixel's to the nearest background pixel, a background pixel's to the nearest body
/// pixel; [`NO_SITE`] where there is none. Both of [`squared_distances_where`]'s
/// transforms in the work of one: the vertical pass finds each pixel's nearest pixel
/// of the other kind up and down its column, and along a row a run of pixels of one
/// kind needs only the parabolas of its own columns and of the two pixels of the
/// other kind that bound it (distance 0 there, so any column beyond them is farther).
fn squared_distances_to_other(mask: &[u8], w: usize, h: usize) -> Vec<u32> {
    let w1 = w.max(1);
    let mut vertical = vec![NO_SITE; w * h];
    // Per column: rows to the nearest body and background pixel seen so far.
    let (mut to_body, mut to_background) = (vec![NO_SITE; w], vec![NO_SITE; w]);
    for (row, kinds) in vertical.chunks_exact_mut(w1).zip(mask.chunks_exact(w1)) {
        for (((v, &m), b), g) in row.iter_mut().zip(kinds).zip(&mut to_body).zip(&mut to_background) {
            let body = m > 127;
            *b = if body { 0 } else { b.saturating_add(1) };
            *g = if body { g.saturating_add(1) } else { 0 };
            *v = if body { *g } else { *b };
        }
    }
    to_body.fill(NO_SITE);
    to_background.fill(NO_SITE);
    for (row, kinds) in vertical.chunks_exact_mut(w1).zip(mask.chunks_exact(w1)).rev() {
        for (((v, &m), b), g) in row.iter_mut().zip(kinds).zip(&mut to_body).zip(&mut to_background) {
            let body = m > 127;
            *b = if body { 0 } else { b.saturating_add(1) };
            *g = if body { g.saturating_add(1) } else { 0 };
            *v = (*v).min(if body { *g } else { *b });
        }
    }
    let scratch = || (Vec::<(i64, i64)>::with_capacity(w), Vec::<i64>::with_capacity(w));
    vertical.par_chunks_mut(w1).zip(mask.par_chunks(w1)).for_each_init(scratch, |(apex, begins), (row, kinds)| {
        let mut a = 0;
        while a < row.len() {
            let body = kinds[a] > 127;
            let b = a + kinds[a..].iter().take_while(|&&m| (m > 127) == body).count() - 1;
            lower_envelope_of_run(row, a, b, apex, begins);
            a = b + 1;
        }
    });
    vertical
}

/// Along one row of vertical distances `g` (px, [`NO_SITE`] for none), the squared
/// distances of the run of columns `a..=b` of one kind, written over `g` there: the
/// lower envelope (Meijster et al. 2000) of the parabolas `(x − q)² + g_q²` of the
/// run's columns and of the columns `a − 1` and `b + 1`, of the other kind (g = 0),
/// where they exist. `apex`/`begins` are scratch.
fn lower_envelope_of_run(g: &mut [u32], a: usize, b: usize, apex: &mut Vec<(i64, i64)>, begins: &mut Vec<i64>) {
    apex.clear();
    begins.clear();
    let at = |x: i64, (q, gq): (i64, i64)| (x - q) * (x - q) + gq;
    let (first, last) = (a as i64, b as i64);
    let bounds = [(a > 0).then(|| (first - 1, 0)), (b + 1 < g.len()).then(|| (last + 1, 0))];
    let own = g[a..=b].iter().enumerate().filter(|(_, v)| **v != NO_SITE).map(|(q, &v)| {
        let v = i64::from(v);
        ((a + q) as i64, v * v)
    });
    for parabola in bounds[0].into_iter().chain(own).chain(bounds[1]) {
        while let (Some(&top), Some(&from)) = (apex.last(), begins.last()) {
            if at(from, top) <= at(from, parabola) {
                break;
            }
            apex.pop();
            begins.pop();
        }
        match apex.last() {
            None => {
                apex.push(parabola);
                begins.push(first);
            }
            Some(&(v, gv)) => {
                // The first column where q is strictly nearer than v (floor division).
                let (q, gq) = parabola;
                let from = 1 + (q * q - v * v + gq - gv).div_euclid(2 * (q - v));
                if from <= last {
                    apex.push(parabola);
                    begins.push(from);
                }
            }
        }
    }
    if apex.is_empty() {
        return;
    }
    let mut k = 0;
    for (x, o) in (first..).zip(&mut g[a..=b]) {
        while k + 1 < begins.len() && begins[k + 1] <= x {
            k += 1;
        }
        *o = u32::try_from(at(x, apex[k])).unwrap_or(NO_SITE - 1);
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

    /// `n` flags, each set with chance about 1/`one_in` (a seeded LCG in `state`).
    fn scattered(n: usize, one_in: u32, state: &mut u32) -> Vec<bool> {
        (0..n)
            .map(|_| {
                *state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
                (*state >> 8).is_multiple_of(one_in)
            })
            .collect()
    }

    #[test]
    fn squared_distances_equal_imageprocs() {
        use imageproc::distance_transform::euclidean_squared_distance_transform;
        // Random sites of several densities (a seeded LCG), a blob, one site, none.
        let (w, h) = (120usize, 90usize);
        let mut state = 12345u32;
        let mut cases: Vec<Vec<bool>> =
            [2u32, 20, 200, 2000].iter().map(|&one_in| scattered(w * h, one_in, &mut state)).collect();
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
    fn distances_to_the_other_kind_are_both_transforms_in_one() {
        // Random masks of several densities (a seeded LCG), the blob, all body, none.
        let (w, h) = (57usize, 41usize);
        let mut state = 777u32;
        let mut masks: Vec<Vec<u8>> = [2u32, 3, 10, 100]
            .iter()
            .map(|&one_in| scattered(w * h, one_in, &mut state).iter().map(|&b| 255 * u8::from(b)).collect())
            .collect();
        masks.push(vec![255; w * h]);
        masks.push(vec![0; w * h]);
        for (c, m) in masks.iter().enumerate() {
            let body: Vec<bool> = m.iter().map(|&v| v > 127).collect();
            let background: Vec<bool> = body.iter().map(|b| !b).collect();
            let (to_body, to_background) = (squared_distances_to(&body, w, h), squared_distances_to(&background, w, h));
            for (k, &d) in squared_distances_to_other(m, w, h).iter().enumerate() {
                let want = if body[k] { to_background[k] } else { to_body[k] };
                let got = if d == NO_SITE { f64::INFINITY } else { f64::from(d) };
                assert_eq!(got, want, "mask {c}, pixel {k}");
            }
        }
        let blob = mask();
        let body: Vec<bool> = blob.iter().map(|&v| v > 127).collect();
        let to_body = squared_distances_to(&body, 120, 90);
        let ours = squared_distances_to_other(&blob, 120, 90);
        assert!(body.iter().zip(&ours).zip(&to_body).all(|((b, &o), &t)| *b || f64::from(o) == t));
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
