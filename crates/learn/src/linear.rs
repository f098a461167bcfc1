//! Linear heads on expanded features, by regularised (optionally weighted) normal
//! equations: `W = (Fᵀ R F + diag(penalty))⁻¹ Fᵀ R Y`, solved by Cholesky (faer).

use crate::feature_map::FeatureMap;
use faer::Mat;
use faer::linalg::solvers::Solve;
use rayon::prelude::*;

/// The expanded design matrix `F` `[N × F]` of examples `x` `[N][D]` under `map`,
/// and their principal coordinates `[N][P]`.
pub fn design(map: &FeatureMap, x: &[Vec<f32>]) -> (Mat<f64>, Vec<Vec<f64>>) {
    let rows: Vec<(Vec<f64>, Vec<f64>)> = x.par_iter().map(|r| map.expand(r)).collect();
    let f = Mat::<f64>::from_fn(rows.len(), map.expanded_len(), |i, j| rows[i].0[j]);
    (f, rows.into_iter().map(|r| r.1).collect())
}

/// Targets `y` `[N][K]` as a matrix.
pub fn targets(y: &[Vec<f64>]) -> Mat<f64> {
    let k = y.first().map_or(0, Vec::len);
    Mat::<f64>::from_fn(y.len(), k, |i, c| y[i][c])
}

/// `Fᵀ R F` `[F × F]` and `Fᵀ R Y` `[F × K]` with per-example weights `R` (None: 1).
#[derive(Debug)]
pub struct NormalEquations {
    pub gram: Mat<f64>,
    pub rhs: Mat<f64>,
}

/// Weights below this leave an example out of a weighted head (it would add
/// nothing but cost).
const MIN_WEIGHT: f64 = 1e-4;

/// Forms the [`NormalEquations`] of design `f`, targets `y` and optional weights.
pub fn normal_equations(f: &Mat<f64>, y: &Mat<f64>, weights: Option<&[f64]>) -> NormalEquations {
    match weights {
        None => NormalEquations { gram: f.transpose() * f, rhs: f.transpose() * y },
        Some(w) => {
            // √w on the rows of F and Y: (√W F)ᵀ(√W F) = Fᵀ W F.
            let keep: Vec<usize> = (0..f.nrows()).filter(|&i| w[i] >= MIN_WEIGHT).collect();
            let fw = Mat::<f64>::from_fn(keep.len(), f.ncols(), |r, j| f[(keep[r], j)] * w[keep[r]].sqrt());
            let yw = Mat::<f64>::from_fn(keep.len(), y.ncols(), |r, c| y[(keep[r], c)] * w[keep[r]].sqrt());
            NormalEquations { gram: fw.transpose() * &fw, rhs: fw.transpose() * &yw }
        }
    }
}

impl NormalEquations {
    /// The equations of the union of two disjoint example sets.
    pub fn sum(&self, other: &Self) -> Self {
        Self { gram: &self.gram + &other.gram, rhs: &self.rhs + &other.rhs }
    }
}

/// Weights `[F × K]` of the regularised system with diagonal `penalty` `[F]`.
pub fn solve(normal: &NormalEquations, penalty: &[f64]) -> Option<Mat<f64>> {
    let mut g = normal.gram.clone();
    for (j, &p) in penalty.iter().enumerate() {
        g[(j, j)] += p;
    }
    let llt = g.llt(faer::Side::Lower).ok()?;
    let w = llt.solve(&normal.rhs);
    let finite = w.col_iter().all(|c| c.iter().all(|v| v.is_finite()));
    finite.then_some(w)
}

/// The penalty vector of a map: no penalty on the intercept, `lambda_linear` on the
/// standardised features, `lambda_kernel` on the Fourier features.
pub fn penalty(map: &FeatureMap, lambda_linear: f64, lambda_kernel: f64) -> Vec<f64> {
    let mut p = vec![0.0; map.expanded_len()];
    p[1..1 + map.inputs()].fill(lambda_linear);
    p[1 + map.inputs()..].fill(lambda_kernel);
    p
}

/// `F W` for one expanded row: `[K]`.
pub fn apply(weights: &[f32], outputs: usize, row: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; outputs];
    for (j, &fj) in row.iter().enumerate() {
        if fj != 0.0 {
            for (o, &w) in out.iter_mut().zip(&weights[j * outputs..(j + 1) * outputs]) {
                *o += fj * w as f64;
            }
        }
    }
    out
}
