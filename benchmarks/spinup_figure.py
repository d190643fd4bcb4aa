"""Figure of the spin-up beam (Kane, Ryan & Banerjee 1987): flexarm with and without geometric
stiffening against Exudyn's geometrically exact Cable2D beam (``tests/data/spinup_exudyn.json``, made by
``benchmarks/spinup_exudyn.py``).

The beam (L = 10 m, EI = 1.4e4 N m^2, rho A = 1.2 kg/m) is spun up along the profile of
:func:`flexarm.prescribed.spin_up` (Ts = 15 s) to 6 and 10 rad/s, above its first bending frequency
3.80 rad/s: without stiffening the deflection diverges, with it it follows the FE curve. Prints the
largest difference to the FE run, relative to its peak.

Run: ``.venv/bin/python benchmarks/spinup_figure.py [--modes 4] [--out out/spinup]`` (the plot extra).
"""
from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import numpy as np

import flexarm
from flexarm import constant_torque
from flexarm.prescribed import spin_up

REFERENCE = Path(__file__).resolve().parents[1] / "tests" / "data" / "spinup_exudyn.json"


def flexarm_run(model, omega, profile, times):
    """flexarm's tip deflection at `times` (NaN after a divergence's failure), ndarray (N,)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)     # the unstiffened run's warning: expected
        try:
            result = flexarm.simulate(model, constant_torque([0.0]), profile["t_final"], t_eval=times,
                                      prescribed={1: spin_up(omega, profile["ramp_time"])}, integrator="compiled",
                                      rtol=1e-10, atol=1e-12)
        except flexarm.SimulationError as error:
            result = error.partial
    deflection = np.full(len(times), np.nan)
    deflection[:len(result.t)] = result.tip_deflection("y")[:, 0]
    return deflection


def main() -> None:
    import matplotlib    # the plot extra
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--modes", type=int, default=4, help="in-plane modes of the beam")
    parser.add_argument("--out", type=Path, default=Path("out/spinup"))
    args = parser.parse_args()
    reference = json.loads(REFERENCE.read_text())
    models = {s: flexarm.build(flexarm.spin_up_beam(args.modes, s)) for s in (False, True)}
    figure, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, (key, run) in zip(axes, reference["runs"].items()):
        t, fe = np.array(run["t"]), np.array(run["tip_deflection"])
        stiffened, plain = (flexarm_run(models[s], run["omega_s"], reference["profile"], t) for s in (True, False))
        ax.plot(t, fe, "k-", lw=2.5, label="Exudyn ANCF Cable2D (geometrically exact)")
        ax.plot(t, stiffened, "C0--", label=f"flexarm, geometric stiffening, {args.modes} modes")
        ax.plot(t, plain, "C3:", label="flexarm, paper's model (no stiffening)")
        ax.set_ylim(-1.5 * run["peak"], 0.5 * run["peak"])
        ax.set_title(f"spin-up to {key} rad/s over {reference['profile']['ramp_time']:g} s")
        ax.set_xlabel("t [s]")
        print(f"Omega_s = {key} rad/s: stiffened, largest difference to the FE run "
              f"{np.nanmax(np.abs(stiffened - fe)) / run['peak']:.2%} of its peak {run['peak']:.4f} m; without "
              f"stiffening |d| reaches {np.nanmax(np.abs(plain)):.3g} m")
    axes[0].set_ylabel("tip deflection from the rotating axis [m]")
    axes[0].legend(loc="lower left", fontsize=8)
    figure.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out / "spinup.png", dpi=120)
    print(f"wrote {args.out / 'spinup.png'}")


if __name__ == "__main__":
    main()
