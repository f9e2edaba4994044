"""Reward terms of the locomotion task (paper Sec. IV-A: rewards adapted from the gait-
conditioned framework it builds on; reference scales in SPEC Sec. 7).

Each term is a function of the step's `RewardInputs` returning (N,); the reward is
    r = r_pos * exp(r_neg / sigma_neg),   r_pos = sum of positive terms, r_neg of negative,
each term multiplied by its scale and by the policy dt. Terms marked as gait terms
(`GAIT_TERMS`) are further multiplied by the curriculum's gait scale, which decays from
1 to 0 in the second stage (paper Sec. IV-A: "decay the gait-related reward").
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from quietpaw.task import commands as C
from quietpaw.task.gait import swing_progress

GAIT_TERMS = frozenset({"tracking_contacts_shaped_force", "tracking_contacts_shaped_vel",
                        "feet_clearance", "raibert_heuristic"})


@dataclass
class RewardConfig:
    """Scales (per second; multiplied by dt) and shaping constants.

    Positive scales reward, negative scales penalize. A scale of 0 switches a term off
    (it is then not computed). sigma_* are kernel widths; nominal stance sizes in m.
    """

    tracking_lin_vel: float = 1.0
    tracking_ang_vel: float = 0.5
    tracking_contacts_shaped_force: float = -4.0
    tracking_contacts_shaped_vel: float = -4.0
    feet_clearance: float = -30.0
    raibert_heuristic: float = -10.0
    orientation: float = -5.0
    base_height: float = -10.0
    lin_vel_z: float = -0.02
    ang_vel_xy: float = -0.001
    feet_slip: float = -0.04
    action_rate: float = -0.1
    action_smoothness_2: float = -0.1
    dof_vel: float = -1e-4
    dof_acc: float = -2.5e-7
    torques: float = -1e-4
    collision: float = -5.0
    dof_pos_limits: float = -10.0

    sigma_tracking: float = 0.25  # (m/s)^2 and (rad/s)^2
    sigma_neg: float = 0.02
    sigma_gait_force: float = 100.0  # N^2
    sigma_gait_vel: float = 10.0  # (m/s)^2
    nominal_height: float = 0.28  # m, trunk height above ground
    stance_width: float = 0.28  # m, between left and right feet
    stance_length: float = 0.39  # m, between front and rear feet
    soft_joint_limit: float = 0.9  # fraction of the joint range before dof_pos_limits bites

    def scales(self) -> dict[str, float]:
        """Non-zero term scales by name."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if not f.name.startswith(("sigma", "nominal", "stance", "soft")) and getattr(self, f.name) != 0}


@dataclass
class RewardInputs:
    """Everything the reward terms read for one policy step (N envs, body frame = b)."""

    commands: np.ndarray  # (N, k)
    lin_vel_b: np.ndarray  # (N, 3)
    ang_vel_b: np.ndarray  # (N, 3)
    gravity_b: np.ndarray  # (N, 3) projected gravity
    base_height: np.ndarray  # (N,) above ground
    foot_force: np.ndarray  # (N, 4) N, last substep
    foot_contact: np.ndarray  # (N, 4) bool, last substep
    foot_vel_w: np.ndarray  # (N, 4, 3)
    foot_height: np.ndarray  # (N, 4) above ground
    foot_pos_yaw: np.ndarray  # (N, 4, 2) foot xy relative to the base, in the yaw frame
    phases: np.ndarray  # (N, 4)
    desired_contact: np.ndarray  # (N, 4)
    joint_pos: np.ndarray  # (N, 12)
    joint_vel: np.ndarray  # (N, 12)
    joint_acc: np.ndarray  # (N, 12)
    torques: np.ndarray  # (N, 12)
    actions: np.ndarray  # (N, 12) this, previous and the one before
    last_actions: np.ndarray
    last_last_actions: np.ndarray
    collision: np.ndarray  # (N,) number of hip bodies touching
    joint_lo: np.ndarray  # (12,) soft limits
    joint_hi: np.ndarray


