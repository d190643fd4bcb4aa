"""The generator's own stages: derivation structure, CSE routines, C printing, and the compiled model
against the same expressions evaluated by Python."""
from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import sympy as sp

from flexarm import ModeCounts
from flexarm.arms import default_arm
from flexarm.build import generating_sources, key_material, model_meta, source_digest
from flexarm.generator import generate_sources
from flexarm.generator.c_printer import ArrayPrinter, paired_sincos, print_routine
from flexarm.generator.derivation import Derivation, derive, make_inputs
from flexarm.generator.optimise import make_routine, make_routines
from flexarm.generator.python_eval import python_function
from flexarm.parameter_table import parameter_names
from flexarm.structure import structure_of


def small_structure():
    return structure_of(default_arm(2, 2))


def test_printer_maps_inputs_to_array_slots_and_expands_small_powers():
    x0, p3 = sp.symbols("x_0 p_3", real=True, cls=sp.Dummy)
    t = sp.Symbol("T1_00", real=True)
    printer = ArrayPrinter({x0: "x[0]", p3: "p[3]"})
    assert printer.doprint(x0 * p3) == "p[3]*x[0]"
    assert printer.doprint(t ** 2) == "(v_T1_00*v_T1_00)"
    assert printer.doprint(1 / t) == "(1.0/v_T1_00)"
    assert printer.doprint(sp.cos(x0)) == "fa_cos(x[0])"   # flexarm's own (templates/sincos.c.tmpl)


def test_the_sine_and_cosine_locals_of_one_argument_become_one_sincos_call():
    lines = ["    const double v_s1 = fa_sin(x[0]);", "    const double v_a = 2*v_s1;",
             "    const double v_c1 = fa_cos(x[0]);", "    const double v_s2 = fa_sin(x[1] + x[0]);",
             "    w[0] = fa_cos(x[1]);", "    const double v_b = fa_sin(x[1])*fa_cos(x[1]);"]
    assert paired_sincos(lines) == ["    double v_s1, v_c1;\n    fa_sincos(x[0], &v_s1, &v_c1);", *lines[1:2],
                                    *lines[3:]]


def test_an_intermediate_named_like_an_input_is_a_local_in_c_and_python():
    """Inputs are mapped to array slots by identity: temporaries called p_3 and x_0 stay locals."""
    structure = structure_of(default_arm(1, 0))
    inputs = make_inputs(structure)
    p3, x0 = sp.Symbol("p_3", real=True), sp.Symbol("x_0", real=True)
    assignments = ((p3, 2 * inputs.x[0]), (x0, p3 + inputs.p[3]))
    derivation = Derivation(structure, inputs, assignments, {"V": [x0 * inputs.p[3]]})
    routine = make_routine(derivation, "potential")
    parts, _, _ = print_routine("fa_t_", routine, statements_per_part=100)
    body = parts[0][1]
    assert "const double v_p_3 = 2*x[0];" in body and "const double v_x_0 = p[3] + v_p_3;" in body
    assert "V[0] = p[3]*v_x_0;" in body
    x, p = np.array([1.5]), np.arange(len(inputs.p), dtype=float)
    assert python_function(routine)(x, p)["V"][0] == 3.0 * (3.0 + 3.0)


def test_a_routine_reading_an_undefined_symbol_is_rejected():
    structure = structure_of(default_arm(1, 0))
    inputs = make_inputs(structure)
    stray = sp.Symbol("stray", real=True)
    derivation = Derivation(structure, inputs, (), {"V": [stray * inputs.xd[0]]})
    with pytest.raises(ValueError, match=r"routine 'potential' reads symbols that are neither its inputs "
                                         r"nor defined before: stray, xd_0"):
        make_routine(derivation, "potential")


