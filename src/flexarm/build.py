"""Build: robot description -> compiled, loaded :class:`~flexarm.model.Model` (generate or reuse).

This module strings the pipeline together: structure of the robot, cache key, and — only when no
valid build with that key exists — SymPy derivation, optimisation and C printing
(:mod:`flexarm.generator`), then compilation (:mod:`flexarm.compile`) and loading. The key covers the
structure, the model name, the generator's version, the code of the modules that generate (without
comments and docstrings, and without the test oracle ``python_eval.py``) and the templates; the
compile stage adds the compiler, flags, cffi and the Python ABI. Physical parameters are not in the
key: they are loaded at run time.
"""
from __future__ import annotations

import ast
import dataclasses
import hashlib
import json
import math
from importlib import resources
from pathlib import Path

from . import __version__
from .compile import FORMAT, CompilerOptions, build_model, cache_key
from .loader import load_extension
from .model import BuildInfo, Model
from .parameter_table import parameter_table
from .robot import Joint, Link, ModeCounts, Robot, Section, default_robot, require_robot
from .structure import Structure, articulated_solve, c_prefix, structure_of

MODEL_FILE = "model.json"
"""Stored in the build directory for :func:`load`: the robot the model was first built for and the
generated operation counts (deterministic values only, so a build directory is reproducible)."""

STATEMENTS_PER_PART = 1500
"""Largest C function the printer emits: gcc's time explodes on one huge function."""


NOT_GENERATING = ("python_eval.py",)
"""Generator modules that cannot change the emitted files: python_eval.py is the test oracle."""

SHAPING_MODULES = ("structure.py", "parameter_table.py", "build.py")
"""flexarm modules that shape a build besides the generator: the structure and the parameter layout
(the header lists it), and the files written beside the C."""


def normalised_python(source: str) -> str:
    """A module's code without its comments and docstrings: the dump of its syntax tree with every
    statement that is only a string literal removed, which an edit of the documentation, comments or
    layout leaves unchanged."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        for field in ("body", "orelse", "finalbody"):
            statements = getattr(node, field, None)
            if isinstance(statements, list):
                setattr(node, field, [s for s in statements if not _is_string_statement(s)])
    return ast.dump(tree)


def _is_string_statement(statement) -> bool:
    return (isinstance(statement, ast.Expr) and isinstance(statement.value, ast.Constant)
            and isinstance(statement.value.value, str))


def source_digest(python_sources: dict[str, str], templates: dict[str, bytes]) -> str:
    """sha256 over the normalised Python sources (:func:`normalised_python`) and the templates' bytes,
    each under its name."""
    digest = hashlib.sha256()
    for name, text in sorted(python_sources.items()):
        digest.update(name.encode() + b"\0" + normalised_python(text).encode() + b"\0")
    for name, data in sorted(templates.items()):
        digest.update(name.encode() + b"\0" + data + b"\0")
    return digest.hexdigest()


def generating_sources() -> tuple[dict[str, str], dict[str, bytes]]:
    """The sources that can change a model's generated files: the generator's modules but
    :data:`NOT_GENERATING`, the :data:`SHAPING_MODULES`, and the templates."""
    python = {f"generator/{entry.name}": entry.read_text()
              for entry in resources.files("flexarm.generator").iterdir()
              if entry.name.endswith(".py") and entry.name not in NOT_GENERATING}
    python.update({name: resources.files("flexarm").joinpath(name).read_text() for name in SHAPING_MODULES})
    templates = {entry.name: entry.read_bytes() for entry in resources.files("flexarm.templates").iterdir()
                 if entry.name.endswith(".tmpl")}
    return python, templates


def key_material(name: str, structure: Structure, jacobians: bool = False) -> dict:
    """What identifies a model's generated code, before anything is generated."""
    return {"name": name, "structure": structure.as_dict(), "generator_version": __version__,
            "generator_sources": source_digest(*generating_sources()),
            "statements_per_part": STATEMENTS_PER_PART, "jacobians": jacobians,
            "articulated_solve": articulated_solve(structure)}


def model_meta(name: str, structure: Structure, key: str) -> dict:
    """What the printed header documents; ``parameters`` holds [name, unit, meaning] of each entry of p."""
    return {"name": name, "key": key, "generator_version": __version__, "ndof": structure.ndof,
            "n_links": structure.n_links, "coordinates": list(structure.coordinates()),
            "joint_indices": list(structure.joint_indices()),
            "motor_indices": list(structure.motor_indices()),
            "input_indices": list(structure.input_indices()),
            "parameters": [[e.name, e.unit, e.meaning] for e in parameter_table(structure).entries]}


