//! The pose-dependent deformation model: `Q_t(θ)` linear in the relative rotations
//! of the joints adjacent to the triangle's part (Anguelov et al. 2005; notes after
//! Eq. 3.14): `vec(Q_t) = W_t f_p(θ)`, `f_p = [axis-angle of each adjacent joint; 1]`.

use crate::parts::{adjacent_joints, part_rotations};
use bodyshape_body::{BodyModel, Skeleton};
use nalgebra::{DMatrix, Matrix3, Vector3};

/// Features per adjacent joint.
pub const FEATURES_PER_JOINT: usize = 6;

/// Skinning weight from which a joint counts as driving a part.
pub const MIN_DRIVING_WEIGHT: f64 = 0.1;

/// Feature vector `f_p(θ)` of part p: for each driving joint j the entries of its
/// rotation relative to the part minus the identity, `vec(R_rel − I)` (row-major;
/// linear in the rotation, unlike the angle), then 1. `R_rel` is the joint's own
/// relative rotation `T_p` for j = p, else `R_pᵀ R_j` from the global rotations.
pub fn pose_features(part: usize, adjacent: &[usize], global: &[Matrix3<f64>], local: &[Matrix3<f64>]) -> Vec<f64> {
    let mut f = Vec::with_capacity(FEATURES_PER_JOINT * adjacent.len() + 1);
    for &j in adjacent {
        let rel = if j == part { local[j] } else { global[part].transpose() * global[j] };
        // sin θ · axis (antisymmetric part of R) and the diagonal of R − I (1 − cos θ terms).
        f.extend_from_slice(&[
            rel[(2, 1)] - rel[(1, 2)],
            rel[(0, 2)] - rel[(2, 0)],
            rel[(1, 0)] - rel[(0, 1)],
            rel[(0, 0)] - 1.0,
            rel[(1, 1)] - 1.0,
            rel[(2, 2)] - 1.0,
        ]);
    }
    f.push(1.0);
    f
}

/// Per-triangle linear maps from pose features to `vec(Q_t)` (row-major 3 × 3).
#[derive(Clone, Debug, PartialEq)]
pub struct PoseSpace {
    /// Driving joints of each part `[J][·]` ([`adjacent_joints`]).
    pub adjacent: Vec<Vec<usize>>,
    /// The skeleton's parents, for global rotations.
    pub parents: Vec<Option<usize>>,
    /// `W_t` `[T]`, each 9 × (9·|adjacent| + 1) row-major, f32.
    pub weights: Vec<Vec<f32>>,
}

impl PoseSpace {
    /// The pose space with `Q = I` everywhere (rigid parts only).
    pub fn identity(body: &BodyModel, parts: &[u16]) -> Self {
        let adjacent: Vec<Vec<usize>> =
            (0..body.skeleton.len()).map(|p| adjacent_joints(body, parts, p, MIN_DRIVING_WEIGHT)).collect();
        let weights = parts
            .iter()
            .map(|&p| {
                let f = FEATURES_PER_JOINT * adjacent[p as usize].len() + 1;
                let mut w = vec![0.0f32; 9 * f];
                for d in 0..3 {
                    w[(d * 3 + d) * f + f - 1] = 1.0;
                }
                w
            })
            .collect();
        Self { adjacent, parents: body.skeleton.parents.clone(), weights }
    }

    /// Global and local rotation matrices `[J]` of a pose's axis-angles.
    fn rotations(&self, axis_angle: &[Vector3<f64>]) -> (Vec<Matrix3<f64>>, Vec<Matrix3<f64>>) {
        let skeleton = Skeleton { names: vec![String::new(); self.parents.len()], parents: self.parents.clone() };
        let q: Vec<nalgebra::UnitQuaternion<f64>> =
            axis_angle.iter().map(|a| nalgebra::UnitQuaternion::from_scaled_axis(*a)).collect();
        let local = q.iter().map(|x| x.to_rotation_matrix().into_inner()).collect();
        (part_rotations(&skeleton, &q), local)
    }

    /// Fits `W_t` by ridge regression over examples, per part (triangles of a part
    /// share the features): the bias is fixed to the identity, so `Q(rest) = I`
    /// exactly (in the rest pose the body is the template), and the feature weights
    /// solve `argmin Σ_e ‖W f_e − (vec(Q_t^e) − vec(I))‖² + λ ‖W‖²`.
    ///
    /// `axis_angles[e]`: the pose of example e; `q[e][t]`: its `Q_t` (Eq. 3.14).
    pub fn fit(
        body: &BodyModel,
        parts: &[u16],
        axis_angles: &[Vec<Vector3<f64>>],
        q: &[Vec<Matrix3<f64>>],
        ridge: f64,
    ) -> Self {
        let mut space = Self::identity(body, parts);
        let examples = axis_angles.len();
        let rotations: Vec<_> = axis_angles.iter().map(|a| space.rotations(a)).collect();
        for p in 0..body.skeleton.len() {
            let adj = &space.adjacent[p];
            let f = FEATURES_PER_JOINT * adj.len() + 1;
            let n = f - 1; // features without the bias
            if n == 0 {
                continue;
            }
            let mut x = DMatrix::<f64>::zeros(examples, n);
            for (e, (global, local)) in rotations.iter().enumerate() {
                for (k, v) in pose_features(p, adj, global, local).into_iter().take(n).enumerate() {
                    x[(e, k)] = v;
                }
            }
            let mut gram = x.transpose() * &x;
            for k in 0..n {
                gram[(k, k)] += ridge;
            }
            let Some(inv) = gram.try_inverse() else { continue };
            let solve = &inv * x.transpose(); // n × E
            for t in (0..parts.len()).filter(|&t| parts[t] as usize == p) {
                for d in 0..9 {
                    let identity = if d % 4 == 0 { 1.0 } else { 0.0 };
                    let y =
                        nalgebra::DVector::from_iterator(examples, q.iter().map(|qe| qe[t][(d / 3, d % 3)] - identity));
                    let w = &solve * y;
                    for k in 0..n {
                        space.weights[t][d * f + k] = w[k] as f32;
                    }
                    space.weights[t][d * f + n] = identity as f32;
                }
            }
        }
        space
    }

    /// Feature vectors `f_p(θ)` `[J]` of every part for a pose's axis-angles (rad).
    pub fn features(&self, axis_angle: &[Vector3<f64>]) -> Vec<Vec<f64>> {
        let (global, local) = self.rotations(axis_angle);
        self.adjacent.iter().enumerate().map(|(p, adj)| pose_features(p, adj, &global, &local)).collect()
    }

    /// `Q_t(θ)` `[T]` for a pose's axis-angles `[J]` (rad).
    pub fn q(&self, parts: &[u16], axis_angle: &[Vector3<f64>]) -> Vec<Matrix3<f64>> {
        let features = self.features(axis_angle);
        let features: Vec<Vec<f32>> = features.iter().map(|f| f.iter().map(|&x| x as f32).collect()).collect();
        parts
            .iter()
            .zip(&self.weights)
            .map(|(&p, w)| {
                let f = &features[p as usize];
                let n = f.len();
                let mut m = [0.0f32; 9];
                for (d, row) in w.chunks_exact(n).enumerate() {
                    m[d] = row.iter().zip(f).map(|(&a, &b)| a * b).sum();
                }
                Matrix3::from_fn(|r, c| m[3 * r + c] as f64)
            })
            .collect()
    }
}
