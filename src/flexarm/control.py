"""Joint controllers: torques that depend on the state, one law in Python and in C.

A controller is a :class:`~flexarm.torques.TorqueInput` whose torques depend on the state, so it goes
wherever a torque goes (:func:`flexarm.simulate`, ``simulate_batch``): the scipy integrator calls it
as the Python callable ``tau(t, x, xd)``, and the compiled integrator evaluates the same law in C at
every stage from the same runtime data (``<prefix>controller`` in the model's header), without
Python in the loop and without recompiling when a gain, the reference or a limit changes.

Three kinds:

- :func:`pd`: PD on the joint angles, ``tau = tau_ff + Kp (q_ref - q) + Kd (qd_ref - qd)``, per-joint
  gains, or (``on="motor"``) on the motor angles m of the elastic joints;
- :func:`state_feedback`: ``tau = tau_ff - K ([x, xd] - [x_ref, xd_ref])`` with any gain matrix K,
  e.g. an LQR gain (:func:`lqr_gain`); a PD is the K with Kp and Kd on the joint columns, and both
  run as this one linear law (:class:`LinearController`);
- :func:`c_law`: a user's own law written in C (:class:`UserLaw`), a function
  ``int law(void *user, double t, const double *x, const double *xd, double *tau)`` from a shared
  library, called by the compiled integrator at every stage and by the scipy integrator through
  cffi.

The reference (:class:`Reference`) is joint angles q_ref(t) as piecewise polynomials of degree 5:
:func:`quintic` (rest to rest) and :func:`table_reference` (linear interpolation) build them. The
full-state reference is the **rigid arm along it**: x_ref holds q_ref on the joint rows (and on the
motor rows of elastic joints) and 0 on the modal rows, xd_ref holds qd_ref and 0. For an elastic joint
the feed-forward is the sum of its joint and motor rows: the torque of the rigid joint. The feed-forward ``tau_ff`` is "none", "gravity" (the joint
rows of ``model.inverse_dynamics(x_ref, 0, 0)``: the torques holding the rigid arm at rest at
q_ref against gravity) or "inverse_dynamics" (the joint rows of ``model.inverse_dynamics(x_ref,
xd_ref, xdd_ref)``: the rigid-body inverse dynamics along the reference, that is the flexible model
with its modal coordinates, rates and accelerations held at zero — the torques that move the
undeformed arm of the same masses along q_ref). It is evaluated with the parameters of the model the
controller was made for, so a batch over varied robots keeps the nominal feed-forward. Every law ends
with the saturation ``|tau_j| <= tau_max_j``; a result's torque columns are the applied torques (after
that saturation and the joints' own ``torque_limit``, as the dynamics apply it). The joints'
``torque_limit`` is the one source of truth: ``tau_max`` defaults to it, and a ``tau_max`` above it is
an error (a controller's tau_max may only be stricter, e.g. to leave a margin).
"""
from __future__ import annotations

import re
from bisect import bisect_right
from pathlib import Path

import cffi
import numpy as np
import scipy.linalg

from .integration import check_increasing, describe, real, real_array
from .torques import TorqueEvaluationError, TorqueInput

FEEDFORWARDS = ("none", "gravity", "inverse_dynamics")
"""The feed-forwards of :class:`LinearController` (see the module docstring)."""

PD_ANGLES = ("joint", "motor")
"""What :func:`pd` measures: the joint angles, or the motor angles of the elastic joints."""

COEFFICIENTS = 6
"""Coefficients of each joint's polynomial piece of a :class:`Reference` (degree 5)."""

LAW_SIGNATURE = "int (*)(void *user, double t, const double *x, const double *xd, double *tau)"
"""The C signature of a user's control law (``<prefix>control_law`` in the model's header)."""

_FFI = cffi.FFI()
_FFI.cdef("typedef int (*flexarm_control_law)(void *user, double t, const double *x, const double *xd, "
          "double *tau);")
_C_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


# ---- references -----------------------------------------------------------------------------------

