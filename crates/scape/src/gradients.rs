//! Deformation gradients (Sumner & Popović 2004) with the smoothness regulariser of
//! the lecture notes, Eqs. 3.6–3.9 and 3.14.
//!
//! For triangle t with template corners `x_t,k` and deformed corners `y_t,k`, the
//! gradient `A_t` (3 × 3) maps template edges to deformed edges (Eq. 3.8):
//! `A_t [Δx_t,2, Δx_t,3] = [Δy_t,2, Δy_t,3]`. Two edges leave `A_t` under-determined
//! across the triangle's normal, so all gradients are solved at once with a
//! smoothness term between adjacent triangles (Eq. 3.9):
//! `argmin Σ_t Σ_k ‖A_t Δx_t,k − Δy_t,k‖² + w_s Σ_(t1,t2) adj ‖A_t1 − A_t2‖²_F`.
//! The problem splits into the three rows of A, which share one normal matrix that
//! depends only on the template: it is factored once.

use crate::sparse::{FactorError, SpdSolver};
use bodyshape_geometry::Mesh;
use faer::Mat;
use nalgebra::{Matrix3, Matrix3x2, Vector3};

/// Template edge matrix `[Δx_2, Δx_3]` (3 × 2, m) of triangle `t` (Eq. 3.8).
#[inline]
pub fn edge_matrix(v: &[Vector3<f64>], tri: [u32; 3]) -> Matrix3x2<f64> {
    let (a, b, c) = (v[tri[0] as usize], v[tri[1] as usize], v[tri[2] as usize]);
    Matrix3x2::from_columns(&[b - a, c - a])
}

/// Pairs of triangles that share an edge.
pub fn adjacent_triangles(triangles: &[[u32; 3]]) -> Vec<(u32, u32)> {
    let mut pairs: Vec<(u32, u32)> = bodyshape_geometry::topology::edge_triangles(triangles)
        .into_values()
        .filter(|t| t.len() == 2)
        .map(|t| (t[0].min(t[1]), t[0].max(t[1])))
        .collect();
    pairs.sort_unstable();
    pairs
}

/// Median template edge length (m): the notes' mesh resolution Ω.
pub fn median_edge_length(mesh: &Mesh) -> f64 {
    let v = mesh.vertices_f64();
    let mut lengths: Vec<f64> = bodyshape_geometry::topology::edge_triangles(&mesh.triangles)
        .keys()
        .map(|&(a, b)| (v[a as usize] - v[b as usize]).norm())
        .collect();
    lengths.sort_by(f64::total_cmp);
    lengths.get(lengths.len() / 2).copied().unwrap_or(0.0)
}

/// The factored system of Eq. 3.9 (or 3.14, with smoothing restricted to `pairs`
/// inside body parts) for one template.
#[derive(Debug)]
pub struct GradientSolver {
    /// Template edge matrices `[T]` (m).
    edges: Vec<Matrix3x2<f64>>,
    triangles: Vec<[u32; 3]>,
    solver: SpdSolver,
    /// Weight of the pull toward the identity (see [`IDENTITY_PRIOR`]).
    prior: f64,
}

/// A faint pull of every gradient toward the identity, relative to `w_s`, for
/// Eq. 3.14: `+ IDENTITY_PRIOR · w_s Σ_t ‖Q_t − I‖²_F`. Smoothing restricted to parts
/// leaves a part's lone triangle without a constraint across its normal; this fixes
/// it and is negligible elsewhere (10⁻³ of the smoothness weight).
pub const IDENTITY_PRIOR: f64 = 1e-3;

