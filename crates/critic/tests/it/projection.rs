//! Projection of `eᵀPe` onto a basis: the named rule of SPEC §10 and the least-squares
//! projection that generalises it.

use critic::projection::{project_quadratic_detailed, project_values, PAPER_N};
use critic::{care, paper_projection, project_quadratic, Basis, Error, PolynomialBasis};
use nalgebra::{DMatrix, DVector, Matrix4, SVector};

/// The manipulator's linearisation (SPEC §10), by hand.
fn manipulator_p() -> DMatrix<f64> {
    let (p1, p2, p3) = (3.4743, 0.196, 0.242);
    let m0 = DMatrix::from_row_slice(2, 2, &[p1 + 2.0 * p3, p2 + p3, p2 + p3, p2]);
    let m0i = m0.try_inverse().expect("M0 invertible");
    let fric = DMatrix::from_row_slice(2, 2, &[5.3 + 8.45, 0.0, 0.0, 1.1 + 2.35]);
    let mut a = DMatrix::zeros(4, 4);
    a[(0, 2)] = 1.0;
    a[(1, 3)] = 1.0;
    a.view_mut((2, 2), (2, 2)).copy_from(&(-&m0i * fric));
    let mut b = DMatrix::zeros(4, 2);
    b.view_mut((2, 0), (2, 2)).copy_from(&m0i);
    care(
        &a,
        &b,
        &(8.0 * DMatrix::identity(4, 4)),
        &DMatrix::identity(2, 2),
    )
    .expect("CARE")
}

fn to4(p: &DMatrix<f64>) -> Matrix4<f64> {
    Matrix4::from_fn(|i, j| p[(i, j)])
}

/// Deterministic points on the reference manifold of SPEC §3: `x_r(t) = [0.5 cos 2t, cos t,
/// −sin 2t, −sin t]`, errors from a fixed low-discrepancy sequence in `[−1, 1]⁴`.
fn manifold_samples(count: usize, offset: usize) -> Vec<SVector<f64, 8>> {
    // Weyl sequences with rationally independent increments.
    let golden = [2f64.sqrt(), 3f64.sqrt(), 5f64.sqrt(), 7f64.sqrt()];
    (0..count)
        .map(|k| {
            let k = (k + offset) as f64;
            let t = 0.37 * k;
            let mut eta = SVector::<f64, 8>::zeros();
            for (i, g) in golden.iter().enumerate() {
                eta[i] = 2.0 * ((0.5 + g * k).fract()) - 1.0;
            }
            eta[4] = 0.5 * (2.0 * t).cos();
            eta[5] = t.cos();
            eta[6] = -(2.0 * t).sin();
            eta[7] = -t.sin();
            eta
        })
        .collect()
}

fn value(basis: &PolynomialBasis<8>, w: &DVector<f64>, eta: &SVector<f64, 8>) -> f64 {
    let mut phi = DVector::zeros(basis.len());
    basis.eval(eta, &mut phi);
    w.dot(&phi)
}

#[test]
fn named_rule_gives_the_spec_norm_and_entries() {
    let p = manipulator_p();
    let w = paper_projection(&to4(&p));
    assert_eq!(w.len(), PAPER_N);
    // SPEC §10: |W0| = 91.4497 (4 decimals given). python-control 0.10.2 gives
    // 91.44971363063087 for the same rule (see tests/care.rs for the command).
    assert!((w.norm() - 91.4497).abs() < 5e-5, "|W0| = {}", w.norm());
    assert!(
        (w.norm() - 91.449_713_630_630_87).abs() < 1e-9,
        "|W0| = {}",
        w.norm()
    );
    for (k, expect) in [
        (1, 2.0 * p[(0, 0)]),
        (2, 2.0 * p[(1, 1)]),
        (3, 2.0 * p[(0, 2)]),
        (4, 2.0 * p[(0, 3)]),
        (5, 2.0 * p[(1, 2)]),
        (6, 2.0 * p[(1, 3)]),
        (17, 2.0 * p[(2, 2)]),
        (19, 2.0 * p[(2, 2)]),
        (21, 2.0 * p[(3, 3)]),
        (23, 2.0 * p[(3, 3)]),
    ] {
        assert!((w[k - 1] - expect).abs() <= 1e-14 * expect.abs(), "W{k}");
    }
    let nonzero = [1, 2, 3, 4, 5, 6, 17, 19, 21, 23];
    for k in 1..=PAPER_N {
        if !nonzero.contains(&k) {
            assert!(w[k - 1].abs() <= 0.0, "W{k} must be 0");
        }
    }
}

