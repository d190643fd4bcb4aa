"""Time to compute the default arm's modes and modal integrals (issue 2's figure).

Median over repeated runs of :func:`flexarm.modes.all_link_modes` and
:func:`flexarm.modal_integrals.link_integrals` (which solves the modes again and integrates) for every
link of the embedded paper arm, and of :func:`flexarm.parameters.parameter_values` (the whole runtime
parameter array). Run: ``.venv/bin/python benchmarks/modes.py``
"""
from __future__ import annotations

import statistics
import time

import flexarm
from flexarm import modal_integrals, modes
from flexarm.modal_integrals import link_integrals
from flexarm.modes import all_link_modes
from flexarm.parameters import parameter_values


def median_ms(function, repeat: int = 21) -> float:
    """Median milliseconds of ``function()``, each run with the caches of the modes (by undamped
    link) and of a robot's link integrals emptied first, so that every run solves and integrates."""
    samples = []
    for _ in range(repeat):
        modes._solved_modes.cache_clear()
        modal_integrals._cached_integrals.cache_clear()
        start = time.perf_counter()
        function()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples) * 1e3


def main() -> None:
    robot = flexarm.default_robot()
    print("| step (paper arm, 2 links x 3 Timoshenko y modes) | median [ms] |\n|---|---:|")
    print(f"| modes of both links | {median_ms(lambda: [all_link_modes(l) for l in robot.links]):.2f} |")
    print(f"| modes + modal integrals of both links | {median_ms(lambda: [link_integrals(l) for l in robot.links]):.2f} |")
    print(f"| full runtime parameter array | {median_ms(lambda: parameter_values(robot)):.2f} |")
    for i, link in enumerate(robot.links, start=1):
        hz = ", ".join(f"{m.omega / 6.283185307179586:.4g}" for m in all_link_modes(link))
        print(f"\nlink {i} natural frequencies [Hz]: {hz}")


if __name__ == "__main__":
    main()
