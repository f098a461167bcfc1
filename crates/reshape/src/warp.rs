//! The photo warp (Zhou et al. 2010): a dense backward displacement field `u` on a
//! regular grid of nodes, output pixel x showing input pixel `x + u(x)` (bilinear).
//!
//! The field is the least-squares solution of
//! `Σ_i ‖u(q_i) − (p_i − q_i)‖² + λ Σ_{a~b} ‖u_a − u_b‖²` — the visible vertices'
//! projections before (p_i) and after (q_i) the edit, and a membrane between grid
//! neighbours — with `u = 0` fixed on nodes farther than a margin from both bodies,
//! so the background there is copied exactly. One sparse Cholesky solve (two
//! right-hand sides). A membrane obeys the maximum principle (no overshoot), and the
//! warp's Jacobian determinant `det(I + ∇u)` is checked on every cell corner (for a
//! bilinear map it is affine in each cell, so corners bound it); where it is not
//! positive the membrane is stiffened and the field solved again.
//!
//! Coordinates are pixel indices (pixel (i, j) at x = i, y = j; a projection's
//! (u, v) with pixel centres at +0.5 is at (u − 0.5, v − 0.5)).

use bodyshape_geometry::Mesh;
use bodyshape_scape::sparse::SpdSolver;
use bodyshape_synth::Camera;
use bodyshape_synth::raster::{NO_TRIANGLE, rasterise, rasterise_mask};
use nalgebra::Vector2;
use rayon::prelude::*;

/// Warp settings.
#[derive(Clone, Copy, Debug)]
pub struct WarpOptions {
    /// Grid spacing (px).
    pub cell_px: u32,
    /// Membrane weight λ relative to one vertex constraint.
    pub smoothness: f64,
    /// Nodes farther than this from both bodies' silhouettes are fixed (px); at least
    /// [`MARGIN_PER_PX_MOVED`] times the largest displacement ([`fixed_margin_px`]).
    pub margin_px: f64,
}

/// How many pixels of free membrane a pixel of the person's outline moved needs
/// around the silhouettes. The membrane takes a displacement d at the outline down to
/// 0 at the fixed nodes over the margin m, so it compresses (or stretches) the
/// background there by d / m: det J ≈ 1 − d / m, 0.5 at twice the displacement. With
/// a fixed margin of 24 px a head moved up 57 px (+5 cm in a 12-megapixel photo)
/// folded over and could not be warped, and a 1080 × 1920 photo's warp (22 px) was
/// stiffened until it missed the outline by 3 px.
pub const MARGIN_PER_PX_MOVED: f64 = 2.0;

/// The margin (px) beyond which nodes are fixed: `margin_px`, or
/// [`MARGIN_PER_PX_MOVED`] times the largest of the `moves` (px) where that is more.
pub fn fixed_margin_px(margin_px: f64, moves: impl Iterator<Item = f64>) -> f64 {
    moves.fold(margin_px, |m, d| m.max(MARGIN_PER_PX_MOVED * d))
}

impl Default for WarpOptions {
    fn default() -> Self {
        Self { cell_px: 4, smoothness: 0.5, margin_px: 24.0 }
    }
}

/// Why no warp was made.
#[derive(Debug, thiserror::Error)]
pub enum WarpError {
    #[error("the body is not visible in the {0}×{1} image")]
    NotVisible(u32, u32),
    #[error(
        "the warp folds over (Jacobian determinant {0:.3} ≤ 0) even with a stiff membrane: the change is too large for this view"
    )]
    FoldOver(f64),
    #[error("the displacement system could not be solved: {0}")]
    Solve(String),
    #[error("image is {0}×{1} with {2} channels, expected {3}×{4}")]
    Size(u32, u32, usize, u32, u32),
}

/// A backward displacement field: node (i, j) at pixel (i·cell, j·cell), `u` in px.
#[derive(Clone, Debug)]
pub struct Field {
    pub width: u32,
    pub height: u32,
    pub cell: u32,
    pub nodes_x: usize,
    pub nodes_y: usize,
    /// `[nodes_y][nodes_x]` row-major.
    pub u: Vec<Vector2<f64>>,
    /// Smallest `det(I + ∇u)` over all cell corners.
    pub min_jacobian: f64,
    /// Membrane weight the field was solved with (raised from the option on folds).
    pub smoothness: f64,
    /// Vertex constraints used and their RMS residual (px).
    pub constraints: usize,
    pub residual_rms_px: f64,
}

