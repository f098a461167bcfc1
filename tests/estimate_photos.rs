//! End-to-end: `bodyshape estimate` on photos — large pictures at reduced
//! resolution, uncalibrated and tilted phones, arms hanging down, background plates
//! and their refusals, a phone JPEG's EXIF focal length.

mod common;

use common::{assert_bad_input_at as assert_bad_input, bodyshape, s, scratch, stderr};
use std::path::PathBuf;

/// `estimate` on uncalibrated synthetic photos of one body (`synth --seed SEED`)
/// seen by docs/rigs/phone.json (2.6 m away, 1.3 m up, f = 1000 px) in `views`
/// (front, or front and side), segmented automatically, with `--focal-px 1000` and
/// the true height: its result.json, the true measurements and its standard error.
fn estimate_uncalibrated_phone_photos(
    name: &str,
    seed: &str,
    views: &[&str],
) -> (serde_json::Value, serde_json::Value, String) {
    estimate_uncalibrated_photos(name, "phone.json", seed, views)
}

/// [`estimate_uncalibrated_phone_photos`] through another rig of docs/rigs.
fn estimate_uncalibrated_photos(
    name: &str,
    rig: &str,
    seed: &str,
    views: &[&str],
) -> (serde_json::Value, serde_json::Value, String) {
    let dir = scratch(name);
    let (d, truth) = common::synth_on_rig(&dir, rig, seed, views);
    let h = format!("{}", truth["measurements"]["height_m"].as_f64().expect("height"));
    let out = dir.join("est");
    let photos: Vec<(String, PathBuf)> =
        views.iter().map(|v| (format!("--{v}"), d.join(format!("photo_{v}.png")))).collect();
    let mut args = vec!["estimate", "--focal-px", "1000", "--height-m", &h, "--out", s(&out)];
    for (flag, photo) in &photos {
        args.extend([flag.as_str(), s(photo)]);
    }
    let o = bodyshape(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = serde_json::from_slice(&std::fs::read(out.join("result.json")).expect("result")).expect("json");
    (r, truth["measurements"].clone(), stderr(&o))
}

/// An uncalibrated photo taken nearer than the default rig's 4 m (docs/rigs/phone.json:
/// 2.6 m, f = 1000 px), segmented automatically: the camera is placed from the
/// person's silhouette, so the photo is segmented before anyone knows where a person
/// can stand in it. Segmented inside the default rig's person box instead (a camera
/// 4 m away), the person came out cut to a third of her height (rows 631–838 of
/// 542–1165) and the fit was refused (IoU 0.53).
#[test]
fn uncalibrated_photo_from_nearer_than_the_default_rig() {
    let (r, m, _) = estimate_uncalibrated_phone_photos("uncalibrated-near", "11", &["front"]);
    let iou = r["fit"]["silhouette_iou"]["front"].as_f64().expect("iou");
    let dv = r["volume_l"].as_f64().expect("v") / m["volume_l"].as_f64().expect("v") - 1.0;
    // Measured: IoU 0.991, volume −0.2% (with the true camera +0.4%, two views).
    assert!(iou > 0.97 && dv.abs() < 0.03, "IoU {iou}, volume {:+.1}%", dv * 100.0);
}

/// Two uncalibrated photos (front and side, docs/rigs/phone.json: 2.6 m, 1.3 m up):
/// each camera is placed from its own silhouette first, which put this front camera
/// 11 cm too near (the nearer foot's depth is a guess), so the two views disagreed
/// and the volume read −4.0%. Placed again from the body fitted to both views, both
/// cameras come within 2 cm of where they stood.
#[test]
fn uncalibrated_front_and_side_photos_agree_on_their_cameras() {
    let (r, m, err) = estimate_uncalibrated_phone_photos("uncalibrated-two", "2024", &["front", "side"]);
    assert!(err.contains("placed again from the body"), "{err}");
    assert_phone_cameras_and_volume(&r, &m, 0.03, 0.98);
}

/// Two uncalibrated photos from a phone tilted down, 7° for the front picture and 2°
/// for the side one (docs/rigs/phone-tilted-7-2.json). Read as level cameras, the feet
/// seen further away than the head made a body with a larger trunk and smaller legs
/// (with both at 7°: volume +5.4% over 8 pairs, waist +41 mm, IoU 0.90–0.95). The tilt
/// is searched (`--camera-tilt auto`, the default), first one for both views (here
/// 4.2°, cameras 136 and 109 mm off), then each view's own (measured: front 8.3°, side
/// 3.2°, cameras 66 and 58 mm off, IoU 0.991 both, volume −1.0%).
#[test]
fn uncalibrated_photos_from_a_tilted_phone_find_each_tilt() {
    let (r, m, err) =
        estimate_uncalibrated_photos("uncalibrated-tilted", "phone-tilted-7-2.json", "2024", &["front", "side"]);
    let said = err.lines().find(|l| l.contains("tilt was searched")).unwrap_or_else(|| panic!("{err}"));
    for (view, truth) in [("front", 7.0), ("side", 2.0)] {
        let rows: Vec<Vec<f64>> =
            serde_json::from_value(r["cameras"]["views"][view]["rotation"].clone()).expect("rotation");
        let tilt = (-rows[2][1]).asin().to_degrees();
        assert!((tilt - truth).abs() < 2.0, "{view} camera tilted {tilt:.1}° down, not {truth}°: {said}");
    }
    assert_phone_cameras_and_volume(&r, &m, 0.1, 0.97);
}

/// The phone rig's cameras (front at (0, 1.3, 2.6) m, side at (2.6, 1.3, 0)) as an
/// uncalibrated estimate `r` placed them, each within `within_m` and fitting at IoU
/// over `min_iou`, and its volume within 2% of the truth's measurements `m`.
fn assert_phone_cameras_and_volume(r: &serde_json::Value, m: &serde_json::Value, within_m: f64, min_iou: f64) {
    for (view, at) in [("front", [0.0, 1.3, 2.6]), ("side", [2.6, 1.3, 0.0])] {
        let p: Vec<f64> = serde_json::from_value(r["cameras"]["views"][view]["position"].clone()).expect("position");
        let off = p.iter().zip(at).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
        assert!(off < within_m, "{view} camera at {p:?}, {:.0} mm from where it stood", off * 1e3);
        let iou = r["fit"]["silhouette_iou"][view].as_f64().expect("iou");
        assert!(iou > min_iou, "{view}: IoU {iou}");
    }
    let dv = r["volume_l"].as_f64().expect("v") / m["volume_l"].as_f64().expect("v") - 1.0;
    assert!(dv.abs() < 0.02, "volume {:+.1}%", dv * 100.0);
}

#[test]
fn estimate_from_photos_and_background_plates_refuses_bad_plates() {
    let dir = scratch("plates");
    let o = bodyshape(&["synth", "--n", "1", "--seed", "12", "--render", "mask,photo", "--out", s(&dir.join("d"))]);
    assert!(o.status.success(), "{}", stderr(&o));
    let d = dir.join("d/000000");
    let (photo, plate, cams) = (d.join("photo_front.png"), d.join("plate_front.png"), d.join("cameras.json"));
    // Estimates from the photo and its plate into `out`, with `extra` arguments.
    let estimate = |out: &std::path::Path, extra: &[&str]| {
        let mut args = vec!["estimate", "--front", s(&photo), "--front-bg", s(&plate), "--cameras", s(&cams)];
        args.extend_from_slice(extra);
        args.extend(["--out", s(out)]);
        let o = bodyshape(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    let out = dir.join("est");
    estimate(&out, &[]);
    // The mask background subtraction made is the one used, and it matches the render's.
    let used = image::open(out.join("mask_front.png")).expect("mask").to_luma8();
    let truth = image::open(d.join("mask_front.png")).expect("mask").to_luma8();
    let (mut inter, mut union) = (0usize, 0usize);
    for (a, b) in used.as_raw().iter().zip(truth.as_raw()) {
        inter += usize::from(*a > 127 && *b > 127);
        union += usize::from(*a > 127 || *b > 127);
    }
    assert!(inter as f64 / union as f64 > 0.97, "IoU {}", inter as f64 / union as f64);
    // With the edge and shading terms: the result says they were used, and the body
    // keeps its measured height within 1 cm of the silhouette-only estimate's.
    let with_terms = dir.join("terms");
    estimate(&with_terms, &["--photo-terms"]);
    let read = |p: &std::path::Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p.join("result.json")).expect("result")).expect("json")
    };
    let (a, b) = (read(&out), read(&with_terms));
    assert_eq!(a["fit"]["photo_terms"], false, "{a}");
    assert_eq!(b["fit"]["photo_terms"], true, "{b}");
    let height = |r: &serde_json::Value| r["height_m"].as_f64().expect("height");
    assert!((height(&a) - height(&b)).abs() < 0.01, "{} vs {}", height(&a), height(&b));
    // No plate: the person is segmented from the photo, and the result says so.
    let auto = dir.join("auto");
    let o = bodyshape(&["estimate", "--front", s(&photo), "--cameras", s(&cams), "--out", s(&auto), "--no-refine"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(auto.join("result.json")).expect("result")).expect("json");
    assert!(r["warnings"].to_string().contains("segmented automatically"), "{r}");
    let seg = image::open(auto.join("mask_front.png")).expect("mask").to_luma8();
    let (mut inter, mut union) = (0usize, 0usize);
    for (a, b) in seg.as_raw().iter().zip(truth.as_raw()) {
        inter += usize::from(*a > 127 && *b > 127);
        union += usize::from(*a > 127 || *b > 127);
    }
    assert!(inter as f64 / union as f64 > 0.97, "segmented IoU {}", inter as f64 / union as f64);
    // A plate of another size; a photo as its own plate (nobody in it); --side-bg alone.
    let small = dir.join("small.png");
    image::RgbImage::new(60, 100).save(&small).expect("write");
    let bad = dir.join("bad");
    let o = bodyshape(&[
        "estimate",
        "--front",
        s(&photo),
        "--front-bg",
        s(&small),
        "--cameras",
        s(&cams),
        "--out",
        s(&bad),
    ]);
    assert_bad_input(&o, &["small.png", "60×100"], &bad);
    let o = bodyshape(&[
        "estimate",
        "--front",
        s(&plate),
        "--front-bg",
        s(&plate),
        "--cameras",
        s(&cams),
        "--out",
        s(&bad),
    ]);
    assert_bad_input(&o, &["plate_front.png", "empty"], &bad);
    let o =
        bodyshape(&["estimate", "--front", s(&photo), "--side-bg", s(&plate), "--cameras", s(&cams), "--out", s(&bad)]);
    assert_bad_input(&o, &["--side-bg needs --side"], &bad);

    // Uncalibrated: a focal length and the person's height place a level camera.
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("truth.json")).expect("truth")).expect("json");
    let height = truth["measurements"]["height_m"].as_f64().expect("height");
    let o =
        bodyshape(&["estimate", "--front", s(&photo), "--front-bg", s(&plate), "--focal-px", "1100", "--out", s(&bad)]);
    assert_bad_input(&o, &["--focal-px needs --height-m"], &bad);
    let h = format!("{height}");
    let args = ["estimate", "--front", s(&photo), "--front-bg", s(&plate), "--focal-px", "1100", "--height-m", &h];
    let o = bodyshape(&[&args[..], &["--out", s(&dir.join("uncalibrated"))]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("uncalibrated/result.json")).expect("result")).expect("json");
    let volume = truth["measurements"]["volume_l"].as_f64().expect("volume");
    let dv = (r["volume_l"].as_f64().expect("volume") / volume - 1.0).abs();
    assert!(dv < 0.03, "volume off by {:.1}% with an estimated camera", dv * 100.0);
    let z = r["cameras"]["views"]["front"]["position"][2].as_f64().expect("camera z");
    assert!((z - 4.0).abs() < 0.15, "camera distance estimated as {z} m (4 m)");
}

