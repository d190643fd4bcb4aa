"""Inverse dynamics by a recursion over the frames' accelerations: derivation -> r = I(x) xdd - Re.

A branch of the pipeline's "symbolic derivation" stage, for the linearisation (:mod:`.jacobian`). In
comes a :class:`~.derivation.Derivation` of :func:`.derivation.derive` (its named matrices are read
through ``derivation.recursion``); out comes a :class:`~.derivation.Derivation` over
:class:`ResidualInputs` (the accelerations ``xdd`` join the inputs) whose output ``r`` is the
inverse-dynamics residual, built without I (docs/model.md, "Inverse dynamics").

The Gibbs–Appell equations are sums over the links of traces with the *total* accelerations of the
frames, T_ddot_i = T_ddot_v,i + Ta_i, Ta_i = sum_s dT_i/dx_s xdd_s; I(x) collects the xdd part and Re
the rest. Carried through Steps 3-5 the way the recursive Newton–Euler form of inverse dynamics
carries them, r costs O(n) 4x4 products instead of the O(ndof^2) entries of I times xdd (b(s) the
first frame coordinate s moves):
  forward   Ta_i = Ta_{i-1} E_{i-1} A_i + sum_{s: b(s) = i} xdd_s dT_i/dx_s,  Tt_i = T_ddot_v,i + Ta_i
  backward  Qt_i = B5_i Tt_i^T + 2 B4_i T_dot_i^T - 1/2 rbar_i g^T + sum_f deltadd_if (T_i N_if^T)^T
                   (+ Bv_i T_i^T) + E_i A_{i+1} Qt_{i+1}
  rows      r_s = 2 Tr(dT_b/dx_s Qt_b), b = b(s), plus for mode f of link h its own link's terms
            2 Tr((Tt_h N_hf + 2 T_dot_h N_dot_hf + T_h Ndd_hf) T_h^T) + 2 sum_k C4_hkf deltadd_hk
            - g^T T_h C6_hf + stiffness and damping, Ndd_hf = sum_k deltadd_hk C1_hkf (stiffening's
            part and 1/2 int rho (dr/ddelta_f) r_ddot_v^T included); minus the joint inputs (torque,
            friction, springs of elastic joints); plus for each rotor J G_s (G . xdd), its part
            J G G^T of I, minus its part of Re.
Gravity sits in Qt as -1/2 P g^T (g^T J P = Tr(J P g^T)), so that each row is a single trace.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .derivation import Derivation, _Recorder, _trace_product_t


@dataclass(frozen=True)
class ResidualInputs:
    """The symbols the residual reads: state, velocity, acceleration, torque, parameters."""

    x: tuple[sp.Symbol, ...]
    xd: tuple[sp.Symbol, ...]
    xdd: tuple[sp.Symbol, ...]
    tau: tuple[sp.Symbol, ...]
    p: tuple[sp.Symbol, ...]


def make_residual_inputs(derivation: Derivation) -> ResidualInputs:
    """The derivation's inputs plus the accelerations ``xdd_0..`` (one per coordinate)."""
    inputs = derivation.inputs
    xdd = sp.symbols(f"xdd_0:{len(inputs.x)}", real=True, cls=sp.Dummy)
    return ResidualInputs(x=inputs.x, xd=inputs.xd, xdd=xdd, tau=inputs.tau, p=inputs.p)


def _mode_accelerations(d, xdd) -> dict:
    """{link h: [deltadd_h1, ...]}: the accelerations of each link's modal coordinates."""
    modes = {lk.i: [] for lk in d.links}
    for s in (s for s in d.coords if s.mode is not None):
        modes[s.link].append(xdd[s.index])
    return modes


def _frame_accelerations(d, rec: _Recorder, xdd) -> dict:
    """Ta_i, the part of T_ddot_i linear in xdd, for every frame i (forward pass)."""
    accelerations = {}
    for i in range(1, d.n + 1):
        ta = sp.zeros(4, 4) if i == 1 else accelerations[i - 1] * d.EA[i - 1]
        for s in (s for s in d.coords if s.start == i):
            ta += xdd[s.index] * d.dT[i][s.index]
        accelerations[i] = rec.matrix(f"Ta{i}", ta)
    return accelerations


def _total_accelerations(d, rec: _Recorder, accelerations: dict) -> dict:
    """Tt_i = T_ddot_v,i + Ta_i: the frames' total accelerations."""
    return {i: rec.matrix(f"Tt{i}", d.Tddv[i] + accelerations[i]) for i in accelerations}


