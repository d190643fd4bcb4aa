"""The FMU export (flexarm.export_fmu, gen-arm --fmu) against FMPy, an independent FMI importer.

FMPy validates each FMU's modelDescription.xml (schema, names, ModelStructure, start values, units)
and simulates the paper's experiment with its own drivers: Model Exchange under its CVode, and
Co-Simulation stepping the FMU's DOP853; both are compared with :func:`flexarm.simulate` (scipy's
DOP853 at a tight tolerance). A parameter set through FMI is compared with ``model.with_parameters``.
The C and C++ programs that use the emitted header and the FMU's functions are in test_embedding.py.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import flexarm
import flexarm.fmu
from flexarm import cli
from flexarm.experiment import RATE, T_FINAL, paper_robot, paper_torque
from flexarm.parameter_table import parameter_table

fmpy = pytest.importorskip("fmpy", reason="the FMU tests need FMPy (pip install flexarm[test])")
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Model, FMU2Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from conftest import BUILD_DIR  # noqa: E402

pytestmark = pytest.mark.compiles
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def exported(built_model, tmp_path_factory):
    """``exported(robot) -> (model, path of its FMU)``, each exported once per session."""
    cache, directory = {}, tmp_path_factory.mktemp("fmus")

    def export(robot):
        if robot not in cache:
            model = built_model(robot)
            path = directory / f"{len(cache)}-{robot.name}.fmu"   # two robots may share a name
            cache[robot] = model, flexarm.export_fmu(model, path)
        return cache[robot]
    return export


def input_signal(torque):
    """The bang-bang TorqueTable as FMPy's input signal: two rows at every switch (the values before
    and after), so that FMPy makes each switch an input event (ME) or a communication point (CS)."""
    rows = []
    for k, (t, value) in enumerate(zip(torque.times, torque.values)):
        if k:
            rows.append((t, *torque.values[k - 1]))
        rows.append((t, *value))
    rows.append((T_FINAL, *torque.values[-1]))
    names = [("time", float)] + [(f"tau{j + 1}", float) for j in range(torque.n_links)]
    return np.array(rows, dtype=names)


def at_times(result, t):
    """Rows of an FMPy result at the times t (the last row of each time: after an event)."""
    rows = [np.flatnonzero(np.isclose(result["time"], tk, rtol=0.0, atol=1e-12))[-1] for tk in t]
    return result[rows]


# --- Must-show 1: fmpy.validate_fmu -------------------------------------------------------------

@pytest.mark.parametrize("robot_name", ["default", "flexible_2link", "spatial_rigid_4link"])
def test_fmpy_finds_no_problem(robot_name, request, exported):
    robot = flexarm.default_robot() if robot_name == "default" else request.getfixturevalue(robot_name)
    model, path = exported(robot)
    assert validate_fmu(str(path)) == []
    description = fmpy.read_model_description(str(path))
    assert description.modelExchange and description.coSimulation
    assert len(description.derivatives) == 2 * model.ndof
    states = [d.variable.derivative.name for d in description.derivatives]
    assert states == [*model.coordinates, *(f"{c}_dot" for c in model.coordinates)]
    inputs = [v.name for v in description.modelVariables if v.causality == "input"]
    assert inputs == [f"tau{j + 1}" for j in range(model.n_links)]
    variables = {v.name: v for v in description.modelVariables}
    for entry, value in zip(parameter_table(model.structure).entries, model.parameters):
        variable = variables[entry.name]
        assert float(variable.start) == value
        assert variable.unit == entry.unit and variable.description.startswith(entry.meaning)
        assert (variable.causality, variable.variability) == (
            ("parameter", "tunable") if entry.kind.tunable else ("local", "constant"))
    assert variables["gz"].causality == "parameter" and variables["gz"].unit == "m/s^2"


def test_fmu_carries_sources_headers_and_licence(exported):
    model, path = exported(flexarm.default_robot())
    names = zipfile.ZipFile(path).namelist()
    binary = f"binaries/linux64/{fmpy.read_model_description(str(path)).coSimulation.modelIdentifier}.so"
    assert binary in names and "modelDescription.xml" in names
    assert "documentation/licenses/fmi2_LICENSE.txt" in names
    for header in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"):
        assert f"sources/{header}" in names
    in_model_directory = {p.name for p in model.info.directory.iterdir()
                          if p.suffix in (".c", ".h") and not p.name.startswith("_flexarm_")}
    assert {f"sources/{name}" for name in in_model_directory} <= set(names)
    licence = zipfile.ZipFile(path).read("documentation/licenses/fmi2_LICENSE.txt").decode()
    assert "2-Clause BSD License" in licence


def test_a_second_export_reuses_the_cached_binary(exported, tmp_path):
    model, _ = exported(flexarm.default_robot())
    messages = []
    flexarm.export_fmu(model, tmp_path / "again.fmu", progress=messages.append)
    assert any(m.startswith("cache hit") for m in messages)
    assert not any(m.startswith("compiling") for m in messages)


def test_the_fmu_compiles_the_models_cold_units_cold(exported, tmp_path):
    """The FMU's binary compiles the model's translation units as the model's build does: its
    cold ones (routines accel does not evaluate) with the cold flags (the lowered level), the rest
    and the FMI wrapper with the given flags; the cold list is in the binary's key."""
    model, _ = exported(flexarm.default_robot())
    messages = []
    flexarm.export_fmu(model, tmp_path / "again.fmu", progress=messages.append)
    (directory,) = [Path(m.removeprefix("cache hit: ")) for m in messages if m.startswith("cache hit: ")]
    fmu_manifest = json.loads((directory / "manifest.json").read_text())
    model_manifest = json.loads((model.info.directory / "manifest.json").read_text())
    cold = model_manifest["cold_sources"]
    assert cold and set(cold) < set(model_manifest["sources"])
    assert fmu_manifest["cold_sources"] == cold == fmu_manifest["key_document"]["key_material"]["cold_sources"]
    assert not any(name.endswith("_fmi2.c") for name in cold)


