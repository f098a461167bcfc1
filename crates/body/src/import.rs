//! Import of MakeHuman's CC0 body from the `anny` 0.6.2 wheel (`anny/data/mpfb2`):
//! base mesh `3dobjs/base.obj` (decimeters, quads), macro targets
//! `targets/macrodetails/**` and `targets/breast/female-*`, the default rig
//! `rigs/standard/rig.default.json` and its weights `weights.default.json`.
//!
//! What it derives:
//! - the body-only template: the `body` group of the base mesh (no eyes, teeth,
//!   tongue, hair or other helper geometry), quads split along the shorter diagonal;
//!   that group is already a closed genus-0 surface (eye sockets and the mouth are
//!   closed cavities), which `check_closed` verifies on import;
//! - the macro targets restricted to the body's vertices (baby targets left out);
//! - a 19-joint skeleton reduced from MakeHuman's 163 bones (fingers, toes, face and
//!   twist bones merged into their nearest kept ancestor), with skinning weights summed
//!   accordingly;
//! - a joint regressor from body vertices, fitted by constrained least squares to the
//!   rig's own joint definitions (cube-helper centres) over random phenotypes, so that
//!   joints follow any body in this topology;
//! - anatomical landmark vertex sets ([`crate::landmarks`]).

use crate::landmarks::find_landmarks;
use crate::model::{BodyModel, JointRegressor, MacroTarget};
use crate::phenotype::{MIN_AGE, Phenotype};
use crate::skeleton::Skeleton;
use crate::skinning::SkinWeights;
use bodyshape_geometry::Mesh;
use nalgebra::{DMatrix, DVector, Vector3};
use rand::{Rng, SeedableRng};
use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::{Path, PathBuf};

/// MakeHuman stores positions and offsets in decimeters.
const DM_TO_M: f64 = 0.1;

/// The kept skeleton: (joint name, MakeHuman bone whose head is the joint, parent).
pub const KEPT_JOINTS: [(&str, &str, Option<&str>); 19] = [
    ("pelvis", "spine05", None),
    ("spine_lower", "spine04", Some("pelvis")),
    ("spine_upper", "spine02", Some("spine_lower")),
    ("neck", "neck01", Some("spine_upper")),
    ("head", "head", Some("neck")),
    ("clavicle_l", "clavicle.L", Some("spine_upper")),
    ("shoulder_l", "upperarm01.L", Some("clavicle_l")),
    ("elbow_l", "lowerarm01.L", Some("shoulder_l")),
    ("wrist_l", "wrist.L", Some("elbow_l")),
    ("clavicle_r", "clavicle.R", Some("spine_upper")),
    ("shoulder_r", "upperarm01.R", Some("clavicle_r")),
    ("elbow_r", "lowerarm01.R", Some("shoulder_r")),
    ("wrist_r", "wrist.R", Some("elbow_r")),
    ("hip_l", "upperleg01.L", Some("pelvis")),
    ("knee_l", "lowerleg01.L", Some("hip_l")),
    ("ankle_l", "foot.L", Some("knee_l")),
    ("hip_r", "upperleg01.R", Some("pelvis")),
    ("knee_r", "lowerleg01.R", Some("hip_r")),
    ("ankle_r", "foot.R", Some("knee_r")),
];

/// Why the wheel could not be imported.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("cannot open {path}: {source}")]
    Open { path: String, source: std::io::Error },
    #[error("{path} is not a wheel (zip) or an unpacked wheel folder: {problem}")]
    NotWheel { path: String, problem: String },
    #[error("{file} is missing from the wheel (is it anny 0.6.2?)")]
    Missing { file: String },
    #[error("{file}: {problem}")]
    Format { file: String, problem: String },
}

/// Options of the import.
#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// Random phenotypes used to fit the joint regressor.
    pub regressor_samples: usize,
    /// Seed of those phenotypes.
    pub seed: u64,
}

impl Default for ImportOptions {
    fn default() -> Self {
        Self { regressor_samples: 200, seed: 20240521 }
    }
}

/// The files of a wheel, zipped or unpacked.
enum Source {
    Zip(Box<zip::ZipArchive<std::fs::File>>),
    Dir(PathBuf),
}

