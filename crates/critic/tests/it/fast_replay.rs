//! The fast evaluation paths against the straightforward ones:
//! - the sparse Jacobian products of [`PolynomialBasis`] (and the trait's dense defaults)
//!   against the dense Jacobian;
//! - `Critic::wdot` (cached slot data in `Reevaluated`, sparse products at the current point)
//!   against the reference implementation `Critic::wdot_reference` (dense Jacobian, every
//!   stored point re-evaluated through the problem), for random weights, buffer histories
//!   (appends and swaps) and both readings; the same for the rows, the HJB residual and the
//!   diagnostics;
//! - the cost-separability check at insertion (`Error::CostNotSeparable`).

use critic::{
    Basis, BufferSettings, CostUndefined, Critic, Error, LawSettings, OfferOutcome,
    PolynomialBasis, Problem, RecorderKind, Replay, StepCheck,
};
use nalgebra::{DMatrix, DVector, Matrix2, SMatrix, SVector};
use proptest::prelude::*;

// ---- sparse Jacobian products ----

/// A basis that only implements the required methods: uses the trait's dense defaults.
struct DenseOnly<const D: usize>(PolynomialBasis<D>);

impl<const D: usize> Basis<D> for DenseOnly<D> {
    fn len(&self) -> usize {
        self.0.len()
    }
    fn name(&self, i: usize) -> String {
        self.0.name(i)
    }
    fn eval(&self, eta: &SVector<f64, D>, phi: &mut DVector<f64>) {
        self.0.eval(eta, phi);
    }
    fn jacobian(&self, eta: &SVector<f64, D>, jac: &mut DMatrix<f64>) {
        self.0.jacobian(eta, jac);
    }
}

/// Monomials with 0, 1, 2, 3 and 4 variables and exponents up to 6 (the general branch).
/// Exponents up to 4 (3 and 4 included, several factors per monomial): the prepared values
/// come from the per-point power table.
fn tabled_basis() -> PolynomialBasis<5> {
    PolynomialBasis::new(
        vec![
            [0, 0, 0, 0, 0],
            [4, 0, 0, 0, 0],
            [0, 3, 0, 0, 1],
            [2, 0, 1, 0, 0],
            [3, 1, 2, 0, 0],
            [1, 1, 1, 1, 0],
            [0, 0, 2, 4, 1],
            [1, 2, 3, 4, 1],
        ],
        vec![1.5, -2.0, 0.25, 1.0, -0.5, 3.0, 0.125, 0.75],
    )
    .expect("valid basis")
}

/// At most two factors per monomial, a constant among them: the row-pair route of the
/// prepared `J v` (rows with 0, 1 and 2 entries).
fn pair_basis() -> PolynomialBasis<5> {
    PolynomialBasis::new(
        vec![
            [0, 0, 0, 0, 0],
            [1, 0, 0, 0, 0],
            [0, 1, 0, 0, 1],
            [0, 0, 2, 0, 0],
            [0, 3, 1, 0, 0],
            [0, 0, 0, 2, 2],
        ],
        vec![1.5, -2.0, 0.25, 1.0, -0.5, 3.0],
    )
    .expect("valid basis")
}

/// Exponents above 4 (6 and 5): the prepared values call `powu` per factor.
fn mixed_basis() -> PolynomialBasis<5> {
    PolynomialBasis::new(
        vec![
            [0, 0, 0, 0, 0],
            [1, 0, 0, 0, 0],
            [0, 6, 0, 0, 0],
            [2, 0, 1, 0, 0],
            [3, 1, 2, 0, 0],
            [1, 1, 1, 1, 0],
            [0, 0, 2, 5, 1],
        ],
        vec![1.5, -2.0, 0.25, 1.0, -0.5, 3.0, 0.125],
    )
    .expect("valid basis")
}

/// Entrywise `|a − b| <= 4 eps Σ|terms|` for `a = J v` computed two ways (`mag = |J| |v|`).
fn assert_products_close(a: &[f64], b: &[f64], mag: &[f64], what: &str) {
    for (i, ((x, y), m)) in a.iter().zip(b).zip(mag).enumerate() {
        let tol = 4.0 * f64::EPSILON * m;
        assert!(
            (x - y).abs() <= tol,
            "{what}[{i}]: {x} vs {y} (tol {tol:e})"
        );
    }
}

