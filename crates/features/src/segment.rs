//! Person masks from photos by background subtraction against a *background plate*
//! (the same camera's picture with nobody in front of it), as the original
//! image-based body-shape systems did: a pixel is the person where its colour
//! differs from the plate's by more than a threshold; a 3 × 3 majority vote removes
//! speckle; holes (enclosed background, e.g. skin as bright as the wall) are filled.
//! Along the outline a pixel is then the person where it is at least half covered
//! (`half_covered_outline`): a threshold on the colour difference alone takes a
//! pixel the outline barely crosses (anti-aliasing, a lens's blur, JPEG's chroma
//! blur), which grows the outline and so the volume. The result then goes through
//! [`crate::contour::body_mask`]'s checks.

use crate::contour::{BODY_FRACTION_MIN, MaskError};
use rayon::prelude::*;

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
const COVERAGE_REACH_PX: usize = 2;

/// `person` (`[H·W]`) with each pixel on either side of its outline (a 4-neighbour
/// differs) decided by its coverage: the photo's colour `p` is read as a mix
/// `α f + (1 − α) b` of the plate's `b` and the person's colour `f` next to it (the
/// mean of the person's inner pixels — all 8 neighbours the person — within
/// [`COVERAGE_REACH_PX`]), so `α = (p − b)·(f − b) / |f − b|²`, and the pixel is the
/// person where α ≥ ½: the rule a renderer's or camera's pixel-centre silhouette
/// follows. A pixel keeps its reading where no inner pixel is that near (a thin
/// part) or `f` is not clearly apart from the plate (by twice `threshold`).
fn half_covered_outline(person: &[bool], photo: &[u8], plate: &[u8], w: usize, h: usize, threshold: u8) -> Vec<bool> {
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

/// Width (px) of the image border that seeds the background in [`segment_person`].
pub const BORDER_PX: usize = 12;

/// Largest colour step (grey levels, per channel) between neighbouring pixels that the
/// background flood of [`segment_person`] crosses (raised to three noise deviations
/// on noisy pictures).
pub const SMOOTH_STEP: f64 = 4.0;

/// How the photo given to [`segment_person`] was stored.
///
/// JPEG's 8 × 8 blocks ring along a sharp outline: in a pocket of background
/// between an arm and the body, or between fingers, neighbouring pixels then differ
/// by 5–20 grey levels. The smooth backdrop far from the person compresses cleanly,
/// so the noise measured there does not call for a median. The flood then cannot
/// enter the pocket, and the pocket is filled as part of the person.
///
/// One 3 × 3 median pass takes the ringing out. A median can also smooth a
/// low-contrast outline into steps the flood crosses, so the person found through
/// it is kept only where it covers 90% (`MEDIAN_KEPT_SHARE`) of the person found in the
/// photo as it is; otherwise the latter stands.
///
/// Measured with `scripts/check_photo_backgrounds.sh N SEED jpeg:Q`: the renderer's
/// photo pairs saved by OpenCV at quality Q, two calibrated views, no plate. The
/// "before" column is the reading without the pass: for seed 77 the previous build
/// on the same files, for the others the same pixels (decoded by OpenCV) stored as
/// PNG. Each
/// cell gives the mean |volume error| (the worst), then the masks' IoU against the
/// renderer's, mean (min):
///
/// | pairs, quality | before | with the pass |
/// |---|---|---|
/// | 12 of seed 77, q95 | 0.53% (1.75), 0.992 (0.984) | 0.35% (0.85), 0.992 (0.983) |
/// | 12 of seed 77, q90 | 1.24% (5.23), 0.987 (0.965) | 0.42% (0.96), 0.991 (0.982) |
/// | 12 of seed 77, q75 | 1.90% (4.12), 0.981 (0.953) | 0.67% (2.11), 0.987 (0.968) |
/// | 12 of seed 4300, q90 | 0.55% (2.02), 0.988 (0.969) | 0.45% (0.99), 0.989 (0.971) |
/// | 12 of seed 4300, q75 | 1.07% (2.96), 0.980 (0.953) | 0.49% (1.75), 0.985 (0.966) |
/// | 24 of seed 500, q90 | 0.93% (2.52), 0.985 (0.923) | 0.55% (1.25), 0.988 (0.942) |
///
/// Seed 500 refused one pair either way. Without the share check it refused three.
/// Lossless pictures are flooded as before, with no forced pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    /// PNG, or pictures made in memory: flooded as they are unless noisy.
    Lossless,
    /// JPEG: flooded through at least one 3 × 3 median.
    Lossy,
}

impl Compression {
    /// The 3 × 3 median passes [`segment_person`] makes whatever the noise.
    pub fn least_median_passes(self) -> usize {
        match self {
            Self::Lossless => 0,
            Self::Lossy => 1,
        }
    }

    /// How the picture whose file starts with `bytes` was stored: JPEG (its SOI
    /// marker `FF D8 FF`) is lossy, anything else is taken as lossless.
    pub fn of_file_bytes(bytes: &[u8]) -> Self {
        if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) { Self::Lossy } else { Self::Lossless }
    }
}

/// The person's mask (255 person, `[H·W]`) in a photo `[H·W·3]` RGB with no
/// background plate. The background is flooded from seeds — the image border and,
/// when known, everything outside `person_box` `(i0, j0, i1, j1)` (px, exclusive
/// ends; e.g. the projection of where a person can stand for a calibrated camera) —
/// across neighbouring pixels whose colours differ by at most [`SMOOTH_STEP`] (or
/// three deviations of the background's noise): walls, floors, backdrops and smooth clutter change gradually,
/// while a person's outline is a step. A noisy photo is flooded through its 3 × 3
/// medians (`denoised`); regions the flood does not reach whose colours are the
/// background's common ones go back to the background
/// (`reclaim_enclosed_background`). The person is the largest region the flood
/// does not reach, its holes filled. Where a second flood that also keeps out of
/// blurred outlines (`colour_slope`) leaves a clearly larger person
/// (`LEAK_AREA_RATIO`), the first leaked in across a blurred outline (JPEG's chroma
/// blur) and the second's person is taken. For plain or moderately cluttered backgrounds;
/// a cluttered room with sharp-edged objects near the person needs a background
/// plate ([`subtract_background`]). A JPEG ([`Compression::Lossy`]) is flooded
/// through at least one 3 × 3 median (see [`Compression`]).
pub fn segment_person(
    photo: &[u8],
    width: u32,
    height: u32,
    person_box: Option<(usize, usize, usize, usize)>,
    compression: Compression,
) -> Result<Vec<u8>, MaskError> {
    let (w, h) = (width as usize, height as usize);
    if photo.len() != 3 * w * h {
        return Err(MaskError::Size { got: photo.len() / 3, width, height });
    }
    if w <= 4 * BORDER_PX || h <= 4 * BORDER_PX {
        return Err(MaskError::TooSmall { percent: 0.0 });
    }
    let found = match compression.least_median_passes() {
        0 => flood_person(photo, w, h, person_box, 0),
        passes => {
            // The two floods are independent, and each leaves a core idle part of
            // the time: side by side.
            let (as_is, filtered) = rayon::join(
                || flood_person(photo, w, h, person_box, 0),
                || flood_person(photo, w, h, person_box, passes),
            );
            let area = |m: &Result<Vec<bool>, MaskError>| m.as_ref().map_or(0, |m| m.iter().filter(|&&x| x).count());
            if area(&filtered) as f64 >= MEDIAN_KEPT_SHARE * area(&as_is) as f64 { filtered } else { as_is }
        }
    };
    Ok(found?.iter().map(|&l| if l { 255 } else { 0 }).collect())
}

/// Share of the person found in a JPEG as it is that the person found through its
/// medians must cover to be taken ([`Compression`]). The pockets the median opens
/// are ~1% of the person. A median that smooths a low-contrast outline into steps
/// the flood crosses loses most of the person: on 24 pairs of seed 500, two side
/// views read before went to IoU 0.000 and 0.299 without this check.
const MEDIAN_KEPT_SHARE: f64 = 0.9;