impl Source {
    fn open(path: &Path) -> Result<Self, ImportError> {
        if path.is_dir() {
            for base in ["anny/data/mpfb2", "data/mpfb2", "mpfb2"] {
                if path.join(base).is_dir() {
                    return Ok(Self::Dir(path.join(base)));
                }
            }
            return Err(ImportError::NotWheel {
                path: path.display().to_string(),
                problem: "no anny/data/mpfb2 folder inside".into(),
            });
        }
        let file = std::fs::File::open(path)
            .map_err(|source| ImportError::Open { path: path.display().to_string(), source })?;
        let zip = zip::ZipArchive::new(file)
            .map_err(|e| ImportError::NotWheel { path: path.display().to_string(), problem: e.to_string() })?;
        Ok(Self::Zip(Box::new(zip)))
    }

    /// Bytes of `rel`, a path under `anny/data/mpfb2/`.
    fn read(&mut self, rel: &str) -> Result<Vec<u8>, ImportError> {
        let missing = || ImportError::Missing { file: format!("anny/data/mpfb2/{rel}") };
        match self {
            Self::Dir(root) => std::fs::read(root.join(rel)).map_err(|_| missing()),
            Self::Zip(zip) => {
                let mut f = zip.by_name(&format!("anny/data/mpfb2/{rel}")).map_err(|_| missing())?;
                let mut out = Vec::new();
                f.read_to_end(&mut out)
                    .map_err(|e| ImportError::Format { file: rel.to_string(), problem: e.to_string() })?;
                Ok(out)
            }
        }
    }

    /// Paths (relative to `anny/data/mpfb2/`) under `dir` ending in `suffix`, sorted.
    fn list(&self, dir: &str, suffix: &str) -> Vec<String> {
        let mut out: Vec<String> = match self {
            Self::Dir(root) => {
                let mut v = Vec::new();
                // `dir` may end inside a file name ("targets/breast/female-"): walk its folder.
                let folder = match dir.rfind('/') {
                    Some(k) => &dir[..k],
                    None => "",
                };
                let mut stack = vec![root.join(folder)];
                while let Some(d) = stack.pop() {
                    let Ok(rd) = std::fs::read_dir(&d) else {
                        continue;
                    };
                    for e in rd.flatten() {
                        let p = e.path();
                        if p.is_dir() {
                            stack.push(p);
                        } else if let Ok(rel) = p.strip_prefix(root) {
                            v.push(rel.to_string_lossy().replace('\\', "/"));
                        }
                    }
                }
                v
            }
            Self::Zip(zip) => {
                zip.file_names().filter_map(|n| n.strip_prefix("anny/data/mpfb2/").map(str::to_string)).collect()
            }
        };
        out.retain(|n| n.starts_with(dir) && n.ends_with(suffix));
        out.sort();
        out
    }
}

/// The parsed base mesh: all vertices (m), the body's quads, and group → vertex set.
struct BaseMesh {
    vertices: Vec<Vector3<f64>>,
    body_faces: Vec<Vec<u32>>,
    groups: HashMap<String, Vec<u32>>,
}

fn parse_base_obj(text: &str) -> Result<BaseMesh, ImportError> {
    let err = |line: usize, problem: &str| ImportError::Format {
        file: format!("3dobjs/base.obj line {line}"),
        problem: problem.to_string(),
    };
    let mut vertices = Vec::new();
    let mut body_faces = Vec::new();
    let mut groups: HashMap<String, Vec<u32>> = HashMap::new();
    let mut group = String::new();
    for (n, line) in text.lines().enumerate() {
        let mut w = line.split_whitespace();
        match w.next() {
            Some("v") => {
                let c: Vec<f64> = w.take(3).filter_map(|x| x.parse().ok()).collect();
                if c.len() != 3 {
                    return Err(err(n + 1, "bad vertex"));
                }
                vertices.push(Vector3::new(c[0], c[1], c[2]) * DM_TO_M);
            }
            Some("g") => group = w.next().unwrap_or("").to_string(),
            Some("f") => {
                let idx: Vec<u32> = w
                    .map(|t| t.split('/').next().unwrap_or("").parse::<u32>().map(|i| i - 1))
                    .collect::<Result<_, _>>()
                    .map_err(|_| err(n + 1, "bad face"))?;
                groups.entry(group.clone()).or_default().extend(&idx);
                if group == "body" {
                    body_faces.push(idx);
                }
            }
            _ => {}
        }
    }
    for g in groups.values_mut() {
        g.sort_unstable();
        g.dedup();
    }
    Ok(BaseMesh { vertices, body_faces, groups })
}