fn check_products<const D: usize, B: Basis<D>>(
    b: &B,
    eta: &SVector<f64, D>,
    v: &SVector<f64, D>,
    w: &DVector<f64>,
) {
    let n = b.len();
    let mut dense = DMatrix::from_element(n, D, f64::NAN);
    b.jacobian(eta, &mut dense);
    let abs = dense.abs();
    let expect_y = &dense * v;
    let expect_g = dense.transpose() * w;
    // Sparse route: the scratch is not needed (NaN-filled and wrongly sized on purpose).
    let mut scratch = DMatrix::from_element(1, 1, f64::NAN);
    let mut y = DVector::from_element(n, f64::NAN);
    b.jacobian_mul(eta, v, &mut scratch, &mut y);
    let g = b.jacobian_tr_mul(eta, w, &mut scratch);
    assert_products_close(
        y.as_slice(),
        expect_y.as_slice(),
        (&abs * v.abs()).as_slice(),
        "J v",
    );
    assert_products_close(
        g.as_slice(),
        expect_g.as_slice(),
        (abs.transpose() * w.abs()).as_slice(),
        "J^T w",
    );
}

/// The prepared products ([`Basis::prepare`] once, then both products) equal the one-shot
/// products to round-off (they may multiply the factors in another order), also from a scratch
/// of the wrong size and after another point: each component within `1e-14` of the sum of the
/// magnitudes of its terms (`|J| |v|`, `|J|ᵀ |w|`).
fn check_prepared<const D: usize, B: Basis<D>>(
    b: &B,
    eta: &SVector<f64, D>,
    v: &SVector<f64, D>,
    w: &DVector<f64>,
) {
    let n = b.len();
    let mut scratch = DMatrix::from_element(n, D, f64::NAN);
    let mut y = DVector::from_element(n, f64::NAN);
    b.jacobian_mul(eta, v, &mut scratch, &mut y);
    let g = b.jacobian_tr_mul(eta, w, &mut scratch);
    let mut dense = DMatrix::zeros(n, D);
    b.jacobian(eta, &mut dense);
    let abs = dense.abs();
    let y_mag = &abs * v.abs();
    // A short `w` takes the first rows (the products' zip ends there).
    let g_mag = abs.rows(0, w.len().min(n)).transpose() * w.rows(0, w.len().min(n)).abs();
    let mut jac = DMatrix::from_element(2, 1, f64::NAN);
    b.prepare(&(eta * 0.5 + v), &mut jac);
    b.prepare(eta, &mut jac);
    let mut yp = DVector::from_element(1, f64::NAN);
    b.prepared_mul(&jac, v, &mut yp);
    let gp = b.prepared_tr_mul(&jac, w);
    for k in 0..n {
        let tol = 1e-14 * y_mag[k] + f64::MIN_POSITIVE;
        assert!(
            (y[k] - yp[k]).abs() <= tol,
            "J v prepared, row {k}: {} vs {}",
            y[k],
            yp[k]
        );
    }
    for d in 0..D {
        let tol = 1e-14 * g_mag[d] + f64::MIN_POSITIVE;
        assert!(
            (g[d] - gp[d]).abs() <= tol,
            "J^T w prepared, {d}: {} vs {}",
            g[d],
            gp[d]
        );
    }
}

fn vec_in<const D: usize>(range: f64) -> impl Strategy<Value = SVector<f64, D>> {
    prop::collection::vec(-range..range, D).prop_map(|v| SVector::from_column_slice(&v))
}

fn dvec_in(n: usize, range: f64) -> impl Strategy<Value = DVector<f64>> {
    prop::collection::vec(-range..range, n).prop_map(DVector::from_vec)
}

