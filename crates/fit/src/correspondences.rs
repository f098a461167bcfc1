//! Correspondences between the model's rims and the masks' outlines (both ways,
//! optionally by the way they face), the photo terms' edge and shading vertices, and
//! the Jacobian helpers the energy stacks them with.

use crate::energy::*;
use crate::image_terms::SignedDistance;
use crate::photo_terms::{Light, PhotoFields, estimate_light, photo_fields, predicted_shading, well_inside};
use crate::view::*;
use bodyshape_features::contour::outer_contour;
use bodyshape_synth::Camera;
use bodyshape_synth::raster::rasterise_mask;
use bodyshape_synth::render::{Background, Images as RenderedImages, Lighting, render};
use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;

impl Problem<'_> {
    /// Rims and correspondences of the body at θ, one per view: rim vertices have a
    /// normal within ~17° of perpendicular to the viewing ray and project within one
    /// pixel of the rendered outline; each image outline point pairs with the nearest
    /// rim projection within the truncation distance.
    pub fn correspondences(&self, theta: &[f64]) -> Vec<Correspondences> {
        let mesh = self.mesh(theta);
        let normals = mesh.vertex_normals();
        let world = mesh.vertices_f64();
        self.views
            .par_iter()
            .zip(self.terms)
            .map(|(view, terms)| {
                let cam = &view.camera;
                let (w, h) = (cam.width as usize, cam.height as usize);
                let photo = terms.photo.as_ref().filter(|_| self.uses_photo());
                let layers = match photo {
                    Some(_) => render(&mesh, cam, &PHOTO_LAYERS, &Lighting::default(), Background::Flat([0; 3])),
                    None => RenderedImages {
                        width: cam.width,
                        height: cam.height,
                        mask: rasterise_mask(&mesh, cam),
                        ..Default::default()
                    },
                };
                let rendered = &layers.mask;
                // Exact wherever it is read: rim vertices and image outline points
                // paired within the truncation distance.
                let margin = self.options.truncate_px.ceil() as usize + 4;
                let (model_field, contour) = rayon::join(
                    || SignedDistance::of_mask_near(rendered, cam.width, cam.height, margin),
                    || outer_contour(rendered, cam.width, cam.height),
                );
                let Ok(model_field) = model_field else {
                    return Correspondences::default();
                };
                let mut on_outline = vec![false; w * h];
                if let Ok(contour) = contour {
                    for (u, v) in contour {
                        on_outline[(v as usize).min(h - 1) * w + (u as usize).min(w - 1)] = true;
                    }
                }
                let near_outline = |u: f64, v: f64| {
                    let (i, j) = (u.floor() as i64, v.floor() as i64);
                    (-1..=1).any(|dj| {
                        (-1..=1).any(|di| {
                            let (x, y) = (i + di, j + dj);
                            x >= 0
                                && y >= 0
                                && (x as usize) < w
                                && (y as usize) < h
                                && on_outline[y as usize * w + x as usize]
                        })
                    })
                };
                let mut rim_vertices = Vec::new();
                let mut projected = Vec::new();
                for (i, x) in world.iter().enumerate() {
                    let ray = (x - cam.position).normalize();
                    if normals[i].dot(&ray).abs() > 0.3 {
                        continue;
                    }
                    let p = cam.project(x);
                    if p.z > 0.0 && near_outline(p.u, p.v) {
                        rim_vertices.push(i);
                        projected.push(Vector2::new(p.u, p.v));
                    }
                }
                let (rim, pairs) = match_outlines(
                    terms,
                    &model_field,
                    &projected,
                    self.options.truncate_px,
                    self.options.match_facing,
                );
                let rim_weight = rim_length_weights(&projected, self.options.rim_spacing_px);
                let rim = rim.into_iter().zip(&rim_vertices).map(|((bias, reads), &i)| (i, bias, reads)).collect();
                let pairs =
                    pairs.into_iter().map(|(j, k, s_model)| (j, rim_vertices[k], s_model, projected[k])).collect();
                let (edges, light, shading) = match photo {
                    Some(photo) => {
                        self.photo_correspondences(cam, terms, photo, &layers, &model_field, &world, &normals)
                    }
                    None => (Vec::new(), None, Vec::new()),
                };
                Correspondences { rim, pairs, edges, light, shading, rim_weight }
            })
            .collect()
    }

    /// Whether the photo terms are on.
    pub(crate) fn uses_photo(&self) -> bool {
        self.options.edge_weight > 0.0 || self.options.shading_weight > 0.0
    }

    /// The edge and shading correspondences of one view with a photo, from the
    /// rendered layers of the body at θ_c (see the module docs).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn photo_correspondences(
        &self,
        cam: &Camera,
        terms: &ViewTerms,
        photo: &PhotoFields,
        layers: &RenderedImages,
        model_field: &SignedDistance,
        world: &[Vector3<f64>],
        normals: &[Vector3<f64>],
    ) -> (Vec<VertexBias>, Option<Light>, Vec<VertexBias>) {
        let (w, h) = (cam.width as usize, cam.height as usize);
        let (Some(depth), Some(pixel_normals), Some(edge_pixels)) =
            (layers.depth.as_ref(), layers.normals.as_ref(), layers.edges.as_ref())
        else {
            return (Vec::new(), None, Vec::new());
        };
        let pixel = |u: f64, v: f64| {
            (u >= 0.0 && v >= 0.0 && (u as usize) < w && (v as usize) < h).then(|| v as usize * w + u as usize)
        };
        let covered = |k: usize| depth[k].is_finite();
        // The light, from the photo's body pixels and the model's normals.
        let camera_to_world = cam.rotation.transpose();
        let world_normal = |k: usize| {
            let n = pixel_normals[k];
            camera_to_world * Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64)
        };
        let samples: Vec<(f64, Vector3<f64>)> = (0..w * h)
            .step_by(2)
            .filter(|&k| {
                covered(k) && well_inside(&terms.field, model_field, (k % w) as f64 + 0.5, (k / w) as f64 + 0.5, 2.0)
            })
            .map(|k| (photo.intensity.values[k] as f64, world_normal(k)))
            .collect();
        let Some(light) = estimate_light(&samples) else { return (Vec::new(), None, Vec::new()) };
        let covered_mask: Vec<bool> = depth.iter().map(|d| d.is_finite()).collect();
        let predicted = predicted_shading(pixel_normals, &covered_mask, &camera_to_world, &light, w, h);
        let mut edges = Vec::new();
        if self.options.edge_weight > 0.0 {
            // What the photo would be if it showed the model: its shading inside its
            // silhouette, the photo outside. Its Canny edges give each model edge
            // vertex the distance `b_i` it has at the truth.
            // Only the body's box (and a margin beyond the truncation) matters.
            let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
            for k in (0..w * h).filter(|&k| covered(k)) {
                let (x, y) = (k % w, k / w);
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
            }
            let margin = self.options.edge_truncate_px.ceil() as usize + 8;
            let (x0, y0) = (x0.saturating_sub(margin), y0.saturating_sub(margin));
            let (x1, y1) = ((x1 + margin).min(w - 1), (y1 + margin).min(h - 1));
            if x0 > x1 || y0 > y1 {
                return (Vec::new(), None, Vec::new());
            }
            let (cw, ch) = (x1 - x0 + 1, y1 - y0 + 1);
            let composite: Vec<u8> = (0..cw * ch)
                .map(|c| {
                    let k = (y0 + c / cw) * w + x0 + c % cw;
                    let v = if covered(k) { predicted.values[k] } else { photo.intensity.values[k] };
                    (v * 255.0).round().clamp(0.0, 255.0) as u8
                })
                .collect();
            let Ok(model_photo) = photo_fields(&composite, cw as u32, ch as u32) else {
                return (Vec::new(), None, Vec::new());
            };
            let near_edge = |u: f64, v: f64| {
                (-1..=1).any(|dj| {
                    (-1..=1).any(|di| pixel(u + di as f64, v + dj as f64).is_some_and(|k| edge_pixels[k] > 0))
                })
            };
            for (i, x) in world.iter().enumerate() {
                let ray = (x - cam.position).normalize();
                if normals[i].dot(&ray).abs() > 0.3 {
                    continue;
                }
                let p = cam.project(x);
                if p.z <= 0.0 || !near_edge(p.u, p.v) {
                    continue;
                }
                // Occluded: something nearer covers the vertex's pixel.
                if pixel(p.u, p.v).is_some_and(|k| covered(k) && (depth[k] as f64) < p.z - 0.01) {
                    continue;
                }
                let bias = model_photo.edge_distance.sample(p.u - x0 as f64, p.v - y0 as f64).0;
                if photo.edge_distance.sample(p.u, p.v).0 < self.options.edge_truncate_px
                    && bias < self.options.edge_truncate_px
                {
                    edges.push((i, bias));
                }
            }
        }
        let stride = edges.len().div_ceil(self.options.edge_points.max(1)).max(1);
        let edges: Vec<VertexBias> = edges.into_iter().step_by(stride).collect();
        if self.options.shading_weight <= 0.0 {
            return (edges, None, Vec::new());
        }
        let candidates: Vec<usize> = (0..world.len())
            .filter(|&i| {
                let p = cam.project(&world[i]);
                p.z > 0.0
                    && light.direction.dot(&normals[i]) > 0.05
                    && pixel(p.u, p.v).is_some_and(|k| covered(k) && (depth[k] as f64 - p.z).abs() < 0.01)
                    && well_inside(&terms.field, model_field, p.u, p.v, 3.0)
            })
            .collect();
        let stride = candidates.len().div_ceil(self.options.shading_points.max(1)).max(1);
        let shading = candidates
            .into_iter()
            .step_by(stride)
            .map(|i| {
                let p = cam.project(&world[i]);
                let model_residual = predicted.sample(p.u, p.v).0 - light.ambient - light.direction.dot(&normals[i]);
                (i, model_residual)
            })
            .collect();
        (edges, Some(light), shading)
    }
}

