"""The robot description stage: the TOML format, its checks, the same checks of robots built in
Python, and the packaged paper arm.

References: the paper's Table 1 (Korayem et al. 2016), the section formulas of a solid rectangle
worked by hand, docs/model.md's 0.432 / 0.20939 kg/m, and Saint-Venant's exact series for the torsion
constant of a rectangle. Fast: no compiler, no SymPy.
"""
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import flexarm
import flexarm.modes
from flexarm.robot import (DEFAULT_ROBOT_PATH, Joint, Link, ModeCounts, Robot,
                           RobotDescriptionError, Section, check_modes, default_robot, load_robot,
                           rectangle_section, rectangle_torsion_constant, robot_from_dict)

# Table 1 of the paper, as printed (rotary inertia is printed x 1e-4).
TABLE1 = {
    "length": (0.5, 0.5),
    "height": (0.04, 0.0517),
    "thickness": (0.004, 0.0015),
    "EI_z": (14.93, 1.017),
    "mass_per_length": (0.504, 0.2442),
    "rotary_inertia": ((0.584e-4, 0.578e-4, 0.00578e-4), (0.4685e-4, 0.4681e-4, 0.0004e-4)),
    "motor_mass": 0.495, "G": 27e9, "kappa": 5 / 6, "Kv": 1100.0, "gamma": 0.2,
}


def arm() -> dict:
    """A valid two-link description (link 1 rectangle, link 2 properties), as tomllib gives it."""
    return {
        "name": "test-arm",
        "gravity": [0.0, 0.0, -9.81],
        "joints": [{}, {"alpha": 0.3, "d": 0.1, "theta0": -0.2}],
        "links": [
            {"length": 0.5, "modes": {"y": 2, "z": 1}, "kelvin_voigt": 1100.0, "air_damping": 0.2,
             "motor_mass": 0.495, "motor_inertia": [1e-5, 2e-5, 3e-5],
             "section": {"shape": "rectangle", "height": 0.04, "thickness": 0.004,
                         "E": 70e9, "G": 27e9, "density": 2700.0}},
            {"length": 0.4, "theory": "euler-bernoulli", "modes": {"y": 1, "torsion": 1},
             "section": {"shape": "properties", "E": 70e9, "G": 27e9, "EA": 5e6, "EI_y": 1200.0,
                         "EI_z": 1.0, "GJ": 1.5, "kappa": 0.8, "shear_area_y": 7e-5,
                         "shear_area_z": 8e-5, "mass_per_length": 0.25,
                         "rotary_inertia": [4e-5, 3e-5, 1e-5]}},
        ],
    }


def error_of(data: dict) -> str:
    """The message robot_from_dict raises for ``data`` (source ``arm.toml``)."""
    with pytest.raises(RobotDescriptionError) as info:
        robot_from_dict(data, "arm.toml")
    return str(info.value)


# --------------------------------------------------------------------------------- the paper arm

def test_default_robot_is_table1():
    robot = default_robot()
    assert robot.name == "paper-2link"
    assert robot.gravity == (0.0, 0.0, -9.81)
    assert all((j.alpha, j.d, j.theta0) == (0.0, 0.0, 0.0) for j in robot.joints)
    for i, link in enumerate(robot.links):
        s = link.section
        assert link.length == TABLE1["length"][i]
        assert s.EI_z == TABLE1["EI_z"][i]
        assert s.mass_per_length == TABLE1["mass_per_length"][i]
        assert s.rotary_inertia == pytest.approx(TABLE1["rotary_inertia"][i], rel=1e-12)
        assert (s.G, s.E) == (TABLE1["G"], 70e9)
        area = TABLE1["height"][i] * TABLE1["thickness"][i]
        assert s.kGA_y == s.kGA_z == pytest.approx(TABLE1["kappa"] * TABLE1["G"] * area, rel=1e-15)
        assert (link.kelvin_voigt, link.air_damping) == (TABLE1["Kv"], TABLE1["gamma"])
        assert (link.theory, link.modes) == ("timoshenko", ModeCounts(y=3))
    assert robot.links[0].tip_mass == TABLE1["motor_mass"]      # motor of joint 2
    assert robot.links[1].tip_mass == 0.0                        # no payload
    assert robot.links[0].tip_inertia == robot.links[1].tip_inertia == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("i", [0, 1])
def test_default_robot_derived_numbers_follow_the_rectangle_formulas(i):
    """EA, EI_y, GJ of paper_arm.toml are written to 5 significant digits: within 5e-5."""
    s = default_robot().links[i].section
    ref = rectangle_section(TABLE1["height"][i], TABLE1["thickness"][i], E=70e9, G=27e9,
                            density=2700.0)
    for name in ("EA", "EI_y", "GJ"):
        assert getattr(s, name) == pytest.approx(getattr(ref, name), rel=5e-5), name
    # E = 70 GPa agrees with Table 1's EI_z and the section (69.98 and 69.94 GPa): within 0.1 %.
    assert ref.EI_z == pytest.approx(TABLE1["EI_z"][i], rel=1e-3)


def test_default_path_is_the_packaged_file():
    assert DEFAULT_ROBOT_PATH.name == "paper_arm.toml"
    assert load_robot(DEFAULT_ROBOT_PATH) == default_robot()
    assert (flexarm.load_robot, flexarm.default_robot) == (load_robot, default_robot)
    assert flexarm.RobotDescriptionError is RobotDescriptionError


# ------------------------------------------------------------------------- rectangle derivations

