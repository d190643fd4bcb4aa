"""FMU export: a built :class:`~flexarm.model.Model` -> an FMI 2.0 FMU for any simulation tool.

The stage after "load": in comes a built model (its C sources in its build directory, its structure
and the parameter values of its robot), out comes ``PATH.fmu``, a zip holding

- ``modelDescription.xml``: Model Exchange and Co-Simulation of one binary; the variables with units,
  descriptions, causality, variability and initial attributes, and the ModelStructure (outputs,
  derivatives, initial unknowns with their dependencies);
- ``binaries/<platform>/<identifier>.so``: the model's C and the FMI wrapper
  (``templates/fmu.c.tmpl``) linked by the compile stage (:func:`flexarm.compile.build_library`, the
  same recipe and content-hashed cache as the model's extension), with no Python in it;
- ``sources/``: every C file and header of that binary, so that it can be rebuilt elsewhere, with the
  FMI 2.0 headers (``fmi2Functions.h``, ``fmi2FunctionTypes.h``, ``fmi2TypesPlatform.h``, written out
  by flexarm from the Modelica Association's fmi-standard, 2-clause BSD licence) and
  ``documentation/licenses/fmi2_LICENSE.txt``, that licence.

Variables (:func:`fmu_variables`), all derived from the structure and the parameter table: ``time``;
the states y = [x, xd] named by the coordinates (``q1``, ``d1_y1``, ... and ``q1_dot``, ...), outputs
that the importer may start elsewhere (initial="exact", 0 by default); their derivatives
``der(q1)``, ...; the joint torques ``tau1``, ... as inputs; the base-frame tip position of every link
(``tip1_x``, ...) and every link's tip deflection per mode family (``deflection1_y``: the sum of the
link's y modes, which are tip-normalised) as outputs; every entry of ``p`` whose kind is
:attr:`~flexarm.parameter_table.ParameterKind.tunable` as a tunable parameter, every other entry (the
modal integrals and what the modes are solved from) as a constant; and ``rtol``, ``atol``, the
tolerances of the Co-Simulation's DOP853 (``fmi2SetupExperiment``'s tolerance, when defined, sets
``rtol``). FMPy is not needed to export, only to simulate or validate the result (the ``fmu`` extra).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import platform
import sys
import uuid
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from string import Template

from . import __version__
from .compile import CompilerOptions, CSources, build_library
from .model import require_model
from .parameter_table import parameter_table
from .results import _FAMILY_UNITS as FAMILY_UNITS   # the unit of a coordinate of each family
from .robot import FAMILIES
from .robot_toml import ANGLE_TOLERANCE
from .structure import c_prefix

FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
"""The FMI 2.0 headers flexarm ships (templates/), from the Modelica Association's fmi-standard."""

FMI_LICENSE = "fmi2_LICENSE.txt"
"""Their 2-clause BSD licence, copied into every FMU."""

DEFAULT_RTOL = 1e-8
"""Default relative tolerance of the Co-Simulation's DOP853 (the parameter ``rtol``)."""

DEFAULT_ATOL = 1e-10
"""Default absolute tolerance of the Co-Simulation's DOP853 (the parameter ``atol``)."""

BASE_UNITS = {"kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "rad": {"rad": 1},
              "N": {"kg": 1, "m": 1, "s": -2}}
"""The unit words of the parameter table and the coordinates in FMI's base units (``BaseUnit``)."""


def base_unit(unit: str) -> dict[str, int]:
    """The exponents of the SI base units of a unit written as the parameter table writes them:
    words with an optional ``^n``, separated by spaces, at most one ``/`` (e.g. ``"N m s/rad"``,
    ``"m/s^2"``); ``"1"`` is dimensionless. ValueError naming the unit for any other word."""
    exponents: dict[str, int] = {}
    numerator, _, denominator = unit.partition("/")
    for sign, part in ((1, numerator), (-1, denominator)):
        for word in part.split():
            name, _, power = word.partition("^")
            if word == "1":
                continue
            if name not in BASE_UNITS or not (power or "1").lstrip("-").isdigit():
                raise ValueError(f"FMU export: unit {unit!r}: {word!r} is not one of {sorted(BASE_UNITS)} "
                                 "with an optional ^n")
            for base, exponent in BASE_UNITS[name].items():
                exponents[base] = exponents.get(base, 0) + sign * int(power or "1") * exponent
    return {base: exponent for base, exponent in exponents.items() if exponent}


