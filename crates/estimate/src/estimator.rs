//! The estimate a user asks for: pictures of one person and how their cameras are
//! known in, a fitted body with its measurements, uncertainty, per-view fit and
//! warnings out — or a refusal that says why.

use crate::cameras::{
    CameraSource, PLACED_AGAIN_FROM_M, PLACEMENT_ROUNDS, ViewInput, cameras_placed_by_body, person_box, pictures_rig,
    standing_height_m,
};
use crate::fitting::{FAILED_FIT_IOU, Fitted, MAX_BODY_SPAN_PX, MaskOffset, fit_views, mask_offset_warning};
use crate::models::Models;
use crate::pictures::{MaskSource, mask_from_photo, read_mask_or_segment};
use crate::tilt::searched_tilts;
use crate::uncertainty::{volume_per_mask_pixel_l, volume_sd};
use crate::views::side_reading_after_search;
use crate::views::{OTHER_SIDE_MARGIN, SIDE_RECHECK_IOU, choose_side_reading, side_camera_at_plus_x};
use crate::warning::{CameraTilt, Warning};
use anyhow::{Result, anyhow};
use bodyshape_body::Pose;
use bodyshape_fit::View;
use bodyshape_geometry::Mesh;
use bodyshape_measure::{DEFAULT_DENSITY_KG_PER_L, Measurements, measure_body};
use bodyshape_synth::Rig;
use bodyshape_synth::sample::{self, SampleParams};

/// How an estimate is made. The defaults are `bodyshape estimate`'s.
#[derive(Clone, Debug, PartialEq)]
pub struct EstimateOptions {
    /// Where the cameras come from.
    pub cameras: CameraSource,
    /// The tilt of estimated cameras (ignored for calibrated ones, refused with them
    /// where given).
    pub camera_tilt: CameraTilt,
    /// The person's height (m), if known: a regressor input, and β is conditioned on it.
    pub height_m: Option<f64>,
    /// Density (kg per litre) for mass = volume × density.
    pub density_kg_per_l: f64,
    /// Refine the regressor's answer against the pictures (false: regression only).
    pub refine: bool,
    /// Refine photos by their Canny edges and shading too, not their masks alone.
    pub photo_terms: bool,
    /// Return the estimate even where the fitted body matches a picture with IoU
    /// under [`FAILED_FIT_IOU`].
    pub allow_poor_fit: bool,
    /// How an even offset of the masks' outlines is treated.
    pub mask_offset: MaskOffset,
    /// The most pixels the body may span in the pictures the fit works on (0: full
    /// resolution); see [`crate::fitting::working_scale`].
    pub max_body_px: u32,
}

impl Default for EstimateOptions {
    fn default() -> Self {
        Self {
            cameras: CameraSource::Unknown,
            camera_tilt: CameraTilt::Auto,
            height_m: None,
            density_kg_per_l: DEFAULT_DENSITY_KG_PER_L,
            refine: true,
            photo_terms: false,
            allow_poor_fit: false,
            mask_offset: MaskOffset::Auto,
            max_body_px: MAX_BODY_SPAN_PX,
        }
    }
}

impl EstimateOptions {
    /// The density must be positive, the height (if given) an adult-to-child stature.
    pub fn check(&self) -> Result<(), EstimateError> {
        check_density_and_height(self.density_kg_per_l, self.height_m).map_err(EstimateError::Failed)
    }

    /// With a camera file, each of `views` must be one of its views (checked before
    /// any picture is read).
    pub fn check_views<'a>(&self, views: impl IntoIterator<Item = &'a str>) -> Result<(), EstimateError> {
        if let CameraSource::Calibrated { rig, name } = &self.cameras
            && let Some(missing) = views.into_iter().find(|v| !rig.views.iter().any(|(n, _)| n == v))
        {
            return Err(no_such_view(name, missing).into());
        }
        Ok(())
    }
}

/// The error for a view the cameras `cameras` do not have.
fn no_such_view(cameras: &str, view: &str) -> anyhow::Error {
    anyhow!("{cameras} has no view named '{view}'")
}

