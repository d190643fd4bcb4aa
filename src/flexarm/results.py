"""Simulation results: the output of the "integrate" stage, and their NPZ and CSV files.

A :class:`SimulationResult` holds the sampled trajectory (t, x, xd, tau) with what the model
computed along it (end-effector position, kinetic and potential energy) and the coordinate layout
(names, links, families). The outputs the paper plots derive from these: hub angles and velocities
(the q's), and the tip deflection of each link, the sum of its modal amplitudes of one family (every
mode's tip value is 1 by normalisation, docs/model.md). Results are immutable; they are written to and
read back from NPZ (exactly) and CSV (``%.17g``, which also reads back exactly).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from .robot import FAMILIES

_FAMILY_UNITS = {"joint": "rad", "motor": "rad", "torsion": "rad", "y": "m", "z": "m", "axial": "m"}
_CSV_FORMAT = "flexarm SimulationResult"
_CSV_META = re.compile(rf"^# {_CSV_FORMAT}: coordinate_links = ([\d ]*); "
                       r"coordinate_families = ([\w ]*)(?:; prescribed_joints = ([\d ]*))?$")
_ARRAYS = ("t", "x", "xd", "tau", "end_effector", "kinetic", "potential")
_LAYOUT = ("coordinates", "coordinate_links", "coordinate_families")


@dataclass(frozen=True)
class SolverStats:
    """What an integration cost.

    Attributes
    ----------
    steps : int
        Accepted steps (over every segment between the torque's breakpoints).
    rejected : int or None
        Rejected step attempts; None where the solver does not tell (scipy's).
    accelerations : int
        Evaluations of the model's acceleration, those of finite-difference Jacobians included.
    """

    steps: int
    rejected: int | None
    accelerations: int


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A simulated trajectory sampled at N output times.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s].
    x, xd : ndarray, shape (N, ndof)
        Coordinates (docs/model.md order) and their rates.
    tau : ndarray, shape (N, n_links)
        Joint torques [N m].
    end_effector : ndarray, shape (N, 3)
        Base-frame position of the deformed tip of the last link [m].
    kinetic, potential : ndarray, shape (N,)
        Kinetic energy T and potential energy V = V_gravity + V_strain [J].
    coordinates : tuple[str, ...]
        Coordinate names, e.g. ("q1", "d1_y1", "d1_y2", "d1_torsion1", ..., "q2", ...).
    coordinate_links : tuple[int, ...]
        1-based link of each coordinate.
    coordinate_families : tuple[str, ...]
        "joint", "motor" (the motor angle m_i of an elastic joint) or the mode family ("y", "z",
        "torsion", "axial") of each coordinate.
    stats : SolverStats or None
        The integration's cost, when this result comes from one (not stored in NPZ or CSV files).
    prescribed_joints : tuple[int, ...]
        The 1-based joints that followed a prescribed motion (:mod:`flexarm.prescribed`): their
        columns of tau are the torques the motion needed (:attr:`required_torques`).
    channels : tuple of (name, unit, ndarray shape (N,))
        Extra named outputs computed along the trajectory (e.g. strain gauges,
        :meth:`flexarm.sensors.StrainGauges.add_to`), added by :meth:`with_channels`; written to
        NPZ and CSV (after the other columns) and read back.
    """

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    tau: np.ndarray
    end_effector: np.ndarray
    kinetic: np.ndarray
    potential: np.ndarray
    coordinates: tuple[str, ...]
    coordinate_links: tuple[int, ...]
    coordinate_families: tuple[str, ...]
    stats: SolverStats | None = None
    prescribed_joints: tuple[int, ...] = ()
    channels: tuple[tuple[str, str, np.ndarray], ...] = ()

    def __post_init__(self):
        joints = tuple(int(j) for j in self.prescribed_joints)
        if any(not 1 <= j <= len([f for f in self.coordinate_families if f == "joint"]) for j in joints):
            raise ValueError(f"SimulationResult.prescribed_joints: {joints} are not all joints of the layout")
        object.__setattr__(self, "prescribed_joints", joints)
        for name, value in zip(_LAYOUT, _checked_layout(self.coordinates, self.coordinate_links,
                                                        self.coordinate_families)):
            object.__setattr__(self, name, value)
        for name in _ARRAYS:
            object.__setattr__(self, name, _read_only(getattr(self, name)))
        _check_shapes(self)
        object.__setattr__(self, "channels", _checked_channels(self.channels, len(self.t), self.csv_columns))

    def with_channels(self, channels) -> "SimulationResult":
        """This result with extra named outputs, ``{name: (unit, values shape (N,))}``, after its own."""
        added = tuple((name, unit, values) for name, (unit, values) in dict(channels).items())
        return replace(self, channels=self.channels + added)

    def channel(self, name: str) -> np.ndarray:
        """The values of the extra output ``name`` (:attr:`channels`), shape (N,)."""
        for own, _, values in self.channels:
            if own == name:
                return values
        raise KeyError(f"no channel {name!r}; the result has {[c[0] for c in self.channels]}")

    @property
    def ndof(self) -> int:
        return len(self.coordinates)

    @property
    def n_links(self) -> int:
        return len(self.joint_indices)

    @property
    def joint_indices(self) -> tuple[int, ...]:
        """Index in x of q1..qn."""
        return tuple(j for j, f in enumerate(self.coordinate_families) if f == "joint")

    @property
    def required_torques(self):
        """The torques the prescribed joints needed, ``{"tau<j>": ndarray (N,)}`` [N m]."""
        return {f"tau{j}": self.tau[:, j - 1] for j in self.prescribed_joints}

    @property
    def q(self):
        """Hub angles, ndarray shape (N, n_links) [rad]."""
        return self.x[:, self.joint_indices]

    @property
    def qd(self):
        """Hub angular velocities, ndarray shape (N, n_links) [rad/s]."""
        return self.xd[:, self.joint_indices]

    @property
    def energy(self):
        """Total mechanical energy T + V, ndarray shape (N,) [J]."""
        return self.kinetic + self.potential

    def tip_deflection(self, family="y"):
        """Tip deflection of every link from its modes of one family.

        Parameters
        ----------
        family : {"y", "z", "torsion", "axial"}
            "y": lateral deflection in y_i, "z": in z_i [m]; "torsion": tip twist [rad];
            "axial": elongation [m]. Zero for a link without modes of that family.

        Returns
        -------
        ndarray, shape (N, n_links)
        """
        return self.x @ self._family_sum(family)

    def tip_velocity(self, family="y"):
        """Rate of :meth:`tip_deflection`, ndarray shape (N, n_links) [m/s or rad/s]."""
        return self.xd @ self._family_sum(family)

    def _family_sum(self, family):
        """0/1 matrix, shape (ndof, n_links), summing the modes of `family` of each link."""
        if family not in FAMILIES:
            raise ValueError(f"family must be one of {FAMILIES}, got {family!r}")
        S = np.zeros((self.ndof, self.n_links))
        for j, (link, f) in enumerate(zip(self.coordinate_links, self.coordinate_families)):
            S[j, link - 1] = f == family
        return S

    def every(self, step: int) -> "SimulationResult":
        """Every ``step``-th sample (from the first), e.g. the 200 Hz samples of a 5 kHz result."""
        if isinstance(step, bool) or not isinstance(step, int) or step < 1:
            raise ValueError(f"step must be a positive integer, got {step!r}")
        n = len(self.t)
        rows = {f.name: getattr(self, f.name)[::step] for f in fields(self)
                if isinstance(getattr(self, f.name), np.ndarray) and len(getattr(self, f.name)) == n}
        channels = tuple((name, unit, values[::step]) for name, unit, values in self.channels)
        return replace(self, stats=None, channels=channels, **rows)

    def save_npz(self, path):
        """Write every array and the coordinate layout to the NPZ file `path` (exact)."""
        layout = {name: np.array(getattr(self, name)) for name in _LAYOUT}
        with open(path, "wb") as f:
            np.savez(f, **{name: getattr(self, name) for name in _ARRAYS}, **layout,
                     prescribed_joints=np.array(self.prescribed_joints, dtype=int),
                     **_channel_arrays(self.channels, len(self.t)))

    @classmethod
    def load_npz(cls, path):
        """Read a result written by :meth:`save_npz`."""
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in _ARRAYS + _LAYOUT if k not in data.files]
            if missing:
                raise ValueError(f"{path}: not a flexarm SimulationResult file, missing {missing}")
            arrays = {k: data[k] for k in _ARRAYS}
            layout = {k: tuple(data[k].tolist()) for k in _LAYOUT}
            prescribed = tuple(data["prescribed_joints"].tolist()) if "prescribed_joints" in data.files else ()
            channels = (tuple(zip(data["channel_names"].tolist(), data["channel_units"].tolist(),
                                  data["channel_values"]))
                        if "channel_names" in data.files else ())
        return cls(**arrays, **layout, prescribed_joints=prescribed, channels=channels)

    def csv_columns(self):
        """CSV column names with units, e.g. ``t [s]``, ``q1 [rad]``, ``tip_defl_y_1 [m]``."""
        return _csv_columns(self.coordinates, self.coordinate_families)

    def save_csv(self, path):
        """Write a CSV file: a layout comment line, a header row, one row per sample (``%.17g``).

        Columns: t, x, xd (``<name>_dot``), tau, the tip deflections and velocities in y and z of
        every link (``tip_defl_y_<i>``, ``tip_vel_y_<i>``, ...), the end effector (``ee_x``...),
        T and V. The derived columns are for plotting; :meth:`load_csv` recomputes them.
        """
        lateral = [np.stack([f("y"), f("z")], axis=2).reshape(len(self.t), 2 * self.n_links)
                   for f in (self.tip_deflection, self.tip_velocity)]
        data = np.column_stack([self.t, self.x, self.xd, self.tau, *lateral, self.end_effector,
                                self.kinetic, self.potential, *(values for _, _, values in self.channels)])
        links = " ".join(str(k) for k in self.coordinate_links)
        prescribed = (f"; prescribed_joints = {' '.join(str(j) for j in self.prescribed_joints)}"
                      if self.prescribed_joints else "")
        header = (f"# {_CSV_FORMAT}: coordinate_links = {links}; coordinate_families = "
                  f"{' '.join(self.coordinate_families)}{prescribed}\n"
                  f"{','.join(self.csv_columns() + [f'{n} [{u}]' for n, u, _ in self.channels])}")
        np.savetxt(path, data, fmt="%.17g", delimiter=",", header=header, comments="")

    @classmethod
    def load_csv(cls, path):
        """Read a result written by :meth:`save_csv`."""
        lines = Path(path).read_text().splitlines() + ["", ""]
        links, families, prescribed = _parse_csv_meta(path, lines[0])
        header = lines[1].split(",")
        coordinates = tuple(name.split(" [")[0] for name in header[1:1 + len(links)])
        own = _csv_columns(coordinates, families)
        if header[:len(own)] != own:
            raise ValueError(f"{path}: CSV header does not match its layout line; expected "
                             f"{own}, got {header[:len(own)]}")
        data = _parse_csv_rows(path, [row for row in lines[2:] if row], len(header))
        n, m, e = len(links), families.count("joint"), len(own)
        channels = tuple((*_channel_header(path, name), data[:, e + k]) for k, name in enumerate(header[e:]))
        return cls(t=data[:, 0], x=data[:, 1:1 + n], xd=data[:, 1 + n:1 + 2 * n],
                   tau=data[:, 1 + 2 * n:1 + 2 * n + m], end_effector=data[:, e - 5:e - 2],
                   kinetic=data[:, e - 2], potential=data[:, e - 1], coordinates=coordinates,
                   coordinate_links=links, coordinate_families=families, prescribed_joints=prescribed,
                   channels=channels)


def _csv_columns(coordinates, families):
    """CSV column names with units of a result with this layout, list[str]."""
    units = [_FAMILY_UNITS[f] for f in families]
    links = range(1, families.count("joint") + 1)
    return (["t [s]"] + [f"{c} [{u}]" for c, u in zip(coordinates, units)]
            + [f"{c}_dot [{u}/s]" for c, u in zip(coordinates, units)]
            + [f"tau{i} [N m]" for i in links]
            + [f"tip_defl_{f}_{i} [m]" for i in links for f in "yz"]
            + [f"tip_vel_{f}_{i} [m/s]" for i in links for f in "yz"]
            + ["ee_x [m]", "ee_y [m]", "ee_z [m]", "T [J]", "V [J]"])


_CHANNEL_HEADER = re.compile(r"^([A-Za-z_]\w*) \[([^\[\],]*)\]$")


def _checked_channels(channels, n, columns):
    """Validated channels: (identifier name, unit, read-only values of shape (N,)), names unique and
    not those of the result's own CSV columns (``columns()``, asked only when there are channels)."""
    if not channels:
        return ()
    checked, taken = [], {c.split(" [")[0] for c in columns()}
    for name, unit, values in channels:
        if not isinstance(name, str) or not name.isidentifier() or name in taken:
            raise ValueError(f"SimulationResult.channels: {name!r} must be a new identifier, not one of "
                             f"the columns {sorted(taken)}")
        if not isinstance(unit, str) or _CHANNEL_HEADER.match(f"{name} [{unit}]") is None:
            raise ValueError(f"SimulationResult.channels[{name!r}]: the unit must be a string without "
                             f"brackets or commas, got {unit!r}")
        values = _read_only(values)
        if values.shape != (n,):
            raise ValueError(f"SimulationResult.channels[{name!r}]: expected shape ({n},), got {values.shape}")
        checked.append((name, unit, values))
        taken.add(name)
    return tuple(checked)


def _channel_arrays(channels, n):
    """The NPZ arrays of the channels: names, units and values (shape (channels, N))."""
    if not channels:
        return {}
    return {"channel_names": np.array([c[0] for c in channels]), "channel_units": np.array([c[1] for c in channels]),
            "channel_values": np.array([c[2] for c in channels]).reshape(len(channels), n)}


def _channel_header(path, column):
    """(name, unit) of an extra CSV column ``name [unit]``."""
    match = _CHANNEL_HEADER.match(column)
    if match is None:
        raise ValueError(f"{path}: extra column {column!r} is not 'name [unit]'")
    return match[1], match[2]


def _checked_layout(coordinates, links, families):
    """Validated (coordinates, coordinate_links, coordinate_families) as tuples."""
    coordinates, links, families = tuple(coordinates), tuple(int(k) for k in links), tuple(families)
    if not len(coordinates) == len(links) == len(families) or not coordinates:
        raise ValueError(f"coordinates, coordinate_links and coordinate_families must be non-empty "
                         f"and of one length, got {len(coordinates)}, {len(links)}, "
                         f"{len(families)}")
    unknown = sorted(set(families) - set(_FAMILY_UNITS))
    if unknown:
        raise ValueError(f"coordinate_families: unknown families {unknown}; expected 'joint', "
                         f"'motor' or one of {FAMILIES}")
    joint_links = [k for k, f in zip(links, families) if f == "joint"]
    if joint_links != list(range(1, len(joint_links) + 1)) or set(links) != set(joint_links):
        raise ValueError(f"coordinate_links: every link 1..n needs exactly one joint coordinate, "
                         f"in order; got links {links} with families {families}")
    return coordinates, links, families


def _read_only(value):
    """A read-only float copy of `value`."""
    array = np.array(value, dtype=float)
    array.setflags(write=False)
    return array


def _check_shapes(result):
    """Raise ValueError unless every array of `result` has its documented shape."""
    n = result.t.shape[0] if result.t.ndim == 1 else -1
    expected = {"t": (n,), "x": (n, result.ndof), "xd": (n, result.ndof),
                "tau": (n, result.n_links), "end_effector": (n, 3), "kinetic": (n,),
                "potential": (n,)}
    for name, shape in expected.items():
        if getattr(result, name).shape != shape:
            raise ValueError(f"SimulationResult.{name}: expected shape {shape} (N = {n} samples), "
                             f"got {getattr(result, name).shape}")


def _parse_csv_meta(path, line):
    """coordinate_links, coordinate_families and prescribed_joints from the layout comment line of a
    CSV file."""
    match = _CSV_META.match(line)
    if match is None:
        raise ValueError(f"{path}: first line is not a '# {_CSV_FORMAT}: ...' layout line: "
                         f"{line!r}")
    return (tuple(int(k) for k in match[1].split()), tuple(match[2].split()),
            tuple(int(j) for j in (match[3] or "").split()))


def _parse_csv_rows(path, rows, n_columns):
    """The numbers of the CSV data rows, ndarray shape (N, n_columns)."""
    data = np.empty((len(rows), n_columns))
    for k, row in enumerate(rows):
        fields = row.split(",")
        if len(fields) != n_columns:
            raise ValueError(f"{path}: line {k + 3} has {len(fields)} fields, expected {n_columns}")
        data[k] = [float(v) for v in fields]
    return data