def _model_identifiers(path) -> tuple[str, str]:
    description = fmpy.read_model_description(str(path))
    return description.modelExchange.modelIdentifier, description.coSimulation.modelIdentifier


def test_two_models_of_one_name_have_two_model_identifiers(exported, tmp_path):
    """default_robot() and paper_robot() are both named paper-2link but differ (the rotary-inertia
    convention, another build key); a tool that loads both FMUs must not find one library name."""
    (default, default_path), (paper, paper_path) = exported(flexarm.default_robot()), exported(paper_robot())
    assert default.robot.name == paper.robot.name and default.info.key != paper.info.key
    (default_id, default_cs), (paper_id, paper_cs) = _model_identifiers(default_path), _model_identifiers(paper_path)
    assert default_id == default_cs and paper_id == paper_cs
    assert default_id != paper_id
    for name in (default_id, paper_id):
        assert re.fullmatch(r"fa_paper_2link_[0-9a-f]{8}", name) and name.isidentifier()
    again = flexarm.export_fmu(paper, tmp_path / "again.fmu")
    assert _model_identifiers(again) == (paper_id, paper_id)   # the same model, the same identifier


def test_a_model_with_other_parameter_values_has_another_identifier(exported):
    """Same structure and build key, other start values in the binary: another GUID, another identifier."""
    model, _ = exported(flexarm.default_robot())
    under_gravity = model.with_parameters(replace(model.robot, gravity=(0.0, -9.81, 0.0)))
    assert under_gravity.info.key == model.info.key

    def model_identifier(m):
        variables = flexarm.fmu.fmu_variables(m)
        return flexarm.fmu.identifier(m, flexarm.fmu._guid(m, variables, flexarm.fmu.DEFAULT_RTOL,
                                                          flexarm.fmu.DEFAULT_ATOL))
    assert model_identifier(under_gravity) != model_identifier(model)
    assert model_identifier(model) == _model_identifiers(exported(flexarm.default_robot())[1])[0]


