"""Cost of the analytic linearisation build (gen-arm --jacobians): the acceleration recursion against
the assembled I xdd - Re it replaced (issue 12).

Both variants differentiate the residual r = I(x) xdd - Re(x, xd, tau) in forward mode with the same
``_Tangents``; they differ in how r is written: "recursion" is :mod:`flexarm.generator.inverse_dynamics`
(what ``--jacobians`` builds), "assembled" the previous generator's residual, the packed entries of I
times xdd minus Re, every assignment of the derivation differentiated (reproduced here, for the
comparison only). Each build runs in its own process into a fresh build directory (nothing cached),
the variants interleaved case by case; it reports the operations of the routine ``linearise``, of the
whole build, and the CPU time (process plus the compiler's) and wall time of the build.

Run: ``.venv/bin/python benchmarks/jacobian_build.py [--cases default,spatial3] [--json out.json]``
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

import sympy as sp

import flexarm
from flexarm.arms import default_arm
from flexarm.generator import jacobian
from flexarm.generator.derivation import Derivation
from flexarm.generator.inverse_dynamics import make_residual_inputs

CASES = {
    "default": ("the default arm: 2 links, 3 y modes", lambda: default_arm(2, 3)),
    "spatial3": ("3 links, 2 y and 2 z modes per link", lambda: default_arm(3, 2, ("y", "z"))),
}
VARIANTS = ("assembled", "recursion")


def assembled_jacobian_derivation(derivation: Derivation) -> Derivation:
    """The previous generator's Jacobians: r = (packed I) xdd - Re, all assignments differentiated."""
    inputs = make_residual_inputs(derivation)
    tangents = jacobian._Tangents(inputs.x + inputs.xd + inputs.tau, dict(derivation.assignments))
    for symbol, expr in derivation.assignments:
        tangents.assign(symbol, expr)

    def define(name, expr):
        symbol = tangents.rec.scalar(name, expr)
        if symbol.is_Symbol and symbol not in tangents.of:
            tangents.assign(symbol, expr)
        return symbol

    n = len(inputs.x)
    packed = [define(f"I_{k}", e) for k, e in enumerate(derivation.outputs["I"])]
    re = [define(f"Re_{k}", e) for k, e in enumerate(derivation.outputs["Re"])]
    entry = lambda r, c: packed[r * (r + 1) // 2 + c] if c <= r else packed[c * (c + 1) // 2 + r]
    residual = [define(f"r_{r}", sp.Add(*[entry(r, c) * inputs.xdd[c] for c in range(n)]) - re[r])
                for r in range(n)]
    outputs = {"drdx": [d for e in residual for d in tangents.column(e, inputs.x)],
               "drdxd": [d for e in residual for d in tangents.column(e, inputs.xd)],
               "dReDtau": [-d for e in residual for d in tangents.column(e, inputs.tau)]}
    return Derivation(derivation.structure, inputs, tuple(derivation.assignments) + tuple(tangents.rec.assignments),
                      outputs)


def build_once(case: str, variant: str) -> dict:
    """One --jacobians build of ``case`` with ``variant``, in this process, into a fresh directory."""
    if variant == "assembled":
        jacobian.jacobian_derivation = assembled_jacobian_derivation
    robot = CASES[case][1]()
    wall, cpu = time.perf_counter(), time.process_time()
    with tempfile.TemporaryDirectory() as build_dir:
        model = flexarm.build(robot, build_dir=build_dir, jacobians=True)
        op_count = json.loads((model.info.directory / "model.json").read_text())["op_count"]
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"case": case, "variant": variant, "ndof": model.ndof, "linearise_ops": op_count["linearise"],
            "dynamics_ops": op_count["dynamics"], "total_ops": sum(op_count.values()),
            "cpu_s": time.process_time() - cpu + children.ru_utime + children.ru_stime,
            "wall_s": time.perf_counter() - wall,
            "timings": {k: round(v, 2) for k, v in model.info.timings.items() if isinstance(v, float)}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}")
    parser.add_argument("--json", help="also write the figures and the machine to this file")
    parser.add_argument("--one", nargs=2, metavar=("CASE", "VARIANT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(build_once(*args.one)))
        return
    rows = []
    for case in args.cases.split(","):
        for variant in VARIANTS:   # interleaved: each case's two builds follow each other
            run = subprocess.run([sys.executable, __file__, "--one", case, variant], check=True,
                                 capture_output=True, text=True)
            rows.append(json.loads(run.stdout.splitlines()[-1]))
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    machine = {"platform": platform.platform(), "processor": platform.processor(), "cpus": os.cpu_count(),
               "python": platform.python_version(), "load_after": os.getloadavg()}
    print("| arm | ndof | variant | linearise ops | build ops | build CPU s | build wall s |\n|---|---:|---|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {CASES[r['case']][0]} | {r['ndof']} | {r['variant']} | {r['linearise_ops']:,} | "
              f"{r['total_ops']:,} | {r['cpu_s']:.1f} | {r['wall_s']:.1f} |")
    print(f"load average after: {machine['load_after']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "machine": machine}, f, indent=1)


if __name__ == "__main__":
    main()
