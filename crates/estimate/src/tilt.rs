//! The tilt of uncalibrated cameras (`--camera-tilt auto`): rough fits at tilts
//! searched one for every view, then each view's own, the lowest energy kept.

use crate::cameras::{TILT_MAX, TILT_STEP, camera_placed_by_mask, cameras_placed_by_body, standing_height_m};
use crate::fitting::fit_views;
use crate::regressors::RegressorSet;
use crate::views::SIDE_RECHECK_IOU;
use crate::warning::Warning;
use bodyshape_fit::{RefineOptions, View};
use bodyshape_scape::ScapeModel;

/// The resolution the search's fits run at ([`fit_views`]'s `max_body_px`).
const TILT_SEARCH_BODY_PX: u32 = 400;
/// How many steps past the best tilt, away from level, [`searched_tilt`] tries
/// before it keeps it. A rough fit can fail at one tilt (an arm held forward, seen
/// from the side, put in the wrong place) and score worse than the tilts either side
/// of it: on a 15°-down pair the rough fits read 3640 level, 1800 at 5°, 1928 at 10°,
/// and with one step the search kept 5.9° (IoU 0.90, volume +3.8%); 15° fits it at
/// IoU 0.99, volume −0.3%.
const TILT_CONFIRM_STEPS: usize = 2;

/// The tilt (rad) in `[−TILT_MAX, TILT_MAX]` that maximises `score` (higher is
/// better; `−∞` where no fit could be made), and every (tilt, score) tried
/// ([`searched_angle`] in steps of [`TILT_STEP`]).
fn searched_tilt(score: impl FnMut(f64) -> f64) -> (f64, Vec<(f64, f64)>) {
    searched_angle(TILT_STEP, TILT_MAX, TILT_CONFIRM_STEPS, score)
}

/// The angle (rad) in `[−max, max]` that maximises `score` (higher is better, `−∞`
/// where it cannot be scored), and every (angle, score) tried: 0 and `step` (and
/// `−step`, where `step` scores no better), then steps outward while the best lies
/// at an end, or while fewer than `beyond` steps past the best on its side away
/// from 0 (down, for the best at 0) have been tried, then two vertices of the
/// parabola through the best and its nearest tried neighbours on either side, each
/// tried and the best kept.
fn searched_angle(step: f64, max: f64, beyond: usize, mut score: impl FnMut(f64) -> f64) -> (f64, Vec<(f64, f64)>) {
    let mut tried: Vec<(f64, f64)> = Vec::new();
    let mut try_at = |t: f64, tried: &mut Vec<(f64, f64)>| {
        if tried.iter().all(|x| (x.0 - t).abs() > 1e-6) {
            let s = score(t);
            tried.push((t, if s.is_finite() { s } else { f64::NEG_INFINITY }));
            tried.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
    };
    // Level, then a step down (phones are mostly held above the body's middle),
    // and a step up only where down fits worse.
    try_at(0.0, &mut tried);
    try_at(step, &mut tried);
    if tried[1].1 <= tried[0].1 {
        // Worse or no better down: up too, so the level answer is bracketed.
        try_at(-step, &mut tried);
    }
    let best = |tried: &[(f64, f64)]| (0..tried.len()).max_by(|&a, &b| tried[a].1.total_cmp(&tried[b].1)).unwrap_or(0);
    loop {
        let (b, n) = (best(&tried), tried.len());
        let at = tried[b].0;
        let away = if at < 0.0 { -1.0 } else { 1.0 };
        // The first of the `beyond` steps past the best, away from 0, not yet tried
        // (within the bound).
        let unconfirmed = (1..=beyond)
            .map(|k| at + away * step * k as f64)
            .filter(|t| t.abs() <= max + 1e-9)
            .find(|t| tried.iter().all(|x| (x.0 - t).abs() > 1e-6));
        let next = if !tried[b].1.is_finite() {
            // Nothing could be scored yet (a steep picture no camera can see level):
            // further down.
            tried[n - 1].0 + step
        } else if b + 1 == n {
            at + step
        } else if b == 0 {
            at - step
        } else if let Some(t) = unconfirmed {
            t
        } else {
            break;
        };
        if next.abs() > max + 1e-9 {
            break;
        }
        try_at(next, &mut tried);
    }
    for _ in 0..2 {
        let b = best(&tried);
        if b == 0 || b + 1 == tried.len() {
            break;
        }
        let ((x0, f0), (x1, f1), (x2, f2)) = (tried[b - 1], tried[b], tried[b + 1]);
        if !(f0.is_finite() && f2.is_finite()) {
            break;
        }
        // Eq. of the parabola's vertex through three points.
        let (p, q) = ((x1 - x0) * (f1 - f2), (x1 - x2) * (f1 - f0));
        let denominator = p - q;
        if denominator.abs() < 1e-15 {
            break;
        }
        let vertex = x1 - 0.5 * ((x1 - x0) * p - (x1 - x2) * q) / denominator;
        try_at(vertex.clamp(x0 + 1e-3, x2 - 1e-3), &mut tried);
    }
    (tried[best(&tried)].0, tried)
}

/// Searches the tilt of estimated cameras (a rough fit per tilt tried, one tilt for every view and then each view's own) and tilts `views`'
/// cameras so; returns the warning that says what was found (none where no tilt
/// could be fitted: the views are then left as they were).
pub fn searched_tilts(
    model: &ScapeModel,
    set: &RegressorSet,
    height_m: f64,
    options: &RefineOptions,
    max_body_px: u32,
    views: &mut Vec<View>,
) -> Option<Warning> {
    let found = TiltSearch { model, set, height_m, options, max_body_px }.run(views)?;
    let tilts = found.views.iter().zip(&found.tilts).map(|(v, t)| (v.name.clone(), *t)).collect();
    *views = found.views;
    Some(Warning::TiltSearched { fits: found.fits, tilts, iou: found.iou, level_iou: found.level_iou })
}

/// The search for uncalibrated cameras' tilt (`--camera-tilt auto`): what its fits
/// need.
struct TiltSearch<'a> {
    model: &'a ScapeModel,
    set: &'a RegressorSet,
    height_m: f64,
    options: &'a RefineOptions,
    max_body_px: u32,
}