# --- Must-show 2: FMPy on the paper's experiment -----------------------------------------------

@pytest.fixture(scope="module")
def experiment(exported):
    """The paper's model, its FMU and the reference flexarm.simulate (scipy DOP853, rtol 1e-11)."""
    model, path = exported(paper_robot())
    reference = flexarm.simulate(model, paper_torque(), T_FINAL, method="DOP853", rtol=1e-11, atol=1e-13,
                                 output_rate=RATE)
    return model, path, reference


@pytest.mark.parametrize("fmi_type, options", [
    ("ModelExchange", {"relative_tolerance": 1e-9}),            # FMPy's CVode (BDF)
    ("CoSimulation", {"start_values": {"rtol": 1e-11, "atol": 1e-13}}),   # the FMU's DOP853
])
def test_fmpy_reproduces_the_paper_experiment(fmi_type, options, experiment):
    model, path, reference = experiment
    outputs = ["q1", "q2", "deflection1_y", "deflection2_y"]
    result = fmpy.simulate_fmu(str(path), fmi_type=fmi_type, stop_time=T_FINAL, output_interval=1 / RATE,
                               input=input_signal(paper_torque()), output=outputs, **options)
    rows = at_times(result, reference.t)
    hub = np.column_stack([rows["q1"], rows["q2"]])
    deflection = np.column_stack([rows["deflection1_y"], rows["deflection2_y"]])
    assert np.abs(reference.q).max() > 1.0 and np.abs(reference.tip_deflection("y")).max() > 5e-3
    assert np.abs(hub - reference.q).max() <= 1e-6                               # rad
    assert np.abs(deflection - reference.tip_deflection("y")).max() <= 1e-6      # m


def test_an_initial_state_set_through_fmi_is_flexarm_simulates_x0(experiment):
    model, path, _ = experiment
    x0, xd0 = np.zeros(model.ndof), np.zeros(model.ndof)
    x0[model.coordinates.index("q2")], xd0[model.coordinates.index("q1")] = 0.3, 0.2
    x0[model.coordinates.index("d1_y1")] = 1e-3
    reference = flexarm.simulate(model, paper_torque(), 0.3, x0=x0, xd0=xd0, method="DOP853", rtol=1e-11,
                                 atol=1e-13, output_rate=RATE)
    result = fmpy.simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=0.3, output_interval=1 / RATE,
                               input=input_signal(paper_torque()), output=["q1", "q2", "d1_y1"],
                               start_values={"q2": 0.3, "q1_dot": 0.2, "d1_y1": 1e-3, "rtol": 1e-11,
                                             "atol": 1e-13})
    rows = at_times(result, reference.t)
    assert rows["q2"][0] == 0.3 and rows["d1_y1"][0] == 1e-3
    assert np.abs(rows["q1"] - reference.q[:, 0]).max() <= 1e-6
    assert np.abs(rows["d1_y1"] - reference.x[:, model.coordinates.index("d1_y1")]).max() <= 1e-6


# --- Must-show 4: a parameter through FMI == model.with_parameters -----------------------------

def _instance(path, kind, name="test", logger=None):
    description = fmpy.read_model_description(str(path))
    directory = fmpy.extract(str(path))
    cls = FMU2Model if kind == "ModelExchange" else FMU2Slave
    fmu = cls(guid=description.guid, unzipDirectory=directory, modelIdentifier=(
        description.modelExchange if kind == "ModelExchange" else description.coSimulation).modelIdentifier,
        instanceName=name)
    fmu.instantiate(loggingOn=True, callbacks=None) if logger is None else fmu.instantiate(
        loggingOn=True, callbacks=_callbacks(logger))
    references = {v.name: v.valueReference for v in description.modelVariables}
    return fmu, references


def _initialised(path, kind):
    """An instance of `kind` past fmi2ExitInitializationMode (start time 0, nothing tuned), logging
    into the returned list: (fmu, references, messages)."""
    messages = []
    fmu, references = _instance(path, kind, logger=messages)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, references, messages


