//! `reshape-eval`: synthetic photos fitted (as `reshape` fits them), each edited by
//! +10 kg, −10 kg and +5 cm, the warped person compared with direct renders of the
//! true body changed the same way.

use crate::photo::reshape_fitted;
use crate::{Change, EditError, body_in_photo, edit_shape};
use anyhow::{Context, Result};
use bodyshape_estimate::RegressorSet;
use bodyshape_estimate::fitting::fit_views;
use bodyshape_fit::View;
use bodyshape_measure::DEFAULT_DENSITY_KG_PER_L;
use bodyshape_scape::ScapeModel;
use bodyshape_synth::Rig;

/// How the synthetic photos of `reshape-eval` are made and fitted.
#[derive(Clone, Copy, Debug)]
pub struct EvalPhotos {
    pub refine: bool,
    pub mask_noise: bool,
    pub camera_jitter: bool,
    /// Whole pixels the fit's mask is grown (+) or shrunk (−) by.
    pub mask_bias: i32,
    pub mask_offset: bodyshape_estimate::MaskOffset,
    /// Fit and warp through a camera estimated from the mask, the true focal length
    /// and the true height (`reshape` without a camera file).
    pub estimated_camera: bool,
    /// The fit is given the true body's height.
    pub known_height: bool,
}

/// The acceptance changes: +10 kg, −10 kg, +5 cm.
pub fn eval_changes() -> Vec<(&'static str, Change)> {
    vec![
        ("+10 kg", Change { mass_kg: Some(10.0), ..Default::default() }),
        ("-10 kg", Change { mass_kg: Some(-10.0), ..Default::default() }),
        ("+5 cm", Change { height_m: Some(0.05), ..Default::default() }),
    ]
}

/// One photo's numbers for one change.
#[derive(Debug)]
pub struct CaseResult {
    pub index: u64,
    pub change: String,
    /// IoU of the warped person region with the direct render of the changed true body.
    pub iou: f64,
    /// The same for the unwarped photo (how much the change moves the outline).
    pub iou_unwarped: f64,
    /// IoU of the photo's true person region (the noise- and bias-free render),
    /// warped, with the direct render of the changed true body.
    pub iou_person: f64,
    /// The fitted body's mass before the change minus the true body's (kg).
    pub mass_before_error_kg: f64,
    /// How far the fit's camera stands from the true one (m; 0 where it was given).
    pub camera_error_m: f64,
    /// The outline offset taken out of the mask (px), where it was.
    pub mask_offset_px: Option<f64>,
    /// Mean |Δ grey| of background pixels farther than 30 px from both bodies.
    pub background_grey_change: f64,
    pub min_jacobian_det: f64,
    pub fit_iou: f64,
    pub fit_s: f64,
    pub warp_s: f64,
}

impl CaseResult {
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "index": self.index,
            "change": self.change,
            "iou": self.iou,
            "iou_unwarped": self.iou_unwarped,
            "iou_person": self.iou_person,
            "mass_before_error_kg": self.mass_before_error_kg,
            "camera_error_m": self.camera_error_m,
            "mask_offset_px": self.mask_offset_px,
            "background_grey_change": self.background_grey_change,
            "min_jacobian_det": self.min_jacobian_det,
            "fit_iou": self.fit_iou,
            "fit_s": self.fit_s,
            "warp_s": self.warp_s,
        })
    }
}

