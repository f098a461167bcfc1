//! The body's left-right symmetry, on which reading a right-side view as the mirror
//! image of a left-side one rests (`learn_cmd::regression_starts`).

use nalgebra::Vector3;

/// Mirror partner of every template vertex `[V]`: the nearest vertex to its mirror
/// image in the plane x = `plane_x`, with the mean distance (m) of that match.
fn vertex_partners(v: &[Vector3<f64>], plane_x: f64) -> (Vec<usize>, f64) {
    let mut total = 0.0;
    let partners = v
        .iter()
        .map(|p| {
            let m = Vector3::new(2.0 * plane_x - p.x, p.y, p.z);
            let (best, d) = v
                .iter()
                .map(|q| (q - m).norm_squared())
                .enumerate()
                .fold((0, f64::INFINITY), |a, (i, d)| if d < a.1 { (i, d) } else { a });
            total += d.sqrt();
            best
        })
        .collect();
    (partners, total / v.len() as f64)
}

/// Mean distance (m) between `a`'s mirror image in the plane x = `plane_x` and `b`,
/// vertex to partner vertex.
fn mirror_gap(a: &[Vector3<f64>], b: &[Vector3<f64>], partners: &[usize], plane_x: f64) -> f64 {
    let mirror = |p: &Vector3<f64>| Vector3::new(2.0 * plane_x - p.x, p.y, p.z);
    a.iter().zip(partners).map(|(p, &i)| (mirror(p) - b[i]).norm()).sum::<f64>() / a.len() as f64
}

/// Measured: each of the first 10 components at ±2σ is mirror-symmetric to within
/// 0.025 mm (mean, for changes of 4–63 mm), and drawn bodies in their mirrored poses
/// miss the mirror image by 0.2–0.4 mm (the pose deformations' asymmetry).
#[test]
fn the_shape_space_and_the_mirrored_pose_are_left_right_symmetric() {
    let model = bodyshape_testkit::scape();
    let rest = model.rest_vertices(&vec![0.0; model.components()]);
    let plane_x = rest.iter().map(|p| p.x).sum::<f64>() / rest.len() as f64;
    let (partners, template_gap) = vertex_partners(&rest, plane_x);
    assert!(template_gap < 1e-6, "the β = 0 body is not symmetric: {:.2} mm", template_gap * 1e3);
    let k = model.components();
    let base = mirror_gap(&rest, &rest, &partners, plane_x);
    for c in 0..k.min(10) {
        let sd = model.shape.prior_covariance[c * k + c].sqrt();
        for sign in [-2.0, 2.0] {
            let mut beta = vec![0.0; k];
            beta[c] = sign * sd;
            let v = model.rest_vertices(&beta);
            let moved = v.iter().zip(&rest).map(|(a, b)| (a - b).norm()).sum::<f64>() / v.len() as f64;
            // The rebuild anchors one vertex, so a body may shift: mirror it in its own plane.
            let own_plane = v.iter().map(|p| p.x).sum::<f64>() / v.len() as f64;
            let gap = mirror_gap(&v, &v, &partners, own_plane) - base;
            assert!(
                gap < 0.01 * moved + 1e-4,
                "component {c} at {sign}σ: mirror gap {:.2} mm for a {:.1} mm change",
                gap * 1e3,
                moved * 1e3
            );
        }
    }
    // A drawn body in a drawn pose: its mirror image is the same β in the mirrored pose.
    let config = bodyshape_synth::sample::SamplerConfig::default();
    for index in 0..3 {
        let params = bodyshape_synth::sample::draw(model, &config, 5, index);
        let beta = params.beta.clone().expect("a SCAPE body");
        let rest_root = model.body(&beta, &bodyshape_body::Pose::rest(model.body.skeleton.len())).joints[0];
        let mirrored = params.pose.mirrored(&model.body.skeleton, rest_root).expect("partners");
        let a = model.body(&beta, &params.pose).mesh.vertices_f64();
        let b = model.body(&beta, &mirrored).mesh.vertices_f64();
        let gap = mirror_gap(&a, &b, &partners, 0.0);
        assert!(gap < 1e-3, "sample {index}: the mirrored pose misses the mirror image by {:.2} mm", gap * 1e3);
    }
}
