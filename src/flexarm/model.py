"""The compiled model: numpy in, numpy out, on top of the loaded C functions.

This is the user-facing end of the "load" stage. In: the structure, the robot whose physical
parameters are loaded, and the cffi ``(ffi, lib)`` of the built extension. Out: a :class:`Model` with
``mass_matrix``, ``rhs``, ``accel``, ``inverse_dynamics``, ``energy``, ``tip_positions``, the
kinematics (``frame_poses``, ``frame_velocities``, ``ee_jacobian``, ``tip_accelerations``) and batch
evaluation, with shape checks and clear errors. The model (structure, parameters) is kept apart from the
work buffers; :meth:`Model.with_parameters` gives a model with new physical parameters that shares the
compiled code. SymPy is not imported here.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .parameter_table import parameter_names
from .parameters import parameter_values
from .robot import Robot, require_robot
from .structure import Structure


_FLOAT64 = np.dtype(np.float64)

LINEARIZE_METHODS = ("auto", "analytic", "finite-difference")
"""How :meth:`Model.linearize` differentiates the accelerations."""

FD_STEP = 1e-4
"""Relative step of the central differences of :meth:`Model.accel_jacobians` and
:meth:`Model.equilibrium`: times 1 + |v| for a variable of value v, and for a modal coordinate times
:data:`MODAL_SCALE` (1 + |v| / MODAL_SCALE)."""

MODAL_SCALE = 1e-3
"""Size [m or rad] of a modal coordinate (a tip deflection) that the steps are relative to: the inertia
matrix depends on the deflections, and multiplied by the large modal stiffness that curvature makes a
step of 1e-4 m err by 3e-3 relative where 2e-7 m errs by 3e-9. Smaller steps lose more to round-off:
the accelerations of a stiff arm are large beside their differences."""


def check_lanes(lanes, none_allowed: bool = False) -> None:
    """Refuse a lane count other than 1, 2 or 4 (or None, with `none_allowed`): 4.0 or True would name
    no C function."""
    if none_allowed and lanes is None:
        return
    if isinstance(lanes, bool) or not isinstance(lanes, (int, np.integer)) or lanes not in (1, 2, 4):
        raise ValueError(f"lanes must be {'None, ' if none_allowed else ''}1, 2 or 4, got {lanes!r}")


class ModelEvaluationError(ValueError):
    """The compiled model could not evaluate a state (e.g. I(x) not positive definite)."""


@dataclass(frozen=True)
class BuildInfo:
    """Where a model lives and what building it cost."""

    directory: Path
    key: str
    compiled: bool
    timings: dict = field(default_factory=dict)
    op_count: int | None = None


class _CallBuffers:
    """C arrays that one thread's per-call :meth:`Model.accel` copies into: a copy (memmove) costs
    less than wrapping each numpy argument for cffi."""

    def __init__(self, ffi, ndof: int, n_links: int):
        self._move, self._vector_bytes, self._tau_bytes = ffi.memmove, 8 * ndof, 8 * n_links
        self.x, self.xd = ffi.new(f"double[{ndof}]"), ffi.new(f"double[{ndof}]")
        self.tau, self.out = ffi.new(f"double[{n_links}]"), ffi.new(f"double[{ndof}]")
        self.out_view = np.frombuffer(ffi.buffer(self.out), dtype=float)

    def load(self, x: np.ndarray, xd: np.ndarray, tau: np.ndarray) -> None:
        """Copy the arguments in; ValueError when one is not C-contiguous."""
        self._move(self.x, x, self._vector_bytes)
        self._move(self.xd, xd, self._vector_bytes)
        self._move(self.tau, tau, self._tau_bytes)


def _as_vector(value, length: int, name: str) -> np.ndarray:
    array = np.ascontiguousarray(value, dtype=float)
    if array.shape != (length,):
        raise ValueError(f"{name} must have shape ({length},), got {array.shape}")
    return array


def _non_finite(names, values) -> str:
    """The non-finite values by name, e.g. ``"tau1 = inf is not finite"``; "" when all are finite."""
    bad = [f"{name} = {value}" for name, value in zip(names, values) if not np.isfinite(value)]
    return f"{', '.join(bad)} {'is' if len(bad) == 1 else 'are'} not finite" if bad else ""


def _as_rows(value, width: int, name: str) -> np.ndarray:
    array = np.ascontiguousarray(value, dtype=float)
    if array.ndim != 2 or array.shape[1] != width:
        raise ValueError(f"{name} must have shape (N, {width}), got {array.shape}")
    return array


class Model:
    """A compiled flexible-arm model with its physical parameters.

    Attributes
    ----------
    robot : Robot
        The description whose parameters are loaded.
    structure : Structure
    coordinates : tuple of str
        Names of x in docs/model.md's order (q1, m1 of an elastic joint, d1_y1, ..., q2, ...).
    joint_indices, motor_indices, input_indices : tuple of int
        Per joint the index in x of q_i, of its motor angle m_i (-1: a rigid joint), and of the row
        its torque acts on (m_i of an elastic joint, else q_i).
    ndof, n_links : int
    info : BuildInfo
    ffi, lib
        The extension's cffi handles, for calling its C functions directly (:meth:`c_symbol`;
        ``ffi.new`` for the structs of ``<prefix>.h``, ``ffi.from_buffer`` for numpy arrays).
    c_prefix : str
        Prefix of every C name of the extension, e.g. ``"fa_paper_2link_"``.
    """

    def __init__(self, robot: Robot, structure: Structure, ffi, lib, prefix: str, info: BuildInfo):
        self.robot, self.structure, self.info = robot, structure, info
        self.ffi, self.lib, self.c_prefix = ffi, lib, prefix
        self.ndof, self.n_links = structure.ndof, structure.n_links
        self.coordinates = structure.coordinates()
        self.joint_indices = structure.joint_indices()
        self.motor_indices = structure.motor_indices()
        self.input_indices = structure.input_indices()
        self.coordinate_links = structure.coordinate_links()
        self.coordinate_families = structure.coordinate_families()
        self.parameter_names = parameter_names(structure)
        self._p = np.ascontiguousarray(parameter_values(robot, structure), dtype=float)
        self._p_ptr = ffi.from_buffer("double[]", self._p)
        self._accel = self.c_symbol("accel")
        self._accel_shapes = ((self.ndof,), (self.ndof,), (self.n_links,))
        self._local = threading.local()

    def c_symbol(self, name: str):
        """The C function (or constant) ``<prefix><name>`` of the extension, e.g. ``"accel"`` or
        ``"SIM_OK"``; the header in ``info.directory`` documents each."""
        return getattr(self.lib, self.c_prefix + name)

    def _ptr(self, array: np.ndarray):
        return self.ffi.from_buffer("double *", array)

    @property
    def parameters(self) -> np.ndarray:
        """Copy of the runtime parameter array (layout: ``parameter_names``)."""
        return self._p.copy()

    def with_parameters(self, robot: Robot) -> "Model":
        """The same compiled code with the physical parameters of ``robot`` (same structure).

        A TypeError if ``robot`` is not a Robot, a RobotDescriptionError if the mode solver cannot
        deliver its modes (:func:`flexarm.robot.check_modes`), as :func:`flexarm.build` does.
        """
        robot = require_robot(robot, "Model.with_parameters()")
        return Model(robot, self.structure, self.ffi, self.lib, self.c_prefix, self.info)

    def mass_matrix(self, x) -> np.ndarray:
        """Inertia matrix I(x), shape (ndof, ndof)."""
        x = _as_vector(x, self.ndof, "x")
        out = np.empty((self.ndof, self.ndof))
        self.c_symbol("mass_matrix")(self._ptr(x), self._p_ptr, self._ptr(out))
        return out

    def rhs(self, x, xd, tau) -> np.ndarray:
        """Right-hand side Re(x, xd, tau), shape (ndof,)."""
        x, xd = _as_vector(x, self.ndof, "x"), _as_vector(xd, self.ndof, "xd")
        tau = _as_vector(tau, self.n_links, "tau")
        out = np.empty(self.ndof)
        self.c_symbol("rhs")(self._ptr(x), self._ptr(xd), self._ptr(tau), self._p_ptr, self._ptr(out))
        return out

    def accel(self, x, xd, tau) -> np.ndarray:
        """Accelerations solving I(x) xdd = Re(x, xd, tau), shape (ndof,)."""
        if not self._exact_vectors(x, xd, tau):   # convert, or say which argument is wrong
            x, xd, tau = (_as_vector(x, self.ndof, "x"), _as_vector(xd, self.ndof, "xd"),
                          _as_vector(tau, self.n_links, "tau"))
        buffers = self._thread_buffers()
        try:
            buffers.load(x, xd, tau)
        except ValueError:   # a strided view: copy it first
            buffers.load(*(np.ascontiguousarray(a) for a in (x, xd, tau)))
        status = self._accel(buffers.x, buffers.xd, buffers.tau, self._p_ptr, buffers.out)
        if status:
            raise ModelEvaluationError(self._failure(status, x, xd, tau))
        return buffers.out_view.copy()

    def _exact_vectors(self, x, xd, tau) -> bool:
        """Whether the arguments are float64 arrays of the model's vector shapes (the fast path)."""
        try:
            return (x.dtype is _FLOAT64 and xd.dtype is _FLOAT64 and tau.dtype is _FLOAT64
                    and (x.shape, xd.shape, tau.shape) == self._accel_shapes)
        except AttributeError:   # not arrays
            return False

    def _thread_buffers(self) -> "_CallBuffers":
        """This thread's C buffers for :meth:`accel` (the C code runs without the GIL)."""
        try:
            return self._local.buffers
        except AttributeError:
            self._local.buffers = _CallBuffers(self.ffi, self.ndof, self.n_links)
            return self._local.buffers

    def accel_into(self, x: np.ndarray, xd: np.ndarray, tau: np.ndarray, out: np.ndarray) -> None:
        """Fast path of :meth:`accel`: contiguous float64 arrays of the right sizes, no checks."""
        pointer = self.ffi.from_buffer
        status = self._accel(pointer("double *", x), pointer("double *", xd), pointer("double *", tau),
                             self._p_ptr, pointer("double *", out))
        if status:
            raise ModelEvaluationError(self._failure(status, x, xd, tau))

    def _failure(self, status: int, x, xd, tau) -> str:
        """Why accel failed: its C status (a pivot, or ACCEL_NOT_FINITE), naming the non-finite inputs
        (an integrator's message adds the whole state)."""
        if status <= self.ndof:
            return self._not_positive_definite(status, x)
        names = [*self.coordinates, *(f"{c}_dot" for c in self.coordinates),
                 *(f"tau{j + 1}" for j in range(self.n_links))]
        bad = _non_finite(names, [*x, *xd, *tau])
        if bad:
            return f"the acceleration is not finite: {bad} (the inertia matrix is positive definite)"
        return ("the acceleration is not finite although x, xd and tau are (the inertia matrix is positive "
                "definite: the right-hand side overflowed)")

    def _not_positive_definite(self, pivot: int, x) -> str:
        bad = _non_finite(self.coordinates, x)
        return (f"inertia matrix not positive definite or not finite (pivot {pivot}, row "
                f"{self.coordinates[pivot - 1]})" + (f": {bad}" if bad else ""))

    def accel_batch(self, x, xd, tau, lanes: int = 1) -> np.ndarray:
        """Accelerations of N states in one C call; x, xd shape (N, ndof), tau shape (N, n_links).
        ``lanes`` 4 or 2: evaluated W states at once in SIMD lanes (``<prefix>w<W>_accel_batch``), the
        same values; 1: state by state.

        Raises ModelEvaluationError naming the first state that fails; no partial output."""
        check_lanes(lanes)
        x, xd = _as_rows(x, self.ndof, "x"), _as_rows(xd, self.ndof, "xd")
        tau = _as_rows(tau, self.n_links, "tau")
        if not len(x) == len(xd) == len(tau):
            raise ValueError(f"x, xd and tau must have the same number of rows, got {len(x)}, {len(xd)}, "
                             f"{len(tau)}")
        out = np.empty_like(x)
        failed = self.c_symbol("accel_batch" if lanes == 1 else f"w{lanes}_accel_batch")(len(x), self._ptr(x), self._ptr(xd), self._ptr(tau),
                                              self._p_ptr, self._ptr(out))
        if failed:
            row = failed - 1            # the batch says which state; its status tells why
            status = self._accel(self._ptr(x[row]), self._ptr(xd[row]), self._ptr(tau[row]), self._p_ptr,
                                 self._ptr(out[row]))
            reason = self._failure(status, x[row], xd[row], tau[row]) if status else \
                "accel_batch failed on it, accel of the state alone does not (an inconsistent extension)"
            raise ModelEvaluationError(f"state {row} of the batch: {reason}")
        return out

    @property
    def has_jacobians(self) -> bool:
        """Whether the analytic linearisation was generated (``flexarm.build(..., jacobians=True)``)."""
        return hasattr(self.lib, self.c_prefix + "linearize")

    def accel_jacobians(self, x, xd, tau, method="auto") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """d xdd/dx, d xdd/dxd (ndof, ndof) and d xdd/dtau (ndof, n_links) at one state.

        Parameters
        ----------
        x, xd : array-like, shape (ndof,)
        tau : array-like, shape (n_links,)
        method : {"auto", "analytic", "finite-difference"}
            "analytic": the generated C linearisation (a ``jacobians=True`` build); "finite-difference":
            central differences of the compiled accelerations, one batch call (:data:`FD_STEP`);
            "auto": analytic when the model has it, else finite differences.
        """
        if method not in LINEARIZE_METHODS:
            raise ValueError(f"method must be one of {', '.join(map(repr, LINEARIZE_METHODS))}, got {method!r}")
        x, xd = _as_vector(x, self.ndof, "x"), _as_vector(xd, self.ndof, "xd")
        tau = _as_vector(tau, self.n_links, "tau")
        if method == "finite-difference" or (method == "auto" and not self.has_jacobians):
            return self._difference_jacobians(x, xd, tau)
        if not self.has_jacobians:
            raise ModelEvaluationError(f"model {self.robot.name!r} was built without the linearisation: "
                                       "build it with flexarm.build(robot, jacobians=True) or gen-arm --jacobians, "
                                       "or use method='finite-difference'")
        dx, dxd = np.empty((self.ndof, self.ndof)), np.empty((self.ndof, self.ndof))
        dtau = np.empty((self.ndof, self.n_links))
        status = self.c_symbol("linearize")(self._ptr(x), self._ptr(xd), self._ptr(tau), self._p_ptr,
                                            self._ptr(dx), self._ptr(dxd), self._ptr(dtau))
        if status:
            raise ModelEvaluationError(self._not_positive_definite(status, x))
        return dx, dxd, dtau

    def _difference_jacobians(self, x, xd, tau):
        """Central differences of accel in x, xd and tau, all perturbed states in one batch call.

        The steps are those of :data:`FD_STEP`: truncation (step^2) and round-off (eps / step) both
        stay near 1e-9 relative (below 1e-8 in d xdd/dx of the paper's arm against the analytic build)."""
        n, m = self.ndof, self.n_links
        base = np.concatenate([x, xd, tau])
        steps = FD_STEP * (1.0 + np.abs(base))
        steps[:n] = self.difference_steps(x)
        rows = np.repeat(base[None], 2 * base.size, axis=0)
        columns = np.arange(base.size)
        rows[2 * columns, columns] += steps
        rows[2 * columns + 1, columns] -= steps
        out = self.accel_batch(rows[:, :n], rows[:, n:2 * n], rows[:, 2 * n:])
        jacobian = ((out[0::2] - out[1::2]) / (2.0 * steps[:, None])).T
        return jacobian[:, :n].copy(), jacobian[:, n:2 * n].copy(), jacobian[:, 2 * n:2 * n + m].copy()

    def difference_steps(self, x) -> np.ndarray:
        """The central-difference step of each coordinate at x (:data:`FD_STEP`, :data:`MODAL_SCALE`)."""
        scale = np.full(self.ndof, MODAL_SCALE)
        scale[list(self.joint_indices)] = 1.0
        return FD_STEP * (scale + np.abs(x))

    def linearize(self, x, xd, tau, method="auto") -> tuple[np.ndarray, np.ndarray]:
        """State-space matrices of y = [x, xd] about a state: dy/dt ~ A dy + B dtau.

        ``method`` as in :meth:`accel_jacobians` (finite differences on a model built without the
        analytic linearisation).

        Returns
        -------
        A : ndarray, shape (2 ndof, 2 ndof)
            ``[[0, 1], [d xdd/dx, d xdd/dxd]]``.
        B : ndarray, shape (2 ndof, n_links)
            ``[[0], [d xdd/dtau]]``.
        """
        dx, dxd, dtau = self.accel_jacobians(x, xd, tau, method)
        n = self.ndof
        a, b = np.zeros((2 * n, 2 * n)), np.zeros((2 * n, self.n_links))
        a[:n, n:] = np.eye(n)
        a[n:, :n], a[n:, n:], b[n:] = dx, dxd, dtau
        return a, b

    def equilibrium(self, tau=None, x_guess=None, *, locked_joints=False, xtol=1e-12,
                    max_iterations=50) -> np.ndarray:
        """A static equilibrium x: Re(x, 0, tau) = 0 under gravity and the constant torques ``tau``.

        Newton's method on the generalised forces of the compiled model (central differences of
        :meth:`rhs`), from ``x_guess`` (default: rest, zeros). With ``locked_joints`` the joint angles
        stay those of ``x_guess`` and only the modal rows are solved: the arm sagged at given joint
        angles (the joints then carry whatever torque holds them).

        Raises
        ------
        ModelEvaluationError
            If the tangent stiffness is singular (a free joint that nothing holds: no gravity about
            it) or Newton's method does not converge in ``max_iterations`` (no equilibrium near the
            guess, e.g. torques larger than gravity can balance).
        """
        tau = np.zeros(self.n_links) if tau is None else _as_vector(tau, self.n_links, "tau")
        x = np.zeros(self.ndof) if x_guess is None else _as_vector(x_guess, self.ndof, "x_guess").copy()
        free = np.ones(self.ndof, dtype=bool)
        if locked_joints:
            free[list(self.joint_indices)] = False
        unknowns = np.flatnonzero(free)
        if unknowns.size == 0:   # a rigid arm with its joints locked: nothing to solve
            return x
        for _ in range(max_iterations):
            residual, stiffness = self._static_forces(x, tau, unknowns)
            try:
                step = np.linalg.solve(stiffness, -residual)
            except np.linalg.LinAlgError:
                step = None
            if step is None or not np.all(np.isfinite(step)):
                raise ModelEvaluationError(self._singular_stiffness(stiffness, unknowns))
            x[unknowns] += step
            if np.max(np.abs(step)) <= xtol * (1.0 + np.max(np.abs(x[unknowns]))):
                return x
        raise ModelEvaluationError(
            f"equilibrium: Newton's method did not converge in {max_iterations} iterations (last step "
            f"{np.max(np.abs(step)):.3g}, largest generalised force {np.max(np.abs(residual)):.3g} at "
            f"{self.coordinates[unknowns[np.argmax(np.abs(residual))]]}): no equilibrium near x_guess "
            "for these torques and gravity")

    def _static_forces(self, x, tau, unknowns):
        """Re(x, 0, tau) on the rows ``unknowns`` and its derivative in those coordinates."""
        zero = np.zeros(self.ndof)
        residual = self.rhs(x, zero, tau)[unknowns]
        stiffness = np.empty((unknowns.size, unknowns.size))
        steps = self.difference_steps(x)
        for column, k in enumerate(unknowns):
            h = steps[k]
            up, down = x.copy(), x.copy()
            up[k] += h
            down[k] -= h
            stiffness[:, column] = (self.rhs(up, zero, tau) - self.rhs(down, zero, tau))[unknowns] / (2 * h)
        return residual, stiffness

    def _singular_stiffness(self, stiffness, unknowns) -> str:
        weak = unknowns[np.argmin(np.abs(stiffness).sum(axis=0))]
        return (f"equilibrium: the static stiffness is singular (coordinate {self.coordinates[weak]} has no "
                "restoring force, e.g. a free joint without gravity about its axis); give torques and "
                "gravity that hold it, or locked_joints=True")

    def inverse_dynamics(self, x, xd, xdd) -> np.ndarray:
        """Generalised forces I(x) xdd - Re(x, xd, 0): joint torques and modal residuals, shape (ndof,)."""
        x, xd = _as_vector(x, self.ndof, "x"), _as_vector(xd, self.ndof, "xd")
        xdd = _as_vector(xdd, self.ndof, "xdd")
        out = np.empty(self.ndof)
        self.c_symbol("inverse_dynamics")(self._ptr(x), self._ptr(xd), self._ptr(xdd), self._p_ptr,
                                          self._ptr(out))
        return out

    def energy(self, x, xd) -> tuple[float, float]:
        """(kinetic, potential) energy [J]: T = 1/2 xd^T I xd, V = gravity + strain."""
        x, xd = _as_vector(x, self.ndof, "x"), _as_vector(xd, self.ndof, "xd")
        out = np.empty(2)
        self.c_symbol("energy")(self._ptr(x), self._ptr(xd), self._p_ptr, self._ptr(out))
        return float(out[0]), float(out[1])

    def tip_positions(self, x) -> np.ndarray:
        """Base-frame position of each link's deformed tip, shape (n_links, 3)."""
        x = _as_vector(x, self.ndof, "x")
        out = np.empty((self.n_links, 3))
        self.c_symbol("tip_positions")(self._ptr(x), self._p_ptr, self._ptr(out))
        return out

    def frame_poses(self, x) -> np.ndarray:
        """Base-frame 4x4 pose of each link's tip frame (the last: the end effector), deformation
        included, shape (n_links, 4, 4) [m]; the rotation block is linear in the deflections, as in
        the dynamics (docs/model.md, "Kinematics outputs")."""
        x = _as_vector(x, self.ndof, "x")
        out = np.empty((self.n_links, 4, 4))
        self.c_symbol("frame_poses")(self._ptr(x), self._p_ptr, self._ptr(out))
        return out

    def frame_velocities(self, x, xd) -> np.ndarray:
        """Base-frame velocity of each tip frame: ``[:, 0]`` its origin's [m/s], ``[:, 1]`` its angular
        velocity [rad/s], shape (n_links, 2, 3)."""
        x, xd = _as_vector(x, self.ndof, "x"), _as_vector(xd, self.ndof, "xd")
        out = np.empty((self.n_links, 2, 3))
        self.c_symbol("frame_velocities")(self._ptr(x), self._ptr(xd), self._p_ptr, self._ptr(out))
        return out

    def ee_jacobian(self, x) -> np.ndarray:
        """End-effector Jacobian, shape (6, ndof): ``(v, omega) = J xd`` in the base frame, rows v
        [m per unit rate] then omega, columns every coordinate (joints, motor angles: zero, modes)."""
        x = _as_vector(x, self.ndof, "x")
        out = np.empty((6, self.ndof))
        self.c_symbol("ee_jacobian")(self._ptr(x), self._p_ptr, self._ptr(out))
        return out

    def tip_accelerations(self, x, xd, tau=None, *, xdd=None) -> np.ndarray:
        """What accelerometers at the tips of the links see, shape (n_links, 3, 3) [m/s^2]:
        ``[:, 0]`` the acceleration a (base frame), ``[:, 1]`` the specific force a - g (base frame),
        ``[:, 2]`` a - g in the tip frame (an accelerometer's reading).

        Give ``tau`` (the accelerations are then :meth:`accel`'s) or the accelerations ``xdd``
        (from a prescribed motion, a measurement, ...), not both.
        """
        x, xd, xdd = self._motion(x, xd, tau, xdd, "tip_accelerations")
        out = np.empty((self.n_links, 3, 3))
        self.c_symbol("tip_accelerations")(self._ptr(x), self._ptr(xd), self._ptr(xdd), self._p_ptr,
                                           self._ptr(out))
        return out

    def angular_accelerations(self, x, xd, tau=None, *, xdd=None) -> np.ndarray:
        """Base-frame angular acceleration of each tip frame, the rate of :meth:`frame_velocities`'
        omega, shape (n_links, 3) [rad/s^2]; ``tau`` or ``xdd`` as in :meth:`tip_accelerations`."""
        x, xd, xdd = self._motion(x, xd, tau, xdd, "angular_accelerations")
        out = np.empty((self.n_links, 3))
        self.c_symbol("angular_accelerations")(self._ptr(x), self._ptr(xd), self._ptr(xdd), self._p_ptr,
                                               self._ptr(out))
        return out

    def point_outputs(self, x, xd, record, tau=None, *, xdd=None) -> np.ndarray:
        """The kinematics of a point of a link, shape (8, 3): position [m], velocity [m/s],
        acceleration, specific force a - g (base frame), a - g in the sensor's axes [m/s^2], angular
        velocity (base frame), in the sensor's axes [rad/s], angular acceleration [rad/s^2].
        ``record``: :meth:`flexarm.kinematics.Accelerometer.record` of this model; ``tau`` or ``xdd``
        as in :meth:`tip_accelerations`."""
        x, xd, xdd = self._motion(x, xd, tau, xdd, "point_outputs")
        record = _as_vector(record, self.c_symbol("POINT_RECORD"), "record")
        out = np.empty((8, 3))
        self.c_symbol("point_outputs")(self._ptr(x), self._ptr(xd), self._ptr(xdd), self._p_ptr,
                                       self._ptr(record), self._ptr(out))
        return out

    def _motion(self, x, xd, tau, xdd, where):
        """Checked x, xd and the accelerations: xdd given, or accel's under tau (exactly one)."""
        x, xd = _as_vector(x, self.ndof, "x"), _as_vector(xd, self.ndof, "xd")
        if (tau is None) == (xdd is None):
            raise ValueError(f"{where} needs either tau or xdd (exactly one of them)")
        return x, xd, self.accel(x, xd, tau) if xdd is None else _as_vector(xdd, self.ndof, "xdd")

    def link_loads(self, x, xd, xdd) -> np.ndarray:
        """The loads on every link at (x, xd, xdd), each in its own frame i (docs/model.md, "Link
        loads"), shape (n_links, 6, 3):

        - ``[i, 0]`` the force [N] and ``[i, 1]`` the moment [N m] about link i's deformed tip that the
          outboard material (links i+1.., their motors, the payload, and the rotors of joints i+1..
          with their spin's rate of angular momentum, ``rotor_model`` "complete") exerts on the tip
          (zero on the last link, whose payload is its own tip mass); the lever arms in the tip
          frame, so that their virtual work on each mode's tip displacement and rotation is the
          mode's generalised force exactly;
        - ``[i, 2]`` the acceleration of frame i's origin minus gravity [m/s^2], ``[i, 3]`` frame i's
          angular velocity [rad/s], ``[i, 4]`` its angular acceleration [rad/s^2], ``[i, 5]`` the
          acceleration of the undeformed centre line per unit of eta, ``R^T R_ddot e_x`` [1/s^2]
          (the point eta accelerates by ``[i, 2] + eta [i, 5]`` plus gravity).

        The reduced rotor model's rotors turn with their joint only, so they add nothing to the loads
        of the links carrying them (docs/model.md, "Link loads").
        """
        x, xd, xdd = (_as_vector(v, self.ndof, name) for v, name in ((x, "x"), (xd, "xd"), (xdd, "xdd")))
        out = np.empty((self.n_links, 6, 3))
        self.c_symbol("link_loads")(self._ptr(x), self._ptr(xd), self._ptr(xdd), self._p_ptr, self._ptr(out))
        return out

    def __repr__(self) -> str:
        return (f"<flexarm.Model {self.robot.name!r}: {self.n_links} links, ndof {self.ndof} "
                f"({', '.join(self.coordinates)}), built in {self.info.directory}>")


def require_model(value, caller: str, duck: bool = False) -> "Model":
    """``value``, if it is a built :class:`Model` (with ``duck``: anything with its ``ndof`` and
    ``accel``, as the scipy integrator needs); else a TypeError naming ``caller`` (a Robot or a path
    given for the model used to fail later as an AttributeError about a missing attribute)."""
    if not (hasattr(value, "ndof") and hasattr(value, "accel") if duck else isinstance(value, Model)):
        raise TypeError(f"{caller} needs a built flexarm.Model (flexarm.build(robot) or flexarm.load(directory)), "
                        f"got a {type(value).__name__} ({str(value)[:40]!r})")
    return value
