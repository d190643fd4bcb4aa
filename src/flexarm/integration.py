"""The contract of the "integrate" stage that both integrators share.

Two integrators run a model: "scipy" (:mod:`flexarm.simulate`, a step loop over scipy's solve_ivp
methods) and "compiled" (:mod:`flexarm.compiled_integrator`, a loop in C). This module holds what they
have in common, so that they speak one vocabulary: the methods by name (:data:`METHODS`, scipy's
spelling, case-insensitive, with aliases), one check of the integration options
(:func:`check_options`, which says which option applies to which method), the output sample times
(:func:`output_times`), the checked initial state, one builder of the
:class:`~flexarm.results.SimulationResult` (:func:`result`, from sample rows laid out as the C loop
writes them) and the :class:`SimulationError` of a failed run with its message.

Method names (any case): "RK45" (alias "dopri5"), "DOP853", "Radau", "BDF", "LSODA" and "RK4".

======== ============================================ ======= ========
method   scheme                                        scipy   compiled
======== ============================================ ======= ========
RK45     Dormand–Prince 5(4), 4th-order dense output   yes     yes
DOP853   Dormand–Prince 8(5,3), 7th-order dense output yes     yes
Radau    implicit Runge–Kutta Radau IIA, order 5       yes     no
BDF      implicit backward differentiation, 1 to 5     yes     no
LSODA    Adams / BDF with stiffness detection          yes     no
RK4      classical Runge–Kutta, fixed step ``h``       no      yes
======== ============================================ ======= ========
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import BDF, DOP853, LSODA, RK45, Radau

from .results import SimulationResult

INTEGRATORS = ("scipy", "compiled")
"""The integrators by name: scipy's solve_ivp methods stepped from Python, or the loop in C."""

STEP_CONTROLS = ("pi", "scipy")
"""Step-size controllers of the compiled RK45 and DOP853 (case-insensitive): Gustafsson's PI
controller, or scipy's (solve_ivp's steps)."""

MAX_STEPS = 10_000_000
"""Default limit on the number of steps of one run."""

DEFAULT_RTOL, DEFAULT_ATOL, DEFAULT_OUTPUT_RATE = 1e-8, 1e-10, 200.0
"""Defaults of rtol, atol and output_rate [Hz]."""

_MIN_RTOL = 100 * np.finfo(float).eps
"""Below this rtol the local error cannot be controlled in double precision (scipy's limit)."""


@dataclass(frozen=True)
class Method:
    """An integration method of the registry :data:`METHODS`.

    Attributes
    ----------
    name : str
        The name, in scipy's spelling where scipy has the method.
    aliases : tuple of str
        Other accepted names (every name is case-insensitive).
    scheme : str
        What it is, for messages and documentation.
    scipy : type or None
        The ``scipy.integrate.OdeSolver`` class, None when the scipy integrator lacks it.
    compiled : str or None
        The C constant of the compiled integrator, None when the C loop lacks it.
    implicit : bool
        Whether it uses a Jacobian.
    fixed_step : bool
        Whether it takes steps of a given size ``h`` instead of controlling the error.
    """

    name: str
    aliases: tuple[str, ...]
    scheme: str
    scipy: type | None
    compiled: str | None
    implicit: bool = False
    fixed_step: bool = False

    def runs_in(self, integrator: str) -> bool:
        """Whether `integrator` ("scipy" or "compiled") has this method."""
        return (self.scipy if integrator == "scipy" else self.compiled) is not None

    def label(self) -> str:
        """The name with its aliases, e.g. ``"RK45 (dopri5)"``."""
        return f"{self.name} ({', '.join(self.aliases)})" if self.aliases else self.name


METHODS = {method.name: method for method in (
    Method("RK45", ("dopri5",), "Dormand–Prince 5(4)", RK45, "SIM_DOPRI5"),
    Method("DOP853", (), "Dormand–Prince 8(5,3)", DOP853, "SIM_DOP853"),
    Method("Radau", (), "implicit Runge–Kutta (Radau IIA)", Radau, None, implicit=True),
    Method("BDF", (), "implicit backward differentiation", BDF, None, implicit=True),
    Method("LSODA", (), "Adams/BDF switching on stiffness", LSODA, None, implicit=True),
    Method("RK4", (), "classical Runge–Kutta with the fixed step h", None, "SIM_RK4", fixed_step=True),
)}
"""The integration methods by name (see the module's table)."""

