"""Robot description: the first stage of the pipeline.

A robot is an immutable value (frozen dataclasses) read from a TOML file or built in Python.
Everything later (modes, derivation, parameters) starts from a :class:`Robot`.
The conventions are those of ``docs/model.md``: joint i is revolute about z_i, with the joint
transform ``A_i = RotX(alpha_i) TransZ(d_i) RotZ(theta0_i + q_i)``; link i spans eta = 0..l_i on x_i.
In: a TOML file (the README, "Describing a robot") or the dict :mod:`tomllib` makes of it. Out: a
:class:`Robot`, or a :class:`RobotDescriptionError` naming the file, the field and the rule broken.

Every dataclass checks its fields when it is made, however it is made (the TOML reader, a Python
call, :func:`dataclasses.replace`), by the checkers of :mod:`flexarm.robot_toml`, and stores them
normalised (floats, ints, tuples), so a robot built from lists equals and hashes like one read from
a file. A Python-built part names itself as the source (``Link: tip_mass: must be a non-negative
number, got -5.0``); the TOML reader only checks the keys of each table and reports the error of a
constructor at the key of the file (``arm.toml: links[2].motor_mass: ...``). Whether the mode solver
can deliver the requested modes is asked by :func:`check_modes` (the TOML reader, ``build`` and
``Model.with_parameters`` call it), not on construction: it costs a mode solve.
"""
from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from importlib.resources.abc import Traversable
from numbers import Real
from pathlib import Path

from .robot_toml import RobotDescriptionError  # noqa: F401  (re-exported: public here)
from .robot_toml import (Where, angle, boolean, check_keys, choice, count, fraction, instance, instances,
                         kind, non_negative, number, positive, reject_keys, show, string, table, tables,
                         vector3)

FAMILIES = ("y", "z", "torsion", "axial")
"""Mode families, in the order their modes appear among a link's coordinates."""

THEORIES = ("timoshenko", "euler-bernoulli")

ROTOR_MODELS = ("complete", "reduced")
"""How a drive's rotor moves (docs/model.md, "Drives"): with the absolute rotation of the link that
carries it plus its spin N qd (complete), or only as the reflected inertia N^2 J_m on its joint's
diagonal (reduced, as Pinocchio's ``armature``)."""

DEFAULT_COULOMB_VELOCITY = 1.0e-2
"""Default regularisation velocity v_c [rad/s] of the Coulomb friction tau_c tanh(qd / v_c): the
friction reaches 99.5 % of tau_c at 3 v_c = 0.03 rad/s (1.7 deg/s), far below the joint rates of a
manoeuvre, while the slope tau_c / v_c at rest stays moderate, so that an explicit integrator's step
is not driven by the friction of a resting joint."""

DEFAULT_STRIBECK_VELOCITY = 0.1
"""Default Stribeck velocity v_s [rad/s]: the friction falls from the breakaway torque tau_s towards
tau_c over a few v_s (to tau_c + 2 % of the difference at 2 v_s)."""

ROTARY_INERTIA = ("absolute", "paper")
"""How the rotary inertias (the sections', the motors', the payload's) move (docs/model.md, "Rotary
inertia"): with the absolute rotation of their section, or, as in the paper, with the deformation
rotation of their own link only."""


def _check_fields(part, rules: dict) -> None:
    """Check and normalise the fields of a frozen dataclass: ``rules`` maps field -> checker."""
    where = Where(type(part).__name__)
    for name, check in rules.items():
        object.__setattr__(part, name, check(getattr(part, name), where.key(name)))


def _non_negative3(value, where: Where) -> tuple[float, float, float]:
    return vector3(value, where, non_negative)


