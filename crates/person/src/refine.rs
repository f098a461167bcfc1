//! The network's person mask refined at the photo's resolution along its outline:
//! in a band around the outline each pixel is labelled by the network's logit plus
//! the log-likelihood ratio of its colour under the person's and the surrounding
//! background's colour histograms (Guan et al. 2009 segment with such colour models),
//! then smoothed by a few sweeps of iterated conditional modes over its 8 neighbours.
//! Where the colours do not tell person from background the network decides.

use crate::landmarks::CropMask;
use crate::sampling::Rgb;

/// The band's half width as a fraction of the person's height in pixels, at least
/// [`MIN_BAND_PX`]: outline errors of the 256² network mask lie within it.
pub const BAND_FRACTION: f32 = 0.015;
/// The band's smallest half width (px).
pub const MIN_BAND_PX: f32 = 4.0;
/// The background's colours are taken from this many band widths outside the band.
const BACKGROUND_RING_BANDS: f32 = 4.0;
/// Weight of the network's logit against the colour log-likelihood ratio.
const NETWORK_WEIGHT: f32 = 0.6;
/// Weight of each agreeing minus disagreeing neighbour in the smoothing sweeps.
const NEIGHBOUR_WEIGHT: f32 = 0.35;
/// Smoothing sweeps.
const SWEEPS: usize = 2;
/// Colour histogram bins per channel (of 256 levels).
const BINS: usize = 16;

/// The person's mask over the photo (`[h·w]`, 255 the person): `mask`'s network
/// outline refined by colour within the band (see the module's doc). Pixels beyond
/// the band keep the network's label.
pub fn refined_mask(photo: Rgb<'_>, mask: &CropMask) -> Vec<u8> {
    let (w, h) = (photo.width, photo.height);
    let logits = mask.logits_over(w, h);
    let network: Vec<bool> = logits.iter().map(|&l| l > 0.0).collect();
    let Some([x0, y0, x1, y1]) = bounding_box(&network, w, h) else {
        return vec![0; w * h];
    };
    let band = (BAND_FRACTION * (y1 - y0) as f32).max(MIN_BAND_PX);
    let reach = band * (BACKGROUND_RING_BANDS + 1.0);
    let pad = reach.ceil() as usize + 1;
    let (bx0, by0, bx1, by1) = (x0.saturating_sub(pad), y0.saturating_sub(pad), (x1 + pad).min(w), (y1 + pad).min(h));
    let (bw, bh) = (bx1 - bx0, by1 - by0);
    let inside: Vec<bool> = (0..bw * bh).map(|k| network[(by0 + k / bw) * w + bx0 + k % bw]).collect();
    let distance = signed_distance(&inside, bw, bh);
    let colour = |k: usize| {
        let p = &photo.data[((by0 + k / bw) * w + bx0 + k % bw) * 3..][..3];
        (p[0] as usize * BINS / 256) * BINS * BINS + (p[1] as usize * BINS / 256) * BINS + p[2] as usize * BINS / 256
    };
    let (mut person, mut background) = (vec![1.0f32; BINS.pow(3)], vec![1.0f32; BINS.pow(3)]);
    for (k, &d) in distance.iter().enumerate() {
        if d < -band {
            person[colour(k)] += 1.0;
        } else if d > band && d <= reach {
            background[colour(k)] += 1.0;
        }
    }
    let (np, nb): (f32, f32) = (person.iter().sum(), background.iter().sum());
    let score: Vec<f32> = (0..bw * bh)
        .map(|k| {
            let l = logits[(by0 + k / bw) * w + bx0 + k % bw].clamp(-8.0, 8.0);
            if distance[k].abs() > band {
                return l;
            }
            let c = colour(k);
            (person[c] / np).ln() - (background[c] / nb).ln() + NETWORK_WEIGHT * l
        })
        .collect();
    let labels = smoothed(&score, &distance, band, bw, bh);
    let mut out = vec![0u8; w * h];
    for (k, &on) in labels.iter().enumerate() {
        if on {
            out[(by0 + k / bw) * w + bx0 + k % bw] = 255;
        }
    }
    out
}

