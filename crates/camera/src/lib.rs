//! Pinhole cameras exactly as CONVENTIONS.md: OpenCV camera frame (x right, y down,
//! z forward), `p = R (X − C)`, `u = fx p.x / p.z + cx`, `v = fy p.y / p.z + cy`;
//! pixel (i, j) covers u ∈ [i, i+1), v ∈ [j, j+1), centre (i + ½, j + ½).

use nalgebra::{Matrix3, Vector3};
use serde_json::{Value, json};

/// One calibrated view.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Camera centre C (m, world).
    pub position: Vector3<f64>,
    /// World-to-camera rotation R (rows are the camera axes in world coordinates).
    pub rotation: Matrix3<f64>,
}

/// Where a person stands in the world (m): on the vertical axis x = z = 0, at about
/// the middle of an adult's height (CONVENTIONS.md).
pub const PERSON_PLACE: Vector3<f64> = Vector3::new(0.0, 0.9, 0.0);

/// How far in front of a camera (m, along its axis) [`PERSON_PLACE`] must lie for
/// the camera to photograph a whole standing person at all.
pub const MIN_PERSON_DEPTH_M: f64 = 0.5;

/// Named views, in file order.
#[derive(Clone, Debug, PartialEq)]
pub struct Rig {
    pub views: Vec<(String, Camera)>,
}

/// Why a camera file breaks the conventions.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    #[error("camera file is not valid JSON: {0}")]
    Json(String),
    #[error("camera file needs a \"views\" object with at least one view")]
    NoViews,
    #[error("view '{view}': {problem}")]
    View { view: String, problem: String },
}

/// Pixel coordinates (u, v) and camera depth z (m) of a world point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projected {
    pub u: f64,
    pub v: f64,
    pub z: f64,
}

impl Camera {
    /// Camera coordinates `p = R (X − C)` of a world point (m).
    #[inline]
    pub fn to_camera(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * (x - self.position)
    }

    /// Size (m) of one pixel on a surface facing the camera at the depth of `x`
    /// (world, m): depth / focal length, the focal length the mean of fx and fy.
    pub fn pixel_size_at(&self, x: &Vector3<f64>) -> f64 {
        self.to_camera(x).z / (0.5 * (self.fx + self.fy))
    }

    /// Projection of a world point.
    #[inline]
    pub fn project(&self, x: &Vector3<f64>) -> Projected {
        let p = self.to_camera(x);
        Projected { u: self.fx * p.x / p.z + self.cx, v: self.fy * p.y / p.z + self.cy, z: p.z }
    }

