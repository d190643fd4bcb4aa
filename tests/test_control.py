"""Joint controllers (flexarm.control) in both integrators.

The references the code did not produce: the closed form of the quintic, numpy's interpolation, a
rigid pendulum's inverse dynamics and gravity torque by hand (J = rho l^3 / 3 + M l^2), the LQR gain
of a double integrator in closed form, a PD law written in C by the test (the hook), and the scipy
integrator against the compiled one with the same controller. The C law is compared with the Python
law at random states through the generated ``control_torque``.
"""
from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import cffi
import numpy as np
import pytest

import flexarm
from flexarm import Joint, Link, Robot, SimulationError, SimulationResult, control
from flexarm.compile import compiler_command
from flexarm.compiled_integrator import control_torque, simulate_batch, simulate_compiled
from flexarm.sim_cli import main
from flexarm.torques import TorqueEvaluationError
from conftest import BUILD_DIR, soft_section

Q1 = np.radians([30.0, 30.0])
MOVE = control.quintic([0.0, 0.0], Q1, 1.0)
"""The README's move: both joints 0 -> 30 deg in 1 s."""
KP, KD = [10.0, 2.5], [2.0, 0.5]
"""The README's PD gains [N m/rad], [N m s/rad]."""

PD_LAW_C = r"""
/* The PD law of flexarm.control.pd on the quintic 0 -> q1 in T, written out by hand.
 * user = [kp (NLINKS), kd (NLINKS), q0 (NLINKS), q1 (NLINKS), T]. */
static const int JOINTS[NLINKS] = {JOINT_INDICES};

int pd_law(void *user, double t, const double *x, const double *xd, double *tau)
{
    const double *u = user;
    const double T = u[4 * NLINKS], s = t < T ? t / T : 1.0;
    for (int j = 0; j < NLINKS; ++j) {
        const double delta = u[3 * NLINKS + j] - u[2 * NLINKS + j];
        const double q_ref = u[2 * NLINKS + j] + delta * s * s * s * (10.0 + s * (-15.0 + 6.0 * s));
        const double qd_ref = delta * 30.0 * s * s * (1.0 - s) * (1.0 - s) / T;
        tau[j] = u[j] * (q_ref - x[JOINTS[j]]) + u[NLINKS + j] * (qd_ref - xd[JOINTS[j]]);
    }
    return 0;
}

/* Fails from t = 0.05 s on with the status 7. */
int failing_law(void *user, double t, const double *x, const double *xd, double *tau)
{
    for (int j = 0; j < NLINKS; ++j)
        tau[j] = 0.0;
    return t >= 0.05 ? 7 : 0;
}

/* Writes joint 1's torque only. */
int forgetful_law(void *user, double t, const double *x, const double *xd, double *tau)
{
    tau[0] = 0.0;
    return 0;
}
"""


@pytest.fixture(scope="module")
def model(built_model):
    return built_model(flexarm.default_robot())


@pytest.fixture(scope="module")
def pendulum(built_model):
    """A rigid link in a vertical plane (gravity along -y), no rotary inertia: a pendulum whose
    J = rho l^3 / 3 + M l^2 and gravity torque g (rho l^2 / 2 + M l) cos q are known by hand."""
    link = Link(length=0.4, section=soft_section(0.6, rotary=(0.0, 0.0, 0.0)), tip_mass=0.3)
    robot = Robot(name="ctl_pendulum", joints=(Joint(),), links=(link,), gravity=(0.0, -9.81, 0.0))
    return built_model(robot)


def pendulum_constants():
    """(J [kg m^2], g (rho l^2 / 2 + M l) [N m]) of the pendulum fixture."""
    rho, length, mass = 0.6, 0.4, 0.3
    return rho * length ** 3 / 3 + mass * length ** 2, 9.81 * (rho * length ** 2 / 2 + mass * length)


@pytest.fixture(scope="module")
def law_library(model, tmp_path_factory):
    """The PD law of PD_LAW_C compiled with the project's compiler into a shared library."""
    directory = tmp_path_factory.mktemp("law")
    source, library = directory / "law.c", directory / "law.so"
    joints = ", ".join(str(j) for j in model.joint_indices)
    source.write_text(f"#define NLINKS {model.n_links}\n" + PD_LAW_C.replace("JOINT_INDICES", joints))
    subprocess.run([*compiler_command(), "-O2", "-std=c99", "-fPIC", "-shared", str(source), "-o",
                    str(library)], check=True, capture_output=True)
    return library


