"""The generated kinematics (generator/kinematics.py, docs/model.md "Kinematics outputs") against
references it did not produce.

1. Finite differences: the end-effector Jacobian, joints and modes, equals central differences of the
   end-effector pose (1e-8), with and without geometric stiffening; each tip frame's velocity equals
   the rate of its pose along a straight path x + t xd.
2. Pinocchio in the rigid limit: poses, velocities, the end-effector Jacobian (LOCAL_WORLD_ALIGNED)
   and the tip accelerations (Pinocchio's classical frame accelerations) to 1e-10.
3. A simulated trajectory: the tip accelerations equal the second derivative of the tip positions
   sampled from the integrator's dense output (sixth-order differences, 1e-6).
4. Accelerometers: at rest the specific force is -g; the named channels of a result survive CSV and NPZ.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

import flexarm
from conftest import BUILD_DIR
from flexarm import sim_cli
from flexarm.arms import default_arm
from flexarm.kinematics import with_kinematics
from reference import random_state, relative_error
from reference.rigid_pinocchio import add_tip_frames, pinocchio_model
from test_elastic_joints import elastic

pytestmark = pytest.mark.compiles

STATES = 3


def vee_skew(w):
    """vee of the skew part of a 3x3 matrix (the angular velocity of a rotation rate times R^T)."""
    return 0.5 * np.array([w[2, 1] - w[1, 2], w[0, 2] - w[2, 0], w[1, 0] - w[0, 1]])


def richardson_derivative(function, h):
    """d function / dt at 0 from central differences at h and h/2 (error O(h^4))."""
    def central(step):
        return (function(step) - function(-step)) / (2 * step)
    return (4 * central(h / 2) - central(h)) / 3


def twist_of_rate(rate, pose):
    """(v, omega) of a pose's rate: the origin's velocity and vee(skew(R_dot R^T))."""
    return np.concatenate([rate[:3, 3], vee_skew(rate[:3, :3] @ pose[:3, :3].T)])


@pytest.fixture(params=["flexible_2link", "flexible_2link_stiffened", "flexible_2link_elastic"])
def flexible_robot(request):
    """The spatial two-link sample (every family on link 1), the same with geometric stiffening, and
    with elastic joints (motor angles, which move no frame)."""
    robot = request.getfixturevalue("flexible_2link")
    if request.param.endswith("stiffened"):
        return replace(robot, geometric_stiffening=True, name=f"{robot.name}_stiffened")
    return elastic(robot) if request.param.endswith("elastic") else robot


def test_jacobian_equals_finite_differences_of_the_pose(flexible_robot, built_model, rng):
    """Every column, joint, motor angle (zero) or mode, at deflections of 5 % of the link length."""
    model = built_model(flexible_robot)
    for _ in range(STATES):
        x, _ = random_state(flexible_robot, rng, deflection=0.025)
        pose = model.frame_poses(x)[-1]
        expected = np.empty((6, model.ndof))
        for s in range(model.ndof):
            step = np.zeros(model.ndof)
            step[s] = 1.0
            rate = richardson_derivative(lambda t: model.frame_poses(x + t * step)[-1], 1e-3)
            expected[:, s] = twist_of_rate(rate, pose)
        jacobian = model.ee_jacobian(x)
        assert np.abs(jacobian - expected).max() <= 1e-8 * np.abs(expected).max()
        assert not jacobian[:, [m for m in model.motor_indices if m >= 0]].any()


def test_frame_velocities_are_the_rates_of_the_poses(flexible_robot, built_model, rng):
    """Every tip frame along x + t xd (1e-8); the end effector's is also J xd (1e-13)."""
    model = built_model(flexible_robot)
    for _ in range(STATES):
        x, xd = random_state(flexible_robot, rng, deflection=0.025)
        velocities = model.frame_velocities(x, xd)
        poses = model.frame_poses(x)
        rates = richardson_derivative(lambda t: model.frame_poses(x + t * xd), 1e-3)
        for i in range(model.n_links):
            expected = twist_of_rate(rates[i], poses[i])
            assert np.abs(velocities[i].ravel() - expected).max() <= 1e-8 * np.abs(expected).max()
        assert relative_error(velocities[-1].ravel(), model.ee_jacobian(x) @ xd) <= 1e-13


