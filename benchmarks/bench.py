"""``make bench``: flexarm side by side with the tools a user would otherwise pick, in one session.

Sections, each measured in this one run (so ratios, not bare times, are what to quote on a shared
machine): generation (derive / optimise / print / compile seconds, operations, C size; planar arms of
1..6 links with 3 modes, a spatial 3-link arm with y, z and torsion modes, rigid chains of 2, 6, 10
links) beside SymPy mechanics + PyDy (:mod:`pydy_chain`) end to end on the rigid chains; evaluation
of the acceleration (per call from Python, per state in the C batch; the default arm also with
geometric stiffening, the two batches taking turns) beside Pinocchio (``pin.aba``
from Python, and ``aba`` per state in a small C++ program compiled against the ``pin`` wheel's headers
and library) and beside the Python evaluation of our own expressions; the paper's 1.2 s manoeuvre
(compiled integrator against scipy, and an Exudyn row when ``benchmarks/exudyn_arm.py`` exists);
scaling with links and modes with fitted exponents; the targets, each MET or MISSED with its ratio.
Every generation timing builds in a fresh temporary directory (nothing cached); evaluation times are
medians over repeats. Out: a Markdown report on stdout and in ``out/bench/bench.md``, and the numbers
with the machine (CPU, cores, compilers, library versions) in ``out/bench/bench.json`` (``--quick``:
``bench-quick.*``, small cases and few repeats, a smoke run).

Run from the project root: ``.venv/bin/python benchmarks/bench.py [--quick] [--out DIR]``
"""
from __future__ import annotations

import argparse
import hashlib
import importlib.util
import json
import os
import platform
import shlex
import statistics
import subprocess
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

import compiled_simulation
import ensemble
import flexarm
import generation
import pydy_chain
import sweep_throughput
from flexarm import experiment
from flexarm.arms import default_arm
from flexarm.compile import CompilerOptions

ROOT = Path(__file__).resolve().parent.parent
PAPER_TORQUE = experiment.paper_torque()
"""The paper's manoeuvre (:mod:`flexarm.experiment`): sharp bang–bang torques, fitted switch times."""

PYDY_REPORTED_10_LINKS_S = 82.5
"""Code generation time PyDy reported for 10 links in its own n-link pendulum benchmark [s]."""

SETTINGS = {   # full run, --quick run
    "full": {"links": range(1, 7), "modes": range(1, 7), "rigid": (2, 6, 10), "spatial": True,
             "repeat": 7, "calls": 2000, "states": 10000, "sim_repeat": 21, "scipy_repeat": 5,
             "batch_runs": 1000, "exudyn_repeat": 3, "ensemble_rounds": 3,
             "sweep": {"runs": 1000, "chunk": 50, "turns": 3, "overhead_tasks": 100}},
    "quick": {"links": range(1, 3), "modes": range(1, 4), "rigid": (2,), "spatial": False,
              "repeat": 3, "calls": 500, "states": 2000, "sim_repeat": 5, "scipy_repeat": 2,
              "batch_runs": 40, "exudyn_repeat": 1, "ensemble_rounds": 1,
              "sweep": {"runs": 40, "chunk": 5, "turns": 1, "overhead_tasks": 10}},
}


def median_call(function, repeat: int, number: int) -> float:
    """Median over `repeat` runs of the seconds per call, each run timing `number` calls."""
    return generation.median_time(function, repeat, number)


# ---------------------------------------------------------------------------------------------
# Generation: fresh builds, the scaling sweeps and the rigid chains


def planar_case(n_links: int, n_modes: int) -> str:
    """The case name of the planar arm (the two sweeps share the default arm's row)."""
    name = f"planar {n_links} link{'s' * (n_links > 1)}, {n_modes} mode{'s' * (n_modes > 1)}"
    return name + " (default arm)" if (n_links, n_modes) == (2, 3) else name


def generation_cases(settings: dict) -> dict:
    """Case name -> Robot: planar links sweep (3 modes), modes sweep (2 links), spatial, rigid chains."""
    cases = {planar_case(n, 3): default_arm(n, 3) for n in settings["links"]}
    cases.update({planar_case(2, m): default_arm(2, m) for m in settings["modes"]})
    if settings["spatial"]:
        cases["spatial 3 links, 1 mode each of y, z, torsion"] = generation.spatial_arm(3, 1)
    cases.update({f"rigid {n} links": default_arm(n, 0) for n in settings["rigid"]})
    return cases


def generation_rows(settings: dict) -> tuple[list[dict], dict]:
    """One row per case (each built in its own fresh directory), and the rigid models by link count."""
    rows, rigid = [], {}
    for name, robot in generation_cases(settings).items():
        with tempfile.TemporaryDirectory() as scratch:
            model, seconds = generation.build_timed(robot, Path(scratch))
            row = generation.row(name, model, seconds, settings["repeat"])
        row.update(n_links=robot.n_links, n_modes=robot.links[0].modes.total,
                   generate_s=row["derive"] + row["optimise"] + row["print"])
        rows.append(row)
        if row["n_modes"] == 0:
            rigid[robot.n_links] = model
    return rows, rigid


def pydy_rows(rigid: dict, rows: list[dict], settings: dict) -> list[dict]:
    """PyDy beside flexarm on each rigid chain: end-to-end seconds, per-call cost, accel agreement."""
    ours = {r["n_links"]: r for r in rows if r["n_modes"] == 0}
    result = []
    for n, model in sorted(rigid.items()):
        with tempfile.TemporaryDirectory() as scratch:
            rhs, chain, seconds = pydy_chain.pydy_build(model.robot, scratch)
        x, xd, tau = generation.random_states(model, 1, seed=7)
        theirs, mine = pydy_chain.pydy_accel(rhs, chain, x[0], xd[0], tau[0]), model.accel(x[0], xd[0], tau[0])
        state = np.concatenate([x[0], xd[0]])
        call = median_call(lambda: rhs(state, 0.0, tau[0], chain.values), settings["repeat"], settings["calls"])
        result.append({"n_links": n, **{f"pydy_{k}": v for k, v in seconds.items()},
                       "flexarm_end_to_end": ours[n]["end_to_end"], "pydy_rhs_python_us": call * 1e6,
                       "flexarm_accel_python_us": ours[n]["accel_python_us"],
                       "accel_max_relative_difference": float(np.abs(theirs - mine).max() / np.abs(mine).max())})
    return result


