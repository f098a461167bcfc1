//! The change between two estimates of one person (`result.json` documents, as a
//! clinic keeps them between visits): mass (with an interval from each fit's shape
//! uncertainty), volume, height and girths; and its evaluation on synthetic pairs.

use anyhow::{Context, Result, bail};
use bodyshape_measure::result::{EstimateSummary, GIRTHS};
use bodyshape_scape::ScapeModel;

/// Two estimates of one person disagree on height by more than this (m) only if
/// they are not the same person (or a fit failed).
pub const HEIGHT_TOLERANCE_M: f64 = 0.03;
/// Probability of the reported interval and its two-sided normal quantile.
pub const INTERVAL_PROBABILITY: f64 = 0.9;
const INTERVAL_Z: f64 = 1.644_853_626_951_472_2;

/// The change from `before` to `after`.
#[derive(Clone, Debug, PartialEq)]
pub struct WeightChange {
    pub mass_change_kg: f64,
    pub volume_change_l: f64,
    pub density_kg_per_l: f64,
    pub height_change_m: f64,
    /// Each girth both estimates have, by its `GIRTHS` name (m).
    pub girth_change_m: Vec<(String, f64)>,
    /// The mass change's [`INTERVAL_PROBABILITY`] interval (kg), where both estimates
    /// carry a volume uncertainty.
    pub interval_kg: Option<[f64; 2]>,
    pub warnings: Vec<String>,
}

/// The change between two estimates at `density` (kg/L; default: the one both used,
/// which must agree). Refused where the heights differ by more than
/// [`HEIGHT_TOLERANCE_M`] unless `force`.
pub fn weight_change(
    before: &EstimateSummary,
    after: &EstimateSummary,
    density: Option<f64>,
    force: bool,
) -> Result<WeightChange> {
    let density = match density {
        Some(d) if d.is_finite() && d > 0.0 => d,
        Some(d) => bail!("--density {d}: must be a positive number (kg per litre)"),
        None if (before.density_kg_per_l - after.density_kg_per_l).abs() < 1e-9 => before.density_kg_per_l,
        None => bail!(
            "the estimates used different densities ({} and {} kg/L); pass --density to compare both at one",
            before.density_kg_per_l,
            after.density_kg_per_l
        ),
    };
    let dh = after.height_m - before.height_m;
    if dh.abs() > HEIGHT_TOLERANCE_M && !force {
        bail!(
            "the two estimates differ in height by {:.1} cm (more than {:.0} cm): not the same person, or a failed fit; pass --force to compare anyway",
            dh * 100.0,
            HEIGHT_TOLERANCE_M * 100.0
        );
    }
    let dv = after.volume_l - before.volume_l;
    let dm = dv * density;
    let interval_kg = match (before.volume_sd_l, after.volume_sd_l) {
        (Some(a), Some(b)) => {
            let half = INTERVAL_Z * (a * a + b * b).sqrt() * density;
            Some([dm - half, dm + half])
        }
        _ => None,
    };
    let girth_change_m = GIRTHS
        .iter()
        .zip(before.girths_m.iter().zip(&after.girths_m))
        .filter_map(|((n, _), (a, b))| Some((n.to_string(), (*b)? - (*a)?)))
        .collect();
    let mut warnings = Vec::new();
    if interval_kg.is_none() {
        warnings.push("an estimate has no shape uncertainty (volume_sd_l): no interval".to_string());
    }
    if dh.abs() > HEIGHT_TOLERANCE_M {
        warnings.push(format!("heights differ by {:.1} cm (compared with --force)", dh * 100.0));
    }
    Ok(WeightChange {
        mass_change_kg: dm,
        volume_change_l: dv,
        density_kg_per_l: density,
        height_change_m: dh,
        girth_change_m,
        interval_kg,
        warnings,
    })
}

impl WeightChange {
    /// `weight-change --json`'s document (without the render and the warnings).
    pub fn to_json(&self) -> serde_json::Value {
        let girths: serde_json::Map<String, serde_json::Value> =
            self.girth_change_m.iter().map(|(n, v)| (n.clone(), serde_json::json!(v))).collect();
        let mut doc = serde_json::json!({
            "mass_change_kg": self.mass_change_kg,
            "volume_change_l": self.volume_change_l,
            "density_kg_per_l": self.density_kg_per_l,
            "height_change_m": self.height_change_m,
            "girth_change_m": girths,
            "interval_probability": INTERVAL_PROBABILITY,
        });
        if let Some(i) = self.interval_kg {
            doc["mass_change_interval_kg"] = serde_json::json!(i);
        }
        doc
    }
}

