//! `bodyshape train` and `bodyshape eval`: the regression stage (ridge, kernel
//! ridge, mixture of experts) and its held-out evaluation table.

use anyhow::{Context, Result, bail};
use bodyshape_estimate::dataset::{Pictures, SampleFamily, dataset, sample_masks, sample_photos};
use bodyshape_estimate::models::load_regressors as load_set;
use bodyshape_estimate::regressors::standard_height;
use bodyshape_estimate::regressors::{
    FEATURE_BLOCKS, HeightModel, RegressorSet, SetEntry, Setting, best_regressor, parse_feature_blocks, parse_views,
    write_set,
};
use bodyshape_estimate::starts::{
    add_ground, mirrored_start, mirrored_targets, refinement_starts, rig_directions, seen_mirrored, split_targets,
    targets,
};
use bodyshape_fit::{Images, RefineOptions, View, refine, refine_best};
use bodyshape_geometry::atomic::write_atomic;
use bodyshape_learn::{FitOptions, Method, Regressor};
use bodyshape_measure::{DEFAULT_DENSITY_KG_PER_L, measure_body};
use bodyshape_scape::ScapeModel;
use bodyshape_synth::Rig;
use bodyshape_synth::noise::MaskNoise;
use bodyshape_synth::sample::{self, SampleParams, SamplerConfig, ShapeSource};
use nalgebra::{UnitQuaternion, Vector3};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// Training samples rendered on the fly.
    #[arg(long, default_value_t = 4000)]
    pub n: u64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Settings to learn, separated by ';': each a comma-separated list of default-rig
    /// views, `+height` where the known height is an input too, and optionally
    /// `:METHODS` to learn only those regressors for it (default: two views and the
    /// front view alone with every regressor, both with the known height by moe).
    #[arg(long, default_value = "front,side;front;front,side+height:moe;front+height:moe")]
    pub views: String,
    /// Regressors to learn for every setting: ridge, kernel (RBF kernel ridge on
    /// random Fourier features), moe (mixture of kernel experts), comma separated.
    #[arg(long, default_value = "ridge,kernel,moe")]
    pub regressor: String,
    /// Feature blocks of each view: contour (resampled outline), distance (signed
    /// outline distances on a grid), comma separated.
    #[arg(long, default_value = "contour,distance")]
    pub features: String,
    /// Random Fourier features of the kernel regressors.
    #[arg(long, default_value_t = 1000)]
    pub fourier: usize,
    /// Whitened principal coordinates of the features that the kernel regressors'
    /// Fourier features and the mixture's gate see (the linear part sees every
    /// feature).
    #[arg(long, default_value_t = 48)]
    pub principal: usize,
    /// Experts of the mixture.
    #[arg(long, default_value_t = 4)]
    pub components: usize,
    /// Train on noise-free masks (default: ±1 px boundary noise and small holes).
    #[arg(long)]
    pub clean: bool,
    /// Train on the default rig exactly (default: each sample's cameras jittered —
    /// distance ±0.3 m, height ±0.15 m, tilt ±3° — so the regressor sees other rigs).
    #[arg(long)]
    pub fixed_cameras: bool,
    /// How far each training sample's cameras are jittered: distance (m), height (m),
    /// tilt (°), each uniform in ±the amount.
    #[arg(long, default_value = "0.3,0.15,3")]
    pub camera_jitter_range: String,
    /// How far the training bodies' upper arms are raised from the body (°, LO,HI;
    /// 0: hanging down, 90: horizontal): wider than the measurement-pose family's
    /// 30–60, so that people photographed with their arms down, or out, are estimated
    /// too.
    #[arg(long, default_value = "5,90")]
    pub arm_abduction: String,
    /// How far the training bodies' legs are turned out from the body (°, LO,HI, at
    /// most 20): wider than the measurement-pose family's stance (0), so that people
    /// photographed with their feet apart are estimated too.
    #[arg(long, default_value = "0,10")]
    pub leg_abduction: String,
    /// Turn each training body's wrists by up to this much (°, at most 45) about each
    /// of their axes, uniform per sample, so that the regressor reads hands not held
    /// in line with the forearms. The default 15 is the committed regressor's (chosen
    /// on validation seed 5, session 46); 0 trains on the measurement-pose family's
    /// hands alone. `eval --wrist-turn` measures either.
    #[arg(long, default_value_t = 15.0, value_parser = crate::synth_cmd::parse_wrist_turn)]
    pub wrist_turn: f64,
    #[arg(long, default_value = "assets/regressor.bsr.gz")]
    pub out: PathBuf,
    /// SCAPE model file (default: the embedded one).
    #[arg(long)]
    pub scape: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    #[arg(long, default_value_t = 500)]
    pub n: u64,
    #[arg(long, default_value_t = 999)]
    pub seed: u64,
    /// Regressor file written by `bodyshape train` (default: the embedded one).
    #[arg(long, alias = "regressor")]
    pub model: Option<PathBuf>,
    /// Evaluate only this view setting (comma separated); default: every setting
    /// the regressor file holds.
    #[arg(long)]
    pub views: Option<String>,
    /// Evaluate on noise-free masks (default: ±1 px boundary noise and small holes).
    #[arg(long, conflicts_with_all = ["mask_noise", "mask_bias"])]
    pub clean: bool,
    /// Largest random displacement of the held-out masks' outlines (px): 1 is the
    /// noise the regressor was trained with; larger measures how far it and
    /// refinement tolerate rougher segmentations.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(0..=8))]
    pub mask_noise: u32,
    /// Grow (> 0) or shrink (< 0) every held-out mask's outline by this many pixels
    /// before the random noise, as a segmenter that over- or under-segments does.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true,
          value_parser = clap::value_parser!(i32).range(-4..=4))]
    pub mask_bias: i32,
    /// Jitter each held-out sample's cameras (distance ±0.3 m, height ±0.15 m, tilt ±3°).
    #[arg(long)]
    pub camera_jitter: bool,
    /// With --camera-jitter: distance (m), height (m), tilt (°), each uniform in ±the amount.
    #[arg(long, default_value = "0.3,0.15,3")]
    pub camera_jitter_range: String,
    /// Camera file (CONVENTIONS.md) to render the held-out samples with instead of the
    /// default rig; it must name the regressors' views. A rig whose side camera stands
    /// at −x is regressed from its mirror image, as `estimate` does.
    #[arg(long)]
    pub cameras: Option<PathBuf>,
    /// How far the held-out bodies' upper arms are raised from the body (°; one angle
    /// or LO,HI; 0: hanging down, 90: horizontal). The default is the measurement-pose
    /// family's; other angles measure how far regression and refinement generalise.
    #[arg(long, default_value = "30,60")]
    pub arm_abduction: String,
    /// How far the held-out bodies' legs are turned out from the body (°; one angle or
    /// LO,HI, at most 20; feet set apart). The default 0 is the family's stance.
    #[arg(long, default_value = "0")]
    pub leg_abduction: String,
    /// With --leg-abduction: turn out one leg of each held-out body only (left or
    /// right at random), the weight on the other.
    #[arg(long)]
    pub one_leg_out: bool,
    /// Turn each held-out body's wrists by up to this much (°, at most 45) about each
    /// of their axes, uniform per sample (the rest of each sample stays the same). The
    /// default 0 is the family's hands, in line with the forearms; other amounts
    /// measure how far regression and refinement (its wrist proposals and hand
    /// search) generalise to hands held otherwise.
    #[arg(long, default_value_t = 0.0, value_parser = crate::synth_cmd::parse_wrist_turn)]
    pub wrist_turn: f64,
    /// What the estimate sees: `mask` (rendered masks, with noise unless --clean) or
    /// `photo` (shaded RGB over a random textured background, segmented automatically
    /// as `estimate` does without a plate; cases it cannot segment are counted).
    #[arg(long, default_value = "mask", value_parser = ["mask", "photo"])]
    pub input: String,
    /// Also refine the best regressor's answer against the masks (`"refined": true` rows).
    #[arg(long)]
    pub refine: bool,
    /// With --refine, also start each case's refinement from a β 2σ (Mahalanobis)
    /// off the truth and report the fraction that ends within 5 mm vertex error.
    #[arg(long, requires = "refine")]
    pub refine_perturbed: bool,
    /// With --refine: start every refinement from the true β and pose instead of the
    /// regressor's answer, to measure what the masks' noise alone costs (the fit's
    /// floor); the rows are marked `"from_truth": true`. A MakeHuman body
    /// (`--shape phenotype`) starts from the closest body of the shape space to its
    /// rest mesh (β by vertex least squares) in its true pose.
    #[arg(long, requires = "refine", conflicts_with = "refine_perturbed")]
    pub refine_from_truth: bool,
    /// With --input photo and --refine: fit the photos through their masks only,
    /// without the edge and shading terms.
    #[arg(long, requires = "refine")]
    pub no_photo_terms: bool,
    /// With --input photo: light each sample by a random light and skin tone
    /// (`synth::sample::lighting`) instead of the default light.
    #[arg(long)]
    pub random_lighting: bool,
    /// With --input photo: store each rendered photo as JPEG of this quality (1–100;
    /// the image crate's encoder) and segment the decoded picture, as `estimate`
    /// reads a JPEG file. Default: the lossless render.
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=100))]
    pub jpeg_quality: Option<u8>,
    /// The held-out bodies: `pca`, drawn from the SCAPE model's shape prior (what the
    /// regressors were trained on), or `phenotype`, MakeHuman adults drawn uniformly
    /// over the macro box and posed by DQS skinning (bodies the SCAPE model did not
    /// make, with no true β: --refine-perturbed needs `pca`, --refine-from-truth starts
    /// them from the closest body of the shape space).
    #[arg(long, default_value = "pca", value_parser = ["pca", "phenotype"])]
    pub shape: String,
    /// With --refine: the weight of β's PCA prior (`fit::RefineOptions::prior_weight`;
    /// default the refinement's own), to validate it on other bodies.
    #[arg(long, requires = "refine", value_parser = parse_positive_weight)]
    pub prior_weight: Option<f64>,
    /// With --refine: σ of the wrists' joint prior (°; `fit::RefineOptions::wrist_sigma`,
    /// default 10°, `fit::refine::WRIST_SIGMA_DEG`), to validate it, e.g. with --wrist-turn.
    #[arg(long, requires = "refine", value_parser = parse_sigma_deg)]
    pub wrist_sigma_deg: Option<f64>,
    /// With --refine: σ of the elbows' joint prior (°; `fit::RefineOptions::elbow_sigma`,
    /// default 3°, `fit::refine::ELBOW_SIGMA_DEG`), to validate it.
    #[arg(long, requires = "refine", value_parser = parse_sigma_deg)]
    pub elbow_sigma_deg: Option<f64>,
    /// With --refine: levels of the image pyramid (1: full resolution only).
    #[arg(long, default_value_t = 1, requires = "refine")]
    pub pyramid_levels: usize,
    /// With --refine: leave out the last phase, in which outlines facing opposite
    /// ways do not match (`fit::RefineOptions::facing_phase`), to measure what it does.
    #[arg(long, requires = "refine")]
    pub no_facing_phase: bool,
    /// With --refine: no restart where a fit leaves part of the masks off
    /// (`fit::RefineOptions::restart_points_off`), to measure what it does.
    #[arg(long, requires = "refine")]
    pub no_restart: bool,
    /// With --refine: how the masks' outline offset is treated, as `estimate
    /// --mask-offset` does (auto: photos' masks taken as exact); the rows'
    /// `outline_offset_px` is the offset taken out, `outline_offset_seen_px` what the
    /// check found.
    #[arg(long, default_value = "auto", value_parser = bodyshape_estimate::MaskOffset::parse, requires = "refine")]
    pub mask_offset: bodyshape_estimate::MaskOffset,
    /// With --refine: write every refined view whose silhouette agrees with the true
    /// body's under IoU 0.98 to DIR/SAMPLE_VIEW.png (white: both; red: the true
    /// silhouette only; cyan: the fit only; grey: the input mask only), to see
    /// where a fit goes wrong. SAMPLE is the index `synth --seed S` writes the body under.
    #[arg(long, requires = "refine", value_name = "DIR")]
    pub dump_views: Option<PathBuf>,
    /// With --refine: refine only these held-out samples (comma-separated indices, as
    /// `worst_views` and `not_improved` name them), to look at a few cases again; the
    /// regression rows still cover all `--n`.
    #[arg(long, requires = "refine", value_delimiter = ',', value_name = "SAMPLES")]
    pub cases: Option<Vec<u64>>,
    #[arg(long)]
    pub json: bool,
    /// SCAPE model file (default: the embedded one).
    #[arg(long)]
    pub scape: Option<PathBuf>,
}

