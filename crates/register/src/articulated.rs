//! Articulated initialisation: pose and proportion the template's skeleton to the
//! markers and the scan before any free-form deformation, so that non-rigid ICP starts
//! with every limb in its place and of about its size (Allen et al. fit markers first
//! for the same reason; free-form ICP cannot slide a wrongly sized part along the
//! surface, it can only push it in or out).
//!
//! Unknowns: a similarity (rotation ω, translation t, log-scale), the local joint
//! rotations θ_j (axis-angle, j ≠ root) and two log-scales per body part, along its
//! bone and across it (length and girth). A part's scale matrix
//! `S_j = e^{σ_len} d dᵀ + e^{σ_girth} (I − d dᵀ)` (d the bone direction) acts in the
//! rest pose about its joint: rest joints `J'_c = J'_p + S_p (J_c − J_p)` and vertices
//! `v' = Σ_j w_j (J'_j + S_j (v − J_j))`,
//! then linear blend skinning poses them. Residuals: marker misses (m); point-to-plane
//! distances of a subsample of template vertices to their closest compatible scan
//! points (m, correspondences refreshed each round); ridges `r θ` and `r σ` toward the
//! rest pose and the template's proportions. Levenberg–Marquardt on a forward-difference
//! Jacobian; each evaluation skins only the vertices it needs.
//!
//! With [`StartShape::Phenotype`] the rest shape itself is fitted too: MakeHuman's macro
//! phenotype φ (gender, age, muscle, weight, height, proportions, breasts, ethnic mix;
//! [`bodyshape_body::Phenotype`]) blends the body model's macro targets,
//! `v(φ) = v̄ + Σ_k w_k(φ) Δ_k`, and the joints follow through the joint regressor. The
//! template's surface parametrisation then follows the body's shape the way MakeHuman's
//! targets move it, which no point-to-plane or marker term can tell on smooth skin: the
//! per-part scales alone leave the registration sliding along the surface by ~3 mm.
//! The part scales stay on top, for bodies outside the macro family. The fit starts
//! from a few phenotypes (`PHENOTYPE_STARTS`: muscle and weight trade off, and one
//! start can end in the wrong trade), runs each through the first correspondence round
//! and goes on with the one that leaves the scan and markers least.

use crate::markers::Marker;
use crate::scan::Scan;
use bodyshape_body::{BodyModel, Phenotype, Pose, Skinning};
use nalgebra::{DMatrix, DVector, Matrix3, Point3, Rotation3, Vector3};
use rayon::prelude::*;
use std::sync::{Arc, Mutex};

/// Ridge on joint rotations (m per rad): a joint turned by 0.1 rad costs like a 5 mm miss.
const POSE_RIDGE_M_PER_RAD: f64 = 0.05;
/// Every this many template vertices one joins the data term.
const DATA_STRIDE: usize = 8;
/// Correspondence rounds (closest points, then LM on fixed correspondences).
const ROUNDS: usize = 4;
/// Ridge on the phenotype parameters (m per unit of a [0, 1] parameter) toward the
/// default phenotype: weak, it only settles directions the data leave free (the ethnic
/// mix's overall scale).
const PHENOTYPE_RIDGE_M: f64 = 0.002;
/// Pull back into range (m per unit beyond it) of a phenotype parameter: the body is
/// made of the clamped value, so without it a parameter past its bound would have no
/// gradient and stay there.
const PHENOTYPE_BOUND_M: f64 = 0.05;
/// Starting (muscle, weight) of the phenotype fit. MakeHuman's muscle and weight targets
/// trade off: from the default (0.5, 0.5) a thin body without muscle ends at weight 0
/// and muscle ~0.8, markers twice their noise off (all 8 such validation scans, seed
/// 6061). Each start runs [`SCREEN_ROUNDS`] rounds and the best goes on.
const PHENOTYPE_STARTS: [(f64, f64); 3] = [(0.5, 0.5), (0.15, 0.15), (0.85, 0.85)];
/// Correspondence rounds every phenotype start runs before the best is kept.
const SCREEN_ROUNDS: usize = 1;
/// Cap on a vertex's point-to-plane distance when starts are compared (m).
const MISFIT_CAP_M: f64 = 0.01;
/// The fitted phenotype parameters, in [`Phenotype`]'s order of fields.
const PHENOTYPE_PARAMETERS: usize = 11;

