//! `bodyshape register` and `register-eval`: raw scans into the template's topology,
//! and the registration's accuracy on synthetic scans with known truth.

use anyhow::{Context, Result, bail};
use bodyshape_body::BodyModel;
use bodyshape_geometry::Mesh;
use bodyshape_geometry::atomic::write_atomic;
use bodyshape_register::markers::{self, Marker};
use bodyshape_register::synthetic::SyntheticScan;
use bodyshape_register::{Options, Registration, Scan};
use bodyshape_synth::sample::ShapeSource;
use bodyshape_synth::scan::point_cloud_ply;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

/// Options of `bodyshape register`.
#[derive(clap::Args, Debug)]
pub struct RegisterArgs {
    /// The raw scan: PLY or OBJ, a point cloud (with or without normals) or a mesh, meters.
    pub scan: PathBuf,
    /// Markers: {"markers": [{"landmark": NAME | "vertex": INDEX, "point": [x, y, z]}, …]}.
    #[arg(long)]
    pub markers: PathBuf,
    /// The registered template (.obj or .ply).
    #[arg(long)]
    pub out: PathBuf,
    /// The true mesh in the template's topology, to report the registration's error.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// The articulated start's rest shape: a fitted MakeHuman phenotype (phenotype) or
    /// the average template proportioned per part (template).
    #[arg(long, default_value = "phenotype")]
    pub start: String,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Options of `bodyshape register-eval`.
#[derive(clap::Args, Debug)]
pub struct RegisterEvalArgs {
    /// Synthetic scans (indices 0..N).
    #[arg(long, default_value_t = 20)]
    pub n: u64,
    #[arg(long, default_value_t = 9090)]
    pub seed: u64,
    /// Bodies in the template's rest pose instead of random measurement poses.
    #[arg(long)]
    pub rest_pose: bool,
    /// Bodies: MakeHuman phenotypes (phenotype) or SCAPE bodies from the default
    /// model's shape prior (pca), which lie off MakeHuman's macro family.
    #[arg(long, default_value = "phenotype")]
    pub shape: String,
    /// The articulated start's rest shape (see `register --start`).
    #[arg(long, default_value = "phenotype")]
    pub start: String,
    #[arg(long)]
    pub json: bool,
}

/// Registration options of `--start`: `phenotype` ([`Options::default`]) or
/// `template` ([`Options::template_start`]).
pub fn registration_options(start: &str) -> Result<Options> {
    match start {
        "phenotype" => Ok(Options::default()),
        "template" => Ok(Options::template_start()),
        other => bail!("--start: unknown start '{other}' (phenotype or template)"),
    }
}

/// The body source of synthetic scans named by `--shape`.
pub fn scan_shape_source(name: &str) -> Result<ShapeSource> {
    match name {
        "phenotype" => Ok(ShapeSource::Phenotype),
        "pca" => Ok(ShapeSource::Pca),
        other => bail!("--shape: unknown shape source '{other}' (phenotype or pca)"),
    }
}

/// Reads a scan file by its extension (.ply or .obj).
pub fn read_scan(path: &Path) -> Result<Scan> {
    let bytes = crate::files::read_bounded(path, crate::files::MAX_MESH_FILE_BYTES)?;
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let cloud = match ext.as_deref() {
        Some("ply") => bodyshape_geometry::ply::parse_bytes(&bytes).map_err(anyhow::Error::from),
        Some("obj") => bodyshape_geometry::obj::parse_cloud(&bytes).map_err(anyhow::Error::from),
        _ => bail!("{}: scans are read from .ply or .obj files", path.display()),
    }
    .with_context(|| format!("{} is not a readable scan", path.display()))?;
    Scan::new(&cloud).with_context(|| format!("{}", path.display()))
}

/// Reads a marker file against the body model's landmarks.
pub fn read_markers(path: &Path, body: &BodyModel) -> Result<Vec<Marker>> {
    let text = crate::files::read_json_text(path)?;
    markers::parse(&text, body).with_context(|| format!("markers {}", path.display()))
}

/// The mesh registration starts from: the average adult in the rest pose.
pub fn template(body: &BodyModel) -> Mesh {
    bodyshape_scape::model::scape_template(body)
}

/// Registers with `options`, logging each stage with the elapsed time.
pub fn register_logged(
    body: &BodyModel,
    scan: &Scan,
    markers: &[Marker],
    options: &Options,
    quiet: bool,
) -> Result<Registration> {
    let started = std::time::Instant::now();
    let mut log = |s: &str| {
        if !quiet {
            eprintln!("[{:6.1}s] {s}", started.elapsed().as_secs_f64());
        }
    };
    bodyshape_register::register(body, &template(body), scan, markers, options, &mut log).context("registration failed")
}

pub fn run(args: RegisterArgs, body_model: Option<&Path>) -> Result<()> {
    let options = registration_options(&args.start)?;
    let body = bodyshape_estimate::models::load_body_model(body_model)?;
    crate::files::mesh_format_checked(&args.out)?;
    let truth = match &args.truth {
        Some(p) => {
            let m = crate::files::read_mesh(p)?;
            if m.vertices.len() != body.vertex_count() {
                bail!(
                    "--truth {}: {} vertices; the template has {}",
                    p.display(),
                    m.vertices.len(),
                    body.vertex_count()
                );
            }
            Some(m)
        }
        None => None,
    };
    let scan = read_scan(&args.scan)?;
    let markers = read_markers(&args.markers, &body)?;
    eprintln!(
        "{}: {} points ({} on hole boundaries, normals {}), {} markers",
        args.scan.display(),
        scan.points.len(),
        scan.boundary_count(),
        if scan.oriented { "from the file" } else { "estimated" },
        markers.len()
    );
    let started = std::time::Instant::now();
    let reg = register_logged(&body, &scan, &markers, &options, args.json)?;
    let seconds = started.elapsed().as_secs_f64();
    let mut mesh = body.template.clone();
    mesh.set_vertices_f64(&reg.vertices);
    crate::files::write_mesh(&args.out, &mesh)?;
    let mut summary = serde_json::json!({
        "out": args.out,
        "points": scan.points.len(),
        "markers": markers.len(),
        "marker_rms_mm": reg.marker_rms_m * 1e3,
        "data_rms_mm": reg.data_rms_m * 1e3,
        "filled_vertices": reg.filled.iter().filter(|f| **f).count(),
        "rounds": reg.rounds,
        "seconds": seconds,
    });
    if let Some(t) = &truth {
        let acc = bodyshape_register::evaluate(&reg, &t.vertices_f64(), &body.template.triangles);
        summary["accuracy"] = serde_json::to_value(&acc)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        eprintln!(
            "wrote {} ({:.1} s): markers {:.1} mm RMS, data {:.1} mm RMS, {} vertices filled from the template",
            args.out.display(),
            seconds,
            reg.marker_rms_m * 1e3,
            reg.data_rms_m * 1e3,
            summary["filled_vertices"]
        );
        if let Some(acc) = summary.get("accuracy") {
            eprintln!("against the truth: {acc}");
        }
    }
    Ok(())
}

/// Writes a synthetic scan's files into `dir`: scan.ply, markers.json, mesh.obj (truth).
pub fn write_synthetic_scan(dir: &Path, s: &SyntheticScan) -> Result<()> {
    let points: Vec<Vector3<f64>> =
        s.cloud.points.iter().map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)).collect();
    let normals: Vec<Vector3<f64>> =
        s.cloud.normals.iter().flatten().map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)).collect();
    write_atomic(&dir.join("scan.ply"), &point_cloud_ply(&points, &normals))
        .with_context(|| format!("writing {}/scan.ply", dir.display()))?;
    write_atomic(&dir.join("markers.json"), serde_json::to_string_pretty(&markers::to_json(&s.markers))?.as_bytes())
        .with_context(|| format!("writing {}/markers.json", dir.display()))?;
    crate::files::write_mesh(&dir.join("mesh.obj"), &s.truth)
}

pub fn run_eval(args: RegisterEvalArgs, body_model: Option<&Path>) -> Result<()> {
    if args.n == 0 || args.n > 10_000 {
        bail!("--n must be in 1–10000, got {}", args.n);
    }
    let shape = scan_shape_source(&args.shape)?;
    let options = registration_options(&args.start)?;
    let body = bodyshape_estimate::models::load_body_model(body_model)?;
    let model = bodyshape_estimate::models::load_scape(None, body)?;
    let report =
        bodyshape_register::synthetic::registration_eval(&model, args.n, args.seed, args.rest_pose, shape, &options)?;
    let mut report = report;
    report["shape"] = args.shape.clone().into();
    report["start"] = args.start.clone().into();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{report:#}");
    }
    Ok(())
}
