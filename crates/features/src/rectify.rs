//! Rectification of a silhouette to a canonical camera, so that the features do not
//! depend on where the camera stood (distance, height, tilt, focal length) or where
//! on the floor the person stood.
//!
//! The feet stand on the ground y = 0: the ray through the bottom of the contour meets
//! the ground at the *ground point* F. The body is approximated by the vertical plane
//! through F facing the camera; every contour point is back-projected onto that plane
//! and seen again by a canonical camera — [`CANONICAL_DISTANCE_M`] in front of F,
//! [`CANONICAL_HEIGHT_M`] above the ground, level, with the default rig's intrinsics.
//! For the default rig this is nearly the identity.

use crate::contour::MaskError;
use bodyshape_camera::Camera;
use nalgebra::{Matrix3, Vector3};

/// Canonical camera: horizontal distance from the ground point (m), height (m).
pub const CANONICAL_DISTANCE_M: f64 = 4.0;
pub const CANONICAL_HEIGHT_M: f64 = 1.0;
/// Canonical image: 600 × 1000 px, focal length 1100 px, principal point at the centre.
pub const CANONICAL_SIZE: (u32, u32) = (600, 1000);
pub const CANONICAL_FOCAL_PX: f64 = 1100.0;

/// Where the body stands in one view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ground {
    /// Ground point F (m, world, y = 0): below the bottom of the silhouette.
    pub point: Vector3<f64>,
    /// Horizontal unit vector from F toward the camera.
    pub toward_camera: Vector3<f64>,
}

/// The world ray (unit direction) through pixel (u, v) (pixel centres at +½).
fn ray(camera: &Camera, u: f64, v: f64) -> Vector3<f64> {
    let d = Vector3::new((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0);
    (camera.rotation.transpose() * d).normalize()
}

/// The ground point of a contour (px): the ray through the bottom of the silhouette
/// (its lowest point, at the mean u of the contour points within 2% of the body's
/// image height from it) meets y = 0.
pub fn ground_point(contour: &[(f64, f64)], camera: &Camera) -> Result<Ground, MaskError> {
    let (v_min, v_max) = contour.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| (a.0.min(p.1), a.1.max(p.1)));
    let band = v_max - 0.02 * (v_max - v_min);
    let (sum, n) = contour.iter().filter(|p| p.1 >= band).fold((0.0, 0usize), |a, p| (a.0 + p.0, a.1 + 1));
    if n == 0 {
        return Err(MaskError::Empty);
    }
    let dir = ray(camera, sum / n as f64, v_max);
    let c = camera.position;
    if !(dir.y < -1e-6 && c.y > 0.0) {
        return Err(MaskError::NoGround);
    }
    let point = c + dir * (-c.y / dir.y);
    let mut toward = c - point;
    toward.y = 0.0;
    if !(toward.norm() > 0.1 && point.iter().all(|x| x.is_finite())) {
        return Err(MaskError::NoGround);
    }
    Ok(Ground { point: Vector3::new(point.x, 0.0, point.z), toward_camera: toward.normalize() })
}

/// The canonical camera of a ground point: level, looking at F along −toward_camera.
pub fn canonical_camera(ground: &Ground) -> Camera {
    let d = ground.toward_camera;
    let z = -d;
    let y = Vector3::new(0.0, -1.0, 0.0);
    let x = y.cross(&z);
    let (w, h) = CANONICAL_SIZE;
    Camera {
        width: w,
        height: h,
        fx: CANONICAL_FOCAL_PX,
        fy: CANONICAL_FOCAL_PX,
        cx: w as f64 / 2.0,
        cy: h as f64 / 2.0,
        position: ground.point + d * CANONICAL_DISTANCE_M + Vector3::y() * CANONICAL_HEIGHT_M,
        rotation: Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]),
    }
}

/// The contour (px in `camera`) as the canonical camera of `ground` would see it,
/// through the body plane (vertical, through F, facing the camera).
pub fn rectify(contour: &[(f64, f64)], camera: &Camera, ground: &Ground) -> Result<Vec<(f64, f64)>, MaskError> {
    let canonical = canonical_camera(ground);
    let (f, n, c) = (ground.point, ground.toward_camera, camera.position);
    contour
        .iter()
        .map(|&(u, v)| {
            let dir = ray(camera, u, v);
            let denom = dir.dot(&n);
            if denom >= -1e-9 {
                return Err(MaskError::NoGround);
            }
            let x = c + dir * ((f - c).dot(&n) / denom);
            let p = canonical.project(&x);
            Ok((p.u, p.v))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use bodyshape_camera::Rig;

    /// The outline of a flat 0.5 m × 1.7 m board standing at `at`, facing +z, in `camera`.
    fn board(camera: &Camera, at: Vector3<f64>) -> Vec<(f64, f64)> {
        let corners = [(-0.25, 0.0), (0.25, 0.0), (0.25, 1.7), (-0.25, 1.7)];
        let mut pts = Vec::new();
        for k in 0..4 {
            let (a, b) = (corners[k], corners[(k + 1) % 4]);
            for s in 0..50 {
                let t = s as f64 / 50.0;
                let x = at + Vector3::new(a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1), 0.0);
                let p = camera.project(&x);
                pts.push((p.u, p.v));
            }
        }
        pts
    }

    #[test]
    fn a_flat_body_looks_the_same_from_any_camera() {
        let front = Rig::default_rig().views[0].1.clone();
        let reference = {
            let c = board(&front, Vector3::zeros());
            rectify(&c, &front, &ground_point(&c, &front).expect("ground")).expect("rectified")
        };
        // Another camera: farther, higher, tilted down 5°, longer lens; the board
        // 30 cm to the side and 20 cm back.
        let mut other = front.clone();
        other.position = Vector3::new(0.3, 1.4, 5.5);
        other.fx = 1500.0;
        other.fy = 1500.0;
        let tilt = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), -5f64.to_radians()).into_inner();
        other.rotation = tilt * other.rotation;
        let c = board(&other, Vector3::new(0.3, 0.0, -0.2));
        let g = ground_point(&c, &other).expect("ground");
        assert!((g.point - Vector3::new(0.3, 0.0, -0.2)).norm() < 0.01, "{:?}", g.point);
        let r = rectify(&c, &other, &g).expect("rectified");
        let worst = r
            .iter()
            .zip(&reference)
            .map(|(a, b)| ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt())
            .fold(0.0, f64::max);
        assert!(worst < 0.5, "rectified outlines differ by {worst} px");
        // A camera looking up at feet above its horizon cannot place them.
        let mut up = front.clone();
        up.position.y = -0.5;
        assert!(matches!(ground_point(&board(&front, Vector3::zeros()), &up), Err(MaskError::NoGround)));
    }
}
