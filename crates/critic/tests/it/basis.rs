//! Bases: exact Jacobians (finite differences, dual numbers), the paper's 23 terms, the
//! quadratic bases' W* ordering, and validation errors.

use critic::{Basis, Error, PolynomialBasis};
use nalgebra::{DMatrix, DVector, SVector};
use num_dual::Dual64;
use proptest::prelude::*;

/// Independent generic evaluation of feature `k` from its exponent vector and scale.
fn dual_feature<const D: usize>(b: &PolynomialBasis<D>, k: usize, x: &[Dual64; D]) -> Dual64 {
    let p = b.exponents(k).copied().unwrap_or([0; D]);
    let mut acc = Dual64::from_re(b.scale(k).unwrap_or(0.0));
    for (v, &e) in p.iter().enumerate() {
        for _ in 0..e {
            acc *= x[v];
        }
    }
    acc
}

/// Jacobian by forward-mode dual numbers, one seed direction per coordinate.
fn dual_jacobian<const D: usize>(b: &PolynomialBasis<D>, eta: &SVector<f64, D>) -> DMatrix<f64> {
    let n = b.len();
    let mut jac = DMatrix::zeros(n, D);
    for v in 0..D {
        let x: [Dual64; D] =
            std::array::from_fn(|i| Dual64::new(eta[i], if i == v { 1.0 } else { 0.0 }));
        for k in 0..n {
            jac[(k, v)] = dual_feature(b, k, &x).eps;
        }
    }
    jac
}

fn fd_jacobian<const D: usize>(b: &PolynomialBasis<D>, eta: &SVector<f64, D>) -> DMatrix<f64> {
    let n = b.len();
    let mut jac = DMatrix::zeros(n, D);
    let (mut fp, mut fm) = (DVector::zeros(n), DVector::zeros(n));
    for v in 0..D {
        let h = 1e-5 * (1.0 + eta[v].abs());
        let (mut ep, mut em) = (*eta, *eta);
        ep[v] += h;
        em[v] -= h;
        b.eval(&ep, &mut fp);
        b.eval(&em, &mut fm);
        for k in 0..n {
            jac[(k, v)] = (fp[k] - fm[k]) / (2.0 * h);
        }
    }
    jac
}

fn analytic<const D: usize>(b: &PolynomialBasis<D>, eta: &SVector<f64, D>) -> DMatrix<f64> {
    // Pre-fill with NaN: the Jacobian must write every entry.
    let mut jac = DMatrix::from_element(b.len(), D, f64::NAN);
    b.jacobian(eta, &mut jac);
    jac
}

/// `|a − b| <= atol + rtol |b|` entrywise.
fn assert_close(a: &DMatrix<f64>, b: &DMatrix<f64>, rtol: f64, atol: f64, what: &str) {
    assert_eq!(a.shape(), b.shape(), "{what}: shape");
    for (i, (x, y)) in a.iter().zip(b.iter()).enumerate() {
        assert!(
            (x - y).abs() <= atol + rtol * y.abs(),
            "{what}: entry {i}: {x} vs {y}"
        );
    }
}

fn eta8() -> impl Strategy<Value = SVector<f64, 8>> {
    proptest::array::uniform8(-2.0..2.0f64).prop_map(SVector::from)
}

