//! `bodyshape estimate`: masks seen by calibrated cameras → regression → refinement →
//! a body, its measurements and mass, written into one folder atomically.
//!
//! Inputs are masks (CONVENTIONS.md: 8-bit grey or RGB, > 127 is body) or photos:
//! with a background plate the mask comes from background subtraction, without one
//! the person is segmented automatically (`features::segment`); the mask used is
//! saved beside the result.

use crate::learn_cmd::{Setting, best_regressor, load_set};
use anyhow::{Context, Result, bail};
use bodyshape_body::Pose;
use bodyshape_fit::{Images, RefineOptions, View, refine_best};
use bodyshape_measure::{DEFAULT_DENSITY_KG_PER_L, measure_body};
use bodyshape_synth::sample::{self, SampleParams};
use bodyshape_synth::{Camera, Rig};
use nalgebra::Vector3;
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
    /// Another view of the camera file, NAME=PATH: its mask, or its photo with
    /// --view-bg NAME=PLATE; repeatable, needs --cameras. A view the regressors were not
    /// trained on (a back or three-quarter camera) joins the refinement only; one that
    /// stands where the front or side camera stood in training (within 5° round the
    /// body) is regressed as that view.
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
    /// How far uncalibrated cameras (--focal-px or EXIF) look down (°; negative: up),
    /// the same for every view, or `auto`: searched, one tilt for every view and then
    /// each view's own, those whose fit agrees best with the pictures. A phone held at
    /// chest height and aimed at the middle of the body looks down 5–10°, which a
    /// level camera reads as a body with a larger trunk and smaller legs.
    #[arg(long, default_value = "auto", value_parser = parse_camera_tilt)]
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
    /// Refine photos with the edge (Canny) and shading terms too, not through their
    /// masks alone. Off by default: the shading term assumes one skin albedo under
    /// one directional light, which clothes and real lighting break; it is measured
    /// on synthetic photos only (README).
    #[arg(long, conflicts_with = "no_refine")]
    pub photo_terms: bool,
    /// Write the result even when the fitted body matches a mask with IoU under 0.8
    /// (refused by default: the measurements would be wrong).
    #[arg(long)]
    pub allow_poor_fit: bool,
    /// How far the masks' outlines lie outside the body's (one offset in pixels for
    /// every view), as from a renderer that fills every pixel a triangle touches
    /// (OpenCV's fillPoly) or a segmenter that over- or under-segments evenly: `auto`
    /// fits the masks as exact, then the offset from that answer, and takes it out of
    /// the measurements where it reads 0.3 px or more (mask files only: masks segmented
    /// here from photos are taken as exact); `fit` fits it with the body throughout;
    /// `off` takes the masks as exact. Written as `fit.mask_offset_px`.
    #[arg(long, value_enum, default_value_t = MaskOffset::Auto, conflicts_with = "no_refine")]
    pub mask_offset: MaskOffset,
    /// The most pixels the body may span (its silhouette's longer side, in the view
    /// where it is largest) in the pictures the fit works on: larger pictures are
    /// fitted at 1/k of their resolution, k the smallest whole number that brings the
    /// body within (masks by majority over k × k blocks, cameras scaled alike); the
    /// IoU and the outline offset are still given at the pictures' own resolution.
    /// 0 fits at full resolution (a 12-megapixel phone picture: ~20 s instead of ~4).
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
    pub fn load(
        &self,
        body_model: Option<&Path>,
    ) -> Result<(bodyshape_scape::ScapeModel, crate::learn_cmd::RegressorSet)> {
        let model = crate::model_cmd::load_scape(self.scape.as_deref(), crate::cli::load_model(body_model)?)?;
        Ok((model, load_set(self.regressor.as_deref())?))
    }
}

/// A body fitted to calibrated masks: regression, then (optionally) refinement.
#[derive(Debug)]
pub struct Fitted {
    pub beta: Vec<f64>,
    /// The fitted pose without the turn.
    pub pose: Pose,
    /// Turn about the vertical (rad) of the refined placement (0 without refinement).
    pub turn: f64,
    /// The fitted body in the world frame.
    pub mesh: bodyshape_geometry::Mesh,
    /// Silhouette IoU per view.
    pub iou: Vec<(String, f64)>,
    /// β's Laplace covariance `[K × K]` (empty without refinement).
    pub beta_covariance: Vec<f64>,
    /// Regressor method and setting label.
    pub regressor: String,
    pub setting: String,
    pub regress_s: f64,
    pub refine_s: f64,
    /// The outline offset taken out of the masks (px, 0 when none was) and, where it
    /// was checked for ([`RefineOptions::outline_offset_keep_from_px`]), the offset
    /// the check found; None when the masks were taken as exact.
    pub outline_offset_px: Option<(f64, Option<f64>)>,
    /// The factor the views were fitted at 1/k of their resolution by
    /// ([`working_scale`]; 1: full resolution).
    pub working_scale: u32,
    /// True when the views were regressed as their mirror image (a side camera at −x;
    /// [`crate::learn_cmd::seen_mirrored`]).
    pub mirrored: bool,
    /// What the user should know about the start (cameras far from the training rig).
    pub warnings: Vec<String>,
    /// The refinement's energy at the answer, less the terms centred on its start
    /// ([`bodyshape_fit::refine::Terms::start_free`]; at the working resolution; NaN
    /// without refinement): what fits of the same pictures through other cameras are
    /// compared by.
    pub energy: f64,
}

/// The best regressor of `set` for these views (and a known height, if given; else
/// the same views without it), and its setting.
fn pick_regressor<'a>(
    set: &'a crate::learn_cmd::RegressorSet,
    views: &[View],
    height_m: Option<f64>,
) -> Result<(&'a bodyshape_learn::Regressor, Setting)> {
    let names: Vec<String> = views.iter().map(|v| v.name.clone()).collect();
    let wanted = Setting { views: names.clone(), blocks: vec![0, 1], known_height: height_m.is_some() };
    let pick = |s: &Setting| best_regressor(&set.entries, s);
    let without_height = Setting { known_height: false, ..wanted.clone() };
    let reg = pick(&wanted).or_else(|| pick(&without_height)).with_context(|| {
        let mut trained: Vec<String> = Vec::new();
        for (s, _) in &set.entries {
            let views = s.views.join("+");
            if !trained.contains(&views) {
                trained.push(views);
            }
        }
        let hint = if names.iter().any(|n| n == "front") {
            ""
        } else {
            "; a front view is needed (estimate --front; reshape --view front)"
        };
        format!(
            "the regressor file has no regressor for the {} view{} (it reads {}){hint}",
            names.join("+"),
            if names.len() > 1 { "s" } else { "" },
            trained.join(", ")
        )
    })?;
    let setting = set.entries.iter().find(|(_, r)| std::ptr::eq(r, reg)).map(|(s, _)| s.clone()).unwrap_or(wanted);
    Ok((reg, setting))
}

/// Largest angle (about the vertical) between the direction from the body to a view's
/// camera and a trained view's direction for [`regression_views`] to read the view as
/// that one. The regressors learned cameras at those directions (jittered in distance,
/// height and tilt, not round the body); on 12 clean bodies a side camera 2° round
/// regressed as the side view gave 1.84 mm posed vertex error (2.32 left to the
/// refinement), 5° round 2.49 (2.47), 10° round 2.26 mm (1.82), 20° round 2.74
/// (1.80); 45° round, left to the refinement, 1.98 (docs/commands.md, "More views").
const READABLE_VIEW_DEG: f64 = 5.0;

/// Beyond [`READABLE_VIEW_DEG`], the angle within which a front view is still read
/// rather than none (with the side view in the same range): the regressors then read
/// views they were not trained on, and say so (more than 30° round is warned of).
const LOOSE_READABLE_VIEW_DEG: f64 = 30.0;

/// The regressors' names of the views they were trained on, in their settings' order.
const TRAINED_VIEWS: [&str; 2] = ["front", "side"];

/// Horizontal unit direction (world) from the body toward the camera of `view`: from
/// the ground point below its silhouette ([`bodyshape_features::rectify::ground_point`]),
/// else against the camera's optical axis. None for a camera looking straight down.
fn toward_camera(view: &View) -> Option<Vector3<f64>> {
    let (w, h) = (view.camera.width, view.camera.height);
    let ground = bodyshape_features::contour::outer_contour(&view.mask, w, h)
        .ok()
        .and_then(|c| bodyshape_features::rectify::ground_point(&c, &view.camera).ok());
    if let Some(g) = ground {
        return Some(g.toward_camera);
    }
    let axis = view.camera.rotation.row(2).transpose();
    Vector3::new(-axis.x, 0.0, -axis.z).try_normalize(1e-9)
}

/// Angle (°, about the vertical) between `view`'s camera as seen from the body and the
/// trained view `name`'s direction, the side either way
/// ([`crate::learn_cmd::seen_mirrored`]).
fn angle_from_trained(view: &View, name: &str) -> f64 {
    let (Some(d), Some(t)) = (toward_camera(view), crate::learn_cmd::trained_direction(name)) else {
        return 180.0;
    };
    d.dot(&t).max(d.dot(&Vector3::new(-t.x, t.y, t.z))).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Fitted silhouette IoU under which `estimate` refuses to write a result: the fit has
/// failed. Held-out fits score 0.95 and more on noisy masks (0.92 on photos); bodies in
/// poses far from a measurement pose (`synth --wide-poses`: kneeling, lunging) score
/// 0.00–0.78, with heights up to 0.9 m off (12 bodies, session 16).
const FAILED_FIT_IOU: f64 = 0.8;

/// The tilt of uncalibrated cameras (`--camera-tilt`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CameraTilt {
    /// Searched ([`searched_tilt`]).
    Auto,
    /// Given: looking down by this much (rad).
    Down(f64),
}

/// How the estimated cameras' tilt was chosen, in words.
fn tilt_said(tilt: CameraTilt) -> String {
    match tilt {
        CameraTilt::Auto => "their tilt searched".to_string(),
        CameraTilt::Down(0.0) => "level".to_string(),
        CameraTilt::Down(t) => format!("tilted {:.1}° down (--camera-tilt)", t.to_degrees()),
    }
}

/// `--camera-tilt`: `auto` or degrees down (within ±45).
pub fn parse_camera_tilt(text: &str) -> Result<CameraTilt, String> {
    if text.eq_ignore_ascii_case("auto") {
        return Ok(CameraTilt::Auto);
    }
    match text.parse::<f64>() {
        Ok(deg) if deg.is_finite() && deg.abs() <= 45.0 => Ok(CameraTilt::Down(deg.to_radians())),
        _ => Err(format!("'{text}': give `auto` or the tilt down in degrees, within ±45 (negative: looking up)")),
    }
}

/// How the masks' outline offset is treated (`--mask-offset`;
/// [`RefineOptions::outline_offset_sigma_px`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MaskOffset {
    /// The masks are taken as exact.
    Off,
    /// The offset is fitted with the body in every phase.
    Fit,
    /// The masks are fitted as exact, then the offset from that answer, kept where it
    /// reads 0.3 px or more; masks segmented from photos
    /// here are taken as exact (the segmentation loses fingers, which reads as an offset).
    Auto,
}

impl MaskOffset {
    /// The refinement settings for this treatment, for masks segmented from photos
    /// (`from_photos`) or given as mask files. Masks segmented from photos get no
    /// restart ([`RefineOptions::restart_points_off`]): their outlines are off by more
    /// than 3 px in places (the automatic segmentation's, not the fit's), so the gate
    /// opened on 62–65 of 100 held-out photo pairs (`eval --input photo`, session 41),
    /// the restart was kept on 30 of them, better on 13–14 and worse on 16–17, at 42–45%
    /// more time per case.
    pub fn refine_options(self, from_photos: bool) -> RefineOptions {
        let (sigma, keep_from) = match self {
            Self::Off => (None, None),
            Self::Fit => (Some(MASK_OFFSET_SIGMA_PX), None),
            Self::Auto if from_photos => (None, None),
            Self::Auto => (Some(MASK_OFFSET_SIGMA_PX), Some(MASK_OFFSET_KEEP_FROM_PX)),
        };
        let defaults = RefineOptions::default();
        RefineOptions {
            outline_offset_sigma_px: sigma,
            outline_offset_keep_from_px: keep_from,
            restart_points_off: if from_photos { 0 } else { defaults.restart_points_off },
            ..defaults
        }
    }
}

