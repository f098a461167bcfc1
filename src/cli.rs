//! Subcommands and their arguments.

use crate::files::{mesh_format_checked, read_mesh, write_mesh};
use anyhow::{Context, Result};
use bodyshape_body::{BodyModel, Phenotype, Pose, Skinning};
use bodyshape_geometry::atomic::write_atomic;
use bodyshape_measure::{DEFAULT_DENSITY_KG_PER_L, Measurements, measure_body};
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};

#[derive(Parser, Debug)]
#[command(name = "bodyshape", version, about = "3D body shape from photos, on a SCAPE model of MakeHuman's CC0 body")]
struct Cli {
    /// Body model file (default: the one built into this binary from assets/).
    #[arg(long, global = true, env = "BODYSHAPE_BODY_MODEL")]
    body_model: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Build or inspect the committed default assets.
    Assets {
        #[command(subcommand)]
        command: AssetsCommand,
    },
    /// Make a body from a MakeHuman phenotype and a named pose, written as OBJ (or PLY).
    Body {
        /// Phenotype terms NAME=VALUE, comma separated (gender, age, muscle, weight,
        /// height, proportions, cupsize, firmness, african, asian, caucasian; all in [0, 1]).
        #[arg(long, default_value = "")]
        phenotype: String,
        /// Named pose: rest, a-pose, t-pose, walk, sit, wave, arms-forward.
        #[arg(long, default_value = "a-pose")]
        pose: String,
        /// Skinning: rigid, lbs or dqs.
        #[arg(long, default_value = "dqs")]
        skinning: String,
        /// Output mesh (.obj or .ply).
        #[arg(long)]
        out: PathBuf,
        /// Also write the posed joints and landmark points as JSON (m, world frame).
        #[arg(long)]
        joints_out: Option<PathBuf>,
    },
    /// Measure a closed body mesh (OBJ): height, volume, mass, girths, lengths.
    Measure {
        /// The mesh (meters, world frame, standing in the measurement pose).
        mesh: PathBuf,
        /// Density (kg per litre) for mass = volume × density.
        #[arg(long, default_value_t = DEFAULT_DENSITY_KG_PER_L)]
        density: f64,
        /// Print JSON (key names of CONVENTIONS.md).
        #[arg(long)]
        json: bool,
    },
    /// Time the core operations; prints medians (JSON with --json).
    Bench {
        #[arg(long)]
        json: bool,
        /// SCAPE model file (default: the embedded one).
        #[arg(long)]
        model: Option<PathBuf>,
        /// Regressor file (default: the embedded one).
        #[arg(long)]
        regressor: Option<PathBuf>,
        /// Repetitions per operation.
        #[arg(long, default_value_t = 50)]
        n: usize,
    },
    /// Learn, evaluate and sample the SCAPE body model.
    Model {
        #[command(subcommand)]
        command: crate::model_cmd::ModelCommand,
    },
    /// Learn regressors (ridge, kernel, mixture of experts) from rendered masks to SCAPE shape and pose.
    Train(crate::learn_cmd::TrainArgs),
    /// Estimate a body, its measurements and mass from a front (and side) mask.
    Estimate(crate::estimate_cmd::EstimateArgs),
    /// Serve estimates, weight change and reshaping over HTTP, with a web page.
    Serve(crate::serve_cmd::ServeArgs),
    /// Mass, volume and girth change between two `estimate` folders.
    WeightChange(crate::weight_change_cmd::WeightChangeArgs),
    /// Synthetic weight-change pairs: the error of the estimated mass change.
    WeightChangeEval(crate::weight_change_cmd::WeightChangeEvalArgs),
    /// Reshape a person in a photo: heavier, thinner, taller, following a 3D body.
    Reshape(crate::reshape_cmd::ReshapeArgs),
    /// Synthetic photos reshaped by +10 kg, −10 kg, +5 cm against direct renders.
    ReshapeEval(crate::reshape_cmd::ReshapeEvalArgs),
    /// Evaluate a regressor on held-out renders against the baselines.
    Eval(crate::learn_cmd::EvalArgs),
    /// Register a raw scan (PLY/OBJ points with holes) to the template, guided by markers.
    Register(crate::register_cmd::RegisterArgs),
    /// Register synthetic scans with known truth and report the error and time.
    RegisterEval(crate::register_cmd::RegisterEvalArgs),
    /// Render a dataset of random SCAPE bodies seen by calibrated cameras (or, with
    /// `--render scan`, raw depth-camera scans with markers).
    Synth(crate::synth_cmd::SynthArgs),
    /// Sample a seeded person, photograph it with the default rig into ./demo-out/
    /// and print its measurements.
    Demo {
        #[arg(long, default_value_t = 7)]
        seed: u64,
        #[arg(long, default_value = "demo-out")]
        out: PathBuf,
    },
}

