//! The tracking-to-regulation transform of SPEC §1 (paper §3).
//!
//! ```text
//! e = x − x_r,   eta = [e; x_r] ∈ R^{2N},   nu(x_r) = g⁺(x_r) (y(x_r) − f(x_r))   [R1]
//! etadot = F(eta) + G(eta) mu,   u = mu + nu
//! F(eta) = [ f(e + x_r) − y(x_r) + g(e + x_r) nu(x_r) ;  y(x_r) ]
//! G(eta) = [ g(e + x_r) ; 0 ]
//! ```
//!
//! `y(x_r)` is the reference's [`Reference::rate`]`(t, x_r)` at the time `t` of the point
//! (for a replayed buffer point, its recording time): `y(x_r)` itself for an autonomous
//! reference, the closed-form `xdot_r(t)` for one that is not ([`dynamics::SumOfSines`]); then
//! `F` depends on `t` as well as `eta`.
//!
//! `g⁺` is the plant's [`dynamics::ControlAffine::g_plus`]: the closed form where the plant
//! gives one (the manipulator: `[0, M(q)]`), the generic left inverse otherwise. `2N` cannot
//! be a const expression on stable Rust, so `D` is its own const generic and every constructor
//! checks `D == 2N` ([`crate::Error::DimensionMismatch`]).

use critic::CostUndefined;
use dynamics::{ControlAffine, Reference};
use nalgebra::{SMatrix, SVector};

use crate::cost::RunningCost;
use crate::error::{Error, Result};

/// Checks `D == 2 N` (the auxiliary state stacks `e` and `x_r`).
///
/// # Errors
/// [`Error::DimensionMismatch`] (`what = "D = dim eta"`).
pub fn check_eta_dim<const N: usize, const D: usize>() -> Result<()> {
    if D == 2 * N {
        Ok(())
    } else {
        Err(Error::DimensionMismatch {
            what: "D = dim eta (must be 2 N)".into(),
            field: None,
            expected: 2 * N,
            got: D,
        })
    }
}

/// `eta = [e; x_r]`. Callers guarantee `D == 2 N` (checked at construction).
#[must_use]
pub fn stack<const N: usize, const D: usize>(
    e: &SVector<f64, N>,
    x_r: &SVector<f64, N>,
) -> SVector<f64, D> {
    let mut eta = SVector::<f64, D>::zeros();
    eta.fixed_rows_mut::<N>(0).copy_from(e);
    eta.fixed_rows_mut::<N>(N).copy_from(x_r);
    eta
}

/// `(e, x_r)` from `eta`. Callers guarantee `D == 2 N`.
#[must_use]
pub fn split<const N: usize, const D: usize>(
    eta: &SVector<f64, D>,
) -> (SVector<f64, N>, SVector<f64, N>) {
    (
        eta.fixed_rows::<N>(0).into_owned(),
        eta.fixed_rows::<N>(N).into_owned(),
    )
}

/// The tracking problem as a regulation problem in `eta` (implements [`critic::Problem`]).
///
/// Type parameters, in the workspace's order: plant `S`, reference `R`; then `N` states, `M`
/// inputs, `D = 2N`.
#[derive(Debug, Clone)]
pub struct TrackingProblem<S, R, const N: usize, const M: usize, const D: usize> {
    plant: S,
    reference: R,
    cost: RunningCost<N, M>,
}

impl<S, R, const N: usize, const M: usize, const D: usize> TrackingProblem<S, R, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
{
    /// Builds the problem.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] unless `D == 2 N`; the plant's error if `g⁺(x_r(0))` does
    /// not exist (the feedforward would be undefined from the start).
    pub fn new(plant: S, reference: R, cost: RunningCost<N, M>) -> Result<Self> {
        check_eta_dim::<N, D>()?;
        let p = Self {
            plant,
            reference,
            cost,
        };
        p.feedforward(0.0, &p.reference.x_r(0.0))?;
        Ok(p)
    }

