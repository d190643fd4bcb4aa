"""Assumed modes of one link: the second stage of the pipeline (stage "modes").

In: a :class:`~flexarm.robot.Link` (its section, length, tip mass and tip rotary inertia, theory).
Out: a tuple of immutable :class:`Mode` values, the natural modes of the link clamped at eta = 0 and
carrying its tip mass M and tip rotary inertia J_tip at eta = l (docs/model.md, "Mode shapes").
Every mode is normalised to a tip value of +1 (W(l) = 1, Phi(l) = 1, U(l) = 1).

Eigenproblems (w the natural frequency, each tip condition is the natural boundary condition of the
energy  T = ½∫rhoA W² + ½∫rhoI Psi² + ½M W(l)² + ½J Psi(l)²,  V = ½∫EI Psi'² + ½∫kGA (W' - Psi)²):

- Timoshenko bending: ``kGA (W'' - Psi') + rhoA w² W = 0``, ``EI Psi'' + kGA (W' - Psi) + rhoI w² Psi = 0``,
  ``W(0) = Psi(0) = 0``, ``EI Psi'(l) = J w² Psi(l)``, ``kGA (W'(l) - Psi(l)) = M w² W(l)``.
- Euler-Bernoulli bending (Psi = W'; rotary inertia per length is not part of this eigenproblem):
  ``EI W'''' = rhoA w² W``, ``W(0) = W'(0) = 0``, ``EI W''(l) = J w² W'(l)``, ``EI W'''(l) = -M w² W(l)``
  (the signs are those of the energy; they give the classical 1 + cos cosh + mu b (cos sinh - sin cosh) = 0).
- torsion: ``GJ Phi'' + rhoIp w² Phi = 0``, ``Phi(0) = 0``, ``GJ Phi'(l) = J_xx w² Phi(l)``.
- axial: ``EA U'' + rhoA w² U = 0``, ``U(0) = 0``, ``EA U'(l) = M w² U(l)``.

Family y uses EI_z, kGA_y, rotary_inertia[2] (J_zz) and tip_inertia[2]; family z uses EI_y, kGA_z,
rotary_inertia[1] and tip_inertia[1]; torsion uses GJ, rotary_inertia[0] and tip_inertia[0].

Bending solution.  Each of the two roots s² = sigma of
``s⁴ + w²(rhoI/EI + rhoA/kGA) s² - (rhoA w²/EI)(1 - rhoI w²/kGA) = 0`` (Euler-Bernoulli: sigma = ∓beta²)
contributes a *branch*: two basis functions W_i with "consistent antiderivatives" I_i, such that
``W' = sigma I``, ``W'' = sigma W``, ``Psi = (sigma + r) I``, ``Psi' = (sigma + r) W`` with
``r = rhoA w²/kGA`` (Euler-Bernoulli: r = 0, so Psi = W').  Two bases are used, both bounded on [0, l]:

- ``"entire"``: ``W = (c, sigma S)``, ``I = (S, c)`` with ``c = cosh(sqrt(sigma) x)`` and
  ``S = sinh(sqrt(sigma) x)/sqrt(sigma)`` (cos and sin/sqrt(-sigma) for sigma < 0; 1 and x at sigma = 0).
  Used for the a-branch (sigma = -a²) always and for the b-branch when sigma l² <= 1, which covers the
  Timoshenko cut-off rhoI w² = kGA (b = 0) and the second spectrum above it (sigma < 0: the b-branch is
  trigonometric).
- ``"exponential"``: ``W = (exp(-b x), exp(-b (l - x)))``, ``I = W * (-1/b, 1/b)`` for sigma = b² > 1/l²:
  no overflow and no cancellation of sinh against cosh at high modes.

The natural frequencies are the zeros of the determinant of the 4x4 boundary matrix, rows and columns
equilibrated by their largest entries (positive, continuous factors; the change of basis at sigma l² = 1
has a positive determinant, so the sign of this frequency function is continuous).  It is scanned
upward from a Dunkerley lower bound of the first frequency, with steps of at most pi/32 in the phase
l (a + Re sqrt(-sigma_b)), and every sign change is refined by Brent's method.  The mode is the null
vector (SVD) of the boundary matrix at the root.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from numbers import Integral

import numpy as np
from scipy.optimize import brentq

from .robot import FAMILIES, Link

MAX_MODES = 40
"""Largest number of modes of one family that :func:`link_modes` delivers (see ModeError)."""

_PHASE_STEP = math.pi / 32    # largest step of the scan in the phase l (a + Re b')
_EPS = np.finfo(float).eps
_BENDING = {"y": ("EI_z", "kGA_y", 2), "z": ("EI_y", "kGA_z", 1)}


class ModeError(ValueError):
    """The requested modes cannot be delivered (bad request, bad section data, or beyond MAX_MODES)."""


@dataclass(frozen=True)
class Branch:
    """One root s² = sigma of a bending mode's characteristic equation and its two amplitudes.

    ``kind`` is ``"entire"`` or ``"exponential"`` (module docstring); ``psi_factor`` is sigma + r,
    computed without cancellation; ``amplitudes`` multiply the two basis functions.
    """

    kind: str
    sigma: float
    psi_factor: float
    length: float
    amplitudes: tuple[float, float] = (1.0, 0.0)

    def fields(self, eta, r):
        """W, W', W'', Psi, Psi' of this branch at eta (r = rhoA w²/kGA, 0 for Euler-Bernoulli).

        Parameters
        ----------
        eta : float or ndarray
        r : float

        Returns
        -------
        tuple of 5 ndarray, each of eta's shape
        """
        (I1, I2), (W1, W2) = _basis(self, np.asarray(eta, dtype=float), np)
        A1, A2 = self.amplitudes
        i, w = A1 * I1 + A2 * I2, A1 * W1 + A2 * W2
        s, p = self.sigma, self.psi_factor
        return w, s * i, s * w, p * i, p * w

    def slope(self, eta):
        """W' = sigma I of this branch at eta, alone: the second of :meth:`fields`, bit for bit, at
        half its cost (the shortening integrals evaluate it on a square grid of points)."""
        (I1, I2), _ = _basis(self, np.asarray(eta, dtype=float), np)
        A1, A2 = self.amplitudes
        return self.sigma * (A1 * I1 + A2 * I2)


def _basis(branch, x, xp):
    """The branch's two basis functions W and their consistent antiderivatives I at x.

    ``xp`` is ``math`` (scalar x, for the boundary matrix) or ``numpy`` (arrays).
    Returns ((I1, I2), (W1, W2)); W' = sigma I (module docstring).
    """
    if branch.kind == "exponential":
        b = math.sqrt(branch.sigma)
        W = (xp.exp(-b * x), xp.exp(-b * (branch.length - x)))
        return (-W[0] / b, W[1] / b), W
    if branch.sigma == 0.0:
        return (x, 1.0 + 0.0 * x), (1.0 + 0.0 * x, 0.0 * x)
    b = math.sqrt(abs(branch.sigma))
    c, S = ((xp.cosh(b * x), xp.sinh(b * x) / b) if branch.sigma > 0
            else (xp.cos(b * x), xp.sin(b * x) / b))
    return (S, c), (c, branch.sigma * S)


@dataclass(frozen=True)
class Mode:
    """One natural mode of a link, normalised to tip value +1.

    ``coefficients`` by family:

    - y, z (Timoshenko): ``C1..C4, a, b, la, lb`` of docs/model.md's form
      ``W = C1 sin(a x) + C2 cos(a x) + C3 sinh(b x) + C4 cosh(b x)``,
      ``Psi = la (C1 cos(a x) - C2 sin(a x)) + lb (C3 cosh(b x) + C4 sinh(b x))``;
      ``b_branch`` is ``"hyperbolic"`` below the cut-off and ``"trigonometric"`` above it, where
      sinh, cosh become sin, cos, ``b = sqrt(-sigma_b)``, ``lb = b - r/b`` and the b-part of Psi is
      ``lb (C3 cos(b x) - C4 sin(b x))``; at b = 0 exactly C3 and lb are nan.  ``r`` = rhoA w²/kGA.
      C1..C4 are for reading (at high modes sinh and cosh cancel in this form); the shape is evaluated from
      ``branches`` (a tuple of two :class:`Branch`, the a- and the b-branch).
    - y, z (Euler-Bernoulli): ``C1..C4, beta`` (the same form with a = b = beta), ``r`` = 0, ``branches``.
    - torsion, axial: ``k`` (wave number [1/m]) and ``A``: ``Phi = A sin(k x)``, ``U = A sin(k x)``.
    """

    family: str
    number: int
    omega: float
    coefficients: dict

    def displacement(self, eta):
        """W (bending), U (axial), 0 (torsion); ndarray of eta's shape."""
        return self.fields(eta)[0]

    def displacement_d(self, eta):
        """First derivative of :meth:`displacement` with respect to eta."""
        if self.family in _BENDING:
            first, second = (branch.slope(eta) for branch in self.coefficients["branches"])
            return first + second
        return self.fields(eta)[1]

    def displacement_dd(self, eta):
        """Second derivative of :meth:`displacement` (Euler-Bernoulli: W'' = rotation_d)."""
        return self.fields(eta)[2]

    def rotation(self, eta):
        """Psi (Timoshenko), W' (Euler-Bernoulli), Phi (torsion), 0 (axial)."""
        return self.fields(eta)[3]

    def rotation_d(self, eta):
        """First derivative of :meth:`rotation` with respect to eta."""
        return self.fields(eta)[4]

    @property
    def wavenumber(self) -> float:
        """Largest spatial wave number or decay rate of the shape [1/m] (sizes quadratures)."""
        if "branches" in self.coefficients:
            return max(math.sqrt(abs(b.sigma)) for b in self.coefficients["branches"])
        return self.coefficients["k"]

    def fields(self, eta):
        """(displacement, its two derivatives, rotation, its derivative) at eta: all five from one
        evaluation of the shape (what the methods above pick from)."""
        x = np.asarray(eta, dtype=float)
        c = self.coefficients
        if self.family in _BENDING:
            parts = [b.fields(x, c["r"]) for b in c["branches"]]
            return tuple(p + q for p, q in zip(*parts))
        k, A = c["k"], c["A"]
        u, du, ddu = A * np.sin(k * x), A * k * np.cos(k * x), -k * k * A * np.sin(k * x)
        zero = np.zeros_like(x)
        if self.family == "axial":
            return u, du, ddu, zero, zero
        return zero, zero, zero, u, du


