//! The update law of paper (24) in both readings ([R5]), the policy, the step-size check and
//! every typed error of the law and the critic.

use critic::{
    BufferSettings, CostUndefined, Critic, Error, GammaSpec, LawSettings, PolynomialBasis, Problem,
    RecorderKind, Replay, StepCheck, StepVerdict,
};
use nalgebra::{DMatrix, DVector, Matrix1, Matrix2, SMatrix, SVector, Vector1, Vector2};

/// `xdot = A x + B u`, cost `xᵀQx + uᵀRu`, with optional barrier `|x1| < bound` and an optional
/// NaN in the drift.
#[derive(Clone, Copy)]
struct Linear {
    a: Matrix2<f64>,
    b: SMatrix<f64, 2, 1>,
    q: Matrix2<f64>,
    r: Matrix1<f64>,
    bound: f64,
    nan_drift: bool,
}

impl Linear {
    fn new() -> Self {
        Self {
            a: Matrix2::new(0.0, 1.0, -1.0, -1.0),
            b: SMatrix::<f64, 2, 1>::new(0.0, 1.0),
            q: Matrix2::identity(),
            r: Matrix1::new(1.0),
            bound: f64::INFINITY,
            nan_drift: false,
        }
    }
}

impl Problem<2, 1> for Linear {
    fn drift(&self, eta: &Vector2<f64>, _t: f64) -> Vector2<f64> {
        if self.nan_drift {
            return Vector2::new(f64::NAN, 0.0);
        }
        self.a * eta
    }
    fn input_matrix(&self, _eta: &Vector2<f64>, _t: f64) -> SMatrix<f64, 2, 1> {
        self.b
    }
    fn running_cost(
        &self,
        eta: &Vector2<f64>,
        mu: &Vector1<f64>,
        t: f64,
    ) -> Result<f64, CostUndefined> {
        if eta[0].abs() >= self.bound {
            return Err(CostUndefined {
                index: 1,
                time: t,
                value: eta[0],
                bound: self.bound,
            });
        }
        Ok((eta.transpose() * self.q * eta)[(0, 0)] + (mu.transpose() * self.r * mu)[(0, 0)])
    }
}

type C = Critic<PolynomialBasis<2>, 2, 1>;

fn buffer(replay: Replay) -> BufferSettings {
    BufferSettings {
        capacity: 6,
        recorder: RecorderKind::SvMax { eps_new: 0.1 },
        replay,
        ..BufferSettings::default()
    }
}

fn critic(law: LawSettings, replay: Replay) -> C {
    Critic::new(
        PolynomialBasis::<2>::quadratic().expect("basis"),
        law,
        buffer(replay),
        Matrix1::new(1.0),
    )
    .expect("critic")
}

/// Deterministic points (no randomness in test bodies).
fn points(count: usize) -> Vec<Vector2<f64>> {
    (0..count)
        .map(|k| {
            let k = k as f64;
            Vector2::new((1.7 * k + 0.3).sin(), (0.9 * k + 1.1).cos())
        })
        .collect()
}

/// Fills the buffer with points recorded under `w_rec`.
fn fill(c: &mut C, p: &Linear, w_rec: &DVector<f64>) {
    for (k, x) in points(12).iter().enumerate() {
        c.offer(p, 0.01 * k as f64, x, w_rec).expect("offer");
    }
    assert!(c.buffer().stored() >= 3, "stored {}", c.buffer().stored());
}

fn w(v: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(v)
}

/// Hand evaluation for the quadratic basis `[x1², x1x2, x2²]`.
fn by_hand(p: &Linear, x: &Vector2<f64>, w: &DVector<f64>) -> (f64, DVector<f64>, f64, f64) {
    let jac = DMatrix::from_row_slice(3, 2, &[2.0 * x[0], 0.0, x[1], x[0], 0.0, 2.0 * x[1]]);
    let grad = jac.transpose() * w;
    let mu = -0.5 * grad[1]; // R = 1, B = [0, 1]
    let xdot = p.a * x + p.b * mu;
    let y = &jac * DVector::from_column_slice(xdot.as_slice());
    let theta = x.norm_squared() + mu * mu;
    let residual = theta + w.dot(&y);
    (mu, y, theta, residual)
}

