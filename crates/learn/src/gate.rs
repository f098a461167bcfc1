//! The gate of the mixture of experts (Sigal, Balan & Black 2007): a Gaussian
//! mixture with diagonal covariances over the leading whitened principal
//! coordinates of the features, fitted by EM; its posterior `p(c | x)` weighs the
//! experts.

use rand::{Rng, SeedableRng};

/// A diagonal-covariance Gaussian mixture over `dims` coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct Gate {
    pub dims: usize,
    /// Log mixing weights `[C]`.
    pub log_weight: Vec<f64>,
    /// Means and variances `[C × dims]` row-major.
    pub mean: Vec<f64>,
    pub variance: Vec<f64>,
}

/// Variance floor (whitened units) so no component collapses onto a few points.
const MIN_VARIANCE: f64 = 1e-3;

impl Gate {
    /// Components `C`.
    pub fn components(&self) -> usize {
        self.log_weight.len()
    }

    /// `log π_c + log N(u | μ_c, diag v_c)` for each component.
    fn log_joint(&self, u: &[f64]) -> Vec<f64> {
        let d = self.dims;
        (0..self.components())
            .map(|c| {
                let (m, v) = (&self.mean[c * d..(c + 1) * d], &self.variance[c * d..(c + 1) * d]);
                let q: f64 = (0..d).map(|k| (u[k] - m[k]).powi(2) / v[k] + (std::f64::consts::TAU * v[k]).ln()).sum();
                self.log_weight[c] - 0.5 * q
            })
            .collect()
    }

    /// Posterior `p(c | u)` `[C]` (softmax of `Gate::log_joint`).
    pub fn posterior(&self, u: &[f64]) -> Vec<f64> {
        let l = self.log_joint(u);
        let top = l.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let e: Vec<f64> = l.iter().map(|x| (x - top).exp()).collect();
        let s: f64 = e.iter().sum();
        e.into_iter().map(|x| x / s).collect()
    }

    /// Fits `components` components to points `u` `[N][≥ dims]` (their first `dims`
    /// coordinates): k-means++ seeding from `seed`, then `iterations` EM steps.
    pub fn fit(u: &[Vec<f64>], dims: usize, components: usize, iterations: usize, seed: u64) -> Self {
        let n = u.len();
        let c_count = components.clamp(1, n.max(1));
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let pt = |i: usize| &u[i][..dims];
        let d2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| (p - q).powi(2)).sum::<f64>();
        // k-means++ seeding.
        let mut centres: Vec<Vec<f64>> = vec![pt(rng.random_range(0..n)).to_vec()];
        while centres.len() < c_count {
            let dist: Vec<f64> =
                (0..n).map(|i| centres.iter().map(|c| d2(pt(i), c)).fold(f64::INFINITY, f64::min)).collect();
            let total: f64 = dist.iter().sum();
            let mut r = rng.random::<f64>() * total;
            let mut pick = n - 1;
            for (i, &d) in dist.iter().enumerate() {
                if r < d {
                    pick = i;
                    break;
                }
                r -= d;
            }
            centres.push(pt(pick).to_vec());
        }
        let mut gate = Self {
            dims,
            log_weight: vec![-(c_count as f64).ln(); c_count],
            mean: centres.concat(),
            variance: vec![1.0; c_count * dims],
        };
        for _ in 0..iterations {
            let resp: Vec<Vec<f64>> = (0..n).map(|i| gate.posterior(pt(i))).collect();
            gate = gate.maximise(u, &resp);
        }
        gate
    }

    /// The M step: weights, means and variances from responsibilities `[N][C]`.
    fn maximise(&self, u: &[Vec<f64>], resp: &[Vec<f64>]) -> Self {
        let (d, c_count, n) = (self.dims, self.components(), u.len());
        let mut out = self.clone();
        for c in 0..c_count {
            let nc: f64 = resp.iter().map(|r| r[c]).sum::<f64>().max(1e-12);
            out.log_weight[c] = (nc / n as f64).max(1e-300).ln();
            for k in 0..d {
                let m = (0..n).map(|i| resp[i][c] * u[i][k]).sum::<f64>() / nc;
                let v = (0..n).map(|i| resp[i][c] * (u[i][k] - m).powi(2)).sum::<f64>() / nc;
                out.mean[c * d + k] = m;
                out.variance[c * d + k] = v.max(MIN_VARIANCE);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn em_separates_two_clusters() {
        let u: Vec<Vec<f64>> = (0..400)
            .map(|i| {
                let side = if i % 2 == 0 { -3.0 } else { 3.0 };
                vec![side + ((i as f64) * 0.37).sin() * 0.5, ((i as f64) * 0.11).cos() * 0.5]
            })
            .collect();
        let g = Gate::fit(&u, 2, 2, 30, 5);
        let a = g.posterior(&[-3.0, 0.0]);
        let b = g.posterior(&[3.0, 0.0]);
        let ca = if a[0] > a[1] { 0 } else { 1 };
        assert!(a[ca] > 0.99 && b[1 - ca] > 0.99, "{a:?} {b:?}");
        assert!((g.log_weight[0].exp() - 0.5).abs() < 0.02);
    }
}
