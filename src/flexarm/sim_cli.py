"""Command line: ``sim-arm`` simulates a built arm and writes its result and figures.

``sim-arm --links 2 --modes 3 --torque bang-bang --peaks 0.5,0.1 --switch 0.45,0.9,0.45,0.9``
builds (or loads from the cache) an arm of :mod:`flexarm.arms`, or ``--robot FILE.toml`` a described
one, drives it from rest by bang–bang torques or by ``--torque-table FILE.csv``, and writes
``result.npz``, ``result.csv`` and the PNG figures of :mod:`flexarm.plots` to ``--out`` (without
matplotlib it says so first and writes no figures); it prints the mean and standard deviation of
every response; ``--prescribe JOINT=PROFILE`` makes joints follow a built-in profile of
:mod:`flexarm.prescribed` (:func:`prescription`). ``sim-arm paper`` runs the paper's experiment
(:mod:`flexarm.experiment`) with the fitted switch times (``--refit`` fits them again) and prints
the Table 3 comparison; its arm has the paper's rotary-inertia convention
(:data:`flexarm.experiment.ROTARY_INERTIA`) unless ``--rotary-inertia`` says otherwise.
``sim-arm move --to 30,30 --duration 1 --kp 10,2.5 --kd 2,0.5`` closes a PD
loop on the joint angles (``--pd-on motor``: the motor angles of elastic joints; :mod:`flexarm.control`)
along a quintic rest-to-rest move and prints each joint's final error and settling time and each tip's
residual vibration. ``--drive SPEC`` sets drive fields of the joints (:func:`flexarm.cli.with_drive_options`).
``sim-arm sweep SPEC.toml``
runs the parameter sweep or Monte Carlo study the file describes (:mod:`flexarm.sweep_spec`) on a
LocalCluster, ``--scheduler tcp://...`` or ``--scheduler threads``, writes its chunks to ``--out`` (a
rerun with the same ``--out`` resumes) and prints a summary of every output.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from . import control, experiment
from .arms import default_arm
from .cli import add_drive_option, with_drive_options
from .compile import CompilerError
from .plots import MatplotlibMissing, require_matplotlib, save_figures
from .robot import ROTARY_INERTIA, load_robot
from .integration import METHODS, SimulationError
from .kinematics import KINEMATIC_OUTPUTS, Accelerometer, SampleOutputs, with_kinematics
from .sensors import GaugeSet
from .simulate import simulate
from .prescribed import quintic_move, spin_up
from .torques import INTERPOLATIONS, TorqueTable, bang_bang, constant_torque


PLOT_RATE = 5000.0
"""Default rate of the figures' curves [Hz]: dense output, fine beside the arm's 35-477 Hz."""


def _parser():
    parser = argparse.ArgumentParser(
        prog="sim-arm",
        description="Simulate a flexible-link robot arm; write NPZ, CSV and PNG figures.")
    parser.add_argument("command", nargs="?", choices=("run", "paper", "move", "modes", "sweep"), default="run",
                        help="'run' (default): simulate the given torques; 'paper': the paper's "
                             "experiment and its Table 3 comparison; 'move': a PD-controlled "
                             "rest-to-rest move; 'modes': the natural modes and frequency responses "
                             "of the arm at rest (--from: joint angles), with Bode and mode-shape figures; "
                             "'sweep SPEC.toml': a parameter sweep")
    parser.add_argument("spec", nargs="?", type=Path, metavar="SPEC.toml",
                        help="sweep: the sweep specification (README, 'Sweeps and Monte Carlo')")
    parser.add_argument("--scheduler", help="sweep: a Dask scheduler address tcp://host:port, or "
                                            "'threads' (default: a LocalCluster of --workers processes)")
    parser.add_argument("--workers", type=int, help="sweep: processes of the LocalCluster, or threads "
                                                    "(default: the number of cores)")
    parser.add_argument("--paper", action="store_true", help="same as the command 'paper'")
    parser.add_argument("--refit", action="store_true",
                        help="paper: fit the switch times again instead of using the stored ones")
    parser.add_argument("--fit-damping", choices=("kelvin_voigt", "damping_ratio", "air_damping"),
                        help="paper: fit this damping (one value, both links) to the hub-velocity rows of "
                             "Table 3 and report what the other rows then predict")
    parser.add_argument("--robot", type=Path,
                        help="robot description (TOML); excludes --links, --modes and --rotary-inertia")
    add_drive_option(parser)
    parser.add_argument("--links", type=int, help="number of links of the default arm (default 2)")
    parser.add_argument("--modes", type=int, help="modes per link of the default arm (default 3)")
    parser.add_argument("--rotary-inertia", choices=ROTARY_INERTIA,
                        help="rotary-inertia convention of the default arm (default: run 'absolute', "
                             f"paper {experiment.ROTARY_INERTIA!r}, the paper's own)")
    parser.add_argument("--torque", choices=("bang-bang",),
                        help="torque profile (default bang-bang)")
    parser.add_argument("--peaks",
                        help="bang-bang: comma-separated peak torque of each joint [N m]")
    parser.add_argument("--switch",
                        help="bang-bang: comma-separated t_acc_end,t_dec_end of each joint [s]")
    parser.add_argument("--smoothing", type=float,
                        help="bang-bang: ramp duration [s] (default 0, sharp switches)")
    parser.add_argument("--torque-table", type=Path, metavar="FILE.csv",
                        help="CSV of torques: rows t [s], tau1 ... taun [N m], after an optional "
                             "header row of names")
    parser.add_argument("--prescribe", action="append", metavar="JOINT=PROFILE",
                        help="run: joint JOINT follows a built-in profile instead of its torque, "
                             "'spin_up:OMEGA,RAMP' [rad/s, s] or 'quintic:FROM,TO,DURATION[,START]' [deg, s]; "
                             "repeatable; its torque column is then the torque the motion needs (no torque "
                             "options: the free joints get none)")
    parser.add_argument("--interpolation", choices=INTERPOLATIONS,
                        help="torque table interpolation (default linear)")
    parser.add_argument("--to", help="move: comma-separated target angle of each joint [deg]")
    parser.add_argument("--from", dest="start", help="move: comma-separated start angles [deg] (default 0)")
    parser.add_argument("--duration", type=float, help="move: duration of the quintic move [s] (default 1)")
    parser.add_argument("--kp", help="move: comma-separated PD stiffness of each joint [N m/rad]")
    parser.add_argument("--kd", help="move: comma-separated PD damping of each joint [N m s/rad]")
    parser.add_argument("--feedforward", choices=[f.replace("_", "-") for f in control.FEEDFORWARDS],
                        help="move: feed-forward of the rigid arm along the move (default none)")
    parser.add_argument("--pd-on", choices=control.PD_ANGLES,
                        help="move: the angles the PD measures: joint angles, or the motor angles of "
                             "elastic joints (default joint)")
    parser.add_argument("--tau-max", help="move: comma-separated torque limit of each joint [N m] "
                                          "(default none)")
    parser.add_argument("--band", type=float,
                        help="move: the settling band |q - q_target| [deg] (default 0.05)")
    parser.add_argument("--t-final", type=float, help="end time [s] (default 1.2; move: duration + 2)")
    parser.add_argument("--integrator", choices=("scipy", "compiled"), default="scipy",
                        help="run, move: scipy's solvers driving the compiled model (default), or the "
                             "compiled integrator looping in C (tabulated torques or the controller)")
    parser.add_argument("--method", metavar="METHOD",
                        help="integration method, any case: " + ", ".join(m.label() for m in METHODS.values())
                             + " (default DOP853; Radau, BDF and LSODA: scipy only; RK4: compiled only)")
    parser.add_argument("--h", type=float, help="the fixed step of --method RK4 [s]")
    parser.add_argument("--rtol", type=float,
                        help="relative tolerance (default 1e-8; not for RK4)")
    parser.add_argument("--rate", type=float, help="output rate [Hz] (default 200)")
    parser.add_argument("--plot-rate", type=float,
                        help="rate of the figures' curves [Hz], a multiple of --rate (default 5000): dense "
                             "output, with the --rate samples of the statistics marked")
    parser.add_argument("--format", default="png",
                        help="comma-separated figure formats among png, pdf, svg (default png)")
    parser.add_argument("--animate", action="store_true",
                        help="also write an animation of the deformed arm, arm.gif (see --animation)")
    parser.add_argument("--animation", type=Path, metavar="FILE",
                        help="the animation's file, .gif or .mp4 (MP4 needs ffmpeg, or the video "
                             "extra); implies --animate")
    parser.add_argument("--exaggeration", type=float,
                        help="factor on the deflections in the animation (default: automatic, stated)")
    parser.add_argument("--kinematics", metavar="OUTPUTS",
                        help="run, move, paper: comma-separated extra columns of result.csv and result.npz "
                             "among pose, velocity, acceleration, angular-acceleration (every tip frame's "
                             "pose and velocity, the tip accelerometers, the tip frames' angular "
                             "accelerations; README 'Kinematics and accelerometers')")
    parser.add_argument("--accelerometer", action="append", metavar="LINK,ETA[,Y,Z]",
                        help="run, move, paper: an accelerometer (and gyroscope) on link LINK at ETA [m] "
                             "along it, optionally offset by Y, Z [m] in the section: columns acc<k>_...; "
                             "repeat for more")
    parser.add_argument("--gauges", action="append", metavar="LINK,FAMILY,FIBRE,ETA[;ETA...]",
                        help="run, move, paper: strain gauges on link LINK reading family y, z, torsion "
                             "or axial at fibre distance FIBRE [m] (- for axial) at the ETAs [m]: "
                             "columns eps<link><family>_<k>; repeat for more sets")
    parser.add_argument("--out", type=Path, help="output directory (default out/sim, or out/paper)")
    parser.add_argument("--build-dir", type=Path, default=Path("build"),
                        help="where models are built and cached (default ./build)")
    return parser


def main(argv=None):
    """Run ``sim-arm``; the exit status (0, or 2 on an error, which is printed)."""
    parser = _parser()
    args = parser.parse_args(argv)
    paper = args.paper or args.command == "paper"
    problem = _conflicts(args, paper)
    if problem:
        parser.error(problem)
    figures = _can_plot()
    command = {"move": _move, "modes": _modes, "sweep": _sweep}.get(args.command, _paper if paper else _run)
    try:
        return command(args, figures)
    except (ValueError, OSError, SimulationError, CompilerError, ImportError) as error:
        print(f"sim-arm: error: {error}", file=sys.stderr)
        return 2


_MOVE_OPTIONS = ("to", "start", "duration", "kp", "kd", "feedforward", "pd_on", "tau_max", "band")
_TORQUE_OPTIONS = ("torque", "peaks", "switch", "smoothing", "torque_table", "interpolation")


def _conflicts(args, paper):
    """The first contradiction among the options, or None."""
    if args.command == "sweep":
        return _sweep_conflicts(args, paper)
    if args.spec is not None or args.scheduler is not None or args.workers is not None:
        return "SPEC.toml, --scheduler and --workers apply only to 'sim-arm sweep'"
    if args.prescribe is not None and (paper or args.command != "run"):
        return "--prescribe applies only to 'sim-arm run'"
    if args.robot is not None and any(v is not None for v in (args.links, args.modes, args.rotary_inertia)):
        return "--robot excludes --links, --modes and --rotary-inertia: the description gives them"
    move = args.command == "move"
    if move and paper:
        return "move and --paper exclude each other"
    if args.command == "modes" and (any(getattr(args, name) is not None for name in _TORQUE_OPTIONS)
                                    or any(getattr(args, name) is not None for name in _MOVE_OPTIONS if name != "start")
                                    or args.animate or args.animation is not None):
        return ("modes: the linear analysis takes the joint angles (--from) and no torque, move or "
                "animation options")
    if args.command == "modes":
        given = args.kinematics is not None or args.accelerometer or args.gauges
        return "modes: --kinematics, --accelerometer and --gauges apply to run, move and paper" if given else None
    unknown = [name for name in _kinematic_outputs(args) if name not in KINEMATIC_OUTPUTS]
    if unknown:
        choices = ", ".join(k.replace("_", "-") for k in KINEMATIC_OUTPUTS)
        return f"--kinematics: unknown outputs {', '.join(unknown)}; choose from {choices}"
    if not move and any(getattr(args, name) is not None for name in _MOVE_OPTIONS):
        return ("--to, --from, --duration, --kp, --kd, --feedforward, --pd-on, --tau-max and --band "
                "apply only to 'sim-arm move'")
    if move and any(getattr(args, name) is not None for name in _TORQUE_OPTIONS):
        return ("move: the controller sets the torques; --torque, --peaks, --switch, --smoothing, "
                "--torque-table and --interpolation do not apply")
    if move and (args.to is None or args.kp is None or args.kd is None):
        return "move needs --to (the target angles), --kp and --kd (the PD gains of each joint)"
    fixed = (args.torque, args.peaks, args.switch, args.smoothing, args.torque_table, args.t_final,
             args.rate)
    if paper and any(v is not None for v in fixed):
        return ("paper: the experiment fixes the torques, the window and the rate; "
                "--torque, --peaks, --switch, --smoothing, --torque-table, --t-final and --rate "
                "do not apply")
    if paper and args.drive:
        return ("paper: the experiment is the paper's arm with ideal joints; --drive applies to "
                "'sim-arm run' and 'sim-arm move'")
    if args.refit and not paper:
        return "--refit applies only to 'sim-arm paper'"
    if args.fit_damping and not paper:
        return "--fit-damping applies only to 'sim-arm paper'"
    if paper and args.h is not None:
        return "paper: the experiment runs with an adaptive method; --h applies to 'sim-arm run'"
    if paper and args.integrator != "scipy":
        return "paper: the experiment runs with scipy's solvers; --integrator applies to 'sim-arm run'"
    if args.torque_table is not None and (args.torque or args.peaks or args.switch
                                          or args.smoothing is not None):
        return "--torque-table excludes --torque, --peaks, --switch and --smoothing"
    if args.interpolation is not None and args.torque_table is None:
        return "--interpolation applies only to --torque-table"
    return None


_SWEEP_OPTIONS = ("out", "build_dir", "scheduler", "workers", "spec", "command", "integrator")


def _sweep_conflicts(args, paper):
    """What 'sim-arm sweep' cannot take: its specification file gives the robot, torques and options."""
    if args.spec is None:
        return "sweep needs the specification file: sim-arm sweep SPEC.toml"
    parser = _parser()
    given = [name for name, value in vars(args).items() if name not in _SWEEP_OPTIONS
             and value != parser.get_default(name)]
    if given or paper or args.integrator != "scipy":
        return (f"sweep: the specification file gives the robot, the torques and the options; "
                f"{', '.join('--' + name.replace('_', '-') for name in given) or '--paper/--integrator'} "
                f"do not apply")
    return None


def _sweep(args, figures):
    """``sim-arm sweep SPEC.toml``: run the sweep, print a summary of its outputs."""
    from .sweep import sweep
    from .sweep_spec import read_spec

    arguments = read_spec(args.spec)
    out = args.out or Path("out/sweep")
    start = time.perf_counter()
    table = sweep(**arguments, scheduler=args.scheduler, workers=args.workers, out=out,
                  build_dir=args.build_dir, progress=lambda line: print(line, file=sys.stderr))
    elapsed = time.perf_counter() - start
    failed = int(table["error"].notna().sum())
    print(f"{len(table)} runs in {elapsed:.1f} s, {failed} failed; chunks in {out}\n")
    print(_sweep_summary(table))
    return 0


def _sweep_summary(table):
    """Markdown table: mean, std, min and max of every scalar output over the runs that succeeded."""
    scalar = [name for name in table.columns if name not in ("run", "chunk", "error")
              and not name.startswith("traj_") and table[name].dtype.kind == "f"]
    ok = table[table["error"].isna()]
    lines = ["| column | mean | std | min | max |", "|---|---:|---:|---:|---:|"]
    lines += [f"| {name} | {ok[name].mean():.6g} | {ok[name].std(ddof=0):.6g} | {ok[name].min():.6g} | "
              f"{ok[name].max():.6g} |" for name in scalar]
    return "\n".join(lines)


def _can_plot():
    """Whether matplotlib is there for the figures; if not, say so before anything runs."""
    try:
        require_matplotlib()
    except MatplotlibMissing as missing:
        print(f"sim-arm: figures skipped: {missing}", file=sys.stderr)
        return False
    return True


def _model(args, paper=False):
    """The built model of the selected robot; the default arm of the experiment (``paper``) in the
    experiment's rotary-inertia convention unless --rotary-inertia is given."""
    from .build import build

    if args.robot is not None:
        robot = load_robot(args.robot)
    else:
        convention = args.rotary_inertia or (experiment.ROTARY_INERTIA if paper else None)
        robot = default_arm(2 if args.links is None else args.links,
                            3 if args.modes is None else args.modes, rotary_inertia=convention)
    return build(with_drive_options(robot, args.drive), build_dir=args.build_dir)


