"""Load wrench controller: LQR on the simplified 12-state load model (report §3.1, eq. 12-16).

The controller runs once per allocation period and returns the total force (world frame) and
moment (load body frame) that the cables should apply on the load c.g. (F_CG, eq. 15).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, ClassVar

import numpy as np
from numba import njit

from slcli.control.gain_cache import lqr_gain
from slcli.control.interfaces import Capability, LoadState, ReferencePreview
from slcli.model.frames import rotation_log
from slcli.model.params import PlantParams
from slcli.rules import NON_NEGATIVE, POSITIVE, Length, OneOf
from slcli.scenario.trajectory import ReferencePoint

DESIGN_MODELS = ("report", "physical")
INTEGRAL_MODES = ("report", "augmented", "none")  # codes 0, 1, 2 of lqr_wrench
REPORT_INTEGRAL, AUGMENTED_INTEGRAL = 0, 1
#: Feed-forward of the force command: ``full`` = m_l (g e_z + a_des) + A_l v_des; ``gravity`` =
#: eq. 16 as printed plus only the m_l g e_z that the printed equation needs to hover.
FEEDFORWARD_MODES = ("full", "gravity")


def simplified_model(
    plant: PlantParams, design_model: str = "report"
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 12: A (12 x 12), B (12 x 6) for x = (pos, att, vel, rates), u = (F, M).

    ``report`` keeps the printed ``+A_l/m_l`` velocity entries (which reproduce eq. 36);
    ``physical`` uses the dissipative ``-A_l/m_l``. B maps u one-to-one onto the six
    acceleration rows (the printed B has its columns shifted).
    """
    sign = 1.0 if design_model == "report" else -1.0
    a = np.zeros((12, 12))
    a[0:6, 6:12] = np.eye(6)
    a[6:9, 6:9] = np.diag(sign * plant.load_drag_Nspm / plant.load_mass_kg)
    b = np.zeros((12, 6))
    b[6:9, 0:3] = np.eye(3) / plant.load_mass_kg
    b[9:12, 3:6] = np.diag(1.0 / plant.load_inertia_kgm2)
    return a, b