# ---------------------------------------------------------------------------------------------
# Pinocchio's aba in C++: a tiny program against the pin wheel's headers and libpinocchio_default

ABA_CPP = r"""// Pinocchio's aba per state, timed in C++ (flexarm's benchmarks/bench.py writes and runs this).
// argv[1]: model file (n, gravity, then per joint: rotation (9, row-major), translation (3) of its
// placement in the parent's frame, body mass, centre (3), inertia about the centre (9)); argv[2]:
// states file (N, repeats, then per state q, v, tau). Prints the median seconds per state, then the
// accelerations of the first state.
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <algorithm>
#include <chrono>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

static Eigen::MatrixXd read_matrix(std::istream &in, int rows, int cols) {
  Eigen::MatrixXd m(rows, cols);
  for (int r = 0; r < rows; ++r) for (int c = 0; c < cols; ++c) in >> m(r, c);
  return m;
}

static pinocchio::Model read_model(const char *path) {
  std::ifstream in(path);
  int n;
  in >> n;
  pinocchio::Model model;
  Eigen::Vector3d gravity = read_matrix(in, 3, 1);
  model.gravity.linear(gravity);
  for (int j = 0; j < n; ++j) {
    Eigen::Matrix3d rotation = read_matrix(in, 3, 3);
    Eigen::Vector3d translation = read_matrix(in, 3, 1);
    double mass;
    in >> mass;
    Eigen::Vector3d centre = read_matrix(in, 3, 1);
    Eigen::Matrix3d inertia = read_matrix(in, 3, 3);
    auto id = model.addJoint(j, pinocchio::JointModelRZ(), pinocchio::SE3(rotation, translation),
                             "q" + std::to_string(j + 1));
    model.appendBodyToJoint(id, pinocchio::Inertia(mass, centre, inertia), pinocchio::SE3::Identity());
  }
  return model;
}

int main(int argc, char **argv) {
  if (argc != 3) { std::cerr << "usage: aba_bench MODEL_FILE STATES_FILE\n"; return 2; }
  pinocchio::Model model = read_model(argv[1]);
  pinocchio::Data data(model);
  std::ifstream in(argv[2]);
  int count, repeats;
  in >> count >> repeats;
  std::vector<Eigen::VectorXd> q, v, tau, ddq(count, Eigen::VectorXd(model.nv));
  for (int s = 0; s < count; ++s) {
    q.push_back(read_matrix(in, model.nq, 1));
    v.push_back(read_matrix(in, model.nv, 1));
    tau.push_back(read_matrix(in, model.nv, 1));
  }
  std::vector<double> samples;
  for (int r = 0; r < repeats; ++r) {
    auto start = std::chrono::steady_clock::now();
    for (int s = 0; s < count; ++s) ddq[s] = pinocchio::aba(model, data, q[s], v[s], tau[s]);
    std::chrono::duration<double> elapsed = std::chrono::steady_clock::now() - start;
    samples.push_back(elapsed.count() / count);
  }
  std::sort(samples.begin(), samples.end());
  std::cout.precision(17);
  std::cout << samples[samples.size() / 2] << "\n" << ddq[0].transpose() << "\n";
  return 0;
}
"""

PINOCCHIO_DEFINES = ("BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
                     "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12",
                     "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION")
"""Pinocchio's interface definitions (its CMake targets'); the last links aba from libpinocchio_default."""

CXX_FLAGS = ("-O3", "-DNDEBUG", "-std=c++17")


def cmeel_prefix() -> Path:
    """The pin wheel's install prefix (``site-packages/cmeel.prefix``): include/ and lib/."""
    import pinocchio

    for parent in Path(pinocchio.__file__).resolve().parents:
        if parent.name == "cmeel.prefix":
            return parent
    raise FileNotFoundError(f"no cmeel.prefix above {pinocchio.__file__}: not the pip 'pin' package")


def cxx_command(source: Path, binary: Path) -> list[str]:
    """The C++ compile-and-link command of the aba program (compiler: ``CXX``, default c++)."""
    prefix = cmeel_prefix()
    return [*shlex.split(os.environ.get("CXX", "c++")), *CXX_FLAGS, *(f"-D{d}" for d in PINOCCHIO_DEFINES),
            f"-I{prefix / 'include'}", f"-I{prefix / 'include' / 'eigen3'}", str(source), "-o", str(binary),
            f"-L{prefix / 'lib'}", "-lpinocchio_default", f"-Wl,-rpath,{prefix / 'lib'}"]


def aba_program(cache: Path) -> tuple[Path, float]:
    """The compiled aba program (cached under `cache` by source, command and Pinocchio version) and
    the seconds its compilation took now (0.0 when cached).

    Raises
    ------
    RuntimeError
        The compiler failed; the message holds its command and output.
    """
    import pinocchio

    command = shlex.join(cxx_command(Path("aba_bench.cpp"), Path("aba_bench")))
    digest = hashlib.sha256(f"{ABA_CPP}\0{command}\0{pinocchio.__version__}".encode())
    binary = cache / f"aba_bench-{digest.hexdigest()[:16]}"
    if binary.is_file():
        return binary, 0.0
    cache.mkdir(parents=True, exist_ok=True)
    source = cache / "aba_bench.cpp"
    source.write_text(ABA_CPP)
    command = cxx_command(source, binary)
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"compiling the Pinocchio aba program failed: {shlex.join(command)}\n"
                           f"{done.stdout}{done.stderr}")
    return binary, time.perf_counter() - start


