"""The spin-up beam of Kane, Ryan & Banerjee (1987) (issue 10, must-show 3): one link, L = 10 m,
EA = 2.8e7 N, EI = 1.4e4 N m^2, rho A = 1.2 kg/m, rho I = 6e-4 kg m, no tip mass, its hub angle
prescribed along :func:`flexarm.prescribed.spin_up` (Ts = 15 s) to Omega_s = 6 and 10 rad/s.

The reference is ``tests/data/spinup_exudyn.json``: Exudyn's geometrically exact Cable2D beam with the
same root rotation (``benchmarks/spinup_exudyn.py``); ``tests/reference/elastica.py``, the same beam
with exact or second-order kinematics in other coordinates, says where the difference at 10 rad/s
comes from. Both speeds are above the beam's first clamped
bending frequency (3.80 rad/s): the paper's model, without geometric stiffening, diverges, and says why.
"""
from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import flexarm
from flexarm import constant_torque
from flexarm.arms import SPIN_UP_BEAM
from flexarm.compiled_integrator import simulate_batch
from flexarm.prescribed import first_bending_frequency, spin_up
from reference.elastica import kane_spin_up, spin_up_tip_deflection

REFERENCE = json.loads((Path(__file__).parent / "data" / "spinup_exudyn.json").read_text())
RAMP, T_FINAL = REFERENCE["profile"]["ramp_time"], REFERENCE["profile"]["t_final"]


def test_the_packaged_beam_is_the_references_beam():
    beam = {key: value for key, value in REFERENCE["beam"].items() if key != "note"}
    assert beam == SPIN_UP_BEAM
    robot = flexarm.spin_up_beam()
    section = robot.links[0].section
    assert (robot.links[0].length, section.EA, section.EI_y, section.mass_per_length, section.rotary_inertia[1]) == \
        (beam["length"], beam["EA"], beam["EI"], beam["rho_A"], beam["rho_I"])
    assert robot.links[0].tip_mass == 0.0 and not flexarm.spin_up_beam(stiffening=False).geometric_stiffening


def test_reference_is_converged_to_a_small_part_of_its_peak():
    for run in REFERENCE["runs"].values():
        assert run["peak"] > 0.3
        assert run["change_with_2x_elements_half_step"] < 1e-3 * run["peak"]
        assert len(run["t"]) == len(run["tip_deflection"]) == 201


@pytest.mark.parametrize("omega", [6.0, 10.0])
def test_without_stiffening_the_spin_up_diverges_and_the_warning_says_why(built_model, omega):
    robot = flexarm.spin_up_beam(stiffening=False)
    model = built_model(robot)
    assert first_bending_frequency(robot, 0) == pytest.approx(1.8751040687 ** 2 * np.sqrt(1.4e4 / (1.2 * 1e4)),
                                                              rel=1e-6)
    peak = REFERENCE["runs"][f"{omega:g}"]["peak"]
    with pytest.warns(RuntimeWarning, match=r"joint 1 turns at up to .* rad/s, faster than the first clamped "
                                            r"bending frequency of link 1 \(3.798 rad/s\): without geometric "
                                            r"stiffening .* the deflection diverges; build the robot with "
                                            r"geometric_stiffening=True"):
        try:
            run = flexarm.simulate(model, constant_torque([0.0]), T_FINAL, prescribed={1: spin_up(omega, RAMP)},
                                   integrator="compiled", output_rate=10.0)
            deflection = np.abs(run.tip_deflection("y")).max()
        except flexarm.SimulationError as error:
            deflection = np.inf if not len(error.partial.t) else np.abs(error.partial.tip_deflection("y")).max()
    assert deflection > 100 * peak


