"""Ensembles in SIMD lanes (issue 15): the W-wide acceleration and the ensemble integrator.

1. Per state: ``model.accel_batch`` state by state (the scalar code) against the same batch in lanes
   of 4 (AVX2) and 2 (SSE2), CPU time, the variants taking turns (medians over the rounds), and their
   largest difference; and the W = 4 code as printed (GCC/Clang vector extensions) against the same
   statements as plain loops over the lanes that gcc vectorises (:func:`lane_loops`).
2. A batch of paper manoeuvres on the default arm (experiment.paper_torque over 1.2 s, link 1's
   motor mass spread over ±20 %, DOP853 at rtol 1e-8, atol 1e-10, as ``compiled_simulation.batch``):
   ``simulate_batch`` with ``lanes=1`` (each run alone, today's batch) against the ensemble
   (``lanes=None``: the CPU's widest) on the same threads, in turns; wall and CPU time, the steps
   and accelerations of all runs, and the largest difference of the ensemble's runs from the scalar
   ones (each coordinate relative to its largest value). With ``--portable``, a third variant in
   the same turns: each run alone in the portable scalar code (a second build with
   ``-DFLEXARM_NO_CLONES``: no AVX2 copies of the hot routines, the code issue 15 was filed
   against), so that one run gives the ensemble's ratio against both.

Run: ``.venv/bin/python benchmarks/ensemble.py [--runs 1000] [--rounds 3] [--threads N] [--portable]
[--json out.json]``
"""
from __future__ import annotations

import argparse
import ctypes
import json
import os
import re
import statistics
import subprocess
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import flexarm
from flexarm import experiment
from flexarm.compile import CompilerOptions, compiler_command
from flexarm.compiled_integrator import simulate_batch
from flexarm.generator.c_printer import sincos_source
from flexarm.parameters import parameter_values

RTOL, ATOL = 1e-8, 1e-10


def cpu_medians(runs: dict, rounds: int) -> dict:
    """Median CPU seconds (this process, every thread) and wall seconds of each ``name: function``,
    one call of each per round, in turns."""
    cpu, wall = {name: [] for name in runs}, {name: [] for name in runs}
    for _ in range(rounds):
        for name, function in runs.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            function()
            wall[name].append(time.perf_counter() - start)
            cpu[name].append(time.process_time() - start_cpu)
    return {name: {"cpu_s": statistics.median(cpu[name]), "wall_s": statistics.median(wall[name])}
            for name in runs}


def accel_per_state(model, n_states: int = 4000, calls: int = 50, rounds: int = 7, portable=None) -> dict:
    """CPU µs per state of accel_batch with lanes 1, 2, 4 (random states; turns, medians): the
    vector extensions' code, SoA packing of the states included; and lanes 1 of `portable` (the
    scalar code without AVX2 copies) when given."""
    rng = np.random.default_rng(3)
    joints = np.isin(np.arange(model.ndof), model.joint_indices)
    x = rng.uniform(-np.pi, np.pi, (n_states, model.ndof)) * np.where(joints, 1.0, 0.01)
    xd, tau = rng.uniform(-2, 2, (n_states, model.ndof)), rng.uniform(-1, 1, (n_states, model.n_links))
    builds = {f"lanes {lanes}": (model, lanes) for lanes in (1, 4, 2)}
    if portable is not None:
        builds["lanes 1, portable"] = (portable, 1)
    runs = {name: (lambda m=m, w=w: [m.accel_batch(x, xd, tau, lanes=w) for _ in range(calls)])
            for name, (m, w) in builds.items()}
    medians = cpu_medians(runs, rounds)
    scalar = model.accel_batch(x, xd, tau)
    return {name: {"cpu_us_per_state": medians[name]["cpu_s"] / calls / n_states * 1e6,
                   "max_abs_difference": float(np.abs(m.accel_batch(x, xd, tau, lanes=w) - scalar).max())}
            for name, (m, w) in builds.items()}


DRIVER = r"""
#include <string.h>
/* reps evaluations of w4_accel on one group: in = x, xd [NDOF*W], tau [NLINKS*W], p [NPARAMS]
 * (structure of arrays), out = xdd [NDOF*W]; the first lane's status. */
int flexarm_bench(int reps, const double *in, double *out)
{
    VD x[NDOF], xd[NDOF], tau[%(prefix)sNLINKS], p[%(prefix)sNPARAMS], xdd[NDOF];
    VL status;
    memcpy(x, in, sizeof(x));
    memcpy(xd, in + NDOF * W, sizeof(xd));
    memcpy(tau, in + 2 * NDOF * W, sizeof(tau));
    for (int k = 0; k < %(prefix)sNPARAMS; ++k)
        p[k] = SPLAT(in[(2 * NDOF + %(prefix)sNLINKS) * W + k]);
    for (int r = 0; r < reps; ++r) {
        %(prefix)sw4_accel(x, xd, tau, p, xdd, &status);
        __asm__ volatile("" ::: "memory");
    }
    memcpy(out, xdd, sizeof(xdd));
    return (int)status[0];
}
"""