/// What [`TiltSearch::run`] found.
struct TiltFound {
    /// Looking down (rad), one per view of `views`.
    tilts: Vec<f64>,
    /// The views with their cameras at those tilts (the side camera on the side that
    /// fitted better).
    views: Vec<View>,
    /// Mean IoU of the rough fits there and level.
    iou: f64,
    level_iou: f64,
    /// Rough fits made.
    fits: usize,
}

impl TiltSearch<'_> {
    /// The search's fits skip the phases that polish an answer (limb set-back, wrist
    /// proposals, hand search, facing phase, outline offset, restart), stop sooner (10 outer
    /// iterations, 0.1%, patience 1) and run at reduced resolution
    /// ([`TILT_SEARCH_BODY_PX`]). On eight 7°-down phone pairs they find the same
    /// tilts as full fits do, within 0.6° of the truth (6.6–7.4°), and the estimates
    /// read volume MAE 0.38% against 0.56%, median 23 s against 27 s.
    fn rough_options(&self) -> RefineOptions {
        RefineOptions {
            limb_reset_rad: 0.0,
            restart_points_off: 0,
            wrist_proposal_rad: 0.0,
            hand_search_rad: 0.0,
            facing_phase: false,
            outline_offset_sigma_px: None,
            outline_offset_keep_from_px: None,
            iterations: 10,
            tolerance: 1e-3,
            patience: 1,
            ..self.options.clone()
        }
    }

    /// `views` with camera k tilted down by `tilts[k]` (rad) from level and placed
    /// from its mask ([`camera_placed_by_mask`]); None where one cannot be.
    fn at_tilts(&self, views: &[View], tilts: &[f64]) -> Option<Vec<View>> {
        let mut trial = views.to_vec();
        for (v, &tilt) in trial.iter_mut().zip(tilts) {
            let level = v.camera.tilted_down(-v.camera.tilt_down());
            v.camera = camera_placed_by_mask(&level, &v.mask, self.height_m, tilt).ok()?;
        }
        Some(trial)
    }

    /// A rough fit of `views`, their cameras then placed again from its body
    /// ([`cameras_placed_by_body`], with two views or more) and fitted again: its mean
    /// IoU, energy and the views as placed. (Without the placement the nearer-foot
    /// guess leaves the cameras a few centimetres off, which read as a tilt: level
    /// phone pictures came out 0–2° up.)
    fn rough_fit(&self, mut views: Vec<View>) -> Option<(f64, f64, Vec<View>)> {
        let px = if self.max_body_px == 0 { TILT_SEARCH_BODY_PX } else { self.max_body_px.min(TILT_SEARCH_BODY_PX) };
        let rough = self.rough_options();
        let fit = |views: &[View]| fit_views(self.model, self.set, views, Some(self.height_m), Some(&rough), px).ok();
        let mut fitted = fit(&views)?;
        if views.len() >= 2 {
            cameras_placed_by_body(&mut views, &fitted.mesh, standing_height_m(self.model, &fitted), self.height_m);
            fitted = fit(&views)?;
        }
        let mean_iou = fitted.iou.iter().map(|x| x.1).sum::<f64>() / fitted.iou.len().max(1) as f64;
        Some((mean_iou, fitted.energy, views))
    }

    /// The tilt, shared by every view, whose rough fit has the lowest energy
    /// ([`searched_tilt`]; the energy, not the IoU, since it is smooth about its
    /// minimum where the IoU has a corner). At each tilt a side picture whose fit
    /// reads under [`SIDE_RECHECK_IOU`] is fitted from the other side of the body
    /// too, and the better IoU kept (the side reading was chosen with level cameras,
    /// which a tilted picture can mislead). Then, with two views or more, each view's
    /// own tilt is searched from it ([`TiltSearch::each_view`]). None where no tilt
    /// could be fitted.
    fn run(&self, views: &[View]) -> Option<TiltFound> {
        let mut fitted: Vec<(f64, f64, f64, Vec<View>)> = Vec::new();
        let mut fits = 0;
        let score = |tilt: f64| -> f64 {
            let Some(trial) = self.at_tilts(views, &vec![tilt; views.len()]) else { return f64::NEG_INFINITY };
            fits += 1;
            let side = trial.iter().position(|v| v.name == "side");
            let mut best = self.rough_fit(trial.clone());
            if let (true, Some(k)) = (best.as_ref().is_none_or(|b| b.0 < SIDE_RECHECK_IOU), side) {
                let mut other = trial;
                other[k].camera = other[k].camera.opposite_side();
                fits += 1;
                if let Some(r) = self.rough_fit(other).filter(|r| best.as_ref().is_none_or(|b| r.0 > b.0)) {
                    best = Some(r);
                }
            }
            let Some((iou, energy, chosen)) = best else { return f64::NEG_INFINITY };
            fitted.push((tilt, iou, energy, chosen));
            -energy
        };
        let (tilt, _) = searched_tilt(score);
        let level_iou = fitted.iter().find(|x| x.0 == 0.0).map_or(f64::NAN, |x| x.1);
        let (tilt, iou, energy, views) = fitted.into_iter().find(|x| x.0 == tilt)?;
        let common = TiltFound { tilts: vec![tilt; views.len()], views, iou, level_iou, fits };
        Some(if common.views.len() >= 2 { self.each_view(common, energy) } else { common })
    }

    /// Two pictures taken at different tilts (front 7°, side 2° down) share one tilt
    /// between them in [`TiltSearch::run`]'s first search, and the body takes the
    /// difference (volume MAE 1.15%, chest 12 mm on eight such pairs). This searches
    /// each view's own tilt in turn, the others held ([`searched_angle`] about its
    /// current tilt in steps of [`TILT_VIEW_STEP`] up to [`TILT_VIEW_MAX`] away),
    /// by the same rough fits (three to five a view); `energy` is the shared tilt's.
    /// On the same pairs: front 5.2–9.3°, side 1.5–3.2°, volume MAE 0.33%, chest
    /// 4.9 mm.
    fn each_view(&self, common: TiltFound, energy: f64) -> TiltFound {
        let mut found = common;
        let mut energy = energy;
        for k in 0..found.views.len() {
            let mut fitted: Vec<(f64, f64, f64, Vec<View>)> = Vec::new();
            let base = found.tilts.clone();
            let score = |d: f64| -> f64 {
                if d == 0.0 {
                    return -energy;
                }
                let mut tilts = base.clone();
                tilts[k] += d;
                let Some(trial) = self.at_tilts(&found.views, &tilts) else { return f64::NEG_INFINITY };
                found.fits += 1;
                let Some((iou, e, placed)) = self.rough_fit(trial) else { return f64::NEG_INFINITY };
                fitted.push((d, iou, e, placed));
                -e
            };
            let (d, _) = searched_angle(TILT_VIEW_STEP, TILT_VIEW_MAX, 1, score);
            if let Some((_, iou, e, views)) = fitted.into_iter().find(|x| x.0 == d) {
                found.tilts[k] += d;
                found.views = views;
                found.iou = iou;
                energy = e;
            }
        }
        found
    }
}

