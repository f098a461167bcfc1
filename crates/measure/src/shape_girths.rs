//! Chest, waist and hip girths of a standing body in any topology (a mesh made by
//! other software), from its shape alone: no landmarks, no body parts.
//!
//! The body stands on its lowest vertex, y up, facing +z (CONVENTIONS.md), arms
//! clear of the torso (as in the measurement pose). A horizontal section cuts the
//! surface into closed loops, one per limb and one for the torso; the *torso loop*
//! of a level is the loop around the body's vertical axis (the horizontal volume
//! centroid), so arms that do not touch the torso stay out of the girth, as the tape
//! of ISO 8559-1 stays under them. The levels follow the definitions of
//! `docs/measurements.md`, found from the torso's profile instead of landmarks:
//! - chest: the level of the bust, the highest peak (over ±[`PEAK_WINDOW_M`]) of
//!   the torso's front in [`CHEST_BAND`] of the stature — a belly below it may reach
//!   farther forward — below the first level where arms join the torso
//!   ([`ARMS_JOINED_WIDTH`]);
//! - hip: the level of the most posterior torso point (the buttocks) in [`HIP_BAND`];
//! - waist: the level between the two where the body model's waist landmark sits on
//!   its template ([`waist_fraction`]), so that a body measures alike in either
//!   topology (the narrowest level between them lies lower on most bodies, near the
//!   navel, and girths 20 mm less on average).
//!
//! Each girth is the convex-hull perimeter of the torso loop (a tape).

use crate::girth::{Plane, convex_hull, perimeter};
use bodyshape_geometry::Mesh;
use nalgebra::{Vector2, Vector3};
use std::collections::HashMap;

/// Where the bust is searched, as fractions of the stature above the floor.
pub const CHEST_BAND: (f64, f64) = (0.64, 0.80);
/// Where the buttocks' greatest protrusion is searched (fractions of the stature).
pub const HIP_BAND: (f64, f64) = (0.44, 0.58);
/// Spacing of the sections scanned through each band (m).
pub const SCAN_STEP_M: f64 = 0.002;
/// The bust is a peak of the torso's front over this much above and below it (m).
pub const PEAK_WINDOW_M: f64 = 0.02;
/// A torso loop wider than this many times the hips' has arms joined to it (the
/// measurement pose's chest is 0.73–1.01 times as wide as the hips over 30 drawn bodies, the T-pose's loop at
/// the shoulders 4.3 times).
pub const ARMS_JOINED_WIDTH: f64 = 1.3;

/// Girths (m) and their levels (m above the floor) found from the body's shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShapeGirths {
    pub chest_m: f64,
    pub chest_level_m: f64,
    pub waist_m: f64,
    pub waist_level_m: f64,
    pub hip_m: f64,
    pub hip_level_m: f64,
}

/// The closed loops `[L][n]` (x, z in m) where the plane y = `height` cuts a closed
/// mesh: each triangle crossing it gives one segment between two edge cuts, and
/// segments sharing an edge are chained. Open chains (a mesh with holes) are dropped.
pub fn section_loops(mesh: &Mesh, height: f64) -> Vec<Vec<Vector2<f64>>> {
    Slicer::new(mesh).loops(height)
}

/// A mesh's triangles sorted by their lowest corner, so that a horizontal section
/// visits only the triangles that can reach its height.
#[derive(Debug)]
pub struct Slicer<'a> {
    mesh: &'a Mesh,
    /// `(lowest y, highest y, triangle)` `[T]` (m), by lowest y.
    spans: Vec<(f64, f64, usize)>,
    /// The tallest triangle's height (m).
    tallest: f64,
}

impl<'a> Slicer<'a> {
    pub fn new(mesh: &'a Mesh) -> Self {
        let mut spans: Vec<(f64, f64, usize)> = (0..mesh.triangles.len())
            .map(|t| {
                let c = mesh.corners(t);
                let ys = c.map(|p| p.y);
                (
                    ys.iter().copied().fold(f64::INFINITY, f64::min),
                    ys.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                    t,
                )
            })
            .collect();
        spans.sort_by(|a, b| a.0.total_cmp(&b.0));
        let tallest = spans.iter().map(|s| s.1 - s.0).fold(0.0, f64::max);
        Self { mesh, spans, tallest }
    }

