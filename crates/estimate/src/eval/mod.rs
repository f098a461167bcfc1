//! The held-out evaluation (`bodyshape eval`): bodies of seeds no training step
//! saw, rendered on the fly as masks or photos, regressed by every regressor of a
//! set and two baselines, and (optionally) refined; one JSON row per method and view
//! setting, with CONVENTIONS.md keys.

mod errors;
mod held_out;
mod refined;
mod table;

pub use errors::{COLUMNS, Truth, case_errors, stats};
pub use held_out::{EvalOptions, RefineEval};
pub use table::text_table;

use crate::dataset::{Pictures, dataset};
use crate::regressors::{RegressorSet, SetEntry, Setting};
use crate::starts::{rig_directions, seen_mirrored};
use anyhow::{Result, bail};
use bodyshape_scape::ScapeModel;
use bodyshape_synth::Rig;
use bodyshape_synth::sample::ShapeSource;
use held_out::{Baselines, HeldOut, standard};
use rayon::prelude::*;

/// The held-out rig read from a camera file named `name`: it must name every view
/// of the regressors in `set`. Whether it is seen mirrored is returned too.
pub fn eval_rig(rig: Rig, name: &str, set: &[SetEntry]) -> Result<(Rig, bool)> {
    for (setting, _) in set {
        if let Some(missing) = setting.views.iter().find(|v| !rig.views.iter().any(|(n, _)| n == *v)) {
            bail!("{name}: no view named '{missing}', which the regressor setting {} needs", setting.label());
        }
    }
    let mirrored = seen_mirrored(&rig_directions(&rig));
    Ok((rig, mirrored))
}

/// Runs the evaluation: the JSON document `eval --json` prints (`rows`, one per
/// method and setting, and the counts).
pub fn evaluate(model: &ScapeModel, set: RegressorSet, options: &EvalOptions) -> Result<serde_json::Value> {
    options.check()?;
    let RegressorSet { entries: mut set, height: height_model } = set;
    if let Some(wanted) = &options.views {
        set.retain(|(setting, _)| setting.views == *wanted);
        if set.is_empty() {
            bail!("--views {}: the regressor file has no regressor for this view setting", wanted.join(","));
        }
    }
    let (k, joints) = (model.components(), model.body.skeleton.len());
    if let Some((_, r)) = set.iter().find(|(_, r)| r.outputs != k + 3 * joints + 3) {
        bail!(
            "the regressor predicts {} targets, this SCAPE model needs {} (β {k}, pose {}): retrain it with `bodyshape train`",
            r.outputs,
            k + 3 * joints + 3,
            3 * joints + 3
        );
    }
    let baselines = Baselines::fit(model, options.n)?;
    let photo = options.pictures != Pictures::Masks;
    let noise = if photo { None } else { options.mask_noise };
    eprintln!(
        "evaluating on {} held-out samples (seed {}, {})",
        options.n,
        options.seed,
        match noise {
            _ if photo => "photos, segmented automatically".to_string(),
            None => "clean masks".to_string(),
            Some(z) => format!("noisy masks: ±{} px outline noise, {:+} px bias", z.boundary_px, z.bias_px),
        }
    );
    let (o, rig) = (options, &options.rig);
    let test = dataset(model, rig, o.seed, o.n, noise, o.camera_jitter, o.family, o.pictures.clone())?;
    let segmentation_failures = options.n as usize - test.len();
    if photo {
        eprintln!("{segmentation_failures} of {} photos could not be segmented automatically (left out)", options.n);
    }
    let truths: Vec<Truth> = test
        .par_iter()
        .map(|e| standard(model, &e.params).map(|(b, m)| (e.params.clone(), b, m)))
        .collect::<Result<_>>()?;
    let varied: Vec<usize> =
        (1..joints).filter(|&j| truths.iter().any(|t| t.0.pose.axis_angle[j].norm() > 1e-9)).collect();
    let held = HeldOut { model, set: &set, height_model: height_model.as_ref(), options, test, truths, varied };
    let mut settings: Vec<Setting> = Vec::new();
    for (setting, _) in &set {
        if !settings.contains(setting) {
            settings.push(setting.clone());
        }
    }
    let mut table = Vec::new();
    for setting in &settings {
        let regression_rows = held.regression_rows(setting, &baselines, &mut table)?;
        if let (Some(refine), false) = (&options.refine, setting.known_height) {
            // Refine the best regressor of the setting (moe when present).
            if let Some(reg) = crate::regressors::best_regressor(&set, setting) {
                let before = regression_rows.iter().find(|r| r.0 == reg.method.name()).map(|r| &r.1);
                table.push(held.refined_row(setting, reg, refine, before)?);
            }
        }
    }
    let shape = if options.family.shape == ShapeSource::Phenotype { "phenotype" } else { "pca" };
    Ok(serde_json::json!({
        "n": options.n, "seed": options.seed, "shape": shape, "input": options.input(),
        "camera_jitter": options.camera_jitter.is_some(),
        "segmentation_failures": segmentation_failures,
        "regressed_mirrored": held.test.iter().filter(|e| e.mirrored).count(), "rows": table
    }))
}
