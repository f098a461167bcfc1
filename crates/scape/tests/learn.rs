//! The SCAPE pipeline end to end on a small training set (fast configuration).

use bodyshape_body::{BodyModel, Pose};
use bodyshape_scape::ScapeModel;
use bodyshape_scape::eval::{aligned_errors_mm, evaluate, mean_p99};
use bodyshape_scape::train::{self, Example, LearnOptions};
use std::sync::OnceLock;

fn body() -> BodyModel {
    BodyModel::load(&bodyshape_body::source_tree_model_path()).expect("assets/makehuman-body.bsb.gz")
}

/// A model learned from 24 poses and 24 bodies (seeded), shared by the tests.
fn small_model() -> &'static ScapeModel {
    static MODEL: OnceLock<ScapeModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        let b = body();
        let poses = train::pose_examples(&b, 24, train::POSE_TRAIN_SEED);
        let shapes = train::shape_examples(&b, 24, train::SHAPE_TRAIN_SEED);
        let genders: Vec<f64> = shapes.iter().map(|s| s.0.gender).collect();
        let shape_set: Vec<Example> = shapes.into_iter().map(|s| s.1).collect();
        train::learn(b, &poses, &shape_set, &genders, &LearnOptions::default(), &mut |_| {}).expect("learns")
    })
}

#[test]
fn learned_model_rebuilds_the_template_and_beats_rigid_parts() {
    let model = small_model();
    let b = body();
    let poses = train::pose_examples(&b, 6, train::POSE_TEST_SEED);
    let named = train::named_pose_examples(&b);
    let bodies: Vec<Example> = train::shape_examples(&b, 4, train::SHAPE_TEST_SEED).into_iter().map(|s| s.1).collect();
    let r = evaluate(model, &poses, &named, &bodies).expect("evaluates");
    assert!(r.template_max_mm < 0.1, "template {}", r.template_max_mm);
    assert!(r.pose_mean_mm * 2.0 < r.pose_rigid_mean_mm, "{r:?}");
    assert!(r.named_pose_mean_mm < 10.0, "{r:?}");
    assert!(r.shape_mean_mm < 15.0, "{r:?}");
    // The closest body of the space is at least as close as the gradient projection's.
    assert!(r.shape_fit_mean_mm <= r.shape_mean_mm + 1e-6, "{r:?}");
    assert!(r.components >= 1 && r.variance_kept >= 0.995);
}

#[test]
fn rest_shape_fit_recovers_beta_of_a_moved_body() {
    let model = small_model();
    let beta: Vec<f64> = (0..model.components()).map(|k| 0.3 * (k as f64 + 1.0).sin()).collect();
    let shift = nalgebra::Vector3::new(0.4, -0.2, 1.5);
    let moved: Vec<_> = model.rest_vertices(&beta).iter().map(|v| v + shift).collect();
    let fitted = model.fit_rest_shape(&moved, None);
    for (a, b) in fitted.iter().zip(&beta) {
        assert!((a - b).abs() < 1e-3, "{fitted:?} vs {beta:?}");
    }
    // Vertices left out of the fit (a hole) do not change it.
    let mut holed = moved.clone();
    let used: Vec<bool> = (0..holed.len()).map(|i| i % 3 != 0).collect();
    for (v, u) in holed.iter_mut().zip(&used) {
        if !u {
            *v += nalgebra::Vector3::new(0.05, 0.0, 0.0);
        }
    }
    let fitted = model.fit_rest_shape(&holed, Some(&used));
    for (a, b) in fitted.iter().zip(&beta) {
        assert!((a - b).abs() < 1e-3, "{fitted:?} vs {beta:?}");
    }
}

#[test]
fn posed_body_keeps_the_rest_body_where_nothing_moves() {
    let model = small_model();
    let beta = model.shape.prior_mean.clone();
    let rest = model.body(&beta, &Pose::rest(model.body.skeleton.len()));
    // Rest pose through the full pipeline (gradients + rebuild) equals the fast path.
    let mut tiny = Pose::rest(model.body.skeleton.len());
    tiny.root_translation.x = 1e-12;
    let slow = model.body(&beta, &tiny);
    let (mean, _) = mean_p99(aligned_errors_mm(&rest.mesh.vertices_f64(), &slow.mesh.vertices_f64()));
    assert!(mean < 0.5, "rest pose through Q: {mean} mm");
    // The standing body stands on y = 0.
    assert!(rest.mesh.bounds().0.y.abs() < 1e-6);
}

#[test]
fn fast_synthesis_matches_gradients_then_rebuild() {
    let model = small_model();
    let k = model.components();
    let sd = |i: usize| model.shape.prior_covariance[i * k + i].sqrt();
    let beta: Vec<f64> = (0..k).map(|i| model.shape.prior_mean[i] + [1.5, -0.8, 0.4][i % 3] * sd(i)).collect();
    let mut pose = Pose::rest(model.body.skeleton.len());
    for (j, a) in pose.axis_angle.iter_mut().enumerate().skip(1) {
        *a = nalgebra::Vector3::new(0.3, -0.2, 0.25) * ((j % 4) as f64 * 0.3);
    }
    let slow = model.rebuild(&model.gradients(&beta, &pose, true));
    let fast = model.posed_vertices(&beta, &pose);
    let (mean, p99) = mean_p99(aligned_errors_mm(&slow, &fast));
    assert!(p99 < 1e-3, "vertex-space blend differs: mean {mean} mm, p99 {p99} mm");
    // And it is a real pose: far from the rest body.
    let rest = model.rebuild(&model.gradients(&beta, &Pose::rest(model.body.skeleton.len()), true));
    assert!(mean_p99(aligned_errors_mm(&rest, &fast)).0 > 10.0);
}

#[test]
fn model_file_round_trips_and_rejects_damage() {
    let model = small_model();
    let bytes = model.to_bytes();
    let back = ScapeModel::from_bytes(&bytes, body()).expect("round trip");
    let beta = model.shape.prior_mean.clone();
    let pose =
        Pose::named("walk", &model.body.skeleton, &model.body.joints(&model.rest_vertices(&beta))).expect("walk");
    let a = model.body(&beta, &pose).mesh.vertices_f64();
    let b = back.body(&beta, &pose).mesh.vertices_f64();
    let worst = a.iter().zip(&b).map(|(x, y)| (x - y).norm()).fold(0.0, f64::max);
    assert!(worst < 2e-4, "quantisation moved a vertex by {worst} m");
    // Truncated, foreign and mismatched files are clear errors.
    let raw = bodyshape_geometry::binio::gunzip(&bytes).expect("gzip");
    let gz = bodyshape_geometry::binio::gzip;
    let err = ScapeModel::from_bytes(&gz(&raw[..raw.len() - 100]), body()).expect_err("truncated");
    assert!(err.to_string().contains("truncated"), "{err}");
    let mut v2 = raw.clone();
    v2[8] = 7;
    assert!(ScapeModel::from_bytes(&gz(&v2), body()).expect_err("version").to_string().contains("version 7"));
    let mut other = body();
    other.template.triangles.swap(0, 1);
    assert!(ScapeModel::from_bytes(&bytes, other).expect_err("mismatch").to_string().contains("does not match"));
}
