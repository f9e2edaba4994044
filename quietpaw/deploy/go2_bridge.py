"""The real-robot deployment of the paper (Sec. IV-D, hardware set-up; SPEC Sec. 5): the exported policy on
a Unitree Go2 over DDS at 50 Hz, epsilon adjustable live.

`rt/lowstate` in, `rt/lowcmd` out (CRC on every command), motors mapped to the policy's joints by
name (the robot's order is FR, FL, RR, RL), the built-in sport mode stood down and released first
through the motion-switcher service, the policy's Kp/Kd sent with every command.

Order of a run, safety first: the exported directory is checked (`load_exported`, which holds every
motor-driving value to the Go2's own bounds, `contract.check_go2_bounds`; the controller checks them
again) and the epsilon, velocity commands, timings and network interface are validated before DDS is
even opened, so bad input never sends a command. Then: wait for fresh state, release sport mode, ramp slowly from the measured pose to the
standing pose, hold it, hand over to the policy. Every tick the watchdog (stale or frozen state),
the tilt detector and the policy's output are checked; any fault, the operator's stop (space key,
remote L2+B), Ctrl-C and the end of the run switch to damping (kp 0, kd > 0), which is latched
and sent for `exit_damping_s` before the program exits.

Operator inputs: velocity = the command given at start, plus keyboard steps (w/s vx +-0.1 m/s,
a/d vy +-0.1 m/s, q/e yaw rate +-0.2 rad/s, x zero), plus the remote's sticks (left stick:
forward vx, sideways vy; right stick sideways: yaw rate; full deflection = max_vx, max_vy,
max_yaw_rate), clipped to those maxima. Epsilon: keys +/- and the remote's up/down pad, by
epsilon_step, clamped to the policy's range.

With a dB target (`BridgeConfig.governor`) and a live microphone (`quietpaw.audio.live_mic`), the
noise governor (`quietpaw.deploy.governor`) sets epsilon while the policy runs, and may lower the
linear speed (never raise it above the operator's); the +/- keys and the pad then move the target
by TARGET_STEP_DB. The microphone is opened and its background measured before DDS opens, so a bad
device never sends a command; every safety check above stays as it is.
"""

from __future__ import annotations

import enum
import json
import os
import queue
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from quietpaw.config import ConfigError, save_csv
from quietpaw.deploy.contract import (ContractError, ExportedPolicy, Measured, PolicyOutputError,
                                     check_go2_bounds, load_exported, projected_gravity)
from quietpaw.deploy.governor import GovernorConfig, governor_for
from quietpaw.deploy.level_model import LevelModel
from quietpaw.deploy.safety import JointCommand, RateLimit, SafetyConfig, StandRamp, Watchdog, clamp_targets, tilt
from quietpaw.robots.go2 import MOTOR_JOINTS
from quietpaw.task.commands import COMMAND_LIMITS
from quietpaw.validate import at_least, in_range, integer, positive

if TYPE_CHECKING:
    from quietpaw.audio.live_mic import LiveMic
    from quietpaw.deploy.go2_msgs import Remote  # needs cyclonedds, imported where DDS is used


class BridgeError(RuntimeError):
    """The robot cannot be reached or does not answer as the protocol requires."""


# DDS's ports are 7400 + 250 * domain + offsets (up to ~20 for a few participants on one host), so 231 is
# the highest domain whose unicast ports all fit under 65536 (232 discovers, then drops some writes).
MAX_DOMAIN_ID = 231
RPC_RESEND_S = 0.5  # an unanswered service request is written again after this long (s)


