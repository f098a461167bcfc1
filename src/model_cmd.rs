//! `bodyshape model build | eval | sample`: the SCAPE model's command line.

use crate::files::{read_mesh, write_mesh};
use anyhow::{Context, Result, bail};
use bodyshape_body::BodyModel;
use bodyshape_estimate::models::{load_body_model as load_model, load_scape};
use bodyshape_geometry::atomic::write_atomic;
use bodyshape_scape::train::{self, Example, LearnOptions};
use clap::Subcommand;
use std::path::{Path, PathBuf};

#[derive(Subcommand, Debug)]
pub enum ModelCommand {
    /// Learn a SCAPE model from synthetic MakeHuman examples (or scans).
    Build {
        /// Learn from a folder listed in its examples.json: {"pose": ["a.obj", …],
        /// "shape": [{"mesh": "b.obj", "gender": 0.0}, …]} — meshes in the template's
        /// topology — or shape entries {"scan": "s.ply", "markers": "m.json", "gender": g}
        /// of raw scans, registered first (`bodyshape register`). An empty "pose" list
        /// takes the built-in synthetic pose set.
        #[arg(long)]
        from_scans: Option<PathBuf>,
        /// The list file inside --from-scans.
        #[arg(long, default_value = "examples.json")]
        examples: String,
        /// Output model file.
        #[arg(long, default_value = "assets/scape.bsm.gz")]
        out: PathBuf,
        /// Pose examples (the template person in random poses); at least 70.
        #[arg(long, default_value_t = 200)]
        pose_examples: usize,
        /// Shape examples (adults in the rest pose); at least 500.
        #[arg(long, default_value_t = 500)]
        shape_examples: usize,
        /// Shape variance to keep (fraction); the issue asks for at least 0.995.
        #[arg(long, default_value_t = 0.997)]
        variance: f64,
        /// Also write the training examples as OBJ + examples.json into this folder.
        #[arg(long)]
        dump: Option<PathBuf>,
    },
    /// Evaluate on held-out poses and bodies (seeds never used in training).
    Eval {
        /// SCAPE model file (default: the embedded one).
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long, default_value_t = 30)]
        poses: usize,
        #[arg(long, default_value_t = 100)]
        bodies: usize,
        #[arg(long)]
        json: bool,
    },
    /// A body with a given height, mass and gender through the semantic map.
    Sample {
        #[arg(long)]
        height: f64,
        #[arg(long)]
        mass: f64,
        /// male, female, or a number in [0, 1] (0 female, 1 male).
        #[arg(long)]
        gender: String,
        /// Named pose of the output (measurements refer to the A-pose).
        #[arg(long, default_value = "a-pose")]
        pose: String,
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn run(command: ModelCommand, body_model: Option<&Path>) -> Result<()> {
    let body = load_model(body_model)?;
    match command {
        ModelCommand::Build { from_scans, examples, out, pose_examples, shape_examples, variance, dump } => {
            if !(0.5..1.0).contains(&variance) {
                bail!("--variance must be in [0.5, 1), got {variance}");
            }
            let scans = from_scans.as_deref().map(|d| (d, examples.as_str()));
            build(body, scans, &out, pose_examples, shape_examples, variance, dump.as_deref())
        }
        ModelCommand::Eval { model, poses, bodies, json } => {
            if poses == 0 || bodies == 0 {
                bail!("--poses and --bodies must be positive");
            }
            let model = load_scape(model.as_deref(), body.clone())?;
            eprintln!("making {poses} held-out poses and {bodies} held-out bodies");
            let pose_set = train::pose_examples(&body, poses, train::POSE_TEST_SEED);
            let bodies: Vec<Example> =
                train::shape_examples(&body, bodies, train::SHAPE_TEST_SEED).into_iter().map(|s| s.1).collect();
            let named = train::named_pose_examples(&body);
            let report = bodyshape_scape::eval::evaluate(&model, &pose_set, &named, &bodies)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!(
                    "shape (held-out bodies, K = {}): mean {:.2} mm, p99 {:.2} mm",
                    report.components, report.shape_mean_mm, report.shape_p99_mm
                );
                println!("pose (held-out poses): mean {:.2} mm, p99 {:.2} mm", report.pose_mean_mm, report.pose_p99_mm);
                println!(
                    "named poses (rest, a-pose, t-pose, walk, sit, wave, arms-forward): mean {:.2} mm, p99 {:.2} mm",
                    report.named_pose_mean_mm, report.named_pose_p99_mm
                );
                println!(
                    "pose, rigid parts only (Q = I): mean {:.2} mm, p99 {:.2} mm",
                    report.pose_rigid_mean_mm, report.pose_rigid_p99_mm
                );
                println!("template at β = 0, θ = rest: max {:.2e} mm", report.template_max_mm);
                println!("variance kept: {:.4}", report.variance_kept);
                let curve = &model.shape.variance_curve;
                let points: Vec<String> = [1usize, 2, 5, 10, 20, curve.len()]
                    .iter()
                    .filter(|&&k| k >= 1 && k <= curve.len())
                    .map(|&k| format!("K={k}: {:.4}", curve[k - 1]))
                    .collect();
                println!("variance explained: {}", points.join(", "));
            }
            Ok(())
        }
        ModelCommand::Sample { height, mass, gender, pose, model, out } => {
            let g = match gender.to_ascii_lowercase().as_str() {
                "male" | "m" => 1.0,
                "female" | "f" => 0.0,
                other => other
                    .parse::<f64>()
                    .ok()
                    .filter(|g| (0.0..=1.0).contains(g))
                    .with_context(|| format!("--gender: '{gender}' is not male, female or a number in [0, 1]"))?,
            };
            let model = load_scape(model.as_deref(), body)?;
            crate::files::mesh_format_checked(&out)?;
            let (b, achieved) = bodyshape_estimate::semantic::sample(&model, height, mass, g, &pose)?;
            write_mesh(&out, &b.mesh)?;
            eprintln!(
                "wrote {}: height {:.3} m, mass {:.2} kg (density {} kg/L)",
                out.display(),
                achieved.0,
                achieved.1,
                train::DENSITY_KG_PER_L
            );
            Ok(())
        }
    }
}

