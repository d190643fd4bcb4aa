"""The compiled integrator: the "integrate" stage run entirely in C.

In: a built model (its extension carries the integrator of ``templates/integrator.c.tmpl``), a
:class:`~flexarm.torques.TorqueTable` (or many: one per run of a batch) and the integration options.
Out: a :class:`~flexarm.results.SimulationResult` sampled at exactly the output rate, like
:func:`flexarm.simulate`'s, or a list of them for a batch. The C code loops over the steps, evaluates
the table, the accelerations, the energies and the end effector, and writes the sample rows; this
module checks the inputs, lays them out as flat arrays, splits a batch over threads (cffi releases the
GIL during a C call) and turns a failure status into a :class:`~flexarm.simulate.SimulationError`
carrying the time, the state and the samples written before it. Methods (:data:`METHODS`): "dop853"
(the default), the Dormand–Prince 8(5,3) pair with scipy's DOP853 error norm and 7th-order dense
output; "dopri5", the Dormand–Prince 5(4) pair with scipy's RK45 error norm and 4th-order dense
output; and "rk4", the classical Runge–Kutta method with steps of at most ``h``. The pairs' step
sizes follow Gustafsson's PI controller by default (``step_control="pi"``): on the paper's arm
scipy's controller rejects a fifth of DOP853's steps at the edge of the stability region, the PI
controller almost none, for fewer accelerations and a smaller error at the same tolerance;
``step_control="scipy"`` takes solve_ivp's steps (scipy's controller and initial step). Every step
lies between two knots of the torque table, so neither a jump nor a kink of the table is stepped
over.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .parameters import parameter_values
from .results import SimulationResult, SolverStats
from .robot import Robot
from .simulate import SimulationError, _Failure, _failure_message, _initial_state, output_times
from .torques import TorqueTable

METHODS = {"dopri5": "SIM_DOPRI5", "dop853": "SIM_DOP853", "rk4": "SIM_RK4"}
"""The compiled methods by name, and the C constant selecting each."""

STEP_CONTROLS = {"pi": "SIM_CONTROL_PI", "scipy": "SIM_CONTROL_SCIPY"}
"""Step-size controllers of "dop853" and "dopri5" by name, and the C constant selecting each."""

MAX_STEPS = 10_000_000
"""Default limit on the number of steps of one run."""


def simulate_compiled(model, torque_table, t_final, *, x0=None, xd0=None, method="dop853", rtol=1e-8,
                      atol=1e-10, h=None, max_step=np.inf, min_step=0.0, max_steps=MAX_STEPS,
                      output_rate=200.0, step_control="pi"):
    """Integrate the forward dynamics of `model` in C from t = 0 to `t_final`.

    Parameters
    ----------
    model : Model
        A model built by :func:`flexarm.build` (its extension holds the integrator).
    torque_table : TorqueTable
        Joint torques [N m], linear or zero-order hold, held after the last sample; its first time
        must be <= 0. Callables cannot run in C.
    t_final : float
        Final time [s], > 0.
    x0, xd0 : array-like, shape (ndof,), optional
        Initial coordinates and rates; rest (zeros) by default.
    method : {"dop853", "dopri5", "rk4"}
        "dop853" needs about 40 % fewer accelerations than "dopri5" at rtol 1e-8 (60 % at 1e-10).
    rtol, atol : float or array-like, shape (2 ndof,)
        "dop853", "dopri5": tolerances of the local error, as in solve_ivp. Not used by "rk4".
    h : float, optional
        "rk4" only, and required there: the largest step [s]. Steps are equal between consecutive
        output times and table knots and land on them.
    max_step, min_step : float
        "dop853", "dopri5": largest step [s]; a step below ``max(min_step, 10 ulp(t))`` is a failure.
    max_steps : int
        A run that needs more steps fails.
    output_rate : float
        Output samples per second [Hz]: results at t = k / output_rate, k = 0, 1, ...
    step_control : {"pi", "scipy"}
        "dop853", "dopri5": Gustafsson's PI step-size controller (exponents 0.7/k and 0.4/k of the
        error norms of this step and the last accepted one, k = order of the estimate + 1), or
        scipy's controller (exponent 1/k of this step's norm alone: solve_ivp's steps).

    Returns
    -------
    SimulationResult
        With ``stats``: accepted and rejected steps, accelerations evaluated.

    Raises
    ------
    SimulationError
        I(x) not positive definite, a non-finite acceleration or state, a step below the minimum or
        too many steps; it carries the time, the state and the partial result.
    """
    y0 = _initial_state(model, x0, xd0)[None, :]
    n = model.ndof
    return simulate_batch(model, [model.parameters], [torque_table], t_final, x0s=y0[:, :n], xd0s=y0[:, n:],
                          method=method, rtol=rtol, atol=atol, h=h, max_step=max_step,
                          min_step=min_step, max_steps=max_steps, output_rate=output_rate,
                          step_control=step_control, threads=1)[0]


def simulate_batch(model, robots_or_parameter_arrays, torque_tables, t_final, *, x0s=None, xd0s=None,
                   method="dop853", rtol=1e-8, atol=1e-10, h=None, max_step=np.inf, min_step=0.0,
                   max_steps=MAX_STEPS, output_rate=200.0, step_control="pi", threads=None,
                   on_failure="raise"):
    """Many compiled simulations of one model's code, each with its own parameters, start and torques.

    Parameters
    ----------
    model : Model
        The compiled model; each run may load other physical parameters of its structure.
    robots_or_parameter_arrays : sequence of (Robot or array-like, shape (n_params,)), length N
        Each run's physical parameters: a Robot of the model's structure, or a parameter array in
        the layout ``model.parameter_names`` (e.g. ``model.parameters`` modified).
    torque_tables : TorqueTable or sequence of TorqueTable, length N
        One table for every run, or each run's own.
    t_final : float
        Final time of every run [s].
    x0s, xd0s : None, array-like shape (ndof,), or sequence of N of them
        Initial coordinates and rates of every run, or of each; rest by default.
    method, rtol, atol, h, max_step, min_step, max_steps, output_rate, step_control
        As in :func:`simulate_compiled`, shared by every run.
    threads : int, optional
        The batch is split into this many contiguous slices, each run by one C call in its own
        thread; default ``os.cpu_count()``.
    on_failure : {"raise", "return"}
        "raise": a failed run raises its SimulationError (the message names the run); "return":
        the list holds the SimulationError (with its partial result) in place of that run's result.

    Returns
    -------
    list of SimulationResult (or SimulationError with ``on_failure="return"``), length N
    """
    parameters = _parameter_rows(model, robots_or_parameter_arrays)
    n = len(parameters)
    tables = _tables(torque_tables, n, model.n_links)
    y0 = _initial_states(model, x0s, xd0s, n)
    times = _check_options(t_final, method, h, max_step, min_step, max_steps, output_rate, step_control)
    rtol, atol = _tolerances(rtol, atol, 2 * model.ndof)
    threads = _thread_count(threads, on_failure)
    options = _options(model, method, times, t_final, h, max_step, min_step, max_steps, output_rate,
                       step_control)
    knots = _knot_arrays(tables)
    width = model.c_symbol("SAMPLE_WIDTH")
    samples = np.zeros((n, len(times), width))
    reports = model.ffi.new(f"{model.c_prefix}sim_report[]", n)
    _run_slices(model, (parameters, y0, *knots, rtol, atol, samples), options, reports,
                min(threads, n))
    return [_outcome(model, s, n, reports[s], times, samples[s], options, on_failure)
            for s in range(n)]


def _run_slices(model, arrays, options, reports, threads):
    """Run the batch as `threads` contiguous slices, each by one C call in its own thread."""
    bounds = np.linspace(0, len(arrays[0]), threads + 1).astype(int)
    if threads == 1:                    # starting a thread costs more than a short simulation
        _run_slice(model, 0, bounds[1], arrays, options, reports)
        return
    with ThreadPoolExecutor(max_workers=threads) as pool:
        list(pool.map(lambda a, b: _run_slice(model, a, b, arrays, options, reports),
                      bounds[:-1], bounds[1:]))


def _run_slice(model, start, stop, arrays, options, reports):
    """Run the simulations start .. stop-1 of the batch in one C call (the GIL is released)."""
    parameters, y0, offsets, knot_times, knot_values, zoh, rtol, atol, samples = arrays
    ffi = model.ffi

    def ptr(rows, row):                 # the first double of rows[row], for a C array of rows
        return ffi.from_buffer("double[]", rows) + row * rows[0].size
    model.c_symbol("simulate_batch")(
        int(stop - start), ptr(parameters, start), ptr(y0, start),
        ffi.from_buffer("int[]", offsets) + start, ffi.from_buffer("double[]", knot_times),
        ffi.from_buffer("double[]", knot_values), ffi.from_buffer("int[]", zoh) + start,
        ffi.from_buffer("double[]", rtol), ffi.from_buffer("double[]", atol), options,
        ptr(samples, start), reports + start)


def _outcome(model, index, n, report, times, rows, options, on_failure):
    """The SimulationResult of run `index`, or its SimulationError (raised or returned)."""
    stats = SolverStats(int(report.n_steps), int(report.n_rejected), int(report.n_evaluations))
    result = _result(model, times[:report.n_written], rows[:report.n_written], stats)
    if report.status == model.c_symbol("SIM_OK"):
        return result
    failure = _Failure(report.t, list(report.y), _reason(model, report, options))
    message = _failure_message(model, failure, result)
    error = SimulationError(message if n == 1 else f"run {index} of the batch: {message}", failure.t,
                            failure.y, result)
    if on_failure == "raise":
        raise error
    return error


def _reason(model, report, options):
    """Why a run failed, from its report's status."""
    status = report.status
    if status == model.c_symbol("SIM_NOT_POSITIVE_DEFINITE"):
        row = model.coordinates[report.pivot - 1]
        return (f"the model could not be evaluated: inertia matrix not positive definite or not "
                f"finite (pivot {report.pivot}, row {row})")
    if status == model.c_symbol("SIM_NOT_FINITE"):
        return "the acceleration or the state became non-finite"
    if status == model.c_symbol("SIM_STEP_TOO_SMALL"):
        method = next(name for name, constant in METHODS.items() if model.c_symbol(constant) == options.method)
        return (f"the {method} step size fell below the minimum max(min_step = {options.min_step!r} s, "
                f"10 ulp(t)) after {report.n_steps} steps")
    if status == model.c_symbol("SIM_TOO_MANY_STEPS"):
        return f"max_steps = {options.max_steps} steps did not reach t = {options.t_end!r} s"
    raise AssertionError(f"unknown status {status} of the compiled integrator")


