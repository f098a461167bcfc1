//! End-to-end: the `bodyshape` binary's body / measure commands and their errors.

mod common;

use common::{assert_bad_input, bodyshape, scratch, stderr};
use std::path::{Path, PathBuf};
use std::process::Output;

/// Runs `bodyshape` and asserts success.
fn run_ok(args: &[&str]) -> Output {
    let o = bodyshape(args);
    assert!(o.status.success(), "{}", stderr(&o));
    o
}

/// `bodyshape measure MESH --json`, parsed.
fn measure_json(mesh: &Path) -> serde_json::Value {
    let o = run_ok(&["measure", mesh.to_str().expect("utf8"), "--json"]);
    serde_json::from_slice(&o.stdout).expect("json")
}

#[test]
fn average_male_and_female_measure_plausibly() {
    let dir = scratch("avg");
    for (gender, h_range, m_range) in [("1", (1.65, 1.85), (50.0, 90.0)), ("0", (1.50, 1.70), (40.0, 75.0))] {
        let out = dir.join(format!("g{gender}.obj"));
        let phenotype = format!("gender={gender}");
        run_ok(&[
            "body",
            "--phenotype",
            &phenotype,
            "--pose",
            "a-pose",
            "--skinning",
            "dqs",
            "--out",
            out.to_str().expect("utf8"),
        ]);
        let m = measure_json(&out);
        for key in [
            "height_m",
            "volume_l",
            "mass_kg",
            "density_kg_per_l",
            "chest_circ_m",
            "waist_circ_m",
            "hip_circ_m",
            "neck_circ_m",
            "upper_arm_circ_m",
            "thigh_circ_m",
            "inseam_m",
            "shoulder_breadth_m",
            "arm_length_m",
        ] {
            assert!(m[key].as_f64().is_some(), "{key} missing in {m}");
        }
        let h = m["height_m"].as_f64().expect("h");
        let mass = m["mass_kg"].as_f64().expect("m");
        assert!(h > h_range.0 && h < h_range.1, "height {h}");
        assert!(mass > m_range.0 && mass < m_range.1, "mass {mass}");
        assert_eq!(m["density_kg_per_l"].as_f64(), Some(0.985));
        let (chest, waist, hip) = (
            m["chest_circ_m"].as_f64().expect("c"),
            m["waist_circ_m"].as_f64().expect("w"),
            m["hip_circ_m"].as_f64().expect("h"),
        );
        assert!(chest > 0.7 && chest < 1.2 && waist > 0.55 && waist < 1.1 && hip > 0.75 && hip < 1.2, "{m}");
        assert!(m["inseam_m"].as_f64().expect("i") > 0.35 * h && m["inseam_m"].as_f64().expect("i") < 0.55 * h);
    }
}

#[test]
fn body_rejects_bad_parameters_without_output() {
    let dir = scratch("badbody");
    let out = dir.join("b.obj");
    let o = out.to_str().expect("utf8");
    assert_bad_input(
        &bodyshape(&["body", "--phenotype", "girth=0.5", "--out", o]),
        &["--phenotype", "girth"],
        Some(&out),
    );
    assert_bad_input(
        &bodyshape(&["body", "--phenotype", "weight=1.5", "--out", o]),
        &["weight", "out of range"],
        Some(&out),
    );
    assert_bad_input(&bodyshape(&["body", "--phenotype", "weight=NaN", "--out", o]), &["weight"], Some(&out));
    assert_bad_input(&bodyshape(&["body", "--pose", "cartwheel", "--out", o]), &["--pose", "cartwheel"], Some(&out));
    assert_bad_input(&bodyshape(&["body", "--skinning", "magic", "--out", o]), &["--skinning", "magic"], Some(&out));
    let txt = dir.join("b.txt");
    assert_bad_input(&bodyshape(&["body", "--out", txt.to_str().expect("utf8")]), &["b.txt", ".obj"], Some(&txt));
}