_BY_LOWER_NAME = {name.lower(): method for method in METHODS.values()
                  for name in (method.name, *method.aliases)}

DEFAULT_METHOD = "DOP853"

_ADAPTIVE = "the adaptive methods (every method but RK4)"
_COMPILED_PAIRS = "the compiled integrator's RK45 and DOP853"
_SCOPES = {
    "rtol": (lambda method, integrator: not method.fixed_step, _ADAPTIVE),
    "atol": (lambda method, integrator: not method.fixed_step, _ADAPTIVE),
    "max_step": (lambda method, integrator: not method.fixed_step, _ADAPTIVE + "; RK4's step is h"),
    "min_step": (lambda method, integrator: integrator == "compiled" and not method.fixed_step,
                 _COMPILED_PAIRS),
    "step_control": (lambda method, integrator: integrator == "compiled" and not method.fixed_step,
                     _COMPILED_PAIRS + " (scipy's solvers have their own controller)"),
    "h": (lambda method, integrator: method.fixed_step, "RK4, the compiled fixed-step method"),
    "jacobian": (lambda method, integrator: method.implicit,
                 "the scipy integrator's implicit methods Radau, BDF and LSODA"),
}
"""Each option that only some methods take: (does it apply to (method, integrator), where it applies).
``max_steps``, ``t_eval`` and ``output_rate`` apply everywhere."""


class SimulationError(RuntimeError):
    """An integration that failed; its message names the time and the state.

    Attributes
    ----------
    t : float
        Time of the failure [s].
    state : ndarray, shape (2 ndof,)
        The state ``[x, xd]`` at which it failed.
    partial : SimulationResult
        The result up to the last output sample before the failure.
    """

    def __init__(self, message, t, state, partial):
        super().__init__(message)
        self.t, self.state, self.partial = t, state, partial


@dataclass(frozen=True)
class Options:
    """The checked options of one integration, with the defaults filled in (:func:`check_options`).

    Attributes
    ----------
    integrator : str
    method : Method
    t_final : float
        [s]; the integration runs over [0, t_final].
    times : ndarray, shape (N,)
        The output sample times [s].
    rtol, atol : float, ndarray shape (2 ndof,), or None
        None for RK4.
    max_step : float or None
        [s]; None for RK4.
    min_step : float or None
        [s]; the compiled RK45 and DOP853 only.
    max_steps : int
    h : float or None
        RK4's step [s].
    step_control : str or None
        The compiled RK45 and DOP853 only.
    jacobian : callable or None
    """

    integrator: str
    method: Method
    t_final: float
    times: np.ndarray
    rtol: float | np.ndarray | None
    atol: float | np.ndarray | None
    max_step: float | None
    min_step: float | None
    max_steps: int
    h: float | None
    step_control: str | None
    jacobian: object = None


def method_named(name, integrator="scipy"):
    """The :class:`Method` called `name` (any case, or an alias) that `integrator` has.

    Raises
    ------
    ValueError
        Naming the valid methods of `integrator` when it has no method of that name.
    """
    choices = ", ".join(m.label() for m in METHODS.values() if m.runs_in(integrator))
    method = _BY_LOWER_NAME.get(name.lower()) if isinstance(name, str) else None
    if method is None:
        raise ValueError(f"method {name!r} is unknown; the {integrator} integrator has {choices} "
                         f"(any case)")
    if not method.runs_in(integrator):
        kind = "implicit" if method.implicit else f"the compiled {method.scheme}"
        other = "scipy" if integrator == "compiled" else "compiled"
        raise ValueError(f"method {name!r} is {kind} and not available in the {integrator} integrator; "
                         f"choose one of {choices}, or integrator={other!r}")
    return method


