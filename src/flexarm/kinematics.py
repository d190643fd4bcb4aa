"""Kinematic outputs along a simulated trajectory: tip-frame poses, velocities, accelerometers.

Post-processing after the "integrate" stage. In: a :class:`~flexarm.results.SimulationResult` and
the model that produced it (its generated kinematics: :meth:`flexarm.Model.frame_poses`,
``frame_velocities``, ``tip_accelerations``). Out: the result with named channels
(:meth:`~flexarm.results.SimulationResult.with_channels`: columns with units in CSV and NPZ), one
value per sample:

  "pose"          frame<i>_x, _y, _z [m] (origin of the tip frame of link i, base frame) and
                  frame<i>_R<r><c> [1] (its rotation block, row r, column c)
  "velocity"      frame<i>_vx, _vy, _vz [m/s] and frame<i>_wx, _wy, _wz [rad/s] (base frame)
  "acceleration"  tip<i>_ax, _ay, _az (base frame), tip<i>_fx, _fy, _fz (specific force a - g, base
                  frame) and tip<i>_fx_local, ... (a - g in the tip frame: an accelerometer) [m/s^2]

The accelerations are those of the sampled state under the sampled torques, ``model.accel(x, xd,
tau)``; for a prescribed joint its column of tau is the torque the motion needed, which gives the
prescribed acceleration back unless the joint's torque limit clips it. The tip frame of the last link
is the end effector.
"""
from __future__ import annotations

import numpy as np

KINEMATIC_OUTPUTS = ("pose", "velocity", "acceleration")
AXES = "xyz"


def _pose_columns(model, result):
    poses = np.array([model.frame_poses(x) for x in result.x])
    columns = []
    for i in range(model.n_links):
        columns += [(f"frame{i + 1}_{a}", "m", poses[:, i, k, 3]) for k, a in enumerate(AXES)]
        columns += [(f"frame{i + 1}_R{r}{c}", "1", poses[:, i, r, c]) for r in range(3) for c in range(3)]
    return columns


def _velocity_columns(model, result):
    rates = np.array([model.frame_velocities(x, xd) for x, xd in zip(result.x, result.xd)])
    columns = []
    for i in range(model.n_links):
        columns += [(f"frame{i + 1}_v{a}", "m/s", rates[:, i, 0, k]) for k, a in enumerate(AXES)]
        columns += [(f"frame{i + 1}_w{a}", "rad/s", rates[:, i, 1, k]) for k, a in enumerate(AXES)]
    return columns


def _acceleration_columns(model, result):
    readings = np.array([model.tip_accelerations(x, xd, tau)
                         for x, xd, tau in zip(result.x, result.xd, result.tau)])
    columns = []
    for i in range(model.n_links):
        for kind, suffix in ((0, "a{}"), (1, "f{}"), (2, "f{}_local")):
            columns += [(f"tip{i + 1}_{suffix.format(a)}", "m/s^2", readings[:, i, kind, k])
                        for k, a in enumerate(AXES)]
    return columns


_COLUMNS = {"pose": _pose_columns, "velocity": _velocity_columns, "acceleration": _acceleration_columns}


def with_kinematics(result, model, outputs=KINEMATIC_OUTPUTS):
    """``result`` with the channels of ``outputs`` (a subset of :data:`KINEMATIC_OUTPUTS`).

    Parameters
    ----------
    result : flexarm.SimulationResult
    model : flexarm.Model
        The model the result was simulated with (same coordinates).
    outputs : iterable of str
    """
    outputs = tuple(outputs)
    unknown = [o for o in outputs if o not in _COLUMNS]
    if unknown:
        raise ValueError(f"outputs: unknown kinematic outputs {unknown}; choose from {KINEMATIC_OUTPUTS}")
    if tuple(result.coordinates) != tuple(model.coordinates):
        raise ValueError(f"the result's coordinates {result.coordinates} are not the model's {model.coordinates}")
    return result.with_channels({name: (unit, values) for output in outputs
                                 for name, unit, values in _COLUMNS[output](model, result)})
