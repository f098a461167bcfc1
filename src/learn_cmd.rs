//! `bodyshape train` and `bodyshape eval`: the regression stage (issue 5, ridge
//! baseline so far) and its held-out evaluation table.

use anyhow::{Context, Result, bail};
use bodyshape_features::extract::mask_features;
use bodyshape_geometry::atomic::write_atomic;
use bodyshape_learn::Ridge;
use bodyshape_measure::{DEFAULT_DENSITY_KG_PER_L, measure_body};
use bodyshape_scape::ScapeModel;
use bodyshape_synth::Rig;
use bodyshape_synth::render::Layer;
use bodyshape_synth::sample::{self, SampleParams, SamplerConfig};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// Training samples rendered on the fly.
    #[arg(long, default_value_t = 2000)]
    pub n: u64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// View settings to learn, each a comma-separated list of default-rig views,
    /// settings separated by ';' (default: two views, and the front view alone).
    #[arg(long, default_value = "front,side;front")]
    pub views: String,
    #[arg(long, default_value = "assets/regressor.bsr.gz")]
    pub out: PathBuf,
    /// SCAPE model file (default: the embedded one).
    #[arg(long)]
    pub model: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    #[arg(long, default_value_t = 500)]
    pub n: u64,
    #[arg(long, default_value_t = 999)]
    pub seed: u64,
    /// Regressor file written by `bodyshape train` (default: the embedded one).
    #[arg(long)]
    pub regressor: Option<PathBuf>,
    /// Evaluate only this view setting (comma separated); default: every setting
    /// the regressor file holds.
    #[arg(long)]
    pub views: Option<String>,
    #[arg(long)]
    pub json: bool,
    /// SCAPE model file (default: the embedded one).
    #[arg(long)]
    pub model: Option<PathBuf>,
}

fn parse_views(v: &str) -> Result<Rig> {
    let names: Vec<String> = v.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect();
    if names.is_empty() {
        bail!("--views names no view");
    }
    Rig::default_rig().select(&names).map_err(anyhow::Error::msg).context("--views")
}

/// Features and true β of samples `range` of dataset `seed`.
fn dataset(model: &ScapeModel, rig: &Rig, seed: u64, n: u64) -> Result<Vec<(SampleParams, Vec<f32>)>> {
    let config = SamplerConfig { rig: rig.clone(), ..SamplerConfig::default() };
    sample::stream(model, &config, seed, 0..n, &[Layer::Mask])
        .map(|(params, images)| {
            let views: Vec<(&bodyshape_synth::Camera, &[u8])> =
                params.rig.views.iter().zip(&images).map(|((_, c), (_, img))| (c, img.mask.as_slice())).collect();
            let f = mask_features(&views).with_context(|| format!("sample {}", params.index))?;
            Ok((params, f))
        })
        .collect()
}

/// Magic tag and version of a regressor set file (one regressor per view setting).
pub const SET_MAGIC: &str = "BSREGSET";
pub const SET_VERSION: u32 = 1;

/// Reads a regressor set: `(views, ridge)` per setting.
pub fn read_set(bytes: &[u8]) -> Result<Vec<(Vec<String>, Ridge)>> {
    let mut r = bodyshape_geometry::binio::Reader::new(bytes, SET_MAGIC, SET_VERSION)?;
    let n = r.u32("setting count")? as usize;
    let mut out = Vec::new();
    for _ in 0..n.min(64) {
        let views: Vec<String> = r.str("views")?.split(',').map(str::to_string).collect();
        let blob = r.u32s("ridge")?;
        let bytes: Vec<u8> = blob.iter().flat_map(|w| w.to_le_bytes()).collect();
        let len = r.u32("ridge length")? as usize;
        if len > bytes.len() {
            bail!("regressor file: ridge block shorter than its length");
        }
        out.push((views, Ridge::from_bytes(&bytes[..len])?));
    }
    r.finish()?;
    if out.is_empty() {
        bail!("regressor file holds no regressor");
    }
    Ok(out)
}

fn write_set(set: &[(Vec<String>, Ridge)]) -> Vec<u8> {
    let mut w = bodyshape_geometry::binio::Writer::new(SET_MAGIC, SET_VERSION);
    w.u32(set.len() as u32);
    for (views, ridge) in set {
        w.str(&views.join(","));
        let mut bytes = ridge.to_bytes();
        let len = bytes.len();
        bytes.resize(len.div_ceil(4) * 4, 0);
        let words: Vec<u32> = bytes.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        w.u32s(&words);
        w.u32(len as u32);
    }
    w.bytes
}