@dataclass(frozen=True)
class Section:
    """Resolved cross-section and material properties of a uniform link (SI units).

    Stiffnesses, moduli and mass per length must be positive, the rotary inertias non-negative.
    """

    E: float                      # Young's modulus [Pa] (Kelvin-Voigt retardation time is Kv/E)
    G: float                      # shear modulus [Pa]
    EA: float                     # axial stiffness [N]
    EI_y: float                   # bending stiffness for bending in the x-z plane [N m^2]
    EI_z: float                   # bending stiffness for bending in the x-y plane [N m^2]
    GJ: float                     # torsional stiffness [N m^2]
    kGA_y: float                  # shear stiffness kappa*G*A for bending in the x-y plane (family y) [N]
    kGA_z: float                  # shear stiffness kappa*G*A for bending in the x-z plane (family z) [N]
    mass_per_length: float        # rho [kg/m]
    rotary_inertia: tuple[float, float, float]  # (J_xx, J_yy, J_zz) per length [kg m]

    def __post_init__(self):
        _check_fields(self, _SECTION_RULES)


@dataclass(frozen=True)
class ModeCounts:
    """Number of assumed modes of each family on one link (non-negative integers)."""

    y: int = 0
    z: int = 0
    torsion: int = 0
    axial: int = 0

    def __post_init__(self):
        _check_fields(self, dict.fromkeys(FAMILIES, count))

    def items(self):
        """(family, count) pairs in coordinate order, including zero counts."""
        return tuple((f, getattr(self, f)) for f in FAMILIES)

    @property
    def total(self) -> int:
        return self.y + self.z + self.torsion + self.axial


def _ratios(value, where: Where):
    """Damping ratios of one family: a non-negative number (every mode of the family) or an array
    of them (one per mode, in ascending frequency), stored as a float or a tuple."""
    if isinstance(value, (list, tuple)):
        return tuple(non_negative(item, where.index(i)) for i, item in enumerate(value))
    return non_negative(value, where)


@dataclass(frozen=True)
class DampingRatios:
    """Modal damping ratios zeta of a link's clamped modes, per family (docs/model.md, "Damping").

    Each family takes one non-negative number for all its modes, or one per mode in ascending
    frequency; None: the family has no modes. A link with ``damping_ratios`` gets the damping matrix
    that gives its clamped modes exactly these ratios.
    """

    y: float | tuple[float, ...] | None = None
    z: float | tuple[float, ...] | None = None
    torsion: float | tuple[float, ...] | None = None
    axial: float | tuple[float, ...] | None = None

    def __post_init__(self):
        _check_fields(self, dict.fromkeys(FAMILIES, lambda value, where: None if value is None
                                          else _ratios(value, where)))

    def of(self, family: str, n: int) -> tuple[float, ...]:
        """The ratios of the ``n`` modes of ``family`` (one number repeated for all)."""
        value = getattr(self, family)
        return (value,) * n if isinstance(value, float) else value


