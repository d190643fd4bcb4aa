"""Compiled-integrator benchmark (issue 5's figures): the paper's 1.2 s manoeuvre, and a batch.

1. The default arm under the smoothed bang–bang torques (peaks 0.5 and 0.1 N m, switch times
   (0.25, 0.5) and (0.3, 0.6) s, ramps of 0.01 s) over 1.2 s at rtol 1e-8, atol 1e-10, 200 Hz output:
   median wall and CPU times (the runs take turns) of the compiled DOP853 (the default, PI step-size
   control), DOP853 with scipy's step-size control, and DOPRI5 against :func:`flexarm.simulate` driving the same compiled model
   through scipy (DOP853, the same pair as the compiled DOP853, and RK45, the same as DOPRI5), with
   each one's largest error against a DOP853 run at rtol 1e-12, its steps, rejected steps (scipy
   does not report them) and accelerations (``result.stats``); and the compiled DOP853 of the model
   built with -march=native (``gen-arm --native``); and, work precision (time at equal error), the
   compiled DOP853 at the loosest rtol whose error stays within scipy DOP853's, and scipy DOP853 at
   the rtol it needs to come within the compiled DOP853's error.
2. A batch of runs (compiled DOP853) with the motor mass (link 1's tip mass) spread uniformly over
   ±20 %, on 1 thread and on every core: wall times and the speed-up.
3. Position control (issue 11): the README's PD move (0 -> 30 deg on both joints in 1 s, quintic,
   kp = 10, 2.5, kd = 2, 0.5, over 1.5 s at rtol 1e-8) in C with and without the inverse-dynamics
   feed-forward, the same PD as a user's law in C (a hook compiled here), the controller as a Python
   callable on the scipy path, and the compiled integrator open loop on the torques the controlled run
   applied (tabulated every 0.5 ms): median wall times side by side, steps, accelerations, cost per
   acceleration and the largest difference of the joint angles from the compiled PD run.

Writes a Markdown summary to stdout and, with ``--json FILE``, the numbers with the machine.
Run: ``.venv/bin/python benchmarks/compiled_simulation.py [--runs 1000] [--json out.json]``
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import flexarm
from flexarm import control
from flexarm.compile import CompilerOptions, compiler_command
from flexarm.compiled_integrator import simulate_batch, simulate_compiled
from flexarm.parameters import parameter_values

T_FINAL = 1.2
RTOL, ATOL = 1e-8, 1e-10
TORQUE = flexarm.bang_bang((0.5, 0.1), ((0.25, 0.5), (0.3, 0.6)), smoothing=0.01)


def median_time(function, repeat: int) -> float:
    """Median wall time of ``repeat`` calls [s]."""
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def max_relative_error(result, ref) -> float:
    """Largest error of x and xd, each coordinate relative to its largest value in `ref`."""
    return float(max((np.abs(a - b).max(axis=0) / np.abs(b).max(axis=0)).max()
                     for a, b in ((result.x, ref.x), (result.xd, ref.xd))))


def manoeuvre(model, repeat: int, torque=TORQUE, scipy_repeat: int = 5, native=None) -> dict:
    """Timings, errors and solver statistics of the 1.2 s manoeuvre under `torque` (a TorqueTable);
    `native`: the same model compiled with -march=native, for one more row. Each row holds the median
    wall time and the median CPU time of this process (``median_cpu_s``): on a shared machine the
    wall time of a 15 ms run is mostly other processes' turns, its CPU time is not. The row
    "compiled DOP853 at scipy's error" runs at the loosest rtol (:func:`equal_error_rtol`) whose error
    is no larger than scipy DOP853's at rtol 1e-8, and "scipy DOP853 at the compiled error" at the
    rtol (:func:`tightest_rtol_needed`) that brings scipy within the compiled DOP853's error: the
    work-precision comparisons."""
    ref = flexarm.simulate(model, torque, T_FINAL, method="DOP853", rtol=1e-12, atol=1e-14)
    compiled = {"compiled DOP853": (model, dict(method="dop853")),
                "compiled DOP853, scipy's step control": (model, dict(method="dop853", step_control="scipy")),
                "compiled DOPRI5": (model, dict(method="dopri5"))}
    if native is not None:
        compiled["compiled DOP853, -march=native build"] = (native, dict(method="dop853"))
    runs = {name: (lambda m=m, o=options: simulate_compiled(m, torque, T_FINAL, rtol=RTOL, atol=ATOL, **o))
            for name, (m, options) in compiled.items()}
    for name in ("DOP853", "RK45"):
        runs[f"scipy {name}"] = lambda n=name: flexarm.simulate(model, torque, T_FINAL, method=n, rtol=RTOL,
                                                                atol=ATOL)
    results = {name: run() for name, run in runs.items()}
    rtols = dict.fromkeys(runs, RTOL)
    compiled_at = lambda rtol: simulate_compiled(model, torque, T_FINAL, rtol=rtol, atol=rtol * ATOL / RTOL)
    scipy_at = lambda rtol: flexarm.simulate(model, torque, T_FINAL, method="DOP853", rtol=rtol,
                                             atol=rtol * ATOL / RTOL)
    for name, run_at, rtol in (
            ("compiled DOP853 at scipy's error", compiled_at,
             loosest_rtol_within(compiled_at, ref, max_relative_error(results["scipy DOP853"], ref))),
            ("scipy DOP853 at the compiled error", scipy_at,
             tightest_rtol_needed(scipy_at, ref, max_relative_error(results["compiled DOP853"], ref)))):
        runs[name] = lambda f=run_at, r=rtol: f(r)
        results[name], rtols[name] = runs[name](), rtol
    medians, cpu = interleaved_medians({name: (run, repeat if name.startswith("compiled") else scipy_repeat, 1)
                                        for name, run in runs.items()}, cpu=True)
    rows = {}
    for name, result in results.items():
        rows[name] = {"median_s": medians[name], "median_cpu_s": cpu[name],
                      "max_relative_error": max_relative_error(result, ref), "steps": result.stats.steps,
                      "rejected": result.stats.rejected, "accelerations": result.stats.accelerations,
                      "rtol": rtols[name]}
    return rows


def loosest_rtol_within(run_at, ref, error: float) -> float:
    """The loosest rtol of `run_at(rtol)` (atol = rtol / 100) on a grid of ten per decade from RTOL up,
    before the first whose largest error against `ref` exceeds `error`."""
    chosen = RTOL
    for rtol in RTOL * np.logspace(0.1, 3.0, 30):
        if max_relative_error(run_at(rtol), ref) > error:
            break
        chosen = float(rtol)
    return chosen


def tightest_rtol_needed(run_at, ref, error: float) -> float:
    """The first rtol of `run_at(rtol)` on a grid of five per decade from RTOL down (to 1e-11) whose
    largest error against `ref` is within `error`."""
    for rtol in RTOL * np.logspace(0.0, -3.0, 16):
        if max_relative_error(run_at(rtol), ref) <= error:
            return float(rtol)
    return float(rtol)


def interleaved_medians(runs: dict, cpu: bool = False):
    """Median seconds per call of each ``name: (function, repeat, calls per timed run)``, the timed runs
    taking turns (one of each per round, while its repeats last), so that load from other processes
    on a shared machine falls on all of them alike. `cpu`: also the medians of this process's CPU time
    (every thread's, so a library's helper threads count against the run that woke them): (wall, cpu)."""
    samples = {name: [] for name in runs}
    cpu_samples = {name: [] for name in runs}
    for round_number in range(max(repeat for _, repeat, _ in runs.values())):
        for name, (function, repeat, number) in runs.items():
            if round_number < repeat:
                start, start_cpu = time.perf_counter(), time.process_time()
                for _ in range(number):
                    function()
                samples[name].append((time.perf_counter() - start) / number)
                cpu_samples[name].append((time.process_time() - start_cpu) / number)
    wall = {name: statistics.median(values) for name, values in samples.items()}
    return (wall, {name: statistics.median(values) for name, values in cpu_samples.items()}) if cpu else wall


def batch(model, runs: int, torque=TORQUE) -> dict:
    """Wall time of `runs` simulations with motor masses over ±20 % on 1 thread and on every core."""
    base = flexarm.default_robot()
    factors = np.random.default_rng(5).uniform(0.8, 1.2, runs)
    motor = base.links[0].tip_mass
    robots = [replace(base, links=(replace(base.links[0], tip_mass=motor * f), *base.links[1:]))
              for f in factors]
    parameters = [parameter_values(robot, model.structure) for robot in robots]
    cores = os.cpu_count() or 1
    times, cpu, load = {}, {}, os.getloadavg()
    for threads in sorted({1, cores}):
        start, start_cpu = time.perf_counter(), time.process_time()
        simulate_batch(model, parameters, torque, T_FINAL, rtol=RTOL, atol=ATOL, threads=threads)
        times[threads] = time.perf_counter() - start
        cpu[threads] = time.process_time() - start_cpu
    return {"runs": runs, "cores": cores, "seconds": times, "cpu_seconds": cpu,
            "speedup": times[1] / times[cores], "load_average": load}


CONTROL_T_FINAL = 1.5
CONTROL_TARGET = np.radians([30.0, 30.0])
CONTROL_KP, CONTROL_KD = [10.0, 2.5], [2.0, 0.5]
HOOK_SOURCE = r"""
/* The PD law of flexarm.control.pd on the quintic 0 -> q1 in T; user = [kp1, kp2, kd1, kd2, q1_1, q1_2, T]. */
static const int JOINTS[2] = {%s};
int pd_law(void *user, double t, const double *x, const double *xd, double *tau)
{
    const double *u = user, T = u[6], s = t < T ? t / T : 1.0;
    for (int j = 0; j < 2; ++j) {
        const double q_ref = u[4 + j] * s * s * s * (10.0 + s * (-15.0 + 6.0 * s));
        const double qd_ref = u[4 + j] * 30.0 * s * s * (1.0 - s) * (1.0 - s) / T;
        tau[j] = u[j] * (q_ref - x[JOINTS[j]]) + u[2 + j] * (qd_ref - xd[JOINTS[j]]);
    }
    return 0;
}
"""


def hook_library(model, directory: Path) -> Path:
    """HOOK_SOURCE compiled with the project's compiler into a shared library in `directory`."""
    source, library = directory / "pd_law.c", directory / "pd_law.so"
    source.write_text(HOOK_SOURCE % ", ".join(str(j) for j in model.joint_indices))
    subprocess.run([*compiler_command(), "-O3", "-std=c99", "-fPIC", "-shared", str(source), "-o",
                    str(library)], check=True)
    return library


