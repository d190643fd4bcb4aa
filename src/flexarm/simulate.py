"""Time integration of a built model: the "integrate" stage.

In: a model following the compiled-model API (``ndof``, ``n_links``, ``coordinates``, ``accel``,
``energy``, ``tip_positions``; ``accel_into`` and ``accel_batch`` are used when present), a torque
input and integration options. Out: a :class:`~flexarm.results.SimulationResult` sampled at the
output times. The state is ``y = [x, xd]`` and ``y' = [xd, accel(x, xd, tau(t, x, xd))]``
(docs/model.md, eqs. 46–48). The step loop drives SciPy's ``solve_ivp`` methods (the classes of
``scipy.integrate``, registry :data:`flexarm.integration.METHODS`) directly, so that a failure keeps
the samples computed before it; it restarts at the jumps of the torque input and samples each step's
dense output. :func:`simulate` is the entry point of both integrators: it checks the options
(:func:`flexarm.integration.check_options`) and hands a compiled run to
:mod:`flexarm.compiled_integrator`.
"""
from __future__ import annotations

import math

import numpy as np

from . import compiled_integrator
from .kinematics import sample_outputs, with_kinematics
from .model import require_model
from .control import Controller
from .prescribed import (ProfileError, check_prescription, check_start, constrained_accel, torque_free,
                         warn_spin_rate)
from .integration import SimulationError  # noqa: F401  (re-exported: flexarm.simulate.SimulationError)
from .integration import (check_options, initial_state, joint_torque_limits, result, sample_width,
                          simulation_error)
from .results import SolverStats
from .torques import TorqueEvaluationError, as_torque

MODEL_ERRORS = (ValueError,)
"""How a model says that it cannot evaluate a state (flexarm.ModelEvaluationError is a
ValueError, e.g. I(x) not positive definite): the only exceptions turned into a SimulationError."""


class _Failure(Exception):
    """Internal: the integration cannot go on from (t, y); turned into a SimulationError."""

    def __init__(self, t, y, reason):
        super().__init__(reason)
        self.t, self.y, self.reason = float(t), np.array(y, dtype=float), reason


