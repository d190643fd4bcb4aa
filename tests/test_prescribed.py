"""Prescribed joint motion (issue 10): the profiles, the partitioned solve in both integrators, the
prescribed joints' torques, energy and work, the checks of bad input, and the warning of a rotation
faster than a link's first bending frequency.

References the code did not produce: the profiles' own closed forms and derivatives (finite
differences); a free run under a torque, replayed with its joint angle prescribed, must need the torque
that drove it; the energy balance dE/dt = tau_p qd_p of an undamped arm (the work integrated by
Simpson's rule); a rigid link's torque J qdd.
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson

import flexarm
from flexarm import experiment
from flexarm import Joint, Link, ModeCounts, Robot, SimulationResult, constant_torque
from flexarm.prescribed import (constrained_accel, check_prescription, first_bending_frequency, profile_table,
                                quintic_move, spin_up)
from conftest import rigid_link, soft_section
from reference import undamped

INTEGRATORS = ("scipy", "compiled")


@pytest.fixture(scope="module")
def planar_flexible_2link():
    """An undamped planar two-link arm with y and z modes, a motor at link 1's tip and a payload,
    gravity in the plane of motion."""
    link1 = Link(length=0.5, section=soft_section(), modes=ModeCounts(y=2, z=1), tip_mass=0.3,
                 tip_inertia=(1.0e-3, 2.0e-3, 3.0e-3))
    link2 = Link(length=0.4, section=soft_section(0.3, 0.5), modes=ModeCounts(y=2, z=1),
                 theory="euler-bernoulli", tip_mass=0.1, tip_inertia=(5.0e-4, 3.0e-4, 4.0e-4))
    return undamped(Robot(name="prescribed_planar_2link", joints=(Joint(), Joint(theta0=0.3)),
                          links=(link1, link2), gravity=(0.0, -9.81, 0.0)))


@pytest.fixture(scope="module")
def model(built_model, planar_flexible_2link):
    return built_model(planar_flexible_2link)


# ---- profiles ------------------------------------------------------------------------------------

def _derivatives_by_differences(profile, t, h=1e-5):
    """(qd, qdd) of `profile` at t by central differences of q and qd."""
    q = [profile(t + k * h) for k in (-1, 1)]
    return (q[1][0] - q[0][0]) / (2 * h), (q[1][1] - q[0][1]) / (2 * h)


@pytest.mark.parametrize("profile", [spin_up(6.0, 15.0), quintic_move(0.2, -0.7, 1.5, start=0.4),
                                     profile_table([0.0, 0.5, 1.2], [0.0, 0.3, 1.0], [0.0, 1.0, 0.5],
                                                   [0.0, -2.0, 0.0])])
def test_profile_rates_and_accelerations_are_the_derivatives_of_its_angle(profile):
    for t in (0.1, 0.45, 0.9, 1.7, 16.0):
        qd, qdd = _derivatives_by_differences(profile, t)
        assert profile(t)[1] == pytest.approx(qd, rel=1e-7, abs=1e-8)
        assert profile(t)[2] == pytest.approx(qdd, rel=1e-6, abs=1e-6)


def test_spin_up_is_kane_ryan_banerjee_profile():
    omega, ramp = 10.0, 15.0
    profile = spin_up(omega, ramp)
    t = 4.0
    closed_form = omega / ramp * (t ** 2 / 2 + (ramp / (2 * np.pi)) ** 2 * (np.cos(2 * np.pi * t / ramp) - 1))
    assert profile(t)[0] == pytest.approx(closed_form, rel=1e-14)
    assert profile(0.0) == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(profile(ramp), (omega * ramp / 2, omega, 0.0), rtol=1e-14)
    np.testing.assert_allclose(profile(ramp * (1 - 1e-12)), profile(ramp), rtol=1e-9, atol=1e-9)
    assert profile(20.0) == (omega * (20.0 - ramp / 2), omega, 0.0)


def test_quintic_move_rests_at_both_ends():
    profile = quintic_move(0.2, -0.7, 1.5, start=0.4)
    np.testing.assert_allclose(profile(0.2), (0.2, 0.0, 0.0))
    np.testing.assert_allclose(profile(0.4), (0.2, 0.0, 0.0), atol=1e-15)
    np.testing.assert_allclose(profile(1.9), (-0.7, 0.0, 0.0), atol=1e-13)
    np.testing.assert_allclose(profile(1.15), (-0.25, -0.9 * 1.875 / 1.5, 0.0), atol=1e-13)


def test_profile_table_passes_through_its_knots():
    times, q, qd, qdd = [0.0, 0.5, 1.2], [0.0, 0.3, 1.0], [0.0, 1.0, 0.5], [0.0, -2.0, 0.0]
    profile = profile_table(times, q, qd, qdd)
    for k, t in enumerate(times):
        for side in (t, np.nextafter(t, -np.inf)) if k else (t,):
            np.testing.assert_allclose(profile(side), (q[k], qd[k], qdd[k]), atol=1e-12)
    np.testing.assert_allclose(profile(3.2), (1.0 + 0.5 * 2.0, 0.5, 0.0), atol=1e-14)


@pytest.mark.parametrize("call, message", [
    (lambda: spin_up(np.nan, 15.0), r"spin_up: omega must be a finite number \[rad/s\], got nan"),
    (lambda: spin_up(6.0, 0.0), r"spin_up: ramp_time must be a positive finite number \[s\], got 0.0"),
    (lambda: quintic_move(0.0, 1.0, -1.0), r"quintic_move: duration must be a positive finite number"),
    (lambda: profile_table([0.0, 1.0], [0.0, np.inf], [0.0, 0.0], [0.0, 0.0]),
     r"profile_table: q must be finite; q\[1\] = inf"),
    (lambda: profile_table([0.0, 1.0, 1.0], [0, 1, 2], [0, 0, 0], [0, 0, 0]),
     r"profile_table: times must be strictly increasing; times\[2\] = 1.0 follows times\[1\] = 1.0"),
    (lambda: profile_table([0.5, 1.0], [0, 1], [0, 0], [0, 0]), r"profile_table: times must start at 0"),
    (lambda: profile_table([0.0, 1.0], [0, 1], [0, 0], [0, 1]), r"profile_table: qdd\[-1\] must be 0"),
    (lambda: profile_table([0.0, 1.0], [0, 1], [0, 0], [0]), r"must have the same shape"),
])
def test_bad_profiles_are_refused_by_name(call, message):
    with pytest.raises(ValueError, match=message):
        call()


# ---- the partitioned solve -------------------------------------------------------------------------

def test_numpy_and_c_partitioned_solves_agree_with_the_unconstrained_dynamics(model):
    """At a random state, the torque tau_p the solve returns, applied to the free (unprescribed) model,
    gives back the prescribed acceleration and the same free accelerations."""
    rng = np.random.default_rng(3)
    prescription = check_prescription(model, {1: quintic_move(0.0, 1.0, 2.0)}, None, "compiled")
    y = np.concatenate([rng.normal(0, 0.3, model.ndof) * 0.1, rng.normal(0, 0.5, model.ndof)])
    tau = np.array([0.0, 0.37])
    xdd, tau_p, imposed = constrained_accel(model, prescription, 0.8, y, tau)
    full = model.accel(imposed[:model.ndof], imposed[model.ndof:], np.array([tau_p[0], 0.37]))
    np.testing.assert_allclose(full, xdd, rtol=1e-10, atol=1e-10 * np.abs(xdd).max())
    assert xdd[0] == pytest.approx(prescription.at(0.8)[2][0], rel=1e-12)
    from flexarm.compiled_integrator import CPrescribed
    ffi = model.ffi
    c_joints = CPrescribed(model, prescription)
    c_imposed, c_xdd, c_tau = np.empty(2 * model.ndof), np.empty(model.ndof), np.empty(1)
    status = model.c_symbol("prescribed_accel")(
        ffi.from_buffer("double[]", y), ffi.from_buffer("double[]", tau), ffi.from_buffer("double[]", model.parameters),
        1, c_joints.array, 0.8, ffi.from_buffer("double[]", c_imposed), ffi.from_buffer("double[]", c_xdd),
        ffi.from_buffer("double[]", c_tau))
    assert status == 0
    np.testing.assert_allclose(c_imposed, imposed, rtol=1e-15)
    np.testing.assert_allclose(c_xdd, xdd, rtol=1e-10, atol=1e-10 * np.abs(xdd).max())
    assert c_tau[0] == pytest.approx(tau_p[0], rel=1e-10)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_a_replayed_free_run_needs_the_torque_that_drove_it(model, integrator):
    """Run the arm freely under a smooth torque on joint 1; prescribe joint 1 along the angle it took
    (a table of its q, qd, qdd every 5 ms): the run needs the same torque, and joint 2 and the modes
    move as before."""
    torque = flexarm.TorqueTable([0.0, 0.3, 0.6, 1.0], [[0.0, 0.0], [0.8, 0.0], [-0.5, 0.0], [0.0, 0.0]])
    free = flexarm.simulate(model, torque, 1.0, output_rate=200.0, rtol=1e-11, atol=1e-13)
    qdd = [model.accel(x, xd, tau)[0] for x, xd, tau in zip(free.x, free.xd, free.tau)]
    replay = profile_table(free.t, free.q[:, 0], free.qd[:, 0], np.append(qdd[:-1], 0.0))
    no_torque = flexarm.TorqueTable([0.0], [[0.0, 0.0]])
    run = flexarm.simulate(model, no_torque, 0.99, prescribed={1: replay}, integrator=integrator,
                           output_rate=200.0, rtol=1e-11, atol=1e-13)
    n = len(run.t)
    assert run.prescribed_joints == (1,)
    np.testing.assert_allclose(run.q[:, 0], free.q[:n, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.required_torques["tau1"], free.tau[:n, 0], rtol=0, atol=2e-4)
    np.testing.assert_allclose(run.x, free.x[:n], rtol=0, atol=1e-5 * np.abs(free.x).max())
    assert np.abs(free.tau[:, 0]).max() > 0.4


def test_a_rigid_link_needs_its_inertia_times_the_acceleration(built_model):
    robot = Robot(name="prescribed_rigid_1link", joints=(Joint(),),
                  links=(rigid_link(0.6, 0.5, 0.2, (1.0e-3, 2.0e-3, 3.0e-3), rotary=(1e-4, 2e-4, 3e-4)),))
    model = built_model(robot)
    inertia = 0.5 * 0.6 ** 3 / 3 + 3e-4 * 0.6 + 0.2 * 0.6 ** 2 + 3.0e-3
    for integrator in INTEGRATORS:
        run = flexarm.simulate(model, constant_torque([0.0]), 2.0, prescribed={1: quintic_move(0.0, 1.2, 2.0)},
                               integrator=integrator)
        qdd = np.array([quintic_move(0.0, 1.2, 2.0)(t)[2] for t in run.t])
        np.testing.assert_allclose(run.tau[:, 0], inertia * qdd, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_energy_change_is_the_work_of_the_prescribed_joint(model, integrator):
    """Undamped, joint 2 free without torque, joint 1 prescribed: E(t) - E(0) = int tau_1 qd_1 dt."""
    profile = quintic_move(0.0, 1.5, 1.0, start=0.2)
    run = flexarm.simulate(model, constant_torque([0.0, 0.0]), 2.0, prescribed={1: profile},
                           integrator=integrator, output_rate=4096.0, rtol=1e-11, atol=1e-13)
    work = cumulative_simpson(run.tau[:, 0] * run.qd[:, 0], x=run.t, initial=0.0)
    gain = run.energy - run.energy[0]
    assert np.abs(work).max() > 1.0
    assert np.abs(gain - work).max() < 1e-6 * np.abs(work).max()


def test_both_integrators_agree_on_a_spin_up(model):
    runs = [flexarm.simulate(model, constant_torque([0.0, 0.0]), 1.5, prescribed={1: spin_up(2.0, 1.0)},
                             integrator=integrator, rtol=1e-10, atol=1e-12) for integrator in INTEGRATORS]
    for name in ("x", "xd", "tau", "end_effector"):
        a, b = getattr(runs[0], name), getattr(runs[1], name)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-7 * np.abs(a).max())


def test_prescribed_joints_survive_npz_and_csv(model, tmp_path):
    run = flexarm.simulate(model, constant_torque([0.0, 0.0]), 0.1, prescribed={2: spin_up(1.0, 0.5)},
                           integrator="compiled")
    run.save_npz(tmp_path / "r.npz")
    run.save_csv(tmp_path / "r.csv")
    for loaded in (SimulationResult.load_npz(tmp_path / "r.npz"), SimulationResult.load_csv(tmp_path / "r.csv")):
        assert loaded.prescribed_joints == (2,)
        np.testing.assert_array_equal(loaded.required_torques["tau2"], run.tau[:, 1])


# ---- bad input -----------------------------------------------------------------------------------

@pytest.mark.parametrize("integrator", INTEGRATORS)
@pytest.mark.parametrize("prescribed, error, message", [
    ({3: spin_up(1.0, 1.0)}, ValueError, r"prescribed: joint 3 is unknown; the joints are numbered 1 to 2"),
    ({0: spin_up(1.0, 1.0)}, ValueError, r"prescribed: joint 0 is unknown"),
    ([spin_up(1.0, 1.0)], TypeError, r"prescribed must be a dict \{joint number: profile\}"),
    ({1: "spin"}, TypeError, r"prescribed: joint 1: "),
])
def test_bad_prescriptions_are_refused_by_name(model, integrator, prescribed, error, message):
    with pytest.raises(error, match=message):
        flexarm.simulate(model, constant_torque([0.0, 0.0]), 0.1, prescribed=prescribed, integrator=integrator)


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_a_prescribed_joint_with_a_torque_is_refused(model, integrator):
    table = flexarm.TorqueTable([0.0, 1.0], [[0.0, 0.1], [0.0, 0.0]])
    with pytest.raises(ValueError, match=r"prescribed: joint 2 is prescribed and also has a torque \(tau2 of "
                                         r"the torque table is not zero\); its torque is the output, give it 0"):
        flexarm.simulate(model, table, 0.1, prescribed={2: spin_up(1.0, 1.0)}, integrator=integrator)


def test_a_prescribed_joint_given_a_torque_by_a_callable_or_a_controller_is_refused(model):
    with pytest.raises(ValueError, match=r"prescribed: joint 1 is prescribed and also has a torque "
                                         r"\(tau1 = 0.5\)"):
        flexarm.simulate(model, lambda t, x, xd: [0.5, 0.0], 0.1, prescribed={1: spin_up(1.0, 1.0)})
    reference = flexarm.control.quintic([0.0, 0.0], [0.5, 0.5], 1.0)
    controller = flexarm.control.pd(model, [5.0, 5.0], [0.5, 0.5], reference)
    with pytest.raises(flexarm.SimulationError, match=r"prescribed: joint 1 is prescribed and also has a "
                                                      r"torque \(tau1 of the controller is not zero\)"):
        flexarm.simulate(model, controller, 0.1, prescribed={1: quintic_move(0.0, 0.3, 1.0)},
                         integrator="compiled")


def test_a_python_profile_runs_on_scipy_only(model):
    def profile(t):
        return 0.5 * t * t, t, 1.0
    scipy_run = flexarm.simulate(model, constant_torque([0.0, 0.0]), 0.2, prescribed={1: profile})
    np.testing.assert_allclose(scipy_run.q[:, 0], 0.5 * scipy_run.t ** 2, rtol=1e-14)
    with pytest.raises(TypeError, match=r"prescribed: joint 1: the compiled integrator runs the built-in "
                                        r"profiles only .*; a Python callable needs integrator='scipy'"):
        flexarm.simulate(model, constant_torque([0.0, 0.0]), 0.2, prescribed={1: profile}, integrator="compiled")


def test_a_non_finite_profile_is_refused_by_joint_and_time(model):
    with pytest.raises(ValueError, match=r"prescribed: the profile of joint 2 is not finite at t = 0.0 s"):
        flexarm.simulate(model, constant_torque([0.0, 0.0]), 0.2,
                         prescribed={2: lambda t: (np.nan, 0.0, 0.0)})
    with pytest.raises(flexarm.SimulationError, match=r"prescribed: the profile of joint 2 is not finite at "
                                                      r"t = 0.1"):
        flexarm.simulate(model, constant_torque([0.0, 0.0]), 0.2,
                         prescribed={2: lambda t: (0.0, 0.0, 0.0 if t < 0.1 else np.inf)})


def test_a_prescribed_joint_cannot_have_a_torque_limit(built_model, planar_flexible_2link):
    from dataclasses import replace
    limited = replace(planar_flexible_2link, name="prescribed_limited",
                      joints=(Joint(torque_limit=2.0), planar_flexible_2link.joints[1]))
    model = built_model(limited)
    with pytest.raises(ValueError, match=r"prescribed: joint 1 has a torque limit \(taumax1\); a prescribed "
                                         r"joint takes whatever torque its motion needs"):
        flexarm.simulate(model, constant_torque([0.0, 0.0]), 0.1, prescribed={1: spin_up(1.0, 1.0)})


def test_an_elastic_joint_cannot_be_prescribed(built_model, planar_flexible_2link):
    from dataclasses import replace
    elastic = replace(planar_flexible_2link, name="prescribed_elastic",
                      joints=(Joint(rotor_inertia=1e-4, gear_ratio=10.0, joint_stiffness=50.0),
                              planar_flexible_2link.joints[1]))
    model = built_model(elastic)
    with pytest.raises(ValueError, match=r"prescribed: joint 1 is elastic \(its torque drives the motor angle "
                                         r"m1, not q1\); prescribing an elastic joint is not supported"):
        flexarm.simulate(model, constant_torque([0.0, 0.0]), 0.1, prescribed={1: spin_up(1.0, 1.0)})


# ---- rotation faster than the first bending frequency -----------------------------------------------

def test_spinning_faster_than_the_first_bending_frequency_warns_without_stiffening(model, planar_flexible_2link):
    omega = min(first_bending_frequency(planar_flexible_2link, i) for i in (0, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        flexarm.simulate(model, constant_torque([0.0, 0.0]), 0.3, prescribed={1: spin_up(0.5 * omega, 0.2)},
                         integrator="compiled")
    with pytest.warns(RuntimeWarning, match=r"joint 1 turns at up to .* rad/s, faster than the first clamped "
                                            r"bending frequency of link \d \(.* rad/s\): without geometric "
                                            r"stiffening .* diverges"):
        try:
            flexarm.simulate(model, constant_torque([0.0, 0.0]), 0.3, prescribed={1: spin_up(1.5 * omega, 0.2)},
                             integrator="compiled")
        except flexarm.SimulationError:
            pass


def test_first_bending_frequency_is_the_clamped_cantilever_one():
    section = soft_section(rotary=(1e-4, 0.0, 0.0))
    link = Link(length=0.5, section=section, modes=ModeCounts(y=1, z=1), theory="euler-bernoulli")
    robot = Robot(name="prescribed_cantilever", joints=(Joint(),), links=(link,))
    expected = 1.8751040687119611 ** 2 * np.sqrt(min(section.EI_y, section.EI_z) / (0.5 * 0.5 ** 4))
    assert first_bending_frequency(robot, 0) == pytest.approx(expected, rel=1e-9)


def test_a_free_run_that_fails_numerically_does_not_blame_the_spin_rate(built_model):
    """An unstable fixed step blows the paper's arm up; the rates it reaches are the failure's, not a spin."""
    model = built_model(experiment.paper_robot())
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(flexarm.SimulationError, match="RK4 diverged with the fixed step"):
            flexarm.simulate(model, flexarm.bang_bang((0.5, 0.1), ((0.25, 0.5), (0.3, 0.6))), 0.5,
                             integrator="compiled", method="rk4", h=1e-2)


# ---- batches -------------------------------------------------------------------------------------

def test_a_batch_with_prescribed_joints_equals_the_single_runs_bit_for_bit(model, planar_flexible_2link):
    """Two runs (the arm, and one with a heavier payload), with one prescription for both and with each
    run's own: every result equals its single ``simulate(..., integrator="compiled", prescribed=...)``."""
    from dataclasses import replace
    from flexarm.compiled_integrator import simulate_batch
    link1, link2 = planar_flexible_2link.links
    robots = (planar_flexible_2link, replace(planar_flexible_2link, links=(link1, replace(link2, tip_mass=0.2))))
    torque = constant_torque([0.0, 0.0])
    own = [{1: spin_up(2.0, 0.5)}, {1: quintic_move(0.0, 1.0, 0.4), 2: spin_up(1.0, 0.3)}]
    for prescribed, per_run in ((own[0], own[:1] * 2), (own, own)):
        batch = simulate_batch(model, robots, torque, 0.6, prescribed=prescribed, threads=2, output_rate=50.0)
        for robot, run, single_prescribed in zip(robots, batch, per_run):
            single = flexarm.simulate(model.with_parameters(robot), torque, 0.6, integrator="compiled",
                                      prescribed=single_prescribed, output_rate=50.0)
            assert run.prescribed_joints == single.prescribed_joints == tuple(sorted(single_prescribed))
            for name in ("t", "x", "xd", "tau"):
                np.testing.assert_array_equal(getattr(run, name), getattr(single, name))
    assert np.abs(batch[0].x - batch[1].x).max() > 1e-3     # the runs differ


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_a_start_off_the_profile_is_refused_not_overwritten(model, integrator):
    """x0 or xd0 that put a prescribed joint elsewhere than its profile at t = 0 used to be replaced by
    the profile's values without a word; a start on the profile is taken."""
    zero, profile = constant_torque([0.0, 0.0]), {2: quintic_move(0.2, 0.5, 0.05)}
    x0 = np.zeros(model.ndof)
    with pytest.raises(ValueError, match=r"prescribed: x0 gives q2 = 0.0, but joint 2's profile starts at 0.2"):
        flexarm.simulate(model, zero, 0.01, x0=x0, prescribed=profile, integrator=integrator)
    xd0 = np.zeros(model.ndof)
    xd0[model.joint_indices[1]] = 1.0
    with pytest.raises(ValueError, match=r"prescribed: xd0 gives q2_dot = 1.0, but joint 2's profile starts at 0.0"):
        flexarm.simulate(model, zero, 0.01, xd0=xd0, prescribed=profile, integrator=integrator)
    x0[model.joint_indices[1]] = 0.2
    assert flexarm.simulate(model, zero, 0.01, x0=x0, prescribed=profile, integrator=integrator).x[0, model.joint_indices[1]] == 0.2


