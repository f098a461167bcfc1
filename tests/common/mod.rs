//! Shared helpers of the end-to-end tests.
#![allow(dead_code)]

use bodyshape_body::BodyModel;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The committed default body model (loaded once per test binary).
pub fn model() -> &'static BodyModel {
    static MODEL: OnceLock<BodyModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        BodyModel::load(&bodyshape_body::source_tree_model_path()).expect("assets/makehuman-body.bsb.gz loads")
    })
}

/// The committed default SCAPE model (loaded once per test binary).
pub fn scape() -> &'static bodyshape_scape::ScapeModel {
    static MODEL: OnceLock<bodyshape_scape::ScapeModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scape.bsm.gz");
        bodyshape_scape::ScapeModel::load(&path, model().clone()).expect("assets/scape.bsm.gz loads")
    })
}

/// Runs the `bodyshape` binary.
pub fn bodyshape(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_bodyshape")).args(args).output().expect("runs")
}

/// A fresh, empty scratch folder for one test (under the system's temp dir, named by
/// test binary, process and `name`). It is removed when dropped, unless the test is
/// failing (panicking), so a failure leaves its files to look at.
pub struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A fresh, empty scratch folder for one test; see [`Scratch`].
pub fn scratch(name: &str) -> Scratch {
    let d = std::env::temp_dir().join(format!("bodyshape-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    Scratch(d)
}

/// The standard error of a run, as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts exit code 2, a one-line error containing every `needle`, and no file at `out`.
pub fn assert_bad_input(o: &Output, needles: &[&str], out: Option<&Path>) {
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

/// The JSON file at `path`.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// One synthetic photo set (`synth --n 1 --render mask,photo`) of `seed` seen by the
/// camera file `docs/rigs/<rig>` in `views`, written under `dir/d`: its folder and
/// its truth.json.
pub fn synth_on_rig(dir: &Path, rig: &str, seed: &str, views: &[&str]) -> (PathBuf, serde_json::Value) {
    let rig = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/rigs").join(rig);
    let (data, rendered) = (dir.join("d"), views.join(","));
    let (rig, out) = (rig.to_str().expect("utf8 path"), data.to_str().expect("utf8 path"));
    let o = bodyshape(&[
        "synth",
        "--n",
        "1",
        "--seed",
        seed,
        "--cameras",
        rig,
        "--render",
        "mask,photo",
        "--views",
        &rendered,
        "--out",
        out,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let d = data.join("000000");
    let truth = read_json(&d.join("truth.json"));
    (d, truth)
}

/// A path as the `&str` the binary's arguments take.
pub fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}

/// [`assert_bad_input`] where nothing may be written at `out`.
pub fn assert_bad_input_at(o: &Output, needles: &[&str], out: &Path) {
    assert_bad_input(o, needles, Some(out));
}

/// A `w × h` grey PNG at `path` from a pixel function.
pub fn write_mask(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> u8) {
    let img = image::GrayImage::from_fn(w, h, |i, j| image::Luma([f(i, j)]));
    img.save(path).expect("png");
}