@dataclass
class BridgeConfig:
    """One deploy run.

    interface: network interface facing the robot (eth0 on the Go2's wired network; lo for the
        simulated robot).  domain_id: DDS domain (the Go2 uses 0).
    epsilon: start value; None: the middle of the policy's range.  epsilon_step: per key press.
    vx, vy, yaw_rate: start velocity command (m/s, m/s, rad/s).
    max_vx, max_vy, max_yaw_rate: command limits, reached at full stick deflection; at most the
        training command range (`contract.COMMAND_LIMITS`: 2.25 m/s, 0.4 m/s, 1 rad/s).
    duration_s: stop (into damping) after this long in the control loop; None: until Ctrl-C.
    state_timeout_s: wait this long for the first rt/lowstate (s).
    rpc_timeout_s: wait this long for each motion-switcher / sport answer (s).
    stand_down_s: time the sport mode is given to lie the robot down before it is released (s).
    governor: hold a dB(A) target with the live microphone (None: epsilon as given).
    floor_calibration: the governor's floor model; None: `governor.prior_model`.
    preflight: run the policy in simulation first (`quietpaw.deploy.preflight`) and refuse it if it falls,
        leaves its action clip or moves its joint targets faster than safety.max_target_rate.
    """

    interface: str = "eth0"
    domain_id: int = 0
    epsilon: float | None = None
    epsilon_step: float = 0.1
    vx: float = 0.0
    vy: float = 0.0
    yaw_rate: float = 0.0
    max_vx: float = 1.5
    max_vy: float = 0.4
    max_yaw_rate: float = 1.0
    duration_s: float | None = None
    state_timeout_s: float = 3.0
    rpc_timeout_s: float = 2.0
    stand_down_s: float = 3.0
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    governor: GovernorConfig | None = None
    floor_calibration: LevelModel | None = None
    preflight: bool = True

    def __post_init__(self) -> None:
        integer("domain_id", self.domain_id, 0, MAX_DOMAIN_ID, f"a DDS domain in 0..{MAX_DOMAIN_ID} (the Go2 uses 0; "
                f"above {MAX_DOMAIN_ID} DDS's unicast ports pass 65535)")
        for name in ("vx", "vy", "yaw_rate"):
            limit, ceiling = getattr(self, f"max_{name}"), COMMAND_LIMITS[name]
            in_range(f"max_{name}", limit, 0.0, ceiling, f"a limit in (0, {ceiling:g}] (the training command range)",
                     open_lo=True)
            in_range(name, getattr(self, name), -limit, limit, f"a number within +-{limit} (max_{name})")
        if self.duration_s is not None:
            positive("duration_s", self.duration_s, "a time > 0 s, or None (until Ctrl-C)")
        in_range("epsilon_step", self.epsilon_step, 0.0, 1.0, "a step in (0, 1]", open_lo=True)
        for name in ("state_timeout_s", "rpc_timeout_s"):
            positive(name, getattr(self, name), "a time > 0 s")
        at_least("stand_down_s", self.stand_down_s, 0.0, "a time >= 0 s")
        if self.governor is not None and self.epsilon is not None:
            raise ConfigError("a dB target sets epsilon itself: give no start epsilon with it")
        if self.floor_calibration is not None and self.governor is None:
            raise ConfigError("a floor calibration is for the governor: give a dB target with it")


class Mode(str, enum.Enum):
    RAMP = "ramp"
    STAND = "stand"
    POLICY = "policy"
    DAMPING = "damping"


@dataclass
class RobotState:
    """One rt/lowstate sample, joints in the policy's action order."""

    q: np.ndarray  # rad
    dq: np.ndarray  # rad/s
    quat: np.ndarray  # IMU orientation, w x y z
    gyro: np.ndarray  # rad/s, body frame
    remote: "Remote"
    tick: int  # the robot's millisecond counter
    received: float  # monotonic time of reception (s)


# This many rt/lowstate samples in a row with a wrong CRC trip damping: 10 ms at the robot's 500 Hz, 50 ms at
# 100 Hz, before the stale-state watchdog's 100 ms would.
BAD_CRC_RUN = 5
STICK_DEADZONE = 0.05  # stick deflections below this are read as zero (a resting stick is not exactly 0)
TARGET_STEP_DB = 1.0  # with a governor, +/- and the pad move the dB target by this
KEY_STEPS = {"w": (0, 0.1), "s": (0, -0.1), "a": (1, 0.1), "d": (1, -0.1), "q": (2, 0.2), "e": (2, -0.2)}