def simulate(model, torque, t_final, *, x0=None, xd0=None, method=None, integrator="scipy", t_eval=None,
             output_rate=None, rtol=None, atol=None, max_step=None, min_step=None, max_steps=None, h=None,
             step_control=None, jacobian=None, prescribed=None, outputs=None):
    """Integrate the forward dynamics of `model` driven by `torque` from t = 0 to `t_final`.

    Both integrators take the same method names and options (:mod:`flexarm.integration`); an option
    given to a method it does not apply to is an error. None means the default.

    Parameters
    ----------
    model : Model
        A built model (see the compiled-model API).
    torque : TorqueInput or callable
        Joint torques, ``tau(t, x, xd) -> array-like (n_links,)`` [N m]: a callable, a TorqueTable
        or a controller of :mod:`flexarm.control` (PD, state feedback, a law in C); a table or a
        controller for the compiled integrator, which evaluates the controller's law in C.
    t_final : float
        Final time [s], > 0.
    x0, xd0 : array-like, shape (ndof,), optional
        Initial coordinates and rates; rest (zeros) by default.
    method : str, optional
        "DOP853" (default), "RK45" (alias "dopri5"), the implicit "Radau", "BDF", "LSODA" (scipy
        integrator only) or the fixed-step "RK4" (compiled integrator only); any case.
    integrator : {"scipy", "compiled"}
        "scipy": the step loop of this module over solve_ivp's methods; "compiled": the loop in C
        of :mod:`flexarm.compiled_integrator` (`torque` must be a TorqueTable or a controller).
    t_eval : array-like, shape (N,), optional
        The output sample times [s]: strictly increasing, within [0, t_final]. Excludes
        `output_rate`.
    output_rate : float, optional
        Output samples per second [Hz], default 200: results at t = k / output_rate up to t_final,
        and at t_final itself (the last sample, also when it is off the grid).
    rtol, atol : float or array-like, shape (2 ndof,), optional
        Relative and absolute tolerances of the local error, as in solve_ivp; default 1e-8 and 1e-10.
        Not for RK4.
    max_step : float, optional
        Largest step [s], default inf. Not for RK4.
    min_step : float, optional
        The compiled RK45 and DOP853: a step below ``max(min_step, 10 ulp(t))`` is a failure [s],
        default 0.
    max_steps : int, optional
        A run that needs more steps fails; default 10 000 000.
    h : float
        RK4 only, and required there: the largest step [s]; the steps are equal between consecutive
        output times and table knots and land on them.
    step_control : {"pi", "scipy"}, optional
        The compiled RK45 and DOP853: Gustafsson's PI step-size controller (default), or scipy's.
    jacobian : callable, optional
        The implicit methods: ``jacobian(t, y) -> ndarray (2 ndof, 2 ndof)``; by default the
        model's analytic linearisation when it has one and the torques do not depend on the state,
        else forward differences of its accel (:meth:`Dynamics.jacobian`).
    prescribed : dict of int to callable, optional
        Joints that follow a trajectory, ``{joint number (1-based, as q1, tau1): f}`` with
        ``f(t) -> (q, qd, qdd)`` [rad, rad/s, rad/s^2]; the other joints and every mode stay free
        (:mod:`flexarm.prescribed`). The compiled integrator takes the built-in profiles
        (``flexarm.prescribed.spin_up``, ``quintic_move``, ``profile_table``) only. `torque` must
        give a prescribed joint 0; the result's tau column of that joint is the torque its motion
        needs, and ``result.prescribed_joints`` names the joints.
    outputs : flexarm.kinematics.SampleOutputs or iterable of str, optional
        Named channels the result carries (kinematics kinds, accelerometer points, strain gauges):
        the compiled integrator evaluates them in C at every sample, the scipy one afterwards
        (:func:`flexarm.kinematics.with_kinematics`); the same values either way.

    Returns
    -------
    SimulationResult
        With ``stats``: the accepted steps, the rejected ones (None from scipy, which does not
        report them) and the accelerations evaluated.

    Warns
    -----
    RuntimeWarning
        When a joint turns faster than the first clamped bending frequency of a link it carries
        and the robot has no geometric stiffening: such a run diverges.

    Raises
    ------
    SimulationError
        When the state or the model's acceleration becomes non-finite, the model cannot be
        evaluated (ValueError or flexarm.ModelEvaluationError, e.g. I not positive definite),
        the solver fails (e.g. the step size collapses), max_steps is reached or a control law in C
        fails. It carries the partial result.
    """
    require_model(model, "simulate()", duck=integrator != "compiled")
    options = check_options(integrator, 2 * model.ndof, t_final, method=method, t_eval=t_eval,
                            output_rate=output_rate, rtol=rtol, atol=atol, max_step=max_step,
                            min_step=min_step, max_steps=max_steps, h=h, step_control=step_control,
                            jacobian=jacobian)
    y0 = initial_state(model, x0, xd0)
    prescription = check_prescription(model, prescribed, torque, options.integrator)
    check_start(model, prescription, y0, (x0 is not None, xd0 is not None))
    if options.integrator == "compiled":
        return _warned(model, compiled_integrator.run, model, torque, y0, options, prescription,
                       sample_outputs(outputs))
    spec = sample_outputs(outputs)
    outcome = _warned(model, _simulate_scipy, model, torque, y0, options, prescription)
    return outcome if spec is None else with_kinematics(outcome, model, spec)


def _warned(model, run, *args):
    """``run(*args)``, warning when the joints turned faster than the links' first bending frequency:
    the result's rates, or of a failed run the prescribed joints' (a free joint's rate in a run that
    failed may be the failure's, e.g. an unstable fixed step)."""
    try:
        outcome = run(*args)
    except SimulationError as error:
        warn_spin_rate(model, error.partial.qd, error.partial.prescribed_joints)
        raise
    warn_spin_rate(model, outcome.qd)
    return outcome


