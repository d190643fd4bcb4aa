"""flexarm's own sine and cosine (templates/sincos.c.tmpl), the scalar fa_sincos and the lane-wide
lane_fa_sincos_ at W = 4 (AVX2 where gcc targets it) and W = 2, compiled at -O3 in a tiny library.

Reference: mpmath at 140 bits (it ships with SymPy), on ~100,000 arguments: uniform in [-pi, pi],
[-100, 100] and [-1e4, 1e4], the doubles nearest to multiples of pi/2 (and their neighbours) up to the
bound of the reduction 2^19 pi/2, tiny values, subnormals, +-0, the bound and the double below it. The largest error
must be <= 1 ulp (fdlibm's bound for its kernels); libm's sin and cos, evaluated on the same points,
are measured beside it (``pytest -s`` prints both). Every lane must equal the scalar value bit for
bit, on these points and on the libm fallback (beyond the bound, inf, NaN), which must be libm's;
and a model's accelerations in lanes equal its scalar ones at joint angles in every quadrant and
beyond the bound.
"""
from __future__ import annotations

import math
from string import Template

import numpy as np
import pytest
from mpmath.libmp import from_float, from_int, mpf_cos_sin, mpf_mul, mpf_pi, mpf_shift, mpf_sub, to_float

from flexarm import experiment
from flexarm.compile import DEFAULT_FLAGS, CompilerOptions, CSources, build_model
from flexarm.generator.c_printer import sincos_source
from flexarm.loader import load_extension

from conftest import BUILD_DIR

BOUND = float.fromhex("0x1.921fb54442d18p19")
"""FA_TRIG_BOUND: above it (and for inf, NaN) fa_sincos calls libm."""

HEADER = """void sine_scalar(int n, const double *x, double *s, double *c);
void sine_libm(int n, const double *x, double *s, double *c);
void sine_w4(int n, const double *x, double *s, double *c);
void sine_w2(int n, const double *x, double *s, double *c);
"""

SCALAR = """#include <math.h>
#include "sine.h"
$sincos
void sine_scalar(int n, const double *x, double *s, double *c)
{
    for (int i = 0; i < n; ++i)
        fa_sincos(x[i], &s[i], &c[i]);
}

void sine_libm(int n, const double *x, double *s, double *c)
{
    for (int i = 0; i < n; ++i) {
        s[i] = sin(x[i]);
        c[i] = cos(x[i]);
    }
}
"""

WIDE = """#if $avx2 && defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#pragma GCC target("avx2")
#endif
#include <math.h>
#include "sine.h"
#define W $width
typedef double VD __attribute__((vector_size(8 * W)));
typedef __INT64_TYPE__ VL __attribute__((vector_size(8 * W)));
#define AS_VD(a) ((a) + (VD){$negative_zeros})
#define SPLAT(c) AS_VD(c)
$sincos
void sine_w$width(int n, const double *x, double *s, double *c)
{
    for (int i = 0; i + W <= n; i += W) {
        VD v, vs, vc;
        for (int l = 0; l < W; ++l)
            v[l] = x[i + l];
        lane_fa_sincos(v, &vs, &vc);
        for (int l = 0; l < W; ++l) {
            s[i + l] = vs[l];
            c[i + l] = vc[l];
        }
    }
}
"""
"""The test's own copy of the wide code's prelude (templates/wide.c.tmpl: VD, VL, W, AS_VD, SPLAT)."""


def _sources() -> CSources:
    wide = [(f"sine_w{w}.c", Template(WIDE).substitute(width=w, avx2=int(w == 4), sincos=sincos_source(True),
                                                      negative_zeros=", ".join(["-0.0"] * w)))
            for w in (4, 2)]
    scalar = Template(SCALAR).substitute(sincos=sincos_source())
    return CSources(name="sine", header_name="sine.h", header=HEADER, sources=(("sine.c", scalar), *wide),
                    cdef=HEADER)


@pytest.fixture(scope="module")
def library():
    """(ffi, lib) of the tiny library, at -O3 (the default flags, not the suite's -O1)."""
    key = {"test": "sine", "sources": [text for _, text in _sources().sources]}
    built = build_model("sine", key, _sources, BUILD_DIR, CompilerOptions(flags=DEFAULT_FLAGS))
    return load_extension(built)


def _evaluate(library, name: str, x: np.ndarray):
    ffi, lib = library
    s, c = np.empty_like(x), np.empty_like(x)
    getattr(lib, name)(len(x), *(ffi.from_buffer("double[]", a) for a in (x, s, c)))
    return s, c