def test_a_batch_prescription_names_its_run(model):
    from flexarm.compiled_integrator import simulate_batch
    parameters, torque = [model.parameters] * 2, constant_torque([0.0, 0.0])
    with pytest.raises(ValueError, match=r"prescribed: expected one dict \{joint number: profile\} for every "
                                         r"run, or 2, got 3"):
        simulate_batch(model, parameters, torque, 0.1, prescribed=[{1: spin_up(1.0, 1.0)}] * 3)
    with pytest.raises(ValueError, match=r"prescribed\[1\]: joint 3 is unknown"):
        simulate_batch(model, parameters, torque, 0.1, prescribed=[{1: spin_up(1.0, 1.0)}, {3: spin_up(1.0, 1.0)}])
    with pytest.raises(ValueError, match=r"prescribed: joint 3 is unknown"):
        simulate_batch(model, parameters, torque, 0.1, prescribed={3: spin_up(1.0, 1.0)})
    with pytest.raises(ValueError, match=r"prescribed: x0s\[1\] gives q1 = 0.3, but joint 1's profile starts at 0.0"):
        simulate_batch(model, parameters, torque, 0.1, x0s=[np.zeros(model.ndof), np.full(model.ndof, 0.3)],
                       prescribed={1: spin_up(1.0, 1.0)})


