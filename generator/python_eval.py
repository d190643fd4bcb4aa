"""Python evaluation of generated routines: the same expressions as the C, run by the interpreter.

In: a :class:`~.optimise.Routine`. Out: a Python function of the routine's input arrays that returns
its outputs as numpy arrays. It prints the very statements the C printer prints, with SymPy's Python
printer, so comparing it with the compiled C checks the C printing, compilation and calling chain (and
gives the "numpy evaluation of our own expressions" the benchmark compares against).
"""
from __future__ import annotations

import math
import re

import numpy as np
from sympy.printing.pycode import PythonCodePrinter

from .optimise import Routine


class _ArrayPrinter(PythonCodePrinter):
    def _print_Symbol(self, expr):
        match = re.fullmatch(r"(x|xd|xdd|tau|p)_(\d+)", expr.name)
        return f"{match.group(1)}[{match.group(2)}]" if match else f"v_{expr.name}"


def python_source(routine: Routine) -> str:
    """Source of ``def <name>(inputs...)`` returning a dict of output arrays."""
    printer = _ArrayPrinter({"fully_qualified_modules": True})
    sizes = {}
    for out, k, _ in routine.outputs:
        sizes[out] = max(sizes.get(out, 0), k + 1)
    lines = [f"def {routine.name}({', '.join(routine.inputs)}):"]
    lines += [f"    {out} = numpy.zeros({size})" for out, size in sizes.items()]
    lines += [f"    {printer.doprint(s)} = {printer.doprint(e)}" for s, e in routine.statements]
    lines += [f"    {out}[{k}] = {printer.doprint(e)}" for out, k, e in routine.outputs]
    lines.append("    return {" + ", ".join(f"{out!r}: {out}" for out in sizes) + "}")
    return "\n".join(lines) + "\n"


def python_function(routine: Routine):
    """The routine as a Python function of its input arrays, in the order of ``routine.inputs``."""
    namespace = {"math": math, "numpy": np}
    exec(compile(python_source(routine), f"<flexarm {routine.name}>", "exec"), namespace)
    return namespace[routine.name]