def test_rectangle_section_hand_numbers():
    """Link 1 of the paper (40 x 4 mm), worked by hand: A = 1.6e-4 m^2, I_z = 6.4e-8 * 0.04 / 12."""
    s = rectangle_section(0.04, 0.004, E=70e9, G=27e9, density=2700.0)
    assert s.EA == pytest.approx(1.12e7, rel=1e-12)
    assert s.EI_z == pytest.approx(14.933333333333, rel=1e-12)     # 70e9 * 2.1333e-10
    assert s.EI_y == pytest.approx(1493.3333333333, rel=1e-12)     # 70e9 * 2.1333e-8
    assert s.kGA_y == s.kGA_z == pytest.approx(3.6e6, rel=1e-12)   # 5/6 * 27e9 * 1.6e-4
    assert s.mass_per_length == pytest.approx(0.432, rel=1e-12)    # docs/model.md, Table 2's rho A
    assert s.rotary_inertia == pytest.approx((5.8176e-5, 5.76e-5, 5.76e-7), rel=1e-12)
    # GJ: c = 1/3 - 0.21 * 0.1 * (1 - 1e-4/12) = 0.31233350833, J = c * 0.04 * 0.004^3
    assert s.GJ == pytest.approx(27e9 * 0.3123335083333 * 2.56e-9, rel=1e-12)


def test_rectangle_link2_mass_per_length_is_model_md():
    s = rectangle_section(0.0517, 0.0015, E=70e9, G=27e9, density=2700.0)
    assert s.mass_per_length == pytest.approx(0.209385, rel=1e-12)  # docs/model.md's 0.20939
    assert s.kGA_y == pytest.approx(1744875.0, rel=1e-12)


@pytest.mark.parametrize("i", [0, 1])
def test_rectangle_section_against_table1(i):
    """Aluminium at 2700 kg/m^3 and 70 GPa gives Table 1's EI_z and J within 0.5 %.

    Table 1's J is 0.35 % above 2700 kg/m^3 x I (it matches 2710 kg/m^3 to its printed digits);
    J_zz of link 2 is printed with one digit (0.0004e-4 vs 0.000393e-4) and is compared to 2 %.
    """
    s = rectangle_section(TABLE1["height"][i], TABLE1["thickness"][i], E=70e9, G=27e9,
                          density=2700.0)
    assert s.EI_z == pytest.approx(TABLE1["EI_z"][i], rel=5e-3)
    rel = (5e-3, 5e-3, 5e-3 if i == 0 else 2e-2)
    for got, want, tol in zip(s.rotary_inertia, TABLE1["rotary_inertia"][i], rel):
        assert got == pytest.approx(want, rel=tol)


@pytest.mark.parametrize("i", [0, 1])
def test_table1_rotary_inertia_is_2710_kg_per_m3(i):
    """At 2710 kg/m^3, J matches every printed digit of Table 1 (within half a unit of the last)."""
    s = rectangle_section(TABLE1["height"][i], TABLE1["thickness"][i], E=70e9, G=27e9,
                          density=2710.0)
    half_unit = ((0.0005e-4, 0.0005e-4, 0.000005e-4), (0.00005e-4, 0.00005e-4, 0.00005e-4))[i]
    for got, want, tol in zip(s.rotary_inertia, TABLE1["rotary_inertia"][i], half_unit):
        assert abs(got - want) <= tol


def saint_venant_torsion_constant(a, b, terms=200):
    """Exact torsion constant of an a x b rectangle, a >= b (Timoshenko & Goodier, series)."""
    s = sum(math.tanh(n * math.pi * a / (2 * b)) / n**5 for n in range(1, 2 * terms, 2))
    return a * b**3 / 3 * (1 - 192 / math.pi**5 * (b / a) * s)


@pytest.mark.parametrize("a, b, rel", [(1.0, 1.0, 2e-3), (2.0, 1.0, 1e-3), (4.0, 1.0, 2e-4),
                                       (0.04, 0.004, 5e-5), (0.0517, 0.0015, 1e-5)])
def test_torsion_constant_against_saint_venant(a, b, rel):
    """Roark's approximation: 0.18 % off for a square, 3e-5 at 10:1, better when thinner."""
    exact = saint_venant_torsion_constant(a, b)
    assert rectangle_torsion_constant(a, b) == pytest.approx(exact, rel=rel)
    assert rectangle_torsion_constant(b, a) == rectangle_torsion_constant(a, b)


# ------------------------------------------------------------------------------ loading and defaults

def test_load_from_file_fills_tip_loads_from_next_motor_and_payload(tmp_path):
    path = tmp_path / "three.toml"
    path.write_text("""
name = "three"
gravity = [0, -9.81, 0]
payload = { mass = 0.2, inertia = [1e-4, 2e-4, 3e-4] }
[[joints]]
[[joints]]
alpha = 1.5707963267948966
[[joints]]
d = 0.05
[[links]]
length = 0.5
motor_mass = 0.495
motor_inertia = [1e-5, 2e-5, 3e-5]
modes = { y = 2, z = 2 }
section = { shape = "rectangle", height = 0.04, thickness = 0.004, E = 70e9, G = 27e9, density = 2700 }
[[links]]
length = 0.4
section = { shape = "rectangle", height = 0.02, thickness = 0.002, E = 70e9, G = 27e9, density = 2700 }
[[links]]
length = 0.3
section = { shape = "rectangle", height = 0.02, thickness = 0.002, E = 70e9, G = 27e9, density = 2700, kappa = 1 }
""")
    robot = load_robot(path)
    assert load_robot(str(path)) == robot
    assert robot.gravity == (0.0, -9.81, 0.0)
    assert [link.tip_mass for link in robot.links] == [0.495, 0.0, 0.2]
    assert [link.tip_inertia for link in robot.links] == [(1e-5, 2e-5, 3e-5), (0.0, 0.0, 0.0),
                                                          (1e-4, 2e-4, 3e-4)]
    assert robot.joints[1].alpha == pytest.approx(math.pi / 2, rel=1e-15)
    assert robot.joints[2].d == 0.05
    assert robot.links[2].section.kGA_y == pytest.approx(27e9 * 4e-5, rel=1e-12)   # kappa = 1
    assert robot.links[0].modes == ModeCounts(y=2, z=2)


def test_the_rotary_inertia_convention_is_read_and_defaults_to_absolute():
    assert robot_from_dict(arm()).rotary_inertia == "absolute" == Robot(**ONE).rotary_inertia
    assert robot_from_dict({**arm(), "rotary_inertia": "paper"}).rotary_inertia == "paper"


