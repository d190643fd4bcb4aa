"""The paper's experiment (flexarm.experiment), the sim-arm command and its files.

References: closed-form means and standard deviations of sampled ramps and parabolas, the paper's
Table 3 (tests/data/paper_tables.json), and the fit stored in flexarm.experiment (a regression
check). The compiled tests use the paper's arm in the experiment's (the paper's) rotary-inertia
convention, built once per session by conftest's built_model.
"""
import json
import re
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import flexarm
from flexarm import SimulationResult, experiment
from flexarm.plots import save_figures
from flexarm.sim_cli import _model, _parser, main, read_torque_table
from conftest import BUILD_DIR

TABLES = Path(__file__).parent / "data" / "paper_tables.json"

H = 1.0 / experiment.RATE
N = 241
T = np.arange(N) * H


def synthetic_result():
    """Two links with y modes: q1 = t, d1_y1 + d1_y2 = 3e-3 t, q2 = t^2 / 2, d2_y1 = 1e-3 t^2 (SI)."""
    x = np.column_stack([T, 1e-3 * T, 2e-3 * T, 0.5 * T**2, 1e-3 * T**2])
    xd = np.column_stack([np.ones(N), 1e-3 * np.ones(N), 2e-3 * np.ones(N), T, 2e-3 * T])
    return SimulationResult(T, x, xd, np.zeros((N, 2)), np.zeros((N, 3)), np.zeros(N), np.zeros(N),
                            ("q1", "d1_y1", "d1_y2", "q2", "d2_y1"), (1, 1, 1, 2, 2),
                            ("joint", "y", "y", "joint", "y"))


def grid_moments():
    """Mean and population variance of k h, and the mean of (k h)^2, k = 0..N-1 (closed forms)."""
    mean = H * (N - 1) / 2
    variance = H**2 * (N**2 - 1) / 12
    mean_square = H**2 * (N - 1) * (2 * N - 1) / 6
    return mean, variance, mean_square


def test_statistics_of_synthetic_result_match_closed_forms():
    mean, variance, mean_square = grid_moments()
    stats = experiment.statistics(synthetic_result())
    assert list(stats) == list(experiment.TABLE3)
    expected = {"hub_angle_joint1_deg": (np.degrees(mean), np.degrees(np.sqrt(variance))),
                "hub_velocity_joint1_deg_per_s": (np.degrees(1.0), 0.0),
                "hub_angle_joint2_deg": (np.degrees(0.5 * mean_square), None),
                "hub_velocity_joint2_deg_per_s": (np.degrees(mean), np.degrees(np.sqrt(variance))),
                "tip_deflection_link1_mm": (3.0 * mean, 3.0 * np.sqrt(variance)),
                "tip_velocity_link1_m_per_s": (3e-3, 0.0),
                "tip_deflection_link2_mm": (mean_square, None),
                "tip_velocity_link2_m_per_s": (2e-3 * mean, 2e-3 * np.sqrt(variance))}
    for key, (mean_expected, std_expected) in expected.items():
        assert stats[key][0] == pytest.approx(mean_expected, rel=1e-12, abs=1e-15), key
        if std_expected is not None:
            assert stats[key][1] == pytest.approx(std_expected, rel=1e-12, abs=1e-12), key


def test_differentiated_rates_are_exact_inside_for_parabolas():
    """Central differences are exact for quadratics; the end points are one-sided (first order)."""
    model_rates = experiment.responses(synthetic_result())
    differentiated = experiment.responses(synthetic_result(), rates="differentiated")
    for key in ("hub_velocity_joint1_deg_per_s", "hub_velocity_joint2_deg_per_s",
                "tip_velocity_link1_m_per_s", "tip_velocity_link2_m_per_s"):
        np.testing.assert_allclose(differentiated[key][1:-1], model_rates[key][1:-1], rtol=1e-9,
                                   atol=1e-12, err_msg=key)
    with pytest.raises(ValueError, match="rates must be one of"):
        experiment.statistics(synthetic_result(), rates="spline")


