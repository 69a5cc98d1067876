use control::Linearise;
use dynamics::ControlAffine;
use experiment::plant::spec::*;
use nalgebra::SVector;

fn table(text: &str) -> toml::Table {
    text.parse().expect("toml")
}

/// The linear kind names `A.i.j` then `B.i.j` row by row, round-trips its parameters and
/// builds `f = A x`, `g = B` at its size.
#[test]
fn a_linear_kind_names_its_entries_and_builds_at_its_size() {
    let spec = read_table(table(
        "kind = \"linear\"\nA = [[0.0, 1.0], [-2.0, -0.5]]\nB = [[0.0], [3.0]]",
    ))
    .expect("valid");
    assert_eq!(
        spec.parameter_names(),
        ["A.1.1", "A.1.2", "A.2.1", "A.2.2", "B.1.1", "B.2.1"]
    );
    assert_eq!(spec.parameters(), [0.0, 1.0, -2.0, -0.5, 0.0, 3.0]);
    assert!(spec.second_order());
    let moved = spec
        .with_parameters(&[0.0, 1.0, -4.0, -0.5, 0.0, 2.0])
        .expect("valid");
    let BuiltPlant::S2x1(p) = moved.build().expect("2x1") else {
        panic!("size {:?}", moved.build().map(|b| b.size()));
    };
    let x = SVector::<f64, 2>::new(0.3, -0.2);
    let u = SVector::<f64, 1>::new(0.7);
    let want = SVector::<f64, 2>::new(-0.2, -4.0 * 0.3 + 0.5 * 0.2 + 2.0 * 0.7);
    assert!((p.xdot(&x, &u) - want).amax() < 1e-15);
    let (a, b) = p.linearisation_at_origin().expect("linear");
    assert_eq!((a[(1, 0)], b[(1, 0)]), (-4.0, 2.0));
}

/// Sizes beyond the build's, ragged rows and unknown kinds are refused by name.
#[test]
fn bad_linear_tables_and_unknown_kinds_are_refused() {
    let e = read_table(table(
        "kind = \"linear\"\nA = [[1.0, 0.0], [0.0]]\nB = [[1.0], [1.0]]",
    ))
    .expect("reads")
    .build()
    .expect_err("ragged");
    assert!(e.contains("row 2 has 1 entries"), "{e}");
    let a5 = vec![vec![0.0; 5]; 5];
    let e = LinearSpec {
        a: a5,
        b: vec![vec![1.0]; 5],
    }
    .build()
    .expect_err("5x1");
    assert!(
        e.contains("5 states and 1 inputs") && e.contains("2x1"),
        "{e}"
    );
    let (key, e) = read_table(table("kind = \"satellite\"")).expect_err("unknown");
    assert_eq!(key, "kind");
    assert!(
        e.contains("known kinds: manipulator2, linear, pendulum"),
        "{e}"
    );
    let spec = read_table(table(
        "kind = \"linear\"\nA = [[0.0, 1.0], [0.0, 0.0]]\nB = [[1.0], [0.0]]",
    ))
    .expect("valid");
    assert!(!spec.second_order(), "an input on q is not [q; q̇]");
}

/// `manipulator2` without `kind` is the paper's arm, its seven names those of dynamics.
#[test]
fn the_default_kind_is_the_paper_arm() {
    let spec = read_table(table(
        "p1 = 3.4743\np2 = 0.196\np3 = 0.242\nfd1 = 5.3\nfd2 = 1.1\nfs1 = 8.45\nfs2 = 2.35",
    ))
    .expect("valid");
    assert_eq!(spec.kind(), "manipulator2");
    assert_eq!(
        spec.parameter_names(),
        dynamics::MANIPULATOR_PARAMETER_NAMES
    );
    assert_eq!(spec.build().expect("arm").size(), (4, 2));
    let e = spec
        .with_parameters(&[1.0, 1.0, 1.0, 5.3, 1.1, 8.45, 2.35])
        .expect_err("M not SPD");
    assert!(!e.is_empty());
}
