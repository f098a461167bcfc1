//! End-to-end: the `bodyshape` binary's body / measure commands and their errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bodyshape(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_bodyshape")).args(args).output().expect("runs")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("bodyshape-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts exit code 2, a one-line error containing every `needle`, and no file at `out`.
fn assert_bad_input(o: &Output, needles: &[&str], out: Option<&Path>) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "exit code for: {err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    for n in needles {
        assert!(err.contains(n), "'{n}' missing from: {err}");
    }
    if let Some(out) = out {
        assert!(!out.exists(), "partial output {} left behind", out.display());
    }
}

#[test]
fn average_male_and_female_measure_plausibly() {
    let dir = scratch("avg");
    for (gender, h_range, m_range) in [("1", (1.65, 1.85), (50.0, 90.0)), ("0", (1.50, 1.70), (40.0, 75.0))] {
        let out = dir.join(format!("g{gender}.obj"));
        let o = bodyshape(&[
            "body",
            "--phenotype",
            &format!("gender={gender}"),
            "--pose",
            "a-pose",
            "--skinning",
            "dqs",
            "--out",
            out.to_str().expect("utf8"),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let o = bodyshape(&["measure", out.to_str().expect("utf8"), "--json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let m: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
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
}
