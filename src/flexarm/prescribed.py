"""Prescribed joint motion: joints that follow a given trajectory while the rest of the arm is free.

A prescribed joint j follows ``q_j(t)``, ``qd_j(t)``, ``qdd_j(t)``; the other joints and every mode stay
free, driven by their torques. Partitioning the coordinates into free (f) and prescribed (p) ones, the
equations of motion ``I xdd = Re(x, xd, tau)`` give the free accelerations and the torques the
prescribed joints need (docs/model.md, "Prescribed joint motion"):

    I_ff xdd_f = Re_f - I_fp qdd_p,        tau_p = I_pf xdd_f + I_pp qdd_p - Re_p(tau_p = 0),

the second because a joint's torque enters only its own row of Re, with coefficient 1 (its friction
is in Re; a torque limit would make Re non-linear in tau, so a prescribed joint may not have one).
Nothing is inverted symbolically: the compiled integrator solves the first in C with the model's
L D L^T factorisation, the scipy integrator with numpy from the compiled I and Re.

Profiles (each a callable ``f(t) -> (q, qd, qdd)``, and runnable in C): :func:`spin_up` (Kane, Ryan &
Banerjee 1987), :func:`quintic_move` (rest to rest) and :func:`profile_table` (knots of q, qd, qdd,
joined by quintic Hermite pieces). Any other Python callable runs on the scipy integrator only.
"""
from __future__ import annotations

import math
import warnings
from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

from .integration import check_increasing, describe, real, real_array

SPIN_UP, PIECES = 0, 1
"""The kinds of built-in profile (the C constants PRESCRIBED_SPIN_UP and PRESCRIBED_PIECES)."""


class ProfileError(ValueError):
    """A prescribed joint's profile is not finite at a time."""


class Profile:
    """A joint trajectory that the compiled integrator can evaluate: ``profile(t) -> (q, qd, qdd)``
    [rad, rad/s, rad/s^2]; ``breaks`` are the times where a step must end (a formula changes)."""

    kind: int
    breaks: tuple[float, ...] = ()

    def __call__(self, t):
        raise NotImplementedError


@dataclass(frozen=True)
class SpinUp(Profile):
    """Kane, Ryan & Banerjee's spin-up: ``theta = (W/T) [t^2/2 + (T/2 pi)^2 (cos(2 pi t/T) - 1)]`` for
    t <= T, ``W (t - T/2)`` afterwards; the rate rises smoothly from 0 to W [rad/s] over T [s]."""

    omega: float
    ramp_time: float
    kind = SPIN_UP

    @property
    def breaks(self):
        return (self.ramp_time,)

    def __call__(self, t):
        w, T = self.omega, self.ramp_time
        if t >= T:
            return w * (t - T / 2.0), w, 0.0
        a = 2.0 * math.pi / T
        return (w / T * (0.5 * t * t + (math.cos(a * t) - 1.0) / (a * a)), w / T * (t - math.sin(a * t) / a),
                w / T * (1.0 - math.cos(a * t)))


class PiecewiseQuintic(Profile):
    """Polynomials of degree 5: ``q = sum_n coefficients[k, n] (t - breaks[k])^n`` on
    ``breaks[k] <= t < breaks[k+1]`` (the last piece from breaks[-1] on); evaluated by the Horner
    scheme of the C code."""

    kind = PIECES

    def __init__(self, breaks, coefficients):
        self.breaks = tuple(float(b) for b in breaks)
        self.coefficients = np.ascontiguousarray(coefficients, dtype=float)
        self._pieces = self.coefficients.tolist()

    def __call__(self, t):
        k = max(bisect_right(self.breaks, t) - 1, 0)
        s = t - self.breaks[k]
        a0, a1, a2, a3, a4, a5 = self._pieces[k]
        return (a0 + s * (a1 + s * (a2 + s * (a3 + s * (a4 + s * a5)))),
                a1 + s * (2.0 * a2 + s * (3.0 * a3 + s * (4.0 * a4 + s * 5.0 * a5))),
                2.0 * a2 + s * (6.0 * a3 + s * (12.0 * a4 + s * 20.0 * a5)))

    def __repr__(self):
        return f"PiecewiseQuintic({len(self.breaks)} pieces from t = {self.breaks[0]!r} s)"


