"""Parameter sweeps and Monte Carlo studies: many compiled runs of varied descriptions, on Dask.

In: a base robot, a torque (a :class:`~flexarm.torques.TorqueTable`, or a :class:`BangBang` or
:class:`PDMove` specification whose fields may be swept), the integration options, and the variables:
a grid (every combination of the listed values) and/or random samples (:class:`Uniform`,
:class:`Normal`, :class:`LogUniform`; with both, every grid point is run with the same samples). Out: a pandas
DataFrame, one row per run: ``run`` (0-based), ``chunk``, each variable by its path, the outputs asked
for (:data:`OUTPUTS`) and ``error`` (the run's SimulationError or RobotDescriptionError message, None
when it succeeded).

A variable is named by its path: a field of the description (``links[2].section.mass_per_length``,
``joints[1].viscous_friction``, ``links[1].tip_inertia[3]``, ``gravity[3]``; links, joints and vector
entries are numbered from 1, as in the description's messages), the TOML names ``payload.mass``,
``payload.inertia[k]`` (the last link's tip load) and ``links[i].motor_mass``, ``links[i].motor_inertia[k]``
(the tip load of a link that carries the next joint), a field of the torque specification
(``torque.peaks[1]``, ``torque.switch_times[2][1]``, ``torque.kp[1]``, ``torque.target[2]``), or one
initial coordinate or rate by name (``x0.q1``, ``xd0.d1_y1``). Every run's description is made by
:func:`dataclasses.replace`, which re-validates it, so an unknown path, a value that breaks the
description's rules and an empty grid are errors before anything is submitted (the modes of each
run's description are solved on the workers: a run whose modes cannot be solved records that error).
A runtime field (:mod:`flexarm.parameter_table`) needs no rebuild; a field that changes the structure
(mode counts, a drive turned on or off, ...) is supported with one build per distinct structure, done
by the client before anything is submitted.

The runs are grouped by structure and cut into chunks of ``chunk_size``; each chunk is one task, one
:func:`flexarm.compiled_integrator.simulate_batch` call on one thread (C speed inside the task). A task
carries the description and the cache key of its model, never a cffi object: the worker builds or
loads the model itself (from the build cache that a LocalCluster shares with the client) and checks
that its key is the client's. With ``out`` each finished chunk is written to
``out/chunk-NNNNNN.parquet`` (atomically) beside ``out/sweep.json``, the sweep's fingerprint, so a
sweep restarted with the same ``out`` computes only the missing chunks, and one with another
specification is refused. Schedulers: a ``distributed.Client`` or a scheduler address; by default a
LocalCluster of worker processes (one thread each, :func:`local_cluster`); ``"threads"`` (or no Dask installed): the chunks
on local threads, with the same results.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
import re
import threading
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .build import build, robot_to_dict
from .control import pd, quintic, settling_time
from .integration import SimulationError, check_options
from .parameters import parameter_values
from .robot import RobotDescriptionError, require_robot
from .structure import structure_of
from .torques import TorqueTable, bang_bang


class SweepError(ValueError):
    """A sweep specification that cannot run: the message names the variable or option."""


# ---- torque specifications ---------------------------------------------------------------------

@dataclass(frozen=True)
class BangBang:
    """Bang–bang torques (:func:`flexarm.bang_bang`) whose fields a sweep may vary.

    ``peaks`` [N m] per joint, ``switch_times`` ((t_acc_end, t_dec_end) per joint) [s], ``smoothing`` [s].
    """

    peaks: tuple
    switch_times: tuple
    smoothing: float = 0.0

    def make(self, model):
        """The TorqueTable of this specification."""
        return bang_bang(self.peaks, self.switch_times, self.smoothing)

    def __post_init__(self):
        _normalise(self, ("peaks", "switch_times"))

    def goal(self):
        """No target angle: settling is measured against the final sample."""
        return None


@dataclass(frozen=True)
class PDMove:
    """A PD-controlled quintic rest-to-rest move (:func:`flexarm.control.pd`, :func:`~flexarm.control.quintic`).

    ``kp`` [N m/rad], ``kd`` [N m s/rad], ``target`` and ``start`` [rad] per joint, ``duration`` [s],
    ``feedforward`` and ``tau_max`` as in :func:`~flexarm.control.pd`. The controller is made on the
    worker for each run's model (a controller's feed-forward holds its model, which cannot be sent).
    """

    kp: tuple
    kd: tuple
    target: tuple
    duration: float = 1.0
    start: tuple | None = None
    feedforward: str = "none"
    tau_max: tuple | None = None

    def make(self, model):
        """The controller of this specification for `model`."""
        start = np.zeros(model.n_links) if self.start is None else self.start
        return pd(model, self.kp, self.kd, quintic(start, self.target, self.duration),
                  feedforward=self.feedforward, tau_max=self.tau_max)

    def __post_init__(self):
        _normalise(self, ("kp", "kd", "target", "start", "tau_max"))

    def goal(self):
        """The target angles [rad], which settling is measured against."""
        return np.asarray(self.target, dtype=float)


def _normalise(spec, names):
    """Store the sequences of a specification as (nested) tuples, so that it hashes and its entries
    can be swept by index."""
    def tuples(value):
        return tuple(tuples(v) for v in value) if isinstance(value, (list, tuple, np.ndarray)) else value
    for name in names:
        object.__setattr__(spec, name, tuples(getattr(spec, name)))


# ---- distributions ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Uniform:
    """Uniform on [low, high)."""

    low: float
    high: float

    def sample(self, rng, n):
        return rng.uniform(self.low, self.high, n)


@dataclass(frozen=True)
class Normal:
    """Normal with mean ``mean`` and standard deviation ``std`` (a sample that breaks the
    description's rules, e.g. a negative mass, is an error before the sweep starts)."""

    mean: float
    std: float

    def sample(self, rng, n):
        return rng.normal(self.mean, self.std, n)


@dataclass(frozen=True)
class LogUniform:
    """log(value) uniform on [log low, log high): every decade between 0 < low < high equally likely."""

    low: float
    high: float

    def sample(self, rng, n):
        return np.exp(rng.uniform(math.log(self.low), math.log(self.high), n))


DISTRIBUTIONS = {"uniform": Uniform, "normal": Normal, "loguniform": LogUniform}
"""The distributions by the name a specification file gives (``distribution = "uniform"``)."""


def _check_distribution(path, distribution):
    """Raise SweepError unless `distribution` is one of :data:`DISTRIBUTIONS` with sound fields."""
    where = f"random[{path!r}]"
    if not isinstance(distribution, tuple(DISTRIBUTIONS.values())):
        raise SweepError(f"{where}: expected a Uniform, Normal or LogUniform, got {distribution!r}")
    values = dataclasses.astuple(distribution)
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values):
        raise SweepError(f"{where}: the fields of {distribution!r} must be finite numbers")
    if isinstance(distribution, Normal) and not distribution.std > 0:
        raise SweepError(f"{where}: std must be > 0, got {distribution.std!r}")
    if isinstance(distribution, (Uniform, LogUniform)) and not distribution.low < distribution.high:
        raise SweepError(f"{where}: low must be < high, got {distribution!r}")
    if isinstance(distribution, LogUniform) and not distribution.low > 0:
        raise SweepError(f"{where}: LogUniform needs low > 0, got {distribution.low!r}")


