//! The rank check on real regressors `Y = ∇Phi(eta) etadot`: a generic problem reaches full
//! rank; the paper's basis on the paper's reference manifold stops at rank 17 with a
//! 6-dimensional null space, which is identified exactly (SPEC §4, Assumption 3).

use critic::{Basis, BufferSettings, ExperienceBuffer, PolynomialBasis, RecorderKind};
use nalgebra::{DMatrix, DVector, SVector};
use proptest::prelude::*;

fn regressor<const D: usize, B: Basis<D>>(
    basis: &B,
    eta: &SVector<f64, D>,
    etadot: &SVector<f64, D>,
) -> DVector<f64> {
    let mut jac = DMatrix::zeros(basis.len(), D);
    basis.jacobian(eta, &mut jac);
    jac * etadot
}

/// eta = [e; x_r] with x_r = [0.5 cos a, cos b, −sin a, −sin b] on the reference manifold
/// (4 x_r1² + x_r3² = 1, x_r2² + x_r4² = 1); etadot = [edot; y(x_r)], y = [x_r3, x_r4, −4x_r1, −x_r2].
fn manifold_point(
    a: f64,
    b: f64,
    e: [f64; 4],
    edot: [f64; 4],
) -> (SVector<f64, 8>, SVector<f64, 8>) {
    let xr = [0.5 * a.cos(), b.cos(), -a.sin(), -b.sin()];
    let y = [xr[2], xr[3], -4.0 * xr[0], -xr[1]];
    let eta = SVector::<f64, 8>::from([e[0], e[1], e[2], e[3], xr[0], xr[1], xr[2], xr[3]]);
    let etadot =
        SVector::<f64, 8>::from([edot[0], edot[1], edot[2], edot[3], y[0], y[1], y[2], y[3]]);
    (eta, etadot)
}

/// The six null directions derived by hand (0-based feature indices of the paper basis):
/// `½ηi²(4η5² + η7² − 1)` for i = 1, 2 (η1², η2² are in the basis), `½ηi²(η6² + η8² − 1)` for
/// i = 1, 2, and `½ηi²(4η5² + η7² − η6² − η8²)` for i = 3, 4.
fn predicted_null_space() -> Vec<DVector<f64>> {
    let mut out = Vec::new();
    let mut v = |entries: &[(usize, f64)]| {
        let mut w = DVector::zeros(23);
        for &(k, c) in entries {
            w[k] = c;
        }
        out.push(w.normalize());
    };
    // Feature of ηi²ηj² (i 1..4, j 5..8, 1-based) is 7 + 4(i−1) + (j−5), 0-based.
    let f = |i: usize, j: usize| 7 + 4 * (i - 1) + (j - 5);
    for (i, sq) in [(1, 0), (2, 1)] {
        v(&[(f(i, 5), 4.0), (f(i, 7), 1.0), (sq, -1.0)]);
        v(&[(f(i, 6), 1.0), (f(i, 8), 1.0), (sq, -1.0)]);
    }
    for i in [3, 4] {
        v(&[
            (f(i, 5), 4.0),
            (f(i, 7), 1.0),
            (f(i, 6), -1.0),
            (f(i, 8), -1.0),
        ]);
    }
    out
}

fn svmax(p: usize) -> BufferSettings {
    BufferSettings {
        capacity: p,
        recorder: RecorderKind::SvMax { eps_new: 0.1 },
        ..BufferSettings::default()
    }
}

#[test]
fn generic_problem_reaches_full_rank() {
    // Quadratic basis in 3 variables (N = 6), points and velocities off any manifold.
    let basis = PolynomialBasis::<3>::quadratic().expect("D = 3");
    let mut buf = ExperienceBuffer::<3>::new(&svmax(10), basis.len()).expect("valid");
    for k in 0..40 {
        let s = k as f64;
        let eta = SVector::<f64, 3>::new((0.7 * s).sin(), (1.3 * s + 0.2).cos(), (0.31 * s).sin());
        let etadot = SVector::<f64, 3>::new((0.5 * s).cos(), (2.1 * s).sin(), 1.0 + 0.1 * s.sin());
        let y = regressor(&basis, &eta, &etadot);
        buf.offer(0.01 * s, &eta, &y, 0.0, None).expect("finite");
    }
    let d = buf.diagnostics(&basis, None).expect("diagnostics");
    assert_eq!(d.stored, 10);
    assert_eq!(
        (d.rank_b, d.rank_bbt, d.required_rank, d.null_space_dim),
        (6, 6, 6, 0)
    );
    assert!(d.sigma_min > 1e-6 * d.sigma_max);
    assert!(d.condition.is_some_and(|c| c.is_finite() && c >= 1.0));
    assert!(d.null_space.is_empty());
}

/// Fills a P = 25 buffer with paper-basis regressors at manifold points given by a fixed grid.
fn paper_buffer() -> (PolynomialBasis<8>, ExperienceBuffer<8>) {
    let basis = PolynomialBasis::<8>::paper();
    let mut buf = ExperienceBuffer::<8>::new(&svmax(25), basis.len()).expect("valid");
    for k in 0..400 {
        let s = k as f64;
        let a = 2.0 * std::f64::consts::PI * (s / 37.0);
        let b = 2.0 * std::f64::consts::PI * (s / 23.0) + 0.3;
        let e = [
            0.3 * (0.9 * s).sin(),
            0.2 * (1.7 * s).cos(),
            0.5 * (0.4 * s).sin(),
            0.1 * (2.3 * s).cos(),
        ];
        let edot = [
            (1.1 * s).cos(),
            (0.6 * s).sin(),
            (2.9 * s).cos(),
            (0.2 * s).sin(),
        ];
        let (eta, etadot) = manifold_point(a, b, e, edot);
        let y = regressor(&basis, &eta, &etadot);
        buf.offer(0.01 * s, &eta, &y, 0.0, None).expect("finite");
    }
    (basis, buf)
}

