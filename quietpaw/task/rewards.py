"""Reward terms of the locomotion task (paper Sec. IV-A: rewards adapted from the gait-
conditioned framework it builds on; reference scales in SPEC Sec. 7).

`TERMS` maps each term's name to a pure function of the step's `RewardInputs` (and the
shaping constants of `RewardConfig`) returning (N,). The reward is
    r = r_pos * exp(r_neg / sigma_neg),   r_pos = sum of positive terms, r_neg of negative,
each term multiplied by its scale (the `RewardConfig` field of the same name) and by the
policy dt. Gait terms (`RewardTerm.gait`) are further multiplied by the curriculum's gait
scale, which decays from 1 to 0 in the second stage (paper Sec. IV-A: "decay the
gait-related reward"). Adding a term is a function, its `TERMS` entry and its scale field;
`RewardConfig` refuses a scale without a term and a term without a scale.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from quietpaw.config import ConfigError
from quietpaw.task import commands as C
from quietpaw.task.gait import swing_progress


STANCE_FOOT_HEIGHT = 0.02  # m, the foot centre's height above the ground in contact (Go2 foot radius 0.022)


def _scale(default: float):
    """A reward scale field (per second; its name is a key of `TERMS`)."""
    return field(default=default, metadata={"scale": True})


@dataclass
class RewardConfig:
    """Scales (per second; multiplied by dt) and shaping constants.

    Positive scales reward, negative scales penalize. A scale of 0 switches a term off
    (it is then not computed); feet_swing_floor is off by default
    (docs/experiments/2026-12-17-swing-floor.md). The other fields are shaping constants: sigma_* are kernel
    widths; nominal stance sizes in m.
    """

    tracking_lin_vel: float = _scale(1.0)
    tracking_ang_vel: float = _scale(0.5)
    tracking_contacts_shaped_force: float = _scale(-4.0)
    tracking_contacts_shaped_vel: float = _scale(-4.0)
    feet_clearance: float = _scale(-30.0)
    feet_swing_floor: float = _scale(0.0)
    raibert_heuristic: float = _scale(-10.0)
    orientation: float = _scale(-5.0)
    base_height: float = _scale(-10.0)
    lin_vel_z: float = _scale(-0.02)
    ang_vel_xy: float = _scale(-0.001)
    feet_slip: float = _scale(-0.04)
    action_rate: float = _scale(-0.1)
    action_smoothness_2: float = _scale(-0.1)
    dof_vel: float = _scale(-1e-4)
    dof_acc: float = _scale(-2.5e-7)
    torques: float = _scale(-1e-4)
    collision: float = _scale(-5.0)
    dof_pos_limits: float = _scale(-10.0)

    sigma_tracking: float = 0.25  # (m/s)^2 and (rad/s)^2
    sigma_neg: float = 0.02
    sigma_gait_force: float = 100.0  # N^2
    sigma_gait_vel: float = 10.0  # (m/s)^2
    nominal_height: float = 0.28  # m, trunk height above ground
    stance_width: float = 0.28  # m, between left and right feet
    stance_length: float = 0.39  # m, between front and rear feet
    soft_joint_limit: float = 0.9  # fraction of the joint range before dof_pos_limits bites
    swing_floor_m: float = 0.03  # m, the least foot lift at mid-swing that feet_swing_floor asks for

    def __post_init__(self) -> None:
        declared = [f.name for f in dataclasses.fields(self) if f.metadata.get("scale")]
        for name in declared:
            if name not in TERMS:
                raise ConfigError(f"rewards.{name}: a scale without a reward term (expected one of {list(TERMS)})")
        for name in TERMS:
            if name not in declared:
                raise ConfigError(f"reward term {name!r} has no scale field in RewardConfig")

    def scales(self) -> dict[str, float]:
        """Non-zero term scales by name, in field order."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.metadata.get("scale") and getattr(self, f.name) != 0}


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
    joint_pos: np.ndarray  # (N, NUM_JOINTS)
    joint_vel: np.ndarray  # (N, NUM_JOINTS)
    joint_acc: np.ndarray  # (N, NUM_JOINTS)
    torques: np.ndarray  # (N, NUM_JOINTS)
    actions: np.ndarray  # (N, NUM_JOINTS) this, previous and the one before
    last_actions: np.ndarray
    last_last_actions: np.ndarray
    collision: np.ndarray  # (N,) number of hip bodies touching
    joint_lo: np.ndarray  # (NUM_JOINTS,) soft limits
    joint_hi: np.ndarray


