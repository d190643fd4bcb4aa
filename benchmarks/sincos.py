"""flexarm's own sine and cosine (templates/sincos.c.tmpl) against glibc's, in C.

1. One call in a C loop: ``fa_sincos`` against libm's ``sin`` and ``cos`` of the same argument (gcc
   makes them one call of glibc's ``sincos``), latency (each argument depends on the call before, x
   near 0.5) and throughput (independent arguments in [-3, 3], in order and shuffled), CPU ns per
   call, the fastest of 15 rounds, the variants in turns; compiled ``-O3 -std=c99``, portable and
   ``-mavx2``.
2. callgrind instructions of the default arm (valgrind, repeatable under load): per acceleration
   of the scalar ``accel`` (:func:`long_arms.callgrind_split`) and per state of the 4-lane
   ``w4_accel_batch``, for this tree's build and the build directories given with ``--baseline``
   (e.g. a build of main's generator, loaded with :func:`flexarm.load`).

Run: ``.venv/bin/python benchmarks/sincos.py [--baseline DIR ...]``
"""
from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

import flexarm
from flexarm.generator.c_printer import sincos_source
from generation import random_states
from long_arms import DRIVER, callgrind_split

LOOPS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}
#define OWN(x, s, c) fa_sincos(x, &s, &c)
#define LIBM(x, s, c) (s = sin(x), c = cos(x))
#define LOOPS(name, CALL) \
    __attribute__((noinline)) double latency_##name(double x, int n) \
    { for (int i = 0; i < n; ++i) { double s, c; CALL(x, s, c); x = 0.5 + 1e-3 * (s + c); } return x; } \
    __attribute__((noinline)) double throughput_##name(const double *x, int n) \
    { double sum = 0.0; for (int i = 0; i < n; ++i) { double s, c; CALL(x[i], s, c); sum += s * c; } return sum; }
LOOPS(own, OWN)
LOOPS(libm, LIBM)
int main(void)
{
    enum { N = 1 << 16 };
    static double ordered[N], shuffled[N];
    for (int i = 0; i < N; ++i) {
        ordered[i] = -3.0 + 6.0 * i / N;
        shuffled[i] = -3.0 + 6.0 * ((i * 40503u) % N) / N;
    }
    double best[6] = {1e9, 1e9, 1e9, 1e9, 1e9, 1e9};
    volatile double sink = 0.0;
    for (int round = 0; round < 15; ++round) {
        double t[7];
        t[0] = now(); sink += latency_own(0.7, N);
        t[1] = now(); sink += latency_libm(0.7, N);
        t[2] = now(); sink += throughput_own(ordered, N);
        t[3] = now(); sink += throughput_libm(ordered, N);
        t[4] = now(); sink += throughput_own(shuffled, N);
        t[5] = now(); sink += throughput_libm(shuffled, N);
        t[6] = now();
        for (int k = 0; k < 6; ++k)
            if (t[k + 1] - t[k] < best[k])
                best[k] = t[k + 1] - t[k];
    }
    printf("latency: own %.1f, libm %.1f ns; throughput in order: own %.1f, libm %.1f ns; shuffled: "
           "own %.1f, libm %.1f ns\n", best[0] / N * 1e9, best[1] / N * 1e9, best[2] / N * 1e9,
           best[3] / N * 1e9, best[4] / N * 1e9, best[5] / N * 1e9);
    return 0;
}
"""

LANES_DRIVER = DRIVER.replace("""    double xdd[NDOF], sink = 0.0;
    for (int s = 0; s < n; ++s) {
        if (PREFIXaccel(x + s * NDOF, xd + s * NDOF, tau + s * NLINKS, p, xdd))
            return 2;
        sink += xdd[0];
    }""", """    static double xdd[1 << 16];
    if (PREFIXw4_accel_batch(n, x, xd, tau, p, xdd))
        return 2;
    double sink = xdd[0];""")
"""long_arms' callgrind driver with the batch in lanes of 4 instead of accel state by state."""


def call_times() -> dict:
    """Section 1, per build flavour: the C program's line."""
    lines = {}
    with tempfile.TemporaryDirectory() as scratch:
        source = Path(scratch) / "loops.c"
        source.write_text("#define _POSIX_C_SOURCE 199309L\n#include <math.h>\n" + sincos_source() + LOOPS)
        for name, flags in (("portable", []), ("-mavx2", ["-mavx2"])):
            program = Path(scratch) / "loops"
            subprocess.run(["gcc", "-O3", "-std=c99", *flags, str(source), "-o", str(program), "-lm"], check=True)
            lines[name] = subprocess.run([str(program)], check=True, capture_output=True, text=True).stdout.strip()
    return lines


def lane_instructions(model, states, count: int) -> float:
    """callgrind instructions per state of ``w4_accel_batch`` over `count` states."""
    directory = model.info.directory
    prefix = model.c_prefix
    header = directory / f"{prefix.rstrip('_')}.h"
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        driver, program, data, out = (scratch / name for name in ("driver.c", "driver", "states.bin", "callgrind.out"))
        driver.write_text(LANES_DRIVER.replace("HEADER", str(header)).replace("PREFIX", prefix)
                          .replace("NPARAMS", str(len(model.parameters)))
                          .replace("NDOF", f"{prefix}NDOF").replace("NLINKS", f"{prefix}NLINKS"))
        sources = [str(p) for p in directory.glob(f"{prefix}*.c") if "integrator" not in p.name]
        subprocess.run(["gcc", "-O3", "-g", "-std=gnu99", f"-I{directory}", str(driver), *sources, "-o",
                        str(program), "-lm"], check=True)
        x, xd, tau = (np.ascontiguousarray(a[:count]) for a in states)
        np.concatenate([model.parameters, x.ravel(), xd.ravel(), tau.ravel()]).tofile(data)
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", str(program), str(count),
                        str(data)], check=True, capture_output=True)
        text = subprocess.run(["callgrind_annotate", "--inclusive=yes", str(out)], check=True,
                              capture_output=True, text=True).stdout
    match = re.search(rf"^\s*([\d,]+) .*:{prefix}w4_accel_batch\b", text, re.MULTILINE)
    return int(match.group(1).replace(",", "")) / count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", nargs="+", default=(), metavar="DIR",
                        help="build directories of earlier builds of the default arm")
    parser.add_argument("--states", type=int, default=400)
    args = parser.parse_args()
    for name, line in call_times().items():
        print(f"one sincos, {name}: {line}")
    if shutil.which("valgrind") is None:
        print("callgrind: valgrind not found")
        return
    models = {"this tree": flexarm.build(build_dir=Path("build").resolve()),   # the driver includes by path
              **{directory: flexarm.load(Path(directory).resolve()) for directory in args.baseline}}
    for name, model in models.items():
        states = random_states(model, args.states)
        scalar = callgrind_split(model, states, args.states)["accel_instructions"]
        print(f"{name}: instructions per acceleration {scalar:,.0f} scalar, "
              f"{lane_instructions(model, states, args.states):,.0f} per state in 4 lanes")


if __name__ == "__main__":
    main()