class Reference:
    """Joint-angle reference q_ref(t): one polynomial of degree <= 5 per joint and piece.

    On ``breaks[k] <= t < breaks[k+1]`` (the last piece from ``breaks[-1]`` on) joint j follows
    ``q_ref_j(t) = sum_n coefficients[k, j, n] (t - breaks[k])^n``; ``qd_ref`` and ``qdd_ref`` are its
    derivatives. Both integrators evaluate it by the same Horner scheme; a step of the compiled
    integrator never crosses a break, and the scipy integrator restarts at the breaks where q_ref,
    qd_ref or qdd_ref jumps (:attr:`jumps`).

    Parameters
    ----------
    breaks : array-like, shape (K,)
        Start of each piece [s], finite, strictly increasing, the first <= 0 (the reference is defined
        from t = 0).
    coefficients : array-like, shape (K, n_links, 6)
        Finite; [rad / s^n].
    """

    def __init__(self, breaks, coefficients):
        breaks = real_array(breaks, "reference: breaks", "numbers [s]")
        coefficients = real_array(coefficients, "reference: coefficients", "numbers")
        if breaks.ndim != 1 or breaks.size == 0:
            raise ValueError(f"reference: breaks must have shape (K,) with K >= 1, got {breaks.shape}")
        if coefficients.ndim != 3 or coefficients.shape[0] != breaks.size or \
                coefficients.shape[2] != COEFFICIENTS or coefficients.shape[1] == 0:
            raise ValueError(f"reference: coefficients must have shape (K, n_links, {COEFFICIENTS}) = "
                             f"({breaks.size}, n_links, {COEFFICIENTS}), got {coefficients.shape}")
        if not (np.isfinite(breaks).all() and np.isfinite(coefficients).all()):
            raise ValueError("reference: breaks and coefficients must be finite")
        check_increasing(breaks, "reference: breaks")
        if breaks[0] > 0.0:
            raise ValueError(f"reference: starts at t = {float(breaks[0])!r} s; it must be defined from "
                             f"t = 0 (first break <= 0)")
        self.breaks, self.coefficients = _read_only(breaks), _read_only(coefficients)
        self.n_links = coefficients.shape[1]
        self._breaks = breaks.tolist()
        self._pieces = coefficients.tolist()       # Python floats: the C code's double arithmetic, fast
        self.jumps = tuple(b for k, b in enumerate(self._breaks[1:], start=1) if self._jumps_at(k))

    def _jumps_at(self, k):
        """Whether q_ref, qd_ref or qdd_ref of piece k - 1 at breaks[k] differs from piece k's there
        by more than rounding (1e-10 relative)."""
        left, right = self._evaluate(k - 1, self._breaks[k]), self._evaluate(k, self._breaks[k])
        return any(np.any(np.abs(a - b) > 1e-10 * np.maximum(1.0, np.abs(b))) for a, b in zip(left, right))

    def piece(self, t):
        """The piece of time `t`: the last k with ``breaks[k] <= t`` (right-continuous), 0 before."""
        return max(bisect_right(self._breaks, t) - 1, 0)

    def at(self, t):
        """``(q_ref, qd_ref, qdd_ref)`` at time `t` [s], each ndarray shape (n_links,) [rad, rad/s,
        rad/s^2]."""
        return self._evaluate(self.piece(t), t)

    def _evaluate(self, k, t):
        """``(q_ref, qd_ref, qdd_ref)`` of piece k at t, by the expressions of the C code."""
        s = t - self._breaks[k]
        values = []
        for a0, a1, a2, a3, a4, a5 in self._pieces[k]:
            values.append((a0 + s * (a1 + s * (a2 + s * (a3 + s * (a4 + s * a5)))),
                           a1 + s * (2.0 * a2 + s * (3.0 * a3 + s * (4.0 * a4 + s * 5.0 * a5))),
                           2.0 * a2 + s * (6.0 * a3 + s * (12.0 * a4 + s * 20.0 * a5))))
        return tuple(np.array(column) for column in zip(*values))

    def __repr__(self):
        return f"Reference({len(self._breaks)} pieces from t = {self._breaks[0]!r} s, {self.n_links} joints)"