@dataclass(frozen=True)
class Variable:
    """One scalar variable of the FMU; its value reference is its position in :func:`fmu_variables`.

    Attributes
    ----------
    name, description : str
    kind : str
        What the C wrapper reads or writes: TIME, STATE, DERIVATIVE, INPUT, TIP, DEFLECTION,
        PARAMETER, CONSTANT, RTOL or ATOL.
    index : int
        Position in the wrapper's array of that kind (y, tau, tips, deflections, p).
    causality, variability : str
        FMI 2.0 attributes.
    initial : str or None
        FMI 2.0 ``initial``; None: the default of the causality and variability.
    start : float or None
    unit : str or None
    derivative_of : int or None
        Value reference of the state this variable is the derivative of.
    dependencies : tuple of int or None
        Value references of the states and inputs an output or derivative depends on; None: all.
    """

    name: str
    description: str
    kind: str
    index: int
    causality: str
    variability: str
    initial: str | None = None
    start: float | None = None
    unit: str | None = None
    derivative_of: int | None = None
    dependencies: tuple[int, ...] | None = None
    range: Range | None = None


@dataclass(frozen=True)
class Range:
    """The values a tunable parameter may take: the robot description's rule for its field
    (src/flexarm/robot.py), which the FMU checks in fmi2SetReal as :func:`flexarm.build` checks a
    robot, so that a tuned model is one a description could have given."""

    rule: str                    # the description's wording, e.g. "must be a positive number"
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False       # low itself is excluded
    infinite: bool = False       # +inf is allowed (a torque limit: none)


_ANY = Range("must be a finite number")
_POSITIVE = Range("must be a positive number", 0.0, low_open=True)
_NON_NEGATIVE = Range("must be a non-negative number", 0.0)
_ANGLE = Range("must be an angle in radians in [-pi, pi]", -math.pi - ANGLE_TOLERANCE, math.pi + ANGLE_TOLERANCE)

TUNABLE_RANGES = {
    "d{i}": _ANY, "theta0{i}": _ANGLE, "N{i}": _POSITIVE, "b{i}": _NON_NEGATIVE, "tauc{i}": _NON_NEGATIVE,
    "vc{i}": _POSITIVE, "taus{i}": _NON_NEGATIVE, "vs{i}": _POSITIVE,
    "taumax{i}": Range("must be a positive number (or inf: no limit)", 0.0, low_open=True, infinite=True),
    "k{i}": _POSITIVE, "c{i}": _NON_NEGATIVE, "gx": _ANY, "gy": _ANY, "gz": _ANY}
"""The range of every tunable parameter kind, by name pattern (a test checks that none is missing).
A joint stiffness stays positive: 0 would be a rigid joint, another structure."""


TUNABLE_ORDERINGS = (
    ("taus{i}", "tauc{i}", "the breakaway torque must be at least the Coulomb friction: below it the "
     "friction would rise away from rest, not fall as a Stribeck curve does"),)
"""(kind, kind, rule): tunable parameters of one joint whose values the robot description orders (the
first >= the second, as :class:`~flexarm.robot.Joint` checks them). fmi2SetReal takes them one at a
time, so the FMU checks the pair where it evaluates (leaving initialisation, each step, each
derivative) rather than on each set."""


@dataclass(frozen=True)
class Ordering:
    """One ordered pair of entries of p: ``p[high] >= p[low]``, or fmi2Error with ``rule``."""

    high: int
    low: int
    high_name: str
    low_name: str
    rule: str


def orderings(model) -> tuple[Ordering, ...]:
    """The :data:`TUNABLE_ORDERINGS` of every joint whose entries are both in the model's p."""
    table, pairs = parameter_table(model.structure), []
    for link in range(1, model.n_links + 1):
        for high, low, rule in TUNABLE_ORDERINGS:
            try:
                positions = table.position(high, link), table.position(low, link)
            except ValueError:        # the joint has no such pair (no Stribeck friction)
                continue
            pairs.append(Ordering(*positions, *(table.entries[k].name for k in positions), rule))
    return tuple(pairs)


