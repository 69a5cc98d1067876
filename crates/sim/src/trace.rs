//! The recorded trace (SPEC §7 `trace.csv`): one row per trace period (10 ms).

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::write_bytes_atomic;

/// One row of the trace. Every number is finite (the simulator stops before writing a
/// non-finite row). Lengths: `x`, `xr`, `e`, `rho` have N entries, `u` M, `w` the number of
/// parameters (0 for a loop without parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceRow {
    /// Time (s).
    pub t: f64,
    /// Plant state `x`.
    pub x: Vec<f64>,
    /// Reference `x_r(t)`.
    pub xr: Vec<f64>,
    /// Tracking error `e = x − x_r`.
    pub e: Vec<f64>,
    /// `rho_i(t)` of the metrics funnel (the PP-OTCP PPF for every suite).
    pub rho: Vec<f64>,
    /// Plant input `u`: the applied input (within [`crate::SimSettings::input_limit`]).
    pub u: Vec<f64>,
    /// The loop's running cost `r(eta, mu, t)`; `None` where undefined (a fixed policy outside
    /// the funnel), written as an empty CSV field.
    pub theta: Option<f64>,
    /// Parameters `W`.
    pub w: Vec<f64>,
    /// Points stored in the buffer (0 without a buffer).
    pub buffer_stored: usize,
    /// Numerical rank of `B` (0 without a buffer).
    pub buffer_rank: usize,
    /// `σ_min(B)` (0 without a buffer or while it is empty).
    pub sigma_min: f64,
}

/// The CSV header for the given sizes:
/// `t,x1..xN,xr1..xrN,e1..eN,rho1..rhoN,u1..uM,theta,w1..wP,buffer_stored,buffer_rank,sigma_min`.
#[must_use]
pub fn trace_header(n: usize, m: usize, p: usize) -> String {
    let mut h = String::from("t");
    for (prefix, k) in [("x", n), ("xr", n), ("e", n), ("rho", n), ("u", m)] {
        for i in 1..=k {
            let _ = write!(h, ",{prefix}{i}");
        }
    }
    h.push_str(",theta");
    for i in 1..=p {
        let _ = write!(h, ",w{i}");
    }
    h.push_str(",buffer_stored,buffer_rank,sigma_min");
    h
}

fn push_num(s: &mut String, v: f64) {
    // Shortest round-trip representation: deterministic and exact.
    let _ = write!(s, ",{v}");
}

/// The trace as CSV text (header line, then one line per row; `\n` line ends), with the sizes
/// taken from the first row (an empty trace gets the header of no states, inputs or
/// parameters: use [`trace_csv_sized`] or [`crate::Run::trace_csv`] when the sizes are known).
///
/// # Errors
/// [`Error::DimensionMismatch`] if rows disagree in sizes; [`Error::InvalidSetting`] (named
/// `trace`) if a value is not finite (never produced by the simulator).
pub fn trace_csv(rows: &[TraceRow]) -> Result<String> {
    let (n, m, p) = rows
        .first()
        .map_or((0, 0, 0), |r| (r.x.len(), r.u.len(), r.w.len()));
    trace_csv_sized(rows, n, m, p)
}

/// The trace as CSV text for `n` states, `m` inputs and `p` parameters: the header of SPEC §7
/// even when there is no row (a run that ended at step 0).
///
/// # Errors
/// [`Error::DimensionMismatch`] if a row disagrees with the sizes; [`Error::InvalidSetting`]
/// (named `trace`) if a value is not finite (never produced by the simulator).
pub fn trace_csv_sized(rows: &[TraceRow], n: usize, m: usize, p: usize) -> Result<String> {
    let mut s = trace_header(n, m, p);
    s.push('\n');
    for (k, r) in rows.iter().enumerate() {
        for (what, len, expected) in [
            ("x", r.x.len(), n),
            ("xr", r.xr.len(), n),
            ("e", r.e.len(), n),
            ("rho", r.rho.len(), n),
            ("u", r.u.len(), m),
            ("w", r.w.len(), p),
        ] {
            if len != expected {
                return Err(Error::DimensionMismatch {
                    what: format!("trace row {} `{what}`", k + 1),
                    expected,
                    got: len,
                });
            }
        }
        let finite = std::iter::once(r.t)
            .chain(r.x.iter().copied())
            .chain(r.xr.iter().copied())
            .chain(r.e.iter().copied())
            .chain(r.rho.iter().copied())
            .chain(r.u.iter().copied())
            .chain(r.theta)
            .chain(r.w.iter().copied())
            .chain(std::iter::once(r.sigma_min))
            .find(|v| !v.is_finite());
        if let Some(v) = finite {
            return Err(crate::error::invalid(
                "trace",
                v,
                format!("row {} (t = {}) has a non-finite value", k + 1, r.t),
            ));
        }
        let _ = write!(s, "{}", r.t);
        for v in
            r.x.iter()
                .chain(&r.xr)
                .chain(&r.e)
                .chain(&r.rho)
                .chain(&r.u)
        {
            push_num(&mut s, *v);
        }
        s.push(',');
        if let Some(th) = r.theta {
            let _ = write!(s, "{th}");
        }
        for v in &r.w {
            push_num(&mut s, *v);
        }
        let _ = writeln!(s, ",{},{},{}", r.buffer_stored, r.buffer_rank, r.sigma_min);
    }
    Ok(s)
}

/// Writes the trace to `path` atomically (see [`crate::write_bytes_atomic`]).
///
/// # Errors
/// As [`trace_csv`] and [`crate::write_bytes_atomic`].
pub fn write_trace_csv(path: impl AsRef<Path>, rows: &[TraceRow]) -> Result<()> {
    let s = trace_csv(rows)?;
    write_bytes_atomic(path, s.as_bytes())
}
