"""Ensembles in SIMD lanes (issue 15): the W-wide acceleration and the ensemble integrator.

1. Per state: ``model.accel_batch`` state by state (the scalar code) against the same batch in lanes
   of 4 (AVX2) and 2 (SSE2), CPU time, the variants taking turns (medians over the rounds), and their
   largest difference.
2. A batch of paper manoeuvres on the default arm (experiment.paper_torque over 1.2 s, link 1's
   motor mass spread over ±20 %, DOP853 at rtol 1e-8, atol 1e-10, as ``compiled_simulation.batch``):
   ``simulate_batch`` with ``lanes=1`` (each run alone, today's batch) against the ensemble
   (``lanes=None``: the CPU's widest) on the same threads, in turns; wall and CPU time, the steps
   and accelerations of all runs, and the largest difference of the ensemble's runs from the scalar
   ones (each coordinate relative to its largest value).

Run: ``.venv/bin/python benchmarks/ensemble.py [--runs 1000] [--rounds 3] [--json out.json]``
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from dataclasses import replace

import numpy as np

import flexarm
from flexarm import experiment
from flexarm.compiled_integrator import simulate_batch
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


def accel_per_state(model, n_states: int = 4000, calls: int = 50, rounds: int = 7) -> dict:
    """CPU µs per state of accel_batch with lanes 1, 2, 4 (random states; turns, medians): the
    vector extensions' code, SoA packing of the states included."""
    rng = np.random.default_rng(3)
    joints = np.isin(np.arange(model.ndof), model.joint_indices)
    x = rng.uniform(-np.pi, np.pi, (n_states, model.ndof)) * np.where(joints, 1.0, 0.01)
    xd, tau = rng.uniform(-2, 2, (n_states, model.ndof)), rng.uniform(-1, 1, (n_states, model.n_links))
    runs = {lanes: (lambda w=lanes: [model.accel_batch(x, xd, tau, lanes=w) for _ in range(calls)])
            for lanes in (1, 4, 2)}
    medians = cpu_medians(runs, rounds)
    scalar = model.accel_batch(x, xd, tau)
    return {f"lanes {lanes}": {"cpu_us_per_state": medians[lanes]["cpu_s"] / calls / n_states * 1e6,
                               "max_abs_difference": float(np.abs(model.accel_batch(x, xd, tau, lanes=lanes)
                                                                  - scalar).max())}
            for lanes in runs}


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


def batch(model, runs: int, rounds: int = 3, threads: int | None = None) -> dict:
    """The batch of paper manoeuvres: each run alone (lanes=1) against the ensemble, in turns."""
    threads = threads or os.cpu_count() or 1
    parameters, torque = paper_parameters(model, runs), experiment.paper_torque()
    width = int(model.c_symbol("lane_width")())
    variants = {"simulate_batch, each run alone (lanes=1)": 1, f"ensemble (lanes={width})": width}
    calls = {name: (lambda w=w: simulate_batch(model, parameters, torque, experiment.T_FINAL, rtol=RTOL,
                                               atol=ATOL, threads=threads, lanes=w))
             for name, w in variants.items()}
    load = os.getloadavg()
    medians = cpu_medians(calls, rounds)
    results = {name: call() for name, call in calls.items()}
    scalar = results[next(iter(variants))]
    rows = {name: {**medians[name], "lanes": variants[name],
                   "steps": sum(r.stats.steps for r in result),
                   "accelerations": sum(r.stats.accelerations for r in result),
                   "max_relative_difference": max_relative_difference(result, scalar)}
            for name, result in results.items()}
    alone, ensemble = (rows[name] for name in variants)
    return {"runs": runs, "threads": threads, "rounds": rounds, "load_average": load, "rows": rows,
            "cpu_ratio": alone["cpu_s"] / ensemble["cpu_s"], "wall_ratio": alone["wall_s"] / ensemble["wall_s"],
            "extra_steps": ensemble["steps"] / alone["steps"] - 1.0}


def section(model, runs: int, rounds: int = 3) -> dict:
    return {"accel": accel_per_state(model), "batch": batch(model, runs, rounds)}


def markdown(result: dict) -> str:
    accel, b = result["accel"], result["batch"]
    scalar = accel["lanes 1"]["cpu_us_per_state"]
    lines = ["| acceleration of the default arm | CPU µs/state | × scalar | max abs. difference |",
             "|---|---|---|---|"]
    lines += [f"| accel_batch, {name} | {row['cpu_us_per_state']:.3f} | {scalar / row['cpu_us_per_state']:.2f} "
              f"| {row['max_abs_difference']:.1e} |" for name, row in accel.items()]
    lines += ["", f"| batch of {b['runs']} paper manoeuvres, {b['threads']} threads | wall s | CPU s | steps | "
              "accelerations | max rel. difference from lanes=1 |", "|---|---|---|---|---|---|"]
    lines += [f"| {name} | {row['wall_s']:.2f} | {row['cpu_s']:.2f} | {row['steps']} | {row['accelerations']} | "
              f"{row['max_relative_difference']:.1e} |" for name, row in b["rows"].items()]
    load = ", ".join(f"{v:.1f}" for v in b["load_average"])
    lines += ["", f"Ensemble against each run alone: {b['cpu_ratio']:.2f}× in CPU time, {b['wall_ratio']:.2f}× "
              f"in wall time; the groups take {100 * b['extra_steps']:.1f} % more steps than the runs alone "
              f"(medians of {b['rounds']} rounds in turns; load average at the start {load})."]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--build-dir", default="build/bench")
    parser.add_argument("--json")
    args = parser.parse_args()
    model = flexarm.build(build_dir=args.build_dir)          # the default arm, as bench.py's simulations
    result = section(model, args.runs, args.rounds)
    print(markdown(result))
    if args.json:
        with open(args.json, "w") as stream:
            json.dump(result, stream, indent=1)


if __name__ == "__main__":
    main()
