//! The pose-dependent deformation model (Anguelov et al. 2005; notes after Eq. 3.14):
//! `Q_t(θ)` linear in the relative rotations of the joints that drive triangle t,
//! `vec(Q_t) = vec(I) + W_t f_t(θ)`.
//!
//! Under skinning a triangle deforms non-rigidly only through the joints whose
//! weights it carries; a triangle wholly weighted to its own part moves rigidly and
//! keeps `Q_t = I`. So each triangle's drivers are the joints other than its part
//! with skinning weight ≥ [`MIN_DRIVING_WEIGHT`] on one of its vertices (the parent
//! part's influence is the part's own joint rotation `T_p`). `Q(rest) = I` exactly.

use crate::parts::part_rotations;
use bodyshape_body::{BodyModel, Skeleton};
use nalgebra::{DMatrix, Matrix3, Vector3};
use std::collections::HashMap;

/// Features per driving joint.
pub const FEATURES_PER_JOINT: usize = 6;

/// Skinning weight from which a joint counts as driving a triangle.
pub const MIN_DRIVING_WEIGHT: f64 = 0.02;

/// Features `[6]` of a rotation `rel` relative to a part: `sin θ · axis` (the
/// antisymmetric part of R) and `diag(R − I)` (the `1 − cos θ` terms).
#[inline]
pub fn rotation_features(rel: &Matrix3<f64>) -> [f64; FEATURES_PER_JOINT] {
    [
        rel[(2, 1)] - rel[(1, 2)],
        rel[(0, 2)] - rel[(2, 0)],
        rel[(1, 0)] - rel[(0, 1)],
        rel[(0, 0)] - 1.0,
        rel[(1, 1)] - 1.0,
        rel[(2, 2)] - 1.0,
    ]
}

/// Rotation of driver `d` relative to part `p`: the part's own joint rotation `T_p`
/// when `d = p`, else `R_pᵀ R_d` from the global part rotations.
#[inline]
fn relative_rotation(p: usize, d: usize, global: &[Matrix3<f64>], local: &[Matrix3<f64>]) -> Matrix3<f64> {
    if d == p { local[p] } else { global[p].transpose() * global[d] }
}

/// Rings of same-part neighbours whose drivers a triangle also takes: Eq. 3.14's
/// smoothing spreads each joint's effect a little beyond the vertices it weights.
pub const DRIVER_RINGS: usize = 3;

/// Drivers of every triangle `[T]`: its own ([`own_drivers`]) and those of the
/// same-part triangles within [`DRIVER_RINGS`] edge-adjacent steps.
pub fn triangle_drivers(body: &BodyModel, parts: &[u16]) -> Vec<Vec<u8>> {
    let mut drivers: Vec<Vec<u8>> = (0..parts.len()).map(|t| own_drivers(body, parts, t)).collect();
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); parts.len()];
    for (a, b) in crate::gradients::adjacent_triangles(&body.template.triangles) {
        if parts[a as usize] == parts[b as usize] {
            neighbours[a as usize].push(b);
            neighbours[b as usize].push(a);
        }
    }
    for _ in 0..DRIVER_RINGS {
        let next: Vec<Vec<u8>> = (0..parts.len())
            .map(|t| {
                let mut d = drivers[t].clone();
                for &n in &neighbours[t] {
                    d.extend_from_slice(&drivers[n as usize]);
                }
                d.sort_unstable();
                d.dedup();
                d
            })
            .collect();
        drivers = next;
    }
    drivers
}

/// Joints driving triangle t through its own vertices' weights (sorted).
pub fn own_drivers(body: &BodyModel, parts: &[u16], t: usize) -> Vec<u8> {
    let p = parts[t] as usize;
    let parent = body.skeleton.parents[p];
    let mut d: Vec<u8> = Vec::new();
    for &v in &body.template.triangles[t] {
        for (j, w) in body.skin.of(v as usize) {
            if w >= MIN_DRIVING_WEIGHT && j != p {
                d.push(if Some(j) == parent { p as u8 } else { j as u8 });
            }
        }
    }
    d.sort_unstable();
    d.dedup();
    d
}

/// Per-triangle linear maps from pose features to `vec(Q_t) − vec(I)` (row-major 3 × 3).
#[derive(Clone, Debug, PartialEq)]
pub struct PoseSpace {
    /// The skeleton's parents, for global rotations.
    pub parents: Vec<Option<usize>>,
    /// Part of each triangle `[T]`.
    pub parts: Vec<u16>,
    /// Drivers of each triangle `[T][·]` ([`triangle_drivers`]).
    pub drivers: Vec<Vec<u8>>,
    /// `W_t` `[T]`, each 9 × (6·|drivers|) row-major, f32 (empty for rigid triangles).
    pub weights: Vec<Vec<f32>>,
}

