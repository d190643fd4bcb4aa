"""The two references against each other and against physics, with no compiled model.

Before the generated dynamics are compared with them (tests/test_dynamics.py), the references are
checked on their own: the brute-force Lagrange reference reproduces Pinocchio in the rigid limit;
its kinetic and potential energies equal a quadrature over the mode shapes themselves (which checks
where the modal integrals sit in the 4x4 matrices); its modal block gives back the mode solver's
frequencies; and its equations balance power (dE/dt = tau.qd - deltad^T D deltad, by complex step).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from flexarm.modes import all_link_modes
from reference import (ONE_LINK, assert_equals_pinocchio, dissipation_matrix, joint_indices, link_alone,
                       modal_frequencies, random_state)
from reference import rigid_pinocchio
from reference.lagrange import kinetic_energy_quadrature, potential_energy_quadrature

RIGID = ["planar_rigid_2link", "spatial_rigid_4link"]
STATES = 5


@pytest.mark.parametrize("robot_name", RIGID)
def test_lagrange_rigid_limit_equals_pinocchio(robot_name, request, lagrange, rng):
    robot = request.getfixturevalue(robot_name)
    assert_equals_pinocchio(lagrange(robot), robot, rng, STATES)


def test_pinocchio_feels_gravity_and_velocity(spatial_rigid_4link, rng):
    """The rigid comparison is not vacuous: gravity and the velocity terms are both non-zero."""
    model = rigid_pinocchio.pinocchio_model(spatial_rigid_4link)
    q, qd = random_state(spatial_rigid_4link, rng, rate=2.0)
    gravity = rigid_pinocchio.rhs(model, q, 0 * qd, 0 * q)
    velocity = rigid_pinocchio.rhs(model, q, qd, 0 * q) - gravity
    assert np.linalg.norm(gravity) > 1.0 and np.linalg.norm(velocity) > 0.1


@pytest.mark.parametrize("theory", ["timoshenko", "euler-bernoulli"])
def test_energies_equal_quadrature_over_mode_shapes(theory, flexible_1link, lagrange, rng):
    robot = replace(flexible_1link, links=(replace(flexible_1link.links[0], theory=theory),))
    reference, modes = lagrange(robot), all_link_modes(robot.links[0])
    assert {mode.family for mode in modes} == {"y", "z", "torsion", "axial"}
    for _ in range(STATES):
        x, xd = random_state(robot, rng)
        kinetic, potential = reference.energy(x, xd)
        assert kinetic == pytest.approx(0.5 * xd @ reference.mass_matrix(x) @ xd, rel=1e-13)
        assert kinetic == pytest.approx(kinetic_energy_quadrature(robot, modes, x, xd, 128), rel=1e-12)
        assert potential == pytest.approx(potential_energy_quadrature(robot, modes, x, 128), rel=1e-12)


@pytest.mark.parametrize("name", ONE_LINK)
def test_lagrange_modal_block_gives_mode_frequencies(name, request, lagrange):
    source, i = ONE_LINK[name]
    robot = link_alone(request.getfixturevalue(source), i)
    reference = lagrange(robot)
    expected = np.sort([mode.omega for mode in all_link_modes(robot.links[0])])
    frequencies = modal_frequencies(reference.mass_matrix, reference.rhs, len(reference.coordinates))
    assert frequencies == pytest.approx(expected, rel=1e-10)


def complex_step_power(reference, x, xd, xdd, step=1e-30):
    """``dE/dt = dE/dx xd + dE/dxd xdd`` of E = T + V, exact to round-off by a complex step."""
    values = reference.generator_values(x + 1j * step * xd, xd + 1j * step * xdd)
    return np.sum(reference.energies(values)).imag / step


@pytest.mark.parametrize("robot_name", ["flexible_1link", "flexible_2link"])
def test_lagrange_equations_balance_power(robot_name, request, lagrange, rng):
    """Along the motion ``I xdd = Re``, d(T + V)/dt equals the torques' power minus 2 D.

    The round-off scale is ``|xd|.(|Re| + |Re(x, 0, 0)|)``: the size of the power terms that cancel.
    """
    robot = request.getfixturevalue(robot_name)
    reference, D = lagrange(robot), dissipation_matrix(robot)
    for _ in range(STATES):
        x, xd = random_state(robot, rng)
        tau = rng.uniform(-1.0, 1.0, robot.n_links)
        remaining = reference.rhs(x, xd, tau)
        xdd = np.linalg.solve(reference.mass_matrix(x), remaining)
        supplied, dissipated = tau @ xd[joint_indices(robot)], xd @ D @ xd
        scale = np.abs(xd) @ (np.abs(remaining) + np.abs(reference.rhs(x, 0 * xd, 0 * tau)))
        balance = complex_step_power(reference, x, xd, xdd) - (supplied - dissipated)
        assert abs(balance) < 1e-12 * scale
        assert min(abs(supplied), dissipated) > 1e3 * 1e-12 * scale  # both terms are really checked


def test_rigid_pinocchio_reference_loads_on_its_own(planar_rigid_2link):
    """benchmarks/bench.py loads tests/reference/rigid_pinocchio.py by its path, outside this package:
    it must not import from the package."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parent / "reference" / "rigid_pinocchio.py"
    spec = importlib.util.spec_from_file_location("rigid_pinocchio_alone", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.pinocchio_model(planar_rigid_2link).nq == 2