def quintic(q0, q1, duration, start=0.0):
    """Rest-to-rest quintic moves ``q0 -> q1`` of every joint.

    Joint j holds ``q0[j]`` until ``start``, moves along ``q0 + (q1 - q0) (10 s^3 - 15 s^4 + 6 s^5)``,
    ``s = (t - start) / duration``, with zero velocity and acceleration at both ends, and holds
    ``q1[j]`` from ``start + duration`` on.

    Parameters
    ----------
    q0, q1 : array-like, shape (n_links,)
        Start and end angles [rad].
    duration : float or array-like, shape (n_links,)
        Duration of the move [s], > 0; one for every joint, or each joint's.
    start : float or array-like, shape (n_links,)
        Start time of the move [s], >= 0.

    Returns
    -------
    Reference
        Its breaks are 0 and every joint's start and end.
    """
    q0, q1 = (_joint_values(value, name) for value, name in ((q0, "quintic: q0"), (q1, "quintic: q1")))
    if q0.shape != q1.shape:
        raise ValueError(f"quintic: q0 and q1 must have the same shape (n_links,), got {q0.shape} and "
                         f"{q1.shape}")
    duration = _per_joint(duration, "quintic: duration", q0.size, "a finite number > 0", "s",
                          lambda v: 0 < v < np.inf)
    start = _per_joint(start, "quintic: start", q0.size, "a finite number >= 0", "s",
                       lambda v: 0 <= v < np.inf)
    end = start + duration
    breaks = np.unique(np.concatenate([[0.0], start, end]))
    coefficients = np.zeros((breaks.size, q0.size, COEFFICIENTS))
    scales = duration ** np.arange(COEFFICIENTS)[:, None]          # T^n, shape (6, n_links)
    for k, b in enumerate(breaks):
        moving = (start <= b) & (b < end)
        delta = np.where(moving, q1 - q0, 0.0)
        taylor = _quintic_taylor(np.where(moving, (b - start) / duration, 0.0))   # p^(n)(s) / n!
        coefficients[k] = (taylor / scales).T * delta[:, None]
        coefficients[k, :, 0] = np.where(moving, q0 + delta * taylor[0], np.where(b >= end, q1, q0))
    return Reference(breaks, coefficients)


def _quintic_taylor(s):
    """The Taylor coefficients p^(n)(s) / n!, n = 0..5, of p(s) = 10 s^3 - 15 s^4 + 6 s^5 at s."""
    return np.array([s ** 3 * (10.0 + s * (-15.0 + 6.0 * s)), s ** 2 * (30.0 + s * (-60.0 + 30.0 * s)),
                     s * (30.0 + s * (-90.0 + 60.0 * s)), 10.0 + s * (-60.0 + 60.0 * s), -15.0 + 30.0 * s,
                     np.full_like(s, 6.0)])


def table_reference(times, positions):
    """Joint angles sampled at given times, joined by straight lines, held after the last sample.

    The velocity is each line's slope (it jumps at the samples; the acceleration is zero).

    Parameters
    ----------
    times : array-like, shape (N,)
        Sample times [s], finite, strictly increasing, the first <= 0.
    positions : array-like, shape (N, n_links)
        Joint angles [rad], finite.

    Returns
    -------
    Reference
    """
    times = real_array(times, "table_reference: times", "numbers [s]")
    positions = real_array(positions, "table_reference: positions", "numbers [rad]")
    if times.ndim != 1 or positions.ndim != 2 or positions.shape[0] != times.size or times.size == 0:
        raise ValueError(f"table_reference: times must have shape (N,) and positions (N, n_links), got "
                         f"{times.shape} and {positions.shape}")
    if not (np.isfinite(times).all() and np.isfinite(positions).all()):
        raise ValueError("table_reference: times and positions must be finite")
    check_increasing(times, "table_reference: times")
    coefficients = np.zeros((times.size, positions.shape[1], COEFFICIENTS))
    coefficients[:, :, 0] = positions
    coefficients[:-1, :, 1] = np.diff(positions, axis=0) / np.diff(times)[:, None]
    return Reference(times, coefficients)


# ---- controllers ----------------------------------------------------------------------------------

