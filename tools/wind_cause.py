"""Why the report's team cannot fly in a steady wind: one run, taken apart layer by layer.

Runs one scenario in-process (``slcli run``'s config and loop) and prints, from its history:

* allocation: the share of periods RELAXED / INFEASIBLE and, in those periods, which row group
  (separation, no crossing, taut, force limit, cone) is the worst at the allocated forces;
* the cable forces the load really feels against the allocated ones: their difference is each
  quadrotor's own drag A (w - v) that eq. 23 does not feed forward (mean, in N);
* the predicted quadrotor positions P_i (along the allocated forces) against the real ones;
* the load controller's force command split into feed-forward, LQR (K e) and integral terms,
  against the force a steady equilibrium in the wind needs, m_l g e_z - A_l w;
* the moment the quadrotors' drag puts on the load through the cables, sum rho_i x A w, and the
  LQR attitude gain that has to hold it without an integral.

    python tools/wind_cause.py wind=constant 'wind.mean_mps=[2,0,0]'
    python tools/wind_cause.py wind=constant 'wind.mean_mps=[2,0,0]' scenario=hover
    python tools/wind_cause.py --unknown-envelope   # the allocation's limit without A w fed forward
"""

from __future__ import annotations

import sys

import numpy as np

from slcli.config.build import assemble
from slcli.config.compose import compose_config
from slcli.control.allocation import ConstrainedAllocatorBase, SolveStatus
from slcli.control.lqr import tracking_error
from slcli.model.rotation import quaternions_to_matrices
from slcli.scenario.trajectory import ReferencePoint
from slcli.sim.loop import simulate

GROUPS = ("separation", "no crossing", "taut", "force limit", "cone")


def row_groups(n: int, faces: int) -> list[str]:
    pairs = n * (n - 1) // 2
    return (
        [GROUPS[0]] * pairs + [GROUPS[1]] * pairs + [GROUPS[2]] * n + [GROUPS[3]] * n
        + [GROUPS[4]] * (n * faces)
    )  # fmt: skip