class Go2Controller:
    """The 50 Hz decision without transport: latest robot state in, joint command out."""

    def __init__(self, policy: ExportedPolicy, cfg: BridgeConfig) -> None:
        c = policy.contract
        check_go2_bounds(c, str(policy.directory))  # the values that drive the motors, again: never trusted
        if "base_lin_vel" in c.term_names:
            raise ContractError("the policy observes base_lin_vel, which the Go2's low-level state does not "
                                "provide; deploy a policy without it")
        margin = cfg.safety.joint_margin
        for name, (lo, hi) in zip(c.joint_names, c.joint_limits):
            if hi - lo <= 2 * margin:
                raise ContractError(f"{policy.directory}: joint_limits of {name} [{lo:g}, {hi:g}] rad are no wider "
                                    f"than twice the safety margin {margin:g} rad: no target could be sent")
        self.policy, self.cfg, self.contract = policy, cfg, c
        self.epsilon = c.check_epsilon(cfg.epsilon)
        self.rate = RateLimit(cfg.safety.max_target_rate, c.control_dt)
        self.governor = None if cfg.governor is None else governor_for(cfg.governor, cfg.floor_calibration, c)
        self.level_db: float | None = None  # the newest level the governor was given, dB(A)
        self.commanded = np.array([cfg.vx, cfg.vy, cfg.yaw_rate])  # what the policy was last asked for
        self.base_velocity = np.array([cfg.vx, cfg.vy, cfg.yaw_rate])
        self.stick_velocity = np.zeros(3)
        self.max_velocity = np.array([cfg.max_vx, cfg.max_vy, cfg.max_yaw_rate])
        self.mode, self.reason = Mode.RAMP, ""
        self.events: list[tuple[float, str, str]] = []  # (time, mode entered, why)
        self.watchdog = Watchdog(cfg.safety.stale_s)
        self._mode_start: float | None = None
        self._ramp: StandRamp | None = None
        self._keys: frozenset[str] = frozenset()
        self.last_tilt = 0.0

    @property
    def velocity(self) -> np.ndarray:
        """The velocity command (vx, vy, yaw rate) now in force."""
        return np.clip(self.base_velocity + self.stick_velocity, -self.max_velocity, self.max_velocity)

    def damp(self, now: float, reason: str) -> None:
        """Latch damping mode (no way back within this run)."""
        if self.mode is not Mode.DAMPING:
            self._enter(Mode.DAMPING, now, reason)

    def _enter(self, mode: Mode, now: float, reason: str) -> None:
        self.mode, self.reason, self._mode_start = mode, reason, now
        self.events.append((now, mode.value, reason))

    def _step_epsilon(self, sign: int) -> None:
        """+1 / -1: epsilon by epsilon_step, or with a governor its target by TARGET_STEP_DB."""
        if self.governor is not None:
            self.governor.target_db += sign * TARGET_STEP_DB
        elif self.epsilon is not None:
            self.epsilon = self.contract.clamp_epsilon(self.epsilon + sign * self.cfg.epsilon_step)

    def on_key(self, key: str, now: float) -> None:
        """A key from the keyboard (see the module docstring)."""
        if key == " ":
            self.damp(now, "operator stop (space key)")
        elif key in KEY_STEPS:
            axis, step = KEY_STEPS[key]
            self.base_velocity[axis] = np.clip(self.base_velocity[axis] + step, -self.max_velocity[axis],
                                               self.max_velocity[axis])
        elif key == "x":
            self.base_velocity[:] = 0.0
        elif key in ("+", "="):
            self._step_epsilon(1)
        elif key == "-":
            self._step_epsilon(-1)

    def on_remote(self, remote, now: float) -> None:
        """The wireless remote's sticks (dead zone STICK_DEADZONE) and keys (pressed edges for the pad)."""
        sticks = np.array([remote.ly, -remote.lx, -remote.rx])
        self.stick_velocity = np.where(np.abs(sticks) < STICK_DEADZONE, 0.0, sticks) * self.max_velocity
        pressed = remote.keys - self._keys
        self._keys = remote.keys
        if {"L2", "B"} <= remote.keys:
            self.damp(now, "operator stop (remote L2+B)")
        if "up" in pressed:
            self._step_epsilon(1)
        if "down" in pressed:
            self._step_epsilon(-1)

    def _govern(self, now: float, level_db: float | None) -> np.ndarray:
        """The velocity command for the policy; with a governor, epsilon set and the speed possibly lowered."""
        velocity = self.velocity
        self.level_db = level_db
        if self.governor is not None:
            speed = float(np.hypot(velocity[0], velocity[1]))
            out = self.governor.update(now, level_db, speed)
            self.epsilon = self.contract.clamp_epsilon(out.epsilon)
            if speed > 0:
                velocity[:2] *= out.speed / speed
        self.commanded = velocity
        return velocity

    def tick(self, state: RobotState, now: float, level_db: float | None = None) -> JointCommand:
        """The command for this control period, given the newest state and, for a governor, the newest
        footstep level (dB(A); None: none yet)."""
        c, safety = self.contract, self.cfg.safety
        self.watchdog.feed(state.tick, state.received)
        self.on_remote(state.remote, now)
        gravity = projected_gravity(state.quat)
        self.last_tilt = tilt(gravity)
        if self.mode is not Mode.DAMPING:
            if self.watchdog.stale(now):
                self.damp(now, f"stale state: newest rt/lowstate is {self.watchdog.age(now) * 1e3:.0f} ms old "
                               f"(limit {safety.stale_s * 1e3:.0f} ms)")
            elif self.last_tilt > safety.max_tilt:
                self.damp(now, f"fall: trunk tilt {self.last_tilt:.2f} rad exceeds {safety.max_tilt:.2f} rad")
        if self.mode is Mode.DAMPING:
            return JointCommand.damping(np.nan_to_num(state.q), safety.damping_kd)
        if self._mode_start is None:
            self._enter(Mode.RAMP, now, "start")
            self._ramp = StandRamp(state.q, c.default_joint_pos, safety.ramp_s)
        elapsed = now - self._mode_start
        if self.mode is Mode.RAMP:
            targets = self._ramp(elapsed)
            if self._ramp.done(elapsed):
                self._enter(Mode.STAND, now, "ramp done")
        elif self.mode is Mode.STAND:
            targets = c.default_joint_pos
            if elapsed >= safety.stand_s:
                self._enter(Mode.POLICY, now, "standing")
                self.policy.reset()
                self.rate.reset(c.default_joint_pos)
        else:
            measured = Measured(state.q, state.dq, state.gyro, gravity)
            try:
                velocity = self._govern(now, level_db)
                targets = self.rate(self.policy.step(elapsed, measured, c.command(*velocity), self.epsilon))
            except PolicyOutputError as exc:
                self.damp(now, str(exc))
                return JointCommand.damping(np.nan_to_num(state.q), safety.damping_kd)
            if self.rate.saturated_for >= safety.saturated_s:
                self.damp(now, f"fault: the policy's joint targets were held at the rate limit "
                               f"{safety.max_target_rate:g} rad/s for {self.rate.saturated_for:.2f} s")
                return JointCommand.damping(np.nan_to_num(state.q), safety.damping_kd)
        targets = clamp_targets(targets, state.q, state.dq, c.kp, c.kd, c.joint_limits, c.torque_limits, safety)
        return JointCommand.pd(targets, c.kp, c.kd)


