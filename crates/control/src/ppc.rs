//! Model-free prescribed performance control (SPEC §11, the `baseline-ppc` suite): the
//! low-complexity backstepping law of Bechlioulis and Rovithakis for
//! `M(q) q̈ + C(q, q̇) q̇ + F_d q̇ + F_s(q̇) = τ`. Elementwise, with `e_q = q − q_r`:
//!
//! ```text
//! ξ_q = e_q ⊘ (α_q ρ_q(t)),   ε_q = ln((1 + ξ_q) ⊘ (1 − ξ_q)),   r_q = 2 ⊘ (1 − ξ_q²)
//! v   = q̇_r − k1 ⊙ r_q ⊙ ε_q ⊘ (α_q ρ_q)                  (virtual velocity)
//! e_v = q̇ − v,   ξ_v = e_v ⊘ ρ_v(t),   ε_v, r_v alike
//! τ   = −k2 ⊙ r_v ⊙ ε_v ⊘ ρ_v
//! ```
//!
//! `r = dε/dξ`, so `r ε / b` is the gradient of `ε²/2` with respect to the error whose bound is
//! `b`. The law uses no model: no `M`, `C`, friction or feedforward, only the measured state,
//! the reference `q_r, q̇_r` and the two funnels. For any plant of this structure (`M`
//! symmetric positive definite and bounded, the other terms continuous) it keeps, in
//! continuous time and from a start inside both funnels, `|e_qi| < α_qi ρ_qi(t)` and
//! `|e_vi| < ρ_vi(t)` for all time, whatever the gains: the transformed errors `ε` stay
//! bounded because the control grows without bound as `|ξ| → 1`. It says nothing of the
//! velocity errors `e3, e4 = q̇ − q̇_r` of the paper's funnel (`e_q̇ = e_v + v − q̇_r`): the
//! suites judge it on that full-state funnel like every other controller.
//!
//! No clipping of `ξ` and no saturation of `τ` (public codes of this law do both, which voids
//! the guarantee): when a stage of the integrator puts `ξ` on or outside `(−1, 1)` the law is
//! undefined, and [`PpcLaw::torque`] says so as [`Error::ControlUndefined`] with the funnel,
//! the 1-based joint, the time, the value and the bound (the simulator ends the run there).
//!
//! # Defaults ([`PpcSettings::default`]) and why
//!
//! - **Position funnel** `α_q ρ_q(t)`: the paper's `α = [0.2, 0.25]` and `ρ` (60° → 3°,
//!   `l = 0.1` /s), i.e. exactly the judged funnel of `e1, e2`, so that the law's guarantee is
//!   the claim the suites check.
//! - **Velocity funnel** `ρ_v`: constant, `[0.25, 0.3]` rad/s. Each end of the run bounds it.
//!   *Early*: the arm starts at rest while the reference accelerates (`q̈_r(0) = [−2, −1]`
//!   rad/s²), and `e3 = e_v1 + (v1 − q̇_r1)` is judged against `0.25 ρ(0) = 0.26` rad/s; a wide
//!   `ρ_v` buys a large velocity lag with little torque, and `e3, e4` leave the judged funnel
//!   (measured, 100 s on the nominal plant with the default gains, the other joint at its
//!   default: `ρ_v1 = 0.35` keeps `e3` at a ratio of 0.89, `0.4` loses it at 4.8 s, `0.6` at
//!   0.14 s, `1.0` at 0.13 s; `ρ_v2 = 0.4` keeps `e4` at 0.83, `0.5` loses it at 3.8 s, `1.0`
//!   at 0.32 s). *Late*: the stiffness of the velocity loop is
//!   `λ(M⁻¹) k2 r_v² (1 + ξ_v ε_v) / ρ_v²`, and holding a torque `τ` costs at least
//!   `3.7 λ(M⁻¹) |τ| / ρ_v` (the minimum over `ξ_v`, near `ξ_v = 0.45`); for joint 2
//!   (`λ(M⁻¹) ≈ 6` nominal, ≈ 16 with `p1, p3` at +50 % and `p2` at −50 %) RK4 at `dt = 1e-3`
//!   (real-axis bound `2.785 / dt`) cannot follow once `ρ_v2` is near 0.1 rad/s: a funnel that
//!   shrinks like `ρ` (×20, from `[0.25, 0.3]`) has the law undefined at 17.1 s on the nominal
//!   plant (`e_v2` through its bound 0.067) and at 10.7 s on that heavy-light plant (all seven
//!   parameters off by ±50 %, bound 0.112), and a constant `ρ_v2 = 0.1` fails in the first
//!   millisecond (`e_v2(0) = 0.07` is at `ξ_v2 = 0.7` there); `ρ_v2 = 0.15` completes 100 s on
//!   both plants. No funnel shrinking like `ρ` satisfies both ends; a constant one between the
//!   limits does, and the defaults sit inside them with a margin on both sides.
//! - **Gains** `k1 = [0.01, 0.01]` rad²/s: `e_v(0) = k1 r_q ε_q / (α_q ρ_q(0)) = [−0.13, 0.07]`
//!   rad/s at the paper's start `[0.4, 1.1, 0, 0]`, well inside `ρ_v`; the position loop's rate
//!   `4 k1 / (α_q ρ_q)²` grows from 0.9 /s to 360 /s as the funnel closes, fast enough late
//!   that `e3 = ė1` stays small while `e_v` swings with the friction torque, slow enough for
//!   RK4. `k2 = [1.5, 0.4]` N·m·rad/s: near the torques each joint needs (`|τ1|` up to about
//!   20 N·m, `|τ2|` up to about 5 N·m) at `ξ_v ≈ 0.5`, where the stiffness above is smallest;
//!   the torque peak of the nominal run, 18.5 N·m at `t = 0`, is `k2 r_v ε_v / ρ_v` at
//!   `ξ_v1(0) = −0.52`.