def _result(model, t, rows, stats):
    """The SimulationResult of sample rows (N, SAMPLE_WIDTH): x, xd, tau, end effector, T, V."""
    n, links = model.ndof, model.n_links
    tau_end = 2 * n + links
    return SimulationResult(t, rows[:, :n], rows[:, n:2 * n], rows[:, 2 * n:tau_end],
                            rows[:, tau_end:tau_end + 3], rows[:, tau_end + 3], rows[:, tau_end + 4],
                            model.coordinates, model.coordinate_links, model.coordinate_families, stats)


def _options(model, method, times, t_final, h, max_step, min_step, max_steps, output_rate, step_control):
    """The C options struct of a run."""
    options = model.ffi.new(f"{model.c_prefix}sim_options *")
    options.method = model.c_symbol(METHODS[method])
    options.n_samples = len(times)
    options.output_rate = output_rate
    options.t_end = max(t_final, times[-1])
    options.h = h if method == "rk4" else 0.0
    options.max_step, options.min_step, options.max_steps = max_step, min_step, max_steps
    options.step_control = model.c_symbol(STEP_CONTROLS[step_control])
    return options


def _parameter_rows(model, items):
    """Each run's parameter array, ndarray shape (N, n_params)."""
    rows = []
    for k, item in enumerate(items):
        row = parameter_values(item, model.structure) if isinstance(item, Robot) else \
            np.asarray(item, dtype=float)
        if row.shape != (len(model.parameter_names),) or not np.isfinite(row).all():
            raise ValueError(f"robots_or_parameter_arrays[{k}]: expected a Robot or a finite parameter "
                             f"array of shape ({len(model.parameter_names)},), got shape {row.shape}")
        rows.append(row)
    if not rows:
        raise ValueError("robots_or_parameter_arrays: the batch is empty")
    return np.ascontiguousarray(rows, dtype=float)