def spin_up(omega, ramp_time):
    """The spin-up profile of Kane, Ryan & Banerjee (1987) to the rate `omega` [rad/s] (finite) over
    `ramp_time` [s] (> 0); :class:`SpinUp`."""
    omega = real(omega, "spin_up: omega", "a finite number", "rad/s", math.isfinite)
    ramp_time = real(ramp_time, "spin_up: ramp_time", "a positive finite number", "s",
                     lambda v: 0 < v < math.inf)
    return SpinUp(omega, ramp_time)


def quintic_move(q0, q1, duration, start=0.0):
    """Rest-to-rest ``q0 -> q1`` [rad] along ``10 s^3 - 15 s^4 + 6 s^5``, ``s = (t - start) / duration``,
    holding q0 before `start` [s] and q1 after ``start + duration``; a :class:`PiecewiseQuintic`."""
    q0, q1 = (real(v, f"quintic_move: {n}", "a finite number", "rad", math.isfinite)
              for v, n in ((q0, "q0"), (q1, "q1")))
    duration = real(duration, "quintic_move: duration", "a positive finite number", "s",
                    lambda v: 0 < v < math.inf)
    start = real(start, "quintic_move: start", "a finite number >= 0", "s", lambda v: 0 <= v < math.inf)
    delta = q1 - q0
    move = [q0, 0.0, 0.0, 10.0 * delta / duration ** 3, -15.0 * delta / duration ** 4,
            6.0 * delta / duration ** 5]
    hold0, hold1 = [q0, 0, 0, 0, 0, 0], [q1, 0, 0, 0, 0, 0]
    if start == 0.0:
        return PiecewiseQuintic((0.0, duration), [move, hold1])
    return PiecewiseQuintic((0.0, start, start + duration), [hold0, move, hold1])


def profile_table(times, q, qd, qdd):
    """A trajectory through knots: on each interval the quintic matching q, qd and qdd at both ends
    (so q, qd and qdd are continuous); after the last knot the motion goes on at its rate (so its qdd
    must be 0).

    Parameters
    ----------
    times : array-like, shape (N,)
        Knot times [s], finite, strictly increasing, the first 0.
    q, qd, qdd : array-like, shape (N,)
        Angle, rate and acceleration at the knots [rad, rad/s, rad/s^2], finite; qdd[-1] = 0.

    Returns
    -------
    PiecewiseQuintic
    """
    times = real_array(times, "profile_table: times", "numbers [s]")
    knots = [real_array(v, f"profile_table: {n}", "numbers") for v, n in ((q, "q"), (qd, "qd"), (qdd, "qdd"))]
    if times.ndim != 1 or times.size < 2 or any(v.shape != times.shape for v in knots):
        raise ValueError(f"profile_table: times, q, qd and qdd must have the same shape (N,), N >= 2, got "
                         f"{times.shape}, {', '.join(str(v.shape) for v in knots)}")
    for name, values in zip(("times", "q", "qd", "qdd"), [times, *knots]):
        if not np.isfinite(values).all():
            k = int(np.argmax(~np.isfinite(values)))
            raise ValueError(f"profile_table: {name} must be finite; {name}[{k}] = {values[k]}")
    check_increasing(times, "profile_table: times")
    if times[0] != 0.0:
        raise ValueError(f"profile_table: times must start at 0, got times[0] = {float(times[0])!r}")
    if knots[2][-1] != 0.0:
        raise ValueError(f"profile_table: qdd[-1] must be 0 (the motion goes on at the last rate), got "
                         f"{float(knots[2][-1])!r}")
    pieces = [_hermite_quintic(times[k + 1] - times[k], *(v[k] for v in knots), *(v[k + 1] for v in knots))
              for k in range(times.size - 1)]
    pieces.append([knots[0][-1], knots[1][-1], 0.0, 0.0, 0.0, 0.0])
    return PiecewiseQuintic(times, pieces)


