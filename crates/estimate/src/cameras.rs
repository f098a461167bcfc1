//! Cameras for the pictures: a camera file's rig, the default rig, or cameras
//! estimated for uncalibrated pictures from a focal length (given or EXIF) and the
//! person's height — placed from each silhouette, then again from the fitted body.

use crate::fitting::Fitted;
use crate::pictures::{Picture, mask_from_photo, read_mask_or_segment};
use crate::warning::{CameraTilt, Warning};
use anyhow::{Context, Result, bail};
use bodyshape_fit::View;
use bodyshape_scape::ScapeModel;
use bodyshape_synth::sample::{self, SampleParams};
use bodyshape_synth::{Camera, Rig};
use nalgebra::Vector3;

/// Where an estimate's cameras come from.
#[derive(Clone, Debug, PartialEq)]
pub enum CameraSource {
    /// A camera file's rig (CONVENTIONS.md); `name` is what messages call the file.
    Calibrated { rig: Rig, name: String },
    /// Uncalibrated pictures of this focal length (px), principal point at the image
    /// centre: placed from each silhouette and the person's height.
    FocalPx(f64),
    /// Neither: the EXIF focal length of the (first) photo, where it has one (then
    /// the height is needed), else the default rig of CONVENTIONS.md.
    Unknown,
}

impl CameraSource {
    /// What messages call the cameras: the camera file, or the default rig.
    pub fn name(&self) -> String {
        match self {
            Self::Calibrated { name, .. } => name.clone(),
            _ => "the default rig".to_string(),
        }
    }
}

/// One picture of an estimate: the view of the rig it was taken by (`front`,
/// `side`, or another name of the camera file), the picture (a mask, or a photo), and
/// the photo's background plate if there is one.
#[derive(Clone, Debug)]
pub struct ViewInput {
    pub view: String,
    pub picture: Picture,
    pub plate: Option<Picture>,
    /// In a photo without a plate, the person to fit as numbered left to right from
    /// 1; `None`: the tallest whose whole body is in the picture.
    pub person: Option<usize>,
}

/// The cameras of `inputs`: the camera file's; without one, cameras estimated
/// ([`estimated_rig`]) from the focal length (given, else the EXIF focal length of
/// `exif_picture`) and `height_m`, tilted by `tilt` (searched later where `auto`:
/// level here); else the default rig. `warnings` says which; also returns whether
/// the cameras were estimated.
pub fn pictures_rig(
    source: &CameraSource,
    height_m: Option<f64>,
    tilt: CameraTilt,
    exif_picture: &Picture,
    inputs: &[ViewInput],
    warnings: &mut Vec<Warning>,
) -> Result<(Rig, bool)> {
    let start_tilt = match tilt {
        CameraTilt::Down(t) => t,
        CameraTilt::Auto => 0.0,
    };
    let searched = matches!(tilt, CameraTilt::Auto);
    Ok(match source {
        CameraSource::Calibrated { rig, name } => {
            if let CameraTilt::Down(t) = tilt {
                bail!(
                    "--camera-tilt {:.1}: the tilt is for estimated cameras; the camera file {name} gives its cameras' own rotation",
                    t.to_degrees()
                );
            }
            (rig.clone(), false)
        }
        &CameraSource::FocalPx(f) => {
            let Some(h) = height_m else {
                bail!(
                    "--focal-px needs --height-m: without calibrated cameras one picture cannot tell a small person near the camera from a tall one far away"
                );
            };
            if !(f.is_finite() && f > 0.0) {
                bail!("--focal-px {f}: must be a positive focal length in pixels");
            }
            warnings.push(Warning::CamerasFromFocal { focal_px: f, height_m: h, tilt });
            (estimated_rig(f, h, start_tilt, searched, inputs)?, true)
        }
        CameraSource::Unknown => match (exif_picture.exif_focal_px(), height_m) {
            (Some(f), Some(h)) => {
                warnings.push(Warning::CamerasFromExif {
                    picture: exif_picture.name.clone(),
                    focal_px: f,
                    height_m: h,
                    tilt,
                });
                (estimated_rig(f, h, start_tilt, searched, inputs)?, true)
            }
            (Some(f), None) => bail!(
                "{} has no camera file but its EXIF gives a focal length of {f:.0} px: give --height-m to fix the scale (one picture cannot tell a small person near the camera from a tall one far away), or --cameras",
                exif_picture.name
            ),
            (None, _) => {
                warnings.push(Warning::DefaultRigAssumed);
                if let CameraTilt::Down(t) = tilt {
                    warnings.push(Warning::TiltUnused { tilt_rad: t });
                }
                (Rig::default_rig(), false)
            }
        },
    })
}

