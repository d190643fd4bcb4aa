"""The compiled integrator: the "integrate" stage run entirely in C.

In: a built model (its extension carries the integrator of ``templates/integrator.c.tmpl``), a
:class:`~flexarm.torques.TorqueTable` or a controller of :mod:`flexarm.control` (or many: one per
run of a batch) and the integration options, checked by :func:`flexarm.integration.check_options`
like those of the scipy integrator. Out: a :class:`~flexarm.results.SimulationResult` at the output
times, like :func:`flexarm.simulate`'s, or a list of them for a batch. The C code loops over the
steps, evaluates the table or the control law (with its saturation), the accelerations, the energies
and the end effector, and writes the sample rows at the sample times it is given; this module lays
the inputs out as flat arrays and C structs (a controller's gains, reference and limits are runtime
data), splits a batch over threads (cffi releases the GIL during a C call) and turns a failure
status into a :class:`~flexarm.integration.SimulationError` carrying the time, the state and the
samples written before it. Methods (of
:data:`flexarm.integration.METHODS`, any case): "DOP853" (the default), the
Dormand–Prince 8(5,3) pair with scipy's DOP853 error norm and 7th-order dense output; "RK45" (alias
"dopri5"), the Dormand–Prince 5(4) pair with scipy's RK45 error norm and 4th-order dense output; and
"RK4", the classical Runge–Kutta method with steps of at most ``h``. The pairs' step sizes follow
Gustafsson's PI controller by default (``step_control="pi"``): on the paper's arm scipy's controller
rejects a fifth of DOP853's steps at the edge of the stability region, the PI controller almost
none, for fewer accelerations and a smaller error at the same tolerance; ``step_control="scipy"``
takes solve_ivp's steps (scipy's controller and initial step). Every step lies between two knots of
the torque table or two breaks of the controller (its reference's pieces, a user law's breakpoints),
so neither a jump nor a kink is stepped over.
"""
from __future__ import annotations

import os
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .control import Controller, UserLaw, law_failure
from .integration import (SimulationError, check_options, describe, initial_state, positive_integer, real_array,
                          result, simulation_error)
from .kinematics import KIND_FLAGS, channels_of_values, output_columns, sample_outputs
from .model import check_lanes, require_model
from .parameters import parameter_values
from .prescribed import SPIN_UP, check_prescription, check_start, sampled_spin_rate_warning
from .results import SolverStats
from .robot import Robot, RobotDescriptionError, require_robot
from .sensors import StrainGauges
from .torques import TorqueEvaluationError, TorqueTable

STEP_CONTROLS = {"pi": "SIM_CONTROL_PI", "scipy": "SIM_CONTROL_SCIPY"}
"""The C constant of each step-size controller of :data:`flexarm.integration.STEP_CONTROLS`."""

FEEDFORWARDS = {"none": "FEEDFORWARD_NONE", "gravity": "FEEDFORWARD_GRAVITY",
                "inverse_dynamics": "FEEDFORWARD_INVERSE_DYNAMICS"}
"""The C constant of each feed-forward of :data:`flexarm.control.FEEDFORWARDS`."""

RK4_STABILITY = 2.8
"""|h lambda| up to which RK4 is stable on the imaginary and the negative real axis (2.83, 2.79)."""


def simulate_compiled(model, torque, t_final, *, x0=None, xd0=None, method=None, t_eval=None,
                      output_rate=None, rtol=None, atol=None, max_step=None, min_step=None,
                      max_steps=None, h=None, step_control=None, outputs=None):
    """Integrate the forward dynamics of `model` in C from t = 0 to `t_final`.

    The same as ``flexarm.simulate(..., integrator="compiled")``.

    Parameters
    ----------
    model : Model
        A model built by :func:`flexarm.build` (its extension holds the integrator).
    torque : TorqueTable or Controller
        Joint torques [N m]: a table, linear or zero-order hold, held after the last sample, whose
        first time must be <= 0; or a controller of :mod:`flexarm.control` (PD, state feedback, a
        law in C), evaluated in C at every stage. Python callables cannot run in C.
    t_final : float
        Final time [s], > 0.
    x0, xd0 : array-like, shape (ndof,), optional
        Initial coordinates and rates; rest (zeros) by default.
    method : {"DOP853", "RK45", "RK4"}, optional
        Any case; "dop853" and "dopri5" (= "RK45") are the same. "DOP853" (the default) needs about
        40 % fewer accelerations than "RK45" at rtol 1e-8 (60 % at 1e-10).
    t_eval, output_rate, rtol, atol, max_step, min_step, max_steps, h, step_control
        As in :func:`flexarm.simulate`.
    outputs : SampleOutputs or iterable of str, optional
        What every sample row carries besides the state (:class:`flexarm.kinematics.SampleOutputs`:
        kinematics kinds, accelerometer points, strain gauges; or just kinds), evaluated in C at
        each sample and returned as the result's named channels, the same as
        :func:`flexarm.kinematics.with_kinematics` gives afterwards.

    Returns
    -------
    SimulationResult
        With ``stats``: accepted and rejected steps, accelerations evaluated (the outputs' one
        fresh acceleration per sample is not counted).

    Raises
    ------
    SimulationError
        I(x) not positive definite, a non-finite acceleration or state, a step below the minimum,
        too many steps or a user's control law that failed; it carries the time, the state and the
        partial result.
    """
    require_model(model, "simulate_compiled()")
    options = check_options("compiled", 2 * model.ndof, t_final, method=method, t_eval=t_eval,
                            output_rate=output_rate, rtol=rtol, atol=atol, max_step=max_step,
                            min_step=min_step, max_steps=max_steps, h=h, step_control=step_control)
    return run(model, torque, initial_state(model, x0, xd0), options, outputs=outputs)