/// `jpeg` with an EXIF APP1 segment (little-endian TIFF) saying FocalLengthIn35mmFilm
/// = `f35` mm, spliced in after the start-of-image marker.
fn with_exif_focal_35mm(jpeg: &[u8], f35: u16) -> Vec<u8> {
    let mut t: Vec<u8> = b"II".to_vec();
    t.extend_from_slice(&42u16.to_le_bytes());
    t.extend_from_slice(&8u32.to_le_bytes());
    // IFD0: the Exif IFD pointer (→ 26).
    t.extend_from_slice(&1u16.to_le_bytes());
    t.extend_from_slice(&0x8769u16.to_le_bytes());
    t.extend_from_slice(&4u16.to_le_bytes());
    t.extend_from_slice(&1u32.to_le_bytes());
    t.extend_from_slice(&26u32.to_le_bytes());
    t.extend_from_slice(&0u32.to_le_bytes());
    // Exif IFD: FocalLengthIn35mmFilm, SHORT.
    t.extend_from_slice(&1u16.to_le_bytes());
    t.extend_from_slice(&0xA405u16.to_le_bytes());
    t.extend_from_slice(&3u16.to_le_bytes());
    t.extend_from_slice(&1u32.to_le_bytes());
    t.extend_from_slice(&f35.to_le_bytes());
    t.extend_from_slice(&[0, 0, 0, 0, 0, 0]);
    let mut out = jpeg[..2].to_vec();
    out.extend_from_slice(&[0xFF, 0xE1]);
    out.extend_from_slice(&((t.len() + 8) as u16).to_be_bytes());
    out.extend_from_slice(b"Exif\0\0");
    out.extend_from_slice(&t);
    out.extend_from_slice(&jpeg[2..]);
    out
}

