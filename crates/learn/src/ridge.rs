//! Multi-output ridge regression: `W = (XᵀX + λI)⁻¹ XᵀY` on standardised inputs,
//! with an unpenalised intercept.

use bodyshape_geometry::binio::{BinError, Reader, Writer, gunzip, gzip};
use nalgebra::{DMatrix, DVector};

/// Magic tag and version of a ridge model file.
pub const MAGIC: &str = "BSRIDGE";
pub const VERSION: u32 = 1;

/// A fitted ridge regressor from `D` features to `K` outputs.
#[derive(Clone, Debug, PartialEq)]
pub struct Ridge {
    /// Feature means and scales `[D]` (standardisation).
    pub mean: Vec<f64>,
    pub scale: Vec<f64>,
    /// Weights `[D × K]` (row-major) and intercept `[K]`.
    pub weights: Vec<f64>,
    pub intercept: Vec<f64>,
    pub outputs: usize,
    /// The ridge weight used (on standardised features).
    pub lambda: f64,
    /// Free-form JSON the caller stores with the model (features, views, training).
    pub info: String,
}

/// Why a ridge model cannot be fitted or read.
#[derive(Debug, thiserror::Error)]
pub enum RidgeError {
    #[error("need at least 2 examples with the same number of features and outputs")]
    Shape,
    #[error("the normal equations are singular")]
    Singular,
    #[error("{0}")]
    Bin(#[from] BinError),
    #[error("not a gzip-compressed ridge model: {0}")]
    Decompress(std::io::Error),
}

impl Ridge {
    /// Fits on examples `x` `[N][D]`, `y` `[N][K]` with ridge weight `lambda`.
    pub fn fit(x: &[Vec<f32>], y: &[Vec<f64>], lambda: f64) -> Result<Self, RidgeError> {
        let n = x.len();
        let d = x.first().map_or(0, |r| r.len());
        let k = y.first().map_or(0, |r| r.len());
        if n < 2 || y.len() != n || x.iter().any(|r| r.len() != d) || y.iter().any(|r| r.len() != k) {
            return Err(RidgeError::Shape);
        }
        let mean: Vec<f64> = (0..d).map(|j| x.iter().map(|r| r[j] as f64).sum::<f64>() / n as f64).collect();
        let scale: Vec<f64> = (0..d)
            .map(|j| {
                let v = x.iter().map(|r| (r[j] as f64 - mean[j]).powi(2)).sum::<f64>() / n as f64;
                if v > 1e-24 { v.sqrt() } else { 1.0 }
            })
            .collect();
        let xs = DMatrix::<f64>::from_fn(n, d, |i, j| (x[i][j] as f64 - mean[j]) / scale[j]);
        let y_mean: Vec<f64> = (0..k).map(|c| y.iter().map(|r| r[c]).sum::<f64>() / n as f64).collect();
        let ys = DMatrix::<f64>::from_fn(n, k, |i, c| y[i][c] - y_mean[c]);
        let mut gram = xs.transpose() * &xs;
        for j in 0..d {
            gram[(j, j)] += lambda;
        }
        let chol = gram.cholesky().ok_or(RidgeError::Singular)?;
        let w = chol.solve(&(xs.transpose() * ys));
        let weights: Vec<f64> = (0..d).flat_map(|j| (0..k).map(move |c| (j, c))).map(|(j, c)| w[(j, c)]).collect();
        Ok(Self { mean, scale, weights, intercept: y_mean, outputs: k, lambda, info: String::new() })
    }