def simulate_batch(model, robots_or_parameter_arrays, torques, t_final, *, x0s=None, xd0s=None,
                   method=None, t_eval=None, output_rate=None, rtol=None, atol=None, max_step=None,
                   min_step=None, max_steps=None, h=None, step_control=None, threads=None,
                   on_failure="raise", prescribed=None, lanes=None, outputs=None):
    """Many compiled simulations of one model's code, each with its own parameters, start and torques.

    Parameters
    ----------
    model : Model
        The compiled model; each run may load other physical parameters of its structure.
    robots_or_parameter_arrays : sequence of (Robot or array-like, shape (n_params,)), length N
        Each run's physical parameters: a Robot of the model's structure, or a parameter array in
        the layout ``model.parameter_names`` (e.g. ``model.parameters`` modified).
    torques : TorqueTable or Controller, or a sequence of N of them
        One table or controller for every run, or each run's own (e.g. controllers with other gains
        or references). A controller's feed-forward keeps the parameters of the model it was made
        for, whatever the run's parameters.
    t_final : float
        Final time of every run [s].
    x0s, xd0s : None, array-like shape (ndof,), or sequence of N of them
        Initial coordinates and rates of every run, or of each; rest by default.
    method, t_eval, output_rate, rtol, atol, max_step, min_step, max_steps, h, step_control
        As in :func:`simulate_compiled`, shared by every run.
    threads : int, optional
        The batch is split into this many contiguous slices, each run by one C call in its own
        thread; default ``os.cpu_count()``.
    on_failure : {"raise", "return"}
        "raise": a failed run raises its SimulationError (the message names the run); "return":
        the list holds the SimulationError (with its partial result) in place of that run's result.
    prescribed : dict of int to profile, or a sequence of N of them (None or {} for none), optional
        Prescribed joint motion as in ``flexarm.simulate(..., integrator="compiled",
        prescribed=...)``, the built-in profiles only: one dict for every run, or each run's own.
        Each run is that single run's C call (so its result is the same, bit for bit), the runs
        spread over the threads.
    lanes : {None, 1, 2, 4}
        Runs integrated together in SIMD lanes (the ensemble integrator): groups of this many
        consecutive runs whose tables (or controllers) share their knot (break) times advance
        together, each stage evaluating the group's accelerations at once. RK4 gives every run's
        scalar result bit for bit; DOPRI5 and DOP853 take one step size per group (its largest
        error decides), each run within its tolerance of the scalar one. None (the default): the
        widest this CPU runs natively (4 with AVX2, else 2), for models of up to
        :data:`LANES_MAX_NDOF` coordinates (each run alone beyond); 1: each run alone (the scalar
        code). The lanes solve by the L D L^T of I, so on a model whose ``accel`` uses the
        articulated solve (long arms) they equal the runs alone to rounding and the conditioning
        of I, not bit for bit. Prescribed runs run alone (None or 1).
    outputs : SampleOutputs or iterable of str, optional
        The channels every run's samples carry, as in :func:`simulate_compiled`. The gauges' and
        points' mode shapes are each run's: its Robot's, or for a parameter array the model's
        robot's, which only a run with the model's parameters may take (a ValueError otherwise).

    Returns
    -------
    list of SimulationResult (or SimulationError with ``on_failure="return"``), length N

    Warns
    -----
    RuntimeWarning
        Once, when runs turned a joint faster than the first bending frequency of a link it carries
        without geometric stiffening (as :func:`flexarm.simulate` warns for one run).
    """
    require_model(model, "simulate_batch()")
    items = _runs(robots_or_parameter_arrays)
    parameters = _parameter_rows(model, items)
    n = len(parameters)
    torques = _torques(torques, n, model)
    y0 = _initial_states(model, x0s, xd0s, n)
    options = check_options("compiled", 2 * model.ndof, t_final, method=method, t_eval=t_eval,
                            output_rate=output_rate, rtol=rtol, atol=atol, max_step=max_step,
                            min_step=min_step, max_steps=max_steps, h=h, step_control=step_control)
    threads = _thread_count(threads, on_failure)
    prescriptions = _prescriptions(model, prescribed, torques)
    for k, prescription in enumerate(prescriptions):
        check_start(model, prescription, y0[k], (x0s is not None, xd0s is not None), (f"x0s[{k}]", f"xd0s[{k}]"))
    outputs = _batch_outputs(model, outputs, items, parameters)
    check_lanes(lanes, none_allowed=True)
    if any(p is not None for p in prescriptions):
        if lanes not in (None, 1):
            raise ValueError(f"simulate_batch: prescribed runs are integrated one at a time: lanes must be "
                             f"None or 1, got {lanes!r}")
        outcomes = _prescribed_batch(model, parameters, torques, y0, options, prescriptions, threads, "return",
                                     outputs)
    else:
        outcomes = _batch(model, parameters, torques, y0, options, threads, "return", named_runs=n > 1,
                          lanes=_lane_count(model, lanes), outputs=outputs)
    _warn_spin_rates(model, items, parameters, outcomes)
    failed = next((o for o in outcomes if isinstance(o, SimulationError)), None)
    if failed is not None and on_failure == "raise":
        raise failed
    return outcomes


