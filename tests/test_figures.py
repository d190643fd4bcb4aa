"""The figures and the animation (flexarm.plots, flexarm.animation) and the sim-arm commands that
write them: which files, what each panel holds, where the statistics sit."""
from __future__ import annotations

import shutil
import sys

import numpy as np
import pytest

import flexarm
from flexarm import sim_cli
from flexarm.animation import animate
from flexarm.linear import linear_model, modal_analysis
from flexarm.plots import (FIGURES, bode_figure, extra_figures, mode_shape_figure, response_figure,
                           save_figures)

from conftest import BUILD_DIR

pytest.importorskip("matplotlib")
pytestmark = pytest.mark.compiles


@pytest.fixture(scope="module")
def spatial_run(request):
    """A 0.1 s run of the spatial one-link arm (all four families) at 2 kHz, and its 200 Hz samples."""
    built_model = request.getfixturevalue("built_model")
    model = built_model(request.getfixturevalue("flexible_1link"))
    dense = flexarm.simulate(model, flexarm.constant_torque([0.05]), 0.1, output_rate=2000.0)
    return model, dense, dense.every(10)


def test_a_spatial_run_gets_a_figure_per_active_family_and_its_tip_path(spatial_run, tmp_path):
    model, dense, samples = spatial_run
    assert extra_figures(dense) == ["tip_deflection_z", "tip_twist", "tip_elongation", "tip_path"]
    written = save_figures(dense, tmp_path, samples=samples, formats=("png", "pdf", "svg"))
    names = [*FIGURES, *extra_figures(dense)]
    assert written == [tmp_path / f"{n}.{e}" for n in names for e in ("png", "pdf", "svg")]
    assert all(path.stat().st_size > 1000 for path in written)
    assert (tmp_path / "tip_path.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "tip_path.pdf").read_bytes()[:4] == b"%PDF"
    assert b"<svg" in (tmp_path / "tip_path.svg").read_bytes()[:500]


def test_the_curve_is_the_dense_output_with_the_samples_marked_and_the_statistics_outside(spatial_run):
    model, dense, samples = spatial_run
    fig = response_figure(dense, "hub_velocity", samples=samples)
    ax = fig.axes[0]
    curve, dots = ax.lines[0], ax.lines[1]
    np.testing.assert_array_equal(curve.get_xdata(), dense.t)
    np.testing.assert_array_equal(dots.get_xdata(), samples.t)
    np.testing.assert_allclose(dots.get_ydata(), np.degrees(samples.qd[:, 0]))
    legend = ax.get_legend()
    assert legend.get_title().get_text().startswith(f"mean {np.mean(np.degrees(samples.qd[:, 0])):.4g}")
    assert "(200 Hz samples)" in legend.get_title().get_text()
    assert [t.get_text() for t in legend.get_texts()] == ["model, 2 kHz", "samples, 200 Hz"]
    fig.canvas.draw()
    assert legend.get_window_extent().x0 >= ax.get_window_extent().x1   # beside the data, not on it


def test_bad_figure_formats_are_named(spatial_run, tmp_path):
    with pytest.raises(ValueError, match=r"figure formats must be among png, pdf, svg, got \['jpg'\]"):
        save_figures(spatial_run[1], tmp_path, formats=("jpg",))


def test_the_animation_is_a_gif_of_the_deformed_arm(spatial_run, tmp_path):
    from PIL import Image
    model, dense, _ = spatial_run
    path = animate(model, dense, tmp_path / "arm.gif", exaggeration=20.0, fps=50)
    with Image.open(path) as image:
        assert image.n_frames == 6          # t = 0, 0.02, ..., 0.1 s at 50 frames per second
        assert image.info["duration"] == 20   # ms per frame


def test_the_animation_formats_are_named(spatial_run, tmp_path):
    model, dense, _ = spatial_run
    with pytest.raises(ValueError, match=r"arm\.avi: the animation is written as \.gif or \.mp4, not '\.avi'"):
        animate(model, dense, tmp_path / "arm.avi")


def test_without_any_ffmpeg_an_mp4_is_refused_with_the_way_to_get_one(spatial_run, tmp_path, monkeypatch):
    model, dense, _ = spatial_run
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)    # import fails, as when not installed
    with pytest.raises(ValueError, match=r"arm\.mp4: MP4 needs an ffmpeg program: none is on the PATH and "
                                         r"imageio-ffmpeg is not installed \(pip install 'flexarm\[video\]'"):
        animate(model, dense, tmp_path / "arm.mp4")
    assert not (tmp_path / "arm.mp4").exists()