/// The offset (px) from which `--mask-offset auto` takes it out, as one Gauss–Newton
/// step from the exact-mask fit reads it ([`RefineOptions::outline_offset_keep_from_px`]).
/// Validation seed 5 (40 two-view cases): noisy exact masks read −0.17 to +0.09 px,
/// masks grown by a pixel +0.46 to +0.67, shrunk −0.75 to −0.41 (the full fit then
/// finds ±0.8).
pub const MASK_OFFSET_KEEP_FROM_PX: f64 = 0.3;

/// Standard deviation (px) of the prior on the masks' outline offset.
/// The outline's thousands of points decide the offset: 0.3, 0.5 and 1 px found the
/// same offsets on validation seed 5 (40 two-view cases: 0.80–0.81 px on masks grown
/// by one pixel).
pub const MASK_OFFSET_SIGMA_PX: f64 = 1.0;

/// An outline offset taken out from which `estimate` says what it means (px): with
/// `--mask-offset fit` noisy exact masks fit within ±0.1 px (validation seed 5);
/// `auto` takes out none under [`MASK_OFFSET_KEEP_FROM_PX`].
const NOTABLE_MASK_OFFSET_PX: f64 = 0.2;

/// What an outline offset taken out of the masks ([`Fitted::outline_offset_px`])
/// means, where it is [`NOTABLE_MASK_OFFSET_PX`] or more.
pub fn mask_offset_warning(outline_offset_px: Option<(f64, Option<f64>)>) -> Option<String> {
    let d = outline_offset_px.map(|o| o.0).filter(|d| d.abs() >= NOTABLE_MASK_OFFSET_PX)?;
    Some(format!(
        "the masks' outlines lie {:.2} px {} the fitted body's (taken out of the measurements; --mask-offset off keeps them as they are): {}",
        d.abs(),
        if d > 0.0 { "outside" } else { "inside" },
        if d > 0.0 {
            "as from a renderer that marks every pixel a triangle touches (OpenCV's fillPoly) or a segmenter that over-segments"
        } else {
            "as from a segmenter that under-segments, or masks that lost thin parts such as fingers (then rerun with --mask-offset off)"
        }
    ))
}

/// The views the regressors read, each named as the trained view it stands for
/// ([`TRAINED_VIEWS`], in that order): for each trained view the view of `views` whose
/// camera the body sees nearest its direction (one so named first). Front and side
/// are both read when both lie within [`READABLE_VIEW_DEG`]; else the front alone when
/// it does; else both, or the front alone, within [`LOOSE_READABLE_VIEW_DEG`]; else
/// the views named as trained views, whatever their cameras (the regression warns).
/// The other views (a back or three-quarter camera, a side camera well round) join the
/// refinement only. Also returns a note for each view read under another name or left
/// to the refinement.
pub fn regression_views(views: &[View]) -> (Vec<View>, Vec<String>) {
    let nearest = |name: &str| -> Option<(usize, f64)> {
        views
            .iter()
            .enumerate()
            .map(|(k, v)| (k, angle_from_trained(v, name) - if v.name == name { 1e-9 } else { 0.0 }))
            .filter(|(_, a)| *a <= LOOSE_READABLE_VIEW_DEG)
            .min_by(|a, b| a.1.total_cmp(&b.1))
    };
    let (front, side) = (nearest("front"), nearest("side"));
    let within = |c: Option<(usize, f64)>, limit: f64| c.filter(|(_, a)| *a <= limit).map(|(k, _)| k);
    let chosen: Vec<(usize, &str)> = match (within(front, READABLE_VIEW_DEG), within(side, READABLE_VIEW_DEG)) {
        (Some(f), Some(s)) => vec![(f, "front"), (s, "side")],
        (Some(f), None) => vec![(f, "front")],
        _ => match (within(front, LOOSE_READABLE_VIEW_DEG), within(side, LOOSE_READABLE_VIEW_DEG)) {
            (Some(f), Some(s)) => vec![(f, "front"), (s, "side")],
            (Some(f), None) => vec![(f, "front")],
            _ => {
                let named = views.iter().filter(|v| TRAINED_VIEWS.contains(&v.name.as_str())).cloned().collect();
                return (named, Vec::new());
            }
        },
    };
    let mut notes = Vec::new();
    for (k, v) in views.iter().enumerate() {
        match chosen.iter().find(|(c, _)| *c == k) {
            Some((_, role)) if v.name != *role => notes.push(format!(
                "the {} view was regressed as the {role} view (its camera sees the body as that one does)",
                v.name
            )),
            Some(_) => {}
            None if TRAINED_VIEWS.contains(&v.name.as_str()) => notes.push(format!(
                "the {0} camera sees the body {1:.0}° round (about the vertical) from where the regressors' {0} view was trained: the {0} view joined the refinement only",
                v.name,
                angle_from_trained(v, &v.name)
            )),
            None => notes.push(format!(
                "the {} view joined the refinement only: the regressors were trained on front and side views",
                v.name
            )),
        }
    }
    let reading = chosen.iter().map(|(k, role)| View { name: role.to_string(), ..views[*k].clone() }).collect();
    (reading, notes)
}

/// [`regression_views`], or an error when the regressors can read none of `views`.
fn readable_views(views: &[View]) -> Result<(Vec<View>, Vec<String>)> {
    let (reading, notes) = regression_views(views);
    if reading.is_empty() {
        let names: Vec<&str> = views.iter().map(|v| v.name.as_str()).collect();
        bail!(
            "none of the views ({}) sees the body as the regressors were trained to (from the front, a camera toward +z, or from the side, toward +x or −x, within {LOOSE_READABLE_VIEW_DEG}° about the vertical): at least one must, the others then join the refinement",
            names.join(", ")
        );
    }
    Ok((reading, notes))
}

/// Mean silhouette IoU over the views the regressor reads ([`regression_views`]) of
/// its first start, a measure of how well it could read them.
fn start_iou(
    model: &bodyshape_scape::ScapeModel,
    set: &crate::learn_cmd::RegressorSet,
    views: &[View],
    height_m: Option<f64>,
) -> Result<f64> {
    let (views, _) = readable_views(views)?;
    let (reg, setting) = pick_regressor(set, &views, height_m)?;
    let regressed = crate::learn_cmd::regression_starts(model, reg, &setting, &views, height_m.unwrap_or(0.0))?;
    let (beta, pose) = regressed.starts.first().context("the regressor gave no start")?;
    let mesh = model.body(beta, pose).mesh;
    let sum: f64 = views
        .iter()
        .map(|v| bodyshape_fit::refine::iou(&bodyshape_synth::raster::rasterise_mask(&mesh, &v.camera), &v.mask))
        .sum();
    Ok(sum / views.len().max(1) as f64)
}

/// How much better (mean IoU of the start) the other side must read before an
/// uncalibrated side picture is taken as showing the body's right side (the wrong
/// reading's start scores 0.4–0.65 against 0.9–0.97, 16 bodies each way), and before a
/// calibrated one is reported as probably misplaced.
const OTHER_SIDE_MARGIN: f64 = 0.02;
const MISPLACED_SIDE_MARGIN: f64 = 0.15;

/// For views whose cameras were assumed or estimated, not calibrated: whether the
/// "side" picture shows the body's right side (camera at −x) rather than the left one
/// the rig assumes. Both readings are regressed ([`start_iou`]); the side camera is
/// moved to the other side ([`Camera::opposite_side`]) when that reading's start fits
/// the masks better by [`OTHER_SIDE_MARGIN`]. Returns both IoUs (as given, other side)
/// when the other side reads better. `calibrated`: only report, never move, and only
/// past [`MISPLACED_SIDE_MARGIN`].
fn choose_side_reading(
    model: &bodyshape_scape::ScapeModel,
    set: &crate::learn_cmd::RegressorSet,
    views: &mut [View],
    height_m: Option<f64>,
    calibrated: bool,
) -> Result<Option<(f64, f64)>> {
    let Some(k) = views.iter().position(|v| v.name == "side") else { return Ok(None) };
    let assumed = start_iou(model, set, views, height_m)?;
    let mut other: Vec<View> = views.to_vec();
    other[k].camera = other[k].camera.opposite_side();
    let opposite = start_iou(model, set, &other, height_m)?;
    if calibrated {
        return Ok((opposite > assumed + MISPLACED_SIDE_MARGIN).then_some((assumed, opposite)));
    }
    if opposite > assumed + OTHER_SIDE_MARGIN {
        views[k].camera = other[k].camera.clone();
        return Ok(Some((assumed, opposite)));
    }
    Ok(None)
}

/// The most pixels the body spans in the pictures a fit works on, by default
/// (`estimate --max-body-px`): [`working_scale`]. The held-out accuracy was measured
/// with the body ~480 px tall (the default rig). Six bodies in 12-megapixel pictures
/// (~2000 px tall, noise-free masks; docs/commands.md, "Large pictures") took a
/// median 20.5 s (up to 47 s) at full resolution and 3.6 s at a third (volume 0.08%
/// against 0.27% mean absolute error); 1080 × 1920 pictures stay at full resolution.
pub const MAX_BODY_SPAN_PX: u32 = 1000;

/// The body's span in a mask `[H·W]` (> 127 body): the longer side of its bounding
/// box (px; 0 for an empty mask).
fn body_span_px(mask: &[u8], width: u32) -> u32 {
    let w = width.max(1) as usize;
    let (mut lo, mut hi) = ((usize::MAX, usize::MAX), (0, 0));
    for (p, _) in mask.iter().enumerate().filter(|(_, m)| **m > 127) {
        let (x, y) = (p % w, p / w);
        lo = (lo.0.min(x), lo.1.min(y));
        hi = (hi.0.max(x), hi.1.max(y));
    }
    if lo.0 == usize::MAX { 0 } else { ((hi.0 - lo.0).max(hi.1 - lo.1) + 1) as u32 }
}

/// The factor k ≥ 1 by which `views` are fitted at 1/k of their resolution
/// ([`View::downscaled`]): the smallest with the body spanning at most
/// `max_body_px` in every view (0: 1, full resolution).
pub fn working_scale(views: &[View], max_body_px: u32) -> u32 {
    let span = views.iter().map(|v| body_span_px(&v.mask, v.camera.width)).max().unwrap_or(0);
    if max_body_px == 0 { 1 } else { span.div_ceil(max_body_px).max(1) }
}

/// Regresses β and the pose from the views' masks with the best regressor of `set`
/// for these views (and a known height, if given), then refines with `refine`'s
/// settings (None: regression only). Views where the body spans more than
/// `max_body_px` are fitted at reduced resolution ([`working_scale`]); the IoU and
/// the outline offset are given at the views' own.
pub fn fit_views(
    model: &bodyshape_scape::ScapeModel,
    set: &crate::learn_cmd::RegressorSet,
    views: &[View],
    height_m: Option<f64>,
    refine: Option<&RefineOptions>,
    max_body_px: u32,
) -> Result<Fitted> {
    let working_scale = working_scale(views, max_body_px);
    if working_scale == 1 {
        return fit_views_as_given(model, set, views, height_m, refine);
    }
    let working: Vec<View> = views.iter().map(|v| v.downscaled(working_scale)).collect();
    let fitted = fit_views_as_given(model, set, &working, height_m, refine)?;
    let k = f64::from(working_scale);
    let outline_offset_px = fitted.outline_offset_px.map(|(kept, seen)| (kept * k, seen.map(|s| s * k)));
    // As the refinement gives it: the fitted silhouette's outline moved by the offset.
    let kept_px = outline_offset_px.map_or(0.0, |o| o.0);
    let iou = views
        .iter()
        .map(|v| {
            let (w, h) = (v.camera.width, v.camera.height);
            let seen = bodyshape_synth::raster::rasterise_mask(&fitted.mesh, &v.camera);
            let seen = bodyshape_fit::refine::outline_moved(seen, w, h, kept_px);
            (v.name.clone(), bodyshape_fit::refine::iou(&seen, &v.mask))
        })
        .collect();
    Ok(Fitted { iou, outline_offset_px, working_scale, ..fitted })
}