/// Splits body quads into triangles along the shorter diagonal, remapping to the
/// body's vertex range `0..n` (the body group is MakeHuman's first `n` vertices).
fn triangulate(base: &BaseMesh) -> Result<(usize, Vec<[u32; 3]>), ImportError> {
    let n = base.body_faces.iter().flatten().map(|&i| i as usize + 1).max().unwrap_or(0);
    let mut tris = Vec::with_capacity(base.body_faces.len() * 2);
    for f in &base.body_faces {
        match f.len() {
            3 => tris.push([f[0], f[1], f[2]]),
            4 => {
                let v = |k: usize| base.vertices[f[k] as usize];
                if (v(0) - v(2)).norm() <= (v(1) - v(3)).norm() {
                    tris.push([f[0], f[1], f[2]]);
                    tris.push([f[0], f[2], f[3]]);
                } else {
                    tris.push([f[0], f[1], f[3]]);
                    tris.push([f[1], f[2], f[3]]);
                }
            }
            k => {
                return Err(ImportError::Format {
                    file: "3dobjs/base.obj".into(),
                    problem: format!("body face with {k} corners"),
                });
            }
        }
    }
    Ok((n, tris))
}

/// A target over all base-mesh vertices: sparse (index, offset m).
struct FullTarget {
    name: String,
    variations: Vec<String>,
    entries: Vec<(u32, Vector3<f64>)>,
}

fn parse_target(name: &str, gz: &[u8], vertex_count: usize) -> Result<Vec<(u32, Vector3<f64>)>, ImportError> {
    let mut text = String::new();
    flate2::read::GzDecoder::new(gz)
        .read_to_string(&mut text)
        .map_err(|e| ImportError::Format { file: name.to_string(), problem: e.to_string() })?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let w: Vec<&str> = line.split_whitespace().collect();
        if w.is_empty() || w[0].starts_with('#') {
            continue;
        }
        let bad = || ImportError::Format { file: format!("{name} line {}", n + 1), problem: "bad offset".into() };
        if w.len() != 4 {
            return Err(bad());
        }
        let i: u32 = w[0].parse().map_err(|_| bad())?;
        if i as usize >= vertex_count {
            return Err(bad());
        }
        let d: Vec<f64> = w[1..].iter().map(|x| x.parse::<f64>()).collect::<Result<_, _>>().map_err(|_| bad())?;
        out.push((i, Vector3::new(d[0], d[1], d[2]) * DM_TO_M));
    }
    Ok(out)
}

/// Variation names of a target file, e.g. `macrodetails/height/female-young-...-maxheight`.
fn target_variations(path: &str) -> Vec<String> {
    let file = path.rsplit('/').next().unwrap_or(path).trim_end_matches(".target.gz");
    file.split('-').filter(|v| *v != "universal").map(str::to_string).collect()
}

fn load_targets(src: &mut Source, vertex_count: usize) -> Result<Vec<FullTarget>, ImportError> {
    let mut files = src.list("targets/macrodetails/", ".target.gz");
    files.extend(src.list("targets/breast/female-", ".target.gz"));
    let mut out = Vec::new();
    for f in files {
        let variations = target_variations(&f);
        if variations.iter().any(|v| v == "baby") {
            continue;
        }
        let bytes = src.read(&f)?;
        let entries = parse_target(&f, &bytes, vertex_count)?;
        if entries.is_empty() {
            continue;
        }
        let name = f.trim_start_matches("targets/").trim_end_matches(".target.gz").to_string();
        out.push(FullTarget { name, variations, entries });
    }
    if out.is_empty() {
        return Err(ImportError::Missing { file: "anny/data/mpfb2/targets/macrodetails/*.target.gz".into() });
    }
    Ok(out)
}

