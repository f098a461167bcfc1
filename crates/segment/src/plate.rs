//! Person masks from photos by background subtraction against a *background plate*
//! (the same camera's picture with nobody in front of it), as the original
//! image-based body-shape systems did: a pixel is the person where its colour
//! differs from the plate's by more than a threshold; a 3 × 3 majority vote removes
//! speckle; holes (enclosed background, e.g. skin as bright as the wall) are filled.
//! Along the outline a pixel is then the person where it is at least half covered
//! (`half_covered_outline`): a threshold on the colour difference alone takes a
//! pixel the outline barely crosses (anti-aliasing, a lens's blur, JPEG's chroma
//! blur), which grows the outline and so the volume. The result then goes through
//! [`bodyshape_features::contour::body_mask`]'s checks.

use crate::flood::BORDER_PX;
use crate::regions::*;
use bodyshape_features::contour::MaskError;

/// Colour difference (grey levels, largest over R, G, B) above which a pixel is
/// the person.
pub const DEFAULT_THRESHOLD: u8 = 30;

/// The person's mask (255 person, 0 background, `[H·W]`) in `photo` given `plate`,
/// both `[H·W·3]` RGB.
pub fn subtract_background(
    photo: &[u8],
    plate: &[u8],
    width: u32,
    height: u32,
    threshold: u8,
) -> Result<Vec<u8>, MaskError> {
    subtract_background_joined(photo, plate, width, height, threshold, threshold)
}

/// Lowest joining threshold of [`subtract_background_joined`] (grey levels).
pub const MIN_JOIN_THRESHOLD: u8 = 8;

/// [`subtract_background`] with hysteresis: pixels that differ from the plate by
/// more than `join` (≤ `threshold`) are the person too where they connect
/// (8-neighbours) to pixels that differ by more than `threshold`. For a person whose
/// skin comes close to the background's colour in places (a line of shading along
/// an arm), which would otherwise split the mask; a shadow the person casts on the
/// wall or floor joins it as well, so this is the fallback, not the rule.
pub fn subtract_background_joined(
    photo: &[u8],
    plate: &[u8],
    width: u32,
    height: u32,
    threshold: u8,
    join: u8,
) -> Result<Vec<u8>, MaskError> {
    let (w, h) = (width as usize, height as usize);
    if photo.len() != 3 * w * h || plate.len() != 3 * w * h {
        return Err(MaskError::Size { got: photo.len().min(plate.len()) / 3, width, height });
    }
    let difference: Vec<u8> = photo
        .chunks_exact(3)
        .zip(plate.chunks_exact(3))
        .map(|(p, q)| p.iter().zip(q).map(|(a, b)| a.abs_diff(*b)).max().unwrap_or(0))
        .collect();
    let mut raw: Vec<bool> = difference.iter().map(|&d| d > threshold).collect();
    let mut stack: Vec<usize> = (0..w * h).filter(|&k| raw[k]).collect();
    while let Some(k) = stack.pop() {
        let (i, j) = (k % w, k / w);
        for b in j.saturating_sub(1)..(j + 2).min(h) {
            for a in i.saturating_sub(1)..(i + 2).min(w) {
                let n = b * w + a;
                if !raw[n] && difference[n] > join {
                    raw[n] = true;
                    stack.push(n);
                }
            }
        }
    }
    // 3 × 3 majority (5 of 9), borders counted as background.
    let mut voted = vec![false; w * h];
    for j in 0..h {
        for i in 0..w {
            let mut n = 0;
            for b in j.saturating_sub(1)..(j + 2).min(h) {
                for a in i.saturating_sub(1)..(i + 2).min(w) {
                    n += usize::from(raw[b * w + a]);
                }
            }
            voted[j * w + i] = n >= 5;
        }
    }
    let person = half_covered_outline(&voted, photo, plate, w, h, join);
    // Fill holes: background not reachable from the image border is the person.
    Ok(filled(&person, w, h).iter().map(|&p| if p { 255 } else { 0 }).collect())
}