def test_table3_is_the_papers_and_the_comparison_prints_it():
    paper = json.loads(TABLES.read_text())["table3_sim_vs_exp"]
    rows = {k: tuple(v) for k, v in paper.items() if k in experiment.TABLE3}
    assert rows == experiment.TABLE3
    stats = {key: (1.0 + k, 2.0 + k) for k, key in enumerate(experiment.TABLE3)}
    table = experiment.comparison_table(stats)
    lines = [line for line in table.splitlines() if line.startswith("| ") and "quantity" not in line]
    assert len(lines) == 8
    for line, (key, (sim_mean, exp_mean, sim_std, exp_std)) in zip(lines, experiment.TABLE3.items()):
        cells = [c.strip() for c in line.strip("|").split("|")]
        ours_mean, ours_std = stats[key]
        assert [float(c) for c in cells[1:]] == [ours_mean, sim_mean, exp_mean, ours_std, sim_std,
                                                 exp_std]
        assert ("(fitted)" in cells[0]) == (key in experiment.FITTED)
    assert "predictions" in table and "ddof = 0" in table


@pytest.fixture(scope="module")
def paper_model(built_model):
    return built_model(experiment.paper_robot())


def test_the_experiment_keeps_the_papers_rotary_inertia_convention():
    """The packaged arm has flexarm's default convention; only the experiment has the paper's."""
    assert flexarm.default_robot().rotary_inertia == "absolute"
    assert experiment.paper_robot() == replace(flexarm.default_robot(), rotary_inertia="paper")


@pytest.mark.compiles
def test_sim_arm_paper_builds_the_papers_convention_unless_told_otherwise(paper_model):
    arm = lambda *options: _model(_parser().parse_args([*options, "--build-dir", str(BUILD_DIR)]),
                                  paper=options[0] == "paper").robot
    assert arm("paper") == experiment.paper_robot() == paper_model.robot
    assert arm("paper", "--rotary-inertia", "absolute") == flexarm.default_robot() == arm("run")
    assert arm("run", "--rotary-inertia", "paper") == experiment.paper_robot()


@pytest.mark.compiles
def test_fitted_profile_reproduces_fitted_hub_angle_statistics(paper_model):
    """Regression check of the fit: the stored switch times give the stored residuals.

    At RTOL the hub-angle statistics minus Table 3's SIM column must equal FIT_RESIDUALS within
    1e-4 deg (integration error at rtol 1e-8 is ~1e-7 deg; the constants carry 1e-6 deg), and the
    fit is within 0.1 deg of every fitted SIM value (under 1 % of each).
    """
    result = experiment.run(paper_model)
    assert len(result.t) == N and result.t[-1] == pytest.approx(experiment.T_FINAL)
    stats = experiment.statistics(result)
    ours = np.array([v for key in experiment.FITTED for v in stats[key]])
    residuals = ours - experiment.fit_targets()
    np.testing.assert_allclose(residuals, experiment.FIT_RESIDUALS, atol=1e-4)
    assert np.all(np.abs(residuals) < 0.1)
    assert np.all(np.abs(residuals) < 0.01 * experiment.fit_targets())


