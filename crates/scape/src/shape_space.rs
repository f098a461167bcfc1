//! The body-shape space: PCA over the vectorised shape gradients `S_t` of many
//! bodies in the rest pose (Anguelov et al. 2005; notes "Body shape").
//!
//! The PCA is taken about the identity (the template), not about the data mean, so
//! that `β = 0` is exactly the template: `vec(S(β)) = vec(I) + Σ_k β_k u_k`. The
//! training coefficients' mean and covariance are kept as the shape prior.

use nalgebra::{DMatrix, DVector, Matrix3};

/// A K-component shape space over T triangles.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeSpace {
    /// Components `[K][9T]` (unit vectors; `9t + 3r + c` is entry (r, c) of S_t).
    pub components: Vec<Vec<f32>>,
    /// Squared singular values `[K]` (sum of squares along each component).
    pub eigenvalues: Vec<f64>,
    /// Fraction of the total sum of squares kept by the first k components `[K]`.
    pub variance_curve: Vec<f64>,
    /// Mean `[K]` and covariance `[K×K]` (row-major) of the training coefficients.
    pub prior_mean: Vec<f64>,
    pub prior_covariance: Vec<f64>,
}

/// `vec(S_t) − vec(I)` of gradients `[T]`, the data vector `[9T]`.
pub fn shape_vector(s: &[Matrix3<f64>]) -> Vec<f64> {
    let mut v = Vec::with_capacity(9 * s.len());
    for m in s {
        for r in 0..3 {
            for c in 0..3 {
                v.push(m[(r, c)] - if r == c { 1.0 } else { 0.0 });
            }
        }
    }
    v
}

impl ShapeSpace {
    /// PCA of data vectors `[N][9T]` keeping the fewest components whose variance
    /// reaches `keep` (e.g. 0.995), at most `max_components`.
    pub fn fit(data: &[Vec<f64>], keep: f64, max_components: usize) -> Self {
        let n = data.len();
        let dim = data.first().map_or(0, |d| d.len());
        // Gram matrix G = D Dᵀ (N × N): cheap to decompose, D is N × 9T.
        use rayon::prelude::*;
        let rows: Vec<Vec<f64>> = (0..n)
            .into_par_iter()
            .map(|i| {
                (0..n)
                    .map(|j| if j < i { 0.0 } else { data[i].iter().zip(&data[j]).map(|(a, b)| a * b).sum() })
                    .collect()
            })
            .collect();
        let mut gram = DMatrix::<f64>::zeros(n, n);
        for i in 0..n {
            for j in i..n {
                gram[(i, j)] = rows[i][j];
                gram[(j, i)] = rows[i][j];
            }
        }
        let eig = nalgebra::SymmetricEigen::new(gram);
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let total: f64 = eig.eigenvalues.iter().map(|x| x.max(0.0)).sum();
        let mut curve = Vec::new();
        let mut acc = 0.0;
        let mut k = 0;
        for &o in &order {
            acc += eig.eigenvalues[o].max(0.0);
            curve.push(acc / total.max(1e-300));
            k += 1;
            if acc / total >= keep || k >= max_components {
                break;
            }
        }
        let mut components = Vec::with_capacity(k);
        let mut eigenvalues = Vec::with_capacity(k);
        for &o in order.iter().take(k) {
            let lambda = eig.eigenvalues[o].max(1e-300);
            let v = eig.eigenvectors.column(o);
            // u = Dᵀ v / √λ.
            let mut u = vec![0.0f64; dim];
            for (i, d) in data.iter().enumerate() {
                let w = v[i];
                for (x, &y) in u.iter_mut().zip(d) {
                    *x += w * y;
                }
            }
            let s = lambda.sqrt();
            components.push(u.iter().map(|x| (x / s) as f32).collect());
            eigenvalues.push(lambda);
        }
        let mut space = Self {
            components,
            eigenvalues,
            variance_curve: curve,
            prior_mean: vec![0.0; k],
            prior_covariance: vec![0.0; k * k],
        };
        let betas: Vec<DVector<f64>> = data.iter().map(|d| DVector::from_vec(space.project(d))).collect();
        let mean = betas.iter().fold(DVector::zeros(k), |a, b| a + b) / n.max(1) as f64;
        let mut cov = DMatrix::<f64>::zeros(k, k);
        for b in &betas {
            let d = b - &mean;
            cov += &d * d.transpose();
        }
        cov /= (n.max(2) - 1) as f64;
        space.prior_mean = mean.iter().copied().collect();
        space.prior_covariance = cov.iter().copied().collect::<Vec<_>>();
        space
    }

    /// Number of components K.
    pub fn len(&self) -> usize {
        self.components.len()
    }
    /// True when there are no components.
    pub fn is_empty(&self) -> bool {
        self.components.is_empty()
    }

    /// Coefficients `β` `[K]` of a data vector `[9T]` (orthogonal projection).
    pub fn project(&self, data: &[f64]) -> Vec<f64> {
        self.components.iter().map(|u| u.iter().zip(data).map(|(&a, &b)| a as f64 * b).sum()).collect()
    }

    /// Shape gradients `S_t(β)` `[T]`.
    pub fn shape(&self, beta: &[f64]) -> Vec<Matrix3<f64>> {
        let t_count = self.components.first().map_or(0, |c| c.len() / 9);
        // f32 accumulation vectorises; the components are stored as f32 anyway.
        let mut flat = vec![0.0f32; 9 * t_count];
        for (u, &b) in self.components.iter().zip(beta) {
            if b != 0.0 {
                let b = b as f32;
                for (x, &y) in flat.iter_mut().zip(u) {
                    *x += b * y;
                }
            }
        }
        flat.chunks_exact(9)
            .map(|m| Matrix3::from_fn(|r, c| m[3 * r + c] as f64 + if r == c { 1.0 } else { 0.0 }))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pca_reconstructs_its_training_data() {
        // Data in a 2-D subspace of R^18 (two triangles): kept exactly by 2 components.
        let a: Vec<f64> = (0..18).map(|i| (i as f64).sin()).collect();
        let b: Vec<f64> = (0..18).map(|i| (i as f64 * 0.3).cos()).collect();
        let data: Vec<Vec<f64>> =
            (0..6).map(|k| a.iter().zip(&b).map(|(x, y)| x * k as f64 + y * (3.0 - k as f64)).collect()).collect();
        let s = ShapeSpace::fit(&data, 0.999999, 10);
        assert_eq!(s.len(), 2);
        for d in &data {
            let beta = s.project(d);
            let back = shape_vector(&s.shape(&beta));
            for (x, y) in back.iter().zip(d) {
                assert!((x - y).abs() < 1e-5, "{x} vs {y}");
            }
        }
        assert!(s.shape(&[0.0, 0.0]).iter().all(|m| (m - Matrix3::identity()).norm() == 0.0));
    }
}
