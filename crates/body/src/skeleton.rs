//! The joint tree and its frames (lecture notes, "Skeleton in reference posture").
//!
//! Rest frames are world-aligned (as in SMPL): joint j's rest frame is
//! `A_j = R_0 ··· R_p(j) R_j`, where each relative frame `R_j` is a pure translation
//! by the bone offset `J_j − J_p(j)`, so `A_j = [I | J_j]`. A pose gives each joint a
//! rotation `T_j` about its own origin, expressed in these world-aligned axes, and the
//! posed frame is `F_j = R_0 T_0 ··· R_p(j) T_p(j) R_j T_j`. Skinning uses the joint
//! transforms `M_j = F_j A_j⁻¹`, which are the identity in the rest pose.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// A joint tree: names and parents, parents listed before their children.
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    pub names: Vec<String>,
    /// `parents[j]` is `None` only for the root (joint 0).
    pub parents: Vec<Option<usize>>,
}

impl Skeleton {
    /// Number of joints.
    pub fn len(&self) -> usize {
        self.names.len()
    }
    /// True when there are no joints.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
    /// Index of the joint called `name`.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
    /// Children of joint `j`.
    pub fn children(&self, j: usize) -> Vec<usize> {
        (0..self.len()).filter(|&c| self.parents[c] == Some(j)).collect()
    }

    /// Rest frames `A_j` `[J]` for rest joint positions `joints` `[J]` (m, world).
    pub fn rest_frames(&self, joints: &[Vector3<f64>]) -> Vec<Isometry3<f64>> {
        joints.iter().map(|j| Isometry3::from_parts(Translation3::from(*j), UnitQuaternion::identity())).collect()
    }

    /// Posed frames `F_j = F_p(j) · R_j · T_j` `[J]` (m, world).
    ///
    /// `joints`: rest joint positions `[J]` (m); `rotations`: `T_j` `[J]` in world-aligned
    /// rest axes; `root_translation`: added to the root's position (m).
    pub fn posed_frames(
        &self,
        joints: &[Vector3<f64>],
        rotations: &[UnitQuaternion<f64>],
        root_translation: Vector3<f64>,
    ) -> Vec<Isometry3<f64>> {
        let mut frames: Vec<Isometry3<f64>> = Vec::with_capacity(self.len());
        for j in 0..self.len() {
            let local_rotation = Isometry3::from_parts(Translation3::identity(), rotations[j]);
            let frame = match self.parents[j] {
                None => {
                    Isometry3::from_parts(Translation3::from(joints[j] + root_translation), UnitQuaternion::identity())
                        * local_rotation
                }
                Some(p) => {
                    let offset =
                        Isometry3::from_parts(Translation3::from(joints[j] - joints[p]), UnitQuaternion::identity());
                    frames[p] * offset * local_rotation
                }
            };
            frames.push(frame);
        }
        frames
    }

    /// Skinning transforms `M_j = F_j A_j⁻¹` `[J]`: rest-pose world → posed world.
    pub fn skinning_transforms(
        &self,
        joints: &[Vector3<f64>],
        rotations: &[UnitQuaternion<f64>],
        root_translation: Vector3<f64>,
    ) -> Vec<Isometry3<f64>> {
        let posed = self.posed_frames(joints, rotations, root_translation);
        posed.iter().zip(joints).map(|(f, j)| f * Translation3::from(-*j)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain() -> (Skeleton, Vec<Vector3<f64>>) {
        let s = Skeleton { names: vec!["root".into(), "a".into(), "b".into()], parents: vec![None, Some(0), Some(1)] };
        let j = vec![Vector3::zeros(), Vector3::new(1.0, 0.0, 0.0), Vector3::new(2.0, 0.0, 0.0)];
        (s, j)
    }

    #[test]
    fn rest_pose_transforms_are_identity_and_rotation_propagates() {
        let (s, j) = chain();
        let id = vec![UnitQuaternion::identity(); 3];
        for m in s.skinning_transforms(&j, &id, Vector3::zeros()) {
            assert!((m.to_homogeneous() - nalgebra::Matrix4::identity()).norm() < 1e-15);
        }
        // F_j = A_j when every T_j is the identity (the notes' remark).
        let frames = s.posed_frames(&j, &id, Vector3::zeros());
        for (f, a) in frames.iter().zip(s.rest_frames(&j)) {
            assert!((f.to_homogeneous() - a.to_homogeneous()).norm() < 1e-15);
        }
        // A 90° turn about z at joint a moves b from (2,0,0) to (1,1,0).
        let mut rot = id.clone();
        rot[1] = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        let f = s.posed_frames(&j, &rot, Vector3::zeros());
        assert!((f[2].translation.vector - Vector3::new(1.0, 1.0, 0.0)).norm() < 1e-12);
        assert_eq!(s.children(0), vec![1]);
    }
}
