//! Integral concurrent learning (SPEC §11) against known answers: on a true plant whose seven
//! parameters are off the model's, driven along the paper's reference, the estimate reaches
//! the TRUE parameters; with no excitation it keeps the prior and the stack says why.

use control::{IclEstimator, IclSample, IdentificationSettings};
use dynamics::{
    ControlAffine, LinearInParameters, Manipulator, ManipulatorParams, PaperReference, Reference,
};
use nalgebra::{SVector, Vector2};

type X = SVector<f64, 4>;

fn off_plant(factors: [f64; 7]) -> Manipulator {
    let nominal = Manipulator::paper().parameters();
    let theta = SVector::<f64, 7>::from_fn(|i, _| nominal[i] * factors[i]);
    ManipulatorParams::from_vector(&theta)
        .validate()
        .expect("physical")
}

/// Computed torque with PD on the MODEL (nominal), applied to `truth`.
fn torque(model: &Manipulator, t: f64, x: &X) -> Vector2<f64> {
    let xr = PaperReference.x_r(t);
    let y = PaperReference.y(&xr);
    let q = Vector2::new(x[0], x[1]);
    let qd = Vector2::new(x[2], x[3]);
    let e = q - Vector2::new(xr[0], xr[1]);
    let ed = qd - Vector2::new(xr[2], xr[3]);
    let v = Vector2::new(y[2], y[3]) - ed * 10.0 - e * 25.0;
    model.inverse_dynamics(&q, &qd, &v)
}

/// RK4 with the input evaluated per stage; the estimator gets both ends of every step.
fn run(
    truth: &Manipulator,
    model: &Manipulator,
    est: &mut IclEstimator<2, 7>,
    t_end: f64,
    drive: bool,
) -> f64 {
    let h = 1e-3;
    let mut x = if drive {
        X::new(0.4, 1.1, 0.0, 0.0)
    } else {
        X::zeros()
    };
    let tau = |t: f64, x: &X| {
        if drive {
            torque(model, t, x)
        } else {
            Vector2::zeros()
        }
    };
    let steps = (t_end / h).round() as usize;
    let mut time_to_1pct = f64::NAN;
    for k in 0..steps {
        let t = k as f64 * h;
        let f = |t: f64, x: &X| truth.xdot(x, &tau(t, x));
        let k1 = f(t, &x);
        let k2 = f(t + 0.5 * h, &(x + k1 * (0.5 * h)));
        let k3 = f(t + 0.5 * h, &(x + k2 * (0.5 * h)));
        let k4 = f(t + h, &(x + k3 * h));
        let x1 = x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
        let a = IclSample::of(model, &x, &tau(t, &x));
        let b = IclSample::of(model, &x1, &tau(t + h, &x1));
        est.advance(model, t, t + h, &a, &b);
        x = x1;
        let th = est.theta();
        let tt = truth.parameters();
        let rel = (0..7)
            .map(|i| ((th[i] - tt[i]) / tt[i]).abs())
            .fold(0.0, f64::max);
        if rel < 0.01 && time_to_1pct.is_nan() {
            time_to_1pct = t + h;
        } else if rel >= 0.01 {
            time_to_1pct = f64::NAN;
        }
    }
    time_to_1pct
}

#[test]
fn converges_to_the_true_parameters_within_five_seconds() {
    let model = Manipulator::paper();
    for factors in [
        [1.2, 0.8, 1.2, 0.8, 1.2, 0.8, 1.2],
        [0.8, 1.2, 0.8, 1.2, 0.8, 1.2, 0.8],
        [1.5, 1.5, 0.5, 0.5, 1.5, 1.5, 0.5],
    ] {
        let truth = off_plant(factors);
        let mut est = IclEstimator::new(&model, &IdentificationSettings::default()).expect("valid");
        let t1 = run(&truth, &model, &mut est, 10.0, true);
        let th = est.theta();
        let tt = truth.parameters();
        for i in 0..7 {
            assert!(
                ((th[i] - tt[i]) / tt[i]).abs() < 1e-4,
                "{factors:?}: {th} vs {tt}"
            );
        }
        assert!(t1 <= 5.0, "{factors:?}: 1 % reached only at {t1} s");
        let d = est.diagnostics();
        assert_eq!(d.rank, 7);
        assert!(d.unexcited.is_empty(), "{:?}", d.unexcited);
    }
}

