use experiment::sweep::engine::*;
use experiment::sweep::SplitMix64;

fn perturbation() -> Perturbation {
    Perturbation {
        names: vec!["a".into(), "b".into(), "c".into()],
        nominal: vec![2.0, -3.0, 5.0],
        spreads: vec![0.5, 0.0, 0.1],
        x0: vec![1.0, 0.0],
        x0_rel: vec![0.2, 0.2],
        x0_abs: vec![0.0, 0.3],
    }
}

/// The draw is the SplitMix64 stream of the seed, used in a fixed order (each parameter,
/// then `(u_rel, u_abs)` per state), recomputed here by hand.
#[test]
fn a_draw_is_the_seeds_stream_in_draw_order() {
    let p = perturbation();
    for seed in [0, 1, 0xDEAD_BEEF] {
        let d = p.draw(seed);
        let mut g = SplitMix64::new(seed);
        let u: Vec<f64> = (0..7).map(|_| g.symmetric()).collect();
        let want = [2.0 * (1.0 + 0.5 * u[0]), -3.0, 5.0 * (1.0 + 0.1 * u[2])];
        assert_eq!(d.parameters, want, "seed {seed}");
        assert_eq!(
            d.x0,
            vec![1.0 * (1.0 + 0.2 * u[3]), 0.3 * u[6]],
            "seed {seed}"
        );
        assert_eq!(p.draw(seed), d, "repeatable");
        for ((v, v0), s) in d.parameters.iter().zip(&p.nominal).zip(&p.spreads) {
            assert!((v - v0).abs() <= s * v0.abs(), "{v} from {v0} by {s}");
        }
    }
    assert_ne!(p.draw(1), p.draw(2));
}

/// A new spread on one quantity leaves every other quantity's draw of a seed alone.
#[test]
fn a_new_spread_leaves_the_other_draws_alone() {
    let p = perturbation();
    let mut q = p.clone();
    q.spreads[1] = 0.3;
    let (a, b) = (p.draw(9), q.draw(9));
    let bits = |d: &Draw| d.parameters.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    let (x, y) = (bits(&a), bits(&b));
    assert_eq!((x[0], x[2]), (y[0], y[2]));
    assert_ne!(x[1], y[1]);
    assert_eq!(a.x0, b.x0);
}

#[test]
fn the_columns_name_the_parameters_then_x0() {
    let p = perturbation();
    let d = p.draw(4);
    let c = p.columns(&d);
    let names: Vec<String> = c.iter().map(|(n, _)| n.clone()).collect();
    assert_eq!(names, ["a", "b", "c", "x0_1", "x0_2"]);
    assert_eq!(names, p.column_names());
    assert_eq!(c[4].1.to_bits(), d.x0[1].to_bits());
}