proptest! {
    #[test]
    fn paper_sparse_products_match_the_dense_jacobian(
        eta in vec_in::<8>(2.0), v in vec_in::<8>(3.0), w in dvec_in(23, 3.0)
    ) {
        let b = PolynomialBasis::<8>::paper();
        check_products(&b, &eta, &v, &w);
        check_prepared(&b, &eta, &v, &w);
        check_products(&DenseOnly(b.clone()), &eta, &v, &w);
        check_prepared(&DenseOnly(b), &eta, &v, &w);
    }

    #[test]
    fn quadratic_sparse_products_match_the_dense_jacobian(
        eta in vec_in::<4>(2.0), v in vec_in::<4>(3.0), w in dvec_in(10, 3.0)
    ) {
        check_products(&PolynomialBasis::<4>::quadratic().expect("basis"), &eta, &v, &w);
        check_prepared(&PolynomialBasis::<4>::quadratic().expect("basis"), &eta, &v, &w);
    }

    #[test]
    fn tabled_monomial_sparse_products_match_the_dense_jacobian(
        eta in vec_in::<5>(1.5), v in vec_in::<5>(3.0), w in dvec_in(8, 3.0)
    ) {
        let b = tabled_basis();
        check_products(&b, &eta, &v, &w);
        check_prepared(&b, &eta, &v, &w);
        let p = pair_basis();
        let wp = DVector::from_column_slice(&w.as_slice()[..6]);
        check_products(&p, &eta, &v, &wp);
        check_prepared(&p, &eta, &v, &wp);
    }

    #[test]
    fn general_monomial_sparse_products_match_the_dense_jacobian(
        eta in vec_in::<5>(1.5), v in vec_in::<5>(3.0), w in dvec_in(7, 3.0)
    ) {
        let b = mixed_basis();
        check_products(&b, &eta, &v, &w);
        check_prepared(&b, &eta, &v, &w);
        check_products(&DenseOnly(b), &eta, &v, &w);
    }
}

#[test]
fn sparse_products_are_exact_at_zero_coordinates() {
    // eta_v = 0 makes many entries zero; the sparse route must not divide.
    let b = mixed_basis();
    let eta = SVector::<f64, 5>::new(0.0, 1.3, 0.0, -0.7, 0.0);
    let v = SVector::<f64, 5>::new(1.0, -2.0, 0.5, 3.0, -1.0);
    let w = DVector::from_vec(vec![1.0, 2.0, -1.0, 0.5, 0.25, -3.0, 2.0]);
    check_products(&b, &eta, &v, &w);
    check_prepared(&b, &eta, &v, &w);
    check_prepared(&tabled_basis(), &eta, &v, &DVector::from_element(8, 1.5));
    check_prepared(&pair_basis(), &eta, &v, &DVector::from_element(6, -0.5));
    // A short `w` ends the transposed product where the one-shot route's zip ends.
    let short = DVector::from_vec(vec![1.0, 2.0, -1.0, 0.5]);
    check_prepared(&b, &eta, &v, &short);
}

// ---- the law: fast = reference ----

/// A nonlinear, time-varying problem in the critic's form (D = 8, M = 2), shaped like the
/// paper's: `eta = [e; x_r]`, a manipulator-like `G = [0; M(q2)⁻¹; 0]`, friction `tanh`, a
/// reference oscillator and a log-barrier state cost with a shrinking funnel.
#[derive(Clone, Copy)]
struct Arm {
    r: Matrix2<f64>,
    /// The cost's input weight is `r_factor · R` (1 = separable with the critic's `R`).
    r_factor: f64,
    /// Scales the drift (a "changed" problem for `refresh_slot_cache`).
    drift_scale: f64,
}

impl Arm {
    fn new() -> Self {
        Self {
            r: Matrix2::new(2.0, 0.3, 0.3, 1.0),
            r_factor: 1.0,
            drift_scale: 1.0,
        }
    }
    fn mass_inv(eta: &SVector<f64, 8>) -> Matrix2<f64> {
        let c = (eta[1] + eta[5]).cos();
        let m = Matrix2::new(3.4 + 0.48 * c, 0.2 + 0.24 * c, 0.2 + 0.24 * c, 0.2);
        m.try_inverse().unwrap_or_else(Matrix2::zeros)
    }
    fn bound(t: f64) -> f64 {
        1.5 + 2.0 * (-t).exp()
    }
}

