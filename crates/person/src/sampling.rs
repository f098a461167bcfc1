//! Photo pixels resampled into the networks' inputs: a box-filtered pyramid of the
//! photo and bilinear sampling through an affine map, so a 12-MP photo shrunk to 224²
//! or 256² does not alias.

/// A borrowed RGB photo, `[H·W·3]` bytes, row-major, top row first.
#[derive(Clone, Copy, Debug)]
pub struct Rgb<'a> {
    pub data: &'a [u8],
    pub width: usize,
    pub height: usize,
}

/// One pyramid level: an RGB image `[h·w·3]` and how many photo pixels one of its
/// pixels spans (2^level).
#[derive(Debug)]
struct Level {
    data: Vec<u8>,
    width: usize,
    height: usize,
    scale: f32,
}

/// The photo and its 2×2 box-filtered halvings down to 64 px on the short side.
#[derive(Debug)]
pub struct Pyramid<'a> {
    photo: Rgb<'a>,
    levels: Vec<Level>,
}

/// A map from target pixel centres `(u + ½, v + ½)` to photo coordinates (pixels,
/// x right, y down): `p = origin + u·du + v·dv`, with `du`, `dv` the photo-space
/// steps of one target pixel along its axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Affine {
    pub origin: [f32; 2],
    pub du: [f32; 2],
    pub dv: [f32; 2],
}

impl Affine {
    /// The photo point of target pixel `(u, v)`'s centre.
    pub fn apply(&self, u: f32, v: f32) -> [f32; 2] {
        [
            self.origin[0] + (u + 0.5) * self.du[0] + (v + 0.5) * self.dv[0],
            self.origin[1] + (u + 0.5) * self.du[1] + (v + 0.5) * self.dv[1],
        ]
    }

    /// Photo pixels per target pixel (the longer step).
    fn step(&self) -> f32 {
        self.du[0].hypot(self.du[1]).max(self.dv[0].hypot(self.dv[1]))
    }
}

fn halve(src: &[u8], w: usize, h: usize) -> (Vec<u8>, usize, usize) {
    let (hw, hh) = (w / 2, h / 2);
    let mut out = vec![0u8; hw * hh * 3];
    for y in 0..hh {
        let (r0, r1) = (2 * y * w * 3, (2 * y + 1) * w * 3);
        for x in 0..hw {
            for c in 0..3 {
                let i = 2 * x * 3 + c;
                let sum = src[r0 + i] as u32 + src[r0 + i + 3] as u32 + src[r1 + i] as u32 + src[r1 + i + 3] as u32;
                out[(y * hw + x) * 3 + c] = ((sum + 2) / 4) as u8;
            }
        }
    }
    (out, hw, hh)
}

impl<'a> Pyramid<'a> {
    /// Builds the halvings of `photo` (`photo.data.len()` must be `3·w·h`).
    pub fn new(photo: Rgb<'a>) -> Self {
        let mut levels: Vec<Level> = Vec::new();
        loop {
            let (src, w, h, scale) = match levels.last() {
                Some(l) => (&l.data[..], l.width, l.height, l.scale),
                None => (photo.data, photo.width, photo.height, 1.0),
            };
            if w.min(h) < 128 {
                break;
            }
            let (data, width, height) = halve(src, w, h);
            levels.push(Level { data, width, height, scale: scale * 2.0 });
        }
        Self { photo, levels }
    }

    /// The coarsest image whose pixel spans at most `step` photo pixels.
    fn level_for(&self, step: f32) -> (&[u8], usize, usize, f32) {
        let mut best = (self.photo.data, self.photo.width, self.photo.height, 1.0);
        for l in &self.levels {
            if l.scale <= step {
                best = (&l.data[..], l.width, l.height, l.scale);
            }
        }
        best
    }

    /// A `side × side` RGB target sampled bilinearly through `map`, each channel
    /// mapped by `normalise` from [0, 255]; points outside the photo read black.
    /// Output `[side·side·3]`, row-major (NHWC without the batch).
    pub fn sample(&self, map: &Affine, side: usize, normalise: impl Fn(f32) -> f32) -> Vec<f32> {
        let (data, w, h, scale) = self.level_for(map.step());
        let mut out = Vec::with_capacity(side * side * 3);
        for v in 0..side {
            for u in 0..side {
                let [px, py] = map.apply(u as f32, v as f32);
                let rgb = bilinear(data, w, h, px / scale - 0.5, py / scale - 0.5);
                out.extend(rgb.iter().map(|&c| normalise(c)));
            }
        }
        out
    }
}

/// The RGB value at `(x, y)` (pixel centres at integers); black outside.
fn bilinear(data: &[u8], w: usize, h: usize, x: f32, y: f32) -> [f32; 3] {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let mut acc = [0.0f32; 3];
    for (dy, wy) in [(0, 1.0 - fy), (1, fy)] {
        for (dx, wx) in [(0, 1.0 - fx), (1, fx)] {
            let (xi, yi) = (x0 as i64 + dx, y0 as i64 + dy);
            if xi < 0 || yi < 0 || xi >= w as i64 || yi >= h as i64 {
                continue;
            }
            let i = (yi as usize * w + xi as usize) * 3;
            for c in 0..3 {
                acc[c] += wx * wy * data[i + c] as f32;
            }
        }
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_identity_map_reads_the_photo_back() {
        let data: Vec<u8> = (0..8 * 8 * 3).map(|i| (i * 7 % 251) as u8).collect();
        let photo = Rgb { data: &data, width: 8, height: 8 };
        let pyr = Pyramid::new(photo);
        let map = Affine { origin: [0.0, 0.0], du: [1.0, 0.0], dv: [0.0, 1.0] };
        let out = pyr.sample(&map, 8, |c| c);
        for (a, b) in out.iter().zip(&data) {
            assert!((a - *b as f32).abs() < 1e-3);
        }
    }

    #[test]
    fn a_shrink_reads_the_box_average() {
        let (w, h) = (256, 256);
        let data: Vec<u8> =
            (0..w * h).flat_map(|i| if (i % w + i / w) % 2 == 0 { [255u8; 3] } else { [0; 3] }).collect();
        let pyr = Pyramid::new(Rgb { data: &data, width: w, height: h });
        let map = Affine { origin: [0.0, 0.0], du: [8.0, 0.0], dv: [0.0, 8.0] };
        let out = pyr.sample(&map, 32, |c| c);
        // A checkerboard seen at 1/8 is mid grey, not black or white.
        let interior = &out[(5 * 32 + 5) * 3..(5 * 32 + 6) * 3];
        assert!(interior.iter().all(|c| (c - 127.5).abs() < 2.0), "{interior:?}");
    }
}