    /// The closed loops where the plane y = `height` cuts the mesh ([`section_loops`]).
    pub fn loops(&self, height: f64) -> Vec<Vec<Vector2<f64>>> {
        let first = self.spans.partition_point(|s| s.0 < height - self.tallest);
        let last = self.spans.partition_point(|s| s.0 <= height);
        let crossing = self.spans[first..last].iter().filter(|s| s.1 >= height).map(|s| s.2);
        loops_of(self.mesh, height, crossing)
    }
}

/// Where the plane cuts one edge (x, z in m), the segments through it (`usize::MAX`
/// where none yet) and how many there are.
type EdgeCut = (Vector2<f64>, [usize; 2], u8);

/// [`section_loops`] over the triangles `candidates` (those that may cross the plane).
fn loops_of(mesh: &Mesh, height: f64, candidates: impl Iterator<Item = usize>) -> Vec<Vec<Vector2<f64>>> {
    let plane = Plane::horizontal(height);
    let key = |a: u32, b: u32| if a < b { (a, b) } else { (b, a) };
    // Cut point of each crossed edge, and the (up to two) segments through it.
    let mut cuts: HashMap<(u32, u32), EdgeCut> = HashMap::new();
    let mut segments: Vec<[(u32, u32); 2]> = Vec::new();
    for t in candidates {
        let tri = &mesh.triangles[t];
        let c = mesh.corners(t);
        let d = [plane.distance(&c[0]), plane.distance(&c[1]), plane.distance(&c[2])];
        let mut ends = Vec::with_capacity(2);
        for k in 0..3 {
            let (a, b) = (k, (k + 1) % 3);
            if (d[a] < 0.0) != (d[b] < 0.0) {
                let s = d[a] / (d[a] - d[b]);
                let edge = key(tri[a], tri[b]);
                let p = plane.project(&(c[a] + (c[b] - c[a]) * s));
                let entry = cuts.entry(edge).or_insert((p, [usize::MAX; 2], 0));
                if entry.2 < 2 {
                    entry.1[entry.2 as usize] = segments.len();
                    entry.2 += 1;
                }
                ends.push(edge);
            }
        }
        if let [e0, e1] = ends[..] {
            segments.push([e0, e1]);
        }
    }
    let mut used = vec![false; segments.len()];
    let mut loops = Vec::new();
    for start in 0..segments.len() {
        if used[start] {
            continue;
        }
        used[start] = true;
        let first = segments[start][0];
        let mut edge = segments[start][1];
        let mut polygon = vec![cuts[&first].0];
        let mut closed = false;
        for _ in 0..segments.len() {
            let (p, through, _) = cuts[&edge];
            if edge == first {
                closed = true;
                break;
            }
            polygon.push(p);
            let Some(&next) = through.iter().find(|&&s| s != usize::MAX && !used[s]) else { break };
            used[next] = true;
            edge = if segments[next][0] == edge { segments[next][1] } else { segments[next][0] };
        }
        if closed && polygon.len() >= 3 {
            loops.push(polygon);
        }
    }
    loops
}

/// Whether `p` lies inside the closed polygon (even-odd rule).
fn inside(polygon: &[Vector2<f64>], p: &Vector2<f64>) -> bool {
    let mut odd = false;
    for i in 0..polygon.len() {
        let (a, b) = (polygon[i], polygon[(i + 1) % polygon.len()]);
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            odd = !odd;
        }
    }
    odd
}

/// The torso loop at `height`: the section loop around `axis` (x, z in m), the
/// smallest if several nest; `None` where no loop surrounds it (between the legs).
pub fn torso_loop(slicer: &Slicer<'_>, height: f64, axis: &Vector2<f64>) -> Option<Vec<Vector2<f64>>> {
    slicer.loops(height).into_iter().filter(|l| inside(l, axis)).min_by(|a, b| perimeter(a).total_cmp(&perimeter(b)))
}