def _tables(torque_tables, n, n_links):
    """Each run's TorqueTable, checked: list of length N."""
    tables = [torque_tables] * n if isinstance(torque_tables, TorqueTable) else list(torque_tables)
    if len(tables) != n:
        raise ValueError(f"torque_tables: expected one TorqueTable or {n}, got {len(tables)}")
    for k, table in enumerate(tables):
        where = "torque_table" if n == 1 else f"torque_tables[{k}]"
        if not isinstance(table, TorqueTable):
            raise TypeError(f"{where}: the compiled integrator needs a TorqueTable (e.g. bang_bang or "
                            f"constant_torque); a {type(table).__name__} cannot run in C")
        if table.n_links != n_links:
            raise ValueError(f"{where}: gives {table.n_links} joint torques, the model has {n_links} "
                             f"joints")
        if table.times[0] > 0.0:
            raise ValueError(f"{where}: starts at t = {float(table.times[0])!r} s; it must be "
                             f"defined from t = 0 (first time <= 0)")
    return tables


def _knot_arrays(tables):
    """Concatenated tables: offsets (N+1,) int32, times (K,), values (K, n_links), zoh (N,) int32."""
    offsets = np.cumsum([0] + [len(table.times) for table in tables]).astype(np.int32)
    times = np.concatenate([table.times for table in tables])
    values = np.ascontiguousarray(np.concatenate([table.values for table in tables]))
    zoh = np.array([table.interpolation == "zoh" for table in tables], dtype=np.int32)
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
    return np.array([_initial_state(model, x0, xd0) for x0, xd0 in zip(*columns)])


