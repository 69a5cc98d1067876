//! The paper's basis (N = 23, D = 8): `Phi(eta)`, `∇Phi(eta)` and both, at seeded points.
//!
//! Two yardsticks beside the library's `jacobian` (they measure proposed fixes, see
//! `docs/PERFORMANCE.md`; both are checked against the library's output before timing):
//! - `jacobian_contiguous_zeroing`: the library's generic algorithm, re-implemented from the
//!   public exponents and scales, with the matrix zeroed as one contiguous slice instead of
//!   nalgebra's element iterator;
//! - `jacobian_hand_coded`: the 44 non-zeros of the paper's basis written directly (squares
//!   shared), i.e. what the arithmetic of this Jacobian costs.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use critic::{Basis, PolynomialBasis};
use nalgebra::{DMatrix, DVector, SVector};
use prescribed_benches::{paper_eta, SplitMix64, SEED};

/// `(variable, exponent)` lists and scales of a basis, from its public accessors.
fn factors(basis: &PolynomialBasis<8>) -> Vec<(Vec<(usize, u32)>, f64)> {
    (0..basis.len())
        .map(|k| {
            let p = basis.exponents(k).copied().unwrap_or([0; 8]);
            let f = (0..8).filter(|&v| p[v] > 0).map(|v| (v, p[v])).collect();
            (f, basis.scale(k).unwrap_or(0.0))
        })
        .collect()
}

fn powu(x: f64, e: u32) -> f64 {
    match e {
        0 => 1.0,
        1 => x,
        2 => x * x,
        _ => x.powi(i32::try_from(e).unwrap_or(i32::MAX)),
    }
}

/// The library's algorithm with contiguous zeroing.
fn jacobian_contiguous(
    monomials: &[(Vec<(usize, u32)>, f64)],
    eta: &SVector<f64, 8>,
    jac: &mut DMatrix<f64>,
) {
    jac.as_mut_slice().fill(0.0);
    for (k, (f, scale)) in monomials.iter().enumerate() {
        for (i, &(v, e)) in f.iter().enumerate() {
            let mut p = 1.0;
            for (j, &(w, ew)) in f.iter().enumerate() {
                if j != i {
                    p *= powu(eta[w], ew);
                }
            }
            jac[(k, v)] = scale * f64::from(e) * powu(eta[v], e - 1) * p;
        }
    }
}

/// The paper's basis Jacobian written out (SPEC §4 order; column-major N × 8).
fn jacobian_hand(eta: &SVector<f64, 8>, jac: &mut DMatrix<f64>) {
    let s = jac.as_mut_slice();
    s.fill(0.0);
    let n = 23;
    let at = |k: usize, v: usize| v * n + k;
    let sq: [f64; 8] = std::array::from_fn(|v| eta[v] * eta[v]);
    // ½η1², ½η2²
    s[at(0, 0)] = eta[0];
    s[at(1, 1)] = eta[1];
    // η1η3, η1η4, η2η3, η2η4
    s[at(2, 0)] = eta[2];
    s[at(2, 2)] = eta[0];
    s[at(3, 0)] = eta[3];
    s[at(3, 3)] = eta[0];
    s[at(4, 1)] = eta[2];
    s[at(4, 2)] = eta[1];
    s[at(5, 1)] = eta[3];
    s[at(5, 3)] = eta[1];
    // ½η1²η2²
    s[at(6, 0)] = eta[0] * sq[1];
    s[at(6, 1)] = sq[0] * eta[1];
    // ½ηi²ηj², i = 1..4, j = 5..8
    for i in 0..4 {
        for j in 4..8 {
            let k = 7 + 4 * i + (j - 4);
            s[at(k, i)] = eta[i] * sq[j];
            s[at(k, j)] = sq[i] * eta[j];
        }
    }
}

fn basis(c: &mut Criterion) {
    let basis = PolynomialBasis::<8>::paper();
    let n = basis.len();
    let monomials = factors(&basis);
    let mut rng = SplitMix64::new(SEED);
    let points: Vec<_> = (0..64).map(|_| paper_eta(&mut rng)).collect();
    let mut phi = DVector::zeros(n);
    let mut jac = DMatrix::zeros(n, 8);
    let mut check = DMatrix::zeros(n, 8);
    for p in &points {
        basis.jacobian(p, &mut jac);
        jacobian_contiguous(&monomials, p, &mut check);
        assert!(
            (&jac - &check).amax() <= 1e-15 * jac.amax(),
            "contiguous variant"
        );
        jacobian_hand(p, &mut check);
        assert!(
            (&jac - &check).amax() <= 1e-15 * jac.amax(),
            "hand-coded variant"
        );
    }
    let id = format!("paper/N={n}/D=8");
    let mut group = c.benchmark_group("basis");
    let mut k = 0;
    group.bench_function(BenchmarkId::new("value", &id), |b| {
        b.iter(|| {
            k = (k + 1) % points.len();
            basis.eval(black_box(&points[k]), &mut phi);
            black_box(&phi);
        });
    });
    group.bench_function(BenchmarkId::new("jacobian", &id), |b| {
        b.iter(|| {
            k = (k + 1) % points.len();
            basis.jacobian(black_box(&points[k]), &mut jac);
            black_box(&jac);
        });
    });
    group.bench_function(BenchmarkId::new("value+jacobian", &id), |b| {
        b.iter(|| {
            k = (k + 1) % points.len();
            basis.eval(black_box(&points[k]), &mut phi);
            basis.jacobian(black_box(&points[k]), &mut jac);
            black_box((&phi, &jac));
        });
    });
    // What a critic evaluation runs per point: the structural non-zeros once, then both
    // sparse products (`∇Phiᵀ w` and `∇Phi v`).
    let (mut prepared, mut y) = (DMatrix::zeros(n, 8), DVector::zeros(n));
    let (w, v) = (
        DVector::from_element(n, 0.5),
        nalgebra::SVector::<f64, 8>::repeat(0.25),
    );
    group.bench_function(BenchmarkId::new("prepare", &id), |b| {
        b.iter(|| {
            k = (k + 1) % points.len();
            basis.prepare(black_box(&points[k]), &mut prepared);
            black_box(&prepared);
        });
    });
    group.bench_function(BenchmarkId::new("prepare+products", &id), |b| {
        b.iter(|| {
            k = (k + 1) % points.len();
            basis.prepare(black_box(&points[k]), &mut prepared);
            let g = basis.prepared_tr_mul(&prepared, black_box(&w));
            basis.prepared_mul(&prepared, black_box(&v), &mut y);
            black_box((&g, &y));
        });
    });
    group.bench_function(BenchmarkId::new("jacobian_contiguous_zeroing", &id), |b| {
        b.iter(|| {
            k = (k + 1) % points.len();
            jacobian_contiguous(&monomials, black_box(&points[k]), &mut jac);
            black_box(&jac);
        });
    });
    group.bench_function(BenchmarkId::new("jacobian_hand_coded", &id), |b| {
        b.iter(|| {
            k = (k + 1) % points.len();
            jacobian_hand(black_box(&points[k]), &mut jac);
            black_box(&jac);
        });
    });
    group.finish();
}

criterion_group!(benches, basis);
criterion_main!(benches);
