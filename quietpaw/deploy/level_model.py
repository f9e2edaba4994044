"""Per-floor calibration of the noise governor (SPEC Sec. 2: epsilon is linear in dB): the footstep level
a policy makes on one floor as a function of epsilon and speed, fitted to a short sweep.

    L(eps, v) = a + b eps + c x + d eps x,    x = log10(v / 1 m/s)

dB(A) at the microphone: linear in epsilon (the acoustic cost's normalization is a level, so the
knob moves the level by a fixed number of dB per unit epsilon at a given speed), and linear in
log speed (the step energy grows as a power of speed, about v^3 as measured, SPEC Sec. 2); the
cross term lets the knob's width change with speed. The fit is monotone by construction: least
squares subject to dL/d eps >= MIN_EPS_SLOPE_DB at the slowest and fastest calibrated speeds
and dL/dx >= MIN_SPEED_SLOPE_DB at epsilon 0 and 1 (both derivatives are linear, so holding
at the ends is holding everywhere between). Outside the calibrated speeds the model extrapolates
in log speed, its epsilon slope held at the nearer end's value.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from quietpaw.config import ConfigError, from_dict, load_json, save_json

MIN_EPS_SLOPE_DB = 0.1  # dB per unit epsilon: the least knob a fit may have (the governor divides by it)
MIN_SPEED_SLOPE_DB = 1.0  # dB per decade of speed: the least rise with speed a fit may have
MODEL_FORMAT = "quietpaw-floor-calibration/1"


@dataclass(frozen=True)
class LevelModel:
    """A floor's fitted level L(eps, v), dB(A) (module docstring), with what it was fitted to."""

    a: float  # level at epsilon 0 and 1 m/s, dB(A)
    b: float  # knob at 1 m/s: dB per unit epsilon
    c: float  # rise with speed at epsilon 0: dB per decade
    d: float  # change of the knob per decade of speed, dB
    speed_range: tuple[float, float]  # slowest and fastest calibrated speeds, m/s
    samples: tuple[tuple[float, float, float], ...]  # (epsilon, speed m/s, level dB(A)) fitted
    rms_residual_db: float  # root mean square of level - fit over the samples, dB
    surface: str  # the floor, as the user named it
    source: str  # how the samples were taken (policy, level source)
    format: str = MODEL_FORMAT

    def __post_init__(self) -> None:
        if self.format != MODEL_FORMAT:
            raise ConfigError(f"floor calibration format {self.format!r}, expected {MODEL_FORMAT!r}")
        values = (self.a, self.b, self.c, self.d, *self.speed_range)
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"floor calibration: non-finite coefficients {values}")
        lo, hi = self.speed_range
        if not 0 < lo < hi:
            raise ConfigError(f"floor calibration speed_range {self.speed_range}: expected 0 < slowest < fastest m/s")
        if min(self.eps_slope(lo), self.eps_slope(hi)) < MIN_EPS_SLOPE_DB * (1 - 1e-6) or \
                min(self.c, self.c + self.d) < MIN_SPEED_SLOPE_DB * (1 - 1e-6):
            raise ConfigError("floor calibration: the level must rise with epsilon and with speed over the "
                              "calibrated speeds; refit it with `quietpaw calibrate-surface`")

    def _x(self, speed: float) -> float:
        return math.log10(max(speed, 1e-3))

    def eps_slope(self, speed: float) -> float:
        """dL/d epsilon at `speed` (m/s), dB per unit epsilon, the speed clamped into the calibrated range."""
        lo, hi = self.speed_range
        return self.b + self.d * self._x(min(max(speed, lo), hi))

    def level(self, epsilon: float, speed: float) -> float:
        """L(epsilon, speed), dB(A)."""
        return self.a + self.c * self._x(speed) + epsilon * self.eps_slope(speed)

    def speed_for(self, level_db: float, epsilon: float = 0.0) -> float:
        """The speed (m/s) at which `epsilon` makes `level_db`: the inverse of L(epsilon, .), epsilon in [0, 1]."""
        x_lo, x_hi = (self._x(v) for v in self.speed_range)
        x = (level_db - self.a - epsilon * self.b) / (self.c + epsilon * self.d)
        if not x_lo <= x <= x_hi:  # outside: the epsilon slope is held at the nearer end's
            x = (level_db - self.a - epsilon * (self.b + self.d * (x_lo if x < x_lo else x_hi))) / self.c
        return 10.0 ** x

    def save(self, path: str | os.PathLike) -> None:
        save_json(path, self)

    @classmethod
    def load(cls, path: str | os.PathLike) -> LevelModel:
        """Read a file `quietpaw calibrate-surface` wrote; one-line errors for a missing or malformed one."""
        try:
            data = load_json(path)
        except FileNotFoundError:
            raise FileNotFoundError(f"floor calibration {path} does not exist (make it with quietpaw "
                                    f"calibrate-surface)") from None
        except ValueError as exc:  # json.JSONDecodeError is one
            raise ConfigError(f"floor calibration {path} is not JSON: {exc}") from None
        try:
            return from_dict(cls, data)
        except TypeError as exc:  # a missing field
            raise ConfigError(f"floor calibration {path}: {exc}") from None


def fit_level_model(samples, surface: str, source: str) -> LevelModel:
    """Fit L(eps, v) to (epsilon, speed m/s, level dB(A)) samples, monotone (module docstring). Needs at
    least two epsilons and two speeds, each speed > 0."""
    data = np.array([tuple(map(float, s)) for s in samples], dtype=np.float64).reshape(-1, 3)
    if not np.all(np.isfinite(data)):
        raise ConfigError("floor calibration: a sample is not finite (a level of -inf is a silent rollout)")
    eps, speed, level = data.T
    if len(np.unique(eps)) < 2 or len(np.unique(speed)) < 2 or np.any(speed <= 0):
        raise ConfigError(f"floor calibration needs at least two epsilons and two speeds > 0; got epsilons "
                          f"{sorted(set(eps.tolist()))} and speeds {sorted(set(speed.tolist()))} m/s")
    x = np.log10(speed)
    design = np.column_stack([np.ones_like(x), eps, x, eps * x])
    x_lo, x_hi = float(x.min()), float(x.max())
    # rows of g @ (a, b, c, d) >= floor: the epsilon slope at both ends, the speed slope at epsilon 0 and 1
    g = np.array([[0, 1, 0, x_lo], [0, 1, 0, x_hi], [0, 0, 1, 0], [0, 0, 1, 1]], dtype=np.float64)
    floor = np.array([MIN_EPS_SLOPE_DB, MIN_EPS_SLOPE_DB, MIN_SPEED_SLOPE_DB, MIN_SPEED_SLOPE_DB])
    coef, *_ = np.linalg.lstsq(design, level, rcond=None)
    if np.any(g @ coef < floor):
        res = optimize.minimize(lambda p: float(np.sum((design @ p - level) ** 2)), coef,
                                jac=lambda p: 2 * design.T @ (design @ p - level), method="SLSQP",
                                constraints=[{"type": "ineq", "fun": lambda p: g @ p - floor, "jac": lambda p: g}])
        coef = res.x
        coef[1] += max(0.0, float(np.max(floor[:2] - g[:2] @ coef)))  # rounding: the slopes' floors hold exactly
        coef[2] += max(0.0, float(np.max(floor[2:] - g[2:] @ coef)))
    rms = float(np.sqrt(np.mean((design @ coef - level) ** 2)))
    return LevelModel(*map(float, coef), speed_range=(float(speed.min()), float(speed.max())),
                      samples=tuple(map(tuple, data.tolist())), rms_residual_db=rms, surface=surface, source=source)