/// `density` (kg/L) must be positive, `height_m` (if given) within 0.8–2.5 m.
pub fn check_density_and_height(density: f64, height_m: Option<f64>) -> Result<()> {
    if !(density.is_finite() && density > 0.0) {
        anyhow::bail!("--density {density}: must be a positive number (kg per litre)");
    }
    if let Some(h) = height_m
        && !(h.is_finite() && (0.8..=2.5).contains(&h))
    {
        anyhow::bail!("--height-m {h}: expected a height in metres between 0.8 and 2.5");
    }
    Ok(())
}

/// Why no estimate was returned.
#[derive(Debug, thiserror::Error)]
pub enum EstimateError {
    /// The fitted body matches the `view` picture with IoU `iou` only (under
    /// [`FAILED_FIT_IOU`]): its measurements would be wrong. The message says what
    /// to check.
    #[error("{message}")]
    PoorFit { view: String, iou: f64, message: String },
    /// The pictures, cameras or models cannot be used, or the fit failed; the
    /// message and its causes name the picture or file.
    #[error(transparent)]
    Failed(#[from] anyhow::Error),
}

/// One view as fitted: its camera (as estimated, for uncalibrated pictures), the
/// mask the fit used (`[H·W]`, 255 body) and how well the fitted body covers it.
#[derive(Clone, Debug)]
pub struct FittedView {
    pub name: String,
    pub camera: bodyshape_synth::Camera,
    pub mask: Vec<u8>,
    /// Silhouette IoU of the fitted body against `mask`.
    pub iou: f64,
}

/// How the fit went, as `result.json`'s `fit` records it.
#[derive(Clone, Debug, PartialEq)]
pub struct FitSummary {
    pub refined: bool,
    pub photo_terms: bool,
    /// The regressor's method and setting label.
    pub regressor: String,
    pub setting: String,
    /// The views were regressed as their mirror image (a side camera at −x).
    pub regressed_mirrored: bool,
    /// The views were fitted at 1/k of their resolution (1: full).
    pub working_scale: u32,
    /// The outline offset taken out (px) and the one the check read, where checked.
    pub outline_offset_px: Option<(f64, Option<f64>)>,
    /// Seconds regressing and refining.
    pub regress_s: f64,
    pub refine_s: f64,
}

/// An estimated body: shape, pose, meshes, measurements and their uncertainty.
#[derive(Clone, Debug)]
pub struct Estimate {
    /// Measurements of the standard body (CONVENTIONS.md keys).
    pub measurements: Measurements,
    /// β `[K]` (conditioned on the height where it was given) and the fitted pose
    /// (its root turn included).
    pub beta: Vec<f64>,
    pub pose: Pose,
    /// The joints' names, in the pose's order.
    pub joint_names: Vec<String>,
    /// The fitted body as photographed (world frame, m) and standing in the
    /// measurement pose.
    pub mesh: Mesh,
    pub standard_mesh: Mesh,
    pub views: Vec<FittedView>,
    /// The cameras the fit used; `cameras_estimated`: estimated here, not given.
    pub rig: Rig,
    pub cameras_estimated: bool,
    /// Volume's standard deviation (L) under β's uncertainty (None without one).
    pub volume_sd_l: Option<f64>,
    /// Volume moved by one pixel of systematic mask error (L).
    pub volume_per_mask_pixel_l: f64,
    pub density_kg_per_l: f64,
    pub fit: FitSummary,
    /// Seconds for the whole estimate.
    pub total_s: f64,
    pub warnings: Vec<Warning>,
}

/// Makes estimates with one set of models.
#[derive(Debug)]
pub struct Estimator {
    models: Models,
}

impl Estimator {
    pub fn new(models: Models) -> Self {
        Self { models }
    }

    /// With the models embedded at build time.
    pub fn embedded() -> Result<Self, EstimateError> {
        Ok(Self::new(Models::embedded()?))
    }

    pub fn models(&self) -> &Models {
        &self.models
    }