def link_modes(link: Link, family: str, count: int) -> tuple[Mode, ...]:
    """The first ``count`` modes of one family of a link, in ascending frequency.

    Cached by the link's undamped copy (:func:`_undamped`; frozen, hashable): checking a robot and
    computing its parameters ask the solver for the same modes, and the runs of a sweep that vary
    only a link's damping share them.

    Parameters
    ----------
    link : Link
    family : {"y", "z", "torsion", "axial"}
    count : int, 0 <= count <= MAX_MODES

    Returns
    -------
    tuple of Mode, length count

    Raises
    ------
    ModeError
        Unknown family, count not an integer in [0, MAX_MODES], torsion modes of a section without
        polar rotary inertia (``rotary_inertia[0] = 0``), or no solution found. (The Link has
        checked its own values when it was made: positive length and stiffnesses, and so on.)
    """
    return _solved_modes(_undamped(link), family, count)


def _undamped(link: Link) -> Link:
    """`link` without its damping (Kelvin-Voigt, air, modal ratios, Rayleigh), which the undamped
    clamped modes do not depend on: the key of the mode cache."""
    return replace(link, kelvin_voigt=0.0, air_damping=0.0, damping_ratios=None, rayleigh=(0.0, 0.0))


@lru_cache(maxsize=1024)
def _solved_modes(link, family, count):
    """:func:`link_modes` of an undamped link, solved once per process."""
    _check_request(link, family, count)
    if count == 0:
        return ()
    if family in _BENDING:
        return _bending_modes(link, family, count)
    return _rod_modes(link, family, count)


