"""`calibrate-surface` in simulation: a short sweep of an epsilon grid at a few speeds through sim-to-sim,
heard by the simulated microphone on one floor, fitted to the governor's floor model
(`quietpaw.deploy.level_model`; SPEC Sec. 2, 5).

Each grid point is one sim-to-sim run at a fixed epsilon and forward speed; its level is the mean,
in dB, of the microphone's sliding-window level after the settling time: the quantity the governor
holds at its target, measured by the same level source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from quietpaw.config import ConfigError
from quietpaw.deploy.contract import ExportedPolicy
from quietpaw.deploy.level_model import LevelModel, fit_level_model
from quietpaw.deploy.sim2sim import CSV_COLUMNS, Sim2Sim, Sim2SimConfig
from quietpaw.task.commands import COMMAND_LIMITS
from quietpaw.validate import at_least, in_range


@dataclass(frozen=True)
class SweepConfig:
    """The grid and each point's run (the sim-to-sim options of `base`: scene, physics step, surface, window)."""

    epsilons: tuple[float, ...] = (0.0, 0.5, 1.0)
    speeds: tuple[float, ...] = (0.5, 1.0, 1.5)  # forward speed commands, m/s
    measure_s: float = 5.0  # level averaged over this long per point, after the settling, s
    base: Sim2SimConfig = field(default_factory=lambda: Sim2SimConfig(duration_s=8.0, settle_s=2.0))

    def __post_init__(self) -> None:
        if len(set(self.epsilons)) < 2 or len(set(self.speeds)) < 2:
            raise ConfigError(f"a floor sweep needs at least two epsilons and two speeds, got epsilons "
                              f"{list(self.epsilons)} and speeds {list(self.speeds)}")
        for v in self.speeds:
            limit = COMMAND_LIMITS["vx"]
            in_range("sweep speed", v, 0.0, limit, f"a forward speed in (0, {limit:g}] m/s", open_lo=True,
                     unit="m/s")
        at_least("measure_s", self.measure_s, 1.0, "at least 1 s per grid point")


def sweep_samples(policy: ExportedPolicy, cfg: SweepConfig, progress=None) -> list[tuple[float, float, float]]:
    """(epsilon, speed, level dB(A)) per grid point; `progress(sample)` after each. A fall is an error."""
    col = CSV_COLUMNS.index("level_db")
    base = cfg.base
    start = base.settle_s + base.db_window_s  # the first whole window
    out = []
    for v in cfg.speeds:
        for eps in cfg.epsilons:
            result = Sim2Sim(policy, replace(base, duration_s=start + cfg.measure_s, vx=v, epsilon=eps)).run()
            if result.fell:
                raise ConfigError(f"the policy fell at epsilon {eps:g}, {v:g} m/s during the floor sweep; sweep "
                                  f"speeds it walks at")
            levels = np.array([row[col] for row in result.rows if row[0] >= start - 1e-9])
            sample = (float(eps), float(v), float(np.mean(levels)))
            if not math.isfinite(sample[2]):
                raise ConfigError(f"the policy made no sound at epsilon {eps:g}, {v:g} m/s: it does not walk there")
            out.append(sample)
            if progress is not None:
                progress(sample)
    return out


def calibrate_surface(policy: ExportedPolicy, cfg: SweepConfig, progress=None) -> LevelModel:
    """The sweep, fitted; `surface` and `source` say what it was taken on."""
    samples = sweep_samples(policy, cfg, progress)
    base = cfg.base
    source = (f"sim2sim of {policy.directory.name} on {base.scene} scene, dt {base.physics_dt:g} s, simulated "
              f"microphone, {base.db_window_s:g} s window, {cfg.measure_s:g} s per point")
    return fit_level_model(samples, base.surface, source)
