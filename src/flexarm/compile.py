"""Compile + cache: the stage after C printing and before loading.

In: a model name, the key material that describes it (structure, generator version, hashes of the
generator's source and templates) and a callable returning its C texts (:class:`CSources`). Out: a
:class:`BuiltModel` naming a directory ``build_root / "<name>-<key[:16]>"`` that holds the header, the
translation units, the cffi module C, the compiled extension and ``manifest.json``. The key
(:func:`cache_key`) hashes the key material together with the toolchain (compiler path and version,
flags, cffi, Python ABI, platform), so a changed model or toolchain never reuses an old binary and an
unchanged one is reused without generating or compiling anything. A build runs under an exclusive lock
in a temporary directory (translation units compiled in parallel) and is renamed into place complete,
with the manifest, holding the sha256 of every file, written last. :func:`build_library` builds a plain
shared library instead (no Python in it, e.g. an FMU's binary) by the same recipe and cache. This
module does not import SymPy.
"""
from __future__ import annotations

import contextlib
import ctypes
import fcntl
import functools
import hashlib
import importlib.machinery
import json
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import cffi

from .loader import load_extension

FORMAT = 3
"""Version of the build recipe and manifest layout; part of every key. Bump it when either changes."""

MANIFEST = "manifest.json"

_FILE_NAME = r"[A-Za-z0-9_][A-Za-z0-9_.+-]*"


class CompilerError(RuntimeError):
    """The C compiler is missing or failed.

    Parameters
    ----------
    message : str
        What went wrong, in one line.
    command : list of str
        The command that failed, or the compiler that was looked for.
    output : str
        The compiler's combined stdout and stderr ("" when it never ran).
    """

    def __init__(self, message: str, command: list[str], output: str = "") -> None:
        super().__init__(message)
        self.message = message
        self.command = list(command)
        self.output = output

    def __str__(self) -> str:
        shown = self.output.rstrip() or "(no output)"
        return f"{self.message}\ncommand: {shlex.join(self.command)}\noutput:\n{shown}"

    def __reduce__(self):
        return type(self), (self.message, self.command, self.output)


def _check_file_name(owner: str, value: object, suffix: str) -> None:
    if not (isinstance(value, str) and value.endswith(suffix) and re.fullmatch(_FILE_NAME, value)):
        raise ValueError(f"{owner}: {value!r} must be a plain file name ending in {suffix!r} "
                         f"(letters, digits, '_', '.', '+', '-'; no directories)")


@dataclass(frozen=True)
class CSources:
    """The C texts of one model, as the C printer emits them.

    Attributes
    ----------
    name : str
        Model name, e.g. ``"paper-2link"`` (sanitised for file and module names).
    header_name : str
        File name of the header, e.g. ``"flexarm_model.h"``; the cffi module includes it.
    header : str
        Text of the header.
    sources : tuple of (str, str)
        ``(file name, text)`` of each translation unit (``.c``); they are compiled in parallel.
    cdef : str
        Declarations for cffi's ``ffi.cdef``: the functions the extension exposes.
    data_files : tuple of (str, str)
        ``(file name, text)`` of JSON files stored beside the sources (e.g. the robot description
        a model was built for), covered by the manifest's checksums like every other file.
    headers : tuple of (str, str)
        ``(file name, text)`` of further headers the translation units include (e.g. the FMI
        headers of an FMU), written beside them.
    cold_sources : tuple of str
        Names of translation units off the hot path (code run once per call or sample, not at
        every integrator stage): compiled with :func:`cold_flags`, the optimisation level lowered.
    """

    name: str
    header_name: str
    header: str
    sources: tuple[tuple[str, str], ...]
    cdef: str
    data_files: tuple[tuple[str, str], ...] = ()
    headers: tuple[tuple[str, str], ...] = ()
    cold_sources: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        _check_file_name("CSources.header_name", self.header_name, ".h")
        if not isinstance(self.sources, tuple) or not self.sources:
            raise ValueError("CSources.sources must be a non-empty tuple of (file name, text) pairs")
        names = [pair[0] for pair in self.sources]
        for file_name in names:
            _check_file_name("CSources.sources", file_name, ".c")
        if len(set(names)) != len(names):
            raise ValueError(f"CSources.sources: duplicate file names in {names}")
        for file_name, _ in self.data_files:
            _check_file_name("CSources.data_files", file_name, ".json")
        for file_name, _ in self.headers:
            _check_file_name("CSources.headers", file_name, ".h")
        for attribute in ("header", "cdef"):
            if not isinstance(getattr(self, attribute), str):
                raise TypeError(f"CSources.{attribute} must be a str")
        if not all(isinstance(text, str) for _, text in self.sources):
            raise TypeError("CSources.sources: every text must be a str")
        unknown = [name for name in self.cold_sources if name not in names]
        if not isinstance(self.cold_sources, tuple) or unknown:
            raise ValueError(f"CSources.cold_sources must be a tuple of names in CSources.sources; "
                             f"not among them: {unknown}")