@dataclass(frozen=True)
class Joint:
    """A revolute joint: its constant geometry (docs/model.md: A_i = RotX(alpha) TransZ(d)
    RotZ(theta0 + q)) and its drive (docs/model.md, "Drives").

    ``alpha`` and ``theta0`` are angles in radians in [-pi, pi]: 90 is taken for degrees by mistake.
    The drive: a rotor of inertia ``rotor_inertia`` about the joint axis, on the tip of the previous
    link (the base for joint 1), spinning at ``gear_ratio`` times the joint rate relative to it
    (gear ratio 1: a direct-drive hub turning with the link root); joint-side viscous and Coulomb
    friction ``-b qd - tau_c tanh(qd / v_c)``, with a Stribeck effect when ``stribeck_friction``
    tau_s > 0: ``-b qd - (tau_c + (tau_s - tau_c) exp(-(qd / v_s)^2)) tanh(qd / v_c)`` (the breakaway
    torque tau_s at rest, falling to tau_c over the ``stribeck_velocity`` v_s); the joint-side input
    torque saturated at ``+-torque_limit`` (inf: no limit). Inertia and friction are non-negative,
    gear ratio, regularisation and Stribeck velocities and torque limit positive, and a breakaway
    torque tau_s, when given, at least tau_c.

    An elastic joint (Spong's model; ``joint_stiffness`` k > 0; 0 is a rigid joint): the gear's
    output, at the motor angle m_i (the rotor angle over N, a coordinate of its own right after q_i),
    drives the link through a torsion spring k (m_i - q_i) and a damper ``joint_damping`` c
    (m_i_dot - q_i_dot). The torque and the friction then act on m_i. An elastic joint needs a rotor
    (the motor side has no inertia otherwise); damping without stiffness is an error, and so is a gear
    ratio other than 1 without a rotor (it would change nothing).
    """

    alpha: float = 0.0   # twist [rad]
    d: float = 0.0       # offset along the joint axis [m]
    theta0: float = 0.0  # angle offset [rad]
    rotor_inertia: float = 0.0        # J_m [kg m^2]
    gear_ratio: float = 1.0           # N [1]: rotor rate / joint rate
    viscous_friction: float = 0.0     # b [N m s/rad], joint side
    coulomb_friction: float = 0.0     # tau_c [N m], joint side
    coulomb_velocity: float = DEFAULT_COULOMB_VELOCITY   # v_c [rad/s]
    torque_limit: float = math.inf    # [N m], joint side
    stribeck_friction: float = 0.0    # tau_s [N m], breakaway torque; 0: no Stribeck effect
    stribeck_velocity: float = DEFAULT_STRIBECK_VELOCITY   # v_s [rad/s]
    joint_stiffness: float = 0.0      # k [N m/rad] between motor angle and link; 0: rigid joint
    joint_damping: float = 0.0        # c [N m s/rad] in parallel with k

    def __post_init__(self):
        _check_fields(self, _JOINT_RULES)
        where = Where(type(self).__name__)
        if self.is_elastic and not self.has_rotor:
            raise where.key("joint_stiffness").error(
                "an elastic joint (joint_stiffness > 0) needs a rotor on its motor side: give "
                "rotor_inertia > 0")
        if self.gear_ratio != 1.0 and not self.has_rotor:
            raise where.key("gear_ratio").error(
                f"a gear ratio ({self.gear_ratio!r}) acts only through a rotor (the torque is the joint-side "
                f"torque): give rotor_inertia > 0, or leave gear_ratio at 1")
        if self.has_stribeck and self.stribeck_friction < self.coulomb_friction:
            raise where.key("stribeck_friction").error(
                f"the breakaway torque must be at least coulomb_friction ({self.coulomb_friction!r}), "
                f"got {self.stribeck_friction!r}: below it the friction would rise away from rest, "
                f"not fall as a Stribeck curve does (0: no Stribeck effect)")
        if self.joint_damping != 0.0 and not self.is_elastic:
            raise where.key("joint_damping").error(
                "joint damping acts in parallel with the joint spring: give joint_stiffness > 0 "
                "(a rigid joint has no damping of its own; use viscous_friction)")

    @property
    def has_rotor(self) -> bool:
        return self.rotor_inertia != 0.0

    @property
    def has_friction(self) -> bool:
        return self.viscous_friction != 0.0 or self.coulomb_friction != 0.0 or self.has_stribeck

    @property
    def has_stribeck(self) -> bool:
        return self.stribeck_friction != 0.0

    @property
    def has_torque_limit(self) -> bool:
        return self.torque_limit != math.inf

    @property
    def is_elastic(self) -> bool:
        """Spong's elastic joint: a motor-angle coordinate of its own (docs/model.md, "Drives")."""
        return self.joint_stiffness != 0.0


