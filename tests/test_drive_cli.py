"""``--drive SPEC`` of gen-arm and sim-arm: drive values without a TOML file, with clear errors."""
from __future__ import annotations

import math

import pytest

from flexarm import cli, sim_cli
from flexarm.arms import default_arm
from conftest import BUILD_DIR


def test_a_drive_spec_sets_every_joint_or_one():
    robot = default_arm(2, 1)
    geared = cli.with_drive_options(robot, ["gear_ratio=100,rotor_inertia=1e-6",
                                            "joint=2, joint_stiffness=50, joint_damping=0.1",
                                            "joint=1,torque_limit=inf,coulomb_friction=0.02"])
    first, second = geared.joints
    assert (first.gear_ratio, first.rotor_inertia, first.joint_stiffness, first.torque_limit,
            first.coulomb_friction) == (100.0, 1e-6, 0.0, math.inf, 0.02)
    assert (second.gear_ratio, second.rotor_inertia, second.joint_stiffness, second.joint_damping,
            second.coulomb_friction) == (100.0, 1e-6, 50.0, 0.1, 0.0)
    assert cli.with_drive_options(robot, []) == robot
    assert (first.alpha, first.d, first.theta0) == (robot.joints[0].alpha, robot.joints[0].d, robot.joints[0].theta0)


def test_drive_specs_are_checked_together_not_one_by_one():
    """A gear ratio or a joint spring needs a rotor; given in a later --drive than the rotor, they used
    to be refused at the first SPEC. A later SPEC's value still wins."""
    robot = default_arm(2, 1)
    together = cli.with_drive_options(robot, ["gear_ratio=100,rotor_inertia=1e-6,joint_stiffness=50"])
    assert cli.with_drive_options(robot, ["gear_ratio=100", "joint_stiffness=50", "rotor_inertia=1e-6"]) == together
    assert cli.with_drive_options(robot, ["gear_ratio=100,rotor_inertia=1e-6", "joint=2,gear_ratio=20"]).joints[1] \
        == cli.with_drive_options(robot, ["rotor_inertia=1e-6", "joint=1,gear_ratio=100", "joint=2,gear_ratio=20"]).joints[1]
    with pytest.raises(ValueError, match=r"^--drive 'gear_ratio=100,rotor_inertia=1e-6': joints\[2\].gear_ratio: "
                                         r"a gear ratio \(100.0\) acts only through a rotor"):   # the SPEC that set it
        cli.with_drive_options(robot, ["gear_ratio=100,rotor_inertia=1e-6", "joint=2,rotor_inertia=0"])


@pytest.mark.parametrize("spec, message", [
    ("gear=100", "--drive 'gear=100': unknown key 'gear'; the keys are joint, rotor_inertia, gear_ratio"),
    ("gear_ratio", "--drive 'gear_ratio': 'gear_ratio' is not key=value"),
    ("gear_ratio=", "--drive 'gear_ratio=': 'gear_ratio=' is not key=value"),
    ("gear_ratio=fast", "--drive 'gear_ratio=fast': gear_ratio must be a number, got 'fast'"),
    ("joint=3,gear_ratio=2", "--drive 'joint=3,gear_ratio=2': joint must be a joint number 1..2, got '3'"),
    ("joint=2", "--drive 'joint=2': no drive field given"),
    ("gear_ratio=2,gear_ratio=3", "--drive 'gear_ratio=2,gear_ratio=3': gear_ratio is given twice"),
    ("joint=2,gear_ratio=0", "--drive 'joint=2,gear_ratio=0': joints[2].gear_ratio: must be a positive "
     "number, got 0.0"),
    ("viscous_friction=-1", "--drive 'viscous_friction=-1': joints[1].viscous_friction: must be a "
     "non-negative number, got -1.0"),
    ("joint_stiffness=50", "--drive 'joint_stiffness=50': joints[1].joint_stiffness: an elastic joint "
     "(joint_stiffness > 0) needs a rotor on its motor side: give rotor_inertia > 0"),
    ("torque_limit=0", "--drive 'torque_limit=0': joints[1].torque_limit: must be a positive number (or "
     "inf: no limit), got 0.0"),
])
def test_bad_drive_specs_are_named(spec, message):
    with pytest.raises(ValueError) as error:
        cli.with_drive_options(default_arm(2, 1), [spec])
    assert str(error.value).startswith(message)


@pytest.mark.compiles
def test_gen_arm_builds_an_elastic_arm_from_drive_options(capsys):
    argv = ["--links", "1", "--modes", "1", "--out", str(BUILD_DIR), "--quiet",
            "--drive", "rotor_inertia=2e-5,gear_ratio=20,joint_stiffness=30"]
    assert cli.main(argv) == 0
    assert "dof          3: q1, m1, d1_y1" in capsys.readouterr().out
    assert cli.main([*argv[:-1], "gear_ratio=-2"]) == 2
    assert ("gen-arm: error: --drive 'gear_ratio=-2': joints[1].gear_ratio: must be a positive number, "
            "got -2.0") in capsys.readouterr().err


@pytest.mark.compiles
def test_sim_arm_move_with_pd_on_the_motor_angles(tmp_path, capsys):
    argv = ["move", "--links", "1", "--modes", "1", "--to", "10", "--kp", "2", "--kd", "0.2", "--pd-on",
            "motor", "--drive", "rotor_inertia=2e-5,gear_ratio=20,joint_stiffness=30", "--t-final", "0.05",
            "--integrator", "compiled", "--out", str(tmp_path), "--build-dir", str(BUILD_DIR)]
    assert sim_cli.main(argv) == 0
    assert "| joint | final error [deg]" in capsys.readouterr().out
    assert "m1 [rad]" in (tmp_path / "result.csv").read_text().splitlines()[1]


def test_sim_arm_paper_refuses_drive_options(capsys):
    with pytest.raises(SystemExit):
        sim_cli.main(["paper", "--drive", "gear_ratio=10"])
    assert "paper: the experiment is the paper's arm with ideal joints; --drive applies to" in capsys.readouterr().err
