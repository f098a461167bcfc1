//! Skinning on the real body: rest-pose identity, convex weights, candy wrapper.

use bodyshape_body::pose::twist;
use bodyshape_body::{Phenotype, Pose, Skinning};
use bodyshape_measure::{Plane, convex_hull, hull_area, section_points};
use nalgebra::Vector3;

#[test]
fn rest_pose_reproduces_the_template_under_every_skinning() {
    let model = bodyshape_testkit::model();
    for p in
        [Phenotype::default(), Phenotype::average_male(), Phenotype { weight: 0.9, height: 0.2, ..Default::default() }]
    {
        let rest = model.rest_vertices(&p);
        let pose = Pose::rest(model.skeleton.len());
        for method in [Skinning::Rigid, Skinning::Lbs, Skinning::Dqs] {
            let (posed, _) = model.pose_vertices(&rest, &pose, method);
            let worst = rest.iter().zip(&posed).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
            assert!(worst < 1e-9, "{method:?}: {worst:e} m");
        }
    }
}

#[test]
fn skinning_weights_are_convex() {
    let w = &bodyshape_testkit::model().skin;
    assert_eq!(w.vertex_count(), bodyshape_testkit::model().vertex_count());
    for i in 0..w.vertex_count() {
        let sum: f64 = w.of(i).map(|(_, x)| x).sum();
        assert!((sum - 1.0).abs() < 1e-5, "vertex {i}: sum {sum}");
        assert!(w.of(i).all(|(j, x)| x >= 0.0 && j < bodyshape_testkit::model().skeleton.len()));
    }
}

/// Area (m²) of the convex hull of the mesh section with the plane through
/// `point` perpendicular to `axis`, over the given parts, within 6 cm of the point.
fn section_area(mesh: &[Vector3<f64>], tris: &[[u32; 3]], point: Vector3<f64>, axis: Vector3<f64>) -> f64 {
    let mut m = bodyshape_geometry::Mesh { vertices: vec![], triangles: tris.to_vec() };
    m.set_vertices_f64(mesh);
    let plane = Plane::new(point, axis);
    let mut pts = section_points(&m, &plane, |_| true);
    pts.retain(|p| p.norm() < 0.06);
    hull_area(&convex_hull(&pts))
}

#[test]
fn candy_wrapper_lbs_collapses_dqs_does_not() {
    let model = bodyshape_testkit::model();
    let rest = model.rest_vertices(&Phenotype::default());
    let joints = model.joints(&rest);
    let elbow = model.skeleton.index("elbow_l").expect("elbow_l");
    let wrist = model.skeleton.index("wrist_l").expect("wrist_l");
    let axis = (joints[wrist] - joints[elbow]).normalize();
    // The wrist section: where skinning blends forearm and hand half and half.
    let blended: Vec<usize> = (0..rest.len())
        .filter(|&i| {
            let w: f64 = model.skin.of(i).filter(|&(j, _)| j == wrist).map(|x| x.1).sum();
            (0.35..0.65).contains(&w) && (rest[i] - joints[wrist]).norm() < 0.08
        })
        .collect();
    assert!(!blended.is_empty(), "no blended vertices at the wrist");
    let along = blended.iter().map(|&i| (rest[i] - joints[elbow]).dot(&axis)).sum::<f64>() / blended.len() as f64;
    let point = joints[elbow] + axis * along;

    let mut pose = Pose::rest(model.skeleton.len());
    pose.rotate(wrist, twist(&joints, elbow, wrist, std::f64::consts::PI));
    let tris = &model.template.triangles;
    let area_rest = section_area(&rest, tris, point, axis);
    let (lbs, _) = model.pose_vertices(&rest, &pose, Skinning::Lbs);
    let (dqs, _) = model.pose_vertices(&rest, &pose, Skinning::Dqs);
    let area_lbs = section_area(&lbs, tris, point, axis);
    let area_dqs = section_area(&dqs, tris, point, axis);
    assert!(area_rest > 5e-4, "wrist section {area_rest} m²");
    let lbs_shrink = 1.0 - area_lbs / area_rest;
    let dqs_change = (area_dqs / area_rest - 1.0).abs();
    eprintln!(
        "wrist section: rest {area_rest:.6} m², LBS {area_lbs:.6} (shrink {lbs_shrink:.2}), DQS {area_dqs:.6} (change {dqs_change:.3})"
    );
    assert!(lbs_shrink > 0.5, "LBS shrank the wrist by only {:.0}%", lbs_shrink * 100.0);
    assert!(dqs_change < 0.10, "DQS changed the wrist by {:.0}%", dqs_change * 100.0);
}