def _deflections(model) -> list[tuple[int, str, tuple[int, ...]]]:
    """(link, family, coordinate indices) of each link's modes of each family it has."""
    rows = []
    for link in range(1, model.n_links + 1):
        for family in FAMILIES:
            members = tuple(k for k, (i, f) in enumerate(zip(model.coordinate_links, model.coordinate_families))
                            if i == link and f == family)
            if members:
                rows.append((link, family, members))
    return rows


def fmu_variables(model, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL) -> tuple[Variable, ...]:
    """The FMU's variables in value-reference order: time, the states, their derivatives, the inputs,
    the tip outputs, the deflection outputs, the entries of p, the tolerances."""
    n, units = model.ndof, [FAMILY_UNITS[f] for f in model.coordinate_families]
    state = 1                                  # value reference of y[0]
    x_refs = tuple(range(state, state + n))
    variables = [Variable("time", "simulation time", "TIME", 0, "independent", "continuous", unit="s")]
    for k, (name, unit) in enumerate(zip(model.coordinates, units)):
        variables.append(Variable(name, _coordinate_meaning(model, k), "STATE", k, "output", "continuous",
                                  "exact", 0.0, unit, dependencies=(state + k,)))
    for k, (name, unit) in enumerate(zip(model.coordinates, units)):
        variables.append(Variable(f"{name}_dot", f"rate of {name}", "STATE", n + k, "output", "continuous",
                                  "exact", 0.0, f"{unit}/s", dependencies=(state + n + k,)))
    for k, name in enumerate((*model.coordinates, *(f"{c}_dot" for c in model.coordinates))):
        unit = units[k % n] + ("/s" if k < n else "/s^2")
        dependencies = (state + n + k,) if k < n else None
        variables.append(Variable(f"der({name})", f"time derivative of {name}", "DERIVATIVE", k, "local",
                                  "continuous", unit=unit, derivative_of=state + k, dependencies=dependencies))
    for j in range(model.n_links):
        variables.append(Variable(f"tau{j + 1}", f"torque of joint {j + 1} (saturated at its torque limit, "
                                  "when it has one)", "INPUT", j, "input", "continuous", start=0.0, unit="N m"))
    for i in range(model.n_links):
        for a, axis in enumerate("xyz"):
            variables.append(Variable(f"tip{i + 1}_{axis}", f"base-frame {axis} of the deformed tip of link "
                                      f"{i + 1}", "TIP", 3 * i + a, "output", "continuous", unit="m",
                                      dependencies=x_refs))
    for row, (link, family, members) in enumerate(_deflections(model)):
        variables.append(Variable(f"deflection{link}_{family}", f"tip deflection of link {link} by its "
                                  f"{family} modes (their sum: the modes are tip-normalised)", "DEFLECTION",
                                  row, "output", "continuous", unit=FAMILY_UNITS[family],
                                  dependencies=tuple(state + k for k in members)))
    for index, (entry, value) in enumerate(zip(parameter_table(model.structure).entries, model.parameters)):
        if entry.kind.tunable:
            variables.append(Variable(entry.name, entry.meaning, "PARAMETER", index, "parameter", "tunable",
                                      "exact", float(value), entry.unit, range=TUNABLE_RANGES[entry.kind.name]))
        else:
            variables.append(Variable(entry.name, entry.meaning + " (fixed: depends on the mode shapes; "
                                      "export the FMU of a new robot to change it)", "CONSTANT", index,
                                      "local", "constant", "exact", float(value), entry.unit))
    variables.append(Variable("rtol", "Co-Simulation: relative tolerance of DOP853 in fmi2DoStep", "RTOL", 0,
                              "parameter", "tunable", "exact", float(rtol), "1"))
    variables.append(Variable("atol", "Co-Simulation: absolute tolerance of DOP853 in fmi2DoStep (every "
                              "state)", "ATOL", 0, "parameter", "tunable", "exact", float(atol), "1"))
    _check_names(variables)
    return tuple(variables)