/// [`fit_views`] at the views' own resolution.
fn fit_views_as_given(
    model: &bodyshape_scape::ScapeModel,
    set: &crate::learn_cmd::RegressorSet,
    views: &[View],
    height_m: Option<f64>,
    refine: Option<&RefineOptions>,
) -> Result<Fitted> {
    let (reading, notes) = readable_views(views)?;
    let (reg, setting) = pick_regressor(set, &reading, height_m)?;
    let t0 = std::time::Instant::now();
    let regressed = crate::learn_cmd::regression_starts(model, reg, &setting, &reading, height_m.unwrap_or(0.0))?;
    let mut warnings = notes;
    for (name, degrees) in &regressed.off_rig {
        warnings.push(format!(
            "the {name} camera looks at the body from {degrees:.0}° away (about the vertical) from where the regressor was trained to see that view; its start may be poor"
        ));
    }
    let (starts, mirrored) = (regressed.starts, regressed.mirrored);
    let (beta, pose) = starts[0].clone();
    let regress_s = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    let (regressor, setting) = (reg.method.name().to_string(), setting.label());
    let Some(options) = refine else {
        let mesh = model.body(&beta, &pose).mesh;
        let iou = views
            .iter()
            .map(|v| {
                let fitted = bodyshape_synth::raster::rasterise_mask(&mesh, &v.camera);
                (v.name.clone(), bodyshape_fit::refine::iou(&fitted, &v.mask))
            })
            .collect();
        let refine_s = t1.elapsed().as_secs_f64();
        return Ok(Fitted {
            beta,
            pose,
            turn: 0.0,
            mesh,
            iou,
            beta_covariance: Vec::new(),
            regressor,
            setting,
            regress_s,
            refine_s,
            outline_offset_px: None,
            working_scale: 1,
            mirrored,
            warnings,
            energy: f64::NAN,
        });
    };
    let images = Images::new(views.to_vec())?;
    let fit = refine_best(model, &images, &starts, options)?;
    Ok(Fitted {
        beta: fit.beta,
        pose: fit.pose,
        turn: fit.turn,
        mesh: fit.mesh,
        iou: fit.iou,
        beta_covariance: fit.beta_covariance,
        regressor,
        setting,
        regress_s,
        refine_s: t1.elapsed().as_secs_f64(),
        outline_offset_px: options.outline_offset_sigma_px.map(|_| (fit.outline_offset_px, fit.outline_offset_seen_px)),
        working_scale: 1,
        mirrored,
        warnings,
        energy: fit.terms.start_free(),
    })
}

/// Reads the mask at `path` for `camera` ([`bodyshape_features::image_input::mask_grey`])
/// and keeps its one person ([`bodyshape_features::contour::body_mask`]); errors name
/// the file. Also returns what the user should be told about how it was read.
pub fn read_mask(path: &Path, view: &str, camera: &Camera) -> Result<(Vec<u8>, Option<String>)> {
    let name = path.display();
    let img = read_image(path, view, camera)?;
    let (grey, reading) = bodyshape_features::image_input::mask_grey(&img);
    let kept = bodyshape_features::contour::kept_body(&grey, camera.width, camera.height)
        .with_context(|| format!("{name} ({view} mask)"))?;
    let note = mask_note(path, reading, &kept);
    Ok((kept.mask, note))
}

/// What the user should be told about reading the mask at `path`: how its pixels
/// were read and what was left out around the person, if anything.
fn mask_note(
    path: &Path,
    reading: bodyshape_features::image_input::MaskReading,
    kept: &bodyshape_features::contour::KeptBody,
) -> Option<String> {
    let notes: Vec<String> = reading.note().map(str::to_string).into_iter().chain(kept.note()).collect();
    (!notes.is_empty()).then(|| format!("{}: {}", path.display(), notes.join("; ")))
}

/// Where [`read_mask_or_segment`]'s mask came from.
#[derive(Clone, Debug, PartialEq)]
pub enum MaskSource {
    /// The file is a mask; with what the user should be told about reading it.
    Mask(Option<String>),
    /// The file is a photo and the person was segmented from it.
    Segmented,
}

/// How much nearer the camera the lowest point of a standing person's silhouette (the
/// toes seen from the front, the nearer foot from the side) is than the crown (m).
const NEARER_FOOT_M: f64 = 0.1;

/// The first `limit` bytes of the file at `path` (all of a smaller one).
fn read_at_most(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let mut bytes = Vec::new();
    std::fs::File::open(path)?.take(limit).read_to_end(&mut bytes)?;
    Ok(bytes)
}

/// The cameras of `inputs` (view name, picture or mask, background plate): the camera
/// file `cameras`; without one, cameras estimated ([`estimated_rig`]) from the focal
/// length `focal_px` (else the EXIF focal length of `exif_picture`) and `height_m`,
/// tilted by `tilt` (searched later where `auto`: level here); else the default rig.
/// `warnings` says which; also returns whether the cameras were estimated.
pub fn pictures_rig(
    cameras: Option<&Path>,
    focal_px: Option<f64>,
    height_m: Option<f64>,
    tilt: CameraTilt,
    exif_picture: &Path,
    inputs: &[(&str, &Path, Option<&Path>)],
    warnings: &mut Vec<String>,
) -> Result<(Rig, bool)> {
    let start_tilt = match tilt {
        CameraTilt::Down(t) => t,
        CameraTilt::Auto => 0.0,
    };
    Ok(match (cameras, focal_px) {
        (Some(_), Some(_)) => bail!("give --cameras or --focal-px, not both"),
        (Some(p), None) => {
            if let CameraTilt::Down(t) = tilt {
                bail!(
                    "--camera-tilt {:.1}: the tilt is for estimated cameras; the camera file {} gives its cameras' own rotation",
                    t.to_degrees(),
                    p.display()
                );
            }
            let text = crate::cli::read_json_text(p)?;
            (Rig::from_json_str(&text).with_context(|| format!("{}", p.display()))?, false)
        }
        (None, Some(f)) => {
            let Some(h) = height_m else {
                bail!(
                    "--focal-px needs --height-m: without calibrated cameras one picture cannot tell a small person near the camera from a tall one far away"
                );
            };
            if !(f.is_finite() && f > 0.0) {
                bail!("--focal-px {f}: must be a positive focal length in pixels");
            }
            warnings.push(format!(
                "cameras estimated from --focal-px {f} and --height-m {h}: the principal point at the image centre, {}, placed so the person spans their height",
                tilt_said(tilt)
            ));
            (estimated_rig(f, h, start_tilt, matches!(tilt, CameraTilt::Auto), inputs)?, true)
        }
        (None, None) => {
            let exif = std::fs::read(exif_picture)
                .ok()
                .and_then(|b| bodyshape_synth::exif::focal_tags(&b))
                .and_then(|t| image::image_dimensions(exif_picture).ok().and_then(|(w, h)| t.focal_px(w, h)));
            match (exif, height_m) {
                (Some(f), Some(h)) => {
                    warnings.push(format!(
                        "cameras estimated from the EXIF focal length of {} ({f:.0} px) and --height-m {h}: the principal point at the image centre, {}",
                        exif_picture.display(),
                        tilt_said(tilt)
                    ));
                    (estimated_rig(f, h, start_tilt, matches!(tilt, CameraTilt::Auto), inputs)?, true)
                }
                (Some(f), None) => bail!(
                    "{} has no camera file but its EXIF gives a focal length of {f:.0} px: give --height-m to fix the scale (one picture cannot tell a small person near the camera from a tall one far away), or --cameras",
                    exif_picture.display()
                ),
                (None, _) => {
                    warnings.push("no --cameras given: assumed the default rig of CONVENTIONS.md".into());
                    if let CameraTilt::Down(t) = tilt {
                        warnings.push(format!(
                            "--camera-tilt {:.1} was not used: without --focal-px, an EXIF focal length or a camera file the default rig's cameras are taken as they are",
                            t.to_degrees()
                        ));
                    }
                    (Rig::default_rig(), false)
                }
            }
        }
    })
}

/// Cameras for uncalibrated pictures of a person `height_m` tall: focal length
/// `focal_px`, principal point at the image centre, looking as the default rig's
/// view of the same name looks, tilted down by `tilt` (rad; 0: level), placed by
/// [`camera_placed_by_mask`] from each picture's silhouette. `searched`: the tilt is
/// to be searched (`--camera-tilt auto`), and a picture that cannot be placed at
/// `tilt` is placed at the first step of [`TILT_STEP`] further down that it can be.
fn estimated_rig(
    focal_px: f64,
    height_m: f64,
    tilt: f64,
    searched: bool,
    inputs: &[(&str, &Path, Option<&Path>)],
) -> Result<Rig> {
    let mut views = Vec::new();
    for (name, path, plate) in inputs {
        // As shown: a portrait phone photo stored landscape is turned by its EXIF.
        let (w, h) = read_at_most(path, bodyshape_features::image_input::MAX_FILE_BYTES as u64 + 1)
            .map_err(anyhow::Error::from)
            .and_then(|b| Ok(bodyshape_features::image_input::shown_dimensions(&b)?))
            .with_context(|| format!("{}: not a readable PNG or JPEG image", path.display()))?;
        let level = level_camera(name, w, h, focal_px)?;
        // Where the person can stand is not known before the camera is placed: a
        // photo is segmented from its border alone (the box of the default rig's
        // distance would cut off a person photographed from nearer).
        let mask = match plate {
            Some(plate) => mask_from_photo(path, plate, name, &level)?.0,
            None => read_mask_or_segment(path, name, &level, None)?.0,
        };
        let mut placed = camera_placed_by_mask(&level, &mask, height_m, tilt);
        if searched {
            // A steep picture (a phone held high and near, tilted 20° or more) cannot
            // be placed level: the feet lie too high for a camera above the floor.
            // The search places every candidate again; it needs a start.
            let mut next = tilt;
            while placed.is_err() && next + TILT_STEP <= TILT_MAX + 1e-9 {
                next += TILT_STEP;
                placed = placed.or_else(|e| camera_placed_by_mask(&level, &mask, height_m, next).map_err(|_| e));
            }
        }
        let camera = placed.map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        views.push((name.to_string(), camera));
    }
    Ok(Rig { views })
}

/// A level camera for an uncalibrated picture `width` × `height` px: focal length
/// `focal_px`, principal point at the image centre, looking as the default rig's
/// view `name` (front or side) looks, from where that view's camera stands (to be
/// placed by [`camera_placed_by_mask`]).
pub fn level_camera(name: &str, width: u32, height: u32, focal_px: f64) -> Result<Camera> {
    let default = Rig::default_rig();
    let base = default.views.iter().find(|v| v.0 == name).map(|v| v.1.clone()).with_context(|| {
        format!(
            "view '{name}': cameras are estimated for the views front and side only; give a camera file (--cameras)"
        )
    })?;
    let (cx, cy) = (f64::from(width) / 2.0, f64::from(height) / 2.0);
    Ok(Camera { width, height, fx: focal_px, fy: focal_px, cx, cy, ..base })
}

