"""Simulation benchmark: the paper's 1.2 s manoeuvre with explicit and implicit methods.

The default arm (:func:`flexarm.default_robot`, 8 coordinates) from rest under the experiment's
fitted bang–bang torques (:mod:`flexarm.experiment`), 0..1.2 s sampled at 200 Hz, at rtol 1e-8
(atol 1e-10) with DOP853 (explicit) and Radau, BDF and LSODA (implicit, forward-difference Jacobian
from the C batch). For each method: the median wall time of a few runs, the number of right-hand
side evaluations, and the largest deviation of the hub angles from a DOP853 reference at rtol 1e-11.
Writes a Markdown table to stdout, headed by the machine (CPU, cores, Python, numpy, scipy).

Run from the project root: ``.venv/bin/python benchmarks/simulation.py [--repeat 3]``
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import scipy

import flexarm
from flexarm import experiment

METHODS = ("DOP853", "Radau", "BDF", "LSODA")
RTOL = 1e-8
REFERENCE_RTOL = 1e-11


def timed_run(model, method, rtol=RTOL):
    """Wall time [s] of one run of the experiment, its result and the accel states evaluated."""
    start = time.perf_counter()
    result = experiment.run(model, method=method, rtol=rtol)
    return time.perf_counter() - start, result, result.stats.accelerations


def measure(model, method, repeat, reference):
    """One row: median time over `repeat` runs, states evaluated, hub-angle error [deg]."""
    runs = [timed_run(model, method) for _ in range(repeat)]
    _, result, states = runs[0]
    error = np.degrees(np.max(np.abs(result.q - reference.q)))
    return {"method": method, "seconds": statistics.median(r[0] for r in runs), "states": states,
            "error_deg": error}


def machine():
    """CPU, cores, load average, Python, numpy and scipy of this machine."""
    lines = Path("/proc/cpuinfo").read_text().splitlines()
    cpu = next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")),
               platform.processor())
    load = os.getloadavg()[0]
    return (f"{cpu}, {os.cpu_count()} cores (1-min load average {load:.2f} at the start); Python "
            f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}")


def markdown(rows, repeat):
    """The rows as a Markdown table."""
    head = [f"| method | median time of {repeat} runs [s] | accel states evaluated "
            f"| max hub-angle error vs DOP853 rtol {REFERENCE_RTOL:g} [deg] |",
            "|---|---:|---:|---:|"]
    body = [f"| {r['method']} | {r['seconds']:.3f} | {r['states']} | {r['error_deg']:.2e} |"
            for r in rows]
    return "\n".join(head + body)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per method (default 3)")
    parser.add_argument("--build-dir", type=Path, default=Path("build"))
    args = parser.parse_args()
    model = flexarm.build(build_dir=args.build_dir)
    host = machine()
    reference = experiment.run(model, rtol=REFERENCE_RTOL)
    rows = [measure(model, method, args.repeat, reference) for method in METHODS]
    print(f"Machine: {host}\n")
    print(f"Paper manoeuvre: {model.robot.name}, ndof {model.ndof}, 0..{experiment.T_FINAL} s at "
          f"{experiment.RATE:g} Hz, switch times {experiment.SWITCH_TIMES} s, rtol {RTOL:g}, "
          f"atol 1e-10\n")
    print(markdown(rows, args.repeat))


if __name__ == "__main__":
    main()
