//! Real photographs without people as the backgrounds of synthetic photos
//! (`eval --input photo --backgrounds DIR`): each view of a held-out body is pasted
//! over a seeded random crop, scale and mirror image of one of them, and placed off
//! centre in the frame, so segmentation is measured against clutter it never saw.

use anyhow::{Context, Result, bail};
use rand::{Rng, SeedableRng};
use std::path::Path;

/// Seed offset of the backdrop stream (which photo, which crop).
const BACKDROP_STREAM: u64 = 0x0062_6163_6B64;
/// Seed offset of the placement stream (where the person stands in the frame).
const PLACEMENT_STREAM: u64 = 0x0070_6C61_6365;
/// Backdrops are stored with their long side at most this (px): crops are sampled
/// down to a camera's frame, so more is never seen.
const MAX_SIDE_PX: u32 = 1600;
/// The smallest crop, as a fraction of the largest of the frame's aspect that fits.
const MIN_CROP_FRACTION: f64 = 0.3;
/// Pixels kept between the body and the frame's border when it is placed off centre.
const BORDER_MARGIN_PX: i64 = 4;

/// One backdrop photograph, RGB `[H·W·3]`.
#[derive(Clone, Debug)]
struct Backdrop {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

/// The backdrop photographs of a folder (its JPEG and PNG files, in name order).
#[derive(Clone, Debug)]
pub struct Backdrops {
    folder: String,
    photos: Vec<Backdrop>,
}

impl PartialEq for Backdrops {
    fn eq(&self, other: &Self) -> bool {
        self.folder == other.folder && self.photos.len() == other.photos.len()
    }
}

impl Backdrops {
    /// Reads every `.jpg`, `.jpeg` and `.png` of `dir` (not its subfolders); an error
    /// names the folder or the file that cannot be used.
    pub fn load(dir: &Path) -> Result<Self> {
        let mut paths: Vec<_> = std::fs::read_dir(dir)
            .with_context(|| format!("--backgrounds {}: cannot read the folder", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    let e = e.to_ascii_lowercase();
                    e == "jpg" || e == "jpeg" || e == "png"
                })
            })
            .collect();
        paths.sort();
        if paths.is_empty() {
            bail!("--backgrounds {}: the folder holds no JPEG or PNG photographs", dir.display());
        }
        let photos = paths
            .iter()
            .map(|p| {
                let img =
                    image::open(p).with_context(|| format!("--backgrounds: {}: not a readable image", p.display()))?;
                let (w, h) = (img.width(), img.height());
                let img = if w.max(h) > MAX_SIDE_PX {
                    img.resize(MAX_SIDE_PX, MAX_SIDE_PX, image::imageops::FilterType::Triangle)
                } else {
                    img
                };
                let rgb = img.to_rgb8();
                Ok(Backdrop { width: rgb.width() as usize, height: rgb.height() as usize, rgb: rgb.into_raw() })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { folder: dir.display().to_string(), photos })
    }

    /// How many photographs there are.
    pub fn len(&self) -> usize {
        self.photos.len()
    }

    /// Whether there are none (never, once loaded).
    pub fn is_empty(&self) -> bool {
        self.photos.is_empty()
    }

    /// The background of view `view` of sample `index` of dataset `seed`, `[h·w·3]`:
    /// a seeded photograph, mirrored or not, cropped at a seeded place and scale to
    /// the frame's aspect and sampled bilinearly to `w × h`.
    pub fn background(&self, seed: u64, index: u64, view: usize, w: usize, h: usize) -> Vec<u8> {
        let mut rng = bodyshape_synth::sample::sample_rng(seed ^ BACKDROP_STREAM, index * 16 + view as u64);
        let b = &self.photos[rng.random_range(0..self.photos.len())];
        let aspect = w as f64 / h as f64;
        let (max_w, max_h) = if b.width as f64 / b.height as f64 > aspect {
            (b.height as f64 * aspect, b.height as f64)
        } else {
            (b.width as f64, b.width as f64 / aspect)
        };
        let k = rng.random_range(MIN_CROP_FRACTION..=1.0);
        let (cw, ch) = (max_w * k, max_h * k);
        let x0 = rng.random_range(0.0..=(b.width as f64 - cw).max(0.0));
        let y0 = rng.random_range(0.0..=(b.height as f64 - ch).max(0.0));
        let mirrored = rng.random_bool(0.5);
        let mut out = vec![0u8; w * h * 3];
        for j in 0..h {
            for i in 0..w {
                let u = if mirrored { w - 1 - i } else { i };
                let x = x0 + (u as f64 + 0.5) * cw / w as f64 - 0.5;
                let y = y0 + (j as f64 + 0.5) * ch / h as f64 - 0.5;
                out[(j * w + i) * 3..][..3].copy_from_slice(&bilinear(b, x, y));
            }
        }
        out
    }
}

