//! Pre-flight feasibility check of a signal against a funnel over a horizon (SPEC \[R2\]).

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::funnel::{finite_time, finite_vector};
use crate::{Error, Field, Funnel, Ppf, Result};

/// Largest number of grid intervals [`check_signal`] accepts (a guard against a `dt` so small
/// that the check would never end).
pub const MAX_GRID_INTERVALS: f64 = 1e8;

/// Width (s) below which [`check_signal`] stops bisecting a crossing.
pub const CROSSING_TIME_TOLERANCE: f64 = 1e-10;

/// Result of a pre-flight feasibility check.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Feasibility {
    /// The signal stays strictly inside the funnel on the horizon (at every sample).
    Feasible {
        /// `1 - max ratio` over the horizon (dimensionless, in `(0, 1]`).
        min_margin: f64,
        /// 1-based component where the margin is smallest.
        index: usize,
        /// Time (s) where the margin is smallest (a sample time, not refined).
        time: f64,
    },
    /// First instant the signal reaches the bound (ratio >= 1).
    Infeasible {
        /// 1-based component.
        index: usize,
        /// Time in seconds, refined to better than 1e-6 s by [`check_signal`]; a sample time
        /// for [`check_samples`].
        time: f64,
        /// `|s_i| / bound` at that time (`>= 1`: `time` is the first point found on or
        /// beyond the bound).
        ratio: f64,
    },
}

impl Feasibility {
    /// `true` for [`Feasibility::Feasible`].
    pub fn is_feasible(&self) -> bool {
        matches!(self, Feasibility::Feasible { .. })
    }
}

/// What one sample tells: the first crossing (0-based index) and the largest ratio.
struct Sample {
    crossing: Option<(usize, f64)>,
    max_ratio: f64,
    argmax: usize,
}

fn sample<const N: usize, P: Ppf + Clone>(
    funnel: &Funnel<N, P>,
    s: &SVector<f64, N>,
    t: f64,
) -> Result<Sample> {
    finite_vector("signal", s, t)?;
    let b = funnel.checked_bounds(t)?;
    let mut out = Sample {
        crossing: None,
        max_ratio: f64::NEG_INFINITY,
        argmax: 0,
    };
    for i0 in 0..N {
        let ratio = s[i0].abs() / b[i0];
        if out.crossing.is_none() && s[i0].abs() >= b[i0] {
            out.crossing = Some((i0, ratio));
        }
        if ratio > out.max_ratio {
            out.max_ratio = ratio;
            out.argmax = i0;
        }
    }
    Ok(out)
}

fn feasible(best: (f64, usize, f64)) -> Feasibility {
    Feasibility::Feasible {
        min_margin: 1.0 - best.0.max(0.0),
        index: best.1 + 1,
        time: best.2,
    }
}

fn horizon_parameter(field: Field, value: f64, reason: &'static str) -> Error {
    Error::InvalidParameter {
        name: field.to_string(),
        field,
        value,
        reason,
    }
}

/// Checks `signal(t)` against `funnel` on `[t0, t1]` (s): samples on the grid
/// `t0, t0 + dt, …, t1` (the last interval may be shorter), and refines the first crossing by
/// bisection to [`CROSSING_TIME_TOLERANCE`].
///
/// A crossing is `|s_i(t)| >= alpha_i rho_i(t)` for some `i`; when several components cross in
/// the same instant the smallest index is reported. An excursion shorter than `dt` that
/// starts and ends between two grid points can be missed: choose `dt` below the time scale of
/// the signal (e.g. 1 ms for the paper's reference).
///
/// ```
/// use nalgebra::Vector1;
/// use ppf::{check_signal, ConstantPpf, Feasibility, Funnel};
/// let f = Funnel::uniform([1.0], ConstantPpf::new(0.5)?)?;
/// match check_signal(&f, |t| Vector1::new(0.1 * t), 0.0, 10.0, 0.01)? {
///     Feasibility::Infeasible { index, time, .. } => {
///         assert_eq!(index, 1);
///         assert!((time - 5.0).abs() <= 1e-9);
///     }
///     other => panic!("{other:?}"),
/// }
/// # Ok::<(), ppf::Error>(())
/// ```
///
/// # Errors
/// [`Error::InvalidParameter`] named `t0`, `t1` or `dt` for a non-finite value, `t1 < t0`,
/// `dt <= 0`, or more than [`MAX_GRID_INTERVALS`] intervals; [`Error::NonFinite`] named
/// `signal` if the closure returns a non-finite component; [`Error::InvalidPpfValue`] for a
/// faulty PPF.
pub fn check_signal<const N: usize, P, S>(
    funnel: &Funnel<N, P>,
    signal: S,
    t0: f64,
    t1: f64,
    dt: f64,
) -> Result<Feasibility>
where
    P: Ppf + Clone,
    S: Fn(f64) -> SVector<f64, N>,
{
    for (name, v) in [("t0", t0), ("t1", t1), ("dt", dt)] {
        if !v.is_finite() {
            return Err(horizon_parameter(Field::key(name), v, "must be finite"));
        }
    }
    if t1 < t0 {
        return Err(horizon_parameter(Field::key("t1"), t1, "must be >= t0"));
    }
    if dt <= 0.0 {
        return Err(horizon_parameter(Field::key("dt"), dt, "must be > 0"));
    }
    let span = (t1 - t0) / dt;
    if !span.is_finite() || span > MAX_GRID_INTERVALS {
        return Err(horizon_parameter(
            Field::key("dt"),
            dt,
            "too small for the horizon: more than MAX_GRID_INTERVALS grid intervals",
        ));
    }
    // Number of intervals; a last interval shorter than 1e-9 dt is merged into the previous.
    // In range by the guard above, so the cast is exact.
    let n = (span - 1e-9).ceil().max(0.0) as u64;
    let grid = |k: u64| {
        if k >= n {
            t1
        } else {
            t0 + k as f64 * dt
        }
    };

    let mut best = (f64::NEG_INFINITY, 0, t0);
    let mut prev = t0;
    for k in 0..=n {
        let t = grid(k);
        let here = sample(funnel, &signal(t), t)?;
        if let Some((i0, ratio)) = here.crossing {
            if k == 0 {
                return Ok(Feasibility::Infeasible {
                    index: i0 + 1,
                    time: t,
                    ratio,
                });
            }
            return refine(funnel, &signal, prev, t, (i0, ratio));
        }
        if here.max_ratio > best.0 {
            best = (here.max_ratio, here.argmax, t);
        }
        prev = t;
    }
    Ok(feasible(best))
}

