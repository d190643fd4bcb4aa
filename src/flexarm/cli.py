"""Command line: ``gen-arm`` generates, compiles and summarises a model.

``gen-arm --links 2 --modes 3`` builds an arm derived from the embedded default by the rule of
:mod:`flexarm.arms` (``--rotary-inertia`` chooses its convention); ``--robot FILE.toml`` builds a
described robot instead (and rejects --links, --modes, --families and --rotary-inertia, which the
description gives); ``--stiffening`` turns on the geometric stiffening of either (docs/model.md,
"Geometric stiffening"). The summary names the
degrees of freedom, the coordinates, the operation count, the time of each stage and where the model
is; ``--emit-c DIR`` also writes the standalone C (header and sources, no Python) to DIR, and ``--fmu
PATH.fmu`` the FMI 2.0 FMU of the model (:func:`flexarm.fmu.export_fmu`).
``--drive SPEC`` (repeatable, also in ``sim-arm``) sets drive fields of the joints without a TOML
file: ``--drive gear_ratio=100,rotor_inertia=1e-6`` on every joint, ``--drive joint=2,joint_stiffness=50``
on joint 2 only (:func:`with_drive_options`).
"""
from __future__ import annotations

import argparse
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path

from .arms import default_arm
from .compile import CompilerError, CompilerOptions
from .robot import FAMILIES, ROTARY_INERTIA, Robot, RobotDescriptionError, load_robot
from .structure import c_prefix


DRIVE_FIELDS = ("rotor_inertia", "gear_ratio", "viscous_friction", "coulomb_friction", "coulomb_velocity",
                "torque_limit", "joint_stiffness", "joint_damping", "stribeck_friction", "stribeck_velocity")
"""The fields of :class:`~flexarm.robot.Joint` that ``--drive`` sets (README, "Describing a robot")."""

DRIVE_HELP = ("drive fields as key=value pairs, comma-separated, on every joint, or with joint=I on joint I "
              "(1-based); repeatable, applied in order, after the robot's own values. Keys: "
              + ", ".join(DRIVE_FIELDS) + ". E.g. --drive gear_ratio=100,rotor_inertia=1e-6")


def add_drive_option(parser: argparse.ArgumentParser) -> None:
    """``--drive SPEC`` (repeatable), shared by gen-arm and sim-arm."""
    parser.add_argument("--drive", action="append", default=[], metavar="SPEC", help=DRIVE_HELP)


def with_drive_options(robot: Robot, specs: list[str]) -> Robot:
    """``robot`` with each ``--drive`` SPEC applied in order (see :data:`DRIVE_HELP`): a later SPEC's
    value of a field wins, and each joint is checked once, with every SPEC's fields, so the order of
    fields that need each other (``gear_ratio`` and ``rotor_inertia``) does not matter.

    Raises
    ------
    ValueError
        Naming the SPEC and what is wrong: a pair without '=', an unknown key, a value that is not a
        number, a joint that does not exist; a value a joint refuses is the
        :class:`~flexarm.robot.RobotDescriptionError` of the joint, at ``joints[I].<field>``, named
        with the SPEC that set that field (or the last SPEC on that joint).
    """
    values = [{} for _ in robot.joints]      # per joint: field -> (value, the SPEC that set it)
    for spec in specs:
        joint, fields = _drive_spec(spec, robot.n_links)
        for i in range(robot.n_links) if joint is None else (joint,):
            values[i].update({field: (value, spec) for field, value in fields.items()})
    joints = list(robot.joints)
    for i, given in enumerate(values):
        if not given:
            continue
        try:
            joints[i] = replace(joints[i], **{field: value for field, (value, _) in given.items()})
        except RobotDescriptionError as error:
            spec = given.get(error.path, list(given.values())[-1])[1]
            raise ValueError(f"--drive {spec!r}: joints[{i + 1}].{error.path}: {error.rule}") from None
    return replace(robot, joints=tuple(joints))