def random_states(model, rng, count=50):
    """(t, x, xd) at random: times before, in and after the move, states around it."""
    for _ in range(count):
        yield (rng.uniform(0.0, 1.5), 0.3 * rng.standard_normal(model.ndof),
               2.0 * rng.standard_normal(model.ndof))


def max_error_message(compiled, scipy_run, band):
    """The tracking summary of the compiled run for an assertion message."""
    error = compiled.q - Q1
    settling = [control.settling_time(compiled.t, error[:, j], band) for j in range(2)]
    return (f"final error {np.degrees(error[-1]).round(5).tolist()} deg, settling time (|error| <= "
            f"{np.degrees(band):.3g} deg) {settling} s, max |compiled - scipy| "
            f"{np.abs(compiled.q - scipy_run.q).max():.2e} rad")


# ---- the reference ------------------------------------------------------------------------------

def test_quintic_follows_the_closed_form_with_its_derivatives(rng):
    q0, q1 = np.array([0.1, -0.4, 0.0]), np.array([0.7, 0.2, 0.0])
    duration, start = np.array([1.0, 0.6, 0.3]), np.array([0.0, 0.25, 0.1])
    reference = control.quintic(q0, q1, duration, start)
    assert reference.breaks.tolist() == [0.0, 0.1, 0.25, 0.4, 0.85, 1.0]
    assert reference.jumps == ()          # q, qd and qdd are continuous: the scipy path never restarts
    for t in [*rng.uniform(0.0, 1.3, 200), *reference.breaks]:
        s = np.clip((t - start) / duration, 0.0, 1.0)
        q, qd, qdd = reference.at(t)
        np.testing.assert_allclose(q, q0 + (q1 - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5), rtol=0, atol=1e-14)
        np.testing.assert_allclose(qd, (q1 - q0) * 30 * s**2 * (1 - s)**2 / duration, rtol=0, atol=1e-14)
        np.testing.assert_allclose(qdd, (q1 - q0) * 60 * s * (1 - s) * (1 - 2 * s) / duration**2, rtol=0,
                                   atol=1e-13)


def test_table_reference_interpolates_linearly_and_holds_the_last_sample(rng):
    times, positions = np.array([0.0, 0.2, 0.5]), np.array([[0.0, 1.0], [0.4, 1.0], [0.1, 0.0]])
    reference = control.table_reference(times, positions)
    for t in rng.uniform(0.0, 0.8, 100):
        q, qd, qdd = reference.at(t)
        np.testing.assert_allclose(q, [np.interp(t, times, positions[:, j]) for j in range(2)], atol=1e-15)
        k = min(np.searchsorted(times, t, side="right") - 1, 2)
        slope = (positions[k + 1] - positions[k]) / (times[k + 1] - times[k]) if k < 2 else 0.0
        np.testing.assert_allclose(qd, slope, atol=1e-14)
        np.testing.assert_array_equal(qdd, 0.0)
    assert reference.jumps == (0.2, 0.5)   # the velocity jumps at the samples


# ---- the law in C and in Python -----------------------------------------------------------------

@pytest.mark.parametrize("feedforward", control.FEEDFORWARDS)
def test_the_c_law_is_the_python_law_at_random_states(model, rng, feedforward):
    """control_torque (C) against controller(t, x, xd) (Python): PD and state feedback, each
    feed-forward, saturation active on some states, a quintic and a table reference."""
    table = control.table_reference([0.0, 0.3, 0.9], [[0.0, 0.0], [0.2, -0.1], [0.5, 0.5]])
    gain = rng.standard_normal((2, 2 * model.ndof))
    controllers = [control.pd(model, KP, KD, MOVE, feedforward=feedforward, tau_max=[1.5, 0.4]),
                   control.state_feedback(model, gain, table, feedforward=feedforward, tau_max=[2.0, np.inf])]
    limited = 0
    for controller in controllers:
        for t, x, xd in random_states(model, rng):
            c_tau, python_tau = control_torque(model, controller, t, x, xd), controller(t, x, xd)
            np.testing.assert_allclose(c_tau, python_tau, rtol=1e-14, atol=1e-14)
            assert np.all(np.abs(c_tau) <= controller.tau_max)
            limited += np.sum(np.abs(c_tau) == controller.tau_max)
    assert limited > 20