def position_control(model, repeat: int, scipy_repeat: int) -> dict:
    """Timings of the PD move in C, as a C hook, on the scipy path and open loop on its torques."""
    reference = control.quintic([0.0, 0.0], CONTROL_TARGET, 1.0)
    with_feedforward = control.pd(model, CONTROL_KP, CONTROL_KD, reference, feedforward="inverse_dynamics")
    plain = control.pd(model, CONTROL_KP, CONTROL_KD, reference)
    options = dict(rtol=RTOL, atol=ATOL)
    recorded = simulate_compiled(model, with_feedforward, CONTROL_T_FINAL, output_rate=2000.0, **options)
    table = flexarm.TorqueTable(recorded.t, recorded.tau)
    with tempfile.TemporaryDirectory() as directory:
        hook = control.c_law(model, hook_library(model, Path(directory)), "pd_law",
                             user_data=[*CONTROL_KP, *CONTROL_KD, *CONTROL_TARGET, 1.0], breakpoints=[1.0])
        runs = {
            "compiled, PD + inverse-dynamics feed-forward": (with_feedforward, "compiled"),
            "compiled, PD": (plain, "compiled"),
            "compiled, PD as a user's C law (hook)": (hook, "compiled"),
            "compiled, open loop on the PD run's torques (table)": (table, "compiled"),
            "scipy, PD + feed-forward as a Python callable": (with_feedforward, "scipy"),
        }
        calls = {name: (lambda t=torque, i=integrator: flexarm.simulate(model, t, CONTROL_T_FINAL, integrator=i,
                                                                         **options))
                 for name, (torque, integrator) in runs.items()}
        medians = interleaved_medians({name: (call, repeat if name.startswith("compiled") else scipy_repeat, 1)
                                       for name, call in calls.items()})
        rows = {}
        for name, call in calls.items():
            result = call()
            rows[name] = {"median_s": medians[name], "steps": result.stats.steps,
                          "accelerations": result.stats.accelerations,
                          "us_per_acceleration": medians[name] / result.stats.accelerations * 1e6,
                          "max_q_difference_rad": float(np.abs(result.q - recorded.q[::10]).max())}
    return rows


