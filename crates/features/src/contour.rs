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
    #[error("{grey_percent:.0}% of the pixels are neither black nor white: this looks like a photo, not a mask")]
    NotAMask { grey_percent: f64 },
    #[error("the body covers only {percent:.2}% of the image: the mask is empty or the person is a speck")]
    TooSmall { percent: f64 },
    #[error("the mask covers {percent:.0}% of the image: that is not a person seen whole (an inverted mask?)")]
    TooLarge { percent: f64 },
    #[error("two large blobs ({largest} and {second} pixels): two people, or one split in two")]
    TwoBodies { largest: usize, second: usize },
    #[error("the body touches the image border: it is cut off; the whole person must be in the picture")]
    TouchesBorder,
    #[error(
        "the feet are not below the camera's horizon: the body cannot be placed on the ground (check the camera's height and rotation)"
    )]
    NoGround,
}

/// Limits of [`body_mask`]: the body covers at least `MIN` and at most `MAX` of the
/// image; a second blob of `SECOND` × the largest's area is a second person; more
/// than `GREY` of the pixels in 32..224 make it a photo.
pub const BODY_FRACTION_MIN: f64 = 0.002;
pub const BODY_FRACTION_MAX: f64 = 0.9;
pub const SECOND_BLOB_FRACTION: f64 = 0.2;
pub const GREY_FRACTION_MAX: f64 = 0.05;

/// A region apart from the person at least this fraction of the person's area is
/// worth telling the user about (noise specks are far smaller).
pub const NOTABLE_LEFT_OUT_FRACTION: f64 = 0.005;

/// The person [`kept_body`] found in a user's mask, and the regions it left out.
#[derive(Clone, Debug, PartialEq)]
pub struct KeptBody {
    /// The person, 0/255, `width × height` row-major.
    pub mask: Vec<u8>,
    /// The person's area (px).
    pub body_px: usize,
    /// Areas (px) of the regions apart from the person of at least
    /// [`NOTABLE_LEFT_OUT_FRACTION`] of its area, largest first (left out).
    pub notable_left_out_px: Vec<usize>,
}

impl KeptBody {
    /// What a user should be told about the regions left out, if any was notable.
    pub fn note(&self) -> Option<String> {
        let n = self.notable_left_out_px.len();
        let total: usize = self.notable_left_out_px.iter().sum();
        (n > 0).then(|| {
            format!(
                "{n} region{} apart from the person ({total} px, {:.1}% of its area) left out: the largest region is taken as the person",
                if n == 1 { "" } else { "s" },
                100.0 * total as f64 / self.body_px.max(1) as f64
            )
        })
    }
}

/// The single person of a user's mask (`width × height`, > 127 is body) as 0/255:
/// its largest 8-connected blob, specks dropped ([`kept_body`], without the note).
pub fn body_mask(mask: &[u8], width: u32, height: u32) -> Result<Vec<u8>, MaskError> {
    kept_body(mask, width, height).map(|k| k.mask)
}