def _hermite_quintic(h, q0, v0, a0, q1, v1, a1):
    """Coefficients (6,) in s = t - t0 of the quintic with q, qd, qdd = (q0, v0, a0) at s = 0 and
    (q1, v1, a1) at s = h."""
    c = [q0, v0, a0 / 2.0]
    m = np.array([[h ** 3, h ** 4, h ** 5], [3 * h ** 2, 4 * h ** 3, 5 * h ** 4], [6 * h, 12 * h ** 2, 20 * h ** 3]])
    rhs = [q1 - (c[0] + c[1] * h + c[2] * h * h), v1 - (c[1] + 2 * c[2] * h), a1 - 2 * c[2]]
    return c + list(np.linalg.solve(m, rhs))


# ---- the prescription of a run ---------------------------------------------------------------------

@dataclass(frozen=True)
class Prescription:
    """The checked prescribed joints of one run: 1-based joint numbers, their coordinates' indices in x
    and their profiles (in increasing joint order), and the free coordinates' indices."""

    joints: tuple[int, ...]
    indices: tuple[int, ...]
    profiles: tuple
    free: tuple[int, ...]

    def at(self, t):
        """(q, qd, qdd) of the prescribed joints at `t`, ndarray shape (3, n_prescribed)."""
        values = np.array([profile(t) for profile in self.profiles], dtype=float).T
        if not np.isfinite(values).all():
            k = int(np.argmax(~np.isfinite(values).all(axis=0)))
            raise ProfileError(f"prescribed: the profile of joint {self.joints[k]} is not finite at t = "
                               f"{float(t)!r} s: (q, qd, qdd) = {tuple(float(v) for v in values[:, k])}")
        return values

    @property
    def breaks(self):
        """Every profile's breaks (a Python callable has none), sorted."""
        return tuple(sorted({b for p in self.profiles for b in getattr(p, "breaks", ())}))

    def impose(self, t, y, ndof):
        """A copy of the state `y` (2 ndof,) with the prescribed joints' angles and rates at `t`, and
        their accelerations (n_prescribed,)."""
        q, qd, qdd = self.at(t)
        y = np.array(y, dtype=float)
        y[list(self.indices)] = q
        y[[ndof + i for i in self.indices]] = qd
        return y, qdd


