//! Ways out of local minima, each kept only where the energy (or the pixels the
//! views disagree on) falls: limbs led far off set back to the start, wrists and
//! elbows turned a few degrees either way, each hand placed by the pixels near it.

use crate::descent::*;
use crate::energy::*;
use crate::hand_overlap::PartOverlap;
use crate::linear_body::{LinearBody, REFINED_JOINTS};
use crate::options::{RefineOptions, joint_sigma};
use crate::schedule::settling;
use crate::view::*;
use bodyshape_body::Pose;
use bodyshape_scape::ScapeModel;
use bodyshape_synth::raster::rasterise_mask;
use nalgebra::Vector3;
use rayon::prelude::*;

/// The proposals of [`Fitting::propose_turns`]: which joints, about which of their
/// own axes (0–2), by how much (rad), and how many of the turned are descended.
pub(crate) struct Turns<'n> {
    pub(crate) joints: &'n [&'n str],
    pub(crate) axes: &'n [usize],
    pub(crate) angle: f64,
    pub(crate) descended: usize,
}

impl Fitting<'_> {
    /// The energy with every outline matched at `(body, θ, joint changes)` under
    /// `options`, and the correspondences it was taken with.
    pub(crate) fn plain_energy(
        &self,
        images: &Images,
        options: &RefineOptions,
        (body, theta, pose_change): &(LinearBody, Vec<f64>, Vec<f64>),
    ) -> Result<(Vec<Correspondences>, f64), FitError> {
        let plain = RefineOptions { match_facing: false, ..options.clone() };
        let problem = self.problem(body, images, pose_change, &plain)?;
        let c = problem.correspondences(theta);
        let e = problem.terms(theta, &c).total();
        Ok((c, e))
    }

    /// `from` descended under `descent`, with its correspondences and its energy with
    /// every outline matched under `compare`, and the steps taken.
    pub(crate) fn descend_and_compare(
        &self,
        images: &Images,
        descent: &RefineOptions,
        compare: &RefineOptions,
        from: (LinearBody, Vec<f64>, Vec<f64>),
    ) -> Result<(Proposed, usize), FitError> {
        let ((b, t, p, _, _), steps) = self.descend(images, descent, from)?;
        let answer = (b, t, p);
        let (c, e) = self.plain_energy(images, compare, &answer)?;
        Ok(((answer, c, e), steps))
    }

    /// Proposals out of a limb's local minimum (see
    /// [`RefineOptions::wrist_proposal_rad`] and
    /// [`RefineOptions::elbow_proposal_rad`]): each of `turns.joints` turned by ±
    /// `turns.angle` (rad) about each of `turns.axes` (its own frame), the
    /// `turns.descended` whose energy is lowest as turned descended a few steps (in
    /// parallel, as rigid turns of the linearised body), the best of them settled with
    /// the last phase's settings. Returns it where its energy is below `energy`, and
    /// the steps taken.
    pub(crate) fn propose_turns(
        &self,
        images: &Images,
        (last, options): (&RefineOptions, &RefineOptions),
        state: &(LinearBody, Vec<f64>, Vec<f64>),
        energy: f64,
        turns: &Turns,
    ) -> Result<(Option<Proposed>, usize), FitError> {
        /// Steps each proposal descends: enough to tell a hand that found its true
        /// place from one that falls back.
        const PROPOSAL_STEPS: usize = 3;
        let settle = settling(last, options);
        // No rebuild while a proposal descends: the hand turns as a rigid part.
        let proposal =
            RefineOptions { iterations: PROPOSAL_STEPS, relinearise_rad: std::f64::consts::PI, ..settle.clone() };
        let (body, theta, pose_change) = state;
        let layout = body.layout();
        let problem = self.problem(body, images, pose_change, &proposal)?;
        let mut turned: Vec<(f64, Vec<f64>)> = Vec::new();
        for j in turns.joints.iter().filter_map(|n| REFINED_JOINTS.iter().position(|j| j == n)) {
            for &axis in turns.axes {
                for sign in [-1.0, 1.0] {
                    let mut t = theta.clone();
                    t[layout.joint(j).start + axis] += sign * turns.angle;
                    let c = problem.correspondences(&t);
                    turned.push((problem.terms(&t, &c).total(), t));
                }
            }
        }
        turned.sort_by(|a, b| a.0.total_cmp(&b.0));
        turned.truncate(turns.descended);
        let descended: Vec<(State, usize)> = turned
            .into_par_iter()
            .map(|(_, t)| self.descend(images, &proposal, (body.clone(), t, pose_change.clone())))
            .collect::<Result<_, _>>()?;
        let mut steps: usize = descended.iter().map(|d| d.1).sum();
        let Some(((b, t, p, _, e), _)) = descended.into_iter().min_by(|a, b| a.0.4.total_cmp(&b.0.4)) else {
            return Ok((None, steps));
        };
        if e >= energy {
            return Ok((None, steps));
        }
        let ((b, t, p, _, _), settled) = self.descend(images, &settle, (b, t, p))?;
        steps += settled;
        let proposed = (b, t, p);
        let (c, e) = self.plain_energy(images, &settle, &proposed)?;
        Ok(((e < energy).then_some((proposed, c, e)), steps))
    }
}

