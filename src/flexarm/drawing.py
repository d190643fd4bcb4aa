"""The deformed arm as points in the base frame, for figures and animations.

In: a model and a state x. Out: for every link, points along its deformed centre line in the base
frame, from docs/model.md's chain ("Kinematics"): ``T_1 = A_1``, ``T_hat_i = T_i E_i``,
``T_{i+1} = T_hat_i A_{i+1}``, a point at eta of link i being ``T_i (eta_hat + sum_j delta_ij r_ij(eta))``
with ``E_i = H_i + sum_j delta_ij M_ij`` (the linearised tip rotation). The mode shapes are the model's
own (:func:`flexarm.modal_integrals.robot_integrals`). Deflections can be exaggerated by a factor
(every modal coordinate times it), which a figure states.
"""
from __future__ import annotations

import math

import numpy as np

from .modal_integrals import robot_integrals


class ArmGeometry:
    """The shapes of a model's links, sampled at ``n_points`` stations of each, for drawing it."""

    def __init__(self, model, n_points: int = 25):
        self.model = model
        robot = model.robot
        self._integrals = robot_integrals(robot)
        self._eta = [np.linspace(0.0, link.length, n_points) for link in robot.links]
        self._shapes = [self._sampled(integrals, eta) for integrals, eta in zip(self._integrals, self._eta)]
        links, families = np.array(model.coordinate_links), np.array(model.coordinate_families)
        modal = ~np.isin(families, ("joint", "motor"))     # an elastic joint's motor angle is no mode
        self._modes = [np.flatnonzero((links == i + 1) & modal) for i in range(model.n_links)]

    @staticmethod
    def _sampled(integrals, eta):
        """Displacement vectors r_k(eta) (m, n, 3) and the tip's M_k blocks (m, 3, 4)."""
        m = len(integrals.modes)
        r = np.zeros((m, eta.size, 3))
        tip = np.zeros((m, 3, 4))
        for k, mode in enumerate(integrals.modes):
            c, d, s = integrals.components[k], integrals.rotation_components[k], integrals.rotation_signs[k]
            if c >= 0:
                r[k, :, c] = mode.displacement(eta)
                tip[k, c, 3] = mode.displacement(np.array([eta[-1]]))[0]
            if d >= 0:
                theta = np.zeros(3)
                theta[d] = s * mode.rotation(np.array([eta[-1]]))[0]
                tip[k, :, :3] = _skew(theta)   # [theta]x: the rotation block of M_k
        return r, tip

    def links(self, x, exaggeration: float = 1.0) -> list[np.ndarray]:
        """Base-frame points along each link's deformed centre line, each (n_points, 3)."""
        x = np.asarray(x, dtype=float)
        frame, points = np.eye(4), []
        for i, joint in enumerate(self.model.robot.joints):
            frame = frame @ _joint_transform(joint, x[self.model.joint_indices[i]])
            delta = exaggeration * x[self._modes[i]]
            r, tip = self._shapes[i]
            local = np.zeros((self._eta[i].size, 3))
            local[:, 0] = self._eta[i]
            local += np.tensordot(delta, r, axes=1)
            points.append(local @ frame[:3, :3].T + frame[:3, 3])
            link_transform = np.eye(4)
            link_transform[0, 3] = self._eta[i][-1]
            link_transform[:3] += np.tensordot(delta, tip, axes=1)
            frame = frame @ link_transform
        return points


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _joint_transform(joint, q):
    """A_i = RotX(alpha) TransZ(d) RotZ(theta0 + q) (docs/model.md, "Kinematics")."""
    ca, sa = math.cos(joint.alpha), math.sin(joint.alpha)
    ct, st = math.cos(joint.theta0 + q), math.sin(joint.theta0 + q)
    rot_x = np.array([[1, 0, 0, 0], [0, ca, -sa, 0], [0, sa, ca, 0], [0, 0, 0, 1.0]])
    trans_z = np.eye(4)
    trans_z[2, 3] = joint.d
    rot_z = np.array([[ct, -st, 0, 0], [st, ct, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    return rot_x @ trans_z @ rot_z
