"""Modified Denavit-Hartenberg (Craig) kinematics in plain NumPy.

This is the reference the MuJoCo models are checked against: a link transform is
``T_{i-1,i} = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i + offset_i) Tz(d_i)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleguide.data.goal_frames import quat_multiply


@dataclass(frozen=True)
class MDHJoint:
    """One revolute joint in modified DH convention (metres, radians)."""

    alpha: float  # twist of the previous link, about x_{i-1}
    a: float  # length of the previous link, along x_{i-1}
    d: float  # offset along the new z_i
    offset: float = 0.0  # theta offset from the mathematical to the mechanical zero


def mdh_transform(joint: MDHJoint, theta: float) -> np.ndarray:
    """Homogeneous transform of one modified-DH link at joint angle ``theta``."""
    ca, sa = np.cos(joint.alpha), np.sin(joint.alpha)
    ct, st = np.cos(theta + joint.offset), np.sin(theta + joint.offset)
    return np.array(
        [
            [ct, -st, 0.0, joint.a],
            [st * ca, ct * ca, -sa, -sa * joint.d],
            [st * sa, ct * sa, ca, ca * joint.d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def mdh_forward(table: tuple[MDHJoint, ...], q: np.ndarray) -> np.ndarray:
    """Base-to-flange transform of a serial chain for joint angles ``q``."""
    q = np.asarray(q, dtype=float)
    if q.shape != (len(table),):
        raise ValueError(f"expected {len(table)} joint angles, got shape {q.shape}")
    T = np.eye(4)
    for joint, theta in zip(table, q, strict=True):
        T = T @ mdh_transform(joint, theta)
    return T


def mdh_body_offset(joint: MDHJoint, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Fixed part of a link transform as a MuJoCo body ``(pos, quat)``.

    ``Rx(alpha) Tx(a) Rz(theta) Tz(d)`` equals ``Tx(a) Rx(alpha) Tz(d) Rz(theta)``, so a
    body placed at ``Tx(a) Rx(alpha) Tz(d)`` with a hinge about its own z reproduces it.
    """
    ca, sa = np.cos(joint.alpha), np.sin(joint.alpha)
    pos = scale * np.array([joint.a, -sa * joint.d, ca * joint.d])
    quat_alpha = np.array([np.cos(joint.alpha / 2), np.sin(joint.alpha / 2), 0.0, 0.0])
    if joint.offset:
        quat_offset = np.array([np.cos(joint.offset / 2), 0.0, 0.0, np.sin(joint.offset / 2)])
        quat_alpha = quat_multiply(quat_alpha, quat_offset)
    return pos, quat_alpha