def test_the_linear_law_is_pd_plus_the_feedforward_by_hand(pendulum, rng):
    """On the pendulum: tau = tau_ff + kp (q_ref - q) + kd (qd_ref - qd), with tau_ff the hand-made
    gravity torque, or J qdd_ref + the gravity torque."""
    inertia, gravity = pendulum_constants()
    reference = control.quintic([0.2], [1.1], 0.8)
    for feedforward in control.FEEDFORWARDS:
        controller = control.pd(pendulum, [3.0], [0.4], reference, feedforward=feedforward)
        for t, x, xd in random_states(pendulum, rng, 20):
            (q, qd, qdd) = (v[0] for v in reference.at(t))
            expected = {"none": 0.0, "gravity": gravity * np.cos(q),
                        "inverse_dynamics": inertia * qdd + gravity * np.cos(q)}[feedforward]
            expected += 3.0 * (q - x[0]) + 0.4 * (qd - xd[0])
            np.testing.assert_allclose(control_torque(pendulum, controller, t, x, xd), [expected], rtol=1e-13)


def test_inverse_dynamics_feedforward_alone_moves_the_rigid_pendulum_along_the_reference(pendulum):
    """No feedback at all (kp = kd = 0): the rigid-body inverse dynamics is the exact input."""
    reference = control.quintic([0.2], [1.1], 0.8)
    controller = control.pd(pendulum, [0.0], [0.0], reference, feedforward="inverse_dynamics")
    for integrator in ("compiled", "scipy"):
        result = flexarm.simulate(pendulum, controller, 1.0, x0=[0.2], integrator=integrator,
                                  rtol=1e-10, atol=1e-12)
        expected = np.array([reference.at(t)[0] for t in result.t])
        np.testing.assert_allclose(result.q, expected, rtol=0, atol=1e-8)


def test_gravity_feedforward_removes_the_static_error(pendulum):
    """Held at 0.6 rad by a PD: with the gravity feed-forward the arm settles there, without it
    kp e = the gravity torque."""
    inertia, gravity = pendulum_constants()
    hold = control.quintic([0.6], [0.6], 1.0)
    for feedforward, expected in (("gravity", 0.6), ("none", None)):
        controller = control.pd(pendulum, [20.0], [1.0], hold, feedforward=feedforward)
        result = flexarm.simulate(pendulum, controller, 6.0, x0=[0.6], integrator="compiled")
        q = result.q[-1, 0]
        if expected is None:     # the static balance 20 (0.6 - q) = g (...) cos q
            assert abs(20.0 * (0.6 - q) - gravity * np.cos(q)) < 1e-6
        else:
            assert abs(q - expected) < 1e-9


# ---- the 30 deg move in both integrators (Must show 1) --------------------------------------------

def test_tracking_the_30_degree_move_the_compiled_and_the_scipy_path_agree(model):
    """The README's PD with the inverse-dynamics feed-forward over the move and 0.2 s after it,
    rtol 1e-8, atol 1e-10 in both: every coordinate agrees to 1e-6 (measured: 1.4e-12), the torques
    to 1e-6 N m (measured: 1e-7, the kd term of the fast modes' velocities)."""
    controller = control.pd(model, KP, KD, MOVE, feedforward="inverse_dynamics")
    runs = {integrator: flexarm.simulate(model, controller, 1.2, integrator=integrator, rtol=1e-8, atol=1e-10)
            for integrator in ("compiled", "scipy")}
    compiled, scipy_run = runs["compiled"], runs["scipy"]
    message = max_error_message(compiled, scipy_run, np.radians(0.05))
    assert np.abs(compiled.x - scipy_run.x).max() < 1e-6, message
    assert np.abs(compiled.tau - scipy_run.tau).max() < 1e-6, message


def test_the_move_settles_within_a_tenth_of_a_degree(model):
    """The README's numbers: the move to 3 s in C; the joints within 0.05 deg of 30 deg from about
    1.6 s on, the tips within 0.1 mm from about 1.4 s on."""
    controller = control.pd(model, KP, KD, MOVE, feedforward="inverse_dynamics")
    result = simulate_compiled(model, controller, 3.0)
    error = result.q - Q1
    settling = [control.settling_time(result.t, error[:, j], np.radians(0.05)) for j in range(2)]
    tips = [control.settling_time(result.t, result.tip_deflection()[:, j], 1e-4) for j in range(2)]
    message = f"final error {np.degrees(error[-1])} deg, settling {settling} s, tips {tips} s"
    assert np.abs(np.degrees(error[-1])).max() < 1e-3, message
    assert max(settling) < 2.0 and max(tips) < 2.0, message


