"""The inverse-dynamics residual of the acceleration recursion (generator/inverse_dynamics.py) against
I(x) xdd - Re(x, xd, tau) of the generator's dynamics routine.

The reference is the ``dynamics`` routine (I and Re, validated against Pinocchio and the brute-force
Lagrange reference in test_dynamics.py, test_drives.py, test_elastic_joints.py, test_stiffening.py),
assembled into I xdd - Re; the recursion never forms I, so agreement to rounding (1e-12 of the size of
the terms of each row) shows that it carries every term of I. Structures: the planar default arm, a
spatial arm with every family and tip inertias, the same with elastic joints and complete rotors
(friction, a torque limit), and with stiffening, the paper's rotary-inertia convention (C4) and
reduced rotors on elastic joints.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from flexarm.arms import default_arm
from flexarm.generator.derivation import derive
from flexarm.generator.inverse_dynamics import residual_derivation
from flexarm.generator.optimise import make_routine
from flexarm.generator.python_eval import python_function
from flexarm.parameters import parameter_values
from flexarm.structure import structure_of
from reference import random_state
from test_elastic_joints import elastic

STATES = 4


def planar(request):
    """The default arm with two y modes per link, gravity in the plane of motion."""
    return replace(default_arm(2, 2), gravity=(0.0, -9.81, 0.0))


def spatial(request):
    return request.getfixturevalue("flexible_2link")


def elastic_complete_rotors(request):
    return elastic(spatial(request), "complete")


def stiffened_paper_reduced_rotors(request):
    robot = elastic(spatial(request), "reduced", joints=[1])
    return replace(robot, name=f"{robot.name}_stiffened", rotary_inertia="paper", geometric_stiffening=True)


ROBOTS = {f.__name__: f for f in (planar, spatial, elastic_complete_rotors, stiffened_paper_reduced_rotors)}


@pytest.mark.parametrize("name", ROBOTS)
def test_the_recursive_residual_equals_inertia_times_acceleration_minus_re(name, request, rng):
    robot = ROBOTS[name](request)
    structure = structure_of(robot)
    derivation = derive(structure)
    residual = python_function(make_routine(residual_derivation(derivation), "residual"))
    dynamics = python_function(make_routine(derivation, "dynamics"))
    p, n = parameter_values(robot), structure.ndof
    for _ in range(STATES):
        x, xd = random_state(robot, rng, deflection=0.02, rate=1.0)
        xdd, tau = rng.uniform(-2.0, 2.0, n), rng.uniform(-1.0, 1.0, robot.n_links)
        out = dynamics(x, xd, tau, p)
        inertia = np.zeros((n, n))
        inertia[np.tril_indices(n)] = out["I"]
        inertia += np.tril(inertia, -1).T
        r, r_at_rest = (residual(x, xd, a, tau, p)["r"] for a in (xdd, np.zeros(n)))
        np.testing.assert_allclose(r_at_rest, -out["Re"], rtol=1e-12, atol=1e-15 * np.abs(out["Re"]).max())
        error = np.abs(r - r_at_rest - inertia @ xdd)     # the xdd part alone: I xdd
        assert np.max(error / (np.abs(inertia) @ np.abs(xdd))) < 1e-12


def test_the_residual_never_reads_the_inertia_matrix(request):
    """Neither the composite inertias F nor their products JF (the intermediates of I) are needed."""
    derivation = residual_derivation(derive(structure_of(spatial(request))))
    names = {s.name for s, _ in make_routine(derivation, "residual").statements}
    assert not [name for name in names if name.startswith(("F", "JF", "I_"))]
    assert {"Ta2", "Qt1"} <= {name.rsplit("_", 1)[0] for name in names}
