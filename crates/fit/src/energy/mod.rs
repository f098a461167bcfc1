//! Refinement by Gauss–Newton / Levenberg–Marquardt on a two-way silhouette energy
//! (Balan et al. 2007), alternating with correspondences as 2D ICP does:
//!
//! `E(θ) = ½ w Σ_views [ Σ_{i ∈ rim} r_i² + Σ_{j} r_j² ] + ½ λ (β − μ)ᵀ Σ⁻¹ (β − μ)
//!        + ½ λ_θ Σ_joints ‖a_j + ω_j‖² / σ_j²`
//!
//! - model → image: the projections `q_i` of the model's rim vertices (normal ⟂ the
//!   viewing ray, on the rendered outline) read the image's signed distance `S_I`;
//! - image → model: each image outline point `c_j` (outward normal `n_j`) to its
//!   nearest rim projection `m(j)`, point to line;
//! - in a last phase outlines facing opposite ways do not match
//!   ([`RefineOptions::match_facing`]): there a rim vertex reads the nearest image
//!   outline facing its way, point to line, and `c_j` the nearest such rim vertex;
//!   its answer is kept where it lowers the energy above too;
//! - then, on masks, each limb one of whose joints has turned far from the start
//!   ([`RefineOptions::limb_reset_rad`]) set back to the start's turns and settled,
//!   kept where the energy falls (an arm led off to a wrong minimum early on);
//! - then, on masks, each wrist turned a few degrees either way about each axis is
//!   proposed ([`RefineOptions::wrist_proposal_rad`]), the lowest descended, kept
//!   where the energy falls (a hand whose fingers lie in the gaps between the true
//!   ones), then each elbow bent a few degrees either way about its x axis
//!   ([`RefineOptions::elbow_proposal_rad`]; a hand left a finger's width off along
//!   the hip's outline in a side view; with photos they are proposed after the
//!   silhouettes' phase instead);
//! - then, on masks, each hand placed by a pattern search over its wrist's turns on
//!   the pixels its silhouettes and the masks disagree on near it
//!   ([`crate::hand_overlap`], [`RefineOptions::hand_search_rad`]), settled, kept
//!   where the views then disagree with the masks on fewer pixels;
//! - where the answer still leaves a part off the masks' outlines (at least
//!   [`RefineOptions::restart_points_off`] outline points over [`OFF_OUTLINE_PX`]
//!   away), the whole refinement once more from the start reflected through the
//!   regressor's β ([`reflected_start`]), and where the start turns a wrist, from
//!   the start with both hands in line ([`RefineOptions::wrist_in_line_rad`]), the
//!   lowest energy kept (a body whose shape took a wrong way early, e.g. a broad back
//!   and hips for a bust; a hand started the wrong way round);
//! - priors: the Mahalanobis distance of β under the PCA prior, and a Gaussian on
//!   each refined joint's change `a_j + ω_j` from the regressor's pose (σ_θ = 1°; the
//!   wrists', which the regressor cannot read, their own [`RefineOptions::wrist_sigma`],
//!   and the elbows', which it reads only in part, [`RefineOptions::elbow_sigma`]).
//! - with a photo (Guan et al. 2009; [`crate::photo_terms`]):
//!   - edges: each model edge vertex (on the rendered outline or an internal depth
//!     edge, normal ⟂ ray, not occluded) reads the distance `D_E` to the photo's
//!     Canny edges, `r = D_E(q_i(θ)) − b_i`, `b_i` its distance at θ_c to the Canny
//!     edges of the photo the model would make (its shading under the fitted light,
//!     over the photo's background); kept only where both lie within the
//!     truncation when the correspondence is made (robust);
//!   - shading: the light `(a, g)` is fitted to the photo over the body's pixels
//!     from the model's rendered normals; each visible, lit vertex well inside both
//!     silhouettes gives `r = I(q_i(θ)) − a − gᵀ n_i(θ) − b_i`, with `b_i` the
//!     rendered model's own residual at θ_c (so it vanishes at the truth).
//!
//! - optionally ([`RefineOptions::outline_offset_sigma_px`]) an outline offset δ
//!   (px) shared by the views, for masks whose outline lies evenly off the body's:
//!   the rim residuals read `S_I(q_i) − b_i − δ`, the outline pairs add `+ δ`, and
//!   `½ (δ/σ_δ)²` is its prior.
//!
//! θ = [β (K), t (3, m), ψ (rad), ω (3 per refined joint, rad), δ (px)] of a
//! [`LinearBody`], laid out by [`crate::layout::Layout`]. Each term is one type in
//! [`terms`](self) yielding its residual rows and their Jacobian rows from one
//! definition; [`Problem::terms`] sums them per term, Gauss–Newton stacks them.
//! For fixed rim sets and correspondences the energy is smooth and its gradient
//! analytic (projection Jacobians × `∂X/∂θ`). [`crate::refine()`] re-linearises the body (a
//! true SCAPE rebuild at the new pose) once a step has turned a joint more than
//! [`RefineOptions::relinearise_rad`] from the linearised pose.

