"""The runtime parameter table against its three readers: names, values and the generated code.

Every parameter the optimised routines read must be an entry of the table with a finite value, and
every entry must be read, for structures of 1-3 links with every mode family, exact and runtime
twists and joint offsets, in both rotary-inertia conventions, with exceptions the physics fixes and
:func:`unread_by_structure` states: entries of link 1 that the recursion (in the frame of joint 1)
multiplies by structural zeros, the tip rotation of the last link, and gravity components and second
moments an arm's equations cannot contain.
"""
from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import flexarm.parameter_table as table_module
from flexarm import Joint, ModeCounts
from flexarm.arms import default_arm
from flexarm.build import model_meta
from flexarm.generator import generate_sources
from flexarm.generator.derivation import derive
from flexarm.generator.optimise import make_routines
from flexarm.modal_integrals import link_integrals
from flexarm.parameter_table import PARAMETER_KINDS, SCOPES, markdown_table, parameter_table
from flexarm.parameters import parameter_values
from flexarm.structure import structure_of

README = Path(__file__).resolve().parents[1] / "README.md"


def planar_2link():
    """The default arm: y modes, every twist exactly 0, no offsets."""
    return default_arm(2, 2)


def spatial_1link():
    """One link with a mode of every family, a runtime twist and both offsets."""
    robot = default_arm(1, 1, families=("y", "z", "torsion", "axial"))
    return replace(robot, joints=(Joint(alpha=0.4, d=0.1, theta0=0.3),), gravity=(1.0, -2.0, -9.81))


def spatial_3link():
    """Three links: y, z, torsion / axial, y / y, z, torsion modes; twists 0.3, pi/2, -pi/2."""
    robot = default_arm(3, 1, families=("y", "z", "torsion"))
    joints = (Joint(alpha=0.3, d=0.1, theta0=0.2), Joint(alpha=math.pi / 2, d=0.05),
              Joint(alpha=-math.pi / 2, theta0=-0.4))
    links = (robot.links[0], replace(robot.links[1], modes=ModeCounts(y=1, axial=1)), robot.links[2])
    return replace(robot, joints=joints, links=links, gravity=(0.5, -1.0, -9.81))


def rigid_2link():
    """No modes: only lengths, offsets, C3, C5 and gravity; a runtime twist on joint 2."""
    robot = default_arm(2, 0)
    return replace(robot, joints=(Joint(d=0.02), Joint(alpha=1.0, theta0=0.5)), gravity=(0.0, -9.81, -1.0))


def planar_offset_2link():
    """y and axial modes, twist pi on joint 2 and an offset d2: planar, but offset along z."""
    robot = default_arm(2, 1, families=("y", "axial"))
    return replace(robot, joints=(Joint(), Joint(alpha=math.pi, d=0.1)))


def torsion_axial_1link():
    """Two torsion and two axial modes: nothing leaves the x-y plane of joint 1."""
    return replace(default_arm(1, 2, families=("torsion", "axial")), joints=(Joint(theta0=0.3),))


def spatial_3link_paper():
    """spatial_3link with the paper's rotary-inertia convention (C4 instead of C1r, C2r, C3r)."""
    return replace(spatial_3link(), rotary_inertia="paper")


def spatial_3link_stiffened():
    """spatial_3link with geometric stiffening (the shortening integrals Gl, G0, G1, G2, G3)."""
    return replace(spatial_3link(), geometric_stiffening=True)


def planar_2link_stiffened():
    """The default arm with geometric stiffening."""
    return replace(planar_2link(), geometric_stiffening=True)


ROBOTS = {"planar_2link": (planar_2link, {"C3r_2_z"}), "spatial_1link": (spatial_1link, set()),
          "spatial_3link": (spatial_3link, set()), "rigid_2link": (rigid_2link, set()),
          "planar_offset_2link": (planar_offset_2link, {"C3r_2_z"}),
          "torsion_axial_1link": (torsion_axial_1link, set()),
          "spatial_3link_paper": (spatial_3link_paper, set()),
          "spatial_3link_stiffened": (spatial_3link_stiffened, set()),
          "planar_2link_stiffened": (planar_2link_stiffened, {"C3r_2_z"})}
