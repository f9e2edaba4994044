"""The Go2 bridge: message layout and CRC, safety parts, the controller's modes, bad input refused before any
command, and the real DDS protocol path against a simulated Go2 process on loopback."""

import dataclasses
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from quietpaw.deploy.contract import ContractError, PolicyOutputError, load_exported
from quietpaw.deploy.safety import SafetyConfig, StandRamp, Watchdog, clamp_targets, tilt
from quietpaw.robots import go2

from dds_domains import worker_domains

msgs = pytest.importorskip("quietpaw.deploy.go2_msgs", reason="cyclonedds is not importable")
from quietpaw.deploy.go2_bridge import BridgeConfig, Go2Controller, Mode, RobotState, run_deploy  # noqa: E402
from quietpaw.deploy import sim_robot  # noqa: E402
from quietpaw.deploy.sim_robot import LYING_POSE  # noqa: E402
from quietpaw.config import ConfigError  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DOMAIN = worker_domains()[0]  # this process's DDS domains: DOMAIN .. DOMAIN + 4
# The Go2's motor slot of each joint in action order (FL, FR, RL, RR): the robot numbers its motors
# FR 0-2, FL 3-5, RR 6-8, RL 9-11 (SPEC Sec. 3). Written out here, not derived from go2_msgs.
SLOT_OF_ACTION = [3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8]
TRAINED = Path(os.environ.get("QUIETPAW_TRAINED_POLICY", REPO / "policies" / "cncp-flat"))


def reference_crc32_core(words: list[int]) -> int:
    """The SDK's crc32_core, bit by bit over 32-bit words, MSB first (an independent transcription)."""
    crc, poly = 0xFFFFFFFF, 0x04C11DB7
    for data in words:
        bit = 1 << 31
        for _ in range(32):
            crc = ((crc << 1) ^ poly) & 0xFFFFFFFF if crc & 0x80000000 else (crc << 1) & 0xFFFFFFFF
            if data & bit:
                crc ^= poly
            bit >>= 1
    return crc


def test_low_cmd_crc_matches_the_sdk_algorithm_on_the_c_layout():
    cmd = msgs.LowCmd_()
    for i, m in enumerate(cmd.motor_cmd[:12]):
        m.mode, m.q, m.kp, m.kd = 1, 0.1 * i - 0.5, 25.0, 0.6
    packed = msgs.pack_low_cmd(cmd)
    assert len(packed) == 812
    assert packed[:4] == bytes([0xFE, 0xEF, 0xFF, 0])  # head, level_flag, frame_reserve
    assert struct.unpack_from("<f", packed, 24 + 4)[0] == pytest.approx(-0.5)  # motor 0 q after mode + pad
    assert struct.unpack_from("<f", packed, 24 + 36 + 4 + 12)[0] == 25.0  # motor 1 kp
    assert packed[24 + 36 * 20 + 4 + 40 + 12 + 2] == cmd.gpio
    words = list(struct.unpack("<202I", packed[:808]))
    assert msgs.low_cmd_crc(cmd) == reference_crc32_core(words)
    before = msgs.low_cmd_crc(cmd)
    cmd.motor_cmd[11].kd = 0.7
    assert msgs.low_cmd_crc(cmd) != before
    cmd.crc = 12345  # the crc field itself does not enter the crc
    assert msgs.low_cmd_crc(cmd) == msgs.low_cmd_crc(msgs.LowCmd_(motor_cmd=cmd.motor_cmd))
    assert msgs.crc32_core(b"1234") == reference_crc32_core([struct.unpack("<I", b"1234")[0]])


def test_messages_round_trip_with_the_robot_type_names():
    state = msgs.LowState_(tick=77)
    state.motor_state[3].q = 1.25
    state.imu_state.quaternion = [0.5, 0.5, 0.5, 0.5]
    back = msgs.LowState_.deserialize(state.serialize())
    assert back.tick == 77 and back.motor_state[3].q == 1.25 and back.imu_state.quaternion == [0.5] * 4
    assert msgs.LowCmd_.__idl_typename__.replace(".", "::") == "unitree_go::msg::dds_::LowCmd_"
    assert msgs.LowState_.__idl_typename__.replace(".", "::") == "unitree_go::msg::dds_::LowState_"
    assert [go2.MOTOR_JOINTS[slot] for slot in SLOT_OF_ACTION] == list(go2.JOINT_NAMES)
    assert len(go2.MOTOR_JOINTS) == go2.NUM_JOINTS <= msgs.NUM_MOTOR_SLOTS


