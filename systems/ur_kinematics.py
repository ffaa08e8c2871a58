"""Closed-form kinematics of the UR5e (standard DH, docs/design.md §5), numpy only.

The shipped ``models/ur5e.urdf`` is built from the official DH parameters, so the flange
(``tool0``) pose in the arm's ``base_link`` frame is the DH product below, and every flange
pose has up to 8 exact joint solutions (shoulder left/right, wrist up/down, elbow up/down;
Hawkins, "Analytic inverse kinematics for the Universal Robots UR-5/UR-10 arms", 2013).
:class:`hardprobe.systems.probe_ik.ProbeIk` uses them as the IK's branches: a local solver
seeded from one configuration finds only the branch and the stylus roll near that seed.
"""

from __future__ import annotations

import numpy as np

#: UR5e DH parameters (m, rad): a, d, alpha of joints 1..6.
UR5E_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
UR5E_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
UR5E_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)


def _dh(theta, i: int) -> np.ndarray:
    """The 4x4 transform of DH joint i (0-based) at angle theta (rad); (..., 4, 4) for an
    array of angles."""
    theta = np.asarray(theta, dtype=float)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(UR5E_ALPHA[i]), np.sin(UR5E_ALPHA[i])
    a, d = UR5E_A[i], UR5E_D[i]
    T = np.zeros((*theta.shape, 4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 2], T[..., 0, 3] = ct, -st * ca, st * sa, a * ct
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = st, ct * ca, -ct * sa, a * st
    T[..., 2, 1], T[..., 2, 2], T[..., 2, 3] = sa, ca, d
    T[..., 3, 3] = 1.0
    return T


def forward(q) -> np.ndarray:
    """X_base_tool0 (4x4, m) at joint positions q (6, rad); (N, 4, 4) for q of shape (N, 6)."""
    q = np.asarray(q, dtype=float)
    T = _dh(q[..., 0], 0)
    for i in range(1, 6):
        T = T @ _dh(q[..., i], i)
    return T


def inverse(T_base_tool0: np.ndarray, tolerance: float = 1e-9) -> list[np.ndarray]:
    """Every joint solution (6, rad, each joint in (-pi, pi]) of the flange pose
    ``T_base_tool0`` (4x4, m), up to 8; none where the pose is out of reach. Wrist-singular
    branches (sin q5 ~ 0) are left out: there q6 is not determined."""
    T = np.asarray(T_base_tool0, dtype=float)
    a2, a3 = UR5E_A[1], UR5E_A[2]
    d4, d6 = UR5E_D[3], UR5E_D[5]
    p06 = T[:3, 3]
    p05 = p06 - d6 * T[:3, 2]
    r = np.hypot(p05[0], p05[1])
    if r < abs(d4):
        return []
    solutions = []
    psi = np.arctan2(p05[1], p05[0])
    phi = np.arccos(np.clip(d4 / r, -1.0, 1.0))
    for q1 in (psi + phi + np.pi / 2, psi - phi + np.pi / 2):
        s1, c1 = np.sin(q1), np.cos(q1)
        c5 = (p06[0] * s1 - p06[1] * c1 - d4) / d6
        if abs(c5) > 1.0 + tolerance:
            continue
        for q5 in (np.arccos(np.clip(c5, -1.0, 1.0)), -np.arccos(np.clip(c5, -1.0, 1.0))):
            s5 = np.sin(q5)
            if abs(s5) < 1e-6:
                continue
            x, y = T[:3, 0], T[:3, 1]
            q6 = np.arctan2((-y[0] * s1 + y[1] * c1) / s5, (x[0] * s1 - x[1] * c1) / s5)
            T14 = np.linalg.inv(_dh(q1, 0)) @ T @ np.linalg.inv(_dh(q5, 4) @ _dh(q6, 5))
            px, py = T14[0, 3], T14[1, 3]
            c3 = (px * px + py * py - a2 * a2 - a3 * a3) / (2 * a2 * a3)
            if abs(c3) > 1.0 + tolerance:
                continue
            for q3 in (np.arccos(np.clip(c3, -1.0, 1.0)), -np.arccos(np.clip(c3, -1.0, 1.0))):
                q2 = np.arctan2(-py, -px) - np.arcsin(
                    np.clip(-a3 * np.sin(q3) / np.hypot(px, py), -1.0, 1.0)
                )
                T34 = np.linalg.inv(_dh(q2, 1) @ _dh(q3, 2)) @ T14
                q4 = np.arctan2(T34[1, 0], T34[0, 0])
                q = np.array([q1, q2, q3, q4, q5, q6])
                solutions.append(np.angle(np.exp(1j * q)))
    return solutions