#[derive(Subcommand, Debug)]
enum AssetsCommand {
    /// Regenerate assets/ from the anny 0.6.2 wheel (`pip download --no-deps anny==0.6.2`).
    Build {
        /// The wheel file, or a folder it was unpacked into.
        #[arg(long)]
        wheel: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "assets")]
        out: PathBuf,
    },
}

pub fn run() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Assets { command: AssetsCommand::Build { wheel, out } } => assets_build(&wheel, &out),
        Command::Body { phenotype, pose, skinning, out, joints_out } => {
            let model = bodyshape_estimate::models::load_body_model(cli.body_model.as_deref())?;
            cmd_body(&model, &phenotype, &pose, &skinning, &out, joints_out.as_deref())
        }
        Command::Measure { mesh, density, json } => {
            let model = bodyshape_estimate::models::load_body_model(cli.body_model.as_deref())?;
            cmd_measure(&model, &mesh, density, json)
        }
        Command::Bench { json, model, regressor, n } => {
            let out =
                bodyshape_bench::run(cli.body_model.as_deref(), model.as_deref(), regressor.as_deref(), n.max(3))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&out)?);
            } else {
                print!("{}", bodyshape_bench::text_report(&out));
            }
            Ok(())
        }
        Command::Train(args) => crate::learn_cmd::train(args, cli.body_model.as_deref()),
        Command::Eval(args) => crate::learn_cmd::eval(args, cli.body_model.as_deref()),
        Command::Estimate(args) => crate::estimate_cmd::run(args, cli.body_model.as_deref()),
        Command::Serve(args) => crate::serve_cmd::run(args, cli.body_model.as_deref()),
        Command::WeightChange(args) => crate::weight_change_cmd::run(args),
        Command::WeightChangeEval(args) => crate::weight_change_cmd::run_eval(args, cli.body_model.as_deref()),
        Command::Reshape(args) => crate::reshape_cmd::run(args, cli.body_model.as_deref()),
        Command::ReshapeEval(args) => crate::reshape_cmd::run_eval(args, cli.body_model.as_deref()),
        Command::Register(args) => crate::register_cmd::run(args, cli.body_model.as_deref()),
        Command::RegisterEval(args) => crate::register_cmd::run_eval(args, cli.body_model.as_deref()),
        Command::Synth(args) => crate::synth_cmd::run(args, cli.body_model.as_deref()),
        Command::Model { command } => crate::model_cmd::run(command, cli.body_model.as_deref()),
        Command::Demo { seed, out } => {
            let model = bodyshape_estimate::models::load_body_model(cli.body_model.as_deref())?;
            cmd_demo(model, seed, &out)
        }
    }
}

fn assets_build(wheel: &Path, out: &Path) -> Result<()> {
    let options = bodyshape_body::import::ImportOptions::default();
    let started = std::time::Instant::now();
    let model = bodyshape_body::import::import_wheel(wheel, &options, &mut |step| {
        eprintln!("[{:6.1}s] {step}", started.elapsed().as_secs_f64());
    })
    .with_context(|| format!("importing {}", wheel.display()))?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let bytes = model.to_bytes();
    let path = out.join(bodyshape_body::DEFAULT_MODEL_FILE);
    write_atomic(&path, &bytes).with_context(|| format!("writing {}", path.display()))?;
    let meta = model.asset_metadata();
    let meta_path = out.join("makehuman-body.json");
    write_atomic(&meta_path, serde_json::to_string_pretty(&meta)?.as_bytes())?;
    eprintln!(
        "[{:6.1}s] wrote {} ({:.1} MB): {} vertices, {} triangles, {} joints, {} macro targets, {} landmarks",
        started.elapsed().as_secs_f64(),
        path.display(),
        bytes.len() as f64 / 1e6,
        model.vertex_count(),
        model.template.triangles.len(),
        model.skeleton.len(),
        model.targets.len(),
        model.landmarks.len()
    );
    Ok(())
}