def test_wireless_remote_layout():
    raw = msgs.Remote(lx=0.25, ly=-0.5, rx=1.0, keys=frozenset({"L2", "up"})).encode()
    assert len(raw) == 40 and raw[2] == 1 << 5 and raw[3] == 1 << 4  # L2: bit 5, up: bit 12
    assert struct.unpack_from("<f", bytes(raw), 20)[0] == -0.5  # ly at byte 20
    r = msgs.Remote.decode(raw)
    assert (r.lx, r.ly, r.rx, r.keys) == (0.25, -0.5, 1.0, frozenset({"L2", "up"}))


def test_ramp_clamps_tilt_and_watchdog():
    ramp = StandRamp(np.zeros(12), np.ones(12), 2.0)
    assert np.allclose(ramp(0.0), 0) and np.allclose(ramp(1.0), 0.5) and np.allclose(ramp(5.0), 1)
    assert ramp(0.1)[0] < 0.05 / 5 and not ramp.done(1.9) and ramp.done(2.0)  # starts much slower than linear
    cfg = SafetyConfig()
    rng = np.random.default_rng(0)
    limits = np.tile([-1.0, 1.0], (12, 1))
    kp, kd, tau_max = np.full(12, 25.0), np.full(12, 0.6), np.full(12, 10.0)
    for _ in range(50):
        q, dq, target = rng.uniform(-1, 1, 12), rng.uniform(-20, 20, 12), rng.uniform(-3, 3, 12)
        t = clamp_targets(target, q, dq, kp, kd, limits, tau_max, cfg)
        assert (np.abs(t) <= 1 - cfg.joint_margin + 1e-12).all()
        lo, hi = q + (kd * dq - tau_max) / kp, q + (kd * dq + tau_max) / kp
        both = (hi >= -1 + cfg.joint_margin) & (lo <= 1 - cfg.joint_margin)  # both limits can hold
        assert both.sum() > 6 and (np.abs(kp * (t - q) - kd * dq)[both] <= tau_max[both] + 1e-9).all()
    assert tilt(np.array([0, 0, -1.0])) == pytest.approx(0)
    assert tilt(np.array([np.sin(0.5), 0, -np.cos(0.5)])) == pytest.approx(0.5)
    dog = Watchdog(0.1)
    assert dog.stale(0.0)
    dog.feed(1, 0.0)
    assert not dog.stale(0.05) and dog.stale(0.11)
    dog.feed(1, 0.1)  # same tick again: the robot's state is frozen
    assert dog.stale(0.15)
    dog.feed(2, 0.14)
    assert not dog.stale(0.15)


def _state(q, now, tick, quat=(1.0, 0, 0, 0), remote=None, dq=None):
    return RobotState(np.asarray(q, float), np.zeros(12) if dq is None else dq, np.array(quat), np.zeros(3),
                      remote or msgs.Remote(), tick, now)


@pytest.mark.slow
def test_controller_ramps_stands_hands_over_and_latches_damping_on_a_fall(standing_policy):
    policy = load_exported(standing_policy)
    c = policy.contract
    ctrl = Go2Controller(policy, BridgeConfig(epsilon=0.5, safety=SafetyConfig(ramp_s=1.0, stand_s=0.5)))
    q = LYING_POSE.copy()  # the same pose for every leg, so motor and action order agree
    modes, dt = [], c.control_dt
    for k in range(100):  # 2 s, the joints following their targets
        cmd = ctrl.tick(_state(q, k * dt, k), k * dt)
        modes.append(ctrl.mode)
        if k == 0:
            np.testing.assert_allclose(cmd.q, q)  # the ramp starts where the robot is
        assert (cmd.kp == c.kp).all() and (cmd.kd == c.kd).all()
        q = cmd.q
    assert modes[0] is Mode.RAMP and modes[55] is Mode.STAND and modes[-1] is Mode.POLICY
    np.testing.assert_allclose(q, c.default_joint_pos, atol=1e-9)  # zero action: the default pose
    roll = 0.9  # beyond max_tilt 0.8
    cmd = ctrl.tick(_state(q, 2.0, 100, quat=(np.cos(roll / 2), np.sin(roll / 2), 0, 0)), 2.0)
    assert ctrl.mode is Mode.DAMPING and "fall" in ctrl.reason and cmd.is_damping
    assert ctrl.tick(_state(q, 2.02, 101), 2.02).is_damping  # latched, even upright again


