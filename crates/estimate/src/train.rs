//! Learning the regressor set (`bodyshape train`): training bodies rendered on the
//! fly from a family (no dataset on disk), every setting's regressors fitted, and the
//! stature model the known-height settings condition β with.

use crate::dataset::{Pictures, SampleFamily, dataset};
use crate::regressors::{FEATURE_BLOCKS, HeightModel, SetEntry, Setting, standard_height};
use crate::starts::targets;
use anyhow::Result;
use bodyshape_learn::{FitOptions, Method, Regressor};
use bodyshape_scape::ScapeModel;
use bodyshape_synth::Rig;
use bodyshape_synth::noise::MaskNoise;
use bodyshape_synth::sample::CameraJitter;
use rayon::prelude::*;

/// What to learn and from which bodies.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// Training samples `0..n` of dataset `seed`.
    pub n: u64,
    pub seed: u64,
    /// Each setting with the regressors to learn for it.
    pub settings: Vec<(Setting, Vec<Method>)>,
    /// Noise-free masks (else ±1 px outline noise and small holes).
    pub clean: bool,
    /// Each sample's cameras jittered by this much (None: the default rig exactly).
    pub camera_jitter: Option<CameraJitter>,
    pub family: SampleFamily,
    /// Random Fourier features, whitened principal coordinates and mixture experts.
    pub fourier: usize,
    pub principal: usize,
    pub components: usize,
}

/// The fitting options for `outputs` targets of which the first `components` are
/// β: β counts fully in validation, each pose target a quarter.
fn fit_options(o: &TrainOptions, outputs: usize, components: usize) -> FitOptions {
    let weights = (0..outputs).map(|c| if c < components { 1.0 } else { 0.25 }).collect();
    FitOptions {
        fourier: o.fourier,
        principal: o.principal,
        components: o.components.max(1),
        output_weights: Some(weights),
        seed: o.seed,
        ..FitOptions::default()
    }
}

/// Learns every setting's regressors (progress on stderr); also the stature model
/// where a setting reads the known height.
pub fn train(model: &ScapeModel, o: &TrainOptions) -> Result<(Vec<SetEntry>, Option<HeightModel>)> {
    let settings = &o.settings;
    let started = std::time::Instant::now();
    let all = Rig::default_rig();
    let noise = (!o.clean).then(MaskNoise::default);
    eprintln!(
        "rendering {} training samples (seed {}, {} masks) and extracting features",
        o.n,
        o.seed,
        if o.clean { "clean" } else { "noisy" }
    );
    let limbs = o.family;
    let jitter = o.camera_jitter;
    let data = dataset(model, &all, o.seed, o.n, noise, jitter, limbs, Pictures::Masks)?;
    let k = model.components();
    let y: Vec<Vec<f64>> = data.iter().map(|d| targets(&d.params, k, &d.ground)).collect();
    // Heights (m) of the standard-pose bodies, where a setting takes the known height.
    let heights: Vec<f64> = if settings.iter().any(|(s, _)| s.known_height) {
        eprintln!("[{:.1}s] measuring heights for the known-height settings", started.elapsed().as_secs_f64());
        data.par_iter().map(|d| standard_height(model, &d.params)).collect()
    } else {
        vec![0.0; data.len()]
    };
    let height_model = if settings.iter().any(|(s, _)| s.known_height) {
        let betas: Vec<Vec<f64>> = data.iter().map(|d| d.params.beta.clone().unwrap_or_default()).collect();
        Some(HeightModel::fit(&betas, &heights, &model.shape.prior_covariance)?)
    } else {
        None
    };
    let mut set = Vec::new();
    for (setting, methods) in settings {
        let names = setting.label();
        // Features of a setting: the listed views' blocks of the full-rig features.
        let x: Vec<Vec<f32>> =
            data.iter().zip(&heights).map(|(d, &h)| setting.features(&d.features, &all, h)).collect();
        // The mixture's experts use the bandwidth validated for the kernel regressor.
        let mut kernel_sigma_factor: Option<f64> = None;
        for &method in methods {
            let t0 = std::time::Instant::now();
            eprintln!(
                "[{:.1}s] {}: {} regression, {} features → {} targets",
                started.elapsed().as_secs_f64(),
                names,
                method.name(),
                x[0].len(),
                y[0].len()
            );
            let mut opts = fit_options(o, y[0].len(), k);
            if let (Method::Mixture, Some(f)) = (method, kernel_sigma_factor) {
                opts.sigma_factors = vec![f];
            }
            let mut reg = Regressor::fit(method, &x, &y, &opts)?;
            if method == Method::Kernel {
                kernel_sigma_factor = Some(reg.map.sigma / (reg.map.principal.max(1) as f64).sqrt());
            }
            reg.info = serde_json::json!({
                "method": method.name(), "views": setting.views, "known_height": setting.known_height,
                "features": setting.blocks.iter().map(|&b| FEATURE_BLOCKS[b].0).collect::<Vec<_>>(),
                "n": o.n, "seed": o.seed, "mask_noise": !o.clean, "camera_jitter": o.camera_jitter.is_some(),
                "arm_abduction_deg": limbs.arm_abduction_deg, "leg_abduction_deg": limbs.leg_abduction_deg,
                "wrist_turn_deg": limbs.wrist_turn_deg,
                "features_rectified": true,
                "targets": { "beta": k, "pose_joints": model.body.skeleton.len(), "root_translation_from_ground_point": 3 },
                "lambda_linear": reg.lambda_linear, "lambda_kernel": reg.lambda_kernel, "sigma": reg.map.sigma,
                "principal": reg.map.principal, "fourier": reg.map.fourier(),
                "fit_seconds": t0.elapsed().as_secs_f64(),
            })
            .to_string();
            eprintln!(
                "    λ_linear {} λ_kernel {} σ {:.2} ({:.1}s)",
                reg.lambda_linear,
                reg.lambda_kernel,
                reg.map.sigma,
                t0.elapsed().as_secs_f64()
            );
            set.push((setting.clone(), reg));
        }
    }
    Ok((set, height_model))
}
