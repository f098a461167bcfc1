//! Mask noise, as real segmentations have it: the outline moved in or out by up to
//! one pixel (spatially correlated, so it reads as a wobbly edge, not salt and
//! pepper) and a few small holes inside the body; optionally a segmenter's bias (the
//! whole outline grown or shrunk by whole pixels).
//!
//! Every draw is a pure function of the rng it is given (seeded by the caller).

use rand::Rng;

/// How strong the noise is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaskNoise {
    /// Largest outline displacement (px, whole pixels; 0 = none).
    pub boundary_px: u32,
    /// Size of the cells of the smooth noise field that decides where the outline
    /// grows or shrinks (px).
    pub cell_px: f64,
    /// Most holes punched into the body (0 = none); each a disc of radius 1–2 px.
    pub max_holes: u32,
    /// The whole outline grown (> 0) or shrunk (< 0) by this many pixels before the
    /// random noise, as a segmenter that over- or under-segments does (0 = none).
    pub bias_px: i32,
}

impl Default for MaskNoise {
    /// ±1 px boundary noise on an 8 px correlation length and up to 4 small holes.
    fn default() -> Self {
        Self { boundary_px: 1, cell_px: 8.0, max_holes: 4, bias_px: 0 }
    }
}

/// A smooth field in [−1, 1] over a `width × height` image: uniform values on a
/// grid of `cell` px, bilinearly interpolated.
fn smooth_field(width: usize, height: usize, cell: f64, rng: &mut impl Rng) -> impl Fn(usize, usize) -> f64 {
    let gw = (width as f64 / cell).ceil() as usize + 2;
    let gh = (height as f64 / cell).ceil() as usize + 2;
    let grid: Vec<f64> = (0..gw * gh).map(|_| rng.random::<f64>() * 2.0 - 1.0).collect();
    move |i: usize, j: usize| {
        let (x, y) = (i as f64 / cell, j as f64 / cell);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (fx, fy) = (x - x0 as f64, y - y0 as f64);
        let g = |a: usize, b: usize| grid[b.min(gh - 1) * gw + a.min(gw - 1)];
        (1.0 - fy) * ((1.0 - fx) * g(x0, y0) + fx * g(x0 + 1, y0))
            + fy * ((1.0 - fx) * g(x0, y0 + 1) + fx * g(x0 + 1, y0 + 1))
    }
}

/// One pass of outline noise: where the field is above ⅓ the body grows by one
/// pixel, where it is below −⅓ it shrinks by one; elsewhere the outline stays.
fn perturb_outline_once(mask: &[u8], width: usize, height: usize, field: &dyn Fn(usize, usize) -> f64) -> Vec<u8> {
    let inside = |i: usize, j: usize| mask[j * width + i] > 127;
    let mut out = mask.to_vec();
    for j in 0..height {
        for i in 0..width {
            let me = inside(i, j);
            let mut differs = false;
            if i > 0 {
                differs |= inside(i - 1, j) != me;
            }
            if i + 1 < width {
                differs |= inside(i + 1, j) != me;
            }
            if j > 0 {
                differs |= inside(i, j - 1) != me;
            }
            if j + 1 < height {
                differs |= inside(i, j + 1) != me;
            }
            if !differs {
                continue;
            }
            let f = field(i, j);
            if me && f < -1.0 / 3.0 {
                out[j * width + i] = 0;
            } else if !me && f > 1.0 / 3.0 {
                out[j * width + i] = 255;
            }
        }
    }
    out
}

/// Punches up to `max_holes` discs of radius 1–2 px at random body pixels whose
/// 5 × 5 neighbourhood is all body (so a hole never opens the outline).
fn punch_holes(mask: &mut [u8], width: usize, height: usize, max_holes: u32, rng: &mut impl Rng) {
    let holes = rng.random_range(0..=max_holes);
    let body: Vec<usize> = (0..mask.len()).filter(|&k| mask[k] > 127).collect();
    if body.is_empty() {
        return;
    }
    for _ in 0..holes {
        for _attempt in 0..20 {
            let k = body[rng.random_range(0..body.len())];
            let (i, j) = ((k % width) as i64, (k / width) as i64);
            let interior = (-2..=2).all(|dj| {
                (-2..=2).all(|di| {
                    let (x, y) = (i + di, j + dj);
                    x >= 0
                        && y >= 0
                        && x < width as i64
                        && y < height as i64
                        && mask[(y as usize) * width + x as usize] > 127
                })
            });
            if !interior {
                continue;
            }
            let r: i64 = rng.random_range(1..=2);
            for dj in -r..=r {
                for di in -r..=r {
                    if di * di + dj * dj <= r * r {
                        mask[((j + dj) as usize) * width + (i + di) as usize] = 0;
                    }
                }
            }
            break;
        }
    }
}