def augment_with_position_integral(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """LQI model: extra states z = integral of position error (z_dot = -position)."""
    a_aug = np.zeros((15, 15))
    a_aug[:12, :12] = a
    a_aug[12:15, 0:3] = -np.eye(3)
    b_aug = np.zeros((15, 6))
    b_aug[:12] = b
    return a_aug, b_aug


@dataclass
class LqrLoadController:
    """LQR wrench controller with position-error integral (eq. 16) and feed-forward.

    F = m_l (g e_z + a_des) + A_l v_des + K_p e_p + K_v e_v [+ K_I int e_p]   (feedforward: full)
    F = m_l g e_z + K_p e_p + K_v e_v [+ K_I int e_p]                   (feedforward: gravity)
    M = K_att e_att + K_rate (omega_des - omega), e_att = log(R^T R_des) (body frame),
    so large yaw and angle wrapping are handled by the rotation error, not Euler differences.

    A :class:`~slcli.control.interfaces.LoadController` with a linear gain; its state is the
    position-error integral int e_p [m s] (eq. 16, or the LQI states). It reads the first sample
    of the reference preview only.
    """

    capabilities: ClassVar[frozenset[Capability]] = frozenset(
        {Capability.LINEAR_GAIN, Capability.INTEGRAL_STATE}
    )
    preview_steps: ClassVar[int] = 1

    state_weights: Annotated[Sequence[float], Length(12), NON_NEGATIVE] = (
        100, 100, 100, 400, 400, 400, 4, 4, 4, 4, 4, 4,
    )  # fmt: skip
    input_weights: Annotated[Sequence[float], Length(6), POSITIVE] = (400, 400, 400, 625, 625, 625)
    design_model: Annotated[str, OneOf(*DESIGN_MODELS)] = "report"
    integral: Annotated[str, OneOf(*INTEGRAL_MODES)] = "report"
    integral_gain: Annotated[float, NON_NEGATIVE] = 0.075  # K_pI of Table 4
    integral_weights: Annotated[Sequence[float], Length(3), NON_NEGATIVE] = (10.0, 10.0, 10.0)
    integral_limit_ms: Annotated[float, NON_NEGATIVE] = 40.0  # anti-windup |int e_p| [m s]
    feedforward: Annotated[str, OneOf(*FEEDFORWARD_MODES)] = "full"

    def __post_init__(self) -> None:
        self.gain = np.zeros((6, 12))
        self._integral = np.zeros(3)
        self._mass = 0.0
        self._drag = np.zeros(3)
        self._gravity = 0.0

    def reset(self, plant: PlantParams) -> None:
        a, b = simplified_model(plant, self.design_model)
        q = np.diag(np.asarray(self.state_weights, dtype=float))
        r = np.diag(np.asarray(self.input_weights, dtype=float))
        if self.integral == "augmented":
            a, b = augment_with_position_integral(a, b)
            q = np.diag(np.concatenate([np.diag(q), np.asarray(self.integral_weights, float)]))
        self.gain = lqr_gain(a, b, q, r)
        self._integral = np.zeros(3)
        self._mass = plant.load_mass_kg
        self._drag = np.asarray(plant.load_drag_Nspm, dtype=float)
        self._gravity = plant.gravity_mps2

    def get_state(self) -> np.ndarray:
        """The position-error integral int e_p [m s] (3,): the controller's only memory."""
        return self._integral.copy()

    def set_state(self, value: np.ndarray) -> None:
        self._integral = np.array(value, dtype=float)

    def error_vector(self, state: LoadState, ref: ReferencePoint) -> np.ndarray:
        """Tracking error (desired - actual) in the eq. 13 order (pos, att, vel, rates)."""
        return tracking_error(
            state.position_m, state.velocity_mps, state.rotation, state.angular_velocity_radps,
            ref.position_m, ref.velocity_mps, ref.rotation, ref.body_rate_radps,
        )  # fmt: skip

    def wrench(self, state: LoadState, preview: ReferencePreview, dt_s: float) -> np.ndarray:
        ref = preview.at(0)
        return lqr_wrench(
            self.gain, self._integral, INTEGRAL_MODES.index(self.integral), self.integral_gain,
            self.integral_limit_ms, dt_s, self._mass, self._drag, self._gravity,
            self.error_vector(state, ref), ref.velocity_mps, ref.acceleration_mps2,
            self.feedforward == "full",
        )  # fmt: skip


@njit(cache=True)
def tracking_error(
    position: np.ndarray,
    velocity: np.ndarray,
    rotation: np.ndarray,
    angular_velocity: np.ndarray,
    ref_position: np.ndarray,
    ref_velocity: np.ndarray,
    ref_rotation: np.ndarray,
    ref_body_rate: np.ndarray,
) -> np.ndarray:
    """Eq. 13 error (desired - actual): position, attitude log(R^T R_des) (body frame),
    velocity, body rates (the desired rate carried into the body frame by R^T R_des)."""
    relative = np.zeros((3, 3))
    for a in range(3):
        for b in range(3):
            for k in range(3):
                relative[a, b] += rotation[k, a] * ref_rotation[k, b]
    error = np.empty(12)
    attitude = rotation_log(relative)
    for a in range(3):  # (element by element: a slice assignment compiles numba's shape-error
        error[3 + a] = attitude[a]  # message formatting, ~2.5 s of the first run's compile)
        error[a] = ref_position[a] - position[a]
        error[6 + a] = ref_velocity[a] - velocity[a]
        rate = 0.0
        for b in range(3):
            rate += relative[a, b] * ref_body_rate[b]
        error[9 + a] = rate - angular_velocity[a]
    return error


@njit(cache=True)
def lqr_wrench(
    gain: np.ndarray,
    integral: np.ndarray,
    integral_mode: int,
    integral_gain: float,
    integral_limit_ms: float,
    dt_s: float,
    mass_kg: float,
    drag_Nspm: np.ndarray,
    gravity_mps2: float,
    error: np.ndarray,
    ref_velocity: np.ndarray,
    ref_acceleration: np.ndarray,
    motion_feedforward: bool,
) -> np.ndarray:
    """Eq. 15-16 for the eq. 13 ``error``: feed-forward plus K e, with the clipped
    position-error integral (updated in place) as K_pI int e_p, or as LQI states. The
    feed-forward is m_l g e_z, plus m_l a_des + A_l v_des with ``motion_feedforward``."""
    for a in range(3):
        integral[a] = min(max(integral[a] + error[a] * dt_s, -integral_limit_ms), integral_limit_ms)
    wrench = np.zeros(6)
    for row in range(6):
        for col in range(12):
            wrench[row] += gain[row, col] * error[col]
        if integral_mode == AUGMENTED_INTEGRAL:
            for a in range(3):
                wrench[row] -= gain[row, 12 + a] * integral[a]
    for a in range(3):
        if integral_mode == REPORT_INTEGRAL:
            wrench[a] += integral_gain * integral[a]
        if motion_feedforward:
            wrench[a] += mass_kg * ref_acceleration[a] + drag_Nspm[a] * ref_velocity[a]
    wrench[2] += mass_kg * gravity_mps2
    return wrench
