"""Strain gauges (flexarm.sensors) against references we did not write.

References: the closed form of a clamped link under a static tip load F (bending moment
M = F (l - eta), stress sigma = -M c / I at the fibre c, Euler-Bernoulli and Timoshenko alike; the
deflection F eta^2 (3 l - eta) / (6 EI), plus F eta / kGA for Timoshenko; the moment of a tip moment
and distributed loads by scipy's quad), the textbook steady state of an Euler-Bernoulli beam under a
harmonic tip force, the compiled model's static equilibrium under gravity, its
strain energy along a simulated run (C code that does not use the gauges), and finite differences of
the deflection shape. The static modal solution K delta = Phi(l)^T F is assembled here by quadrature
from the mode shapes, not by flexarm.modal_integrals.

The link is the paper's link 1 strip (aluminium, 0.5 m, 4 mm thick along y, 40 mm high along z),
clamped at eta = 0 and free at the tip. A modal series of the curvature converges slowly: the
amplitudes fall as 1/omega_n^2 ~ n^-4 while the curvatures grow as n^2, so the error falls as N^-2
and is largest near the tip: with the solver's 40 modes at most 1.3e-4 on 0 <= eta <= 0.5 l, 2.8e-4
near 0.8 l and up to 3.7e-3 just before the tip. The static correction (LinkLoads: the exact static
beam's strain of the loads minus the truncated modes' static strain) makes the static tip load exact
with any number of modes; in motion the modes then carry only the response to the inertia forces,
which converges as about N^-5 below the first frequency.
"""
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import roots_legendre

import flexarm
from flexarm import Joint, Link, ModeCounts, Robot, Section
from flexarm import modes as mode_solver
from flexarm.modal_integrals import robot_integrals
from flexarm.sensors import GaugeError, GaugeSet, LinkLoads, StrainGauges, bending_stiffness, first_link_loads

E, G, DENSITY = 70.0e9, 27.0e9, 2700.0
THICKNESS, HEIGHT, LENGTH = 4.0e-3, 40.0e-3, 0.5     # thickness along y, height along z
AREA, I_Z, I_Y = THICKNESS * HEIGHT, HEIGHT * THICKNESS ** 3 / 12, THICKNESS * HEIGHT ** 3 / 12
FIBRE = THICKNESS / 2        # the +y face
LOAD = 1.0                   # N along +y_1 at the tip


def strip(theory, n_modes, rotary=True):
    """A one-link robot: the strip with ``n_modes`` y modes. ``rotary=False`` drops the section's
    rotary inertia (the statics does not depend on it; the Timoshenko modes then have no shear cut-off)."""
    rho_i = (DENSITY * (I_Y + I_Z), DENSITY * I_Y, DENSITY * I_Z) if rotary else (0.0, 0.0, 0.0)
    section = Section(E=E, G=G, EA=E * AREA, EI_y=E * I_Y, EI_z=E * I_Z, GJ=G * 0.3 * HEIGHT * THICKNESS ** 3,
                      kGA_y=5 / 6 * G * AREA, kGA_z=5 / 6 * G * AREA, mass_per_length=DENSITY * AREA,
                      rotary_inertia=rho_i)
    link = Link(length=LENGTH, section=section, modes=ModeCounts(y=n_modes), theory=theory)
    return Robot("strip", (Joint(),), (link,))


def closed_form_stress(eta):
    """sigma = -M c / I at the +y fibre, M = F (l - eta): the fibre on the side the tip moves to is
    compressed."""
    return -LOAD * (LENGTH - np.asarray(eta)) * FIBRE / I_Z


def closed_form_deflection(eta, theory):
    eta = np.asarray(eta)
    bending = LOAD * eta ** 2 * (3 * LENGTH - eta) / (6 * E * I_Z)
    return bending + (LOAD * eta / (5 / 6 * G * AREA) if theory == "timoshenko" else 0.0)


def gauss_rule(modes):
    """Gauss-Legendre nodes and weights on [0, l], twice the points that resolve the highest mode."""
    x, w = roots_legendre(2 * (48 + math.ceil(max(m.wavenumber for m in modes) * LENGTH)))
    return LENGTH / 2 * (x + 1), LENGTH / 2 * w


def static_modal_solution(modes, theory, tip_force=LOAD, tip_moment=0.0, p=None, m=None):
    """delta solving K delta = Q, K = ∫EI Psi'Psi' (+ ∫kGA (W' - Psi)(W' - Psi)), Q the virtual work
    of the tip force and moment and of the force and moment per length p(eta), m(eta) (callables),
    by quadrature."""
    eta, w = gauss_rule(modes)
    curvature = np.array([mode.rotation_d(eta) for mode in modes])
    K = E * I_Z * (curvature * w) @ curvature.T
    if theory == "timoshenko":
        shear = np.array([mode.displacement_d(eta) - mode.rotation(eta) for mode in modes])
        K += 5 / 6 * G * AREA * (shear * w) @ shear.T
    Q = np.array([tip_force * mode.displacement(LENGTH) + tip_moment * mode.rotation(LENGTH)
                  + (0.0 if p is None else mode.displacement(eta) @ (w * p(eta)))
                  + (0.0 if m is None else mode.rotation(eta) @ (w * m(eta))) for mode in modes])
    return np.linalg.solve(K, Q)