/// [`segment_person`]'s flood on `photo` (sizes checked) through at least
/// `least_median_passes` 3 × 3 medians: the person (`[H·W]`).
fn flood_person(
    photo: &[u8],
    w: usize,
    h: usize,
    person_box: Option<(usize, usize, usize, usize)>,
    least_median_passes: usize,
) -> Result<Vec<bool>, MaskError> {
    let (b0, c0, b1, c1) = person_box.unwrap_or((0, 0, w, h));
    let seed = |k: usize| {
        let (i, j) = (k % w, k / w);
        i < BORDER_PX.max(b0) || j < BORDER_PX.max(c0) || i >= (w - BORDER_PX).min(b1) || j >= (h - BORDER_PX).min(c1)
    };
    let seeds: Vec<bool> = (0..w * h).map(seed).collect();
    // A noisy photo (a dim room, a high ISO, a path tracer's grain) is flooded through
    // its 3 × 3 medians (`denoised`): among noisy neighbours the flood's step finds
    // a way into the person.
    let (denoised, sigma) = denoised(photo, &seeds, w, h, least_median_passes);
    let photo = denoised.as_deref().unwrap_or(photo);
    // The step the flood may take: SMOOTH_STEP, or three noise deviations where the
    // background is noisier.
    let limit = SMOOTH_STEP.max(3.0 * sigma);
    // The flood comparing neighbours only, and the one also kept off blurred
    // outlines: the second reaches a subset of the first's background, so its person
    // is as large or larger; clearly larger, the first leaked into the person.
    let person = |seeds: &[bool], steep: Option<&[bool]>| {
        let mut reached = flood_smooth(photo, seeds, w, h, limit, steep);
        peel_blurred_rim(&mut reached, photo, w, h);
        reclaim_enclosed_background(&mut reached, seeds, photo, w, h, limit);
        reached.iter_mut().for_each(|r| *r = !*r);
        largest_region_filled(&reached, w, h)
    };
    // The two floods are independent: one per core.
    let (plain, (guarded, steep)) = rayon::join(
        || person(&seeds, None),
        || {
            let steep = steeper_than(photo, w, h, RAMP_FACTOR * limit);
            (person(&seeds, Some(&steep)), steep)
        },
    );
    let area = |m: &[bool]| m.iter().filter(|&&x| x).count() as f64;
    // Only what the second adds inside smooth parts counts: a thin sharp line of the
    // background (a skirting board, a door frame's edge) is steep all across, so the
    // second flood never enters it, and it would join the person it touches.
    let added = (0..w * h).filter(|&k| guarded[k] && !plain[k] && !steep[k]).count() as f64;
    // Nor is a person over half the picture one: the second flood, kept out of every
    // sharp edge, could not cross a background drawn in them (tiles and their grout).
    let leaked = added > (LEAK_AREA_RATIO - 1.0) * area(&plain) && area(&guarded) <= LEAK_MAX_FRACTION * (w * h) as f64;
    let found = if leaked { guarded } else { plain };
    // The person again with the seeds' small regions along the border left out
    // (`cut_off_parts`): found larger and reaching the border, it was cut off.
    if let Some(kept) = seeds_without_cut_off_parts(photo, &seeds, &steep, w, h, limit) {
        // Kept off blurred outlines too where the first flood leaked or took the whole
        // person (it then also enters the person from any seeds the person box cuts).
        let flooded_away = area(&found) < BODY_FRACTION_MIN * (w * h) as f64;
        let again = person(&kept, (leaked || flooded_away).then_some(&steep[..]));
        let shared = again.iter().zip(&found).filter(|(a, b)| **a && **b).count() as f64;
        let touches = (0..w * h).any(|k| again[k] && on_border(k, w, h));
        // The person first found within it, or flooded away altogether (too small
        // for a body).
        let within = shared >= 0.9 * area(&found) || flooded_away;
        // And the part across the border carries on smoothly into most of it (a
        // hand into its arm and body), where a sharp-edged background object (a door
        // frame, a row of tiles) that a hand touches ends at its own outline.
        let carries_on = || {
            let across: Vec<bool> = (0..w * h).map(|k| again[k] && seeds[k]).collect();
            let part = flood_smooth(photo, &across, w, h, limit, None);
            let continued = part.iter().zip(&again).filter(|(p, a)| **p && **a).count() as f64;
            continued >= CUT_OFF_CONTINUED_SHARE * area(&again)
        };
        if touches && within && area(&again) > CUT_OFF_AREA_RATIO * area(&found) && carries_on() {
            return Err(MaskError::TouchesBorder);
        }
    }
    Ok(found)
}

/// The seeds (`[H·W]`) of [`segment_person`]'s flood without the parts of a person
/// the image border cuts off (a hand, the feet, the head), or None where there is
/// no such part. Such a part lies in the seeds, and the flood then spreads from it
/// into the person: on a synthetic photo with one hand across the side border the
/// person found was the head alone (and the fit, refused at IoU 0.73, said the pose
/// was wrong). Within the seeds it is a region of its own, its outline a step the
/// flood does not cross (4-connected across steps of at most `limit` into pixels
/// not in `steep`, as the guarded flood), small (under [`CUT_OFF_SEED_REGION`] × the
/// image's shorter side × [`BORDER_PX`] pixels) and on the image's outermost ring.
/// The steep pixels are left out of the seeds too (an outline's). A small, sharp-edged background region across the border (a poster's corner) is
/// one too: left out of the seeds it stays apart from the person, which the caller
/// checks.
fn seeds_without_cut_off_parts(
    photo: &[u8],
    seeds: &[bool],
    steep: &[bool],
    w: usize,
    h: usize,
    limit: f64,
) -> Option<Vec<bool>> {
    let small = CUT_OFF_SEED_REGION * w.min(h) as f64 * BORDER_PX as f64;
    let joins = |a: usize, b: usize| {
        !steep[b] && (0..3).all(|c| f64::from(photo[3 * a + c].abs_diff(photo[3 * b + c])) <= limit)
    };
    // A steep pixel seeds the flood into its smooth neighbours: along a part's
    // outline it would flood the part again.
    let mut kept: Vec<bool> = seeds.iter().zip(steep).map(|(s, t)| *s && !*t).collect();
    let mut seen = vec![false; w * h];
    let mut any = false;
    let mut region = Vec::new();
    for start in 0..w * h {
        if !seeds[start] || seen[start] || steep[start] {
            continue;
        }
        region.clear();
        region.push(start);
        seen[start] = true;
        let mut next = 0;
        while next < region.len() {
            let k = region[next];
            next += 1;
            for n in neighbours(k, w, h) {
                if seeds[n] && !seen[n] && joins(k, n) {
                    seen[n] = true;
                    region.push(n);
                }
            }
        }
        if (region.len() as f64) < small && region.iter().any(|&k| on_border(k, w, h)) {
            any = true;
            region.iter().for_each(|&k| kept[k] = false);
        }
    }
    any.then_some(kept)
}

/// Whether pixel `k` of a `w × h` image lies on its outermost ring.
#[inline]
fn on_border(k: usize, w: usize, h: usize) -> bool {
    let (i, j) = (k % w, k / w);
    i == 0 || j == 0 || i + 1 == w || j + 1 == h
}

/// [`seeds_without_cut_off_parts`]' bound on a part of the person across the
/// border: a region of the seeds under this fraction of the image's shorter side
/// wide (the seeds' band [`BORDER_PX`] deep); and how much larger than the person
/// first found [`segment_person`] must find it without such regions as seeds, and
/// reaching the border, to call it cut off.
const CUT_OFF_SEED_REGION: f64 = 0.25;
const CUT_OFF_AREA_RATIO: f64 = 1.1;

/// Share of the person found without the border's small regions that those regions
/// must reach across the flood's small steps to be a part of the person cut off
/// (see [`segment_person`]). A door frame or a row of tiles across the border,
/// edged sharply and touching a raised hand, had been read as a part of the person
/// cut off, and the photo refused.
const CUT_OFF_CONTINUED_SHARE: f64 = 0.5;

/// The person the flood kept off blurred outlines finds replaces the plain flood's
/// where it is larger by this factor, counting only the pixels it adds that are not
/// steep: the plain flood leaked into the person. On 144
/// hard-edged and 96 anti-aliased synthetic photos the two agreed within 2.3% of
/// the area (median 0.2%); of 96 saved as JPEG (q85–q90, chroma subsampled), 20
/// leaked, 19 of them by 5% to 25× (the person then being a head or an arm).
const LEAK_AREA_RATIO: f64 = 1.03;

/// Largest share of the picture the person the second flood finds may cover for
/// [`segment_person`] to take it (see `LEAK_AREA_RATIO`).
const LEAK_MAX_FRACTION: f64 = 0.5;

