"""The spin-up beam of Kane, Ryan & Banerjee (1987) in Exudyn: the reference tip deflections of
``tests/data/spinup_exudyn.json``.

The beam (L = 10 m, EA = 2.8e7 N, EI = 1.4e4 N m^2, rho A = 1.2 kg/m, no tip mass) is a chain of
Exudyn's ANCF Cable2D elements (geometrically exact planar Euler–Bernoulli beams with axial strain,
nodal coordinates x, y, x', y'), as in ``benchmarks/exudyn_arm.py``. Its root node is pinned to the
ground and its root slope follows the hub angle theta(t) of the spin-up profile
(:func:`flexarm.prescribed.spin_up`, Ts = 15 s): x' = cos theta, y' = sin theta (which also holds the
root's axial strain at 0, where the centrifugal strain of the real beam is rho A Omega^2 L^2 / (2 EA)
= 2e-4 at 10 rad/s: a local change far below the 1 % the test asks). Exudyn integrates with its
implicit generalised-α method (no numerical damping, rho_inf = 1) at a fixed step. The tip deflection
is the tip's displacement normal to the rotating axis (the hub's tangent), which is flexarm's sum of
the link's y-mode amplitudes.

The run is repeated with twice the elements and half the step: the JSON records the largest change
(the discretisation's error estimate) next to the peak.

``--study`` writes no JSON; it prints two Markdown tables that say where flexarm's difference to the
FE beam comes from. (1) Exudyn's convergence: each mesh and step against the finest, and flexarm's
stiffened beam (4 and 6 modes) against each. (2) The amplitude: the spin-up to 10 rad/s over longer
ramps Ts (the same final rate, so the same centrifugal stiffening, smaller deflections), flexarm's
difference relative to the peak divided by (peak / L)^2: a difference from the kinematics' terms
beyond second order in the slope, which the shortening u = -1/2 delta^T G delta leaves out, falls
with the square of the deflection; a discretisation error would not.

Run: ``.venv/bin/python benchmarks/spinup_exudyn.py [--elements 16] [--step 1e-3] [--study]`` (Exudyn:
the bench extra, ``pip install -e '.[bench]'``); it writes tests/data/spinup_exudyn.json.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import exudyn as exu
import numpy as np
from exudyn.itemInterface import (MarkerNodeCoordinate, NodePoint2DSlope1, NodePointGround, ObjectANCFCable2D,
                                  ObjectConnectorCoordinate, SensorNode)

import flexarm
from flexarm.arms import SPIN_UP_BEAM
from flexarm.prescribed import spin_up

LENGTH, EA, EI, RHO_A, RHO_I = (SPIN_UP_BEAM[key] for key in ("length", "EA", "EI", "rho_A", "rho_I"))
"""The beam of Kane, Ryan & Banerjee (1987) [m, N, N m^2, kg/m, kg m]; Cable2D has no rotary inertia."""
RAMP, T_FINAL, RATE = 15.0, 20.0, 10.0
"""Spin-up time Ts [s], the run's end [s], the stored samples per second [Hz]."""
SPEEDS = (6.0, 10.0)
"""The final rates Omega_s [rad/s]."""
OUTPUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "spinup_exudyn.json"
NEWTON_ABSOLUTE_TOLERANCE = 1e-6
"""Absolute residual [N] at which Newton stops (the default 1e-10 is below the round-off of EA ~ 3e7 N)."""


def spinup_run(omega, n_elements, step, ramp=RAMP, t_final=T_FINAL):
    """Exudyn's tip deflection history of the spin-up to `omega` [rad/s] over `ramp` [s], until
    `t_final` [s]: (t, d), ndarrays (N,) at RATE."""
    profile = spin_up(omega, ramp)
    container = exu.SystemContainer()
    mbs = container.AddSystem()
    le = LENGTH / n_elements
    nodes = [mbs.AddNode(NodePoint2DSlope1(referenceCoordinates=[k * le, 0.0, 1.0, 0.0]))
             for k in range(n_elements + 1)]
    for a, b in zip(nodes[:-1], nodes[1:]):
        mbs.AddObject(ObjectANCFCable2D(nodeNumbers=[a, b], length=le, massPerLength=RHO_A,
                                        bendingStiffness=EI, axialStiffness=EA))
    ground = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=mbs.AddNode(NodePointGround()), coordinate=0))
    root_offsets = (lambda t: 0.0, lambda t: 0.0, lambda t: math.cos(profile(t)[0]) - 1.0,
                    lambda t: math.sin(profile(t)[0]))   # displacements of x, y, x', y' from the reference
    for coordinate, offset in enumerate(root_offsets):
        marker = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=nodes[0], coordinate=coordinate))
        mbs.AddObject(ObjectConnectorCoordinate(
            markerNumbers=[ground, marker],
            offsetUserFunction=lambda mbs, t, item, value, offset=offset: offset(t)))
    sensor = mbs.AddSensor(SensorNode(nodeNumber=nodes[-1], storeInternal=True,
                                      outputVariableType=exu.OutputVariableType.Position))
    mbs.Assemble()
    settings = exu.SimulationSettings()
    settings.timeIntegration.endTime = t_final
    settings.timeIntegration.numberOfSteps = int(round(t_final / step))
    settings.timeIntegration.generalizedAlpha.spectralRadius = 1.0
    settings.timeIntegration.newton.absoluteTolerance = NEWTON_ABSOLUTE_TOLERANCE
    settings.solution.file.write = False
    settings.solution.sensors.writePeriod = 1.0 / RATE
    settings.show.computationTime = settings.show.statistics = False
    mbs.SolveDynamic(settings)
    data = mbs.GetSensorStoredData(sensor)
    t, x, y = data[:, 0], data[:, 1], data[:, 2]
    theta = np.array([profile(tk)[0] for tk in t])
    return t, -np.sin(theta) * x + np.cos(theta) * y