def static_tip_load(modes, theory):
    """delta solving K delta = Phi(l)^T F (the tip force alone)."""
    return static_modal_solution(modes, theory)


def gauge_stress_error(robot, eta, delta_of, reference, loads=(), scale=None):
    """|E strain - reference| / scale (default |reference[0]|) at eta, the link's modes at
    delta_of(modes)."""
    gauges = GaugeSet(1, "y", tuple(eta), fibre=FIBRE)
    sensors = StrainGauges(robot, [gauges])
    modes, columns = sensors.modes_of(gauges)
    x = np.zeros(sensors.ndof)
    x[list(columns)] = delta_of(modes)
    return np.abs(E * sensors.strain(x, loads) - reference) / (abs(reference[0]) if scale is None else scale)


def static_stress_error(robot, theory, eta, loads=()):
    """|sigma - closed form| / |sigma(0)| at eta from the gauges and the static modal solution."""
    eta = np.asarray(eta)
    return gauge_stress_error(robot, eta, lambda modes: static_tip_load(modes, theory),
                              closed_form_stress(eta), loads, abs(closed_form_stress(0.0)))


@pytest.mark.parametrize("theory", ["euler-bernoulli", "timoshenko"])
@pytest.mark.parametrize("n_modes", [1, 3, 40])
def test_static_correction_gives_mc_over_i_along_the_whole_link(theory, n_modes):
    """With the tip load given (LinkLoads), sigma = M c / I to 1e-6 of the root stress along the whole
    link, free tip included, with the solver's own modes (rotary inertia included; 4e-12 measured),
    where the modal strain alone is off by 1.5e-1 (1 mode) to 3.7e-3 (40 modes)."""
    eta = np.linspace(0.0, LENGTH, 801)
    robot = strip(theory, n_modes)
    corrected = static_stress_error(robot, theory, eta, [LinkLoads(1, "y", tip_force=LOAD)])
    assert corrected.max() < 1e-6, (eta[corrected.argmax()], corrected.max())
    assert static_stress_error(robot, theory, eta).max() > 3e-3


@pytest.mark.parametrize("theory", ["euler-bernoulli", "timoshenko"])
def test_static_correction_of_tip_moment_and_distributed_loads(theory):
    """A tip force and moment, a linear force per length and a uniform moment per length together:
    the corrected strain is -c M(eta) / I with M(eta) = M_t + F (l - eta) + ∫_eta^l p(s)(s - eta) ds
    + ∫_eta^l m(s) ds (integrated here by scipy's quad) to 1e-6 along the link, with 3 modes."""
    F, Mt, p0, p1, m0 = 0.7, -0.05, -2.0, 3.0, 0.4
    p, m = (lambda s: p0 + p1 * s), (lambda s: m0 + 0.0 * s)
    eta = np.linspace(0.0, LENGTH, 201)
    moment = np.array([Mt + F * (LENGTH - e) + quad(lambda s: p(s) * (s - e), e, LENGTH)[0]
                       + quad(m, e, LENGTH)[0] for e in eta])
    loads = [LinkLoads(1, "y", tip_force=F, tip_moment=Mt, distributed=(p0, p1), distributed_moment=(m0,))]
    error = gauge_stress_error(strip(theory, 3), eta,
                               lambda modes: static_modal_solution(modes, theory, F, Mt, p, m),
                               -moment * FIBRE / I_Z, loads)
    assert error.max() < 1e-6, (eta[error.argmax()], error.max())


def test_static_correction_in_both_bending_planes():
    """Tip forces along y and z and a tip moment in the x-z plane on a Timoshenko link with y and z
    modes: the +z fibre reads -c (M_t + F_z (l - eta)) / I_y, the +y fibre -c F_y (l - eta) / I_z, to 1e-6
    with 2 and 3 modes (Psi, M_t in the sense of the slope dW/deta in both planes), where the modal
    strain alone is off by more than 1e-2."""
    robot = strip("timoshenko", 2)
    robot = replace(robot, links=(replace(robot.links[0], modes=ModeCounts(y=2, z=3)),))
    eta = np.linspace(0.0, LENGTH, 201)
    forces = {"y": (0.8, 0.0, FIBRE, I_Z), "z": (-0.3, 0.02, HEIGHT / 2, I_Y)}
    sets = [GaugeSet(1, family, tuple(eta), fibre=c) for family, (_, _, c, _) in forces.items()]
    sensors = StrainGauges(robot, sets)
    x = np.zeros(sensors.ndof)
    for gauges, (F, Mt, c, inertia) in zip(sets, forces.values()):
        modes, columns = sensors.modes_of(gauges)
        nodes, w = gauss_rule(modes)
        curvature = np.array([m.rotation_d(nodes) for m in modes])
        shear = np.array([m.displacement_d(nodes) - m.rotation(nodes) for m in modes])
        K = E * inertia * (curvature * w) @ curvature.T + 5 / 6 * G * AREA * (shear * w) @ shear.T
        x[list(columns)] = np.linalg.solve(K, [F * m.displacement(LENGTH) + Mt * m.rotation(LENGTH) for m in modes])
    loads = [LinkLoads(1, family, tip_force=F, tip_moment=Mt) for family, (F, Mt, _, _) in forces.items()]
    strains = sensors.strain(x, loads)
    for gauges, (F, Mt, c, inertia) in zip(sets, forces.values()):
        exact = -c * (Mt + F * (LENGTH - eta)) / (E * inertia)
        error = np.abs(strains[sensors.rows_of(gauges)] - exact).max() / np.abs(exact).max()
        modal = np.abs(sensors.strain(x)[sensors.rows_of(gauges)] - exact).max() / np.abs(exact).max()
        assert error < 1e-6 and modal > 1e-2, (gauges.family, error, modal)


