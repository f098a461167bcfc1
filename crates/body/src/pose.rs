//! Pose parameters and the named pose library.
//!
//! A [`Pose`] gives every joint a rotation `T_j` (axis-angle, rad, in the
//! world-aligned rest axes of [`crate::skeleton`]) and the root a translation (m).
//! Named poses are built against a body's rest joints, so "arms 45° down" holds
//! for every body shape.

use crate::skeleton::Skeleton;
use nalgebra::{UnitQuaternion, Vector3};
use std::f64::consts::PI;

/// Joint rotations and root translation.
#[derive(Clone, Debug, PartialEq)]
pub struct Pose {
    /// Axis-angle `[J]` (rad), world-aligned rest axes.
    pub axis_angle: Vec<Vector3<f64>>,
    /// Root translation (m, world).
    pub root_translation: Vector3<f64>,
}

/// The names [`Pose::named`] knows.
pub const POSE_NAMES: [&str; 7] = ["rest", "a-pose", "t-pose", "walk", "sit", "wave", "arms-forward"];

impl Pose {
    /// The rest pose of a skeleton with `joint_count` joints.
    pub fn rest(joint_count: usize) -> Self {
        Self { axis_angle: vec![Vector3::zeros(); joint_count], root_translation: Vector3::zeros() }
    }

    /// Joint rotations as unit quaternions `[J]`.
    pub fn rotations(&self) -> Vec<UnitQuaternion<f64>> {
        self.axis_angle.iter().map(|r| UnitQuaternion::from_scaled_axis(*r)).collect()
    }

    /// Composes `extra` (applied after the current rotation, same axes) into joint `j`.
    pub fn rotate(&mut self, j: usize, extra: UnitQuaternion<f64>) {
        let q = UnitQuaternion::from_scaled_axis(self.axis_angle[j]);
        self.axis_angle[j] = (q * extra).scaled_axis();
    }

    /// The mirror image of this pose in the body's sagittal plane (world x ↦ −x):
    /// each `_l` joint takes its `_r` partner's rotation and back, a rotation `R`
    /// becomes `M R M` with `M = diag(−1, 1, 1)` (axis-angle `(x, y, z) ↦ (x, −y, −z)`),
    /// and the root moves to `x ↦ −x`. `rest_root`: the root's rest position (m,
    /// world); for a body symmetric about x = 0 the result poses the mirrored body.
    ///
    /// Errors when a `_l` joint has no `_r` partner (or back).
    pub fn mirrored(&self, skeleton: &Skeleton, rest_root: Vector3<f64>) -> Result<Self, String> {
        let partners = sagittal_partners(skeleton)?;
        let reflect = |r: &Vector3<f64>| Vector3::new(r.x, -r.y, -r.z);
        let axis_angle = partners.iter().map(|&p| reflect(&self.axis_angle[p])).collect();
        let t = self.root_translation;
        // The posed root p = rest_root + t maps to −p.x; the mirrored rest root is the same point.
        let root_translation = Vector3::new(-t.x - 2.0 * rest_root.x, t.y, t.z);
        Ok(Self { axis_angle, root_translation })
    }
}

/// For each joint, its mirror partner in the sagittal plane: `name_l` ↔ `name_r`,
/// every other joint itself `[J]`.
pub fn sagittal_partners(skeleton: &Skeleton) -> Result<Vec<usize>, String> {
    skeleton
        .names
        .iter()
        .enumerate()
        .map(|(j, name)| {
            let partner = if let Some(stem) = name.strip_suffix("_l") {
                format!("{stem}_r")
            } else if let Some(stem) = name.strip_suffix("_r") {
                format!("{stem}_l")
            } else {
                return Ok(j);
            };
            skeleton.index(&partner).ok_or_else(|| format!("joint '{name}' has no mirror partner '{partner}'"))
        })
        .collect()
}