# ---- paths ----------------------------------------------------------------------------------------

_STEP = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_]*)|\[(-?\d+)\]")
_ALIASES = {"payload.mass": "tip_mass", "payload.inertia": "tip_inertia", "motor_mass": "tip_mass",
            "motor_inertia": "tip_inertia"}


def parse_path(path):
    """The steps of a variable's path: field names (str) and 1-based indices (int).

    ``"links[2].section.mass_per_length"`` -> ``["links", 2, "section", "mass_per_length"]``.
    """
    if not isinstance(path, str) or not path:
        raise SweepError(f"a variable's path must be a non-empty string, got {path!r}")
    steps, position = [], 0
    while position < len(path):
        match = _STEP.match(path, position)
        if not match or (position == 0 and path[0] == "."):
            raise SweepError(f"{path!r}: cannot read the path at {path[position:]!r} (expected names "
                             f"and [index] steps, e.g. 'links[2].section.mass_per_length')")
        steps.append(match.group(1) if match.group(1) else int(match.group(2)))
        position = match.end()
    return steps


def _robot_steps(path, steps, robot):
    """The steps of a description path with the TOML names ``payload.*``, ``motor_*`` resolved."""
    n = robot.n_links
    if steps[0] == "payload":
        if len(steps) < 2 or steps[1] not in ("mass", "inertia"):
            raise SweepError(f"{path!r}: payload has the fields mass and inertia")
        return ["links", n, _ALIASES[f"payload.{steps[1]}"], *steps[2:]]
    if len(steps) >= 3 and steps[0] == "links" and steps[2] in ("motor_mass", "motor_inertia"):
        if steps[1] == n:
            raise SweepError(f"{path!r}: the last link (link {n}) carries no motor; its tip load is "
                             f"payload.mass / payload.inertia")
        return [*steps[:2], _ALIASES[steps[2]], *steps[3:]]
    return steps


