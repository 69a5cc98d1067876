//! A sum of sinusoids per joint, `q_rj(t) = Σ_k a_jk sin(ω_jk t + φ_jk)`, with its velocity:
//! a reference that is not autonomous in `x_r` ([`Reference::rate`] uses the time).

use nalgebra::SVector;

use crate::error::{Error, Result};
use crate::system::Reference;

/// One sinusoidal term `a sin(ω t + φ)` of a joint reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sine {
    /// Amplitude `a` (rad for a revolute joint; any finite value, a negative one is a phase
    /// shift by π).
    pub amplitude: f64,
    /// Angular frequency `ω` (rad/s), finite and `≥ 0` (`0` is a constant offset `a sin φ`).
    pub frequency: f64,
    /// Phase `φ` (rad), finite.
    pub phase: f64,
}

impl Sine {
    /// `a sin(ω t + φ)`.
    #[must_use]
    pub fn new(amplitude: f64, frequency: f64, phase: f64) -> Self {
        Self {
            amplitude,
            frequency,
            phase,
        }
    }
}

/// A joint reference for a mechanical plant with state `x = [q; q̇]` (`N = 2 · joints`):
///
/// ```text
/// q_rj(t)  = Σ_k a_jk sin(ω_jk t + φ_jk)
/// q̇_rj(t)  = Σ_k a_jk ω_jk cos(ω_jk t + φ_jk)
/// q̈_rj(t)  = −Σ_k a_jk ω_jk² sin(ω_jk t + φ_jk)
/// x_r(t)   = [q_r(t); q̇_r(t)],    ẋ_r(t) = [q̇_r(t); q̈_r(t)]        (t in s)
/// ```
///
/// all in closed form (no matrix exponential, no integration). With two or more distinct
/// frequencies on a joint, `ẋ_r` is not a function of `x_r` alone (the generator would need
/// one oscillator per term), so its [`Reference::rate`] is the closed form at the time `t`
/// and it is **not autonomous**: it has no time-free generator `y(x_r)`.
///
/// What that means for the learned controller: the critic approximates `V(eta)` on
/// `eta = [e; x_r]`, but with this reference the future of `eta` is not determined by `eta`
/// (two times with the same `x_r` continue differently), so the exact value is `V(eta, t)` and
/// the critic learns a time-independent approximation of it, averaged over the phases the
/// buffer has seen. The HJB residual need not reach zero; the funnel guarantee does not rest on
/// it (it rests on the barrier cost), as with the time-varying prescribed-performance cost.
///
/// ```
/// use dynamics::{Reference, Sine, SumOfSines};
///
/// // One joint, two frequencies: q_r = 0.5 sin t + 0.2 sin(3 t).
/// let r = SumOfSines::<2>::new(vec![vec![Sine::new(0.5, 1.0, 0.0), Sine::new(0.2, 3.0, 0.0)]])?;
/// let t = 0.7_f64;
/// let x_r = r.x_r(t);
/// assert!((x_r[0] - (0.5 * t.sin() + 0.2 * (3.0 * t).sin())).abs() < 1e-15);
/// assert!((r.rate(t, &x_r)[0] - x_r[1]).abs() < 1e-15);
/// # Ok::<(), dynamics::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SumOfSines<const N: usize> {
    joints: Vec<Vec<Sine>>,
}

impl<const N: usize> SumOfSines<N> {
    /// Validated constructor: `joints[j]` is the list of terms of joint `j + 1`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`], named after the joint and term (1-based):
    /// - `N` (value `N`) when `N` is odd or zero (the state is `[q_r; q̇_r]`);
    /// - `joints` (value: the number given) unless there are `N / 2` joints;
    /// - `joint j terms` (value 0) for a joint with no term;
    /// - `joint j term k amplitude` / `frequency` / `phase` for a non-finite value, and
    ///   `frequency` for a negative one.
    pub fn new(joints: Vec<Vec<Sine>>) -> Result<Self> {
        if N == 0 || !N.is_multiple_of(2) {
            return Err(invalid(
                "N".into(),
                N as f64,
                "the state is [q_r; q̇_r]: N must be even and positive",
            ));
        }
        if joints.len() != N / 2 {
            return Err(invalid(
                "joints".into(),
                joints.len() as f64,
                "there must be N / 2 joints (one list of terms each)",
            ));
        }
        for (j, terms) in joints.iter().enumerate() {
            if terms.is_empty() {
                return Err(invalid(
                    format!("joint {} terms", j + 1),
                    0.0,
                    "each joint needs at least one term",
                ));
            }
            for (k, s) in terms.iter().enumerate() {
                let name = |field: &str| format!("joint {} term {} {field}", j + 1, k + 1);
                for (field, value) in [
                    ("amplitude", s.amplitude),
                    ("frequency", s.frequency),
                    ("phase", s.phase),
                ] {
                    if !value.is_finite() {
                        return Err(invalid(name(field), value, "must be finite"));
                    }
                }
                if s.frequency < 0.0 {
                    return Err(invalid(
                        name("frequency"),
                        s.frequency,
                        "angular frequency must be >= 0 rad/s (use the phase for the sign)",
                    ));
                }
            }
        }
        Ok(Self { joints })
    }

    /// The terms of each joint.
    #[must_use]
    pub fn joints(&self) -> &[Vec<Sine>] {
        &self.joints
    }

    /// `(q_r, q̇_r, q̈_r)` of joint `j` (0-based) at `t`.
    fn joint(&self, j: usize, t: f64) -> (f64, f64, f64) {
        let mut q = 0.0;
        let mut qd = 0.0;
        let mut qdd = 0.0;
        for s in &self.joints[j] {
            let (sn, cs) = (s.frequency * t + s.phase).sin_cos();
            q += s.amplitude * sn;
            qd += s.amplitude * s.frequency * cs;
            qdd -= s.amplitude * s.frequency * s.frequency * sn;
        }
        (q, qd, qdd)
    }
}

fn invalid(name: String, value: f64, reason: &'static str) -> Error {
    Error::InvalidParameter {
        name,
        value,
        reason,
    }
}

impl<const N: usize> Reference<N> for SumOfSines<N> {
    fn x_r(&self, t: f64) -> SVector<f64, N> {
        let n = N / 2;
        let mut x = SVector::<f64, N>::zeros();
        for j in 0..n {
            let (q, qd, _) = self.joint(j, t);
            x[j] = q;
            x[n + j] = qd;
        }
        x
    }

    /// `ẋ_r(t) = [q̇_r(t); q̈_r(t)]` in closed form (`x_r` unused).
    fn rate(&self, t: f64, _x_r: &SVector<f64, N>) -> SVector<f64, N> {
        let n = N / 2;
        let mut xd = SVector::<f64, N>::zeros();
        for j in 0..n {
            let (_, qd, qdd) = self.joint(j, t);
            xd[j] = qd;
            xd[n + j] = qdd;
        }
        xd
    }
}