/// `ramp_windows`: the windows that start at the first instant are offered while the first
/// full window fills, so the stack has data from the first offer (not from `window`) on, and
/// the estimate still reaches the true parameters; without it nothing is stored before `window`.
#[test]
fn ramp_windows_fill_the_stack_before_the_first_full_window() {
    let model = Manipulator::paper();
    let truth = off_plant([0.6, 1.2, 0.8, 1.2, 0.8, 1.2, 0.8]);
    let base = IdentificationSettings {
        offer_period: 0.01,
        rate: 50.0,
        ..IdentificationSettings::default()
    };
    let ramp = IdentificationSettings {
        ramp_windows: true,
        ..base
    };
    // Before the first full window (0.2 s): 0.005 s past 19 offers.
    let mut plain = IclEstimator::new(&model, &base).expect("valid");
    run(&truth, &model, &mut plain, 0.195, true);
    assert_eq!(plain.stored(), 0);
    assert_eq!(plain.theta(), model.parameters());
    let mut early = IclEstimator::new(&model, &ramp).expect("valid");
    run(&truth, &model, &mut early, 0.195, true);
    assert_eq!(early.stored(), 19, "one window per offer at 0.01 … 0.19 s");
    let mut ramped = IclEstimator::new(&model, &ramp).expect("valid");
    let t1_ramp = run(&truth, &model, &mut ramped, 5.0, true);
    let mut full = IclEstimator::new(&model, &base).expect("valid");
    let t1_full = run(&truth, &model, &mut full, 5.0, true);
    let (th, tt) = (ramped.theta(), truth.parameters());
    for i in 0..7 {
        assert!(((th[i] - tt[i]) / tt[i]).abs() < 1e-4, "{th} vs {tt}");
    }
    // The exact plant's windows are exact whatever their length: the ramp only starts earlier.
    assert!(
        t1_ramp < t1_full,
        "1 % reached at {t1_ramp} s with the ramp, {t1_full} s without"
    );
}

/// `ramp_period`: with offers every 50 ms and ramp windows every 10 ms, the stack before the
/// first full window holds the same 19 windows, in the same order, as offers every 10 ms with
/// the ramp (so the estimate is the same to the bit); afterwards only the 50 ms offers come,
/// and the estimate reaches the true parameters. Bad ramp periods are refused by name.
#[test]
fn a_ramp_period_finer_than_the_offers_gives_the_fine_ramp_then_sparse_offers() {
    let model = Manipulator::paper();
    let truth = off_plant([0.6, 1.2, 0.8, 1.2, 0.8, 1.2, 0.8]);
    let fine = IdentificationSettings {
        offer_period: 0.01,
        rate: 50.0,
        ramp_windows: true,
        ..IdentificationSettings::default()
    };
    let sparse = IdentificationSettings {
        offer_period: 0.05,
        ramp_period: 0.01,
        ..fine
    };
    let mut a = IclEstimator::new(&model, &fine).expect("valid");
    run(&truth, &model, &mut a, 0.195, true);
    let mut b = IclEstimator::new(&model, &sparse).expect("valid");
    run(&truth, &model, &mut b, 0.195, true);
    assert_eq!(b.stored(), 19);
    assert_eq!(a.theta(), b.theta());
    // Without the ramp period the ramp windows end at the 50 ms offers only: 3 of them.
    let mut c = IclEstimator::new(
        &model,
        &IdentificationSettings {
            ramp_period: 0.0,
            ..sparse
        },
    )
    .expect("valid");
    run(&truth, &model, &mut c, 0.195, true);
    assert_eq!(c.stored(), 3);
    let mut d = IclEstimator::new(&model, &sparse).expect("valid");
    run(&truth, &model, &mut d, 5.0, true);
    let (th, tt) = (d.theta(), truth.parameters());
    for i in 0..7 {
        assert!(((th[i] - tt[i]) / tt[i]).abs() < 1e-4, "{th} vs {tt}");
    }
    for bad in [0.03, -0.01, f64::NAN, 0.1] {
        let e = IdentificationSettings {
            ramp_period: bad,
            ..sparse
        }
        .validate()
        .expect_err("refused");
        assert!(e.to_string().contains("identification.ramp_period"), "{e}");
    }
}

#[test]
fn no_excitation_keeps_the_prior_and_is_diagnosed() {
    let model = Manipulator::paper();
    let truth = off_plant([1.2; 7]);
    let mut est = IclEstimator::new(&model, &IdentificationSettings::default()).expect("valid");
    run(&truth, &model, &mut est, 2.0, false);
    assert_eq!(
        est.theta(),
        model.parameters(),
        "an unexcited stack must not move the model"
    );
    let d = est.diagnostics();
    assert_eq!(d.rank, 0);
    assert_eq!(d.unexcited.len(), 7, "{:?}", d.unexcited);
}

#[test]
fn settings_are_validated_with_their_key() {
    let bad = [
        IdentificationSettings {
            window: 0.0,
            ..Default::default()
        },
        IdentificationSettings {
            window: 0.23,
            ..Default::default()
        },
        IdentificationSettings {
            rate: f64::NAN,
            ..Default::default()
        },
        IdentificationSettings {
            stack_size: 0,
            ..Default::default()
        },
        IdentificationSettings {
            margin: 0.7,
            ..Default::default()
        },
        IdentificationSettings {
            regularisation: -1.0,
            ..Default::default()
        },
    ];
    for (s, key) in bad.iter().zip([
        "identification.window",
        "identification.window",
        "identification.rate",
        "identification.stack_size",
        "identification.margin",
        "identification.regularisation",
    ]) {
        let e = s.validate().expect_err("invalid");
        assert!(e.to_string().contains(key), "{e}");
    }
}
