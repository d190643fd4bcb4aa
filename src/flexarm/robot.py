"""Robot description: the first stage of the pipeline.

A robot is an immutable value (frozen dataclasses) read from a TOML file or built in Python.
Everything later (modes, derivation, parameters) starts from a :class:`Robot`.
The conventions are those of ``shared/MODEL.md``: joint i is revolute about z_i, with the joint
transform ``A_i = RotX(alpha_i) TransZ(d_i) RotZ(theta0_i + q_i)``; link i spans eta = 0..l_i on x_i.
"""
from __future__ import annotations

from dataclasses import dataclass, field

FAMILIES = ("y", "z", "torsion", "axial")
"""Mode families, in the order their modes appear among a link's coordinates."""

THEORIES = ("timoshenko", "euler-bernoulli")


@dataclass(frozen=True)
class Section:
    """Resolved cross-section and material properties of a uniform link (SI units)."""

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


@dataclass(frozen=True)
class ModeCounts:
    """Number of assumed modes of each family on one link."""

    y: int = 0
    z: int = 0
    torsion: int = 0
    axial: int = 0

    def items(self):
        """(family, count) pairs in coordinate order, including zero counts."""
        return tuple((f, getattr(self, f)) for f in FAMILIES)

    @property
    def total(self) -> int:
        return self.y + self.z + self.torsion + self.axial


@dataclass(frozen=True)
class Joint:
    """Constant geometry of a revolute joint (MODEL.md: A_i = RotX(alpha) TransZ(d) RotZ(theta0 + q))."""

    alpha: float = 0.0   # twist [rad]
    d: float = 0.0       # offset along the joint axis [m]
    theta0: float = 0.0  # angle offset [rad]


@dataclass(frozen=True)
class Link:
    """A uniform flexible link, clamped at its joint.

    ``tip_mass`` and ``tip_inertia`` are what sits at the tip: the motor of the next joint for
    links 1..n-1, the payload for link n (zero when there is none).
    """

    length: float
    section: Section
    modes: ModeCounts = field(default_factory=ModeCounts)
    theory: str = "timoshenko"
    kelvin_voigt: float = 0.0                       # Kv [Pa s]; D = (Kv/E) K + air term
    air_damping: float = 0.0                        # gamma [kg/(m s)] on lateral motion
    tip_mass: float = 0.0                           # [kg]
    tip_inertia: tuple[float, float, float] = (0.0, 0.0, 0.0)  # (J_xx, J_yy, J_zz) [kg m^2]


@dataclass(frozen=True)
class Robot:
    """A serial chain: joint i drives link i; gravity is a base-frame vector [m/s^2]."""

    name: str
    joints: tuple[Joint, ...]
    links: tuple[Link, ...]
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def n_links(self) -> int:
        return len(self.links)