/// Bisection of `[lo, hi]`, inside at `lo`, crossed at `hi`.
fn refine<const N: usize, P, S>(
    funnel: &Funnel<N, P>,
    signal: &S,
    mut lo: f64,
    mut hi: f64,
    mut at_hi: (usize, f64),
) -> Result<Feasibility>
where
    P: Ppf + Clone,
    S: Fn(f64) -> SVector<f64, N>,
{
    // 200 halvings exhaust any f64 interval; the width test ends it long before.
    for _ in 0..200 {
        if hi - lo <= CROSSING_TIME_TOLERANCE {
            break;
        }
        let mid = lo + 0.5 * (hi - lo);
        if mid <= lo || mid >= hi {
            break;
        }
        match sample(funnel, &signal(mid), mid)?.crossing {
            Some(c) => {
                hi = mid;
                at_hi = c;
            }
            None => lo = mid,
        }
    }
    Ok(Feasibility::Infeasible {
        index: at_hi.0 + 1,
        time: hi,
        ratio: at_hi.1,
    })
}

/// Checks recorded samples `samples[k]` at `times[k]` (s, strictly increasing) against
/// `funnel`; returns the first sample on or outside the bound, or the smallest margin.
///
/// # Errors
/// [`Error::LengthMismatch`] if the slices differ in length; [`Error::InvalidParameter`]
/// named `times` for an empty horizon or `times[k]` (1-based) where the times stop
/// increasing; [`Error::NonFinite`] for a non-finite time (`t`) or sample (`signal`);
/// [`Error::InvalidPpfValue`] for a faulty PPF. All inputs are validated before scanning.
pub fn check_samples<const N: usize, P: Ppf + Clone>(
    funnel: &Funnel<N, P>,
    times: &[f64],
    samples: &[SVector<f64, N>],
) -> Result<Feasibility> {
    if times.len() != samples.len() {
        return Err(Error::LengthMismatch {
            times: times.len(),
            samples: samples.len(),
        });
    }
    if times.is_empty() {
        return Err(horizon_parameter(
            Field::key("times"),
            0.0,
            "at least one sample is required",
        ));
    }
    for (k, (&t, s)) in times.iter().zip(samples).enumerate() {
        finite_time(t)?;
        finite_vector("signal", s, t)?;
        if k > 0 && t <= times[k - 1] {
            return Err(horizon_parameter(
                Field::entry("times", k + 1),
                t,
                "sample times must be strictly increasing",
            ));
        }
    }
    let mut best = (f64::NEG_INFINITY, 0, times[0]);
    for (&t, s) in times.iter().zip(samples) {
        let here = sample(funnel, s, t)?;
        if let Some((i0, ratio)) = here.crossing {
            return Ok(Feasibility::Infeasible {
                index: i0 + 1,
                time: t,
                ratio,
            });
        }
        if here.max_ratio > best.0 {
            best = (here.max_ratio, here.argmax, t);
        }
    }
    Ok(feasible(best))
}
