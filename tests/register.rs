//! Registration end to end: synthetic scans with known truth through the library and
//! the `register` / `synth --render scan` commands, and the bad inputs they refuse.

mod common;

use bodyshape_body::{Pose, Skinning};
use bodyshape_register::{Marker, Options, Scan};
use bodyshape_synth::scan::{ScanConfig, scan};
use common::{assert_bad_input, bodyshape, scratch, stderr};
use nalgebra::Vector3;
use rand::SeedableRng;

/// A MakeHuman body (a phenotype unlike the template's average) in a measurement-like
/// pose, scanned with the default scanner; one patch on the back is cut out.
fn scanned_body() -> (Vec<Vector3<f64>>, Scan, Vec<Marker>, Vector3<f64>) {
    let body = common::model();
    let phenotype = bodyshape_body::Phenotype::parse("gender=0.2,weight=0.75,height=0.7,age=0.6").expect("phenotype");
    let rest = body.rest_vertices(&phenotype);
    let joints = body.joints(&rest);
    let mut pose = Pose::named("a-pose", &body.skeleton, &joints).expect("a-pose");
    pose.axis_angle[1] = Vector3::new(0.05, 0.1, 0.0);
    let truth = body.body(&phenotype, &pose, Skinning::Dqs).mesh;
    let markers = bodyshape_body::landmarks::marker_vertices(body, 40);
    let config = ScanConfig { cutouts: (0, 0), ..ScanConfig::default() };
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let mut s = scan(&truth, &markers, &config, &mut rng);
    // A hole on the lower back: every point within 6 cm of one back vertex removed.
    let v = truth.vertices_f64();
    let centre = v
        .iter()
        .filter(|p| (p.y - 1.1).abs() < 0.02 && p.x.abs() < 0.03)
        .min_by(|a, b| a.z.total_cmp(&b.z))
        .copied()
        .expect("back");
    let keep: Vec<bool> = s.points.iter().map(|p| (p - centre).norm() > 0.06).collect();
    let (points, normals): (Vec<_>, Vec<_>) =
        s.points.iter().zip(&s.normals).zip(&keep).filter(|(_, k)| **k).map(|((p, n), _)| (*p, *n)).unzip();
    s.points = points;
    s.normals = normals;
    let markers = s.markers.iter().map(|&(vertex, point)| Marker { vertex, point }).collect();
    (v, scan_of(&s.points, &s.normals), markers, centre)
}

/// A checked scan of points and their normals (m).
fn scan_of(points: &[Vector3<f64>], normals: &[Vector3<f64>]) -> Scan {
    let f32s = |p: &Vector3<f64>| [p.x as f32, p.y as f32, p.z as f32];
    let cloud = bodyshape_geometry::PointCloud {
        points: points.iter().map(f32s).collect(),
        normals: Some(normals.iter().map(f32s).collect()),
        triangles: Vec::new(),
    };
    Scan::new(&cloud).expect("scan")
}