/// What the rest shape of the articulated start may be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StartShape {
    /// The given template, proportioned only by the per-part scales.
    Template,
    /// A MakeHuman macro phenotype fitted with the pose (see the module doc).
    Phenotype,
}

/// The fit's weights for one start shape (chosen on validation scans, seed 6061).
#[derive(Clone, Copy)]
struct Weights {
    /// Weight of a data residual relative to a marker's (markers carry 5 mm noise).
    data: f64,
    /// Ridge on part log-scales (m per unit) in the first [`ROUNDS`] rounds, then in
    /// `extra_rounds` more: 0.03 makes a part 10% off the template's cost like 3 mm.
    part_scale_ridge_m: [f64; 2],
    extra_rounds: usize,
    /// Ridge on the global log-scale (m per unit; 0 = free).
    global_scale_ridge_m: f64,
}

impl StartShape {
    fn weights(self) -> Weights {
        match self {
            // The template's shape is wrong by centimetres: the part scales take it
            // up, and the markers lead.
            Self::Template => {
                Weights { data: 0.25, part_scale_ridge_m: [0.03, 0.03], extra_rounds: 0, global_scale_ridge_m: 0.0 }
            }
            // The phenotype takes the shape up first, with the scales held (scans are in
            // meters, and MakeHuman's height target sets the size); then the part scales
            // are let go a little for proportions outside the macro family. The scan's
            // points, not the noisy markers, lead.
            Self::Phenotype => {
                Weights { data: 1.0, part_scale_ridge_m: [1.0, 0.3], extra_rounds: 2, global_scale_ridge_m: 3.0 }
            }
        }
    }
}

/// The macro targets with each target's effect on the rest joints.
struct MacroBasis<'a> {
    body: &'a BodyModel,
    /// MakeHuman's base mesh `[V]` (m), before any target.
    base: Vec<Vector3<f64>>,
    /// Rest joints of the base mesh `[J]` and each target's joint delta `[K][J]` (m):
    /// the joint regressor is linear, so `J(φ) = J̄ + Σ_k w_k J(Δ_k)`.
    base_joints: Vec<Vector3<f64>>,
    joint_deltas: Vec<Vec<Vector3<f64>>>,
}

impl<'a> MacroBasis<'a> {
    fn new(body: &'a BodyModel) -> Self {
        let base = body.template.vertices_f64();
        let mut joint_deltas = Vec::with_capacity(body.targets.len());
        let mut dense = vec![Vector3::zeros(); base.len()];
        for t in &body.targets {
            for (&i, d) in t.indices.iter().zip(&t.deltas) {
                let d = Vector3::new(d[0] as f64, d[1] as f64, d[2] as f64);
                dense[i as usize] = d;
            }
            joint_deltas.push(body.joints(&dense));
            for &i in &t.indices {
                dense[i as usize] = Vector3::zeros();
            }
        }
        let base_joints = body.joints(&base);
        Self { body, base, base_joints, joint_deltas }
    }

    /// Target weights `w_k(φ)` `[K]`.
    fn weights(&self, phenotype: &Phenotype) -> Vec<f64> {
        self.body.targets.iter().map(|t| phenotype.target_weight(&t.variations)).collect()
    }

    /// Every rest vertex `[V]` of the weights `w` (m): `v̄ + Σ_k w_k Δ_k`, target by
    /// target, skipping those of weight zero (most, for any one phenotype).
    fn vertices(&self, w: &[f64]) -> Vec<Vector3<f64>> {
        let mut out = self.base.clone();
        for (wk, t) in w.iter().zip(&self.body.targets) {
            if *wk == 0.0 {
                continue;
            }
            for (&i, d) in t.indices.iter().zip(&t.deltas) {
                out[i as usize] += *wk * Vector3::new(d[0] as f64, d[1] as f64, d[2] as f64);
            }
        }
        out
    }

    /// Rest joints `[J]` of the weights `w` (m).
    fn joints(&self, w: &[f64]) -> Vec<Vector3<f64>> {
        let mut out = self.base_joints.clone();
        for (wk, deltas) in w.iter().zip(&self.joint_deltas) {
            if *wk != 0.0 {
                for (o, d) in out.iter_mut().zip(deltas) {
                    *o += *wk * d;
                }
            }
        }
        out
    }
}

