//! Experience buffer: settings validation, offer errors, recorder rules, the incremental sums,
//! the three swap-search routes against each other, diagnostics output.

use critic::buffer::SwapSearchReport;
use critic::{
    BufferSettings, Error, ExperienceBuffer, OfferOutcome, PolynomialBasis, RecorderKind, Replay,
    SkipReason, SwapSearch,
};
use nalgebra::{DMatrix, DVector, SVector};

/// splitmix64: a seeded, deterministic sequence (no randomness drawn at test time).
struct Seq(u64);
impl Seq {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    fn vector(&mut self, n: usize) -> DVector<f64> {
        DVector::from_fn(n, |_, _| self.uniform())
    }
}

fn settings(capacity: usize, recorder: RecorderKind) -> BufferSettings {
    BufferSettings {
        capacity,
        recorder,
        ..BufferSettings::default()
    }
}

const ETA: SVector<f64, 2> = SVector::<f64, 2>::new(0.1, 0.2);

#[test]
fn every_invalid_setting_is_an_error() {
    let sv = |eps_new| RecorderKind::SvMax { eps_new };
    let cases: Vec<(BufferSettings, usize, &str)> = vec![
        (settings(0, sv(0.1)), 5, "capacity"),
        (settings(5, sv(0.1)), 0, "n_features"),
        (settings(5, sv(0.0)), 5, "eps_new"),
        (settings(5, sv(1.0)), 5, "eps_new"),
        (settings(5, sv(-0.1)), 5, "eps_new"),
        (settings(5, sv(f64::NAN)), 5, "eps_new"),
        (
            settings(5, RecorderKind::Schedule { period: 0.0 }),
            5,
            "period",
        ),
        (
            settings(5, RecorderKind::Schedule { period: -0.1 }),
            5,
            "period",
        ),
        (
            settings(
                5,
                RecorderKind::Schedule {
                    period: f64::INFINITY,
                },
            ),
            5,
            "period",
        ),
        (
            settings(
                5,
                RecorderKind::SvMaxRank {
                    rank: 0,
                    eps_new: 0.1,
                },
            ),
            5,
            "rank",
        ),
        (
            settings(
                5,
                RecorderKind::SvMaxRank {
                    rank: 6,
                    eps_new: 0.1,
                },
            ),
            5,
            "rank",
        ),
        (
            settings(
                3,
                RecorderKind::SvMaxRank {
                    rank: 4,
                    eps_new: 0.1,
                },
            ),
            5,
            "rank",
        ),
        (
            settings(
                5,
                RecorderKind::SvMaxRank {
                    rank: 2,
                    eps_new: 1.5,
                },
            ),
            5,
            "eps_new",
        ),
        (
            BufferSettings {
                rank_tolerance: Some(-1.0),
                ..BufferSettings::default()
            },
            5,
            "rank_tolerance",
        ),
        (
            BufferSettings {
                rank_tolerance: Some(f64::NAN),
                ..BufferSettings::default()
            },
            5,
            "rank_tolerance",
        ),
        (
            BufferSettings {
                record_period: 0.0,
                ..BufferSettings::default()
            },
            5,
            "record_period",
        ),
    ];
    for (s, n, want) in cases {
        let r = ExperienceBuffer::<2>::new(&s, n);
        assert!(
            matches!(&r, Err(Error::InvalidSetting { name, .. }) if name == want),
            "{s:?}, n = {n}: {:?}",
            r.err()
        );
    }
    assert!(ExperienceBuffer::<2>::new(&BufferSettings::default(), 23).is_ok());
}

