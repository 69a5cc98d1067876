//! The controller: one point evaluation (policy, and for a learner the critic's rates), the
//! `Schedule` recorder with the cached data of its stored points, and the two loops
//! (discrete [`Controller::step`], continuous [`Controller::rates`]).

use crate::error::{invalid, Error, Field, Quantity, Result};
use crate::model::{reference, reference_rate, state_cost};
use crate::settings::{Recorder, Replay, Settings, StepCheck};

/// Real-axis stability bound of classical RK4 (the host's `critic::RK4_REAL_STABILITY_BOUND`):
/// the step check of the continuous-time loop ([`Controller::check_step`]).
pub const RK4_REAL_STABILITY_BOUND: f64 = 2.785_293_563_405_282;

/// Real-axis stability bound of the explicit Euler step (`|1 - x| <= 1`): the step check of
/// [`Controller::step`] and [`Controller::update`].
pub const EULER_REAL_STABILITY_BOUND: f64 = 2.0;

/// Regressors with `|Y|` at or below this are never stored (the host's
/// `critic::MIN_REGRESSOR_NORM`).
const MIN_REGRESSOR_NORM: f64 = 1e-8;

/// The input at one point: `u = mu + nu`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Control {
    /// Plant input `u`.
    pub u: [f64; 2],
    /// Learned part `mu`.
    pub mu: [f64; 2],
    /// Feedforward `nu(x_r)`.
    pub nu: [f64; 2],
}

/// One evaluation of a learner at `(t, x, W)` ([`Controller::rates`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rates {
    /// The input.
    pub control: Control,
    /// The running cost `Theta = r(eta, mu, t)` (0 with learning off).
    pub theta: f64,
    /// `|Y|^2` of the current point (0 with learning off).
    pub y_norm2: f64,
}

/// Which exported weights a controller starts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// `W0` (the scenario's initial weights).
    Initial,
    /// The host run's final weights `W(T)`.
    Final,
}

/// The point `(t, x)` in the regulation coordinates: `eta`, the feedforward, the drift `F` and
/// `M(q)^-1` (the non-zero block of `G = [0; M^-1; 0]`).
struct Point {
    t: f64,
    eta: [f64; 8],
    nu: [f64; 2],
    drift: [f64; 8],
    minv: [[f64; 2]; 2],
}

/// The controller with up to `NF` basis features and `P` buffer slots. All storage is inline
/// (`core::mem::size_of::<Controller<NF, P>>()` bytes; no heap).
#[derive(Debug, Clone)]
pub struct Controller<const NF: usize, const P: usize> {
    s: Settings<NF>,
    learning: bool,
    r_inv: [[f64; 2]; 2],
    w: [f64; NF],
    wdot: [f64; NF],
    /// Index of the next recording instant `k * record_period`.
    next_record: u64,
    /// The schedule's next unused multiple of its period.
    schedule_next: i64,
    stored: usize,
    swaps: usize,
    slot_t: [f64; P],
    /// `c_l = J_l F_l`.
    slot_c: [[f64; NF]; P],
    /// `A_l = J_l G_l` (columns).
    slot_a: [[[f64; NF]; 2]; P],
    /// `q_l = r(eta_l, 0, t_l)`.
    slot_q: [f64; P],
    /// Power-iteration storage: the rows `Y_l` under the `W` of the last store, weights, and
    /// the warm-started vector.
    rows: [[f64; NF]; P],
    row_w: [f64; P],
    pow_v: [f64; NF],
    pow_u: [f64; NF],
    lambda_max: f64,
    /// Scratch: the Jacobian of the current point.
    jac: [[f64; 8]; NF],
    /// Scratch: the regressor of the current point.
    y: [f64; NF],
}

fn non_finite(what: Quantity, index: usize, time: f64) -> Error {
    Error::NonFinite { what, index, time }
}

fn dot<const NF: usize>(a: &[f64; NF], b: &[f64; NF], n: usize) -> f64 {
    let mut s = 0.0;
    for i in 0..n {
        s += a[i] * b[i];
    }
    s
}