impl Problem<8, 2> for Arm {
    fn drift(&self, eta: &SVector<f64, 8>, t: f64) -> SVector<f64, 8> {
        let mi = Self::mass_inv(eta);
        let qd = SVector::<f64, 2>::new(eta[2] + eta[6], eta[3] + eta[7]);
        let s = (eta[1] + eta[5]).sin();
        let fric = SVector::<f64, 2>::new(
            5.3 * qd[0] + 8.45 * qd[0].tanh() - 0.24 * s * qd[1] * qd[1],
            1.1 * qd[1] + 2.35 * qd[1].tanh() + 0.24 * s * qd[0] * qd[0],
        );
        let acc = -(mi * fric) * (1.0 + 0.1 * t.sin());
        let k = self.drift_scale;
        SVector::<f64, 8>::from_column_slice(&[
            k * eta[2],
            k * eta[3],
            k * (acc[0] + 4.0 * eta[4]),
            k * (acc[1] + eta[5]),
            eta[6],
            eta[7],
            -4.0 * eta[4],
            -eta[5],
        ])
    }
    fn input_matrix(&self, eta: &SVector<f64, 8>, _t: f64) -> SMatrix<f64, 8, 2> {
        let mut g = SMatrix::<f64, 8, 2>::zeros();
        g.fixed_view_mut::<2, 2>(2, 0)
            .copy_from(&Self::mass_inv(eta));
        g
    }
    fn running_cost(
        &self,
        eta: &SVector<f64, 8>,
        mu: &SVector<f64, 2>,
        t: f64,
    ) -> Result<f64, CostUndefined> {
        let b = Self::bound(t);
        let mut q = 0.0;
        for i in 0..4 {
            let z = eta[i] / b;
            if z.abs() >= 1.0 {
                return Err(CostUndefined {
                    index: i + 1,
                    time: t,
                    value: eta[i],
                    bound: b,
                });
            }
            q += 0.5 * ((1.0 + z) / (1.0 - z)).ln().powi(2);
        }
        Ok(q + self.r_factor * mu.dot(&(self.r * mu)))
    }
}

/// A buffer history: the points offered (every 10 ms) and the weights each was offered
/// under (the policy moves while the buffer fills).
#[derive(Debug, Clone)]
struct History {
    points: Vec<SVector<f64, 8>>,
    w_rec: DVector<f64>,
    w_drift: DVector<f64>,
}

fn history(count: usize) -> impl Strategy<Value = History> {
    (
        prop::collection::vec(vec_in::<8>(1.0), count),
        dvec_in(23, 1.0),
        dvec_in(23, 0.1),
    )
        .prop_map(|(points, w_rec, w_drift)| History {
            points,
            w_rec,
            w_drift,
        })
}

type Arm8 = Critic<PolynomialBasis<8>, 8, 2>;

fn arm_critic(replay: Replay, recorder: RecorderKind, capacity: usize, normalise: bool) -> Arm8 {
    Critic::new(
        PolynomialBasis::<8>::paper(),
        LawSettings {
            k_c: 100.0,
            k_e: 10.0,
            normalise,
            step_check: StepCheck::Off,
            ..LawSettings::default()
        },
        BufferSettings {
            capacity,
            recorder,
            replay,
            normalise,
            ..BufferSettings::default()
        },
        Arm::new().r,
    )
    .expect("valid critic")
}

/// Offers the history's points; returns how many offers swapped a slot.
fn replay_history(c: &mut Arm8, p: &Arm, h: &History) -> usize {
    let mut swaps = 0;
    for (k, eta) in h.points.iter().enumerate() {
        let w = &h.w_rec + &h.w_drift * (k as f64);
        let outcome = c.offer(p, 0.01 * k as f64, eta, &w).expect("offer");
        if matches!(outcome, OfferOutcome::Swapped { .. }) {
            swaps += 1;
        }
    }
    swaps
}

/// `|fast − reference| / |reference|` (the reference is never ~0 here: k_c > 0 and random W).
fn rel(fast: &DVector<f64>, reference: &DVector<f64>) -> f64 {
    (fast - reference).norm() / reference.norm()
}

/// Tolerance of the equality tests: both routes are backward stable evaluations of the same
/// formulas in a different grouping (`J (F + G mu)` vs `J F + (J G) mu`); measured ≤ 1e-14
/// relative on these cases; 1e-12 leaves room for cancellation.
const EQ_TOL: f64 = 1e-12;

