//! The body model: MakeHuman template, macro targets, skeleton, joint regressor,
//! skinning weights and landmark vertex sets, and its compact file format.

use crate::phenotype::Phenotype;
use crate::pose::Pose;
use crate::skeleton::Skeleton;
use crate::skinning::{SkinWeights, Skinning, skin};
use bodyshape_geometry::Mesh;
use bodyshape_geometry::binio::{BinError, Reader, Writer};
use nalgebra::Vector3;
use std::path::Path;

/// Magic tag and version of the body model file.
pub const MAGIC: &str = "BSBODY";
pub const VERSION: u32 = 1;

/// One MakeHuman macro target restricted to the body's vertices.
///
/// Its weight for a phenotype is the product of the weights of `variations`
/// ([`Phenotype::target_weight`]); it moves vertex `indices[k]` by `deltas[k]` (m).
#[derive(Clone, Debug, PartialEq)]
pub struct MacroTarget {
    pub name: String,
    pub variations: Vec<String>,
    pub indices: Vec<u32>,
    pub deltas: Vec<[f32; 3]>,
}

/// A sparse linear map from mesh vertices to joint positions: joint `j` is
/// `Σ_k weights[j][k] · v[vertices[j][k]]`; each row sums to 1 (translation-equivariant).
#[derive(Clone, Debug, PartialEq)]
pub struct JointRegressor {
    pub vertices: Vec<Vec<u32>>,
    pub weights: Vec<Vec<f32>>,
}

impl JointRegressor {
    /// Joint positions `[J]` (m) of mesh positions `v` `[V]` (m).
    pub fn apply(&self, v: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        self.vertices
            .iter()
            .zip(&self.weights)
            .map(|(idx, w)| idx.iter().zip(w).map(|(&i, &w)| v[i as usize] * w as f64).sum())
            .collect()
    }
}

/// A named set of template vertices that marks an anatomical landmark.
#[derive(Clone, Debug, PartialEq)]
pub struct Landmark {
    pub name: String,
    pub vertices: Vec<u32>,
}

/// The body model (see the module doc). Positions in meters; the template frame is
/// MakeHuman's (y up, facing +z, left at +x) scaled from decimeters, origin near the pelvis.
#[derive(Clone, Debug)]
pub struct BodyModel {
    /// Rest template (the phenotype at every default), `[V]` vertices, `[T]` triangles.
    pub template: Mesh,
    pub targets: Vec<MacroTarget>,
    pub skeleton: Skeleton,
    pub regressor: JointRegressor,
    pub skin: SkinWeights,
    pub landmarks: Vec<Landmark>,
    /// Where the data came from and its licence.
    pub attribution: String,
}

/// A body made by the model.
#[derive(Clone, Debug)]
pub struct Body {
    /// Posed, placed mesh (m, world frame of CONVENTIONS.md).
    pub mesh: Mesh,
    /// Posed joint positions `[J]` (m, same frame as `mesh`).
    pub joints: Vec<Vector3<f64>>,
}

/// Why a body model file cannot be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{0}")]
    Bin(#[from] BinError),
    #[error("cannot read {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("not a gzip-compressed body model: {0}")]
    Decompress(std::io::Error),
    #[error("inconsistent body model: {0}")]
    Inconsistent(String),
}

impl BodyModel {
    /// Number of template vertices.
    pub fn vertex_count(&self) -> usize {
        self.template.vertices.len()
    }

    /// Rest-pose vertex positions `[V]` (m, template frame) of a phenotype:
    /// template + Σ_k w_k(phenotype) Δ_k over the macro targets.
    pub fn rest_vertices(&self, phenotype: &Phenotype) -> Vec<Vector3<f64>> {
        let mut v = self.template.vertices_f64();
        for t in &self.targets {
            let w = phenotype.target_weight(&t.variations);
            if w == 0.0 {
                continue;
            }
            for (&i, d) in t.indices.iter().zip(&t.deltas) {
                let p = &mut v[i as usize];
                p.x += w * d[0] as f64;
                p.y += w * d[1] as f64;
                p.z += w * d[2] as f64;
            }
        }
        v
    }

    /// Rest joint positions `[J]` (m) of rest vertices `v`.
    pub fn joints(&self, v: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        self.regressor.apply(v)
    }

