//! Policy evaluation by least squares at extrapolated points, and policy iteration, against
//! independent answers: the closed loop's Lyapunov equation solved by Kronecker products, and
//! the CARE solution (Kleinman's iteration converges to it).

use critic::{
    evaluate_policy, policy_iteration, solve_care, Basis, CostUndefined, Error, EvaluationPoint,
    LawRule, LawSettings, PolicyIterationSettings, PolynomialBasis, Problem,
};
use nalgebra::{DMatrix, DVector, Matrix1, Matrix3, SMatrix, Vector1, Vector3};

/// The F-16 short-period model of SPEC §8, `Q = I`, `R = 1`.
struct F16 {
    a: Matrix3<f64>,
    b: SMatrix<f64, 3, 1>,
}

impl F16 {
    fn new() -> Self {
        Self {
            a: Matrix3::new(
                -1.01887, 0.90506, -0.00215, 0.82225, -1.07741, -0.17555, 0.0, 0.0, -1.0,
            ),
            b: SMatrix::<f64, 3, 1>::new(0.0, 0.0, 1.0),
        }
    }
}

impl Problem<3, 1> for F16 {
    fn drift(&self, eta: &Vector3<f64>, _t: f64) -> Vector3<f64> {
        self.a * eta
    }
    fn input_matrix(&self, _eta: &Vector3<f64>, _t: f64) -> SMatrix<f64, 3, 1> {
        self.b
    }
    fn running_cost(
        &self,
        eta: &Vector3<f64>,
        mu: &Vector1<f64>,
        _t: f64,
    ) -> Result<f64, CostUndefined> {
        Ok(eta.norm_squared() + mu[0] * mu[0])
    }
}

/// Deterministic points in the unit cube (a fixed LCG: the test does not depend on a crate's
/// random stream).
fn points(k: usize) -> Vec<EvaluationPoint<3>> {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut u = || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    (0..k)
        .map(|_| EvaluationPoint {
            eta: Vector3::new(u(), u(), u()),
            t: 0.0,
        })
        .collect()
}

/// The solution of `Acᵀ P + P Ac + Qc = 0` by `(I ⊗ Acᵀ + Acᵀ ⊗ I) vec P = −vec Qc`.
fn lyapunov(ac: &Matrix3<f64>, qc: &Matrix3<f64>) -> Matrix3<f64> {
    let n = 3;
    let at = ac.transpose();
    let mut k = DMatrix::zeros(n * n, n * n);
    for i in 0..n {
        for j in 0..n {
            for p in 0..n {
                // (I ⊗ Aᵀ): block (i, i) = Aᵀ; (Aᵀ ⊗ I): block (i, j) = Aᵀ_ij I.
                for q in 0..n {
                    if i == j {
                        k[(i * n + p, j * n + q)] += at[(p, q)];
                    }
                    if p == q {
                        k[(i * n + p, j * n + q)] += at[(i, j)];
                    }
                }
            }
        }
    }
    let rhs = DVector::from_fn(n * n, |r, _| -qc[(r % n, r / n)]);
    let v = k
        .lu()
        .solve(&rhs)
        .expect("a Hurwitz closed loop has a unique solution");
    Matrix3::from_fn(|r, c| v[c * n + r])
}

/// `P` of `V = xᵀ P x = Wᵀ Phi(x)` for the quadratic basis, read from the basis itself.
fn p_of(basis: &PolynomialBasis<3>, w: &DVector<f64>) -> Matrix3<f64> {
    let v = |x: Vector3<f64>| {
        let mut phi = DVector::zeros(basis.len());
        basis.eval(&x, &mut phi);
        phi.dot(w)
    };
    let e = |i: usize| Vector3::from_fn(|r, _| f64::from(u8::from(r == i)));
    Matrix3::from_fn(|i, j| {
        if i == j {
            v(e(i))
        } else {
            0.5 * (v(e(i) + e(j)) - v(e(i)) - v(e(j)))
        }
    })
}