#[test]
fn a_noisy_scan_with_holes_registers_to_the_truth() {
    let body = common::model();
    let (truth, scan, markers, hole) = scanned_body();
    let template = bodyshape_scape::model::scape_template(body);
    let reg = bodyshape_register::register(body, &template, &scan, &markers, &Options::default(), &mut |_| {})
        .expect("registers");
    let acc = bodyshape_register::evaluate(&reg, &truth, &body.template.triangles);
    assert!(acc.mean_mm < 5.0, "{acc:?}");
    assert!(acc.filled_mean_mm < 8.0, "{acc:?}");
    assert_eq!(acc.folded_triangles, 0, "{acc:?}");
    // The vertices inside the cut-out had no data; the template filled them, close to the truth.
    let inside: Vec<usize> = (0..truth.len()).filter(|&i| (truth[i] - hole).norm() < 0.045).collect();
    assert!(inside.len() >= 6, "{} vertices inside the hole", inside.len());
    assert!(inside.iter().all(|&i| reg.filled[i]), "a vertex inside the hole got data");
    let hole_error = inside.iter().map(|&i| (reg.vertices[i] - truth[i]).norm()).sum::<f64>() / inside.len() as f64;
    assert!(hole_error < 0.008, "hole filled {:.1} mm off", hole_error * 1e3);
    // Without the articulated start (a similarity only), the same scan registers worse.
    let plain = Options { articulated: false, ..Options::default() };
    let reg2 = bodyshape_register::register(body, &template, &scan, &markers, &plain, &mut |_| {}).expect("registers");
    let acc2 = bodyshape_register::evaluate(&reg2, &truth, &body.template.triangles);
    assert!(acc2.mean_mm > acc.mean_mm, "{acc2:?} vs {acc:?}");
    // The template start (per-part scales, no phenotype) slides along the surface:
    // markers and point-to-plane data cannot say where a vertex sits on smooth skin.
    let template_start = Options::template_start();
    let reg3 = bodyshape_register::register(body, &template, &scan, &markers, &template_start, &mut |_| {})
        .expect("registers");
    let acc3 = bodyshape_register::evaluate(&reg3, &truth, &body.template.triangles);
    assert!(acc.mean_mm < 0.7 * acc3.mean_mm, "phenotype start {acc:?} vs template start {acc3:?}");
}

/// A similarity transform: scale, rotation, translation (m).
type Similarity = (f64, nalgebra::Matrix3<f64>, Vector3<f64>);

/// The template's rest vertices `[V]` (m) and the marker similarity that places them
/// on `markers` (scale, rotation, translation): the articulated start's inputs.
fn template_on_markers(markers: &[Marker]) -> (Vec<Vector3<f64>>, Similarity) {
    let rest = bodyshape_scape::model::scape_template(common::model()).vertices_f64();
    let from: Vec<Vector3<f64>> = markers.iter().map(|m| rest[m.vertex as usize]).collect();
    let to: Vec<Vector3<f64>> = markers.iter().map(|m| m.point).collect();
    let similarity = bodyshape_register::nicp::similarity(&from, &to).expect("similarity");
    (rest, similarity)
}

/// The default body model's MakeHuman body of `phenotype` in the rest pose (DQS).
fn rest_body(phenotype: &str) -> bodyshape_geometry::Mesh {
    let body = common::model();
    let phenotype = bodyshape_body::Phenotype::parse(phenotype).expect("phenotype");
    body.body(&phenotype, &Pose::rest(body.skeleton.len()), Skinning::Dqs).mesh
}

/// The phenotype start on exact data (the true mesh's vertices and normals as the scan,
/// markers without noise) finds the body's MakeHuman phenotype, and with it every
/// vertex; the template start, with only per-part scales, cannot.
#[test]
fn the_phenotype_start_finds_a_makehuman_body_on_exact_data() {
    use bodyshape_register::articulated::{StartShape, pose_to_scan};
    let body = common::model();
    let truth = rest_body("gender=0.2,weight=0.75,height=0.6,age=0.6,muscle=0.3");
    let v = truth.vertices_f64();
    let normals = bodyshape_register::scan::vertex_normals(&v, &truth.triangles);
    let scan = scan_of(&v, &normals);
    let markers: Vec<Marker> = bodyshape_body::landmarks::marker_vertices(body, 40)
        .into_iter()
        .map(|vertex| Marker { vertex, point: v[vertex as usize] })
        .collect();
    let (rest, similarity) = template_on_markers(&markers);
    let mean_mm =
        |x: &[Vector3<f64>]| x.iter().zip(&v).map(|(a, b)| (a - b).norm()).sum::<f64>() / v.len() as f64 * 1e3;
    let fit = |shape| pose_to_scan(body, &rest, &truth.triangles, &markers, Some(&scan), similarity, shape);
    let phenotype_start = fit(StartShape::Phenotype);
    let template_start = fit(StartShape::Template);
    let (e_phenotype, e_template) = (mean_mm(&phenotype_start.vertices), mean_mm(&template_start.vertices));
    let found = phenotype_start.phenotype.expect("a fitted phenotype");
    assert!(e_phenotype < 0.5, "phenotype start {e_phenotype:.2} mm off ({found})");
    assert!(e_template > 2.0, "template start {e_template:.2} mm off");
    assert!((found.gender - 0.2).abs() < 0.05 && (found.weight - 0.75).abs() < 0.05, "{found}");
    assert!(template_start.phenotype.is_none());
}

