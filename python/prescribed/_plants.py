"""Plants for :func:`prescribed.simulate`: your own control-affine plant from numpy callables
(:class:`Plant`), a linear one (:class:`LinearPlant`), or a plant kind built into the library
by name (:meth:`Plant.builtin`: ``pendulum``, ``planar_arm``, ``attitude``, ``manipulator2``,
``linear``; SPEC §16)."""

from __future__ import annotations

import copy as _copy
import math as _math
import operator as _operator
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple, Union

import numpy as _np

from . import _native

#: The plant kinds built into the library (``[plant] kind = …`` of a scenario file).
BUILTIN_KINDS = ("manipulator2", "linear", "pendulum", "planar_arm", "attitude")

#: The library's central-difference step for the linearisation at the origin
#: (``control::initial::LINEARISE_STEP``).
_LINEARISE_STEP = 1e-5


def _test_states(n: int) -> List[_np.ndarray]:
    """Two states of moderate size, every entry non-zero and distinct, where a regressor is
    checked (deterministic)."""
    k = _np.arange(1, n + 1)
    return [0.3 * _np.sin(1.7 * k + 0.4), 0.5 * _np.cos(2.3 * k + 1.1)]


def _size(name: str, value: Any) -> int:
    if isinstance(value, bool) or not hasattr(type(value), "__index__"):
        raise TypeError(f"{name} must be a whole number >= 1, not {type(value).__name__} ({value!r})")
    i = _operator.index(value)
    if i < 1:
        raise ValueError(f"{name} must be >= 1, got {i}")
    return i


