//! A software z-buffer rasteriser with the top-left fill rule at pixel centres.
//!
//! A pixel belongs to a triangle when its centre (i + ½, j + ½) lies strictly inside,
//! or exactly on a "top-left" edge. Two triangles sharing an edge traverse it in
//! opposite directions, so exactly one of them owns the pixels on it: no cracks and
//! no double coverage. Depth is interpolated perspective-correctly (1/z is linear in
//! screen space); the nearest surface wins.

use crate::camera::{Camera, Projected};
use bodyshape_geometry::Mesh;
use rayon::prelude::*;

/// Sentinel triangle id of a pixel no triangle covers.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// The rasterised view: per pixel (row-major, `j * width + i`) the nearest
/// triangle and its camera depth (m; +∞ where empty).
#[derive(Clone, Debug)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub triangle: Vec<u32>,
    pub depth: Vec<f32>,
}

impl Frame {
    /// True where a triangle covers the pixel.
    #[inline]
    pub fn covered(&self, i: usize) -> bool {
        self.triangle[i] != NO_TRIANGLE
    }

    /// The binary mask (255 body, 0 background).
    pub fn mask(&self) -> Vec<u8> {
        self.triangle.iter().map(|&t| if t == NO_TRIANGLE { 0 } else { 255 }).collect()
    }

    /// Number of covered pixels.
    pub fn area(&self) -> usize {
        self.triangle.iter().filter(|&&t| t != NO_TRIANGLE).count()
    }
}

/// Edge function `(b − a) × (p − a)`: positive left of a→b in (u, v) coordinates.
#[inline]
fn edge(a: (f64, f64), b: (f64, f64), p: (f64, f64)) -> f64 {
    (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0)
}

/// Whether pixels exactly on edge a→b belong to the triangle (the top-left rule for
/// positively oriented triangles): exactly one of a→b and b→a qualifies.
#[inline]
fn owns_edge(a: (f64, f64), b: (f64, f64)) -> bool {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    dy < 0.0 || (dy == 0.0 && dx > 0.0)
}

/// Rasterises `mesh` (m, world) seen by `camera`. Triangles with a corner behind the
/// near plane (z ≤ `NEAR`) are skipped: bodies are kept in front of the camera.
/// Faces turned away from the camera are culled, which is exact for closed,
/// outward-oriented meshes (every body): a ray into the silhouette meets a front face
/// first. Use [`rasterise_all`] for open meshes.
pub fn rasterise(mesh: &Mesh, camera: &Camera) -> Frame {
    rasterise_with(mesh, camera, true)
}

/// As [`rasterise`], drawing back faces too (for open or unoriented meshes).
pub fn rasterise_all(mesh: &Mesh, camera: &Camera) -> Frame {
    rasterise_with(mesh, camera, false)
}

fn rasterise_with(mesh: &Mesh, camera: &Camera, cull_back_faces: bool) -> Frame {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut frame = Frame {
        width: camera.width,
        height: camera.height,
        triangle: vec![NO_TRIANGLE; w * h],
        depth: vec![f32::INFINITY; w * h],
    };
    let projected = projected_vertices(mesh, camera);
    for_each_covered_pixel(mesh, camera, &projected, 0..mesh.triangles.len(), cull_back_faces, |k, t, z| {
        if z < frame.depth[k] {
            frame.depth[k] = z;
            frame.triangle[k] = t as u32;
        }
    });
    frame
}

/// The binary mask alone (255 body, 0 background): the same coverage as
/// [`rasterise`] without a depth test, which a mask does not need.
/// The triangles are drawn in a few parallel shares, each into a mask of its own,
/// then combined: coverage is a union, so the mask is the same however it is split.
pub fn rasterise_mask(mesh: &Mesh, camera: &Camera) -> Vec<u8> {
    let pixels = camera.width as usize * camera.height as usize;
    let projected = projected_vertices(mesh, camera);
    let triangles = mesh.triangles.len();
    let shares = rayon::current_num_threads().clamp(1, 4);
    let per_share = triangles.div_ceil(shares).max(1);
    (0..shares)
        .into_par_iter()
        .map(|s| {
            let mut mask = vec![0u8; pixels];
            let drawn = (s * per_share).min(triangles)..((s + 1) * per_share).min(triangles);
            for_each_covered_pixel(mesh, camera, &projected, drawn, true, |k, _, _| mask[k] = 255);
            mask
        })
        .reduce_with(|mut a, b| {
            a.iter_mut().zip(&b).for_each(|(x, y)| *x |= y);
            a
        })
        .unwrap_or_else(|| vec![0u8; pixels])
}

