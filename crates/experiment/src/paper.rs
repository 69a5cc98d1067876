//! The paper's simulation settings (SPEC §5, §6), which the paper's suites start from: they
//! are this workspace's reproduction of one paper, not a default of `sim` (whose
//! [`SimSettings::new`] holds for any plant).

use ppf::{ConstantPpf, ExponentialPpf, Funnel};
use sim::SimSettings;

/// SPEC §5's defaults ([`SimSettings::new`]: `dt = 1e-3` s, horizon 100 s, trace every
/// 0.01 s) with the PP-OTCP error funnel of SPEC §6 as the metrics funnel (`alpha = [0.2,
/// 0.25, 0.25, 0.25]`, `rho = (60π/180 − 3π/180) e^{−0.1t} + 3π/180`: the funnel the
/// quadratic-cost suites are measured by) and the loose reference barrier of SPEC §10
/// (`beta = 10`, `rho_r = rho_0` constant) as the pre-flight's reference funnel.
///
/// # Panics
/// Never: the constants are valid.
#[must_use]
pub fn sim_settings() -> SimSettings<4> {
    funnels().unwrap_or_else(|_| unreachable!("the paper's funnels are valid"))
}

fn funnels() -> ppf::Result<SimSettings<4>> {
    let metrics_funnel = Funnel::uniform([0.20, 0.25, 0.25, 0.25], ExponentialPpf::paper().into())?;
    let reference = Funnel::uniform([10.0; 4], ConstantPpf::new(control::PAPER_RHO_0)?.into())?;
    Ok(SimSettings::new()
        .with_metrics_funnel(Some(metrics_funnel))
        .with_preflight_reference_funnel(Some(reference)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The values the paper's suites ran with when these settings were `sim`'s.
    #[test]
    fn the_paper_settings_are_spec_5_with_the_pp_funnel_and_the_loose_barrier() {
        let s = sim_settings();
        assert_eq!(
            (s.dt, s.horizon, s.trace_period, s.divergence_limit),
            (1e-3, 100.0, 0.01, 1e8)
        );
        let rho_0 = 60.0 * std::f64::consts::PI / 180.0;
        let f = s.metrics_funnel.as_ref().expect("a metrics funnel");
        let at_0 = f.bounds(0.0);
        for (b, alpha) in at_0.iter().zip([0.20, 0.25, 0.25, 0.25]) {
            assert!((b - alpha * rho_0).abs() < 1e-15, "{b}");
        }
        let r = s
            .preflight_reference_funnel
            .as_ref()
            .expect("a reference funnel");
        for t in [0.0, 50.0] {
            assert!(r.bounds(t).iter().all(|b| (b - 10.0 * rho_0).abs() < 1e-14));
        }
        assert!(s.comparison_cost.is_none() && s.measurement_noise.is_none());
    }
}
