"""The simulator interface the task sees (paper Sec. IV-A): a batch of Go2 simulations.

Task code (commands, observations, rewards, the noise cost) talks to the physics only
through `Engine`, so a GPU engine can replace the MuJoCo CPU batch without touching it.
All arrays are numpy, batched over environments, joints in the action order of
`quietpaw.robots.go2.JOINT_NAMES` (NUM_JOINTS of them), feet in the order `FEET` (FL, FR, RL, RR).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass
class Substeps:
    """What one policy step recorded at every physics substep (S = decimation).

    contact: (N, S, 4) bool, foot touching anything after the substep.
    contact_force: (N, S, 4) contact force magnitude per foot (N).
    normal_force: (N, S, 4) contact force component along the ground normal per foot (N).
    ground_normal: (N, S, 4, 3) unit ground normal under each foot, or None on flat ground (z).
    foot_vel: (N, S, 4, 3) world-frame foot-site velocity (m/s).
    foot_pos: (N, S, 4, 3) world-frame foot-site position (m).
    body_touch: (N, len(quietpaw.sim.go2.TOUCH_BODIES)) bool, that body (trunk, hips, thighs) touched
        something during the step.
    diverged: (N,) bool, the simulation became invalid (NaN state or solver warning).
    """

    contact: np.ndarray
    contact_force: np.ndarray
    normal_force: np.ndarray
    ground_normal: np.ndarray | None
    foot_vel: np.ndarray
    foot_pos: np.ndarray
    body_touch: np.ndarray
    diverged: np.ndarray


@dataclass
class State:
    """Robot state of every environment (a copy; writing it changes nothing).

    base_pos: (N, 3) world position of the trunk (m). base_quat: (N, 4) orientation, wxyz.
    base_lin_vel: (N, 3) world-frame linear velocity (m/s).
    base_ang_vel: (N, 3) body-frame angular velocity (rad/s).
    joint_pos: (N, NUM_JOINTS) joint angles (rad). joint_vel: (N, NUM_JOINTS) joint speeds (rad/s).
    """

    base_pos: np.ndarray
    base_quat: np.ndarray
    base_lin_vel: np.ndarray
    base_ang_vel: np.ndarray
    joint_pos: np.ndarray
    joint_vel: np.ndarray


class Engine(Protocol):
    """A batch of N Go2 simulations stepped together."""

    num_envs: int
    decimation: int
    physics_dt: float
    mass: float  # robot mass (kg)
    nominal_friction: float  # foot sliding friction before randomization
    joint_range: np.ndarray  # (NUM_JOINTS, 2) joint limits (rad), action order

    def state(self) -> State:
        """The current state of all environments."""

    def set_state(self, ids: np.ndarray, state: State) -> None:
        """Overwrite environments `ids` (k,) with `state` (arrays of k rows); targets
        are set to the new joint positions."""

    def push(self, ids: np.ndarray, delta_lin_vel: np.ndarray) -> None:
        """Add a world-frame velocity (k, 3) to the trunks of environments `ids`."""

    def step(self, targets: np.ndarray, latency: np.ndarray | None = None) -> Substeps:
        """Advance one policy step towards joint targets (N, NUM_JOINTS); the first latency[i]
        substeps of env i still track its previous targets."""

    def ground_height(self, xy: np.ndarray) -> np.ndarray:
        """Terrain height (m) under world points xy (N, k, 2)."""

    def randomize(self, ids: np.ndarray, params: dict[str, np.ndarray]) -> None:
        """Set per-environment physical parameters (see MujocoBatchEngine.randomize)."""

    def close(self) -> None: ...