/// Cell index and fraction of coordinate `x` (px) on nodes spaced `cell` apart.
#[inline]
fn cell_of(x: f64, cell: f64, nodes: usize) -> (usize, f64) {
    let t = (x / cell).max(0.0);
    let i = (t.floor() as usize).min(nodes - 2);
    (i, (t - i as f64).min(1.0))
}

impl Field {
    /// The identity warp (u = 0) over a `width × height` image.
    pub fn identity(width: u32, height: u32, cell: u32) -> Self {
        let cell = cell.max(1);
        let nodes_x = ((width.max(2) - 1).div_ceil(cell) + 1) as usize;
        let nodes_y = ((height.max(2) - 1).div_ceil(cell) + 1) as usize;
        Field {
            width,
            height,
            cell,
            nodes_x,
            nodes_y,
            u: vec![Vector2::zeros(); nodes_x * nodes_y],
            min_jacobian: 1.0,
            smoothness: 0.0,
            constraints: 0,
            residual_rms_px: 0.0,
        }
    }

    /// The 4 nodes around pixel position (x, y) and their bilinear weights.
    #[inline]
    fn stencil(&self, x: f64, y: f64) -> [(usize, f64); 4] {
        let c = self.cell as f64;
        let (i, s) = cell_of(x, c, self.nodes_x);
        let (j, t) = cell_of(y, c, self.nodes_y);
        let n = |a: usize, b: usize| b * self.nodes_x + a;
        [
            (n(i, j), (1.0 - s) * (1.0 - t)),
            (n(i + 1, j), s * (1.0 - t)),
            (n(i, j + 1), (1.0 - s) * t),
            (n(i + 1, j + 1), s * t),
        ]
    }

    /// `u(x, y)` (px), bilinear between nodes.
    #[inline]
    pub fn at(&self, x: f64, y: f64) -> Vector2<f64> {
        self.stencil(x, y).iter().map(|&(k, w)| self.u[k] * w).sum()
    }

    /// Smallest `det(I + ∇u)` of each cell `[(nodes_y − 1)(nodes_x − 1)]` over its four
    /// corners (differences along the cell's two edges from that corner).
    fn cell_jacobians(&self) -> Vec<f64> {
        let c = self.cell as f64;
        let n = |a: usize, b: usize| self.u[b * self.nodes_x + a];
        let mut out = Vec::with_capacity((self.nodes_x - 1) * (self.nodes_y - 1));
        for j in 0..self.nodes_y - 1 {
            for i in 0..self.nodes_x - 1 {
                let mut min = f64::INFINITY;
                for (a, b, sx, sy) in [(i, j, 1i64, 1i64), (i + 1, j, -1, 1), (i, j + 1, 1, -1), (i + 1, j + 1, -1, -1)]
                {
                    let ax = (a as i64 + sx) as usize;
                    let by = (b as i64 + sy) as usize;
                    let du_dx = (n(ax, b) - n(a, b)) * (sx as f64 / c);
                    let du_dy = (n(a, by) - n(a, b)) * (sy as f64 / c);
                    let det = (1.0 + du_dx.x) * (1.0 + du_dy.y) - du_dy.x * du_dx.y;
                    min = min.min(det);
                }
                out.push(min);
            }
        }
        out
    }

    /// Smallest `det(I + ∇u)` over every cell corner.
    pub fn jacobian_minimum(&self) -> f64 {
        self.cell_jacobians().into_iter().fold(f64::INFINITY, f64::min)
    }

