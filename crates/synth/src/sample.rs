//! Random bodies, poses and cameras: every draw is a pure function of (seed, index).
//!
//! - Shape: β from the SCAPE model's PCA prior (Gaussian, each whitened coordinate
//!   truncated at 3σ), or a MakeHuman phenotype from the adult box (then the body is
//!   MakeHuman's, posed by DQS, and β is absent).
//! - Pose: the standing "measurement pose" family around the A-pose — shoulder
//!   abduction 30–60°, small elbow, hip, knee, torso and head variation, rotation about
//!   the vertical ±15°, root translation ±5 cm; optionally the feet set apart (each
//!   leg turned out in the frontal plane) — or, optionally, wider everyday poses.
//! - Placement: every posed body stands on the ground, its lowest vertex on y = 0.
//! - Cameras: the rig as given, or jittered (distance ±0.3 m, height ±0.15 m, tilt ±3°).

use crate::camera::{Camera, Rig};
use bodyshape_body::{Body, Phenotype, Pose, Skinning};
use bodyshape_scape::ScapeModel;
use nalgebra::{DMatrix, Rotation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::PI;

/// Where body shapes come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShapeSource {
    Pca,
    Phenotype,
}

/// Sampler settings.
#[derive(Clone, Debug)]
pub struct SamplerConfig {
    pub shape: ShapeSource,
    /// Wider everyday poses instead of the measurement-pose family.
    pub wide_poses: bool,
    /// Measurement poses: the range (°, lo ≤ hi) each upper arm is raised from the
    /// body in the frontal plane (0: hanging down, 90: horizontal); (30, 60) by
    /// default. Any range draws the same random numbers, so the rest of each sample
    /// (body, other joints, cameras) stays the same.
    pub arm_abduction_deg: (f64, f64),
    /// Measurement poses: the range (°, lo ≤ hi) both legs are turned out from the
    /// body in the frontal plane (feet set apart; 0: the template's stance), one
    /// angle per sample for both legs; (0, 0) by default. It draws from its own
    /// random stream ([`leg_abduction`]), so every range leaves the rest of each
    /// sample (body, other joints, cameras) the same.
    pub leg_abduction_deg: (f64, f64),
    /// Turn out one leg only (left or right, drawn from the leg stream after the
    /// angle), the other standing as the template's: the weight on one foot, the
    /// other resting lightly (lifted ~1 cm at 10°). False: both legs.
    pub one_leg_out: bool,
    /// Measurement poses: each wrist turned by up to this much (°) about each of its
    /// axes, uniform, drawn from its own random stream ([`wrist_turns`]) so every
    /// amount leaves the rest of each sample the same; 0 by default (the family holds
    /// the hands in line with the forearms).
    pub wrist_turn_deg: f64,
    pub camera_jitter: bool,
    /// How far `camera_jitter` moves each camera.
    pub jitter: CameraJitter,
    pub rig: Rig,
    /// Photos lit by a random light and skin ([`lighting`]) instead of the default.
    pub random_lighting: bool,
}

impl Default for SamplerConfig {
    fn default() -> Self {
        Self {
            shape: ShapeSource::Pca,
            wide_poses: false,
            arm_abduction_deg: (30.0, 60.0),
            leg_abduction_deg: (0.0, 0.0),
            one_leg_out: false,
            wrist_turn_deg: 0.0,
            camera_jitter: false,
            jitter: CameraJitter::default(),
            rig: Rig::default_rig(),
            random_lighting: false,
        }
    }
}