class DdsLink:
    """The robot's DDS interface: rt/lowstate, rt/lowcmd and the sport / motion-switcher services."""

    def __init__(self, domain_id: int, interface: str, joint_names) -> None:
        from cyclonedds.pub import DataWriter
        from cyclonedds.qos import Policy, Qos
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic
        from cyclonedds.util import duration

        from quietpaw.deploy import go2_msgs as msgs

        self.msgs = msgs
        self.domain, self.participant = msgs.open_participant(domain_id, interface)
        dp = self.participant
        # Only the newest sample matters both ways. Best-effort reading matches any writer; a
        # reliable writer serves best-effort and reliable readers alike.
        newest = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1))
        offered = Qos(Policy.Reliability.Reliable(duration(milliseconds=5)), Policy.History.KeepLast(1))
        self.state_reader = DataReader(dp, Topic(dp, msgs.LOWSTATE_TOPIC, msgs.LowState_), qos=newest)
        self.cmd_writer = DataWriter(dp, Topic(dp, msgs.LOWCMD_TOPIC, msgs.LowCmd_), qos=offered)
        self.slots = [MOTOR_JOINTS.index(n) for n in joint_names]  # action index -> motor slot, by name
        self._rpc: dict[str, tuple] = {}
        self._request_id = time.monotonic_ns()
        self.latest: RobotState | None = None
        self.sent = 0
        self.bad_crc = 0  # rt/lowstate samples dropped for a wrong CRC
        self.bad_crc_run = 0  # of them in a row, up to the newest sample

    def poll_state(self) -> RobotState | None:
        """The newest intact state (taking any that arrived since the last call); a sample whose CRC is
        wrong is dropped and counted (`bad_crc`, `bad_crc_run`)."""
        samples = []
        for s in self.state_reader.take(N=16):
            if not isinstance(s, self.msgs.LowState_):
                continue
            if self.msgs.low_state_crc(s) != s.crc:
                self.bad_crc += 1
                self.bad_crc_run += 1
                continue
            self.bad_crc_run = 0
            samples.append(s)
        if samples:
            s, slots = samples[-1], self.slots
            motors = [s.motor_state[k] for k in slots]
            self.latest = RobotState(np.array([m.q for m in motors], dtype=np.float64),
                                     np.array([m.dq for m in motors], dtype=np.float64),
                                     np.array(s.imu_state.quaternion, dtype=np.float64),
                                     np.array(s.imu_state.gyroscope, dtype=np.float64),
                                     self.msgs.Remote.decode(s.wireless_remote), int(s.tick), time.monotonic())
        return self.latest

    def wait_state(self, timeout: float) -> RobotState:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.poll_state() is not None:
                return self.latest
            time.sleep(0.005)
        raise BridgeError(f"no {self.msgs.LOWSTATE_TOPIC} within {timeout:g} s: is the robot on, and is this the "
                          f"network interface and DDS domain that face it?")

    def send(self, cmd: JointCommand) -> None:
        """One rt/lowcmd with the CRC; refuses a non-finite command."""
        m = self.msgs
        values = np.stack([cmd.q, cmd.dq, cmd.kp, cmd.kd, cmd.tau])
        if not np.isfinite(values).all():
            raise ContractError(f"refusing to send a non-finite command {values.tolist()}")
        msg = m.LowCmd_()
        for motor in msg.motor_cmd:
            motor.mode, motor.q, motor.dq = m.MODE_SERVO, m.POS_STOP, m.VEL_STOP
        for i, slot in enumerate(self.slots):
            motor = msg.motor_cmd[slot]
            motor.q, motor.dq, motor.kp, motor.kd, motor.tau = (float(v) for v in values[:, i])
        msg.crc = m.low_cmd_crc(msg)
        self.cmd_writer.write(msg)
        self.sent += 1

    def call(self, service: str, api_id: int, timeout: float, parameter: dict | None = None) -> tuple[int, str]:
        """One request/response of the SDK's RPC on rt/api/<service>/...: (status code, data)."""
        from cyclonedds.pub import DataWriter
        from cyclonedds.qos import Policy, Qos
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic
        from cyclonedds.util import duration

        m, dp = self.msgs, self.participant
        if service not in self._rpc:
            qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(10))
            self._rpc[service] = (DataWriter(dp, Topic(dp, f"rt/api/{service}/request", m.Request_), qos=qos),
                                  DataReader(dp, Topic(dp, f"rt/api/{service}/response", m.Response_), qos=qos))
        writer, reader = self._rpc[service]
        end = time.monotonic() + timeout
        while writer.get_publication_matched_status().current_count == 0 or \
                reader.get_subscription_matched_status().current_count == 0:
            if time.monotonic() > end:
                raise BridgeError(f"the robot's {service} service does not answer on rt/api/{service} "
                                  f"(no match within {timeout:g} s)")
            time.sleep(0.01)
        self._request_id += 1
        request = m.request(api_id, self._request_id, parameter)
        end, next_write = time.monotonic() + timeout, 0.0
        while (now := time.monotonic()) < end:
            # Our reader matching the service's response writer does not mean its writer has matched us yet
            # (discovery is per side): an answer written before then is lost, so the request goes again, with
            # the same id (CheckMode, StandDown and ReleaseMode are idempotent), until one is answered.
            if now >= next_write:
                writer.write(request)
                next_write = now + RPC_RESEND_S
            for r in reader.take(N=16):
                if isinstance(r, m.Response_) and r.header.identity.id == self._request_id:
                    return int(r.header.status.code), r.data
            time.sleep(0.005)
        raise BridgeError(f"no answer from the robot's {service} service to api {api_id} within {timeout:g} s")

    def release_sport_mode(self, stand_down_s: float, timeout: float) -> None:
        """Lie down under sport mode, then release it (the SDK's motion switcher), and check."""
        m = self.msgs

        def mode_name() -> str:
            code, data = self.call("motion_switcher", m.API_CHECK_MODE, timeout)
            if code != 0:
                raise BridgeError(f"motion_switcher CheckMode failed with code {code}")
            return json.loads(data or "{}").get("name", "")

        if not mode_name():
            return
        self.call("sport", m.API_STAND_DOWN, timeout)
        time.sleep(stand_down_s)
        code, _ = self.call("motion_switcher", m.API_RELEASE_MODE, timeout)
        end = time.monotonic() + timeout
        while (name := mode_name()):
            if time.monotonic() > end:
                raise BridgeError(f"sport mode {name!r} is still active after ReleaseMode (code {code})")
            time.sleep(0.1)

    def close(self) -> None:
        self._rpc.clear()
        self.state_reader = self.cmd_writer = self.participant = self.domain = None


