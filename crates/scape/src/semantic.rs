//! Semantic shape parameters: a linear map from (height m, mass kg, gender) to the
//! shape coefficients β, fitted by least squares over the training bodies (notes:
//! "regress from semantic parameters to PCA coefficients").

use nalgebra::{DMatrix, DVector};

/// Names of the semantic inputs, in order (then a constant 1).
pub const SEMANTIC_INPUTS: [&str; 3] = ["height_m", "mass_kg", "gender"];

/// `β = M [height, mass, gender, 1]ᵀ`; `matrix` is K × 4 row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct SemanticMap {
    pub matrix: Vec<f64>,
    pub components: usize,
    /// Ranges of the training inputs `[3]` (min, max): the map is trusted inside them.
    pub ranges: Vec<(f64, f64)>,
}

impl SemanticMap {
    /// Least-squares fit over examples: inputs `[N][3]`, coefficients `[N][K]`.
    pub fn fit(inputs: &[[f64; 3]], betas: &[Vec<f64>], ridge: f64) -> Self {
        let n = inputs.len();
        let k = betas.first().map_or(0, |b| b.len());
        let x = DMatrix::<f64>::from_fn(n, 4, |i, j| if j < 3 { inputs[i][j] } else { 1.0 });
        let mut gram = x.transpose() * &x;
        for j in 0..3 {
            gram[(j, j)] += ridge;
        }
        let inv = gram.try_inverse().unwrap_or_else(|| DMatrix::identity(4, 4));
        let mut matrix = vec![0.0; k * 4];
        for c in 0..k {
            let y = DVector::from_iterator(n, betas.iter().map(|b| b[c]));
            let w = &inv * (x.transpose() * y);
            for j in 0..4 {
                matrix[c * 4 + j] = w[j];
            }
        }
        let ranges = (0..3)
            .map(|j| {
                let lo = inputs.iter().map(|v| v[j]).fold(f64::INFINITY, f64::min);
                let hi = inputs.iter().map(|v| v[j]).fold(f64::NEG_INFINITY, f64::max);
                (lo, hi)
            })
            .collect();
        Self { matrix, components: k, ranges }
    }

    /// β `[K]` for semantic inputs `[height m, mass kg, gender]`.
    pub fn beta(&self, input: [f64; 3]) -> Vec<f64> {
        (0..self.components)
            .map(|c| (0..3).map(|j| self.matrix[c * 4 + j] * input[j]).sum::<f64>() + self.matrix[c * 4 + 3])
            .collect()
    }

    /// The change of β per unit of semantic input j (a column of M).
    pub fn direction(&self, j: usize) -> Vec<f64> {
        (0..self.components).map(|c| self.matrix[c * 4 + j]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_linear_map() {
        let inputs: Vec<[f64; 3]> =
            (0..20).map(|i| [1.5 + 0.02 * i as f64, 50.0 + (i * 7 % 13) as f64, (i % 2) as f64]).collect();
        let betas: Vec<Vec<f64>> =
            inputs.iter().map(|x| vec![2.0 * x[0] - 0.1 * x[1] + 3.0 * x[2] + 0.5, x[1] * 0.01]).collect();
        let m = SemanticMap::fit(&inputs, &betas, 0.0);
        let b = m.beta([1.7, 60.0, 1.0]);
        assert!((b[0] - (3.4 - 6.0 + 3.0 + 0.5)).abs() < 1e-8 && (b[1] - 0.6).abs() < 1e-10);
    }
}
