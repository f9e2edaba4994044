"""The safety layer of the hardware deployment (paper Sec. IV-D; SPEC Sec. 5: "safety first"): a slow ramp
to the standing pose, joint-limit and torque clamps, a tilt/fall detector, a stale-state watchdog and
the damping command every fault ends in.

Pure numpy, no I/O: the Go2 bridge and the tests drive it. Joint arrays are in the policy's
action order. The robot's motor drivers compute tau = kp (q* - q) + kd (dq* - dq) + tau_ff; the
bridge sends dq* = tau_ff = 0, so bounding q* bounds the torque at the measured state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quietpaw.deploy.contract import KD_MAX
from quietpaw.validate import at_least, in_range, positive


@dataclass
class SafetyConfig:
    """Limits of the deploy loop.

    ramp_s: time to move from the measured pose to the standing pose (s).
    stand_s: time to hold the standing pose before the policy takes over (s).
    max_tilt: trunk lean from vertical that trips damping (rad); training ends episodes at 1.0.
    stale_s: age of the newest robot state beyond which the loop damps and stops (s).
    joint_margin: joint targets are kept this far inside the joint limits (rad).
    torque_fraction: commanded PD torque at the measured state is kept within this fraction of
        the motor torque limits.
    damping_kd: joint damping of damping mode (N m s / rad), no stiffness.
    exit_damping_s: how long damping is sent before the program exits (s).
    max_target_rate: joint targets of the policy move at most this fast (rad/s); faster ones are limited
        to it (`RateLimit`), and the pre-flight refuses a policy whose targets exceed it. The shipped
        policies reach 39 rad/s at most (full model, 3 s from standing, up to 2.25 m/s; docs/reliability.md);
        one with its joint observations swapped, 250.
    saturated_s: the policy's targets held at the rate limit this long without a break trip damping (s).
    """

    ramp_s: float = 3.0
    stand_s: float = 1.0
    max_tilt: float = 0.8
    stale_s: float = 0.1
    joint_margin: float = 0.05
    torque_fraction: float = 1.0
    damping_kd: float = 3.0
    exit_damping_s: float = 1.0
    max_target_rate: float = 60.0
    saturated_s: float = 0.2

    def __post_init__(self) -> None:
        for name in ("ramp_s", "stale_s", "saturated_s"):
            positive(f"safety.{name}", getattr(self, name), "a time > 0 s")
        for name in ("stand_s", "exit_damping_s"):
            at_least(f"safety.{name}", getattr(self, name), 0.0, "a time >= 0 s")
        at_least("safety.joint_margin", self.joint_margin, 0.0, "a margin >= 0 rad")
        positive("safety.max_target_rate", self.max_target_rate, "a rate > 0 rad/s")
        in_range("safety.torque_fraction", self.torque_fraction, 0.0, 1.0, open_lo=True)
        in_range("safety.damping_kd", self.damping_kd, 0.0, KD_MAX,
                 f"a gain in (0, {KD_MAX:g}] N m s/rad (the Go2 bound KD_MAX)", open_lo=True)
        in_range("safety.max_tilt", self.max_tilt, 0.0, math.pi / 2, "a lean in (0, pi/2) rad", open_lo=True,
                 open_hi=True)


@dataclass
class JointCommand:
    """What each motor is told (action order): target q (rad), dq (rad/s), kp, kd, feed-forward tau."""

    q: np.ndarray
    dq: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau: np.ndarray

    @staticmethod
    def pd(q: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> "JointCommand":
        q = np.asarray(q, dtype=np.float64)
        zeros = np.zeros_like(q)
        return JointCommand(q, zeros, np.asarray(kp, float), np.asarray(kd, float), zeros)

    @staticmethod
    def damping(q: np.ndarray, kd: float) -> "JointCommand":
        """No stiffness, only damping: the robot sinks down slowly instead of going limp."""
        q = np.asarray(q, dtype=np.float64)
        zeros = np.zeros_like(q)
        return JointCommand(q, zeros, zeros.copy(), np.full_like(q, float(kd)), zeros.copy())

    @property
    def is_damping(self) -> bool:
        return bool((self.kp == 0).all() and (self.kd > 0).all())


class StandRamp:
    """From the measured pose to the standing pose along a smoothstep in `duration` seconds."""

    def __init__(self, start: np.ndarray, target: np.ndarray, duration: float) -> None:
        self.start, self.target, self.duration = np.asarray(start, float), np.asarray(target, float), duration

    def __call__(self, elapsed: float) -> np.ndarray:
        s = min(max(elapsed / self.duration, 0.0), 1.0)
        s = s * s * (3 - 2 * s)
        return self.start + s * (self.target - self.start)

    def done(self, elapsed: float) -> bool:
        return elapsed >= self.duration


def clamp_targets(targets: np.ndarray, q: np.ndarray, dq: np.ndarray, kp: np.ndarray, kd: np.ndarray,
                  joint_limits: np.ndarray, torque_limits: np.ndarray, cfg: SafetyConfig) -> np.ndarray:
    """Targets such that the PD torque at the measured state, kp (q* - q) - kd dq, stays within
    torque_fraction of the torque limits, and always inside the joint limits less the margin (the
    joint limits win where both cannot hold: near a limit at speed)."""
    tau = cfg.torque_fraction * torque_limits
    t = np.clip(targets, q + (kd * dq - tau) / kp, q + (kd * dq + tau) / kp)
    return np.clip(t, *inner_limits(joint_limits, cfg.joint_margin))


def inner_limits(joint_limits: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the joint limits less `margin`, never crossed: a range narrower than twice the margin
    closes on its middle (np.clip with low > high would return high, outside the range)."""
    low, high = joint_limits[:, 0] + margin, joint_limits[:, 1] - margin
    middle = joint_limits.mean(axis=1)
    crossed = low > high
    return np.where(crossed, middle, low), np.where(crossed, middle, high)