mod terms;

use crate::image_terms::SignedDistance;
use crate::jacobians::stacked_jacobian;
use crate::layout::Parameter;
use crate::linear_body::LinearBody;
use crate::options::RefineOptions;
use crate::photo_terms::Light;
use crate::view::*;
use bodyshape_body::Pose;
use bodyshape_geometry::Mesh;
use bodyshape_synth::render::Layer;
use nalgebra::{DMatrix, DVector, Vector2, Vector3};

/// The layers the photo terms read from the rendered body.
pub(crate) const PHOTO_LAYERS: [Layer; 4] = [Layer::Mask, Layer::Depth, Layer::Normals, Layer::Edges];

/// A vertex index and its residual's bias `b_i` (the rendered model's own value).
pub type VertexBias = (usize, f64);

/// The rim and correspondences of one view for the body at θ_c, where they were made.
///
/// Mesh vertices sit near, not on, the rendered outline; each residual subtracts the
/// rendered body's own value at θ_c, so residuals vanish where the rendered and the
/// image silhouettes agree (at the truth, exactly):
/// `r_i = S_I(q_i(θ)) − S_M(q_i(θ_c))` and
/// `r_j = S_M(c_j) + n_jᵀ (q_m(j)(θ) − q_m(j)(θ_c))` (the model outline moved along
/// the image normal by its nearest rim vertex facing the same way).
///
/// Outlines facing opposite ways do not match: where a thin part of the model lies
/// in a gap of the image (a hand's fingers seen edge-on, each between two true
/// ones), both outlines coincide and both distances read zero. There a rim vertex
/// reads, point to line, the nearest image outline point facing its way,
/// `r_i = n_jᵀ (c_j − q_i(θ)) − S_M(q_i(θ_c))`, and an image outline point the
/// nearest such rim vertex, `S_M(c_j)` replaced by `n_jᵀ (q_m(j)(θ_c) − c_j)`.
#[derive(Clone, Debug, Default)]
pub struct Correspondences {
    /// Rim vertex indices, `S_M(q_i(θ_c))` (px) and, where the image outline there
    /// faces the other way, the image outline point it reads instead.
    pub rim: Vec<(usize, f64, Option<usize>)>,
    /// (image outline point j, rim vertex, `S_M(c_j)` (px), `q(θ_c)` (px)).
    pub pairs: Vec<(usize, usize, f64, Vector2<f64>)>,
    /// Model edge vertices near a photo edge, with `b_i`: the distance (px) from
    /// their projection at θ_c to the edges of the photo the model would make.
    pub edges: Vec<VertexBias>,
    /// The light fitted to the photo, and the shading vertices with their bias `b_i`.
    pub light: Option<Light>,
    pub shading: Vec<VertexBias>,
    /// Each rim residual's weight, parallel to `rim` (empty: 1 each; see
    /// [`RefineOptions::rim_spacing_px`]).
    pub rim_weight: Vec<f64>,
}

/// The energy's parts at a parameter vector.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Terms {
    pub model_to_image: f64,
    pub image_to_model: f64,
    pub prior: f64,
    pub pose_prior: f64,
    pub ground: f64,
    pub placement: f64,
    pub edges: f64,
    pub shading: f64,
    /// The outline offset's prior `½ (δ/σ_δ)²`.
    pub outline_offset: f64,
}