def test_a_table_reference_runs_in_both_integrators_through_its_jumps(model):
    """The velocity of a table reference jumps at its samples: the compiled steps end there, the scipy
    path restarts there. At 0.9 s the arm is nearly at rest: a restart with scipy's fresh initial
    step (instead of the step size reached) blew up the stages there."""
    reference = control.table_reference([0.0, 0.3, 0.9], [[0.0, 0.0], [0.1, 0.1], [0.1001, 0.1001]])
    controller = control.pd(model, KP, [0.5, 0.125], reference)
    assert controller.breakpoints == (0.3, 0.9)
    runs = [flexarm.simulate(model, controller, 1.2, integrator=integrator) for integrator in ("compiled", "scipy")]
    assert np.abs(runs[0].x - runs[1].x).max() < 1e-6


# ---- saturation (Must show 2) ---------------------------------------------------------------------

class RecordingModel:
    """A model whose ``accel_into`` records the torques of every stage (everything else is the
    wrapped model's)."""

    def __init__(self, model):
        self._model, self.torques = model, []

    def __getattr__(self, name):
        return getattr(self._model, name)

    def accel_into(self, x, xd, tau, out):
        self.torques.append(tau.copy())
        self._model.accel_into(x, xd, tau, out)


def test_saturation_holds_at_every_stage_and_sample(model):
    """A limit far below what the move asks for: every torque of every scipy stage and every output
    sample of both integrators within it, the limit reached, and the two runs agreeing."""
    tau_max = np.array([0.25, 0.03])
    controller = control.pd(model, KP, KD, MOVE, feedforward="inverse_dynamics", tau_max=tau_max)
    recording = RecordingModel(model)
    scipy_run = flexarm.simulate(recording, controller, 0.6, rtol=1e-8, atol=1e-10)
    compiled = flexarm.simulate(model, controller, 0.6, integrator="compiled", rtol=1e-8, atol=1e-10)
    stages = np.array(recording.torques)
    assert len(stages) == scipy_run.stats.accelerations
    for torques in (stages, scipy_run.tau, compiled.tau):
        assert np.all(np.abs(torques) <= tau_max)
    assert np.all(np.abs(compiled.tau).max(axis=0) == tau_max)          # the limit is reached
    assert np.abs(compiled.x - scipy_run.x).max() < 1e-6


# ---- a user's law in C (Must show 3) ------------------------------------------------------------

def hook_controller(model, library, tau_max=None):
    user = [*KP, *KD, 0.0, 0.0, *Q1, 1.0]
    return control.c_law(model, library, "pd_law", user_data=user, tau_max=tau_max, breakpoints=[1.0])


def test_the_c_hook_is_the_built_in_pd_to_rounding(model, law_library, rng):
    hook = hook_controller(model, law_library, tau_max=[1.0, 0.1])
    built_in = control.pd(model, KP, KD, MOVE, tau_max=[1.0, 0.1])
    for t, x, xd in random_states(model, rng, 200):
        expected = control_torque(model, built_in, t, x, xd)
        scale = np.abs(KP) * 0.5 + np.abs(KD) * 5.0       # the size of the law's terms at these states
        assert np.all(np.abs(control_torque(model, hook, t, x, xd) - expected) <= 1e-14 * scale)
        assert np.all(np.abs(hook(t, x, xd) - expected) <= 1e-14 * scale)    # called through cffi
    # fixed steps: the same arithmetic up to rounding, step by step (measured: 2e-15 rad, 2e-14 N m)
    runs = [simulate_compiled(model, c, 1.3, method="rk4", h=2e-5) for c in (hook, built_in)]
    assert np.abs(runs[0].x - runs[1].x).max() < 1e-13
    assert np.abs(runs[0].tau - runs[1].tau).max() < 1e-12


def test_the_c_hook_runs_in_both_integrators_like_the_built_in_pd(model, law_library):
    """Adaptive steps at rtol 1e-10: a rounding difference may flip a step's acceptance, so the bound
    is the tolerance (measured: 2e-15, the same steps)."""
    hook = hook_controller(model, law_library)
    built_in = control.pd(model, KP, KD, MOVE)
    reference = simulate_compiled(model, built_in, 0.5, rtol=1e-10, atol=1e-12)
    for integrator in ("compiled", "scipy"):
        result = flexarm.simulate(model, hook, 0.5, integrator=integrator, rtol=1e-10, atol=1e-12)
        assert np.abs(result.x - reference.x).max() < 1e-10, integrator


def test_a_cffi_callback_is_a_law_too(model):
    ffi = cffi.FFI()
    calls = []

    @ffi.callback("int(void *, double, const double *, const double *, double *)")
    def law(user, t, x, xd, tau):
        calls.append(t)
        tau[0], tau[1] = -3.0 * x[0], 0.5
        return 0
    controller = control.c_law(model, function=law, tau_max=[np.inf, 0.2])
    x = np.full(model.ndof, 0.5)
    np.testing.assert_array_equal(control_torque(model, controller, 0.3, x, x), [-1.5, 0.2])
    result = flexarm.simulate(model, controller, 0.05, integrator="compiled", output_rate=100.0)
    assert len(calls) > result.stats.accelerations and np.all(result.tau[:, 1] == 0.2)


