"""The integration contract both integrators share (flexarm.integration): method names, the options
check, the output times and the failure messages, each through ``flexarm.simulate`` with either
integrator on the arm of the paper's experiment (:func:`flexarm.experiment.paper_robot`)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import flexarm
from flexarm import SimulationError, bang_bang, experiment
from flexarm.compiled_integrator import simulate_batch, simulate_compiled
from flexarm.integration import METHODS, check_options, method_named, simulation_error

TABLE = bang_bang((0.5, 0.1), ((0.25123, 0.50311), (0.30071, 0.60137)))
INTEGRATORS = ("scipy", "compiled")


@pytest.fixture(scope="module")
def model(built_model):
    return built_model(experiment.paper_robot())


def assert_same_result(a, b):
    for name in ("t", "x", "xd", "tau", "end_effector", "kinetic", "potential"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("name, integrator, expected", [
    ("DOP853", "scipy", "DOP853"), ("dop853", "scipy", "DOP853"), ("Dop853", "compiled", "DOP853"),
    ("RK45", "compiled", "RK45"), ("dopri5", "scipy", "RK45"), ("DOPRI5", "compiled", "RK45"),
    ("rk45", "scipy", "RK45"), ("radau", "scipy", "Radau"), ("bdf", "scipy", "BDF"),
    ("Lsoda", "scipy", "LSODA"), ("rk4", "compiled", "RK4"), ("RK4", "compiled", "RK4"),
])
def test_method_names_are_scipys_in_any_case_with_aliases(name, integrator, expected):
    assert method_named(name, integrator) is METHODS[expected]


@pytest.mark.parametrize("name, integrator, message", [
    ("Radau", "compiled", r"method 'Radau' is implicit and not available in the compiled integrator; "
                          r"choose one of RK45 \(dopri5\), DOP853, RK4, or integrator='scipy'"),
    ("lsoda", "compiled", r"method 'lsoda' is implicit and not available in the compiled integrator"),
    ("rk4", "scipy", r"method 'rk4' is the compiled classical Runge–Kutta with the fixed step h and not "
                     r"available in the scipy integrator; choose one of RK45 \(dopri5\), DOP853, Radau, "
                     r"BDF, LSODA, or integrator='compiled'"),
    ("Euler", "compiled", r"method 'Euler' is unknown; the compiled integrator has RK45 \(dopri5\), "
                          r"DOP853, RK4 \(any case\)"),
    (853, "scipy", r"method 853 is unknown"),
])
def test_a_method_an_integrator_lacks_is_named_with_the_valid_ones(model, name, integrator, message):
    with pytest.raises(ValueError, match=message):
        flexarm.simulate(model, TABLE, 0.1, method=name, integrator=integrator)


BAD_OPTIONS = [
    ({"t_final": "1"}, TypeError, r"t_final must be a positive finite number \[s\], got '1' \(a str\)"),
    ({"t_final": 0.0}, ValueError, r"t_final must be a positive finite number \[s\], got 0.0 \(a float\)"),
    ({"t_final": np.nan}, ValueError, r"t_final must be a positive finite number \[s\], got nan"),
    ({"t_final": True}, TypeError, r"t_final must be a positive finite number \[s\], got True \(a bool\)"),
    ({"output_rate": "200"}, TypeError, r"output_rate must be a positive finite number \[Hz\], got '200' "
                                        r"\(a str\)"),
    ({"output_rate": -1.0}, ValueError, r"output_rate must be a positive finite number \[Hz\]"),
    ({"rtol": "1e-8"}, TypeError, r"rtol must be a number or an array of 16 numbers, each >= 100 eps = "
                                  r"2.22e-14 and finite, got '1e-8' \(a str\)"),
    ({"rtol": 0.0}, ValueError, r"rtol must be a number or an array of 16 numbers, each >= 100 eps"),
    ({"rtol": 1e-15}, ValueError, r"rtol must be .* each >= 100 eps = 2.22e-14 and finite, got 1e-15"),
    ({"atol": np.ones(3)}, ValueError, r"atol must be a number or an array of 16 numbers, each >= 0 and "
                                       r"finite, got array\(\[1., 1., 1.\]\) \(a ndarray of float\)"),
    ({"atol": -1.0}, ValueError, r"atol must be .* each >= 0 and finite, got -1.0"),
    ({"max_step": "0.1"}, TypeError, r"max_step must be a number > min_step = 0.0 \(inf for no limit\) "
                                     r"\[s\], got '0.1' \(a str\)"),
    ({"max_step": 0.0}, ValueError, r"max_step must be a number > min_step = 0.0"),
    ({"max_steps": 0}, ValueError, r"max_steps must be a positive integer, got 0 \(an int\)"),
    ({"max_steps": "10"}, TypeError, r"max_steps must be a positive integer, got '10' \(a str\)"),
    ({"t_eval": [0.0, 0.05, 0.2]}, ValueError, r"t_eval must lie within \[0, t_final = 0.1\] s, got times "
                                               r"from 0.0 to 0.2 s"),
    ({"t_eval": [0.05, 0.0]}, ValueError, r"t_eval must be strictly increasing; t_eval\[1\] = 0.0 follows "
                                          r"t_eval\[0\] = 0.05"),
    ({"t_eval": []}, ValueError, r"t_eval must be a non-empty 1-D array of finite times"),
    ({"t_eval": [0.0], "output_rate": 10.0}, ValueError, r"give output_rate .* or t_eval .*, not both"),
    ({"x0": np.zeros(3)}, ValueError, r"x0 has shape \(3,\); expected \(8,\), one value per coordinate"),
    ({"xd0": "0"}, TypeError, r"xd0 must be numbers, got '0' \(a str\)"),
]


@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("options, error, message", BAD_OPTIONS)
def test_bad_options_are_named_alike_by_both_integrators(model, integrator, options, error, message):
    """One check (check_options) for both: the same option gives the same message."""
    arguments = {"t_final": 0.1} | options
    with pytest.raises(error, match=message):
        flexarm.simulate(model, TABLE, arguments.pop("t_final"), integrator=integrator, **arguments)


@pytest.mark.parametrize("integrator, options, message", [
    ("scipy", {"method": "Radau", "step_control": "pi"},
     r"step_control does not apply to Radau in the scipy integrator: it is an option of the compiled "
     r"integrator's RK45 and DOP853"),
    ("scipy", {"step_control": "scipy"}, r"step_control does not apply to DOP853 in the scipy integrator"),
    ("scipy", {"min_step": 1e-6}, r"min_step does not apply to DOP853 in the scipy integrator: it is an "
                                  r"option of the compiled integrator's RK45 and DOP853"),
    ("scipy", {"h": 1e-4}, r"h does not apply to DOP853 in the scipy integrator: it is an option of RK4"),
    ("compiled", {"h": 1e-4}, r"h does not apply to DOP853 in the compiled integrator"),
    ("compiled", {"method": "RK4"}, r"h, the fixed step \[s\], is required by method RK4"),
    ("compiled", {"method": "rk4", "h": 1e-4, "rtol": 1e-6},
     r"rtol does not apply to RK4 in the compiled integrator: it is an option of the adaptive methods"),
    ("compiled", {"method": "rk4", "h": 1e-4, "max_step": 1e-3}, r"max_step does not apply to RK4 .*"
                                                                 r"RK4's step is h"),
    ("compiled", {"method": "rk4", "h": 1e-4, "step_control": "pi"}, r"step_control does not apply to RK4"),
    ("compiled", {"method": "rk4", "h": "1e-4"}, r"h must be a positive finite step \[s\], got '1e-4'"),
    ("compiled", {"method": "rk4", "h": -1.0}, r"h must be a positive finite step \[s\], got -1.0"),
    ("compiled", {"jacobian": lambda t, y: np.eye(16)},
     r"jacobian does not apply to DOP853 in the compiled integrator: it is an option of the scipy "
     r"integrator's implicit methods"),
    ("compiled", {"step_control": "PID"}, r"step_control must be one of \('pi', 'scipy'\) \(any case\), "
                                          r"got 'PID' \(a str\)"),
    ("compiled", {"min_step": -1.0}, r"min_step must be a finite number >= 0 \[s\], got -1.0"),
    ("compiled", {"min_step": 1e-3, "max_step": 1e-4}, r"max_step must be a number > min_step = 0.001"),
])
def test_options_that_do_not_apply_to_the_method_are_rejected(model, integrator, options, message):
    with pytest.raises((ValueError, TypeError), match=message):
        flexarm.simulate(model, TABLE, 0.1, integrator=integrator, **options)


def test_the_compiled_entry_points_check_the_options_like_simulate(model):
    for call in (lambda **o: simulate_compiled(model, TABLE, 0.1, **o),
                 lambda **o: simulate_batch(model, [model.parameters], TABLE, 0.1, **o)):
        with pytest.raises(ValueError, match=r"method 'BDF' is implicit and not available in the compiled"):
            call(method="BDF")
        with pytest.raises(TypeError, match=r"rtol must be .*, got '1e-8' \(a str\)"):
            call(rtol="1e-8")


def test_checked_options_fill_in_the_defaults():
    scipy_options = check_options("scipy", 16, 1.2)
    assert scipy_options.method is METHODS["DOP853"] and (scipy_options.rtol, scipy_options.atol) == (1e-8, 1e-10)
    assert scipy_options.max_step == np.inf and scipy_options.min_step is None
    assert scipy_options.step_control is None and len(scipy_options.times) == 241
    compiled = check_options("compiled", 16, 1.2, method="dopri5", step_control="PI")
    assert compiled.method is METHODS["RK45"] and compiled.step_control == "pi" and compiled.min_step == 0.0
    rk4 = check_options("compiled", 16, 1.2, method="rk4", h=1e-4)
    assert (rk4.rtol, rk4.atol, rk4.max_step, rk4.h) == (None, None, None, 1e-4)


@pytest.mark.parametrize("integrator, method, extra", [
    ("scipy", "DOP853", {}), ("compiled", "DOP853", {}), ("compiled", "RK45", {}),
    ("compiled", "RK4", {"h": 1e-4}),
])
def test_t_final_off_the_grid_is_the_last_sample(model, integrator, method, extra):
    result = flexarm.simulate(model, TABLE, 0.1234, integrator=integrator, method=method, **extra)
    np.testing.assert_array_equal(result.t, np.append(np.arange(25) / 200.0, 0.1234))
    full = flexarm.simulate(model, TABLE, 0.2, integrator=integrator, method=method,
                            t_eval=[0.0, 0.1234], **extra)
    scale = np.abs(full.x).max(axis=0)
    assert (np.abs(result.x[-1] - full.x[-1]) / scale).max() < 1e-6
    few = flexarm.simulate(model, TABLE, 0.1, integrator=integrator, method=method, output_rate=7.0, **extra)
    np.testing.assert_array_equal(few.t, [0.0, 0.1])


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_explicit_sample_times_are_the_samples_of_the_grid_run(model, integrator):
    """Samples do not change the steps (dense output), so t_eval on grid points gives the grid's values."""
    grid = flexarm.simulate(model, TABLE, 0.3, integrator=integrator)
    k = [0, 13, 50, 51, 60]
    chosen = flexarm.simulate(model, TABLE, 0.3, integrator=integrator, t_eval=grid.t[k])
    np.testing.assert_array_equal(chosen.t, grid.t[k])
    np.testing.assert_array_equal(chosen.x, grid.x[k])
    np.testing.assert_array_equal(chosen.tau, grid.tau[k])
    late = flexarm.simulate(model, TABLE, 0.3, integrator=integrator, t_eval=[0.1, 0.2])   # no t = 0
    np.testing.assert_array_equal(late.x, grid.x[[20, 40]])


