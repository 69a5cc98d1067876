"""Plants of numpy callables with a regressor (online identification, the funnel guard) and
with an analytic linearisation: each against the library's own kind run identically (SPEC
§11, §16). The regressor's contract is the kinds' (`dynamics::LinearInParameters`):
u = d/dt[Y_a(x) θ] + Y_b(x) θ whenever ẋ = f(x, θ) + g(x, θ) u."""

import math

import numpy as np
import pytest

import prescribed
from test_plants import largest_difference

# -- the pendulum in its regression parameters θ = (m l², b, m g l) -------------------------

NOMINAL = {"mass": 1.0, "length": 1.0, "damping": 0.1, "g": 9.81}


def regression(mass, length, damping, g):
    return {"inertia": mass * length**2, "damping": damping, "gravity_torque": mass * g * length}


def pendulum_fg(x, th):
    inertia, damping, gravity_torque = th
    rhs = -damping * x[1] - gravity_torque * math.sin(x[0])
    return np.array([x[1], rhs / inertia]), np.array([[0.0], [1.0 / inertia]])


def pendulum_regressor(x):
    """Y_a θ = m l² θ̇ (the momentum), Y_b θ = b θ̇ + m g l sin θ."""
    return np.array([[x[1], 0.0, 0.0]]), np.array([[0.0, x[1], math.sin(x[0])]])


# The built-in pendulum's physical set with the identification's default margin 1e-2: the
# inertia at least 1 % of the nominal one, damping and gravity torque non-negative.
PENDULUM_BOUNDS = {"inertia": (1e-2 * 1.0, None), "damping": (0.0, None), "gravity_torque": (0.0, None)}


def numpy_pendulum(**physical):
    return prescribed.Plant(
        fg=pendulum_fg,
        n=2,
        m=1,
        parameters=regression(**{**NOMINAL, **physical}),
        regressor=pendulum_regressor,
        bounds=PENDULUM_BOUNDS,
    )


IDENTIFIED = {
    "run.horizon": 8.0,
    "identification": {"window": 0.2, "offer_period": 0.05, "stack_size": 20, "rate": 5.0},
    "guard": {"threshold": 0.6, "gain": 20.0},
}


def test_a_numpy_pendulum_with_a_regressor_identifies_as_the_built_in_kind():
    """A true pendulum 30 % heavier than the model, identified online with the funnel guard
    on: the numpy plant and model (with their regressor) and the library's `pendulum` kind
    give the same trace, costs and estimates to 1e-9, and the estimate reaches the truth."""
    ours = prescribed.simulate(numpy_pendulum(mass=1.3), "pendulum", model=numpy_pendulum(), set=IDENTIFIED)
    built = prescribed.run(
        "pendulum", set={**IDENTIFIED, "plant.mass": 1.3, "model": {"kind": "pendulum", **NOMINAL}}
    )
    assert ours.status == built.status == "completed"
    assert largest_difference(ours, built) < 1e-9
    a, b = ours.metrics["identification"], built.metrics["identification"]
    assert a["names"] == b["names"] == ["inertia", "damping", "gravity_torque"]
    truth = list(regression(**{**NOMINAL, "mass": 1.3}).values())
    assert np.allclose(a["theta_true"], truth, rtol=1e-15) and np.allclose(b["theta_true"], truth, rtol=1e-15)
    assert np.allclose(a["theta_final"], b["theta_final"], rtol=1e-9, atol=0)
    assert a["rel_error_final"] < 1e-2, a["rel_error_final"]
    # The identification is what keeps the funnel: without it the same loop loses it.
    plain = prescribed.simulate(
        numpy_pendulum(mass=1.3), "pendulum", model=numpy_pendulum(), set={"run.horizon": 8.0}
    )
    assert plain.status == "barrier_crossed"