@pytest.mark.compiles
def test_sim_arm_writes_npz_csv_and_png(paper_model, tmp_path, capsys):
    out = tmp_path / "run"
    status = main(["--t-final", "0.1", "--peaks", "0.5,0.1", "--switch", "0.03,0.06,0.03,0.06",
                   "--out", str(out), "--build-dir", str(BUILD_DIR)])
    assert status == 0
    result = SimulationResult.load_npz(out / "result.npz")
    assert len(result.t) == 21 and result.coordinates == paper_model.coordinates
    np.testing.assert_array_equal(SimulationResult.load_csv(out / "result.csv").x, result.x)
    np.testing.assert_array_equal(result.tau[[0, 6, 12, 20]], [[0.5, 0.1], [-0.5, -0.1],
                                                                [0.0, 0.0], [0.0, 0.0]])
    for name in ("torque", "hub_angle", "hub_velocity", "tip_deflection", "tip_velocity"):
        assert (out / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert "hub_angle_joint1_deg" in capsys.readouterr().out


NO_MATPLOTLIB = "plotting needs matplotlib: pip install 'flexarm[plot]'"


def test_figures_without_matplotlib_say_how_to_install_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # what an environment without it gives
    with pytest.raises(ImportError, match=re.escape(NO_MATPLOTLIB)):
        save_figures(synthetic_result(), tmp_path / "figures")
    assert not (tmp_path / "figures").exists()


@pytest.mark.compiles
def test_sim_arm_without_matplotlib_says_so_first_and_writes_npz_and_csv(paper_model, tmp_path,
                                                                          capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    common = ["--t-final", "0.05", "--peaks", "0.5,0.1", "--build-dir", str(BUILD_DIR)]
    assert main([*common, "--switch", "0.01,0.02,0.01,0.02", "--out", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.csv", "result.npz"]
    captured = capsys.readouterr()
    assert captured.err == f"sim-arm: figures skipped: {NO_MATPLOTLIB}\n"
    assert f"wrote {tmp_path / 'result.npz'}, {tmp_path / 'result.csv'}\n" in captured.out
    assert main([*common, "--switch", "0.01,0.02", "--out", str(tmp_path / "bad")]) == 2
    assert capsys.readouterr().err.startswith(f"sim-arm: figures skipped: {NO_MATPLOTLIB}\n"
                                              "sim-arm: error: --switch")  # told before simulating


@pytest.mark.compiles
def test_sim_arm_takes_a_torque_table(paper_model, tmp_path):
    table = tmp_path / "torque.csv"
    table.write_text("# ramp on joint 1\nt [s],tau1 [N m],tau2 [N m]\n0,0,0.05\n0.05,0.2,0.05\n")
    status = main(["--torque-table", str(table), "--t-final", "0.05", "--out", str(tmp_path / "o"),
                   "--build-dir", str(BUILD_DIR)])
    assert status == 0
    result = SimulationResult.load_npz(tmp_path / "o" / "result.npz")
    np.testing.assert_allclose(result.tau[:, 0], 4.0 * result.t, atol=1e-15)
    np.testing.assert_allclose(result.tau[:, 1], 0.05)


def test_torque_table_errors_name_the_line(tmp_path):
    table = tmp_path / "bad.csv"
    table.write_text("t,tau1,tau2\n0,1,2\n0.1,1\n")
    with pytest.raises(ValueError, match=r"bad.csv: data line 3 has 2 fields, expected 3"):
        read_torque_table(table, 2)


def test_torque_table_without_a_header_keeps_its_first_row(tmp_path):
    rows = "0,0.5,0.1\n0.1,-0.5,-0.1\n"
    (tmp_path / "bare.csv").write_text("# no header\n" + rows)
    (tmp_path / "named.csv").write_text("t [s],tau1 [N m],tau2 [N m]\n" + rows)
    for name in ("bare.csv", "named.csv"):
        table = read_torque_table(tmp_path / name, 2, "zoh")
        np.testing.assert_array_equal(table.times, [0.0, 0.1])
        np.testing.assert_array_equal(table.values, [[0.5, 0.1], [-0.5, -0.1]])


@pytest.mark.parametrize("text, message", [
    ("t,0.5,0.1\n0.1,-0.5,-0.1\n", r"line 1 mixes names and numbers \('t,0.5,0.1'\): the first line is "
                                   r"either a header of names or a data row of numbers"),
    ("0,0.5,O.1\n0.1,-0.5,-0.1\n", r"line 1 mixes names and numbers"),
    ("t,tau1\n0,0.5,0.1\n", r"the header \(line 1\) has 2 fields, expected 3"),
    ("t,tau1,tau2\n", r"no torque rows"),
    ("t,tau1,tau2\n0,0.5,0.1\n0.1,x,0\n", r"data line 3 is not numeric: '0.1,x,0'"),
    ("# file\nt,tau1,tau2\n0,0.5,0.1\n0.2,0,0\n\n0.1,-0.5,-0.1\n",       # named no file or line before
     r"t.csv: data line 6: t = 0.1 s does not follow t = 0.2 s \(line 4\); the times must be strictly increasing"),
])
def test_torque_table_first_line_is_a_header_or_data_never_dropped(tmp_path, text, message):
    (tmp_path / "t.csv").write_text(text)
    with pytest.raises(ValueError, match=message):
        read_torque_table(tmp_path / "t.csv", 2)


def test_sim_arm_rejects_bad_options(tmp_path, capsys):
    for option in (["--links", "2"], ["--rotary-inertia", "paper"]):
        with pytest.raises(SystemExit):
            main(["--robot", "arm.toml", *option])
        assert ("--robot excludes --links, --modes and --rotary-inertia: the description gives them"
                in capsys.readouterr().err)
    with pytest.raises(SystemExit):
        main(["paper", "--peaks", "0.5,0.1"])
    assert "paper: the experiment fixes the torques" in capsys.readouterr().err
    for command in (["--peaks", "0.5,0.1", "--switch", "0.1,0.2,0.1,0.2"], ["paper"]):
        with pytest.raises(SystemExit):
            main([*command, "--interpolation", "zoh"])
        assert "sim-arm: error: --interpolation applies only to --torque-table" in capsys.readouterr().err


@pytest.mark.compiles
def test_sim_arm_reports_a_wrong_number_of_switch_times(paper_model, tmp_path, capsys):
    status = main(["--peaks", "0.5,0.1", "--switch", "0.3,0.6", "--out", str(tmp_path),
                   "--build-dir", str(BUILD_DIR)])
    assert status == 2
    assert "--switch: expected 4 numbers for this arm, got 2" in capsys.readouterr().err


def test_sim_arm_runs_the_compiled_integrator(tmp_path, capsys):
    """``--integrator compiled`` gives the same samples as scipy to the integration tolerance."""
    common = ["run", "--peaks", "0.5,0.1", "--switch", "0.03,0.06,0.04,0.08", "--t-final", "0.1",
              "--rtol", "1e-10", "--build-dir", str(BUILD_DIR)]
    assert main([*common, "--out", str(tmp_path / "scipy")]) == 0
    assert main([*common, "--integrator", "compiled", "--out", str(tmp_path / "compiled")]) == 0
    scipy_run = SimulationResult.load_npz(tmp_path / "scipy" / "result.npz")
    compiled_run = SimulationResult.load_npz(tmp_path / "compiled" / "result.npz")
    np.testing.assert_allclose(compiled_run.x, scipy_run.x, atol=1e-7 * np.abs(scipy_run.x).max())
    for method in ("dop853", "DOP853"):
        out = tmp_path / method
        assert main([*common, "--integrator", "compiled", "--method", method, "--out", str(out)]) == 0
        same = SimulationResult.load_npz(out / "result.npz")
        np.testing.assert_array_equal(same.x, compiled_run.x)
    assert main([*common, "--integrator", "compiled", "--method", "rk4", "--h", "1e-5", "--rtol", "1e-8",
                 "--out", str(tmp_path / "bad")]) == 2
    assert "rtol does not apply to RK4 in the compiled integrator" in capsys.readouterr().err
    assert main([*common, "--integrator", "compiled", "--method", "Radau", "--out", str(tmp_path / "bad")]) == 2
    assert ("method 'Radau' is implicit and not available in the compiled integrator; choose one of RK45 "
            "(dopri5), DOP853, RK4") in capsys.readouterr().err
