//! Refinement: the silhouette energy at and near the truth, its gradient, and
//! recovery of a perturbed truth (noise-free renders of the default rig).

use bodyshape_fit::photo_terms::intensity_of_rgb;
use bodyshape_fit::{Images, LinearBody, Problem, RefineOptions, View, refine, refine_best};
use bodyshape_synth::raster::rasterise_mask;
use bodyshape_synth::render::{Background, Layer, Lighting, render};
use bodyshape_synth::sample::{self, SamplerConfig};
use nalgebra::Vector3;
use rand::SeedableRng;

/// Sample `index` of seed 77: its params, the noise-free masks of its body, the
/// linearised body of its pose and θ that reproduces the rendered body.
fn setup(index: u64) -> (sample::SampleParams, Images, LinearBody, Vec<f64>, Vec<Vector3<f64>>) {
    let model = bodyshape_testkit::scape();
    let params = sample::draw(model, &SamplerConfig::default(), 77, index);
    let mesh = sample::body(model, &params).mesh;
    let images = silhouettes(&mesh, &params.rig);
    let beta = params.beta.clone().expect("PCA sample");
    let body = LinearBody::new(model, &beta, &params.pose);
    let theta = body.initial_theta(&beta);
    let world = mesh.vertices_f64();
    (params, images, body, theta, world)
}

/// The noise-free masks of `mesh` in every view of `rig`.
fn silhouettes(mesh: &bodyshape_geometry::Mesh, rig: &bodyshape_synth::Rig) -> Images {
    let views: Vec<View> = rig
        .views
        .iter()
        .map(|(name, camera)| View {
            name: name.clone(),
            camera: camera.clone(),
            mask: rasterise_mask(mesh, camera),
            photo: None,
        })
        .collect();
    Images::new(views).expect("masks")
}

/// Sample `index` of seed 77 with the truth's β and pose as a start to perturb: its
/// noise-free masks, β, pose and vertices (world, m).
fn truth_start(index: u64) -> (Images, Vec<f64>, bodyshape_body::Pose, Vec<Vector3<f64>>) {
    let (params, images, _, _, world) = setup(index);
    (images, params.beta.expect("PCA sample"), params.pose, world)
}

fn problem<'a>(body: &'a LinearBody, images: &'a Images) -> Problem<'a> {
    let model = bodyshape_testkit::scape();
    Problem::new(body, images, &model.shape.prior_mean, &model.shape.prior_covariance, vec![], RefineOptions::default())
        .expect("problem")
}

fn mean_vertex_error(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).norm()).sum::<f64>() / a.len() as f64
}

#[test]
fn energy_is_minimal_at_the_truth_and_its_gradient_is_right() {
    let (_, views, body, truth, world) = setup(0);
    let p = problem(&body, &views);
    assert!(mean_vertex_error(&body.world(&truth), &world) < 1e-6, "θ reproduces the rendered body");
    let corr = p.correspondences(&truth);
    let at_truth = p.terms(&truth, &corr);
    // The rendered and the image silhouettes agree at the truth: residual RMS ≈ 0.
    let count: usize = corr.iter().map(|c| c.rim.len() + c.pairs.len()).sum();
    let w = 1.0 / (p.options.sigma_px.powi(2) * p.options.correlation);
    let rms = (2.0 * (at_truth.model_to_image + at_truth.image_to_model) / (w * count as f64)).sqrt();
    assert!(rms < 0.1, "RMS residual at the truth {rms} px over {count} residuals");
    // Moving away in shape or place raises the data energy.
    let layout = body.layout();
    let (k, o, turn) = (layout.components, layout.joint_rotations().start, layout.turn());
    for (c, step) in
        [(0, 0.5), (3, 0.5), (k, 0.01), (layout.height(), 0.01), (turn, 0.03), (o + 14, 0.1), (o + 20, 0.1)]
    {
        let mut moved = truth.clone();
        moved[c] += step;
        let cm = p.correspondences(&moved);
        let e = p.terms(&moved, &cm);
        assert!(
            e.model_to_image + e.image_to_model > 2.0 * (at_truth.model_to_image + at_truth.image_to_model),
            "parameter {c}: {e:?} vs {at_truth:?}"
        );
    }
    // Analytic gradient against central differences, correspondences held fixed.
    let mut theta = truth.clone();
    theta[1] += 0.3;
    theta[k] += 0.004;
    theta[turn] += 0.01;
    theta[o + 14] += 0.03;
    theta[o + 1] -= 0.02;
    assert_gradient_matches_differences(
        &p,
        &theta,
        &[0, 1, 5, k, k + 1, k + 2, turn, o, o + 1, o + 14, o + 19, o + 26],
    );
}