/// The joining threshold for [`subtract_background_joined`] on this pair: four
/// robust deviations of the photo's difference from its plate over the image
/// border ([`BORDER_PX`] wide; where the person should not be), at least
/// [`MIN_JOIN_THRESHOLD`] and at most `threshold`.
pub fn join_threshold(photo: &[u8], plate: &[u8], width: u32, height: u32, threshold: u8) -> u8 {
    let (w, h) = (width as usize, height as usize);
    let mut border: Vec<u8> = (0..w * h)
        .filter(|&k| {
            let (i, j) = (k % w, k / w);
            i < BORDER_PX || j < BORDER_PX || i + BORDER_PX >= w || j + BORDER_PX >= h
        })
        .filter(|&k| 3 * k + 3 <= photo.len().min(plate.len()))
        .map(|k| (0..3).map(|c| photo[3 * k + c].abs_diff(plate[3 * k + c])).max().unwrap_or(0))
        .collect();
    border.sort_unstable();
    let median = border.get(border.len() / 2).copied().map_or(0.0, f64::from);
    let join = (4.0 * median / 0.6745)
        .ceil()
        .clamp(f64::from(MIN_JOIN_THRESHOLD), f64::from(threshold.max(MIN_JOIN_THRESHOLD)));
    join as u8
}

/// Reach (px, Chebyshev) of [`half_covered_outline`]'s look for the person's own
/// colour round a pixel it decides.
pub(crate) const COVERAGE_REACH_PX: usize = 2;

/// `person` (`[H·W]`) with each pixel on either side of its outline (a 4-neighbour
/// differs) decided by its coverage: the photo's colour `p` is read as a mix
/// `α f + (1 − α) b` of the plate's `b` and the person's colour `f` next to it (the
/// mean of the person's inner pixels — all 8 neighbours the person — within
/// [`COVERAGE_REACH_PX`]), so `α = (p − b)·(f − b) / |f − b|²`, and the pixel is the
/// person where α ≥ ½: the rule a renderer's or camera's pixel-centre silhouette
/// follows. A pixel keeps its reading where no inner pixel is that near (a thin
/// part) or `f` is not clearly apart from the plate (by twice `threshold`).
pub(crate) fn half_covered_outline(
    person: &[bool],
    photo: &[u8],
    plate: &[u8],
    w: usize,
    h: usize,
    threshold: u8,
) -> Vec<bool> {
    let colour = |img: &[u8], k: usize| [0, 1, 2].map(|c| f64::from(img[3 * k + c]));
    let around = |k: usize, r: usize| {
        let (i, j) = (k % w, k / w);
        (j.saturating_sub(r)..(j + r + 1).min(h))
            .flat_map(move |b| (i.saturating_sub(r)..(i + r + 1).min(w)).map(move |a| b * w + a))
    };
    let inner = |k: usize| person[k] && around(k, 1).count() == 9 && around(k, 1).all(|n| person[n]);
    let on_outline = |k: usize| neighbours(k, w, h).any(|n| person[n] != person[k]);
    let contrast = (2.0 * f64::from(threshold)).powi(2);
    (0..w * h)
        .map(|k| {
            if !on_outline(k) {
                return person[k];
            }
            let (mut f, mut n) = ([0.0; 3], 0.0);
            for q in around(k, COVERAGE_REACH_PX).filter(|&q| inner(q)) {
                let c = colour(photo, q);
                (0..3).for_each(|i| f[i] += c[i]);
                n += 1.0;
            }
            if n == 0.0 {
                return person[k];
            }
            let (p, b) = (colour(photo, k), colour(plate, k));
            let fb: [f64; 3] = [0, 1, 2].map(|c| f[c] / n - b[c]);
            let norm = fb.iter().map(|x| x * x).sum::<f64>();
            if norm < contrast {
                return person[k];
            }
            (0..3).map(|c| (p[c] - b[c]) * fb[c]).sum::<f64>() / norm >= 0.5
        })
        .collect()
}