def lane_loops(text: str, prefix: str) -> str:
    """The W = 4 translation unit with its dynamics as plain loops over the lanes: each part's body
    one loop ``for l < W`` of the scalar statements on lane l (doubles, the scalar fa_sincos, libm),
    for gcc to vectorise."""
    head, _, rest = text.partition(f"static void {prefix}w4_gen_dynamics_part0")
    rest = f"static void {prefix}w4_gen_dynamics_part0" + rest
    body_end = rest.index(f"void {prefix}w4_gen_dynamics(")
    parts, tail = rest[:body_end], rest[body_end:]
    parts = re.sub(r"\b(x|xd|tau|p|w|I|Re)\[(\d+)\]", r"\1[\2][l]", parts)
    parts = parts.replace("\n    const VD ", "\n    const double ").replace("SPLAT(", "(")
    parts = re.sub(r"    VD (\w+), (\w+);\n    lane_fa_sincos\((.*), &\1, &\2\);",
                   r"    double \1, \2;\n    fa_sincos(\3, &\1, &\2);", parts)
    parts = re.sub(r"\blane_(\w+)\(", r"\1(", parts)
    parts = parts.replace(")\n{\n", ")\n{\n    for (int l = 0; l < W; ++l) {\n").replace("\n}\n", "\n    }\n}\n")
    return head + sincos_source() + parts + tail