    /// Estimates the body seen in `inputs` (at least one; `front` and `side` are
    /// the regressors' views, others join the refinement).
    pub fn estimate(&self, inputs: &[ViewInput], options: &EstimateOptions) -> Result<Estimate, EstimateError> {
        options.check()?;
        if inputs.is_empty() {
            return Err(anyhow!("no pictures: give a front (and side) picture").into());
        }
        let started = std::time::Instant::now();
        let mut warnings = Vec::new();
        let (source, tilt) = (&options.cameras, options.camera_tilt);
        let (mut rig, estimated) =
            pictures_rig(source, options.height_m, tilt, &inputs[0].picture, inputs, &mut warnings)?;
        let (mut views, segmented) = self.views(inputs, &rig, options, &mut warnings)?;
        let calibrated = matches!(options.cameras, CameraSource::Calibrated { .. });
        let (model, set) = (&self.models.scape, &self.models.regressors);
        if let Some((given, opposite)) = choose_side_reading(model, set, &mut views, options.height_m, calibrated)? {
            warnings.push(if calibrated {
                Warning::SideMisplaced { cameras: options.cameras.name(), given_iou: given, opposite_iou: opposite }
            } else {
                Warning::SideShowsRight { assumed_iou: given, opposite_iou: opposite }
            });
        }
        let from_photos = inputs.iter().any(|i| i.plate.is_some()) || !segmented.is_empty();
        let refine_options = options.mask_offset.refine_options(from_photos);
        let run =
            FitRun { estimator: self, options, refine: refine_options, segmented: !segmented.is_empty(), estimated };
        if let (CameraTilt::Auto, true, Some(h)) = (options.camera_tilt, estimated && options.refine, options.height_m)
        {
            let before = side_camera_at_plus_x(&views);
            warnings.extend(searched_tilts(model, set, h, &run.refine, options.max_body_px, &mut views));
            side_reading_after_search(before, side_camera_at_plus_x(&views), &mut warnings);
        }
        let (mut fitted, mut moved) = run.fit_placed(&mut views)?;
        // An uncalibrated side picture read from the wrong side fits poorly where the
        // regressor's starts could not tell (both read poorly): the other side is
        // fitted too, and the better kept.
        let worst = |f: &Fitted| f.iou.iter().map(|x| x.1).fold(1.0, f64::min);
        let side = views.iter().position(|v| v.name == "side");
        if let (true, Some(k)) = (!calibrated && options.refine && worst(&fitted) < SIDE_RECHECK_IOU, side) {
            let mut other = views.clone();
            other[k].camera = other[k].camera.opposite_side();
            if let Ok((other_fit, other_moved)) = run.fit_placed(&mut other)
                && worst(&other_fit) > worst(&fitted) + OTHER_SIDE_MARGIN
            {
                warnings
                    .retain(|w| !matches!(w, Warning::SideShowsRight { .. } | Warning::SideReadAfterTiltSearch { .. }));
                warnings.push(Warning::SideFittedBothSides {
                    worse_iou: worst(&fitted),
                    better_iou: worst(&other_fit),
                    at_plus_x: other[k].camera.position.x >= 0.0,
                });
                (fitted, moved, views) = (other_fit, other_moved, other);
            }
        }
        if !calibrated {
            for (name, camera) in &mut rig.views {
                if let Some(v) = views.iter().find(|v| &v.name == name) {
                    *camera = v.camera.clone();
                }
            }
        }
        if moved > PLACED_AGAIN_FROM_M {
            warnings.push(Warning::CamerasPlacedAgain { moved_m: moved });
        }
        let answer = Answer { fitted, views, rig, estimated, segmented, warnings };
        self.measured(answer, inputs, options, started)
    }