impl<const NF: usize, const P: usize> Controller<NF, P> {
    /// Builds the controller from validated `settings`: learning on or off, weights from
    /// `start`.
    ///
    /// # Errors
    /// As [`Settings::validate`]; [`Error::Unsupported`] for more than `NF` features or,
    /// with learning on, more than `P` slots, the `Frozen` replay, or an SV-max recorder.
    pub fn new(settings: &Settings<NF>, learning: bool, start: Start) -> Result<Self> {
        settings.validate()?;
        let b = &settings.buffer;
        if learning {
            if b.capacity > P {
                return Err(Error::Unsupported {
                    field: Field::Capacity,
                    value: b.capacity as f64,
                });
            }
            if b.replay == Replay::Frozen {
                return Err(Error::Unsupported {
                    field: Field::Replay,
                    value: 0.0,
                });
            }
            match b.recorder {
                Recorder::Schedule { .. } => {}
                Recorder::SvMax { .. } => {
                    return Err(Error::Unsupported {
                        field: Field::Recorder,
                        value: 0.0,
                    })
                }
                Recorder::SvMaxRank { .. } => {
                    return Err(Error::Unsupported {
                        field: Field::Recorder,
                        value: 1.0,
                    })
                }
            }
        }
        let r = &settings.r;
        let det = r[0][0] * r[1][1] - r[0][1] * r[1][0];
        let r_inv = [
            [r[1][1] / det, -r[0][1] / det],
            [-r[1][0] / det, r[0][0] / det],
        ];
        let n = settings.basis.n;
        let w = match start {
            Start::Initial => settings.w0,
            Start::Final => settings.w_final,
        };
        let mut pow_v = [0.0; NF];
        for v in pow_v.iter_mut().take(n) {
            *v = 1.0 / libm::sqrt(n as f64);
        }
        Ok(Self {
            s: *settings,
            learning,
            r_inv,
            w,
            wdot: [0.0; NF],
            next_record: 0,
            schedule_next: 0,
            stored: 0,
            swaps: 0,
            slot_t: [0.0; P],
            slot_c: [[0.0; NF]; P],
            slot_a: [[[0.0; NF]; 2]; P],
            slot_q: [0.0; P],
            rows: [[0.0; NF]; P],
            row_w: [0.0; P],
            pow_v,
            pow_u: [0.0; NF],
            lambda_max: 0.0,
            jac: [[0.0; 8]; NF],
            y: [0.0; NF],
        })
    }

    /// The settings.
    #[must_use]
    pub fn settings(&self) -> &Settings<NF> {
        &self.s
    }

    /// Whether the weights learn.
    #[must_use]
    pub fn learning(&self) -> bool {
        self.learning
    }

    /// The current weights `W` (`n` entries).
    #[must_use]
    pub fn weights(&self) -> &[f64] {
        &self.w[..self.s.basis.n]
    }

    /// Replaces `W`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] (`Weights`) for a wrong length or a non-finite entry.
    pub fn set_weights(&mut self, w: &[f64]) -> Result<()> {
        let n = self.s.basis.n;
        if w.len() != n {
            return Err(invalid(Field::Weights(0), w.len() as f64, usize::MAX));
        }
        if let Some(k) = w.iter().position(|v| !v.is_finite()) {
            return Err(invalid(Field::Weights(k as u16), w[k], usize::MAX));
        }
        self.w[..n].copy_from_slice(w);
        Ok(())
    }

    /// Points stored in the buffer.
    #[must_use]
    pub fn stored(&self) -> usize {
        self.stored
    }

    /// Points replaced (sliding schedule).
    #[must_use]
    pub fn swaps(&self) -> usize {
        self.swaps
    }

    /// `lambda_max(S)` of the replayed term, refreshed at each store.
    #[must_use]
    pub fn replay_lambda_max(&self) -> f64 {
        self.lambda_max
    }

