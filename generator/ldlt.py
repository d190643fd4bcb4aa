"""C printing of the linear solve: the L D L^T factorisation and substitution for I xdd = Re.

Part of the "C printing" stage. The inertia matrix is factored numerically, at run time, by code
written for the model's size: L D L^T (no square roots) with the reciprocals 1/D_k stored on the
diagonal, so the substitution only multiplies. Up to :data:`STRAIGHT_LINE_MAX` coordinates the code is
straight-line, every entry a local ``const double``: for 8 coordinates the factorisation and solve
take 74 ns against 167 ns as loops (``benchmarks/ldlt.py``, gcc 12 -O3, AMD EPYC; the loops' stores
and reloads of single entries stall gcc's vectorised loads). Larger models get the loops of
``templates/ldlt_loops.c.tmpl``, which are as fast from about 20 coordinates on. Both write the same
packed layout and return the same status.
"""
from __future__ import annotations

from importlib import resources
from string import Template

STRAIGHT_LINE_MAX = 16
"""Largest number of coordinates that gets straight-line code (``benchmarks/ldlt.py``, gcc 12 -O3:
16 vs 41 ns at 4, 183 vs 341 ns at 12, 368 vs 566 ns at 16, equal at 20, 1.55 vs 1.42 us at 24)."""

_FACTOR_DOC = ("/* In-place L D L^T factorisation of the packed lower triangle: L unit lower triangular "
               "below the\n * diagonal, 1/D on it. Returns 0, or k+1 when the k-th pivot D_k is not "
               "positive (or not finite). */\n")
_SUBSTITUTE_DOC = "/* Solve L D L^T b' = b in place, with L from {prefix}ldlt_factor. */\n"


def _packed(row: int, column: int) -> int:
    return row * (row + 1) // 2 + column


def _difference(first: str, products) -> str:
    return first + "".join(f" - {a}*{b}" for a, b in products)


def straight_line(prefix: str, ndof: int) -> str:
    """The factorisation and substitution as straight-line C for `ndof` coordinates.

    Column j: D_j = I_jj - sum_k L_jk (L_jk D_k); for i > j, u_ij = L_ij D_j = I_ij - sum_k L_ik (L_jk
    D_k) and L_ij = u_ij / D_j.
    """
    lines = [_FACTOR_DOC + f"{prefix}CLONES", f"int {prefix}ldlt_factor(double *restrict L)", "{"]
    for j in range(ndof):
        pivot = _difference(f"L[{_packed(j, j)}]", ((f"l{j}_{k}", f"u{j}_{k}") for k in range(j)))
        lines += [f"    const double d{j} = {pivot};",
                  f"    if (!(d{j} > 0.0 && d{j} < INFINITY))", f"        return {j + 1};",
                  f"    const double r{j} = 1.0 / d{j};", f"    L[{_packed(j, j)}] = r{j};"]
        for i in range(j + 1, ndof):
            scaled = _difference(f"L[{_packed(i, j)}]", ((f"l{i}_{k}", f"u{j}_{k}") for k in range(j)))
            lines += [f"    const double u{i}_{j} = {scaled};", f"    const double l{i}_{j} = u{i}_{j} * r{j};",
                      f"    L[{_packed(i, j)}] = l{i}_{j};"]
    lines += ["    return 0;", "}", "", _SUBSTITUTE_DOC.format(prefix=prefix)
              + f"{prefix}CLONES", f"void {prefix}ldlt_substitute(const double *restrict L, double *restrict b)",
              "{"]
    for i in range(ndof):
        lines.append(f"    const double y{i} = "
                     + _difference(f"b[{i}]", ((f"L[{_packed(i, k)}]", f"y{k}") for k in range(i))) + ";")
    for i in reversed(range(ndof)):
        lines.append(f"    const double z{i} = " + _difference(
            f"y{i}*L[{_packed(i, i)}]", ((f"L[{_packed(k, i)}]", f"z{k}") for k in range(i + 1, ndof))) + ";")
    lines += [f"    b[{i}] = z{i};" for i in range(ndof)] + ["}", ""]
    return "\n".join(lines)


def ldlt_source(prefix: str, ndof: int) -> str:
    """C definitions of ``{prefix}ldlt_factor`` and ``{prefix}ldlt_substitute`` for `ndof` coordinates
    (the file defines ``PACKED`` and ``NDOF``; the model's header ``{prefix}CLONES``, the AVX2 copies,
    which the code compiled on its own goes without)."""
    fallback = f"#ifndef {prefix}CLONES\n#define {prefix}CLONES\n#endif\n"
    if ndof <= STRAIGHT_LINE_MAX:
        return fallback + straight_line(prefix, ndof)
    loops = resources.files("flexarm.templates").joinpath("ldlt_loops.c.tmpl").read_text()
    return fallback + Template(loops).substitute(prefix=prefix)
