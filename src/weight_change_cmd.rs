//! `bodyshape weight-change`: two folders written by `estimate` → the change of mass
//! (with an interval from each fit's shape uncertainty), volume and girths.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct WeightChangeArgs {
    /// Folder written by `bodyshape estimate` (the earlier pictures).
    #[arg(long)]
    pub before: PathBuf,
    /// Folder written by `bodyshape estimate` (the later pictures).
    #[arg(long)]
    pub after: PathBuf,
    /// Density (kg per litre) for both; default: the density the two estimates used
    /// (they must agree).
    #[arg(long)]
    pub density: Option<f64>,
    /// Compare even when the two heights differ by more than 3 cm.
    #[arg(long)]
    pub force: bool,
    /// Print JSON (CONVENTIONS.md keys).
    #[arg(long)]
    pub json: bool,
    /// Also write a render (PNG, front | side) of the later body coloured by its
    /// displacement from the earlier one (both mesh_standard.obj): red grew, blue shrank.
    #[arg(long)]
    pub render: Option<PathBuf>,
}

/// Two estimates of one person disagree on height by more than this (m) only if
/// they are not the same person (or a fit failed).
const HEIGHT_TOLERANCE_M: f64 = 0.03;
/// Probability of the reported interval and its two-sided normal quantile.
const INTERVAL_PROBABILITY: f64 = 0.9;
const INTERVAL_Z: f64 = 1.644_853_626_951_472_2;

use bodyshape_measure::result::{EstimateSummary, GIRTHS};

/// Reads `DIR/result.json`; errors name the file.
fn read_estimate(dir: &Path) -> Result<EstimateSummary> {
    let path = dir.join("result.json");
    let name = path.display();
    if !path.is_file() {
        bail!("cannot read {name} (is {} a folder written by `bodyshape estimate`?)", dir.display());
    }
    let text = crate::files::read_json_text(&path)?;
    bodyshape_measure::result::parse_result(&text).with_context(|| format!("{name}"))
}