def all_link_modes(link: Link) -> tuple[Mode, ...]:
    """Every mode of a link, family by family in FAMILIES order (``link.modes``), each ascending."""
    return tuple(m for family, count in link.modes.items() for m in link_modes(link, family, count))


# ---------------------------------------------------------------- validation

def _check_request(link, family, count):
    if family not in FAMILIES:
        raise ModeError(f"unknown mode family {family!r}; expected one of {FAMILIES}")
    if isinstance(count, bool) or not isinstance(count, Integral) or count < 0:
        raise ModeError(f"family {family}: the mode count must be a non-negative integer, "
                        f"got {count!r}")
    if count > MAX_MODES:
        raise ModeError(
            f"link of length {link.length!r} m, family {family}: {count} modes requested, at most "
            f"{MAX_MODES} can be delivered because the solver's accuracy (orthogonality to 1e-10, "
            f"modal integrals to 1e-12) is verified only up to {MAX_MODES} modes per family")


# ---------------------------------------------------------------- bending

@dataclass(frozen=True)
class _Beam:
    """Coefficients of one bending eigenproblem (kGA is inf for Euler-Bernoulli)."""

    l: float
    EI: float
    kGA: float
    rhoA: float
    rhoI: float
    M: float
    J: float


def _bending_beam(link, family):
    EI_name, kGA_name, axis = _BENDING[family]
    s = link.section
    timoshenko = link.theory == "timoshenko"
    return _Beam(l=link.length, EI=getattr(s, EI_name),
                 kGA=getattr(s, kGA_name) if timoshenko else math.inf, rhoA=s.mass_per_length,
                 rhoI=s.rotary_inertia[axis] if timoshenko else 0.0, M=link.tip_mass,
                 J=link.tip_inertia[axis])