#[test]
fn the_joint_prior_counts_a_wrist_and_an_elbow_by_their_own_sigmas() {
    use bodyshape_fit::linear_body::REFINED_JOINTS;
    let model = bodyshape_testkit::scape();
    let (_, views, body, truth, _) = setup(0);
    let options =
        RefineOptions { wrist_sigma: 5f64.to_radians(), elbow_sigma: 2f64.to_radians(), ..RefineOptions::default() };
    let p = Problem::new(&body, &views, &model.shape.prior_mean, &model.shape.prior_covariance, vec![], options)
        .expect("problem");
    let row =
        |name: &str| body.layout().joint(REFINED_JOINTS.iter().position(|j| *j == name).expect("refined joint")).start;
    let corr = p.correspondences(&truth);
    let at_truth = p.terms(&truth, &corr).pose_prior;
    assert!(at_truth.abs() < 1e-12, "the prior is zero at the start: {at_truth}");
    // The same 3° turn of a knee, an elbow and a wrist: the knee counts (3/1)², the
    // elbow (3/2)², the wrist (3/5)², times ½ λ_θ.
    let turn = 3f64.to_radians();
    let prior_of = |r: usize| {
        let mut theta = truth.clone();
        theta[r] += turn;
        p.terms(&theta, &corr).pose_prior
    };
    let half_weight = 0.5 * p.options.pose_prior_weight;
    let (knee, elbow, wrist) = (prior_of(row("knee_r")), prior_of(row("elbow_l") + 1), prior_of(row("wrist_r") + 2));
    assert!((knee - half_weight * 9.0).abs() < 1e-9, "knee: {knee}");
    assert!((elbow - half_weight * 2.25).abs() < 1e-9, "elbow: {elbow}");
    assert!((wrist - half_weight * 0.36).abs() < 1e-9, "wrist: {wrist}");
    // Its gradient, with both turned, against central differences.
    let mut theta = truth.clone();
    theta[row("elbow_l") + 1] += turn;
    theta[row("wrist_r") + 2] += turn;
    theta[row("wrist_l")] -= turn;
    assert_gradient_matches_differences(&p, &theta, &[row("elbow_l") + 1, row("wrist_r") + 2, row("wrist_l")]);
}

#[test]
fn the_outline_offset_is_fitted_and_its_gradient_is_right() {
    // The masks grown by one pixel all round (a renderer that fills every pixel a
    // triangle touches moves the outline ~½ px out); the start is a perturbed truth.
    let model = bodyshape_testkit::scape();
    let (params, clean, body, truth, world) = setup(1);
    let grow = bodyshape_synth::noise::MaskNoise { boundary_px: 0, max_holes: 0, bias_px: 1, ..Default::default() };
    let views: Vec<View> = clean
        .views
        .iter()
        .map(|v| {
            let mut rng = rand::rngs::StdRng::seed_from_u64(0);
            let mask = bodyshape_synth::noise::perturb_mask(&v.mask, v.camera.width, v.camera.height, &grow, &mut rng);
            View { mask, ..v.clone() }
        })
        .collect();
    let grown = Images::new(views).expect("masks");
    let with_offset = RefineOptions { outline_offset_sigma_px: Some(1.0), ..RefineOptions::default() };
    // The gradient with the offset's slot after the body's parameters.
    let p = Problem::new(
        &body,
        &grown,
        &model.shape.prior_mean,
        &model.shape.prior_covariance,
        vec![],
        with_offset.clone(),
    )
    .expect("problem");
    let mut theta = truth.clone();
    theta[2] += 0.2;
    theta.push(0.4);
    let layout = body.layout();
    assert_gradient_matches_differences(&p, &theta, &[0, 2, layout.components, layout.turn(), layout.outline_offset()]);
    // A body fitted with the offset comes back to the truth; without, it is fattened.
    let (beta, pose) = perturbed(&params);
    let fit = refine(model, &grown, &beta, &pose, &with_offset).expect("refines");
    let plain = refine(model, &grown, &beta, &pose, &RefineOptions::default()).expect("refines");
    let (after, fattened) =
        (mean_vertex_error(&fit.mesh.vertices_f64(), &world), mean_vertex_error(&plain.mesh.vertices_f64(), &world));
    eprintln!(
        "grown masks: offset {:.3} px, {after} m, IoU {:?}; without the offset {fattened} m",
        fit.outline_offset_px, fit.iou
    );
    assert!((0.6..1.1).contains(&fit.outline_offset_px), "offset {} px", fit.outline_offset_px);
    assert!(after < 3e-3 && fattened > 1.5 * after, "with the offset {after} m, without {fattened} m");
    assert_eq!(plain.outline_offset_px, 0.0, "no offset unless asked for");
    // The IoU is of the fitted silhouette moved out by the offset.
    for (view, iou) in &fit.iou {
        assert!(*iou > 0.98, "{view}: IoU {iou} against the grown mask");
    }
    // On the true masks the fitted offset stays near zero.
    let exact = refine(model, &clean, &beta, &pose, &with_offset).expect("refines");
    assert!(exact.outline_offset_px.abs() < 0.1, "offset on exact masks {} px", exact.outline_offset_px);
    // Checked for after a fit to the masks as exact: read on the grown masks and
    // fitted again with it; not taken out of the true masks.
    let checked = RefineOptions { outline_offset_keep_from_px: Some(0.3), ..with_offset };
    let on_grown = refine(model, &grown, &beta, &pose, &checked).expect("refines");
    let on_exact = refine(model, &clean, &beta, &pose, &checked).expect("refines");
    let read = |f: &bodyshape_fit::Fit| f.outline_offset_seen_px.expect("checked");
    eprintln!("checked: grown masks read {:.3} px, exact {:.3} px", read(&on_grown), read(&on_exact));
    assert!(
        read(&on_grown) > 0.4 && (0.6..1.1).contains(&on_grown.outline_offset_px),
        "read {} px, fitted {} px",
        read(&on_grown),
        on_grown.outline_offset_px
    );
    assert!(read(&on_exact).abs() < 0.15 && on_exact.outline_offset_px == 0.0, "{}", read(&on_exact));
    assert!((mean_vertex_error(&on_grown.mesh.vertices_f64(), &world) - after).abs() < 1e-4, "as fitted throughout");
}

