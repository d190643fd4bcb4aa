"""Where the ensemble's lanes stop paying on long arms (``compiled_integrator.LANES_MAX_NDOF``).

The lanes always assemble I and factor it (L D L^T), also for arms whose ``accel`` uses the articulated
solve. For planar default arms of several lengths (3 modes per link): 8 free vibrations of 0.3 s (random
joint rates, no torque, DOP853 at the default tolerances) integrated with each run alone (``lanes=1``)
and in 4 lanes, the two taking turns on one thread (CPU time, the fastest of the rounds), and the
largest difference of the lanes' coordinates from the runs alone. With ``--accuracy`` also both
accelerations of random states against a solve of I xdd = Re refined with long-double residuals, and
cond(I): on a long arm the lanes and the articulated solve differ by rounding times I's conditioning.
Run: ``.venv/bin/python benchmarks/lanes_long_arms.py [--links 3 8 10] [--rounds 3] [--accuracy]``
"""
from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

import flexarm
from flexarm.arms import default_arm
from flexarm.compiled_integrator import simulate_batch
from flexarm.torques import TorqueTable
from generation import machine, random_states

RUNS = 8
T_FINAL = 0.3


def batch_times(model, robot, rounds: int) -> dict:
    """{lanes: (fastest CPU seconds, steps of all runs)} and the lanes' largest relative difference."""
    rng = np.random.default_rng(1)
    joints = np.isin(np.arange(model.ndof), model.joint_indices)
    xd0s = rng.uniform(-0.5, 0.5, (RUNS, model.ndof)) * joints
    no_torque = TorqueTable(np.array([0.0, 1.0]), np.zeros((2, model.n_links)))
    times, results = {1: [], 4: []}, {}
    for _ in range(rounds):
        for lanes in (1, 4):
            start = time.process_time()
            results[lanes] = simulate_batch(model, [robot] * RUNS, no_torque, T_FINAL, xd0s=xd0s,
                                            lanes=lanes, threads=1)
            times[lanes].append(time.process_time() - start)
    difference = max(np.abs(a.x - b.x).max() / np.abs(a.x).max() for a, b in zip(results[1], results[4]))
    return {lanes: (min(times[lanes]), sum(r.stats.steps for r in results[lanes])) for lanes in (1, 4)}, difference


def refined_solution(model, x, xd, tau, sweeps: int = 3) -> np.ndarray:
    """I^-1 Re by LAPACK, refined with residuals computed in long double."""
    inertia, rhs = model.mass_matrix(x), model.rhs(x, xd, tau)
    solution = np.linalg.solve(inertia, rhs)
    for _ in range(sweeps):
        residual = rhs.astype(np.longdouble) - inertia.astype(np.longdouble) @ solution.astype(np.longdouble)
        solution = solution + np.linalg.solve(inertia, residual.astype(float))
    return solution


def accuracy(model, states: int = 50) -> dict:
    """Largest cond(I) and largest error (relative to the largest entry) of each solve's accelerations."""
    x, xd, tau = random_states(model, states)
    alone, lanes = model.accel_batch(x, xd, tau, lanes=1), model.accel_batch(x, xd, tau, lanes=4)
    worst = {"cond": 0.0, "alone": 0.0, "lanes": 0.0}
    for k in range(states):
        reference = refined_solution(model, x[k], xd[k], tau[k])
        scale = np.abs(reference).max()
        worst["cond"] = max(worst["cond"], np.linalg.cond(model.mass_matrix(x[k])))
        worst["alone"] = max(worst["alone"], np.abs(alone[k] - reference).max() / scale)
        worst["lanes"] = max(worst["lanes"], np.abs(lanes[k] - reference).max() / scale)
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--links", type=int, nargs="+", default=[3, 8, 10])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--accuracy", action="store_true")
    args = parser.parse_args()
    print(machine())
    print("| links | coordinates | alone: CPU s, steps | 4 lanes: CPU s, steps | lanes / alone | "
          "largest difference |" + (" max cond(I) | error alone | error lanes |" if args.accuracy else ""))
    print("|---:|---:|---:|---:|---:|---:|" + ("---:|---:|---:|" if args.accuracy else ""))
    with tempfile.TemporaryDirectory() as build_dir:
        for n_links in args.links:
            robot = default_arm(n_links, 3)
            model = flexarm.build(robot, build_dir=build_dir)
            times, difference = batch_times(model, robot, args.rounds)
            row = (f"| {n_links} | {model.ndof} | {times[1][0]:.3f}, {times[1][1]} | {times[4][0]:.3f}, "
                   f"{times[4][1]} | {times[4][0] / times[1][0]:.2f} | {difference:.1e} |")
            if args.accuracy:
                worst = accuracy(model)
                row += f" {worst['cond']:.1e} | {worst['alone']:.1e} | {worst['lanes']:.1e} |"
            print(row, flush=True)


if __name__ == "__main__":
    main()
