//! Which views the regressors read, and as which trained view: the direction each
//! camera sees the body from, and which side of the body a side picture shows.

use crate::regressors::{RegressorSet, pick_regressor};
use crate::starts::{regression_starts, trained_direction};
use crate::warning::Warning;
use anyhow::{Context, Result, bail};
use bodyshape_fit::View;
use bodyshape_scape::ScapeModel;
use nalgebra::Vector3;

/// Largest angle (about the vertical) between the direction from the body to a view's
/// camera and a trained view's direction for [`regression_views`] to read the view as
/// that one. The regressors learned cameras at those directions (jittered in distance,
/// height and tilt, not round the body); on 12 clean bodies a side camera 2° round
/// regressed as the side view gave 1.84 mm posed vertex error (2.32 left to the
/// refinement), 5° round 2.49 (2.47), 10° round 2.26 mm (1.82), 20° round 2.74
/// (1.80); 45° round, left to the refinement, 1.98 (docs/log/13-commands-measured.md, "More views").
pub const READABLE_VIEW_DEG: f64 = 5.0;

/// Beyond [`READABLE_VIEW_DEG`], the angle within which a front view is still read
/// rather than none (with the side view in the same range): the regressors then read
/// views they were not trained on, and say so (more than 30° round is warned of).
pub const LOOSE_READABLE_VIEW_DEG: f64 = 30.0;

/// The regressors' names of the views they were trained on, in their settings' order.
pub const TRAINED_VIEWS: [&str; 2] = ["front", "side"];

/// Horizontal unit direction (world) from the body toward the camera of `view`: from
/// the ground point below its silhouette ([`bodyshape_features::rectify::ground_point`]),
/// else against the camera's optical axis. None for a camera looking straight down.
fn toward_camera(view: &View) -> Option<Vector3<f64>> {
    let (w, h) = (view.camera.width, view.camera.height);
    let ground = bodyshape_features::contour::outer_contour(&view.mask, w, h)
        .ok()
        .and_then(|c| bodyshape_features::rectify::ground_point(&c, &view.camera).ok());
    if let Some(g) = ground {
        return Some(g.toward_camera);
    }
    let axis = view.camera.rotation.row(2).transpose();
    Vector3::new(-axis.x, 0.0, -axis.z).try_normalize(1e-9)
}

