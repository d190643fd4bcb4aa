"""Tests of the compile + cache stage (flexarm.compile) and the load stage (flexarm.loader).

A tiny hand-written C model (element-wise sum and dot product of double arrays, in two translation
units) stands in for generated code. The compiler is reached through a wrapper script that logs every
invocation, so the tests count compiles and links from outside the code under test. References: exact
IEEE arithmetic for dyadic inputs, math.fsum with the classical forward error bound for the dot product.
"""
from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flexarm import compile as compile_module
from flexarm.compile import (DEFAULT_FLAGS, MANIFEST, CompilerError, CompilerOptions, CSources, build_library,
                             build_model, cache_key, compiler_command)
from flexarm.loader import load_extension

try:
    _REAL_CC, _NO_CC = shlex.join(compiler_command()), None  # the compiler builds use: $CC, else cc
except CompilerError as error:
    _REAL_CC, _NO_CC = None, error.message

KEY_MATERIAL = {"model": "tiny", "structure": {"n_links": 1, "families": ["y", "z"]}, "generator": "t1"}

HEADER = """\
/* tiny test model: two translation units */
#ifndef TINY_H
#define TINY_H
void tiny_add(const double *restrict a, const double *restrict b, double *restrict out, int n);
double tiny_dot(const double *restrict a, const double *restrict b, int n);
#endif
"""
ADD_C = """\
#include "tiny.h"
void tiny_add(const double *restrict a, const double *restrict b, double *restrict out, int n)
{
    for (int i = 0; i < n; ++i) out[i] = a[i] + b[i];
}
"""
DOT_C = """\
#include "tiny.h"
double tiny_dot(const double *restrict a, const double *restrict b, int n)
{
    double s = 0.0;
    for (int i = 0; i < n; ++i) s += a[i] * b[i];
    return s;
}
"""
CDEF = """\
void tiny_add(const double *a, const double *b, double *out, int n);
double tiny_dot(const double *a, const double *b, int n);
"""


def tiny_sources(extra=(), header=HEADER, cdef=CDEF) -> CSources:
    return CSources(name="tiny", header_name="tiny.h", header=header,
                    sources=(("add.c", ADD_C), ("dot.c", DOT_C), *extra), cdef=cdef)


class Spy:
    """A generate() callable that counts its calls."""

    def __init__(self, make=tiny_sources):
        self.calls = 0
        self.make = make

    def __call__(self) -> CSources:
        self.calls += 1
        return self.make()


class Toolchain:
    """A compiler wrapper script that logs each command line before running the real compiler."""

    def __init__(self, directory: Path):
        self.log = directory / "cc.log"
        self.log.touch()
        self.path = directory / "logging-cc"
        self.path.write_text(f'#!/bin/sh\nprintf "%s\\n" "$*" >> "{self.log}"\n'
                             f'exec {_REAL_CC} "$@"\n')
        self.path.chmod(0o755)
        self.options = CompilerOptions(cc=str(self.path), jobs=2)

    def calls(self) -> tuple[int, int]:
        """Return (compiles, links) logged so far."""
        lines = self.log.read_text().splitlines()
        return (sum(" -c " in line for line in lines), sum(" -shared " in line for line in lines))


def evaluate(ffi, lib) -> tuple[list[float], float]:
    a = np.array([1.0, 2.0, 3.0, -4.5])
    b = np.array([0.5, -1.25, 4.0, 2.0])
    out = np.zeros(4)
    lib.tiny_add(ffi.from_buffer("double[]", a), ffi.from_buffer("double[]", b),
                 ffi.from_buffer("double[]", out, require_writable=True), 4)
    return out.tolist(), lib.tiny_dot(ffi.from_buffer("double[]", a), ffi.from_buffer("double[]", b), 4)


EXPECTED = ([1.5, 0.75, 7.0, -2.5], 1.0)  # dyadic inputs: every sum and product is exact


def tree(directory: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(directory.iterdir())}


def snapshot(root: Path) -> dict[str, tuple[int, bytes | None]]:
    """Modification time and bytes (None for a directory) of everything below root, by relative path."""
    return {str(path.relative_to(root)): (path.stat().st_mtime_ns, path.read_bytes() if path.is_file() else None)
            for path in sorted(root.rglob("*"))}