    /// Checks the conventions: positive size and focal lengths, finite numbers, an
    /// orthonormal right-handed rotation.
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            return Err(format!("image size {}×{} must be 1–16384 pixels a side", self.width, self.height));
        }
        let numbers = [self.fx, self.fy, self.cx, self.cy];
        if !numbers.iter().chain(self.position.iter()).chain(self.rotation.iter()).all(|x| x.is_finite()) {
            return Err("a number is NaN or infinite".into());
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(format!("focal lengths must be positive (fx {}, fy {})", self.fx, self.fy));
        }
        let r = &self.rotation;
        if (r * r.transpose() - Matrix3::identity()).abs().max() > 1e-6 || (r.determinant() - 1.0).abs() > 1e-6 {
            return Err("rotation is not orthonormal with determinant +1".into());
        }
        Ok(())
    }

    /// Whether the camera can see where a person usually stands: the point of the
    /// world's vertical axis 0.9 m up (CONVENTIONS.md puts the body's horizontal
    /// centroid at x = z = 0, feet on y = 0) must lie at least
    /// [`MIN_PERSON_DEPTH_M`] in front of it. Not required (a person may stand
    /// elsewhere in a calibrated world), but a camera file whose rotation is
    /// transposed or turned half round, or whose position puts the camera inside the
    /// body, fails it: the error explains a failed fit with the camera's numbers.
    pub fn faces_person(&self) -> Result<(), String> {
        let depth = self.to_camera(&PERSON_PLACE).z;
        if depth >= MIN_PERSON_DEPTH_M {
            return Ok(());
        }
        let c = &self.position;
        let axis = self.rotation.row(2);
        let where_ = if depth <= 0.0 {
            "behind this camera".to_string()
        } else {
            format!("only {depth:.2} m in front of this camera")
        };
        Err(format!(
            "the person's place (x = z = 0, 0.9 m up: CONVENTIONS.md) is {where_}, which stands at ({:.2}, {:.2}, {:.2}) m looking along ({:.2}, {:.2}, {:.2}): \
             \"rotation\" is world to camera (its last row is the viewing direction) and \"position\" the camera centre",
            c.x, c.y, c.z, axis[0], axis[1], axis[2]
        ))
    }

    /// This camera in the mirror world (x ↦ −x, `M = diag(−1, 1, 1)`) with its image
    /// flipped left to right ([`mirror_image_columns`]): `C' = M C`, `R' = F R M` with
    /// `F = diag(−1, 1, 1)` (a proper rotation again), `cx' = width − cx`. A world
    /// point X seen at (u, v) is seen by the mirrored camera at M X as (width − u, v).
    pub fn mirrored(&self) -> Self {
        let m = Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, 1.0));
        Self {
            cx: self.width as f64 - self.cx,
            position: m * self.position,
            rotation: m * self.rotation * m,
            ..self.clone()
        }
    }

    /// The same camera standing on the other side of the world's x = 0 plane (the
    /// body's sagittal plane), its image and intrinsics unchanged: `C' = M C`,
    /// `R' = F R M` as [`Camera::mirrored`]. For a side camera at +x, one at −x: a side
    /// picture of unknown side read the other way.
    pub fn opposite_side(&self) -> Self {
        Self { cx: self.cx, ..self.mirrored() }
    }

    /// This camera turned about its own x axis (the image's rows), its centre and
    /// intrinsics kept: `angle` (rad) > 0 tilts its view down, as a phone held above
    /// the middle of the body is. `R' = T R` with `T = [[1, 0, 0], [0, cos, −sin],
    /// [0, sin, cos]]`: the new down axis `cos·y − sin·z`, the new viewing direction
    /// `sin·y + cos·z`.
    pub fn tilted_down(&self, angle: f64) -> Self {
        let (s, c) = angle.sin_cos();
        let turn = Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c);
        Self { rotation: turn * self.rotation, ..self.clone() }
    }

    /// How far (rad) the viewing direction points below the horizontal (world y up).
    pub fn tilt_down(&self) -> f64 {
        (-self.rotation[(2, 1)]).clamp(-1.0, 1.0).asin()
    }

    /// JSON object of this view (the CONVENTIONS.md layout).
    pub fn to_json(&self) -> Value {
        let r = &self.rotation;
        json!({
            "width": self.width, "height": self.height,
            "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
            "position": [self.position.x, self.position.y, self.position.z],
            "rotation": [[r[(0, 0)], r[(0, 1)], r[(0, 2)]], [r[(1, 0)], r[(1, 1)], r[(1, 2)]], [r[(2, 0)], r[(2, 1)], r[(2, 2)]]],
        })
    }

    fn from_json(view: &str, v: &Value) -> Result<Self, CameraError> {
        let bad = |problem: String| CameraError::View { view: view.to_string(), problem };
        let num = |k: &str| v.get(k).and_then(Value::as_f64).ok_or_else(|| bad(format!("\"{k}\" must be a number")));
        let size = |k: &str| -> Result<u32, CameraError> {
            let x = num(k)?;
            if x.fract() != 0.0 || !(1.0..=16384.0).contains(&x) {
                return Err(bad(format!("\"{k}\" must be a whole number of pixels in 1–16384, got {x}")));
            }
            Ok(x as u32)
        };
        let pos = v
            .get("position")
            .and_then(Value::as_array)
            .filter(|a| a.len() == 3)
            .ok_or_else(|| bad("\"position\" must be [x, y, z]".into()))?;
        let position = Vector3::from_iterator(pos.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)));
        let rows = v
            .get("rotation")
            .and_then(Value::as_array)
            .filter(|a| a.len() == 3)
            .ok_or_else(|| bad("\"rotation\" must be 3 rows of 3".into()))?;
        let mut rotation = Matrix3::zeros();
        for (i, row) in rows.iter().enumerate() {
            let row = row
                .as_array()
                .filter(|r| r.len() == 3)
                .ok_or_else(|| bad("\"rotation\" must be 3 rows of 3".into()))?;
            for (j, x) in row.iter().enumerate() {
                rotation[(i, j)] = x.as_f64().unwrap_or(f64::NAN);
            }
        }
        let cam = Self {
            width: size("width")?,
            height: size("height")?,
            fx: num("fx")?,
            fy: num("fy")?,
            cx: num("cx")?,
            cy: num("cy")?,
            position,
            rotation,
        };
        cam.validate().map_err(bad)?;
        Ok(cam)
    }
}

