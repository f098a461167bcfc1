//! How far one part of the body (a hand) and the masks disagree, pixel by pixel,
//! near the part: what a search over the part's turn reads where the outline
//! distances of [`crate::refine`](mod@crate::refine) cannot tell two places apart.
//!
//! A hand seen edge-on shows its fingers as a comb of strips a few pixels wide. Moved
//! by half a finger's spacing, every model finger lies in a gap between two true ones;
//! each finger side then lies on an image finger side and the outline distances read
//! nearly zero, while the silhouettes overlap hardly at all there. The count of
//! disagreeing pixels tells the two apart.
//!
//! The body less the part is rasterised once per view; each candidate rasterises the
//! part alone (the triangles with a corner on it) and counts, inside a rectangle
//! around the part, the pixels where the union of the two and the mask disagree.

use bodyshape_geometry::Mesh;
use bodyshape_synth::raster::rasterise_mask;
use nalgebra::Vector3;

use crate::view::View;

/// Pixel rectangle `[i0, i1) × [j0, j1)` (columns, rows) of a view.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Region {
    i0: usize,
    j0: usize,
    i1: usize,
    j1: usize,
}

impl Region {
    /// The pixels in the region, row-major, as indices into a `width`-wide image.
    fn pixels(&self, width: usize) -> impl Iterator<Item = usize> + '_ {
        (self.j0..self.j1).flat_map(move |j| (self.i0..self.i1).map(move |i| j * width + i))
    }
}

/// One view's share: the region near the part, the rest of the body's mask and the
/// view's mask there (true: body).
#[derive(Debug)]
struct ViewShare<'v> {
    view: &'v View,
    region: Region,
    rest: Vec<bool>,
    mask: Vec<bool>,
}

/// A part of a body and the views it is compared in.
#[derive(Debug)]
pub struct PartOverlap<'v> {
    /// The part's mesh: the triangles with a corner on the part, over their own
    /// vertices (world, m, set per candidate).
    part: Mesh,
    /// Full-mesh index of each of `part`'s vertices `[V_part]`.
    vertex_of: Vec<usize>,
    views: Vec<ViewShare<'v>>,
}

impl<'v> PartOverlap<'v> {
    /// The part of `mesh` (world, m) whose vertices `on_part` marks `[V]`, compared in
    /// `views` within `margin_px` of where the part projects now. None where the part
    /// has no triangle or lies outside every view.
    pub fn new(mesh: &Mesh, on_part: &[bool], views: &'v [View], margin_px: f64) -> Option<Self> {
        let (part_triangles, rest_triangles): (Vec<[u32; 3]>, Vec<[u32; 3]>) =
            mesh.triangles.iter().partition(|t| t.iter().any(|&v| on_part.get(v as usize) == Some(&true)));
        if part_triangles.is_empty() {
            return None;
        }
        let mut index_in_part = vec![u32::MAX; mesh.vertices.len()];
        let mut vertex_of = Vec::new();
        let triangles = part_triangles
            .iter()
            .map(|t| {
                t.map(|v| {
                    let slot = &mut index_in_part[v as usize];
                    if *slot == u32::MAX {
                        *slot = vertex_of.len() as u32;
                        vertex_of.push(v as usize);
                    }
                    *slot
                })
            })
            .collect();
        let part = Mesh { vertices: vertex_of.iter().map(|&v| mesh.vertices[v]).collect(), triangles };
        let rest = Mesh { vertices: mesh.vertices.clone(), triangles: rest_triangles };
        let views: Vec<ViewShare<'v>> = views
            .iter()
            .filter_map(|view| {
                let region = projected_region(&part, view, margin_px)?;
                let width = view.camera.width as usize;
                let rest_mask = rasterise_mask(&rest, &view.camera);
                Some(ViewShare {
                    view,
                    region,
                    rest: region.pixels(width).map(|k| rest_mask[k] > 127).collect(),
                    mask: region.pixels(width).map(|k| view.mask.get(k).is_some_and(|&m| m > 127)).collect(),
                })
            })
            .collect();
        (!views.is_empty()).then_some(Self { part, vertex_of, views })
    }

    /// Pixels, summed over the views' regions, where the body with the part at
    /// `world` (the full mesh's vertices, m) and the masks disagree.
    pub fn disagreement(&mut self, world: &[Vector3<f64>]) -> usize {
        for (p, &v) in self.part.vertices.iter_mut().zip(&self.vertex_of) {
            let x = world[v];
            *p = [x.x as f32, x.y as f32, x.z as f32];
        }
        self.views
            .iter()
            .map(|share| {
                let drawn = rasterise_mask(&self.part, &share.view.camera);
                let width = share.view.camera.width as usize;
                share
                    .region
                    .pixels(width)
                    .zip(share.rest.iter().zip(&share.mask))
                    .filter(|&(k, (&rest, &mask))| (rest || drawn[k] > 127) != mask)
                    .count()
            })
            .sum()
    }
}