def _simulate_scipy(model, torque, y0, options, prescription):
    """The scipy integrator's run (see :func:`simulate`)."""
    torque = as_torque(torque, model.n_links)
    if isinstance(torque, Controller):
        torque.check_model(model)
    _check_torque_at_start(model, torque, y0, prescription)
    dynamics = Dynamics(model, torque) if prescription is None else \
        PrescribedDynamics(model, torque, prescription)
    samples = _Samples(options.times, len(y0))
    solver_options = {"rtol": options.rtol, "atol": options.atol, "max_step": options.max_step}
    if options.method.implicit:
        solver_options["jac"] = options.jacobian or dynamics.jacobian_function()
    try:
        steps = _integrate(options.method.scipy, dynamics, y0, options, samples, solver_options)
    except _Failure as failure:
        partial = _result(model, torque, *samples.done(), prescription=prescription)
        raise simulation_error(model, failure.t, failure.y, failure.reason, partial) from failure.__cause__
    return _result(model, torque, *samples.done(), SolverStats(steps, None, dynamics.accelerations),
                   prescription)


class Dynamics:
    """The first-order system ``y' = f(t, y)`` of a model driven by a torque input.

    Holds the work buffers, so that a call allocates only the derivative it returns (the solvers
    keep references to it). Uses the fast path ``model.accel_into(x, xd, tau, out)`` (contiguous
    float64 arrays, no checks) when the model has it, and ``model.accel_batch`` for the Jacobian
    when the model has it.

    Parameters
    ----------
    model : Model
    torque : TorqueInput
    """

    def __init__(self, model, torque):
        self.model, self.torque, self.ndof = model, torque, model.ndof
        self._accel_into = getattr(model, "accel_into", None) or _accel_into_wrapper(model)
        self._tau = np.empty(model.n_links)
        self._ones = np.ones(2 * self.ndof)
        self._Y = np.empty((2 * self.ndof + 1, 2 * self.ndof))
        self._TAU = np.empty((2 * self.ndof + 1, model.n_links))
        self.accelerations = 0

    def __call__(self, t, y):
        """The derivative ``[xd, accel]``, ndarray shape (2 ndof,), at time `t` and state `y`."""
        n = self.ndof
        y = np.ascontiguousarray(y, dtype=float)
        self._torque_into(t, y, self._tau)
        dy = np.empty(2 * n)
        dy[:n] = y[n:]
        self._accel(t, y, self._tau, dy[n:])
        if not math.isfinite(dy.dot(self._ones)):   # any inf or NaN (a dot is the cheapest check)
            raise _Failure(t, y, "the model returned a non-finite acceleration")
        return dy

    @property
    def breakpoints(self):
        """The times where the integration restarts: the torque's jumps."""
        return self.torque.breakpoints

    def jacobian_function(self):
        """The Jacobian the implicit methods get: analytic when the model has its linearisation and
        the torques do not depend on the state, else :meth:`jacobian` (finite differences)."""
        if getattr(self.model, "has_jacobians", False) and not self.torque.depends_on_state:
            return self.analytic_jacobian
        return self.jacobian

    def analytic_jacobian(self, t, y):
        """df/dy from the model's generated linearisation, ndarray shape (2 ndof, 2 ndof)."""
        n = self.ndof
        self._torque_into(t, y, self._tau)
        try:
            a, _ = self.model.linearize(y[:n], y[n:], self._tau)
        except MODEL_ERRORS as exc:
            raise _Failure(t, y, f"the model could not be evaluated: {exc}") from exc
        return a

    def jacobian(self, t, y):
        """df/dy, ndarray shape (2 ndof, 2 ndof), at time `t` and state `y`.

        The upper block rows are exact, ``[0, 1]``; the lower ones are forward differences of
        accel, with the step ``sqrt(eps) * max(1, |y_j|)`` for column j (rounded so that it is
        exact in floating point); the torques are re-evaluated at each perturbed state when they
        depend on the state. All 2 ndof perturbed states go to the model in one batch.
        """
        n = self.ndof
        Y = self._Y
        Y[:] = y
        step = np.sqrt(np.finfo(float).eps) * np.maximum(1.0, np.abs(y))
        np.fill_diagonal(Y[1:], y + step)
        step = np.diagonal(Y[1:]) - y
        A = self._accel_rows(t, Y)
        J = np.zeros((2 * n, 2 * n))
        J[:n, n:] = np.eye(n)
        J[n:] = ((A[1:] - A[0]) / step[:, None]).T
        if not np.isfinite(J).all():
            raise _Failure(t, y, "the model returned a non-finite acceleration (Jacobian)")
        return J

    def _torque_into(self, t, y, out):
        """Write the torques at `t` and state `y` into `out`; a failing torque input becomes _Failure."""
        try:
            self.torque.into(t, y[:self.ndof], y[self.ndof:], out)
        except TorqueEvaluationError as exc:
            raise _Failure(t, y, str(exc)) from exc

    def _accel(self, t, y, tau, out):
        """Write accel at state `y` and torques `tau` into `out`; model errors become _Failure."""
        n = self.ndof
        self.accelerations += 1
        try:
            self._accel_into(y[:n], y[n:], tau, out)
        except MODEL_ERRORS as exc:
            raise _Failure(t, y, f"the model could not be evaluated: {exc}") from exc

    def _accel_rows(self, t, Y):
        """accel at each row of `Y` (shape (M, 2 ndof)), ndarray shape (M, ndof)."""
        n, TAU = self.ndof, self._TAU
        if self.torque.depends_on_state:
            for y, tau in zip(Y, TAU):
                self._torque_into(t, y, tau)
        else:
            self._torque_into(t, Y[0], TAU[0])
            TAU[1:] = TAU[0]
        batch = getattr(self.model, "accel_batch", None)
        if batch is None:
            A = np.empty((len(Y), n))
            for y, tau, a in zip(Y, TAU, A):
                self._accel(t, y, tau, a)
            return A
        self.accelerations += len(Y)
        try:
            return np.asarray(batch(Y[:, :n], Y[:, n:], TAU), dtype=float)
        except MODEL_ERRORS as exc:
            raise _Failure(t, Y[0], f"the model could not be evaluated (Jacobian): {exc}") from exc


