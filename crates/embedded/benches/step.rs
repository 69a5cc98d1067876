//! One controller step of the paper's `pp` settings (`Settings::pp`, 23 features, 25 slots):
//! the input with frozen weights, and the learner's rates (input and `W_dot` with the buffer
//! full, 25 points replayed).
#![allow(missing_docs, clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use embedded::{reference, Controller, Settings, Start};
use std::hint::black_box;

fn near(t: f64) -> [f64; 4] {
    let r = reference(t);
    [r[0] + 0.01, r[1] - 0.01, r[2] + 0.02, r[3]]
}

fn bench(c: &mut Criterion) {
    // Weights of a plausible size (the LQR projection is the host's): 1 on the diagonal terms.
    let mut w0 = [0.0; 23];
    w0[0] = 2.0;
    w0[1] = 1.0;
    w0[2] = 0.5;
    w0[5] = 0.5;
    let s = Settings::<23>::pp(w0).unwrap();
    let mut frozen = Controller::<23, 25>::new(&s, false, Start::Initial).unwrap();
    c.bench_function("embedded control (frozen weights)", |b| {
        b.iter(|| frozen.control(black_box(3.0), black_box(&near(3.0))))
    });
    let mut learner = Controller::<23, 25>::new(&s, true, Start::Initial).unwrap();
    for i in 0..3000 {
        let t = i as f64 * 1e-3;
        learner.before_step(t, &near(t), &w0).unwrap();
    }
    assert_eq!(learner.stored(), 25);
    let mut wdot = [0.0; 23];
    c.bench_function("embedded rates (learning, 25 points replayed)", |b| {
        b.iter(|| learner.rates(black_box(3.0), black_box(&near(3.0)), &w0, &mut wdot))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