def test_step_control_min_step_and_max_steps_pass_through_simulate(model):
    for options in ({"step_control": "scipy"}, {"step_control": "PI", "max_step": 1e-3},
                    {"method": "dopri5", "min_step": 1e-9}):
        assert_same_result(flexarm.simulate(model, TABLE, 0.2, integrator="compiled", **options),
                           simulate_compiled(model, TABLE, 0.2, **options))
    with pytest.raises(SimulationError, match=r"the DOP853 step size fell below the minimum max\(min_step = "
                                              r"0.001 s"):
        flexarm.simulate(model, TABLE, 0.2, integrator="compiled", min_step=1e-3)
    for integrator in INTEGRATORS:
        with pytest.raises(SimulationError, match=r"max_steps = 30 steps did not reach t = 0.2 s"):
            flexarm.simulate(model, TABLE, 0.2, integrator=integrator, max_steps=30)


def test_an_unstable_fixed_step_is_named_as_the_cause(model):
    with pytest.raises(SimulationError) as info:
        flexarm.simulate(model, TABLE, 0.5, integrator="compiled", method="rk4", h=1e-2)
    message = str(info.value)
    assert ("RK4 diverged with the fixed step h = 0.01 s: the step is probably above the stability limit "
            "of the fastest mode (476.9 Hz at rest: RK4 is stable for h below about 0.00093 s); use a "
            "smaller h or an adaptive method (RK45, DOP853)") in message
    assert "positive definite" not in message
    stable = flexarm.simulate(model, TABLE, 0.05, integrator="compiled", method="rk4", h=5e-4)
    assert np.isfinite(stable.x).all()