def _default_cc() -> str:
    return os.environ.get("CC") or "cc"


DEFAULT_FLAGS = ("-O3", "-g0", "-std=c99", "-fPIC")
"""The flags of a build unless ``FLEXARM_CFLAGS`` says otherwise."""


def _default_flags() -> tuple[str, ...]:
    """``$FLEXARM_CFLAGS`` split like shell words when set (e.g. the test suite's ``-O1``: the same
    IEEE results, since ``-std=c99`` contracts nothing, at less than half the compile time), else
    :data:`DEFAULT_FLAGS`."""
    text = os.environ.get("FLEXARM_CFLAGS")
    if text is None:
        return DEFAULT_FLAGS
    flags = tuple(shlex.split(text))
    if not flags:
        raise ValueError("FLEXARM_CFLAGS is set but empty; unset it for the default flags "
                         f"{' '.join(DEFAULT_FLAGS)}")
    return flags


COLD_LEVEL = "-O1"
"""The optimisation level of the cold translation units (:attr:`CSources.cold_sources`): under
``-std=c99`` gcc contracts nothing and keeps IEEE semantics at every level, so it gives the same
results as -O3 (tests/test_clones.py), at less than half the compile time of long straight-line code."""

LOWERED_LEVELS = ("-O2", "-O3")
"""The levels a cold translation unit is lowered from; others (-O0, -O1, -Os, -Og, -Ofast) stay."""


def cold_flags(flags: tuple[str, ...]) -> tuple[str, ...]:
    """The flags of a cold translation unit: `flags` and :data:`COLD_LEVEL` after them when their
    effective optimisation level (gcc: the last -O option) is one of :data:`LOWERED_LEVELS`."""
    levels = [flag for flag in flags if flag.startswith("-O")]
    return (*flags, COLD_LEVEL) if levels and levels[-1] in LOWERED_LEVELS else tuple(flags)


@dataclass(frozen=True)
class CompilerOptions:
    """How to compile: the compiler command, its flags and the number of parallel compiles.

    Attributes
    ----------
    cc : str
        Compiler command (split like a shell word list, e.g. ``"ccache gcc"``). Default: the ``CC``
        environment variable when set, else ``"cc"``.
    flags : tuple of str
        Flags for every compile and for the link. Part of the cache key. Default: the
        ``FLEXARM_CFLAGS`` environment variable (shell words) when set, else :data:`DEFAULT_FLAGS`.
    jobs : int or None
        Parallel compiles; None means ``os.cpu_count()``. Not part of the cache key.
    """

    cc: str = field(default_factory=_default_cc)
    flags: tuple[str, ...] = field(default_factory=_default_flags)
    jobs: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.cc, str) or not shlex.split(self.cc):
            raise ValueError(f"CompilerOptions.cc must name a compiler, got {self.cc!r}")
        if not isinstance(self.flags, tuple) or not all(isinstance(f, str) for f in self.flags):
            raise TypeError(f"CompilerOptions.flags must be a tuple of str, got {self.flags!r}")
        jobs = self.jobs
        if jobs is not None and (type(jobs) is not int or jobs < 1):
            raise ValueError(f"CompilerOptions.jobs must be None or an int >= 1, got {jobs!r}")


