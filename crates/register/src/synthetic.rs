//! Synthetic depth-camera scans with their truth (`synth --render scan`,
//! `register-eval`, `bench`): a seeded body scanned by `bodyshape_synth::scan`, its
//! markers as this crate reads them.

use crate::Scan;
use crate::markers::Marker;
use anyhow::{Context, Result};
use bodyshape_body::Pose;
use bodyshape_geometry::{Mesh, PointCloud};
use bodyshape_scape::ScapeModel;
use bodyshape_synth::sample::{self, SamplerConfig, ShapeSource};
use bodyshape_synth::scan::ScanConfig;
use nalgebra::Vector3;

/// One synthetic scan with its truth: the scanned points, markers, the true mesh in
/// the template's topology and the body's gender (for the semantic map).
#[derive(Debug)]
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

/// Registers synthetic scans `0..n_scans` of `seed` with `options` and reports
/// their accuracy against the truth (each scan on stderr): the `register-eval`
/// document, without the flags' names.
pub fn registration_eval(
    model: &ScapeModel,
    n_scans: u64,
    seed: u64,
    rest_pose: bool,
    shape: ShapeSource,
    options: &crate::Options,
) -> Result<serde_json::Value> {
    let template = bodyshape_scape::model::scape_template(&model.body);
    let mut rows = Vec::new();
    let mut scans = Vec::new();
    for i in 0..n_scans {
        let s = synthetic_scan(model, seed, i, rest_pose, shape);
        let scan = Scan::new(&s.cloud).with_context(|| format!("synthetic scan {i}"))?;
        let started = std::time::Instant::now();
        let reg = crate::register(&model.body, &template, &scan, &s.markers, options, &mut |_: &str| {})
            .context("registration failed")?;
        let seconds = started.elapsed().as_secs_f64();
        let acc = crate::evaluate(&reg, &s.truth.vertices_f64(), &model.body.template.triangles);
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
    let mean = |f: &dyn Fn(&(crate::Accuracy, f64, usize)) -> f64| rows.iter().map(f).sum::<f64>() / n;
    let mut secs: Vec<f64> = rows.iter().map(|r| r.1).collect();
    secs.sort_by(f64::total_cmp);
    let report = serde_json::json!({
        "n": n_scans,
        "seed": seed,
        "rest_pose": rest_pose,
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
    Ok(report)
}