def _check_options(t_final, method, h, max_step, min_step, max_steps, output_rate, step_control):
    """Raise ValueError naming the first bad option; return the output times (N,) [s]."""
    for name, value in (("t_final", t_final), ("output_rate", output_rate)):
        if not (np.isscalar(value) and np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {tuple(METHODS)}, got {method!r}")
    if step_control not in STEP_CONTROLS:
        raise ValueError(f"step_control must be one of {tuple(STEP_CONTROLS)}, got {step_control!r}")
    if method == "rk4" and not (np.isscalar(h) and np.isfinite(h) and h > 0):
        raise ValueError(f"h must be a positive finite step [s] for method 'rk4', got {h!r}")
    if method != "rk4" and h is not None:
        raise ValueError(f"h is the step of method 'rk4'; {method!r} chooses its steps (got h={h!r})")
    if not (np.isscalar(min_step) and np.isfinite(min_step) and min_step >= 0):
        raise ValueError(f"min_step must be a finite number >= 0, got {min_step!r}")
    if not (np.isscalar(max_step) and max_step > min_step):
        raise ValueError(f"max_step must exceed min_step = {min_step!r} (inf for no limit), got "
                         f"{max_step!r}")
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    return output_times(t_final, output_rate)


def _tolerances(rtol, atol, n_state):
    """rtol and atol as arrays, shape (2 ndof,), checked like solve_ivp's."""
    arrays = []
    for name, value in (("rtol", rtol), ("atol", atol)):
        array = np.broadcast_to(np.asarray(value, dtype=float), (n_state,)) if np.ndim(value) == 0 \
            else np.asarray(value, dtype=float)
        if array.shape != (n_state,) or not np.isfinite(array).all():
            raise ValueError(f"{name} must be a finite number or an array of shape ({n_state},), "
                             f"got {value!r}")
        arrays.append(np.ascontiguousarray(array))
    if not (np.all(arrays[0] > 0) and np.all(arrays[1] >= 0)):
        raise ValueError(f"rtol must be positive and atol non-negative, got rtol={rtol!r}, "
                         f"atol={atol!r}")
    return arrays


def _thread_count(threads, on_failure):
    """The number of threads, checked; also checks `on_failure`."""
    if on_failure not in ("raise", "return"):
        raise ValueError(f"on_failure must be 'raise' or 'return', got {on_failure!r}")
    threads = (os.cpu_count() or 1) if threads is None else threads
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be a positive integer, got {threads!r}")
    return threads