pub fn run(args: WeightChangeArgs) -> Result<()> {
    let before = read_estimate(&args.before)?;
    let after = read_estimate(&args.after)?;
    let density = match args.density {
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
    if dh.abs() > HEIGHT_TOLERANCE_M && !args.force {
        bail!(
            "the two estimates differ in height by {:.1} cm (more than {:.0} cm): not the same person, or a failed fit; pass --force to compare anyway",
            dh * 100.0,
            HEIGHT_TOLERANCE_M * 100.0
        );
    }
    let dv = after.volume_l - before.volume_l;
    let dm = dv * density;
    let interval = match (before.volume_sd_l, after.volume_sd_l) {
        (Some(a), Some(b)) => {
            let half = INTERVAL_Z * (a * a + b * b).sqrt() * density;
            Some([dm - half, dm + half])
        }
        _ => None,
    };
    let girths: serde_json::Map<String, serde_json::Value> = GIRTHS
        .iter()
        .zip(before.girths_m.iter().zip(&after.girths_m))
        .filter_map(|((n, _), (a, b))| Some((n.to_string(), serde_json::json!((*b)? - (*a)?))))
        .collect();
    let mut doc = serde_json::json!({
        "mass_change_kg": dm,
        "volume_change_l": dv,
        "density_kg_per_l": density,
        "height_change_m": dh,
        "girth_change_m": girths,
        "interval_probability": INTERVAL_PROBABILITY,
    });
    let mut warnings = Vec::new();
    match interval {
        Some(i) => doc["mass_change_interval_kg"] = serde_json::json!(i),
        None => warnings.push("an estimate has no shape uncertainty (volume_sd_l): no interval".to_string()),
    }
    if dh.abs() > HEIGHT_TOLERANCE_M {
        warnings.push(format!("heights differ by {:.1} cm (compared with --force)", dh * 100.0));
    }
    if let Some(path) = &args.render {
        if path.extension().and_then(|e| e.to_str()).map(|e| e.eq_ignore_ascii_case("png")) != Some(true) {
            bail!("--render {}: must end in .png", path.display());
        }
        let (b, a) = (args.before.join("mesh_standard.obj"), args.after.join("mesh_standard.obj"));
        let (mb, ma) = (crate::files::read_mesh(&b)?, crate::files::read_mesh(&a)?);
        if mb.triangles != ma.triangles {
            bail!("{} and {} are not in the same topology: no displacement to show", b.display(), a.display());
        }
        let (png, largest) = bodyshape_estimate::report::displacement_render(&mb, &ma, 0.02)?;
        bodyshape_geometry::atomic::write_atomic(path, &png)
            .with_context(|| format!("cannot write {}", path.display()))?;
        doc["displacement_render"] =
            serde_json::json!({ "path": path.display().to_string(), "largest_m": largest, "full_colour_at_m": 0.02 });
    }
    doc["warnings"] = serde_json::json!(warnings);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        match interval {
            Some([lo, hi]) => println!(
                "mass change {dm:+.2} kg ({:.0}% interval {lo:+.2} to {hi:+.2} kg), volume {dv:+.2} L at {density} kg/L",
                INTERVAL_PROBABILITY * 100.0
            ),
            None => println!("mass change {dm:+.2} kg, volume {dv:+.2} L at {density} kg/L"),
        }
        for (n, v) in &girths {
            println!("  {n:<10} {:+.1} mm", v.as_f64().unwrap_or(f64::NAN) * 1e3);
        }
        for w in &warnings {
            eprintln!("warning: {w}");
        }
    }
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct WeightChangeEvalArgs {
    /// Pairs: one body, then the same body with its mass changed through the semantic map.
    #[arg(long, default_value_t = 50)]
    pub n: u64,
    #[arg(long, default_value_t = 4242)]
    pub seed: u64,
    #[arg(long)]
    pub json: bool,
}

/// Mass (kg, default density) estimated from one synthetic sample's two noisy masks
/// (its own jittered cameras): regression, then refinement.
fn estimated_mass(
    model: &bodyshape_scape::ScapeModel,
    reg: &bodyshape_learn::Regressor,
    params: &bodyshape_synth::sample::SampleParams,
    seed: u64,
) -> Result<f64> {
    use bodyshape_fit::{Images, View, refine_best};
    let noise = bodyshape_synth::noise::MaskNoise::default();
    let masks = bodyshape_estimate::dataset::sample_masks(model, params, seed, Some(&noise));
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
    let starts = bodyshape_estimate::starts::refinement_starts(
        reg,
        &features.values,
        k,
        joints,
        &bodyshape_estimate::starts::ground_offset(&features),
    );
    // As `estimate` refines mask files.
    let options = bodyshape_estimate::MaskOffset::Auto.refine_options(false);
    let fit = refine_best(model, &Images::new(views)?, &starts, &options)?;
    let p = bodyshape_synth::sample::SampleParams { beta: Some(fit.beta), ..params.clone() };
    let mesh = bodyshape_synth::sample::standard_body(model, &p).mesh;
    Ok(bodyshape_geometry::mesh::signed_volume(&mesh) * 1e3 * bodyshape_measure::DEFAULT_DENSITY_KG_PER_L)
}

/// `bodyshape weight-change-eval`: synthetic pairs (a body; the same body with mass
/// changed by ±3–15 kg through the semantic map), each picture with its own pose
/// and camera jitter and mask noise; prints the error of the estimated change.
pub fn run_eval(args: WeightChangeEvalArgs, body_model: Option<&Path>) -> Result<()> {
    use bodyshape_synth::sample::{self, SampleParams, SamplerConfig};
    use rand::Rng;
    use rayon::prelude::*;
    if args.n == 0 {
        bail!("--n must be at least 1");
    }
    let model = bodyshape_estimate::models::load_scape(None, bodyshape_estimate::models::load_body_model(body_model)?)?;
    let set = bodyshape_estimate::models::load_regressors(None)?;
    let two = bodyshape_estimate::regressors::Setting {
        views: vec!["front".into(), "side".into()],
        blocks: vec![0, 1],
        known_height: false,
    };
    let reg = bodyshape_estimate::regressors::best_regressor(&set.entries, &two)
        .context("no two-view regressor in the default file")?;
    let config = SamplerConfig { camera_jitter: true, ..SamplerConfig::default() };
    let per_kg = model.semantic.direction(1);
    let truth_mass = |p: &SampleParams| {
        bodyshape_geometry::mesh::signed_volume(&sample::standard_body(&model, p).mesh)
            * 1e3
            * bodyshape_measure::DEFAULT_DENSITY_KG_PER_L
    };
    eprintln!("{} weight-change pairs (seed {}), two fits each", args.n, args.seed);
    let rows: Vec<(f64, f64)> = (0..args.n)
        .into_par_iter()
        .map(|i| -> Result<(f64, f64)> {
            let a = sample::draw(&model, &config, args.seed, 2 * i);
            let mut rng = sample::sample_rng(args.seed ^ 0x5EED, i);
            let change = rng.random_range(3.0..15.0) * if rng.random::<bool>() { 1.0 } else { -1.0 };
            let beta_a = a.beta.clone().context("PCA sample")?;
            let beta_b: Vec<f64> = beta_a.iter().zip(&per_kg).map(|(b, d)| b + change * d).collect();
            let b = SampleParams { beta: Some(beta_b), ..sample::draw(&model, &config, args.seed, 2 * i + 1) };
            let true_change = truth_mass(&b) - truth_mass(&a);
            let estimated = estimated_mass(&model, reg, &b, args.seed)? - estimated_mass(&model, reg, &a, args.seed)?;
            Ok((true_change, estimated))
        })
        .collect::<Result<_>>()?;
    let n = rows.len() as f64;
    let mae = rows.iter().map(|(t, e)| (e - t).abs()).sum::<f64>() / n;
    let sign = rows.iter().filter(|(t, e)| t.signum() == e.signum()).count() as f64 / n;
    let mean_change = rows.iter().map(|(t, _)| t.abs()).sum::<f64>() / n;
    let doc = serde_json::json!({
        "n": args.n, "seed": args.seed, "mass_change_mae_kg": mae, "sign_correct_fraction": sign,
        "mean_true_abs_change_kg": mean_change,
        "pairs": rows.iter().map(|(t, e)| serde_json::json!({"true_kg": t, "estimated_kg": e})).collect::<Vec<_>>(),
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "{} pairs: mass-change MAE {mae:.2} kg, sign right in {:.0}%, mean true |change| {mean_change:.1} kg",
            args.n,
            sign * 100.0
        );
    }
    Ok(())
}
