"""Small rigid-body helpers on 3-tuples and 4-tuples, compiled inline into the hot loop.

Vectors are 3-tuples, quaternions scalar-first 4-tuples ``(w, x, y, z)`` that rotate body vectors
into the world frame, rotation matrices tuples of three row 3-tuples. Working on tuples keeps the
equations legible and lets numba compile them without temporary arrays.

The ZYX Euler convention is the one of report eq. 3: ``D_e^q = Rz(psi) Ry(theta) Rx(phi)``.
Euler angles are only used for inputs and outputs; attitude is integrated as a quaternion.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

#: Small helpers: inlined into the caller at numba-IR level, so they cost no call.
inline_jit = njit(inline="always", cache=True)

#: The compiled functions of the step loop (RK4 step, controller, divergence check, logging).
#: ``error_model="numpy"`` makes a float division by zero give inf/nan (which the divergence check
#: reports) instead of raising ZeroDivisionError; all other results are bit-identical. A compiled
#: function with no raising path and no call to another compiled function lets numba drop the
#: reference counting of its array arguments: PlantParams holds nine arrays, and the atomic
#: incref/decref pairs of every call otherwise cost about as much as a physics step's arithmetic.
kernel_jit = njit(cache=True, error_model="numpy")


@inline_jit
def add(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@inline_jit
def sub(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@inline_jit
def scale(s: float, a: Vec3) -> Vec3:
    return (s * a[0], s * a[1], s * a[2])


@inline_jit
def mul(a: Vec3, b: Vec3) -> Vec3:
    """Element-wise product (diagonal matrix times vector)."""
    return (a[0] * b[0], a[1] * b[1], a[2] * b[2])


@inline_jit
def dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@inline_jit
def cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@inline_jit
def norm(a: Vec3) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@inline_jit
def matvec(m: Mat3, v: Vec3) -> Vec3:
    return (dot(m[0], v), dot(m[1], v), dot(m[2], v))


@inline_jit
def matTvec(m: Mat3, v: Vec3) -> Vec3:
    """Transpose(m) @ v: a world vector expressed in the body frame."""
    return (
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    )


@inline_jit
def column(m: Mat3, j: int) -> Vec3:
    return (m[0][j], m[1][j], m[2][j])


@inline_jit
def from_columns(c0: Vec3, c1: Vec3, c2: Vec3) -> Mat3:
    return ((c0[0], c1[0], c2[0]), (c0[1], c1[1], c2[1]), (c0[2], c1[2], c2[2]))


@inline_jit
def matTmat(a: Mat3, b: Mat3) -> Mat3:
    """Transpose(a) @ b."""
    return from_columns(
        matTvec(a, column(b, 0)), matTvec(a, column(b, 1)), matTvec(a, column(b, 2))
    )


@inline_jit
def vee_skew_part(m: Mat3) -> Vec3:
    """vee(m - m^T): the vector of the skew-symmetric part times two (report eq. 30)."""
    return (m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1])


@inline_jit
def quat_to_matrix(q: Quat) -> Mat3:
    """Rotation matrix D_e^q (body -> world) of a unit quaternion."""
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


@inline_jit
def quat_derivative(q: Quat, omega_body: Vec3) -> Quat:
    """q_dot = 1/2 q (x) (0, omega): attitude kinematics with the body angular velocity."""
    w, x, y, z = q
    p, qq, r = omega_body
    return (
        0.5 * (-x * p - y * qq - z * r),
        0.5 * (w * p + y * r - z * qq),
        0.5 * (w * qq + z * p - x * r),
        0.5 * (w * r + x * qq - y * p),
    )


# ---------------------------------------------------------------------------------------------
# Array conversions used outside the hot loop (inputs, outputs, controllers at T_opt).
# ---------------------------------------------------------------------------------------------


def euler_to_matrix(roll_rad: Any, pitch_rad: Any, yaw_rad: Any) -> np.ndarray:
    """Report eq. 3: D_e^q for ZYX Euler angles (phi, theta, psi).

    Scalars give a (3, 3) matrix; arrays of angles give a stack (..., 3, 3).
    """
    cf, sf = np.cos(roll_rad), np.sin(roll_rad)
    ct, st = np.cos(pitch_rad), np.sin(pitch_rad)
    cp, sp = np.cos(yaw_rad), np.sin(yaw_rad)
    m = np.empty(np.shape(cf) + (3, 3))  # C-contiguous, so m[k] is too
    m[..., 0, 0], m[..., 0, 1], m[..., 0, 2] = (
        ct * cp,
        sf * st * cp - cf * sp,
        cf * st * cp + sf * sp,
    )
    m[..., 1, 0], m[..., 1, 1], m[..., 1, 2] = (
        ct * sp,
        sf * st * sp + cf * cp,
        cf * st * sp - sf * cp,
    )
    m[..., 2, 0], m[..., 2, 1], m[..., 2, 2] = -st, sf * ct, cf * ct
    return m


def matrix_to_quaternion(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    quat = np.array(q)
    return quat / np.linalg.norm(quat) * (1.0 if quat[0] >= 0 else -1.0)


def quaternions_to_matrices(q: np.ndarray) -> np.ndarray:
    """Batch version of quat_to_matrix: (..., 4) -> (..., 3, 3)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - w * z)
    m[..., 0, 2] = 2 * (x * z + w * y)
    m[..., 1, 0] = 2 * (x * y + w * z)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - w * x)
    m[..., 2, 0] = 2 * (x * z - w * y)
    m[..., 2, 1] = 2 * (y * z + w * x)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def rotate(q_wxyz: ArrayLike, v_body: ArrayLike) -> np.ndarray:
    """D_e^q v (eq. 3): body-frame vectors ``v_body`` (..., K, 3) in the world frame.

    The unit quaternions ``q_wxyz`` (..., 4) each rotate their K vectors; the leading axes of
    ``v_body`` broadcast against those of ``q_wxyz`` (a (K, 3) array: the same vectors for every
    quaternion).
    """
    rot = quaternions_to_matrices(np.asarray(q_wxyz, dtype=float))
    return np.swapaxes(np.matmul(rot, np.swapaxes(np.asarray(v_body, dtype=float), -1, -2)), -1, -2)


