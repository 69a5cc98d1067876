//! `SimSettings::without_trace` (for Monte Carlo studies that read only the metrics): no trace,
//! no buffer-status samples during the run, and every metric but the two taken from those
//! samples bit-identical to the traced run's, for a learning loop whose buffer fills during the run
//! (re-evaluated replay, SV-max recorder, identification, a funnel guard) on a plant
//! 20 % off its model, and for a fixed policy.

use crate::paper_settings;

use control::{
    ControllerSettings, Fixed, FunnelGuarded, GuardSettings, IdentificationSettings, Identified,
    ManipulatorController,
};
use dynamics::{LinearInParameters, Manipulator, ManipulatorParams};
use nalgebra::SVector;
use serde_json::Value;
use sim::simulate;

fn truth() -> Manipulator {
    let f = [1.2, 0.8, 1.15, 0.85, 1.2, 0.8, 1.1];
    let n = Manipulator::paper().parameters();
    ManipulatorParams::from_vector(&SVector::<f64, 7>::from_fn(|i, _| n[i] * f[i]))
        .validate()
        .expect("physical")
}

fn x0() -> SVector<f64, 4> {
    SVector::<f64, 4>::new(0.4, 1.1, 0.0, 0.0)
}

fn learned(horizon: f64, traced: bool) -> (sim::Run, control::IdentificationSummary) {
    let ctrl = ManipulatorController::paper(&ControllerSettings::pp()).expect("valid");
    let guarded = FunnelGuarded::new(ctrl, &GuardSettings::default()).expect("valid");
    let mut cl = Identified::new(
        guarded,
        &IdentificationSettings::default(),
        Some(truth().parameters()),
        0.01,
        horizon,
    )
    .expect("valid");
    let mut s = paper_settings::manipulator(horizon);
    if !traced {
        s = s.without_trace();
    }
    let run = simulate(&truth(), &mut cl, &x0(), &s, ()).expect("runs");
    (run, cl.summary())
}

/// The metrics as JSON without the two keys the buffer-status samples give.
fn sans_samples(m: &sim::Metrics) -> (Value, Value) {
    let mut v = serde_json::to_value(m).expect("serialises");
    let b = v["buffer"].as_object_mut().expect("a buffer");
    let taken = serde_json::json!([b.remove("full_rank_time_s"), b.remove("max_rank_bbt")]);
    (v, taken)
}

#[test]
fn a_learning_run_without_trace_has_the_same_metrics_bit_for_bit() {
    let (on, id_on) = learned(15.0, true);
    let (off, id_off) = learned(15.0, false);
    assert_eq!(on.metrics.status, sim::Status::Completed);
    // The buffer filled during the run (it changed at every stored point) and its rows are
    // re-evaluated: the traced run sampled its status often, from changing rows.
    let b = on.metrics.buffer.as_ref().expect("a buffer");
    assert_eq!(
        (b.stored, on.metrics.replay),
        (b.size, Some(critic::Replay::Reevaluated))
    );
    assert!(!on.trace.is_empty());
    assert!(off.trace.is_empty());
    let (m_on, s_on) = sans_samples(&on.metrics);
    let (m_off, s_off) = sans_samples(&off.metrics);
    // serde_json writes every f64 in its shortest round-trip form: equal text, equal bits.
    assert_eq!(m_on.to_string(), m_off.to_string());
    assert_eq!(on.metrics.final_weights.len(), 23);
    for (a, b) in on
        .metrics
        .final_weights
        .iter()
        .zip(&off.metrics.final_weights)
    {
        assert_eq!(a.to_bits(), b.to_bits());
    }
    assert_eq!(format!("{id_on:?}"), format!("{id_off:?}"));
    // What the samples give: with the trace, the largest rank seen at the trace instants
    // (and the first time of full rank, here never: the paper basis loses rank on this
    // reference, SPEC §12); without, no time and the end point's rank alone.
    let end_rank = off.metrics.buffer.as_ref().map(|b| b.rank_bbt as u64);
    assert!(s_on[1].as_u64() >= end_rank, "{s_on}");
    assert_eq!(s_off[0], Value::Null);
    assert_eq!(s_off[1].as_u64(), end_rank);
}

#[test]
fn a_fixed_policy_without_trace_has_the_same_metrics_bit_for_bit() {
    let run = |traced: bool| {
        let ctrl = ManipulatorController::paper(&ControllerSettings::pp()).expect("valid");
        let mut s = paper_settings::manipulator(5.0);
        if !traced {
            s = s.without_trace();
        }
        simulate(&truth(), &mut Fixed(ctrl), &x0(), &s, ()).expect("runs")
    };
    let (on, off) = (run(true), run(false));
    assert!(!on.trace.is_empty() && off.trace.is_empty());
    let j = |m: &sim::Metrics| serde_json::to_value(m).expect("serialises").to_string();
    assert_eq!(j(&on.metrics), j(&off.metrics));
}
