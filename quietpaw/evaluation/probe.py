"""A fixed evaluation during training (paper Sec. IV-B protocol, small): what "best checkpoint" means.

The training distribution moves (the command curriculum widens the speed range, the gait
rewards decay), so a score taken from training rollouts favours easy stretches of the
curriculum. `probe` rolls the current policy out on a small fixed grid instead: the same
cells, the same initial states, deterministic actions, no randomization, every time.

For an epsilon-conditioned method the probe scores what the user is promised, the knob
(SPEC Sec. 9, "Checkpoints are chosen on the knob"):

    knob_mjx   = dB(A)(eps 1) - dB(A)(eps 0) at `knob_speed` on the training model
    knob_cone  = the same with every contact on the elliptic friction cone (scene.xml's, `sim.cone`)
    knob       = min(knob_mjx, knob_cone + cone_allowance_db)
    gates      = no fall in any cell (both cones); tracking error <= max_tracking_error in every
                 cell; at every speed dB(A) never rises by more than monotone_tol_db as epsilon falls
    miss       = max(0, worst cell's tracking error - max_tracking_error)     (m/s)
    score      = GATE_PENALTY * (gates failed) + TRACKING_MISS_DB * miss - knob   (best.pt minimizes it)

so a checkpoint that passes every gate beats one that does not, and among equals the wider knob
wins. The miss grades a failed tracking gate: without it, when no checkpoint of a run tracks within
the limit, a standing quiet end (about 1 m/s off, and silent) made the widest "knob" and was picked
(docs/experiments/2026-12-21-recipe-seed0.md). Unconditioned methods have no knob: their score is

    score = mean tracking error (m/s) + mean violation max(0, c_hat - eps) + fall rate

over the cells (saferl at its own epsilon; morl and ppo at none: no violation term). The runner
probes at every checkpoint (`quietpaw.learn.runner`) and keeps the history in probe.csv.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np

from quietpaw.evaluation.rollout_grid import GridConfig, RunPlan, rollout_grid, run_epsilons
from quietpaw.policy.config import ProbeConfig
from quietpaw.policy.load import LoadedPolicy

GATE_PENALTY = 100.0  # dB of knob a failed gate costs in the score: more than any knob is wide
TRACKING_MISS_DB = 40.0  # dB of knob per m/s the worst cell misses the tracking limit by: standing at 1 m/s costs 40
GATES = ("probe_gate_falls", "probe_gate_tracking", "probe_gate_monotone")


def _cells(policy: LoadedPolicy, cfg: ProbeConfig, physics_threads: int, epsilons, speeds, cone: str,
           audio: bool) -> list[dict]:
    grid = GridConfig(epsilons=epsilons, speeds=speeds, episodes=1, duration_s=cfg.duration_s,
                      settle_s=cfg.settle_s, audio=audio, seed=cfg.seed, physics_threads=physics_threads)
    env = policy.config.env.evaluation()
    env = dataclasses.replace(env, episode_length_s=cfg.duration_s, sim=dataclasses.replace(env.sim, cone=cone))
    plan = RunPlan("probe", Path("."), policy, run_epsilons(policy, grid, "probe"), grid.speeds, env)
    cells = rollout_grid(plan, grid)  # epsilon-major, then vx
    for cell, (eps, vx) in zip(cells, itertools.product(plan.epsilons, plan.speeds)):
        cell["epsilon"], cell["vx"] = eps, vx
    return cells


def _width(cells: list[dict], speed: float) -> float:
    """dB(A) at the largest epsilon minus dB(A) at the smallest, at `speed`."""
    at = sorted((c for c in cells if c["vx"] == speed), key=lambda c: c["epsilon"])
    return at[-1]["db_a"] - at[0]["db_a"]


def _monotone_rise(cells: list[dict]) -> float:
    """The largest rise of dB(A) as epsilon falls, over the speeds of `cells` (dB)."""
    worst = 0.0
    for v in {c["vx"] for c in cells}:
        at = sorted((c for c in cells if c["vx"] == v), key=lambda c: c["epsilon"])
        for i, low in enumerate(at):
            for high in at[i + 1:]:
                worst = max(worst, low["db_a"] - high["db_a"])
    return worst


def probe(policy: LoadedPolicy, cfg: ProbeConfig = ProbeConfig(), physics_threads: int = 2) -> dict[str, float]:
    """Roll `policy` out on the fixed grid (one episode per cell); its metrics and score."""
    policy = dataclasses.replace(policy, module=copy.deepcopy(policy.module).cpu().eval())  # the env's device
    conditioned = policy.method.conditioned
    cells = _cells(policy, cfg, physics_threads, cfg.epsilons if conditioned else None, cfg.speeds, "scene",
                   audio=conditioned)
    tracking = np.array([c["tracking_error"] for c in cells])
    falls = float(np.mean([c["fall_rate"] for c in cells]))
    violation = np.array([c["violation"] for c in cells])
    tracking_mean = float(np.nanmean(tracking)) if np.isfinite(tracking).any() else 1.0 + max(cfg.speeds)
    violation_mean = float(np.nanmean(violation)) if np.isfinite(violation).any() else 0.0
    out = {"probe_tracking_error": tracking_mean, "probe_violation": violation_mean, "probe_fall_rate": falls,
           "probe_cost": float(np.mean([c["cost"] for c in cells]))}
    if not conditioned:
        out["probe_score"] = tracking_mean + violation_mean + falls if math.isfinite(tracking_mean) else math.inf
        return out
    ends = tuple(sorted({min(cfg.epsilons), max(cfg.epsilons)}))  # one epsilon: a knob of width 0
    cone = _cells(policy, cfg, physics_threads, ends, (cfg.knob_speed,), "elliptic", audio=True)
    knob_mjx, knob_cone = _width(cells, cfg.knob_speed), _width(cone, cfg.knob_speed)
    knob = min(knob_mjx, knob_cone + cfg.cone_allowance_db)
    worst_tracking = float(np.nanmax(tracking)) if np.isfinite(tracking).all() else math.inf
    rise = _monotone_rise(cells)
    gates = {"probe_gate_falls": falls == 0.0 and all(c["fall_rate"] == 0.0 for c in cone),
             "probe_gate_tracking": worst_tracking <= cfg.max_tracking_error,
             "probe_gate_monotone": rise <= cfg.monotone_tol_db}
    failed = sum(not ok for ok in gates.values())
    miss = max(0.0, worst_tracking - cfg.max_tracking_error)
    knob_ok = math.isfinite(knob)
    quiet = next(c for c in cells if c["vx"] == cfg.knob_speed and c["epsilon"] == ends[0])
    out.update({"probe_knob_db": knob, "probe_knob_mjx_db": knob_mjx, "probe_knob_cone_db": knob_cone,
                "probe_quiet_db_a": quiet["db_a"], "probe_quiet_tracking_error": quiet["tracking_error"],
                "probe_worst_tracking_error": worst_tracking, "probe_monotone_rise_db": rise,
                **{name: float(ok) for name, ok in gates.items()},
                "probe_score": GATE_PENALTY * failed + TRACKING_MISS_DB * miss - knob if knob_ok else math.inf})
    return out