@pytest.mark.parametrize("integrator", ("compiled", "scipy"))
def test_a_failing_c_law_stops_the_run_with_its_status(model, law_library, integrator):
    """The law fails from 0.05 s on, a breakpoint: the step ending there fails at its last stage."""
    controller = control.c_law(model, law_library, "failing_law", breakpoints=[0.05])
    with pytest.raises(SimulationError, match=r"simulation failed at t = 0.05 s: the control law returned 7 "
                                              r"\(non-zero: it failed\); state: q1 = ") as info:
        flexarm.simulate(model, controller, 0.2, integrator=integrator, output_rate=100.0)
    partial = info.value.partial.t
    np.testing.assert_array_equal(partial, np.arange(len(partial)) / 100.0)
    assert 0 < len(partial) <= 5
    with pytest.raises(TorqueEvaluationError, match="the control law returned 7"):
        control_torque(model, controller, 0.06, np.zeros(model.ndof), np.zeros(model.ndof))


@pytest.mark.parametrize("integrator, message", [
    ("compiled", r"^simulation failed at t = 0.0 s: the acceleration or the state became non-finite"),
    ("scipy", r"^torque at t = 0 is not finite: \[ 0\. nan\]"),
])
def test_a_torque_the_c_law_leaves_unwritten_fails_the_run(model, law_library, integrator, message):
    """The torque buffer starts as NaN in both integrators, so an unwritten joint cannot apply
    whatever the memory held (the compiled loop reports it as a SimulationError, the scipy path's check
    of the first torque as a ValueError)."""
    controller = control.c_law(model, law_library, "forgetful_law")
    with pytest.raises((SimulationError, ValueError), match=message):
        flexarm.simulate(model, controller, 0.1, integrator=integrator)
    tau = control_torque(model, controller, 0.0, np.zeros(model.ndof), np.zeros(model.ndof))
    assert tau[0] == 0.0 and np.isnan(tau[1])


# ---- batches ------------------------------------------------------------------------------------

def test_a_batch_runs_each_controller_on_its_own_robot(model):
    """Per-run gains, references and robots; each run equals the run alone. The feed-forward keeps
    the parameters of the model the controller was made for (the nominal arm)."""
    robot = flexarm.default_robot()
    heavy = replace(robot, links=(replace(robot.links[0], tip_mass=0.6), robot.links[1]))
    controllers = [control.pd(model, KP, KD, MOVE, feedforward="inverse_dynamics"),
                   control.pd(model, [5.0, 1.0], [1.0, 0.2], control.quintic([0, 0], [0.2, -0.3], 0.5)),
                   control.state_feedback(model, control.pd(model, KP, KD, MOVE).gain, MOVE, tau_max=[0.5, 0.05])]
    robots = [robot, heavy, robot]
    batch = simulate_batch(model, robots, controllers, 0.3, threads=2)
    for result, robot_k, controller in zip(batch, robots, controllers):
        alone = simulate_compiled(model.with_parameters(robot_k), controller, 0.3)
        np.testing.assert_array_equal(result.x, alone.x)
        np.testing.assert_array_equal(result.tau, alone.tau)
    assert not np.array_equal(batch[0].x, simulate_compiled(model.with_parameters(heavy), controllers[0], 0.3).x)
    heavy_model, rest = model.with_parameters(heavy), np.zeros(model.ndof)
    nominal = control_torque(heavy_model, controllers[0], 0.25, rest, rest)   # accelerating: q_ref'' != 0
    np.testing.assert_array_equal(nominal, control_torque(model, controllers[0], 0.25, rest, rest))
    own = control.pd(heavy_model, KP, KD, MOVE, feedforward="inverse_dynamics")
    assert np.abs(control_torque(heavy_model, own, 0.25, rest, rest) - nominal).max() > 1e-3


def test_a_batch_mixes_tables_and_controllers(model):
    table = flexarm.bang_bang((0.5, 0.1), ((0.1, 0.2), (0.1, 0.2)))
    controller = control.pd(model, KP, KD, MOVE)
    batch = simulate_batch(model, [model.parameters] * 2, [table, controller], 0.25)
    np.testing.assert_array_equal(batch[0].x, simulate_compiled(model, table, 0.25).x)
    np.testing.assert_array_equal(batch[1].x, simulate_compiled(model, controller, 0.25).x)