#[test]
fn evaluation_matches_the_formulas() {
    let p = Linear::new();
    let mut c = critic(LawSettings::default(), Replay::Frozen);
    let wv = w(&[1.2, 0.5, 0.8]);
    for x in points(5) {
        let ev = c.evaluate(&p, &x, 0.0, &wv).expect("evaluate");
        let (mu, y, theta, residual) = by_hand(&p, &x, &wv);
        assert!((ev.mu[0] - mu).abs() <= 1e-14);
        assert!((c.regressor() - &y).norm() <= 1e-14);
        assert!((ev.theta - theta).abs() <= 1e-14);
        assert!((ev.residual - residual).abs() <= 1e-13);
        assert!((ev.y_norm2 - y.norm_squared()).abs() <= 1e-13);
        let pol = c.policy(&x, &p.b, &wv).expect("policy");
        assert!((pol[0] - mu).abs() <= 1e-14);
    }
}

#[test]
fn value_of_the_lqr_solution_has_zero_residual() {
    // W* = [P11, 2P12, P22] of the tracking P_ee: the HJB residual vanishes everywhere.
    let p = Linear::new();
    let pee = critic::care(
        &DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0, -1.0]),
        &DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        &DMatrix::identity(2, 2),
        &DMatrix::identity(1, 1),
    )
    .expect("care");
    let w_star = w(&[pee[(0, 0)], 2.0 * pee[(0, 1)], pee[(1, 1)]]);
    let mut c = critic(LawSettings::default(), Replay::Reevaluated);
    for x in points(10) {
        let ev = c.evaluate(&p, &x, 0.0, &w_star).expect("evaluate");
        assert!(
            ev.residual.abs() <= 1e-13 * (1.0 + ev.theta),
            "{}",
            ev.residual
        );
    }
}

#[test]
fn frozen_wdot_is_current_term_plus_b_plus_s_w() {
    let p = Linear::new();
    let law = LawSettings {
        k_c: 3.0,
        k_e: 2.0,
        ..LawSettings::default()
    };
    let mut c = critic(law, Replay::Frozen);
    fill(&mut c, &p, &w(&[0.3, 0.1, 0.2]));
    let wv = w(&[1.0, -0.4, 0.7]);
    let x = Vector2::new(0.4, -0.9);
    let mut out = DVector::zeros(3);
    c.wdot(&p, &x, 0.5, &wv, &mut out).expect("wdot");
    let (_, y, _, res) = by_hand(&p, &x, &wv);
    let mut expect = -3.0 * &y * res;
    for slot in c.buffer().slots() {
        expect -= 2.0 * &slot.y * (slot.theta + wv.dot(&slot.y));
    }
    assert!(
        (&out - &expect).norm() <= 1e-12 * expect.norm(),
        "{out} vs {expect}"
    );
}

#[test]
fn reevaluated_wdot_recomputes_every_slot_under_the_current_w() {
    let p = Linear::new();
    let law = LawSettings {
        k_c: 3.0,
        k_e: 2.0,
        ..LawSettings::default()
    };
    let mut c = critic(law, Replay::Reevaluated);
    fill(&mut c, &p, &w(&[0.3, 0.1, 0.2]));
    let wv = w(&[1.0, -0.4, 0.7]);
    let x = Vector2::new(0.4, -0.9);
    let mut out = DVector::zeros(3);
    c.wdot(&p, &x, 0.5, &wv, &mut out).expect("wdot");
    let (_, y, _, res) = by_hand(&p, &x, &wv);
    let mut expect = -3.0 * &y * res;
    let etas: Vec<_> = c.buffer().slots().iter().map(|s| s.eta).collect();
    for eta in etas {
        let (_, yl, _, rl) = by_hand(&p, &eta, &wv);
        expect -= 2.0 * &yl * rl;
    }
    assert!(
        (&out - &expect).norm() <= 1e-12 * expect.norm(),
        "{out} vs {expect}"
    );
}

#[test]
fn readings_agree_when_the_weights_are_those_of_the_recording() {
    let p = Linear::new();
    let w_rec = w(&[0.9, 0.2, 0.6]);
    let mut frozen = critic(LawSettings::default(), Replay::Frozen);
    let mut reeval = critic(LawSettings::default(), Replay::Reevaluated);
    fill(&mut frozen, &p, &w_rec);
    fill(&mut reeval, &p, &w_rec);
    let x = Vector2::new(-0.2, 0.5);
    let (mut a, mut b) = (DVector::zeros(3), DVector::zeros(3));
    frozen.wdot(&p, &x, 0.2, &w_rec, &mut a).expect("wdot");
    reeval.wdot(&p, &x, 0.2, &w_rec, &mut b).expect("wdot");
    assert!((&a - &b).norm() <= 1e-12 * a.norm());
}

