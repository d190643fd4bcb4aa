"""Long arms (issue 15): what grows with the number of links, and what the articulated solve buys.

For planar arms of 2..10 links with 3 modes (and spatial arms with y and z modes, joint 2 twisted):
the operations by output group (the inertia matrix I alone, the rest of the dynamics routine = Re, the
articulated solve's quantities S with Re), derive / optimise / print / compile seconds (fresh build
directories, nothing cached), and the acceleration's cost per state in the C batch, measured in turns
with the default arm's (medians; the ratio is what to quote on a loaded machine). With ``--both`` every
arm is built with both solves (the articulated elimination and the L D L^T of the assembled I; the
generator's threshold overridden in this process only) and timed in the same turns: where they
cross is what ``flexarm.structure.articulated_solve`` encodes. With
``--callgrind`` one acceleration is split by instruction counts (valgrind, repeatable under load):
the generated routine against the solve, for both paths. Exponents are least-squares slopes of
log(value) against log(links).

Run: ``.venv/bin/python benchmarks/long_arms.py [--links 2 4 6 8 10] [--spatial 2 4] [--both]
[--callgrind] [--json out.json]``
"""
from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import statistics
import subprocess
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import flexarm
import flexarm.structure as structure_module
from flexarm.arms import default_arm
from generation import machine, random_states


def spatial_arm(n_links: int, n_modes: int = 2):
    """n_modes y and n_modes z modes per link, joint 2 twisted by pi/2."""
    robot = default_arm(n_links, n_modes, ("y", "z"))
    joints = tuple(replace(j, alpha=math.pi / 2) if i == 1 else j for i, j in enumerate(robot.joints))
    return replace(robot, name=f"spatial-{n_links}link-{n_modes}yz", joints=joints)


def build(robot, directory: Path, solve: str | None = None):
    """A fresh build of `robot`: the generator's choice of solve, or ``solve="articulated"`` /
    ``"L D L^T"`` forced (the threshold lowered or raised in this process while it builds; the
    choice is part of the cache key)."""
    saved = structure_module.ARTICULATED_MIN_NDOF
    if solve is not None:
        structure_module.ARTICULATED_MIN_NDOF = 1 if solve == "articulated" else 1 << 30
    try:
        start = time.perf_counter()
        model = flexarm.build(robot, build_dir=directory)
        return model, time.perf_counter() - start
    finally:
        structure_module.ARTICULATED_MIN_NDOF = saved


def ldlt_flops(ndof: int) -> int:
    """Multiplications, subtractions and divisions of the L D L^T factorisation and substitution."""
    factor = sum(2 * j + 1 + (ndof - j - 1) * (2 * j + 1) for j in range(ndof))
    return factor + 2 * ndof * (ndof - 1) + ndof


def per_state_turns(models: dict, states: dict, rounds: int, repeat: int) -> dict:
    """Median seconds per state of each model's accel_batch, the models taking turns each round."""
    samples = {name: [] for name in models}
    for _ in range(rounds):
        for name, model in models.items():
            best = math.inf
            for _ in range(repeat):
                start = time.process_time()
                model.accel_batch(*states[name])
                best = min(best, time.process_time() - start)
            samples[name].append(best / len(states[name][0]))
    return {name: statistics.median(values) for name, values in samples.items()}


DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "HEADER"
int main(int argc, char **argv)
{
    int n = atoi(argv[1]);
    static double buffer[1 << 20];
    FILE *f = fopen(argv[2], "rb");
    size_t got = fread(buffer, sizeof(double), sizeof buffer / sizeof(double), f);
    fclose(f);
    (void)got;
    const double *p = buffer, *x = p + NPARAMS, *xd = x + n * NDOF, *tau = xd + n * NDOF;
    double xdd[NDOF], sink = 0.0;
    for (int s = 0; s < n; ++s) {
        if (PREFIXaccel(x + s * NDOF, xd + s * NDOF, tau + s * NLINKS, p, xdd))
            return 2;
        sink += xdd[0];
    }
    printf("%g\n", sink);
    return 0;
}
"""


def callgrind_split(model, states, count: int = 20) -> dict:
    """Instructions per acceleration (valgrind --tool=callgrind over `count` states): the whole of
    accel, the generated routine's part functions it calls (gen_chain or gen_dynamics; they are in
    other translation units, so never inlined) and the rest, the solve. The model's own C files are
    compiled (gcc -O3) with a small driver program."""
    if shutil.which("valgrind") is None:
        return {"callgrind": "valgrind not found"}
    info = model.info
    directory = info.directory
    header = next(p for p in directory.glob("*.h"))
    prefix = header.stem + "_"
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        driver = scratch / "driver.c"
        driver.write_text(DRIVER.replace("HEADER", str(header)).replace("PREFIX", prefix)
                          .replace("NPARAMS", str(len(model.parameters)))
                          .replace("NDOF", f"{prefix}NDOF").replace("NLINKS", f"{prefix}NLINKS"))
        sources = [str(p) for p in directory.glob(f"{prefix}*.c") if "integrator" not in p.name]
        program = scratch / "driver"
        subprocess.run(["gcc", "-O3", "-g", "-std=gnu99", f"-I{directory}", str(driver), *sources,
                        "-o", str(program), "-lm"], check=True)
        x, xd, tau = (np.ascontiguousarray(a[:count]) for a in states)
        data = scratch / "states.bin"
        np.concatenate([model.parameters, x.ravel(), xd.ravel(), tau.ravel()]).tofile(data)
        out = scratch / "callgrind.out"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", str(program),
                        str(count), str(data)], check=True, capture_output=True)
        text = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(out)], check=True,
                              capture_output=True, text=True).stdout
    inclusive = {}
    for line in text.splitlines():
        match = re.match(r"\s*([\d,]+)\s+\(\s*[\d.]+%\)\s+\S*?:(\S+)", line) or \
            re.match(r"\s*([\d,]+)\s+\S*?:(\S+)", line)
        if match:
            inclusive.setdefault(match.group(2), int(match.group(1).replace(",", "")))
    accel = inclusive.get(f"{prefix}accel", 0) / count
    routine = "gen_chain_part" if f"{prefix}gen_chain_part0" in inclusive else "gen_dynamics_part"
    generated = sum(v for k, v in inclusive.items() if k.startswith(prefix + routine)) / count
    return {"accel_instructions": accel, "generated_instructions": generated,
            "solve_instructions": accel - generated}


def routine_ops(model) -> dict:
    """Operations of each generated routine (the build's model.json)."""
    return json.loads((model.info.directory / "model.json").read_text())["op_count"]


def case_row(name: str, model, seconds: float, path: str) -> dict:
    ops = routine_ops(model)
    dynamics, inertia = ops.get("dynamics", 0), ops.get("mass_matrix", 0)
    return {"case": name, "path": path, "links": model.n_links, "ndof": model.ndof,
            "ops_I": inertia, "ops_Re": dynamics - inertia, "ops_chain": ops.get("chain"),
            "solve_flops": None if "chain" in ops else ldlt_flops(model.ndof), "end_to_end": seconds,
            **{k: model.info.timings.get(k) for k in ("derive", "optimise", "print", "compile")}}


def exponent(n, y) -> float:
    """Least-squares slope of log y against log n."""
    return float(np.polyfit(np.log(n), np.log(y), 1)[0])


def markdown(rows: list[dict]) -> str:
    head = ("| case | solve | ndof | ops I | ops Re | ops chain (S, Re) | L D L^T flops | derive s | optimise s "
            "| print s | compile s | µs/state | × default | instr. generated | instr. solve |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    body = []
    for r in rows:
        body.append(f"| {r['case']} | {r['path']} | {r['ndof']} | {r['ops_I']} | {r['ops_Re']} | "
                    f"{r['ops_chain'] or ''} | {r['solve_flops'] or ''} | {r['derive']:.1f} | {r['optimise']:.1f} | "
                    f"{r['print']:.1f} | {r['compile']:.1f} | {r['per_state_us']:.2f} | {r['ratio']:.1f} | "
                    f"{r.get('generated_instructions', 0):.0f} | {r.get('solve_instructions', 0):.0f} |")
    return "\n".join([head, *body])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--links", type=int, nargs="*", default=[2, 4, 6, 8, 10])
    parser.add_argument("--spatial", type=int, nargs="*", default=[2, 4])
    parser.add_argument("--both", action="store_true",
                        help="build every arm with both solves (else: the generator's choice)")
    parser.add_argument("--callgrind", action="store_true")
    parser.add_argument("--states", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    cases = [(f"planar {n} links, 3 modes", default_arm(n, 3)) for n in args.links]
    cases += [(f"spatial {n} links, 2 y + 2 z modes", spatial_arm(n)) for n in args.spatial]
    rows, models = [], {}
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        default, _ = build(default_arm(2, 3), scratch / "default")
        models["default"] = default
        for number, (name, robot) in enumerate(cases):
            variants = ["articulated", "L D L^T"] if args.both else [None]
            for variant, solve in enumerate(variants):
                model, seconds = build(robot, scratch / f"{number}-{variant}", solve)
                path = "articulated" if "chain" in routine_ops(model) else "L D L^T"
                rows.append(case_row(name, model, seconds, path))
                models[(name, path)] = model
        states = {key: random_states(model, args.states) for key, model in models.items()}
        per_state = per_state_turns(models, states, args.rounds, 3)
        for row in rows:
            model = models[(row["case"], row["path"])]
            row["per_state_us"] = per_state[(row["case"], row["path"])] * 1e6
            row["ratio"] = per_state[(row["case"], row["path"])] / per_state["default"]
            if args.callgrind:
                row.update(callgrind_split(model, states[(row["case"], row["path"])]))
        default_us = per_state["default"] * 1e6
    info = machine()
    load = Path("/proc/loadavg").read_text().split()[:3]
    print(f"Machine: {info['cpu']}, {info['cores']} cores, {info['compiler']}; load average {' '.join(load)}")
    print(f"Default arm (2 links, 3 modes): {default_us:.3f} µs per state (CPU time, medians of turns)\n")
    print(markdown(rows))
    planar = [r for r in rows if r["case"].startswith("planar")]
    fits = {}
    for path in sorted({r["path"] for r in planar}):
        group = [r for r in planar if r["path"] == path]
        if len(group) >= 2:
            n = [r["links"] for r in group]
            fits[path] = {key: exponent(n, [r[key] for r in group])
                          for key in ("per_state_us", "optimise", "compile")}
    print("\nFitted exponents (value ~ links^k, planar rows of each solve):")
    for path, values in fits.items():
        print(f"- {path}: " + ", ".join(f"{k} {v:.2f}" for k, v in values.items()))
    if args.json:
        args.json.write_text(json.dumps({"machine": info, "load": load, "default_us": default_us,
                                         "rows": rows, "exponents": fits}, indent=2, default=str))


if __name__ == "__main__":
    main()