/// The single person of a user's mask (`width × height`, > 127 is body): its largest
/// 8-connected blob, the other regions left out (and the notable ones listed);
/// refused (see [`MaskError`]) when it is a photo, empty, nearly the whole image, two
/// people, or cut off by the border.
pub fn kept_body(mask: &[u8], width: u32, height: u32) -> Result<KeptBody, MaskError> {
    use imageproc::region_labelling::{Connectivity, connected_components};
    let (w, h) = (width as usize, height as usize);
    if mask.len() != w * h || w == 0 || h == 0 {
        return Err(MaskError::Size { got: mask.len(), width, height });
    }
    let grey = mask.iter().filter(|&&p| (32..224).contains(&p)).count() as f64 / mask.len() as f64;
    if grey > GREY_FRACTION_MAX {
        return Err(MaskError::NotAMask { grey_percent: grey * 100.0 });
    }
    let binary: Vec<u8> = mask.iter().map(|&p| if p > 127 { 255 } else { 0 }).collect();
    let img = GrayImage::from_raw(width, height, binary).ok_or(MaskError::Empty)?;
    let labels = connected_components(&img, Connectivity::Eight, image::Luma([0u8]));
    let mut areas: Vec<usize> = Vec::new();
    for &l in labels.as_raw() {
        if l > 0 {
            if areas.len() < l as usize {
                areas.resize(l as usize, 0);
            }
            areas[l as usize - 1] += 1;
        }
    }
    let fraction = areas.iter().sum::<usize>() as f64 / mask.len() as f64;
    if areas.is_empty() {
        return Err(MaskError::Empty);
    }
    if fraction < BODY_FRACTION_MIN {
        return Err(MaskError::TooSmall { percent: fraction * 100.0 });
    }
    if fraction > BODY_FRACTION_MAX {
        return Err(MaskError::TooLarge { percent: fraction * 100.0 });
    }
    let mut order: Vec<usize> = (0..areas.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(areas[i]));
    let (largest, second) = (areas[order[0]], order.get(1).map_or(0, |&i| areas[i]));
    if second as f64 >= SECOND_BLOB_FRACTION * largest as f64 {
        return Err(MaskError::TwoBodies { largest, second });
    }
    let keep = order[0] as u32 + 1;
    let body: Vec<u8> = labels.as_raw().iter().map(|&l| if l == keep { 255 } else { 0 }).collect();
    let touches = (0..w).any(|i| body[i] > 0 || body[(h - 1) * w + i] > 0)
        || (0..h).any(|j| body[j * w] > 0 || body[j * w + w - 1] > 0);
    if touches {
        return Err(MaskError::TouchesBorder);
    }
    let notable_left_out_px = order[1..]
        .iter()
        .map(|&i| areas[i])
        .take_while(|&a| a as f64 >= NOTABLE_LEFT_OUT_FRACTION * largest as f64)
        .collect();
    Ok(KeptBody { mask: body, body_px: largest, notable_left_out_px })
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
    fn body_masks_are_checked() {
        let one = disc(200, 200, 100.0, 90.0, 40.0);
        let mut speck = one.clone();
        speck[5 * 200 + 5] = 255;
        assert_eq!(body_mask(&speck, 200, 200).expect("one body"), one, "a speck is dropped");
        let two: Vec<u8> =
            one.iter().zip(disc(200, 200, 30.0, 170.0, 20.0)).map(|(a, b)| a.max(&b).to_owned()).collect();
        assert!(matches!(body_mask(&two, 200, 200), Err(MaskError::TwoBodies { .. })));
        assert!(matches!(body_mask(&disc(200, 200, 100.0, 190.0, 40.0), 200, 200), Err(MaskError::TouchesBorder)));
        assert!(matches!(body_mask(&[0; 400], 20, 20), Err(MaskError::Empty)));
        assert!(matches!(body_mask(&[255; 400], 20, 20), Err(MaskError::TooLarge { .. })));
        assert!(matches!(body_mask(&[128; 400], 20, 20), Err(MaskError::NotAMask { .. })));
        assert!(matches!(body_mask(&[0; 399], 20, 20), Err(MaskError::Size { .. })));
    }

    #[test]
    fn kept_body_names_the_regions_it_left_out() {
        let (w, h) = (60u32, 60u32);
        let mask = |extra: &dyn Fn(u32, u32) -> bool| -> Vec<u8> {
            (0..w * h)
                .map(|k| {
                    let (i, j) = (k % w, k / w);
                    let body = (20..40).contains(&i) && (5..55).contains(&j);
                    if body || extra(i, j) { 255 } else { 0 }
                })
                .collect()
        };
        // A speck (1 px, 0.1% of the 1000 px person) is dropped without a word.
        let speck = kept_body(&mask(&|i, j| i == 5 && j == 5), w, h).expect("a person");
        assert_eq!((speck.body_px, speck.notable_left_out_px.len(), speck.note()), (1000, 0, None));
        // A bag (8 × 8 px, 6.4% of its area) is left out and named.
        let bag = kept_body(&mask(&|i, j| (2..10).contains(&i) && (45..53).contains(&j)), w, h).expect("a person");
        assert_eq!(bag.notable_left_out_px, vec![64]);
        assert_eq!(bag.mask.iter().filter(|&&m| m == 255).count(), 1000);
        assert!(bag.note().is_some_and(|n| n.contains("1 region") && n.contains("64 px") && n.contains("6.4%")));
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
