"""The forward-mode Jacobians of the residual r = I(x) xdd - Re(x, xd, tau) against differences of r.

The reference is the generator's ``dynamics`` routine (validated against Pinocchio and the Lagrange
reference in test_dynamics.py), differentiated numerically: by complex step (exact to rounding, the
routine evaluated with cmath), compared entry by entry to 1e-11 (or 1e-15 of the largest entry of
the row) so that the small couplings count as much as the stiffness entries; by 4th-order central
differences (1e-6 of the Frobenius norm); and, through d xdd/dx = -I^-1 dr/dx, by central
differences of the accelerations solve(I, Re).
Structures: the planar default arm with in-plane gravity, a spatial arm with y, z and torsion modes,
a runtime twist and a pi/2 twist, and a rigid spatial 3-link chain.
"""
from __future__ import annotations

import cmath
import math
import subprocess
import sys
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import sympy as sp

from flexarm import Joint
from flexarm.arms import default_arm
from flexarm.generator.derivation import derive
from flexarm.generator.jacobian import jacobian_derivation, linearise_routine
from flexarm.generator.optimise import Routine, make_routine
from flexarm.generator.python_eval import python_function, python_source
from flexarm.parameters import parameter_values
from flexarm.structure import structure_of
from reference import random_state, relative_error

STATES = 3


def planar_arm():
    """The default arm with two y modes per link, gravity in the plane of motion."""
    return replace(default_arm(2, 2), gravity=(0.0, -9.81, 0.0))


def spatial_arm():
    """Two links with one y, z and torsion mode each; joint 1 twisted 0.4 rad, joint 2 pi/2."""
    robot = default_arm(2, 1, families=("y", "z", "torsion"))
    joints = (Joint(alpha=0.4, d=0.1, theta0=0.2), Joint(alpha=math.pi / 2, d=0.05, theta0=-0.3))
    return replace(robot, joints=joints, gravity=(0.5, -1.0, -9.81))


def rigid_3link():
    """The rigid default arm stretched to three links, with twists pi/2 and -0.7 rad."""
    robot = default_arm(3, 0)
    joints = (Joint(), Joint(alpha=math.pi / 2, d=0.05), Joint(alpha=-0.7, theta0=0.4))
    return replace(robot, joints=joints, gravity=(0.0, -9.81, -1.0))


ROBOTS = {"planar": planar_arm, "spatial": spatial_arm, "rigid_3link": rigid_3link}


def complex_function(routine: Routine):
    """The routine as python_function makes it, but evaluated with cmath on complex arrays."""
    namespace = {"math": cmath, "numpy": SimpleNamespace(zeros=lambda n: np.zeros(n, dtype=complex))}
    exec(compile(python_source(routine), f"<complex {routine.name}>", "exec"), namespace)
    return namespace[routine.name]


class Case:
    """One robot: its Jacobian derivation, the linearise routine and the dynamics as functions."""

    def __init__(self, robot):
        structure = structure_of(robot)
        derivation = derive(structure)
        self.robot, self.ndof, self.joints = robot, structure.ndof, list(structure.joint_indices())
        self.p = parameter_values(robot)
        self.jacobian = jacobian_derivation(derivation)
        self.routine = linearise_routine(self.jacobian)
        self.linearise = python_function(self.routine)
        dynamics = make_routine(derivation, "dynamics")
        self.real_dynamics, self.complex_dynamics = python_function(dynamics), complex_function(dynamics)

    def inertia_rhs(self, x, xd, tau, complex_step=False):
        """I(x), shape (ndof, ndof), and Re, shape (ndof,), from the dynamics routine."""
        out = (self.complex_dynamics if complex_step else self.real_dynamics)(x, xd, tau, self.p)
        inertia = np.zeros((self.ndof, self.ndof), dtype=out["I"].dtype)
        inertia[np.tril_indices(self.ndof)] = out["I"]
        return inertia + np.tril(inertia, -1).T, out["Re"]

    def residual(self, x, xd, xdd, tau, complex_step=False):
        inertia, re = self.inertia_rhs(x, xd, tau, complex_step)
        return inertia @ xdd - re

    def jacobians(self, x, xd, xdd, tau):
        """dr/dx and dr/dxd, shape (ndof, ndof) each, from the linearise routine."""
        out = self.linearise(x, xd, xdd, tau, self.p)
        return out["drdx"].reshape(self.ndof, self.ndof), out["drdxd"].reshape(self.ndof, self.ndof)

    def accel(self, x, xd, tau):
        inertia, re = self.inertia_rhs(x, xd, tau)
        return np.linalg.solve(inertia, re)

    def state(self, rng):
        x, xd = random_state(self.robot, rng, deflection=0.01, rate=1.0)
        return x, xd, rng.uniform(-1.0, 1.0, self.ndof), rng.uniform(-1.0, 1.0, self.robot.n_links)