def test_parts_keep_every_statement_and_route_crossing_temporaries_through_w():
    routine = make_routine(derive(small_structure()), "mass_matrix")
    parts, main, work = print_routine("fa_t_", routine, statements_per_part=20)
    assert len(parts) == math.ceil((len(routine.statements) + len(routine.outputs)) / 20)
    assert work > 0 and f"double w[{work}];" in main
    body = "".join(definition for _, definition in parts)
    assert body.count(" = ") == len(routine.statements) + len(routine.outputs)


def test_planar_arm_has_no_out_of_plane_terms():
    """Structural zeros vanish symbolically: a planar y-mode arm's dynamics never reads g_z (only the
    accelerometers' specific force a - g does, at the tips and at points) or sin/cos of a twist."""
    structure = small_structure()
    names = parameter_names(structure)
    derivation = derive(structure)
    gz = derivation.inputs.p[names.index("gz")]
    for routine in (r for r in make_routines(derivation).values() if r.name not in ("tip_accelerations", "point_kinematics")):
        used = set().union(*(e.free_symbols for _, e in routine.statements),
                           *(e.free_symbols for _, _, e in routine.outputs))
        assert gz not in used, routine.name
    assert not any(name.startswith(("cosalpha", "sinalpha", "d1", "theta0")) for name in names)


def test_generated_sources_are_byte_identical_across_processes():
    """Same input, same bytes, whatever the hash seed (no set iteration anywhere)."""
    script = ("import sys, hashlib; from flexarm.arms import default_arm; from flexarm.structure import structure_of;"
              "from flexarm.build import model_meta; from flexarm.generator import generate_sources;"
              "s = structure_of(default_arm(2, 1)); src = generate_sources(s, model_meta('r', s, 'k'));"
              "print(hashlib.sha256(repr(src).encode()).hexdigest())")
    digests = {subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True,
                              env={"PYTHONHASHSEED": seed, "PATH": ""}).stdout for seed in ("1", "2")}
    assert len(digests) == 1


def test_key_material_is_structural_only():
    robot = default_arm(2, 3)
    longer = robot.__class__(robot.name, robot.joints, tuple(
        link.__class__(**{**link.__dict__, "length": 0.6}) for link in robot.links), robot.gravity)
    assert key_material(robot.name, structure_of(robot)) == key_material(robot.name, structure_of(longer))
    assert key_material(robot.name, structure_of(robot)) != key_material(robot.name, structure_of(default_arm(2, 2)))
    paper = default_arm(2, 3, rotary_inertia="paper")
    assert key_material(robot.name, structure_of(robot)) != key_material(robot.name, structure_of(paper))


CODE = '''"""Module docstring."""
import math

SCALE = 2.0
"""An attribute docstring."""


def f(x):
    """What f does."""
    return math.sin(x) * SCALE  # a comment
'''
EDITED_DOCUMENTATION = '''"""Another module docstring, longer
and on two lines."""
import math

# a new comment
SCALE = 2.0


def f(x):
    return math.sin(x) * SCALE
'''


def test_the_cache_key_ignores_comments_and_docstrings_but_not_code():
    templates = {"model.h.tmpl": b"/* $name */\n"}
    key = source_digest({"generator/m.py": CODE}, templates)
    assert source_digest({"generator/m.py": EDITED_DOCUMENTATION}, templates) == key
    assert source_digest({"generator/m.py": CODE.replace("2.0", "3.0")}, templates) != key
    assert source_digest({"generator/m.py": CODE.replace("math.sin", "math.cos")}, templates) != key
    assert source_digest({"generator/m.py": CODE}, {"model.h.tmpl": b"/* $name  */\n"}) != key
    assert source_digest({"generator/n.py": CODE}, templates) != key


def test_the_cache_key_covers_the_generating_sources_only():
    python, templates = generating_sources()
    assert {"generator/derivation.py", "generator/c_printer.py", "generator/optimise.py", "structure.py",
            "parameter_table.py"} <= set(python)
    assert "generator/python_eval.py" not in python and "model.h.tmpl" in templates
    module = python["generator/derivation.py"]
    documented = module.replace('"""Symbolic derivation:', '"""The symbolic derivation:', 1) + "# a comment\n"
    assert documented != module
    key = source_digest(python, templates)
    assert source_digest({**python, "generator/derivation.py": documented}, templates) == key