/// The analytic gradient at θ against central differences of the energy, for the
/// parameters `which`, correspondences held fixed (steps 10⁻⁵ for β, 10⁻⁷ else).
fn assert_gradient_matches_differences(p: &Problem, theta: &[f64], which: &[usize]) {
    let k = p.body.components();
    let corr = p.correspondences(theta);
    let g = p.gradient(theta, &corr);
    for &c in which {
        let h = if c < k { 1e-5 } else { 1e-7 };
        let (mut a, mut b) = (theta.to_vec(), theta.to_vec());
        a[c] += h;
        b[c] -= h;
        let fd = (p.terms(&a, &corr).total() - p.terms(&b, &corr).total()) / (2.0 * h);
        assert!(
            (fd - g[c]).abs() <= 1e-3 * fd.abs().max(g[c].abs()) + 1e-3,
            "∂E/∂θ[{c}]: analytic {} vs FD {fd}",
            g[c]
        );
    }
}

/// A start off the truth of `params`: β one prior standard deviation off along the
/// first components; the arms 6° and an elbow 8° off; 2 cm off in place.
fn perturbed(params: &sample::SampleParams) -> (Vec<f64>, bodyshape_body::Pose) {
    let model = bodyshape_testkit::scape();
    let sk = &model.body.skeleton;
    let k = model.components();
    let mut beta = params.beta.clone().expect("PCA sample");
    for c in 0..6 {
        beta[c] += model.shape.prior_covariance[c * k + c].sqrt() * if c % 2 == 0 { 1.0 } else { -1.0 };
    }
    let mut pose = params.pose.clone();
    let rot = |axis: Vector3<f64>, deg: f64| nalgebra::UnitQuaternion::from_scaled_axis(axis * deg.to_radians());
    pose.rotate(sk.index("shoulder_l").expect("joint"), rot(Vector3::z(), 6.0));
    pose.rotate(sk.index("shoulder_r").expect("joint"), rot(Vector3::z(), 6.0));
    pose.rotate(sk.index("elbow_l").expect("joint"), rot(Vector3::x(), 8.0));
    pose.root_translation += Vector3::new(0.02, 0.0, -0.02);
    (beta, pose)
}

#[test]
fn a_perturbed_truth_is_recovered() {
    let model = bodyshape_testkit::scape();
    for index in [1, 2] {
        let (params, images, _, _, world) = setup(index);
        let (beta, pose) = perturbed(&params);
        let before = mean_vertex_error(&model.body(&beta, &pose).mesh.vertices_f64(), &world);
        let fit = refine(model, &images, &beta, &pose, &RefineOptions::default()).expect("refines");
        let after = mean_vertex_error(&fit.mesh.vertices_f64(), &world);
        eprintln!("sample {index}: {before} m → {after} m after {} iterations, IoU {:?}", fit.iterations, fit.iou);
        assert!(
            after < 3e-3 && after < 0.1 * before,
            "sample {index}: {before} m → {after} m after {} iterations",
            fit.iterations
        );
        for (view, iou) in &fit.iou {
            assert!(*iou > 0.98, "sample {index} {view}: IoU {iou}");
        }
    }
}

#[test]
fn a_start_placed_far_off_is_brought_over_the_images() {
    // A regressor extrapolating (one leg out, say) can place the body a hand's width
    // off: here 12 cm in depth (~33 px in the side view, beyond the silhouette
    // terms' 25 px truncation) and 4 cm sideways, shape and pose right.
    let model = bodyshape_testkit::scape();
    let (images, beta, mut pose, world) = truth_start(5);
    pose.root_translation += Vector3::new(0.04, 0.0, 0.12);
    let before = mean_vertex_error(&model.body(&beta, &pose).mesh.vertices_f64(), &world);
    let fit = refine(model, &images, &beta, &pose, &RefineOptions::default()).expect("refines");
    let after = mean_vertex_error(&fit.mesh.vertices_f64(), &world);
    let without = RefineOptions { placement_truncate_px: 0.0, restart_points_off: 0, ..RefineOptions::default() };
    let unplaced = refine(model, &images, &beta, &pose, &without).expect("refines");
    let stuck = mean_vertex_error(&unplaced.mesh.vertices_f64(), &world);
    eprintln!("placed far off: {before} m → {after} m (without the placement phase {stuck} m), IoU {:?}", fit.iou);
    assert!(after < 2e-3, "{before} m → {after} m");
    for (view, iou) in &fit.iou {
        assert!(*iou > 0.98, "{view}: IoU {iou}");
    }
    // Without it (and without the restart) the body bends to the images where it can
    // and stays off (15 mm), leaving part of the masks off; the restart, from the
    // start reflected through that fit's β, finds the body there too.
    assert!(stuck > 5e-3, "without the placement phase: {before} m → {stuck} m");
    assert!(
        unplaced.outline_points_off >= RefineOptions::default().restart_points_off,
        "{}",
        unplaced.outline_points_off
    );
    let restarted = RefineOptions { placement_truncate_px: 0.0, ..RefineOptions::default() };
    let rescued = refine(model, &images, &beta, &pose, &restarted).expect("refines");
    let again = mean_vertex_error(&rescued.mesh.vertices_f64(), &world);
    assert!(rescued.restarted && again < 2e-3, "without the placement phase, restarted: {again} m");
}