def build(robot: Robot | None = None, *, build_dir: str | Path = "build",
          options: CompilerOptions | None = None, progress=None, jacobians: bool = False) -> Model:
    """Generate and compile the model of ``robot``, or load it from the cache.

    Parameters
    ----------
    robot : Robot, optional
        Defaults to the paper's two-link arm (:func:`flexarm.robot.default_robot`). Its modes are
        solved first (:func:`flexarm.robot.check_modes`), before any code is generated.
    build_dir : path, optional
        Where models are built, each in ``<name>-<key[:16]>/``.
    options : CompilerOptions, optional
        Compiler, flags and parallel jobs.
    progress : callable(str), optional
        Receives a line for every stage.
    jacobians : bool, optional
        Also generate the analytic linearisation (:meth:`Model.linearize`, and the Jacobian the
        implicit integrators use); a separate build, since it multiplies the code size.

    Raises
    ------
    TypeError
        If ``robot`` is not a :class:`~flexarm.robot.Robot`.
    RobotDescriptionError
        If the mode solver cannot deliver the modes it asks for.
    """
    robot = default_robot() if robot is None else require_robot(robot, "build()")
    options = CompilerOptions() if options is None else options
    structure = structure_of(robot)
    material = key_material(robot.name, structure, jacobians)
    key = cache_key(material, options)
    stats: dict = {}

    def generate():
        from .generator import generate_sources
        sources = generate_sources(structure, model_meta(robot.name, structure, key), stats, progress,
                                   STATEMENTS_PER_PART, jacobians)
        stored = {"robot": robot_to_dict(robot), "op_count": stats["op_count"]}
        return dataclasses.replace(sources, data_files=((MODEL_FILE, json.dumps(stored, indent=1, allow_nan=False) + "\n"),))

    built = build_model(robot.name, material, generate, Path(build_dir), options, progress)
    assert built.key == key, "the compile stage keyed the build differently from the header"
    ffi, lib = load_extension(built)
    timings = {**{k: v for k, v in stats.items() if k != "op_count"}, **dict(built.timings)}
    op_count = json.loads((built.directory / MODEL_FILE).read_text())["op_count"]
    info = BuildInfo(built.directory, built.key, built.compiled, timings, sum(op_count.values()))
    return Model(robot, structure, ffi, lib, c_prefix(robot.name), info)


def robot_to_dict(robot: Robot) -> dict:
    """The robot description as strict JSON values (floats round-trip exactly through JSON; a joint
    without a torque limit, ``inf``, is ``null``, since JSON has no infinity)."""
    data = dataclasses.asdict(robot)
    for joint in data["joints"]:
        if joint["torque_limit"] == math.inf:
            joint["torque_limit"] = None
    return data


def robot_from_json(data: dict) -> Robot:
    """Inverse of :func:`robot_to_dict` (the constructors turn JSON's lists back into tuples)."""
    links = [Link(**{**link, "section": Section(**link["section"]), "modes": ModeCounts(**link["modes"])})
             for link in data["links"]]
    joints = [Joint(**{**j, "torque_limit": math.inf if j["torque_limit"] is None else j["torque_limit"]})
              for j in data["joints"]]
    return Robot(data["name"], joints, links, data["gravity"],
                 data["rotary_inertia"], data["rotor_model"], data.get("geometric_stiffening", False))


def load(path: str | Path, robot: Robot | None = None) -> Model:
    """Load a built model from its build directory, without SymPy or a compiler.

    Parameters
    ----------
    path : path
        A directory ``build/<name>-<key>/`` made by :func:`build` or ``gen-arm``.
    robot : Robot, optional
        Physical parameters to load (its structure must be the model's); default: the robot the
        directory was first built for. Checked as :func:`build` checks its robot.
    """
    if robot is not None:
        require_robot(robot, "load()")
    directory = Path(path)
    manifest_file = directory / "manifest.json"
    if not manifest_file.is_file():
        raise FileNotFoundError(f"{directory} is not a flexarm build directory (no manifest.json)")
    manifest = _stored_json(manifest_file)
    try:
        built_format = manifest["key_document"]["toolchain"].get("format")
    except (KeyError, TypeError, AttributeError):
        built_format = None
    if built_format != FORMAT:
        raise ValueError(f"{directory} was built by another version of flexarm (build format "
                         f"{built_format}, this one reads {FORMAT}): rebuild it with flexarm.build or gen-arm")
    stored_data = _stored_json(directory / MODEL_FILE)
    stored = robot_from_json(stored_data["robot"])
    structure = structure_of(stored)
    if structure.as_dict() != manifest["key_document"]["key_material"]["structure"]:
        raise ValueError(f"{directory}: {MODEL_FILE} does not match the structure the model was built for")
    ffi, lib = load_extension(directory)
    info = BuildInfo(directory, manifest["key"], compiled=False, op_count=sum(stored_data["op_count"].values()))
    return Model(robot or stored, structure, ffi, lib, c_prefix(stored.name), info)


def _stored_json(file: Path):
    """A build directory's JSON file, or a ValueError naming it: an empty or truncated file (an
    interrupted copy, a full disk) is a broken build, not a JSONDecodeError without a file name."""
    try:
        return json.loads(file.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{file.parent} is not a complete flexarm build directory (no {file.name}): "
                                "rebuild it with flexarm.build or gen-arm") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"{file}: not valid JSON ({error}): a damaged build directory; rebuild it with "
                         "flexarm.build or gen-arm") from None
