//! Tests of the plate subtraction and the automatic segmentation.

use crate::flood::*;
use crate::plate::*;
use crate::regions::*;
use bodyshape_features::contour::MaskError;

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
    let kept = bodyshape_features::contour::kept_body(&plain, w, h).expect("a body");
    assert!(!kept.notable_left_out_px.is_empty(), "the arm's end is cut off");
    // A noise-free plate joins from the lowest threshold; a noisy one from higher.
    let join = join_threshold(&photo, &plate, w, h, DEFAULT_THRESHOLD);
    assert_eq!(join, MIN_JOIN_THRESHOLD);
    let joined = subtract_background_joined(&photo, &plate, w, h, DEFAULT_THRESHOLD, join).expect("sizes");
    let kept = bodyshape_features::contour::kept_body(&joined, w, h).expect("a body");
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