def test_identification_files_are_written_with_the_run(tmp_path):
    r = prescribed.simulate(
        numpy_pendulum(mass=1.3), "pendulum", model=numpy_pendulum(), set={**IDENTIFIED, "run.horizon": 1.0}, out=tmp_path
    )
    folder = tmp_path / "pendulum"
    written = sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))
    assert written == ["identification.csv", "metrics.json", "trace.csv"]
    header = (folder / "identification.csv").read_text().splitlines()[0]
    assert header == "t,theta1,theta2,theta3,rel_error,stack_min_eig,stack_stored"
    assert r.metrics["config"]["model_plant"]["regressor"] is True


def test_the_regressor_contract_is_checked_by_name():
    params = regression(**NOMINAL)

    def make(regressor, parameters=params, **kw):
        return prescribed.Plant(fg=pendulum_fg, n=2, m=1, parameters=parameters, regressor=regressor, **kw)

    # Y_b with cos θ for sin θ: the drift identity fails, naming the argument and the state.
    with pytest.raises(ValueError, match=r"regressor: .* Y_b\(x\) θ = .* must be 0") as e:
        make(lambda x: (pendulum_regressor(x)[0], np.array([[0.0, x[1], math.cos(x[0])]])))
    assert "at x = [" in str(e.value)
    # Y_a as twice the momentum: ∂(Y_a θ)/∂x g is 2, not the identity.
    with pytest.raises(ValueError, match=r"regressor: .* · g\(x\) = \[\[2.0\]\] where it must be the identity"):
        make(lambda x: (2 * pendulum_regressor(x)[0], 2 * pendulum_regressor(x)[1]))
    # The physical parameters are not the regression parameters: f is not linear in them.
    with pytest.raises(ValueError, match="regressor: the plant is not"):
        prescribed.Plant(
            fg=lambda x, th: pendulum_fg(x, list(regression(*th).values())),
            n=2, m=1, parameters=NOMINAL, regressor=lambda x: (np.zeros((1, 4)), np.zeros((1, 4))),
        )
    with pytest.raises(ValueError, match=r"regressor's Y_a returned an array of shape \(1, 2\), expected \(1, 3\)"):
        make(lambda x: (np.zeros((1, 2)), np.zeros((1, 3))))
    with pytest.raises(ValueError, match=r"regressor's Y_b returned nan at entry \(1, 3\) \(input u1, parameter 'gravity_torque'\)"):
        make(lambda x: (pendulum_regressor(x)[0], np.array([0.0, x[1], np.nan])))
    with pytest.raises(ValueError, match=r"regressor\(x\) must return a pair"):
        make(lambda x: np.zeros(3))
    with pytest.raises(TypeError, match="regressor must be callable"):
        make(3)
    with pytest.raises(ValueError, match="regressor=: the plant needs its parameters"):
        prescribed.Plant(lambda x: -x, lambda x: np.array([0.0, 1.0]), n=2, m=1, regressor=pendulum_regressor)
    with pytest.raises(ValueError, match=r"2 parameters is not compiled in this build \(at this size it identifies 3 or 4"):
        prescribed.Plant(
            fg=lambda x, th: (np.zeros(2), np.array([0.0, 1.0])), n=2, m=1, parameters={"a": 1.0, "b": 2.0},
            regressor=lambda x: (np.zeros((1, 2)), np.zeros((1, 2))),
        )
    # Bounds: by name, holding the value, only with a regressor.
    with pytest.raises(KeyError, match="'mass' is not a parameter; the parameters: inertia, damping, gravity_torque"):
        make(pendulum_regressor, bounds={"mass": (0.0, None)})
    with pytest.raises(ValueError, match=r"bounds\['damping'\] = \(0.5, inf\) must hold the parameter's value 0.1"):
        make(pendulum_regressor, bounds={"damping": (0.5, None)})
    with pytest.raises(TypeError, match="bounds= .* needs regressor="):
        prescribed.Plant(fg=pendulum_fg, n=2, m=1, parameters=params, bounds={"damping": (0.0, None)})
    # A plant that is linear in its parameters passes; so does the unit-vector form for m = 1.
    ok = make(lambda x: (np.array([x[1], 0.0, 0.0]), np.array([0.0, x[1], math.sin(x[0])])))
    ya, yb = ok.regressor_at([0.2, -0.1])
    assert ya.shape == yb.shape == (1, 3) and yb[0, 2] == math.sin(0.2)