STUDY_GRID = ((8, 1e-3), (16, 1e-3), (16, 5e-4), (32, 5e-4))
"""(elements, step [s]) of the convergence study; the last is the finest."""
STUDY_RAMPS = (15.0, 30.0, 60.0)
"""Spin-up times Ts [s] of the amplitude study (each run ends 5 s after its ramp)."""


def _flexarm_deflection(model, omega, ramp, times):
    """flexarm's tip deflection of the prescribed spin-up at `times`, ndarray (N,)."""
    run = flexarm.simulate(model, flexarm.constant_torque([0.0]), float(times[-1]), integrator="compiled",
                           prescribed={1: spin_up(omega, ramp)}, t_eval=times, rtol=1e-10, atol=1e-12)
    return run.tip_deflection("y")[:, 0]


def study(modes=(4, 6)):
    """Markdown: the convergence table and the amplitude table of the module docstring."""
    models = {m: flexarm.build(flexarm.spin_up_beam(m)) for m in modes}
    lines = ["| Omega_s rad/s | Cable2D elements | h s | peak m | max |d - finest| / peak | "
             + " | ".join(f"flexarm {m} modes: max |diff| / peak" for m in modes) + " |",
             "|---:|---:|---:|---:|---:|" + "---:|" * len(modes)]
    for omega in SPEEDS:
        runs = {key: spinup_run(omega, *key) for key in STUDY_GRID}
        t, finest = runs[STUDY_GRID[-1]]
        ours = {m: _flexarm_deflection(model, omega, RAMP, t) for m, model in models.items()}
        for (n, h), (_, d) in runs.items():
            peak = np.abs(d).max()
            lines.append(f"| {omega:g} | {n} | {h:g} | {peak:.5f} | {np.abs(d - finest).max() / peak:.1e} | "
                         + " | ".join(f"{np.abs(y - d).max() / peak:.3%}" for y in ours.values()) + " |")
    n, h = STUDY_GRID[1]
    lines += ["", f"| Ts s (Omega_s = 10 rad/s; Exudyn {n} elements, h = {h:g} s) | peak m | peak / L "
              f"| flexarm {modes[0]} modes: max |diff| / peak | (max |diff| / peak) / (peak / L)^2 |",
              "|---:|---:|---:|---:|---:|"]
    for ramp in STUDY_RAMPS:
        t, d = spinup_run(10.0, n, h, ramp=ramp, t_final=ramp + 5.0)
        peak, difference = np.abs(d).max(), np.abs(_flexarm_deflection(models[modes[0]], 10.0, ramp, t) - d).max()
        lines.append(f"| {ramp:g} | {peak:.4f} | {peak / LENGTH:.4f} | {difference / peak:.3%} | "
                     f"{difference / peak / (peak / LENGTH) ** 2:.2f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--elements", type=int, default=16, help="Cable2D elements of the reference run")
    parser.add_argument("--step", type=float, default=1e-3, help="fixed step of the reference run [s]")
    parser.add_argument("--study", action="store_true", help="print the convergence and amplitude tables "
                                                             "(no JSON)")
    args = parser.parse_args()
    if args.study:
        print(study())
        return
    runs = {}
    for omega in SPEEDS:
        t, d = spinup_run(omega, args.elements, args.step)
        _, fine = spinup_run(omega, 2 * args.elements, args.step / 2)
        runs[f"{omega:g}"] = {"omega_s": omega, "t": t.round(10).tolist(), "tip_deflection": d.tolist(),
                              "peak": float(np.abs(d).max()),
                              "change_with_2x_elements_half_step": float(np.abs(fine - d).max())}
        print(f"Omega_s = {omega:g} rad/s: peak |d| = {np.abs(d).max():.6g} m, change with "
              f"{2 * args.elements} elements and h = {args.step / 2:g} s: {np.abs(fine - d).max():.3g} m")
    record = {
        "source": ("Exudyn " + exu.config.Version() + ", ANCF Cable2D beam with a prescribed root slope, "
                   "generalised-alpha (rho_inf = 1); benchmarks/spinup_exudyn.py"),
        "command": f".venv/bin/python benchmarks/spinup_exudyn.py --elements {args.elements} --step {args.step:g}",
        "flexarm": flexarm.__version__,
        "beam": {"length": LENGTH, "EA": EA, "EI": EI, "rho_A": RHO_A, "rho_I": RHO_I,
                 "note": "Cable2D has no rotary inertia (rho_I not used)"},
        "profile": {"ramp_time": RAMP, "t_final": T_FINAL,
                    "theta": "(W/Ts)[t^2/2 + (Ts/2pi)^2 (cos(2 pi t/Ts) - 1)] for t <= Ts, W (t - Ts/2) after"},
        "elements": args.elements, "step": args.step,
        "tip_deflection": "tip displacement normal to the rotating axis (hub tangent) [m]",
        "runs": runs,
    }
    OUTPUT.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {OUTPUT}")


if __name__ == "__main__":
    main()
