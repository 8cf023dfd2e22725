"""Layout of the flat state vector integrated by the fixed-step loop.

``x = [load (13) | quad 0 (17) | quad 1 (17) | ...]`` with

* load: position (3, world, m), velocity (3, world, m/s), quaternion (4, w x y z, body->world),
  angular velocity (3, body, rad/s);
* quadrotor i: the same 13 rigid-body entries, then the four rotor speeds (rad/s, eq. 5 states).
"""

from __future__ import annotations

from slcli.model.rotation import Quat, Vec3, inline_jit

LOAD_SIZE = 13
QUAD_SIZE = 17
POS, VEL, QUAT, OMEGA, ROTORS = 0, 3, 6, 10, 13


def state_size(n_quadrotors: int) -> int:
    return LOAD_SIZE + QUAD_SIZE * n_quadrotors


@inline_jit
def quad_base(i: int) -> int:
    """Index of quadrotor i's first state entry."""
    return LOAD_SIZE + QUAD_SIZE * i


@inline_jit
def vec3(x, start: int) -> Vec3:
    return (x[start], x[start + 1], x[start + 2])


@inline_jit
def quat(x, start: int) -> Quat:
    return (x[start], x[start + 1], x[start + 2], x[start + 3])


@inline_jit
def rotor_speeds(x, base: int) -> tuple[float, float, float, float]:
    """The four rotor speeds of the quadrotor whose state starts at ``base`` (rad/s)."""
    return (x[base + ROTORS], x[base + ROTORS + 1], x[base + ROTORS + 2], x[base + ROTORS + 3])


@inline_jit
def put3(out, start: int, v: Vec3) -> None:
    out[start] = v[0]
    out[start + 1] = v[1]
    out[start + 2] = v[2]


@inline_jit
def put4(out, start: int, q: Quat) -> None:
    out[start] = q[0]
    out[start + 1] = q[1]
    out[start + 2] = q[2]
    out[start + 3] = q[3]