def matrices_to_euler(m: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (roll, pitch, yaw) of rotation matrices (..., 3, 3), inverse of eq. 3."""
    roll = np.arctan2(m[..., 2, 1], m[..., 2, 2])
    pitch = -np.arcsin(np.clip(m[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(m[..., 1, 0], m[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def rotation_angle(m: np.ndarray) -> np.ndarray:
    """Angle [rad] of rotation matrices (..., 3, 3): the attitude error between two frames.

    atan2(sin, cos) from the skew and trace parts stays accurate near 0 and pi (arccos does not).
    """
    skew = np.stack(
        [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]],
        axis=-1,
    )
    sin_angle = 0.5 * np.linalg.norm(skew, axis=-1)
    cos_angle = 0.5 * (np.trace(m, axis1=-2, axis2=-1) - 1.0)
    return np.arctan2(sin_angle, cos_angle)


def euler_rates_to_body_rates(euler_rad: np.ndarray, euler_rate: np.ndarray) -> np.ndarray:
    """Body angular velocity (p, q, r) from ZYX Euler angles and their rates (..., 3)."""
    roll, pitch = euler_rad[..., 0], euler_rad[..., 1]
    droll, dpitch, dyaw = euler_rate[..., 0], euler_rate[..., 1], euler_rate[..., 2]
    p = droll - np.sin(pitch) * dyaw
    q = np.cos(roll) * dpitch + np.sin(roll) * np.cos(pitch) * dyaw
    r = -np.sin(roll) * dpitch + np.cos(roll) * np.cos(pitch) * dyaw
    return np.stack([p, q, r], axis=-1)


def quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The Hamilton product a (x) b of scalar-first quaternions (rotation b, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quaternion_exp(rotation_vector: np.ndarray) -> np.ndarray:
    """The unit quaternion of a rotation vector [rad]: exp(delta / 2)."""
    angle = float(np.linalg.norm(rotation_vector))
    if angle < 1e-300:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * rotation_vector / angle])


def quaternion_log(q: np.ndarray) -> np.ndarray:
    """The rotation vector [rad] of a unit quaternion (inverse of :func:`quaternion_exp`; the
    shorter of the two rotations q and -q stand for)."""
    q = q if q[0] >= 0 else -q
    s = float(np.linalg.norm(q[1:]))
    if s < 1e-300:
        return np.zeros(3)
    return 2.0 * math.atan2(s, q[0]) * q[1:] / s
