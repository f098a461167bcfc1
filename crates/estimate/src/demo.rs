//! The demo's person: a body drawn from the SCAPE shape prior by a seed,
//! photographed front and side by the default rig against a textured background,
//! with the background plates — the pictures and cameras an estimate is given, and
//! the truth to compare it with.

use crate::cameras::{CameraSource, ViewInput};
use crate::pictures::Picture;
use crate::pictures::png;
use anyhow::Result;
use bodyshape_geometry::Mesh;
use bodyshape_measure::{DEFAULT_DENSITY_KG_PER_L, Measurements, measure_body};
use bodyshape_scape::ScapeModel;
use bodyshape_synth::render::{Background, Images, Layer, Lighting, background_image, render};
use bodyshape_synth::sample::{self, SampleParams, SamplerConfig};

/// A photographed person and the truth.
#[derive(Debug)]
pub struct DemoPerson {
    pub params: SampleParams,
    /// The body as photographed and standing (world frame, m).
    pub posed: Mesh,
    pub standard: Mesh,
    /// The standard body's measurements at the default density.
    pub truth: Measurements,
    /// Each view's rendered mask and photo.
    pub images: Vec<(String, Images)>,
    /// Per view the photo and its plate as PNG pictures (named `photo_<view>.png`,
    /// `plate_<view>.png`), with the camera file's rig: an estimate's inputs.
    pub inputs: Vec<ViewInput>,
    pub cameras: CameraSource,
}

/// The demo's person for `seed`, photographed by the default rig.
pub fn photographed(scape: &ScapeModel, seed: u64) -> Result<DemoPerson> {
    let params = sample::draw(scape, &SamplerConfig::default(), seed, 0);
    let posed = sample::body(scape, &params).mesh;
    let standard = sample::standard_body(scape, &params).mesh;
    let truth = measure_body(&standard, &scape.body, DEFAULT_DENSITY_KG_PER_L)?;
    let background = Background::Texture(seed);
    let mut images = Vec::new();
    let mut inputs = Vec::new();
    for (name, cam) in &params.rig.views {
        let img = render(&posed, cam, &[Layer::Mask, Layer::Photo], &Lighting::default(), background);
        let (w, h) = (cam.width, cam.height);
        let photo = img.photo.as_ref().map(|p| p.concat()).unwrap_or_default();
        let plate = background_image(background, w as usize, h as usize).concat();
        inputs.push(ViewInput {
            view: name.clone(),
            picture: Picture::from_bytes(
                format!("photo_{name}.png"),
                png(&photo, w, h, image::ExtendedColorType::Rgb8)?,
            ),
            plate: Some(Picture::from_bytes(
                format!("plate_{name}.png"),
                png(&plate, w, h, image::ExtendedColorType::Rgb8)?,
            )),
            person: None,
        });
        images.push((name.clone(), img));
    }
    let cameras = CameraSource::Calibrated { rig: params.rig.clone(), name: "cameras.json".into() };
    Ok(DemoPerson { params, posed, standard, truth, images, inputs, cameras })
}

/// Truth against estimate for twelve measurements (`truth` and `estimate` objects
/// with CONVENTIONS.md keys, as `result.json` has them), one line each.
pub fn comparison_table(truth: &serde_json::Value, result: &serde_json::Value) -> String {
    let mut table = format!("{:<20} {:>9} {:>9} {:>9}\n", "measurement", "truth", "estimate", "error");
    for (key, label, unit, scale) in [
        ("height_m", "height", "mm", 1e3),
        ("volume_l", "volume", "L", 1.0),
        ("mass_kg", "mass", "kg", 1.0),
        ("chest_circ_m", "chest girth", "mm", 1e3),
        ("waist_circ_m", "waist girth", "mm", 1e3),
        ("hip_circ_m", "hip girth", "mm", 1e3),
        ("neck_circ_m", "neck girth", "mm", 1e3),
        ("upper_arm_circ_m", "upper-arm girth", "mm", 1e3),
        ("thigh_circ_m", "thigh girth", "mm", 1e3),
        ("inseam_m", "inseam", "mm", 1e3),
        ("shoulder_breadth_m", "shoulder breadth", "mm", 1e3),
        ("arm_length_m", "arm length", "mm", 1e3),
    ] {
        if let (Some(t), Some(e)) = (truth[key].as_f64(), result[key].as_f64()) {
            table.push_str(&format!(
                "{label:<20} {:>9.1} {:>9.1} {:>+9.1} {unit}\n",
                t * scale,
                e * scale,
                (e - t) * scale
            ));
        }
    }
    table
}
