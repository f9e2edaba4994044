"""The noise governor: epsilon set in closed loop so that the measured footstep level stays at or under a
target in dB(A), at the fastest speed the target allows (SPEC Sec. 2, 5; the paper leaves noise
steering by a person as future work). Independent of where the level comes from
(`quietpaw.audio.level_source`).

Epsilon is linear in dB (SPEC Sec. 2), so the law works on levels and reaches epsilon through a
floor calibration L(eps, v) (`quietpaw.deploy.level_model`), which also gives the feed-forward.
Every control period, with L_k the sliding-window level, L* the target and v the operator's speed:

    e_k   = clip(L_k - L*, -max_error_db, +max_error_db)        dB (no level yet: e_k = 0)
    I_k   = I_{k-1} + ki e_k dt                                 dB: what the calibration gets wrong
    y_k   = L* - kp e_k - I_k                                   dB: the level to plan for
    eps_k = eps_lo + (y_k - L(eps_lo, v)) / (dL/d eps)(v)       clipped to the policy's range, rate limited

Dividing by the calibrated slope makes kp and ki plain numbers (dB per dB): the loop behaves the same
for a policy with a 3 dB knob and one with a 20 dB knob. When y_k lies below L(eps_lo, v), the
target is out of reach at the operator's speed: without `allow_slowdown` epsilon stays at its
lower end; with it, the speed becomes v' = L(eps_k, .)^-1(y_k) (whatever epsilon could not take,
its rate limit included), no lower than `min_speed`. The governor only ever lowers the operator's
speed, at once, and gives speed back at `speed_rate`; epsilon rises again only once the full
speed is back (the fastest speed first).

Anti-windup (conditional integration): the integrator holds whenever the output could not do what
y_k asked (epsilon at an end of its range, the speed at `min_speed`, either rate limited) and the
error pushes further that way; so a long spell at epsilon 0 or 1 leaves nothing to unwind.

Unreachable: with the output at its lower limit and the level above L* + band_db for
`unreachable_s`, the governor reports the target unreachable (an event naming the level and the
speed), and reports again once the level is at or under L*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from quietpaw.config import ConfigError
from quietpaw.deploy.contract import PolicyContract
from quietpaw.deploy.level_model import LevelModel
from quietpaw.task.cost import CostConfig
from quietpaw.validate import at_least, in_range, positive, require

PRIOR_SPEED_SLOPE_DB = 29.0  # dB per decade: E_bar ~ v^2.9 measured for the first CNCP policy (SPEC Sec. 2)


@dataclass(frozen=True)
class GovernorConfig:
    """The governor's set-point and law (module docstring)."""

    target_db: float  # L*: the footstep level to stay at or under, dB(A) at the microphone
    allow_slowdown: bool = False  # lower the speed when epsilon's lower end is too loud
    kp: float = 0.3  # proportional gain, dB planned per dB of error (for level windows of 0.5 to 2 s)
    ki: float = 0.5  # integral gain, dB planned per dB of error per second (1/s)
    eps_rate: float = 1.0  # epsilon changes by at most this per second (1/s)
    speed_rate: float = 0.5  # a lowered speed is given back at most this fast, m/s per s
    min_speed: float = 0.2  # the governor never slows the robot below this, m/s
    max_error_db: float = 6.0  # |e_k| is clipped to this, dB (silence reads -inf)
    band_db: float = 1.5  # above L* + band_db at the lower limit counts as unreachable, dB
    unreachable_s: float = 1.0  # ... for this long, s

    def __post_init__(self) -> None:
        in_range("dB target", self.target_db, 0.0, 150.0, "a level in (0, 150) dB(A)", open_lo=True, open_hi=True)
        at_least("GovernorConfig.kp", self.kp, 0.0)
        for name in ("ki", "eps_rate", "speed_rate", "min_speed", "max_error_db", "band_db", "unreachable_s"):
            positive(f"GovernorConfig.{name}", getattr(self, name))


@dataclass
class GovernorOutput:
    epsilon: float  # for the policy
    speed: float  # m/s: the linear speed to command, at most the operator's
    error_db: float | None  # e_k, None without a level
    unreachable: bool  # the target is reported unreachable now