@dataclass(frozen=True)
class Link:
    """A uniform flexible link, clamped at its joint.

    ``tip_mass`` and ``tip_inertia`` are what sits at the tip: the motor of the next joint for
    links 1..n-1, the payload for link n (zero when there is none). The length is positive; damping,
    tip mass and tip inertias are non-negative.

    Damping (docs/model.md, "Damping"), one of three forms: the material's ``kelvin_voigt`` and
    ``air_damping``; modal ``damping_ratios`` of the clamped modes (:class:`DampingRatios`, a ratio
    for every family with modes); or ``rayleigh = (alpha, beta)``, D = alpha M + beta K with the
    clamped link's modal mass M and stiffness K.
    """

    length: float
    section: Section
    modes: ModeCounts = field(default_factory=ModeCounts)
    theory: str = "timoshenko"
    kelvin_voigt: float = 0.0                       # Kv [Pa s]; D = (Kv/E) K + air term
    air_damping: float = 0.0                        # gamma [kg/(m s)] on lateral motion
    tip_mass: float = 0.0                           # [kg]
    tip_inertia: tuple[float, float, float] = (0.0, 0.0, 0.0)  # (J_xx, J_yy, J_zz) [kg m^2]
    damping_ratios: DampingRatios | None = None     # modal damping ratios zeta of the clamped modes
    rayleigh: tuple[float, float] = (0.0, 0.0)      # (alpha [1/s], beta [s]): D = alpha M + beta K

    def __post_init__(self):
        _check_fields(self, _LINK_RULES)
        _check_damping(self, Where("Link"))

    @property
    def damping_model(self) -> str:
        """The damping form: "material" (Kelvin-Voigt and air), "ratios" or "rayleigh"."""
        if self.damping_ratios is not None:
            return "ratios"
        return "rayleigh" if self.rayleigh != (0.0, 0.0) else "material"


@dataclass(frozen=True)
class Robot:
    """A serial chain: joint i drives link i; gravity is a base-frame vector [m/s^2].

    At least one link, and exactly one joint per link (``joints`` and ``links`` may be given as
    lists; they are stored as tuples). ``rotary_inertia`` is one of :data:`ROTARY_INERTIA`: the
    rotary inertias turn with the absolute rotation of their sections (the default), or, as in the
    paper, only with the deformation rotation of their own link. ``rotor_model`` is one of
    :data:`ROTOR_MODELS`: how the joints' rotors move (docs/model.md, "Drives").
    ``geometric_stiffening`` adds the axial shortening of the bent links to the kinematics, which
    gives a spinning link its centrifugal stiffening (docs/model.md, "Geometric stiffening"); off,
    the model is the paper's.
    """

    name: str
    joints: tuple[Joint, ...]
    links: tuple[Link, ...]
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotary_inertia: str = "absolute"
    rotor_model: str = "complete"
    geometric_stiffening: bool = False

    def __post_init__(self):
        _check_fields(self, _ROBOT_RULES)
        _check_chain(len(self.joints), len(self.links), Where("Robot"), "Joint", "Link")

    @property
    def n_links(self) -> int:
        return len(self.links)


def _check_damping(link: Link, where: Where) -> None:
    """One damping form per link, and damping ratios for exactly the families that have modes."""
    given = [name for name, used in (("kelvin_voigt", link.kelvin_voigt != 0.0),
                                     ("air_damping", link.air_damping != 0.0),
                                     ("damping_ratios", link.damping_ratios is not None),
                                     ("rayleigh", link.rayleigh != (0.0, 0.0))) if used]
    forms = {"damping_ratios", "rayleigh"}.intersection(given)
    if forms and len(given) > 1:
        first = sorted(forms)[0]
        others = " and ".join(name for name in given if name != first)
        raise where.key(first).error(f"give one damping form per link: kelvin_voigt and air_damping, "
                                     f"damping_ratios, or rayleigh; this link also has {others}")
    if link.damping_ratios is None:
        return
    for family, n in link.modes.items():
        value, here = getattr(link.damping_ratios, family), where.key("damping_ratios").key(family)
        if n == 0 and value is not None:
            raise here.error(f"the link has no {family} modes (modes.{family} = 0); leave it out")
        if n and value is None:
            raise here.error(f"required: the link has {n} {family} modes; give a damping ratio for "
                             "each (an array) or one for all (a number)")
        if isinstance(value, tuple) and len(value) != n:
            raise here.error(f"has {len(value)} damping ratios for the link's {n} {family} modes; give "
                             "one per mode, or one number for all")