def harmonic_curvature(eta, omega):
    """W'' of the Euler-Bernoulli strip (no rotary inertia) in steady state under the tip force
    LOAD cos(omega t): EI W'''' = rhoA omega^2 W, W(0) = W'(0) = 0, W''(l) = 0, EI W'''(l) = -F, in
    the textbook basis cos, sin, cosh, sinh of beta eta."""
    b = (DENSITY * AREA * omega ** 2 / (E * I_Z)) ** 0.25
    basis = [lambda x: np.array([np.cos(b * x), np.sin(b * x), np.cosh(b * x), np.sinh(b * x)]),
             lambda x: b * np.array([-np.sin(b * x), np.cos(b * x), np.sinh(b * x), np.cosh(b * x)]),
             lambda x: b ** 2 * np.array([-np.cos(b * x), -np.sin(b * x), np.cosh(b * x), np.sinh(b * x)]),
             lambda x: b ** 3 * np.array([np.sin(b * x), -np.cos(b * x), np.sinh(b * x), np.cosh(b * x)])]
    conditions = np.array([basis[0](0.0), basis[1](0.0), basis[2](LENGTH), basis[3](LENGTH)])
    return np.linalg.solve(conditions, [0.0, 0.0, 0.0, -LOAD / (E * I_Z)]) @ basis[2](np.asarray(eta))


def test_static_correction_leaves_the_modes_only_the_inertia_forces_in_motion():
    """In steady state under a harmonic tip force at half the first frequency, the modal amplitudes
    (K - omega^2 M)^-1 Q plus the static correction of the tip force converge to the closed-form
    strain fast (3 modes 4.7e-6, 10 modes 1.3e-8 of the root strain, about N^-5), the modal strain
    alone as N^-1 (3.6e-2, 1.1e-2): the modes carry only the response to the inertia forces."""
    eta = np.linspace(0.0, LENGTH, 201)
    loads = [LinkLoads(1, "y", tip_force=LOAD)]
    for n_modes, bound in ((3, 1e-5), (10, 5e-8)):
        robot = strip("euler-bernoulli", n_modes, rotary=False)
        omega = 0.5 * mode_solver.link_modes(robot.links[0], "y", 1)[0].omega

        def harmonic(modes):
            nodes, w = gauss_rule(modes)
            W = np.array([m.displacement(nodes) for m in modes])
            curvature = np.array([m.rotation_d(nodes) for m in modes])
            dynamic = E * I_Z * (curvature * w) @ curvature.T - omega ** 2 * DENSITY * AREA * (W * w) @ W.T
            return np.linalg.solve(dynamic, LOAD * np.array([m.displacement(LENGTH) for m in modes]))
        reference = -E * FIBRE * harmonic_curvature(eta, omega)
        corrected = gauge_stress_error(robot, eta, harmonic, reference, loads)
        modal = gauge_stress_error(robot, eta, harmonic, reference)
        assert corrected.max() < bound and modal.max() > 1e-2, (n_modes, corrected.max(), modal.max())


def sagged_strip(theory):
    """The strip with a 0.2 kg tip mass under gravity along -y_1 (its joint at rest: frame 1 is the
    base frame), three y modes."""
    robot = strip(theory, 3)
    return replace(robot, name="strain_sagged_strip", links=(replace(robot.links[0], tip_mass=0.2),),
                   gravity=(0.0, -9.81, 0.0))


@pytest.mark.parametrize("theory, angle", [("euler-bernoulli", 0.0), ("timoshenko", 0.3)])
def test_sagged_link_of_the_compiled_model_reads_mc_over_i(built_model, theory, angle):
    """The compiled model's static equilibrium with the joint locked at q (Model.equilibrium), its
    gauges read with first_link_loads (gravity on the tip mass and on the link): -c M / I with
    M(eta) = -g cos(q) (M_tip (l - eta) + rhoA (l - eta)^2 / 2) to 1e-6 of the root stress along the
    link with 3 modes (7e-16 measured), where the modal strain alone is off by 5.7e-3."""
    robot = sagged_strip(theory)
    model = built_model(sagged_strip("timoshenko")).with_parameters(robot)
    x = model.equilibrium(x_guess=np.array([angle, 0.0, 0.0, 0.0]), locked_joints=True)
    g, tip, rho_a = 9.81 * math.cos(angle), robot.links[0].tip_mass, robot.links[0].section.mass_per_length
    eta = np.linspace(0.0, LENGTH, 201)
    stress = -g * (tip * (LENGTH - eta) + rho_a * (LENGTH - eta) ** 2 / 2) * -FIBRE / I_Z
    sensors = StrainGauges(model, [GaugeSet(1, "y", tuple(eta), fibre=FIBRE)])
    loads = first_link_loads(robot, x[0], 0.0)
    error = np.abs(E * sensors.strain(x, loads) - stress) / abs(stress[0])
    assert error.max() < 1e-6, (eta[error.argmax()], error.max())
    assert np.abs(E * sensors.strain(x) - stress).max() > 5e-3 * abs(stress[0])


