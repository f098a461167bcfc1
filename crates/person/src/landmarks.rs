//! The landmark network's outputs decoded: BlazePose's 33 keypoints (plus its six
//! auxiliary points) and the person mask over the crop, both taken to the photo.

use crate::detect::Roi;

/// Crop side the landmark network reads, pixels.
pub const LANDMARK_SIDE: usize = 256;
/// Points the network outputs: 33 keypoints, then 6 auxiliary points.
pub const ALL_POINTS: usize = 39;
/// BlazePose's keypoints.
pub const KEYPOINTS: usize = 33;
/// Values per point: x, y (crop pixels), z, visibility and presence logits.
const VALUES_PER_POINT: usize = 5;
/// Auxiliary point: the hips' midpoint (alignment centre of the next crop).
pub const AUX_HIPS: usize = 33;
/// Auxiliary point: the whole-body circle's scale point.
pub const AUX_SCALE: usize = 34;

/// BlazePose's keypoint indices (the person's own left and right).
pub mod index {
    pub const NOSE: usize = 0;
    pub const LEFT_EYE: usize = 2;
    pub const RIGHT_EYE: usize = 5;
    pub const LEFT_EAR: usize = 7;
    pub const RIGHT_EAR: usize = 8;
    pub const LEFT_SHOULDER: usize = 11;
    pub const RIGHT_SHOULDER: usize = 12;
    pub const LEFT_ELBOW: usize = 13;
    pub const RIGHT_ELBOW: usize = 14;
    pub const LEFT_WRIST: usize = 15;
    pub const RIGHT_WRIST: usize = 16;
    pub const LEFT_HIP: usize = 23;
    pub const RIGHT_HIP: usize = 24;
    pub const LEFT_KNEE: usize = 25;
    pub const RIGHT_KNEE: usize = 26;
    pub const LEFT_ANKLE: usize = 27;
    pub const RIGHT_ANKLE: usize = 28;
    pub const LEFT_HEEL: usize = 29;
    pub const RIGHT_HEEL: usize = 30;
    pub const LEFT_FOOT: usize = 31;
    pub const RIGHT_FOOT: usize = 32;
}

/// One keypoint in photo pixels (x right, y down).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Keypoint {
    pub x: f32,
    pub y: f32,
    /// Relative depth, crop pixels (smaller is nearer the camera); rough.
    pub z: f32,
    /// How likely the point is visible (not occluded), [0, 1].
    pub visibility: f32,
    /// How likely the point lies inside the picture, [0, 1].
    pub presence: f32,
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// The network's `[39·5]` points, taken from `roi`'s crop to photo pixels.
pub fn decode_points(raw: &[f32], roi: &Roi) -> Vec<Keypoint> {
    let s = LANDMARK_SIDE as f32;
    (0..ALL_POINTS)
        .map(|i| {
            let r = &raw[i * VALUES_PER_POINT..(i + 1) * VALUES_PER_POINT];
            let [x, y] = roi.to_photo([r[0] / s, r[1] / s]);
            Keypoint { x, y, z: r[2], visibility: sigmoid(r[3]), presence: sigmoid(r[4]) }
        })
        .collect()
}

/// The logit given to photo pixels outside the landmark crop (surely not the person).
pub const OUTSIDE_LOGIT: f32 = -20.0;

/// The person mask's logits over a crop, `[256·256]` row-major, and the crop.
#[derive(Clone, Debug)]
pub struct CropMask {
    pub logits: Vec<f32>,
    pub roi: Roi,
}

impl CropMask {
    /// The mask's logit at photo point `(x, y)` (pixel centres at `+½`), bilinear over
    /// the crop's grid; `None` outside the crop.
    pub fn logit_at(&self, x: f32, y: f32) -> Option<f32> {
        let [u, v] = self.roi.from_photo([x, y]);
        let n = LANDMARK_SIDE as f32;
        self.grid_logit(u * n - 0.5, v * n - 0.5)
    }

