//! One test per `Error` variant: the error is returned (never a panic, NaN or ∞) and carries
//! the data that names what went wrong.

use nalgebra::{Vector1, Vector2};
use ppf::{
    check_samples, check_signal, AnyPpf, BarrierPenalty, ConstantPpf, Error, ExponentialPpf,
    Funnel, Ppf, PpfSpec,
};
use serde::de::value::{Error as DeError, MapDeserializer};
use serde::Deserialize;

fn invalid(r: Result<impl std::fmt::Debug, Error>) -> (String, f64) {
    match r {
        Err(Error::InvalidParameter { name, value, .. }) => (name, value),
        other => panic!("expected InvalidParameter, got {other:?}"),
    }
}

#[test]
fn invalid_parameter_names_the_parameter_and_value() {
    let nan = f64::NAN;
    assert_eq!(
        invalid(ExponentialPpf::new(1.0, 0.0, 0.1)),
        ("rho_inf".into(), 0.0)
    );
    assert_eq!(
        invalid(ExponentialPpf::new(1.0, -1.0, 0.1)),
        ("rho_inf".into(), -1.0)
    );
    assert_eq!(
        invalid(ExponentialPpf::new(0.5, 0.5, 0.1)),
        ("rho_0".into(), 0.5)
    );
    assert_eq!(
        invalid(ExponentialPpf::new(1.0, 0.5, 0.0)),
        ("l".into(), 0.0)
    );
    assert_eq!(
        invalid(ExponentialPpf::new(1.0, 0.5, -2.0)),
        ("l".into(), -2.0)
    );
    assert_eq!(
        invalid(ExponentialPpf::new(f64::INFINITY, 0.5, 0.1)).0,
        "rho_0"
    );
    assert!(invalid(ExponentialPpf::new(1.0, nan, 0.1)).1.is_nan());
    assert_eq!(invalid(ExponentialPpf::new(1.0, 0.5, nan)).0, "l");
    assert_eq!(invalid(ConstantPpf::new(0.0)), ("rho".into(), 0.0));
    assert_eq!(invalid(ConstantPpf::new(f64::INFINITY)).0, "rho");
    assert_eq!(
        invalid(
            PpfSpec::Exponential {
                rho_0: 1.0,
                rho_inf: 2.0,
                l: 0.1
            }
            .build()
        ),
        ("rho_0".into(), 1.0)
    );

    let rho = ConstantPpf::new(1.0).expect("valid");
    assert_eq!(
        invalid(Funnel::uniform([1.0, -0.5], rho)),
        ("alpha[2]".into(), -0.5)
    );
    assert_eq!(
        invalid(Funnel::uniform([0.0, 1.0], rho)),
        ("alpha[1]".into(), 0.0)
    );
    let f = Funnel::uniform([1.0, 1.0], rho).expect("valid");
    assert_eq!(
        invalid(BarrierPenalty::new(f.clone(), [1.0, -1.0])),
        ("k[2]".into(), -1.0)
    );
    let p = BarrierPenalty::new(f.clone(), [1.0, 1.0]).expect("valid");
    assert_eq!(invalid(p.with_reference(f.clone(), [nan, 1.0])).0, "h[1]");

    let s = |_t: f64| Vector2::zeros();
    assert_eq!(
        invalid(check_signal(&f, s, 0.0, 1.0, 0.0)),
        ("dt".into(), 0.0)
    );
    assert_eq!(invalid(check_signal(&f, s, 0.0, 1.0, 1e-300)).0, "dt");
    assert_eq!(
        invalid(check_signal(&f, s, 2.0, 1.0, 0.1)),
        ("t1".into(), 1.0)
    );
    assert_eq!(invalid(check_signal(&f, s, nan, 1.0, 0.1)).0, "t0");
    assert_eq!(invalid(check_samples(&f, &[], &[])).0, "times");
    let two = [Vector2::zeros(); 2];
    assert_eq!(
        invalid(check_samples(&f, &[1.0, 1.0], &two)),
        ("times[2]".into(), 1.0)
    );
}

