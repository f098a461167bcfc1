//! Errors of one held-out case against its truth, and their summaries.

use crate::starts::split_targets;
use anyhow::{Context, Result};
use bodyshape_measure::{DEFAULT_DENSITY_KG_PER_L, measure_body};
use bodyshape_scape::ScapeModel;
use bodyshape_synth::sample::{self, SampleParams};
use nalgebra::{UnitQuaternion, Vector3};

/// A held-out case's truth: its sample, standard body and measurements.
pub type Truth = (SampleParams, bodyshape_body::Body, bodyshape_measure::Measurements);

/// Mean, median and 90th percentile of errors (absolute, or signed where a row's
/// key says so: then the mean is the bias).
pub fn stats(mut v: Vec<f64>) -> serde_json::Value {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    serde_json::json!({ "mean": v.iter().sum::<f64>() / v.len() as f64, "median": q(0.5), "p90": q(0.9) })
}

/// Writes the summaries of `errors` (one [`case_errors`] array per case) into an
/// eval `row`: each of [`COLUMNS`], and the signed volume and girth errors (a biased
/// mask shows as a biased volume, a flattened body as biased girths, which the
/// absolute errors hide).
pub fn add_error_stats(row: &mut serde_json::Value, errors: &[CaseErrors]) {
    let col = |c: usize| errors.iter().map(|r| r[c]).collect::<Vec<f64>>();
    for (c, name) in COLUMNS.iter().enumerate() {
        row[*name] = stats(col(c));
    }
    row["volume_signed_pct"] = stats(col(11));
    for (c, name) in SIGNED_GIRTH_COLUMNS.iter().enumerate() {
        row[*name] = stats(col(12 + c));
    }
}

/// A method's prediction (a [`targets`] vector) for held-out case i.
pub type Predictor<'a> = Box<dyn Fn(usize) -> Result<Vec<f64>> + Sync + 'a>;

/// Angle (rad) between two axis-angle rotations.
pub fn rotation_error(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let (qa, qb) = (UnitQuaternion::from_scaled_axis(*a), UnitQuaternion::from_scaled_axis(*b));
    qa.angle_to(&qb)
}

/// One case's errors ([`case_errors`]).
pub type CaseErrors = [f64; 15];

/// Errors of one case: vertex, height, chest, waist, hip (mm), volume (%), mass
/// (kg), pose (deg, mean over the varied joints), yaw (deg), translation (mm),
/// seconds, signed volume error (%, estimate − truth), signed chest, waist and hip
/// girth errors (mm, estimate − truth).
pub fn case_errors(
    model: &ScapeModel,
    truth: &Truth,
    prediction: &[f64],
    varied: &[usize],
    seconds: f64,
) -> Result<CaseErrors> {
    let (tp, tb, t) = truth;
    let (beta, pose) = split_targets(prediction, model.components(), model.body.skeleton.len());
    let p = SampleParams { beta: Some(beta), phenotype: None, ..tp.clone() };
    let body = sample::standard_body(model, &p);
    let m = measure_body(&body.mesh, &model.body, DEFAULT_DENSITY_KG_PER_L)
        .with_context(|| format!("sample {}: the estimated body", tp.index))?;
    let vertex = body.mesh.vertices_f64().iter().zip(tb.mesh.vertices_f64()).map(|(a, b)| (a - b).norm()).sum::<f64>()
        / body.mesh.vertices.len() as f64;
    let signed = |a: Option<f64>, b: Option<f64>| (a.unwrap_or(f64::NAN) - b.unwrap_or(f64::NAN)) * 1e3;
    let d = |a: Option<f64>, b: Option<f64>| signed(a, b).abs();
    let pose_deg = varied.iter().map(|&j| rotation_error(&pose.axis_angle[j], &tp.pose.axis_angle[j])).sum::<f64>()
        / varied.len().max(1) as f64
        * 180.0
        / std::f64::consts::PI;
    let yaw_deg = (pose.axis_angle[0].y - tp.pose.axis_angle[0].y).abs() * 180.0 / std::f64::consts::PI;
    let dt = pose.root_translation - tp.pose.root_translation;
    Ok([
        vertex * 1e3,
        (m.height_m - t.height_m).abs() * 1e3,
        d(m.chest_circ_m, t.chest_circ_m),
        d(m.waist_circ_m, t.waist_circ_m),
        d(m.hip_circ_m, t.hip_circ_m),
        (m.volume_l - t.volume_l).abs() / t.volume_l * 100.0,
        (m.mass_kg - t.mass_kg).abs(),
        pose_deg,
        yaw_deg,
        (dt.x * dt.x + dt.z * dt.z).sqrt() * 1e3,
        seconds,
        (m.volume_l - t.volume_l) / t.volume_l * 100.0,
        signed(m.chest_circ_m, t.chest_circ_m),
        signed(m.waist_circ_m, t.waist_circ_m),
        signed(m.hip_circ_m, t.hip_circ_m),
    ])
}

/// Rotation error (deg) of each `varied` joint of a [`targets`] vector against the
/// true pose `[varied.len()]`, the joints' local axis-angle rotations compared.
pub fn joint_errors_deg(model: &ScapeModel, truth: &SampleParams, prediction: &[f64], varied: &[usize]) -> Vec<f64> {
    let (_, pose) = split_targets(prediction, model.components(), model.body.skeleton.len());
    varied.iter().map(|&j| rotation_error(&pose.axis_angle[j], &truth.pose.axis_angle[j]).to_degrees()).collect()
}

/// β at Mahalanobis distance 2 from `truth` under the PCA prior, in a seeded
/// random direction.
pub fn two_sigma_off(model: &ScapeModel, truth: &[f64], seed: u64) -> Vec<f64> {
    use rand::SeedableRng;
    use rand_distr::Distribution;
    let k = truth.len();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0x2515 ^ seed);
    let z: Vec<f64> = (0..k).map(|_| rand_distr::StandardNormal.sample(&mut rng)).collect();
    let norm = z.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
    let cov = nalgebra::DMatrix::from_row_slice(k, k, &model.shape.prior_covariance);
    let l = cov.cholesky().map(|c| c.l()).unwrap_or_else(|| nalgebra::DMatrix::identity(k, k));
    let d = l * nalgebra::DVector::from_iterator(k, z.iter().map(|v| 2.0 * v / norm));
    truth.iter().zip(d.iter()).map(|(a, b)| a + b).collect()
}

/// Names of the [`case_errors`] columns as the eval JSON has them.
pub const COLUMNS: [&str; 10] = [
    "vertex_mm",
    "height_mm",
    "chest_mm",
    "waist_mm",
    "hip_mm",
    "volume_pct",
    "mass_kg",
    "pose_deg",
    "yaw_deg",
    "translation_mm",
];

/// Names of the signed girth columns (12–14 of [`case_errors`]): chest, waist and
/// hip, estimate − truth (mm); their mean is the bias.
pub const SIGNED_GIRTH_COLUMNS: [&str; 3] = ["chest_signed_mm", "waist_signed_mm", "hip_signed_mm"];
