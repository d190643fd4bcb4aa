"""Benchmark of the emitted linear solve: straight-line against looped L D L^T, by model size.

For each size the two forms ``generator.ldlt`` can emit (``straight_line`` and the loops of
``templates/ldlt_loops.c.tmpl``) are compiled into one C program with the model's flags (-O3) and
timed on the same 256 random symmetric positive definite matrices (factor + substitute, best of 20
rounds of 200 passes); the program also checks that both forms give the same solution. This is what
``generator.ldlt.STRAIGHT_LINE_MAX`` rests on.
Run: ``.venv/bin/python benchmarks/ldlt.py [--sizes 4 8 12 16 20 24]``
"""
from __future__ import annotations

import argparse
import subprocess
import tempfile
from importlib import resources
from pathlib import Path
from string import Template

from flexarm.compile import CompilerOptions
from flexarm.generator.ldlt import STRAIGHT_LINE_MAX, straight_line

HARNESS = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#define PACKED(r, c) ((r) * ((r) + 1) / 2 + (c))
#define NPACKED (NDOF * (NDOF + 1) / 2)
$straight
$loops
typedef int (*factor_t)(double *);
typedef void (*substitute_t)(const double *, double *);
static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}
int main(void)
{
    enum { M = 256 };
    static double A[M][NPACKED], B[M][NDOF], X[2][NDOF];
    srand(1);
    for (int m = 0; m < M; ++m) {
        double G[NDOF][NDOF];
        for (int i = 0; i < NDOF; ++i)
            for (int j = 0; j < NDOF; ++j)
                G[i][j] = rand() / (double)RAND_MAX - 0.5;
        for (int r = 0; r < NDOF; ++r)
            for (int c = 0; c <= r; ++c) {
                double s = r == c ? NDOF : 0.0;
                for (int k = 0; k < NDOF; ++k)
                    s += G[r][k] * G[c][k];
                A[m][PACKED(r, c)] = s;
            }
        for (int i = 0; i < NDOF; ++i)
            B[m][i] = rand() / (double)RAND_MAX;
    }
    factor_t factor[2] = {s_ldlt_factor, l_ldlt_factor};
    substitute_t substitute[2] = {s_ldlt_substitute, l_ldlt_substitute};
    for (int v = 0; v < 2; ++v) {
        double best = 1e9;
        for (int round = 0; round < 20; ++round) {
            const double start = now();
            for (int pass = 0; pass < 200; ++pass)
                for (int m = 0; m < M; ++m) {
                    double L[NPACKED], b[NDOF];
                    memcpy(L, A[m], sizeof L);
                    memcpy(b, B[m], sizeof b);
                    if (factor[v](L))
                        return 2;
                    substitute[v](L, b);
                    if (m == 0)
                        memcpy(X[v], b, sizeof b);
                }
            best = fmin(best, (now() - start) / (200.0 * M));
        }
        printf("%.6g\n", best * 1e9);
    }
    double difference = 0.0;
    for (int i = 0; i < NDOF; ++i)
        difference = fmax(difference, fabs(X[0][i] - X[1][i]) / fabs(X[1][i]));
    printf("%.3g\n", difference);
    return 0;
}
"""


def time_size(ndof: int, cc: str, flags: tuple[str, ...], directory: Path) -> tuple[float, float, float]:
    """(straight-line ns, looped ns, largest relative difference of their solutions) for `ndof`."""
    loops = resources.files("flexarm.templates").joinpath("ldlt_loops.c.tmpl").read_text()
    source = directory / f"ldlt{ndof}.c"
    source.write_text(f"#define NDOF {ndof}\n" + Template(HARNESS).substitute(
        straight=straight_line("s_", ndof), loops=Template(loops).substitute(prefix="l_")))
    program = directory / f"ldlt{ndof}"
    portable = [f for f in flags if f not in ("-fPIC", "-std=c99")]
    subprocess.run([cc, *portable, "-std=gnu99", str(source), "-o", str(program), "-lm"], check=True)
    straight, looped, difference = (float(v) for v in subprocess.run(
        [str(program)], check=True, capture_output=True, text=True).stdout.split())
    return straight, looped, difference


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 8, 12, 16, 20, 24])
    args = parser.parse_args()
    options = CompilerOptions()
    print(f"compiler {options.cc}, flags {' '.join(options.flags)}; straight-line up to "
          f"STRAIGHT_LINE_MAX = {STRAIGHT_LINE_MAX} coordinates\n")
    print("| coordinates | straight-line ns | loops ns | loops / straight-line | solutions differ by |")
    print("|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as scratch:
        for n in args.sizes:
            straight, looped, difference = time_size(n, options.cc, options.flags, Path(scratch))
            print(f"| {n} | {straight:.1f} | {looped:.1f} | {looped / straight:.2f} | {difference:.1e} |")


if __name__ == "__main__":
    main()
