//! `bodyshape synth`: rendered datasets on disk, one folder per sample.

use crate::files::write_mesh;
use anyhow::{Context, Result, bail};
use bodyshape_geometry::atomic::write_atomic;
use bodyshape_measure::{DEFAULT_DENSITY_KG_PER_L, measure_body};
use bodyshape_scape::ScapeModel;
use bodyshape_synth::Rig;
use bodyshape_synth::render::{Background, Images, Layer, render};
use bodyshape_synth::sample::{self, SampleParams, SamplerConfig, ShapeSource};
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
    /// Measurement poses: how far the upper arms are raised from the body (°; 0:
    /// hanging down, 90: horizontal), one angle or a range LO,HI drawn per sample.
    /// The default 30,60 is what the regressor was trained on; other angles test how
    /// far it generalises (the rest of each sample stays the same).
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
    /// Measurement poses: turn each wrist by up to this much (°, at most 45) about
    /// each of its axes, uniform per sample. The default 0 holds the hands in line
    /// with the forearms, as the regressor was trained (the rest of each sample stays
    /// the same).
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
        write_sample(&args, &model, &params, &body, &layers, background)?;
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
            let s = crate::register_cmd::synthetic_scan(&model, args.seed, i, args.rest_pose, shape);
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

/// Removes sample folders a killed run left half written (`.NNNNNN.<pid>.tmp`).
fn remove_stale_temporaries(out: &Path) {
    let Ok(entries) = std::fs::read_dir(out) else { return };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.ends_with(".tmp") && e.path().is_dir() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

fn sample_dir(out: &Path, index: u64) -> PathBuf {
    out.join(format!("{index:06}"))
}

fn write_png(path: &Path, data: &[u8], w: u32, h: u32, color: image::ExtendedColorType) -> Result<()> {
    image::save_buffer_with_format(path, data, w, h, color, image::ImageFormat::Png)
        .with_context(|| format!("writing {}", path.display()))
}

pub fn write_images(dir: &Path, view: &str, img: &Images) -> Result<()> {
    let (w, h) = (img.width, img.height);
    write_png(&dir.join(format!("mask_{view}.png")), &img.mask, w, h, image::ExtendedColorType::L8)?;
    if let Some(d) = &img.depth {
        // 16-bit millimetres, 0 outside the body.
        let mm: Vec<u8> = d
            .iter()
            .flat_map(|&z| {
                (if z.is_finite() { (z * 1000.0).round().clamp(0.0, 65535.0) as u16 } else { 0 }).to_be_bytes()
            })
            .collect();
        write_png(&dir.join(format!("depth_{view}.png")), &mm, w, h, image::ExtendedColorType::L16)?;
    }
    if let Some(n) = &img.normals {
        let rgb: Vec<u8> =
            n.iter().flat_map(|v| v.map(|c| ((c + 1.0) * 127.5).round().clamp(0.0, 255.0) as u8)).collect();
        write_png(&dir.join(format!("normals_{view}.png")), &rgb, w, h, image::ExtendedColorType::Rgb8)?;
    }
    if let Some(s) = &img.shading {
        write_png(&dir.join(format!("shading_{view}.png")), s, w, h, image::ExtendedColorType::L8)?;
    }
    if let Some(p) = &img.photo {
        write_png(&dir.join(format!("photo_{view}.png")), &p.concat(), w, h, image::ExtendedColorType::Rgb8)?;
    }
    if let Some(e) = &img.edges {
        write_png(&dir.join(format!("edges_{view}.png")), e, w, h, image::ExtendedColorType::L8)?;
    }
    Ok(())
}

/// Renders and writes one sample into a temporary folder, then renames it into place.
fn write_sample(
    args: &SynthArgs,
    model: &ScapeModel,
    params: &SampleParams,
    body: &bodyshape_body::Body,
    layers: &[Layer],
    background: &str,
) -> Result<()> {
    let final_dir = sample_dir(&args.out, params.index);
    let tmp = args.out.join(format!(".{:06}.{}.tmp", params.index, std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let _pending = bodyshape_geometry::atomic::pending_remove(&tmp);
    std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let result = (|| -> Result<()> {
        let bg = match background {
            "flat" => Background::Flat([128, 128, 128]),
            "gradient" => Background::Gradient([200, 210, 220], [90, 80, 70]),
            _ => Background::Texture(args.seed.wrapping_mul(31).wrapping_add(params.index)),
        };
        for (name, cam) in &params.rig.views {
            let lighting = sample::lighting(
                &SamplerConfig { random_lighting: args.random_lighting, ..SamplerConfig::default() },
                args.seed,
                params.index,
            );
            let img = render(&body.mesh, cam, layers, &lighting, bg);
            write_images(&tmp, name, &img)?;
            if layers.contains(&Layer::Photo) {
                // The background plate: the same camera with nobody in front of it.
                let plate = bodyshape_synth::render::background_image(bg, cam.width as usize, cam.height as usize);
                write_png(
                    &tmp.join(format!("plate_{name}.png")),
                    &plate.concat(),
                    cam.width,
                    cam.height,
                    image::ExtendedColorType::Rgb8,
                )?;
            }
        }
        let standard = sample::standard_body(model, params);
        let measurements = measure_body(&standard.mesh, &model.body, DEFAULT_DENSITY_KG_PER_L)?;
        if args.mesh {
            write_mesh(&tmp.join("mesh.obj"), &body.mesh)?;
        }
        let pose: serde_json::Map<String, serde_json::Value> = model
            .body
            .skeleton
            .names
            .iter()
            .zip(&params.pose.axis_angle)
            .map(|(n, a)| (n.clone(), serde_json::json!([a.x, a.y, a.z])))
            .collect();
        let t = params.pose.root_translation;
        let truth = serde_json::json!({
            "index": params.index,
            "seed": args.seed,
            "shape": params.beta,
            "phenotype": params.phenotype.map(|p| p.to_string()),
            "pose": { "axis_angle": pose, "root_translation": [t.x, t.y, t.z] },
            "cameras": params.rig.to_json(),
            "measurements": measurements,
            "mesh": args.mesh.then_some("mesh.obj"),
        });
        write_atomic(&tmp.join("truth.json"), serde_json::to_string_pretty(&truth)?.as_bytes())?;
        // The sample's cameras on their own, as `estimate --cameras` and `reshape` read them.
        write_atomic(&tmp.join("cameras.json"), serde_json::to_string_pretty(&params.rig.to_json())?.as_bytes())?;
        let _ = std::fs::remove_dir_all(&final_dir);
        std::fs::rename(&tmp, &final_dir).with_context(|| format!("moving {} into place", final_dir.display()))?;
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    result
}

/// `manifest.jsonl`: one line per complete sample folder below `n`, by index.
fn write_manifest(out: &Path, n: u64) -> Result<()> {
    let mut lines = String::new();
    for i in 0..n {
        let dir = sample_dir(out, i);
        if dir.join("truth.json").exists() {
            lines.push_str(&serde_json::json!({ "index": i, "dir": format!("{i:06}") }).to_string());
            lines.push('\n');
        }
    }
    write_atomic(&out.join("manifest.jsonl"), lines.as_bytes())
        .with_context(|| format!("writing {}/manifest.jsonl", out.display()))
}

/// A grid of the first (up to 4) samples: one row each, one tile per view and layer
/// (mask, edges, shading, photo, whichever were rendered), at ¼ size.
fn contact_sheet(out: &Path, indices: &[u64], rig: &Rig, layers: &[Layer], path: &Path) -> Result<()> {
    let shown: Vec<Layer> =
        [Layer::Mask, Layer::Edges, Layer::Shading, Layer::Photo].into_iter().filter(|l| layers.contains(l)).collect();
    let rows: Vec<u64> = indices.iter().copied().take(4).collect();
    let (tw, th) =
        rig.views.iter().map(|(_, c)| (c.width / 4, c.height / 4)).fold((1, 1), |a, b| (a.0.max(b.0), a.1.max(b.1)));
    let cols = (shown.len() * rig.views.len()) as u32;
    let mut sheet = image::RgbImage::from_pixel(cols * tw, rows.len() as u32 * th, image::Rgb([255, 255, 255]));
    for (r, &i) in rows.iter().enumerate() {
        let mut c = 0u32;
        for (view, _) in &rig.views {
            for layer in &shown {
                let file = sample_dir(out, i).join(format!("{}_{view}.png", layer.name()));
                let tile = image::open(&file).with_context(|| format!("reading {}", file.display()))?.to_rgb8();
                let small = image::imageops::thumbnail(&tile, tw, th);
                image::imageops::overlay(&mut sheet, &small, (c * tw) as i64, (r as u32 * th) as i64);
                c += 1;
            }
        }
    }
    let mut bytes = Vec::new();
    sheet
        .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .context("encoding the contact sheet")?;
    write_atomic(path, &bytes).with_context(|| format!("writing {}", path.display()))
}