/// Cameras for uncalibrated pictures of a person `height_m` tall: focal length
/// `focal_px`, principal point at the image centre, looking as the default rig's
/// view of the same name looks, tilted down by `tilt` (rad; 0: level), placed by
/// [`camera_placed_by_mask`] from each picture's silhouette. `searched`: the tilt is
/// to be searched (`--camera-tilt auto`), and a picture that cannot be placed at
/// `tilt` is placed at the first step of [`TILT_STEP`] further down
/// that it can be.
pub fn estimated_rig(focal_px: f64, height_m: f64, tilt: f64, searched: bool, inputs: &[ViewInput]) -> Result<Rig> {
    let mut views = Vec::new();
    for input in inputs {
        let (name, picture) = (input.view.as_str(), &input.picture);
        // As shown: a portrait phone photo stored landscape is turned by its EXIF.
        let (w, h) = picture.shown_dimensions()?;
        let level = level_camera(name, w, h, focal_px)?;
        // Where the person can stand is not known before the camera is placed: a
        // photo is segmented from its border alone (the box of the default rig's
        // distance would cut off a person photographed from nearer).
        let mask = match &input.plate {
            Some(plate) => mask_from_photo(picture, plate, name, &level)?.0,
            None => read_mask_or_segment(picture, name, &level, None, input.person)?.0,
        };
        let mut placed = camera_placed_by_mask(&level, &mask, height_m, tilt);
        if searched {
            // A steep picture (a phone held high and near, tilted 20° or more) cannot
            // be placed level: the feet lie too high for a camera above the floor.
            // The search places every candidate again; it needs a start.
            let (step, max) = (TILT_STEP, TILT_MAX);
            let mut next = tilt;
            while placed.is_err() && next + step <= max + 1e-9 {
                next += step;
                placed = placed.or_else(|e| camera_placed_by_mask(&level, &mask, height_m, next).map_err(|_| e));
            }
        }
        let camera = placed.map_err(|e| anyhow::anyhow!("{}: {e}", picture.name))?;
        views.push((name.to_string(), camera));
    }
    Ok(Rig { views })
}

/// The tilt search's first step and its bound (rad): estimated cameras look at most
/// this far down or up ([`crate::tilt::searched_tilts`]).
pub const TILT_STEP: f64 = 5.0 * std::f64::consts::PI / 180.0;
pub const TILT_MAX: f64 = 30.0 * std::f64::consts::PI / 180.0;

/// How much nearer the camera the lowest point of a standing person's silhouette (the
/// toes seen from the front, the nearer foot from the side) is than the crown (m).
pub const NEARER_FOOT_M: f64 = 0.1;

/// A level camera for an uncalibrated picture `width` × `height` px: focal length
/// `focal_px`, principal point at the image centre, looking as the default rig's
/// view `name` (front or side) looks, from where that view's camera stands (to be
/// placed by [`camera_placed_by_mask`]).
pub fn level_camera(name: &str, width: u32, height: u32, focal_px: f64) -> Result<Camera> {
    let default = Rig::default_rig();
    let base = default.views.iter().find(|v| v.0 == name).map(|v| v.1.clone()).with_context(|| {
        format!(
            "view '{name}': cameras are estimated for the views front and side only; give a camera file (--cameras)"
        )
    })?;
    let (cx, cy) = (f64::from(width) / 2.0, f64::from(height) / 2.0);
    Ok(Camera { width, height, fx: focal_px, fy: focal_px, cx, cy, ..base })
}

/// The first and last rows (top, bottom) of `mask` (`width` px wide, > 127 body)
/// that hold body.
fn body_rows(mask: &[u8], width: u32) -> Option<(usize, usize)> {
    let w = width as usize;
    let rows: Vec<usize> =
        (0..mask.len() / w.max(1)).filter(|&j| mask[j * w..(j + 1) * w].iter().any(|&m| m > 127)).collect();
    Some((*rows.first()?, *rows.last()?))
}

