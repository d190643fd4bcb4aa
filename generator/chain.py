"""Symbolic derivation of the quantities of the articulated (O(n)) solve of I xdd = Re for a chain.

Part of the "symbolic derivation" stage, beside :mod:`.derivation` (docs/model.md, "Articulated
solve of long arms"). Every frame partial of the recursion factors as ``dT_b/dx_s = Xi_s T_b`` for
every frame b >= start(s), with the 4x4 ``Xi_s = (dT_a/dx_s) T_a^-1`` (a = start(s), zero last row)
the same for all of them: T_b = T_a (E_a A_{a+1} ... ) and the factor after T_a does not depend on
x_s. With Phi_s the structurally non-zero entries of Xi_s (rows x columns; 12 spatial, and for a
planar arm its 4 independent coordinates of :func:`_planar_basis`), the inertia matrix of
:mod:`.derivation` (Step 7) is, exactly,

    I_st = sum_{h >= max(start_s, start_t)} Phi_s^T Bcal_h Phi_t                 (moved frames)
           + Phi_s^T Psi_h[:, f]           for t = mode f of link h, start_s <= h (own deformation)
           + C_h[f, g]                     for s, t = modes f, g of the same link h
           + the reduced rotors' N^2 J_m on the diagonal,

    Bcal_h[(r, c), (r', c')] = delta_rr' G_h[c, c'],   G_h = 2 T_h B5_h T_h^T,
    Psi_h[(r, c), f] = 2 (T_h N_hf T_h^T)[c, r],        C_h[f, g] = 2 Tr(T_h C1_hfg T_h^T) (+ 2 C4).

That is the kinetic energy of a chain whose link h sees the frame velocity v_h = sum_{start_a <= h}
Phi_a xd_a and its own modal rates, and I xdd = Re is solved by the articulated-body elimination of
``templates/chain_solve.c.tmpl`` in O(n) instead of assembling I (O(n^2) entries) and factoring it
(O(n^3)). This module computes Phi, G, Psi, C and the rotor diagonals as named intermediates (the
3x3 blocks of T_a are inverted through their adjugate, as numbers at run time, never I); the
articulated elimination itself is numerical, in C.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp


@dataclass(frozen=True)
class ChainLayout:
    """Where the chain quantities sit in the output array S of the ``chain`` routine.

    ``rows``, ``cols``: the entries (r, c) of Xi that are structurally non-zero. ``planar``: the
    arm moves in the x-y plane, and Phi is kept as its DIM = 4 coordinates (a, b, p_x, p_y) of
    :func:`_planar_basis`, G_h as the full 4x4 Gr_h = P^T Bcal_h P, Psi as P^T Psi; otherwise Phi
    is the DIM = len(rows) * len(cols) entries (k = row position * len(cols) + column position)
    and G_h the len(cols)^2 block repeated along Bcal_h's diagonal. Per link (0-based), the
    offsets in S of: Phi of its joint (``phi_q``), Phi of its modes (``phi_d``, mode after mode;
    -1 for the last link, whose modes move no frame), G (``g``, block^2, full), Psi (``psi``, mode
    after mode), C (``c``, modes^2, full) and the rotor diagonals of its joint and motor angle
    (``joint_rotor``, ``motor_rotor``, -1 when absent); the link's coordinate indices ``joint``,
    ``motor`` (-1 without one), ``mode0`` and ``modes``.
    """

    rows: tuple[int, ...]
    cols: tuple[int, ...]
    planar: bool
    size: int
    links: tuple[dict, ...]

    @property
    def dim(self) -> int:
        """Entries of one Phi (and the order of the articulated inertias)."""
        return 4 if self.planar else len(self.rows) * len(self.cols)

    @property
    def block(self) -> int:
        """Order of the blocks G along the diagonal of Bcal (the whole of it when planar)."""
        return self.dim if self.planar else len(self.cols)


PLANAR_SUPPORT = ((0, 1), (0, 1, 3))
"""Rows and columns of Xi of an arm that moves in the x-y plane (turns about z, in-plane modes)."""


def _planar_basis() -> sp.Matrix:
    """P (6 x 4): Phi = P (a, b, p_x, p_y) for the entries (r, c) of PLANAR_SUPPORT, row by row.

    A planar arm's frames have rotation blocks a 1 + b J (J the quarter turn: turns about z, and
    the links' in-plane E_i, [[1 - t^2/2, -t], [t, 1 - t^2/2]] with the second-order tip); products,
    inverses, partials and reflections' conjugates of such blocks are again of that form, so every
    Xi_s has the block [[a, -b], [b, a]] and 4, not 6, independent entries. The articulated
    inertias then are 4 x 4 instead of 6 x 6, exactly."""
    basis = sp.zeros(6, 4)
    basis[0, 0] = basis[4, 0] = 1      # Xi[0, 0] = Xi[1, 1] = a
    basis[1, 1], basis[3, 1] = -1, 1   # Xi[0, 1] = -b, Xi[1, 0] = b
    basis[2, 2] = basis[5, 3] = 1      # Xi[0, 3] = p_x, Xi[1, 3] = p_y
    return basis


def _inverse(rec, name: str, t: sp.Matrix) -> sp.Matrix:
    """T^-1 of an affine 4x4 [R p; 0 1] through the adjugate of R (recorded, one division)."""
    r = t[:3, :3]
    adjugate = rec.matrix(f"{name}adj", r.adjugate())
    det = rec.scalar(f"{name}det", sum(r[0, k] * adjugate[k, 0] for k in range(3)))
    inverse_det = rec.scalar(f"{name}idet", 1 / det)
    r_inv = rec.matrix(f"{name}Ri", adjugate * inverse_det)
    p_inv = rec.matrix(f"{name}pi", -r_inv * t[:3, 3])
    return sp.Matrix(sp.BlockMatrix([[r_inv, p_inv], [sp.zeros(1, 3), sp.ones(1, 1)]]))


def _xi(d, rec) -> dict:
    """Xi_s = (dT_a/dx_s) T_a^-1, a = start(s), of every coordinate that moves a frame."""
    inverses, xi = {}, {}
    for s in d.coords:
        a = s.start
        if a > d.n:
            continue
        if a not in inverses:
            inverses[a] = _inverse(rec, f"Ti{a}_", d.T[a])
        jac = d.dT[a][s.index]
        xi[s.index] = rec.matrix(f"Xi{s.index}_", jac[:3, :] * inverses[a])
    return xi


def _support(matrices) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Rows and columns where any Xi has a structurally non-zero entry."""
    rows = tuple(r for r in range(3) if any(m[r, c] != 0 for m in matrices for c in range(4)))
    cols = tuple(c for c in range(4) if any(m[r, c] != 0 for m in matrices for r in range(3)))
    return rows, cols


