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

use crate::markers::Marker;
use crate::scan::Scan;
use bodyshape_body::{BodyModel, Pose, Skinning};
use nalgebra::{DMatrix, DVector, Matrix3, Point3, Rotation3, Vector3};

/// Ridge on joint rotations (m per rad): a joint turned by 0.1 rad costs like a 5 mm miss.
const POSE_RIDGE_M_PER_RAD: f64 = 0.05;
/// Ridge on part log-scales (m per unit): a part 10% off the template's costs like 3 mm.
const SCALE_RIDGE_M: f64 = 0.03;
/// Every this many template vertices one joins the data term.
const DATA_STRIDE: usize = 8;
/// Weight of a data residual relative to a marker's (there are many more of them).
const DATA_WEIGHT: f64 = 0.25;
/// Correspondence rounds (closest points, then LM on fixed correspondences).
const ROUNDS: usize = 4;

/// The template posed, proportioned and placed on the scan.
#[derive(Clone, Debug)]
pub struct PosedTemplate {
    /// All template vertices `[V]` (m, scan frame), skinned by DQS.
    pub vertices: Vec<Vector3<f64>>,
    pub pose: Pose,
    pub scale: f64,
    /// Per-part length and girth scale factors `[2J]` relative to the global scale.
    pub part_scales: Vec<f64>,
    /// RMS marker miss after the fit (m).
    pub marker_rms_m: f64,
}

/// The fixed inputs of the fit.
struct Problem<'a> {
    body: &'a BodyModel,
    rest: &'a [Vector3<f64>],
    joints: Vec<Vector3<f64>>,
    markers: &'a [Marker],
    /// Data vertices with their target point and unit normal (m).
    data: Vec<(u32, Vector3<f64>, Vector3<f64>)>,
    r0: Matrix3<f64>,
    /// Unit bone direction of each part `[J]`: toward its (first) child, or from its
    /// parent for end parts.
    bone_directions: Vec<Vector3<f64>>,
}

/// Parameter layout: [ω (3), t (3), log s (1), θ_1..θ_{J−1} (3 each), σ_0..σ_{J−1}].
struct Params {
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
    scale: f64,
    pose: Pose,
    part_log_scales: Vec<f64>,
}

