//! `bodyshape synth`: rendered datasets on disk, one folder per sample.

use anyhow::{Context, Result, bail};
use bodyshape_geometry::atomic::write_atomic;
use bodyshape_synth::Rig;
use bodyshape_synth::folders::{
    SampleFolder, contact_sheet, remove_stale_temporaries, sample_dir, write_manifest, write_sample,
};
use bodyshape_synth::render::Layer;
use bodyshape_synth::sample::{self, SamplerConfig, ShapeSource};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Options of `bodyshape synth`.
#[derive(clap::Args, Debug)]
pub struct SynthArgs {
    /// Number of samples (indices 0..N).
    #[arg(long)]
    pub n: u64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (created; must not be a file).
    #[arg(long)]
    pub out: PathBuf,
    /// Views to render, comma separated (default: every view of the rig).
    #[arg(long)]
    pub views: Option<String>,
    /// Layers: mask, depth, normals, shading, photo, edges (comma separated); with
    /// photo, each view's background plate (`plate_<view>.png`, nobody in it) too.
    /// `scan` instead: raw depth-camera scans (scan.ply, markers.json, mesh.obj).
    #[arg(long, default_value = "mask")]
    pub render: String,
    /// Render only indices i with i % K == I ("I/K"): K machines make disjoint parts.
    #[arg(long)]
    pub shard: Option<String>,
    /// Camera file (CONVENTIONS.md layout; default: the default rig).
    #[arg(long)]
    pub cameras: Option<PathBuf>,
    /// Shapes from the SCAPE prior (pca) or MakeHuman phenotypes (phenotype); the
    /// default is pca for pictures and phenotype for `--render scan`.
    #[arg(long)]
    pub shape: Option<String>,
    /// Wider everyday poses instead of the standing measurement-pose family.
    #[arg(long)]
    pub wide_poses: bool,
    /// How far the upper arms are raised from the body (°; one angle or LO,HI; 0
    /// hanging down, 90 horizontal).
    #[arg(long, default_value = "30,60")]
    pub arm_abduction: String,
    /// Measurement poses: how far both legs are turned out from the body (°; one
    /// angle or LO,HI, at most 20), feet set apart as measurement photos often ask.
    /// The default 0 is the family's stance (the rest of each sample stays the same).
    #[arg(long, default_value = "0")]
    pub leg_abduction: String,
    /// With --leg-abduction: turn out one leg only (left or right at random), the
    /// weight on the other.
    #[arg(long)]
    pub one_leg_out: bool,
    /// Turn each body's wrists by up to this much (°, at most 45) about each axis.
    #[arg(long, default_value_t = 0.0, value_parser = parse_wrist_turn)]
    pub wrist_turn: f64,
    /// Scans only: bodies in the template's rest pose (a shape set) instead of random
    /// measurement poses.
    #[arg(long)]
    pub rest_pose: bool,
    /// Jitter camera distance, height and tilt per sample.
    #[arg(long)]
    pub camera_jitter: bool,
    /// Light each sample's shading and photos by its own random light and skin tone
    /// (seeded; `synth::sample::lighting`) instead of the default light.
    #[arg(long)]
    pub random_lighting: bool,
    /// Photo background: flat, gradient or texture.
    #[arg(long, default_value = "texture")]
    pub background: String,
    /// Also write each sample's posed mesh (mesh.obj).
    #[arg(long)]
    pub mesh: bool,
    /// SCAPE model file (default: the embedded one).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Also write a contact sheet PNG: the first samples' rendered layers, ¼ size.
    #[arg(long)]
    pub contact_sheet: Option<PathBuf>,
}

/// `--arm-abduction`: "A" or "LO,HI" in degrees, 0 ≤ LO ≤ HI ≤ 90.
pub fn parse_arm_abduction(s: &str) -> Result<(f64, f64)> {
    parse_degree_range("--arm-abduction", s, 90.0)
}

/// `--leg-abduction`: "A" or "LO,HI" in degrees, 0 ≤ LO ≤ HI ≤ 20.
pub fn parse_leg_abduction(s: &str) -> Result<(f64, f64)> {
    parse_degree_range("--leg-abduction", s, 20.0)
}

/// `--wrist-turn`: degrees, 0 ≤ A ≤ 45.
pub fn parse_wrist_turn(s: &str) -> Result<f64> {
    let a: f64 = s.trim().parse().with_context(|| {
        format!("--wrist-turn '{s}': give one angle (degrees), the most each wrist turns about each axis")
    })?;
    if !(0.0..=45.0).contains(&a) {
        bail!("--wrist-turn '{s}': need 0 ≤ A ≤ 45 degrees");
    }
    Ok(a)
}

/// `--one-leg-out` needs legs to turn: an error when `legs` (°, from
/// [`parse_leg_abduction`]) is (0, 0).
pub fn check_one_leg_out(one_leg_out: bool, legs: (f64, f64)) -> Result<()> {
    if one_leg_out && legs.1 <= 0.0 {
        bail!("--one-leg-out turns one leg out by --leg-abduction's angle: give --leg-abduction above 0");
    }
    Ok(())
}