class KeyboardReader:
    """Keys from a terminal on stdin, without Enter, collected by a background thread."""

    def __init__(self) -> None:
        self.keys: queue.Queue[str] = queue.Queue()
        self._saved = None
        if not sys.stdin.isatty():
            return
        import termios
        import tty

        fd = sys.stdin.fileno()
        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        threading.Thread(target=self._read, args=(fd,), daemon=True).start()

    def _read(self, fd: int) -> None:
        while True:
            ch = os.read(fd, 1).decode(errors="ignore")
            if not ch:
                return
            self.keys.put(ch)

    def pending(self) -> list[str]:
        out = []
        while not self.keys.empty():
            out.append(self.keys.get_nowait())
        return out

    def close(self) -> None:
        if self._saved is not None:
            import termios

            termios.tcsetattr(sys.stdin.fileno(), termios.TCSADRAIN, self._saved)
            self._saved = None


LOG_COLUMNS = ("t", "mode", "epsilon", "vx_cmd", "vy_cmd", "yaw_rate_cmd", "tilt", "state_age_ms", "vx_request",
               "level_db", "target_db", "unreachable")


@dataclass
class DeployResult:
    events: list[tuple[float, str, str]]  # (time since loop start s, mode entered, why)
    commands_sent: int
    final_reason: str
    log: list[tuple]
    governor_events: list[tuple[float, str]] = field(default_factory=list)  # (time since loop start s, what)

    def write_log(self, path: str | os.PathLike) -> None:
        save_csv(path, LOG_COLUMNS, self.log)

    def columns(self) -> dict[str, np.ndarray]:
        """The numeric log columns as arrays (NaN where a row has no value), for `governor_plot`."""
        numeric = [i for i, name in enumerate(LOG_COLUMNS) if name != "mode"]
        return {LOG_COLUMNS[i]: np.array([float(row[i]) if row[i] != "" else np.nan for row in self.log])
                for i in numeric}