def _run(args, figures):
    """``sim-arm run``: simulate, write the files, print the statistics."""
    model = _model(args)
    prescribed = prescription(args.prescribe or (), model.n_links)
    torque = _torque(args, model.n_links, bool(prescribed))
    rate, step = _rates(args, figures)
    dense = simulate(model, torque, 1.2 if args.t_final is None else args.t_final,
                     method=args.method, rtol=args.rtol, h=args.h, integrator=args.integrator,
                     output_rate=rate * step, prescribed=prescribed or None, outputs=_compiled_outputs(args))
    result = dense.every(step)
    written = _write(result, args.out or Path("out/sim"), figures, args, model, dense)
    print(_statistics_table(experiment.statistics(result)))
    print("\nwrote " + ", ".join(str(p) for p in written))
    return 0


def _move(args, figures):
    """``sim-arm move``: the PD-controlled move, its files, each joint's and tip's summary."""
    model = _model(args)
    controller, target = _controller(args, model)
    duration = 1.0 if args.duration is None else args.duration
    rate, step = _rates(args, figures)
    dense = simulate(model, controller, duration + 2.0 if args.t_final is None else args.t_final,
                     method=args.method, rtol=args.rtol, h=args.h, integrator=args.integrator,
                     output_rate=rate * step, outputs=_compiled_outputs(args))
    result = dense.every(step)
    written = _write(result, args.out or Path("out/move"), figures, args, model, dense)
    band = np.radians(0.05 if args.band is None else args.band)
    print(_move_table(result, target, duration, band))
    print("\nwrote " + ", ".join(str(p) for p in written))
    return 0


