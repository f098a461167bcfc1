//! Regions of boolean pixel sets `[H·W]`: the largest 4-connected region with its
//! holes filled, neighbours, flood of the complement, bounding boxes.

/// The largest 4-connected region of `set` (`[H·W]`) with its holes filled.
pub(crate) fn largest_region_filled(set: &[bool], w: usize, h: usize) -> Vec<bool> {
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
pub(crate) fn neighbours(k: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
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
pub(crate) fn filled(set: &[bool], w: usize, h: usize) -> Vec<bool> {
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
pub(crate) fn spread_outside(set: &[bool], outside: &mut [bool], mut stack: Vec<usize>, w: usize, h: usize) {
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
pub(crate) fn bounding_box(set: &[bool], w: usize, h: usize) -> Option<(usize, usize, usize, usize)> {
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