def _callbacks(messages):
    """FMI callbacks whose logger appends (status, category, message) to `messages` (the FMU passes
    each message as the format, its '%' doubled, with no further arguments)."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    def log(environment, instance, status, category, message):
        messages.append((status, category.decode(), message.decode().replace("%%", "%")))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(log)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    messages.append(callbacks)   # keeps the ctypes callbacks alive
    return callbacks


def test_gravity_set_through_fmi_changes_the_dynamics_as_with_parameters(exported, rng):
    robot = flexarm.default_robot()
    model, path = exported(robot)
    changed = model.with_parameters(replace(robot, gravity=(0.0, -9.81, 0.0)))
    x, xd, tau = rng.normal(size=model.ndof) * 0.1, rng.normal(size=model.ndof), rng.normal(size=model.n_links)
    fmu, refs = _instance(path, "ModelExchange")
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([refs["gy"]], [-9.81])
    fmu.exitInitializationMode()
    fmu.enterContinuousTimeMode()
    fmu.setReal([refs[f"tau{j + 1}"] for j in range(model.n_links)], list(tau))
    fmu.setContinuousStates((fmpy.fmi2.fmi2Real * (2 * model.ndof))(*x, *xd), 2 * model.ndof)
    derivatives = (fmpy.fmi2.fmi2Real * (2 * model.ndof))()
    fmu.getDerivatives(derivatives, 2 * model.ndof)
    fmu.terminate()
    fmu.freeInstance()
    accel = changed.accel(x, xd, tau)
    assert np.array_equal(np.array(derivatives[model.ndof:]), accel)
    assert np.array_equal(np.array(derivatives[:model.ndof]), xd)
    assert np.abs(accel - model.accel(x, xd, tau)).max() > 1e-2   # the change matters


def test_a_parameter_set_in_co_simulation_gives_the_with_parameters_trajectory(experiment):
    model, path, _ = experiment
    robot = replace(paper_robot(), gravity=(0.0, -9.81, 0.0))   # the planar arm now moves under gravity
    reference = flexarm.simulate(model.with_parameters(robot), paper_torque(), T_FINAL, method="DOP853",
                                 rtol=1e-11, atol=1e-13, output_rate=RATE)
    result = fmpy.simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=T_FINAL, output_interval=1 / RATE,
                               input=input_signal(paper_torque()), output=["q1", "q2"],
                               start_values={"gy": -9.81, "rtol": 1e-11, "atol": 1e-13})
    rows = at_times(result, reference.t)
    hub = np.column_stack([rows["q1"], rows["q2"]])
    assert np.abs(hub - reference.q).max() <= 1e-6
    _, _, unchanged = experiment
    assert np.abs(reference.q - unchanged.q).max() > 0.1


def test_a_constant_cannot_be_set(exported):
    model, path = exported(flexarm.default_robot())
    messages = []
    fmu, refs = _instance(path, "CoSimulation", logger=messages)
    with pytest.raises(FMICallException):
        fmu.setReal([refs["l1"]], [0.7])
    errors = [m for m in messages if isinstance(m, tuple)]
    assert errors and "l1 = 0.69999999999999996: a constant of this model" in errors[-1][2]
    fmu.freeInstance()


@pytest.mark.parametrize("name", ["gy", "rtol"])
def test_a_tunable_parameter_is_refused_in_continuous_time_mode(exported, name):
    """FMI 2.0 (Model Exchange, the table of the calls allowed in each state, section 3.2.3): fmi2SetReal
    takes a tunable parameter in Initialization and Event Mode, in Continuous-Time Mode only
    continuous inputs. Event Mode takes it, Continuous-Time Mode takes the torques and refuses it with
    fmi2Error, naming the parameter and the mode."""
    model, path = exported(flexarm.default_robot())
    fmu, refs, messages = _initialised(path, "ModelExchange")
    fmu.setReal([refs[name]], [0.5])                 # Event Mode
    fmu.enterContinuousTimeMode()
    fmu.setReal([refs["tau1"]], [0.1])
    with pytest.raises(FMICallException, match=r"fmi2SetReal failed with status 3 \(error\)"):
        fmu.setReal([refs[name]], [0.25])
    assert _errors(messages)[-1] == (
        f"fmi2SetReal: {name} = 0.25: a tunable parameter cannot be set in Continuous-Time Mode (FMI 2.0 "
        "takes it in Initialization and Event Mode): call fmi2EnterEventMode first")
    assert fmu.getReal([refs[name]]) == [0.5]
    fmu.freeInstance()


# --- errors the FMI way -------------------------------------------------------------------------

def test_a_non_finite_input_fails_the_step_through_the_logger(exported):
    model, path = exported(flexarm.default_robot())
    fmu, refs, messages = _initialised(path, "CoSimulation")
    fmu.setReal([refs["tau1"]], [np.inf])
    with pytest.raises(FMICallException, match=r"fmi2DoStep failed with status 3 \(error\)"):
        fmu.doStep(0.0, 0.01)
    text = [m[2] for m in messages if isinstance(m, tuple)]
    assert text and "fmi2DoStep: from t = 0 s over 0.01 s: the acceleration or the state became non-finite" \
        in text[-1]
    fmu.freeInstance()


def test_a_nan_state_is_refused_through_the_logger(exported):
    model, path = exported(flexarm.default_robot())
    messages = []
    fmu, refs = _instance(path, "ModelExchange", logger=messages)
    with pytest.raises(FMICallException):
        fmu.setReal([refs["q1"]], [np.nan])
    assert "fmi2SetReal: q1 = nan: NaN" in [m[2] for m in messages if isinstance(m, tuple)][-1]
    fmu.freeInstance()


def test_export_errors_name_the_argument(exported, tmp_path):
    model, _ = exported(flexarm.default_robot())
    with pytest.raises(ValueError, match=r"export_fmu: the path must end in \.fmu"):
        flexarm.export_fmu(model, tmp_path / "arm.zip")
    with pytest.raises(ValueError, match="export_fmu: rtol must be a finite number > 0"):
        flexarm.export_fmu(model, tmp_path / "arm.fmu", rtol=0.0)
    with pytest.raises(TypeError, match=r"export_fmu\(\) needs a built flexarm.Model \(flexarm.build\(robot\) or "
                                        r"flexarm.load\(directory\)\), got a Robot"):   # an AttributeError before
        flexarm.export_fmu(model.robot, tmp_path / "arm.fmu")


# --- gen-arm --fmu, and FMPy only in the extras (Must-show 5) ------------------------------------

def test_gen_arm_writes_the_fmu(tmp_path, capsys):
    path = tmp_path / "arm.fmu"
    assert cli.main(["--links", "1", "--modes", "1", "--out", str(BUILD_DIR), "--quiet", "--fmu", str(path)]) == 0
    assert f"FMU          {path}" in capsys.readouterr().out
    assert validate_fmu(str(path)) == []


def test_gen_arm_refuses_an_fmu_path_without_the_suffix(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--fmu", "arm.zip"])
    assert "--fmu: the path must end in .fmu" in capsys.readouterr().err


def test_export_does_not_need_fmpy(exported, tmp_path):
    model, _ = exported(flexarm.default_robot())
    script = ("import sys; sys.modules['fmpy'] = None\n"   # any import of fmpy fails
              "import flexarm\n"
              f"model = flexarm.load({str(model.info.directory)!r})\n"
              f"flexarm.export_fmu(model, {str(tmp_path / 'arm.fmu')!r})\n")
    subprocess.run([sys.executable, "-c", script], check=True, cwd=tmp_path)
    assert validate_fmu(str(tmp_path / "arm.fmu")) == []


def test_the_readme_example_exports_and_simulates(exported, tmp_path, monkeypatch):
    readme = (ROOT / "README.md").read_text()
    block = readme.split("### FMU export", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    lines = block.strip().splitlines()
    assert len(lines) == 2 and "export_fmu" in lines[0] and "simulate_fmu" in lines[1]
    model, _ = exported(flexarm.default_robot())
    monkeypatch.chdir(tmp_path)
    namespace = {"flexarm": _BuiltDefault(model), "fmpy": fmpy}
    exec(block, namespace)
    result = namespace["result"]
    assert result["time"][-1] == pytest.approx(1.0) and abs(result["q1"][-1]) > 0.01   # tau1 = 0.1 moved it


class _BuiltDefault:
    """flexarm with build() returning the session's default model (the README builds it in ./build)."""

    def __init__(self, model):
        self.build = lambda: model
        self.export_fmu = flexarm.export_fmu


