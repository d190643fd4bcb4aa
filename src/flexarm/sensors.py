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

A bridge's output is ``V_out / V_ex = gauge_factor * arms / 4 * eps`` with ``arms`` active gauges
(1: quarter bridge; 2: the half bridge of two gauges on opposite faces, which doubles the bending
strain and cancels the axial strain and temperature; 4: full bridge). SymPy is not imported here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real

import numpy as np

from .modal_integrals import shape_link
from .modes import Mode, link_modes
from .robot import FAMILIES, Robot
from .structure import structure_of

MAX_CONDITION = 1.0e10
"""Largest condition number of a gauge set's strain matrix that :meth:`StrainGauges.estimate` accepts:
beyond it the least-squares modal coordinates amplify the round-off of the strains (1e-16) past 1e-6."""

BRIDGE_ARMS = (1, 2, 4)
STRAIN_UNITS = {"y": "m/m", "z": "m/m", "axial": "m/m", "torsion": "rad"}


class GaugeError(ValueError):
    """A gauge set that does not fit the robot, or gauges that cannot determine the modes."""


def _finite(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise GaugeError(f"{where}: must be a finite number, got {value!r}")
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
                           tuple(_finite(p, f"{where}.positions[{k}]") for k, p in enumerate(positions)))
        object.__setattr__(self, "fibre", self._checked_fibre(where))
        if self.gauge_factor is not None:
            k = _finite(self.gauge_factor, f"{where}.gauge_factor")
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
        c = _finite(self.fibre, f"{where}.fibre")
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

    def strain(self, x) -> np.ndarray:
        """The gauges' strains at x of shape (ndof,) or (N, ndof): shape (gauges,) or (N, gauges)."""
        x = np.asarray(x, dtype=float)
        if x.shape[-1:] != (self.ndof,) or x.ndim > 2:
            raise ValueError(f"x must have shape ({self.ndof},) or (N, {self.ndof}), got {x.shape}")
        return x @ self.matrix.T

    def bridge_output(self, x) -> np.ndarray:
        """V_out / V_ex of every gauge's bridge at x (module docstring); every set needs a gauge_factor."""
        missing = [g.prefix for g in self.gauge_sets if g.gauge_factor is None]
        if missing:
            raise GaugeError(f"bridge_output: the gauge sets {missing} have no gauge_factor")
        factor = np.array([g.gauge_factor * g.arms / 4.0 for g in self.gauge_sets for _ in g.positions])
        return self.strain(x) * factor

    def channels(self, result) -> dict[str, tuple[str, np.ndarray]]:
        """The strain history of every gauge of a SimulationResult (and the bridge outputs of the sets
        with a gauge factor), ``{name: (unit, values (N,))}`` in gauge order."""
        if result.coordinates != structure_of(self.robot).coordinates():
            raise GaugeError(f"the result's coordinates {result.coordinates} are not the robot's "
                             f"{structure_of(self.robot).coordinates()}")
        strains = self.strain(result.x)
        out = {name: (unit, strains[:, k]) for k, (name, unit) in enumerate(zip(self.names, self.units))}
        start = 0
        for g in self.gauge_sets:
            for k in range(len(g.positions)):
                if g.gauge_factor is not None:
                    out[f"{g.prefix}_{k + 1}_bridge"] = ("V/V", strains[:, start + k] * g.gauge_factor * g.arms / 4.0)
            start += len(g.positions)
        return out

    def add_to(self, result):
        """``result`` with the gauges' :meth:`channels` as extra named columns (CSV and NPZ)."""
        return result.with_channels(self.channels(result))

    def estimate(self, gauges: GaugeSet, strains) -> DeflectionEstimate:
        """The modal coordinates of the gauges' link and family that best explain measured strains.

        Parameters
        ----------
        gauges : GaugeSet
            One of :attr:`gauge_sets` or any set on this robot.
        strains : array-like, shape (gauges,) or (N, gauges)
            Its strains (a time history row by row) [m/m; rad for torsion].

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
        delta = np.linalg.lstsq(A, strains.reshape(-1, A.shape[0]).T, rcond=None)[0].T
        residual = np.sqrt(np.mean((delta @ A.T - strains.reshape(-1, A.shape[0])) ** 2, axis=1))
        shape = strains.shape[:-1]
        return DeflectionEstimate(gauges, modes, columns, delta.reshape(*shape, A.shape[1]),
                                  residual.reshape(shape), float(condition))