impl Rig {
    /// The default rig of CONVENTIONS.md: "front" at (0, 1, 4) looking along −z and
    /// "side" at (4, 1, 0) looking along −x, 600 × 1000 pixels, f = 1100 px.
    pub fn default_rig() -> Self {
        let base = |position: Vector3<f64>, rotation: Matrix3<f64>| Camera {
            width: 600,
            height: 1000,
            fx: 1100.0,
            fy: 1100.0,
            cx: 300.0,
            cy: 500.0,
            position,
            rotation,
        };
        Self {
            views: vec![
                (
                    "front".into(),
                    base(Vector3::new(0.0, 1.0, 4.0), Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)),
                ),
                (
                    "side".into(),
                    base(Vector3::new(4.0, 1.0, 0.0), Matrix3::new(0.0, 0.0, -1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 0.0)),
                ),
            ],
        }
    }

    /// Parses a camera file (CONVENTIONS.md layout), validating every view.
    pub fn from_json_str(text: &str) -> Result<Self, CameraError> {
        let v: Value = serde_json::from_str(text).map_err(|e| CameraError::Json(e.to_string()))?;
        let views = v.get("views").and_then(Value::as_object).filter(|m| !m.is_empty()).ok_or(CameraError::NoViews)?;
        let views = views
            .iter()
            .map(|(name, view)| Ok((name.clone(), Camera::from_json(name, view)?)))
            .collect::<Result<_, CameraError>>()?;
        Ok(Self { views })
    }

    /// The JSON document of the rig.
    pub fn to_json(&self) -> Value {
        let views: serde_json::Map<String, Value> = self.views.iter().map(|(n, c)| (n.clone(), c.to_json())).collect();
        json!({ "views": views })
    }

    /// Keeps only the named views, in the given order; an error names an unknown one.
    pub fn select(&self, names: &[String]) -> Result<Self, String> {
        let views = names
            .iter()
            .map(|n| {
                self.views.iter().find(|(v, _)| v == n).cloned().ok_or_else(|| {
                    format!(
                        "unknown view '{n}' (this rig has: {})",
                        self.views.iter().map(|v| v.0.as_str()).collect::<Vec<_>>().join(", ")
                    )
                })
            })
            .collect::<Result<_, _>>()?;
        Ok(Self { views })
    }
}