/// `b` at `(x, y)` (pixel centres at integers), clamped at its border.
fn bilinear(b: &Backdrop, x: f64, y: f64) -> [u8; 3] {
    let x = x.clamp(0.0, (b.width - 1) as f64);
    let y = y.clamp(0.0, (b.height - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(b.width - 1), (y0 + 1).min(b.height - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let at = |xx: usize, yy: usize, c: usize| b.rgb[(yy * b.width + xx) * 3 + c] as f64;
    [0, 1, 2].map(|c| {
        let top = at(x0, y0, c) * (1.0 - fx) + at(x1, y0, c) * fx;
        let bottom = at(x0, y1, c) * (1.0 - fx) + at(x1, y1, c) * fx;
        (top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8
    })
}

/// `photo` (`[h·w·3]`) over `background` where `mask` (`[h·w]`, > 127) is the body.
pub fn paste(photo: &[u8], mask: &[u8], background: &[u8]) -> Vec<u8> {
    let mut out = background.to_vec();
    for (k, &m) in mask.iter().enumerate() {
        if m > 127 {
            out[k * 3..k * 3 + 3].copy_from_slice(&photo[k * 3..k * 3 + 3]);
        }
    }
    out
}

/// A seeded shift `(dx, dy)` (px) of view `view` of sample `index` that moves the
/// body of `mask` (`[h·w]`) anywhere in the frame, up to `BORDER_MARGIN_PX` from its
/// border; `(0, 0)` when the body already leaves no room.
pub fn placement(mask: &[u8], w: usize, h: usize, seed: u64, index: u64, view: usize) -> (i64, i64) {
    let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0usize, 0usize);
    for (k, &m) in mask.iter().enumerate() {
        if m > 127 {
            let (x, y) = (k % w, k / w);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
        }
    }
    if x1 < x0 {
        return (0, 0);
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(
        bodyshape_synth::sample::sample_rng(seed ^ PLACEMENT_STREAM, index * 16 + view as u64).random(),
    );
    let mut range = |lo: usize, hi: usize, n: usize| {
        let (left, right) = (BORDER_MARGIN_PX - lo as i64, n as i64 - 1 - BORDER_MARGIN_PX - hi as i64);
        if left >= right { 0 } else { rng.random_range(left..=right) }
    };
    let dx = range(x0, x1, w);
    let dy = range(y0, y1, h);
    (dx, dy)
}

/// `img` (`[h·w·c]`) moved by `(dx, dy)` px, `fill` where nothing moved in.
pub fn shifted<T: Copy>(img: &[T], w: usize, h: usize, c: usize, (dx, dy): (i64, i64), fill: T) -> Vec<T> {
    let mut out = vec![fill; img.len()];
    for j in 0..h as i64 {
        let sj = j - dy;
        if sj < 0 || sj >= h as i64 {
            continue;
        }
        for i in 0..w as i64 {
            let si = i - dx;
            if si < 0 || si >= w as i64 {
                continue;
            }
            let (d, s) = (((j * w as i64 + i) as usize) * c, ((sj * w as i64 + si) as usize) * c);
            out[d..d + c].copy_from_slice(&img[s..s + c]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_placed_body_stays_inside_the_frame_and_moves() {
        let (w, h) = (40, 60);
        let mut mask = vec![0u8; w * h];
        for j in 10..50 {
            for i in 15..25 {
                mask[j * w + i] = 255;
            }
        }
        let mut moved = 0;
        for index in 0..50 {
            let (dx, dy) = placement(&mask, w, h, 3, index, 0);
            let m = shifted(&mask, w, h, 1, (dx, dy), 0);
            assert_eq!(m.iter().filter(|&&v| v > 127).count(), 400, "shift {dx},{dy} cut the body");
            moved += (dx != 0) as usize;
            for j in 0..h {
                for i in 0..w {
                    let inside_margin = (4..w - 4).contains(&i) && (4..h - 4).contains(&j);
                    assert!(m[j * w + i] == 0 || inside_margin, "body pixel at {i},{j} too near the border");
                }
            }
        }
        assert!(moved > 40, "only {moved} of 50 placements moved the body");
    }
}