def hub_strip(n_modes):
    """The strip without gravity, its hub free (no rotor, no friction), with n_modes y modes."""
    return replace(strip("timoshenko", n_modes), name=f"strain_hub_strip_{n_modes}")


HUB_TORQUE, HUB_RAMP = 2e-3, 0.4


def hub_torque(t, x=None, xd=None):
    """A smooth torque pulse, tau_0 sin^2(pi t / T) [N m]: slow against the strip's modes."""
    return [HUB_TORQUE * math.sin(math.pi * min(t, HUB_RAMP) / HUB_RAMP) ** 2]


@pytest.fixture(scope="module")
def hub_runs(built_model):
    """The hub strip with 3 and 6 modes driven by hub_torque for 0.4 s; per run the time, the
    gauges' modal and corrected strains at 51 points along the link, and the torque."""
    eta = tuple(np.linspace(0.0, LENGTH, 51))
    runs = {}
    for n_modes in (3, 6):
        model = built_model(hub_strip(n_modes))
        result = flexarm.simulate(model, hub_torque, HUB_RAMP, output_rate=250.0, rtol=1e-10, atol=1e-13)
        qdd = np.array([model.accel(x, xd, hub_torque(t))[0] for t, x, xd in zip(result.t, result.x, result.xd)])
        sensors = StrainGauges(model, [GaugeSet(1, "y", eta, fibre=FIBRE)])
        loads = first_link_loads(model.robot, result.x[:, 0], qdd)
        runs[n_modes] = (result.t, sensors.strain(result.x), sensors.strain(result.x, loads),
                         np.array([hub_torque(t)[0] for t in result.t]))
    return runs


def test_driven_link_root_strain_is_the_joint_torque(hub_runs):
    """A link driven by a hub without inertia: the root's bending moment is the joint torque (Newton
    about the joint axis; the sections' rotary inertia included), so the root gauge reads c tau / (E I).
    With first_link_loads 3 modes give it to 1e-6 of its peak (3.4e-8 measured; the rest grows as
    tau^2: the centrifugal softening of a model without geometric stiffening); the modal strain is
    off by 1.4e-3."""
    t, modal, corrected, tau = hub_runs[3]
    reference = FIBRE * tau / (E * I_Z)
    scale = np.abs(reference).max()
    assert np.abs(corrected[:, 0] - reference).max() < 1e-6 * scale
    assert np.abs(modal[:, 0] - reference).max() > 1e-3 * scale


def test_driven_link_corrected_strain_converges_along_the_link(hub_runs):
    """Along the whole driven link, 3 modes with the static correction agree with 6 modes to 1e-4 of
    the peak root strain (3.3e-5 measured), the modal strains to only 1.2e-3: the modes carry the
    response to the inertia forces, the loads the rest."""
    (t3, modal3, corrected3, _), (t8, modal8, corrected8, _) = hub_runs[3], hub_runs[6]
    np.testing.assert_array_equal(t3, t8)
    scale = np.abs(corrected8[:, 0]).max()
    assert np.abs(corrected3 - corrected8).max() < 1e-4 * scale
    assert np.abs(modal3 - modal8).max() > 1e-3 * scale


@pytest.mark.parametrize("theory", ["euler-bernoulli", "timoshenko"])
def test_static_strain_converges_as_n_to_minus_2_within_the_solvers_modes(theory):
    """With the modes the dynamics uses (up to 40, with the section's rotary inertia), doubling the
    modes divides the error by 4 (the N^-2 of the module docstring), and the free tip reads 0."""
    eta = np.linspace(0.0, 0.5 * LENGTH, 101)
    errors = [static_stress_error(strip(theory, n), theory, eta).max() for n in (20, 40)]
    assert 3.5 < errors[0] / errors[1] < 4.5, errors
    assert errors[1] < 1.5e-4, errors     # 1.3e-4 at the root (module docstring)
    assert static_stress_error(strip(theory, 40), theory, [LENGTH])[0] < 1e-12


@pytest.mark.parametrize("theory", ["euler-bernoulli", "timoshenko"])
def test_three_gauges_recover_the_static_deflection_within_the_truncation_error(theory):
    """Three gauges (at 0.1 l, 0.4 l, 0.7 l) read the closed-form strains; the least-squares estimate
    of the three modes gives the closed-form deflection to within twice the error of the best
    three-mode fit of that shape (the truncation error: 0.14 % of the tip deflection; the estimate
    0.25 %), and a shape in the modes' span exactly."""
    robot = strip(theory, 3)
    gauges = GaugeSet(1, "y", (0.1 * LENGTH, 0.4 * LENGTH, 0.7 * LENGTH), fibre=FIBRE)
    sensors = StrainGauges(robot, [gauges])
    estimate = sensors.estimate(gauges, closed_form_stress(gauges.positions) / E)
    eta = np.linspace(0.0, LENGTH, 201)
    exact = closed_form_deflection(eta, theory)
    shapes = np.array([m.displacement(eta) for m in estimate.modes]).T
    truncation = np.abs(shapes @ np.linalg.lstsq(shapes, exact, rcond=None)[0] - exact).max()
    error = np.abs(estimate.deflection(eta) - exact).max()
    assert error < 2.0 * truncation and truncation < 2e-3 * exact[-1], (error / exact[-1], truncation / exact[-1])
    assert estimate.condition < 20 and float(estimate.residual) < 1e-18

    delta = np.array([2.0e-3, -3.0e-4, 5.0e-5])
    x = np.zeros(sensors.ndof)
    x[list(estimate.coordinates)] = delta
    history = np.array([sensors.strain(x), 0.5 * sensors.strain(x)])
    np.testing.assert_allclose(sensors.estimate(gauges, history).delta, [delta, 0.5 * delta], rtol=1e-12)