    fn point(&self, t: f64, x: &[f64; 4]) -> Result<Point> {
        if !t.is_finite() {
            return Err(non_finite(Quantity::Time, 0, t));
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(non_finite(Quantity::State, i + 1, t));
        }
        let plant = &self.s.plant;
        let x_r = reference(t);
        let y = reference_rate(&x_r);
        // nu = g+(x_r) (y - f(x_r)), g+ = [0, M(q_r)] (SPEC [R1]).
        let f_r = plant.f(&x_r);
        let m = plant.mass_matrix(x_r[1]);
        let d = [y[0] - f_r[0], y[1] - f_r[1], y[2] - f_r[2], y[3] - f_r[3]];
        let nu = [
            0.0 * d[0] + 0.0 * d[1] + m[0][0] * d[2] + m[0][1] * d[3],
            0.0 * d[0] + 0.0 * d[1] + m[1][0] * d[2] + m[1][1] * d[3],
        ];
        let mut eta = [0.0; 8];
        let mut x_eta = [0.0; 4];
        for i in 0..4 {
            eta[i] = x[i] - x_r[i];
            eta[4 + i] = x_r[i];
            x_eta[i] = eta[i] + x_r[i];
        }
        let f_x = plant.f(&x_eta);
        let minv = plant.mass_matrix_inverse(x_eta[1]);
        let gnu = [
            0.0,
            0.0,
            minv[0][0] * nu[0] + minv[0][1] * nu[1],
            minv[1][0] * nu[0] + minv[1][1] * nu[1],
        ];
        let mut drift = [0.0; 8];
        for i in 0..4 {
            drift[i] = (f_x[i] - y[i]) + gnu[i];
            drift[4 + i] = y[i];
        }
        Ok(Point {
            t,
            eta,
            nu,
            drift,
            minv,
        })
    }

    /// `mu = -1/2 R^-1 G^T J^T w` at the point whose Jacobian is in `self.jac`.
    fn policy(&self, p: &Point, w: &[f64; NF]) -> Result<[f64; 2]> {
        let n = self.s.basis.n;
        let mut grad = [0.0; 8];
        for (k, row) in self.jac.iter().enumerate().take(n) {
            for d in 0..8 {
                grad[d] += row[d] * w[k];
            }
        }
        // G^T grad: G's non-zero rows are 3, 4 (M^-1).
        let gt = [
            p.minv[0][0] * grad[2] + p.minv[1][0] * grad[3],
            p.minv[0][1] * grad[2] + p.minv[1][1] * grad[3],
        ];
        let ri = &self.r_inv;
        let mu = [
            -0.5 * (ri[0][0] * gt[0] + ri[0][1] * gt[1]),
            -0.5 * (ri[1][0] * gt[0] + ri[1][1] * gt[1]),
        ];
        if let Some(i) = mu.iter().position(|v| !v.is_finite()) {
            return Err(non_finite(Quantity::Policy, i + 1, p.t));
        }
        Ok(mu)
    }

    fn control_at(&mut self, p: &Point, w: &[f64; NF]) -> Result<Control> {
        self.s.basis.jacobian(&p.eta, &mut self.jac);
        let mu = self.policy(p, w)?;
        let u = [mu[0] + p.nu[0], mu[1] + p.nu[1]];
        if let Some(i) = u.iter().position(|v| !v.is_finite()) {
            return Err(non_finite(Quantity::Control, i + 1, p.t));
        }
        Ok(Control { u, mu, nu: p.nu })
    }

    fn mu_r_mu(&self, mu: &[f64; 2]) -> f64 {
        let r = &self.s.r;
        mu[0] * (r[0][0] * mu[0] + r[0][1] * mu[1]) + mu[1] * (r[1][0] * mu[0] + r[1][1] * mu[1])
    }

    fn weight(&self, y_norm2: f64) -> f64 {
        if self.s.law.normalise {
            let d = 1.0 + y_norm2;
            1.0 / (d * d)
        } else {
            1.0
        }
    }

    /// The current point's critic terms after [`Controller::control_at`]: `Y` into `self.y`,
    /// returns `(Theta, Bellman residual, |Y|^2)`.
    fn critic_at(&mut self, p: &Point, mu: &[f64; 2], w: &[f64; NF]) -> Result<(f64, f64, f64)> {
        let n = self.s.basis.n;
        let mut etadot = p.drift;
        etadot[2] += p.minv[0][0] * mu[0] + p.minv[0][1] * mu[1];
        etadot[3] += p.minv[1][0] * mu[0] + p.minv[1][1] * mu[1];
        let mut y2 = 0.0;
        for k in 0..n {
            let mut v = 0.0;
            for d in 0..8 {
                v += self.jac[k][d] * etadot[d];
            }
            self.y[k] = v;
            y2 += v * v;
        }
        if !y2.is_finite() {
            return Err(non_finite(Quantity::Regressor, 0, p.t));
        }
        let (e, x_r) = split(&p.eta);
        let theta = state_cost(&self.s.cost, &e, &x_r, p.t)? + self.mu_r_mu(mu);
        if !theta.is_finite() {
            return Err(non_finite(Quantity::Cost, 0, p.t));
        }
        let residual = theta + dot(w, &self.y, n);
        if !residual.is_finite() {
            return Err(non_finite(Quantity::Cost, 0, p.t));
        }
        Ok((theta, residual, y2))
    }