def numbers_line(values) -> str:
    """Floats separated by spaces, each exactly (17 significant digits)."""
    return " ".join(repr(float(v)) for v in values)


def write_pinocchio_model(pin_model, path: Path) -> None:
    """The model file of :data:`ABA_CPP`: every joint's placement and its body's inertia."""
    lines = [str(pin_model.njoints - 1), numbers_line(pin_model.gravity.linear)]
    for j in range(1, pin_model.njoints):
        placement, body = pin_model.jointPlacements[j], pin_model.inertias[j]
        numbers = [*placement.rotation.ravel(), *placement.translation, body.mass, *body.lever,
                   *body.inertia.ravel()]
        lines.append(numbers_line(numbers))
    path.write_text("\n".join(lines) + "\n")


def cpp_aba(binary: Path, pin_model, q, v, tau, repeat: int) -> tuple[float, np.ndarray]:
    """Median seconds per state of Pinocchio's aba in C++ over the states, and ddq of state 0."""
    with tempfile.TemporaryDirectory() as scratch:
        model_file, states_file = Path(scratch) / "model.txt", Path(scratch) / "states.txt"
        write_pinocchio_model(pin_model, model_file)
        rows = [numbers_line(np.concatenate(s)) for s in zip(q, v, tau)]
        states_file.write_text(f"{len(q)} {repeat}\n" + "\n".join(rows) + "\n")
        done = subprocess.run([str(binary), str(model_file), str(states_file)], capture_output=True,
                              text=True, check=True)
    lines = done.stdout.splitlines()
    return float(lines[0]), np.array(lines[1].split(), dtype=float)


# ---------------------------------------------------------------------------------------------
# Evaluation: flexarm, Pinocchio (Python and C++), Python evaluation of our own expressions


def python_accel(model):
    """Accelerations by the Python evaluation of our "dynamics" routine + numpy solve (the lambdify way)."""
    from flexarm.generator.derivation import derive
    from flexarm.generator.optimise import make_routine
    from flexarm.generator.python_eval import python_function

    dynamics, p = python_function(make_routine(derive(model.structure), "dynamics")), model.parameters
    lower, mass = np.tril_indices(model.ndof), np.zeros((model.ndof, model.ndof))

    def accel(x, xd, tau):
        out = dynamics(x, xd, tau, p)
        mass[lower] = out["I"]
        mass.T[lower] = out["I"]
        return np.linalg.solve(mass, out["Re"])
    return accel


def relative_difference(a, b) -> float:
    """max |a - b| / max |b|."""
    return float(np.abs(np.asarray(a) - b).max() / np.abs(b).max())