/// `camera` moved back along its horizontal viewing direction by a and up by b
/// (m) so that the world points `top` and `bottom` project onto the image rows `v_t`
/// and `v_b` (px), whatever its tilt; returns it and the move `(a, b)`. With
/// `p = R (X − C)`, the row v of X satisfies `g(p) = f_y p_y − (v − c_y) p_z = 0`,
/// which is linear in p and so in (a, b): `g(p) − a g(R b̂) − b g(R ŷ) = 0` for
/// each point, b̂ the backward horizontal direction — two equations. `None` where
/// they are singular or a point ends up behind the camera.
pub fn placed_on_rows(
    camera: &Camera,
    (top, v_t): (&Vector3<f64>, f64),
    (bottom, v_b): (&Vector3<f64>, f64),
) -> Option<(Camera, (f64, f64))> {
    let forward = camera.rotation.row(2).transpose();
    let back = -Vector3::new(forward.x, 0.0, forward.z).try_normalize(1e-9)?;
    let g = |p: &Vector3<f64>, v: f64| camera.fy * p.y - (v - camera.cy) * p.z;
    let (r, up) = (&camera.rotation, Vector3::y());
    let (pt, pb) = (camera.to_camera(top), camera.to_camera(bottom));
    let m = nalgebra::Matrix2::new(g(&(r * back), v_t), g(&(r * up), v_t), g(&(r * back), v_b), g(&(r * up), v_b));
    let ab = m.try_inverse()? * nalgebra::Vector2::new(g(&pt, v_t), g(&pb, v_b));
    let placed = Camera { position: camera.position + back * ab.x + up * ab.y, ..camera.clone() };
    let in_front = [top, bottom].iter().all(|x| placed.to_camera(x).z > 0.0);
    (ab.iter().all(|x| x.is_finite()) && in_front).then_some((placed, (ab.x, ab.y)))
}

/// `level` (a level camera looking at the world's vertical axis, its intrinsics
/// those of the picture) tilted down by `tilt` (rad) and placed from the silhouette
/// of a person `height_m` tall in `mask`: its top row is the crown (on the vertical
/// axis), its bottom row the nearer foot, [`NEARER_FOOT_M`] nearer the camera
/// ([`placed_on_rows`]). Refused where that puts the camera under 5 cm above the
/// floor (the feet above a level camera's image centre).
pub fn camera_placed_by_mask(level: &Camera, mask: &[u8], height_m: f64, tilt: f64) -> Result<Camera, String> {
    let (top, bottom) = body_rows(mask, level.width).ok_or("empty mask")?;
    let start = Camera { position: Vector3::zeros(), ..level.tilted_down(tilt) };
    let forward = start.rotation.row(2).transpose();
    let toward = -Vector3::new(forward.x, 0.0, forward.z).normalize();
    let crown = Vector3::new(0.0, height_m, 0.0);
    let foot = toward * NEARER_FOOT_M;
    let placed = placed_on_rows(&start, (&crown, top as f64), (&foot, bottom as f64 + 1.0))
        .map(|p| p.0)
        .filter(|c| c.position.y > 0.05)
        .ok_or_else(|| {
            let camera = if tilt == 0.0 { "a level camera".to_string() } else { format!("a camera tilted {:.1}° down", tilt.to_degrees()) };
            format!(
                "the feet lie too high in the picture: with {camera} that puts the camera below the floor (give the tilt with --camera-tilt, or --cameras)"
            )
        })?;
    placed.validate().map_err(|e| format!("estimated camera: {e}"))?;
    Ok(placed)
}

/// How far (m) [`cameras_placed_by_body`] must move a camera before the body is
/// fitted again, and at most how many times.
pub(crate) const PLACED_AGAIN_FROM_M: f64 = 0.005;
pub(crate) const PLACEMENT_ROUNDS: usize = 2;

/// The fitted body's height (m) standing in the measurement pose: its standard
/// mesh's vertical extent.
pub(crate) fn standing_height_m(model: &ScapeModel, fitted: &Fitted) -> f64 {
    let standing = SampleParams {
        index: 0,
        beta: Some(fitted.beta.clone()),
        phenotype: None,
        pose: fitted.pose.clone(),
        rig: Rig { views: Vec::new() },
    };
    let ys: Vec<f64> = sample::standard_body(model, &standing).mesh.vertices_f64().iter().map(|x| x.y).collect();
    ys.iter().copied().fold(f64::NEG_INFINITY, f64::max) - ys.iter().copied().fold(f64::INFINITY, f64::min)
}