@dataclass
class Governor:
    """The law of the module docstring; `update` once per control period."""

    cfg: GovernorConfig
    model: LevelModel
    epsilon_range: tuple[float, float] = (0.0, 1.0)
    target_db: float = field(init=False)  # L*, changeable while running (operator keys)
    integral: float = field(init=False, default=0.0)  # I_k, dB
    events: list[tuple[float, str]] = field(init=False, default_factory=list)  # (t s, what happened)
    _epsilon: float | None = field(init=False, default=None)
    _cap: float = field(init=False, default=math.inf)
    _t: float | None = field(init=False, default=None)
    _over_since: float | None = field(init=False, default=None)
    unreachable: bool = field(init=False, default=False)

    def __post_init__(self) -> None:
        lo, hi = self.epsilon_range
        require(0 <= lo < hi <= 1, "the governor's epsilon range", self.epsilon_range,
                "(low, high) within [0, 1] with low < high")
        self.target_db = self.cfg.target_db

    def update(self, t: float, level_db: float | None, speed: float) -> GovernorOutput:
        """The output for time `t` (s), the sliding-window level (dB(A); -inf silent; None: none yet) and the
        operator's linear speed (m/s)."""
        cfg, model = self.cfg, self.model
        lo, hi = self.epsilon_range
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        speed = abs(speed)
        error = None if level_db is None else min(max(level_db - self.target_db, -cfg.max_error_db),
                                                   cfg.max_error_db)
        e = 0.0 if error is None else error
        integral = self.integral + cfg.ki * e * dt
        planned = self.target_db - cfg.kp * e - integral
        want_eps = min(max(lo + (planned - model.level(lo, speed)) / model.eps_slope(speed), lo), hi)
        previous = want_eps if self._epsilon is None else self._epsilon
        step = cfg.eps_rate * dt
        self._epsilon = previous + min(max(want_eps - previous, -step), step)
        want_cap = math.inf  # the speed that makes the planned level at this epsilon, if the operator's is too fast
        if cfg.allow_slowdown and model.level(self._epsilon, speed) > planned + 1e-9:
            want_cap = max(cfg.min_speed, model.speed_for(planned, self._epsilon))
        self._cap = want_cap if want_cap <= self._cap else min(want_cap, self._cap + cfg.speed_rate * dt)
        out_speed = min(speed, self._cap)
        applied = model.level(self._epsilon, out_speed)
        if not ((e > 0 and applied > planned + 1e-9) or (e < 0 and applied < planned - 1e-9)):
            self.integral = integral  # else: held, the output could not follow (anti-windup)
        self._track_reachability(t, level_db, error, out_speed)
        return GovernorOutput(self._epsilon, out_speed, error, self.unreachable)

    def _track_reachability(self, t: float, level_db: float | None, error: float | None, speed: float) -> None:
        cfg = self.cfg
        at_limit = self._epsilon <= self.epsilon_range[0] + 1e-9 and (
            not cfg.allow_slowdown or speed <= cfg.min_speed + 1e-9)
        over = error is not None and error > cfg.band_db and at_limit
        if not over:
            self._over_since = None
        elif self._over_since is None:
            self._over_since = t
        level = f"{level_db:.1f}" if level_db is not None else "no level"
        if not self.unreachable and over and t - self._over_since >= cfg.unreachable_s:
            self.unreachable = True
            limit = "at epsilon {:g}".format(self.epsilon_range[0]) + (
                f" and {cfg.min_speed:g} m/s" if cfg.allow_slowdown else f" at {speed:.2f} m/s")
            hint = "" if cfg.allow_slowdown else " (allow the governor to slow down with --allow-slowdown)"
            self.events.append((t, f"target {self.target_db:.1f} dB(A) unreachable: {level} dB(A) {limit}{hint}"))
        elif self.unreachable and error is not None and error <= 0:
            self.unreachable = False
            self.events.append((t, f"target {self.target_db:.1f} dB(A) met again: {level} dB(A)"))


def prior_model(target_db: float, span_db: float) -> LevelModel:
    """The floor model without a calibration: the knob `span_db` dB wide (the policy's design span dL), the
    target met at epsilon 0.5 and 1 m/s, PRIOR_SPEED_SLOPE_DB per decade. Stable when the real knob is
    narrower (the loop is slower by their ratio), the feed-forward only a guess."""
    return LevelModel(a=target_db - 0.5 * span_db, b=span_db, c=PRIOR_SPEED_SLOPE_DB, d=0.0, speed_range=(0.5, 1.5),
                      samples=(), rms_residual_db=0.0, surface="uncalibrated",
                      source=f"prior: {span_db:g} dB knob, {PRIOR_SPEED_SLOPE_DB:g} dB per decade of speed")


def governor_for(cfg: GovernorConfig, floor: LevelModel | None, contract: PolicyContract) -> Governor:
    """A governor for a policy: its epsilon range, `floor` or else the prior of its design span dL."""
    if contract.epsilon_range is None:
        raise ConfigError("a dB target needs a noise-conditioned policy; this one has no epsilon input")
    model = floor or prior_model(cfg.target_db, CostConfig(**contract.noise_cost).delta_l_db)
    return Governor(cfg, model, tuple(contract.epsilon_range))