def _coordinate_meaning(model, k: int) -> str:
    family, link = model.coordinate_families[k], model.coordinate_links[k]
    if family == "joint":
        return f"angle of joint {link} (hub angle)"
    return f"amplitude of a {family} mode of link {link} (its tip value)"


def _check_names(variables) -> None:
    seen = set()
    for variable in variables:
        if variable.name in seen:
            raise ValueError(f"FMU variable name {variable.name!r} is used twice (a parameter named like a "
                             "coordinate or an output)")
        seen.add(variable.name)


def identifier(model, guid: str) -> str:
    """The FMU's modelIdentifier (the name of its shared library): the model's C prefix and the first
    8 hex digits of its GUID, e.g. ``fa_paper_2link_1429a200``. Robots may share a name (the paper's
    arm in both rotary-inertia conventions); a tool that loads two FMUs of one identifier mixes up
    their libraries, so the identifier follows the GUID: another model, another identifier; the same
    export, the same identifier. A C identifier and an FMI modelIdentifier (letters, digits, '_')."""
    return c_prefix(model.robot.name) + guid.strip("{}").replace("-", "")[:8]


def fmi_platform() -> str:
    """The FMI 2.0 name of this platform's binaries folder (linux64, darwin64, ...)."""
    bits = "64" if sys.maxsize > 2 ** 32 else "32"
    for prefix, name in (("linux", "linux"), ("darwin", "darwin")):
        if sys.platform.startswith(prefix):
            return name + bits
    raise RuntimeError(f"FMU export: no FMI binaries folder for platform {sys.platform} ({platform.machine()})")


def _number(value: float) -> str:
    """A float as C and XML read it back exactly."""
    text = repr(float(value))
    if text in ("inf", "-inf", "nan"):
        raise ValueError(f"FMU export: a start value {text} cannot be written to modelDescription.xml")
    return text


def _model_files(model) -> tuple[str, str, list[tuple[str, str]], tuple[str, ...]]:
    """The model's header name, header text, (file name, text) of its translation units, and the
    names of its cold ones (compiled at the lower level, as in the model's build)."""
    directory = model.info.directory
    manifest = json.loads((directory / "manifest.json").read_text())
    header = manifest["header"]
    sources = [(name, (directory / name).read_text()) for name in manifest["sources"]]
    return header, (directory / header).read_text(), sources, tuple(manifest["cold_sources"])


def _template(name: str) -> str:
    return resources.files("flexarm.templates").joinpath(name).read_text()


def _guid(model, variables, rtol: float, atol: float) -> str:
    """A GUID from everything the FMU's interface and binary depend on (the same export, the same GUID)."""
    document = json.dumps({"model": model.info.key, "variables": [dataclasses.asdict(v) for v in variables],
                           "rtol": rtol, "atol": atol, "wrapper": _template("fmu.c.tmpl")}, sort_keys=True)
    return "{" + str(uuid.UUID(hashlib.sha256(document.encode()).hexdigest()[:32])) + "}"


def wrapper_source(model, variables, guid: str) -> str:
    """The C of the FMI 2.0 functions of ``model`` (templates/fmu.c.tmpl filled in)."""
    header_name = _model_files(model)[0]
    rows = _deflections(model)
    first, modes = [0], []
    for _, _, members in rows:
        modes.extend(members)
        first.append(len(modes))
    table = ",\n".join(f'    {{"{v.name}", {v.kind}, {v.index}, {_c_range(v.range)}}}' for v in variables)
    defaults = "\n".join(f"    {_number(value)}, /* {name} */"
                          for name, value in zip(model.parameter_names, model.parameters))
    tolerances = {v.kind: v.start for v in variables if v.kind in ("RTOL", "ATOL")}
    ordered = orderings(model)
    ordering_table = ",\n".join(f'    {{{o.high}, {o.low}, "{o.high_name}", "{o.low_name}", "{o.rule}"}}'
                                for o in ordered)
    return Template(_template("fmu.c.tmpl")).substitute(
        version=__version__, name=model.robot.name, key=model.info.key, identifier=identifier(model, guid),
        prefix=model.c_prefix, header_name=header_name, n_variables=len(variables), guid=guid,
        variable_table=table, n_deflections_plus_one=len(first), deflection_first=", ".join(map(str, first)),
        n_deflection_modes=max(len(modes), 1), deflection_modes=", ".join(map(str, modes)) or "0",
        default_parameters=defaults or "    0.0 /* no parameters */", n_orderings=len(ordered),
        n_ordering_rows=max(len(ordered), 1), ordering_table=ordering_table or '    {0, 0, "", "", ""}',
        rtol=_number(tolerances["RTOL"]), atol=_number(tolerances["ATOL"]))