def check_prescription(model, prescribed, torque, integrator):
    """The :class:`Prescription` of ``simulate(..., prescribed=...)``, or None for none.

    Raises
    ------
    TypeError, ValueError
        Naming the problem: not a dict, an unknown joint number, a profile that is not callable (or not a
        built-in one for the compiled integrator), an elastic or torque-limited prescribed joint, a torque
        table that gives a prescribed joint a torque, or a profile that is not finite at t = 0.
    """
    if prescribed is None or (isinstance(prescribed, dict) and not prescribed):
        return None
    if not isinstance(prescribed, dict):
        raise TypeError(f"prescribed must be a dict {{joint number: profile}}, got {describe(prescribed)}")
    n = model.n_links
    for joint, profile in prescribed.items():
        if isinstance(joint, bool) or not isinstance(joint, (int, np.integer)) or not 1 <= joint <= n:
            raise ValueError(f"prescribed: joint {joint!r} is unknown; the joints are numbered 1 to {n} "
                             f"(q1 .. q{n}, tau1 .. tau{n})")
        if integrator == "compiled" and not isinstance(profile, (SpinUp, PiecewiseQuintic)):
            raise TypeError(f"prescribed: joint {joint}: the compiled integrator runs the built-in profiles "
                            f"only (flexarm.prescribed.spin_up, quintic_move, profile_table), got "
                            f"{describe(profile)}; a Python callable needs integrator='scipy'")
        if not callable(profile):
            raise TypeError(f"prescribed: joint {joint}: the profile must be a callable t -> (q, qd, qdd), "
                            f"got {describe(profile)}")
        if model.input_indices[joint - 1] != model.joint_indices[joint - 1]:
            raise ValueError(f"prescribed: joint {joint} is elastic (its torque drives the motor angle "
                             f"m{joint}, not q{joint}); prescribing an elastic joint is not supported")
        if f"taumax{joint}" in tuple(getattr(model, "parameter_names", ())):
            raise ValueError(f"prescribed: joint {joint} has a torque limit (taumax{joint}); a prescribed "
                             f"joint takes whatever torque its motion needs, so it cannot have one")
    joints = tuple(sorted(int(j) for j in prescribed))
    indices = tuple(model.joint_indices[j - 1] for j in joints)
    free = tuple(i for i in range(model.ndof) if i not in indices)
    prescription = Prescription(joints, indices, tuple(prescribed[j] for j in joints), free)
    prescription.at(0.0)
    _check_no_torque(model, prescription, torque)
    return prescription


def check_start(model, prescription, y0, given, where=("x0", "xd0")):
    """Refuse an initial state that puts a prescribed joint off its profile at t = 0: the run starts
    the joint on its profile, so such an x0 or xd0 entry would be overwritten, not used. ``given`` says
    which of x0, xd0 the caller gave (a default start is rest, which the profile may leave);
    ``where`` names them in the message."""
    if prescription is None:
        return
    q, qd, _ = prescription.at(0.0)
    for name, supplied, offset, start in (("", given[0], 0, q), ("_dot", given[1], model.ndof, qd)):
        if not supplied:
            continue
        for joint, index, value in zip(prescription.joints, prescription.indices, start):
            entry = float(y0[offset + index])
            if not np.isclose(entry, value, rtol=1e-12, atol=1e-12):
                label = where[0] if offset == 0 else where[1]
                raise ValueError(f"prescribed: {label} gives q{joint}{name} = {entry!r}, but joint {joint}'s "
                                 f"profile starts at {float(value)!r}; a prescribed joint starts on its profile, "
                                 f"so give {label} that value there (or leave {label.split('[')[0]} out)")


def _check_no_torque(model, prescription, torque):
    """A prescribed joint's torque is an output: a torque input must give it 0 (a table at every knot,
    any other input at t = 0 and at every evaluation, :func:`torque_free`)."""
    values = getattr(torque, "values", None)
    if values is not None:
        columns = np.asarray(values)[:, [j - 1 for j in prescription.joints]]
        if np.any(columns != 0.0):
            joint = prescription.joints[int(np.argmax(np.any(columns != 0.0, axis=0)))]
            raise ValueError(f"prescribed: joint {joint} is prescribed and also has a torque (tau{joint} "
                             f"of the torque table is not zero); its torque is the output, give it 0")


def torque_free(prescription, tau):
    """Raise ProfileError (a ValueError) when a torque input gives a prescribed joint a torque (not 0)."""
    for j in prescription.joints:
        if tau[j - 1] != 0.0:
            raise ProfileError(f"prescribed: joint {j} is prescribed and also has a torque (tau{j} = "
                               f"{float(tau[j - 1])!r}); its torque is the output, give it 0")


