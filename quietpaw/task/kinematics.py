"""What the task reads of the robot's state in its own frames (paper Sec. IV-A observations and rewards).

`Kinematics.of` derives, once per state, the projected gravity, the body-frame velocity and
the trunk height above the ground; the rewards, the terminations and the observations of one
step share it. `feet_in_yaw_frame` places the feet relative to the trunk, heading-aligned,
for the Raibert-heuristic reward.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from quietpaw.sim.engine import State


def quat_rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate world vectors v (N, 3) into the frames of unit quaternions q (N, 4) wxyz."""
    w, xyz = q[:, :1], q[:, 1:]
    t = 2.0 * np.cross(xyz, v)
    return v - w * t + np.cross(xyz, t)


def yaw_of(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@dataclass(frozen=True)
class Kinematics:
    """One state's quantities in the robot's frames (N environments)."""

    gravity_b: np.ndarray  # (N, 3) projected gravity: the unit down vector in the body frame
    lin_vel_b: np.ndarray  # (N, 3) m/s, trunk linear velocity in the body frame
    base_height: np.ndarray  # (N,) m, trunk height above the ground below it

    @classmethod
    def of(cls, st: State, ground_height: Callable[[np.ndarray], np.ndarray]) -> Kinematics:
        """From a state and the terrain's height at points (N, k, 2) -> (N, k)."""
        down = np.broadcast_to([0.0, 0.0, -1.0], (st.base_quat.shape[0], 3))
        return cls(quat_rotate_inverse(st.base_quat, down), quat_rotate_inverse(st.base_quat, st.base_lin_vel),
                   st.base_pos[:, 2] - ground_height(st.base_pos[:, None, :2])[:, 0])


def feet_in_yaw_frame(st: State, foot_pos: np.ndarray) -> np.ndarray:
    """Foot xy (N, 4, 2) relative to the trunk, rotated by its heading (yaw) only, from world foot
    positions (N, 4, 3)."""
    yaw = yaw_of(st.base_quat)
    cy, sy = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    rel = foot_pos[..., :2] - st.base_pos[:, None, :2]
    return np.stack([cy * rel[..., 0] + sy * rel[..., 1], -sy * rel[..., 0] + cy * rel[..., 1]], -1)