proptest! {
    /// Paper basis: analytic = dual numbers to round-off (values <= 2^4·½, so 1e-12 absolute).
    #[test]
    fn paper_jacobian_matches_dual_numbers(eta in eta8()) {
        let b = PolynomialBasis::<8>::paper();
        assert_close(&analytic(&b, &eta), &dual_jacobian(&b, &eta), 1e-13, 1e-13, "dual");
    }

    /// Paper basis: analytic = central differences. Truncation error h²/6·|f'''| with
    /// h = 1e-5(1+|x|) and |f'''| <= 3·4·2·... < 100 gives < 1e-7; round-off eps·|f|/h < 1e-9.
    #[test]
    fn paper_jacobian_matches_finite_differences(eta in eta8()) {
        let b = PolynomialBasis::<8>::paper();
        assert_close(&analytic(&b, &eta), &fd_jacobian(&b, &eta), 1e-7, 1e-7, "fd");
    }

    /// The other named tracking bases: analytic = dual numbers and = central differences
    /// (the extended basis has three-factor terms, the general path of the Jacobian).
    #[test]
    fn named_tracking_jacobians_match_dual_numbers_and_fd(eta in eta8()) {
        for b in [PolynomialBasis::<8>::quadratic_e(), PolynomialBasis::<8>::extended()] {
            let a = analytic(&b, &eta);
            assert_close(&a, &dual_jacobian(&b, &eta), 1e-13, 1e-13, "dual");
            assert_close(&a, &fd_jacobian(&b, &eta), 1e-7, 1e-7, "fd");
            // The sparse products agree with the dense Jacobian.
            let v = SVector::<f64, 8>::from_fn(|i, _| eta[(i + 3) % 8] - 0.5);
            let mut y = DVector::zeros(b.len());
            let mut scratch = DMatrix::zeros(0, 0);
            b.jacobian_mul(&eta, &v, &mut scratch, &mut y);
            let dense = &a * v;
            for k in 0..b.len() {
                prop_assert!((y[k] - dense[k]).abs() <= 1e-12 * (1.0 + dense[k].abs()));
            }
        }
    }

    /// `V = eᵀPe` is in the span of `quadratic_e` and of `extended` with the weights their
    /// docs give; the paper's basis misses it off the reference manifold.
    #[test]
    fn representable_bases_hold_the_linearised_value(
        p in proptest::array::uniform10(-3.0..3.0f64),
        eta in eta8(),
    ) {
        let pm = nalgebra::Matrix4::new(
            p[0], p[1], p[2], p[3], p[1], p[4], p[5], p[6], p[2], p[5], p[7], p[8], p[3], p[6],
            p[8], p[9],
        );
        let e = eta.rows(0, 4).into_owned();
        let v = (e.transpose() * pm * e)[0];
        let value = |b: &PolynomialBasis<8>, w: &[f64]| {
            let mut phi = DVector::zeros(b.len());
            b.eval(&eta, &mut phi);
            DVector::from_column_slice(w).dot(&phi)
        };
        let (p11, p12, p13, p14, p22, p23, p24, p33, p34, p44) =
            (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9]);
        let wq = [p11, 2.0 * p12, 2.0 * p13, 2.0 * p14, p22, 2.0 * p23, 2.0 * p24, p33, 2.0 * p34, p44];
        let q = PolynomialBasis::<8>::quadratic_e();
        prop_assert!((value(&q, &wq) - v).abs() <= 1e-12 * (1.0 + v.abs()));
        let mut we = vec![0.0; 35];
        we[..6].copy_from_slice(&[2.0 * p11, 2.0 * p22, 2.0 * p13, 2.0 * p14, 2.0 * p23, 2.0 * p24]);
        we[23..27].copy_from_slice(&[2.0 * p33, 2.0 * p44, 2.0 * p12, 2.0 * p34]);
        let x = PolynomialBasis::<8>::extended();
        prop_assert!((value(&x, &we) - v).abs() <= 1e-12 * (1.0 + v.abs()));
    }

    /// Arbitrary monomials (exponents 0..=4 in 3 variables, random scales), including zeros of
    /// the variables (no division in the Jacobian).
    #[test]
    fn random_basis_jacobian_matches_dual_and_fd(
        exps in proptest::collection::vec(proptest::array::uniform3(0u32..=4), 1..12),
        scale in 0.1..3.0f64,
        x in proptest::array::uniform3(prop_oneof![Just(0.0), -1.5..1.5f64]),
    ) {
        let mut uniq: Vec<[u32; 3]> = Vec::new();
        for p in exps {
            if !uniq.contains(&p) {
                uniq.push(p);
            }
        }
        let scales: Vec<f64> = (0..uniq.len()).map(|k| scale * (1.0 + k as f64)).collect();
        let b = PolynomialBasis::<3>::new(uniq, scales).expect("valid basis");
        let eta = SVector::<f64, 3>::from(x);
        let a = analytic(&b, &eta);
        assert_close(&a, &dual_jacobian(&b, &eta), 1e-12, 1e-12, "dual");
        assert_close(&a, &fd_jacobian(&b, &eta), 1e-6, 1e-6, "fd");
    }

    /// quadratic(): `W*ᵀ Phi(x) = xᵀPx` with `W* = [P11, 2P12, P13*2, P22, 2P23, P33]`.
    #[test]
    fn quadratic_weights_represent_xtpx(
        p in proptest::array::uniform6(-3.0..3.0f64),
        x in proptest::array::uniform3(-2.0..2.0f64),
    ) {
        let pm = nalgebra::Matrix3::new(p[0], p[1], p[2], p[1], p[3], p[4], p[2], p[4], p[5]);
        let w = DVector::from_vec(vec![p[0], 2.0 * p[1], 2.0 * p[2], p[3], 2.0 * p[4], p[5]]);
        let b = PolynomialBasis::<3>::quadratic().expect("D = 3");
        let xv = SVector::<f64, 3>::from(x);
        let mut phi = DVector::zeros(b.len());
        b.eval(&xv, &mut phi);
        let v = (xv.transpose() * pm * xv)[0];
        prop_assert!((w.dot(&phi) - v).abs() <= 1e-12 * (1.0 + v.abs()));
    }
}

