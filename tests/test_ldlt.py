"""Tests of the emitted linear solve (generator.ldlt): L D L^T factorisation and substitution in C.

Both forms the printer emits, straight-line (up to STRAIGHT_LINE_MAX coordinates) and loops (above),
are compiled on their own for several sizes and checked against numpy.linalg.solve on random
symmetric positive definite matrices, against the stored layout (unit L below the diagonal, 1/D on it,
from numpy's Cholesky factor), and for the status they return on matrices that are not positive
definite or not finite.
"""
from __future__ import annotations

import numpy as np
import pytest

from flexarm.compile import CSources, build_model
from flexarm.loader import load_extension
from flexarm.generator.ldlt import STRAIGHT_LINE_MAX, ldlt_source

SIZES = (1, 2, 8, STRAIGHT_LINE_MAX, STRAIGHT_LINE_MAX + 1, 25)


def _sources(ndof: int) -> CSources:
    header = (f"#define NDOF {ndof}\n#define PACKED(r, c) ((r) * ((r) + 1) / 2 + (c))\n"
              "int t_ldlt_factor(double *restrict L);\n"
              "void t_ldlt_substitute(const double *restrict L, double *restrict b);\n")
    body = f'#include <math.h>\n#include "t.h"\n\n{ldlt_source("t_", ndof)}'
    cdef = "int t_ldlt_factor(double *L);\nvoid t_ldlt_substitute(const double *L, double *b);\n"
    return CSources(name=f"ldlt{ndof}", header_name="t.h", header=header, sources=(("ldlt.c", body),),
                    cdef=cdef)


@pytest.fixture(scope="module", params=SIZES, ids=lambda n: f"ndof{n}")
def solver(request, tmp_path_factory):
    """(ndof, factor, substitute) of the emitted code for one size, on numpy arrays."""
    ndof = request.param
    built = build_model(f"ldlt{ndof}", {"test": "ldlt", "ndof": ndof}, lambda: _sources(ndof),
                        tmp_path_factory.mktemp("ldlt"))
    ffi, lib = load_extension(built)

    def factor(packed):
        return lib.t_ldlt_factor(ffi.from_buffer("double[]", packed, require_writable=True))

    def substitute(packed, b):
        lib.t_ldlt_substitute(ffi.from_buffer("double[]", packed),
                              ffi.from_buffer("double[]", b, require_writable=True))
    return ndof, factor, substitute


def _packed(matrix):
    rows = np.tril_indices(len(matrix))
    order = np.lexsort((rows[1], rows[0]))      # row by row: (0,0), (1,0), (1,1), (2,0), ...
    return np.ascontiguousarray(matrix[rows[0][order], rows[1][order]])


def _spd(ndof, rng, condition=1e6):
    """A random symmetric positive definite matrix with the given condition number."""
    q, _ = np.linalg.qr(rng.standard_normal((ndof, ndof)))
    return (q * np.geomspace(1.0, 1.0 / condition, ndof)) @ q.T


@pytest.mark.compiles
def test_solves_like_numpy(solver):
    ndof, factor, substitute = solver
    rng = np.random.default_rng(ndof)
    for _ in range(5):
        matrix, b = _spd(ndof, rng), rng.standard_normal(ndof)
        packed, x = _packed(matrix), b.copy()
        assert factor(packed) == 0
        substitute(packed, x)
        expected = np.linalg.solve(matrix, b)
        # backward stable: residual at rounding level of |I| |x|
        assert np.abs(matrix @ x - b).max() <= 1e-13 * np.abs(matrix).max() * np.abs(x).max()
        assert np.allclose(x, expected, rtol=1e-8, atol=0)      # condition 1e6 x rounding


@pytest.mark.compiles
def test_stores_unit_lower_factor_and_reciprocal_pivots(solver):
    ndof, factor, _ = solver
    matrix = _spd(ndof, np.random.default_rng(100 + ndof), condition=10.0)
    packed = _packed(matrix)
    assert factor(packed) == 0
    cholesky = np.linalg.cholesky(matrix)
    d = np.diag(cholesky) ** 2
    unit = cholesky / np.diag(cholesky)
    expected = _packed(np.tril(unit, -1) + np.diag(1.0 / d))
    assert np.allclose(packed, expected, rtol=1e-12, atol=1e-14)


@pytest.mark.compiles
@pytest.mark.parametrize("defect", ["negative pivot", "zero pivot", "nan", "inf"])
def test_returns_the_failing_pivot(solver, defect):
    ndof, factor, _ = solver
    matrix = _spd(ndof, np.random.default_rng(7), condition=10.0)
    k = {"negative pivot": ndof - 1, "zero pivot": 0}.get(defect, ndof // 2)
    if defect == "negative pivot":       # the leading k x k block stays positive definite
        matrix[k, k] -= 2.0 * np.linalg.eigvalsh(matrix).max()
    elif defect == "zero pivot":         # the first pivot is I_00 itself: exactly zero
        matrix[k, k] = 0.0
    else:
        matrix[k, k] = np.nan if defect == "nan" else np.inf
    assert factor(_packed(matrix)) == k + 1