def test_condition_number_bounds_the_estimates_sensitivity_to_noise(rng):
    """||d delta|| / ||delta|| <= cond(S_g) ||d eps|| / ||eps|| (the perturbation bound of a square
    system), for strains with 1e-3 relative noise on the paper's arm's link 1 (a motor at its tip)."""
    robot = flexarm.default_robot()
    gauges = GaugeSet(1, "y", (0.075, 0.25, 0.45), fibre=2.0e-3)
    sensors = StrainGauges(robot, [gauges])
    x = np.zeros(sensors.ndof)
    clean = sensors.estimate(gauges, np.zeros(3))
    x[list(clean.coordinates)] = (5e-3, -2e-4, 3e-5)
    eps = sensors.strain(x)
    for _ in range(20):
        noise = rng.standard_normal(3)
        noise *= 1e-3 * np.linalg.norm(eps) / np.linalg.norm(noise)
        estimate = sensors.estimate(gauges, eps + noise)
        delta = x[list(estimate.coordinates)]
        assert np.linalg.norm(estimate.delta - delta) / np.linalg.norm(delta) <= estimate.condition * 1e-3 * (1 + 1e-9)


def test_least_squares_with_more_gauges_than_modes():
    """Five gauges, two modes: the residual is the RMS of the strains the two modes cannot explain, and
    noise-free strains of two modes come back exactly."""
    robot = strip("euler-bernoulli", 2)
    gauges = GaugeSet(1, "y", tuple(np.linspace(0.05, 0.45, 5)), fibre=-FIBRE)
    sensors = StrainGauges(robot, [gauges])
    x = np.zeros(sensors.ndof)
    x[1:] = (1e-3, 2e-4)
    estimate = sensors.estimate(gauges, sensors.strain(x))
    np.testing.assert_allclose(estimate.delta, x[1:], rtol=1e-12)
    assert float(estimate.residual) < 1e-12 * np.abs(sensors.strain(x)).max()
    strains = closed_form_stress(gauges.positions) / -E
    fit = sensors.estimate(gauges, strains)
    rows = gauges.strain_rows(fit.modes)
    assert math.isclose(float(fit.residual), np.sqrt(np.mean((rows @ fit.delta - strains) ** 2)), rel_tol=1e-12)
    assert float(fit.residual) > 1e-3 * np.abs(strains).max()


@pytest.mark.parametrize("positions, message", [
    ((0.1, 0.3), "2 gauges cannot determine the link's 3 y modes"),
    ((0.1, 0.3, 0.3), "do not determine the 3 modes"),
    ((0.1, 0.3, LENGTH), "do not determine the 3 modes"),
])
def test_gauges_that_cannot_determine_the_modes_are_refused(positions, message):
    robot = strip("timoshenko", 3)
    gauges = GaugeSet(1, "y", positions, fibre=FIBRE)
    with pytest.raises(GaugeError, match=message):
        StrainGauges(robot, [gauges]).estimate(gauges, np.zeros(len(positions)))


@pytest.mark.parametrize("kwargs, message", [
    (dict(link=0, family="y", positions=(0.1,), fibre=1e-3), "link: must be a 1-based link number"),
    (dict(link=1, family="x", positions=(0.1,), fibre=1e-3), "family: must be one of"),
    (dict(link=1, family="y", positions=(), fibre=1e-3), "positions: must be a non-empty"),
    (dict(link=1, family="y", positions=(0.1, math.nan), fibre=1e-3), r"positions\[1\]: must be a finite"),
    (dict(link=1, family="y", positions=(0.1,)), "fibre: required for y gauges"),
    (dict(link=1, family="z", positions=(0.1,), fibre=0.0), "fibre: 0 is the neutral axis"),
    (dict(link=1, family="axial", positions=(0.1,), fibre=1e-3), "fibre: an axial gauge reads U'"),
    (dict(link=1, family="y", positions=(0.1,), fibre=1e-3, gauge_factor=-2.0), "gauge_factor: must be positive"),
    (dict(link=1, family="y", positions=(0.1,), fibre=1e-3, arms=3), "arms: must be one of"),
])
def test_bad_gauge_sets_name_the_field(kwargs, message):
    with pytest.raises(GaugeError, match=message):
        GaugeSet(**kwargs)


@pytest.mark.parametrize("gauges, message", [
    (GaugeSet(2, "y", (0.1,), fibre=1e-3), "link: the robot has 1 links"),
    (GaugeSet(1, "y", (0.6,), fibre=1e-3), r"positions: \[0.6\] lie outside the link"),
    (GaugeSet(1, "z", (0.1,), fibre=1e-3), "link 1 has no z modes"),
])
def test_gauge_sets_that_do_not_fit_the_robot_are_refused(gauges, message):
    with pytest.raises(GaugeError, match=message):
        StrainGauges(strip("timoshenko", 2), [gauges])