    /// Resamples an image of `channels` interleaved u8 channels: output pixel x is the
    /// input bilinearly sampled at `x + u(x)` (clamped to the image).
    pub fn apply(&self, image: &[u8], channels: usize) -> Result<Vec<u8>, WarpError> {
        let (w, h) = (self.width as usize, self.height as usize);
        if channels == 0 || image.len() != w * h * channels {
            return Err(WarpError::Size(self.width, self.height, channels, self.width, self.height));
        }
        let mut out = vec![0u8; image.len()];
        out.par_chunks_mut(w * channels).enumerate().for_each(|(y, row)| {
            for x in 0..w {
                let d = self.at(x as f64, y as f64);
                let dst = &mut row[x * channels..(x + 1) * channels];
                if d.x == 0.0 && d.y == 0.0 {
                    dst.copy_from_slice(&image[(y * w + x) * channels..(y * w + x + 1) * channels]);
                    continue;
                }
                let sx = (x as f64 + d.x).clamp(0.0, (w - 1) as f64);
                let sy = (y as f64 + d.y).clamp(0.0, (h - 1) as f64);
                let (x0, y0) = (sx.floor() as usize, sy.floor() as usize);
                let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
                let (fx, fy) = (sx - x0 as f64, sy - y0 as f64);
                for (c, d) in dst.iter_mut().enumerate() {
                    let p = |xx: usize, yy: usize| image[(yy * w + xx) * channels + c] as f64;
                    let v = (1.0 - fy) * ((1.0 - fx) * p(x0, y0) + fx * p(x1, y0))
                        + fy * ((1.0 - fx) * p(x0, y1) + fx * p(x1, y1));
                    *d = v.round().clamp(0.0, 255.0) as u8;
                }
            }
        });
        Ok(out)
    }

    /// Warps a binary mask (255 body): bilinear, then > 127.
    pub fn apply_mask(&self, mask: &[u8]) -> Result<Vec<u8>, WarpError> {
        Ok(self.apply(mask, 1)?.into_iter().map(|v| if v > 127 { 255 } else { 0 }).collect())
    }
}

/// Vertices whose triangles are seen at some pixel (`[V]` flags).
fn visible_vertices(mesh: &Mesh, camera: &Camera) -> Vec<bool> {
    let frame = rasterise(mesh, camera);
    let mut seen = vec![false; mesh.vertices.len()];
    for &t in &frame.triangle {
        if t != NO_TRIANGLE {
            for &v in &mesh.triangles[t as usize] {
                seen[v as usize] = true;
            }
        }
    }
    seen
}

/// Distance (px) of every pixel to the nearest pixel set in `mask` (exact Euclidean).
fn distance_to(mask: &[u8], width: u32, height: u32) -> Vec<f64> {
    let img = image::GrayImage::from_raw(width, height, mask.to_vec())
        .unwrap_or_else(|| image::GrayImage::new(width, height));
    let d = imageproc::distance_transform::euclidean_squared_distance_transform(&img);
    d.pixels().map(|p| p.0[0].sqrt()).collect()
}

/// Mean |Δ grey| (Rec. 601 luma, grey levels) between two RGB images over the pixels
/// farther than `far_px` from every mask in `masks` (the background the warp must
/// leave alone); NaN when there are none.
pub fn background_grey_change(
    before: &[u8],
    after: &[u8],
    masks: &[&[u8]],
    width: u32,
    height: u32,
    far_px: f64,
) -> f64 {
    let n = (width * height) as usize;
    let mut union = vec![0u8; n];
    for m in masks {
        for (u, &v) in union.iter_mut().zip(m.iter()) {
            *u = (*u).max(v);
        }
    }
    let distance = distance_to(&union, width, height);
    let grey = |p: &[u8]| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64;
    let (mut sum, mut count) = (0.0, 0usize);
    for (i, d) in distance.iter().enumerate().take(n) {
        if *d > far_px {
            sum += (grey(&before[3 * i..3 * i + 3]) - grey(&after[3 * i..3 * i + 3])).abs();
            count += 1;
        }
    }
    if count == 0 { f64::NAN } else { sum / count as f64 }
}

