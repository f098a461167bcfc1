//! Registration: bring a raw scan (noisy points with holes) into correspondence with
//! the template, so that scans of real people can become SCAPE training examples.
//!
//! Data flow: scan file → [`scan::Scan`] (checked points, normals, hole-boundary
//! flags, kd-tree) and marker file → [`markers::Marker`]s → [`nicp::register`]
//! (similarity from the markers, then marker-guided non-rigid ICP, stiffness falling
//! stage by stage) → registered template vertices → [`evaluate`] against a known truth.

pub mod articulated;
pub mod markers;
pub mod nicp;
pub mod scan;
pub mod synthetic;

pub use markers::Marker;
pub use nicp::{Options, Registration, register};
pub use scan::{Scan, ScanError};

use nalgebra::Vector3;

/// How close a registration came to the true template-topology mesh.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Accuracy {
    /// Mean distance of registered vertices to their true positions (mm).
    pub mean_mm: f64,
    /// The same over the vertices filled from the template (no scan data reached them).
    pub filled_mean_mm: f64,
    pub filled_vertices: usize,
    /// Triangles the registration turned over (more than 90°) from its posed start:
    /// folds it made.
    pub folded_triangles: usize,
    /// Triangles whose normal is more than 90° from the same triangle of the truth.
    /// This counts folds and deep overhangs the truth has and a smooth registration
    /// does not follow (heavy bodies' belly overhang, eyelid slivers) as well.
    pub flipped_vs_truth: usize,
}

/// Compares a registration with the true vertices (same topology).
pub fn evaluate(reg: &Registration, truth: &[Vector3<f64>], triangles: &[[u32; 3]]) -> Accuracy {
    let d: Vec<f64> = reg.vertices.iter().zip(truth).map(|(a, b)| (a - b).norm() * 1e3).collect();
    let mean = |it: &mut dyn Iterator<Item = f64>| {
        let (s, n) = it.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
        if n == 0 { 0.0 } else { s / n as f64 }
    };
    let mean_mm = mean(&mut d.iter().copied());
    let filled_mean_mm = mean(&mut d.iter().zip(&reg.filled).filter(|(_, f)| **f).map(|(x, _)| *x));
    let normal = |v: &[Vector3<f64>], t: &[u32; 3]| {
        let [a, b, c] = t.map(|i| v[i as usize]);
        (b - a).cross(&(c - a))
    };
    let flipped_vs_truth = triangles.iter().filter(|t| normal(&reg.vertices, t).dot(&normal(truth, t)) < 0.0).count();
    Accuracy {
        mean_mm,
        filled_mean_mm,
        filled_vertices: reg.filled.iter().filter(|f| **f).count(),
        folded_triangles: reg.folded_triangles,
        flipped_vs_truth,
    }
}