def control_markdown(rows: dict) -> str:
    base = rows["compiled, PD + inverse-dynamics feed-forward"]["median_s"]
    lines = ["| run | median ms | × compiled PD + ff | steps | accelerations | µs per acceleration | "
             "max |q - q_PD| [rad] |", "|---|---|---|---|---|---|---|"]
    for name, row in rows.items():
        lines.append(f"| {name} | {row['median_s'] * 1e3:.1f} | {row['median_s'] / base:.2f} | {row['steps']} "
                     f"| {row['accelerations']} | {row['us_per_acceleration']:.2f} | "
                     f"{row['max_q_difference_rad']:.1e} |")
    return "\n".join(lines)


def accel_cost(model, states: int = 10000) -> float:
    """Seconds per acceleration in C (accel_batch over random states)."""
    rng = np.random.default_rng(1)
    x = 0.01 * rng.standard_normal((states, model.ndof))
    xd = 0.1 * rng.standard_normal((states, model.ndof))
    tau = 0.1 * rng.standard_normal((states, model.n_links))
    return median_time(lambda: model.accel_batch(x, xd, tau), 7) / states


def machine() -> dict:
    version = subprocess.run([*compiler_command(), "--version"], capture_output=True, text=True)
    cc = version.stdout.splitlines()[0]
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    import cffi
    import scipy
    return {"cpu": cpu, "cores": os.cpu_count(), "compiler": cc, "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__, "cffi": cffi.__version__}


def markdown(rows: dict, batch_row: dict, accel_s: float) -> str:
    compiled = rows["compiled DOP853"]["median_s"]
    compiled_cpu = rows["compiled DOP853"]["median_cpu_s"]
    lines = ["| integrator | rtol | median ms | × compiled | median CPU ms | × compiled (CPU) | max rel. error "
             "| steps | rejected | accelerations |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, row in rows.items():
        rejected = "" if row["rejected"] is None else row["rejected"]
        lines.append(f"| {name} | {row['rtol']:.1e} | {row['median_s'] * 1e3:.1f} | {row['median_s'] / compiled:.1f} "
                     f"| {row['median_cpu_s'] * 1e3:.1f} | {row['median_cpu_s'] / compiled_cpu:.1f} "
                     f"| {row['max_relative_error']:.1e} | {row['steps']} | {rejected} | {row['accelerations']} |")
    lines.append(f"\nC acceleration: {accel_s * 1e6:.2f} µs per state.")
    seconds = batch_row["seconds"]
    cpu = batch_row["cpu_seconds"]
    lines.append(f"\nBatch of {batch_row['runs']} runs (motor mass ±20 %): "
                 + ", ".join(f"{t} thread{'s' * (t > 1)} {s:.2f} s wall ({cpu[t]:.2f} s CPU)"
                             for t, s in seconds.items())
                 + f"; speed-up {batch_row['speedup']:.2f} on {batch_row['cores']} cores "
                 + "(load average at the start: {:.2f}, {:.2f}, {:.2f}).".format(*batch_row["load_average"]))
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000, help="simulations in the batch")
    parser.add_argument("--repeat", type=int, default=21, help="timed repeats of the compiled run")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--control-only", action="store_true", help="only part 3, position control")
    args = parser.parse_args()
    model = flexarm.build()
    info = machine()
    print(f"Machine: {info['cpu']}, {info['cores']} cores, {info['compiler']}; numpy {info['numpy']}, "
          f"scipy {info['scipy']}, cffi {info['cffi']}\n")
    numbers = {"machine": info}
    if not args.control_only:
        native = flexarm.build(options=CompilerOptions(flags=CompilerOptions().flags + ("-march=native",)))
        rows = manoeuvre(model, args.repeat, native=native)
        accel_s = accel_cost(model)
        batch_row = batch(model, args.runs)
        print(markdown(rows, batch_row, accel_s) + "\n")
        numbers |= {"manoeuvre": rows, "accel_s": accel_s, "batch": batch_row}
    control_rows = position_control(model, args.repeat, scipy_repeat=3)
    print(f"Position control: the PD move over {CONTROL_T_FINAL} s, rtol {RTOL:g}, atol {ATOL:g}\n")
    print(control_markdown(control_rows))
    numbers["position_control"] = control_rows
    if args.json:
        args.json.write_text(json.dumps(numbers, indent=2))


if __name__ == "__main__":
    main()