def _controller(args, model):
    """The PD controller of the move options, and the target angles [rad]."""
    n = model.n_links
    target = np.radians(_numbers(args.to, "--to", n))
    start = np.zeros(n) if args.start is None else np.radians(_numbers(args.start, "--from", n))
    reference = control.quintic(start, target, 1.0 if args.duration is None else args.duration)
    tau_max = None if args.tau_max is None else _numbers(args.tau_max, "--tau-max", n)
    feedforward = "none" if args.feedforward is None else args.feedforward.replace("-", "_")
    controller = control.pd(model, _numbers(args.kp, "--kp", n), _numbers(args.kd, "--kd", n), reference,
                            feedforward=feedforward, tau_max=tau_max, on=args.pd_on or "joint")
    return controller, target


def _move_table(result, target, duration, band):
    """Markdown table: each joint's final error, settling time and peak torque, and its link's largest
    tip deflection after the move."""
    error = result.q - target
    after = result.t >= duration
    tips = result.tip_deflection()
    lines = [f"| joint | final error [deg] | settling time [s] (within {np.degrees(band):.3g} deg) | "
             f"peak torque [N m] | tip deflection after the move, largest [mm] |", "|---|---:|---:|---:|---:|"]
    for j in range(result.n_links):
        settling = control.settling_time(result.t, error[:, j], band)
        residual = np.abs(tips[after, j]).max() * 1e3 if after.any() else np.nan
        lines.append(f"| {j + 1} | {np.degrees(error[-1, j]):.3g} | {settling:.3g} | "
                     f"{np.abs(result.tau[:, j]).max():.3g} | {residual:.3g} |")
    return "\n".join(lines)


