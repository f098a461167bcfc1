//! Reshaping synthetic photos with the true body as the fit: the warped person
//! matches a direct render of the changed body, the far background is untouched,
//! and the warp never folds.

use bodyshape_body::BodyModel;
use bodyshape_reshape::edit::{measured, prior_distance};
use bodyshape_reshape::warp::background_grey_change;
use bodyshape_reshape::{Change, EditError, WarpOptions, body_in_photo, displacement_field, edit_shape};
use bodyshape_scape::ScapeModel;
use bodyshape_synth::raster::rasterise_mask;
use bodyshape_synth::render::{Background, Layer, Lighting, render};
use bodyshape_synth::sample::{self, SamplerConfig};
use std::sync::OnceLock;

fn model() -> &'static ScapeModel {
    static MODEL: OnceLock<ScapeModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        let body = BodyModel::load(&bodyshape_body::source_tree_model_path()).expect("body model");
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scape.bsm.gz");
        ScapeModel::load(&path, body).expect("scape model")
    })
}

fn iou(a: &[u8], b: &[u8]) -> f64 {
    let (mut i, mut u) = (0usize, 0usize);
    for (x, y) in a.iter().zip(b) {
        i += usize::from(*x > 127 && *y > 127);
        u += usize::from(*x > 127 || *y > 127);
    }
    i as f64 / u.max(1) as f64
}

#[test]
fn edits_measure_what_was_asked() {
    let m = model();
    let params = sample::draw(m, &SamplerConfig::default(), 4242, 0);
    let beta = params.beta.expect("β");
    let density = 1.0;
    let e = edit_shape(m, &beta, Change { mass_kg: Some(5.0), ..Default::default() }, density).expect("edit");
    assert!((e.after.mass_kg - e.before.mass_kg - 5.0).abs() < 0.05, "{e:?}");
    assert!((e.after.height_m - e.before.height_m).abs() < 5e-4);
    let e = edit_shape(m, &beta, Change { height_m: Some(-0.03), ..Default::default() }, density).expect("edit");
    assert!(
        (e.after.height_m - e.before.height_m + 0.03).abs() < 5e-4 && (e.after.mass_kg - e.before.mass_kg).abs() < 0.05
    );
    let e = edit_shape(m, &beta, Change { waist_m: Some(0.04), ..Default::default() }, density).expect("edit");
    assert!((e.after.waist_m - e.before.waist_m - 0.04).abs() < 5e-4);
    assert_eq!(measured(m, &e.beta, density).expect("measures"), e.after);
    // Refusals: nothing asked, both mass and waist, far outside the learned range.
    assert!(matches!(edit_shape(m, &beta, Change::default(), density), Err(EditError::Empty)));
    let both = Change { mass_kg: Some(1.0), waist_m: Some(0.01), ..Default::default() };
    assert!(matches!(edit_shape(m, &beta, both, density), Err(EditError::MassAndWaist)));
    let huge = Change { mass_kg: Some(400.0), ..Default::default() };
    let err = edit_shape(m, &beta, huge, density).expect_err("refused");
    assert!(matches!(err, EditError::OutOfRange { .. }) && err.to_string().contains("must lie in"), "{err}");
    assert!(prior_distance(m, &beta).is_finite());
}

#[test]
fn warped_photo_follows_the_changed_body_and_keeps_the_background() {
    let m = model();
    let config = SamplerConfig::default();
    let camera = config.rig.views[0].1.clone();
    let (w, h) = (camera.width, camera.height);
    for index in 0..2 {
        let params = sample::draw(m, &config, 4242, index);
        let beta = params.beta.clone().expect("β");
        let body = sample::body(m, &params).mesh;
        let img =
            render(&body, &camera, &[Layer::Mask, Layer::Photo], &Lighting::default(), Background::Texture(index));
        let photo: Vec<u8> = img.photo.expect("photo").into_iter().flatten().collect();
        for change in [
            Change { mass_kg: Some(10.0), ..Default::default() },
            Change { height_m: Some(0.05), ..Default::default() },
        ] {
            let e = edit_shape(m, &beta, change, 0.985).expect("edit");
            let changed = body_in_photo(m, &body, &beta, &e.beta, &params.pose, 0.0);
            let field = displacement_field(&body, &changed, &camera, &WarpOptions::default()).expect("warp");
            let warped_mask = field.apply_mask(&img.mask).expect("size");
            let direct = rasterise_mask(&changed, &camera);
            let (before, after) = (iou(&img.mask, &direct), iou(&warped_mask, &direct));
            assert!(after >= 0.97 && after > before, "{change:?}: IoU {before:.3} unwarped, {after:.3} warped");
            assert!(field.min_jacobian > 0.0 && field.jacobian_minimum() == field.min_jacobian);
            let warped = field.apply(&photo, 3).expect("size");
            let grey = background_grey_change(&photo, &warped, &[&img.mask, &direct], w, h, 30.0);
            assert!(grey < 0.5, "background changed by {grey} grey levels");
            // The feet stay on the ground.
            let low = |mesh: &bodyshape_geometry::Mesh| mesh.bounds().0.y;
            assert!((low(&changed) - low(&body)).abs() < 1e-6);
        }
    }
}

/// A 12-megapixel phone photo (3024 × 4032 px, f = 3200 px, 2.8 m away): +5 cm moves
/// the head up ~57 px, more than twice the default 24 px margin of free membrane, which
/// folded over; the margin grows with the displacement, so the warp neither folds nor
/// is stiffened off the outline.
#[test]
fn a_large_move_in_a_large_photo_warps_without_folding() {
    let m = model();
    let rig = bodyshape_synth::Rig::from_json_str(
        r#"{ "views": { "front": { "width": 3024, "height": 4032, "fx": 3200, "fy": 3200, "cx": 1512, "cy": 2016,
             "position": [0.0, 1.3, 2.8], "rotation": [[1,0,0],[0,-1,0],[0,0,-1]] } } }"#,
    )
    .expect("rig");
    let camera = rig.views[0].1.clone();
    let params = sample::draw(m, &SamplerConfig::default(), 4242, 0);
    let beta = params.beta.clone().expect("β");
    let body = sample::body(m, &params).mesh;
    let e = edit_shape(m, &beta, Change { height_m: Some(0.05), ..Default::default() }, 0.985).expect("edit");
    let changed = body_in_photo(m, &body, &beta, &e.beta, &params.pose, 0.0);
    let options = WarpOptions::default();
    let field = displacement_field(&body, &changed, &camera, &options).expect("warp");
    assert!(field.min_jacobian > 0.0, "det J {}", field.min_jacobian);
    assert_eq!(field.smoothness, options.smoothness, "stiffened");
    assert!(field.residual_rms_px < 1.0, "misses the outline by {} px", field.residual_rms_px);
    let (mask, direct) = (rasterise_mask(&body, &camera), rasterise_mask(&changed, &camera));
    let after = iou(&field.apply_mask(&mask).expect("size"), &direct);
    assert!(after >= 0.98 && after > iou(&mask, &direct), "IoU {after:.3} warped");
}
