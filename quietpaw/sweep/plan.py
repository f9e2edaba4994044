"""The sweep's plan (paper Sec. IV-A): its runs, the settings they share, and what they cost.

Per terrain and seed the grid holds CNCP, CONC and R&C, one Oracle SafeRL run at each epsilon of
the evaluation grid (SPEC §4), one Oracle MORL run per cost weight (as many as there are
epsilons: the report matches them one to one) and the unconstrained PPO reference. The oracles
and PPO (the methods that are not conditioned on epsilon) may train fewer seeds and another
number of iterations than the conditioned methods: each of them learns one level only. `make_plan`
builds it from `quietpaw sweep paper`'s options, `train_configs` checks it by building every run's
`TrainConfig` as `quietpaw train` does (the preset, the sizes given, then the dotted overrides),
and the sweep saves it as ROOT/sweep.json when it starts, where `quietpaw sweep status` reads it.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from quietpaw.config import ConfigError, from_dict, load_json, save_json
from quietpaw.evaluation.rollout_grid import DEFAULT_EPSILONS, DEFAULT_SPEEDS, GridConfig
from quietpaw.learn.start import default_run_dir
from quietpaw.policy.config import TrainConfig, make_train_config
from quietpaw.policy.methods import METHODS, MORL_COST_WEIGHTS
from quietpaw.policy.overrides import apply_overrides

PLAN_FILE = "sweep.json"  # ROOT/sweep.json: the plan of the last sweep started in ROOT
TERRAINS = {"flat": ("flat",), "rough": ("rough",), "both": ("flat", "rough")}  # --terrain -> grounds


@dataclass(frozen=True)
class PlannedRun:
    """One run of the grid; `name` is its run directory under the sweep's root, the name
    `quietpaw train` gives it by default (`quietpaw.learn.start.default_run_dir`)."""

    name: str
    method: str  # a key of `policy.methods.METHODS`
    terrain: str  # "flat" or "rough"
    seed: int
    epsilon: float | None = None  # saferl: its constraint level
    cost_weight: float | None = None  # morl: its w in r - w * c


@dataclass
class EvalSettings:
    """How each terrain's runs are evaluated (`quietpaw eval`'s options; defaults: SPEC §4).

    epsilons: the grid of the conditioned runs, and the levels the Oracle SafeRL runs train at.
    speeds: target forward speeds (m/s). episodes: per (epsilon, vx) cell. duration_s: episode
    length (s; None: the run's own). settle_s: tracking error is averaged after this time (s).
    """

    epsilons: tuple[float, ...] = DEFAULT_EPSILONS
    speeds: tuple[float, ...] = DEFAULT_SPEEDS
    episodes: int = 4
    duration_s: float | None = None
    settle_s: float = 2.0

    def grid(self, conditioned: bool, terrain: str | None = None, physics_threads: int | None = None) -> GridConfig:
        """The `quietpaw eval` grid of the conditioned runs (at these epsilons), or of the others (each at its
        own epsilon, or none); a bad value is a ConfigError naming it."""
        if self.duration_s is not None and not self.settle_s < self.duration_s:
            raise ConfigError(f"--eval-settle {self.settle_s:g}: expected less than --eval-duration "
                              f"{self.duration_s:g}")
        return GridConfig(epsilons=self.epsilons if conditioned else None, speeds=self.speeds, terrain=terrain,
                          episodes=self.episodes, duration_s=self.duration_s, settle_s=self.settle_s,
                          physics_threads=physics_threads)


@dataclass
class SweepPlan:
    """The runs of one sweep and what they share. The top-level training fields (None: the preset's)
    and the dotted `overrides` apply to every run's config."""

    preset: str = "cpu"
    iterations: int = 1500  # per conditioned run (the preset's unless given)
    oracle_iterations: int | None = None  # per oracle or PPO run (None: `iterations`)
    num_envs: int | None = None
    checkpoint_interval: int | None = None
    torch_threads: int | None = None
    physics_threads: int | None = None
    device: str | None = None  # "cpu" or "cuda" (Ray gives each run its GPU)
    overrides: tuple[str, ...] = ()  # `quietpaw train`'s dotted config flags, e.g. --ppo.learning-rate 3e-4
    logger: str = "tensorboard"  # `learn.loggers.LOGGERS`
    evaluation: EvalSettings = field(default_factory=EvalSettings)
    runs: tuple[PlannedRun, ...] = ()

    def iterations_of(self, run: PlannedRun) -> int:
        """The iteration count `run` trains to: `iterations` for a conditioned method, else `oracle_iterations`."""
        if METHODS[run.method].conditioned or self.oracle_iterations is None:
            return self.iterations
        return self.oracle_iterations


def make_plan(terrain: str = "both", seeds: int = 3, methods: Sequence[str] = tuple(METHODS),
              morl_weights: Sequence[float] = (), preset: str = "cpu", iterations: int | None = None,
              evaluation: EvalSettings | None = None, oracle_seeds: int | None = None,
              oracle_iterations: int | None = None, **shared) -> SweepPlan:
    """The grid for `terrain` ("flat", "rough" or "both"), seeds 0..seeds-1 and `methods` (in METHODS order).
    The methods not conditioned on epsilon (the oracles and PPO) train seeds 0..oracle_seeds-1 (None: `seeds`)
    to `oracle_iterations` (None: `iterations`, itself the preset's when None).
    `morl_weights`: the Oracle MORL cost weights, one per epsilon of `evaluation` (default, for the
    8 epsilons of SPEC Sec. 4: `policy.methods.MORL_COST_WEIGHTS`).
    `shared`: the other `SweepPlan` fields (num_envs, checkpoint_interval, ..., overrides, logger)."""
    if terrain not in TERRAINS:
        raise ConfigError(f"terrain {terrain!r}: expected one of {list(TERRAINS)}")
    oracle_seeds = seeds if oracle_seeds is None else oracle_seeds
    for flag, count, what in (("--seeds", seeds, "seeds (seeds 0 .. N-1 are trained)"),
                              ("--oracle-seeds", oracle_seeds, "seeds (seeds 0 .. N-1 of each oracle are trained)"),
                              ("--iterations", iterations, "iterations"),
                              ("--oracle-iterations", oracle_iterations, "iterations")):
        if count is not None and (isinstance(count, bool) or not isinstance(count, int) or count < 1):
            raise ConfigError(f"{flag} {count}: expected a positive number of {what}")
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise ConfigError(f"--methods {' '.join(unknown)}: expected some of {list(METHODS)}")
    evaluation = evaluation or EvalSettings()
    evaluation.grid(conditioned=True)  # its checks, before anything runs
    if any(METHODS[m].takes_cost_weight for m in methods):
        if not morl_weights and len(evaluation.epsilons) == len(MORL_COST_WEIGHTS):
            morl_weights = MORL_COST_WEIGHTS
        if len(morl_weights) != len(evaluation.epsilons) or len(set(morl_weights)) != len(morl_weights):
            raise ConfigError(f"morl needs --morl-weights: {len(evaluation.epsilons)} distinct cost weights, one per "
                              f"evaluation epsilon (the report matches them one to one; got "
                              f"{' '.join(f'{w:g}' for w in morl_weights) or 'none'}), or leave morl out of --methods "
                              f"(docs/sweep.md)")
    chosen = [m for m in METHODS if m in methods]
    runs = tuple(_grid(chosen, TERRAINS[terrain], seeds, oracle_seeds, tuple(evaluation.epsilons),
                       tuple(morl_weights)))
    names = [run.name for run in runs]
    if len(set(names)) != len(names):  # levels that differ beyond the names' 6 digits
        raise ConfigError(f"run names {sorted({n for n in names if names.count(n) > 1})} repeat; expected epsilons and "
                          f"cost weights that differ in their first 6 significant digits")
    if iterations is None:
        iterations = make_train_config("ppo", preset=preset).iterations
    return SweepPlan(preset=preset, iterations=iterations, oracle_iterations=oracle_iterations,
                     evaluation=evaluation, runs=runs, **shared)


def _grid(methods: Iterable[str], terrains: Iterable[str], seeds: int, oracle_seeds: int,
          epsilons: tuple[float, ...], weights: tuple[float, ...]) -> Iterable[PlannedRun]:
    for terrain in terrains:
        for seed in range(max(seeds, oracle_seeds)):
            for name in methods:
                method = METHODS[name]
                if seed >= (seeds if method.conditioned else oracle_seeds):
                    continue
                members = ([(e, None) for e in epsilons] if method.takes_epsilon else
                           [(None, w) for w in weights] if method.takes_cost_weight else [(None, None)])
                for epsilon, weight in members:
                    run_name = Path(default_run_dir(name, terrain, seed, epsilon, weight)).name
                    yield PlannedRun(run_name, name, terrain, seed, epsilon, weight)


def train_configs(plan: SweepPlan, own_flags: Iterable[str] = ()) -> dict[str, TrainConfig]:
    """Every run's TrainConfig by run name, built as `quietpaw train` builds one: the preset with the plan's
    sizes, then the overrides (a bad one is a ConfigError naming it; `own_flags` are the command's own
    flags, for the closest-name hint), then the run's method, seed, epsilon or cost weight, and iteration
    count (`SweepPlan.iterations_of`)."""
    sizes = {f: getattr(plan, f) for f in ("iterations", "num_envs", "checkpoint_interval", "torch_threads",
                                           "physics_threads", "device")}
    bases: dict[str, TrainConfig] = {}
    configs = {}
    for run in plan.runs:
        if run.terrain not in bases:
            base = apply_overrides(make_train_config("ppo", run.terrain, preset=plan.preset, **sizes),
                                   plan.overrides, own_flags)
            if base.terrain != run.terrain:
                raise ConfigError(f"--env.terrain {base.terrain}: the sweep sets each run's terrain (--terrain)")
            bases[run.terrain] = base
        configs[run.name] = dataclasses.replace(bases[run.terrain], method=run.method, seed=run.seed,
                                                epsilon=run.epsilon, cost_weight=run.cost_weight,
                                                iterations=plan.iterations_of(run))
    return configs


def resources(cfg: TrainConfig) -> dict[str, int]:
    """What one run's Ray task declares: a CPU per thread (torch and physics threads take turns, so the larger
    count), and a GPU when its learner is on one."""
    return {"num_cpus": max(cfg.torch_threads, cfg.physics_threads),
            "num_gpus": 1 if cfg.device.startswith("cuda") else 0}


def save_plan(root: str | os.PathLike, plan: SweepPlan) -> Path:
    """Write ROOT/sweep.json (atomically), the plan `quietpaw sweep status` reads."""
    path = Path(root) / PLAN_FILE
    save_json(path, plan)
    return path


def load_plan(root: str | os.PathLike) -> SweepPlan:
    """ROOT/sweep.json; FileNotFoundError in one line when no sweep was started in ROOT."""
    path = Path(root) / PLAN_FILE
    if not path.is_file():
        raise FileNotFoundError(f"no sweep in {root} (no {path}); `quietpaw sweep paper --root {root}` plans one")
    try:
        return from_dict(SweepPlan, load_json(path))
    except ValueError as exc:  # not JSON, or not a plan
        raise ConfigError(f"{path}: {exc}") from None


# ---------------------------------------------------------------- the dry run's estimate


@dataclass(frozen=True)
class Estimate:
    """The cost of the runs still to train: samples are policy steps of one environment."""

    runs: int
    samples: int
    samples_per_s: float  # one run's end-to-end throughput
    slots: int  # runs training at once
    wall_s: float  # the runs spread over the slots, longest first


def remaining_samples(cfg: TrainConfig, checkpoint: int | None) -> int:
    """Samples from the run's last checkpoint (None: none yet) to its end."""
    return max(cfg.iterations - (checkpoint or 0), 0) * cfg.num_envs * cfg.ppo.num_steps


def estimate(samples: Sequence[int], samples_per_s: float, slots: int) -> Estimate:
    """Wall time of runs of `samples` each at `samples_per_s`, `slots` at once (each next run to the slot
    that frees first)."""
    if not (math.isfinite(samples_per_s) and samples_per_s > 0):
        raise ConfigError(f"--samples-per-s {samples_per_s}: expected a positive throughput")
    if slots < 1:
        raise ConfigError(f"--max-parallel {slots}: expected a positive number of runs")
    todo = sorted((s for s in samples if s > 0), reverse=True)
    loads = [0.0] * slots
    for s in todo:
        loads[loads.index(min(loads))] += s / samples_per_s
    return Estimate(len(todo), sum(todo), samples_per_s, slots, max(loads))


def measure_samples_per_s(cfg: TrainConfig) -> float:
    """End-to-end samples/s of one CNCP run (the slowest method) at `cfg`'s preset, sizes, threads and device,
    measured here: `quietpaw bench train` with one warm-up and one timed iteration."""
    from quietpaw.learn.bench import bench_train

    return bench_train(cfg.num_envs, iterations=1, method="cncp", preset=cfg.preset, terrain=cfg.terrain,
                       torch_threads=cfg.torch_threads, physics_threads=cfg.physics_threads,
                       device=cfg.device)["fps"]
