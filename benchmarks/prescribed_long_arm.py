"""A long arm's gen_dynamics with and without its AVX2 copies: compile time and a prescribed run.

On the articulated path accel evaluates gen_chain, but a prescribed joint's partitioned solve
evaluates gen_dynamics (I and Re) at every stage; `generator.c_printer.cloned_routines` gives it the
AVX2 copies there, in its cold (-O1) files. This measures that choice against the build without the
copies ("one copy", main's before it): the routines are generated once and printed both ways, each
build compiled fresh with the default flags in turns (the compiler's CPU seconds over all cores and
the wall seconds), then a spin-up of joint 1 with the other joints free under zero torque is timed
in turns (CPU time; min and median), its samples compared bit for bit, and with ``--callgrind`` its
instructions in ``simulate_prescribed`` and ``gen_dynamics`` counted (valgrind; repeatable under
load).

Run: ``.venv/bin/python benchmarks/prescribed_long_arm.py [--links 10] [--spatial] [--rounds 2]
[--turns 11] [--callgrind]``
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import flexarm
import flexarm.generator.c_printer as c_printer
from flexarm.arms import default_arm
from flexarm.build import MODEL_FILE, STATEMENTS_PER_PART, key_material, model_meta, robot_to_dict
from flexarm.compile import CompilerOptions, DEFAULT_FLAGS, build_model, cache_key
from flexarm.generator.derivation import derive
from flexarm.generator.link_loads import link_loads_derivation
from flexarm.generator.optimise import make_routine, make_routines
from flexarm.prescribed import spin_up
from flexarm.structure import structure_of
from generation import machine
from long_arms import spatial_arm

VARIANTS = {"one copy": c_printer.hot_routines, "AVX2 copies": c_printer.cloned_routines}
"""Which routines get the AVX2 copies in each build (the files' levels are the same in both)."""


def children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def variant_sources(robot, structure, routines, chain, variant: str, options: CompilerOptions):
    """(key material, CSources) of `robot` printed with `variant`'s cloned routines."""
    material = dict(key_material(robot.name, structure), benchmark_variant=variant)
    meta = dict(model_meta(robot.name, structure, cache_key(material, options)),
                op_count={name: routine.op_count for name, routine in routines.items()})
    saved = c_printer.cloned_routines
    c_printer.cloned_routines = VARIANTS[variant]
    try:
        sources = c_printer.print_model(routines, meta, STATEMENTS_PER_PART, chain=chain)
    finally:
        c_printer.cloned_routines = saved
    stored = {"robot": robot_to_dict(robot), "op_count": meta["op_count"]}
    return material, dataclasses.replace(sources, data_files=((MODEL_FILE, json.dumps(stored, indent=1) + "\n"),))


def prescribed_run(model, t_final: float):
    zero = flexarm.constant_torque([0.0] * model.n_links)
    return flexarm.simulate(model, zero, t_final, prescribed={1: spin_up(2.0, 0.2)}, integrator="compiled",
                            output_rate=100.0)


def callgrind(directory: Path, t_final: float) -> dict:
    """Instructions of one prescribed run of the build in `directory` (this script's --one)."""
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "callgrind.out"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, __file__,
                        "--one", str(directory), "--t-final", str(t_final)], check=True, capture_output=True)
        text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(out)], check=True,
                              capture_output=True, text=True).stdout
    counts = {}
    for line in text.splitlines():
        match = re.match(r"\s*([\d,]+)\s+\(\s*[\d.]+%\)\s+\S*?:(\S+)", line)
        if match:
            counts.setdefault(match.group(2), int(match.group(1).replace(",", "")))
    return {"simulate_prescribed": sum(v for k, v in counts.items() if k.endswith("simulate_prescribed.avx2")
                                       or k.endswith("simulate_prescribed.default")),
            "gen_dynamics": sum(v for k, v in counts.items() if k.endswith("_gen_dynamics"))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--links", type=int, default=10)
    parser.add_argument("--spatial", action="store_true", help="2 y + 2 z modes, joint 2 twisted (long_arms.py)")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--turns", type=int, default=11)
    parser.add_argument("--t-final", type=float, default=1.0)
    parser.add_argument("--callgrind", action="store_true")
    parser.add_argument("--one", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        prescribed_run(flexarm.load(args.one), args.t_final)
        return
    robot = spatial_arm(args.links) if args.spatial else default_arm(args.links, 3)
    structure = structure_of(robot)
    derivation = derive(structure)
    routines = make_routines(derivation)
    routines["link_loads"] = make_routine(link_loads_derivation(derivation), "link_loads")
    options = CompilerOptions(flags=DEFAULT_FLAGS)
    sources = {v: variant_sources(robot, structure, routines, derivation.chain, v, options) for v in VARIANTS}
    compiles, models = {v: [] for v in VARIANTS}, {}
    with tempfile.TemporaryDirectory() as scratch:
        for number in range(args.rounds):
            for variant, (material, built_sources) in sources.items():
                cpu, start = children_cpu(), time.perf_counter()
                built = build_model(robot.name, material, lambda s=built_sources: s,
                                    Path(scratch) / f"{number}-{variant.replace(' ', '-')}", options)
                compiles[variant].append((time.perf_counter() - start, children_cpu() - cpu))
                models[variant] = flexarm.load(built.directory)
        runs = {v: prescribed_run(m, args.t_final) for v, m in models.items()}
        first = runs["one copy"]
        same = all(np.array_equal(getattr(r, c), getattr(first, c))
                   for r in runs.values() for c in ("t", "x", "xd", "tau"))
        seconds = {v: [] for v in VARIANTS}
        for _ in range(args.turns):
            for variant, model in models.items():
                start = time.process_time()
                prescribed_run(model, args.t_final)
                seconds[variant].append(time.process_time() - start)
        counts = {v: callgrind(m.info.directory, 0.1) for v, m in models.items()} if args.callgrind else {}
    info = machine()
    print(f"Machine: {info['cpu']}, {info['cores']} cores, {info['compiler']}; load average "
          f"{' '.join(Path('/proc/loadavg').read_text().split()[:3])}")
    print(f"{robot.name}, {structure.ndof} coordinates, articulated path: {derivation.chain is not None}; "
          f"prescribed run: {first.stats}, samples equal bit for bit: {same}\n")
    print("| build | compiler CPU s (wall s) per round | run CPU ms min / median | instructions simulate_prescribed "
          "/ gen_dynamics (0.1 s run) |\n|---|---|---|---|")
    for variant in VARIANTS:
        rounds = ", ".join(f"{cpu:.1f} ({wall:.1f})" for wall, cpu in compiles[variant])
        times = seconds[variant]
        count = counts.get(variant)
        instructions = f"{count['simulate_prescribed']:,} / {count['gen_dynamics']:,}" if count else ""
        print(f"| {variant} | {rounds} | {min(times) * 1e3:.1f} / {statistics.median(times) * 1e3:.1f} "
              f"| {instructions} |")


if __name__ == "__main__":
    main()
