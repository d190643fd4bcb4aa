"""Arms derived from the embedded default: the rule behind ``gen-arm --links N --modes M``.

The paper's two-link arm (:func:`flexarm.robot.default_robot`) is stretched or shrunk to ``n_links``
links: link i takes the default's link i, and links beyond the default's repeat its last link. Every
link but the last carries at its tip a motor like link 1's (the default's motor of joint 2); the last
link's tip is free (no payload). Joints beyond the default's repeat its last joint. Each link gets
``n_modes`` modes of every active family: by default the families the default arm uses (``y``). The
rotary-inertia convention is the default's unless another is asked for.

Two reference arms from the literature sit beside them: De Luca and Siciliano's two-link arm and the
spin-up beam of Kane, Ryan and Banerjee.
"""
from __future__ import annotations

from dataclasses import replace

from .robot import (DELUCA_SICILIANO_PATH, FAMILIES, Joint, Link, ModeCounts, Robot, Section, default_robot,
                    load_robot)


def default_arm(n_links: int = 2, n_modes: int = 3, families: tuple[str, ...] | None = None,
                rotary_inertia: str | None = None) -> Robot:
    """The default arm with ``n_links`` links and ``n_modes`` modes per active family.

    Parameters
    ----------
    n_links : int
        Number of links, at least 1.
    n_modes : int
        Modes of each active family on every link; 0 gives the rigid arm.
    families : tuple of str, or str, optional
        Active families, a subset of ``FAMILIES`` (a string is one family's name); default: those the
        embedded arm uses.
    rotary_inertia : str, optional
        One of :data:`flexarm.robot.ROTARY_INERTIA`; default: the embedded arm's.
    """
    base = default_robot()
    if isinstance(n_links, bool) or not isinstance(n_links, int) or n_links < 1:
        raise ValueError(f"n_links must be an integer >= 1, got {n_links!r}")
    if isinstance(n_modes, bool) or not isinstance(n_modes, int) or n_modes < 0:
        raise ValueError(f"n_modes must be an integer >= 0, got {n_modes!r}")
    if isinstance(families, str):       # one family's name, not its letters ('yz' was y and z, 'torsion' an error)
        families = (families,)
    active = families if families is not None else tuple(f for f, c in base.links[0].modes.items() if c)
    unknown = [f for f in active if f not in FAMILIES]
    if unknown:
        raise ValueError(f"unknown mode families {unknown}: choose from {', '.join(FAMILIES)}")
    motor = (base.links[0].tip_mass, base.links[0].tip_inertia)
    links, joints = [], []
    for i in range(n_links):
        source = base.links[min(i, base.n_links - 1)]
        tip_mass, tip_inertia = motor if i < n_links - 1 else (0.0, (0.0, 0.0, 0.0))
        links.append(replace(source, modes=ModeCounts(**{f: n_modes for f in active}),
                             tip_mass=tip_mass, tip_inertia=tip_inertia))
        joints.append(base.joints[min(i, base.n_links - 1)])
    robot = Robot(base.name, tuple(joints), tuple(links), base.gravity,
                  base.rotary_inertia if rotary_inertia is None else rotary_inertia)
    if replace(robot, rotary_inertia=base.rotary_inertia) == base:
        return robot    # the default arm itself, under its name, in either convention
    modes = f"{n_modes}{''.join(f[0] for f in active)}" if n_modes else "rigid"
    return replace(robot, name=f"arm-{n_links}link-{modes}")


def deluca_siciliano_arm(modes: int = 2) -> Robot:
    """The planar two-link lightweight arm of De Luca and Siciliano (1991), ``modes`` in-plane
    Euler-Bernoulli modes per link (the paper's two by default), from :data:`DELUCA_SICILIANO_PATH`.

    Its hubs are direct drives (``gear_ratio = 1``) whose ``rotor_inertia`` is the hub inertia, 0.1 kg
    m^2 at both joints; the hub of joint 2's 1 kg is link 1's ``motor_mass`` (README, "A second
    reference robot").
    """
    if isinstance(modes, bool) or not isinstance(modes, int) or modes < 0:
        raise ValueError(f"modes must be an integer >= 0, got {modes!r}")
    robot = load_robot(DELUCA_SICILIANO_PATH)
    links = tuple(replace(link, modes=ModeCounts(y=modes)) for link in robot.links)
    return replace(robot, links=links, name=robot.name if modes == 2 else f"{robot.name}-{modes}y")


SPIN_UP_BEAM = {"length": 10.0, "EA": 2.8e7, "EI": 1.4e4, "rho_A": 1.2, "rho_I": 6e-4}
"""The spin-up beam of Kane, Ryan & Banerjee (1987): length [m], axial stiffness EA [N], bending
stiffness EI [N m^2], mass per length rho A [kg/m], rotary inertia per length rho I [kg m]."""


def spin_up_beam(modes: int = 4, stiffening: bool = True) -> Robot:
    """The spin-up beam of Kane, Ryan & Banerjee (1987), :data:`SPIN_UP_BEAM`, as a one-link robot:
    ``modes`` in-plane (y) Euler-Bernoulli modes, no tip mass, geometric stiffening on or off.

    Spun up faster than its first bending frequency (3.80 rad/s) along
    :func:`flexarm.prescribed.spin_up`, it diverges without stiffening (README, "Geometric
    stiffening"). Only EA, EI, rho A and rho I are the benchmark's; the out-of-plane, torsion and
    shear values are placeholders that in-plane Euler-Bernoulli modes never use.
    """
    if isinstance(modes, bool) or not isinstance(modes, int) or modes < 1:
        raise ValueError(f"modes must be an integer >= 1, got {modes!r}")
    beam = SPIN_UP_BEAM
    section = Section(E=7e10, G=2.7e10, EA=beam["EA"], EI_y=beam["EI"], EI_z=beam["EI"], GJ=1e4, kGA_y=1e9,
                      kGA_z=1e9, mass_per_length=beam["rho_A"],
                      rotary_inertia=(2 * beam["rho_I"], beam["rho_I"], beam["rho_I"]))
    link = Link(length=beam["length"], section=section, modes=ModeCounts(y=modes), theory="euler-bernoulli")
    return Robot(name=f"spinup_{modes}{'_stiffened' if stiffening else ''}", joints=(Joint(),), links=(link,),
                 geometric_stiffening=stiffening)