def printing_variants(model, reps: int = 20000, rounds: int = 7) -> dict:
    """CPU µs per state of the W = 4 dynamics + solve as printed (vector extensions) against the
    same statements as plain loops over the lanes, each compiled alone with the project's flags,
    one group of 4 states evaluated `reps` times per round, in turns; and whether they agree."""
    prefix = model.c_prefix
    text = (model.info.directory / f"{prefix}wide4.c").read_text()
    rng = np.random.default_rng(4)
    n_in = (2 * model.ndof + model.n_links) * 4
    inputs = np.concatenate([rng.uniform(-0.5, 0.5, n_in), model.parameters])
    functions, outputs = {}, {}
    with tempfile.TemporaryDirectory() as scratch:
        for name, source in (("vector extensions", text), ("loops over the lanes", lane_loops(text, prefix))):
            c_file, library = Path(scratch) / f"{len(functions)}.c", Path(scratch) / f"{len(functions)}.so"
            c_file.write_text(source + DRIVER % {"prefix": prefix})
            subprocess.run([*compiler_command(), *CompilerOptions().flags, f"-I{model.info.directory}", "-shared",
                            str(c_file), "-o", str(library), "-lm"], check=True)
            function = ctypes.CDLL(str(library)).flexarm_bench
            function.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double)]
            out = np.zeros(4 * model.ndof)
            pointers = (inputs.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                        out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
            functions[name] = (lambda f=function, ptr=pointers: f(reps, *ptr))
            outputs[name] = out
        medians = cpu_medians(functions, rounds)
    first, second = outputs.values()
    return {name: {"cpu_us_per_state": medians[name]["cpu_s"] / reps / 4 * 1e6} for name in functions} | \
        {"max_abs_difference": float(np.abs(first - second).max())}


def paper_parameters(model, runs: int) -> list:
    """The parameter arrays of `runs` paper arms with link 1's motor mass over ±20 %."""
    base = model.robot
    motor = base.links[0].tip_mass
    factors = np.random.default_rng(5).uniform(0.8, 1.2, runs)
    return [parameter_values(replace(base, links=(replace(base.links[0], tip_mass=motor * f), *base.links[1:])),
                             model.structure) for f in factors]


def max_relative_difference(results, references) -> float:
    return float(max(np.max(np.abs(a.x - b.x).max(axis=0) / np.abs(b.x).max(axis=0))
                     for a, b in zip(results, references)))


PORTABLE = "each run alone, portable scalar code (-DFLEXARM_NO_CLONES)"
"""The name of the optional third variant of :func:`batch`."""


def portable_build(model, build_dir):
    """The same model built with ``-DFLEXARM_NO_CLONES`` (the scalar code without its AVX2 copies)."""
    flags = CompilerOptions().flags + ("-DFLEXARM_NO_CLONES",)
    return flexarm.build(model.robot, build_dir=build_dir, options=CompilerOptions(flags=flags))


def batch(model, runs: int, rounds: int = 3, threads: int | None = None, portable=None) -> dict:
    """The batch of paper manoeuvres: each run alone (lanes=1) against the ensemble, in turns; and
    each run alone in `portable` (the :func:`portable_build` of `model`) when given."""
    threads = threads or os.cpu_count() or 1
    parameters, torque = paper_parameters(model, runs), experiment.paper_torque()
    width = int(model.c_symbol("lane_width")())
    variants = {"simulate_batch, each run alone (lanes=1)": (model, 1), f"ensemble (lanes={width})": (model, width)}
    if portable is not None:
        variants[PORTABLE] = (portable, 1)
    calls = {name: (lambda m=m, w=w: simulate_batch(m, parameters, torque, experiment.T_FINAL, rtol=RTOL,
                                                     atol=ATOL, threads=threads, lanes=w))
             for name, (m, w) in variants.items()}
    load = os.getloadavg()
    medians = cpu_medians(calls, rounds)
    results = {name: call() for name, call in calls.items()}
    scalar = results[next(iter(variants))]
    rows = {name: {**medians[name], "lanes": variants[name][1],
                   "steps": sum(r.stats.steps for r in result),
                   "accelerations": sum(r.stats.accelerations for r in result),
                   "max_relative_difference": max_relative_difference(result, scalar)}
            for name, result in results.items()}
    alone, ensemble = (rows[name] for name in list(variants)[:2])
    out = {"runs": runs, "threads": threads, "rounds": rounds, "load_average": load,
           "load_average_after": os.getloadavg(), "rows": rows,
           "cpu_ratio": alone["cpu_s"] / ensemble["cpu_s"], "wall_ratio": alone["wall_s"] / ensemble["wall_s"],
           "extra_steps": ensemble["steps"] / alone["steps"] - 1.0}
    if portable is not None:
        out["cpu_ratio_portable"] = rows[PORTABLE]["cpu_s"] / ensemble["cpu_s"]
        out["wall_ratio_portable"] = rows[PORTABLE]["wall_s"] / ensemble["wall_s"]
    return out


def section(model, runs: int, rounds: int = 3, threads: int | None = None, portable=None) -> dict:
    return {"accel": accel_per_state(model, portable=portable), "printing": printing_variants(model),
            "batch": batch(model, runs, rounds, threads, portable)}


def markdown(result: dict) -> str:
    accel, b = result["accel"], result["batch"]
    scalar = accel["lanes 1"]["cpu_us_per_state"]
    lines = ["| acceleration of the default arm | CPU µs/state | × scalar | max abs. difference |",
             "|---|---|---|---|"]
    lines += [f"| accel_batch, {name} | {row['cpu_us_per_state']:.3f} | {scalar / row['cpu_us_per_state']:.2f} "
              f"| {row['max_abs_difference']:.1e} |" for name, row in accel.items()]
    printing = result["printing"]
    vector, loops = (printing[name]["cpu_us_per_state"] for name in ("vector extensions", "loops over the lanes"))
    lines += ["", f"W = 4 dynamics + solve, one group evaluated repeatedly: vector extensions {vector:.3f} µs per "
              f"state, the same statements as plain loops over the lanes {loops:.3f} µs ({loops / vector:.2f}× "
              f"slower; largest difference {printing['max_abs_difference']:.1e})."]
    lines += ["", f"| batch of {b['runs']} paper manoeuvres, {b['threads']} threads | wall s | CPU s | steps | "
              "accelerations | max rel. difference from lanes=1 |", "|---|---|---|---|---|---|"]
    lines += [f"| {name} | {row['wall_s']:.2f} | {row['cpu_s']:.2f} | {row['steps']} | {row['accelerations']} | "
              f"{row['max_relative_difference']:.1e} |" for name, row in b["rows"].items()]
    load = ", ".join(f"{v:.1f}" for v in b["load_average"])
    after = ", ".join(f"{v:.1f}" for v in b.get("load_average_after", ()))
    portable = (f"; against each run alone in the portable scalar code {b['cpu_ratio_portable']:.2f}× in CPU "
                f"time, {b['wall_ratio_portable']:.2f}× in wall time" if "cpu_ratio_portable" in b else "")
    lines += ["", f"Ensemble against each run alone: {b['cpu_ratio']:.2f}× in CPU time, {b['wall_ratio']:.2f}× "
              f"in wall time{portable}; the groups take {100 * b['extra_steps']:.1f} % more steps than the runs "
              f"alone (medians of {b['rounds']} rounds in turns; load average at the start {load}"
              + (f", at the end {after}" if after else "") + ")."]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, help="threads of every batch (default: the CPU count)")
    parser.add_argument("--portable", action="store_true",
                        help="also time each run alone in the portable scalar code (-DFLEXARM_NO_CLONES)")
    parser.add_argument("--build-dir", default="build/bench")
    parser.add_argument("--json")
    args = parser.parse_args()
    model = flexarm.build(build_dir=args.build_dir)          # the default arm, as bench.py's simulations
    portable = portable_build(model, args.build_dir) if args.portable else None
    result = section(model, args.runs, args.rounds, args.threads, portable)
    print(markdown(result))
    if args.json:
        with open(args.json, "w") as stream:
            json.dump(result, stream, indent=1)


if __name__ == "__main__":
    main()