@pytest.fixture(scope="module")
def case():
    """``case(name) -> Case``, built once per robot and module."""
    cache = {}

    def build(name):
        if name not in cache:
            cache[name] = Case(ROBOTS[name]())
        return cache[name]
    return build


def complex_step(f, v, h=1e-30):
    """Columns d f/d v_k by complex step, shape (len(f(v)), len(v))."""
    return np.column_stack([f(v + 1j * h * e).imag / h for e in np.eye(len(v))])


def central(f, v, h):
    """Columns d f/d v_k by 4th-order central differences with step h * (1 + |v_k|)."""
    columns = []
    for k, e in enumerate(np.eye(len(v))):
        step = h * (1.0 + abs(v[k])) * e
        columns.append((8 * (f(v + step) - f(v - step)) - (f(v + 2 * step) - f(v - 2 * step)))
                       / (12 * step[k]))
    return np.column_stack(columns)


def worst_entry(value, reference, rtol=1e-11, row_atol=1e-15):
    """Largest ``|value - reference| / (rtol |reference| + row_atol max|reference row|)``: at most 1
    when each entry agrees to ``rtol`` of itself or to ``row_atol`` of the largest entry in its row
    (a structural zero left as 1e-18 by rounding must not fail)."""
    atol = row_atol * np.abs(reference).max(axis=1, keepdims=True)
    return np.max(np.abs(value - reference) / (rtol * np.abs(reference) + atol))


@pytest.mark.parametrize("name", ROBOTS)
def test_residual_jacobians_equal_complex_step_entry_by_entry(name, case, rng):
    """Complex step is exact to rounding, so every entry, the small couplings too, agrees to 1e-11
    (or to 1e-15 of its row's largest entry)."""
    c = case(name)
    for _ in range(STATES):
        x, xd, xdd, tau = c.state(rng)
        drdx, drdxd = c.jacobians(x, xd, xdd, tau)
        assert worst_entry(drdx, complex_step(lambda v: c.residual(v, xd, xdd, tau, True), x)) <= 1
        assert worst_entry(drdxd, complex_step(lambda v: c.residual(x, v, xdd, tau, True), xd)) <= 1


@pytest.mark.parametrize("name", ROBOTS)
def test_residual_jacobians_equal_central_differences(name, case, rng):
    c = case(name)
    x, xd, xdd, tau = c.state(rng)
    drdx, drdxd = c.jacobians(x, xd, xdd, tau)
    by_x = central(lambda v: c.residual(v, xd, xdd, tau), x, 1e-4)
    by_xd = central(lambda v: c.residual(x, v, xdd, tau), xd, 1e-4)
    assert relative_error(drdx, by_x) < 1e-6
    assert relative_error(drdxd, by_xd) < 1e-6