    /// The views of `inputs` with their cameras from `rig` and their masks (mask
    /// files, photos against their plates, or photos segmented automatically); also
    /// the (view, picture name) of those segmented automatically.
    fn views(
        &self,
        inputs: &[ViewInput],
        rig: &Rig,
        options: &EstimateOptions,
        warnings: &mut Vec<Warning>,
    ) -> Result<(Vec<View>, SegmentedViews)> {
        let cameras_name = options.cameras.name();
        let mut views = Vec::new();
        let mut segmented = Vec::new();
        for input in inputs {
            let name = input.view.as_str();
            let camera = rig
                .views
                .iter()
                .find(|v| v.0 == name)
                .map(|v| v.1.clone())
                .ok_or_else(|| no_such_view(&cameras_name, name))?;
            let (mask, is_photo) = match &input.plate {
                Some(plate) => {
                    let (mask, note) = mask_from_photo(&input.picture, plate, name, &camera)?;
                    warnings.extend(note);
                    (mask, true)
                }
                None => {
                    let (mask, source) =
                        read_mask_or_segment(&input.picture, name, &camera, Some(person_box(&camera)), input.person)?;
                    let is_segmented = matches!(source, MaskSource::Segmented { .. });
                    match source {
                        MaskSource::Mask(note) => warnings.extend(note),
                        MaskSource::Segmented { people, method } => {
                            segmented.push((name.to_string(), input.picture.name.clone()));
                            warnings.push(Warning::SegmentedAutomatically {
                                picture: input.picture.name.clone(),
                                view: name.to_string(),
                                people,
                                method,
                            });
                        }
                    }
                    (mask, is_segmented)
                }
            };
            let photo = match (options.photo_terms, is_photo) {
                (true, true) => {
                    let rgb = input.picture.decode(name, &camera)?.to_rgb8();
                    let pixels: Vec<[u8; 3]> = rgb.pixels().map(|p| p.0).collect();
                    Some(bodyshape_fit::photo_terms::intensity_of_rgb(&pixels))
                }
                (true, false) => {
                    warnings.push(Warning::PhotoTermsOnMask { picture: input.picture.name.clone() });
                    None
                }
                _ => None,
            };
            views.push(View { name: name.to_string(), camera, mask, photo });
        }
        Ok((views, segmented))
    }
}

/// (view, picture name) of each photo segmented automatically (no plate).
type SegmentedViews = Vec<(String, String)>;

/// What one estimate's fits share.
struct FitRun<'a> {
    estimator: &'a Estimator,
    options: &'a EstimateOptions,
    refine: bodyshape_fit::RefineOptions,
    /// Some view was segmented automatically: a failed fit says so.
    segmented: bool,
    /// The cameras were estimated (placed again from the fitted body).
    estimated: bool,
}

impl FitRun<'_> {
    fn fit(&self, views: &[View]) -> Result<Fitted> {
        let (models, o) = (&self.estimator.models, self.options);
        let refine = o.refine.then_some(&self.refine);
        fit_views(&models.scape, &models.regressors, views, o.height_m, refine, o.max_body_px).map_err(|e| {
            if self.segmented {
                e.context("the person was segmented automatically from a photo and the result looks wrong: give a background plate (--front-bg/--side-bg) or a mask")
            } else {
                e
            }
        })
    }

    /// The fit; where the cameras were estimated each from its own silhouette, they
    /// are placed again from the body both views fitted, so that they agree, and the
    /// body fitted once more. Also returns the largest move (m).
    fn fit_placed(&self, views: &mut [View]) -> Result<(Fitted, f64)> {
        let fitted = self.fit(views)?;
        let (true, Some(h)) = (self.estimated && views.len() >= 2 && self.options.refine, self.options.height_m) else {
            return Ok((fitted, 0.0));
        };
        let model = &self.estimator.models.scape;
        let (mut fitted, mut largest) = (fitted, 0.0f64);
        for _ in 0..PLACEMENT_ROUNDS {
            let moved = cameras_placed_by_body(views, &fitted.mesh, standing_height_m(model, &fitted), h);
            if moved <= PLACED_AGAIN_FROM_M {
                break;
            }
            largest = largest.max(moved);
            fitted = self.fit(views)?;
        }
        Ok((fitted, largest))
    }
}

/// The fit an estimate ends with, before it is measured.
struct Answer {
    fitted: Fitted,
    views: Vec<View>,
    rig: Rig,
    estimated: bool,
    segmented: SegmentedViews,
    warnings: Vec<Warning>,
}

