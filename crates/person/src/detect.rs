//! The person detector's output decoded (MediaPipe's `TensorsToDetections` and
//! weighted non-maximum suppression, as its `pose_detection` graph configures them)
//! and each detection turned into the rotated square the landmark network reads
//! (`AlignmentPointsRects` and `RectTransformation` of its `pose_detection_to_roi`).

use crate::anchors::{Anchor, DETECTOR_SIDE};
use crate::sampling::Affine;

/// Values per anchor: box centre and size, then four keypoints (x, y each).
pub const VALUES_PER_ANCHOR: usize = 12;
/// Scores below this (after the sigmoid) are not people.
pub const MIN_SCORE: f32 = 0.5;
/// Detections overlapping the best one by more than this IoU are merged into it.
const SUPPRESSION_IOU: f32 = 0.3;
/// Raw scores are clipped to ±this before the sigmoid.
const SCORE_CLIP: f32 = 100.0;
/// The landmark crop's side over twice the hips-to-scale-point distance.
const ROI_SCALE: f32 = 1.25;

/// One person found by the detector, in photo pixels (x right, y down).
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Sigmoid score in [0, 1].
    pub score: f32,
    /// Box centre and size (the box covers the face and upper body, not the whole person).
    pub center: [f32; 2],
    pub size: [f32; 2],
    /// `[0]` the hips' midpoint, `[1]` a point whose distance from it is the radius of
    /// a circle around the whole body, `[2]` the shoulders' midpoint, `[3]` the same
    /// for the upper body.
    pub keypoints: [[f32; 2]; 4],
}

/// The rotated square a landmark crop covers, in photo pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Roi {
    pub center: [f32; 2],
    /// Side, pixels.
    pub side: f32,
    /// Clockwise rotation in the image (y down), radians; 0 for a person standing upright.
    pub rotation: f32,
}

/// The detector's square input laid over the photo: the photo centred in a square of
/// its longer side (black bars), scaled to 224².
pub fn letterbox(width: usize, height: usize) -> Affine {
    let side = width.max(height) as f32;
    window([(width as f32 - side) / 2.0, (height as f32 - side) / 2.0], side)
}

/// The detector's input laid over the square of `side` photo pixels at `origin`.
pub fn window(origin: [f32; 2], side: f32) -> Affine {
    let step = side / DETECTOR_SIDE as f32;
    Affine { origin, du: [step, 0.0], dv: [0.0, step] }
}

