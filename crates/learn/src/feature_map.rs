//! The fixed maps from raw features to what the regressors' linear heads see.
//!
//! raw `x` `[D]` → standardised `z = (x − mean) / scale` `[D]` → whitened principal
//! coordinates `u = P z` `[P]` → random Fourier features
//! `φ(u) = √(2/M) cos(Ω u + b)` `[M]` (Rahimi & Recht 2007), an unbiased
//! approximation of the RBF kernel `k(u, u') = exp(−‖u − u'‖² / 2σ²)` when
//! `Ω ~ N(0, I/σ²)`, `b ~ U(0, 2π)`.
//!
//! The expanded vector a head multiplies is `[1, z, φ(u)]` `[1 + D + M]`: an
//! intercept, the linear (ridge) part and the kernel part, so a kernel model can
//! only add to what ridge already explains.

use faer::Mat;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

/// `v` rounded to f32 precision: the map is stored as f32, so it is made of f32
/// values from the start and a saved model predicts exactly what the fitted one did.
fn stored(v: f64) -> f64 {
    v as f32 as f64
}

/// Standardisation, principal projection and random Fourier features (every value
/// of f32 precision, held as f64).
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureMap {
    /// Feature means and scales `[D]`.
    pub mean: Vec<f64>,
    pub scale: Vec<f64>,
    /// Whitened principal directions `[P × D]` row-major (rows `e_k / √λ_k`).
    pub projection: Vec<f64>,
    pub principal: usize,
    /// Random frequencies `[M × P]` row-major (already divided by σ) and phases `[M]`.
    pub omega: Vec<f64>,
    pub phase: Vec<f64>,
    /// Kernel bandwidth σ in whitened units (0 when there are no Fourier features).
    pub sigma: f64,
}

impl FeatureMap {
    /// Inputs `D`.
    pub fn inputs(&self) -> usize {
        self.mean.len()
    }

    /// Random Fourier features `M`.
    pub fn fourier(&self) -> usize {
        self.phase.len()
    }

    /// Length of [`FeatureMap::expand`]: `1 + D + M`.
    pub fn expanded_len(&self) -> usize {
        1 + self.inputs() + self.fourier()
    }

    /// Fits the standardisation and the `principal` whitened principal directions on
    /// `x` `[N][D]`; no Fourier features yet ([`FeatureMap::with_fourier`]).
    pub fn fit(x: &[Vec<f32>], principal: usize) -> Self {
        let n = x.len().max(1);
        let d = x.first().map_or(0, Vec::len);
        let mean: Vec<f64> = (0..d).map(|j| stored(x.iter().map(|r| r[j] as f64).sum::<f64>() / n as f64)).collect();
        let scale: Vec<f64> = (0..d)
            .map(|j| {
                let v = x.iter().map(|r| (r[j] as f64 - mean[j]).powi(2)).sum::<f64>() / n as f64;
                if v > 1e-24 { stored(v.sqrt()) } else { 1.0 }
            })
            .collect();
        let mut map = Self {
            mean,
            scale,
            projection: Vec::new(),
            principal: 0,
            omega: Vec::new(),
            phase: Vec::new(),
            sigma: 0.0,
        };
        let principal = principal.min(d);
        if principal > 0 && x.len() > 1 {
            let z = Mat::<f64>::from_fn(x.len(), d, |i, j| (x[i][j] as f64 - map.mean[j]) / map.scale[j]);
            let cov = (z.transpose() * &z) * faer::Scale(1.0 / n as f64);
            if let Ok(eig) = cov.self_adjoint_eigen(faer::Side::Lower) {
                // Eigenvalues ascending: the last `principal` are the largest.
                let (u, s) = (eig.U(), eig.S());
                let mut rows = Vec::with_capacity(principal * d);
                for k in 0..principal {
                    let c = d - 1 - k;
                    let lambda = s[c].max(1e-9 * s[d - 1].max(1e-300));
                    let inv = 1.0 / lambda.sqrt();
                    rows.extend((0..d).map(|j| stored(u[(j, c)] * inv)));
                }
                map.projection = rows;
                map.principal = principal;
            }
        }
        map
    }

    /// The same map with `m` random Fourier features of bandwidth `sigma`, drawn from `seed`.
    pub fn with_fourier(&self, m: usize, sigma: f64, seed: u64) -> Self {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let p = self.principal;
        let omega: Vec<f64> = (0..m * p)
            .map(|_| {
                let g: f64 = StandardNormal.sample(&mut rng);
                stored(g / sigma)
            })
            .collect();
        let phase: Vec<f64> = (0..m).map(|_| stored(rng.random::<f64>() * std::f64::consts::TAU)).collect();
        Self { omega, phase, sigma: if m > 0 { sigma } else { 0.0 }, ..self.clone() }
    }

    /// Standardised features `z` `[D]`.
    pub fn standardise(&self, x: &[f32]) -> Vec<f64> {
        x.iter().zip(&self.mean).zip(&self.scale).map(|((&v, m), s)| (v as f64 - m) / s).collect()
    }

    /// Whitened principal coordinates `u = P z` `[P]`.
    pub fn principal_coordinates(&self, z: &[f64]) -> Vec<f64> {
        let d = z.len();
        (0..self.principal)
            .map(|k| self.projection[k * d..(k + 1) * d].iter().zip(z).map(|(a, b)| a * b).sum())
            .collect()
    }

    /// Random Fourier features `φ(u) = √(2/M) cos(Ω u + b)` `[M]`.
    pub fn fourier_features(&self, u: &[f64]) -> Vec<f64> {
        let (m, p) = (self.fourier(), self.principal);
        let norm = (2.0 / m.max(1) as f64).sqrt();
        (0..m)
            .map(|r| {
                let dot: f64 = self.omega[r * p..(r + 1) * p].iter().zip(u).map(|(a, b)| a * b).sum();
                norm * (dot + self.phase[r]).cos()
            })
            .collect()
    }

    /// The expanded vector `[1, z, φ(u)]` and the principal coordinates `u`.
    pub fn expand(&self, x: &[f32]) -> (Vec<f64>, Vec<f64>) {
        let z = self.standardise(x);
        let u = self.principal_coordinates(&z);
        let mut out = Vec::with_capacity(self.expanded_len());
        out.push(1.0);
        out.extend_from_slice(&z);
        out.extend(self.fourier_features(&u));
        (out, u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fourier_features_approximate_the_rbf_kernel() {
        let x: Vec<Vec<f32>> =
            (0..300).map(|i| vec![(i as f32 * 0.1).sin(), (i as f32 * 0.07).cos(), (i % 5) as f32]).collect();
        let map = FeatureMap::fit(&x, 3).with_fourier(4000, 1.5, 11);
        let (a, ua) = map.expand(&x[3]);
        let (b, ub) = map.expand(&x[40]);
        let d2: f64 = ua.iter().zip(&ub).map(|(p, q)| (p - q).powi(2)).sum();
        let exact = (-d2 / (2.0 * 1.5 * 1.5)).exp();
        let approx: f64 = a[4..].iter().zip(&b[4..]).map(|(p, q)| p * q).sum();
        assert!((approx - exact).abs() < 0.05, "{approx} vs {exact}");
        // Whitened: principal coordinates have unit variance on the training data.
        let var0: f64 = x.iter().map(|r| map.expand(r).1[0].powi(2)).sum::<f64>() / x.len() as f64;
        assert!((var0 - 1.0).abs() < 1e-6, "{var0}");
    }
}