#[test]
fn invalid_parameter_on_deserialisation() {
    // Deserialising goes through the validating constructors.
    let map =
        |pairs: Vec<(&'static str, f64)>| MapDeserializer::<_, DeError>::new(pairs.into_iter());
    let ok = ExponentialPpf::deserialize(map(vec![("rho_0", 1.0), ("rho_inf", 0.1), ("l", 0.5)]));
    assert_eq!(ok.map(|p| p.l()).ok(), Some(0.5));
    let bad = ExponentialPpf::deserialize(map(vec![("rho_0", 0.1), ("rho_inf", 1.0), ("l", 0.5)]));
    let msg = bad
        .expect_err("rho_0 <= rho_inf must be rejected")
        .to_string();
    assert!(msg.contains("rho_0"), "{msg}");
    let bad = ConstantPpf::deserialize(map(vec![("rho", -1.0)]));
    assert!(bad
        .expect_err("rho <= 0 must be rejected")
        .to_string()
        .contains("rho"));
}

#[test]
fn barrier_violated_carries_index_time_value_bound() -> ppf::Result<()> {
    let f = Funnel::uniform([0.5, 2.0], ConstantPpf::new(1.0)?)?;
    let p = BarrierPenalty::new(f.clone(), [1.0, 1.0])?;
    let e = Vector2::new(0.1, -2.0);
    let expected = Error::BarrierViolated {
        index: 2,
        time: 3.0,
        value: -2.0,
        bound: 2.0,
    };
    assert_eq!(f.check(&e, 3.0), Err(expected.clone()));
    assert_eq!(p.value(&e, &Vector2::zeros(), 3.0), Err(expected.clone()));
    assert_eq!(p.gradient_e(&e, 3.0), Err(expected.clone()));
    assert_eq!(
        expected.to_string(),
        "tracking-error barrier e2 crossed at t = 3 s: |e2| = -2 >= bound 2"
    );
    // Both outside: the first index is reported.
    let both = Vector2::new(0.7, 5.0);
    assert!(matches!(
        f.check(&both, 0.0),
        Err(Error::BarrierViolated { index: 1, .. })
    ));
    Ok(())
}

#[test]
fn reference_barrier_violated_is_its_own_variant() -> ppf::Result<()> {
    let rho = AnyPpf::from(ExponentialPpf::paper());
    let fe = Funnel::uniform([0.2, 0.25], rho)?;
    let fr = Funnel::uniform([10.0; 2], rho)?; // the paper-literal rho_r = rho
    let p = BarrierPenalty::new(fe, [1.0, 0.3])?.with_reference(fr, [0.01; 2])?;
    let t = 100.0;
    let bound = 10.0 * rho.value(t);
    let xr = Vector2::new(0.0, 1.0);
    let expected = Error::ReferenceBarrierViolated {
        index: 2,
        time: t,
        value: 1.0,
        bound,
    };
    assert_eq!(p.value(&Vector2::zeros(), &xr, t), Err(expected.clone()));
    assert_eq!(p.reference_term(&xr, t), Err(expected.clone()));
    assert_eq!(p.gradient_xr(&xr, t), Err(expected));
    Ok(())
}

#[test]
fn non_finite_inputs_are_named() -> ppf::Result<()> {
    let f = Funnel::uniform([1.0; 2], ConstantPpf::new(1.0)?)?;
    let p = BarrierPenalty::new(f.clone(), [1.0; 2])?;
    let z = Vector2::zeros();
    assert!(matches!(
        p.value(&Vector2::new(0.0, f64::INFINITY), &z, 1.0),
        Err(Error::NonFinite {
            name: "e",
            index: 2,
            ..
        })
    ));
    // x_r is checked even without a reference barrier.
    assert!(matches!(
        p.value(&z, &Vector2::new(f64::NAN, 0.0), 1.0),
        Err(Error::NonFinite {
            name: "x_r",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        p.gradient_xr(&z, f64::NAN),
        Err(Error::NonFinite {
            name: "t",
            index: 0,
            ..
        })
    ));
    assert!(matches!(
        f.check(&Vector2::new(f64::NAN, 0.0), 0.0),
        Err(Error::NonFinite {
            name: "s",
            index: 1,
            ..
        })
    ));
    let signal = |t: f64| Vector2::new(0.0, if t > 0.5 { f64::NAN } else { 0.0 });
    assert!(matches!(
        check_signal(&f, signal, 0.0, 1.0, 0.1),
        Err(Error::NonFinite {
            name: "signal",
            index: 2,
            ..
        })
    ));
    assert!(matches!(
        check_samples(&f, &[0.0, f64::INFINITY], &[z, z]),
        Err(Error::NonFinite {
            name: "t",
            index: 0,
            ..
        })
    ));
    Ok(())
}

/// A faulty user PPF: negative after 1 s, NaN after 2 s.
#[derive(Debug, Clone)]
struct Faulty;

impl Ppf for Faulty {
    fn value(&self, t: f64) -> f64 {
        if t > 2.0 {
            f64::NAN
        } else if t > 1.0 {
            -1.0
        } else {
            1.0
        }
    }
    fn derivative(&self, _t: f64) -> f64 {
        0.0
    }
}

#[test]
fn invalid_ppf_value_from_a_user_ppf() -> ppf::Result<()> {
    let f = Funnel::uniform([1.0], Faulty)?;
    let p = BarrierPenalty::new(f.clone(), [1.0])?;
    let z = Vector1::zeros();
    assert_eq!(f.check(&z, 0.5), Ok(()));
    assert_eq!(
        f.check(&z, 1.5),
        Err(Error::InvalidPpfValue {
            index: 1,
            time: 1.5,
            value: -1.0
        })
    );
    assert!(matches!(
        p.value(&z, &z, 3.0),
        Err(Error::InvalidPpfValue { index: 1, time, value }) if value.is_nan() && time > 2.9
    ));
    // The grid reaches the faulty region before any crossing.
    assert!(matches!(
        check_signal(&f, |_| z, 0.0, 2.0, 0.25),
        Err(Error::InvalidPpfValue { index: 1, .. })
    ));
    // Caught at construction when already wrong at t = 0.
    assert!(matches!(
        Funnel::uniform([1.0], ConstantPpfLike(-1.0)),
        Err(Error::InvalidParameter { ref name, .. }) if name == "rho[1](0)"
    ));
    // alpha * rho overflowing the f64 range is caught too.
    let huge = Funnel::uniform([1e300], ConstantPpf::new(1e300)?)?;
    assert!(matches!(
        huge.check(&z, 0.0),
        Err(Error::InvalidPpfValue { .. })
    ));
    Ok(())
}

#[derive(Debug, Clone)]
struct ConstantPpfLike(f64);

impl Ppf for ConstantPpfLike {
    fn value(&self, _t: f64) -> f64 {
        self.0
    }
    fn derivative(&self, _t: f64) -> f64 {
        0.0
    }
}

#[test]
fn length_mismatch_of_samples() -> ppf::Result<()> {
    let f = Funnel::uniform([1.0], ConstantPpf::new(1.0)?)?;
    assert_eq!(
        check_samples(&f, &[0.0, 1.0], &[Vector1::zeros()]),
        Err(Error::LengthMismatch {
            times: 2,
            samples: 1
        })
    );
    Ok(())
}

#[test]
fn overflow_instead_of_infinity() -> ppf::Result<()> {
    // Penalty: a huge weight right at the bound (term ~ 36 k > f64::MAX).
    let f = Funnel::uniform([1.0], ConstantPpf::new(1.0)?)?;
    let p = BarrierPenalty::new(f, [1e308])?;
    let e = Vector1::new(1.0f64.next_down());
    assert_eq!(
        p.value(&e, &Vector1::zeros(), 2.0),
        Err(Error::Overflow {
            quantity: "penalty",
            time: 2.0
        })
    );
    // Gradient: a tiny bound, one ulp inside (2 / (b · 2^-52) > f64::MAX).
    let b = 1e-300;
    let f = Funnel::uniform([1.0], ConstantPpf::new(b)?)?;
    let p = BarrierPenalty::new(f, [1.0])?;
    let e = Vector1::new(b.next_down());
    assert!(p.error_term(&e, 0.0)?.is_finite());
    assert_eq!(
        p.gradient_e(&e, 0.0),
        Err(Error::Overflow {
            quantity: "gradient",
            time: 0.0
        })
    );
    Ok(())
}