def test_fmpy_is_only_an_optional_dependency():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert not any(d.startswith("fmpy") for d in project["dependencies"])
    extras = project["optional-dependencies"]
    assert {name for name, deps in extras.items() if any(d.startswith("fmpy") for d in deps)} == {"fmu", "test"}


@pytest.mark.parametrize("unit, exponents", [
    ("N m s/rad", {"kg": 1, "m": 2, "s": -1, "rad": -1}), ("m/s^2", {"m": 1, "s": -2}),
    ("kg m^2", {"kg": 1, "m": 2}), ("1", {}), ("rad/m", {"rad": 1, "m": -1}), ("N/m", {"kg": 1, "s": -2}),
])
def test_units_are_written_in_si_base_units(unit, exponents):
    assert flexarm.fmu.base_unit(unit) == exponents


def test_every_unit_of_the_fmu_has_its_base_units(exported):
    _, path = exported(flexarm.default_robot())
    description = fmpy.read_model_description(str(path))
    units = {u.name: u for u in description.unitDefinitions}
    assert units["N m"].baseUnit.kg == 1 and units["N m"].baseUnit.m == 2 and units["N m"].baseUnit.s == -2
    assert {v.unit for v in description.modelVariables if v.unit} <= set(units)


def test_an_unknown_unit_word_is_named():
    with pytest.raises(ValueError, match="unit 'N furlong': 'furlong' is not one of"):
        flexarm.fmu.base_unit("N furlong")