/// Squares of the photo's shorter side along its longer one, overlapping by half: the
/// windows searched again where the whole photo holds nobody the detector finds (a
/// person small in a tall or wide picture).
pub fn windows(width: usize, height: usize) -> Vec<Affine> {
    let (long, short) = (width.max(height) as f32, width.min(height) as f32);
    let count = ((long - short) / (short / 2.0)).ceil() as usize + 1;
    (0..count)
        .map(|k| {
            let along = if count == 1 { 0.0 } else { (long - short) * k as f32 / (count - 1) as f32 };
            let origin = if width >= height { [along, 0.0] } else { [0.0, along] };
            window(origin, short)
        })
        .collect()
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Decodes the detector's `[2254·12]` regressions and `[2254]` raw scores against
/// `anchors` into detections in the letterboxed input's normalised frame ([0, 1]²),
/// merged by weighted NMS, best first.
pub fn decode(raw: &[f32], scores: &[f32], anchors: &[Anchor]) -> Vec<Detection> {
    let s = DETECTOR_SIDE as f32;
    let mut found: Vec<Detection> = anchors
        .iter()
        .enumerate()
        .filter_map(|(i, a)| {
            let score = sigmoid(scores[i].clamp(-SCORE_CLIP, SCORE_CLIP));
            if score < MIN_SCORE {
                return None;
            }
            let r = &raw[i * VALUES_PER_ANCHOR..(i + 1) * VALUES_PER_ANCHOR];
            let point = |k: usize| [r[k] / s + a.x, r[k + 1] / s + a.y];
            Some(Detection {
                score,
                center: point(0),
                size: [r[2] / s, r[3] / s],
                keypoints: [point(4), point(6), point(8), point(10)],
            })
        })
        .collect();
    found.sort_by(|a, b| b.score.total_cmp(&a.score));
    weighted_nms(found)
}

/// Detections from several windows (photo pixels) merged: best first, overlapping
/// ones combined as [`decode`] combines an anchor's neighbours.
pub fn merge(mut found: Vec<Detection>) -> Vec<Detection> {
    found.sort_by(|a, b| b.score.total_cmp(&a.score));
    weighted_nms(found)
}

fn iou(a: &Detection, b: &Detection) -> f32 {
    let lo = |d: &Detection, k: usize| d.center[k] - d.size[k] / 2.0;
    let hi = |d: &Detection, k: usize| d.center[k] + d.size[k] / 2.0;
    let overlap = |k| (hi(a, k).min(hi(b, k)) - lo(a, k).max(lo(b, k))).max(0.0);
    let inter = overlap(0) * overlap(1);
    let union = a.size[0] * a.size[1] + b.size[0] * b.size[1] - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

/// MediaPipe's weighted NMS: the best remaining detection absorbs every other one it
/// overlaps by more than [`SUPPRESSION_IOU`]; its box and keypoints become their
/// score-weighted mean, its score stays the best one's. `sorted`: best first.
fn weighted_nms(mut sorted: Vec<Detection>) -> Vec<Detection> {
    let mut kept = Vec::new();
    while !sorted.is_empty() {
        let best = sorted[0].clone();
        let (group, rest): (Vec<Detection>, Vec<Detection>) =
            sorted.into_iter().partition(|d| iou(&best, d) > SUPPRESSION_IOU || *d == best);
        sorted = rest;
        let total: f32 = group.iter().map(|d| d.score).sum();
        let mean = |f: &dyn Fn(&Detection) -> f32| group.iter().map(|d| d.score * f(d)).sum::<f32>() / total;
        let mut merged = best.clone();
        for k in 0..2 {
            merged.center[k] = mean(&|d| d.center[k]);
            merged.size[k] = mean(&|d| d.size[k]);
            for p in 0..4 {
                merged.keypoints[p][k] = mean(&|d| d.keypoints[p][k]);
            }
        }
        kept.push(merged);
    }
    kept
}

impl Detection {
    /// This detection, from the normalised frame of the detector's input laid over the
    /// photo by `letterbox` ([`letterbox`], [`window`]) to photo pixels.
    pub fn in_photo(&self, letterbox: &Affine) -> Detection {
        let s = DETECTOR_SIDE as f32;
        let to_photo = |p: [f32; 2]| {
            let [x, y] = letterbox.apply(p[0] * s - 0.5, p[1] * s - 0.5);
            [x, y]
        };
        Detection {
            score: self.score,
            center: to_photo(self.center),
            size: [self.size[0] * s * letterbox.du[0], self.size[1] * s * letterbox.dv[1]],
            keypoints: self.keypoints.map(to_photo),
        }
    }

    /// The landmark crop for this detection (in photo pixels): centred on the hips,
    /// side 1.25 × the whole-body circle's diameter, turned so the hips-to-head
    /// direction points up.
    pub fn roi(&self) -> Roi {
        roi_from_alignment(self.keypoints[0], self.keypoints[1])
    }
}

/// The crop around `center` whose side is `2·ROI_SCALE·|scale_point − center|` and
/// whose rotation takes the direction `center → scale_point` to straight up (Eq. of
/// MediaPipe's `AlignmentPointsRects`, target angle 90°).
pub fn roi_from_alignment(center: [f32; 2], scale_point: [f32; 2]) -> Roi {
    let (dx, dy) = (scale_point[0] - center[0], scale_point[1] - center[1]);
    let rotation = normalise_angle(std::f32::consts::FRAC_PI_2 - (-dy).atan2(dx));
    Roi { center, side: 2.0 * dx.hypot(dy) * ROI_SCALE, rotation }
}

fn normalise_angle(a: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    a - tau * ((a + std::f32::consts::PI) / tau).floor()
}

impl Roi {
    /// The map from a `side_px × side_px` crop's pixels to photo pixels.
    pub fn crop_map(&self, side_px: usize) -> Affine {
        let (s, c) = self.rotation.sin_cos();
        let step = self.side / side_px as f32;
        let du = [c * step, s * step];
        let dv = [-s * step, c * step];
        let half = self.side / 2.0;
        let origin = [self.center[0] - c * half + s * half, self.center[1] - s * half - c * half];
        Affine { origin, du, dv }
    }

    /// A point of the crop in its normalised frame ([0, 1]², y down) to photo pixels.
    pub fn to_photo(&self, p: [f32; 2]) -> [f32; 2] {
        let (s, c) = self.rotation.sin_cos();
        let (x, y) = ((p[0] - 0.5) * self.side, (p[1] - 0.5) * self.side);
        [self.center[0] + c * x - s * y, self.center[1] + s * x + c * y]
    }

    /// A photo point to the crop's normalised frame (the inverse of [`Roi::to_photo`]).
    pub fn from_photo(&self, p: [f32; 2]) -> [f32; 2] {
        let (s, c) = self.rotation.sin_cos();
        let (x, y) = (p[0] - self.center[0], p[1] - self.center[1]);
        [(c * x + s * y) / self.side + 0.5, (-s * x + c * y) / self.side + 0.5]
    }

    /// The photo-pixel box `[x0, y0, x1, y1)` the crop covers, clipped to `w × h`.
    pub fn bounds(&self, w: usize, h: usize) -> [usize; 4] {
        let corners = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]].map(|p| self.to_photo(p));
        let lo = |k: usize| corners.iter().map(|c| c[k]).fold(f32::INFINITY, f32::min);
        let hi = |k: usize| corners.iter().map(|c| c[k]).fold(f32::NEG_INFINITY, f32::max);
        let clip = |v: f32, n: usize| (v.max(0.0) as usize).min(n);
        [clip(lo(0).floor(), w), clip(lo(1).floor(), h), clip(hi(0).ceil(), w), clip(hi(1).ceil(), h)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_upright_person_gets_an_unturned_crop() {
        let roi = roi_from_alignment([100.0, 200.0], [100.0, 100.0]);
        assert!(roi.rotation.abs() < 1e-6);
        assert!((roi.side - 250.0).abs() < 1e-3);
        let m = roi.crop_map(256);
        let top_left = m.apply(-0.5, -0.5);
        assert!((top_left[0] + 25.0).abs() < 1e-3 && (top_left[1] - 75.0).abs() < 1e-3, "{top_left:?}");
    }

    #[test]
    fn crop_and_photo_frames_are_inverse() {
        let roi = roi_from_alignment([300.0, 200.0], [380.0, 150.0]);
        for p in [[0.1f32, 0.2], [0.9, 0.5], [0.5, 0.5]] {
            let q = roi.from_photo(roi.to_photo(p));
            assert!((q[0] - p[0]).abs() < 1e-5 && (q[1] - p[1]).abs() < 1e-5);
        }
        // The crop map and `to_photo` agree on a pixel centre.
        let m = roi.crop_map(256);
        let a = m.apply(10.0, 200.0);
        let b = roi.to_photo([10.5 / 256.0, 200.5 / 256.0]);
        assert!((a[0] - b[0]).abs() < 1e-2 && (a[1] - b[1]).abs() < 1e-2, "{a:?} {b:?}");
        // The direction to the scale point is "up" in the crop.
        let up = roi.from_photo([380.0, 150.0]);
        assert!((up[0] - 0.5).abs() < 1e-5 && up[1] < 0.5);
    }

    #[test]
    fn windows_cover_a_tall_photo_with_squares() {
        let w = windows(600, 1000);
        assert_eq!(w.len(), 3);
        assert_eq!(w[0].apply(-0.5, -0.5), [0.0, 0.0]);
        let last = w[2].apply(DETECTOR_SIDE as f32 - 0.5, DETECTOR_SIDE as f32 - 0.5);
        assert!((last[0] - 600.0).abs() < 1e-3 && (last[1] - 1000.0).abs() < 1e-3, "{last:?}");
        assert_eq!(windows(800, 800).len(), 1);
    }

    #[test]
    fn overlapping_detections_merge_by_score() {
        let d = |score: f32, x: f32| Detection { score, center: [x, 0.5], size: [0.2, 0.2], keypoints: [[x, 0.5]; 4] };
        let kept = weighted_nms(vec![d(0.9, 0.5), d(0.6, 0.52), d(0.8, 0.1)]);
        assert_eq!(kept.len(), 2);
        assert!((kept[0].center[0] - (0.9 * 0.5 + 0.6 * 0.52) / 1.5).abs() < 1e-6);
        assert_eq!(kept[0].score, 0.9);
        assert!((kept[1].center[0] - 0.1).abs() < 1e-6);
    }
}
