//! Scale-aware silhouette descriptors for calibrated cameras.
//!
//! With a calibrated camera the silhouette's absolute size and position carry the
//! body's height (the feet stand on y = 0, the camera's pose is known), so these
//! descriptors do not normalise scale or position away.

use crate::contour::resample;
use bodyshape_camera::Camera;

/// Contour points resampled by [`contour_descriptor`].
pub const CONTOUR_POINTS: usize = 64;

/// `[2 × CONTOUR_POINTS]` normalised camera coordinates `((u − cx)/fx, (v − cy)/fy)`
/// of the outer contour (px, from [`crate::contour::outer_contour`]) resampled by arc length from
/// its topmost point.
pub fn contour_descriptor(contour: &[(f64, f64)], camera: &Camera) -> Vec<f32> {
    resample(contour, CONTOUR_POINTS)
        .into_iter()
        .flat_map(|(u, v)| [((u - camera.cx) / camera.fx) as f32, ((v - camera.cy) / camera.fy) as f32])
        .collect()
}

/// Grid of [`distance_descriptor`]: columns × rows.
pub const DISTANCE_GRID: (usize, usize) = (12, 20);

/// Centres (px) of the [`DISTANCE_GRID`] cells over a `width × height` image, row by row.
fn grid_points(width: u32, height: u32) -> Vec<(f64, f64)> {
    let (gx, gy) = DISTANCE_GRID;
    (0..gy)
        .flat_map(|j| {
            (0..gx).map(move |i| {
                (((i as f64 + 0.5) / gx as f64) * width as f64, ((j as f64 + 0.5) / gy as f64) * height as f64)
            })
        })
        .collect()
}

/// Distance (px) from `p` to the closed polyline `ring`: the nearest vertex, then
/// its two segments.
fn distance_to_ring(p: (f64, f64), ring: &[(f64, f64)]) -> f64 {
    let d2 = |q: (f64, f64)| (q.0 - p.0).powi(2) + (q.1 - p.1).powi(2);
    let (k, best) = ring.iter().enumerate().fold((0, f64::INFINITY), |acc, (k, &q)| {
        let d = d2(q);
        if d < acc.1 { (k, d) } else { acc }
    });
    let n = ring.len();
    let segment = |a: (f64, f64), b: (f64, f64)| {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let l2 = dx * dx + dy * dy;
        let t = if l2 > 0.0 { (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
        d2((a.0 + t * dx, a.1 + t * dy))
    };
    let near = segment(ring[(k + n - 1) % n], ring[k]).min(segment(ring[k], ring[(k + 1) % n]));
    best.min(near).sqrt()
}

/// Whether `p` lies inside the closed polyline `ring` (even–odd rule).
fn inside_ring(p: (f64, f64), ring: &[(f64, f64)]) -> bool {
    let n = ring.len();
    let mut inside = false;
    for k in 0..n {
        let (a, b) = (ring[k], ring[(k + 1) % n]);
        if (a.1 > p.1) != (b.1 > p.1) && p.0 < a.0 + (p.1 - a.1) / (b.1 - a.1) * (b.0 - a.0) {
            inside = !inside;
        }
    }
    inside
}

/// Signed distance (px, positive inside) from the centres of a [`DISTANCE_GRID`]
/// over the whole image to the body's outer contour (px, from [`crate::contour::outer_contour`]),
/// divided by the focal length so it reads as a distance at unit depth. The
/// outline alone decides, so holes in a mask do not change it.
pub fn distance_descriptor(contour: &[(f64, f64)], camera: &Camera) -> Vec<f32> {
    grid_points(camera.width, camera.height)
        .into_iter()
        .map(|p| {
            let d = distance_to_ring(p, contour);
            let signed = if inside_ring(p, contour) { d } else { -d };
            (signed / camera.fx) as f32
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contour::outer_contour;

    fn cam() -> Camera {
        bodyshape_camera::Rig::default_rig().views[0].1.clone()
    }

    fn rect(i0: u32, i1: u32, j0: u32, j1: u32) -> Vec<u8> {
        (0..600 * 1000)
            .map(|k| if (i0..i1).contains(&(k % 600)) && (j0..j1).contains(&(k / 600)) { 255 } else { 0 })
            .collect()
    }

    fn outline(mask: &[u8]) -> Vec<(f64, f64)> {
        outer_contour(mask, 600, 1000).expect("body")
    }

    #[test]
    fn descriptors_keep_size_and_sign() {
        let c = cam();
        let small = contour_descriptor(&outline(&rect(250, 350, 300, 700)), &c);
        let big = contour_descriptor(&outline(&rect(200, 400, 200, 800)), &c);
        assert_eq!(small.len(), 2 * CONTOUR_POINTS);
        // A taller silhouette reaches higher: its top point has the smaller v.
        assert!(big[1] < small[1]);
        let d = distance_descriptor(&outline(&rect(200, 400, 200, 800)), &c);
        assert_eq!(d.len(), DISTANCE_GRID.0 * DISTANCE_GRID.1);
        // Centre cell inside (positive), a corner cell outside (negative).
        assert!(d[(DISTANCE_GRID.1 / 2) * DISTANCE_GRID.0 + DISTANCE_GRID.0 / 2] > 0.0);
        assert!(d[0] < 0.0);
    }

    #[test]
    fn distances_match_an_exact_distance_transform_and_ignore_holes() {
        use imageproc::distance_transform::euclidean_squared_distance_transform;
        let c = cam();
        let mut mask = rect(180, 420, 150, 850);
        let (gx, gy) = DISTANCE_GRID;
        let d = distance_descriptor(&outline(&mask), &c);
        // imageproc's exact transform: distance from each pixel to the nearest body
        // pixel (outside) or background pixel (inside). Ours is measured from the grid
        // point to the outline through the boundary pixels' centres: the two differ by
        // up to ½ px (grid point vs pixel) plus 1 px (outline vs first background pixel).
        let img = |m: &[u8]| image::GrayImage::from_raw(600, 1000, m.to_vec()).expect("size");
        let inverse: Vec<u8> = mask.iter().map(|&m| 255 - m).collect();
        let (to_body, to_bg) =
            (euclidean_squared_distance_transform(&img(&mask)), euclidean_squared_distance_transform(&img(&inverse)));
        for j in 0..gy {
            for i in 0..gx {
                let (x, y) =
                    (((i as f64 + 0.5) / gx as f64 * 600.0) as u32, ((j as f64 + 0.5) / gy as f64 * 1000.0) as u32);
                let exact = if mask[(y * 600 + x) as usize] > 127 {
                    to_bg.get_pixel(x, y)[0].sqrt()
                } else {
                    -to_body.get_pixel(x, y)[0].sqrt()
                };
                let ours = d[j * gx + i] as f64 * c.fx;
                assert!((ours - exact).abs() <= 1.6, "cell ({i}, {j}): {ours} vs {exact}");
            }
        }
        // A hole at a grid centre changes nothing.
        for k in [500 * 600 + 325, 500 * 600 + 326, 501 * 600 + 325] {
            mask[k] = 0;
        }
        assert_eq!(distance_descriptor(&outline(&mask), &c), d);
    }
}
