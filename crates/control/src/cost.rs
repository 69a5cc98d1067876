//! Running costs `r(eta, mu, t)` of the regulation problem (SPEC §2, §4).
//!
//! ```text
//! quadratic:              r = eᵀ Q e + muᵀ R mu
//! prescribed performance: r = P(eta, t) + muᵀ R mu,
//!   P(eta, t) = Σ_i −k_i ln_1p(−zeta_i²/alpha_i²) − h_i ln_1p(−delta_i²/beta_i²),
//!   zeta_i = e_i / rho_i(t),  delta_i = x_ri / rho_ri(t)   (rho_r its own PPF, [R2])
//! ```
//!
//! The cost is written in `mu` (the learned part of the input), not in `u = mu + nu`. Time
//! enters only through the PPFs: a point is costed at the time passed in (the RK4 stage time,
//! or a replayed point's recording time `t_l`, which the critic passes).

use nalgebra::{Cholesky, DMatrix, SMatrix, SVector};
use ppf::{BarrierPenalty, Funnel};

use crate::error::{invalid, Result};

/// The state part of a running cost.
#[derive(Debug, Clone, PartialEq)]
pub enum StateCost<const N: usize> {
    /// `eᵀ Q e` with `Q` symmetric positive semi-definite (N × N).
    Quadratic(SMatrix<f64, N, N>),
    /// The barrier penalty `P(eta, t)` (error funnel, optional reference barrier).
    Prescribed(BarrierPenalty<N>),
}

/// A validated running cost `r(eta, mu, t) = state(e, x_r, t) + muᵀ R mu`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunningCost<const N: usize, const M: usize> {
    state: StateCost<N>,
    r: SMatrix<f64, M, M>,
}

fn check_r<const M: usize>(r: &SMatrix<f64, M, M>) -> Result<()> {
    for (k, v) in r.iter().enumerate() {
        if !v.is_finite() {
            return Err(invalid(
                format!("r[{},{}]", k % M + 1, k / M + 1),
                *v,
                "entries must be finite",
            ));
        }
    }
    let asym = (r - r.transpose()).amax();
    if asym > 1e-12 * r.amax().max(1.0) {
        return Err(invalid("r", asym, "R must be symmetric"));
    }
    if Cholesky::new(*r).is_none() {
        return Err(invalid(
            "r",
            DMatrix::from_column_slice(M, M, r.as_slice())
                .symmetric_eigenvalues()
                .min(),
            "R must be positive definite",
        ));
    }
    Ok(())
}

impl<const N: usize, const M: usize> RunningCost<N, M> {
    /// `eᵀ Q e + muᵀ R mu`.
    ///
    /// # Errors
    /// [`crate::Error::InvalidSetting`] unless `Q` is finite, symmetric and positive
    /// semi-definite and `R` finite, symmetric and positive definite.
    pub fn quadratic(q: SMatrix<f64, N, N>, r: SMatrix<f64, M, M>) -> Result<Self> {
        for (k, v) in q.iter().enumerate() {
            if !v.is_finite() {
                return Err(invalid(
                    format!("q[{},{}]", k % N + 1, k / N + 1),
                    *v,
                    "entries must be finite",
                ));
            }
        }
        let asym = (q - q.transpose()).amax();
        if asym > 1e-12 * q.amax().max(1.0) {
            return Err(invalid("q", asym, "Q must be symmetric"));
        }
        let min_eig = DMatrix::from_column_slice(N, N, q.as_slice())
            .symmetric_eigenvalues()
            .min();
        if min_eig < -1e-12 * q.amax().max(1.0) {
            return Err(invalid("q", min_eig, "Q must be positive semi-definite"));
        }
        check_r(&r)?;
        Ok(Self {
            state: StateCost::Quadratic(q),
            r,
        })
    }

    /// `P(eta, t) + muᵀ R mu` with the given (already validated) barrier penalty.
    ///
    /// # Errors
    /// [`crate::Error::InvalidSetting`] unless `R` is finite, symmetric and positive definite.
    pub fn prescribed(penalty: BarrierPenalty<N>, r: SMatrix<f64, M, M>) -> Result<Self> {
        check_r(&r)?;
        Ok(Self {
            state: StateCost::Prescribed(penalty),
            r,
        })
    }

    /// The state part.
    #[must_use]
    pub fn state(&self) -> &StateCost<N> {
        &self.state
    }

    /// The input weight `R` (M × M).
    #[must_use]
    pub fn r(&self) -> &SMatrix<f64, M, M> {
        &self.r
    }

    /// Whether the cost depends on time (through `rho(t)`, `rho_r(t)`).
    #[must_use]
    pub fn is_time_varying(&self) -> bool {
        matches!(self.state, StateCost::Prescribed(_))
    }

