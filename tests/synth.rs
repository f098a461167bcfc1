//! `bodyshape synth`: determinism, shards, layout and bad input.

mod common;

use common::scratch;
use std::path::Path;
use std::process::{Command, Output};

fn bodyshape(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_bodyshape")).args(args).output().expect("runs")
}

/// Every file below `dir` (relative path → bytes), sorted.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("readable").flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).expect("below").to_string_lossy().into_owned();
                out.push((rel, std::fs::read(&p).expect("read")));
            }
        }
    }
    out.sort();
    out
}

fn run_ok(args: &[&str]) {
    let o = bodyshape(args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn same_seed_is_byte_identical_and_shards_make_the_whole() {
    let (a, b, s) = (scratch("a"), scratch("b"), scratch("s"));
    let common = ["synth", "--n", "4", "--seed", "5", "--render", "mask,edges,shading,photo,depth"];
    let with_out = |out: &Path, extra: &[&str]| {
        let mut v: Vec<String> = common.iter().map(|s| s.to_string()).collect();
        v.extend(["--out".to_string(), out.to_string_lossy().into_owned()]);
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let run = |args: Vec<String>| run_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    run(with_out(&a, &[]));
    run(with_out(&b, &[]));
    let fa = files(&a);
    assert_eq!(fa, files(&b), "two runs with the same seed differ");
    assert_eq!(fa.iter().filter(|(p, _)| p.ends_with("truth.json")).count(), 4);
    run(with_out(&s, &["--shard", "0/2"]));
    run(with_out(&s, &["--shard", "1/2"]));
    assert_eq!(files(&s), fa, "shards 0/2 + 1/2 differ from the unsharded run");
    // A rerun skips complete samples and leaves them as they were.
    let o = bodyshape(&with_out(&a, &[]).iter().map(String::as_str).collect::<Vec<_>>());
    assert!(String::from_utf8_lossy(&o.stderr).contains("4 samples already complete"));
    assert_eq!(files(&a), fa);
    // truth.json carries shape, pose, cameras and measurements.
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("000002/truth.json")).expect("truth")).expect("json");
    assert!(truth["shape"].as_array().is_some_and(|b| !b.is_empty()));
    assert!(truth["pose"]["axis_angle"]["shoulder_l"].is_array());
    assert!(truth["measurements"]["height_m"].as_f64().is_some_and(|h| h > 1.3 && h < 2.2));
    assert!(truth["cameras"]["views"]["front"]["fx"].as_f64() == Some(1100.0));
}

/// `truth.json`'s pose of sample 0 of a one-sample run with `--arm-abduction angle`.
fn pose_with_arms_at(d: &Path, angle: &str) -> serde_json::Map<String, serde_json::Value> {
    let out = d.join(angle);
    run_ok(&["synth", "--n", "1", "--seed", "4", "--arm-abduction", angle, "--out", out.to_str().expect("utf8")]);
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("000000/truth.json")).expect("truth")).expect("json");
    assert!(truth["shape"].as_array().is_some_and(|s| !s.is_empty()), "{truth}");
    truth["pose"]["axis_angle"].as_object().expect("pose").clone()
}

#[test]
fn arm_abduction_raises_only_the_arms() {
    let d = scratch("arms");
    let (down, a_pose) = (pose_with_arms_at(&d, "10"), pose_with_arms_at(&d, "45"));
    let z = |p: &serde_json::Map<String, serde_json::Value>, j: &str| p[j][2].as_f64().expect("number");
    for (joint, sign) in [("shoulder_l", 1.0), ("shoulder_r", -1.0)] {
        // 35° more abduction is 35° more about z, outward on each side.
        let turned = (z(&a_pose, joint) - z(&down, joint)).to_degrees();
        assert!((turned - sign * 35.0).abs() < 1e-6, "{joint}: {turned}°");
    }
    for (joint, value) in &down {
        if !joint.starts_with("shoulder_") {
            assert_eq!(Some(value), a_pose.get(joint), "{joint} is the same draw either way");
        }
    }
    let _ = std::fs::remove_dir_all(&d);
}

fn assert_bad(args: &[&str], needle: &str) {
    let o = bodyshape(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(needle), "'{needle}' missing from: {err}");
}

#[test]
fn bad_synth_input_is_a_clear_error() {
    let d = scratch("bad");
    let out = d.join("o");
    let o = out.to_str().expect("utf8");
    assert_bad(&["synth", "--n", "0", "--out", o], "--n");
    assert_bad(&["synth", "--n", "1000000000000", "--out", o], "--n");
    assert_bad(&["synth", "--n", "1", "--out", o, "--views", ","], "--views");
    assert_bad(&["synth", "--n", "1", "--out", o, "--views", "back"], "unknown view 'back'");
    assert_bad(&["synth", "--n", "1", "--out", o, "--render", "mask,xray"], "unknown render layer 'xray'");
    assert_bad(&["synth", "--n", "1", "--out", o, "--shard", "2/2"], "--shard");
    assert_bad(&["synth", "--n", "1", "--out", o, "--arm-abduction", "95"], "0 ≤ LO ≤ HI ≤ 90");
    assert_bad(&["synth", "--n", "1", "--out", o, "--arm-abduction", "60,30"], "0 ≤ LO ≤ HI ≤ 90");
    assert_bad(&["synth", "--n", "1", "--out", o, "--arm-abduction", "ten"], "is not a number");
    assert_bad(&["synth", "--n", "1", "--out", o, "--arm-abduction", "NaN"], "not finite");
    assert_bad(
        &["synth", "--n", "1", "--out", o, "--render", "scan", "--shape", "smpl"],
        "unknown shape source 'smpl'",
    );
    assert_bad(&["register-eval", "--n", "1", "--shape", "smpl"], "unknown shape source 'smpl'");
    assert_bad(&["register-eval", "--n", "1", "--start", "mean"], "unknown start 'mean'");
    std::fs::create_dir_all(&d).expect("dir");
    let file = d.join("file");
    std::fs::write(&file, "x").expect("write");
    assert_bad(&["synth", "--n", "1", "--out", file.to_str().expect("utf8")], "is not a folder");
    let cams = |text: &str| {
        let p = d.join("cams.json");
        std::fs::write(&p, text).expect("write");
        p.to_string_lossy().into_owned()
    };
    let good = r#"{"views": {"front": {"width": 600, "height": 1000, "fx": 1100, "fy": 1100, "cx": 300, "cy": 500, "position": [0.0, 1.0, 4.0], "rotation": [[1,0,0],[0,-1,0],[0,0,-1]]}}}"#;
    // (edit of the good file, expected words): focal, rotation, syntax, and a camera
    // behind the body looking away.
    for (from, to, needle) in [
        ("\"fx\": 1100", "\"fx\": -3", "focal"),
        ("[1,0,0],[0,-1,0]", "[1,0,0],[0,1,0]", "orthonormal"),
        ("[0,0,-1]]", "[0,0,-1]], ]", "JSON"),
        ("[0.0, 1.0, 4.0]", "[0.0, 1.0, -4.0]", "behind the camera"),
    ] {
        assert_bad(&["synth", "--n", "1", "--out", o, "--cameras", &cams(&good.replace(from, to))], needle);
    }
    assert!(!out.exists() || std::fs::read_dir(&out).map(|mut r| r.next().is_none()).unwrap_or(true));
}