/// `flag`'s "A" or "LO,HI" in degrees, 0 ≤ LO ≤ HI ≤ `max`.
fn parse_degree_range(flag: &str, s: &str, max: f64) -> Result<(f64, f64)> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let number = |t: &str| -> Result<f64> {
        let v: f64 = t.parse().with_context(|| format!("{flag} '{s}': '{t}' is not a number of degrees"))?;
        if !v.is_finite() {
            bail!("{flag} '{s}': '{t}' is not finite");
        }
        Ok(v)
    };
    let (lo, hi) = match parts.as_slice() {
        [a] => (number(a)?, number(a)?),
        [a, b] => (number(a)?, number(b)?),
        _ => bail!("{flag} '{s}': give one angle or LO,HI (degrees)"),
    };
    if !(0.0..=max).contains(&lo) || !(0.0..=max).contains(&hi) || lo > hi {
        bail!("{flag} '{s}': need 0 ≤ LO ≤ HI ≤ {max} degrees");
    }
    Ok((lo, hi))
}

fn parse_shard(s: &str) -> Result<(u64, u64)> {
    let (i, k) = s.split_once('/').with_context(|| format!("--shard '{s}' is not I/K"))?;
    let (i, k): (u64, u64) = (
        i.trim().parse().context("--shard: I is not a number")?,
        k.trim().parse().context("--shard: K is not a number")?,
    );
    if k == 0 || i >= k {
        bail!("--shard {s}: need 0 ≤ I < K");
    }
    Ok((i, k))
}

