//! The energy's terms, each one type defined once.
//!
//! A residual term yields its rows: the weighted residual `ρ = √w r` and, where the
//! body carries derivatives, its Jacobian row `∂ρ/∂θ` `[n]`. Its value is `½ Σ ρ²`
//! over its rows ([`Problem::terms`]); Gauss–Newton stacks the same rows
//! ([`Problem::residuals`]). The two Gaussian priors on θ, quadratic in θ, give their
//! value, gradient and Hessian exactly ([`Prior`]).

use super::{Correspondences, Problem, Terms, VertexBias};
use crate::jacobians::*;
use crate::options::joint_sigma;
use crate::photo_terms::{Light, PhotoFields};
use crate::view::ViewTerms;
use bodyshape_synth::Camera;
use nalgebra::{DMatrix, DVector, Matrix2x3, Vector2, Vector3};
use rayon::prelude::*;
use std::collections::HashMap;

/// Which of [`Terms`]' parts a term adds to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Part {
    ModelToImage,
    ImageToModel,
    Edges,
    Shading,
    Ground,
    Placement,
    OutlineOffset,
    Prior,
    PosePrior,
}

impl Terms {
    fn add(&mut self, part: Part, value: f64) {
        let total = match part {
            Part::ModelToImage => &mut self.model_to_image,
            Part::ImageToModel => &mut self.image_to_model,
            Part::Edges => &mut self.edges,
            Part::Shading => &mut self.shading,
            Part::Ground => &mut self.ground,
            Part::Placement => &mut self.placement,
            Part::OutlineOffset => &mut self.outline_offset,
            Part::Prior => &mut self.prior,
            Part::PosePrior => &mut self.pose_prior,
        };
        *total += value;
    }
}

/// A term of the energy made of residual rows.
pub(crate) trait Residuals: Sync {
    fn part(&self) -> Part;
    /// Its rows at `at`, with Jacobian rows where `at` carries derivatives.
    fn rows(&self, problem: &Problem, at: &BodyAt) -> Vec<Row>;
}

/// A Gaussian prior on θ: quadratic, so its value, gradient and Hessian are exact.
pub(crate) trait Prior {
    fn part(&self) -> Part;
    fn value(&self, problem: &Problem, theta: &[f64]) -> f64;
    /// Adds its Hessian to `h` `[n × n]` and its gradient to `g` `[n]`.
    fn add_normal_equations(&self, problem: &Problem, theta: &[f64], h: &mut DMatrix<f64>, g: &mut DVector<f64>);
}

/// What the Jacobian rows need of the body at θ: `P(β)`, the articulated `P`, and
/// `∂X_i/∂θ` `[n]` of every vertex a term reads (and, for the shading normals,
/// their one-rings).
pub(crate) struct Derivatives {
    posed: Vec<Vector3<f64>>,
    articulated: Vec<Vector3<f64>>,
    vertex_triangles: Vec<Vec<u32>>,
    jacobians: HashMap<usize, Vec<Vector3<f64>>>,
}

/// The body at θ as the terms read it: world vertices (m), unit normals (where a view
/// has shading vertices), the outline offset δ (px), and derivatives when asked for.
pub(crate) struct BodyAt<'t> {
    pub theta: &'t [f64],
    pub world: Vec<Vector3<f64>>,
    pub normals: Vec<Vector3<f64>>,
    pub offset: f64,
    pub derivatives: Option<Derivatives>,
}

impl<'t> BodyAt<'t> {
    /// The body of `problem` at θ for the correspondences `corr`; with `derivatives`,
    /// the vertex Jacobians the terms read, computed once, in parallel.
    pub(crate) fn new(problem: &Problem, theta: &'t [f64], corr: &[Correspondences], derivatives: bool) -> Self {
        let body = problem.body;
        let offset = problem.outline_offset(theta);
        if !derivatives {
            let world = body.world(theta);
            let normals = normals_if_shading(problem, &world, corr);
            return Self { theta, world, normals, offset, derivatives: None };
        }
        let posed = body.posed(&theta[body.layout().shape()]);
        let articulated = body.articulated_from(posed.clone(), theta);
        let world = body.world_from(&articulated, theta);
        let normals = normals_if_shading(problem, &world, corr);
        let vertex_triangles =
            if normals.is_empty() { Vec::new() } else { vertex_triangles(&body.triangles, world.len()) };
        let mut needed: Vec<usize> = corr.iter().flat_map(|c| c.edges.iter().map(|e| e.0)).collect();
        // Every outline pair's vertex is a rim vertex.
        needed.extend(corr.iter().flat_map(|c| c.rim.iter().map(|r| r.0)));
        for c in corr {
            for &(i, _) in &c.shading {
                needed.extend(vertex_triangles[i].iter().flat_map(|&t| body.triangles[t as usize].map(|v| v as usize)));
            }
        }
        needed.sort_unstable();
        needed.dedup();
        let setup = body.vertex_jacobian_setup(theta);
        let jacobians =
            needed.par_iter().map(|&i| (i, body.vertex_jacobian_with(&setup, i, &posed[i], &articulated[i]))).collect();
        let derivatives = Derivatives { posed, articulated, vertex_triangles, jacobians };
        Self { theta, world, normals, offset, derivatives: Some(derivatives) }
    }