#[cfg(embedded_regressor)]
const EMBEDDED: Option<&[u8]> = Some(include_bytes!("../assets/regressor.bsr.gz"));
#[cfg(not(embedded_regressor))]
const EMBEDDED: Option<&[u8]> = None;

/// The regressor set from `path` or the embedded default.
pub fn load_set(path: Option<&Path>) -> Result<Vec<(Vec<String>, Ridge)>> {
    let bytes = match path {
        Some(p) => std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?,
        None => EMBEDDED.context("this binary was built without assets/regressor.bsr.gz; run `bodyshape train` and rebuild, or pass --regressor FILE")?.to_vec(),
    };
    let name = path.map_or("embedded regressor".to_string(), |p| p.display().to_string());
    let raw = bodyshape_geometry::binio::gunzip(&bytes)
        .with_context(|| format!("{name} is not a regressor file (not gzip data)"))?;
    read_set(&raw).with_context(|| name.clone())
}

pub fn train(args: TrainArgs, body_model: Option<&Path>) -> Result<()> {
    if args.n < 50 {
        bail!("--n must be at least 50");
    }
    let settings: Vec<Rig> = args.views.split(';').map(parse_views).collect::<Result<_>>()?;
    let model = crate::model_cmd::load_scape(args.model.as_deref(), crate::cli::load_model(body_model)?)?;
    let started = std::time::Instant::now();
    let all = Rig::default_rig();
    eprintln!("rendering {} training samples (seed {}) and extracting features", args.n, args.seed);
    let data = dataset(&model, &all, args.seed, args.n)?;
    let mut set = Vec::new();
    for rig in &settings {
        let names: Vec<String> = rig.views.iter().map(|v| v.0.clone()).collect();
        // Features of a setting: the listed views' blocks of the full-rig features.
        let x: Vec<Vec<f32>> = data.iter().map(|d| select_views(&d.1, &all, &names)).collect();
        let y: Vec<Vec<f64>> = data.iter().map(|d| d.0.beta.clone().unwrap_or_default()).collect();
        eprintln!(
            "[{:.1}s] {}: ridge regression, {} features → {} shape coefficients",
            started.elapsed().as_secs_f64(),
            names.join("+"),
            x[0].len(),
            y[0].len()
        );
        let mut ridge = Ridge::fit_validated(&x, &y, &[1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1000.0], 0.15)?;
        ridge.info = serde_json::json!({ "method": "ridge", "views": names, "features": "contour+distance", "n": args.n, "seed": args.seed }).to_string();
        set.push((names, ridge));
    }
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    write_atomic(&args.out, &bodyshape_geometry::binio::gzip(&write_set(&set)))
        .with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!("[{:.1}s] wrote {}", started.elapsed().as_secs_f64(), args.out.display());
    Ok(())
}

/// The feature blocks of `names` out of features computed for every view of `rig`.
fn select_views(features: &[f32], rig: &Rig, names: &[String]) -> Vec<f32> {
    let per_view = features.len() / rig.views.len().max(1);
    names
        .iter()
        .filter_map(|n| rig.views.iter().position(|v| &v.0 == n))
        .flat_map(|k| features[k * per_view..(k + 1) * per_view].iter().copied())
        .collect()
}

/// Mean, median and 90th percentile of absolute errors.
fn stats(mut v: Vec<f64>) -> serde_json::Value {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    serde_json::json!({ "mean": v.iter().sum::<f64>() / v.len() as f64, "median": q(0.5), "p90": q(0.9) })
}

/// A method's shape prediction for held-out case i.
type Predictor<'a> = Box<dyn Fn(usize) -> Vec<f64> + Sync + 'a>;