#[test]
fn a_leaning_body_is_recovered_from_an_upright_start() {
    // The truth leans 4° forward and 3° sideways at the pelvis (the sampler's bodies
    // stand upright); the start is the truth's β and pose with the pelvis upright.
    let model = bodyshape_testkit::scape();
    let mut params = sample::draw(model, &SamplerConfig::default(), 77, 4);
    let upright = params.pose.clone();
    let lean = nalgebra::UnitQuaternion::from_scaled_axis(Vector3::new(4f64, 0.0, 3.0) * 1f64.to_radians());
    params.pose.rotate(0, lean);
    let mesh = sample::body(model, &params).mesh;
    let images = silhouettes(&mesh, &params.rig);
    let beta = params.beta.clone().expect("PCA sample");
    let world = mesh.vertices_f64();
    let before = mean_vertex_error(&model.body(&beta, &upright).mesh.vertices_f64(), &world);
    let fit = refine(model, &images, &beta, &upright, &RefineOptions::default()).expect("refines");
    let after = mean_vertex_error(&fit.mesh.vertices_f64(), &world);
    let tilt = |p: &bodyshape_body::Pose| {
        let r = p.rotations()[0];
        (r * Vector3::y()).angle(&Vector3::y()).to_degrees()
    };
    eprintln!("lean: {before} m → {after} m, pelvis tilt {:.2}° (truth {:.2}°)", tilt(&fit.pose), tilt(&params.pose));
    // Without the pelvis among the refined joints the hips and spine take up the lean:
    // 2.2 mm, the pelvis upright.
    assert!(after < 1.5e-3, "{before} m → {after} m");
    assert!((tilt(&fit.pose) - tilt(&params.pose)).abs() < 1.0, "tilt {} vs {}", tilt(&fit.pose), tilt(&params.pose));
}

#[test]
fn restarts_keep_the_fit_that_explains_the_images_best() {
    let model = bodyshape_testkit::scape();
    let (params, images, _, _, world) = setup(3);
    let good = perturbed(&params);
    // A start in the wrong regime: the body facing away (turned 180° about the
    // vertical), which a local refinement cannot turn back.
    let mut away = good.clone();
    away.1.rotate(0, nalgebra::UnitQuaternion::from_scaled_axis(Vector3::y() * std::f64::consts::PI));
    let options = RefineOptions::default();
    let error = |fit: &bodyshape_fit::Fit| mean_vertex_error(&fit.mesh.vertices_f64(), &world);
    let from_good = refine(model, &images, &good.0, &good.1, &options).expect("refines");
    let from_away = refine(model, &images, &away.0, &away.1, &options).expect("refines");
    let (e_good, e_away) = (error(&from_good), error(&from_away));
    assert!(e_good < 3e-3 && e_away > 3.0 * e_good, "from the start {e_good} m, facing away {e_away} m");
    let best = refine_best(model, &images, &[away, good], &options).expect("refines");
    assert!((error(&best) - e_good).abs() < 1e-4, "kept {} m; the good start gave {e_good} m", error(&best));
    assert!(best.terms.start_free() < from_away.terms.start_free());
    assert!(matches!(refine_best(model, &images, &[], &options), Err(bodyshape_fit::FitError::NoStarts)));
}

