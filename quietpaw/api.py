"""Train, evaluate and export from Python (paper Alg. 1, Sec. IV-B..D): what `quietpaw train / eval / export` do.

    import quietpaw
    from quietpaw.policy.config import make_train_config
    from quietpaw.evaluation.rollout_grid import GridConfig

    run = quietpaw.train(make_train_config("cncp", "flat", iterations=100), "runs/cncp")
    grid = quietpaw.evaluate([run], "results/cncp", GridConfig(epsilons=(0.0, 1.0)))
    onnx = quietpaw.export(run, "exports/cncp")

Typed configs go in, paths come out; bad input is a ConfigError / ValueError (or an OSError naming the
path) with a one-line message, raised before any file is written. Heavy modules (torch, mujoco) load on the
first call, so `import quietpaw` stays light.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from quietpaw.config import ConfigError

if TYPE_CHECKING:
    from quietpaw.deploy.export import ExportResult
    from quietpaw.evaluation.rollout_grid import EvalResult, GridConfig
    from quietpaw.policy.config import TrainConfig

PathLike = str | os.PathLike


def train(cfg: TrainConfig | None = None, run_dir: PathLike | None = None, *, resume: bool = False,
          force: bool = False, iterations: int | None = None, torch_threads: int | None = None,
          physics_threads: int | None = None, checkpoint_interval: int | None = None, device: str | None = None,
          logger: str = "tensorboard", video_every: int | None = None, progress: bool = False) -> Path:
    """Train `cfg` into `run_dir` (default runs/<method>-<terrain>-s<seed>[-e<eps>|-w<weight>]) until its
    iterations are done; returns the run directory (config.json, metrics.csv, last.pt, best.pt ...).

    A new run refuses an existing run in `run_dir` unless `force` (which deletes it). With `resume` the run
    saved in `run_dir` continues from last.pt under its saved config; `cfg`, if given, must agree with it in
    the fields that define a run (method, terrain, seed, epsilon, cost_weight, num_envs, preset). The keyword
    sizes (iterations, threads, checkpoint interval in iterations, learner device "cpu" / "cuda[:K]") replace
    the config's; on resume they are the only changes allowed, and a larger `iterations` extends the run.
    `logger`: "tensorboard", "wandb" or "none"; `video_every`: a clip every N iterations (needs OpenGL).
    """
    from quietpaw.learn.loggers import check_logger
    from quietpaw.learn.start import DEFINING, default_run_dir, open_run, video_config
    from quietpaw.policy.config import TrainConfig

    if resume and force:
        raise ValueError("resume and force exclude each other: continue the run, or start it over")
    if cfg is not None and not isinstance(cfg, TrainConfig):
        raise ConfigError(f"cfg = {cfg!r}: expected a TrainConfig (quietpaw.policy.config.make_train_config)")
    if cfg is None and not (resume and run_dir is not None):
        raise ConfigError("train: a new run needs cfg, a TrainConfig (quietpaw.policy.config.make_train_config); "
                          "resume=True needs run_dir or cfg")
    check_logger(logger)
    video = video_config(video_every) if video_every is not None else None  # before mujoco is imported
    changes: dict[str, Any] = {"iterations": iterations, "torch_threads": torch_threads,
                               "physics_threads": physics_threads, "checkpoint_interval": checkpoint_interval,
                               "device": device}
    if resume:
        run_dir = run_dir if run_dir is not None else default_run_dir(cfg.method, cfg.terrain, cfg.seed,
                                                                      cfg.epsilon, cfg.cost_weight)
        expect = None if cfg is None else {k: getattr(cfg, k) for k in DEFINING}
        runner = open_run(str(run_dir), resume=True, expect=expect, **changes)
    else:
        cfg = dataclasses.replace(cfg, **{k: v for k, v in changes.items() if v is not None})
        run_dir = run_dir if run_dir is not None else default_run_dir(cfg.method, cfg.terrain, cfg.seed,
                                                                      cfg.epsilon, cfg.cost_weight)
        runner = open_run(str(run_dir), cfg, force=force)
    runner.learn(progress=progress, logger=logger, video=video)
    return Path(run_dir)


def evaluate(runs: Sequence[PathLike], out: PathLike, grid: GridConfig | None = None, *, force: bool = False,
             torch_threads: int | None = None, progress: bool = False,
             on_warning: Callable[[str], None] | None = None) -> EvalResult:
    """Roll every run (a training run directory, or a shipped policy directory) out on `grid` (default: the
    protocol of SPEC §4) and write out/eval.csv (one row per run, epsilon and target speed) and
    out/summary.json; returns their paths and the rows. An existing out/eval.csv is refused unless `force`;
    `torch_threads` None keeps torch's setting; terrain mismatches go to `on_warning` and the result."""
    import torch

    from quietpaw.evaluation.rollout_grid import CSV_NAME, SUMMARY_NAME, GridConfig, evaluate_runs
    from quietpaw.outputs import Output, check_outputs

    if isinstance(runs, (str, os.PathLike)):
        raise ConfigError(f"runs = {runs!r}: expected a list of run directories")
    if torch_threads is not None and torch_threads < 1:
        raise ValueError(f"--torch-threads {torch_threads}: expected a positive integer")
    check_outputs([Output("--out", out, directory=True, names=(CSV_NAME, SUMMARY_NAME))],  # before the grid
                  read_dirs=[("run", run) for run in runs])
    if torch_threads is not None:
        torch.set_num_threads(torch_threads)
    return evaluate_runs(runs, out, GridConfig() if grid is None else grid, force=force, progress=progress,
                         on_warning=on_warning)


def export(run: PathLike, out: PathLike, checkpoint: str = "best", *, force: bool = False) -> ExportResult:
    """Export a run's checkpoint ("best", "last" or a .pt path) as out/policy.onnx and out/policy.json, checked
    against torch with onnxruntime; returns both paths and the largest difference. Another policy's export in
    `out` is refused unless `force`."""
    from quietpaw.deploy.export import export_run

    return export_run(run, out, checkpoint, force=force)