@pytest.mark.slow
def test_controller_damps_on_stale_state_nan_and_operator_stop(standing_policy):
    policy = load_exported(standing_policy)
    cfg = BridgeConfig(epsilon=0.5, safety=SafetyConfig(ramp_s=0.1, stand_s=0.0, stale_s=0.1))
    q = policy.contract.default_joint_pos

    ctrl = Go2Controller(policy, cfg)
    ctrl.tick(_state(q, 0.0, 1), 0.0)
    ctrl.tick(_state(q, 0.0, 1), 0.2)  # nothing new for 0.2 s
    assert ctrl.mode is Mode.DAMPING and ctrl.reason.startswith("stale")

    ctrl = Go2Controller(policy, cfg)
    for k in range(10):
        ctrl.tick(_state(q, k * 0.02, k), k * 0.02)
    assert ctrl.mode is Mode.POLICY
    cmd = ctrl.tick(_state(q, 0.2, 10, dq=np.full(12, np.nan)), 0.2)  # a sensor glitch
    assert ctrl.mode is Mode.DAMPING and "non-finite" in ctrl.reason and cmd.is_damping

    ctrl = Go2Controller(policy, cfg)
    ctrl.tick(_state(q, 0.0, 1, remote=msgs.Remote(keys=frozenset({"L2", "B"}))), 0.0)
    assert ctrl.mode is Mode.DAMPING and "L2+B" in ctrl.reason


@pytest.mark.slow
def test_operator_inputs_change_epsilon_and_velocity_within_limits(standing_policy):
    ctrl = Go2Controller(load_exported(standing_policy), BridgeConfig(epsilon=0.9, max_vx=1.5))
    q = ctrl.contract.default_joint_pos
    up = msgs.Remote(keys=frozenset({"up"}))
    ctrl.tick(_state(q, 0.0, 1, remote=up), 0.0)
    ctrl.tick(_state(q, 0.02, 2, remote=up), 0.02)  # held: one step only
    assert ctrl.epsilon == pytest.approx(1.0)
    ctrl.tick(_state(q, 0.04, 3), 0.04)
    ctrl.tick(_state(q, 0.06, 4, remote=up), 0.06)  # pressed again: clamped to the range
    assert ctrl.epsilon == 1.0
    for key in "--":
        ctrl.on_key(key, 0.1)
    assert ctrl.epsilon == pytest.approx(0.8)
    ctrl.tick(_state(q, 0.08, 5, remote=msgs.Remote(ly=0.5, rx=-1.0)), 0.08)
    np.testing.assert_allclose(ctrl.velocity, [0.75, 0.0, 1.0])
    for key in "wwwwwwwwww":
        ctrl.on_key(key, 0.1)
    assert ctrl.velocity[0] == pytest.approx(1.5)  # 0.75 + 1.0, clipped to max_vx


@pytest.mark.parametrize("domain_id", [-1, 232, 250])
def test_a_dds_domain_whose_ports_do_not_fit_is_refused(domain_id):
    """Domain 232 discovers the robot and then drops writes to ports past 65535: refused, as any outside 0..231."""
    from quietpaw.config import ConfigError

    with pytest.raises(ConfigError, match=rf"domain_id = {domain_id}: expected a DDS domain in 0..231"):
        BridgeConfig(domain_id=domain_id)
    assert BridgeConfig(domain_id=231).domain_id == 231


