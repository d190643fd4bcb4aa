"""The compiled integrator (flexarm.compiled_integrator) against scipy driving the same model.

The reference is :func:`flexarm.simulate` with scipy's DOP853 at rtol 1e-10 (an integrator we did
not write, restarting at the jumps of a zero-order hold) on the arm of the paper's experiment
(:func:`flexarm.experiment.paper_robot`, the paper's rotary-inertia convention, in which the figures
below were measured); the compiled
DOP853 with scipy's step-size control, the same method, also needs scipy's number of
accelerations, and the default PI control rejects almost no steps at no loss of accuracy. Beyond
that: RK4's 4th-order convergence (which holds only if the steps land on the table's kinks and
jumps), sampling that does not perturb the integration, failures carrying time, state and partial result, a batch over threads
equal to sequential runs, and the GIL released during the C call.
"""
from __future__ import annotations

import sys
import threading
from dataclasses import replace

import numpy as np
import pytest

import flexarm
from flexarm import SimulationError, TorqueTable, bang_bang, experiment
from flexarm import compiled_integrator
from flexarm.compiled_integrator import simulate_batch, simulate_compiled
from flexarm.robot import RobotDescriptionError

T_FINAL = 1.2
RATE = 200.0
TABLES = {
    "smooth bang-bang": bang_bang((0.5, 0.1), ((0.25, 0.5), (0.3, 0.6)), smoothing=0.01),
    # zero-order hold whose jumps fall between output samples and between RK4's steps of h
    "off-grid bang-bang": bang_bang((0.5, 0.1), ((0.25123, 0.50311), (0.30071, 0.60137))),
}
PAIRS = ("dopri5", "dop853")


class CountingModel:
    """A model whose ``accel_into`` counts its calls (everything else is the wrapped model's)."""

    def __init__(self, model):
        self._model, self.calls = model, 0

    def __getattr__(self, name):
        return getattr(self._model, name)

    def accel_into(self, x, xd, tau, out):
        self.calls += 1
        self._model.accel_into(x, xd, tau, out)


@pytest.fixture(scope="module")
def model(built_model):
    return built_model(experiment.paper_robot())


@pytest.fixture(scope="module")
def reference(model):
    """``reference(table_name)``: scipy DOP853 at rtol 1e-10, atol 1e-12, once per table; its number
    of accelerations is ``reference.calls[table_name]``."""
    cache = {}

    def run(name):
        if name not in cache:
            counting = CountingModel(model)
            cache[name] = flexarm.simulate(counting, TABLES[name], T_FINAL, method="DOP853", rtol=1e-10,
                                           atol=1e-12, output_rate=RATE)
            run.calls[name] = counting.calls
        return cache[name]
    run.calls = {}
    return run


def relative_error(result, ref):
    """Largest error of x and xd, each coordinate relative to its largest value in `ref`."""
    errors = [np.abs(a - b).max(axis=0) / np.abs(b).max(axis=0)
              for a, b in ((result.x, ref.x), (result.xd, ref.xd))]
    return float(np.max(errors))