def rigid_pinocchio():
    """The test reference ``tests/reference/rigid_pinocchio.py`` (the same rigid chain in Pinocchio)."""
    path = ROOT / "tests" / "reference" / "rigid_pinocchio.py"
    spec = importlib.util.spec_from_file_location("rigid_pinocchio", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def python_calls(model, states, settings: dict, pin_model=None) -> dict:
    """Per call from Python [µs], interleaved: model.accel, model.accel_into, the Python evaluation of
    our expressions, and pin.aba when `pin_model` is given; with the agreement of each with accel."""
    x, xd, tau = (a[0] for a in states)
    out, slow, calls = np.empty(model.ndof), python_accel(model), settings["calls"]
    functions = {"accel_python_us": (lambda: model.accel(x, xd, tau), calls),
                 "accel_into_python_us": (lambda: model.accel_into(x, xd, tau, out), calls),
                 "python_eval_us": (lambda: slow(x, xd, tau), max(calls // 20, 10))}
    ours = model.accel(x, xd, tau)
    agreement = {"python_eval_max_relative_difference": relative_difference(slow(x, xd, tau), ours)}
    if pin_model is not None:
        import pinocchio as pin

        data = pin_model.createData()
        functions["pin_aba_python_us"] = (lambda: pin.aba(pin_model, data, x, xd, tau), calls)
        theirs = pin.aba(pin_model, data, x, xd, tau)
        agreement["pin_aba_max_relative_difference"] = relative_difference(theirs, ours)
    medians = compiled_simulation.interleaved_medians(
        {name: (function, settings["repeat"], number) for name, (function, number) in functions.items()})
    return {**{name: seconds * 1e6 for name, seconds in medians.items()}, **agreement}


def batch_per_state(model, states, repeat: int) -> float:
    """Median seconds per state of model.accel_batch over the states."""
    return median_call(lambda: model.accel_batch(*states), repeat, 1) / len(states[0])


def c_versus_cpp(model, states, pin_model, binary: Path, repeat: int, rounds: int = 3) -> dict:
    """Per state [µs]: flexarm's C batch and Pinocchio's aba in C++, in turns (median of `rounds`)."""
    ours, theirs = [], []
    for _ in range(rounds):
        ours.append(batch_per_state(model, states, repeat))
        per_state, ddq = cpp_aba(binary, pin_model, *states, repeat)
        theirs.append(per_state)
    return {"cpp": "timed", "accel_batch_per_state_us": statistics.median(ours) * 1e6,
            "pin_aba_cpp_per_state_us": statistics.median(theirs) * 1e6,
            "cpp_max_relative_difference": relative_difference(ddq, model.accel(*(a[0] for a in states)))}


def rigid_evaluation(model, settings: dict, cache: Path) -> dict:
    """The rigid chain: flexarm beside pin.aba from Python and beside aba in C++ (if it compiles)."""
    pin_model = rigid_pinocchio().pinocchio_model(model.robot)
    states = generation.random_states(model, settings["states"])
    result = python_calls(model, states, settings, pin_model)
    try:
        binary, compile_s = aba_program(cache)
    except (RuntimeError, OSError) as error:
        return {**result, "accel_batch_per_state_us": batch_per_state(model, states, settings["repeat"]) * 1e6,
                "cpp": f"could not be done: {str(error).splitlines()[0]} (bench.json: cpp_error)",
                "cpp_error": str(error)}
    command = shlex.join(cxx_command(Path("aba_bench.cpp"), Path("aba_bench")))
    return {**result, **c_versus_cpp(model, states, pin_model, binary, settings["repeat"]),
            "cpp_compile_s": compile_s, "cpp_command": command}


def stiffened_default_robot():
    """The default arm with geometric stiffening (docs/model.md, "Geometric stiffening")."""
    robot = flexarm.default_robot()
    return replace(robot, geometric_stiffening=True, name=f"{robot.name}-stiffened")


def ur_like_robot():
    """A rigid spatial 6-link chain with twists and offsets like a UR5 (twists pi/2 at joints 2 and 5,
    -pi/2 at joint 6; offsets d along joints 1, 4, 5, 6; upper and lower arm 0.425 and 0.392 m)."""
    robot = default_arm(6, 0)
    twists, offsets = (0.0, np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2), (0.089, 0.0, 0.0, 0.109, 0.095, 0.082)
    lengths = (0.1, 0.425, 0.392, 0.1, 0.1, 0.08)
    joints = tuple(replace(j, alpha=a, d=d) for j, a, d in zip(robot.joints, twists, offsets))
    links = tuple(replace(link, length=length) for link, length in zip(robot.links, lengths))
    return replace(robot, name="ur-like-6link", joints=joints, links=links, gravity=(0.0, 0.0, -9.81))


def evaluation_section(settings: dict, build_dir: Path, cache: Path) -> dict:
    """The default arm without and with geometric stiffening, and the rigid 6-link chain: flexarm, its
    Python evaluation, Pinocchio."""
    default, rigid = flexarm.build(build_dir=build_dir), flexarm.build(default_arm(6, 0), build_dir=build_dir)
    stiffened = flexarm.build(stiffened_default_robot(), build_dir=build_dir)
    states = generation.random_states(default, settings["states"])
    models = {"default arm": default, "default arm, stiffened": stiffened}
    batches = compiled_simulation.interleaved_medians(
        {name: (lambda m=model: m.accel_batch(*states), settings["repeat"], 1) for name, model in models.items()})
    evaluation = {name: {**python_calls(model, states, settings), "op_count": model.info.op_count,
                         "accel_batch_per_state_us": batches[name] / len(states[0]) * 1e6}
                  for name, model in models.items()}
    ur_like = flexarm.build(ur_like_robot(), build_dir=build_dir)
    return {**evaluation, "rigid 6 links": rigid_evaluation(rigid, settings, cache),
            "rigid UR-like 6 links": rigid_evaluation(ur_like, settings, cache)}


# ---------------------------------------------------------------------------------------------
# Simulation: the paper's manoeuvre, the batch, Exudyn when its benchmark exists


EXUDYN_RUN = {"n_elements": 8, "step": 5e-5}
"""Exudyn's mesh (Cable2D elements per link) and fixed step [s]: the run exudyn_arm.py times."""


def exudyn_comparison(settings: dict, build_dir: Path) -> dict:
    """Exudyn's run of the manoeuvre (``exudyn_arm.exudyn_paper_run``, its default mesh and step) beside
    flexarm's compiled run of the arm as Exudyn's beams see it (``exudyn_arm.comparable_robot``), or
    why there is none."""
    if importlib.util.find_spec("exudyn_arm") is None:
        return {"status": "benchmarks/exudyn_arm.py does not exist: no Exudyn comparison in this run"}
    import exudyn_arm

    model = flexarm.build(exudyn_arm.comparable_robot(), build_dir=build_dir)
    runs = [exudyn_arm.exudyn_paper_run(**EXUDYN_RUN) for _ in range(settings["exudyn_repeat"])]

    def run():
        return flexarm.simulate(model, PAPER_TORQUE, experiment.T_FINAL, integrator="compiled")
    ours = exudyn_arm.flexarm_series(run())
    note = getattr(exudyn_arm, "COMPARABILITY", exudyn_arm.__doc__.split("\n\n")[1])
    return {"status": "run", **EXUDYN_RUN, "exudyn_median_s": statistics.median(r["seconds"] for r in runs),
            "comparable_model": model.robot.name,
            "comparable_compiled_median_s": median_call(run, settings["sim_repeat"], 1),
            "max_differences_q1_q2_deg_d1_d2_mm": exudyn_arm.max_differences(ours, (runs[0]["q"], runs[0]["d"])),
            "comparability": " ".join(note.split())}


def machine_speedup(tasks: int = 8, size: int = 64 * 2**20) -> float:
    """The machine's own thread speed-up right now (1 thread / every core) on a C routine that releases
    the GIL (sha256 of `size` bytes, `tasks` times): the control for the batch's speed-up."""
    data, cores = bytes(size), os.cpu_count() or 1
    seconds = {}
    for threads in (1, cores):
        start = time.perf_counter()
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(lambda _: hashlib.sha256(data).digest(), range(tasks)))
        seconds[threads] = time.perf_counter() - start
    return seconds[1] / seconds[cores]


def simulation_section(settings: dict, build_dir: Path) -> dict:
    """The 1.2 s manoeuvre at rtol 1e-8 (compiled DOP853 and DOPRI5, scipy DOP853 and RK45), the batch, Exudyn."""
    model = flexarm.build(build_dir=build_dir)
    native = flexarm.build(build_dir=build_dir, options=CompilerOptions(flags=CompilerOptions().flags
                                                                        + ("-march=native",)))
    rows = compiled_simulation.manoeuvre(model, settings["sim_repeat"], PAPER_TORQUE, settings["scipy_repeat"],
                                         native)
    batch = compiled_simulation.batch(model, settings["batch_runs"], PAPER_TORQUE)
    batch["machine_speedup"] = machine_speedup()
    lanes = ensemble.section(model, settings["batch_runs"], settings["ensemble_rounds"])
    return {"manoeuvre": rows, "batch": batch, "ensemble": lanes, "exudyn": exudyn_comparison(settings, build_dir)}


# ---------------------------------------------------------------------------------------------
# Scaling and targets


SCALED = {"generate_s": "derive + optimise + print [s]", "c_kib": "C size [KiB]", "compile": "compile [s]",
          "accel_batch_per_state_us": "C accel [µs/state]", "accel_python_us": "accel from Python [µs/call]"}


def exponent(n, y) -> float:
    """Least-squares slope of log y against log n: y ~ n^exponent."""
    return float(np.polyfit(np.log(n), np.log(y), 1)[0])


def sweep(rows: list[dict], variable: str, fixed: str, value: int) -> dict:
    """The planar rows with ``fixed == value`` ordered by `variable`, and each SCALED quantity's exponent."""
    chosen = sorted((r for r in rows if r["case"].startswith("planar") and r[fixed] == value),
                    key=lambda r: r[variable])
    n = [r[variable] for r in chosen]
    return {"variable": variable, "rows": chosen,
            "exponents": {k: exponent(n, [r[k] for r in chosen]) for k in SCALED} if len(n) > 1 else {}}


NOT_RUN = "not in this run (--quick)"


def target(name: str, measured: str, ratio: float | None = None, meaning: str = "", met: bool | None = None) -> dict:
    """One target: its measured numbers, a ratio measured in this run (and what it divides), and
    MET / MISSED / not measured."""
    status = "not measured" if met is None else ("MET" if met else "MISSED")
    return {"target": name, "measured": measured, "ratio": ratio, "ratio_is": meaning, "status": status}


def time_limit(name: str, seconds: float, limit: float) -> dict:
    """The target ``seconds < limit``."""
    return target(name, f"{seconds:.1f} s", seconds / limit, f"measured / {limit:g} s", seconds < limit)


def generation_targets(rows: list[dict], pydy: list[dict]) -> list[dict]:
    """Generation of the 6-link 3-mode arm under 60 s + 60 s; rigid 10 links >= 5x faster than PyDy."""
    six = next((r for r in rows if r["n_links"] == 6 and r["n_modes"] == 3), None)
    ten = next((r for r in pydy if r["n_links"] == 10), None)
    names = ("6-link 3-mode planar arm: derive + optimise < 60 s", "6-link 3-mode planar arm: compile < 60 s",
             "rigid 10 links: >= 5x faster than SymPy mechanics + PyDy, end to end")
    found = [target(names[0], NOT_RUN), target(names[1], NOT_RUN)] if six is None else \
        [time_limit(names[0], six["derive"] + six["optimise"], 60), time_limit(names[1], six["compile"], 60)]
    if ten is None:
        return found + [target(names[2], NOT_RUN)]
    theirs, ours = ten["pydy_end_to_end"], ten["flexarm_end_to_end"]
    return found + [target(names[2], f"PyDy {theirs:.1f} s, flexarm {ours:.1f} s", theirs / ours, "PyDy / flexarm",
                           theirs / ours >= 5)]


def evaluation_targets(evaluation: dict) -> list[dict]:
    """Default arm < 1 µs per state in C; rigid 6 links faster than Pinocchio in C(++) and from Python."""
    default, rigid = evaluation["default arm"]["accel_batch_per_state_us"], evaluation["rigid 6 links"]
    ours_c, ours_py, fast = rigid["accel_batch_per_state_us"], rigid["accel_python_us"], rigid["accel_into_python_us"]
    found = [target("default arm: accel < 1 µs per state (C batch)", f"{default:.3f} µs", default / 1.0,
                    "measured / 1 µs", default < 1.0)]
    stiffened = evaluation["default arm, stiffened"]
    ratio = stiffened["accel_batch_per_state_us"] / default
    found.append(target("default arm with geometric stiffening: accel <= 1.5x the paper model's (C batch)",
                        f"{stiffened['accel_batch_per_state_us']:.3f} µs against {default:.3f} µs; operations "
                        f"{stiffened['op_count']} against {evaluation['default arm']['op_count']}", ratio,
                        "stiffened / paper's model", ratio <= 1.5))
    name = "rigid 6 links, per state in C: faster than Pinocchio's aba in C++"
    if rigid["cpp"] == "timed":
        theirs = rigid["pin_aba_cpp_per_state_us"]
        found.append(target(name, f"flexarm {ours_c:.3f} µs, Pinocchio {theirs:.3f} µs", ours_c / theirs,
                            "flexarm / Pinocchio", ours_c < theirs))
    else:
        found.append(target(name, rigid["cpp"]))
    ur_like = evaluation["rigid UR-like 6 links"]
    name = "rigid UR-like 6 links (twists), per state in C: >= 3x faster than Pinocchio's aba in C++"
    if ur_like["cpp"] == "timed":
        ours, theirs = ur_like["accel_batch_per_state_us"], ur_like["pin_aba_cpp_per_state_us"]
        found.append(target(name, f"flexarm {ours:.3f} µs, Pinocchio {theirs:.3f} µs", theirs / ours,
                            "Pinocchio / flexarm", theirs >= 3 * ours))
    else:
        found.append(target(name, ur_like["cpp"]))
    theirs = rigid["pin_aba_python_us"]
    return found + [target("rigid 6 links, per call from Python: model.accel faster than pin.aba",
                           f"flexarm accel {ours_py:.2f} µs (accel_into {fast:.2f} µs), pin.aba {theirs:.2f} µs",
                           ours_py / theirs, "flexarm accel / pin.aba", ours_py < theirs)]


def simulation_targets(simulation: dict) -> list[dict]:
    """Manoeuvre < 5 ms compiled and >= 20x faster than solve_ivp; the batch scales with the cores."""
    rows, batch = simulation["manoeuvre"], simulation["batch"]
    compiled, scipy_s = rows["compiled DOP853"]["median_s"], rows["scipy DOP853"]["median_s"]
    cores, speedup, wall = batch["cores"], batch["speedup"], batch["seconds"]
    return [target("1.2 s manoeuvre, compiled: < 5 ms", f"{compiled * 1e3:.2f} ms", compiled / 5e-3,
                   "measured / 5 ms", compiled < 5e-3),
            target("1.2 s manoeuvre, compiled: >= 20x faster than solve_ivp (DOP853), wall time (issue 5)",
                   f"scipy {scipy_s * 1e3:.1f} ms, compiled {compiled * 1e3:.2f} ms", scipy_s / compiled,
                   "scipy / compiled", scipy_s / compiled >= 20),
            *manoeuvre_100x_targets(rows),
            target(f"batch of {batch['runs']} runs scales with the cores (speed-up >= 0.8 x {cores})",
                   f"1 thread {wall[1]:.2f} s, {cores} threads {wall[cores]:.2f} s (the machine's own speed-up "
                   f"for sha256 right after: {batch['machine_speedup']:.2f})", speedup,
                   f"1 thread / {cores} threads", speedup >= 0.8 * cores),
            ensemble_target(simulation["ensemble"])]


def manoeuvre_100x_targets(rows: dict) -> list[dict]:
    """Issue 15: the compiled manoeuvre >= 100x solve_ivp's DOP853 driving the same compiled model, in
    CPU time (the wall time of a 15 ms run on a shared machine is mostly other processes' turns): at
    the same rtol, and at equal error both ways (the compiled DOP853 at the loosest rtol within
    scipy's error; scipy at the rtol it needs to come within the compiled error)."""
    found = []
    for scipy_name, name, label in (("scipy DOP853", "compiled DOP853", "same rtol 1e-8"),
                                    ("scipy DOP853", "compiled DOP853 at scipy's error", "at scipy's error"),
                                    ("scipy DOP853 at the compiled error", "compiled DOP853",
                                     "at the compiled error")):
        scipy_row, row = rows[scipy_name], rows[name]
        ratio = scipy_row["median_cpu_s"] / row["median_cpu_s"]
        found.append(target(f"1.2 s manoeuvre, compiled: >= 100x faster than solve_ivp (DOP853) on the same "
                            f"compiled model, CPU time, {label} (issue 15)",
                            f"scipy {scipy_row['median_cpu_s'] * 1e3:.0f} ms at rtol {scipy_row['rtol']:.1e} (error "
                            f"{scipy_row['max_relative_error']:.1e}), "
                            f"compiled {row['median_cpu_s'] * 1e3:.2f} ms at rtol {row['rtol']:.1e} (error "
                            f"{row['max_relative_error']:.1e})", ratio, "scipy / compiled (CPU)", ratio >= 100))
    return found


def ensemble_target(lanes: dict) -> dict:
    """The batch in SIMD lanes >= 3x as fast as each run alone on the same threads (CPU time)."""
    b = lanes["batch"]
    alone, grouped = b["rows"].values()
    return target(f"batch of {b['runs']} paper manoeuvres: ensemble (SIMD lanes) >= 3x simulate_batch with each "
                  f"run alone, {b['threads']} threads", f"CPU {alone['cpu_s']:.2f} s / {grouped['cpu_s']:.2f} s, wall "
                  f"{alone['wall_s']:.2f} s / {grouped['wall_s']:.2f} s", b["cpu_ratio"],
                  "alone / ensemble (CPU time)", b["cpu_ratio"] >= 3.0)


# ---------------------------------------------------------------------------------------------
# Report


def machine() -> dict:
    """CPU, cores, load, compilers and the versions of every library in the comparison."""
    import Cython
    import pinocchio
    import pydy

    info = generation.machine()
    cxx = shlex.split(os.environ.get("CXX", "c++"))
    info.update(cxx=subprocess.run([*cxx, "--version"], capture_output=True, text=True).stdout.splitlines()[0],
                flexarm=flexarm.__version__, pydy=pydy.__version__, cython=Cython.__version__,
                pinocchio=pinocchio.__version__, load_average_start=os.getloadavg(),
                openblas_coretype=os.environ.get("OPENBLAS_CORETYPE"), platform=platform.platform())
    if importlib.util.find_spec("exudyn") is not None:
        import exudyn
        info["exudyn"] = exudyn.__version__
    return info


def table(head: list[str], rows: list[list]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return "\n".join(lines + ["| " + " | ".join(map(str, r)) + " |" for r in rows])


def generation_markdown(rows: list[dict]) -> str:
    head = ["case", "ndof", "ops", "C KiB", "derive s", "optimise s", "print s", "compile s", "end to end s"]
    return table(head, [[r["case"], r["ndof"], r["ops"], f"{r['c_kib']:.0f}", f"{r['derive']:.2f}",
                         f"{r['optimise']:.2f}", f"{r['print']:.2f}", f"{r['compile']:.2f}", f"{r['end_to_end']:.2f}"]
                        for r in rows])


def pydy_markdown(rows: list[dict]) -> str:
    head = ["rigid links", "PyDy derive s", "PyDy generate + compile s", "PyDy end to end s",
            "flexarm end to end s", "PyDy / flexarm", "PyDy rhs µs/call", "flexarm accel µs/call",
            "max rel. accel difference"]
    body = [[r["n_links"], f"{r['pydy_derive']:.2f}", f"{r['pydy_generate_compile']:.2f}",
             f"{r['pydy_end_to_end']:.2f}", f"{r['flexarm_end_to_end']:.2f}",
             f"{r['pydy_end_to_end'] / r['flexarm_end_to_end']:.1f}", f"{r['pydy_rhs_python_us']:.2f}",
             f"{r['flexarm_accel_python_us']:.2f}", f"{r['accel_max_relative_difference']:.1e}"] for r in rows]
    return (table(head, body) + f"\n\nFor reference, not re-measured here: PyDy has reported "
            f"{PYDY_REPORTED_10_LINKS_S} s of code generation for 10 links in its own n-link pendulum "
            "benchmark (a pendulum on a cart, its own machine and versions). PyDy's per-call figure is its "
            "generated rhs (M u' = F solved by numpy) called from Python.")


def evaluation_rows(name: str, e: dict) -> list[list]:
    """The evaluation table's rows of one model."""
    rows = [[name, "flexarm: model.accel / accel_batch", f"{e['accel_python_us']:.2f}",
             f"{e['accel_batch_per_state_us']:.3f}"],
            [name, "flexarm: model.accel_into (no checks, preallocated out)", f"{e['accel_into_python_us']:.2f}", ""],
            [name, "Python evaluation of our expressions + numpy solve", f"{e['python_eval_us']:.1f}", ""]]
    if "pin_aba_python_us" in e:
        cpp = f"{e['pin_aba_cpp_per_state_us']:.3f}" if e["cpp"] == "timed" else e["cpp"]
        rows.append([name, "Pinocchio: pin.aba / aba in C++", f"{e['pin_aba_python_us']:.2f}", cpp])
    return rows


def evaluation_markdown(evaluation: dict) -> str:
    rows = [row for name, e in evaluation.items() for row in evaluation_rows(name, e)]
    rigid = evaluation["rigid 6 links"]
    notes = ["Per-call timings of one model take turns (interleaved repeats); the C batch and the C++ program "
             "take turns over 3 rounds. Same random states for every tool.",
             "Agreement with flexarm's accel (max relative difference): Python evaluation "
             + ", ".join(f"{n} {e['python_eval_max_relative_difference']:.1e}" for n, e in evaluation.items())
             + f"; pin.aba {rigid['pin_aba_max_relative_difference']:.1e}"
             + (f", C++ aba {rigid['cpp_max_relative_difference']:.1e}" if rigid["cpp"] == "timed" else "") + "."]
    if rigid["cpp"] == "timed":
        notes.append(f"C++ (aba from the wheel's libpinocchio_default; flexarm's C is compiled with -O3), compiled "
                     f"in {rigid['cpp_compile_s']:.0f} s (0: cached in out/bench): `{rigid['cpp_command']}`")
    return table(["model", "evaluation", "per call from Python µs", "per state in C / C++ µs"], rows) + \
        "\n\n" + "\n".join(f"- {n}" for n in notes)


def simulation_markdown(simulation: dict) -> str:
    rows, batch, exu = simulation["manoeuvre"], simulation["batch"], simulation["exudyn"]
    compiled = rows["compiled DOP853"]["median_s"]
    compiled_cpu = rows["compiled DOP853"]["median_cpu_s"]
    body = [[name, f"{r['median_s'] * 1e3:.2f}", f"{r['median_s'] / compiled:.1f}",
             f"{r['median_cpu_s'] * 1e3:.2f}", f"{r['median_cpu_s'] / compiled_cpu:.1f}", f"{r['rtol']:.1e}",
             f"{r['max_relative_error']:.1e}", r["steps"], "" if r["rejected"] is None else r["rejected"],
             r["accelerations"]] for name, r in rows.items()]
    body[0][0] = "compiled DOP853, PI step control (= flexarm.simulate(integrator=\"compiled\"))"
    body += exudyn_table_rows(exu, compiled)
    text = table(["simulation of 1.2 s", "median ms", "× compiled", "median CPU ms", "× compiled (CPU)", "rtol",
                  "max rel. error vs DOP853 rtol 1e-12",
                  "steps", "rejected", "accelerations"], body) + \
        "\n\nThe flexarm runs take turns (one of each per round, medians over the rounds). " + exudyn_note(exu)
    load, cores = ", ".join(f"{v:.2f}" for v in batch["load_average"]), batch["cores"]
    used = batch["cpu_seconds"][cores] / batch["seconds"][cores]
    return text + (f"\n\nBatch of {batch['runs']} runs (motor mass ±20 %): 1 thread {batch['seconds'][1]:.2f} s, "
                   f"{cores} threads {batch['seconds'][cores]:.2f} s; speed-up {batch['speedup']:.2f} on {cores} "
                   f"cores. The {cores}-thread run got {used:.2f} cores' worth of CPU time per wall second "
                   f"(load average at the batch's start: {load}; other processes share this machine). Control "
                   f"measured right after: the machine's own speed-up on {cores} threads for a C routine that "
                   f"releases the GIL (sha256) was {batch['machine_speedup']:.2f}.") + \
        "\n\nEnsembles in SIMD lanes (benchmarks/ensemble.py):\n\n" + ensemble.markdown(simulation["ensemble"])


def exudyn_table_rows(exu: dict, compiled: float) -> list[list]:
    """The manoeuvre table's rows of the Exudyn comparison: flexarm's comparable model, Exudyn."""
    if exu["status"] != "run":
        return [["Exudyn", "", "", "", "", "", "", "", "", "not run (see below)"]]
    ours, theirs = exu["comparable_compiled_median_s"], exu["exudyn_median_s"]
    return [[f"compiled, {exu['comparable_model']} (Exudyn's comparable arm)", f"{ours * 1e3:.2f}",
             f"{ours / compiled:.1f}", "", "", "", "", "", "", ""],
            [f"Exudyn {exu['n_elements']} Cable2D/link, generalised-α h = {exu['step']:g} s (SolveDynamic)",
             f"{theirs * 1e3:.2f}", f"{theirs / compiled:.1f}", "", "", "", "", "", "", ""]]


def exudyn_note(exu: dict) -> str:
    """Exudyn's timing ratio, its differences from flexarm, and its comparability note."""
    if exu["status"] != "run":
        return f"Exudyn: {exu['status']}."
    q1, q2, d1, d2 = exu["max_differences_q1_q2_deg_d1_d2_mm"]
    ratio = exu["exudyn_median_s"] / exu["comparable_compiled_median_s"]
    return (f"Exudyn / flexarm compiled on the comparable arm: {ratio:.0f}x. Largest differences over the 241 "
            f"samples, Exudyn vs flexarm's comparable arm: q1 {q1:.4f} deg, q2 {q2:.4f} deg, tip deflection "
            f"d1 {d1:.4f} mm, d2 {d2:.4f} mm. Comparability (benchmarks/exudyn_arm.py): {exu['comparability']}")


def scaling_markdown(scaling: dict) -> str:
    parts = []
    for title, s in scaling.items():
        head = [s["variable"], "ndof", "ops", *SCALED.values()]
        body = [[r[s["variable"]], r["ndof"], r["ops"], *(f"{r[k]:.3g}" for k in SCALED)] for r in s["rows"]]
        if s["exponents"]:
            body.append(["fitted exponent", "", "", *(f"{s['exponents'][k]:.2f}" for k in SCALED)])
        parts.append(f"{title}:\n\n" + table(head, body))
    return "\n\n".join(parts)


def targets_markdown(targets: list[dict]) -> str:
    return table(["target", "measured", "ratio (this run)", "status"],
                 [[t["target"], t["measured"], "" if t["ratio"] is None else f"{t['ratio']:.3g} ({t['ratio_is']})",
                   f"**{t['status']}**"]
                  for t in targets])


def report(results: dict) -> str:
    m = results["machine"]
    head = (f"# flexarm benchmark{' (--quick)' if results['quick'] else ''}\n\nMachine: {m['cpu']}, {m['cores']} "
            f"cores (1-min load average {m['load_average_start'][0]:.2f} at the start); {m['compiler']}; {m['cxx']}; "
            f"Python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, sympy {m['sympy']}, cffi {m['cffi']}, "
            f"PyDy {m['pydy']}, Cython {m['cython']}, Pinocchio {m['pinocchio']}"
            + (f", Exudyn {m['exudyn']}" if "exudyn" in m else "") + f". Total {results['seconds']:.0f} s.")
    sections = [("Targets", targets_markdown(results["targets"])),
                ("Generation (fresh build directories)", generation_markdown(results["generation"])),
                ("Rigid chains: SymPy mechanics (KanesMethod) + PyDy (Cython) vs flexarm",
                 pydy_markdown(results["pydy"])),
                ("Evaluation of the acceleration (medians)", evaluation_markdown(results["evaluation"])),
                ("Simulation: the paper's 1.2 s manoeuvre, rtol 1e-8, atol 1e-10",
                 simulation_markdown(results["simulation"])),
                ("Sweep on Dask: the paper's manoeuvre, payload mass random (benchmarks/sweep_throughput.py)",
                 sweep_throughput.markdown(results["sweep"])),
                ("Scaling (y ~ n^exponent, least squares of log y on log n)", scaling_markdown(results["scaling"]))]
    return head + "".join(f"\n\n## {title}\n\n{text}" for title, text in sections) + "\n"


def run(settings: dict, out: Path) -> dict:
    """Every section, in order, and the targets; the numbers as one JSON-ready dict."""
    start = time.perf_counter()
    info = machine()
    rows, rigid = generation_rows(settings)
    pydy = pydy_rows(rigid, rows, settings)
    evaluation = evaluation_section(settings, out / "build", out / "pinocchio_aba")
    simulation = simulation_section(settings, out / "build")
    scaling = {"with links (3 modes per link)": sweep(rows, "n_links", "n_modes", 3),
               "with modes (2 links)": sweep(rows, "n_modes", "n_links", 2)}
    sweeping = sweep_throughput.measure(**settings["sweep"], build_dir=out / "build")
    targets = (evaluation_targets(evaluation) + simulation_targets(simulation) + generation_targets(rows, pydy)
               + [sweep_target(sweeping)])
    return {"machine": info, "generation": rows, "pydy": pydy, "evaluation": evaluation, "simulation": simulation,
            "scaling": scaling, "sweep": sweeping, "targets": targets, "seconds": time.perf_counter() - start}


def sweep_target(sweeping: dict) -> dict:
    """A sweep on 2 Dask worker processes >= 1.8x as fast as on 1."""
    ratio = sweeping["ratio_2_vs_1_workers"]
    return target(f"sweep of {sweeping['runs']} manoeuvres: 2 Dask workers >= 1.8x 1 worker",
                  f"{sweeping['seconds']['dask_1']:.1f} s / {sweeping['seconds']['dask_2']:.1f} s", ratio,
                  "1 worker / 2 workers", ratio >= 1.8)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small cases and few repeats (a smoke run)")
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "bench", help="output directory")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    results = run(SETTINGS["quick" if args.quick else "full"], args.out)
    results["quick"] = args.quick
    stem = "bench-quick" if args.quick else "bench"
    (args.out / f"{stem}.json").write_text(json.dumps(results, indent=1, default=str) + "\n")
    text = report(results)
    (args.out / f"{stem}.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