/// Envelope theorem: in the Reevaluated reading, `Σ Y_l Θ~_l = ∇_W ½ Σ Θ~_l²` (module docs).
#[test]
fn reevaluated_replay_term_is_the_gradient_of_half_the_squared_residuals() {
    let p = Linear::new();
    let law = LawSettings {
        k_c: 0.0,
        k_e: 1.0,
        ..LawSettings::default()
    };
    let mut c = critic(law, Replay::Reevaluated);
    fill(&mut c, &p, &w(&[0.3, 0.1, 0.2]));
    let wv = w(&[1.0, -0.4, 0.7]);
    let mut out = DVector::zeros(3);
    c.wdot(&p, &Vector2::new(0.1, 0.1), 0.0, &wv, &mut out)
        .expect("wdot");
    let half_ss = |c: &mut C, wv: &DVector<f64>| {
        let k = c.buffer().stored() as f64;
        let rms = c.hjb_residual_rms(&p, wv).expect("rms");
        0.5 * rms * rms * k
    };
    let h = 1e-6;
    for i in 0..3 {
        let (mut wp, mut wm) = (wv.clone(), wv.clone());
        wp[i] += h;
        wm[i] -= h;
        let fd = (half_ss(&mut c, &wp) - half_ss(&mut c, &wm)) / (2.0 * h);
        // Central difference of a quartic in W: error O(h²) relative.
        assert!(
            (-out[i] - fd).abs() <= 1e-6 * fd.abs().max(1.0),
            "{i}: {} vs {fd}",
            -out[i]
        );
    }
}

#[test]
fn normalisation_and_gamma_scale_the_terms() {
    let p = Linear::new();
    let x = Vector2::new(0.4, -0.9);
    let wv = w(&[1.0, -0.4, 0.7]);
    let (_, y, _, res) = by_hand(&p, &x, &wv);
    let d = 1.0 + y.norm_squared();
    let g = vec![2.0, 0.5, 1.5];
    let full = vec![
        vec![2.0, 0.1, 0.0],
        vec![0.1, 1.0, 0.2],
        vec![0.0, 0.2, 3.0],
    ];
    for (gamma, gm) in [
        (
            GammaSpec::Identity { scale: 0.5 },
            DMatrix::identity(3, 3) * 0.5,
        ),
        (
            GammaSpec::Diagonal(g.clone()),
            DMatrix::from_diagonal(&DVector::from_vec(g.clone())),
        ),
        (
            GammaSpec::Full(full.clone()),
            DMatrix::from_fn(3, 3, |i, j| full[i][j]),
        ),
    ] {
        let law = LawSettings {
            k_c: 4.0,
            k_e: 0.0,
            gamma,
            normalise: true,
            ..LawSettings::default()
        };
        let mut c = Critic::new(
            PolynomialBasis::<2>::quadratic().expect("basis"),
            law,
            BufferSettings {
                normalise: true,
                ..buffer(Replay::Frozen)
            },
            Matrix1::new(1.0),
        )
        .expect("critic");
        let mut out = DVector::zeros(3);
        c.wdot(&p, &x, 0.0, &wv, &mut out).expect("wdot");
        let expect = -4.0 * &gm * &y * res / (d * d);
        assert!(
            (&out - &expect).norm() <= 1e-13 * expect.norm(),
            "{out} vs {expect}"
        );
    }
}

#[test]
fn frozen_normalised_replay_uses_the_buffer_weights() {
    let p = Linear::new();
    let law = LawSettings {
        k_c: 0.0,
        k_e: 1.0,
        normalise: true,
        ..LawSettings::default()
    };
    let mut c = Critic::new(
        PolynomialBasis::<2>::quadratic().expect("basis"),
        law,
        BufferSettings {
            normalise: true,
            ..buffer(Replay::Frozen)
        },
        Matrix1::new(1.0),
    )
    .expect("critic");
    fill(&mut c, &p, &w(&[0.3, 0.1, 0.2]));
    let wv = w(&[1.0, -0.4, 0.7]);
    let mut out = DVector::zeros(3);
    c.wdot(&p, &Vector2::new(0.0, 0.0), 0.0, &wv, &mut out)
        .expect("wdot");
    let mut expect = DVector::zeros(3);
    for s in c.buffer().slots() {
        let d = 1.0 + s.y.norm_squared();
        expect -= &s.y * (s.theta + wv.dot(&s.y)) / (d * d);
    }
    assert!((&out - &expect).norm() <= 1e-12 * expect.norm());
}