def _replaced(value, steps, new, path):
    """`value` (a frozen dataclass or tuple) with the element at `steps` replaced by `new`."""
    if not steps:
        return new
    step, rest = steps[0], steps[1:]
    if isinstance(step, int):
        if not isinstance(value, tuple):
            raise SweepError(f"{path!r}: [{step}] indexes a {type(value).__name__}, not a sequence")
        if not 1 <= step <= len(value):
            raise SweepError(f"{path!r}: index [{step}] is out of range: numbered from 1 to {len(value)}")
        items = list(value)
        items[step - 1] = _replaced(items[step - 1], rest, new, path)
        return tuple(items)
    if not dataclasses.is_dataclass(value):
        raise SweepError(f"{path!r}: {step!r} is a field of nothing: {type(value).__name__} has no fields")
    names = [f.name for f in dataclasses.fields(value)]
    if step not in names:
        raise SweepError(f"{path!r}: {type(value).__name__} has no field {step!r} (fields: {', '.join(names)})")
    inner = getattr(value, step)
    if rest and isinstance(rest[0], int) and not isinstance(inner, tuple):
        inner = () if inner is None else tuple(inner) if isinstance(inner, (list, np.ndarray)) else inner
    try:
        return dataclasses.replace(value, **{step: _replaced(inner, rest, new, path)})
    except RobotDescriptionError as error:
        raise SweepError(f"{path!r} = {new!r}: {error}") from None