# --- along a simulated run --------------------------------------------------------------------------

def gauss_gauges(robot, n=48):
    """Gauge sets at n Gauss-Legendre nodes of every link and family with modes (unit fibre distance),
    and the nodes' weights per link."""
    x, w = roots_legendre(n)
    sets, weights = [], []
    for i, link in enumerate(robot.links, start=1):
        eta = tuple(link.length / 2 * (x + 1))
        for family, count in link.modes.items():
            if count:
                sets.append(GaugeSet(i, family, eta, fibre=None if family == "axial" else 1.0))
                weights.append(link.length / 2 * w)
    return sets, weights


@pytest.fixture(scope="module")
def gauged_run(flexible_2link, built_model, tmp_path_factory):
    """flexible_2link without gravity (its potential is then the strain energy alone) driven for
    0.05 s, with gauges at Gauss nodes of every family of both links; the run's channels read back
    from CSV."""
    robot = replace(flexible_2link, gravity=(0.0, 0.0, 0.0))
    model = built_model(flexible_2link).with_parameters(robot)
    result = flexarm.simulate(model, flexarm.constant_torque([0.4, -0.2]), 0.05, output_rate=2000.0)
    sets, weights = gauss_gauges(robot)
    sensors = StrainGauges(model, sets)
    path = tmp_path_factory.mktemp("strain") / "run.csv"
    sensors.add_to(result).save_csv(path)
    return robot, sensors, sets, weights, result, flexarm.SimulationResult.load_csv(path)


def test_run_strains_are_s_times_delta_and_survive_csv_and_npz(gauged_run, tmp_path):
    robot, sensors, sets, _, result, loaded = gauged_run
    names = [c[0] for c in loaded.channels]
    assert names == list(sensors.names) and [c[1] for c in loaded.channels] == list(sensors.units)
    strains = np.column_stack([loaded.channel(name) for name in names])
    np.testing.assert_array_equal(strains, result.x @ sensors.matrix.T)
    assert np.abs(strains).max() > 1e-4          # the run bends the links
    loaded.save_npz(tmp_path / "run.npz")
    again = flexarm.SimulationResult.load_npz(tmp_path / "run.npz")
    assert [c[:2] for c in again.channels] == [c[:2] for c in loaded.channels]
    np.testing.assert_array_equal(np.column_stack([c[2] for c in again.channels]), strains)
    np.testing.assert_array_equal(again.every(7).channel(names[0]), strains[::7, 0])


def test_run_strains_give_the_compiled_models_strain_energy(gauged_run):
    """V(t) of the C code (gravity off) equals ½∫(EI kappa^2 + GJ (gamma/c)^2 + EA eps^2) of the
    gauges' strains at Gauss nodes, plus the Timoshenko link's shear energy ½∫kGA (W' - Psi)^2 (the
    gauges do not read shear), to 1e-10."""
    robot, sensors, sets, weights, result, loaded = gauged_run
    strains = result.x @ sensors.matrix.T
    energy, start = np.zeros(len(result.t)), 0
    for gauges, w in zip(sets, weights):
        link = robot.links[gauges.link - 1]
        s = link.section
        eps = strains[:, start:start + len(gauges.positions)]
        start += len(gauges.positions)
        stiffness = {"y": s.EI_z, "z": s.EI_y, "torsion": s.GJ, "axial": s.EA}[gauges.family]
        energy += 0.5 * stiffness * (eps ** 2) @ w
        if gauges.family in "yz" and link.theory == "timoshenko":
            modes, columns = sensors.modes_of(gauges)
            eta = np.array(gauges.positions)
            shear = np.array([m.displacement_d(eta) - m.rotation(eta) for m in modes]).T
            kGA = s.kGA_y if gauges.family == "y" else s.kGA_z
            energy += 0.5 * kGA * ((result.x[:, list(columns)] @ shear.T) ** 2) @ w
    np.testing.assert_allclose(energy, result.potential, rtol=1e-10, atol=1e-10 * result.potential.max())
    assert result.potential.max() > 1e-6


def test_euler_bernoulli_bending_strain_is_minus_c_times_w_second_difference(gauged_run):
    """On the Euler-Bernoulli link 2: eps = -c w'' with w'' the central second difference of the
    deflection sum delta_k(t) W_k(eta) (step 1e-3 m: truncation and round-off near 1e-6)."""
    robot, sensors, _, _, result, _ = gauged_run
    eta, h, c = np.array([0.05, 0.2, 0.33]), 1e-3, 2.5e-3
    gauges = GaugeSet(2, "z", tuple(eta), fibre=c)
    strains = StrainGauges(robot, [gauges]).strain(result.x)
    modes, columns = sensors.modes_of(gauges)
    w = lambda x: result.x[:, list(columns)] @ np.array([m.displacement(x) for m in modes])
    second = (w(eta + h) - 2 * w(eta) + w(eta - h)) / h ** 2
    np.testing.assert_allclose(strains, -c * second, rtol=0, atol=1e-5 * np.abs(strains).max())


