//! End-to-end: `bodyshape reshape` on a synthetic photo (the change is measured on
//! the edited body, both images written), its refusals (one line, exit code 2, no
//! output), and `bodyshape reshape-eval` against direct renders of the changed truth.

mod common;

use common::scratch;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bodyshape(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_bodyshape")).args(args).output().expect("runs")
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}

/// A synthetic photo, its mask and cameras (seeded).
fn sample(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let o = bodyshape(&["synth", "--n", "1", "--seed", "5", "--render", "mask,photo", "--out", s(&dir.join("synth"))]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let d = dir.join("synth/000000");
    (d.join("photo_front.png"), d.join("mask_front.png"), d.join("cameras.json"))
}

fn refused(o: &Output, needle: &str, out: &Path) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "exit code for: {err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(err.contains(needle), "'{needle}' missing from: {err}");
    assert!(!out.exists(), "{} written", out.display());
}

#[test]
fn reshape_writes_the_changed_photo_and_refuses_bad_requests() {
    let dir = scratch("cli");
    let (photo, mask, cameras) = sample(&dir);
    let (out, pair) = (dir.join("heavier.png"), dir.join("pair.png"));
    let base = ["reshape", "--photo", s(&photo), "--mask", s(&mask), "--cameras", s(&cameras)];
    let mut args: Vec<&str> = base.to_vec();
    args.extend(["--delta-mass-kg", "10", "--out", s(&out), "--side-by-side", s(&pair), "--json"]);
    let o = bodyshape(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let mass = |k: &str| r[k]["mass_kg"].as_f64().expect("mass");
    assert!((mass("after") - mass("before") - 10.0).abs() < 0.06, "{r}");
    assert!(r["warp"]["min_jacobian_det"].as_f64().expect("det") > 0.0);
    assert_eq!(image::image_dimensions(&out).expect("png"), (600, 1000));
    assert_eq!(image::image_dimensions(&pair).expect("png"), (1200, 1000));
    // The person changed, the top-left corner (background far from the body) did not.
    let (a, b) = (image::open(&photo).expect("png").to_rgb8(), image::open(&out).expect("png").to_rgb8());
    assert_eq!(a.get_pixel(5, 5), b.get_pixel(5, 5));
    assert!(a.as_raw() != b.as_raw());

    let bad = dir.join("bad.png");
    let run = |extra: &[&str], from: &[&str]| {
        let mut v: Vec<&str> = from.to_vec();
        v.extend_from_slice(extra);
        v.extend(["--out", s(&bad)]);
        bodyshape(&v)
    };
    refused(&run(&["--delta-mass-kg", "200"], &base), "must lie in", &bad);
    refused(&run(&["--delta-mass-kg", "2", "--delta-waist-m", "0.02"], &base), "not both", &bad);
    refused(&run(&[], &base), "nothing to change", &bad);
    refused(&run(&["--camera-tilt", "5", "--delta-mass-kg", "2"], &base), "the tilt is for estimated cameras", &bad);
    // Without --mask the person is segmented from the photo: the same change results.
    let no_mask = ["reshape", "--photo", s(&photo), "--cameras", s(&cameras)];
    let auto = dir.join("auto.png");
    let o = bodyshape(&[&no_mask[..], &["--delta-mass-kg", "10", "--json", "--out", s(&auto)]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r2: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!((r2["after"]["mass_kg"].as_f64().expect("mass") - mass("after")).abs() < 1.0, "{r2}");
    // A mask grown by a pixel all round (a segmenter that over-segments): the offset
    // is read and taken out, so the body measured is about the one the exact mask
    // gives, nearer it than with the mask taken as exact.
    let grown = dir.join("grown.png");
    let m = image::open(&mask).expect("mask").to_luma8();
    let inside = |i: i64, j: i64| {
        i >= 0
            && j >= 0
            && i < i64::from(m.width())
            && j < i64::from(m.height())
            && m.get_pixel(i as u32, j as u32)[0] > 127
    };
    image::GrayImage::from_fn(m.width(), m.height(), |i, j| {
        let (i, j) = (i64::from(i), i64::from(j));
        let near = [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|(di, dj)| inside(i + di, j + dj));
        image::Luma([if near { 255 } else { 0 }])
    })
    .save(&grown)
    .expect("write");
    let with_grown = |offset: &str| {
        let out = dir.join(format!("grown_{offset}.png"));
        let args = ["reshape", "--photo", s(&photo), "--mask", s(&grown), "--cameras", s(&cameras)];
        let o = bodyshape(
            &[&args[..], &["--mask-offset", offset, "--delta-mass-kg", "10", "--json", "--out", s(&out)]].concat(),
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
        (r["before"]["mass_kg"].as_f64().expect("mass"), r["fit"]["mask_offset_px"].as_f64(), o.stderr)
    };
    let ((auto_kg, auto_px, auto_err), (off_kg, off_px, _)) = (with_grown("auto"), with_grown("off"));
    assert!(auto_px.is_some_and(|px| px > 0.3), "offset read {auto_px:?}");
    assert!(String::from_utf8_lossy(&auto_err).contains("outside the fitted body"), "no warning");
    assert_eq!(off_px, None);
    assert!(
        (auto_kg - mass("before")).abs() < (off_kg - mass("before")).abs(),
        "{auto_kg} {off_kg} vs {}",
        mass("before")
    );
    // A photo with nobody in it has no person to segment.
    let empty = dir.join("empty.png");
    image::RgbImage::from_pixel(600, 1000, image::Rgb([120, 130, 140])).save(&empty).expect("write");
    let nobody = ["reshape", "--photo", s(&empty), "--cameras", s(&cameras)];
    refused(&run(&["--delta-mass-kg", "2"], &nobody), "empty.png", &bad);
    let small = dir.join("small.png");
    image::RgbImage::new(60, 100).save(&small).expect("write");
    let wrong = ["reshape", "--photo", s(&small), "--mask", s(&mask), "--cameras", s(&cameras)];
    refused(&run(&["--delta-mass-kg", "2"], &wrong), "is 60×100 pixels", &bad);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn reshape_eval_meets_the_acceptance_numbers_on_held_out_photos() {
    let o = bodyshape(&["reshape-eval", "--n", "2", "--seed", "31337", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let rows = r["changes"].as_array().expect("rows");
    assert_eq!(rows.len(), 3);
    for row in rows {
        let f = |k: &str| row[k].as_f64().unwrap_or(f64::NAN);
        assert!(row["n"].as_u64().unwrap_or(0) >= 1, "{row}");
        assert!(f("iou_min") >= 0.95 && f("iou_min") > f("iou_unwarped_mean"), "{row}");
        assert!(f("background_grey_change_max") <= 2.0, "{row}");
        assert!(f("min_jacobian_det") > 0.0, "{row}");
    }
}

/// The front camera's position (m) and how far it looks down (rad) in a camera JSON
/// object (CONVENTIONS.md).
fn camera_pose(c: &serde_json::Value) -> ([f64; 3], f64) {
    let p: Vec<f64> = (0..3).map(|i| c["position"][i].as_f64().expect("position")).collect();
    let forward_y = c["rotation"][2][1].as_f64().expect("rotation");
    ([p[0], p[1], p[2]], (-forward_y).asin())
}

/// An uncalibrated phone photo (docs/rigs/phone-tilted.json: 2.6 m away, f = 1000 px,
/// 7° down), reshaped without a camera file: the camera is estimated from --focal-px
/// and --height-m, as `estimate` estimates one, and its tilt searched. One photo tells
/// the tilt less well than two (docs/commands.md, "Tilted phones"; here 10° is found),
/// but the camera lands nearer the true one than a level camera does (0.20 against
/// 0.34 m), the silhouette fits better, and the change lands.
#[test]
fn reshape_estimates_the_camera_of_an_uncalibrated_photo() {
    let dir = scratch("uncalibrated");
    let (d, truth) = common::synth_on_rig(&dir, "phone-tilted.json", "5", &["front"]);
    let cameras = common::read_json(&d.join("cameras.json"));
    let h = format!("{}", truth["measurements"]["height_m"].as_f64().expect("height"));
    let true_kg = truth["measurements"]["mass_kg"].as_f64().expect("mass");
    let photo = d.join("photo_front.png");
    let (truth_at, true_tilt) = camera_pose(&cameras["views"]["front"]);
    let reshape = |tilt: &str| {
        let out = dir.join(format!("heavier_{tilt}.png"));
        let o = bodyshape(&[
            "reshape",
            "--photo",
            s(&photo),
            "--focal-px",
            "1000",
            "--height-m",
            &h,
            "--camera-tilt",
            tilt,
            "--delta-mass-kg",
            "10",
            "--json",
            "--out",
            s(&out),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(image::image_dimensions(&out).expect("png"), (720, 1280));
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
        assert_eq!(r["fit"]["camera_estimated"], true, "{r}");
        let (at, tilt) = camera_pose(&r["fit"]["camera"]);
        let off = (0..3).map(|i| (at[i] - truth_at[i]).powi(2)).sum::<f64>().sqrt();
        (r, off, tilt)
    };
    let ((r, off, tilt), (level, level_off, level_tilt)) = (reshape("auto"), reshape("0"));
    let warnings = r["warnings"].to_string();
    assert!(warnings.contains("cameras estimated from --focal-px 1000"), "{warnings}");
    assert!(warnings.contains("tilt was searched"), "{warnings}");
    assert_eq!(level_tilt, 0.0);
    assert!(
        (tilt - true_tilt).abs() < true_tilt.abs() && off < level_off,
        "searched: {:.1}° down, {off:.3} m off; level: {level_off:.3} m off; truth {:.1}°",
        tilt.to_degrees(),
        true_tilt.to_degrees()
    );
    let iou = |r: &serde_json::Value| r["fit"]["silhouette_iou"].as_f64().expect("iou");
    assert!(iou(&r) > iou(&level) && iou(&r) > 0.97, "IoU {} against {} level", iou(&r), iou(&level));
    let mass = |k: &str| r[k]["mass_kg"].as_f64().expect("mass");
    assert!((mass("after") - mass("before") - 10.0).abs() < 0.06, "{r}");
    assert!((mass("before") - true_kg).abs() / true_kg < 0.05, "{} kg against {true_kg} kg", mass("before"));

    // Without the height the camera cannot be placed; a view an estimated camera does
    // not know is named.
    let bad = dir.join("bad.png");
    let base = ["reshape", "--photo", s(&photo), "--focal-px", "1000", "--delta-mass-kg", "5", "--out", s(&bad)];
    refused(&bodyshape(&base), "--focal-px needs --height-m", &bad);
    refused(&bodyshape(&[&base[..], &["--height-m", &h, "--view", "back"]].concat()), "front and side only", &bad);
    let _ = std::fs::remove_dir_all(&dir);
}