def _paper(args, figures):
    """``sim-arm paper``: the paper's experiment, its files and the Table 3 comparison."""
    model = _model(args, paper=True)
    if model.n_links != 2:
        raise ValueError(f"paper: the experiment needs the two-link arm, the model has "
                         f"{model.n_links} links")
    switch_times = experiment.SWITCH_TIMES
    if args.refit:
        fit = experiment.fit_switch_times(model, method=args.method)
        switch_times = fit.switch_times
        residuals = ", ".join(f"{r:+.2e}" for r in fit.residuals)
        print(f"fitted switch times {_pairs(fit.switch_times)} s; residuals (ours - SIM) "
              f"{residuals} deg; {fit.evaluations} simulations\n")
    damping = None
    if args.fit_damping:
        damping = experiment.fit_damping(model, args.fit_damping, switch_times=switch_times, method=args.method)
        model = model.with_parameters(damping.robot)
        (low, high), = damping.intervals
        print(f"fitted {args.fit_damping} = {damping.values[0]:.6g} ({damping.confidence:.0%} interval "
              f"{low:.4g}..{high:.4g}); residuals (ours - SIM) "
              f"{', '.join(f'{r:+.3f}' for r in damping.residuals)} deg/s; {damping.evaluations} simulations\n")
    rate, step = _rates(args, figures)
    dense = experiment.run(model, switch_times, method=args.method,
                           rtol=experiment.RTOL if args.rtol is None else args.rtol, output_rate=rate * step)
    result = dense.every(step)
    stats = experiment.statistics(result)
    written = _write(result, args.out or Path("out/paper"), figures, args, model, dense,
                     experiment.panel_notes(stats))
    print(f"torques: peaks {experiment.PEAKS} N m, switch times {_pairs(switch_times)} s\n")
    print(experiment.comparison_table(stats, damping))
    print("\nVelocities also by differentiating the 200 Hz samples (as the paper did for EXP):\n")
    print(experiment.differentiated_table(stats, experiment.statistics(result, "differentiated")))
    print("\nwrote " + ", ".join(str(p) for p in written))
    return 0