@pytest.mark.slow
def test_controller_with_a_governor_sets_epsilon_and_only_lowers_the_speed(standing_policy):
    from quietpaw.config import ConfigError
    from quietpaw.deploy.governor import GovernorConfig
    from quietpaw.deploy.level_model import fit_level_model

    policy = load_exported(standing_policy)
    samples = [(e, v, 60 + 10 * e + 30 * np.log10(v)) for e in (0, 1) for v in (0.5, 1.5)]
    floor = fit_level_model(samples, "hard", "test")
    with pytest.raises(ConfigError, match="sets epsilon itself"):
        BridgeConfig(epsilon=0.5, governor=GovernorConfig(60.0))
    with pytest.raises(ConfigError, match="needs a live microphone"):  # refused before DDS opens
        run_deploy(standing_policy, BridgeConfig(interface="lo", governor=GovernorConfig(60.0)), keyboard=False)
    cfg = BridgeConfig(vx=1.0, governor=GovernorConfig(60.0, allow_slowdown=True), floor_calibration=floor,
                       safety=SafetyConfig(ramp_s=0.1, stand_s=0.0))
    ctrl = Go2Controller(policy, cfg)
    q = policy.contract.default_joint_pos
    for k in range(10):  # ramp, then the policy without a level yet: the feed-forward alone
        ctrl.tick(_state(q, k * 0.02, k), k * 0.02, None)
    assert ctrl.mode is Mode.POLICY and ctrl.epsilon == pytest.approx(0.0) and ctrl.commanded[0] == 1.0
    for k in range(10, 160):  # 3 s far too loud
        ctrl.tick(_state(q, k * 0.02, k), k * 0.02, 75.0)
    assert ctrl.epsilon == 0.0 and cfg.governor.min_speed <= ctrl.commanded[0] < 0.5
    assert ctrl.velocity[0] == 1.0  # the operator's command itself is untouched
    ctrl.on_key("+", 3.2)
    assert ctrl.governor.target_db == 61.0 and ctrl.epsilon == 0.0  # +/- move the target, not epsilon
    for k in range(160, 700):  # silent: the speed comes back, then epsilon opens
        ctrl.tick(_state(q, k * 0.02, k), k * 0.02, float("-inf"))
    assert ctrl.commanded[0] == 1.0 and ctrl.epsilon == 1.0
    roll = 0.9
    ctrl.tick(_state(q, 14.0, 700, quat=(np.cos(roll / 2), np.sin(roll / 2), 0, 0)), 14.0, 50.0)
    assert ctrl.mode is Mode.DAMPING  # the safety checks come first, governor or not


def _break(directory: Path, tmp_path: Path, name: str, edit) -> Path:
    out = tmp_path / name
    shutil.copytree(directory, out)
    edit(out)
    return out


def _edit_json(change):
    def edit(d):
        meta = json.loads((d / "policy.json").read_text())
        change(meta)
        (d / "policy.json").write_text(json.dumps(meta))
    return edit


def _wrong_shape(d):
    torch.onnx.export(nn.Linear(50, 12), (torch.zeros(1, 50),), str(d / "policy.onnx"), input_names=["obs"],
                      output_names=["actions"], dynamic_axes={"obs": {0: "batch"}}, dynamo=False)


def _nan_weights(d):
    import onnx
    from onnx import numpy_helper

    model = onnx.load(str(d / "policy.onnx"))
    init = next(i for i in model.graph.initializer if i.name.endswith("bias") and len(i.dims) == 1)
    init.CopyFrom(numpy_helper.from_array(np.full(tuple(init.dims), np.nan, dtype=np.float32), init.name))
    onnx.save(model, str(d / "policy.onnx"))


def _reverse_joints(meta):
    meta["joint_names"].reverse()