def _real(name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise TypeError(f"{name} must be a real number, not bool")
    try:
        v = float(value)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name} must be a real number, not {type(value).__name__} ({value!r})") from e
    if not _math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def _plain(value: Any) -> Any:
    """numpy values as Python's (what the native table reader takes)."""
    if isinstance(value, _np.ndarray):
        return value.tolist()
    if isinstance(value, _np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _set_dotted(table: Dict[str, Any], name: str, value: float) -> None:
    """Sets ``name`` (``"mass"``, ``"A.2.1"``, ``"links.2.mass"``; indices 1-based) in a
    nested table of dicts and lists."""
    parts = name.split(".")
    node: Any = table
    for k, part in enumerate(parts):
        last = k == len(parts) - 1
        if isinstance(node, list):
            i = int(part) - 1
            if last:
                node[i] = value
            else:
                node = node[i]
        else:
            if last:
                node[part] = value
            else:
                node = node[part]


class Plant:
    """A control-affine plant ``ẋ = f(x) + g(x) u`` with ``n`` states and ``m`` inputs, for
    :func:`prescribed.simulate`.

    Your own plant, from numpy callables::

        def f(x, theta):                       # (n,) -> (n,)
            mass, length, damping, g = theta
            J = mass * length**2
            return np.array([x[1], -(damping * x[1] + mass * g * length * np.sin(x[0])) / J])

        def g(x, theta):                       # (n,) -> (n, m)
            mass, length = theta[0], theta[1]
            return np.array([[0.0], [1.0 / (mass * length**2)]])

        plant = prescribed.Plant(f, g, n=2, m=1,
                                 parameters={"mass": 1.0, "length": 1.0, "damping": 0.1, "g": 9.81})

    or one callable returning both (half the calls): ``Plant(fg=lambda x, theta: (f, g), n=2,
    m=1, parameters=…)``. A plant kind of the library by name, its parameters as the scenario
    file names them: ``Plant.builtin("pendulum", mass=1.0, length=1.0, damping=0.1, g=9.81)``;
    a linear plant: :class:`LinearPlant`.

    Args:
        f: the drift, ``f(x, theta)`` (``f(x)`` without ``parameters``) returning ``n`` values.
        g: the input matrix, ``g(x, theta)`` returning an ``n × m`` array (a vector of ``n``
            for ``m = 1``).
        n: the number of states. m: the number of inputs. The sizes the library is built for:
            (1, 1), (2, 1), (3, 1), (4, 1), (4, 2), (6, 3), (8, 4).
        parameters: the plant's parameters by name (an ordered dict of numbers), handed to
            the callables as ``theta``, a read-only float64 array in this order.
        fg: instead of ``f`` and ``g``: ``fg(x, theta) -> (f, g)``.
        regressor: for online identification (a scenario's ``[identification]``):
            ``regressor(x) -> (Y_a, Y_b)``, two ``m × K`` arrays (``K`` = the number of
            ``parameters``; a vector of ``K`` for ``m = 1``) such that the plant is linear in
            its parameters ``θ`` as the library's kinds are (SPEC §11, ``dynamics::
            LinearInParameters``)::

                u = d/dt [Y_a(x) θ] + Y_b(x) θ      whenever  ẋ = f(x, θ) + g(x, θ) u

            (``Y_a θ`` is the generalised momentum ``M(q) q̇``, ``Y_b θ = C q̇ − Ṁ q̇ +``
            friction ``+`` gravity; no acceleration is needed). The identified model is
            ``f``, ``g`` at the estimate ``θ̂``, so ``parameters`` must be the regression
            parameters (the pendulum's are ``m l², b, m g l``, not ``m, l, b, g``). Checked
            here at two states: the shapes, and the identity itself (``∂(Y_a θ)/∂x · g = I``
            and ``∂(Y_a θ)/∂x · f + Y_b θ = 0`` to 1e-6, ``∂/∂x`` by central differences).
        bounds: with ``regressor``, the box the estimate ``θ̂`` is kept in (the estimator's
            physical set): ``{"inertia": (1e-3, None), "damping": (0.0, None)}``, ``None``
            for no bound on that side; parameters not named are unbounded. Each must hold the
            parameter's value. A non-finite estimate is replaced by the parameter's value.
        linearisation: how the plant is linearised at the origin (for the LQR start and the
            basis pre-flight): ``None`` (central differences of ``f + g u`` with step 1e-5,
            the library's default), a positive number (that step), or a callable
            ``linearisation(theta) -> (A, B)`` (``linearisation()`` without ``parameters``)
            returning ``A = ∂(f + g u)/∂x`` (``n × n``) and ``B = g(0)`` (``n × m``) at
            ``x = 0, u = 0``: your analytic Jacobians. A callable is checked here against the
            central difference (to 1e-6 relative), so a wrong entry is reported at once.

    ``x`` is a fresh float64 array of ``n`` entries on every call. The callables run with the
    GIL on the run's thread; results are cached per state, so a step calls them about four
    times (the RK4 stages), not once per use. The first call, at ``x = 0``, is made here, so a
    wrong shape or a non-finite value is reported now, naming the callable and the entry; in a
    run they stop it with that report (an exception raised by a callable propagates as
    itself, with a note naming the state and time).

    Attributes:
        n, m: the sizes. kind: ``"python"`` for callables, else the built-in kind's name.
    """

    __slots__ = (
        "n",
        "m",
        "kind",
        "_f",
        "_g",
        "_names",
        "_values",
        "_table",
        "_regressor",
        "_lower",
        "_upper",
        "_linearisation",
        "_step",
    )

    def __init__(
        self,
        f: Optional[Callable[..., Any]] = None,
        g: Optional[Callable[..., Any]] = None,
        n: Optional[int] = None,
        m: Optional[int] = None,
        parameters: Optional[Mapping[str, float]] = None,
        *,
        fg: Optional[Callable[..., Any]] = None,
        regressor: Optional[Callable[..., Any]] = None,
        bounds: Optional[Mapping[str, Tuple[Optional[float], Optional[float]]]] = None,
        linearisation: Optional[Union[float, Callable[..., Any]]] = None,
    ):
        if n is None or m is None:
            raise TypeError("Plant needs n (states) and m (inputs): Plant(f, g, n=2, m=1)")
        self.n = _size("n", n)
        self.m = _size("m", m)
        if fg is not None:
            if f is not None or g is not None:
                raise TypeError("Plant: give either f and g, or fg (which returns both), not both")
            if not callable(fg):
                raise TypeError(f"fg must be callable, not {type(fg).__name__}")
            self._f, self._g = fg, None
        else:
            for name, c in (("f", f), ("g", g)):
                if c is None:
                    raise TypeError(f"Plant needs {name} (or fg=, returning (f, g))")
                if not callable(c):
                    raise TypeError(f"{name} must be callable, not {type(c).__name__}")
            self._f, self._g = f, g
        if parameters is not None and not isinstance(parameters, Mapping):
            raise TypeError(
                f"parameters must be a dict of names to numbers, not {type(parameters).__name__}"
            )
        params = dict(parameters or {})
        for k in params:
            if not isinstance(k, str) or not k:
                raise TypeError(f"parameters: every name must be a non-empty string, got {k!r}")
        self._names: List[str] = list(params)
        self._values: List[float] = [_real(f"parameters[{k!r}]", v) for k, v in params.items()]
        self._table: Optional[Dict[str, Any]] = None
        self.kind = "python"
        if regressor is not None and not callable(regressor):
            raise TypeError(f"regressor must be callable, not {type(regressor).__name__}")
        self._regressor = regressor
        self._lower, self._upper = self._read_bounds(bounds)
        self._linearisation, self._step = None, _LINEARISE_STEP
        if callable(linearisation):
            self._linearisation = linearisation
        elif linearisation is not None:
            self._step = _real("linearisation (a central-difference step)", linearisation)
            if self._step <= 0.0:
                raise ValueError(f"linearisation: a central-difference step must be > 0, got {self._step}")
        self._check()

    # -- construction of the other forms --------------------------------------------------

    @classmethod
    def _of_table(cls, table: Dict[str, Any]) -> "Plant":
        kind, n, m, names, values = _native.plant_info(table)
        p = cls.__new__(cls)
        p.n, p.m, p.kind = n, m, kind
        p._f = p._g = None
        p._names, p._values = list(names), [float(v) for v in values]
        p._table = table
        p._regressor = p._linearisation = None
        p._lower = p._upper = None
        p._step = _LINEARISE_STEP
        return p

    @classmethod
    def builtin(cls, kind: str, **parameters: Any) -> "Plant":
        """A plant kind of the library by name, with the keys of its ``[plant]`` table
        (docs/SCENARIOS.md, SPEC §16):

        - ``pendulum``: ``mass``, ``length``, ``damping``, ``g``;
        - ``planar_arm``: ``g``, ``links=[{"length", "mass", "com", "inertia", "viscous",
          "coulomb"}, …]`` (1 to 4 links);
        - ``attitude``: ``inertia=[Jx, Jy, Jz]`` (and the kind's optional keys);
        - ``manipulator2``: the paper's arm, ``p1 p2 p3 fd1 fd2 fs1 fs2``;
        - ``linear``: ``A``, ``B`` (see :class:`LinearPlant`).

        Checked at once (:class:`prescribed.ScenarioError` naming the key). Runs the library's
        own code for the plant, so it is what a scenario file with this ``[plant]`` runs.
        """
        if not isinstance(kind, str):
            raise TypeError(f"kind must be a string, not {type(kind).__name__}")
        return cls._of_table({"kind": kind, **_plain(parameters)})

    # -- parameters -------------------------------------------------------------------------

    @property
    def parameters(self) -> Dict[str, float]:
        """The parameters by name (a built-in kind's as its scenario files and Monte Carlo
        name them: ``mass``, ``A.2.1``, ``links.2.mass``)."""
        return dict(zip(self._names, self._values))

    def with_parameters(self, values: Optional[Mapping[str, float]] = None, /, **kw: float) -> "Plant":
        """The same plant with these parameters changed (``with_parameters(mass=1.2)``, or a
        dict for dotted names: ``with_parameters({"A.2.1": -3.0})``); this one is unchanged.
        An unknown name raises ``KeyError`` listing the plant's names."""
        changes = {**(values or {}), **kw}
        unknown = [k for k in changes if k not in self._names]
        if unknown:
            raise KeyError(
                f"{unknown[0]!r} is not a parameter of this {self.kind} plant; its parameters: "
                + ", ".join(self._names)
            )
        if self._table is not None:
            table = _copy.deepcopy(self._table)
            for k, v in changes.items():
                _set_dotted(table, k, _real(k, v))
            return Plant._of_table(table)
        new = _copy.copy(self)
        new._values = [
            _real(f"parameters[{k!r}]", changes[k]) if k in changes else v
            for k, v in zip(self._names, self._values)
        ]
        new._check()
        return new

    def __copy__(self) -> "Plant":
        new = Plant.__new__(Plant)
        for s in Plant.__slots__:
            setattr(new, s, getattr(self, s))
        return new

    # -- evaluation -------------------------------------------------------------------------

    def _theta(self) -> Optional[_np.ndarray]:
        if not self._names:
            return None
        theta = _np.array(self._values, dtype=_np.float64)
        theta.flags.writeable = False
        return theta

    def _read_bounds(self, bounds: Any) -> Tuple[Optional[List[float]], Optional[List[float]]]:
        """``bounds`` as lower and upper lists (one per parameter), checked by name."""
        if bounds is None:
            return None, None
        if self._regressor is None:
            raise TypeError("bounds= is the box of the identified estimate: it needs regressor=")
        if not isinstance(bounds, Mapping):
            raise TypeError(
                f"bounds must be a dict of parameter names to (lower, upper), not {type(bounds).__name__}"
            )
        lower = [-_math.inf] * len(self._names)
        upper = [_math.inf] * len(self._names)
        for name, pair in bounds.items():
            if name not in self._names:
                raise KeyError(
                    f"bounds: {name!r} is not a parameter; the parameters: " + ", ".join(self._names)
                )
            if not (isinstance(pair, (tuple, list)) and len(pair) == 2):
                raise TypeError(f"bounds[{name!r}] must be a pair (lower, upper), got {pair!r}")
            i = self._names.index(name)
            lo, hi = pair
            if lo is not None:
                lower[i] = _real(f"bounds[{name!r}][0]", lo)
            if hi is not None:
                upper[i] = _real(f"bounds[{name!r}][1]", hi)
        self._check_bounds(lower, upper)
        return lower, upper

    def _check_bounds(self, lower: List[float], upper: List[float]) -> None:
        for name, lo, hi, v in zip(self._names, lower, upper, self._values):
            if not lo <= v <= hi:
                raise ValueError(f"bounds[{name!r}] = ({lo}, {hi}) must hold the parameter's value {v}")

    def _check(self) -> None:
        """The checks of a plant of callables: the callables at ``x = 0`` (the shapes and
        values of a run's first call), the bounds, the regressor's identity and the given
        linearisation."""
        f, g = self.evaluate(_np.zeros(self.n))
        del f, g
        if self._lower is not None:
            self._check_bounds(self._lower, self._upper)
        if self._regressor is not None:
            self._check_regressor()
        if self._linearisation is not None:
            self._check_linearisation()

    def regressor_at(self, x: Any) -> Tuple[_np.ndarray, _np.ndarray]:
        """``(Y_a(x), Y_b(x))`` as the identifier sees them (float64, ``m × K`` each).

        Raises:
            ValueError: no regressor, a wrong shape or a non-finite entry, naming the entry.
        """
        if self._regressor is None:
            raise ValueError("regressor_at: this plant has no regressor (Plant(..., regressor=...))")
        x = _np.array(x, dtype=_np.float64)
        if x.shape != (self.n,):
            raise ValueError(f"x must have shape ({self.n},), got {x.shape}")
        both = self._regressor(x.copy())
        if not (isinstance(both, tuple) and len(both) == 2):
            raise ValueError(f"regressor(x) must return a pair (Y_a, Y_b), got {type(both).__name__}")
        k = len(self._names)
        out = []
        for name, v in zip(("regressor's Y_a", "regressor's Y_b"), both):
            try:
                a = _np.asarray(v, dtype=_np.float64)
            except (TypeError, ValueError) as e:
                raise ValueError(f"{name} returned {type(v).__name__}, not an array of numbers: {e}") from e
            if self.m == 1 and a.shape == (k,):
                a = a.reshape(1, k)
            if a.shape != (self.m, k):
                raise ValueError(
                    f"{name} returned an array of shape {a.shape}, expected {(self.m, k)} "
                    f"(m = {self.m} inputs × {k} parameters) at x = {x.tolist()}"
                )
            bad = _np.argwhere(~_np.isfinite(a))
            if bad.size:
                i, j = (int(v) for v in bad[0])
                raise ValueError(
                    f"{name} returned {a[i, j]} at entry ({i + 1}, {j + 1}) (input u{i + 1}, "
                    f"parameter {self._names[j]!r}) for x = {x.tolist()}"
                )
            out.append(a)
        return out[0], out[1]

    def _check_regressor(self) -> None:
        """The shapes, the compiled parameter count, and the identity
        ``u = d/dt [Y_a(x) θ] + Y_b(x) θ`` at two states."""
        k = len(self._names)
        if k == 0:
            raise ValueError(
                "regressor=: the plant needs its parameters θ (parameters={...}): the regressor "
                "has one column per parameter and the identified model is f, g at the estimate"
            )
        counts = list(_native.identifiable_counts(self.n, self.m))
        if k not in counts:
            raise ValueError(
                f"regressor=: online identification of a plant of {self.n} states and {self.m} "
                f"input(s) with {k} parameters is not compiled in this build (at this size it "
                f"identifies {' or '.join(map(str, counts)) or 'none'} parameters; another count "
                "needs one entry in experiment::plant::spec, built_plant!)"
            )
        theta = _np.array(self._values, dtype=_np.float64)
        eye = _np.eye(self.m)
        for x in _test_states(self.n):
            f, g = self.evaluate(x)
            _, yb = self.regressor_at(x)
            jac = _np.zeros((self.m, self.n))
            for j in range(self.n):
                h = 1e-6 * max(1.0, abs(x[j]))
                xp, xm = x.copy(), x.copy()
                xp[j] += h
                xm[j] -= h
                jac[:, j] = (self.regressor_at(xp)[0] @ theta - self.regressor_at(xm)[0] @ theta) / (2 * h)
            where = f"at x = {_np.round(x, 6).tolist()}"
            momentum = jac @ g
            scale = 1.0 + _np.abs(jac) @ _np.abs(g)
            if _np.any(_np.abs(momentum - eye) > 1e-6 * scale):
                raise ValueError(
                    "regressor: the plant is not u = d/dt[Y_a(x) θ] + Y_b(x) θ "
                    f"{where}: ∂(Y_a θ)/∂x · g(x) = {_np.round(momentum, 9).tolist()} where it "
                    "must be the identity (Y_a(x) θ is the generalised momentum, M(q) q̇ for "
                    "ẋ = [q̇; M⁻¹(τ − …)]: a wrong column of Y_a, or parameters that are not the "
                    "regression parameters)"
                )
            drift = jac @ f + yb @ theta
            scale = 1.0 + _np.abs(jac) @ _np.abs(f) + _np.abs(yb) @ _np.abs(theta)
            if _np.any(_np.abs(drift) > 1e-6 * scale):
                raise ValueError(
                    "regressor: the plant is not u = d/dt[Y_a(x) θ] + Y_b(x) θ "
                    f"{where}: ∂(Y_a θ)/∂x · f(x) + Y_b(x) θ = {_np.round(drift, 9).tolist()} "
                    "where it must be 0 (Y_b(x) θ = C q̇ − Ṁ q̇ + friction + gravity: a wrong "
                    "column of Y_b)"
                )

    def linearise(self) -> Tuple[_np.ndarray, _np.ndarray]:
        """``(A, B)`` at ``x = 0``, ``u = 0`` as the run uses them: the given
        ``linearisation``, or the central difference of ``f + g u`` with the plant's step."""
        if self._table is not None:
            raise TypeError(f"linearise: a built-in {self.kind} plant is linearised by the library")
        if self._linearisation is not None:
            return self._given_linearisation()
        return self._central_difference(self._step)

    def _central_difference(self, h: float) -> Tuple[_np.ndarray, _np.ndarray]:
        """The library's central difference of ``f + g u`` at the origin (``dynamics::linearise``)."""
        zero = _np.zeros(self.n)

        def xdot(x: _np.ndarray, u: _np.ndarray) -> _np.ndarray:
            f, g = self.evaluate(x)
            return f + g @ u

        a = _np.zeros((self.n, self.n))
        for j in range(self.n):
            xp, xm = zero.copy(), zero.copy()
            xp[j] += h
            xm[j] -= h
            a[:, j] = (xdot(xp, _np.zeros(self.m)) - xdot(xm, _np.zeros(self.m))) / (2.0 * h)
        b = _np.zeros((self.n, self.m))
        for j in range(self.m):
            up, um = _np.zeros(self.m), _np.zeros(self.m)
            up[j] += h
            um[j] -= h
            b[:, j] = (xdot(zero, up) - xdot(zero, um)) / (2.0 * h)
        return a, b

    def _given_linearisation(self) -> Tuple[_np.ndarray, _np.ndarray]:
        theta = self._theta()
        sig = "()" if theta is None else "(theta)"
        both = self._linearisation() if theta is None else self._linearisation(theta)
        if not (isinstance(both, tuple) and len(both) == 2):
            raise ValueError(f"linearisation{sig} must return a pair (A, B), got {type(both).__name__}")
        out = []
        for name, v, shape in (("A", both[0], (self.n, self.n)), ("B", both[1], (self.n, self.m))):
            try:
                a = _np.asarray(v, dtype=_np.float64)
            except (TypeError, ValueError) as e:
                raise ValueError(f"linearisation's {name} is {type(v).__name__}, not an array of numbers: {e}") from e
            if name == "B" and self.m == 1 and a.shape == (self.n,):
                a = a.reshape(self.n, 1)
            if a.shape != shape:
                raise ValueError(f"linearisation's {name} has shape {a.shape}, expected {shape}")
            bad = _np.argwhere(~_np.isfinite(a))
            if bad.size:
                i, j = (int(v) + 1 for v in bad[0])
                raise ValueError(f"linearisation's {name}[{i}, {j}] (1-based) is {a[i - 1, j - 1]}: entries must be finite")
            out.append(a)
        return out[0], out[1]

    def _check_linearisation(self) -> None:
        """The given ``(A, B)`` against the central difference of ``f + g u`` (to 1e-6 of the
        entries' scale), the first entry that differs named."""
        given = self._given_linearisation()
        differenced = self._central_difference(_LINEARISE_STEP)
        for name, a, d in zip(("A", "B"), given, differenced):
            scale = 1.0 + _np.abs(d).max(initial=0.0)
            bad = _np.argwhere(_np.abs(a - d) > 1e-6 * scale)
            if bad.size:
                i, j = (int(v) for v in bad[0])
                raise ValueError(
                    f"linearisation: {name}[{i + 1}, {j + 1}] (1-based) = {a[i, j]!r}, but the central "
                    f"difference of f + g u at x = 0, u = 0 gives {d[i, j]!r} ({name} must be "
                    + ("∂(f + g u)/∂x" if name == "A" else "g(0) = ∂(f + g u)/∂u")
                    + " there)"
                )

    def evaluate(self, x: Any) -> Tuple[_np.ndarray, _np.ndarray]:
        """``(f(x), g(x))`` as the run sees them (float64, shapes ``(n,)`` and ``(n, m)``).

        Raises:
            ValueError: a wrong shape or a non-finite entry, naming the callable and entry.
        """
        x = _np.array(x, dtype=_np.float64)
        if x.shape != (self.n,):
            raise ValueError(f"x must have shape ({self.n},), got {x.shape}")
        if self._table is not None:
            raise TypeError(
                f"evaluate: a built-in {self.kind} plant is evaluated by the library in a run, "
                "not from Python"
            )
        theta = self._theta()
        args = (x,) if theta is None else (x, theta)
        sig = "(x)" if theta is None else "(x, theta)"
        if self._g is None:
            both = self._f(*args)
            if not (isinstance(both, tuple) and len(both) == 2):
                raise ValueError(f"fg{sig} must return a pair (f, g), got {type(both).__name__}")
            fv, gv = both
            names = ("fg's f", "fg's g")
        else:
            fv, gv = self._f(*args), self._g(*args)
            names = ("f", "g")
        out = []
        for name, v, shape in ((names[0], fv, (self.n,)), (names[1], gv, (self.n, self.m))):
            try:
                a = _np.asarray(v, dtype=_np.float64)
            except (TypeError, ValueError) as e:
                raise ValueError(f"{name} returned {type(v).__name__}, not an array of numbers: {e}") from e
            if name.endswith("g") and self.m == 1 and a.shape == (self.n,):
                a = a.reshape(self.n, 1)
            if a.shape != shape:
                raise ValueError(
                    f"{name} returned an array of shape {a.shape}, expected {shape} "
                    f"(n = {self.n} states, m = {self.m} inputs) at x = {x.tolist()}"
                )
            bad = _np.argwhere(~_np.isfinite(a))
            if bad.size:
                idx = tuple(int(i) + 1 for i in bad[0])
                raise ValueError(
                    f"{name} returned {a[tuple(bad[0])]} at entry {idx if len(idx) > 1 else idx[0]} "
                    f"(state x{idx[0]}) for x = {x.tolist()}"
                )
            out.append(a)
        return out[0], out[1]

    def _native(self) -> tuple:
        """The form ``_native.simulate`` takes."""
        if self._table is not None:
            return ("kind", self._table)
        options = {
            "theta": list(self._values),
            "names": list(self._names),
            "regressor": self._regressor,
            "lower": self._lower,
            "upper": self._upper,
            "linearisation": self._linearisation,
            "step": self._step,
        }
        return ("callbacks", self._f, self._g, self.n, self.m, options)

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v:g}" for k, v in zip(self._names, self._values))
        params = f", {params}" if params and len(params) < 120 else ""
        return f"Plant({self.kind!r}, n={self.n}, m={self.m}{params})"


