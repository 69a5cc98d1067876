//! The model-free PPC baseline (SPEC §11): the transformation, the law against a hand
//! evaluation of its formulas, its errors, its settings, and that it never reads the model.

use control::{
    ppc_transform, ControlLaw, ControllerSettings, Error, LowComplexityPpc, PpcSettings,
    RunningCost,
};
use dynamics::{Manipulator, ManipulatorParams, PaperReference, Reference};
use nalgebra::{DVector, Vector4};
use ppf::PpfSpec;

type Res = Result<(), Box<dyn std::error::Error>>;

fn pp_cost() -> Result<RunningCost<4, 2>, Error> {
    Ok(ControllerSettings::pp().validate::<4, 2>()?.cost().clone())
}

/// The default law on the paper's plant and reference.
fn paper_ppc() -> Result<LowComplexityPpc<Manipulator, PaperReference>, Error> {
    LowComplexityPpc::new(
        Manipulator::paper(),
        PaperReference,
        pp_cost()?,
        &PpcSettings::default(),
    )
}

/// `ln((1 + ξ)/(1 − ξ))`, the SPEC's form, computed as written.
fn eps_closed_form(xi: f64) -> f64 {
    ((1.0 + xi) / (1.0 - xi)).ln()
}

#[test]
fn the_transformation_matches_its_closed_form_and_its_derivative() -> Res {
    for k in -199..=199 {
        let xi = f64::from(k) / 200.0;
        let (eps, r) = ppc_transform(xi).ok_or("inside (-1, 1)")?;
        let exact = eps_closed_form(xi);
        assert!(
            (eps - exact).abs() <= 1e-13 * (1.0 + exact.abs()),
            "xi = {xi}: {eps} vs {exact}"
        );
        assert!((r - 2.0 / (1.0 - xi * xi)).abs() <= 1e-13 * r, "xi = {xi}");
        // r = dε/dξ, by a central difference of the closed form (O(h²) error, h = 1e-6).
        let h = 1e-6;
        let fd = (eps_closed_form(xi + h) - eps_closed_form(xi - h)) / (2.0 * h);
        assert!((r - fd).abs() <= 1e-6 * r, "xi = {xi}: r {r} fd {fd}");
        // Odd in ξ, r even (bit for bit).
        let (em, rm) = ppc_transform(-xi).ok_or("inside")?;
        assert!(
            (em + eps).abs() < 1e-300 && (rm - r).abs() < 1e-300,
            "xi = {xi}"
        );
    }
    // Known values: ε(1/2) = ln 3, ε(0) = 0, r(0) = 2.
    let (e, r) = ppc_transform(0.5).ok_or("inside")?;
    assert!((e - 3f64.ln()).abs() < 1e-15 && (r - 8.0 / 3.0).abs() < 1e-15);
    let (e0, r0) = ppc_transform(0.0).ok_or("inside")?;
    assert!(e0.abs() < 1e-300 && (r0 - 2.0).abs() < 1e-300);
    // Near the bound both grow without limit but stay finite; on and beyond it: undefined.
    let (eb, rb) = ppc_transform(1.0 - 1e-12).ok_or("inside")?;
    assert!(eb.is_finite() && eb > 28.0 && rb.is_finite() && rb > 9e11);
    for xi in [1.0, -1.0, 1.5, -3.0, f64::NAN, f64::INFINITY] {
        assert!(ppc_transform(xi).is_none(), "xi = {xi}");
    }
    Ok(())
}