impl Estimator {
    /// The fitted body measured standing, its uncertainty, and the refusal where it
    /// fits a view under [`FAILED_FIT_IOU`].
    fn measured(
        &self,
        answer: Answer,
        inputs: &[ViewInput],
        options: &EstimateOptions,
        started: std::time::Instant,
    ) -> Result<Estimate, EstimateError> {
        let model = &self.models.scape;
        let Answer { fitted, views, rig, estimated, segmented, mut warnings } = answer;
        let photo_views = views.iter().filter(|v| v.photo.is_some()).count();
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
        let params =
            SampleParams { index: 0, beta: Some(beta.clone()), phenotype: None, pose: pose.clone(), rig: sub_rig };
        if let Some(h) = options.height_m {
            match &self.models.regressors.height {
                Some(hm) => beta = hm.condition(model, &params, &beta, h),
                None => warnings.push(Warning::NoStatureModel),
            }
        }
        let params = SampleParams { beta: Some(beta.clone()), ..params };
        let standard = sample::standard_body(model, &params);
        let worst = iou.iter().min_by(|a, b| a.1.total_cmp(&b.1));
        let poor = worst.filter(|(_, v)| *v < FAILED_FIT_IOU && !options.allow_poor_fit);
        let m = match measure_body(&standard.mesh, &model.body, options.density_kg_per_l) {
            Ok(m) => m,
            Err(e) => match poor {
                Some((view, v)) => {
                    return Err(refusal(view, *v, inputs, &views, &segmented, offset_warning.as_ref(), warnings));
                }
                None => return Err(collapsed(inputs, &segmented, &e)),
            },
        };
        warnings.extend(m.warnings.iter().cloned().map(Warning::Measurement));
        let volume_sd_l = volume_sd(model, &params, &beta, &beta_covariance);
        if volume_sd_l.is_none() {
            warnings.push(Warning::NoShapeUncertainty);
        }
        let volume_per_pixel_l = volume_per_mask_pixel_l(&standard.mesh, &mesh, &views);
        if let Some((view, v)) = poor {
            return Err(refusal(view, *v, inputs, &views, &segmented, offset_warning.as_ref(), warnings));
        }
        for (view, v) in &iou {
            if *v < 0.95 {
                warnings.push(Warning::PoorMatch { view: view.clone(), iou: *v });
            }
        }
        let fitted_views = views
            .into_iter()
            .map(|v| {
                let iou = iou.iter().find(|(n, _)| *n == v.name).map_or(f64::NAN, |x| x.1);
                FittedView { name: v.name, camera: v.camera, mask: v.mask, iou }
            })
            .collect();
        Ok(Estimate {
            measurements: m,
            beta,
            pose,
            joint_names: model.body.skeleton.names.clone(),
            mesh,
            standard_mesh: standard.mesh,
            views: fitted_views,
            rig,
            cameras_estimated: estimated,
            volume_sd_l,
            volume_per_mask_pixel_l: volume_per_pixel_l,
            density_kg_per_l: options.density_kg_per_l,
            fit: FitSummary {
                refined: options.refine,
                photo_terms: options.refine && photo_views > 0,
                regressor,
                setting,
                regressed_mirrored: mirrored,
                working_scale,
                outline_offset_px,
                regress_s,
                refine_s,
            },
            total_s: started.elapsed().as_secs_f64(),
            warnings,
        })
    }
}

/// The refusal of a fit whose body collapsed (`e`: degenerate or inside out): it
/// names the pictures and the likely cause, never a measurement error.
fn collapsed(
    inputs: &[ViewInput],
    segmented: &[(String, String)],
    e: &bodyshape_measure::MeasureError,
) -> EstimateError {
    let pictures: Vec<&str> = inputs.iter().map(|i| i.picture.name.as_str()).collect();
    let cause = if segmented.is_empty() {
        "the masks most likely do not each hold one whole person, or the camera file does not match the pictures"
            .to_string()
    } else {
        let auto: Vec<&str> = segmented.iter().map(|(_, p)| p.as_str()).collect();
        format!(
            "{} segmented automatically, and a mask that lost or took in part of the person most likely misled the fit (a background plate segments more reliably)",
            auto.join(" and ")
        )
    };
    EstimateError::Failed(anyhow::anyhow!(
        "{}: the fit collapsed into a degenerate body ({e}), so nothing was measured or written: {cause}; the person must stand whole in every picture as in a measurement photo",
        pictures.join(", ")
    ))
}

