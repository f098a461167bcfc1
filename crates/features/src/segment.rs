//! Person masks from photos by background subtraction against a *background plate*
//! (the same camera's picture with nobody in front of it), as the original
//! image-based body-shape systems did: a pixel is the person where its colour
//! differs from the plate's by more than a threshold; a 3 × 3 majority vote removes
//! speckle; holes (enclosed background, e.g. skin as bright as the wall) are filled.
//! The result then goes through [`crate::contour::body_mask`]'s checks.

use crate::contour::MaskError;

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
    let (w, h) = (width as usize, height as usize);
    if photo.len() != 3 * w * h || plate.len() != 3 * w * h {
        return Err(MaskError::Size { got: photo.len().min(plate.len()) / 3, width, height });
    }
    let raw: Vec<bool> = photo
        .chunks_exact(3)
        .zip(plate.chunks_exact(3))
        .map(|(p, q)| p.iter().zip(q).map(|(a, b)| a.abs_diff(*b)).max().unwrap_or(0) > threshold)
        .collect();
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
    // Fill holes: background not reachable from the image border is the person.
    let mut outside = vec![false; w * h];
    let mut stack: Vec<usize> = Vec::new();
    for k in 0..w * h {
        let (i, j) = (k % w, k / w);
        if (i == 0 || j == 0 || i + 1 == w || j + 1 == h) && !voted[k] {
            outside[k] = true;
            stack.push(k);
        }
    }
    while let Some(k) = stack.pop() {
        let (i, j) = (k % w, k / w);
        let mut visit = |n: usize| {
            if !voted[n] && !outside[n] {
                outside[n] = true;
                stack.push(n);
            }
        };
        if i > 0 {
            visit(k - 1);
        }
        if i + 1 < w {
            visit(k + 1);
        }
        if j > 0 {
            visit(k - w);
        }
        if j + 1 < h {
            visit(k + w);
        }
    }
    Ok(outside.iter().map(|&o| if o { 0 } else { 255 }).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let mut seed = 1u32;
        let mut noise = || {
            seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12345);
            ((seed >> 16) % 13) as i32 - 6
        };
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
}