def test_identification_needs_the_models_regressor():
    plain = prescribed.Plant(fg=pendulum_fg, n=2, m=1, parameters=regression(**NOMINAL))
    with pytest.raises(prescribed.Error, match="`identification`: online identification needs the model's regressor"):
        prescribed.simulate(plain, "pendulum", set=IDENTIFIED)
    with pytest.raises(prescribed.Error, match="`identification`: the fixed policy"):
        prescribed.simulate(numpy_pendulum(), "pendulum", set={**IDENTIFIED, "policy.kind": "fixed"})


def test_a_regressor_that_raises_mid_run_propagates_with_the_state():
    class Broken(Exception):
        pass

    armed = []

    def regressor(x):
        if armed and x[0] < -0.2:
            raise Broken("no large negative angles")
        return pendulum_regressor(x)

    plant = prescribed.Plant(
        fg=pendulum_fg, n=2, m=1, parameters=regression(**NOMINAL), regressor=regressor, bounds=PENDULUM_BOUNDS
    )
    armed.append(True)
    with pytest.raises(Broken) as e:
        prescribed.simulate(plant, "pendulum", set={**IDENTIFIED, "run.horizon": 5.0})
    note = " ".join(getattr(e.value, "__notes__", []))
    assert "regressor(x) raised at x = [" in note, note


# -- the paper's arm in numpy, with its analytic linearisation -------------------------------

ARM = {"p1": 3.4743, "p2": 0.196, "p3": 0.242, "fd1": 5.3, "fd2": 1.1, "fs1": 8.45, "fs2": 2.35}


def arm_fg(x, th):
    """SPEC §3: f = [q̇; M⁻¹(−(C + F_d) q̇ − F_s(q̇))], g = [0; M⁻¹], in the operations'
    order of dynamics::Manipulator."""
    p1, p2, p3, fd1, fd2, fs1, fs2 = th
    c2, s2 = math.cos(x[1]), math.sin(x[1])
    qd1, qd2 = x[2], x[3]
    m11, m12 = p1 + 2.0 * p3 * c2, p2 + p3 * c2
    det = p1 * p2 - p2 * p2 - p3 * p3 * c2 * c2
    inv = np.array([[p2 / det, -m12 / det], [-m12 / det, m11 / det]])
    h = p3 * s2
    rhs = np.array(
        [
            -((-h * qd2 + fd1) * qd1 + (-h * (qd1 + qd2)) * qd2) - fs1 * math.tanh(qd1),
            -(h * qd1 * qd1 + fd2 * qd2) - fs2 * math.tanh(qd2),
        ]
    )
    g = np.zeros((4, 2))
    g[2:, :] = inv
    return np.concatenate([[qd1, qd2], inv @ rhs]), g


def arm_linearisation(th):
    """A = [[0, I], [0, −M0⁻¹(F_d + diag(f_s))]], B = [0; M0⁻¹] (tanh′(0) = 1, M0 = M(q2 = 0))."""
    p1, p2, p3, fd1, fd2, fs1, fs2 = th
    m0 = np.array([[p1 + 2.0 * p3, p2 + p3], [p2 + p3, p2]])
    inv = np.linalg.inv(m0)
    a = np.zeros((4, 4))
    a[0, 2] = a[1, 3] = 1.0
    a[2:, 2:] = -inv @ np.diag([fd1 + fs1, fd2 + fs2])
    b = np.zeros((4, 2))
    b[2:, :] = inv
    return a, b


def arm_regressor(x):
    """SPEC §11's Y_a, Y_b."""
    c2, s2, qd1, qd2 = math.cos(x[1]), math.sin(x[1]), x[2], x[3]
    ya = np.array([[qd1, qd2, c2 * (2 * qd1 + qd2), 0, 0, 0, 0], [0, qd1 + qd2, c2 * qd1, 0, 0, 0, 0]], float)
    yb = np.array(
        [[0, 0, 0, qd1, 0, math.tanh(qd1), 0], [0, 0, s2 * qd1 * (qd1 + qd2), 0, qd2, 0, math.tanh(qd2)]], float
    )
    return ya, yb