/// Phenotype of the raw parameters `[11]` (Phenotype's field order), clamped to the
/// model's ranges.
fn phenotype_of(raw: &[f64]) -> Phenotype {
    let c = |x: f64, lo: f64| x.clamp(lo, 1.0);
    Phenotype {
        gender: c(raw[0], 0.0),
        age: c(raw[1], bodyshape_body::phenotype::MIN_AGE),
        muscle: c(raw[2], 0.0),
        weight: c(raw[3], 0.0),
        height: c(raw[4], 0.0),
        proportions: c(raw[5], 0.0),
        cupsize: c(raw[6], 0.0),
        firmness: c(raw[7], 0.0),
        african: c(raw[8], 1e-3),
        asian: c(raw[9], 1e-3),
        caucasian: c(raw[10], 1e-3),
    }
}

/// The raw parameters `[11]` of a phenotype (inverse of [`phenotype_of`] in range).
fn phenotype_raw(p: &Phenotype) -> [f64; PHENOTYPE_PARAMETERS] {
    [
        p.gender,
        p.age,
        p.muscle,
        p.weight,
        p.height,
        p.proportions,
        p.cupsize,
        p.firmness,
        p.african,
        p.asian,
        p.caucasian,
    ]
}

/// The template posed, proportioned and placed on the scan.
#[derive(Clone, Debug)]
pub struct PosedTemplate {
    /// All template vertices `[V]` (m, scan frame), skinned by DQS.
    pub vertices: Vec<Vector3<f64>>,
    pub pose: Pose,
    pub scale: f64,
    /// Per-part length and girth scale factors `[2J]` relative to the global scale.
    pub part_scales: Vec<f64>,
    /// The fitted macro phenotype ([`StartShape::Phenotype`] only).
    pub phenotype: Option<Phenotype>,
    /// RMS marker miss after the fit (m).
    pub marker_rms_m: f64,
}

/// The fixed inputs of the fit.
#[derive(Clone)]
struct Problem<'a> {
    body: &'a BodyModel,
    rest: &'a [Vector3<f64>],
    joints: Vec<Vector3<f64>>,
    /// The macro targets, when the phenotype is fitted.
    basis: Option<&'a MacroBasis<'a>>,
    weights: Weights,
    /// The part-scale ridge of the current round (m per unit).
    scale_ridge: f64,
    markers: &'a [Marker],
    /// Data vertices with their target point and unit normal (m).
    data: Vec<(u32, Vector3<f64>, Vector3<f64>)>,
    r0: Matrix3<f64>,
    /// Unit bone direction of each part `[J]`: toward its (first) child, or from its
    /// parent for end parts.
    bone_directions: Vec<Vector3<f64>>,
    rest_shapes: RestShapeCache,
}

/// Parameter layout: [ω (3), t (3), log s (1), θ_1..θ_{J−1} (3 each), σ_0..σ_{2J−1},
/// then φ (11) when the phenotype is fitted].
struct Params {
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
    scale: f64,
    pose: Pose,
    part_log_scales: Vec<f64>,
    phenotype: Option<Phenotype>,
}

/// The rest shape of one parameter vector: its vertices and rest joints.
struct RestShape {
    /// The phenotype's rest vertices `[V]` (m; empty for the plain template, whose
    /// vertices are the problem's `rest`).
    vertices: Vec<Vector3<f64>>,
    joints: Vec<Vector3<f64>>,
}

/// The last phenotype's rest shape, keyed by its parameters' bits. The forward-difference
/// Jacobian moves one parameter at a time, so all but the phenotype's 11 columns (of
/// ~270) see the same rest shape: blending the targets once for them took registration
/// from ~45% of its time in blending to next to none.
#[derive(Default)]
struct RestShapeCache(Mutex<Option<([u64; PHENOTYPE_PARAMETERS], Arc<RestShape>)>>);

impl Clone for RestShapeCache {
    /// An empty cache (each start of the fit fills its own).
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl Problem<'_> {
    fn joint_count(&self) -> usize {
        self.joints.len()
    }