    /// The logit at grid point `(gx, gy)` (cell centres at integers), bilinear; `None`
    /// more than half a cell outside the grid.
    fn grid_logit(&self, gx: f32, gy: f32) -> Option<f32> {
        let n = LANDMARK_SIDE as f32;
        if !(-0.5..=n - 0.5).contains(&gx) || !(-0.5..=n - 0.5).contains(&gy) {
            return None;
        }
        let (x0, y0) = (gx.floor().max(0.0), gy.floor().max(0.0));
        let (fx, fy) = ((gx - x0).clamp(0.0, 1.0), (gy - y0).clamp(0.0, 1.0));
        let side = LANDMARK_SIDE;
        let (x0, y0) = (x0 as usize, y0 as usize);
        let (x1, y1) = ((x0 + 1).min(side - 1), (y0 + 1).min(side - 1));
        let at = |x: usize, y: usize| self.logits[y * side + x];
        let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
        let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
        Some(top * (1.0 - fy) + bottom * fy)
    }

    /// The person's mask over a `w × h` photo, `[h·w]`: 255 where the bilinear logit
    /// is positive (probability over ½), 0 elsewhere and outside the crop.
    pub fn mask(&self, w: usize, h: usize) -> Vec<u8> {
        self.logits_over(w, h).iter().map(|&l| if l > 0.0 { 255 } else { 0 }).collect()
    }

    /// The bilinear logit at every pixel of a `w × h` photo, `[h·w]`,
    /// [`OUTSIDE_LOGIT`] outside the crop. Steps the crop's grid along each row, so a
    /// 12-MP photo costs one pass over the crop's box.
    pub fn logits_over(&self, w: usize, h: usize) -> Vec<f32> {
        let mut out = vec![OUTSIDE_LOGIT; w * h];
        let [x0, y0, x1, y1] = self.roi.bounds(w, h);
        let n = LANDMARK_SIDE as f32;
        let (s, c) = self.roi.rotation.sin_cos();
        let (dgx, dgy) = (c * n / self.roi.side, -s * n / self.roi.side);
        for y in y0..y1 {
            let [u, v] = self.roi.from_photo([x0 as f32 + 0.5, y as f32 + 0.5]);
            let (mut gx, mut gy) = (u * n - 0.5, v * n - 0.5);
            let row = &mut out[y * w..(y + 1) * w];
            for px in &mut row[x0..x1] {
                if let Some(l) = self.grid_logit(gx, gy) {
                    *px = l;
                }
                gx += dgx;
                gy += dgy;
            }
        }
        out
    }

    /// The person's probability at every pixel of a `w × h` photo, `[h·w]`, 0 outside
    /// the crop.
    pub fn probability(&self, w: usize, h: usize) -> Vec<f32> {
        let mut out = vec![0.0f32; w * h];
        let [x0, y0, x1, y1] = self.roi.bounds(w, h);
        for y in y0..y1 {
            for x in x0..x1 {
                if let Some(l) = self.logit_at(x as f32 + 0.5, y as f32 + 0.5) {
                    out[y * w + x] = sigmoid(l);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stepped_mask_matches_the_logit_pointwise() {
        let n = LANDMARK_SIDE;
        let logits =
            (0..n * n).map(|i| ((i % n) as f32 - 100.0) * 0.1 + ((i / n) as f32 - 128.0).abs() * -0.05).collect();
        let roi = Roi { center: [300.0, 250.0], side: 420.0, rotation: 0.3 };
        let m = CropMask { logits, roi };
        let (w, h) = (640, 480);
        let mask = m.mask(w, h);
        let mut differ = 0;
        for y in 0..h {
            for x in 0..w {
                let direct = m.logit_at(x as f32 + 0.5, y as f32 + 0.5).is_some_and(|l| l > 0.0);
                differ += (direct != (mask[y * w + x] == 255)) as usize;
            }
        }
        // Rounding of the stepped grid position may flip a pixel exactly on the edge.
        assert!(differ < 10, "{differ} pixels differ");
        assert!(mask.iter().filter(|&&p| p == 255).count() > 10_000);
    }
}