#[test]
fn offer_errors_dimension_and_nonfinite_are_refused_and_counted() {
    let mut buf =
        ExperienceBuffer::<2>::new(&settings(4, RecorderKind::default()), 3).expect("valid");
    let y = DVector::from_vec(vec![1.0, 0.0, 0.0]);
    let r = buf.offer(0.0, &ETA, &DVector::zeros(4), 1.0, None);
    assert!(matches!(
        r,
        Err(Error::DimensionMismatch {
            expected: 3,
            got: 4,
            ..
        })
    ));
    let bad_y = DVector::from_vec(vec![1.0, f64::NAN, 0.0]);
    let bad_eta = SVector::<f64, 2>::new(f64::INFINITY, 0.0);
    let offers: [(f64, SVector<f64, 2>, &DVector<f64>, f64); 4] = [
        (f64::NAN, ETA, &y, 1.0),
        (0.0, bad_eta, &y, 1.0),
        (0.0, ETA, &bad_y, 1.0),
        (0.0, ETA, &y, f64::NEG_INFINITY),
    ];
    for (k, (t, eta, yy, theta)) in offers.iter().enumerate() {
        let r = buf.offer(*t, eta, yy, *theta, None);
        assert!(matches!(r, Err(Error::NonFinite { .. })), "{r:?}");
        assert_eq!(buf.refused_nonfinite(), k + 1);
        assert_eq!(buf.stored(), 0, "never stored");
    }
    // Reevaluated: current_rows must be stored × N.
    let mut re = ExperienceBuffer::<2>::new(
        &BufferSettings {
            replay: Replay::Reevaluated,
            ..settings(4, RecorderKind::default())
        },
        3,
    )
    .expect("valid");
    assert_eq!(
        re.offer(0.0, &ETA, &y, 1.0, None),
        Ok(OfferOutcome::Appended(0))
    );
    let wrong = DMatrix::zeros(2, 3);
    let r = re.offer(0.1, &ETA, &(2.0 * &y), 1.0, Some(&wrong));
    assert!(matches!(
        r,
        Err(Error::DimensionMismatch {
            expected: 1,
            got: 2,
            ..
        })
    ));
    let nan_rows = DMatrix::from_element(1, 3, f64::NAN);
    let r = re.offer(0.1, &ETA, &(2.0 * &y), 1.0, Some(&nan_rows));
    assert!(matches!(r, Err(Error::NonFinite { .. })));
    assert_eq!(re.refused_nonfinite(), 1);
    // Frozen ignores current_rows entirely.
    let mut fr =
        ExperienceBuffer::<2>::new(&settings(4, RecorderKind::default()), 3).expect("valid");
    assert_eq!(
        fr.offer(0.0, &ETA, &y, 1.0, Some(&wrong)),
        Ok(OfferOutcome::Appended(0))
    );
}

#[test]
fn svmax_skips_small_and_non_novel_then_appends() {
    let mut buf =
        ExperienceBuffer::<2>::new(&settings(3, RecorderKind::default()), 2).expect("valid");
    let tiny = DVector::from_vec(vec![1e-9, 0.0]);
    assert_eq!(
        buf.offer(0.0, &ETA, &tiny, 1.0, None),
        Ok(OfferOutcome::Skipped(SkipReason::SmallRegressor))
    );
    let a = DVector::from_vec(vec![1.0, 0.0]);
    assert_eq!(
        buf.offer(0.0, &ETA, &a, 1.0, None),
        Ok(OfferOutcome::Appended(0))
    );
    // |Y − Y_last| = 0.05 < 0.1 |Y|: not novel.
    let near = DVector::from_vec(vec![1.0, 0.05]);
    assert_eq!(
        buf.offer(0.01, &ETA, &near, 1.0, None),
        Ok(OfferOutcome::Skipped(SkipReason::NotNovel))
    );
    let far = DVector::from_vec(vec![1.0, 0.5]);
    assert_eq!(
        buf.offer(0.02, &ETA, &far, 2.0, None),
        Ok(OfferOutcome::Appended(1))
    );
    let slot = &buf.slots()[1];
    assert!((slot.t - 0.02).abs() < 1e-15 && (slot.theta - 2.0).abs() < 1e-15);
    assert_eq!(slot.eta, ETA);
}

#[test]
fn svmax_with_fewer_slots_than_features_never_swaps() {
    // σ_N(B) = 0 for P < N: nothing can beat it beyond the tolerance.
    let mut buf =
        ExperienceBuffer::<2>::new(&settings(3, RecorderKind::default()), 5).expect("valid");
    let mut seq = Seq(7);
    for k in 0..50 {
        let out = buf
            .offer(0.01 * k as f64, &ETA, &seq.vector(5), 1.0, None)
            .expect("finite");
        if k >= 3 {
            assert_eq!(out, OfferOutcome::Kept, "offer {k}");
        }
    }
    assert_eq!(buf.swaps(), 0);
    // The rank-aware recorder does swap.
    let mut rk = ExperienceBuffer::<2>::new(
        &settings(
            3,
            RecorderKind::SvMaxRank {
                rank: 3,
                eps_new: 0.1,
            },
        ),
        5,
    )
    .expect("valid");
    for k in 0..50 {
        rk.offer(0.01 * k as f64, &ETA, &seq.vector(5), 1.0, None)
            .expect("finite");
    }
    assert!(rk.swaps() > 0);
}