    /// Vertex `i`'s projection (px) by `camera`, and its Jacobian `∂(u, v)/∂X`
    /// `[2 × 3]` where the body carries derivatives.
    fn project(&self, camera: &Camera, i: usize) -> (Vector2<f64>, Option<Matrix2x3<f64>>) {
        if self.derivatives.is_some() {
            let (uv, dq) = project_with_jacobian(camera, &self.world[i]);
            (uv, Some(dq))
        } else {
            let p = camera.project(&self.world[i]);
            (Vector2::new(p.u, p.v), None)
        }
    }

    /// `∂X_i/∂θ` `[n]` (empty where not computed).
    fn jacobian(&self, i: usize) -> &[Vector3<f64>] {
        self.derivatives.as_ref().and_then(|d| d.jacobians.get(&i)).map_or(&[], |j| j.as_slice())
    }

    /// The Jacobian row `[n]` of a residual whose image-plane gradient is `g` (per
    /// px) at vertex `i` with projection Jacobian `dq`, scaled by `scale`; zero on the
    /// parameters a step holds.
    fn image_row(&self, problem: &Problem, i: usize, dq: &Matrix2x3<f64>, g: &Vector2<f64>, scale: f64) -> Vec<f64> {
        let g = dq.transpose() * g;
        self.jacobian(i)
            .iter()
            .enumerate()
            .map(|(p, col)| if problem.moves(p) { scale * g.dot(col) } else { 0.0 })
            .collect()
    }
}

/// Unit normals of the world body, when a view has shading vertices (else empty).
fn normals_if_shading(problem: &Problem, world: &[Vector3<f64>], corr: &[Correspondences]) -> Vec<Vector3<f64>> {
    if corr.iter().all(|c| c.shading.is_empty()) {
        return Vec::new();
    }
    bodyshape_geometry::mesh::normal_sums(world, &problem.body.triangles)
        .into_iter()
        .map(|m| m.try_normalize(0.0).unwrap_or_else(Vector3::zeros))
        .collect()
}

/// Index and height (m) of the lowest vertex.
fn lowest(world: &[Vector3<f64>]) -> (usize, f64) {
    world.iter().enumerate().fold((0, f64::INFINITY), |b, (i, x)| if x.y < b.1 { (i, x.y) } else { b })
}

/// Truncation of a residual: the value (clamped) and whether it is still live.
fn truncated(r: f64, limit: f64) -> (f64, bool) {
    if r.abs() > limit { (limit * r.signum(), false) } else { (r, true) }
}

/// Model → image, one view: each rim vertex `i` reads the image at its projection,
/// `r_i = S_I(q_i(θ)) − S_M(q_i(θ_c)) − δ` (or, where the image outline faces the
/// other way, the distance to the line of the outline point it reads), truncated at
/// [`crate::RefineOptions::truncate_px`], weighted `w · w_i`.
pub(crate) struct ModelToImage<'a> {
    pub camera: &'a Camera,
    pub image: &'a ViewTerms,
    pub correspondences: &'a Correspondences,
}