/// The noise `eval` puts on its held-out masks (None: `--clean`).
fn eval_mask_noise(args: &EvalArgs) -> Option<MaskNoise> {
    (!args.clean).then(|| MaskNoise { boundary_px: args.mask_noise, bias_px: args.mask_bias, ..MaskNoise::default() })
}

/// A weight given on the command line: a finite number ≥ 0.
fn parse_positive_weight(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(w) if w.is_finite() && w >= 0.0 => Ok(w),
        _ => Err(format!("'{text}' is not a weight (a finite number ≥ 0)")),
    }
}

/// A prior's σ in degrees: finite and > 0 (at most 180°).
fn parse_sigma_deg(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(d) if d.is_finite() && d > 0.0 && d <= 180.0 => Ok(d),
        _ => Err(format!("'{text}' is not a prior's σ (degrees, > 0 and ≤ 180)")),
    }
}

/// `--camera-jitter-range D,H,T`: distance (m), height (m), tilt (°), each ≥ 0 and
/// at most 2 m, 1 m and 20°.
fn parse_camera_jitter(text: &str) -> Result<sample::CameraJitter> {
    let parts: Vec<f64> = text
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("--camera-jitter-range {text}: expected three numbers D,H,T"))?;
    let [d, h, t] = parts[..] else { bail!("--camera-jitter-range {text}: expected three numbers D,H,T") };
    if !([d, h, t].iter().all(|x| x.is_finite() && *x >= 0.0) && d <= 2.0 && h <= 1.0 && t <= 20.0) {
        bail!("--camera-jitter-range {text}: distance 0–2 m, height 0–1 m and tilt 0–20° are allowed");
    }
    Ok(sample::CameraJitter { distance_m: d, height_m: h, tilt_deg: t })
}
/// The held-out rig of `eval --cameras`: the camera file at `path`, which must name
/// every view of the regressors in `set`. A rig that sees the mirror image of the
/// training rig ([`seen_mirrored`]: the side camera at −x) is regressed mirrored, as
/// `estimate` does, which is said on stderr.
fn eval_rig(path: &Path, set: &[SetEntry]) -> Result<Rig> {
    let text = crate::cli::read_json_text(path)?;
    let rig = Rig::from_json_str(&text).with_context(|| format!("{}", path.display()))?;
    for (setting, _) in set {
        if let Some(missing) = setting.views.iter().find(|v| !rig.views.iter().any(|(n, _)| n == *v)) {
            bail!(
                "{}: no view named '{missing}', which the regressor setting {} needs",
                path.display(),
                setting.label()
            );
        }
    }
    if seen_mirrored(&rig_directions(&rig)) {
        eprintln!(
            "{}: its side camera stands on the body's right (−x), where the regressors were trained with the left side in view: regressed from the mirror image (cameras mirrored, masks flipped, the answers mirrored back) and refined as photographed, as `estimate` does",
            path.display()
        );
    }
    Ok(rig)
}
/// The fitting options for `n` examples of `outputs` targets of which the first
/// `components` are β: β counts fully in validation, each pose target a quarter.
fn fit_options(args: &TrainArgs, outputs: usize, components: usize) -> FitOptions {
    let weights = (0..outputs).map(|c| if c < components { 1.0 } else { 0.25 }).collect();
    FitOptions {
        fourier: args.fourier,
        principal: args.principal,
        components: args.components.max(1),
        output_weights: Some(weights),
        seed: args.seed,
        ..FitOptions::default()
    }
}