"""name: (robot, the entries its equations cannot contain beyond link 1's: the second moment along z,
S_z, of a link of a planar arm, whose sections all turn about z only; g_z of an arm whose masses move
in the x-y plane at a constant height is read by the accelerometers' specific force a - g)."""


def rotary_position(entry, structure):
    """Where in the 3x3 block of C1, C2 or C3 a rotary entry (C1r, C2r, C3r) of axis a sits:
    C3r (a, a); C2r of a mode turning about e_c (a, b) with e_c x e_a = +-e_b; C1r of modes
    turning about e_c, e_d (b, b') with e_c x e_a = +-e_b, e_d x e_a = +-e_b'."""
    axis = "xyz".index(entry.name[-1])
    turned = [np.flatnonzero(np.cross(np.eye(3)[structure.links[entry.link - 1].modes[m].rotation_component],
                                      np.eye(3)[axis]))[0] for m in entry.modes]
    return (axis, axis) if not turned else (axis, turned[0]) if len(turned) == 1 else tuple(turned)


def unread_by_structure(structure) -> set:
    """Entries the generated code cannot read, whatever the values.

    The recursion runs in the frame of joint 1, which neither translates nor turns except about z_1:
    of link 1's inertia entries it reads only what a rotation about z_1 sees (not C3_1_03, C3_1_33
    or row 3 of C2; row 0 of C2 of y and axial modes only; C1 between modes of one displacement
    component or both in the x-y plane; likewise the rotary parts C1r, C2r, C3r only where they sit
    in the x-y block, or for C1r on the diagonal: :func:`rotary_position`) and link 1's mass C5_1_3
    only through the height of the offset d1 in the potential. (The tip rotation of the last link,
    which turns no further link, is read by the end effector's pose.)
    """
    unread = set()
    for entry in parameter_table(structure).entries:
        kind, link = entry.kind.name, entry.link
        components = [structure.links[link - 1].modes[m].component for m in entry.modes] if link else []
        if link != 1:
            continue
        if (kind in ("C3_{i}_03", "C3_{i}_33", "C2_{i}_{k}_3")
                or kind == "C5_{i}_3" and not structure.links[0].has_offset
                or kind == "C2_{i}_{k}_0" and components[0] == 2
                or kind == "G2_{i}_{k}_{j}_{m}" and components[0] == 2
                or kind == "C1_{i}_{k}_{j}" and len(set(components)) == 2 and not set(components) <= {0, 1}):
            unread.add(entry.name)
        if kind.startswith(("C1r_", "C2r_", "C3r_")):
            row, column = rotary_position(entry, structure)
            if not {row, column} <= {0, 1} and not (kind.startswith("C1r_") and row == column):
                unread.add(entry.name)
    return unread


@pytest.fixture(scope="module")
def used_parameters():
    """``used_parameters(name) -> (table, set of p indices the optimised routines read)``."""
    cache = {}

    def compute(name):
        if name not in cache:
            structure = structure_of(ROBOTS[name][0]())
            derivation = derive(structure)
            position = {symbol: n for n, symbol in enumerate(derivation.inputs.p)}
            used = set()
            for routine in make_routines(derivation).values():
                for expr in [e for _, e in routine.statements] + [e for _, _, e in routine.outputs]:
                    used |= {position[s] for s in expr.free_symbols if s in position}
            cache[name] = parameter_table(structure), used
        return cache[name]
    return compute


@pytest.mark.parametrize("name", ROBOTS)
def test_the_generated_code_reads_every_entry_of_the_table(name, used_parameters):
    table, used = used_parameters(name)
    unread = {table.entries[n].name for n in range(len(table.entries)) if n not in used}
    robot, gravity = ROBOTS[name]
    assert unread == unread_by_structure(structure_of(robot())) | gravity


@pytest.mark.parametrize("name", ROBOTS)
def test_every_parameter_the_code_reads_has_a_finite_value(name, used_parameters):
    table, used = used_parameters(name)
    values = parameter_values(ROBOTS[name][0]())
    assert values.shape == (len(table.entries),) and np.isfinite(values).all()
    assert used <= set(range(len(values)))


