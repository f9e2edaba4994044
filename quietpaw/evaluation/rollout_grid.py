"""Evaluation rollouts of paper Sec. IV-B, C: trained runs on the (epsilon, target vx) grid.

Every cell (epsilon, vx) of a run is rolled out `episodes` times, all cells at once in ONE
batched `Go2Env` of cells x episodes environments: deterministic actions (the Gaussian's
mean), domain randomization and observation noise off (`EnvConfig.evaluation()` of the run's
own environment), each environment holding its own forward-speed command and epsilon, and
each counted for exactly its first episode. Episode k of every cell, and of every run
evaluated with the same seed, starts from the same state: the reset state of a
one-environment `Go2Env` seeded with `episode_seed(seed, k)` (common random numbers: cells and
methods differ only by the policy). The results are `eval.csv`, one row per (run, epsilon,
vx) in the schema `quietpaw.evaluation.report` reads, and `summary.json`. Definitions of every
column: docs/evaluation.md, "Running the evaluation".
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from quietpaw.audio.synth import ContactLog, db_proxy, empty_log_arrays, get_surface, step_log_arrays
from quietpaw.config import ConfigError, save_csv, save_json, to_dict
from quietpaw.evaluation.report import CSV_NAME
from quietpaw.policy.load import RUN_CHECKPOINTS, LoadedPolicy, load_policy, run_checkpoint
from quietpaw.sim.engine import State
from quietpaw.sim.terrain import TerrainConfig, check_kind
from quietpaw.task.config import EnvConfig
from quietpaw.task.cost import CostConfig, measured_with
from quietpaw.task.commands import check_speeds
from quietpaw.task.env import Go2Env
from quietpaw.task.observations import layout_slices
from quietpaw.validate import at_least, integer, one_of, positive, positive_int, require

DEFAULT_EPSILONS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.6, 0.8, 1.0)  # SPEC §4
DEFAULT_SPEEDS = (0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25)  # SPEC §4, m/s
SUMMARY_NAME = "summary.json"
TOP_FRACTION = 0.1  # impact_force_top10: mean of this top fraction of in-contact substep forces
COLUMNS = (  # eval.csv, in this order
    "run", "method", "seed", "terrain", "epsilon", "cost_weight", "vx", "episodes", "cost", "cost_std", "cost_db",
    "violation", "tracking_error", "tracking_error_std", "fall_rate", "touchdown_speed", "cadence",
    "impact_speed_sq", "impact_force_top10", "db_a", "speed",
)
AVERAGED = ("cost", "cost_db", "violation", "tracking_error", "fall_rate", "touchdown_speed", "cadence",
            "impact_speed_sq", "impact_force_top10", "db_a")  # summary.json: means over a run's cells


@dataclass
class GridConfig:
    """What to evaluate and how (defaults: the protocol of SPEC §4).

    epsilons: constraint levels in [0, 1] for epsilon-conditioned runs (cncp, conc, rc); None
        means the protocol's grid. Unconditioned runs have no choice: saferl is evaluated at its
        training epsilon, morl and ppo at none (NaN), so giving epsilons with them is an error.
    speeds: target forward speeds vx (m/s); vy and yaw rate 0, gait as `Go2Env.fix_commands`.
    terrain: "flat" or "rough"; None evaluates each run on the terrain it was trained on.
    episodes: K, episodes per (epsilon, vx) cell.
    duration_s: episode length (s); None uses the run's environment config (20 s).
    settle_s: tracking error is averaged over the steps after this time (s) into the episode.
    checkpoint: "last" (end of training) or "best" (best training score) of each run directory.
    audio: compute the simulated microphone's dB(A) (on the first episode of each cell).
    cost_form: measure the noise with this cost form (its default constants) instead of the
        run's own; None keeps the run's (`quietpaw.task.cost.COST_FORMS`). The policy is unchanged.
    surface: floor of the simulated microphone, a name in `quietpaw.audio.synth.SURFACES`.
    seed: evaluation seed of the initial states (not the training seed).
    physics_threads: simulation threads (None: all cores).
    """

    epsilons: tuple[float, ...] | None = None
    speeds: tuple[float, ...] = DEFAULT_SPEEDS
    terrain: str | None = None
    episodes: int = 4
    duration_s: float | None = None
    settle_s: float = 2.0
    checkpoint: str = "last"
    audio: bool = True
    surface: str = "hard"
    cost_form: str | None = None
    seed: int = 0
    physics_threads: int | None = 2

    def __post_init__(self) -> None:
        if self.epsilons is not None:
            self.epsilons = _levels("epsilons", self.epsilons, "constraint level")
            bad = [e for e in self.epsilons if not 0.0 <= e <= 1.0]
            if bad:
                raise ConfigError(f"epsilons: {bad} outside [0, 1]; epsilon is a normalized cost in [0, 1]")
        self.speeds = _levels("speeds", self.speeds, "target speed (m/s)")
        check_speeds("speeds", self.speeds)
        if self.terrain is not None:
            check_kind(self.terrain)
        positive_int("episodes", self.episodes)
        if self.duration_s is not None:
            positive("duration_s", self.duration_s, "a positive number of seconds")
            # the episodes' bound (EnvConfig), before allocating
            require(self.duration_s <= 600, "duration_s", self.duration_s, "at most 600 s per episode")
        at_least("settle_s", self.settle_s, 0.0, "a number of seconds >= 0")
        one_of("checkpoint", self.checkpoint, RUN_CHECKPOINTS)
        get_surface(self.surface)
        if self.cost_form is not None:
            CostConfig(form=self.cost_form)
        integer("seed", self.seed)
        if self.physics_threads is not None:
            positive_int("physics_threads", self.physics_threads, "a positive integer or None")


def _levels(name: str, values: Sequence[float], what: str) -> tuple[float, ...]:
    values = tuple(float(v) for v in values)
    if not values:
        raise ConfigError(f"{name}: empty list; expected at least one {what}")
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(f"{name}: {list(values)} has non-finite values; expected finite numbers")
    if len(set(values)) != len(values):
        raise ConfigError(f"{name}: {list(values)} repeats a value; expected distinct values")
    return values


@dataclass
class RunPlan:
    """One run ready to evaluate: its policy, the cells to roll out and the evaluation env."""

    name: str  # run directory name (the `run` column)
    path: Path  # run directory
    policy: LoadedPolicy
    epsilons: tuple[float, ...]  # NaN for runs without an epsilon (morl, ppo)
    speeds: tuple[float, ...]  # m/s
    env: EnvConfig  # evaluation config: no randomization or observation noise, terrain and length set

    @property
    def num_cells(self) -> int:
        return len(self.epsilons) * len(self.speeds)


@dataclass
class EvalResult:
    """What `evaluate_runs` wrote and found."""

    csv_path: Path
    summary_path: Path
    rows: list[dict] = field(default_factory=list)  # eval.csv rows, NaN for empty cells
    warnings: list[str] = field(default_factory=list)


# ---------------------------------------------------------------- planning


def run_epsilons(policy: LoadedPolicy, grid: GridConfig, name: str) -> tuple[float, ...]:
    """The epsilons a run is evaluated at: the grid (conditioned), its own (saferl) or NaN (morl, ppo)."""
    method, cfg = policy.method, policy.config
    if method.conditioned:
        return grid.epsilons if grid.epsilons is not None else DEFAULT_EPSILONS
    if grid.epsilons is not None:
        own = f"its training epsilon {cfg.epsilon:g}" if method.takes_epsilon else "no epsilon (NaN)"
        raise ConfigError(f"run {name} (method {method.name}) is not conditioned on epsilon: it is evaluated at "
                          f"{own} only, so epsilons {list(grid.epsilons)} cannot apply; evaluate it without "
                          "--epsilons (separately from the conditioned runs if you need other epsilons for them)")
    return (float(cfg.epsilon),) if method.takes_epsilon else (math.nan,)


def plan_run(run_dir: str | os.PathLike, grid: GridConfig) -> RunPlan:
    """Load a run directory's checkpoint and decide its cells; clear errors for what cannot be evaluated."""
    path = Path(run_dir)
    name = path.resolve().name
    if not path.is_dir():
        raise FileNotFoundError(f"run {path}: not a directory; expected a training run directory")
    ckpt = run_checkpoint(path, grid.checkpoint)
    if not ckpt.is_file():
        others = [p.name for p in (path / f"{c}.pt" for c in RUN_CHECKPOINTS) if p.is_file()]
        hint = f"it holds {', '.join(others)}: pick that with --checkpoint" if others else "train it first"
        raise FileNotFoundError(f"run {path}: no {ckpt.name} checkpoint; {hint}")
    try:
        policy = load_policy(ckpt)
    except ConfigError as exc:
        raise ConfigError(f"run {path}: {exc}") from exc
    env = policy.config.env.evaluation()
    if grid.terrain is not None and grid.terrain != env.terrain:
        # A run trained on flat ground was never shaped by its rough-ground settings: today's defaults.
        rough = TerrainConfig() if grid.terrain == "rough" else env.rough
        env = dataclasses.replace(env, terrain=grid.terrain, rough=rough)
    if grid.duration_s is not None:
        env.episode_length_s = grid.duration_s
    if grid.cost_form is not None:
        env.cost = measured_with(env.cost, grid.cost_form)
    if grid.settle_s >= env.episode_length_s:
        raise ConfigError(f"settle_s = {grid.settle_s:g} s: expected less than the episode length "
                          f"{env.episode_length_s:g} s of run {name}; lower --settle or raise --duration")
    return RunPlan(name, path, policy, run_epsilons(policy, grid, name), grid.speeds, env)