/// [`TiltSearch::each_view`]'s first step and bound (rad): a view's tilt moved up to
/// 12° from the one shared by every view.
const TILT_VIEW_STEP: f64 = 3.0 * std::f64::consts::PI / 180.0;
const TILT_VIEW_MAX: f64 = 12.0 * std::f64::consts::PI / 180.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tilt_search_finds_a_smooth_or_cornered_best() {
        for truth in [7.0f64, 0.0, -3.0, 13.5] {
            let t0 = truth.to_radians();
            for (shape, within) in [("smooth", 0.05), ("cornered", 0.6)] {
                let score = |t: f64| if shape == "smooth" { -(t - t0).powi(2) } else { -(t - t0).abs() };
                let (found, tried) = searched_tilt(score);
                assert!((found - t0).abs().to_degrees() < within, "{shape} {truth}°: {:.2}°", found.to_degrees());
                assert!(tried.len() <= 8, "{} tries", tried.len());
            }
        }
        // A rough fit that failed at one tilt (10°) hides a better one past it (15°,
        // an eye-level phone pair's energies): the search steps on past the best and
        // finds it.
        let energy = |t: f64| match t.to_degrees().round() as i64 {
            0 => 3640.0,
            5 => 1800.0,
            10 => 1928.0,
            d => 142.0 + 60.0 * (t.to_degrees() - 15.0).powi(2) + if d > 20 { 1e4 } else { 0.0 },
        };
        let (found, _) = searched_tilt(|t| -energy(t));
        assert!((found.to_degrees() - 15.0).abs() < 0.5, "{:.2}°", found.to_degrees());
        // A steep picture no camera can see level or at 5° or 10° (−∞ there): the
        // search steps down until one can, then finds the best past it.
        let steep = |t: f64| if t < 12f64.to_radians() { f64::NEG_INFINITY } else { -(t - 22f64.to_radians()).powi(2) };
        let (found, _) = searched_tilt(steep);
        assert!((found.to_degrees() - 22.0).abs() < 0.05, "{:.2}°", found.to_degrees());
        // A tilt no camera can take scores −∞: never chosen.
        let (found, _) = searched_tilt(|t| if t < 0.0 { f64::NEG_INFINITY } else { -t });
        assert_eq!(found, 0.0);
        // A view's own tilt, searched about the shared one: within its bound, or at it.
        let (step, max) = (TILT_VIEW_STEP, TILT_VIEW_MAX);
        let (found, _) = searched_angle(step, max, 1, |d| -(d + 5f64.to_radians()).powi(2));
        assert!((found.to_degrees() + 5.0).abs() < 0.05, "{:.2}°", found.to_degrees());
        let (found, _) = searched_angle(step, max, 1, |d| -(d - 20f64.to_radians()).powi(2));
        assert!((found - max).abs() < 1e-9, "{:.2}°", found.to_degrees());
    }
}