BAD_INPUT = [  # (case, exported-directory edit or None, BridgeConfig options, error, message)
    ("onnx shape", _wrong_shape, {}, ContractError,
     r"obs is tensor\(float\) \['batch', 50\]; expected float32 \[batch, 57\]"),
    ("format", _edit_json(lambda m: m.update(format="quietpaw-policy/2")), {}, ContractError,
     "format 'quietpaw-policy/2' is not supported"),
    ("unknown joint", _edit_json(lambda m: m["joint_names"].__setitem__(5, "FR_knee_joint")), {}, ContractError,
     r"joint_names lacks \['FR_calf_joint'\] and has unknown \['FR_knee_joint'\]"),
    ("joints reversed", _edit_json(_reverse_joints), {}, ContractError, "joint_names .* are out of order"),
    ("NaN kp", _edit_json(lambda m: m["kp"].__setitem__(4, float("nan"))), {}, ContractError,
     r"kp\[4\] = nan: expected a finite number"),
    ("NaN action_scale", _edit_json(lambda m: m["action_scale"].__setitem__(0, float("nan"))), {}, ContractError,
     r"action_scale\[0\] = nan"),
    ("kp 1e6", _edit_json(lambda m: m.update(kp=[1e6] * 12)), {}, ContractError,
     r"kp of FL_hip_joint = 1e\+06 N m/rad: expected a gain in \[5, 100\]"),
    ("kd 50", _edit_json(lambda m: m.update(kd=[50.0] * 12)), {}, ContractError,
     r"kd of FL_hip_joint = 50 .*\[0.1, 5\]"),
    ("control_dt 1e-9", _edit_json(lambda m: m.update(control_dt=1e-9)), {}, ContractError,
     r"control_dt = 1e-09 s: expected a period in \[0.005, 0.05\] s"),
    ("torque limit", _edit_json(lambda m: m["torque_limits"].__setitem__(2, 100.0)), {}, ContractError,
     "torque_limits of FL_calf_joint 100 N m exceeds the Go2's motor limit 45.43 N m"),
    ("joint limits", _edit_json(lambda m: m["joint_limits"].__setitem__(11, [-3.0, 0.5])), {}, ContractError,
     r"joint_limits of RR_calf_joint \[-3, 0.5\] rad are wider than the Go2's \[-2.7227, -0.83776\]"),
    ("default pose", _edit_json(lambda m: m["default_joint_pos"].__setitem__(2, 0.1)), {}, ContractError,
     r"default_joint_pos of FL_calf_joint 0.1 rad lies outside its joint_limits"),
    ("NaN weights", _nan_weights, {}, PolicyOutputError, "non-finite actions"),
    ("epsilon", None, {"epsilon": 1.2}, ContractError, r"epsilon = 1.2: expected a number in .*\[0.0, 1.0\]"),
    ("vx", None, {"vx": 3.0}, ValueError, r"vx = 3.0: expected a number within \+-1.5"),
    ("max_vx -1", None, {"max_vx": -1.0}, ValueError, r"max_vx = -1.0: expected a limit in \(0, 2.25\]"),
    ("vx 50 max_vx 100", None, {"vx": 50.0, "max_vx": 100.0}, ValueError, "max_vx = 100.0"),
    ("stand_down -5", None, {"stand_down_s": -5.0}, ValueError, "stand_down_s = -5.0: expected a time >= 0 s"),
    ("interface", None, {"interface": "nosuch0"}, ValueError, "network interface 'nosuch0' does not exist"),
]


@pytest.mark.slow
def test_bad_input_is_refused_before_any_command(standing_policy, tmp_path):
    """Every bad input of BAD_INPUT, run against a live simulated Go2 on the same DDS domain, is refused
    before anything reaches the robot: the robot saw no rt/lowcmd writer, no service request (CheckMode,
    StandDown) and no command. Catches a check moved after DDS opens (the pre-fix `--stand-down -5`,
    refused only after StandDown was sent; a policy check after the first state) and a check dropped
    (the run then reaches the robot: each runs with duration_s 1)."""
    domain_id = DOMAIN + 3
    report = tmp_path / "robot.json"
    robot = _robot(domain_id, report)
    try:
        _wait_for_robot(robot, domain_id)
        for case, edit, options, error, message in BAD_INPUT:
            directory = standing_policy if edit is None else _break(standing_policy, tmp_path, case.replace(" ", "_"),
                                                                     edit)
            with pytest.raises(error, match=message):
                cfg = BridgeConfig(**{"interface": "lo", "domain_id": domain_id, "duration_s": 1.0,
                                      "state_timeout_s": 1.0, **options})
                run_deploy(directory, cfg, keyboard=False)
        time.sleep(0.3)
    finally:
        robot.send_signal(signal.SIGTERM)
        robot_out, _ = robot.communicate(timeout=10)
    r = json.loads(report.read_text())
    seen = {k: r[k] for k in ("command_writers", "requests", "commands", "ignored_in_sport_mode", "stand_down_at")}
    assert seen == {"command_writers": 0, "requests": 0, "commands": 0, "ignored_in_sport_mode": 0,
                    "stand_down_at": None}, robot_out


@pytest.mark.slow
def test_controller_refuses_motor_values_the_go2_cannot_take(standing_policy):
    """The bridge checks the contract again itself (a contract built in memory never passed load_exported):
    dropping that check from Go2Controller fails this test."""
    policy = load_exported(standing_policy)
    good = policy.contract
    for change, message in ((dict(kp=np.full(12, 1e6)), r"kp of FL_hip_joint = 1e\+06"),
                            (dict(kd=np.full(12, np.nan)), r"kd = \[nan"),
                            (dict(control_dt=1e-9), "control_dt = 1e-09 s"),
                            (dict(joint_names=good.joint_names[::-1]), "out of order"),
                            (dict(torque_limits=np.full(12, 60.0)), "exceeds the Go2's motor limit")):
        policy.contract = dataclasses.replace(good, **change)
        with pytest.raises(ContractError, match=message):
            Go2Controller(policy, BridgeConfig())