/// The warp that moves the person of `old` (the fitted body, world frame, m) onto
/// `new` (the edited body) in `camera`'s image.
pub fn displacement_field(old: &Mesh, new: &Mesh, camera: &Camera, options: &WarpOptions) -> Result<Field, WarpError> {
    let (w, h) = (camera.width, camera.height);
    let mut field = Field::identity(w, h, options.cell_px);
    // Constraints: vertices seen in both images, at their new position (px, index
    // coordinates), pulling the input from their old position.
    let (seen_old, seen_new) = (visible_vertices(old, camera), visible_vertices(new, camera));
    let inside = |x: f64, y: f64| x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64;
    let mut constraints: Vec<(Vector2<f64>, Vector2<f64>)> = Vec::new();
    for (i, (a, b)) in old.vertices_f64().iter().zip(new.vertices_f64()).enumerate() {
        if !(seen_old[i] && seen_new[i]) {
            continue;
        }
        let (p, q) = (camera.project(a), camera.project(&b));
        if p.z <= 0.0 || q.z <= 0.0 {
            continue;
        }
        let (p, q) = (Vector2::new(p.u - 0.5, p.v - 0.5), Vector2::new(q.u - 0.5, q.v - 0.5));
        if inside(q.x, q.y) {
            constraints.push((q, p - q));
        }
    }
    if constraints.is_empty() {
        return Err(WarpError::NotVisible(w, h));
    }
    // Free nodes: within the margin of either silhouette.
    let union: Vec<u8> = rasterise_mask(old, camera)
        .iter()
        .zip(rasterise_mask(new, camera))
        .map(|(a, b)| a.max(&b).to_owned())
        .collect();
    let distance = distance_to(&union, w, h);
    let (nx, ny, cell) = (field.nodes_x, field.nodes_y, field.cell as usize);
    let node_distance = |i: usize, j: usize| {
        let (x, y) = ((i * cell).min(w as usize - 1), (j * cell).min(h as usize - 1));
        // A node beyond the image edge takes the edge pixel's distance plus the overhang.
        let over = ((i * cell) as f64 - x as f64).max((j * cell) as f64 - y as f64);
        distance[y * w as usize + x] + over
    };
    // Fixed: beyond the margin, less thin strips and specks (a morphological opening
    // of the fixed set): a membrane pinned along a thin line between limbs folds.
    let margin = fixed_margin_px(options.margin_px, constraints.iter().map(|(_, d)| d.norm()));
    let far: Vec<bool> = (0..nx * ny).map(|k| node_distance(k % nx, k / nx) > margin).collect();
    let fixed = opened(&far, nx, ny, OPENING_NODES);
    let mut unknown = vec![usize::MAX; nx * ny];
    let mut count = 0;
    for (k, &f) in fixed.iter().enumerate() {
        if !f {
            unknown[k] = count;
            count += 1;
        }
    }
    // Folds come from constraints that disagree over a few pixels (fingers, a limb
    // passing in front of another): drop the constraints in and around folded cells
    // and solve again; stiffen the membrane only when none are left to drop.
    let mut smoothness = options.smoothness;
    for _ in 0..8 {
        solve_field(&mut field, &constraints, &unknown, count, smoothness)?;
        let cells = field.cell_jacobians();
        field.min_jacobian = cells.iter().copied().fold(f64::INFINITY, f64::min);
        field.smoothness = smoothness;
        if field.min_jacobian > 0.0 {
            return Ok(field);
        }
        let (cx, cy) = (nx - 1, ny - 1);
        let mut bad = vec![false; cells.len()];
        for (k, &d) in cells.iter().enumerate() {
            if d <= 0.05 {
                let (i, j) = (k % cx, k / cx);
                for b in j.saturating_sub(1)..(j + 2).min(cy) {
                    for a in i.saturating_sub(1)..(i + 2).min(cx) {
                        bad[b * cx + a] = true;
                    }
                }
            }
        }
        let before = constraints.len();
        constraints.retain(|(q, _)| {
            let (i, _) = cell_of(q.x, cell as f64, nx);
            let (j, _) = cell_of(q.y, cell as f64, ny);
            !bad[j * cx + i]
        });
        if constraints.len() == before || constraints.is_empty() {
            smoothness *= 4.0;
        }
        if constraints.is_empty() {
            return Err(WarpError::FoldOver(field.min_jacobian));
        }
    }
    Err(WarpError::FoldOver(field.min_jacobian))
}

/// Radius (nodes) of the opening of the fixed set.
const OPENING_NODES: usize = 3;

/// Morphological opening (erosion then dilation, square of radius `r`) of a node set.
fn opened(set: &[bool], nx: usize, ny: usize, r: usize) -> Vec<bool> {
    let pass = |src: &[bool], keep_all: bool| -> Vec<bool> {
        (0..nx * ny)
            .map(|k| {
                let (i, j) = (k % nx, k / nx);
                let mut all = true;
                let mut any = false;
                for b in j.saturating_sub(r)..(j + r + 1).min(ny) {
                    for a in i.saturating_sub(r)..(i + r + 1).min(nx) {
                        all &= src[b * nx + a];
                        any |= src[b * nx + a];
                    }
                }
                if keep_all { all } else { any }
            })
            .collect()
    };
    let eroded = pass(set, true);
    // Dilation never reaches past the original set.
    pass(&eroded, false).iter().zip(set).map(|(&d, &s)| d && s).collect()
}

