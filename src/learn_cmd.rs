//! `bodyshape train` and `bodyshape eval`: the regression stage (ridge, kernel
//! ridge, mixture of experts) and its held-out evaluation table.

use anyhow::{Context, Result, bail};
use bodyshape_estimate::dataset::{PhotoSettings, Pictures, SampleFamily};
use bodyshape_estimate::eval::{EvalOptions, RefineEval};
use bodyshape_estimate::models::load_regressors as load_set;
use bodyshape_estimate::regressors::{Setting, parse_feature_blocks, parse_views, write_set};
use bodyshape_estimate::train::TrainOptions;
use bodyshape_geometry::atomic::write_atomic;
use bodyshape_learn::Method;
use bodyshape_synth::Rig;
use bodyshape_synth::noise::MaskNoise;
use bodyshape_synth::sample::{self, ShapeSource};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// Training samples rendered on the fly.
    #[arg(long, default_value_t = 4000)]
    pub n: u64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Settings to learn, ';'-separated: `VIEWS[+height][:METHODS]` (views of the default
    /// rig; `+height`: the known height is an input too; METHODS as --regressor).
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
    /// How far the training bodies' upper arms are raised (°, LO,HI; 0 hanging, 90
    /// horizontal): wider than the measurement pose's 30–60.
    #[arg(long, default_value = "5,90")]
    pub arm_abduction: String,
    /// How far the training bodies' legs are turned out from the body (°, LO,HI, at
    /// most 20): wider than the measurement-pose family's stance (0), so that people
    /// photographed with their feet apart are estimated too.
    #[arg(long, default_value = "0,10")]
    pub leg_abduction: String,
    /// Turn each training body's wrists by up to this much (°, at most 45) about each
    /// axis; 15 is the committed regressor's, 0 the measurement pose's hands.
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
    /// axis (0: the measurement pose's hands, in line with the forearms).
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
    /// With --refine: start every fit at the true β and pose (a MakeHuman body: the
    /// shape space's closest body), to measure what the masks' noise alone costs.
    #[arg(
        help_heading = "Validation (research) options",
        long,
        requires = "refine",
        conflicts_with = "refine_perturbed"
    )]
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
    /// With --input photo: paste each rendered person over a real photograph of this
    /// folder (its JPEG and PNG files; a seeded crop, scale and mirror image per view)
    /// and place them anywhere in the frame, instead of the synthetic texture.
    #[arg(long, value_name = "DIR")]
    pub backgrounds: Option<PathBuf>,
    /// The held-out bodies: `pca` (the SCAPE shape prior, as trained) or `phenotype`
    /// (MakeHuman adults over the macro box, DQS-posed; no true β).
    #[arg(long, default_value = "pca", value_parser = ["pca", "phenotype"])]
    pub shape: String,
    /// With --refine: the weight of β's PCA prior (`fit::RefineOptions::prior_weight`;
    /// default the refinement's own), to validate it on other bodies.
    #[arg(help_heading = "Validation (research) options", long, requires = "refine", value_parser = parse_positive_weight)]
    pub prior_weight: Option<f64>,
    /// With --refine: σ of the wrists' joint prior (°; `fit::RefineOptions::wrist_sigma`,
    /// default 10°, `fit::options::WRIST_SIGMA_DEG`), to validate it, e.g. with --wrist-turn.
    #[arg(help_heading = "Validation (research) options", long, requires = "refine", value_parser = parse_sigma_deg)]
    pub wrist_sigma_deg: Option<f64>,
    /// With --refine: σ of the elbows' joint prior (°; `fit::RefineOptions::elbow_sigma`,
    /// default 3°, `fit::options::ELBOW_SIGMA_DEG`), to validate it.
    #[arg(help_heading = "Validation (research) options", long, requires = "refine", value_parser = parse_sigma_deg)]
    pub elbow_sigma_deg: Option<f64>,
    /// With --refine: levels of the image pyramid (1: full resolution only).
    #[arg(help_heading = "Validation (research) options", long, default_value_t = 1, requires = "refine")]
    pub pyramid_levels: usize,
    /// With --refine: leave out the last phase, in which outlines facing opposite
    /// ways do not match (`fit::RefineOptions::facing_phase`), to measure what it does.
    #[arg(help_heading = "Validation (research) options", long, requires = "refine")]
    pub no_facing_phase: bool,
    /// With --refine: no restart where a fit leaves part of the masks off
    /// (`fit::RefineOptions::restart_points_off`), to measure what it does.
    #[arg(help_heading = "Validation (research) options", long, requires = "refine")]
    pub no_restart: bool,
    /// With --refine: the masks' outline offset treated as `estimate --mask-offset`
    /// does (rows' `outline_offset_px`: taken out; `outline_offset_seen_px`: read).
    #[arg(long, default_value = "auto", value_parser = bodyshape_estimate::MaskOffset::parse, requires = "refine")]
    pub mask_offset: bodyshape_estimate::MaskOffset,
    /// With --refine: write each refined view under IoU 0.98 against the true
    /// silhouette to DIR/SAMPLE_VIEW.png (white both, red truth, cyan fit, grey noise).
    #[arg(help_heading = "Validation (research) options", long, requires = "refine", value_name = "DIR")]
    pub dump_views: Option<PathBuf>,
    /// With --refine: refine only these held-out samples (comma-separated indices, as
    /// `worst_views` and `not_improved` name them), to look at a few cases again; the
    /// regression rows still cover all `--n`.
    #[arg(
        help_heading = "Validation (research) options",
        long,
        requires = "refine",
        value_delimiter = ',',
        value_name = "SAMPLES"
    )]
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
    let options = TrainOptions {
        n: args.n,
        seed: args.seed,
        settings,
        clean: args.clean,
        camera_jitter: (!args.fixed_cameras).then(|| parse_camera_jitter(&args.camera_jitter_range)).transpose()?,
        family: training_family(&args)?,
        fourier: args.fourier,
        principal: args.principal,
        components: args.components,
    };
    let started = std::time::Instant::now();
    let (set, height_model) = bodyshape_estimate::train::train(&model, &options)?;
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    write_atomic(&args.out, &bodyshape_geometry::binio::gzip(&write_set(&set, height_model.as_ref())))
        .with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!("[{:.1}s] wrote {}", started.elapsed().as_secs_f64(), args.out.display());
    Ok(())
}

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
    if args.input != "photo" && args.backgrounds.is_some() {
        bail!("--backgrounds are the backdrops of rendered photos, so it needs --input photo");
    }
    let shape = if args.shape == "phenotype" { ShapeSource::Phenotype } else { ShapeSource::Pca };
    let refine = args.refine.then(|| RefineEval {
        perturbed: args.refine_perturbed,
        from_truth: args.refine_from_truth,
        photo_terms: !args.no_photo_terms,
        prior_weight: args.prior_weight,
        wrist_sigma_deg: args.wrist_sigma_deg,
        elbow_sigma_deg: args.elbow_sigma_deg,
        pyramid_levels: args.pyramid_levels,
        facing_phase: !args.no_facing_phase,
        restart: !args.no_restart,
        mask_offset: args.mask_offset,
        dump_views: args.dump_views.clone(),
        cases: args.cases.clone(),
    });
    let family = SampleFamily {
        shape,
        arm_abduction_deg: crate::synth_cmd::parse_arm_abduction(&args.arm_abduction)?,
        leg_abduction_deg: crate::synth_cmd::parse_leg_abduction(&args.leg_abduction)
            .and_then(|legs| crate::synth_cmd::check_one_leg_out(args.one_leg_out, legs).map(|()| legs))?,
        one_leg_out: args.one_leg_out,
        wrist_turn_deg: args.wrist_turn,
    };
    let pictures = if args.input == "photo" {
        Pictures::Photos(PhotoSettings {
            random_lighting: args.random_lighting,
            jpeg_quality: args.jpeg_quality,
            backdrops: args
                .backgrounds
                .as_deref()
                .map(|d| bodyshape_estimate::backdrops::Backdrops::load(d).map(std::sync::Arc::new))
                .transpose()?,
        })
    } else {
        Pictures::Masks
    };
    let mut options = EvalOptions {
        n: args.n,
        seed: args.seed,
        views: args
            .views
            .as_deref()
            .map(|v| parse_views(v).map(|r| r.views.into_iter().map(|x| x.0).collect()))
            .transpose()?,
        rig: Rig::default_rig(),
        camera_jitter: args.camera_jitter.then(|| parse_camera_jitter(&args.camera_jitter_range)).transpose()?,
        family,
        pictures,
        mask_noise: eval_mask_noise(&args),
        refine,
    };
    options.check()?;
    if let Some(dir) = &args.dump_views {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("--dump-views {}: cannot create the folder", dir.display()))?;
    }
    let set = load_set(args.model.as_deref())?;
    let model = bodyshape_estimate::models::load_scape(
        args.scape.as_deref(),
        bodyshape_estimate::models::load_body_model(body_model)?,
    )?;
    if let Some(path) = &args.cameras {
        let text = crate::files::read_json_text(path)?;
        let rig = Rig::from_json_str(&text).with_context(|| format!("{}", path.display()))?;
        let (rig, mirrored) = bodyshape_estimate::eval::eval_rig(rig, &path.display().to_string(), &set.entries)?;
        if mirrored {
            eprintln!(
                "{}: its side camera stands on the body's right (−x), where the regressors were trained with the left side in view: regressed from the mirror image (cameras mirrored, masks flipped, the answers mirrored back) and refined as photographed, as `estimate` does",
                path.display()
            );
        }
        options.rig = rig;
    }
    let doc = bodyshape_estimate::eval::evaluate(&model, set, &options)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        let rows = doc["rows"].as_array().cloned().unwrap_or_default();
        print!("{}", bodyshape_estimate::eval::text_table(&rows));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn train_takes_a_wrist_turn_up_to_45_degrees_and_defaults_to_the_committed_15() {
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
        assert_eq!(family(&[]).wrist_turn_deg, 15.0, "the committed regressor's hands");
        assert_eq!(family(&["--wrist-turn", "20"]).wrist_turn_deg, 20.0);
    }
}