/// Where the waist lies between the hip and chest levels (0 at the hip, 1 at the
/// chest) on a body in the body model's topology: its landmarks `waist_front`,
/// `buttock_l`/`_r` and `bust_l`/`_r` (vertex sets) on `vertices`.
pub fn waist_fraction(model: &bodyshape_body::BodyModel, vertices: &[Vector3<f64>]) -> Option<f64> {
    let level = |names: &[&str]| -> Option<f64> {
        let mut ys = Vec::new();
        for n in names {
            ys.extend(model.landmark(n)?.iter().map(|&i| vertices.get(i as usize).map(|v| v.y)));
        }
        let ys: Option<Vec<f64>> = ys.into_iter().collect();
        let ys = ys?;
        (!ys.is_empty()).then(|| ys.iter().sum::<f64>() / ys.len() as f64)
    };
    let (waist, hip, chest) =
        (level(&["waist_front"])?, level(&["buttock_l", "buttock_r"])?, level(&["bust_l", "bust_r"])?);
    let f = (waist - hip) / (chest - hip);
    (f.is_finite() && (0.0..=1.0).contains(&f)).then_some(f)
}

/// Side-to-side extent (m, x) of a section loop.
fn width(polygon: &[Vector2<f64>]) -> f64 {
    let (lo, hi) = polygon.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| (a.0.min(p.x), a.1.max(p.x)));
    hi - lo
}

/// Horizontal volume centroid (x, z in m) of a closed mesh.
pub fn horizontal_centroid(mesh: &Mesh) -> Option<Vector2<f64>> {
    let (mut weighted, mut total) = (Vector3::zeros(), 0.0);
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let v = a.dot(&b.cross(&c)) / 6.0;
        weighted += (a + b + c) * (v / 4.0);
        total += v;
    }
    let centroid = weighted / total;
    (total > 0.0 && centroid.iter().all(|x| x.is_finite())).then(|| Vector2::new(centroid.x, centroid.z))
}

/// Levels (m above the floor) from `lo` to `hi` (fractions of the stature) every
/// [`SCAN_STEP_M`], each with its torso loop where there is one.
fn scan(
    slicer: &Slicer<'_>,
    axis: &Vector2<f64>,
    floor: f64,
    stature: f64,
    (lo, hi): (f64, f64),
) -> Vec<(f64, Vec<Vector2<f64>>)> {
    let steps = ((hi - lo) * stature / SCAN_STEP_M).ceil() as usize;
    (0..=steps)
        .filter_map(|k| {
            let level = (lo * stature + k as f64 * SCAN_STEP_M).min(hi * stature);
            torso_loop(slicer, floor + level, axis).map(|l| (level, l))
        })
        .collect()
}