/// Solves the normal equations of the field's energy for the free nodes.
fn solve_field(
    field: &mut Field,
    constraints: &[(Vector2<f64>, Vector2<f64>)],
    unknown: &[usize],
    count: usize,
    smoothness: f64,
) -> Result<(), WarpError> {
    let (nx, ny) = (field.nodes_x, field.nodes_y);
    let mut triplets: Vec<(usize, usize, f64)> = Vec::with_capacity(16 * constraints.len() + 6 * count);
    let mut rhs = faer::Mat::<f64>::zeros(count, 2);
    for (q, d) in constraints {
        let stencil = field.stencil(q.x, q.y);
        for &(a, wa) in &stencil {
            let Some(ia) = Some(unknown[a]).filter(|&i| i != usize::MAX) else { continue };
            rhs[(ia, 0)] += wa * d.x;
            rhs[(ia, 1)] += wa * d.y;
            for &(b, wb) in &stencil {
                if unknown[b] != usize::MAX {
                    triplets.push((ia, unknown[b], wa * wb));
                }
            }
        }
    }
    // Membrane over grid edges; a fixed neighbour (u = 0) adds to the diagonal only.
    for j in 0..ny {
        for i in 0..nx {
            let a = j * nx + i;
            for b in [(i + 1 < nx).then(|| a + 1), (j + 1 < ny).then(|| a + nx)].into_iter().flatten() {
                let (ia, ib) = (unknown[a], unknown[b]);
                if ia != usize::MAX {
                    triplets.push((ia, ia, smoothness));
                }
                if ib != usize::MAX {
                    triplets.push((ib, ib, smoothness));
                }
                if ia != usize::MAX && ib != usize::MAX {
                    triplets.push((ia, ib, -smoothness));
                    triplets.push((ib, ia, -smoothness));
                }
            }
        }
    }
    // A tiny Tikhonov term keeps islands without constraints or fixed neighbours SPD.
    for i in 0..count {
        triplets.push((i, i, 1e-9));
    }
    let solver = SpdSolver::new(count, &triplets).map_err(|e| WarpError::Solve(e.to_string()))?;
    solver.solve(&mut rhs);
    for (k, &i) in unknown.iter().enumerate() {
        field.u[k] = if i == usize::MAX { Vector2::zeros() } else { Vector2::new(rhs[(i, 0)], rhs[(i, 1)]) };
    }
    let mut sq = 0.0;
    for (q, d) in constraints {
        sq += (field.at(q.x, q.y) - d).norm_squared();
    }
    field.constraints = constraints.len();
    field.residual_rms_px = (sq / constraints.len() as f64).sqrt();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_copies_the_image_and_a_shift_moves_it() {
        let (w, h) = (20u32, 12u32);
        let img: Vec<u8> = (0..w * h).map(|i| (i * 7 % 251) as u8).collect();
        let mut f = Field::identity(w, h, 4);
        assert_eq!(f.apply(&img, 1).expect("size"), img);
        for u in &mut f.u {
            *u = Vector2::new(1.0, 0.0);
        }
        let out = f.apply(&img, 1).expect("size");
        for y in 0..h as usize {
            for x in 0..w as usize - 1 {
                assert_eq!(out[y * w as usize + x], img[y * w as usize + x + 1]);
            }
        }
        assert!(f.apply(&img[1..], 1).is_err());
    }

    #[test]
    fn jacobian_sees_a_fold() {
        let mut f = Field::identity(17, 17, 4);
        assert!((f.jacobian_minimum() - 1.0).abs() < 1e-12);
        // u_x jumps by −8 px over one 4-px cell: x + u(x) runs backwards there.
        for j in 0..f.nodes_y {
            for i in 0..f.nodes_x {
                f.u[j * f.nodes_x + i] = Vector2::new(if i >= 2 { -8.0 } else { 0.0 }, 0.0);
            }
        }
        assert!(f.jacobian_minimum() < 0.0);
    }
}