def test_poses_have_the_tip_positions(flexible_robot, built_model, rng):
    """The translation of every tip frame is the tip position; the rotation is orthonormal but for
    terms of second order in the deflections (its block is linear in each link's deflections):
    halving them quarters the defect of R^T R. With geometric stiffening the tip frames turn by the
    rotation to second order, 1 + Theta + 1/2 Theta^2, whose R^T R = 1 + 1/4 Theta^4: halving the
    deflections divides the defect by 16."""
    model = built_model(flexible_robot)
    x, _ = random_state(flexible_robot, rng, deflection=1e-3)
    poses = model.frame_poses(x)
    assert np.array_equal(poses[:, :3, 3], model.tip_positions(x))
    assert np.array_equal(poses[:, 3], np.tile([0.0, 0.0, 0.0, 1.0], (model.n_links, 1)))
    modes = np.ones(model.ndof, dtype=bool)
    modes[list(model.joint_indices)] = False

    def defect(scale):
        rotations = model.frame_poses(np.where(modes, scale * x, x))[:, :3, :3]
        return np.abs(rotations.transpose(0, 2, 1) @ rotations - np.eye(3)).max()
    order = 4 if model.structure.geometric_stiffening else 2
    assert 0.975 * 2 ** order < defect(1.0) / defect(0.5) < 1.025 * 2 ** order


@pytest.fixture(params=["spatial_rigid_4link", "default_rigid_2link"])
def rigid_robot(request):
    """The spatial rigid sample (twists, offsets), and the default arm with ``--modes 0``."""
    if request.param == "default_rigid_2link":
        return default_arm(2, 0)
    return request.getfixturevalue(request.param)


def test_rigid_limit_equals_pinocchio(rigid_robot, built_model, rng):
    """Poses (oMf), velocities (getFrameVelocity), the end-effector Jacobian (computeFrameJacobian)
    and the tip accelerations at any xdd (getFrameClassicalAcceleration), all LOCAL_WORLD_ALIGNED."""
    model = built_model(rigid_robot)
    reference = pinocchio_model(rigid_robot)
    frames = add_tip_frames(reference, rigid_robot)
    data = reference.createData()
    world = pin.LOCAL_WORLD_ALIGNED
    for _ in range(STATES):
        q, qd, qdd = (rng.uniform(-np.pi, np.pi, model.ndof), rng.uniform(-2, 2, model.ndof),
                      rng.uniform(-5, 5, model.ndof))
        pin.forwardKinematics(reference, data, q, qd, qdd)
        pin.updateFramePlacements(reference, data)
        poses, velocities = model.frame_poses(q), model.frame_velocities(q, qd)
        accelerations = model.tip_accelerations(q, qd, xdd=qdd)
        for i, frame in enumerate(frames):
            assert relative_error(poses[i], data.oMf[frame].homogeneous) <= 1e-10
            velocity = pin.getFrameVelocity(reference, data, frame, world)
            assert relative_error(velocities[i].ravel(), np.concatenate([velocity.linear, velocity.angular])) <= 1e-10
            acceleration = pin.getFrameClassicalAcceleration(reference, data, frame, world).linear
            assert relative_error(accelerations[i, 0], acceleration) <= 1e-10
        jacobian = pin.computeFrameJacobian(reference, data, q, frames[-1], world)
        assert relative_error(model.ee_jacobian(q), jacobian) <= 1e-10


def smooth_torque(t, x, xd):
    """Smooth joint torques (no breakpoints, so the dense output is smooth) [N m]."""
    return np.array([0.3 * np.sin(7.0 * t), 0.2 * np.cos(5.0 * t)])


SAMPLE_STEP = 1e-4
"""Output interval [s] of the trajectory: sixth-order differences err by (omega h)^6 / 560 relative,
the dense output (rtol 1e-13) by about 1e-13 / (h^2 |a|); at 1e-4 s both stay below 1e-8."""


@pytest.fixture(scope="module")
def trajectory(request):
    """(model, result) of the flexible two-link sample over 0.05 s from rest under :func:`smooth_torque`."""
    robot = request.getfixturevalue("flexible_2link")
    model = request.getfixturevalue("built_model")(robot)
    times = np.arange(0.0, 0.05, SAMPLE_STEP)
    return model, flexarm.simulate(model, smooth_torque, times[-1], t_eval=times, method="DOP853",
                                   rtol=1e-13, atol=1e-15)


