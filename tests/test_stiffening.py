"""Geometric stiffening (docs/model.md, "Geometric stiffening") against references the recursion did
not produce.

1. Brute force: with ``geometric_stiffening = True``, ``I``, ``Re`` and the energies equal the
   Lagrange reference (tests/reference/lagrange.py), which puts the shortening
   ``u = -1/2 sum delta_k delta_j G_kj`` into the position of every mass point and of the tip frame,
   turns the tip frame by the rotation to second order ``1 + Theta + ½ Theta²``, and derives the
   equations from the energies, for one link with y, z, torsion and axial modes and two links
   with y, z and axial modes (link 1's torsion left out: see ``flexible_2link_no_torsion``), a motor
   and a payload with rotary inertia, in both rotary-inertia conventions.
2. Energy: undamped and unforced, T + V is conserved over 2 s (the kinematics is exact, so the
   model is Lagrangian); with damping and torques its change is the work of the torques minus the
   dissipation.
3. Kinematics: the tip of a bent link with an axial mode is at ``l + delta_axial - 1/2 delta^T G(l)
   delta`` along x_i (the stretch coordinate plus the shortening), G(l) by its own quadrature; an
   outboard link keeps its length as the tip frame it hangs on turns (the closed form of the
   rotation to second order).
4. The option: read from the description (a clear error otherwise), off for the packaged paper arm,
   structural (structure, cache key, parameters, the mismatch message), and ``gen-arm --stiffening``.
"""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import flexarm
from conftest import soft_section
from flexarm import Joint, Link, ModeCounts, Robot, RobotDescriptionError, default_robot
from flexarm.arms import default_arm
from flexarm.build import key_material
from flexarm.cli import main as gen_arm
from flexarm.modes import all_link_modes
from flexarm.parameter_table import parameter_names
from flexarm.robot import robot_from_dict
from flexarm.structure import structure_of
from reference import assert_equals_lagrange, random_state, relative_error, undamped
from reference.lagrange import gauss_points
from test_dynamics import energy_run, initial_state, torque
from test_elastic_joints import elastic

pytestmark = pytest.mark.compiles

CONVENTIONS = ["absolute", "paper"]
STATES = 5


def stiffened(request, robot_name, convention="absolute"):
    """The sample robot ``robot_name`` with geometric stiffening and the rotary-inertia convention."""
    robot = request.getfixturevalue(robot_name)
    return replace(robot, rotary_inertia=convention, geometric_stiffening=True,
                   name=f"{robot.name}_stiffened")


@pytest.fixture(scope="session")
def flexible_2link_no_torsion(flexible_2link):
    """``flexible_2link`` without link 1's torsion mode (y, z and axial remain): the stiffened
    two-link Lagrange reference takes 60 s to derive without it and 200 s with it. Link 1's torsion
    under stiffening is compared in one link (``flexible_1link``), and the torsion part of the tip
    frame's second-order rotation by test_kinematics (R^T R - 1 quartic in the deflections)."""
    link1 = replace(flexible_2link.links[0], modes=ModeCounts(y=1, z=1, axial=1))
    return replace(flexible_2link, links=(link1, flexible_2link.links[1]), name="ref_flexible_2link_no_torsion")


@pytest.mark.parametrize("convention", CONVENTIONS)
@pytest.mark.parametrize("robot_name", ["flexible_1link", "flexible_2link_no_torsion"])
def test_brute_force_lagrange_equals_stiffened_model(robot_name, convention, request, built_model, lagrange,
                                                     rng):
    """``I``, ``Re`` and its velocity part to 1e-12 of their norms, as they are and mass-normalised,
    at deflections of 5 % of the link length (where the shortening's cubic and quartic terms count)."""
    robot = stiffened(request, robot_name, convention)
    model, reference = built_model(robot), lagrange(robot)
    assert_equals_lagrange(model, reference, robot, rng, STATES, deflection=0.025, velocity_part=True,
                           energy=True)


def test_stiffening_changes_the_dynamics(flexible_2link_no_torsion, request, built_model, lagrange, rng):
    """The references with and without stiffening differ by far more than the 1e-12 above (the
    comparison can fail)."""
    plain = lagrange(flexible_2link_no_torsion)
    stiff = lagrange(stiffened(request, "flexible_2link_no_torsion"))
    x, xd = random_state(flexible_2link_no_torsion, rng)
    assert relative_error(plain.mass_matrix(x), stiff.mass_matrix(x)) > 1e-4
    assert relative_error(plain.rhs(x, xd, [0.0, 0.0]), stiff.rhs(x, xd, [0.0, 0.0])) > 1e-4