def numpy_arm(linearisation=arm_linearisation, **kw):
    return prescribed.Plant(fg=arm_fg, n=4, m=2, parameters={**ARM, **kw}, linearisation=linearisation)


ARM_RUN = {"run.horizon": 5.0}


def test_a_numpy_arm_with_its_analytic_linearisation_matches_manipulator2():
    """The pp suite's settings on the numpy arm and on the library's `manipulator2` kind: with
    the analytic linearisation the trace, costs and weights agree to 1e-9 (6.5e-14 over the
    whole 100 s run, measured); with the central difference (the default) the LQR start W0
    differs by the difference's error, more than 1e-9 in absolute terms (1.7e-11 relative
    over the 100 s run)."""
    built = prescribed.simulate(prescribed.Plant.builtin("manipulator2", **ARM), "pp", set=ARM_RUN)
    ours = prescribed.simulate(numpy_arm(), "pp", set=ARM_RUN)
    assert ours.status == built.status == "completed"
    assert largest_difference(ours, built) < 1e-9
    assert np.allclose(ours.metrics["initial_weights"], built.metrics["initial_weights"], rtol=0, atol=1e-12)
    differenced = prescribed.simulate(numpy_arm(linearisation=None), "pp", set={"run.horizon": 0.5})
    w0 = np.array(differenced.metrics["initial_weights"]) - np.array(built.metrics["initial_weights"])
    assert np.abs(w0).max() > 1e-9


def test_a_given_linearisation_is_checked_against_the_central_difference():
    a, b = numpy_arm().linearise()
    assert np.allclose(a, arm_linearisation(list(ARM.values()))[0], rtol=0, atol=0)
    differenced, _ = numpy_arm(linearisation=1e-6).linearise()
    assert np.abs(differenced - a).max() < 1e-6

    def wrong(th):
        a, b = arm_linearisation(th)
        a[2, 2] *= 1.1  # no static friction slope
        return a, b

    with pytest.raises(ValueError, match=r"linearisation: A\[3, 3\] \(1-based\) = .* but the central difference"):
        numpy_arm(linearisation=wrong)
    with pytest.raises(ValueError, match=r"linearisation's B has shape \(2, 4\), expected \(4, 2\)"):
        numpy_arm(linearisation=lambda th: (arm_linearisation(th)[0], np.zeros((2, 4))))
    with pytest.raises(ValueError, match="central-difference step must be > 0"):
        numpy_arm(linearisation=-1e-5)


def test_a_numpy_arm_with_its_regressor_identifies_as_manipulator2():
    """pp-robust (identification, held learning, the guard) with a true arm whose p1 is 15 %
    larger: the numpy arm with SPEC §11's regressor and the library's kind agree to 1e-9."""
    heavy = {**ARM, "p1": 1.15 * ARM["p1"]}
    bounds = {"p1": (1e-2 * ARM["p1"], None), "p2": (1e-2 * ARM["p2"], None), "p3": (1e-2 * ARM["p3"], None)}
    bounds.update({k: (0.0, None) for k in ("fd1", "fd2", "fs1", "fs2")})

    def arm(params):
        return prescribed.Plant(
            fg=arm_fg, n=4, m=2, parameters=params, regressor=arm_regressor, linearisation=arm_linearisation,
            bounds=bounds,
        )

    sets = {"run.horizon": 3.0}
    ours = prescribed.simulate(arm(heavy), "pp-robust", model=arm(ARM), set=sets)
    built = prescribed.simulate(
        prescribed.Plant.builtin("manipulator2", **heavy), "pp-robust",
        model=prescribed.Plant.builtin("manipulator2", **ARM), set=sets,
    )
    assert ours.status == built.status
    assert largest_difference(ours, built) < 1e-9
    a, b = ours.metrics["identification"], built.metrics["identification"]
    assert a["names"] == b["names"] == list(ARM)
    assert np.allclose(a["theta_final"], b["theta_final"], rtol=1e-9, atol=0)