def _warn_spin_rates(model, items, parameters, outcomes):
    """One RuntimeWarning for the runs whose joints turned faster than a carried link's first bending
    frequency without geometric stiffening (:func:`flexarm.prescribed.spin_rate_warning`), judged as
    ``simulate`` judges one run: a result's joint rates, a failed run's prescribed joints' only. A run
    given as a parameter array other than the model's own is not judged (its robot, hence its
    frequencies, is unknown)."""
    own = model.parameters
    flagged = []
    for k, (item, row, outcome) in enumerate(zip(items, parameters, outcomes)):
        robot = item if isinstance(item, Robot) else model.robot if (row == own).all() else None
        if robot is None:
            continue
        failed = isinstance(outcome, SimulationError)
        run = outcome.partial if failed else outcome
        message = sampled_spin_rate_warning(model, run.qd, run.prescribed_joints if failed else None, robot)
        if message:
            flagged.append((k, message))
    if flagged:
        k, message = flagged[0]
        more = f" (and {len(flagged) - 1} more of the {len(items)} runs)" if len(flagged) > 1 else ""
        warnings.warn(f"simulate_batch: run {k}{more}: {message}", RuntimeWarning, stacklevel=3)


def run(model, torque, y0, options, prescription=None, outputs=None):
    """One compiled run from the state `y0` (2 ndof,) with checked `options`
    (:func:`flexarm.integration.check_options` for "compiled"), the joints of `prescription`
    (a :class:`flexarm.prescribed.Prescription`, or None) following their profiles and the samples
    carrying `outputs` (as in :func:`simulate_compiled`): its SimulationResult."""
    torques = _torques([torque], 1, model)
    outputs = COutputs.of(model, outputs)
    if prescription is not None:
        return _prescribed_run(model, torques[0], y0, options, prescription, outputs=outputs)
    return _batch(model, model.parameters[None, :], torques, y0[None, :], options, 1, "raise",
                  named_runs=False, outputs=outputs)[0]


def _batch_outputs(model, outputs, items, parameters):
    """The outputs of a batch (see :func:`simulate_batch`): a COutputs every run takes, or with
    accelerometer points or strain gauges, whose data are mode shapes, and runs of other parameters
    than the model's, a RunOutputs of each run's own (its Robot's); None for none."""
    shared = COutputs.of(model, outputs)
    if shared is None or not (shared.spec.accelerometers or shared.spec.gauges) \
            or (parameters == model.parameters).all():
        return shared
    if "outputs_per_run" not in dict(model.ffi.typeof(f"{model.c_prefix}sim_options").fields):
        raise ValueError("outputs: this model's extension was built before each run of a batch could have "
                         "its own points and gauges; rebuild it")
    runs = []
    for k, (item, row) in enumerate(zip(items, parameters)):
        where = f"robots_or_parameter_arrays[{k}]"
        if (row == model.parameters).all():
            runs.append(shared)
        elif isinstance(item, Robot):
            try:
                runs.append(COutputs(model.with_parameters(item), shared.spec))
            except ValueError as error:
                raise type(error)(f"{where}: outputs: {error}") from None
        else:
            raise ValueError(f"{where}: outputs: accelerometer points and strain gauges take the mode shapes of "
                             "each run's robot, and this run is a parameter array other than the model's, "
                             "which does not carry them; give the run as a Robot, or carry kinematics kinds "
                             "only")
    return RunOutputs(runs)