#[test]
fn hjb_residual_rms_in_both_readings() {
    let p = Linear::new();
    for replay in [Replay::Frozen, Replay::Reevaluated] {
        let mut c = critic(LawSettings::default(), replay);
        let err = c.hjb_residual_rms(&p, &w(&[0.0; 3])).expect_err("empty");
        assert!(matches!(err, Error::EmptyBuffer { .. }), "{err}");
        fill(&mut c, &p, &w(&[0.3, 0.1, 0.2]));
        let wv = w(&[1.0, -0.4, 0.7]);
        let etas: Vec<_> = c.buffer().slots().iter().map(|s| s.eta).collect();
        let ms = etas
            .iter()
            .map(|e| by_hand(&p, e, &wv).3.powi(2))
            .sum::<f64>()
            / etas.len() as f64;
        let rms = c.hjb_residual_rms(&p, &wv).expect("rms");
        assert!((rms - ms.sqrt()).abs() <= 1e-13 * rms);
    }
}

// ---- step-size check ----

#[test]
fn step_check_formula_and_modes() {
    let p = Linear::new();
    let law = LawSettings {
        k_c: 100.0,
        k_e: 10.0,
        gamma: GammaSpec::Identity { scale: 2.0 },
        ..LawSettings::default()
    };
    let mut c = critic(law.clone(), Replay::Frozen);
    fill(&mut c, &p, &w(&[0.3, 0.1, 0.2]));
    let lam = c.buffer().s().clone().symmetric_eigen().eigenvalues.max();
    // The power-iteration estimate is within 1e-6 of the true λ_max (and not below it by more).
    assert!(
        (c.replay_lambda_max() - lam).abs() <= 1e-6 * lam,
        "{} vs {lam}",
        c.replay_lambda_max()
    );
    let dt = 1e-4;
    let rep = c.check_step(dt, 1.5).expect("small step");
    assert_eq!(rep.verdict, StepVerdict::Within);
    assert!((rep.current - dt * 2.0 * 100.0 * 1.5).abs() <= 1e-15);
    assert!((rep.replay - dt * 2.0 * 10.0 * c.replay_lambda_max()).abs() <= 1e-15);
    let big = 1.0;
    match c.check_step(big, 1.5) {
        Err(Error::StepTooLarge {
            dt,
            stiffness,
            bound,
        }) => {
            assert!((dt - big).abs() <= 0.0);
            assert!(stiffness > bound);
            assert!((bound - 2.785_293_563_405_282).abs() <= 0.0);
        }
        other => panic!("expected StepTooLarge, got {other:?}"),
    }
    let mut warn = critic(
        LawSettings {
            step_check: StepCheck::Warn,
            ..law.clone()
        },
        Replay::Frozen,
    );
    fill(&mut warn, &p, &w(&[0.3, 0.1, 0.2]));
    assert_eq!(
        warn.check_step(big, 1.5).expect("warn").verdict,
        StepVerdict::Exceeded
    );
    let off = critic(
        LawSettings {
            step_check: StepCheck::Off,
            ..law
        },
        Replay::Frozen,
    );
    assert_eq!(
        off.check_step(big, 1.5).expect("off").verdict,
        StepVerdict::Unchecked
    );
    for (dt, y2) in [
        (0.0, 1.0),
        (-1.0, 1.0),
        (f64::NAN, 1.0),
        (1e-3, -1.0),
        (1e-3, f64::INFINITY),
    ] {
        assert!(matches!(
            c.check_step(dt, y2),
            Err(Error::InvalidSetting { .. })
        ));
    }
}