class LinearPlant(Plant):
    """``ẋ = A x + B u``: the library's ``linear`` kind (exactly a scenario file's ``[plant]
    kind = "linear"``), parameters ``A.i.j`` and ``B.i.j`` (1-based).

    Args:
        A: n × n. B: n × m (a vector of n for one input). Anything ``numpy.asarray`` takes,
            real and finite.
    """

    __slots__ = ()

    def __init__(self, A: Any, B: Any):
        a = _np.asarray(A, dtype=_np.float64)
        b = _np.asarray(B, dtype=_np.float64)
        if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] == 0:
            raise ValueError(f"A must be a square n × n matrix, got shape {a.shape}")
        if b.ndim == 1:
            b = b.reshape(-1, 1)
        if b.ndim != 2 or b.shape[0] != a.shape[0] or b.shape[1] == 0:
            raise ValueError(f"B must be n × m with n = {a.shape[0]} rows (one per state), got shape {b.shape}")
        for name, mat in (("A", a), ("B", b)):
            bad = _np.argwhere(~_np.isfinite(mat))
            if bad.size:
                i, j = (int(v) + 1 for v in bad[0])
                raise ValueError(f"{name}[{i}, {j}] (1-based) is {mat[tuple(bad[0])]}: entries must be finite")
        p = Plant._of_table({"kind": "linear", "A": a.tolist(), "B": b.tolist()})
        for s in Plant.__slots__:
            setattr(self, s, getattr(p, s))

    @property
    def A(self) -> _np.ndarray:
        """The state matrix."""
        return _np.array(self._table["A"], dtype=_np.float64)

    @property
    def B(self) -> _np.ndarray:
        """The input matrix."""
        return _np.array(self._table["B"], dtype=_np.float64)