pub fn run(args: SynthArgs, body_model: Option<&Path>) -> Result<()> {
    if args.n == 0 || args.n > MAX_SAMPLES {
        bail!("--n must be in 1–{MAX_SAMPLES}, got {}", args.n);
    }
    if args.render.trim() == "scan" {
        return run_scans(&args, body_model);
    }
    let layers: Vec<Layer> = args
        .render
        .split(',')
        .map(|s| s.trim().parse::<Layer>())
        .collect::<Result<_, _>>()
        .map_err(anyhow::Error::msg)
        .context("--render")?;
    let mut rig = match &args.cameras {
        Some(p) => {
            let text = crate::files::read_json_text(p)?;
            Rig::from_json_str(&text).with_context(|| format!("{}", p.display()))?
        }
        None => Rig::default_rig(),
    };
    if let Some(v) = &args.views {
        let names: Vec<String> = v.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect();
        if names.is_empty() {
            bail!("--views names no view");
        }
        rig = rig.select(&names).map_err(anyhow::Error::msg).context("--views")?;
    }
    let shape = match args.shape.as_deref().unwrap_or("pca") {
        "pca" => ShapeSource::Pca,
        "phenotype" => ShapeSource::Phenotype,
        other => bail!("--shape: unknown shape source '{other}' (pca or phenotype)"),
    };
    let background = args.background.as_str();
    if !matches!(background, "flat" | "gradient" | "texture") {
        bail!("--background: unknown background '{background}' (flat, gradient or texture)");
    }
    let (shard, shards) = match &args.shard {
        Some(s) => parse_shard(s)?,
        None => (0, 1),
    };
    if args.out.exists() && !args.out.is_dir() {
        bail!("--out {} exists and is not a folder", args.out.display());
    }
    let body = bodyshape_estimate::models::load_body_model(body_model)?;
    let model = bodyshape_estimate::models::load_scape(args.model.as_deref(), body)?;
    let config = SamplerConfig {
        shape,
        wide_poses: args.wide_poses,
        arm_abduction_deg: parse_arm_abduction(&args.arm_abduction)?,
        leg_abduction_deg: parse_leg_abduction(&args.leg_abduction)
            .and_then(|legs| check_one_leg_out(args.one_leg_out, legs).map(|()| legs))?,
        one_leg_out: args.one_leg_out,
        wrist_turn_deg: args.wrist_turn,
        camera_jitter: args.camera_jitter,
        jitter: sample::CameraJitter::default(),
        rig,
        random_lighting: args.random_lighting,
    };
    // The body must be in front of every camera: check the average body once.
    let probe = sample::body(
        &model,
        &sample::draw(&model, &SamplerConfig { camera_jitter: false, ..config.clone() }, args.seed, 0),
    );
    for (name, cam) in &config.rig.views {
        let behind = (0..probe.mesh.vertices.len())
            .filter(|&i| cam.to_camera(&probe.mesh.vertex(i)).z <= bodyshape_synth::raster::NEAR)
            .count();
        if behind > 0 {
            bail!(
                "view '{name}': the body is behind the camera or closer than {} m ({behind} vertices)",
                bodyshape_synth::raster::NEAR
            );
        }
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    remove_stale_temporaries(&args.out);
    let indices: Vec<u64> = (0..args.n).filter(|i| i % shards == shard).collect();
    let todo: Vec<u64> =
        indices.iter().copied().filter(|&i| !sample_dir(&args.out, i).join("truth.json").exists()).collect();
    let skipped = indices.len() - todo.len();
    let bar = indicatif::ProgressBar::new(todo.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} samples  {per_sec}  ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    if skipped > 0 {
        eprintln!("{skipped} samples already complete, skipped");
    }
    todo.par_iter().try_for_each(|&i| -> Result<()> {
        // One SCAPE build per sample: the one that placed it on the ground.
        let (params, body) = sample::draw_with_body(&model, &config, args.seed, i);
        let folder = SampleFolder {
            out: args.out.clone(),
            seed: args.seed,
            random_lighting: args.random_lighting,
            mesh: args.mesh,
        };
        write_sample(&folder, &model, &params, &body, &layers, background)?;
        bar.inc(1);
        Ok(())
    })?;
    bar.finish_and_clear();
    write_manifest(&args.out, args.n)?;
    if let Some(sheet) = &args.contact_sheet {
        contact_sheet(&args.out, &indices, &config.rig, &layers, sheet)?;
        eprintln!("wrote {}", sheet.display());
    }
    eprintln!("wrote {} samples to {} ({} skipped as complete)", todo.len(), args.out.display(), skipped);
    Ok(())
}

/// `--render scan`: per sample `scan.ply` (points + normals), `markers.json` and the
/// true `mesh.obj`; `examples.json` lists them as `model build --from-scans` reads it.
fn run_scans(args: &SynthArgs, body_model: Option<&Path>) -> Result<()> {
    if args.out.exists() && !args.out.is_dir() {
        bail!("--out {} exists and is not a folder", args.out.display());
    }
    let shape = crate::register_cmd::scan_shape_source(args.shape.as_deref().unwrap_or("phenotype"))?;
    let body = bodyshape_estimate::models::load_body_model(body_model)?;
    let model = bodyshape_estimate::models::load_scape(args.model.as_deref(), body)?;
    let (shard, shards) = match &args.shard {
        Some(s) => parse_shard(s)?,
        None => (0, 1),
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    remove_stale_temporaries(&args.out);
    let indices: Vec<u64> = (0..args.n).filter(|i| i % shards == shard).collect();
    let bar = indicatif::ProgressBar::new(indices.len() as u64);
    let genders: Vec<f64> = indices
        .par_iter()
        .map(|&i| -> Result<f64> {
            let s = bodyshape_register::synthetic::synthetic_scan(&model, args.seed, i, args.rest_pose, shape);
            let final_dir = sample_dir(&args.out, i);
            let tmp = args.out.join(format!(".{i:06}.{}.tmp", std::process::id()));
            let _ = std::fs::remove_dir_all(&tmp);
            let _pending = bodyshape_geometry::atomic::pending_remove(&tmp);
            std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
            let written = crate::register_cmd::write_synthetic_scan(&tmp, &s).and_then(|_| {
                let truth = serde_json::json!({ "index": i, "seed": args.seed, "gender": s.gender,
                    "phenotype": s.phenotype.map(|p| p.to_string()), "mesh": "mesh.obj", "points": s.cloud.points.len(), "markers": s.markers.len() });
                write_atomic(&tmp.join("truth.json"), serde_json::to_string_pretty(&truth)?.as_bytes())?;
                let _ = std::fs::remove_dir_all(&final_dir);
                std::fs::rename(&tmp, &final_dir).with_context(|| format!("moving {} into place", final_dir.display()))
            });
            if written.is_err() {
                let _ = std::fs::remove_dir_all(&tmp);
            }
            written?;
            bar.inc(1);
            Ok(s.gender)
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let shapes: Vec<serde_json::Value> = indices
        .iter()
        .zip(&genders)
        .map(|(i, g)| {
            serde_json::json!({ "scan": format!("{i:06}/scan.ply"), "markers": format!("{i:06}/markers.json"),
                "truth": format!("{i:06}/mesh.obj"), "gender": g })
        })
        .collect();
    let doc = serde_json::json!({ "pose": [], "shape": shapes });
    write_atomic(&args.out.join("examples.json"), serde_json::to_string_pretty(&doc)?.as_bytes())?;
    // The same bodies as exact meshes, to learn the reference model from.
    let exact: Vec<serde_json::Value> = indices
        .iter()
        .zip(&genders)
        .map(|(i, g)| serde_json::json!({ "mesh": format!("{i:06}/mesh.obj"), "gender": g }))
        .collect();
    let doc = serde_json::json!({ "pose": [], "shape": exact });
    write_atomic(&args.out.join("examples_exact.json"), serde_json::to_string_pretty(&doc)?.as_bytes())?;
    eprintln!(
        "wrote {} scans to {} (examples.json lists the scans, examples_exact.json their true meshes)",
        indices.len(),
        args.out.display()
    );
    Ok(())
}

/// The most samples one run may ask for.
pub const MAX_SAMPLES: u64 = 100_000_000;
