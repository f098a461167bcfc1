//! The fit's uncertainty in litres: the volume's standard deviation under β's
//! Laplace covariance, and how much a systematic pixel of mask error moves it.

use bodyshape_scape::ScapeModel;
use bodyshape_synth::sample::{self, SampleParams};

/// How much the volume (L) moves per pixel of systematic mask error (a segmentation
/// grown or shrunk by one pixel all round): the skin area of `standard` (m²) times the
/// size of a pixel on the body (m, at the posed body's centroid, mean over the views).
/// The pictures cannot tell such a bias from the body's shape (docs/log/06-refinement.md, "Mask quality").
pub fn volume_per_mask_pixel_l(
    standard: &bodyshape_geometry::Mesh,
    posed: &bodyshape_geometry::Mesh,
    views: &[bodyshape_fit::View],
) -> f64 {
    let centroid = bodyshape_geometry::mesh::volume_centroid(posed);
    let pixel_m = views.iter().map(|v| v.camera.pixel_size_at(&centroid)).sum::<f64>() / views.len().max(1) as f64;
    bodyshape_geometry::mesh::surface_area(standard) * pixel_m * 1e3
}

/// Standard deviation (L) of the standard body's volume under β's covariance
/// `[K × K]` (Laplace approximation of the fit): `√(gᵀ Σ g)` with `g = ∂V/∂β` by
/// forward differences.
pub fn volume_sd(model: &ScapeModel, params: &SampleParams, beta: &[f64], cov: &[f64]) -> Option<f64> {
    use rayon::prelude::*;
    let k = beta.len();
    if cov.len() != k * k {
        return None;
    }
    let volume = |b: &[f64]| {
        let p = SampleParams { beta: Some(b.to_vec()), ..params.clone() };
        bodyshape_geometry::mesh::signed_volume(&sample::standard_body(model, &p).mesh) * 1e3
    };
    let v0 = volume(beta);
    let g: Vec<f64> = (0..k)
        .into_par_iter()
        .map(|c| {
            let h = 1e-3 * (1.0 + model.shape.prior_covariance[c * k + c].sqrt());
            let mut b = beta.to_vec();
            b[c] += h;
            (volume(&b) - v0) / h
        })
        .collect();
    let var: f64 = (0..k).map(|r| (0..k).map(|c| g[r] * cov[r * k + c] * g[c]).sum::<f64>()).sum();
    (var.is_finite() && var >= 0.0).then(|| var.sqrt())
}