    fn parameter_count(&self) -> usize {
        self.phenotype_offset() + if self.basis.is_some() { PHENOTYPE_PARAMETERS } else { 0 }
    }

    /// Index of the first phenotype parameter (= the count without them).
    fn phenotype_offset(&self) -> usize {
        7 + 3 * (self.joint_count() - 1) + 2 * self.joint_count()
    }

    /// The rest shape of `params`: the template's, or the phenotype's (blended once
    /// per phenotype, see [`RestShapeCache`]).
    fn rest_shape(&self, params: &Params) -> Arc<RestShape> {
        let (Some(b), Some(ph)) = (self.basis, &params.phenotype) else {
            return Arc::new(RestShape { vertices: Vec::new(), joints: self.joints.clone() });
        };
        let key = phenotype_raw(ph).map(f64::to_bits);
        let mut cache = self.rest_shapes.0.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some((k, shape)) = cache.as_ref()
            && *k == key
        {
            return Arc::clone(shape);
        }
        let weights = b.weights(ph);
        let shape = Arc::new(RestShape { vertices: b.vertices(&weights), joints: b.joints(&weights) });
        *cache = Some((key, Arc::clone(&shape)));
        shape
    }

    /// Rest vertex `i` of a rest shape (m).
    fn rest_vertex(&self, i: usize, shape: &RestShape) -> Vector3<f64> {
        if shape.vertices.is_empty() { self.rest[i] } else { shape.vertices[i] }
    }

    fn unpack(&self, p: &DVector<f64>) -> Params {
        let jn = self.joint_count();
        let mut pose = Pose::rest(jn);
        for j in 1..jn {
            let k = 7 + 3 * (j - 1);
            pose.axis_angle[j] = Vector3::new(p[k], p[k + 1], p[k + 2]);
        }
        let s0 = 7 + 3 * (jn - 1);
        Params {
            rotation: Rotation3::new(Vector3::new(p[0], p[1], p[2])).into_inner() * self.r0,
            translation: Vector3::new(p[3], p[4], p[5]),
            scale: p[6].exp(),
            pose,
            part_log_scales: (0..2 * jn).map(|j| p[s0 + j]).collect(),
            phenotype: self.basis.as_ref().map(|_| {
                let f = self.phenotype_offset();
                phenotype_of(&p.as_slice()[f..f + PHENOTYPE_PARAMETERS])
            }),
        }
    }

    /// Per-part scale matrices `S_j = e^{σ_len} d dᵀ + e^{σ_girth} (I − d dᵀ)` `[J]`,
    /// d the part's bone direction; `log_scales` is `[σ_len_0, σ_girth_0, σ_len_1, …]`.
    fn scale_matrices(&self, log_scales: &[f64]) -> Vec<Matrix3<f64>> {
        self.bone_directions
            .iter()
            .enumerate()
            .map(|(j, d)| {
                let along = d * d.transpose();
                along * log_scales[2 * j].exp() + (Matrix3::identity() - along) * log_scales[2 * j + 1].exp()
            })
            .collect()
    }

    /// Rest joints `J'` `[J]` of rest joints `joints`: each bone scaled by its parent
    /// part's matrix.
    fn scaled_joints(&self, joints: &[Vector3<f64>], scales: &[Matrix3<f64>]) -> Vec<Vector3<f64>> {
        let sk = &self.body.skeleton;
        let mut out: Vec<Vector3<f64>> = Vec::with_capacity(joints.len());
        for j in 0..joints.len() {
            out.push(match sk.parents[j] {
                None => joints[j],
                Some(p) => out[p] + scales[p] * (joints[j] - joints[p]),
            });
        }
        out
    }

    /// Rest vertex `v` (vertex `i` of a rest shape with rest joints `joints`) with the
    /// part scales applied: `Σ_j w_j (J'_j + S_j (v − J_j))`.
    fn scaled_vertex(
        &self,
        i: usize,
        v: Vector3<f64>,
        joints: &[Vector3<f64>],
        scaled_joints: &[Vector3<f64>],
        scales: &[Matrix3<f64>],
    ) -> Vector3<f64> {
        let mut out = Vector3::zeros();
        let mut sum = 0.0;
        for (j, w) in self.body.skin.of(i) {
            out += w * (scaled_joints[j] + scales[j] * (v - joints[j]));
            sum += w;
        }
        out / sum.max(1e-12)
    }

