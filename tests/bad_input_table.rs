//! The README's "Bad input" table, generated from these runs: each case is run against
//! the binary, must exit 2 with one line that names the file, and its line goes into
//! the table. `BODYSHAPE_BLESS=1 cargo test --release --test bad_input_table` rewrites
//! the table in README.md; otherwise the test fails when README.md is out of date.

mod common;

use common::{bodyshape, scratch};
use std::path::Path;

/// A 600×1000 (default camera) grey PNG from a pixel function.
fn mask(path: &Path, f: impl Fn(u32, u32) -> u8) {
    let img = image::GrayImage::from_fn(600, 1000, |i, j| image::Luma([f(i, j)]));
    img.save(path).expect("png");
}

fn ellipse(i: u32, j: u32, cx: f64, cy: f64, rx: f64, ry: f64) -> bool {
    let (x, y) = ((i as f64 - cx) / rx, (j as f64 - cy) / ry);
    x * x + y * y < 1.0
}

#[test]
fn bad_input_table_matches_the_readme() {
    let dir = scratch("badtable");
    let p = |name: &str| dir.join(name).to_str().expect("utf8").to_string();
    write_fixtures(&dir);
    // A person kneeling and turning (far from a measurement pose): the fit fails.
    let o = bodyshape(&["synth", "--n", "2", "--seed", "5151", "--wide-poses", "--out", &p("wide")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let wide = |f: &str| p(&format!("wide/000001/{f}"));
    write_photo_fixtures(&dir);
    let out = p("out");
    let uncalibrated = |photo: &str| -> Vec<String> {
        ["estimate", "--front", &p(photo), "--focal-px", "1000", "--height-m", "1.7", "--out", &out]
            .map(String::from)
            .to_vec()
    };

    let cases: Vec<(&str, Vec<String>)> = vec![
        ("mask is not an image", vec!["estimate".into(), "--front".into(), p("junk.png"), "--out".into(), out.clone()]),
        ("mask file is empty", vec!["estimate".into(), "--front".into(), p("zero.png"), "--out".into(), out.clone()]),
        (
            "mask of the wrong size",
            vec!["estimate".into(), "--front".into(), p("small.png"), "--out".into(), out.clone()],
        ),
        ("no body in the mask", vec!["estimate".into(), "--front".into(), p("empty.png"), "--out".into(), out.clone()]),
        ("two people", vec!["estimate".into(), "--front".into(), p("two.png"), "--out".into(), out.clone()]),
        (
            "body cut off at the border",
            vec!["estimate".into(), "--front".into(), p("cut.png"), "--out".into(), out.clone()],
        ),
        (
            "photo of a person cut off at the border",
            vec!["estimate".into(), "--front".into(), p("cut_photo.png"), "--out".into(), out.clone()],
        ),
        ("photo with nobody in it", uncalibrated("nobody.png")),
        ("photo of two people as tall (no `--person`)", uncalibrated("two_people.png")),
        ("photo of a person lying down", uncalibrated("lying.png")),
        (
            "malformed camera JSON",
            vec![
                "estimate".into(),
                "--front".into(),
                p("person.png"),
                "--cameras".into(),
                p("cams.json"),
                "--out".into(),
                out.clone(),
            ],
        ),
        (
            "impossible camera (negative focal length)",
            vec![
                "estimate".into(),
                "--front".into(),
                p("person.png"),
                "--cameras".into(),
                p("neg.json"),
                "--out".into(),
                out.clone(),
            ],
        ),
        (
            "a pose far from a measurement photo's (the fit fails)",
            vec![
                "estimate".into(),
                "--front".into(),
                wide("mask_front.png"),
                "--side".into(),
                wide("mask_side.png"),
                "--cameras".into(),
                wide("cameras.json"),
                "--out".into(),
                out.clone(),
            ],
        ),
        ("mesh that is not a closed body", vec!["measure".into(), p("open.obj")]),
        ("mesh lying along z (a z-up file)", vec!["measure".into(), p("z_up.obj")]),
        ("NaN in a mesh file", vec!["measure".into(), p("nan.obj")]),
        (
            "malformed result.json",
            vec!["weight-change".into(), "--before".into(), p("before"), "--after".into(), p("before")],
        ),
        (
            "empty scan",
            vec!["register".into(), p("noscan.ply"), "--markers".into(), p("markers.json"), "--out".into(), p("r.obj")],
        ),
        (
            "scan in millimetres",
            vec!["register".into(), p("mm.ply"), "--markers".into(), p("markers.json"), "--out".into(), p("r.obj")],
        ),
        (
            "corrupt model file",
            vec![
                "estimate".into(),
                "--front".into(),
                p("person.png"),
                "--scape".into(),
                p("model.bsm.gz"),
                "--out".into(),
                out.clone(),
            ],
        ),
    ];
    let prefix = format!("{}/", dir.display());
    let mut table = String::from("| case | what bodyshape says | exit |\n|---|---|---|\n");
    for (case, args) in &cases {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = bodyshape(&refs);
        let err = String::from_utf8_lossy(&o.stderr).trim().to_string();
        let code = o.status.code().unwrap_or(-1);
        assert_eq!(code, 2, "{case}: exit {code}: {err}");
        assert_eq!(err.lines().count(), 1, "{case}: {err}");
        assert!(err.contains(&prefix), "{case}: the message names no file: {err}");
        assert!(!Path::new(&out).exists(), "{case}: output written");
        let shown = err.replace(&prefix, "").replace('|', "\\|");
        table.push_str(&format!("| {case} | `{shown}` | {code} |\n"));
    }
    let readme_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md");
    let readme = std::fs::read_to_string(&readme_path).expect("README.md");
    let (start, end) = ("<!-- bad-input:start -->\n", "<!-- bad-input:end -->");
    let (Some(a), Some(b)) = (readme.find(start), readme.find(end)) else {
        panic!("README.md has no {start:?} … {end:?} block")
    };
    let current = &readme[a + start.len()..b];
    if std::env::var_os("BODYSHAPE_BLESS").is_some() {
        let updated = format!("{}{}{}{}", &readme[..a], start, table, &readme[b..]);
        std::fs::write(&readme_path, updated).expect("write README.md");
    } else {
        assert_eq!(
            current, table,
            "README.md's bad-input table is out of date: run BODYSHAPE_BLESS=1 cargo test --release --test bad_input_table"
        );
    }
}

/// Photos made from a synthetic person (`synth --seed 5`, 600 × 1000) and its plate:
/// the person moved down until the feet leave the picture, the plate alone, the photo
/// twice side by side, the photo turned a quarter.
fn write_photo_fixtures(dir: &Path) {
    let data = dir.join("photo");
    let data_s = data.to_str().expect("utf8");
    let o = bodyshape(&["synth", "--n", "1", "--seed", "5", "--render", "photo", "--views", "front", "--out", data_s]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let photo = image::open(data.join("000000/photo_front.png")).expect("photo").to_rgb8();
    let (w, h) = photo.dimensions();
    image::RgbImage::from_fn(w, h, |x, y| *photo.get_pixel(x, y.saturating_sub(300)))
        .save(dir.join("cut_photo.png"))
        .expect("png");
    std::fs::copy(data.join("000000/plate_front.png"), dir.join("nobody.png")).expect("copy");
    image::RgbImage::from_fn(2 * w, h, |x, y| *photo.get_pixel(x % w, y))
        .save(dir.join("two_people.png"))
        .expect("png");
    image::imageops::rotate90(&photo).save(dir.join("lying.png")).expect("png");
}

/// The bad inputs the table's cases read, written into `dir`.
fn write_fixtures(dir: &Path) {
    mask(&dir.join("person.png"), |i, j| if ellipse(i, j, 300.0, 500.0, 80.0, 400.0) { 255 } else { 0 });
    mask(&dir.join("empty.png"), |_, _| 0);
    mask(&dir.join("two.png"), |i, j| {
        if ellipse(i, j, 170.0, 500.0, 70.0, 380.0) || ellipse(i, j, 430.0, 500.0, 70.0, 380.0) { 255 } else { 0 }
    });
    mask(&dir.join("cut.png"), |i, j| if ellipse(i, j, 300.0, 700.0, 80.0, 400.0) { 255 } else { 0 });
    image::GrayImage::new(300, 500).save(dir.join("small.png")).expect("png");
    std::fs::write(dir.join("junk.png"), b"not an image").expect("write");
    std::fs::write(dir.join("zero.png"), b"").expect("write");
    std::fs::write(dir.join("cams.json"), "{\"views\": {").expect("write");
    std::fs::write(
        dir.join("neg.json"),
        r#"{"views": {"front": {"width": 600, "height": 1000, "fx": -5, "fy": 1100, "cx": 300, "cy": 500, "position": [0, 1, 4], "rotation": [[1,0,0],[0,-1,0],[0,0,-1]]}}}"#,
    )
    .expect("write");
    std::fs::write(dir.join("open.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\n")
        .expect("write");
    std::fs::write(dir.join("nan.obj"), "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n").expect("write");
    std::fs::create_dir_all(dir.join("before")).expect("dir");
    std::fs::write(dir.join("before/result.json"), "{\"height_m\": 1.7,").expect("write");
    std::fs::write(
        dir.join("noscan.ply"),
        "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
    )
    .expect("write");
    let mut cloud = String::from(
        "ply\nformat ascii 1.0\nelement vertex 2000\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
    );
    for k in 0..2000 {
        let t = k as f64 * 0.01;
        cloud.push_str(&format!("{} {} {}\n", 300.0 * t.cos(), 900.0 * (t * 0.37).sin() + 900.0, 200.0 * t.sin()));
    }
    std::fs::write(dir.join("mm.ply"), cloud).expect("write");
    std::fs::write(dir.join("markers.json"), r#"{"markers": [{"landmark": "left_ear_lobe", "point": [0, 1, 0]}]}"#)
        .expect("write");
    std::fs::write(dir.join("model.bsm.gz"), b"not a model").expect("write");

    std::fs::write(
        dir.join("z_up.obj"),
        "v 0 0 0\nv 0.4 0 0\nv 0 0.3 0\nv 0 0 1.7\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    )
    .expect("write");
}