def test_run_deflection_estimated_from_the_gauges_is_the_runs(gauged_run):
    """Link 2's y modes estimated from three gauges along the run are the run's coordinates, and the
    estimated tip deflection is the result's tip_deflection (the modes' tip values are 1)."""
    robot, sensors, _, _, result, _ = gauged_run
    gauges = GaugeSet(2, "y", (0.05, 0.15, 0.3), fibre=0.75e-3, gauge_factor=2.1, arms=2)
    paper = StrainGauges(robot, [gauges])
    estimate = paper.estimate(gauges, paper.strain(result.x))
    np.testing.assert_allclose(estimate.delta, result.x[:, list(estimate.coordinates)], rtol=0,
                               atol=1e-12 * np.abs(result.x[:, list(estimate.coordinates)]).max())
    np.testing.assert_allclose(estimate.deflection(robot.links[1].length), result.tip_deflection("y")[:, 1],
                               rtol=0, atol=1e-12 * np.abs(result.tip_deflection("y")[:, 1]).max())
    np.testing.assert_allclose(paper.bridge_output(result.x), 2.1 * 2 / 4 * paper.strain(result.x), rtol=1e-15)
    both = StrainGauges(robot, [GaugeSet(1, "z", (0.1,), fibre=1e-3), gauges])
    np.testing.assert_allclose(both.strain(result.x)[:, both.rows_of(gauges)], paper.strain(result.x), rtol=1e-14)
    with pytest.raises(GaugeError, match="is not one of this StrainGauges' gauge sets"):
        paper.rows_of(GaugeSet(1, "z", (0.1,), fibre=1e-3))
    assert [name for name in paper.channels(result)] == ["eps2y_1", "eps2y_2", "eps2y_3", "eps2y_1_bridge",
                                                         "eps2y_2_bridge", "eps2y_3_bridge"]


def test_bad_channels_are_refused(gauged_run):
    result = gauged_run[4]
    n = len(result.t)
    for channels, message in (({"q1": ("rad", np.zeros(n))}, "'q1' must be a new identifier"),
                              ({"tip_defl_y_1": ("m", np.zeros(n))}, "must be a new identifier"),
                              ({"a b": ("m", np.zeros(n))}, "must be a new identifier"),
                              ({"s": ("[m]", np.zeros(n))}, "the unit must be a string without brackets"),
                              ({"s": ("N, m", np.zeros(n))}, "without brackets or commas"),
                              ({"s": ("m", np.zeros(n + 1))}, rf"expected shape \({n},\)")):
        with pytest.raises(ValueError, match=message):
            result.with_channels(channels)
    once = result.with_channels({"s": ("m", np.zeros(n))})
    with pytest.raises(ValueError, match="'s' must be a new identifier"):
        once.with_channels({"s": ("m", np.ones(n))})
    with pytest.raises(KeyError, match="no channel 'x'"):
        once.channel("x")