def _c_range(bounds: Range | None) -> str:
    """The range fields of a C variable_t row (a variable without a range: any finite value)."""
    bounds = _ANY if bounds is None else bounds
    return (f'{_c_double(bounds.low)}, {_c_double(bounds.high)}, {int(bounds.low_open)}, '
            f'{int(bounds.infinite)}, "{bounds.rule}"')


def _c_double(value: float) -> str:
    return "-HUGE_VAL" if value == -math.inf else "HUGE_VAL" if value == math.inf else _number(value)


def fmu_sources(model, variables, guid: str) -> CSources:
    """Every C file and header of the FMU's binary: the model's (its cold units cold, as in the
    model's build) and the FMI wrapper."""
    header_name, header, sources, cold = _model_files(model)
    wrapper = (identifier(model, guid) + "_fmi2.c", wrapper_source(model, variables, guid))
    headers = tuple((name, _template(name)) for name in FMI_HEADERS)
    return CSources(name=model.robot.name, header_name=header_name, header=header,
                    sources=(*sources, wrapper), cdef="", headers=headers, cold_sources=cold)


def _units_used(variables) -> list[str]:
    return sorted({v.unit for v in variables if v.unit})


def model_description(model, variables, guid: str, source_files) -> str:
    """The text of modelDescription.xml (FMI 2.0) for ``variables``."""
    name = identifier(model, guid)
    root = ET.Element("fmiModelDescription", fmiVersion="2.0", modelName=model.robot.name, guid=guid,
                      description=f"flexarm model of the arm {model.robot.name!r}: {model.n_links} links, "
                                  f"{model.ndof} coordinates ({', '.join(model.coordinates)})",
                      generationTool=f"flexarm {__version__}", variableNamingConvention="structured",
                      numberOfEventIndicators="0")
    common = {"modelIdentifier": name, "canNotUseMemoryManagementFunctions": "true",
              "canGetAndSetFMUstate": "false", "canSerializeFMUstate": "false",
              "providesDirectionalDerivative": "false"}
    for kind, extra in (("ModelExchange", {"completedIntegratorStepNotNeeded": "true"}),
                        ("CoSimulation", {"canHandleVariableCommunicationStepSize": "true"})):
        element = ET.SubElement(root, kind, {**common, **extra})
        files = ET.SubElement(element, "SourceFiles")
        for file_name in source_files:
            ET.SubElement(files, "File", name=file_name)
    unit_definitions = ET.SubElement(root, "UnitDefinitions")
    for unit in _units_used(variables):
        element = ET.SubElement(unit_definitions, "Unit", name=unit)
        exponents = base_unit(unit)
        if exponents:
            ET.SubElement(element, "BaseUnit", {k: str(v) for k, v in exponents.items()})
    categories = ET.SubElement(root, "LogCategories")
    ET.SubElement(categories, "Category", name="logStatusError", description="errors: a non-finite state, "
                  "a failed step, a call in the wrong state")
    rtol = next(v.start for v in variables if v.kind == "RTOL")
    ET.SubElement(root, "DefaultExperiment", startTime="0.0", tolerance=_number(rtol))
    model_variables = ET.SubElement(root, "ModelVariables")
    for reference, variable in enumerate(variables):
        model_variables.append(_scalar_variable(reference, variable))
    _model_structure(ET.SubElement(root, "ModelStructure"), variables)
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _scalar_variable(reference: int, variable: Variable) -> ET.Element:
    attributes = {"name": variable.name, "valueReference": str(reference), "description": variable.description,
                  "causality": variable.causality, "variability": variable.variability}
    if variable.initial is not None:
        attributes["initial"] = variable.initial
    element = ET.Element("ScalarVariable", attributes)
    real = {}
    if variable.start is not None:
        real["start"] = _number(variable.start)
    if variable.unit:
        real["unit"] = variable.unit
    if variable.derivative_of is not None:
        real["derivative"] = str(variable.derivative_of + 1)
    if variable.range is not None and variable.range.low > -math.inf:
        real["min"] = _number(variable.range.low)
    if variable.range is not None and variable.range.high < math.inf:
        real["max"] = _number(variable.range.high)
    ET.SubElement(element, "Real", real)
    return element


