"""flexarm.generator: the SymPy stages of the pipeline (derivation -> optimisation -> C printing).

Only :func:`generate_sources` is needed by the rest of flexarm; it is imported lazily so that
``import flexarm`` never imports SymPy.
"""
from __future__ import annotations

import time


def generate_sources(structure, meta: dict, stats: dict | None = None, progress=None,
                     statements_per_part: int = 1500, jacobians: bool = False):
    """Derive, optimise and print the C sources of a model structure.

    Parameters
    ----------
    structure : flexarm.structure.Structure
    meta : dict
        Model metadata for the printed header (see :func:`.c_printer.print_model`).
    stats : dict, optional
        Filled with ``derive``, ``optimise``, ``print`` seconds and ``op_count``.
    progress : callable(str), optional
        Told when each stage starts.
    jacobians : bool
        Also generate the analytic linearisation (``linearize``: d xdd/dx, d xdd/dxd, d xdd/dtau).

    Returns
    -------
    flexarm.compile.CSources
    """
    from .c_printer import print_model
    from .derivation import derive
    from .jacobian import jacobian_derivation
    from .link_loads import link_loads_derivation
    from .optimise import make_routine, make_routines

    stats = {} if stats is None else stats
    report = progress or (lambda message: None)
    clock = time.perf_counter()
    report("deriving the recursive Gibbs-Appell equations")
    derivation = derive(structure)
    stats["derive"], clock = time.perf_counter() - clock, time.perf_counter()
    report("optimising expressions (common subexpressions)")
    routines = make_routines(derivation)
    routines["link_loads"] = make_routine(link_loads_derivation(derivation), "link_loads")
    if jacobians:
        report("differentiating for the linearisation (forward mode)")
        routines["linearise"] = make_routine(jacobian_derivation(derivation), "linearise")
    stats["op_count"] = {name: routine.op_count for name, routine in routines.items()}
    stats["optimise"], clock = time.perf_counter() - clock, time.perf_counter()
    report("printing C")
    sources = print_model(routines, dict(meta, op_count=stats["op_count"]), statements_per_part,
                          chain=derivation.chain)
    stats["print"] = time.perf_counter() - clock
    return sources
