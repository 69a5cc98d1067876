//! The CARE solver (`critic::care::solve_care`) at n = 10, 60, 100, 200 on a seeded random
//! stabilisable system: `A = G/√n + ½ I` with `G` uniform in [−√3, √3] (unit variance, about
//! half the eigenvalues unstable), `B` n × n/4 (at least 2 columns) of the same entries,
//! `Q = I`, `R = I` — the same recipe as `python/benchmarks/care_vs_scipy.py`, whose table is in
//! docs/PERFORMANCE.md. The timed call is one whole `solve_care` (validation, sign function,
//! Newton refinement, closed-loop eigenvalues).

#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use critic::care::solve_care;
use nalgebra::DMatrix;
use std::hint::black_box;
use std::time::Duration;

struct Seq(u64);
impl Seq {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

fn system(n: usize) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let mut s = Seq(n as u64);
    let m = (n / 4).max(2);
    let sc = 3f64.sqrt();
    let a = DMatrix::from_fn(n, n, |i, j| {
        sc * s.uniform() / (n as f64).sqrt() + if i == j { 0.5 } else { 0.0 }
    });
    let b = DMatrix::from_fn(n, m, |_, _| sc * s.uniform());
    (a, b, DMatrix::identity(n, n), DMatrix::identity(m, m))
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("care");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(10));
    for n in [10usize, 60, 100, 200] {
        let (a, b, q, r) = system(n);
        let sol = solve_care(&a, &b, &q, &r).expect("stabilisable");
        assert!(sol.residual <= 1e-10 && sol.closed_loop_abscissa < 0.0);
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |bch, _| {
            bch.iter(|| solve_care(black_box(&a), black_box(&b), &q, &r).expect("solvable"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