use dynamics::{ControlAffine, Reference};
use nalgebra::{DVector, SVector, Vector2};
use ppf::{AnyPpf, Ppf, PpfSpec};
use serde::{Deserialize, Serialize};

use crate::controller::{Control, ControlLaw};
use crate::cost::RunningCost;
use crate::error::{invalid, Error, Result};
use crate::problem::TrackingProblem;

/// `(ε, r)` of a normalised error `ξ`: `ε = ln((1 + ξ)/(1 − ξ))` and
/// `r = dε/dξ = 2/(1 − ξ²)`; `None` unless `−1 < ξ < 1` (the law is undefined there, NaN
/// included).
///
/// ```
/// let (eps, r) = control::ppc_transform(0.5).ok_or("inside")?;
/// assert!((eps - 3f64.ln()).abs() < 1e-15 && (r - 8.0 / 3.0).abs() < 1e-15);
/// assert!(control::ppc_transform(1.0).is_none() && control::ppc_transform(f64::NAN).is_none());
/// # Ok::<(), &str>(())
/// ```
#[must_use]
pub fn ppc_transform(xi: f64) -> Option<(f64, f64)> {
    // `abs() < 1` is false for NaN. ln_1p(ξ) − ln_1p(−ξ) adds two terms of opposite sign (no
    // cancellation), is accurate near 0, where the log of the quotient loses digits, and odd
    // bit for bit; (1 − ξ)(1 + ξ) keeps the relative accuracy of 1 − ξ² near ±1.
    (xi.abs() < 1.0).then(|| (xi.ln_1p() - (-xi).ln_1p(), 2.0 / ((1.0 - xi) * (1.0 + xi))))
}

/// Settings of the PPC baseline (serde; every field has the default of the module docs).
/// Indices are joints: entry 1 is `q1` (its position error `e1`, its velocity error `e_v1`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpcSettings {
    /// Position funnel widths `α_q > 0`: `|e_qi| < α_qi ρ_qi(t)`. Default the paper's
    /// `[0.2, 0.25]`.
    pub alpha_q: [f64; 2],
    /// Position PPFs `ρ_q` (rad). Default the paper's `ρ` (60° → 3°, `l = 0.1` /s).
    pub rho_q: [PpfSpec; 2],
    /// Velocity funnel `ρ_v` (rad/s): `|e_vi| < ρ_vi(t)`. Default constant `[0.25, 0.3]`.
    pub rho_v: [PpfSpec; 2],
    /// Position gains `k1 > 0` (rad²/s). Default `[0.01, 0.01]`.
    pub k1: [f64; 2],
    /// Velocity gains `k2 > 0` (N·m·rad/s). Default `[1.5, 0.4]`.
    pub k2: [f64; 2],
}

