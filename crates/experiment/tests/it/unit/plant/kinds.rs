use control::Linearise;
use dynamics::{ControlAffine, PendulumParams};
use experiment::plant::kinds::*;
use experiment::plant::spec::{BuiltPlant, PlantSpec};
use nalgebra::SVector;

use experiment::plant::read_table;

/// Each kind reads from its table, names its parameters as dynamics does, builds at its
/// size, and round-trips through its table.
#[test]
fn the_dynamics_kinds_read_name_and_build() {
    let cases = [
        ("kind = \"pendulum\"\nmass = 1.0\nlength = 0.5\ndamping = 0.1\ng = 9.81", (2, 1), "length"),
        ("kind = \"attitude\"\ninertia = [0.12, 0.10, 0.08]", (6, 3), "inertia.2"),
        (
            "kind = \"planar_arm\"\ng = 9.81\nlinks = [{ length = 0.5, mass = 1.0, com = 0.25, inertia = 0.02 }, { length = 0.4, mass = 0.8, com = 0.2, inertia = 0.01 }, { length = 0.3, mass = 0.5, com = 0.15, inertia = 0.005 }]",
            (6, 3),
            "links.2.mass",
        ),
    ];
    for (text, size, name) in cases {
        let spec = read_table(text.parse().expect("toml")).expect("reads");
        assert_eq!(spec.build().expect("builds").size(), size, "{text}");
        assert!(
            spec.parameter_names().iter().any(|n| n == name),
            "{:?}",
            spec.parameter_names()
        );
        let again = read_table(spec.to_table()).expect("round trip");
        assert_eq!(again.parameters(), spec.parameters());
    }
    let five = "kind = \"planar_arm\"\ng = 0.0\nlinks = [{ length = 0.5, mass = 1.0, com = 0.25, inertia = 0.02 }, { length = 0.5, mass = 1.0, com = 0.25, inertia = 0.02 }, { length = 0.5, mass = 1.0, com = 0.25, inertia = 0.02 }, { length = 0.5, mass = 1.0, com = 0.25, inertia = 0.02 }, { length = 0.5, mass = 1.0, com = 0.25, inertia = 0.02 }]";
    let e = read_table(five.parse().expect("toml"))
        .expect("reads")
        .build()
        .expect_err("5 links");
    assert!(e.contains("1 to 4 links"), "{e}");
}

/// The wrapped plant is the dynamics plant, and its central-difference linearisation at
/// the origin agrees with the pendulum's analytic one.
#[test]
fn the_pendulum_kind_is_the_dynamics_pendulum() {
    let params = PendulumParams {
        mass: 0.8,
        length: 0.6,
        damping: 0.2,
        g: 9.81,
    };
    let BuiltPlant::S2x1(p) = PendulumKind(params).build().expect("builds") else {
        panic!("size");
    };
    let truth = params.validate().expect("valid");
    let (x, u) = (
        SVector::<f64, 2>::new(0.4, -0.3),
        SVector::<f64, 1>::new(0.7),
    );
    assert!((p.xdot(&x, &u) - truth.xdot(&x, &u)).amax() < 1e-15);
    let (a, b) = p.linearisation_at_origin().expect("linearises");
    let (a0, b0) = truth.linearisation_at_rest();
    assert!((a - a0).amax() < 1e-8 && (b - b0).amax() < 1e-8, "{a} {a0}");
}
