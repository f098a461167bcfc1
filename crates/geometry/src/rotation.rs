//! Rotations: axis-angle ↔ quaternion, and dual quaternions for skinning
//! (Kavan, Collins, Žára & O'Sullivan 2008, "Geometric skinning with approximate
//! dual quaternion blending").

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// Unit quaternion of an axis-angle vector `r` (direction = axis, length = angle in rad).
pub fn axis_angle_to_quat(r: Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(r)
}

/// Axis-angle vector (rad) of a unit quaternion, angle in [0, π].
pub fn quat_to_axis_angle(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    q.scaled_axis()
}

/// A dual quaternion `real + ε dual` representing a rigid transform.
///
/// For a unit dual quaternion, `real` is the rotation and `dual = ½ (0, t) real`
/// with `t` the translation (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DualQuat {
    pub real: Quaternion<f64>,
    pub dual: Quaternion<f64>,
}

impl DualQuat {
    /// The zero dual quaternion, the start of a weighted sum.
    pub fn zero() -> Self {
        Self { real: Quaternion::new(0.0, 0.0, 0.0, 0.0), dual: Quaternion::new(0.0, 0.0, 0.0, 0.0) }
    }

    /// The unit dual quaternion of the rigid transform `x ↦ R x + t`.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let real = *iso.rotation.quaternion();
        let t = iso.translation.vector;
        let dual = Quaternion::new(0.0, t.x, t.y, t.z) * real * 0.5;
        Self { real, dual }
    }

    /// Adds `w · self` to `acc`, flipping the sign when `self.real` lies in the other
    /// hemisphere from `pivot` (the antipodality fix: q and −q are the same rotation,
    /// but blending them with opposite signs takes the long way round).
    #[inline]
    pub fn accumulate_into(&self, w: f64, pivot: &Quaternion<f64>, acc: &mut DualQuat) {
        let s = if self.real.dot(pivot) < 0.0 { -w } else { w };
        acc.real += self.real * s;
        acc.dual += self.dual * s;
    }

    /// Normalises a blended dual quaternion and returns its rotation matrix and
    /// translation (Kavan et al. 2008, DLB): `c0 = b0/‖b0‖`, `cε = bε/‖b0‖`,
    /// `t = 2 (c0_w cε_v − cε_w c0_v + c0_v × cε_v)`.
    pub fn to_rotation_translation(&self) -> Option<(Matrix3<f64>, Vector3<f64>)> {
        let norm = self.real.norm();
        if norm.is_nan() || norm <= 1e-12 {
            return None;
        }
        let c0 = self.real / norm;
        let ce = self.dual / norm;
        let (w0, v0) = (c0.w, c0.vector().into_owned());
        let (we, ve) = (ce.w, ce.vector().into_owned());
        let t = 2.0 * (ve * w0 - v0 * we + v0.cross(&ve));
        let rot = UnitQuaternion::from_quaternion(c0).to_rotation_matrix().into_inner();
        Some((rot, t))
    }

    /// The rigid transform of a unit dual quaternion.
    pub fn to_isometry(&self) -> Option<Isometry3<f64>> {
        let (r, t) = self.to_rotation_translation()?;
        let q = UnitQuaternion::from_matrix(&r);
        Some(Isometry3::from_parts(Translation3::from(t), q))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_angle_round_trip() {
        let r = Vector3::new(0.3, -1.1, 0.4);
        let back = quat_to_axis_angle(&axis_angle_to_quat(r));
        assert!((back - r).norm() < 1e-12);
    }

    #[test]
    fn dual_quaternion_reproduces_isometry_and_blends_antipodes() {
        let iso = Isometry3::new(Vector3::new(0.1, 0.2, -0.3), Vector3::new(0.5, 0.2, -0.7));
        let dq = DualQuat::from_isometry(&iso);
        let p = nalgebra::Point3::new(0.3, -0.2, 1.0);
        let back = dq.to_isometry().expect("unit");
        assert!((back * p - iso * p).norm() < 1e-12);
        // −dq is the same transform; blending dq with −dq must not cancel.
        let neg = DualQuat { real: -dq.real, dual: -dq.dual };
        let mut acc = DualQuat::zero();
        dq.accumulate_into(0.5, &dq.real, &mut acc);
        neg.accumulate_into(0.5, &dq.real, &mut acc);
        let blended = acc.to_isometry().expect("non-zero");
        assert!((blended * p - iso * p).norm() < 1e-12);
    }
}
