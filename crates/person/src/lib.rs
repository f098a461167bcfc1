//! People in photos, on CPU, in process: MediaPipe BlazePose (Apache-2.0; the ONNX
//! graphs under `assets/person/`, converted from the `mediapipe` 0.10.21 wheel by
//! `scripts/blazepose_to_onnx.py`) run by `tract`.
//!
//! [`PoseModels::find_people`] runs the person detector on the photo letterboxed to
//! 224², decodes its SSD anchors ([`anchors`], [`detect`]), crops each person's
//! rotated square at 256² and reads 33 keypoints and a person mask from it
//! ([`landmarks`]); [`choose::choose_person`] picks the person a fit should use.
//! Coordinates are photo pixels, x right, y down, pixel centres at `+½`.

pub mod anchors;
pub mod choose;
pub mod detect;
pub mod landmarks;
pub mod refine;
pub mod sampling;

use std::sync::Arc;

use tract_onnx::prelude::*;

pub use choose::{PersonError, choose_person};
pub use detect::{Detection, Roi};
pub use landmarks::{CropMask, Keypoint};
pub use sampling::Rgb;

/// At most this many detections, best first, get keypoints and a mask.
pub const MAX_PEOPLE: usize = 8;
/// A crop whose pose flag (the network's "a person is in this crop") is below this
/// holds nobody.
pub const MIN_POSE_FLAG: f32 = 0.5;
/// A detection whose crop is turned more than this from upright (rad, 30°) is also
/// read from the upright crop.
pub const UPRIGHT_RETRY_RAD: f32 = std::f32::consts::FRAC_PI_6;

/// The committed detector and landmark graphs, embedded at build time.
const DETECTOR_ONNX: &[u8] = include_bytes!("../../../assets/person/pose_detection.onnx");
const LANDMARK_ONNX: &[u8] = include_bytes!("../../../assets/person/pose_landmark_full.onnx");

type Plan = Arc<TypedRunnableModel>;

/// One person in a photo.
#[derive(Clone, Debug)]
pub struct Person {
    /// The detector's find.
    pub detection: Detection,
    /// The landmark network's pose flag, [0, 1].
    pub flag: f32,
    /// BlazePose's 33 keypoints ([`landmarks::index`]) then its 6 auxiliary points.
    pub keypoints: Vec<Keypoint>,
    /// The person mask over the crop.
    pub mask: CropMask,
}