/// The noise deviation (grey levels) of `photo` (`[H·W·3]` RGB) over `seeds`
/// (`[H·W]`): the median of horizontal neighbours' largest channel difference, read
/// as a Gaussian's.
fn seed_noise_sigma(photo: &[u8], seeds: &[bool], w: usize) -> f64 {
    // The differences are grey levels: counted, not sorted.
    let mut counts = [0usize; 256];
    for k in (0..seeds.len()).filter(|&k| seeds[k] && k % w + 1 < w) {
        let d = (0..3).map(|c| photo[3 * k + c].abs_diff(photo[3 * k + 3 + c])).max().unwrap_or(0);
        counts[usize::from(d)] += 1;
    }
    let median = median_of_counts(&counts).map_or(0.0, f64::from);
    median / 0.6745 / std::f64::consts::SQRT_2
}

/// The value at position `n / 2` (of `n` counted) when the values `counts[v]` times
/// each were sorted; None when none were counted.
fn median_of_counts(counts: &[usize; 256]) -> Option<u8> {
    let middle = counts.iter().sum::<usize>() / 2;
    let mut below = 0;
    for (v, &c) in counts.iter().enumerate() {
        below += c;
        if below > middle {
            return u8::try_from(v).ok();
        }
    }
    None
}

/// Most 3 × 3 median passes [`denoised`] makes.
const MAX_DENOISE_PASSES: usize = 3;

/// `photo` (`[H·W·3]` RGB) passed through 3 × 3 medians, each channel apart, while
/// the noise over `seeds` ([`seed_noise_sigma`]) would raise the flood's step (three
/// deviations) over [`SMOOTH_STEP`], at most [`MAX_DENOISE_PASSES`] times; None
/// where it never did (the photo is used as it is); at least `least_passes` times
/// whatever the noise ([`Compression::least_median_passes`]). Returns it with the noise
/// deviation left (grey levels). A median leaves a step edge where it is and keeps
/// parts two pixels wide. On 12 synthetic photos (`synth --n 6 --seed 77 --render
/// photo`, no person box) with Gaussian noise added, unfiltered, σ 4 grey levels
/// raised the step to ~25 and the flood then walked into the person on 4 (5 at σ 6,
/// 10 at σ 8); filtered, on none at σ 2–8 (IoU against the renderer's masks
/// 0.984–0.999). Stopping at a step of 12 instead left one at σ 6; at σ 2, where the
/// plain flood found every person, filtering costs 0.0005–0.002 of IoU (a median
/// rounds off a finger's tip).
fn denoised(photo: &[u8], seeds: &[bool], w: usize, h: usize, least_passes: usize) -> (Option<Vec<u8>>, f64) {
    let mut sigma = seed_noise_sigma(photo, seeds, w);
    let mut current: Option<Vec<u8>> = None;
    for pass in 0..MAX_DENOISE_PASSES {
        if 3.0 * sigma <= SMOOTH_STEP && pass >= least_passes {
            break;
        }
        let next = median_3x3(current.as_deref().unwrap_or(photo), w, h);
        sigma = seed_noise_sigma(&next, seeds, w);
        current = Some(next);
    }
    (current, sigma)
}

/// Each channel of `photo` (`[H·W·3]` RGB) replaced by its 3 × 3 median, the border
/// repeated. With each column's three values sorted (low, middle, high), the median
/// of the nine is the median of the highest low, the middle middle and the lowest
/// high, and a row's sorted columns serve every pixel of the row.
fn median_3x3(photo: &[u8], w: usize, h: usize) -> Vec<u8> {
    let mut out = vec![0u8; photo.len()];
    let row_at = |j: usize| &photo[3 * w * j..3 * w * (j + 1)];
    out.par_chunks_mut(3 * w).enumerate().for_each(|(j, row)| {
        let (above, at, below) = (row_at(j.saturating_sub(1)), row_at(j), row_at((j + 1).min(h - 1)));
        let sorted: Vec<[u8; 3]> = (0..3 * w).map(|x| sorted_3(above[x], at[x], below[x])).collect();
        for i in 0..w {
            let (left, right) = (3 * i.saturating_sub(1), 3 * (i + 1).min(w - 1));
            for c in 0..3 {
                let [l, m, r] = [sorted[left + c], sorted[3 * i + c], sorted[right + c]];
                let highest_low = l[0].max(m[0]).max(r[0]);
                let middle_middle = sorted_3(l[1], m[1], r[1])[1];
                let lowest_high = l[2].min(m[2]).min(r[2]);
                row[3 * i + c] = sorted_3(highest_low, middle_middle, lowest_high)[1];
            }
        }
    });
    out
}

/// Three values in ascending order.
#[inline]
fn sorted_3(a: u8, b: u8, c: u8) -> [u8; 3] {
    let (a, b) = (a.min(b), a.max(b));
    let (b, c) = (b.min(c), b.max(c));
    let (a, b) = (a.min(b), a.max(b));
    [a, b, c]
}

/// Pixel `k`'s colour in an `[H·W·3]` RGB photo (grey levels).
#[inline]
fn rgb(photo: &[u8], k: usize) -> [f64; 3] {
    [0, 1, 2].map(|c| f64::from(photo[3 * k + c]))
}

/// The background reached from `seeds` (`[H·W]`) across 4-neighbours of `photo`
/// (`[H·W·3]` RGB) whose colours differ by at most `limit` (grey levels) in every
/// channel, entering no pixel marked in `steep` (`[H·W]`, when given; see
/// [`steeper_than`]).
fn flood_smooth(photo: &[u8], seeds: &[bool], w: usize, h: usize, limit: f64, steep: Option<&[bool]>) -> Vec<bool> {
    let mut reached = seeds.to_vec();
    // Only the seeds with a neighbour outside them can reach further: a seed among
    // seeds has nothing left to reach (the band round a 12-megapixel photo is most
    // of its pixels).
    let mut stack: Vec<usize> = (0..w * h).filter(|&k| seeds[k] && neighbours(k, w, h).any(|n| !seeds[n])).collect();
    let smooth = |a: usize, b: usize| {
        steep.is_none_or(|s| !s[b]) && (0..3).all(|c| f64::from(photo[3 * a + c].abs_diff(photo[3 * b + c])) <= limit)
    };
    while let Some(k) = stack.pop() {
        for n in neighbours(k, w, h) {
            if !reached[n] && smooth(k, n) {
                reached[n] = true;
                stack.push(n);
            }
        }
    }
    reached
}

/// How much steeper than the flood's step limit the colour may slope where the
/// flood enters a pixel (see [`steeper_than`]).
const RAMP_FACTOR: f64 = 1.0;

/// Row `j` (`[W]`) of `photo` (`[H·W·3]` RGB) smoothed by a 3 × 3 binomial, the
/// border repeated, times 16 (grey levels × 16: the binomial's weights sum to 16, so
/// the row is exact in integers): the rows' `[1, 2, 1]`, then the columns'.
fn smoothed_row_x16(photo: &[u8], w: usize, h: usize, j: usize) -> Vec<[i32; 3]> {
    let at = |i: usize, j: usize| -> [i32; 3] {
        let k = 3 * (j.min(h - 1) * w + i);
        [0, 1, 2].map(|c| i32::from(photo[k + c]))
    };
    let (up, down) = (j.saturating_sub(1), j + 1);
    let vertical: Vec<[i32; 3]> = (0..w)
        .map(|i| {
            let (a, b, c) = (at(i, up), at(i, j), at(i, down));
            [0, 1, 2].map(|ch| a[ch] + 2 * b[ch] + c[ch])
        })
        .collect();
    (0..w)
        .map(|i| {
            let (a, b, c) = (vertical[i.saturating_sub(1)], vertical[i], vertical[(i + 1).min(w - 1)]);
            [0, 1, 2].map(|ch| a[ch] + 2 * b[ch] + c[ch])
        })
        .collect()
}