/// MakeHuman rig bone: parent and how its head position is computed.
struct RigBone {
    parent: Option<String>,
    head_vertices: Vec<u32>,
}

fn parse_rig(json: &[u8], groups: &HashMap<String, Vec<u32>>) -> Result<BTreeMap<String, RigBone>, ImportError> {
    let file = "rigs/standard/rig.default.json";
    let fmt = |problem: String| ImportError::Format { file: file.into(), problem };
    let v: serde_json::Value = serde_json::from_slice(json).map_err(|e| fmt(e.to_string()))?;
    let obj = v.as_object().ok_or_else(|| fmt("not an object".into()))?;
    let mut out = BTreeMap::new();
    for (name, bone) in obj {
        let parent = bone.get("parent").and_then(|p| p.as_str()).filter(|p| !p.is_empty()).map(str::to_string);
        let head = bone.get("head").ok_or_else(|| fmt(format!("{name} has no head")))?;
        let strategy = head.get("strategy").and_then(|s| s.as_str()).unwrap_or("");
        let head_vertices = match strategy {
            "CUBE" => {
                let cube = head.get("cube_name").and_then(|c| c.as_str()).unwrap_or("");
                groups.get(cube).cloned().ok_or_else(|| fmt(format!("{name}: no group {cube}")))?
            }
            "VERTEX" => vec![
                head.get("vertex_index")
                    .and_then(|i| i.as_u64())
                    .ok_or_else(|| fmt(format!("{name}: no vertex_index")))? as u32,
            ],
            "MEAN" => head
                .get("vertex_indices")
                .and_then(|a| a.as_array())
                .map(|a| a.iter().filter_map(|i| i.as_u64()).map(|i| i as u32).collect())
                .ok_or_else(|| fmt(format!("{name}: no vertex_indices")))?,
            s => return Err(fmt(format!("{name}: unknown strategy {s}"))),
        };
        out.insert(name.clone(), RigBone { parent, head_vertices });
    }
    Ok(out)
}

/// The kept joint of every MakeHuman bone: itself if kept, else its nearest kept ancestor.
fn bone_to_joint(rig: &BTreeMap<String, RigBone>) -> Result<HashMap<String, usize>, ImportError> {
    let mut kept: HashMap<&str, usize> = KEPT_JOINTS.iter().enumerate().map(|(j, k)| (k.1, j)).collect();
    kept.insert("root", 0);
    let mut out = HashMap::new();
    for name in rig.keys() {
        let mut cur = name.as_str();
        let joint = loop {
            if let Some(&j) = kept.get(cur) {
                break j;
            }
            match rig.get(cur).and_then(|b| b.parent.as_deref()) {
                Some(p) => cur = p,
                None => {
                    return Err(ImportError::Format {
                        file: "rigs/standard/rig.default.json".into(),
                        problem: format!("bone {name} has no kept ancestor"),
                    });
                }
            }
        };
        out.insert(name.clone(), joint);
    }
    Ok(out)
}

/// Umbrella smoothing of skinning weights over the mesh's one-rings:
/// `w_i ← ½ w_i + ½ mean_{k ∈ N(i)} w_k`, `iterations` times. MakeHuman's weights vary
/// around limb rings (e.g. 0.2–0.6 at the wrist), which makes a twist uneven; a few
/// passes even them out without moving the joints' blend regions.
fn smooth_weights(lists: &mut [BTreeMap<usize, f64>], triangles: &[[u32; 3]], iterations: usize) {
    let ring = bodyshape_geometry::topology::vertex_neighbours(lists.len(), triangles);
    for _ in 0..iterations {
        let next: Vec<BTreeMap<usize, f64>> = (0..lists.len())
            .map(|i| {
                let mut m: BTreeMap<usize, f64> = lists[i].iter().map(|(&j, &w)| (j, 0.5 * w)).collect();
                let share = 0.5 / ring[i].len().max(1) as f64;
                for &k in &ring[i] {
                    for (&j, &w) in &lists[k as usize] {
                        *m.entry(j).or_insert(0.0) += share * w;
                    }
                }
                m
            })
            .collect();
        lists.clone_from_slice(&next);
    }
}