@pytest.fixture(scope="session")
def toolchain(tmp_path_factory) -> Toolchain:
    if _REAL_CC is None:
        pytest.skip(_NO_CC)
    return Toolchain(tmp_path_factory.mktemp("cc"))


@pytest.fixture(scope="session")
def tiny(tmp_path_factory, toolchain):
    """The tiny model built once; returns (BuiltModel, generate spy, progress messages, cc calls)."""
    messages, spy = [], Spy()
    before = toolchain.calls()
    built = build_model("tiny", KEY_MATERIAL, spy, tmp_path_factory.mktemp("build"),
                        toolchain.options, messages.append)
    after = toolchain.calls()
    return built, spy, messages, (after[0] - before[0], after[1] - before[1])


@pytest.mark.compiles
def test_builds_loads_and_computes(tiny):
    built, spy, messages, (n_compiles, n_links) = tiny
    assert built.compiled and spy.calls == 1
    assert (n_compiles, n_links) == (3, 1)  # add.c, dot.c, the cffi module; one link
    assert messages[1:4] == ["compiling 1/3 files", "compiling 2/3 files", "compiling 3/3 files"]
    assert built.directory.name == f"tiny-{built.key[:16]}"
    assert built.module_name == f"_flexarm_tiny_{built.key[:16]}"
    assert [p.read_text() for p in built.files] == [HEADER, ADD_C, DOT_C]
    assert evaluate(*load_extension(built)) == EXPECTED


@pytest.mark.compiles
def test_dot_product_within_forward_error_bound(tiny):
    ffi, lib = load_extension(tiny[0])
    rng = np.random.default_rng(7)
    a, b = rng.standard_normal(1000), rng.standard_normal(1000)
    value = lib.tiny_dot(ffi.from_buffer("double[]", a), ffi.from_buffer("double[]", b), 1000)
    bound = 1000 * np.finfo(float).eps * np.sum(np.abs(a * b))  # |fl(a.b) - a.b| <= n u sum|a_i b_i|
    assert abs(value - math.fsum(a * b)) <= bound


@pytest.mark.compiles
def test_second_build_calls_neither_generate_nor_compiler(tiny, toolchain):
    built, *_ = tiny
    spy, before, files = Spy(), toolchain.calls(), snapshot(built.directory.parent)
    again = build_model("tiny", KEY_MATERIAL, spy, built.directory.parent, toolchain.options)
    assert spy.calls == 0 and toolchain.calls() == before and not again.compiled
    assert (again.directory, again.module_path, again.key, again.files) == \
        (built.directory, built.module_path, built.key, built.files)
    assert snapshot(built.directory.parent) == files  # no file written, touched or removed


@pytest.mark.compiles
def test_relocated_copy_is_a_cache_hit(tiny, toolchain, tmp_path):
    built, *_ = tiny
    shutil.copytree(built.directory, tmp_path / built.directory.name)
    again = build_model("tiny", KEY_MATERIAL, Spy(), tmp_path, toolchain.options)
    assert not again.compiled and evaluate(*load_extension(again)) == EXPECTED


@pytest.mark.compiles
def test_key_depends_on_material_and_flags_only(toolchain):
    options = toolchain.options
    base = cache_key(KEY_MATERIAL, options)
    reordered = dict(reversed(list(KEY_MATERIAL.items())))
    assert re.fullmatch(r"[0-9a-f]{64}", base)
    assert cache_key(reordered, options) == base
    assert cache_key(KEY_MATERIAL, CompilerOptions(cc=options.cc, jobs=1)) == base
    changed_flags = CompilerOptions(cc=options.cc, flags=options.flags + ("-DFLEXARM_KEY_TEST",))
    changed_material = {**KEY_MATERIAL, "structure": {"n_links": 2, "families": ["y", "z"]}}
    other_cc = CompilerOptions(cc=_REAL_CC)  # same compiler, reached without the wrapper
    keys = {base, cache_key(KEY_MATERIAL, changed_flags), cache_key(changed_material, options),
            cache_key(KEY_MATERIAL, other_cc)}
    assert len(keys) == 4