# --- tunable parameters keep the description's rules ---------------------------------------------

def test_every_tunable_parameter_kind_has_its_range():
    from flexarm.parameter_table import PARAMETER_KINDS
    tunable = {kind.name for kind in PARAMETER_KINDS if kind.tunable}
    assert tunable == set(flexarm.fmu.TUNABLE_RANGES)


@pytest.fixture(scope="module")
def drive_fmu(exported):
    """A rigid one-link arm whose joint has a geared rotor, friction and a torque limit: every kind of
    joint parameter an FMU may tune."""
    from flexarm.arms import default_arm
    base = default_arm(1, 0)
    joint = replace(base.joints[0], theta0=0.1, rotor_inertia=1e-5, gear_ratio=50.0, viscous_friction=0.01,
                    coulomb_friction=0.02, stribeck_friction=0.05, torque_limit=2.0)
    return exported(replace(base, name="fmu-drive-1link", joints=(joint,)))


@pytest.mark.parametrize("name, value, rule", [
    ("N1", 0.0, "must be a positive number"),
    ("b1", -0.1, "must be a non-negative number"),
    ("vc1", -1e-3, "must be a positive number"),
    ("theta01", 4.0, "must be an angle in radians in [-pi, pi]"),
    ("taumax1", -2.0, "must be a positive number (or inf: no limit)"),
    ("gy", np.inf, "must be a finite number"),
])
def test_an_out_of_range_parameter_is_refused_by_its_rule(drive_fmu, name, value, rule):
    model, path = drive_fmu
    messages = []
    fmu, refs = _instance(path, "CoSimulation", logger=messages)
    with pytest.raises(FMICallException):
        fmu.setReal([refs[name]], [value])
    errors = [m[2] for m in messages if isinstance(m, tuple)]
    assert errors and errors[-1].startswith(f"fmi2SetReal: {name} = ") and errors[-1].endswith(f": {rule}")
    fmu.freeInstance()


