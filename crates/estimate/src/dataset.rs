//! Held-out and training datasets rendered on the fly: seeded bodies drawn from a
//! family ([`SampleFamily`]), their masks (with seeded noise) or photos (segmented
//! automatically, optionally stored as JPEG), and the features the regressors read.

use crate::backdrops::{self, Backdrops};
use crate::starts::{ground_offset, rig_directions, seen_mirrored};
use anyhow::{Context, Result};
use bodyshape_features::extract::mask_features;
use bodyshape_scape::ScapeModel;
use bodyshape_synth::Rig;
use bodyshape_synth::noise::{MaskNoise, perturb_mask};
use bodyshape_synth::render::Layer;
use bodyshape_synth::sample::{self, SampleParams, SamplerConfig, ShapeSource};
use nalgebra::Vector3;
use rayon::prelude::*;
use std::sync::Arc;

/// Seed offset of the mask-noise stream, so noise is independent of the sample.
const NOISE_STREAM: u64 = 0x006E_6F69_7365;

/// One rendered sample as the learning stage sees it.
#[derive(Debug)]
pub struct Example {
    pub params: SampleParams,
    /// Features of every view of the rig, view by view.
    pub features: Vec<f32>,
    /// The first view's ground point, horizontal (m, y = 0): the root translation is
    /// regressed relative to it ([`crate::starts::targets`]).
    pub ground: Vector3<f64>,
    /// Seconds spent extracting the features.
    pub feature_seconds: f64,
    /// True when the rig sees the mirror image of the training rig ([`seen_mirrored`]):
    /// the features (and `ground`) are then of the mirrored views — cameras
    /// [`bodyshape_synth::Camera::mirrored`], masks flipped — as `estimate` reads them,
    /// and a regression from them is mirrored back ([`crate::starts::mirrored_targets`]).
    pub mirrored: bool,
}

/// What a dataset shows the estimate: rendered masks, or photos segmented
/// automatically ([`PhotoSettings`]).
#[derive(Clone, Debug, PartialEq)]
pub enum Pictures {
    Masks,
    Photos(PhotoSettings),
}

/// How a dataset's photos are made: lit by the default or a random light
/// ([`sample::lighting`]), stored as JPEG of a quality or not, over the synthetic
/// texture or over real photographs ([`Backdrops`], the body then placed off centre).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PhotoSettings {
    pub random_lighting: bool,
    pub jpeg_quality: Option<u8>,
    pub backdrops: Option<Arc<Backdrops>>,
}

/// How a dataset's bodies are drawn and stand (`synth::SamplerConfig`'s fields of
/// the same names, °).
#[derive(Clone, Copy, Debug)]
pub struct SampleFamily {
    pub shape: ShapeSource,
    pub arm_abduction_deg: (f64, f64),
    pub leg_abduction_deg: (f64, f64),
    pub one_leg_out: bool,
    pub wrist_turn_deg: f64,
}