#[test]
fn sliding_schedule_keeps_the_last_capacity_points_and_their_sums() {
    let sliding = BufferSettings {
        sliding: true,
        ..settings(4, RecorderKind::Schedule { period: 0.1 })
    };
    let mut buf = ExperienceBuffer::<2>::new(&sliding, 2).expect("valid");
    let y_of = |k: usize| DVector::from_vec(vec![1.0 + k as f64, (k as f64).sin() + 2.0]);
    let theta_of = |k: usize| 0.5 * k as f64;
    let mut outcomes = Vec::new();
    for k in 0..10 {
        // One offer per scheduled instant k * 0.1 s.
        outcomes.push(
            buf.offer(0.1 * k as f64, &ETA, &y_of(k), theta_of(k), None)
                .expect("finite"),
        );
    }
    assert_eq!(outcomes[3], OfferOutcome::Appended(3));
    // Full: instant 4 replaces slot 0 (the oldest), instant 5 slot 1, …, instant 8 slot 0 again.
    assert_eq!(outcomes[4], OfferOutcome::Swapped { slot: 0 });
    assert_eq!(outcomes[5], OfferOutcome::Swapped { slot: 1 });
    assert_eq!(outcomes[8], OfferOutcome::Swapped { slot: 0 });
    assert_eq!(buf.swaps(), 6);
    let mut times: Vec<f64> = buf.slots().iter().map(|s| s.t).collect();
    times.sort_by(f64::total_cmp);
    for (i, &t) in times.iter().enumerate() {
        assert!(
            (t - 0.1 * (6 + i) as f64).abs() < 1e-12,
            "slot times {times:?}"
        );
    }
    // S and b, kept incrementally through the replacements, against the sums formed directly
    // over instants 6..10 (relative 1e-12: a few dozen roundings of numbers of order 100).
    let mut s = DMatrix::<f64>::zeros(2, 2);
    let mut b = DVector::<f64>::zeros(2);
    for k in 6..10 {
        s += y_of(k) * y_of(k).transpose();
        b += y_of(k) * theta_of(k);
    }
    assert!(
        (buf.s() - &s).norm() <= 1e-12 * s.norm(),
        "S {} vs {s}",
        buf.s()
    );
    assert!(
        (buf.b() - &b).norm() <= 1e-12 * b.norm(),
        "b {} vs {b}",
        buf.b()
    );

    // Without `sliding` the same offers stop at the first four points.
    let mut fixed =
        ExperienceBuffer::<2>::new(&settings(4, RecorderKind::Schedule { period: 0.1 }), 2)
            .expect("valid");
    for k in 0..10 {
        fixed
            .offer(0.1 * k as f64, &ETA, &y_of(k), theta_of(k), None)
            .expect("finite");
    }
    assert_eq!(fixed.swaps(), 0);
    assert!((fixed.slots()[3].t - 0.3).abs() < 1e-12);
}

