"""The README's strain-gauge example: the paper's three half bridges per link, and the deflection
estimated from them.

The paper's arm (3 in-plane modes per link) under its bang-bang torques for 1.2 s, sampled at 200 Hz;
three half bridges (gauge factor 2, two active gauges on opposite faces) at eta = 0.075, 0.25,
0.45 m on each link, at the faces c = 2 mm (link 1, 4 mm thick) and 0.75 mm (link 2, 1.5 mm thick).
Writes the run with its strain and bridge columns to ``<out>/strain.csv`` and ``<out>/strain.npz``,
and prints per link the condition number of its gauges, the peak strain, and the peak tip deflection
estimated from its three gauges with its largest difference from the model's.

Run: ``.venv/bin/python examples/strain_gauges.py [--out out]``
"""
from __future__ import annotations

import argparse
from pathlib import Path

import flexarm
from flexarm.sensors import GaugeSet, StrainGauges

POSITIONS = (0.075, 0.25, 0.45)   # m; the paper does not give its gauges' positions


def main(out: Path) -> None:
    robot = flexarm.default_robot()
    gauges = [GaugeSet(1, "y", POSITIONS, fibre=2.0e-3, gauge_factor=2.0, arms=2),
              GaugeSet(2, "y", POSITIONS, fibre=0.75e-3, gauge_factor=2.0, arms=2)]
    model = flexarm.build(robot)
    sensors = StrainGauges(model, gauges)
    result = flexarm.simulate(model, flexarm.bang_bang((0.5, 0.1), ((0.3, 0.6), (0.35, 0.7))), 1.2,
                              output_rate=200.0)
    result = sensors.add_to(result)
    out.mkdir(parents=True, exist_ok=True)
    result.save_csv(out / "strain.csv")
    result.save_npz(out / "strain.npz")
    measured = sensors.strain(result.x)
    for g in gauges:
        rows = sensors.rows_of(g)
        estimate = sensors.estimate(g, measured[:, rows])
        tip = estimate.deflection(robot.links[g.link - 1].length)
        difference = abs(tip - result.tip_deflection("y")[:, g.link - 1]).max()
        print(f"link {g.link}: condition {estimate.condition:.1f}, peak strain "
              f"{1e6 * abs(measured[:, rows]).max():.0f} microstrain, peak tip deflection "
              f"{1e3 * abs(tip).max():.2f} mm (model's: {difference:.1e} m apart)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out"))
    main(parser.parse_args().out)