@pytest.mark.parametrize("name", ROBOTS)
def test_accel_jacobians_equal_central_differences_of_accel(name, case, rng):
    """d xdd/dx = -I^-1 dr/dx, d xdd/dxd = -I^-1 dr/dxd, d xdd/dtau = I^-1 dRe/dtau at xdd = accel."""
    c = case(name)
    x, xd, _, tau = c.state(rng)
    xdd = c.accel(x, xd, tau)
    inertia = c.inertia_rhs(x, xd, tau)[0]
    drdx, drdxd = c.jacobians(x, xd, xdd, tau)
    dre_dtau = np.array(c.jacobian.outputs["dReDtau"], dtype=float).reshape(c.ndof, c.robot.n_links)
    expected = {"x": central(lambda v: c.accel(v, xd, tau), x, 1e-4),
                "xd": central(lambda v: c.accel(x, v, tau), xd, 1e-4),
                "tau": central(lambda v: c.accel(x, xd, v), tau, 1e-4)}
    assert relative_error(-np.linalg.solve(inertia, drdx), expected["x"]) < 1e-6
    assert relative_error(-np.linalg.solve(inertia, drdxd), expected["xd"]) < 1e-6
    assert relative_error(np.linalg.solve(inertia, dre_dtau), expected["tau"]) < 1e-6


@pytest.mark.parametrize("name", ROBOTS)
def test_dre_dtau_is_the_exact_joint_selection(name, case):
    c = case(name)
    expected = [sp.Integer(1) if row == c.joints[col] else sp.Integer(0)
                for row in range(c.ndof) for col in range(c.robot.n_links)]
    assert c.jacobian.outputs["dReDtau"] == expected


def input_dependencies(assignments) -> dict:
    """For each intermediate, the input symbols it depends on, transitively (brute force)."""
    depends = {}
    for symbol, expr in assignments:
        depends[symbol] = set().union(*(depends.get(a, {a}) for a in expr.free_symbols))
    return depends


def test_derivatives_are_recorded_only_for_inputs_an_intermediate_depends_on(case):
    """``s__dv`` is recorded only if s depends on v: the zero derivatives never appear."""
    c = case("rigid_3link")
    original = derive(structure_of(c.robot)).assignments
    depends = {s.name: {v.name for v in deps} for s, deps in input_dependencies(original).items()}
    recorded = [s.name.split("__d") for s, _ in c.jacobian.assignments[len(original):]
                if s.name.split("__d")[0] in depends]
    assert recorded
    assert all(v in depends[s] for s, v in recorded)


def test_bad_derivations_are_rejected_naming_the_problem(case):
    jacobian = case("rigid_3link").jacobian
    tips_only = replace(jacobian, outputs={"tips": []})
    derivation = derive(structure_of(case("rigid_3link").robot))
    r_0 = sp.Symbol("r_0", real=True)
    clash = replace(derivation, assignments=derivation.assignments + ((r_0, jacobian.inputs.x[0]),))
    with pytest.raises(ValueError, match=r"intermediate names defined twice .*: r_0"):
        jacobian_derivation(clash)
    with pytest.raises(ValueError, match=r"derivation.recursion is None"):
        jacobian_derivation(tips_only)
    with pytest.raises(ValueError, match=r"routine .linearise. needs the outputs drdx, drdxd the derivation lacks"):
        linearise_routine(tips_only)


def test_linearise_routine_is_the_same_whatever_the_hash_seed():
    """Same input, same statements (no set iteration decides an order)."""
    script = ("import hashlib; from flexarm.arms import default_arm; from flexarm.structure import structure_of;"
              "from flexarm.generator.derivation import derive;"
              "from flexarm.generator.jacobian import jacobian_derivation, linearise_routine;"
              "r = linearise_routine(jacobian_derivation(derive(structure_of(default_arm(2, 1)))));"
              "print(hashlib.sha256(repr((r.statements, r.outputs)).encode()).hexdigest())")
    digests = {subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True,
                              env={"PYTHONHASHSEED": seed, "PATH": ""}).stdout for seed in ("1", "2")}
    assert len(digests) == 1 and digests.pop().strip()