impl Default for PpcSettings {
    fn default() -> Self {
        let rho_q = PpfSpec::Exponential {
            rho_0: crate::PAPER_RHO_0,
            rho_inf: crate::PAPER_RHO_INF,
            l: crate::PAPER_L,
        };
        Self {
            alpha_q: [0.2, 0.25],
            rho_q: [rho_q; 2],
            rho_v: [
                PpfSpec::Constant { rho: 0.25 },
                PpfSpec::Constant { rho: 0.3 },
            ],
            k1: [0.01; 2],
            k2: [1.5, 0.4],
        }
    }
}

impl PpcSettings {
    /// Checks every value and builds the law.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] naming `alpha_q[i]`, `k1[i]` or `k2[i]` (1-based) for a value
    /// that is not finite and `> 0`; [`Error::Ppf`] for an invalid PPF.
    pub fn validate(&self) -> Result<PpcLaw> {
        for (name, values) in [
            ("alpha_q", &self.alpha_q),
            ("k1", &self.k1),
            ("k2", &self.k2),
        ] {
            if let Some(i0) = values.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(invalid(
                    crate::Field::entry(name, i0 + 1),
                    values[i0],
                    "must be finite and > 0",
                ));
            }
        }
        Ok(PpcLaw {
            alpha_q: self.alpha_q,
            rho_q: [self.rho_q[0].build()?, self.rho_q[1].build()?],
            rho_v: [self.rho_v[0].build()?, self.rho_v[1].build()?],
            k1: self.k1,
            k2: self.k2,
        })
    }
}

/// The checked law of [`PpcSettings`] (see the module docs): `τ(t, x, x_r)`, nothing else.
#[derive(Debug, Clone, PartialEq)]
pub struct PpcLaw {
    alpha_q: [f64; 2],
    rho_q: [AnyPpf; 2],
    rho_v: [AnyPpf; 2],
    k1: [f64; 2],
    k2: [f64; 2],
}

impl PpcLaw {
    /// The position bound `α_qi ρ_qi(t)` of joint `i0` (0-based; rad).
    #[must_use]
    pub fn position_bound(&self, i0: usize, t: f64) -> f64 {
        self.alpha_q[i0] * self.rho_q[i0].value(t)
    }

    /// The velocity bound `ρ_vi(t)` of joint `i0` (0-based; rad/s).
    #[must_use]
    pub fn velocity_bound(&self, i0: usize, t: f64) -> f64 {
        self.rho_v[i0].value(t)
    }

    /// The virtual velocity `v` and the torque `τ` at time `t`, state `x = [q; q̇]` and
    /// reference `x_r = [q_r; q̇_r]`.
    ///
    /// # Errors
    /// [`Error::NonFinite`] (`state`) for a non-finite `x`; [`Error::ControlUndefined`] when
    /// `e_qi` or `e_vi` is on or outside its funnel (the law is undefined there).
    pub fn virtual_velocity_and_torque(
        &self,
        t: f64,
        x: &SVector<f64, 4>,
        x_r: &SVector<f64, 4>,
    ) -> Result<(Vector2<f64>, Vector2<f64>)> {
        if let Some(i0) = x.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                what: "state".into(),
                index: i0 + 1,
                time: t,
            });
        }
        let mut v = Vector2::zeros();
        let mut tau = Vector2::zeros();
        for i0 in 0..2 {
            let e = x[i0] - x_r[i0];
            let b = self.position_bound(i0, t);
            let (eps, r) = transformed("position error e_q", i0, t, e, b)?;
            v[i0] = x_r[2 + i0] - self.k1[i0] * r * eps / b;
        }
        for i0 in 0..2 {
            let e = x[2 + i0] - v[i0];
            let b = self.velocity_bound(i0, t);
            let (eps, r) = transformed("velocity error e_v", i0, t, e, b)?;
            tau[i0] = -self.k2[i0] * r * eps / b;
        }
        Ok((v, tau))
    }

    /// The torque `τ` (see [`virtual_velocity_and_torque`](Self::virtual_velocity_and_torque)).
    ///
    /// # Errors
    /// As [`virtual_velocity_and_torque`](Self::virtual_velocity_and_torque).
    pub fn torque(
        &self,
        t: f64,
        x: &SVector<f64, 4>,
        x_r: &SVector<f64, 4>,
    ) -> Result<Vector2<f64>> {
        Ok(self.virtual_velocity_and_torque(t, x, x_r)?.1)
    }
}

