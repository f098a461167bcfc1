//! Training data and the learning pipeline.
//!
//! Training "scans" in correspondence with the template are made in memory from the
//! MakeHuman body with fixed seeds: a **pose set** (the average adult, the template,
//! posed by DQS in random poses over the joints' realistic ranges, twist included)
//! and a **shape set** (adults in the rest pose, phenotypes uniform over the adult
//! box). Held-out sets use other seeds. Learning (`learn`) takes examples from any
//! source — these, or registered scans read from disk.

use crate::gradients::{GradientSolver, adjacent_triangles, median_edge_length};
use crate::model::{ScapeError, ScapeModel};
use crate::parts::{kabsch, part_rotations, triangle_parts};
use crate::pose_space::PoseSpace;
use crate::semantic::SemanticMap;
use crate::shape_space::{ShapeSpace, shape_vector};
use bodyshape_body::import::random_adult_phenotype;
use bodyshape_body::{BodyModel, Phenotype, Pose, Skinning};
use bodyshape_geometry::Mesh;
use bodyshape_measure::measurements::measure_any;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

/// Density used for the semantic map's mass input (kg/L), the measure crate's default.
pub const DENSITY_KG_PER_L: f64 = bodyshape_measure::DEFAULT_DENSITY_KG_PER_L;

/// Seeds of the built-in datasets: training and held-out sets never share one.
pub const POSE_TRAIN_SEED: u64 = 1;
pub const POSE_TEST_SEED: u64 = 1001;
pub const SHAPE_TRAIN_SEED: u64 = 2;
pub const SHAPE_TEST_SEED: u64 = 1002;

/// One example mesh in correspondence with the template.
#[derive(Clone, Debug)]
pub struct Example {
    /// Vertices `[V]` (m).
    pub vertices: Vec<Vector3<f64>>,
    /// The pose, when known (synthetic data); else estimated from the parts.
    pub pose: Option<Pose>,
}

/// A uniform draw in `[lo, hi]`.
fn uniform<R: Rng + ?Sized>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// A random pose over realistic joint ranges (rad, world-aligned rest axes). Each
/// joint moves with probability 0.7; elbows and knees flex about their anatomical
/// axes, and the forearm twists about its own axis.
pub fn random_pose(body: &BodyModel, joints: &[Vector3<f64>], rng: &mut impl Rng) -> Pose {
    let sk = &body.skeleton;
    let mut pose = Pose::rest(sk.len());
    let idx = |n: &str| sk.index(n);
    let set = |pose: &mut Pose, name: &str, ranges: [(f64, f64); 3], rng: &mut dyn rand::RngCore| {
        if let Some(j) = idx(name)
            && rng.random::<f64>() < 0.7
        {
            pose.axis_angle[j] = Vector3::new(
                uniform(rng, ranges[0].0, ranges[0].1),
                uniform(rng, ranges[1].0, ranges[1].1),
                uniform(rng, ranges[2].0, ranges[2].1),
            );
        }
    };
    set(&mut pose, "spine_lower", [(-0.3, 0.5), (-0.4, 0.4), (-0.3, 0.3)], rng);
    set(&mut pose, "spine_upper", [(-0.2, 0.4), (-0.4, 0.4), (-0.25, 0.25)], rng);
    set(&mut pose, "neck", [(-0.4, 0.5), (-0.7, 0.7), (-0.3, 0.3)], rng);
    set(&mut pose, "head", [(-0.3, 0.3), (-0.4, 0.4), (-0.2, 0.2)], rng);
    for (side, s) in [("l", 1.0), ("r", -1.0)] {
        set(&mut pose, &format!("clavicle_{side}"), [(-0.15, 0.15), (-0.2, 0.2), (-0.15, 0.25)], rng);
        let sz = if s > 0.0 { (-0.5, 1.6) } else { (-1.6, 0.5) };
        set(&mut pose, &format!("shoulder_{side}"), [(-1.2, 0.6), (-0.8, 0.8), sz], rng);
        set(&mut pose, &format!("wrist_{side}"), [(-0.6, 0.6), (-0.4, 0.4), (-0.5, 0.5)], rng);
        set(&mut pose, &format!("ankle_{side}"), [(-0.5, 0.4), (-0.2, 0.2), (-0.3, 0.3)], rng);
        let hz = if s > 0.0 { (-0.2, 0.7) } else { (-0.7, 0.2) };
        set(&mut pose, &format!("hip_{side}"), [(-1.6, 0.4), (-0.5, 0.5), hz], rng);
        // Elbow: flexion about the axis ⟂ to the forearm and forward, plus pronation twist.
        if let (Some(e), Some(w)) = (idx(&format!("elbow_{side}")), idx(&format!("wrist_{side}")))
            && rng.random::<f64>() < 0.8
        {
            let d = (joints[w] - joints[e]).normalize();
            let flex_axis = d.cross(&Vector3::z()).normalize();
            let q = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(flex_axis), uniform(rng, 0.0, 2.2))
                * UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(d), uniform(rng, -1.2, 1.2));
            pose.axis_angle[e] = q.scaled_axis();
        }
        if let Some(k) = idx(&format!("knee_{side}"))
            && rng.random::<f64>() < 0.8
        {
            pose.axis_angle[k] = Vector3::new(uniform(rng, 0.0, 2.0), uniform(rng, -0.15, 0.15), 0.0);
        }
    }
    pose
}

