//! Synthetic raw scans: what a multi-camera depth scanner would deliver for a body.
//!
//! A ring of 4–8 depth cameras (1.6–2.2 m away, 0.5–1.5 m high, aimed at the body's
//! middle) is rasterised with the z-buffer; every covered pixel is back-projected to a
//! 3D point, Gaussian noise is added, and surface seen at a grazing angle (more than
//! 78° off the view ray) is dropped as real sensors do. Holes come naturally (the top
//! of the head, armpits, crotch, the insides of the legs) plus a few cut-out patches.
//! Markers are template vertices (landmarks first, then spread over the body) whose
//! true positions get Gaussian noise.

use crate::camera::Camera;
use crate::raster::rasterise;
use bodyshape_geometry::Mesh;
use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Scanner settings.
#[derive(Clone, Debug)]
pub struct ScanConfig {
    /// Depth cameras, drawn uniformly from this range.
    pub cameras: (usize, usize),
    /// Depth image size (pixels) of each camera.
    pub width: u32,
    pub height: u32,
    /// Noise of each point's coordinates (m, per axis).
    pub point_noise_m: f64,
    /// Cut-out patches, drawn uniformly from this range, each a ball of 3–6 cm radius.
    pub cutouts: (usize, usize),
    /// Marker count and the noise of their positions (m, per axis).
    pub markers: usize,
    pub marker_noise_m: f64,
    /// Largest angle between the view ray and the surface normal that still returns
    /// a point (rad).
    pub max_view_angle: f64,
}

impl Default for ScanConfig {
    fn default() -> Self {
        Self {
            cameras: (4, 8),
            width: 360,
            height: 600,
            point_noise_m: 0.002,
            cutouts: (2, 4),
            markers: 40,
            marker_noise_m: 0.005 / 3f64.sqrt(),
            max_view_angle: 78f64.to_radians(),
        }
    }
}

/// One synthetic scan: points `[P]` (m, world) with their unit normals (estimated
/// from the surface the point came from), and markers (template vertex → noisy
/// position, m).
#[derive(Clone, Debug)]
pub struct Scan {
    pub points: Vec<Vector3<f64>>,
    pub normals: Vec<Vector3<f64>>,
    pub markers: Vec<(u32, Vector3<f64>)>,
    pub cameras: Vec<Camera>,
}

/// A camera at `position` looking at `target`, y up (OpenCV frame: x right, y down).
pub fn look_at(position: Vector3<f64>, target: Vector3<f64>, width: u32, height: u32, focal_px: f64) -> Camera {
    let forward = (target - position).normalize();
    let right = forward.cross(&Vector3::y()).normalize();
    let down = forward.cross(&right);
    let rotation = Matrix3::from_rows(&[right.transpose(), down.transpose(), forward.transpose()]);
    Camera {
        width,
        height,
        fx: focal_px,
        fy: focal_px,
        cx: width as f64 / 2.0,
        cy: height as f64 / 2.0,
        position,
        rotation,
    }
}

/// The ring of depth cameras around a body standing at the origin.
pub fn scanner_cameras(config: &ScanConfig, rng: &mut impl Rng) -> Vec<Camera> {
    let n = rng.random_range(config.cameras.0.max(1)..=config.cameras.1.max(config.cameras.0.max(1)));
    let phase = rng.random::<f64>() * std::f64::consts::TAU;
    (0..n)
        .map(|k| {
            let azimuth = phase + std::f64::consts::TAU * (k as f64 + 0.3 * (rng.random::<f64>() - 0.5)) / n as f64;
            let distance = rng.random_range(1.6..2.2);
            let height = if k % 2 == 0 { rng.random_range(0.5..0.9) } else { rng.random_range(1.1..1.5) };
            let position = Vector3::new(distance * azimuth.sin(), height, distance * azimuth.cos());
            let target = Vector3::new(0.0, 0.9, 0.0);
            // The whole body (about 2.1 m tall) fits the image's height at this distance.
            let focal = config.height as f64 * 0.5 * (distance - 0.3) / 1.25;
            look_at(position, target, config.width, config.height, focal)
        })
        .collect()
}