@pytest.mark.compiles
def test_key_of_a_build_for_the_host_cpu_names_the_cpu(toolchain, monkeypatch):
    """-march=native code may not run on another processor: its key depends on the host's CPU, a
    portable build's does not."""
    native = CompilerOptions(cc=toolchain.options.cc, flags=toolchain.options.flags + ("-march=native",))
    keys = {}
    for cpu in ("AMD EPYC; flags: avx2 fma", "Intel Xeon; flags: avx512f"):
        monkeypatch.setattr(compile_module, "host_cpu", lambda cpu=cpu: cpu)
        keys[cpu] = (cache_key(KEY_MATERIAL, native), cache_key(KEY_MATERIAL, toolchain.options))
    (native_a, portable_a), (native_b, portable_b) = keys.values()
    assert native_a != native_b and portable_a == portable_b and native_a != portable_a


def test_host_cpu_names_this_processor():
    cpuinfo = Path("/proc/cpuinfo")
    if not cpuinfo.exists():
        pytest.skip("no /proc/cpuinfo on this system")
    names = [line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines()
             if line.startswith("model name")]
    assert names and compile_module.host_cpu().startswith(names[0] + "; flags: ")


@pytest.mark.compiles
def test_changed_flags_build_a_second_version_beside_the_first(tiny, toolchain):
    built, *_ = tiny
    options = CompilerOptions(cc=toolchain.options.cc, flags=("-O0", "-g0", "-std=c99", "-fPIC"))
    other = build_model("tiny", KEY_MATERIAL, Spy(), built.directory.parent, options)
    assert other.compiled and other.directory != built.directory
    assert other.module_name != built.module_name
    assert evaluate(*load_extension(other)) == evaluate(*load_extension(built)) == EXPECTED