def check_options(integrator, n_state, t_final, *, method=None, t_eval=None, output_rate=None,
                  rtol=None, atol=None, max_step=None, min_step=None, max_steps=None, h=None,
                  step_control=None, jacobian=None):
    """Check the options of an integration for `integrator`; raise naming the first bad one.

    None means "not given": the method's default. An option given to a method it does not apply to is
    an error (see the parameters of :func:`flexarm.simulate`, which documents each).

    Parameters
    ----------
    integrator : {"scipy", "compiled"}
    n_state : int
        2 ndof, the length of the state (for per-component tolerances).

    Returns
    -------
    Options
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be 'scipy' or 'compiled', got {integrator!r}")
    method = method_named(DEFAULT_METHOD if method is None else method, integrator)
    t_final = real(t_final, "t_final", "a positive finite number", "s", lambda v: 0 < v < np.inf)
    given = {"rtol": rtol, "atol": atol, "max_step": max_step, "min_step": min_step,
             "step_control": step_control, "h": h, "jacobian": jacobian}
    for name, value in given.items():
        applies, where = _SCOPES[name]
        if value is not None and not applies(method, integrator):
            raise ValueError(f"{name} does not apply to {method.name} in the {integrator} integrator: "
                             f"it is an option of {where}")
    if method.fixed_step and h is None:
        raise ValueError("h, the fixed step [s], is required by method RK4")
    adaptive = not method.fixed_step
    pair = adaptive and integrator == "compiled"
    rtol, atol = _tolerances(rtol, atol, n_state) if adaptive else (None, None)
    min_step = real(0.0 if min_step is None else min_step, "min_step", "a finite number >= 0", "s",
                    lambda v: 0 <= v < np.inf) if pair else None
    if adaptive:
        max_step = real(np.inf if max_step is None else max_step, "max_step",
                        f"a number > min_step = {min_step or 0.0!r} (inf for no limit)", "s",
                        lambda v: v > (min_step or 0.0))
    return Options(
        integrator, method, t_final, _sample_times(t_final, t_eval, output_rate), rtol, atol, max_step,
        min_step, positive_integer(MAX_STEPS if max_steps is None else max_steps, "max_steps"),
        None if h is None else real(h, "h", "a positive finite step", "s", lambda v: 0 < v < np.inf),
        _step_control(step_control) if pair else None, _jacobian(jacobian))


def output_times(t_final, output_rate):
    """The output sample times: ``k / output_rate`` up to `t_final`, and `t_final` itself last.

    A grid time within 1e-9 samples of `t_final` is taken as `t_final`, so that rounding neither
    drops the last grid sample nor adds a sample a hair away from it.

    Returns
    -------
    ndarray, shape (N,) [s]
    """
    count = int(np.floor(t_final * output_rate + 1e-9)) + 1
    times = np.arange(count) / output_rate
    if count > 1 and t_final * output_rate - (count - 1) < 1e-9:
        times[-1] = t_final
        return times
    return np.append(times, t_final)


def initial_state(model, x0, xd0):
    """``[x0, xd0]`` as one checked state, ndarray shape (2 ndof,); rest by default."""
    parts = []
    for name, value in (("x0", x0), ("xd0", xd0)):
        value = np.zeros(model.ndof) if value is None else real_array(value, name, "numbers")
        if value.shape != (model.ndof,):
            raise ValueError(f"{name} has shape {value.shape}; expected ({model.ndof},), one value "
                             f"per coordinate {tuple(model.coordinates)}")
        if not np.isfinite(value).all():
            raise ValueError(f"{name} must be finite, got {value}")
        parts.append(value)
    return np.concatenate(parts)


def sample_width(model):
    """The number of columns of a sample row: x, xd, tau, the last tip (3), T and V."""
    return 2 * model.ndof + model.n_links + 5


def joint_torque_limits(model):
    """Each joint's torque limit ``taumax{i}`` in the model's parameters [N m], inf for a joint
    without one (and for every joint of a model without runtime parameters, such as a stand-in of the
    compiled-model API): ndarray shape (n_links,)."""
    names = tuple(getattr(model, "parameter_names", ()))
    limited = [f"taumax{i}" in names for i in range(1, model.n_links + 1)]
    values = model.parameters if any(limited) else None
    return np.array([values[names.index(f"taumax{i + 1}")] if has else np.inf
                     for i, has in enumerate(limited)])


def result(model, t, rows, stats=None, prescribed_joints=()):
    """The SimulationResult of sample times `t` (N,) and rows (N, :func:`sample_width`), with the
    1-based `prescribed_joints` whose tau columns are the torques their prescribed motion needs.

    A row holds x [ndof], xd [ndof], tau [n_links], the base-frame tip of the last link [3], the
    kinetic and the potential energy: the layout the C loop writes (``SAMPLE_WIDTH``), and the one
    the scipy integrator fills from the model's functions.
    """
    n, links = model.ndof, model.n_links
    tau_end = 2 * n + links
    return SimulationResult(t, rows[:, :n], rows[:, n:2 * n], rows[:, 2 * n:tau_end],
                            rows[:, tau_end:tau_end + 3], rows[:, tau_end + 3], rows[:, tau_end + 4],
                            model.coordinates, model.coordinate_links, model.coordinate_families, stats,
                            tuple(prescribed_joints))


def simulation_error(model, t, y, reason, partial, run=None):
    """The SimulationError of a run that failed at time `t` and state `y` for `reason`.

    The message names the time, the reason, the state once (every component of a short state; the
    non-finite and the largest components of a long one, all of which the error's ``state`` holds)
    and what the partial result keeps; `run` (the index in a batch) prefixes it.
    """
    y = np.array(y, dtype=float)
    count = len(partial.t)
    kept = f"{count} samples up to t = {partial.t[-1]:.6g} s" if count else "empty"
    message = (f"simulation failed at t = {float(t)!r} s: {reason}; {_state_text(model, y)} "
               f"(partial result: {kept})")
    return SimulationError(message if run is None else f"run {run} of the batch: {message}", float(t), y,
                           partial)


_SHORT_STATE = 16
"""A state of at most this many components is printed whole."""


def _state_text(model, y):
    """The state for a message: ``q1 = 0.1, ..., q1_dot = ...``, or a digest of a long one."""
    names = list(model.coordinates) + [f"{c}_dot" for c in model.coordinates]
    if len(y) <= _SHORT_STATE:
        return "state: " + ", ".join(f"{c} = {v:.6g}" for c, v in zip(names, y))
    bad = [k for k in range(len(y)) if not np.isfinite(y[k])]
    finite = np.where(np.isfinite(y), np.abs(y), -1.0)
    largest = [k for k in np.argsort(-finite, kind="stable")[:4] if finite[k] > 0]
    parts = ([f"non-finite {', '.join(f'{names[k]} = {y[k]}' for k in bad[:6])}"
              + (f" and {len(bad) - 6} more" if len(bad) > 6 else "")] if bad else [])
    parts += [f"largest {', '.join(f'{names[k]} = {y[k]:.6g}' for k in largest)}"] if largest else []
    return f"state ({len(y)} values, all in SimulationError.state): " + ("; ".join(parts) or "all zero")


# ---- checks of single values -----------------------------------------------------------------------

def describe(value):
    """`value` for a message: its repr (shortened) and its type, e.g. ``'1' (a str)``."""
    text = " ".join(repr(value).split())
    text = text if len(text) <= 60 else text[:57] + "..."
    kind = type(value).__name__
    if isinstance(value, (list, tuple, np.ndarray)):
        try:
            items = np.asarray(value, dtype=object).ravel()
        except ValueError:          # ragged
            items = value
        names = sorted({type(item).__name__ for item in items})
        kind += f" of {', '.join(names)}" if names else ""
    article = "an" if kind[0].lower() in "aeiou" else "a"
    return f"{text} ({article} {kind})"


def is_real(value):
    """Whether `value` is one real number (int or float, numpy's included; not a bool or a str)."""
    return np.ndim(value) == 0 and np.asarray(value).dtype.kind in "iuf"


def real(value, name, requirement, unit, ok):
    """`value` as a float when it is a real number satisfying ``ok(value)``; else an error
    ``"<name> must be <requirement> [<unit>], got <value> (a <type>)"`` (TypeError for a value that is
    not a number, ValueError for one that fails `ok`)."""
    if not is_real(value) or not ok(float(value)):
        unit = f" [{unit}]" if unit else ""
        error = ValueError if is_real(value) else TypeError
        raise error(f"{name} must be {requirement}{unit}, got {describe(value)}")
    return float(value)


def real_array(value, name, requirement):
    """`value` as a float ndarray when all of it is real numbers; else TypeError naming its type."""
    try:
        array = np.asarray(value)
    except ValueError:              # ragged
        array = np.asarray(None)
    if array.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be {requirement}, got {describe(value)}")
    return array.astype(float)


def positive_integer(value, name):
    """`value` as an int >= 1, else an error naming `name`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be a positive integer, got {describe(value)}")
    if value < 1:
        raise ValueError(f"{name} must be a positive integer, got {describe(value)}")
    return int(value)


# ---- checks of the options ------------------------------------------------------------------------

def _tolerances(rtol, atol, n_state):
    """rtol and atol, checked: each a float or an ndarray of shape (n_state,)."""
    checked = []
    for name, value, default, requirement, ok in (
            ("rtol", rtol, DEFAULT_RTOL, f">= 100 eps = {_MIN_RTOL:.3g} and finite",
             lambda a: np.all(a >= _MIN_RTOL) and np.isfinite(a).all()),
            ("atol", atol, DEFAULT_ATOL, ">= 0 and finite", lambda a: np.all(a >= 0) and np.isfinite(a).all())):
        value = default if value is None else value
        what = f"a number or an array of {n_state} numbers, each {requirement}"
        array = real_array(value, name, what)
        if array.shape not in ((), (n_state,)) or not ok(array):
            raise ValueError(f"{name} must be {what}, got {describe(value)}")
        checked.append(float(array) if array.ndim == 0 else array)
    return checked


def check_increasing(times, name):
    """Raise ValueError naming the first pair of `times` (called `name`, e.g. ``"torque table: times"``)
    that does not increase: the one check of every time array the integrators take."""
    if np.any(np.diff(times) <= 0.0):
        k = int(np.argmax(np.diff(times) <= 0.0))
        label = name.split(": ")[-1]
        raise ValueError(f"{name} must be strictly increasing; {label}[{k + 1}] = {float(times[k + 1])!r} "
                         f"follows {label}[{k}] = {float(times[k])!r}")


def _sample_times(t_final, t_eval, output_rate):
    """The output times: `t_eval` checked, or the grid of `output_rate` ending at `t_final`."""
    if t_eval is None:
        rate = DEFAULT_OUTPUT_RATE if output_rate is None else output_rate
        rate = real(rate, "output_rate", "a positive finite number", "Hz", lambda v: 0 < v < np.inf)
        return output_times(t_final, rate)
    if output_rate is not None:
        raise ValueError("give output_rate (samples on a grid) or t_eval (the sample times), not both")
    times = real_array(t_eval, "t_eval", "an array of sample times [s]")
    if times.ndim != 1 or times.size == 0 or not np.isfinite(times).all():
        raise ValueError(f"t_eval must be a non-empty 1-D array of finite times [s], got "
                         f"{describe(t_eval)}")
    check_increasing(times, "t_eval")
    if times[0] < 0 or times[-1] > t_final:
        raise ValueError(f"t_eval must lie within [0, t_final = {t_final!r}] s, got times from "
                         f"{float(times[0])!r} to {float(times[-1])!r} s")
    return times


def _step_control(step_control):
    """The step-size controller's name (lower case), default "pi"."""
    name = "pi" if step_control is None else step_control
    if not isinstance(name, str) or name.lower() not in STEP_CONTROLS:
        raise ValueError(f"step_control must be one of {STEP_CONTROLS} (any case), got "
                         f"{describe(step_control)}")
    return name.lower()


def _jacobian(jacobian):
    """The user's Jacobian, checked to be callable."""
    if jacobian is not None and not callable(jacobian):
        raise TypeError(f"jacobian must be a callable (t, y) -> (2 ndof, 2 ndof), got {describe(jacobian)}")
    return jacobian
