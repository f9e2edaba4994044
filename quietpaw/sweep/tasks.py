"""The sweep on Ray: one task per run directory, then one per terrain for its evaluation and report.

`run_sweep` saves the plan as ROOT/sweep.json, connects to Ray (a cluster at `address`, else a
local instance on this machine's cores, or the instance this process has already started) and
submits one `train_run` task per planned run, declaring the run's CPUs and GPU
(`plan.resources`), at most `max_parallel` at a time. A task trains its run directory to the
plan's iteration count with the `open_run` + `learn` that `quietpaw train`
calls: a done run is left as it is, one with run files is resumed from its last checkpoint, a new
one is created. A task whose worker dies (killed, its node lost) is retried by Ray `max_retries`
times, and resumes; one that fails for good gets its one-line reason in RUN/sweep-failure.json
(`status`). When the last run of a terrain has finished, a `results.report_terrain` task
evaluates and reports that terrain. Ray is imported here only, inside the functions.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from quietpaw.config import ConfigError, flatten, from_dict, load_json, to_dict
from quietpaw.errors import one_line
from quietpaw.learn.start import RESUMABLE, open_run
from quietpaw.policy.config import TrainConfig
from quietpaw.sweep.plan import PlannedRun, SweepPlan, resources, save_plan
from quietpaw.sweep.results import ReportOutcome, report_terrain
from quietpaw.sweep.status import checkpoint_iteration, clear_failure, finished, record_failure

RAY_MISSING = "quietpaw sweep needs Ray: pip install 'quietpaw[sweep]'"


@dataclass(frozen=True)
class RunOutcome:
    """What one `train_run` task did."""

    name: str
    action: str  # skipped (done already), created, resumed, or restarted (no checkpoint yet: started over)
    start: int  # the iteration training started from
    iteration: int  # the iteration the run is at now


@dataclass
class SweepResult:
    outcomes: dict[str, RunOutcome] = field(default_factory=dict)  # by run name
    failures: dict[str, str] = field(default_factory=dict)  # run or "report TERRAIN" -> one-line reason
    reports: list[ReportOutcome] = field(default_factory=list)


def import_ray():
    """The `ray` module; ConfigError (one line, how to install it) without it."""
    try:
        import ray
    except ImportError:
        raise ConfigError(RAY_MISSING) from None
    return ray


def train_run(cfg: TrainConfig, run_dir: str, logger: str) -> RunOutcome:
    """Bring the run in `run_dir` to cfg.iterations (the task of one run, retried as it is): `open_run`
    as `quietpaw train` calls it, resuming a started run with the plan's RESUMABLE values."""
    path = Path(run_dir)
    started = (path / "config.json").is_file()
    if started:
        check_same_run(path, cfg)
    checkpoint = checkpoint_iteration(path)
    if finished(checkpoint, cfg.iterations):
        return RunOutcome(path.name, "skipped", checkpoint, checkpoint)
    changes = {name: getattr(cfg, name) for name in RESUMABLE} if started else {}
    runner = open_run(run_dir, cfg, resume=started, **changes)
    action = ("restarted" if runner.restarted else "resumed") if started else "created"
    runner.learn(progress=False, logger=logger)
    return RunOutcome(path.name, action, runner.start_iteration, runner.cfg.iterations)


def check_same_run(run_dir: Path, cfg: TrainConfig) -> None:
    """ConfigError when the run in `run_dir` was started with another config than `cfg`, beyond what a resume
    may change (`RESUMABLE`): a sweep never continues, nor counts as done, a run it did not plan."""
    path = run_dir / "config.json"
    try:
        saved = flatten(to_dict(from_dict(TrainConfig, load_json(path))))
    except ValueError as exc:  # not JSON, or not a training config
        raise ConfigError(f"{path}: {one_line(exc)}") from None
    planned = flatten(to_dict(cfg))
    differ = [f"{k} {saved.get(k)!r} (planned {v!r})" for k, v in planned.items()
              if k not in RESUMABLE and saved.get(k) != v]
    if differ:
        more = f" and {len(differ) - 3} more" if len(differ) > 3 else ""
        raise ConfigError(f"{run_dir} holds a run of another config: {', '.join(differ[:3])}{more}; move it away "
                          f"or sweep into another --root")


def run_sweep(root: str | os.PathLike, plan: SweepPlan, configs: Mapping[str, TrainConfig], address: str | None = None,
              max_parallel: int | None = None, max_retries: int = 3, say: Callable[[str], None] = print) -> SweepResult:
    """Train every run of `plan` (`configs`: by run name, `plan.train_configs`) under `root`, and report each
    terrain when its runs have finished; `say` gets one line per finished task."""
    if max_parallel is not None and max_parallel < 1:
        raise ConfigError(f"--max-parallel {max_parallel}: expected a positive number of runs")
    if max_retries < 0:
        raise ConfigError(f"--max-retries {max_retries}: expected a number >= 0")
    ray = import_ray()
    root = Path(root).resolve()  # the tasks' working directory is not this one
    save_plan(root, plan)
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address)
        else:
            ray.init(num_cpus=os.cpu_count(), include_dashboard=False)
    try:
        return _drive(ray, root, plan, configs, max_parallel, max_retries, say)
    finally:
        if started:
            ray.shutdown()