def _rates(args, figures):
    """The output rate and the step from it to the figures' rate (1 without figures or animation)."""
    rate = experiment.RATE if args.rate is None else args.rate
    if not (figures or args.animate or args.animation):
        return rate, 1
    plot_rate = PLOT_RATE if args.plot_rate is None else args.plot_rate
    step = round(plot_rate / rate)
    if step < 1 or abs(step * rate - plot_rate) > 1e-9 * plot_rate:
        raise ValueError(f"--plot-rate {plot_rate:g} Hz must be a whole multiple of the output rate {rate:g} Hz")
    return rate, step


def _kinematic_outputs(args) -> list[str]:
    """The names of --kinematics (none when it is not given), with "_" for the "-" of the option."""
    return [] if args.kinematics is None else [name.strip().replace("-", "_") for name in args.kinematics.split(",")]


def _output_spec(args):
    """The SampleOutputs of --kinematics, --accelerometer and --gauges; None when none is given."""
    if args.kinematics is None and not args.accelerometer and not args.gauges:
        return None
    return SampleOutputs(kinematics=_kinematic_outputs(args),
                         accelerometers=[_accelerometer(text) for text in args.accelerometer or ()],
                         gauges=[_gauge_set(text) for text in args.gauges or ()])


def _compiled_outputs(args):
    """The outputs the compiled integrator writes with each sample (the scipy runs get theirs in
    :func:`_write`, at the written samples only); the options are checked either way, before the run."""
    spec = _output_spec(args)
    return spec if args.integrator == "compiled" else None