/// Renders synthetic photo `index` of `seed`, fits it, applies every change and
/// compares with direct renders of the truth changed the same way.
pub fn evaluate_photo(
    model: &ScapeModel,
    set: &RegressorSet,
    rig: &Rig,
    seed: u64,
    index: u64,
    how: EvalPhotos,
    skipped: &mut Vec<String>,
) -> Result<Vec<CaseResult>> {
    use bodyshape_synth::render::{Background, Layer, Lighting, render};
    use bodyshape_synth::sample::{self, SamplerConfig};
    let config = SamplerConfig { camera_jitter: how.camera_jitter, rig: rig.clone(), ..SamplerConfig::default() };
    let params = sample::draw(model, &config, seed, index);
    let camera = params.rig.views.iter().find(|v| v.0 == "front").context("the rig has no front view")?.1.clone();
    let truth = sample::body(model, &params).mesh;
    let images = render(
        &truth,
        &camera,
        &[Layer::Mask, Layer::Photo],
        &Lighting::default(),
        Background::Texture(seed.wrapping_mul(1_000_003).wrapping_add(index)),
    );
    let photo: Vec<u8> = images.photo.context("photo layer")?.into_iter().flatten().collect();
    let mask = if how.mask_noise || how.mask_bias != 0 {
        let mut rng = sample::sample_rng(seed ^ 0x006e_6f69_7365, index);
        let noise = bodyshape_synth::noise::MaskNoise {
            bias_px: how.mask_bias,
            ..if how.mask_noise {
                bodyshape_synth::noise::MaskNoise::default()
            } else {
                bodyshape_synth::noise::MaskNoise { boundary_px: 0, max_holes: 0, ..Default::default() }
            }
        };
        bodyshape_synth::noise::perturb_mask(&images.mask, camera.width, camera.height, &noise, &mut rng)
    } else {
        images.mask.clone()
    };
    let t = std::time::Instant::now();
    let options = how.mask_offset.refine_options(false);
    let height_m = (how.known_height || how.estimated_camera)
        .then(|| bodyshape_measure::measure_body(&truth, &model.body, DEFAULT_DENSITY_KG_PER_L).map(|m| m.height_m))
        .transpose()?;
    let fit_camera = match (how.estimated_camera, height_m) {
        (true, Some(h)) => {
            let level = bodyshape_estimate::cameras::level_camera("front", camera.width, camera.height, camera.fx)?;
            bodyshape_estimate::cameras::camera_placed_by_mask(&level, &mask, h, 0.0)
                .map_err(|e| anyhow::anyhow!("{e}"))?
        }
        _ => camera.clone(),
    };
    let mut views = vec![View { name: "front".into(), camera: fit_camera, mask: mask.clone(), photo: None }];
    if let (true, true, Some(h)) = (how.estimated_camera, how.refine, height_m) {
        let max_px = bodyshape_estimate::fitting::MAX_BODY_SPAN_PX;
        bodyshape_estimate::tilt::searched_tilts(model, set, h, &options, max_px, &mut views);
    }
    let fit_camera = views[0].camera.clone();
    let fitted = fit_views(
        model,
        set,
        &views,
        height_m,
        how.refine.then_some(&options),
        bodyshape_estimate::fitting::MAX_BODY_SPAN_PX,
    )?;
    let fit_s = t.elapsed().as_secs_f64();
    let beta_true = params.beta.clone().context("PCA sample without β")?;
    let (w, h) = (camera.width, camera.height);
    let mut out = Vec::new();
    for (label, change) in eval_changes() {
        // A body the change would take outside the semantic map's range is refused
        // (as the command refuses it): skipped and counted.
        let edit_true = match edit_shape(model, &beta_true, change, DEFAULT_DENSITY_KG_PER_L) {
            Err(EditError::OutOfRange { .. } | EditError::OutsidePrior { .. }) => {
                skipped.push(format!("{index} {label}"));
                continue;
            }
            other => other?,
        };
        let r = match reshape_fitted(model, &fitted, &fit_camera, &photo, &mask, change, DEFAULT_DENSITY_KG_PER_L) {
            Err(e)
                if matches!(
                    e.downcast_ref::<EditError>(),
                    Some(EditError::OutOfRange { .. } | EditError::OutsidePrior { .. })
                ) =>
            {
                skipped.push(format!("{index} {label} (fit)"));
                continue;
            }
            other => other?,
        };
        let changed_truth = body_in_photo(model, &truth, &beta_true, &edit_true.beta, &params.pose, 0.0);
        let direct = bodyshape_synth::raster::rasterise_mask(&changed_truth, &camera);
        let background = crate::warp::background_grey_change(&photo, &r.photo, &[&mask, &direct], w, h, 30.0);
        out.push(CaseResult {
            index,
            change: label.to_string(),
            iou: bodyshape_fit::iou(&r.mask, &direct),
            iou_unwarped: bodyshape_fit::iou(&mask, &direct),
            iou_person: bodyshape_fit::iou(&r.field.apply_mask(&images.mask)?, &direct),
            mass_before_error_kg: r.edit.before.mass_kg - edit_true.before.mass_kg,
            camera_error_m: (fit_camera.position - camera.position).norm(),
            mask_offset_px: fitted.outline_offset_px.map(|o| o.0),
            background_grey_change: background,
            min_jacobian_det: r.field.min_jacobian,
            fit_iou: fitted.iou.first().map_or(f64::NAN, |v| v.1),
            fit_s,
            warp_s: r.warp_s,
        });
    }
    Ok(out)
}