pub fn eval(args: EvalArgs, body_model: Option<&Path>) -> Result<()> {
    if args.n == 0 {
        bail!("--n must be at least 1");
    }
    let mut set = load_set(args.regressor.as_deref())?;
    if let Some(v) = &args.views {
        let wanted: Vec<String> = parse_views(v)?.views.into_iter().map(|x| x.0).collect();
        set.retain(|(views, _)| *views == wanted);
        if set.is_empty() {
            bail!("--views {v}: the regressor file has no regressor for this view setting");
        }
    }
    let model = crate::model_cmd::load_scape(args.model.as_deref(), crate::cli::load_model(body_model)?)?;
    let all = Rig::default_rig();
    // Baseline: linear map from true (height, mass) to β, fitted on training seeds.
    let train_set = dataset(&model, &all, 1, (args.n * 4).clamp(50, 400))?;
    let truth_hm = |p: &SampleParams| -> Result<(f64, f64)> {
        let m = measure_body(&sample::standard_body(&model, p).mesh, &model.body, DEFAULT_DENSITY_KG_PER_L)?;
        Ok((m.height_m, m.mass_kg))
    };
    let hm_x: Vec<Vec<f32>> =
        train_set.par_iter().map(|(p, _)| truth_hm(p).map(|(h, m)| vec![h as f32, m as f32])).collect::<Result<_>>()?;
    let hm_y: Vec<Vec<f64>> = train_set.iter().map(|(p, _)| p.beta.clone().unwrap_or_default()).collect();
    let hm_ridge = Ridge::fit(&hm_x, &hm_y, 1e-6)?;
    eprintln!("evaluating on {} held-out samples (seed {})", args.n, args.seed);
    let test = dataset(&model, &all, args.seed, args.n)?;
    let truths: Vec<(bodyshape_body::Body, bodyshape_measure::Measurements)> = test
        .par_iter()
        .map(|(p, _)| {
            let b = sample::standard_body(&model, p);
            let m = measure_body(&b.mesh, &model.body, DEFAULT_DENSITY_KG_PER_L)?;
            Ok((b, m))
        })
        .collect::<Result<_>>()?;
    let mut table = Vec::new();
    for (views, ridge) in &set {
        let methods: Vec<(&str, Predictor<'_>)> = vec![
            ("ridge", Box::new(|i: usize| ridge.predict(&select_views(&test[i].1, &all, views)))),
            ("mean-body", Box::new(|_| model.shape.prior_mean.clone())),
            (
                "height-mass-linear",
                Box::new(|i: usize| hm_ridge.predict(&[truths[i].1.height_m as f32, truths[i].1.mass_kg as f32])),
            ),
        ];
        for (method, predict) in &methods {
            let rows: Vec<[f64; 8]> = (0..test.len())
                .into_par_iter()
                .map(|i| -> Result<[f64; 8]> {
                    let started = std::time::Instant::now();
                    let beta = predict(i);
                    let seconds = started.elapsed().as_secs_f64();
                    let p = SampleParams { beta: Some(beta), phenotype: None, ..test[i].0.clone() };
                    let body = sample::standard_body(&model, &p);
                    let m = measure_body(&body.mesh, &model.body, DEFAULT_DENSITY_KG_PER_L)?;
                    let (tb, t) = &truths[i];
                    let vertex = body
                        .mesh
                        .vertices_f64()
                        .iter()
                        .zip(tb.mesh.vertices_f64())
                        .map(|(a, b)| (a - b).norm())
                        .sum::<f64>()
                        / body.mesh.vertices.len() as f64;
                    let d =
                        |a: Option<f64>, b: Option<f64>| (a.unwrap_or(f64::NAN) - b.unwrap_or(f64::NAN)).abs() * 1e3;
                    Ok([
                        vertex * 1e3,
                        (m.height_m - t.height_m).abs() * 1e3,
                        d(m.chest_circ_m, t.chest_circ_m),
                        d(m.waist_circ_m, t.waist_circ_m),
                        d(m.hip_circ_m, t.hip_circ_m),
                        (m.volume_l - t.volume_l).abs() / t.volume_l * 100.0,
                        (m.mass_kg - t.mass_kg).abs(),
                        seconds,
                    ])
                })
                .collect::<Result<_>>()?;
            let col = |c: usize| rows.iter().map(|r| r[c]).collect::<Vec<f64>>();
            let mut secs = col(7);
            secs.sort_by(f64::total_cmp);
            table.push(serde_json::json!({
                "method": method, "views": views, "refined": false, "input": "mask",
                "vertex_mm": stats(col(0)), "height_mm": stats(col(1)), "chest_mm": stats(col(2)),
                "waist_mm": stats(col(3)), "hip_mm": stats(col(4)), "volume_pct": stats(col(5)),
                "mass_kg": stats(col(6)), "seconds_per_case": { "median": secs[secs.len() / 2] },
            }));
        }
    }
    let doc = serde_json::json!({ "n": args.n, "seed": args.seed, "rows": table });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "{:<20} {:<11} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
            "method (MAE)", "views", "vertex mm", "height mm", "chest mm", "waist mm", "hip mm", "volume %", "mass kg"
        );
        for r in &table {
            let g = |k: &str| r[k]["mean"].as_f64().unwrap_or(f64::NAN);
            let v: Vec<&str> =
                r["views"].as_array().map(|a| a.iter().filter_map(|x| x.as_str()).collect()).unwrap_or_default();
            println!(
                "{:<20} {:<11} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.2} {:>9.2}",
                r["method"].as_str().unwrap_or(""),
                v.join("+"),
                g("vertex_mm"),
                g("height_mm"),
                g("chest_mm"),
                g("waist_mm"),
                g("hip_mm"),
                g("volume_pct"),
                g("mass_kg")
            );
        }
    }
    Ok(())
}