class COutputs:
    """The C struct ``<prefix>sample_outputs`` of a SampleOutputs spec, the arrays it points to, and
    the named channels of the values it adds to the rows; the mode shapes of the points and gauges
    are those of ``model``'s robot."""

    def __init__(self, model, spec):
        self.model, self.spec = model, spec
        self.strain_gauges = StrainGauges(model, spec.gauges) if spec.gauges else None
        self.columns = output_columns(model, spec, self.strain_gauges)
        self.struct = model.ffi.new(f"{model.c_prefix}sample_outputs *")
        self.struct.kinds = sum(int(model.c_symbol(KIND_FLAGS[k])) for k in spec.kinematics)
        self.points = np.ascontiguousarray([a.record(model) for a in spec.accelerometers], dtype=float)
        self.gauges = np.ascontiguousarray(np.zeros((0, model.ndof)) if self.strain_gauges is None
                                           else self.strain_gauges.matrix)
        self.struct.n_points, self.struct.n_gauges = len(self.points), len(self.gauges)
        if len(self.points):
            self.struct.points = model.ffi.from_buffer("double[]", self.points)
        if len(self.gauges):
            self.struct.gauges = model.ffi.from_buffer("double[]", self.gauges)
        self.width = int(model.c_symbol("sample_output_width")(self.struct))
        assert self.width == len(self.columns), "the C rows' outputs and output_columns disagree"

    @classmethod
    def of(cls, model, outputs):
        """The COutputs of `outputs` (see :func:`simulate_compiled`), None for none."""
        spec = sample_outputs(outputs)
        return None if spec is None else cls(model, spec)

    def channels(self, rows, partial):
        """The named channels of written rows (n, SAMPLE_WIDTH + width), the SimulationResult of their
        state columns `partial`."""
        return channels_of_values(self.model, self.spec, rows[:, rows.shape[1] - self.width:], partial,
                                  self.strain_gauges)

    def of_run(self, k):
        """Run k's outputs: these, for every run."""
        return self


class RunOutputs:
    """Each run's COutputs, for a batch whose runs' points and gauges have other mode shapes: the C
    integrator reads one ``sample_outputs`` struct per run (``sim_options.outputs_per_run``)."""

    def __init__(self, runs):
        self.runs = tuple(runs)
        self.spec, self.width = self.runs[0].spec, self.runs[0].width

    def of_run(self, k):
        """Run k's COutputs."""
        return self.runs[k]


def _row_width(model, outputs):
    """Doubles per sample row: SAMPLE_WIDTH and the outputs'."""
    return int(model.c_symbol("SAMPLE_WIDTH")) + (0 if outputs is None else outputs.width)


def _prescriptions(model, prescribed, torques):
    """Each run's checked Prescription (None: no prescribed joint), list of length N."""
    n = len(torques)
    shared = prescribed is None or isinstance(prescribed, dict)
    items = [prescribed] * n if shared else list(prescribed)
    if len(items) != n:
        raise ValueError(f"prescribed: expected one dict {{joint number: profile}} for every run, or {n}, "
                         f"got {len(items)}")
    checked = []
    for k, (item, torque) in enumerate(zip(items, torques)):
        try:
            checked.append(check_prescription(model, item, torque, "compiled"))
        except (TypeError, ValueError) as error:
            if shared:
                raise
            raise type(error)(str(error).replace("prescribed", f"prescribed[{k}]", 1)) from None
    return checked


def _prescribed_batch(model, parameters, torques, y0, options, prescriptions, threads, on_failure, outputs=None):
    """The runs of a batch with prescribed joints, each by :func:`_prescribed_run` (a run without any
    by the plain integrator), spread over `threads` threads."""
    named = len(parameters) > 1

    def one(k):
        own = None if outputs is None else outputs.of_run(k)
        if prescriptions[k] is None:
            return _batch(model, parameters[k:k + 1], torques[k:k + 1], y0[k:k + 1], options, 1,
                          on_failure, named_runs=False, outputs=own)[0]
        return _prescribed_run(model, torques[k], y0[k], options, prescriptions[k], parameters[k],
                               k if named else None, on_failure, own)
    if threads == 1 or len(parameters) == 1:
        return [one(k) for k in range(len(parameters))]
    with ThreadPoolExecutor(max_workers=min(threads, len(parameters))) as pool:
        return list(pool.map(one, range(len(parameters))))


def _prescribed_run(model, torque, y0, options, prescription, parameters=None, index=None, on_failure="raise",
                    outputs=None):
    """One run of ``<prefix>simulate_prescribed``: the free joints under `torque`, the prescribed ones
    along their built-in profiles; with the model's parameters unless `parameters` are given, and
    `index` naming the run of a batch in its error."""
    ffi, pointer = model.ffi, model.ffi.from_buffer
    c_options = _COptions(model, options, outputs)
    offsets, times, values, zoh = _knot_arrays([torque if isinstance(torque, TorqueTable) else None],
                                               model.n_links)
    controls = _CControls(model, [torque])
    control = ffi.NULL if controls.array[0].kind == model.c_symbol("CONTROL_NONE") else controls.array
    joints = CPrescribed(model, prescription)
    samples = np.zeros((len(options.times), _row_width(model, outputs)))
    report = ffi.new(f"{model.c_prefix}sim_report *")
    rtol, atol = (_per_component(value, len(y0)) for value in (options.rtol, options.atol))
    parameters = np.ascontiguousarray(model.parameters if parameters is None else parameters, dtype=float)
    y0 = np.ascontiguousarray(y0, dtype=float)
    model.c_symbol("simulate_prescribed")(
        pointer("double[]", parameters), pointer("double[]", y0), int(offsets[1]), pointer("double[]", times),
        pointer("double[]", values), int(zoh[0]), control, len(prescription.joints), joints.array,
        pointer("double[]", rtol), pointer("double[]", atol), c_options.struct, pointer("double[]", samples),
        report)
    return _outcome(model, index, report[0], samples, options, on_failure, prescription.joints, outputs)