/// Every vertex of `mesh` projected by `camera` `[V]`.
fn projected_vertices(mesh: &Mesh, camera: &Camera) -> Vec<Projected> {
    (0..mesh.vertices.len()).into_par_iter().with_min_len(2048).map(|i| camera.project(&mesh.vertex(i))).collect()
}

/// Calls `visit(pixel index, triangle, depth m)` for every pixel centre each drawn
/// triangle (those of `drawn`) covers under the top-left rule, depth interpolated
/// perspective-correctly; `projected` holds the vertices as `camera` sees them.
fn for_each_covered_pixel(
    mesh: &Mesh,
    camera: &Camera,
    projected: &[Projected],
    drawn: std::ops::Range<usize>,
    cull_back_faces: bool,
    mut visit: impl FnMut(usize, usize, f32),
) {
    let (w, h) = (camera.width as usize, camera.height as usize);
    for (t, tri) in mesh.triangles.iter().enumerate().take(drawn.end).skip(drawn.start) {
        if cull_back_faces {
            let [a, b, c] = mesh.corners(t);
            if (b - a).cross(&(c - a)).dot(&(camera.position - a)) <= 0.0 {
                continue;
            }
        }
        let [mut pa, mut pb, pc] = tri.map(|i| projected[i as usize]);
        if pa.z <= NEAR || pb.z <= NEAR || pc.z <= NEAR {
            continue;
        }
        let mut area = edge((pa.u, pa.v), (pb.u, pb.v), (pc.u, pc.v));
        if area == 0.0 || !area.is_finite() {
            continue;
        }
        if area < 0.0 {
            std::mem::swap(&mut pa, &mut pb);
            area = -area;
        }
        let (a, b, c) = ((pa.u, pa.v), (pb.u, pb.v), (pc.u, pc.v));
        // Pixel range whose centres can fall inside the bounding box.
        let lo_u = a.0.min(b.0).min(c.0);
        let hi_u = a.0.max(b.0).max(c.0);
        let lo_v = a.1.min(b.1).min(c.1);
        let hi_v = a.1.max(b.1).max(c.1);
        let i0 = ((lo_u - 0.5).ceil().max(0.0)) as usize;
        let j0 = ((lo_v - 0.5).ceil().max(0.0)) as usize;
        let i1 = ((hi_u - 0.5).floor().min(w as f64 - 1.0)) as i64;
        let j1 = ((hi_v - 0.5).floor().min(h as f64 - 1.0)) as i64;
        if i1 < i0 as i64 || j1 < j0 as i64 {
            continue;
        }
        let (own_bc, own_ca, own_ab) = (owns_edge(b, c), owns_edge(c, a), owns_edge(a, b));
        let (iza, izb, izc) = (1.0 / pa.z, 1.0 / pb.z, 1.0 / pc.z);
        for j in j0..=j1 as usize {
            let py = j as f64 + 0.5;
            for i in i0..=i1 as usize {
                let p = (i as f64 + 0.5, py);
                let w0 = edge(b, c, p);
                let w1 = edge(c, a, p);
                let w2 = edge(a, b, p);
                let inside = (w0 > 0.0 || (w0 == 0.0 && own_bc))
                    && (w1 > 0.0 || (w1 == 0.0 && own_ca))
                    && (w2 > 0.0 || (w2 == 0.0 && own_ab));
                if !inside {
                    continue;
                }
                let z = (area / (w0 * iza + w1 * izb + w2 * izc)) as f32;
                visit(j * w + i, t, z);
            }
        }
    }
}

/// Near plane (m): triangles closer than this to the camera are not drawn.
pub const NEAR: f64 = 0.05;
