//! The refinement's driver: from each start, the phases of [`crate::schedule`] run
//! in turn (a damped Gauss–Newton step on the current linearisation, a true rebuild
//! once a joint has turned past `relinearise_rad`, new correspondences), then the
//! proposals of [`crate::proposals`] on masks, the outline offset's check, and the
//! restart where the answer leaves part of the masks off; the lowest energy is kept.

use crate::descent::*;
use crate::energy::*;
use crate::linear_body::LinearBody;
use crate::options::RefineOptions;
use crate::proposals::*;
use crate::schedule::*;
use crate::view::*;
use bodyshape_body::Pose;
use bodyshape_scape::ScapeModel;
use bodyshape_synth::raster::rasterise_mask;
use nalgebra::Vector3;
use rayon::prelude::*;

/// Restarts (Sigal et al. 2007): [`refine`] from each start `(β [K], pose)` — the
/// blended regression and, where the regressor's mixture is ambiguous, each likely
/// expert's answer — keeping the fit of lowest [`Terms::start_free`] energy. The
/// starts run in parallel.
pub fn refine_best(
    model: &ScapeModel,
    images: &Images,
    starts: &[(Vec<f64>, Pose)],
    options: &RefineOptions,
) -> Result<Fit, FitError> {
    let fits: Vec<Fit> =
        starts.par_iter().map(|(beta, pose)| refine(model, images, beta, pose, options)).collect::<Result<_, _>>()?;
    fits.into_iter().min_by(|a, b| a.terms.start_free().total_cmp(&b.terms.start_free())).ok_or(FitError::NoStarts)
}

/// Refines β, the pose and the placement from the regressor's `beta`/`pose` against
/// `images` (see the module docs): a damped Gauss–Newton step on the current
/// linearisation, a true rebuild at the new pose once a joint has turned more than
/// `relinearise_rad`, then new rims and correspondences; each phase ends at its best
/// state once the energy has failed to fall `patience` + 1 times. Phases: the
/// placement alone (`placement_truncate_px`), the silhouettes coarse to fine, with
/// photos the edge and shading terms, then outlines matched by facing
/// (`facing_phase`). Where the answer leaves a part off the masks' outlines, once
/// more from the reflected start ([`RefineOptions::restart_points_off`]) and, where
/// the start turns a wrist, from the start with both hands in line
/// ([`RefineOptions::wrist_in_line_rad`]); the lowest energy is kept.
pub fn refine(
    model: &ScapeModel,
    images: &Images,
    beta: &[f64],
    pose: &Pose,
    options: &RefineOptions,
) -> Result<Fit, FitError> {
    let fit = refine_from(model, images, beta, pose, options)?;
    if options.restart_points_off == 0 || fit.outline_points_off < options.restart_points_off {
        return Ok(fit);
    }
    let reflected = reflected_start(beta, &fit.beta, options.restart_reflection);
    let mut starts = vec![(reflected, pose.clone())];
    let wrists: Vec<usize> = WRISTS.iter().filter_map(|n| model.body.skeleton.index(n)).collect();
    if let Some(in_line) = wrists_in_line(&wrists, pose, options.wrist_in_line_rad) {
        starts.push((beta.to_vec(), in_line));
    }
    let mut iterations = fit.iterations;
    let mut best = fit;
    for (b, p) in &starts {
        let again = refine_from(model, images, b, p, options)?;
        iterations += again.iterations;
        if again.terms.start_free() < best.terms.start_free() {
            best = Fit { restarted: true, ..again };
        }
    }
    Ok(Fit { iterations, ..best })
}

/// `pose` with the joints `wrists` (skeleton indices) in line with their forearms (no
/// turn), where any of them is turned more than `min_rad` (`None` otherwise, or where
/// `min_rad` is 0): the restart's other start ([`RefineOptions::wrist_in_line_rad`]).
pub(crate) fn wrists_in_line(wrists: &[usize], pose: &Pose, min_rad: f64) -> Option<Pose> {
    let turned = |j: usize| pose.axis_angle.get(j).is_some_and(|w| w.norm() > min_rad);
    if min_rad <= 0.0 || !wrists.iter().any(|&j| turned(j)) {
        return None;
    }
    let mut in_line = pose.clone();
    for &j in wrists {
        if let Some(w) = in_line.axis_angle.get_mut(j) {
            *w = Vector3::zeros();
        }
    }
    Some(in_line)
}

