//! What the held-out evaluation reads: its options, the held-out cases with their
//! truths, the baselines, and the regression rows.

use crate::MaskOffset;
use crate::dataset::{Example, Pictures, SampleFamily};
use crate::eval::errors::{CaseErrors, Predictor, Truth, add_error_stats, case_errors, joint_errors_deg};
use crate::regressors::{SetEntry, Setting};
use crate::starts::{add_ground, mirrored_targets, targets};
use anyhow::{Context, Result, bail};
use bodyshape_learn::Regressor;
use bodyshape_measure::{DEFAULT_DENSITY_KG_PER_L, measure_body};
use bodyshape_scape::ScapeModel;
use bodyshape_synth::Rig;
use bodyshape_synth::noise::MaskNoise;
use bodyshape_synth::sample::{self, CameraJitter, SampleParams, SamplerConfig, ShapeSource};
use nalgebra::Vector3;
use rayon::prelude::*;
use std::path::PathBuf;

/// What is held out and how it is estimated.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// Held-out samples `0..n` of dataset `seed`.
    pub n: u64,
    pub seed: u64,
    /// Only the settings of these views (None: every setting of the set).
    pub views: Option<Vec<String>>,
    /// The rig the held-out bodies are photographed by (a side camera at −x is
    /// regressed mirrored, as an estimate is).
    pub rig: Rig,
    /// Each sample's cameras jittered by this much (None: the rig as it is).
    pub camera_jitter: Option<CameraJitter>,
    /// How the bodies are drawn and stand.
    pub family: SampleFamily,
    /// Masks (with `mask_noise`, None: clean) or photos segmented automatically.
    pub pictures: Pictures,
    pub mask_noise: Option<MaskNoise>,
    /// Refine the best regressor's answer too (`"refined": true` rows).
    pub refine: Option<RefineEval>,
}

impl EvalOptions {
    /// `mask` or `photo`, as the rows name the input.
    pub(crate) fn input(&self) -> &'static str {
        if self.pictures == Pictures::Masks { "mask" } else { "photo" }
    }

    /// Refused combinations, named by the flags that make them.
    pub fn check(&self) -> Result<()> {
        if self.n == 0 {
            bail!("--n must be at least 1");
        }
        if let Some(r) = &self.refine {
            if self.family.shape == ShapeSource::Phenotype && r.perturbed {
                bail!(
                    "--shape phenotype: the MakeHuman bodies have no true β to perturb, so --refine-perturbed needs --shape pca"
                );
            }
            if let Some(bad) = r.cases.iter().flatten().find(|&&c| c >= self.n) {
                bail!("--cases {bad}: the held-out samples are 0..{} (--n {})", self.n - 1, self.n);
            }
        }
        Ok(())
    }
}

/// How the refined rows are made (`eval --refine` and its validation knobs).
#[derive(Clone, Debug, PartialEq)]
pub struct RefineEval {
    /// Also start from a β 2σ (Mahalanobis) off the truth; report how often that ends
    /// within 5 mm.
    pub perturbed: bool,
    /// Start from the truth (a MakeHuman body: the shape space's closest body).
    pub from_truth: bool,
    /// Photos fitted by their edges and shading too.
    pub photo_terms: bool,
    /// β's PCA prior weight and the wrists' and elbows' joint-prior σ (°); None:
    /// the refinement's defaults.
    pub prior_weight: Option<f64>,
    pub wrist_sigma_deg: Option<f64>,
    pub elbow_sigma_deg: Option<f64>,
    /// Levels of the image pyramid (1: full resolution only).
    pub pyramid_levels: usize,
    /// The last phase (outlines matched by the way they face), and the restart.
    pub facing_phase: bool,
    pub restart: bool,
    pub mask_offset: MaskOffset,
    /// Write views under IoU 0.98 against the true silhouette here.
    pub dump_views: Option<PathBuf>,
    /// Only these samples.
    pub cases: Option<Vec<u64>>,
}

impl Default for RefineEval {
    fn default() -> Self {
        Self {
            perturbed: false,
            from_truth: false,
            photo_terms: true,
            prior_weight: None,
            wrist_sigma_deg: None,
            elbow_sigma_deg: None,
            pyramid_levels: 1,
            facing_phase: true,
            restart: true,
            mask_offset: MaskOffset::Auto,
            dump_views: None,
            cases: None,
        }
    }
}

/// The held-out cases and what every row reads of them.
pub(crate) struct HeldOut<'a> {
    pub(crate) model: &'a ScapeModel,
    pub(crate) set: &'a [SetEntry],
    pub(crate) height_model: Option<&'a crate::regressors::HeightModel>,
    pub(crate) options: &'a EvalOptions,
    pub(crate) test: Vec<Example>,
    pub(crate) truths: Vec<Truth>,
    /// The joints any held-out pose turns (the pose error's).
    pub(crate) varied: Vec<usize>,
}

/// A sample's standard body and its measurements.
pub(crate) fn standard(
    model: &ScapeModel,
    p: &SampleParams,
) -> Result<(bodyshape_body::Body, bodyshape_measure::Measurements)> {
    let b = sample::standard_body(model, p);
    let m = measure_body(&b.mesh, &model.body, DEFAULT_DENSITY_KG_PER_L)?;
    Ok((b, m))
}

/// The baselines, fitted on training seed 1: the mean body (prior mean β, mean
/// pose) and a linear map from true (height, mass) to every target (Bartol et al.
/// 2022).
pub(crate) struct Baselines {
    mean_targets: Vec<f64>,
    height_mass: Regressor,
}

