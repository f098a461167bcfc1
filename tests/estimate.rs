//! End-to-end: `bodyshape demo` (truth vs estimate), `bodyshape estimate` with its
//! bad inputs, and `bodyshape weight-change` between estimates — each a one-line error naming the file and the problem, exit code 2,
//! and no output folder.

mod common;

use common::{assert_bad_input_at as assert_bad_input, bodyshape, s, scratch, stderr, write_mask};
use std::path::{Path, PathBuf};

/// `from`'s mask_front.png and mask_side.png grown by one pixel (4-neighbours, which
/// moves an outline 0.7–1 px), written under the same names into `to` (created).
fn write_grown_masks(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("scratch");
    for view in ["front", "side"] {
        let name = format!("mask_{view}.png");
        let mask = image::open(from.join(&name)).expect("mask").to_luma8();
        let body =
            |x: i64, y: i64| x >= 0 && y >= 0 && mask.get_pixel_checked(x as u32, y as u32).is_some_and(|p| p[0] > 127);
        write_mask(&to.join(&name), mask.width(), mask.height(), |x, y| {
            let (x, y) = (x as i64, y as i64);
            let near = [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|(dx, dy)| body(x + dx, y + dy));
            if near { 255 } else { 0 }
        });
    }
}

#[test]
fn demo_estimates_its_person_and_estimate_refuses_bad_input() {
    let dir = scratch("estimate");
    let demo = dir.join("demo");
    the_demo_estimates_its_person(&dir, &demo);
    masks_in_other_encodings_read_as_the_same(&dir, &demo);
    let out = bad_masks_and_cameras_are_refused(&dir, &demo);
    weight_change_between_estimates(&dir, &demo, &out);
}

