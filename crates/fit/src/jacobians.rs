//! Jacobian pieces the energy and the correspondences share: a point's projection
//! and its 2 × 3 Jacobian, vertex normals' Jacobians, the residual rows stacked
//! into one matrix ([`Row`]), and the mask's signed distance read at a rim projection.

use crate::view::ViewTerms;
use bodyshape_synth::Camera;
use nalgebra::{Matrix2x3, Vector2, Vector3};
use rayon::prelude::*;

/// One weighted residual `ρ = √w r` and its Jacobian row `∂ρ/∂θ` (empty: zero, where
/// no derivatives were asked for or the residual is truncated).
#[derive(Clone, Debug, Default)]
pub(crate) struct Row {
    pub value: f64,
    pub jacobian: Vec<f64>,
}

/// Projection `(u, v)` of world point `x` and its Jacobian `∂(u, v)/∂x` `[2 × 3]`.
pub(crate) fn project_with_jacobian(camera: &Camera, x: &Vector3<f64>) -> (Vector2<f64>, Matrix2x3<f64>) {
    let p = camera.to_camera(x);
    let z = p.z.max(1e-6);
    let r = &camera.rotation;
    let du = (r.row(0) / z - r.row(2) * (p.x / (z * z))) * camera.fx;
    let dv = (r.row(1) / z - r.row(2) * (p.y / (z * z))) * camera.fy;
    let uv = Vector2::new(camera.fx * p.x / z + camera.cx, camera.fy * p.y / z + camera.cy);
    (uv, Matrix2x3::from_rows(&[du, dv]))
}

/// The Jacobian `[m × n]` (column-major) whose rows are `rows`' rows, each padded
/// with zeros to `n` columns: a few columns per parallel task, each filled in blocks
/// of rows, so that each block's rows stay in cache while its columns are written.
pub(crate) fn stacked_jacobian(rows: &[Row], n: usize) -> faer::Mat<f64> {
    const BLOCK: usize = 64;
    const COLUMNS: usize = 8;
    let mut jacobian = faer::Mat::<f64>::zeros(rows.len(), n);
    jacobian.par_col_chunks_mut(COLUMNS).enumerate().for_each(|(chunk, mut columns)| {
        for (b, block) in rows.chunks(BLOCK).enumerate() {
            for c in 0..columns.ncols() {
                let mut column = columns.as_mut().col_mut(c);
                for (r, row) in block.iter().enumerate() {
                    if let Some(&x) = row.jacobian.get(chunk * COLUMNS + c) {
                        column[b * BLOCK + r] = x;
                    }
                }
            }
        }
    });
    jacobian
}

/// The triangles around each of `vertex_count` vertices.
pub(crate) fn vertex_triangles(triangles: &[[u32; 3]], vertex_count: usize) -> Vec<Vec<u32>> {
    let mut around = vec![Vec::new(); vertex_count];
    for (t, tri) in triangles.iter().enumerate() {
        for &i in tri {
            around[i as usize].push(t as u32);
        }
    }
    around
}

/// `∂n_i/∂θ` `[P]` of vertex i's unit normal `n = m/‖m‖`, `m = Σ_t (b − a) × (c − a)`
/// over its triangles: `∂m = Σ_t (∂b − ∂a) × (c − a) + (b − a) × (∂c − ∂a)` and
/// `∂n = (I − n nᵀ) ∂m / ‖m‖`, from the corners' Jacobians `jacobian(v)` `[P]`.
pub(crate) fn normal_jacobian<'j>(
    i: usize,
    world: &[Vector3<f64>],
    triangles: &[[u32; 3]],
    vertex_triangles: &[Vec<u32>],
    jacobian: &dyn Fn(usize) -> &'j [Vector3<f64>],
) -> Vec<Vector3<f64>> {
    let mut m = Vector3::zeros();
    let mut dm: Vec<Vector3<f64>> = Vec::new();
    for &t in &vertex_triangles[i] {
        let [a, b, c] = triangles[t as usize].map(|v| v as usize);
        let (ab, ac) = (world[b] - world[a], world[c] - world[a]);
        m += ab.cross(&ac);
        let (ja, jb, jc) = (jacobian(a), jacobian(b), jacobian(c));
        if dm.is_empty() {
            dm = vec![Vector3::zeros(); ja.len()];
        }
        for (p, d) in dm.iter_mut().enumerate() {
            *d += (jb[p] - ja[p]).cross(&ac) + ab.cross(&(jc[p] - ja[p]));
        }
    }
    let len = m.norm();
    if len <= 0.0 {
        return dm.iter().map(|_| Vector3::zeros()).collect();
    }
    let n = m / len;
    dm.iter().map(|d| (d - n * n.dot(d)) / len).collect()
}

/// What a rim vertex projected at `q` (px) reads of the image, and its gradient:
/// the image's signed distance `S_I(q)` or, where the image outline there faces the
/// other way, the signed distance `n_jᵀ (c_j − q)` to the line through the outline
/// point `reads` (see [`Correspondences`]).
pub(crate) fn rim_distance(terms: &ViewTerms, q: Vector2<f64>, reads: Option<usize>) -> (f64, Vector2<f64>) {
    match reads.and_then(|j| terms.outline.get(j)) {
        Some(o) => (o.normal.dot(&(o.at - q)), -o.normal),
        None => terms.field.sample(q.x, q.y),
    }
}