/// Features of samples `0..n` of dataset `seed` in every view of `rig`, the masks
/// perturbed by `noise` (seeded by the sample) when given.
pub fn dataset(
    model: &ScapeModel,
    rig: &Rig,
    seed: u64,
    n: u64,
    noise: Option<MaskNoise>,
    camera_jitter: Option<sample::CameraJitter>,
    family: SampleFamily,
    pictures: Pictures,
) -> Result<Vec<Example>> {
    let photo = pictures != Pictures::Masks;
    let settings = match &pictures {
        Pictures::Photos(s) => s.clone(),
        Pictures::Masks => PhotoSettings::default(),
    };
    let config = SamplerConfig {
        rig: rig.clone(),
        camera_jitter: camera_jitter.is_some(),
        jitter: camera_jitter.unwrap_or_default(),
        random_lighting: settings.random_lighting,
        arm_abduction_deg: family.arm_abduction_deg,
        leg_abduction_deg: family.leg_abduction_deg,
        one_leg_out: family.one_leg_out,
        wrist_turn_deg: family.wrist_turn_deg,
        shape: family.shape,
        ..SamplerConfig::default()
    };
    let layers: &[Layer] = if photo { &[Layer::Mask, Layer::Photo] } else { &[Layer::Mask] };
    let progress = indicatif::ProgressBar::new(n).with_style(
        indicatif::ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} [{elapsed_precise}, eta {eta}]")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    progress.set_message(format!("rendering seed {seed}"));
    let out = sample::stream(model, &config, seed, 0..n, layers)
        .filter_map(|(mut params, mut images)| {
            let masks = if photo {
                if settings.backdrops.is_some() {
                    place_off_centre(&mut params, &mut images, seed);
                }
                match segmented_photos(&params, images, seed, &settings) {
                    Ok(photos) => photos.into_iter().map(|p| p.0).collect(),
                    Err(e) => {
                        progress.suspend(|| eprintln!("sample {}: {e:#} (left out)", params.index));
                        return None;
                    }
                }
            } else {
                with_noise(&params, images.into_iter().map(|(_, img)| img.mask).collect(), seed, noise.as_ref())
            };
            Some((params, masks))
        })
        .map(|(params, masks)| -> Result<Option<Example>> {
            let started = std::time::Instant::now();
            let mirrored = seen_mirrored(&rig_directions(&params.rig));
            let mirror_views: Vec<(bodyshape_synth::Camera, Vec<u8>)> = if mirrored {
                params
                    .rig
                    .views
                    .iter()
                    .zip(&masks)
                    .map(|((_, c), m)| {
                        (c.mirrored(), bodyshape_synth::camera::mirror_image_columns(m, c.width as usize))
                    })
                    .collect()
            } else {
                Vec::new()
            };
            let views: Vec<(&bodyshape_synth::Camera, &[u8])> = if mirrored {
                mirror_views.iter().map(|(c, m)| (c, m.as_slice())).collect()
            } else {
                params.rig.views.iter().zip(&masks).map(|((_, c), m)| (c, m.as_slice())).collect()
            };
            let f = match mask_features(&views) {
                Ok(f) => f,
                // An automatic segmentation that kept a wrong region (the legs lost
                // against the backdrop, say) is a failed segmentation, counted as one.
                Err(e) if photo => {
                    progress.suspend(|| eprintln!("sample {}: segmented mask unusable: {e} (left out)", params.index));
                    return Ok(None);
                }
                Err(e) => return Err(anyhow::Error::new(e).context(format!("sample {}", params.index))),
            };
            let feature_seconds = started.elapsed().as_secs_f64();
            progress.inc(1);
            let ground = ground_offset(&f);
            Ok(Some(Example { params, features: f.values, ground, feature_seconds, mirrored }))
        })
        .filter_map(Result::transpose)
        .collect::<Result<Vec<_>>>();
    progress.finish_and_clear();
    out
}

/// The masks of a sample (one per view of its rig) with the sample's seeded noise.
fn with_noise(params: &SampleParams, masks: Vec<Vec<u8>>, seed: u64, noise: Option<&MaskNoise>) -> Vec<Vec<u8>> {
    let Some(z) = noise else { return masks };
    let mut rng = sample::sample_rng(seed ^ NOISE_STREAM, params.index);
    params.rig.views.iter().zip(masks).map(|((_, c), m)| perturb_mask(&m, c.width, c.height, z, &mut rng)).collect()
}

/// The masks `dataset` made for a sample, rendered again (for refinement).
pub fn sample_masks(model: &ScapeModel, params: &SampleParams, seed: u64, noise: Option<&MaskNoise>) -> Vec<Vec<u8>> {
    let mesh = sample::body(model, params).mesh;
    let clean = params.rig.views.iter().map(|(_, c)| bodyshape_synth::raster::rasterise_mask(&mesh, c)).collect();
    with_noise(params, clean, seed, noise)
}

/// Moves the body of each view anywhere in its frame ([`backdrops::placement`]):
/// the rendered layers shifted and the camera's principal point with them, so the
/// sample's rig still photographs what its pictures show.
fn place_off_centre(params: &mut SampleParams, images: &mut [(String, bodyshape_synth::render::Images)], seed: u64) {
    for (v, ((_, camera), (_, img))) in params.rig.views.iter_mut().zip(images.iter_mut()).enumerate() {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let shift = backdrops::placement(&img.mask, w, h, seed, params.index, v);
        img.mask = backdrops::shifted(&img.mask, w, h, 1, shift, 0);
        img.photo = img.photo.as_ref().map(|p| backdrops::shifted(p, w, h, 1, shift, [0; 3]));
        camera.cx += shift.0 as f64;
        camera.cy += shift.1 as f64;
    }
}

