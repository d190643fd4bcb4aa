"""Rigid-limit reference: Pinocchio's CRBA and RNEA on the rigid limit of a flexarm robot.

A test reference, written without the generator. In: a :class:`flexarm.Robot` (its modes are
ignored). Out: a ``pinocchio.Model`` of the same chain of rigid links, and from it the inertia matrix
``I(q)`` (``pin.crba``) and the remaining dynamics ``Re = tau - rnea(q, qd, 0)`` of docs/model.md, eq. 46
(``pin.rnea`` includes gravity), and the kinetic and gravitational energies.

Joint i is a revolute joint about its own z axis (``JointModelRZ``) whose frame is frame i of
docs/model.md: it is placed in its parent's frame by ``TransX(l_{i-1}) RotX(alpha_i) TransZ(d_i)
RotZ(theta0_i)``, which is ``H_{i-1} A_i(q_i = 0)`` (no translation for i = 1, whose parent is the
base). Link i is a rod on x_i from 0 to l_i: mass ``rho l``, centre at ``l/2``, inertia about the
centre ``diag(0, rho l^3/12, rho l^3/12) + l diag(J)``, the line of mass's and its sections' rotary
inertia J per length. The tip load of link i (the next motor, or the payload) is a body at
``(l_i, 0, 0)`` of frame i with its mass M and its inertia ``diag(J_tip)`` about its centre; the
frame there is the tip frame (:func:`add_tip_frames`). With
``robot.rotary_inertia = "paper"`` (docs/model.md, "Rotary inertia") the rigid arm has no rotary
inertia: J and J_tip are left out.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin


def joint_placement(robot, i):
    """Placement of joint ``i`` (0-based) in its parent joint's frame.

    Parameters
    ----------
    robot : flexarm.Robot
    i : int
        0-based joint index.

    Returns
    -------
    pin.SE3
        ``TransX(l_{i-1}) RotX(alpha_i) TransZ(d_i) RotZ(theta0_i)``.
    """
    joint = robot.joints[i]
    offset = robot.links[i - 1].length if i > 0 else 0.0
    shift = pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0]))
    twist = pin.SE3(pin.utils.rotate("x", joint.alpha), np.zeros(3))
    lift = pin.SE3(np.eye(3), np.array([0.0, 0.0, joint.d]))
    turn = pin.SE3(pin.utils.rotate("z", joint.theta0), np.zeros(3))
    return shift * twist * lift * turn


def link_inertia(link, rotary=True):
    """Spatial inertia of a rigid link as a rod on its x axis, in its joint frame.

    Parameters
    ----------
    link : flexarm.Link
    rotary : bool
        Whether the sections' rotary inertia counts.

    Returns
    -------
    pin.Inertia
        Mass ``rho l`` at ``(l/2, 0, 0)``, inertia about the centre ``diag(0, rho l^3/12, rho l^3/12)``
        plus ``l diag(Jxx, Jyy, Jzz)`` when ``rotary``.
    """
    rho, length = link.section.mass_per_length, link.length
    mass = rho * length
    bending = mass * length**2 / 12.0
    sections = length * np.diag(link.section.rotary_inertia) if rotary else np.zeros((3, 3))
    return pin.Inertia(mass, np.array([length / 2.0, 0.0, 0.0]), np.diag([0.0, bending, bending]) + sections)


def tip_inertia(link, rotary=True):
    """Spatial inertia of the tip load at ``(l, 0, 0)`` of a link, in its joint frame.

    Parameters
    ----------
    link : flexarm.Link
    rotary : bool
        Whether its rotary inertia ``diag(tip_inertia)`` counts (else a point mass).

    Returns
    -------
    pin.Inertia
    """
    inertia = np.diag(link.tip_inertia) if rotary else np.zeros((3, 3))
    return pin.Inertia(link.tip_mass, np.array([link.length, 0.0, 0.0]), inertia)


def pinocchio_model(robot):
    """Pinocchio model of the rigid limit of ``robot`` (modes ignored).

    Parameters
    ----------
    robot : flexarm.Robot

    Returns
    -------
    pin.Model
        ``robot.n_links`` revolute joints, ``nq = nv = n_links``, gravity ``robot.gravity``; rotary
        inertias as ``robot.rotary_inertia`` says (module docstring).
    """
    model = pin.Model()
    parent, rotary = 0, robot.rotary_inertia == "absolute"
    for i, link in enumerate(robot.links):
        parent = model.addJoint(parent, pin.JointModelRZ(), joint_placement(robot, i), f"q{i + 1}")
        model.appendBodyToJoint(parent, link_inertia(link, rotary), pin.SE3.Identity())
        model.appendBodyToJoint(parent, tip_inertia(link, rotary), pin.SE3.Identity())
    model.gravity.linear = np.asarray(robot.gravity, dtype=float)
    return model


def add_tip_frames(model, robot):
    """Add a frame at the tip ``(l_i, 0, 0)`` of every link, in its joint frame (the tip frames of
    docs/model.md in the rigid limit; the last is the end effector).

    Parameters
    ----------
    model : pin.Model
        From :func:`pinocchio_model` of ``robot`` (joint i + 1 moves link i).
    robot : flexarm.Robot

    Returns
    -------
    list of int
        The frame ids, link by link.
    """
    tips = [pin.SE3(np.eye(3), np.array([link.length, 0.0, 0.0])) for link in robot.links]
    return [model.addFrame(pin.Frame(f"tip{i + 1}", i + 1, 0, tip, pin.FrameType.OP_FRAME))
            for i, tip in enumerate(tips)]


def mass_matrix(model, q):
    """Joint-space inertia matrix by the composite rigid body algorithm.

    Parameters
    ----------
    model : pin.Model
    q : ndarray, shape (n_links,)

    Returns
    -------
    ndarray, shape (n_links, n_links)
        ``I(q)``, symmetrised (CRBA fills the upper triangle only).
    """
    upper = np.triu(pin.crba(model, model.createData(), np.asarray(q, dtype=float)))
    return upper + np.triu(upper, 1).T


def rhs(model, q, qd, tau):
    """Remaining dynamics ``Re = tau - rnea(q, qd, 0)`` (velocity terms and gravity).

    Parameters
    ----------
    model : pin.Model
    q, qd, tau : ndarray, shape (n_links,)

    Returns
    -------
    ndarray, shape (n_links,)
    """
    q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    bias = pin.rnea(model, model.createData(), q, qd, np.zeros(model.nv))
    return np.asarray(tau, dtype=float) - bias


def energy(model, q, qd):
    """Kinetic and gravitational energy of the rigid chain.

    Parameters
    ----------
    model : pin.Model
    q, qd : ndarray, shape (n_links,)

    Returns
    -------
    kinetic, potential : float
        ``potential = -sum m g.c`` over the bodies (zero at the base origin, as docs/model.md's V_g).
    """
    q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    data = model.createData()
    return (float(pin.computeKineticEnergy(model, data, q, qd)),
            float(pin.computePotentialEnergy(model, data, q)))
