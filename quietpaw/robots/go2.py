"""The Unitree Go2 as QuietPaw sees it (paper Sec. IV-A hardware; SPEC Sec. 3, the deploy contract).

The one home of the robot's facts: every other module (the MuJoCo model edits in `quietpaw.sim.go2`,
the task, the audio synthesis, export and deploy) reads them from here. No MuJoCo import.

Canonical joint order (actions, joint observations, exported policies): legs FL, FR, RL, RR, each hip,
thigh, calf -- the qpos order of both Menagerie models. The robot's motors (and the full model's
actuators) are ordered FR, FL, RR, RL (`MOTOR_JOINTS`); everything maps between the two by name.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

# Feet (= legs) in the order of every per-foot array; also the names of the Menagerie foot geoms.
FEET = ("FL", "FR", "RL", "RR")
NUM_FEET = len(FEET)
# The joints of one leg, hip to foot.
JOINT_PARTS = ("hip", "thigh", "calf")
# MuJoCo joint names in action order: the order of actions, joint_pos, joint_vel and every per-joint array.
JOINT_NAMES = tuple(f"{leg}_{part}_joint" for leg in FEET for part in JOINT_PARTS)
# The action width: one position target per joint.
NUM_JOINTS = len(JOINT_NAMES)
# The hardware motor order: the joint driven by each of the low-level motor slots 0..11 (LowCmd / LowState
# `motor_cmd` / `motor_state`), legs FR, FL, RR, RL, each hip, thigh, calf.
MOTOR_JOINTS = tuple(f"{leg}_{part}_joint" for leg in ("FR", "FL", "RR", "RL") for part in JOINT_PARTS)

# The PD gains the Go2 takes (N m/rad, N m s/rad): training and deploy hold to the same (`deploy.contract`).
KP_RANGE = (5.0, 100.0)
KD_RANGE = (0.1, 5.0)
# Real Go2 motor torque limits (N m, symmetric), from the full Menagerie model's motor ctrlrange.
TORQUE_LIMITS = {"hip": 23.7, "thigh": 23.7, "calf": 45.43}
# The Go2's joint limits (rad): the robot's URDF as carried by the full Menagerie model (scene.xml); the rear
# thighs reach -0.5236 forward, not the -1.5708 of scene_mjx (tests check both against the model).
JOINT_LIMITS = {"hip": (-1.0472, 1.0472), "front_thigh": (-1.5708, 3.4907), "rear_thigh": (-0.5236, 4.5379),
                "calf": (-2.7227, -0.83776)}
# One unit of action moves a joint at most a quarter of its range (the trained scale is 0.25 rad, 0.125 on
# the hips: an eighth of the calf's 1.89 rad range and of the hip's 2.09); 8x the trained scale makes the
# simulated Go2 fall 0.5 s after the policy takes over. Training and deploy hold to the same
# (`action_scale_fault`).
ACTION_REACH = 4.0

# Default standing pose (rad), action order. Measured (4 s settle, dt 0.005, Kp 25 /
# Kd 0.6): the Menagerie `home` pose (0, 0.9, -1.8) sags to a 0.20 m trunk height; this
# pose (hips +-0.1 outward, thighs 0.8 front / 1.0 rear, calves -1.5) stands at 0.25 m on
# scene_mjx and 0.27 m on the full scene, upright, PD sag <= 0.25 rad. See docs/environment.md.
DEFAULT_JOINT_POS = np.array(
    [0.1, 0.8, -1.5,  # FL
     -0.1, 0.8, -1.5,  # FR
     0.1, 1.0, -1.5,  # RL
     -0.1, 1.0, -1.5],  # RR
    dtype=np.float64,
)


def joint_part(name: str) -> str:
    """The joint part of a joint name ("FL_calf_joint" -> "calf")."""
    return name.split("_")[1]


def torque_limits(names: Sequence[str] = JOINT_NAMES) -> np.ndarray:
    """(len(names),) the motor torque limit (N m) of each joint `names`, from TORQUE_LIMITS."""
    return np.array([TORQUE_LIMITS[joint_part(n)] for n in names])


def joint_limits() -> np.ndarray:
    """(NUM_JOINTS, 2) the Go2's joint limits (rad) in `JOINT_NAMES` order, from JOINT_LIMITS."""
    def part(name: str) -> str:
        joint = joint_part(name)
        return f"{'front' if name[0] == 'F' else 'rear'}_thigh" if joint == "thigh" else joint
    return np.array([JOINT_LIMITS[part(n)] for n in JOINT_NAMES])


def action_scale_fault(scale: np.ndarray) -> str | None:
    """What is wrong with the radians per unit action `scale` (NUM_JOINTS,) in `JOINT_NAMES` order, or None:
    each must lie in (0, a 1/ACTION_REACH of the joint's range]. Training (`EnvConfig`) and an exported
    policy.json (`deploy.contract.check_go2_bounds`) are held to this one bound."""
    robot = joint_limits()
    for name, value, (lo, hi) in zip(JOINT_NAMES, np.asarray(scale, dtype=np.float64), robot):
        reach = (hi - lo) / ACTION_REACH
        if not 0 < value <= reach:
            return (f"action_scale of {name} = {value:g} rad: expected a scale in (0, {reach:.3g}] rad, a "
                    f"1/{ACTION_REACH:g} of the Go2's joint range [{lo:g}, {hi:g}] rad")
    return None