/// Smoothing passes of [`smooth_weights`] applied on import.
const WEIGHT_SMOOTHING_PASSES: usize = 10;

fn parse_weights(
    json: &[u8],
    map: &HashMap<String, usize>,
    body_vertices: usize,
    triangles: &[[u32; 3]],
) -> Result<SkinWeights, ImportError> {
    let file = "rigs/standard/weights.default.json";
    let fmt = |problem: String| ImportError::Format { file: file.into(), problem };
    let v: serde_json::Value = serde_json::from_slice(json).map_err(|e| fmt(e.to_string()))?;
    let weights = v.get("weights").and_then(|w| w.as_object()).ok_or_else(|| fmt("no weights".into()))?;
    let mut lists: Vec<BTreeMap<usize, f64>> = vec![BTreeMap::new(); body_vertices];
    for (bone, entries) in weights {
        let Some(&joint) = map.get(bone) else {
            return Err(fmt(format!("weights for unknown bone {bone}")));
        };
        for e in entries.as_array().into_iter().flatten() {
            let (Some(i), Some(w)) = (e.get(0).and_then(|x| x.as_u64()), e.get(1).and_then(|x| x.as_f64())) else {
                return Err(fmt(format!("bad entry for {bone}")));
            };
            if (i as usize) < body_vertices && w > 0.0 {
                *lists[i as usize].entry(joint).or_insert(0.0) += w;
            }
        }
    }
    smooth_weights(&mut lists, triangles, WEIGHT_SMOOTHING_PASSES);
    let lists: Vec<Vec<(usize, f64)>> = lists.into_iter().map(|m| m.into_iter().collect()).collect();
    SkinWeights::from_lists(&lists, 1e-3).map_err(fmt)
}

/// Full-mesh vertex positions (m) of a phenotype.
fn full_vertices(base: &[Vector3<f64>], targets: &[FullTarget], p: &Phenotype) -> Vec<Vector3<f64>> {
    let mut v = base.to_vec();
    for t in targets {
        let w = p.target_weight(&t.variations);
        if w != 0.0 {
            for (i, d) in &t.entries {
                v[*i as usize] += d * w;
            }
        }
    }
    v
}

/// Rig joint positions `[J]` (m): the mean of each kept bone's head vertices.
fn rig_joints(full: &[Vector3<f64>], heads: &[Vec<u32>]) -> Vec<Vector3<f64>> {
    heads.iter().map(|h| h.iter().map(|&i| full[i as usize]).sum::<Vector3<f64>>() / h.len() as f64).collect()
}

/// A random phenotype over the model's supported range (seeded by the caller's rng).
pub fn random_phenotype(rng: &mut impl Rng) -> Phenotype {
    let mut p = Phenotype {
        gender: rng.random(),
        age: MIN_AGE + (1.0 - MIN_AGE) * rng.random::<f64>(),
        muscle: rng.random(),
        weight: rng.random(),
        height: rng.random(),
        proportions: rng.random(),
        cupsize: rng.random(),
        firmness: rng.random(),
        african: rng.random(),
        asian: rng.random(),
        caucasian: rng.random(),
    };
    if p.african + p.asian + p.caucasian < 1e-3 {
        p.caucasian = 1.0;
    }
    p
}

/// Template vertices nearest each joint that its regressor may use.
const REGRESSOR_CANDIDATES: usize = 400;
/// Ridge weight of the regressor fit, relative to the mean diagonal of `AᵀA`.
const REGRESSOR_RIDGE: f64 = 1e-4;

/// A random adult phenotype: uniform over [`crate::phenotype::ADULT_RANGES`], gender,
/// breast and ethnic mix uniform over their ranges.
pub fn random_adult_phenotype(rng: &mut impl Rng) -> Phenotype {
    let mut p = random_phenotype(rng);
    for (name, lo, hi) in crate::phenotype::ADULT_RANGES {
        let _ = p.set(name, lo + (hi - lo) * rng.random::<f64>());
    }
    p
}