def test_static_correction_along_a_history_is_linear_in_the_loads(gauged_run):
    """Loads given as histories (arrays over the samples) correct every sample like the same loads
    given as numbers, in strain, channels and bridge outputs; link 2's z gauges stay modal."""
    robot, _, _, _, result, _ = gauged_run
    sets = [GaugeSet(2, "y", (0.05, 0.15, 0.3), fibre=0.75e-3, gauge_factor=2.1, arms=2),
            GaugeSet(2, "z", (0.1,), fibre=1e-3)]
    sensors = StrainGauges(robot, sets)
    n = len(result.t)
    force, moment = np.linspace(-0.3, 0.5, n), np.cos(np.linspace(0.0, 3.0, n))
    history = [LinkLoads(2, "y", tip_force=force, tip_moment=0.1, distributed=(moment,))]
    strains = sensors.strain(result.x, history)
    for k in (0, n // 2, n - 1):
        once = [LinkLoads(2, "y", tip_force=force[k], tip_moment=0.1, distributed=(moment[k],))]
        np.testing.assert_allclose(strains[k], sensors.strain(result.x[k], once), rtol=1e-13, atol=1e-20)
    np.testing.assert_array_equal(strains[:, 3], sensors.strain(result.x)[:, 3])
    assert np.abs(strains[:, :3] - sensors.strain(result.x)[:, :3]).max() > 1e-6
    channels = sensors.channels(result, history)
    np.testing.assert_array_equal(channels["eps2y_2"][1], strains[:, 1])
    np.testing.assert_allclose(channels["eps2y_2_bridge"][1], 2.1 * 2 / 4 * strains[:, 1], rtol=1e-15)
    with pytest.raises(GaugeError, match="the loads are a history of"):
        sensors.strain(result.x[:3], history)


@pytest.mark.parametrize("kwargs, message", [
    (dict(link=0, family="y"), "link: must be a 1-based link number"),
    (dict(link=1, family="axial"), "family: the static correction is for bending"),
    (dict(link=1, family="y", tip_force=math.inf), "tip_force: must be a finite number"),
    (dict(link=1, family="y", tip_moment="1"), "tip_moment: must be a finite number"),
    (dict(link=1, family="z", distributed=1.0), "distributed: must be a tuple of polynomial coefficients"),
    (dict(link=1, family="z", distributed_moment=(0.0, np.zeros((2, 2)))), r"distributed_moment\[1\]: must be"),
])
def test_bad_loads_name_the_field(kwargs, message):
    with pytest.raises(GaugeError, match=message):
        LinkLoads(**kwargs)


def test_loads_that_no_gauge_reads_or_of_different_lengths_are_refused():
    sensors = StrainGauges(strip("timoshenko", 2), [GaugeSet(1, "y", (0.1, 0.2), fibre=FIBRE)])
    x = np.zeros((4, sensors.ndof))
    with pytest.raises(GaugeError, match="no gauge set of this StrainGauges reads link 1's z strain"):
        sensors.strain(x, [LinkLoads(1, "z", tip_force=1.0)])
    with pytest.raises(GaugeError, match="its histories have different lengths"):
        sensors.strain(x, [LinkLoads(1, "y", tip_force=np.ones(4), tip_moment=np.ones(3))])
    with pytest.raises(GaugeError, match="the loads' histories have different lengths"):
        sensors.strain(x, [LinkLoads(1, "y", tip_force=np.ones(4)), LinkLoads(1, "y", tip_force=np.ones(3))])
    with pytest.raises(GaugeError, match="loads must be a sequence of LinkLoads"):
        sensors.strain(x, [(1, "y", 1.0)])
    with pytest.raises(GaugeError, match="reads link 2's y strain"):
        sensors.strain(x, [LinkLoads(2, "y", tip_force=1.0)])


def test_the_corrections_stiffness_is_the_models():
    """bending_stiffness (the static correction's K, computed alone) equals the K of the model's modal
    integrals on each bending family, to 1e-13 of its largest entry."""
    robot = strip("timoshenko", 3)
    robot = replace(robot, links=(replace(robot.links[0], modes=ModeCounts(y=3, z=2, axial=1), tip_mass=0.1),))
    integrals = robot_integrals(robot)[0]
    sensors = StrainGauges(robot, [GaugeSet(1, family, (0.1,), fibre=1e-3) for family in ("y", "z")])
    for gauges in sensors.gauge_sets:
        modes, _ = sensors.modes_of(gauges)
        family = [k for k, m in enumerate(integrals.modes) if m.family == gauges.family]
        K = integrals.K[np.ix_(family, family)]
        np.testing.assert_allclose(bending_stiffness(robot.links[0], gauges.family, modes), K,
                                   rtol=0, atol=1e-13 * np.abs(K).max())


def test_first_link_loads_see_gravity_in_the_models_frame_1(flexible_1link, built_model):
    """With a twisted joint (alpha, theta0) and gravity off every axis, first_link_loads' weight per
    length is rhoA R_1^T g with R_1 the compiled model's orientation of the undeformed link's tip frame
    (frame 1), to 1e-14; with q_ddot the y plane adds -rhoA q_ddot eta, the tip mass -M q_ddot l."""
    robot = flexible_1link
    model = built_model(robot)
    link = robot.links[0]
    for q, qdd in ((0.0, 0.0), (0.7, -3.0), (-2.5, 1.5)):
        x = np.zeros(model.ndof)
        x[0] = q
        gravity = model.frame_poses(x)[0][:3, :3].T @ np.array(robot.gravity)
        y, z = first_link_loads(robot, q, qdd)
        rho_a, tip = link.section.mass_per_length, link.tip_mass
        np.testing.assert_allclose([y.distributed[0], z.distributed[0]], rho_a * gravity[1:], rtol=1e-14)
        np.testing.assert_allclose([y.distributed[1], y.tip_force, z.tip_force],
                                   [-rho_a * qdd, tip * (gravity[1] - qdd * link.length), tip * gravity[2]],
                                   rtol=1e-14, atol=1e-15)
        assert (y.family, z.family, z.tip_moment, z.distributed_moment) == ("y", "z", 0.0, ())
    with pytest.raises(TypeError, match="first_link_loads"):
        first_link_loads("arm", 0.0, 0.0)


@pytest.mark.parametrize("theory", ["euler-bernoulli", "timoshenko"])
def test_estimate_with_the_known_load_recovers_the_modes_static_solution(theory):
    """Three gauges reading the closed-form strains of the static tip load, estimated with that load
    given: the three modes' static solution K delta = Q to 1e-10 (its deflection 0.144 % off the
    closed form, the truncation error of a 3-mode static solution), where the plain estimate is
    0.25 % off; loads on another link or family are refused."""
    robot = strip(theory, 3)
    gauges = GaugeSet(1, "y", (0.1 * LENGTH, 0.4 * LENGTH, 0.7 * LENGTH), fibre=FIBRE)
    sensors = StrainGauges(robot, [GaugeSet(1, "y", (0.2,), fibre=FIBRE)])      # any set on the robot
    strains = closed_form_stress(gauges.positions) / E
    load = [LinkLoads(1, "y", tip_force=LOAD)]
    estimate = sensors.estimate(gauges, strains, load)
    np.testing.assert_allclose(estimate.delta, static_tip_load(estimate.modes, theory), rtol=1e-10)
    eta = np.linspace(0.0, LENGTH, 201)
    exact = closed_form_deflection(eta, theory)
    corrected = np.abs(estimate.deflection(eta) - exact).max() / exact[-1]
    plain = np.abs(sensors.estimate(gauges, strains).deflection(eta) - exact).max() / exact[-1]
    assert corrected < 1.6e-3 < 2.0e-3 < plain, (corrected, plain)
    with pytest.raises(GaugeError, match="are not on the gauges' link 1 and family 'y'"):
        sensors.estimate(gauges, strains, [LinkLoads(1, "z", tip_force=LOAD)])