    /// `(mu_l, residual_l)` of stored slot `l` under `w` from its cached data.
    fn slot_eval(&self, l: usize, w: &[f64; NF]) -> Result<([f64; 2], f64)> {
        let n = self.s.basis.n;
        let t = self.slot_t[l];
        let wc = dot(&self.slot_c[l], w, n);
        let aw = [dot(&self.slot_a[l][0], w, n), dot(&self.slot_a[l][1], w, n)];
        let ri = &self.r_inv;
        let mu = [
            -0.5 * (ri[0][0] * aw[0] + ri[0][1] * aw[1]),
            -0.5 * (ri[1][0] * aw[0] + ri[1][1] * aw[1]),
        ];
        if mu.iter().any(|v| !v.is_finite()) {
            return Err(non_finite(Quantity::Policy, 0, t));
        }
        let theta = self.slot_q[l] + self.mu_r_mu(&mu);
        let residual = theta + (wc + (aw[0] * mu[0] + aw[1] * mu[1]));
        if !residual.is_finite() {
            return Err(non_finite(Quantity::Cost, 0, t));
        }
        Ok((mu, residual))
    }

    /// `Y_l = c_l + A_l mu_l` into `out`; returns `|Y_l|^2`.
    fn slot_row(&self, l: usize, mu: &[f64; 2], out: &mut [f64; NF]) -> Result<f64> {
        let n = self.s.basis.n;
        let mut y2 = 0.0;
        for i in 0..n {
            let v = self.slot_c[l][i] + mu[0] * self.slot_a[l][0][i] + mu[1] * self.slot_a[l][1][i];
            out[i] = v;
            y2 += v * v;
        }
        if y2.is_finite() {
            Ok(y2)
        } else {
            Err(non_finite(Quantity::Regressor, 0, self.slot_t[l]))
        }
    }

    /// `W_dot` at the point (after [`Controller::critic_at`]) into `self.wdot`.
    fn wdot_at(&mut self, t: f64, w: &[f64; NF], residual: f64, y2: f64) -> Result<()> {
        let n = self.s.basis.n;
        let law = self.s.law;
        let c = -law.k_c * self.weight(y2) * residual;
        let mut out = [0.0; NF];
        for i in 0..n {
            out[i] = self.y[i] * c;
        }
        if law.k_e > 0.0 {
            let mut row = [0.0; NF];
            for l in 0..self.stored {
                let (mu, residual_l) = self.slot_eval(l, w)?;
                let weight = if law.normalise {
                    self.weight(self.slot_row(l, &mu, &mut row)?)
                } else {
                    1.0
                };
                let kappa = -law.k_e * weight * residual_l;
                let (k1, k2) = (kappa * mu[0], kappa * mu[1]);
                for i in 0..n {
                    out[i] += kappa * self.slot_c[l][i]
                        + k1 * self.slot_a[l][0][i]
                        + k2 * self.slot_a[l][1][i];
                }
            }
        }
        if law.leakage > 0.0 {
            for i in 0..n {
                out[i] += -law.leakage * w[i];
                out[i] += law.leakage * self.s.w0[i];
            }
        }
        if libm::fabs(law.gamma - 1.0) > 0.0 {
            for v in out.iter_mut().take(n) {
                *v *= law.gamma;
            }
        }
        if let Some(i) = out[..n].iter().position(|v| !v.is_finite()) {
            return Err(non_finite(Quantity::Weights, i + 1, t));
        }
        self.wdot = out;
        Ok(())
    }

    /// The input `u = mu + nu` at `(t, x)` with the current weights (no side effects).
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite `t`, `x` or result.
    pub fn control(&mut self, t: f64, x: &[f64; 4]) -> Result<Control> {
        let p = self.point(t, x)?;
        let w = self.w;
        self.control_at(&p, &w)
    }