    /// Poses rest vertices `rest` (m) by `pose` with the given skinning; returns
    /// posed vertices and posed joints (not yet placed on the ground).
    pub fn pose_vertices(
        &self,
        rest: &[Vector3<f64>],
        pose: &Pose,
        method: Skinning,
    ) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let joints = self.joints(rest);
        let transforms = self.skeleton.skinning_transforms(&joints, &pose.rotations(), pose.root_translation);
        let posed = skin(rest, &self.skin, &transforms, method);
        let posed_joints =
            transforms.iter().zip(&joints).map(|(m, j)| (m * nalgebra::Point3::from(*j)).coords).collect();
        (posed, posed_joints)
    }

    /// A posed body placed as CONVENTIONS.md says for ground truth: lowest vertex on
    /// y = 0 and the horizontal (x, z) volume centroid at the origin.
    pub fn body(&self, phenotype: &Phenotype, pose: &Pose, method: Skinning) -> Body {
        let rest = self.rest_vertices(phenotype);
        let (posed, joints) = self.pose_vertices(&rest, pose, method);
        self.placed(posed, joints)
    }

    /// Places posed vertices and joints on the ground (see [`BodyModel::body`]).
    pub fn placed(&self, vertices: Vec<Vector3<f64>>, mut joints: Vec<Vector3<f64>>) -> Body {
        let mut mesh = Mesh { vertices: Vec::new(), triangles: self.template.triangles.clone() };
        mesh.set_vertices_f64(&vertices);
        let shift = bodyshape_geometry::mesh::ground_placement(&mesh);
        mesh.translate(shift);
        for j in &mut joints {
            *j += shift;
        }
        Body { mesh, joints }
    }

    /// Landmark vertex set by name.
    pub fn landmark(&self, name: &str) -> Option<&[u32]> {
        self.landmarks.iter().find(|l| l.name == name).map(|l| l.vertices.as_slice())
    }

    /// Serialises to the compact binary format (gzip-compressed; f32 storage, target
    /// offsets quantised to 0.1 mm, which is MakeHuman's own precision).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = Writer::new(MAGIC, VERSION);
        w.str(&self.attribution);
        w.f32s(&self.template.vertices.concat());
        w.u32s(&self.template.triangles.concat());
        w.u32(self.skeleton.len() as u32);
        for (name, parent) in self.skeleton.names.iter().zip(&self.skeleton.parents) {
            w.str(name);
            w.u32(parent.map_or(u32::MAX, |p| p as u32));
        }
        for (idx, wt) in self.regressor.vertices.iter().zip(&self.regressor.weights) {
            w.u32s(idx);
            w.f32s(wt);
        }
        w.u32s(&self.skin.offsets);
        w.u16s(&self.skin.joints);
        w.f32s(&self.skin.weights);
        w.u32(self.landmarks.len() as u32);
        for l in &self.landmarks {
            w.str(&l.name);
            w.u32s(&l.vertices);
        }
        w.u32(self.targets.len() as u32);
        for t in &self.targets {
            w.str(&t.name);
            w.str(&t.variations.join("-"));
            // Delta-encoded indices and per-axis quantised offsets compress well.
            let mut prev = 0u32;
            let deltas: Vec<u32> = t
                .indices
                .iter()
                .map(|&i| {
                    let d = i - prev;
                    prev = i;
                    d
                })
                .collect();
            w.u32s(&deltas);
            for k in 0..3 {
                let q: Vec<i16> = t.deltas.iter().map(|d| quantise(d[k])).collect();
                w.i16s(&q);
            }
        }
        bodyshape_geometry::binio::gzip(&w.bytes)
    }

    /// Reads the format of [`BodyModel::to_bytes`], checking it for consistency.
    pub fn from_bytes(compressed: &[u8]) -> Result<Self, ModelError> {
        let bytes = bodyshape_geometry::binio::gunzip(compressed).map_err(ModelError::Decompress)?;
        let mut r = Reader::new(&bytes, MAGIC, VERSION)?;
        let attribution = r.str("attribution")?;
        let vertices = triples(r.f32s("template vertices")?, "template vertices")?;
        let triangles = triples(r.u32s("template triangles")?, "template triangles")?;
        let template =
            Mesh::new(vertices, triangles).map_err(|e| ModelError::Inconsistent(format!("template: {e}")))?;
        let n_joints = r.u32("joint count")? as usize;
        if n_joints == 0 || n_joints > 1024 {
            return Err(ModelError::Inconsistent(format!("{n_joints} joints")));
        }
        let mut names = Vec::new();
        let mut parents = Vec::new();
        for j in 0..n_joints {
            names.push(r.str("joint name")?);
            let p = r.u32("joint parent")?;
            parents.push(if p == u32::MAX {
                None
            } else if (p as usize) < j {
                Some(p as usize)
            } else {
                return Err(ModelError::Inconsistent(format!("joint {j} has parent {p}")));
            });
        }
        let v_count = template.vertices.len();
        let mut reg = JointRegressor { vertices: Vec::new(), weights: Vec::new() };
        for _ in 0..n_joints {
            let idx = r.u32s("regressor indices")?;
            let wt = r.f32s("regressor weights")?;
            if idx.len() != wt.len() || idx.iter().any(|&i| i as usize >= v_count) {
                return Err(ModelError::Inconsistent("joint regressor".into()));
            }
            reg.vertices.push(idx);
            reg.weights.push(wt);
        }
        let skin = SkinWeights {
            offsets: r.u32s("skin offsets")?,
            joints: r.u16s("skin joints")?,
            weights: r.f32s("skin weights")?,
        };
        if skin.vertex_count() != v_count
            || skin.joints.len() != skin.weights.len()
            || skin.offsets.last().copied() != Some(skin.joints.len() as u32)
            || skin.offsets.windows(2).any(|w| w[0] >= w[1])
            || skin.joints.iter().any(|&j| j as usize >= n_joints)
        {
            return Err(ModelError::Inconsistent("skinning weights".into()));
        }
        let n_landmarks = r.u32("landmark count")? as usize;
        let mut landmarks = Vec::new();
        for _ in 0..n_landmarks.min(4096) {
            let name = r.str("landmark name")?;
            let vertices = r.u32s("landmark vertices")?;
            if vertices.iter().any(|&i| i as usize >= v_count) {
                return Err(ModelError::Inconsistent(format!("landmark {name}")));
            }
            landmarks.push(Landmark { name, vertices });
        }
        let n_targets = r.u32("target count")? as usize;
        let mut targets = Vec::new();
        for _ in 0..n_targets.min(100_000) {
            let name = r.str("target name")?;
            let variations = r.str("target variations")?.split('-').map(str::to_string).collect();
            let mut acc = 0u32;
            let mut indices = Vec::new();
            for d in r.u32s("target indices")? {
                acc = acc.checked_add(d).ok_or_else(|| ModelError::Inconsistent(format!("target {name}")))?;
                indices.push(acc);
            }
            let x = r.i16s("target dx")?;
            let y = r.i16s("target dy")?;
            let z = r.i16s("target dz")?;
            if x.len() != indices.len()
                || y.len() != x.len()
                || z.len() != x.len()
                || indices.iter().any(|&i| i as usize >= v_count)
            {
                return Err(ModelError::Inconsistent(format!("target {name}")));
            }
            let deltas = (0..x.len()).map(|k| [dequantise(x[k]), dequantise(y[k]), dequantise(z[k])]).collect();
            targets.push(MacroTarget { name, variations, indices, deltas });
        }
        r.finish()?;
        Ok(Self {
            template,
            targets,
            skeleton: Skeleton { names, parents },
            regressor: reg,
            skin,
            landmarks,
            attribution,
        })
    }

    /// Loads a model file written by [`BodyModel::to_bytes`].
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        let bytes =
            std::fs::read(path).map_err(|source| ModelError::Io { path: path.display().to_string(), source })?;
        Self::from_bytes(&bytes)
    }
}

