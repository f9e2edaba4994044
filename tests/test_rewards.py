"""The reward table (`quietpaw.task.rewards.TERMS`): each term on hand-made inputs, the combination, the scale check."""

import dataclasses

import numpy as np
import pytest

from quietpaw.config import ConfigError, from_dict, to_dict
from quietpaw.task import commands as C
from quietpaw.task import rewards
from quietpaw.task.rewards import TERMS, RewardConfig, RewardInputs, RewardTerm

CFG = RewardConfig()


def inputs(**changes) -> RewardInputs:
    """One environment standing still at the nominal height, level, all feet in stance at phase 0,
    joints inside their limits, a 2 Hz gait command with zero velocity."""
    cmd = np.zeros((1, len(C.COMMAND_NAMES)))
    cmd[0, C.FREQ], cmd[0, C.DURATION] = 2.0, 0.5
    w, h = CFG.stance_width / 2, CFG.stance_length / 2
    base = dict(
        commands=cmd, lin_vel_b=np.zeros((1, 3)), ang_vel_b=np.zeros((1, 3)), gravity_b=np.array([[0.0, 0.0, -1.0]]),
        base_height=np.array([CFG.nominal_height]), foot_force=np.zeros((1, 4)), foot_contact=np.ones((1, 4), bool),
        foot_vel_w=np.zeros((1, 4, 3)), foot_height=np.zeros((1, 4)),
        foot_pos_yaw=np.array([[[h, w], [h, -w], [-h, w], [-h, -w]]]), phases=np.zeros((1, 4)),
        desired_contact=np.ones((1, 4)), joint_pos=np.zeros((1, 12)), joint_vel=np.zeros((1, 12)),
        joint_acc=np.zeros((1, 12)), torques=np.zeros((1, 12)), actions=np.zeros((1, 12)),
        last_actions=np.zeros((1, 12)), last_last_actions=np.zeros((1, 12)), collision=np.zeros(1, np.int64),
        joint_lo=np.full(12, -1.0), joint_hi=np.full(12, 1.0))
    for name, value in changes.items():
        base[name] = np.asarray(value, dtype=float) if not isinstance(value, np.ndarray) else value
    return RewardInputs(**base)


def command(**values) -> np.ndarray:
    cmd = inputs().commands.copy()
    for name, v in values.items():
        cmd[0, C.COMMAND_NAMES.index(name)] = v
    return cmd


def one_foot(value, shape) -> np.ndarray:
    out = np.zeros(shape)
    out[0, 0] = value
    return out


# term -> (inputs of a step, its value worked out by hand)
CASES = {
    "tracking_lin_vel": (inputs(commands=command(vx=1.0), lin_vel_b=[[0.5, 0.5, 0.0]]), np.exp(-0.5 / 0.25)),
    "tracking_ang_vel": (inputs(commands=command(yaw_rate=1.0), ang_vel_b=[[0.0, 0.0, 0.5]]), np.exp(-0.25 / 0.25)),
    # foot 0 meant to swing while pressing 100 N; the others in stance
    "tracking_contacts_shaped_force": (inputs(desired_contact=[[0.0, 1.0, 1.0, 1.0]], foot_force=[[100.0, 50, 50, 50]]),
                                       (1 - np.exp(-100.0 ** 2 / 100.0)) / 4),
    # foot 0 meant to stand while moving at sqrt(10) m/s
    "tracking_contacts_shaped_vel": (inputs(foot_vel_w=one_foot([3.0, 0.0, 1.0], (1, 4, 3))),
                                     (1 - np.exp(-10.0 / 10.0)) / 4),
    # foot 0 at mid-swing (phase 0.75 of a 0.5 stance) 2 cm up; the target is 10 cm swing + 2 cm
    "feet_clearance": (inputs(commands=command(swing_height=0.1), phases=[[0.75, 0, 0, 0]],
                              desired_contact=[[0.0, 1, 1, 1]], foot_height=[[0.02, 0, 0, 0]]), 0.1 ** 2),
    # feet 0 and 1 at mid-swing: foot 0 1 cm up, 4 cm under the floor (3 cm lift + 2 cm); foot 1 above it,
    # which costs nothing (one-sided)
    "feet_swing_floor": (inputs(phases=[[0.75, 0.75, 0, 0]], desired_contact=[[0.0, 0, 1, 1]],
                                foot_height=[[0.01, 0.08, 0, 0]]), 0.04 ** 2),
    # zero velocity command: the footholds are the nominal stance; foot 0 is 0.1 m ahead of its own
    "raibert_heuristic": (inputs(foot_pos_yaw=inputs().foot_pos_yaw + one_foot([0.1, 0.0], (1, 4, 2))), 0.01),
    "orientation": (inputs(gravity_b=[[0.6, 0.0, -0.8]]), 0.36),
    "base_height": (inputs(commands=command(body_height=0.01), base_height=[CFG.nominal_height + 0.03]), 0.02 ** 2),
    "lin_vel_z": (inputs(lin_vel_b=[[1.0, 1.0, 2.0]]), 4.0),
    "ang_vel_xy": (inputs(ang_vel_b=[[1.0, 2.0, 5.0]]), 5.0),
    # foot 0 slides 5 m/s in the plane while in contact; foot 1 moves but is in the air
    "feet_slip": (inputs(foot_contact=np.array([[True, False, True, True]]),
                         foot_vel_w=np.array([[[3.0, 4.0, 9.0], [1.0, 1.0, 1.0], [0, 0, 0], [0, 0, 0]]])), 25.0),
    "action_rate": (inputs(actions=np.ones((1, 12))), 12.0),
    "action_smoothness_2": (inputs(actions=np.full((1, 12), 3.0), last_actions=np.ones((1, 12))), 12.0),
    "dof_vel": (inputs(joint_vel=np.full((1, 12), 2.0)), 48.0),
    "dof_acc": (inputs(joint_acc=np.ones((1, 12))), 12.0),
    "torques": (inputs(torques=one_foot(3.0, (1, 12))), 9.0),
    "collision": (inputs(collision=np.array([2])), 2.0),
    "dof_pos_limits": (inputs(joint_pos=np.array([[1.5, -1.2] + [0.0] * 10])), 0.5 + 0.2),
}


