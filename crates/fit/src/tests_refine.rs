//! Unit tests of the refinement's energy, correspondences and driver.

use crate::correspondences::*;
use crate::energy::*;
use crate::image_terms::{SignedDistance, outline_points};
use crate::jacobians::*;
use crate::refine::*;
use crate::view::*;
use bodyshape_body::Pose;
use nalgebra::{Vector2, Vector3};

#[test]
fn the_in_line_start_straightens_both_wrists_only_where_one_is_turned() {
    let (wrists, min) = ([3, 5], 3f64.to_radians());
    let mut pose = Pose::rest(7);
    pose.axis_angle[1] = Vector3::new(0.3, 0.0, 0.0);
    pose.axis_angle[3] = Vector3::new(0.0, 0.04, 0.0);
    pose.axis_angle[5] = Vector3::new(0.0, 0.0, -0.02);
    assert_eq!(wrists_in_line(&wrists, &pose, min), None, "both within 3° (2.3° and 1.1°)");
    pose.axis_angle[5] = Vector3::new(0.0, 0.0, -0.1);
    let in_line = wrists_in_line(&wrists, &pose, min).expect("one wrist turned 5.7°");
    assert_eq!(in_line.axis_angle[3], Vector3::zeros());
    assert_eq!(in_line.axis_angle[5], Vector3::zeros());
    assert_eq!(in_line.axis_angle[1], pose.axis_angle[1], "the other joints as they were");
    assert_eq!(in_line.root_translation, pose.root_translation);
    assert_eq!(wrists_in_line(&wrists, &pose, 0.0), None, "0 turns it off");
}

const SIZE: usize = 48;

/// A hand seen edge-on (px, `SIZE`²): a palm (rows 30–40, columns 8–36) and
/// fingers 4 px wide pointing up (rows 10–30) from the columns `fingers`.
fn hand(fingers: &[usize]) -> Vec<u8> {
    let mut m = vec![0u8; SIZE * SIZE];
    for y in 10..40 {
        for x in 8..36 {
            let palm = y >= 30;
            if palm || fingers.iter().any(|&f| (f..f + 4).contains(&x)) {
                m[y * SIZE + x] = 255;
            }
        }
    }
    m
}

fn terms_of(mask: &[u8]) -> ViewTerms {
    let field = SignedDistance::of_mask(mask, SIZE as u32, SIZE as u32).expect("field");
    let outline = outline_points(mask, SIZE as u32, SIZE as u32, &field, 1).expect("outline");
    ViewTerms { field, outline, photo: None }
}

/// Whether an outline point lies on a finger's side (between the rows of the
/// fingers' middles), the fingers' edges at the columns `sides`.
fn on_finger_side(at: &Vector2<f64>, sides: &[f64]) -> bool {
    (14.0..26.0).contains(&at.y) && sides.iter().any(|s| (at.x - s).abs() < 0.5)
}

#[test]
fn outline_points_off_count_both_ways_beyond_three_pixels() {
    let c = Correspondences {
        rim: vec![(0, 0.5, None), (1, -3.5, None), (2, 3.0, None), (3, 25.0, Some(7))],
        pairs: vec![(0, 1, -0.9, Vector2::zeros()), (1, 2, 4.2, Vector2::zeros())],
        edges: Vec::new(),
        light: None,
        shading: Vec::new(),
        rim_weight: Vec::new(),
    };
    // Two rim vertices and one image outline point lie over 3 px off (3.0 is not).
    assert_eq!(outline_points_off(std::slice::from_ref(&c)), 3);
    assert_eq!(outline_points_off(&[c.clone(), c]), 6);
    assert_eq!(outline_points_off(&[]), 0);
}

#[test]
fn rim_weights_count_the_outline_by_length_not_by_vertex_density() {
    // Ten projections 3 px apart along a line (the trunk) and ten 0.2 px apart
    // (a hand), 100 px away.
    let trunk = (0..10).map(|k| Vector2::new(3.0 * k as f64, 0.0));
    let hand = (0..10).map(|k| Vector2::new(100.0 + 0.2 * k as f64, 0.0));
    let projected: Vec<_> = trunk.chain(hand).collect();
    let w = rim_length_weights(&projected, 2.0);
    assert_eq!(w.len(), 20);
    assert!((w.iter().sum::<f64>() - 20.0).abs() < 1e-9, "the weights keep the rim's count");
    // Each trunk point is alone within 2 px; each hand point has all ten.
    assert!(w[..10].iter().all(|&x| (x - w[0]).abs() < 1e-12));
    assert!(w[10..].iter().all(|&x| (x - w[10]).abs() < 1e-12));
    assert!((w[0] / w[10] - 10.0).abs() < 1e-9, "the hand counts as one trunk point: {w:?}");
    assert!(rim_length_weights(&projected, 0.0).is_empty(), "0: one each");
    assert!(rim_length_weights(&[], 2.0).is_empty());
}

#[test]
fn the_reflected_start_lies_across_the_start_from_the_fit() {
    let (start, fitted) = ([1.0, -2.0, 0.0], [5.0, -2.0, -4.0]);
    assert_eq!(reflected_start(&start, &fitted, 0.5), vec![-1.0, -2.0, 2.0]);
    assert_eq!(reflected_start(&start, &fitted, 0.0), start.to_vec());
    assert_eq!(reflected_start(&start, &fitted, 1.0), vec![-3.0, -2.0, 4.0]);
}