def plan_runs(runs: Sequence[str | os.PathLike], grid: GridConfig) -> tuple[list[RunPlan], list[str]]:
    """Plans for all runs (validated before any rollout) and warnings about terrains."""
    if not runs:
        raise ConfigError("no runs given; expected at least one training run directory")
    plans = [plan_run(r, grid) for r in runs]
    names = [p.name for p in plans]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ConfigError(f"run name(s) {repeated} given twice; the `run` column needs distinct directory names")
    trained = {p.name: p.policy.config.terrain for p in plans}
    warnings = []
    if grid.terrain is not None:
        warnings += [f"run {n} was trained on {t} terrain and is evaluated on {grid.terrain}"
                     for n, t in trained.items() if t != grid.terrain]
    elif len(set(trained.values())) > 1:
        warnings.append("runs were trained on different terrains (" + ", ".join(f"{n}: {t}" for n, t in trained.items())
                        + "); each is evaluated on its own, so eval.csv mixes terrains")
    return plans, warnings


# ---------------------------------------------------------------- the batched rollout


def episode_seed(seed: int, episode: int) -> int:
    """Seed of the initial state of episode `episode` under evaluation seed `seed` (any cell, any run)."""
    return int(np.random.SeedSequence((seed, episode)).generate_state(1)[0])