def test_go2_bounds_are_the_robot_models():
    """go2.JOINT_LIMITS are the full Menagerie model's joint ranges (the robot's URDF), and the training
    model is no stricter except where the export narrows it."""
    from quietpaw.sim.go2 import load_spec

    full, mjx = load_spec("full"), load_spec("mjx")
    robot = go2.joint_limits()
    np.testing.assert_allclose(robot, [full.joint(n).range for n in go2.JOINT_NAMES])
    wider = [n for i, n in enumerate(go2.JOINT_NAMES) if mjx.joint(n).range[0] < robot[i, 0]]
    assert wider == ["RL_thigh_joint", "RR_thigh_joint"]  # what the export must narrow
    motors = {a.name: a.ctrlrange[1] for a in full.actuators}  # torque motors of the full model
    assert all(go2.TORQUE_LIMITS[n.split("_")[1]] == pytest.approx(motors[n.removesuffix("_joint")])
               for n in go2.JOINT_NAMES)


@pytest.mark.slow
def test_link_maps_motors_by_name_and_sends_nothing_non_finite():
    """Real DDS on loopback through DdsLink. Catches three mutations: ignoring the FR, FL, RR, RL motor
    reorder when reading rt/lowstate, ignoring it when writing rt/lowcmd (the controller tests feed the
    same pose to every leg and pass either way), and dropping the non-finite check of DdsLink.send."""
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    from quietpaw.deploy.go2_bridge import DdsLink
    from quietpaw.deploy.safety import JointCommand

    link = DdsLink(DOMAIN + 4, "lo", go2.JOINT_NAMES)
    dp = link.participant  # the robot's side, in the same participant (one Domain per id and process)
    state_writer = DataWriter(dp, Topic(dp, msgs.LOWSTATE_TOPIC, msgs.LowState_))
    cmd_reader = DataReader(dp, Topic(dp, msgs.LOWCMD_TOPIC, msgs.LowCmd_))
    try:
        deadline = time.monotonic() + 10
        while (state_writer.get_publication_matched_status().current_count == 0
               or cmd_reader.get_subscription_matched_status().current_count == 0):
            assert time.monotonic() < deadline, "no DDS match on loopback"
            time.sleep(0.01)
        state = msgs.LowState_(tick=5)
        for slot in range(12):
            state.motor_state[slot].q = 0.25 * slot - 1.0  # exact in float32
        state.crc = msgs.low_state_crc(state) ^ 1  # damaged on the way: dropped and counted
        state_writer.write(state)
        time.sleep(0.3)
        assert link.poll_state() is None and link.bad_crc == link.bad_crc_run == 1
        state.crc = msgs.low_state_crc(state)
        state_writer.write(state)
        got = link.wait_state(5.0)
        assert link.bad_crc == 1 and link.bad_crc_run == 0
        np.testing.assert_array_equal(got.q, [0.25 * slot - 1.0 for slot in SLOT_OF_ACTION])

        q = 0.125 * np.arange(12)
        link.send(JointCommand.pd(q, np.full(12, 25.0), np.full(12, 0.6)))
        deadline, received = time.monotonic() + 5, []
        while not received:
            assert time.monotonic() < deadline, "the command did not arrive"
            received = [c for c in cmd_reader.take(N=4) if isinstance(c, msgs.LowCmd_)]
            time.sleep(0.01)
        cmd = received[-1]
        assert cmd.crc == msgs.low_cmd_crc(cmd)
        np.testing.assert_array_equal([cmd.motor_cmd[slot].q for slot in SLOT_OF_ACTION], q)
        assert all(cmd.motor_cmd[slot].kp == 25.0 for slot in range(12))
        assert all(cmd.motor_cmd[slot].q == pytest.approx(msgs.POS_STOP) for slot in range(12, 20))

        bad = q.copy()
        bad[7] = np.nan
        with pytest.raises(ContractError, match="non-finite command"):
            link.send(JointCommand.pd(bad, np.full(12, 25.0), np.full(12, 0.6)))
        time.sleep(0.3)
        assert [c for c in cmd_reader.take(N=4) if isinstance(c, msgs.LowCmd_)] == [] and link.sent == 1
    finally:
        del state_writer, cmd_reader, dp
        link.close()