/// `(ε, r)` of `e / bound`, or the error naming the funnel, joint, time, value and bound.
fn transformed(what: &str, i0: usize, t: f64, e: f64, bound: f64) -> Result<(f64, f64)> {
    ppc_transform(e / bound).ok_or_else(|| Error::ControlUndefined {
        what: what.into(),
        index: i0 + 1,
        time: t,
        value: e,
        bound,
    })
}

/// The PPC law as a controller for a plant `S` (4 states `[q; q̇]`, 2 torques). The law never
/// looks at `S`: the [`TrackingProblem`] carries the reference, the model plant and the feedforward
/// `ν(x_r)` of the model, used only for the bookkeeping `μ = τ − ν` that the running cost (the
/// suites' PP cost) is evaluated with, as for every baseline. It does not learn, so a
/// violation of the judged funnel does not end its run; its own law's being undefined does.
#[derive(Debug, Clone)]
pub struct LowComplexityPpc<S, R> {
    problem: TrackingProblem<S, R, 4, 2, 8>,
    law: PpcLaw,
}

impl<S, R> LowComplexityPpc<S, R>
where
    S: ControlAffine<4, 2>,
    R: Reference<4>,
{
    /// Builds the loop, judged by `cost`.
    ///
    /// # Errors
    /// As [`PpcSettings::validate`] and [`TrackingProblem::new`].
    pub fn new(
        plant: S,
        reference: R,
        cost: RunningCost<4, 2>,
        settings: &PpcSettings,
    ) -> Result<Self> {
        Ok(Self {
            law: settings.validate()?,
            problem: TrackingProblem::new(plant, reference, cost)?,
        })
    }

    /// The law.
    pub fn law(&self) -> &PpcLaw {
        &self.law
    }

    /// The tracking problem (reference, plant, cost).
    pub fn problem(&self) -> &TrackingProblem<S, R, 4, 2, 8> {
        &self.problem
    }
}

impl<S, R> ControlLaw<4, 2> for LowComplexityPpc<S, R>
where
    S: ControlAffine<4, 2>,
    R: Reference<4>,
{
    fn parameter_count(&self) -> usize {
        0
    }
    fn initial_parameters(&self) -> DVector<f64> {
        DVector::zeros(0)
    }
    fn reference(&self, t: f64) -> SVector<f64, 4> {
        self.problem.reference().x_r(t)
    }
    fn control(&mut self, t: f64, x: &SVector<f64, 4>, _w: &DVector<f64>) -> Result<Control<2>> {
        let x_r = self.problem.reference().x_r(t);
        let tau = self.law.torque(t, x, &x_r)?;
        let nu = self.problem.feedforward(t, &x_r)?;
        crate::baselines::finite_control(
            Control {
                u: tau,
                mu: tau - nu,
                nu,
            },
            t,
        )
    }
    fn cost(&self) -> &RunningCost<4, 2> {
        self.problem.cost()
    }
    fn learns(&self) -> bool {
        false
    }
    /// No state besides `(t, x, w)`: the end-point rates are always reusable.
    fn evaluation_epoch(&self) -> Option<u64> {
        Some(0)
    }
}
