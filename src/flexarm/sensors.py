"""Strain gauges on the links: the strain a gauge reads, from the modes, and the modes from the gauges.

A post-processing stage beside "load": in a :class:`~flexarm.robot.Robot` (or a built
:class:`~flexarm.model.Model`, which knows its robot and coordinate layout) and a tuple of
:class:`GaugeSet`; out the linear map ``strain = S x`` (:attr:`StrainGauges.matrix`, one row per
gauge over all coordinates x, so a whole trajectory costs one matrix product), named strain and
bridge-output channels of a :class:`~flexarm.results.SimulationResult`, and the inverse: a link's
modal coordinates and deflection shape estimated from its gauges by least squares
(:meth:`StrainGauges.estimate`), as the paper estimated its links' deflection from three bridges.

Strains (docs/model.md, "Strain gauges"), at eta along link i, summed over the link's modes k of
the gauge's family with amplitudes delta_k:

- ``y``, ``z`` (bending): the axial surface strain ``eps = -c kappa``, ``kappa = sum_k delta_k
  Psi_k'(eta)``, c the fibre's coordinate along y_i (family y) or z_i (family z). kappa is the
  curvature of the *section rotation* Psi (:meth:`Mode.rotation_d`): a plane section turned by Psi
  moves the fibre at c by -c Psi along x_i, whatever the shear does, so the bending strain is
  -c Psi'. For Euler-Bernoulli modes Psi = W' and kappa = W''; for Timoshenko modes W'' differs from
  Psi' by the gradient of the shear angle W' - Psi, which a distributed load (the inertia forces of a
  vibration) makes non-zero: there W'' is not the bending strain.
- ``axial``: ``eps = sum_k delta_k U_k'(eta)`` (no fibre distance).
- ``torsion``: the engineering shear strain ``gamma = c Phi'(eta)`` at radius c (Saint-Venant's
  surface strain of a circular section; for another section give the radius that makes
  ``c Phi'`` the gauge's strain).

Static correction (docs/model.md, "Strain gauges"): the modal bending strain converges slowly (N^-2,
worst at the free tip). Given the loads on a link (:class:`LinkLoads`; :func:`first_link_loads` for
link 1's gravity and hub motion, :func:`link_loads` for every link's from the model's generated
link loads), :meth:`StrainGauges.strain` adds the exact static beam's strain of
the loads minus the truncated modes' static strain (the mode-acceleration method): exact in statics
with any number of modes, and in motion the modes carry only the response to the inertia forces.

A bridge's output is ``V_out / V_ex = gauge_factor * arms / 4 * eps`` with ``arms`` active gauges
(1: quarter bridge; 2: the half bridge of two gauges on opposite faces, which doubles the bending
strain and cancels the axial strain and temperature; 4: full bridge). SymPy is not imported here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from numbers import Real

import numpy as np

from scipy.special import roots_legendre

from .modal_integrals import quadrature_points, shape_link
from .modes import Mode, link_modes
from .robot import FAMILIES, Robot, require_robot
from .structure import structure_of

MAX_CONDITION = 1.0e10
"""Largest condition number of a gauge set's strain matrix that :meth:`StrainGauges.estimate` accepts:
beyond it the least-squares modal coordinates amplify the round-off of the strains (1e-16) past 1e-6."""

BRIDGE_ARMS = (1, 2, 4)
BENDING_STIFFNESS = {"y": ("EI_z", "kGA_y"), "z": ("EI_y", "kGA_z")}
"""The section's bending and shear stiffness of each bending family (docs/model.md, "Mode shapes")."""
STRAIN_UNITS = {"y": "m/m", "z": "m/m", "axial": "m/m", "torsion": "rad"}


class GaugeError(ValueError):
    """A gauge set that does not fit the robot, or gauges that cannot determine the modes."""