@dataclass(frozen=True)
class BuiltModel:
    """A compiled, importable model extension.

    Attributes
    ----------
    directory : Path
        The build directory ``build_root / "<safe name>-<key[:16]>"``.
    module_path : Path
        The extension module file inside ``directory``.
    module_name : str
        ``"_flexarm_<safe name>_<key[:16]>"``; unique per key, so two versions load side by side.
    key : str
        Full sha256 hex cache key.
    compiled : bool
        True when this call compiled it, False for a cache hit.
    timings : Mapping of str to float
        Seconds spent in ``"generate"`` and ``"compile"`` (compile and link); 0.0 on a cache hit.
    files : tuple of Path
        The header and translation units in ``directory``.
    """

    directory: Path
    module_path: Path
    module_name: str
    key: str
    compiled: bool
    timings: Mapping[str, float] = field(compare=False)
    files: tuple[Path, ...]


LIBRARY_SUFFIXES = {"linux": ".so", "darwin": ".dylib"}
"""File suffix of a shared library on each platform (``sys.platform``) that :func:`build_library`
supports."""


@dataclass(frozen=True)
class _Target:
    """Where and under which names one key is built, and what: a cffi ``"extension"`` module or a
    plain shared ``"library"``."""

    name: str
    key: str
    key_document: dict
    directory: Path
    module_name: str
    product: str = "extension"

    @property
    def module_file(self) -> str:
        if self.product == "library":
            return self.module_name + library_suffix()
        return self.module_name + importlib.machinery.EXTENSION_SUFFIXES[0]


def library_suffix() -> str:
    """The file suffix of a shared library on this platform; CompilerError on another platform."""
    for prefix, suffix in LIBRARY_SUFFIXES.items():
        if sys.platform.startswith(prefix):
            return suffix
    raise CompilerError(f"shared libraries are built on {', '.join(LIBRARY_SUFFIXES)} only, not on "
                        f"{sys.platform}", [])


class _Stale(Exception):
    """The build directory is missing, incomplete or corrupt; the message says why."""


def _safe_name(name: object) -> str:
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty str, got {name!r}")
    return re.sub(r"[^A-Za-z0-9_]", "_", name)


def _canonical_json(value: object) -> str:
    try:
        return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                          allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"key_material must hold only JSON values (dict with str keys, list, str, "
                        f"int, finite float, bool, None): {exc}") from exc


def compiler_command(options: CompilerOptions | None = None) -> list[str]:
    """The compiler command a build runs, its first word resolved on PATH.

    Parameters
    ----------
    options : CompilerOptions, optional
        Defaults to ``CompilerOptions()``: the ``CC`` environment variable when set, else ``cc``.

    Returns
    -------
    list of str
        E.g. ``["/usr/bin/ccache", "gcc"]`` for ``CC="ccache gcc"``.

    Raises
    ------
    CompilerError
        The compiler is not on PATH; the message says how to choose another.
    """
    options = CompilerOptions() if options is None else options
    words = shlex.split(options.cc)
    found = shutil.which(words[0])
    if found is None:
        where = "" if "/" in words[0] else " on PATH"     # a path is not looked up on PATH
        raise CompilerError(
            f"C compiler {words[0]!r} not found{where}; install one, or choose another with "
            f"CompilerOptions(cc=...), gen-arm --cc or the CC environment variable", [words[0]])
    return [found, *words[1:]]


def _compiler_identity(argv: list[str]) -> dict:
    status = os.stat(argv[0])
    return _identity_of(tuple(argv), status.st_mtime_ns, status.st_size)


@functools.lru_cache(maxsize=16)
def _identity_of(argv: tuple[str, ...], mtime_ns: int, size: int) -> dict:
    command = [*argv, "--version"]
    environment = {**os.environ, "LC_ALL": "C"}  # a copy: locale-independent version text
    output = _run(command, None, f"{argv[0]} --version", environment)
    return {"path": os.path.realpath(argv[0]), "args": list(argv[1:]), "version": output}