def test_every_term_has_a_hand_made_case():
    assert set(CASES) == set(TERMS)


@pytest.mark.parametrize("name", list(CASES))
def test_term_value(name):
    x, expected = CASES[name]
    got = TERMS[name].fn(CFG, x)
    assert got.shape == (1,)
    assert got[0] == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert TERMS[name].fn(CFG, inputs())[0] == pytest.approx(0.0 if name not in ("tracking_lin_vel",
                                                                                 "tracking_ang_vel") else 1.0)


def test_combine_multiplies_the_positive_part_by_the_exponential_of_the_negative_one():
    values = {"tracking_lin_vel": np.array([0.8]), "orientation": np.array([0.01]), "feet_clearance": np.array([1e-3])}
    dt, gait = 0.02, 0.5
    reward, scaled = rewards.combine(CFG, values, dt, {"feet_clearance": gait})
    pos = CFG.tracking_lin_vel * dt * 0.8
    neg = CFG.orientation * dt * 0.01 + CFG.feet_clearance * dt * gait * 1e-3  # a gait term: times the gait scale
    assert reward[0] == pytest.approx(pos * np.exp(neg / CFG.sigma_neg))
    assert scaled["feet_clearance"][0] == pytest.approx(CFG.feet_clearance * dt * gait * 1e-3)


def test_the_scales_are_the_table_and_zero_switches_a_term_off():
    on = RewardConfig(feet_swing_floor=-200.0)  # the one term off by default
    assert list(CFG.scales()) == [name for name in TERMS if name != "feet_swing_floor"]
    assert list(on.scales()) == list(TERMS)  # in field order
    assert "dof_acc" not in RewardConfig(dof_acc=0.0).scales()
    assert "sigma_neg" not in CFG.scales()


def test_an_unknown_or_missing_term_is_an_error_naming_it(monkeypatch):
    with pytest.raises(ConfigError, match="unknown key.*'feet_noise'"):
        from_dict(RewardConfig, {**to_dict(CFG), "feet_noise": -1.0})
    table = dict(TERMS)
    del table["torques"]
    monkeypatch.setattr(rewards, "TERMS", table)
    with pytest.raises(ConfigError, match=r"^rewards.torques: a scale without a reward term"):
        RewardConfig()
    monkeypatch.setattr(rewards, "TERMS", {**TERMS, "feet_noise": RewardTerm(rewards.torques)})
    with pytest.raises(ConfigError, match="^reward term 'feet_noise' has no scale field in RewardConfig$"):
        RewardConfig()


def test_term_functions_are_pure():
    x = inputs(commands=command(vx=1.0, vy=0.2, yaw_rate=0.3), phases=np.array([[0.1, 0.6, 0.6, 0.1]]))
    before = {f.name: np.copy(getattr(x, f.name)) for f in dataclasses.fields(x)}
    first = rewards.term_values(CFG, x, TERMS)
    again = rewards.term_values(CFG, x, TERMS)
    for f in dataclasses.fields(x):
        np.testing.assert_array_equal(getattr(x, f.name), before[f.name])
    for name in TERMS:
        np.testing.assert_array_equal(first[name], again[name])