#[allow(clippy::too_many_arguments)]
fn check_law_agrees(
    replay: Replay,
    recorder: RecorderKind,
    capacity: usize,
    normalise: bool,
    h: &History,
    w: &DVector<f64>,
    eta: &SVector<f64, 8>,
    t: f64,
) -> usize {
    let p = Arm::new();
    let mut c = arm_critic(replay, recorder, capacity, normalise);
    let swaps = replay_history(&mut c, &p, h);
    let (mut fast, mut reference) = (DVector::zeros(23), DVector::zeros(23));
    let ev = c.wdot(&p, eta, t, w, &mut fast).expect("wdot");
    let y_fast = c.regressor().clone();
    let ev_ref = c
        .wdot_reference(&p, eta, t, w, &mut reference)
        .expect("wdot_reference");
    let y_ref = c.regressor().clone();
    assert!(
        rel(&fast, &reference) <= EQ_TOL,
        "{replay:?} W_dot: rel {:e}\n{fast}\n{reference}",
        rel(&fast, &reference)
    );
    assert!(rel(&y_fast, &y_ref) <= EQ_TOL);
    assert!(
        (ev.residual - ev_ref.residual).abs() <= EQ_TOL * (ev_ref.theta + y_ref.norm() * w.norm())
    );
    assert!((ev.mu - ev_ref.mu).norm() <= EQ_TOL * ev_ref.mu.norm().max(1e-300));
    // Rows, HJB residual, diagnostics: cached vs full re-evaluation.
    let rows = c.current_rows(&p, w).expect("rows").clone();
    let rms = c.hjb_residual_rms(&p, w).expect("rms");
    let (rows_ref, ss_ref) = c.current_rows_reference(&p, w).expect("rows reference");
    let rows_ref = rows_ref.clone();
    let rms_ref = (ss_ref / rows_ref.nrows() as f64).sqrt();
    assert!((&rows - &rows_ref).norm() <= EQ_TOL * rows_ref.norm());
    assert!(
        (rms - rms_ref).abs() <= EQ_TOL * rms_ref,
        "{rms} vs {rms_ref}"
    );
    let d = c.diagnostics(&p, w).expect("diagnostics");
    assert_eq!(d.stored, rows_ref.nrows());
    swaps
}

fn eta_now() -> impl Strategy<Value = SVector<f64, 8>> {
    vec_in::<8>(1.0)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Paper sizes (N = 23, P = 25), SV-max recorder (appends only, [R6]).
    #[test]
    fn wdot_equals_reference_paper_sizes(
        h in history(40), w in dvec_in(23, 2.0), eta in eta_now(), t in 0.0..5.0f64,
        normalise in any::<bool>(),
    ) {
        for replay in [Replay::Frozen, Replay::Reevaluated] {
            check_law_agrees(
                replay, RecorderKind::SvMax { eps_new: 0.1 }, 25, normalise, &h, &w, &eta, t,
            );
        }
    }

    /// A small buffer with the rank-aware recorder, so that slots are swapped.
    #[test]
    fn wdot_equals_reference_after_swaps(
        h in history(40), w in dvec_in(23, 2.0), eta in eta_now(), t in 0.0..5.0f64,
        normalise in any::<bool>(),
    ) {
        for replay in [Replay::Frozen, Replay::Reevaluated] {
            check_law_agrees(
                replay,
                RecorderKind::SvMaxRank { rank: 6, eps_new: 0.1 },
                8,
                normalise,
                &h,
                &w,
                &eta,
                t,
            );
        }
    }
}

/// Deterministic history (no randomness in test bodies).
fn fixed_history(count: usize) -> History {
    let points = (0..count)
        .map(|k| {
            let k = k as f64;
            SVector::<f64, 8>::from_fn(|i, _| (0.7 * k + 1.3 * i as f64 + 0.2).sin() * 0.9)
        })
        .collect();
    History {
        points,
        w_rec: DVector::from_fn(23, |i, _| (0.37 * i as f64).cos() * 0.5),
        w_drift: DVector::from_fn(23, |i, _| 0.01 * (0.5 * i as f64).sin()),
    }
}