def _roots(beam, w):
    """(sigma_a, sigma_a + r), (sigma_b, sigma_b + r) and r at frequency w, without cancellation."""
    g = 4.0 * beam.rhoA * w * w / beam.EI
    if math.isinf(beam.kGA):
        beta2 = math.sqrt(g) / 2.0
        return (-beta2, -beta2), (beta2, beta2), 0.0
    r = beam.rhoA * w * w / beam.kGA
    x = r - beam.rhoI * w * w / beam.EI
    D = math.hypot(x, math.sqrt(g))
    a2_minus_r, sb_plus_r = ((g / (2 * (D + x)), (D + x) / 2) if x >= 0
                             else ((D - x) / 2, g / (2 * (D - x))))
    a2 = r + a2_minus_r
    sigma_b = 0.25 * g * (1.0 - beam.rhoI * w * w / beam.kGA) / a2
    return (-a2, -a2_minus_r), (sigma_b, sb_plus_r), r


def _branches(beam, w):
    """The a- and b-branch (unit amplitudes) at frequency w, and r."""
    (sa, pa), (sb, pb), r = _roots(beam, w)
    kind = "exponential" if sb * beam.l ** 2 > 1.0 else "entire"
    return (Branch("entire", sa, pa, beam.l), Branch(kind, sb, pb, beam.l)), r


def _phase(beam, w):
    """l (a + Re sqrt(-sigma_b)): increases by about pi from one root to the next."""
    (sa, _), (sb, _), _ = _roots(beam, w)
    return beam.l * (math.sqrt(-sa) + math.sqrt(max(-sb, 0.0)))


def _boundary_matrix(beam, w, branches):
    """Rows W(0), Psi(0), EI Psi'(l) - J w² Psi(l), -(kGA (W' - Psi)(l) - M w² W(l))/w²; shape (4, 4)."""
    B = np.empty((4, 4))
    for j, br in enumerate(branches):
        (I0, W0), (Il, Wl), p = _basis(br, 0.0, math), _basis(br, beam.l, math), br.psi_factor
        for i in range(2):
            B[:, 2 * j + i] = (W0[i], p * I0[i], p * (beam.EI * Wl[i] - beam.J * w * w * Il[i]),
                               beam.rhoA * Il[i] + beam.M * Wl[i])
    return B


def _equilibrated(B):
    """B scaled by its rows' and then its columns' largest entries; returns (scaled, column scales)."""
    B = B / np.abs(B).max(axis=1, keepdims=True)
    cs = np.abs(B).max(axis=0)
    return B / cs, cs


def _frequency_function(beam, w):
    branches, _ = _branches(beam, w)
    return np.linalg.det(_equilibrated(_boundary_matrix(beam, w, branches))[0])


def _dunkerley(beam):
    """Dunkerley's lower bound 1/sqrt(trace(flexibility * mass)) of the first frequency."""
    l, EI, kGA = beam.l, beam.EI, beam.kGA
    trace = (beam.rhoA * (l ** 4 / (12 * EI) + l ** 2 / (2 * kGA)) + beam.rhoI * l ** 2 / (2 * EI)
             + beam.M * (l ** 3 / (3 * EI) + l / kGA) + beam.J * l / EI)
    return 1.0 / math.sqrt(trace)


def _scan(f, phase, w, count):
    """The first ``count`` sign changes of f above w, each bracketed and refined with brentq."""
    roots, sign, theta, dw = [], np.sign(f(w)), phase(w), 0.01 * w
    theta_max = theta + 2 * math.pi * (count + 10)
    while len(roots) < count:
        w1 = w + dw
        theta1 = phase(w1)
        if theta1 - theta > _PHASE_STEP:
            dw *= 0.5
            continue
        sign1 = np.sign(f(w1))
        if sign1 == 0.0:
            roots.append(w1)
            sign1 = -sign
        elif sign1 != sign:
            roots.append(brentq(f, w, w1, xtol=1e-300, rtol=4 * _EPS, maxiter=400))
        if theta1 > theta_max:
            raise ModeError(f"root scan found only {len(roots)} of {count} frequencies")
        dw = dw * 1.5 if theta1 - theta < 0.5 * _PHASE_STEP else dw
        w, sign, theta = w1, sign1, theta1
    return roots