def _log_row(controller: Go2Controller, t: float, now: float) -> tuple[str, ...]:
    """One LOG_COLUMNS row; the commanded velocity is the governed one while the policy runs."""
    v = controller.commanded if controller.mode is Mode.POLICY else controller.velocity
    number = lambda x, fmt=".3f": "" if x is None else format(x, fmt)  # noqa: E731
    governor = controller.governor
    return (f"{t:.3f}", controller.mode.value, number(controller.epsilon), *(f"{x:.3f}" for x in v),
            f"{controller.last_tilt:.3f}", f"{controller.watchdog.age(now) * 1e3:.1f}",
            f"{controller.velocity[0]:.3f}", number(controller.level_db, ".2f"),
            number(None if governor is None else governor.target_db, ".2f"),
            "" if governor is None else str(int(governor.unreachable)))


def _send_damping(link: DdsLink, controller: Go2Controller, seconds: float, dt: float) -> None:
    """Damping commands for `seconds`; a further Ctrl-C does not cut them short."""
    end = time.monotonic() + seconds
    while True:
        try:
            link.send(JointCommand.damping(np.nan_to_num(link.poll_state().q), controller.cfg.safety.damping_kd))
            if time.monotonic() >= end:
                return
            time.sleep(dt)
        except KeyboardInterrupt:
            continue


def run_deploy(directory: str | os.PathLike, cfg: BridgeConfig, keyboard: bool = True,
               mic: LiveMic | None = None) -> DeployResult:
    """Check the exported policy and the inputs, then run it on the robot until cfg.duration_s,
    a fault or Ctrl-C; the robot is left in damping in every case. `mic`: the level source of
    cfg.governor (needed with one), or only logged without; it is started (the background measured)
    before DDS opens, and closed at the end."""
    try:
        policy = load_exported(directory)
        controller = Go2Controller(policy, cfg)  # validates epsilon and the observation before DDS opens
        _preflight(policy, controller, cfg)
        if cfg.governor is not None and mic is None:
            raise ConfigError("a dB target needs a live microphone (--mic)")
        if mic is not None:
            background = mic.start()
            heard = "digital silence" if background is None else f"{background:.1f} dB(A)"
            print(f"{mic.source.source}: background {heard} over {mic.cfg.background_s:g} s", flush=True)
        if threading.current_thread() is threading.main_thread():
            # Ctrl-C must reach the control loop: a shell that starts a program in the background
            # (nohup, `&` without job control) hands it SIGINT ignored, and Python keeps it so.
            signal.signal(signal.SIGINT, signal.default_int_handler)
        return _control(policy, controller, cfg, keyboard, mic)
    finally:
        if mic is not None:
            mic.close()