impl Residuals for ModelToImage<'_> {
    fn part(&self) -> Part {
        Part::ModelToImage
    }

    fn rows(&self, problem: &Problem, at: &BodyAt) -> Vec<Row> {
        let sw = problem.weight().sqrt();
        let limit = problem.options.truncate_px;
        let c = self.correspondences;
        c.rim
            .par_iter()
            .enumerate()
            .map(|(k, &(i, bias, reads))| {
                let (uv, dq) = at.project(self.camera, i);
                let (s, grad) = rim_distance(self.image, uv, reads);
                let (r, live) = truncated(s - bias - at.offset, limit);
                let sk = c.rim_weight.get(k).copied().unwrap_or(1.0).sqrt();
                let jacobian = match dq {
                    Some(dq) if live => problem
                        .with_offset_column(at.image_row(problem, i, &dq, &grad, sw), -sw)
                        .into_iter()
                        .map(|x| sk * x)
                        .collect(),
                    _ => Vec::new(),
                };
                Row { value: sk * sw * r, jacobian }
            })
            .collect()
    }
}

/// Image → model, one view: each image outline point `c_j` (outward normal `n_j`) to
/// its rim vertex `m(j)`, point to line,
/// `r_j = S_M(c_j) + n_jᵀ (q_m(j)(θ) − q_m(j)(θ_c)) + δ`, truncated, weighted `w`.
pub(crate) struct ImageToModel<'a> {
    pub camera: &'a Camera,
    pub image: &'a ViewTerms,
    pub correspondences: &'a Correspondences,
}

impl Residuals for ImageToModel<'_> {
    fn part(&self) -> Part {
        Part::ImageToModel
    }

    fn rows(&self, problem: &Problem, at: &BodyAt) -> Vec<Row> {
        let sw = problem.weight().sqrt();
        let limit = problem.options.truncate_px;
        self.correspondences
            .pairs
            .par_iter()
            .map(|&(j, i, s_model, q0)| {
                let (uv, dq) = at.project(self.camera, i);
                let o = &self.image.outline[j];
                let (r, live) = truncated(s_model + o.normal.dot(&(uv - q0)) + at.offset, limit);
                let jacobian = match dq {
                    Some(dq) if live => problem.with_offset_column(at.image_row(problem, i, &dq, &o.normal, sw), sw),
                    _ => Vec::new(),
                };
                Row { value: sw * r, jacobian }
            })
            .collect()
    }
}

/// Edges, one photo: each model edge vertex reads the distance `D_E` to the photo's
/// Canny edges, `r_i = D_E(q_i(θ)) − b_i`, constant beyond
/// [`crate::RefineOptions::edge_truncate_px`], weighted `w · edge_weight`.
pub(crate) struct Edges<'a> {
    pub camera: &'a Camera,
    pub photo: &'a PhotoFields,
    pub vertices: &'a [VertexBias],
}

impl Residuals for Edges<'_> {
    fn part(&self) -> Part {
        Part::Edges
    }

    fn rows(&self, problem: &Problem, at: &BodyAt) -> Vec<Row> {
        let swe = problem.photo_weights().0.sqrt();
        let limit = problem.options.edge_truncate_px;
        self.vertices
            .par_iter()
            .map(|&(i, b)| {
                let (uv, dq) = at.project(self.camera, i);
                let (d, grad) = self.photo.edge_distance.sample(uv.x, uv.y);
                let (r, live) = if d >= limit { (limit - b, false) } else { (d - b, true) };
                let jacobian = match dq {
                    Some(dq) if live => at.image_row(problem, i, &dq, &grad, swe),
                    _ => Vec::new(),
                };
                Row { value: swe * r, jacobian }
            })
            .collect()
    }
}

/// Shading, one photo: each visible, lit vertex well inside both silhouettes,
/// `r_i = I(q_i(θ)) − a − gᵀ n_i(θ) − b_i` under the fitted light `(a, g)`, weighted
/// `shading_weight / σ_I²`.
pub(crate) struct Shading<'a> {
    pub camera: &'a Camera,
    pub photo: &'a PhotoFields,
    pub light: &'a Light,
    pub vertices: &'a [VertexBias],
}