/// Why the networks could not be run.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("the pose network {which} did not load: {message}")]
    Load { which: &'static str, message: String },
    #[error("the pose network {which} failed: {message}")]
    Run { which: &'static str, message: String },
}

/// The two BlazePose networks, ready to run (load once, use from any thread).
#[derive(Clone, Debug)]
pub struct PoseModels {
    detector: Plan,
    landmarks: Plan,
    anchors: Vec<anchors::Anchor>,
}

fn plan(which: &'static str, bytes: &[u8], side: usize) -> Result<Plan, ModelError> {
    let err = |e: TractError| ModelError::Load { which, message: format!("{e:#}") };
    tract_onnx::onnx()
        .model_for_read(&mut &bytes[..])
        .and_then(|m| m.with_input_fact(0, f32::fact([1, side, side, 3]).into()))
        .and_then(|m| m.into_optimized())
        .and_then(|m| m.into_runnable())
        .map_err(err)
}

/// Runs `plan` on one `[side·side·3]` NHWC input; its outputs as flat `f32` vectors.
fn run(which: &'static str, plan: &Plan, input: Vec<f32>, side: usize) -> Result<Vec<Vec<f32>>, ModelError> {
    let err = |e: TractError| ModelError::Run { which, message: format!("{e:#}") };
    let tensor = Tensor::from_shape(&[1, side, side, 3], &input).map_err(err)?;
    let outputs = plan.run(tvec!(tensor.into())).map_err(err)?;
    outputs.iter().map(|o| o.to_plain_array_view::<f32>().map(|a| a.iter().copied().collect()).map_err(err)).collect()
}

impl PoseModels {
    /// The committed networks.
    pub fn load() -> Result<Self, ModelError> {
        Ok(Self {
            detector: plan("pose_detection", DETECTOR_ONNX, anchors::DETECTOR_SIDE)?,
            landmarks: plan("pose_landmark_full", LANDMARK_ONNX, landmarks::LANDMARK_SIDE)?,
            anchors: anchors::ssd_anchors(),
        })
    }

    /// The people the detector finds in `photo`, best score first (at most
    /// [`MAX_PEOPLE`]), each with keypoints and a mask; crops whose pose flag is under
    /// [`MIN_POSE_FLAG`] are dropped, and so is a find whose landmarks are a better
    /// find's ([`same_person`]: two boxes on one person).
    pub fn find_people(&self, photo: Rgb<'_>) -> Result<Vec<Person>, ModelError> {
        let pyramid = sampling::Pyramid::new(photo);
        let detections = self.detect(&pyramid, photo.width, photo.height)?;
        let mut people: Vec<Person> = Vec::new();
        for detection in detections.into_iter().take(MAX_PEOPLE) {
            let roi = detection.roi();
            let mut person = self.landmarks(&pyramid, detection.clone(), roi)?;
            if roi.rotation.abs() > UPRIGHT_RETRY_RAD {
                // People are measured standing: a crop the detector turned far from
                // upright is read again upright, and the better reading kept.
                let upright = self.landmarks(&pyramid, detection, Roi { rotation: 0.0, ..roi })?;
                if upright.flag > person.flag {
                    person = upright;
                }
            }
            if person.flag >= MIN_POSE_FLAG && !people.iter().any(|p| same_person(p, &person)) {
                people.push(person);
            }
        }
        Ok(people)
    }

    /// The detector's finds in photo pixels, best first: on the whole photo
    /// letterboxed, else, where it finds nobody, on [`detect::windows`] of it.
    pub fn detect(&self, pyramid: &sampling::Pyramid<'_>, w: usize, h: usize) -> Result<Vec<Detection>, ModelError> {
        let found = self.detect_in(pyramid, &detect::letterbox(w, h))?;
        if !found.is_empty() {
            return Ok(found);
        }
        let mut found = Vec::new();
        for window in detect::windows(w, h) {
            found.extend(self.detect_in(pyramid, &window)?);
        }
        Ok(detect::merge(found))
    }

    /// The detector's finds in the square `window` lays over the photo (photo pixels).
    fn detect_in(
        &self,
        pyramid: &sampling::Pyramid<'_>,
        window: &sampling::Affine,
    ) -> Result<Vec<Detection>, ModelError> {
        let side = anchors::DETECTOR_SIDE;
        let input = pyramid.sample(window, side, |c| c / 127.5 - 1.0);
        let out = run("pose_detection", &self.detector, input, side)?;
        let found = detect::decode(&out[0], &out[1], &self.anchors);
        Ok(found.iter().map(|d| d.in_photo(window)).collect())
    }

    /// Keypoints and mask of the person `detection` found, read from the crop `roi`.
    fn landmarks(&self, pyramid: &sampling::Pyramid<'_>, detection: Detection, roi: Roi) -> Result<Person, ModelError> {
        let side = landmarks::LANDMARK_SIDE;
        let input = pyramid.sample(&roi.crop_map(side), side, |c| c / 255.0);
        let mut out = run("pose_landmark_full", &self.landmarks, input, side)?;
        let keypoints = landmarks::decode_points(&out[0], &roi);
        let flag = out[1].first().copied().unwrap_or(0.0);
        let mask = CropMask { logits: std::mem::take(&mut out[2]), roi };
        Ok(Person { detection, flag, keypoints, mask })
    }
}

/// Whether `a` and `b` are one person found twice: their hips' and their shoulders'
/// midpoints each within a tenth of `a`'s torso length (hips to shoulders) apart.
pub fn same_person(a: &Person, b: &Person) -> bool {
    use landmarks::index::{LEFT_HIP, LEFT_SHOULDER, RIGHT_HIP, RIGHT_SHOULDER};
    let mid = |p: &Person, i: usize, j: usize| {
        [(p.keypoints[i].x + p.keypoints[j].x) / 2.0, (p.keypoints[i].y + p.keypoints[j].y) / 2.0]
    };
    let dist = |p: [f32; 2], q: [f32; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
    let (hips_a, shoulders_a) = (mid(a, LEFT_HIP, RIGHT_HIP), mid(a, LEFT_SHOULDER, RIGHT_SHOULDER));
    let (hips_b, shoulders_b) = (mid(b, LEFT_HIP, RIGHT_HIP), mid(b, LEFT_SHOULDER, RIGHT_SHOULDER));
    let torso = dist(hips_a, shoulders_a).max(1.0);
    dist(hips_a, hips_b) < 0.1 * torso && dist(shoulders_a, shoulders_b) < 0.1 * torso
}
