//! The references a scenario can name (`[reference]`): the paper's, one sinusoid per joint, or
//! a linear generator `xdot_r = H x_r`.
//!
//! `dynamics::Reference<4>` is autonomous in `x_r` (`xdot_r = y(x_r)`, SPEC \[R4\]): a generator
//! with states beyond `x_r` cannot be expressed. One sinusoid per joint can (`q̈_ri = −ω_i²
//! q_ri`); a *sum* of sinusoids of different frequencies per joint cannot (it needs one
//! oscillator state pair per frequency), so it is not offered; the general linear generator
//! `H` (4 × 4, closed form `expm(H t) x_r(0)`) is what the trait can express.

use dynamics::{LinearReference, PaperReference, Reference};
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// `[reference]` of a scenario file.
///
/// (`Paper {}` is a struct variant so that `deny_unknown_fields` rejects extra keys; serde
/// ignores them after a unit variant of an internally tagged enum.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ReferenceSpec {
    /// SPEC §3: `x_r(t) = [0.5 cos 2t, cos t, −sin 2t, −sin t]`.
    Paper {},
    /// `q_ri(t) = amplitude_i sin(omega_i t + phase_i)`, `q̇_ri` its derivative; generator
    /// `y(x_r) = [x_r3, x_r4, −omega_1² x_r1, −omega_2² x_r2]`.
    Sinusoids {
        /// Amplitudes (rad), one per joint.
        amplitude: Vec<f64>,
        /// Angular frequencies (rad/s), one per joint.
        omega: Vec<f64>,
        /// Phases (rad), one per joint.
        phase: Vec<f64>,
    },
    /// `xdot_r = H x_r`, `x_r(0) = x0`: `h` is 4 rows of 4 entries (1/s).
    Linear {
        /// Generator matrix, row-major.
        h: Vec<Vec<f64>>,
        /// `x_r(0)` (rad, rad, rad/s, rad/s).
        x0: Vec<f64>,
    },
}

impl Default for ReferenceSpec {
    fn default() -> Self {
        ReferenceSpec::Paper {}
    }
}

/// A validated reference of a scenario.
#[derive(Debug, Clone, PartialEq)]
pub enum ScenarioReference {
    /// The paper's, in closed form.
    Paper(PaperReference),
    /// One sinusoid per joint, in closed form.
    Sinusoids {
        /// Amplitudes (rad).
        amplitude: [f64; 2],
        /// Angular frequencies (rad/s).
        omega: [f64; 2],
        /// Phases (rad).
        phase: [f64; 2],
    },
    /// A linear generator.
    Linear(LinearReference<4>),
}

/// Why a reference spec is invalid: `(key below reference, message)`.
pub type SpecProblem = (String, String);

fn pair(key: &str, v: &[f64]) -> Result<[f64; 2], SpecProblem> {
    if v.len() != 2 {
        return Err((
            key.into(),
            format!("expected 2 entries (one per joint), got {}", v.len()),
        ));
    }
    if let Some(i0) = v.iter().position(|x| !x.is_finite()) {
        return Err((
            format!("{key}.{}", i0 + 1),
            format!("must be finite, got {:?}", v[i0]),
        ));
    }
    Ok([v[0], v[1]])
}

/// The reference's accelerations `amplitude_i omega_i²` (and the values themselves) stay
/// below `MAX_MAGNITUDE` (issue 14 item 11: an amplitude of 1e308 failed in the simulation as
/// a non-finite input naming no key).
fn check_sinusoids(a: [f64; 2], w: [f64; 2]) -> Result<(), SpecProblem> {
    use crate::limits::MAX_MAGNITUDE;
    for i0 in 0..2 {
        let scale = a[i0].abs() * w[i0].abs().max(1.0).powi(2);
        if scale.is_nan() || scale > MAX_MAGNITUDE {
            return Err((
                format!("amplitude.{}", i0 + 1),
                format!(
                    "amplitude x max(1, omega)^2 = {scale:e} for joint {}; the reference and its acceleration must stay below 1e150",
                    i0 + 1
                ),
            ));
        }
    }
    Ok(())
}