/// The first and last rows (top, bottom) of `mask` (`width` px wide, > 127 body)
/// that hold body.
fn body_rows(mask: &[u8], width: u32) -> Option<(usize, usize)> {
    let w = width as usize;
    let rows: Vec<usize> =
        (0..mask.len() / w.max(1)).filter(|&j| mask[j * w..(j + 1) * w].iter().any(|&m| m > 127)).collect();
    Some((*rows.first()?, *rows.last()?))
}

/// `camera` moved back along its horizontal viewing direction by a and up by b
/// (m) so that the world points `top` and `bottom` project onto the image rows `v_t`
/// and `v_b` (px), whatever its tilt; returns it and the move `(a, b)`. With
/// `p = R (X − C)`, the row v of X satisfies `g(p) = f_y p_y − (v − c_y) p_z = 0`,
/// which is linear in p and so in (a, b): `g(p) − a g(R b̂) − b g(R ŷ) = 0` for
/// each point, b̂ the backward horizontal direction — two equations. `None` where
/// they are singular or a point ends up behind the camera.
fn placed_on_rows(
    camera: &Camera,
    (top, v_t): (&Vector3<f64>, f64),
    (bottom, v_b): (&Vector3<f64>, f64),
) -> Option<(Camera, (f64, f64))> {
    let forward = camera.rotation.row(2).transpose();
    let back = -Vector3::new(forward.x, 0.0, forward.z).try_normalize(1e-9)?;
    let g = |p: &Vector3<f64>, v: f64| camera.fy * p.y - (v - camera.cy) * p.z;
    let (r, up) = (&camera.rotation, Vector3::y());
    let (pt, pb) = (camera.to_camera(top), camera.to_camera(bottom));
    let m = nalgebra::Matrix2::new(g(&(r * back), v_t), g(&(r * up), v_t), g(&(r * back), v_b), g(&(r * up), v_b));
    let ab = m.try_inverse()? * nalgebra::Vector2::new(g(&pt, v_t), g(&pb, v_b));
    let placed = Camera { position: camera.position + back * ab.x + up * ab.y, ..camera.clone() };
    let in_front = [top, bottom].iter().all(|x| placed.to_camera(x).z > 0.0);
    (ab.iter().all(|x| x.is_finite()) && in_front).then_some((placed, (ab.x, ab.y)))
}

/// `level` (a level camera looking at the world's vertical axis, its intrinsics
/// those of the picture) tilted down by `tilt` (rad) and placed from the silhouette
/// of a person `height_m` tall in `mask`: its top row is the crown (on the vertical
/// axis), its bottom row the nearer foot, [`NEARER_FOOT_M`] nearer the camera
/// ([`placed_on_rows`]). Refused where that puts the camera under 5 cm above the
/// floor (the feet above a level camera's image centre).
pub fn camera_placed_by_mask(level: &Camera, mask: &[u8], height_m: f64, tilt: f64) -> Result<Camera, String> {
    let (top, bottom) = body_rows(mask, level.width).ok_or("empty mask")?;
    let start = Camera { position: Vector3::zeros(), ..level.tilted_down(tilt) };
    let forward = start.rotation.row(2).transpose();
    let toward = -Vector3::new(forward.x, 0.0, forward.z).normalize();
    let crown = Vector3::new(0.0, height_m, 0.0);
    let foot = toward * NEARER_FOOT_M;
    let placed = placed_on_rows(&start, (&crown, top as f64), (&foot, bottom as f64 + 1.0))
        .map(|p| p.0)
        .filter(|c| c.position.y > 0.05)
        .ok_or_else(|| {
            let camera = if tilt == 0.0 { "a level camera".to_string() } else { format!("a camera tilted {:.1}° down", tilt.to_degrees()) };
            format!(
                "the feet lie too high in the picture: with {camera} that puts the camera below the floor (give the tilt with --camera-tilt, or --cameras)"
            )
        })?;
    placed.validate().map_err(|e| format!("estimated camera: {e}"))?;
    Ok(placed)
}

/// [`searched_tilt`]'s first step, its bound and the resolution its fits run at
/// ([`fit_views`]'s `max_body_px`).
const TILT_STEP: f64 = 5.0 * std::f64::consts::PI / 180.0;
const TILT_MAX: f64 = 30.0 * std::f64::consts::PI / 180.0;
const TILT_SEARCH_BODY_PX: u32 = 400;
/// How many steps past the best tilt, away from level, [`searched_tilt`] tries
/// before it keeps it. A rough fit can fail at one tilt (an arm held forward, seen
/// from the side, put in the wrong place) and score worse than the tilts either side
/// of it: on a 15°-down pair the rough fits read 3640 level, 1800 at 5°, 1928 at 10°,
/// and with one step the search kept 5.9° (IoU 0.90, volume +3.8%); 15° fits it at
/// IoU 0.99, volume −0.3%.
const TILT_CONFIRM_STEPS: usize = 2;

/// The tilt (rad) in `[−TILT_MAX, TILT_MAX]` that maximises `score` (higher is
/// better; `−∞` where no fit could be made), and every (tilt, score) tried
/// ([`searched_angle`] in steps of [`TILT_STEP`]).
fn searched_tilt(score: impl FnMut(f64) -> f64) -> (f64, Vec<(f64, f64)>) {
    searched_angle(TILT_STEP, TILT_MAX, TILT_CONFIRM_STEPS, score)
}

/// The angle (rad) in `[−max, max]` that maximises `score` (higher is better, `−∞`
/// where it cannot be scored), and every (angle, score) tried: 0 and `step` (and
/// `−step`, where `step` scores no better), then steps outward while the best lies
/// at an end, or while fewer than `beyond` steps past the best on its side away
/// from 0 (down, for the best at 0) have been tried, then two vertices of the
/// parabola through the best and its nearest tried neighbours on either side, each
/// tried and the best kept.
fn searched_angle(step: f64, max: f64, beyond: usize, mut score: impl FnMut(f64) -> f64) -> (f64, Vec<(f64, f64)>) {
    let mut tried: Vec<(f64, f64)> = Vec::new();
    let mut try_at = |t: f64, tried: &mut Vec<(f64, f64)>| {
        if tried.iter().all(|x| (x.0 - t).abs() > 1e-6) {
            let s = score(t);
            tried.push((t, if s.is_finite() { s } else { f64::NEG_INFINITY }));
            tried.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
    };
    // Level, then a step down (phones are mostly held above the body's middle),
    // and a step up only where down fits worse.
    try_at(0.0, &mut tried);
    try_at(step, &mut tried);
    if tried[1].1 <= tried[0].1 {
        // Worse or no better down: up too, so the level answer is bracketed.
        try_at(-step, &mut tried);
    }
    let best = |tried: &[(f64, f64)]| (0..tried.len()).max_by(|&a, &b| tried[a].1.total_cmp(&tried[b].1)).unwrap_or(0);
    loop {
        let (b, n) = (best(&tried), tried.len());
        let at = tried[b].0;
        let away = if at < 0.0 { -1.0 } else { 1.0 };
        // The first of the `beyond` steps past the best, away from 0, not yet tried
        // (within the bound).
        let unconfirmed = (1..=beyond)
            .map(|k| at + away * step * k as f64)
            .filter(|t| t.abs() <= max + 1e-9)
            .find(|t| tried.iter().all(|x| (x.0 - t).abs() > 1e-6));
        let next = if !tried[b].1.is_finite() {
            // Nothing could be scored yet (a steep picture no camera can see level):
            // further down.
            tried[n - 1].0 + step
        } else if b + 1 == n {
            at + step
        } else if b == 0 {
            at - step
        } else if let Some(t) = unconfirmed {
            t
        } else {
            break;
        };
        if next.abs() > max + 1e-9 {
            break;
        }
        try_at(next, &mut tried);
    }
    for _ in 0..2 {
        let b = best(&tried);
        if b == 0 || b + 1 == tried.len() {
            break;
        }
        let ((x0, f0), (x1, f1), (x2, f2)) = (tried[b - 1], tried[b], tried[b + 1]);
        if !(f0.is_finite() && f2.is_finite()) {
            break;
        }
        // Eq. of the parabola's vertex through three points.
        let (p, q) = ((x1 - x0) * (f1 - f2), (x1 - x2) * (f1 - f0));
        let denominator = p - q;
        if denominator.abs() < 1e-15 {
            break;
        }
        let vertex = x1 - 0.5 * ((x1 - x0) * p - (x1 - x2) * q) / denominator;
        try_at(vertex.clamp(x0 + 1e-3, x2 - 1e-3), &mut tried);
    }
    (tried[best(&tried)].0, tried)
}

/// Searches the tilt of estimated cameras ([`TiltSearch::run`]) and tilts `views`'
/// cameras so; returns the warning that says what was found (none where no tilt
/// could be fitted: the views are then left as they were).
pub fn searched_tilts(
    model: &bodyshape_scape::ScapeModel,
    set: &crate::learn_cmd::RegressorSet,
    height_m: f64,
    options: &RefineOptions,
    max_body_px: u32,
    views: &mut Vec<View>,
) -> Option<String> {
    let found = TiltSearch { model, set, height_m, options, max_body_px }.run(views)?;
    let tilts: Vec<String> =
        found.views.iter().zip(&found.tilts).map(|(v, t)| format!("{} {:.1}°", v.name, t.to_degrees())).collect();
    *views = found.views;
    let level = if found.level_iou.is_finite() {
        format!("{:.3} level", found.level_iou)
    } else {
        "none level: a level camera could not be placed".to_string()
    };
    Some(format!(
        "the estimated cameras' tilt was searched ({} rough fits): {} down fitted best (IoU {:.3} there at reduced resolution, {level}; --camera-tilt fixes one tilt for every view)",
        found.fits,
        tilts.join(", "),
        found.iou,
    ))
}

/// The search for uncalibrated cameras' tilt (`--camera-tilt auto`): what its fits
/// need.
struct TiltSearch<'a> {
    model: &'a bodyshape_scape::ScapeModel,
    set: &'a crate::learn_cmd::RegressorSet,
    height_m: f64,
    options: &'a RefineOptions,
    max_body_px: u32,
}

/// What [`TiltSearch::run`] found.
struct TiltFound {
    /// Looking down (rad), one per view of `views`.
    tilts: Vec<f64>,
    /// The views with their cameras at those tilts (the side camera on the side that
    /// fitted better).
    views: Vec<View>,
    /// Mean IoU of the rough fits there and level.
    iou: f64,
    level_iou: f64,
    /// Rough fits made.
    fits: usize,
}