#[test]
fn the_swap_hook_is_exercised_and_the_cache_follows_it() {
    let h = fixed_history(60);
    let w = DVector::from_fn(23, |i, _| (1.1 * i as f64).sin());
    let eta = SVector::<f64, 8>::from_fn(|i, _| 0.1 * (i as f64 + 1.0));
    let swaps = check_law_agrees(
        Replay::Reevaluated,
        RecorderKind::SvMaxRank {
            rank: 6,
            eps_new: 0.1,
        },
        8,
        false,
        &h,
        &w,
        &eta,
        1.5,
    );
    assert!(
        swaps > 0,
        "no swap happened: the test would not cover the hook"
    );
}

#[test]
fn refresh_slot_cache_switches_the_stored_points_to_another_problem() {
    let h = fixed_history(30);
    let p = Arm::new();
    let mut c = arm_critic(
        Replay::Reevaluated,
        RecorderKind::SvMax { eps_new: 0.1 },
        25,
        false,
    );
    replay_history(&mut c, &p, &h);
    let w = DVector::from_fn(23, |i, _| (0.3 * i as f64).cos());
    let eta = SVector::<f64, 8>::from_fn(|i, _| 0.05 * i as f64);
    let changed = Arm {
        drift_scale: 1.7,
        ..p
    };
    let (mut fast, mut reference) = (DVector::zeros(23), DVector::zeros(23));
    // Before the refresh the stored points still use the problem they were offered with.
    c.wdot(&changed, &eta, 0.3, &w, &mut fast).expect("wdot");
    c.wdot_reference(&changed, &eta, 0.3, &w, &mut reference)
        .expect("reference");
    assert!(rel(&fast, &reference) > 1e-6);
    c.refresh_slot_cache(&changed, &w).expect("refresh");
    c.wdot(&changed, &eta, 0.3, &w, &mut fast).expect("wdot");
    assert!(rel(&fast, &reference) <= EQ_TOL);
}

// ---- the cost-separability check ----

#[test]
fn a_cost_with_another_r_is_refused_at_insertion() {
    let p = Arm {
        r_factor: 2.0,
        ..Arm::new()
    };
    let eta = SVector::<f64, 8>::from_fn(|i, _| 0.3 - 0.05 * i as f64);
    let w = DVector::from_fn(23, |i, _| 0.2 + 0.01 * i as f64);
    let mut c = arm_critic(
        Replay::Reevaluated,
        RecorderKind::SvMax { eps_new: 0.1 },
        25,
        false,
    );
    let ev = c.evaluate(&p, &eta, 0.7, &w).expect("evaluate");
    let mu_r_mu = ev.mu.dot(&(Arm::new().r * ev.mu));
    assert!(mu_r_mu > 1e-6, "the policy must act for the check to bite");
    let q = p.state_cost(&eta, 0.7).expect("state cost");
    match c.offer(&p, 0.7, &eta, &w) {
        Err(Error::CostNotSeparable {
            time,
            expected,
            got,
        }) => {
            assert!((time - 0.7).abs() <= 0.0);
            assert!((expected - (q + mu_r_mu)).abs() <= 1e-12 * expected);
            assert!((got - (q + 2.0 * mu_r_mu)).abs() <= 1e-12 * got);
        }
        other => panic!("expected CostNotSeparable, got {other:?}"),
    }
    assert_eq!(c.buffer().stored(), 0, "nothing is stored on the error");
    // The separable problem is accepted at the same point.
    assert!(matches!(
        c.offer(&Arm::new(), 0.7, &eta, &w),
        Ok(OfferOutcome::Appended(0))
    ));
    // With mu = 0 (W = 0) the check is vacuous (documented).
    let mut c0 = arm_critic(
        Replay::Reevaluated,
        RecorderKind::SvMax { eps_new: 0.1 },
        25,
        false,
    );
    assert!(c0.offer(&p, 0.7, &eta, &DVector::zeros(23)).is_ok());
    // Frozen does not rely on the split and does not check it.
    let mut f = arm_critic(
        Replay::Frozen,
        RecorderKind::SvMax { eps_new: 0.1 },
        25,
        false,
    );
    assert!(f.offer(&p, 0.7, &eta, &w).is_ok());
}

/// A problem whose `state_cost` override disagrees with its running cost.
struct BadStateCost(Arm);

