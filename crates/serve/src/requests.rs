//! What each call's form asks for, read and checked before any work is queued: the
//! pictures (their sizes from their headers), the cameras and the options.

use crate::errors::ApiError;
use crate::form::Form;
use bodyshape_estimate::{CameraSource, EstimateOptions, Picture, ViewInput};

/// The form fields `/v1/estimate` reads (and `view_<name>`, `view_<name>_bg`).
pub const ESTIMATE_FIELDS: [&str; 8] =
    ["front", "front_bg", "side", "side_bg", "cameras", "height_m", "focal_px", "density"];

/// The cameras the form names: its camera file (`cameras`, JSON), a focal length,
/// or neither.
pub fn camera_source(form: &Form) -> Result<CameraSource, ApiError> {
    let focal = form.number("focal_px")?;
    match (form.text("cameras")?, focal) {
        (Some(_), Some(_)) => Err(ApiError::bad("give cameras or focal_px, not both")),
        (Some(text), None) => {
            let rig = bodyshape_camera::Rig::from_json_str(text).map_err(|e| ApiError::bad(format!("cameras: {e}")))?;
            Ok(CameraSource::Calibrated { rig, name: "the cameras field".into() })
        }
        (None, Some(f)) => Ok(CameraSource::FocalPx(f)),
        (None, None) => Ok(CameraSource::Unknown),
    }
}

/// The pictures of an estimate form: `front`, `side` and each `view_<name>`, with
/// their `_bg` plates.
pub fn view_inputs(form: &Form, max_pixels: u64) -> Result<Vec<ViewInput>, ApiError> {
    let mut names: Vec<String> = Vec::new();
    for f in &form.fields {
        let name = match f.name.as_str() {
            "front" | "side" => f.name.clone(),
            n => match n.strip_prefix("view_") {
                Some(v) if !v.ends_with("_bg") => v.to_string(),
                _ => continue,
            },
        };
        let valid = !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !valid || name == "front" && f.name != "front" || name == "side" && f.name != "side" {
            return Err(ApiError::bad(format!(
                "{}: a view name is letters, digits, '_' or '-', and not front or side",
                f.name
            )));
        }
        names.push(name);
    }
    for f in &form.fields {
        let plate_of = match f.name.as_str() {
            "front_bg" => Some("front".to_string()),
            "side_bg" => Some("side".to_string()),
            n => n.strip_prefix("view_").and_then(|v| v.strip_suffix("_bg")).map(str::to_string),
        };
        if let Some(view) = plate_of
            && !names.contains(&view)
        {
            return Err(ApiError::bad(format!("{}: a plate for the view '{view}', which has no picture", f.name)));
        }
    }
    if names.is_empty() {
        return Err(ApiError::bad("no pictures: give front (and side), or view_<name> for views of the cameras"));
    }
    names
        .into_iter()
        .map(|view| {
            let (field, plate) = match view.as_str() {
                "front" | "side" => (view.clone(), format!("{view}_bg")),
                v => (format!("view_{v}"), format!("view_{v}_bg")),
            };
            let picture =
                form.picture(&field, max_pixels)?.ok_or_else(|| ApiError::internal("a picture went missing"))?;
            Ok(ViewInput { view, picture, plate: form.picture(&plate, max_pixels)?, person: None })
        })
        .collect()
}

/// `bodyshape estimate`'s options from the form.
pub fn estimate_options(form: &Form) -> Result<EstimateOptions, ApiError> {
    let defaults = EstimateOptions::default();
    let options = EstimateOptions {
        cameras: camera_source(form)?,
        height_m: form.number("height_m")?,
        density_kg_per_l: form.number("density")?.unwrap_or(defaults.density_kg_per_l),
        ..defaults
    };
    check_height_and_density(options.height_m, options.density_kg_per_l)?;
    Ok(options)
}

/// `height_m` (if given) within 0.8–2.5 m, `density` positive (kg/L), as
/// `bodyshape estimate` asks, with the form's field names.
fn check_height_and_density(height_m: Option<f64>, density: f64) -> Result<(), ApiError> {
    if let Some(h) = height_m
        && !(0.8..=2.5).contains(&h)
    {
        return Err(ApiError::bad(format!("height_m {h}: expected a height in metres between 0.8 and 2.5")));
    }
    if !(density > 0.0 && density.is_finite()) {
        return Err(ApiError::bad(format!("density {density}: must be a positive number (kg per litre)")));
    }
    Ok(())
}

/// An estimate call's pictures and options, checked (the views against the camera
/// file's).
pub fn estimate_request(form: &Form, max_pixels: u64) -> Result<(Vec<ViewInput>, EstimateOptions), ApiError> {
    let inputs = view_inputs(form, max_pixels)?;
    let options = estimate_options(form)?;
    options.check_views(inputs.iter().map(|i| i.view.as_str())).map_err(|e| ApiError::bad(e.to_string()))?;
    Ok((inputs, options))
}

/// The form fields `/v1/reshape` reads.
pub const RESHAPE_FIELDS: [&str; 10] = [
    "photo",
    "mask",
    "view",
    "cameras",
    "focal_px",
    "height_m",
    "density",
    "delta_mass_kg",
    "delta_waist_m",
    "delta_height_m",
];

/// A reshape call, checked: the photo, its mask, the view, the edit and the options.
#[derive(Debug)]
pub struct ReshapeRequest {
    pub photo: Picture,
    pub mask: Option<Picture>,
    pub view: String,
    pub change: bodyshape_reshape::Change,
    pub options: bodyshape_reshape::ReshapeOptions,
}

/// A reshape call's photo, mask, view, edit and options from its form.
pub fn reshape_request(form: &Form, max_pixels: u64) -> Result<ReshapeRequest, ApiError> {
    let photo = form.picture("photo", max_pixels)?.ok_or_else(|| ApiError::bad("no photo: give the field photo"))?;
    let mask = form.picture("mask", max_pixels)?;
    let view = form.text("view")?.filter(|v| !v.is_empty()).unwrap_or("front").to_string();
    let change = bodyshape_reshape::Change {
        mass_kg: form.number("delta_mass_kg")?,
        height_m: form.number("delta_height_m")?,
        waist_m: form.number("delta_waist_m")?,
    };
    if change == bodyshape_reshape::Change::default() {
        return Err(ApiError::bad("nothing to change: give delta_mass_kg, delta_height_m and/or delta_waist_m"));
    }
    let defaults = bodyshape_reshape::ReshapeOptions::default();
    let options = bodyshape_reshape::ReshapeOptions {
        cameras: camera_source(form)?,
        height_m: form.number("height_m")?,
        density_kg_per_l: form.number("density")?.unwrap_or(defaults.density_kg_per_l),
        ..defaults
    };
    check_height_and_density(options.height_m, options.density_kg_per_l)?;
    Ok(ReshapeRequest { photo, mask, view, change, options })
}