/// The pose set: the template body (default phenotype) in `n` random poses by DQS.
pub fn pose_examples(body: &BodyModel, n: usize, seed: u64) -> Vec<Example> {
    let rest = body.rest_vertices(&Phenotype::default());
    let joints = body.joints(&rest);
    (0..n)
        .into_par_iter()
        .map(|i| {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed.wrapping_mul(1_000_003).wrapping_add(i as u64));
            let pose = random_pose(body, &joints, &mut rng);
            let (v, _) = body.pose_vertices(&rest, &pose, Skinning::Dqs);
            Example { vertices: v, pose: Some(pose) }
        })
        .collect()
}

/// The template body in every named pose of the pose library (by DQS): the everyday
/// poses the tool meets, evaluated beside the random ones.
pub fn named_pose_examples(body: &BodyModel) -> Vec<Example> {
    let rest = body.rest_vertices(&Phenotype::default());
    let joints = body.joints(&rest);
    bodyshape_body::pose::POSE_NAMES
        .iter()
        .filter_map(|name| Pose::named(name, &body.skeleton, &joints).ok())
        .map(|pose| {
            let (v, _) = body.pose_vertices(&rest, &pose, Skinning::Dqs);
            Example { vertices: v, pose: Some(pose) }
        })
        .collect()
}

/// The shape set: `n` adults (uniform over the adult box) in the rest pose.
pub fn shape_examples(body: &BodyModel, n: usize, seed: u64) -> Vec<(Phenotype, Example)> {
    (0..n)
        .into_par_iter()
        .map(|i| {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed.wrapping_mul(1_000_003).wrapping_add(i as u64));
            let p = random_adult_phenotype(&mut rng);
            (p, Example { vertices: body.rest_vertices(&p), pose: None })
        })
        .collect()
}

/// Learning options.
#[derive(Clone, Debug)]
pub struct LearnOptions {
    /// Variance the shape PCA keeps (fraction).
    pub variance_kept: f64,
    /// Upper bound on components.
    pub max_components: usize,
    /// Ridge of the Q regression toward Q = I.
    pub pose_ridge: f64,
}

impl Default for LearnOptions {
    fn default() -> Self {
        Self { variance_kept: 0.995, max_components: 80, pose_ridge: 1e-2 }
    }
}

/// Local joint rotations of an example whose pose is unknown: part rotations by
/// Kabsch against the template, then `T_j = R_parent(j)ᵀ R_j`.
pub fn estimate_pose(body: &BodyModel, vertices: &[Vector3<f64>]) -> Pose {
    let template = crate::model::scape_template(body).vertices_f64();
    let sk = &body.skeleton;
    let global: Vec<Matrix3<f64>> = (0..sk.len())
        .map(|p| {
            let idx: Vec<usize> = (0..template.len()).filter(|&i| body.skin.dominant(i) == p).collect();
            let a: Vec<Vector3<f64>> = idx.iter().map(|&i| template[i]).collect();
            let b: Vec<Vector3<f64>> = idx.iter().map(|&i| vertices[i]).collect();
            kabsch(&a, &b)
        })
        .collect();
    let mut pose = Pose::rest(sk.len());
    for j in 0..sk.len() {
        let local = match sk.parents[j] {
            None => global[j],
            Some(p) => global[p].transpose() * global[j],
        };
        pose.axis_angle[j] = UnitQuaternion::from_matrix(&local).scaled_axis();
    }
    pose
}