def test_drive_fields_are_read_and_default_to_an_ideal_joint():
    data = arm()
    data["rotor_model"] = "reduced"
    data["joints"][0].update(rotor_inertia=0.1, gear_ratio=50, viscous_friction=0.02,
                             coulomb_friction=0.3, coulomb_velocity=0.05, torque_limit=2.5)
    robot = robot_from_dict(data)
    assert robot.rotor_model == "reduced" and Robot(**ONE).rotor_model == "complete"
    assert robot.joints[0] == Joint(0.0, 0.0, 0.0, 0.1, 50.0, 0.02, 0.3, 0.05, 2.5)
    ideal = robot.joints[1]
    assert (ideal.rotor_inertia, ideal.gear_ratio, ideal.viscous_friction, ideal.coulomb_friction,
            ideal.coulomb_velocity, ideal.torque_limit) == (0.0, 1.0, 0.0, 0.0, 1e-2, math.inf)
    assert not (ideal.has_rotor or ideal.has_friction or ideal.has_torque_limit or ideal.is_elastic)


def test_elastic_joint_fields_are_read():
    data = arm()
    data["joints"][1].update(rotor_inertia=1e-5, gear_ratio=80, joint_stiffness=120.0, joint_damping=0.4)
    joint = robot_from_dict(data).joints[1]
    assert (joint.joint_stiffness, joint.joint_damping, joint.is_elastic) == (120.0, 0.4, True)
    assert (Joint().joint_stiffness, Joint().joint_damping) == (0.0, 0.0)


def test_stribeck_fields_are_read_and_default_to_none():
    data = arm()
    data["joints"][0].update(coulomb_friction=0.1, stribeck_friction=0.3, stribeck_velocity=0.05)
    joint = robot_from_dict(data).joints[0]
    assert (joint.stribeck_friction, joint.stribeck_velocity, joint.has_stribeck, joint.has_friction) == (
        0.3, 0.05, True, True)
    assert (Joint().stribeck_friction, Joint().stribeck_velocity, Joint().has_stribeck) == (0.0, 0.1, False)
    assert Joint(stribeck_friction=0.2).has_friction


def test_only_documented_defaults_are_filled_in():
    data = arm()
    data["joints"][1] = {}
    data["links"][0] = {"length": 0.5, "section": data["links"][0]["section"]}
    robot = robot_from_dict(data)
    link = robot.links[0]
    assert robot.joints[1] == flexarm.Joint(0.0, 0.0, 0.0)
    assert (link.theory, link.modes, link.kelvin_voigt, link.air_damping) == (
        "timoshenko", ModeCounts(), 0.0, 0.0)
    assert (link.tip_mass, link.tip_inertia) == (0.0, (0.0, 0.0, 0.0))
    assert link.section.kGA_y == pytest.approx(5 / 6 * 27e9 * 1.6e-4, rel=1e-12)   # kappa 5/6
    assert robot.links[1].section.kGA_z == pytest.approx(0.8 * 27e9 * 8e-5, rel=1e-12)


# ------------------------------------------------------------------------------------ bad input

def _set(path, value):
    """A mutation of arm(): set (or, with value DELETE, remove) the item at ``path``."""
    def mutate(data):
        *parents, last = path
        for step in parents:
            data = data[step]
        if value is DELETE:
            del data[last]
        else:
            data[last] = value
    return mutate


def _rename(path, new):
    def mutate(data):
        *parents, old = path
        for step in parents:
            data = data[step]
        data[new] = data.pop(old)
    return mutate


DELETE = object()
L1, L2 = ("links", 0), ("links", 1)
S1, S2 = L1 + ("section",), L2 + ("section",)