@pytest.mark.compiles
def test_compiled_c_equals_python_evaluation_of_the_same_expressions(built_model):
    robot = default_arm(2, 2)
    model = built_model(robot)
    structure = structure_of(robot)
    routines = make_routines(derive(structure))
    dynamics, potential = python_function(routines["dynamics"]), python_function(routines["potential"])
    rng = np.random.default_rng(3)
    p = model.parameters
    for _ in range(5):
        x = rng.normal(size=model.ndof) * 0.01
        x[list(model.joint_indices)] = rng.uniform(-3, 3, model.n_links)
        xd, tau = rng.normal(size=model.ndof), rng.normal(size=model.n_links)
        reference = dynamics(x, xd, tau, p)
        lower = np.tril_indices(model.ndof)
        mass = np.zeros((model.ndof, model.ndof))
        mass[lower] = reference["I"]
        mass = mass + np.tril(mass, -1).T
        np.testing.assert_allclose(model.mass_matrix(x), mass, rtol=1e-13, atol=1e-13 * np.abs(mass).max())
        re = model.rhs(x, xd, tau)
        np.testing.assert_allclose(re, reference["Re"], rtol=1e-13, atol=1e-13 * np.abs(re).max())
        assert model.energy(x, xd)[1] == pytest.approx(potential(x, p)["V"][0], rel=1e-13, abs=1e-15)


@pytest.mark.compiles
def test_inverse_dynamics_inverts_accel(built_model):
    model = built_model(default_arm(2, 3))
    rng = np.random.default_rng(4)
    x = rng.normal(size=model.ndof) * 1e-3
    xd, tau = rng.normal(size=model.ndof) * 0.1, np.array([0.3, -0.1])
    forces = model.inverse_dynamics(x, xd, model.accel(x, xd, tau))
    expected = np.zeros(model.ndof)
    expected[list(model.joint_indices)] = tau
    np.testing.assert_allclose(forces, expected, atol=1e-9 * np.abs(model.mass_matrix(x)).max())


@pytest.mark.compiles
def test_model_checks_shapes_and_reports_non_positive_definite_and_non_finite(built_model):
    model = built_model(default_arm(2, 3))
    with pytest.raises(ValueError, match=r"x must have shape \(8,\), got \(7,\)"):
        model.mass_matrix(np.zeros(7))
    with pytest.raises(ValueError, match=r"tau must have shape \(2,\)"):
        model.accel(np.zeros(8), np.zeros(8), np.zeros(3))
    bad = np.zeros(8)
    bad[1] = np.nan
    from flexarm import ModelEvaluationError
    with pytest.raises(ModelEvaluationError, match=r"^inertia matrix not positive definite or not finite "
                                                   r"\(pivot 1, row q1\): d1_y1 = nan is not finite$"):
        model.accel(bad, np.zeros(8), np.zeros(2))
    with pytest.raises(ModelEvaluationError, match=r"state 1 of the batch"):
        model.accel_batch(np.vstack([np.zeros(8), bad]), np.zeros((2, 8)), np.zeros((2, 2)))
    fast = np.zeros(8)
    fast[5] = np.inf                   # I(x) is fine; Re, hence xdd, is not
    message = r"^the acceleration is not finite: d2_y1_dot = inf is not finite \(the inertia matrix is positive"
    for call in (model.accel, model.accel_into):
        with pytest.raises(ModelEvaluationError, match=message):
            call(np.zeros(8), fast, np.zeros(2), *([np.empty(8)] if call == model.accel_into else []))
    with pytest.raises(ModelEvaluationError, match=r"state 0 of the batch: the acceleration is not finite"):
        model.accel_batch(np.zeros((1, 8)), np.array([fast]), np.zeros((1, 2)))
    with pytest.raises(ModelEvaluationError, match=r"the acceleration is not finite although x, xd and tau "
                                                   r"are \(the inertia matrix is positive definite: the "
                                                   r"right-hand side overflowed\)"):
        model.accel(np.zeros(8), np.full(8, 1e200), np.zeros(2))