def _drive_spec(spec: str, n_links: int) -> tuple[int | None, dict[str, float]]:
    """(0-based joint or None for every joint, {field: value}) of one ``--drive`` SPEC."""
    joint, values = None, {}
    for pair in spec.split(","):
        key, sep, text = (part.strip() for part in pair.partition("="))
        if not sep or not key or not text:
            raise ValueError(f"--drive {spec!r}: {pair.strip()!r} is not key=value")
        if key not in (*DRIVE_FIELDS, "joint"):
            raise ValueError(f"--drive {spec!r}: unknown key {key!r}; the keys are joint, {', '.join(DRIVE_FIELDS)}")
        if key in values or (key == "joint" and joint is not None):
            raise ValueError(f"--drive {spec!r}: {key} is given twice")
        if key == "joint":
            if not text.isdigit() or not 1 <= int(text) <= n_links:
                raise ValueError(f"--drive {spec!r}: joint must be a joint number 1..{n_links}, got {text!r}")
            joint = int(text) - 1
            continue
        try:
            values[key] = float(text)
        except ValueError:
            raise ValueError(f"--drive {spec!r}: {key} must be a number, got {text!r}") from None
    if not values:
        raise ValueError(f"--drive {spec!r}: no drive field given; the keys are {', '.join(DRIVE_FIELDS)}")
    return joint, values


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gen-arm", description="Generate and compile the dynamics of a flexible-link robot arm.")
    parser.add_argument("--links", type=int, help="number of links (default 2)")
    parser.add_argument("--modes", type=int,
                        help="modes per active family on every link; 0 for a rigid arm (default 3)")
    parser.add_argument("--families",
                        help=f"comma-separated active families among {', '.join(FAMILIES)} (default: y)")
    parser.add_argument("--rotary-inertia", choices=ROTARY_INERTIA,
                        help="whether the rotary inertias turn with the absolute rotation of their sections "
                             "or, as in the paper, with their link's deformation only (default: the "
                             "default arm's)")
    parser.add_argument("--stiffening", action="store_true",
                        help="geometric stiffening: the axial shortening of the bent links in the kinematics, "
                             "for fast arms (a separate build; default: the robot's, off for the default arm)")
    parser.add_argument("--robot", type=Path,
                        help="robot description (TOML); excludes --links, --modes, --families and "
                             "--rotary-inertia")
    add_drive_option(parser)
    parser.add_argument("--out", type=Path, default=Path("build"), help="build directory (default ./build)")
    parser.add_argument("--emit-c", type=Path, metavar="DIR", help="also write the standalone C files to DIR")
    parser.add_argument("--fmu", type=Path, metavar="PATH.fmu",
                        help="also export the model as an FMI 2.0 FMU (Model Exchange and Co-Simulation)")
    parser.add_argument("--cc", default=None, help="C compiler (default: $CC or cc)")
    parser.add_argument("--fast-math", action="store_true",
                        help="compile with -ffast-math: faster long sums, different rounding, and NaN or inf "
                             "no longer detected (the compiler assumes finite values; a separate build)")
    parser.add_argument("--native", action="store_true",
                        help="compile with -march=native: for this processor only (a separate build; "
                             "use --emit-c to compile for another)")
    parser.add_argument("--jacobians", action="store_true",
                        help="also generate the analytic linearisation (model.linearize; a larger build)")
    parser.add_argument("--quiet", action="store_true", help="print only the summary")
    return parser


def _conflict(args) -> str | None:
    """What contradicts --robot among the options, or None."""
    given = [option for option, value in (("--links", args.links), ("--modes", args.modes),
                                          ("--families", args.families),
                                          ("--rotary-inertia", args.rotary_inertia)) if value is not None]
    if args.robot is not None and given:
        return (f"--robot excludes {', '.join(given)}: the description gives the links, their modes "
                f"and families, and the rotary-inertia convention")
    return None