def _arguments(rng) -> np.ndarray:
    """The test points (a multiple of 4 of them, for the lanes); near multiples of pi/2: the double
    nearest to k pi/2 and two on either side, for ~1,300 k up to 2^19."""
    multiples = np.unique(np.geomspace(1, 2 ** 19, 2000).astype(np.int64))
    centres = np.array([to_float(mpf_shift(mpf_mul(from_int(int(k)), mpf_pi(200)), -1)) for k in multiples])
    below, above = np.nextafter(centres, 0.0), np.nextafter(centres, np.inf)
    near = np.concatenate([centres, below, above, np.nextafter(below, 0.0), np.nextafter(above, np.inf)])
    near = near[near <= BOUND]
    tiny = np.geomspace(1e-300, 1e-3, 3000)
    subnormal = np.array([5e-324, 1e-320, 2.2250738585072009e-308, 1e-310])
    special = np.array([0.0, BOUND, np.nextafter(BOUND, 0.0), math.pi, math.pi / 2,
                        math.pi / 4, 2 ** 19, 1e5])
    parts = [rng.uniform(-math.pi, math.pi, 42_000), rng.uniform(-100, 100, 20_000),
             rng.uniform(-1e4, 1e4, 20_000), near, -near, tiny, -tiny, subnormal, -subnormal, special, -special]
    x = np.concatenate(parts)
    return np.concatenate([x, x[: (-len(x)) % 4]])


def _ulp_errors(x: np.ndarray, values: dict) -> dict:
    """Largest error in ulps of the exact result, per name of ``values`` ({name: (sin, cos)})."""
    exact = np.empty((2, len(x))), np.empty((2, len(x)))   # (rounded, remainder) of sin and cos
    for i, argument in enumerate(x):
        cosine, sine = mpf_cos_sin(from_float(float(argument)), 140)
        for row, value in ((0, sine), (1, cosine)):
            rounded = to_float(value)
            exact[0][row, i], exact[1][row, i] = rounded, to_float(mpf_sub(value, from_float(rounded)))
    rounded, remainder = exact
    ulp = np.spacing(np.nextafter(np.abs(rounded), 0.0))   # a power of two: the ulp below it (the smaller)
    return {name: float(np.max(np.abs(((np.stack(pair) - rounded) - remainder) / ulp)))
            for name, pair in values.items()}


@pytest.mark.compiles
def test_error_is_at_most_one_ulp_and_every_lane_equals_the_scalar_bits(library, rng):
    x = _arguments(rng)
    assert len(x) >= 100_000 and np.max(np.abs(x)) <= BOUND
    scalar = _evaluate(library, "sine_scalar", x)
    for name in ("sine_w4", "sine_w2"):
        lanes = _evaluate(library, name, x)
        for got, want in zip(lanes, scalar):
            assert np.array_equal(got.view(np.uint64), want.view(np.uint64)), name
    errors = _ulp_errors(x, {"flexarm": scalar, "libm": _evaluate(library, "sine_libm", x)})
    print(f"\nlargest error on {len(x)} points: flexarm {errors['flexarm']:.3f} ulp, libm {errors['libm']:.3f} ulp")
    assert errors["flexarm"] <= 1.0


@pytest.mark.compiles
def test_signed_zeros_and_the_libm_fallback_in_scalar_and_lanes(library):
    large = [np.nextafter(BOUND, np.inf), 2 ** 20, 1e6, 1e22, 1e300, np.inf, np.nan]
    x = np.array([0.0, -0.0, 5e-324, -5e-324, *large, *(-np.array(large))])
    x = np.concatenate([x, x[: (-len(x)) % 4]])
    scalar = _evaluate(library, "sine_scalar", x)
    libm = _evaluate(library, "sine_libm", x)
    for name in ("sine_w4", "sine_w2"):
        for got, want in zip(_evaluate(library, name, x), scalar):
            assert np.array_equal(got.view(np.uint64), want.view(np.uint64)), name
    s, c = scalar
    assert s[0] == 0.0 and not math.copysign(1.0, s[0]) < 0 and c[0] == 1.0
    assert s[1] == 0.0 and math.copysign(1.0, s[1]) < 0 and c[1] == 1.0
    assert s[2] == 5e-324 and s[3] == -5e-324 and c[2] == c[3] == 1.0
    beyond = slice(4, len(x))
    for got, want in zip(scalar, libm):
        assert np.array_equal(got[beyond].view(np.uint64), want[beyond].view(np.uint64))
    assert np.isnan(s[[9, 10, 16, 17]]).all() and np.isnan(c[[9, 10, 16, 17]]).all()


@pytest.mark.parametrize("lanes", [4, 2])
def test_a_models_lanes_equal_its_scalar_accelerations_at_any_joint_angle(built_model, rng, lanes):
    model = built_model(experiment.paper_robot())
    n = 4 * 16
    joints = np.isin(np.arange(model.ndof), model.joint_indices)
    x = np.where(joints, rng.uniform(-1e3, 1e3, (n, model.ndof)), 0.01 * rng.standard_normal((n, model.ndof)))
    # lane groups holding angles beyond the bound (libm's sines) beside angles below it
    x[:6, model.joint_indices[0]] = [3e6, -2e6, BOUND, -np.nextafter(BOUND, np.inf), 1e300, 0.5]
    xd, tau = rng.uniform(-2.0, 2.0, (n, model.ndof)), rng.uniform(-1.0, 1.0, (n, model.n_links))
    scalar = model.accel_batch(x, xd, tau)
    assert np.array_equal(model.accel_batch(x, xd, tau, lanes=lanes).view(np.uint64), scalar.view(np.uint64))
