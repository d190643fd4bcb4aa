"""What geometric stiffening costs the default arm, against the paper's model.

The same arm built twice, ``flexarm.default_robot()`` (the paper's model) and the same with
``geometric_stiffening = True`` (docs/model.md, "Geometric stiffening"), timed side by side in one
process, the runs taking turns: the operations of the generated routines, the acceleration per
state in one C batch of 20,000 random states (:func:`generation.random_states`), and the paper's
1.2 s manoeuvre with the compiled DOP853 (rtol 1e-8). Times are CPU seconds of this process
(``time.process_time``), the fastest and the median of 15 turns: on a machine shared with other jobs
wall times mostly measure the waits. ``--baseline DIR ...`` adds models built earlier (build
directories, e.g. by an older generator, loaded with :func:`flexarm.load`) to the same turns, so that
a change of the generator is measured before and after in one run.
Run: ``.venv/bin/python benchmarks/stiffening.py [--baseline build/old/paper_2link-... ...]``
"""
from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace
from pathlib import Path

import flexarm
from flexarm import experiment
from generation import random_states

STATES = 20_000
TURNS = 15


def models(baselines=()) -> dict:
    """The default arm without and with stiffening, built (or loaded from the build cache), and the
    models of the ``baselines`` build directories, named "baseline <directory name>"."""
    paper = flexarm.default_robot()
    stiffened = replace(paper, geometric_stiffening=True, name=f"{paper.name}-stiffened")
    built = {"paper's model": flexarm.build(paper), "stiffened": flexarm.build(stiffened)}
    built.update({f"baseline {Path(directory).name}": flexarm.load(directory) for directory in baselines})
    return built


def cpu_times(runs: dict) -> dict:
    """(fastest, median) CPU seconds of each ``name: function``, the runs taking turns."""
    samples = {name: [] for name in runs}
    for _ in range(TURNS):
        for name, function in runs.items():
            start = time.process_time()
            function()
            samples[name].append(time.process_time() - start)
    return {name: (min(values), statistics.median(values)) for name, values in samples.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", nargs="+", default=(), metavar="DIR",
                        help="build directories of earlier builds of the default arm to time in the same turns")
    built, table = models(parser.parse_args().baseline), experiment.paper_torque()
    states = random_states(built["paper's model"], STATES)
    runs = {}
    for name, model in built.items():
        runs[f"{name} batch"] = lambda m=model: m.accel_batch(*states)
        runs[f"{name} manoeuvre"] = lambda m=model: flexarm.simulate(m, table, 1.2, integrator="compiled")
    times = cpu_times(runs)
    print("| model | operations (all routines) | accel per state, C batch [µs]: fastest, median | "
          "1.2 s manoeuvre, compiled [ms]: fastest, median |")
    print("|---|---:|---:|---:|")
    for name, model in built.items():
        batch, manoeuvre = times[f"{name} batch"], times[f"{name} manoeuvre"]
        print(f"| {name} | {model.info.op_count} | {batch[0] / STATES * 1e6:.3f}, {batch[1] / STATES * 1e6:.3f} | "
              f"{manoeuvre[0] * 1e3:.1f}, {manoeuvre[1] * 1e3:.1f} |")
    for what in ("batch", "manoeuvre"):
        ratio = times[f"stiffened {what}"][0] / times[f"paper's model {what}"][0]
        print(f"\nstiffened / paper's model, {what} (fastest): {ratio:.2f}")


if __name__ == "__main__":
    main()