/// Per view, the automatically segmented mask of the photo and its intensity: the
/// photo pasted over its backdrop when `settings` has them, stored as JPEG of
/// `settings.jpeg_quality` and decoded again ([`jpeg_round_trip`]) when given; an
/// error names the view that cannot be segmented into one plausible person.
fn segmented_photos(
    params: &SampleParams,
    images: Vec<(String, bodyshape_synth::render::Images)>,
    seed: u64,
    settings: &PhotoSettings,
) -> Result<Vec<(Vec<u8>, Vec<u8>)>> {
    params
        .rig
        .views
        .iter()
        .zip(images)
        .enumerate()
        .map(|(v, ((name, camera), (_, img)))| {
            let (w, h) = (camera.width, camera.height);
            let mut rendered: Vec<u8> = img.photo.context("the photo was not rendered")?.concat();
            if let Some(b) = &settings.backdrops {
                let background = b.background(seed, params.index, v, w as usize, h as usize);
                rendered = backdrops::paste(&rendered, &img.mask, &background);
            }
            let (rgb, compression) = match settings.jpeg_quality {
                Some(q) => (
                    jpeg_round_trip(&rendered, w, h, q).context("JPEG round trip")?,
                    bodyshape_segment::Compression::Lossy,
                ),
                None => (rendered, bodyshape_segment::Compression::Lossless),
            };
            let photo: Vec<[u8; 3]> = rgb.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            // Over a real photograph the person may stand anywhere: no box to flood from.
            let person_box = settings.backdrops.is_none().then(|| crate::cameras::person_box(camera));
            let mask = crate::people::person_in_photo(&rgb, w, h, person_box, compression, None)
                .with_context(|| format!("{name} photo"))?
                .mask;
            Ok((mask, bodyshape_fit::photo_terms::intensity_of_rgb(&photo)))
        })
        .collect()
}

/// An RGB picture (`[H·W·3]`, `w × h`) stored as JPEG of `quality` (the image
/// crate's encoder, 4:2:0 chroma) and decoded again; None if either step fails.
pub fn jpeg_round_trip(rgb: &[u8], w: u32, h: u32, quality: u8) -> Option<Vec<u8>> {
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, quality)
        .encode(rgb, w, h, image::ExtendedColorType::Rgb8)
        .ok()?;
    Some(image::load_from_memory(&jpeg).ok()?.to_rgb8().into_raw())
}

/// The photo inputs of one sample, rendered again (for refinement) as [`dataset`]
/// with photos made them (its rig already placed off centre): per view, the
/// segmented mask and the photo's intensity.
pub fn sample_photos(
    model: &ScapeModel,
    params: &SampleParams,
    seed: u64,
    settings: &PhotoSettings,
) -> Result<Vec<(Vec<u8>, Vec<u8>)>> {
    let mesh = sample::body(model, params).mesh;
    let config = SamplerConfig { random_lighting: settings.random_lighting, ..SamplerConfig::default() };
    let lighting = sample::lighting(&config, seed, params.index);
    let background = bodyshape_synth::render::Background::Texture(seed.wrapping_mul(31).wrapping_add(params.index));
    let images = params
        .rig
        .views
        .iter()
        .map(|(name, cam)| {
            let layers = [Layer::Mask, Layer::Photo];
            (name.clone(), bodyshape_synth::render::render(&mesh, cam, &layers, &lighting, background))
        })
        .collect();
    segmented_photos(params, images, seed, settings)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn training_bodies_turn_their_wrists_as_asked() {
        let model = bodyshape_testkit::scape();
        let rig = Rig::default_rig();
        let family = |wrist_turn_deg: f64| SampleFamily {
            shape: ShapeSource::Pca,
            arm_abduction_deg: (5.0, 90.0),
            leg_abduction_deg: (0.0, 10.0),
            one_leg_out: false,
            wrist_turn_deg,
        };
        let draw = |f: SampleFamily| dataset(model, &rig, 7, 3, None, None, f, Pictures::Masks).expect("dataset");
        let (held, turned) = (draw(family(0.0)), draw(family(20.0)));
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