fn make_body(model: &BodyModel, phenotype: &str, pose: &str, skinning: &str) -> Result<bodyshape_body::Body> {
    let phenotype = Phenotype::parse(phenotype).context("--phenotype")?;
    let method: Skinning = skinning.parse().map_err(anyhow::Error::msg).context("--skinning")?;
    let rest = model.rest_vertices(&phenotype);
    let joints = model.joints(&rest);
    let pose = Pose::named(pose, &model.skeleton, &joints).map_err(anyhow::Error::msg).context("--pose")?;
    let (posed, posed_joints) = model.pose_vertices(&rest, &pose, method);
    Ok(model.placed(posed, posed_joints))
}

fn cmd_body(
    model: &BodyModel,
    phenotype: &str,
    pose: &str,
    skinning: &str,
    out: &Path,
    joints_out: Option<&Path>,
) -> Result<()> {
    let body = make_body(model, phenotype, pose, skinning)?;
    mesh_format_checked(out)?;
    if let Some(path) = joints_out {
        let doc = model.joints_document(&body);
        write_atomic(path, serde_json::to_string_pretty(&doc)?.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    write_mesh(out, &body.mesh)?;
    eprintln!(
        "wrote {} ({} vertices, {} triangles)",
        out.display(),
        body.mesh.vertices.len(),
        body.mesh.triangles.len()
    );
    Ok(())
}

fn cmd_measure(model: &BodyModel, path: &Path, density: f64, json: bool) -> Result<()> {
    let mesh = read_mesh(path)?;
    bodyshape_measure::check_standing_body(&mesh).with_context(|| format!("{}", path.display()))?;
    let m = measure_body(&mesh, model, density).with_context(|| format!("{}", path.display()))?;
    print_measurements(&m, json)
}

fn print_measurements(m: &Measurements, json: bool) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(m)?);
    } else {
        print!("{}", m.text_table());
    }
    Ok(())
}

fn cmd_demo(model: BodyModel, seed: u64, out: &Path) -> Result<()> {
    let started = std::time::Instant::now();
    let scape = bodyshape_estimate::models::load_scape(None, model)?;
    let person = bodyshape_estimate::demo::photographed(&scape, seed)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    for ((name, img), input) in person.images.iter().zip(&person.inputs) {
        bodyshape_synth::folders::write_images(out, name, img)?;
        // The background plate: the same camera with nobody in front of it.
        if let Some(plate) = &input.plate {
            write_atomic(&out.join(&plate.name), &plate.bytes)?;
        }
    }
    write_mesh(&out.join("mesh.obj"), &person.posed)?;
    write_mesh(&out.join("mesh_standard.obj"), &person.standard)?;
    let rig = &person.params.rig;
    write_atomic(&out.join("cameras.json"), serde_json::to_string_pretty(&rig.to_json())?.as_bytes())?;
    let m = person.truth;
    println!("A person sampled from the SCAPE shape prior (seed {seed}), photographed by the default rig:");
    println!(
        "  {}/photo_*.png, plate_*.png (the background alone), cameras.json; mask_*.png, mesh.obj, mesh_standard.obj (the truth)",
        out.display()
    );
    // Estimate from the two photos and their background plates, as a user would.
    let estimate_dir = out.join("estimate");
    crate::estimate_cmd::run(
        crate::estimate_cmd::EstimateArgs {
            front: Some(out.join("photo_front.png")),
            side: Some(out.join("photo_side.png")),
            views: Vec::new(),
            view_bgs: Vec::new(),
            front_bg: Some(out.join("plate_front.png")),
            focal_px: None,
            side_bg: Some(out.join("plate_side.png")),
            person: None,
            cameras: Some(out.join("cameras.json")),
            height_m: None,
            density: DEFAULT_DENSITY_KG_PER_L,
            out: estimate_dir.clone(),
            overwrite: true,
            no_refine: false,
            photo_terms: false,
            allow_poor_fit: false,
            mask_offset: bodyshape_estimate::MaskOffset::Auto,
            camera_tilt: bodyshape_estimate::CameraTilt::Auto,
            max_body_px: bodyshape_estimate::fitting::MAX_BODY_SPAN_PX,
            models: Default::default(),
        },
        None,
    )?;
    let result: serde_json::Value = serde_json::from_slice(&std::fs::read(estimate_dir.join("result.json"))?)?;
    let truth = serde_json::to_value(&m)?;
    print!("\n{}", bodyshape_estimate::demo::comparison_table(&truth, &result));
    println!(
        "({:.1} s in all; the estimate, its overlays and the report are in {}; open {})",
        started.elapsed().as_secs_f64(),
        estimate_dir.display(),
        estimate_dir.join("report.html").display()
    );
    Ok(())
}