impl ReferenceSpec {
    /// Checks the spec and builds the reference. Shape errors are `Err(Ok(problem))`; errors
    /// of the `dynamics` constructor are `Err(Err(error))`.
    ///
    /// # Errors
    /// See above.
    pub fn build(&self) -> Result<ScenarioReference, Result<SpecProblem, dynamics::Error>> {
        match self {
            ReferenceSpec::Paper {} => Ok(ScenarioReference::Paper(PaperReference)),
            ReferenceSpec::Sinusoids {
                amplitude,
                omega,
                phase,
            } => {
                let (a, w) = (
                    pair("amplitude", amplitude).map_err(Ok)?,
                    pair("omega", omega).map_err(Ok)?,
                );
                check_sinusoids(a, w).map_err(Ok)?;
                Ok(ScenarioReference::Sinusoids {
                    amplitude: a,
                    omega: w,
                    phase: pair("phase", phase).map_err(Ok)?,
                })
            }
            ReferenceSpec::Linear { h, x0 } => {
                if h.len() != 4 {
                    return Err(Ok((
                        "h".into(),
                        format!("expected 4 rows, got {}", h.len()),
                    )));
                }
                if let Some(i0) = h.iter().position(|r| r.len() != 4) {
                    return Err(Ok((
                        format!("h.{}", i0 + 1),
                        format!("expected 4 entries, got {}", h[i0].len()),
                    )));
                }
                if x0.len() != 4 {
                    return Err(Ok((
                        "x0".into(),
                        format!("expected 4 entries, got {}", x0.len()),
                    )));
                }
                let big = |v: &f64| v.abs() > crate::limits::MAX_MAGNITUDE;
                if let Some((i0, j0)) = (0..16)
                    .map(|k| (k / 4, k % 4))
                    .find(|&(i, j)| big(&h[i][j]))
                {
                    return Err(Ok((
                        format!("h.{}.{}", i0 + 1, j0 + 1),
                        format!("{:e} is above 1e150", h[i0][j0]),
                    )));
                }
                if let Some(i0) = x0.iter().position(big) {
                    return Err(Ok((
                        format!("x0.{}", i0 + 1),
                        format!("{:e} is above 1e150", x0[i0]),
                    )));
                }
                let hm = SMatrix::<f64, 4, 4>::from_fn(|i, j| h[i][j]);
                LinearReference::new(hm, SVector::<f64, 4>::from_column_slice(x0))
                    .map(ScenarioReference::Linear)
                    .map_err(Err)
            }
        }
    }
}

impl Reference<4> for ScenarioReference {
    fn x_r(&self, t: f64) -> SVector<f64, 4> {
        match self {
            ScenarioReference::Paper(p) => p.x_r(t),
            ScenarioReference::Sinusoids {
                amplitude: a,
                omega: w,
                phase: p,
            } => {
                let (s1, c1) = (w[0] * t + p[0]).sin_cos();
                let (s2, c2) = (w[1] * t + p[1]).sin_cos();
                SVector::<f64, 4>::new(a[0] * s1, a[1] * s2, a[0] * w[0] * c1, a[1] * w[1] * c2)
            }
            ScenarioReference::Linear(l) => l.x_r(t),
        }
    }

    fn rate(&self, _t: f64, x_r: &SVector<f64, 4>) -> SVector<f64, 4> {
        match self {
            ScenarioReference::Paper(p) => p.y(x_r),
            ScenarioReference::Sinusoids { omega: w, .. } => {
                SVector::<f64, 4>::new(x_r[2], x_r[3], -w[0] * w[0] * x_r[0], -w[1] * w[1] * x_r[1])
            }
            ScenarioReference::Linear(l) => l.y(x_r),
        }
    }
}