fn build(
    body: BodyModel,
    from_scans: Option<(&Path, &str)>,
    out: &Path,
    n_pose: usize,
    n_shape: usize,
    variance: f64,
    dump: Option<&Path>,
) -> Result<()> {
    let started = std::time::Instant::now();
    let mut log = |s: &str| eprintln!("[{:6.1}s] {s}", started.elapsed().as_secs_f64());
    let (pose_set, shape_set, genders) = match from_scans {
        Some((dir, list)) => {
            let (mut poses, shapes, genders) = read_scans(dir, list, &body)?;
            if poses.is_empty() {
                if n_pose < 70 {
                    bail!("need at least 70 pose examples (got {n_pose})");
                }
                log(&format!(
                    "no pose scans listed: {n_pose} synthetic pose examples (seed {})",
                    train::POSE_TRAIN_SEED
                ));
                poses = train::pose_examples(&body, n_pose, train::POSE_TRAIN_SEED);
            }
            (poses, shapes, genders)
        }
        None => {
            if n_pose < 70 || n_shape < 100 {
                bail!("need at least 70 pose and 100 shape examples (got {n_pose} and {n_shape})");
            }
            log(&format!(
                "making {n_pose} pose examples and {n_shape} shape examples (seeds {} and {})",
                train::POSE_TRAIN_SEED,
                train::SHAPE_TRAIN_SEED
            ));
            let poses = train::pose_examples(&body, n_pose, train::POSE_TRAIN_SEED);
            let shapes = train::shape_examples(&body, n_shape, train::SHAPE_TRAIN_SEED);
            let genders = shapes.iter().map(|s| s.0.gender).collect();
            (poses, shapes.into_iter().map(|s| s.1).collect(), genders)
        }
    };
    if let Some(dir) = dump {
        dump_examples(dir, &body, &pose_set, &shape_set, &genders)?;
        log(&format!("wrote the examples to {}", dir.display()));
    }
    let options = LearnOptions { variance_kept: variance, ..LearnOptions::default() };
    let model = train::learn(body, &pose_set, &shape_set, &genders, &options, &mut log)?;
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    }
    let bytes = model.to_bytes();
    write_atomic(out, &bytes).with_context(|| format!("writing {}", out.display()))?;
    let meta = serde_json::json!({
        "file": out.file_name().map(|n| n.to_string_lossy().into_owned()),
        "format_version": bodyshape_scape::model::VERSION,
        "training": serde_json::from_str::<serde_json::Value>(&model.info).unwrap_or_default(),
        "licence": "CC0-1.0 (derived from MakeHuman's CC0 assets; see ATTRIBUTION.md)",
    });
    let meta_path = out.with_extension("").with_extension("json");
    write_atomic(&meta_path, serde_json::to_string_pretty(&meta)?.as_bytes())
        .with_context(|| format!("writing {}", meta_path.display()))?;
    log(&format!(
        "wrote {} ({:.1} MB, {} shape components)",
        out.display(),
        bytes.len() as f64 / 1e6,
        model.components()
    ));
    Ok(())
}

