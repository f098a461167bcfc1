//! The learned SCAPE model: synthesis of a mesh from shape β and pose θ
//! (`A_t = R_p[t](θ) S_t(β) Q_t(θ)`, then Eq. 3.10), and its compact file.

use crate::parts::part_rotations;
use crate::pose_space::{FEATURES_PER_JOINT, PoseSpace};
use crate::rebuild::Rebuilder;
use crate::semantic::SemanticMap;
use crate::shape_space::ShapeSpace;
use crate::sparse::FactorError;
use bodyshape_body::{Body, BodyModel, Pose};
use bodyshape_geometry::Mesh;
use bodyshape_geometry::binio::{BinError, Reader, Writer};
use nalgebra::{Matrix3, Point3, Vector3};
use std::path::Path;

/// Magic tag and version of the SCAPE model file.
pub const MAGIC: &str = "BSSCAPE";
pub const VERSION: u32 = 1;

/// A SCAPE model over the body model's template.
#[derive(Debug)]
pub struct ScapeModel {
    /// Template, skeleton, skinning parts, joint regressor and landmarks.
    pub body: BodyModel,
    /// The SCAPE template X: the body model's default phenotype in the rest pose
    /// ([`scape_template`]); β = 0, θ = rest rebuilds it.
    pub template: Mesh,
    /// Part of every triangle `[T]`.
    pub parts: Vec<u16>,
    pub pose: PoseSpace,
    pub shape: ShapeSpace,
    pub semantic: SemanticMap,
    /// Training report (JSON) stored with the model.
    pub info: String,
    rebuilder: Rebuilder,
    /// Rest-pose vertices of β = 0 `[V]` and per-component rest blend shapes `[K][3V]`
    /// (m, f32: half the memory traffic).
    rest_base: Vec<Vector3<f64>>,
    rest_blend: Vec<Vec<f32>>,
    /// Synthesis copies in 16 bits (half the memory traffic of f32, which bounds the
    /// speed): shape components `[K]` and pose weights `[T]` with their scales.
    shape_i16: Vec<(f32, Vec<i16>)>,
    pose_i16: Vec<(f32, Vec<i16>)>,
}

/// A vector as i16 with one scale (`x ≈ scale · q`).
fn pack_i16(v: &[f32]) -> (f32, Vec<i16>) {
    let max = v.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    let scale = if max > 0.0 { max / 32767.0 } else { 1.0 };
    (scale, v.iter().map(|x| (x / scale).round() as i16).collect())
}