/// Outward normals less than 60° apart face the same way; more than 120° apart,
/// opposite ways ([`RefineOptions::match_facing`]).
pub(crate) const SAME_FACING_COS: f64 = 0.5;

/// A rim projection's bias `S_M(q_k)` (px) and the image outline point it reads
/// instead of `S_I`, if any.
pub(crate) type RimMatch = (f64, Option<usize>);

/// An image outline point `j`, its rim projection `k` and `S_M(c_j)` or its
/// point-to-line stand-in (px).
pub(crate) type OutlineMatch = (usize, usize, f64);

/// The outline correspondences of one view (see [`Correspondences`]) from the rim
/// projections `projected` (px) and the rendered body's signed distance field:
/// - per rim projection, its bias `S_M(q_k)` (px) and, with `match_facing` where
///   the image outline there faces the other way, the image outline point facing
///   its way nearest to it (within `limit` px) that it reads instead of `S_I`;
/// - per image outline point `j`, the nearest rim projection `k` (within `limit`;
///   with `match_facing`, the nearest facing its way) and `S_M(c_j)` (px), or with
///   `match_facing` where the rendered outline at `c_j` faces the other way,
///   `n_jᵀ (q_k − c_j)`.
pub(crate) fn match_outlines(
    image: &ViewTerms,
    model_field: &SignedDistance,
    projected: &[Vector2<f64>],
    limit: f64,
    match_facing: bool,
) -> (Vec<RimMatch>, Vec<OutlineMatch>) {
    let outline_at: Vec<Vector2<f64>> = image.outline.iter().map(|o| o.at).collect();
    let image_outline = PointGrid::new(&outline_at, limit);
    let mut facing = Vec::with_capacity(projected.len());
    let rim = projected
        .iter()
        .map(|q| {
            let (bias, inward) = model_field.sample(q.x, q.y);
            let outward = outward_normal(&inward);
            facing.push(outward);
            let image_outward = outward_normal(&image.field.sample(q.x, q.y).1);
            let reads = (match_facing && image_outward.dot(&outward) < -SAME_FACING_COS)
                .then(|| image_outline.nearest(q, limit, |j| image.outline[j].normal.dot(&outward) > SAME_FACING_COS))
                .flatten();
            (bias, reads)
        })
        .collect();
    let rim_grid = PointGrid::new(projected, limit);
    let pairs = image
        .outline
        .iter()
        .enumerate()
        .filter_map(|(j, o)| {
            let k = rim_grid.nearest(&o.at, limit, |k| !match_facing || facing[k].dot(&o.normal) > SAME_FACING_COS)?;
            let (s, inward) = model_field.sample(o.at.x, o.at.y);
            let opposite = match_facing && outward_normal(&inward).dot(&o.normal) < -SAME_FACING_COS;
            Some((j, k, if opposite { o.normal.dot(&(projected[k] - o.at)) } else { s }))
        })
        .collect();
    (rim, pairs)
}