def _python(*args):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, cwd=REPO)


def _deploy(directory, domain, *options):
    return _python("-c", "import sys; from quietpaw.cli import main; sys.exit(main())", "deploy", str(directory),
                   "--interface", "lo", "--domain-id", str(domain), "--no-keyboard", "--stand-down", "0.8",
                   "--ramp", "1.5", *options)


@pytest.mark.parametrize("options, named", [(["--state-every", "0"], "state_every = 0"),
                                            (["--remote-ly", "3.5"], "--remote-ly: '3.5'")])
def test_the_simulated_robot_refuses_bad_options_in_one_line(options, named, capsys):
    with pytest.raises(SystemExit) as exit_:
        sim_robot.main(options)  # refused before any DDS entity exists
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and named in err[-1] and "Traceback" not in "".join(err)


@pytest.mark.parametrize("value", [0, True, 2.0])
def test_the_simulated_robot_config_takes_only_a_whole_number_of_steps(value):
    with pytest.raises(ConfigError, match="state_every"):
        sim_robot.SimRobotConfig(state_every=value)  # True would pass as 1 to an isinstance(int) check


def _robot(domain, report, *options):
    # 100 Hz state: publishing 500 Python-serialized states a second kept a 2-core AMD EPYC under
    # real time (0.7x alone), so the robot's clock lagged the bridge's; the watchdog allows 100 ms
    return _python("-m", "quietpaw.deploy.sim_robot", "--domain-id", str(domain), "--duration", "120",
                   "--state-every", "5", "--report", str(report), *options)


def _wait_for_robot(robot, domain_id: int, timeout_s: float = 20.0) -> None:
    """Until the simulated robot `robot` publishes rt/lowstate on `domain_id`; then this process's participant
    is closed again (one Domain per id and process: run_deploy must be able to open its own)."""
    import gc

    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    domain, dp = msgs.open_participant(domain_id, "lo")
    states = DataReader(dp, Topic(dp, msgs.LOWSTATE_TOPIC, msgs.LowState_))
    deadline = time.monotonic() + timeout_s
    while not [s for s in states.take(N=4) if isinstance(s, msgs.LowState_)]:
        assert time.monotonic() < deadline and robot.poll() is None, "the simulated robot did not start"
        time.sleep(0.05)
    del states, dp, domain
    gc.collect()


def _finish(robot, bridge, timeout=90.0):  # the pre-flight alone takes 30 s on a loaded machine
    out, _ = bridge.communicate(timeout=timeout)
    robot.send_signal(signal.SIGTERM)
    robot_out, _ = robot.communicate(timeout=10)
    return bridge.returncode, out, robot.returncode, robot_out