class Controller(TorqueInput):
    """Base of the controllers: the layout of the model they were made for, the torque limits and the
    times where the law may jump or kink (``breaks``: no step of the compiled integrator crosses one)
    or jumps (``breakpoints``: the scipy integrator restarts there).

    Attributes
    ----------
    coordinates : tuple of str
        The coordinates of the model the controller was made for.
    tau_max : ndarray, shape (n_links,)
        Torque limits [N m], > 0, inf for none; at most the joints' ``torque_limit`` (by default
        equal to it).
    """

    depends_on_state = True

    def __init__(self, model, tau_max, breaks, jumps):
        self.n_links, self.ndof, self.coordinates = model.n_links, model.ndof, tuple(model.coordinates)
        self.tau_max = _torque_limits(tau_max, model.robot.joints)
        self.breaks = _read_only(np.asarray(breaks, dtype=float))
        self.breakpoints = tuple(b for b in jumps if b > 0.0)

    def check_model(self, model):
        """Raise ValueError unless `model` has the coordinates of the model the controller was made
        for (the state it reads)."""
        if tuple(model.coordinates) != self.coordinates:
            raise ValueError(f"controller: made for a model with coordinates {self.coordinates}, not "
                             f"{tuple(model.coordinates)}")

    def saturated(self, tau):
        """`tau` limited to ``|tau_j| <= tau_max_j`` (a NaN stays NaN), ndarray shape (n_links,)."""
        return np.minimum(np.maximum(tau, -self.tau_max), self.tau_max)


class LinearController(Controller):
    """``tau = tau_ff(t) - K ([x, xd] - [x_ref(t), xd_ref(t)])``, saturated (:func:`pd`,
    :func:`state_feedback`).

    Attributes
    ----------
    gain : ndarray, shape (n_links, 2 ndof)
        K, acting on the state error ``[x - x_ref, xd - xd_ref]``.
    reference : Reference
    feedforward : str
        One of :data:`FEEDFORWARDS`.
    feedforward_parameters : ndarray, shape (n_params,) or None
        The parameters the feed-forward is evaluated with: those of the model it was made for.
    """

    def __init__(self, model, gain, reference, feedforward="none", tau_max=None):
        if not isinstance(reference, Reference):
            raise TypeError(f"reference must be a flexarm.control.Reference (quintic, table_reference), "
                            f"got {describe(reference)}")
        if reference.n_links != model.n_links:
            raise ValueError(f"reference gives {reference.n_links} joint angles, the model has "
                             f"{model.n_links} joints")
        if feedforward not in FEEDFORWARDS:
            raise ValueError(f"feedforward must be one of {FEEDFORWARDS}, got {describe(feedforward)}")
        super().__init__(model, tau_max, reference.breaks, reference.jumps)
        self.gain = _read_only(_gain_matrix(gain, model.n_links, model.ndof))
        self.reference, self.feedforward = reference, feedforward
        self.model = model if feedforward != "none" else None
        self.feedforward_parameters = _read_only(model.parameters) if self.model else None
        self.parameter_names = tuple(model.parameter_names) if self.model else None
        self._joints = np.asarray(model.joint_indices)
        self._motors = np.asarray([m for m in model.motor_indices if m >= 0], dtype=int)
        self._elastic = np.asarray([m >= 0 for m in model.motor_indices])

    def check_model(self, model):
        super().check_model(model)
        if self.model is not None and tuple(model.parameter_names) != self.parameter_names:
            raise ValueError("controller: its feed-forward was made for a model with other parameters "
                             "(another structure)")

    def reference_state(self, t):
        """``(y_ref, xdd_ref)`` at time `t`: the rigid arm along the reference (the motor angles of
        elastic joints at their joint angles), ndarrays shape (2 ndof,) and (ndof,)."""
        q, qd, qdd = self.reference.at(t)
        y_ref, xdd_ref = np.zeros(2 * self.ndof), np.zeros(self.ndof)
        y_ref[self._joints], y_ref[self.ndof + self._joints], xdd_ref[self._joints] = q, qd, qdd
        e = self._elastic
        y_ref[self._motors], y_ref[self.ndof + self._motors], xdd_ref[self._motors] = q[e], qd[e], qdd[e]
        return y_ref, xdd_ref

    def into(self, t, x, xd, out):
        y_ref, xdd_ref = self.reference_state(t)
        error = np.concatenate((x, xd))
        error -= y_ref
        tau = self._feedforward(y_ref, xdd_ref)
        tau -= self.gain @ error
        out[...] = self.saturated(tau)

    def _feedforward(self, y_ref, xdd_ref):
        """tau_ff [N m]: the joint rows of the inverse dynamics at the reference (zeros for "none"),
        plus the motor rows of elastic joints (the torque of the rigid joint)."""
        if self.model is None:
            return np.zeros(self.n_links)
        n = self.ndof
        if self.feedforward == "gravity":
            forces = self.model.inverse_dynamics(y_ref[:n], np.zeros(n), np.zeros(n))
        else:
            forces = self.model.inverse_dynamics(y_ref[:n], y_ref[n:], xdd_ref)
        tau = forces[self._joints]
        tau[self._elastic] += forces[self._motors]
        return tau

    def __repr__(self):
        return (f"LinearController({self.n_links} joints, {self.reference!r}, feedforward "
                f"{self.feedforward!r}, tau_max {self.tau_max.tolist()})")


