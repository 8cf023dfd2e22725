"""The slung load: a rigid box pulled by the cables (report eq. 8, 9; Table 2)."""

from __future__ import annotations

from slcli.model.rotation import Vec3, add, cross, inline_jit, mul, scale, sub


@inline_jit
def load_accelerations(
    gravity: float,
    mass: float,
    inertia: Vec3,
    drag: Vec3,
    airspeed: Vec3,
    omega: Vec3,
    total_force_world: Vec3,
    total_moment_body: Vec3,
) -> tuple[Vec3, Vec3]:
    """Eq. 8 (world acceleration) and eq. 9 (body angular acceleration).

    ``total_force_world`` is sum F_i plus any disturbance; ``total_moment_body`` is
    sum rho_i x F_i (F_i in body axes) plus any disturbance moment. ``airspeed`` is the
    velocity relative to the air, v - wind (the report's v in still air).
    """
    accel = add(
        scale(1.0 / mass, sub(total_force_world, mul(drag, airspeed))), (0.0, 0.0, -gravity)
    )
    torque = sub(total_moment_body, cross(omega, mul(inertia, omega)))
    alpha = (torque[0] / inertia[0], torque[1] / inertia[1], torque[2] / inertia[2])
    return accel, alpha