    /// Vertices `indices` posed (LBS) and placed by the parameters (m, scan frame).
    fn posed(&self, params: &Params, indices: impl Iterator<Item = usize>) -> Vec<Vector3<f64>> {
        let shape = self.rest_shape(params);
        let scales = self.scale_matrices(&params.part_log_scales);
        let joints = self.scaled_joints(&shape.joints, &scales);
        let transforms = self.body.skeleton.skinning_transforms(&joints, &params.pose.rotations(), Vector3::zeros());
        indices
            .map(|i| {
                let rest = self.rest_vertex(i, &shape);
                let v = Point3::from(self.scaled_vertex(i, rest, &shape.joints, &joints, &scales));
                let mut x = Vector3::zeros();
                let mut sum = 0.0;
                for (j, w) in self.body.skin.of(i) {
                    x += w * (transforms[j] * v).coords;
                    sum += w;
                }
                params.scale * params.rotation * (x / sum.max(1e-12)) + params.translation
            })
            .collect()
    }

    /// Data correspondences of parameters `p`: every [`DATA_STRIDE`]th vertex with its
    /// closest scan point and that point's normal, where the point is within 5 cm,
    /// faces the same way and is not on a hole's rim.
    fn correspondences(
        &self,
        p: &DVector<f64>,
        scan: &Scan,
        triangles: &[[u32; 3]],
    ) -> Vec<(u32, Vector3<f64>, Vector3<f64>)> {
        let all = self.posed(&self.unpack(p), 0..self.rest.len());
        let normals = crate::scan::vertex_normals(&all, triangles);
        (0..self.rest.len())
            .step_by(DATA_STRIDE)
            .filter_map(|i| {
                let (j, d2) = scan.nearest(&all[i]);
                let facing = normals[i].dot(&scan.normals[j]);
                let facing = if scan.oriented { facing } else { facing.abs() };
                (d2 < 0.05 * 0.05 && facing > 0.5 && !scan.boundary[j])
                    .then(|| (i as u32, scan.points[j], scan.normals[j]))
            })
            .collect()
    }

    /// How far parameters `p` leave the scan, comparable between starts (m²): over every
    /// [`DATA_STRIDE`]th vertex, the squared point-to-plane distance to its closest scan
    /// point, capped at [`MISFIT_CAP_M`] (a vertex over a hole costs the cap whatever
    /// the start), times the data weight squared.
    fn scan_misfit(&self, p: &DVector<f64>, scan: &Scan) -> f64 {
        let params = self.unpack(p);
        let x = self.posed(&params, (0..self.rest.len()).step_by(DATA_STRIDE));
        let w2 = self.weights.data * self.weights.data;
        x.iter()
            .map(|x| {
                let (j, _) = scan.nearest(x);
                let d = scan.normals[j].dot(&(x - scan.points[j])).abs().min(MISFIT_CAP_M);
                w2 * d * d
            })
            .sum()
    }

    /// Sum of squared marker misses of parameters `p` (m²).
    fn marker_misfit(&self, p: &DVector<f64>) -> f64 {
        let x = self.posed(&self.unpack(p), self.markers.iter().map(|m| m.vertex as usize));
        x.iter().zip(self.markers).map(|(x, m)| (x - m.point).norm_squared()).sum()
    }