#[test]
fn a_fit_that_leaves_part_of_the_masks_off_is_restarted_and_the_lower_energy_kept() {
    let model = bodyshape_testkit::scape();
    let (params, images, _, _, _) = setup(2);
    let (beta, pose) = perturbed(&params);
    let once = RefineOptions { restart_points_off: 0, ..RefineOptions::default() };
    // On the body's own noise-free masks the fit leaves no outline point 3 px off,
    // so the restart does not run.
    let plain = refine(model, &images, &beta, &pose, &RefineOptions::default()).expect("refines");
    let plain_once = refine(model, &images, &beta, &pose, &once).expect("refines");
    assert!(plain.outline_points_off < RefineOptions::default().restart_points_off, "{}", plain.outline_points_off);
    assert!(!plain.restarted && plain.iterations == plain_once.iterations);
    // A bag held against the hip in the front view (a 14 px disc joined to the
    // outline) is a part no body of the shape space has: the fit leaves it off.
    let mut bagged = images.views.clone();
    let front = &mut bagged[0];
    let (w, h) = (front.camera.width as usize, front.camera.height as usize);
    let row = (0..h).rev().find(|&y| (0..w).any(|x| front.mask[y * w + x] > 127)).expect("body") * 55 / 100;
    let right = (0..w).rev().find(|&x| front.mask[row * w + x] > 127).expect("body");
    for y in row.saturating_sub(14)..(row + 14).min(h) {
        for x in right.saturating_sub(4)..(right + 24).min(w) {
            let (dx, dy) = (x as f64 - (right + 8) as f64, y as f64 - row as f64);
            if dx * dx + dy * dy <= 14.0 * 14.0 {
                front.mask[y * w + x] = 255;
            }
        }
    }
    let bagged = bodyshape_fit::Images::new(bagged).expect("masks");
    let first = refine(model, &bagged, &beta, &pose, &once).expect("refines");
    assert!(first.outline_points_off >= RefineOptions::default().restart_points_off, "{}", first.outline_points_off);
    let reflected = bodyshape_fit::reflected_start(&beta, &first.beta, RefineOptions::default().restart_reflection);
    let second = refine(model, &bagged, &reflected, &pose, &once).expect("refines");
    let fit = refine(model, &bagged, &beta, &pose, &RefineOptions::default()).expect("refines");
    let (e1, e2) = (first.terms.start_free(), second.terms.start_free());
    eprintln!(
        "bagged: {} points off, energy {e1}; restarted {e2}, kept {}",
        first.outline_points_off,
        fit.terms.start_free()
    );
    assert_eq!(fit.restarted, e2 < e1);
    assert!((fit.terms.start_free() - e1.min(e2)).abs() < 1e-9 * e1.abs().max(1.0));
    assert_eq!(fit.iterations, first.iterations + second.iterations);
}

/// Sample `index` of seed 77 as photos: shaded RGB under a light from the upper left
/// over a textured background, with the rendered masks.
fn setup_photo(index: u64) -> (sample::SampleParams, Images, LinearBody, Vec<f64>, Vec<Vector3<f64>>, Lighting) {
    let model = bodyshape_testkit::scape();
    let params = sample::draw(model, &SamplerConfig::default(), 77, index);
    let mesh = sample::body(model, &params).mesh;
    let lighting =
        Lighting { direction: Vector3::new(-0.4, 0.7, 0.6).normalize(), ambient: 0.25, albedo: [0.8, 0.6, 0.5] };
    let views: Vec<View> = params
        .rig
        .views
        .iter()
        .map(|(name, camera)| {
            let r = render(&mesh, camera, &[Layer::Mask, Layer::Photo], &lighting, Background::Texture(index));
            let photo = intensity_of_rgb(&r.photo.expect("photo layer"));
            View { name: name.clone(), camera: camera.clone(), mask: r.mask, photo: Some(photo) }
        })
        .collect();
    let beta = params.beta.clone().expect("PCA sample");
    let body = LinearBody::new(model, &beta, &params.pose);
    let theta = body.initial_theta(&beta);
    let world = mesh.vertices_f64();
    (params, Images::new(views).expect("photos"), body, theta, world, lighting)
}

#[test]
fn photo_terms_vanish_at_the_truth_and_their_gradient_is_right() {
    let (_, images, body, truth, _, lighting) = setup_photo(0);
    let p = problem(&body, &images);
    let corr = p.correspondences(&truth);
    let at_truth = p.terms(&truth, &corr);
    let albedo = lighting.albedo.iter().sum::<f64>() / 3.0;
    for c in &corr {
        assert!(
            c.edges.len() > 50 && c.shading.len() > 200,
            "{} edge, {} shading vertices",
            c.edges.len(),
            c.shading.len()
        );
        // The light fitted from the model's normals is the photo's.
        let light = c.light.expect("light");
        assert!((light.ambient - albedo * lighting.ambient).abs() < 0.01, "{light:?}");
        let g = lighting.direction * albedo * (1.0 - lighting.ambient);
        assert!((light.direction - g).norm() < 0.02, "{light:?} vs {g}");
    }
    let (we, ws) = (
        1.0 / (p.options.sigma_px.powi(2) * p.options.correlation) * p.options.edge_weight,
        p.options.shading_weight / (p.options.shading_sigma.powi(2) * p.options.correlation),
    );
    let edges: usize = corr.iter().map(|c| c.edges.len()).sum();
    let shading: usize = corr.iter().map(|c| c.shading.len()).sum();
    let edge_rms = (2.0 * at_truth.edges / (we * edges as f64)).sqrt();
    let shading_rms = (2.0 * at_truth.shading / (ws * shading as f64)).sqrt();
    assert!(edge_rms < 0.1, "edge RMS at the truth {edge_rms} px");
    assert!(shading_rms < 0.005, "shading RMS at the truth {shading_rms}");
    // Moving the arm or the shape raises the photo terms.
    let layout = body.layout();
    let (k, o, turn) = (layout.components, layout.joint_rotations().start, layout.turn());
    for (c, step) in [(0, 0.5), (o + 14, 0.1), (o + 20, 0.1)] {
        let mut moved = truth.clone();
        moved[c] += step;
        let e = p.terms(&moved, &corr);
        assert!(e.edges + e.shading > 2.0 * (at_truth.edges + at_truth.shading) + 1.0, "parameter {c}: {e:?}");
    }
    // Analytic gradient of the whole energy against central differences.
    let mut theta = truth.clone();
    theta[1] += 0.3;
    theta[k] += 0.004;
    theta[turn] += 0.01;
    theta[o + 14] += 0.03;
    assert_gradient_matches_differences(&p, &theta, &[0, 1, 5, k, k + 1, turn, o, o + 1, o + 14, o + 19, o + 26]);
}