impl Residuals for Shading<'_> {
    fn part(&self) -> Part {
        Part::Shading
    }

    fn rows(&self, problem: &Problem, at: &BodyAt) -> Vec<Row> {
        let sws = problem.photo_weights().1.sqrt();
        let light = self.light;
        self.vertices
            .par_iter()
            .map(|&(i, bias)| {
                let (uv, dq) = at.project(self.camera, i);
                let (intensity, grad) = self.photo.intensity.sample(uv.x, uv.y);
                let r = intensity - light.ambient - light.direction.dot(&at.normals[i]) - bias;
                let jacobian = match (dq, &at.derivatives) {
                    (Some(dq), Some(d)) => {
                        let g = dq.transpose() * grad;
                        let jacobian = |v: usize| at.jacobian(v);
                        let dn = normal_jacobian(i, &at.world, &problem.body.triangles, &d.vertex_triangles, &jacobian);
                        at.jacobian(i)
                            .iter()
                            .zip(&dn)
                            .enumerate()
                            .map(
                                |(p, (col, dn))| {
                                    if problem.moves(p) { sws * (g.dot(col) - light.direction.dot(dn)) } else { 0.0 }
                                },
                            )
                            .collect()
                    }
                    _ => Vec::new(),
                };
                Row { value: sws * r, jacobian }
            })
            .collect()
    }
}

/// The ground: the lowest vertex's height `y / σ_g` (see
/// [`crate::RefineOptions::ground_sigma_m`]).
pub(crate) struct Ground {
    pub sigma_m: f64,
}

impl Residuals for Ground {
    fn part(&self) -> Part {
        Part::Ground
    }

    fn rows(&self, problem: &Problem, at: &BodyAt) -> Vec<Row> {
        let (i, y) = lowest(&at.world);
        let jacobian = at.derivatives.as_ref().map_or_else(Vec::new, |d| {
            let cols = problem.body.vertex_jacobian(at.theta, i, &d.posed[i], &d.articulated[i]);
            cols.iter().enumerate().map(|(c, col)| if problem.moves(c) { col.y / self.sigma_m } else { 0.0 }).collect()
        });
        vec![Row { value: y / self.sigma_m, jacobian }]
    }
}

/// The placement: the root joint's horizontal offset (x and z) from where the
/// regressor put it, in units of [`crate::RefineOptions::placement_sigma_m`].
pub(crate) struct Placement {
    pub reference: Vector3<f64>,
    pub sigma_m: f64,
}

impl Residuals for Placement {
    fn part(&self) -> Part {
        Part::Placement
    }

    fn rows(&self, problem: &Problem, at: &BodyAt) -> Vec<Row> {
        let (root, cols) = problem.body.root_world(at.theta);
        let d = (root - self.reference) / self.sigma_m;
        let row = |a: usize| match at.derivatives {
            Some(_) => cols.iter().map(|c| c[a] / self.sigma_m).collect(),
            None => Vec::new(),
        };
        vec![Row { value: d.x, jacobian: row(0) }, Row { value: d.z, jacobian: row(2) }]
    }
}

/// The outline offset's prior `δ / σ_δ` (see
/// [`crate::RefineOptions::outline_offset_sigma_px`]).
pub(crate) struct OutlineOffsetPrior {
    pub sigma_px: f64,
}

impl Residuals for OutlineOffsetPrior {
    fn part(&self) -> Part {
        Part::OutlineOffset
    }

    fn rows(&self, problem: &Problem, at: &BodyAt) -> Vec<Row> {
        let jacobian = match at.derivatives {
            Some(_) => problem.with_offset_column(Vec::new(), 1.0 / self.sigma_px),
            None => Vec::new(),
        };
        vec![Row { value: at.offset / self.sigma_px, jacobian }]
    }
}

/// The shape prior: `½ λ (β − μ)ᵀ Σ⁻¹ (β − μ)`, the Mahalanobis distance of β under
/// the PCA prior (a constant where β is held).
pub(crate) struct ShapePrior;

impl Prior for ShapePrior {
    fn part(&self) -> Part {
        Part::Prior
    }

    fn value(&self, problem: &Problem, theta: &[f64]) -> f64 {
        0.5 * problem.options.prior_weight * problem.prior_quadratic(theta)
    }

    fn add_normal_equations(&self, problem: &Problem, theta: &[f64], h: &mut DMatrix<f64>, g: &mut DVector<f64>) {
        let k = problem.body.components();
        let d = DVector::from_iterator(k, theta[..k].iter().zip(&problem.prior_mean).map(|(b, m)| b - m));
        let pw = if problem.options.refine_shape { problem.options.prior_weight } else { 0.0 };
        for r in 0..k {
            for c in 0..k {
                h[(r, c)] += pw * problem.prior_precision[(r, c)];
            }
        }
        let gp = &problem.prior_precision * d * pw;
        for c in 0..k {
            g[c] += gp[c];
        }
    }
}

