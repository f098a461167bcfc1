//! Mesh reconstruction from deformation gradients, Eq. 3.10:
//! `argmin_y Σ_t Σ_k ‖A_t Δx_t,k − Δy_t,k‖²`, one sparse least-squares problem over
//! shared vertices with one vertex anchored (the translation is free). Its normal
//! matrix `GᵀG` depends only on the topology and template: factored once when the
//! model loads; each body costs one right-hand side and three back-substitutions.

use crate::gradients::edge_matrix;
use crate::sparse::{FactorError, SpdSolver};
use bodyshape_geometry::Mesh;
use faer::Mat;
use nalgebra::{Matrix3, Matrix3x2, Vector3};
use rayon::prelude::*;

/// Unknown index of vertex `i` in the system with `anchor` removed.
#[inline]
fn unknown_index(i: usize, anchor: usize) -> Option<usize> {
    match i.cmp(&anchor) {
        std::cmp::Ordering::Less => Some(i),
        std::cmp::Ordering::Equal => None,
        std::cmp::Ordering::Greater => Some(i - 1),
    }
}

/// The factored reconstruction system of one template.
#[derive(Debug)]
pub struct Rebuilder {
    edges: Vec<Matrix3x2<f64>>,
    triangles: Vec<[u32; 3]>,
    vertex_count: usize,
    /// The anchored vertex (its position is fixed at the origin).
    anchor: usize,
    solver: SpdSolver,
}