impl Terms {
    pub fn total(&self) -> f64 {
        self.model_to_image
            + self.image_to_model
            + self.prior
            + self.pose_prior
            + self.ground
            + self.placement
            + self.edges
            + self.shading
            + self.outline_offset
    }

    /// The energy less the terms that measure a change from the start (the joint
    /// prior, which counts the joint changes made, and the placement prior, centred
    /// on the start's root): what fits from different starts are compared by.
    pub fn start_free(&self) -> f64 {
        self.total() - self.pose_prior - self.placement
    }
}

/// The refined body.
#[derive(Clone, Debug)]
pub struct Fit {
    pub beta: Vec<f64>,
    /// The refined pose (the regressor's with the joint changes applied).
    pub pose: Pose,
    /// Where the body stands: translation (m) of `P(β)` and turn about the vertical
    /// (rad, added to the pose's root rotation) at the final linearisation.
    pub translation: Vector3<f64>,
    pub turn: f64,
    /// The fitted body in the world frame (m), the template's triangles.
    pub mesh: Mesh,
    pub terms: Terms,
    /// Silhouette IoU per view (name, IoU), the fitted silhouette's outline moved by
    /// the fitted outline offset.
    pub iou: Vec<(String, f64)>,
    pub iterations: usize,
    /// The fitted outline offset `δ` (px; 0 unless
    /// [`RefineOptions::outline_offset_sigma_px`]): how far the masks' outlines lie
    /// outside the fitted body's.
    pub outline_offset_px: f64,
    /// With [`RefineOptions::outline_offset_keep_from_px`], the offset the check
    /// read, kept or not.
    pub outline_offset_seen_px: Option<f64>,
    /// Laplace approximation of β's uncertainty: the β block of the inverse
    /// Gauss–Newton Hessian at the fit `[K × K]` row-major (empty if singular).
    pub beta_covariance: Vec<f64>,
    /// Outline points, both ways and every view, farther than [`OFF_OUTLINE_PX`]
    /// from the other outline at the fit ([`outline_points_off`]): none where the
    /// body fits masks with ±1 px outline noise; a part left off the masks' outline
    /// shows as a run of them.
    pub outline_points_off: usize,
    /// Whether the answer is [`RefineOptions::restart_points_off`]'s restart's.
    pub restarted: bool,
}

/// How far (px) an outline point lies from the other outline to count in
/// [`Fit::outline_points_off`]: three times the masks' ±1 px outline noise.
pub const OFF_OUTLINE_PX: f64 = 3.0;

/// Outline points in `corr` — model rim to image outline and image outline to
/// model rim, every view — farther than [`OFF_OUTLINE_PX`] from the other outline.
pub fn outline_points_off(corr: &[Correspondences]) -> usize {
    corr.iter()
        .map(|c| {
            c.rim.iter().filter(|r| r.1.abs() > OFF_OUTLINE_PX).count()
                + c.pairs.iter().filter(|p| p.2.abs() > OFF_OUTLINE_PX).count()
        })
        .sum()
}

/// The start on the other side of the regressor's `start` β `[K]` from a fit's
/// `fitted` β `[K]`: `start − reflection · (fitted − start)` (PCA coefficients).
pub fn reflected_start(start: &[f64], fitted: &[f64], reflection: f64) -> Vec<f64> {
    start.iter().zip(fitted).map(|(s, f)| s - reflection * (f - s)).collect()
}

/// The energy at one linearisation.
#[derive(Debug)]
pub struct Problem<'a> {
    pub body: &'a LinearBody,
    pub(crate) views: &'a [View],
    pub(crate) terms: &'a [ViewTerms],
    pub(crate) prior_mean: Vec<f64>,
    /// Σ⁻¹ `[K × K]`.
    pub(crate) prior_precision: DMatrix<f64>,
    /// Joint changes `a_j` made so far `[3J]` (rad), which the joint prior counts.
    pub pose_change: Vec<f64>,
    /// Where the regressor put the root joint (world, m), for the placement prior.
    pub root_reference: Option<Vector3<f64>>,
    pub options: RefineOptions,
}