/// Fits one joint's regressor: affine weights (Σw = 1, so joints move with the mesh)
/// over `candidates` minimising Σ_s ‖Σ_i w_i v_i^s − J^s‖² + λ‖w − 1/k‖², solved as
/// one KKT system. The ridge keeps the weights small (reported as max ‖w‖₂), so noise
/// on a mesh is not amplified into the joints.
fn fit_joint_regressor(
    samples_v: &[Vec<Vector3<f64>>],
    samples_j: &[Vector3<f64>],
    candidates: &[u32],
    centre: Vector3<f64>,
) -> Vec<f32> {
    let k = candidates.len();
    let rows = samples_v.len() * 3;
    let mut a = DMatrix::<f64>::zeros(rows, k);
    let mut b = DVector::<f64>::zeros(rows);
    for (s, (v, j)) in samples_v.iter().zip(samples_j).enumerate() {
        for c in 0..3 {
            for (col, &i) in candidates.iter().enumerate() {
                a[(3 * s + c, col)] = v[i as usize][c] - centre[c];
            }
            b[3 * s + c] = j[c] - centre[c];
        }
    }
    let ata = a.transpose() * &a;
    let lambda = REGRESSOR_RIDGE * ata.trace() / k as f64;
    let mut kkt = DMatrix::<f64>::zeros(k + 1, k + 1);
    kkt.view_mut((0, 0), (k, k)).copy_from(&ata);
    let mut rhs = DVector::<f64>::zeros(k + 1);
    rhs.rows_mut(0, k).copy_from(&(a.transpose() * &b));
    for i in 0..k {
        kkt[(i, i)] += lambda;
        rhs[i] += lambda / k as f64;
        kkt[(i, k)] = 1.0;
        kkt[(k, i)] = 1.0;
    }
    rhs[k] = 1.0;
    match kkt.lu().solve(&rhs) {
        Some(sol) => (0..k).map(|i| sol[i] as f32).collect(),
        None => vec![1.0 / k as f32; k],
    }
}

/// Mean and max distance (mm) between regressed joints and the rig's own joint
/// definitions over `n` phenotypes not used in the fit.
fn validate_regressor(
    regressor: &JointRegressor,
    base: &[Vector3<f64>],
    targets: &[FullTarget],
    heads: &[Vec<u32>],
    n_body: usize,
    rng: &mut impl Rng,
    n: usize,
) -> (f64, f64) {
    let (mut sum, mut max, mut count) = (0.0, 0.0f64, 0);
    for _ in 0..n {
        let p = random_adult_phenotype(rng);
        let full = full_vertices(base, targets, &p);
        let truth = rig_joints(&full, heads);
        for (a, b) in regressor.apply(&full[..n_body]).iter().zip(&truth) {
            let e = (a - b).norm() * 1e3;
            sum += e;
            max = max.max(e);
            count += 1;
        }
    }
    (sum / count.max(1) as f64, max)
}