def _limit(value, where: Where) -> float:
    """A torque limit: a positive number, or inf for none."""
    if isinstance(value, Real) and not isinstance(value, bool) and value == math.inf:
        return math.inf
    if isinstance(value, Real) and not isinstance(value, bool) and math.isnan(value):
        raise where.error(f"must be a positive number (or inf: no limit), got {value!r}")
    x = -math.inf if value == -math.inf else number(value, where)
    if x <= 0.0:
        raise where.error(f"must be a positive number (or inf: no limit), got {x!r}")
    return x


_JOINT_RULES = {"alpha": angle, "d": number, "theta0": angle, "rotor_inertia": non_negative,
                "gear_ratio": positive, "viscous_friction": non_negative,
                "coulomb_friction": non_negative, "coulomb_velocity": positive, "torque_limit": _limit,
                "joint_stiffness": non_negative, "joint_damping": non_negative,
                "stribeck_friction": non_negative, "stribeck_velocity": positive}
_SECTION_RULES = {**dict.fromkeys(("E", "G", "EA", "EI_y", "EI_z", "GJ", "kGA_y", "kGA_z",
                                   "mass_per_length"), positive),
                  "rotary_inertia": _non_negative3}
_LINK_RULES = {"length": positive,
               "section": lambda value, where: instance(value, where, Section),
               "modes": lambda value, where: instance(value, where, ModeCounts),
               "theory": lambda value, where: choice(value, where, THEORIES),
               "kelvin_voigt": non_negative, "air_damping": non_negative, "tip_mass": non_negative,
               "tip_inertia": _non_negative3,
               "damping_ratios": lambda value, where: None if value is None
               else instance(value, where, DampingRatios),
               "rayleigh": lambda value, where: _pair(value, where)}


def _pair(value, where: Where) -> tuple[float, float]:
    """Rayleigh's (alpha, beta): an array of 2 non-negative numbers."""
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        got = f"an array of {len(value)}" if isinstance(value, (list, tuple)) else kind(value)
        raise where.error(f"must be an array of 2 non-negative numbers (alpha [1/s], beta [s]), got {got}")
    return tuple(non_negative(item, where.index(i)) for i, item in enumerate(value))
_ROBOT_RULES = {"name": string,
                "joints": lambda value, where: instances(value, where, Joint),
                "links": lambda value, where: instances(value, where, Link),
                "gravity": vector3,
                "rotary_inertia": lambda value, where: choice(value, where, ROTARY_INERTIA),
                "rotor_model": lambda value, where: choice(value, where, ROTOR_MODELS),
                "geometric_stiffening": boolean}


def _check_chain(n_joints: int, n_links: int, where: Where, joint: str, link: str) -> None:
    """At least one link and exactly one joint per link; ``joint``, ``link`` name the two kinds."""
    if n_links == 0:
        raise where.key("links").error(f"must hold at least one {link}")
    if n_joints != n_links:
        raise where.key("joints").error(f"there are {n_joints} {joint}s and {n_links} {link}s; "
                                        "give exactly one joint per link, in the same order")


def check_modes(robot: Robot) -> None:
    """Ask the mode solver for every requested family of every link.

    Raises
    ------
    RobotDescriptionError
        At ``links[i].modes.<family>``, with the solver's ModeError as the rule (e.g. more than
        ``flexarm.modes.MAX_MODES`` modes, or torsion modes of a section without polar inertia).
    """
    from .modes import ModeError, link_modes  # lazily: the mode solver imports this module

    for i, link in enumerate(robot.links):
        for family, n in link.modes.items():
            if n > 0:
                try:
                    link_modes(link, family, n)
                except ModeError as exc:
                    field_where = Where("Robot").key("links").index(i).key("modes").key(family)
                    raise field_where.error(str(exc)) from exc


def require_robot(robot, caller: str) -> Robot:
    """``robot``, if it is a Robot whose modes the solver delivers (:func:`check_modes`).

    Raises
    ------
    TypeError
        If ``robot`` is not a :class:`Robot`; ``caller`` (e.g. ``"build()"``) starts the message.
    RobotDescriptionError
        From :func:`check_modes`.
    """
    if not isinstance(robot, Robot):
        hint = ("; read a description file with flexarm.load_robot(path)"
                if isinstance(robot, (str, os.PathLike)) else "")
        raise TypeError(f"{caller} needs a flexarm.Robot, got a {type(robot).__name__} "
                        f"({show(robot)}){hint}")
    check_modes(robot)
    return robot