def assert_same_result(a, b):
    for name in ("t", "x", "xd", "tau", "end_effector", "kinetic", "potential"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("step_control", compiled_integrator.STEP_CONTROLS)
@pytest.mark.parametrize("method", PAIRS)
@pytest.mark.parametrize("name", TABLES)
def test_embedded_pair_matches_scipy_dop853(model, reference, name, method, step_control):
    ref = reference(name)
    result = simulate_compiled(model, TABLES[name], T_FINAL, method=method, rtol=1e-10, atol=1e-12,
                               output_rate=RATE, step_control=step_control)
    np.testing.assert_array_equal(result.t, ref.t)
    assert relative_error(result, ref) < 1e-6
    np.testing.assert_allclose(result.tau, ref.tau, rtol=1e-15, atol=1e-15)
    energy_scale = np.abs(ref.kinetic).max() + np.abs(ref.potential).max()
    np.testing.assert_allclose(result.kinetic, ref.kinetic, rtol=0, atol=1e-6 * energy_scale)
    np.testing.assert_allclose(result.potential, ref.potential, rtol=0, atol=1e-6 * energy_scale)
    np.testing.assert_allclose(result.end_effector, ref.end_effector, rtol=0, atol=1e-6)  # reach ~1 m


def test_simulate_dop853_compiled_equals_the_scipy_path_to_the_tolerance(model, reference):
    """``flexarm.simulate(..., method="DOP853", integrator="compiled")`` against the same call with scipy,
    both at rtol 1e-8, atol 1e-10, in units of the tolerance scale atol + rtol max|y| of x and of xd.
    Measured: 0.04 (x) and 10.7 (xd) apart; against the rtol 1e-10 reference scipy is off by 0.04 and
    11.4, the compiled run (PI control) by 0.003 and 0.7: the two differ by scipy's own error."""
    name = "off-grid bang-bang"
    runs = {integrator: flexarm.simulate(model, TABLES[name], T_FINAL, method="DOP853", integrator=integrator,
                                         rtol=1e-8, atol=1e-10, output_rate=RATE)
            for integrator in ("scipy", "compiled")}
    ref = reference(name)
    np.testing.assert_array_equal(runs["compiled"].t, runs["scipy"].t)
    for block, bound in (("x", 1.0), ("xd", 15.0)):
        scipy_run, compiled_run, exact = (getattr(r, block) for r in (runs["scipy"], runs["compiled"], ref))
        scale = 1e-10 + 1e-8 * np.abs(exact).max()
        assert np.abs(compiled_run - scipy_run).max() < bound * scale, block
        assert np.abs(compiled_run - exact).max() <= np.abs(scipy_run - exact).max(), block


@pytest.mark.parametrize("name", TABLES)
def test_dop853_needs_scipys_number_of_accelerations(model, reference, name):
    """Same pair, control and initial step; scipy restarts (a new initial step) at every knot of the
    table, the C loop carries its step size over the knots. Measured: 48641 vs 50882 (smooth), 60063
    vs 63982 (off-grid); DOPRI5 needs 127613 and 177828. The scipy run's own count (stats) is the
    counting wrapper's."""
    ref = reference(name)
    assert ref.stats.accelerations == reference.calls[name] and ref.stats.rejected is None
    runs = {method: simulate_compiled(model, TABLES[name], T_FINAL, method=method, rtol=1e-10, atol=1e-12,
                                      output_rate=RATE, step_control="scipy").stats for method in PAIRS}
    assert abs(runs["dop853"].accelerations / reference.calls[name] - 1.0) < 0.15, \
        (runs["dop853"], reference.calls[name])
    assert runs["dop853"].accelerations < 0.5 * runs["dopri5"].accelerations


def test_dop853_takes_scipys_steps_without_knots(model):
    """Under a constant torque (one segment, no restart) the two run the same algorithm: measured
    23687 accelerations in C (1545 steps, 369 rejected) against scipy's 23690."""
    table = flexarm.constant_torque([0.5, 0.1])
    counting = CountingModel(model)
    scipy_run = flexarm.simulate(counting, table, T_FINAL, method="DOP853", rtol=1e-8, atol=1e-10,
                                 output_rate=RATE)
    stats = simulate_compiled(model, table, T_FINAL, rtol=1e-8, atol=1e-10, output_rate=RATE,
                              step_control="scipy").stats
    assert abs(stats.accelerations - counting.calls) <= 1e-3 * counting.calls, (stats, counting.calls)
    assert abs(stats.steps - scipy_run.stats.steps) <= 1, (stats, scipy_run.stats)


@pytest.mark.parametrize("method", PAIRS)
def test_pi_control_rejects_almost_no_steps_and_is_no_less_accurate(model, reference, method):
    """On the sharp (zero-order hold) table at rtol 1e-8, scipy's control rejects a large share of
    the steps of either pair near the stability limit of the arm's fastest mode (477 Hz); PI control
    rejects almost none and its error against the reference is no larger. Measured: dop853 2881 steps,
    46 rejected, error 1.2e-8 with PI; 2392 steps, 662 rejected, error 1.5e-7 with scipy's; dopri5
    14556 steps, 8 rejected, 5.6e-8; 11541 steps, 899 rejected, 2.0e-7."""
    name = "off-grid bang-bang"
    ref = reference(name)
    runs = {control: simulate_compiled(model, TABLES[name], T_FINAL, method=method, rtol=1e-8, atol=1e-10,
                                       output_rate=RATE, step_control=control)
            for control in compiled_integrator.STEP_CONTROLS}
    pi, scipy_control = runs["pi"].stats, runs["scipy"].stats
    assert pi.rejected < 0.02 * pi.steps and scipy_control.rejected > 0.05 * scipy_control.steps, runs
    assert relative_error(runs["pi"], ref) <= relative_error(runs["scipy"], ref)


@pytest.mark.parametrize("name", TABLES)
def test_rk4_matches_scipy_dop853(model, reference, name):
    """h = 12.5 us: RK4's error (~h^4) is then below 1e-6 also for the third modes' small amplitudes."""
    result = simulate_compiled(model, TABLES[name], T_FINAL, method="rk4", h=1.25e-5, output_rate=RATE)
    assert relative_error(result, reference(name)) < 1e-6


@pytest.mark.parametrize("name", TABLES)
def test_rk4_converges_at_fourth_order(model, reference, name):
    """Halving h divides the error by 2^4; it would be O(h) if a step straddled a jump."""
    ref = reference(name)
    errors = [np.abs(simulate_compiled(model, TABLES[name], T_FINAL, method="rk4", h=h,
                                       output_rate=RATE).x - ref.x).max() for h in (1e-4, 5e-5)]
    assert 16 / 1.25 < errors[0] / errors[1] < 16 * 1.25, errors


@pytest.mark.parametrize("method", PAIRS)
def test_samples_at_exact_times_do_not_perturb_the_steps(model, method):
    table = TABLES["smooth bang-bang"]
    coarse = simulate_compiled(model, table, T_FINAL, method=method, rtol=1e-10, atol=1e-12,
                               output_rate=RATE)
    fine = simulate_compiled(model, table, T_FINAL, method=method, rtol=1e-10, atol=1e-12,
                             output_rate=5 * RATE)
    np.testing.assert_array_equal(coarse.t, np.arange(241) / RATE)
    np.testing.assert_array_equal(fine.x[::5], coarse.x)    # same steps, same dense output
    np.testing.assert_array_equal(fine.xd[::5], coarse.xd)


@pytest.mark.parametrize("method", PAIRS)
def test_dense_output_agrees_with_a_step_landing_on_the_sample(model, method):
    table = TABLES["smooth bang-bang"]
    full = simulate_compiled(model, table, T_FINAL, method=method, rtol=1e-10, atol=1e-12,
                             output_rate=RATE)
    k = 83                                                   # t = 0.415 s, mid-step in `full`
    landed = simulate_compiled(model, table, k / RATE, method=method, rtol=1e-10, atol=1e-12,
                               output_rate=RATE)
    assert len(landed.t) == k + 1 and landed.t[-1] == k / RATE
    scale = np.abs(full.x).max(axis=0)
    assert (np.abs(landed.x[-1] - full.x[k]) / scale).max() < 1e-8


def test_result_columns_are_the_models_functions_at_the_samples(model):
    result = simulate_compiled(model, TABLES["smooth bang-bang"], 0.4, output_rate=RATE)
    for k in range(0, len(result.t), 7):
        x, xd = result.x[k], result.xd[k]
        np.testing.assert_allclose((result.kinetic[k], result.potential[k]), model.energy(x, xd),
                                   rtol=1e-14, atol=1e-15)
        np.testing.assert_array_equal(result.end_effector[k], model.tip_positions(x)[-1])
        np.testing.assert_array_equal(result.tau[k], TABLES["smooth bang-bang"](result.t[k]))


def test_zoh_sample_at_a_jump_holds_the_new_value(model):
    table = bang_bang((0.5, 0.1), ((0.25, 0.5), (0.3, 0.6)))          # jumps on the sample grid
    result = simulate_compiled(model, table, 0.7, output_rate=RATE)
    k = {t: i for i, t in enumerate(result.t.tolist())}
    np.testing.assert_array_equal(result.tau[k[0.25]], [-0.5, 0.1])
    np.testing.assert_array_equal(result.tau[k[0.3]], [-0.5, -0.1])
    np.testing.assert_array_equal(result.tau[k[0.6]], [0.0, 0.0])


@pytest.mark.parametrize("method", PAIRS)
def test_a_stage_the_model_cannot_evaluate_rejects_the_step_instead_of_failing_the_run(model, method):
    """At rest under zero torque the error is exactly 0 and the step grows tenfold per step; the first
    step after the torque's jump at 0.01 s then carries its stages to states of 1e10 where the inertia
    matrix is not positive definite. That trial step is rejected and retried smaller (it used to fail
    the run); the run meets scipy's at rtol 1e-11, and lanes of the same run equal it bit for bit."""
    table = bang_bang((0.25, 0.05), ((0.05, 0.15), (0.1, 0.2)), smoothing=0.01)
    held = TorqueTable(table.times, table.values, "zoh")
    reference = flexarm.simulate(model, held, 0.3, method="DOP853", rtol=1e-11, atol=1e-13, output_rate=RATE)
    result = simulate_compiled(model, held, 0.3, method=method, output_rate=RATE)
    assert result.stats.rejected > 0
    np.testing.assert_allclose(result.x, reference.x, rtol=0, atol=1e-8 * np.abs(reference.x).max())
    lanes = simulate_batch(model, [model.robot] * 4, [held] * 4, 0.3, method=method, output_rate=RATE)
    for run in lanes:
        np.testing.assert_array_equal(run.x, result.x)
        np.testing.assert_array_equal(run.xd, result.xd)


@pytest.mark.parametrize("method", PAIRS)
def test_non_finite_acceleration_raises_with_time_state_and_partial_result(model, method):
    table = TorqueTable([0.0, 0.5], [[0.5, 0.1], [8e307, 0.0]], interpolation="zoh")
    with pytest.raises(SimulationError, match="non-finite") as info:
        simulate_compiled(model, table, T_FINAL, method=method, output_rate=RATE)
    error = info.value
    assert error.t == 0.5 and error.partial.t[-1] == 0.5 and len(error.partial.t) == 101
    np.testing.assert_array_equal(error.state, np.concatenate([error.partial.x[-1], error.partial.xd[-1]]))
    with pytest.raises(SimulationError) as scipy_info:                 # scipy's run fails there too
        flexarm.simulate(model, table, T_FINAL, output_rate=RATE)
    scipy_partial = scipy_info.value.partial                       # it keeps the samples before t
    assert scipy_info.value.t == 0.5 and len(scipy_partial.t) == 100
    np.testing.assert_allclose(error.partial.x[:100], scipy_partial.x, rtol=0,
                               atol=1e-6 * np.abs(scipy_partial.x).max())


def test_too_many_steps_stops_where_the_full_run_passes(model):
    table = TABLES["smooth bang-bang"]
    full = simulate_compiled(model, table, T_FINAL, method="rk4", h=1e-4, output_rate=RATE)
    with pytest.raises(SimulationError, match="max_steps = 1000 steps did not reach") as info:
        simulate_compiled(model, table, T_FINAL, method="rk4", h=1e-4, max_steps=1000, output_rate=RATE)
    error = info.value                                  # 20 sample intervals of 50 steps each
    assert error.t == 0.1 and len(error.partial.t) == 21
    np.testing.assert_array_equal(error.state, np.concatenate([full.x[20], full.xd[20]]))
    np.testing.assert_array_equal(error.partial.x, full.x[:21])


def test_dop853_too_many_steps_stops_where_the_full_run_passes(model):
    table = TABLES["smooth bang-bang"]
    full = simulate_compiled(model, table, T_FINAL, method="dop853", output_rate=RATE)
    with pytest.raises(SimulationError, match="max_steps = 300 steps did not reach") as info:
        simulate_compiled(model, table, T_FINAL, method="dop853", max_steps=300, output_rate=RATE)
    partial = info.value.partial
    assert 0.0 < info.value.t < T_FINAL and 1 < len(partial.t) < len(full.t)
    assert partial.t[-1] <= info.value.t < partial.t[-1] + 1 / RATE
    np.testing.assert_array_equal(partial.x, full.x[:len(partial.t)])


@pytest.mark.parametrize("method, name", [("dopri5", "RK45"), ("dop853", "DOP853")])
def test_step_size_below_minimum_raises(model, method, name):
    with pytest.raises(SimulationError, match=f"the {name} step size fell below the minimum") as info:
        simulate_compiled(model, TABLES["smooth bang-bang"], T_FINAL, method=method, rtol=1e-10,
                          atol=1e-12, min_step=1e-3)
    assert info.value.t == 0.0 and len(info.value.partial.t) == 1
    np.testing.assert_array_equal(info.value.state, np.zeros(2 * model.ndof))


def test_inertia_not_positive_definite_fails_only_its_run(model):
    bad = model.parameters
    bad[model.parameter_names.index("C1_1_y1_y1")] = -1.0       # a negative modal mass
    runs = simulate_batch(model, [model.parameters, bad, model.parameters], TABLES["smooth bang-bang"],
                          0.2, threads=2, on_failure="return")
    assert isinstance(runs[1], SimulationError) and runs[1].t == 0.0
    assert "run 1 of the batch" in str(runs[1]) and "not positive definite" in str(runs[1])
    assert "row d1_y1" in str(runs[1]) and len(runs[1].partial.t) == 1
    alone = simulate_compiled(model, TABLES["smooth bang-bang"], 0.2)
    assert_same_result(runs[0], alone)
    assert_same_result(runs[2], alone)
    with pytest.raises(SimulationError, match="run 1 of the batch"):
        simulate_batch(model, [model.parameters, bad], TABLES["smooth bang-bang"], 0.2)


def test_batch_equals_sequential_runs(model, rng):
    base = model.robot
    motor = base.links[0].tip_mass
    robots = [replace(base, links=(replace(base.links[0], tip_mass=motor * f), base.links[1]))
              for f in (0.8, 1.0, 1.2, 0.9, 1.1)]
    tables = [TABLES["smooth bang-bang"], TABLES["off-grid bang-bang"]] * 2 + [TABLES["smooth bang-bang"]]
    x0s = 0.01 * rng.standard_normal((5, model.ndof))
    with pytest.warns(RuntimeWarning, match="faster than the first clamped bending frequency"):   # 55 rad/s
        batch = simulate_batch(model, robots, tables, 0.3, x0s=x0s, threads=3)
    for robot, table, x0, result in zip(robots, tables, x0s, batch):
        assert_same_result(result, simulate_compiled(model.with_parameters(robot), table, 0.3, x0=x0))
    assert not np.allclose(batch[0].x, batch[2].x)            # the parameters did reach the runs


def test_simulate_dispatches_to_the_compiled_integrator(model):
    table = TABLES["off-grid bang-bang"]
    assert_same_result(flexarm.simulate(model, table, 0.2, integrator="compiled", method="dop853"),
                       simulate_compiled(model, table, 0.2))
    assert_same_result(flexarm.simulate(model, table, 0.2, integrator="compiled", method="dopri5"),
                       simulate_compiled(model, table, 0.2, method="RK45"))
    assert_same_result(flexarm.simulate(model, table, 0.2, integrator="compiled", method="rk4", h=1e-4),
                       simulate_compiled(model, table, 0.2, method="RK4", h=1e-4))
    with pytest.raises(TypeError, match=r"torque: the compiled integrator needs a TorqueTable \(e.g. bang_bang "
                                        r"or constant_torque\) or a controller of flexarm.control \(pd, "
                                        r"state_feedback, c_law\); a function cannot run in C"):
        flexarm.simulate(model, lambda t, x, xd: [0.0, 0.0], 0.2, integrator="compiled")
    with pytest.raises(ValueError, match="integrator must be 'scipy' or 'compiled', got 'fortran'"):
        flexarm.simulate(model, table, 0.2, integrator="fortran")


def _ran_python_during_the_c_call(model):
    """Whether this thread ran Python while another thread was inside the integrator's C call.

    A profile hook in the worker thread opens ``entered`` on the call of the C function and sets
    ``returned`` on its return. The switch interval is set far beyond the test's length, so this
    thread never takes the GIL from a thread holding it: it runs again only when the worker releases
    the GIL. If the C call held it, this thread would run only after ``returned`` was set.
    """
    entered, returned = threading.Lock(), threading.Event()
    entered.acquire()
    prefix = model.c_prefix + "simulate"

    def hook(frame, event, arg):
        if event in ("c_call", "c_return") and getattr(arg, "__name__", "").startswith(prefix):
            entered.release() if event == "c_call" else returned.set()

    def work():
        sys.setprofile(hook)
        try:
            simulate_batch(model, [model.parameters] * 16, TABLES["smooth bang-bang"], T_FINAL, threads=1)
        finally:
            sys.setprofile(None)
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1000.0)
    try:
        worker = threading.Thread(target=work)
        worker.start()
        began = entered.acquire(timeout=120)  # a guard against a hang only
        during = began and not returned.is_set()
        worker.join(timeout=120)
    finally:
        sys.setswitchinterval(interval)
    assert began and returned.is_set() and not worker.is_alive(), "the C call did not run to its end"
    return during