def constrained_accel(model, prescription, t, y, tau):
    """Accelerations and the prescribed joints' torques at time `t`, with numpy from the compiled I, Re.

    Parameters
    ----------
    model : Model
    prescription : Prescription
    t : float
    y : ndarray, shape (2 ndof,)
        The state; its prescribed entries are replaced by the profiles' values at t.
    tau : ndarray, shape (n_links,)
        The torques, 0 at the prescribed joints.

    Returns
    -------
    xdd : ndarray, shape (ndof,)
    tau_p : ndarray, shape (n_prescribed,)
        [N m]
    y : ndarray, shape (2 ndof,)
        The state with the profiles' values.
    """
    n = model.ndof
    y, qdd = prescription.impose(t, y, n)
    x, xd = y[:n], y[n:]
    inertia, re = model.mass_matrix(x), model.rhs(x, xd, tau)
    f, p = list(prescription.free), list(prescription.indices)
    xdd = np.empty(n)
    xdd[p] = qdd
    xdd[f] = np.linalg.solve(inertia[np.ix_(f, f)], re[f] - inertia[np.ix_(f, p)] @ qdd)
    return xdd, inertia[p] @ xdd - re[p], y


# ---- rotation faster than the bending modes -----------------------------------------------------------

def first_bending_frequency(robot, link):
    """The lowest clamped bending frequency [rad/s] of the y and z modes link `link` (0-based) has, or
    None for a link without bending modes."""
    from .modal_integrals import shape_link
    from .modes import link_modes
    shaped = shape_link(robot, link)
    omegas = [link_modes(shaped, family, 1)[0].omega for family in ("y", "z")
              if getattr(robot.links[link].modes, family) > 0]
    return min(omegas) if omegas else None


def spin_rate_warning(model, joint_rates, robot=None):
    """The warning text when a joint turns faster than the first clamped bending frequency of a link it
    carries and the model has no geometric stiffening (its linear deformation field softens with the
    square of the rate and has no centrifugal stiffening, so such a run diverges); else None.

    Parameters
    ----------
    model : Model
    joint_rates : array-like, shape (n_links,)
        The largest |qd| of each joint over the run [rad/s].
    robot : Robot, optional
        The run's robot (a run of a batch); the model's by default.
    """
    robot = robot if robot is not None else getattr(model, "robot", None)
    if robot is None or getattr(robot, "geometric_stiffening", False):
        return None
    omegas = [first_bending_frequency(robot, link) for link in range(model.n_links)]
    for j, rate in enumerate(joint_rates):
        for link in range(j, model.n_links):
            omega = omegas[link]
            if omega is not None and rate > omega:
                return (f"joint {j + 1} turns at up to {rate:.4g} rad/s, faster than the first clamped bending "
                        f"frequency of link {link + 1} ({omega:.4g} rad/s): without geometric stiffening the "
                        f"model softens with the square of the rate and has no centrifugal stiffening, so the "
                        f"deflection diverges; build the robot with geometric_stiffening=True")
    return None


def sampled_spin_rate_warning(model, qd, joints=None, robot=None):
    """:func:`spin_rate_warning` of the sampled joint rates `qd` (N, n_links) of `joints` (1-based;
    None: every joint) of a run of `robot` (default: the model's); None for no samples."""
    if len(qd) == 0:
        return None
    rates = np.max(np.abs(qd), axis=0)
    if joints is not None:
        rates = np.where(np.isin(np.arange(1, len(rates) + 1), joints), rates, 0.0)
    return spin_rate_warning(model, rates, robot)


def warn_spin_rate(model, qd, joints=None):
    """Warn (RuntimeWarning) when the sampled joint rates `qd` (N, n_links) of `joints` (1-based; None:
    every joint) exceed a link's first bending frequency without stiffening (:func:`spin_rate_warning`)."""
    message = sampled_spin_rate_warning(model, qd, joints)
    if message:
        warnings.warn(message, RuntimeWarning, stacklevel=4)


# ---- linearisation about a steady spin --------------------------------------------------------------

def constant_rate(rate, q0=0.0):
    """The joint turning at `rate` [rad/s] from `q0` [rad] at t = 0: a one-piece
    :class:`PiecewiseQuintic`."""
    rate = real(rate, "constant_rate: rate", "a finite number", "rad/s", math.isfinite)
    q0 = real(q0, "constant_rate: q0", "a finite number", "rad", math.isfinite)
    return PiecewiseQuintic((0.0,), [[q0, rate, 0.0, 0.0, 0.0, 0.0]])