/// Per pixel `[H·W]`, whether the steepest colour slope (grey levels per pixel,
/// largest over R, G, B) of `photo` (`[H·W·3]` RGB) smoothed by a 3 × 3 binomial,
/// by central differences, exceeds `limit`. A flood that compares neighbours only
/// walks across an outline blurred over a few pixels (JPEG's chroma, anti-aliasing)
/// in small steps along it; every pixel of the blurred outline still slopes by the
/// contrast over the blur's width, so the flood does not enter pixels sloping more
/// than [`RAMP_FACTOR`] × its step limit. Three smoothed rows are held at a time.
fn steeper_than(photo: &[u8], w: usize, h: usize, limit: f64) -> Vec<bool> {
    let mut steep = vec![false; w * h];
    // A central difference of rows × 16 is 32 × the slope: the squared slope over
    // the squared limit, both × 1024 (exact in integers and in f64).
    let limit_squared_x1024 = 1024.0 * limit.max(0.0) * limit.max(0.0);
    // Rows in bands, one band per task, each band holding its own three rows.
    steep.par_chunks_mut(STEEP_BAND_ROWS * w).enumerate().for_each(|(band, out)| {
        let first = band * STEEP_BAND_ROWS;
        let (mut above, mut row) =
            (smoothed_row_x16(photo, w, h, first.saturating_sub(1)), smoothed_row_x16(photo, w, h, first));
        for (r, out_row) in out.chunks_mut(w).enumerate() {
            let below = smoothed_row_x16(photo, w, h, (first + r + 1).min(h - 1));
            for (i, o) in out_row.iter_mut().enumerate() {
                let (left, right) = (row[i.saturating_sub(1)], row[(i + 1).min(w - 1)]);
                let slope_squared_x1024 = (0..3)
                    .map(|c| {
                        let (gx, gy) = (i64::from(right[c] - left[c]), i64::from(below[i][c] - above[i][c]));
                        gx * gx + gy * gy
                    })
                    .max()
                    .unwrap_or(0);
                *o = slope_squared_x1024 as f64 > limit_squared_x1024;
            }
            above = std::mem::replace(&mut row, below);
        }
    });
    steep
}

/// Rows of [`steeper_than`]'s bands (each band smooths two rows more than it has).
const STEEP_BAND_ROWS: usize = 64;

/// Compression and defocus blur an outline over a few pixels, where the flood
/// stops early. Peel that rim: an unreached pixel beside the background whose colour
/// (in `photo`, `[H·W·3]` RGB) is nearer the mean of its background neighbours
/// (7 × 7) than the mean of its unreached ones joins the background; up to
/// [`PEEL_PX`] layers.
fn peel_blurred_rim(reached: &mut [bool], photo: &[u8], w: usize, h: usize) {
    let peels = |reached: &[bool], k: usize| peels_from_rim(reached, photo, w, h, k);
    // The first layer looks at every pixel; a later one only at pixels whose 7 × 7
    // window the layer before changed: elsewhere the window, the 4-neighbours among
    // it, and so the answer are as they were.
    let mut peel: Vec<usize> = (0..w * h).filter(|&k| peels(reached, k)).collect();
    let mut marked = vec![false; w * h];
    for layer in 0..PEEL_PX {
        if peel.is_empty() {
            break;
        }
        for &k in &peel {
            reached[k] = true;
        }
        if layer + 1 == PEEL_PX {
            break;
        }
        let mut candidates = Vec::new();
        for &k in &peel {
            let (i, j) = (k % w, k / w);
            for b in j.saturating_sub(3)..=(j + 3).min(h - 1) {
                for a in i.saturating_sub(3)..=(i + 3).min(w - 1) {
                    let n = b * w + a;
                    if !marked[n] {
                        marked[n] = true;
                        candidates.push(n);
                    }
                }
            }
        }
        candidates.iter().for_each(|&n| marked[n] = false);
        peel = candidates.into_iter().filter(|&k| peels(reached, k)).collect();
    }
}