#[test]
fn a_perturbed_truth_is_recovered_from_photos() {
    let model = bodyshape_testkit::scape();
    let (params, images, _, _, world, _) = setup_photo(1);
    let (beta, pose) = perturbed(&params);
    let before = mean_vertex_error(&model.body(&beta, &pose).mesh.vertices_f64(), &world);
    let fit = refine(model, &images, &beta, &pose, &RefineOptions::default()).expect("refines");
    let after = mean_vertex_error(&fit.mesh.vertices_f64(), &world);
    eprintln!("photos: {before} m → {after} m after {} iterations, terms {:?}", fit.iterations, fit.terms);
    assert!(fit.terms.edges > 0.0 || fit.terms.shading > 0.0, "the photo terms took part: {:?}", fit.terms);
    assert!(after < 3e-3 && after < 0.1 * before, "{before} m → {after} m after {} iterations", fit.iterations);
}

#[test]
fn a_limb_set_back_takes_the_starts_turns_and_leaves_the_rest_in_place() {
    use bodyshape_fit::linear_body::REFINED_JOINTS;
    use bodyshape_fit::proposals::{LIMBS, limb_set_back};
    let model = bodyshape_testkit::scape();
    let (params, _, body, mut theta, world) = setup(1);
    let o = body.layout().joint_rotations().start;
    let row = |name: &str| REFINED_JOINTS.iter().position(|j| *j == name).expect("refined joint");
    // A fit that has led the left arm off (the elbow 8°, the wrist 6°) and turned the
    // right elbow 4° (and, it says, 2° before its last rebuild).
    theta[o + 3 * row("elbow_l") + 1] = 8f64.to_radians();
    theta[o + 3 * row("wrist_l")] = 6f64.to_radians();
    theta[o + 3 * row("elbow_r") + 2] = 4f64.to_radians();
    let mut change = vec![0.0; 3 * body.joints.len()];
    change[3 * row("elbow_r") + 2] = 2f64.to_radians();
    change[3 * row("elbow_l") + 1] = 1f64.to_radians();
    let led_off = body.world(&theta);
    let pose_led_off = body.pose_after(&theta);
    let (b, t, c) = limb_set_back(model, &(body.clone(), theta, change.clone()), &params.pose, LIMBS[0]);
    let sk = &model.body.skeleton;
    for name in LIMBS[0] {
        let j = sk.index(name).expect("joint");
        assert!((b.pose.axis_angle[j] - params.pose.axis_angle[j]).norm() < 1e-12, "{name} not set back");
        assert!(c[3 * row(name)..3 * row(name) + 3].iter().all(|a| *a == 0.0), "{name}'s change kept");
    }
    let j = sk.index("elbow_r").expect("joint");
    assert!((b.pose.axis_angle[j] - pose_led_off.axis_angle[j]).norm() < 1e-12, "the right elbow moved");
    assert_eq!(c[3 * row("elbow_r") + 2], change[3 * row("elbow_r") + 2]);
    // Every joint turn now lies in the body's pose: θ's are zero.
    assert!(t[b.layout().joint_rotations()].iter().all(|w| *w == 0.0));
    let now = b.world(&t);
    let on_left_arm: Vec<bool> = body.drivers.iter().map(|d| d.contains(&(row("shoulder_l") as u8))).collect();
    let on_right_arm: Vec<bool> = body.drivers.iter().map(|d| d.contains(&(row("shoulder_r") as u8))).collect();
    let mean_mm = |a: &[Vector3<f64>], b: &[Vector3<f64>], pick: &dyn Fn(usize) -> bool| {
        let d: Vec<f64> = (0..a.len()).filter(|&i| pick(i)).map(|i| 1e3 * (a[i] - b[i]).norm()).collect();
        d.iter().sum::<f64>() / d.len().max(1) as f64
    };
    let left = |i: usize| on_left_arm[i];
    let rest = |i: usize| !on_left_arm[i];
    let right = |i: usize| on_right_arm[i];
    // The left arm was led off by centimetres and is back at the truth; the rest
    // stays where it was, the right arm turned as it was.
    assert!(mean_mm(&led_off, &world, &left) > 5.0, "{} mm", mean_mm(&led_off, &world, &left));
    assert!(mean_mm(&now, &world, &left) < 1.0, "left arm {} mm off the truth", mean_mm(&now, &world, &left));
    assert!(mean_mm(&now, &led_off, &rest) < 1.0, "the rest moved {} mm", mean_mm(&now, &led_off, &rest));
    assert!(mean_mm(&now, &led_off, &right) < 1.0 && mean_mm(&now, &world, &right) > 1.0);
}