/// [`refine`] from one start, without the restart: the phases of
/// [`crate::schedule::phases`], then (on masks) the proposals, then the outline
/// offset's check.
pub(crate) fn refine_from(
    model: &ScapeModel,
    images: &Images,
    beta: &[f64],
    pose: &Pose,
    options: &RefineOptions,
) -> Result<Fit, FitError> {
    let body = LinearBody::new(model, beta, pose);
    // θ with the outline offset's slot (0 px).
    let theta: Vec<f64> = body.initial_theta(beta).into_iter().chain([0.0]).collect();
    let fitting = Fitting {
        model,
        mean: &model.shape.prior_mean,
        cov: &model.shape.prior_covariance,
        root_reference: body.root_world(&theta).0,
    };
    let pose_change = vec![0.0; 3 * body.joints.len()];
    // With a threshold for keeping the offset, the phases take the masks as exact and
    // a Gauss–Newton step from their answer reads the offset (below).
    let exact_masks;
    let (options, offset_check) = match (options.outline_offset_sigma_px, options.outline_offset_keep_from_px) {
        (Some(_), Some(keep_from)) => {
            exact_masks = RefineOptions { outline_offset_sigma_px: None, ..options.clone() };
            (&exact_masks, Some((options, keep_from)))
        }
        _ => (options, None),
    };
    let levels = pyramid(images, options.pyramid_levels)?;
    let schedule = phases(images, &levels, options);
    let mut run = Run { iterations: 0, state: (body, theta, pose_change), corr: Vec::new(), energy: f64::INFINITY };
    run_phases(&fitting, &schedule, options, &mut run)?;
    // With the photo terms on the proposals and the search would cost twice what they
    // cost on masks (every step reads the edges and the shading), and those fits
    // start better.
    if !uses_photo(images, options) {
        polish(&fitting, &schedule, options, pose, &mut run)?;
    }
    let mut outline_offset_seen_px = None;
    if let Some((with_offset, keep_from)) = offset_check {
        // One Gauss–Newton step from the answer with the offset free reads it (with
        // the shape, pose and placement free to follow); where it is large enough to
        // keep, the whole fit runs again with it.
        let check =
            RefineOptions { outline_offset_sigma_px: with_offset.outline_offset_sigma_px, ..schedule.last.clone() };
        let (body, theta, pose_change) = &run.state;
        let problem = fitting.problem(body, images, pose_change, &check)?;
        let seen = problem.offset_step(theta, &run.corr);
        outline_offset_seen_px = Some(seen);
        if seen.abs() >= keep_from {
            let throughout = RefineOptions { outline_offset_keep_from_px: None, ..with_offset.clone() };
            let mut fit = refine_from(model, images, beta, pose, &throughout)?;
            fit.iterations += run.iterations;
            fit.outline_offset_seen_px = outline_offset_seen_px;
            return Ok(fit);
        }
    }
    let images = schedule.phases.last().map_or(images, |p| p.images);
    let mut fit = answer(&fitting, images, options, run)?;
    fit.outline_offset_seen_px = outline_offset_seen_px;
    Ok(fit)
}

/// Where one refinement stands as its phases and proposals run: the steps taken,
/// `(body, θ, joint changes [3J] (rad))`, the correspondences at θ and the energy.
pub(crate) struct Run {
    pub(crate) iterations: usize,
    pub(crate) state: (LinearBody, Vec<f64>, Vec<f64>),
    pub(crate) corr: Vec<Correspondences>,
    pub(crate) energy: f64,
}

impl Run {
    /// Takes a proposal's state, correspondences and energy.
    pub(crate) fn take(&mut self, (state, corr, energy): Proposed) {
        self.state = state;
        (self.corr, self.energy) = (corr, energy);
    }
}

/// The elbow proposals of `options` ([`RefineOptions::elbow_proposal_rad`]).
pub(crate) fn elbow_turns(options: &RefineOptions) -> Turns<'static> {
    Turns {
        joints: &ELBOWS,
        axes: &[0],
        angle: options.elbow_proposal_rad,
        descended: options.elbow_proposals_descended,
    }
}

/// Runs the schedule's phases in turn. The facing phase's answer is kept only
/// where the energy with every outline matched, which the earlier phases
/// minimised, falls too; with photos the elbow proposals run on the silhouettes'
/// answer, before the photo terms (whose steps cost several times theirs).
pub(crate) fn run_phases(
    fitting: &Fitting,
    schedule: &Schedule,
    options: &RefineOptions,
    run: &mut Run,
) -> Result<(), FitError> {
    let photo_silhouettes = schedule.position(PhaseKind::Silhouettes);
    let elbows = elbow_turns(options);
    for (k, phase) in schedule.phases.iter().enumerate() {
        let (level, current) = (phase.images, &phase.options);
        if !current.match_facing {
            let ((b, t, p, c, e), steps) = fitting.descend(level, current, run.state.clone())?;
            run.iterations += steps;
            run.take(((b, t, p), c, e));
            if photo_silhouettes == Some(k) && elbows.angle > 0.0 && elbows.descended > 0 {
                let (proposed, steps) =
                    fitting.propose_turns(level, (current, options), &run.state, run.energy, &elbows)?;
                run.iterations += steps;
                if let Some(p) = proposed {
                    run.take(p);
                }
            }
            continue;
        }
        let ((facing, c, e), steps) = fitting.descend_and_compare(level, current, current, run.state.clone())?;
        run.iterations += steps;
        if e < run.energy {
            run.take((facing, c, e));
        }
    }
    Ok(())
}