def _drive(ray, root: Path, plan: SweepPlan, configs: Mapping[str, TrainConfig], max_parallel: int | None,
           max_retries: int, say: Callable[[str], None]) -> SweepResult:
    needs = {name: resources(cfg) for name, cfg in configs.items()}
    _check_fits(ray, needs)
    train = ray.remote(max_retries=max_retries)(train_run)
    report = ray.remote(max_retries=max_retries)(report_terrain)
    queue, left = list(plan.runs), Counter(run.terrain for run in plan.runs)
    tasks: dict = {}  # ObjectRef -> the PlannedRun it trains, or the terrain it reports
    training = 0
    result = SweepResult()
    try:
        while queue or tasks:
            while queue and (max_parallel is None or training < max_parallel):
                run = queue.pop(0)
                clear_failure(root / run.name)
                ref = train.options(**needs[run.name]).remote(configs[run.name], str(root / run.name), plan.logger)
                tasks[ref], training = run, training + 1
            [ref], _ = ray.wait(list(tasks), num_returns=1)
            job = tasks.pop(ref)
            if isinstance(job, str):
                _reported(ray, ref, job, result, max_retries, say)
                continue
            training -= 1
            _trained(ray, ref, job, root, result, max_retries, say)
            left[job.terrain] -= 1
            if left[job.terrain] == 0:
                cpus = needs[job.name]["num_cpus"]
                tasks[report.options(num_cpus=cpus).remote(str(root), plan, job.terrain, cpus)] = job.terrain
    except BaseException:  # interrupted: stop the runs (each resumes on the next sweep)
        for ref in tasks:
            ray.cancel(ref, force=True)
        raise
    return result


def _check_fits(ray, needs: Mapping[str, dict[str, int]]) -> None:
    """ConfigError when a run needs more CPUs or GPUs than the whole Ray cluster has (it would wait forever)."""
    have = ray.cluster_resources()
    for key, resource, fix in (("num_cpus", "CPU", "lower --torch-threads and --physics-threads"),
                               ("num_gpus", "GPU", "train with --device cpu, or add a node with a GPU")):
        need = max((n[key] for n in needs.values()), default=0)
        if need > have.get(resource, 0):
            raise ConfigError(f"a run needs {need} {resource}(s) and the Ray cluster has {have.get(resource, 0):g}; "
                              f"{fix}")


def _trained(ray, ref, run: PlannedRun, root: Path, result: SweepResult, max_retries: int,
             say: Callable[[str], None]) -> None:
    try:
        outcome = ray.get(ref)
    except ray.exceptions.RayError as exc:
        reason = _reason(ray, exc, max_retries)
        record_failure(root / run.name, reason)
        result.failures[run.name] = reason
        say(f"{run.name}: failed: {reason}")
        return
    result.outcomes[run.name] = outcome
    say(f"{run.name}: " + {"skipped": f"done already (iteration {outcome.iteration}); skipped",
                           "created": f"trained to iteration {outcome.iteration}",
                           "resumed": f"resumed from iteration {outcome.start}, trained to {outcome.iteration}",
                           "restarted": f"no checkpoint yet: started over, trained to {outcome.iteration}",
                           }[outcome.action])


def _reported(ray, ref, terrain: str, result: SweepResult, max_retries: int, say: Callable[[str], None]) -> None:
    try:
        outcome = ray.get(ref)
    except ray.exceptions.RayError as exc:
        reason = _reason(ray, exc, max_retries)
        result.failures[f"report {terrain}"] = reason
        say(f"report {terrain}: failed: {reason}")
        return
    result.reports.append(outcome)
    partial = f" (partial: {len(outcome.missing)} planned run(s) missing)" if outcome.missing else ""
    if outcome.path is None:
        say(f"report {terrain}: no run of this terrain is done; no report (one already there is an earlier sweep's)")
    else:
        say(f"report {terrain}: {'wrote' if outcome.written else 'up to date:'} {outcome.path}{partial}")


def _reason(ray, exc: Exception, max_retries: int) -> str:
    """A failed task's reason in one line: what the task raised, or how its worker was lost."""
    if isinstance(exc, ray.exceptions.RayTaskError) and exc.cause is not None:
        return one_line(exc.cause)
    first = (str(exc).strip().splitlines() or [""])[0]
    return f"{type(exc).__name__} after {max_retries + 1} attempt(s): {first}"