#[test]
fn options_that_need_refinement_are_refused_without_it() {
    let dir = scratch("norefine");
    let out = dir.join("out");
    let o = out.to_str().expect("utf8");
    for extra in [["--mask-offset", "fit"], ["--photo-terms", "--allow-poor-fit"]] {
        let mut args = vec!["estimate", "--front", "front.png", "--out", o, "--no-refine"];
        args.extend(extra);
        assert_usage_error(&bodyshape(&args), &["--no-refine", extra[0]]);
        assert!(!out.exists(), "output written for {extra:?}");
    }
    for flag in
        [&["--mask-offset", "off"][..], &["--refine-perturbed"], &["--pyramid-levels", "2"], &["--dump-views", "d"]]
    {
        let mut args = vec!["eval", "--n", "1"];
        args.extend(flag);
        assert_usage_error(&bodyshape(&args), &["--refine"]);
    }
}

/// A command-line usage error: exit 2, `error:` first, naming every needle.
fn assert_usage_error(o: &Output, needles: &[&str]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "exit code for: {err}");
    assert!(err.starts_with("error:"), "{err}");
    for n in needles {
        assert!(err.contains(n), "'{n}' missing from: {err}");
    }
}

#[test]
fn measure_rejects_bad_meshes_naming_the_file() {
    let dir = scratch("badmesh");
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).expect("write");
        p
    };
    let quad = write("quad.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n");
    let nan = write("nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
    let open = write("open.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\n");
    let garbage = write("garbage.obj", "v 0 0 zero\n");
    let s = |p: &PathBuf| p.to_str().expect("utf8").to_string();
    assert_bad_input(&bodyshape(&["measure", &s(&quad)]), &["quad.obj", "only triangles"], None);
    assert_bad_input(&bodyshape(&["measure", &s(&nan)]), &["nan.obj", "not finite"], None);
    assert_bad_input(&bodyshape(&["measure", &s(&open)]), &["open.obj", "closed"], None);
    assert_bad_input(&bodyshape(&["measure", &s(&garbage)]), &["garbage.obj", "line 1"], None);
    assert_bad_input(&bodyshape(&["measure", "/nonexistent/body.obj"]), &["/nonexistent/body.obj"], None);
    // A closed mesh in another topology: volume and height, with a warning.
    let tet = write("tet.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
    let o = bodyshape(&["measure", &s(&tet), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!((m["volume_l"].as_f64().expect("v") - 1000.0 / 6.0).abs() < 1e-6);
    assert!(m["warnings"][0].as_str().expect("warning").contains("topology"));
    // Closed, but not a body standing y up in meters: lying along z (a z-up file), in
    // millimetres, a speck. The same shape scaled to a person's size in meters measures.
    let tet_sized = |name: &str, (x, y, z): (f64, f64, f64)| {
        write(name, &format!("v 0 0 0\nv {x} 0 0\nv 0 {y} 0\nv 0 0 {z}\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"))
    };
    let upright = tet_sized("upright.obj", (0.4, 1.7, 0.3));
    assert!(bodyshape(&["measure", &s(&upright)]).status.success());
    let z_up = tet_sized("z_up.obj", (0.4, 0.3, 1.7));
    assert_bad_input(&bodyshape(&["measure", &s(&z_up)]), &["z_up.obj", "along z", "(x, z, −y)"], None);
    let mm = tet_sized("mm.obj", (400.0, 1700.0, 300.0));
    assert_bad_input(&bodyshape(&["measure", &s(&mm)]), &["mm.obj", "millimetres", "1000"], None);
    let speck = tet_sized("speck.obj", (0.04, 0.17, 0.03));
    assert_bad_input(&bodyshape(&["measure", &s(&speck)]), &["speck.obj", "not a person in meters"], None);
}

#[test]
fn model_sample_hits_height_and_mass() {
    let dir = scratch("sample");
    for (h, m, g) in [("1.80", "85", "male"), ("1.62", "58", "female")] {
        let out = dir.join(format!("s{g}.obj"));
        run_ok(&["model", "sample", "--height", h, "--mass", m, "--gender", g, "--out", out.to_str().expect("utf8")]);
        let v = measure_json(&out);
        let (hm, mm) = (v["height_m"].as_f64().expect("h"), v["mass_kg"].as_f64().expect("m"));
        let (ht, mt): (f64, f64) = (h.parse().expect("h"), m.parse().expect("m"));
        assert!((hm - ht).abs() <= 0.01, "height {hm} for {ht}");
        assert!((mm - mt).abs() <= 1.5, "mass {mm} for {mt}");
    }
    let out = dir.join("bad.obj");
    let o = out.to_str().expect("utf8");
    assert_bad_input(
        &bodyshape(&["model", "sample", "--height", "3.1", "--mass", "80", "--gender", "male", "--out", o]),
        &["--height", "range"],
        Some(&out),
    );
    assert_bad_input(
        &bodyshape(&["model", "sample", "--height", "1.7", "--mass", "80", "--gender", "robot", "--out", o]),
        &["--gender", "robot"],
        Some(&out),
    );
}

#[test]
fn model_build_learns_from_a_folder_of_scans() {
    let dir = scratch("scans");
    let mesh = |name: &str, phenotype: &str, pose: &str| {
        let p = dir.join(name);
        let o = bodyshape(&["body", "--phenotype", phenotype, "--pose", pose, "--out", p.to_str().expect("utf8")]);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    mesh("p0.obj", "", "walk");
    mesh("p1.obj", "", "sit");
    mesh("s0.obj", "gender=0,weight=0.3", "rest");
    mesh("s1.obj", "gender=1,weight=0.8", "rest");
    mesh("s2.obj", "gender=1,height=0.65", "rest");
    let list = r#"{"pose": ["p0.obj", "p1.obj"], "shape": [{"mesh": "s0.obj", "gender": 0.0}, {"mesh": "s1.obj", "gender": 1.0}, {"mesh": "s2.obj", "gender": 1.0}]}"#;
    std::fs::write(dir.join("examples.json"), list).expect("write");
    let out = dir.join("m.bsm.gz");
    let o = bodyshape(&[
        "model",
        "build",
        "--from-scans",
        dir.to_str().expect("utf8"),
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = bodyshape(&[
        "model",
        "eval",
        "--model",
        out.to_str().expect("utf8"),
        "--poses",
        "2",
        "--bodies",
        "2",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!(r["template_max_mm"].as_f64().expect("t") < 0.1, "{r}");
    // A broken list is a clear error naming the file.
    std::fs::write(
        dir.join("examples.json"),
        r#"{"pose": ["p0.obj"], "shape": [{"mesh": "missing.obj", "gender": 0.0}, {"mesh": "s1.obj", "gender": 1.0}]}"#,
    )
    .expect("write");
    let out2 = dir.join("m2.bsm.gz");
    let build_out2 = || {
        bodyshape(&[
            "model",
            "build",
            "--from-scans",
            dir.to_str().expect("utf8"),
            "--out",
            out2.to_str().expect("utf8"),
        ])
    };
    assert_bad_input(&build_out2(), &["missing.obj"], Some(&out2));
    std::fs::write(dir.join("examples.json"), "{not json").expect("write");
    assert_bad_input(&build_out2(), &["examples.json", "JSON"], Some(&out2));
}

#[test]
fn train_and_eval_produce_the_table() {
    let dir = scratch("train");
    let out = dir.join("r.bsr.gz");
    // 100 random Fourier features instead of 1000: the kernel and mixture rows train in
    // a fifth of the time, and the table's shape is what is checked here.
    let o = bodyshape(&["train", "--n", "60", "--seed", "4", "--fourier", "100", "--out", out.to_str().expect("utf8")]);
    assert!(o.status.success(), "{}", stderr(&o));
    let model = out.to_str().expect("utf8");
    // `bodyshape eval --model <out> --json <extra>`, parsed.
    let eval = |extra: &[&str]| -> serde_json::Value {
        let o = bodyshape(&[&["eval", "--model", model, "--json"], extra].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice(&o.stdout).expect("json")
    };
    let v = eval(&["--n", "4"]);
    let rows = v["rows"].as_array().expect("rows");
    // Three regressors and two baselines for each of the two view settings; moe (and
    // the baselines) for the same two settings with the known height.
    let methods: Vec<&str> = rows.iter().filter_map(|r| r["method"].as_str()).collect();
    assert_eq!(methods.len(), 16, "{methods:?}");
    for (m, count) in [("ridge", 2), ("kernel", 2), ("moe", 4), ("mean-body", 4), ("height-mass-linear", 4)] {
        assert_eq!(methods.iter().filter(|x| **x == m).count(), count, "{m} in {methods:?}");
    }
    // A known height is met by the conditioned estimate.
    for r in rows.iter().filter(|r| r["known_inputs"][0] == "height" && r["method"] == "moe") {
        assert!(r["height_mm"]["mean"].as_f64().expect("height") < 0.5, "{r}");
    }
    for r in rows {
        for k in
            ["vertex_mm", "height_mm", "chest_mm", "waist_mm", "hip_mm", "volume_pct", "mass_kg", "pose_deg", "yaw_deg"]
        {
            assert!(r[k]["mean"].as_f64().is_some_and(|x| x.is_finite() && x >= 0.0), "{k} in {r}");
        }
        assert_eq!(r["refined"], false);
        // The pose error per joint averages to the row's: each case's is the mean
        // over the same varied joints.
        let by_joint = r["pose_deg_by_joint"].as_object().expect("pose_deg_by_joint");
        assert!(by_joint.contains_key("elbow_l") && by_joint.contains_key("neck"), "{by_joint:?}");
        let mean = by_joint.values().filter_map(serde_json::Value::as_f64).sum::<f64>() / by_joint.len() as f64;
        let pose = r["pose_deg"]["mean"].as_f64().expect("pose");
        assert!((mean - pose).abs() < 2e-3, "per-joint mean {mean} against pose_deg {pose}");
    }
    let o =
        bodyshape(&["train", "--n", "60", "--principal", "0", "--out", dir.join("p0.bsr.gz").to_str().expect("utf8")]);
    assert_bad_input(&o, &["--principal"], Some(&dir.join("p0.bsr.gz")));
    for (extra, needle) in [
        (&["--clean", "--mask-bias", "1"][..], "--clean"),
        (&["--mask-noise", "9"][..], "--mask-noise"),
        (&["--mask-bias", "-5"][..], "--mask-bias"),
        (&["--input", "photo", "--mask-noise", "2"][..], "apply to masks"),
        (&["--jpeg-quality", "90"][..], "needs --input photo"),
        (&["--input", "photo", "--jpeg-quality", "0"][..], "--jpeg-quality"),
    ] {
        let o = bodyshape(&[&["eval", "--n", "2", "--model", model], extra].concat());
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "'{needle}' missing from: {}", stderr(&o));
    }
    // The ridge regressor beats the mean body on vertex error even from 60 samples.
    let vertex =
        |m: &str| rows.iter().find(|r| r["method"] == m).and_then(|r| r["vertex_mm"]["mean"].as_f64()).expect("row");
    assert!(vertex("ridge") < vertex("mean-body"));
    let bad = dir.join("bad.bsr.gz");
    std::fs::write(&bad, b"not a regressor").expect("write");
    assert_bad_input(&bodyshape(&["eval", "--n", "2", "--model", bad.to_str().expect("utf8")]), &["bad.bsr.gz"], None);
    // Held-out rigs: one without the regressors' side view is refused; one whose side
    // camera is at −x is regressed from its mirror image (the committed regressor,
    // trained with the left side in view: read unmirrored it was ~40 mm off).
    let front_only = r#"{"views": {"front": {"width": 600, "height": 1000, "fx": 1100, "fy": 1100, "cx": 300, "cy": 500, "position": [0, 1, 4], "rotation": [[1,0,0],[0,-1,0],[0,0,-1]]}}}"#;
    let path = dir.join("front_only.json");
    std::fs::write(&path, front_only).expect("write");
    let o = bodyshape(&["eval", "--n", "2", "--model", model, "--cameras", path.to_str().expect("utf8")]);
    assert_bad_input(&o, &["front_only.json", "no view named 'side'"], None);
    let right_side = front_only.replace(
        "}}}",
        r#"}, "side": {"width": 600, "height": 1000, "fx": 1100, "fy": 1100, "cx": 300, "cy": 500, "position": [-4, 1, 0], "rotation": [[0,0,1],[0,-1,0],[1,0,0]]}}}"#,
    );
    let path = dir.join("right.json");
    std::fs::write(&path, right_side).expect("write");
    let o = bodyshape(&[
        "eval",
        "--n",
        "3",
        "--seed",
        "999",
        "--views",
        "front,side",
        "--cameras",
        path.to_str().expect("utf8"),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("mirror image"), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(v["regressed_mirrored"], 3, "{v}");
    let moe = v["rows"].as_array().expect("rows").iter().find(|r| r["method"] == "moe").expect("moe row");
    for (column, most) in [("vertex_mm", 8.0), ("yaw_deg", 4.0), ("translation_mm", 25.0)] {
        let x = moe[column]["mean"].as_f64().expect("column");
        assert!(x < most, "{column} {x} on the right-side rig: {moe}");
    }
    assert_bad_input(
        &bodyshape(&["train", "--n", "10", "--out", dir.join("x").to_str().expect("utf8")]),
        &["--n"],
        Some(&dir.join("x")),
    );
}

/// `eval --shape phenotype`: held-out MakeHuman bodies (DQS-skinned, not made by
/// the SCAPE model) instead of SCAPE-prior ones; they have no true β, so the
/// β-perturbed starts are refused.
#[test]
fn eval_on_makehuman_bodies() {
    let eval = |extra: &[&str]| -> serde_json::Value {
        let o = bodyshape(&[&["eval", "--json", "--n", "2", "--views", "front,side"], extra].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice(&o.stdout).expect("json")
    };
    let row = |v: &serde_json::Value, method: &str, refined: bool| -> serde_json::Value {
        let rows = v["rows"].as_array().expect("rows");
        rows.iter().find(|r| r["method"] == method && r["refined"] == refined).cloned().expect("row")
    };
    let mean = |r: &serde_json::Value, k: &str| r[k]["mean"].as_f64().unwrap_or(f64::NAN);
    let (pca, makehuman) = (eval(&[]), eval(&["--shape", "phenotype", "--refine"]));
    assert_eq!((pca["shape"].as_str(), makehuman["shape"].as_str()), (Some("pca"), Some("phenotype")));
    // Other bodies: the mean body misses them by other amounts.
    let (a, b) =
        (mean(&row(&pca, "mean-body", false), "height_mm"), mean(&row(&makehuman, "mean-body", false), "height_mm"));
    assert!((a - b).abs() > 1.0, "the same bodies? mean-body height errors {a} and {b} mm");
    let (regressed, refined) = (row(&makehuman, "moe", false), row(&makehuman, "moe", true));
    assert!(mean(&refined, "vertex_mm") < 8.0, "{refined}");
    assert!(refined["iou"]["min"].as_f64().is_some_and(|x| x > 0.9), "{refined}");
    assert!(mean(&regressed, "vertex_mm").is_finite(), "{regressed}");
    let o = bodyshape(&["eval", "--n", "2", "--shape", "phenotype", "--refine", "--refine-perturbed"]);
    assert!(!o.status.success() && stderr(&o).contains("--shape phenotype"), "{}", stderr(&o));
}

/// `eval --refine` with the committed regressor (a good start, so the fits are short):
/// refined rows, the overlays of poorly fitted views, biased masks and photos.
/// With one case, each signed girth error of a row is its absolute error up to the
/// sign, and masks `grown` by 2 px give larger girths than masks `shrunk` by 2 px.
fn assert_signed_girths(grown: &serde_json::Value, shrunk: &serde_json::Value) {
    for girth in ["chest", "waist", "hip"] {
        let (signed_key, abs_key) = (format!("{girth}_signed_mm"), format!("{girth}_mm"));
        let signed = |row: &serde_json::Value| row[signed_key.as_str()]["mean"].as_f64().expect("signed girth");
        let abs = grown[abs_key.as_str()]["mean"].as_f64().expect("girth");
        assert!((signed(grown).abs() - abs).abs() < 1e-9, "{girth}: {} mm signed, {abs} mm absolute", signed(grown));
        assert!(signed(grown) > signed(shrunk) + 5.0, "{girth}: {} vs {} mm", signed(grown), signed(shrunk));
    }
}

#[test]
fn eval_refine_adds_refined_rows() {
    let dir = scratch("eval-refine");
    // `bodyshape eval --json <extra>`, parsed.
    let eval = |extra: &[&str]| -> serde_json::Value {
        let o = bodyshape(&[&["eval", "--json"], extra].concat());
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice(&o.stdout).expect("json")
    };
    // --refine adds a refined row for the setting's best regressor, with per-view IoU.
    let dumped = dir.join("dumped");
    let v = eval(&["--n", "2", "--views", "front,side", "--refine", "--dump-views", dumped.to_str().expect("utf8")]);
    let refined: Vec<&serde_json::Value> =
        v["rows"].as_array().expect("rows").iter().filter(|r| r["refined"] == true).collect();
    assert_eq!(refined.len(), 1, "{v}");
    // --dump-views wrote one overlay per view under IoU 0.98 against the true
    // silhouette, each the camera's size and showing where fit and truth differ.
    let by_view = refined[0]["iou_vs_true_silhouette_by_view"].as_object().expect("by view");
    let under: f64 = by_view.values().map(|x| 2.0 * (1.0 - x["fraction_at_least_0.98"].as_f64().unwrap_or(1.0))).sum();
    let files: Vec<std::path::PathBuf> =
        std::fs::read_dir(&dumped).expect("dump folder").map(|e| e.expect("entry").path()).collect();
    assert_eq!(files.len(), under.round() as usize, "{files:?} for {by_view:?}");
    for f in &files {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
        assert!(name.ends_with("_front.png") || name.ends_with("_side.png"), "{name}");
        let img = image::open(f).expect("overlay").to_rgb8();
        assert_eq!(img.dimensions(), (600, 1000), "{name}");
        assert!(img.pixels().any(|p| p.0 == [230, 40, 40] || p.0 == [40, 220, 230]), "{name} shows no difference");
    }
    assert_eq!(refined[0]["method"], "moe");
    // The row names the priors its fits used: the defaults here.
    assert_eq!(refined[0]["prior_weight"].as_f64(), Some(2.0), "{v}");
    assert_eq!(refined[0]["wrist_sigma_deg"].as_f64(), Some(10.0), "{v}");
    assert!(refined[0]["elbow_sigma_deg"].as_f64().is_some_and(|s| (s - 3.0).abs() < 1e-9), "{v}");
    let iou = &refined[0]["iou"];
    assert!(iou["min"].as_f64().is_some_and(|x| x > 0.8 && x <= iou["mean"].as_f64().unwrap_or(0.0) + 1e-12), "{iou}");
    // The cases refinement did not improve are listed, each no better than its start.
    let not_improved = refined[0]["not_improved"].as_array().expect("not_improved");
    let improved = refined[0]["improved_fraction"].as_f64().expect("improved_fraction");
    assert_eq!(not_improved.len(), ((1.0 - improved) * 2.0).round() as usize, "{v}");
    for c in not_improved {
        let (before, after) = (c["regression_vertex_mm"].as_f64(), c["refined_vertex_mm"].as_f64());
        assert!(before.zip(after).is_some_and(|(b, a)| a >= b), "{c}");
    }
    // Each case is listed too, and the row's figures are theirs: the mean vertex error,
    // the improved share, the worst view's IoU.
    let cases = refined[0]["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 2, "{v}");
    let f = |c: &serde_json::Value, k: &str| c[k].as_f64().unwrap_or(f64::NAN);
    let mean_vertex = cases.iter().map(|c| f(c, "vertex_mm")).sum::<f64>() / 2.0;
    assert!((mean_vertex - refined[0]["vertex_mm"]["mean"].as_f64().unwrap_or(0.0)).abs() < 1e-9, "{v}");
    let better = cases.iter().filter(|c| f(c, "vertex_mm") < f(c, "regression_vertex_mm")).count();
    assert_eq!(better as f64 / 2.0, improved, "{v}");
    let lowest = cases
        .iter()
        .flat_map(|c| c["views"].as_object().expect("views").values().map(|x| f(x, "iou_vs_true_silhouette")))
        .fold(f64::INFINITY, f64::min);
    assert_eq!(Some(lowest), refined[0]["iou_vs_true_silhouette"]["min"].as_f64(), "{v}");
    assert!(cases.iter().all(|c| f(c, "energy") > 0.0 && c["iterations"].as_u64().is_some_and(|n| n > 0)), "{v}");
    // Each case gives its joints' rotation errors by name.
    assert!(
        cases.iter().all(|c| c["pose_deg_by_joint"]["elbow_r"].as_f64().is_some_and(|e| (0.0..90.0).contains(&e))),
        "{v}"
    );
    // The restart is on; each case says how many outline points its fit left off and
    // whether the restart's answer was kept, and the row counts those.
    assert_eq!(refined[0]["restart"], true, "{v}");
    let kept = cases.iter().filter(|c| c["restarted"] == true).count() as u64;
    assert!(cases.iter().all(|c| c["outline_points_off"].as_u64().is_some() && c["restarted"].is_boolean()), "{v}");
    assert_eq!(refined[0]["restarted_cases"].as_u64(), Some(kept), "{v}");
    // --cases refines only the samples named; --refine-from-truth starts there, and on
    // noise-free masks the fit stays at the truth (under a wrist prior given, which the
    // row names).
    let v = eval(&[
        "--n",
        "2",
        "--views",
        "front,side",
        "--refine",
        "--cases",
        "1",
        "--clean",
        "--refine-from-truth",
        "--wrist-sigma-deg",
        "5",
        "--elbow-sigma-deg",
        "2",
    ]);
    let row = v["rows"].as_array().expect("rows").iter().find(|r| r["refined"] == true).cloned().expect("refined");
    assert_eq!(row["from_truth"], true, "{row}");
    assert_eq!(row["wrist_sigma_deg"].as_f64(), Some(5.0), "{row}");
    assert_eq!(row["elbow_sigma_deg"].as_f64(), Some(2.0), "{row}");
    let o = bodyshape(&["eval", "--n", "2", "--refine", "--wrist-sigma-deg", "0"]);
    assert!(!o.status.success() && stderr(&o).contains("'0' is not a prior's σ"), "{}", stderr(&o));
    let worst = row["worst_views"].as_array().expect("worst views");
    assert!(worst.len() == 2 && worst.iter().all(|w| w["sample"] == 1), "{row}");
    assert!(row["vertex_mm"]["mean"].as_f64().is_some_and(|x| x < 0.5), "{row}");
    assert!(row["iou_vs_true_silhouette"]["min"].as_f64().is_some_and(|x| x > 0.99), "{row}");
    let o = bodyshape(&["eval", "--n", "2", "--refine", "--cases", "7"]);
    assert!(!o.status.success() && stderr(&o).contains("--cases 7"), "{}", stderr(&o));
    // A MakeHuman body has no β: from the truth means from the shape space's closest
    // body in the true pose (1.6 mm off on noise-free masks here), and there is no β
    // to perturb. --no-restart is named in the row.
    let v = eval(&[
        "--n",
        "1",
        "--views",
        "front,side",
        "--refine",
        "--clean",
        "--shape",
        "phenotype",
        "--refine-from-truth",
        "--no-restart",
    ]);
    let row = v["rows"].as_array().expect("rows").iter().find(|r| r["refined"] == true).cloned().expect("refined");
    assert!(row["from_truth"] == true && row["restart"] == false, "{row}");
    assert!(row["vertex_mm"]["mean"].as_f64().is_some_and(|x| x < 3.0), "{row}");
    let o = bodyshape(&["eval", "--n", "1", "--refine", "--shape", "phenotype", "--refine-perturbed"]);
    assert!(!o.status.success() && stderr(&o).contains("no true β to perturb"), "{}", stderr(&o));
    // A segmenter's bias: taken as exact, masks grown by 2 px give a larger refined
    // body than masks shrunk by 2 px (each pixel is ~3.6 mm at 4 m), and the rows say
    // which it was; by default the offset is found and taken out. One case each: the
    // grown and shrunk masks are of the same body.
    let refined_row = |bias: &str, offset: &str| -> serde_json::Value {
        let v = eval(&["--n", "1", "--views", "front,side", "--refine", "--mask-bias", bias, "--mask-offset", offset]);
        let row = v["rows"].as_array().expect("rows").iter().find(|r| r["refined"] == true).cloned().expect("refined");
        assert_eq!(row["mask_bias_px"].as_i64(), bias.parse::<i64>().ok(), "{row}");
        assert_eq!(row["mask_offset"].as_str(), Some(offset), "{row}");
        row
    };
    let volume = |row: &serde_json::Value| row["volume_signed_pct"]["mean"].as_f64().expect("signed volume");
    let offset = |row: &serde_json::Value| row["outline_offset_px"]["mean"].as_f64().expect("offset");
    let (grown, shrunk) = (refined_row("2", "off"), refined_row("-2", "off"));
    let (g, s) = (volume(&grown), volume(&shrunk));
    assert!(g > s + 10.0, "volume {g:+.1}% from grown masks, {s:+.1}% from shrunk ones");
    assert_signed_girths(&grown, &shrunk);
    let (grown, shrunk) = (refined_row("2", "auto"), refined_row("-2", "auto"));
    assert!(offset(&grown) > 1.0 && offset(&shrunk) < -1.0, "offsets {} and {} px", offset(&grown), offset(&shrunk));
    let (ga, sa) = (volume(&grown), volume(&shrunk));
    assert!(
        (ga - sa).abs() < 0.5 * (g - s),
        "with the offset taken out {ga:+.1}% and {sa:+.1}%, as exact {g:+.1}% and {s:+.1}%"
    );
    // Photos instead of masks: segmented automatically, rows marked as photo input.
    let p = eval(&["--n", "2", "--views", "front,side", "--input", "photo", "--refine"]);
    assert_eq!(p["segmentation_failures"], 0, "{p}");
    let rows_p = p["rows"].as_array().expect("rows");
    assert!(rows_p.iter().all(|r| r["input"] == "photo" && r["mask_noise"] == false), "{p}");
    assert!(rows_p.iter().any(|r| r["refined"] == true && r["iou"]["min"].as_f64().is_some_and(|x| x > 0.8)), "{p}");
}
