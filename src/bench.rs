//! `bodyshape bench`: medians of the core operations on one thread (faer's
//! parallelism off), warm caches. Keys as CONVENTIONS.md (`mesh_from_params`,
//! `dqs_skinning`, …); the synthesis and estimation keys arrive with their stages.

use anyhow::Result;
use bodyshape_body::{BodyModel, Phenotype, Pose, skinning::skin_dqs};
use std::time::Instant;

/// Median, 90th percentile and count of timings (s).
fn summary(mut t: Vec<f64>) -> serde_json::Value {
    t.sort_by(f64::total_cmp);
    let q = |p: f64| t[((t.len() - 1) as f64 * p).round() as usize];
    serde_json::json!({ "median_s": q(0.5), "p90_s": q(0.9), "n": t.len() })
}

fn time(n: usize, mut f: impl FnMut()) -> Vec<f64> {
    f();
    (0..n)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect()
}

pub fn run(
    body_model: Option<&std::path::Path>,
    scape_model: Option<&std::path::Path>,
    n: usize,
    json: bool,
) -> Result<()> {
    faer::set_global_parallelism(faer::Par::Seq);
    let body_load = time(n.min(10), || {
        let _ = crate::cli::load_model(body_model);
    });
    let model: BodyModel = crate::cli::load_model(body_model)?;
    let scape_load = time(n.min(10), || {
        let _ = crate::model_cmd::load_scape(scape_model, model.clone());
    });
    let scape = crate::model_cmd::load_scape(scape_model, model.clone())?;
    let p = Phenotype { gender: 0.8, weight: 0.7, height: 0.6, ..Default::default() };
    let rest = model.rest_vertices(&p);
    let joints = model.joints(&rest);
    let pose = Pose::named("walk", &model.skeleton, &joints).map_err(anyhow::Error::msg)?;
    let transforms = model.skeleton.skinning_transforms(&joints, &pose.rotations(), pose.root_translation);
    let mut sink = 0.0;
    let phenotype_to_mesh = time(n, || {
        let v = model.rest_vertices(&p);
        sink += v[0].x;
    });
    let dqs = time(n, || {
        let v = skin_dqs(&rest, &model.skin, &transforms);
        sink += v[0].x;
    });
    let body_dqs = time(n, || {
        let b = model.body(&p, &pose, bodyshape_body::Skinning::Dqs);
        sink += b.mesh.vertices[0][0] as f64;
    });
    let beta = scape.shape.prior_mean.clone();
    let scape_mesh = time(n, || {
        let b = scape.body(&beta, &pose);
        sink += b.mesh.vertices[0][0] as f64;
    });
    std::hint::black_box(sink);
    let out = serde_json::json!({
        "mesh_from_params": summary(scape_mesh),
        "dqs_skinning": summary(dqs),
        "phenotype_to_mesh": summary(phenotype_to_mesh),
        "phenotype_pose_dqs_mesh": summary(body_dqs),
        "body_model_load": summary(body_load),
        "scape_model_load": summary(scape_load),
        "vertices": model.vertex_count(),
        "threads": 1,
    });
    if json {
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        for (k, v) in out.as_object().into_iter().flatten() {
            if let Some(m) = v.get("median_s") {
                println!("{k:<26} median {:>8.3} ms", m.as_f64().unwrap_or(0.0) * 1e3);
            }
        }
    }
    Ok(())
}