/// Each rim residual's weight (`[n]`, for the rim projections `projected` `[n]`, px):
/// the inverse of the number of rim projections within `spacing` px of it, scaled so
/// that the weights sum to `n`. The model → image term then counts the outline by
/// its length, as the image → model term does (one residual per outline pixel),
/// rather than by the mesh's vertex density: a hand's or the face's vertices project
/// far closer together than the trunk's, and counted one each they let the noise in
/// a hand's outline turn the wrist and the arm. `spacing` 0: one each (empty).
pub(crate) fn rim_length_weights(projected: &[Vector2<f64>], spacing: f64) -> Vec<f64> {
    if spacing <= 0.0 || projected.is_empty() {
        return Vec::new();
    }
    let grid = PointGrid::new(projected, spacing);
    let inverse_counts: Vec<f64> =
        projected.iter().map(|q| 1.0 / grid.count_within(q, spacing).max(1) as f64).collect();
    let scale = projected.len() as f64 / inverse_counts.iter().sum::<f64>();
    inverse_counts.iter().map(|w| w * scale).collect()
}

/// The outward unit normal of an outline from its signed distance field's gradient
/// (the field is positive inside, so the gradient points in); zero where it vanishes.
pub(crate) fn outward_normal(inward: &Vector2<f64>) -> Vector2<f64> {
    let n = inward.norm();
    if n > 1e-9 { -inward / n } else { Vector2::zeros() }
}