/// Refines the truth of sample 1 with its left wrist turned 14° about its y axis — a
/// start refinement alone leaves the hand in a local minimum from (side IoU 0.980,
/// energy 157) — under `stuck` and under `found`, and checks that `found` puts the
/// hand in its place: a side IoU over 0.99, a lower energy and vertex error.
fn assert_turned_hand_found(what: &str, stuck: &RefineOptions, found: &RefineOptions) {
    let turn = Vector3::y() * 14f64.to_radians();
    assert_way_out_found(what, (1, "wrist_l", turn), (stuck, found), (0.8, 1.0));
}

/// Refines the truth of sample `index` with the joint `joint` turned by `turn` (its
/// own frame, axis × rad) under `stuck` and under `found`, and checks that `found`
/// leaves the local minimum `stuck` ends in: its side IoU over 0.99 and 0.005 over
/// `stuck`'s, its energy under `energy_ratio` and its vertex error under
/// `error_ratio` times `stuck`'s.
fn assert_way_out_found(
    what: &str,
    (index, joint, turn): (u64, &str, Vector3<f64>),
    (stuck, found): (&RefineOptions, &RefineOptions),
    (energy_ratio, error_ratio): (f64, f64),
) {
    let model = bodyshape_testkit::scape();
    let (images, beta, mut pose, world) = truth_start(index);
    pose.rotate(model.body.skeleton.index(joint).expect("joint"), nalgebra::UnitQuaternion::from_scaled_axis(turn));
    let stuck = refine(model, &images, &beta, &pose, stuck).expect("refines");
    let fit = refine(model, &images, &beta, &pose, found).expect("refines");
    let side = |f: &bodyshape_fit::Fit| f.iou.iter().find(|v| v.0 == "side").map(|v| v.1).expect("side view");
    let error = |f: &bodyshape_fit::Fit| mean_vertex_error(&f.mesh.vertices_f64(), &world);
    eprintln!(
        "without {what}: side IoU {:.4}, energy {:.1}, {:.2} mm; with: {:.4}, {:.1}, {:.2} mm",
        side(&stuck),
        stuck.terms.start_free(),
        1e3 * error(&stuck),
        side(&fit),
        fit.terms.start_free(),
        1e3 * error(&fit)
    );
    assert!(side(&fit) > 0.99 && side(&fit) > side(&stuck) + 0.005, "side IoU {} vs {}", side(&fit), side(&stuck));
    assert!(fit.terms.start_free() < energy_ratio * stuck.terms.start_free());
    assert!(error(&fit) < error_ratio * error(&stuck), "{} m vs {} m", error(&fit), error(&stuck));
}

#[test]
fn a_hand_left_in_a_local_minimum_is_turned_out_of_it() {
    // With the wrist proposals alone: side IoU 0.994, energy 74 (the wrists' prior as
    // tight as the other joints', as when the case was found).
    let neither = RefineOptions { wrist_proposal_rad: 0.0, hand_search_rad: 0.0, ..wrists_held() };
    let proposals = RefineOptions { hand_search_rad: 0.0, ..wrists_held() };
    assert_turned_hand_found("the wrist proposals", &neither, &proposals);
}

#[test]
fn a_hand_left_in_a_local_minimum_is_placed_by_overlap() {
    // With the search over the wrist's turns on the pixels the silhouettes and the
    // masks disagree on alone: side IoU 0.994, energy 57 (the wrists' prior tight).
    let neither = RefineOptions { wrist_proposal_rad: 0.0, hand_search_rad: 0.0, ..wrists_held() };
    let searched = RefineOptions { wrist_proposal_rad: 0.0, ..wrists_held() };
    assert_turned_hand_found("the overlap search", &neither, &searched);
}

/// The default settings with the wrists as the wrist proposals and the hand search
/// were built for: their joint prior as tight as the other joints' (σ 1°; the default
/// is 10°) and rebuilt at the other joints' threshold (0.25°; the default is 2°; with
/// both 1° and 2° this start ends elsewhere, 4.2 mm off, side IoU 0.988, a case
/// neither mechanism was built for).
fn wrists_held() -> RefineOptions {
    let default = RefineOptions::default();
    RefineOptions { wrist_sigma: default.pose_sigma, wrist_relinearise_rad: 0.0, ..hands_as_found() }
}