/// A thin man without muscle, scanned with noise and holes: MakeHuman's muscle and
/// weight targets trade off, and from the default phenotype alone the fit ends at
/// weight 0 and high muscle. The phenotype starts find him.
#[test]
fn a_thin_body_without_muscle_is_not_taken_for_a_muscular_one() {
    use bodyshape_register::articulated::{StartShape, pose_to_scan};
    let body = common::model();
    let truth = rest_body("gender=0.8,muscle=0.05,weight=0.15,height=0.6,age=0.7");
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let s = scan(&truth, &bodyshape_body::landmarks::marker_vertices(body, 40), &ScanConfig::default(), &mut rng);
    let scan = scan_of(&s.points, &s.normals);
    let markers: Vec<Marker> = s.markers.iter().map(|&(vertex, point)| Marker { vertex, point }).collect();
    let (rest, similarity) = template_on_markers(&markers);
    let start = pose_to_scan(body, &rest, &truth.triangles, &markers, Some(&scan), similarity, StartShape::Phenotype);
    let found = start.phenotype.expect("a fitted phenotype");
    assert!(found.muscle < 0.25 && (found.weight - 0.15).abs() < 0.1, "{found}");
    assert!(start.marker_rms_m < 0.006, "markers {:.1} mm RMS ({found})", start.marker_rms_m * 1e3);
}

/// A SCAPE body drawn from the default model's prior is not a MakeHuman phenotype:
/// the phenotype start comes only so close, the free-form stages take up the rest, and
/// the registration comes within the issue's 5 mm.
#[test]
fn a_body_off_the_macro_family_registers() {
    use bodyshape_synth::sample::{self, SamplerConfig, ShapeSource};
    let model = common::scape();
    let body = &model.body;
    let config = SamplerConfig { shape: ShapeSource::Pca, ..SamplerConfig::default() };
    let params = sample::draw(model, &config, 4242, 0);
    let truth = sample::body(model, &params).mesh;
    let v = truth.vertices_f64();
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let s = scan(&truth, &bodyshape_body::landmarks::marker_vertices(body, 40), &ScanConfig::default(), &mut rng);
    let scan = scan_of(&s.points, &s.normals);
    let markers: Vec<Marker> = s.markers.iter().map(|&(vertex, point)| Marker { vertex, point }).collect();
    let template = bodyshape_scape::model::scape_template(body);
    let start_only = Options { stages: Vec::new(), ..Options::default() };
    let start =
        bodyshape_register::register(body, &template, &scan, &markers, &start_only, &mut |_| {}).expect("registers");
    let reg = bodyshape_register::register(body, &template, &scan, &markers, &Options::default(), &mut |_| {})
        .expect("registers");
    let e_start = bodyshape_register::evaluate(&start, &v, &truth.triangles);
    let e_final = bodyshape_register::evaluate(&reg, &v, &truth.triangles);
    assert!(e_final.mean_mm < 5.0, "{e_final:?}");
    // Since the samples stand on the floor the phenotype start no longer
    // pays for the truth's feet sunk into it: it comes within 1.70 mm here, the stages
    // to 1.58 mm (1.36 mm in the filled holes). Before, the start was further off and
    // this asked for 15%.
    assert!(e_final.mean_mm < 0.95 * e_start.mean_mm, "stages {e_final:?} vs start alone {e_start:?}");
    assert_eq!(e_final.folded_triangles, 0, "{e_final:?}");
}