/// Points (px) in a uniform grid of cells as large as the search radius, for
/// nearest-neighbour queries within it.
pub(crate) struct PointGrid<'p> {
    pub(crate) points: &'p [Vector2<f64>],
    pub(crate) cell: f64,
    pub(crate) cells: std::collections::HashMap<(i64, i64), Vec<usize>>,
}

impl<'p> PointGrid<'p> {
    pub(crate) fn new(points: &'p [Vector2<f64>], limit: f64) -> Self {
        let cell = limit.max(1.0);
        let mut cells: std::collections::HashMap<(i64, i64), Vec<usize>> = std::collections::HashMap::new();
        for (k, p) in points.iter().enumerate() {
            cells.entry(Self::key(p, cell)).or_default().push(k);
        }
        Self { points, cell, cells }
    }

    pub(crate) fn key(p: &Vector2<f64>, cell: f64) -> (i64, i64) {
        ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64)
    }

    /// The index of the nearest point to `at` within `limit` px (at most the grid's
    /// cell) among those `accept` takes.
    pub(crate) fn nearest(&self, at: &Vector2<f64>, limit: f64, accept: impl Fn(usize) -> bool) -> Option<usize> {
        let (cx, cy) = Self::key(at, self.cell);
        let mut best: Option<(f64, usize)> = None;
        for dy in -1..=1 {
            for dx in -1..=1 {
                for &k in self.cells.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                    let d = (self.points[k] - at).norm_squared();
                    if best.is_none_or(|b| d < b.0) && accept(k) {
                        best = Some((d, k));
                    }
                }
            }
        }
        best.filter(|b| b.0 <= limit * limit).map(|(_, k)| k)
    }

    /// How many points lie within `radius` px (at most the grid's cell) of `at`.
    pub(crate) fn count_within(&self, at: &Vector2<f64>, radius: f64) -> usize {
        let (cx, cy) = Self::key(at, self.cell);
        let mut n = 0;
        for dy in -1..=1 {
            for dx in -1..=1 {
                for &k in self.cells.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                    if (self.points[k] - at).norm_squared() <= radius * radius {
                        n += 1;
                    }
                }
            }
        }
        n
    }
}
