"""The lane-wide code: W states (or runs) at once in SIMD lanes.

The W-wide accelerations are held to the scalar ones (bit for bit: the lanes do the scalar
operations in the same order) and, through the same solve, to the Lagrange reference; the
ensemble integrator to the scalar integrator: RK4 bit for bit, DOP853 to its tolerance (bit for bit
when the lanes are the same run), each lane's failure reported as the scalar run reports it.
"""
from __future__ import annotations

from dataclasses import replace

import cffi
import numpy as np
import pytest

import flexarm
from flexarm import control, experiment
from flexarm.compiled_integrator import LANES_MAX_NDOF, _lane_count, simulate_batch
from flexarm.integration import SimulationError
from flexarm.torques import TorqueTable
from reference import random_state, relative_error

pytestmark = pytest.mark.compiles

T_FINAL = 0.3
TABLE = flexarm.bang_bang((0.5, 0.1), ((0.05, 0.15), (0.1, 0.2)), smoothing=0.01)


@pytest.fixture(scope="module")
def model(built_model):
    return built_model(experiment.paper_robot())


def motor_masses(model, factors):
    """Parameter arrays of the model's robot with link 1's tip mass (the motor) times each factor."""
    base = model.robot
    motor = base.links[0].tip_mass
    return [model.with_parameters(replace(base, links=(replace(base.links[0], tip_mass=motor * f),
                                                       *base.links[1:]))).parameters for f in factors]


def scaled_table(factor):
    """TABLE's torques times `factor`: other values on the same knots (such runs share a group)."""
    return TorqueTable(TABLE.times, TABLE.values * factor, TABLE.interpolation)