/// `K = R⁻¹ Bᵀ P` with `R = 1`.
fn gain(f: &F16, p: &Matrix3<f64>) -> SMatrix<f64, 1, 3> {
    f.b.transpose() * p
}

fn rel(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    (a - b).norm() / b.norm()
}

#[test]
fn evaluation_of_a_stabilising_policy_is_the_lyapunov_solution() {
    let f = F16::new();
    let basis = PolynomialBasis::<3>::quadratic().expect("basis");
    let pts = points(40);
    let r = Matrix1::new(1.0);
    // W = 0 is mu = 0: the open loop is Hurwitz, its value solves Aᵀ P + P A + Q = 0.
    let ev = evaluate_policy(&basis, &f, &r, &pts, &DVector::zeros(6), 0.0).expect("evaluation");
    let p0 = lyapunov(&f.a, &Matrix3::identity());
    assert!(rel(&p_of(&basis, &ev.weights), &p0) < 1e-10);
    assert!(ev.residual_rms < 1e-10 * ev.cost_rms);
    assert_eq!(ev.rank, 6);
    // A non-trivial policy: the value of W_pi = weights of P0 (its policy mu = −Bᵀ P0 x).
    let ev1 = evaluate_policy(&basis, &f, &r, &pts, &ev.weights, 0.0).expect("evaluation");
    let k = gain(&f, &p0);
    let ac = f.a - f.b * k;
    let p1 = lyapunov(&ac, &(Matrix3::identity() + k.transpose() * k));
    assert!(rel(&p_of(&basis, &ev1.weights), &p1) < 1e-10);
}

#[test]
fn policy_iteration_from_an_admissible_start_reaches_the_care_solution() {
    let f = F16::new();
    let basis = PolynomialBasis::<3>::quadratic().expect("basis");
    let pts = points(40);
    let r = Matrix1::new(1.0);
    let hist = policy_iteration(&basis, &f, &r, &pts, &DVector::zeros(6), 8, 0.0).expect("PI");
    let care = solve_care(
        &DMatrix::from_fn(3, 3, |i, j| f.a[(i, j)]),
        &DMatrix::from_fn(3, 1, |i, j| f.b[(i, j)]),
        &DMatrix::identity(3, 3),
        &DMatrix::identity(1, 1),
    )
    .expect("CARE");
    let p_star = Matrix3::from_fn(|i, j| care.p[(i, j)]);
    // Kleinman's iteration by independent Lyapunov solves, step by step.
    let mut p = lyapunov(&f.a, &Matrix3::identity());
    for (step, ev) in hist.iter().enumerate() {
        assert!(
            rel(&p_of(&basis, &ev.weights), &p) < 1e-9,
            "step {step}: least-squares evaluation differs from the Lyapunov solution"
        );
        let k = gain(&f, &p);
        p = lyapunov(&(f.a - f.b * k), &(Matrix3::identity() + k.transpose() * k));
    }
    let last = hist.last().expect("iterations");
    assert!(rel(&p_of(&basis, &last.weights), &p_star) < 1e-10);
    // Monotone: each policy's value is no larger than the previous one (Kleinman).
    for pair in hist.windows(2) {
        let d = p_of(&basis, &pair[0].weights) - p_of(&basis, &pair[1].weights);
        assert!(d.symmetric_eigenvalues().min() > -1e-10);
    }
}