/// Reads `DIR/<list>` and its meshes; raw scans listed there are registered (in
/// parallel, with a progress bar).
fn read_scans(dir: &Path, list_name: &str, body: &BodyModel) -> Result<(Vec<Example>, Vec<Example>, Vec<f64>)> {
    let list = dir.join(list_name);
    let text = crate::files::read_json_text(&list)?;
    let json: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not valid JSON", list.display()))?;
    let load = |name: &str| -> Result<Example> {
        let path = dir.join(name);
        let mesh = read_mesh(&path)?;
        if mesh.vertices.len() != body.vertex_count() || mesh.triangles != body.template.triangles {
            bail!(
                "{}: not in the template's topology ({} vertices; expected {})",
                path.display(),
                mesh.vertices.len(),
                body.vertex_count()
            );
        }
        Ok(Example { vertices: mesh.vertices_f64(), pose: None })
    };
    let mut poses = Vec::new();
    for p in json["pose"].as_array().with_context(|| format!("{}: needs a \"pose\" list", list.display()))? {
        poses.push(load(p.as_str().with_context(|| format!("{}: pose entries are file names", list.display()))?)?);
    }
    let entries = json["shape"].as_array().with_context(|| format!("{}: needs a \"shape\" list", list.display()))?;
    let mut genders = Vec::new();
    for s in entries {
        let g = s["gender"]
            .as_f64()
            .filter(|g| (0.0..=1.0).contains(g))
            .with_context(|| format!("{}: every shape entry needs \"gender\" in [0, 1]", list.display()))?;
        genders.push(g);
    }
    let scans = entries.iter().filter(|s| s.get("scan").is_some()).count();
    let bar = indicatif::ProgressBar::new(scans as u64);
    if scans > 0 {
        eprintln!("registering {scans} scans");
    }
    use rayon::prelude::*;
    let shapes: Vec<Example> = entries
        .par_iter()
        .map(|s| -> Result<Example> {
            if let Some(scan) = s.get("scan") {
                let scan_path = dir.join(scan.as_str().context("\"scan\" is a file name")?);
                let markers_path = dir.join(
                    s["markers"]
                        .as_str()
                        .with_context(|| format!("{}: scan entries need \"markers\"", list.display()))?,
                );
                let scan = crate::register_cmd::read_scan(&scan_path)?;
                let markers = crate::register_cmd::read_markers(&markers_path, body)?;
                let reg = crate::register_cmd::register_logged(body, &scan, &markers, &Default::default(), true)
                    .with_context(|| format!("registering {}", scan_path.display()))?;
                bar.inc(1);
                Ok(Example { vertices: reg.vertices, pose: None })
            } else {
                load(
                    s["mesh"]
                        .as_str()
                        .with_context(|| format!("{}: shape entries need \"mesh\" or \"scan\"", list.display()))?,
                )
            }
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    if shapes.len() < 2 {
        bail!("{}: needs at least two shape examples", list.display());
    }
    Ok((poses, shapes, genders))
}

fn dump_examples(dir: &Path, body: &BodyModel, poses: &[Example], shapes: &[Example], genders: &[f64]) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let write = |name: &str, v: &[nalgebra::Vector3<f64>]| -> Result<()> {
        let mut mesh = body.template.clone();
        mesh.set_vertices_f64(v);
        write_mesh(&dir.join(name), &mesh)
    };
    let mut pose_names = Vec::new();
    for (i, e) in poses.iter().enumerate() {
        let name = format!("pose_{i:04}.obj");
        write(&name, &e.vertices)?;
        pose_names.push(name);
    }
    let mut shape_entries = Vec::new();
    for (i, (e, g)) in shapes.iter().zip(genders).enumerate() {
        let name = format!("shape_{i:04}.obj");
        write(&name, &e.vertices)?;
        shape_entries.push(serde_json::json!({ "mesh": name, "gender": g }));
    }
    let doc = serde_json::json!({ "pose": pose_names, "shape": shape_entries });
    write_atomic(&dir.join("examples.json"), serde_json::to_string_pretty(&doc)?.as_bytes())?;
    Ok(())
}