BAD = [
    # missing required keys
    (_set(("name",), DELETE), "name: required key is missing"),
    (_set(("gravity",), DELETE), "gravity: required key is missing"),
    (_set(("joints",), DELETE), "joints: required key is missing"),
    (_set(L1 + ("length",), DELETE), "links[1].length: required key is missing"),
    (_set(S2 + ("EI_z",), DELETE), "links[2].section.EI_z: required key is missing"),
    (_set(S1 + ("density",), DELETE), "links[1].section.density: required key is missing"),
    (_set(S1 + ("shape",), DELETE),
     "links[1].section.shape: required key is missing (one of 'rectangle', 'properties')"),
    (_set(("payload",), {"inertia": [0, 0, 0]}), "payload.mass: required key is missing"),
    # the rotary-inertia convention
    (_set(("rotary_inertia",), "absolut"), "rotary_inertia: must be one of 'absolute', 'paper', got "
     "'absolut' (did you mean 'absolute'?)"),
    (_set(("rotary_inertia",), True), "rotary_inertia: must be a string, got a boolean (true)"),
    # unknown / misspelt keys
    (_rename(L1 + ("length",), "lenght"),
     "links[1].lenght: unknown key 'lenght' (did you mean 'length'?)"),
    (_rename(("gravity",), "gravty"), "gravty: unknown key 'gravty' (did you mean 'gravity'?)"),
    (_rename(S1 + ("density",), "densty"),
     "links[1].section.densty: unknown key 'densty' (did you mean 'density'?)"),
    (_set(L2 + ("colour",), "red"), "links[2].colour: unknown key 'colour' (known: length, theory, "
     "modes, kelvin_voigt, air_damping, damping_ratios, rayleigh, motor_mass, motor_inertia, section)"),
    (_set(("joints", 1, "theta"), 0.1),
     "joints[2].theta: unknown key 'theta' (did you mean 'theta0'?)"),
    (_set(S1 + ("EI_z",), 14.93),
     "links[1].section.EI_z: 'EI_z' is a key of shape = \"properties\", not of shape = \"rectangle\""),
    (_set(S2 + ("height",), 0.05),
     "links[2].section.height: 'height' is a key of shape = \"rectangle\", not of shape = "
     "\"properties\""),
    (_set(L1 + ("alpha",), 0.0), "links[1].alpha: joint geometry belongs in the [[joints]] table of "
     "this link (one [[joints]] table per link, in order), not in [[links]]"),
    # wrong types
    (_set(L1 + ("length",), "0.5"), "links[1].length: must be a number, got a string ('0.5')"),
    (_set(L1 + ("kelvin_voigt",), True),
     "links[1].kelvin_voigt: must be a number, got a boolean (true)"),
    (_set(("gravity",), [0.0, -9.81]), "gravity: must be an array of 3 numbers, got an array of 2"),
    (_set(("gravity",), 9.81), "gravity: must be an array of 3 numbers, got a float (9.81)"),
    (_set(L1 + ("motor_inertia",), [0.0, "a", 0.0]),
     "links[1].motor_inertia[2]: must be a number, got a string ('a')"),
    (_set(S2 + ("rotary_inertia",), [1e-5, 1e-5, 1e-5, 0.0]),
     "links[2].section.rotary_inertia: must be an array of 3 numbers, got an array of 4"),
    (_set(("name",), 3), "name: must be a string, got an integer (3)"),
    (_set(("name",), " "), "name: must not be empty"),
    (_set(L1 + ("section",), 3), "links[1].section: must be a table, got an integer (3)"),
    (_set(L1 + ("modes",), 3), "links[1].modes: must be a table, got an integer (3)"),
    (_set(("links",), "x"), "links: must be an array of tables, got a string ('x')"),
    (_set(("joints", 1), 0.0), "joints[2]: must be a table, got a float (0.0)"),
    (_set(("joints", 0, "d"), "x"), "joints[1].d: must be a number, got a string ('x')"),
    # non-finite numbers
    (_set(S2 + ("EI_z",), math.inf), "links[2].section.EI_z: must be a finite number, got inf"),
    (_set(S1 + ("density",), math.nan), "links[1].section.density: must be a finite number, got nan"),
    (_set(("gravity",), [0.0, 0.0, -math.inf]), "gravity[3]: must be a finite number, got -inf"),
    # non-positive lengths, stiffnesses, moduli, density, dimensions, mass per length
    (_set(L1 + ("length",), 0.0), "links[1].length: must be a positive number, got 0.0"),
    (_set(L2 + ("length",), -0.4), "links[2].length: must be a positive number, got -0.4"),
    (_set(S2 + ("EI_z",), -3.0), "links[2].section.EI_z: must be a positive number, got -3.0"),
    (_set(S2 + ("mass_per_length",), 0),
     "links[2].section.mass_per_length: must be a positive number, got 0.0"),
    (_set(S2 + ("EA",), -1.0), "links[2].section.EA: must be a positive number, got -1.0"),
    (_set(S2 + ("GJ",), 0.0), "links[2].section.GJ: must be a positive number, got 0.0"),
    (_set(S2 + ("shear_area_z",), 0.0),
     "links[2].section.shear_area_z: must be a positive number, got 0.0"),
    (_set(S1 + ("E",), 0.0), "links[1].section.E: must be a positive number, got 0.0"),
    (_set(S2 + ("G",), -27e9), "links[2].section.G: must be a positive number, got -27000000000.0"),
    (_set(S1 + ("density",), 0), "links[1].section.density: must be a positive number, got 0.0"),
    (_set(S1 + ("height",), 0.0), "links[1].section.height: must be a positive number, got 0.0"),
    (_set(S1 + ("thickness",), -0.004),
     "links[1].section.thickness: must be a positive number, got -0.004"),
    # negative damping, masses, inertias
    (_set(L1 + ("kelvin_voigt",), -1.0),
     "links[1].kelvin_voigt: must be a non-negative number, got -1.0"),
    (_set(L1 + ("air_damping",), -0.2),
     "links[1].air_damping: must be a non-negative number, got -0.2"),
    (_set(L1 + ("motor_mass",), -0.5), "links[1].motor_mass: must be a non-negative number, got -0.5"),
    (_set(L1 + ("motor_inertia",), [0.0, -1e-5, 0.0]),
     "links[1].motor_inertia[2]: must be a non-negative number, got -1e-05"),
    (_set(("payload",), {"mass": -0.1}), "payload.mass: must be a non-negative number, got -0.1"),
    (_set(("payload",), {"mass": 0.1, "inertia": [0, 0, -1]}),
     "payload.inertia[3]: must be a non-negative number, got -1.0"),
    (_set(S2 + ("rotary_inertia",), [-4e-5, 3e-5, 1e-5]),
     "links[2].section.rotary_inertia[1]: must be a non-negative number, got -4e-05"),
    # kappa outside (0, 1]
    (_set(S2 + ("kappa",), 0.0), "links[2].section.kappa: must be in (0, 1], got 0.0"),
    (_set(S1 + ("kappa",), 1.2), "links[1].section.kappa: must be in (0, 1], got 1.2"),
    # unknown theory, shape, mode family; bad mode counts
    (_set(L1 + ("theory",), "timoshenco"), "links[1].theory: must be one of 'timoshenko', "
     "'euler-bernoulli', got 'timoshenco' (did you mean 'timoshenko'?)"),
    (_set(S1 + ("shape",), "circle"),
     "links[1].section.shape: must be one of 'rectangle', 'properties', got 'circle'"),
    (_set(L1 + ("modes",), {"torsoin": 1}),
     "links[1].modes.torsoin: unknown mode family 'torsoin' (did you mean 'torsion'?)"),
    (_set(L1 + ("modes",), {"x": 1}),
     "links[1].modes.x: unknown mode family 'x' (known: y, z, torsion, axial)"),
    (_set(L1 + ("modes", "y"), -1), "links[1].modes.y: must be a non-negative integer, got an "
     "integer (-1)"),
    (_set(L2 + ("modes", "y"), 2.0), "links[2].modes.y: must be a non-negative integer, got a float "
     "(2.0)"),
    (_set(L2 + ("modes", "torsion"), True),
     "links[2].modes.torsion: must be a non-negative integer, got a boolean (true)"),
    # angles in degrees by mistake
    (_set(("joints", 1, "alpha"), 90), "joints[2].alpha: must be an angle in radians in [-pi, pi], "
     "got 90.0 (90 degrees is 1.5707963267948966 rad)"),
    (_set(("joints", 0, "theta0"), 30.0), "joints[1].theta0: must be an angle in radians in "
     "[-pi, pi], got 30.0 (30 degrees is 0.5235987755982988 rad)"),
    # numbers beyond the floats, and derived values that leave them
    (_set(L1 + ("length",), 10**400),
     "links[1].length: must be a finite number, got 1" + "0" * 36 + "..."),
    (lambda d: d["links"][0]["section"].update(E=1e300, height=1e10, thickness=1e10),
     "links[1].section.EA: must be a finite number, got inf"),
    (lambda d: d["links"][1]["section"].update(G=1e-30, shear_area_y=1e-300),   # kappa G A = 0
     "links[2].section.kGA_y: must be a positive number, got 0.0"),
    # the payload's values, checked by Link, reported at the keys of [payload]
    (_set(("payload",), {"mass": "x"}), "payload.mass: must be a number, got a string ('x')"),
    (_set(("payload",), {"mass": 0.1, "inertia": [0, 0]}),
     "payload.inertia: must be an array of 3 numbers, got an array of 2"),
    # counts of joints and links
    (_set(("joints",), [{}]), "joints: there are 1 [[joints]] tables and 2 [[links]] tables; give "
     "exactly one joint per link, in the same order"),
    (lambda d: d.update(links=[], joints=[]), "links: must hold at least one [[links]] table"),
    # a motor on the last link
    (_set(L2 + ("motor_mass",), 0.1), "links[2].motor_mass: the last link has no next joint, so no "
     "motor at its tip; describe a mass at the tip of the arm in [payload]"),
    (_set(L2 + ("motor_inertia",), [0, 0, 0]), "links[2].motor_inertia: the last link has no next "
     "joint, so no motor at its tip; describe a mass at the tip of the arm in [payload]"),
    # drives (docs/model.md, "Drives")
    (_set(("joints", 0, "rotor_inertia"), -0.1),
     "joints[1].rotor_inertia: must be a non-negative number, got -0.1"),
    (_set(("joints", 1, "gear_ratio"), 0), "joints[2].gear_ratio: must be a positive number, got 0.0"),
    (_set(("joints", 1, "gear_ratio"), -50.0),
     "joints[2].gear_ratio: must be a positive number, got -50.0"),
    (_set(("joints", 1, "gear_ratio"), 50.0), "joints[2].gear_ratio: a gear ratio (50.0) acts only through "
     "a rotor (the torque is the joint-side torque): give rotor_inertia > 0, or leave gear_ratio at 1"),
    (_set(("joints", 0, "coulomb_velocity"), 0.0),
     "joints[1].coulomb_velocity: must be a positive number, got 0.0"),
    (_set(("joints", 0, "viscous_friction"), -1e-3),
     "joints[1].viscous_friction: must be a non-negative number, got -0.001"),
    (_set(("joints", 1, "coulomb_friction"), -0.2),
     "joints[2].coulomb_friction: must be a non-negative number, got -0.2"),
    (_set(("joints", 1, "torque_limit"), 0.0),
     "joints[2].torque_limit: must be a positive number (or inf: no limit), got 0.0"),
    (_set(("joints", 0, "torque_limit"), -float("inf")),
     "joints[1].torque_limit: must be a positive number (or inf: no limit), got -inf"),
    (_set(("rotor_model",), "full"), "rotor_model: must be one of 'complete', 'reduced', got 'full'"),
    # Stribeck friction
    (_set(("joints", 0, "stribeck_friction"), -0.1),
     "joints[1].stribeck_friction: must be a non-negative number, got -0.1"),
    (_set(("joints", 1, "stribeck_velocity"), 0.0),
     "joints[2].stribeck_velocity: must be a positive number, got 0.0"),
    # elastic joints
    (_set(("joints", 1, "joint_stiffness"), -5.0),
     "joints[2].joint_stiffness: must be a non-negative number, got -5.0"),
    (lambda d: d["joints"][0].update(rotor_inertia=1e-4, joint_stiffness=50.0, joint_damping=-0.1),
     "joints[1].joint_damping: must be a non-negative number, got -0.1"),
    (_set(("joints", 0, "joint_stiffness"), 50.0), "joints[1].joint_stiffness: an elastic joint "
     "(joint_stiffness > 0) needs a rotor on its motor side: give rotor_inertia > 0"),
    (lambda d: d["joints"][1].update(rotor_inertia=1e-4, joint_damping=0.1), "joints[2].joint_damping: "
     "joint damping acts in parallel with the joint spring: give joint_stiffness > 0 (a rigid joint has "
     "no damping of its own; use viscous_friction)"),
    (_set(("links", 0, "gear_ratio"), 10.0), "links[1].gear_ratio: joint geometry belongs in the "
     "[[joints]] table of this link (one [[joints]] table per link, in order), not in [[links]]"),
]