    /// Residuals: markers (3M), data (D), pose ridge (3(J−1)), scale ridge (2J),
    /// phenotype ridge (11, when fitted), global-scale ridge (1).
    fn residuals(&self, p: &DVector<f64>) -> DVector<f64> {
        let params = self.unpack(p);
        let m = self.markers.len();
        let d = self.data.len();
        let indices = self.markers.iter().map(|mk| mk.vertex as usize).chain(self.data.iter().map(|x| x.0 as usize));
        let x = self.posed(&params, indices);
        let jn = self.joint_count();
        let phenotype_count = if self.basis.is_some() { PHENOTYPE_PARAMETERS } else { 0 };
        let mut out = DVector::zeros(3 * m + d + 3 * (jn - 1) + 2 * jn + phenotype_count + 1);
        let last = out.len() - 1;
        out[last] = self.weights.global_scale_ridge_m * p[6];
        for (k, mk) in self.markers.iter().enumerate() {
            out.fixed_rows_mut::<3>(3 * k).copy_from(&(x[k] - mk.point));
        }
        for (k, (_, u, n)) in self.data.iter().enumerate() {
            out[3 * m + k] = self.weights.data * n.dot(&(x[m + k] - u));
        }
        let base = 3 * m + d;
        for k in 7..7 + 3 * (jn - 1) {
            out[base + k - 7] = POSE_RIDGE_M_PER_RAD * p[k];
        }
        let s0 = 7 + 3 * (jn - 1);
        for j in 0..2 * jn {
            out[base + 3 * (jn - 1) + j] = self.scale_ridge * p[s0 + j];
        }
        if phenotype_count > 0 {
            let f = self.phenotype_offset();
            let default = phenotype_raw(&Phenotype::default());
            let clamped = phenotype_raw(&phenotype_of(&p.as_slice()[f..f + PHENOTYPE_PARAMETERS]));
            for k in 0..PHENOTYPE_PARAMETERS {
                out[base + 3 * (jn - 1) + 2 * jn + k] =
                    PHENOTYPE_RIDGE_M * (p[f + k] - default[k]) + PHENOTYPE_BOUND_M * (p[f + k] - clamped[k]);
            }
        }
        out
    }
}

