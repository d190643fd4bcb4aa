"""Linear analysis of a built model: natural modes, frequency responses, state-space export.

This stage sits beside "integrate": it linearises the compiled model about a state
(:meth:`flexarm.Model.linearize`, analytic or finite differences) and works with the linear model.
In: a model, a state (x, xd, tau; e.g. a static equilibrium, :meth:`flexarm.Model.equilibrium`) and
whether the joints are free or locked. Out: the second-order form M dx'' + C dx' + K dx = F dtau
(:class:`SecondOrder`), the natural frequencies, damping ratios and mode shapes (:class:`Modes`), and
a :class:`LinearModel` (A, B, C, D) with named outputs (hub angles, tip deflections, tip positions),
its frequency responses and its ``control.StateSpace`` (python-control, the ``control`` extra).

Locked joints: the joint coordinates are held (dq = 0, the joints carry the torque that holds them),
so only the modal rows and columns of M, C, K remain; a single link then has its clamped modes
(:mod:`flexarm.modes`). Everything is derived from the model (its coordinates and families), so new
coordinates of a model appear here without change.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eig

from .robot import FAMILIES

OUTPUTS = ("hub_angles", "tip_deflections", "tip_positions")
"""Output groups of :func:`linear_model`: the joint angles q_i [rad]; each link's tip deflection of
each active family, the sum of its modal coordinates (tip values: m, torsion rad), named ``d{i}_{family}``;
each link's deformed tip position in the base frame [m], ``tip{i}_x``, ``_y``, ``_z``."""

OSCILLATORY = 1e-9
"""An eigenvalue is oscillatory when |Im| > OSCILLATORY |lambda| (else rigid, overdamped or unstable)."""


class ControlMissing(ImportError):
    """python-control is not installed; only :meth:`LinearModel.to_statespace` needs it."""


@dataclass(frozen=True)
class SecondOrder:
    """The linearisation M dx'' + C dx' + K dx = F dtau about a state, on the coordinates ``coordinates``.

    M is the inertia matrix I(x); K = -M d xdd/dx, C = -M d xdd/dxd and F = M d xdd/dtau (at a state
    that is not at rest, K and C hold the derivatives of the velocity terms: gyroscopic and
    centrifugal stiffness).
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    F: np.ndarray
    coordinates: tuple[str, ...]

    def locked(self, free: np.ndarray) -> "SecondOrder":
        """The rows and columns of the coordinates ``free`` (indices), the others held at zero."""
        pick = np.ix_(free, free)
        return SecondOrder(self.M[pick], self.C[pick], self.K[pick], self.F[free],
                           tuple(self.coordinates[k] for k in free))

    def state_space(self) -> tuple[np.ndarray, np.ndarray]:
        """A, B of the state [dx, dx']."""
        n = len(self.coordinates)
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :n] = -np.linalg.solve(self.M, self.K)
        a[n:, n:] = -np.linalg.solve(self.M, self.C)
        b = np.vstack([np.zeros_like(self.F), np.linalg.solve(self.M, self.F)])
        return a, b


@dataclass(frozen=True)
class Modes:
    """The natural modes of a linearisation, oscillatory ones sorted by natural frequency.

    Attributes
    ----------
    frequencies : ndarray, shape (m,)
        Undamped natural frequencies |lambda| / 2 pi [Hz].
    damping_ratios : ndarray, shape (m,)
        -Re(lambda) / |lambda|.
    damped_frequencies : ndarray, shape (m,)
        Im(lambda) / 2 pi [Hz].
    shapes : ndarray, shape (n, m), complex
        Mode shapes on ``coordinates``, each scaled so that its largest entry is +1.
    coordinates : tuple of str
        The coordinates of the rows (the free ones when joints are locked).
    other_eigenvalues : ndarray, complex
        The non-oscillatory eigenvalues: rigid-body motion (0), overdamped or unstable modes.
    """

    frequencies: np.ndarray
    damping_ratios: np.ndarray
    damped_frequencies: np.ndarray
    shapes: np.ndarray
    coordinates: tuple[str, ...]
    other_eigenvalues: np.ndarray


