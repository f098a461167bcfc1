//! Chest, waist and hip girths of meshes in other topologies, from their shape alone
//! (`measure::shape_girths`), against the landmark girths of the same bodies.

use bodyshape_geometry::Mesh;
use bodyshape_measure::measure_body;
use bodyshape_measure::shape_girths::{shape_girths, waist_fraction};

/// The same surface in another topology: every triangle split into three at its
/// centroid (new vertices, new triangles, the triangles' order reversed).
fn split_at_centroids(mesh: &Mesh) -> Mesh {
    let mut v = mesh.vertices_f64();
    let mut triangles = Vec::with_capacity(3 * mesh.triangles.len());
    for t in (0..mesh.triangles.len()).rev() {
        let [a, b, c] = mesh.triangles[t];
        let m = v.len() as u32;
        v.push(mesh.corners(t).iter().sum::<nalgebra::Vector3<f64>>() / 3.0);
        triangles.extend([[a, b, m], [b, c, m], [c, a, m]]);
    }
    let mut out = Mesh { vertices: Vec::new(), triangles };
    out.set_vertices_f64(&v);
    out
}

/// On 30 drawn bodies in the measurement pose, retriangulated, against the landmark
/// girths of the same bodies in the model's topology (`measure_body`), measured: mean
/// absolute differences chest 4.2, waist 8.0, hip 0.6 mm. Chest and waist differ by
/// definition, not by noise: the landmarks are template vertices carried to every body,
/// the shape levels are found on each (a flat chest's most anterior point can lie 4 cm
/// below the template's bust vertex; the waist level is the template's fraction of
/// hip → bust, the bodies' own fractions spread over 0.65–0.77).
#[test]
fn girths_of_another_topology_follow_the_landmark_girths() {
    let scape = bodyshape_testkit::scape();
    let config = bodyshape_synth::sample::SamplerConfig::default();
    let model = &scape.body;
    let joints = model.joints(&model.template.vertices_f64());
    let a_pose = bodyshape_body::Pose::named("a-pose", &model.skeleton, &joints).expect("a-pose");
    let template = model.body(&bodyshape_body::Phenotype::default(), &a_pose, bodyshape_body::Skinning::Dqs);
    let fraction = waist_fraction(model, &template.mesh.vertices_f64()).expect("the template's landmarks");
    let (mut chest, mut waist, mut hip) = (Vec::new(), Vec::new(), Vec::new());
    for index in 0..30 {
        let params = bodyshape_synth::sample::draw(scape, &config, 77, index);
        let body = bodyshape_synth::sample::standard_body(scape, &params).mesh;
        let landmarks = measure_body(&body, model, 0.985).expect("measured");
        let other = split_at_centroids(&body);
        let g = shape_girths(&other, fraction).expect("a standing body");
        // The same surface in either topology gives the same shape girths.
        let same = shape_girths(&body, fraction).expect("a standing body");
        for (a, b) in [(g.chest_m, same.chest_m), (g.waist_m, same.waist_m), (g.hip_m, same.hip_m)] {
            assert!((a - b).abs() < 1e-6, "body {index}: {g:?} against {same:?}");
        }
        let m = measure_body(&other, model, 0.985).expect("measured");
        assert_eq!((m.chest_circ_m, m.waist_circ_m, m.hip_circ_m), (Some(g.chest_m), Some(g.waist_m), Some(g.hip_m)));
        assert!(m.warnings.iter().any(|w| w.contains("from its shape alone")), "{:?}", m.warnings);
        assert!(m.neck_circ_m.is_none() && m.inseam_m.is_none());
        let q = |x: Option<f64>| x.expect("landmark girth");
        chest.push(g.chest_m - q(landmarks.chest_circ_m));
        waist.push(g.waist_m - q(landmarks.waist_circ_m));
        hip.push(g.hip_m - q(landmarks.hip_circ_m));
    }
    let mae = |d: &[f64]| d.iter().map(|x| x.abs()).sum::<f64>() / d.len() as f64;
    let (c, w, h) = (mae(&chest), mae(&waist), mae(&hip));
    assert!(
        c < 0.008 && w < 0.012 && h < 0.002,
        "MAE chest {:.1}, waist {:.1}, hip {:.1} mm",
        c * 1e3,
        w * 1e3,
        h * 1e3
    );
}

/// The template in the named poses, retriangulated: the T-pose's arms join the torso
/// loop at the shoulders (4.3 times the hips' width there), which must not be taken for
/// the bust. Measured against the landmark girths: chest within 2 mm in all four,
/// waist within 5 mm, hip within 1 mm standing (the walk's stride moves it 22 mm).
#[test]
fn arms_raised_or_down_stay_out_of_the_chest() {
    let model = &bodyshape_testkit::scape().body;
    let joints = model.joints(&model.template.vertices_f64());
    for pose in ["a-pose", "rest", "t-pose", "walk"] {
        let p = bodyshape_body::Pose::named(pose, &model.skeleton, &joints).expect("pose");
        let body = model.body(&bodyshape_body::Phenotype::default(), &p, bodyshape_body::Skinning::Dqs).mesh;
        let landmarks = measure_body(&body, model, 0.985).expect("measured");
        let g = shape_girths(&split_at_centroids(&body), 0.68).expect("a standing body");
        let off = |a: f64, b: Option<f64>| (a - b.expect("landmark girth")).abs();
        assert!(off(g.chest_m, landmarks.chest_circ_m) < 0.003, "{pose}: {g:?} against {landmarks:?}");
        assert!(off(g.waist_m, landmarks.waist_circ_m) < 0.006, "{pose}: {g:?} against {landmarks:?}");
        if pose != "walk" {
            assert!(off(g.hip_m, landmarks.hip_circ_m) < 0.002, "{pose}: {g:?} against {landmarks:?}");
        }
    }
}