def _sq(x: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", x, x)


# -- the terms: (cfg, x) -> (N,), unscaled ----------------------------------------------------
def tracking_lin_vel(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """exp(-|v_xy^cmd - v_xy|^2 / sigma_tracking), body frame."""
    return np.exp(-_sq(x.commands[:, C.VX:C.VY + 1] - x.lin_vel_b[:, :2]) / cfg.sigma_tracking)


def tracking_ang_vel(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """exp(-(yaw_rate^cmd - w_z)^2 / sigma_tracking)."""
    return np.exp(-np.square(x.commands[:, C.YAW] - x.ang_vel_b[:, 2]) / cfg.sigma_tracking)


def tracking_contacts_shaped_force(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """Mean over feet of the contact force where the gait wants a swing (1 - C_i: swing)."""
    return ((1 - x.desired_contact) * (1 - np.exp(-np.square(x.foot_force) / cfg.sigma_gait_force))).mean(1)


def tracking_contacts_shaped_vel(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """Mean over feet of the foot speed where the gait wants a stance."""
    return (x.desired_contact * (1 - np.exp(-_sq(x.foot_vel_w) / cfg.sigma_gait_vel))).mean(1)


def feet_clearance(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """Squared error of swing feet from the commanded swing-height profile (2 cm above ground at its ends)."""
    cmd = x.commands
    target = cmd[:, C.SWING, None] * swing_progress(x.phases, cmd[:, C.DURATION]) + STANCE_FOOT_HEIGHT
    return (np.square(target - x.foot_height) * (1 - x.desired_contact)).sum(1)


def feet_swing_floor(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """Squared shortfall of swing feet below a lift of swing_floor_m at mid-swing, falling to 0 at
    lift-off and touchdown (lift above STANCE_FOOT_HEIGHT, as in feet_clearance). One-sided: a foot
    may lift higher and slow down before it lands, but may not skim the ground (a grazing swing
    lands with its full forward speed and slides)."""
    floor = cfg.swing_floor_m * swing_progress(x.phases, x.commands[:, C.DURATION]) + STANCE_FOOT_HEIGHT
    return (np.square(np.maximum(floor - x.foot_height, 0.0)) * (1 - x.desired_contact)).sum(1)


def raibert_heuristic(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """Squared distance of the feet from the Raibert-heuristic footholds (yaw frame)."""
    cmd = x.commands
    w, h = cfg.stance_width / 2, cfg.stance_length / 2  # half the stance's width and length
    nominal = np.array([[h, w], [h, -w], [-h, w], [-h, -w]])  # FL, FR, RL, RR
    # -0.5 at touchdown/lift-off .. +0.5 mid-stance: the foot should lead by half a stride
    sweep = np.abs(1.0 - 2.0 * x.phases) - 0.5
    half_period = 0.5 / cmd[:, C.FREQ, None]
    dx = sweep * cmd[:, C.VX, None] * half_period
    dy = sweep * (cmd[:, C.VY, None] + cmd[:, C.YAW, None] * h * np.array([1, 1, -1, -1])) * half_period
    desired = nominal[None] + np.stack([dx, dy], axis=-1)
    return _sq(desired - x.foot_pos_yaw).sum(1)


def orientation(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """|g_xy|^2 of the projected gravity: 0 when level."""
    return _sq(x.gravity_b[:, :2])


def base_height(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """Squared error of the trunk height from nominal_height plus the commanded offset."""
    return np.square(x.base_height - (cfg.nominal_height + x.commands[:, C.HEIGHT]))


def lin_vel_z(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    return np.square(x.lin_vel_b[:, 2])


def ang_vel_xy(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    return _sq(x.ang_vel_b[:, :2])


def feet_slip(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """Squared horizontal speed of the feet in contact."""
    return (x.foot_contact * _sq(x.foot_vel_w[..., :2])).sum(1)


def action_rate(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    return _sq(x.actions - x.last_actions)


def action_smoothness_2(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """Squared second difference of the actions."""
    return _sq(x.actions - 2 * x.last_actions + x.last_last_actions)


def dof_vel(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    return _sq(x.joint_vel)


def dof_acc(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    return _sq(x.joint_acc)


def torques(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    return _sq(x.torques)


def collision(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """The number of hip bodies touching anything."""
    return x.collision.astype(np.float64)


def dof_pos_limits(cfg: RewardConfig, x: RewardInputs) -> np.ndarray:
    """How far (rad) the joints are beyond their soft limits, summed."""
    return (np.maximum(x.joint_lo - x.joint_pos, 0) + np.maximum(x.joint_pos - x.joint_hi, 0)).sum(1)


@dataclass(frozen=True)
class RewardTerm:
    fn: Callable[[RewardConfig, RewardInputs], np.ndarray]
    gait: bool = False  # multiplied by the gait-reward curriculum's scale


TERMS: dict[str, RewardTerm] = {
    "tracking_lin_vel": RewardTerm(tracking_lin_vel),
    "tracking_ang_vel": RewardTerm(tracking_ang_vel),
    "tracking_contacts_shaped_force": RewardTerm(tracking_contacts_shaped_force, gait=True),
    "tracking_contacts_shaped_vel": RewardTerm(tracking_contacts_shaped_vel, gait=True),
    "feet_clearance": RewardTerm(feet_clearance, gait=True),
    "feet_swing_floor": RewardTerm(feet_swing_floor),
    "raibert_heuristic": RewardTerm(raibert_heuristic, gait=True),
    "orientation": RewardTerm(orientation),
    "base_height": RewardTerm(base_height),
    "lin_vel_z": RewardTerm(lin_vel_z),
    "ang_vel_xy": RewardTerm(ang_vel_xy),
    "feet_slip": RewardTerm(feet_slip),
    "action_rate": RewardTerm(action_rate),
    "action_smoothness_2": RewardTerm(action_smoothness_2),
    "dof_vel": RewardTerm(dof_vel),
    "dof_acc": RewardTerm(dof_acc),
    "torques": RewardTerm(torques),
    "collision": RewardTerm(collision),
    "dof_pos_limits": RewardTerm(dof_pos_limits),
}


def term_values(cfg: RewardConfig, x: RewardInputs, names) -> dict[str, np.ndarray]:
    """Unscaled values of the named terms, (N,) each."""
    return {name: TERMS[name].fn(cfg, x) for name in names}


def combine(cfg: RewardConfig, values: dict[str, np.ndarray], dt: float, gait_scales: dict[str, float]):
    """r = r_pos * exp(r_neg / sigma_neg) and the scaled terms (for logging); each gait term is also
    multiplied by its curriculum scale in `gait_scales` (1 where it has none)."""
    scales = cfg.scales()
    pos = 0.0
    neg = 0.0
    scaled = {}
    for name, v in values.items():
        s = scales[name] * dt * (gait_scales.get(name, 1.0) if TERMS[name].gait else 1.0)
        scaled[name] = s * v
        if s > 0:
            pos = pos + scaled[name]
        else:
            neg = neg + scaled[name]
    return pos * np.exp(neg / cfg.sigma_neg), scaled
