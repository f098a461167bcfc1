//! `bodyshape register` and `register-eval`: raw scans into the template's topology,
//! and the registration's accuracy on synthetic scans with known truth.

use anyhow::{Context, Result, bail};
use bodyshape_body::{BodyModel, Pose};
use bodyshape_geometry::atomic::write_atomic;
use bodyshape_geometry::{Mesh, PointCloud};
use bodyshape_register::markers::{self, Marker};
use bodyshape_register::{Options, Registration, Scan};
use bodyshape_scape::ScapeModel;
use bodyshape_synth::sample::{self, SamplerConfig, ShapeSource};
use bodyshape_synth::scan::{ScanConfig, point_cloud_ply};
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

/// One synthetic scan with its truth: the scanned points, markers, the true mesh in
/// the template's topology and the body's gender (for the semantic map).
pub struct SyntheticScan {
    pub cloud: PointCloud,
    pub markers: Vec<Marker>,
    pub truth: Mesh,
    pub gender: f64,
    /// The true MakeHuman phenotype (none for a SCAPE-prior body).
    pub phenotype: Option<bodyshape_body::Phenotype>,
}

/// Scan `index` of dataset `seed`: a MakeHuman adult (uniform over the adult box; DQS)
/// or, with [`ShapeSource::Pca`], a SCAPE body drawn from `model`'s shape prior (a body
/// off MakeHuman's macro family; gender 0.5), in a random measurement pose (or the
/// rest pose), scanned by [`ScanConfig`].
pub fn synthetic_scan(model: &ScapeModel, seed: u64, index: u64, rest_pose: bool, shape: ShapeSource) -> SyntheticScan {
    let config = SamplerConfig { shape, ..SamplerConfig::default() };
    let mut params = sample::draw(model, &config, seed, index);
    if rest_pose {
        params.pose = Pose::rest(model.body.skeleton.len());
    }
    let body = sample::body(model, &params);
    let gender = params.phenotype.map_or(0.5, |p| p.gender);
    let mut rng = sample::sample_rng(seed ^ 0x5CA9_5CA9, index);
    let marker_vertices = bodyshape_body::landmarks::marker_vertices(&model.body, ScanConfig::default().markers);
    let scan = bodyshape_synth::scan::scan(&body.mesh, &marker_vertices, &ScanConfig::default(), &mut rng);
    let f32s = |v: &Vector3<f64>| [v.x as f32, v.y as f32, v.z as f32];
    SyntheticScan {
        cloud: PointCloud {
            points: scan.points.iter().map(f32s).collect(),
            normals: Some(scan.normals.iter().map(f32s).collect()),
            triangles: Vec::new(),
        },
        markers: scan.markers.iter().map(|&(vertex, point)| Marker { vertex, point }).collect(),
        truth: body.mesh,
        gender,
        phenotype: params.phenotype,
    }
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
    let mut rows = Vec::new();
    let mut scans = Vec::new();
    for i in 0..args.n {
        let s = synthetic_scan(&model, args.seed, i, args.rest_pose, shape);
        let scan = Scan::new(&s.cloud).with_context(|| format!("synthetic scan {i}"))?;
        let started = std::time::Instant::now();
        let reg = register_logged(&model.body, &scan, &s.markers, &options, true)?;
        let seconds = started.elapsed().as_secs_f64();
        let acc = bodyshape_register::evaluate(&reg, &s.truth.vertices_f64(), &model.body.template.triangles);
        // Gender, muscle and weight: the macro parameters a thin or heavy body is told by.
        let gmw = |p: &bodyshape_body::Phenotype| format!("{:.2}/{:.2}/{:.2}", p.gender, p.muscle, p.weight);
        eprintln!(
            "scan {i}: {} points, mean {:.2} mm, filled {:.2} mm ({} vertices), {} folded, {} flipped vs the truth, {:.1} s{}",
            scan.points.len(),
            acc.mean_mm,
            acc.filled_mean_mm,
            acc.filled_vertices,
            acc.folded_triangles,
            acc.flipped_vs_truth,
            seconds,
            reg.phenotype
                .map(|p| format!(
                    "; gender/muscle/weight {}{}",
                    gmw(&p),
                    s.phenotype.map(|t| format!(" (true {})", gmw(&t))).unwrap_or_default()
                ))
                .unwrap_or_default()
        );
        scans.push(serde_json::json!({
            "mean_mm": acc.mean_mm,
            "filled_mean_mm": acc.filled_mean_mm,
            "seconds": seconds,
            "fitted_phenotype": reg.phenotype.map(|p| p.with_ethnic_mix_normalised().to_string()),
            "true_phenotype": s.phenotype.map(|p| p.with_ethnic_mix_normalised().to_string()),
        }));
        rows.push((acc, seconds, scan.points.len()));
    }
    let n = rows.len() as f64;
    let mean = |f: &dyn Fn(&(bodyshape_register::Accuracy, f64, usize)) -> f64| rows.iter().map(f).sum::<f64>() / n;
    let mut secs: Vec<f64> = rows.iter().map(|r| r.1).collect();
    secs.sort_by(f64::total_cmp);
    let report = serde_json::json!({
        "n": args.n,
        "seed": args.seed,
        "rest_pose": args.rest_pose,
        "shape": args.shape,
        "start": args.start,
        "mean_mm": mean(&|r| r.0.mean_mm),
        "worst_mean_mm": rows.iter().map(|r| r.0.mean_mm).fold(0.0, f64::max),
        "filled_mean_mm": mean(&|r| r.0.filled_mean_mm),
        "worst_filled_mean_mm": rows.iter().map(|r| r.0.filled_mean_mm).fold(0.0, f64::max),
        "folded_triangles": rows.iter().map(|r| r.0.folded_triangles).sum::<usize>(),
        "flipped_vs_truth": rows.iter().map(|r| r.0.flipped_vs_truth).sum::<usize>(),
        "points_mean": mean(&|r| r.2 as f64),
        "seconds_median": secs[secs.len() / 2],
        "scans": scans,
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{report:#}");
    }
    Ok(())
}