impl Problem<8, 2> for BadStateCost {
    fn drift(&self, eta: &SVector<f64, 8>, t: f64) -> SVector<f64, 8> {
        self.0.drift(eta, t)
    }
    fn input_matrix(&self, eta: &SVector<f64, 8>, t: f64) -> SMatrix<f64, 8, 2> {
        self.0.input_matrix(eta, t)
    }
    fn running_cost(
        &self,
        eta: &SVector<f64, 8>,
        mu: &SVector<f64, 2>,
        t: f64,
    ) -> Result<f64, CostUndefined> {
        self.0.running_cost(eta, mu, t)
    }
    fn state_cost(&self, eta: &SVector<f64, 8>, t: f64) -> Result<f64, CostUndefined> {
        Ok(self.0.state_cost(eta, t)? * (1.0 + 1e-6))
    }
}

#[test]
fn an_inconsistent_state_cost_override_is_refused() {
    let eta = SVector::<f64, 8>::from_fn(|i, _| 0.4 - 0.1 * i as f64);
    let w = DVector::from_fn(23, |i, _| 0.1 * (i as f64).cos());
    let mut c = arm_critic(
        Replay::Reevaluated,
        RecorderKind::SvMax { eps_new: 0.1 },
        25,
        false,
    );
    let e = c
        .offer(&BadStateCost(Arm::new()), 0.2, &eta, &w)
        .expect_err("inconsistent state cost");
    assert!(matches!(e, Error::CostNotSeparable { .. }), "{e}");
    assert_eq!(c.buffer().stored(), 0);
}

// ---- the offer: lazy rows = rows at every offer ----