def _accelerometer(text):
    """An Accelerometer of ``LINK,ETA[,Y,Z]``."""
    fields = [f.strip() for f in text.split(",")]
    if len(fields) not in (2, 4):
        raise ValueError(f"--accelerometer {text!r}: expected LINK,ETA or LINK,ETA,Y,Z")
    try:
        link, numbers = int(fields[0]), [float(f) for f in fields[1:]]
    except ValueError:
        raise ValueError(f"--accelerometer {text!r}: LINK must be an integer, ETA, Y, Z numbers [m]") from None
    return Accelerometer(link, numbers[0], (0.0, *numbers[1:]) if len(numbers) == 3 else (0.0, 0.0, 0.0))


def _gauge_set(text):
    """A GaugeSet of ``LINK,FAMILY,FIBRE,ETA[;ETA...]`` (FIBRE ``-`` for axial gauges)."""
    fields = [f.strip() for f in text.split(",")]
    if len(fields) != 4:
        raise ValueError(f"--gauges {text!r}: expected LINK,FAMILY,FIBRE,ETA[;ETA...]")
    try:
        link, fibre = int(fields[0]), None if fields[2] == "-" else float(fields[2])
        positions = tuple(float(eta) for eta in fields[3].split(";"))
    except ValueError:
        raise ValueError(f"--gauges {text!r}: LINK must be an integer, FIBRE (or -) and the ETAs "
                         "numbers [m]") from None
    return GaugeSet(link, fields[1], positions, fibre=fibre)