def _log(path):
    import csv

    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_dds_bridge_stands_up_follows_the_remote_and_damps_when_tipped_over(standing_policy, tmp_path):
    report = tmp_path / "robot.json"
    # the robot's first two answers are lost (its response writer late to discover ours): the bridge asks again
    robot = _robot(DOMAIN, report, "--tip-after", "4.0", "--remote-ly", "0:0,2:0.5", "--lose-answers", "2")
    bridge = _deploy(standing_policy, DOMAIN, "--epsilon", "0.4", "--duration", "7", "--log", str(tmp_path / "b.csv"))
    rc, out, robot_rc, robot_out = _finish(robot, bridge)
    assert robot_rc == 0, robot_out
    assert rc == 1 and "fall: trunk tilt" in out, out  # a fault: exit code 1
    r = json.loads(report.read_text())
    assert r["lost_answers"] == 2 and r["requests"] >= 6  # CheckMode x3, StandDown, ReleaseMode, CheckMode
    assert r["stand_down_at"] < r["released_at"] <= r["first_command_at"]  # sport mode released first
    assert r["ignored_in_sport_mode"] == 0 and r["bad_crc"] == 0 and r["commands"] > 200
    trace = np.array([[np.nan if v is None else v for v in row] for row in r["trace"]], dtype=float)
    t0 = r["first_command_at"]
    height = lambda t: trace[np.argmin(np.abs(trace[:, 0] - t)), 1]  # noqa: E731
    assert height(t0) < 0.15  # lying after the stand-down
    assert height(t0 + 3.0) > 0.24  # standing after the ramp (1.5 s) and the hold
    # In the hold, each motor slot is commanded its own joint's default: the hips' signs differ between
    # left and right legs, so a lost FR, FL, RR, RL reorder commands every hip 0.2 rad off.
    holding = trace[np.argmin(np.abs(trace[:, 0] - (t0 + 2.2))), 6:18]
    np.testing.assert_allclose(holding[SLOT_OF_ACTION], go2.DEFAULT_JOINT_POS, atol=1e-6)
    log = _log(tmp_path / "b.csv")
    modes = [row["mode"] for row in log]
    first = {m: modes.index(m) for m in ("ramp", "stand", "policy", "damping")}
    assert first["ramp"] == 0 < first["stand"] < first["policy"] < first["damping"]
    assert all(m == "damping" for m in modes[first["damping"]:])
    assert {float(row["vx_cmd"]) for row in log[first["damping"] - 10:first["damping"]]} == {0.75}  # ly 0.5 x 1.5
    assert float(log[first["policy"]]["epsilon"]) == 0.4
    gains = trace[trace[:, 0] >= t0]  # robot time: [t, height, vx, tilt, kp mean, kd mean]
    before, after = gains[gains[:, 0] < r["tipped_at"]], gains[gains[:, 0] >= r["tipped_at"]]
    assert (before[:, 4] == 25.0).all()  # no damping before the shove
    damped_at = after[after[:, 4] == 0.0][0, 0]
    assert damped_at - r["tipped_at"] < 1.0 and after[after[:, 0] >= damped_at, 3].max() > 0.8
    last = r["last_command"]
    assert last["kp"] == [0.0] * 12 and last["kd"] == [3.0] * 12  # left in damping


@pytest.mark.slow
def test_dds_ctrl_c_leaves_the_robot_in_damping(standing_policy, tmp_path):
    report = tmp_path / "robot.json"
    robot = _robot(DOMAIN + 1, report)
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    domain, dp = msgs.open_participant(DOMAIN + 1, "lo")
    commands = DataReader(dp, Topic(dp, msgs.LOWCMD_TOPIC, msgs.LowCmd_))
    bridge = _deploy(standing_policy, DOMAIN + 1)
    deadline = time.monotonic() + 90  # the pre-flight alone takes 30 s on a loaded machine
    while not commands.take(N=1) and time.monotonic() < deadline:  # the control loop has started
        time.sleep(0.05)
    time.sleep(1.0)
    assert bridge.poll() is None
    bridge.send_signal(signal.SIGINT)
    rc, out, _, _ = _finish(robot, bridge)
    assert rc == 0 and "operator interrupt (Ctrl-C)" in out, out
    r = json.loads(report.read_text())
    assert r["commands"] > 0 and r["last_command"]["kp"] == [0.0] * 12 and r["last_command"]["kd"] == [3.0] * 12
    del commands, dp, domain


@pytest.mark.slow
@pytest.mark.skipif(not (TRAINED / "policy.onnx").is_file(),
                    reason=f"no trained exported policy at {TRAINED} (set QUIETPAW_TRAINED_POLICY)")
def test_dds_bridge_walks_forward_with_a_trained_policy(tmp_path):
    report = tmp_path / "robot.json"
    robot = _robot(DOMAIN + 2, report, "--remote-ly", "0:0,3.5:0.5")
    bridge = _deploy(TRAINED, DOMAIN + 2, "--duration", "8")
    rc, out, _, _ = _finish(robot, bridge)
    assert rc == 0, out
    r = json.loads(report.read_text())
    trace = np.array([row[:3] for row in r["trace"]], dtype=float)  # t, height, forward speed (world x)
    t = trace[:, 0] - r["first_command_at"]
    idle = trace[(t > 2.7) & (t < 3.5)]  # policy running (from 2.5 s), no velocity command yet
    walking = trace[(t > 5.5) & (t < 7.5)]  # 0.75 m/s commanded from 3.5 s
    assert walking[:, 2].mean() > 0.2 and walking[:, 2].mean() - idle[:, 2].mean() > 0.15
    assert (walking[:, 1] > 0.2).all()  # upright