/// Chest, waist and hip girths of a standing closed body mesh from its shape (see the
/// module's documentation), the waist `waist_fraction` of the way from the hip level
/// up to the chest level; `None` when a band has no torso loop (not a standing body
/// facing +z, or arms joined to the torso all along the chest band).
pub fn shape_girths(mesh: &Mesh, waist_fraction: f64) -> Option<ShapeGirths> {
    let (lo, hi) = mesh.bounds();
    let (floor, stature) = (lo.y, hi.y - lo.y);
    let axis = horizontal_centroid(mesh)?;
    if stature.is_nan() || stature <= 0.0 {
        return None;
    }
    let slicer = Slicer::new(mesh);
    let girth = |l: &[Vector2<f64>]| perimeter(&convex_hull(l));
    // The torso's most anterior (bust, +z) and most posterior (buttocks, −z) extent per level.
    let profile = |levels: &[(f64, Vec<Vector2<f64>>)], sign: f64| -> Vec<f64> {
        levels.iter().map(|(_, l)| l.iter().map(|p| sign * p.y).fold(f64::NEG_INFINITY, f64::max)).collect()
    };
    let hip_levels = scan(&slicer, &axis, floor, stature, HIP_BAND);
    let back = profile(&hip_levels, -1.0);
    let buttocks = (0..back.len()).max_by(|&a, &b| back[a].total_cmp(&back[b]))?;
    let (hip_level_m, hip_m) = (hip_levels[buttocks].0, girth(&hip_levels[buttocks].1));
    // Bust: the highest level that is the front's maximum within ±PEAK_WINDOW_M (a belly
    // lower down can reach farther forward); the band's maximum if there is none. The
    // band ends below the first level where arms join the torso loop (wider than
    // ARMS_JOINED_WIDTH × the hips).
    let widest = ARMS_JOINED_WIDTH * width(&hip_levels[buttocks].1);
    let chest_levels: Vec<(f64, Vec<Vector2<f64>>)> =
        scan(&slicer, &axis, floor, stature, CHEST_BAND).into_iter().take_while(|(_, l)| width(l) <= widest).collect();
    let front = profile(&chest_levels, 1.0);
    let window = (PEAK_WINDOW_M / SCAN_STEP_M).round() as usize;
    let is_peak = |k: usize| {
        let (a, b) = (k.saturating_sub(window), (k + window).min(front.len() - 1));
        k >= window && k + window < front.len() && (a..=b).all(|i| front[i] <= front[k])
    };
    let bust = (0..front.len())
        .rev()
        .find(|&k| is_peak(k))
        .or_else(|| (0..front.len()).max_by(|&a, &b| front[a].total_cmp(&front[b])))?;
    let (chest_level_m, chest_m) = (chest_levels[bust].0, girth(&chest_levels[bust].1));
    let waist_level_m = hip_level_m + waist_fraction * (chest_level_m - hip_level_m);
    let waist_m = girth(&torso_loop(&slicer, floor + waist_level_m, &axis)?);
    Some(ShapeGirths { chest_m, chest_level_m, waist_m, waist_level_m, hip_m, hip_level_m })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A closed box `[−w/2, w/2] × [0, h] × [−d/2, d/2]` (12 triangles, outward).
    fn cuboid(w: f64, h: f64, d: f64) -> Mesh {
        let v: Vec<Vector3<f64>> = (0..8)
            .map(|i| {
                Vector3::new(
                    if i & 1 == 0 { -w / 2.0 } else { w / 2.0 },
                    if i & 2 == 0 { 0.0 } else { h },
                    if i & 4 == 0 { -d / 2.0 } else { d / 2.0 },
                )
            })
            .collect();
        let quads = [[0, 4, 6, 2], [1, 3, 7, 5], [0, 1, 5, 4], [2, 6, 7, 3], [0, 2, 3, 1], [4, 5, 7, 6]];
        let triangles = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
        let mut mesh = Mesh { vertices: Vec::new(), triangles };
        mesh.set_vertices_f64(&v);
        mesh
    }

    #[test]
    fn a_box_section_is_one_loop_of_its_perimeter() {
        let mesh = cuboid(0.3, 1.7, 0.2);
        let loops = section_loops(&mesh, 0.9);
        assert_eq!(loops.len(), 1);
        // The mesh stores f32: corners are exact to ~1e-8 m.
        assert!((perimeter(&convex_hull(&loops[0])) - 1.0).abs() < 1e-6);
        assert!(inside(&loops[0], &Vector2::zeros()));
        assert!(!inside(&loops[0], &Vector2::new(0.2, 0.0)));
        let g = shape_girths(&mesh, 0.7).expect("a box has a torso");
        assert!([g.chest_m, g.waist_m, g.hip_m].iter().all(|x| (x - 1.0).abs() < 1e-6), "{g:?}");
        // Two boxes side by side: no loop around the axis between them, no torso.
        let mut two = cuboid(0.2, 1.7, 0.2);
        let n = two.vertices.len() as u32;
        let right = cuboid(0.2, 1.7, 0.2);
        two.vertices = two
            .vertices
            .iter()
            .map(|v| [v[0] - 0.2, v[1], v[2]])
            .chain(right.vertices.iter().map(|v| [v[0] + 0.2, v[1], v[2]]))
            .collect();
        two.triangles.extend(right.triangles.iter().map(|t| t.map(|i| i + n)));
        assert_eq!(section_loops(&two, 0.5).len(), 2);
        assert_eq!(shape_girths(&two, 0.7), None);
    }
}