def host_cpu() -> str:
    """This machine's processor: model name and instruction-set flags (Linux), else what Python
    knows of it. Part of the key of builds for the host CPU only (a flag ending in ``=native``)."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        lines = []
    fields = {}
    for line in lines:
        name, _, value = line.partition(":")
        fields.setdefault(name.strip(), value.strip())
    if "model name" in fields:
        return f"{fields['model name']}; flags: {fields.get('flags', fields.get('Features', ''))}"
    return f"{platform.machine()} {platform.processor()}".strip()


def _toolchain(options: CompilerOptions) -> dict:
    toolchain = {
        "format": FORMAT,
        "compiler": _compiler_identity(compiler_command(options)),
        "flags": list(options.flags),
        "cold_flags": list(cold_flags(options.flags)),
        "cffi": cffi.__version__,
        "soabi": sysconfig.get_config_var("SOABI"),
        "extension_suffix": importlib.machinery.EXTENSION_SUFFIXES[0],
        "platform": sysconfig.get_platform(),
    }
    if any(flag.endswith("=native") for flag in options.flags):
        toolchain["host_cpu"] = host_cpu()  # such a build may not run on another processor
    return toolchain


def _key_document(key_material: dict, options: CompilerOptions) -> dict:
    if not isinstance(key_material, dict):
        raise TypeError(f"key_material must be a dict, got {type(key_material).__name__}")
    _canonical_json(key_material)  # reject non-JSON values before running the compiler
    return {"key_material": key_material, "toolchain": _toolchain(options)}


def cache_key(key_material: dict, options: CompilerOptions) -> str:
    """Content hash of a model's key material and the toolchain that builds it.

    Parameters
    ----------
    key_material : dict
        JSON values only (structural description, generator version, hashes of the generator's
        source and templates); key order does not matter.
    options : CompilerOptions
        The compiler's resolved path and ``--version`` output and the flags enter the key, with the
        cffi version, the Python ABI (SOABI, extension suffix), the platform and :data:`FORMAT`;
        with a flag such as ``-march=native`` also the host's processor (:func:`host_cpu`).

    Returns
    -------
    str
        sha256 hex digest (64 characters), the same for the same inputs in any process.
    """
    return _digest(_key_document(key_material, options))


def _digest(document: dict) -> str:
    return hashlib.sha256(_canonical_json(document).encode("ascii")).hexdigest()


def _sha256(path: Path) -> str:
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def _silent(message: str) -> None:
    """Progress sink used when the caller gives none."""


def build_model(name: str, key_material: dict, generate: Callable[[], CSources], build_root: Path,
                options: CompilerOptions | None = None,
                progress: Callable[[str], None] | None = None) -> BuiltModel:
    """Return the compiled extension of a model, building it only when no valid build exists.

    Parameters
    ----------
    name : str
        Model name; characters other than ASCII letters, digits and '_' become '_' in file names.
    key_material : dict
        JSON description of everything the generated C depends on (see :func:`cache_key`),
        including the name when the C text mentions it.
    generate : callable () -> CSources
        Produces the C texts; called only when a build is needed.
    build_root : Path
        Directory holding the build directories, their lock files and temporary build directories.
    options : CompilerOptions, optional
        Defaults to ``CompilerOptions()`` (compiler from ``CC``, else ``cc``).
    progress : callable (str) -> None, optional
        Receives messages such as ``"compiling 3/6 files"``.

    Returns
    -------
    BuiltModel
        ``compiled`` is False for a cache hit: the directory held a manifest matching the key,
        every file matched its recorded sha256 and the module imported.

    Raises
    ------
    CompilerError
        The compiler is missing, a compile or the link fails, or the built module does not import.
        A failed compile keeps its sources in the scratch directory named in the message
        (``.<directory name>.tmp-*``, never taken for a build) until the next build of the key.
    """
    options = CompilerOptions() if options is None else options
    report = progress or _silent
    target = _target(name, key_material, options, Path(build_root))
    return _cached_or_built(target, generate, options, report)


def build_library(name: str, library_name: str, key_material: dict, generate: Callable[[], CSources],
                  build_root: Path, options: CompilerOptions | None = None,
                  progress: Callable[[str], None] | None = None) -> BuiltModel:
    """Return a plain shared library of C sources, building it only when no valid build exists.

    The same recipe and cache as :func:`build_model` (key, lock, scratch directory, manifest, checks),
    but the translation units are linked into ``<library_name>.so`` (``.dylib`` on macOS) without a
    cffi module: nothing in it needs Python, so any program can load it. ``generate``'s ``cdef`` is
    not used. The key document records the product and the library's name besides ``key_material``.

    Returns
    -------
    BuiltModel
        ``module_path`` is the library, ``module_name`` its name; a cache hit also requires that the
        library loads (``ctypes.CDLL``: every symbol it needs resolves).
    """
    if not (isinstance(library_name, str) and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", library_name)):
        raise ValueError(f"library_name must be a C identifier, got {library_name!r}")
    options = CompilerOptions() if options is None else options
    report = progress or _silent
    library_suffix()
    target = _target(name, key_material, options, Path(build_root), library_name)
    return _cached_or_built(target, generate, options, report)


def _cached_or_built(target: _Target, generate, options: CompilerOptions, report) -> BuiltModel:
    """The valid build of ``target``, or a new one made under the key's lock (checked again inside it)."""
    with contextlib.suppress(_Stale):
        return _cached(target, report)
    target.directory.parent.mkdir(parents=True, exist_ok=True)
    with _exclusive_lock(target.directory.with_name(target.directory.name + ".lock"), report):
        try:
            return _cached(target, report)
        except _Stale as stale:
            if target.directory.exists():
                report(f"rebuilding {target.directory.name}: {stale}")
        return _build(target, generate, options, report)