class CPrescribed:
    """The C structs ``<prefix>prescribed_joint[n]`` of a prescription's built-in profiles, and the
    arrays they point to."""

    def __init__(self, model, prescription):
        symbol, self._keep = model.c_symbol, []
        self.array = model.ffi.new(f"{model.c_prefix}prescribed_joint[]", len(prescription.joints))
        for struct, joint, profile in zip(self.array, prescription.joints, prescription.profiles):
            struct.joint = joint - 1
            if profile.kind == SPIN_UP:
                struct.kind = symbol("PRESCRIBED_SPIN_UP")
                struct.omega, struct.ramp_time = profile.omega, profile.ramp_time
                continue
            struct.kind = symbol("PRESCRIBED_PIECES")
            struct.n_breaks = len(profile.breaks)
            for name, array in (("breaks", profile.breaks), ("coefficients", profile.coefficients)):
                array = np.ascontiguousarray(array, dtype=float)
                self._keep.append(array)
                setattr(struct, name, model.ffi.from_buffer("double[]", array))


def control_torque(model, controller, t, x, xd):
    """The torques of `controller` at time `t` [s] and state (`x`, `xd`) as the compiled integrator
    applies them (the C entry point ``<prefix>control_torque``): to compare the law in C with
    ``controller(t, x, xd)``, its Python twin.

    Returns
    -------
    ndarray, shape (n_links,) [N m]

    Raises
    ------
    TorqueEvaluationError
        When a user's law returns non-zero.
    """
    controls = _CControls(model, _torques([controller], 1, model, controllers_only=True))
    x, xd = (np.ascontiguousarray(v, dtype=float) for v in (x, xd))
    if x.shape != (model.ndof,) or xd.shape != (model.ndof,):
        raise ValueError(f"x and xd must have shape ({model.ndof},), got {x.shape} and {xd.shape}")
    tau = np.empty(model.n_links)
    pointer = model.ffi.from_buffer
    status = model.c_symbol("control_torque")(controls.array, float(t), pointer("double[]", x),
                                              pointer("double[]", xd), pointer("double[]", tau))
    if status:
        raise TorqueEvaluationError(law_failure(status))
    return tau


LANES_MAX_NDOF = 32
"""``lanes=None`` integrates a batch in lanes only for models of at most this many coordinates. The
lanes assemble I and factor it, also where ``accel`` uses the articulated solve (long arms), and
that costs O(n^3): in ``benchmarks/lanes_long_arms.py`` 8 runs of the default arm with 8 links x 3
modes (32 coordinates) take the same CPU time in 4 lanes as alone, with 10 links (40) 1.29x as long."""


def _lane_count(model, lanes):
    """The number of lanes of a batch (`lanes` checked by :func:`flexarm.model.check_lanes`): `lanes`,
    or None: the CPU's widest, or 1 for a model of more than :data:`LANES_MAX_NDOF` coordinates or an
    extension that predates the ensembles."""
    if not hasattr(model.lib, model.c_prefix + "lane_width"):
        if lanes not in (None, 1):
            raise ValueError(f"lanes = {lanes}: this model's extension was built without the ensemble "
                             f"integrator; rebuild it")
        return 1
    if lanes is None:
        return 1 if model.ndof > LANES_MAX_NDOF else int(model.c_symbol("lane_width")())
    return lanes


def _batch(model, parameters, torques, y0, options, threads, on_failure, named_runs, lanes=1, outputs=None):
    """Run the batch in C, in groups of `lanes` runs; each run's SimulationResult or SimulationError."""
    n = len(parameters)
    order = _group_order(parameters, torques, y0) if lanes > 1 else np.arange(n)
    parameters, y0, torques = parameters[order], y0[order], [torques[k] for k in order]
    c_options = _COptions(model, options, outputs, order)
    knots = _knot_arrays([t if isinstance(t, TorqueTable) else None for t in torques], model.n_links)
    controls = _CControls(model, torques)
    samples = np.zeros((n, len(options.times), _row_width(model, outputs)))
    reports = model.ffi.new(f"{model.c_prefix}sim_report[]", n)
    rtol, atol = (_per_component(value, y0.shape[1]) for value in (options.rtol, options.atol))
    _run_slices(model, (parameters, y0, *knots, rtol, atol, samples), controls.array, c_options,
                reports, min(threads, n), lanes)
    position = np.argsort(order)
    return [_outcome(model, s if named_runs else None, reports[position[s]], samples[position[s]], options,
                     on_failure, outputs=None if outputs is None else outputs.of_run(s)) for s in range(n)]


def _group_order(parameters, torques, y0):
    """The order in which the runs of a batch fill the lanes: runs whose torques share their knot
    (break) times together, and among them by parameters, then initial state (lexicographically),
    so that the runs of a group are alike and so are their steps (the paper's batch with the motor
    mass over ±20 %: DOP853's groups take 10 % more steps than the runs alone in a random order,
    within 1 % of theirs in this one)."""
    def key(k):
        torque = torques[k]
        times = torque.times if isinstance(torque, TorqueTable) else torque.breaks
        return isinstance(torque, TorqueTable), np.asarray(times, dtype=float).tobytes(), tuple(parameters[k]), \
            tuple(y0[k])
    return np.array(sorted(range(len(parameters)), key=key), dtype=int)