@pytest.mark.parametrize("name", ROBOTS)
def test_entries_have_unique_names_a_meaning_and_a_unit(name):
    table = parameter_table(structure_of(ROBOTS[name][0]()))
    names = table.names()
    assert len(set(names)) == len(names)
    assert all(e.meaning and e.unit and "{" not in e.name + e.meaning for e in table.entries)


def test_the_kinds_are_well_formed():
    assert len({kind.name for kind in PARAMETER_KINDS}) == len(PARAMETER_KINDS)
    for kind in PARAMETER_KINDS:
        fields = set(re.findall(r"\{(\w)\}", kind.name))
        expected = {"robot": set(), "link": {"i"}, "mode": {"i", "k"}, "pair": {"i", "k", "j"},
                    "triple": {"i", "k", "j", "m"}, "quad": {"i", "k", "j", "m", "n"}}
        assert fields == expected[kind.scope]
        assert kind.scope in SCOPES and kind.meaning and kind.unit


def test_values_follow_the_meanings():
    """Entries with a closed form, and modal entries, against the robot and its modal integrals."""
    robot = spatial_1link()
    values = dict(zip(parameter_table(structure_of(robot)).names(), parameter_values(robot)))
    link, joint, integrals = robot.links[0], robot.joints[0], link_integrals(robot.links[0])
    rho, mass, length = link.section.mass_per_length, link.tip_mass, link.length
    assert values["l1"] == length and values["d1"] == joint.d and values["theta01"] == joint.theta0
    assert (values["cosalpha1"], values["sinalpha1"]) == (math.cos(joint.alpha), math.sin(joint.alpha))
    assert values["C3_1_33"] == pytest.approx(0.5 * (rho * length + mass), rel=1e-15)
    assert values["C5_1_0"] == pytest.approx(mass * length + rho * length ** 2 / 2, rel=1e-15)
    assert (values["gx"], values["gy"], values["gz"]) == robot.gravity
    y, torsion = [n for n, m in enumerate(integrals.modes) if m.family in ("y", "torsion")]
    table = parameter_table(structure_of(robot))
    entry = table.entries[table.position("K_{i}_{k}_{j}", 1, torsion, torsion)]
    assert values[entry.name] == integrals.K[torsion, torsion]
    assert values[table.entries[table.position("tiprot_{i}_{k}", 1, y)].name] == integrals.tip_rotation[y]


def test_units_of_torsion_entries_are_per_radian():
    structure = structure_of(spatial_1link())
    units = {e.name: e.unit for e in parameter_table(structure).entries}
    tags = {m.family: m.tag for m in structure.links[0].modes}
    y, z, torsion = tags["y"], tags["z"], tags["torsion"]
    assert units[f"K_1_{y}_{y}"] == "N/m"
    assert units[f"K_1_{torsion}_{torsion}"] == "N m/rad"
    assert units[f"C2r_1_{y}_x"] == "kg m" and units[f"C2r_1_{torsion}_y"] == "kg m^2"
    assert units[f"C1r_1_{y}_{z}_x"] == "kg" and units[f"C1r_1_{y}_{torsion}_y"] == "kg m"
    assert units[f"C1r_1_{torsion}_{torsion}_y"] == "kg m^2"
    paper = {e.name: e.unit for e in parameter_table(structure_of(replace(spatial_1link(),
                                                                           rotary_inertia="paper"))).entries}
    assert paper[f"C4_1_{torsion}_{torsion}"] == "kg m^2" and paper[f"C4_1_{y}_{y}"] == "kg"


def test_each_convention_has_its_own_rotary_entries():
    """"absolute": C1r, C2r, C3r and no C4; "paper": C4 and none of the others; the rest alike."""
    robot = spatial_3link()
    absolute, paper = (set(parameter_table(structure_of(replace(robot, rotary_inertia=c))).names())
                       for c in ("absolute", "paper"))
    rotary = ("C1r_", "C2r_", "C3r_")
    assert not any(name.startswith("C4_") for name in absolute)
    assert not any(name.startswith(rotary) for name in paper)
    assert {n for n in absolute if not n.startswith(rotary)} == {n for n in paper if not n.startswith("C4_")}
    assert {"C3r_1_x", "C3r_3_z", "C2r_1_y1_x", "C1r_1_y1_y1_y"} <= absolute