#[test]
fn paper_basis_on_the_reference_manifold_has_rank_17_and_six_null_directions() {
    let (basis, buf) = paper_buffer();
    let d = buf.diagnostics(&basis, None).expect("diagnostics");
    println!(
        "stored {} rank_b {} rank_bbt {} sigma_max {:e} sigma_17 {:e} sigma_18 {:e} sigma_min {:e} tol {:e} swaps {}",
        d.stored,
        d.rank_b,
        d.rank_bbt,
        d.sigma_max,
        d.singular_values[16],
        d.singular_values[17],
        d.sigma_min,
        d.rank_tolerance,
        d.swaps
    );
    println!("null space (orthonormal, from the SVD):");
    for v in &d.null_space {
        println!("  sigma {:.2e}: {v}", v.singular_value);
    }
    println!("null space (reduced row-echelon form, each normalised):");
    for v in &d.null_space_sparse {
        println!("  {v}");
    }
    assert_eq!(d.stored, 25);
    assert_eq!(d.rank_b, 17);
    assert_eq!(d.rank_bbt, 17);
    assert_eq!(d.required_rank, 23);
    assert_eq!(d.null_space_dim, 6);
    assert_eq!(d.null_space.len(), 6);
    // A clear gap: the 17th singular value is far above the 18th.
    assert!(d.singular_values[16] > 1e8 * d.singular_values[17]);

    // The computed null space is exactly the span of the six predicted directions: each
    // predicted vector lies in it, and (both being 6-dimensional) they coincide.
    let z = DMatrix::from_fn(23, 6, |i, j| d.null_space[j].coefficients[i]);
    for (k, w) in predicted_null_space().iter().enumerate() {
        let residual = (w - &z * (z.transpose() * w)).norm();
        assert!(
            residual < 1e-8,
            "predicted direction {k}: residual {residual:e}"
        );
    }
    // And B annihilates every reported direction.
    let b = buf.rows();
    for v in &d.null_space {
        let bv = &b * DVector::from_vec(v.coefficients.clone());
        assert!(
            bv.norm() <= 10.0 * d.rank_tolerance,
            "{v}: |Bv| = {:e}",
            bv.norm()
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]
    /// Any 30 manifold points (random angles, errors and error rates) give rank <= 17; when
    /// the buffer is full the rank is exactly 17.
    #[test]
    fn manifold_rank_never_exceeds_17(
        pts in proptest::collection::vec(
            (0.0..std::f64::consts::TAU, 0.0..std::f64::consts::TAU,
             proptest::array::uniform4(-1.0..1.0f64), proptest::array::uniform4(-1.0..1.0f64)),
            30),
    ) {
        let basis = PolynomialBasis::<8>::paper();
        let mut buf = ExperienceBuffer::<8>::new(&svmax(25), basis.len()).expect("valid");
        for (k, (a, b, e, edot)) in pts.into_iter().enumerate() {
            let (eta, etadot) = manifold_point(a, b, e, edot);
            let y = regressor(&basis, &eta, &etadot);
            buf.offer(0.01 * k as f64, &eta, &y, 0.0, None).expect("finite");
        }
        let d = buf.diagnostics(&basis, None).expect("diagnostics");
        prop_assert!(d.rank_b <= 17, "rank {}", d.rank_b);
        if d.stored == 25 {
            prop_assert_eq!(d.rank_b, 17);
            prop_assert_eq!(d.null_space_dim, 6);
        }
    }
}

/// `regressor_diagnostics` on rows of known rank: `[1, 2, 0]`, `[2, 4, 0]`, `[0, 0, 3]` span two
/// dimensions; the null direction is `(2, −1, 0)/√5`, named by its features.
#[test]
fn regressor_diagnostics_names_the_null_space_of_given_rows() {
    let rows = DMatrix::from_row_slice(3, 3, &[1.0, 2.0, 0.0, 2.0, 4.0, 0.0, 0.0, 0.0, 3.0]);
    let names: Vec<String> = ["a", "b", "c"].iter().map(|s| (*s).to_string()).collect();
    let d = critic::regressor_diagnostics(&rows, &names).expect("finite rows");
    assert_eq!((d.rank_b, d.required_rank, d.null_space_dim), (2, 3, 1));
    let v = &d.null_space[0].coefficients;
    let s5 = 5.0_f64.sqrt();
    for (got, want) in v.iter().zip([2.0 / s5, -1.0 / s5, 0.0]) {
        assert!((got - want).abs() < 1e-12, "{v:?}");
    }
    assert_eq!(d.null_space[0].terms[0].1, "a");
    assert!(critic::regressor_diagnostics(&rows, &names[..2]).is_err());
    let mut bad = rows.clone();
    bad[(1, 1)] = f64::INFINITY;
    assert!(critic::regressor_diagnostics(&bad, &names).is_err());
}
