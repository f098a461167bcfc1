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

/// A pose's factors of the deformation gradients (Eq. 3.11), from
/// [`ScapeModel::pose_factors`].
#[derive(Clone, Debug)]
pub struct PoseFactors {
    /// Rigid part rotations `R_p` `[P]`.
    pub part_rotations: Vec<Matrix3<f64>>,
    /// Pose-dependent deformations `Q_t` `[T]` (None: identity).
    pub deformations: Vec<Option<Matrix3<f64>>>,
}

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
    /// Rest-pose vertices of β = 0 `[V]` and the rest blend shapes vertex-major
    /// `[V][K][3]` (m per unit β_k, f32: one contiguous stream per body).
    rest_base: Vec<Vector3<f64>>,
    rest_blend: Vec<f32>,
    /// Rigid triangles' shape blend moved into vertex space, one block per part
    /// ([`PartBlend`]); with them, synthesis streams 3 numbers per vertex and
    /// component instead of 9 per triangle and component.
    part_blends: Vec<PartBlend>,
    /// Triangles with a pose-dependent deformation (non-empty drivers) `[N]`, and for
    /// each one contiguous block (one stream per body): its shape components `[K][9]`
    /// then its pose weights transposed `[6·|drivers|][9]`; block i starts at
    /// `non_rigid_start[i]`.
    non_rigid: Vec<u32>,
    non_rigid_blocks: Vec<f32>,
    non_rigid_start: Vec<usize>,
}

/// The shape blend of one part's rigid triangles (Q_t = I), scattered into the
/// reconstruction's right-hand side. Scatter is linear and a part's rotation R_p
/// acts on every edge alike, so `Σ_{t∈p} Gₜᵀ vec(R_p S_t(β) X_t)
/// = R_p (b_p + Σ_k β_k B_pk)` with per-vertex 3-vectors b_p, B_pk precomputed.
#[derive(Debug)]
struct PartBlend {
    /// Vertices touched by the part's rigid triangles `[n]`.
    vertices: Vec<u32>,
    /// `b_p`: the scatter of the template edges X_t `[3n]` (m).
    base: Vec<f32>,
    /// `B_pk`: the scatter of U_kt X_t for each component `[K][3n]` (m per unit β_k).
    components: Vec<Vec<f32>>,
}

/// Precomputes [`PartBlend`] for every part.
fn part_blends(
    rebuilder: &Rebuilder,
    parts: &[u16],
    drivers: &[Vec<u8>],
    shape: &ShapeSpace,
    part_count: usize,
    vertex_count: usize,
) -> Vec<PartBlend> {
    use rayon::prelude::*;
    let edges = rebuilder.edges();
    let triangles = rebuilder.triangles();
    (0..part_count)
        .into_par_iter()
        .map(|p| {
            let mut local = vec![u32::MAX; vertex_count];
            let rigid: Vec<usize> =
                (0..parts.len()).filter(|&t| parts[t] as usize == p && drivers[t].is_empty()).collect();
            let mut vertices: Vec<u32> = rigid.iter().flat_map(|&t| triangles[t]).collect();
            vertices.sort_unstable();
            vertices.dedup();
            for (i, &v) in vertices.iter().enumerate() {
                local[v as usize] = i as u32;
            }
            // The scatter of Gᵀ vec(D_t X_t) over the part's rigid triangles, per vertex.
            let scatter = |deform: &dyn Fn(usize) -> Matrix3<f64>| -> Vec<f32> {
                let mut rhs = vec![0.0f64; 3 * vertices.len()];
                for &t in &rigid {
                    let target = deform(t) * edges[t];
                    let tri = triangles[t];
                    let first = local[tri[0] as usize] as usize;
                    for k in 0..2 {
                        let other = local[tri[k + 1] as usize] as usize;
                        for c in 0..3 {
                            rhs[3 * other + c] += target[(c, k)];
                            rhs[3 * first + c] -= target[(c, k)];
                        }
                    }
                }
                rhs.into_iter().map(|x| x as f32).collect()
            };
            let base = scatter(&|_| Matrix3::identity());
            let components = shape
                .components
                .iter()
                .map(|u| scatter(&|t| Matrix3::from_fn(|r, c| u[9 * t + 3 * r + c] as f64)))
                .collect();
            PartBlend { base, vertices, components }
        })
        .collect()
}

/// `acc += w · x` (f32).
#[inline]
fn axpy(acc: &mut [f32], w: f32, x: &[f32]) {
    for (a, &v) in acc.iter_mut().zip(x) {
        *a += w * v;
    }
}