    /// The plant.
    pub fn plant(&self) -> &S {
        &self.plant
    }

    /// Replaces the plant model (e.g. by an identified one); the feedforward and `F`, `G`
    /// use it from the next evaluation on.
    pub fn set_plant(&mut self, plant: S) {
        self.plant = plant;
    }

    /// The reference.
    pub fn reference(&self) -> &R {
        &self.reference
    }

    /// The running cost.
    pub fn cost(&self) -> &RunningCost<N, M> {
        &self.cost
    }

    /// `eta = [x − x_r(t); x_r(t)]`.
    #[must_use]
    pub fn eta(&self, t: f64, x: &SVector<f64, N>) -> SVector<f64, D> {
        let x_r = self.reference.x_r(t);
        stack(&(x - x_r), &x_r)
    }

    /// The feedforward `nu(x_r) = g⁺(x_r)(y − f(x_r))` (M) at time `t` (s), `y` the
    /// reference's [`Reference::rate`]`(t, x_r)`, which keeps the plant on the reference:
    /// `f(x_r) + g(x_r) nu = y` whenever `y − f(x_r)` is in the range of `g(x_r)`.
    ///
    /// # Errors
    /// [`Error::Dynamics`] when `g(x_r)` has no left inverse.
    pub fn feedforward(&self, t: f64, x_r: &SVector<f64, N>) -> Result<SVector<f64, M>> {
        self.feedforward_with(x_r, &self.reference.rate(t, x_r))
    }

    /// [`TrackingProblem::feedforward`] with `y = y(x_r)` already evaluated.
    fn feedforward_with(
        &self,
        x_r: &SVector<f64, N>,
        y: &SVector<f64, N>,
    ) -> Result<SVector<f64, M>> {
        let g_plus = self.plant.g_plus(x_r)?;
        Ok(g_plus * (y - self.plant.f(x_r)))
    }

    /// `F(eta)` (D) at time `t` (s), with the feedforward's error reported.
    ///
    /// # Errors
    /// As [`TrackingProblem::feedforward`].
    pub fn drift_checked(&self, eta: &SVector<f64, D>, t: f64) -> Result<SVector<f64, D>> {
        let (e, x_r) = split::<N, D>(eta);
        let x = e + x_r;
        let y = self.reference.rate(t, &x_r);
        let nu = self.feedforward_with(&x_r, &y)?;
        Ok(drift_from(&self.plant.f(&x), &y, &self.plant.g(&x), &nu))
    }

    /// `G(eta) = [g(e + x_r); 0]` (D × M).
    #[must_use]
    pub fn input(&self, eta: &SVector<f64, D>) -> SMatrix<f64, D, M> {
        let (e, x_r) = split::<N, D>(eta);
        input_from(&self.plant.g(&(e + x_r)))
    }