    /// The continuous-time rates at `(t, x)` with weights `w` (`n` entries): the input and,
    /// with learning on, `W_dot` into `wdot` (zeros with learning off). The buffer is used as
    /// it is ([`Controller::before_step`] changes it).
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] (`Weights`) for wrong lengths or a non-finite weight;
    /// [`Error::NonFinite`]; with learning on [`Error::BarrierCrossed`] where the cost is
    /// undefined.
    pub fn rates(&mut self, t: f64, x: &[f64; 4], w: &[f64], wdot: &mut [f64]) -> Result<Rates> {
        let wa = self.weights_in(w)?;
        let n = self.s.basis.n;
        if wdot.len() != n {
            return Err(invalid(Field::Weights(0), wdot.len() as f64, usize::MAX));
        }
        let p = self.point(t, x)?;
        let control = self.control_at(&p, &wa)?;
        if !self.learning {
            wdot.fill(0.0);
            return Ok(Rates {
                control,
                theta: 0.0,
                y_norm2: 0.0,
            });
        }
        let (theta, residual, y_norm2) = self.critic_at(&p, &control.mu, &wa)?;
        self.wdot_at(t, &wa, residual, y_norm2)?;
        wdot.copy_from_slice(&self.wdot[..n]);
        Ok(Rates {
            control,
            theta,
            y_norm2,
        })
    }

    fn weights_in(&self, w: &[f64]) -> Result<[f64; NF]> {
        let n = self.s.basis.n;
        if w.len() != n {
            return Err(invalid(Field::Weights(0), w.len() as f64, usize::MAX));
        }
        let mut wa = [0.0; NF];
        for (k, &v) in w.iter().enumerate() {
            if !v.is_finite() {
                return Err(invalid(Field::Weights(k as u16), v, usize::MAX));
            }
            wa[k] = v;
        }
        Ok(wa)
    }

    /// Called at the start of each step of the continuous-time loop with the step's `(t, x,
    /// w)`: the recorder is offered the point when a recording instant is due (the host's
    /// `ControlLaw::before_step`). A no-op with learning off.
    ///
    /// # Errors
    /// As [`Controller::rates`] at the offered point.
    pub fn before_step(&mut self, t: f64, x: &[f64; 4], w: &[f64]) -> Result<()> {
        if !self.learning {
            return Ok(());
        }
        let wa = self.weights_in(w)?;
        self.offer_if_due(t, x, &wa)
    }

    /// `dt` times the law's largest rate at a point with `|Y|^2 = y_norm2`:
    /// `dt gamma (k_c c |Y|^2 + k_e lambda_max(S) + sigma)` (the host's `Critic::check_step`).
    #[must_use]
    pub fn stiffness(&self, dt: f64, y_norm2: f64) -> f64 {
        let law = &self.s.law;
        let g = law.gamma;
        let current = dt * g * law.k_c * self.weight(y_norm2) * y_norm2;
        let mut replay = dt * g * law.k_e * self.lambda_max;
        if law.leakage > 0.0 {
            replay += dt * g * law.leakage;
        }
        current + replay
    }

    /// The step check against `bound` ([`RK4_REAL_STABILITY_BOUND`] for the continuous-time
    /// loop, [`EULER_REAL_STABILITY_BOUND`] for [`Controller::step`]), as set by the law's
    /// step check. A no-op with learning off.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] (`Dt`) for a non-finite or non-positive `dt`;
    /// [`Error::StepTooLarge`].
    pub fn check_step(&self, dt: f64, y_norm2: f64, bound: f64) -> Result<()> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(invalid(Field::Dt, dt, usize::MAX));
        }
        if !self.learning || self.s.law.step_check != StepCheck::Error {
            return Ok(());
        }
        let stiffness = self.stiffness(dt, y_norm2);
        if stiffness <= bound {
            Ok(())
        } else {
            Err(Error::StepTooLarge {
                dt,
                stiffness,
                bound,
            })
        }
    }

    /// One period of the discrete-time loop: the recorder's offer when due, the input at
    /// `(t, x)` with the current `W`, and (learning on) one explicit Euler step `W += dt
    /// W_dot(t, x, W)` after the step check against [`EULER_REAL_STABILITY_BOUND`]. Returns
    /// the input to apply until the next period. On an error `W` is unchanged.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] (`Dt`); as [`Controller::rates`]; [`Error::StepTooLarge`];
    /// [`Error::NonFinite`] (`Weights`) if `W` would become non-finite.
    pub fn step(&mut self, t: f64, x: &[f64; 4], dt: f64) -> Result<[f64; 2]> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(invalid(Field::Dt, dt, usize::MAX));
        }
        if !self.learning {
            return Ok(self.control(t, x)?.u);
        }
        let w = self.w;
        self.offer_if_due(t, x, &w)?;
        let p = self.point(t, x)?;
        let control = self.control_at(&p, &w)?;
        let (_, residual, y2) = self.critic_at(&p, &control.mu, &w)?;
        self.wdot_at(t, &w, residual, y2)?;
        self.check_step(dt, y2, EULER_REAL_STABILITY_BOUND)?;
        let n = self.s.basis.n;
        let mut next = w;
        for i in 0..n {
            next[i] = w[i] + dt * self.wdot[i];
            if !next[i].is_finite() {
                return Err(non_finite(Quantity::Weights, i + 1, t));
            }
        }
        self.w = next;
        Ok(control.u)
    }

    /// [`Controller::step`] without its input (the host's `control::Controller::update`).
    ///
    /// # Errors
    /// As [`Controller::step`].
    pub fn update(&mut self, t: f64, x: &[f64; 4], dt: f64) -> Result<()> {
        self.step(t, x, dt).map(|_| ())
    }

    /// Whether `t` is at or past the next recording instant (the host's rule, tolerance
    /// `1e-6 record_period`).
    fn record_due(&self, t: f64) -> bool {
        let period = self.s.buffer.record_period;
        let next = self.next_record as f64 * period;
        t >= next - 1e-6 * period && t >= self.s.buffer.record_start - 1e-6 * period
    }

    fn offer_if_due(&mut self, t: f64, x: &[f64; 4], w: &[f64; NF]) -> Result<()> {
        if !t.is_finite() {
            return Err(non_finite(Quantity::Time, 0, t));
        }
        if !self.record_due(t) {
            return Ok(());
        }
        let period = self.s.buffer.record_period;
        let k = libm::fmax(libm::floor((t + 1e-6 * period) / period), 0.0);
        self.next_record = (k as u64).saturating_add(1);
        self.offer(t, x, w)
    }

    /// The `Schedule` recorder (SPEC §4): the point is stored if `|Y| > 1e-8`, `t` is within
    /// half a record period of an unused multiple of the schedule's period, and the buffer is
    /// not full (sliding: then the oldest point is replaced).
    fn offer(&mut self, t: f64, x: &[f64; 4], w: &[f64; NF]) -> Result<()> {
        let p = self.point(t, x)?;
        let control = self.control_at(&p, w)?;
        let (_, _, y2) = self.critic_at(&p, &control.mu, w)?;
        if libm::sqrt(y2) <= MIN_REGRESSOR_NORM {
            return Ok(());
        }
        let Recorder::Schedule { period, sliding } = self.s.buffer.recorder else {
            return Ok(());
        };
        let cap = self.s.buffer.capacity;
        let full = self.stored >= cap;
        if full && !sliding {
            return Ok(());
        }
        let window = 0.5 * libm::fmin(self.s.buffer.record_period, period);
        let kf = libm::round(t / period);
        if libm::fabs(kf) >= 9.0e15 {
            return Ok(());
        }
        let k = kf as i64;
        if k < self.schedule_next || libm::fabs(t - kf * period) > window {
            return Ok(());
        }
        // The point's W-independent data: c = J F, A = J G, q = r(eta, 0, t) (self.jac holds
        // the point's Jacobian).
        let n = self.s.basis.n;
        let (mut c, mut a) = ([0.0; NF], [[0.0; NF]; 2]);
        for i in 0..n {
            let row = &self.jac[i];
            let mut v = 0.0;
            for d in 0..8 {
                v += row[d] * p.drift[d];
            }
            c[i] = v;
            a[0][i] = row[2] * p.minv[0][0] + row[3] * p.minv[1][0];
            a[1][i] = row[2] * p.minv[0][1] + row[3] * p.minv[1][1];
        }
        let (e, x_r) = split(&p.eta);
        let q = state_cost(&self.s.cost, &e, &x_r, t)?;
        let finite = c[..n]
            .iter()
            .chain(&a[0][..n])
            .chain(&a[1][..n])
            .all(|v| v.is_finite());
        if !finite {
            return Err(non_finite(Quantity::StoredPoint, 0, t));
        }
        self.schedule_next = k + 1;
        let l = if full {
            let l = self.swaps % cap;
            self.swaps += 1;
            l
        } else {
            self.stored += 1;
            self.stored - 1
        };
        self.slot_t[l] = t;
        self.slot_c[l] = c;
        self.slot_a[l] = a;
        self.slot_q[l] = q;
        self.refresh_lambda(l, w, y2)
    }

    /// `lambda_max(S)`, `S = sum_l c_l Y_l Y_l^T` over the stored rows under `w` (the new
    /// slot `changed` with the current point's `Y`), by the host's warm-started power
    /// iteration.
    fn refresh_lambda(&mut self, changed: usize, w: &[f64; NF], cand_y2: f64) -> Result<()> {
        let n = self.s.basis.n;
        let mut row = [0.0; NF];
        for l in 0..self.stored {
            if l == changed {
                self.rows[l] = self.y;
                self.row_w[l] = self.weight(cand_y2);
            } else {
                let (mu, _) = self.slot_eval(l, w)?;
                let y2 = self.slot_row(l, &mu, &mut row)?;
                self.rows[l] = row;
                self.row_w[l] = self.weight(y2);
            }
        }
        self.lambda_max = self.power_lambda_max(n);
        Ok(())
    }

    fn apply_s(&mut self, n: usize) {
        let mut u = [0.0; NF];
        for l in 0..self.stored {
            let s = dot(&self.rows[l], &self.pow_v, n) * self.row_w[l];
            for i in 0..n {
                u[i] += self.rows[l][i] * s;
            }
        }
        self.pow_u = u;
    }

    fn power_lambda_max(&mut self, n: usize) -> f64 {
        let uniform = 1.0 / libm::sqrt(n as f64);
        let norm = libm::sqrt(dot(&self.pow_v, &self.pow_v, n));
        if !norm.is_finite() || norm <= 0.0 {
            self.pow_v[..n].fill(uniform);
        } else {
            for v in self.pow_v.iter_mut().take(n) {
                *v /= norm;
            }
        }
        for it in 0..1000 {
            self.apply_s(n);
            let rho = dot(&self.pow_v, &self.pow_u, n);
            let un2 = dot(&self.pow_u, &self.pow_u, n);
            let un = libm::sqrt(un2);
            if !un.is_finite() || un <= 0.0 {
                if it == 0 {
                    self.pow_v[..n].fill(uniform);
                    continue;
                }
                return 0.0;
            }
            let res2 = libm::fmax(un2 - rho * rho, 0.0);
            let converged = res2 <= 1e-16 * rho * rho;
            for i in 0..n {
                self.pow_v[i] = self.pow_u[i] / un;
            }
            if converged {
                return rho + libm::sqrt(res2);
            }
        }
        self.apply_s(n);
        let rho = dot(&self.pow_v, &self.pow_u, n);
        let res2 = libm::fmax(dot(&self.pow_u, &self.pow_u, n) - rho * rho, 0.0);
        rho + libm::sqrt(res2)
    }
}

fn split(eta: &[f64; 8]) -> ([f64; 4], [f64; 4]) {
    (
        [eta[0], eta[1], eta[2], eta[3]],
        [eta[4], eta[5], eta[6], eta[7]],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's controller fits a 32 KiB RAM budget (docs/EMBEDDED.md lists the sizes).
    #[test]
    fn the_papers_controller_fits_in_32_kib() {
        let paper = core::mem::size_of::<Controller<23, 25>>();
        let settings = core::mem::size_of::<Settings<23>>();
        assert!(paper <= 32 * 1024, "{paper} bytes");
        assert!(settings < paper);
        // Printed for the docs: cargo test -p prescribed-embedded --lib -- --nocapture sizes
        #[cfg(feature = "std")]
        std::eprintln!("sizes: Controller<23, 25> {paper} B, Settings<23> {settings} B, Controller<40, 32> {} B", core::mem::size_of::<Controller<40, 32>>());
    }
}
