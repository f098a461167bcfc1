//! Held-out evaluation of a SCAPE model (`bodyshape model eval`).

use crate::gradients::{GradientSolver, adjacent_triangles, median_edge_length};
use crate::model::{ScapeError, ScapeModel};
use crate::shape_space::shape_vector;
use crate::train::Example;
use bodyshape_body::Pose;
use nalgebra::Vector3;
use rayon::prelude::*;
use serde::Serialize;

/// The figures of `bodyshape model eval --json` (key names of CONVENTIONS.md).
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    /// Held-out bodies through the gradient projection (Eq. 3.9, then β by the PCA's
    /// orthogonal projection, then the rebuild).
    pub shape_mean_mm: f64,
    pub shape_p99_mm: f64,
    /// Held-out bodies by the closest body of the shape space (β by vertex least
    /// squares, [`ScapeModel::fit_rest_shape`]): what the space can represent.
    pub shape_fit_mean_mm: f64,
    pub shape_fit_p99_mm: f64,
    pub pose_mean_mm: f64,
    pub pose_p99_mm: f64,
    pub pose_rigid_mean_mm: f64,
    pub pose_rigid_p99_mm: f64,
    /// Mean error over the named poses (rest, a-pose, t-pose, walk, sit, wave, arms-forward).
    pub named_pose_mean_mm: f64,
    pub named_pose_p99_mm: f64,
    pub template_max_mm: f64,
    pub components: usize,
    pub variance_kept: f64,
    /// Fraction of the shape variance kept by the first k components, k = 1..K.
    pub variance_curve: Vec<f64>,
    pub held_out_poses: usize,
    pub held_out_bodies: usize,
}

/// Per-vertex distances (mm) after removing the mean offset (the free translation).
pub fn aligned_errors_mm(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Vec<f64> {
    let shift = a.iter().zip(b).map(|(x, y)| y - x).sum::<Vector3<f64>>() / a.len().max(1) as f64;
    a.iter().zip(b).map(|(x, y)| (x + shift - y).norm() * 1e3).collect()
}

/// Mean and 99th percentile of values.
pub fn mean_p99(mut v: Vec<f64>) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    v.sort_by(f64::total_cmp);
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let p99 = v[((v.len() - 1) as f64 * 0.99).round() as usize];
    (mean, p99)
}

/// Evaluates on held-out pose examples (the template person, known poses) and
/// held-out bodies (rest pose): shape projection error, pose rebuild error with and
/// without the non-rigid Q, and the template's reproduction at β = 0, θ = rest.
pub fn evaluate(
    model: &ScapeModel,
    poses: &[Example],
    named_poses: &[Example],
    bodies: &[Example],
) -> Result<EvalReport, ScapeError> {
    let template = &model.template;
    let s_solver = GradientSolver::new(
        template,
        &adjacent_triangles(&template.triangles),
        0.001 * median_edge_length(template),
        0.0,
    )?;
    let shape_err: Vec<f64> = bodies
        .par_iter()
        .flat_map_iter(|e| {
            let beta = model.shape.project(&shape_vector(&s_solver.solve(&e.vertices, None)));
            aligned_errors_mm(&model.rest_vertices(&beta), &e.vertices)
        })
        .collect();
    // The closest body the shape space can make (vertex least squares).
    let shape_fit_err: Vec<f64> = bodies
        .par_iter()
        .flat_map_iter(|e| {
            aligned_errors_mm(&model.rest_vertices(&model.fit_rest_shape(&e.vertices, None)), &e.vertices)
        })
        .collect();
    let k = model.components();
    let zero = vec![0.0; k];
    let pose_err = |poses: &[Example], non_rigid: bool| -> Vec<f64> {
        poses
            .par_iter()
            .flat_map_iter(|e| {
                let pose = e.pose.clone().unwrap_or_else(|| Pose::rest(model.body.skeleton.len()));
                let v = model.rebuild(&model.gradients(&zero, &pose, non_rigid));
                aligned_errors_mm(&v, &e.vertices)
            })
            .collect()
    };
    let (pose_mean_mm, pose_p99_mm) = mean_p99(pose_err(poses, true));
    let (pose_rigid_mean_mm, pose_rigid_p99_mm) = mean_p99(pose_err(poses, false));
    let (named_pose_mean_mm, named_pose_p99_mm) = mean_p99(pose_err(named_poses, true));
    let (shape_mean_mm, shape_p99_mm) = mean_p99(shape_err);
    let (shape_fit_mean_mm, shape_fit_p99_mm) = mean_p99(shape_fit_err);
    let template_max_mm =
        aligned_errors_mm(&model.rest_vertices(&zero), &template.vertices_f64()).into_iter().fold(0.0, f64::max);
    Ok(EvalReport {
        shape_mean_mm,
        shape_p99_mm,
        shape_fit_mean_mm,
        shape_fit_p99_mm,
        pose_mean_mm,
        pose_p99_mm,
        pose_rigid_mean_mm,
        pose_rigid_p99_mm,
        named_pose_mean_mm,
        named_pose_p99_mm,
        template_max_mm,
        components: k,
        variance_kept: model.shape.variance_curve.last().copied().unwrap_or(0.0),
        variance_curve: model.shape.variance_curve.clone(),
        held_out_poses: poses.len(),
        held_out_bodies: bodies.len(),
    })
}