/// Angle (°, about the vertical) between `view`'s camera as seen from the body and the
/// trained view `name`'s direction, the side either way
/// ([`crate::starts::seen_mirrored`]).
fn angle_from_trained(view: &View, name: &str) -> f64 {
    let (Some(d), Some(t)) = (toward_camera(view), trained_direction(name)) else {
        return 180.0;
    };
    d.dot(&t).max(d.dot(&Vector3::new(-t.x, t.y, t.z))).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The views the regressors read, each named as the trained view it stands for
/// ([`TRAINED_VIEWS`], in that order): for each trained view the view of `views` whose
/// camera the body sees nearest its direction (one so named first). Front and side
/// are both read when both lie within [`READABLE_VIEW_DEG`]; else the front alone when
/// it does; else both, or the front alone, within [`LOOSE_READABLE_VIEW_DEG`]; else
/// the views named as trained views, whatever their cameras (the regression warns).
/// The other views (a back or three-quarter camera, a side camera well round) join the
/// refinement only. Also returns a note for each view read under another name or left
/// to the refinement.
pub fn regression_views(views: &[View]) -> (Vec<View>, Vec<Warning>) {
    let nearest = |name: &str| -> Option<(usize, f64)> {
        views
            .iter()
            .enumerate()
            .map(|(k, v)| (k, angle_from_trained(v, name) - if v.name == name { 1e-9 } else { 0.0 }))
            .filter(|(_, a)| *a <= LOOSE_READABLE_VIEW_DEG)
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let (front, side) = (nearest("front"), nearest("side"));
    let within = |c: Option<(usize, f64)>, limit: f64| c.filter(|(_, a)| *a <= limit).map(|(k, _)| k);
    let chosen: Vec<(usize, &str)> = match (within(front, READABLE_VIEW_DEG), within(side, READABLE_VIEW_DEG)) {
        (Some(f), Some(s)) => vec![(f, "front"), (s, "side")],
        (Some(f), None) => vec![(f, "front")],
        _ => match (within(front, LOOSE_READABLE_VIEW_DEG), within(side, LOOSE_READABLE_VIEW_DEG)) {
            (Some(f), Some(s)) => vec![(f, "front"), (s, "side")],
            (Some(f), None) => vec![(f, "front")],
            _ => {
                let named = views.iter().filter(|v| TRAINED_VIEWS.contains(&v.name.as_str())).cloned().collect();
                return (named, Vec::new());
            }
        },
    };
    let mut notes = Vec::new();
    for (k, v) in views.iter().enumerate() {
        match chosen.iter().find(|(c, _)| *c == k) {
            Some((_, role)) if v.name != *role => {
                notes.push(Warning::RegressedAs { view: v.name.clone(), role: role.to_string() })
            }
            Some(_) => {}
            None if TRAINED_VIEWS.contains(&v.name.as_str()) => notes.push(Warning::TrainedViewRefinedOnly {
                view: v.name.clone(),
                degrees: angle_from_trained(v, &v.name),
            }),
            None => notes.push(Warning::OtherViewRefinedOnly { view: v.name.clone() }),
        }
    }
    let reading = chosen.iter().map(|(k, role)| View { name: role.to_string(), ..views[*k].clone() }).collect();
    (reading, notes)
}

/// [`regression_views`], or an error when the regressors can read none of `views`.
pub(crate) fn readable_views(views: &[View]) -> Result<(Vec<View>, Vec<Warning>)> {
    let (reading, notes) = regression_views(views);
    if reading.is_empty() {
        let names: Vec<&str> = views.iter().map(|v| v.name.as_str()).collect();
        bail!(
            "none of the views ({}) sees the body as the regressors were trained to (from the front, a camera toward +z, or from the side, toward +x or −x, within {LOOSE_READABLE_VIEW_DEG}° about the vertical): at least one must, the others then join the refinement",
            names.join(", ")
        );
    }
    Ok((reading, notes))
}

/// Mean silhouette IoU over the views the regressor reads ([`regression_views`]) of
/// its first start, a measure of how well it could read them.
fn start_iou(model: &ScapeModel, set: &RegressorSet, views: &[View], height_m: Option<f64>) -> Result<f64> {
    let (views, _) = readable_views(views)?;
    let (reg, setting) = pick_regressor(set, &views, height_m)?;
    let regressed = regression_starts(model, reg, &setting, &views, height_m.unwrap_or(0.0))?;
    let (beta, pose) = regressed.starts.first().context("the regressor gave no start")?;
    let mesh = model.body(beta, pose).mesh;
    let sum: f64 = views
        .iter()
        .map(|v| bodyshape_fit::iou(&bodyshape_synth::raster::rasterise_mask(&mesh, &v.camera), &v.mask))
        .sum();
    Ok(sum / views.len().max(1) as f64)
}

/// How much better (mean IoU of the start) the other side must read before an
/// uncalibrated side picture is taken as showing the body's right side (the wrong
/// reading's start scores 0.4–0.65 against 0.9–0.97, 16 bodies each way), and before a
/// calibrated one is reported as probably misplaced.
pub(crate) const OTHER_SIDE_MARGIN: f64 = 0.02;
const MISPLACED_SIDE_MARGIN: f64 = 0.15;

/// For views whose cameras were assumed or estimated, not calibrated: whether the
/// "side" picture shows the body's right side (camera at −x) rather than the left one
/// the rig assumes. Both readings are regressed ([`start_iou`]); the side camera is
/// moved to the other side ([`Camera::opposite_side`]) when that reading's start fits
/// the masks better by [`OTHER_SIDE_MARGIN`]. Returns both IoUs (as given, other side)
/// when the other side reads better. `calibrated`: only report, never move, and only
/// past [`MISPLACED_SIDE_MARGIN`].
pub(crate) fn choose_side_reading(
    model: &ScapeModel,
    set: &RegressorSet,
    views: &mut [View],
    height_m: Option<f64>,
    calibrated: bool,
) -> Result<Option<(f64, f64)>> {
    let Some(k) = views.iter().position(|v| v.name == "side") else { return Ok(None) };
    let assumed = start_iou(model, set, views, height_m)?;
    let mut other: Vec<View> = views.to_vec();
    other[k].camera = other[k].camera.opposite_side();
    let opposite = start_iou(model, set, &other, height_m)?;
    if calibrated {
        return Ok((opposite > assumed + MISPLACED_SIDE_MARGIN).then_some((assumed, opposite)));
    }
    if opposite > assumed + OTHER_SIDE_MARGIN {
        views[k].camera = other[k].camera.clone();
        return Ok(Some((assumed, opposite)));
    }
    Ok(None)
}

/// The worst view's IoU under which an uncalibrated side picture is fitted from the
/// other side of the body too: fits read from the correct side score 0.96–0.99 on
/// eight phone-rig photo pairs, the one read from the wrong side 0.81.
pub(crate) const SIDE_RECHECK_IOU: f64 = 0.9;

/// Whether the "side" view's camera stands at +x (sees the body's left side); None
/// without a side view.
pub(crate) fn side_camera_at_plus_x(views: &[View]) -> Option<bool> {
    views.iter().find(|v| v.name == "side").map(|v| v.camera.position.x > 0.0)
}

/// The tilt search fits a poorly fitting side picture from both sides at each tilt
/// and keeps the better ([`TiltSearch::run`]), which can undo the reading
/// [`choose_side_reading`] made with level cameras: where the side camera moved
/// (`before`, `after`: [`side_camera_at_plus_x`]), the level reading's warning is
/// replaced by one that says where the camera ended.
pub(crate) fn side_reading_after_search(before: Option<bool>, after: Option<bool>, warnings: &mut Vec<Warning>) {
    let (Some(was), Some(now)) = (before, after) else { return };
    if was == now {
        return;
    }
    warnings.retain(|w| !matches!(w, Warning::SideShowsRight { .. }));
    warnings.push(Warning::SideReadAfterTiltSearch { at_plus_x: now });
}

/// A view named `name` whose camera stands `degrees` round the vertical from the
/// default front camera (toward +x), level, looking at the origin; its mask empty,
/// so its direction comes from the optical axis.
#[cfg(test)]
pub(crate) fn view_round(name: &str, degrees: f64) -> View {
    use bodyshape_synth::{Camera, Rig};
    let front = Rig::default_rig().views[0].1.clone();
    let turn = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), degrees.to_radians());
    let camera =
        Camera { position: turn * front.position, rotation: front.rotation * turn.inverse().into_inner(), ..front };
    let mask = vec![0; (camera.width * camera.height) as usize];
    View { name: name.into(), camera, mask, photo: None }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(views: &[View]) -> Vec<String> {
        regression_views(views).0.iter().map(|v| v.name.clone()).collect()
    }

    #[test]
    fn a_side_reading_the_tilt_search_undid_is_reported_as_it_ended() {
        let estimated = Warning::DefaultRigAssumed;
        let level = Warning::SideShowsRight { assumed_iou: 0.5, opposite_iou: 0.9 };
        let mut warnings = vec![estimated.clone(), level.clone()];
        side_reading_after_search(Some(false), Some(false), &mut warnings);
        assert_eq!(warnings.len(), 2, "kept where the search kept the side");
        side_reading_after_search(Some(false), Some(true), &mut warnings);
        assert_eq!(warnings, [estimated, Warning::SideReadAfterTiltSearch { at_plus_x: true }]);
        let text = warnings[1].to_string();
        assert!(text.contains("left side at the searched tilt") && text.ends_with("+x"), "{text}");
        let mut warnings = Vec::new();
        side_reading_after_search(Some(true), Some(false), &mut warnings);
        let text = warnings[0].to_string();
        assert!(text.contains("right side") && text.ends_with("−x"), "{text}");
        side_reading_after_search(None, Some(true), &mut warnings);
        assert_eq!(warnings.len(), 1);
    }

    #[test]
    fn views_are_read_by_where_their_cameras_stand() {
        assert!((angle_from_trained(&view_round("x", 90.0), "side")).abs() < 1e-6);
        assert!((angle_from_trained(&view_round("x", -90.0), "side")).abs() < 1e-6, "the side from either side");
        assert!((angle_from_trained(&view_round("x", 20.0), "front") - 20.0).abs() < 1e-6);
        // Named views where they were trained; another name read by where it stands.
        assert_eq!(read(&[view_round("front", 0.0), view_round("side", 90.0)]), ["front", "side"]);
        let (reading, notes) = regression_views(&[view_round("left", 88.0), view_round("front", 0.0)]);
        assert_eq!(reading.iter().map(|v| v.name.as_str()).collect::<Vec<_>>(), ["front", "side"]);
        assert_eq!(notes[0], Warning::RegressedAs { view: "left".into(), role: "side".into() });
        // A "side" camera 45° round, a back camera: the refinement's only.
        let (reading, notes) =
            regression_views(&[view_round("front", 0.0), view_round("side", 45.0), view_round("back", 180.0)]);
        assert_eq!(reading.len(), 1);
        assert!(
            notes.iter().any(|n| matches!(n, Warning::TrainedViewRefinedOnly { view, degrees }
                if view == "side" && (degrees - 45.0).abs() < 1e-6)),
            "{notes:?}"
        );
        assert!(notes.contains(&Warning::OtherViewRefinedOnly { view: "back".into() }), "{notes:?}");
        assert!(notes.iter().any(|n| n.to_string().contains("45° round")), "{notes:?}");
        // Nothing close: both within 30° read; nothing within 30°: the named views.
        assert_eq!(read(&[view_round("front", 12.0), view_round("side", 100.0)]), ["front", "side"]);
        assert_eq!(read(&[view_round("front", 40.0)]), ["front"]);
        assert!(read(&[view_round("back", 180.0)]).is_empty());
    }
}
