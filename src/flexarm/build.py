"""Build: robot description -> compiled, loaded :class:`~flexarm.model.Model` (generate or reuse).

This module strings the pipeline together: structure of the robot, cache key, and — only when no
valid build with that key exists — SymPy derivation, optimisation and C printing
(:mod:`flexarm.generator`), then compilation (:mod:`flexarm.compile`) and loading. The key covers the
structure, the model name, the generator's version and source files, and the templates; the compile
stage adds the compiler, flags, cffi and the Python ABI. Physical parameters are not in the key: they
are loaded at run time.
"""
from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path

from . import __version__
from .compile import CompilerOptions, build_model, cache_key
from .loader import load_extension
from .model import BuildInfo, Model
from .robot import Robot, default_robot
from .structure import Structure, c_prefix, parameter_names, structure_of

STATEMENTS_PER_PART = 1500
"""Largest C function the printer emits: gcc's time explodes on one huge function."""


def _source_digest() -> str:
    """sha256 over the generator's modules, the shared structure module and the templates."""
    digest = hashlib.sha256()
    packages = (("flexarm.generator", ".py"), ("flexarm.templates", ".tmpl"))
    for package, suffix in packages:
        for entry in sorted(resources.files(package).iterdir(), key=lambda e: e.name):
            if entry.name.endswith(suffix):
                digest.update(entry.name.encode() + b"\0" + entry.read_bytes())
    digest.update(resources.files("flexarm").joinpath("structure.py").read_bytes())
    return digest.hexdigest()


def key_material(name: str, structure: Structure) -> dict:
    """What identifies a model's generated code, before anything is generated."""
    return {"name": name, "structure": structure.as_dict(), "generator_version": __version__,
            "generator_sources": _source_digest(), "statements_per_part": STATEMENTS_PER_PART}


def model_meta(name: str, structure: Structure, key: str) -> dict:
    return {"name": name, "key": key, "generator_version": __version__, "ndof": structure.ndof,
            "n_links": structure.n_links, "coordinates": list(structure.coordinates()),
            "parameters": list(parameter_names(structure))}


def build(robot: Robot | None = None, *, build_dir: str | Path = "build",
          options: CompilerOptions | None = None, progress=None) -> Model:
    """Generate and compile the model of ``robot``, or load it from the cache.

    Parameters
    ----------
    robot : Robot, optional
        Defaults to the paper's two-link arm (:func:`flexarm.robot.default_robot`).
    build_dir : path, optional
        Where models are built, each in ``<name>-<key[:16]>/``.
    options : CompilerOptions, optional
        Compiler, flags and parallel jobs.
    progress : callable(str), optional
        Receives a line for every stage.
    """
    robot = default_robot() if robot is None else robot
    options = CompilerOptions() if options is None else options
    structure = structure_of(robot)
    material = key_material(robot.name, structure)
    key = cache_key(material, options)
    stats: dict = {}

    def generate():
        from .generator import generate_sources
        return generate_sources(structure, model_meta(robot.name, structure, key), stats, progress,
                                STATEMENTS_PER_PART)

    built = build_model(robot.name, material, generate, Path(build_dir), options, progress)
    assert built.key == key, "the compile stage keyed the build differently from the header"
    ffi, lib = load_extension(built)
    timings = {**{k: v for k, v in stats.items() if k != "op_count"}, **dict(built.timings)}
    info = BuildInfo(built.directory, built.key, built.compiled, timings,
                     sum(stats["op_count"].values()) if "op_count" in stats else None)
    return Model(robot, structure, ffi, lib, c_prefix(robot.name), info)