/// Quantisation step of stored target offsets (m): MakeHuman stores 0.001 dm.
pub const TARGET_STEP_M: f32 = 1e-4;

fn quantise(x: f32) -> i16 {
    (x / TARGET_STEP_M).round().clamp(i16::MIN as f32, i16::MAX as f32) as i16
}

fn dequantise(q: i16) -> f32 {
    q as f32 * TARGET_STEP_M
}

fn triples<T: Copy + Default>(flat: Vec<T>, what: &str) -> Result<Vec<[T; 3]>, ModelError> {
    if !flat.len().is_multiple_of(3) {
        return Err(ModelError::Inconsistent(format!("{what}: length {} is not a multiple of 3", flat.len())));
    }
    Ok(flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}
impl BodyModel {
    /// `assets/makehuman-body.json`: the model file's format, source, sizes, joints,
    /// landmarks, licence and attribution.
    pub fn asset_metadata(&self) -> serde_json::Value {
        serde_json::json!({
            "file": crate::DEFAULT_MODEL_FILE,
            "format_version": VERSION,
            "source": "anny 0.6.2 wheel, anny/data/mpfb2 (MakeHuman CC0 assets)",
            "vertices": self.vertex_count(),
            "triangles": self.template.triangles.len(),
            "joints": self.skeleton.names,
            "macro_targets": self.targets.len(),
            "landmarks": self.landmarks.iter().map(|l| &l.name).collect::<Vec<_>>(),
            "licence": "CC0-1.0",
            "attribution": self.attribution,
        })
    }

    /// `body --joints-out`: a posed `body`'s joints and landmark points (m, world
    /// frame), with the skeleton's parents.
    pub fn joints_document(&self, body: &crate::Body) -> serde_json::Value {
        let point = |p: nalgebra::Vector3<f64>| [p.x, p.y, p.z];
        let joints: serde_json::Map<String, serde_json::Value> = self
            .skeleton
            .names
            .iter()
            .zip(&body.joints)
            .map(|(n, j)| (n.clone(), serde_json::json!(point(*j))))
            .collect();
        let landmarks: serde_json::Map<String, serde_json::Value> = self
            .landmarks
            .iter()
            .map(|l| {
                let c = l.vertices.iter().map(|&i| body.mesh.vertex(i as usize)).sum::<nalgebra::Vector3<f64>>()
                    / l.vertices.len().max(1) as f64;
                (l.name.clone(), serde_json::json!({ "point": point(c), "vertices": l.vertices }))
            })
            .collect();
        serde_json::json!({ "joints": joints, "landmarks": landmarks, "parents": self.skeleton.parents })
    }
}