#[test]
fn named_rule_indices_match_the_basis_order() {
    let basis = PolynomialBasis::<8>::paper();
    // 1-based: W17 = ½η3²η6², W19 = ½η3²η8², W21 = ½η4²η6², W23 = ½η4²η8²; W3 = η1η3.
    let expect = |k: usize, pairs: &[(usize, u32)], scale: f64| {
        let mut e = [0u32; 8];
        for &(v, p) in pairs {
            e[v - 1] = p;
        }
        assert_eq!(basis.exponents(k - 1), Some(&e), "exponents of W{k}");
        let s = basis.scale(k - 1).expect("scale");
        assert!((s - scale).abs() <= 0.0, "scale of W{k}: {s}");
    };
    expect(1, &[(1, 2)], 0.5);
    expect(2, &[(2, 2)], 0.5);
    expect(3, &[(1, 1), (3, 1)], 1.0);
    expect(4, &[(1, 1), (4, 1)], 1.0);
    expect(5, &[(2, 1), (3, 1)], 1.0);
    expect(6, &[(2, 1), (4, 1)], 1.0);
    expect(17, &[(3, 2), (6, 2)], 0.5);
    expect(19, &[(3, 2), (8, 2)], 0.5);
    expect(21, &[(4, 2), (6, 2)], 0.5);
    expect(23, &[(4, 2), (8, 2)], 0.5);
}

/// The representable part of `eᵀPe` on the paper's basis: the named rule is exact on the
/// manifold, and the least-squares projection reproduces its values everywhere on it.
#[test]
fn least_squares_reproduces_the_named_rule_where_it_is_exact() {
    let basis = PolynomialBasis::<8>::paper();
    let mut p = manipulator_p();
    // Drop the terms the basis cannot represent (e1e2, e3e4).
    for (i, j) in [(0, 1), (1, 0), (2, 3), (3, 2)] {
        p[(i, j)] = 0.0;
    }
    let rule = paper_projection(&to4(&p));
    let samples = manifold_samples(200, 0);
    let proj = project_quadratic_detailed(&basis, &p, &samples).expect("projection");
    // Fit residual at round-off (relative to the value scale): the target is in the span.
    assert!(
        proj.residual_rms <= 1e-12 * proj.value_rms,
        "residual {:e} of {:e}",
        proj.residual_rms,
        proj.value_rms
    );
    // Structurally rank deficient on the manifold (SPEC §4): with η6² + η8² = 1 and
    // 4η5² + η7² = 1, for i = 1, 2: φ(i,6) + φ(i,8) = φ_i and 4φ(i,5) + φ(i,7) = φ_i; for
    // i = 3, 4: φ(i,6) + φ(i,8) = 4φ(i,5) + φ(i,7). Six relations: rank 23 − 6 = 17.
    assert_eq!(proj.rank, 17, "rank {}", proj.rank);
    // Named rule is exact at the samples …
    for eta in &samples {
        let e = eta.fixed_rows::<4>(0);
        let v = (e.transpose() * to4(&p) * e)[(0, 0)];
        assert!((value(&basis, &rule, eta) - v).abs() <= 1e-12 * v.abs().max(1.0));
    }
    // … and the least-squares weights give the same values on fresh manifold points,
    // although the weights differ by a null-space direction and are of smaller norm.
    for eta in &manifold_samples(50, 1000) {
        let a = value(&basis, &proj.weights, eta);
        let b = value(&basis, &rule, eta);
        assert!((a - b).abs() <= 1e-10 * b.abs().max(1.0), "{a} vs {b}");
    }
    assert!(proj.weights.norm() <= rule.norm() * (1.0 + 1e-12));
    assert!(
        (&proj.weights - &rule).norm() > 1e-3,
        "weights differ (null space)"
    );
}

