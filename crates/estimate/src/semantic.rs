//! Bodies for given measurements: the semantic map (height, mass, gender → β),
//! corrected until the A-pose body measures as asked.

use anyhow::{Context, Result, bail};
use bodyshape_body::Pose;
use bodyshape_scape::ScapeModel;
use bodyshape_scape::train;

/// β for a target height (m), mass (kg) and gender: the semantic map, then Newton
/// steps along its height and mass directions until the A-pose body measures right.
pub fn sample(
    model: &ScapeModel,
    height: f64,
    mass: f64,
    gender: f64,
    pose: &str,
) -> Result<(bodyshape_body::Body, (f64, f64))> {
    for (name, value, (lo, hi)) in
        [("--height", height, model.semantic.ranges[0]), ("--mass", mass, model.semantic.ranges[1])]
    {
        if !value.is_finite() || value < lo || value > hi {
            bail!("{name} {value} is outside the range the semantic map was learned on: {lo:.3}–{hi:.3}");
        }
    }
    let triangles = &model.body.template.triangles;
    let measure = |beta: &[f64]| -> Result<(f64, f64)> {
        let v = model.rest_vertices(beta);
        train::height_and_mass(triangles, &v).context("sampled body is not closed")
    };
    let mut beta = model.semantic.beta([height, mass, gender]);
    let (dh, dm) = (model.semantic.direction(0), model.semantic.direction(1));
    for _ in 0..8 {
        let (h, m) = measure(&beta)?;
        if (h - height).abs() < 1e-3 && (m - mass).abs() < 0.1 {
            break;
        }
        // Jacobian of (height, mass) along the two directions, by finite differences.
        let step = |d: &[f64], s: f64| beta.iter().zip(d).map(|(b, x)| b + s * x).collect::<Vec<f64>>();
        let (h1, m1) = measure(&step(&dh, 0.01))?;
        let (h2, m2) = measure(&step(&dm, 1.0))?;
        let j = nalgebra::Matrix2::new((h1 - h) / 0.01, (h2 - h) / 1.0, (m1 - m) / 0.01, (m2 - m) / 1.0);
        let Some(x) = j.try_inverse().map(|inv| inv * nalgebra::Vector2::new(height - h, mass - m)) else { break };
        beta = beta.iter().zip(dh.iter().zip(&dm)).map(|(b, (a, c))| b + x[0] * a + x[1] * c).collect();
    }
    let achieved = measure(&beta)?;
    let rest = model.rest_vertices(&beta);
    let joints = model.body.joints(&rest);
    let pose = Pose::named(pose, &model.body.skeleton, &joints).map_err(anyhow::Error::msg).context("--pose")?;
    Ok((model.body(&beta, &pose), achieved))
}
