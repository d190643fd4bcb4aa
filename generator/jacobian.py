"""Jacobians of the dynamics: derivation -> forward-mode derivatives of the inverse-dynamics residual.

This is a branch of the pipeline's "symbolic derivation" stage, for linearisation. In comes a
:class:`~.derivation.Derivation` (named intermediates and the outputs ``I`` and ``Re``); out comes a
second :class:`~.derivation.Derivation` over :class:`JacobianInputs` (the accelerations ``xdd`` join
the inputs) whose outputs are the partial derivatives of the residual r(x, xd, xdd, tau) =
I(x) xdd - Re(x, xd, tau). At the xdd that solves the dynamics,
  d xdd/dx = -I^-1 dr/dx,   d xdd/dxd = -I^-1 dr/dxd,   d xdd/dtau = I^-1 dRe/dtau.
The derivatives are taken by forward-mode differentiation of the straight-line assignment list, never
of an expanded expression: the derivative of ``s = f(a_1..a_k)`` with respect to an input v is
sum_i df/da_i da_i/dv, recorded as a new named intermediate ``s__dv`` only when it is not zero. Each
intermediate carries only the inputs it depends on, so the many zero derivatives never appear.
:func:`linearise_routine` turns the result into the routine ``linearise`` (one CSE pass).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import sympy as sp

from .derivation import Derivation, _Recorder
from .optimise import Routine, make_routine


@dataclass(frozen=True)
class JacobianInputs:
    """The symbols the linearisation reads: state, velocity, acceleration, torque, parameters."""

    x: tuple[sp.Symbol, ...]
    xd: tuple[sp.Symbol, ...]
    xdd: tuple[sp.Symbol, ...]
    tau: tuple[sp.Symbol, ...]
    p: tuple[sp.Symbol, ...]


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

    def define(self, name: str, expr: sp.Expr) -> sp.Expr:
        """A new intermediate ``name = expr`` (or ``expr`` itself if trivial), with its derivatives."""
        recorded = len(self.rec.assignments)
        value = self.rec.scalar(name, expr)
        for symbol, definition in self.rec.assignments[recorded:]:   # the recorder may store -expr
            self.assign(symbol, definition)
        return value

    def column(self, expr: sp.Expr, variables) -> list[sp.Expr]:
        """d expr/dv for each of ``variables``, zeros included."""
        tangent = self.of.get(expr, {}) if expr.is_Symbol else self.derivatives(expr)
        return [tangent.get(v, sp.Integer(0)) for v in variables]


def make_jacobian_inputs(derivation: Derivation) -> JacobianInputs:
    """The derivation's inputs plus the accelerations ``xdd_0..`` (one per coordinate)."""
    inputs = derivation.inputs
    xdd = sp.symbols(f"xdd_0:{len(inputs.x)}", real=True, cls=sp.Dummy)
    return JacobianInputs(x=inputs.x, xd=inputs.xd, xdd=xdd, tau=inputs.tau, p=inputs.p)


def _full_inertia(packed, ndof: int) -> list[list]:
    """The symmetric I(x) from its packed lower triangle (row by row)."""
    return [[packed[r * (r + 1) // 2 + c] if c <= r else packed[c * (c + 1) // 2 + r] for c in range(ndof)]
            for r in range(ndof)]


def _residual(tangents: _Tangents, derivation: Derivation, xdd) -> list[sp.Expr]:
    """r = I xdd - Re, with I and Re entries recorded as intermediates (and differentiated)."""
    ndof = len(xdd)
    packed = [tangents.define(f"I_{k}", e) for k, e in enumerate(derivation.outputs["I"])]
    re = [tangents.define(f"Re_{k}", e) for k, e in enumerate(derivation.outputs["Re"])]
    inertia = _full_inertia(packed, ndof)
    return [tangents.define(f"r_{r}", sp.Add(*[inertia[r][c] * xdd[c] for c in range(ndof)]) - re[r])
            for r in range(ndof)]


def _check_outputs(derivation: Derivation) -> None:
    missing = [name for name in ("I", "Re") if name not in derivation.outputs]
    if missing:
        raise ValueError(f"derivation.outputs lacks {', '.join(missing)}: the residual I xdd - Re needs both")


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
        From :func:`.derivation.derive`; its outputs ``I`` (packed lower triangle) and ``Re`` are used.

    Returns
    -------
    Derivation
        Inputs :class:`JacobianInputs`; the original assignments followed by the derivative
        intermediates; outputs ``drdx`` and ``drdxd`` (each ndof*ndof, row-major, row = residual
        component, column = coordinate) and ``dReDtau`` (ndof*n_links, row-major: constants).
    """
    _check_outputs(derivation)
    inputs = make_jacobian_inputs(derivation)
    tangents = _Tangents(inputs.x + inputs.xd + inputs.tau, dict(derivation.assignments))
    for symbol, expr in derivation.assignments:
        tangents.assign(symbol, expr)
    residual = _residual(tangents, derivation, inputs.xdd)
    outputs = {"drdx": [d for e in residual for d in tangents.column(e, inputs.x)],
               "drdxd": [d for e in residual for d in tangents.column(e, inputs.xd)],
               "dReDtau": [-d for e in residual for d in tangents.column(e, inputs.tau)]}
    assignments = tuple(derivation.assignments) + tuple(tangents.rec.assignments)
    _check_unique(assignments)
    return Derivation(derivation.structure, inputs, assignments, outputs)


def linearise_routine(derivation: Derivation) -> Routine:
    """The routine ``linearise`` of :data:`.optimise.ROUTINES` for a :func:`jacobian_derivation`."""
    return make_routine(derivation, "linearise")