def test_in_range_parameters_are_taken_and_described_with_their_bounds(drive_fmu):
    model, path = drive_fmu
    variables = {v.name: v for v in fmpy.read_model_description(str(path)).modelVariables}
    assert float(variables["N1"].min) == 0.0 and variables["N1"].max is None
    assert float(variables["theta01"].max) == pytest.approx(np.pi, abs=1e-5)
    assert variables["gy"].min is None
    fmu, refs = _instance(path, "CoSimulation")
    fmu.setReal([refs["taumax1"], refs["b1"], refs["theta01"]], [np.inf, 0.0, -np.pi])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    assert fmu.getReal([refs["taumax1"], refs["b1"], refs["theta01"]]) == [np.inf, 0.0, -np.pi]
    fmu.freeInstance()


def _errors(messages) -> list[str]:
    return [m[2] for m in messages if isinstance(m, tuple) and m[0] == 3]   # fmi2Error


def test_a_breakaway_torque_tuned_below_the_coulomb_friction_fails_initialisation(drive_fmu):
    """taus1 >= tauc1 (Joint's rule) is checked where the FMU evaluates, not in fmi2SetReal: the
    tuned pair is refused on leaving initialisation, naming both parameters."""
    model, path = drive_fmu
    messages = []
    fmu, refs = _instance(path, "CoSimulation", logger=messages)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([refs["taus1"]], [0.01])            # below tauc1 = 0.02: taken, checked later
    with pytest.raises(FMICallException):
        fmu.exitInitializationMode()
    assert _errors(messages)[-1] == (
        "fmi2ExitInitializationMode: taus1 = 0.01 is below tauc1 = 0.02: the breakaway torque must be at "
        "least the Coulomb friction: below it the friction would rise away from rest, not fall as a "
        "Stribeck curve does")
    fmu.freeInstance()


def test_the_friction_pair_may_be_tuned_one_at_a_time_and_is_checked_before_a_step(drive_fmu):
    model, path = drive_fmu
    fmu, refs, messages = _initialised(path, "CoSimulation")
    fmu.setReal([refs["tauc1"]], [0.1])             # above taus1 = 0.05 for now
    fmu.setReal([refs["taus1"]], [0.2])             # the pair is ordered again
    fmu.setReal([refs["tau1"]], [0.5])
    fmu.doStep(0.0, 0.01)
    fmu.setReal([refs["tauc1"]], [0.3])             # above taus1 = 0.2 at the step
    with pytest.raises(FMICallException, match=r"fmi2DoStep failed with status 3 \(error\)"):
        fmu.doStep(0.01, 0.01)
    assert _errors(messages)[-1].startswith("fmi2DoStep: taus1 = 0.20000000000000001 is below tauc1 = "
                                            "0.29999999999999999: the breakaway torque must be at least")
    assert fmu.getReal([refs["time"]]) == [0.01]    # the refused step did not advance
    fmu.freeInstance()


def test_model_exchange_checks_the_friction_pair_at_the_derivatives(drive_fmu):
    model, path = drive_fmu
    fmu, refs, messages = _initialised(path, "ModelExchange")
    fmu.setReal([refs["tauc1"]], [0.06])            # in event mode, above taus1 = 0.05
    fmu.enterContinuousTimeMode()
    derivatives = (fmpy.fmi2.fmi2Real * (2 * model.ndof))()
    with pytest.raises(FMICallException):
        fmu.getDerivatives(derivatives, 2 * model.ndof)
    assert _errors(messages)[-1].startswith("fmi2GetDerivatives: taus1 = 0.050000000000000003 is below "
                                            "tauc1 = 0.059999999999999998: the breakaway torque")
    fmu.freeInstance()


def test_only_joints_with_stribeck_friction_have_the_ordering(drive_fmu, exported):
    assert [(o.high_name, o.low_name) for o in flexarm.fmu.orderings(drive_fmu[0])] == [("taus1", "tauc1")]
    assert flexarm.fmu.orderings(exported(flexarm.default_robot())[0]) == ()