impl PoseSpace {
    /// The pose space with `Q = I` everywhere (rigid parts only).
    pub fn identity(body: &BodyModel, parts: &[u16]) -> Self {
        let drivers = triangle_drivers(body, parts);
        let weights = drivers.iter().map(|d| vec![0.0f32; 9 * FEATURES_PER_JOINT * d.len()]).collect();
        Self { parents: body.skeleton.parents.clone(), parts: parts.to_vec(), drivers, weights }
    }

    /// Global and local rotation matrices `[J]` of a pose's axis-angles.
    fn rotations(&self, axis_angle: &[Vector3<f64>]) -> (Vec<Matrix3<f64>>, Vec<Matrix3<f64>>) {
        let skeleton = Skeleton { names: vec![String::new(); self.parents.len()], parents: self.parents.clone() };
        let q: Vec<nalgebra::UnitQuaternion<f64>> =
            axis_angle.iter().map(|a| nalgebra::UnitQuaternion::from_scaled_axis(*a)).collect();
        let local = q.iter().map(|x| x.to_rotation_matrix().into_inner()).collect();
        (part_rotations(&skeleton, &q), local)
    }

    /// Features of every (part, driver) pair `[J·J][6]` for a pose (row p·J + d).
    pub fn pair_features(&self, axis_angle: &[Vector3<f64>]) -> Vec<[f64; FEATURES_PER_JOINT]> {
        let (global, local) = self.rotations(axis_angle);
        let n = self.parents.len();
        (0..n * n).map(|k| rotation_features(&relative_rotation(k / n, k % n, &global, &local))).collect()
    }

    /// Feature vector `f_t(θ)` of triangle t from the pair table.
    fn triangle_features(&self, t: usize, table: &[[f64; FEATURES_PER_JOINT]]) -> Vec<f64> {
        let n = self.parents.len();
        let p = self.parts[t] as usize;
        self.drivers[t].iter().flat_map(|&d| table[p * n + d as usize]).collect()
    }

    /// Fits `W_t` by ridge regression over examples, one normal matrix per distinct
    /// (part, drivers): `argmin Σ_e ‖W f_e − (vec(Q_t^e) − vec(I))‖² + λ ‖W‖²`.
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
        let tables: Vec<Vec<[f64; FEATURES_PER_JOINT]>> = axis_angles.iter().map(|a| space.pair_features(a)).collect();
        let mut groups: HashMap<(u16, Vec<u8>), Vec<usize>> = HashMap::new();
        for t in 0..parts.len() {
            if !space.drivers[t].is_empty() {
                groups.entry((parts[t], space.drivers[t].clone())).or_default().push(t);
            }
        }
        for triangles in groups.values() {
            let t0 = triangles[0];
            let n = FEATURES_PER_JOINT * space.drivers[t0].len();
            let mut x = DMatrix::<f64>::zeros(examples, n);
            for (e, table) in tables.iter().enumerate() {
                for (k, v) in space.triangle_features(t0, table).into_iter().enumerate() {
                    x[(e, k)] = v;
                }
            }
            let mut gram = x.transpose() * &x;
            for k in 0..n {
                gram[(k, k)] += ridge;
            }
            let Some(inv) = gram.try_inverse() else { continue };
            let solve = &inv * x.transpose(); // n × E
            for &t in triangles {
                for d in 0..9 {
                    let identity = if d % 4 == 0 { 1.0 } else { 0.0 };
                    let y =
                        nalgebra::DVector::from_iterator(examples, q.iter().map(|qe| qe[t][(d / 3, d % 3)] - identity));
                    let w = &solve * y;
                    for k in 0..n {
                        space.weights[t][d * n + k] = w[k] as f32;
                    }
                }
            }
        }
        space
    }

    /// `Q_t(θ)` `[T]` for a pose's axis-angles `[J]` (rad).
    pub fn q(&self, axis_angle: &[Vector3<f64>]) -> Vec<Matrix3<f64>> {
        let table = self.pair_features(axis_angle);
        (0..self.parts.len())
            .map(|t| {
                let f = self.triangle_features(t, &table);
                let n = f.len();
                let mut m = Matrix3::identity();
                if n > 0 {
                    for (d, row) in self.weights[t].chunks_exact(n).enumerate() {
                        m[(d / 3, d % 3)] += row.iter().zip(&f).map(|(&a, &b)| a as f64 * b).sum::<f64>();
                    }
                }
                m
            })
            .collect()
    }
}