#[test]
fn the_ridge_fills_undetermined_directions_with_the_policy_weights() {
    let f = F16::new();
    let basis = PolynomialBasis::<3>::quadratic().expect("basis");
    // Points with x3 = 0 under mu = 0: x3 stays 0 (third row of A), so every term with x3 has
    // a zero regressor and three of six directions are undetermined; the (x1, x2) block is the
    // Lyapunov solution of the top-left 2 × 2 block of A.
    let pts: Vec<_> = points(40)
        .into_iter()
        .map(|p| EvaluationPoint {
            eta: Vector3::new(p.eta[0], p.eta[1], 0.0),
            t: 0.0,
        })
        .collect();
    let r = Matrix1::new(1.0);
    let w0 = DVector::zeros(6);
    let err = evaluate_policy(&basis, &f, &r, &pts, &w0, 0.0).expect_err("singular");
    assert!(matches!(err, Error::Decomposition { .. }), "{err}");
    let ev = evaluate_policy(&basis, &f, &r, &pts, &w0, 1e-9).expect("with a ridge");
    assert_eq!(ev.rank, 3);
    let p = p_of(&basis, &ev.weights);
    let mut a3 = f.a;
    for k in 0..3 {
        a3[(2, k)] = 0.0;
        a3[(k, 2)] = 0.0;
    }
    a3[(2, 2)] = -1.0;
    let mut q3 = Matrix3::identity();
    q3[(2, 2)] = 0.0;
    let p2 = lyapunov(&a3, &q3);
    for (i, j) in [(0, 0), (0, 1), (1, 1)] {
        assert!((p[(i, j)] - p2[(i, j)]).abs() < 1e-6 * p2.norm(), "P{i}{j}");
    }
    for (i, j) in [(0, 2), (1, 2), (2, 2)] {
        assert!(
            p[(i, j)].abs() < 1e-12,
            "P{i}{j} = {} should stay at W_pi's 0",
            p[(i, j)]
        );
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let f = F16::new();
    let basis = PolynomialBasis::<3>::quadratic().expect("basis");
    let r = Matrix1::new(1.0);
    let pts = points(10);
    let w = DVector::zeros(6);
    assert!(matches!(
        evaluate_policy(&basis, &f, &r, &pts, &DVector::zeros(5), 0.0),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        evaluate_policy(&basis, &f, &r, &pts[..3], &w, 0.0),
        Err(Error::InvalidSetting { .. })
    ));
    assert!(matches!(
        evaluate_policy(&basis, &f, &r, &pts, &w, -1.0),
        Err(Error::InvalidSetting { .. })
    ));
    let mut nan = pts.clone();
    nan[2].eta[1] = f64::NAN;
    let e = evaluate_policy(&basis, &f, &r, &nan, &w, 0.0).expect_err("NaN point");
    assert!(e.to_string().contains("evaluation point 3"), "{e}");
    assert!(matches!(
        policy_iteration(&basis, &f, &r, &pts, &w, 0, 0.0),
        Err(Error::InvalidSetting { .. })
    ));
}

#[test]
fn the_rule_is_validated_with_the_law() {
    let pi = PolicyIterationSettings::default();
    let ok = LawSettings {
        k_c: 0.0,
        k_e: 0.0,
        leakage: 20.0,
        rule: LawRule::PolicyIteration(pi.clone()),
        ..LawSettings::default()
    };
    assert!(ok.validate(6).is_ok());
    let with_gain = LawSettings {
        k_c: 1.0,
        ..ok.clone()
    };
    assert!(with_gain.validate(6).is_err());
    let without_leakage = LawSettings {
        leakage: 0.0,
        ..ok.clone()
    };
    assert!(without_leakage.validate(6).is_err());
    for bad in [
        PolicyIterationSettings {
            period: 0.0,
            ..pi.clone()
        },
        PolicyIterationSettings {
            spread: 1.0,
            ..pi.clone()
        },
        PolicyIterationSettings {
            samples: 0,
            ..pi.clone()
        },
        PolicyIterationSettings {
            stop: Some(-1.0),
            ..pi.clone()
        },
    ] {
        let law = LawSettings {
            rule: LawRule::PolicyIteration(bad),
            ..ok.clone()
        };
        let e = law.validate(6).expect_err("invalid setting");
        assert!(e.to_string().contains("policy_iteration"), "{e}");
    }
    // The paper's law is the default and ignores nothing of its own.
    assert_eq!(LawSettings::default().rule, LawRule::Paper);
}