/// `mask` (`width × height`, > 127 is body) grown (`grow`) or shrunk by one pixel:
/// every pixel with a 4-neighbour on the other side of the outline changes side.
fn grow_or_shrink_once(mask: &[u8], width: usize, height: usize, grow: bool) -> Vec<u8> {
    let flat = |_: usize, _: usize| if grow { 1.0 } else { -1.0 };
    perturb_outline_once(mask, width, height, &flat)
}

/// `mask` (`width × height`, > 127 is body) with [`MaskNoise`] applied: the bias
/// first (no random draws, so a biased dataset draws the same noise as an unbiased
/// one), then the outline noise, then the holes.
pub fn perturb_mask(mask: &[u8], width: u32, height: u32, noise: &MaskNoise, rng: &mut impl Rng) -> Vec<u8> {
    let (w, h) = (width as usize, height as usize);
    let mut out = mask.to_vec();
    for _ in 0..noise.bias_px.unsigned_abs() {
        out = grow_or_shrink_once(&out, w, h, noise.bias_px > 0);
    }
    for _ in 0..noise.boundary_px {
        let field = smooth_field(w, h, noise.cell_px, rng);
        out = perturb_outline_once(&out, w, h, &field);
    }
    punch_holes(&mut out, w, h, noise.max_holes, rng);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn disc(w: usize, h: usize, r: f64) -> Vec<u8> {
        (0..w * h)
            .map(|k| {
                let (x, y) = ((k % w) as f64 + 0.5 - w as f64 / 2.0, (k / w) as f64 + 0.5 - h as f64 / 2.0);
                if x * x + y * y <= r * r { 255 } else { 0 }
            })
            .collect()
    }

    #[test]
    fn noise_moves_the_outline_by_at_most_one_pixel_and_is_seeded() {
        let (w, h) = (120, 100);
        let clean = disc(w, h, 30.0);
        let noise = MaskNoise { max_holes: 0, ..MaskNoise::default() };
        let a = perturb_mask(&clean, w as u32, h as u32, &noise, &mut rand::rngs::StdRng::seed_from_u64(7));
        let b = perturb_mask(&clean, w as u32, h as u32, &noise, &mut rand::rngs::StdRng::seed_from_u64(7));
        assert_eq!(a, b, "same seed, same noise");
        let changed = a.iter().zip(&clean).filter(|(x, y)| x != y).count();
        assert!(changed > 20, "the outline moved somewhere ({changed} px)");
        // Every changed pixel lies within one pixel of the clean outline.
        for k in 0..w * h {
            if a[k] != clean[k] {
                let (x, y) = ((k % w) as f64 + 0.5 - 60.0, (k / w) as f64 + 0.5 - 50.0);
                let d = (x * x + y * y).sqrt() - 30.0;
                assert!(d.abs() < 1.8, "pixel {k} changed {d} px from the outline");
            }
        }
        let holed = perturb_mask(
            &clean,
            w as u32,
            h as u32,
            &MaskNoise { boundary_px: 0, max_holes: 4, ..MaskNoise::default() },
            &mut rand::rngs::StdRng::seed_from_u64(3),
        );
        assert!(holed.iter().zip(&clean).all(|(x, y)| x <= y), "holes only remove body pixels");
    }

    #[test]
    fn bias_grows_or_shrinks_the_whole_outline_by_whole_pixels() {
        let (w, h) = (120, 100);
        let clean = disc(w, h, 30.0);
        let area = |m: &[u8]| m.iter().filter(|&&p| p > 127).count() as f64;
        for bias in [-2i32, -1, 1, 2] {
            let noise = MaskNoise { boundary_px: 0, max_holes: 0, bias_px: bias, ..MaskNoise::default() };
            let m = perturb_mask(&clean, w as u32, h as u32, &noise, &mut rand::rngs::StdRng::seed_from_u64(1));
            // A 4-neighbour step moves a disc's outline by 1/√2..1 px, so its area by
            // between 2πr/√2 and 2πr per step.
            let grown = area(&m) - area(&clean);
            let per_px = 2.0 * std::f64::consts::PI * 30.0;
            let steps = f64::from(bias);
            assert!(
                grown * steps.signum() > 0.65 * per_px * steps.abs()
                    && grown * steps.signum() < 1.1 * per_px * steps.abs(),
                "bias {bias}: area changed by {grown} px"
            );
            for k in 0..w * h {
                if m[k] != clean[k] {
                    assert_eq!(m[k] > 127, bias > 0, "bias {bias}: pixel {k} moved the wrong way");
                    let (x, y) = ((k % w) as f64 + 0.5 - 60.0, (k / w) as f64 + 0.5 - 50.0);
                    let d = (x * x + y * y).sqrt() - 30.0;
                    assert!(
                        d.abs() < steps.abs() * 1.5 + 0.8,
                        "bias {bias}: pixel {k} changed {d} px from the outline"
                    );
                }
            }
        }
    }
}