#[test]
fn phone_picture_jpeg_with_exif_focal_length() {
    let dir = scratch("exif");
    let o = bodyshape(&[
        "synth",
        "--n",
        "1",
        "--seed",
        "13",
        "--render",
        "mask,photo",
        "--views",
        "front",
        "--out",
        s(&dir.join("d")),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let d = dir.join("d/000000");
    // The photo as a phone would store it: JPEG (quality 90) with the focal length in EXIF.
    let photo = image::open(d.join("photo_front.png")).expect("photo").to_rgb8();
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90).encode_image(&photo).expect("jpeg");
    // The default rig's 1100 px over a 600 × 1000 picture: 40.8 mm equivalent.
    let phone = dir.join("phone.jpg");
    std::fs::write(&phone, with_exif_focal_35mm(&jpeg, 41)).expect("write");
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("truth.json")).expect("truth")).expect("json");
    let m = &truth["measurements"];
    let bad = dir.join("bad");
    let o = bodyshape(&["estimate", "--front", s(&phone), "--out", s(&bad)]);
    assert_bad_input(&o, &["phone.jpg", "EXIF", "--height-m"], &bad);
    let h = format!("{}", m["height_m"].as_f64().expect("height"));
    let out = dir.join("est");
    let o = bodyshape(&["estimate", "--front", s(&phone), "--height-m", &h, "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("result.json")).expect("result")).expect("json");
    let fx = r["cameras"]["views"]["front"]["fx"].as_f64().expect("fx");
    assert!((fx - 1100.0).abs() < 15.0, "focal {fx} px from EXIF");
    // Front only from an automatically segmented JPEG. Its blocks ring in the pockets
    // of background between the arms and the body, which the flood could not enter
    // and which were filled as the person: 5.8% of volume here before JPEGs were
    // flooded through a 3 × 3 median (`segment::Compression`), 1.1% now, as from
    // the exact mask with the true camera.
    let dv = (r["volume_l"].as_f64().expect("v") / m["volume_l"].as_f64().expect("v") - 1.0).abs();
    assert!(dv < 0.03, "volume off by {:.1}% ({})", dv * 100.0, dir.display());
    // `reshape` reads the same focal length from the photo's EXIF.
    let reshaped = dir.join("heavier.png");
    let reshape = ["reshape", "--photo", s(&phone), "--delta-mass-kg", "5", "--json", "--out", s(&reshaped)];
    assert_bad_input(&bodyshape(&reshape), &["phone.jpg", "EXIF", "--height-m"], &reshaped);
    let o = bodyshape(&[&reshape[..], &["--height-m", &h]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(r["fit"]["camera_estimated"], true, "{r}");
    let fx = r["fit"]["camera"]["fx"].as_f64().expect("fx");
    assert!((fx - 1100.0).abs() < 15.0, "reshape: focal {fx} px from EXIF");
    assert_eq!(image::image_dimensions(&reshaped).expect("png"), (600, 1000));
}
