"""Deploy judges a policy by its behaviour (docs/reliability.md, third round): bounds on every field that
drives the motors, a clamp that holds at any joint-range width, the pre-flight in simulation before DDS
opens, and the bridge's joint-target rate limit with its fault; each unsafe class refused against a live
simulated Go2 that never sees a command writer."""

import json
import shutil
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from quietpaw.deploy.contract import ContractError, load_exported, validate_metadata
from quietpaw.deploy.export import with_metadata
from quietpaw.deploy.preflight import check_preflight, run_preflight
from quietpaw.deploy.safety import RateLimit, SafetyConfig, clamp_targets, inner_limits


msgs = pytest.importorskip("quietpaw.deploy.go2_msgs", reason="cyclonedds is not importable")
from quietpaw.deploy.go2_bridge import BridgeConfig, Go2Controller, Mode, _preflight, run_deploy  # noqa: E402

from test_deploy import DOMAIN, _robot, _state, _wait_for_robot  # noqa: E402
from unsafe_policies import huge_output_onnx, swap_joint_terms  # noqa: E402

SHIPPED = Path(__file__).resolve().parents[1] / "policies" / "cncp-flat"
META = json.loads((SHIPPED / "policy.json").read_text())


def edited(change) -> dict:
    meta = json.loads(json.dumps(META))
    change(meta)
    return meta


FIELD_CASES = [  # (case, policy.json edit, message)
    ("action_scale 8x", lambda m: m.update(action_scale=[8 * a for a in m["action_scale"]]),
     r"action_scale of FL_hip_joint = 1 rad: expected a scale in \(0, 0.524\] rad"),
    ("body height 1 m", lambda m: m["command_defaults"].__setitem__(9, 1.0),
     r"command_defaults body_height = 1: expected a value in its training range \[0, 0\]"),
    ("gait 1000 Hz", lambda m: (m["gait"].update(frequency_hz=1000.0), m["command_defaults"].__setitem__(3, 1000.0)),
     r"command_defaults gait_frequency = 1000: expected a value in its training range \[2, 4\]"),
    ("gait clock off its command", lambda m: m["gait"].update(frequency_hz=3.5),
     r"gait/frequency_hz = 3.5 Hz: expected the gait frequency the policy is commanded"),
    ("kp 1e-300", lambda m: m.update(kp=[1e-300] * 12), r"kp of FL_hip_joint = 1e-300 N m/rad: expected a gain in \[5"),
    ("kd 0", lambda m: m.update(kd=[0.0] * 12), r"kd of FL_hip_joint = 0 N m s/rad: expected a gain in \[0.1"),
    ("torque 1 N m", lambda m: m.update(torque_limits=[1.0] * 12), r"torque_limits of FL_hip_joint 1 N m: expected at"),
    ("vx default 5", lambda m: m["command_defaults"].__setitem__(0, 5.0), r"command_defaults vx = 5"),
]


@pytest.mark.parametrize("case, change, message", FIELD_CASES, ids=[c[0] for c in FIELD_CASES])
def test_every_motor_driving_field_is_bounded(case, change, message):
    with pytest.raises(ContractError, match=message):
        validate_metadata(edited(change), "policy.json")


def test_the_shipped_policies_pass_the_bounds():
    for name in ("cncp-flat", "conc-flat"):
        validate_metadata(json.loads((SHIPPED.parent / name / "policy.json").read_text()))


def test_the_clamp_stays_inside_a_range_narrower_than_twice_the_margin():
    limits = np.array([[-0.5, -0.47]] * 12)  # 0.03 rad wide, margin 0.05: np.clip(t, -0.45, -0.52) sent -0.52
    low, high = inner_limits(limits, 0.05)
    assert (low <= high).all() and np.allclose(low, -0.485)
    t = clamp_targets(np.full(12, 3.0), np.full(12, -0.47), np.zeros(12), np.full(12, 25.0), np.full(12, 0.6),
                      limits, np.full(12, 23.7), SafetyConfig())
    assert (t >= limits[:, 0]).all() and (t <= limits[:, 1]).all()


@pytest.mark.slow
def test_the_controller_refuses_a_joint_range_no_wider_than_the_margins(standing_policy):  # noqa: F811
    policy = load_exported(standing_policy)
    limits = policy.contract.joint_limits.copy()
    limits[4] = [0.75, 0.8]
    object.__setattr__(policy.contract, "joint_limits", limits)
    policy.contract.default_joint_pos[4] = 0.78
    with pytest.raises(ContractError, match=r"joint_limits of FR_thigh_joint \[0.75, 0.8\] rad are no wider than"):
        Go2Controller(policy, BridgeConfig(interface="lo"))


def test_the_rate_limit_bounds_each_step_and_counts_saturation():
    limit = RateLimit(10.0, 0.02)
    limit.reset(np.zeros(12))
    out = limit(np.full(12, 1.0))
    assert np.allclose(out, 0.2) and limit.saturated_for == pytest.approx(0.02)
    limit(np.full(12, 1.0))
    assert limit.saturated_for == pytest.approx(0.04)
    assert np.allclose(limit(np.full(12, 0.45)), 0.45) and limit.saturated_for == 0.0