/// The lighting of sample `index` of dataset `seed`: the default, or with
/// `config.random_lighting` a light from the upper front half (azimuth −60° to +100°
/// from +z toward +x, elevation 15°–65°), ambient 0.15–0.45 and a skin albedo from
/// dark to light (the default's, scaled by 0.35–1.1, each channel ±8%). Its own
/// random stream: the same body, pose and cameras either way.
pub fn lighting(config: &SamplerConfig, seed: u64, index: u64) -> crate::render::Lighting {
    if !config.random_lighting {
        return crate::render::Lighting::default();
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(
        seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(index).wrapping_add(0x11_6417),
    );
    let deg = PI / 180.0;
    let (azimuth, elevation) = (uniform(&mut rng, -60.0, 100.0) * deg, uniform(&mut rng, 15.0, 65.0) * deg);
    let direction = Vector3::new(elevation.cos() * azimuth.sin(), elevation.sin(), elevation.cos() * azimuth.cos());
    let tone = uniform(&mut rng, 0.35, 1.1);
    let base = crate::render::Lighting::default().albedo;
    let albedo = base.map(|a| (a * tone * uniform(&mut rng, 0.92, 1.08)).clamp(0.02, 1.0));
    crate::render::Lighting { direction, ambient: uniform(&mut rng, 0.15, 0.45), albedo }
}

/// The parameters of one sample.
#[derive(Clone, Debug)]
pub struct SampleParams {
    pub index: u64,
    pub beta: Option<Vec<f64>>,
    pub phenotype: Option<Phenotype>,
    pub pose: Pose,
    pub rig: Rig,
}

/// The rng of sample `index` of dataset `seed`.
pub fn sample_rng(seed: u64, index: u64) -> rand::rngs::StdRng {
    // SplitMix-style mixing so neighbouring (seed, index) pairs are unrelated.
    let mut z = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index.wrapping_add(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    rand::rngs::StdRng::seed_from_u64(z ^ (z >> 31))
}

fn normal(rng: &mut impl Rng) -> f64 {
    StandardNormal.sample(rng)
}

fn uniform<R: Rng + ?Sized>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// β from the PCA prior `N(mean, Σ)`, each whitened coordinate truncated at 3σ.
pub fn sample_beta(model: &ScapeModel, rng: &mut impl Rng) -> Vec<f64> {
    let k = model.components();
    let cov = DMatrix::from_row_slice(k, k, &model.shape.prior_covariance);
    let l = cov
        .clone()
        .cholesky()
        .map(|c| c.l())
        .unwrap_or_else(|| DMatrix::from_diagonal(&cov.diagonal().map(|x| x.max(0.0).sqrt())));
    let z = nalgebra::DVector::from_iterator(
        k,
        (0..k).map(|_| {
            loop {
                let x = normal(rng);
                if x.abs() <= 3.0 {
                    break x;
                }
            }
        }),
    );
    let b = l * z;
    model.shape.prior_mean.iter().zip(b.iter()).map(|(m, d)| m + d).collect()
}

/// A pose of the measurement-pose family for a body with rest joints `joints`, the
/// upper arms raised `arm_abduction_deg` (a range, °) from the body.
pub fn measurement_pose(
    model: &ScapeModel,
    joints: &[Vector3<f64>],
    arm_abduction_deg: (f64, f64),
    rng: &mut impl Rng,
) -> Pose {
    let sk = &model.body.skeleton;
    let mut pose = Pose::rest(sk.len());
    let deg = PI / 180.0;
    let abduction = uniform(rng, arm_abduction_deg.0, arm_abduction_deg.1) * deg;
    let _ = bodyshape_body::pose::set_arms_below_horizontal(&mut pose, sk, joints, PI / 2.0 - abduction);
    let jitter = |pose: &mut Pose, name: &str, amplitude_deg: [f64; 3], rng: &mut dyn rand::RngCore| {
        if let Some(j) = sk.index(name) {
            let r = Vector3::new(
                uniform(rng, -amplitude_deg[0], amplitude_deg[0]),
                uniform(rng, -amplitude_deg[1], amplitude_deg[1]),
                uniform(rng, -amplitude_deg[2], amplitude_deg[2]),
            ) * deg;
            pose.rotate(j, UnitQuaternion::from_scaled_axis(r));
        }
    };
    for side in ["l", "r"] {
        jitter(&mut pose, &format!("elbow_{side}"), [8.0, 5.0, 5.0], rng);
        jitter(&mut pose, &format!("hip_{side}"), [4.0, 3.0, 3.0], rng);
        jitter(&mut pose, &format!("knee_{side}"), [4.0, 0.0, 0.0], rng);
    }
    jitter(&mut pose, "spine_lower", [3.0, 3.0, 3.0], rng);
    jitter(&mut pose, "spine_upper", [3.0, 3.0, 3.0], rng);
    jitter(&mut pose, "neck", [6.0, 8.0, 4.0], rng);
    jitter(&mut pose, "head", [4.0, 6.0, 3.0], rng);
    pose.axis_angle[0] = Vector3::y() * uniform(rng, -15.0, 15.0) * deg;
    pose.root_translation = Vector3::new(uniform(rng, -0.05, 0.05), 0.0, uniform(rng, -0.05, 0.05));
    pose
}

/// How far (rad) the left and the right leg of sample `index` of dataset `seed` are
/// turned out (the body then stands on them, see [`draw`]): one angle uniform in
/// `config.leg_abduction_deg` for both legs, or with `config.one_leg_out` for one
/// leg drawn at random (the other 0); from its own random stream (0 for the default
/// range, with no draw at all), so the angle is the same either way.
pub fn leg_abduction(config: &SamplerConfig, seed: u64, index: u64) -> (f64, f64) {
    let (lo, hi) = config.leg_abduction_deg;
    if hi <= 0.0 {
        return (0.0, 0.0);
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(
        seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(index).wrapping_add(0x1E6_AB0C),
    );
    let angle = uniform(&mut rng, lo, hi) * PI / 180.0;
    match (config.one_leg_out, rng.random_bool(0.5)) {
        (false, _) => (angle, angle),
        (true, true) => (angle, 0.0),
        (true, false) => (0.0, angle),
    }
}

/// Turns the legs out by `(left, right)` (rad) in the frontal plane, about each hip:
/// the left leg (+x) toward +x, the right toward −x.
pub fn set_legs_apart(pose: &mut Pose, skeleton: &bodyshape_body::Skeleton, (left, right): (f64, f64)) {
    for (side, angle) in [("l", left), ("r", -right)] {
        if let Some(h) = skeleton.index(&format!("hip_{side}"))
            && angle != 0.0
        {
            pose.rotate(h, UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle));
        }
    }
}

/// The turns (axis × angle, rad, in each wrist's joint frame) of the left and the
/// right wrist of sample `index` of dataset `seed`: each component uniform in
/// ±`config.wrist_turn_deg`, from its own random stream (zero for 0, with no draw).
pub fn wrist_turns(config: &SamplerConfig, seed: u64, index: u64) -> [Vector3<f64>; 2] {
    let amplitude = config.wrist_turn_deg * PI / 180.0;
    if amplitude <= 0.0 {
        return [Vector3::zeros(); 2];
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(
        seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(index).wrapping_add(0x3A1_5717),
    );
    let mut turn = || Vector3::from_fn(|_, _| uniform(&mut rng, -amplitude, amplitude));
    [turn(), turn()]
}

/// Turns the left and the right wrist by `turns` (axis × angle, rad, after each
/// wrist's own rotation).
pub fn turn_wrists(pose: &mut Pose, skeleton: &bodyshape_body::Skeleton, turns: [Vector3<f64>; 2]) {
    for (side, turn) in ["l", "r"].into_iter().zip(turns) {
        if let Some(w) = skeleton.index(&format!("wrist_{side}"))
            && turn != Vector3::zeros()
        {
            pose.rotate(w, UnitQuaternion::from_scaled_axis(turn));
        }
    }
}

/// How far [`jitter_camera`] moves a camera: each uniform in ±the given amount.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraJitter {
    /// Along the camera's view axis (m).
    pub distance_m: f64,
    /// Up or down (m).
    pub height_m: f64,
    /// Tilt about the camera's x axis (°).
    pub tilt_deg: f64,
}

impl Default for CameraJitter {
    /// ±0.3 m, ±0.15 m, ±3°: the committed regressor's training rigs.
    fn default() -> Self {
        Self { distance_m: 0.3, height_m: 0.15, tilt_deg: 3.0 }
    }
}

/// A camera moved along its view axis, up or down and tilted about its x axis, each
/// uniform within `jitter`.
pub fn jitter_camera(camera: &Camera, jitter: &CameraJitter, rng: &mut impl Rng) -> Camera {
    let mut c = camera.clone();
    let forward = c.rotation.row(2).transpose();
    let (d, h, t) = (jitter.distance_m, jitter.height_m, jitter.tilt_deg);
    c.position += forward * uniform(rng, -d, d) + Vector3::y() * uniform(rng, -h, h);
    let tilt = Rotation3::from_axis_angle(&Vector3::x_axis(), uniform(rng, -t, t) * PI / 180.0).into_inner();
    c.rotation = tilt * c.rotation;
    c
}

/// Draws sample `index` of dataset `seed`, standing on the ground (its lowest vertex
/// on y = 0).
pub fn draw(model: &ScapeModel, config: &SamplerConfig, seed: u64, index: u64) -> SampleParams {
    draw_with_body(model, config, seed, index).0
}

/// [`draw`], with the sample's placed body ([`body`] of the parameters, built once).
pub fn draw_with_body(model: &ScapeModel, config: &SamplerConfig, seed: u64, index: u64) -> (SampleParams, Body) {
    let mut rng = sample_rng(seed, index);
    let (beta, phenotype, joints) = match config.shape {
        ShapeSource::Pca => {
            let beta = sample_beta(model, &mut rng);
            let joints = model.body.joints(&model.rest_vertices(&beta));
            (Some(beta), None, joints)
        }
        ShapeSource::Phenotype => {
            let p = bodyshape_body::import::random_adult_phenotype(&mut rng);
            let joints = model.body.joints(&model.body.rest_vertices(&p));
            (None, Some(p), joints)
        }
    };
    let pose = if config.wide_poses {
        let mut p = bodyshape_scape::train::random_pose(&model.body, &joints, &mut rng);
        p.axis_angle[0] = Vector3::y() * uniform(&mut rng, -0.26, 0.26);
        p
    } else {
        measurement_pose(model, &joints, config.arm_abduction_deg, &mut rng)
    };
    let rig = if config.camera_jitter {
        Rig {
            views: config
                .rig
                .views
                .iter()
                .map(|(n, c)| (n.clone(), jitter_camera(c, &config.jitter, &mut rng)))
                .collect(),
        }
    } else {
        config.rig.clone()
    };
    let mut params = SampleParams { index, beta, phenotype, pose, rig };
    let legs = if config.wide_poses { (0.0, 0.0) } else { leg_abduction(config, seed, index) };
    if legs.0 > 0.0 || legs.1 > 0.0 {
        set_legs_apart(&mut params.pose, &model.body.skeleton, legs);
    }
    if !config.wide_poses {
        turn_wrists(&mut params.pose, &model.body.skeleton, wrist_turns(config, seed, index));
    }
    let mut placed = body(model, &params);
    stand_on_the_ground(&mut params, &mut placed);
    (params, placed)
}

/// Moves the sample's root up or down so its posed body's lowest vertex is on y = 0
/// (CONVENTIONS.md), and the body with it: a pose keeps the root where the rest body
/// stood, and bent knees or legs set apart would otherwise sink the feet into the
/// floor or lift them off it (−18 to +2 mm over the measurement-pose family).
fn stand_on_the_ground(params: &mut SampleParams, body: &mut Body) {
    let lowest = body.mesh.vertices.iter().map(|v| v[1] as f64).fold(f64::INFINITY, f64::min);
    if !lowest.is_finite() {
        return;
    }
    params.pose.root_translation.y -= lowest;
    for v in &mut body.mesh.vertices {
        v[1] = (v[1] as f64 - lowest) as f32;
    }
    for j in &mut body.joints {
        j.y -= lowest;
    }
}

/// The placed body of a sample (SCAPE, or MakeHuman + DQS for phenotype samples).
pub fn body(model: &ScapeModel, params: &SampleParams) -> Body {
    match (&params.beta, &params.phenotype) {
        (Some(beta), _) => model.body(beta, &params.pose),
        (None, Some(p)) => model.body.body(p, &params.pose, Skinning::Dqs),
        (None, None) => model.body(&vec![0.0; model.components()], &params.pose),
    }
}

/// The sample's body in the standard measurement pose (A-pose, standing).
pub fn standard_body(model: &ScapeModel, params: &SampleParams) -> Body {
    match (&params.beta, &params.phenotype) {
        (None, Some(p)) => {
            let joints = model.body.joints(&model.body.rest_vertices(p));
            let pose =
                Pose::named("a-pose", &model.body.skeleton, &joints).unwrap_or_else(|_| Pose::rest(joints.len()));
            model.body.body(p, &pose, Skinning::Dqs)
        }
        _ => {
            let beta = params.beta.clone().unwrap_or_else(|| vec![0.0; model.components()]);
            let joints = model.body.joints(&model.rest_vertices(&beta));
            let pose =
                Pose::named("a-pose", &model.body.skeleton, &joints).unwrap_or_else(|_| Pose::rest(joints.len()));
            model.body(&beta, &pose)
        }
    }
}

/// The streaming API the learning stage uses (no files in between): samples
/// `indices` of dataset `seed`, rendered with `layers` in every view of the rig,
/// in parallel across samples (rayon), in index order when collected.
pub fn stream<'a>(
    model: &'a ScapeModel,
    config: &'a SamplerConfig,
    seed: u64,
    indices: std::ops::Range<u64>,
    layers: &'a [crate::render::Layer],
) -> impl rayon::iter::IndexedParallelIterator<Item = (SampleParams, Vec<(String, crate::render::Images)>)> + 'a {
    use rayon::prelude::*;
    (indices.start as usize..indices.end as usize).into_par_iter().map(move |i| {
        let i = i as u64;
        let (params, body) = draw_with_body(model, config, seed, i);
        let mesh = body.mesh;
        let lighting = lighting(config, seed, i);
        let background = crate::render::Background::Texture(seed.wrapping_mul(31).wrapping_add(i));
        let images = params
            .rig
            .views
            .iter()
            .map(|(name, cam)| (name.clone(), crate::render::render(&mesh, cam, layers, &lighting, background)))
            .collect();
        (params, images)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_lighting_is_seeded_varied_and_from_above() {
        let off = SamplerConfig::default();
        assert_eq!(lighting(&off, 3, 7).direction, crate::render::Lighting::default().direction);
        let on = SamplerConfig { random_lighting: true, ..SamplerConfig::default() };
        let lights: Vec<_> = (0..50).map(|i| lighting(&on, 3, i)).collect();
        for l in &lights {
            assert!((l.direction.norm() - 1.0).abs() < 1e-12 && l.direction.y > 0.25, "{l:?}");
            assert!((0.15..=0.45).contains(&l.ambient) && l.albedo.iter().all(|a| (0.0..=1.0).contains(a)));
        }
        assert_eq!(lighting(&on, 3, 7).direction, lights[7].direction, "seeded");
        let spread = lights.iter().map(|l| l.direction.x).fold(f64::NEG_INFINITY, f64::max)
            - lights.iter().map(|l| l.direction.x).fold(f64::INFINITY, f64::min);
        assert!(spread > 0.8, "directions vary: x spread {spread}");
    }
}
