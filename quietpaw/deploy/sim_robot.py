"""A simulated Unitree Go2 behind the robot's own DDS interface (paper Sec. IV-D hardware set-up), to prove
the deploy path without a robot.

It speaks what the real Go2 speaks, on the same topics and types (`go2_msgs`): it publishes
`rt/lowstate` (motor states in the robot's FR, FL, RR, RL order, IMU, foot forces, tick, wireless
remote), executes `rt/lowcmd` like the motor drivers do (tau = kp (q* - q) + kd (dq* - dq) + tau,
clipped to the torque limits, recomputed every physics step; a command with a wrong CRC is
dropped), and answers the sport (StandDown) and motion-switcher (CheckMode, ReleaseMode)
services. It starts standing in sport mode, which ignores low-level commands, as the robot's
does. MuJoCo runs underneath (`go2.build_spec` with torque motors), paced to wall-clock time.

For tests it can tip itself over (a roll torque on the trunk `tip_after_s` after the first accepted command)
and move the remote's left stick on a schedule; on exit it writes a JSON report of what it saw.

    python -m quietpaw.deploy.sim_robot --domain-id 7 --interface lo --report robot.json
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from quietpaw.config import ConfigError, save_json
from quietpaw.deploy import go2_msgs as msgs
from quietpaw.deploy.contract import projected_gravity
from quietpaw.deploy.safety import tilt
from quietpaw.deploy.sim2sim import Schedule, parse_schedule
from quietpaw.robots.go2 import DEFAULT_JOINT_POS, JOINT_NAMES, MOTOR_JOINTS, NUM_JOINTS, torque_limits
from quietpaw.sim import go2
from quietpaw.validate import integer

# Where the sport mode's StandDown puts the legs (rad; hip, thigh, calf per leg): lying on the belly.
LYING_POSE = np.array([0.0, 1.25, -2.65] * 4)
SPORT_KP, SPORT_KD = 60.0, 2.0  # stiffness of the simulated sport mode's own joint control


@dataclass
class SimRobotConfig:
    """The simulated robot.

    domain_id, interface: DDS domain and network interface (loopback for tests).
    scene: "full" (scene.xml) or "mjx".  physics_dt: physics step (s).
    state_every: publish rt/lowstate every this many physics steps (the real robot: 500 Hz).
    duration_s: wall-clock seconds before it exits by itself.
    stand_down_s: how long the sport mode's StandDown takes (s).
    tip_after_s: seconds after the first accepted low-level command at which a roll torque of
        tip_torque (N m, about the world x axis) starts to act on the trunk for tip_s seconds,
        as a strong sideways shove would (None: never).
    remote_ly: left-stick forward deflection over time since the first accepted command.
    lose_answers: the first this many service requests get no answer, as when the robot's response
        writer has not yet discovered the bridge's reader (the bridge must ask again).
    trace_every_s: period of the trace in the report (s).
    """

    domain_id: int = 1
    interface: str = "lo"
    scene: str = "full"
    physics_dt: float = 0.002
    state_every: int = 1
    duration_s: float = 30.0
    stand_down_s: float = 1.0
    tip_after_s: float | None = None
    tip_torque: float = 25.0
    tip_s: float = 0.5
    remote_ly: Schedule = ()
    lose_answers: int = 0
    trace_every_s: float = 0.05

    def __post_init__(self) -> None:
        integer("state_every", self.state_every, 1, what="a whole number >= 1")
        integer("lose_answers", self.lose_answers, 0, what="a whole number >= 0")


@dataclass
class _Report:
    commands: int = 0  # accepted low-level commands
    requests: int = 0  # service (RPC) requests received
    lost_answers: int = 0  # of them, left unanswered (SimRobotConfig.lose_answers)
    command_writers: int = 0  # rt/lowcmd writers ever matched (a deploy that opened DDS)
    bad_crc: int = 0
    ignored_in_sport_mode: int = 0
    stand_down_at: float | None = None  # wall s since start
    released_at: float | None = None
    first_command_at: float | None = None
    tipped_at: float | None = None
    last_command: dict | None = None
    # [t, base height m, base vx world m/s, tilt rad, kp mean, kd mean, then the commanded q of motor slots 0..11 rad]
    trace: list = field(default_factory=list)


class SimGo2:
    """The Go2 simulation and its DDS endpoints."""

    def __init__(self, cfg: SimRobotConfig) -> None:
        from cyclonedds.pub import DataWriter
        from cyclonedds.qos import Policy, Qos
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic
        from cyclonedds.util import duration

        self.cfg = cfg
        self.model = go2.torque_motor_model(cfg.scene, cfg.physics_dt)
        self.data = mujoco.MjData(self.model)
        ix = go2.ModelIndex.of(self.model)
        order = [JOINT_NAMES.index(n) for n in MOTOR_JOINTS]  # motor slot -> model joint, by name
        self.qpos_adr, self.qvel_adr, self.act = ix.joints(MOTOR_JOINTS)
        self.contact, self.base = ix.contact, ix.base_body
        self.limit = torque_limits(MOTOR_JOINTS)
        self.default = DEFAULT_JOINT_POS[order]
        self.report = _Report()
        # sport mode: active, standing; its pose target moves to LYING_POSE on StandDown
        self.sport_active = True
        self.sport_from = self.sport_to = self.default
        self.sport_since = 0.0
        self.cmd = None  # (q, dq, kp, kd, tau) per motor slot of the latest accepted command
        self.tick = 0

        self.domain, dp = msgs.open_participant(cfg.domain_id, cfg.interface)
        self.participant = dp
        latest = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1))
        rpc = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(10))
        self.state_writer = DataWriter(dp, Topic(dp, msgs.LOWSTATE_TOPIC, msgs.LowState_), qos=latest)
        self.cmd_reader = DataReader(dp, Topic(dp, msgs.LOWCMD_TOPIC, msgs.LowCmd_), qos=latest)
        self.services = {name: (DataReader(dp, Topic(dp, f"rt/api/{name}/request", msgs.Request_), qos=rpc),
                                DataWriter(dp, Topic(dp, f"rt/api/{name}/response", msgs.Response_), qos=rpc))
                         for name in ("sport", "motion_switcher")}
        self._reset()

    def _reset(self) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[0:3] = (0.0, 0.0, 0.34)
        d.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        d.qpos[self.qpos_adr] = self.default
        for _ in range(int(1.0 / self.cfg.physics_dt)):  # settle standing under sport mode
            self._physics(0.0)

    # -- motors ------------------------------------------------------------------------------
    def _sport_target(self, t: float) -> np.ndarray:
        s = min(max((t - self.sport_since) / self.cfg.stand_down_s, 0.0), 1.0)
        return self.sport_from + s * (self.sport_to - self.sport_from)

    def _physics(self, t: float) -> None:
        d = self.data
        q, dq = d.qpos[self.qpos_adr], d.qvel[self.qvel_adr]
        if self.sport_active:
            tau = SPORT_KP * (self._sport_target(t) - q) - SPORT_KD * dq
        elif self.cmd is None:
            tau = np.zeros(NUM_JOINTS)  # released, no command yet: motors off
        else:
            q_cmd, dq_cmd, kp, kd, tau_ff = self.cmd
            tau = (np.where(np.abs(q_cmd) < 1e9, kp * (q_cmd - q), 0.0)
                   + np.where(np.abs(dq_cmd) < 1e4, kd * (dq_cmd - dq), 0.0) + tau_ff)
        d.ctrl[self.act] = np.clip(tau, -self.limit, self.limit)
        mujoco.mj_step(self.model, d)

    # -- DDS -----------------------------------------------------------------------------------
    def _take_command(self, t: float) -> None:
        for msg in self.cmd_reader.take(N=16):
            if not isinstance(msg, msgs.LowCmd_):  # a writer went away (DDS InvalidSample)
                continue
            if msgs.low_cmd_crc(msg) != msg.crc:
                self.report.bad_crc += 1
                continue
            if self.sport_active:
                self.report.ignored_in_sport_mode += 1
                continue
            motors = msg.motor_cmd[:NUM_JOINTS]  # the joints' slots; the rest are unused
            self.cmd = tuple(np.array([getattr(mc, k) for mc in motors], dtype=np.float64)
                             for k in ("q", "dq", "kp", "kd", "tau"))
            r = self.report
            r.commands += 1
            if r.first_command_at is None:
                r.first_command_at = t
            r.last_command = {"kp": self.cmd[2].tolist(), "kd": self.cmd[3].tolist(), "q": self.cmd[0].tolist()}

    def _serve(self, t: float) -> None:
        for name, (reader, writer) in self.services.items():
            for req in reader.take(N=8):
                if not isinstance(req, msgs.Request_):
                    continue
                self.report.requests += 1
                if self.report.lost_answers < self.cfg.lose_answers:
                    self.report.lost_answers += 1
                    continue
                api = req.header.identity.api_id
                code, data = 0, ""
                if name == "motion_switcher" and api == msgs.API_CHECK_MODE:
                    data = json.dumps({"name": "normal" if self.sport_active else "", "form": "0"})
                elif name == "motion_switcher" and api == msgs.API_RELEASE_MODE:
                    self.sport_active = False
                    self.report.released_at = t
                elif name == "sport" and api == msgs.API_STAND_DOWN and self.sport_active:
                    self.sport_from, self.sport_to, self.sport_since = self._sport_target(t), LYING_POSE, t
                    self.report.stand_down_at = t
                else:
                    code = 3203  # the SDK's "api not implemented"
                header = msgs.ResponseHeader_(req.header.identity, msgs.ResponseStatus_(code))
                writer.write(msgs.Response_(header, data))

    def _publish(self, t: float) -> None:
        d = self.data
        s = msgs.LowState_()
        q, dq, tau = d.qpos[self.qpos_adr], d.qvel[self.qvel_adr], d.ctrl[self.act]
        for k in range(NUM_JOINTS):
            m = s.motor_state[k]
            m.mode, m.q, m.dq, m.tau_est = msgs.MODE_SERVO, float(q[k]), float(dq[k]), float(tau[k])
        quat = d.qpos[3:7]
        s.imu_state.quaternion = [float(v) for v in quat]
        s.imu_state.gyroscope = [float(v) for v in d.qvel[3:6]]
        inv, acc = np.empty(4), np.empty(3)
        mujoco.mju_negQuat(inv, quat)
        mujoco.mju_rotVecQuat(acc, d.qacc[0:3] - self.model.opt.gravity, inv)
        s.imu_state.accelerometer = [float(v) for v in acc]
        s.foot_force = [int(np.clip(d.sensordata[c[3]], -32768, 32767)) for c in self.contact]
        s.tick = self.tick
        ly = _value_at(self.cfg.remote_ly, None if self.report.first_command_at is None
                       else t - self.report.first_command_at)
        s.wireless_remote = msgs.Remote(ly=ly).encode()
        s.crc = msgs.low_state_crc(s)
        self.state_writer.write(s)

    # -- main loop -------------------------------------------------------------------------
    def run(self) -> _Report:
        cfg, d = self.cfg, self.data
        stop = []
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.append(True))
        start = time.monotonic()
        next_trace = 0.0
        k = 0
        while not stop:
            t = k * cfg.physics_dt
            if t >= cfg.duration_s:
                break
            self._take_command(t)
            if k % 5 == 0:
                self._serve(t)
            r = self.report
            if (cfg.tip_after_s is not None and r.tipped_at is None and r.first_command_at is not None
                    and t - r.first_command_at >= cfg.tip_after_s):
                r.tipped_at = t
            shoving = r.tipped_at is not None and t - r.tipped_at < cfg.tip_s
            d.xfrc_applied[self.base, 3] = cfg.tip_torque if shoving else 0.0
            self._physics(t)
            self.tick = int(round((t + cfg.physics_dt) * 1000))
            if k % cfg.state_every == 0:
                self._publish(t)
            if t >= next_trace:
                kp, kd = (float(self.cmd[2].mean()), float(self.cmd[3].mean())) if self.cmd else (math.nan, math.nan)
                q_cmd = self.cmd[0].tolist() if self.cmd else [math.nan] * NUM_JOINTS
                r.trace.append([round(t, 4), float(d.qpos[2]), float(d.qvel[0]), tilt(projected_gravity(d.qpos[3:7])),
                                kp, kd, *q_cmd])
                next_trace += cfg.trace_every_s
            k += 1
            delay = start + k * cfg.physics_dt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        self.report.command_writers = self.cmd_reader.get_subscription_matched_status().total_count
        return self.report


def _value_at(schedule: Schedule, t: float | None) -> float:
    """The value of the last event at or before `t` (0 before the first, or when t is None)."""
    value = 0.0
    for when, v in schedule:
        if t is not None and t >= when:
            value = v
    return value


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m quietpaw.deploy.sim_robot", description=__doc__.split("\n\n")[0])
    p.add_argument("--domain-id", type=int, default=1)
    p.add_argument("--interface", default="lo")
    p.add_argument("--scene", choices=("full", "mjx"), default="full")
    p.add_argument("--duration", type=float, default=30.0, help="wall-clock seconds (default: 30)")
    p.add_argument("--tip-after", type=float, help="shove the robot over this many s after the first accepted command")
    p.add_argument("--remote-ly", metavar="T:LY,...", help="left stick forward over time since the first command")
    p.add_argument("--lose-answers", type=int, default=0, metavar="N",
                   help="leave the first N service requests unanswered (default: 0)")
    p.add_argument("--report", help="write a JSON report here on exit")
    p.add_argument("--state-every", type=int, default=1, metavar="N",
                   help="publish rt/lowstate every N physics steps (default 1: 500 Hz, as the robot; a CPU "
                        "that cannot serialize 500 states/s falls behind real time: use 5)")
    args = p.parse_args(argv)
    try:
        cfg = SimRobotConfig(domain_id=args.domain_id, interface=args.interface, scene=args.scene,
                             duration_s=args.duration, tip_after_s=args.tip_after, state_every=args.state_every,
                             lose_answers=args.lose_answers,
                             remote_ly=parse_schedule(args.remote_ly, "--remote-ly") if args.remote_ly else ())
    except ConfigError as exc:
        p.error(str(exc))
    report = SimGo2(cfg).run()
    if args.report:
        save_json(args.report, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