class _BatchFailingOnRow1:
    """A model's cffi lib whose accel_batch fails on state 1 (returns 2) after writing row 0, while accel
    of that state alone succeeds: the case where a batch could hand back a partly written array."""

    def __init__(self, lib, prefix):
        self._lib, self._name = lib, prefix + "accel_batch"

    def __getattr__(self, name):
        if name != self._name:
            return getattr(self._lib, name)
        return lambda n, x, xd, tau, p, out: 2


@pytest.mark.compiles
def test_accel_batch_never_returns_a_partly_written_array(built_model):
    from flexarm import ModelEvaluationError
    compiled = built_model(default_arm(2, 3))
    model = type(compiled)(compiled.robot, compiled.structure, compiled.ffi,
                           _BatchFailingOnRow1(compiled.lib, compiled.c_prefix), compiled.c_prefix, compiled.info)
    with pytest.raises(ModelEvaluationError, match=r"^state 1 of the batch: accel_batch failed on it, accel "
                                                   r"of the state alone does not"):
        model.accel_batch(np.zeros((3, 8)), np.zeros((3, 8)), np.zeros((3, 2)))


@pytest.mark.compiles
def test_batch_equals_single_calls(built_model):
    model = built_model(default_arm(2, 3))
    rng = np.random.default_rng(5)
    x = rng.normal(size=(50, model.ndof)) * 1e-3
    xd, tau = rng.normal(size=(50, model.ndof)), rng.normal(size=(50, 2))
    batch = model.accel_batch(x, xd, tau)
    np.testing.assert_array_equal(batch, np.array([model.accel(*row) for row in zip(x, xd, tau)]))


def test_model_meta_lists_coordinates_in_model_order():
    structure = small_structure()
    meta = model_meta("m", structure, "k")
    assert meta["coordinates"] == ["q1", "d1_y1", "d1_y2", "q2", "d2_y1", "d2_y2"]
    sources = generate_sources(structure, meta)
    assert "q1, d1_y1, d1_y2, q2, d2_y1, d2_y2" in sources.header


def test_coordinates_name_their_family_and_number_within_it():
    robot = default_arm(2, 1)
    links = (replace(robot.links[0], modes=ModeCounts(y=2, torsion=1)),
             replace(robot.links[1], modes=ModeCounts(axial=1)))
    structure = structure_of(replace(robot, links=links))
    assert structure.coordinates() == ("q1", "d1_y1", "d1_y2", "d1_torsion1", "q2", "d2_axial1")
    assert structure.coordinate_links() == (1, 1, 1, 1, 2, 2)
    assert structure.coordinate_families() == ("joint", "y", "y", "torsion", "joint", "axial")

@pytest.mark.compiles
def test_accel_from_many_threads_at_once_equals_sequential_calls(built_model):
    """The per-call path copies into per-thread C buffers: concurrent calls must not mix them."""
    from concurrent.futures import ThreadPoolExecutor
    model = built_model(default_arm(2, 3))
    rng = np.random.default_rng(6)
    states = [(rng.normal(size=8) * 1e-3, rng.normal(size=8), rng.normal(size=2)) for _ in range(200)]
    expected = [model.accel(*state) for state in states]
    with ThreadPoolExecutor(4) as pool:
        for _ in range(5):
            results = list(pool.map(lambda state: model.accel(*state), states))
            np.testing.assert_array_equal(np.array(results), np.array(expected))
    strided = np.zeros(16)[::2]
    np.testing.assert_array_equal(model.accel(strided, strided, [0.0, 0.0]),
                                  model.accel(np.zeros(8), np.zeros(8), [0.0, 0.0]))