#[test]
fn the_torque_is_the_formula_of_spec_11() -> Res {
    let ppc = paper_ppc()?;
    let law = ppc.law();
    let rho = |t: f64| {
        (control::PAPER_RHO_0 - control::PAPER_RHO_INF) * (-control::PAPER_L * t).exp()
            + control::PAPER_RHO_INF
    };
    // The paper's start, and two points inside both funnels (early and late).
    for (t, offset) in [
        (0.0, Vector4::new(-0.1, 0.1, 0.0, 0.0)),
        (2.3, Vector4::new(0.03, -0.03, -0.05, 0.1)),
        (40.0, Vector4::new(0.0002, -0.0003, 0.05, -0.05)),
    ] {
        let x_r = PaperReference.x_r(t);
        let x = x_r + offset;
        let (v, tau) = law.virtual_velocity_and_torque(t, &x, &x_r)?;
        let alpha = [0.2, 0.25];
        let rho_v = [0.25, 0.3];
        let (k1, k2) = ([0.01, 0.01], [1.5, 0.4]);
        for i in 0..2 {
            let b = alpha[i] * rho(t);
            let xi = (x[i] - x_r[i]) / b;
            let vi = x_r[2 + i] - k1[i] * 2.0 / (1.0 - xi * xi) * eps_closed_form(xi) / b;
            assert!(
                (v[i] - vi).abs() <= 1e-12 * (1.0 + vi.abs()),
                "t = {t}, v{i}"
            );
            let xv = (x[2 + i] - vi) / rho_v[i];
            let ti = -k2[i] * 2.0 / (1.0 - xv * xv) * eps_closed_form(xv) / rho_v[i];
            assert!(
                (tau[i] - ti).abs() <= 1e-10 * (1.0 + ti.abs()),
                "t = {t}, tau{i}"
            );
            assert!((law.position_bound(i, t) - b).abs() <= 1e-15);
            assert!((law.velocity_bound(i, t) - rho_v[i]).abs() <= 1e-15);
        }
    }
    // On the reference the position errors vanish, v = q̇_r, and so does the torque.
    let t = 1.7;
    let x_r = PaperReference.x_r(t);
    let tau = law.torque(t, &x_r, &x_r)?;
    assert!(tau.amax() < 1e-15, "{tau}");
    Ok(())
}

#[test]
fn the_control_does_not_depend_on_the_model() -> Res {
    let settings = PpcSettings::default();
    let nominal = Manipulator::paper();
    let off = ManipulatorParams {
        p1: 3.4743 * 1.5,
        p2: 0.196 * 0.5,
        p3: 0.242 * 1.5,
        fd1: 5.3 * 0.5,
        fd2: 1.1 * 1.5,
        fs1: 8.45 * 0.5,
        fs2: 2.35 * 1.5,
    }
    .validate()?;
    let mut a = LowComplexityPpc::new(nominal, PaperReference, pp_cost()?, &settings)?;
    let mut b = LowComplexityPpc::new(off, PaperReference, pp_cost()?, &settings)?;
    let none = DVector::zeros(0);
    for k in 0..25 {
        let t = 0.9 * f64::from(k);
        let x_r = PaperReference.x_r(t);
        let x = x_r
            + Vector4::new(0.004, -0.003, 0.05, -0.04)
                * (0.3 * f64::from(k)).sin()
                * (a.law().position_bound(0, t) / 0.2);
        let ca = a.control(t, &x, &none)?;
        let cb = b.control(t, &x, &none)?;
        // The torque is the same bit for bit; only the bookkeeping mu = u - nu differs.
        assert_eq!(ca.u.as_slice(), cb.u.as_slice(), "t = {t}");
        assert!((ca.nu - cb.nu).amax() > 1e-3, "the two models differ in nu");
        assert!((ca.mu - (ca.u - ca.nu)).amax() < 1e-12);
        assert!((ca.nu - a.problem().feedforward(t, &x_r)?).amax() < 1e-15);
    }
    assert!(!a.learns() && a.parameter_count() == 0 && a.evaluation_epoch().is_some());
    Ok(())
}