@pytest.mark.parametrize("robot_name", ["paper_arm", "flexible_2link"])
def test_undamped_unforced_stiffened_motion_conserves_energy(robot_name, request, built_model):
    """Drift of T + V over 2 s below 1e-8 of the largest kinetic energy of the motion."""
    robot = stiffened(request, robot_name)
    model = built_model(robot).with_parameters(undamped(robot))
    x0, xd0 = initial_state(robot)
    energy, _, kinetic = energy_run(model, x0, xd0, lambda t: np.zeros(robot.n_links), seconds=2.0)
    assert np.ptp(kinetic) > 1e-2 * kinetic.max()
    assert np.max(np.abs(energy - energy[0])) < 1e-8 * kinetic.max()


def test_damped_forced_stiffened_energy_balance(request, built_model):
    """``T + V - (T + V)(0) = ∫ tau.qd - ∫ deltad^T D deltad`` to 1e-6 of the work exchanged."""
    robot = stiffened(request, "flexible_2link")
    x0, xd0 = initial_state(robot)
    energy, work, _ = energy_run(built_model(robot), x0, xd0, torque, seconds=1.2)
    supplied, dissipated = work[:, 0], work[:, 1]
    scale = np.max(np.abs(supplied)) + dissipated[-1]
    assert dissipated[-1] > 1e-6 * scale
    assert np.max(np.abs(energy - energy[0] - (supplied - dissipated))) < 1e-6 * scale


def tip_shortening_matrix(link, modes, n_points=200):
    """``G_kj(l) = ∫_0^l W'_k W'_j`` over the bending modes of one plane (0 between planes and for the
    other families), by Gauss-Legendre quadrature."""
    eta, weights = gauss_points(link.length, n_points)
    slopes = np.array([mode.displacement_d(eta) if mode.family in ("y", "z") else 0 * eta for mode in modes])
    same_plane = np.array([[a.family == b.family for b in modes] for a in modes])
    return np.where(same_plane, (slopes * weights) @ slopes.T, 0.0)


def test_tip_is_stretch_plus_shortening(built_model):
    """A straight joint (q = 0) and a link with y, z and axial modes: the tip, from the generated
    code, is at ``(l + delta_axial - 1/2 delta^T G(l) delta, sum delta_y, sum delta_z)``."""
    link = Link(length=0.5, section=soft_section(), modes=ModeCounts(y=2, z=1, axial=1), tip_mass=0.2)
    robot = Robot(name="stiffened_tip", joints=(Joint(),), links=(link,), geometric_stiffening=True)
    model, modes = built_model(robot), all_link_modes(link)
    G = tip_shortening_matrix(link, modes)
    delta = np.array([0.03, -0.01, 0.02, 0.004])   # y1, y2, z1, axial1
    tip = model.tip_positions(np.concatenate([[0.0], delta]))[0]
    expected = [link.length + delta[3] - 0.5 * delta @ G @ delta, delta[0] + delta[1], delta[2]]
    assert 0.5 * delta @ G @ delta > 1e-3 * link.length
    np.testing.assert_allclose(tip, expected, rtol=0, atol=1e-13)


def test_tip_frame_turns_by_the_rotation_to_second_order(request, built_model):
    """The paper's arm, straight joints, link 1 bent, link 2 straight: link 2's tip is at link 1's
    tip plus ``l2 (1 - psi²/2, psi, 0)``, psi = sum delta_k Psi_k(l1) the tip rotation (the rotation
    ``1 + Theta + ½ Theta²``, which keeps link 2 at its length to fourth order in psi), not at
    ``l2 (1, psi, 0)`` (``1 + Theta``, which lengthens it by ½ psi² l2)."""
    robot = stiffened(request, "paper_arm")
    model = built_model(robot)
    link1, link2 = robot.links
    delta = np.array([0.04, -0.006, 0.002])
    psi = sum(d * mode.rotation(np.array([link1.length]))[0] for d, mode in zip(delta, all_link_modes(link1)))
    x = np.zeros(model.ndof)
    x[1:4] = delta                                  # q1, d1_y1..3, q2, d2_y1..3
    tip1, tip2 = model.tip_positions(x)
    assert 0.5 * psi**2 * link2.length > 1e-3
    np.testing.assert_allclose(tip2 - tip1, link2.length * np.array([1 - psi**2 / 2, psi, 0.0]), rtol=0, atol=1e-13)


# --- the option: description, structure, command line ---------------------------------------------

ROD = {"length": 0.5, "modes": {"y": 1}, "section": {"shape": "rectangle", "height": 0.04, "thickness": 0.004,
                                                      "E": 7e10, "G": 2.7e10, "density": 2700}}