    /// Every quantity of the closed loop at one point `(t, x)`, each plant and reference
    /// function evaluated once: `x_r(t)`, `eta`, `y = rate(t, x_r)`, `nu(x_r)` (one `f(x_r)`, one
    /// `g⁺(x_r)`), and `f`, `g` at `x' = e + x_r` (the point `F(eta)`, `G(eta)` see), shared by
    /// `F(eta)`, `G(eta)` and — when `x'` is `x` to the bit, as it is whenever `x − x_r` is
    /// exact — the plant rate. The result implements [`critic::Problem`]: at its own `eta` it
    /// returns the stored `F`, `G` (bit-identical to [`TrackingProblem::drift_checked`] and
    /// [`TrackingProblem::input`], which compute the same expressions), elsewhere (stored
    /// points) it delegates to the problem. No heap allocation.
    ///
    /// # Errors
    /// As [`TrackingProblem::feedforward`].
    pub fn point(&self, t: f64, x: &SVector<f64, N>) -> Result<Point<'_, S, R, N, M, D>> {
        let at = self.reference_at(t)?;
        Ok(self.point_from(&at, x))
    }

    /// What a point at time `t` takes from the reference and the model alone: `x_r(t)`,
    /// `y = rate(t, x_r)` and `nu(x_r)`; [`TrackingProblem::point_from`] completes it for a
    /// state. RK4's two middle stages share their time, so a caller that keeps this (and
    /// drops it when the model changes) evaluates the reference and the feedforward once for
    /// both.
    ///
    /// # Errors
    /// As [`TrackingProblem::feedforward`].
    pub fn reference_at(&self, t: f64) -> Result<ReferenceAt<N, M>> {
        let x_r = self.reference.x_r(t);
        let y = self.reference.rate(t, &x_r);
        let nu = self.feedforward_with(&x_r, &y)?;
        Ok(ReferenceAt { t, x_r, y, nu })
    }

    /// [`TrackingProblem::point`] at `(at.t, x)` from the reference part `at` (which must be
    /// [`TrackingProblem::reference_at`] of this problem and model at `at.t`): the same values,
    /// to the bit.
    #[must_use]
    pub fn point_from(
        &self,
        at: &ReferenceAt<N, M>,
        x: &SVector<f64, N>,
    ) -> Point<'_, S, R, N, M, D> {
        let ReferenceAt { x_r, y, nu, .. } = *at;
        let e = x - x_r;
        let eta = stack::<N, D>(&e, &x_r);
        let x_eta = e + x_r;
        let (f_x, g_x) = self.plant.f_and_g(&x_eta);
        let x_exact = x_eta
            .iter()
            .zip(x.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits());
        Point {
            problem: self,
            x: *x,
            x_r,
            eta,
            nu,
            drift: drift_from(&f_x, &y, &g_x, &nu),
            input: input_from(&g_x),
            f_x,
            g_x,
            x_exact,
        }
    }

    /// The running cost at `eta` (split into `e`, `x_r`), time `t`.
    ///
    /// # Errors
    /// See [`RunningCost::evaluate`].
    pub fn cost_at(
        &self,
        eta: &SVector<f64, D>,
        mu: &SVector<f64, M>,
        t: f64,
    ) -> std::result::Result<f64, CostUndefined> {
        let (e, x_r) = split::<N, D>(eta);
        self.cost.evaluate(&e, &x_r, mu, t)
    }
}

/// `F(eta) = [f(x') − y + g(x') nu; y]` from its parts (one expression for every caller, so
/// that all of them agree to the bit).
fn drift_from<const N: usize, const M: usize, const D: usize>(
    f_x: &SVector<f64, N>,
    y: &SVector<f64, N>,
    g_x: &SMatrix<f64, N, M>,
    nu: &SVector<f64, M>,
) -> SVector<f64, D> {
    let de = f_x - y + g_x * nu;
    stack(&de, y)
}

/// `G(eta) = [g(x'); 0]` from `g(x')`.
fn input_from<const N: usize, const M: usize, const D: usize>(
    g_x: &SMatrix<f64, N, M>,
) -> SMatrix<f64, D, M> {
    let mut gm = SMatrix::<f64, D, M>::zeros();
    gm.fixed_view_mut::<N, M>(0, 0).copy_from(g_x);
    gm
}

/// Whether `a` and `b` are the same vector to the bit.
fn same_bits<const D: usize>(a: &SVector<f64, D>, b: &SVector<f64, D>) -> bool {
    a.iter()
        .zip(b.iter())
        .all(|(p, q)| p.to_bits() == q.to_bits())
}

/// The reference and feedforward at one time ([`TrackingProblem::reference_at`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceAt<const N: usize, const M: usize> {
    /// The time (s).
    pub t: f64,
    /// `x_r(t)`.
    pub x_r: SVector<f64, N>,
    /// `y = rate(t, x_r)`.
    pub y: SVector<f64, N>,
    /// `nu = g⁺(x_r) (y − f(x_r))`.
    pub nu: SVector<f64, M>,
}