def _target(name: str, key_material: dict, options: CompilerOptions, build_root: Path,
            library_name: str | None = None) -> _Target:
    safe = _safe_name(name)
    document = _key_document(key_material, options)
    if library_name is not None:
        document["product"] = {"kind": "library", "name": library_name, "link": _library_link_flags()}
    key = _digest(document)
    module_name = f"_flexarm_{safe}_{key[:16]}" if library_name is None else library_name
    return _Target(name=name, key=key, key_document=document,
                   directory=build_root / f"{safe}-{key[:16]}", module_name=module_name,
                   product="extension" if library_name is None else "library")


@contextlib.contextmanager
def _exclusive_lock(path: Path, report: Callable[[str], None]) -> Iterator[None]:
    with open(path, "a+b") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            report(f"waiting for another process building {path.stem}")
            fcntl.flock(handle, fcntl.LOCK_EX)
        yield  # closing the file releases the lock, also when the process dies


def _read_manifest(target: _Target) -> dict:
    try:
        manifest = json.loads((target.directory / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _Stale(f"no readable {MANIFEST} ({exc})") from exc
    expected = {"format": FORMAT, "key": target.key, "module_name": target.module_name}
    if not isinstance(manifest, dict) or any(manifest.get(k) != v for k, v in expected.items()):
        raise _Stale(f"{MANIFEST} does not describe key {target.key[:16]}")
    types = {"module_file": str, "header": str, "sources": list, "cold_sources": list, "sha256": dict}
    if any(not isinstance(manifest.get(k), t) for k, t in types.items()):
        raise _Stale(f"{MANIFEST} lacks one of {sorted(types)}")
    if manifest["module_file"] not in manifest["sha256"]:
        raise _Stale(f"{MANIFEST} lists no checksum of the module")
    return manifest


def _check_files(directory: Path, manifest: dict) -> None:
    for file_name, digest in sorted(manifest["sha256"].items()):
        try:
            actual = _sha256(directory / file_name)
        except OSError as exc:
            raise _Stale(f"cannot read {file_name} ({exc})") from exc
        if actual != digest:
            raise _Stale(f"checksum mismatch for {file_name}")


def _cached(target: _Target, report: Callable[[str], None]) -> BuiltModel:
    manifest = _read_manifest(target)
    _check_files(target.directory, manifest)
    module_path = target.directory / manifest["module_file"]
    try:
        _load(module_path, target.product)
    except (ImportError, OSError) as exc:
        raise _Stale(f"module does not import ({exc})") from exc
    report(f"cache hit: {target.directory}")
    names = [manifest["header"], *manifest["sources"]]
    return BuiltModel(directory=target.directory, module_path=module_path,
                      module_name=target.module_name, key=target.key, compiled=False,
                      timings={"generate": 0.0, "compile": 0.0},
                      files=tuple(target.directory / n for n in names))


def _remove_leftovers(target: _Target) -> None:
    """Delete temporary directories of killed builds of this key (the caller holds its lock)."""
    pattern = f".{target.directory.name}.*-*"
    for leftover in sorted(target.directory.parent.glob(pattern)):
        shutil.rmtree(leftover)


def _build(target: _Target, generate: Callable[[], CSources], options: CompilerOptions,
           report: Callable[[str], None]) -> BuiltModel:
    _remove_leftovers(target)
    argv = compiler_command(options)
    scratch = Path(tempfile.mkdtemp(prefix=f".{target.directory.name}.tmp-",
                                    dir=target.directory.parent))
    try:
        report(f"generating C for {target.name}")
        start = time.perf_counter()
        sources = _checked(generate())
        generated = time.perf_counter()
        module_file = _compile_and_link(scratch, sources, target, argv, options, report)
        compiled = time.perf_counter()
        _write_manifest(scratch, target, sources, module_file)
        scratch.chmod(0o755)  # mkdtemp made it private; a cache is read by whoever may run it
        _install(scratch, target.directory)
    except CompilerError:
        raise  # scratch stays for inspection; the next build of this key deletes it
    except BaseException:
        shutil.rmtree(scratch)
        raise
    _check_import(target.directory / module_file, argv, target.product)
    return BuiltModel(directory=target.directory, module_path=target.directory / module_file,
                      module_name=target.module_name, key=target.key, compiled=True,
                      timings={"generate": generated - start, "compile": compiled - generated},
                      files=tuple(target.directory / n for n in _written_names(sources)))


def _checked(sources: object) -> CSources:
    if not isinstance(sources, CSources):
        raise TypeError(f"generate() must return CSources, got {type(sources).__name__}")
    return sources


def _written_names(sources: CSources) -> list[str]:
    return [sources.header_name, *(file_name for file_name, _ in (*sources.headers, *sources.sources))]


def _compile_and_link(scratch: Path, sources: CSources, target: _Target, argv: list[str],
                      options: CompilerOptions, report: Callable[[str], None]) -> str:
    c_files = _write_sources(scratch, sources, target.module_name, target.product == "extension")
    objects = _compile_all(scratch, c_files, argv, options, report, sources.cold_sources)
    module_file = target.module_file
    report(f"linking {module_file}")
    own = _library_link_flags() if target.product == "library" else []
    link = [*argv, *_link_flags(options.flags), *own, "-shared", *objects, "-o", module_file, *_link_libraries()]
    _run(link, scratch, f"linking {module_file}")
    for object_file in objects:
        (scratch / object_file).unlink()
    return module_file


def _write_sources(scratch: Path, sources: CSources, module_name: str, cffi_module: bool = True) -> list[str]:
    """Write header, translation units and (``cffi_module``) the cffi module C; return the C file
    names."""
    cffi_file = module_name + ".c"
    if cffi_file in dict(sources.sources):
        raise ValueError(f"CSources.sources: {cffi_file!r} is reserved for the module")
    (scratch / sources.header_name).write_bytes(sources.header.encode("utf-8"))
    for file_name, text in (*sources.sources, *sources.headers, *sources.data_files):
        (scratch / file_name).write_bytes(text.encode("utf-8"))
    if not cffi_module:
        return [file_name for file_name, _ in sources.sources]
    ffi = cffi.FFI()
    ffi.cdef(sources.cdef)
    ffi.set_source(module_name, f'#include "{sources.header_name}"', compiler_verbose=False)
    ffi.emit_c_code(str(scratch / cffi_file))
    return [cffi_file, *(file_name for file_name, _ in sources.sources)]


FAST_MATH_LINK_FLAGS = ("-ffast-math", "-Ofast", "-funsafe-math-optimizations")
"""Flags kept out of the link: with them gcc (before 13, even for -shared) links crtfastmath.o, whose
constructor sets flush-to-zero and denormals-are-zero in the process that loads the extension, so
every float computation of the user's Python (numpy included) would lose its subnormal numbers."""


def _link_flags(flags: tuple[str, ...]) -> list[str]:
    """The compile flags that also apply to the link, without :data:`FAST_MATH_LINK_FLAGS`."""
    return [flag for flag in flags if flag not in FAST_MATH_LINK_FLAGS]


def _include_flags() -> list[str]:
    paths = sysconfig.get_paths()
    directories = dict.fromkeys([paths["include"], paths["platinclude"], "."])
    return [f"-I{directory}" for directory in directories]


def _library_link_flags() -> list[str]:
    """A shared library's calls of its own functions bind to them (-Bsymbolic on Linux; macOS's
    two-level namespace does so anyway), not to a same-named function of another library: two FMUs
    of one model name, or an FMU beside the model's extension, may share a process."""
    return ["-Wl,-Bsymbolic"] if sys.platform.startswith("linux") else []


def _link_libraries() -> list[str]:
    lookup = ["-undefined", "dynamic_lookup"] if sys.platform == "darwin" else []
    return [*lookup, "-lm"]


def _compile_all(scratch: Path, c_files: list[str], argv: list[str], options: CompilerOptions,
                 report: Callable[[str], None], cold: tuple[str, ...] = ()) -> list[str]:
    """Compile each C file to an object file in parallel (the :func:`cold_flags` for the files in
    `cold`), the largest files first so that the last to finish is a small one; raise the first
    failure in file order."""
    objects = [c_file[:-2] + ".o" for c_file in c_files]
    commands = [[*argv, *(cold_flags(options.flags) if c_file in cold else options.flags), *_include_flags(),
                 "-c", c_file, "-o", object_file] for c_file, object_file in zip(c_files, objects)]
    workers = min(options.jobs or os.cpu_count() or 1, len(commands))
    largest_first = sorted(range(len(c_files)), key=lambda k: -(scratch / c_files[k]).stat().st_size)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        submitted = {k: pool.submit(_run, commands[k], scratch, f"compiling {c_files[k]}") for k in largest_first}
        futures = [submitted[k] for k in range(len(c_files))]
        for done, future in enumerate(as_completed(futures), start=1):
            if future.exception() is not None:
                _cancel(futures)
                break
            report(f"compiling {done}/{len(futures)} files")
    for future in futures:
        if not future.cancelled():
            future.result()
    return objects


def _cancel(futures: list) -> None:
    for future in futures:
        future.cancel()


def _run(command: list[str], cwd: Path | None, what: str, environment: dict | None = None) -> str:
    """Run a compiler command; return its output or raise CompilerError carrying it."""
    try:
        result = subprocess.run(command, cwd=cwd, env=environment, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, errors="replace", check=False)
    except OSError as exc:
        raise CompilerError(f"{what}: cannot run the compiler ({exc})", command) from exc
    if result.returncode != 0:
        where = f" (in {cwd})" if cwd is not None else ""
        raise CompilerError(f"{what} failed with exit status {result.returncode}{where}", command,
                            result.stdout)
    return result.stdout


def _write_manifest(scratch: Path, target: _Target, sources: CSources, module_file: str) -> None:
    """Write manifest.json last: the sha256 of every file and what the key was made of."""
    manifest = {
        "format": FORMAT,
        "name": target.name,
        "key": target.key,
        "module_name": target.module_name,
        "module_file": module_file,
        "header": sources.header_name,
        "sources": [file_name for file_name, _ in sources.sources],
        "cold_sources": list(sources.cold_sources),
        "sha256": {path.name: _sha256(path) for path in sorted(scratch.iterdir())},
        "key_document": target.key_document,
    }
    text = json.dumps(manifest, indent=2, sort_keys=True, ensure_ascii=True) + "\n"
    (scratch / MANIFEST).write_bytes(text.encode("ascii"))


def _install(scratch: Path, directory: Path) -> None:
    """Rename the finished build into place, moving any stale directory aside first."""
    if directory.exists() or directory.is_symlink():
        aside = Path(tempfile.mkdtemp(prefix=f".{directory.name}.old-", dir=directory.parent))
        os.rename(directory, aside / "stale")
        os.rename(scratch, directory)
        shutil.rmtree(aside)
    else:
        os.rename(scratch, directory)


def _load(module_path: Path, product: str) -> None:
    """Import the extension, or load the library (ImportError or OSError when it does not)."""
    if product == "library":
        ctypes.CDLL(str(module_path))
    else:
        load_extension(module_path)


def _check_import(module_path: Path, argv: list[str], product: str = "extension") -> None:
    try:
        _load(module_path, product)
    except (ImportError, OSError) as exc:
        shutil.rmtree(module_path.parent)
        raise CompilerError(f"the built module {module_path.name} does not import: {exc}",
                            argv) from exc