#[test]
fn schedule_takes_the_offer_nearest_each_multiple_of_the_period() {
    let mut buf =
        ExperienceBuffer::<2>::new(&settings(6, RecorderKind::Schedule { period: 0.1 }), 2)
            .expect("valid");
    // Offers every 10 ms with accumulated round-off (t += 0.01), as a simulator makes them.
    let mut t = 0.0;
    let mut outcomes = Vec::new();
    for k in 0..80 {
        let y = DVector::from_vec(vec![1.0 + k as f64, 1.0]);
        outcomes.push(buf.offer(t, &ETA, &y, 0.0, None).expect("finite"));
        t += 0.01;
    }
    let times: Vec<f64> = buf.slots().iter().map(|s| s.t).collect();
    assert_eq!(times.len(), 6);
    for (k, &tk) in times.iter().enumerate() {
        assert!((tk - 0.1 * k as f64).abs() < 1e-9, "slot {k} at {tk}");
    }
    assert_eq!(outcomes[0], OfferOutcome::Appended(0));
    assert_eq!(outcomes[1], OfferOutcome::Skipped(SkipReason::OffSchedule));
    assert_eq!(outcomes[10], OfferOutcome::Appended(1));
    assert_eq!(outcomes[60], OfferOutcome::Skipped(SkipReason::Full));
    assert_eq!(buf.swaps(), 0);

    // A skipped instant (|Y| small at t = 0.1) is lost, not taken at 0.11.
    let mut lossy =
        ExperienceBuffer::<2>::new(&settings(3, RecorderKind::Schedule { period: 0.1 }), 2)
            .expect("valid");
    let y = DVector::from_vec(vec![1.0, 1.0]);
    let zero = DVector::zeros(2);
    lossy.offer(0.0, &ETA, &y, 0.0, None).expect("finite");
    assert_eq!(
        lossy.offer(0.1, &ETA, &zero, 0.0, None),
        Ok(OfferOutcome::Skipped(SkipReason::SmallRegressor))
    );
    assert_eq!(
        lossy.offer(0.11, &ETA, &y, 0.0, None),
        Ok(OfferOutcome::Skipped(SkipReason::OffSchedule))
    );
    // Window is ½ record_period: 0.204 is taken for the instant 0.2, then 0.206 is not.
    assert_eq!(
        lossy.offer(0.204, &ETA, &y, 0.0, None),
        Ok(OfferOutcome::Appended(1))
    );
    assert_eq!(
        lossy.offer(0.206, &ETA, &y, 0.0, None),
        Ok(OfferOutcome::Skipped(SkipReason::OffSchedule))
    );
    assert_eq!(
        lossy.offer(-0.1, &ETA, &y, 0.0, None),
        Ok(OfferOutcome::Skipped(SkipReason::OffSchedule))
    );
    assert_eq!(
        lossy.offer(1e300, &ETA, &y, 0.0, None),
        Ok(OfferOutcome::Skipped(SkipReason::OffSchedule))
    );
}

/// One route's run: the route, its outcomes, its search reports, its swap count.
type RouteRun = (
    SwapSearch,
    Vec<OfferOutcome>,
    Vec<Option<SwapSearchReport>>,
    usize,
);

/// Runs the same seeded offers through the three routes; returns the outcome sequences.
fn run_routes(
    n: usize,
    p: usize,
    recorder: RecorderKind,
    seed: u64,
    offers: usize,
) -> Vec<RouteRun> {
    [SwapSearch::Plain, SwapSearch::Gram, SwapSearch::RankOne]
        .into_iter()
        .map(|route| {
            let s = BufferSettings {
                search: route,
                ..settings(p, recorder)
            };
            let mut buf = ExperienceBuffer::<2>::new(&s, n).expect("valid");
            let mut seq = Seq(seed);
            let mut outs = Vec::new();
            let mut reports = Vec::new();
            for k in 0..offers {
                let y = seq.vector(n);
                outs.push(
                    buf.offer(0.01 * k as f64, &ETA, &y, seq.uniform(), None)
                        .expect("ok"),
                );
                reports.push(buf.last_search().copied());
            }
            (route, outs, reports, buf.swaps())
        })
        .collect()
}

#[test]
fn plain_gram_and_rank_one_routes_make_the_same_decisions() {
    let cases = [
        (23, 25, RecorderKind::SvMax { eps_new: 0.1 }, 11, 300),
        (
            23,
            25,
            RecorderKind::SvMaxRank {
                rank: 17,
                eps_new: 0.1,
            },
            12,
            300,
        ),
        (6, 8, RecorderKind::SvMax { eps_new: 0.1 }, 13, 400),
        (
            6,
            4,
            RecorderKind::SvMaxRank {
                rank: 4,
                eps_new: 0.1,
            },
            14,
            400,
        ),
        (
            10,
            10,
            RecorderKind::SvMaxRank {
                rank: 1,
                eps_new: 0.1,
            },
            15,
            400,
        ),
    ];
    for (n, p, rec, seed, offers) in cases {
        let runs = run_routes(n, p, rec, seed, offers);
        let (_, plain, plain_rep, plain_swaps) = &runs[0];
        assert!(
            *plain_swaps >= 3,
            "case {n}/{p}/{rec:?}: too few swaps ({plain_swaps}) to test"
        );
        for (route, outs, reps, swaps) in &runs[1..] {
            assert_eq!(outs, plain, "case {n}/{p}/{rec:?}: {route:?} vs Plain");
            assert_eq!(swaps, plain_swaps);
            // Criterion values agree to the Gram-route noise floor.
            for (a, b) in reps.iter().zip(plain_rep) {
                if let (Some(a), Some(b)) = (a, b) {
                    assert!((a.current - b.current).abs() <= a.floor, "{a:?} vs {b:?}");
                    assert!((a.best - b.best).abs() <= a.floor, "{a:?} vs {b:?}");
                }
            }
        }
        println!(
            "case N={n} P={p} {rec:?}: {plain_swaps} swaps in {offers} offers, all routes agree"
        );
    }
}

