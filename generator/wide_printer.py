"""C printing of the lane-wide variant: the dynamics and the L D L^T solve for W states at once.

Part of the "C printing" stage, beside :mod:`.c_printer`. The same :class:`~.optimise.Routine` as the
scalar code is printed once more with every double replaced by a GCC/Clang vector of W doubles
(``vector_size(8 W)``, structure of arrays: slot ``x[i]`` holds coordinate i of the W states), so that
each statement is one SIMD instruction over the lanes. The arithmetic of a lane is the scalar code's,
operation for operation (sin and cos are flexarm's own on whole vectors, templates/sincos.c.tmpl; any
other libm function is called lane by lane): without FMA contraction the lanes equal the scalar
results bit for bit. One translation unit per width: W = 4 compiled for AVX2 (a
``#pragma GCC target`` on x86-64 with gcc, chosen at run time by ``__builtin_cpu_supports``), W = 2
for the baseline (SSE2, NEON). ``benchmarks/ensemble.py`` measured vector extensions against loops
over the lanes: see the README's "Ensembles in SIMD lanes".
"""
from __future__ import annotations

import re

from .c_printer import (OWN_FUNCTIONS, ArrayPrinter, _part_lines, _split, _work_slots, paired_sincos,
                        sincos_source)
from .ldlt import STRAIGHT_LINE_MAX, _difference, _packed
from .optimise import Routine

WIDTHS = (4, 2)
"""The lane widths compiled into every model: 4 (AVX2, when the CPU has it), 2 (the fallback)."""

LANE_FUNCTIONS = ("tan", "sqrt", "exp", "log", "pow", "fabs", "atan2", "asin", "acos", "atan", "sinh", "cosh",
                  "tanh", "fmin", "fmax")
"""libm functions the generated code may call; the wide code calls each lane by lane (sin and cos are
flexarm's own, :data:`.c_printer.OWN_FUNCTIONS`, on whole vectors: templates/sincos.c.tmpl)."""

_CALL = re.compile(r"\b([A-Za-z_]\w*)\(")


def lane_prefix(prefix: str, width: int) -> str:
    """The name prefix of the width-`width` functions of a model, e.g. ``paper_w4_``."""
    return f"{prefix}w{width}_"


def _lane_calls(text: str) -> str:
    """`text` with every libm call ``f(`` replaced by its lane-wise ``lane_f(``; any other call is an
    error (the wide code would not compile, or not mean the same)."""
    def replace(match):
        name = match.group(1)
        if name not in LANE_FUNCTIONS and name not in OWN_FUNCTIONS.values():
            raise ValueError(f"wide printer: the generated code calls {name}(), which has no lane-wise "
                             f"version (known: {', '.join((*LANE_FUNCTIONS, *OWN_FUNCTIONS.values()))})")
        return f"lane_{name}("
    return _CALL.sub(replace, text)


def _value(printer: ArrayPrinter, expr) -> str:
    """A vector-valued C expression of `expr`: lane-wise calls, a constant broadcast with SPLAT."""
    text = _lane_calls(printer.doprint(expr))
    return text if expr.free_symbols else f"SPLAT({text})"


def _signature(name: str, routine: Routine, part: bool) -> str:
    args = [f"const VD *restrict {a}" for a in routine.inputs]
    if part:
        args.append("VD *restrict w")
    args += ["VD *restrict I", "VD *restrict Re"]
    return f"void {name}({', '.join(args)})"


def wide_dynamics(prefix: str, routine: Routine, statements_per_part: int) -> str:
    """The definitions of ``{prefix}gen_dynamics`` on vectors: its parts (static) and the function
    calling them, split like the scalar routine."""
    chunks = _split(routine, statements_per_part)
    slots = _work_slots(chunks)
    printer = ArrayPrinter({**routine.input_slots(), **slots})
    call = ", ".join([*routine.inputs, "w", "I", "Re"])
    parts, calls = [], []
    for number, chunk in enumerate(chunks):
        lines = list(_part_lines(chunk, slots, printer, "VD", lambda expr: _value(printer, expr)))
        name = f"{prefix}gen_dynamics_part{number}"
        parts.append(f"static {_signature(name, routine, True)}\n{{\n" + "\n".join(paired_sincos(lines, "VD", "lane_fa_")) + "\n}\n")
        calls.append(f"    {name}({call});")
    work = max(len(slots), 1)
    main = (f"{_signature(prefix + 'gen_dynamics', routine, False)}\n{{\n    VD w[{work}];\n"
            + "\n".join(calls) + "\n}\n")
    return "\n".join(parts) + "\n" + main