@pytest.mark.parametrize("mutate, message", BAD, ids=[m for _, m in BAD])
def test_bad_description_names_source_field_and_rule(mutate, message):
    data = arm()
    mutate(data)
    assert error_of(data) == "arm.toml: " + message


def test_the_valid_base_description_loads():
    robot = robot_from_dict(arm(), "arm.toml")
    built_in_python = arm()
    built_in_python["gravity"] = (0.0, 0.0, -9.81)           # tuples are arrays too
    assert robot_from_dict(built_in_python, "arm.toml") == robot
    assert [link.tip_mass for link in robot.links] == [0.495, 0.0]
    assert robot.links[1].section.kGA_y == pytest.approx(0.8 * 27e9 * 7e-5, rel=1e-12)


def test_top_level_must_be_a_table():
    assert error_of([]) == "arm.toml: must be a table, got an array ([])"


def test_bad_description_error_is_a_value_error():
    assert issubclass(RobotDescriptionError, ValueError)


# ------------------------------------------------------------------------------- file problems

def test_an_integer_too_long_to_read_is_invalid_toml(tmp_path):
    """tomllib raises a bare ValueError for an integer of over 4300 digits."""
    path = tmp_path / "long.toml"
    path.write_text('name = "x"\ngravity = [0, 0, ' + "9" * 5000 + "]\n")
    with pytest.raises(RobotDescriptionError) as info:
        load_robot(path)
    assert str(info.value).startswith(f"{path}: invalid TOML: Exceeds the limit (4300 digits)")