def test_a_failure_at_the_start_of_a_fixed_step_run_is_not_blamed_on_the_step(model):
    bad = model.parameters
    bad[model.parameter_names.index("C1_1_y1_y1")] = -1.0       # a negative modal mass
    with pytest.raises(SimulationError, match=r"at t = 0.0 s: the model could not be evaluated: inertia "
                                              r"matrix not positive definite or not finite \(pivot 2, row d1_y1\)"):
        simulate_batch(model, [bad], TABLE, 0.1, method="RK4", h=1e-4)


def test_an_infinite_torque_gives_one_short_message_with_the_state_once(model):
    def torque(t, x, xd):
        return [np.inf if t > 0.01 else 0.5, 0.1]
    with pytest.raises(SimulationError) as info:
        flexarm.simulate(model, torque, 0.1)
    message = str(info.value)
    assert message.startswith(f"simulation failed at t = {info.value.t!r} s: the model could not be "
                              f"evaluated: the acceleration is not finite: tau1 = inf is not finite (the "
                              f"inertia matrix is positive definite); state: q1 = ")
    assert message.count("q1 = ") == 1 and message.count("d2_y3_dot = ") == 1 and "tau2" not in message
    assert len(message) < 600, len(message)


def test_a_long_state_is_digested_in_the_message():
    names = [f"q{j}" if k == 0 else f"d{j}_y{k}" for j in (1, 2) for k in range(7)]   # 2 * 14 components
    model = SimpleNamespace(coordinates=tuple(names))
    state = np.zeros(28)
    state[3], state[20], state[27] = 0.5, -3.0, np.nan
    error = simulation_error(model, 0.25, state, "a reason", SimpleNamespace(t=np.array([0.0, 0.01])))
    assert str(error) == ("simulation failed at t = 0.25 s: a reason; state (28 values, all in "
                          "SimulationError.state): non-finite d2_y6_dot = nan; largest d1_y6_dot = -3, "
                          "d1_y3 = 0.5 (partial result: 2 samples up to t = 0.01 s)")
    np.testing.assert_array_equal(error.state, state)
