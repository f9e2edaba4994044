"""A Go2 robot side written only with the stock Unitree SDK's DDS layer (unitree_sdk2py: its
ChannelFactoryInitialize on lo, its LowState_/LowCmd_ and unitree_api types, its CRC), as SDK-based
simulators are: MuJoCo underneath, paced to wall-clock time. Run by tests/test_sdk_robot.py:

    python tests/sdk_robot.py DOMAIN REPORT.json DURATION_S [--stop-state-after S] [--bad-crc-after S]

(the options' times: s since the first command; SIGTERM ends it early)

It publishes rt/lowstate at 100 Hz (CRC by the SDK; REPORT.json.ready appears at the first one),
executes rt/lowcmd whose CRC the SDK accepts (counting the others), answers the motion switcher's
CheckMode as already released, and writes a report on exit.
"""

import json
import signal
import sys
import time

import mujoco
import numpy as np
from unitree_sdk2py.core.channel import ChannelFactoryInitialize, ChannelPublisher, ChannelSubscriber
from unitree_sdk2py.idl.default import unitree_go_msg_dds__LowState_
from unitree_sdk2py.idl.unitree_api.msg.dds_ import (Request_, RequestIdentity_, Response_, ResponseHeader_,
                                                     ResponseStatus_)
from unitree_sdk2py.idl.unitree_go.msg.dds_ import LowCmd_, LowState_
from unitree_sdk2py.utils.crc import CRC

from quietpaw.robots.go2 import DEFAULT_JOINT_POS, JOINT_NAMES, torque_limits
from quietpaw.sim import go2

# The robot's motor order, written out as the SDK numbers its motors (not read from the code under test).
MOTORS = [f"{leg}_{part}_joint" for leg in ("FR", "FL", "RR", "RL") for part in ("hip", "thigh", "calf")]


def main(argv):
    domain, report_path, duration = int(argv[0]), argv[1], float(argv[2])
    options = dict(zip(argv[3::2], map(float, argv[4::2])))
    stop_state_after, bad_crc_after = options.get("--stop-state-after"), options.get("--bad-crc-after")
    ChannelFactoryInitialize(domain, "lo")  # the SDK's own loopback settings: multicast discovery
    crc = CRC()
    model = go2.torque_motor_model("mjx", 0.002)  # the lighter model: a loaded 2-core machine keeps real time
    data = mujoco.MjData(model)
    qadr, vadr, act = go2.ModelIndex.of(model).joints(MOTORS)
    default = DEFAULT_JOINT_POS[[JOINT_NAMES.index(n) for n in MOTORS]]
    limit = torque_limits(MOTORS)
    data.qpos[0:3], data.qpos[3:7], data.qpos[qadr] = (0, 0, 0.34), (1, 0, 0, 0), default
    mujoco.mj_forward(model, data)

    commands, bad, received_first = [], 0, None
    trace = []

    def on_command(msg: LowCmd_):
        nonlocal bad, received_first
        if crc.Crc(msg) != msg.crc:
            bad += 1
            return
        received_first = received_first or time.monotonic()
        commands.append(np.array([[m.q, m.dq, m.kp, m.kd, m.tau] for m in msg.motor_cmd[:12]], dtype=np.float64))

    state_pub = ChannelPublisher("rt/lowstate", LowState_)
    state_pub.Init()
    cmd_sub = ChannelSubscriber("rt/lowcmd", LowCmd_)
    cmd_sub.Init(on_command)
    response_pub = ChannelPublisher("rt/api/motion_switcher/response", Response_)
    response_pub.Init()

    def on_request(req: Request_):
        identity = RequestIdentity_(req.header.identity.id, req.header.identity.api_id)
        data = json.dumps({"name": "", "form": "0"})  # sport mode already released
        response_pub.Write(Response_(ResponseHeader_(identity, ResponseStatus_(0)), data, []))

    request_sub = ChannelSubscriber("rt/api/motion_switcher/request", Request_)
    request_sub.Init(on_request)

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    start, k, published, corrupted, first_command_at = time.monotonic(), 0, 0, 0, None
    while (t := k * 0.002) < duration and not stop:
        q, dq = data.qpos[qadr], data.qvel[vadr]
        if commands:
            c = commands[-1]
            data.ctrl[act] = np.clip(c[:, 2] * (c[:, 0] - q) + c[:, 3] * (c[:, 1] - dq) + c[:, 4], -limit, limit)
        else:
            data.ctrl[act] = np.clip(60.0 * (default - q) - 2.0 * dq, -limit, limit)  # its own stand, no command
        mujoco.mj_step(model, data)
        since = None if first_command_at is None else t - first_command_at
        if first_command_at is None and commands:
            first_command_at = t
        if k % 5 == 0 and (stop_state_after is None or since is None or since < stop_state_after):
            s = unitree_go_msg_dds__LowState_()
            for i in range(12):
                s.motor_state[i].q, s.motor_state[i].dq = float(data.qpos[qadr[i]]), float(data.qvel[vadr[i]])
            s.imu_state.quaternion = [float(v) for v in data.qpos[3:7]]
            s.imu_state.gyroscope = [float(v) for v in data.qvel[3:6]]
            s.tick = int(round(t * 1000))
            s.crc = crc.Crc(s)
            if bad_crc_after is not None and since is not None and since >= bad_crc_after:
                s.crc ^= 0x1
                corrupted += 1
            state_pub.Write(s)
            published += 1
            if published == 1:  # the test starts the bridge only now (a loaded machine imports slowly)
                open(report_path + ".ready", "w").close()
        if k % 25 == 0:
            kp, kd = (float(commands[-1][:, 2].mean()), float(commands[-1][:, 3].mean())) if commands else (np.nan,) * 2
            trace.append([t, float(data.qpos[2]), float(data.qvel[0]), kp, kd, time.monotonic() - start])
        k += 1
        delay = start + k * 0.002 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    with open(report_path, "w") as f:
        json.dump({"commands": len(commands), "bad_crc": bad, "published": published, "corrupted": corrupted,
                   "trace": trace, "last_kp": commands[-1][:, 2].tolist() if commands else None,
                   "last_kd": commands[-1][:, 3].tolist() if commands else None}, f)


if __name__ == "__main__":
    main(sys.argv[1:])