impl Rebuilder {
    /// Factors `GᵀG` of the template with `anchor` removed.
    pub fn new(template: &Mesh, anchor: usize) -> Result<Self, FactorError> {
        let v = template.vertices_f64();
        let n = v.len();
        let edges: Vec<Matrix3x2<f64>> = template.triangles.iter().map(|&t| edge_matrix(&v, t)).collect();
        let index = |i: usize| unknown_index(i, anchor);
        let mut triplets = Vec::with_capacity(template.triangles.len() * 8);
        for tri in &template.triangles {
            let v1 = tri[0] as usize;
            for &vk in &tri[1..] {
                let vk = vk as usize;
                // Row: +1 at vk, −1 at v1.
                for (a, sa) in [(vk, 1.0), (v1, -1.0)] {
                    for (b, sb) in [(vk, 1.0), (v1, -1.0)] {
                        if let (Some(ia), Some(ib)) = (index(a), index(b)) {
                            triplets.push((ia, ib, sa * sb));
                        }
                    }
                }
            }
        }
        let solver = SpdSolver::new(n - 1, &triplets)?;
        Ok(Self { edges, triangles: template.triangles.clone(), vertex_count: n, anchor, solver })
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// Template edge matrices `X_t = [x_2 − x_1, x_3 − x_1]` `[T]` (m, 3 × 2).
    pub fn edges(&self) -> &[Matrix3x2<f64>] {
        &self.edges
    }

    /// Triangles `[T]` (vertex indices).
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Adds triangle `t`'s share of `Gᵀ vec(target)` to the per-vertex right-hand side
    /// `rhs` `[V]`: its two deformed edges `target` (3 × 2, m) pull vertex k by `+e_k`
    /// and the first vertex by `−e_k`.
    #[inline]
    pub fn scatter_edges(&self, t: usize, target: &Matrix3x2<f64>, rhs: &mut [Vector3<f64>]) {
        let tri = self.triangles[t];
        let v1 = tri[0] as usize;
        for k in 0..2 {
            let e = target.column(k).into_owned();
            rhs[tri[k + 1] as usize] += e;
            rhs[v1] -= e;
        }
    }

    /// Vertices `[V]` (m, anchor at the origin) solving `GᵀG y = rhs` for a per-vertex
    /// right-hand side `[V]` built by [`Rebuilder::scatter_edges`] (the anchor's row
    /// is dropped).
    pub fn solve_vertex_rhs(&self, rhs: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        self.solve_vertex_rhs_many(std::slice::from_ref(&rhs.to_vec())).pop().unwrap_or_default()
    }

    /// [`Rebuilder::solve_vertex_rhs`] for several right-hand sides `[M][V]` in one
    /// back-substitution (M × 3 columns).
    pub fn solve_vertex_rhs_many(&self, rhs: &[Vec<Vector3<f64>>]) -> Vec<Vec<Vector3<f64>>> {
        let n = self.vertex_count;
        let anchor = self.anchor;
        let mut b = Mat::<f64>::zeros(n - 1, 3 * rhs.len());
        for (m, r) in rhs.iter().enumerate() {
            for (i, v) in r.iter().enumerate() {
                if let Some(row) = unknown_index(i, anchor) {
                    for c in 0..3 {
                        b[(row, 3 * m + c)] = v[c];
                    }
                }
            }
        }
        self.solver.solve(&mut b);
        (0..rhs.len())
            .map(|m| {
                (0..n)
                    .map(|i| match unknown_index(i, anchor) {
                        Some(r) => Vector3::new(b[(r, 3 * m)], b[(r, 3 * m + 1)], b[(r, 3 * m + 2)]),
                        None => Vector3::zeros(),
                    })
                    .collect()
            })
            .collect()
    }

    /// Vertices `[V]` (m) best matching gradients `a` `[T]`, anchor vertex at the origin.
    pub fn rebuild(&self, a: &[Matrix3<f64>]) -> Vec<Vector3<f64>> {
        let mut rhs = vec![Vector3::zeros(); self.vertex_count];
        for (t, (x, a)) in self.edges.iter().zip(a).enumerate() {
            self.scatter_edges(t, &(a * x), &mut rhs);
        }
        self.solve_vertex_rhs(&rhs)
    }

    /// [`Self::rebuild`] of several gradient sets `[M][T]`: multi-RHS solves, one
    /// batch per thread.
    pub fn rebuild_many(&self, a: &[Vec<Matrix3<f64>>]) -> Vec<Vec<Vector3<f64>>> {
        let batch = a.len().div_ceil(rayon::current_num_threads().max(1)).max(1);
        a.par_chunks(batch)
            .flat_map_iter(|batch| {
                let rhs: Vec<Vec<Vector3<f64>>> = batch
                    .iter()
                    .map(|a| {
                        let mut rhs = vec![Vector3::zeros(); self.vertex_count];
                        for (t, (x, a)) in self.edges.iter().zip(a).enumerate() {
                            self.scatter_edges(t, &(a * x), &mut rhs);
                        }
                        rhs
                    })
                    .collect();
                self.solve_vertex_rhs_many(&rhs)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gradients::{GradientSolver, adjacent_triangles};

    /// A closed four-triangle mesh.
    fn tetrahedron() -> Mesh {
        Mesh::new(
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        )
        .expect("mesh")
    }

    #[test]
    fn rebuild_from_exact_gradients_recovers_the_mesh_up_to_translation() {
        let m = tetrahedron();
        // An affine deformation: every triangle's gradient is exactly L.
        let l = Matrix3::new(1.2, 0.1, 0.0, -0.2, 0.9, 0.3, 0.05, 0.0, 1.1);
        let y: Vec<Vector3<f64>> = m.vertices_f64().iter().map(|p| l * p + Vector3::new(0.4, 0.0, -1.0)).collect();
        let grads =
            GradientSolver::new(&m, &adjacent_triangles(&m.triangles), 1e-3, 0.0).expect("factor").solve(&y, None);
        let r = Rebuilder::new(&m, 0).expect("factor");
        let back = r.rebuild(&grads);
        let shift = y[0] - back[0];
        for (b, t) in back.iter().zip(&y) {
            assert!((b + shift - t).norm() < 1e-9);
        }
    }

    #[test]
    fn rebuilding_many_gradient_sets_at_once_matches_one_at_a_time() {
        let m = tetrahedron();
        let r = Rebuilder::new(&m, 2).expect("factor");
        // Five different (not mutually consistent) gradient sets.
        let sets: Vec<Vec<Matrix3<f64>>> = (0..5)
            .map(|s| {
                (0..4)
                    .map(|t| {
                        Matrix3::from_fn(|i, j| ((s * 7 + t * 3 + i * 2 + j) % 5) as f64 * 0.1 + (i == j) as u8 as f64)
                    })
                    .collect()
            })
            .collect();
        let many = r.rebuild_many(&sets);
        assert_eq!(many.len(), sets.len());
        for (set, got) in sets.iter().zip(&many) {
            let one = r.rebuild(set);
            assert_eq!(one.len(), got.len());
            for (a, b) in one.iter().zip(got) {
                assert!((a - b).norm() < 1e-12, "{a} vs {b}");
            }
        }
        // The sets differ, so their rebuilds do.
        assert!((many[0][0] - many[1][0]).norm() + (many[0][1] - many[1][1]).norm() > 1e-6);
    }
}
