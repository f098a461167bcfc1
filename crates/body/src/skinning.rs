//! Skinning: rigid, linear blend (LBS) and dual quaternion (DQS, Kavan et al. 2008).
//!
//! All three map rest-pose vertices `v_i` (m, world) to posed ones with the joint
//! transforms `M_j = F_j A_j⁻¹` of [`crate::Skeleton::skinning_transforms`]:
//! - rigid: `v̂_i = M_{j(i)} v_i` with `j(i)` the vertex's dominant joint;
//! - LBS: `v̂_i = (Σ_j w_ji M_j) v_i`;
//! - DQS: `v̂_i = DLB(Σ_j w_ji q̂_j) v_i`, with `q̂_j` the unit dual quaternion of
//!   `M_j`, signs aligned to the vertex's dominant joint (antipodality fix).

use bodyshape_geometry::DualQuat;
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use std::str::FromStr;

/// Which skinning method to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Skinning {
    Rigid,
    Lbs,
    Dqs,
}

impl FromStr for Skinning {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "rigid" => Ok(Self::Rigid),
            "lbs" | "linear" => Ok(Self::Lbs),
            "dqs" | "dual-quaternion" => Ok(Self::Dqs),
            _ => Err(format!("unknown skinning '{s}' (expected rigid, lbs or dqs)")),
        }
    }
}

/// Sparse, convex skinning weights: for vertex `i`, the entries
/// `offsets[i]..offsets[i+1]` of `joints` / `weights`, sorted by decreasing weight,
/// non-negative and summing to 1.
#[derive(Clone, Debug, PartialEq)]
pub struct SkinWeights {
    pub offsets: Vec<u32>,
    pub joints: Vec<u16>,
    pub weights: Vec<f32>,
}

impl SkinWeights {
    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// `(joint, weight)` pairs of vertex `i`, heaviest first.
    #[inline]
    pub fn of(&self, i: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let (a, b) = (self.offsets[i] as usize, self.offsets[i + 1] as usize);
        self.joints[a..b].iter().zip(&self.weights[a..b]).map(|(&j, &w)| (j as usize, w as f64))
    }

    /// The dominant (heaviest) joint of vertex `i`: its body part.
    #[inline]
    pub fn dominant(&self, i: usize) -> usize {
        self.joints[self.offsets[i] as usize] as usize
    }

    /// Builds weights from per-vertex `(joint, weight)` lists: drops entries below
    /// `min_weight`, sorts heaviest first and renormalises to sum 1.
    pub fn from_lists(lists: &[Vec<(usize, f64)>], min_weight: f64) -> Result<Self, String> {
        let mut offsets = vec![0u32];
        let mut joints = Vec::new();
        let mut weights = Vec::new();
        for (i, list) in lists.iter().enumerate() {
            let mut l: Vec<(usize, f64)> = list.iter().copied().filter(|&(_, w)| w >= min_weight).collect();
            l.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            let sum: f64 = l.iter().map(|x| x.1).sum();
            if l.is_empty() || sum <= 0.0 {
                return Err(format!("vertex {i} has no skinning weight"));
            }
            for (j, w) in l {
                joints.push(j as u16);
                weights.push((w / sum) as f32);
            }
            offsets.push(joints.len() as u32);
        }
        Ok(Self { offsets, joints, weights })
    }
}

/// Skins rest vertices `rest` `[V]` (m) with joint transforms `transforms` `[J]`.
pub fn skin(
    rest: &[Vector3<f64>],
    weights: &SkinWeights,
    transforms: &[Isometry3<f64>],
    method: Skinning,
) -> Vec<Vector3<f64>> {
    match method {
        Skinning::Rigid => skin_rigid(rest, weights, transforms),
        Skinning::Lbs => skin_lbs(rest, weights, transforms),
        Skinning::Dqs => skin_dqs(rest, weights, transforms),
    }
}

/// Rigid skinning: each vertex follows its dominant joint.
pub fn skin_rigid(rest: &[Vector3<f64>], weights: &SkinWeights, transforms: &[Isometry3<f64>]) -> Vec<Vector3<f64>> {
    rest.iter().enumerate().map(|(i, v)| (transforms[weights.dominant(i)] * Point3::from(*v)).coords).collect()
}

/// Linear blend skinning: `v̂ = (Σ_j w_j M_j) v`.
pub fn skin_lbs(rest: &[Vector3<f64>], weights: &SkinWeights, transforms: &[Isometry3<f64>]) -> Vec<Vector3<f64>> {
    let mats: Vec<(Matrix3<f64>, Vector3<f64>)> =
        transforms.iter().map(|m| (m.rotation.to_rotation_matrix().into_inner(), m.translation.vector)).collect();
    rest.iter()
        .enumerate()
        .map(|(i, v)| {
            let mut r = Matrix3::zeros();
            let mut t = Vector3::zeros();
            let mut sum = 0.0;
            for (j, w) in weights.of(i) {
                r += mats[j].0 * w;
                t += mats[j].1 * w;
                sum += w;
            }
            // Weights are stored as f32: renormalise in f64 so the rest pose is exact.
            (r * v + t) / sum
        })
        .collect()
}

/// Dual quaternion skinning (Kavan et al. 2008, dual quaternion linear blending).
pub fn skin_dqs(rest: &[Vector3<f64>], weights: &SkinWeights, transforms: &[Isometry3<f64>]) -> Vec<Vector3<f64>> {
    let dqs: Vec<DualQuat> = transforms.iter().map(DualQuat::from_isometry).collect();
    rest.iter()
        .enumerate()
        .map(|(i, v)| {
            let pivot = dqs[weights.dominant(i)].real;
            let mut acc = DualQuat::zero();
            for (j, w) in weights.of(i) {
                dqs[j].accumulate_into(w, &pivot, &mut acc);
            }
            match acc.to_rotation_translation() {
                Some((r, t)) => r * v + t,
                None => *v,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn weights_from_lists_are_convex_and_sorted() {
        let w = SkinWeights::from_lists(&[vec![(0, 0.2), (1, 0.6), (2, 1e-6)], vec![(1, 3.0)]], 1e-4).expect("valid");
        let v0: Vec<_> = w.of(0).collect();
        assert_eq!(v0.len(), 2);
        assert_eq!(v0[0].0, 1);
        assert!((v0.iter().map(|x| x.1).sum::<f64>() - 1.0).abs() < 1e-6);
        assert_eq!(w.dominant(1), 1);
        assert!(SkinWeights::from_lists(&[vec![]], 1e-4).is_err());
    }

    #[test]
    fn all_methods_agree_for_a_single_rigid_transform() {
        let iso =
            Isometry3::from_parts(Translation3::new(0.1, -0.2, 0.3), UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1));
        let w = SkinWeights::from_lists(&[vec![(0, 0.5), (1, 0.5)]], 0.0).expect("valid");
        let rest = [Vector3::new(0.4, 0.5, -0.6)];
        let expect = (iso * Point3::from(rest[0])).coords;
        for m in [Skinning::Rigid, Skinning::Lbs, Skinning::Dqs] {
            let out = skin(&rest, &w, &[iso, iso], m);
            assert!((out[0] - expect).norm() < 1e-12, "{m:?}");
        }
    }
}