/// How `train`'s bodies are drawn: SCAPE's shape prior, the arms, legs and wrists
/// as its arguments ask.
fn training_family(args: &TrainArgs) -> Result<SampleFamily> {
    Ok(SampleFamily {
        shape: ShapeSource::Pca,
        arm_abduction_deg: crate::synth_cmd::parse_arm_abduction(&args.arm_abduction)?,
        leg_abduction_deg: crate::synth_cmd::parse_leg_abduction(&args.leg_abduction)?,
        one_leg_out: false,
        wrist_turn_deg: args.wrist_turn,
    })
}

pub fn train(args: TrainArgs, body_model: Option<&Path>) -> Result<()> {
    if args.n < 50 {
        bail!("--n must be at least 50");
    }
    if args.principal == 0 {
        bail!(
            "--principal must be at least 1 (the kernel regressors and the mixture's gate see that many coordinates)"
        );
    }
    let parse_methods = |list: &str| -> Result<Vec<Method>> {
        list.split(',')
            .map(|m| Method::parse(m.trim()).with_context(|| format!("regressor {m:?}: expected ridge, kernel or moe")))
            .collect()
    };
    let default_methods = parse_methods(&args.regressor).context("--regressor")?;
    // Each `--views` item: VIEWS[+height][:METHODS].
    let settings: Vec<(Setting, Vec<Method>)> = args
        .views
        .split(';')
        .map(|item| -> Result<(Setting, Vec<Method>)> {
            let (label, methods) = match item.split_once(':') {
                Some((l, m)) => (l, parse_methods(m)?),
                None => (item, default_methods.clone()),
            };
            let mut setting = Setting::parse(label)?;
            setting.blocks = parse_feature_blocks(&args.features).context("--features")?;
            Ok((setting, methods))
        })
        .collect::<Result<_>>()
        .context("--views")?;
    let model = bodyshape_estimate::models::load_scape(
        args.scape.as_deref(),
        bodyshape_estimate::models::load_body_model(body_model)?,
    )?;
    let started = std::time::Instant::now();
    let all = Rig::default_rig();
    let noise = (!args.clean).then(MaskNoise::default);
    eprintln!(
        "rendering {} training samples (seed {}, {} masks) and extracting features",
        args.n,
        args.seed,
        if args.clean { "clean" } else { "noisy" }
    );
    let limbs = training_family(&args)?;
    let jitter = (!args.fixed_cameras).then(|| parse_camera_jitter(&args.camera_jitter_range)).transpose()?;
    let data = dataset(&model, &all, args.seed, args.n, noise, jitter, limbs, Pictures::Masks)?;
    let k = model.components();
    let y: Vec<Vec<f64>> = data.iter().map(|d| targets(&d.params, k, &d.ground)).collect();
    // Heights (m) of the standard-pose bodies, where a setting takes the known height.
    let heights: Vec<f64> = if settings.iter().any(|(s, _)| s.known_height) {
        eprintln!("[{:.1}s] measuring heights for the known-height settings", started.elapsed().as_secs_f64());
        data.par_iter().map(|d| standard_height(&model, &d.params)).collect()
    } else {
        vec![0.0; data.len()]
    };
    let height_model = if settings.iter().any(|(s, _)| s.known_height) {
        let betas: Vec<Vec<f64>> = data.iter().map(|d| d.params.beta.clone().unwrap_or_default()).collect();
        Some(HeightModel::fit(&betas, &heights, &model.shape.prior_covariance)?)
    } else {
        None
    };
    let mut set = Vec::new();
    for (setting, methods) in &settings {
        let names = setting.label();
        // Features of a setting: the listed views' blocks of the full-rig features.
        let x: Vec<Vec<f32>> =
            data.iter().zip(&heights).map(|(d, &h)| setting.features(&d.features, &all, h)).collect();
        // The mixture's experts use the bandwidth validated for the kernel regressor.
        let mut kernel_sigma_factor: Option<f64> = None;
        for &method in methods {
            let t0 = std::time::Instant::now();
            eprintln!(
                "[{:.1}s] {}: {} regression, {} features → {} targets",
                started.elapsed().as_secs_f64(),
                names,
                method.name(),
                x[0].len(),
                y[0].len()
            );
            let mut opts = fit_options(&args, y[0].len(), k);
            if let (Method::Mixture, Some(f)) = (method, kernel_sigma_factor) {
                opts.sigma_factors = vec![f];
            }
            let mut reg = Regressor::fit(method, &x, &y, &opts)?;
            if method == Method::Kernel {
                kernel_sigma_factor = Some(reg.map.sigma / (reg.map.principal.max(1) as f64).sqrt());
            }
            reg.info = serde_json::json!({
                "method": method.name(), "views": setting.views, "known_height": setting.known_height,
                "features": setting.blocks.iter().map(|&b| FEATURE_BLOCKS[b].0).collect::<Vec<_>>(),
                "n": args.n, "seed": args.seed, "mask_noise": !args.clean, "camera_jitter": !args.fixed_cameras,
                "arm_abduction_deg": limbs.arm_abduction_deg, "leg_abduction_deg": limbs.leg_abduction_deg,
                "wrist_turn_deg": limbs.wrist_turn_deg,
                "features_rectified": true,
                "targets": { "beta": k, "pose_joints": model.body.skeleton.len(), "root_translation_from_ground_point": 3 },
                "lambda_linear": reg.lambda_linear, "lambda_kernel": reg.lambda_kernel, "sigma": reg.map.sigma,
                "principal": reg.map.principal, "fourier": reg.map.fourier(),
                "fit_seconds": t0.elapsed().as_secs_f64(),
            })
            .to_string();
            eprintln!(
                "    λ_linear {} λ_kernel {} σ {:.2} ({:.1}s)",
                reg.lambda_linear,
                reg.lambda_kernel,
                reg.map.sigma,
                t0.elapsed().as_secs_f64()
            );
            set.push((setting.clone(), reg));
        }
    }
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    write_atomic(&args.out, &bodyshape_geometry::binio::gzip(&write_set(&set, height_model.as_ref())))
        .with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!("[{:.1}s] wrote {}", started.elapsed().as_secs_f64(), args.out.display());
    Ok(())
}