/// Bits of a vector (equality tests: `==` on floats is denied by the lints).
fn bit_pattern(v: &DVector<f64>) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// `Critic::offer` (rows and candidate data only when the recorder needs them, `λ_max(S)` only
/// when the buffer changes) against `Critic::offer_reference` (everything at every offer), for
/// every recorder and both readings: the same outcomes, the same stored points and regressors,
/// the same `Ẇ` bit for bit afterwards, and `λ_max(S)` equal to the power iteration's accuracy
/// after every change.
fn check_offer_agrees(replay: Replay, recorder: RecorderKind, capacity: usize, h: &History) {
    let p = Arm::new();
    let mut fast = arm_critic(replay, recorder, capacity, false);
    let mut reference = arm_critic(replay, recorder, capacity, false);
    for (k, eta) in h.points.iter().enumerate() {
        let w = &h.w_rec + &h.w_drift * (k as f64);
        let t = 0.05 * k as f64;
        let a = fast.offer(&p, t, eta, &w).expect("offer");
        let b = reference
            .offer_reference(&p, t, eta, &w)
            .expect("offer_reference");
        assert_eq!(a, b, "{replay:?} {recorder:?} offer {k}");
        if matches!(a, OfferOutcome::Appended(_) | OfferOutcome::Swapped { .. }) {
            // λ_max(S) of the buffer now (Reevaluated: rows under this offer's W), exactly.
            let rows = match replay {
                Replay::Frozen => fast.buffer().rows(),
                Replay::Reevaluated => fast.current_rows(&p, &w).expect("rows").clone(),
            };
            let lam = (rows.transpose() * &rows)
                .symmetric_eigen()
                .eigenvalues
                .max();
            // Both are the power iteration's estimate `ρ + |Sv − ρv|` (at most 1000 warm-started
            // iterations; the reference refreshes at every offer, the fast route only at
            // changes): within 0.1 % of the exact value on these random buffers, whose small
            // gaps between the top eigenvalues converge slowly.
            for (what, est) in [
                ("fast", fast.replay_lambda_max()),
                ("reference", reference.replay_lambda_max()),
            ] {
                assert!(
                    (est - lam).abs() <= 1e-3 * lam,
                    "{what} λ {est} vs exact {lam}"
                );
            }
        }
    }
    assert_eq!(fast.buffer().stored(), reference.buffer().stored());
    assert_eq!(fast.buffer().swaps(), reference.buffer().swaps());
    for (a, b) in fast.buffer().slots().iter().zip(reference.buffer().slots()) {
        assert_eq!(bit_pattern(&a.y), bit_pattern(&b.y));
        assert_eq!(a.t.to_bits(), b.t.to_bits());
    }
    let eta = SVector::<f64, 8>::from_fn(|i, _| 0.1 * (i as f64 + 1.0));
    let w = &h.w_rec * 0.5;
    let (mut of, mut or) = (DVector::zeros(23), DVector::zeros(23));
    fast.wdot(&p, &eta, 1.0, &w, &mut of).expect("wdot");
    reference.wdot(&p, &eta, 1.0, &w, &mut or).expect("wdot");
    assert_eq!(
        bit_pattern(&of),
        bit_pattern(&or),
        "{replay:?} {recorder:?} W_dot"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn lazy_offers_equal_the_reference_offers(h in history(60)) {
        for replay in [Replay::Frozen, Replay::Reevaluated] {
            check_offer_agrees(replay, RecorderKind::SvMax { eps_new: 0.1 }, 25, &h);
            check_offer_agrees(replay, RecorderKind::SvMaxRank { rank: 6, eps_new: 0.1 }, 8, &h);
            check_offer_agrees(replay, RecorderKind::Schedule { period: 0.1 }, 12, &h);
        }
    }
}

#[test]
fn lazy_offers_swap_and_agree_on_a_fixed_history() {
    let h = fixed_history(80);
    for replay in [Replay::Frozen, Replay::Reevaluated] {
        check_offer_agrees(
            replay,
            RecorderKind::SvMaxRank {
                rank: 6,
                eps_new: 0.1,
            },
            8,
            &h,
        );
    }
    // The case is meaningful: the rank-aware recorder swaps on it.
    let p = Arm::new();
    let mut c = arm_critic(
        Replay::Reevaluated,
        RecorderKind::SvMaxRank {
            rank: 6,
            eps_new: 0.1,
        },
        8,
        false,
    );
    assert!(
        replay_history(&mut c, &p, &h) > 0,
        "no swap on the fixed history"
    );
}

/// The sliding schedule (`BufferSettings::sliding`) replaces slots in turn: the cached slot data
/// of the `Reevaluated` reading must follow every replacement. Checked against the reference
/// implementation (every stored point re-evaluated through the problem), both readings, after
/// a dozen replacements.
#[test]
fn a_sliding_schedule_agrees_with_the_reference_after_replacements() {
    let h = fixed_history(80);
    let p = Arm::new();
    let w = &h.w_rec * 0.7;
    let eta = SVector::<f64, 8>::from_fn(|i, _| 0.1 * (i as f64 + 1.0));
    for replay in [Replay::Frozen, Replay::Reevaluated] {
        let mut c = Critic::new(
            PolynomialBasis::<8>::paper(),
            LawSettings {
                k_c: 100.0,
                k_e: 10.0,
                step_check: StepCheck::Off,
                ..LawSettings::default()
            },
            BufferSettings {
                capacity: 4,
                recorder: RecorderKind::Schedule { period: 0.05 },
                replay,
                sliding: true,
                ..BufferSettings::default()
            },
            p.r,
        )
        .expect("valid critic");
        // Offers every 10 ms over 0.8 s: 16 scheduled instants, 4 slots, 12 replacements.
        let swaps = replay_history(&mut c, &p, &h);
        assert_eq!(swaps, 12, "{replay:?}");
        let mut times: Vec<f64> = c.buffer().slots().iter().map(|s| s.t).collect();
        times.sort_by(f64::total_cmp);
        for (i, &t) in times.iter().enumerate() {
            assert!(
                (t - 0.05 * (12 + i) as f64).abs() < 1e-9,
                "{replay:?} {times:?}"
            );
        }
        let (mut fast, mut reference) = (DVector::zeros(23), DVector::zeros(23));
        c.wdot(&p, &eta, 0.9, &w, &mut fast).expect("wdot");
        c.wdot_reference(&p, &eta, 0.9, &w, &mut reference)
            .expect("wdot_reference");
        assert!(
            rel(&fast, &reference) <= EQ_TOL,
            "{replay:?} W_dot: rel {:e}",
            rel(&fast, &reference)
        );
        let rows = c.current_rows(&p, &w).expect("rows").clone();
        let (rows_ref, _) = c.current_rows_reference(&p, &w).expect("rows reference");
        assert!(
            (&rows - rows_ref).norm() <= EQ_TOL * rows_ref.norm(),
            "{replay:?} rows"
        );
    }
}
