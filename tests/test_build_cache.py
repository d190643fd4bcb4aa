"""build()/load()/gen-arm end to end: caching by content hash, runtime parameters, standalone C."""
from __future__ import annotations

import json
import multiprocessing
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import flexarm
from flexarm.arms import default_arm
from flexarm.cli import main as gen_arm
from flexarm.compile import compiler_command
from flexarm.parameters import parameter_values
from flexarm.robot import ModeCounts, RobotDescriptionError

pytestmark = pytest.mark.compiles

SMALL = default_arm(2, 1)


def _run_python(code: str) -> dict:
    """Run code in a fresh interpreter; it prints one JSON line."""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


BUILD_AND_REPORT = """
import json, sys, numpy as np, flexarm
from flexarm.arms import default_arm
model = flexarm.build(default_arm(2, 1), build_dir={root!r})
print(json.dumps({{"compiled": model.info.compiled, "sympy": "sympy" in sys.modules,
                  "accel": model.accel(np.full(model.ndof, 0.01), np.zeros(model.ndof), [0.1, 0.0]).tolist(),
                  "directory": str(model.info.directory)}}))
"""


@pytest.fixture(scope="module")
def first_build(tmp_path_factory):
    root = tmp_path_factory.mktemp("cache")
    return root, _run_python(BUILD_AND_REPORT.format(root=str(root)))


def test_second_build_runs_neither_sympy_nor_the_compiler(first_build):
    root, first = first_build
    assert first["compiled"] and first["sympy"]
    second = _run_python(BUILD_AND_REPORT.format(root=str(root)))
    assert second == {**first, "compiled": False, "sympy": False}


def test_corrupted_cached_module_is_rebuilt(first_build, tmp_path):
    root, first = first_build
    copy = tmp_path / "cache"
    shutil.copytree(root, copy)
    module = next((copy / first["directory"].rsplit("/", 1)[1]).glob("_flexarm_*.so"))
    module.write_bytes(module.read_bytes()[:1000])
    rebuilt = _run_python(BUILD_AND_REPORT.format(root=str(copy)))
    assert rebuilt["compiled"] and rebuilt["accel"] == first["accel"]


def test_changing_a_physical_parameter_does_not_recompile(built_model, tmp_path):
    model = built_model(SMALL)
    heavier = replace(SMALL, links=(replace(SMALL.links[0], tip_mass=0.8, length=0.45), SMALL.links[1]))
    rebuilt = flexarm.build(heavier, build_dir=model.info.directory.parent)
    assert not rebuilt.info.compiled and rebuilt.info.directory == model.info.directory
    swapped = model.with_parameters(heavier)
    x = np.full(model.ndof, 0.01)
    np.testing.assert_array_equal(swapped.mass_matrix(x), rebuilt.mass_matrix(x))
    assert not np.allclose(swapped.mass_matrix(x), model.mass_matrix(x))


def test_switching_the_beam_theory_reuses_the_build(built_model):
    """The theory only changes the modal integrals (runtime parameters), not the generated code."""
    model = built_model(SMALL)
    other = replace(SMALL, links=tuple(replace(link, theory="euler-bernoulli") for link in SMALL.links))
    rebuilt = flexarm.build(other, build_dir=model.info.directory.parent)
    assert not rebuilt.info.compiled and rebuilt.info.directory == model.info.directory
    swapped = model.with_parameters(other)
    x, xd, tau = np.array([0.3, 0.01, -0.5, 0.02]), np.array([0.5, -0.2, 0.1, 1.0]), [0.1, -0.05]
    np.testing.assert_array_equal(swapped.parameters, parameter_values(other))
    np.testing.assert_array_equal(swapped.accel(x, xd, tau), rebuilt.accel(x, xd, tau))
    assert not np.allclose(swapped.accel(x, xd, tau), model.accel(x, xd, tau), rtol=1e-6)


def test_with_parameters_rejects_another_structure(built_model):
    model = built_model(SMALL)
    with pytest.raises(ValueError, match=r"does not have the structure of this model \(rebuild it for this "
                                         r"robot\): links\[1\].modes: the model has y=1, the robot y=2; "
                                         r"links\[2\]"):
        model.with_parameters(default_arm(2, 2))


def test_with_parameters_and_load_check_the_robot(built_model):
    """As build() does: a TypeError for what is not a Robot, the description error of the TOML path
    for modes the solver cannot deliver."""
    model = built_model(SMALL)
    with pytest.raises(TypeError, match=r"^Model\.with_parameters\(\) needs a flexarm\.Robot, got a "
                                        r"ndarray \(array\(\[0\., 0\.\]\)\)$"):
        model.with_parameters(np.zeros(2))
    with pytest.raises(TypeError, match=r"^load\(\) needs a flexarm\.Robot, got a str \('arm\.toml'\)"):
        flexarm.load(model.info.directory, "arm.toml")
    too_many = replace(SMALL, links=(SMALL.links[0], replace(SMALL.links[1], modes=ModeCounts(y=41))))
    with pytest.raises(RobotDescriptionError, match=r"^Robot: links\[2\]\.modes\.y: link of length "
                                                    "0.5 m, family y: 41 modes requested"):
        model.with_parameters(too_many)