def chain_outputs(d) -> tuple[list, ChainLayout]:
    """The flat output S and its layout, from a :class:`.derivation._Derivator` after Steps 1-6 and
    the rotors (``d.rotor_inertia`` holds only diagonal entries when
    :func:`flexarm.structure.articulated_solve`)."""
    rec = d.rec
    xi = _xi(d, rec)
    rows, cols = _support(list(xi.values()))
    planar = (rows, cols) == PLANAR_SUPPORT
    entries = [(r, c) for r in rows for c in cols]
    basis = _planar_basis() if planar else sp.eye(len(entries))
    kept = [next(k for k in range(basis.rows) if basis[k, j] == 1) for j in range(basis.cols)]
    out, links = [], []

    def put(values) -> int:
        out.extend(values)
        return len(out) - len(values)

    def phi(s) -> list:
        return [xi[s.index][entries[k]] for k in kept]

    for lk in d.links:
        h, modes = lk.i, len(lk.delta)
        coords = [s for s in d.coords if s.link == h]
        joint = next(s for s in coords if s.mode is None and not s.motor)
        motor = next((s for s in coords if s.motor), None)
        mode_coords = [s for s in coords if s.mode is not None]
        t = d.T[h]
        layout = {"joint": joint.index, "motor": motor.index if motor else -1,
                  "mode0": mode_coords[0].index if mode_coords else 0, "modes": modes}
        layout["phi_q"] = put(phi(joint))
        layout["phi_d"] = put([v for s in mode_coords for v in phi(s)]) if h < d.n and modes else -1
        g = rec.matrix(f"Gc{h}_", 2 * t * d.B5[h] * t.T, symmetric=True)
        if planar:
            bcal = sp.diag(*[g.extract(list(cols), list(cols))] * len(rows))
            layout["g"] = put(list(basis.T * bcal * basis))
        else:
            layout["g"] = put([g[a, b] for a in cols for b in cols])
        psi = []
        for f in range(modes):
            x = t * rec.matrix(f"NT{h}_{f}_", d.N[h][f] * t.T)
            psi += list(basis.T * sp.Matrix([2 * x[c, r] for r, c in entries]))
        layout["psi"] = put(psi)
        own = {}
        for f in range(modes):
            for g in range(f, modes):
                own[(f, g)] = own[(g, f)] = rec.scalar(   # Tr(T C1 T^T) on the shared T_h^T T_h
                    f"Cc{h}_{f}_{g}", 2 * d.frame_trace("T", h, lk.c1_full(f, g)) + 2 * lk.c4(f, g))
        layout["c"] = put([own[(f, g)] for f in range(modes) for g in range(modes)])
        rotor = d.rotor_inertia
        layout["joint_rotor"] = put([rotor[(joint.index,) * 2]]) if (joint.index,) * 2 in rotor else -1
        layout["motor_rotor"] = (put([rotor.get((motor.index,) * 2, 0)]) if motor else -1)
        links.append(layout)
    return out, ChainLayout(rows, cols, planar, len(out), tuple(links))
