//! The call a user makes: a photo (and optionally the person's mask) and an edit in,
//! the warped photo out — the camera known, given by its focal length or read from
//! EXIF; the body fitted as `bodyshape estimate` fits one view; edited and warped.

use crate::edit::{Change, Edit, edit_shape};
use crate::placement::body_in_photo;
use crate::warp::{Field, WarpOptions, displacement_field};
use anyhow::{Context, Result};
use bodyshape_estimate::cameras::{person_box, pictures_rig};
use bodyshape_estimate::fitting::{MAX_BODY_SPAN_PX, fit_views, mask_offset_warning};
use bodyshape_estimate::people::person_in_photo;
use bodyshape_estimate::pictures::read_mask;
use bodyshape_estimate::{CameraSource, CameraTilt, Fitted, MaskOffset, Models, Picture, ViewInput, Warning};
use bodyshape_fit::View;
use bodyshape_scape::ScapeModel;
use bodyshape_synth::Camera;

/// What one edit of a fitted body did to its photo.
#[derive(Debug)]
pub struct Reshaped {
    /// The warped photo `[H·W·3]` RGB and the warped mask `[H·W]`.
    pub photo: Vec<u8>,
    pub mask: Vec<u8>,
    pub edit: Edit,
    pub field: Field,
    /// Seconds for the edited body, the field and the resampling.
    pub warp_s: f64,
}

/// Edits a fitted body by `change` (at `density`, kg/L) and warps the photo
/// `[H·W·3]` and its mask `[H·W]` (as `camera` sees them) to follow it.
pub fn reshape_fitted(
    model: &ScapeModel,
    fitted: &Fitted,
    camera: &Camera,
    photo: &[u8],
    mask: &[u8],
    change: Change,
    density: f64,
) -> Result<Reshaped> {
    let edit = edit_shape(model, &fitted.beta, change, density)?;
    let t = std::time::Instant::now();
    let edited_mesh = body_in_photo(model, &fitted.mesh, &fitted.beta, &edit.beta, &fitted.pose, fitted.turn);
    let field = displacement_field(&fitted.mesh, &edited_mesh, camera, &WarpOptions::default())?;
    let warped = field.apply(photo, 3)?;
    let warped_mask = field.apply_mask(mask)?;
    Ok(Reshaped { photo: warped, mask: warped_mask, edit, field, warp_s: t.elapsed().as_secs_f64() })
}

/// How a photo is reshaped. The defaults are `bodyshape reshape`'s.
#[derive(Clone, Debug, PartialEq)]
pub struct ReshapeOptions {
    pub cameras: CameraSource,
    pub camera_tilt: CameraTilt,
    pub height_m: Option<f64>,
    pub density_kg_per_l: f64,
    /// Refine the regressor's answer (false: regression only).
    pub refine: bool,
    pub mask_offset: MaskOffset,
    pub max_body_px: u32,
}

impl Default for ReshapeOptions {
    fn default() -> Self {
        Self {
            cameras: CameraSource::Unknown,
            camera_tilt: CameraTilt::Auto,
            height_m: None,
            density_kg_per_l: bodyshape_measure::DEFAULT_DENSITY_KG_PER_L,
            refine: true,
            mask_offset: MaskOffset::Auto,
            max_body_px: MAX_BODY_SPAN_PX,
        }
    }
}

/// A photo reshaped: the photo as read, the mask the fit used, the fit, its camera,
/// the edit and warp, and what the user should know.
#[derive(Debug)]
pub struct PhotoReshape {
    /// The photo `[H·W·3]` RGB as read and the person's mask `[H·W]`.
    pub photo: Vec<u8>,
    pub mask: Vec<u8>,
    pub camera: Camera,
    /// The camera was estimated (from a focal length and the height), not given.
    pub camera_estimated: bool,
    pub fitted: Fitted,
    pub reshaped: Reshaped,
    pub warnings: Vec<Warning>,
    /// How the mask was read (its notes), or that the person was segmented.
    pub notes: Vec<String>,
    /// Whether the fit was refined, and the density (kg/L) of the edit.
    pub refined: bool,
    pub density_kg_per_l: f64,
}

