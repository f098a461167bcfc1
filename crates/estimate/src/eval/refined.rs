//! The refined rows of the held-out evaluation: each case refined from the best
//! regressor's starts (or the truth, or 2σ off it), its errors and IoUs against the
//! input masks and the true silhouettes.

use super::errors::{CaseErrors, add_error_stats, case_errors, joint_errors_deg, stats, two_sigma_off};
use super::held_out::{HeldOut, RefineEval};
use crate::dataset::{PhotoSettings, Pictures, sample_masks, sample_photos};
use crate::regressors::Setting;
use crate::starts::{mirrored_start, refinement_starts, targets};
use anyhow::{Context, Result, bail};
use bodyshape_fit::{Images, RefineOptions, View, refine, refine_best};
use bodyshape_geometry::atomic::write_atomic;
use bodyshape_learn::Regressor;
use bodyshape_synth::sample::{self, SampleParams};
use nalgebra::Vector3;
use rayon::prelude::*;
use std::path::Path;

/// One held-out case as `eval --refine` refined it.
struct RefinedCase {
    /// [`case_errors`] of the refined body.
    errors: CaseErrors,
    /// The fitted silhouette's IoU against each view's input mask, in the rig's order.
    iou_vs_input: Vec<f64>,
    /// The true body's IoU against each input mask (the noise's ceiling).
    truth_iou_vs_input: Vec<f64>,
    /// With --refine-perturbed: whether the start 2σ off ended within 5 mm.
    converged_from_2_sigma: Option<bool>,
    /// The fitted silhouette's IoU against the true body's noise-free one, per view.
    iou_vs_true_silhouette: Vec<f64>,
    /// The outline offset taken out (px; 0 when none was) and what the check read.
    outline_offset_px: f64,
    outline_offset_seen_px: Option<f64>,
    /// The fit's energy less the joint and placement priors (which centre on the start).
    energy: f64,
    /// Gauss–Newton steps the fit took.
    iterations: usize,
    /// Outline points over 3 px off at the fit (`fit::Fit::outline_points_off`), and
    /// whether the answer is the restart's.
    outline_points_off: usize,
    restarted: bool,
    /// Each varied joint's rotation error (deg), by name, the skeleton's order.
    joint_deg: Vec<(String, f64)>,
}

impl RefinedCase {
    /// The case as the refined row's `cases` list gives it: the sample index (as
    /// `synth --seed S` writes it), the regressor's and the refined errors, the
    /// fit's energy and steps, and per view (named `views`, in the rig's order) the
    /// three IoUs.
    fn to_json(&self, sample: u64, views: &[&String], regression_vertex_mm: Option<f64>) -> serde_json::Value {
        let e = &self.errors;
        let per_view: serde_json::Map<String, serde_json::Value> = views
            .iter()
            .enumerate()
            .map(|(v, name)| {
                let at = |x: &[f64]| x.get(v).copied();
                let value = serde_json::json!({
                    "iou_vs_input": at(&self.iou_vs_input),
                    "iou_of_truth_vs_input": at(&self.truth_iou_vs_input),
                    "iou_vs_true_silhouette": at(&self.iou_vs_true_silhouette),
                });
                (name.to_string(), value)
            })
            .collect();
        serde_json::json!({
            "sample": sample,
            "regression_vertex_mm": regression_vertex_mm,
            "vertex_mm": e[0], "height_mm": e[1], "chest_mm": e[2], "waist_mm": e[3], "hip_mm": e[4],
            "volume_pct": e[5], "volume_signed_pct": e[11], "mass_kg": e[6], "pose_deg": e[7],
            "seconds": e[10],
            "energy": self.energy,
            "iterations": self.iterations,
            "outline_points_off": self.outline_points_off,
            "restarted": self.restarted,
            "converged_from_2_sigma": self.converged_from_2_sigma,
            "outline_offset_px": self.outline_offset_px,
            "outline_offset_seen_px": self.outline_offset_seen_px,
            "views": per_view,
            "pose_deg_by_joint": self.joint_deg.iter().map(|(n, e)| (n.clone(), serde_json::json!((e * 1e3).round() / 1e3)))
                .collect::<serde_json::Map<_, _>>(),
        })
    }
}

