"""Elastic joints (Spong's model, docs/model.md "Drives") against references the generator did not
produce.

1. ``I``, ``Re`` and the energies equal the brute-force Lagrange reference extended with the motor
   angle (tests/reference/lagrange.py: the rotor spins with it, the spring and damper act between it
   and the joint), complete and reduced rotor models, one and two flexible links, to 1e-12.
2. A rigid link on an elastic joint: the linearised dynamics have the two-inertia frequency
   ``sqrt(k (1/J_link + 1/(N² J_m)))`` to 1e-10, J_link about the joint axis summed by hand.
3. On a planar rigid arm the complete model adds the hand-derived ``½ J_m (N md_2 + qd_1)²`` of the
   rotor of elastic joint 2 beyond the reduced ``½ N² J_m md_2²``.
4. Energy balance: T + V (with the springs' ½ k (m - q)²) changes by the torque work on the motor
   angles minus the motor-side friction, the joint dampers and the Kelvin-Voigt/air dissipation.
5. The coordinate layout (names, families, the rows the torque acts on), the linearisation against
   finite differences, and the structural check of ``with_parameters``.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import flexarm
from flexarm import SimulationResult
from flexarm.compiled_integrator import control_torque
from conftest import BUILD_DIR, rigid_link
from reference import (assert_equals_lagrange, central_difference, dissipation_matrix, random_state,
                       relative_error)
from test_drives import with_drives

pytestmark = pytest.mark.compiles

STATES = 4


def elastic(robot, rotor_model="complete", joints=None, friction=True, limit=True):
    """``robot`` with the drives of :func:`test_drives.with_drives` and elastic joints ``joints``
    (0-based; all by default), stiffness and damping differing from joint to joint; with
    ``friction``, Stribeck friction on the last joint."""
    robot = with_drives(robot, rotor_model, friction, limit)
    chosen = range(robot.n_links) if joints is None else joints
    stribeck = dict(stribeck_friction=0.08, stribeck_velocity=0.3) if friction else {}
    new = tuple(replace(j, joint_stiffness=40.0 + 15.0 * i, joint_damping=0.03 + 0.02 * i)
                if i in chosen else j for i, j in enumerate(robot.joints))
    new = (*new[:-1], replace(new[-1], **stribeck))
    return replace(robot, name=f"{robot.name}_elastic", joints=new)


@pytest.mark.parametrize("rotor_model", ["complete", "reduced"])
@pytest.mark.parametrize("robot_name", ["flexible_1link", "flexible_2link"])
def test_elastic_joints_equal_lagrange(robot_name, rotor_model, request, built_model, lagrange, rng):
    """``I``, ``Re`` (torques beyond joint 1's limit half of the time) and the energies to 1e-12, as
    they are and in mass-normalised coordinates."""
    robot = elastic(request.getfixturevalue(robot_name), rotor_model)
    model, reference = built_model(robot), lagrange(robot)
    assert model.coordinates == reference.coordinates
    assert_equals_lagrange(model, reference, robot, rng, STATES, torque=1.4, energy=True)


@pytest.mark.parametrize("rotor_model", ["complete", "reduced"])
def test_elastic_joint_on_a_flexible_link_equals_lagrange(flexible_1link, planar_rigid_2link, rotor_model,
                                                          built_model, lagrange, rng):
    """Only joint 2 elastic, its rotor carried by a flexible link (every family): the rotor's
    coupling to the link carrying it, through the motor angle."""
    robot = replace(flexible_1link, name="ref_flexible_rigid_2link",
                    joints=(flexible_1link.joints[0], planar_rigid_2link.joints[1]),
                    links=(flexible_1link.links[0], planar_rigid_2link.links[1]))
    robot = elastic(robot, rotor_model, joints=(1,))
    model, reference = built_model(robot), lagrange(robot)
    assert model.coordinates[-2:] == ("q2", "m2")
    assert_equals_lagrange(model, reference, robot, rng, STATES, torque=1.4)


def test_complete_rotor_of_an_elastic_joint_by_hand(planar_rigid_2link, built_model, rng):
    """Planar, joint 2 elastic: its rotor adds ½ J_m (N md_2 + qd_1)², i.e. ``J_m`` on (q1, q1) and
    ``N J_m`` on (m2, q1) beyond the reduced model's N² J_m on (m2, m2); nothing on q2."""
    complete = built_model(elastic(planar_rigid_2link, "complete", joints=(1,), friction=False, limit=False))
    reduced = built_model(elastic(planar_rigid_2link, "reduced", joints=(1,), friction=False, limit=False))
    assert complete.coordinates == ("q1", "q2", "m2")
    joint = complete.robot.joints[1]
    expected = joint.rotor_inertia * np.array([[1.0, 0.0, joint.gear_ratio], [0.0, 0.0, 0.0],
                                               [joint.gear_ratio, 0.0, 0.0]])
    for _ in range(STATES):
        x, xd = random_state(complete.robot, rng, rate=2.0)
        np.testing.assert_allclose(complete.mass_matrix(x) - reduced.mass_matrix(x), expected,
                                   rtol=0, atol=1e-15)
        np.testing.assert_allclose(complete.rhs(x, xd, [0.3, -0.2]), reduced.rhs(x, xd, [0.3, -0.2]),
                                   rtol=0, atol=1e-13)


@pytest.mark.parametrize("rotor_model", ["complete", "reduced"])
def test_rigid_link_on_an_elastic_joint_has_the_two_inertia_frequency(rotor_model):
    """One rigid link (line mass, tip mass and inertia, section rotary inertia) on an elastic joint:
    the eigenvalues of d xdd/dx from ``model.linearize`` are 0 (the free rotation) and ``-omega²``
    with ``omega² = k (1/J_link + 1/(N² J_m))``, J_link = rho l³/3 + M l² + J_tip,zz + J_zz l."""
    rho, length, tip_mass, tip_zz, section_zz = 0.6, 0.45, 0.25, 3.0e-3, 1.0e-3
    k, ratio, rotor = 85.0, 12.0, 4.0e-5
    link = rigid_link(length, rho, tip_mass, (1.0e-3, 2.0e-3, tip_zz), rotary=(2.5e-3, 2.0e-3, section_zz))
    robot = flexarm.Robot(name=f"two_inertia_{rotor_model}", rotor_model=rotor_model,
                          joints=(flexarm.Joint(rotor_inertia=rotor, gear_ratio=ratio, joint_stiffness=k),),
                          links=(link,))
    model = flexarm.build(robot, build_dir=BUILD_DIR, jacobians=True)
    j_link = rho * length**3 / 3.0 + tip_mass * length**2 + tip_zz + section_zz * length
    omega = np.sqrt(k * (1.0 / j_link + 1.0 / (ratio**2 * rotor)))
    a, _ = model.linearize([0.3, 0.3], [0.0, 0.0], [0.0])
    assert np.array_equal(a[2:, 2:], np.zeros((2, 2)))                 # undamped: d xdd/dxd = 0
    stiffness = np.sort(np.linalg.eigvals(a[2:, :2]))    # d xdd/dx = -I^-1 K: eigenvalues -omega², 0
    assert stiffness.imag.tolist() == [0.0, 0.0]
    assert abs(stiffness[1].real) < 1e-12 * omega**2
    assert np.sqrt(-stiffness[0].real) == pytest.approx(omega, rel=1e-10)


def test_energy_balance_with_elastic_joints(flexible_2link, built_model):
    """``T + V - (T + V)(0) = ∫ sat(tau).md - ∫ (b md² + tau_f(md) tanh(md/v_c) md) - ∫ c (md - qd)²
    - ∫ deltad^T D deltad`` over 1.2 s, to 1e-6 of the work exchanged, tau_f = tau_c + (tau_s -
    tau_c) exp(-(md/v_s)²) (Stribeck on joint 2); joint 1's torque exceeds its limit part of the
    time; the springs' potential is in V, and every dissipation is sizeable."""
    model = built_model(elastic(flexible_2link))
    robot, n = model.robot, model.ndof
    joints, motors, D = list(model.joint_indices), list(model.motor_indices), dissipation_matrix(robot)
    b = np.array([j.viscous_friction for j in robot.joints])
    tau_c = np.array([j.coulomb_friction for j in robot.joints])
    v_c = np.array([j.coulomb_velocity for j in robot.joints])
    c = np.array([j.joint_damping for j in robot.joints])
    tau_s = np.array([j.stribeck_friction for j in robot.joints])
    v_s = np.array([j.stribeck_velocity for j in robot.joints])
    assert tau_s[1] > tau_c[1] > 0.0 == tau_s[0]
    limit = np.array([j.torque_limit for j in robot.joints])

    def torque(t):
        return np.array([1.2 * np.sin(3.0 * t), 0.1 * np.cos(5.0 * t)])

    def flow(t, y):
        x, xd, tau = y[:n], y[n:2 * n], torque(t)
        md, twist = xd[motors], xd[motors] - xd[joints]
        work = np.clip(tau, -limit, limit) @ md
        coulomb = tau_c + np.where(tau_s > 0.0, (tau_s - tau_c) * np.exp(-(md / v_s) ** 2), 0.0)
        friction = b @ md**2 + (coulomb * np.tanh(md / v_c)) @ md
        return np.concatenate([xd, model.accel(x, xd, tau), [work, friction, c @ twist**2, xd @ D @ xd]])

    x0, xd0 = np.zeros(n), np.zeros(n)
    x0[joints], xd0[joints] = [0.3, -0.5], [2.0, -3.0]
    x0[motors], xd0[motors] = [0.45, -0.3], [1.0, -2.0]
    solution = solve_ivp(flow, (0.0, 1.2), np.concatenate([x0, xd0, np.zeros(4)]), method="DOP853",
                         rtol=1e-11, atol=1e-12, t_eval=np.linspace(0.0, 1.2, 121))
    assert solution.success, solution.message
    energy = np.array([sum(model.energy(y[:n], y[n:2 * n])) for y in solution.y.T])
    work, friction, joint_damping, damping = solution.y[2 * n:]
    scale = np.max(np.abs(work)) + friction[-1] + joint_damping[-1] + damping[-1]
    assert min(friction[-1], joint_damping[-1]) > 1e-2 * scale and damping[-1] > 1e-6 * scale
    spring = 0.5 * robot.joints[0].joint_stiffness * (solution.y[motors[0]] - solution.y[joints[0]])**2
    assert np.max(spring) > 1e-2 * scale
    assert np.max(np.abs(energy - energy[0] - (work - friction - joint_damping - damping))) < 1e-6 * scale


def test_the_drawn_arm_of_elastic_joints_ends_at_the_compiled_tips(flexible_2link, built_model, rng):
    """flexarm.drawing took every coordinate of a link after its joint angle for a mode, so an elastic
    joint's motor angle made the figures (sim-arm modes, pictures) fail with 'shape-mismatch for sum'."""
    from flexarm.drawing import ArmGeometry
    model = built_model(elastic(flexible_2link))
    geometry = ArmGeometry(model)
    for _ in range(3):
        x = rng.normal(size=model.ndof) * 0.02
        x[list(model.joint_indices)] = rng.uniform(-2, 2, model.n_links)
        x[list(model.motor_indices)] = rng.uniform(-2, 2, model.n_links)   # no bearing on the shape
        tips = np.array([points[-1] for points in geometry.links(x)])
        np.testing.assert_allclose(tips, model.tip_positions(x), rtol=0, atol=1e-13)


def test_coordinates_and_torque_rows_of_elastic_joints(flexible_2link, built_model, rng):
    """m_i follows q_i; the torque acts on m_i only (d Re / d tau is 1 there and 0 elsewhere)."""
    model = built_model(elastic(flexible_2link, joints=(1,), friction=False, limit=False))
    assert model.coordinates == ("q1", "d1_y1", "d1_z1", "d1_torsion1", "d1_axial1", "q2", "m2",
                                 "d2_y1", "d2_y2", "d2_z1")
    assert model.coordinate_families[5:7] == ("joint", "motor")
    assert model.coordinate_links[5:7] == (2, 2)
    assert (model.joint_indices, model.motor_indices, model.input_indices) == ((0, 5), (-1, 6), (0, 6))
    x, xd = random_state(model.robot, rng)
    for j, row in enumerate(model.input_indices):
        step = np.zeros(2)
        step[j] = 1.0
        change = model.rhs(x, xd, step) - model.rhs(x, xd, np.zeros(2))
        expected = np.zeros(model.ndof)
        expected[row] = 1.0
        np.testing.assert_allclose(change, expected, rtol=0, atol=1e-12)


def test_linearisation_with_elastic_joints_equals_finite_differences(flexible_2link, rng):
    model = flexarm.build(elastic(flexible_2link), build_dir=BUILD_DIR, jacobians=True)
    angles = np.isin(np.arange(model.ndof), model.joint_indices + model.motor_indices)
    steps = np.where(angles, 1e-5, 1e-7)
    x, xd = random_state(model.robot, rng, deflection=1e-3, rate=0.3)
    for tau in (np.array([0.3, -0.2]), np.array([1.5, -0.2])):       # joint 1 below, beyond its limit
        dx, dxd, dtau = model.accel_jacobians(x, xd, tau)
        for analytic, numeric in ((dx, central_difference(lambda v: model.accel(v, xd, tau), x, steps)),
                                  (dxd, central_difference(lambda v: model.accel(x, v, tau), xd, steps * 10)),
                                  (dtau, central_difference(lambda v: model.accel(x, xd, v), tau, np.full(2, 1e-4)))):
            assert np.linalg.norm(analytic - numeric) < 1e-6 * np.linalg.norm(numeric)
        assert (np.linalg.norm(dtau[:, 0]) == 0.0) == (tau[0] > model.robot.joints[0].torque_limit)


def test_elastic_joint_is_structural_its_values_are_not(flexible_2link, built_model, lagrange, rng):
    """New k and c through ``with_parameters`` (no rebuild) still equal the reference; a rigid model
    refuses an elastic robot and names the field."""
    model = built_model(elastic(flexible_2link))
    joints = tuple(replace(j, joint_stiffness=3.0 * j.joint_stiffness, joint_damping=0.5) for j in model.robot.joints)
    robot = replace(model.robot, joints=joints)
    changed, reference = model.with_parameters(robot), lagrange(robot)
    x, xd = random_state(robot, rng)
    tau = np.array([0.2, -0.6])
    assert relative_error(changed.rhs(x, xd, tau), reference.rhs(x, xd, tau)) < 1e-12
    rows = list(model.joint_indices + model.motor_indices)   # where the springs act: changed
    assert relative_error(changed.rhs(x, xd, tau)[rows], model.rhs(x, xd, tau)[rows]) > 1e-2
    rigid = built_model(with_drives(flexible_2link))
    with pytest.raises(ValueError, match=r"joints\[1\]\.joint_stiffness: the model was built without an "
                       r"elastic joint \(zero, structural\), the robot has one"):
        rigid.with_parameters(model.robot)


# ---- downstream: control, both integrators, results --------------------------------------------

def geared_paper_arm(stiffness):
    """The paper's arm with 100:1 geared drives (J_m = 1.08e-6 kg m², as examples/pd_move.py) and,
    for ``stiffness`` (per joint, N m/rad) not None, elastic joints of that stiffness."""
    robot = flexarm.default_robot()
    joints = tuple(replace(j, rotor_inertia=1.08e-6, gear_ratio=100.0,
                           **({} if stiffness is None else dict(joint_stiffness=k, joint_damping=0.02)))
                   for j, k in zip(robot.joints, stiffness or (None, None)))
    name = "paper_geared" + ("" if stiffness is None else "_elastic")
    return replace(robot, name=name, joints=joints)


@pytest.fixture(scope="module")
def elastic_arm(built_model):
    return built_model(geared_paper_arm((60.0, 15.0)))


MOVE = flexarm.control.quintic([0.0, 0.0], np.radians([30.0, 30.0]), 1.0)
KP, KD = [10.0, 2.5], [2.0, 0.5]


def test_pd_on_the_motor_angles_has_its_gains_on_the_motor_columns(elastic_arm):
    on_motor = flexarm.control.pd(elastic_arm, KP, KD, MOVE, on="motor")
    on_joint = flexarm.control.pd(elastic_arm, KP, KD, MOVE)
    n, motors, joints = elastic_arm.ndof, list(elastic_arm.motor_indices), list(elastic_arm.joint_indices)
    for controller, columns in ((on_motor, motors), (on_joint, joints)):
        expected = np.zeros((2, 2 * n))
        expected[[0, 1], columns], expected[[0, 1], [n + c for c in columns]] = KP, KD
        np.testing.assert_array_equal(controller.gain, expected)
    with pytest.raises(ValueError, match=r"pd: on must be one of \('joint', 'motor'\), got 'rotor' \(a str\)"):
        flexarm.control.pd(elastic_arm, KP, KD, MOVE, on="rotor")


def test_the_feedforward_of_elastic_joints_is_the_rigid_joints_torque(elastic_arm, built_model, rng):
    """With the motor angles at the joint angles the spring carries no torque, and the joint plus
    motor rows of the inverse dynamics are the torque of the same arm with rigid joints (1e-12)."""
    rigid = built_model(geared_paper_arm(None))
    for feedforward in ("gravity", "inverse_dynamics"):
        controllers = [flexarm.control.pd(m, [0.0, 0.0], [0.0, 0.0], MOVE, feedforward=feedforward)
                       for m in (elastic_arm, rigid)]
        for t in rng.uniform(0.1, 0.9, 5):
            elastic_tau, rigid_tau = (c(t, np.zeros(c.ndof), np.zeros(c.ndof)) for c in controllers)
            assert np.any(elastic_tau != 0.0) or feedforward == "gravity"
            np.testing.assert_allclose(elastic_tau, rigid_tau, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("on", flexarm.control.PD_ANGLES)
def test_the_c_law_is_the_python_law_with_elastic_joints(elastic_arm, rng, on):
    for feedforward in flexarm.control.FEEDFORWARDS:
        controller = flexarm.control.pd(elastic_arm, KP, KD, MOVE, feedforward=feedforward, on=on,
                                        tau_max=[1.5, 0.4])
        for _ in range(20):
            t, x, xd = (rng.uniform(0.0, 1.5), 0.3 * rng.standard_normal(elastic_arm.ndof),
                        2.0 * rng.standard_normal(elastic_arm.ndof))
            np.testing.assert_allclose(control_torque(elastic_arm, controller, t, x, xd), controller(t, x, xd),
                                       rtol=1e-14, atol=1e-14)


def test_pd_on_the_link_side_of_stiff_geared_elastic_joints_is_unstable(elastic_arm):
    """Why PD on the motor angles: the same gains on the joint (link-side) angles, across the
    springs from the reflected rotor inertia, give a closed loop A - B K with an eigenvalue of positive
    real part (non-collocated); on the motor angles every eigenvalue has a negative real part."""
    a, b = flexarm.control.linearization(elastic_arm)
    growth = {on: np.linalg.eigvals(a - b @ flexarm.control.pd(elastic_arm, KP, KD, MOVE, on=on).gain).real.max()
              for on in flexarm.control.PD_ANGLES}
    assert growth["joint"] > 1e-3 and growth["motor"] < -1e-6


def test_pd_move_on_the_motor_angles_compiled_and_scipy_agree(elastic_arm, tmp_path):
    """The 30 deg move under PD on the motor angles with the inverse-dynamics feed-forward: both
    integrators agree to 1e-6 rad on every coordinate (measured: 5e-11), the joints end within 0.5
    deg of 30 deg at 1.5 s, and the result's columns and files carry the motor angles."""
    controller = flexarm.control.pd(elastic_arm, KP, KD, MOVE, feedforward="inverse_dynamics", on="motor")
    runs = [flexarm.simulate(elastic_arm, controller, 1.5, integrator=integrator, rtol=1e-8, atol=1e-10)
            for integrator in ("compiled", "scipy")]
    assert np.abs(runs[0].x - runs[1].x).max() < 1e-6
    assert np.abs(runs[0].tau - runs[1].tau).max() < 1e-6
    assert np.abs(np.degrees(runs[0].q[-1]) - 30.0).max() < 0.5
    result = runs[0]
    assert result.coordinates[:2] == ("q1", "m1") and result.coordinate_families[1] == "motor"
    assert "m1 [rad]" in result.csv_columns() and "m2_dot [rad/s]" in result.csv_columns()
    result.save_csv(tmp_path / "run.csv")
    result.save_npz(tmp_path / "run.npz")
    for loaded in (SimulationResult.load_csv(tmp_path / "run.csv"), SimulationResult.load_npz(tmp_path / "run.npz")):
        np.testing.assert_array_equal(loaded.x, result.x)
        assert loaded.coordinate_families == result.coordinate_families