/// `[x0, y0, x1, y1)` of the set pixels of `m` (`w × h`); None when none is set.
fn bounding_box(m: &[bool], w: usize, h: usize) -> Option<[usize; 4]> {
    let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
    for (k, _) in m.iter().enumerate().filter(|(_, v)| **v) {
        let (x, y) = (k % w, k / w);
        (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
    }
    (x1 > x0).then_some([x0, y0, x1, y1])
}

/// The labels of `score > 0`, smoothed: [`SWEEPS`] sweeps in which each band pixel
/// (`|distance| ≤ band`) takes the sign of its score plus [`NEIGHBOUR_WEIGHT`] per
/// 8-neighbour inside minus per neighbour outside.
fn smoothed(score: &[f32], distance: &[f32], band: f32, w: usize, h: usize) -> Vec<bool> {
    let mut labels: Vec<bool> = score.iter().map(|&s| s > 0.0).collect();
    for _ in 0..SWEEPS {
        let previous = labels.clone();
        for y in 1..h.saturating_sub(1) {
            for x in 1..w - 1 {
                let k = y * w + x;
                if distance[k].abs() > band {
                    continue;
                }
                let mut votes = 0i32;
                for (dx, dy) in [(-1i64, -1i64), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                    let n = ((y as i64 + dy) as usize) * w + (x as i64 + dx) as usize;
                    votes += if previous[n] { 1 } else { -1 };
                }
                labels[k] = score[k] + NEIGHBOUR_WEIGHT * votes as f32 > 0.0;
            }
        }
    }
    labels
}

/// The chamfer distance (px, 3-4 weights over 3) of each pixel of `inside`
/// (`w × h`) to the outline: negative inside, positive outside.
pub fn signed_distance(inside: &[bool], w: usize, h: usize) -> Vec<f32> {
    let to = |target: bool| chamfer(&inside.iter().map(|&v| v == target).collect::<Vec<_>>(), w, h);
    let (to_in, to_out) = (to(true), to(false));
    inside.iter().enumerate().map(|(k, &v)| if v { -to_out[k] } else { to_in[k] }).collect()
}

/// Chamfer distance (px) of each pixel to the nearest set pixel of `seed`; large
/// where none is set.
fn chamfer(seed: &[bool], w: usize, h: usize) -> Vec<f32> {
    const STRAIGHT: f32 = 1.0;
    const DIAGONAL: f32 = 4.0 / 3.0;
    let far = (w + h) as f32 * 2.0;
    let mut d: Vec<f32> = seed.iter().map(|&s| if s { 0.0 } else { far }).collect();
    for y in 0..h {
        for x in 0..w {
            let k = y * w + x;
            let mut v = d[k];
            if x > 0 {
                v = v.min(d[k - 1] + STRAIGHT);
            }
            if y > 0 {
                v = v.min(d[k - w] + STRAIGHT);
                if x > 0 {
                    v = v.min(d[k - w - 1] + DIAGONAL);
                }
                if x + 1 < w {
                    v = v.min(d[k - w + 1] + DIAGONAL);
                }
            }
            d[k] = v;
        }
    }
    for y in (0..h).rev() {
        for x in (0..w).rev() {
            let k = y * w + x;
            let mut v = d[k];
            if x + 1 < w {
                v = v.min(d[k + 1] + STRAIGHT);
            }
            if y + 1 < h {
                v = v.min(d[k + w] + STRAIGHT);
                if x + 1 < w {
                    v = v.min(d[k + w + 1] + DIAGONAL);
                }
                if x > 0 {
                    v = v.min(d[k + w - 1] + DIAGONAL);
                }
            }
            d[k] = v;
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::Roi;
    use crate::landmarks::LANDMARK_SIDE;

    #[test]
    fn the_chamfer_distance_is_near_euclidean() {
        let (w, h) = (41, 41);
        let inside: Vec<bool> = (0..w * h).map(|k| k == 20 * w + 20).collect();
        let d = signed_distance(&inside, w, h);
        assert_eq!(d[20 * w + 20], -1.0);
        assert_eq!(d[20 * w + 30], 10.0);
        let diag = d[30 * w + 30];
        assert!((diag - 200f32.sqrt()).abs() < 1.5, "{diag}");
    }

    /// A person-coloured rectangle on a two-coloured background, the network's mask
    /// of it offset by 3 px: the refined mask finds the rectangle's true edge.
    #[test]
    fn a_misplaced_outline_moves_to_the_colour_edge() {
        let (w, h) = (300, 300);
        let inside = |x: usize, y: usize| (100..200).contains(&x) && (40..260).contains(&y);
        let rgb: Vec<u8> = (0..w * h)
            .flat_map(|k| {
                let (x, y) = (k % w, k / w);
                if inside(x, y) {
                    [180, 120, 90]
                } else if (x / 20 + y / 20) % 2 == 0 {
                    [40, 90, 200]
                } else {
                    [30, 160, 40]
                }
            })
            .collect();
        // The network's logit: positive within the rectangle shifted 3 px right.
        let n = LANDMARK_SIDE;
        let roi = Roi { center: [150.0, 150.0], side: 300.0, rotation: 0.0 };
        let logits = (0..n * n)
            .map(|k| {
                let (x, y) = ((k % n) as f32 * 300.0 / n as f32, (k / n) as f32 * 300.0 / n as f32);
                if (103.0..203.0).contains(&x) && (40.0..260.0).contains(&y) { 4.0 } else { -4.0 }
            })
            .collect();
        let mask = CropMask { logits, roi };
        let photo = Rgb { data: &rgb, width: w, height: h };
        let count_wrong = |m: &[u8]| (0..w * h).filter(|&k| (m[k] > 127) != inside(k % w, k / w)).count();
        let (before, after) = (count_wrong(&mask.mask(w, h)), count_wrong(&refined_mask(photo, &mask)));
        assert!(before > 1000, "the network mask is off by {before} pixels");
        assert!(after * 10 < before, "refined: {after} pixels wrong, network: {before}");
    }
}