def _sq(x: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", x, x)


def term_values(cfg: RewardConfig, x: RewardInputs, names) -> dict[str, np.ndarray]:
    """Unscaled values of the named terms, (N,) each."""
    cmd = x.commands
    out = {}
    for name in names:
        if name == "tracking_lin_vel":
            v = np.exp(-_sq(cmd[:, C.VX:C.VY + 1] - x.lin_vel_b[:, :2]) / cfg.sigma_tracking)
        elif name == "tracking_ang_vel":
            v = np.exp(-np.square(cmd[:, C.YAW] - x.ang_vel_b[:, 2]) / cfg.sigma_tracking)
        elif name == "tracking_contacts_shaped_force":
            v = ((1 - x.desired_contact) * (1 - np.exp(-np.square(x.foot_force) / cfg.sigma_gait_force))).mean(1)
        elif name == "tracking_contacts_shaped_vel":
            speed2 = _sq(x.foot_vel_w)
            v = (x.desired_contact * (1 - np.exp(-speed2 / cfg.sigma_gait_vel))).mean(1)
        elif name == "feet_clearance":
            target = cmd[:, C.SWING, None] * swing_progress(x.phases, cmd[:, C.DURATION]) + 0.02
            v = (np.square(target - x.foot_height) * (1 - x.desired_contact)).sum(1)
        elif name == "raibert_heuristic":
            v = _raibert_error(cfg, x)
        elif name == "orientation":
            v = _sq(x.gravity_b[:, :2])
        elif name == "base_height":
            v = np.square(x.base_height - (cfg.nominal_height + cmd[:, C.HEIGHT]))
        elif name == "lin_vel_z":
            v = np.square(x.lin_vel_b[:, 2])
        elif name == "ang_vel_xy":
            v = _sq(x.ang_vel_b[:, :2])
        elif name == "feet_slip":
            v = (x.foot_contact * _sq(x.foot_vel_w[..., :2])).sum(1)
        elif name == "action_rate":
            v = _sq(x.actions - x.last_actions)
        elif name == "action_smoothness_2":
            v = _sq(x.actions - 2 * x.last_actions + x.last_last_actions)
        elif name == "dof_vel":
            v = _sq(x.joint_vel)
        elif name == "dof_acc":
            v = _sq(x.joint_acc)
        elif name == "torques":
            v = _sq(x.torques)
        elif name == "collision":
            v = x.collision.astype(np.float64)
        elif name == "dof_pos_limits":
            v = (np.maximum(x.joint_lo - x.joint_pos, 0) + np.maximum(x.joint_pos - x.joint_hi, 0)).sum(1)
        else:
            raise ValueError(f"unknown reward term {name!r}")
        out[name] = v
    return out


def _raibert_error(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """Squared distance of the feet from the Raibert-heuristic footholds (yaw frame)."""
    cmd = x.commands
    w, l = cfg.stance_width / 2, cfg.stance_length / 2
    nominal = np.array([[l, w], [l, -w], [-l, w], [-l, -w]])  # FL, FR, RL, RR
    # -0.5 at touchdown/lift-off .. +0.5 mid-stance: the foot should lead by half a stride
    sweep = np.abs(1.0 - 2.0 * x.phases) - 0.5
    half_period = 0.5 / cmd[:, C.FREQ, None]
    dx = sweep * cmd[:, C.VX, None] * half_period
    dy = sweep * (cmd[:, C.VY, None] + cmd[:, C.YAW, None] * l * np.array([1, 1, -1, -1])) * half_period
    desired = nominal[None] + np.stack([dx, dy], axis=-1)
    return _sq(desired - x.foot_pos_yaw).sum(1)


def combine(cfg: RewardConfig, values: dict[str, np.ndarray], dt: float, gait_scale: float):
    """r = r_pos * exp(r_neg / sigma_neg) and the scaled terms (for logging)."""
    scales = cfg.scales()
    pos = 0.0
    neg = 0.0
    scaled = {}
    for name, v in values.items():
        s = scales[name] * dt * (gait_scale if name in GAIT_TERMS else 1.0)
        scaled[name] = s * v
        if s > 0:
            pos = pos + scaled[name]
        else:
            neg = neg + scaled[name]
    return pos * np.exp(neg / cfg.sigma_neg), scaled