/// An image `[height × width]` (row-major, one value per pixel) flipped left to
/// right: pixel (i, j) takes pixel (width − 1 − i, j), as the mirrored camera
/// ([`Camera::mirrored`]) sees the mirror world.
pub fn mirror_image_columns<T: Copy>(image: &[T], width: usize) -> Vec<T> {
    image.chunks(width.max(1)).flat_map(|row| row.iter().rev().copied()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cameras_turned_away_or_inside_the_body_are_named() {
        let front = Rig::default_rig().views[0].1.clone();
        assert_eq!(front.faces_person(), Ok(()));
        // Turned half round (looking away from the person) and standing inside them.
        let away = Camera { rotation: Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0), ..front.clone() };
        assert!(away.faces_person().is_err_and(|e| e.contains("behind this camera")));
        let inside = Camera { position: Vector3::new(0.0, 1.0, 0.2), ..front.clone() };
        assert!(inside.faces_person().is_err_and(|e| e.contains("only 0.20 m in front")));
        // Far off, or high up looking down, it still sees the place.
        assert_eq!(Camera { position: Vector3::new(0.0, 1.0, 12.0), ..front.clone() }.faces_person(), Ok(()));
        let down = Camera {
            position: Vector3::new(0.0, 3.0, 3.0),
            rotation: Matrix3::new(1.0, 0.0, 0.0, 0.0, -0.8, 0.6, 0.0, -0.6, -0.8),
            ..front
        };
        assert_eq!(down.validate(), Ok(()));
        assert_eq!(down.faces_person(), Ok(()));
    }

    #[test]
    fn a_camera_tilted_down_looks_below_the_horizontal() {
        let angle = 7f64.to_radians();
        for (_, camera) in Rig::default_rig().views {
            let tilted = camera.tilted_down(angle);
            assert_eq!(tilted.validate(), Ok(()));
            assert!(camera.tilt_down().abs() < 1e-12 && (tilted.tilt_down() - angle).abs() < 1e-12);
            assert_eq!(tilted.position, camera.position);
            // A point straight ahead at the camera's height now lies above the image
            // centre, by f tan(angle).
            let ahead = camera.position + camera.rotation.row(2).transpose() * 3.0;
            let p = tilted.project(&ahead);
            assert!((p.v - (camera.cy - camera.fy * angle.tan())).abs() < 1e-9, "{}", p.v);
            assert!((p.u - camera.cx).abs() < 1e-9);
        }
    }

    #[test]
    fn a_mirrored_camera_sees_the_mirror_world_flipped() {
        let m = Vector3::new(-1.0, 1.0, 1.0);
        for (_, camera) in Rig::default_rig().views {
            let mirrored = camera.mirrored();
            assert_eq!(mirrored.validate(), Ok(()));
            for x in [Vector3::new(0.1, 1.2, 0.3), Vector3::new(-0.25, 0.4, -0.1)] {
                let (p, q) = (camera.project(&x), mirrored.project(&x.component_mul(&m)));
                assert!((q.u - (camera.width as f64 - p.u)).abs() < 1e-9 && (q.v - p.v).abs() < 1e-9);
                assert!((q.z - p.z).abs() < 1e-12);
            }
        }
        // The default side camera (+x) mirrors to one at −x that looks along +x.
        let side = Rig::default_rig().views[1].1.mirrored();
        assert!((side.position - Vector3::new(-4.0, 1.0, 0.0)).norm() < 1e-12);
        assert!((side.rotation.row(2) - Vector3::x().transpose()).norm() < 1e-12);
        assert_eq!(side.opposite_side().position, Vector3::new(4.0, 1.0, 0.0));
        let image = [1, 2, 3, 4, 5, 6];
        assert_eq!(mirror_image_columns(&image, 3), vec![3, 2, 1, 6, 5, 4]);
    }

    #[test]
    fn default_rig_round_trips_and_projects() {
        let rig = Rig::default_rig();
        let back = Rig::from_json_str(&rig.to_json().to_string()).expect("valid");
        assert_eq!(back.views.len(), 2);
        let front = &rig.views[0].1;
        // The world point in front of the camera at its height projects to the principal point.
        let p = front.project(&Vector3::new(0.0, 1.0, 0.0));
        assert!((p.u - 300.0).abs() < 1e-9 && (p.v - 500.0).abs() < 1e-9 && (p.z - 4.0).abs() < 1e-12);
        // Left hand (+x) appears on the image's right for the front view; up is −v.
        let q = front.project(&Vector3::new(0.5, 1.5, 0.0));
        assert!(q.u > 300.0 && q.v < 500.0);
        // The side camera at +x sees the body's left side: +z (the body's front) appears on the left.
        let s = rig.views[1].1.project(&Vector3::new(0.0, 1.0, 0.3));
        assert!(s.u < 300.0);
    }

    #[test]
    fn bad_cameras_are_clear_errors() {
        let good = Rig::default_rig().to_json();
        let with = |f: &dyn Fn(&mut Value)| {
            let mut v = good.clone();
            f(&mut v["views"]["front"]);
            Rig::from_json_str(&v.to_string())
        };
        assert!(matches!(with(&|v| v["fx"] = json!(-5.0)), Err(CameraError::View { .. })));
        assert!(matches!(with(&|v| v["rotation"][0][0] = json!(2.0)), Err(CameraError::View { .. })));
        assert!(matches!(with(&|v| v["width"] = json!(0)), Err(CameraError::View { .. })));
        assert!(matches!(with(&|v| v["position"] = json!([0.0, 1.0])), Err(CameraError::View { .. })));
        assert!(matches!(Rig::from_json_str("{"), Err(CameraError::Json(_))));
        assert!(matches!(Rig::from_json_str("{\"views\": {}}"), Err(CameraError::NoViews)));
    }
}