def test_sustained_saturation_of_the_rate_limit_is_a_fault():
    policy = load_exported(SHIPPED)
    cfg = BridgeConfig(interface="lo", safety=SafetyConfig(ramp_s=0.1, stand_s=0.1, max_target_rate=0.5))
    ctrl = Go2Controller(policy, cfg)
    q, tick = policy.contract.default_joint_pos.copy(), 0
    for k in range(60):
        now = k * 0.02
        cmd = ctrl.tick(_state(q, now, tick + k), now)
        if ctrl.mode is Mode.POLICY:
            assert np.abs(cmd.q - q).max() <= 0.5 * 0.02 * (k + 1) + 1e-9  # never faster than the limit
    assert ctrl.mode is Mode.DAMPING and "held at the rate limit 0.5 rad/s" in ctrl.reason


@pytest.mark.slow
def test_skipping_the_preflight_says_what_it_skips(standing_policy, capsys):  # noqa: F811
    policy = load_exported(standing_policy)
    cfg = BridgeConfig(interface="lo", preflight=False)
    _preflight(policy, Go2Controller(policy, cfg), cfg)
    err = capsys.readouterr().err
    assert err.startswith("WARNING: pre-flight SKIPPED") and "falls within 3 s" in err and "60 rad/s" in err


@pytest.mark.slow
def test_the_shipped_policy_passes_the_preflight_at_its_start_commands():
    policy = load_exported(SHIPPED)
    for velocity, eps in (((0.0, 0.0, 0.0), 0.5), ((1.5, 0.0, 0.0), 1.0), ((1.5, 0.0, 0.0), 0.0)):
        result = run_preflight(policy, velocity, eps)
        check_preflight(result, policy, SafetyConfig().max_target_rate)
        assert not result.fell and result.max_action <= 10 and result.max_target_rate < 45


def _copy(tmp_path: Path, name: str, change=None, onnx: bytes | None = None) -> Path:
    out = tmp_path / name
    shutil.copytree(SHIPPED, out, ignore=shutil.ignore_patterns("policy.pt", "metrics.csv"))
    meta = edited(change or (lambda m: None))
    (out / "policy.json").write_text(json.dumps(meta))
    (out / "policy.onnx").write_bytes(with_metadata(onnx or (SHIPPED / "policy.onnx").read_bytes(), meta))
    return out


@pytest.mark.slow
def test_every_unsafe_policy_class_is_refused_before_dds_opens(standing_policy, tmp_path):  # noqa: F811
    """Against a live simulated Go2: the robot sees no rt/lowcmd writer, no request and no command."""
    obs_dim = load_exported(SHIPPED).contract.obs_dim
    narrow = tmp_path / "narrow"
    shutil.copytree(standing_policy, narrow)
    meta = json.loads((narrow / "policy.json").read_text())
    meta["joint_limits"][4] = [0.75, 0.8]
    meta["default_joint_pos"][4] = 0.78
    (narrow / "policy.json").write_text(json.dumps(meta))
    (narrow / "policy.onnx").write_bytes(with_metadata((standing_policy / "policy.onnx").read_bytes(), meta))
    cases = [(_copy(tmp_path, "scale8", lambda m: m.update(action_scale=[8 * a for a in m["action_scale"]])),
              "action_scale of FL_hip_joint = 1 rad"),
             (_copy(tmp_path, "swapped", swap_joint_terms), "pre-flight of .*: the simulated Go2 fell"),
             (_copy(tmp_path, "huge", onnx=huge_output_onnx(obs_dim)), "actions reach 1e\\+30, outside action_clip"),
             (_copy(tmp_path, "height", lambda m: m["command_defaults"].__setitem__(9, 1.0)), "body_height = 1"),
             (_copy(tmp_path, "gait", lambda m: (m["gait"].update(frequency_hz=1000.0),
                                                 m["command_defaults"].__setitem__(3, 1000.0))),
              "gait_frequency = 1000"),
             (_copy(tmp_path, "kp", lambda m: m.update(kp=[1e-300] * 12)), "kp of FL_hip_joint = 1e-300"),
             (narrow, "no wider than twice the safety margin")]
    domain_id = DOMAIN + 5  # test_deploy's tests take DOMAIN .. DOMAIN + 4 in this process
    report = tmp_path / "robot.json"
    robot = _robot(domain_id, report)
    try:
        _wait_for_robot(robot, domain_id)
        for directory, message in cases:
            with pytest.raises(ContractError, match=message):
                run_deploy(directory, BridgeConfig(interface="lo", domain_id=domain_id, duration_s=1.0,
                                                   state_timeout_s=1.0), keyboard=False)
        time.sleep(0.3)
    finally:
        robot.send_signal(signal.SIGTERM)
        robot_out, _ = robot.communicate(timeout=10)
    r = json.loads(report.read_text())
    seen = {k: r[k] for k in ("command_writers", "requests", "commands")}
    assert seen == {"command_writers": 0, "requests": 0, "commands": 0}, robot_out


def test_the_preflight_refuses_targets_faster_than_the_bound_alone():
    from quietpaw.deploy.preflight import PreflightResult

    policy = load_exported(SHIPPED)
    check_preflight(PreflightResult(3.0, False, 4.0, 59.0), policy, 60.0)
    with pytest.raises(ContractError, match=r"joint targets moved at 61.0 rad/s, above the bound 60 rad/s"):
        check_preflight(PreflightResult(3.0, False, 4.0, 61.0), policy, 60.0)


def test_a_policy_json_that_is_not_utf8_is_named(tmp_path):
    out = _copy(tmp_path, "bad-utf8")
    (out / "policy.json").write_bytes(b"\xff\xfe{}")
    with pytest.raises(ContractError, match=f"{out / 'policy.json'} is not UTF-8 text"):
        load_exported(out)