def _build_in(root: str):
    model = flexarm.build(SMALL, build_dir=root)
    return model.info.compiled, model.accel(np.full(model.ndof, 0.01), np.zeros(model.ndof), [0.1, 0.0]).tolist()


def test_two_processes_building_the_same_model_both_get_it(tmp_path):
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        results = pool.map(_build_in, [str(tmp_path)] * 2)
    assert sorted(compiled for compiled, _ in results) == [False, True]
    assert results[0][1] == results[1][1]


def test_load_keeps_the_rotary_inertia_convention(built_model):
    model = built_model(replace(SMALL, rotary_inertia="paper"))
    loaded = flexarm.load(model.info.directory)
    assert loaded.robot == model.robot and loaded.structure.rotary_inertia == "paper"


def test_load_reads_a_build_directory_without_the_robot(built_model):
    model = built_model(SMALL)
    loaded = flexarm.load(model.info.directory)
    x = np.full(model.ndof, 0.02)
    np.testing.assert_array_equal(loaded.mass_matrix(x), model.mass_matrix(x))
    assert loaded.coordinates == model.coordinates and loaded.info.op_count == model.info.op_count
    with pytest.raises(FileNotFoundError, match="not a flexarm build directory"):
        flexarm.load(model.info.directory.parent)


def test_the_stored_description_is_strict_json_and_keeps_a_missing_torque_limit(built_model):
    """model.json is read by other tools too: JSON has no infinity, so a joint without a torque limit
    is stored as null and loaded back as inf, beside a finite limit on another joint."""
    robot = replace(SMALL, joints=(SMALL.joints[0], replace(SMALL.joints[1], torque_limit=2.5)))
    model = built_model(robot)

    def refuse(constant):
        raise ValueError(f"model.json holds {constant}")

    stored = json.loads((model.info.directory / "model.json").read_text(), parse_constant=refuse)
    assert [j["torque_limit"] for j in stored["robot"]["joints"]] == [None, 2.5]
    assert flexarm.load(model.info.directory).robot.joints == robot.joints