def wide_ldlt(prefix: str, ndof: int) -> str:
    """``{prefix}ldlt_solve``: L D L^T of W packed matrices and the substitution, straight-line as
    :func:`.ldlt.straight_line` (the same operations per lane). A lane whose pivot j is not positive
    (or not finite) gets status j + 1 (the first such pivot); its lane goes on with meaningless values,
    the others are unaffected."""
    lines = [f"static void {prefix}ldlt_solve(VD *restrict L, VD *restrict b, VL *restrict status)", "{",
             "    VL failed = (VL){0};"]
    for j in range(ndof):
        pivot = _difference(f"L[{_packed(j, j)}]", ((f"l{j}_{k}", f"u{j}_{k}") for k in range(j)))
        lines += [f"    const VD d{j} = {pivot};",
                  f"    const VL bad{j} = ~((d{j} > 0.0) & (d{j} < INFINITY));",
                  f"    failed |= bad{j} & ~(failed != 0) & {j + 1};",
                  f"    const VD r{j} = 1.0 / d{j};"]
        for i in range(j + 1, ndof):
            scaled = _difference(f"L[{_packed(i, j)}]", ((f"l{i}_{k}", f"u{j}_{k}") for k in range(j)))
            lines += [f"    const VD u{i}_{j} = {scaled};", f"    const VD l{i}_{j} = u{i}_{j} * r{j};"]
    for i in range(ndof):
        lines.append(f"    const VD y{i} = "
                     + _difference(f"b[{i}]", ((f"l{i}_{k}", f"y{k}") for k in range(i))) + ";")
    for i in reversed(range(ndof)):
        lines.append(f"    const VD z{i} = " + _difference(
            f"y{i}*r{i}", ((f"l{k}_{i}", f"z{k}") for k in range(i + 1, ndof))) + ";")
    lines += [f"    b[{i}] = z{i};" for i in range(ndof)]
    lines += ["    *status = failed;", "}", ""]
    return "\n".join(lines)


def wide_ldlt_loops(prefix: str) -> str:
    """``{prefix}ldlt_solve`` as loops (the model is too large for straight-line code), the same
    operations per lane as ``templates/ldlt_loops.c.tmpl``."""
    return f"""static void {prefix}ldlt_solve(VD *restrict L, VD *restrict b, VL *restrict status)
{{
    VL failed = (VL){{0}};
    for (int j = 0; j < NDOF; ++j) {{
        VD pivot = L[PACKED(j, j)];
        for (int k = 0; k < j; ++k) {{
            const VD scaled = L[PACKED(j, k)];
            L[PACKED(j, k)] = scaled * L[PACKED(k, k)];
            pivot -= L[PACKED(j, k)] * scaled;
        }}
        failed |= ~((pivot > 0.0) & (pivot < INFINITY)) & ~(failed != 0) & (j + 1);
        L[PACKED(j, j)] = 1.0 / pivot;
        for (int i = j + 1; i < NDOF; ++i) {{
            VD value = L[PACKED(i, j)];
            for (int k = 0; k < j; ++k)
                value -= L[PACKED(i, k)] * L[PACKED(j, k)];
            L[PACKED(i, j)] = value;
        }}
    }}
    for (int i = 1; i < NDOF; ++i) {{
        VD value = b[i];
        for (int k = 0; k < i; ++k)
            value -= L[PACKED(i, k)] * b[k];
        b[i] = value;
    }}
    for (int i = NDOF - 1; i >= 0; --i) {{
        VD value = b[i] * L[PACKED(i, i)];
        for (int k = i + 1; k < NDOF; ++k)
            value -= L[PACKED(k, i)] * b[k];
        b[i] = value;
    }}
    *status = failed;
}}
"""


def _lane_function_lines() -> str:
    lines = []
    for name in LANE_FUNCTIONS:
        two = name in ("pow", "atan2", "fmin", "fmax")
        lines.append(f"LANE{2 if two else 1}({name})")
        lines.append(f"#define lane_{name}(a{', b' if two else ''}) lane_{name}_(AS_VD(a)"
                     f"{', AS_VD(b)' if two else ''})")
    return "\n".join(lines)


def wide_sources(prefix: str, routine: Routine, fields: dict, statements_per_part: int):
    """One translation unit per width of :data:`WIDTHS` for the dynamics routine `routine`;
    `fields` are the printer's template fields (names, ndof, the wide declarations)."""
    template = fields["template"]
    ndof = fields["ndof"]
    sources = []
    for width in WIDTHS:
        lanes = lane_prefix(prefix, width)
        ldlt = wide_ldlt(lanes, ndof) if ndof <= STRAIGHT_LINE_MAX else wide_ldlt_loops(lanes)
        text = template("wide.c.tmpl").substitute(
            fields, width=width, avx2=int(width == 4), lanes=lanes,
            negative_zeros=", ".join(["-0.0"] * width), lane_functions=_lane_function_lines(),
            sincos=sincos_source(lanes=True),
            dynamics=wide_dynamics(lanes, routine, statements_per_part), ldlt=ldlt)
        sources.append((f"{prefix}wide{width}.c", text))
    return sources