def test_a_parameter_outside_the_table_is_rejected_by_name():
    table = parameter_table(structure_of(spatial_1link()))
    torsion = [m.family for m in structure_of(spatial_1link()).links[0].modes].index("torsion")
    with pytest.raises(ValueError, match=r"the parameter table has no C1_\{i\}_\{k\}_\{j\} for link 1, "
                                         rf"modes \({torsion}, {torsion}\).*zero by its structural rule"):
        table.position("C1_{i}_{k}_{j}", 1, torsion, torsion)


def test_the_derivation_rejects_a_table_entry_it_does_not_read(monkeypatch):
    extra = table_module.ParameterKind("mu{i}", "link", "unused friction of joint {i}", "N m s",
                                       table_module.ALWAYS, lambda s: 0.0)
    monkeypatch.setattr(table_module, "PARAMETER_KINDS", PARAMETER_KINDS + (extra,))
    with pytest.raises(ValueError, match=r"the derivation never reads the parameters mu1, mu2: the parameter "
                                         r"table and the derivation disagree"):
        derive(structure_of(default_arm(2, 0)))


def test_readme_lists_the_table():
    assert markdown_table() in README.read_text()


def test_header_lists_every_parameter_with_unit_and_meaning():
    structure = structure_of(default_arm(1, 1))
    header = generate_sources(structure, model_meta("m", structure, "k")).header
    for n, entry in enumerate(parameter_table(structure).entries):
        assert re.search(rf"^ \*   p\[{n}\] +{re.escape(entry.name)} +\[{re.escape(entry.unit)}\] +"
                         rf"{re.escape(entry.meaning)}$", header, re.MULTILINE), entry.name


# --- a robot of another structure -----------------------------------------------------------------

def _rejected(model_robot, robot) -> str:
    with pytest.raises(ValueError, match=rf"robot {robot.name!r} does not have the structure of this model "
                                         r"\(rebuild it for this robot\): ") as error:
        parameter_values(robot, structure_of(model_robot))
    return str(error.value).split("robot): ", 1)[1]


def test_another_structure_is_rejected_naming_what_differs():
    model = spatial_3link()
    links = (model.links[0], replace(model.links[1], modes=ModeCounts(y=2)), model.links[2])
    joints = (replace(model.joints[0], alpha=math.pi / 2), replace(model.joints[1], alpha=0.3, d=0.0),
              replace(model.joints[2], alpha=0.0, d=0.05, theta0=0.0))
    assert _rejected(model, replace(model, links=links, joints=joints)).split("; ") == [
        "joints[1].alpha: the model was built for a runtime twist (not 0, +-pi/2 or pi), the robot has "
        "the exact twist pi/2, which is structural",
        "links[2].modes: the model has y=1, axial=1, the robot y=2",
        "joints[2].alpha: the model was built for the exact twist pi/2 (structural), the robot has 0.3",
        "joints[2].d: non-zero in the model, zero in the robot (zero is structural)",
        "joints[3].alpha: the model was built for the exact twist -pi/2 (structural), the robot has the "
        "exact twist 0, which is structural",
        "joints[3].d: zero in the model (structural), 0.05 in the robot",
        "joints[3].theta0: non-zero in the model, zero in the robot (zero is structural)"]


def test_another_number_of_links_or_modes_is_rejected_naming_it():
    assert _rejected(default_arm(2, 3), default_arm(3, 3)) == "links: the model has 2 links, the robot 3"
    assert _rejected(default_arm(2, 3), default_arm(2, 0)).split("; ") == [
        "links[1].modes: the model has y=3, the robot no modes",
        "links[2].modes: the model has y=3, the robot no modes"]


def test_another_rotary_inertia_convention_is_rejected_naming_it():
    model = spatial_3link()
    assert _rejected(model, replace(model, rotary_inertia="paper")) == (
        "rotary_inertia: the model was built for 'absolute' (structural), the robot has 'paper'")


def test_the_beam_theory_is_not_structural():
    robot = spatial_3link()
    other = replace(robot, links=tuple(replace(link, theory="euler-bernoulli") for link in robot.links))
    assert structure_of(other) == structure_of(robot) and not structure_of(robot).differences(other)
    assert not np.array_equal(parameter_values(other, structure_of(robot)), parameter_values(robot))