def main(overrides: list[str]) -> None:
    system = assemble(compose_config([*overrides, "sim.progress=false"]))
    outcome = simulate(system)
    log, plant = outcome.log, system.plant
    print(f"status: {outcome.status} {outcome.status_reason}")
    n = plant.n_quadrotors
    allocator = system.allocator
    assert isinstance(allocator, ConstrainedAllocatorBase)
    groups = np.array(row_groups(n, allocator.cone_faces))
    rotations = quaternions_to_matrices(log.load_quaternion_wxyz)
    wind = (
        log.wind_velocity_mps if log.wind_velocity_mps is not None else np.zeros((log.t_s.size, 3))
    )
    offsets = np.zeros((n, 3))

    status = log.qp_status
    bad = (status == SolveStatus.RELAXED) | (status == SolveStatus.INFEASIBLE)
    relaxed = np.mean(status == SolveStatus.RELAXED)
    print(f"allocation periods: {status.size}, relaxed {relaxed:.1%},"
          f" infeasible {np.mean(status == SolveStatus.INFEASIBLE):.1%}")  # fmt: skip
    period_of_sample = np.minimum(np.searchsorted(log.alloc_t_s, log.t_s, "right") - 1,
                                  status.size - 1)  # fmt: skip
    worst_groups: dict[str, int] = {}
    worst_actual: dict[str, int] = {}
    for k in np.flatnonzero(bad[period_of_sample]):
        body = log.allocated_force_N[k] @ rotations[k]
        values, _ = allocator.constraint_values(body.ravel(), allocator.solution * 0, offsets)
        worst_groups[str(groups[int(np.argmax(values))])] = (
            worst_groups.get(str(groups[int(np.argmax(values))]), 0) + 1
        )
        actual = log.cable_force_on_load_N[k] @ rotations[k]
        values, _ = allocator.constraint_values(actual.ravel(), allocator.solution * 0, offsets)
        key = str(groups[int(np.argmax(values))])
        worst_actual[key] = worst_actual.get(key, 0) + 1
    print("worst row at the allocated forces in relaxed/infeasible samples:", worst_groups)
    print("worst row at the real cable forces in the same samples:", worst_actual)

    def first_bad_window(series: np.ndarray) -> str:
        if not bad.any():
            return "-"
        t0 = log.alloc_t_s[int(np.argmax(bad))]
        window = (log.t_s >= t0 - 1.0) & (log.t_s < t0)
        return np.array2string(series[window].mean(axis=0), precision=3)

    # real vs allocated cable forces (world); eq. 23 feeds A v_des forward, the drag is A (v - w)
    diff = log.cable_force_on_load_N - log.allocated_force_N
    drag = plant.quad_drag_Nspm * (wind[:, None, :] - log.quad_velocity_mps)
    late = log.t_s > log.t_s[-1] - 1.0
    print("real - allocated cable force, last 1 s, per cable [N]:",
          np.array2string(diff[late].mean(axis=0), precision=3))  # fmt: skip
    print("quadrotor drag A (w - v) + A v_des (missing feed-forward), last 1 s [N]:",
          np.array2string((drag + plant.quad_drag_Nspm * log.desired_velocity_mps[:, None, :])[late]
                          .mean(axis=0), precision=3))  # fmt: skip

    # predicted positions along the allocated forces vs the real quadrotor positions (load frame)
    errors = []
    for k in range(log.t_s.size):
        body = log.allocated_force_N[k] @ rotations[k]
        predicted = allocator._geometry.predicted_positions(body, offsets)
        real = (log.quad_position_m[k] - log.load_position_m[k]) @ rotations[k]
        errors.append(np.linalg.norm(predicted - real, axis=1))
    errors_m = np.array(errors)
    print(f"|P_i predicted - real| [m]: median {np.median(errors_m):.3f}, "
          f"max {errors_m.max():.3f}, last 1 s {errors_m[late].mean():.3f}")  # fmt: skip
    sep_pred = []
    for k in range(log.t_s.size):
        body = log.allocated_force_N[k] @ rotations[k]
        predicted = allocator._geometry.predicted_positions(body, offsets)
        sep_pred.append([np.linalg.norm(predicted[i] - predicted[j]) for i, j in log.pairs])
    print(
        f"separation min: predicted {np.min(sep_pred):.3f} m, real {log.separation_m.min():.3f} m"
    )

    # load controller: feed-forward + K e + integral, against the equilibrium need
    gain = outcome.lqr_gain[:, :12]
    ref = system.trajectory.sample(log.t_s)
    feedback = np.zeros((log.t_s.size, 6))
    for k in range(log.t_s.size):
        point: ReferencePoint = ref.at(k)
        error = tracking_error(
            log.load_position_m[k], log.load_velocity_mps[k], rotations[k],
            log.load_angular_velocity_radps[k], point.position_m, point.velocity_mps,
            point.rotation, point.body_rate_radps,
        )  # fmt: skip
        feedback[k] = gain @ error
    feedforward = plant.load_mass_kg * log.desired_acceleration_mps2 + (
        plant.load_drag_Nspm * log.desired_velocity_mps
    )
    feedforward[:, 2] += plant.load_mass_kg * plant.gravity_mps2
    integral = log.wrench_command[:, :3] - feedforward - feedback[:, :3]
    need = -plant.load_drag_Nspm * wind
    need[:, 2] += plant.load_mass_kg * plant.gravity_mps2
    for name, series in (
        ("command F_CG", log.wrench_command[:, :3]),
        ("  feed-forward", feedforward),
        ("  K e (LQR)", feedback[:, :3]),
        ("  integral K_pI int e_p", integral),
        ("equilibrium need m_l g - A_l w", need),
        ("position error", log.position_error_m),
    ):
        print(f"{name:34s} last 1 s {np.array2string(series[late].mean(axis=0), precision=3)}"
              f"   1 s before the first relaxed period {first_bad_window(series)}")  # fmt: skip
    # each cable's extra force in the load frame, at its attachment point
    moment = np.array([np.cross(plant.load_attachment_m, diff[k] @ rotations[k]).sum(axis=0)
                       for k in range(log.t_s.size)])  # fmt: skip
    print(
        f"moment of the extra cable forces on the load (body) last 1 s "
        f"{np.array2string(moment[late].mean(axis=0), precision=3)} N m; "
        f"LQR attitude gain diag {np.array2string(np.diag(gain[3:6, 3:6]), precision=3)} N m/rad"
    )
    print(
        f"attitude error: max {np.degrees(log.attitude_error_rad.max()):.1f} deg, last 1 s "
        f"{np.degrees(log.attitude_error_rad[late].mean()):.1f} deg; "
        f"position error max {np.linalg.norm(log.position_error_m, axis=1).max():.2f} m"
    )
    # geometric layer: thrust axis vs eq. 23's F_des direction
    quad_rot = quaternions_to_matrices(log.quad_quaternion_wxyz.reshape(-1, 4)).reshape(
        log.t_s.size, n, 3, 3
    )
    f_des = (log.allocated_force_N + plant.quad_drag_Nspm * log.desired_velocity_mps[:, None]
             + plant.quad_mass_kg * log.desired_acceleration_mps2[:, None])  # fmt: skip
    f_des[..., 2] += plant.quad_mass_kg * plant.gravity_mps2
    axis = quad_rot[..., :, 2]
    cos = np.sum(axis * f_des, axis=-1) / np.linalg.norm(f_des, axis=-1)
    print(
        f"quadrotor thrust axis vs F_des (eq. 23): median "
        f"{np.degrees(np.median(np.arccos(np.clip(cos, -1, 1)))):.2f} deg, "
        f"max {np.degrees(np.arccos(np.clip(cos, -1, 1)).max()):.2f} deg"
    )


def unknown_wind_envelope(directions_deg: list[float]) -> None:
    """The allocation's static limit when eq. 23 does not feed the quadrotors' drag forward:
    their drag A w ends in the cables, so the load wrench must carry (A_l + n A) w (level load,
    thrust rows without the quadrotors' own drag)."""
    from slcli.analysis.wind_envelope import WindEnvelope

    system = assemble(compose_config(["scenario=hover", "allocation=slsqp"]))
    p = system.plant
    unknown = p._replace(
        load_drag_Nspm=p.load_drag_Nspm + p.n_quadrotors * p.quad_drag_Nspm,
        quad_drag_Nspm=np.zeros(3),
    )
    assert isinstance(system.allocator, ConstrainedAllocatorBase)
    envelope = WindEnvelope(unknown, system.allocator, system.max_thrust_N)
    for direction in directions_deg:
        point = envelope.limit(direction)
        print(f"wind unknown to eq. 23, towards {direction:g} deg: static limit "
              f"{point.limit_mps:.2f} m/s ({point.binding})")  # fmt: skip


if __name__ == "__main__":
    if sys.argv[1:] == ["--unknown-envelope"]:
        unknown_wind_envelope([0.0, 90.0, 180.0])
    else:
        main(sys.argv[1:])
