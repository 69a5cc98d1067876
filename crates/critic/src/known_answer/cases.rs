//! The linear problems of SPEC §8 as data: `etadot = A eta + B mu`, cost
//! `etaᵀ Q eta + muᵀ R mu` (for tracking, `eta = [e; x_r]`, `A = diag(A_e, H)`, `B = [B_e; 0]`,
//! `Q = diag(Q_e, 0)`).

use nalgebra::{DMatrix, SMatrix, SVector};

use crate::{CostUndefined, Problem};

/// A linear-quadratic problem in the critic's form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearProblem<const D: usize, const M: usize> {
    /// Drift matrix (D × D).
    pub a: SMatrix<f64, D, D>,
    /// Input matrix (D × M).
    pub b: SMatrix<f64, D, M>,
    /// State weight (D × D, PSD).
    pub q: SMatrix<f64, D, D>,
    /// Input weight (M × M, PD).
    pub r: SMatrix<f64, M, M>,
}

impl<const D: usize, const M: usize> Problem<D, M> for LinearProblem<D, M> {
    fn drift(&self, eta: &SVector<f64, D>, _t: f64) -> SVector<f64, D> {
        self.a * eta
    }
    fn input_matrix(&self, _eta: &SVector<f64, D>, _t: f64) -> SMatrix<f64, D, M> {
        self.b
    }
    fn running_cost(
        &self,
        eta: &SVector<f64, D>,
        mu: &SVector<f64, M>,
        _t: f64,
    ) -> Result<f64, CostUndefined> {
        Ok(eta.dot(&(self.q * eta)) + mu.dot(&(self.r * mu)))
    }
}

/// The F-16 short-period model of Vrabie et al. 2009 (SPEC §8): `A`, `B`, `Q = I`, `R = 1`.
#[must_use]
pub fn f16() -> LinearProblem<3, 1> {
    LinearProblem {
        a: SMatrix::<f64, 3, 3>::new(
            -1.01887, 0.90506, -0.00215, 0.82225, -1.07741, -0.17555, 0.0, 0.0, -1.0,
        ),
        b: SMatrix::<f64, 3, 1>::new(0.0, 0.0, 1.0),
        q: SMatrix::<f64, 3, 3>::identity(),
        r: SMatrix::<f64, 1, 1>::new(1.0),
    }
}

/// Tracking through the auxiliary transform (SPEC §8): plant `A = [[0, 1], [−1, −1]]`,
/// `B = [0, 1]ᵀ`, reference generator `H = [[0, 1], [−1, 0]]`, `Q = I` on `e`, `R = 1`.
/// The feedforward `nu = B⁺(H − A) x_r` is exact here (`(H − A) x_r = [0, x_r2]ᵀ ∈ range B`),
/// so `F(eta) = [A e; H x_r]`, `G = [B; 0]`.
#[must_use]
pub fn tracking() -> LinearProblem<4, 1> {
    let mut a = SMatrix::<f64, 4, 4>::zeros();
    a[(0, 1)] = 1.0;
    a[(1, 0)] = -1.0;
    a[(1, 1)] = -1.0;
    a[(2, 3)] = 1.0;
    a[(3, 2)] = -1.0;
    let mut q = SMatrix::<f64, 4, 4>::zeros();
    q[(0, 0)] = 1.0;
    q[(1, 1)] = 1.0;
    LinearProblem {
        a,
        b: SMatrix::<f64, 4, 1>::new(0.0, 1.0, 0.0, 0.0),
        q,
        r: SMatrix::<f64, 1, 1>::new(1.0),
    }
}

/// The regulation part `(A_e, B_e, Q_e, R)` whose CARE solution is the known value
/// (`n × n`, `n` = number of error coordinates).
#[must_use]
pub fn error_part<const D: usize, const M: usize>(
    p: &LinearProblem<D, M>,
    n: usize,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    (
        DMatrix::from_fn(n, n, |i, j| p.a[(i, j)]),
        DMatrix::from_fn(n, M, |i, j| p.b[(i, j)]),
        DMatrix::from_fn(n, n, |i, j| p.q[(i, j)]),
        DMatrix::from_fn(M, M, |i, j| p.r[(i, j)]),
    )
}