class PrescribedDynamics(Dynamics):
    """The first-order system of a model whose prescribed joints follow their profiles
    (:mod:`flexarm.prescribed`): the derivative of a prescribed joint's angle and rate are the
    profile's rate and acceleration, the free accelerations are solved from the partitioned I with
    numpy. The Jacobian of the implicit methods is by forward differences."""

    def __init__(self, model, torque, prescription):
        super().__init__(model, torque)
        self.prescription = prescription

    @property
    def breakpoints(self):
        """The torque's jumps and the profiles' breaks."""
        return tuple(sorted(set(self.torque.breakpoints) | set(self.prescription.breaks)))

    def __call__(self, t, y):
        n = self.ndof
        y = np.ascontiguousarray(y, dtype=float)
        self._torque_into(t, y, self._tau)
        dy = np.empty(2 * n)
        self._accel(t, y, self._tau, dy[n:])
        dy[:n] = self._imposed[n:]
        if not math.isfinite(dy.dot(self._ones)):
            raise _Failure(t, y, "the model returned a non-finite acceleration")
        return dy

    def jacobian_function(self):
        return self.jacobian

    def _accel(self, t, y, tau, out):
        """Write the constrained accelerations into `out` (the imposed state kept in ``_imposed``)."""
        self.accelerations += 1
        try:
            torque_free(self.prescription, tau)
            out[:], _, self._imposed = constrained_accel(self.model, self.prescription, t, y, tau)
        except ProfileError as exc:
            raise _Failure(t, y, str(exc)) from exc
        except MODEL_ERRORS as exc:
            raise _Failure(t, y, f"the model could not be evaluated: {exc}") from exc

    def _accel_rows(self, t, Y):
        A = np.empty((len(Y), self.ndof))
        for y, a in zip(Y, A):
            self._torque_into(t, y, self._tau)
            self._accel(t, y, self._tau, a)
        return A


class _Samples:
    """The output samples filled in as the integration goes: times (N,) and states (N, 2 ndof)."""

    def __init__(self, t, n_states):
        self.t = t
        self.y = np.empty((len(t), n_states))
        self.count = 0

    def add_start(self, solver):
        """Take the sample at the start of `solver` if due (its creation evaluated f there)."""
        if self.count < len(self.t) and self.t[self.count] == solver.t:
            self.y[self.count] = solver.y
            self.count += 1

    def add_step(self, solver):
        """Sample the dense output of the step just taken by `solver` (an OdeSolver)."""
        end = int(np.searchsorted(self.t, solver.t, side="right"))
        if end > self.count:
            self.y[self.count:end] = solver.dense_output()(self.t[self.count:end]).T
            self.count = end

    def done(self):
        """(t, y) of the samples taken so far."""
        return self.t[:self.count], self.y[:self.count]