# ---- sim-arm --prescribe -------------------------------------------------------------------------

def test_sim_arm_run_prescribes_a_joint(tmp_path, capsys, monkeypatch):
    """``sim-arm run --prescribe 1=quintic:0,30,0.2``: joint 1 follows the quintic move (degrees), its
    torque column is the torque the move needs (equal to ``simulate``'s, bit for bit)."""
    from conftest import BUILD_DIR
    from flexarm import sim_cli
    from flexarm.arms import default_arm
    monkeypatch.setattr(sim_cli, "_can_plot", lambda: False)
    argv = ["run", "--links", "1", "--modes", "1", "--prescribe", "1=quintic:0,30,0.2", "--t-final", "0.3",
            "--rate", "100", "--integrator", "compiled", "--out", str(tmp_path), "--build-dir", str(BUILD_DIR)]
    assert sim_cli.main(argv) == 0
    written = SimulationResult.load_npz(tmp_path / "result.npz")
    profile = quintic_move(0.0, np.radians(30.0), 0.2)
    expected = flexarm.simulate(flexarm.build(default_arm(1, 1), build_dir=BUILD_DIR), constant_torque([0.0]), 0.3,
                                integrator="compiled", prescribed={1: profile}, output_rate=100.0)
    assert written.prescribed_joints == (1,)
    np.testing.assert_array_equal(written.tau, expected.tau)
    np.testing.assert_allclose(written.q[:, 0], [profile(t)[0] for t in written.t], rtol=0, atol=1e-15)
    assert np.abs(written.tau[:, 0]).max() > 1e-3


@pytest.mark.parametrize("spec, message", [
    ("1=spin:1,2", r"--prescribe '1=spin:1,2': expected JOINT=spin_up:OMEGA,RAMP or JOINT=quintic:FROM,TO,"),
    ("x=spin_up:1,2", r"--prescribe 'x=spin_up:1,2': expected JOINT="),
    ("1=spin_up:1", r"--prescribe '1=spin_up:1': expected JOINT="),
    ("3=spin_up:1,2", r"--prescribe '3=spin_up:1,2': joint 3 is unknown; the joints are numbered 1 to 2"),
])
def test_bad_prescribe_specs_are_named(spec, message):
    from flexarm.sim_cli import prescription
    with pytest.raises(ValueError, match=message):
        prescription([spec], 2)
    with pytest.raises(ValueError, match=r"joint 1 is prescribed twice"):
        prescription(["1=spin_up:1,2", "1=quintic:0,10,1"], 2)


def test_prescribe_applies_only_to_sim_arm_run(capsys):
    from flexarm import sim_cli
    with pytest.raises(SystemExit):
        sim_cli.main(["paper", "--prescribe", "1=spin_up:1,2"])
    assert "--prescribe applies only to 'sim-arm run'" in capsys.readouterr().err