def initial_states(env_cfg: EnvConfig, seeds: Sequence[int], num_threads: int | None = None
                   ) -> tuple[State, torch.Tensor]:
    """Per seed, the reset state and first actor observation of `Go2Env(env_cfg, 1, seed)` with
    commands fixed at vx = 0 (one compiled model serves them all); stacked in seed order."""
    from quietpaw.sim.mujoco_batch import MujocoBatchEngine

    engine = MujocoBatchEngine(env_cfg.sim, 1, env_cfg.terrain, env_cfg.rough, num_threads)
    states, obs = [], []
    try:
        for seed in seeds:
            env = Go2Env(env_cfg, 1, seed=seed, engine=engine)
            env.fix_commands(0.0)
            obs.append(env.reset()[0])
            states.append(engine.state())
    finally:
        engine.close()
    stacked = State(*(np.concatenate([getattr(s, f.name) for s in states]) for f in dataclasses.fields(State)))
    return stacked, torch.cat(obs)


class FirstEpisodes:
    """Per-environment statistics of each environment's first episode, accumulated step by step.

    The arrays are preallocated for the longest episode: in-contact substep forces of every
    environment (NaN elsewhere) and, for the environments in `audio_envs`, the substep arrays
    of a `ContactLog`.
    """

    def __init__(self, env: Go2Env, settle_steps: int, audio_envs: np.ndarray, base_pos: np.ndarray) -> None:
        n, steps, subs = env.num_envs, env.max_episode_steps, env.engine.decimation
        self.subs, self.settle_steps, self.physics_dt = subs, settle_steps, env.engine.physics_dt
        self.policy_dt, self.cost_cfg = env.dt, env.cfg.cost
        self.active = np.ones(n, dtype=bool)  # still in its first episode
        self.cost = np.full(n, np.nan)  # normalized episode cost c_hat
        self.mean_cost = np.full(n, np.nan)  # episode mean of the per-step cost c_t
        self.fell = np.zeros(n, dtype=bool)  # ended before the time limit
        self.tracking_sum, self.tracking_steps = np.zeros(n), np.zeros(n)
        self.speed_sum = np.zeros(n)  # forward trunk speed, summed over the tracking steps
        # normal touchdown speeds: their sum, sum of squares and count
        self.normal_sum, self.impact_sq_sum, self.touchdowns = np.zeros(n), np.zeros(n), np.zeros(n)
        self.forces = np.full((n, steps * subs * 4), np.nan, dtype=np.float32)
        self.steps = np.zeros(n, dtype=np.int64)  # policy steps of the first episode so far
        self.t = 0  # policy steps taken by the batch
        self.audio_envs = audio_envs
        self.base_prev = base_pos[audio_envs].copy()
        a, t = audio_envs.size, steps * subs
        self.log = empty_log_arrays(a, t)

    def record(self, env: Go2Env, step) -> None:
        """Add the policy step `env` has just taken (`step` its StepResult)."""
        rec, t, s = self.active, self.t, self.subs
        done = step.done.numpy()
        ended = rec & done
        self.cost[ended] = step.info["episode_cost"].numpy()[ended]
        self.mean_cost[ended] = step.info["episode_mean_cost"].numpy()[ended]
        self.fell[ended] = ~step.time_out.numpy()[ended]
        if t >= self.settle_steps:
            self.tracking_sum[rec] += step.info["tracking_error"].numpy()[rec]
            self.speed_sum[rec] += step.info["forward_speed"].numpy()[rec]
            self.tracking_steps[rec] += 1
        sub, ev = env.last_substeps, env.last_events
        u = ev.normal_speed[rec]
        self.normal_sum[rec] += u.sum(axis=(1, 2))
        self.impact_sq_sum[rec] += np.square(u).sum(axis=(1, 2))
        self.touchdowns[rec] += ev.touchdown[rec].sum(axis=(1, 2))
        self.forces[rec, t * s * 4:(t + 1) * s * 4] = np.where(sub.contact, sub.contact_force, np.nan)[rec].reshape(
            -1, s * 4)
        if self.audio_envs.size:
            self._record_audio(env, t, rec[self.audio_envs])
        self.steps[rec] += 1
        self.active = rec & ~done
        self.t += 1

    def _record_audio(self, env: Go2Env, t: int, rec: np.ndarray) -> None:
        sub, ids, s = env.last_substeps, self.audio_envs[rec], self.subs
        span = slice(t * s, (t + 1) * s)
        # The trunk position is known per policy step (before any reset): interpolate it over
        # the substeps.
        now = env.last_state.base_pos[self.audio_envs]
        prev, frac = self.base_prev[:, None], np.arange(1, s + 1)[None, :, None] / s
        base = (prev + frac * (now[:, None] - prev))[rec]
        step = step_log_arrays(env.last_events[ids], sub.foot_pos[ids], base)
        for key, value in step.items():
            self.log[key][rec, span] = value
        self.base_prev[rec] = now[rec]

    def cost_db(self, envs: np.ndarray) -> float:
        """The level of environments `envs` in dB re E_ref, 10 log10 of their mean episode energy
        E_bar / E_ref (acoustic cost; NaN for the other forms, -inf if silent)."""
        return float(self.cost_cfg.db_re_ref(np.mean(self.mean_cost[envs])))

    def contact_log(self, i: int) -> ContactLog:
        """The ContactLog of the i-th environment of `audio_envs` (its first episode)."""
        length = int(self.steps[self.audio_envs[i]]) * self.subs
        return ContactLog(dt=self.physics_dt, **{k: v[i, :length] for k, v in self.log.items()})