def test_description_reads_geometric_stiffening():
    """TOML top level ``geometric_stiffening = true``; off when omitted; anything but a boolean is an
    error naming the key; the packaged paper arm keeps the paper's model (off)."""
    top = {"name": "rod", "gravity": [0, 0, 0], "joints": [{}], "links": [ROD]}
    assert robot_from_dict({**top, "geometric_stiffening": True}).geometric_stiffening is True
    assert robot_from_dict(top).geometric_stiffening is False
    assert default_robot().geometric_stiffening is False
    with pytest.raises(RobotDescriptionError,
                       match=r"^arm.toml: geometric_stiffening: must be true or false, got an integer \(1\)$"):
        robot_from_dict({**top, "geometric_stiffening": 1}, "arm.toml")
    with pytest.raises(RobotDescriptionError, match=r"^Robot: geometric_stiffening: must be true or false, "
                                                    r"got a string \('yes'\)$"):
        replace(default_robot(), geometric_stiffening="yes")


def test_stiffening_is_structural(built_model):
    """Its own structure, cache key and parameters; a model without it refuses a robot with it, saying so."""
    robot = default_arm(1, 1)
    stiff = replace(robot, geometric_stiffening=True)
    assert structure_of(stiff) != structure_of(robot)
    assert structure_of(stiff).as_dict()["geometric_stiffening"] is True
    assert key_material(robot.name, structure_of(stiff)) != key_material(robot.name, structure_of(robot))
    names = set(parameter_names(structure_of(stiff))) - set(parameter_names(structure_of(robot)))
    assert names == {"Gl_1_y1_y1", "G0_1_y1_y1", "G1_1_y1_y1", "G2_1_y1_y1_y1", "G3_1_y1_y1_y1_y1"}
    with pytest.raises(ValueError, match=r"geometric_stiffening: the model was built with False \(structural\), "
                                         r"the robot has True"):
        built_model(robot).with_parameters(stiff)


def test_gen_arm_stiffening_option_builds_the_stiffened_structure(tmp_path, capsys):
    assert gen_arm(["--links", "1", "--modes", "1", "--stiffening", "--out", str(tmp_path), "--quiet"]) == 0
    location = Path(capsys.readouterr().out.split("location")[1].split()[0])
    manifest = json.loads((location / "manifest.json").read_text())
    assert manifest["key_document"]["key_material"]["structure"]["geometric_stiffening"] is True
    assert flexarm.load(location).robot.geometric_stiffening is True


@pytest.fixture(scope="module")
def stiffened_rotors(flexible_1link, planar_rigid_2link):
    """The complete rotor model on a stiffened link: link 1 bends (2 y modes) under geometric
    stiffening and carries the geared rotor of elastic joint 2 (a rigid link 2 after it), joint 1 has
    a geared rotor on the base, both with friction. On one link alone the complete model is the
    reduced one (a rotor on the base spins at N qd_1 either way); here the rotor of joint 2 spins with
    the tip frame of link 1, which the stiffening turns to second order."""
    link1 = replace(flexible_1link.links[0], modes=ModeCounts(y=2))
    robot = replace(flexible_1link, name="ref_stiffened_rotors", links=(link1, planar_rigid_2link.links[1]),
                    joints=(flexible_1link.joints[0], planar_rigid_2link.joints[1]))
    return replace(elastic(robot, "complete", joints=(1,)), geometric_stiffening=True)


def test_complete_rotors_on_a_stiffened_link_equal_lagrange(stiffened_rotors, built_model, lagrange, rng):
    """``I``, ``Re`` (torques beyond joint 1's limit half of the time) and the energies to 1e-12."""
    model, reference = built_model(stiffened_rotors), lagrange(stiffened_rotors)
    assert model.coordinates == reference.coordinates == ("q1", "d1_y1", "d1_y2", "q2", "m2")
    assert_equals_lagrange(model, reference, stiffened_rotors, rng, STATES, torque=1.4, deflection=0.025,
                           velocity_part=True, energy=True)


def test_the_rotor_and_the_stiffening_both_matter_there(stiffened_rotors, lagrange, rng):
    """The reference's I without the stiffening and with reduced rotors differs from its I by far
    more than the 1e-12 above (the comparison can fail; measured 0.48 and 0.024)."""
    x, _ = random_state(stiffened_rotors, rng, deflection=0.025)
    expected = lagrange(stiffened_rotors).mass_matrix(x)
    for other in (replace(stiffened_rotors, geometric_stiffening=False),
                  replace(stiffened_rotors, rotor_model="reduced")):
        assert relative_error(lagrange(other).mass_matrix(x), expected) > 1e-3