def _total_moments(d, rec: _Recorder, total: dict, modes: dict) -> dict:
    """Qt_i: the backward sums Q_i of the derivation with the total accelerations, and gravity's
    -1/2 P_i g^T in them (g^T J P = Tr(J P g^T)), so that each row is a single trace (backward pass)."""
    moments = {}
    for i in range(d.n, 0, -1):
        lk = d.links[i - 1]
        qt = d.B5[i] * total[i].T + 2 * d.B4[i] * d.Td[i].T - lk.rbar() * d.gravity.T / 2
        if lk.shortening:
            qt += rec.matrix(f"Bvt{i}", lk.shortening.bv()) * d.T[i].T
        for deltadd, tn in zip(modes[i], d.TN[i]):
            qt += deltadd * tn.T
        if i < d.n:
            qt += d.EA[i] * moments[i + 1]
        moments[i] = rec.matrix(f"Qt{i}", qt)
    return moments


def _moved_frames(d, s, moments: dict) -> sp.Expr:
    """2 Tr((dT_b/dx_s) Qt_b), b = start(s): inertia and gravity of the frames s moves."""
    if s.start > d.n:
        return sp.Integer(0)
    return 2 * _trace_product_t(d.dT[s.start][s.index], moments[s.start].T)


def _own_link(d, rec: _Recorder, s, total: dict, modes: dict) -> sp.Expr:
    """Eq. 67's terms of mode f of link h (row s), with the total accelerations: the frame's against
    N_hf, the modal ones against C1 (and C4, "paper"); gravity, stiffness and damping."""
    h, f, lk = s.link, s.mode, d.links[s.link - 1]
    deltadd = modes[h]
    own = sum((a * lk.c1_full(k, f) for k, a in enumerate(deltadd)), sp.zeros(4, 4))
    if lk.shortening:
        own += lk.shortening.bv_mode(f)
    own = rec.matrix(f"Ndd{h}_{f + 1}", own)
    c4 = sum(a * lk.c4(k, f) for k, a in enumerate(deltadd))
    inertial = (2 * _trace_product_t(total[h], d.TN[h][f])
                + 2 * _trace_product_t(2 * d.Td[h] * d.Nd[h][f] + d.T[h] * own, d.T[h]) + 2 * c4)
    elastic = sum(lk.delta[k] * lk.pair("K_{i}_{k}_{j}", k, f)
                  + lk.delta_dot[k] * lk.pair("D_{i}_{k}_{j}", k, f) for k in range(len(lk.delta)))
    return inertial - (d.gravity.T * d.T[h] * lk.rbar_partial(f))[0, 0] + elastic


def _joint_inputs(d, s) -> sp.Expr:
    """The torques on the row of joint or motor coordinate s: the drive's, the elastic joint's spring."""
    lk = d.links[s.link - 1]
    if lk.motor is None:
        return d.joint_input(lk)
    if s.motor:
        return d.joint_input(lk) - d.spring_torque(lk)
    return d.spring_torque(lk)


def residual_forces(derivation: Derivation, xdd, rec: _Recorder) -> list[sp.Expr]:
    """r = I(x) xdd - Re(x, xd, tau), one entry per coordinate, by the recursion over the frames'
    accelerations; the intermediates Ta, Tt, Qt, Ndd, Wa (and Bvt) are recorded in ``rec``."""
    d = derivation.recursion
    if d is None:
        raise ValueError("derivation.recursion is None: the recursion over the accelerations needs the "
                         "derivator's matrices (a Derivation from derive())")
    modes = _mode_accelerations(d, xdd)
    total = _total_accelerations(d, rec, _frame_accelerations(d, rec, xdd))
    moments = _total_moments(d, rec, total, modes)
    forces = []
    for s in d.coords:
        value = _moved_frames(d, s, moments) - d.rotor_force.get(s.index, 0)
        value += _own_link(d, rec, s, total, modes) if s.mode is not None else -_joint_inputs(d, s)
        forces.append(value)
    for k, (inertia, gains) in enumerate(d.rotor_gains):
        spin = rec.scalar(f"Wa{k}", sp.Add(*[g * xdd[a] for a, g in gains.items()]))
        for a, g in gains.items():
            forces[a] += inertia * g * spin
    return forces


def residual_derivation(derivation: Derivation) -> Derivation:
    """The inverse-dynamics residual r(x, xd, xdd, tau) = I(x) xdd - Re(x, xd, tau).

    Parameters
    ----------
    derivation : Derivation
        From :func:`.derivation.derive` (its ``recursion`` is used).

    Returns
    -------
    Derivation
        Inputs :class:`ResidualInputs`; the original assignments followed by the recursion's and the
        residual's (``r_k``); outputs those of ``derivation`` and ``r``, one entry per coordinate.
    """
    inputs = make_residual_inputs(derivation)
    rec = _Recorder()
    residual = [rec.scalar(f"r_{k}", e) for k, e in enumerate(residual_forces(derivation, inputs.xdd, rec))]
    return Derivation(derivation.structure, inputs, tuple(derivation.assignments) + tuple(rec.assignments),
                      dict(derivation.outputs, r=residual))