    /// The error funnel (`alpha`, `rho`) of a prescribed-performance cost.
    #[must_use]
    pub fn error_funnel(&self) -> Option<&Funnel<N>> {
        match &self.state {
            StateCost::Prescribed(p) => Some(p.error_funnel()),
            StateCost::Quadratic(_) => None,
        }
    }

    /// The reference funnel (`beta`, `rho_r`) of a prescribed-performance cost, if it has one.
    #[must_use]
    pub fn reference_funnel(&self) -> Option<&Funnel<N>> {
        match &self.state {
            StateCost::Prescribed(p) => p.reference_funnel(),
            StateCost::Quadratic(_) => None,
        }
    }

    /// The cost's time dependence: `rho_i(t)` of the error funnel (`None` for a quadratic cost).
    #[must_use]
    pub fn rho(&self, t: f64) -> Option<SVector<f64, N>> {
        self.error_funnel().map(|f| SVector::from(f.rhos(t)))
    }

    /// The quadratic approximation `eᵀ Q(t) e` of the state cost's error part at `e = 0`
    /// (half its Hessian in `e`): `Q` itself for a quadratic cost; for the barrier penalty
    /// `Σ −k_i ln(1 − e_i² / (alpha_i rho_i(t))²) + (terms in x_r only)`, whose expansion
    /// `−ln(1 − s) = s + s²/2 + …` gives `Q(t) = diag(k_i / (alpha_i rho_i(t))²)`. The
    /// reference terms do not depend on `e` and do not enter.
    #[must_use]
    pub fn quadratic_approximation(&self, t: f64) -> SMatrix<f64, N, N> {
        match &self.state {
            StateCost::Quadratic(q) => *q,
            StateCost::Prescribed(p) => {
                let f = p.error_funnel();
                SMatrix::<f64, N, N>::from_fn(|i, j| {
                    if i == j {
                        let b = f.bound(i, t);
                        p.k()[i] / (b * b)
                    } else {
                        0.0
                    }
                })
            }
        }
    }

    /// The state cost `eᵀQe` or `P(eta, t)`.
    ///
    /// # Errors
    /// [`critic::CostUndefined`] when a barrier is crossed, with the 1-based index `i` for
    /// `e_i` and `N + i` for the reference component `x_ri`, or when an input is not finite.
    pub fn state_cost(
        &self,
        e: &SVector<f64, N>,
        x_r: &SVector<f64, N>,
        t: f64,
    ) -> std::result::Result<f64, critic::CostUndefined> {
        match &self.state {
            StateCost::Quadratic(q) => {
                let v = (e.transpose() * q * e)[0];
                if v.is_finite() {
                    Ok(v)
                } else {
                    Err(non_finite_cost(e, t))
                }
            }
            StateCost::Prescribed(p) => p.value(e, x_r, t).map_err(|err| undefined::<N>(&err, t)),
        }
    }

    /// `r(eta, mu, t) = state_cost(e, x_r, t) + muᵀ R mu`.
    ///
    /// # Errors
    /// As [`RunningCost::state_cost`].
    pub fn evaluate(
        &self,
        e: &SVector<f64, N>,
        x_r: &SVector<f64, N>,
        mu: &SVector<f64, M>,
        t: f64,
    ) -> std::result::Result<f64, critic::CostUndefined> {
        let v = self.state_cost(e, x_r, t)? + (mu.transpose() * self.r * mu)[0];
        if v.is_finite() {
            Ok(v)
        } else {
            Err(critic::CostUndefined {
                index: 0,
                time: t,
                value: v,
                bound: f64::INFINITY,
            })
        }
    }
}

fn non_finite_cost<const N: usize>(e: &SVector<f64, N>, t: f64) -> critic::CostUndefined {
    let i0 = e.iter().position(|v| !v.is_finite()).unwrap_or(0);
    critic::CostUndefined {
        index: i0 + 1,
        time: t,
        value: e[i0],
        bound: f64::INFINITY,
    }
}

/// Maps a `ppf` error to the critic's [`critic::CostUndefined`] (`e_i` → `i`, `x_ri` → `N + i`).
pub(crate) fn undefined<const N: usize>(err: &ppf::Error, t: f64) -> critic::CostUndefined {
    match *err {
        ppf::Error::BarrierViolated {
            index,
            time,
            value,
            bound,
        } => critic::CostUndefined {
            index,
            time,
            value,
            bound,
        },
        ppf::Error::ReferenceBarrierViolated {
            index,
            time,
            value,
            bound,
        } => critic::CostUndefined {
            index: N + index,
            time,
            value,
            bound,
        },
        ppf::Error::NonFinite {
            index, time, value, ..
        } => critic::CostUndefined {
            index,
            time,
            value,
            bound: f64::INFINITY,
        },
        _ => critic::CostUndefined {
            index: 0,
            time: t,
            value: f64::INFINITY,
            bound: f64::INFINITY,
        },
    }
}