/// Whether unreached pixel `k` joins the background in a layer of
/// [`peel_blurred_rim`], with `reached` (`[H·W]`) as it was before the layer: beside
/// the background (4-neighbours), at least 3 px from the image border, and its
/// colour nearer the mean of the reached pixels of its 7 × 7 window than of the rest.
fn peels_from_rim(reached: &[bool], photo: &[u8], w: usize, h: usize, k: usize) -> bool {
    let (i, j) = (k % w, k / w);
    if reached[k] || i < 3 || j < 3 || i + 3 >= w || j + 3 >= h {
        return false;
    }
    if !(reached[k - 1] || reached[k + 1] || reached[k - w] || reached[k + w]) {
        return false;
    }
    let (mut bg, mut fg, mut nb, mut nf) = ([0.0; 3], [0.0; 3], 0.0, 0.0);
    for b in j - 3..=j + 3 {
        for a in i - 3..=i + 3 {
            let n = b * w + a;
            let (sum, count) = if reached[n] { (&mut bg, &mut nb) } else { (&mut fg, &mut nf) };
            let p = rgb(photo, n);
            for c in 0..3 {
                sum[c] += p[c];
            }
            *count += 1.0;
        }
    }
    if nb > 0.0 && nf > 1.0 {
        let d2 = |a: &[f64; 3], b: &[f64; 3]| (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>();
        let (bg, fg) = (bg.map(|x| x / nb), fg.map(|x| x / nf));
        d2(&rgb(photo, k), &bg) < d2(&rgb(photo, k), &fg)
    } else {
        false
    }
}

/// A colour histogram of some pixels of a photo: `bits` bits per channel.
struct ColourBins {
    counts: Vec<usize>,
    bits: u32,
}

impl ColourBins {
    /// The histogram of `photo`'s (`[H·W·3]` RGB) pixels marked in `of` (`[H·W]`).
    fn new(photo: &[u8], of: &[bool], bits: u32) -> Self {
        let mut bins = Self { counts: vec![0; 1 << (3 * bits)], bits };
        for k in (0..of.len()).filter(|&k| of[k]) {
            let b = bins.bin(photo, k);
            bins.counts[b] += 1;
        }
        bins
    }

    /// The bin of pixel `k`'s colour.
    fn bin(&self, photo: &[u8], k: usize) -> usize {
        (0..3).fold(0, |acc, c| (acc << self.bits) | usize::from(photo[3 * k + c] >> (8 - self.bits)))
    }

    /// Pixels counted in pixel `k`'s colour bin.
    fn count(&self, photo: &[u8], k: usize) -> usize {
        self.counts[self.bin(photo, k)]
    }
}

/// Bits per channel of [`reclaim_enclosed_background`]'s colour histograms (32
/// levels of 8 grey levels each).
const RECLAIM_BITS: u32 = 5;

/// Share of the background's pixels, and fewest pixels, a colour bin of
/// [`reclaim_enclosed_background`] needs to be the background's colour. With
/// 5 × 10⁻⁵ of them (at least 25) the head of one of 12 synthetic photos was given
/// back (a few of its colours among pixels the flood had taken, IoU 0.997 → 0.906);
/// bins counting as many of the background's pixels as of the rest gave the same
/// there and lost 0.001–0.003 of IoU on noisy photos; 0.5% lost nothing.
const RECLAIM_COMMON_BIN: f64 = 5e-3;
const RECLAIM_MIN_BIN: usize = 25;

/// Share of a region's pixels that must have the background's colours for
/// [`reclaim_enclosed_background`] to give it back to the background: whole tiles
/// under noise of 2 grey levels read 0.97–0.99, tiles the person cuts 0.94–0.99 (the
/// renderer's blended outline pixels among them), 0.95 left some to the person; the
/// person's own regions read 0.
const RECLAIM_SHARE: f64 = 0.8;

/// Gives back to the background (`reached`, `[H·W]`) each region the flood did not
/// reach whose colours are the background's: background that sharp-edged
/// background encloses — a wall between a door frame, the skirting and a raised
/// arm; tiles between their grout lines — which the flood, crossing only small steps, cannot enter, and
/// which joined the person it touches. A region is a 4-connected part of the
/// unreached pixels across colour steps of at most `limit` (the flood's own rule,
/// so a person's smoothly shaded skin is one region and ends at its outline). A
/// colour bin (8 grey levels a channel) is the background's where
/// [`RECLAIM_COMMON_BIN`] of the background's pixels (reached, or the flood's
/// `seeds`, `[H·W]`) fall in it: a wall's, a floor's or a tile's colour, not a
/// thin skirting board's, nor skin's where the flood took a few of the person's
/// pixels (a toe, a fingertip). A region is given back where at least [`RECLAIM_SHARE`] of
/// its pixels have the background's colours. A person dressed in the wall's own
/// colours, edged sharply against it, would be given back too: that needs a plate.
fn reclaim_enclosed_background(reached: &mut [bool], seeds: &[bool], photo: &[u8], w: usize, h: usize, limit: f64) {
    let background: Vec<bool> = reached.iter().zip(seeds).map(|(r, s)| *r || *s).collect();
    let bg = ColourBins::new(photo, &background, RECLAIM_BITS);
    let common = RECLAIM_MIN_BIN.max((RECLAIM_COMMON_BIN * background.iter().filter(|&&b| b).count() as f64) as usize);
    let background_colour = |k: usize| bg.count(photo, k) >= common;
    let smooth = |a: usize, b: usize| (0..3).all(|c| f64::from(photo[3 * a + c].abs_diff(photo[3 * b + c])) <= limit);
    let mut seen = reached.to_vec();
    let (mut region, mut stack) = (Vec::new(), Vec::new());
    for start in 0..w * h {
        if seen[start] {
            continue;
        }
        seen[start] = true;
        region.clear();
        stack.push(start);
        while let Some(k) = stack.pop() {
            region.push(k);
            for n in neighbours(k, w, h) {
                if !seen[n] && smooth(k, n) {
                    seen[n] = true;
                    stack.push(n);
                }
            }
        }
        let coloured = region.iter().filter(|&&k| background_colour(k)).count();
        if coloured as f64 >= RECLAIM_SHARE * region.len() as f64 {
            region.iter().for_each(|&k| reached[k] = true);
        }
    }
}

/// Layers [`peel_blurred_rim`] may remove (px).
const PEEL_PX: usize = 8;

/// The largest 4-connected region of `set` (`[H·W]`) with its holes filled.
fn largest_region_filled(set: &[bool], w: usize, h: usize) -> Vec<bool> {
    let mut seen = vec![false; w * h];
    let mut stack = Vec::new();
    // Each region's size, from the pixel it was first entered at.
    let mut flood = |start: usize, seen: &mut [bool]| {
        let mut size = 0usize;
        seen[start] = true;
        stack.push(start);
        while let Some(k) = stack.pop() {
            size += 1;
            for n in neighbours(k, w, h) {
                if set[n] && !seen[n] {
                    seen[n] = true;
                    stack.push(n);
                }
            }
        }
        size
    };
    let (mut best, mut best_size) = (None, 0usize);
    for start in 0..w * h {
        if set[start] && !seen[start] {
            let size = flood(start, &mut seen);
            if size > best_size {
                (best, best_size) = (Some(start), size);
            }
        }
    }
    // The largest region again, alone.
    let mut region = vec![false; w * h];
    if let Some(start) = best {
        flood(start, &mut region);
    }
    filled(&region, w, h)
}

/// The 4-neighbours of pixel `k` in a `w × h` image.
#[inline]
fn neighbours(k: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    let (i, j) = (k % w, k / w);
    [(i > 0, k.wrapping_sub(1)), (i + 1 < w, k + 1), (j > 0, k.wrapping_sub(w)), (j + 1 < h, k + w)]
        .into_iter()
        .filter_map(|(ok, n)| ok.then_some(n))
}

/// `set` with its holes filled: everything the image border cannot reach through
/// the complement (4-connected).
///
/// Only the box round `set` grown by a pixel is flooded: every pixel outside `set`'s
/// bounding box reaches the border along a straight line away from the box, so it
/// is outside, and the grown box's ring, outside too, seeds the flood within it.
/// A person covering a tenth of a 12-megapixel photo floods a tenth of it.
fn filled(set: &[bool], w: usize, h: usize) -> Vec<bool> {
    let Some((i0, j0, i1, j1)) = bounding_box(set, w, h) else {
        return vec![false; w * h];
    };
    // The grown box, within the image: columns i0..=i1, rows j0..=j1.
    let (i0, j0, i1, j1) = (i0.saturating_sub(1), j0.saturating_sub(1), (i1 + 1).min(w - 1), (j1 + 1).min(h - 1));
    let mut outside = vec![true; w * h];
    for j in j0..=j1 {
        outside[j * w + i0..=j * w + i1].fill(false);
    }
    let mut stack: Vec<usize> = Vec::new();
    for j in j0..=j1 {
        for i in i0..=i1 {
            let k = j * w + i;
            if (i == i0 || j == j0 || i == i1 || j == j1) && !set[k] {
                outside[k] = true;
                stack.push(k);
            }
        }
    }
    spread_outside(set, &mut outside, stack, w, h);
    outside.iter().map(|&o| !o).collect()
}

/// Marks in `outside` (`[H·W]`) every pixel not in `set` (`[H·W]`) that the pixels of
/// `stack` (marked already) reach through pixels not in `set` (4-connected).
fn spread_outside(set: &[bool], outside: &mut [bool], mut stack: Vec<usize>, w: usize, h: usize) {
    while let Some(k) = stack.pop() {
        for n in neighbours(k, w, h) {
            if !set[n] && !outside[n] {
                outside[n] = true;
                stack.push(n);
            }
        }
    }
}

/// The columns and rows `(i0, j0, i1, j1)` (inclusive) that pixels of `set`
/// (`[H·W]`) span; None when it is empty.
fn bounding_box(set: &[bool], w: usize, h: usize) -> Option<(usize, usize, usize, usize)> {
    let rows: Vec<usize> = (0..h).filter(|&j| set[j * w..(j + 1) * w].contains(&true)).collect();
    let (&j0, &j1) = (rows.first()?, rows.last()?);
    let (mut i0, mut i1) = (w, 0);
    for j in j0..=j1 {
        let row = &set[j * w..(j + 1) * w];
        if let (Some(a), Some(b)) = (row.iter().position(|&x| x), row.iter().rposition(|&x| x)) {
            (i0, i1) = (i0.min(a), i1.max(b));
        }
    }
    Some((i0, j0, i1, j1))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Seeded noise, uniform in −`half`..=`half` grey levels (a linear congruential
    /// generator: the same in every run).
    fn noise(seed: u32, half: u32) -> impl FnMut() -> i32 {
        let mut state = seed;
        move || {
            state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
            ((state >> 16) % (2 * half + 1)) as i32 - half as i32
        }
    }

    /// `steeper_than` in floating point with square roots, the reference for its
    /// integers: each pixel's binomial by its nine weights.
    fn steeper_in_floats(photo: &[u8], w: usize, h: usize, limit: f64) -> Vec<bool> {
        let smoothed = |i: usize, j: usize| -> [f64; 3] {
            let mut sum = [0.0; 3];
            for (b, wb) in [(j.saturating_sub(1), 1.0), (j, 2.0), ((j + 1).min(h - 1), 1.0)] {
                for (a, wa) in [(i.saturating_sub(1), 1.0), (i, 2.0), ((i + 1).min(w - 1), 1.0)] {
                    let p = rgb(photo, b * w + a);
                    (0..3).for_each(|c| sum[c] += wa * wb * p[c] / 16.0);
                }
            }
            sum
        };
        (0..w * h)
            .map(|k| {
                let (i, j) = (k % w, k / w);
                let (l, r) = (smoothed(i.saturating_sub(1), j), smoothed((i + 1).min(w - 1), j));
                let (u, d) = (smoothed(i, j.saturating_sub(1)), smoothed(i, (j + 1).min(h - 1)));
                (0..3).map(|c| ((r[c] - l[c]) / 2.0).hypot((d[c] - u[c]) / 2.0)).fold(0.0, f64::max) > limit
            })
            .collect()
    }

    #[test]
    fn the_integer_slopes_are_the_floating_point_ones() {
        // Tall enough for several bands; edges, ramps and noise.
        let (w, h) = (37usize, 3 * STEEP_BAND_ROWS + 11);
        let mut draw = noise(5, 30);
        let photo: Vec<u8> = (0..w * h)
            .flat_map(|k| {
                let (i, j) = (k % w, k / w);
                // Stripes (edges), a gentle ramp, and noise strong on one row in four.
                let base = if (i + j / 3) % 11 < 5 { 90 } else { 160 } + (i / 3) as i32;
                let quiet = if j % 4 == 0 { 1 } else { 15 };
                [0, 1, 2].map(|c| (base + c * 7 + draw() / quiet).clamp(0, 255) as u8)
            })
            .collect();
        for limit in [0.0, 1.0, 4.0, 4.5, 7.3, 12.0, 40.0] {
            let steep = steeper_than(&photo, w, h, limit);
            assert_eq!(steep, steeper_in_floats(&photo, w, h, limit), "limit {limit}");
            let count = steep.iter().filter(|&&s| s).count();
            assert!(!(1.0..=12.0).contains(&limit) || (count > 0 && count < w * h), "limit {limit}: {count}");
        }
    }

    #[test]
    fn the_median_of_counts_is_the_sorted_middle() {
        let mut draw = noise(3, 127);
        for n in [1usize, 2, 3, 10, 11, 500] {
            let values: Vec<u8> = (0..n).map(|_| ((draw() + 127) / 9) as u8).collect();
            let mut counts = [0usize; 256];
            values.iter().for_each(|&v| counts[usize::from(v)] += 1);
            let mut sorted = values.clone();
            sorted.sort_unstable();
            assert_eq!(median_of_counts(&counts), Some(sorted[n / 2]), "{n}");
        }
        assert_eq!(median_of_counts(&[0; 256]), None);
    }

    /// `median_3x3` by sorting each pixel's nine values, the reference for its
    /// sorted columns.
    fn median_3x3_by_sorting(photo: &[u8], w: usize, h: usize) -> Vec<u8> {
        (0..w * h)
            .flat_map(|k| {
                let (i, j) = (k % w, k / w);
                [0, 1, 2].map(|c| {
                    let mut v: Vec<u8> = [j.saturating_sub(1), j, (j + 1).min(h - 1)]
                        .iter()
                        .flat_map(|&b| [i.saturating_sub(1), i, (i + 1).min(w - 1)].map(|a| photo[3 * (b * w + a) + c]))
                        .collect();
                    v.sort_unstable();
                    v[4]
                })
            })
            .collect()
    }

    #[test]
    fn the_median_by_sorted_columns_is_the_sorted_middle() {
        for (w, h, spread) in [(1usize, 1usize, 1), (2, 3, 1), (23, 17, 1), (31, 29, 40), (40, 3, 9)] {
            let mut draw = noise((w * h) as u32, 127);
            let photo: Vec<u8> = (0..3 * w * h).map(|_| ((draw() + 127) / spread) as u8).collect();
            assert_eq!(median_3x3(&photo, w, h), median_3x3_by_sorting(&photo, w, h), "{w} × {h}, spread {spread}");
        }
    }

    /// `filled` seeded along the whole image border, the reference for its box.
    fn filled_over_the_whole_image(set: &[bool], w: usize, h: usize) -> Vec<bool> {
        let mut outside = vec![false; w * h];
        let stack: Vec<usize> = (0..w * h).filter(|&k| on_border(k, w, h) && !set[k]).collect();
        stack.iter().for_each(|&k| outside[k] = true);
        spread_outside(set, &mut outside, stack, w, h);
        outside.iter().map(|&o| !o).collect()
    }

    #[test]
    fn filling_within_the_box_agrees_with_filling_the_whole_image() {
        let (w, h) = (61usize, 47usize);
        let mut draw = noise(7, 1000);
        for case in 0..40 {
            // Rings (holes inside), blobs and scattered pixels, some on the border.
            let (cx, cy) = ((draw() + 1000) as f64 * 0.0005 * w as f64, (draw() + 1000) as f64 * 0.0005 * h as f64);
            let (r0, r1) = (3.0 + (case % 5) as f64, 8.0 + (case % 7) as f64 * 3.0);
            let mut set: Vec<bool> = (0..w * h)
                .map(|k| {
                    let d = (((k % w) as f64 - cx).powi(2) + ((k / w) as f64 - cy).powi(2)).sqrt();
                    d <= r1 && (case % 2 == 0 || d >= r0)
                })
                .collect();
            for _ in 0..case {
                let k = ((draw() + 1000) as usize * 7919) % (w * h);
                set[k] = !set[k];
            }
            assert_eq!(filled(&set, w, h), filled_over_the_whole_image(&set, w, h), "case {case}");
        }
        let empty = vec![false; w * h];
        assert_eq!(filled(&empty, w, h), empty);
        let full = vec![true; w * h];
        assert_eq!(filled(&full, w, h), full);
    }

    /// `peel_blurred_rim` looking at every pixel in every layer, the reference for
    /// its changed windows.
    fn peeled_by_full_scans(reached: &mut [bool], photo: &[u8], w: usize, h: usize) {
        for _ in 0..PEEL_PX {
            let peel: Vec<usize> = (0..w * h).filter(|&k| peels_from_rim(reached, photo, w, h, k)).collect();
            if peel.is_empty() {
                break;
            }
            peel.into_iter().for_each(|k| reached[k] = true);
        }
    }

    #[test]
    fn peeling_the_changed_windows_peels_as_full_scans_do() {
        let (w, h) = (90usize, 110usize);
        for (seed, blur) in [(1u32, 2.0), (2, 5.0), (3, 9.0)] {
            // A disc blurred over `blur` px into a plate, with noise; the flood
            // stopped 6 px out (the rim a flood leaves on a blurred outline).
            let mut draw = noise(seed, 6);
            let (cx, cy, r) = (44.0, 57.0, 28.0);
            let distance = |k: usize| (((k % w) as f64 - cx).powi(2) + ((k / w) as f64 - cy).powi(2)).sqrt() - r;
            let photo: Vec<u8> = (0..w * h)
                .flat_map(|k| {
                    let t = (0.5 - distance(k) / (2.0 * blur)).clamp(0.0, 1.0);
                    let base = [150.0 + 60.0 * t, 120.0 - 30.0 * t, 110.0 + 20.0 * t];
                    base.map(|v| (v + f64::from(draw())).clamp(0.0, 255.0) as u8)
                })
                .collect();
            let reached: Vec<bool> = (0..w * h).map(|k| distance(k) > 6.0).collect();
            let (mut fast, mut full) = (reached.clone(), reached.clone());
            peel_blurred_rim(&mut fast, &photo, w, h);
            peeled_by_full_scans(&mut full, &photo, w, h);
            let peeled = fast.iter().zip(&reached).filter(|(a, b)| **a && !**b).count();
            assert!(peeled > 100, "blur {blur}: {peeled} pixels peeled");
            assert_eq!(fast, full, "blur {blur}");
        }
    }

    #[test]
    fn recovers_a_person_shaped_blob_over_a_noisy_plate() {
        let (w, h) = (80u32, 120u32);
        // Plate: a smooth gradient; photo: the plate with sensor noise (±6) and a
        // "person" (an ellipse) whose colour is the plate's plus 60, with a hole-like
        // patch exactly the plate's colour inside it.
        let plate: Vec<u8> = (0..w * h)
            .flat_map(|k| {
                let y = (k / w) as u8;
                [40 + y, 90, 200 - y]
            })
            .collect();
        let person = |i: u32, j: u32| {
            let (x, y) = ((i as f64 - 40.0) / 20.0, (j as f64 - 60.0) / 45.0);
            x * x + y * y < 1.0
        };
        let patch = |i: u32, j: u32| (38..42).contains(&i) && (58..62).contains(&j);
        let mut noise = noise(1, 6);
        let photo: Vec<u8> = (0..w * h)
            .flat_map(|k| {
                let (i, j) = (k % w, k / w);
                let add = if person(i, j) && !patch(i, j) { 60 } else { 0 };
                let base = &plate[3 * k as usize..3 * k as usize + 3];
                [0, 1, 2].map(|c| (base[c] as i32 + add + noise()).clamp(0, 255) as u8)
            })
            .collect();
        let mask = subtract_background(&photo, &plate, w, h, DEFAULT_THRESHOLD).expect("sizes");
        let wrong = (0..w * h).filter(|&k| (mask[k as usize] > 0) != person(k % w, k / w)).count();
        assert!(wrong < 40, "{wrong} pixels wrong");
        assert!(subtract_background(&photo[3..], &plate, w, h, DEFAULT_THRESHOLD).is_err());
    }

    #[test]
    fn a_person_cut_apart_by_low_contrast_is_joined_again() {
        let (w, h) = (80u32, 120u32);
        // A person (a rectangle with an "arm") whose colour is the plate's plus 60,
        // but only plus 15 along a band across the arm, which the threshold of 30
        // cuts off.
        let plate: Vec<u8> = (0..w * h).flat_map(|k| [90, 100 + (k / w / 8) as u8, 80]).collect();
        let body = |i: u32, j: u32| (30..50).contains(&i) && (20..100).contains(&j);
        let arm = |i: u32, j: u32| (50..75).contains(&i) && (40..52).contains(&j);
        let band = |i: u32, _: u32| (50..54).contains(&i);
        let photo: Vec<u8> = (0..w * h)
            .flat_map(|k| {
                let (i, j) = (k % w, k / w);
                let add = match (body(i, j), arm(i, j)) {
                    (true, _) => 60,
                    (false, true) if band(i, j) => 15,
                    (false, true) => 60,
                    _ => 0,
                };
                let b = &plate[3 * k as usize..3 * k as usize + 3];
                [0, 1, 2].map(|c| (i32::from(b[c]) + add).min(255) as u8)
            })
            .collect();
        let area = |m: &[u8]| m.iter().filter(|&&v| v > 0).count();
        let plain = subtract_background(&photo, &plate, w, h, DEFAULT_THRESHOLD).expect("sizes");
        let kept = crate::contour::kept_body(&plain, w, h).expect("a body");
        assert!(!kept.notable_left_out_px.is_empty(), "the arm's end is cut off");
        // A noise-free plate joins from the lowest threshold; a noisy one from higher.
        let join = join_threshold(&photo, &plate, w, h, DEFAULT_THRESHOLD);
        assert_eq!(join, MIN_JOIN_THRESHOLD);
        let joined = subtract_background_joined(&photo, &plate, w, h, DEFAULT_THRESHOLD, join).expect("sizes");
        let kept = crate::contour::kept_body(&joined, w, h).expect("a body");
        assert!(kept.notable_left_out_px.is_empty());
        // All of it but at most the band's outline rows, which the coverage rule
        // reads against the brighter person beside them (4 × 2 px).
        let got = area(&kept.mask);
        assert!((20 * 80 + 25 * 12 - 8..=20 * 80 + 25 * 12).contains(&got), "{got} px");
        let mut shake = noise(5, 5);
        let noisy: Vec<u8> = photo.iter().map(|&v| (i32::from(v) + shake()).clamp(0, 255) as u8).collect();
        let noisy_join = join_threshold(&noisy, &plate, w, h, DEFAULT_THRESHOLD);
        assert!((12..=DEFAULT_THRESHOLD).contains(&noisy_join), "{noisy_join}");
    }

    #[test]
    fn anti_aliased_outlines_are_cut_at_half_coverage() {
        let (w, h) = (90u32, 130u32);
        // An ellipse's coverage of each pixel (8 × 8 samples), the photo mixing a
        // shaded person colour with the plate by it (as a camera's or renderer's
        // anti-aliasing does), plus noise ±3.
        let inside = |x: f64, y: f64| ((x - 45.3) / 25.0).powi(2) + ((y - 64.7) / 50.0).powi(2) < 1.0;
        let coverage = |i: u32, j: u32| {
            let n = (0..64)
                .filter(|s| {
                    inside(i as f64 + (s % 8) as f64 / 8.0 + 1.0 / 16.0, j as f64 + (s / 8) as f64 / 8.0 + 1.0 / 16.0)
                })
                .count();
            n as f64 / 64.0
        };
        let plate: Vec<u8> = (0..w * h).flat_map(|k| [70, 80 + (k / w / 4) as u8, 60]).collect();
        let mut noise = {
            let mut n = noise(3, 3);
            move || f64::from(n())
        };
        let photo: Vec<u8> = (0..w * h)
            .flat_map(|k| {
                let (i, j) = (k % w, k / w);
                let a = coverage(i, j);
                let person = [210.0 - 0.4 * j as f64, 170.0, 140.0 + 0.3 * i as f64];
                let b = &plate[3 * k as usize..3 * k as usize + 3];
                [0, 1, 2].map(|c| (a * person[c] + (1.0 - a) * f64::from(b[c]) + noise()).clamp(0.0, 255.0) as u8)
            })
            .collect();
        let mask = subtract_background(&photo, &plate, w, h, DEFAULT_THRESHOLD).expect("sizes");
        let half: Vec<bool> = (0..w * h).map(|k| coverage(k % w, k / w) >= 0.5).collect();
        let (mut grown, mut lost) = (0, 0);
        for (k, &want) in half.iter().enumerate() {
            grown += usize::from(mask[k] > 0 && !want);
            lost += usize::from(mask[k] == 0 && want);
        }
        // The outline is ~240 px long: a threshold on the difference alone takes
        // every pixel the outline crosses by a quarter or more (~60 too many).
        let taken_by_threshold = (0..w * h).filter(|&k| (0.23..0.5).contains(&coverage(k % w, k / w))).count();
        assert!(taken_by_threshold > 40, "{taken_by_threshold}");
        assert!(grown + lost < 12, "{grown} grown, {lost} lost");
    }

    /// IoU of a mask (w × h, row-major, > 0 inside) with the region `inside(i, j)`.
    fn iou_with_region(mask: &[u8], w: u32, inside: impl Fn(u32, u32) -> bool) -> f64 {
        let (mut inter, mut union) = (0usize, 0usize);
        for (k, &m) in (0u32..).zip(mask) {
            let (a, b) = (m > 0, inside(k % w, k / w));
            inter += usize::from(a && b);
            union += usize::from(a || b);
        }
        inter as f64 / union as f64
    }

    /// The inside of the ellipse centred at `(cx, cy)` with radii `(rx, ry)` (px).
    fn ellipse(cx: f64, cy: f64, rx: f64, ry: f64) -> impl Fn(u32, u32) -> bool + Copy {
        move |i, j| {
            let (x, y) = ((f64::from(i) - cx) / rx, (f64::from(j) - cy) / ry);
            x * x + y * y < 1.0
        }
    }

    /// [`segment_person`]'s seeds without a person box: the image border, [`BORDER_PX`]
    /// wide (`[H·W]`).
    fn border_seeds(w: u32, h: u32) -> Vec<bool> {
        let (w, h) = (w as usize, h as usize);
        (0..w * h)
            .map(|k| {
                let (i, j) = (k % w, k / w);
                i < BORDER_PX || j < BORDER_PX || i + BORDER_PX >= w || j + BORDER_PX >= h
            })
            .collect()
    }

    #[test]
    fn segments_a_person_over_a_smooth_cluttered_background_without_a_plate() {
        let (w, h) = (160u32, 240u32);
        // Background: a vertical gradient plus a large soft blob (colours the border
        // never shows); person: an ellipse with a sharp outline and shading inside;
        // sensor noise ±6 everywhere; the outline differs by ≥ 40 grey levels in green.
        let person = ellipse(80.0, 120.0, 30.0, 80.0);
        let mut noise = {
            let mut n = noise(7, 6);
            move || f64::from(n())
        };
        let photo: Vec<u8> = (0..w * h)
            .flat_map(|k| {
                let (i, j) = ((k % w) as f64, (k / w) as f64);
                let blob = 90.0 * (-((i - 110.0).powi(2) + (j - 90.0).powi(2)) / (2.0 * 35f64.powi(2))).exp();
                let bg = [60.0 + 0.4 * j + blob, 140.0 - blob * 0.5, 90.0 + 0.2 * j];
                let c = if person(k % w, k / w) { [200.0 - 0.3 * (j - 40.0), 180.0, 120.0] } else { bg };
                c.map(|x| (x + noise()).clamp(0.0, 255.0) as u8)
            })
            .collect();
        let mask = segment_person(&photo, w, h, None, Compression::Lossless).expect("sizes");
        let iou = iou_with_region(&mask, w, person);
        assert!(iou > 0.97, "IoU {iou}");
        assert!(segment_person(&photo[3..], w, h, None, Compression::Lossless).is_err());
    }

    #[test]
    fn a_noisy_photo_is_flooded_through_its_medians_not_into_the_person() {
        // A person (an ellipse) 40 grey levels from a flat wall in every channel,
        // noise uniform in ±10 (σ 5.8) everywhere: the step the noise asks for (~30)
        // lets the plain flood across the outline where the noise happens to meet.
        let (w, h) = (160u32, 240u32);
        let person = ellipse(80.0, 120.0, 30.0, 80.0);
        let mut n = noise(5, 10);
        let photo: Vec<u8> = (0..w * h)
            .flat_map(|k| {
                let c = if person(k % w, k / w) { [150.0, 140.0, 130.0] } else { [110.0, 100.0, 90.0] };
                c.map(|v: f64| (v + f64::from(n())).clamp(0.0, 255.0) as u8)
            })
            .collect();
        let seeds = border_seeds(w, h);
        let (filtered, sigma) = denoised(&photo, &seeds, w as usize, h as usize, 0);
        let raw = seed_noise_sigma(&photo, &seeds, w as usize);
        assert!(filtered.is_some() && sigma < raw / 3.0, "noise σ {raw} → {sigma}");
        let mask = segment_person(&photo, w, h, None, Compression::Lossless).expect("a person");
        let iou = iou_with_region(&mask, w, person);
        assert!(iou > 0.97, "IoU {iou}");
        // A noise-free photo is used as it is.
        let clean: Vec<u8> =
            (0..w * h).flat_map(|k| if person(k % w, k / w) { [150u8, 140, 130] } else { [110u8, 100, 90] }).collect();
        assert!(denoised(&clean, &seeds, w as usize, h as usize, 0).0.is_none());
    }

    #[test]
    fn a_jpeg_is_flooded_into_the_pockets_between_arm_and_body() {
        // A person (an ellipse) with an arm leaning out from the shoulder, the
        // background pocket between them widening from nothing at the armpit to 14 px
        // at the hand, over a coloured gradient; stored as JPEG of quality 75, which
        // rings in the pocket's narrow part.
        let (w, h) = (200u32, 300u32);
        let body = ellipse(110.0, 160.0, 28.0, 110.0);
        let arm = |i: u32, j: u32| {
            let (x, y) = (f64::from(i) + 0.5, f64::from(j) + 0.5);
            // From (84, 80) down to (60, 230), 12 px wide.
            let (dx, dy) = (60.0 - 84.0, 150.0);
            let t = (((x - 84.0) * dx + (y - 80.0) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
            (x - 84.0 - t * dx).hypot(y - 80.0 - t * dy) < 6.0
        };
        let person = move |i: u32, j: u32| body(i, j) || arm(i, j);
        let photo: Vec<u8> = (0..w * h)
            .flat_map(|k| {
                let (i, j) = (k % w, k / w);
                let (x, y) = (f64::from(i), f64::from(j));
                let c = if person(i, j) {
                    [205.0 - 0.1 * y, 160.0, 130.0]
                } else {
                    [70.0 + 0.2 * y, 170.0 - 0.1 * x, 185.0 - 0.05 * y]
                };
                c.map(|v: f64| v.round() as u8)
            })
            .collect();
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 75)
            .encode(&photo, w, h, image::ExtendedColorType::Rgb8)
            .expect("encode");
        assert_eq!(Compression::of_file_bytes(&jpeg), Compression::Lossy);
        let decoded = image::load_from_memory(&jpeg).expect("decode").to_rgb8().into_raw();
        let iou = |compression| {
            let mask = segment_person(&decoded, w, h, None, compression).expect("a person");
            iou_with_region(&mask, w, person)
        };
        let (as_stored, as_if_lossless) = (iou(Compression::Lossy), iou(Compression::Lossless));
        assert!(as_stored > 0.98, "IoU {as_stored} (read as lossless {as_if_lossless})");
        assert!(as_stored > as_if_lossless + 0.005, "IoU {as_stored} against {as_if_lossless} read as lossless");
    }

    #[test]
    fn a_blurred_outline_at_a_shallow_slant_does_not_let_the_flood_in() {
        // A flat grey person over a flat grey wall, 30 grey levels apart; its left
        // outline leans by 1 px in 10 rows and is blurred over 3 px (as JPEG blurs a
        // chroma edge). Down one column the colour changes by a grey level a row, so
        // a flood comparing neighbours only walks along the outline into the person.
        let (w, h) = (160u32, 240u32);
        let edge = |j: u32| 50.0 + 0.1 * f64::from(j);
        let person = |i: u32, j: u32| (40..200).contains(&j) && f64::from(i) + 0.5 > edge(j) && i < 120;
        let photo: Vec<u8> = (0..w * h)
            .flat_map(|k| {
                let (i, j) = (k % w, k / w);
                let cover = if (40..200).contains(&j) && i < 120 {
                    ((f64::from(i) + 0.5 - edge(j)) / 3.0 + 0.5).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                [(120.0 + 30.0 * cover).round() as u8; 3]
            })
            .collect();
        let mask = segment_person(&photo, w, h, None, Compression::Lossless).expect("sizes");
        let iou = iou_with_region(&mask, w, person);
        assert!(iou > 0.97, "IoU {iou}");
    }

    /// A room: a wall over a floor, a dark skirting line between them, a dark door
    /// frame from the top border down to the skirting at columns 20–25, and a
    /// person (an ellipse) whose left arm, held out at rows 100–109, reaches
    /// column `reach`. The wall below the arm, between the frame and the body, is
    /// enclosed by sharp edges. Noise ±1 grey level.
    fn room(reach: u32) -> (Vec<u8>, impl Fn(u32, u32) -> bool) {
        let (w, h) = (160u32, 240u32);
        let body = ellipse(90.0, 120.0, 25.0, 80.0);
        let person = move |i: u32, j: u32| body(i, j) || ((100..110).contains(&j) && i >= reach && i < 90);
        let mut n = noise(3, 1);
        let photo = (0..w * h)
            .flat_map(|k| {
                let (i, j) = (k % w, k / w);
                let c = if person(i, j) {
                    [200.0 - 0.3 * (f64::from(j) - 40.0), 170.0, 130.0]
                } else if (200..204).contains(&j) || ((20..26).contains(&i) && j < 200) {
                    [60.0, 50.0, 40.0]
                } else if j >= 204 {
                    [90.0, 120.0, 70.0]
                } else {
                    [150.0, 190.0, 210.0]
                };
                c.map(|v| (v + f64::from(n())).clamp(0.0, 255.0) as u8)
            })
            .collect();
        (photo, person)
    }

    #[test]
    fn wall_enclosed_by_a_door_frame_and_an_arm_is_background_and_no_part_cut_off() {
        let (w, h) = (160u32, 240u32);
        // The hand on the door frame: the wall below the arm is the wall's colour,
        // given back to the background; the frame crosses the border but ends at the
        // hand's sharp outline, so nothing of the person was cut off.
        let (photo, person) = room(26);
        let mask = segment_person(&photo, w, h, None, Compression::Lossless).expect("the person, not cut off");
        let iou = iou_with_region(&mask, w, &person);
        assert!(iou > 0.97, "IoU {iou}");
        // The reclaim alone: the wall patch the flood did not reach is given back.
        let seeds = border_seeds(w, h);
        let mut reached = flood_smooth(&photo, &seeds, w as usize, h as usize, SMOOTH_STEP, None);
        let patch = (28..60).map(|i| 150 * w as usize + i).collect::<Vec<_>>();
        assert!(patch.iter().all(|&k| !reached[k]), "the flood reached the enclosed wall");
        reclaim_enclosed_background(&mut reached, &seeds, &photo, w as usize, h as usize, SMOOTH_STEP);
        assert!(patch.iter().all(|&k| reached[k]), "the enclosed wall was not given back");
        let body = (70..110).map(|i| 120 * w as usize + i).collect::<Vec<_>>();
        assert!(body.iter().all(|&k| !reached[k]), "the person was given to the background");
    }

    #[test]
    fn a_person_cut_off_by_the_border_is_refused_not_flooded() {
        // The smooth-background ellipse person of the test above with an arm held
        // out to the left, shaded smoothly like the body; the arm starts at column
        // `reach`, short of the border or at it. A poster (a sharp-edged square)
        // crosses the top border away from the person.
        let (w, h) = (160u32, 240u32);
        let person = |reach: u32| {
            move |i: u32, j: u32| {
                let (x, y) = ((i as f64 - 80.0) / 30.0, (j as f64 - 120.0) / 80.0);
                x * x + y * y < 1.0 || ((100..110).contains(&j) && i >= reach && i < 80)
            }
        };
        let photo = |reach: u32| -> Vec<u8> {
            let mut n = noise(11, 4);
            (0..w * h)
                .flat_map(|k| {
                    let (i, j) = (k % w, k / w);
                    let (x, y) = (f64::from(i), f64::from(j));
                    let c = if person(reach)(i, j) {
                        [200.0 - 0.3 * (y - 40.0) + 0.1 * x, 180.0, 120.0]
                    } else if (100..130).contains(&i) && j < 20 {
                        [30.0, 40.0, 200.0]
                    } else {
                        [60.0 + 0.4 * y, 140.0, 90.0 + 0.2 * y]
                    };
                    c.map(|v| (v + f64::from(n())).clamp(0.0, 255.0) as u8)
                })
                .collect()
        };
        let mask = segment_person(&photo(20), w, h, None, Compression::Lossless).expect("a person inside the picture");
        let iou = iou_with_region(&mask, w, person(20));
        assert!(iou > 0.97, "IoU {iou}");
        let found =
            segment_person(&photo(0), w, h, None, Compression::Lossless).map(|m| m.iter().filter(|&&x| x > 0).count());
        assert!(matches!(found, Err(MaskError::TouchesBorder)), "{found:?} px");
    }
}