def _robot(args):
    if args.robot is not None:
        robot = with_drive_options(load_robot(args.robot), args.drive)
    else:
        families = tuple(f.strip() for f in args.families.split(",")) if args.families else None
        robot = with_drive_options(default_arm(2 if args.links is None else args.links,
                                               3 if args.modes is None else args.modes,
                                               families, args.rotary_inertia), args.drive)
    return replace(robot, geometric_stiffening=True) if args.stiffening else robot


def _compiler_options(args) -> CompilerOptions:
    options = CompilerOptions(cc=args.cc) if args.cc else CompilerOptions()
    extra = ("-ffast-math",) * args.fast_math + ("-march=native",) * args.native
    return CompilerOptions(cc=options.cc, flags=options.flags + extra) if extra else options


def _progress(quiet: bool):
    start = time.perf_counter()

    def report(message: str) -> None:
        if not quiet:
            print(f"[{time.perf_counter() - start:7.2f} s] {message}", file=sys.stderr, flush=True)
    return report


def parameters_header(model) -> str:
    """C header defining the model's runtime parameter array for its robot (``<prefix>PARAMETERS``)."""
    prefix = c_prefix(model.robot.name)
    rows = [f"    {float(value)!r}, /* {name} */" for name, value in zip(model.parameter_names, model.parameters)]
    return (f"/* Runtime parameters of \"{model.robot.name}\" for the flexarm model in the same folder.\n"
            f" * Regenerate with gen-arm --emit-c after changing the robot; the code need not change. */\n"
            f"static const double {prefix}PARAMETERS[{len(rows)}] = {{\n" + "\n".join(rows) + "\n};\n")


def _emit_c(model, directory: Path) -> list[Path]:
    """Copy the standalone C (header, sources) and write the parameter header into ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    sources = sorted(p for p in model.info.directory.iterdir()
                     if p.suffix in (".c", ".h") and not p.name.startswith("_flexarm_"))
    written = [Path(shutil.copy2(p, directory / p.name)) for p in sources]
    parameters = directory / f"{c_prefix(model.robot.name)}parameters.h"
    parameters.write_text(parameters_header(model))
    return [*written, parameters]


def summary(model) -> str:
    """The lines ``gen-arm`` prints about a built model."""
    info = model.info
    stages = ("derive", "optimise", "print", "compile") if info.compiled else ()
    timing = ", ".join(f"{stage} {info.timings[stage]:.2f} s" for stage in stages if stage in info.timings)
    lines = [f"model        {model.robot.name} ({model.n_links} links)",
             f"dof          {model.ndof}: {', '.join(model.coordinates)}",
             f"parameters   {len(model.parameter_names)} runtime values",
             f"operations   {info.op_count} (all routines; CSE'd, SymPy count_ops)",
             f"build        {'compiled' if info.compiled else 'cached (no SymPy, no compiler)'}"
             + (f": {timing}" if timing else ""),
             f"location     {info.directory}"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from .build import build

    parser = _parser()
    args = parser.parse_args(argv)
    problem = _conflict(args)
    if problem:
        parser.error(problem)
    if args.fmu is not None and args.fmu.suffix != ".fmu":
        parser.error(f"--fmu: the path must end in .fmu, got {str(args.fmu)!r}")
    try:
        robot = _robot(args)
        options = _compiler_options(args)
        model = build(robot, build_dir=args.out, options=options, progress=_progress(args.quiet),
                      jacobians=args.jacobians)
    except (RobotDescriptionError, ValueError, CompilerError, OSError) as error:
        print(f"gen-arm: error: {error}", file=sys.stderr)
        return 2
    print(summary(model))
    try:
        if args.emit_c is not None:
            written = _emit_c(model, args.emit_c)
            print(f"standalone C {', '.join(str(p) for p in written)}")
        if args.fmu is not None:
            from .fmu import export_fmu
            export_fmu(model, args.fmu, options=options, progress=_progress(args.quiet))
            print(f"FMU          {args.fmu}")
    except (CompilerError, OSError) as error:
        print(f"gen-arm: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