class UserLaw(Controller):
    """A control law written in C (:func:`c_law`), saturated by ``tau_max``.

    Attributes
    ----------
    function : cdata ``int (*)(void *, double, const double *, const double *, double *)``
    user : cdata ``void *``
        The pointer the law gets as its first argument.
    """

    def __init__(self, model, function, user, tau_max, breakpoints, keep):
        breaks = _breakpoints(breakpoints)
        super().__init__(model, tau_max, breaks, breaks.tolist())
        self.function, self.user, self._keep = function, user, keep

    def into(self, t, x, xd, out):
        tau = np.full(self.n_links, np.nan)   # a torque the law leaves unwritten fails the step
        status = self.function(self.user, float(t), _pointer(x), _pointer(xd), _FFI.from_buffer("double[]", tau))
        if status:
            raise TorqueEvaluationError(law_failure(status))
        out[...] = self.saturated(tau)

    def __repr__(self):
        return f"UserLaw({self.function!r}, {self.n_links} joints, tau_max {self.tau_max.tolist()})"


def law_failure(status):
    """The reason a run stops when the user's law returned `status` (non-zero), for messages."""
    return f"the control law returned {status} (non-zero: it failed)"


def pd(model, kp, kd, reference, *, feedforward="none", tau_max=None, on="joint"):
    """PD control of the joint angles: ``tau = tau_ff + Kp (q_ref - q) + Kd (qd_ref - qd)``, saturated;
    with ``on="motor"``, of the motor angles m of the elastic joints (``Kp (q_ref - m) + Kd (qd_ref -
    md)``; a rigid joint's motor angle is its joint angle).

    Parameters
    ----------
    model : Model
        The model it controls (its coordinates; the feed-forward's parameters).
    kp : array-like, shape (n_links,)
        Stiffness of each joint's loop [N m/rad], finite, >= 0.
    kd : array-like, shape (n_links,)
        Damping of each joint's loop [N m s/rad], finite, >= 0.
    reference : Reference
        q_ref(t) (:func:`quintic`, :func:`table_reference`).
    feedforward : {"none", "gravity", "inverse_dynamics"}
        tau_ff (module docstring).
    tau_max : array-like, shape (n_links,), optional
        Torque limits [N m], > 0 (inf: none), at most the joints' torque_limit; by default those.
    on : {"joint", "motor"}
        The angles the loop measures: the joint angles q (link side of an elastic joint's spring), or
        the motor angles (the gear's output, before the spring: what a motor encoder measures).

    Returns
    -------
    LinearController
        With K holding Kp on the angle columns and Kd on the rate columns.
    """
    if on not in PD_ANGLES:
        raise ValueError(f"pd: on must be one of {PD_ANGLES}, got {describe(on)}")
    gain = np.zeros((model.n_links, 2 * model.ndof))
    rows = np.arange(model.n_links)
    joints = np.asarray(model.input_indices if on == "motor" else model.joint_indices)
    gain[rows, joints] = _joint_gains(kp, "kp", model.n_links, "N m/rad")
    gain[rows, model.ndof + joints] = _joint_gains(kd, "kd", model.n_links, "N m s/rad")
    return LinearController(model, gain, reference, feedforward, tau_max)


def state_feedback(model, gain, reference, *, feedforward="none", tau_max=None):
    """Full-state linear feedback ``tau = tau_ff - K ([x, xd] - [x_ref, xd_ref])``, saturated.

    Parameters
    ----------
    model : Model
    gain : array-like, shape (n_links, 2 ndof)
        K, any finite matrix (e.g. :func:`lqr_gain`); columns in the order of ``[x, xd]``.
    reference, feedforward, tau_max
        As in :func:`pd`.

    Returns
    -------
    LinearController
    """
    return LinearController(model, gain, reference, feedforward, tau_max)