impl Baselines {
    pub(crate) fn fit(model: &ScapeModel, n: u64) -> Result<Self> {
        let k = model.components();
        let config = SamplerConfig::default();
        let train_params: Vec<SampleParams> =
            (0..(n * 4).clamp(50, 1000)).map(|i| sample::draw(model, &config, 1, i)).collect();
        let hm_x: Vec<Vec<f32>> = train_params
            .par_iter()
            .map(|p| standard(model, p).map(|(_, m)| vec![m.height_m as f32, m.mass_kg as f32]))
            .collect::<Result<_>>()?;
        let hm_y: Vec<Vec<f64>> = train_params.iter().map(|p| targets(p, k, &Vector3::zeros())).collect();
        let height_mass = Regressor::least_squares(&hm_x, &hm_y)?;
        let mut mean_targets: Vec<f64> =
            (0..hm_y[0].len()).map(|c| hm_y.iter().map(|t| t[c]).sum::<f64>() / hm_y.len() as f64).collect();
        mean_targets[..k].copy_from_slice(&model.shape.prior_mean);
        Ok(Self { mean_targets, height_mass })
    }
}

/// A method's errors on every held-out case ([`case_errors`]), by its name.
pub(crate) type MethodRows<'a> = (&'a str, Vec<CaseErrors>);

impl HeldOut<'_> {
    /// Every regressor of `setting` and the baselines as predictors of [`targets`].
    fn predictors<'a>(&'a self, setting: &'a Setting, baselines: &'a Baselines) -> Vec<(&'a str, bool, Predictor<'a>)> {
        let (model, (k, joints)) = (self.model, (self.model.components(), self.model.body.skeleton.len()));
        let (test, truths, rig) = (&self.test, &self.truths, &self.options.rig);
        let mut methods: Vec<(&str, bool, Predictor<'_>)> = self
            .set
            .iter()
            .filter(|(s, _)| s == setting)
            .map(|(_, reg)| -> (&str, bool, Predictor<'_>) {
                (
                    reg.method.name(),
                    true,
                    Box::new(move |i: usize| {
                        let h = truths[i].2.height_m;
                        let mut t = reg.predict(&setting.features(&test[i].features, rig, h));
                        add_ground(&mut t, k, joints, &test[i].ground);
                        if test[i].mirrored {
                            t = mirrored_targets(model, &t)?;
                        }
                        if let (true, Some(hm)) = (setting.known_height, self.height_model) {
                            let b = hm.condition(model, &truths[i].0, &t[..k], h);
                            t[..k].copy_from_slice(&b);
                        }
                        Ok(t)
                    }),
                )
            })
            .collect();
        methods.push(("mean-body", false, Box::new(|_| Ok(baselines.mean_targets.clone()))));
        methods.push((
            "height-mass-linear",
            false,
            Box::new(|i: usize| {
                Ok(baselines.height_mass.predict(&[truths[i].2.height_m as f32, truths[i].2.mass_kg as f32]))
            }),
        ));
        methods
    }

    /// The regression rows of `setting` (its regressors and the baselines), pushed
    /// onto `table`; also each method's per-case errors.
    pub(crate) fn regression_rows<'a>(
        &'a self,
        setting: &'a Setting,
        baselines: &'a Baselines,
        table: &mut Vec<serde_json::Value>,
    ) -> Result<Vec<MethodRows<'a>>> {
        let (model, test, views) = (self.model, &self.test, &setting.views);
        let noise = self.noise();
        let mut out = Vec::new();
        for (method, uses_images, predict) in self.predictors(setting, baselines) {
            let (rows, by_joint): (Vec<CaseErrors>, Vec<Vec<f64>>) = (0..test.len())
                .into_par_iter()
                .map(|i| {
                    let started = std::time::Instant::now();
                    let prediction = predict(i)?;
                    let mut seconds = started.elapsed().as_secs_f64();
                    if uses_images {
                        seconds += test[i].feature_seconds * views.len() as f64 / self.options.rig.views.len() as f64;
                    }
                    let errors = case_errors(model, &self.truths[i], &prediction, &self.varied, seconds)
                        .with_context(|| format!("{method} on {}", views.join(",")))?;
                    Ok((errors, joint_errors_deg(model, &self.truths[i].0, &prediction, &self.varied)))
                })
                .collect::<Result<Vec<_>>>()?
                .into_iter()
                .unzip();
            let col = |c: usize| rows.iter().map(|r| r[c]).collect::<Vec<f64>>();
            let mut secs = col(10);
            secs.sort_by(f64::total_cmp);
            let inputs: Vec<&str> = if setting.known_height { vec!["height"] } else { vec![] };
            let mut row = serde_json::json!({
                "method": method, "views": views, "known_inputs": inputs, "refined": false,
                "input": self.options.input(), "mask_noise": noise.is_some(),
                "mask_noise_px": noise.map_or(0, |z| z.boundary_px), "mask_bias_px": noise.map_or(0, |z| z.bias_px),
            });
            add_error_stats(&mut row, &rows);
            row["seconds_per_case"] = serde_json::json!({ "median": secs[secs.len() / 2] });
            // Which joints the pose error is in: the mean per varied joint.
            row["pose_deg_by_joint"] = self
                .varied
                .iter()
                .enumerate()
                .map(|(c, &j)| {
                    let mean = by_joint.iter().map(|e| e[c]).sum::<f64>() / by_joint.len().max(1) as f64;
                    (model.body.skeleton.names[j].clone(), serde_json::json!((mean * 1e3).round() / 1e3))
                })
                .collect::<serde_json::Map<_, _>>()
                .into();
            table.push(row);
            out.push((method, rows));
        }
        Ok(out)
    }

    /// The masks' noise (None for photos or clean masks).
    pub(crate) fn noise(&self) -> Option<MaskNoise> {
        if self.options.pictures == Pictures::Masks { self.options.mask_noise } else { None }
    }
}