/// Scans `mesh` (a closed body, m, world): points, normals and markers at
/// `marker_vertices` of the mesh (same topology as the template).
pub fn scan(mesh: &Mesh, marker_vertices: &[u32], config: &ScanConfig, rng: &mut impl Rng) -> Scan {
    let cameras = scanner_cameras(config, rng);
    let min_cos = config.max_view_angle.cos();
    let mut points = Vec::new();
    let mut normals = Vec::new();
    for cam in &cameras {
        let frame = rasterise(mesh, cam);
        let w = cam.width as usize;
        let r_t = cam.rotation.transpose();
        for (k, &t) in frame.triangle.iter().enumerate() {
            if t == crate::raster::NO_TRIANGLE {
                continue;
            }
            let (i, j) = (k % w, k / w);
            let z = frame.depth[k] as f64;
            let ray = Vector3::new((i as f64 + 0.5 - cam.cx) / cam.fx, (j as f64 + 0.5 - cam.cy) / cam.fy, 1.0);
            let world = cam.position + r_t * (ray * z);
            let [a, b, c] = mesh.corners(t as usize);
            let n = (b - a).cross(&(c - a));
            let Some(n) = n.try_normalize(1e-20) else { continue };
            let view = (cam.position - world).normalize();
            if n.dot(&view) < min_cos {
                continue;
            }
            points.push(world + gaussian(config.point_noise_m, rng));
            normals.push(n);
        }
    }
    // Cut-out patches around random scan points.
    let cut = rng.random_range(config.cutouts.0..=config.cutouts.1.max(config.cutouts.0));
    for _ in 0..cut {
        if points.is_empty() {
            break;
        }
        let centre = points[rng.random_range(0..points.len())];
        let radius = rng.random_range(0.03..0.06);
        let keep: Vec<bool> = points.iter().map(|p| (p - centre).norm() > radius).collect();
        let mut k = 0;
        points.retain(|_| {
            k += 1;
            keep[k - 1]
        });
        let mut k = 0;
        normals.retain(|_| {
            k += 1;
            keep[k - 1]
        });
    }
    let markers = marker_vertices
        .iter()
        .filter(|&&v| (v as usize) < mesh.vertices.len())
        .map(|&v| (v, mesh.vertex(v as usize) + gaussian(config.marker_noise_m, rng)))
        .collect();
    Scan { points, normals, markers, cameras }
}

/// An isotropic Gaussian offset with standard deviation `sigma` per axis (m).
fn gaussian(sigma: f64, rng: &mut impl Rng) -> Vector3<f64> {
    let mut g = || -> f64 { StandardNormal.sample(rng) };
    Vector3::new(g(), g(), g()) * sigma.max(0.0)
}

/// Binary little-endian PLY of a point cloud with normals (`x y z nx ny nz`, float).
pub fn point_cloud_ply(points: &[Vector3<f64>], normals: &[Vector3<f64>]) -> Vec<u8> {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment bodyshape synthetic scan: meters, world frame (y up)\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\nend_header\n",
        points.len()
    );
    let mut out = header.into_bytes();
    out.reserve(points.len() * 24);
    for (p, n) in points.iter().zip(normals) {
        for c in p.iter().chain(n.iter()) {
            out.extend_from_slice(&(*c as f32).to_le_bytes());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn a_box_scanned_from_a_ring_gives_points_on_its_surface() {
        let mesh = bodyshape_geometry::primitives::cuboid([-0.2, 0.0, -0.15], [0.2, 1.8, 0.15]);
        let config = ScanConfig { point_noise_m: 0.0, cutouts: (0, 0), ..ScanConfig::default() };
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let s = scan(&mesh, &[0, 7], &config, &mut rng);
        assert!(s.points.len() > 10_000, "{} points", s.points.len());
        for p in &s.points {
            let d = [p.x.abs() - 0.2, p.y - 0.9, p.z.abs() - 0.15];
            // On a face: one coordinate at its bound, the others inside.
            let on_side = (d[0].abs() < 1e-4 && p.z.abs() <= 0.15 + 1e-4)
                || (d[2].abs() < 1e-4 && p.x.abs() <= 0.2 + 1e-4)
                || ((p.y - 1.8).abs() < 1e-4 || p.y.abs() < 1e-4);
            assert!(on_side, "{p:?} is not on the box");
        }
        assert_eq!(s.markers.len(), 2);
        assert!((s.markers[1].1 - mesh.vertex(7)).norm() < 0.05);
    }
}