/// Places each estimated camera of `views` again from the fitted body `mesh`
/// (world, m) instead of [`camera_placed_by_mask`]'s nearer-foot guess: moved along
/// its horizontal viewing direction and up or down, its tilt kept, so that the
/// body's topmost and bottommost points, as the camera sees them, project onto its
/// mask's top and bottom edges ([`placed_on_rows`]). The body is first scaled about
/// its lowest point from its standing height `fitted_height_m` to the person's
/// `height_m`, the one scale uncalibrated pictures have, and stood on the floor
/// (y = 0), where the refinement's ground term wants it. A mask under 50 rows or a
/// move over 1 m leaves the view's camera as it was. Returns the largest move (m).
pub(crate) fn cameras_placed_by_body(
    views: &mut [View],
    mesh: &bodyshape_geometry::Mesh,
    fitted_height_m: f64,
    height_m: f64,
) -> f64 {
    let vertices = mesh.vertices_f64();
    let n = vertices.len().max(1) as f64;
    let ground = Vector3::new(
        vertices.iter().map(|x| x.x).sum::<f64>() / n,
        vertices.iter().map(|x| x.y).fold(f64::INFINITY, f64::min),
        vertices.iter().map(|x| x.z).sum::<f64>() / n,
    );
    let scale = height_m / fitted_height_m;
    let on_floor = Vector3::new(ground.x, 0.0, ground.z);
    let scaled: Vec<Vector3<f64>> = vertices.iter().map(|x| on_floor + (x - ground) * scale).collect();
    let mut largest = 0.0f64;
    for view in views.iter_mut() {
        let c = &view.camera;
        let Some((top, bottom)) = body_rows(&view.mask, c.width) else { continue };
        if bottom - top < 50 {
            continue;
        }
        // The body's points seen highest and lowest.
        let row = |x: &Vector3<f64>| c.project(x).v;
        let highest = scaled.iter().min_by(|a, b| row(a).total_cmp(&row(b)));
        let lowest = scaled.iter().max_by(|a, b| row(a).total_cmp(&row(b)));
        let (Some(highest), Some(lowest)) = (highest, lowest) else { continue };
        let Some((placed, (back, up))) = placed_on_rows(c, (highest, top as f64), (lowest, bottom as f64 + 1.0)) else {
            continue;
        };
        if back.abs() < 1.0 && up.abs() < 1.0 && placed.validate().is_ok() {
            largest = largest.max((placed.position - c.position).norm());
            view.camera = placed;
        }
    }
    largest
}

/// Where a standing person can appear in `camera`'s image: the projection of the
/// box x, z ∈ ±0.8 m, y ∈ 0–2.3 m around the world origin (px, clamped; exclusive ends).
pub fn person_box(camera: &Camera) -> (usize, usize, usize, usize) {
    let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
    for x in [-0.8, 0.8] {
        for y in [-0.05, 2.3] {
            for z in [-0.8, 0.8] {
                let p = camera.project(&nalgebra::Vector3::new(x, y, z));
                if p.z > 0.0 {
                    lo = (lo.0.min(p.u), lo.1.min(p.v));
                    hi = (hi.0.max(p.u), hi.1.max(p.v));
                }
            }
        }
    }
    let (w, h) = (camera.width as f64, camera.height as f64);
    let clamp = |x: f64, top: f64| if x.is_finite() { x.clamp(0.0, top) as usize } else { 0 };
    let (i0, j0) = (clamp(lo.0, w), clamp(lo.1, h));
    let (i1, j1) = (
        if hi.0.is_finite() { clamp(hi.0, w) } else { w as usize },
        if hi.1.is_finite() { clamp(hi.1, h) } else { h as usize },
    );
    (i0, j0, i1.max(i0 + 1), j1.max(j0 + 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_camera_placed_on_two_rows_sees_them_there_at_any_tilt() {
        let front = Rig::default_rig().views[0].1.clone();
        let (crown, toe) = (Vector3::new(0.0, 1.72, 0.0), Vector3::new(0.0, 0.0, 0.1));
        for degrees in [0.0, 7.0, -4.0] {
            let tilted = front.tilted_down(f64::to_radians(degrees));
            let (placed, (back, up)) = placed_on_rows(&tilted, (&crown, 150.0), (&toe, 820.0)).expect("placed");
            assert!((placed.project(&crown).v - 150.0).abs() < 1e-9 && (placed.project(&toe).v - 820.0).abs() < 1e-9);
            // Moved back along the horizontal and up only; the tilt kept.
            let moved = placed.position - tilted.position;
            assert!((moved - Vector3::new(0.0, up, back)).norm() < 1e-12, "{moved:?}");
            assert!((placed.tilt_down() - f64::to_radians(degrees)).abs() < 1e-12);
        }
        // Level, it is the closed form the level placement used: d = (f H + (v_b − c_y) δ) / (v_b − v_t).
        let mut mask = vec![0u8; (front.width * front.height) as usize];
        for j in 150..820 {
            mask[j * front.width as usize + 300] = 255;
        }
        let placed = camera_placed_by_mask(&front, &mask, 1.72, 0.0).expect("placed");
        let d = (front.fy * 1.72 + (820.0 - front.cy) * NEARER_FOOT_M) / (820.0 - 150.0);
        assert!((placed.position.z - d).abs() < 1e-9, "{} against {d}", placed.position.z);
        assert!((placed.position.y - (d - NEARER_FOOT_M) * (820.0 - front.cy) / front.fy).abs() < 1e-9);
    }
}
