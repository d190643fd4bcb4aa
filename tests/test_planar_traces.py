"""The planar arms' own-link traces (docs/model.md, "Planar arms") against the general ones.

For a planar arm the derivation folds the x-y block of X_h^T T_h (a scaled rotation) and feeds the
stiffened N_dot_f through its two block combinations; the general path, which the brute-force
Lagrange reference checks to 1e-12 (tests/test_stiffening.py, arms with y and z modes), sums every
entry. Both paths are derived here for the same planar arms and evaluated at the same states with
the Python evaluation of the routines: I and Re agree to 1e-12 of their norms.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import flexarm
from flexarm.arms import default_arm
from flexarm.generator import derivation
from flexarm.generator.optimise import make_routine
from flexarm.generator.python_eval import python_function
from flexarm.parameters import parameter_values
from flexarm.structure import structure_of

STATES = 5


def dynamics(robot, planar: bool):
    """The Python evaluation of the dynamics routine (I, Re), derived with or without the planar traces."""
    structure = structure_of(robot)
    with pytest.MonkeyPatch.context() as patch:
        if not planar:
            patch.setattr(derivation, "planar", lambda _: False)
        routine = make_routine(derivation.derive(structure), "dynamics")
    return python_function(routine), parameter_values(robot, structure)


@pytest.mark.parametrize("robot", [
    replace(flexarm.default_robot(), geometric_stiffening=True, name="planar_stiffened"),
    replace(default_arm(2, 1, families=("y", "axial")), geometric_stiffening=True, name="planar_axial_stiffened"),
], ids=["default_arm_stiffened", "y_and_axial_stiffened"])
def test_planar_traces_equal_the_general_ones(robot, rng):
    assert derivation.planar(structure_of(robot))
    (folded, p), (general, _) = dynamics(robot, True), dynamics(robot, False)
    ndof = structure_of(robot).ndof
    for _ in range(STATES):
        x, xd = rng.normal(scale=0.3, size=ndof), rng.normal(size=ndof)
        tau = rng.normal(size=robot.n_links)
        a, b = folded(x, xd, tau, p), general(x, xd, tau, p)
        for out in ("I", "Re"):
            assert np.linalg.norm(a[out] - b[out]) <= 1e-12 * np.linalg.norm(b[out]), out


def test_planar_needs_untwisted_joints_and_in_plane_modes(flexible_2link):
    """A twisted joint or an out-of-plane (z) or torsion mode leaves the general traces."""
    arm = flexarm.default_robot()
    twisted = replace(arm, joints=(arm.joints[0], replace(arm.joints[1], alpha=np.pi / 2)))
    assert derivation.planar(structure_of(arm))
    assert not derivation.planar(structure_of(twisted))
    assert not derivation.planar(structure_of(flexible_2link))