/// On masks, after the phases: each limb led far off set back to `start`'s turns,
/// the wrists' and elbows' proposals, and each hand placed by overlap; each kept
/// where it lowers the energy (the hands: the pixels off).
pub(crate) fn polish(
    fitting: &Fitting,
    schedule: &Schedule,
    options: &RefineOptions,
    start: &Pose,
    run: &mut Run,
) -> Result<(), FitError> {
    let last = &schedule.last;
    let (level, current) = schedule.phases.last().map_or((schedule.phases[0].images, last), |p| (p.images, &p.options));
    if options.limb_reset_rad > 0.0 {
        let settle = settling(last, options);
        for chain in LIMBS {
            if chain_turn(&run.state, chain, options) <= options.limb_reset_rad {
                continue;
            }
            let set_back = limb_set_back(fitting.model, &run.state, start, chain);
            let ((candidate, c, e), steps) = fitting.descend_and_compare(level, &settle, current, set_back)?;
            run.iterations += steps;
            if e < run.energy {
                run.take((candidate, c, e));
            }
        }
    }
    let wrists = Turns {
        joints: &WRISTS,
        axes: &[0, 1, 2],
        angle: options.wrist_proposal_rad,
        descended: options.wrist_proposals_descended,
    };
    for turns in [wrists, elbow_turns(options)].iter().filter(|t| t.angle > 0.0 && t.descended > 0) {
        let (proposed, steps) = fitting.propose_turns(level, (current, options), &run.state, run.energy, turns)?;
        run.iterations += steps;
        if let Some(p) = proposed {
            run.take(p);
        }
    }
    // Outlines moved by a fitted offset are not the masks' pixels: no search.
    if options.hand_search_rad > 0.0 && options.outline_offset_sigma_px.is_none() {
        let (placed, steps) = fitting.place_hands_by_overlap(level, current, options, &run.state)?;
        run.iterations += steps;
        if let Some((s, c, _)) = placed {
            run.state = s;
            run.corr = c;
        }
    }
    Ok(())
}

/// The fit at `run`'s state: β, the pose, the placement, the terms, the mesh, each
/// view's IoU (the fitted outline moved by the offset) and β's Laplace covariance
/// `[K × K]` (the inverse of the Gauss–Newton Hessian's β block; empty where singular).
pub(crate) fn answer(fitting: &Fitting, images: &Images, options: &RefineOptions, run: Run) -> Result<Fit, FitError> {
    let k = fitting.model.components();
    let Run { iterations, state: (body, theta, pose_change), corr, .. } = run;
    let problem = fitting.problem(&body, images, &pose_change, options)?;
    let layout = body.layout();
    let mesh = problem.mesh(&theta);
    let offset = problem.outline_offset(&theta);
    let iou = images
        .views
        .iter()
        .map(|v| {
            let fitted = outline_moved(rasterise_mask(&mesh, &v.camera), v.camera.width, v.camera.height, offset);
            (v.name.clone(), crate::energy::iou(&fitted, &v.mask))
        })
        .collect();
    let (h, _) = problem.normal_equations(&theta, &corr);
    let n = h.nrows();
    let mut regularised = h.clone();
    for c in 0..n {
        if regularised[(c, c)] == 0.0 {
            regularised[(c, c)] = 1.0;
        }
    }
    let beta_covariance = regularised
        .cholesky()
        .map(|c| {
            let inv = c.inverse();
            (0..k).flat_map(|r| (0..k).map(move |q| (r, q))).map(|(r, q)| inv[(r, q)]).collect()
        })
        .unwrap_or_default();
    Ok(Fit {
        beta: theta[layout.shape()].to_vec(),
        pose: body.pose_after(&theta),
        translation: Vector3::from_column_slice(&theta[layout.translation()]),
        turn: theta[layout.turn()],
        terms: problem.terms(&theta, &corr),
        mesh,
        iou,
        iterations,
        outline_offset_px: offset,
        outline_offset_seen_px: None,
        beta_covariance,
        outline_points_off: outline_points_off(&corr),
        restarted: false,
    })
}