def test_toml_syntax_error_names_the_file_and_line(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "x"\ngravity = 0 0\n')
    with pytest.raises(RobotDescriptionError, match=r"broken\.toml: invalid TOML: .*line 2") as info:
        load_robot(path)
    assert str(info.value).startswith(f"{path}: invalid TOML: ")


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(RobotDescriptionError) as info:
        load_robot(path)
    assert str(info.value) == f"{path}: file not found"


def test_unreadable_path(tmp_path):
    with pytest.raises(RobotDescriptionError) as info:
        load_robot(tmp_path)
    assert str(info.value).startswith(f"{tmp_path}: cannot read the file (")


def test_error_in_a_file_names_the_file_and_field(tmp_path):
    text = DEFAULT_ROBOT_PATH.read_text().replace("EI_z = 14.93", "EI_z = -3.0")
    path = tmp_path / "paper_arm.toml"
    path.write_text(text)
    with pytest.raises(RobotDescriptionError) as info:
        load_robot(path)
    assert str(info.value) == f"{path}: links[1].section.EI_z: must be a positive number, got -3.0"
    assert Path(str(info.value).split(": ")[0]).name == "paper_arm.toml"


# ------------------------------------------------------------------------ the mode solver check

def test_every_requested_family_is_asked_of_the_mode_solver(monkeypatch):
    asked = []
    solve = flexarm.modes.link_modes

    def spy(link, family, count):
        asked.append((link.length, family, count))
        return solve(link, family, count)

    monkeypatch.setattr(flexarm.modes, "link_modes", spy)
    robot_from_dict(arm())
    assert asked == [(0.5, "y", 2), (0.5, "z", 1), (0.4, "y", 1), (0.4, "torsion", 1)]


def test_mode_count_the_solver_cannot_deliver():
    data = arm()
    data["links"][1]["modes"]["torsion"] = flexarm.modes.MAX_MODES + 1
    message = error_of(data)
    assert message.startswith("arm.toml: links[2].modes.torsion: ")
    with pytest.raises(flexarm.modes.ModeError) as solver:
        flexarm.modes.link_modes(robot_from_dict(arm()).links[1], "torsion",
                                 flexarm.modes.MAX_MODES + 1)
    assert message == "arm.toml: links[2].modes.torsion: " + str(solver.value)


# ------------------------------------------------------------------ robots built in Python

SECTION = rectangle_section(0.04, 0.004, E=70e9, G=27e9, density=2700.0)
LINK = Link(length=0.5, section=SECTION)
ONE = dict(name="x", joints=(Joint(),), links=(LINK,))   # a valid one-link robot's arguments

BAD_PYTHON = [
    # the chain: one joint per link, at least one link, parts of the right kind
    (lambda: Robot(name="x", joints=(Joint(),), links=(LINK, LINK)),
     "Robot: joints: there are 1 Joints and 2 Links; give exactly one joint per link, in the same order"),
    (lambda: Robot(name="x", joints=(Joint(),) * 3, links=[LINK, LINK]),
     "Robot: joints: there are 3 Joints and 2 Links; give exactly one joint per link, in the same order"),
    (lambda: Robot(name="x", joints=(), links=()), "Robot: links: must hold at least one Link"),
    (lambda: Robot(**{**ONE, "links": (Joint(),)}),
     "Robot: links[1]: must be a Link, got a Joint (Joint(alpha=0.0, d=0.0, theta0=0.0, r...)"),
    (lambda: Robot(**{**ONE, "joints": Joint()}),
     "Robot: joints: must be a tuple of Joint, got a Joint (Joint(alpha=0.0, d=0.0, theta0=0.0, r...)"),
    (lambda: Robot(**{**ONE, "name": None}), "Robot: name: must be a string, got a NoneType (None)"),
    (lambda: Joint(rotor_inertia=-1.0), "Joint: rotor_inertia: must be a non-negative number, got -1.0"),
    (lambda: Joint(gear_ratio=0.0), "Joint: gear_ratio: must be a positive number, got 0.0"),
    (lambda: Joint(coulomb_velocity=-1e-3),
     "Joint: coulomb_velocity: must be a positive number, got -0.001"),
    (lambda: Joint(viscous_friction=-2.0), "Joint: viscous_friction: must be a non-negative number, got -2.0"),
    (lambda: Joint(coulomb_friction=-0.5), "Joint: coulomb_friction: must be a non-negative number, got -0.5"),
    (lambda: Joint(torque_limit=-3.0),
     "Joint: torque_limit: must be a positive number (or inf: no limit), got -3.0"),
    (lambda: Joint(torque_limit=math.nan), "Joint: torque_limit: must be a positive number (or inf: no limit), got nan"),
    (lambda: Joint(stribeck_friction=-0.3), "Joint: stribeck_friction: must be a non-negative number, got -0.3"),
    (lambda: Joint(stribeck_velocity=-0.1), "Joint: stribeck_velocity: must be a positive number, got -0.1"),
    (lambda: Joint(coulomb_friction=0.3, stribeck_friction=0.2), "Joint: stribeck_friction: the breakaway "
     "torque must be at least coulomb_friction (0.3), got 0.2: below it the friction would rise away from "
     "rest, not fall as a Stribeck curve does (0: no Stribeck effect)"),
    (lambda: Joint(rotor_inertia=1e-4, joint_stiffness=math.nan),
     "Joint: joint_stiffness: must be a finite number, got nan"),
    (lambda: Joint(gear_ratio=100.0), "Joint: gear_ratio: a gear ratio (100.0) acts only through a rotor (the "
     "torque is the joint-side torque): give rotor_inertia > 0, or leave gear_ratio at 1"),
    (lambda: Joint(joint_stiffness=10.0), "Joint: joint_stiffness: an elastic joint (joint_stiffness > 0) "
     "needs a rotor on its motor side: give rotor_inertia > 0"),
    (lambda: Joint(rotor_inertia=1e-4, joint_damping=0.2), "Joint: joint_damping: joint damping acts in "
     "parallel with the joint spring: give joint_stiffness > 0 (a rigid joint has no damping of its own; "
     "use viscous_friction)"),
    (lambda: Robot(**ONE, rotor_model="armature"),
     "Robot: rotor_model: must be one of 'complete', 'reduced', got 'armature'"),
    (lambda: Robot(**{**ONE, "name": ""}), "Robot: name: must not be empty"),
    # gravity
    (lambda: Robot(**ONE, gravity=(0.0, -9.81)),
     "Robot: gravity: must be an array of 3 numbers, got an array of 2"),
    (lambda: Robot(**ONE, gravity=(0.0, 0.0, math.nan)),
     "Robot: gravity[3]: must be a finite number, got nan"),
    (lambda: Robot(**ONE, gravity="down"),
     "Robot: gravity: must be an array of 3 numbers, got a string ('down')"),
    # the rotary-inertia convention
    (lambda: Robot(**ONE, rotary_inertia="Paper"),
     "Robot: rotary_inertia: must be one of 'absolute', 'paper', got 'Paper' (did you mean 'paper'?)"),
    (lambda: replace(Robot(**ONE), rotary_inertia=None),
     "Robot: rotary_inertia: must be a string, got a NoneType (None)"),
    # links
    (lambda: Link(length=0.5, section=SECTION, tip_mass=-5),
     "Link: tip_mass: must be a non-negative number, got -5.0"),
    (lambda: Link(length=-0.5, section=SECTION), "Link: length: must be a positive number, got -0.5"),
    (lambda: Link(length=0, section=SECTION), "Link: length: must be a positive number, got 0.0"),
    (lambda: Link(length=math.nan, section=SECTION), "Link: length: must be a finite number, got nan"),
    (lambda: Link(length="0.5", section=SECTION), "Link: length: must be a number, got a string ('0.5')"),
    (lambda: Link(length=True, section=SECTION), "Link: length: must be a number, got a boolean (true)"),
    (lambda: Link(length=0.5, section=SECTION, kelvin_voigt=math.inf),
     "Link: kelvin_voigt: must be a finite number, got inf"),
    (lambda: Link(length=0.5, section=SECTION, air_damping=-0.2),
     "Link: air_damping: must be a non-negative number, got -0.2"),
    (lambda: Link(length=0.5, section=SECTION, tip_inertia=(0.0, -1e-5, 0.0)),
     "Link: tip_inertia[2]: must be a non-negative number, got -1e-05"),
    (lambda: Link(length=0.5, section=SECTION, tip_inertia=[0.0, 0.0]),
     "Link: tip_inertia: must be an array of 3 numbers, got an array of 2"),
    (lambda: Link(length=0.5, section=SECTION, theory="timoshenco"), "Link: theory: must be one of "
     "'timoshenko', 'euler-bernoulli', got 'timoshenco' (did you mean 'timoshenko'?)"),
    (lambda: Link(length=0.5, section=None), "Link: section: must be a Section, got a NoneType (None)"),
    (lambda: Link(length=0.5, section=SECTION, modes={"y": 2}),
     "Link: modes: must be a ModeCounts, got a table ({'y': 2})"),
    (lambda: replace(LINK, length=-1.0), "Link: length: must be a positive number, got -1.0"),
    # mode counts
    (lambda: ModeCounts(y=-1), "ModeCounts: y: must be a non-negative integer, got an integer (-1)"),
    (lambda: ModeCounts(z=2.0), "ModeCounts: z: must be a non-negative integer, got a float (2.0)"),
    (lambda: ModeCounts(torsion=True),
     "ModeCounts: torsion: must be a non-negative integer, got a boolean (true)"),
    # joints: angles in radians
    (lambda: Joint(alpha=90), "Joint: alpha: must be an angle in radians in [-pi, pi], got 90.0 "
     "(90 degrees is 1.5707963267948966 rad)"),
    (lambda: Joint(theta0=-200.0), "Joint: theta0: must be an angle in radians in [-pi, pi], got "
     "-200.0 (-200 degrees is -3.490658503988659 rad)"),
    (lambda: Joint(alpha=-4), "Joint: alpha: must be an angle in radians in [-pi, pi], got -4.0 "
     "(-4 degrees is -0.06981317007977318 rad)"),
    (lambda: Joint(d=math.nan), "Joint: d: must be a finite number, got nan"),
    (lambda: Joint(d="0.1"), "Joint: d: must be a number, got a string ('0.1')"),
    # sections: positive stiffnesses, moduli and mass per length, non-negative rotary inertia
    (lambda: replace(SECTION, EI_z=0.0), "Section: EI_z: must be a positive number, got 0.0"),
    (lambda: replace(SECTION, E=-70e9), "Section: E: must be a positive number, got -70000000000.0"),
    (lambda: replace(SECTION, kGA_y=math.nan), "Section: kGA_y: must be a finite number, got nan"),
    (lambda: replace(SECTION, kGA_z=0), "Section: kGA_z: must be a positive number, got 0.0"),
    (lambda: replace(SECTION, mass_per_length="x"),
     "Section: mass_per_length: must be a number, got a string ('x')"),
    (lambda: replace(SECTION, rotary_inertia=(-1e-5, 0.0, 0.0)),
     "Section: rotary_inertia[1]: must be a non-negative number, got -1e-05"),
    (lambda: rectangle_section(0.0, 0.004, E=70e9, G=27e9, density=2700.0),
     "rectangle_section: height: must be a positive number, got 0.0"),
    (lambda: rectangle_section(0.04, 0.004, E=70e9, G=27e9, density=2700.0, kappa=1.5),
     "rectangle_section: kappa: must be in (0, 1], got 1.5"),
    (lambda: rectangle_section(1e10, 1e10, E=1e300, G=27e9, density=2700.0),   # E A overflows
     "Section: EA: must be a finite number, got inf"),
]


@pytest.mark.parametrize("make, message", BAD_PYTHON, ids=[m for _, m in BAD_PYTHON])
def test_bad_python_robot_names_class_field_and_rule(make, message):
    with pytest.raises(RobotDescriptionError) as info:
        make()
    assert str(info.value) == message


def python_arm() -> Robot:
    """arm() built in Python, with lists and integers where the file has arrays and numbers."""
    link1 = Link(length=0.5, section=rectangle_section(0.04, 0.004, E=70e9, G=27e9, density=2700),
                 modes=ModeCounts(y=2, z=1), kelvin_voigt=1100, air_damping=0.2, tip_mass=0.495,
                 tip_inertia=[1e-5, 2e-5, 3e-5])
    section2 = Section(E=70e9, G=27e9, EA=5e6, EI_y=1200, EI_z=1, GJ=1.5, kGA_y=0.8 * 27e9 * 7e-5,
                       kGA_z=0.8 * 27e9 * 8e-5, mass_per_length=0.25, rotary_inertia=[4e-5, 3e-5, 1e-5])
    link2 = Link(length=0.4, section=section2, modes=ModeCounts(y=1, torsion=1),
                 theory="euler-bernoulli")
    return Robot(name="test-arm", joints=[Joint(), Joint(alpha=0.3, d=0.1, theta0=-0.2)],
                 links=[link1, link2], gravity=[0, 0, -9.81])


def test_python_robot_equals_the_file_one_and_is_normalised():
    robot = python_arm()
    assert robot == robot_from_dict(arm()) and hash(robot) == hash(robot_from_dict(arm()))
    assert type(robot.joints) is tuple and type(robot.links) is tuple
    assert robot.gravity == (0.0, 0.0, -9.81) and type(robot.gravity[0]) is float
    section = robot.links[1].section
    assert type(section.EI_z) is float and section.rotary_inertia == (4e-5, 3e-5, 1e-5)
    assert type(robot.links[0].kelvin_voigt) is float and robot.links[0].tip_inertia == (1e-5, 2e-5, 3e-5)
    counts = ModeCounts(y=np.int64(2))
    assert counts == ModeCounts(y=2) and type(counts.y) is int
    assert type(Link(length=np.float32(0.5), section=SECTION).length) is float


@pytest.mark.parametrize("alpha", [math.pi, -math.pi, math.pi / 2, 3.141593, -3.141593, 0.0])
def test_angles_of_pi_and_rounded_pi_are_radians(alpha):
    assert Joint(alpha=alpha, theta0=alpha).alpha == alpha
    beyond = math.copysign(math.pi + 2e-6, alpha)
    with pytest.raises(RobotDescriptionError, match=r"^Joint: theta0: must be an angle in radians"):
        Joint(theta0=beyond)


def test_mode_check_of_a_python_robot_names_the_field():
    """The rule the TOML reader asks of the mode solver (check_modes; build and with_parameters
    call it too): a Python-built robot gets the same message, with Robot as the source."""
    robot = python_arm()
    check_modes(robot)
    too_many_modes = ModeCounts(y=flexarm.modes.MAX_MODES + 1)
    too_many = replace(robot, links=(robot.links[0], replace(robot.links[1], modes=too_many_modes)))
    with pytest.raises(RobotDescriptionError) as info:
        check_modes(too_many)
    with pytest.raises(flexarm.modes.ModeError) as solver:
        flexarm.modes.link_modes(too_many.links[1], "y", flexarm.modes.MAX_MODES + 1)
    assert str(info.value) == "Robot: links[2].modes.y: " + str(solver.value)
    no_polar_inertia = replace(robot.links[1], section=replace(robot.links[1].section,
                                                               rotary_inertia=(0.0, 3e-5, 1e-5)))
    with pytest.raises(RobotDescriptionError, match=r"^Robot: links\[2\]\.modes\.torsion: "
                                                    r"link\.section\.rotary_inertia\[0\] must be > 0"):
        check_modes(replace(robot, links=(robot.links[0], no_polar_inertia)))


def test_build_rejects_what_is_not_a_robot_before_generating(tmp_path):
    """No compiler: build() checks its argument first, and also the modes before generating."""
    with pytest.raises(TypeError, match=r"^build\(\) needs a flexarm\.Robot, got a str \('arm\.toml'\); "
                                        r"read a description file with flexarm\.load_robot\(path\)$"):
        flexarm.build("arm.toml", build_dir=tmp_path)
    with pytest.raises(TypeError, match=r"^build\(\) needs a flexarm\.Robot, got a dict \(\{\}\)$"):
        flexarm.build({}, build_dir=tmp_path)
    robot = python_arm()
    too_many = replace(robot, links=(replace(robot.links[0], modes=ModeCounts(z=41)), robot.links[1]))
    with pytest.raises(RobotDescriptionError, match=r"^Robot: links\[1\]\.modes\.z: link of length 0\.5 m, "
                                                    "family z: 41 modes requested"):
        flexarm.build(too_many, build_dir=tmp_path)
    assert not any(tmp_path.iterdir())


# ---------------------------------------------------------------------------------- documentation

def test_the_documented_example_loads(tmp_path):
    doc = (Path(__file__).parents[1] / "README.md").read_text().split("## Describing a robot")[1]
    example = doc.split("```toml\n")[1].split("```")[0]
    path = tmp_path / "three-link.toml"
    path.write_text(example)
    robot = load_robot(path)
    assert robot.n_links == 3
    assert [link.tip_mass for link in robot.links] == [0.8, 0.495, 0.2]
    assert robot.links[0].modes == ModeCounts(y=2, z=2, torsion=1)
    assert robot.links[2].theory == "euler-bernoulli"
    # the square section of link 1: I_y = I_z, J = 0.1408 h^4 (Roark, c = 0.140833)
    s = robot.links[0].section
    assert s.EI_y == s.EI_z
    assert s.GJ == pytest.approx(27e9 * 0.1408333333 * 0.04**4, rel=1e-9)


def test_default_arm_takes_a_family_name_as_one_family():
    """A string was iterated letter by letter: 'yz' gave y and z modes, 'torsion' an unknown family 't'."""
    assert flexarm.default_arm(1, 2, "torsion").links[0].modes == ModeCounts(torsion=2)
    with pytest.raises(ValueError, match=r"unknown mode families \['yz'\]: choose from y, z, torsion, axial"):
        flexarm.default_arm(1, 2, "yz")
