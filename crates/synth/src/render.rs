//! Image layers of one view, from the rasterised z-buffer: mask, depth, normals,
//! Lambertian shading, an RGB "photo" over a background, and edges (the outer
//! contour plus internal depth discontinuities, the cues of Guan et al. 2009).

use crate::camera::Camera;
use crate::raster::{Frame, rasterise};
use bodyshape_geometry::Mesh;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use std::str::FromStr;

/// One renderable layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layer {
    Mask,
    Depth,
    Normals,
    Shading,
    Photo,
    Edges,
}

impl FromStr for Layer {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s {
            "mask" => Self::Mask,
            "depth" => Self::Depth,
            "normals" => Self::Normals,
            "shading" => Self::Shading,
            "photo" => Self::Photo,
            "edges" => Self::Edges,
            other => {
                return Err(format!(
                    "unknown render layer '{other}' (known: mask, depth, normals, shading, photo, edges)"
                ));
            }
        })
    }
}

impl Layer {
    /// File-name stem of the layer.
    pub fn name(self) -> &'static str {
        match self {
            Self::Mask => "mask",
            Self::Depth => "depth",
            Self::Normals => "normals",
            Self::Shading => "shading",
            Self::Photo => "photo",
            Self::Edges => "edges",
        }
    }
}

/// Directional light plus ambient, and the body's albedo.
#[derive(Clone, Copy, Debug)]
pub struct Lighting {
    /// Unit vector toward the light (world frame).
    pub direction: Vector3<f64>,
    /// Ambient fraction in [0, 1].
    pub ambient: f64,
    /// Skin albedo, linear RGB in [0, 1].
    pub albedo: [f64; 3],
}

impl Default for Lighting {
    fn default() -> Self {
        Self { direction: Vector3::new(0.3, 0.8, 0.5).normalize(), ambient: 0.3, albedo: [0.85, 0.66, 0.55] }
    }
}

/// What the photo's body stands in front of.
#[derive(Clone, Copy, Debug)]
pub enum Background {
    Flat([u8; 3]),
    Gradient([u8; 3], [u8; 3]),
    /// Smooth random blobs from a seed.
    Texture(u64),
}

/// The layers of one view (row-major, `j * width + i`); absent ones were not asked for.
#[derive(Clone, Debug, Default)]
pub struct Images {
    pub width: u32,
    pub height: u32,
    /// 255 body, 0 background.
    pub mask: Vec<u8>,
    /// Camera depth (m), +∞ outside the body.
    pub depth: Option<Vec<f32>>,
    /// Unit normals in the camera frame (x right, y down, z forward), zero outside.
    pub normals: Option<Vec<[f32; 3]>>,
    /// Lambertian shading in [0, 255], 0 outside.
    pub shading: Option<Vec<u8>>,
    /// RGB photo.
    pub photo: Option<Vec<[u8; 3]>>,
    /// 255 on edges.
    pub edges: Option<Vec<u8>>,
}

/// Depth jump (m) between neighbouring pixels that counts as an internal edge.
pub const DEPTH_EDGE_M: f32 = 0.03;

/// Renders the asked-for layers of `mesh` seen by `camera` (the mask always).
pub fn render(mesh: &Mesh, camera: &Camera, layers: &[Layer], lighting: &Lighting, background: Background) -> Images {
    if layers.iter().all(|&l| l == Layer::Mask) {
        let mask = crate::raster::rasterise_mask(mesh, camera);
        return Images { width: camera.width, height: camera.height, mask, ..Default::default() };
    }
    let frame = rasterise(mesh, camera);
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut out = Images { width: camera.width, height: camera.height, mask: frame.mask(), ..Default::default() };
    let want = |l: Layer| layers.contains(&l);
    if want(Layer::Depth) {
        out.depth = Some(frame.depth.clone());
    }
    if want(Layer::Edges) {
        out.edges = Some(edges(&frame, w, h));
    }
    if want(Layer::Normals) || want(Layer::Shading) || want(Layer::Photo) {
        let normals = pixel_normals(mesh, camera, &frame);
        let light_cam = camera.rotation * lighting.direction;
        let shade: Vec<f64> = normals
            .iter()
            .zip(&frame.triangle)
            .map(|(n, &t)| {
                if t == crate::raster::NO_TRIANGLE {
                    return 0.0;
                }
                let lambert =
                    (n[0] as f64 * light_cam.x + n[1] as f64 * light_cam.y + n[2] as f64 * light_cam.z).max(0.0);
                lighting.ambient + (1.0 - lighting.ambient) * lambert
            })
            .collect();
        if want(Layer::Shading) {
            out.shading = Some(shade.iter().map(|s| (s * 255.0).round().clamp(0.0, 255.0) as u8).collect());
        }
        if want(Layer::Photo) {
            let bg = background_image(background, w, h);
            out.photo = Some(
                (0..w * h)
                    .map(|k| {
                        if frame.covered(k) {
                            lighting.albedo.map(|a| (a * shade[k] * 255.0).round().clamp(0.0, 255.0) as u8)
                        } else {
                            bg[k]
                        }
                    })
                    .collect(),
            );
        }
        if want(Layer::Normals) {
            out.normals = Some(normals);
        }
    }
    out
}