#[test]
fn synth_scan_then_register_from_the_command_line() {
    let dir = scratch("register");
    let out = dir.join("scans");
    let o = bodyshape(&["synth", "--n", "1", "--seed", "5", "--render", "scan", "--out", out.to_str().expect("utf8")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let sample = out.join("000000");
    for f in ["scan.ply", "markers.json", "mesh.obj", "truth.json"] {
        assert!(sample.join(f).exists(), "{f} missing");
    }
    let list: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("examples.json")).expect("list")).expect("json");
    assert_eq!(list["shape"][0]["scan"], "000000/scan.ply");
    let reg = dir.join("registered.obj");
    let arg = |p: &std::path::Path| p.to_str().expect("utf8").to_string();
    let o = bodyshape(&[
        "register",
        &arg(&sample.join("scan.ply")),
        "--markers",
        &arg(&sample.join("markers.json")),
        "--out",
        &arg(&reg),
        "--truth",
        &arg(&sample.join("mesh.obj")),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!(r["accuracy"]["mean_mm"].as_f64().expect("mean") < 6.0, "{r}");
    assert_eq!(r["accuracy"]["folded_triangles"], 0, "{r}");
    let mesh = bodyshape_geometry::obj::parse(&std::fs::read_to_string(&reg).expect("obj")).expect("mesh");
    assert_eq!(mesh.triangles, common::model().template.triangles);

    // Bad inputs: one line naming the file and the problem, exit 2, nothing written.
    let bad = dir.join("bad.obj");
    let register = |scan: &std::path::Path, markers: &std::path::Path| {
        bodyshape(&["register", &arg(scan), "--markers", &arg(markers), "--out", &arg(&bad)])
    };
    let markers = sample.join("markers.json");
    let empty = dir.join("empty.ply");
    std::fs::write(
        &empty,
        "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
    )
    .expect("write");
    assert_bad_input(&register(&empty, &markers), &["empty.ply", "0 points"], Some(&bad));
    let ply = std::fs::read(sample.join("scan.ply")).expect("ply");
    let header_end = ply.windows(11).position(|w| w == b"end_header\n").expect("header") + 11;
    let mut nan = ply.clone();
    nan[header_end + 4..header_end + 8].copy_from_slice(&f32::NAN.to_le_bytes());
    let nan_path = dir.join("nan.ply");
    std::fs::write(&nan_path, &nan).expect("write");
    assert_bad_input(&register(&nan_path, &markers), &["nan.ply", "non-finite"], Some(&bad));
    // The same scan in millimetres.
    let mut mm = ply.clone();
    for k in 0..(ply.len() - header_end) / 24 {
        for c in 0..3 {
            let at = header_end + 24 * k + 4 * c;
            let v = f32::from_le_bytes([mm[at], mm[at + 1], mm[at + 2], mm[at + 3]]) * 1000.0;
            mm[at..at + 4].copy_from_slice(&v.to_le_bytes());
        }
    }
    let mm_path = dir.join("mm.ply");
    std::fs::write(&mm_path, &mm).expect("write");
    assert_bad_input(&register(&mm_path, &markers), &["mm.ply", "millimetres"], Some(&bad));
    let truncated = dir.join("truncated.ply");
    std::fs::write(&truncated, &ply[..ply.len() / 2]).expect("write");
    assert_bad_input(&register(&truncated, &markers), &["truncated.ply", "file ends before"], Some(&bad));
    let unknown = dir.join("unknown.json");
    std::fs::write(&unknown, r#"{"markers": [{"landmark": "left_ear_lobe", "point": [0, 1, 0]}]}"#).expect("write");
    assert_bad_input(
        &register(&sample.join("scan.ply"), &unknown),
        &["unknown.json", "unknown landmark 'left_ear_lobe'"],
        Some(&bad),
    );
    let broken = dir.join("broken.json");
    std::fs::write(&broken, "{\"markers\": [").expect("write");
    assert_bad_input(&register(&sample.join("scan.ply"), &broken), &["broken.json", "not valid JSON"], Some(&bad));
    let few = dir.join("few.json");
    std::fs::write(&few, r#"{"markers": [{"vertex": 1, "point": [0, 1, 0]}, {"vertex": 2, "point": [0, 1.1, 0]}]}"#)
        .expect("write");
    assert_bad_input(&register(&sample.join("scan.ply"), &few), &["few.json", "at least 4"], Some(&bad));
}