/// Intersection over union of two masks (> 127 is body).
pub fn iou(a: &[u8], b: &[u8]) -> f64 {
    let (mut inter, mut union) = (0usize, 0usize);
    for (&x, &y) in a.iter().zip(b) {
        let (x, y) = (x > 127, y > 127);
        inter += usize::from(x && y);
        union += usize::from(x || y);
    }
    if union == 0 { 1.0 } else { inter as f64 / union as f64 }
}

/// `mask` (`width × height`, > 127 is body) with its outline moved `offset` px out
/// (< 0: in): body where the mask's signed distance at the pixel centre exceeds
/// −`offset`. Unchanged for a zero offset or an empty mask.
pub fn outline_moved(mask: Vec<u8>, width: u32, height: u32, offset: f64) -> Vec<u8> {
    if offset == 0.0 {
        return mask;
    }
    match SignedDistance::of_mask(&mask, width, height) {
        Ok(field) => field.values.iter().map(|&d| if f64::from(d) > -offset { 255 } else { 0 }).collect(),
        Err(_) => mask,
    }
}

impl<'a> Problem<'a> {
    /// The problem of `images` for `body`, with the PCA prior `(mean, covariance
    /// [K × K])` and the joint changes made so far.
    pub fn new(
        body: &'a LinearBody,
        images: &'a Images,
        prior_mean: &[f64],
        prior_covariance: &[f64],
        pose_change: Vec<f64>,
        options: RefineOptions,
    ) -> Result<Self, FitError> {
        let k = body.components();
        let cov = DMatrix::from_row_slice(k, k, prior_covariance);
        let prior_precision = cov.cholesky().ok_or(FitError::Prior)?.inverse();
        let pose_change =
            if pose_change.len() == 3 * body.joints.len() { pose_change } else { vec![0.0; 3 * body.joints.len()] };
        Ok(Self {
            body,
            views: &images.views,
            terms: &images.terms,
            prior_mean: prior_mean.to_vec(),
            prior_precision,
            pose_change,
            root_reference: None,
            options,
        })
    }

    /// The same problem with the placement prior centred on `root` (world, m).
    pub fn with_root_reference(mut self, root: Vector3<f64>) -> Self {
        self.root_reference = Some(root);
        self
    }

    /// Whether a step moves parameter `p` of θ: β unless `refine_shape` is off, the
    /// placement (the height unless `hold_height`), the joints when `refine_pose` is on.
    pub(crate) fn moves(&self, p: usize) -> bool {
        let layout = self.body.layout();
        match layout.parameter(p) {
            Parameter::Shape(_) | Parameter::OutlineOffset => self.options.refine_shape,
            Parameter::Translation(_) | Parameter::Turn => !(self.options.hold_height && p == layout.height()),
            Parameter::Joint { .. } => self.options.refine_pose,
        }
    }

    /// Index of the outline offset `δ` in θ: after the body's parameters.
    pub(crate) fn offset_index(&self) -> usize {
        self.body.layout().outline_offset()
    }

    /// The outline offset `δ` (px) θ holds, 0 when it is not fitted (or θ has no slot).
    pub(crate) fn outline_offset(&self, theta: &[f64]) -> f64 {
        match self.options.outline_offset_sigma_px {
            Some(_) => theta.get(self.offset_index()).copied().unwrap_or(0.0),
            None => 0.0,
        }
    }

    /// Jacobian row `[P + 1]` of a silhouette residual: `body` over the body's
    /// parameters and `d_offset` on `δ` when the offset is fitted (a shape parameter:
    /// held when β is).
    pub(crate) fn with_offset_column(&self, mut body: Vec<f64>, d_offset: f64) -> Vec<f64> {
        if self.options.outline_offset_sigma_px.is_some() && self.options.refine_shape {
            body.resize(self.offset_index() + 1, 0.0);
            body[self.offset_index()] = d_offset;
        }
        body
    }

    pub(crate) fn weight(&self) -> f64 {
        1.0 / (self.options.sigma_px.powi(2) * self.options.correlation)
    }