def test_load_names_a_build_directory_of_another_flexarm_version(built_model, tmp_path):
    """A build directory made by another build format (e.g. before this one's model.json fields)
    is refused with a message saying what to do, not with a KeyError."""
    copy = tmp_path / "old"
    shutil.copytree(built_model(SMALL).info.directory, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["key_document"]["toolchain"]["format"] = 1
    (copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match=r"old was built by another version of flexarm \(build format 1, "
                                         r"this one reads \d+\): rebuild it with flexarm.build or gen-arm$"):
        flexarm.load(copy)


@pytest.mark.parametrize("damaged", ["manifest.json", "model.json"])
def test_load_names_a_truncated_json_file_of_a_build_directory(built_model, tmp_path, damaged):
    """An empty or cut-off manifest.json or model.json (an interrupted copy) used to raise a bare
    JSONDecodeError naming no file; now a ValueError names the file and says to rebuild."""
    copy = tmp_path / "cut"
    shutil.copytree(built_model(SMALL).info.directory, copy)
    text = (copy / damaged).read_text()
    (copy / damaged).write_text(text[:len(text) // 2])
    with pytest.raises(ValueError, match=rf"cut/{damaged}: not valid JSON \(.*\): a damaged build directory; "
                                         r"rebuild it with flexarm.build or gen-arm$"):
        flexarm.load(copy)


def test_load_says_to_rebuild_a_directory_without_its_module(built_model, tmp_path):
    copy = tmp_path / "gone"
    shutil.copytree(built_model(SMALL).info.directory, copy)
    for module in copy.glob("*.so"):
        module.unlink()
    with pytest.raises(FileNotFoundError, match=r"no extension module at .*gone/.*\.so: an incomplete build .*; "
                                                r"rebuild it with flexarm.build or gen-arm$"):
        flexarm.load(copy)


def test_gen_arm_summary_and_standalone_c(tmp_path, capsys):
    assert gen_arm(["--links", "2", "--modes", "1", "--out", str(tmp_path / "b"), "--emit-c",
                    str(tmp_path / "c"), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "dof          4: q1, d1_y1, q2, d2_y1" in printed and "operations   " in printed
    main = tmp_path / "c" / "main.c"
    main.write_text('#include <stdio.h>\n#include "fa_arm_2link_1y.h"\n#include "fa_arm_2link_1y_parameters.h"\n'
                    "int main(void) { double x[4] = {0.1, 0.001, 0.2, 0.0}, xd[4] = {0}, tau[2] = {0.1, 0}, a[4];\n"
                    "  int s = fa_arm_2link_1y_accel(x, xd, tau, fa_arm_2link_1y_PARAMETERS, a);\n"
                    '  printf("%d %.17g %.17g %.17g %.17g\\n", s, a[0], a[1], a[2], a[3]); return 0; }\n')
    sources = sorted(str(p) for p in (tmp_path / "c").glob("*.c"))
    subprocess.run([*compiler_command(), "-O2", "-std=c99", *sources, "-lm", "-o", str(tmp_path / "demo")],
                   check=True)
    status, *values = subprocess.run([str(tmp_path / "demo")], capture_output=True, text=True,
                                     check=True).stdout.split()
    model = flexarm.build(SMALL, build_dir=tmp_path / "b")
    assert status == "0"
    np.testing.assert_allclose([float(v) for v in values],
                               model.accel([0.1, 0.001, 0.2, 0.0], np.zeros(4), [0.1, 0.0]), rtol=1e-12)


def test_gen_arm_rotary_inertia_option_builds_that_convention(tmp_path, capsys):
    for convention in ("paper", "absolute"):
        assert gen_arm(["--links", "1", "--modes", "1", "--rotary-inertia", convention, "--out",
                        str(tmp_path), "--quiet"]) == 0
        location = Path(capsys.readouterr().out.split("location")[1].split()[0])
        manifest = json.loads((location / "manifest.json").read_text())
        assert manifest["key_document"]["key_material"]["structure"]["rotary_inertia"] == convention


def test_gen_arm_reports_a_bad_robot_file(tmp_path, capsys):
    bad = tmp_path / "arm.toml"
    bad.write_text('name = "x"\ngravity = [0, 0, -9.81]\n[[joints]]\n[[links]]\nlenght = 0.5\n')
    assert gen_arm(["--robot", str(bad), "--out", str(tmp_path)]) == 2
    assert "arm.toml: links[1].lenght: unknown key 'lenght' (did you mean 'length'?)" in capsys.readouterr().err


def test_gen_arm_reports_an_unusable_build_directory(tmp_path, capsys):
    """--out under a regular file (like a read-only one) used to end in an OSError's traceback."""
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert gen_arm(["--links", "1", "--modes", "1", "--out", str(blocker / "build"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gen-arm: error: ") and f"Not a directory: '{blocker / 'build'}'" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("options, named", [
    (["--links", "4"], "--links"),
    (["--modes", "0"], "--modes"),
    (["--families", "y,z"], "--families"),
    (["--links", "3", "--modes", "2", "--families", "z"], "--links, --modes, --families"),
    (["--rotary-inertia", "paper"], "--rotary-inertia"),
])
def test_gen_arm_rejects_arm_options_with_a_robot_file(tmp_path, capsys, options, named):
    with pytest.raises(SystemExit) as stop:
        gen_arm(["--robot", str(tmp_path / "arm.toml"), *options, "--out", str(tmp_path)])
    assert stop.value.code == 2
    assert (f"gen-arm: error: --robot excludes {named}: the description gives the links, their modes "
            f"and families, and the rotary-inertia convention") in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []  # rejected before anything was read or built


def _gen_arm_elsewhere(arguments: list[str]) -> str:
    """gen-arm in a fresh interpreter, its output: whatever loading a -ffast-math build does to the
    process's floating-point state stays out of the test process."""
    return subprocess.run([sys.executable, "-m", "flexarm.cli", *arguments], capture_output=True,
                          text=True, check=True).stdout


@pytest.mark.parametrize("option", ["--fast-math", "--native"])
def test_compiler_options_have_their_own_build(tmp_path, option):
    arguments = ["--links", "1", "--modes", "1", "--out", str(tmp_path), "--quiet"]
    out = _gen_arm_elsewhere(arguments) + _gen_arm_elsewhere([*arguments, option])
    locations = [line.split()[-1] for line in out.splitlines() if line.startswith("location")]
    assert len(set(locations)) == 2
    flags = json.loads((Path(locations[1]) / "manifest.json").read_text())["key_document"]["toolchain"]["flags"]
    assert {"--fast-math": "-ffast-math", "--native": "-march=native"}[option] in flags



def test_a_fast_math_build_leaves_the_loading_process_with_its_subnormal_numbers(tmp_path):
    """gcc links crtfastmath.o into a -ffast-math link (before gcc 13 even with -shared); its
    constructor would set flush-to-zero and denormals-are-zero for the user's whole process."""
    script = (f"import sys, flexarm; from flexarm.compile import CompilerOptions\n"
              f"tiny = sys.float_info.min\n"
              f"before = tiny / 2 > 0 and tiny * 2**-40 * 2**40 == tiny\n"
              f"options = CompilerOptions(flags=CompilerOptions().flags + ('-ffast-math',))\n"
              f"flexarm.build(flexarm.default_arm(1, 1), build_dir={str(tmp_path)!r}, options=options)\n"
              f"after = tiny / 2 > 0 and tiny * 2**-40 * 2**40 == tiny\n"
              f"print(before, after)\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["True", "True"], out