/// Mass (kg, default density) estimated from one synthetic sample's two noisy masks
/// (its own jittered cameras): regression, then refinement.
fn estimated_mass(
    model: &ScapeModel,
    reg: &bodyshape_learn::Regressor,
    params: &bodyshape_synth::sample::SampleParams,
    seed: u64,
) -> Result<f64> {
    use bodyshape_fit::{Images, View, refine_best};
    let noise = bodyshape_synth::noise::MaskNoise::default();
    let masks = crate::dataset::sample_masks(model, params, seed, Some(&noise));
    let views: Vec<View> = params
        .rig
        .views
        .iter()
        .zip(masks)
        .map(|((name, camera), mask)| View { name: name.clone(), camera: camera.clone(), mask, photo: None })
        .collect();
    let pairs: Vec<(&bodyshape_synth::Camera, &[u8])> = views.iter().map(|v| (&v.camera, v.mask.as_slice())).collect();
    let features = bodyshape_features::extract::mask_features(&pairs)?;
    let (k, joints) = (model.components(), model.body.skeleton.len());
    let starts =
        crate::starts::refinement_starts(reg, &features.values, k, joints, &crate::starts::ground_offset(&features));
    // As `estimate` refines mask files.
    let options = crate::MaskOffset::Auto.refine_options(false);
    let fit = refine_best(model, &Images::new(views)?, &starts, &options)?;
    let p = bodyshape_synth::sample::SampleParams { beta: Some(fit.beta), ..params.clone() };
    let mesh = bodyshape_synth::sample::standard_body(model, &p).mesh;
    Ok(bodyshape_geometry::mesh::signed_volume(&mesh) * 1e3 * bodyshape_measure::DEFAULT_DENSITY_KG_PER_L)
}

/// `bodyshape weight-change-eval`: synthetic pairs (a body; the same body with mass
/// changed by ±3–15 kg through the semantic map), each picture with its own pose
/// and camera jitter and mask noise; prints the error of the estimated change.
/// The weight-change evaluation: `n` synthetic pairs of seed `seed` (a body; the
/// same body with its mass changed by ±3–15 kg through the semantic map), each
/// picture with its own pose, camera jitter and mask noise, both estimated by
/// `set`'s two-view regressor and refinement; the error of the estimated change.
pub fn weight_change_eval(
    model: &ScapeModel,
    set: &crate::RegressorSet,
    n: u64,
    seed: u64,
) -> Result<serde_json::Value> {
    use bodyshape_synth::sample::{self, SampleParams, SamplerConfig};
    use rand::Rng;
    use rayon::prelude::*;
    if n == 0 {
        bail!("--n must be at least 1");
    }
    let two = crate::regressors::Setting {
        views: vec!["front".into(), "side".into()],
        blocks: vec![0, 1],
        known_height: false,
    };
    let reg =
        crate::regressors::best_regressor(&set.entries, &two).context("no two-view regressor in the default file")?;
    let config = SamplerConfig { camera_jitter: true, ..SamplerConfig::default() };
    let per_kg = model.semantic.direction(1);
    let truth_mass = |p: &SampleParams| {
        bodyshape_geometry::mesh::signed_volume(&sample::standard_body(model, p).mesh)
            * 1e3
            * bodyshape_measure::DEFAULT_DENSITY_KG_PER_L
    };
    eprintln!("{} weight-change pairs (seed {}), two fits each", n, seed);
    let rows: Vec<(f64, f64)> = (0..n)
        .into_par_iter()
        .map(|i| -> Result<(f64, f64)> {
            let a = sample::draw(model, &config, seed, 2 * i);
            let mut rng = sample::sample_rng(seed ^ 0x5EED, i);
            let change = rng.random_range(3.0..15.0) * if rng.random::<bool>() { 1.0 } else { -1.0 };
            let beta_a = a.beta.clone().context("PCA sample")?;
            let beta_b: Vec<f64> = beta_a.iter().zip(&per_kg).map(|(b, d)| b + change * d).collect();
            let b = SampleParams { beta: Some(beta_b), ..sample::draw(model, &config, seed, 2 * i + 1) };
            let true_change = truth_mass(&b) - truth_mass(&a);
            let estimated = estimated_mass(model, reg, &b, seed)? - estimated_mass(model, reg, &a, seed)?;
            Ok((true_change, estimated))
        })
        .collect::<Result<_>>()?;
    let n = rows.len() as f64;
    let mae = rows.iter().map(|(t, e)| (e - t).abs()).sum::<f64>() / n;
    let sign = rows.iter().filter(|(t, e)| t.signum() == e.signum()).count() as f64 / n;
    let mean_change = rows.iter().map(|(t, _)| t.abs()).sum::<f64>() / n;
    let doc = serde_json::json!({
        "n": n, "seed": seed, "mass_change_mae_kg": mae, "sign_correct_fraction": sign,
        "mean_true_abs_change_kg": mean_change,
        "pairs": rows.iter().map(|(t, e)| serde_json::json!({"true_kg": t, "estimated_kg": e})).collect::<Vec<_>>(),
    });
    Ok(doc)
}
