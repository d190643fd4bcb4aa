"""An animation of the deformed arm along a simulation result (GIF, or MP4 with an ffmpeg program).

In: a model, a :class:`~flexarm.results.SimulationResult` of it, an output path. Out: the file,
written with matplotlib's writers (``PillowWriter`` for ``.gif``, ``FFMpegWriter`` for ``.mp4``).
MP4 needs an ffmpeg program: the one on the PATH, else the one the ``video`` extra's imageio-ffmpeg
wheel bundles; without either, an error that says how to get one. Each frame draws every link's
deformed centre line (:mod:`flexarm.drawing`) with its deflections exaggerated by a stated factor,
the undeformed links (the same joint angles) in grey and the time. Frames are taken at ``fps`` per
second of simulated time divided by ``slow_motion``, each from the nearest sample of the result (give
a result sampled at least that often: dense output).
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from .drawing import ArmGeometry
from .plots import require_matplotlib
from .progress import Progress

WRITERS = {".gif": "PillowWriter", ".mp4": "FFMpegWriter"}   # classes of matplotlib.animation


def animate(model, result, path, *, exaggeration=None, fps=25, slow_motion=1.0, progress=None) -> Path:
    """Write the animation of ``result`` to ``path`` (``.gif`` or ``.mp4``); returns the path.

    Parameters
    ----------
    model : Model
        The model the result is of (its shapes draw the links).
    result : SimulationResult
    path : path
    exaggeration : float, optional
        Factor on every modal coordinate; default: the largest deflection of the run drawn as 20 %
        of the arm's reach, rounded to 1, 2 or 5 times a power of ten. Stated in the title.
    fps : float
        Frames per second of the file.
    slow_motion : float
        Seconds of the file per second of simulated time (>= 1 slows the motion down).
    progress : bool, optional
        A progress line on stderr (default: when it is a terminal).
    """
    path = Path(path)
    writer_name = WRITERS.get(path.suffix.lower())
    if writer_name is None:
        raise ValueError(f"{path}: the animation is written as .gif or .mp4, not {path.suffix!r}")
    ffmpeg = ffmpeg_program(path) if writer_name == "FFMpegWriter" else None
    if not (fps > 0 and slow_motion > 0):
        raise ValueError(f"fps and slow_motion must be positive, got {fps!r} and {slow_motion!r}")
    import matplotlib
    from matplotlib import animation

    geometry = ArmGeometry(model)
    factor = exaggeration if exaggeration is not None else auto_exaggeration(model, geometry, result)
    frames = _frame_indices(result.t, fps / slow_motion)
    fig, ax, lines = _stage(model, geometry, result, factor)
    plt = _pyplot()
    with matplotlib.rc_context({"animation.ffmpeg_path": ffmpeg} if ffmpeg else {}):
        writer = getattr(animation, writer_name)(fps=fps)
        with Progress(f"animation {path.name}", enabled=progress) as bar, writer.saving(fig, str(path), dpi=100):
            for n, k in enumerate(frames):
                _draw(geometry, result, k, factor, lines)
                writer.grab_frame()
                bar.update(f"frame {n + 1}/{len(frames)}")
    plt.close(fig)
    return path


def ffmpeg_program(path=None) -> str:
    """The ffmpeg that writes MP4: the PATH's, else imageio-ffmpeg's bundled binary (``flexarm[video]``).

    Raises ValueError, naming ``path`` when given, when there is neither.
    """
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg
    except ImportError:
        where = f"{path}: " if path is not None else ""
        raise ValueError(f"{where}MP4 needs an ffmpeg program: none is on the PATH and imageio-ffmpeg is not "
                         "installed (pip install 'flexarm[video]' bundles one); or write a .gif") from None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as error:   # a wheel without its binary, or one for another platform
        raise ValueError(f"MP4 needs an ffmpeg program: imageio-ffmpeg has none here ({error})") from error


def auto_exaggeration(model, geometry, result) -> float:
    """The default factor of :func:`animate`: largest deflection -> 20 % of the reach, 1-2-5 rounded."""
    reach = sum(link.length for link in model.robot.links)
    largest = 0.0
    for k in np.linspace(0, len(result.t) - 1, min(len(result.t), 200)).astype(int):
        x = result.x[k]
        bent, straight = geometry.links(x), geometry.links(_rigid(model, x))
        largest = max(largest, max(np.abs(b - s).max() for b, s in zip(bent, straight)))
    if largest == 0.0:
        return 1.0
    raw = 0.2 * reach / largest
    power = 10.0 ** np.floor(np.log10(raw))
    return float(max(step for step in (1.0, 2.0, 5.0) if step * power <= raw) * power) if raw >= 1 else 1.0


def _pyplot():
    require_matplotlib()
    import matplotlib.pyplot as plt
    return plt


def _rigid(model, x):
    """x with every modal coordinate zero: the undeformed arm at the same joint angles."""
    rigid = np.zeros_like(x)
    rigid[list(model.joint_indices)] = x[list(model.joint_indices)]
    return rigid


def _frame_indices(t, frame_rate):
    """Indices of the samples nearest to the frame times 0, 1/frame_rate, ... up to t[-1]."""
    times = np.arange(t[0], t[-1] + 0.5 / frame_rate, 1.0 / frame_rate)
    return np.unique(np.clip(np.searchsorted(t, times), 0, len(t) - 1))


def _stage(model, geometry, result, factor):
    """The figure, its axes (2-D for a planar arm, else 3-D) and the line artists to update."""
    plt = _pyplot()
    every = np.linspace(0, len(result.t) - 1, min(len(result.t), 100)).astype(int)
    points = np.vstack([np.vstack(geometry.links(result.x[k], factor)) for k in every] + [np.zeros((1, 3))])
    spatial = np.ptp(points[:, 2]) > 1e-9 or any(j.alpha for j in model.robot.joints)
    fig = plt.figure(figsize=(5.6, 5.0), layout="constrained")
    ax = fig.add_subplot(**({"projection": "3d"} if spatial else {}))
    low, high = points.min(axis=0), points.max(axis=0)
    pad = 0.08 * (high - low).max()
    dims = 3 if spatial else 2
    ax.set(xlim=(low[0] - pad, high[0] + pad), ylim=(low[1] - pad, high[1] + pad), xlabel="x [m]", ylabel="y [m]")
    if spatial:
        ax.set(zlim=(low[2] - pad, high[2] + pad), zlabel="z [m]")
    else:
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    ax.set_title(f"{model.robot.name}: deflections x {factor:g}", fontsize=10)
    rigid = [ax.plot(*np.zeros((dims, 2)), color="0.75", linewidth=2.5)[0] for _ in range(model.n_links)]
    bent = [ax.plot(*np.zeros((dims, 2)), color=f"C{i}", linewidth=2.0)[0] for i in range(model.n_links)]
    clock = ax.text2D(0.02, 0.95, "", transform=ax.transAxes) if spatial else \
        ax.text(0.02, 0.95, "", transform=ax.transAxes)
    return fig, ax, (rigid, bent, clock, dims)


def _draw(geometry, result, k, factor, lines):
    rigid, bent, clock, dims = lines
    x = result.x[k]
    for artist, points in zip(rigid, geometry.links(_rigid(geometry.model, x))):
        _set(artist, points, dims)
    for artist, points in zip(bent, geometry.links(x, factor)):
        _set(artist, points, dims)
    clock.set_text(f"t = {result.t[k]:.3f} s")


def _set(artist, points, dims):
    artist.set_data(points[:, 0], points[:, 1])
    if dims == 3:
        artist.set_3d_properties(points[:, 2])