#[test]
fn outside_a_funnel_the_law_is_undefined_and_says_where() -> Res {
    let mut ppc = paper_ppc()?;
    let none = DVector::zeros(0);
    let t = 3.0;
    let x_r = PaperReference.x_r(t);
    // e2 exactly on its bound: position funnel, joint 2.
    let b2 = ppc.law().position_bound(1, t);
    let x = x_r + Vector4::new(0.0, b2, 0.0, 0.0);
    match ppc.control(t, &x, &none) {
        Err(Error::ControlUndefined {
            what,
            index,
            time,
            value,
            bound,
        }) => {
            assert!(what.contains("position") && index == 2);
            assert!((time - t).abs() < 1e-300 && (value - b2).abs() < 1e-15);
            assert!((bound - b2).abs() < 1e-300);
        }
        other => panic!("expected ControlUndefined, got {other:?}"),
    }
    // On the reference in position but 0.5 rad/s too fast on joint 1: e_v1 = −0.5, beyond 0.25.
    let x = x_r + Vector4::new(0.0, 0.0, -0.5, 0.0);
    let e = ppc.control(t, &x, &none).err().ok_or("must fail")?;
    assert!(
        matches!(&e, Error::ControlUndefined { what, index: 1, value, bound, .. }
            if what.contains("velocity") && (*value + 0.5).abs() < 1e-12 && (*bound - 0.25).abs() < 1e-15),
        "{e:?}"
    );
    let text = e.to_string();
    assert!(
        text.contains("t = 3 s") && text.contains("velocity error e_v 1"),
        "{text}"
    );
    // A non-finite state is named as such, not as a funnel.
    let x = Vector4::new(0.0, f64::NAN, 0.0, 0.0);
    assert!(matches!(
        ppc.control(t, &x, &none),
        Err(Error::NonFinite { index: 2, .. })
    ));
    Ok(())
}

#[test]
fn settings_are_checked_and_read_with_defaults() -> Res {
    let d = PpcSettings::default();
    let json = serde_json::to_string(&d)?;
    let back: PpcSettings = serde_json::from_str(&json)?;
    assert_eq!(back, d);
    // Every field has a default; unknown fields are refused.
    let partial: PpcSettings = serde_json::from_str(r#"{"k1": [0.02, 0.03]}"#)?;
    assert_eq!(
        partial.k1.map(f64::to_bits),
        [0.02f64.to_bits(), 0.03f64.to_bits()]
    );
    assert_eq!(
        PpcSettings {
            k1: d.k1,
            ..partial
        },
        d
    );
    assert!(serde_json::from_str::<PpcSettings>(r#"{"k3": [1.0, 1.0]}"#).is_err());
    assert!(serde_json::from_str::<PpcSettings>(r#"{"k1": [1.0]}"#).is_err());
    for (s, name) in [
        (
            PpcSettings {
                k1: [0.01, 0.0],
                ..d.clone()
            },
            "k1[2]",
        ),
        (
            PpcSettings {
                k2: [f64::NAN, 1.0],
                ..d.clone()
            },
            "k2[1]",
        ),
        (
            PpcSettings {
                alpha_q: [-0.2, 0.25],
                ..d.clone()
            },
            "alpha_q[1]",
        ),
    ] {
        match s.validate() {
            Err(Error::InvalidSetting { name: n, .. }) => assert_eq!(n, name),
            other => panic!("{name}: {other:?}"),
        }
    }
    let bad_ppf = PpcSettings {
        rho_v: [
            PpfSpec::Constant { rho: 0.2 },
            PpfSpec::Constant { rho: -1.0 },
        ],
        ..d
    };
    assert!(matches!(bad_ppf.validate(), Err(Error::Ppf(_))));
    Ok(())
}

#[test]
fn the_torque_opposes_the_velocity_error() -> Res {
    let ppc = paper_ppc()?;
    let t = 10.0;
    let x_r = PaperReference.x_r(t);
    let mut last = 0.0;
    // On the position reference v = q̇_r: tau1 is odd and strictly decreasing in e_v1.
    for k in -19..=19 {
        let dv = 0.25 * f64::from(k) / 20.0;
        let x = x_r + Vector4::new(0.0, 0.0, dv, 0.0);
        let tau = ppc.law().torque(t, &x, &x_r)?;
        assert!(
            tau[0] * dv <= 0.0 && tau[1].abs() < 1e-12,
            "dv = {dv}: {tau}"
        );
        if k > -19 {
            assert!(tau[0] < last, "dv = {dv}");
        }
        last = tau[0];
    }
    Ok(())
}