/// The tracking problem evaluated at one point `(t, x)` ([`TrackingProblem::point`]).
#[derive(Debug, Clone)]
pub struct Point<'a, S, R, const N: usize, const M: usize, const D: usize> {
    problem: &'a TrackingProblem<S, R, N, M, D>,
    x: SVector<f64, N>,
    x_r: SVector<f64, N>,
    eta: SVector<f64, D>,
    nu: SVector<f64, M>,
    drift: SVector<f64, D>,
    input: SMatrix<f64, D, M>,
    f_x: SVector<f64, N>,
    g_x: SMatrix<f64, N, M>,
    x_exact: bool,
}

impl<S, R, const N: usize, const M: usize, const D: usize> Point<'_, S, R, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
{
    /// `x_r(t)`.
    #[must_use]
    pub fn x_r(&self) -> &SVector<f64, N> {
        &self.x_r
    }

    /// `eta = [x − x_r; x_r]`.
    #[must_use]
    pub fn eta(&self) -> &SVector<f64, D> {
        &self.eta
    }

    /// The feedforward `nu(x_r)`.
    #[must_use]
    pub fn nu(&self) -> &SVector<f64, M> {
        &self.nu
    }

    /// `f(x)`, `g(x)` of the model at the point's `x`, when they were evaluated there exactly
    /// (`x' = e + x_r` is `x` to the bit).
    #[must_use]
    pub(crate) fn model_at_x(&self) -> Option<(SVector<f64, N>, SMatrix<f64, N, M>)> {
        self.x_exact.then_some((self.f_x, self.g_x))
    }

    /// The plant rate `f(x) + g(x) u` at the point's `x`: from the shared `f`, `g` when
    /// `x' = e + x_r` is `x` to the bit, otherwise the plant's
    /// [`xdot`](dynamics::ControlAffine::xdot).
    #[must_use]
    pub fn plant_rate(&self, u: &SVector<f64, M>) -> SVector<f64, N> {
        if self.x_exact {
            self.f_x + self.g_x * u
        } else {
            self.problem.plant.xdot(&self.x, u)
        }
    }
}

impl<S, R, const N: usize, const M: usize, const D: usize> critic::Problem<D, M>
    for Point<'_, S, R, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
{
    fn drift(&self, eta: &SVector<f64, D>, t: f64) -> SVector<f64, D> {
        if same_bits(eta, &self.eta) {
            self.drift
        } else {
            critic::Problem::drift(self.problem, eta, t)
        }
    }

    fn input_matrix(&self, eta: &SVector<f64, D>, _t: f64) -> SMatrix<f64, D, M> {
        if same_bits(eta, &self.eta) {
            self.input
        } else {
            self.problem.input(eta)
        }
    }

    fn running_cost(
        &self,
        eta: &SVector<f64, D>,
        mu: &SVector<f64, M>,
        t: f64,
    ) -> std::result::Result<f64, CostUndefined> {
        self.problem.cost_at(eta, mu, t)
    }
}

impl<S, R, const N: usize, const M: usize, const D: usize> critic::Problem<D, M>
    for TrackingProblem<S, R, N, M, D>
where
    S: ControlAffine<N, M>,
    R: Reference<N>,
{
    /// `F(eta)`. The trait cannot return an error: where the feedforward is undefined (no left
    /// inverse of `g(x_r)`), every component is NaN, which the critic reports as non-finite.
    fn drift(&self, eta: &SVector<f64, D>, t: f64) -> SVector<f64, D> {
        self.drift_checked(eta, t)
            .unwrap_or_else(|_| SVector::from_element(f64::NAN))
    }

    fn input_matrix(&self, eta: &SVector<f64, D>, _t: f64) -> SMatrix<f64, D, M> {
        self.input(eta)
    }

    fn running_cost(
        &self,
        eta: &SVector<f64, D>,
        mu: &SVector<f64, M>,
        t: f64,
    ) -> std::result::Result<f64, CostUndefined> {
        self.cost_at(eta, mu, t)
    }
}