/// Per-pixel unit normals (camera frame): vertex normals interpolated with
/// perspective-correct barycentrics of the visible triangle.
fn pixel_normals(mesh: &Mesh, camera: &Camera, frame: &Frame) -> Vec<[f32; 3]> {
    let vn = mesh.vertex_normals();
    let w = camera.width as usize;
    frame
        .triangle
        .iter()
        .enumerate()
        .map(|(k, &t)| {
            if t == crate::raster::NO_TRIANGLE {
                return [0.0; 3];
            }
            let tri = mesh.triangles[t as usize];
            let p = tri.map(|i| camera.project(&mesh.vertex(i as usize)));
            let c = ((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
            let e = |a: usize, b: usize| (p[b].u - p[a].u) * (c.1 - p[a].v) - (p[b].v - p[a].v) * (c.0 - p[a].u);
            let (b0, b1, b2) = (e(1, 2) / p[0].z, e(2, 0) / p[1].z, e(0, 1) / p[2].z);
            let s = b0 + b1 + b2;
            let n = if s.abs() > 1e-300 {
                (vn[tri[0] as usize] * b0 + vn[tri[1] as usize] * b1 + vn[tri[2] as usize] * b2) / s
            } else {
                vn[tri[0] as usize]
            };
            let n = camera.rotation * n.try_normalize(1e-12).unwrap_or_else(Vector3::z);
            [n.x as f32, n.y as f32, n.z as f32]
        })
        .collect()
}

/// Outer contour (body pixels with a background 4-neighbour) and internal edges
/// (body pixels whose 4-neighbour is nearer by more than [`DEPTH_EDGE_M`]).
fn edges(frame: &Frame, w: usize, h: usize) -> Vec<u8> {
    let mut e = vec![0u8; w * h];
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            if !frame.covered(k) {
                continue;
            }
            let neighbours = [
                (i > 0).then(|| k - 1),
                (i + 1 < w).then(|| k + 1),
                (j > 0).then(|| k - w),
                (j + 1 < h).then(|| k + w),
            ];
            let d = frame.depth[k];
            let edge = neighbours.iter().any(|n| match n {
                None => true,
                Some(n) => !frame.covered(*n) || frame.depth[*n] < d - DEPTH_EDGE_M,
            });
            if edge {
                e[k] = 255;
            }
        }
    }
    e
}

/// The background alone, `[w·h]` RGB: what a camera sees with nobody in front of it
/// (a background plate).
pub fn background_image(bg: Background, w: usize, h: usize) -> Vec<[u8; 3]> {
    match bg {
        Background::Flat(c) => vec![c; w * h],
        Background::Gradient(a, b) => (0..w * h)
            .map(|k| {
                let t = (k / w) as f64 / (h.max(2) - 1) as f64;
                [0, 1, 2].map(|c| (a[c] as f64 * (1.0 - t) + b[c] as f64 * t).round() as u8)
            })
            .collect(),
        Background::Texture(seed) => {
            // A few random smooth blobs over a random base colour.
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let base: [f64; 3] =
                [rng.random_range(40.0..220.0), rng.random_range(40.0..220.0), rng.random_range(40.0..220.0)];
            let blobs: Vec<(f64, f64, f64, [f64; 3])> = (0..12)
                .map(|_| {
                    (
                        rng.random_range(0.0..w as f64),
                        rng.random_range(0.0..h as f64),
                        rng.random_range(30.0..200.0),
                        [rng.random_range(-80.0..80.0), rng.random_range(-80.0..80.0), rng.random_range(-80.0..80.0)],
                    )
                })
                .collect();
            (0..w * h)
                .map(|k| {
                    let (x, y) = ((k % w) as f64, (k / w) as f64);
                    let mut c = base;
                    for (bx, by, r, d) in &blobs {
                        let f = (-((x - bx).powi(2) + (y - by).powi(2)) / (r * r)).exp();
                        for q in 0..3 {
                            c[q] += d[q] * f;
                        }
                    }
                    c.map(|v| v.round().clamp(0.0, 255.0) as u8)
                })
                .collect()
        }
    }
}
