//! `bodyshape reshape`: fit the body to one calibrated photo (its mask), change its
//! height, mass or waist through the semantic map, and warp the photo so the person
//! follows the changed body (crates/reshape). `bodyshape reshape-eval`: the same on
//! synthetic photos, against direct renders of the changed true body.

use crate::estimate_cmd::ModelFiles;
use anyhow::{Context, Result, bail};
use bodyshape_estimate::{CameraTilt, Picture};
use bodyshape_geometry::atomic::write_atomic;
use bodyshape_measure::DEFAULT_DENSITY_KG_PER_L;
use bodyshape_reshape::eval::{CaseResult, EvalPhotos, eval_changes, evaluate_photo};
use bodyshape_reshape::{Change, PhotoReshape, ReshapeOptions, reshape_photo};
use bodyshape_synth::Rig;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct ReshapeArgs {
    /// The photo (PNG, RGB or grey).
    #[arg(long)]
    pub photo: PathBuf,
    /// The person's mask in the photo (PNG, > 127 is body); default: the person is
    /// segmented automatically (plain or moderately cluttered backgrounds).
    #[arg(long)]
    pub mask: Option<PathBuf>,
    /// Camera file (CONVENTIONS.md) with the photo's view; default: the camera is
    /// estimated from --focal-px (or the photo's EXIF focal length) and --height-m,
    /// as `estimate` does, else the default rig's (said in the warnings).
    #[arg(long)]
    pub cameras: Option<PathBuf>,
    /// Focal length (px) of an uncalibrated phone photo (instead of --cameras): the
    /// camera then has the principal point at the image centre, the tilt of
    /// --camera-tilt, and is placed from the silhouette and --height-m (required).
    #[arg(long)]
    pub focal_px: Option<f64>,
    /// How far an uncalibrated camera (--focal-px or EXIF) looks down (°; negative:
    /// up), or `auto`: searched by rough fits, as `estimate --camera-tilt`. One photo
    /// tells its tilt less well than two: give 0 for a phone held level (a tripod).
    #[arg(long, default_value = "auto", value_parser = bodyshape_estimate::CameraTilt::parse)]
    pub camera_tilt: bodyshape_estimate::CameraTilt,
    /// The view the photo was taken from: a view of the camera file, or, for an
    /// estimated camera, front or side.
    #[arg(long, default_value = "front")]
    pub view: String,
    /// The person's height (m), if known: a regressor input, and needed to place an
    /// estimated camera.
    #[arg(long)]
    pub height_m: Option<f64>,
    /// Mass change (kg).
    #[arg(long, allow_hyphen_values = true)]
    pub delta_mass_kg: Option<f64>,
    /// Height change (m).
    #[arg(long, allow_hyphen_values = true)]
    pub delta_height_m: Option<f64>,
    /// Waist girth change (m).
    #[arg(long, allow_hyphen_values = true)]
    pub delta_waist_m: Option<f64>,
    /// Density (kg per litre) for mass = volume × density.
    #[arg(long, default_value_t = DEFAULT_DENSITY_KG_PER_L)]
    pub density: f64,
    /// The reshaped photo (PNG).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the photo and the reshaped photo side by side (PNG).
    #[arg(long)]
    pub side_by_side: Option<PathBuf>,
    /// Regression only, no refinement of the fit.
    #[arg(long)]
    pub no_refine: bool,
    /// How far the --mask's outline lies outside the person's, as `estimate
    /// --mask-offset` treats it (auto: a segmented photo's mask is taken as exact).
    #[arg(long, default_value = "auto", value_parser = bodyshape_estimate::MaskOffset::parse, conflicts_with = "no_refine")]
    pub mask_offset: bodyshape_estimate::MaskOffset,
    /// The most pixels the person may span in the picture the fit works on, as
    /// `estimate --max-body-px` (0: full resolution); the warp is at full resolution.
    #[arg(long, default_value_t = bodyshape_estimate::fitting::MAX_BODY_SPAN_PX)]
    pub max_body_px: u32,
    #[command(flatten)]
    pub models: ModelFiles,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// PNG bytes of an RGB image.
fn png_bytes(data: &[u8], w: u32, h: u32) -> Result<Vec<u8>> {
    bodyshape_estimate::pictures::png(data, w, h, image::ExtendedColorType::Rgb8)
}

fn check_png_path(path: &Path, flag: &str) -> Result<()> {
    if path.extension().and_then(|e| e.to_str()).map(|e| e.eq_ignore_ascii_case("png")) != Some(true) {
        bail!("{flag} {}: must end in .png", path.display());
    }
    if path.is_dir() {
        bail!("{flag} {}: is a folder", path.display());
    }
    Ok(())
}

pub fn run(args: ReshapeArgs, body_model: Option<&Path>) -> Result<()> {
    let started = std::time::Instant::now();
    bodyshape_estimate::estimator::check_density_and_height(args.density, args.height_m)?;
    let change = Change { mass_kg: args.delta_mass_kg, height_m: args.delta_height_m, waist_m: args.delta_waist_m };
    if change == Change::default() {
        bail!("nothing to change: give --delta-mass-kg, --delta-height-m and/or --delta-waist-m");
    }
    check_png_path(&args.out, "--out")?;
    if let Some(p) = &args.side_by_side {
        check_png_path(p, "--side-by-side")?;
    }
    if let (Some(p), CameraTilt::Down(t)) = (&args.cameras, args.camera_tilt) {
        bail!(
            "--camera-tilt {:.1}: the tilt is for estimated cameras; the camera file {} gives its cameras' own rotation",
            t.to_degrees(),
            p.display()
        );
    }
    let photo_picture = Picture::read(&args.photo)?;
    let mask_picture = args.mask.as_deref().map(Picture::read).transpose()?;
    let options = ReshapeOptions {
        cameras: crate::estimate_cmd::camera_source(args.cameras.as_deref(), args.focal_px)?,
        camera_tilt: args.camera_tilt,
        height_m: args.height_m,
        density_kg_per_l: args.density,
        refine: !args.no_refine,
        mask_offset: args.mask_offset,
        max_body_px: args.max_body_px,
    };
    let models = args.models.load(body_model)?;
    let done = reshape_photo(&models, &args.view, &photo_picture, mask_picture.as_ref(), change, &options)?;
    for note in &done.notes {
        eprintln!("note: {note}");
    }
    let (w, h) = (done.camera.width, done.camera.height);
    let out_png = png_bytes(&done.reshaped.photo, w, h)?;
    let pair_png = match &args.side_by_side {
        Some(_) => Some(png_bytes(&done.side_by_side(), 2 * w, h)?),
        None => None,
    };
    write_atomic(&args.out, &out_png).with_context(|| format!("cannot write {}", args.out.display()))?;
    if let (Some(p), Some(bytes)) = (&args.side_by_side, pair_png) {
        write_atomic(p, &bytes).with_context(|| format!("cannot write {}", p.display()))?;
    }
    let mut summary = serde_json::json!({ "out": args.out.display().to_string() });
    let total_s = started.elapsed().as_secs_f64();
    if let (Some(doc), serde_json::Value::Object(more)) = (summary.as_object_mut(), done.summary_json(total_s)) {
        doc.extend(more);
    }
    let PhotoReshape { camera, fitted, reshaped: r, warnings, .. } = done;
    let iou = fitted.iou.first().map_or(f64::NAN, |v| v.1);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        let (b, a) = (r.edit.before, r.edit.after);
        println!(
            "{}: height {:.3} → {:.3} m, mass {:.1} → {:.1} kg, waist {:.3} → {:.3} m; fit IoU {iou:.3}; warp min det(J) {:.2}",
            args.out.display(),
            b.height_m,
            a.height_m,
            b.mass_kg,
            a.mass_kg,
            b.waist_m,
            a.waist_m,
            r.field.min_jacobian
        );
    }
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    if iou < 0.95 {
        let camera_note =
            camera.faces_person().err().map_or(String::new(), |e| format!("; the camera may be wrong: {e}"));
        eprintln!(
            "warning: the fitted silhouette matches the mask poorly (IoU {iou:.3}); the reshape follows that fit{camera_note}"
        );
    }
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct ReshapeEvalArgs {
    /// Number of synthetic photos.
    #[arg(long, default_value_t = 10)]
    pub n: u64,
    /// Held-out seed of the photos (bodies, poses, backgrounds).
    #[arg(long, default_value_t = 777)]
    pub seed: u64,
    /// Regression only, no refinement of the fit.
    #[arg(long)]
    pub no_refine: bool,
    /// Give the fit masks with ±1 px outline noise and small holes (the warp still
    /// moves the photo; the warped mask is compared with the clean direct render).
    #[arg(long)]
    pub mask_noise: bool,
    /// Jitter camera distance, height and tilt per photo.
    #[arg(long)]
    pub camera_jitter: bool,
    /// Grow (+) or shrink (−) the fit's masks by this many whole pixels, as a
    /// segmenter that over- or under-segments does (before any --mask-noise); the
    /// rows then also read the photo's true person warped (`iou_person`).
    #[arg(long, default_value_t = 0, allow_hyphen_values = true, value_parser = clap::value_parser!(i32).range(-3..=3))]
    pub mask_bias: i32,
    /// How the masks' outline offset is treated, as `reshape --mask-offset` does.
    #[arg(long, default_value = "auto", value_parser = bodyshape_estimate::MaskOffset::parse, conflicts_with = "no_refine")]
    pub mask_offset: bodyshape_estimate::MaskOffset,
    /// Camera file whose front view photographs the bodies (default: the default rig).
    #[arg(long)]
    pub cameras: Option<PathBuf>,
    /// Fit and warp through a camera estimated as `reshape` estimates one without a
    /// camera file: from the true focal length and the true body's height, its tilt
    /// searched (implies --known-height). The photos are still made by the true camera.
    #[arg(long)]
    pub estimated_camera: bool,
    /// Give the fit the true body's height (as `reshape --height-m`).
    #[arg(long)]
    pub known_height: bool,
    #[command(flatten)]
    pub models: ModelFiles,
    #[arg(long)]
    pub json: bool,
}

pub fn run_eval(args: ReshapeEvalArgs, body_model: Option<&Path>) -> Result<()> {
    if args.n == 0 || args.n > 10_000 {
        bail!("--n must be in 1–10000, got {}", args.n);
    }
    let bodyshape_estimate::Models { scape: model, regressors: set } = args.models.load(body_model)?;
    let rig = match &args.cameras {
        None => Rig::default_rig(),
        Some(p) => {
            let rig =
                Rig::from_json_str(&crate::files::read_json_text(p)?).with_context(|| format!("{}", p.display()))?;
            if !rig.views.iter().any(|v| v.0 == "front") {
                bail!("{}: no view named 'front', which reshape-eval photographs the bodies with", p.display());
            }
            rig
        }
    };
    let progress = indicatif::ProgressBar::new(args.n);
    let (mut cases, mut skipped) = (Vec::new(), Vec::new());
    for i in 0..args.n {
        let how = EvalPhotos {
            refine: !args.no_refine,
            mask_noise: args.mask_noise,
            camera_jitter: args.camera_jitter,
            mask_bias: args.mask_bias,
            mask_offset: args.mask_offset,
            estimated_camera: args.estimated_camera,
            known_height: args.known_height,
        };
        cases.extend(evaluate_photo(&model, &set, &rig, args.seed, i, how, &mut skipped)?);
        progress.inc(1);
    }
    progress.finish_and_clear();
    let mut rows = Vec::new();
    for (label, _) in eval_changes() {
        let c: Vec<&CaseResult> = cases.iter().filter(|c| c.change == label).collect();
        let mean = |f: &dyn Fn(&CaseResult) -> f64| c.iter().map(|x| f(x)).sum::<f64>() / c.len().max(1) as f64;
        let min = |f: &dyn Fn(&CaseResult) -> f64| c.iter().map(|x| f(x)).fold(f64::INFINITY, f64::min);
        let max = |f: &dyn Fn(&CaseResult) -> f64| c.iter().map(|x| f(x)).fold(f64::NEG_INFINITY, f64::max);
        rows.push(serde_json::json!({
            "change": label,
            "n": c.len(),
            "iou_mean": mean(&|x| x.iou),
            "iou_min": min(&|x| x.iou),
            "iou_unwarped_mean": mean(&|x| x.iou_unwarped),
            "iou_person_mean": mean(&|x| x.iou_person),
            "iou_person_min": min(&|x| x.iou_person),
            "mass_before_error_kg_mean": mean(&|x| x.mass_before_error_kg),
            "mass_before_abs_error_kg_mean": mean(&|x| x.mass_before_error_kg.abs()),
            "camera_error_m_mean": mean(&|x| x.camera_error_m),
            "background_grey_change_mean": mean(&|x| x.background_grey_change),
            "background_grey_change_max": max(&|x| x.background_grey_change),
            "min_jacobian_det": min(&|x| x.min_jacobian_det),
            "fit_iou_mean": mean(&|x| x.fit_iou),
            "warp_s_mean": mean(&|x| x.warp_s),
        }));
    }
    let report = serde_json::json!({ "seed": args.seed, "n": args.n, "refined": !args.no_refine,
        "mask_noise": args.mask_noise, "camera_jitter": args.camera_jitter, "mask_bias_px": args.mask_bias,
        "mask_offset": format!("{:?}", args.mask_offset).to_lowercase(), "changes": rows,
        "cameras": args.cameras.as_ref().map(|p| p.display().to_string()),
        "estimated_camera": args.estimated_camera, "known_height": args.known_height || args.estimated_camera,
        "skipped_out_of_range": skipped,
        "cases": cases.iter().map(CaseResult::to_json).collect::<Vec<_>>() });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "{:<8} {:>9} {:>8} {:>10} {:>10} {:>10} {:>9}",
            "change", "IoU mean", "IoU min", "person", "unwarped", "bg grey", "min detJ"
        );
        for r in &rows {
            println!(
                "{:<8} {:>9.4} {:>8.4} {:>10.4} {:>10.4} {:>10.3} {:>9.3}",
                r["change"].as_str().unwrap_or(""),
                r["iou_mean"].as_f64().unwrap_or(f64::NAN),
                r["iou_min"].as_f64().unwrap_or(f64::NAN),
                r["iou_person_mean"].as_f64().unwrap_or(f64::NAN),
                r["iou_unwarped_mean"].as_f64().unwrap_or(f64::NAN),
                r["background_grey_change_mean"].as_f64().unwrap_or(f64::NAN),
                r["min_jacobian_det"].as_f64().unwrap_or(f64::NAN),
            );
        }
        if !skipped.is_empty() {
            println!("skipped (refused: the change leaves the learned range): {}", skipped.join(", "));
        }
    }
    Ok(())
}