/// Levenberg–Marquardt from `p` on `f`, forward-difference Jacobian.
fn levenberg_marquardt(
    f: &dyn Fn(&DVector<f64>) -> DVector<f64>,
    mut p: DVector<f64>,
    iterations: usize,
) -> DVector<f64> {
    let mut r = f(&p);
    let mut cost = r.norm_squared();
    let mut lambda = 1e-3;
    for _ in 0..iterations {
        let h = 1e-6;
        let mut jac = DMatrix::zeros(r.len(), p.len());
        for k in 0..p.len() {
            let mut q = p.clone();
            q[k] += h;
            jac.set_column(k, &((f(&q) - &r) / h));
        }
        let jt = jac.transpose();
        let jtj = &jt * &jac;
        let g = &jt * &r;
        let mut improved = false;
        for _ in 0..8 {
            let mut a = jtj.clone();
            for k in 0..p.len() {
                a[(k, k)] += lambda * (jtj[(k, k)] + 1e-9);
            }
            let Some(step) = a.cholesky().map(|c| c.solve(&(-&g))) else {
                lambda *= 10.0;
                continue;
            };
            let q = &p + &step;
            let rq = f(&q);
            let cq = rq.norm_squared();
            if cq < cost {
                let gain = (cost - cq) / cost.max(1e-300);
                p = q;
                r = rq;
                cost = cq;
                lambda = (lambda * 0.3).max(1e-9);
                improved = gain > 1e-6;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    p
}

/// Correspondence rounds `rounds` of the fit from `p` (see [`ROUNDS`]): closest
/// compatible scan points of every [`DATA_STRIDE`]th vertex, then LM on them. Without a
/// scan nothing changes.
fn fit_rounds(
    problem: &mut Problem,
    mut p: DVector<f64>,
    scan: Option<&Scan>,
    triangles: &[[u32; 3]],
    rounds: std::ops::Range<usize>,
) -> DVector<f64> {
    let Some(scan) = scan else { return p };
    for round in rounds {
        problem.scale_ridge = problem.weights.part_scale_ridge_m[usize::from(round >= ROUNDS)];
        problem.data = problem.correspondences(&p, scan, triangles);
        p = levenberg_marquardt(&|q| problem.residuals(q), p, 10);
    }
    p
}

/// Poses and proportions `rest` (the template's rest vertices) onto the markers and,
/// when given, the scan, starting from the marker similarity `(scale, rotation, translation)`;
/// `shape` says whether the rest shape is the template's or a fitted phenotype's (which
/// starts from the default phenotype, so `rest` should be that phenotype's).
pub fn pose_to_scan(
    body: &BodyModel,
    rest: &[Vector3<f64>],
    triangles: &[[u32; 3]],
    markers: &[Marker],
    scan: Option<&Scan>,
    similarity: (f64, Matrix3<f64>, Vector3<f64>),
    shape: StartShape,
) -> PosedTemplate {
    let (s0, r0, t0) = similarity;
    let joints = body.joints(rest);
    let bone_directions = (0..joints.len())
        .map(|j| {
            let children = body.skeleton.children(j);
            let d = match (children.first(), body.skeleton.parents[j]) {
                (Some(&c), _) => joints[c] - joints[j],
                (None, Some(p)) => joints[j] - joints[p],
                (None, None) => Vector3::y(),
            };
            d.try_normalize(1e-9).unwrap_or(Vector3::y())
        })
        .collect();
    let basis = (shape == StartShape::Phenotype && body.vertex_count() == rest.len()).then(|| MacroBasis::new(body));
    let weights = if basis.is_some() { StartShape::Phenotype } else { StartShape::Template }.weights();
    let scale_ridge = weights.part_scale_ridge_m[0];
    let problem = Problem {
        body,
        rest,
        joints,
        basis: basis.as_ref(),
        weights,
        scale_ridge,
        markers,
        data: Vec::new(),
        r0,
        bone_directions,
        rest_shapes: RestShapeCache::default(),
    };
    let mut p = DVector::zeros(problem.parameter_count());
    p[3] = t0.x;
    p[4] = t0.y;
    p[5] = t0.z;
    p[6] = s0.ln();
    let starts: Vec<DVector<f64>> = if problem.basis.is_some() {
        let f = problem.phenotype_offset();
        PHENOTYPE_STARTS
            .iter()
            .map(|&(muscle, weight)| {
                let mut q = p.clone();
                let start = Phenotype { muscle, weight, ..Phenotype::default() };
                q.rows_mut(f, PHENOTYPE_PARAMETERS).copy_from_slice(&phenotype_raw(&start));
                q
            })
            .collect()
    } else {
        vec![p]
    };
    let total_rounds = ROUNDS + problem.weights.extra_rounds;
    // Every start through the screening rounds, then the best of them on to the end.
    let screened: Vec<(Problem, DVector<f64>)> = starts
        .into_par_iter()
        .map(|p| {
            let mut problem = problem.clone();
            let p = levenberg_marquardt(&|q| problem.residuals(q), p, 30);
            let p = fit_rounds(&mut problem, p, scan, triangles, 0..SCREEN_ROUNDS.min(total_rounds));
            (problem, p)
        })
        .collect();
    let (mut problem, p) = screened
        .into_iter()
        .map(|(problem, p)| {
            let score = scan.map_or(0.0, |scan| problem.scan_misfit(&p, scan)) + problem.marker_misfit(&p);
            (score, problem, p)
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, problem, p)| (problem, p))
        .expect("at least one start");
    let p = fit_rounds(&mut problem, p, scan, triangles, SCREEN_ROUNDS.min(total_rounds)..total_rounds);
    let params = problem.unpack(&p);
    let shape = problem.rest_shape(&params);
    let scales = problem.scale_matrices(&params.part_log_scales);
    let part_scales: Vec<f64> = params.part_log_scales.iter().map(|s| s.exp()).collect();
    let joints = problem.scaled_joints(&shape.joints, &scales);
    let scaled_rest: Vec<Vector3<f64>> = (0..rest.len())
        .map(|i| problem.scaled_vertex(i, problem.rest_vertex(i, &shape), &shape.joints, &joints, &scales))
        .collect();
    let transforms = body.skeleton.skinning_transforms(&joints, &params.pose.rotations(), Vector3::zeros());
    let posed = bodyshape_body::skinning::skin(&scaled_rest, &body.skin, &transforms, Skinning::Dqs);
    let vertices: Vec<Vector3<f64>> =
        posed.iter().map(|x| params.scale * params.rotation * x + params.translation).collect();
    let marker_rms_m = (markers.iter().map(|m| (vertices[m.vertex as usize] - m.point).norm_squared()).sum::<f64>()
        / markers.len().max(1) as f64)
        .sqrt();
    PosedTemplate {
        vertices,
        pose: params.pose,
        scale: params.scale,
        part_scales,
        phenotype: params.phenotype,
        marker_rms_m,
    }
}