# ---- linearisation and LQR ------------------------------------------------------------------------

def test_lqr_gain_of_the_rigid_pendulum_held_level_has_the_closed_form(pendulum):
    """Held level (q = 0) by its gravity torque, the pendulum's gravity stiffness is zero: J qdd = tau,
    whose LQR gain for Q = diag(a, b), R = r is (sqrt(a / r), sqrt(b / r + 2 J sqrt(a / r)))."""
    inertia, gravity = pendulum_constants()
    a, b, r = 4.0, 0.5, 0.2
    gain = control.lqr_gain(pendulum, np.diag([a, b]), [[r]], x=[0.0], tau=[gravity])
    np.testing.assert_allclose(gain, [[np.sqrt(a / r), np.sqrt(b / r + 2 * inertia * np.sqrt(a / r))]],
                               rtol=1e-7)


def test_lqr_state_feedback_stabilises_the_flexible_arm_in_both_integrators(model):
    q = np.diag([100.0, 1e3, 1e3, 1e3, 100.0, 1e3, 1e3, 1e3] + [1.0] * 8)
    gain = control.lqr_gain(model, q, np.eye(2))
    a, b = control.linearization(model)
    assert np.linalg.eigvals(a - b @ gain).real.max() < 0
    controller = control.state_feedback(model, gain, control.quintic([0, 0], [0.1, 0.1], 0.2))
    runs = [flexarm.simulate(model, controller, 0.3, integrator=integrator) for integrator in ("compiled", "scipy")]
    assert np.abs(runs[0].x - runs[1].x).max() < 1e-6


@pytest.mark.parametrize("q, r, message", [
    ([[1.0, 0.5], [0.0, 1.0]], [[1.0]], "Q must be symmetric"),
    ([[-1.0, 0.0], [0.0, 1.0]], [[1.0]], "Q must be positive semi-definite"),
    ([[1.0, 0.0], [0.0, np.nan]], [[1.0]], "Q must be finite"),
    (np.eye(2), [[0.0]], "R must be positive definite"),
])
def test_lqr_gain_refuses_weights_the_riccati_equation_cannot_use(pendulum, q, r, message):
    gravity = pendulum_constants()[1]
    with pytest.raises(ValueError, match=message):
        control.lqr_gain(pendulum, q, r, x=[0.0], tau=[gravity])


def test_settling_time_is_where_the_error_enters_the_band_for_good():
    t = np.arange(6.0)
    assert control.settling_time(t, [3.0, -2.0, 0.5, 1.5, 0.2, -0.1], 1.0) == 4.0
    assert control.settling_time(t, [0.0] * 6, 1.0) == 0.0
    assert control.settling_time(t, [0.0] * 5 + [2.0], 1.0) == np.inf
    assert control.settling_time(t, np.array([[0.0, 3.0]] * 3 + [[0.0, 0.0]] * 3), [1.0, 1.0]) == 3.0


# ---- bad input (Must show 4) ----------------------------------------------------------------------

BAD_CONTROLLERS = [
    (dict(kp=[np.nan, 1.0]), ValueError, r"kp\[0\] must be a finite number >= 0 \[N m/rad\], got nan"),
    (dict(kd=[1.0, np.inf]), ValueError, r"kd\[1\] must be a finite number >= 0 \[N m s/rad\], got inf"),
    (dict(kd=[1.0, -0.5]), ValueError, r"kd\[1\] must be a finite number >= 0 \[N m s/rad\], got -0.5"),
    (dict(kp=[1.0, 2.0, 3.0]), ValueError, r"kp must have shape \(2,\), one gain per joint \[N m/rad\], got "
                                           r"shape \(3,\)"),
    (dict(kp=5.0), ValueError, r"kp must have shape \(2,\), one gain per joint"),
    (dict(kp="5"), TypeError, r"kp must be 2 numbers \[N m/rad\], got '5' \(a str\)"),
    (dict(tau_max=[-1.0, 1.0]), ValueError, r"tau_max\[0\] must be > 0 \(inf: no limit\) \[N m\], got -1.0"),
    (dict(tau_max=[1.0, 0.0]), ValueError, r"tau_max\[1\] must be > 0 \(inf: no limit\) \[N m\], got 0.0"),
    (dict(tau_max=[1.0, np.nan]), ValueError, r"tau_max\[1\] must be > 0 \(inf: no limit\) \[N m\], got nan"),
    (dict(tau_max=[1.0]), ValueError, r"tau_max must have shape \(2,\), one limit per joint \[N m\], got "
                                      r"shape \(1,\)"),
    (dict(reference=control.quintic([0.0], [1.0], 1.0)), ValueError,
     r"reference gives 1 joint angles, the model has 2 joints"),
    (dict(reference=lambda t: [0.0, 0.0]), TypeError, r"reference must be a flexarm.control.Reference"),
    (dict(feedforward="computed_torque"), ValueError,
     r"feedforward must be one of \('none', 'gravity', 'inverse_dynamics'\), got 'computed_torque'"),
]