def test_the_c_call_releases_the_gil(model):
    """While a batch runs in C in another thread, this thread runs Python.

    A held GIL fails every attempt; a released one fails an attempt only if the scheduler gives this
    thread no processor during the whole C call (16 runs of 1.2 s of the paper's arm), hence a few.
    """
    assert any(_ran_python_during_the_c_call(model) for _ in range(3)), \
        "this thread ran only after the C call returned: the call holds the GIL"


def test_bad_tables_and_batches_are_named(model):
    with pytest.raises(ValueError, match="starts at t = 0.1 s"):
        simulate_compiled(model, TorqueTable([0.1, 0.2], [[0.0, 0.0], [1.0, 1.0]]), 0.3)
    with pytest.raises(ValueError, match="gives 1 joint torques, the model has 2"):
        simulate_compiled(model, flexarm.constant_torque([1.0]), 0.3)
    with pytest.raises(ValueError, match=r"torques: expected one TorqueTable or controller, or 2, got 3"):
        simulate_batch(model, [model.parameters] * 2, [TABLES["smooth bang-bang"]] * 3, 0.1)
    count = len(model.parameter_names)
    with pytest.raises(ValueError, match=rf"robots_or_parameter_arrays\[0\]: expected a Robot or a parameter "
                                         rf"array of shape \({count},\) \(layout model.parameter_names\), "
                                         rf"got shape \(3,\)"):
        simulate_batch(model, [np.zeros(3)], TABLES["smooth bang-bang"], 0.1)
    for call in (lambda: simulate_batch(model.robot, [model.robot], TABLES["smooth bang-bang"], 0.1),
                 lambda: flexarm.simulate(model.robot, TABLES["smooth bang-bang"], 0.1, integrator="compiled"),
                 lambda: flexarm.simulate(model.robot, TABLES["smooth bang-bang"], 0.1)):   # AttributeErrors before
        with pytest.raises(TypeError, match=r"^simulate(_batch)?\(\) needs a built flexarm.Model \(flexarm.build"
                                            r"\(robot\) or flexarm.load\(directory\)\), got a Robot"):
            call()
    for single in (model.robot, model.parameters, 3):   # one run not in a list: a bare TypeError before
        with pytest.raises(TypeError, match=r"robots_or_parameter_arrays: expected a sequence with one Robot or "
                                            r"parameter array per run, got .* \(an? \w+.*\); for one run, pass \[it\]"):
            simulate_batch(model, single, TABLES["smooth bang-bang"], 0.1)
    with pytest.raises(ValueError, match="threads must be a positive integer, got 0"):
        simulate_batch(model, [model.parameters], TABLES["smooth bang-bang"], 0.1, threads=0)
    with pytest.raises(ValueError, match="on_failure must be 'raise' or 'return'"):
        simulate_batch(model, [model.parameters], TABLES["smooth bang-bang"], 0.1, on_failure="ignore")


def test_non_finite_parameters_are_named(model):
    bad = model.parameters
    names = model.parameter_names
    bad[3], bad[10] = np.nan, np.inf
    with pytest.raises(ValueError, match=rf"robots_or_parameter_arrays\[1\]: the parameters must be finite; "
                                         rf"not finite: {names[3]} = nan, {names[10]} = inf$"):
        simulate_batch(model, [model.parameters, bad], TABLES["smooth bang-bang"], 0.1)


def test_a_robot_of_the_batch_whose_modes_cannot_be_solved_names_its_field(built_model, flexible_1link):
    model = built_model(flexible_1link)
    section = replace(flexible_1link.links[0].section, rotary_inertia=(0.0, 2.0e-4, 3.0e-4))
    no_polar = replace(flexible_1link, links=(replace(flexible_1link.links[0], section=section),))
    table = flexarm.constant_torque([0.0])
    with pytest.raises(RobotDescriptionError, match=r"^robots_or_parameter_arrays\[1\].*links\[1\]\.modes\."
                                                    r"torsion: link.section.rotary_inertia\[0\] must be > 0"):
        simulate_batch(model, [flexible_1link, no_polar], table, 0.01)