    /// The mesh of θ.
    pub fn mesh(&self, theta: &[f64]) -> Mesh {
        let mut mesh = Mesh { vertices: Vec::new(), triangles: self.body.triangles.clone() };
        mesh.set_vertices_f64(&self.body.world(theta));
        mesh
    }
}

impl<'a> Problem<'a> {
    /// Weights of the edge and shading residuals.
    pub(crate) fn photo_weights(&self) -> (f64, f64) {
        (
            self.weight() * self.options.edge_weight,
            self.options.shading_weight / (self.options.shading_sigma.powi(2) * self.options.correlation),
        )
    }

    pub(crate) fn prior_quadratic(&self, theta: &[f64]) -> f64 {
        let k = self.body.components();
        let d = DVector::from_iterator(k, theta[..k].iter().zip(&self.prior_mean).map(|(b, m)| b - m));
        (d.transpose() * &self.prior_precision * &d)[(0, 0)]
    }

    /// Analytic gradient `∂E/∂θ` for fixed correspondences.
    pub fn gradient(&self, theta: &[f64], corr: &[Correspondences]) -> Vec<f64> {
        let (_, g) = self.normal_equations(theta, corr);
        g.iter().copied().collect()
    }

    /// Gauss–Newton `JᵀJ` (+ prior Hessian) and the gradient `Jᵀr` (+ prior gradient).
    pub(crate) fn normal_equations(&self, theta: &[f64], corr: &[Correspondences]) -> (DMatrix<f64>, DVector<f64>) {
        let n = theta.len();
        let rows = self.residuals(theta, corr);
        // The stacked Jacobian `[m × n]` and residuals `[m]`: `JᵀJ` and `Jᵀr` by gemm.
        let jacobian = stacked_jacobian(&rows, n);
        let residuals = faer::Mat::<f64>::from_fn(rows.len(), 1, |r, _| rows[r].value);
        let (jtj, jtr) = (jacobian.transpose() * &jacobian, jacobian.transpose() * &residuals);
        let mut h = DMatrix::<f64>::from_fn(n, n, |r, c| jtj[(r, c)]);
        let mut g = DVector::<f64>::from_fn(n, |r, _| jtr[(r, 0)]);
        for prior in self.priors() {
            prior.add_normal_equations(self, theta, &mut h, &mut g);
        }
        (h, g)
    }

    /// The outline offset (px) one Gauss–Newton step from θ (fixed correspondences)
    /// moves to, every other parameter free to follow: the offset the images ask
    /// for at a fit made with the masks taken as exact. 0 when the system is singular.
    pub(crate) fn offset_step(&self, theta: &[f64], corr: &[Correspondences]) -> f64 {
        let mut theta = theta.to_vec();
        theta.resize(self.offset_index() + 1, 0.0);
        let (mut h, g) = self.normal_equations(&theta, corr);
        for c in 0..h.nrows() {
            // Parameters that nothing constrains (joints held fixed) stay put.
            h[(c, c)] += 1e-9 + if h[(c, c)] == 0.0 { 1.0 } else { 0.0 };
        }
        h.cholesky().map_or(0.0, |chol| theta[self.offset_index()] - chol.solve(&g)[self.offset_index()])
    }

    /// One damped Gauss–Newton step from θ for fixed correspondences: the best of a
    /// few damping factors, or None when none lowers the energy.
    pub(crate) fn step(&self, theta: &[f64], corr: &[Correspondences], energy: f64) -> Option<(Vec<f64>, f64)> {
        let (h, g) = self.normal_equations(theta, corr);
        let n = theta.len();
        for damping in [1e-4, 1e-2, 1e-1, 1.0, 10.0] {
            let mut a = h.clone();
            for c in 0..n {
                // Parameters that nothing constrains (joints held fixed) stay put.
                a[(c, c)] += damping * h[(c, c)].max(1e-9) + if h[(c, c)] == 0.0 { 1.0 } else { 0.0 };
            }
            let Some(chol) = a.cholesky() else { continue };
            let delta = chol.solve(&(-&g));
            let next: Vec<f64> = theta.iter().zip(delta.iter()).map(|(a, b)| a + b).collect();
            let e = self.terms(&next, corr).total();
            if e < energy {
                return Some((next, e));
            }
        }
        None
    }
}