def assert_same_result(a, b):
    for name in ("t", "x", "xd", "tau", "end_effector", "kinetic", "potential"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.stats == b.stats


@pytest.mark.parametrize("lanes", [4, 2])
def test_wide_accel_equals_the_scalar_accel(model, rng, lanes):
    n = 4 * 5 + 3                                    # a last group that is not full
    x = rng.uniform(-np.pi, np.pi, (n, model.ndof)) * np.where(np.isin(np.arange(model.ndof),
                                                                       model.joint_indices), 1.0, 0.01)
    xd, tau = rng.uniform(-2.0, 2.0, (n, model.ndof)), rng.uniform(-1.0, 1.0, (n, model.n_links))
    scalar = model.accel_batch(x, xd, tau)
    wide = model.accel_batch(x, xd, tau, lanes=lanes)
    np.testing.assert_array_equal(wide, scalar)      # the same operations in the same order


def test_lanes_by_default_only_up_to_the_lane_limit(model):
    """lanes=None: the CPU's widest for the paper's arm; each run alone for a model of more coordinates
    than LANES_MAX_NDOF (there the lanes' L D L^T of I is slower than the articulated solve). The
    stand-in is the paper model's extension with another coordinate count: the rule reads ndof."""
    widest = int(model.c_symbol("lane_width")())
    assert widest in (2, 4) and _lane_count(model, None) == widest
    long_arm = type("LongArm", (), {"ndof": LANES_MAX_NDOF + 1, "lib": model.lib, "c_prefix": model.c_prefix,
                                    "c_symbol": model.c_symbol})()
    assert _lane_count(long_arm, None) == 1
    assert _lane_count(long_arm, 4) == 4                 # asked for, it is taken


def test_wide_accel_equals_the_lagrange_solution(built_model, lagrange, flexible_1link, rng):
    """A spatial link with modes of every family (the paper's arm is planar)."""
    model, reference = built_model(flexible_1link), lagrange(flexible_1link)
    states = [random_state(flexible_1link, rng) for _ in range(4)]
    x, xd = (np.array(values) for values in zip(*states))
    tau = rng.uniform(-1.0, 1.0, (4, model.n_links))
    wide = model.accel_batch(x, xd, tau, lanes=4)
    for k in range(4):
        expected = np.linalg.solve(reference.mass_matrix(x[k]), reference.rhs(x[k], xd[k], tau[k]))
        assert relative_error(wide[k], expected) < 1e-10


def test_rk4_ensemble_equals_the_scalar_runs_bit_for_bit(model):
    factors = (0.8, 1.0, 1.2, 0.9, 1.1, 0.95)        # one group of 4, then 2 runs alone (lanes 4)
    parameters = motor_masses(model, factors)
    tables = [scaled_table(f) for f in (1.0, 0.5, -1.0, 2.0, 1.0, 0.7)]
    options = dict(method="RK4", h=5e-4, output_rate=100.0)
    scalar = simulate_batch(model, parameters, tables, T_FINAL, lanes=1, **options)
    for lanes in (4, 2):
        for a, b in zip(scalar, simulate_batch(model, parameters, tables, T_FINAL, lanes=lanes, **options)):
            assert_same_result(a, b)


def test_rk4_ensemble_under_controllers_equals_the_scalar_runs(model):
    reference = control.quintic([0.0, 0.0], np.radians([20.0, -10.0]), 0.2)
    controllers = [control.pd(model, [1.0 * f, 0.25], [0.05, 0.01 * f], reference, feedforward="gravity")
                   for f in (1.0, 0.8, 1.3, 1.1)]
    options = dict(method="RK4", h=5e-4, output_rate=100.0)
    scalar = simulate_batch(model, [model.parameters] * 4, controllers, T_FINAL, lanes=1, **options)
    ensemble = simulate_batch(model, [model.parameters] * 4, controllers, T_FINAL, lanes=4, **options)
    for a, b in zip(scalar, ensemble):
        assert_same_result(a, b)


def test_rk4_lanes_with_linear_and_held_tables_equal_the_scalar_runs(model):
    """The lanes' torques are taken on vectors, each lane's table linear, zero-order hold, or held
    after its last knot (T_FINAL is past TABLE's): every lane equals its scalar run bit for bit."""
    tables = [TorqueTable(TABLE.times, TABLE.values * f, kind)
              for f, kind in ((1.0, "linear"), (0.5, "zoh"), (-1.0, "linear"), (2.0, "zoh"))]
    assert TABLE.times[-1] < T_FINAL
    parameters = motor_masses(model, (0.8, 1.0, 1.2, 0.9))
    options = dict(method="RK4", h=5e-4, output_rate=100.0)
    for a, b in zip(simulate_batch(model, parameters, tables, T_FINAL, lanes=1, **options),
                    simulate_batch(model, parameters, tables, T_FINAL, lanes=4, **options)):
        assert_same_result(a, b)


def test_dop853_ensemble_of_one_run_in_every_lane_is_the_scalar_run(model):
    scalar = simulate_batch(model, [model.parameters], TABLE, T_FINAL, lanes=1)[0]
    for result in simulate_batch(model, [model.parameters] * 4, TABLE, T_FINAL, lanes=4):
        assert_same_result(result, scalar)


def test_dop853_ensemble_equals_the_scalar_runs_to_the_tolerance(model):
    parameters = motor_masses(model, (0.8, 1.0, 1.2, 0.9))
    tables = [scaled_table(f) for f in (1.0, 0.6, 1.4, 0.8)]
    rtol = 1e-8
    scalar = simulate_batch(model, parameters, tables, T_FINAL, rtol=rtol, atol=1e-10, lanes=1)
    ensemble = simulate_batch(model, parameters, tables, T_FINAL, rtol=rtol, atol=1e-10, lanes=4)
    group_steps = ensemble[0].stats.steps
    for a, b in zip(scalar, ensemble):
        np.testing.assert_array_equal(a.t, b.t)
        for name in ("x", "xd"):
            value, wanted = getattr(b, name), getattr(a, name)
            assert np.abs(value - wanted).max() <= 100 * rtol * np.abs(wanted).max(), name
        assert b.stats.steps == group_steps                 # one step size for the group
    # the group takes at least the steps of its hardest run, and not many more
    assert max(a.stats.steps for a in scalar) <= group_steps <= 1.5 * max(a.stats.steps for a in scalar)


def test_each_lanes_failure_is_its_own(model):
    bad = model.parameters
    bad[model.parameter_names.index("C1_1_y1_y1")] = -1.0       # a negative modal mass
    parameters = [model.parameters, bad, model.parameters, model.parameters]
    for method, options in (("RK4", dict(h=5e-4)), ("DOP853", {})):
        runs = simulate_batch(model, parameters, TABLE, T_FINAL, method=method, on_failure="return", lanes=4,
                              **options)
        alone = simulate_batch(model, parameters, TABLE, T_FINAL, method=method, on_failure="return", lanes=1,
                               **options)
        assert isinstance(runs[1], SimulationError) and runs[1].t == 0.0
        assert "run 1 of the batch" in str(runs[1]) and "not positive definite" in str(runs[1])
        assert str(runs[1]) == str(alone[1]) and len(runs[1].partial.t) == len(alone[1].partial.t) == 1
        for k in (0, 2, 3):                      # the other lanes: as the scalar runs (one run, 3 lanes)
            assert_same_result(runs[k], alone[k])


def step_laws(model, jump, fails_after):
    """Two C laws (cffi callbacks) of the same torque step after `jump` (zero before and at it, so the
    arm rests and the steps grow tenfold up to the jump); the second also fails (returns 7) at every
    t > fails_after. Their controllers (which hold the callbacks), breaking at the jump, so that
    they share a group."""
    ffi = cffi.FFI()
    signature = "int(void *, double, const double *, const double *, double *)"

    def torque(t, tau):
        tau[0], tau[1] = (0.25, 0.05) if t > jump else (0.0, 0.0)

    @ffi.callback(signature)
    def step(user, t, x, xd, tau):
        torque(t, tau)
        return 0

    @ffi.callback(signature)
    def failing(user, t, x, xd, tau):
        torque(t, tau)
        return 7 if t > fails_after else 0
    return [control.c_law(model, function=law, breakpoints=[jump]) for law in (step, failing)]


@pytest.mark.parametrize("method", ["DOP853", "DOPRI5"])
def test_a_lanes_law_failing_in_a_trial_step_that_others_must_retry_leaves_them_their_retry(model, method):
    """The first trial step after the jump carries the stepped run's stages to states where the
    inertia matrix is not positive definite (as the zero-order-hold table from rest does in
    test_compiled_integrator): its run alone retries it smaller. In the same trial step the failing
    run's law fails at its first stage, which ends that run alone. In the group, that failure stands
    and leaves the group; the stepped runs still retry (they used to fail there, at 0.068 s and
    0.099 s, because one of the failures was not retryable): every lane as its run alone, bit for bit."""
    stepped, failing = step_laws(model, jump=0.01, fails_after=0.011)
    controllers = [failing, stepped, failing, stepped]
    options = dict(method=method, output_rate=200.0, on_failure="return")
    alone = simulate_batch(model, [model.parameters] * 4, controllers, 0.12, lanes=1, **options)
    runs = simulate_batch(model, [model.parameters] * 4, controllers, 0.12, lanes=4, **options)
    assert alone[1].stats.rejected > 0
    for k in (0, 2):
        assert isinstance(runs[k], SimulationError) and "the control law returned 7" in str(runs[k])
        assert str(runs[k]) == str(alone[k]) and runs[k].t == alone[k].t > 0.011
        np.testing.assert_array_equal(runs[k].state, alone[k].state)
        assert_same_result(runs[k].partial, alone[k].partial)
    for k in (1, 3):
        assert not isinstance(runs[k], SimulationError), str(runs[k])
        assert_same_result(runs[k], alone[k])


def test_a_lane_stopped_by_max_steps_reports_where(model):
    parameters = [model.parameters] * 4
    runs = simulate_batch(model, parameters, TABLE, T_FINAL, method="RK4", h=5e-4, max_steps=50,
                          on_failure="return", lanes=4)
    alone = simulate_batch(model, parameters[:1], TABLE, T_FINAL, method="RK4", h=5e-4, max_steps=50,
                           on_failure="return", lanes=1)[0]
    for run in runs:
        assert isinstance(run, SimulationError) and "max_steps = 50" in str(run)
        assert run.t == alone.t and np.array_equal(run.state, alone.state)


def test_runs_that_cannot_share_steps_run_alone(model):
    other = flexarm.bang_bang((0.5, 0.1), ((0.07, 0.15), (0.1, 0.2)), smoothing=0.01)   # other knots
    tables = [TABLE, other, TABLE, TABLE]
    scalar = simulate_batch(model, [model.parameters] * 4, tables, T_FINAL, lanes=1)
    for a, b in zip(scalar, simulate_batch(model, [model.parameters] * 4, tables, T_FINAL, lanes=4)):
        assert_same_result(a, b)


def test_bad_lanes_are_named(model):
    with pytest.raises(ValueError, match="lanes must be None, 1, 2 or 4, got 3"):
        simulate_batch(model, [model.parameters], TABLE, 0.1, lanes=3)
    with pytest.raises(ValueError, match="lanes must be 1, 2 or 4, got 8"):
        model.accel_batch(np.zeros((1, model.ndof)), np.zeros((1, model.ndof)), np.zeros((1, 2)), lanes=8)
    for lanes in (4.0, True):    # equal to 4 and 1 in Python, but no lane count: they reached cffi before
        with pytest.raises(ValueError, match=f"lanes must be None, 1, 2 or 4, got {lanes!r}"):
            simulate_batch(model, [model.parameters], TABLE, 0.1, lanes=lanes)
        with pytest.raises(ValueError, match=f"lanes must be 1, 2 or 4, got {lanes!r}"):
            model.accel_batch(np.zeros((1, model.ndof)), np.zeros((1, model.ndof)), np.zeros((1, 2)), lanes=lanes)
