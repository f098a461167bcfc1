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

/// `truth.json` of sample 0 of a one-sample run with `flag angle` (`--mesh` too).
fn truth_with(d: &Path, flag: &str, angle: &str) -> serde_json::Value {
    let out = d.join(format!("{}{angle}", flag.trim_start_matches('-')));
    run_ok(&["synth", "--n", "1", "--seed", "4", flag, angle, "--mesh", "--out", out.to_str().expect("utf8")]);
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("000000/truth.json")).expect("truth")).expect("json");
    assert!(truth["shape"].as_array().is_some_and(|s| !s.is_empty()), "{truth}");
    truth
}

/// `truth.json`'s pose of sample 0 of a one-sample run with `--arm-abduction angle`.
fn pose_with_arms_at(d: &Path, angle: &str) -> serde_json::Map<String, serde_json::Value> {
    truth_with(d, "--arm-abduction", angle)["pose"]["axis_angle"].as_object().expect("pose").clone()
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

/// The x extent (m) of a posed mesh's vertices below `below_m`, and its lowest y (m).
fn feet_span_and_floor(obj: &Path, below_m: f64) -> (f64, f64) {
    let text = std::fs::read_to_string(obj).expect("mesh.obj");
    let v: Vec<[f64; 3]> = text
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| {
            let c: Vec<f64> = l.split_whitespace().map(|x| x.parse().expect("number")).collect();
            [c[0], c[1], c[2]]
        })
        .collect();
    let low = v.iter().filter(|p| p[1] < below_m);
    let (lo, hi) = low.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p[0]), b.max(p[0])));
    (hi - lo, v.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min))
}

/// The rotation of joint `joint` in a truth file's pose (its axis–angle, rad).
fn joint_rotation(truth: &serde_json::Value, joint: &str) -> nalgebra::UnitQuaternion<f64> {
    let a: Vec<f64> = truth["pose"]["axis_angle"][joint]
        .as_array()
        .expect("joint")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect();
    nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(a[0], a[1], a[2]))
}