class _COptions:
    """The C options struct of a batch (``<prefix>sim_options``) and the sample times and outputs it
    points to: with a RunOutputs, an array of the runs' structs in the batch's `order` (the runs'
    indices in their C order)."""

    def __init__(self, model, options, outputs=None, order=None):
        self.model, self.times = model, np.ascontiguousarray(options.times, dtype=float)
        self.outputs = outputs          # kept alive with the struct that points to it
        self.per_run, self.slices = None, {}
        struct = model.ffi.new(f"{model.c_prefix}sim_options *")
        struct.method = model.c_symbol(options.method.compiled)
        struct.n_samples = len(self.times)
        struct.sample_times = model.ffi.from_buffer("double[]", self.times)
        struct.t_end = options.t_final
        struct.h = options.h or 0.0
        struct.max_step = np.inf if options.max_step is None else options.max_step
        struct.min_step = options.min_step or 0.0
        struct.max_steps = options.max_steps
        struct.step_control = model.c_symbol(STEP_CONTROLS[options.step_control or "pi"])  # RK4: unused
        if isinstance(outputs, RunOutputs):
            self.per_run = model.ffi.new(f"{model.c_prefix}sample_outputs[]", len(order))
            for slot, k in enumerate(order):
                self.per_run[slot] = outputs.of_run(k).struct[0]
            struct.outputs, struct.outputs_per_run = self.per_run, 1
        else:
            struct.outputs = model.ffi.NULL if outputs is None else outputs.struct
        self.struct = struct

    def from_run(self, start):
        """The options of the runs start.. of the batch (with per-run outputs, a copy pointing to run
        start's), kept alive with this object."""
        if self.per_run is None or start == 0:
            return self.struct
        if start not in self.slices:
            own = self.model.ffi.new(f"{self.model.c_prefix}sim_options *", self.struct[0])
            own.outputs = self.per_run + start
            self.slices[start] = own
        return self.slices[start]


class _CControls:
    """The C controller structs of a batch (``<prefix>controller[N]``), one per run (kind CONTROL_NONE
    for a run under a table), and the arrays they point to."""

    def __init__(self, model, torques):
        self._model, self._keep = model, []
        self.array = model.ffi.new(f"{model.c_prefix}controller[]", len(torques))
        for struct, torque in zip(self.array, torques):
            struct.kind = model.c_symbol("CONTROL_NONE")
            if isinstance(torque, Controller):
                self._fill(struct, torque)

    def _fill(self, struct, controller):
        symbol = self._model.c_symbol
        struct.n_breaks = len(controller.breaks)
        struct.breaks = self._doubles(controller.breaks)
        struct.tau_max = self._doubles(controller.tau_max)
        if isinstance(controller, UserLaw):
            struct.kind = symbol("CONTROL_USER")
            struct.law, struct.user = controller.function, controller.user
            return
        struct.kind = symbol("CONTROL_LINEAR")
        struct.gain = self._doubles(controller.gain)
        struct.coefficients = self._doubles(controller.reference.coefficients)
        struct.feedforward = symbol(FEEDFORWARDS[controller.feedforward])
        if controller.feedforward_parameters is not None:
            struct.feedforward_p = self._doubles(controller.feedforward_parameters)

    def _doubles(self, array):
        """A C pointer to the doubles of `array`, kept alive with this object."""
        array = np.ascontiguousarray(array, dtype=float)
        pointer = self._model.ffi.from_buffer("double[]", array)
        self._keep += [array, pointer]
        return pointer