impl Problem<'_> {
    fn joint_count(&self) -> usize {
        self.joints.len()
    }

    fn parameter_count(&self) -> usize {
        7 + 3 * (self.joint_count() - 1) + 2 * self.joint_count()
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

    /// Rest joints `J'` `[J]`: each bone scaled by its parent part's matrix.
    fn scaled_joints(&self, scales: &[Matrix3<f64>]) -> Vec<Vector3<f64>> {
        let sk = &self.body.skeleton;
        let mut out: Vec<Vector3<f64>> = Vec::with_capacity(self.joints.len());
        for j in 0..self.joints.len() {
            out.push(match sk.parents[j] {
                None => self.joints[j],
                Some(p) => out[p] + scales[p] * (self.joints[j] - self.joints[p]),
            });
        }
        out
    }

    /// Rest vertex `i` with the part scales applied: `Σ_j w_j (J'_j + S_j (v − J_j))`.
    fn scaled_vertex(&self, i: usize, scaled_joints: &[Vector3<f64>], scales: &[Matrix3<f64>]) -> Vector3<f64> {
        let v = self.rest[i];
        let mut out = Vector3::zeros();
        let mut sum = 0.0;
        for (j, w) in self.body.skin.of(i) {
            out += w * (scaled_joints[j] + scales[j] * (v - self.joints[j]));
            sum += w;
        }
        out / sum.max(1e-12)
    }

    /// Vertices `indices` posed (LBS) and placed by the parameters (m, scan frame).
    fn posed(&self, params: &Params, indices: impl Iterator<Item = usize>) -> Vec<Vector3<f64>> {
        let scales = self.scale_matrices(&params.part_log_scales);
        let joints = self.scaled_joints(&scales);
        let transforms = self.body.skeleton.skinning_transforms(&joints, &params.pose.rotations(), Vector3::zeros());
        indices
            .map(|i| {
                let v = Point3::from(self.scaled_vertex(i, &joints, &scales));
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

    /// Residuals: markers (3M), data (D), pose ridge (3(J−1)), scale ridge (J).
    fn residuals(&self, p: &DVector<f64>) -> DVector<f64> {
        let params = self.unpack(p);
        let m = self.markers.len();
        let d = self.data.len();
        let indices = self.markers.iter().map(|mk| mk.vertex as usize).chain(self.data.iter().map(|x| x.0 as usize));
        let x = self.posed(&params, indices);
        let jn = self.joint_count();
        let mut out = DVector::zeros(3 * m + d + 3 * (jn - 1) + 2 * jn);
        for (k, mk) in self.markers.iter().enumerate() {
            out.fixed_rows_mut::<3>(3 * k).copy_from(&(x[k] - mk.point));
        }
        for (k, (_, u, n)) in self.data.iter().enumerate() {
            out[3 * m + k] = DATA_WEIGHT * n.dot(&(x[m + k] - u));
        }
        let base = 3 * m + d;
        for k in 7..7 + 3 * (jn - 1) {
            out[base + k - 7] = POSE_RIDGE_M_PER_RAD * p[k];
        }
        let s0 = 7 + 3 * (jn - 1);
        for j in 0..2 * jn {
            out[base + 3 * (jn - 1) + j] = SCALE_RIDGE_M * p[s0 + j];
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

/// Poses and proportions `rest` (the template's rest vertices) onto the markers and,
/// when given, the scan, starting from the marker similarity `(scale, rotation, translation)`.
pub fn pose_to_scan(
    body: &BodyModel,
    rest: &[Vector3<f64>],
    triangles: &[[u32; 3]],
    markers: &[Marker],
    scan: Option<&Scan>,
    similarity: (f64, Matrix3<f64>, Vector3<f64>),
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
    let mut problem = Problem { body, rest, joints, markers, data: Vec::new(), r0, bone_directions };
    let mut p = DVector::zeros(problem.parameter_count());
    p[3] = t0.x;
    p[4] = t0.y;
    p[5] = t0.z;
    p[6] = s0.ln();
    p = levenberg_marquardt(&|q| problem.residuals(q), p, 30);
    if let Some(scan) = scan {
        for _ in 0..ROUNDS {
            let params = problem.unpack(&p);
            let all = problem.posed(&params, 0..rest.len());
            let normals = crate::nicp::vertex_normals(&all, triangles);
            problem.data = (0..rest.len())
                .step_by(DATA_STRIDE)
                .filter_map(|i| {
                    let (j, d2) = scan.nearest(&all[i]);
                    let facing = normals[i].dot(&scan.normals[j]);
                    let facing = if scan.oriented { facing } else { facing.abs() };
                    (d2 < 0.05 * 0.05 && facing > 0.5 && !scan.boundary[j])
                        .then(|| (i as u32, scan.points[j], scan.normals[j]))
                })
                .collect();
            p = levenberg_marquardt(&|q| problem.residuals(q), p, 10);
        }
    }
    let params = problem.unpack(&p);
    let scales = problem.scale_matrices(&params.part_log_scales);
    let part_scales: Vec<f64> = params.part_log_scales.iter().map(|s| s.exp()).collect();
    let joints = problem.scaled_joints(&scales);
    let scaled_rest: Vec<Vector3<f64>> = (0..rest.len()).map(|i| problem.scaled_vertex(i, &joints, &scales)).collect();
    let transforms = body.skeleton.skinning_transforms(&joints, &params.pose.rotations(), Vector3::zeros());
    let posed = bodyshape_body::skinning::skin(&scaled_rest, &body.skin, &transforms, Skinning::Dqs);
    let vertices: Vec<Vector3<f64>> =
        posed.iter().map(|x| params.scale * params.rotation * x + params.translation).collect();
    let marker_rms_m = (markers.iter().map(|m| (vertices[m.vertex as usize] - m.point).norm_squared()).sum::<f64>()
        / markers.len().max(1) as f64)
        .sqrt();
    PosedTemplate { vertices, pose: params.pose, scale: params.scale, part_scales, marker_rms_m }
}