impl HeldOut<'_> {
    /// Held-out case `i` refined by `reg`'s starts for `setting`.
    fn refined_case(&self, setting: &Setting, reg: &Regressor, r: &RefineEval, i: usize) -> Result<RefinedCase> {
        let (model, o) = (self.model, self.options);
        let (k, joints) = (model.components(), model.body.skeleton.len());
        let photo = o.pictures != Pictures::Masks;
        let settings = match &o.pictures {
            Pictures::Photos(s) => s.clone(),
            Pictures::Masks => PhotoSettings::default(),
        };
        let started = std::time::Instant::now();
        let mut starts = refinement_starts(
            reg,
            &setting.features(&self.test[i].features, &o.rig, self.truths[i].2.height_m),
            k,
            joints,
            &self.test[i].ground,
        );
        if self.test[i].mirrored {
            starts = starts.into_iter().map(|s| mirrored_start(model, s)).collect::<Result<_>>()?;
        }
        if r.from_truth {
            // A MakeHuman body has no β: the closest body of the shape
            // space to its rest mesh stands in (vertex least squares).
            let params = &self.test[i].params;
            let beta = match (&params.beta, &params.phenotype) {
                (Some(b), _) => b.clone(),
                (None, Some(p)) => model.fit_rest_shape(&model.body.rest_vertices(p), None),
                (None, None) => {
                    bail!("--refine-from-truth: the held-out body has neither β nor a phenotype")
                }
            };
            starts = vec![(beta, params.pose.clone())];
        }
        let (beta0, pose0) = starts[0].clone();
        let params = &self.test[i].params;
        let inputs: Vec<(Vec<u8>, Option<Vec<u8>>)> = if photo {
            sample_photos(model, params, o.seed, &settings)
                .context("photo segmentation")?
                .into_iter()
                .map(|(mask, gray)| (mask, r.photo_terms.then_some(gray)))
                .collect()
        } else {
            sample_masks(model, params, o.seed, self.noise().as_ref()).into_iter().map(|m| (m, None)).collect()
        };
        let views: Vec<View> = params
            .rig
            .views
            .iter()
            .zip(inputs)
            .filter(|((name, _), _)| setting.views.contains(name))
            .map(|((name, camera), (mask, photo))| View { name: name.clone(), camera: camera.clone(), mask, photo })
            .collect();
        let images = Images::new(views)?;
        let base = r.mask_offset.refine_options(photo);
        let options = RefineOptions {
            pyramid_levels: r.pyramid_levels,
            facing_phase: r.facing_phase,
            restart_points_off: if !r.restart { 0 } else { base.restart_points_off },
            prior_weight: r.prior_weight.unwrap_or(base.prior_weight),
            wrist_sigma: r.wrist_sigma_deg.map_or(base.wrist_sigma, f64::to_radians),
            elbow_sigma: r.elbow_sigma_deg.map_or(base.elbow_sigma, f64::to_radians),
            ..base
        };
        let fit = refine_best(model, &images, &starts, &options)?;
        let refined_targets = |fit: &bodyshape_fit::Fit| {
            let p = SampleParams { beta: Some(fit.beta.clone()), pose: fit.pose.clone(), ..params.clone() };
            let mut t = targets(&p, k, &Vector3::zeros());
            t[k + 1] += fit.turn;
            t
        };
        let seconds = started.elapsed().as_secs_f64() + self.test[i].feature_seconds;
        let errors = case_errors(model, &self.truths[i], &refined_targets(&fit), &self.varied, seconds)
            .context("the refined body")?;
        let truth_mesh = sample::body(model, params).mesh;
        let truth_masks: Vec<Vec<u8>> =
            images.views.iter().map(|v| bodyshape_synth::raster::rasterise_mask(&truth_mesh, &v.camera)).collect();
        let truth_iou = images.views.iter().zip(&truth_masks).map(|(v, t)| bodyshape_fit::iou(t, &v.mask)).collect();
        // Against the true body's noise-free silhouettes.
        let clean_iou: Vec<f64> = images
            .views
            .iter()
            .zip(&truth_masks)
            .map(|(v, t)| bodyshape_fit::iou(&bodyshape_synth::raster::rasterise_mask(&fit.mesh, &v.camera), t))
            .collect();
        if let Some(dir) = &r.dump_views {
            for ((v, t), iou) in images.views.iter().zip(&truth_masks).zip(&clean_iou) {
                if *iou < 0.98 {
                    let fitted = bodyshape_synth::raster::rasterise_mask(&fit.mesh, &v.camera);
                    let path = dir.join(format!("{:06}_{}.png", params.index, v.name));
                    write_view_overlay(&path, v, t, &fitted)?;
                }
            }
        }
        let converged = if r.perturbed {
            let start = two_sigma_off(model, params.beta.as_deref().unwrap_or(&beta0), i as u64);
            let f = refine(model, &images, &start, &pose0, &options)?;
            let e = case_errors(model, &self.truths[i], &refined_targets(&f), &self.varied, 0.0)
                .context("the body refined from 2σ off")?;
            Some(e[0] <= 5.0)
        } else {
            None
        };
        Ok(RefinedCase {
            errors,
            iou_vs_input: fit.iou.iter().map(|v| v.1).collect(),
            truth_iou_vs_input: truth_iou,
            converged_from_2_sigma: converged,
            iou_vs_true_silhouette: clean_iou,
            outline_offset_px: fit.outline_offset_px,
            outline_offset_seen_px: fit.outline_offset_seen_px,
            energy: fit.terms.start_free(),
            iterations: fit.iterations,
            outline_points_off: fit.outline_points_off,
            restarted: fit.restarted,
            joint_deg: self
                .varied
                .iter()
                .map(|&j| model.body.skeleton.names[j].clone())
                .zip(joint_errors_deg(model, &self.truths[i].0, &refined_targets(&fit), &self.varied))
                .collect(),
        })
    }

    /// The refined row of `setting`: its best regressor `reg`'s answers refined;
    /// `before` the regressor's own per-case errors.
    pub(crate) fn refined_row(
        &self,
        setting: &Setting,
        reg: &Regressor,
        r: &RefineEval,
        before: Option<&Vec<CaseErrors>>,
    ) -> Result<serde_json::Value> {
        let o = self.options;
        let views = &setting.views;
        let photo = o.pictures != Pictures::Masks;
        let settings = match &o.pictures {
            Pictures::Photos(s) => s.clone(),
            Pictures::Masks => PhotoSettings::default(),
        };
        let noise = self.noise();
        eprintln!("refining {} on {} ({} cases)", reg.method.name(), setting.label(), self.test.len());
        // The held-out cases refined (positions in `test`), all unless --cases.
        let cases: Vec<usize> = (0..self.test.len())
            .filter(|&i| r.cases.as_ref().is_none_or(|c| c.contains(&self.test[i].params.index)))
            .collect();
        if cases.is_empty() {
            bail!("--cases: none of the samples named is among the held-out cases of {}", setting.label());
        }
        let refined: Vec<RefinedCase> =
            cases.par_iter().map(|&i| self.refined_case(setting, reg, r, i)).collect::<Result<_>>()?;
        let improved = before.map_or(f64::NAN, |b| {
            refined.iter().zip(&cases).filter(|(r, i)| r.errors[0] < b[**i][0]).count() as f64
                / refined.len().max(1) as f64
        });
        let col = |c: usize| refined.iter().map(|r| r.errors[c]).collect::<Vec<f64>>();
        let ious: Vec<f64> = refined.iter().flat_map(|r| r.iou_vs_input.iter().copied()).collect();
        let mut secs = col(10);
        secs.sort_by(f64::total_cmp);
        // The priors the fits used (the defaults unless given), so a row says what it measured.
        let base = r.mask_offset.refine_options(photo);
        let mut row = serde_json::json!({
            "method": reg.method.name(), "views": views, "known_inputs": Vec::<&str>::new(), "refined": true,
            "input": o.input(), "mask_noise": noise.is_some(),
            "mask_noise_px": noise.map_or(0, |z| z.boundary_px), "mask_bias_px": noise.map_or(0, |z| z.bias_px),
            "from_truth": r.from_truth,
            "photo_terms": photo && r.photo_terms, "facing_phase": r.facing_phase, "restart": r.restart, "mask_offset": r.mask_offset.name(),
            "random_lighting": photo && settings.random_lighting,
            "jpeg_quality": if photo { settings.jpeg_quality } else { None },
            "backgrounds": settings.backdrops.as_ref().map(|b| b.len()),
            "prior_weight": r.prior_weight.unwrap_or(base.prior_weight),
            "wrist_sigma_deg": r.wrist_sigma_deg.unwrap_or(base.wrist_sigma.to_degrees()),
            "elbow_sigma_deg": r.elbow_sigma_deg.unwrap_or(base.elbow_sigma.to_degrees()),
        });
        add_error_stats(&mut row, &refined.iter().map(|r| r.errors).collect::<Vec<_>>());
        add_outline_offsets(&mut row, &refined);
        row["iou"] = serde_json::json!({
            "mean": ious.iter().sum::<f64>() / ious.len().max(1) as f64,
            "min": ious.iter().copied().fold(f64::INFINITY, f64::min),
            "fraction_at_least_0.98": ious.iter().filter(|&&x| x >= 0.98).count() as f64 / ious.len().max(1) as f64,
        });
        let summary = |v: &[f64]| {
            serde_json::json!({
                "mean": v.iter().sum::<f64>() / v.len().max(1) as f64,
                "min": v.iter().copied().fold(f64::INFINITY, f64::min),
                "fraction_at_least_0.98": v.iter().filter(|&&x| x >= 0.98).count() as f64 / v.len().max(1) as f64,
            })
        };
        let clean: Vec<f64> = refined.iter().flat_map(|r| r.iou_vs_true_silhouette.iter().copied()).collect();
        row["iou_vs_true_silhouette"] = summary(&clean);
        // In the rig's order, as the views were fitted.
        let fitted_names: Vec<&String> = self
            .test
            .first()
            .map(|t| t.params.rig.views.iter().map(|v| &v.0).filter(|n| views.contains(n)).collect())
            .unwrap_or_default();
        row["iou_vs_true_silhouette_by_view"] = fitted_names
            .iter()
            .enumerate()
            .map(|(v, name)| {
                let per: Vec<f64> = refined.iter().filter_map(|r| r.iou_vs_true_silhouette.get(v).copied()).collect();
                (name.to_string(), summary(&per))
            })
            .collect::<serde_json::Map<_, _>>()
            .into();
        // The views that match their true silhouette worst, to look at: `sample`
        // is the index `synth --seed S` (with the same pose and camera flags)
        // writes that body under.
        let mut worst: Vec<(usize, usize, f64)> = refined
            .iter()
            .enumerate()
            .flat_map(|(i, r)| r.iou_vs_true_silhouette.iter().enumerate().map(move |(v, &x)| (i, v, x)))
            .collect();
        worst.sort_by(|a, b| a.2.total_cmp(&b.2));
        row["worst_views"] = worst
            .iter()
            .take(5)
            .map(|&(i, v, x)| {
                serde_json::json!({
                    "sample": self.test[cases[i]].params.index,
                    "view": fitted_names.get(v).map_or(String::new(), |n| n.to_string()),
                    "iou_vs_true_silhouette": x,
                    // Against the input mask: the fit's and the true body's.
                    "iou_vs_input": refined[i].iou_vs_input.get(v),
                    "iou_of_truth_vs_input": refined[i].truth_iou_vs_input.get(v),
                    "vertex_mm": refined[i].errors[0],
                })
            })
            .collect::<Vec<_>>()
            .into();
        row["improved_fraction"] = serde_json::json!(improved);
        // Fits whose answer is the restart's (`fit::RefineOptions::restart_points_off`).
        row["restarted_cases"] = serde_json::json!(refined.iter().filter(|r| r.restarted).count());
        // The cases refinement did not improve, worst first: the regressor's and
        // the refined vertex error (mm).
        if let Some(b) = before {
            let mut kept: Vec<(usize, f64, f64)> = refined
                .iter()
                .zip(&cases)
                .filter(|(r, i)| r.errors[0] >= b[**i][0])
                .map(|(r, &i)| (i, b[i][0], r.errors[0]))
                .collect();
            kept.sort_by(|a, b| (b.2 - b.1).total_cmp(&(a.2 - a.1)));
            row["not_improved"] = kept
                .iter()
                .map(|&(i, before, after)| {
                    serde_json::json!({
                        "sample": self.test[i].params.index, "regression_vertex_mm": before,
                        "refined_vertex_mm": after,
                    })
                })
                .collect::<Vec<_>>()
                .into();
        }
        let truth_ious: Vec<f64> = refined.iter().flat_map(|r| r.truth_iou_vs_input.iter().copied()).collect();
        row["iou_of_truth"] = serde_json::json!({
            "mean": truth_ious.iter().sum::<f64>() / truth_ious.len().max(1) as f64,
            "min": truth_ious.iter().copied().fold(f64::INFINITY, f64::min),
        });
        if r.perturbed {
            let c = refined.iter().filter(|r| r.converged_from_2_sigma == Some(true)).count();
            row["converged_from_2_sigma_fraction"] = serde_json::json!(c as f64 / refined.len().max(1) as f64);
        }
        row["seconds_per_case"] = serde_json::json!({ "median": secs[secs.len() / 2] });
        row["cases"] = refined
            .iter()
            .zip(&cases)
            .map(|(r, &i)| r.to_json(self.test[i].params.index, &fitted_names, before.map(|b| b[i][0])))
            .collect::<Vec<_>>()
            .into();
        Ok(row)
    }
}

