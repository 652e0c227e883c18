"""The arc fit and the PAHF update with the trigonometry of their angles (numpy, for the tests).

The compiled kernels take the sines and cosines from the chord and the step vector instead
(exact identities, docs/conventions.md#arc-fitting); this is the formula as written there, one
segment at a time with homogeneous transforms, the reference they are checked against.
"""

from __future__ import annotations

import math

import numpy as np

from contiplan.kinematics.robot import Robot


def _rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def auxiliary_direction(n: np.ndarray, theta_rot: float, theta_y: float) -> np.ndarray:
    """``F(theta_rot) G(theta_y) n`` (3,) of a unit step direction ``n`` (3,), straight from
    docs/conventions.md#eqs-3-5-auxiliary-point (angles in rad)."""
    theta_z = math.atan2(n[1], n[0])
    g = _rz(theta_z) @ _ry(theta_y) @ _rz(-theta_z)
    cross = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    f = np.eye(3) * math.cos(theta_rot) + (1 - math.cos(theta_rot)) * np.outer(n, n)
    f = f + math.sin(theta_rot) * cross
    return f @ g @ n


def segment(length: float, phi: float, theta: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (3, 3) and end point (3,) of one segment in its base frame (paper Eq. 1)."""
    rotation = _rz(phi) @ _ry(theta) @ _rz(-phi)
    if theta == 0.0:
        planar = np.array([0.0, 0.0, length])
    else:  # 2 sin^2(theta/2) for 1 - cos(theta): no cancellation at small theta; each term
        # divided by theta before the length multiplies it, so a subnormal theta cannot overflow
        terms = np.array([2 * math.sin(theta / 2) ** 2 / theta, 0.0, math.sin(theta) / theta])
        planar = length * terms
    return rotation, _rz(phi) @ planar


def arc(rotation: np.ndarray, origin: np.ndarray, target: np.ndarray, previous_phi: float):
    """``(L, phi, theta)`` of the arc from ``origin`` along ``rotation[:, 2]`` to ``target``."""
    x, y, z = rotation.T @ (target - origin)
    lateral = math.hypot(x, y)
    chord = math.hypot(lateral, z)
    if chord < 1e-12:
        return 0.0, previous_phi, 0.0
    theta = 2.0 * math.atan2(lateral, z)
    phi = previous_phi if lateral <= 1e-12 * chord else math.atan2(y, x)
    half = 0.5 * theta
    if half < 1e-4:
        return chord * (1.0 + half * half / 6.0), phi, theta
    return (chord * half / math.sin(half) if math.sin(half) >= 1e-12 else math.inf), phi, theta


def fit(robot: Robot, targets: np.ndarray, previous: np.ndarray):
    """``(config, joints, frames, limits)`` of the clamped fit through ``targets`` (n+1, 3)."""
    n = robot.n
    config = np.array(previous, dtype=float)
    joints, frames = [np.array(targets[0], dtype=float)], [np.eye(3)]
    limits = np.zeros(n, dtype=np.int64)
    for i in range(n):
        length, phi, theta = arc(frames[i], joints[i], targets[i + 1], config[n + i])
        if theta > robot.theta_max[i]:
            theta, limits[i] = robot.theta_max[i], 4
        if length > robot.length_max[i]:
            length, limits[i] = robot.length_max[i], limits[i] | 2
        elif length < robot.length_min[i]:
            length, limits[i] = robot.length_min[i], limits[i] | 1
        config[[i, n + i, 2 * n + i]] = length, phi, theta
        rotation, position = segment(length, phi, theta)
        joints.append(joints[i] + frames[i] @ position)
        frames.append(frames[i] @ rotation)
    return config, np.array(joints), np.array(frames), limits


def joint_targets(joints: np.ndarray, config: np.ndarray, target: np.ndarray, iv) -> np.ndarray:
    """The moved joints ``P'_0..P'_n`` (n+1, 3) of one PAHF update (docs/conventions.md)."""
    k_l, theta_rot, theta_y = iv
    n = len(config) // 3
    moved = joints.copy()
    moved[n] = target
    lengths = np.cumsum(config[:n])
    for i in range(n, 1, -1):
        step_vector = moved[i] - joints[i]
        step = np.linalg.norm(step_vector)
        if step < 1e-12:
            continue
        unit = step_vector / step
        towards = joints[i] + k_l * step * auxiliary_direction(unit, theta_rot, theta_y)
        towards -= joints[i - 1]
        norm = np.linalg.norm(towards)
        if norm < 1e-12:
            continue
        direction = 1.0 if towards @ step_vector >= 0.0 else -1.0
        ratio = lengths[i - 2] / lengths[i - 1]
        moved[i - 1] = joints[i - 1] + direction * ratio * step * towards / norm
    return moved


def pahf_run(robot: Robot, iv, points: np.ndarray):
    """Configurations (k+1, 3n), tip errors (k,) and limit masks (k, n) of PAHF along
    ``points`` from the start."""
    config = robot.initial_config()
    joints = _chain_points(config)
    configs, tips, masks = [config.copy()], [], []
    for target in points:
        config, joints, _, limits = fit(robot, joint_targets(joints, config, target, iv), config)
        configs.append(config.copy())
        tips.append(float(np.linalg.norm(joints[-1] - target)))
        masks.append(limits)
    return np.array(configs), np.array(tips), np.array(masks)


def _chain_points(config: np.ndarray) -> np.ndarray:
    n = len(config) // 3
    joints, frame = [np.zeros(3)], np.eye(3)
    for i in range(n):
        rotation, position = segment(config[i], config[n + i], config[2 * n + i])
        joints.append(joints[-1] + frame @ position)
        frame = frame @ rotation
    return np.array(joints)