/// The joint prior: `½ Σ_j λ_θ ‖a_j + ω_j‖² / σ_j²` over the refined joints, `a_j` the
/// joint changes made before this linearisation ([`joint_sigma`] gives σ_j).
pub(crate) struct PosePrior;

impl PosePrior {
    /// The weight `λ_θ / σ_j²` of each of θ's joint rows `[3J]` (per rad²).
    pub(crate) fn weights(problem: &Problem) -> Vec<f64> {
        let weight = |r: usize| {
            let joint = crate::linear_body::REFINED_JOINTS.get(r / 3).copied().unwrap_or("");
            let sigma = joint_sigma(&problem.options, joint);
            if problem.options.refine_pose { problem.options.pose_prior_weight / sigma.powi(2) } else { 0.0 }
        };
        (0..problem.pose_change.len()).map(weight).collect()
    }
}

impl Prior for PosePrior {
    fn part(&self) -> Part {
        Part::PosePrior
    }

    fn value(&self, problem: &Problem, theta: &[f64]) -> f64 {
        let joints = problem.body.layout().joint_rotations();
        0.5 * Self::weights(problem)
            .iter()
            .zip(&problem.pose_change)
            .zip(&theta[joints.start..])
            .map(|((p, a), w)| p * (a + w).powi(2))
            .sum::<f64>()
    }

    fn add_normal_equations(&self, problem: &Problem, theta: &[f64], h: &mut DMatrix<f64>, g: &mut DVector<f64>) {
        let o = problem.body.layout().joint_rotations().start;
        for (r, (a, pwt)) in problem.pose_change.iter().zip(Self::weights(problem)).enumerate() {
            h[(o + r, o + r)] += pwt;
            g[o + r] += pwt * (a + theta[o + r]);
        }
    }
}

impl Problem<'_> {
    /// The energy's residual terms for fixed correspondences, in row order: each
    /// view's edges, shading, model → image and image → model; then the ground,
    /// placement and outline offset priors, where the options ask for them.
    pub(crate) fn residual_terms<'s>(&'s self, corr: &'s [Correspondences]) -> Vec<Box<dyn Residuals + 's>> {
        let mut terms: Vec<Box<dyn Residuals + 's>> = Vec::new();
        for ((view, image), c) in self.views.iter().zip(self.terms).zip(corr) {
            let camera = &view.camera;
            if let Some(photo) = &image.photo {
                terms.push(Box::new(Edges { camera, photo, vertices: &c.edges }));
                if let Some(light) = &c.light {
                    terms.push(Box::new(Shading { camera, photo, light, vertices: &c.shading }));
                }
            }
            terms.push(Box::new(ModelToImage { camera, image, correspondences: c }));
            terms.push(Box::new(ImageToModel { camera, image, correspondences: c }));
        }
        if let Some(sigma_m) = self.options.ground_sigma_m {
            terms.push(Box::new(Ground { sigma_m }));
        }
        if let (Some(reference), Some(sigma_m)) = (self.root_reference, self.options.placement_sigma_m) {
            terms.push(Box::new(Placement { reference, sigma_m }));
        }
        if let Some(sigma_px) = self.options.outline_offset_sigma_px {
            terms.push(Box::new(OutlineOffsetPrior { sigma_px }));
        }
        terms
    }

    /// The priors on θ.
    pub(crate) fn priors(&self) -> [&'static dyn Prior; 2] {
        [&ShapePrior, &PosePrior]
    }

    /// The energy's terms at θ for fixed correspondences: `½ Σ ρ²` of each residual
    /// term's rows, and the priors' values.
    pub fn terms(&self, theta: &[f64], corr: &[Correspondences]) -> Terms {
        let at = BodyAt::new(self, theta, corr, false);
        let mut t = Terms::default();
        for term in self.residual_terms(corr) {
            t.add(term.part(), 0.5 * term.rows(self, &at).iter().map(|r| r.value * r.value).sum::<f64>());
        }
        for prior in self.priors() {
            t.add(prior.part(), prior.value(self, theta));
        }
        t
    }

    /// Every residual term's rows at θ with their Jacobian rows, for fixed
    /// correspondences.
    pub(crate) fn residuals(&self, theta: &[f64], corr: &[Correspondences]) -> Vec<Row> {
        let at = BodyAt::new(self, theta, corr, true);
        self.residual_terms(corr).iter().flat_map(|term| term.rows(self, &at)).collect()
    }
}