@dataclass(frozen=True)
class LinearModel:
    """dy/dt = A y + B u, z = C y + D u: y the state [dx, dx'], u the joint torques, z the outputs."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def frequency_response(self, frequencies) -> np.ndarray:
        """C (i w - A)^-1 B + D at ``frequencies`` [Hz]; shape (n_frequencies, n_outputs, n_inputs)."""
        frequencies = np.atleast_1d(np.asarray(frequencies, dtype=float))
        identity = np.eye(self.A.shape[0])
        return np.array([self.C @ np.linalg.solve(2j * np.pi * f * identity - self.A, self.B) + self.D
                         for f in frequencies])

    def output(self, name: str) -> int:
        """Row of the output ``name``; ValueError listing the outputs when there is none."""
        try:
            return self.outputs.index(name)
        except ValueError:
            raise ValueError(f"no output {name!r}; the outputs are {', '.join(self.outputs)}") from None

    def to_statespace(self):
        """The linear model as a ``control.StateSpace`` with named states, inputs and outputs."""
        try:
            import control
        except ImportError as error:
            raise ControlMissing("the state-space export needs python-control: "
                                 "pip install 'flexarm[control]'") from error
        return control.ss(self.A, self.B, self.C, self.D, states=list(self.states),
                          inputs=list(self.inputs), outputs=list(self.outputs))


def second_order(model, x, xd=None, tau=None, method="auto") -> SecondOrder:
    """The second-order linearisation of ``model`` about (x, xd, tau); xd and tau default to zero."""
    x, xd, tau = _state(model, x, xd, tau)
    dx, dxd, dtau = model.accel_jacobians(x, xd, tau, method)
    mass = model.mass_matrix(x)
    return SecondOrder(mass, -mass @ dxd, -mass @ dx, mass @ dtau, tuple(model.coordinates))


def modal_analysis(model, x, xd=None, tau=None, *, locked_joints=False, method="auto") -> Modes:
    """Natural frequencies, damping ratios and mode shapes about (x, xd, tau), joints free or locked.

    Locked joints fix the link-side angles q_i. The motor angle m_i of an elastic joint stays free:
    its rotor rings on the joint spring against the locked link, a mode of its own beside the links'.
    """
    system = _system(model, x, xd, tau, locked_joints, method)
    return modes_of(system)


def modes_of(system: SecondOrder) -> Modes:
    """The modes of a second-order system: the generalised eigenproblem of its first-order form
    ``[[0, 1], [-K, -C]] v = lambda [[1, 0], [0, M]] v`` (no inverse of M)."""
    n = len(system.coordinates)
    left = np.block([[np.zeros((n, n)), np.eye(n)], [-system.K, -system.C]])
    right = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), system.M]])
    values, vectors = eig(left, right)
    size = np.abs(values)
    oscillatory = values.imag > OSCILLATORY * size
    other = values[np.abs(values.imag) <= OSCILLATORY * size]
    order = np.argsort(size[oscillatory])
    lam, shapes = values[oscillatory][order], vectors[:n, oscillatory][:, order]
    peak = shapes[np.argmax(np.abs(shapes), axis=0), np.arange(shapes.shape[1])]
    return Modes(frequencies=np.abs(lam) / (2 * np.pi), damping_ratios=-lam.real / np.abs(lam),
                 damped_frequencies=lam.imag / (2 * np.pi), shapes=shapes / peak,
                 coordinates=system.coordinates, other_eigenvalues=np.sort_complex(other))


def linear_model(model, x, xd=None, tau=None, *, outputs=("hub_angles", "tip_deflections"),
                 locked_joints=False, method="auto") -> LinearModel:
    """The linear model about (x, xd, tau) with the output groups ``outputs`` (:data:`OUTPUTS`)."""
    unknown = [name for name in outputs if name not in OUTPUTS]
    if unknown:
        raise ValueError(f"unknown outputs {unknown}: choose from {', '.join(OUTPUTS)}")
    x, xd, tau = _state(model, x, xd, tau)
    system = _system(model, x, xd, tau, locked_joints, method)
    a, b = system.state_space()
    free = [model.coordinates.index(name) for name in system.coordinates]
    rows, names = [], []
    for group in outputs:
        group_rows, group_names = _OUTPUT_ROWS[group](model, x)
        rows.append(group_rows[:, free])
        names += group_names
    c_position = np.vstack(rows) if rows else np.zeros((0, len(free)))
    c = np.hstack([c_position, np.zeros_like(c_position)])
    states = (*system.coordinates, *(f"{name}_dot" for name in system.coordinates))
    return LinearModel(a, b, c, np.zeros((c.shape[0], model.n_links)), states,
                       tuple(f"tau{j + 1}" for j in range(model.n_links)), tuple(names))


def _state(model, x, xd, tau):
    x = np.asarray(x, dtype=float)
    xd = np.zeros(model.ndof) if xd is None else np.asarray(xd, dtype=float)
    tau = np.zeros(model.n_links) if tau is None else np.asarray(tau, dtype=float)
    return x, xd, tau


def _system(model, x, xd, tau, locked_joints, method) -> SecondOrder:
    system = second_order(model, x, xd, tau, method)
    if not locked_joints:
        return system
    free = np.setdiff1d(np.arange(model.ndof), model.joint_indices)
    return system.locked(free)


def _hub_angle_rows(model, x):
    rows = np.zeros((model.n_links, model.ndof))
    rows[np.arange(model.n_links), list(model.joint_indices)] = 1.0
    return rows, [model.coordinates[k] for k in model.joint_indices]


def _tip_deflection_rows(model, x):
    """One row per (link, active family): the sum of the family's modal coordinates (tip values)."""
    groups = {}
    for k, (link, family) in enumerate(zip(model.coordinate_links, model.coordinate_families)):
        if family in FAMILIES:
            groups.setdefault((link, family), []).append(k)
    rows = np.zeros((len(groups), model.ndof))
    for row, columns in enumerate(groups.values()):
        rows[row, columns] = 1.0
    return rows, [f"d{link}_{family}" for link, family in groups]


def _tip_position_rows(model, x):
    """Central differences of the base-frame tip positions (steps of :meth:`Model.difference_steps`)."""
    steps = model.difference_steps(x)
    rows = np.empty((3 * model.n_links, model.ndof))
    for k, h in enumerate(steps):
        e = np.zeros(model.ndof)
        e[k] = h
        rows[:, k] = (model.tip_positions(x + e) - model.tip_positions(x - e)).ravel() / (2 * h)
    return rows, [f"tip{i + 1}_{axis}" for i in range(model.n_links) for axis in "xyz"]


_OUTPUT_ROWS = {"hub_angles": _hub_angle_rows, "tip_deflections": _tip_deflection_rows,
                "tip_positions": _tip_position_rows}
