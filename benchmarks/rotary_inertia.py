"""What the absolute rotary-inertia convention costs the default arm, against the paper's.

The same arm built twice, ``flexarm.default_robot()`` (``rotary_inertia = "absolute"``) and
:func:`flexarm.experiment.paper_robot` (``"paper"``), timed side by side in one process, the runs
taking turns (:func:`compiled_simulation.interleaved_medians`): the generated operations (of the
dynamics routines, and of all routines with the kinematics), the acceleration per state in one C
batch of 20,000 random states, and the paper's 1.2 s manoeuvre with the compiled DOP853 (rtol 1e-8). Run: ``.venv/bin/python benchmarks/rotary_inertia.py``
"""
from __future__ import annotations

import json

import numpy as np

import flexarm
from flexarm import experiment
from compiled_simulation import interleaved_medians

STATES = 20_000

KINEMATICS = ("poses", "frame_velocities", "ee_jacobian", "tip_accelerations")
"""The kinematics routines; the others (dynamics, mass matrix, potential, tips) are the dynamics."""


def operations(model) -> tuple[int, int]:
    """The generated operations of the dynamics routines and of all routines (model.json's counts)."""
    counts = json.loads((model.info.directory / "model.json").read_text())["op_count"]
    return sum(n for name, n in counts.items() if name not in KINEMATICS), sum(counts.values())


def main() -> None:
    rng = np.random.default_rng(0)
    models = {"absolute": flexarm.build(flexarm.default_robot()), "paper": flexarm.build(experiment.paper_robot())}
    table = experiment.paper_torque()
    runs = {}
    for name, model in models.items():
        x, xd = (0.01 * rng.standard_normal((STATES, model.ndof)) for _ in range(2))
        tau = 0.1 * rng.standard_normal((STATES, model.n_links))
        runs[f"{name} batch"] = (lambda m=model, a=(x, xd, tau): m.accel_batch(*a), 15, 1)
        runs[f"{name} manoeuvre"] = (lambda m=model: flexarm.simulate(m, table, 1.2, integrator="compiled"), 15, 1)
    medians = interleaved_medians(runs)
    print("| convention | operations (dynamics routines) | operations (all routines) | "
          "accel per state, C batch [µs] | 1.2 s manoeuvre, compiled [ms] |")
    print("|---|---:|---:|---:|---:|")
    for name, model in models.items():
        dynamics, total = operations(model)
        print(f"| {name} | {dynamics} | {total} | {medians[f'{name} batch'] / STATES * 1e6:.3f} | "
              f"{medians[f'{name} manoeuvre'] * 1e3:.2f} |")


if __name__ == "__main__":
    main()