def _integrate(solver_class, dynamics, y0, options, samples, solver_options):
    """Integrate from 0 to t_final, restarting at the torque's breakpoints; fill `samples`.

    A restart takes the last step size before it (at most the next segment's length) as its first
    step, like the compiled integrator, which steps on over a knot: scipy's fresh estimate sees only
    the slow motion, and on a flexible arm near rest it exceeds the stability limit of the fast modes
    so far that a stage leaves the states where the model can be evaluated. Returns the number of
    steps."""
    y, steps, t_end, first_step = y0, 0, options.t_final, None
    bounds = [0.0] + [b for b in dynamics.breakpoints if 0.0 < b < t_end] + [t_end]
    for t0, t1 in zip(bounds[:-1], bounds[1:]):
        solver = solver_class(dynamics, t0, y, t1, first_step=first_step and min(first_step, t1 - t0),
                              **solver_options)
        y, steps = _run(solver, samples, steps, options)
        first_step = solver.step_size
    return steps


def _run(solver, samples, steps, options):
    """Step `solver` to its end, sampling each step; the final state, ndarray (2 ndof,), and the
    number of steps so far (`steps` before)."""
    samples.add_start(solver)
    while solver.status == "running":
        if steps >= options.max_steps:
            raise _Failure(solver.t, solver.y, f"max_steps = {options.max_steps} steps did not reach "
                                               f"t = {options.t_final!r} s")
        message = solver.step()
        if solver.status == "failed":
            raise _Failure(solver.t, solver.y, f"the {type(solver).__name__} solver failed: "
                                               f"{str(message).rstrip('.')}")
        if not np.isfinite(solver.y).all():
            raise _Failure(solver.t, solver.y, "the state became non-finite")
        samples.add_step(solver)
        steps += 1
    return solver.y, steps


def _result(model, torque, t, y, stats=None, prescription=None):
    """The SimulationResult of the samples `t` (N,), `y` (N, 2 ndof): the sample rows filled from
    the model's functions, in the layout of :func:`flexarm.integration.result`, the torques after their
    joints' limits as the dynamics apply them; a prescribed joint's angle and rate are its profile's,
    its torque the one its motion needs. A torque input that
    fails at a sample raises the SimulationError of that sample, keeping the samples before it."""
    n, links = model.ndof, model.n_links
    limits = joint_torque_limits(model)
    joints = () if prescription is None else prescription.joints
    rows = np.empty((len(t), sample_width(model)))
    rows[:, :2 * n] = y
    for k, (tk, row) in enumerate(zip(t, rows)):
        x, xd = row[:n], row[n:2 * n]
        try:
            tau = np.clip(torque(tk, x, xd), -limits, limits)
        except TorqueEvaluationError as exc:
            raise simulation_error(model, tk, row[:2 * n], str(exc),
                                   result(model, t[:k], rows[:k], prescribed_joints=joints)) from exc
        if prescription is not None:
            _, tau[[j - 1 for j in joints]], row[:2 * n] = constrained_accel(model, prescription, tk,
                                                                              row[:2 * n], tau)
        row[2 * n:2 * n + links] = tau
        row[2 * n + links:2 * n + links + 3] = model.tip_positions(x)[-1]
        row[2 * n + links + 3:] = model.energy(x, xd)
    return result(model, t, rows, stats, prescribed_joints=joints)


def _accel_into_wrapper(model):
    """``accel_into(x, xd, tau, out)`` made of ``model.accel`` for a model without the fast path."""
    def accel_into(x, xd, tau, out):
        out[...] = model.accel(x, xd, tau)
    return accel_into


def _check_torque_at_start(model, torque, y0, prescription):
    """Evaluate the torques once at t = 0 so that a bad torque input fails before integrating (a
    failing control law with the SimulationError of an empty result, a torque on a prescribed joint
    with a ValueError)."""
    try:
        tau = torque(0.0, y0[:model.ndof], y0[model.ndof:])
    except TorqueEvaluationError as exc:
        empty = result(model, np.zeros(0), np.zeros((0, sample_width(model))))
        raise simulation_error(model, 0.0, y0, str(exc), empty) from exc
    if not np.isfinite(tau).all():
        raise ValueError(f"torque at t = 0 is not finite: {tau}")
    if prescription is not None:
        torque_free(prescription, tau)