def finite_number(value, where: str, error=GaugeError) -> float:
    """`value` as a float, or `error` naming `where` when it is not a finite real number (bool too)."""
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise error(f"{where}: must be a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class GaugeSet:
    """Strain gauges along one link, all reading one family's strain at one fibre distance.

    Attributes
    ----------
    link : int
        1-based link.
    family : {"y", "z", "axial", "torsion"}
        Which strain (module docstring): bending in x-y or x-z, axial, or torsional shear.
    positions : tuple of float
        eta of each gauge along the link [m], 0 <= eta <= l (the link is checked by StrainGauges).
    fibre : float or None
        c [m]: the signed fibre coordinate along y_i (family y) or z_i (family z), or the radius of a
        torsion gauge; None for axial gauges (required, and non-zero, for the others).
    gauge_factor : float or None
        k of the gauges (e.g. 2.0): with it, :meth:`StrainGauges.bridge_output` gives V_out/V_ex.
    arms : {1, 2, 4}
        Active gauges of each bridge (module docstring).
    name : str or None
        Prefix of the channel names; default ``"eps<link><family>"`` (e.g. ``eps1y_2`` is the second
        gauge of family y on link 1; ``eps1y_2_bridge`` its bridge output).
    """

    link: int
    family: str
    positions: tuple[float, ...]
    fibre: float | None = None
    gauge_factor: float | None = None
    arms: int = 1
    name: str | None = None

    def __post_init__(self):
        where = f"GaugeSet(link={self.link!r}, family={self.family!r})"
        if isinstance(self.link, bool) or not isinstance(self.link, int) or self.link < 1:
            raise GaugeError(f"{where}.link: must be a 1-based link number, got {self.link!r}")
        if self.family not in FAMILIES:
            raise GaugeError(f"{where}.family: must be one of {FAMILIES}, got {self.family!r}")
        positions = np.atleast_1d(np.asarray(self.positions, dtype=object))
        if positions.ndim != 1 or positions.size == 0:
            raise GaugeError(f"{where}.positions: must be a non-empty sequence of eta [m], got {self.positions!r}")
        object.__setattr__(self, "positions",
                           tuple(finite_number(p, f"{where}.positions[{k}]") for k, p in enumerate(positions)))
        object.__setattr__(self, "fibre", self._checked_fibre(where))
        if self.gauge_factor is not None:
            k = finite_number(self.gauge_factor, f"{where}.gauge_factor")
            if k <= 0.0:
                raise GaugeError(f"{where}.gauge_factor: must be positive, got {k!r}")
            object.__setattr__(self, "gauge_factor", k)
        if self.arms not in BRIDGE_ARMS or isinstance(self.arms, bool):
            raise GaugeError(f"{where}.arms: must be one of {BRIDGE_ARMS} active gauges per bridge, "
                             f"got {self.arms!r}")
        if self.name is not None and (not isinstance(self.name, str) or not self.name.isidentifier()):
            raise GaugeError(f"{where}.name: must be an identifier (a channel prefix), got {self.name!r}")

    def _checked_fibre(self, where):
        if self.family == "axial":
            if self.fibre is not None:
                raise GaugeError(f"{where}.fibre: an axial gauge reads U' at any fibre; leave fibre out "
                                 f"(None), got {self.fibre!r}")
            return None
        if self.fibre is None:
            raise GaugeError(f"{where}.fibre: required for {self.family} gauges: the fibre distance c [m]")
        c = finite_number(self.fibre, f"{where}.fibre")
        if c == 0.0:
            raise GaugeError(f"{where}.fibre: 0 is the neutral axis, where the {self.family} strain vanishes; "
                             f"give the gauge's distance c [m] from it")
        return c

    @property
    def prefix(self) -> str:
        return self.name or f"eps{self.link}{self.family}"

    def strain_rows(self, modes) -> np.ndarray:
        """Strain per unit modal amplitude: row g, column k is gauge g's strain of mode k;
        shape (gauges, len(modes))."""
        eta = np.asarray(self.positions)
        if self.family == "axial":
            return np.array([m.displacement_d(eta) for m in modes]).reshape(len(modes), eta.size).T
        sign = 1.0 if self.family == "torsion" else -1.0
        curvature = np.array([m.rotation_d(eta) for m in modes]).reshape(len(modes), eta.size).T
        return sign * self.fibre * curvature


@dataclass(frozen=True)
class LinkLoads:
    """The loads on one link in one bending plane, for the static correction of its gauges' strain.

    Every value is a number or, for a time history, an array of shape (N,) (one per sample). The
    signs are the modes' (docs/model.md, "Strain gauges"): a force does work on the deflection W, a
    moment on the section rotation Psi.

    Attributes
    ----------
    link : int
        1-based link.
    family : {"y", "z"}
        The bending plane: forces along y_i (family y) or z_i (family z).
    tip_force : float or ndarray
        F [N] at eta = l, along W: the force of the next joint (the outboard links and the payload)
        on the tip, and the weight and frame inertia of a tip mass that the modes carry.
    tip_moment : float or ndarray
        M_t [N m] at eta = l, conjugate to Psi(l) (about z_i for family y, about -y_i for family z).
    distributed : tuple of (float or ndarray)
        Coefficients c_0, c_1, ... of the force per length p(eta) = sum_j c_j eta^j [N/m^(j+1)]
        (gravity and the frame's acceleration give a polynomial of degree 1).
    distributed_moment : tuple of (float or ndarray)
        Coefficients of the moment per length m(eta) = sum_j d_j eta^j [N m/m^(j+1)], conjugate to Psi
        (the section's rotary inertia in an accelerating frame).
    """

    link: int
    family: str
    tip_force: object = 0.0
    tip_moment: object = 0.0
    distributed: tuple = ()
    distributed_moment: tuple = ()

    def __post_init__(self):
        where = f"LinkLoads(link={self.link!r}, family={self.family!r})"
        if isinstance(self.link, bool) or not isinstance(self.link, int) or self.link < 1:
            raise GaugeError(f"{where}.link: must be a 1-based link number, got {self.link!r}")
        if self.family not in BENDING_STIFFNESS:
            raise GaugeError(f"{where}.family: the static correction is for bending, one of "
                             f"{tuple(BENDING_STIFFNESS)}, got {self.family!r}")
        for name in ("distributed", "distributed_moment"):
            value = getattr(self, name)
            if not isinstance(value, (tuple, list)):
                raise GaugeError(f"{where}.{name}: must be a tuple of polynomial coefficients, got {value!r}")
            object.__setattr__(self, name, tuple(value))
        for name, value in self._named_components():
            array = np.asarray(value, dtype=float) if _numeric(value) else None
            if array is None or array.ndim > 1 or not np.all(np.isfinite(array)):
                raise GaugeError(f"{where}.{name}: must be a finite number or an array of shape (N,), "
                                 f"got {value!r}")

    def _named_components(self):
        return ([("tip_force", self.tip_force), ("tip_moment", self.tip_moment)]
                + [(f"distributed[{j}]", c) for j, c in enumerate(self.distributed)]
                + [(f"distributed_moment[{j}]", d) for j, d in enumerate(self.distributed_moment)])

    def components(self) -> list[np.ndarray]:
        """The load's values in :func:`_unit_load_fields` order, each a float array of shape () or (N,)."""
        return [np.asarray(value, dtype=float) for _, value in self._named_components()]


def first_link_loads(robot: Robot, q, qdd) -> tuple[LinkLoads, ...]:
    """The loads of gravity and of joint 1's motion on link 1, one :class:`LinkLoads` per bending
    family with modes (numbers, or histories for arrays q, qdd of shape (N,)).

    Frame 1 turns about the fixed axis z_1 at the rate qd, so in frame 1 the point eta of the
    undeformed centre line accelerates by ``(-qd² eta, qdd eta, 0)`` and gravity is
    ``g_1 = (RotX(alpha_1) RotZ(theta0_1 + q))^T g``: per length ``p_y = rhoA (g_1y - qdd eta)``,
    ``p_z = rhoA g_1z`` and the sections' moment ``-J_zz qdd`` (family y); at the tip the tip mass's
    ``M (g_1y - qdd l)``, ``M g_1z`` and ``-J_tip,zz qdd``. (The centripetal part is axial, so qd does
    not enter; the centrifugal force of the bent link is an inertia force of its elastic motion.) These
    are all the loads on a one-link arm; :func:`link_loads` gives every link's on a longer arm.
    """
    robot = require_robot(robot, "first_link_loads()")
    q, qdd = np.asarray(q, dtype=float), np.asarray(qdd, dtype=float)
    joint, link = robot.joints[0], robot.links[0]
    g = np.asarray(robot.gravity, dtype=float)
    ca, sa = math.cos(joint.alpha), math.sin(joint.alpha)
    h = (g[0], ca * g[1] + sa * g[2], -sa * g[1] + ca * g[2])          # RotX(alpha)^T g
    phi = joint.theta0 + q
    g_y, g_z = -np.sin(phi) * h[0] + np.cos(phi) * h[1], h[2] + 0.0 * phi   # RotZ(phi)^T h
    rho_a, M, l = link.section.mass_per_length, link.tip_mass, link.length
    loads = []
    if link.modes.y:
        loads.append(LinkLoads(1, "y", tip_force=M * (g_y - qdd * l), tip_moment=-link.tip_inertia[2] * qdd,
                               distributed=(rho_a * g_y, -rho_a * qdd),
                               distributed_moment=(-link.section.rotary_inertia[2] * qdd,)))
    if link.modes.z:
        loads.append(LinkLoads(1, "z", tip_force=M * g_z, distributed=(rho_a * g_z,)))
    return tuple(loads)


def link_loads(model, x, xd, xdd) -> tuple[LinkLoads, ...]:
    """The loads on every link, one :class:`LinkLoads` per link and bending family with modes, from
    the model's generated link loads (:meth:`flexarm.Model.link_loads`): numbers at one state, or
    histories along a trajectory.

    For link i, in frame i (a0 - g, omega, alpha of the frame's origin, F and M of the outboard
    material on the tip): the undeformed line's point eta accelerates by ``a0 + a' eta`` (a' =
    ``R^T R_ddot e_x``, which is ``alpha x e_x + omega x (omega x e_x)`` for an orthogonal R), so per
    length ``p_y = -rhoA ((a0 - g)_y + a'_y eta)`` (``a'_y = alpha_z + omega_x omega_y``),
    ``p_z = -rhoA ((a0 - g)_z + a'_z eta)`` (``a'_z = omega_z omega_x - alpha_y``);
    the tip force is F plus the same of the link's own tip mass at eta = l; the moments conjugate to
    Psi (about z_i for y, -y_i for z) are M_z, -M_y, and, with rotary_inertia "absolute", minus the
    Euler moments ``J alpha + omega x J omega`` of the sections (per length) and of the tip inertia.
    :func:`first_link_loads` is the case of link 1 turning about z_1 (loads of the elastic motion's
    inertia are left to the modes, as there).

    Parameters
    ----------
    model : flexarm.Model
    x, xd, xdd : array-like, shape (ndof,) or (N, ndof)
        The state and its accelerations (``model.accel(x, xd, tau)``, or zeros in a static
        equilibrium), one row per sample for a history (e.g. a SimulationResult's x, xd).
    """
    x, xd, xdd = (np.asarray(v, dtype=float) for v in (x, xd, xdd))
    if x.ndim not in (1, 2) or not x.shape == xd.shape == xdd.shape:
        raise ValueError(f"link_loads: x, xd, xdd must have one shape, (ndof,) or (N, ndof); got {x.shape}, "
                         f"{xd.shape}, {xdd.shape}")
    loads = (model.link_loads(x, xd, xdd) if x.ndim == 1 else
             np.array([model.link_loads(*sample) for sample in zip(x, xd, xdd)]).reshape(-1, model.n_links, 6, 3))
    absolute, out = model.robot.rotary_inertia == "absolute", []
    for i, link in enumerate(model.robot.links, start=1):
        force, moment, a0, w, alpha, line = np.moveaxis(loads[..., i - 1, :, :], -2, 0)
        rho_a, M, l = link.section.mass_per_length, link.tip_mass, link.length
        J, J_tip = np.asarray(link.section.rotary_inertia), np.asarray(link.tip_inertia)
        euler = partial(_euler_moment, w=w if absolute else 0.0 * w, alpha=alpha if absolute else 0.0 * alpha)
        sway_y, sway_z = line[..., 1], line[..., 2]
        if link.modes.y:
            out.append(LinkLoads(i, "y", tip_force=force[..., 1] - M * (a0[..., 1] + sway_y * l),
                                 tip_moment=moment[..., 2] - euler(J_tip)[..., 2],
                                 distributed=(-rho_a * a0[..., 1], -rho_a * sway_y),
                                 distributed_moment=(-euler(J)[..., 2],)))
        if link.modes.z:
            out.append(LinkLoads(i, "z", tip_force=force[..., 2] - M * (a0[..., 2] + sway_z * l),
                                 tip_moment=-moment[..., 1] + euler(J_tip)[..., 1],
                                 distributed=(-rho_a * a0[..., 2], -rho_a * sway_z),
                                 distributed_moment=(euler(J)[..., 1],)))
    return tuple(out)


def _euler_moment(inertia, w, alpha) -> np.ndarray:
    """J alpha + omega x J omega of a diagonal inertia J (its diagonal ``inertia``)."""
    return inertia * alpha + np.cross(w, inertia * w)


def _numeric(value) -> bool:
    try:
        return np.asarray(value).dtype.kind in "iuf" and not isinstance(value, bool)
    except (TypeError, ValueError):
        return False


def _unit_load_fields(loads: LinkLoads, link, eta: np.ndarray, modes):
    """The bending moment EI Psi' that each unit load component gives at eta, from the static beam
    (closed form, the same for Timoshenko and Euler-Bernoulli: the shear does not enter the moment),
    and its generalised force on each mode.

    For a clamped link with F, M_t at the tip, p(eta) and m(eta) along it, equilibrium of the part
    beyond eta gives ``EI Psi'(eta) = M_t + F (l - eta) + ∫_eta^l p(s) (s - eta) ds + ∫_eta^l m(s) ds``;
    the generalised force on mode k is ``F W_k(l) + M_t Psi_k(l) + ∫p W_k + ∫m Psi_k``.

    Returns
    -------
    moments : ndarray, shape (components, eta.size)
    forces : ndarray, shape (components, len(modes))
    """
    l = link.length
    x, w = roots_legendre(quadrature_points(link, modes) + len(loads.distributed) + len(loads.distributed_moment))
    nodes, weights = l / 2 * (x + 1), l / 2 * w
    W = np.array([m.displacement(nodes) for m in modes])
    Psi = np.array([m.rotation(nodes) for m in modes])
    tip = np.array([m.fields(l) for m in modes])
    moments = [l - eta, np.ones(eta.shape)]
    forces = [tip[:, 0], tip[:, 3]]
    for j in range(len(loads.distributed)):
        moments.append((l ** (j + 2) - eta ** (j + 2)) / (j + 2) - eta * (l ** (j + 1) - eta ** (j + 1)) / (j + 1))
        forces.append(W @ (weights * nodes ** j))
    for j in range(len(loads.distributed_moment)):
        moments.append((l ** (j + 1) - eta ** (j + 1)) / (j + 1))
        forces.append(Psi @ (weights * nodes ** j))
    return np.array(moments), np.array(forces)


def bending_stiffness(link, family: str, modes) -> np.ndarray:
    """K of one bending family's modes, ``∫EI Psi'Psi' (+ ∫kGA (W' - Psi)(W' - Psi) for Timoshenko)``:
    the model's modal stiffness (eq. 38, :mod:`flexarm.modal_integrals`) by the same Gauss rule,
    without the link's other integrals (those of 40 modes take seconds); shape (modes, modes)."""
    x, w = roots_legendre(quadrature_points(link, modes))
    nodes, weights = link.length / 2 * (x + 1), link.length / 2 * w
    EI_name, kGA_name = BENDING_STIFFNESS[family]
    fields = np.array([m.fields(nodes) for m in modes])            # (modes, 5, nodes)
    curvature = fields[:, 4]
    K = getattr(link.section, EI_name) * (curvature * weights) @ curvature.T
    if link.theory == "timoshenko":
        shear = fields[:, 1] - fields[:, 3]
        K += getattr(link.section, kGA_name) * (shear * weights) @ shear.T
    return K


@dataclass(frozen=True)
class DeflectionEstimate:
    """A link's modal coordinates of one family estimated from its gauges (least squares).

    Attributes
    ----------
    gauges : GaugeSet
    modes : tuple of Mode
        The link's modes of the gauges' family, in coordinate order.
    coordinates : tuple of int
        Their indices in x.
    delta : ndarray, shape (len(modes),) or (N, len(modes))
        The estimated modal amplitudes (per sample for a time history).
    residual : ndarray, shape () or (N,)
        RMS of the strains the estimate does not explain (0 when there are as many gauges as modes).
    condition : float
        Condition number of the gauges' strain matrix: how much the estimate amplifies the strains'
        relative errors.
    """

    gauges: GaugeSet
    modes: tuple[Mode, ...]
    coordinates: tuple[int, ...]
    delta: np.ndarray
    residual: np.ndarray
    condition: float

    def deflection(self, eta) -> np.ndarray:
        """The estimated deflection W (bending; U axial) at eta, shape delta.shape[:-1] + eta's shape."""
        return self._field("displacement", eta)

    def rotation(self, eta) -> np.ndarray:
        """The estimated section rotation Psi (bending; Phi torsion) at eta."""
        return self._field("rotation", eta)

    def _field(self, name, eta):
        eta = np.asarray(eta, dtype=float)
        shapes = np.array([getattr(m, name)(eta) for m in self.modes])          # (modes, *eta.shape)
        return np.tensordot(self.delta, shapes, axes=(-1, 0))


class StrainGauges:
    """Strain gauge sets on a robot's links: ``strain = matrix @ x`` and its least-squares inverse.

    Parameters
    ----------
    source : Robot or Model
        The robot (its coordinate layout is the one :func:`flexarm.build` gives it), or a built
        model (its ``robot`` and layout). The mode shapes are the model's
        (:func:`flexarm.modal_integrals.shape_link`: a link's clamped modes with the next joint's
        rotor in its tip inertia).
    gauge_sets : sequence of GaugeSet

    Attributes
    ----------
    gauge_sets : tuple of GaugeSet
    matrix : ndarray, shape (gauges, ndof)
        S: the strain of every gauge per unit of every coordinate (zero on joint angles and on the
        other links' modes).
    names, units : tuple of str
        A channel name (``<prefix>_<k>``, k from 1) and unit per gauge.
    """

    def __init__(self, source, gauge_sets):
        robot = getattr(source, "robot", source)
        if not isinstance(robot, Robot):
            raise TypeError(f"StrainGauges needs a flexarm.Robot or Model, got a {type(source).__name__}")
        self.robot = robot
        self.gauge_sets = tuple(gauge_sets)
        if not self.gauge_sets or not all(isinstance(g, GaugeSet) for g in self.gauge_sets):
            raise GaugeError(f"StrainGauges: gauge_sets must be a non-empty sequence of GaugeSet, got {gauge_sets!r}")
        structure = structure_of(robot)
        self._links = structure.coordinate_links()
        self._families = structure.coordinate_families()
        self.ndof = structure.ndof
        rows = [self._rows(g) for g in self.gauge_sets]
        self.matrix = np.vstack(rows)
        self.matrix.setflags(write=False)
        self.names = tuple(f"{g.prefix}_{k}" for g in self.gauge_sets for k in range(1, len(g.positions) + 1))
        if len(set(self.names)) != len(self.names):
            raise GaugeError(f"StrainGauges: two gauge sets give the same channel names {self.names}; "
                             "give them different names")
        self.units = tuple(STRAIN_UNITS[g.family] for g in self.gauge_sets for _ in g.positions)

    def modes_of(self, gauges: GaugeSet) -> tuple[tuple[Mode, ...], tuple[int, ...]]:
        """The modes of the gauges' link and family (the model's shapes) and their indices in x."""
        where = f"GaugeSet(link={gauges.link}, family={gauges.family!r})"
        if gauges.link > self.robot.n_links:
            raise GaugeError(f"{where}.link: the robot has {self.robot.n_links} links")
        link = self.robot.links[gauges.link - 1]
        length = link.length
        outside = [p for p in gauges.positions if not 0.0 <= p <= length]
        if outside:
            raise GaugeError(f"{where}.positions: {outside} lie outside the link, 0 <= eta <= {length} m")
        count = getattr(link.modes, gauges.family)
        if count == 0:
            raise GaugeError(f"{where}.family: link {gauges.link} has no {gauges.family} modes, so its "
                             f"{gauges.family} strain is zero in this model")
        columns = tuple(j for j, (k, f) in enumerate(zip(self._links, self._families))
                        if k == gauges.link and f == gauges.family)
        return link_modes(shape_link(self.robot, gauges.link - 1), gauges.family, count), columns

    def _rows(self, gauges):
        modes, columns = self.modes_of(gauges)
        rows = np.zeros((len(gauges.positions), self.ndof))
        rows[:, columns] = gauges.strain_rows(modes)
        return rows

    def rows_of(self, gauges: GaugeSet) -> slice:
        """The rows of :attr:`matrix` (the columns of :meth:`strain`) of one of :attr:`gauge_sets`."""
        start = 0
        for g in self.gauge_sets:
            if g == gauges:
                return slice(start, start + len(g.positions))
            start += len(g.positions)
        raise GaugeError(f"rows_of: {gauges!r} is not one of this StrainGauges' gauge sets")

    def strain(self, x, loads=()) -> np.ndarray:
        """The gauges' strains at x of shape (ndof,) or (N, ndof): shape (gauges,) or (N, gauges).

        Without ``loads``: the modal strain S x. With a sequence of :class:`LinkLoads` (numbers, or
        arrays of shape (N,) along a history): S x plus their :meth:`static_correction`, the strain the
        truncated modes miss (docs/model.md, "Strain gauges": the mode-acceleration method).
        """
        x = np.asarray(x, dtype=float)
        if x.shape[-1:] != (self.ndof,) or x.ndim > 2:
            raise ValueError(f"x must have shape ({self.ndof},) or (N, {self.ndof}), got {x.shape}")
        modal = x @ self.matrix.T
        if not loads:
            return modal
        correction = self.static_correction(loads)
        if correction.ndim == 2 and correction.shape[0] != (x.shape[0] if x.ndim == 2 else None):
            raise GaugeError(f"strain: the loads are a history of {correction.shape[0]} samples, x has "
                             f"shape {x.shape}")
        return modal + correction

    def static_correction(self, loads) -> np.ndarray:
        """The strain that a link's truncated modes miss under quasi-static loads, at every gauge.

        For each :class:`LinkLoads` and each gauge set on its link and family: the exact static beam's
        strain ``-c M(eta) / EI`` of the loads minus the strain of the modes' static solution
        ``K delta = Q`` (the residual flexibility of the truncated modes), so that ``S x`` plus this is
        exact for a link in static equilibrium under the loads, whatever the number of modes, and in
        motion leaves to the modes only the response to the elastic inertia forces, which they
        represent well (the mode-acceleration method). Loads on one link and family add.

        Returns
        -------
        ndarray, shape (gauges,) or (N, gauges)
            Zero at gauges of other links and families.
        """
        loads = tuple(loads)
        if not all(isinstance(L, LinkLoads) for L in loads):
            raise GaugeError(f"static_correction: loads must be a sequence of LinkLoads, got {loads!r}")
        parts = []
        for L in loads:
            matrix = self._correction_matrix(L)
            try:
                values = np.stack(np.broadcast_arrays(*L.components()), axis=-1)
            except ValueError:
                raise GaugeError(f"LinkLoads(link={L.link}, family={L.family!r}): its histories have different "
                                 f"lengths {[np.shape(c) for c in L.components()]}") from None
            parts.append(values @ matrix.T)
        try:
            return sum(np.broadcast_arrays(*parts))
        except ValueError:
            raise GaugeError(f"static_correction: the loads' histories have different lengths "
                             f"{[p.shape[:-1] for p in parts]}") from None

    def _correction_matrix(self, loads):
        """Gauge strain per unit of each of the loads' components, shape (gauges, components)."""
        where = f"LinkLoads(link={loads.link}, family={loads.family!r})"
        sets = [g for g in self.gauge_sets if (g.link, g.family) == (loads.link, loads.family)]
        if not sets:
            raise GaugeError(f"{where}: no gauge set of this StrainGauges reads link {loads.link}'s "
                             f"{loads.family} strain, so these loads would be lost")
        link = self.robot.links[loads.link - 1]
        modes, _ = self.modes_of(sets[0])
        stiffness = bending_stiffness(link, loads.family, modes)
        EI = getattr(link.section, BENDING_STIFFNESS[loads.family][0])
        matrix = np.zeros((self.matrix.shape[0], 2 + len(loads.distributed) + len(loads.distributed_moment)))
        for g in sets:
            eta = np.asarray(g.positions)
            moments, forces = _unit_load_fields(loads, link, eta, modes)
            exact = -g.fibre * moments.T / EI
            matrix[self.rows_of(g)] = exact - g.strain_rows(modes) @ np.linalg.solve(stiffness, forces.T)
        return matrix

    def bridge_output(self, x, loads=()) -> np.ndarray:
        """V_out / V_ex of every gauge's bridge at x (module docstring; ``loads`` as in :meth:`strain`);
        every set needs a gauge_factor."""
        missing = [g.prefix for g in self.gauge_sets if g.gauge_factor is None]
        if missing:
            raise GaugeError(f"bridge_output: the gauge sets {missing} have no gauge_factor")
        factor = np.array([g.gauge_factor * g.arms / 4.0 for g in self.gauge_sets for _ in g.positions])
        return self.strain(x, loads) * factor

    def channels(self, result, loads=()) -> dict[str, tuple[str, np.ndarray]]:
        """The strain history of every gauge of a SimulationResult (and the bridge outputs of the sets
        with a gauge factor), ``{name: (unit, values (N,))}`` in gauge order; ``loads`` as in
        :meth:`strain`, their histories sampled at ``result.t``."""
        if result.coordinates != structure_of(self.robot).coordinates():
            raise GaugeError(f"the result's coordinates {result.coordinates} are not the robot's "
                             f"{structure_of(self.robot).coordinates()}")
        strains = self.strain(result.x, loads)
        out = {name: (unit, strains[:, k]) for k, (name, unit) in enumerate(zip(self.names, self.units))}
        start = 0
        for g in self.gauge_sets:
            for k in range(len(g.positions)):
                if g.gauge_factor is not None:
                    out[f"{g.prefix}_{k + 1}_bridge"] = ("V/V", strains[:, start + k] * g.gauge_factor * g.arms / 4.0)
            start += len(g.positions)
        return out

    def add_to(self, result, loads=()):
        """``result`` with the gauges' :meth:`channels` as extra named columns (CSV and NPZ)."""
        return result.with_channels(self.channels(result, loads))

    def estimate(self, gauges: GaugeSet, strains, loads=()) -> DeflectionEstimate:
        """The modal coordinates of the gauges' link and family that best explain measured strains.

        Parameters
        ----------
        gauges : GaugeSet
            One of :attr:`gauge_sets` or any set on this robot.
        strains : array-like, shape (gauges,) or (N, gauges)
            Its strains (a time history row by row) [m/m; rad for torsion].
        loads : sequence of LinkLoads, optional
            Known loads on the gauges' link and family: their :meth:`static_correction` is taken off
            the strains first, so that the modes explain only what they can represent (a static
            load's strains then give the modes' static solution exactly).

        Raises
        ------
        GaugeError
            Fewer gauges than the link has modes of the family, or gauges that cannot tell the modes
            apart (coincident positions, positions where every mode's strain vanishes such as the free
            tip): a condition number above :data:`MAX_CONDITION`.
        """
        modes, columns = self.modes_of(gauges)
        A = gauges.strain_rows(modes)
        where = f"estimate: GaugeSet(link={gauges.link}, family={gauges.family!r})"
        if A.shape[0] < A.shape[1]:
            raise GaugeError(f"{where}: {A.shape[0]} gauges cannot determine the link's {A.shape[1]} "
                             f"{gauges.family} modes; give at least {A.shape[1]} gauges at distinct positions")
        singular = np.linalg.svd(A, compute_uv=False)
        condition = singular[0] / singular[-1] if singular[-1] > 0.0 else math.inf
        if not condition <= MAX_CONDITION:
            raise GaugeError(f"{where}: the gauges at eta = {list(gauges.positions)} m do not determine the "
                             f"{A.shape[1]} modes (condition number {condition:.3g} > {MAX_CONDITION:.0e}): "
                             "coincident positions, or positions where the modes' strains are dependent "
                             "or vanish (the free tip)")
        strains = np.asarray(strains, dtype=float)
        if strains.shape[-1:] != (A.shape[0],) or strains.ndim > 2:
            raise ValueError(f"{where}: strains must have shape ({A.shape[0]},) or (N, {A.shape[0]}), "
                             f"got {strains.shape}")
        if loads:
            strains = strains - self._set_correction(gauges, loads)
        delta = np.linalg.lstsq(A, strains.reshape(-1, A.shape[0]).T, rcond=None)[0].T
        residual = np.sqrt(np.mean((delta @ A.T - strains.reshape(-1, A.shape[0])) ** 2, axis=1))
        shape = strains.shape[:-1]
        return DeflectionEstimate(gauges, modes, columns, delta.reshape(*shape, A.shape[1]),
                                  residual.reshape(shape), float(condition))

    def _set_correction(self, gauges, loads):
        """The static correction at one gauge set (any set on this robot) of loads on its link and family."""
        loads = tuple(loads)
        foreign = [L for L in loads if not isinstance(L, LinkLoads) or (L.link, L.family) != (gauges.link, gauges.family)]
        if foreign:
            raise GaugeError(f"estimate: the loads {foreign!r} are not on the gauges' link {gauges.link} and "
                             f"family {gauges.family!r}")
        return StrainGauges(self.robot, [gauges]).static_correction(loads)
