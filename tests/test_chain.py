"""The articulated solve of I xdd = Re (generator/chain.py, templates/chain_solve.c.tmpl).

Long arms get it from ``ARTICULATED_MIN_NDOF`` coordinates on; here the threshold is lowered so that
small robots (cheap to build and to derive by brute force) take the same code path. Their
accelerations are held to the brute-force Lagrange reference (``tests/reference/lagrange.py``) solved
by numpy, and to the L D L^T solve of the same model's assembled I and Re, in mass-normalised
coordinates (``sqrt(diag I) xdd``, where every coordinate counts alike) to a bound set by the
conditioning of the scaled I: a backward-stable solve of a system whose data agree to 1e-12 differs
by at most about ``cond * 1e-12``.
"""
import json
import re
from dataclasses import replace

import numpy as np
import pytest

import flexarm.structure as structure_module
from flexarm.structure import articulated_solve, structure_of
from reference import mass_scaling, random_state, relative_error

STATES = 4


def routine_ops(model) -> dict:
    """Operations of each generated routine (the build's model.json)."""
    return json.loads((model.info.directory / "model.json").read_text())["op_count"]


@pytest.fixture(scope="module")
def articulated(built_model):
    """``articulated(robot) -> Model`` built with the articulated solve (threshold lowered)."""
    def build(robot):
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(structure_module, "ARTICULATED_MIN_NDOF", 1)
            assert articulated_solve(structure_of(robot))
            model = built_model(robot)
        assert "chain" in routine_ops(model)
        return model
    return build


def elastic_reduced(robot):
    """``robot`` with an elastic joint 2 and reduced rotor models on both joints (motor angles that
    move no frame, rotor inertia on the diagonal)."""
    joints = tuple(replace(j, rotor_inertia=2.0e-4, gear_ratio=20.0, joint_stiffness=40.0 * i, joint_damping=0.1 * i)
                   for i, j in enumerate(robot.joints))
    return replace(robot, name=robot.name + "_elastic", joints=joints, rotor_model="reduced")


def scaled_agreement(xdd, expected_xdd, inertia):
    """(relative error of sqrt(diag I) xdd, the bound 1e-12 * cond of the mass-normalised I)."""
    s = mass_scaling(inertia)
    bound = 1e-12 * max(np.linalg.cond(s[:, None] * inertia * s[None, :]), 10.0)
    return relative_error(xdd / s, expected_xdd / s), bound


def assert_accel_solves(model, reference, robot, rng):
    """At STATES random states, the model's accelerations solve the reference's I xdd = Re within the
    bound of :func:`scaled_agreement`."""
    for _ in range(STATES):
        x, xd = random_state(robot, rng)
        tau = rng.uniform(-1.0, 1.0, robot.n_links)
        inertia = reference.mass_matrix(x)
        error, bound = scaled_agreement(model.accel(x, xd, tau), np.linalg.solve(inertia, reference.rhs(x, xd, tau)),
                                        inertia)
        assert error < bound


@pytest.mark.parametrize("name", ["flexible_2link", "spatial_rigid_4link"])
def test_articulated_accel_equals_lagrange(name, request, articulated, lagrange, rng):
    robot = request.getfixturevalue(name)
    model, reference = articulated(robot), lagrange(robot)
    assert "chain" in routine_ops(model)
    assert_accel_solves(model, reference, robot, rng)


def test_articulated_accel_equals_assembled_solve(flexible_2link, articulated, rng):
    """Stiffening, an elastic joint and reduced rotors: the chain path against the same model's I, Re."""
    robot = replace(elastic_reduced(flexible_2link), geometric_stiffening=True)
    model = articulated(robot)
    assert "chain" in routine_ops(model) and "m2" in model.coordinates
    assert_accel_solves(model, model, robot, rng)


def test_the_articulated_path_copies_dynamics_for_avx2_too(flexible_2link, articulated):
    """A prescribed joint's partitioned solve evaluates gen_dynamics (I and Re) at every stage on the
    articulated path as well: each of its parts gets the AVX2 copies (``<prefix>CLONES``) like
    gen_chain's, but stays in the cold files (the lowered level), gen_chain's in the hot ones."""
    model = articulated(flexible_2link)
    prefix = model.c_prefix
    manifest = json.loads((model.info.directory / "manifest.json").read_text())
    texts = {name: (model.info.directory / name).read_text() for name in manifest["sources"]}

    def parts(routine, cloned):
        """{file name: number of part definitions of routine} (those after the CLONES line)."""
        pattern = (f"{prefix}CLONES\n" if cloned else "\n") + rf"void {prefix}gen_{routine}_part\d+\("
        return {name: len(re.findall(pattern, text)) for name, text in texts.items() if re.search(pattern, text)}
    for routine, files in (("dynamics", set(manifest["cold_sources"])),
                           ("chain", set(texts) - set(manifest["cold_sources"]))):
        assert parts(routine, cloned=True) == parts(routine, cloned=False), routine
        assert parts(routine, cloned=True) and set(parts(routine, cloned=True)) <= files, routine


def test_long_arms_take_the_articulated_solve():
    """The threshold: 10 links x 3 modes do, the default arm does not; complete rotors never."""
    from flexarm.arms import default_arm
    assert articulated_solve(structure_of(default_arm(10, 3)))
    assert not articulated_solve(structure_of(default_arm(2, 3)))
    long_rotors = default_arm(10, 3)
    long_rotors = replace(long_rotors, joints=tuple(replace(j, rotor_inertia=1e-4, gear_ratio=10.0)
                                                    for j in long_rotors.joints), rotor_model="complete")
    assert not articulated_solve(structure_of(long_rotors))


def test_planar_arm_solves_in_four_coordinates_per_frame(paper_arm, articulated, lagrange, rng):
    """A planar arm (joint 2 turned over by a twist of pi; an axial mode; geometric stiffening, so
    the second-order tip rotation and the shortening) eliminates with 4 x 4 articulated inertias
    (generator/chain.py, _planar_basis), held to the Lagrange reference."""
    from flexarm.robot import Joint, ModeCounts
    links = (replace(paper_arm.links[0], modes=ModeCounts(y=2, axial=1)),
             replace(paper_arm.links[1], modes=ModeCounts(y=2)))
    robot = replace(paper_arm, name="planar_turned_over", joints=(Joint(), Joint(alpha=np.pi)), links=links,
                    gravity=(0.0, -9.81, 0.0), geometric_stiffening=True)
    assert structure_module.planar_motion(structure_of(robot))
    assert not structure_module.planar_motion(structure_of(replace(robot, joints=(Joint(), Joint(alpha=0.3)))))
    model, reference = articulated(robot), lagrange(robot)
    source = next(model.info.directory.glob("*_model.c")).read_text()
    assert "#define DIM 4\n" in source
    assert_accel_solves(model, reference, robot, rng)