def test_the_animation_is_an_mp4_with_the_video_extras_ffmpeg(spatial_run, tmp_path, monkeypatch):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="the video extra (part of the test extra)")
    model, dense, _ = spatial_run
    monkeypatch.setattr(shutil, "which", lambda name: None)    # the bundled program, not one on the PATH
    path = animate(model, dense, tmp_path / "arm.mp4", exaggeration=20.0, fps=50)
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert frames == 6                  # t = 0, 0.02, ..., 0.1 s at 50 frames per second, as the GIF
    assert seconds == pytest.approx(0.12, abs=0.021)   # 6 frames of 20 ms (container rounding)


def test_bode_and_mode_shape_figures_show_the_linear_model(built_model):
    from test_linear import hanging_pendulum
    model = built_model(hanging_pendulum())
    x = model.equilibrium(np.array([0.3]))
    modes = modal_analysis(model, x, tau=np.array([0.3]))
    fig = bode_figure(linear_model(model, x, tau=np.array([0.3])), np.geomspace(0.1, 100, 300))
    assert [ax.get_title() for ax in fig.axes[:2]] == ["tau1 -> q1", "tau1 -> d1_y"]
    shapes = mode_shape_figure(model, x, modes)
    assert len(shapes.axes) == len(modes.frequencies)
    assert shapes.axes[0].get_title().startswith(f"mode 1: {modes.frequencies[0]:.4g} Hz")


def test_sim_arm_writes_dense_figures_and_the_animation(tmp_path, capsys):
    out = tmp_path / "run"
    assert sim_cli.main(["run", "--links", "1", "--modes", "1", "--peaks", "0.2", "--switch", "0.05,0.1",
                         "--t-final", "0.2", "--plot-rate", "2000", "--format", "png,svg", "--animate",
                         "--out", str(out), "--build-dir", str(BUILD_DIR)]) == 0
    written = capsys.readouterr().out
    assert f"{out / 'hub_velocity.svg'}" in written and f"{out / 'arm.gif'}" in written
    result = flexarm.SimulationResult.load_npz(out / "result.npz")
    assert len(result.t) == 41   # the 200 Hz samples; the figures drew 2 kHz


def test_sim_arm_modes_prints_the_frequencies_and_writes_the_figures(tmp_path, capsys):
    out = tmp_path / "modes"
    assert sim_cli.main(["modes", "--links", "1", "--modes", "2", "--out", str(out),
                         "--build-dir", str(BUILD_DIR)]) == 0
    text = capsys.readouterr().out
    assert "| mode | free: f [Hz] | free: zeta | locked: f [Hz] | locked: zeta |" in text
    assert all((out / f"{name}.png").exists() for name in ("bode", "modes", "modes_locked"))


def test_the_plot_rate_must_be_a_multiple_of_the_rate(capsys):
    assert sim_cli.main(["run", "--links", "1", "--modes", "1", "--peaks", "0.2", "--switch", "0.05,0.1",
                         "--plot-rate", "1000", "--rate", "300", "--build-dir", str(BUILD_DIR)]) == 2
    assert "--plot-rate 1000 Hz must be a whole multiple of the output rate 300 Hz" in capsys.readouterr().err