/// Mean, median and 90th percentile of absolute errors.
fn stats(mut v: Vec<f64>) -> serde_json::Value {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    serde_json::json!({ "mean": v.iter().sum::<f64>() / v.len() as f64, "median": q(0.5), "p90": q(0.9) })
}

/// A method's prediction (a [`targets`] vector) for held-out case i.
type Predictor<'a> = Box<dyn Fn(usize) -> Result<Vec<f64>> + Sync + 'a>;

/// Angle (rad) between two axis-angle rotations.
fn rotation_error(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let (qa, qb) = (UnitQuaternion::from_scaled_axis(*a), UnitQuaternion::from_scaled_axis(*b));
    qa.angle_to(&qb)
}

/// One held-out case as `eval --refine` refined it.
struct RefinedCase {
    /// [`case_errors`] of the refined body.
    errors: [f64; 12],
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

/// Errors of one case: vertex, height, chest, waist, hip (mm), volume (%), mass
/// (kg), pose (deg, mean over the varied joints), yaw (deg), translation (mm),
/// seconds, signed volume error (%, estimate − truth).
fn case_errors(
    model: &ScapeModel,
    truth: &(SampleParams, bodyshape_body::Body, bodyshape_measure::Measurements),
    prediction: &[f64],
    varied: &[usize],
    seconds: f64,
) -> Result<[f64; 12]> {
    let (tp, tb, t) = truth;
    let (beta, pose) = split_targets(prediction, model.components(), model.body.skeleton.len());
    let p = SampleParams { beta: Some(beta), phenotype: None, ..tp.clone() };
    let body = sample::standard_body(model, &p);
    let m = measure_body(&body.mesh, &model.body, DEFAULT_DENSITY_KG_PER_L)
        .with_context(|| format!("sample {}: the estimated body", tp.index))?;
    let vertex = body.mesh.vertices_f64().iter().zip(tb.mesh.vertices_f64()).map(|(a, b)| (a - b).norm()).sum::<f64>()
        / body.mesh.vertices.len() as f64;
    let d = |a: Option<f64>, b: Option<f64>| (a.unwrap_or(f64::NAN) - b.unwrap_or(f64::NAN)).abs() * 1e3;
    let pose_deg = varied.iter().map(|&j| rotation_error(&pose.axis_angle[j], &tp.pose.axis_angle[j])).sum::<f64>()
        / varied.len().max(1) as f64
        * 180.0
        / std::f64::consts::PI;
    let yaw_deg = (pose.axis_angle[0].y - tp.pose.axis_angle[0].y).abs() * 180.0 / std::f64::consts::PI;
    let dt = pose.root_translation - tp.pose.root_translation;
    Ok([
        vertex * 1e3,
        (m.height_m - t.height_m).abs() * 1e3,
        d(m.chest_circ_m, t.chest_circ_m),
        d(m.waist_circ_m, t.waist_circ_m),
        d(m.hip_circ_m, t.hip_circ_m),
        (m.volume_l - t.volume_l).abs() / t.volume_l * 100.0,
        (m.mass_kg - t.mass_kg).abs(),
        pose_deg,
        yaw_deg,
        (dt.x * dt.x + dt.z * dt.z).sqrt() * 1e3,
        seconds,
        (m.volume_l - t.volume_l) / t.volume_l * 100.0,
    ])
}

/// Rotation error (deg) of each `varied` joint of a [`targets`] vector against the
/// true pose `[varied.len()]`, the joints' local axis-angle rotations compared.
fn joint_errors_deg(model: &ScapeModel, truth: &SampleParams, prediction: &[f64], varied: &[usize]) -> Vec<f64> {
    let (_, pose) = split_targets(prediction, model.components(), model.body.skeleton.len());
    varied.iter().map(|&j| rotation_error(&pose.axis_angle[j], &truth.pose.axis_angle[j]).to_degrees()).collect()
}

/// β at Mahalanobis distance 2 from `truth` under the PCA prior, in a seeded
/// random direction.
fn two_sigma_off(model: &ScapeModel, truth: &[f64], seed: u64) -> Vec<f64> {
    use rand::SeedableRng;
    use rand_distr::Distribution;
    let k = truth.len();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x2515 ^ seed);
    let z: Vec<f64> = (0..k).map(|_| rand_distr::StandardNormal.sample(&mut rng)).collect();
    let norm = z.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
    let cov = nalgebra::DMatrix::from_row_slice(k, k, &model.shape.prior_covariance);
    let l = cov.cholesky().map(|c| c.l()).unwrap_or_else(|| nalgebra::DMatrix::identity(k, k));
    let d = l * nalgebra::DVector::from_iterator(k, z.iter().map(|v| 2.0 * v / norm));
    truth.iter().zip(d.iter()).map(|(a, b)| a + b).collect()
}

/// Names of the [`case_errors`] columns as the eval JSON has them.
const COLUMNS: [&str; 10] = [
    "vertex_mm",
    "height_mm",
    "chest_mm",
    "waist_mm",
    "hip_mm",
    "volume_pct",
    "mass_kg",
    "pose_deg",
    "yaw_deg",
    "translation_mm",
];