def rollout_grid(plan: RunPlan, grid: GridConfig, on_step: Callable[[int], None] | None = None) -> list[dict]:
    """Roll out all cells of `plan`, `grid.episodes` each, in one batched environment.

    Returns one dict of measurements (the COLUMNS from `episodes` on) per cell, cells ordered
    epsilon-major then vx. `on_step(n)` is
    called after every n policy steps (for a progress bar); it is told about skipped steps too
    when every environment has ended early.
    """
    cells = [(e, v) for e in plan.epsilons for v in plan.speeds]
    k = grid.episodes
    cell_of = np.repeat(np.arange(len(cells)), k)
    episode_of = np.tile(np.arange(k), len(cells))
    eps = np.array([cells[c][0] for c in cell_of])
    env = Go2Env(plan.env, cell_of.size, seed=grid.seed, num_threads=grid.physics_threads)
    try:
        env.reset()
        env.fix_commands(np.array([cells[c][1] for c in cell_of]))
        start, first_obs = initial_states(plan.env, [episode_seed(grid.seed, i) for i in range(k)],
                                          grid.physics_threads)
        start = State(*(getattr(start, f.name)[episode_of] for f in dataclasses.fields(State)))
        env.engine.set_state(np.arange(env.num_envs), start)
        obs = first_obs[episode_of].clone()
        obs[:, layout_slices(env.obs_layout)["command"]] = torch.from_numpy(env.commands.astype(np.float32))
        # Unconditioned policies ignore epsilon; they get a placeholder 0 where theirs is NaN.
        eps_input = torch.from_numpy(np.nan_to_num(eps, nan=0.0).astype(np.float32))
        settle = int(math.ceil(grid.settle_s / env.dt - 1e-9))
        audio_envs = np.flatnonzero(episode_of == 0) if grid.audio else np.zeros(0, dtype=np.int64)
        first = FirstEpisodes(env, settle, audio_envs, start.base_pos)
        for t in range(env.max_episode_steps):
            step = env.step(plan.policy.act(obs, eps_input))
            first.record(env, step)
            obs = step.obs
            if not first.active.any():
                if on_step:
                    on_step(env.max_episode_steps - t)
                break
            if on_step:
                on_step(1)
    finally:
        env.close()
    return [cell_metrics(first, np.flatnonzero(cell_of == c), eps_c, grid) for c, (eps_c, _) in enumerate(cells)]


