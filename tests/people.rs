//! End-to-end: `bodyshape estimate` on photos without a plate, where the person is
//! found by BlazePose — real photos (opencv-doc's basketball1.png; the ultralytics
//! wheel's bus.jpg where `BODYSHAPE_BUS_JPG` names it) and synthetic ones made into
//! the cases a user gets wrong: nobody, two people as tall, a person cut off, a
//! person lying down.

mod common;

use common::{assert_bad_input_at as assert_bad_input, bodyshape, s, scratch, stderr};
use std::path::{Path, PathBuf};

const BASKETBALL1: &str = "/usr/share/doc/opencv-doc/examples/data/basketball1.png";

/// A photo the test needs from a package: under CI (`CI` set) its absence fails the
/// test, elsewhere it skips it (None).
fn packaged_photo(path: &str, package: &str) -> Option<PathBuf> {
    let p = PathBuf::from(path);
    if p.is_file() {
        return Some(p);
    }
    assert!(std::env::var_os("CI").is_none(), "{path} is missing: install {package} (.ci/run does)");
    eprintln!("skipped: {path} is missing (install {package})");
    None
}

/// The 8-connected regions of a mask file's person pixels, its bounding box
/// `[x0, y0, x1, y1]` and its share of the picture.
fn mask_shape(path: &Path) -> (usize, [u32; 4], f64) {
    let img = image::open(path).expect("mask").to_luma8();
    let (w, h) = img.dimensions();
    let labels = imageproc::region_labelling::connected_components(
        &img,
        imageproc::region_labelling::Connectivity::Eight,
        image::Luma([0u8]),
    );
    let regions = labels.pixels().map(|p| p.0[0]).max().unwrap_or(0) as usize;
    let (mut b, mut area) = ([w, h, 0, 0], 0usize);
    for (x, y, p) in img.enumerate_pixels() {
        if p.0[0] > 127 {
            area += 1;
            b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
        }
    }
    (regions, b, area as f64 / (w * h) as f64)
}

/// `estimate` on one uncalibrated front photo, f = `focal`, 1.78 m tall.
fn estimate_front(photo: &Path, focal: &str, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["estimate", "--front", s(photo), "--height-m", "1.78", "--focal-px", focal, "--out", s(out)];
    args.extend(extra);
    bodyshape(&args)
}

/// The answer, or a refusal for the pose or the fit, never a mask of the scene.
fn assert_person_mask(o: &std::process::Output, out: &Path, x_range: (u32, u32), max_share: f64) {
    let err = stderr(o);
    if !o.status.success() {
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("matches the front mask") || err.contains("pose"), "refused for another reason: {err}");
        return;
    }
    let (regions, b, share) = mask_shape(&out.join("mask_front.png"));
    assert_eq!(regions, 1, "the mask is one region");
    assert!(b[0] >= x_range.0 && b[2] <= x_range.1, "mask box {b:?} outside x {x_range:?}");
    assert!(share < max_share, "the mask covers {:.1}% of the picture", share * 100.0);
    assert!(err.contains("found and segmented automatically"), "{err}");
}

#[test]
fn the_man_with_the_ball_in_basketball1_is_segmented_alone() {
    let Some(photo) = packaged_photo(BASKETBALL1, "Debian's opencv-doc") else { return };
    let dir = scratch("basketball1");
    let out = dir.join("est");
    let o = estimate_front(&photo, "700", &out, &[]);
    // He stands within x 30–160 of 640; measured: one region, 8.6% of the picture.
    assert_person_mask(&o, &out, (20, 200), 0.2);
}

#[test]
fn the_man_in_the_white_coat_in_bus_jpg_is_segmented_alone() {
    let Some(photo) = std::env::var_os("BODYSHAPE_BUS_JPG").map(PathBuf::from) else {
        eprintln!("skipped: BODYSHAPE_BUS_JPG does not name ultralytics/assets/bus.jpg");
        return;
    };
    let dir = scratch("bus");
    let out = dir.join("est");
    let o = estimate_front(&photo, "1000", &out, &[]);
    assert_person_mask(&o, &out, (30, 270), 0.15);
}

/// A synthetic photo and its plate (`synth --seed 5`, default rig, 600 × 1000).
fn synthetic_photo(dir: &Path) -> (PathBuf, PathBuf) {
    let data = dir.join("d");
    let o = bodyshape(&[
        "synth",
        "--n",
        "1",
        "--seed",
        "5",
        "--render",
        "mask,photo",
        "--views",
        "front",
        "--out",
        s(&data),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let d = data.join("000000");
    (d.join("photo_front.png"), d.join("plate_front.png"))
}

/// `img` twice, side by side, saved as `twice.png` in `dir`: two people as tall.
fn side_by_side(img: &image::RgbImage, dir: &Path) -> PathBuf {
    let (w, h) = img.dimensions();
    let twice = image::RgbImage::from_fn(2 * w, h, |x, y| *img.get_pixel(x % w, y));
    let path = dir.join("twice.png");
    twice.save(&path).expect("png");
    path
}

#[test]
fn photos_without_one_clear_whole_upright_person_are_refused() {
    let dir = scratch("people-refused");
    let (photo, plate) = synthetic_photo(&dir);
    let img = image::open(&photo).expect("photo").to_rgb8();
    let (w, h) = img.dimensions();
    let out = dir.join("est");

    let o = estimate_front(&plate, "1000", &out, &[]);
    assert_bad_input(&o, &["plate_front.png (front photo)", "no person found"], &out);

    let twice_path = side_by_side(&img, &dir);
    let o = estimate_front(&twice_path, "1000", &out, &[]);
    assert_bad_input(&o, &["twice.png (front photo)", "people 1 and 2 are about as tall", "--person N"], &out);
    let o = estimate_front(&twice_path, "1000", &out, &["--person", "3"]);
    assert_bad_input(&o, &["there is no person 3: 2 found"], &out);

    let cut = image::imageops::crop_imm(&img, 0, 0, w, h * 7 / 10).to_image();
    let cut_path = dir.join("cut.png");
    cut.save(&cut_path).expect("png");
    let o = estimate_front(&cut_path, "1000", &out, &[]);
    assert_bad_input(&o, &["cut.png (front photo)", "nobody is whole in the picture"], &out);

    let lying = image::imageops::rotate90(&img);
    let lying_path = dir.join("lying.png");
    lying.save(&lying_path).expect("png");
    let o = estimate_front(&lying_path, "1000", &out, &[]);
    assert_bad_input(&o, &["lying.png (front photo)", "not upright"], &out);
}

#[test]
fn person_n_picks_one_of_two_as_tall() {
    let dir = scratch("people-pick");
    let (photo, _) = synthetic_photo(&dir);
    let img = image::open(&photo).expect("photo").to_rgb8();
    let twice_path = side_by_side(&img, &dir);
    let w = img.width();
    let out = dir.join("est");
    let o = estimate_front(&twice_path, "1000", &out, &["--person", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (regions, b, _) = mask_shape(&out.join("mask_front.png"));
    assert_eq!(regions, 1);
    assert!(b[0] >= w, "person 2 stands in the right half: mask box {b:?}");
}