def _unknown(parent, reference: int, variable: Variable) -> None:
    attributes = {"index": str(reference + 1)}
    if variable.dependencies is not None:
        attributes["dependencies"] = " ".join(str(d + 1) for d in variable.dependencies)
    ET.SubElement(parent, "Unknown", attributes)


def _model_structure(structure: ET.Element, variables) -> None:
    """Outputs, Derivatives and InitialUnknowns (indices are 1-based value references + 1)."""
    outputs, derivatives, initial = (ET.SubElement(structure, tag)
                                     for tag in ("Outputs", "Derivatives", "InitialUnknowns"))
    for reference, variable in enumerate(variables):
        if variable.causality == "output":
            _unknown(outputs, reference, variable)
        if variable.kind == "DERIVATIVE":
            _unknown(derivatives, reference, variable)
    for reference, variable in enumerate(variables):   # calculated outputs and the derivatives
        if (variable.causality == "output" and variable.initial is None) or variable.kind == "DERIVATIVE":
            ET.SubElement(initial, "Unknown", index=str(reference + 1))


def export_fmu(model, path, *, build_dir=None, options: CompilerOptions | None = None, progress=None,
               rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL) -> Path:
    """Write the FMI 2.0 FMU (Model Exchange and Co-Simulation) of a built model.

    Parameters
    ----------
    model : Model
        A model from :func:`flexarm.build` or :func:`flexarm.load`; the FMU starts with its
        parameters (those of ``model.robot``).
    path : path
        The ``.fmu`` file to write (its folders are created).
    build_dir : path, optional
        Where the FMU's binary is built and cached; default: beside the model's build directory.
    options : CompilerOptions, optional
        Compiler and flags of the binary.
    progress : callable(str), optional
        Receives a line per stage.
    rtol, atol : float
        Start values of the Co-Simulation's tolerances (the parameters ``rtol``, ``atol``).

    Returns
    -------
    Path
        ``path``.
    """
    require_model(model, "export_fmu()")
    path = Path(path)
    if path.suffix != ".fmu":
        raise ValueError(f"export_fmu: the path must end in .fmu, got {str(path)!r}")
    for name, value in (("rtol", rtol), ("atol", atol)):
        if not (isinstance(value, (int, float)) and 0.0 < value < float("inf")):
            raise ValueError(f"export_fmu: {name} must be a finite number > 0, got {value!r}")
    variables = fmu_variables(model, rtol, atol)
    guid = _guid(model, variables, rtol, atol)
    sources = fmu_sources(model, variables, guid)
    texts = [sources.header, *(t for _, t in sources.sources), *(t for _, t in sources.headers)]
    material = {"fmu_sources": hashlib.sha256("\0".join(texts).encode()).hexdigest(),
                "cold_sources": list(sources.cold_sources)}
    root = Path(build_dir) if build_dir is not None else model.info.directory.parent
    built = build_library(f"{model.robot.name}-fmu", identifier(model, guid), material, lambda: sources, root,
                          options, progress)
    description = model_description(model, variables, guid, [name for name, _ in sources.sources])
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("modelDescription.xml", description)
        archive.write(built.module_path, f"binaries/{fmi_platform()}/{built.module_path.name}")
        for name, text in (*sources.headers, (sources.header_name, sources.header), *sources.sources):
            archive.writestr(f"sources/{name}", text)
        archive.writestr(f"documentation/licenses/{FMI_LICENSE}", _template(FMI_LICENSE))
    return path