@pytest.mark.parametrize("change, error, message", BAD_CONTROLLERS)
def test_bad_pd_arguments_are_named(model, change, error, message):
    arguments = dict(kp=KP, kd=KD, reference=MOVE) | change
    with pytest.raises(error, match=message):
        control.pd(model, arguments.pop("kp"), arguments.pop("kd"), arguments.pop("reference"), **arguments)


@pytest.mark.parametrize("gain, message", [
    (np.zeros((2, 8)), r"gain must have shape \(n_links, 2 ndof\) = \(2, 16\), acting on \[x, xd\], got "
                       r"shape \(2, 8\)"),
    (np.full((2, 16), np.nan), r"gain must be finite, got gain\[0, 0\] = nan"),
])
def test_bad_gain_matrices_are_named(model, gain, message):
    with pytest.raises(ValueError, match=message):
        control.state_feedback(model, gain, MOVE)


@pytest.mark.parametrize("build, error, message", [
    (lambda: control.quintic([0.0, 0.0], [1.0], 1.0), ValueError,
     r"quintic: q0 and q1 must have the same shape \(n_links,\), got \(2,\) and \(1,\)"),
    (lambda: control.quintic([0.0], [1.0], 0.0), ValueError,
     r"quintic: duration must be a finite number > 0 \[s\], got 0.0"),
    (lambda: control.quintic([0.0, 0.0], [1.0, 1.0], [1.0, -1.0]), ValueError,
     r"quintic: duration\[1\] must be a finite number > 0 \[s\], got -1.0"),
    (lambda: control.quintic([0.0], [np.nan], 1.0), ValueError, r"quintic: q1 must be finite"),
    (lambda: control.quintic([0.0], [1.0], 1.0, start=-0.5), ValueError,
     r"quintic: start must be a finite number >= 0 \[s\], got -0.5"),
    (lambda: control.table_reference([0.0, 0.2, 0.2], [[0.0], [1.0], [2.0]]), ValueError,
     r"table_reference: times must be strictly increasing; times\[2\] = 0.2 follows times\[1\] = 0.2"),
    (lambda: control.table_reference([0.1, 0.2], [[0.0], [1.0]]), ValueError,
     r"reference: starts at t = 0.1 s; it must be defined from t = 0 \(first break <= 0\)"),
    (lambda: control.table_reference([0.0, 0.2], [0.0, 1.0]), ValueError,
     r"table_reference: times must have shape \(N,\) and positions \(N, n_links\), got \(2,\) and \(2,\)"),
    (lambda: control.Reference([0.0], np.zeros((1, 2, 4))), ValueError,
     r"reference: coefficients must have shape \(K, n_links, 6\) = \(1, n_links, 6\), got \(1, 2, 4\)"),
])
def test_bad_references_are_named(build, error, message):
    with pytest.raises(error, match=message):
        build()


def test_bad_c_laws_are_named(model, law_library, tmp_path):
    with pytest.raises(ValueError, match=rf"c_law: the library '{law_library}' has no symbol 'pd_lawz' \(the "
                                         rf"control law int pd_lawz\(void \*user, double t, const double \*x, "
                                         rf"const double \*xd, double \*tau\)\)"):
        control.c_law(model, law_library, "pd_lawz")
    with pytest.raises(FileNotFoundError, match=r"c_law: the control law library '.*missing.so' does not exist"):
        control.c_law(model, tmp_path / "missing.so", "pd_law")
    not_a_library = tmp_path / "text.so"
    not_a_library.write_text("no ELF here")
    with pytest.raises(OSError, match=r"c_law: cannot load the control law library '.*text.so': "):
        control.c_law(model, not_a_library, "pd_law")
    with pytest.raises(ValueError, match=r"c_law: symbol must be a C identifier, got 'pd law' \(a str\)"):
        control.c_law(model, law_library, "pd law")
    with pytest.raises(ValueError, match=r"c_law: give the shared library and the symbol of the law"):
        control.c_law(model, law_library)
    with pytest.raises(TypeError, match=r"c_law: function must be a cffi function pointer int \(\*\)\(void \*user, "
                                        r"double t, const double \*x, const double \*xd, double \*tau\), got"):
        control.c_law(model, function=lambda t, x, xd: [0.0, 0.0])
    ffi = cffi.FFI()
    wrong = ffi.callback("int(void *, double, double *)", lambda user, t, tau: 0)
    with pytest.raises(TypeError, match=r"c_law: function must be a cffi function pointer"):
        control.c_law(model, function=wrong)
    with pytest.raises(ValueError, match=r"breakpoints must be strictly increasing"):
        control.c_law(model, law_library, "pd_law", breakpoints=[0.5, 0.2])