impl GradientSolver {
    /// Factors the normal matrix: per-triangle blocks `X_t X_tᵀ` plus `w_s` times the
    /// graph Laplacian of `pairs`, one 3 × 3 block per triangle (unknown index 3t + c).
    ///
    /// `identity_prior` adds `identity_prior · Σ_t ‖A_t − I‖²_F` (see [`IDENTITY_PRIOR`]);
    /// 0 leaves Eq. 3.9 as it is.
    pub fn new(
        template: &Mesh,
        pairs: &[(u32, u32)],
        smoothness: f64,
        identity_prior: f64,
    ) -> Result<Self, FactorError> {
        let v = template.vertices_f64();
        let edges: Vec<Matrix3x2<f64>> = template.triangles.iter().map(|&t| edge_matrix(&v, t)).collect();
        let t_count = edges.len();
        let mut triplets = Vec::with_capacity(t_count * 9 + pairs.len() * 12);
        let prior = identity_prior;
        for (t, x) in edges.iter().enumerate() {
            let xxt = x * x.transpose();
            for r in 0..3 {
                for c in 0..3 {
                    triplets.push((3 * t + r, 3 * t + c, xxt[(r, c)] + if r == c { prior } else { 0.0 }));
                }
            }
        }
        for &(a, b) in pairs {
            let (a, b) = (a as usize, b as usize);
            for c in 0..3 {
                triplets.push((3 * a + c, 3 * a + c, smoothness));
                triplets.push((3 * b + c, 3 * b + c, smoothness));
                triplets.push((3 * a + c, 3 * b + c, -smoothness));
                triplets.push((3 * b + c, 3 * a + c, -smoothness));
            }
        }
        let solver = SpdSolver::new(3 * t_count, &triplets)?;
        Ok(Self { edges, triangles: template.triangles.clone(), solver, prior })
    }

    /// Gradients `[T]` of deformed vertices `y` (m). `pre_rotation`, if given, is a
    /// rotation per triangle applied inversely to the deformed edges first: with
    /// `R_p[t]` it solves Eq. 3.14 for `Q_t` (`‖R Q Δx − Δy‖ = ‖Q Δx − Rᵀ Δy‖`).
    pub fn solve(&self, y: &[Vector3<f64>], pre_rotation: Option<&[Matrix3<f64>]>) -> Vec<Matrix3<f64>> {
        let t_count = self.edges.len();
        let mut rhs = Mat::<f64>::zeros(3 * t_count, 3);
        for (t, (x, tri)) in self.edges.iter().zip(&self.triangles).enumerate() {
            let mut yt = edge_matrix(y, *tri);
            if let Some(r) = pre_rotation {
                yt = r[t].transpose() * yt;
            }
            // Row r of A: (X Xᵀ) a_r = X (row r of Y)ᵀ.
            let b = x * yt.transpose(); // 3 × 3: column r is X · Y[r, :]ᵀ
            for r in 0..3 {
                for c in 0..3 {
                    rhs[(3 * t + c, r)] = b[(c, r)] + if r == c { self.prior } else { 0.0 };
                }
            }
        }
        self.solver.solve(&mut rhs);
        (0..t_count).map(|t| Matrix3::from_fn(|r, c| rhs[(3 * t + c, r)])).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> Mesh {
        Mesh::new(
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        )
        .expect("tetrahedron")
    }

    #[test]
    fn gradients_of_a_rotated_mesh_are_that_rotation() {
        let m = tetra();
        let solver = GradientSolver::new(&m, &adjacent_triangles(&m.triangles), 1e-3, 0.0).expect("factor");
        let r = nalgebra::Rotation3::from_euler_angles(0.3, -0.5, 1.2).into_inner();
        let y: Vec<Vector3<f64>> = m.vertices_f64().iter().map(|p| r * p + Vector3::new(1.0, 2.0, 3.0)).collect();
        for a in solver.solve(&y, None) {
            assert!((a - r).norm() < 1e-9, "{a}");
        }
        // With the rotation given as pre-rotation, Q is the identity.
        let rs = vec![r; m.triangles.len()];
        for q in solver.solve(&y, Some(&rs)) {
            assert!((q - Matrix3::identity()).norm() < 1e-9);
        }
    }
}