def cell_metrics(first: FirstEpisodes, envs: np.ndarray, epsilon: float, grid: GridConfig) -> dict:
    """The measurements of one cell from its environments' first episodes."""
    cost = first.cost[envs]
    with np.errstate(invalid="ignore", divide="ignore"):
        tracking = first.tracking_sum[envs] / first.tracking_steps[envs]  # NaN: ended before settling
        speed = first.speed_sum[envs] / first.tracking_steps[envs]
    forces = first.forces[envs].ravel()
    forces = np.sort(forces[np.isfinite(forces)].astype(np.float64))
    top = forces[-max(1, math.ceil(TOP_FRACTION * forces.size)):] if forces.size else forces
    touchdowns = first.touchdowns[envs].sum()
    db = math.nan
    if grid.audio:
        db = db_proxy(first.contact_log(int(np.flatnonzero(np.isin(first.audio_envs, envs))[0])), grid.surface)
    return {
        "episodes": int(envs.size),
        "cost": float(cost.mean()),
        "cost_std": float(cost.std()),
        "cost_db": first.cost_db(envs),
        "violation": float(np.maximum(cost - epsilon, 0.0).mean()) if math.isfinite(epsilon) else math.nan,
        "tracking_error": _mean(tracking),
        "tracking_error_std": float(np.nanstd(tracking)) if np.isfinite(tracking).any() else math.nan,
        "fall_rate": float(first.fell[envs].mean()),
        "touchdown_speed": float(first.normal_sum[envs].sum() / touchdowns) if touchdowns else math.nan,
        "cadence": float(touchdowns / (first.steps[envs].sum() * first.policy_dt)),
        "impact_speed_sq": float(first.impact_sq_sum[envs].sum() / touchdowns) if touchdowns else math.nan,
        "impact_force_top10": float(top.mean()) if top.size else math.nan,
        "db_a": float(db),
        "speed": _mean(speed),  # achieved forward speed (m/s), over the same steps as the tracking error
    }


