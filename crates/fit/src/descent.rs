//! One refinement's descent: the problem at the current linearisation, a damped
//! Gauss–Newton / Levenberg–Marquardt step, a true rebuild once a joint has turned
//! far enough, new correspondences; a phase ends at its best state.

use crate::energy::*;
use crate::linear_body::{LinearBody, REFINED_JOINTS};
use crate::options::{RefineOptions, relinearise_threshold};
use crate::view::*;
use bodyshape_scape::ScapeModel;
use nalgebra::Vector3;

/// Where a refinement stands: the linearised body, θ, the joint changes made so far
/// `[3J]` (rad), the correspondences at θ and the energy.
pub(crate) type State = (LinearBody, Vec<f64>, Vec<f64>, Vec<Correspondences>, f64);

/// A proposal kept: `(body, θ, joint changes)`, its correspondences and energy.
pub(crate) type Proposed = ((LinearBody, Vec<f64>, Vec<f64>), Vec<Correspondences>, f64);

/// What every phase of one refinement shares: the model, the PCA prior `(mean [K],
/// covariance [K × K])` and where the regressor put the root joint (world, m).
pub(crate) struct Fitting<'a> {
    pub(crate) model: &'a ScapeModel,
    pub(crate) mean: &'a [f64],
    pub(crate) cov: &'a [f64],
    pub(crate) root_reference: Vector3<f64>,
}

impl Fitting<'_> {
    pub(crate) fn problem<'b>(
        &self,
        body: &'b LinearBody,
        images: &'b Images,
        pose_change: &[f64],
        options: &RefineOptions,
    ) -> Result<Problem<'b>, FitError> {
        Ok(Problem::new(body, images, self.mean, self.cov, pose_change.to_vec(), options.clone())?
            .with_root_reference(self.root_reference))
    }

    /// The body re-linearised at θ's pose (a true rebuild) and θ on it: the same β
    /// and placement, the joint changes folded into the pose, the centroid kept where
    /// θ put it.
    pub(crate) fn relinearised(&self, body: &LinearBody, next: &[f64]) -> (LinearBody, Vec<f64>) {
        let layout = body.layout();
        let predicted = body.world(next);
        let b = LinearBody::new(self.model, &next[layout.shape()], &body.pose_after(next));
        let mut t = b.initial_theta(&next[layout.shape()]);
        t[layout.placement()].copy_from_slice(&next[layout.placement()]);
        let now = b.world(&t);
        let shift =
            (predicted.iter().sum::<Vector3<f64>>() - now.iter().sum::<Vector3<f64>>()) / now.len().max(1) as f64;
        for (a, p) in layout.translation().enumerate() {
            t[p] += shift[a];
        }
        // The outline offset carries over.
        t.extend_from_slice(&next[body.parameters()..]);
        (b, t)
    }

    /// One phase: damped Gauss–Newton steps on `images` with `current`'s settings
    /// from `(body, θ, joint changes)`, new correspondences after each step and a
    /// rebuild once a joint has turned more than `current.relinearise_rad`; it ends
    /// at its best state once the energy has failed to fall `current.patience` + 1
    /// times, after `current.iterations` steps, or when a step lowers the energy by
    /// less than `current.tolerance`. Returns the state and the steps taken.
    pub(crate) fn descend(
        &self,
        images: &Images,
        current: &RefineOptions,
        (mut body, mut theta, mut pose_change): (LinearBody, Vec<f64>, Vec<f64>),
    ) -> Result<(State, usize), FitError> {
        let joints = body.layout().joint_rotations();
        let (mut corr, mut energy) = {
            let problem = self.problem(&body, images, &pose_change, current)?;
            let corr = problem.correspondences(&theta);
            let e = problem.terms(&theta, &corr).total();
            (corr, e)
        };
        let mut steps = 0;
        let mut patience_left = current.patience;
        let mut best: Option<State> = None;
        while steps < current.iterations {
            steps += 1;
            let Some((next, _)) = self.problem(&body, images, &pose_change, current)?.step(&theta, &corr, energy)
            else {
                break;
            };
            let change: Vec<f64> = pose_change.iter().zip(&next[joints.start..]).map(|(a, w)| a + w).collect();
            // Re-linearise at the new pose once a joint has turned more than
            // `relinearise_rad` from the body's pose; smaller turns stay rigid
            // rotations of the linearised body.
            // A wrist turns its hand, a rigid part, and rebuilds only past its own,
            // larger threshold.
            let rebuilt = next[joints.clone()]
                .iter()
                .enumerate()
                .any(|(i, w)| {
                    w.abs() > relinearise_threshold(current, REFINED_JOINTS.get(i / 3).copied().unwrap_or(""))
                })
                .then(|| self.relinearised(&body, &next));
            let (next_corr, next_energy, next_theta) = {
                let (b, t) = match &rebuilt {
                    Some((b, t)) => (b, t.clone()),
                    None => (&body, next.clone()),
                };
                let problem = self.problem(b, images, &change, current)?;
                let c = problem.correspondences(&t);
                let e = problem.terms(&t, &c).total();
                (c, e, t)
            };
            let worse = next_energy >= energy;
            if worse && patience_left == 0 {
                break;
            }
            if worse {
                // The correspondences moved and the energy rose: go on from there a
                // few rounds, keeping the best state seen (restored at the end).
                patience_left -= 1;
                if best.is_none() {
                    best = Some((body.clone(), theta.clone(), pose_change.clone(), corr.clone(), energy));
                }
            } else if best.as_ref().is_some_and(|b| next_energy < b.4) {
                best = None;
            }
            let relative = (energy - next_energy) / energy.max(1e-12);
            // A rebuilt body's joint parameters start again from zero.
            if let Some((b, _)) = rebuilt {
                body = b;
                pose_change = change;
            }
            theta = next_theta;
            corr = next_corr;
            energy = next_energy;
            if !worse && relative < current.tolerance {
                break;
            }
        }
        if let Some(b) = best.take()
            && b.4 < energy
        {
            return Ok((b, steps));
        }
        Ok(((body, theta, pose_change, corr, energy), steps))
    }
}