#[test]
fn fingers_in_the_gaps_between_the_true_ones_read_their_offset() {
    // The image's fingers at columns 12, 20 and 28; the model's two, each in a
    // gap between them, so each of its finger sides lies on an image finger's
    // side facing the other way.
    let image = terms_of(&hand(&[12, 20, 28]));
    let model_mask = hand(&[16, 24]);
    let model = terms_of(&model_mask);
    let projected: Vec<Vector2<f64>> = model.outline.iter().map(|o| o.at).collect();
    let sides = [16.0, 20.0, 24.0, 28.0];
    let rim_residuals = |facing: bool| -> Vec<(Vector2<f64>, f64)> {
        let (rim, _) = match_outlines(&image, &model.field, &projected, 25.0, facing);
        rim.iter().zip(&projected).map(|(&(bias, reads), q)| (*q, rim_distance(&image, *q, reads).0 - bias)).collect()
    };
    let on_sides = |residuals: &[(Vector2<f64>, f64)]| -> Vec<f64> {
        residuals.iter().filter(|(q, _)| on_finger_side(q, &sides)).map(|r| r.1.abs()).collect()
    };
    let (plain, facing) = (rim_residuals(false), rim_residuals(true));
    let (plain_sides, facing_sides) = (on_sides(&plain), on_sides(&facing));
    assert!(plain_sides.len() >= 40, "{} finger side points", plain_sides.len());
    // Matched regardless of facing, the model's finger sides read nothing.
    assert!(plain_sides.iter().all(|r| *r < 0.75), "{plain_sides:?}");
    // Facing their way, they read the 4 px to the next image side facing so.
    assert!(facing_sides.iter().all(|r| (3.0..5.0).contains(r)), "{facing_sides:?}");
    // Where the outlines agree (the palm's bottom) both read the same.
    for ((q, a), (_, b)) in plain.iter().zip(&facing) {
        if q.y > 39.0 && (12.0..32.0).contains(&q.x) {
            assert!((a - b).abs() < 1e-9 && a.abs() < 0.75, "({}, {}): {a} vs {b}", q.x, q.y);
        }
    }
    // The image's finger sides likewise: zero regardless of facing, 4 px facing.
    let image_sides = |facing: bool| -> Vec<f64> {
        let (_, pairs) = match_outlines(&image, &model.field, &projected, 25.0, facing);
        pairs.iter().filter(|p| on_finger_side(&image.outline[p.0].at, &sides)).map(|p| p.2.abs()).collect()
    };
    let (plain_pairs, facing_pairs) = (image_sides(false), image_sides(true));
    assert!(plain_pairs.len() >= 40 && plain_pairs.iter().all(|s| *s < 0.75), "{plain_pairs:?}");
    assert!(facing_pairs.len() >= 40 && facing_pairs.iter().all(|s| (3.0..5.0).contains(s)), "{facing_pairs:?}");
}

#[test]
fn aligned_outlines_match_alike_whichever_way_they_face() {
    let image = terms_of(&hand(&[12, 20, 28]));
    let model = terms_of(&hand(&[12, 20, 28]));
    let projected: Vec<Vector2<f64>> = model.outline.iter().map(|o| o.at).collect();
    let (plain_rim, plain_pairs) = match_outlines(&image, &model.field, &projected, 25.0, false);
    let (facing_rim, facing_pairs) = match_outlines(&image, &model.field, &projected, 25.0, true);
    assert!(facing_rim.iter().all(|r| r.1.is_none()), "the model's outline is the image's");
    assert_eq!(plain_rim, facing_rim);
    assert_eq!(plain_pairs.len(), facing_pairs.len());
    for (a, b) in plain_pairs.iter().zip(&facing_pairs) {
        assert!(a.0 == b.0 && (a.2 - b.2).abs() < 1e-9, "{a:?} vs {b:?}");
    }
}

#[test]
fn a_downscaled_view_is_what_its_camera_sees_unbiased() {
    let front = bodyshape_synth::camera::Rig::default_rig().views[0].1.clone();
    let count = |m: &[u8]| m.iter().filter(|&&p| p > 127).count() as f64;
    for k in [2u32, 3, 4] {
        let mut signed_px = Vec::new();
        for step in 0..6 {
            let centre = [0.013 * f64::from(step), 0.9 + 0.021 * f64::from(step), 0.0];
            let sphere = bodyshape_geometry::primitives::uv_sphere(centre, 0.3, 48, 96);
            let full = bodyshape_synth::raster::rasterise_mask(&sphere, &front);
            let photo = vec![100u8; full.len()];
            let view = View { name: "front".into(), camera: front.clone(), mask: full, photo: Some(photo) };
            let small = view.downscaled(k);
            assert_eq!((small.camera.width, small.camera.height), (600u32.div_ceil(k), 1000u32.div_ceil(k)));
            let x = Vector3::new(0.2, 1.4, 0.1);
            let (a, b) = (front.project(&x), small.camera.project(&x));
            assert!((a.u / f64::from(k) - b.u).abs() < 1e-9 && (a.v / f64::from(k) - b.v).abs() < 1e-9);
            assert!(small.photo.as_ref().is_some_and(|p| p.iter().all(|&v| v == 100)));
            let direct = bodyshape_synth::raster::rasterise_mask(&sphere, &small.camera);
            let iou = iou(&small.mask, &direct);
            assert!(iou > 0.98, "k {k}: IoU {iou} against the mask its camera sees");
            // Outline offset (px at the new resolution): area change over perimeter.
            let radius_px = (count(&direct) / std::f64::consts::PI).sqrt();
            signed_px.push((count(&small.mask) - count(&direct)) / (2.0 * std::f64::consts::PI * radius_px));
        }
        let mean = signed_px.iter().sum::<f64>() / signed_px.len() as f64;
        assert!(mean.abs() < 0.05, "k {k}: outline offset {mean:.3} px ({signed_px:?})");
    }
}
