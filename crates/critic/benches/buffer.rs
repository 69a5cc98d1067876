//! SV-max offer on a full buffer (the paper's sizes N = 23, P = 25): the three swap-search
//! routes. Seeded inputs; the buffer is filled outside the timed loop and cloned per batch so
//! every iteration sees the same full buffer.

#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion};
use critic::{BufferSettings, ExperienceBuffer, RecorderKind, SwapSearch};
use nalgebra::{DVector, SVector};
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
    fn vector(&mut self, n: usize) -> DVector<f64> {
        DVector::from_fn(n, |_, _| self.uniform())
    }
}

fn full_buffer(
    n: usize,
    p: usize,
    recorder: RecorderKind,
    search: SwapSearch,
) -> ExperienceBuffer<8> {
    let s = BufferSettings {
        capacity: p,
        recorder,
        search,
        ..BufferSettings::default()
    };
    let mut buf = ExperienceBuffer::<8>::new(&s, n).expect("valid settings");
    let mut seq = Seq(2024);
    let eta = SVector::<f64, 8>::zeros();
    let mut k = 0;
    while !buf.is_full() {
        buf.offer(0.01 * k as f64, &eta, &seq.vector(n), 0.0, None)
            .expect("finite");
        k += 1;
    }
    buf
}

fn offer_full(c: &mut Criterion) {
    let (n, p) = (23, 25);
    let eta = SVector::<f64, 8>::zeros();
    let candidate = Seq(7).vector(n);
    let mut group = c.benchmark_group("svmax_offer_full");
    for (label, recorder) in [
        ("sv_min", RecorderKind::SvMax { eps_new: 0.1 }),
        (
            "sv_rank17",
            RecorderKind::SvMaxRank {
                rank: 17,
                eps_new: 0.1,
            },
        ),
    ] {
        for search in [SwapSearch::Plain, SwapSearch::Gram, SwapSearch::RankOne] {
            let buf = full_buffer(n, p, recorder, search);
            let id = BenchmarkId::new(format!("{search:?}/{label}"), format!("N={n},P={p}"));
            group.bench_with_input(id, &buf, |b, buf| {
                b.iter_batched_ref(
                    || buf.clone(),
                    |bb| {
                        black_box(
                            bb.offer(1.0, &eta, black_box(&candidate), 0.0, None)
                                .expect("finite"),
                        )
                    },
                    BatchSize::SmallInput,
                );
            });
        }
    }
    group.finish();
}

criterion_group!(benches, offer_full);
criterion_main!(benches);