/// Mass (kg) and stature (m) of rest vertices in the template's topology.
pub fn height_and_mass(triangles: &[[u32; 3]], v: &[Vector3<f64>]) -> Option<(f64, f64)> {
    let mut mesh = Mesh { vertices: Vec::new(), triangles: triangles.to_vec() };
    mesh.set_vertices_f64(v);
    let m = measure_any(&mesh, DENSITY_KG_PER_L).ok()?;
    Some((m.height_m, m.mass_kg))
}

/// Learns a SCAPE model: pose space from `pose_set`, shape space from `shape_set`,
/// the semantic map from the shape set's measured height and mass and its gender
/// (`genders[i]` in [0, 1]). `progress` gets one line per step.
pub fn learn(
    body: BodyModel,
    pose_set: &[Example],
    shape_set: &[Example],
    genders: &[f64],
    options: &LearnOptions,
    progress: &mut dyn FnMut(&str),
) -> Result<ScapeModel, ScapeError> {
    let template_mesh = crate::model::scape_template(&body);
    let template = &template_mesh;
    let omega = median_edge_length(template);
    let ws = 0.001 * omega;
    let parts = triangle_parts(&body);
    let all_pairs = adjacent_triangles(&template.triangles);
    let same_part: Vec<(u32, u32)> =
        all_pairs.iter().copied().filter(|&(a, b)| parts[a as usize] == parts[b as usize]).collect();

    progress(&format!("factoring the gradient systems (w_s = 0.001 × {:.2} mm)", omega * 1e3));
    let q_solver = GradientSolver::new(template, &same_part, ws, crate::gradients::IDENTITY_PRIOR * ws)?;
    let s_solver = GradientSolver::new(template, &all_pairs, ws, 0.0)?;

    progress(&format!("pose space: Q_t of {} pose examples (Eq. 3.14)", pose_set.len()));
    let poses: Vec<Pose> =
        pose_set.iter().map(|e| e.pose.clone().unwrap_or_else(|| estimate_pose(&body, &e.vertices))).collect();
    let q: Vec<Vec<Matrix3<f64>>> = pose_set
        .par_iter()
        .zip(&poses)
        .map(|(e, pose)| {
            let r = part_rotations(&body.skeleton, &pose.rotations());
            let rt: Vec<Matrix3<f64>> = parts.iter().map(|&p| r[p as usize]).collect();
            q_solver.solve(&e.vertices, Some(&rt))
        })
        .collect();
    let axis_angles: Vec<Vec<Vector3<f64>>> = poses.iter().map(|p| p.axis_angle.clone()).collect();
    let pose_space = PoseSpace::fit(&body, &parts, &axis_angles, &q, options.pose_ridge);
    drop(q);

    progress(&format!("shape space: S_t of {} bodies (Eq. 3.9), PCA", shape_set.len()));
    let data: Vec<Vec<f64>> = shape_set.par_iter().map(|e| shape_vector(&s_solver.solve(&e.vertices, None))).collect();
    let shape = ShapeSpace::fit(&data, options.variance_kept, options.max_components);
    progress(&format!(
        "kept {} components ({:.3}% of the variance)",
        shape.len(),
        100.0 * shape.variance_curve.last().copied().unwrap_or(0.0)
    ));
    let betas: Vec<Vec<f64>> = data.iter().map(|d| shape.project(d)).collect();
    drop(data);

    progress("semantic map: (height, mass, gender) → β");
    let inputs: Vec<[f64; 3]> = shape_set
        .par_iter()
        .zip(genders)
        .map(|(e, &g)| {
            let (h, m) = height_and_mass(&template.triangles, &e.vertices).unwrap_or((0.0, 0.0));
            [h, m, g]
        })
        .collect();
    let semantic = SemanticMap::fit(&inputs, &betas, 1e-6);
    let info = serde_json::json!({
        "pose_examples": pose_set.len(),
        "shape_examples": shape_set.len(),
        "smoothness_w_s": ws,
        "components": shape.len(),
        "variance_kept": shape.variance_curve.last(),
        "variance_curve": shape.variance_curve,
        "pose_ridge": options.pose_ridge,
    })
    .to_string();
    ScapeModel::new(body, parts, pose_space, shape, semantic, info)
}
