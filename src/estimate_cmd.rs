//! `bodyshape estimate`: the pictures and camera file read, one call of
//! [`bodyshape_estimate::Estimator::estimate`], the folder written atomically.

use crate::files::{check_out, write_folder};
use anyhow::{Context, Result, bail};
use bodyshape_estimate::fitting::MAX_BODY_SPAN_PX;
use bodyshape_estimate::{
    CameraSource, CameraTilt, EstimateOptions, Estimator, MaskOffset, Models, Picture, ViewInput,
};
use bodyshape_measure::DEFAULT_DENSITY_KG_PER_L;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct EstimateArgs {
    /// Mask of the front view (PNG; > 127 is body), or its photo with --front-bg.
    /// Needed unless --view names the views.
    #[arg(long)]
    pub front: Option<PathBuf>,
    /// Mask of the side view (camera at +x sees the body's left side, at −x its right; either works), or its photo with
    /// --side-bg.
    #[arg(long)]
    pub side: Option<PathBuf>,
    /// Background plate of the front view (the same camera with nobody in front of
    /// it): --front is then a photo and the mask comes from background subtraction.
    #[arg(long)]
    pub front_bg: Option<PathBuf>,
    /// Background plate of the side view (as --front-bg).
    #[arg(long)]
    pub side_bg: Option<PathBuf>,
    /// In photos without a plate: fit person N, numbered left to right from 1 (default: the tallest whole one).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(usize))]
    pub person: Option<usize>,
    /// Another view of the camera file, NAME=PATH (its mask or photo; repeatable, needs
    /// --cameras): a back or three-quarter view joins the refinement only.
    #[arg(long = "view", value_name = "NAME=PATH")]
    pub views: Vec<String>,
    /// Background plate of a --view photo, NAME=PLATE (as --front-bg).
    #[arg(long = "view-bg", value_name = "NAME=PLATE")]
    pub view_bgs: Vec<String>,
    /// Camera file (CONVENTIONS.md) naming the views "front" and "side" (and those of
    /// --view); default: the default rig (said in the result's warnings).
    #[arg(long)]
    pub cameras: Option<PathBuf>,
    /// Focal length (px) of uncalibrated phone pictures (instead of --cameras): the
    /// cameras then have the principal point at the image centre, the tilt of
    /// --camera-tilt, and are placed from the silhouette and --height-m (required).
    #[arg(long)]
    pub focal_px: Option<f64>,
    /// How far uncalibrated cameras look down (°; negative: up), or `auto`: searched,
    /// one tilt for every view and then each view's own (a phone at chest height: 5–10°).
    #[arg(long, default_value = "auto", value_parser = CameraTilt::parse)]
    pub camera_tilt: CameraTilt,
    /// The person's height (m), if known: a regressor input, and β is conditioned on it.
    #[arg(long)]
    pub height_m: Option<f64>,
    /// Density (kg per litre) for mass = volume × density.
    #[arg(long, default_value_t = DEFAULT_DENSITY_KG_PER_L)]
    pub density: f64,
    /// Output folder (created; replaced when it holds a previous estimate).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing output folder that is not from a previous estimate.
    #[arg(long)]
    pub overwrite: bool,
    /// Regression only, no refinement.
    #[arg(long)]
    pub no_refine: bool,
    /// Refine photos by their Canny edges and shading too (off by default: measured on
    /// synthetic photos only; one albedo under one light, which clothes and rooms break).
    #[arg(long, conflicts_with = "no_refine")]
    pub photo_terms: bool,
    /// Write the result even when the fitted body matches a mask with IoU under 0.8
    /// (refused by default: the measurements would be wrong).
    #[arg(long)]
    pub allow_poor_fit: bool,
    /// How far the masks' outlines lie outside the body's (px, one offset for every view):
    /// `auto` reads it from the exact-mask fit and takes out 0.3 px or more (mask files
    /// only), `fit` fits it throughout, `off` takes the masks as exact.
    #[arg(long, default_value = "auto", value_parser = MaskOffset::parse, conflicts_with = "no_refine")]
    pub mask_offset: MaskOffset,
    /// The most pixels the body may span in the pictures the fit works on: larger
    /// pictures are fitted at 1/k resolution (IoU still at full); 0: full resolution.
    #[arg(long, default_value_t = MAX_BODY_SPAN_PX)]
    pub max_body_px: u32,
    #[command(flatten)]
    pub models: ModelFiles,
}

/// The model files a fit reads (`estimate`, `reshape`, `reshape-eval`).
#[derive(clap::Args, Debug, Default)]
pub struct ModelFiles {
    /// Regressor file (default: the embedded one).
    #[arg(long)]
    pub regressor: Option<PathBuf>,
    /// SCAPE model file (default: the embedded one).
    #[arg(long)]
    pub scape: Option<PathBuf>,
}

impl ModelFiles {
    /// The SCAPE model (over the body model at `body_model`, or the embedded one) and
    /// the regressor set.
    pub fn load(&self, body_model: Option<&Path>) -> Result<Models> {
        Models::load(body_model, self.scape.as_deref(), self.regressor.as_deref())
    }
}