impl Pose {
    /// A named pose of [`POSE_NAMES`] for a body with rest joints `joints` (m).
    pub fn named(name: &str, skeleton: &Skeleton, joints: &[Vector3<f64>]) -> Result<Self, String> {
        let mut pose = Self::rest(skeleton.len());
        let j = |n: &str| skeleton.index(n).ok_or_else(|| format!("skeleton has no joint '{n}'"));
        let deg = PI / 180.0;
        let x = Vector3::x_axis();
        let arms_down = |pose: &mut Pose, below_horizontal: f64| {
            set_arms_below_horizontal(pose, skeleton, joints, below_horizontal)
        };
        match name {
            "rest" => {}
            "a-pose" => arms_down(&mut pose, 45.0 * deg)?,
            "t-pose" => arms_down(&mut pose, 0.0)?,
            "walk" => {
                arms_down(&mut pose, 70.0 * deg)?;
                pose.rotate(j("hip_l")?, UnitQuaternion::from_axis_angle(&x, -22.0 * deg));
                pose.rotate(j("hip_r")?, UnitQuaternion::from_axis_angle(&x, 15.0 * deg));
                pose.rotate(j("knee_l")?, UnitQuaternion::from_axis_angle(&x, 12.0 * deg));
                pose.rotate(j("knee_r")?, UnitQuaternion::from_axis_angle(&x, 25.0 * deg));
                pose.rotate(j("shoulder_l")?, UnitQuaternion::from_axis_angle(&x, 18.0 * deg));
                pose.rotate(j("shoulder_r")?, UnitQuaternion::from_axis_angle(&x, -18.0 * deg));
                pose.rotate(j("elbow_r")?, UnitQuaternion::from_axis_angle(&x, -20.0 * deg));
            }
            "sit" => {
                arms_down(&mut pose, 75.0 * deg)?;
                for side in ["l", "r"] {
                    pose.rotate(j(&format!("hip_{side}"))?, UnitQuaternion::from_axis_angle(&x, -90.0 * deg));
                    pose.rotate(j(&format!("knee_{side}"))?, UnitQuaternion::from_axis_angle(&x, 90.0 * deg));
                    pose.rotate(j(&format!("elbow_{side}"))?, UnitQuaternion::from_axis_angle(&x, -45.0 * deg));
                }
            }
            "wave" => {
                arms_down(&mut pose, 70.0 * deg)?;
                let s = j("shoulder_r")?;
                let e = j("elbow_r")?;
                let rest = upper_arm_angle_below_horizontal(joints[s], joints[e]);
                pose.axis_angle[s] = Vector3::z() * -(rest + 30.0 * deg);
                pose.rotate(e, UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -70.0 * deg));
                pose.rotate(j("neck")?, UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -15.0 * deg));
            }
            "arms-forward" => {
                arms_down(&mut pose, 80.0 * deg)?;
                for side in ["l", "r"] {
                    let s = j(&format!("shoulder_{side}"))?;
                    let q = UnitQuaternion::from_axis_angle(&x, -80.0 * deg)
                        * UnitQuaternion::from_scaled_axis(pose.axis_angle[s]);
                    pose.axis_angle[s] = q.scaled_axis();
                }
            }
            other => {
                return Err(format!("unknown pose '{other}' (known: {})", POSE_NAMES.join(", ")));
            }
        }
        Ok(pose)
    }
}

/// Turns both shoulders (about z) so each upper arm is `below_horizontal` (rad) below
/// the horizontal in the frontal plane, composing with `pose`'s shoulder rotations.
pub fn set_arms_below_horizontal(
    pose: &mut Pose,
    skeleton: &Skeleton,
    joints: &[Vector3<f64>],
    below_horizontal: f64,
) -> Result<(), String> {
    for (side, sign) in [("l", 1.0), ("r", -1.0)] {
        let s = skeleton.index(&format!("shoulder_{side}")).ok_or("skeleton has no shoulder")?;
        let e = skeleton.index(&format!("elbow_{side}")).ok_or("skeleton has no elbow")?;
        let rest = upper_arm_angle_below_horizontal(joints[s], joints[e]);
        pose.rotate(s, UnitQuaternion::from_axis_angle(&Vector3::z_axis(), sign * (rest - below_horizontal)));
    }
    Ok(())
}