def _preflight(policy: ExportedPolicy, controller: Go2Controller, cfg: BridgeConfig) -> None:
    """The pre-flight (`quietpaw.deploy.preflight`) with the start command and epsilon; ContractError if the
    policy fails it. Skipped only when cfg.preflight is off, and then said loudly."""
    from quietpaw.deploy.preflight import PREFLIGHT_S, check_preflight, run_preflight

    if not cfg.preflight:
        print(f"WARNING: pre-flight SKIPPED (--skip-preflight): {policy.directory} has not been run in simulation "
              f"before the robot; a policy that falls within {PREFLIGHT_S:g} s, leaves its action clip or moves its "
              f"joint targets faster than {cfg.safety.max_target_rate:g} rad/s goes to the motors (the bridge's "
              f"rate limit and faults still apply)", file=sys.stderr, flush=True)
        return
    result = run_preflight(policy, tuple(controller.velocity), controller.epsilon)
    check_preflight(result, policy, cfg.safety.max_target_rate)
    print(f"pre-flight: {result.summary()}", flush=True)


def _control(policy: ExportedPolicy, controller: Go2Controller, cfg: BridgeConfig, keyboard: bool,
             mic: LiveMic | None) -> DeployResult:
    """DDS opened, sport mode released, the control loop, damping at the end (see run_deploy)."""
    dt = policy.contract.control_dt
    link = DdsLink(cfg.domain_id, cfg.interface, policy.contract.joint_names)
    keys = None
    log: list[tuple] = []
    heard_policy = False  # the microphone's window restarts when the policy takes over
    reported = 0  # governor events printed
    try:
        link.wait_state(cfg.state_timeout_s)
        link.release_sport_mode(cfg.stand_down_s, cfg.rpc_timeout_s)
        keys = KeyboardReader() if keyboard else None
        start = next_tick = time.monotonic()
        try:
            while True:
                state = link.poll_state()
                now = time.monotonic()  # after the state arrived: its age is never negative
                for key in keys.pending() if keys else ():
                    controller.on_key(key, now)
                if link.bad_crc_run >= BAD_CRC_RUN:
                    controller.damp(now, f"corrupt state: {link.bad_crc_run} rt/lowstate samples in a row failed "
                                         f"their CRC ({link.bad_crc} in all)")
                level = None
                if mic is not None and controller.mode is Mode.POLICY:
                    if not heard_policy:
                        mic.restart(now)
                        heard_policy = True
                    level = mic.level_db(now)
                link.send(controller.tick(state, now, level))
                log.append(_log_row(controller, now - start, now))
                if controller.governor is not None and len(controller.governor.events) > reported:
                    for t, what in controller.governor.events[reported:]:  # the operator hears it at once
                        print(f"{t - start:8.2f} s  governor: {what}", flush=True)
                    reported = len(controller.governor.events)
                if controller.mode is Mode.DAMPING and controller.reason.startswith(("stale", "corrupt")):
                    break
                if cfg.duration_s is not None and now - start >= cfg.duration_s:
                    controller.damp(now, "end of run")
                    break
                next_tick += dt
                delay = next_tick - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_tick = time.monotonic()
        except KeyboardInterrupt:
            controller.damp(time.monotonic(), "operator interrupt (Ctrl-C)")
        except BaseException as exc:
            controller.damp(time.monotonic(), f"error: {exc}")
            _send_damping(link, controller, cfg.safety.exit_damping_s, dt)
            raise
        _send_damping(link, controller, cfg.safety.exit_damping_s, dt)
        events = [(t - start, mode, why) for t, mode, why in controller.events]
        spoken = [] if controller.governor is None else [(t - start, what) for t, what in controller.governor.events]
        if link.bad_crc:
            print(f"{link.bad_crc} rt/lowstate samples dropped for a wrong CRC", flush=True)
        return DeployResult(events, link.sent, controller.reason, log, spoken)
    finally:
        if keys is not None:
            keys.close()
        link.close()