/// The demo (into `demo`) and its estimate: the outputs, the report, the height
/// against the truth, and what a mask a pixel too large costs.
fn the_demo_estimates_its_person(dir: &Path, demo: &Path) {
    let o = bodyshape(&["demo", "--out", s(demo)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("truth") && table.contains("estimate") && table.contains("waist girth"), "{table}");
    let result: serde_json::Value =
        serde_json::from_slice(&std::fs::read(demo.join("estimate/result.json")).expect("result.json")).expect("json");
    for mesh in ["mesh.obj", "mesh.ply", "mesh.glb", "mesh_standard.obj"] {
        assert!(std::fs::metadata(demo.join("estimate").join(mesh)).is_ok_and(|m| m.len() > 100_000), "{mesh}");
    }
    // The report: one self-contained page with the masks, overlays, three renders and the table.
    let html = std::fs::read_to_string(demo.join("estimate/report.html")).expect("report.html");
    assert_eq!(html.matches("<img ").count(), 7, "2 masks + 2 overlays + 3 renders");
    assert_eq!(html.matches("src=\"data:image/png;base64,").count(), 7);
    assert!(!html.contains("http://") && !html.contains("https://"), "the report must not need the network");
    for needle in ["waist girth", "waist_circ_m", "stature", "three-quarter"] {
        assert!(html.contains(needle), "{needle} missing from report.html");
    }
    for k in
        ["height_m", "volume_l", "mass_kg", "density_kg_per_l", "chest_circ_m", "waist_circ_m", "hip_circ_m", "shape"]
    {
        assert!(!result[k].is_null(), "{k} in {result}");
    }
    for view in ["front", "side"] {
        let iou = result["fit"]["silhouette_iou"][view].as_f64().expect("iou");
        assert!(iou > 0.97, "{view} IoU {iou}");
        assert!(demo.join(format!("estimate/overlay_{view}.png")).is_file());
    }
    // The demo's person is the truth: the estimate is within a centimetre in height.
    let truth: serde_json::Value = {
        let o = bodyshape(&["measure", s(&demo.join("mesh_standard.obj")), "--json"]);
        serde_json::from_slice(&o.stdout).expect("json")
    };
    let dh = (result["height_m"].as_f64().expect("h") - truth["height_m"].as_f64().expect("h")).abs();
    assert!(dh < 0.01, "height off by {dh} m");
    // `volume_per_mask_pixel_l` says what a segmentation one pixel too large costs
    // taken as exact: the demo's masks grown by one pixel (4-neighbours) move the
    // volume by about that with `--mask-offset off` (by default the offset is taken
    // out: `estimate_takes_out_the_offset_of_grown_masks`).
    let per_pixel = result["volume_per_mask_pixel_l"].as_f64().expect("volume_per_mask_pixel_l");
    let grown = dir.join("grown");
    write_grown_masks(demo, &grown);
    let (grown_result, _) =
        estimate_masks_with(&grown, &demo.join("cameras.json"), &grown.join("estimate"), &["--mask-offset", "off"]);
    let dv = grown_result["volume_l"].as_f64().expect("volume") - result["volume_l"].as_f64().expect("volume");
    assert!(
        dv > 0.6 * per_pixel && dv < 1.2 * per_pixel,
        "growing the masks by a pixel moved the volume by {dv:.2} L; result.json says {per_pixel:.2} L per pixel"
    );
}

/// Masks in the other common encodings read as the demo's masks.
fn masks_in_other_encodings_read_as_the_same(dir: &Path, demo: &Path) {
    // Masks in the other common encodings read as the same masks: 0/1 values (with a
    // warning), an alpha channel over white (transparency is background), a
    // segmenter's cut-out (colours inside the person, read by its alpha, with a warning)
    // and a mask with a bag beside the person (left out, with a warning).
    let regress_only = |front: &Path, side: &Path, out: &Path| {
        let cams = demo.join("cameras.json");
        let o = bodyshape(&[
            "estimate",
            "--front",
            s(front),
            "--side",
            s(side),
            "--cameras",
            s(&cams),
            "--out",
            s(out),
            "--no-refine",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let r: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("result.json")).expect("result.json")).expect("json");
        r
    };
    let plain = regress_only(&demo.join("mask_front.png"), &demo.join("mask_side.png"), &dir.join("plain"));
    let encoded = dir.join("encoded");
    std::fs::create_dir_all(&encoded).expect("scratch");
    for view in ["front", "side"] {
        let m = image::open(demo.join(format!("mask_{view}.png"))).expect("mask").to_luma8();
        let zero_one =
            image::GrayImage::from_fn(m.width(), m.height(), |i, j| image::Luma([(m.get_pixel(i, j)[0] > 127) as u8]));
        zero_one.save(encoded.join(format!("01_{view}.png"))).expect("png");
        let alpha =
            image::RgbaImage::from_fn(m.width(), m.height(), |i, j| image::Rgba([255, 255, 255, m.get_pixel(i, j)[0]]));
        alpha.save(encoded.join(format!("alpha_{view}.png"))).expect("png");
        let cut_out = image::RgbaImage::from_fn(m.width(), m.height(), |i, j| {
            let body = m.get_pixel(i, j)[0] > 127;
            let colour = [(60 + (i + 3 * j) % 120) as u8, (40 + (2 * i + j) % 90) as u8, 90];
            if body { image::Rgba([colour[0], colour[1], colour[2], 255]) } else { image::Rgba([0, 0, 0, 0]) }
        });
        cut_out.save(encoded.join(format!("cut_{view}.png"))).expect("png");
        // A bag on the floor beside the person: left out, with a warning.
        let bag = image::GrayImage::from_fn(m.width(), m.height(), |i, j| {
            let bag = (20..60).contains(&i) && (930..990).contains(&j);
            image::Luma([if bag { 255 } else { m.get_pixel(i, j)[0] }])
        });
        bag.save(encoded.join(format!("bag_{view}.png"))).expect("png");
    }
    for kind in ["01", "alpha", "cut", "bag"] {
        let out = encoded.join(format!("out_{kind}"));
        let r =
            regress_only(&encoded.join(format!("{kind}_front.png")), &encoded.join(format!("{kind}_side.png")), &out);
        assert_eq!(r["height_m"], plain["height_m"], "{kind} mask");
        assert_eq!(r["shape"], plain["shape"], "{kind} mask");
        let warned = r["warnings"].as_array().expect("warnings").iter().any(|w| {
            w.as_str().is_some_and(|w| {
                w.contains("0/1 mask") || w.contains("alpha channel was read") || w.contains("2400 px")
            })
        });
        assert_eq!(warned, kind != "alpha", "{kind}: {}", r["warnings"]);
    }
}

/// Bad masks and camera files are refused, each with one line naming the file, and
/// nothing written; a previous estimate is replaced atomically. Returns that
/// estimate's folder.
fn bad_masks_and_cameras_are_refused(dir: &Path, demo: &Path) -> PathBuf {
    let (front, side, cams) = (demo.join("mask_front.png"), demo.join("mask_side.png"), demo.join("cameras.json"));
    let out = dir.join("out");
    let run = |front: &Path, cams: &Path, out: &Path| {
        bodyshape(&["estimate", "--front", s(front), "--side", s(&side), "--cameras", s(cams), "--out", s(out)])
    };
    let bad = |name: &str, f: &dyn Fn(u32, u32) -> u8| {
        let p = dir.join(name);
        write_mask(&p, 600, 1000, f);
        p
    };
    // Not an image.
    let junk = dir.join("junk.png");
    std::fs::write(&junk, b"not a png").expect("write");
    assert_bad_input(&run(&junk, &cams, &out), &["junk.png", "not a readable"], &out);
    // Size that does not match the camera.
    let small = dir.join("small.png");
    write_mask(&small, 300, 500, |i, j| u8::from((100..200).contains(&i) && (100..400).contains(&j)) * 255);
    assert_bad_input(&run(&small, &cams, &out), &["small.png", "300×500", "600×1000"], &out);
    // Empty, nearly everything, cut off, two people, a photo.
    assert_bad_input(&run(&bad("empty.png", &|_, _| 0), &cams, &out), &["empty.png", "empty"], &out);
    assert_bad_input(&run(&bad("full.png", &|_, _| 255), &cams, &out), &["full.png", "covers"], &out);
    let cut = bad("cut.png", &|i, j| u8::from(i < 100 && (200..800).contains(&j)) * 255);
    assert_bad_input(&run(&cut, &cams, &out), &["cut.png", "border"], &out);
    let two = bad("two.png", &|i, j| {
        u8::from(((100..200).contains(&i) || (350..450).contains(&i)) && (200..800).contains(&j)) * 255
    });
    assert_bad_input(&run(&two, &cams, &out), &["two.png", "two large blobs"], &out);
    let photo = bad("photo.png", &|i, j| ((i * 7 + j * 3) % 200 + 30) as u8);
    assert_bad_input(&run(&photo, &cams, &out), &["photo.png", "photo"], &out);
    // A camera file that breaks the conventions.
    let text = std::fs::read_to_string(&cams).expect("cameras");
    let broken = dir.join("broken.json");
    std::fs::write(
        &broken,
        text.replacen("\"fx\": 1100.0", "\"fx\": -1.0", 1).replacen("\"fx\": 1100", "\"fx\": -1", 1),
    )
    .expect("write");
    assert_bad_input(&run(&front, &broken, &out), &["broken.json"], &out);
    let malformed = dir.join("malformed.json");
    std::fs::write(&malformed, "{ not json").expect("write");
    assert_bad_input(&run(&front, &malformed, &out), &["malformed.json"], &out);
    // A missing required option.
    let o = bodyshape(&["estimate", "--side", s(&side), "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--front"), "{}", stderr(&o));
    // An existing folder that is not an estimate.
    let other = dir.join("other");
    std::fs::create_dir_all(&other).expect("dir");
    std::fs::write(other.join("keep.txt"), "mine").expect("write");
    let o = run(&front, &cams, &other);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--overwrite"), "{}", stderr(&o));
    assert!(other.join("keep.txt").is_file(), "the user's folder is untouched");
    // A previous estimate is replaced, atomically: no temporary folders remain.
    let first = run(&front, &cams, &out);
    assert!(first.status.success(), "{}", stderr(&first));
    let second = run(&front, &cams, &out);
    assert!(second.status.success(), "{}", stderr(&second));
    let leftovers: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    out
}

/// `weight-change` between the demo's estimate and the masks' (`out`), refusals of
/// a different person or a missing result, and `weight-change-eval`.
fn weight_change_between_estimates(dir: &Path, demo: &Path, out: &Path) {
    // weight-change: the same pictures twice give no change, inside the interval (the
    // demo estimated from photos and plates, this one from the rendered masks: the two
    // estimates agree to 0.2 kg; the same estimate twice gives exactly none).
    let render = dir.join("displacement.png");
    let o = bodyshape(&["weight-change", "--before", s(out), "--after", s(&demo.join("estimate")), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let wc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!(wc["mass_change_kg"].as_f64().expect("mass change").abs() < 0.2, "{wc}");
    let o = bodyshape(&["weight-change", "--before", s(out), "--after", s(out), "--json", "--render", s(&render)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let wc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(image::image_dimensions(&render).expect("png"), (600, 500));
    assert!(wc["displacement_render"]["largest_m"].as_f64().expect("largest") < 1e-6, "{wc}");
    let dm = wc["mass_change_kg"].as_f64().expect("mass change");
    let interval = wc["mass_change_interval_kg"].as_array().expect("interval");
    let (lo, hi) = (interval[0].as_f64().expect("lo"), interval[1].as_f64().expect("hi"));
    assert!(dm.abs() < 1e-9 && lo < 0.0 && hi > 0.0, "{wc}");
    assert_eq!(wc["interval_probability"], 0.9);
    assert!(wc["girth_change_m"]["waist"].as_f64().is_some(), "{wc}");
    // A different person (5 cm taller) is refused unless --force; a folder without
    // result.json is named.
    let taller = dir.join("taller");
    std::fs::create_dir_all(&taller).expect("dir");
    let mut r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("result.json")).expect("read")).expect("json");
    r["height_m"] = serde_json::json!(r["height_m"].as_f64().expect("h") + 0.05);
    std::fs::write(taller.join("result.json"), r.to_string()).expect("write");
    let o = bodyshape(&["weight-change", "--before", s(out), "--after", s(&taller)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--force") && stderr(&o).contains("5.0 cm"), "{}", stderr(&o));
    let o = bodyshape(&["weight-change", "--before", s(out), "--after", s(&taller), "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = bodyshape(&["weight-change", "--before", s(out), "--after", s(&dir.join("nowhere"))]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("nowhere") && stderr(&o).contains("result.json"), "{}", stderr(&o));
    // The synthetic weight-change evaluation runs and reports its numbers.
    let o = bodyshape(&["weight-change-eval", "--n", "1", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ev: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!(ev["mass_change_mae_kg"].as_f64().is_some_and(f64::is_finite), "{ev}");
    let true_change = ev["pairs"][0]["true_kg"].as_f64().expect("pair").abs();
    assert!((2.0..20.0).contains(&true_change), "{ev}");
}

/// Another studio: cameras farther (5 m), higher (1.3 m), tilted down 3° and with a
/// longer lens than the default rig the regressor was trained around.
fn other_rig(default: &serde_json::Value) -> serde_json::Value {
    let mut rig = default.clone();
    let tilt = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), 3f64.to_radians()).into_inner();
    for (name, view) in rig["views"].as_object_mut().expect("views") {
        let p = &view["position"];
        let (x, z) = (p[0].as_f64().expect("x"), p[2].as_f64().expect("z"));
        let scale = 5.0 / (x * x + z * z).sqrt();
        view["position"] = serde_json::json!([x * scale, 1.3, z * scale]);
        view["fx"] = serde_json::json!(1300.0);
        view["fy"] = serde_json::json!(1300.0);
        let r: Vec<Vec<f64>> = serde_json::from_value(view["rotation"].clone()).expect("rotation");
        let r = nalgebra::Matrix3::from_fn(|i, j| r[i][j]);
        let t = tilt * r; // pitch about the camera's own x axis (down: the image moves up)
        view["rotation"] =
            serde_json::json!((0..3).map(|i| (0..3).map(|j| t[(i, j)]).collect::<Vec<_>>()).collect::<Vec<_>>());
        assert!(name == "front" || name == "side");
    }
    rig
}

/// The default rig as `synth` writes it (into `dir`/default), as JSON.
fn default_rig_json(dir: &Path) -> serde_json::Value {
    let o = bodyshape(&["synth", "--n", "1", "--seed", "11", "--out", s(&dir.join("default"))]);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(&std::fs::read_to_string(dir.join("default/000000/cameras.json")).expect("cameras"))
        .expect("json")
}

/// Asserts a sample's estimate is within 5 mm of its height, 2% of its volume and
/// 15 mm of its waist (errors as [`estimate_errors`] returns them).
fn assert_close_to_truth(sample: usize, (dh, dv, dw): (f64, f64, f64)) {
    assert!(
        dh < 0.005 && dv < 0.02 && dw < 0.015,
        "sample {sample}: height off by {:.1} mm, volume by {:.2}%, waist by {:.1} mm",
        dh * 1e3,
        dv * 100.0,
        dw * 1e3
    );
}

#[test]
fn estimate_generalises_to_another_camera_rig() {
    let dir = scratch("rig");
    // The default rig as synth writes it, then moved.
    let default = default_rig_json(&dir);
    let rig_path = dir.join("rig.json");
    std::fs::write(&rig_path, serde_json::to_string_pretty(&other_rig(&default)).expect("json")).expect("write");
    let data = dir.join("data");
    let o = bodyshape(&["synth", "--n", "3", "--seed", "11", "--cameras", s(&rig_path), "--out", s(&data)]);
    assert!(o.status.success(), "{}", stderr(&o));
    for i in 0..3 {
        let (dh, dv, _) = estimate_errors(&data.join(format!("{i:06}")), &rig_path, &dir.join(format!("estimate{i}")));
        assert!(dh < 0.01 && dv < 0.03, "sample {i}: height off by {:.1} mm, volume by {:.1}%", dh * 1e3, dv * 100.0);
    }
}

/// A studio whose side camera stands at −x and sees the body's right side (the
/// default rig's side camera mirrored), where the regressors were trained with the
/// left side in view: `estimate` regresses the mirror image and refines the views as
/// photographed. Read unmirrored, the first of these bodies came out 17 mm too tall
/// and 10% too large in volume (43 mm mean vertex error over 16 bodies, against
/// 1.8 mm mirrored). Uncalibrated, the side is read from the pictures.
#[test]
fn estimate_reads_a_side_camera_on_the_right() {
    let dir = scratch("right-side");
    let mut rig = default_rig_json(&dir);
    let side = &mut rig["views"]["side"];
    side["position"] = serde_json::json!([-4.0, 1.0, 0.0]);
    side["rotation"] = serde_json::json!([[0, 0, 1], [0, -1, 0], [1, 0, 0]]);
    let rig_path = dir.join("rig.json");
    std::fs::write(&rig_path, serde_json::to_string_pretty(&rig).expect("json")).expect("write");
    let data = dir.join("data");
    let o = bodyshape(&["synth", "--n", "3", "--seed", "4242", "--cameras", s(&rig_path), "--out", s(&data)]);
    assert!(o.status.success(), "{}", stderr(&o));
    for i in 0..3 {
        let out = dir.join(format!("estimate{i}"));
        assert_close_to_truth(i, estimate_errors(&data.join(format!("{i:06}")), &rig_path, &out));
        let result: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).expect("result")).expect("json");
        assert_eq!(result["fit"]["regressed_mirrored"], serde_json::json!(true), "{result}");
        assert!(
            result["warnings"].as_array().expect("warnings").iter().all(|w| !w.as_str().unwrap_or("").contains("away"))
        );
    }
    // Without a camera file (the default rig assumed, its side camera at +x) the
    // side picture is read from the other side when that reading fits far better.
    let sample = data.join("000000");
    let (front, side) = (sample.join("mask_front.png"), sample.join("mask_side.png"));
    let estimate = |cameras: Option<&Path>, out: &Path| {
        let mut args = vec!["estimate", "--front", s(&front), "--side", s(&side), "--out", s(out)];
        if let Some(c) = cameras {
            args.extend(["--cameras", s(c)]);
        }
        let o = bodyshape(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        o
    };
    let out = dir.join("uncalibrated");
    let o = estimate(None, &out);
    assert!(stderr(&o).contains("shows the body's right side"), "{}", stderr(&o));
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).expect("readable")).expect("json")
    };
    let (result, truth) = (read(&out.join("result.json")), read(&sample.join("truth.json")));
    let dh =
        (result["height_m"].as_f64().expect("height") - truth["measurements"]["height_m"].as_f64().expect("h")).abs();
    assert!(dh < 0.005, "uncalibrated: height off by {:.1} mm", dh * 1e3);
    // A camera file that puts the side camera on the wrong side fits badly (IoU
    // 0.68): refused, and the error says which camera to check.
    let misplaced = dir.join("misplaced");
    let wrong_rig = dir.join("default/000000/cameras.json");
    let o = bodyshape(&[
        "estimate",
        "--front",
        s(&front),
        "--side",
        s(&side),
        "--cameras",
        s(&wrong_rig),
        "--out",
        s(&misplaced),
    ]);
    assert_bad_input(&o, &["mask_side.png", "check that camera's position"], &misplaced);
}

/// Views of any name: a studio with a front camera, a side camera named "left" and a
/// back camera. The left view is regressed as the side view (its camera sees the body
/// as the side camera does) and the back view joins the refinement; a front view and
/// a back view alone (no side) measured 3.5 mm vertex error over 12 clean bodies,
/// against 11.7 mm from the front view alone (docs/commands.md, "More views").
#[test]
fn estimate_takes_views_of_any_name() {
    let dir = scratch("named-views");
    let mut rig = default_rig_json(&dir);
    let views = rig["views"].as_object_mut().expect("views");
    let side = views.remove("side").expect("side");
    views.insert("left".into(), side);
    let mut back = views["front"].clone();
    back["position"] = serde_json::json!([0.0, 1.0, -4.0]);
    back["rotation"] = serde_json::json!([[-1, 0, 0], [0, -1, 0], [0, 0, 1]]);
    views.insert("back".into(), back);
    let rig_path = dir.join("rig.json");
    std::fs::write(&rig_path, serde_json::to_string_pretty(&rig).expect("json")).expect("write");
    let data = dir.join("data");
    let o = bodyshape(&["synth", "--n", "1", "--seed", "4243", "--cameras", s(&rig_path), "--out", s(&data)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let sample = data.join("000000");
    let mask = |v: &str| format!("{v}={}", s(&sample.join(format!("mask_{v}.png"))));
    let front = sample.join("mask_front.png");
    let out = dir.join("estimate");
    let o = bodyshape(&[
        "estimate",
        "--front",
        s(&front),
        "--view",
        &mask("left"),
        "--view",
        &mask("back"),
        "--cameras",
        s(&rig_path),
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p).expect("readable")).expect("json")
    };
    let (result, truth) = (read(&out.join("result.json")), read(&sample.join("truth.json")));
    for view in ["front", "left", "back"] {
        let iou = result["fit"]["silhouette_iou"][view].as_f64().expect("iou");
        assert!(iou > 0.97, "{view} IoU {iou}");
        assert!(out.join(format!("overlay_{view}.png")).is_file(), "overlay_{view}.png");
    }
    let warnings = result["warnings"].to_string();
    assert!(warnings.contains("left view was regressed as the side view"), "{warnings}");
    assert!(warnings.contains("back view joined the refinement only"), "{warnings}");
    let q = |v: &serde_json::Value, k: &str| v[k].as_f64().expect(k);
    let m = &truth["measurements"];
    assert_close_to_truth(
        0,
        (
            (q(&result, "height_m") - q(m, "height_m")).abs(),
            (q(&result, "volume_l") / q(m, "volume_l") - 1.0).abs(),
            (q(&result, "waist_circ_m") - q(m, "waist_circ_m")).abs(),
        ),
    );
    // What cannot be fitted is refused, naming the problem.
    let refuse = |args: &[&str], needles: &[&str]| {
        let bad_out = dir.join("refused");
        let mut all = vec!["estimate"];
        all.extend_from_slice(args);
        all.extend(["--out", s(&bad_out)]);
        assert_bad_input(&bodyshape(&all), needles, &bad_out);
    };
    let rig_arg = s(&rig_path);
    refuse(&["--view", &mask("back"), "--cameras", rig_arg], &["none of the views (back)", "from the front"]);
    refuse(&["--front", s(&front), "--view", "back", "--cameras", rig_arg], &["--view back", "NAME=PATH"]);
    refuse(&["--front", s(&front), "--view", &mask("back")], &["--view needs --cameras"]);
    refuse(&["--front", s(&front), "--view", &mask("front"), "--cameras", rig_arg], &["with --front"]);
    refuse(&["--front", s(&front), "--view", "up=x.png", "--cameras", rig_arg], &["has no view named 'up'"]);
    refuse(
        &["--front", s(&front), "--view", &mask("back"), "--view", &mask("back"), "--cameras", rig_arg],
        &["'back' is given twice"],
    );
    refuse(&["--front", s(&front), "--view-bg", "back=x.png", "--cameras", rig_arg], &["no --view back"]);
}

/// A person far from a measurement pose (`synth --wide-poses`: this one kneels and
/// turns) cannot be fitted: the fit matches the side mask with IoU 0.000, the height
/// comes out 0.9 m short. `estimate` refuses to write such a result, naming the
/// picture, unless --allow-poor-fit.
#[test]
fn estimate_refuses_a_failed_fit() {
    let dir = scratch("failed-fit");
    let data = dir.join("data");
    let o = bodyshape(&[
        "synth",
        "--n",
        "2",
        "--seed",
        "5151",
        "--wide-poses",
        "--render",
        "mask,photo",
        "--out",
        s(&data),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let sample = data.join("000001");
    let (front, side, cams) =
        (sample.join("mask_front.png"), sample.join("mask_side.png"), sample.join("cameras.json"));
    let out = dir.join("estimate");
    let args = ["estimate", "--front", s(&front), "--side", s(&side), "--cameras", s(&cams), "--out", s(&out)];
    assert_bad_input(
        &bodyshape(&args),
        &["mask_side.png", "with IoU 0.", "(under 0.8)", "measurement photo", "--allow-poor-fit"],
        &out,
    );
    // From its photos, segmented automatically, the masks are named first, with how
    // to see them (nothing is written) and the plates that would segment them.
    let (photo_front, photo_side) = (sample.join("photo_front.png"), sample.join("photo_side.png"));
    let photo_args =
        ["estimate", "--front", s(&photo_front), "--side", s(&photo_side), "--cameras", s(&cams), "--out", s(&out)];
    let o = bodyshape(&photo_args);
    assert_bad_input(
        &o,
        &[
            "photo_front.png and ",
            "photo_side.png were segmented automatically",
            "--allow-poor-fit writes mask_front.png and mask_side.png",
            "--front-bg, --side-bg",
            "measurement photo",
        ],
        &out,
    );
    assert!(!stderr(&o).contains("check mask_"), "advice to check a mask never written: {}", stderr(&o));
    let mut anyway = args.to_vec();
    anyway.push("--allow-poor-fit");
    let o = bodyshape(&anyway);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("matches the side mask poorly"), "{}", stderr(&o));
    // Its cameras are right, so the error does not blame them; a camera file whose
    // front camera stands behind the person's place looking away is named.
    let failed = bodyshape(&args);
    assert!(!stderr(&failed).contains("may be wrong"), "{}", stderr(&failed));
    assert!(!stderr(&failed).contains("segmented automatically"), "masks are not segmented: {}", stderr(&failed));
    let mut rig: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cams).expect("cameras")).expect("json");
    rig["views"]["front"]["position"][2] = serde_json::json!(-4.0);
    let turned = dir.join("turned.json");
    std::fs::write(&turned, rig.to_string()).expect("writable");
    let good = dir.join("good");
    let o = bodyshape(&["synth", "--n", "1", "--seed", "4242", "--out", s(&good)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (good_front, good_side) =
        (good.join("000000").join("mask_front.png"), good.join("000000").join("mask_side.png"));
    let out = dir.join("turned-estimate");
    let turned_args =
        ["estimate", "--front", s(&good_front), "--side", s(&good_side), "--cameras", s(&turned), "--out", s(&out)];
    assert_bad_input(
        &bodyshape(&turned_args),
        &["camera 'front' of the camera file may be wrong", "behind this camera", "(0.00, 1.00, -4.00)"],
        &out,
    );
}

/// `estimate` on `dir`'s mask_front.png and mask_side.png seen by `cameras`, into
/// `out`: its result.json (it must succeed).
fn estimate_masks(dir: &Path, cameras: &Path, out: &Path) -> serde_json::Value {
    estimate_masks_with(dir, cameras, out, &[]).0
}

/// [`estimate_masks`] with `extra` flags; also its standard error.
fn estimate_masks_with(dir: &Path, cameras: &Path, out: &Path, extra: &[&str]) -> (serde_json::Value, String) {
    let (front, side) = (dir.join("mask_front.png"), dir.join("mask_side.png"));
    let mut args = vec!["estimate", "--front", s(&front), "--side", s(&side), "--cameras", s(cameras), "--out", s(out)];
    args.extend_from_slice(extra);
    let o = bodyshape(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let result = serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).expect("readable"));
    (result.expect("json"), stderr(&o))
}

/// Masks whose outline lies a pixel outside the body's (grown by one pixel, as a
/// renderer that fills every pixel a triangle touches, or an over-segmenting
/// segmenter, makes them) enlarge the estimate by ~8% of its volume unless the
/// offset is taken out: by default (`--mask-offset auto`) it is checked for and taken
/// out from 0.5 px, `fit` fits it throughout, `off` takes the masks as exact.
#[test]
fn estimate_takes_out_the_offset_of_grown_masks() {
    let dir = scratch("mask-offset");
    let data = dir.join("data");
    let o = bodyshape(&["synth", "--n", "1", "--seed", "11", "--out", s(&data)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (sample, grown) = (data.join("000000"), dir.join("grown"));
    write_grown_masks(&sample, &grown);
    let cameras = sample.join("cameras.json");
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sample.join("truth.json")).expect("readable")).expect("json");
    let volume = |r: &serde_json::Value| {
        r["volume_l"].as_f64().expect("volume") / truth["measurements"]["volume_l"].as_f64().expect("volume") - 1.0
    };
    let offset = |r: &serde_json::Value| r["fit"]["mask_offset_px"].as_f64().expect("mask_offset_px");
    let (plain, _) = estimate_masks_with(&grown, &cameras, &dir.join("plain"), &["--mask-offset", "off"]);
    let (auto, warnings) = estimate_masks_with(&grown, &cameras, &dir.join("auto"), &[]);
    let (fitted, _) = estimate_masks_with(&grown, &cameras, &dir.join("fitted"), &["--mask-offset", "fit"]);
    eprintln!(
        "grown masks: volume {:+.2}%; offset checked ({:.2} px) {:+.2}%, fitted ({:.2} px) {:+.2}%",
        volume(&plain) * 100.0,
        offset(&auto),
        volume(&auto) * 100.0,
        offset(&fitted),
        volume(&fitted) * 100.0
    );
    assert!(volume(&plain) > 0.04, "grown masks, volume {:+.3}", volume(&plain));
    assert!(plain["fit"].get("mask_offset_px").is_none(), "masks taken as exact");
    // A 4-neighbour dilation moves an outline 0.7–1 px, not evenly: some is left.
    for (how, r) in [("checked", &auto), ("fitted", &fitted)] {
        assert!(volume(r).abs() < 0.3 * volume(&plain), "offset {how}: volume {:+.3}", volume(r));
        assert!((0.5..1.1).contains(&offset(r)), "offset {how}: {} px", offset(r));
    }
    assert!(warnings.contains("px outside the fitted body's"), "{warnings}");
    // The exact masks: checked, and taken as they are.
    let exact = estimate_masks(&sample, &cameras, &dir.join("exact"));
    assert_eq!(offset(&exact), 0.0, "no offset taken out of exact masks");
    let seen = exact["fit"]["mask_offset_seen_px"].as_f64().expect("mask_offset_seen_px");
    assert!(seen.abs() < 0.2, "exact masks read an offset of {seen} px");
}

/// `estimate` on a synth sample's two masks seen by `cameras`, into `out`: its
/// absolute height error (m), relative volume error and waist error (m) against the
/// sample's `truth.json`.
fn estimate_errors(sample: &Path, cameras: &Path, out: &Path) -> (f64, f64, f64) {
    let est = estimate_masks(sample, cameras, out);
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sample.join("truth.json")).expect("readable")).expect("json");
    let q = |v: &serde_json::Value, k: &str| v[k].as_f64().expect(k);
    let m = &truth["measurements"];
    (
        (q(&est, "height_m") - q(m, "height_m")).abs(),
        (q(&est, "volume_l") / q(m, "volume_l") - 1.0).abs(),
        (q(&est, "waist_circ_m") - q(m, "waist_circ_m")).abs(),
    )
}

/// Pictures larger than the fit needs (the body spanning more than `--max-body-px`)
/// are fitted at 1/k of their resolution, k whole: here the default rig at twice its
/// resolution (the body ~960 px tall) under a cap of 500 px, so k = 2. The result is
/// as close to the truth as at full resolution, its IoU is against the masks as given
/// (written at their own size), and an offset of the masks' outlines is read and
/// given in the pictures' own pixels: masks grown twice (1.4–2 px) read so.
#[test]
fn estimate_fits_large_pictures_at_reduced_resolution() {
    let dir = scratch("large-pictures");
    let mut rig = default_rig_json(&dir);
    for view in rig["views"].as_object_mut().expect("views").values_mut() {
        for key in ["width", "height", "fx", "fy", "cx", "cy"] {
            view[key] = serde_json::json!(2.0 * view[key].as_f64().expect(key));
        }
    }
    let rig_path = dir.join("rig.json");
    std::fs::write(&rig_path, serde_json::to_string_pretty(&rig).expect("json")).expect("write");
    let data = dir.join("data");
    let o = bodyshape(&["synth", "--n", "1", "--seed", "11", "--cameras", s(&rig_path), "--out", s(&data)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let sample = data.join("000000");
    let cap = ["--max-body-px", "500"];
    let (est, _) = estimate_masks_with(&sample, &rig_path, &dir.join("estimate"), &cap);
    assert_eq!(est["fit"]["working_scale"], 2, "{}", est["fit"]);
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sample.join("truth.json")).expect("readable")).expect("json");
    let m = &truth["measurements"];
    let q = |v: &serde_json::Value, k: &str| v[k].as_f64().expect(k);
    assert_close_to_truth(
        0,
        (
            (q(&est, "height_m") - q(m, "height_m")).abs(),
            (q(&est, "volume_l") / q(m, "volume_l") - 1.0).abs(),
            (q(&est, "waist_circ_m") - q(m, "waist_circ_m")).abs(),
        ),
    );
    for view in ["front", "side"] {
        let iou = est["fit"]["silhouette_iou"][view].as_f64().expect("iou");
        assert!(iou > 0.98, "{view}: IoU {iou} against the full-resolution mask");
        let written = image::open(dir.join(format!("estimate/mask_{view}.png"))).expect("mask written");
        assert_eq!((written.width(), written.height()), (1200, 2000), "{view}: the mask as given");
    }
    let (grown, grown_twice) = (dir.join("grown"), dir.join("grown-twice"));
    write_grown_masks(&sample, &grown);
    write_grown_masks(&grown, &grown_twice);
    let (est, warnings) = estimate_masks_with(&grown_twice, &rig_path, &dir.join("estimate-grown"), &cap);
    let offset = est["fit"]["mask_offset_px"].as_f64().expect("mask_offset_px");
    assert!((1.0..2.2).contains(&offset), "masks grown twice: offset {offset} px");
    assert!(warnings.contains("px outside the fitted body's"), "{warnings}");
    let off = ["--max-body-px", "500", "--mask-offset", "off"];
    let (plain, _) = estimate_masks_with(&grown_twice, &rig_path, &dir.join("estimate-grown-plain"), &off);
    let volume = |r: &serde_json::Value| q(r, "volume_l") / q(m, "volume_l") - 1.0;
    eprintln!(
        "masks grown twice: volume {:+.4} as exact, {:+.4} with {offset:.2} px taken out",
        volume(&plain),
        volume(&est)
    );
    // Most of it taken out: measured 0.32× at k = 2 (+9.1% → +2.9%), 0.21× at full
    // resolution. Two dilations do not move an outline evenly (1.4 px along the
    // diagonals, 2 px along the axes), and a coarser picture reads it less well.
    assert!(volume(&plain) > 0.04, "grown masks, volume {:+.3}", volume(&plain));
    assert!(volume(&est).abs() < 0.4 * volume(&plain), "offset taken out: volume {:+.3}", volume(&est));
    for view in ["front", "side"] {
        let iou = est["fit"]["silhouette_iou"][view].as_f64().expect("iou");
        assert!(iou > 0.97, "{view}: IoU {iou} against the grown mask, the offset taken out");
    }
}

/// People are photographed with their arms hanging down too, outside the 30–60°
/// measurement-pose family: the regressor is trained on 5–90°. Trained on 30–60°
/// only, the first of these bodies came out 112 mm too wide at the waist and 10.6%
/// too large in volume (the torso filling the outline where the arms lie).
#[test]
fn estimate_handles_arms_hanging_down() {
    let dir = scratch("arms-down");
    let data = dir.join("data");
    let o = bodyshape(&["synth", "--n", "3", "--seed", "11", "--arm-abduction", "10", "--out", s(&data)]);
    assert!(o.status.success(), "{}", stderr(&o));
    for i in 0..3 {
        let sample = data.join(format!("{i:06}"));
        assert_close_to_truth(
            i,
            estimate_errors(&sample, &sample.join("cameras.json"), &dir.join(format!("estimate{i}"))),
        );
    }
}