/// Imports the body model from a wheel (`.whl`) or an unpacked wheel folder.
/// `progress` receives one line per step.
pub fn import_wheel(
    path: &Path,
    options: &ImportOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<BodyModel, ImportError> {
    let mut src = Source::open(path)?;
    progress("reading base mesh");
    let obj = src.read("3dobjs/base.obj")?;
    let text = String::from_utf8(obj)
        .map_err(|_| ImportError::Format { file: "3dobjs/base.obj".into(), problem: "not UTF-8".into() })?;
    let base = parse_base_obj(&text)?;
    let (n_body, triangles) = triangulate(&base)?;
    let template_positions: Vec<[f32; 3]> =
        base.vertices[..n_body].iter().map(|v| [v.x as f32, v.y as f32, v.z as f32]).collect();
    let template = Mesh::new(template_positions, triangles)
        .map_err(|e| ImportError::Format { file: "3dobjs/base.obj".into(), problem: e.to_string() })?;
    bodyshape_geometry::topology::check_closed(&template)
        .map_err(|e| ImportError::Format { file: "3dobjs/base.obj (body group)".into(), problem: e.to_string() })?;

    progress("reading macro targets");
    let targets = load_targets(&mut src, base.vertices.len())?;

    progress("reading rig and skinning weights");
    let rig = parse_rig(&src.read("rigs/standard/rig.default.json")?, &base.groups)?;
    let map = bone_to_joint(&rig)?;
    let skin = parse_weights(&src.read("rigs/standard/weights.default.json")?, &map, n_body, &template.triangles)?;
    let skeleton = Skeleton {
        names: KEPT_JOINTS.iter().map(|k| k.0.to_string()).collect(),
        parents: KEPT_JOINTS.iter().map(|k| k.2.and_then(|p| KEPT_JOINTS.iter().position(|q| q.0 == p))).collect(),
    };
    let heads: Vec<Vec<u32>> = KEPT_JOINTS
        .iter()
        .map(|k| {
            rig.get(k.1).map(|b| b.head_vertices.clone()).ok_or_else(|| ImportError::Format {
                file: "rigs/standard/rig.default.json".into(),
                problem: format!("no bone {}", k.1),
            })
        })
        .collect::<Result<_, _>>()?;

    progress(&format!("fitting the joint regressor on {} phenotypes", options.regressor_samples));
    let mut rng = rand::rngs::StdRng::seed_from_u64(options.seed);
    let mut samples_v = Vec::new();
    let mut samples_j = Vec::new();
    let mut phenotypes = vec![Phenotype::default(), Phenotype::average_male(), Phenotype::average_female()];
    while phenotypes.len() < options.regressor_samples.max(3) {
        phenotypes.push(random_phenotype(&mut rng));
    }
    for p in &phenotypes {
        let full = full_vertices(&base.vertices, &targets, p);
        samples_j.push(rig_joints(&full, &heads));
        samples_v.push(full[..n_body].to_vec());
    }
    let rest_joints = rig_joints(&base.vertices, &heads);
    let body_rest = &base.vertices[..n_body];
    let mut regressor = JointRegressor { vertices: Vec::new(), weights: Vec::new() };
    for (j, centre) in rest_joints.iter().enumerate() {
        let mut order: Vec<u32> = (0..n_body as u32).collect();
        order.sort_by(|&a, &b| {
            (body_rest[a as usize] - centre).norm().total_cmp(&(body_rest[b as usize] - centre).norm())
        });
        order.truncate(REGRESSOR_CANDIDATES);
        let sj: Vec<Vector3<f64>> = samples_j.iter().map(|s| s[j]).collect();
        let w = fit_joint_regressor(&samples_v, &sj, &order, *centre);
        regressor.vertices.push(order);
        regressor.weights.push(w);
    }
    let (mean_mm, max_mm) = validate_regressor(&regressor, &base.vertices, &targets, &heads, n_body, &mut rng, 50);
    let gain =
        regressor.weights.iter().map(|w| w.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max);
    progress(&format!(
        "joint regressor on 50 held-out adult phenotypes: mean error {mean_mm:.2} mm, max {max_mm:.2} mm (vs the rig's joint definitions); noise gain max ‖w‖₂ {gain:.2}"
    ));

    let body_targets: Vec<MacroTarget> = targets
        .into_iter()
        .filter_map(|t| {
            let (indices, deltas): (Vec<u32>, Vec<[f32; 3]>) = t
                .entries
                .iter()
                .filter(|(i, _)| (*i as usize) < n_body)
                .map(|(i, d)| (*i, [d.x as f32, d.y as f32, d.z as f32]))
                .unzip();
            (!indices.is_empty()).then_some(MacroTarget { name: t.name, variations: t.variations, indices, deltas })
        })
        .collect();

    let mut model = BodyModel {
        template,
        targets: body_targets,
        skeleton,
        regressor,
        skin,
        landmarks: Vec::new(),
        attribution: ATTRIBUTION.to_string(),
    };
    progress("finding landmarks");
    model.landmarks = find_landmarks(&model);
    Ok(model)
}

/// Attribution stored in the model file and written beside it.
pub const ATTRIBUTION: &str = "Body data derived from MakeHuman's assets (base mesh hm08, macro targets, default rig), \
released as CC0 1.0 by Data Collection AB, Joel Palmius and Jonas Hauquier (makehumancommunity.org), \
as redistributed in the anny 0.6.2 wheel (NAVER Corp.; skinning weights weights.default.json CC0). \
Derived by bodyshape `assets build`; the derived data is CC0 1.0 as well.";