def _bending_modes(link, family, count):
    beam = _bending_beam(link, family)
    omegas = _scan(lambda w: _frequency_function(beam, w), lambda w: _phase(beam, w),
                   0.9 * _dunkerley(beam), count)
    return tuple(_bending_mode(family, n, w, beam) for n, w in enumerate(omegas, start=1))


def _bending_mode(family, number, w, beam):
    """The tip-normalised mode at the root w: null vector of the boundary matrix."""
    branches, r = _branches(beam, w)
    B, cs = _equilibrated(_boundary_matrix(beam, w, branches))
    _, s, vh = np.linalg.svd(B)
    if s[2] < 1e-8 * s[0]:
        raise ModeError(f"family {family}: frequency {w!r} rad/s is a double eigenvalue; "
                        f"its mode shapes are not unique")
    shape = _with_amplitudes(branches, vh[-1] / cs)
    eta = np.linspace(0.0, beam.l, 257)
    W = sum(b.fields(eta, r)[0] for b in shape)
    if abs(W[-1]) < 1e-8 * np.abs(W).max():
        raise ModeError(f"family {family}: mode {number} has a node at the tip and cannot be "
                        f"normalised to a tip deflection of 1")
    shape = _with_amplitudes(shape, np.concatenate([b.amplitudes for b in shape]) / W[-1])
    return Mode(family, number, w, _bending_coefficients(shape, r, beam))


def _with_amplitudes(branches, amplitudes):
    """Copies of the two branches carrying amplitudes[0:2] and amplitudes[2:4]."""
    return tuple(Branch(b.kind, b.sigma, b.psi_factor, b.length,
                        (float(amplitudes[2 * i]), float(amplitudes[2 * i + 1])))
                 for i, b in enumerate(branches))


def _bending_coefficients(shape, r, beam):
    """docs/model.md's C1..C4, a, b, la, lb (Euler-Bernoulli: C1..C4, beta) and the branches."""
    a_branch, b_branch = shape
    a = math.sqrt(-a_branch.sigma)
    A1, A2 = a_branch.amplitudes
    C3, C4, b, lb = _b_part(b_branch, beam.l)
    c = {"C1": -a * A2, "C2": A1, "C3": C3, "C4": C4}
    if math.isinf(beam.kGA):
        return {**c, "beta": a, "r": 0.0, "branches": shape}
    return {**c, "a": a, "b": b, "la": -a_branch.psi_factor / a, "lb": lb,
            "b_branch": "hyperbolic" if b_branch.sigma > 0 else "trigonometric",
            "r": r, "branches": shape}


def _b_part(branch, l):
    """C3, C4, b, lb of the b-branch in docs/model.md's form."""
    B1, B2 = branch.amplitudes
    b = math.sqrt(abs(branch.sigma))
    if branch.kind == "exponential":
        tail = B2 * math.exp(-b * l)
        return tail - B1, tail + B1, b, branch.psi_factor / b
    if branch.sigma > 0:
        return b * B2, B1, b, branch.psi_factor / b
    if branch.sigma < 0:
        return -b * B2, B1, b, -branch.psi_factor / b
    return math.nan, B1, 0.0, math.nan


# ---------------------------------------------------------------- torsion and axial

def _rod_modes(link, family, count):
    """Closed-form modes A sin(k x); k l = x_n solves cos x = mu x sin x, mu = tip / (density l)."""
    s = link.section
    if family == "torsion":
        stiffness, density, tip = s.GJ, s.rotary_inertia[0], link.tip_inertia[0]
        if density == 0.0:
            raise ModeError("link.section.rotary_inertia[0] must be > 0 for torsion modes, got 0.0")
    else:
        stiffness, density, tip = s.EA, s.mass_per_length, link.tip_mass
    l = link.length
    speed = math.sqrt(stiffness / density)
    modes = []
    for n in range(1, count + 1):
        k = _rod_root(n, tip / (density * l)) / l
        modes.append(Mode(family, n, speed * k, {"k": k, "A": 1.0 / math.sin(k * l)}))
    return tuple(modes)


def _rod_root(n, mu):
    """The n-th positive root of cos x = mu x sin x, in ((n - 1) pi, (n - 1/2) pi]."""
    lo, hi = (n - 1) * math.pi, (n - 0.5) * math.pi
    if mu == 0.0:
        return hi
    return brentq(lambda x: x - lo - math.atan2(1.0, mu * x), lo, hi, xtol=1e-300, rtol=4 * _EPS)