/// `Σ_j w_j row_j` over rows of 9 values (`rows` is `[w.len()][9]`).
#[inline]
fn weighted_rows(w: &[f32], rows: &[f32]) -> [f32; 9] {
    let mut m = [0.0f32; 9];
    for (&wj, row) in w.iter().zip(rows.chunks_exact(9)) {
        for (x, &v) in m.iter_mut().zip(row) {
            *x += wj * v;
        }
    }
    m
}

/// A 3 × 3 matrix `I + m` from 9 row-major f32 values.
#[inline]
fn identity_plus(m: &[f32]) -> Matrix3<f64> {
    Matrix3::new(m[0] + 1.0, m[1], m[2], m[3], m[4] + 1.0, m[5], m[6], m[7], m[8] + 1.0).cast::<f64>()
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
        // Rebuild is linear with the anchor fixed: component u's rest blend shape is the
        // rebuild of the gradients u_t alone; all K in one back-substitution.
        let edges = rebuilder.edges();
        let rhs: Vec<Vec<Vector3<f64>>> = shape
            .components
            .par_iter()
            .map(|u| {
                let mut rhs = vec![Vector3::zeros(); rest_base.len()];
                for (t, x) in edges.iter().enumerate() {
                    let u_t = Matrix3::from_fn(|r, c| u[9 * t + 3 * r + c] as f64);
                    rebuilder.scatter_edges(t, &(u_t * x), &mut rhs);
                }
                rhs
            })
            .collect();
        // Two halves of the back-substitutions on two threads.
        let (first, second) = rhs.split_at(rhs.len() / 2);
        let (mut responses, rest) =
            rayon::join(|| rebuilder.solve_vertex_rhs_many(first), || rebuilder.solve_vertex_rhs_many(second));
        responses.extend(rest);
        let k = responses.len();
        let mut rest_blend = vec![0.0f32; 3 * k * rest_base.len()];
        for (c, response) in responses.iter().enumerate() {
            for (v, d) in response.iter().enumerate() {
                for a in 0..3 {
                    rest_blend[(v * k + c) * 3 + a] = d[a] as f32;
                }
            }
        }

        let part_blends =
            part_blends(&rebuilder, &parts, &pose.drivers, &shape, body.skeleton.len(), body.vertex_count());
        let non_rigid: Vec<u32> = (0..t_count as u32).filter(|&t| !pose.drivers[t as usize].is_empty()).collect();
        let (mut non_rigid_blocks, mut non_rigid_start) = (Vec::new(), Vec::with_capacity(non_rigid.len() + 1));
        for &t in &non_rigid {
            let t = t as usize;
            non_rigid_start.push(non_rigid_blocks.len());
            for u in &shape.components {
                non_rigid_blocks.extend_from_slice(&u[9 * t..9 * t + 9]);
            }
            let n = FEATURES_PER_JOINT * pose.drivers[t].len();
            for j in 0..n {
                non_rigid_blocks.extend((0..9).map(|d| pose.weights[t][d * n + j]));
            }
        }
        non_rigid_start.push(non_rigid_blocks.len());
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
            part_blends,
            non_rigid,
            non_rigid_blocks,
            non_rigid_start,
        })
    }

    /// Number of shape components K.
    pub fn components(&self) -> usize {
        self.shape.len()
    }

    /// Rest-pose vertices of shape β (m; anchored, not placed): `V(β) = V_0 + Σ β_k B_k`.
    pub fn rest_vertices(&self, beta: &[f64]) -> Vec<Vector3<f64>> {
        let k = self.shape.len();
        let beta32: Vec<f32> = beta.iter().take(k).map(|&b| b as f32).collect();
        self.rest_base
            .iter()
            .zip(self.rest_blend.chunks_exact(3 * k))
            .map(|(v, blend)| {
                let mut d = [0.0f32; 3];
                for (&b, u) in beta32.iter().zip(blend.chunks_exact(3)) {
                    for (x, &y) in d.iter_mut().zip(u) {
                        *x += b * y;
                    }
                }
                v + Vector3::new(d[0] as f64, d[1] as f64, d[2] as f64)
            })
            .collect()
    }

    /// The shape β `[K]` whose rest vertices are closest to `vertices` `[V]` (m, in the
    /// template's topology, rest pose) up to a translation: linear least squares
    /// `min_β,t Σ_i ‖V_0,i + Σ_k β_k B_k,i + t − y_i‖²` over the vertices `use_vertex`
    /// marks (None: all), with a tiny ridge (10⁻⁹ of the mean diagonal) that only
    /// matters for degenerate spaces.
    pub fn fit_rest_shape(&self, vertices: &[Vector3<f64>], use_vertex: Option<&[bool]>) -> Vec<f64> {
        let k = self.shape.len();
        let used: Vec<usize> = (0..self.rest_base.len().min(vertices.len()))
            .filter(|&i| use_vertex.is_none_or(|u| u.get(i).copied().unwrap_or(false)))
            .collect();
        if k == 0 || used.is_empty() {
            return vec![0.0; k];
        }
        let n = used.len() as f64;
        // Centre blends and residual over the used vertices: this eliminates t.
        let blend = |i: usize, c: usize| {
            let o = (i * k + c) * 3;
            Vector3::new(self.rest_blend[o] as f64, self.rest_blend[o + 1] as f64, self.rest_blend[o + 2] as f64)
        };
        let mean_blend: Vec<Vector3<f64>> =
            (0..k).map(|c| used.iter().map(|&i| blend(i, c)).sum::<Vector3<f64>>() / n).collect();
        let mean_residual = used.iter().map(|&i| vertices[i] - self.rest_base[i]).sum::<Vector3<f64>>() / n;
        let mut normal = nalgebra::DMatrix::<f64>::zeros(k, k);
        let mut rhs = nalgebra::DVector::<f64>::zeros(k);
        let mut row = vec![Vector3::zeros(); k];
        for &i in &used {
            for (c, r) in row.iter_mut().enumerate() {
                *r = blend(i, c) - mean_blend[c];
            }
            let d = vertices[i] - self.rest_base[i] - mean_residual;
            for a in 0..k {
                rhs[a] += row[a].dot(&d);
                for b in a..k {
                    normal[(a, b)] += row[a].dot(&row[b]);
                }
            }
        }
        let ridge = 1e-9 * (0..k).map(|a| normal[(a, a)]).sum::<f64>() / k as f64;
        for a in 0..k {
            normal[(a, a)] += ridge;
            for b in 0..a {
                normal[(a, b)] = normal[(b, a)];
            }
        }
        normal.cholesky().map(|c| c.solve(&rhs).iter().copied().collect()).unwrap_or_else(|| vec![0.0; k])
    }

    /// Deformation gradients `A_t = R_p[t] S_t Q_t` `[T]` (Eq. 3.11) for β and a pose;
    /// `non_rigid = false` drops Q (rigid parts only, the eval's baseline).
    ///
    /// `vec(S − I) = Σ_k β_k u_k` (the PCA shape space) accumulated in f32, then per triangle
    /// `Q_t = I + W_t f_p(θ)` (the linear pose regression) and the product.
    pub fn gradients(&self, beta: &[f64], pose: &Pose, non_rigid: bool) -> Vec<Matrix3<f64>> {
        self.gradients_with(beta, &self.pose_factors(pose, non_rigid))
    }

    /// The pose's factors of Eq. 3.11: the part rotations `R_p` `[P]` and per
    /// triangle `Q_t = I + W_t f_p(θ)` `[T]` (None where the triangle has no pose
    /// regression or `non_rigid` is false). Computed once, they serve many β.
    pub fn pose_factors(&self, pose: &Pose, non_rigid: bool) -> PoseFactors {
        let part_rotations = part_rotations(&self.body.skeleton, &pose.rotations());
        let table: Vec<[f32; FEATURES_PER_JOINT]> = if non_rigid {
            self.pose.pair_features(&pose.axis_angle).iter().map(|f| f.map(|x| x as f32)).collect()
        } else {
            Vec::new()
        };
        let mut f: Vec<f32> = Vec::with_capacity(64);
        let deformations = (0..self.parts.len())
            .map(|t| (non_rigid && !self.pose.drivers[t].is_empty()).then(|| self.pose_deformation(t, &table, &mut f)))
            .collect();
        PoseFactors { part_rotations, deformations }
    }

    /// [`Self::gradients`] for β from a pose's [`PoseFactors`]: `A_t = R_p[t] S_t(β) Q_t`.
    pub fn gradients_with(&self, beta: &[f64], factors: &PoseFactors) -> Vec<Matrix3<f64>> {
        let t_count = self.parts.len();
        let mut flat = vec![0.0f32; 9 * t_count];
        for (u, &b) in self.shape.components.iter().zip(beta) {
            if b != 0.0 {
                axpy(&mut flat, b as f32, u);
            }
        }
        (0..t_count)
            .map(|t| {
                let s = identity_plus(&flat[9 * t..9 * t + 9]);
                let rs = factors.part_rotations[self.parts[t] as usize] * s;
                match &factors.deformations[t] {
                    Some(q) => rs * q,
                    None => rs,
                }
            })
            .collect()
    }

    /// Pose-dependent deformation `Q_t = I + W_t f(θ)` (linear in the joint rotation features) of triangle `t`
    /// from the table of per-(part, joint) rotation features `[P·J][6]`; `f` is
    /// scratch space.
    #[inline]
    fn pose_deformation(&self, t: usize, table: &[[f32; FEATURES_PER_JOINT]], f: &mut Vec<f32>) -> Matrix3<f64> {
        let joints = self.body.skeleton.len();
        let p = self.parts[t] as usize;
        f.clear();
        for &d in &self.pose.drivers[t] {
            f.extend_from_slice(&table[p * joints + d as usize]);
        }
        let n = f.len();
        let mut q = [0.0f32; 9];
        for (d, row) in self.pose.weights[t].chunks_exact(n).enumerate() {
            q[d] = row.iter().zip(f.iter()).map(|(&a, &b)| a * b).sum::<f32>();
        }
        identity_plus(&q)
    }

    /// Posed vertices `[V]` (m, anchored, not placed) of shape β — the same as
    /// `rebuild(gradients(β, pose, true))`, computed faster: the rigid triangles'
    /// shape blend in vertex space per part (`PartBlend`), the rest triangle by
    /// triangle (`A_t = R_p S_t Q_t`, Eq. 3.11), all scattered into one right-hand
    /// side and solved once (Eq. 3.10).
    pub fn posed_vertices(&self, beta: &[f64], pose: &Pose) -> Vec<Vector3<f64>> {
        let r = part_rotations(&self.body.skeleton, &pose.rotations());
        let mut rhs = vec![Vector3::zeros(); self.body.vertex_count()];
        let mut acc = Vec::new();
        for (blend, r_p) in self.part_blends.iter().zip(&r) {
            acc.clear();
            acc.extend_from_slice(&blend.base);
            for (u, &b) in blend.components.iter().zip(beta) {
                axpy(&mut acc, b as f32, u);
            }
            for (&v, d) in blend.vertices.iter().zip(acc.chunks_exact(3)) {
                rhs[v as usize] += r_p * Vector3::new(d[0] as f64, d[1] as f64, d[2] as f64);
            }
        }
        let table: Vec<[f32; FEATURES_PER_JOINT]> =
            self.pose.pair_features(&pose.axis_angle).iter().map(|f| f.map(|x| x as f32)).collect();
        let edges = self.rebuilder.edges();
        let k = self.shape.len();
        let beta32: Vec<f32> = (0..k).map(|i| beta.get(i).copied().unwrap_or(0.0) as f32).collect();
        let joints = self.body.skeleton.len();
        let mut f: Vec<f32> = Vec::with_capacity(64);
        for (i, &t) in self.non_rigid.iter().enumerate() {
            let t = t as usize;
            let p = self.parts[t] as usize;
            let (shape_rows, pose_rows) =
                self.non_rigid_blocks[self.non_rigid_start[i]..self.non_rigid_start[i + 1]].split_at(9 * k);
            // vec(S_t − I) = Σ_k β_k u_kt (the PCA shape space).
            let s = weighted_rows(&beta32, shape_rows);
            // vec(Q_t − I) = W_t f_p(θ), rows of Wᵀ weighted by the drivers' features.
            f.clear();
            for &d in &self.pose.drivers[t] {
                f.extend_from_slice(&table[p * joints + d as usize]);
            }
            let q = weighted_rows(&f, pose_rows);
            let a = r[p] * identity_plus(&s) * identity_plus(&q); // Eq. 3.11
            self.rebuilder.scatter_edges(t, &(a * edges[t]), &mut rhs);
        }
        self.rebuilder.solve_vertex_rhs(&rhs)
    }

    /// Vertices `[V]` (m, anchored) rebuilt from gradients (Eq. 3.10).
    pub fn rebuild(&self, a: &[Matrix3<f64>]) -> Vec<Vector3<f64>> {
        self.rebuilder.rebuild(a)
    }

    /// [`Self::rebuild`] of several gradient sets `[M][T]` in one solve.
    pub fn rebuild_many(&self, a: &[Vec<Matrix3<f64>>]) -> Vec<Vec<Vector3<f64>>> {
        self.rebuilder.rebuild_many(a)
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
        let mut posed =
            if non_rigid { self.posed_vertices(beta, pose) } else { self.rebuild(&self.gradients(beta, pose, false)) };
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
        let f = Self::read_file(compressed, &body)?;
        Self::new(body, f.parts, f.pose, f.shape, f.semantic, f.info)
    }

    /// The fields of a model file, read and checked against `body`, before anything is
    /// precomputed from them (the reader on its own; [`ScapeModel::from_bytes`] builds).
    pub fn read_file(compressed: &[u8], body: &BodyModel) -> Result<ScapeFile, ScapeError> {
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
        let mut pose = PoseSpace::identity(body, &parts);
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
        Ok(ScapeFile { info, parts, pose, shape, semantic })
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

/// The contents of a SCAPE model file ([`ScapeModel::read_file`]).
#[derive(Debug)]
pub struct ScapeFile {
    pub info: String,
    /// Body part of each triangle `[T]`.
    pub parts: Vec<u16>,
    pub pose: PoseSpace,
    pub shape: ShapeSpace,
    pub semantic: SemanticMap,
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