def _write(result, directory, figures, args, model, dense, notes=None):
    """Save `result` as NPZ and CSV, and if `figures` the figures of `dense` (its samples `result`
    marked) in the formats of --format, and the animation if asked for, into `directory`; the paths."""
    spec = _output_spec(args)
    if spec is not None and not result.channels:     # the compiled integrator's carry them already
        result = with_kinematics(result, model, spec)
    directory.mkdir(parents=True, exist_ok=True)
    result.save_npz(directory / "result.npz")
    result.save_csv(directory / "result.csv")
    formats = tuple(f.strip() for f in args.format.split(","))
    pictures = save_figures(dense, directory, notes, samples=result, formats=formats) if figures else []
    if args.animate or args.animation is not None:
        from .animation import animate
        pictures.append(animate(model, dense, args.animation or directory / "arm.gif",
                                exaggeration=args.exaggeration))
    return [directory / "result.npz", directory / "result.csv", *pictures]


def _modes(args, figures):
    """``sim-arm modes``: the modes of the arm at rest at the --from angles, joints free and locked,
    and with figures the Bode plots (torque of joint 1 -> hub angles, tip deflections) and mode shapes."""
    from .linear import linear_model, modal_analysis
    from .plots import bode_figure, mode_shape_figure

    model = _model(args)
    x = np.zeros(model.ndof)
    if args.start is not None:
        x[list(model.joint_indices)] = np.radians(_numbers(args.start, "--from", model.n_links))
    if any(model.robot.gravity):
        x = model.equilibrium(np.zeros(model.n_links), x, locked_joints=True)
    free, locked = modal_analysis(model, x), modal_analysis(model, x, locked_joints=True)
    print(_modes_table(free, locked))
    if not figures:
        return 0
    directory = args.out or Path("out/modes")
    directory.mkdir(parents=True, exist_ok=True)
    top = 1.5 * max(free.frequencies.max(initial=1.0), locked.frequencies.max(initial=1.0))
    frequencies = np.geomspace(top / 1e3, top, 2000)
    written = []
    for name, fig in (("bode", bode_figure(linear_model(model, x), frequencies)),
                      ("modes", mode_shape_figure(model, x, free)),
                      ("modes_locked", mode_shape_figure(model, x, locked))):
        for extension in (f.strip() for f in args.format.split(",")):
            fig.savefig(directory / f"{name}.{extension}", dpi=120)
            written.append(directory / f"{name}.{extension}")
    print("\nwrote " + ", ".join(str(p) for p in written))
    return 0