impl Fitting<'_> {
    /// Each hand placed by overlap (see [`RefineOptions::hand_search_rad`]): a
    /// pattern search over its wrist's three turns on the pixels its silhouettes and
    /// the masks disagree on near it, the other hand where the search left it; then
    /// the last phase's steps from there. Returns the settled state where the views
    /// disagree with the masks on at least `hand_search_keep_px` fewer pixels than at
    /// `state`, and the steps taken.
    pub(crate) fn place_hands_by_overlap(
        &self,
        images: &Images,
        last: &RefineOptions,
        options: &RefineOptions,
        state: &(LinearBody, Vec<f64>, Vec<f64>),
    ) -> Result<(Option<Proposed>, usize), FitError> {
        /// How far from the hand's projection its region reaches (px): past where a
        /// turn within the bound moves the fingertips.
        const MARGIN_PX: f64 = 16.0;
        let settle = settling(last, options);
        let (body, theta, pose_change) = state;
        let problem = self.problem(body, images, pose_change, &settle)?;
        let before = disagreeing_pixels(&problem, theta);
        let layout = body.layout();
        let mut t = theta.clone();
        let mut found = 0;
        for r in ["wrist_l", "wrist_r"].iter().filter_map(|n| REFINED_JOINTS.iter().position(|j| j == n)) {
            let on_hand: Vec<bool> = body.drivers.iter().map(|d| d.contains(&(r as u8))).collect();
            let Some(mut overlap) = PartOverlap::new(&problem.mesh(&t), &on_hand, &images.views, MARGIN_PX) else {
                continue;
            };
            let slots = layout.joint(r);
            let start: Vec<f64> = t[slots.clone()].to_vec();
            let mut best = overlap.disagreement(&body.world(&t));
            let first = best;
            let mut step = options.hand_search_rad;
            while step >= options.hand_search_rad / 4.0 - 1e-12 {
                let mut moved = None;
                for (axis, sign) in (0..3).flat_map(|a| [(a, -1.0), (a, 1.0)]) {
                    let mut c = t.clone();
                    c[slots.start + axis] += sign * step;
                    if (c[slots.start + axis] - start[axis]).abs() > options.hand_search_bound_rad + 1e-12 {
                        continue;
                    }
                    let d = overlap.disagreement(&body.world(&c));
                    if d < moved.as_ref().map_or(best, |m: &(usize, Vec<f64>)| m.0) {
                        moved = Some((d, c));
                    }
                }
                match moved {
                    Some((d, c)) => (best, t) = (d, c),
                    None => step /= 2.0,
                }
            }
            found += first - best;
        }
        if found < options.hand_search_keep_px {
            return Ok((None, 0));
        }
        let ((b, t, p, c, e), steps) = self.descend(images, &settle, (body.clone(), t, pose_change.clone()))?;
        let settled = self.problem(&b, images, &p, &settle)?;
        let after = disagreeing_pixels(&settled, &t);
        Ok(((after + options.hand_search_keep_px <= before).then_some(((b, t, p), c, e)), steps))
    }
}