/// Relative Frobenius distance.
fn rel(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).norm() / b.norm().max(f64::MIN_POSITIVE)
}

#[test]
fn incremental_sums_match_recomputed_after_many_swaps() {
    for normalise in [false, true] {
        let (n, p) = (8, 10);
        let s = BufferSettings {
            replay: Replay::Reevaluated,
            normalise,
            recompute_every: 0,
            ..settings(p, RecorderKind::SvMax { eps_new: 0.1 })
        };
        let mut buf = ExperienceBuffer::<2>::new(&s, n).expect("valid");
        let mut seq = Seq(99);
        for k in 0..4000 {
            let y = seq.vector(n) * 3.0;
            let theta = seq.uniform() * 5.0;
            // Re-evaluated rows that shrink (as if the policy had changed): the candidate
            // usually wins, so the slots turn over many times at bounded scale.
            let rows = (buf.stored() > 0).then(|| buf.rows() * 0.5);
            buf.offer(0.01 * k as f64, &ETA, &y, theta, rows.as_ref())
                .expect("ok");
        }
        assert!(buf.swaps() > 1000, "swaps = {}", buf.swaps());
        // Independent sums from the slots.
        let mut s_ref = DMatrix::zeros(n, n);
        let mut b_ref = DMatrix::zeros(n, 1);
        for slot in buf.slots() {
            let w = if normalise {
                1.0 / (1.0 + slot.y.norm_squared()).powi(2)
            } else {
                1.0
            };
            assert!((slot.weight - w).abs() <= 1e-15 * w);
            s_ref += w * &slot.y * slot.y.transpose();
            b_ref += w * slot.theta * &slot.y;
        }
        let (s_inc, b_inc) = (
            buf.s().clone(),
            DMatrix::from_column_slice(n, 1, buf.b().as_slice()),
        );
        let (es, eb) = (rel(&s_inc, &s_ref), rel(&b_inc, &b_ref));
        println!(
            "normalise = {normalise}: {} swaps, rel drift S {es:e}, b {eb:e}",
            buf.swaps()
        );
        assert!(es < 1e-12 && eb < 1e-12, "drift S {es:e}, b {eb:e}");
        buf.recompute_sums();
        assert!(rel(buf.s(), &s_ref) < 1e-14);
    }
}

#[test]
fn reevaluated_uses_current_rows_for_novelty() {
    let s = BufferSettings {
        replay: Replay::Reevaluated,
        ..settings(4, RecorderKind::default())
    };
    let mut buf = ExperienceBuffer::<2>::new(&s, 2).expect("valid");
    let y = DVector::from_vec(vec![1.0, 2.0]);
    buf.offer(0.0, &ETA, &y, 0.0, None).expect("ok");
    // Recorded Y_last = y: the same y is not novel ...
    assert_eq!(
        buf.offer(0.01, &ETA, &y, 0.0, None),
        Ok(OfferOutcome::Skipped(SkipReason::NotNovel))
    );
    // ... but under the current W the stored point's regressor is different.
    let rows = DMatrix::from_row_slice(1, 2, &[-1.0, 0.5]);
    assert_eq!(
        buf.offer(0.02, &ETA, &y, 0.0, Some(&rows)),
        Ok(OfferOutcome::Appended(1))
    );
}

