"""Jacobians of the dynamics: derivation -> forward-mode derivatives of the inverse-dynamics residual.

This is a branch of the pipeline's "symbolic derivation" stage, for linearisation. In comes a
:class:`~.derivation.Derivation` of :func:`.derivation.derive`; out comes a second
:class:`~.derivation.Derivation` over :class:`~.inverse_dynamics.ResidualInputs` (the accelerations
``xdd`` join the inputs) whose outputs are the partial derivatives of the residual r(x, xd, xdd, tau)
= I(x) xdd - Re(x, xd, tau), which :mod:`.inverse_dynamics` builds by a recursion over the frames'
accelerations, never forming I. At the xdd that solves the dynamics,
  d xdd/dx = -I^-1 dr/dx,   d xdd/dxd = -I^-1 dr/dxd,   d xdd/dtau = I^-1 dRe/dtau.
The derivatives are taken by forward-mode differentiation of the straight-line assignment list (only
of the assignments r needs), never of an expanded expression: the derivative of ``s = f(a_1..a_k)``
with respect to an input v is sum_i df/da_i da_i/dv, recorded as a new named intermediate ``s__dv``
only when it is not zero. Each intermediate carries only the inputs it depends on, so the many zero
derivatives never appear. :func:`linearise_routine` turns the result into the routine ``linearise``
(one CSE pass).
"""
from __future__ import annotations

from collections import Counter

import sympy as sp

from .derivation import Derivation, _Recorder
from .inverse_dynamics import residual_derivation
from .optimise import Routine, _needed_assignments, make_routine


class _Tangents:
    """Forward-mode derivatives: for each symbol, {input v: d symbol / dv} over its non-zero v only."""

    def __init__(self, variables, definitions: dict):
        self.order = {v: k for k, v in enumerate(variables)}
        self.of = {v: {v: sp.Integer(1)} for v in variables}
        self.named = {e: s for s, e in definitions.items()}   # definition -> its symbol, to reuse
        self.rec = _Recorder()

    def partials(self, expr: sp.Expr) -> list[tuple[sp.Symbol, sp.Expr]]:
        """(a, df/da) for the arguments a of ``expr`` that depend on a variable, in sorted order."""
        args = sp.ordered(a for a in expr.free_symbols if a in self.of)
        return [(a, sp.diff(expr, a).xreplace(self.named)) for a in args]

    def derivatives(self, expr: sp.Expr) -> dict:
        """{v: d expr/dv} for the variables ``expr`` depends on (chain rule over its arguments)."""
        partials = self.partials(expr)
        variables = sorted({v for a, _ in partials for v in self.of[a]}, key=self.order.__getitem__)
        out = {}
        for v in variables:
            value = sp.Add(*[da * self.of[a][v] for a, da in partials if v in self.of[a]])
            if value != 0:
                out[v] = value
        return out

    def assign(self, symbol: sp.Symbol, expr: sp.Expr) -> None:
        """Record the non-zero derivatives of ``symbol = expr`` as intermediates ``symbol__dv``."""
        derivatives = self.derivatives(expr)
        if derivatives:
            self.of[symbol] = {v: self.rec.scalar(f"{symbol.name}__d{v.name}", d)
                               for v, d in derivatives.items()}

    def column(self, expr: sp.Expr, variables) -> list[sp.Expr]:
        """d expr/dv for each of ``variables``, zeros included."""
        tangent = self.of.get(expr, {}) if expr.is_Symbol else self.derivatives(expr)
        return [tangent.get(v, sp.Integer(0)) for v in variables]


def _check_unique(assignments) -> None:
    counts = Counter(s.name for s, _ in assignments)
    clashes = sorted(name for name, count in counts.items() if count > 1)
    if clashes:
        raise ValueError(f"intermediate names defined twice (derivation names clash with the Jacobian's): "
                         f"{', '.join(clashes[:5])}")


def jacobian_derivation(derivation: Derivation) -> Derivation:
    """Forward-mode derivatives of the residual r = I(x) xdd - Re(x, xd, tau).

    Parameters
    ----------
    derivation : Derivation
        From :func:`.derivation.derive`; its output ``Re`` and its recursion's matrices are used.

    Returns
    -------
    Derivation
        Inputs :class:`~.inverse_dynamics.ResidualInputs`; the residual's assignments
        (:func:`.inverse_dynamics.residual_derivation`) followed by the derivative intermediates;
        outputs ``drdx`` and ``drdxd`` (each ndof*ndof, row-major, row = residual component, column =
        coordinate) and ``dReDtau`` (ndof*n_links, row-major: constants).
    """
    residual = residual_derivation(derivation)
    inputs = residual.inputs
    needed = _needed_assignments(residual, residual.outputs["r"])
    tangents = _Tangents(inputs.x + inputs.xd + inputs.tau, dict(needed))
    for symbol, expr in needed:
        tangents.assign(symbol, expr)
    r = residual.outputs["r"]
    outputs = {"drdx": [d for e in r for d in tangents.column(e, inputs.x)],
               "drdxd": [d for e in r for d in tangents.column(e, inputs.xd)],
               "dReDtau": [-d for e in r for d in tangents.column(e, inputs.tau)]}
    assignments = tuple(residual.assignments) + tuple(tangents.rec.assignments)
    _check_unique(assignments)
    return Derivation(derivation.structure, inputs, assignments, outputs)


def linearise_routine(derivation: Derivation) -> Routine:
    """The routine ``linearise`` of :data:`.optimise.ROUTINES` for a :func:`jacobian_derivation`."""
    return make_routine(derivation, "linearise")
