//! Bounds on every size a user can type (issue 14 item 6): a scenario, a `--set` key, a sweep
//! plan. Each is checked before anything is allocated or written, with an error that names the
//! key, the value and the limit, instead of an allocation failure or a stack overflow (an abort
//! with no message).

/// Dotted segments of a `--set` / `--vary` key (the deepest scenario key has 6).
pub const MAX_KEY_SEGMENTS: usize = 32;
/// Characters of a `--set` / `--vary` key.
pub const MAX_KEY_LEN: usize = 512;
/// Runs of one sweep (grid points × Monte Carlo draws).
pub const MAX_RUNS: usize = 100_000;
/// Points of the experience buffer (`controller.buffer.capacity`): each offer computes
/// singular values of an `N × capacity` matrix.
pub const MAX_BUFFER_CAPACITY: usize = 10_000;
/// Features of a polynomial basis.
pub const MAX_FEATURES: usize = 1_000;
/// Exponent of one variable in a basis monomial.
pub const MAX_EXPONENT: u32 = 64;
/// The largest magnitude of a physical value that is squared or multiplied on the way (funnel
/// bounds, `R`, reference amplitudes): its square stays finite.
pub const MAX_MAGNITUDE: f64 = 1e150;
/// The largest magnitude of a plant (or model) parameter, in SI units: the manipulator's
/// inertia and friction parameters of the paper are of order 0.1 to 10.
pub const MAX_PLANT_PARAMETER: f64 = 1e6;
/// Memory the recorded metrics and trace of one run may take (bytes, estimated).
pub const MAX_RUN_BYTES: f64 = 4.0 * 1024.0 * 1024.0 * 1024.0;

/// Checks a `--set` / `--vary` key's size.
///
/// # Errors
/// A message naming the limit.
pub fn check_key(key: &str) -> Result<(), String> {
    if key.len() > MAX_KEY_LEN {
        return Err(format!(
            "the key is {} characters long; the limit is {MAX_KEY_LEN}",
            key.len()
        ));
    }
    let segments = key.split('.').count();
    if segments > MAX_KEY_SEGMENTS {
        return Err(format!(
            "the key has {segments} dotted segments; the limit is {MAX_KEY_SEGMENTS}"
        ));
    }
    Ok(())
}

/// Estimated bytes the simulator records for a run of `steps` steps, `rows` trace rows and
/// `n_w` weights: per step time, `|e|²`, `|Ẇ|` and `W` (the metrics of SPEC §7 use every
/// step); per row the trace's vectors.
#[must_use]
pub fn run_bytes(steps: f64, rows: f64, n_w: usize) -> f64 {
    #[allow(clippy::cast_precision_loss)]
    let n_w = n_w as f64;
    steps * 8.0 * (3.0 + n_w) + rows * (8.0 * (24.0 + n_w) + 6.0 * 24.0)
}

/// The number of runs of a sweep: the product of the `--vary` counts times the Monte Carlo
/// draws per point.
///
/// # Errors
/// A message naming the limit, also when the product overflows.
pub fn check_runs(counts: &[usize], per_point: usize) -> Result<usize, String> {
    let total = counts
        .iter()
        .try_fold(per_point, |acc, &n| acc.checked_mul(n))
        .filter(|t| *t <= MAX_RUNS);
    total.ok_or_else(|| {
        let shown: Vec<String> = counts
            .iter()
            .chain(std::iter::once(&per_point))
            .map(ToString::to_string)
            .collect();
        format!(
            "the sweep has {} runs (--vary counts x --monte-carlo draws); the limit is {MAX_RUNS} (vary fewer values, or split the study with --emit and a batch engine)",
            shown.join(" x ")
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_and_runs_are_bounded() {
        assert!(check_key("controller.cost.alpha.1").is_ok());
        let deep = vec!["a"; 20_000].join(".");
        let e = check_key(&deep).expect_err("too long");
        assert!(e.contains("limit is 512"), "{e}");
        let many = vec!["a"; 40].join(".");
        assert!(check_key(&many)
            .expect_err("too deep")
            .contains("limit is 32"));
        assert_eq!(check_runs(&[10, 10], 3), Ok(300));
        assert_eq!(check_runs(&[], 1), Ok(1));
        assert!(check_runs(&[1_000_000_000], 1).is_err());
        assert!(check_runs(&[usize::MAX, 2], 2).is_err(), "overflow");
        // 100 s at 1 ms with 23 weights: 100 000 steps x 8 B x 26 = 20.8 MB, and 10 001 rows
        // x (8 B x 47 + 6 x 24 B) = 5.2 MB.
        let b = run_bytes(1e5, 10_001.0, 23);
        assert!((b - 26_000_520.0).abs() < 1e-6, "{b}");
    }
}