def test_tip_acceleration_is_the_second_derivative_of_the_tip_position(trajectory):
    """Sixth-order central second differences of every tip's sampled position, 1e-6 of the largest
    acceleration (measured: 5e-9)."""
    model, result = trajectory
    tips = np.array([model.tip_positions(x) for x in result.x])
    k = np.arange(3, len(result.t) - 3)
    weights = np.array([2, -27, 270, -490, 270, -27, 2]) / (180 * SAMPLE_STEP ** 2)
    second = sum(w * tips[k + shift] for w, shift in zip(weights, range(-3, 4)))
    computed = with_kinematics(result, model, ("acceleration",))
    for i in range(model.n_links):
        acceleration = np.stack([computed.channel(f"tip{i + 1}_a{a}") for a in "xyz"], axis=1)[k]
        assert np.abs(acceleration - second[:, i]).max() <= 1e-6 * np.abs(acceleration).max()


def test_accelerometer_at_rest_reads_minus_gravity(flexible_2link, built_model, rng):
    """xd = xdd = 0: a = 0, a - g = -g in the base frame, R^T (-g) in the tip frame; the C function
    ``accelerometers`` (accel, then the tip accelerations) agrees with Model.tip_accelerations."""
    model = built_model(flexible_2link)
    x, xd = random_state(flexible_2link, rng, deflection=0.025)
    zero = np.zeros(model.ndof)
    readings = model.tip_accelerations(x, zero, xdd=zero)
    gravity = np.asarray(flexible_2link.gravity)
    rotations = model.frame_poses(x)[:, :3, :3]
    assert np.abs(readings[:, 0]).max() == 0.0
    assert np.abs(readings[:, 1] + gravity).max() <= 1e-15 * np.abs(gravity).max()
    assert np.abs(readings[:, 2] + np.einsum("iab,a->ib", rotations, gravity)).max() <= 1e-14
    tau, p, out = np.array([0.4, -0.2]), model.parameters, np.empty((model.n_links, 3, 3))
    pointers = [model.ffi.from_buffer("double *", a) for a in (x, xd, tau, p, out)]
    assert model.c_symbol("accelerometers")(*pointers) == 0
    assert np.array_equal(out, model.tip_accelerations(x, xd, tau))
    with pytest.raises(ValueError, match="either tau or xdd"):
        model.tip_accelerations(x, xd, tau, xdd=zero)


def test_kinematic_channels_survive_csv_and_npz(trajectory, tmp_path):
    """Names with units in the CSV header, values exact in both files, kept by ``every``."""
    model, result = trajectory
    result = with_kinematics(result.every(50), model)
    names = [name for name, _, _ in result.channels]
    assert len(names) == model.n_links * (12 + 6 + 9) and "frame2_R01" in names and "tip1_fz_local" in names
    result.save_csv(tmp_path / "run.csv")
    result.save_npz(tmp_path / "run.npz")
    header = (tmp_path / "run.csv").read_text().splitlines()[1].split(",")
    assert "tip2_fx [m/s^2]" in header and "frame1_wz [rad/s]" in header
    for loaded in (flexarm.SimulationResult.load_csv(tmp_path / "run.csv"),
                   flexarm.SimulationResult.load_npz(tmp_path / "run.npz")):
        assert [(n, u) for n, u, _ in loaded.channels] == [(n, u) for n, u, _ in result.channels]
        assert all(np.array_equal(a[2], b[2]) for a, b in zip(loaded.channels, result.channels))
    assert np.array_equal(result.every(2).channel("frame2_x"), result.channel("frame2_x")[::2])
    assert np.array_equal(result.channel("frame2_x"), result.end_effector[:, 0])


def test_bad_kinematic_outputs_are_named(trajectory):
    model, result = trajectory
    with pytest.raises(ValueError, match="unknown kinematic outputs"):
        with_kinematics(result, model, ("jerk",))
    with pytest.raises(ValueError, match="frame1_x"):
        with_kinematics(with_kinematics(result, model, ("pose",)), model, ("pose",))


def test_sim_arm_writes_the_kinematic_columns(tmp_path, capsys):
    argv = ["run", "--links", "1", "--modes", "1", "--peaks", "0.1", "--switch", "0.01,0.02", "--t-final", "0.03",
            "--kinematics", "pose, acceleration",
            "--out", str(tmp_path), "--build-dir", str(BUILD_DIR)]
    assert sim_cli.main(argv) == 0
    header = (tmp_path / "result.csv").read_text().splitlines()[1].split(",")
    assert header[-1] == "tip1_fz_local [m/s^2]" and "frame1_R22 [1]" in header and "frame1_vx [m/s]" not in header
    assert "tip1_ax" in flexarm.SimulationResult.load_npz(tmp_path / "result.npz").channels[12]
    with pytest.raises(SystemExit):
        sim_cli.main(["run", "--kinematics", "pose,jerk"])
    assert "--kinematics: unknown outputs jerk; choose from pose, velocity, acceleration" in capsys.readouterr().err