/// The limbs [`RefineOptions::limb_reset_rad`] sets back, each its joints from the
/// trunk out.
pub const LIMBS: [&[&str]; 4] = [
    &["shoulder_l", "elbow_l", "wrist_l"],
    &["shoulder_r", "elbow_r", "wrist_r"],
    &["hip_l", "knee_l"],
    &["hip_r", "knee_r"],
];

/// The state `(body, θ, joint changes [3J] (rad))` with the joints named in `chain`
/// set back to `start`'s rotations and their joint changes to zero: the body rebuilt
/// at that pose (the same β), translated so that the vertices off the chain keep their
/// mean place (world, m), the turn and the outline offset as they were.
pub fn limb_set_back(
    model: &ScapeModel,
    (body, theta, pose_change): &(LinearBody, Vec<f64>, Vec<f64>),
    start: &Pose,
    chain: &[&str],
) -> (LinearBody, Vec<f64>, Vec<f64>) {
    let layout = body.layout();
    let rows: Vec<usize> = chain.iter().filter_map(|n| REFINED_JOINTS.iter().position(|j| j == n)).collect();
    let mut pose = body.pose_after(theta);
    let mut change = pose_change.clone();
    for &r in &rows {
        let j = body.joints[r].0;
        pose.axis_angle[j] = start.axis_angle[j];
        change[3 * r..3 * r + 3].fill(0.0);
    }
    let off_chain: Vec<bool> = body.drivers.iter().map(|d| !rows.iter().any(|&r| d.contains(&(r as u8)))).collect();
    let before = body.world(theta);
    let b = LinearBody::new(model, &theta[layout.shape()], &pose);
    let mut t = b.initial_theta(&theta[layout.shape()]);
    t[layout.placement()].copy_from_slice(&theta[layout.placement()]);
    let now = b.world(&t);
    let (sum, n) = before
        .iter()
        .zip(&now)
        .zip(&off_chain)
        .filter(|(_, keep)| **keep)
        .fold((Vector3::zeros(), 0usize), |(s, n), ((p, q), _)| (s + (p - q), n + 1));
    let shift = sum / n.max(1) as f64;
    for (a, p) in layout.translation().enumerate() {
        t[p] += shift[a];
    }
    t.extend_from_slice(&theta[body.parameters()..]);
    (b, t, change)
}

/// The two wrists, by their joint names.
pub(crate) const WRISTS: [&str; 2] = ["wrist_l", "wrist_r"];

/// The two elbows, by their joint names.
pub(crate) const ELBOWS: [&str; 2] = ["elbow_l", "elbow_r"];

/// The largest turn (rad) any joint of `chain` has made from the start (`a_j + ω_j`,
/// as the joint prior counts it), each in units of its own prior: scaled by
/// `pose_sigma / σ_j` ([`joint_sigma`]), so a wrist under a looser `wrist_sigma` counts
/// its turn in that σ.
pub(crate) fn chain_turn(
    (body, theta, pose_change): &(LinearBody, Vec<f64>, Vec<f64>),
    chain: &[&str],
    options: &RefineOptions,
) -> f64 {
    let layout = body.layout();
    chain
        .iter()
        .filter_map(|n| REFINED_JOINTS.iter().position(|j| j == n).map(|r| (r, *n)))
        .map(|(r, name)| {
            let turn =
                (0..3).map(|a| (pose_change[3 * r + a] + theta[layout.joint(r).start + a]).powi(2)).sum::<f64>().sqrt();
            turn * options.pose_sigma / joint_sigma(options, name)
        })
        .fold(0.0, f64::max)
}

/// Pixels, summed over the views, where the body at θ and the masks disagree.
pub(crate) fn disagreeing_pixels(problem: &Problem, theta: &[f64]) -> usize {
    let mesh = problem.mesh(theta);
    problem
        .views
        .iter()
        .map(|v| {
            rasterise_mask(&mesh, &v.camera).iter().zip(&v.mask).filter(|(a, b)| (**a > 127) != (**b > 127)).count()
        })
        .sum()
}
