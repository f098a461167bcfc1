//! A symmetric positive definite sparse system, factored once (sparse Cholesky,
//! faer) and solved many times by back-substitution.

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Side};

/// A factored SPD matrix `N` (n × n): `solve` overwrites `B` (n × m) with `N⁻¹ B`.
#[derive(Debug)]
pub struct SpdSolver {
    n: usize,
    llt: faer::sparse::linalg::solvers::Llt<usize, f64>,
}

/// Why a system could not be factored.
#[derive(Debug, thiserror::Error)]
#[error("sparse Cholesky failed: {0}")]
pub struct FactorError(pub String);

impl SpdSolver {
    /// Factors the matrix given by `(row, col, value)` triplets (duplicates summed;
    /// both triangles may be given, only the lower one is read).
    pub fn new(n: usize, triplets: &[(usize, usize, f64)]) -> Result<Self, FactorError> {
        let lower: Vec<Triplet<usize, usize, f64>> =
            triplets.iter().filter(|t| t.0 >= t.1).map(|&(r, c, v)| Triplet::new(r, c, v)).collect();
        let m = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &lower)
            .map_err(|e| FactorError(format!("{e:?}")))?;
        let llt = m.sp_cholesky(Side::Lower).map_err(|e| FactorError(format!("{e:?}")))?;
        Ok(Self { n, llt })
    }

    /// Order of the system.
    pub fn order(&self) -> usize {
        self.n
    }

    /// Solves in place: `rhs` (n × m) becomes `N⁻¹ rhs`.
    pub fn solve(&self, rhs: &mut Mat<f64>) {
        self.llt.solve_in_place(rhs.as_mut());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_small_spd_system() {
        // N = [[4,1,0],[1,3,1],[0,1,2]], x = [1,2,3] → b = [6,10,8].
        let t = [(0, 0, 4.0), (1, 0, 1.0), (0, 1, 1.0), (1, 1, 3.0), (2, 1, 1.0), (1, 2, 1.0), (2, 2, 2.0)];
        let s = SpdSolver::new(3, &t).expect("spd");
        let mut b = Mat::from_fn(3, 1, |i, _| [6.0, 10.0, 8.0][i]);
        s.solve(&mut b);
        for (i, x) in [1.0, 2.0, 3.0].iter().enumerate() {
            assert!((b[(i, 0)] - x).abs() < 1e-12);
        }
    }
}