/// The check predicts the blow-up: RK4 on the pure Frozen replay law (linear in W) is stable
/// just inside the bound and diverges just outside it.
#[test]
fn step_check_bound_separates_stable_from_divergent_rk4() {
    let p = Linear::new();
    let law = LawSettings {
        k_c: 0.0,
        k_e: 10.0,
        ..LawSettings::default()
    };
    let mut c = critic(law, Replay::Frozen);
    fill(&mut c, &p, &w(&[0.3, 0.1, 0.2]));
    let lam = c.replay_lambda_max();
    let x = Vector2::zeros(); // Y = 0: only the replay term acts
    let run = |c: &mut C, dt: f64| {
        let mut wv = w(&[0.0; 3]);
        let (mut k1, mut k2, mut k3, mut k4) = (
            DVector::zeros(3),
            DVector::zeros(3),
            DVector::zeros(3),
            DVector::zeros(3),
        );
        for _ in 0..2000 {
            c.wdot(&p, &x, 0.0, &wv, &mut k1).expect("k1");
            c.wdot(&p, &x, 0.0, &(&wv + 0.5 * dt * &k1), &mut k2)
                .expect("k2");
            c.wdot(&p, &x, 0.0, &(&wv + 0.5 * dt * &k2), &mut k3)
                .expect("k3");
            c.wdot(&p, &x, 0.0, &(&wv + dt * &k3), &mut k4).expect("k4");
            wv += dt / 6.0 * (&k1 + 2.0 * &k2 + 2.0 * &k3 + &k4);
        }
        wv.norm()
    };
    let dt_edge = 2.785_293_563_405_282 / (10.0 * lam);
    assert!(c.check_step(0.98 * dt_edge, 0.0).is_ok());
    assert!(matches!(
        c.check_step(1.02 * dt_edge, 0.0),
        Err(Error::StepTooLarge { .. })
    ));
    let stable = run(&mut c, 0.98 * dt_edge);
    let unstable = run(&mut c, 1.02 * dt_edge);
    assert!(stable.is_finite() && stable < 1e3, "stable run: {stable}");
    assert!(
        unstable.is_nan() || unstable >= 1e6,
        "unstable run: {unstable}"
    );
}

// ---- typed errors ----

fn new_err(law: LawSettings, buf: BufferSettings, r: f64) -> Error {
    Critic::<PolynomialBasis<2>, 2, 1>::new(
        PolynomialBasis::<2>::quadratic().expect("basis"),
        law,
        buf,
        Matrix1::new(r),
    )
    .expect_err("must be rejected")
}

#[test]
fn negative_or_non_finite_gains_are_rejected() {
    for (k_c, k_e, name) in [
        (-1.0, 10.0, "k_c"),
        (100.0, -0.1, "k_e"),
        (f64::NAN, 10.0, "k_c"),
        (100.0, f64::INFINITY, "k_e"),
    ] {
        let law = LawSettings {
            k_c,
            k_e,
            ..LawSettings::default()
        };
        let e = new_err(law, buffer(Replay::Frozen), 1.0);
        assert!(
            matches!(e, Error::InvalidSetting { name: ref n, .. } if n == name),
            "{e}"
        );
    }
    // Zero gains are allowed (k_c = 0: pure replay; k_e = 0: no replay).
    let law = LawSettings {
        k_c: 0.0,
        k_e: 0.0,
        ..LawSettings::default()
    };
    assert!(law.validate(3).is_ok());
}

#[test]
fn invalid_gamma_is_rejected() {
    let cases = [
        GammaSpec::Identity { scale: 0.0 },
        GammaSpec::Identity { scale: f64::NAN },
        GammaSpec::Diagonal(vec![1.0, -1.0, 1.0]),
        GammaSpec::Full(vec![
            vec![1.0, 2.0, 0.0],
            vec![0.0, 1.0, 0.0],
            vec![0.0, 0.0, 1.0],
        ]),
        GammaSpec::Full(vec![
            vec![1.0, f64::NAN, 0.0],
            vec![0.0, 1.0, 0.0],
            vec![0.0, 0.0, 1.0],
        ]),
    ];
    for gamma in cases {
        let law = LawSettings {
            gamma,
            ..LawSettings::default()
        };
        let e = law.validate(3).expect_err("invalid gamma");
        assert!(matches!(e, Error::InvalidSetting { .. }), "{e}");
    }
    // Symmetric but indefinite: NotPositiveDefinite with the smallest eigenvalue.
    let law = LawSettings {
        gamma: GammaSpec::Full(vec![
            vec![1.0, 2.0, 0.0],
            vec![2.0, 1.0, 0.0],
            vec![0.0, 0.0, 1.0],
        ]),
        ..LawSettings::default()
    };
    let e = law.validate(3).expect_err("indefinite");
    assert!(
        matches!(e, Error::NotPositiveDefinite { ref name, min_eigenvalue } if name == "Gamma" && (min_eigenvalue + 1.0).abs() < 1e-12),
        "{e}"
    );
}