# ---------------------------------------------------------------------------------------------
# The TOML format (README, "Describing a robot"). Link and joint numbers in messages count from 1.
# The reader checks the keys of each table and passes the values to the constructors above, which
# check them; Where.call reports a constructor's error at the key of the file.

DEFAULT_ROBOT_PATH = resources.files(__package__) / "data" / "paper_arm.toml"
"""The packaged description of the paper's two-link arm (a Traversable; a Path when not zipped)."""

DELUCA_SICILIANO_PATH = resources.files(__package__) / "data" / "deluca_siciliano_arm.toml"
"""The packaged description of De Luca and Siciliano's planar lightweight arm (a Traversable)."""

SHAPES = ("rectangle", "properties")

_TOP_KEYS = ("name", "gravity", "rotary_inertia", "rotor_model", "geometric_stiffening", "payload", "joints",
             "links")
_TOP_REQUIRED = ("name", "gravity", "joints", "links")
_PAYLOAD_KEYS = ("mass", "inertia")
_JOINT_KEYS = ("alpha", "d", "theta0", "rotor_inertia", "gear_ratio", "viscous_friction",
               "coulomb_friction", "coulomb_velocity", "torque_limit", "joint_stiffness",
               "joint_damping", "stribeck_friction", "stribeck_velocity")
_LINK_KEYS = ("length", "theory", "modes", "kelvin_voigt", "air_damping", "damping_ratios", "rayleigh",
              "motor_mass", "motor_inertia", "section")
_LINK_VALUES = ("length", "theory", "kelvin_voigt", "air_damping", "rayleigh")   # keys named as Link's fields
_MOTOR_KEYS = ("motor_mass", "motor_inertia")
_RECTANGLE_KEYS = ("shape", "height", "thickness", "E", "G", "density", "kappa")
_PROPERTIES_KEYS = ("shape", "E", "G", "EA", "EI_y", "EI_z", "GJ", "kappa", "shear_area_y",
                    "shear_area_z", "mass_per_length", "rotary_inertia")
_SHEAR_AREAS = ("shear_area_y", "shear_area_z")
_SECTION_VALUES = ("E", "G", "EA", "EI_y", "EI_z", "GJ", "mass_per_length", "rotary_inertia")
_SHAPE_KEYS = {"rectangle": _RECTANGLE_KEYS, "properties": _PROPERTIES_KEYS}
_DEFAULT_KAPPA = 5.0 / 6.0


def load_robot(path: str | os.PathLike | Traversable) -> Robot:
    """Read and check a robot description file (TOML, format of the README, "Describing a robot").

    Raises
    ------
    RobotDescriptionError
        If the file is missing or unreadable, is not valid TOML, or breaks a rule of the format;
        the message starts with ``str(path)``.
    """
    source = str(path)
    return robot_from_dict(_read_toml(path, Where(source)), source)


def robot_from_dict(data: dict, source: str = "<dict>") -> Robot:
    """Check a description given as the dict :func:`tomllib.load` makes of it and build the Robot.

    ``source`` names the description in error messages. The last check asks the mode solver
    (:func:`check_modes`), so a robot that loads is one whose modes can be computed.
    """
    where = Where(source)
    top = table(data, where)
    check_keys(top, where, _TOP_KEYS, _TOP_REQUIRED)
    link_data = tables(top["links"], where.key("links"))
    joint_data = tables(top["joints"], where.key("joints"))
    _check_chain(len(joint_data), len(link_data), where, "[[joints]] table", "[[links]] table")
    joints = tuple(_joint(d, where.key("joints").index(i)) for i, d in enumerate(joint_data))
    payload = _payload(top.get("payload"), where.key("payload"))
    last = len(link_data) - 1
    links = tuple(_link(d, where.key("links").index(i), payload if i == last else None)
                  for i, d in enumerate(link_data))
    given = {key: top[key] for key in ("rotary_inertia", "rotor_model", "geometric_stiffening") if key in top}
    robot = where.call(Robot, name=top["name"], joints=joints, links=links, gravity=top["gravity"], **given)
    where.call(check_modes, robot=robot)
    return robot