#[test]
fn leg_abduction_sets_the_feet_apart_and_changes_nothing_else() {
    let d = scratch("legs");
    let (stance, apart) = (truth_with(&d, "--leg-abduction", "0"), truth_with(&d, "--leg-abduction", "10"));
    for (joint, sign) in [("hip_l", 1.0), ("hip_r", -1.0)] {
        // Each hip turned 10° further about its z axis, outward on each side.
        let extra = joint_rotation(&stance, joint).inverse() * joint_rotation(&apart, joint);
        let (axis, angle) = extra.axis_angle().expect("a turn");
        assert!((angle.to_degrees() - 10.0).abs() < 1e-6 && (axis.z - sign).abs() < 1e-9, "{joint}: {extra:?}");
    }
    let (a, b) = (&stance["pose"]["axis_angle"], &apart["pose"]["axis_angle"]);
    for (joint, value) in a.as_object().expect("pose") {
        if !joint.starts_with("hip_") {
            assert_eq!(Some(value), b.get(joint), "{joint} is the same draw either way");
        }
    }
    assert_eq!(stance["shape"], apart["shape"]);
    assert_eq!(stance["cameras"], apart["cameras"]);
    // The feet move apart by about 2 × leg length × sin 10° (~0.3 m).
    let (s0, f0) = feet_span_and_floor(&d.join("leg-abduction0/000000/mesh.obj"), 0.1);
    let (s1, f1) = feet_span_and_floor(&d.join("leg-abduction10/000000/mesh.obj"), 0.1);
    assert!((0.2..0.4).contains(&(s1 - s0)), "feet span {s0:.3} → {s1:.3} m");
    // Either way the body stands on the ground (CONVENTIONS.md): set apart, the feet
    // would lift off it, so the root is lowered (by ~1.3 cm at 10°).
    assert!(f0.abs() < 1e-6 && f1.abs() < 1e-6, "lowest vertex: {f0} {f1} m");
    let root_y = |t: &serde_json::Value| t["pose"]["root_translation"][1].as_f64().expect("number");
    let lowered = root_y(&stance) - root_y(&apart);
    assert!((0.005..0.02).contains(&lowered), "root lowered by {lowered} m");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn wrist_turn_turns_only_the_wrists_within_its_amount() {
    let d = scratch("wrists");
    let (held, turned) = (truth_with(&d, "--wrist-turn", "0"), truth_with(&d, "--wrist-turn", "20"));
    let mut turns = Vec::new();
    for joint in ["wrist_l", "wrist_r"] {
        // The extra turn, in the wrist's own frame: each component within ±20°.
        let extra = (joint_rotation(&held, joint).inverse() * joint_rotation(&turned, joint)).scaled_axis();
        assert!(extra.iter().all(|c| c.to_degrees().abs() <= 20.0 + 1e-9), "{joint}: {extra:?}");
        assert!(extra.norm().to_degrees() > 1.0, "{joint} turned: {extra:?}");
        turns.push(extra);
    }
    assert!((turns[0] - turns[1]).norm() > 1e-6, "each wrist has its own turn");
    let (a, b) = (&held["pose"]["axis_angle"], &turned["pose"]["axis_angle"]);
    for (joint, value) in a.as_object().expect("pose") {
        if !joint.starts_with("wrist_") {
            assert_eq!(Some(value), b.get(joint), "{joint} is the same draw either way");
        }
    }
    assert_eq!(held["shape"], turned["shape"]);
    assert_eq!(held["cameras"], turned["cameras"]);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn one_leg_out_turns_one_hip_and_keeps_the_rest_of_the_draw() {
    let d = scratch("one-leg");
    let run = |name: &str, extra: &[&str]| -> Vec<serde_json::Value> {
        let out = d.join(name);
        let mut args = vec!["synth", "--n", "6", "--seed", "4", "--out", out.to_str().expect("utf8")];
        args.extend_from_slice(extra);
        run_ok(&args);
        (0..6)
            .map(|i| {
                let path = out.join(format!("{i:06}/truth.json"));
                serde_json::from_slice(&std::fs::read(path).expect("truth")).expect("json")
            })
            .collect()
    };
    let (stance, one) =
        (run("stance", &["--leg-abduction", "0"]), run("one", &["--leg-abduction", "10", "--one-leg-out"]));
    let mut sides = Vec::new();
    for (s, o) in stance.iter().zip(&one) {
        let turned: Vec<&str> = ["hip_l", "hip_r"]
            .into_iter()
            .filter(|j| joint_rotation(s, j).angle_to(&joint_rotation(o, j)) > 1e-9)
            .collect();
        assert_eq!(turned.len(), 1, "exactly one hip turns: {turned:?}");
        let (joint, sign) = if turned[0] == "hip_l" { ("hip_l", 1.0) } else { ("hip_r", -1.0) };
        let extra = joint_rotation(s, joint).inverse() * joint_rotation(o, joint);
        let (axis, angle) = extra.axis_angle().expect("a turn");
        assert!((angle.to_degrees() - 10.0).abs() < 1e-6 && (axis.z - sign).abs() < 1e-9, "{joint}: {extra:?}");
        for (j, value) in s["pose"]["axis_angle"].as_object().expect("pose") {
            if !j.starts_with("hip_") {
                assert_eq!(Some(value), o["pose"]["axis_angle"].get(j), "{j} is the same draw either way");
            }
        }
        assert_eq!(s["shape"], o["shape"]);
        sides.push(joint);
    }
    // Seed 4 draws both sides among its six samples.
    assert!(sides.contains(&"hip_l") && sides.contains(&"hip_r"), "{sides:?}");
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
    assert_bad(&["synth", "--n", "1", "--out", o, "--one-leg-out"], "give --leg-abduction above 0");
    assert_bad(&["synth", "--n", "1", "--out", o, "--leg-abduction", "25"], "0 ≤ LO ≤ HI ≤ 20");
    assert_bad(&["synth", "--n", "1", "--out", o, "--leg-abduction=-5"], "--leg-abduction");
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