def test_a_batch_warns_of_runs_faster_than_the_first_bending_frequency(built_model, stiffened):
    """simulate_batch judges each run as simulate does: one warning naming the first run too fast for the
    paper's model and how many more; none for a slow run or with stiffening."""
    robot = flexarm.spin_up_beam(stiffening=False)
    model = built_model(robot)
    fast, slow = {1: spin_up(6.0, 1.0)}, {1: spin_up(3.0, 1.0)}      # 6 and 3 rad/s at t = 1 s (3.80 between)
    no_torque = constant_torque([0.0])
    with pytest.warns(RuntimeWarning, match=r"simulate_batch: run 1 \(and 1 more of the 3 runs\): joint 1 turns at "
                                            r"up to 6 rad/s, faster than the first clamped bending frequency of "
                                            r"link 1 \(3.798 rad/s\)"):
        simulate_batch(model, [robot, robot, model.parameters], no_torque, 1.0, prescribed=[slow, fast, fast],
                       output_rate=10.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        simulate_batch(model, [robot], no_torque, 1.0, prescribed=slow, output_rate=10.0)
        simulate_batch(stiffened, [stiffened.robot], no_torque, 1.0, prescribed=fast, output_rate=10.0)


@pytest.fixture(scope="module")
def stiffened(built_model):
    return built_model(flexarm.spin_up_beam())


def _stiffened_run(model, omega):
    """The stiffened beam's tip deflection at the reference's sample times, and the reference's."""
    reference = REFERENCE["runs"][f"{omega:g}"]
    run = flexarm.simulate(model, constant_torque([0.0]), T_FINAL, prescribed={1: spin_up(omega, RAMP)},
                           integrator="compiled", t_eval=np.array(reference["t"]), rtol=1e-10, atol=1e-12)
    return run.tip_deflection("y")[:, 0], np.array(reference["tip_deflection"]), reference["peak"]


@pytest.mark.parametrize("omega", [6.0, 10.0])
def test_with_stiffening_the_spin_up_stays_bounded_without_a_warning(stiffened, omega):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        deflection, _, peak = _stiffened_run(stiffened, omega)
    assert np.abs(deflection).max() < 1.1 * peak
    assert np.abs(deflection[-50:]).max() < 0.1 * peak        # settled after the spin-up (t > 15 s)


def test_with_stiffening_the_spin_up_to_6_rad_s_follows_the_fe_beam_to_1_percent_of_its_peak(stiffened):
    deflection, reference, peak = _stiffened_run(stiffened, 6.0)
    assert np.abs(deflection - reference).max() < 0.01 * peak


@pytest.fixture(scope="module")
def elastica_at_10_rad_s():
    """The elastica reference (tests/reference/elastica.py) spun up to 10 rad/s, at the FE samples:
    exact kinematics with 6 slope modes, and cut to second order with 4 (flexarm's space: alpha = w')."""
    beam, times = REFERENCE["beam"], np.array(REFERENCE["runs"]["10"]["t"])
    run = lambda modes, second_order: spin_up_tip_deflection(
        beam["length"], beam["EI"], beam["rho_A"], kane_spin_up(10.0, RAMP), times, modes=modes, points=32,
        second_order=second_order, rtol=1e-9)
    return {"exact": run(6, False), "second order": run(4, True)}


def test_at_10_rad_s_exact_kinematics_meet_the_fe_beam_and_second_order_ones_miss_by_1_percent(
        elastica_at_10_rad_s):
    """Why flexarm misses the issue's 1 % at 10 rad/s (1.03 %): the same beam with the exact
    inextensible kinematics follows Exudyn's to 5.7e-4 of the peak, cut to the second order in the
    slope of flexarm's shortening u = -1/2 delta^T G delta it misses by 1.02 %."""
    reference = REFERENCE["runs"]["10"]
    fe, peak = np.array(reference["tip_deflection"]), reference["peak"]
    assert np.abs(elastica_at_10_rad_s["exact"] - fe).max() < 1e-3 * peak
    assert np.abs(elastica_at_10_rad_s["second order"] - fe).max() > 1e-2 * peak


def test_at_10_rad_s_the_stiffened_model_is_the_second_order_elastica(stiffened, elastica_at_10_rad_s):
    """flexarm's stiffened beam (4 y modes, displacement coordinates, its rotary inertia rho I) and the
    second-order elastica in the same Ritz space (4 slope modes, angle coordinates, no rho I): 5.2e-5 of
    the peak apart, while both are 1.02-1.03 % from the FE beam."""
    deflection, _, peak = _stiffened_run(stiffened, 10.0)
    assert np.abs(deflection - elastica_at_10_rad_s["second order"]).max() < 2e-4 * peak
