//! The update law `W_dot` (paper (24)) at the paper's sizes: N = 23 (paper basis), P = 25,
//! D = 8, M = 2, in both [R5] readings, on a synthetic problem (linear drift, constant G,
//! quadratic cost). Seeded inputs; the buffer is filled (Schedule recorder, 25 points) outside
//! the timed loop; the timed call is one `wdot` (= one RK4 stage).

#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use critic::{
    BufferSettings, CostUndefined, Critic, LawSettings, PolynomialBasis, Problem, RecorderKind,
    Replay,
};
use nalgebra::{DVector, SMatrix, SVector};
use std::hint::black_box;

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

/// `etadot = A eta + G mu`, cost `etaᵀ Q eta + muᵀ mu`.
struct Synthetic {
    a: SMatrix<f64, 8, 8>,
    g: SMatrix<f64, 8, 2>,
}

impl Problem<8, 2> for Synthetic {
    fn drift(&self, eta: &SVector<f64, 8>, _t: f64) -> SVector<f64, 8> {
        self.a * eta
    }
    fn input_matrix(&self, _eta: &SVector<f64, 8>, _t: f64) -> SMatrix<f64, 8, 2> {
        self.g
    }
    fn running_cost(
        &self,
        eta: &SVector<f64, 8>,
        mu: &SVector<f64, 2>,
        _t: f64,
    ) -> Result<f64, CostUndefined> {
        Ok(8.0 * eta.rows(0, 4).norm_squared() + mu.norm_squared())
    }
}

fn setup(replay: Replay) -> (Critic<PolynomialBasis<8>, 8, 2>, Synthetic, DVector<f64>) {
    let mut seq = Seq(2024);
    let problem = Synthetic {
        a: SMatrix::<f64, 8, 8>::from_fn(|i, j| if i == j { -1.0 } else { 0.3 * seq.uniform() }),
        g: SMatrix::<f64, 8, 2>::from_fn(|i, j| if i == 2 + j { 1.0 } else { 0.1 }),
    };
    let buffer = BufferSettings {
        capacity: 25,
        recorder: RecorderKind::Schedule { period: 0.1 },
        replay,
        ..BufferSettings::default()
    };
    let mut critic = Critic::new(
        PolynomialBasis::<8>::paper(),
        LawSettings::default(),
        buffer,
        SMatrix::<f64, 2, 2>::identity(),
    )
    .expect("valid critic");
    let w = DVector::from_fn(23, |_, _| seq.uniform());
    let mut k = 0;
    while critic.buffer().stored() < 25 {
        let eta = SVector::<f64, 8>::from_fn(|_, _| seq.uniform());
        critic
            .offer(&problem, 0.1 * k as f64, &eta, &w)
            .expect("offer");
        k += 1;
    }
    (critic, problem, w)
}

fn bench_wdot(c: &mut Criterion) {
    let mut group = c.benchmark_group("wdot");
    for replay in [Replay::Frozen, Replay::Reevaluated] {
        let (mut critic, problem, w) = setup(replay);
        let eta = SVector::<f64, 8>::from_fn(|i, _| 0.1 * (i as f64 + 1.0));
        let mut out = DVector::zeros(23);
        let id = BenchmarkId::new(format!("{replay:?}"), "N=23,P=25,D=8,M=2");
        group.bench_function(id, |b| {
            b.iter(|| {
                critic
                    .wdot(&problem, black_box(&eta), 0.5, black_box(&w), &mut out)
                    .expect("wdot");
                black_box(&out);
            });
        });
    }
    // Context: the basis Jacobian alone (the per-point floor of both readings).
    let basis = PolynomialBasis::<8>::paper();
    let eta = SVector::<f64, 8>::from_fn(|i, _| 0.1 * (i as f64 + 1.0));
    let mut jac = nalgebra::DMatrix::zeros(23, 8);
    group.bench_function(BenchmarkId::new("basis_jacobian", "N=23,D=8"), |b| {
        b.iter(|| {
            critic::Basis::jacobian(&basis, black_box(&eta), &mut jac);
            black_box(&jac);
        });
    });
    group.finish();
}

criterion_group!(benches, bench_wdot);
criterion_main!(benches);
