"""What the compiled integrator's sample outputs cost, and strain gauges in C against numpy afterwards.

The paper's arm (three y modes per link) over its 1.2 s manoeuvre with DOP853 (rtol 1e-8), samples at
``--rate`` Hz. Variants, measured side by side in one session, in interleaved turns (CPU time, the
minimum over the turns is quoted and the ratio to the plain run):

  plain         the run without outputs
  gauges in C   six gauges (three per link) as a matrix applied in C at every sample row
  gauges after  the plain run, then StrainGauges.add_to (one numpy product over the samples)
  all in C      every kinematics kind, two mid-link accelerometers and the six gauges in C
  all after     the plain run, then with_kinematics with the same spec (a Python loop over samples)

Run from the project root: ``.venv/bin/python benchmarks/sample_outputs.py [--rate 2000] [--turns 7]``
"""
from __future__ import annotations

import argparse
import os
import time

import flexarm
from flexarm import experiment
from flexarm.arms import default_arm
from flexarm.kinematics import KINEMATIC_OUTPUTS, Accelerometer, SampleOutputs, with_kinematics
from flexarm.sensors import GaugeSet, StrainGauges

GAUGES = tuple(GaugeSet(link, "y", (0.05, 0.15, 0.25), fibre=0.002) for link in (1, 2))
POINTS = (Accelerometer(1, 0.25), Accelerometer(2, 0.25, (0.0, 0.0, 0.01)))


def variants(model, torque, rate):
    """{name: callable} of the variants of the module docstring."""
    def run(outputs=None):
        return flexarm.simulate(model, torque, 1.2, integrator="compiled", output_rate=rate, outputs=outputs)
    everything = SampleOutputs(KINEMATIC_OUTPUTS, POINTS, GAUGES)
    gauges = StrainGauges(model, GAUGES)
    return {"plain": run,
            "gauges in C": lambda: run(SampleOutputs(gauges=GAUGES)),
            "gauges after": lambda: gauges.add_to(run()),
            "all in C": lambda: run(everything),
            "all after": lambda: with_kinematics(run(), model, everything)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=2000.0, help="output rate [Hz] (default 2000)")
    parser.add_argument("--turns", type=int, default=7, help="interleaved turns (default 7)")
    args = parser.parse_args()
    model = flexarm.build(default_arm(2, 3), build_dir="build")
    cases = variants(model, experiment.paper_torque(), args.rate)
    times = {name: [] for name in cases}
    for _ in range(args.turns):
        for name, case in cases.items():
            start = time.process_time()
            case()
            times[name].append(time.process_time() - start)
    best = {name: min(values) for name, values in times.items()}
    print(f"load average {os.getloadavg()}, {args.turns} turns, output rate {args.rate:g} Hz, "
          f"{int(1.2 * args.rate) + 1} samples")
    print(f"{'variant':<14} {'min CPU [ms]':>12} {'/ plain':>8}")
    for name, value in best.items():
        print(f"{name:<14} {1e3 * value:12.2f} {value / best['plain']:8.2f}")


if __name__ == "__main__":
    main()
