"""The AVX2 copies of the hot C definitions (``<prefix>CLONES`` in the model's header: gcc's
target_clones on the generated parts, the L D L^T solve and the integrator, chosen when the library
is loaded) give the portable code's results bit for bit: AVX2 has no fused multiply-add, so both
copies perform the same IEEE operations in the same order. Held against a build of the same model
with ``-DFLEXARM_NO_CLONES`` (the portable copy alone) on the paper's manoeuvre and on random states.
"""
from __future__ import annotations

import platform
from pathlib import Path

import numpy as np
import pytest

import flexarm
from flexarm import experiment
from flexarm.compile import CompilerOptions, host_cpu
from flexarm.compiled_integrator import simulate_compiled

from conftest import BUILD_DIR

pytestmark = pytest.mark.skipif(
    platform.system() != "Linux" or platform.machine() != "x86_64" or " avx2" not in host_cpu(),
    reason="the AVX2 copies exist on x86-64 Linux and run on a CPU with AVX2")


@pytest.fixture(scope="module")
def models(built_model):
    """(the model as built by default, the same model with the portable code alone)."""
    robot = experiment.paper_robot()
    portable = flexarm.build(robot, build_dir=BUILD_DIR, options=CompilerOptions(
        flags=CompilerOptions().flags + ("-DFLEXARM_NO_CLONES",)))
    return built_model(robot), portable


def _extension(model) -> bytes:
    (library,) = Path(model.info.directory).glob("*.so")
    return library.read_bytes()


def test_default_build_holds_avx2_copies_and_the_portable_build_none(models):
    default, portable = models
    assert b"gen_dynamics_part0.avx2" in _extension(default)
    assert b"simulate_prescribed.avx2" in _extension(default)
    assert b".avx2" not in _extension(portable)


def test_avx2_copies_equal_the_portable_code_bit_for_bit(models, rng):
    default, portable = models
    torque = experiment.paper_torque()
    runs = [simulate_compiled(m, torque, 1.2, rtol=1e-8, atol=1e-10) for m in models]
    assert runs[0].stats == runs[1].stats
    for column in ("t", "x", "xd", "tau", "end_effector", "kinetic", "potential"):
        assert np.array_equal(getattr(runs[0], column), getattr(runs[1], column)), column
    x = 0.01 * rng.standard_normal((64, default.ndof))
    xd = 0.1 * rng.standard_normal((64, default.ndof))
    tau = 0.1 * rng.standard_normal((64, default.n_links))
    assert np.array_equal(default.accel_batch(x, xd, tau), portable.accel_batch(x, xd, tau))