def test_a_controller_of_another_model_is_rejected_by_both_integrators(model, pendulum):
    controller = control.pd(pendulum, [1.0], [0.1], control.quintic([0.0], [1.0], 1.0))
    for integrator in ("compiled", "scipy"):
        with pytest.raises(ValueError, match=r"gives 1 joint torques, the model has 2 joints|made for a model "
                                             r"with coordinates \('q1',\), not \('q1', 'd1_y1'"):
            flexarm.simulate(model, controller, 0.1, integrator=integrator)
    with pytest.raises(ValueError, match=r"torques\[1\]: controller: made for a model with coordinates \('q1', "
                                         r"'d1_y1', .*\), not \('q1',\)"):
        simulate_batch(pendulum, [pendulum.parameters] * 2,
                       [controller, control.pd(model, KP, KD, MOVE)], 0.1)
    with pytest.raises(TypeError, match=r"torque: the compiled integrator needs a controller of flexarm.control"):
        control_torque(model, flexarm.constant_torque([0.0, 0.0]), 0.0, np.zeros(8), np.zeros(8))


# ---- sim-arm move ---------------------------------------------------------------------------------

def test_sim_arm_move_runs_the_controlled_move_and_reports_it(model, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)    # no figures: NPZ and CSV only, faster
    status = main(["move", "--to", "30,30", "--duration", "1", "--kp", "10,2.5", "--kd", "2,0.5",
                   "--feedforward", "inverse-dynamics", "--tau-max", "0.5,0.1", "--t-final", "1.2",
                   "--integrator", "compiled", "--out", str(tmp_path), "--build-dir", str(BUILD_DIR)])
    assert status == 0
    controller = control.pd(model, KP, KD, MOVE, feedforward="inverse_dynamics", tau_max=[0.5, 0.1])
    expected = simulate_compiled(model, controller, 1.2)
    np.testing.assert_array_equal(SimulationResult.load_npz(tmp_path / "result.npz").x, expected.x)
    out = capsys.readouterr().out
    error = np.degrees(expected.q[-1] - Q1)
    settling = control.settling_time(expected.t, expected.q[:, 1] - Q1[1], np.radians(0.05))
    assert out.startswith("| joint | final error [deg] | settling time [s] (within 0.05 deg) | peak torque "
                          "[N m] | tip deflection after the move, largest [mm] |\n")
    assert f"\n| 1 | {error[0]:.3g} | " in out and f"\n| 2 | {error[1]:.3g} | {settling:.3g} | 0.1 | " in out


def test_sim_arm_move_rejects_bad_options(tmp_path, capsys):
    for argv, message in (
            (["move", "--kp", "1,1", "--kd", "1,1"], "move needs --to (the target angles), --kp and --kd"),
            (["--kp", "1,1"], "--to, --from, --duration, --kp, --kd, --feedforward, --pd-on, --tau-max and "
                              "--band apply only to 'sim-arm move'"),
            (["move", "--to", "30,30", "--kp", "1,1", "--kd", "1,1", "--peaks", "0.5,0.1"],
             "move: the controller sets the torques; --torque, --peaks"),
            (["move", "--paper", "--to", "30,30", "--kp", "1,1", "--kd", "1,1"], "move and --paper exclude")):
        with pytest.raises(SystemExit):
            main(argv)
        assert message in capsys.readouterr().err
    common = ["move", "--kd", "1,1", "--t-final", "0.01", "--out", str(tmp_path), "--build-dir", str(BUILD_DIR)]
    for extra, message in ((["--to", "30", "--kp", "1,1"], "--to: expected 2 numbers for this arm, got 1"),
                           (["--to", "30,30", "--kp", "1,1", "--tau-max", "0,1"],
                            "tau_max[0] must be > 0 (inf: no limit) [N m], got 0.0")):
        assert main([*common, *extra]) == 2
        assert message in capsys.readouterr().err