impl TiltSearch<'_> {
    /// The search's fits skip the phases that polish an answer (limb set-back, wrist
    /// proposals, hand search, facing phase, outline offset, restart), stop sooner (10 outer
    /// iterations, 0.1%, patience 1) and run at reduced resolution
    /// ([`TILT_SEARCH_BODY_PX`]). On eight 7°-down phone pairs they find the same
    /// tilts as full fits do, within 0.6° of the truth (6.6–7.4°), and the estimates
    /// read volume MAE 0.38% against 0.56%, median 23 s against 27 s.
    fn rough_options(&self) -> RefineOptions {
        RefineOptions {
            limb_reset_rad: 0.0,
            restart_points_off: 0,
            wrist_proposal_rad: 0.0,
            hand_search_rad: 0.0,
            facing_phase: false,
            outline_offset_sigma_px: None,
            outline_offset_keep_from_px: None,
            iterations: 10,
            tolerance: 1e-3,
            patience: 1,
            ..self.options.clone()
        }
    }

    /// `views` with camera k tilted down by `tilts[k]` (rad) from level and placed
    /// from its mask ([`camera_placed_by_mask`]); None where one cannot be.
    fn at_tilts(&self, views: &[View], tilts: &[f64]) -> Option<Vec<View>> {
        let mut trial = views.to_vec();
        for (v, &tilt) in trial.iter_mut().zip(tilts) {
            let level = v.camera.tilted_down(-v.camera.tilt_down());
            v.camera = camera_placed_by_mask(&level, &v.mask, self.height_m, tilt).ok()?;
        }
        Some(trial)
    }

    /// A rough fit of `views`, their cameras then placed again from its body
    /// ([`cameras_placed_by_body`], with two views or more) and fitted again: its mean
    /// IoU, energy and the views as placed. (Without the placement the nearer-foot
    /// guess leaves the cameras a few centimetres off, which read as a tilt: level
    /// phone pictures came out 0–2° up.)
    fn rough_fit(&self, mut views: Vec<View>) -> Option<(f64, f64, Vec<View>)> {
        let px = if self.max_body_px == 0 { TILT_SEARCH_BODY_PX } else { self.max_body_px.min(TILT_SEARCH_BODY_PX) };
        let rough = self.rough_options();
        let fit = |views: &[View]| fit_views(self.model, self.set, views, Some(self.height_m), Some(&rough), px).ok();
        let mut fitted = fit(&views)?;
        if views.len() >= 2 {
            cameras_placed_by_body(&mut views, &fitted.mesh, standing_height_m(self.model, &fitted), self.height_m);
            fitted = fit(&views)?;
        }
        let mean_iou = fitted.iou.iter().map(|x| x.1).sum::<f64>() / fitted.iou.len().max(1) as f64;
        Some((mean_iou, fitted.energy, views))
    }

    /// The tilt, shared by every view, whose rough fit has the lowest energy
    /// ([`searched_tilt`]; the energy, not the IoU, since it is smooth about its
    /// minimum where the IoU has a corner). At each tilt a side picture whose fit
    /// reads under [`SIDE_RECHECK_IOU`] is fitted from the other side of the body
    /// too, and the better IoU kept (the side reading was chosen with level cameras,
    /// which a tilted picture can mislead). Then, with two views or more, each view's
    /// own tilt is searched from it ([`TiltSearch::each_view`]). None where no tilt
    /// could be fitted.
    fn run(&self, views: &[View]) -> Option<TiltFound> {
        let mut fitted: Vec<(f64, f64, f64, Vec<View>)> = Vec::new();
        let mut fits = 0;
        let score = |tilt: f64| -> f64 {
            let Some(trial) = self.at_tilts(views, &vec![tilt; views.len()]) else { return f64::NEG_INFINITY };
            fits += 1;
            let side = trial.iter().position(|v| v.name == "side");
            let mut best = self.rough_fit(trial.clone());
            if let (true, Some(k)) = (best.as_ref().is_none_or(|b| b.0 < SIDE_RECHECK_IOU), side) {
                let mut other = trial;
                other[k].camera = other[k].camera.opposite_side();
                fits += 1;
                if let Some(r) = self.rough_fit(other).filter(|r| best.as_ref().is_none_or(|b| r.0 > b.0)) {
                    best = Some(r);
                }
            }
            let Some((iou, energy, chosen)) = best else { return f64::NEG_INFINITY };
            fitted.push((tilt, iou, energy, chosen));
            -energy
        };
        let (tilt, _) = searched_tilt(score);
        let level_iou = fitted.iter().find(|x| x.0 == 0.0).map_or(f64::NAN, |x| x.1);
        let (tilt, iou, energy, views) = fitted.into_iter().find(|x| x.0 == tilt)?;
        let common = TiltFound { tilts: vec![tilt; views.len()], views, iou, level_iou, fits };
        Some(if common.views.len() >= 2 { self.each_view(common, energy) } else { common })
    }

    /// Two pictures taken at different tilts (front 7°, side 2° down) share one tilt
    /// between them in [`TiltSearch::run`]'s first search, and the body takes the
    /// difference (volume MAE 1.15%, chest 12 mm on eight such pairs). This searches
    /// each view's own tilt in turn, the others held ([`searched_angle`] about its
    /// current tilt in steps of [`TILT_VIEW_STEP`] up to [`TILT_VIEW_MAX`] away),
    /// by the same rough fits (three to five a view); `energy` is the shared tilt's.
    /// On the same pairs: front 5.2–9.3°, side 1.5–3.2°, volume MAE 0.33%, chest
    /// 4.9 mm.
    fn each_view(&self, common: TiltFound, energy: f64) -> TiltFound {
        let mut found = common;
        let mut energy = energy;
        for k in 0..found.views.len() {
            let mut fitted: Vec<(f64, f64, f64, Vec<View>)> = Vec::new();
            let base = found.tilts.clone();
            let score = |d: f64| -> f64 {
                if d == 0.0 {
                    return -energy;
                }
                let mut tilts = base.clone();
                tilts[k] += d;
                let Some(trial) = self.at_tilts(&found.views, &tilts) else { return f64::NEG_INFINITY };
                found.fits += 1;
                let Some((iou, e, placed)) = self.rough_fit(trial) else { return f64::NEG_INFINITY };
                fitted.push((d, iou, e, placed));
                -e
            };
            let (d, _) = searched_angle(TILT_VIEW_STEP, TILT_VIEW_MAX, 1, score);
            if let Some((_, iou, e, views)) = fitted.into_iter().find(|x| x.0 == d) {
                found.tilts[k] += d;
                found.views = views;
                found.iou = iou;
                energy = e;
            }
        }
        found
    }
}

/// [`TiltSearch::each_view`]'s first step and bound (rad): a view's tilt moved up to
/// 12° from the one shared by every view.
const TILT_VIEW_STEP: f64 = 3.0 * std::f64::consts::PI / 180.0;
const TILT_VIEW_MAX: f64 = 12.0 * std::f64::consts::PI / 180.0;

/// How far (m) [`cameras_placed_by_body`] must move a camera before the body is
/// fitted again, and at most how many times.
const PLACED_AGAIN_FROM_M: f64 = 0.005;
const PLACEMENT_ROUNDS: usize = 2;

/// The worst view's IoU under which an uncalibrated side picture is fitted from the
/// other side of the body too: fits read from the correct side score 0.96–0.99 on
/// eight phone-rig photo pairs, the one read from the wrong side 0.81.
const SIDE_RECHECK_IOU: f64 = 0.9;

/// Whether the "side" view's camera stands at +x (sees the body's left side); None
/// without a side view.
fn side_camera_at_plus_x(views: &[View]) -> Option<bool> {
    views.iter().find(|v| v.name == "side").map(|v| v.camera.position.x > 0.0)
}

/// The tilt search fits a poorly fitting side picture from both sides at each tilt
/// and keeps the better ([`TiltSearch::run`]), which can undo the reading
/// [`choose_side_reading`] made with level cameras: where the side camera moved
/// (`before`, `after`: [`side_camera_at_plus_x`]), the level reading's warning is
/// replaced by one that says where the camera ended.
fn side_reading_after_search(before: Option<bool>, after: Option<bool>, warnings: &mut Vec<String>) {
    let (Some(was), Some(now)) = (before, after) else { return };
    if was == now {
        return;
    }
    warnings.retain(|w| !w.starts_with("the side picture shows the body's"));
    let (seen, level, sign) = if now { ("left", "right", "+") } else { ("right", "left", "−") };
    warnings.push(format!(
        "the side picture was read from the body's {seen} side at the searched tilt (with level cameras the regressor's start read it from the {level}): its camera was taken at {sign}x"
    ));
}

/// The fitted body's height (m) standing in the measurement pose: its standard
/// mesh's vertical extent.
fn standing_height_m(model: &bodyshape_scape::ScapeModel, fitted: &Fitted) -> f64 {
    let standing = SampleParams {
        index: 0,
        beta: Some(fitted.beta.clone()),
        phenotype: None,
        pose: fitted.pose.clone(),
        rig: Rig { views: Vec::new() },
    };
    let ys: Vec<f64> = sample::standard_body(model, &standing).mesh.vertices_f64().iter().map(|x| x.y).collect();
    ys.iter().copied().fold(f64::NEG_INFINITY, f64::max) - ys.iter().copied().fold(f64::INFINITY, f64::min)
}

/// Places each estimated camera of `views` again from the fitted body `mesh`
/// (world, m) instead of [`camera_placed_by_mask`]'s nearer-foot guess: moved along
/// its horizontal viewing direction and up or down, its tilt kept, so that the
/// body's topmost and bottommost points, as the camera sees them, project onto its
/// mask's top and bottom edges ([`placed_on_rows`]). The body is first scaled about
/// its lowest point from its standing height `fitted_height_m` to the person's
/// `height_m`, the one scale uncalibrated pictures have, and stood on the floor
/// (y = 0), where the refinement's ground term wants it. A mask under 50 rows or a
/// move over 1 m leaves the view's camera as it was. Returns the largest move (m).
fn cameras_placed_by_body(
    views: &mut [View],
    mesh: &bodyshape_geometry::Mesh,
    fitted_height_m: f64,
    height_m: f64,
) -> f64 {
    let vertices = mesh.vertices_f64();
    let n = vertices.len().max(1) as f64;
    let ground = Vector3::new(
        vertices.iter().map(|x| x.x).sum::<f64>() / n,
        vertices.iter().map(|x| x.y).fold(f64::INFINITY, f64::min),
        vertices.iter().map(|x| x.z).sum::<f64>() / n,
    );
    let scale = height_m / fitted_height_m;
    let on_floor = Vector3::new(ground.x, 0.0, ground.z);
    let scaled: Vec<Vector3<f64>> = vertices.iter().map(|x| on_floor + (x - ground) * scale).collect();
    let mut largest = 0.0f64;
    for view in views.iter_mut() {
        let c = &view.camera;
        let Some((top, bottom)) = body_rows(&view.mask, c.width) else { continue };
        if bottom - top < 50 {
            continue;
        }
        // The body's points seen highest and lowest.
        let row = |x: &Vector3<f64>| c.project(x).v;
        let highest = scaled.iter().min_by(|a, b| row(a).total_cmp(&row(b)));
        let lowest = scaled.iter().max_by(|a, b| row(a).total_cmp(&row(b)));
        let (Some(highest), Some(lowest)) = (highest, lowest) else { continue };
        let Some((placed, (back, up))) = placed_on_rows(c, (highest, top as f64), (lowest, bottom as f64 + 1.0)) else {
            continue;
        };
        if back.abs() < 1.0 && up.abs() < 1.0 && placed.validate().is_ok() {
            largest = largest.max((placed.position - c.position).norm());
            view.camera = placed;
        }
    }
    largest
}

/// Where a standing person can appear in `camera`'s image: the projection of the
/// box x, z ∈ ±0.8 m, y ∈ 0–2.3 m around the world origin (px, clamped; exclusive ends).
pub fn person_box(camera: &Camera) -> (usize, usize, usize, usize) {
    let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
    for x in [-0.8, 0.8] {
        for y in [-0.05, 2.3] {
            for z in [-0.8, 0.8] {
                let p = camera.project(&nalgebra::Vector3::new(x, y, z));
                if p.z > 0.0 {
                    lo = (lo.0.min(p.u), lo.1.min(p.v));
                    hi = (hi.0.max(p.u), hi.1.max(p.v));
                }
            }
        }
    }
    let (w, h) = (camera.width as f64, camera.height as f64);
    let clamp = |x: f64, top: f64| if x.is_finite() { x.clamp(0.0, top) as usize } else { 0 };
    let (i0, j0) = (clamp(lo.0, w), clamp(lo.1, h));
    let (i1, j1) = (
        if hi.0.is_finite() { clamp(hi.0, w) } else { w as usize },
        if hi.1.is_finite() { clamp(hi.1, h) } else { h as usize },
    );
    (i0, j0, i1.max(i0 + 1), j1.max(j0 + 1))
}

