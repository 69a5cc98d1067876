//! The paper's basis (N = 23, D = 8): `Phi(eta)`, `∇Phi(eta)` and both, at seeded points.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use critic::{Basis, PolynomialBasis};
use nalgebra::{DMatrix, DVector};
use prescribed_benches::{paper_eta, SplitMix64, SEED};

fn basis(c: &mut Criterion) {
    let basis = PolynomialBasis::<8>::paper();
    let n = basis.len();
    let mut rng = SplitMix64::new(SEED);
    let points: Vec<_> = (0..64).map(|_| paper_eta(&mut rng)).collect();
    let mut phi = DVector::zeros(n);
    let mut jac = DMatrix::zeros(n, 8);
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
    group.finish();
}

criterion_group!(benches, basis);
criterion_main!(benches);