#[test]
fn diagnostics_of_empty_and_small_buffers_serialise_without_nan() {
    let basis = PolynomialBasis::<2>::quadratic().expect("D = 2");
    let buf = ExperienceBuffer::<2>::new(&settings(5, RecorderKind::default()), 3).expect("valid");
    let d = buf.diagnostics(&basis, None).expect("diagnostics");
    assert_eq!(
        (d.stored, d.rank_b, d.rank_bbt, d.null_space_dim),
        (0, 0, 0, 3)
    );
    assert_eq!(d.required_rank, 3);
    assert!(d.sigma_min.abs() < 1e-300 && d.condition.is_none());
    let json = serde_json::to_string(&d).expect("serialise");
    assert!(
        !json.contains("NaN") && json.contains("\"condition\":null"),
        "{json}"
    );

    // One point Y = (1, 1, 0)/√2 ⇒ rank 1, null space = span{(1,−1,0)/√2, (0,0,1)}.
    let mut one = buf.clone();
    let y = DVector::from_vec(vec![1.0, 1.0, 0.0]) / 2f64.sqrt();
    one.offer(0.0, &ETA, &y, 0.0, None).expect("ok");
    let d = one.diagnostics(&basis, None).expect("diagnostics");
    assert_eq!((d.rank_b, d.null_space_dim), (1, 2));
    assert!((d.sigma_max - 1.0).abs() < 1e-14);
    for v in &d.null_space {
        let dot: f64 = v
            .coefficients
            .iter()
            .zip(y.iter())
            .map(|(a, b)| a * b)
            .sum();
        assert!(dot.abs() < 1e-14, "{v}");
    }
    let shown: Vec<String> = d.null_space_sparse.iter().map(|v| format!("{v}")).collect();
    println!("{shown:?}");
    assert!(shown.contains(&"1.000*[eta2^2]".to_string()), "{shown:?}");
    assert!(
        shown.contains(&"0.707*[eta1^2] - 0.707*[eta1*eta2]".to_string())
            || shown.contains(&"0.707*[eta1*eta2] - 0.707*[eta1^2]".to_string()),
        "{shown:?}"
    );
    // Names of the wrong length are an error, not a panic.
    assert!(matches!(
        one.diagnostics_named(&["a".to_string()], None),
        Err(Error::DimensionMismatch {
            expected: 3,
            got: 1,
            ..
        })
    ));
    let summary = one.summary(None).expect("summary");
    assert_eq!((summary.stored, summary.rank_b), (1, 1));
}

/// The trace's summary (singular values without vectors, the Gram eigenvalues) reports the
/// ranks of the full diagnostics exactly and its extreme singular values to round-off, on
/// buffers filling from empty, full-rank and rank-deficient (rank 3 of 6, rows spread over
/// six orders of magnitude) ones.
#[test]
fn summary_agrees_with_the_full_diagnostics() {
    let n = 6;
    let names: Vec<String> = (0..n).map(|i| format!("f{i}")).collect();
    let mut seq = Seq(7);
    let base: Vec<DVector<f64>> = (0..3).map(|_| seq.vector(n)).collect();
    for deficient in [false, true] {
        let s = settings(10, RecorderKind::Schedule { period: 0.1 });
        let mut buf = ExperienceBuffer::<2>::new(&s, n).expect("valid");
        let mut seen_ranks = Vec::new();
        for k in 0..10 {
            let y = if deficient {
                let scale = 10f64.powi(k % 7 - 3);
                (&base[0] * seq.uniform() + &base[1] * seq.uniform() + &base[2] * seq.uniform())
                    * scale
            } else {
                seq.vector(n)
            };
            buf.offer(0.1 * f64::from(k), &ETA, &y, 0.0, None)
                .expect("finite");
            let d = buf.diagnostics_named(&names, None).expect("diagnostics");
            let sm = buf.summary(None).expect("summary");
            assert_eq!(
                (sm.stored, sm.rank_b, sm.rank_bbt),
                (d.stored, d.rank_b, d.rank_bbt),
                "k = {k}, deficient = {deficient}"
            );
            let tol = 1e-12 * d.sigma_max;
            assert!((sm.sigma_max - d.sigma_max).abs() <= tol, "k = {k}");
            assert!((sm.sigma_min - d.sigma_min).abs() <= tol, "k = {k}");
            seen_ranks.push(sm.rank_b);
        }
        // The cases covered: rank growing with the rows, then full (6) or capped at 3.
        let top = if deficient { 3 } else { n };
        assert_eq!(seen_ranks[..3], [1, 2, 3]);
        assert_eq!(*seen_ranks.last().expect("ten"), top);
    }
}