#[test]
fn gamma_of_the_wrong_size_is_rejected() {
    for gamma in [
        GammaSpec::Diagonal(vec![1.0; 4]),
        GammaSpec::Full(vec![vec![1.0, 0.0], vec![0.0, 1.0]]),
        GammaSpec::Full(vec![
            vec![1.0, 0.0, 0.0],
            vec![0.0, 1.0],
            vec![0.0, 0.0, 1.0],
        ]),
    ] {
        let law = LawSettings {
            gamma,
            ..LawSettings::default()
        };
        let e = new_err(law, buffer(Replay::Frozen), 1.0);
        assert!(matches!(e, Error::DimensionMismatch { .. }), "{e}");
    }
}

#[test]
fn invalid_r_is_rejected() {
    let e = new_err(LawSettings::default(), buffer(Replay::Frozen), -1.0);
    assert!(
        matches!(e, Error::NotPositiveDefinite { ref name, .. } if name == "R"),
        "{e}"
    );
    let e = new_err(LawSettings::default(), buffer(Replay::Frozen), f64::NAN);
    assert!(
        matches!(e, Error::InvalidSetting { ref name, .. } if name == "R"),
        "{e}"
    );
    let e = Critic::<PolynomialBasis<2>, 2, 2>::new(
        PolynomialBasis::<2>::quadratic().expect("basis"),
        LawSettings::default(),
        buffer(Replay::Frozen),
        Matrix2::new(1.0, 0.5, 0.0, 1.0),
    )
    .expect_err("asymmetric R");
    assert!(
        matches!(e, Error::InvalidSetting { ref name, .. } if name == "R"),
        "{e}"
    );
}

#[test]
fn inconsistent_normalisation_and_bad_buffer_settings_are_rejected() {
    let law = LawSettings {
        normalise: true,
        ..LawSettings::default()
    };
    let e = new_err(law, buffer(Replay::Frozen), 1.0);
    assert!(
        matches!(e, Error::InvalidSetting { ref name, .. } if name == "normalise"),
        "{e}"
    );
    let e = new_err(
        LawSettings::default(),
        BufferSettings {
            capacity: 0,
            ..buffer(Replay::Frozen)
        },
        1.0,
    );
    assert!(
        matches!(e, Error::InvalidSetting { ref name, .. } if name == "capacity"),
        "{e}"
    );
}

#[test]
fn weight_and_output_lengths_are_checked() {
    let p = Linear::new();
    let mut c = critic(LawSettings::default(), Replay::Reevaluated);
    let x = Vector2::new(0.1, 0.2);
    let bad = w(&[1.0, 2.0]);
    let good = w(&[1.0, 2.0, 3.0]);
    let mut out = DVector::zeros(3);
    let mut short = DVector::zeros(2);
    assert!(matches!(
        c.evaluate(&p, &x, 0.0, &bad),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        c.wdot(&p, &x, 0.0, &bad, &mut out),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        c.wdot(&p, &x, 0.0, &good, &mut short),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        c.offer(&p, 0.0, &x, &bad),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        c.policy(&x, &p.b, &bad),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        c.hjb_residual_rms(&p, &bad),
        Err(Error::DimensionMismatch { .. })
    ));
}

#[test]
fn cost_undefined_propagates_with_its_data() {
    let p = Linear {
        bound: 0.5,
        ..Linear::new()
    };
    let mut c = critic(LawSettings::default(), Replay::Frozen);
    let mut out = DVector::zeros(3);
    let e = c
        .wdot(
            &p,
            &Vector2::new(0.7, 0.0),
            2.5,
            &w(&[1.0, 0.0, 1.0]),
            &mut out,
        )
        .expect_err("barrier");
    assert_eq!(
        e,
        Error::CostUndefined {
            index: 1,
            time: 2.5,
            value: 0.7,
            bound: 0.5
        }
    );
}