/// `--dump-views`: one view's true silhouette `truth`, fitted silhouette `fitted`
/// and input mask (each `width × height`, nonzero inside) as one RGB PNG at `path`:
/// white where truth and fit agree inside, red the truth only, cyan the fit only,
/// grey where only the input mask (its noise) covers.
fn write_view_overlay(path: &Path, view: &View, truth: &[u8], fitted: &[u8]) -> Result<()> {
    let rgb: Vec<u8> = truth
        .iter()
        .zip(fitted)
        .zip(&view.mask)
        .flat_map(|((&t, &f), &m)| match (t > 0, f > 0) {
            (true, true) => [255, 255, 255],
            (true, false) => [230, 40, 40],
            (false, true) => [40, 220, 230],
            (false, false) if m > 0 => [90, 90, 90],
            (false, false) => [0, 0, 0],
        })
        .collect();
    let bytes = crate::pictures::png(&rgb, view.camera.width, view.camera.height, image::ExtendedColorType::Rgb8)?;
    write_atomic(path, &bytes).with_context(|| format!("cannot write {}", path.display()))
}

/// The outline offsets the fits found into `row`: `outline_offset_px` (px; 0 where it
/// is not fitted) and, where the offset was read, `outline_offset_seen_px` with its
/// largest magnitude, the per-case values in sample order and the fraction kept.
fn add_outline_offsets(row: &mut serde_json::Value, refined: &[RefinedCase]) {
    row["outline_offset_px"] = stats(refined.iter().map(|r| r.outline_offset_px).collect());
    let seen: Vec<f64> = refined.iter().filter_map(|r| r.outline_offset_seen_px).collect();
    if !seen.is_empty() {
        let mut row_seen = stats(seen.clone());
        row_seen["max_abs"] = serde_json::json!(seen.iter().fold(0.0f64, |m, d| m.max(d.abs())));
        row_seen["cases"] = serde_json::json!(seen);
        row_seen["kept_fraction"] = serde_json::json!(
            refined.iter().filter(|r| r.outline_offset_px != 0.0).count() as f64 / refined.len() as f64
        );
        row["outline_offset_seen_px"] = row_seen;
    }
}
