"""Load: the stage after compile + cache and before integration.

In: a built model extension, given as a :class:`flexarm.compile.BuiltModel` (anything with
``module_path`` and ``module_name``), as the path of the extension module file, or as its build
directory (whose ``manifest.json`` names the module file). Out: cffi's ``(ffi, lib)`` pair of that
module. The module is imported from its path with :func:`importlib.util.spec_from_file_location`,
without touching ``sys.path`` or ``sys.modules``. This module imports neither SymPy nor the compile
stage.
"""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path


def load_extension(built_or_path) -> tuple:
    """Import a compiled model extension and return its cffi handles.

    Parameters
    ----------
    built_or_path : BuiltModel or path-like
        A :class:`~flexarm.compile.BuiltModel`, the extension module file, or its build directory.

    Returns
    -------
    ffi : cffi.FFI
        The module's ffi (``ffi.new``, ``ffi.from_buffer``, ...).
    lib : object
        The module's lib, whose attributes are the C functions declared in the cdef.

    Raises
    ------
    FileNotFoundError
        No module file (or no manifest in a directory).
    ImportError
        The file is not an importable cffi extension module of this Python.
    """
    path, module_name = _locate(built_or_path)
    spec = importlib.util.spec_from_file_location(module_name, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"{path} is not an extension module file of this Python", path=str(path))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not (hasattr(module, "ffi") and hasattr(module, "lib")):
        raise ImportError(f"{path} is not a cffi module (it has no ffi and lib)", path=str(path))
    return module.ffi, module.lib


def _locate(built_or_path) -> tuple[Path, str]:
    """Return the module file and the module name (the file name up to its first dot)."""
    if hasattr(built_or_path, "module_path") and hasattr(built_or_path, "module_name"):
        return Path(built_or_path.module_path), built_or_path.module_name
    path = Path(built_or_path)
    if path.is_dir():
        path = path / _module_file(path / "manifest.json")
    if not path.is_file():
        raise FileNotFoundError(f"no extension module at {path}: an incomplete build (its module file was removed "
                                f"or never written); rebuild it with flexarm.build or gen-arm")
    return path, path.name.split(".", 1)[0]


def _module_file(manifest_path: Path) -> str:
    try:
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise FileNotFoundError(f"{manifest_path.parent} holds no build ({exc})") from exc
    except json.JSONDecodeError as exc:
        raise ImportError(f"{manifest_path} is not valid JSON ({exc})") from exc
    if not isinstance(manifest, dict) or not isinstance(manifest.get("module_file"), str):
        raise ImportError(f"{manifest_path} names no module_file")
    return manifest["module_file"]
