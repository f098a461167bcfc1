//! The outer contour of a silhouette mask.

use image::GrayImage;
use imageproc::contours::{BorderType, find_contours};

/// Why a mask holds no usable body.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MaskError {
    #[error("mask is {got} pixels, the camera says {width}×{height}")]
    Size { got: usize, width: u32, height: u32 },
    #[error("mask is empty: no body pixels")]
    Empty,
}

/// The longest outer contour (pixel centres, u = i + ½, v = j + ½) of `mask`
/// (`width × height`, > 127 is body), in imageproc's tracing order. Contours are
/// traced in the body's bounding box only (the rest of the image holds none).
pub fn outer_contour(mask: &[u8], width: u32, height: u32) -> Result<Vec<(f64, f64)>, MaskError> {
    let (w, h) = (width as usize, height as usize);
    if mask.len() != w * h {
        return Err(MaskError::Size { got: mask.len(), width, height });
    }
    let (mut i0, mut i1, mut j0, mut j1) = (usize::MAX, 0, usize::MAX, 0);
    for (j, row) in mask.chunks_exact(w.max(1)).enumerate() {
        if let Some(first) = row.iter().position(|&m| m > 127) {
            let last = row.iter().rposition(|&m| m > 127).unwrap_or(first);
            (i0, i1, j0, j1) = (i0.min(first), i1.max(last), j0.min(j), j);
        }
    }
    if i0 == usize::MAX {
        return Err(MaskError::Empty);
    }
    // A one-pixel empty frame around the box, so contours close inside the crop.
    let (cw, ch) = (i1 - i0 + 3, j1 - j0 + 3);
    let mut crop = vec![0u8; cw * ch];
    for j in j0..=j1 {
        for i in i0..=i1 {
            if mask[j * w + i] > 127 {
                crop[(j - j0 + 1) * cw + (i - i0 + 1)] = 255;
            }
        }
    }
    let img = GrayImage::from_raw(cw as u32, ch as u32, crop).ok_or(MaskError::Empty)?;
    let best = find_contours::<u32>(&img)
        .into_iter()
        .filter(|c| c.border_type == BorderType::Outer)
        .max_by_key(|c| c.points.len())
        .ok_or(MaskError::Empty)?;
    let (du, dv) = (i0 as f64 - 0.5, j0 as f64 - 0.5);
    Ok(best.points.iter().map(|p| (p.x as f64 + du, p.y as f64 + dv)).collect())
}

/// Length (px) of a closed polyline.
pub fn perimeter(points: &[(f64, f64)]) -> f64 {
    (0..points.len())
        .map(|i| {
            let (a, b) = (points[i], points[(i + 1) % points.len()]);
            ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt()
        })
        .sum()
}

/// `n` points spaced evenly by arc length along the closed contour, starting at its
/// topmost point (smallest v, then smallest u) and keeping the tracing direction.
pub fn resample(points: &[(f64, f64)], n: usize) -> Vec<(f64, f64)> {
    if points.is_empty() || n == 0 {
        return Vec::new();
    }
    let start = (0..points.len())
        .min_by(|&a, &b| points[a].1.total_cmp(&points[b].1).then(points[a].0.total_cmp(&points[b].0)))
        .unwrap_or(0);
    let ring: Vec<(f64, f64)> = (0..points.len()).map(|k| points[(start + k) % points.len()]).collect();
    let total = perimeter(&ring);
    if total <= 0.0 {
        return vec![ring[0]; n];
    }
    let step = total / n as f64;
    let mut out = Vec::with_capacity(n);
    let (mut seg, mut walked) = (0usize, 0.0f64);
    for k in 0..n {
        let target = k as f64 * step;
        loop {
            let (a, b) = (ring[seg % ring.len()], ring[(seg + 1) % ring.len()]);
            let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
            if walked + len >= target || seg >= ring.len() {
                let t = if len > 0.0 { ((target - walked) / len).clamp(0.0, 1.0) } else { 0.0 };
                out.push((a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t));
                break;
            }
            walked += len;
            seg += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc(w: u32, h: u32, cx: f64, cy: f64, r: f64) -> Vec<u8> {
        (0..w * h)
            .map(|k| {
                let (i, j) = ((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
                if (i - cx).powi(2) + (j - cy).powi(2) <= r * r { 255 } else { 0 }
            })
            .collect()
    }

    #[test]
    fn contour_of_a_disc_is_its_circle() {
        let m = disc(200, 200, 100.0, 90.0, 40.0);
        let c = outer_contour(&m, 200, 200).expect("body");
        let p = perimeter(&c);
        assert!((p - 2.0 * std::f64::consts::PI * 40.0).abs() / p < 0.1, "perimeter {p}");
        let r = resample(&c, 64);
        assert_eq!(r.len(), 64);
        // Starts at the top of the disc.
        assert!((r[0].1 - 50.5).abs() < 1.5, "{:?}", r[0]);
        assert!(matches!(outer_contour(&[0; 100], 10, 10), Err(MaskError::Empty)));
        assert!(matches!(outer_contour(&[0; 99], 10, 10), Err(MaskError::Size { .. })));
    }
}