/// The pixel rectangle covering `part`'s projection in `view`, grown by `margin_px`
/// and clipped to the image; None where nothing of it lies in the image.
fn projected_region(part: &Mesh, view: &View, margin_px: f64) -> Option<Region> {
    let c = &view.camera;
    let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
    for i in 0..part.vertices.len() {
        let p = c.project(&part.vertex(i));
        if p.z <= 0.0 || !p.u.is_finite() || !p.v.is_finite() {
            continue;
        }
        lo = (lo.0.min(p.u), lo.1.min(p.v));
        hi = (hi.0.max(p.u), hi.1.max(p.v));
    }
    let clip = |x: f64, n: u32| x.clamp(0.0, n as f64) as usize;
    let region = Region {
        i0: clip((lo.0 - margin_px).floor(), c.width),
        j0: clip((lo.1 - margin_px).floor(), c.height),
        i1: clip((hi.0 + margin_px).ceil(), c.width),
        j1: clip((hi.1 + margin_px).ceil(), c.height),
    };
    (region.i0 < region.i1 && region.j0 < region.j1).then_some(region)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bodyshape_synth::Rig;

    /// Adds the rectangle `[x0, x1] × [y0, y1]` (m) in the plane z = 0 to `mesh`,
    /// facing +z (the front camera), and returns its vertex indices.
    fn rectangle(mesh: &mut Mesh, (x0, x1): (f32, f32), (y0, y1): (f32, f32)) -> [u32; 4] {
        let n = mesh.vertices.len() as u32;
        mesh.vertices.extend([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]]);
        mesh.triangles.extend([[n, n + 1, n + 2], [n, n + 2, n + 3]]);
        [n, n + 1, n + 2, n + 3]
    }

    /// A trunk and, beside it, a palm with three fingers 2 cm wide on a 4 cm spacing
    /// starting `offset` m right of their place; the palm and fingers are the part.
    fn trunk_and_hand(offset: f32) -> (Mesh, Vec<bool>) {
        let mut mesh = Mesh { vertices: Vec::new(), triangles: Vec::new() };
        rectangle(&mut mesh, (-0.2, 0.2), (0.6, 1.4));
        let mut part = Vec::new();
        part.extend(rectangle(&mut mesh, (0.25, 0.4), (1.0, 1.1)));
        for f in 0..3 {
            let x = 0.25 + offset + 0.04 * f as f32;
            part.extend(rectangle(&mut mesh, (x, x + 0.02), (0.8, 1.0)));
        }
        let on_part = (0..mesh.vertices.len() as u32).map(|v| part.contains(&v)).collect();
        (mesh, on_part)
    }

    fn world(mesh: &Mesh) -> Vec<Vector3<f64>> {
        mesh.vertices_f64()
    }

    #[test]
    fn fingers_in_the_gaps_disagree_where_aligned_ones_do_not() {
        let (_, camera) = Rig::default_rig().views.swap_remove(0);
        let (truth, on_part) = trunk_and_hand(0.0);
        let views = [View { name: "front".into(), mask: rasterise_mask(&truth, &camera), camera, photo: None }];
        let mut overlap = PartOverlap::new(&truth, &on_part, &views, 16.0).expect("the hand is in view");
        assert_eq!(overlap.disagreement(&world(&truth)), 0);
        // Half the spacing off: every finger in a gap. A finger is 2 cm (5.5 px at
        // 4 m) by 20 cm (55 px), so each model finger and its true one disagree on
        // about 600 px.
        let (combed, _) = trunk_and_hand(0.02);
        let off = overlap.disagreement(&world(&combed));
        assert!(off > 1500, "{off} px");
        // A quarter of the spacing off disagrees on about half as many.
        let (nearer, _) = trunk_and_hand(0.01);
        let near = overlap.disagreement(&world(&nearer));
        assert!(near < off && near * 3 > off, "{near} vs {off} px");
        // The trunk is not the part: moving it changes nothing the count reads.
        let mut moved = world(&truth);
        for x in &mut moved[..4] {
            x.x += 0.05;
        }
        assert_eq!(overlap.disagreement(&moved), 0);
    }

    #[test]
    fn a_part_out_of_every_view_has_no_overlap() {
        let (_, camera) = Rig::default_rig().views.swap_remove(0);
        let (mut mesh, on_part) = trunk_and_hand(0.0);
        let views = [View { name: "front".into(), mask: rasterise_mask(&mesh, &camera), camera, photo: None }];
        for (v, on) in mesh.vertices.iter_mut().zip(&on_part) {
            if *on {
                v[0] += 10.0;
            }
        }
        assert!(PartOverlap::new(&mesh, &on_part, &views, 16.0).is_none());
        assert!(PartOverlap::new(&mesh, &vec![false; mesh.vertices.len()], &views, 16.0).is_none());
    }
}