def c_law(model, library=None, symbol=None, *, function=None, user_data=None, tau_max=None,
          breakpoints=()):
    """A control law written in C, as a controller of `model`.

    The law is ``int law(void *user, double t, const double *x, const double *xd, double *tau)``:
    it writes the n_links joint torques [N m] at time t and state (x, xd) (ndof values each, in the
    order of ``model.coordinates``) and returns 0, or non-zero to stop the simulation with a
    :class:`~flexarm.SimulationError` naming the value. The compiled integrator calls it at every
    stage and output sample (from several threads at once in a batch), the scipy integrator through
    cffi; ``tau_max`` limits what it writes.

    Parameters
    ----------
    model : Model
    library, symbol : path and str
        A shared library and the name of the law in it (loaded with cffi's ``dlopen``).
    function : cdata, optional
        Instead of `library` and `symbol`: a cffi function pointer of that signature, e.g. a
        ``ffi.callback`` (a Python function; for tests).
    user_data : array-like of numbers, or cdata pointer, optional
        What ``user`` points to: the numbers as a C array of double (a copy), or the pointer itself;
        NULL by default.
    tau_max : array-like, shape (n_links,), optional
        Torque limits [N m], > 0 (inf: none), at most the joints' torque_limit; by default those.
    breakpoints : sequence of float
        Times [s] where the law jumps or kinks; no step crosses one.

    Returns
    -------
    UserLaw
    """
    keep = []
    if function is None:
        function = _library_function(library, symbol, keep)
    elif library is not None or symbol is not None:
        raise ValueError("c_law: give library and symbol, or function, not both")
    else:
        _check_law_type(function)
    return UserLaw(model, function, _user_pointer(user_data, keep), tau_max, breakpoints, keep)


# ---- linearisation and LQR --------------------------------------------------------------------------

def linearization(model, x=None, tau=None):
    """``(A, B)`` of ``d[x, xd]/dt ~ A d[x, xd] + B dtau`` at rest (xd = 0) at `x` under `tau`.

    Analytic (``model.linearize``) when the model was built with ``jacobians=True``, else central
    differences of ``model.accel`` (steps ``eps^(1/3) max(1, |y_j|)``: about 1e-10 relative).

    Parameters
    ----------
    x : array-like, shape (ndof,), optional
        Coordinates; 0 by default.
    tau : array-like, shape (n_links,), optional
        Joint torques [N m]; 0 by default.

    Returns
    -------
    A : ndarray, shape (2 ndof, 2 ndof)
    B : ndarray, shape (2 ndof, n_links)
    """
    n, links = model.ndof, model.n_links
    x = np.zeros(n) if x is None else np.asarray(x, dtype=float)
    tau = np.zeros(links) if tau is None else np.asarray(tau, dtype=float)
    if getattr(model, "has_jacobians", False):
        return model.linearize(x, np.zeros(n), tau)
    point = np.concatenate([x, np.zeros(n), tau])
    steps = np.finfo(float).eps ** (1 / 3) * np.maximum(1.0, np.abs(point))
    columns = []
    for j, step in enumerate(steps):
        plus, minus = point.copy(), point.copy()
        plus[j] += step
        minus[j] -= step
        columns.append((model.accel(plus[:n], plus[n:2 * n], plus[2 * n:])
                        - model.accel(minus[:n], minus[n:2 * n], minus[2 * n:])) / (plus[j] - minus[j]))
    derivative = np.column_stack(columns)
    a, b = np.zeros((2 * n, 2 * n)), np.zeros((2 * n, links))
    a[:n, n:] = np.eye(n)
    a[n:], b[n:] = derivative[:, :2 * n], derivative[:, 2 * n:]
    return a, b