pub fn eval(args: EvalArgs, body_model: Option<&Path>) -> Result<()> {
    if args.n == 0 {
        bail!("--n must be at least 1");
    }
    if args.input == "photo" && (args.mask_noise != 1 || args.mask_bias != 0) {
        bail!("--mask-noise and --mask-bias apply to masks; photos are segmented automatically (--input photo)");
    }
    if args.input != "photo" && args.jpeg_quality.is_some() {
        bail!("--jpeg-quality stores the rendered photos as JPEG, so it needs --input photo");
    }
    let shape = if args.shape == "phenotype" { ShapeSource::Phenotype } else { ShapeSource::Pca };
    if shape == ShapeSource::Phenotype && args.refine_perturbed {
        bail!(
            "--shape phenotype: the MakeHuman bodies have no true β to perturb, so --refine-perturbed needs --shape pca"
        );
    }
    if let Some(bad) = args.cases.iter().flatten().find(|&&c| c >= args.n) {
        bail!("--cases {bad}: the held-out samples are 0..{} (--n {})", args.n - 1, args.n);
    }
    if let Some(dir) = &args.dump_views {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("--dump-views {}: cannot create the folder", dir.display()))?;
    }
    let RegressorSet { entries: mut set, height: height_model } = load_set(args.model.as_deref())?;
    if let Some(v) = &args.views {
        let wanted: Vec<String> = parse_views(v)?.views.into_iter().map(|x| x.0).collect();
        set.retain(|(setting, _)| setting.views == wanted);
        if set.is_empty() {
            bail!("--views {v}: the regressor file has no regressor for this view setting");
        }
    }
    let model = bodyshape_estimate::models::load_scape(
        args.scape.as_deref(),
        bodyshape_estimate::models::load_body_model(body_model)?,
    )?;
    let (k, joints) = (model.components(), model.body.skeleton.len());
    if let Some((_, r)) = set.iter().find(|(_, r)| r.outputs != k + 3 * joints + 3) {
        bail!(
            "the regressor predicts {} targets, this SCAPE model needs {} (β {k}, pose {}): retrain it with `bodyshape train`",
            r.outputs,
            k + 3 * joints + 3,
            3 * joints + 3
        );
    }
    let all = match &args.cameras {
        None => Rig::default_rig(),
        Some(p) => eval_rig(p, &set)?,
    };
    let config = SamplerConfig::default();
    let standard = |p: &SampleParams| -> Result<(bodyshape_body::Body, bodyshape_measure::Measurements)> {
        let b = sample::standard_body(&model, p);
        let m = measure_body(&b.mesh, &model.body, DEFAULT_DENSITY_KG_PER_L)?;
        Ok((b, m))
    };
    // Baselines, fitted on training seed 1: the mean body (prior mean β, mean pose)
    // and a linear map from true (height, mass) to every target (Bartol et al. 2022).
    let train_params: Vec<SampleParams> =
        (0..(args.n * 4).clamp(50, 1000)).map(|i| sample::draw(&model, &config, 1, i)).collect();
    let hm_x: Vec<Vec<f32>> = train_params
        .par_iter()
        .map(|p| standard(p).map(|(_, m)| vec![m.height_m as f32, m.mass_kg as f32]))
        .collect::<Result<_>>()?;
    let hm_y: Vec<Vec<f64>> = train_params.iter().map(|p| targets(p, k, &Vector3::zeros())).collect();
    let hm = Regressor::least_squares(&hm_x, &hm_y)?;
    let mut mean_targets: Vec<f64> =
        (0..hm_y[0].len()).map(|c| hm_y.iter().map(|t| t[c]).sum::<f64>() / hm_y.len() as f64).collect();
    mean_targets[..k].copy_from_slice(&model.shape.prior_mean);
    let photo = args.input == "photo";
    let noise = if photo { None } else { eval_mask_noise(&args) };
    eprintln!(
        "evaluating on {} held-out samples (seed {}, {})",
        args.n,
        args.seed,
        match noise {
            _ if photo => "photos, segmented automatically".to_string(),
            None => "clean masks".to_string(),
            Some(z) => format!("noisy masks: ±{} px outline noise, {:+} px bias", z.boundary_px, z.bias_px),
        }
    );
    let pictures = if photo {
        Pictures::Photos { random_lighting: args.random_lighting, jpeg_quality: args.jpeg_quality }
    } else {
        Pictures::Masks
    };
    let limbs = SampleFamily {
        shape,
        arm_abduction_deg: crate::synth_cmd::parse_arm_abduction(&args.arm_abduction)?,
        leg_abduction_deg: crate::synth_cmd::parse_leg_abduction(&args.leg_abduction)
            .and_then(|legs| crate::synth_cmd::check_one_leg_out(args.one_leg_out, legs).map(|()| legs))?,
        one_leg_out: args.one_leg_out,
        wrist_turn_deg: args.wrist_turn,
    };
    let jitter = args.camera_jitter.then(|| parse_camera_jitter(&args.camera_jitter_range)).transpose()?;
    let test = dataset(&model, &all, args.seed, args.n, noise, jitter, limbs, pictures)?;
    let segmentation_failures = args.n as usize - test.len();
    if photo {
        eprintln!("{segmentation_failures} of {} photos could not be segmented automatically (left out)", args.n);
    }
    let truths: Vec<(SampleParams, bodyshape_body::Body, bodyshape_measure::Measurements)> =
        test.par_iter().map(|e| standard(&e.params).map(|(b, m)| (e.params.clone(), b, m))).collect::<Result<_>>()?;
    let varied: Vec<usize> =
        (1..joints).filter(|&j| truths.iter().any(|t| t.0.pose.axis_angle[j].norm() > 1e-9)).collect();
    let (truths, height_model, model) = (&truths, height_model.as_ref(), &model);
    let mut settings: Vec<Setting> = Vec::new();
    for (setting, _) in &set {
        if !settings.contains(setting) {
            settings.push(setting.clone());
        }
    }
    let mut table = Vec::new();
    let (test, all) = (&test, &all);
    for setting in &settings {
        let views = &setting.views;
        let mut methods: Vec<(&str, bool, Predictor<'_>)> = set
            .iter()
            .filter(|(s, _)| s == setting)
            .map(|(_, reg)| -> (&str, bool, Predictor<'_>) {
                (
                    reg.method.name(),
                    true,
                    Box::new(move |i: usize| {
                        let h = truths[i].2.height_m;
                        let mut t = reg.predict(&setting.features(&test[i].features, all, h));
                        add_ground(&mut t, k, joints, &test[i].ground);
                        if test[i].mirrored {
                            t = mirrored_targets(model, &t)?;
                        }
                        if let (true, Some(hm)) = (setting.known_height, height_model) {
                            let b = hm.condition(model, &truths[i].0, &t[..k], h);
                            t[..k].copy_from_slice(&b);
                        }
                        Ok(t)
                    }),
                )
            })
            .collect();
        methods.push(("mean-body", false, Box::new(|_| Ok(mean_targets.clone()))));
        methods.push((
            "height-mass-linear",
            false,
            Box::new(|i: usize| Ok(hm.predict(&[truths[i].2.height_m as f32, truths[i].2.mass_kg as f32]))),
        ));
        let mut regression_rows: Vec<(&str, Vec<[f64; 12]>)> = Vec::new();
        for (method, uses_images, predict) in &methods {
            let (rows, by_joint): (Vec<[f64; 12]>, Vec<Vec<f64>>) = (0..test.len())
                .into_par_iter()
                .map(|i| {
                    let started = std::time::Instant::now();
                    let prediction = predict(i)?;
                    let mut seconds = started.elapsed().as_secs_f64();
                    if *uses_images {
                        seconds += test[i].feature_seconds * views.len() as f64 / all.views.len() as f64;
                    }
                    let errors = case_errors(model, &truths[i], &prediction, &varied, seconds)
                        .with_context(|| format!("{method} on {}", views.join(",")))?;
                    Ok((errors, joint_errors_deg(model, &truths[i].0, &prediction, &varied)))
                })
                .collect::<Result<Vec<_>>>()?
                .into_iter()
                .unzip();
            let col = |c: usize| rows.iter().map(|r| r[c]).collect::<Vec<f64>>();
            let mut secs = col(10);
            secs.sort_by(f64::total_cmp);
            let inputs: Vec<&str> = if setting.known_height { vec!["height"] } else { vec![] };
            let mut row = serde_json::json!({
                "method": method, "views": views, "known_inputs": inputs, "refined": false, "input": args.input,
                "mask_noise": noise.is_some(), "mask_noise_px": noise.map_or(0, |z| z.boundary_px),
                "mask_bias_px": noise.map_or(0, |z| z.bias_px),
            });
            for (c, name) in COLUMNS.iter().enumerate() {
                row[*name] = stats(col(c));
            }
            // Signed: a biased mask shows as a biased volume, which the MAE hides.
            row["volume_signed_pct"] = stats(col(11));
            row["seconds_per_case"] = serde_json::json!({ "median": secs[secs.len() / 2] });
            // Which joints the pose error is in: the mean per varied joint.
            row["pose_deg_by_joint"] = varied
                .iter()
                .enumerate()
                .map(|(c, &j)| {
                    let mean = by_joint.iter().map(|e| e[c]).sum::<f64>() / by_joint.len().max(1) as f64;
                    (model.body.skeleton.names[j].clone(), serde_json::json!((mean * 1e3).round() / 1e3))
                })
                .collect::<serde_json::Map<_, _>>()
                .into();
            table.push(row);
            regression_rows.push((method, rows));
        }
        if args.refine && !setting.known_height {
            // Refine the best regressor of the setting (moe when present).
            if let Some(reg) = best_regressor(&set, setting) {
                eprintln!("refining {} on {} ({} cases)", reg.method.name(), setting.label(), test.len());
                // The held-out cases refined (positions in `test`), all unless --cases.
                let cases: Vec<usize> = (0..test.len())
                    .filter(|&i| args.cases.as_ref().is_none_or(|c| c.contains(&test[i].params.index)))
                    .collect();
                if cases.is_empty() {
                    bail!("--cases: none of the samples named is among the held-out cases of {}", setting.label());
                }
                let refined: Vec<RefinedCase> = cases
                    .par_iter()
                    .map(|&i| -> Result<RefinedCase> {
                        let started = std::time::Instant::now();
                        let mut starts = refinement_starts(
                            reg,
                            &setting.features(&test[i].features, all, truths[i].2.height_m),
                            k,
                            joints,
                            &test[i].ground,
                        );
                        if test[i].mirrored {
                            starts = starts.into_iter().map(|s| mirrored_start(model, s)).collect::<Result<_>>()?;
                        }
                        if args.refine_from_truth {
                            // A MakeHuman body has no β: the closest body of the shape
                            // space to its rest mesh stands in (vertex least squares).
                            let params = &test[i].params;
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
                        let params = &test[i].params;
                        let inputs: Vec<(Vec<u8>, Option<Vec<u8>>)> = if photo {
                            sample_photos(model, params, args.seed, args.random_lighting, args.jpeg_quality)
                                .context("photo segmentation")?
                                .into_iter()
                                .map(|(mask, gray)| (mask, (!args.no_photo_terms).then_some(gray)))
                                .collect()
                        } else {
                            sample_masks(model, params, args.seed, noise.as_ref())
                                .into_iter()
                                .map(|m| (m, None))
                                .collect()
                        };
                        let views: Vec<View> = params
                            .rig
                            .views
                            .iter()
                            .zip(inputs)
                            .filter(|((name, _), _)| setting.views.contains(name))
                            .map(|((name, camera), (mask, photo))| View {
                                name: name.clone(),
                                camera: camera.clone(),
                                mask,
                                photo,
                            })
                            .collect();
                        let images = Images::new(views)?;
                        let base = args.mask_offset.refine_options(photo);
                        let options = RefineOptions {
                            pyramid_levels: args.pyramid_levels,
                            facing_phase: !args.no_facing_phase,
                            restart_points_off: if args.no_restart { 0 } else { base.restart_points_off },
                            prior_weight: args.prior_weight.unwrap_or(base.prior_weight),
                            wrist_sigma: args.wrist_sigma_deg.map_or(base.wrist_sigma, f64::to_radians),
                            elbow_sigma: args.elbow_sigma_deg.map_or(base.elbow_sigma, f64::to_radians),
                            ..base
                        };
                        let fit = refine_best(model, &images, &starts, &options)?;
                        let refined_targets = |fit: &bodyshape_fit::Fit| {
                            let p =
                                SampleParams { beta: Some(fit.beta.clone()), pose: fit.pose.clone(), ..params.clone() };
                            let mut t = targets(&p, k, &Vector3::zeros());
                            t[k + 1] += fit.turn;
                            t
                        };
                        let seconds = started.elapsed().as_secs_f64() + test[i].feature_seconds;
                        let errors = case_errors(model, &truths[i], &refined_targets(&fit), &varied, seconds)
                            .context("the refined body")?;
                        let truth_mesh = sample::body(model, params).mesh;
                        let truth_masks: Vec<Vec<u8>> = images
                            .views
                            .iter()
                            .map(|v| bodyshape_synth::raster::rasterise_mask(&truth_mesh, &v.camera))
                            .collect();
                        let truth_iou = images
                            .views
                            .iter()
                            .zip(&truth_masks)
                            .map(|(v, t)| bodyshape_fit::refine::iou(t, &v.mask))
                            .collect();
                        // Against the true body's noise-free silhouettes.
                        let clean_iou: Vec<f64> = images
                            .views
                            .iter()
                            .zip(&truth_masks)
                            .map(|(v, t)| {
                                bodyshape_fit::refine::iou(
                                    &bodyshape_synth::raster::rasterise_mask(&fit.mesh, &v.camera),
                                    t,
                                )
                            })
                            .collect();
                        if let Some(dir) = &args.dump_views {
                            for ((v, t), iou) in images.views.iter().zip(&truth_masks).zip(&clean_iou) {
                                if *iou < 0.98 {
                                    let fitted = bodyshape_synth::raster::rasterise_mask(&fit.mesh, &v.camera);
                                    let path = dir.join(format!("{:06}_{}.png", params.index, v.name));
                                    write_view_overlay(&path, v, t, &fitted)?;
                                }
                            }
                        }
                        let converged = if args.refine_perturbed {
                            let start = two_sigma_off(model, params.beta.as_deref().unwrap_or(&beta0), i as u64);
                            let f = refine(model, &images, &start, &pose0, &options)?;
                            let e = case_errors(model, &truths[i], &refined_targets(&f), &varied, 0.0)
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
                            joint_deg: varied
                                .iter()
                                .map(|&j| model.body.skeleton.names[j].clone())
                                .zip(joint_errors_deg(model, &truths[i].0, &refined_targets(&fit), &varied))
                                .collect(),
                        })
                    })
                    .collect::<Result<_>>()?;
                let before = regression_rows.iter().find(|r| r.0 == reg.method.name()).map(|r| &r.1);
                let improved = before.map_or(f64::NAN, |b| {
                    refined.iter().zip(&cases).filter(|(r, i)| r.errors[0] < b[**i][0]).count() as f64
                        / refined.len().max(1) as f64
                });
                let col = |c: usize| refined.iter().map(|r| r.errors[c]).collect::<Vec<f64>>();
                let ious: Vec<f64> = refined.iter().flat_map(|r| r.iou_vs_input.iter().copied()).collect();
                let mut secs = col(10);
                secs.sort_by(f64::total_cmp);
                // The priors the fits used (the defaults unless given), so a row says what it measured.
                let base = args.mask_offset.refine_options(photo);
                let mut row = serde_json::json!({
                    "method": reg.method.name(), "views": views, "known_inputs": Vec::<&str>::new(), "refined": true,
                    "input": args.input, "mask_noise": noise.is_some(),
                    "mask_noise_px": noise.map_or(0, |z| z.boundary_px), "mask_bias_px": noise.map_or(0, |z| z.bias_px),
                    "from_truth": args.refine_from_truth,
                    "photo_terms": photo && !args.no_photo_terms, "facing_phase": !args.no_facing_phase, "restart": !args.no_restart, "mask_offset": format!("{:?}", args.mask_offset).to_lowercase(),
                    "random_lighting": photo && args.random_lighting,
                    "jpeg_quality": if photo { args.jpeg_quality } else { None },
                    "prior_weight": args.prior_weight.unwrap_or(base.prior_weight),
                    "wrist_sigma_deg": args.wrist_sigma_deg.unwrap_or(base.wrist_sigma.to_degrees()),
                    "elbow_sigma_deg": args.elbow_sigma_deg.unwrap_or(base.elbow_sigma.to_degrees()),
                });
                for (c, name) in COLUMNS.iter().enumerate() {
                    row[*name] = stats(col(c));
                }
                // Signed: a biased mask shows as a biased volume, which the MAE hides.
                row["volume_signed_pct"] = stats(col(11));
                // The outline offset the fits found (px; 0 when it is not fitted).
                row["outline_offset_px"] = stats(refined.iter().map(|r| r.outline_offset_px).collect());
                let seen: Vec<f64> = refined.iter().filter_map(|r| r.outline_offset_seen_px).collect();
                if !seen.is_empty() {
                    let mut row_seen = stats(seen.clone());
                    row_seen["max_abs"] = serde_json::json!(seen.iter().fold(0.0f64, |m, d| m.max(d.abs())));
                    // Per case, in sample order.
                    row_seen["cases"] = serde_json::json!(seen);
                    row_seen["kept_fraction"] = serde_json::json!(
                        refined.iter().filter(|r| r.outline_offset_px != 0.0).count() as f64 / refined.len() as f64
                    );
                    row["outline_offset_seen_px"] = row_seen;
                }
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
                let fitted_names: Vec<&String> = test
                    .first()
                    .map(|t| t.params.rig.views.iter().map(|v| &v.0).filter(|n| views.contains(n)).collect())
                    .unwrap_or_default();
                row["iou_vs_true_silhouette_by_view"] = fitted_names
                    .iter()
                    .enumerate()
                    .map(|(v, name)| {
                        let per: Vec<f64> =
                            refined.iter().filter_map(|r| r.iou_vs_true_silhouette.get(v).copied()).collect();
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
                            "sample": test[cases[i]].params.index,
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
                                "sample": test[i].params.index, "regression_vertex_mm": before,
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
                if args.refine_perturbed {
                    let c = refined.iter().filter(|r| r.converged_from_2_sigma == Some(true)).count();
                    row["converged_from_2_sigma_fraction"] = serde_json::json!(c as f64 / refined.len().max(1) as f64);
                }
                row["seconds_per_case"] = serde_json::json!({ "median": secs[secs.len() / 2] });
                row["cases"] = refined
                    .iter()
                    .zip(&cases)
                    .map(|(r, &i)| r.to_json(test[i].params.index, &fitted_names, before.map(|b| b[i][0])))
                    .collect::<Vec<_>>()
                    .into();
                table.push(row);
            }
        }
    }
    let doc = serde_json::json!({
        "n": args.n, "seed": args.seed, "shape": args.shape, "input": args.input, "camera_jitter": args.camera_jitter,
        "segmentation_failures": segmentation_failures,
        "regressed_mirrored": test.iter().filter(|e| e.mirrored).count(), "rows": table
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        print_table(&table);
    }
    Ok(())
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
    let bytes =
        bodyshape_estimate::output::png(&rgb, view.camera.width, view.camera.height, image::ExtendedColorType::Rgb8)?;
    write_atomic(path, &bytes).with_context(|| format!("cannot write {}", path.display()))
}

/// The eval table for people: mean absolute errors, one row per method and setting.
fn print_table(table: &[serde_json::Value]) {
    println!(
        "{:<19} {:<17} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>6} {:>6}",
        "method (MAE)",
        "views",
        "vert mm",
        "hgt mm",
        "chst mm",
        "wst mm",
        "hip mm",
        "vol %",
        "mass kg",
        "pose °",
        "yaw °",
        "ms"
    );
    for r in table {
        let g = |k: &str| r[k]["mean"].as_f64().unwrap_or(f64::NAN);
        let mut v: Vec<&str> =
            r["views"].as_array().map(|a| a.iter().filter_map(|x| x.as_str()).collect()).unwrap_or_default();
        v.extend(r["known_inputs"].as_array().into_iter().flatten().filter_map(|x| x.as_str()));
        println!(
            "{:<19} {:<17} {:>7.1} {:>7.1} {:>7.1} {:>7.1} {:>7.1} {:>7.2} {:>7.2} {:>7.2} {:>6.2} {:>6.2}",
            r["method"].as_str().unwrap_or(""),
            v.join("+"),
            g("vertex_mm"),
            g("height_mm"),
            g("chest_mm"),
            g("waist_mm"),
            g("hip_mm"),
            g("volume_pct"),
            g("mass_kg"),
            g("pose_deg"),
            g("yaw_deg"),
            r["seconds_per_case"]["median"].as_f64().unwrap_or(f64::NAN) * 1e3
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_round_trip_and_select_their_features() {
        let rig = Rig::default_rig();
        for label in ["front,side", "front+height", "side#contour", "front,side+height#distance"] {
            let s = Setting::parse(label).expect("parses");
            assert_eq!(s.label(), label);
            // Full-rig features: view k's block b filled with 10k + b.
            let all: Vec<f32> = (0..2)
                .flat_map(|k| {
                    FEATURE_BLOCKS.iter().enumerate().flat_map(move |(b, (_, n))| vec![(10 * k + b) as f32; *n])
                })
                .collect();
            let f = s.features(&all, &rig, 1.75);
            assert_eq!(f.len(), s.len(), "{label}");
            assert_eq!(f.last() == Some(&1.75), s.known_height, "{label}");
            let side_contour = f.contains(&10.0);
            assert_eq!(side_contour, s.views.contains(&"side".to_string()) && s.blocks.contains(&0), "{label}");
        }
        assert!(Setting::parse("front+weight").is_err());
        assert!(Setting::parse("top").is_err());
        assert!(Setting::parse("front#colour").is_err());
    }

    #[test]
    fn a_prior_sigma_is_positive_finite_degrees() {
        assert_eq!(parse_sigma_deg("10"), Ok(10.0));
        assert_eq!(parse_sigma_deg("0.5"), Ok(0.5));
        for bad in ["0", "-3", "NaN", "inf", "181", "ten", ""] {
            let e = parse_sigma_deg(bad).expect_err(bad);
            assert!(e.contains(&format!("'{bad}'")) && e.contains("degrees"), "{e}");
        }
    }

    #[test]
    fn a_side_camera_at_minus_x_is_seen_mirrored() {
        let d = |name: &str, x: f64, z: f64| (name.to_string(), Vector3::new(x, 0.0, z).normalize());
        assert!(!seen_mirrored(&[d("front", 0.0, 1.0), d("side", 1.0, 0.0)]));
        assert!(seen_mirrored(&[d("front", 0.0, 1.0), d("side", -1.0, 0.0)]));
        // A slightly off side camera still reads as its nearer image.
        assert!(seen_mirrored(&[d("front", 0.1, 1.0), d("side", -1.0, 0.3)]));
        assert!(!seen_mirrored(&[d("front", -0.2, 1.0), d("side", 1.0, -0.3)]));
        // The front view alone (and views the training rig does not name) decide nothing.
        assert!(!seen_mirrored(&[d("front", 0.0, 1.0)]));
        assert!(!seen_mirrored(&[d("back", 0.0, -1.0)]));
    }

    #[test]
    fn camera_jitter_ranges_parse_and_refuse_nonsense() {
        let j = parse_camera_jitter("1.4, 0.35,6").expect("three numbers");
        assert_eq!(j, sample::CameraJitter { distance_m: 1.4, height_m: 0.35, tilt_deg: 6.0 });
        assert_eq!(parse_camera_jitter("0.3,0.15,3").expect("the default"), sample::CameraJitter::default());
        for bad in ["1,2", "1,2,3,4", "a,b,c", "-1,0,0", "3,0,0", "0,0,nan", "0,0,45"] {
            assert!(parse_camera_jitter(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_committed_regressor_was_trained_on_trains_default_family() {
        // `bodyshape train --n 40000 --seed 1` is the documented command that rebuilds
        // assets/regressor.bsr.gz: its defaults must be the family the file records.
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            train: TrainArgs,
        }
        let cli = <Cli as clap::Parser>::try_parse_from(["train"]).expect("parses");
        let family = training_family(&cli.train).expect("family");
        let set = load_set(None).expect("the embedded regressor");
        for (setting, reg) in &set.entries {
            let info: serde_json::Value = serde_json::from_str(&reg.info).expect("info is JSON");
            let pair = |k: &str| info[k].as_array().and_then(|a| Some((a.first()?.as_f64()?, a.get(1)?.as_f64()?)));
            assert_eq!(info["wrist_turn_deg"].as_f64(), Some(family.wrist_turn_deg), "{setting:?}: {info}");
            assert_eq!(pair("arm_abduction_deg"), Some(family.arm_abduction_deg), "{setting:?}: {info}");
            assert_eq!(pair("leg_abduction_deg"), Some(family.leg_abduction_deg), "{setting:?}: {info}");
            assert_eq!(info["seed"].as_u64(), Some(cli.train.seed), "{setting:?}: {info}");
        }
    }

    #[test]
    fn training_bodies_turn_their_wrists_as_asked() {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            train: TrainArgs,
        }
        let family = |extra: &[&str]| {
            let cli = <Cli as clap::Parser>::try_parse_from([&["train"][..], extra].concat()).expect("parses");
            training_family(&cli.train).expect("family")
        };
        assert!(<Cli as clap::Parser>::try_parse_from(["train", "--wrist-turn", "50"]).is_err());
        let model = bodyshape_estimate::models::load_scape(
            None,
            bodyshape_estimate::models::load_body_model(None).expect("body"),
        )
        .expect("scape");
        let rig = Rig::default_rig();
        let draw = |f: SampleFamily| dataset(&model, &rig, 7, 3, None, None, f, Pictures::Masks).expect("dataset");
        assert_eq!(family(&[]).wrist_turn_deg, 15.0, "the committed regressor's hands");
        let (held, turned) = (draw(family(&["--wrist-turn", "0"])), draw(family(&["--wrist-turn", "20"])));
        let wrists: Vec<usize> =
            ["wrist_l", "wrist_r"].iter().map(|n| model.body.skeleton.index(n).expect("wrist")).collect();
        for (h, t) in held.iter().zip(&turned) {
            assert_eq!(h.params.beta, t.params.beta);
            for (j, (a, b)) in h.params.pose.axis_angle.iter().zip(&t.params.pose.axis_angle).enumerate() {
                if wrists.contains(&j) {
                    assert_eq!(a.norm(), 0.0, "the family's hands are in line with the forearms");
                    assert!(b.norm() > 1e-3 && b.norm() <= 20f64.to_radians() * 3f64.sqrt() + 1e-9, "{b:?}");
                } else {
                    assert_eq!(a, b, "joint {j}: only the wrists turn");
                }
            }
            assert_ne!(h.features, t.features, "the turned hands are seen");
        }
    }
}
