//! The person in a photo without a plate: BlazePose ([`bodyshape_person`]) finds the
//! people, the one to fit is chosen ([`choose_person`]), and their mask is taken at
//! the photo's resolution: the background flood's ([`segment::segment_person`])
//! where it agrees with the network's, which it outlines more exactly on a plain
//! background, else the network's own refined along its outline by colour
//! ([`bodyshape_person::refine`]).

use anyhow::{Result, anyhow};
use bodyshape_features::contour::body_mask;
use bodyshape_person::{Keypoint, PersonError, PoseModels, Rgb, choose_person};
use bodyshape_segment::{self as segment, Compression};
use std::sync::OnceLock;

/// The flood's mask is taken where its IoU with the network's is at least this.
pub const FLOOD_AGREES_IOU: f64 = 0.9;

/// The pose networks, loaded on first use and shared by every estimate.
pub fn pose_models() -> Result<&'static PoseModels> {
    static MODELS: OnceLock<Result<PoseModels, String>> = OnceLock::new();
    MODELS.get_or_init(|| PoseModels::load().map_err(|e| e.to_string())).as_ref().map_err(|e| anyhow!("{e}"))
}

/// Which segmentation gave a photo's mask.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaskMethod {
    /// The background flood, confirmed by the network's mask.
    Flood,
    /// The network's mask refined by colour (the flood missed the person or took
    /// more than them).
    Network,
}

/// The person chosen in a photo: their mask (`[H·W]`, 255 the person), keypoints
/// (photo pixels) and how many people were found.
#[derive(Clone, Debug)]
pub struct PhotoPerson {
    pub mask: Vec<u8>,
    pub keypoints: Vec<Keypoint>,
    pub people: usize,
    pub method: MaskMethod,
}

/// Intersection over union of two `[H·W]` masks (> 127 is the person).
pub fn mask_iou(a: &[u8], b: &[u8]) -> f64 {
    let (mut inter, mut union) = (0usize, 0usize);
    for (&x, &y) in a.iter().zip(b) {
        let (x, y) = (x > 127, y > 127);
        inter += (x && y) as usize;
        union += (x || y) as usize;
    }
    if union == 0 { 0.0 } else { inter as f64 / union as f64 }
}

/// The person to fit in `rgb` (`[H·W·3]`, `w × h`): `requested` as numbered left to
/// right from 1, else the tallest whole one. `person_box` and `compression` are the
/// flood's ([`segment::segment_person`]). Errors say what is wrong with the photo
/// (no person, nobody whole, two as tall, the mask unusable) without naming it.
pub fn person_in_photo(
    rgb: &[u8],
    w: u32,
    h: u32,
    person_box: Option<(usize, usize, usize, usize)>,
    compression: Compression,
    requested: Option<usize>,
) -> Result<PhotoPerson> {
    let (wu, hu) = (w as usize, h as usize);
    let people = pose_models()?.find_people(Rgb { data: rgb, width: wu, height: hu })?;
    let chosen = choose_person(&people, wu, hu, requested).map_err(|e| match e {
        PersonError::NoPerson => anyhow!("no person found"),
        other => anyhow!("{other}"),
    })?;
    let person = &people[chosen];
    let photo = Rgb { data: rgb, width: wu, height: hu };
    let network = body_mask(&bodyshape_person::refine::refined_mask(photo, &person.mask), w, h)
        .map_err(|e| anyhow!("the person's mask: {e}"))?;
    let flood = segment::segment_person(rgb, w, h, person_box, compression)
        .ok()
        .and_then(|raw| body_mask(&raw, w, h).ok())
        .filter(|f| mask_iou(f, &network) >= FLOOD_AGREES_IOU);
    let (mask, method) = match flood {
        Some(f) => (f, MaskMethod::Flood),
        None => (network, MaskMethod::Network),
    };
    Ok(PhotoPerson { mask, keypoints: person.keypoints.clone(), people: people.len(), method })
}