def lqr_gain(model, Q, R, x=None, tau=None):
    """The LQR gain K minimising ``integral(e^T Q e + u^T R u)`` of the linearisation at (`x`, `tau`).

    ``K = R^-1 B^T P`` with P from the continuous algebraic Riccati equation
    (``scipy.linalg.solve_continuous_are``); ``tau = -K e`` for the state error e. Use it with
    :func:`state_feedback`.

    Parameters
    ----------
    Q : array-like, shape (2 ndof, 2 ndof)
        State weight, symmetric positive semi-definite.
    R : array-like, shape (n_links, n_links)
        Torque weight, symmetric positive definite.
    x, tau
        As in :func:`linearization`.

    Returns
    -------
    ndarray, shape (n_links, 2 ndof)
    """
    a, b = linearization(model, x, tau)
    Q, R = np.asarray(Q, dtype=float), np.asarray(R, dtype=float)
    if Q.shape != a.shape or R.shape != (model.n_links, model.n_links):
        raise ValueError(f"lqr_gain: Q must have shape {a.shape} and R {(model.n_links,) * 2}, got "
                         f"{Q.shape} and {R.shape}")
    _check_weight("Q", Q, definite=False)
    _check_weight("R", R, definite=True)
    try:
        p = scipy.linalg.solve_continuous_are(a, b, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f"lqr_gain: the Riccati equation has no stabilising solution for these Q and R "
                         f"(is every unstable or undamped mode that Q weights reachable by the torques?): "
                         f"{exc}") from exc
    return np.linalg.solve(R, b.T @ p)


def _check_weight(name, weight, definite):
    """Raise ValueError unless `weight` is finite, symmetric and positive (semi-)definite, which the
    Riccati solver needs and otherwise answers with a gain that minimises nothing."""
    if not np.all(np.isfinite(weight)):
        raise ValueError(f"lqr_gain: {name} must be finite, got {weight}")
    scale = max(np.max(np.abs(weight)), np.finfo(float).tiny)
    if np.max(np.abs(weight - weight.T)) > 1e-12 * scale:
        raise ValueError(f"lqr_gain: {name} must be symmetric, got {weight}")
    smallest = np.linalg.eigvalsh(weight).min()
    if smallest <= 0 if definite else smallest < -1e-12 * scale:
        kind = "positive definite" if definite else "positive semi-definite"
        raise ValueError(f"lqr_gain: {name} must be {kind}, its smallest eigenvalue is {smallest:.3g}")


def settling_time(t, error, band):
    """The time from which every later sample of `error` lies within ``|error| <= band``.

    Parameters
    ----------
    t : array-like, shape (N,)
    error : array-like, shape (N,) or (N, m)
    band : float or array-like, shape (m,)

    Returns
    -------
    float
        ``t[0]`` when the error stays within the band throughout; inf when its last sample is
        outside.
    """
    outside = np.abs(np.asarray(error).reshape(len(t), -1)) > np.asarray(band)
    late = np.flatnonzero(outside.any(axis=1))
    if late.size == 0:
        return float(t[0])
    return float(t[late[-1] + 1]) if late[-1] + 1 < len(t) else np.inf


# ---- checks -----------------------------------------------------------------------------------------

def _read_only(array):
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