def _mean(values: np.ndarray) -> float:
    """Mean of the finite values; NaN if there are none (without numpy's warning)."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    return float(finite.mean()) if finite.size else math.nan


# ---------------------------------------------------------------- runs -> eval.csv, summary.json


def evaluate_run(plan: RunPlan, grid: GridConfig, on_step: Callable[[int], None] | None = None
                 ) -> tuple[list[dict], dict]:
    """eval.csv rows of one run and its summary.json entry."""
    t0 = time.perf_counter()
    cfg = plan.policy.config
    metrics = rollout_grid(plan, grid, on_step)
    cells = [(e, v) for e in plan.epsilons for v in plan.speeds]
    rows = [{"run": plan.name, "method": cfg.method, "seed": cfg.seed, "terrain": plan.env.terrain, "epsilon": e,
             "cost_weight": math.nan if cfg.cost_weight is None else float(cfg.cost_weight), "vx": v, **m}
            for (e, v), m in zip(cells, metrics)]
    summary = {
        "path": str(plan.path), "method": cfg.method, "seed": cfg.seed, "trained_terrain": cfg.terrain,
        "terrain": plan.env.terrain, "checkpoint": str(plan.policy.path), "iteration": plan.policy.iteration,
        "epsilons": list(plan.epsilons), "speeds": list(plan.speeds), "episode_length_s": plan.env.episode_length_s,
        "num_envs": plan.num_cells * grid.episodes, "wall_s": time.perf_counter() - t0,
        "averages": {name: _mean([r[name] for r in rows]) for name in AVERAGED},
    }
    return rows, summary


def evaluate_runs(runs: Sequence[str | os.PathLike], out_dir: str | os.PathLike, grid: GridConfig = GridConfig(),
                  force: bool = False, progress: bool = True, on_warning: Callable[[str], None] | None = None
                  ) -> EvalResult:
    """Evaluate every run directory in `runs` on `grid`; write out_dir/eval.csv and summary.json.

    An existing out_dir/eval.csv is refused unless `force`. All runs are loaded and checked
    before the first rollout. Terrain mismatches are warnings, not errors: passed to
    `on_warning` before the rollouts start, returned and saved in the summary.
    """
    from tqdm import tqdm

    out = Path(out_dir)
    csv_path, summary_path = out / CSV_NAME, out / SUMMARY_NAME
    if csv_path.exists() and not force:
        raise FileExistsError(f"{csv_path} exists; use --force to overwrite it or choose another --out")
    plans, warnings = plan_runs(runs, grid)
    for text in warnings if on_warning else ():
        on_warning(text)
    t0 = time.perf_counter()
    rows: list[dict] = []
    per_run: dict[str, dict] = {}
    total = sum(int(round(p.env.episode_length_s / p.env.policy_dt)) for p in plans)
    with tqdm(total=total, disable=not progress, unit="step", desc="eval", dynamic_ncols=True) as bar:
        for plan in plans:
            bar.set_postfix_str(f"{plan.name}: {plan.num_cells * grid.episodes} envs")
            run_rows, per_run[plan.name] = evaluate_run(plan, grid, bar.update)
            rows += run_rows
    write_eval_csv(csv_path, rows)
    save_json(summary_path, _json_safe({"settings": to_dict(grid), "warnings": warnings, "runs": per_run,
                                        "wall_s": time.perf_counter() - t0}))
    return EvalResult(csv_path, summary_path, rows, warnings)


def write_eval_csv(path: Path, rows: Sequence[dict]) -> None:
    """Write rows atomically in COLUMNS order; NaN becomes an empty cell (the report reads it as NaN)."""
    save_csv(path, COLUMNS, (["" if isinstance(row[c], float) and math.isnan(row[c]) else row[c] for c in COLUMNS]
                             for row in rows))


def _json_safe(value):
    """NaN/inf -> None (JSON has no NaN), recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value
