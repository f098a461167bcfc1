//! An interrupted run leaves no partial output: `estimate` stopped by SIGTERM or
//! SIGINT at several moments either finished (complete output) or left nothing —
//! no output folder and no hidden temporaries — and said so; one stopped after its
//! output folder was in place leaves it whole and names it.

mod common;

use common::{bodyshape, scratch, stderr};
use std::process::Command;
use std::time::{Duration, Instant};

#[test]
fn estimate_killed_mid_run_leaves_no_partial_output() {
    let dir = scratch("interrupt");
    let data = dir.join("data");
    let s = |p: &std::path::Path| p.to_str().expect("utf8").to_string();
    let o = bodyshape(&["synth", "--n", "1", "--seed", "3", "--out", &s(&data)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let sample = data.join("000000");
    let mut interrupted = 0;
    let mut finished = 0;
    for (k, delay_ms) in [150u64, 400, 700, 1000, 1400, 2000].iter().enumerate() {
        let work = dir.join(format!("run{k}"));
        std::fs::create_dir_all(&work).expect("dir");
        let out = work.join("out");
        let mut child = Command::new(env!("CARGO_BIN_EXE_bodyshape"))
            .args([
                "estimate",
                "--front",
                &s(&sample.join("mask_front.png")),
                "--side",
                &s(&sample.join("mask_side.png")),
                "--cameras",
                &s(&sample.join("cameras.json")),
                "--out",
                &s(&out),
            ])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("spawn");
        let start = Instant::now();
        while start.elapsed() < Duration::from_millis(*delay_ms) {
            if child.try_wait().expect("wait").is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let signal = if k % 2 == 0 { "-TERM" } else { "-INT" };
        let _ = Command::new("kill").args([signal, &child.id().to_string()]).status();
        let output = child.wait_with_output().expect("wait");
        let err = String::from_utf8_lossy(&output.stderr).into_owned();
        let leftovers: Vec<String> = std::fs::read_dir(&work)
            .expect("read")
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n != "out")
            .collect();
        assert!(leftovers.is_empty(), "run {k}: temporaries left behind: {leftovers:?}");
        if output.status.success() {
            finished += 1;
            let result: serde_json::Value =
                serde_json::from_slice(&std::fs::read(out.join("result.json")).expect("result.json")).expect("json");
            assert!(result["height_m"].as_f64().is_some());
        } else {
            interrupted += 1;
            assert!(err.contains("interrupted"), "run {k}: {err}");
            assert_eq!(output.status.code(), Some(130), "run {k}: {err}");
            // An interrupt that comes after the output folder was renamed into place
            // finds it whole, and says so; before, there is none.
            if out.exists() {
                assert!(err.contains("written whole before the interrupt"), "run {k}: {} after: {err}", out.display());
                let result: serde_json::Value =
                    serde_json::from_slice(&std::fs::read(out.join("result.json")).expect("result.json"))
                        .expect("json");
                assert!(result["height_m"].as_f64().is_some());
            }
        }
    }
    assert!(interrupted >= 2, "only {interrupted} runs were interrupted ({finished} finished): choose earlier delays");
}