    /// Fits with λ chosen from `lambdas` by the error on the last `validation`
    /// fraction of the examples, then refits on all of them.
    pub fn fit_validated(x: &[Vec<f32>], y: &[Vec<f64>], lambdas: &[f64], validation: f64) -> Result<Self, RidgeError> {
        let n = x.len();
        let split = ((n as f64) * (1.0 - validation)).round() as usize;
        let split = split.clamp(2, n.saturating_sub(1).max(2));
        let mut best = (f64::INFINITY, lambdas.first().copied().unwrap_or(1.0));
        if split < n {
            for &l in lambdas {
                let m = Self::fit(&x[..split], &y[..split], l)?;
                let err: f64 = (split..n)
                    .map(|i| m.predict(&x[i]).iter().zip(&y[i]).map(|(p, t)| (p - t).powi(2)).sum::<f64>())
                    .sum();
                if err < best.0 {
                    best = (err, l);
                }
            }
        }
        Self::fit(x, y, best.1)
    }

    /// Prediction `[K]` for features `[D]`.
    pub fn predict(&self, x: &[f32]) -> Vec<f64> {
        let k = self.outputs;
        let z = DVector::from_iterator(
            self.mean.len(),
            x.iter().zip(&self.mean).zip(&self.scale).map(|((&v, m), s)| (v as f64 - m) / s),
        );
        (0..k).map(|c| self.intercept[c] + (0..z.len()).map(|j| z[j] * self.weights[j * k + c]).sum::<f64>()).collect()
    }

    /// Serialises (gzip, f64 values: the model is small).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = Writer::new(MAGIC, VERSION);
        w.str(&self.info);
        w.u32(self.outputs as u32);
        w.f64(self.lambda);
        for v in [&self.mean, &self.scale, &self.weights, &self.intercept] {
            w.u32(v.len() as u32);
            for &x in v.iter() {
                w.f64(x);
            }
        }
        gzip(&w.bytes)
    }

    /// Reads [`Ridge::to_bytes`].
    pub fn from_bytes(compressed: &[u8]) -> Result<Self, RidgeError> {
        let bytes = gunzip(compressed).map_err(RidgeError::Decompress)?;
        let mut r = Reader::new(&bytes, MAGIC, VERSION)?;
        let info = r.str("info")?;
        let outputs = r.u32("outputs")? as usize;
        let lambda = r.f64("lambda")?;
        let mut read = |what: &str| -> Result<Vec<f64>, BinError> {
            let n = r.u32(what)? as usize;
            if n > bytes.len() / 8 {
                return Err(BinError::Truncated { what: what.into(), needed: n * 8 });
            }
            (0..n).map(|_| r.f64(what)).collect()
        };
        let (mean, scale, weights, intercept) = (read("mean")?, read("scale")?, read("weights")?, read("intercept")?);
        r.finish()?;
        if scale.len() != mean.len() || intercept.len() != outputs || weights.len() != mean.len() * outputs {
            return Err(BinError::Invalid { what: "ridge model".into(), problem: "inconsistent sizes".into() }.into());
        }
        Ok(Self { mean, scale, weights, intercept, outputs, lambda, info })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_linear_map_and_round_trips() {
        // y = A x + b with two outputs, features on very different scales.
        let x: Vec<Vec<f32>> = (0..200)
            .map(|i| vec![(i as f32 * 0.37).sin() * 100.0, (i as f32 * 0.11).cos() * 0.01, i as f32 % 7.0])
            .collect();
        let y: Vec<Vec<f64>> =
            x.iter().map(|r| vec![0.02 * r[0] as f64 - 300.0 * r[1] as f64 + 1.5, 0.5 * r[2] as f64 - 2.0]).collect();
        let mut m = Ridge::fit_validated(&x, &y, &[1e-8, 1e-4, 1.0, 100.0], 0.2).expect("fits");
        m.info = "{\"views\": [\"front\"]}".into();
        for (xi, yi) in x.iter().zip(&y).take(20) {
            for (p, t) in m.predict(xi).iter().zip(yi) {
                assert!((p - t).abs() < 1e-4, "{p} vs {t}");
            }
        }
        let back = Ridge::from_bytes(&m.to_bytes()).expect("round trip");
        assert_eq!(back, m);
        assert!(Ridge::from_bytes(b"junk").is_err());
        assert!(matches!(Ridge::fit(&x[..1], &y[..1], 1.0), Err(RidgeError::Shape)));
    }
}