/// The refusal of a fit that matches `view` with IoU `iou` only: what to check,
/// the automatically segmented pictures first, then the warnings that still hold.
fn refusal(
    view: &str,
    iou: f64,
    inputs: &[ViewInput],
    views: &[View],
    segmented: &[(String, String)],
    offset_warning: Option<&Warning>,
    mut warnings: Vec<Warning>,
) -> EstimateError {
    let picture = inputs.iter().find(|i| i.view == view).map_or(String::new(), |i| format!("{}: ", i.picture.name));
    // An outline offset read off a fit that has failed says nothing of the masks.
    warnings.retain(|w| Some(w) != offset_warning);
    // Nor can the masks segmented automatically be checked in an output that is not
    // written: they are named first, with how to see them.
    warnings.retain(|w| !matches!(w, Warning::SegmentedAutomatically { .. }));
    let segmentation = if segmented.is_empty() {
        String::new()
    } else {
        let pictures: Vec<&str> = segmented.iter().map(|(_, p)| p.as_str()).collect();
        let plates: Vec<String> = segmented.iter().map(|(n, _)| format!("--{n}-bg")).collect();
        let masks: Vec<String> = segmented.iter().map(|(n, _)| format!("mask_{n}.png")).collect();
        format!(
            "{} {} segmented automatically (no background plate), and a mask that lost or took in part of the person or of the background misleads the fit: --allow-poor-fit writes {} and the overlays to look at, and a background plate ({}) segments more reliably; otherwise ",
            pictures.join(" and "),
            if pictures.len() == 1 { "was" } else { "were" },
            masks.join(" and "),
            plates.join(", ")
        )
    };
    // A camera that cannot see where a person stands explains the misfit better than
    // the pose advice.
    for v in views {
        if let Err(e) = v.camera.faces_person() {
            warnings.insert(0, Warning::CameraMayBeWrong { view: v.name.clone(), problem: e.to_string() });
        }
    }
    let also: Vec<String> = warnings.iter().map(Warning::to_string).collect();
    let message = format!(
        "{picture}the fitted body matches the {view} mask with IoU {iou:.3} only (under {FAILED_FIT_IOU}), so its measurements would be wrong and none were written: {segmentation}the person must stand as in a measurement photo (upright, facing the front camera, arms away from the body, legs straight) and the camera file must match the pictures (--allow-poor-fit writes the result anyway){}",
        if also.is_empty() { String::new() } else { format!("; also: {}", also.join("; ")) }
    );
    EstimateError::PoorFit { view: view.to_string(), iou, message }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_collapsed_fit_names_its_photos_and_the_cause_not_a_measurement() {
        let input = |view: &str, name: &str| ViewInput {
            view: view.into(),
            picture: crate::Picture::from_bytes(name, Vec::new()),
            plate: None,
            person: None,
        };
        let inputs = [input("front", "me_front.jpg"), input("side", "me_side.jpg")];
        let e = bodyshape_measure::MeasureError::NonPositiveVolume(-6e-6);
        let segmented = [("front".to_string(), "me_front.jpg".to_string())];
        let message = collapsed(&inputs, &segmented, &e).to_string();
        assert!(message.starts_with("me_front.jpg, me_side.jpg: the fit collapsed"), "{message}");
        assert!(message.contains("segmented automatically") && message.contains("nothing was measured"), "{message}");
        let plain = collapsed(&inputs, &[], &e).to_string();
        assert!(plain.contains("camera file") && !plain.contains("segmented"), "{plain}");
    }
}