/// The pictures to fit, as (view name, picture, background plate): --front, --side and
/// each --view NAME=PATH with its --view-bg NAME=PLATE, checked.
fn view_inputs(args: &EstimateArgs) -> Result<Vec<(String, PathBuf, Option<PathBuf>)>> {
    let mut inputs = Vec::new();
    if let Some(f) = &args.front {
        inputs.push(("front".to_string(), f.clone(), args.front_bg.clone()));
    } else if args.front_bg.is_some() {
        bail!("--front-bg needs --front (the front photo)");
    }
    if let Some(s) = &args.side {
        inputs.push(("side".to_string(), s.clone(), args.side_bg.clone()));
    } else if args.side_bg.is_some() {
        bail!("--side-bg needs --side (the side photo)");
    }
    let split = |flag: &str, arg: &str| -> Result<(String, PathBuf)> {
        let Some((name, path)) = arg.split_once('=') else {
            bail!("{flag} {arg}: expected NAME=PATH (a view of the camera file, then its picture)")
        };
        let valid = !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !valid {
            bail!("{flag} {arg}: the view name '{name}' must be letters, digits, '_' or '-'");
        }
        if path.is_empty() {
            bail!("{flag} {arg}: no picture after '='");
        }
        Ok((name.to_string(), PathBuf::from(path)))
    };
    let mut plates: Vec<(String, PathBuf)> =
        args.view_bgs.iter().map(|a| split("--view-bg", a)).collect::<Result<_>>()?;
    for arg in &args.views {
        let (name, path) = split("--view", arg)?;
        if name == "front" || name == "side" {
            bail!("--view {arg}: give the {name} view with --{name}");
        }
        if inputs.iter().any(|(n, _, _)| *n == name) {
            bail!("--view {arg}: the view '{name}' is given twice");
        }
        let plate = plates.iter().position(|(n, _)| *n == name).map(|k| plates.remove(k).1);
        inputs.push((name, path, plate));
    }
    if let Some((name, _)) = plates.first() {
        bail!("--view-bg {name}=…: no --view {name}=… photo for that plate");
    }
    if inputs.is_empty() {
        bail!("no pictures: give --front (and --side), or --view NAME=PATH for views of the camera file");
    }
    if !args.views.is_empty() && args.cameras.is_none() {
        bail!("--view needs --cameras: a camera file that calibrates the views it names");
    }
    Ok(inputs)
}

/// The camera source the flags name: the camera file (read and checked), a focal
/// length, or neither.
pub fn camera_source(cameras: Option<&Path>, focal_px: Option<f64>) -> Result<CameraSource> {
    Ok(match (cameras, focal_px) {
        (Some(_), Some(_)) => bail!("give --cameras or --focal-px, not both"),
        (Some(p), None) => {
            let text = crate::files::read_json_text(p)?;
            let rig = bodyshape_synth::Rig::from_json_str(&text).with_context(|| format!("{}", p.display()))?;
            CameraSource::Calibrated { rig, name: p.display().to_string() }
        }
        (None, Some(f)) => CameraSource::FocalPx(f),
        (None, None) => CameraSource::Unknown,
    })
}

/// The estimate's options from the flags.
fn options(args: &EstimateArgs) -> Result<EstimateOptions> {
    if args.cameras.is_some() && args.focal_px.is_some() {
        bail!("give --cameras or --focal-px, not both");
    }
    if let (Some(p), CameraTilt::Down(t)) = (&args.cameras, args.camera_tilt) {
        bail!(
            "--camera-tilt {:.1}: the tilt is for estimated cameras; the camera file {} gives its cameras' own rotation",
            t.to_degrees(),
            p.display()
        );
    }
    Ok(EstimateOptions {
        cameras: camera_source(args.cameras.as_deref(), args.focal_px)?,
        camera_tilt: args.camera_tilt,
        height_m: args.height_m,
        density_kg_per_l: args.density,
        refine: !args.no_refine,
        photo_terms: args.photo_terms,
        allow_poor_fit: args.allow_poor_fit,
        mask_offset: args.mask_offset,
        max_body_px: args.max_body_px,
    })
}

pub fn run(args: EstimateArgs, body_model: Option<&Path>) -> Result<()> {
    bodyshape_estimate::estimator::check_density_and_height(args.density, args.height_m)?;
    check_out(&args.out, args.overwrite)?;
    let named = view_inputs(&args)?;
    let options = options(&args)?;
    options.check_views(named.iter().map(|(view, _, _)| view.as_str()))?;
    let mut inputs = Vec::new();
    for (view, picture, plate) in &named {
        let plate = plate.as_deref().map(Picture::read).transpose()?;
        inputs.push(ViewInput { view: view.clone(), picture: Picture::read(picture)?, plate, person: args.person });
    }
    let estimator = Estimator::new(args.models.load(body_model)?);
    let estimate = estimator.estimate(&inputs, &options)?;
    write_folder(&args.out, &estimate.files()?)?;
    println!("{}: {}", args.out.display(), estimate.summary());
    if estimate.fit.working_scale > 1 {
        eprintln!(
            "note: fitted at 1/{} of the pictures' resolution (the body spans over --max-body-px {}; 0 fits at full resolution)",
            estimate.fit.working_scale, args.max_body_px
        );
    }
    for w in &estimate.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}