#[test]
fn paper_basis_has_the_23_terms_of_spec_4_in_order() {
    let b = PolynomialBasis::<8>::paper();
    let mut expected: Vec<(&str, f64)> = vec![
        ("eta1^2", 0.5),
        ("eta2^2", 0.5),
        ("eta1*eta3", 1.0),
        ("eta1*eta4", 1.0),
        ("eta2*eta3", 1.0),
        ("eta2*eta4", 1.0),
        ("eta1^2*eta2^2", 0.5),
    ];
    let tail: Vec<String> = (1..=4)
        .flat_map(|i| (5..=8).map(move |j| format!("eta{i}^2*eta{j}^2")))
        .collect();
    for name in &tail {
        expected.push((name.as_str(), 0.5));
    }
    assert_eq!(b.len(), 23);
    for (k, (name, scale)) in expected.iter().enumerate() {
        assert_eq!(b.name(k), *name, "feature {}", k + 1);
        let s = b.scale(k).expect("in range");
        assert!((s - scale).abs() < 1e-15, "scale of feature {}: {s}", k + 1);
    }
    // SPEC §10 relies on W17 = eta3^2*eta6^2, W19 = eta3^2*eta8^2, W21/W23 for eta4.
    assert_eq!(b.name(16), "eta3^2*eta6^2");
    assert_eq!(b.name(18), "eta3^2*eta8^2");
    assert_eq!(b.name(20), "eta4^2*eta6^2");
    assert_eq!(b.name(22), "eta4^2*eta8^2");
    // Values at a point: Phi_3 = 2·½·eta1·eta3.
    let eta = SVector::<f64, 8>::from([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
    let mut phi = DVector::zeros(23);
    b.eval(&eta, &mut phi);
    assert!((phi[0] - 0.5).abs() < 1e-15);
    assert!((phi[2] - 3.0).abs() < 1e-15);
    assert!((phi[6] - 2.0).abs() < 1e-15);
    assert!((phi[22] - 0.5 * 16.0 * 64.0).abs() < 1e-12);
}

#[test]
fn quadratic_orderings_and_names() {
    let b = PolynomialBasis::<3>::quadratic().expect("D = 3");
    let names: Vec<String> = (0..b.len()).map(|k| b.name(k)).collect();
    assert_eq!(
        names,
        [
            "eta1^2",
            "eta1*eta2",
            "eta1*eta3",
            "eta2^2",
            "eta2*eta3",
            "eta3^2"
        ]
    );
    let x = PolynomialBasis::<2>::quadratic()
        .expect("D = 2")
        .with_variable_name("x");
    assert_eq!(x.names(), ["x1^2", "x1*x2", "x2^2"]);
    // Tracking: only the e part of eta = [e1, e2, xr1, xr2].
    let e = PolynomialBasis::<4>::quadratic_in(&[0, 1]).expect("valid vars");
    assert_eq!(e.names(), ["eta1^2", "eta1*eta2", "eta2^2"]);
    let eta = SVector::<f64, 4>::from([2.0, 3.0, 5.0, 7.0]);
    let mut jac = DMatrix::zeros(3, 4);
    e.jacobian(&eta, &mut jac);
    let want = DMatrix::from_row_slice(
        3,
        4,
        &[4.0, 0.0, 0.0, 0.0, 3.0, 2.0, 0.0, 0.0, 0.0, 6.0, 0.0, 0.0],
    );
    assert_close(&jac, &want, 0.0, 1e-15, "quadratic_in jacobian");
    // Order follows the given vars.
    let r = PolynomialBasis::<4>::quadratic_in(&[3, 1]).expect("valid vars");
    assert_eq!(r.names(), ["eta4^2", "eta2*eta4", "eta2^2"]);
}

#[test]
fn wrongly_sized_storage_is_resized_not_a_panic() {
    let b = PolynomialBasis::<8>::paper();
    let eta = SVector::<f64, 8>::from([0.3; 8]);
    let mut phi = DVector::zeros(2);
    b.eval(&eta, &mut phi);
    assert_eq!(phi.len(), 23);
    let mut jac = DMatrix::zeros(1, 1);
    b.jacobian(&eta, &mut jac);
    assert_eq!(jac.shape(), (23, 8));
    assert!(b.name(99).contains("out of range"));
}

#[test]
fn invalid_bases_are_errors() {
    let mismatch = PolynomialBasis::<2>::new(vec![[1, 0]], vec![1.0, 2.0]);
    assert!(matches!(
        mismatch,
        Err(Error::DimensionMismatch {
            expected: 1,
            got: 2,
            ..
        })
    ));
    let empty = PolynomialBasis::<2>::new(vec![], vec![]);
    assert!(matches!(empty, Err(Error::InvalidSetting { .. })));
    for bad in [0.0, f64::NAN, f64::INFINITY, -f64::INFINITY] {
        let r = PolynomialBasis::<2>::new(vec![[1, 0], [0, 1]], vec![1.0, bad]);
        assert!(
            matches!(&r, Err(Error::InvalidSetting { name, .. }) if name == "basis scale 2"),
            "scale {bad}: {r:?}"
        );
    }
    let dup = PolynomialBasis::<2>::new(vec![[1, 1], [2, 0], [1, 1]], vec![1.0, 1.0, 2.0]);
    assert!(
        matches!(&dup, Err(Error::InvalidSetting { name, value, .. })
        if name == "basis feature 3" && (*value - 1.0).abs() < 1e-15)
    );
    let huge = PolynomialBasis::<1>::new(vec![[65]], vec![1.0]);
    assert!(matches!(huge, Err(Error::InvalidSetting { .. })));
    assert!(PolynomialBasis::<3>::quadratic_in(&[]).is_err());
    assert!(PolynomialBasis::<3>::quadratic_in(&[3]).is_err());
    assert!(PolynomialBasis::<3>::quadratic_in(&[1, 1]).is_err());
    assert!(PolynomialBasis::<0>::quadratic().is_err());
    // The constant monomial is allowed and named "1".
    let c = PolynomialBasis::<2>::new(vec![[0, 0], [1, 0]], vec![1.0, 1.0]).expect("valid");
    assert_eq!(c.name(0), "1");
}

#[test]
fn extended_basis_is_the_paper_basis_then_the_twelve_missing_terms() {
    let paper = PolynomialBasis::<8>::paper();
    let x = PolynomialBasis::<8>::extended();
    assert_eq!(x.len(), 35);
    for k in 0..23 {
        assert_eq!(x.name(k), paper.name(k));
        assert_eq!(x.exponents(k), paper.exponents(k));
        assert_eq!(x.scale(k), paper.scale(k));
    }
    let tail: Vec<String> = (23..35).map(|k| x.name(k)).collect();
    let mut expected = vec![
        "eta3^2".to_string(),
        "eta4^2".into(),
        "eta1*eta2".into(),
        "eta3*eta4".into(),
    ];
    for (a, b) in [(1, 2), (3, 4)] {
        for j in 5..=8 {
            expected.push(format!("eta{a}*eta{b}*eta{j}^2"));
        }
    }
    assert_eq!(tail, expected);
    let q = PolynomialBasis::<8>::quadratic_e();
    assert_eq!(q.len(), 10);
    assert_eq!(
        q.names()[..4],
        ["eta1^2", "eta1*eta2", "eta1*eta3", "eta1*eta4"]
    );
    // Same features as the general constructor on the error coordinates.
    assert_eq!(
        q.names(),
        PolynomialBasis::<8>::quadratic_in(&[0, 1, 2, 3])
            .expect("valid")
            .names()
    );
}