class RateLimit:
    """Joint targets moved at most `max_rate` rad/s from the previous ones (`dt` s apart); `saturated_for`
    is how long (s) the targets have been limited on every tick in a row."""

    def __init__(self, max_rate: float, dt: float) -> None:
        self.step, self.dt = max_rate * dt, dt
        self.previous: np.ndarray | None = None
        self.saturated_for = 0.0

    def reset(self, targets: np.ndarray) -> None:
        """Start from `targets` (the standing pose the policy takes over from)."""
        self.previous, self.saturated_for = np.asarray(targets, dtype=np.float64).copy(), 0.0

    def __call__(self, targets: np.ndarray) -> np.ndarray:
        if self.previous is None:
            self.reset(targets)
            return self.previous.copy()
        limited = np.clip(targets, self.previous - self.step, self.previous + self.step)
        self.saturated_for = self.saturated_for + self.dt if (limited != targets).any() else 0.0
        self.previous = limited
        return limited


def tilt(gravity_b: np.ndarray) -> float:
    """Angle (rad) between the trunk's up axis and vertical, from the projected gravity."""
    return float(np.arccos(np.clip(-gravity_b[2] / max(np.linalg.norm(gravity_b), 1e-9), -1.0, 1.0)))


class Watchdog:
    """Trips when the newest state is older than `timeout` s or its tick stopped advancing. The age is
    the sample's: the time since the state in use (the newest tick) arrived, never the loop's timing."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self.last_tick: int | None = None
        self.last_fresh: float | None = None

    def feed(self, tick: int, received: float) -> None:
        """A state with robot `tick` was received at monotonic time `received`."""
        if tick != self.last_tick:
            self.last_tick, self.last_fresh = tick, received

    def stale(self, now: float) -> bool:
        return self.last_fresh is None or now - self.last_fresh > self.timeout

    def age(self, now: float) -> float:
        return math.inf if self.last_fresh is None else now - self.last_fresh