def _check_number(path, value):
    """A grid value: a finite number (an int stays an int, for a mode count) or a string (a choice
    such as ``theory``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating, str)):
        raise SweepError(f"grid[{path!r}]: values must be numbers (or strings), got {value!r}")
    if isinstance(value, (np.integer, np.floating)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        raise SweepError(f"grid[{path!r}]: values must be finite, got {value!r}")
    return value


# ---- outputs --------------------------------------------------------------------------------------

def _peak_tip_deflection(result, settings, target):
    return {f"peak_tip_deflection_{i + 1}": float(np.abs(d).max()) if len(d) else math.nan
            for i, d in enumerate(result.tip_deflection(settings["family"]).T)}


def _residual_vibration(result, settings, target):
    late = result.t >= settings["residual_after"]
    return {f"residual_vibration_{i + 1}": float(np.abs(d[late]).max()) if late.any() else math.nan
            for i, d in enumerate(result.tip_deflection(settings["family"]).T)}


def _rms_torque(result, settings, target):
    return {f"rms_torque_{j + 1}": float(np.sqrt(np.mean(tau ** 2))) if len(tau) else math.nan
            for j, tau in enumerate(result.tau.T)}


def _settling_time(result, settings, target):
    if not len(result.t):
        return {f"settling_time_{j + 1}": math.nan for j in range(result.n_links)}
    goal = result.q[-1] if target is None else target
    return {f"settling_time_{j + 1}": settling_time(result.t, result.q[:, j] - goal[j], settings["band"])
            for j in range(result.n_links)}


def _final_angle(result, settings, target):
    return {f"final_q{j + 1}": float(q[-1]) if len(q) else math.nan for j, q in enumerate(result.q.T)}


def _trajectory(result, settings, target):
    columns = {"traj_t": result.t}
    columns.update({f"traj_{c}": result.x[:, k] for k, c in enumerate(result.coordinates)})
    columns.update({f"traj_{c}_dot": result.xd[:, k] for k, c in enumerate(result.coordinates)})
    columns.update({f"traj_tau{j + 1}": result.tau[:, j] for j in range(result.n_links)})
    return {name: np.array(value, dtype=float) for name, value in columns.items()}


OUTPUTS = {"peak_tip_deflection": _peak_tip_deflection, "residual_vibration": _residual_vibration,
           "rms_torque": _rms_torque, "settling_time": _settling_time, "final_angle": _final_angle,
           "trajectory": _trajectory}
"""What a sweep can report per run, from the samples at the output rate (columns numbered from 1):
``peak_tip_deflection_i`` max |tip deflection of link i| [m] (mode family ``family``, "y" by default);
``residual_vibration_i`` the same over t >= ``residual_after`` [s]; ``rms_torque_j`` the RMS applied
torque of joint j [N m]; ``settling_time_j`` the time from which |q_j - target_j| <= ``band`` [rad]
(target: a PDMove's, else the final sample; inf when the last sample is outside);
``final_q_j`` [rad]; ``trajectory``: the sampled t, every coordinate, rate and torque as arrays
(``traj_t``, ``traj_q1``, ``traj_q1_dot``, ``traj_tau1``, ...)."""


def run_outputs(result, outputs, settings, target=None):
    """The output columns of one result (:data:`OUTPUTS`); what a sweep stores for that run."""
    row = {}
    for name in outputs:
        row.update(OUTPUTS[name](result, settings, target))
    return row


def _check_outputs(outputs, residual_after, band, family, t_final):
    """The outputs' names and settings, checked."""
    outputs = (outputs,) if isinstance(outputs, str) else tuple(outputs)
    unknown = [name for name in outputs if name not in OUTPUTS]
    if unknown or not outputs:
        raise SweepError(f"outputs: unknown {unknown} (choose from {', '.join(OUTPUTS)})" if unknown
                         else f"outputs: name at least one of {', '.join(OUTPUTS)}")
    if "residual_vibration" in outputs and residual_after is None:
        raise SweepError("outputs: residual_vibration needs residual_after, the time [s] from which "
                         "the vibration counts as residual")
    end = t_final if isinstance(t_final, (int, float)) and t_final > 0 else math.inf   # t_final: checked later
    if residual_after is not None and not (isinstance(residual_after, (int, float)) and not isinstance(
            residual_after, bool) and 0.0 <= residual_after <= end):
        raise SweepError(f"residual_after: must be a time in [0, t_final = {t_final!r}] s, got {residual_after!r} "
                         "(after t_final there is no sample, and residual_vibration would be NaN)")
    if not (isinstance(band, (int, float)) and band > 0):
        raise SweepError(f"band: the settling band must be a positive angle [rad], got {band!r}")
    return outputs, {"residual_after": residual_after, "band": float(band), "family": family}


# ---- the plan -------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Chunk:
    """One task: runs of one structure, with everything a worker needs to build and run them."""

    index: int
    runs: tuple                   # run numbers
    base: dict                    # robot_to_dict of the structure's first robot: the worker builds it
    key: str                      # the cache key the client built
    build_dir: str
    robots: tuple
    torques: tuple                # TorqueTable or specification of each run
    y0: np.ndarray                # (n, 2 ndof)
    t_final: float
    options: dict
    outputs: tuple
    settings: dict


def _cases(grid, random, n_samples, seed):
    """Every run's variable values, a list of dicts {path: value}; the variables' paths."""
    grid = dict(grid or {})
    random = dict(random or {})
    for path, values in grid.items():
        if isinstance(values, (str, bytes)) or not hasattr(values, "__len__"):
            raise SweepError(f"grid[{path!r}]: expected a sequence of values, got {values!r}")
        if len(values) == 0:
            raise SweepError(f"grid[{path!r}] is empty: give at least one value")
    for path, distribution in random.items():
        _check_distribution(path, distribution)
    both = set(grid) & set(random)
    if both:
        raise SweepError(f"{sorted(both)}: a variable is either on the grid or random, not both")
    if not grid and not random:
        raise SweepError("the sweep is empty: give a grid or random variables")
    if random and (isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 1):
        raise SweepError(f"n_samples: random variables need a number of samples >= 1, got {n_samples!r}")
    if not random and n_samples is not None:
        raise SweepError("n_samples applies only to random variables")
    rng = np.random.default_rng(seed)
    drawn = {path: d.sample(rng, n_samples) for path, d in random.items()}
    samples = [{path: float(v[k]) for path, v in drawn.items()} for k in range(n_samples or 1)]
    points = [dict(zip(grid, combination)) for combination in itertools.product(*grid.values())]
    cases = [{**{p: _check_number(p, v) for p, v in point.items()}, **sample}
             for point in points for sample in samples]
    return cases, [*grid, *random]


def _apply(case, robot, torque, y0, coordinates):
    """The robot, torque and start of one run: the base ones with the case's values. The robot's
    fields are replaced one at a time, each replacement checked; one refused only for want of
    another (a gear ratio before its rotor, a joint spring before its rotor) is retried after the
    others, so the order of the variables does not matter."""
    y0 = y0.copy()
    robot_paths = []
    for path, value in case.items():
        steps = parse_path(path)
        if steps[0] == "torque":
            if isinstance(torque, TorqueTable):
                raise SweepError(f"{path!r}: a TorqueTable has no fields to sweep; give the torques as "
                                 f"a BangBang or PDMove specification")
            torque = _replaced(torque, steps[1:], value, path)
        elif steps[0] in ("x0", "xd0"):
            if len(steps) != 2 or steps[1] not in coordinates:
                raise SweepError(f"{path!r}: {steps[0]}.<coordinate> with a coordinate of "
                                 f"{', '.join(coordinates)}")
            y0[coordinates.index(steps[1]) + (len(coordinates) if steps[0] == "xd0" else 0)] = float(value)
        else:
            robot_paths.append((path, steps, value))
    while robot_paths:
        refused = []
        for path, steps, value in robot_paths:
            try:
                robot = _replaced(robot, _robot_steps(path, steps, robot), value, path)
            except SweepError as error:
                refused.append((path, steps, value, error))
        if len(refused) == len(robot_paths):     # no progress: the first refusal stands
            raise refused[0][3]
        robot_paths = [item[:3] for item in refused]
    return robot, torque, y0


def _structure_key(robot):
    return json.dumps(structure_of(robot).as_dict(), sort_keys=True)


def _check_torque(torque):
    if isinstance(torque, (TorqueTable, BangBang, PDMove)):
        return torque
    raise SweepError(f"torque: expected a TorqueTable, BangBang or PDMove, got a {type(torque).__name__} "
                     "(a controller holds its model and cannot be sent to a worker: give a PDMove)")


def _check_torques(model, torques):
    """Make each distinct torque of one structure once on the client: a bad field fails here."""
    for torque in set(t for t in torques if not isinstance(t, TorqueTable)):
        try:
            torque.make(model)
        except (ValueError, TypeError) as error:
            raise SweepError(f"torque {torque!r}: {error}") from None


INTEGRATION_OPTIONS = ("method", "t_eval", "output_rate", "rtol", "atol", "max_step", "min_step", "max_steps", "h",
                       "step_control")
"""The keyword arguments of a sweep passed on to every run's compiled integration."""


def plan(robot, torque, t_final, *, grid=None, random=None, n_samples=None, seed=0, x0=None, xd0=None,
         outputs=("peak_tip_deflection",), residual_after=None, band=math.radians(0.05), family="y",
         chunk_size=64, build_dir="build", options=None, progress=None, **integration):
    """Check a sweep and cut it into chunks, building each distinct structure: ``(chunks, cases, paths)``.

    The arguments are :func:`sweep`'s; every error is raised here, before anything is submitted.
    """
    robot = require_robot(robot, "sweep()")
    torque = _check_torque(torque)
    outputs, settings = _check_outputs(outputs, residual_after, band, family, t_final)
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise SweepError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    cases, paths = _cases(grid, random, n_samples, seed)
    unknown = sorted(set(integration) - set(INTEGRATION_OPTIONS))
    if unknown:
        raise SweepError(f"unknown option {unknown[0]!r}: the integration options are "
                         f"{', '.join(INTEGRATION_OPTIONS)} (as flexarm.simulate's, compiled integrator)")
    base_model = build(robot, build_dir=build_dir, options=options, progress=progress)
    check_options("compiled", 2 * base_model.ndof, t_final, **integration)
    coordinates = list(base_model.coordinates)
    start = np.concatenate([np.zeros(len(coordinates)) if v is None else np.asarray(v, dtype=float)
                            for v in (x0, xd0)])
    if start.shape != (2 * len(coordinates),):
        raise SweepError(f"x0, xd0: expected {len(coordinates)} values each ({', '.join(coordinates)})")
    runs = [_apply(case, robot, torque, start, coordinates) for case in cases]
    groups = {}
    for number, run in enumerate(runs):
        groups.setdefault(_structure_key(run[0]), []).append(number)
    chunks = []
    for numbers in groups.values():
        first = runs[numbers[0]][0]
        model = base_model if _structure_key(first) == _structure_key(robot) else \
            build(first, build_dir=build_dir, options=options, progress=progress)
        for k in numbers:
            if runs[k][2].size != 2 * model.ndof:
                if x0 is not None or xd0 is not None or any(p.startswith(("x0.", "xd0.")) for p in cases[k]):
                    raise SweepError("x0, xd0: a structural variable changed the coordinates; give no "
                                     "initial state with a sweep over the mode counts")
                runs[k] = (*runs[k][:2], np.zeros(2 * model.ndof))    # rest, in this structure's coordinates
        _check_torques(model, [runs[k][1] for k in numbers])
        for begin in range(0, len(numbers), chunk_size):
            part = numbers[begin:begin + chunk_size]
            chunks.append(_Chunk(len(chunks), tuple(part), robot_to_dict(first), model.info.key,
                                 str(build_dir), tuple(runs[k][0] for k in part),
                                 tuple(runs[k][1] for k in part), np.array([runs[k][2] for k in part]),
                                 float(t_final), integration, outputs, settings))
    return chunks, cases, paths


# ---- the worker side ------------------------------------------------------------------------------

_MODELS: dict = {}
_MODELS_LOCK = threading.Lock()


def _worker_model(chunk):
    """The chunk's model, built or loaded once per process from its description; its key checked."""
    from .build import robot_from_json

    with _MODELS_LOCK:
        if chunk.key not in _MODELS:
            model = build(robot_from_json(chunk.base), build_dir=chunk.build_dir)
            if model.info.key != chunk.key:
                raise RuntimeError(f"this worker builds the model {model.info.key[:16]}, the client "
                                   f"{chunk.key[:16]}: another flexarm version, compiler or flags")
            _MODELS[chunk.key] = model
        return _MODELS[chunk.key]


def run_chunk(chunk):
    """Run one chunk on this process (a Dask task): a dict of columns, one entry per run."""
    from .compiled_integrator import simulate_batch

    model = _worker_model(chunk)
    errors, good, parameters = [None] * len(chunk.runs), [], []
    for k, robot in enumerate(chunk.robots):    # the modes of each run's description, solved here
        try:
            parameters.append(parameter_values(require_robot(robot, "sweep"), model.structure))
            good.append(k)
        except RobotDescriptionError as error:
            errors[k] = f"{type(error).__name__}: {error}"
    results = {}
    if good:
        n = model.ndof
        batch = simulate_batch(model, parameters, [_made(chunk.torques[k], model, chunk.robots[k]) for k in good],
                               chunk.t_final, x0s=[chunk.y0[k, :n] for k in good],
                               xd0s=[chunk.y0[k, n:] for k in good], threads=1, on_failure="return",
                               lanes=1, **chunk.options)   # alone: a result independent of its chunk
        results = dict(zip(good, batch))
    rows = []
    for k, torque in enumerate(chunk.torques):
        result = results.get(k)
        if isinstance(result, SimulationError):
            errors[k], result = f"SimulationError: {result}", result.partial
        target = None if isinstance(torque, TorqueTable) else torque.goal()
        rows.append({} if result is None else run_outputs(result, chunk.outputs, chunk.settings, target))
    return _columns(chunk, rows, errors)


def _columns(chunk, rows, errors):
    """The chunk's runs as columns; a failed run's scalar outputs are NaN, its trajectory the partial one."""
    columns = {"run": list(chunk.runs), "chunk": [chunk.index] * len(chunk.runs)}
    for name in sorted({name for row in rows for name in row}, key=_output_order(rows)):
        trajectory = name.startswith("traj_")
        columns[name] = [row.get(name, np.zeros(0)) if trajectory else
                         math.nan if error is not None else row.get(name, math.nan)
                         for row, error in zip(rows, errors)]
    columns["error"] = errors
    return columns


def _output_order(rows):
    first = {}
    for row in rows:
        for name in row:
            first.setdefault(name, len(first))
    return first.get


def _made(torque, model, robot):
    """A run's TorqueTable or controller; a PDMove with feed-forward gets the run's own parameters."""
    if isinstance(torque, TorqueTable):
        return torque
    if isinstance(torque, PDMove) and torque.feedforward != "none":
        return torque.make(model.with_parameters(robot))
    return torque.make(model)


# ---- the client side ------------------------------------------------------------------------------

MANIFEST = "sweep.json"
"""The fingerprint of the sweep whose chunks a directory holds."""


def sweep(robot, torque, t_final, *, grid=None, random=None, n_samples=None, seed=0, x0=None, xd0=None,
          outputs=("peak_tip_deflection",), residual_after=None, band=math.radians(0.05), family="y",
          chunk_size=64, scheduler=None, workers=None, out=None, build_dir="build", progress=None,
          on_chunk=None, **integration):
    """Run a parameter sweep or Monte Carlo study of compiled simulations; a DataFrame, a row per run.

    Parameters
    ----------
    robot : Robot
        The base description; each run replaces the fields its variables name.
    torque : TorqueTable, BangBang or PDMove
        The torques of every run (the fields of a specification may be variables: ``torque.kp[1]``).
    t_final : float
        Final time of every run [s].
    grid : dict {path: sequence}, optional
        Every combination of these values is run (each with every random sample).
    random : dict {path: Uniform, Normal or LogUniform}, optional
        Drawn ``n_samples`` times, variable after variable, from ``numpy.random.default_rng(seed)``;
        the same draws at every grid point.
    x0, xd0 : array-like, shape (ndof,), optional
        The base start (rest by default); ``x0.<coordinate>`` variables replace entries.
    outputs : sequence of str
        Names of :data:`OUTPUTS`; ``residual_after`` [s], ``band`` [rad] and ``family`` are their settings.
    chunk_size : int
        Runs per task (one ``simulate_batch`` call).
    scheduler : None, "threads", str or distributed.Client
        None: a LocalCluster of ``workers`` processes (local threads when Dask is not installed);
        "threads": ``workers`` local threads; an address ``tcp://host:port``; or a Client.
    workers : int, optional
        Processes of the LocalCluster, or threads; default ``os.cpu_count()``.
    out : path, optional
        Directory of the per-chunk Parquet files; a sweep restarted with it computes only the
        chunks that are missing.
    build_dir : path
        The build cache (shared by a LocalCluster's workers).
    progress : callable(str), optional
        Receives the dashboard link and a line per finished chunk.
    on_chunk : callable(int), optional
        Called with the index of every chunk written.
    **integration
        ``method``, ``rtol``, ``atol``, ``output_rate``, ``t_eval``, ``max_step``, ``h``, ... as in
        :func:`flexarm.simulate`.

    Raises
    ------
    SweepError
        A bad specification (unknown path, a value the description refuses, an empty grid, ...),
        before anything is submitted; or an output directory that holds another sweep.
    """
    pandas = _require("pandas")
    chunks, cases, paths = plan(robot, torque, t_final, grid=grid, random=random, n_samples=n_samples,
                                seed=seed, x0=x0, xd0=xd0, outputs=outputs, residual_after=residual_after,
                                band=band, family=family, chunk_size=chunk_size, build_dir=build_dir,
                                progress=progress, **integration)
    digest = _digest(chunks)
    store = _Store(out, len(chunks), digest) if out is not None else None
    pending = [c for c in chunks if store is None or not store.has(c.index)]
    tables = {} if store is None else {i: None for i in range(len(chunks)) if store.has(i)}
    say = progress or (lambda line: None)
    if len(pending) < len(chunks):
        say(f"resuming: {len(chunks) - len(pending)} of {len(chunks)} chunks already in {out}")
    for done, (chunk, columns) in enumerate(_execute(pending, scheduler, workers, say, digest[:12]), start=1):
        table = _table(pandas, chunk, columns, cases, paths)
        if store is not None:
            store.write(chunk.index, table)
        tables[chunk.index] = table
        say(f"chunk {done}/{len(pending)} done ({len(chunk.runs)} runs)")
        if on_chunk is not None:
            on_chunk(chunk.index)
    parts = [store.read(i) if table is None else table for i, table in sorted(tables.items())]
    return pandas.concat(parts, ignore_index=True).sort_values("run", ignore_index=True)


def _table(pandas, chunk, columns, cases, paths):
    """A chunk's DataFrame: run, chunk, the variables, the outputs, error."""
    variables = {path: [cases[k][path] for k in chunk.runs] for path in paths}
    ordered = {"run": columns["run"], "chunk": columns["chunk"], **variables,
               **{k: v for k, v in columns.items() if k not in ("run", "chunk")}}
    return pandas.DataFrame(ordered)


class _Store:
    """The per-chunk Parquet files of a sweep in one directory, and its fingerprint."""

    def __init__(self, directory, n_chunks, digest):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        manifest = {"format": 1, "chunks": n_chunks, "digest": digest}
        path = self.directory / MANIFEST
        if path.exists():
            stored = json.loads(path.read_text())
            if stored != manifest:
                raise SweepError(f"{self.directory} holds the results of another sweep ({MANIFEST} "
                                 f"differs): give another output directory or remove it")
        else:
            path.write_text(json.dumps(manifest, indent=1) + "\n")

    def file(self, index):
        return self.directory / f"chunk-{index:06d}.parquet"

    def has(self, index):
        return self.file(index).is_file()

    def write(self, index, table):
        """Write atomically: a killed client leaves no half-written chunk behind."""
        scratch = self.file(index).with_suffix(".parquet.tmp")
        table.to_parquet(scratch, index=False)
        os.replace(scratch, self.file(index))

    def read(self, index):
        return _require("pandas").read_parquet(self.file(index))


def _digest(chunks):
    """sha256 of everything that decides the sweep's results and its cut into chunks."""
    digest = hashlib.sha256()
    for c in chunks:
        digest.update(repr((c.index, c.runs, c.key, [robot_to_dict(r) for r in c.robots], c.torques,
                            c.y0.tolist(), c.t_final, sorted(c.options.items()), c.outputs,
                            sorted(c.settings.items()))).encode())
    return digest.hexdigest()


def _require(name):
    """Import an optional module of the ``sweep`` extra, or say how to install it."""
    try:
        return __import__(name)
    except ImportError:
        raise ImportError(f"flexarm.sweep needs {name}: pip install 'flexarm[sweep]'") from None


def _execute(chunks, scheduler, workers, say, tag):
    """Run the chunks where `scheduler` says; (chunk, columns) in the order they finish. `tag` (the
    sweep's digest) starts the names of its Dask tasks."""
    if not chunks:
        return
    workers = (os.cpu_count() or 1) if workers is None else workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SweepError(f"workers must be an integer >= 1, got {workers!r}")
    if scheduler == "threads" or (scheduler is None and not _has_distributed()):
        if scheduler is None:
            say("dask.distributed is not installed: running on local threads")
        yield from _threads(chunks, workers)
        return
    distributed = _require("distributed")
    if isinstance(scheduler, distributed.Client):
        yield from _dask(scheduler, chunks, say, tag)
        return
    if scheduler is None:
        with local_cluster(workers) as cluster, distributed.Client(cluster) as client:
            yield from _dask(client, chunks, say, tag)
        return
    if not isinstance(scheduler, str):
        raise SweepError(f"scheduler: expected None, 'threads', an address or a distributed.Client, "
                         f"got {scheduler!r}")
    with distributed.Client(scheduler) as client:
        yield from _dask(client, chunks, say, tag)


def local_cluster(workers):
    """The LocalCluster a sweep starts by default: `workers` processes of one thread each (a chunk is
    one single-threaded simulate_batch call), nannies that restart a killed worker, the dashboard on
    a free port. Two of Dask's defaults are left out, because they cost the runs CPU time:

    - ``MALLOC_TRIM_THRESHOLD_=65536`` in the workers' environment: it turns off glibc's adaptive
      mmap threshold, so every NumPy temporary above 128 kB (the shortening integrals' grids) is
      mapped and unmapped again; measured: 546 instead of 9 page faults and 1.6 ms of system time
      per run of the paper's manoeuvre (of ~30 ms). A sweep's memory is small; nothing to trim.
    - the statistical profiler, which samples the running task's stack every 10 ms: 0.009 cores
      per worker measured on 2 cores.
    """
    import dask
    import distributed

    environment = {name: value for name, value in dask.config.get("distributed.nanny.pre-spawn-environ").items()
                   if name != "MALLOC_TRIM_THRESHOLD_"}
    with dask.config.set({"distributed.worker.profile.enabled": False,
                          "distributed.nanny.pre-spawn-environ": environment}):
        return distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                        dashboard_address=":0")


def _has_distributed():
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def _threads(chunks, workers):
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_chunk, chunk): chunk for chunk in chunks}
        try:
            for future in as_completed(futures):
                yield futures[future], future.result()
        finally:
            for future in futures:
                future.cancel()


def _dask(client, chunks, say, tag):
    """The chunks as tasks of `client`; a task whose worker dies is rerun by the scheduler."""
    from distributed import as_completed as dask_completed

    say(f"dask: {len(client.scheduler_info().get('workers', {}))} workers, dashboard {client.dashboard_link}")
    keys = [f"flexarm-sweep-{tag}-{chunk.index}" for chunk in chunks]
    futures = dict(zip(client.map(run_chunk, chunks, key=keys, pure=False), chunks))   # one graph update
    try:
        for future, columns in dask_completed(futures, with_results=True):   # fetched in the background
            yield futures[future], columns
    finally:
        client.cancel(list(futures))
