"""C printing: routines -> plain C99 sources (header, parts, main file) from the templates.

This is the pipeline's "C printing" stage. In come the :class:`~.optimise.Routine` values of a model
and its metadata; out comes a :class:`flexarm.compile.CSources` (header text, several translation units
and the cffi declarations). A routine's straight-line statements are split into parts of at most
``statements_per_part`` statements, each part its own C function, because gcc's time grows far faster
than the size of one function; temporaries that cross a part boundary live in a work array ``w``,
the others are locals. Parts are packed into files of ~200 KB so they compile in parallel; the files
of the routines accel does not evaluate are cold (compiled at a lower level, :func:`hot_routines`).
The printer only maps symbols to array slots (``x[i]``, ``p[k]``, ``w[k]``), by symbol identity (the
routine's inputs, the work array's temporaries; every other symbol is a local ``v_<name>``); the rest
is SymPy's C99 printer's text, written by :mod:`.c_expression`, except that sin and cos are
flexarm's own ``fa_sin``/``fa_cos`` (templates/sincos.c.tmpl, in every file of part functions; a local
sine and cosine of one argument become one ``fa_sincos``), whose lane-wide copy gives the wide code
the same bits. Output is deterministic: no timestamps, list order everywhere.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from importlib import resources
from string import Template

import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.precedence import PRECEDENCE

from flexarm.compile import CSources
from flexarm.structure import c_prefix

from .c_expression import FastText
from .ldlt import ldlt_source
from .optimise import Routine

INPUT_ARRAYS = ("x", "xd", "xdd", "tau", "p", "pt")
ARGUMENT_DECLARATIONS = {name: f"const double *restrict {name}" for name in INPUT_ARRAYS}
OUTPUT_DECLARATIONS = {"dynamics": "double *restrict I, double *restrict Re",
                       "mass_matrix": "double *restrict I", "potential": "double *restrict V",
                       "tips": "double *restrict tips", "chain": "double *restrict S, double *restrict Re",
                       "poses": "double *restrict poses",
                       "frame_velocities": "double *restrict frame_velocities",
                       "ee_jacobian": "double *restrict ee_jacobian",
                       "tip_accelerations": "double *restrict tip_accelerations",
                       "angular_accelerations": "double *restrict angular_accelerations",
                       "point_kinematics": "double *restrict point_kinematics",
                       "link_loads": "double *restrict link_loads",
                       "linearise": "double *restrict drdx, double *restrict drdxd"}


OWN_FUNCTIONS = {"sin": "fa_sin", "cos": "fa_cos"}
"""Functions the generated code computes by flexarm's own C (templates/sincos.c.tmpl) instead of libm's:
the same bits in the scalar code and in every lane of the wide code."""


class ArrayPrinter(C99CodePrinter):
    """C99 printer that maps the symbols of ``slots`` ({symbol: "p[3]"}) to their array slots and
    every other symbol, whatever its name, to the local ``v_<name>``; sin and cos are
    :data:`OWN_FUNCTIONS`. ``doprint`` of an expression
    writes SymPy's text by :class:`.c_expression.FastText` (memoised for the printer's lifetime)."""

    def __init__(self, slots: dict):
        super().__init__({"user_functions": OWN_FUNCTIONS})
        self.slots = slots
        self.fast = FastText(self, self.sympy_text)

    def doprint(self, expr, assign_to=None):
        return self.fast.text(expr) if assign_to is None else super().doprint(expr, assign_to)

    def sympy_text(self, expr) -> str:
        """SymPy's own C99 printer's text of `expr` (what ``doprint`` equals)."""
        return super().doprint(expr)

    def _print_Symbol(self, expr):
        return self.slots.get(expr) or f"v_{expr.name}"

    _print_Dummy = _print_Symbol   # the inputs (SymPy would print a Dummy with its serial number)

    def _print_Pow(self, expr):
        base, exponent = expr.args
        if exponent.is_Integer and 2 <= exponent <= 4:
            factor = self.parenthesize(base, PRECEDENCE["Pow"])
            return "(" + "*".join([factor] * int(exponent)) + ")"
        if exponent == -1:
            return f"(1.0/{self.parenthesize(base, PRECEDENCE['Pow'])})"
        return super()._print_Pow(expr)


@dataclass(frozen=True)
class _Part:
    name: str
    lines: tuple[str, ...]


def _split(routine: Routine, size: int) -> list[list]:
    items = _demand_order(routine)
    return [items[i:i + size] for i in range(0, len(items), size)] or [[]]


def _demand_order(routine: Routine) -> list:
    """The statements and outputs, each output right after the temporaries it needs that no earlier
    output needed (depth first, a statement's own needs in the routine's order), the unneeded
    statements last. The same operations as in the routine's order, so the same results bit for bit,
    but each temporary lives from shortly before its first use: gcc keeps more of them in registers
    (the default arm's dynamics, AVX2: 1,845 -> 1,726 instructions, 781 -> 638 stack accesses)."""
    position = {symbol: k for k, (symbol, _) in enumerate(routine.statements)}
    needs = {symbol: sorted((s for s in value.free_symbols if s in position), key=position.__getitem__)
             for symbol, value in routine.statements}
    items, emitted = [], set()

    def emit(expr):
        stack = [(None, iter(sorted((s for s in expr.free_symbols if s in position), key=position.__getitem__)))]
        while stack:
            symbol, pending = stack[-1]
            needed = next((s for s in pending if s not in emitted), None)
            if needed is not None:
                emitted.add(needed)
                stack.append((needed, iter(needs[needed])))
                continue
            stack.pop()
            if symbol is not None:
                items.append((symbol, routine.statements[position[symbol]][1]))
    for out, k, expr in routine.outputs:
        emit(expr)
        items.append((None, (out, k, expr)))
    return items + [(symbol, value) for symbol, value in routine.statements if symbol not in emitted]


def _work_slots(chunks) -> dict:
    """Temporaries used in a later part than the one defining them get a slot in ``w``."""
    defined_in = {}
    for number, chunk in enumerate(chunks):
        for symbol, _ in chunk:
            if symbol is not None:
                defined_in[symbol] = number
    slots = {}
    for number, chunk in enumerate(chunks):
        for symbol, value in chunk:
            expr = value[2] if symbol is None else value
            crossing = [used for used in expr.free_symbols if defined_in.get(used, number) < number
                        and used not in slots]
            for used in sorted(crossing, key=sp.default_sort_key):   # sympy.ordered's order of symbols
                slots[used] = f"w[{len(slots)}]"
    return slots


def _part_lines(chunk, slots: dict, printer: ArrayPrinter, c_type: str = "double",
                value_of=None) -> tuple[str, ...]:
    """The C statements of one part: outputs, work-array slots and local constants of type `c_type`,
    each value printed by `value_of` (default: the printer; the lane-wide printer passes its own)."""
    value_of = printer.doprint if value_of is None else value_of
    lines = []
    for symbol, value in chunk:
        if symbol is None:
            out, k, expr = value
            lines.append(f"    {out}[{k}] = {value_of(expr)};")
        elif symbol in slots:
            lines.append(f"    {slots[symbol]} = {value_of(value)};")
        else:
            lines.append(f"    const {c_type} {printer.doprint(symbol)} = {value_of(value)};")
    return tuple(lines)


def _call_argument(text: str):
    """The argument of a call from the text after its opening parenthesis (``a)``: ``a``), when the
    call is the whole expression; else None."""
    depth = 1
    for position, character in enumerate(text):
        depth += {"(": 1, ")": -1}.get(character, 0)
        if depth == 0 and position < len(text) - 1:
            return None
    return text[:-1]


def paired_sincos(lines: list[str], c_type: str = "double", call: str = "fa_") -> list[str]:
    """`lines` with each pair of locals ``s = fa_sin(a)``, ``c = fa_cos(a)`` of one argument computed
    by one ``fa_sincos(a, &s, &c)`` (`call` the functions' prefix, `c_type` the locals' type): the
    reduction of the argument is done once (templates/sincos.c.tmpl), the values are the same."""
    pattern = re.compile(rf"    const {c_type} (\w+) = {call}(sin|cos)\((.*)\);")
    calls = {}
    for number, line in enumerate(lines):
        match = pattern.fullmatch(line)
        argument = match and _call_argument(match.group(3) + ")")
        if argument:
            calls.setdefault(argument, {}).setdefault(match.group(2), (number, match.group(1)))
    out = list(lines)
    for argument, found in calls.items():
        if len(found) == 2:
            (first, sine), (second, cosine) = found["sin"], found["cos"]
            out[min(first, second)] = f"    {c_type} {sine}, {cosine};\n    {call}sincos({argument}, &{sine}, &{cosine});"
            out[max(first, second)] = None
    return [line for line in out if line is not None]


def sincos_source(lanes: bool = False) -> str:
    """flexarm's sine and cosine (templates/sincos.c.tmpl) for a translation unit: ``fa_sincos``,
    ``fa_sin``, ``fa_cos`` on doubles, or with `lanes` their vector versions for the wide code."""
    return _template("sincos.c.tmpl").substitute(real="VD" if lanes else "double", lanes=int(lanes),
                                                 core="lane_fa_sincos_core" if lanes else "fa_sincos_core")


def _signature(prefix: str, routine: Routine, part: str = "") -> str:
    args = [ARGUMENT_DECLARATIONS[a] for a in INPUT_ARRAYS if a in routine.inputs]
    if part:
        args.append("double *restrict w")
    args.append(OUTPUT_DECLARATIONS[routine.name])
    return f"void {prefix}gen_{routine.name}{part}({', '.join(args)})"


def public_declaration(signature: str) -> str:
    """The header's prototype of a definition's signature: without ``restrict`` (not C++, not C89;
    a parameter's qualifiers do not change the function's type, so the definitions keep it) and with
    the inertia output called ``packed`` (``I`` is a macro of <complex.h>)."""
    return signature.replace("*restrict ", "*").replace("double *I", "double *packed") + ";"


def hot_routines(chain) -> tuple[str, ...]:
    """The routine accel evaluates at every stage: the articulated solve's S and Re (``chain``) when
    the model has a :class:`.chain.ChainLayout`, else I and Re (``dynamics``). Its parts get the AVX2
    copies (``<prefix>CLONES``) and the full optimisation level; every other routine (kinematics,
    link loads, the mass matrix, rhs, ...) runs once per sample or call, so its files are
    :attr:`flexarm.compile.CSources.cold_sources` (a lower level, one copy): for 10 links x 3 modes
    that halves the compiler's time, and -O1 code of these routines runs no more instructions."""
    return ("chain",) if chain is not None else ("dynamics",)


def cloned_routines(chain) -> tuple[str, ...]:
    """The routines whose parts get the AVX2 copies: the hot ones and ``dynamics`` (I and Re), which
    a prescribed joint's partitioned solve evaluates at every stage on either path. On the articulated
    path it stays in cold files: its AVX2 copy at -O1 runs as few instructions as at -O3 (10 links x
    3 modes, a prescribed run: 9 % fewer than without the copy either way) at less than half the
    compile time."""
    return (*hot_routines(chain), "dynamics") if chain is not None else hot_routines(chain)


FILE_BYTES = 200_000
"""A translation unit of part functions holds parts up to about this size (one part at least): the
files compile in parallel, the largest first, so none should hold a large share of the work."""


def print_routine(prefix: str, routine: Routine, statements_per_part: int, clones: bool = False):
    """C definitions of one routine: its parts, and the function that calls them in order; with
    `clones` the parts also get the AVX2 copies (see :func:`cloned_routines`).

    Returns
    -------
    parts : list of (declaration, definition) of the part functions
    main : str, the definition of ``{prefix}gen_{routine.name}``
    work_size : int, number of doubles in the work array
    """
    chunks = _split(routine, statements_per_part)
    slots = _work_slots(chunks)
    printer = ArrayPrinter({**routine.input_slots(), **slots})
    call_args = [a for a in INPUT_ARRAYS if a in routine.inputs] + ["w"] + \
        [o.split("*restrict ")[1] for o in OUTPUT_DECLARATIONS[routine.name].split(", ")]
    parts, calls = [], []
    for number, chunk in enumerate(chunks):
        signature = _signature(prefix, routine, f"_part{number}")
        body = "\n".join(paired_sincos(list(_part_lines(chunk, slots, printer))))
        attribute = f"{prefix}CLONES\n" if clones else ""
        parts.append((public_declaration(signature), f"{attribute}{signature}\n{{\n{body}\n}}\n"))
        calls.append(f"    {prefix}gen_{routine.name}_part{number}({', '.join(call_args)});")
    work = max(len(slots), 1)
    main = (f"{_signature(prefix, routine)}\n{{\n    double w[{work}];\n" + "\n".join(calls) + "\n}\n")
    return parts, main, work


def _limit_indices(meta) -> list[int]:
    """Per joint, the index in p of its torque limit ``taumax{i}``, or -1 for a joint without one."""
    names = [entry[0] for entry in meta["parameters"]]
    return [names.index(f"taumax{i}") if f"taumax{i}" in names else -1
            for i in range(1, meta["n_links"] + 1)]


SCALAR_ENSEMBLE = """int {prefix}simulate_batch_w{width}(int n, const double *p, const double *y0, const int *knot_offsets,
                                  const double *knot_times, const double *knot_values, const int *zoh,
                                  const {prefix}controller *controls, const double *rtol, const double *atol,
                                  const {prefix}sim_options *options, double *samples, {prefix}sim_report *reports)
{{
    return {prefix}simulate_batch(n, p, y0, knot_offsets, knot_times, knot_values, zoh, controls, rtol, atol,
                                  options, samples, reports);
}}
"""
"""The ensemble's entry point for a compiler without vector extensions: the runs one by one."""


def _template(name: str) -> Template:
    return Template(resources.files("flexarm.templates").joinpath(name).read_text())


LINEARIZE_DOC = ("/* Linearisation: dxdd_dx, dxdd_dxd [ndof*ndof] and dxdd_dtau [ndof*nlinks], row-major\n"
                 " * (row = acceleration, column = variable). Returns 0 or the failing pivot + 1. */\n")
LINEARIZE_DECLARATION = ("int {prefix}linearize(const double *x, const double *xd, const double *tau, "
                         "const double *p, double *dxdd_dx, double *dxdd_dxd, double *dxdd_dtau);")


def stack_doubles(meta: dict, work: int) -> int:
    """A bound of the doubles in stack arrays along any call chain of the emitted C: the packed
    inertia matrix, the integrator's stages (at most 16 + 9 state vectors live at once, and a few
    more coordinate and joint vectors) and the largest work array of a generated routine; or the
    ensemble integrator's, the same for 4 lanes at once."""
    ndof, n_links = meta["ndof"], meta["n_links"]
    scalar = ndof * (ndof + 1) // 2 + 30 * 2 * ndof + 8 * n_links + work
    # an ensemble of 4 lanes: its group (parameters, 4 states), 20 stage vectors and the wide
    # accelerations' packed matrix and work array, 4 doubles each, and a lane's scalar chain
    packed = ndof * (ndof + 1) // 2
    ensemble = 4 * (len(meta["parameters"]) + 24 * 2 * ndof + packed + work + n_links) + scalar
    return max(scalar, ensemble)


def layout_comment(meta: dict, linearise: bool = False) -> str:
    """Human-readable layout of every array, for the header's opening comment."""
    lines = [f" * x, xd  [{meta['ndof']}]: " + ", ".join(meta["coordinates"]),
             f" * tau     [{meta['n_links']}]: joint torques tau1..tau{meta['n_links']} [N m]",
             f" * I       [{meta['ndof']}*{meta['ndof']}]: inertia matrix, row-major, symmetric",
             f" * Re      [{meta['ndof']}]: right-hand side of I xdd = Re",
             " * energy  [2]: kinetic, potential [J]",
             f" * tips    [{meta['n_links']}*3]: base-frame x, y, z of each link's deformed tip [m]",
             f" * poses   [{meta['n_links']}*16]: base-frame 4x4 pose of each link's tip frame (the last: the "
             "end effector), row-major [m]",
             f" * frame_velocities [{meta['n_links']}*6]: per tip frame, base frame: v [m/s], omega [rad/s]",
             f" * ee_jacobian [6*{meta['ndof']}]: end effector's v (rows 0-2) and omega (rows 3-5), base frame, "
             "per coordinate rate, row-major",
             f" * tip_accelerations [{meta['n_links']}*9]: per tip: a (base frame), a - g (base frame), "
             "a - g (tip frame) [m/s^2]",
             f" * angular_accelerations [{meta['n_links']}*3]: per tip frame, base frame: alpha [rad/s^2]",
             f" * point_kinematics [{meta['n_links']}*24]: per link, of the point of pt: position, v, a, a - g, "
             "a - g (section frame), omega, omega (section frame), alpha (generator/kinematics.py)",
             f" * link_loads [{meta['n_links']}*18]: per link, its frame: the outboard's force [N] and moment "
             "[N m] on its tip, a - g of its origin [m/s^2], omega [rad/s], alpha [rad/s^2], "
             "the line's acceleration per eta [1/s^2]"]
    if linearise:
        lines.append(f" * dxdd_dx, dxdd_dxd [{meta['ndof']}*{meta['ndof']}], dxdd_dtau [{meta['ndof']}*"
                     f"{meta['n_links']}]: Jacobians of xdd, row-major")
    wrapped = []
    for line in lines:
        while len(line) > 100:
            cut = line.rfind(", ", 0, 100) + 1
            wrapped.append(line[:cut])
            line = " *           " + line[cut:].lstrip()
        wrapped.append(line)
    return "\n".join(wrapped + _parameter_lines(meta["parameters"]))


def _parameter_lines(parameters) -> list[str]:
    """One comment line per entry of p: index, name, unit, meaning (flexarm.parameter_table)."""
    slot_width = len(f"p[{len(parameters) - 1}]")
    name_width = max(len(name) for name, _, _ in parameters)
    unit_width = max(len(unit) for _, unit, _ in parameters) + 2
    lines = [f" * p       [{len(parameters)}]: runtime parameters (name, unit, meaning):"]
    lines += [f" *   {f'p[{n}]':<{slot_width}}  {name:<{name_width}}  {f'[{unit}]':<{unit_width}}  {meaning}"
              for n, (name, unit, meaning) in enumerate(parameters)]
    return lines


ACCEL_LDLT = """int ${prefix}accel(const double *x, const double *xd, const double *tau, const double *p, double *xdd)
{
    double packed[NPACKED];
    ${prefix}gen_dynamics(x, xd, tau, p, packed, xdd);
    return ldlt_solve(packed, xdd);
}
"""
ACCEL_CHAIN = """$solver
int ${prefix}accel(const double *x, const double *xd, const double *tau, const double *p, double *xdd)
{
    double S[$size], re[NDOF];
    ${prefix}gen_chain(x, xd, tau, p, S, re);
    const int status = chain_solve(S, re, xdd);
    if (status)
        return status;
    double sum = 0.0;
    for (int i = 0; i < NDOF; ++i)
        sum += xdd[i];
    return isfinite(sum) ? 0 : ${prefix}ACCEL_NOT_FINITE;
}
"""


def accel_source(prefix: str, chain) -> str:
    """C of ``{prefix}accel``: the L D L^T of the assembled I, or with a :class:`.chain.ChainLayout`
    the articulated solve of ``templates/chain_solve.c.tmpl`` on the output S of ``gen_chain``."""
    if chain is None:
        return Template(ACCEL_LDLT).substitute(prefix=prefix)
    per_link = {key: ", ".join(str(link[key]) for link in chain.links) for key in chain.links[0]}
    modes = [link["modes"] for link in chain.links]
    solver = _template("chain_solve.c.tmpl").substitute(
        per_link, prefix=prefix, dim=chain.dim, ncols=chain.block, mmax=max(1, max(modes)),
        uniform=modes[0] if len(set(modes)) == 1 else -1)
    return Template(ACCEL_CHAIN).substitute(prefix=prefix, solver=solver, size=max(chain.size, 1))


def print_model(routines: dict, meta: dict, statements_per_part: int = 1500, chain=None) -> CSources:
    """All C sources of a model.

    Parameters
    ----------
    routines : dict of str to Routine
    meta : dict
        ``name``, ``key``, ``generator_version``, ``ndof``, ``n_links``, ``coordinates``, ``parameters``
        ([name, unit, meaning] of each entry of p).
    statements_per_part : int
        Largest number of statements in one C function.
    chain : ChainLayout, optional
        The layout of the ``chain`` routine's output S: accel solves by the articulated elimination.
    """
    from .wide_printer import WIDTHS, lane_prefix, wide_sources   # it imports this module

    prefix = c_prefix(meta["name"])
    header_name = prefix.rstrip("_") + ".h"
    all_parts, hot_parts, cold_parts, mains, work = [], [], [], [], 0
    for routine in routines.values():
        hot = routine.name in hot_routines(chain)
        parts, main, routine_work = print_routine(prefix, routine, statements_per_part,
                                                  routine.name in cloned_routines(chain))
        all_parts += parts
        (hot_parts if hot else cold_parts).extend(definition for _, definition in parts)
        mains.append(main)
        work = max(work, routine_work)
    linearise = routines.get("linearise")
    fields = dict(prefix=prefix, header_name=header_name, name=meta["name"], key=meta["key"],
                  version=meta["generator_version"], ndof=meta["ndof"], n_links=meta["n_links"],
                  n_params=len(meta["parameters"]), stack_doubles=stack_doubles(meta, work),
                  point_parameters=len(routines["point_kinematics"].input_symbols[-1]),
                  layout=layout_comment(meta, linearise is not None),
                  guard=prefix.upper() + "H", part_declarations="\n".join(d for d, _ in all_parts),
                  joint_indices=", ".join(str(i) for i in meta["joint_indices"]),
                  motor_indices=", ".join(str(i) for i in meta["motor_indices"]),
                  input_indices=", ".join(str(i) for i in meta["input_indices"]),
                  limit_indices=", ".join(str(i) for i in _limit_indices(meta)),
                  linearise_cdef=LINEARIZE_DECLARATION.format(prefix=prefix) if linearise else "",
                  linearise_declarations=(LINEARIZE_DOC + LINEARIZE_DECLARATION.format(prefix=prefix) + "\n"
                                          + public_declaration(_signature(prefix, linearise)))
                  if linearise else "")
    fields.update(template=_template, wide_declarations=_template("wide_declarations.tmpl").substitute(fields))
    fields.update(ensembles="".join(_template("ensemble.c.tmpl").substitute(
                      fields, width=width, avx2=int(width == 4), ens=f"ens{width}_",
                      lanes=lane_prefix(prefix, width)) for width in WIDTHS),
                  scalar_ensembles="".join(SCALAR_ENSEMBLE.format(prefix=prefix, width=width) for width in WIDTHS))
    wide_units = wide_sources(prefix, routines["dynamics"], fields, statements_per_part)
    header = _template("model.h.tmpl").substitute(fields)
    cdef = _template("model.cdef.tmpl").substitute(fields)
    sources = [(prefix + "model.c", _template("model.c.tmpl").substitute(
        fields, routines="\n".join(mains), ldlt=ldlt_source(prefix, meta["ndof"]), accel=accel_source(prefix, chain))),
               (prefix + "integrator.c", _template("integrator.c.tmpl").substitute(fields))]
    sources += wide_units
    if linearise:
        sources.append((prefix + "linearise.c", _template("linearise.c.tmpl").substitute(fields)))
    hot_files, cold_files = _part_files(hot_parts), _part_files(cold_parts)
    for number, definitions in enumerate(hot_files + cold_files):
        sources.append((f"{prefix}parts{number}.c", f'/* Generated by flexarm: part functions of {meta["name"]}. */\n'
                        f'#include <math.h>\n#include "{header_name}"\n\n' + sincos_source() + "\n"
                        + "\n".join(definitions)))
    cold = tuple(name for name, _ in sources[len(sources) - len(cold_files):])
    return CSources(name=meta["name"], header_name=header_name, header=header, sources=tuple(sources),
                    cdef=cdef, cold_sources=cold)


def _part_files(definitions) -> list[list[str]]:
    """`definitions` in order, packed into files of about :data:`FILE_BYTES` each."""
    files, size = [], FILE_BYTES
    for definition in definitions:
        if size + len(definition) > FILE_BYTES:
            files.append([])
            size = 0
        files[-1].append(definition)
        size += len(definition)
    return files