/// The mask at `path`, or, when the file is a photo, the person segmented from it
/// ([`bodyshape_features::segment::segment_person`]; the background seeded outside
/// `person_box` too, where given: [`person_box`]); the source says which.
pub fn read_mask_or_segment(
    path: &Path,
    view: &str,
    camera: &Camera,
    person_box: Option<(usize, usize, usize, usize)>,
) -> Result<(Vec<u8>, MaskSource)> {
    let img = read_image(path, view, camera)?;
    let (grey, reading) = bodyshape_features::image_input::mask_grey(&img);
    let (w, h) = (camera.width, camera.height);
    match bodyshape_features::contour::kept_body(&grey, w, h) {
        Err(bodyshape_features::contour::MaskError::NotAMask { .. }) => {
            let rgb = img.to_rgb8();
            let raw = bodyshape_features::segment::segment_person(rgb.as_raw(), w, h, person_box, compression_of(path))
                .with_context(|| format!("{} ({view} photo): automatic segmentation", path.display()))?;
            let mask = bodyshape_features::contour::body_mask(&raw, w, h).with_context(|| {
                format!("{} ({view} photo, segmented automatically; a background plate may help)", path.display())
            })?;
            Ok((mask, MaskSource::Segmented))
        }
        other => {
            let kept = other.with_context(|| format!("{} ({view} mask)", path.display()))?;
            let note = mask_note(path, reading, &kept);
            Ok((kept.mask, MaskSource::Mask(note)))
        }
    }
}

/// The person's mask in the photo at `photo` by background subtraction against the
/// plate at `plate` ([`bodyshape_features::segment`]), then the mask checks, and
/// what to tell the user: regions left out beside the person, or the fallback taken.
/// A mask split in two, or with a part left out (skin close to the background's
/// colour along a line cuts off an arm), is subtracted again with low-contrast
/// pixels joined to the person ([`segment::subtract_background_joined`]), kept where
/// that leaves less out.
///
/// [`segment::subtract_background_joined`]: bodyshape_features::segment::subtract_background_joined
pub fn mask_from_photo(photo: &Path, plate: &Path, view: &str, camera: &Camera) -> Result<(Vec<u8>, Option<String>)> {
    use bodyshape_features::contour::{MaskError, kept_body};
    use bodyshape_features::segment;
    let p = read_image(photo, view, camera)?.to_rgb8();
    let q = read_image(plate, view, camera)?.to_rgb8();
    let (w, h) = p.dimensions();
    let threshold = segment::DEFAULT_THRESHOLD;
    let raw = segment::subtract_background(p.as_raw(), q.as_raw(), w, h, threshold)
        .with_context(|| format!("{} against {}", photo.display(), plate.display()))?;
    let context = || format!("{} against the plate {} ({view} view)", photo.display(), plate.display());
    let plain = kept_body(&raw, w, h);
    let left_out = |k: &bodyshape_features::contour::KeptBody| k.notable_left_out_px.iter().sum::<usize>();
    let split = match &plain {
        Err(MaskError::TwoBodies { .. }) => true,
        Ok(k) => left_out(k) > 0,
        Err(_) => false,
    };
    if split {
        let join = segment::join_threshold(p.as_raw(), q.as_raw(), w, h, threshold);
        let joined =
            segment::subtract_background_joined(p.as_raw(), q.as_raw(), w, h, threshold, join).with_context(context)?;
        if let Ok(j) = kept_body(&joined, w, h)
            && plain.as_ref().map_or(true, |k| left_out(&j) < left_out(k))
        {
            let note = format!(
                "{}: the person's colour comes close to the plate's in places, which cut the mask apart; pixels differing by more than {join} grey levels (not {threshold}) were joined to the person (a shadow the person casts joins it too: check mask_{view}.png){}",
                photo.display(),
                j.note().map_or(String::new(), |n| format!("; {n}"))
            );
            return Ok((j.mask, Some(note)));
        }
    }
    let kept = plain.with_context(context)?;
    let note = kept.note().map(|n| format!("{}: {n}", photo.display()));
    Ok((kept.mask, note))
}

/// Decodes the image at `path` after checking, from its header alone, that it is
/// `camera`'s size (so a huge or wrong-sized file is refused before any pixel
/// memory is allocated).
/// How the picture at `path` was stored, from its first bytes (JPEG is lossy;
/// [`bodyshape_features::segment::Compression`]); lossless where they cannot be
/// read ([`read_image`] reports that).
pub fn compression_of(path: &Path) -> bodyshape_features::segment::Compression {
    use std::io::Read;
    let mut head = [0u8; 3];
    let read = std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut head));
    match read {
        Ok(()) => bodyshape_features::segment::Compression::of_file_bytes(&head),
        Err(_) => bodyshape_features::segment::Compression::Lossless,
    }
}

pub fn read_image(path: &Path, view: &str, camera: &Camera) -> Result<image::DynamicImage> {
    let name = path.display();
    if !path.is_file() {
        bail!("{name}: no such file");
    }
    let size = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    if size > bodyshape_features::image_input::MAX_FILE_BYTES as u64 {
        bail!(
            "{name}: {size} bytes, over the limit of {} for a picture",
            bodyshape_features::image_input::MAX_FILE_BYTES
        );
    }
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {name}"))?;
    bodyshape_features::image_input::decode_checked(&bytes, camera.width, camera.height).map_err(|e| match e {
        bodyshape_features::image_input::ImageInputError::WrongSize { got_w, got_h, .. } => {
            anyhow::anyhow!(
                "{name} is {got_w}×{got_h} pixels, but camera '{view}' is {}×{}",
                camera.width,
                camera.height
            )
        }
        other => anyhow::anyhow!("{name}: {other}"),
    })
}

/// How much the volume (L) moves per pixel of systematic mask error (a segmentation
/// grown or shrunk by one pixel all round): the skin area of `standard` (m²) times the
/// size of a pixel on the body (m, at the posed body's centroid, mean over the views).
/// The pictures cannot tell such a bias from the body's shape (README, "Mask quality").
fn volume_per_mask_pixel_l(
    standard: &bodyshape_geometry::Mesh,
    posed: &bodyshape_geometry::Mesh,
    views: &[bodyshape_fit::View],
) -> f64 {
    let centroid = bodyshape_geometry::mesh::volume_centroid(posed);
    let pixel_m = views.iter().map(|v| v.camera.pixel_size_at(&centroid)).sum::<f64>() / views.len().max(1) as f64;
    bodyshape_geometry::mesh::surface_area(standard) * pixel_m * 1e3
}

/// Standard deviation (L) of the standard body's volume under β's covariance
/// `[K × K]` (Laplace approximation of the fit): `√(gᵀ Σ g)` with `g = ∂V/∂β` by
/// forward differences.
fn volume_sd(model: &bodyshape_scape::ScapeModel, params: &SampleParams, beta: &[f64], cov: &[f64]) -> Option<f64> {
    use rayon::prelude::*;
    let k = beta.len();
    if cov.len() != k * k {
        return None;
    }
    let volume = |b: &[f64]| {
        let p = SampleParams { beta: Some(b.to_vec()), ..params.clone() };
        bodyshape_geometry::mesh::signed_volume(&sample::standard_body(model, &p).mesh) * 1e3
    };
    let v0 = volume(beta);
    let g: Vec<f64> = (0..k)
        .into_par_iter()
        .map(|c| {
            let h = 1e-3 * (1.0 + model.shape.prior_covariance[c * k + c].sqrt());
            let mut b = beta.to_vec();
            b[c] += h;
            (volume(&b) - v0) / h
        })
        .collect();
    let var: f64 = (0..k).map(|r| (0..k).map(|c| g[r] * cov[r * k + c] * g[c]).sum::<f64>()).sum();
    (var.is_finite() && var >= 0.0).then(|| var.sqrt())
}

/// The input mask in grey with the fitted body's outline in red (RGB).
fn overlay(mask: &[u8], fitted: &[u8], width: u32, height: u32) -> Vec<u8> {
    let (w, h) = (width as usize, height as usize);
    let mut rgb = Vec::with_capacity(w * h * 3);
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            let inside = fitted[k] > 127;
            let edge = inside
                && [(i > 0, k.wrapping_sub(1)), (i + 1 < w, k + 1), (j > 0, k.wrapping_sub(w)), (j + 1 < h, k + w)]
                    .iter()
                    .any(|&(ok, n)| !ok || fitted[n] <= 127);
            if edge {
                rgb.extend([255, 0, 0]);
            } else {
                let g = if mask[k] > 127 { 170 } else { 40 };
                rgb.extend([g, g, g]);
            }
        }
    }
    rgb
}

/// PNG bytes of a `w × h` image of `color` pixels.
pub fn png(data: &[u8], w: u32, h: u32, color: image::ExtendedColorType) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    image::ImageEncoder::write_image(image::codecs::png::PngEncoder::new(&mut bytes), data, w, h, color)?;
    Ok(bytes)
}

/// The output folder: a previous estimate (holds `result.json`) is replaced; any
/// other existing path needs `--overwrite`.
fn check_out(out: &Path, overwrite: bool) -> Result<()> {
    if out.exists() {
        if !out.is_dir() {
            bail!("--out {}: exists and is not a folder", out.display());
        }
        let previous = out.join("result.json").is_file();
        let empty = std::fs::read_dir(out).map(|mut d| d.next().is_none()).unwrap_or(false);
        if !previous && !empty && !overwrite {
            bail!(
                "--out {}: the folder exists and is not from a previous estimate; pass --overwrite to replace it",
                out.display()
            );
        }
    }
    Ok(())
}

