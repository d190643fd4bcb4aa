"""Where flexarm's stiffened spin-up differs from Exudyn's beam (issue 10, must-show 3): the table of
README "Faster than the links bend" against the elastica reference.

For Omega_s = 6 and 10 rad/s: the largest difference over the 20 s, relative to the FE peak of
``tests/data/spinup_exudyn.json``, of flexarm's stiffened beam (4 y modes), of the elastica reference
``tests/reference/elastica.py`` cut to second order in the slope (flexarm's formulation in other
coordinates) and with exact kinematics (4 and 6 modes each), and flexarm against the cut model.

Run: ``.venv/bin/python benchmarks/spinup_elastica.py`` (about a minute).
"""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np

import flexarm
from flexarm import constant_torque
from flexarm.prescribed import spin_up

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = json.loads((ROOT / "tests" / "data" / "spinup_exudyn.json").read_text())
_spec = importlib.util.spec_from_file_location("elastica", ROOT / "tests" / "reference" / "elastica.py")
elastica = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(elastica)


def main() -> None:
    beam, ramp = REFERENCE["beam"], REFERENCE["profile"]["ramp_time"]
    model = flexarm.build(flexarm.spin_up_beam(4))
    print("| Ω_s rad/s | flexarm, 4 modes, vs FE | second-order elastica, 4 / 6 modes, vs FE | exact elastica, "
          "4 / 6 modes, vs FE | flexarm vs second-order elastica, 4 modes |\n|---:|---:|---:|---:|---:|")
    for key, run in REFERENCE["runs"].items():
        omega, times, peak = float(run["omega_s"]), np.array(run["t"]), run["peak"]
        fe = np.array(run["tip_deflection"])
        ours = flexarm.simulate(model, constant_torque([0.0]), times[-1], prescribed={1: spin_up(omega, ramp)},
                                integrator="compiled", t_eval=times, rtol=1e-10, atol=1e-12).tip_deflection("y")[:, 0]
        cut, exact = ({modes: elastica.spin_up_tip_deflection(
            beam["length"], beam["EI"], beam["rho_A"], elastica.kane_spin_up(omega, ramp), times, modes=modes,
            points=32, second_order=second_order, rtol=1e-9) for modes in (4, 6)} for second_order in (True, False))
        percent = lambda a, b: f"{100 * np.abs(a - b).max() / peak:.4g} %"
        print(f"| {key} | {percent(ours, fe)} | {percent(cut[4], fe)} / {percent(cut[6], fe)} | "
              f"{percent(exact[4], fe)} / {percent(exact[6], fe)} | {percent(ours, cut[4])} |")


if __name__ == "__main__":
    main()