impl PhotoReshape {
    /// `reshape --json`'s document: the body before and after, the fit, the warp,
    /// the timing (`total_s`, s, the caller's) and the warnings.
    pub fn summary_json(&self, total_s: f64) -> serde_json::Value {
        let (fitted, r) = (&self.fitted, &self.reshaped);
        let iou = fitted.iou.first().map_or(f64::NAN, |v| v.1);
        let mut summary = serde_json::json!({
            "before": r.edit.before,
            "after": r.edit.after,
            "density_kg_per_l": self.density_kg_per_l,
            "fit": {
                "silhouette_iou": iou,
                "refined": self.refined,
                "regressor": fitted.regressor,
                "setting": fitted.setting,
                "camera": self.camera.to_json(),
                "camera_estimated": self.camera_estimated,
            },
            "warp": {
                "min_jacobian_det": r.field.min_jacobian,
                "constraints": r.field.constraints,
                "residual_rms_px": r.field.residual_rms_px,
                "smoothness": r.field.smoothness,
            },
            "timing_s": { "fit": fitted.regress_s + fitted.refine_s, "warp": r.warp_s, "total": total_s },
            "warnings": self.warnings.iter().map(ToString::to_string).collect::<Vec<_>>(),
        });
        if let Some((kept, seen)) = fitted.outline_offset_px {
            summary["fit"]["mask_offset_px"] = serde_json::json!(kept);
            if let Some(seen) = seen {
                summary["fit"]["mask_offset_seen_px"] = serde_json::json!(seen);
            }
        }
        summary
    }

    /// The photo and the reshaped photo side by side `[H·2W·3]` RGB.
    pub fn side_by_side(&self) -> Vec<u8> {
        let (a, b) = (&self.photo, &self.reshaped.photo);
        let row = 3 * self.camera.width as usize;
        (0..self.camera.height as usize)
            .flat_map(|y| a[y * row..(y + 1) * row].iter().chain(&b[y * row..(y + 1) * row]).copied())
            .collect()
    }
}

/// Reshapes the person in `photo` (seen as `view`, with their `mask` where given,
/// else segmented automatically) by `change`.
pub fn reshape_photo(
    models: &Models,
    view: &str,
    photo: &Picture,
    mask: Option<&Picture>,
    change: Change,
    options: &ReshapeOptions,
) -> Result<PhotoReshape> {
    let mut warnings = Vec::new();
    // An estimated camera is placed from the mask where one is given, else from the
    // person segmented from the photo; its focal length may come from the photo's EXIF.
    let input = ViewInput { view: view.to_string(), picture: mask.unwrap_or(photo).clone(), plate: None, person: None };
    let (rig, camera_estimated) = pictures_rig(
        &options.cameras,
        options.height_m,
        options.camera_tilt,
        photo,
        std::slice::from_ref(&input),
        &mut warnings,
    )?;
    let mut camera = rig
        .views
        .iter()
        .find(|v| v.0 == view)
        .map(|v| v.1.clone())
        .with_context(|| format!("{} has no view named '{view}'", options.cameras.name()))?;
    let rgb = photo.decode(view, &camera)?.to_rgb8().into_raw();
    let (person, notes) = person_mask(photo, mask.map(|_| &input.picture), view, &camera, &rgb)?;
    let (model, set) = (&models.scape, &models.regressors);
    let mut views = vec![View { name: view.to_string(), camera: camera.clone(), mask: person.clone(), photo: None }];
    let refine = options.mask_offset.refine_options(mask.is_none());
    if let (CameraTilt::Auto, true, Some(h)) =
        (options.camera_tilt, camera_estimated && options.refine, options.height_m)
    {
        warnings.extend(bodyshape_estimate::tilt::searched_tilts(
            model,
            set,
            h,
            &refine,
            options.max_body_px,
            &mut views,
        ));
        camera = views[0].camera.clone();
    }
    let mut fitted =
        fit_views(model, set, &views, options.height_m, options.refine.then_some(&refine), options.max_body_px)?;
    fitted.warnings.extend(mask_offset_warning(fitted.outline_offset_px));
    warnings.append(&mut fitted.warnings);
    let reshaped = reshape_fitted(model, &fitted, &camera, &rgb, &person, change, options.density_kg_per_l)?;
    Ok(PhotoReshape {
        photo: rgb,
        mask: person,
        camera,
        camera_estimated,
        fitted,
        reshaped,
        warnings,
        notes,
        refined: options.refine,
        density_kg_per_l: options.density_kg_per_l,
    })
}

/// The person's mask: the `mask` picture where given, else segmented from the photo
/// `rgb` (`[H·W·3]`); also what the user should be told about it.
fn person_mask(
    photo: &Picture,
    mask: Option<&Picture>,
    view: &str,
    camera: &Camera,
    rgb: &[u8],
) -> Result<(Vec<u8>, Vec<String>)> {
    if let Some(mask) = mask {
        let (m, note) = read_mask(mask, view, camera)?;
        return Ok((m, note.iter().map(ToString::to_string).collect()));
    }
    let (w, h) = (camera.width, camera.height);
    let found = person_in_photo(rgb, w, h, Some(person_box(camera)), photo.compression(), None)
        .with_context(|| format!("{} (segmented automatically; give the person's mask with --mask)", photo.name))?;
    Ok((found.mask, vec!["no --mask: the person was segmented from the photo automatically".to_string()]))
}