def default_robot() -> Robot:
    """The paper's two-link arm (Korayem et al. 2016, Table 1), from :data:`DEFAULT_ROBOT_PATH`."""
    return load_robot(DEFAULT_ROBOT_PATH)


def rectangle_torsion_constant(a: float, b: float) -> float:
    """Torsion constant J [m^4] of a solid a x b rectangle (Roark's approximation).

    ``J = c long short^3`` with ``c = 1/3 - 0.21 r (1 - r^4/12)``, ``r = short/long``; within 0.2 %
    of Saint-Venant's exact series for every aspect ratio (0.003 % at r = 0.1).
    """
    long, short = max(a, b), min(a, b)
    r = short / long
    return (1.0 / 3.0 - 0.21 * r * (1.0 - r**4 / 12.0)) * long * short**3


def rectangle_section(height: float, thickness: float, E: float, G: float, density: float,
                      kappa: float = _DEFAULT_KAPPA) -> Section:
    """The Section of a solid rectangle: ``height`` along z_i, ``thickness`` along y_i [m].

    Family y bends in the x-y plane, about z_i: ``I_z = height thickness^3 / 12``. Dimensions,
    moduli and density must be positive, ``kappa`` in (0, 1] (RobotDescriptionError otherwise).
    """
    where = Where("rectangle_section")
    height, thickness, E, G, density = (positive(value, where.key(name)) for name, value in (
        ("height", height), ("thickness", thickness), ("E", E), ("G", G), ("density", density)))
    kappa = fraction(kappa, where.key("kappa"))
    A = height * thickness
    I_z = height * thickness**3 / 12.0
    I_y = thickness * height**3 / 12.0
    return Section(E=E, G=G, EA=E * A, EI_y=E * I_y, EI_z=E * I_z,
                   GJ=G * rectangle_torsion_constant(height, thickness),
                   kGA_y=kappa * G * A, kGA_z=kappa * G * A, mass_per_length=density * A,
                   rotary_inertia=(density * (I_y + I_z), density * I_y, density * I_z))


def _read_toml(path, where: Where) -> dict:
    """The parsed TOML of ``path``; file and syntax problems become RobotDescriptionError."""
    file = Path(path) if isinstance(path, (str, os.PathLike)) else path
    try:
        raw = file.read_bytes()
    except FileNotFoundError:
        raise where.error("file not found") from None
    except OSError as exc:
        raise where.error(f"cannot read the file ({exc.strerror})") from exc
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except ValueError as exc:   # not UTF-8, a TOMLDecodeError, or an integer of over 4300 digits
        raise where.error(f"invalid TOML: {exc}") from exc


def _joint(data: dict, where: Where) -> Joint:
    """One joint: alpha, d, theta0 (radians, metres), each 0 when omitted, and its drive (the
    defaults of :class:`Joint` when omitted)."""
    check_keys(data, where, _JOINT_KEYS)
    return where.call(Joint, **data)


def _payload(value, where: Where) -> tuple[dict, dict]:
    """The tip load of the last link from the optional ``[payload]`` (see :func:`_tip_load`)."""
    if value is None:
        return {}, {}
    data = table(value, where)
    check_keys(data, where, _PAYLOAD_KEYS, ("mass",))
    return _tip_load(data, where, *_PAYLOAD_KEYS)


def _tip_load(data: dict, where: Where, mass: str, inertia: str) -> tuple[dict, dict]:
    """Link's ``tip_mass``, ``tip_inertia`` as given by the keys ``mass``, ``inertia`` of ``data``,
    and the place of each in the file."""
    keys = {"tip_mass": mass, "tip_inertia": inertia}
    return ({name: data[key] for name, key in keys.items() if key in data},
            {name: where.key(key) for name, key in keys.items()})


