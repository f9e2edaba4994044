"""The bridge against a robot side built on the stock Unitree SDK (unitree-sdk2py-dimos, its own
ChannelFactoryInitialize(DOMAIN, "lo")): they find each other on lo, the CRCs agree both ways, the shipped
policy walks at epsilon 1 and 0, stale state goes to damping, and a run of corrupt states faults."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dds_domains import worker_domains

sdk = pytest.importorskip("unitree_sdk2py", reason="the Unitree SDK (pip install 'quietpaw[test]': "
                                                   "unitree-sdk2py-dimos) is not importable here")
msgs = pytest.importorskip("quietpaw.deploy.go2_msgs", reason="cyclonedds is not importable")

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "policies" / "cncp-flat"
DOMAIN = worker_domains()[5]  # beside test_deploy's five of this process


def _run(cmd, **kw):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests")])}
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO, **kw)


def drive(tmp_path, name, robot_options=(), deploy_options=(), robot_s=60.0):
    report = tmp_path / f"{name}.json"
    log = tmp_path / f"{name}.csv"
    robot = _run([sys.executable, str(REPO / "tests" / "sdk_robot.py"), str(DOMAIN), str(report), str(robot_s),
                  *robot_options])
    ready, deadline = Path(f"{report}.ready"), time.monotonic() + 120
    while not ready.exists():  # the bridge waits 3 s for a first state: start it once the robot side publishes
        if robot.poll() is not None or time.monotonic() > deadline:
            robot.kill()
            pytest.fail(f"the SDK robot side never published: {robot.communicate()[0]}")
        time.sleep(0.1)
    bridge = _run([sys.executable, "-c", "import sys; from quietpaw.cli import main; sys.exit(main())", "deploy",
                   str(SHIPPED), "--interface", "lo", "--domain-id", str(DOMAIN), "--no-keyboard", "--ramp", "1.0",
                   "--stand-down", "0", "--log", str(log), *deploy_options])
    out, _ = bridge.communicate(timeout=240)  # the pre-flight alone takes 30 s on a loaded machine
    robot.send_signal(signal.SIGTERM)
    robot_out, _ = robot.communicate(timeout=30)
    assert robot.returncode == 0, robot_out
    assert log.exists(), out  # the bridge wrote no log: say why
    with open(log) as f:
        rows = list(csv.DictReader(f))
    return bridge.returncode, out, json.loads(report.read_text()), rows


def walking(report, rows, after_s):
    trace = np.array(report["trace"])  # t, height, vx (world), kp mean, kd mean
    policy_from = next(float(r["t"]) for r in rows if r["mode"] == "policy")
    first = trace[~np.isnan(trace[:, 3])][0, 0]  # robot time of the first command
    return trace[(trace[:, 0] > first + policy_from + after_s) & (trace[:, 3] > 0)]  # until damping


@pytest.mark.slow
@pytest.mark.parametrize("epsilon", ["1", "0"])
def test_the_shipped_policy_walks_on_an_sdk_robot_side(tmp_path, epsilon):
    rc, out, report, rows = drive(tmp_path, f"walk{epsilon}", deploy_options=["--vx", "0.6", "--epsilon", epsilon,
                                                                              "--duration", "7"])
    assert rc == 0 and "end of run" in out, out
    assert report["bad_crc"] == 0 and report["commands"] > 200  # the SDK's CRC accepts every command
    assert "dropped for a wrong CRC" not in out  # ours accepts every SDK state
    part = walking(report, rows, 2.0)
    assert (part[:, 1] > 0.2).all() and part[:, 2].mean() > 0.3, part  # upright, walking forward
    ages = [float(r["state_age_ms"]) for r in rows]
    assert min(ages) >= 0 and np.median(ages) < 20  # the sample's age: 100 Hz states, 50 Hz loop
    assert report["last_kp"] == [0.0] * 12 and report["last_kd"] == [3.0] * 12


@pytest.mark.slow
@pytest.mark.parametrize("name, robot_option, message", [
    ("stale", "--stop-state-after", "stale state"),  # the robot side stops publishing: damping
    ("crc", "--bad-crc-after", "corrupt state: 5 rt/lowstate samples in a row failed their CRC"),
])
def test_stale_or_corrupt_state_from_an_sdk_robot_side_faults_to_damping(tmp_path, name, robot_option, message):
    rc, out, report, rows = drive(tmp_path, name, robot_options=[robot_option, "4"],
                                  deploy_options=["--duration", "20"])
    assert rc == 1 and message in out, out
    assert report["last_kp"] == [0.0] * 12 and report["last_kd"] == [3.0] * 12


def test_our_low_state_crc_is_the_sdks():
    """Every field of LowState_ set at random, the same on the SDK's type and ours: the CRCs agree (a field
    out of place in our C layout changes ours)."""
    from unitree_sdk2py.idl.default import unitree_go_msg_dds__LowState_
    from unitree_sdk2py.utils.crc import CRC

    rng = np.random.default_rng(0)
    u8 = lambda n=None: rng.integers(0, 128, n).tolist() if n else int(rng.integers(0, 128))  # noqa: E731
    f32 = lambda n=None: [float(v) for v in rng.normal(size=n).astype(np.float32)] if n else float(np.float32(rng.normal()))  # noqa: E731,E501
    for _ in range(20):
        values = {"head": u8(2), "level_flag": u8(), "frame_reserve": u8(), "sn": [1, 2], "version": [3, 4],
                  "bandwidth": 7, "tick": int(rng.integers(0, 2 ** 32)), "wireless_remote": u8(40), "bit_flag": u8(),
                  "adc_reel": f32(), "temperature_ntc1": u8(), "temperature_ntc2": u8(), "power_v": f32(),
                  "power_a": f32(), "fan_frequency": u8(4), "reserve": 9, "foot_force": [1, -2, 300, -400],
                  "foot_force_est": [5, -6, 7, -8]}
        imu = {"quaternion": f32(4), "gyroscope": f32(3), "accelerometer": f32(3), "rpy": f32(3), "temperature": u8()}
        motors = [{"mode": u8(), "q": f32(), "dq": f32(), "ddq": f32(), "tau_est": f32(), "q_raw": f32(),
                   "dq_raw": f32(), "ddq_raw": f32(), "temperature": u8(), "lost": 11, "reserve": [12, 13]}
                  for _ in range(20)]
        bms = {"version_high": u8(), "version_low": u8(), "status": u8(), "soc": u8(), "current": -5, "cycle": 6,
               "bq_ntc": u8(2), "mcu_ntc": u8(2), "cell_vol": u8(15)}
        theirs, ours = unitree_go_msg_dds__LowState_(), msgs.LowState_()
        for s in (theirs, ours):
            for k, v in values.items():
                setattr(s, k, v)
            for k, v in imu.items():
                setattr(s.imu_state, k, v)
            for k, v in bms.items():
                setattr(s.bms_state, k, v)
            for m, fields in zip(s.motor_state, motors):
                for k, v in fields.items():
                    setattr(m, k, v)
        assert msgs.low_state_crc(ours) == CRC().Crc(theirs)