/// Writes `files` (name, bytes) as folder `out`: into a temporary sibling, then
/// renamed into place, so `out` is either the old folder or the complete new one.
fn write_folder(out: &Path, files: &[(String, Vec<u8>)]) -> Result<()> {
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let stem = out.file_name().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "estimate".into());
    let tmp = parent.join(format!(".{stem}.tmp-{}", std::process::id()));
    let old = parent.join(format!(".{stem}.old-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let _pending = bodyshape_geometry::atomic::pending_remove(&tmp);
    std::fs::create_dir(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let result = (|| -> Result<()> {
        for (name, bytes) in files {
            std::fs::write(tmp.join(name), bytes).with_context(|| format!("writing {name}"))?;
        }
        let _restore = bodyshape_geometry::atomic::pending_restore(&old, out);
        if out.exists() {
            std::fs::rename(out, &old).with_context(|| format!("moving the old {} aside", out.display()))?;
        }
        std::fs::rename(&tmp, out).with_context(|| format!("renaming into {}", out.display()))?;
        bodyshape_geometry::atomic::note_committed(out);
        let _ = std::fs::remove_dir_all(&old);
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
        if old.exists() && !out.exists() {
            let _ = std::fs::rename(&old, out);
        }
    }
    result
}

/// `--density` must be positive, `--height-m` (if given) an adult-to-child stature.
pub fn check_density_and_height(density: f64, height_m: Option<f64>) -> Result<()> {
    if !(density.is_finite() && density > 0.0) {
        bail!("--density {density}: must be a positive number (kg per litre)");
    }
    if let Some(h) = height_m
        && !(h.is_finite() && (0.8..=2.5).contains(&h))
    {
        bail!("--height-m {h}: expected a height in metres between 0.8 and 2.5");
    }
    Ok(())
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

pub fn run(args: EstimateArgs, body_model: Option<&Path>) -> Result<()> {
    let started = std::time::Instant::now();
    check_density_and_height(args.density, args.height_m)?;
    check_out(&args.out, args.overwrite)?;
    let mut warnings: Vec<String> = Vec::new();
    let named_inputs = view_inputs(&args)?;
    let inputs: Vec<(&str, &Path, Option<&Path>)> =
        named_inputs.iter().map(|(n, p, b)| (n.as_str(), p.as_path(), b.as_deref())).collect();
    let (rig, estimated_cameras) = pictures_rig(
        args.cameras.as_deref(),
        args.focal_px,
        args.height_m,
        args.camera_tilt,
        inputs[0].1,
        &inputs,
        &mut warnings,
    )?;
    let cameras_name = args.cameras.as_ref().map_or("the default rig".to_string(), |p| p.display().to_string());
    let mut views: Vec<View> = Vec::new();
    let mut from_photos = false;
    // The views segmented automatically (no plate), by name and picture: where a fit
    // fails, their masks are the likelier cause.
    let mut segmented_views: Vec<(String, PathBuf)> = Vec::new();
    for (name, path, plate) in &inputs {
        let camera = rig
            .views
            .iter()
            .find(|v| v.0 == *name)
            .map(|v| v.1.clone())
            .with_context(|| format!("{cameras_name} has no view named '{name}'"))?;
        let (mask, is_photo) = match plate {
            Some(plate) => {
                let (mask, note) = mask_from_photo(path, plate, name, &camera)?;
                warnings.extend(note);
                (mask, true)
            }
            None => {
                let (mask, source) = read_mask_or_segment(path, name, &camera, Some(person_box(&camera)))?;
                let segmented = source == MaskSource::Segmented;
                if let MaskSource::Mask(Some(note)) = source {
                    warnings.push(note);
                }
                if segmented {
                    segmented_views.push((name.to_string(), path.to_path_buf()));
                    warnings.push(format!(
                        "{} is a photo: the person was segmented automatically (the background flooded from the image border); check mask_{name}.png, or give a background plate with --{name}-bg",
                        path.display()
                    ));
                }
                (mask, segmented)
            }
        };
        let photo = match (args.photo_terms, is_photo) {
            (true, true) => {
                let rgb = read_image(path, name, &camera)?.to_rgb8();
                let pixels: Vec<[u8; 3]> = rgb.pixels().map(|p| p.0).collect();
                Some(bodyshape_fit::photo_terms::intensity_of_rgb(&pixels))
            }
            (true, false) => {
                warnings.push(format!(
                    "--photo-terms: {} is a mask, not a photo; its view is fitted by its silhouette alone",
                    path.display()
                ));
                None
            }
            _ => None,
        };
        from_photos |= is_photo;
        views.push(View { name: name.to_string(), camera, mask, photo });
    }
    let photo_views = views.iter().filter(|v| v.photo.is_some()).count();
    let (model, set) = args.models.load(body_model)?;
    let mut rig = rig;
    if args.cameras.is_none() {
        if let Some((assumed, opposite)) = choose_side_reading(&model, &set, &mut views, args.height_m, false)? {
            warnings.push(format!(
                "the side picture shows the body's right side, not the left one the uncalibrated rig assumes (the regressor's start fits the masks with IoU {opposite:.2} read so, {assumed:.2} read as the left): its camera was taken at −x"
            ));
            for (name, camera) in &mut rig.views {
                if let Some(v) = views.iter().find(|v| &v.name == name) {
                    *camera = v.camera.clone();
                }
            }
        }
    } else if let Some((given, opposite)) = choose_side_reading(&model, &set, &mut views, args.height_m, true)? {
        warnings.push(format!(
            "{cameras_name}: the side picture reads much better seen from the other side of the body (the regressor's start fits the masks with IoU {opposite:.2} so, {given:.2} from the camera file's side camera): check that camera's position and rotation"
        ));
    }
    let any_segmented = warnings.iter().any(|w| w.contains("segmented automatically"));
    let options = args.mask_offset.refine_options(from_photos);
    let fit = |views: &[View]| {
        fit_views(&model, &set, views, args.height_m, (!args.no_refine).then_some(&options), args.max_body_px).map_err(|e| {
            if any_segmented {
                e.context("the person was segmented automatically from a photo and the result looks wrong: give a background plate (--front-bg/--side-bg) or a mask")
            } else {
                e
            }
        })
    };
    if let (CameraTilt::Auto, true, Some(h)) = (args.camera_tilt, estimated_cameras && !args.no_refine, args.height_m) {
        let before = side_camera_at_plus_x(&views);
        warnings.extend(searched_tilts(&model, &set, h, &options, args.max_body_px, &mut views));
        side_reading_after_search(before, side_camera_at_plus_x(&views), &mut warnings);
    }
    // Cameras estimated each from its own silhouette are placed again from the body
    // both views fitted, so that they agree, and the body is fitted once more.
    let fit_placed = |views: &mut [View]| -> Result<(Fitted, f64)> {
        let fitted = fit(views)?;
        let (true, Some(h)) = (estimated_cameras && views.len() >= 2 && !args.no_refine, args.height_m) else {
            return Ok((fitted, 0.0));
        };
        let (mut fitted, mut largest) = (fitted, 0.0f64);
        for _ in 0..PLACEMENT_ROUNDS {
            let moved = cameras_placed_by_body(views, &fitted.mesh, standing_height_m(&model, &fitted), h);
            if moved <= PLACED_AGAIN_FROM_M {
                break;
            }
            largest = largest.max(moved);
            fitted = fit(views)?;
        }
        Ok((fitted, largest))
    };
    let (mut fitted, mut moved) = fit_placed(&mut views)?;
    // An uncalibrated side picture read from the wrong side fits poorly where the
    // regressor's starts could not tell (both read poorly): the other side is fitted
    // too, and the better kept.
    let worst = |f: &Fitted| f.iou.iter().map(|x| x.1).fold(1.0, f64::min);
    let side = views.iter().position(|v| v.name == "side");
    if let (true, Some(k)) = (args.cameras.is_none() && !args.no_refine && worst(&fitted) < SIDE_RECHECK_IOU, side) {
        let mut other = views.clone();
        other[k].camera = other[k].camera.opposite_side();
        if let Ok((other_fit, other_moved)) = fit_placed(&mut other)
            && worst(&other_fit) > worst(&fitted) + OTHER_SIDE_MARGIN
        {
            warnings.retain(|w| {
                !w.starts_with("the side picture shows the body's") && !w.starts_with("the side picture was read from")
            });
            warnings.push(format!(
                    "the side picture was fitted from both sides of the body (the fit read {:.2} from one, {:.2} from the other): its camera was taken at {}x",
                    worst(&fitted),
                    worst(&other_fit),
                    if other[k].camera.position.x < 0.0 { "−" } else { "+" }
                ));
            (fitted, moved, views) = (other_fit, other_moved, other);
        }
    }
    if args.cameras.is_none() {
        for (name, camera) in &mut rig.views {
            if let Some(v) = views.iter().find(|v| &v.name == name) {
                *camera = v.camera.clone();
            }
        }
    }
    if moved > PLACED_AGAIN_FROM_M {
        warnings.push(format!(
            "the estimated cameras were placed again from the body fitted to both views (moved up to {:.0} mm) and the body fitted again",
            moved * 1e3
        ));
    }
    let Fitted {
        mut beta,
        mut pose,
        turn,
        mesh,
        iou,
        beta_covariance,
        regressor,
        setting,
        regress_s,
        refine_s,
        outline_offset_px,
        working_scale,
        mirrored,
        warnings: fit_warnings,
        energy: _,
    } = fitted;
    warnings.extend(fit_warnings);
    let offset_warning = mask_offset_warning(outline_offset_px);
    warnings.extend(offset_warning.clone());
    pose.axis_angle[0].y += turn;
    let sub_rig = Rig { views: views.iter().map(|v| (v.name.clone(), v.camera.clone())).collect() };
    let params = SampleParams { index: 0, beta: Some(beta.clone()), phenotype: None, pose: pose.clone(), rig: sub_rig };
    if let Some(h) = args.height_m {
        match &set.height {
            Some(hm) => beta = hm.condition(&model, &params, &beta, h),
            None => warnings.push("the regressor file has no stature model: --height-m used as a feature only".into()),
        }
    }
    let params = SampleParams { beta: Some(beta.clone()), ..params };
    let standard = sample::standard_body(&model, &params);
    let m = measure_body(&standard.mesh, &model.body, args.density)?;
    warnings.extend(m.warnings.iter().cloned());
    let volume_sd_l = volume_sd(&model, &params, &beta, &beta_covariance);
    if volume_sd_l.is_none() {
        warnings.push("no shape uncertainty (regression only, or a singular fit): mass_sd_kg is absent".into());
    }
    let volume_per_pixel_l = volume_per_mask_pixel_l(&standard.mesh, &mesh, &views);
    let worst = iou.iter().min_by(|a, b| a.1.total_cmp(&b.1));
    if let Some((view, v)) = worst.filter(|(_, v)| *v < FAILED_FIT_IOU && !args.allow_poor_fit) {
        let picture =
            inputs.iter().find(|(n, _, _)| n == view).map_or(String::new(), |(_, p, _)| format!("{}: ", p.display()));
        // An outline offset read off a fit that has failed says nothing of the masks.
        warnings.retain(|w| Some(w) != offset_warning.as_ref());
        // Nor can the masks segmented automatically be checked in an output that is
        // not written: they are named first, with how to see them.
        warnings.retain(|w| !w.contains("the person was segmented automatically"));
        let segmentation = if segmented_views.is_empty() {
            String::new()
        } else {
            let pictures: Vec<String> = segmented_views.iter().map(|(_, p)| p.display().to_string()).collect();
            let plates: Vec<String> = segmented_views.iter().map(|(n, _)| format!("--{n}-bg")).collect();
            let masks: Vec<String> = segmented_views.iter().map(|(n, _)| format!("mask_{n}.png")).collect();
            format!(
                "{} {} segmented automatically (no background plate), and a mask that lost or took in part of the person or of the background misleads the fit: --allow-poor-fit writes {} and the overlays to look at, and a background plate ({}) segments more reliably; otherwise ",
                pictures.join(" and "),
                if pictures.len() == 1 { "was" } else { "were" },
                masks.join(" and "),
                plates.join(", ")
            )
        };
        // A camera that cannot see where a person stands explains the misfit better
        // than the pose advice.
        for v in &views {
            if let Err(e) = v.camera.faces_person() {
                warnings.insert(0, format!("camera '{}' of the camera file may be wrong: {e}", v.name));
            }
        }
        bail!(
            "{picture}the fitted body matches the {view} mask with IoU {v:.3} only (under {FAILED_FIT_IOU}), so its measurements would be wrong and none were written: {segmentation}the person must stand as in a measurement photo (upright, facing the front camera, arms away from the body, legs straight) and the camera file must match the pictures (--allow-poor-fit writes the result anyway){}",
            if warnings.is_empty() { String::new() } else { format!("; also: {}", warnings.join("; ")) }
        );
    }
    for (view, v) in &iou {
        if *v < 0.95 {
            warnings.push(format!("the fitted silhouette matches the {view} mask poorly (IoU {v:.3})"));
        }
    }
    let mut files: Vec<(String, Vec<u8>)> = vec![
        ("mesh.obj".into(), bodyshape_geometry::obj::to_string(&mesh).into_bytes()),
        ("mesh.ply".into(), bodyshape_geometry::ply::to_bytes(&mesh)),
        ("mesh.glb".into(), bodyshape_geometry::glb::to_bytes(&mesh)),
        ("mesh_standard.obj".into(), bodyshape_geometry::obj::to_string(&standard.mesh).into_bytes()),
    ];
    for v in &views {
        let (w, h) = (v.camera.width, v.camera.height);
        files.push((format!("mask_{}.png", v.name), png(&v.mask, w, h, image::ExtendedColorType::L8)?));
        let fitted = bodyshape_synth::raster::rasterise_mask(&mesh, &v.camera);
        files.push((
            format!("overlay_{}.png", v.name),
            png(&overlay(&v.mask, &fitted, w, h), w, h, image::ExtendedColorType::Rgb8)?,
        ));
    }
    let mut result = serde_json::to_value(&m)?;
    result["shape"] = serde_json::json!(beta);
    if let Some(sd) = volume_sd_l {
        result["volume_sd_l"] = serde_json::json!(sd);
        result["mass_sd_kg"] = serde_json::json!(sd * args.density);
    }
    result["volume_per_mask_pixel_l"] = serde_json::json!(volume_per_pixel_l);
    result["pose"] = serde_json::json!({
        "axis_angle": pose.axis_angle.iter().map(|a| [a.x, a.y, a.z]).collect::<Vec<_>>(),
        "joints": model.body.skeleton.names,
    });
    result["mesh"] = "mesh.obj".into();
    if args.cameras.is_none() && warnings.iter().any(|w| w.starts_with("cameras estimated")) {
        result["cameras"] = rig.to_json();
    }
    result["mesh_standard"] = "mesh_standard.obj".into();
    result["fit"] = serde_json::json!({
        "silhouette_iou": iou.iter().map(|(n, v)| (n.clone(), serde_json::json!(v))).collect::<serde_json::Map<_, _>>(),
        "refined": !args.no_refine,
        "photo_terms": !args.no_refine && photo_views > 0,
        "regressor": regressor,
        "setting": setting,
        "regressed_mirrored": mirrored,
        "working_scale": working_scale,
    });
    if let Some((kept, seen)) = outline_offset_px {
        result["fit"]["mask_offset_px"] = serde_json::json!(kept);
        if let Some(seen) = seen {
            result["fit"]["mask_offset_seen_px"] = serde_json::json!(seen);
        }
    }
    result["timing_s"] =
        serde_json::json!({ "regress": regress_s, "refine": refine_s, "total": started.elapsed().as_secs_f64() });
    result["warnings"] = serde_json::json!(warnings);
    files.push(("result.json".into(), serde_json::to_string_pretty(&result)?.into_bytes()));
    let renders = crate::report::renders(&standard.mesh)?;
    let find = |name: &str| files.iter().find(|(n, _)| n == name).map(|(_, b)| b.as_slice()).unwrap_or(&[]);
    let report_views: Vec<crate::report::ReportView<'_>> = views
        .iter()
        .map(|v| crate::report::ReportView {
            name: &v.name,
            mask_png: find(&format!("mask_{}.png", v.name)),
            overlay_png: find(&format!("overlay_{}.png", v.name)),
        })
        .collect();
    let html = crate::report::report_html(&result, &report_views, &renders);
    files.push(("report.html".into(), html.into_bytes()));
    write_folder(&args.out, &files)?;
    println!(
        "{}: height {:.3} m, volume {:.1} L, mass {:.1} kg (density {}), chest {}, waist {}, hip {}; IoU {}",
        args.out.display(),
        m.height_m,
        m.volume_l,
        m.mass_kg,
        args.density,
        m.chest_circ_m.map_or("–".into(), |v| format!("{v:.3} m")),
        m.waist_circ_m.map_or("–".into(), |v| format!("{v:.3} m")),
        m.hip_circ_m.map_or("–".into(), |v| format!("{v:.3} m")),
        iou.iter().map(|(n, v)| format!("{n} {v:.3}")).collect::<Vec<_>>().join(", ")
    );
    if working_scale > 1 {
        eprintln!(
            "note: fitted at 1/{working_scale} of the pictures' resolution (the body spans over --max-body-px {}; 0 fits at full resolution)",
            args.max_body_px
        );
    }
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A view named `name` whose camera stands `degrees` round the vertical from the
    /// default front camera (toward +x), level, looking at the origin; its mask empty,
    /// so its direction comes from the optical axis.
    fn view_round(name: &str, degrees: f64) -> View {
        let front = Rig::default_rig().views[0].1.clone();
        let turn = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), degrees.to_radians());
        let camera =
            Camera { position: turn * front.position, rotation: front.rotation * turn.inverse().into_inner(), ..front };
        let mask = vec![0; (camera.width * camera.height) as usize];
        View { name: name.into(), camera, mask, photo: None }
    }

    fn read(views: &[View]) -> Vec<String> {
        regression_views(views).0.iter().map(|v| v.name.clone()).collect()
    }

    #[test]
    fn a_camera_placed_on_two_rows_sees_them_there_at_any_tilt() {
        let front = Rig::default_rig().views[0].1.clone();
        let (crown, toe) = (Vector3::new(0.0, 1.72, 0.0), Vector3::new(0.0, 0.0, 0.1));
        for degrees in [0.0, 7.0, -4.0] {
            let tilted = front.tilted_down(f64::to_radians(degrees));
            let (placed, (back, up)) = placed_on_rows(&tilted, (&crown, 150.0), (&toe, 820.0)).expect("placed");
            assert!((placed.project(&crown).v - 150.0).abs() < 1e-9 && (placed.project(&toe).v - 820.0).abs() < 1e-9);
            // Moved back along the horizontal and up only; the tilt kept.
            let moved = placed.position - tilted.position;
            assert!((moved - Vector3::new(0.0, up, back)).norm() < 1e-12, "{moved:?}");
            assert!((placed.tilt_down() - f64::to_radians(degrees)).abs() < 1e-12);
        }
        // Level, it is the closed form the level placement used: d = (f H + (v_b − c_y) δ) / (v_b − v_t).
        let mut mask = vec![0u8; (front.width * front.height) as usize];
        for j in 150..820 {
            mask[j * front.width as usize + 300] = 255;
        }
        let placed = camera_placed_by_mask(&front, &mask, 1.72, 0.0).expect("placed");
        let d = (front.fy * 1.72 + (820.0 - front.cy) * NEARER_FOOT_M) / (820.0 - 150.0);
        assert!((placed.position.z - d).abs() < 1e-9, "{} against {d}", placed.position.z);
        assert!((placed.position.y - (d - NEARER_FOOT_M) * (820.0 - front.cy) / front.fy).abs() < 1e-9);
    }

    #[test]
    fn the_tilt_search_finds_a_smooth_or_cornered_best() {
        for truth in [7.0f64, 0.0, -3.0, 13.5] {
            let t0 = truth.to_radians();
            for (shape, within) in [("smooth", 0.05), ("cornered", 0.6)] {
                let score = |t: f64| if shape == "smooth" { -(t - t0).powi(2) } else { -(t - t0).abs() };
                let (found, tried) = searched_tilt(score);
                assert!((found - t0).abs().to_degrees() < within, "{shape} {truth}°: {:.2}°", found.to_degrees());
                assert!(tried.len() <= 8, "{} tries", tried.len());
            }
        }
        // A rough fit that failed at one tilt (10°) hides a better one past it (15°,
        // the session-36 eye-level pair's energies): the search steps on past the
        // best and finds it.
        let energy = |t: f64| match t.to_degrees().round() as i64 {
            0 => 3640.0,
            5 => 1800.0,
            10 => 1928.0,
            d => 142.0 + 60.0 * (t.to_degrees() - 15.0).powi(2) + if d > 20 { 1e4 } else { 0.0 },
        };
        let (found, _) = searched_tilt(|t| -energy(t));
        assert!((found.to_degrees() - 15.0).abs() < 0.5, "{:.2}°", found.to_degrees());
        // A steep picture no camera can see level or at 5° or 10° (−∞ there): the
        // search steps down until one can, then finds the best past it.
        let steep = |t: f64| if t < 12f64.to_radians() { f64::NEG_INFINITY } else { -(t - 22f64.to_radians()).powi(2) };
        let (found, _) = searched_tilt(steep);
        assert!((found.to_degrees() - 22.0).abs() < 0.05, "{:.2}°", found.to_degrees());
        // A tilt no camera can take scores −∞: never chosen.
        let (found, _) = searched_tilt(|t| if t < 0.0 { f64::NEG_INFINITY } else { -t });
        assert_eq!(found, 0.0);
        // A view's own tilt, searched about the shared one: within its bound, or at it.
        let (step, max) = (TILT_VIEW_STEP, TILT_VIEW_MAX);
        let (found, _) = searched_angle(step, max, 1, |d| -(d + 5f64.to_radians()).powi(2));
        assert!((found.to_degrees() + 5.0).abs() < 0.05, "{:.2}°", found.to_degrees());
        let (found, _) = searched_angle(step, max, 1, |d| -(d - 20f64.to_radians()).powi(2));
        assert!((found - max).abs() < 1e-9, "{:.2}°", found.to_degrees());
    }

    #[test]
    fn a_side_reading_the_tilt_search_undid_is_reported_as_it_ended() {
        let level = "the side picture shows the body's right side, not the left one the uncalibrated rig assumes (…): its camera was taken at −x";
        let mut warnings = vec!["cameras estimated …".to_string(), level.to_string()];
        side_reading_after_search(Some(false), Some(false), &mut warnings);
        assert_eq!(warnings.len(), 2, "kept where the search kept the side");
        side_reading_after_search(Some(false), Some(true), &mut warnings);
        assert_eq!(warnings.len(), 2);
        assert!(!warnings.iter().any(|w| w == level), "{warnings:?}");
        assert!(
            warnings[1].contains("left side at the searched tilt") && warnings[1].ends_with("+x"),
            "{}",
            warnings[1]
        );
        let mut warnings = Vec::new();
        side_reading_after_search(Some(true), Some(false), &mut warnings);
        assert!(warnings[0].contains("right side") && warnings[0].ends_with("−x"), "{}", warnings[0]);
        side_reading_after_search(None, Some(true), &mut warnings);
        assert_eq!(warnings.len(), 1);
    }

    #[test]
    fn the_working_scale_brings_the_body_within_the_cap() {
        let mut view = view_round("front", 0.0);
        let w = view.camera.width as usize;
        assert_eq!(working_scale(std::slice::from_ref(&view), 10), 1, "an empty mask");
        for (y, x) in (100..130).flat_map(|y| (50..60).map(move |x| (y, x))) {
            view.mask[y * w + x] = 255;
        }
        assert_eq!(body_span_px(&view.mask, view.camera.width), 30);
        let scale = |cap| working_scale(std::slice::from_ref(&view), cap);
        assert_eq!([scale(0), scale(30), scale(29), scale(15), scale(10), scale(9)], [1, 1, 2, 2, 3, 4]);
    }

    #[test]
    fn views_are_read_by_where_their_cameras_stand() {
        assert!((angle_from_trained(&view_round("x", 90.0), "side")).abs() < 1e-6);
        assert!((angle_from_trained(&view_round("x", -90.0), "side")).abs() < 1e-6, "the side from either side");
        assert!((angle_from_trained(&view_round("x", 20.0), "front") - 20.0).abs() < 1e-6);
        // Named views where they were trained; another name read by where it stands.
        assert_eq!(read(&[view_round("front", 0.0), view_round("side", 90.0)]), ["front", "side"]);
        let (reading, notes) = regression_views(&[view_round("left", 88.0), view_round("front", 0.0)]);
        assert_eq!(reading.iter().map(|v| v.name.as_str()).collect::<Vec<_>>(), ["front", "side"]);
        assert!(notes[0].contains("left view was regressed as the side view"), "{notes:?}");
        // A "side" camera 45° round, a back camera: the refinement's only.
        let (reading, notes) =
            regression_views(&[view_round("front", 0.0), view_round("side", 45.0), view_round("back", 180.0)]);
        assert_eq!(reading.len(), 1);
        assert!(notes.iter().any(|n| n.contains("45° round") && n.contains("refinement only")), "{notes:?}");
        assert!(notes.iter().any(|n| n.contains("back view joined the refinement only")), "{notes:?}");
        // Nothing close: both within 30° read; nothing within 30°: the named views.
        assert_eq!(read(&[view_round("front", 12.0), view_round("side", 100.0)]), ["front", "side"]);
        assert_eq!(read(&[view_round("front", 40.0)]), ["front"]);
        assert!(read(&[view_round("back", 180.0)]).is_empty());
    }
}