def _link(data: dict, where: Where, payload) -> Link:
    """One link; ``payload`` is the tip load of the last link, None for a link carrying a motor."""
    reject_keys(data, where, _JOINT_KEYS, "joint geometry belongs in the [[joints]] table of "
                "this link (one [[joints]] table per link, in order), not in [[links]]")
    check_keys(data, where, _LINK_KEYS, ("length", "section"))
    tip, tip_where = (_tip_load(data, where, *_MOTOR_KEYS) if payload is None
                      else _no_motor(data, where, payload))
    given = {key: data[key] for key in _LINK_VALUES if key in data}
    section = _section(data["section"], where.key("section"))
    modes = _modes(data.get("modes", {}), where.key("modes"))
    if "damping_ratios" in data:
        given["damping_ratios"] = _damping_ratios(data["damping_ratios"], where.key("damping_ratios"))
    return where.call(Link, fields=tip_where, section=section, modes=modes, **given, **tip)


def _damping_ratios(value, where: Where) -> DampingRatios:
    """``damping_ratios = { y = [0.01, 0.02], z = 0.01 }``: per family a number or an array."""
    data = table(value, where)
    check_keys(data, where, FAMILIES, noun="mode family")
    return where.call(DampingRatios, **data)


def _no_motor(data: dict, where: Where, payload) -> tuple[dict, dict]:
    """The last link's tip load is the payload; a motor there is an error."""
    reject_keys(data, where, _MOTOR_KEYS, "the last link has no next joint, so no motor at its "
                "tip; describe a mass at the tip of the arm in [payload]")
    return payload


def _modes(value, where: Where) -> ModeCounts:
    """Mode counts per family; a family left out has no modes."""
    data = table(value, where)
    check_keys(data, where, FAMILIES, noun="mode family")
    return where.call(ModeCounts, **data)


def _section(value, where: Where) -> Section:
    """The section, in one of the forms of :data:`SHAPES`."""
    data = table(value, where)
    if "shape" not in data:
        raise where.key("shape").error("required key is missing (one of "
                                       + ", ".join(map(repr, SHAPES)) + ")")
    shape = choice(data["shape"], where.key("shape"), SHAPES)
    _reject_other_shape_keys(data, where, shape)
    return _rectangle(data, where) if shape == "rectangle" else _properties(data, where)


def _rectangle(data: dict, where: Where) -> Section:
    """``shape = "rectangle"``: a solid rectangle of one material (:func:`rectangle_section`)."""
    check_keys(data, where, _RECTANGLE_KEYS, _RECTANGLE_KEYS[1:6])
    return where.call(rectangle_section, **{k: v for k, v in data.items() if k != "shape"})


def _properties(data: dict, where: Where) -> Section:
    """``shape = "properties"``: stiffnesses and inertias given directly.

    The shear stiffnesses are kappa G shear_area: G, kappa and the shear areas are checked here,
    before they are multiplied; Section checks the rest.
    """
    check_keys(data, where, _PROPERTIES_KEYS, _PROPERTIES_KEYS[1:])
    G = positive(data["G"], where.key("G"))
    kappa = fraction(data["kappa"], where.key("kappa"))
    area_y, area_z = (positive(data[key], where.key(key)) for key in _SHEAR_AREAS)
    return where.call(Section, **{key: data[key] for key in _SECTION_VALUES},
                      kGA_y=kappa * G * area_y, kGA_z=kappa * G * area_z)


def _reject_other_shape_keys(data: dict, where: Where, shape: str) -> None:
    """Name the shape a key belongs to when it is used with another shape."""
    for other, keys in _SHAPE_KEYS.items():
        reject_keys(data, where, (k for k in keys if k not in _SHAPE_KEYS[shape]),
                    f"'{{key}}' is a key of shape = \"{other}\", not of shape = \"{shape}\"")