/// With the full `P`, the least-squares projection also fits part of the dropped cross terms;
/// its values differ from the rule's by at most the size of those terms.
#[test]
fn full_p_projection_differs_from_the_rule_by_the_dropped_terms_only() {
    let basis = PolynomialBasis::<8>::paper();
    let p = manipulator_p();
    let rule = paper_projection(&to4(&p));
    let samples = manifold_samples(200, 0);
    let proj = project_quadratic_detailed(&basis, &p, &samples).expect("projection");
    let mut dropped_ms = 0.0;
    let mut diff_ms = 0.0;
    for eta in &samples {
        let dropped = 2.0 * p[(0, 1)] * eta[0] * eta[1] + 2.0 * p[(2, 3)] * eta[2] * eta[3];
        dropped_ms += dropped * dropped;
        let d = value(&basis, &proj.weights, eta) - value(&basis, &rule, eta);
        diff_ms += d * d;
    }
    // Least squares is the best fit, so it is at least as good as the rule, whose error is
    // exactly the dropped terms.
    let n = samples.len() as f64;
    assert!(proj.residual_rms <= (dropped_ms / n).sqrt() * (1.0 + 1e-12));
    assert!((diff_ms / n).sqrt() <= (dropped_ms / n).sqrt() * (1.0 + 1e-12));
}

#[test]
fn quadratic_basis_recovers_w_star_exactly() {
    let basis = PolynomialBasis::<3>::quadratic().expect("basis");
    let p = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, -0.1, 0.3, 1.0, 0.2, -0.1, 0.2, 0.5]);
    let samples: Vec<SVector<f64, 3>> = (0..20)
        .map(|k| {
            let k = k as f64;
            SVector::<f64, 3>::new(
                (1.3 * k).sin(),
                (0.7 * k + 0.2).cos(),
                (2.1 * k).sin() + 0.1,
            )
        })
        .collect();
    let proj = project_quadratic_detailed(&basis, &p, &samples).expect("projection");
    assert_eq!(proj.rank, 6);
    let w_star = DVector::from_vec(vec![
        p[(0, 0)],
        2.0 * p[(0, 1)],
        2.0 * p[(0, 2)],
        p[(1, 1)],
        2.0 * p[(1, 2)],
        p[(2, 2)],
    ]);
    assert!((&proj.weights - &w_star).norm() <= 1e-13 * w_star.norm());
    let w = project_quadratic(&basis, &p, &samples).expect("projection");
    assert!((&w - &w_star).norm() <= 1e-13 * w_star.norm());
}

#[test]
fn projection_errors_are_typed() {
    let basis = PolynomialBasis::<3>::quadratic().expect("basis");
    let samples = vec![SVector::<f64, 3>::new(1.0, 0.5, 0.2)];
    let p = DMatrix::identity(2, 2);
    let e = project_quadratic(&basis, &p, &[]).expect_err("empty samples");
    assert!(
        matches!(e, Error::InvalidSetting { ref name, .. } if name == "samples"),
        "{e}"
    );
    let e = project_quadratic(&basis, &DMatrix::identity(4, 4), &samples).expect_err("P too big");
    assert!(matches!(e, Error::DimensionMismatch { .. }), "{e}");
    let e = project_quadratic(&basis, &DMatrix::zeros(2, 3), &samples).expect_err("non-square");
    assert!(matches!(e, Error::DimensionMismatch { .. }), "{e}");
    let mut bad = p.clone();
    bad[(0, 0)] = f64::INFINITY;
    let e = project_quadratic(&basis, &bad, &samples).expect_err("non-finite P");
    assert!(
        matches!(e, Error::InvalidSetting { ref name, .. } if name == "P"),
        "{e}"
    );
    let e = project_quadratic(&basis, &p, &[SVector::<f64, 3>::new(f64::NAN, 0.0, 0.0)])
        .expect_err("non-finite sample");
    assert!(matches!(e, Error::InvalidSetting { .. }), "{e}");
    let e = project_quadratic(&basis, &p, &[SVector::<f64, 3>::zeros()]).expect_err("vanishing");
    assert!(
        matches!(e, Error::InvalidSetting { ref name, .. } if name == "samples"),
        "{e}"
    );
    let e = project_values(&basis, &samples, &[1.0, 2.0]).expect_err("length");
    assert!(matches!(e, Error::DimensionMismatch { .. }), "{e}");
}