def _joint_values(value, name):
    """A finite vector (n_links,) of joint values."""
    array = real_array(value, name, "numbers [rad]")
    if array.ndim != 1 or array.size == 0:
        raise ValueError(f"{name} must have shape (n_links,), one value per joint, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    return array


def _per_joint(value, name, count, requirement, unit, ok):
    """A number for every joint, or one for all: ndarray shape (count,), each satisfying `ok`."""
    if np.ndim(value) == 0:
        return np.full(count, real(value, name, requirement, unit, ok))
    array = real_array(value, name, f"a number or {count} numbers")
    if array.shape != (count,):
        raise ValueError(f"{name} must be one number or one per joint, shape ({count},), got shape "
                         f"{array.shape}")
    for j, v in enumerate(array.tolist()):
        real(v, f"{name}[{j}]", requirement, unit, ok)
    return array


def _joint_gains(value, name, n_links, unit):
    """Per-joint gains, shape (n_links,), finite and >= 0."""
    array = real_array(value, name, f"{n_links} numbers [{unit}]")
    if array.shape != (n_links,):
        raise ValueError(f"{name} must have shape ({n_links},), one gain per joint [{unit}], got shape "
                         f"{array.shape}")
    for j, v in enumerate(array.tolist()):
        real(v, f"{name}[{j}]", "a finite number >= 0", unit, lambda g: 0 <= g < np.inf)
    return array


def _gain_matrix(value, n_links, ndof):
    """K, shape (n_links, 2 ndof), finite."""
    array = real_array(value, "gain", "a matrix of numbers")
    if array.shape != (n_links, 2 * ndof):
        raise ValueError(f"gain must have shape (n_links, 2 ndof) = ({n_links}, {2 * ndof}), acting on "
                         f"[x, xd], got shape {array.shape}")
    bad = np.argwhere(~np.isfinite(array))
    if bad.size:
        j, i = bad[0]
        raise ValueError(f"gain must be finite, got gain[{j}, {i}] = {array[j, i]}")
    return array


def _torque_limits(tau_max, joints):
    """tau_max, shape (n_links,), each > 0 (inf allowed) and within the joint's ``torque_limit``;
    the joints' torque limits for None (the joints' limit is the one source of truth)."""
    limits = np.array([joint.torque_limit for joint in joints])
    if tau_max is None:
        return _read_only(limits)
    n_links = len(joints)
    array = real_array(tau_max, "tau_max", f"{n_links} numbers [N m]")
    if array.shape != (n_links,):
        raise ValueError(f"tau_max must have shape ({n_links},), one limit per joint [N m], got shape "
                         f"{array.shape}")
    for j, (v, limit) in enumerate(zip(array.tolist(), limits.tolist())):
        real(v, f"tau_max[{j}]", "> 0 (inf: no limit)", "N m", lambda m: m > 0)
        if v > limit:
            raise ValueError(f"tau_max[{j}] = {v!r} N m exceeds the torque_limit {limit!r} N m of joint {j + 1}: "
                             "the joint's limit is the drive's and the dynamics apply it; give tau_max <= "
                             "torque_limit, or leave tau_max out to saturate at the joints' limits")
    return _read_only(array)


def _breakpoints(breakpoints):
    """A user law's breakpoints, checked: finite, strictly increasing."""
    times = real_array(list(breakpoints), "breakpoints", "numbers [s]").reshape(-1)
    if not np.isfinite(times).all():
        raise ValueError(f"breakpoints must be finite, got {times.tolist()}")
    check_increasing(times, "breakpoints")
    return times


def _library_function(library, symbol, keep):
    """The law `symbol` of the shared library `library`; the library handle goes to `keep`."""
    if library is None or symbol is None:
        raise ValueError("c_law: give the shared library and the symbol of the law, or function=")
    if not isinstance(symbol, str) or not _C_IDENTIFIER.fullmatch(symbol):
        raise ValueError(f"c_law: symbol must be a C identifier, got {describe(symbol)}")
    path = Path(library)
    if not path.is_file():
        raise FileNotFoundError(f"c_law: the control law library {str(path)!r} does not exist")
    ffi = cffi.FFI()
    ffi.cdef(f"int {symbol}(void *user, double t, const double *x, const double *xd, double *tau);")
    try:
        handle = ffi.dlopen(str(path.resolve()))
    except OSError as error:
        raise OSError(f"c_law: cannot load the control law library {str(path)!r}: {error}") from None
    try:
        function = getattr(handle, symbol)
    except AttributeError:
        raise ValueError(f"c_law: the library {str(path)!r} has no symbol {symbol!r} (the control law "
                         f"int {symbol}(void *user, double t, const double *x, const double *xd, "
                         f"double *tau))") from None
    keep += [ffi, handle]
    return _FFI.cast("flexarm_control_law", function)


def _check_law_type(function):
    """Raise TypeError unless `function` is a cffi pointer to a control law."""
    law = _FFI.typeof("flexarm_control_law")
    if not isinstance(function, _FFI.CData) or _FFI.typeof(function) is not law:
        raise TypeError(f"c_law: function must be a cffi function pointer {LAW_SIGNATURE}, got "
                        f"{describe(function)}")


def _user_pointer(user_data, keep):
    """The law's ``void *user``: NULL, a C array of the numbers (kept in `keep`), or a given pointer."""
    if user_data is None:
        return _FFI.NULL
    if isinstance(user_data, _FFI.CData):
        return _FFI.cast("void *", user_data)
    array = real_array(user_data, "user_data", "numbers or a cffi pointer").reshape(-1)
    array = np.ascontiguousarray(array)
    buffer = _FFI.from_buffer("double[]", array)
    keep += [array, buffer]
    return _FFI.cast("void *", buffer)


def _pointer(values):
    """A ``double *`` to a float64 vector, for a call of the law from Python."""
    return _FFI.from_buffer("double[]", np.ascontiguousarray(values, dtype=float))
