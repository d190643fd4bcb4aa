"""Shared fixtures: sample robots built in Python, and session caches of their models and references.

Sample robots are session fixtures (a test parametrised over several takes them by name with
``request.getfixturevalue``); the helpers that make states and variants of them are in
``tests/reference/__init__.py``. ``built_model(robot)`` builds each robot once per session with
:func:`flexarm.build` into ``build/tests`` (the build cache makes later sessions fast); it skips, with
the reason, when no C compiler is found. ``lagrange(robot)`` derives each robot's brute-force
Lagrange reference (:mod:`reference.lagrange`) once per session.

The flexible samples have soft sections (frequencies up to a few hundred Hz) so that every term of the
dynamics has a comparable size at the random states of the tests and an integration over seconds
stays cheap; the paper's arm has the values of its Table 1.

The suite compiles its models at -O1 (``FLEXARM_CFLAGS``, unless the caller set it): the suite's
builds are half its CPU time, -O1 compiles in less than half the time of the default -O3, and under
``-std=c99`` (no contraction, no fast math) both give the same IEEE results, which
``tests/test_clones.py`` holds bit for bit against the default flags.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import flexarm
from flexarm import Joint, Link, ModeCounts, Robot, Section
from flexarm.compile import CompilerError, compiler_command
from flexarm.structure import articulated_solve, structure_of
from reference.lagrange import lagrange_reference

SUITE_CFLAGS = "-O1 -g0 -std=c99 -fPIC"
os.environ.setdefault("FLEXARM_CFLAGS", SUITE_CFLAGS)   # set before any CompilerOptions is made

BUILD_DIR = Path(__file__).resolve().parents[1] / "build" / "tests"
"""Where the tests build their models (inside the project's git-ignored build/)."""


# --- sample robots ------------------------------------------------------------------------------

def soft_section(rho=0.5, stiffness=1.0, rotary=(1.0e-4, 2.0e-4, 3.0e-4)):
    """A made-up soft section whose fields all differ, so that misplaced fields show.

    Parameters
    ----------
    rho : float
        Mass per length [kg/m].
    stiffness : float
        Factor on every stiffness.
    rotary : tuple of float
        (J_xx, J_yy, J_zz) per length [kg m].

    Returns
    -------
    flexarm.Section
    """
    return Section(E=7.0e9, G=2.7e9, EA=2.0e4 * stiffness, EI_y=6.0 * stiffness, EI_z=4.0 * stiffness,
                   GJ=1.5 * stiffness, kGA_y=1.5e4 * stiffness, kGA_z=2.0e4 * stiffness,
                   mass_per_length=rho, rotary_inertia=rotary)


def rigid_link(length, rho, tip_mass=0.0, tip_inertia=(0.0, 0.0, 0.0), rotary=(2.5e-3, 2.0e-3, 1.0e-3)):
    """A link without modes (its section's stiffness does not matter), with a section's rotary
    inertia per length ``rotary`` [kg m] and a tip load (motor or payload) ``tip_mass`` [kg],
    ``tip_inertia`` [kg m^2]."""
    return Link(length=length, section=soft_section(rho, rotary=rotary), tip_mass=tip_mass,
                tip_inertia=tip_inertia)


@pytest.fixture(scope="session")
def planar_rigid_2link():
    """Planar rigid 2-link arm, joint axes along z_0, gravity in the plane of motion; rotary inertia
    of the sections, of the motor of joint 2 and of the payload."""
    return Robot(name="ref_planar_rigid_2link",
                 joints=(Joint(theta0=0.2), Joint(d=0.03, theta0=-0.5)),
                 links=(rigid_link(0.5, 0.6, 0.4, (1.0e-3, 2.0e-3, 3.0e-3)),
                        rigid_link(0.4, 0.3, 0.15, (4.0e-4, 5.0e-4, 6.0e-4))),
                 gravity=(0.0, -9.81, 0.0))


@pytest.fixture(scope="session")
def spatial_rigid_4link():
    """Spatial rigid 4-link arm with twists 0, pi/2, -pi/2, 0.3, offsets d and theta0, and gravity;
    rotary inertia of the sections, the motors and the payload."""
    joints = (Joint(alpha=0.0, d=0.1, theta0=0.1), Joint(alpha=np.pi / 2, d=0.05, theta0=-0.3),
              Joint(alpha=-np.pi / 2, d=-0.02, theta0=0.5), Joint(alpha=0.3, d=0.07, theta0=1.0))
    links = (rigid_link(0.3, 0.8, 1.0, (3.0e-3, 2.0e-3, 4.0e-3)),
             rigid_link(0.5, 0.6, 0.6, (1.5e-3, 1.0e-3, 2.0e-3), rotary=(1.0e-3, 3.0e-3, 2.5e-3)),
             rigid_link(0.4, 0.4, 0.3, (5.0e-4, 8.0e-4, 6.0e-4)),
             rigid_link(0.2, 0.3, 0.2, (2.0e-4, 3.0e-4, 4.0e-4), rotary=(5.0e-4, 4.0e-4, 3.0e-4)))
    return Robot(name="ref_spatial_rigid_4link", joints=joints, links=links,
                 gravity=(0.5, -1.0, -9.81))


@pytest.fixture(scope="session")
def flexible_1link():
    """One spatial Timoshenko link with two modes of every family, tip mass and tip inertia."""
    link = Link(length=0.5, section=soft_section(), modes=ModeCounts(y=2, z=2, torsion=2, axial=2),
                kelvin_voigt=7.0e6, air_damping=0.2, tip_mass=0.2, tip_inertia=(1.0e-3, 2.0e-3, 3.0e-3))
    return Robot(name="ref_flexible_1link", joints=(Joint(alpha=0.4, d=0.1, theta0=0.3),),
                 links=(link,), gravity=(1.0, -2.0, -9.81))


@pytest.fixture(scope="session")
def flexible_2link():
    """Two spatial links: link 1 Timoshenko with one mode of every family and a motor with rotary
    inertia at its tip, link 2 Euler-Bernoulli with y and z modes and a payload with rotary inertia;
    twisted joint 2."""
    link1 = Link(length=0.5, section=soft_section(), modes=ModeCounts(y=1, z=1, torsion=1, axial=1),
                 kelvin_voigt=7.0e6, air_damping=0.2, tip_mass=0.3,
                 tip_inertia=(1.0e-3, 2.0e-3, 3.0e-3))
    link2 = Link(length=0.4, section=soft_section(0.3, 0.5, (2.0e-4, 1.0e-4, 1.5e-4)),
                 modes=ModeCounts(y=2, z=1), theory="euler-bernoulli", kelvin_voigt=3.5e6,
                 air_damping=0.1, tip_mass=0.1, tip_inertia=(5.0e-4, 3.0e-4, 4.0e-4))
    return Robot(name="ref_flexible_2link",
                 joints=(Joint(alpha=0.3, d=0.1, theta0=0.2), Joint(alpha=np.pi / 2, d=0.05, theta0=-0.4)),
                 links=(link1, link2), gravity=(0.5, -1.0, -9.81))


def rectangle(E, G, rho, height, thickness, EI_z, rotary):
    """A solid aluminium strip: ``height`` along z, ``thickness`` along y; Table 1's EI_z and J.

    EA, EI_y and GJ (Roark's torsion constant of a rectangle) do not enter a model with y modes only.
    """
    area, r = height * thickness, thickness / height
    torsion = (1.0 / 3.0 - 0.21 * r * (1.0 - r**4 / 12.0)) * height * thickness**3
    return Section(E=E, G=G, EA=E * area, EI_y=E * thickness * height**3 / 12.0, EI_z=EI_z,
                   GJ=G * torsion, kGA_y=5.0 / 6.0 * G * area, kGA_z=5.0 / 6.0 * G * area,
                   mass_per_length=rho, rotary_inertia=rotary)


@pytest.fixture(scope="session")
def paper_arm():
    """The paper's planar two-link arm (Table 1, docs/model.md): three y modes per link, motor 0.495 kg."""
    link1 = Link(length=0.5, section=rectangle(70e9, 27e9, 0.504, 0.04, 0.004, 14.93,
                                               (0.584e-4, 0.578e-4, 0.00578e-4)),
                 modes=ModeCounts(y=3), kelvin_voigt=1100.0, air_damping=0.2, tip_mass=0.495)
    link2 = Link(length=0.5, section=rectangle(70e9, 27e9, 0.2442, 0.0517, 0.0015, 1.017,
                                               (0.4685e-4, 0.4681e-4, 0.0004e-4)),
                 modes=ModeCounts(y=3), kelvin_voigt=1100.0, air_damping=0.2)
    return Robot(name="ref_paper_arm", joints=(Joint(), Joint()), links=(link1, link2),
                 gravity=(0.0, 0.0, -9.81))


# --- models and references ----------------------------------------------------------------------

def _missing_compiler():
    """Why the compiler builds use ($CC, else cc) cannot run, or None when it is on PATH."""
    try:
        compiler_command()
    except CompilerError as error:
        return error.message
    return None


@pytest.fixture(scope="session")
def built_model():
    """``built_model(robot) -> flexarm.Model``, built once per robot and session.

    Keyed by the robot and the solve its structure gets (:func:`flexarm.structure.articulated_solve`),
    the one generator choice a test changes (tests/test_chain.py lowers its threshold): the same robot
    built both ways is two models."""
    missing = _missing_compiler()
    if missing:
        pytest.skip(f"compiled models cannot be built: {missing}")
    cache = {}

    def build(robot):
        key = (robot, articulated_solve(structure_of(robot)))
        if key not in cache:
            cache[key] = flexarm.build(robot, build_dir=BUILD_DIR)
        return cache[key]
    return build


@pytest.fixture(scope="session")
def lagrange():
    """``lagrange(robot) -> LagrangeReference``, derived once per robot and session."""
    cache = {}

    def derive(robot):
        if robot not in cache:
            cache[robot] = lagrange_reference(robot)
        return cache[robot]
    return derive


@pytest.fixture
def rng():
    """A seeded random generator, fresh for every test."""
    return np.random.default_rng(20160101)