/// Angle (rad) of the upper arm `shoulder → elbow` below the horizontal, in the frontal (x, y) plane.
pub fn upper_arm_angle_below_horizontal(shoulder: Vector3<f64>, elbow: Vector3<f64>) -> f64 {
    let d = elbow - shoulder;
    (-d.y).atan2(d.x.abs())
}

/// Rotation by `angle` (rad) about the rest direction of the bone from joint `j` to
/// its child `child`: a twist of the part below `j`.
pub fn twist(joints: &[Vector3<f64>], j: usize, child: usize, angle: f64) -> UnitQuaternion<f64> {
    let axis = nalgebra::Unit::new_normalize(joints[child] - joints[j]);
    UnitQuaternion::from_axis_angle(&axis, angle)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A symmetric two-legged skeleton: pelvis at (0, 1, 0), hips ±0.1 m, knees below.
    fn legs() -> (Skeleton, Vec<Vector3<f64>>) {
        let names = ["pelvis", "hip_l", "knee_l", "hip_r", "knee_r"].map(String::from).to_vec();
        let parents = vec![None, Some(0), Some(1), Some(0), Some(3)];
        let joints = vec![
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.1, 0.95, 0.0),
            Vector3::new(0.1, 0.5, 0.02),
            Vector3::new(-0.1, 0.95, 0.0),
            Vector3::new(-0.1, 0.5, 0.02),
        ];
        (Skeleton { names, parents }, joints)
    }

    #[test]
    fn a_mirrored_pose_poses_the_mirror_image() {
        let (skeleton, joints) = legs();
        let pose = Pose {
            axis_angle: vec![
                Vector3::new(0.05, 0.3, -0.1),
                Vector3::new(-0.4, 0.1, 0.2),
                Vector3::new(0.6, 0.0, 0.05),
                Vector3::new(0.1, -0.2, -0.3),
                Vector3::new(0.2, 0.1, 0.0),
            ],
            root_translation: Vector3::new(0.07, 0.01, -0.2),
        };
        let mirrored = pose.mirrored(&skeleton, joints[0]).expect("every side joint has a partner");
        // Each joint's frame origin and a point at `local` in its frame (m, world).
        let posed = |p: &Pose, local: nalgebra::Point3<f64>| -> Vec<(Vector3<f64>, Vector3<f64>)> {
            let frames = skeleton.posed_frames(&joints, &p.rotations(), p.root_translation);
            frames.iter().map(|f| ((f * nalgebra::Point3::origin()).coords, (f * local).coords)).collect()
        };
        let a = posed(&pose, nalgebra::Point3::new(0.1, 0.05, 0.1));
        // The mirror turns a frame's x axis around: the same point is at −x locally.
        let b = posed(&mirrored, nalgebra::Point3::new(-0.1, 0.05, 0.1));
        let reflect = |v: &Vector3<f64>| Vector3::new(-v.x, v.y, v.z);
        for (j, p) in [0, 3, 4, 1, 2].into_iter().enumerate() {
            assert!((b[p].0 - reflect(&a[j].0)).norm() < 1e-12, "joint {j}: {:?} against {:?}", b[p].0, a[j].0);
            assert!((b[p].1 - reflect(&a[j].1)).norm() < 1e-12, "joint {j}'s axes");
        }
        assert_eq!(mirrored.mirrored(&skeleton, joints[0]).expect("partners"), pose);
        let lonely = Skeleton { names: vec!["pelvis".into(), "hip_l".into()], parents: vec![None, Some(0)] };
        assert!(sagittal_partners(&lonely).expect_err("hip_l alone").contains("hip_r"));
    }
}