/// The default settings without the restart, with each rim vertex counted once
/// (`rim_spacing_px` 0) and the elbows held as the other joints (`elbow_sigma` 1°, no
/// elbow proposals): the energy under which the start of [`assert_turned_hand_found`]
/// was found to hold the hand in a local minimum and the hand mechanisms were built.
/// Counted by the outline's length (the default `rim_spacing_px`), the hand's dense
/// vertices no longer outweigh the arm's, and the same start is not held (side IoU
/// 0.995 from it with the wrists held); larger turns end elsewhere (4 mm off), a case
/// neither mechanism was built for. With the elbows free to bend (`elbow_sigma` 3°) the arm
/// too takes the hand out of it (side IoU 0.993).
fn hands_as_found() -> RefineOptions {
    let default = RefineOptions::default();
    RefineOptions { rim_spacing_px: 0.0, elbow_sigma: default.pose_sigma, elbow_proposal_rad: 0.0, ..no_restart() }
}

/// The default settings without the restart (`restart_points_off`), which would
/// find the hand or the placement too and hide the mechanism a test is about.
fn no_restart() -> RefineOptions {
    RefineOptions { restart_points_off: 0, ..RefineOptions::default() }
}

#[test]
fn a_turned_hand_is_followed_under_the_wrists_looser_prior() {
    // With neither the proposals nor the search, the wrists' default prior (10°) lets
    // plain refinement turn the hand into place: side IoU 0.995, energy 34.
    let neither = RefineOptions { wrist_proposal_rad: 0.0, hand_search_rad: 0.0, ..hands_as_found() };
    let held = RefineOptions { wrist_proposal_rad: 0.0, hand_search_rad: 0.0, ..wrists_held() };
    assert!(neither.wrist_sigma > 5.0 * held.wrist_sigma);
    assert_turned_hand_found("the wrists' looser prior", &held, &neither);
}

/// The most any vertex (m) of the body at θ lies from the same body rebuilt at θ's
/// pose (a true SCAPE rebuild, placed alike), after the mean shift of all vertices.
fn rebuild_gap(body: &LinearBody, theta: &[f64]) -> f64 {
    let model = bodyshape_testkit::scape();
    let layout = body.layout();
    let linear = body.world(theta);
    let rebuilt_body = LinearBody::new(model, &theta[layout.shape()], &body.pose_after(theta));
    let mut t = rebuilt_body.initial_theta(&theta[layout.shape()]);
    t[layout.placement()].copy_from_slice(&theta[layout.placement()]);
    let rebuilt = rebuilt_body.world(&t);
    let shift = linear.iter().zip(&rebuilt).map(|(a, b)| a - b).sum::<Vector3<f64>>() / linear.len() as f64;
    linear.iter().zip(&rebuilt).map(|(a, b)| (a - b - shift).norm()).fold(0.0, f64::max)
}

#[test]
fn a_wrist_turned_within_its_rebuild_threshold_moves_the_body_as_a_rebuild_would() {
    use bodyshape_fit::linear_body::REFINED_JOINTS;
    use bodyshape_fit::options::relinearise_threshold;
    let (_, _, body, theta, _) = setup(0);
    let options = RefineOptions::default();
    let turned = |joint: &str, angle: f64| {
        let r = REFINED_JOINTS.iter().position(|j| *j == joint).expect("refined joint");
        let mut t = theta.clone();
        for p in body.layout().joint(r) {
            t[p] = angle / 3f64.sqrt();
        }
        t
    };
    let wrist = relinearise_threshold(&options, "wrist_l");
    let elbow = relinearise_threshold(&options, "elbow_l");
    assert!(wrist >= 4.0 * elbow && (wrist - options.wrist_relinearise_rad).abs() < 1e-12, "{wrist} {elbow}");
    // A pixel of the default rig is ~3.6 mm at the body; the wrist's threshold keeps the
    // linearised hand within a fraction of it, as the other joints' keeps their limbs.
    let at_wrist = rebuild_gap(&body, &turned("wrist_l", wrist));
    let at_elbow = rebuild_gap(&body, &turned("elbow_l", elbow));
    let elbow_at_wrists = rebuild_gap(&body, &turned("elbow_l", wrist));
    eprintln!(
        "rebuild gap: wrist at {:.2}° {:.3} mm, elbow at {:.2}° {:.3} mm, elbow at {:.2}° {:.3} mm",
        wrist.to_degrees(),
        1e3 * at_wrist,
        elbow.to_degrees(),
        1e3 * at_elbow,
        wrist.to_degrees(),
        1e3 * elbow_at_wrists
    );
    assert!(at_wrist < 1e-3, "wrist: {at_wrist} m");
    assert!(at_wrist < elbow_at_wrists, "the hand is the smaller part: {at_wrist} vs {elbow_at_wrists} m");
}

#[test]
fn an_elbow_left_bent_off_is_bent_out_of_its_local_minimum() {
    // Sample 4's truth with its left elbow bent 6° back about x (the family's bend
    // axis) as the start: without the elbow proposals the fit ends with the side
    // view at IoU 0.980, energy 280, 4.7 mm off; with them 0.996, energy 38, 0.6 mm.
    let without = RefineOptions { elbow_proposal_rad: 0.0, ..no_restart() };
    let bend = Vector3::x() * (-6f64).to_radians();
    assert_way_out_found("the elbow proposals", (4, "elbow_l", bend), (&without, &no_restart()), (0.5, 0.5));
}