/// Why a SCAPE model cannot be loaded or built.
#[derive(Debug, thiserror::Error)]
pub enum ScapeError {
    #[error("{0}")]
    Bin(#[from] BinError),
    #[error("cannot read {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("not a gzip-compressed SCAPE model: {0}")]
    Decompress(std::io::Error),
    #[error("SCAPE model does not match the body model: {0}")]
    Mismatch(String),
    #[error("{0}")]
    Factor(#[from] FactorError),
}

impl ScapeModel {
    /// Assembles a model and precomputes what synthesis needs: the factored
    /// reconstruction system and the rest-pose blend shapes (rebuild is linear in A).
    pub fn new(
        body: BodyModel,
        parts: Vec<u16>,
        pose: PoseSpace,
        shape: ShapeSpace,
        semantic: SemanticMap,
        info: String,
    ) -> Result<Self, ScapeError> {
        let template = scape_template(&body);
        let rebuilder = Rebuilder::new(&template, 0)?;
        let t_count = body.template.triangles.len();
        let identity = vec![Matrix3::identity(); t_count];
        let rest_base = rebuilder.rebuild(&identity);
        use rayon::prelude::*;
        let rest_blend = shape
            .components
            .par_iter()
            .map(|u| {
                let a: Vec<Matrix3<f64>> =
                    (0..t_count).map(|t| Matrix3::from_fn(|r, c| u[9 * t + 3 * r + c] as f64)).collect();
                // Rebuild is linear and A = I maps to rest_base: the response to u alone.
                let with = rebuilder.rebuild(&a.iter().map(|m| m + Matrix3::identity()).collect::<Vec<_>>());
                with.iter().zip(&rest_base).flat_map(|(w, b)| (w - b).map(|x| x as f32).data.0[0]).collect()
            })
            .collect();
        let shape_i16 = shape.components.iter().map(|u| pack_i16(u)).collect();
        let pose_i16 = pose.weights.iter().map(|w| pack_i16(w)).collect();
        Ok(Self {
            body,
            template,
            parts,
            pose,
            shape,
            semantic,
            info,
            rebuilder,
            rest_base,
            rest_blend,
            shape_i16,
            pose_i16,
        })
    }

    /// Number of shape components K.
    pub fn components(&self) -> usize {
        self.shape.len()
    }

    /// Rest-pose vertices of shape β (m; anchored, not placed): `V(β) = V_0 + Σ β_k B_k`.
    pub fn rest_vertices(&self, beta: &[f64]) -> Vec<Vector3<f64>> {
        let mut acc = vec![0.0f32; 3 * self.rest_base.len()];
        for (b, &w) in self.rest_blend.iter().zip(beta) {
            if w != 0.0 {
                let w = w as f32;
                for (x, &d) in acc.iter_mut().zip(b) {
                    *x += w * d;
                }
            }
        }
        self.rest_base
            .iter()
            .zip(acc.chunks_exact(3))
            .map(|(v, d)| v + Vector3::new(d[0] as f64, d[1] as f64, d[2] as f64))
            .collect()
    }

    /// Deformation gradients `A_t = R_p[t] S_t Q_t` `[T]` (Eq. 3.11) for β and a pose;
    /// `non_rigid = false` drops Q (rigid parts only, the eval's baseline).
    ///
    /// One fused pass: `vec(S − I) = Σ_k β_k u_k` accumulated in f32 from the 16-bit
    /// components, then per triangle `Q_t = W_t f_p(θ)` and the product.
    pub fn gradients(&self, beta: &[f64], pose: &Pose, non_rigid: bool) -> Vec<Matrix3<f64>> {
        let r = part_rotations(&self.body.skeleton, &pose.rotations());
        let t_count = self.parts.len();
        let mut flat = vec![0.0f32; 9 * t_count];
        for ((scale, u), &b) in self.shape_i16.iter().zip(beta) {
            if b != 0.0 {
                let w = b as f32 * scale;
                for (x, &q) in flat.iter_mut().zip(u) {
                    *x += w * q as f32;
                }
            }
        }
        let table: Vec<[f32; FEATURES_PER_JOINT]> = if non_rigid {
            self.pose.pair_features(&pose.axis_angle).iter().map(|f| f.map(|x| x as f32)).collect()
        } else {
            Vec::new()
        };
        let joints = self.body.skeleton.len();
        let mut f: Vec<f32> = Vec::with_capacity(64);
        (0..t_count)
            .map(|t| {
                let m = &flat[9 * t..9 * t + 9];
                let s =
                    Matrix3::new(m[0] + 1.0, m[1], m[2], m[3], m[4] + 1.0, m[5], m[6], m[7], m[8] + 1.0).cast::<f64>();
                let p = self.parts[t] as usize;
                let rs = r[p] * s;
                let drivers = &self.pose.drivers[t];
                if !non_rigid || drivers.is_empty() {
                    return rs;
                }
                f.clear();
                for &d in drivers {
                    f.extend_from_slice(&table[p * joints + d as usize]);
                }
                let n = f.len();
                let (scale, w) = &self.pose_i16[t];
                let mut q = [0.0f32; 9];
                for (d, row) in w.chunks_exact(n).enumerate() {
                    q[d] = scale * row.iter().zip(&f).map(|(&a, &b)| a as f32 * b).sum::<f32>();
                }
                let q = Matrix3::new(q[0] + 1.0, q[1], q[2], q[3], q[4] + 1.0, q[5], q[6], q[7], q[8] + 1.0);
                rs * q.cast::<f64>()
            })
            .collect()
    }

    /// Vertices `[V]` (m, anchored) rebuilt from gradients (Eq. 3.10).
    pub fn rebuild(&self, a: &[Matrix3<f64>]) -> Vec<Vector3<f64>> {
        self.rebuilder.rebuild(a)
    }

    /// The body of shape β in `pose`, placed in the world frame: the standing (rest)
    /// body has its lowest vertex on y = 0 and its horizontal volume centroid at the
    /// origin; a posed body keeps its root part where the pose's root rotation and
    /// translation put it. Joints are regressed from the standing body and posed.
    pub fn body(&self, beta: &[f64], pose: &Pose) -> Body {
        self.body_with(beta, pose, true)
    }

    /// As [`ScapeModel::body`], optionally without the non-rigid pose deformation.
    pub fn body_with(&self, beta: &[f64], pose: &Pose, non_rigid: bool) -> Body {
        let mut rest = self.rest_vertices(beta);
        let mut mesh = Mesh { vertices: Vec::new(), triangles: self.body.template.triangles.clone() };
        mesh.set_vertices_f64(&rest);
        let shift = bodyshape_geometry::mesh::ground_placement(&mesh);
        for v in &mut rest {
            *v += shift;
        }
        let joints = self.body.joints(&rest);
        let is_rest = pose.axis_angle.iter().all(|a| a.norm() == 0.0) && pose.root_translation.norm() == 0.0;
        if is_rest {
            mesh.set_vertices_f64(&rest);
            return Body { mesh, joints };
        }
        let mut posed = self.rebuild(&self.gradients(beta, pose, non_rigid));
        // Place the root part rigidly: R_0 (v − J_0) + J_0 + t.
        let rotations = pose.rotations();
        let frames = self.body.skeleton.posed_frames(&joints, &rotations, pose.root_translation);
        let r0 = rotations[0].to_rotation_matrix().into_inner();
        let (mut offset, mut n) = (Vector3::zeros(), 0usize);
        for i in 0..rest.len() {
            if self.body.skin.dominant(i) == 0 {
                offset += r0 * (rest[i] - joints[0]) + joints[0] + pose.root_translation - posed[i];
                n += 1;
            }
        }
        let offset = offset / n.max(1) as f64;
        for v in &mut posed {
            *v += offset;
        }
        mesh.set_vertices_f64(&posed);
        let posed_joints = frames.iter().map(|f| (f * Point3::origin()).coords).collect();
        Body { mesh, joints: posed_joints }
    }

    /// Serialises (gzip; shape components and pose weights as i16 with one f32 scale
    /// per vector).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = Writer::new(MAGIC, VERSION);
        w.str(&self.info);
        w.u32(self.body.vertex_count() as u32);
        w.u32(topology_hash(&self.body.template.triangles));
        w.u16s(&self.parts);
        w.u32(self.pose.weights.len() as u32);
        for v in &self.pose.weights {
            quantised(&mut w, v);
        }
        w.u32(self.shape.len() as u32);
        for u in &self.shape.components {
            smooth_quantised(&mut w, u);
        }
        let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        w.f32s(&f(&self.shape.eigenvalues));
        w.f32s(&f(&self.shape.variance_curve));
        w.f32s(&f(&self.shape.prior_mean));
        w.f32s(&f(&self.shape.prior_covariance));
        w.f32s(&f(&self.semantic.matrix));
        w.f32s(&self.semantic.ranges.iter().flat_map(|&(a, b)| [a as f32, b as f32]).collect::<Vec<_>>());
        bodyshape_geometry::binio::gzip(&w.bytes)
    }

    /// Reads [`ScapeModel::to_bytes`] for the given body model.
    pub fn from_bytes(compressed: &[u8], body: BodyModel) -> Result<Self, ScapeError> {
        let bytes = bodyshape_geometry::binio::gunzip(compressed).map_err(ScapeError::Decompress)?;
        let mut r = Reader::new(&bytes, MAGIC, VERSION)?;
        let info = r.str("info")?;
        let v_count = r.u32("vertex count")? as usize;
        let hash = r.u32("topology hash")?;
        if v_count != body.vertex_count() || hash != topology_hash(&body.template.triangles) {
            return Err(ScapeError::Mismatch(format!(
                "learned on a {v_count}-vertex template, the body model has {} vertices or other triangles",
                body.vertex_count()
            )));
        }
        let parts = r.u16s("parts")?;
        let t_count = body.template.triangles.len();
        if parts.len() != t_count || parts.iter().any(|&p| p as usize >= body.skeleton.len()) {
            return Err(ScapeError::Mismatch("triangle parts".into()));
        }
        let mut pose = PoseSpace::identity(&body, &parts);
        let n_w = r.u32("pose weight count")? as usize;
        if n_w != t_count {
            return Err(ScapeError::Mismatch("pose weights".into()));
        }
        for t in 0..t_count {
            let v = dequantised(&mut r, "pose weights")?;
            if v.len() != pose.weights[t].len() {
                return Err(ScapeError::Mismatch(format!("pose weights of triangle {t}")));
            }
            pose.weights[t] = v;
        }
        let k = r.u32("component count")? as usize;
        let mut components = Vec::with_capacity(k.min(1024));
        for _ in 0..k.min(1024) {
            let u = smooth_dequantised(&mut r, "shape component")?;
            if u.len() != 9 * t_count {
                return Err(ScapeError::Mismatch("shape component length".into()));
            }
            components.push(u);
        }
        let d = |v: Vec<f32>| v.into_iter().map(|x| x as f64).collect::<Vec<f64>>();
        let eigenvalues = d(r.f32s("eigenvalues")?);
        let variance_curve = d(r.f32s("variance curve")?);
        let prior_mean = d(r.f32s("prior mean")?);
        let prior_covariance = d(r.f32s("prior covariance")?);
        let matrix = d(r.f32s("semantic map")?);
        let ranges_flat = r.f32s("semantic ranges")?;
        r.finish()?;
        if prior_mean.len() != k || prior_covariance.len() != k * k || matrix.len() != 4 * k || ranges_flat.len() != 6 {
            return Err(ScapeError::Mismatch("shape prior or semantic map size".into()));
        }
        let shape = ShapeSpace { components, eigenvalues, variance_curve, prior_mean, prior_covariance };
        let ranges = ranges_flat.chunks_exact(2).map(|c| (c[0] as f64, c[1] as f64)).collect();
        let semantic = SemanticMap { matrix, components: k, ranges };
        Self::new(body, parts, pose, shape, semantic, info)
    }

    /// Loads a model file.
    pub fn load(path: &Path, body: BodyModel) -> Result<Self, ScapeError> {
        let bytes =
            std::fs::read(path).map_err(|source| ScapeError::Io { path: path.display().to_string(), source })?;
        Self::from_bytes(&bytes, body)
    }
}

/// The SCAPE template: the body model's default phenotype (the average person of
/// the pose set) in the rest pose. MakeHuman's base mesh itself is not that person:
/// its default ethnic mix and breast targets move it by centimetres.
pub fn scape_template(body: &BodyModel) -> Mesh {
    let mut m = body.template.clone();
    m.set_vertices_f64(&body.rest_vertices(&bodyshape_body::Phenotype::default()));
    m
}

/// FNV-1a hash of the triangle list: a cheap check that a model matches its template.
pub fn topology_hash(triangles: &[[u32; 3]]) -> u32 {
    let mut h: u32 = 0x811c9dc5;
    for t in triangles {
        for &i in t {
            for b in i.to_le_bytes() {
                h ^= b as u32;
                h = h.wrapping_mul(0x01000193);
            }
        }
    }
    h
}

/// Quantisation levels of shape components: 13 bits over ± the largest entry.
const SHAPE_LEVELS: f32 = 8191.0;

/// A shape component `[9T]` as nine planes (one per matrix entry) over the triangles,
/// quantised to ±[`SHAPE_LEVELS`] and delta-encoded along the triangle order, in
/// which neighbouring triangles are close, so the deltas are small and compress well.
fn smooth_quantised(w: &mut Writer, v: &[f32]) {
    let max = v.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    let scale = if max > 0.0 { max / SHAPE_LEVELS } else { 1.0 };
    let t_count = v.len() / 9;
    let mut out = Vec::with_capacity(v.len());
    for e in 0..9 {
        let mut prev = 0i32;
        for t in 0..t_count {
            let q = (v[9 * t + e] / scale).round() as i32;
            out.push((q - prev) as i16);
            prev = q;
        }
    }
    w.f32s(&[scale]);
    w.i16s(&out);
}

fn smooth_dequantised(r: &mut Reader<'_>, what: &str) -> Result<Vec<f32>, BinError> {
    let scale = r.f32s(what)?.first().copied().unwrap_or(1.0);
    if !scale.is_finite() {
        return Err(BinError::Invalid { what: what.into(), problem: "non-finite scale".into() });
    }
    let deltas = r.i16s(what)?;
    let t_count = deltas.len() / 9;
    let mut v = vec![0.0f32; deltas.len()];
    for e in 0..9 {
        let mut acc = 0i32;
        for t in 0..t_count {
            acc += deltas[e * t_count + t] as i32;
            v[9 * t + e] = acc as f32 * scale;
        }
    }
    Ok(v)
}

fn quantised(w: &mut Writer, v: &[f32]) {
    let max = v.iter().fold(0.0f32, |m, x| m.max(x.abs()));
    let scale = if max > 0.0 { max / 32767.0 } else { 1.0 };
    w.f32s(&[scale]);
    w.i16s(&v.iter().map(|x| (x / scale).round() as i16).collect::<Vec<_>>());
}

fn dequantised(r: &mut Reader<'_>, what: &str) -> Result<Vec<f32>, BinError> {
    let scale = r.f32s(what)?;
    let s = scale.first().copied().unwrap_or(1.0);
    if !s.is_finite() {
        return Err(BinError::Invalid { what: what.into(), problem: "non-finite scale".into() });
    }
    Ok(r.i16s(what)?.into_iter().map(|q| q as f32 * s).collect())
}
