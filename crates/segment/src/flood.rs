//! Person masks from photos without a plate: the background flooded from the image
//! border (and from outside where a person can stand) across small colour steps,
//! through 3 × 3 medians on noisy or JPEG photos, kept off blurred outlines, with
//! enclosed regions of the background's common colours given back; the person is the
//! largest region left, holes filled.

use crate::regions::*;
use bodyshape_features::contour::{BODY_FRACTION_MIN, MaskError};
use rayon::prelude::*;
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
/// plate ([`crate::subtract_background`]). A JPEG ([`Compression::Lossy`]) is flooded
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
pub(crate) const MEDIAN_KEPT_SHARE: f64 = 0.9;

/// [`segment_person`]'s flood on `photo` (sizes checked) through at least
/// `least_median_passes` 3 × 3 medians: the person (`[H·W]`).
pub(crate) fn flood_person(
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
pub(crate) fn seeds_without_cut_off_parts(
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
pub(crate) fn on_border(k: usize, w: usize, h: usize) -> bool {
    let (i, j) = (k % w, k / w);
    i == 0 || j == 0 || i + 1 == w || j + 1 == h
}

/// [`seeds_without_cut_off_parts`]' bound on a part of the person across the
/// border: a region of the seeds under this fraction of the image's shorter side
/// wide (the seeds' band [`BORDER_PX`] deep); and how much larger than the person
/// first found [`segment_person`] must find it without such regions as seeds, and
/// reaching the border, to call it cut off.
pub(crate) const CUT_OFF_SEED_REGION: f64 = 0.25;
pub(crate) const CUT_OFF_AREA_RATIO: f64 = 1.1;

/// Share of the person found without the border's small regions that those regions
/// must reach across the flood's small steps to be a part of the person cut off
/// (see [`segment_person`]). A door frame or a row of tiles across the border,
/// edged sharply and touching a raised hand, had been read as a part of the person
/// cut off, and the photo refused.
pub(crate) const CUT_OFF_CONTINUED_SHARE: f64 = 0.5;

/// The person the flood kept off blurred outlines finds replaces the plain flood's
/// where it is larger by this factor, counting only the pixels it adds that are not
/// steep: the plain flood leaked into the person. On 144
/// hard-edged and 96 anti-aliased synthetic photos the two agreed within 2.3% of
/// the area (median 0.2%); of 96 saved as JPEG (q85–q90, chroma subsampled), 20
/// leaked, 19 of them by 5% to 25× (the person then being a head or an arm).
pub(crate) const LEAK_AREA_RATIO: f64 = 1.03;

/// Largest share of the picture the person the second flood finds may cover for
/// [`segment_person`] to take it (see `LEAK_AREA_RATIO`).
pub(crate) const LEAK_MAX_FRACTION: f64 = 0.5;

/// The noise deviation (grey levels) of `photo` (`[H·W·3]` RGB) over `seeds`
/// (`[H·W]`): the median of horizontal neighbours' largest channel difference, read
/// as a Gaussian's.
pub(crate) fn seed_noise_sigma(photo: &[u8], seeds: &[bool], w: usize) -> f64 {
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
pub(crate) fn median_of_counts(counts: &[usize; 256]) -> Option<u8> {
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
pub(crate) const MAX_DENOISE_PASSES: usize = 3;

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
pub(crate) fn denoised(
    photo: &[u8],
    seeds: &[bool],
    w: usize,
    h: usize,
    least_passes: usize,
) -> (Option<Vec<u8>>, f64) {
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
pub(crate) fn median_3x3(photo: &[u8], w: usize, h: usize) -> Vec<u8> {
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
pub(crate) fn sorted_3(a: u8, b: u8, c: u8) -> [u8; 3] {
    let (a, b) = (a.min(b), a.max(b));
    let (b, c) = (b.min(c), b.max(c));
    let (a, b) = (a.min(b), a.max(b));
    [a, b, c]
}

/// Pixel `k`'s colour in an `[H·W·3]` RGB photo (grey levels).
#[inline]
pub(crate) fn rgb(photo: &[u8], k: usize) -> [f64; 3] {
    [0, 1, 2].map(|c| f64::from(photo[3 * k + c]))
}

/// The background reached from `seeds` (`[H·W]`) across 4-neighbours of `photo`
/// (`[H·W·3]` RGB) whose colours differ by at most `limit` (grey levels) in every
/// channel, entering no pixel marked in `steep` (`[H·W]`, when given; see
/// [`steeper_than`]).
pub(crate) fn flood_smooth(
    photo: &[u8],
    seeds: &[bool],
    w: usize,
    h: usize,
    limit: f64,
    steep: Option<&[bool]>,
) -> Vec<bool> {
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
pub(crate) const RAMP_FACTOR: f64 = 1.0;

/// Row `j` (`[W]`) of `photo` (`[H·W·3]` RGB) smoothed by a 3 × 3 binomial, the
/// border repeated, times 16 (grey levels × 16: the binomial's weights sum to 16, so
/// the row is exact in integers): the rows' `[1, 2, 1]`, then the columns'.
pub(crate) fn smoothed_row_x16(photo: &[u8], w: usize, h: usize, j: usize) -> Vec<[i32; 3]> {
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
pub(crate) fn steeper_than(photo: &[u8], w: usize, h: usize, limit: f64) -> Vec<bool> {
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
pub(crate) const STEEP_BAND_ROWS: usize = 64;

/// Compression and defocus blur an outline over a few pixels, where the flood
/// stops early. Peel that rim: an unreached pixel beside the background whose colour
/// (in `photo`, `[H·W·3]` RGB) is nearer the mean of its background neighbours
/// (7 × 7) than the mean of its unreached ones joins the background; up to
/// [`PEEL_PX`] layers.
pub(crate) fn peel_blurred_rim(reached: &mut [bool], photo: &[u8], w: usize, h: usize) {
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
pub(crate) fn peels_from_rim(reached: &[bool], photo: &[u8], w: usize, h: usize, k: usize) -> bool {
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
pub(crate) struct ColourBins {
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
pub(crate) const RECLAIM_BITS: u32 = 5;

/// Share of the background's pixels, and fewest pixels, a colour bin of
/// [`reclaim_enclosed_background`] needs to be the background's colour. With
/// 5 × 10⁻⁵ of them (at least 25) the head of one of 12 synthetic photos was given
/// back (a few of its colours among pixels the flood had taken, IoU 0.997 → 0.906);
/// bins counting as many of the background's pixels as of the rest gave the same
/// there and lost 0.001–0.003 of IoU on noisy photos; 0.5% lost nothing.
pub(crate) const RECLAIM_COMMON_BIN: f64 = 5e-3;
pub(crate) const RECLAIM_MIN_BIN: usize = 25;

/// Share of a region's pixels that must have the background's colours for
/// [`reclaim_enclosed_background`] to give it back to the background: whole tiles
/// under noise of 2 grey levels read 0.97–0.99, tiles the person cuts 0.94–0.99 (the
/// renderer's blended outline pixels among them), 0.95 left some to the person; the
/// person's own regions read 0.
pub(crate) const RECLAIM_SHARE: f64 = 0.8;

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
pub(crate) fn reclaim_enclosed_background(
    reached: &mut [bool],
    seeds: &[bool],
    photo: &[u8],
    w: usize,
    h: usize,
    limit: f64,
) {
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
pub(crate) const PEEL_PX: usize = 8;