def _modes_table(free, locked):
    """Markdown: frequency [Hz] and damping ratio of each mode, joints free and locked."""
    lines = ["| mode | free: f [Hz] | free: zeta | locked: f [Hz] | locked: zeta |", "|---:|---:|---:|---:|---:|"]
    for r in range(max(len(free.frequencies), len(locked.frequencies))):
        cells = [f"{m.frequencies[r]:.5g} | {m.damping_ratios[r]:.3g}" if r < len(m.frequencies) else " | "
                 for m in (free, locked)]
        lines.append(f"| {r + 1} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _torque(args, n_links, prescribed=False):
    """The torque input the options describe; none (zeros) when joints are prescribed and no torque
    option is given."""
    if args.torque_table is not None:
        return read_torque_table(args.torque_table, n_links, args.interpolation or "linear")
    if prescribed and args.peaks is None and args.switch is None:
        return constant_torque(np.zeros(n_links))
    if args.peaks is None or args.switch is None:
        raise ValueError("bang-bang torques need --peaks (one per joint) and --switch "
                         "(t_acc_end,t_dec_end per joint), or give --torque-table")
    peaks = _numbers(args.peaks, "--peaks", n_links)
    switch = _numbers(args.switch, "--switch", 2 * n_links).reshape(n_links, 2)
    return bang_bang(peaks, switch, 0.0 if args.smoothing is None else args.smoothing)


PRESCRIBE_FORMS = "JOINT=spin_up:OMEGA,RAMP or JOINT=quintic:FROM,TO,DURATION[,START]"


def prescription(specs, n_links):
    """``{joint: profile}`` of the ``--prescribe`` specs (:data:`PRESCRIBE_FORMS`; quintic angles in
    degrees); a bad spec is a ValueError naming it."""
    out = {}
    for spec in specs:
        joint, _, profile = spec.partition("=")
        name, _, numbers = profile.partition(":")
        try:
            values = [float(v) for v in numbers.split(",")]
            j = int(joint)
        except ValueError:
            raise ValueError(f"--prescribe {spec!r}: expected {PRESCRIBE_FORMS}") from None
        if not 1 <= j <= n_links:
            raise ValueError(f"--prescribe {spec!r}: joint {j} is unknown; the joints are numbered 1 to {n_links}")
        if j in out:
            raise ValueError(f"--prescribe {spec!r}: joint {j} is prescribed twice")
        if name == "spin_up" and len(values) == 2:
            out[j] = spin_up(*values)
        elif name == "quintic" and len(values) in (3, 4):
            out[j] = quintic_move(np.radians(values[0]), np.radians(values[1]), *values[2:])
        else:
            raise ValueError(f"--prescribe {spec!r}: expected {PRESCRIBE_FORMS}")
    return out


def _numbers(text, option, count):
    """`count` comma-separated numbers of `option`, ndarray shape (count,)."""
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ValueError(f"{option}: expected comma-separated numbers, got {text!r}") from None
    if values.size != count:
        raise ValueError(f"{option}: expected {count} numbers for this arm, got {values.size} "
                         f"({text!r})")
    return values


def read_torque_table(path, n_links, interpolation="linear"):
    """Read a torque table from a CSV file: rows ``t, tau1, ..., tau_n`` after an optional header.

    Blank lines and lines starting with ``#`` are skipped. The first other line is the header when
    none of its fields is a number, and the first data row when all are; a first line that mixes
    names and numbers is an error. So a file without a header keeps its first row, and no row is
    dropped silently.

    Parameters
    ----------
    path : path
        The CSV file.
    n_links : int
        Number of joints: each row (and the header) has 1 + n_links fields, time [s] then torques
        [N m].
    interpolation : {"linear", "zoh"}

    Returns
    -------
    TorqueTable
    """
    lines = [(number, line) for number, line in enumerate(Path(path).read_text().splitlines(), start=1)
             if line.strip() and not line.startswith("#")]
    if lines and not any(_is_number(field) for field in lines[0][1].split(",")):
        number, header = lines.pop(0)
        _check_field_count(path, f"the header (line {number})", header, n_links)
    elif lines and not all(_is_number(field) for field in lines[0][1].split(",")):
        number, line = lines[0]
        raise ValueError(f"{path}: line {number} mixes names and numbers ({line!r}): the first line is "
                         f"either a header of names or a data row of numbers")
    rows = []
    for number, line in lines:
        _check_field_count(path, f"data line {number}", line, n_links)
        try:
            rows.append([float(v) for v in line.split(",")])
        except ValueError:
            raise ValueError(f"{path}: data line {number} is not numeric: {line!r}") from None
    if not rows:
        raise ValueError(f"{path}: no torque rows")
    data = np.array(rows)
    for (number, _), (previous, _), t, before in zip(lines[1:], lines, data[1:, 0], data[:-1, 0]):
        if not t > before:      # TorqueTable would name the row's index, not the file's line
            raise ValueError(f"{path}: data line {number}: t = {float(t)!r} s does not follow t = {float(before)!r} s "
                             f"(line {previous}); the times must be strictly increasing")
    return TorqueTable(data[:, 0], data[:, 1:], interpolation)


def _is_number(text):
    """Whether a CSV field is a number."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def _check_field_count(path, what, line, n_links):
    """Raise ValueError unless the CSV `line` has 1 + n_links fields."""
    count = len(line.split(","))
    if count != 1 + n_links:
        raise ValueError(f"{path}: {what} has {count} fields, expected {1 + n_links} (t and one torque "
                         f"per joint)")


def _statistics_table(stats):
    """Markdown table of the mean and std of every response."""
    lines = ["| response | mean | std |", "|---|---:|---:|"]
    lines += [f"| {key} | {mean:.6g} | {std:.6g} |" for key, (mean, std) in stats.items()]
    return "\n".join(lines)


def _pairs(switch_times):
    """Switch times as text, e.g. ``(0.45, 0.9), (0.45, 0.9)``."""
    return ", ".join(f"({t1:.6f}, {t2:.6f})" for t1, t2 in switch_times)


if __name__ == "__main__":
    sys.exit(main())