#[test]
fn non_finite_results_name_the_quantity_and_time() {
    let p = Linear {
        nan_drift: true,
        ..Linear::new()
    };
    let mut c = critic(LawSettings::default(), Replay::Frozen);
    let mut out = DVector::zeros(3);
    let e = c
        .wdot(
            &p,
            &Vector2::new(0.1, 0.2),
            1.25,
            &w(&[1.0, 0.0, 1.0]),
            &mut out,
        )
        .expect_err("NaN drift");
    assert!(
        matches!(e, Error::NonFinite { ref what, time } if what == "regressor Y" && (time - 1.25).abs() <= 0.0),
        "{e}"
    );
    let e = c
        .evaluate(
            &Linear::new(),
            &Vector2::new(0.1, 0.2),
            0.5,
            &w(&[f64::INFINITY, 0.0, 1.0]),
        )
        .expect_err("infinite W");
    assert!(
        matches!(e, Error::NonFinite { time, .. } if (time - 0.5).abs() <= 0.0),
        "{e}"
    );
}

#[test]
fn settings_round_trip_through_serde_and_default_is_the_paper() {
    let d = LawSettings::default();
    assert!((d.k_c - 100.0).abs() <= 0.0 && (d.k_e - 10.0).abs() <= 0.0 && !d.normalise);
    assert_eq!(d.gamma, GammaSpec::Identity { scale: 1.0 });
    let json = serde_json::to_string(&d).expect("serialise");
    let back: LawSettings = serde_json::from_str(&json).expect("deserialise");
    assert_eq!(back, d);
    let partial: LawSettings = serde_json::from_str(r#"{"k_c": 10.0}"#).expect("partial");
    assert!((partial.k_c - 10.0).abs() <= 0.0 && (partial.k_e - 10.0).abs() <= 0.0);
}

#[test]
fn accessors() {
    let c = critic(LawSettings::default(), Replay::Reevaluated);
    assert_eq!(c.len(), 3);
    assert!(!c.is_empty());
    assert_eq!(c.replay(), Replay::Reevaluated);
    assert_eq!(c.buffer().capacity(), 6);
    assert_eq!(c.basis().names().len(), 3);
    assert!((c.law().gamma_lambda_max() - 1.0).abs() <= 0.0);
    let _ = SVector::<f64, 1>::zeros();
}

/// Leakage (σ-modification) adds exactly `−σ (W − W_a)` in both readings and in the reference
/// computation; the anchor is checked; the step check counts `σ`.
#[test]
fn leakage_adds_minus_sigma_times_the_distance_to_the_anchor() {
    let p = Linear::new();
    let x = Vector2::new(0.4, -0.9);
    let wv = w(&[1.0, -0.4, 0.7]);
    let anchor = w(&[0.5, 0.25, -1.0]);
    for replay in [Replay::Frozen, Replay::Reevaluated] {
        let base = LawSettings {
            k_c: 3.0,
            k_e: 2.0,
            ..LawSettings::default()
        };
        let leaky = LawSettings {
            leakage: 0.7,
            ..base.clone()
        };
        let mut c0 = critic(base, replay);
        let mut c1 = critic(leaky, replay);
        for c in [&mut c0, &mut c1] {
            fill(c, &p, &w(&[0.3, 0.1, 0.2]));
        }
        c1.set_anchor(&anchor).expect("anchor of length N");
        let (mut o0, mut o1, mut r1) = (DVector::zeros(3), DVector::zeros(3), DVector::zeros(3));
        c0.wdot(&p, &x, 0.5, &wv, &mut o0).expect("wdot");
        c1.wdot(&p, &x, 0.5, &wv, &mut o1).expect("wdot");
        c1.wdot_reference(&p, &x, 0.5, &wv, &mut r1)
            .expect("reference");
        let expect = &o0 - 0.7 * (&wv - &anchor);
        assert!(
            (&o1 - &expect).norm() <= 1e-12 * expect.norm(),
            "{o1} vs {expect}"
        );
        assert!(
            (&r1 - &expect).norm() <= 1e-12 * expect.norm(),
            "{r1} vs {expect}"
        );
        let s0 = c0.check_step(1e-3, 0.0).expect("check").stiffness;
        let s1 = c1.check_step(1e-3, 0.0).expect("check").stiffness;
        assert!((s1 - s0 - 0.7e-3).abs() <= 1e-15, "{s1} vs {s0}");
    }
    let mut c = critic(LawSettings::default(), Replay::Frozen);
    assert!(matches!(
        c.set_anchor(&w(&[1.0, 2.0])),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        c.set_anchor(&w(&[1.0, f64::NAN, 0.0])),
        Err(Error::InvalidSetting { .. })
    ));
    let bad = LawSettings {
        leakage: -1.0,
        ..LawSettings::default()
    };
    assert!(matches!(bad.validate(3), Err(Error::InvalidSetting { .. })));
}