@dataclass(frozen=True)
class SteadySpin:
    """The linearisation of the free coordinates about a steady spin (:func:`steady_spin_linearization`).

    Attributes
    ----------
    a : ndarray, shape (2 m, 2 m)
        d/dt [dx_f, dxd_f] = a [dx_f, dxd_f], m free coordinates.
    coordinates, families : tuple of str
        The free coordinates' names and families ("joint", "y", "z", ...).
    x : ndarray, shape (ndof,)
        The steady state's coordinates: the modes at their centrifugal static deflection.
    """

    a: np.ndarray
    coordinates: tuple[str, ...]
    families: tuple[str, ...]
    x: np.ndarray

    def frequencies(self):
        """The natural frequencies [rad/s] (the positive imaginary parts of the eigenvalues, ascending)
        with each one's dominant family: list of (omega, family)."""
        values, vectors = np.linalg.eig(self.a)
        m = len(self.coordinates)
        found = []
        for value, vector in zip(values, vectors.T):
            if value.imag > 0:
                weights = np.abs(vector[:m])
                found.append((float(value.imag), self.families[int(np.argmax(weights))]))
        return sorted(found)


def steady_spin_linearization(model, joint, rate, *, tolerance=1e-12, max_iterations=30):
    """Linearise the free coordinates about joint `joint` (1-based) spinning steadily at `rate` [rad/s].

    The steady state holds every free coordinate still where its acceleration vanishes (the modes at
    their centrifugal static deflection, found by Newton's method from rest); the linearisation is by
    central differences of the partitioned accelerations (:func:`constrained_accel`), the prescribed
    joint's coordinate removed. Meaningful where the dynamics do not depend on the joint's angle (no
    gravity across its axis).

    Returns
    -------
    SteadySpin

    Raises
    ------
    ValueError
        When Newton's method does not converge to `tolerance` (relative) in `max_iterations`.
    """
    prescription = check_prescription(model, {joint: constant_rate(rate)}, None, "scipy")
    n, free = model.ndof, list(prescription.free)
    tau = np.zeros(model.n_links)

    def accelerations(z):           # z = [x_f, xd_f] -> xdd_f
        y = np.zeros(2 * n)
        y[free], y[[n + i for i in free]] = z[:len(free)], z[len(free):]
        return constrained_accel(model, prescription, 0.0, y, tau)[0][free]

    z = np.zeros(2 * len(free))
    for _ in range(max_iterations):
        jacobian = _central_differences(accelerations, z)
        step = np.linalg.solve(jacobian[:, :len(free)], -accelerations(z))
        z[:len(free)] += step
        if np.abs(step).max() <= tolerance * max(1.0, np.abs(z).max()):
            break
    else:
        raise ValueError(f"steady_spin_linearization: no steady state found at rate {rate!r} rad/s in "
                         f"{max_iterations} Newton steps")
    m = len(free)
    a = np.zeros((2 * m, 2 * m))
    a[:m, m:] = np.eye(m)
    a[m:] = _central_differences(accelerations, z)
    x = np.zeros(n)
    x[free] = z[:m]
    x[list(prescription.indices)] = 0.0
    names = tuple(model.coordinates[i] for i in free)
    families = tuple(model.coordinate_families[i] for i in free)
    return SteadySpin(a, names, families, x)


def _central_differences(function, z, relative=1e-6):
    """d function / dz by central differences, step relative * max(1, |z_j|)."""
    columns = []
    for j in range(len(z)):
        h = relative * max(1.0, abs(z[j]))
        e = np.zeros_like(z)
        e[j] = h
        columns.append((function(z + e) - function(z - e)) / (2.0 * h))
    return np.array(columns).T