def _run_slices(model, arrays, controls, c_options, reports, threads, lanes=1):
    """Run the batch as `threads` contiguous slices, each by one C call in its own thread; the
    slices start at multiples of `lanes`, so that only the last one has a short group."""
    n = len(arrays[0])
    bounds = np.minimum(lanes * np.linspace(0, -(-n // lanes), threads + 1).astype(int), n)
    if threads == 1:                    # starting a thread costs more than a short simulation
        _run_slice(model, 0, n, arrays, controls, c_options.struct, reports, lanes)
        return
    structs = [c_options.from_run(int(a)) for a in bounds[:-1]]
    with ThreadPoolExecutor(max_workers=threads) as pool:
        list(pool.map(lambda a, b, s: _run_slice(model, a, b, arrays, controls, s, reports, lanes),
                      bounds[:-1], bounds[1:], structs))


def _run_slice(model, start, stop, arrays, controls, c_options, reports, lanes=1):
    """Run the simulations start .. stop-1 of the batch in one C call (the GIL is released), in
    groups of `lanes` (1: one by one)."""
    parameters, y0, offsets, knot_times, knot_values, zoh, rtol, atol, samples = arrays
    ffi = model.ffi

    def ptr(rows, row):                 # the first double of rows[row], for a C array of rows
        return ffi.from_buffer("double[]", rows) + row * rows[0].size
    if stop <= start:
        return
    model.c_symbol("simulate_batch" if lanes == 1 else f"simulate_batch_w{lanes}")(
        int(stop - start), ptr(parameters, start), ptr(y0, start),
        ffi.from_buffer("int[]", offsets) + start, ffi.from_buffer("double[]", knot_times),
        ffi.from_buffer("double[]", knot_values), ffi.from_buffer("int[]", zoh) + start,
        controls + start, ffi.from_buffer("double[]", rtol), ffi.from_buffer("double[]", atol),
        c_options, ptr(samples, start), reports + start)


def _outcome(model, index, report, rows, options, on_failure, prescribed_joints=(), outputs=None):
    """The SimulationResult of run `index` (None: a run alone), with the channels of `outputs`, or its
    SimulationError (raised or returned)."""
    stats = SolverStats(int(report.n_steps), int(report.n_rejected), int(report.n_evaluations))
    written = rows[:report.n_written]
    partial = result(model, options.times[:report.n_written], written, stats, prescribed_joints)
    if outputs is not None:
        partial = partial.with_channels(outputs.channels(written, partial))
    if report.status == model.c_symbol("SIM_OK"):
        return partial
    error = simulation_error(model, report.t, list(report.y), _reason(model, report, options), partial,
                             run=index)
    if on_failure == "raise":
        raise error
    return error


def _reason(model, report, options):
    """Why a run failed, from its report's status."""
    status, name = report.status, options.method.name
    if options.method.fixed_step and report.n_steps > 0 and status in (
            model.c_symbol("SIM_NOT_POSITIVE_DEFINITE"), model.c_symbol("SIM_NOT_FINITE")):
        blame = _fixed_step_blame(model, options.h)
        if blame:
            return blame
    if status == model.c_symbol("SIM_NOT_POSITIVE_DEFINITE"):
        row = model.coordinates[report.pivot - 1]
        return (f"the model could not be evaluated: inertia matrix not positive definite or not "
                f"finite (pivot {report.pivot}, row {row})")
    if status == model.c_symbol("SIM_NOT_FINITE"):
        return "the acceleration or the state became non-finite"
    if status == model.c_symbol("SIM_STEP_TOO_SMALL"):
        return (f"the {name} step size fell below the minimum max(min_step = {options.min_step!r} s, "
                f"10 ulp(t)) after {report.n_steps} steps")
    if status == model.c_symbol("SIM_TOO_MANY_STEPS"):
        return f"max_steps = {options.max_steps} steps did not reach t = {options.t_final!r} s"
    if status == model.c_symbol("SIM_CONTROL_FAILED"):
        return law_failure(report.control_status)
    if status == model.c_symbol("SIM_INVALID_INPUT"):
        return f"the compiled integrator rejected its input: {model.ffi.string(report.invalid).decode()}"
    if status == model.c_symbol("SIM_PRESCRIBED_TORQUE"):
        return (f"prescribed: joint {report.pivot} is prescribed and also has a torque (tau{report.pivot} "
                f"of the controller is not zero); its torque is the output, give it 0")
    raise AssertionError(f"unknown status {status} of the compiled integrator")


def _fixed_step_blame(model, h):
    """Why a fixed-step run that diverged probably did: its step h above RK4's stability limit of the
    fastest mode of the linearisation at rest, when that limit is below 2 h or cannot be estimated
    (the estimate holds at rest only, so a step somewhat below it is still suspect); else None."""
    rate = _fastest_rate_at_rest(model)
    if rate is not None and RK4_STABILITY / rate > 2 * h:
        return None
    mode = "" if rate is None else (f" ({rate / (2 * np.pi):.4g} Hz at rest: RK4 is stable for h below "
                                    f"about {RK4_STABILITY / rate:.2g} s)")
    return (f"RK4 diverged with the fixed step h = {h!r} s: the step is probably above the stability "
            f"limit of the fastest mode{mode}; use a smaller h or an adaptive method (RK45, DOP853)")


def _fastest_rate_at_rest(model):
    """The largest |eigenvalue| [rad/s] of the linearisation of y' = f(y) at rest without torques, by
    forward differences of one accel batch; None when the model cannot be evaluated there."""
    n = model.ndof
    step = np.sqrt(np.finfo(float).eps)
    states = np.vstack([np.zeros(2 * n), step * np.eye(2 * n)])
    try:
        accelerations = model.accel_batch(states[:, :n], states[:, n:], np.zeros((2 * n + 1, model.n_links)))
    except ValueError:
        return None
    jacobian = np.zeros((2 * n, 2 * n))
    jacobian[:n, n:] = np.eye(n)
    jacobian[n:] = ((accelerations[1:] - accelerations[0]) / step).T
    rates = np.abs(np.linalg.eigvals(jacobian))
    return float(rates.max()) if np.isfinite(rates).all() and rates.max() > 0 else None


def _per_component(tolerance, n_state):
    """A tolerance as a C array of shape (n_state,); zeros for RK4's (unused) None."""
    value = 0.0 if tolerance is None else tolerance
    return np.ascontiguousarray(np.broadcast_to(np.asarray(value, dtype=float), (n_state,)))


def _robot_parameters(model, robot, where):
    """The parameter array of one run's robot; a robot whose modes cannot be solved names its run."""
    try:
        require_robot(robot, where)
    except RobotDescriptionError as error:
        raise RobotDescriptionError(f"{where}: {error}") from error
    return parameter_values(robot, model.structure)


def _runs(robots_or_parameter_arrays):
    """The batch's runs as a list; one Robot, one parameter array or a number is refused by name (a
    single array would otherwise be taken for runs of one number each)."""
    value = robots_or_parameter_arrays
    if isinstance(value, (Robot, str, bytes)) or not hasattr(value, "__iter__") \
            or not isinstance(value, (list, tuple)) and np.ndim(value) == 1:   # (a list may mix Robots and arrays)
        raise TypeError(f"robots_or_parameter_arrays: expected a sequence with one Robot or parameter array "
                        f"per run, got {describe(value)}; for one run, pass [it]")
    return list(value)


def _parameter_rows(model, items):
    """Each run's parameter array, ndarray shape (N, n_params); a non-finite entry is named."""
    names, rows = model.parameter_names, []
    for k, item in enumerate(items):
        where = f"robots_or_parameter_arrays[{k}]"
        row = _robot_parameters(model, item, where) if isinstance(item, Robot) else \
            real_array(item, where, "a Robot or a parameter array")
        if row.shape != (len(names),):
            raise ValueError(f"{where}: expected a Robot or a parameter array of shape ({len(names)},) "
                             f"(layout model.parameter_names), got shape {row.shape}")
        bad = np.flatnonzero(~np.isfinite(row))
        if bad.size:
            listed = ", ".join(f"{names[j]} = {row[j]}" for j in bad[:8])
            more = f" and {bad.size - 8} more" if bad.size > 8 else ""
            raise ValueError(f"{where}: the parameters must be finite; not finite: {listed}{more}")
        rows.append(row)
    if not rows:
        raise ValueError("robots_or_parameter_arrays: the batch is empty")
    return np.ascontiguousarray(rows, dtype=float)


def _torques(torques, n, model, controllers_only=False):
    """Each run's TorqueTable or Controller, checked: list of length N."""
    single = isinstance(torques, (TorqueTable, Controller))
    items = [torques] * n if single else list(torques)
    if len(items) != n:
        raise ValueError(f"torques: expected one TorqueTable or controller, or {n}, got {len(items)}")
    for k, item in enumerate(items):
        where = "torque" if n == 1 else f"torques[{k}]"
        if isinstance(item, Controller):
            try:
                item.check_model(model)
            except ValueError as error:
                raise ValueError(f"{where}: {error}") from None
            continue
        if controllers_only or not isinstance(item, TorqueTable):
            needed = "a controller" if controllers_only else "a TorqueTable (e.g. bang_bang or " \
                "constant_torque) or a controller"
            raise TypeError(f"{where}: the compiled integrator needs {needed} of flexarm.control (pd, "
                            f"state_feedback, c_law); a {type(item).__name__} cannot run in C")
        if item.n_links != model.n_links:
            raise ValueError(f"{where}: gives {item.n_links} joint torques, the model has "
                             f"{model.n_links} joints")
        if item.times[0] > 0.0:
            raise ValueError(f"{where}: starts at t = {float(item.times[0])!r} s; it must be "
                             f"defined from t = 0 (first time <= 0)")
    return items


def _knot_arrays(tables, n_links):
    """Concatenated tables (None: a controller's run, no knots): offsets (N+1,) int32, times (K,),
    values (K, n_links), zoh (N,) int32."""
    present = [table for table in tables if table is not None]
    offsets = np.cumsum([0] + [0 if table is None else len(table.times) for table in tables]).astype(np.int32)
    times = np.concatenate([np.zeros(0)] + [table.times for table in present])
    values = np.ascontiguousarray(np.concatenate([np.zeros((0, n_links))] + [table.values for table in present]))
    zoh = np.array([table is not None and table.interpolation == "zoh" for table in tables], dtype=np.int32)
    return offsets, times, values, zoh


def _initial_states(model, x0s, xd0s, n):
    """Each run's checked ``[x0, xd0]``, ndarray shape (N, 2 ndof)."""
    columns = []
    for name, value in (("x0s", x0s), ("xd0s", xd0s)):
        shared = value is None or np.ndim(value) == 1
        if not shared and len(value) != n:
            raise ValueError(f"{name}: expected None, one array of shape ({model.ndof},) or {n} of "
                             f"them, got {len(value)}")
        columns.append([value] * n if shared else list(value))
    return np.array([initial_state(model, x0, xd0) for x0, xd0 in zip(*columns)])


def _thread_count(threads, on_failure):
    """The number of threads, checked; also checks `on_failure`."""
    if on_failure not in ("raise", "return"):
        raise ValueError(f"on_failure must be 'raise' or 'return', got {on_failure!r}")
    return positive_integer((os.cpu_count() or 1) if threads is None else threads, "threads")