def _truncate_module(directory: Path, manifest: dict) -> None:
    path = directory / manifest["module_file"]
    os.truncate(path, path.stat().st_size // 2)


def _replace_module_and_its_checksum(directory: Path, manifest: dict) -> None:
    (directory / manifest["module_file"]).write_bytes(b"\x7fELF not really a shared object")
    manifest["sha256"][manifest["module_file"]] = hashlib.sha256(
        b"\x7fELF not really a shared object").hexdigest()
    (directory / MANIFEST).write_text(json.dumps(manifest))


def _delete_manifest(directory: Path, manifest: dict) -> None:
    (directory / MANIFEST).unlink()


def _truncate_manifest(directory: Path, manifest: dict) -> None:
    text = (directory / MANIFEST).read_text()
    (directory / MANIFEST).write_text(text[: len(text) // 2])


def _edit_source(directory: Path, manifest: dict) -> None:
    (directory / "add.c").write_text(ADD_C.replace("+", "-"))


@pytest.mark.compiles
@pytest.mark.parametrize("corrupt, reason", [
    (_truncate_module, "checksum mismatch for _flexarm_tiny_"),
    (_replace_module_and_its_checksum, "module does not import"),
    (_delete_manifest, "no readable manifest.json"),
    (_truncate_manifest, "no readable manifest.json"),
    (_edit_source, "checksum mismatch for add.c"),
])
def test_corrupted_cache_is_rebuilt(tiny, toolchain, tmp_path, corrupt, reason):
    built, *_ = tiny
    copy = tmp_path / built.directory.name  # a copy never loaded in this process
    shutil.copytree(built.directory, copy)
    corrupt(copy, json.loads((copy / MANIFEST).read_text()))
    messages, spy = [], Spy()
    rebuilt = build_model("tiny", KEY_MATERIAL, spy, tmp_path, toolchain.options, messages.append)
    assert rebuilt.compiled and spy.calls == 1
    assert any(m.startswith(f"rebuilding {copy.name}: {reason}") for m in messages), messages
    assert tree(copy) == tree(built.directory)  # the rebuild is byte-identical to the original
    assert evaluate(*load_extension(rebuilt)) == EXPECTED


@pytest.mark.compiles
def test_build_directory_is_reproducible(tiny, toolchain, tmp_path):
    built, *_ = tiny
    again = build_model("tiny", KEY_MATERIAL, Spy(), tmp_path, toolchain.options)
    assert again.compiled and tree(again.directory) == tree(built.directory)
    manifest = json.loads((built.directory / MANIFEST).read_text())
    assert "timings" not in json.dumps(manifest)
    assert sorted(manifest["sha256"]) == sorted(p for p in tree(built.directory) if p != MANIFEST)


def _race_worker(root, cc, other_waits, results, generate_log):
    """Build the tiny model; the process that builds it holds the lock until the other one waits."""
    messages = []

    def generate_once_the_other_waits():
        with open(generate_log, "a") as handle:
            handle.write("generate\n")
        other_waits.wait(timeout=60)  # the timeout only guards against a hang
        return tiny_sources()

    def progress(message):
        messages.append(message)
        if message.startswith("waiting for another process"):
            other_waits.set()

    try:
        built = build_model("tiny", KEY_MATERIAL, generate_once_the_other_waits, Path(root),
                            CompilerOptions(cc=cc), progress)
        results.put((built.compiled, evaluate(*load_extension(built)), messages))
    except Exception as exc:  # report to the parent instead of leaving it waiting for a result
        results.put((None, repr(exc), messages))


@pytest.mark.compiles
def test_two_processes_build_once(toolchain, tmp_path):
    context = multiprocessing.get_context("spawn")
    other_waits, results = context.Event(), context.Queue()
    before, generate_log = toolchain.calls(), tmp_path / "generate.log"
    args = (str(tmp_path / "build"), toolchain.options.cc, other_waits, results, str(generate_log))
    workers = [context.Process(target=_race_worker, args=args) for _ in range(2)]
    for worker in workers:
        worker.start()
    outcomes = [results.get(timeout=60) for _ in workers]
    for worker in workers:
        worker.join(timeout=30)
    assert [worker.exitcode for worker in workers] == [0, 0]
    assert all(compiled is not None for compiled, _, _ in outcomes), outcomes
    assert sorted(compiled for compiled, _, _ in outcomes) == [False, True]
    assert all(values == EXPECTED for _, values, _ in outcomes)
    waiter = next(messages for compiled, _, messages in outcomes if not compiled)
    assert any(m.startswith("waiting for another process") for m in waiter), waiter
    after = toolchain.calls()
    assert (after[0] - before[0], after[1] - before[1]) == (3, 1)
    assert generate_log.read_text() == "generate\n"


def _killed_worker(root, cc, started):
    def hanging_generate():
        started.set()
        time.sleep(60)

    build_model("tiny", KEY_MATERIAL, hanging_generate, Path(root), CompilerOptions(cc=cc))


@pytest.mark.compiles
def test_killed_build_leaves_nothing_that_looks_complete(tiny, toolchain, tmp_path):
    context = multiprocessing.get_context("spawn")
    started = context.Event()
    worker = context.Process(target=_killed_worker, args=(str(tmp_path), toolchain.options.cc, started))
    worker.start()
    assert started.wait(timeout=60)
    worker.kill()
    worker.join(timeout=30)
    name = tiny[0].directory.name
    assert not (tmp_path / name).exists()
    assert len(list(tmp_path.glob(f".{name}.tmp-*"))) == 1  # the killed build's scratch directory
    messages = []
    built = build_model("tiny", KEY_MATERIAL, Spy(), tmp_path, toolchain.options, messages.append)
    assert built.compiled and not any(m.startswith("waiting") for m in messages)  # lock released
    assert sorted(p.name for p in tmp_path.iterdir()) == [name, name + ".lock"]


def test_compiler_command_is_cc_resolved_on_path(monkeypatch):
    monkeypatch.setenv("CC", "sh -e")
    assert compiler_command() == [shutil.which("sh"), "-e"]
    assert compiler_command(CompilerOptions(cc="env -i")) == [shutil.which("env"), "-i"]
    monkeypatch.delenv("CC")
    assert CompilerOptions().cc == "cc"


def test_missing_compiler_is_named_with_the_way_to_choose_another(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "flexarm-no-such-compiler")
    options = CompilerOptions()
    assert options.cc == "flexarm-no-such-compiler"
    spy = Spy()
    with pytest.raises(CompilerError) as error:
        build_model("tiny", KEY_MATERIAL, spy, tmp_path, options)
    text = str(error.value)
    assert "'flexarm-no-such-compiler' not found" in text
    assert "CompilerOptions(cc=...)" in text and "CC environment variable" in text
    assert error.value.command == ["flexarm-no-such-compiler"] and spy.calls == 0
    monkeypatch.setenv("CC", str(tmp_path / "no-cc"))   # a path: 'not found on PATH' was misleading
    with pytest.raises(CompilerError, match=rf"C compiler '{tmp_path / 'no-cc'}' not found; install one, or "
                                            r"choose another with CompilerOptions\(cc=...\), gen-arm --cc or the CC"):
        build_model("tiny", KEY_MATERIAL, spy, tmp_path, CompilerOptions())


@pytest.mark.compiles
def test_syntax_error_shows_command_and_compiler_output(toolchain, tmp_path):
    broken = ("broken.c", "double broken(double x)\n{\n    return x +;\n}\n")
    spy = Spy(lambda: tiny_sources(extra=(broken,)))
    with pytest.raises(CompilerError) as error:
        build_model("tiny", {**KEY_MATERIAL, "case": "syntax"}, spy, tmp_path, toolchain.options)
    text, command = str(error.value), error.value.command
    assert command[-4:] == ["-c", "broken.c", "-o", "broken.o"] and command[0] == str(toolchain.path)
    assert shlex.join(command) in text
    assert re.search(r"^broken\.c:3:\d+: error: .*$", text, re.MULTILINE), text
    assert error.value.output.strip() in text
    lock, = tmp_path.glob("*.lock")
    scratch, = tmp_path.glob(f".{lock.stem}.tmp-*")  # kept for inspection, named as incomplete
    assert f"(in {scratch})" in text and (scratch / "broken.c").read_text() == broken[1]
    assert sorted(tmp_path.iterdir()) == sorted([lock, scratch])  # no build directory


@pytest.mark.compiles
def test_function_declared_but_not_defined_fails_at_build(toolchain, tmp_path):
    declared = "double tiny_missing(double x);\n"
    spy = Spy(lambda: tiny_sources(header=HEADER.replace("#endif", declared + "#endif"),
                                   cdef=CDEF + declared))
    with pytest.raises(CompilerError, match="does not import.*tiny_missing"):
        build_model("tiny", {**KEY_MATERIAL, "case": "undefined"}, spy, tmp_path, toolchain.options)
    assert [p.suffix for p in tmp_path.iterdir()] == [".lock"]


@pytest.mark.compiles
def test_failing_generate_leaves_no_directory(toolchain, tmp_path):
    def failing():
        raise RuntimeError("generator exploded")

    with pytest.raises(RuntimeError, match="generator exploded"):
        build_model("tiny", KEY_MATERIAL, failing, tmp_path, toolchain.options)
    with pytest.raises(TypeError, match="generate\\(\\) must return CSources"):
        build_model("tiny", KEY_MATERIAL, lambda: "int x;", tmp_path, toolchain.options)
    assert [p.suffix for p in tmp_path.iterdir()] == [".lock"]


@pytest.mark.parametrize("make, error, field", [
    (lambda: CompilerOptions(cc="cc", jobs=0), ValueError, "CompilerOptions.jobs"),
    (lambda: CompilerOptions(cc="cc", flags=["-O2"]), TypeError, "CompilerOptions.flags"),
    (lambda: CompilerOptions(cc="  "), ValueError, "CompilerOptions.cc"),
    (lambda: CSources("m", "m.c", "", (("a.c", ""),), ""), ValueError, "CSources.header_name"),
    (lambda: CSources("m", "m.h", "", (("../a.c", ""),), ""), ValueError, "CSources.sources"),
    (lambda: CSources("m", "m.h", "", (("a.c", ""), ("a.c", "")), ""), ValueError, "duplicate"),
    (lambda: CSources("m", "m.h", "", (), ""), ValueError, "CSources.sources"),
    (lambda: build_model("", KEY_MATERIAL, Spy(), Path("."), CompilerOptions(cc="cc")), ValueError,
     "name must be"),
    (lambda: cache_key({"modes": {1, 2}}, CompilerOptions(cc="cc")), TypeError, "JSON values"),
    (lambda: cache_key({"x": float("nan")}, CompilerOptions(cc="cc")), TypeError, "JSON values"),
])
def test_bad_input_names_the_field(make, error, field):
    with pytest.raises(error, match=re.escape(field)):
        make()


@pytest.mark.compiles
def test_load_extension_by_directory_and_by_file(tiny, tmp_path):
    built, *_ = tiny
    for given in (built.directory, built.module_path, str(built.module_path)):
        assert evaluate(*load_extension(given)) == EXPECTED
    with pytest.raises(FileNotFoundError, match="holds no build"):
        load_extension(tmp_path)
    (tmp_path / "x.txt").write_text("")
    with pytest.raises(ImportError, match="not an extension module"):
        load_extension(tmp_path / "x.txt")


def test_compile_and_load_do_not_import_sympy():
    code = "import sys, flexarm.compile, flexarm.loader; print('sympy' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "False"


# --- plain shared libraries (build_library): the same recipe and cache, no cffi module ---------------

@pytest.mark.compiles
def test_a_library_is_built_once_and_computes_without_python(toolchain, tmp_path):
    import ctypes
    spy, before = Spy(), toolchain.calls()
    built = build_library("tiny", "tinylib", KEY_MATERIAL, spy, tmp_path, toolchain.options)
    compiles, links = (a - b for a, b in zip(toolchain.calls(), before))
    assert built.compiled and spy.calls == 1 and (compiles, links) == (2, 1)   # add.c, dot.c: no cffi module
    assert built.module_path == built.directory / "tinylib.so" and built.module_name == "tinylib"
    library = ctypes.CDLL(str(built.module_path))
    library.tiny_dot.restype = ctypes.c_double
    a, b = (ctypes.c_double * 4)(1.0, 2.0, 3.0, -4.5), (ctypes.c_double * 4)(0.5, -1.25, 4.0, 2.0)
    assert library.tiny_dot(a, b, 4) == EXPECTED[1]
    undefined = subprocess.run(["nm", "-D", "--undefined-only", str(built.module_path)], capture_output=True,
                               text=True, check=True).stdout
    assert "Py" not in undefined    # nothing of Python: any program can load it
    if sys.platform.startswith("linux"):   # its calls of its own functions stay inside it
        dynamic = subprocess.run(["readelf", "-d", str(built.module_path)], capture_output=True, text=True,
                                 check=True).stdout
        assert "SYMBOLIC" in dynamic
    again = build_library("tiny", "tinylib", KEY_MATERIAL, spy, tmp_path, toolchain.options)
    assert not again.compiled and spy.calls == 1 and again.key == built.key


@pytest.mark.compiles
def test_a_library_and_an_extension_of_the_same_material_do_not_share_a_build(toolchain, tmp_path):
    library = build_library("tiny", "tinylib", KEY_MATERIAL, Spy(), tmp_path, toolchain.options)
    extension = build_model("tiny", KEY_MATERIAL, Spy(), tmp_path, toolchain.options)
    assert library.key != extension.key and library.directory != extension.directory


def test_a_library_name_must_be_a_c_identifier(tmp_path):
    with pytest.raises(ValueError, match="library_name must be a C identifier, got 'tiny-lib'"):
        build_library("tiny", "tiny-lib", KEY_MATERIAL, Spy(), tmp_path)


def test_default_flags_come_from_flexarm_cflags_when_set(monkeypatch):
    monkeypatch.setenv("FLEXARM_CFLAGS", "-O2 -g0 -std=c99 -fPIC -DNAME='a b'")
    assert CompilerOptions().flags == ("-O2", "-g0", "-std=c99", "-fPIC", "-DNAME=a b")
    monkeypatch.delenv("FLEXARM_CFLAGS")
    assert CompilerOptions().flags == DEFAULT_FLAGS == ("-O3", "-g0", "-std=c99", "-fPIC")
    monkeypatch.setenv("FLEXARM_CFLAGS", "  ")
    with pytest.raises(ValueError, match=r"FLEXARM_CFLAGS is set but empty; unset it for the default flags "
                                         r"-O3 -g0 -std=c99 -fPIC"):
        CompilerOptions()
