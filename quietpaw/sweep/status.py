"""The state of each planned run, read from its run directory (`quietpaw sweep status`); the first that holds:

    running      another process holds the run's lock (RUN/.lock, `learn.runner.RunLock`)
    failed       its last task failed for good: the sweep's failure record, RUN/sweep-failure.json,
                 holds the one-line reason until the next sweep submits the run again
    done         its last.pt is at the planned iteration (or beyond): the sweep's criterion of a
                 finished run (last.pt is written atomically after the final iteration's row of
                 metrics.csv, so a run killed in between is not taken for finished)
    interrupted  it has run files: stopped mid-way, resumed by the next sweep
    pending      planned (ROOT/sweep.json), no run files yet
"""

from __future__ import annotations

import csv
import fcntl
import os
import time
from dataclasses import dataclass
from pathlib import Path

from quietpaw.config import load_json, save_json
from quietpaw.learn.runner import LOCK_FILE, read_holder
from quietpaw.sweep.plan import SweepPlan

FAILURE_FILE = "sweep-failure.json"  # RUN/sweep-failure.json: why the run's last task failed


@dataclass(frozen=True)
class RunStatus:
    """One row of `quietpaw sweep status`."""

    name: str
    state: str  # pending, running, done, failed or interrupted
    planned: int  # the iteration count the plan trains it to
    iteration: int | None  # the last row of metrics.csv
    checkpoint: int | None  # the iteration of last.pt
    wall_s: float | None  # training time so far (metrics.csv, over all its resumes)
    note: str = ""  # failed: the reason; running: the lock's holder


def lock_holder(run_dir: Path) -> str | None:
    """Who holds the run's lock (its pid, host and start, as `RunLock` wrote them), or None when it is free.
    Tried with a non-blocking shared flock on a descriptor of its own, released at once; flock is per open
    file, so a lock this process holds through another descriptor counts as held too."""
    try:
        fd = os.open(run_dir / LOCK_FILE, os.O_RDONLY)
    except FileNotFoundError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return read_holder(fd)
    finally:
        os.close(fd)  # drops the shared lock, if it was taken
    return None


def checkpoint_iteration(run_dir: Path) -> int | None:
    """The iteration of RUN/last.pt, None without one; CheckpointError when it is unreadable."""
    from quietpaw.policy.checkpoint import load_checkpoint

    path = run_dir / "last.pt"
    return int(load_checkpoint(path)["iteration"]) if path.is_file() else None


def finished(checkpoint: int | None, iterations: int) -> bool:
    """Whether a run whose last.pt is at `checkpoint` (None: none yet) is done at `iterations`."""
    return checkpoint is not None and checkpoint >= iterations


def metrics_progress(run_dir: Path) -> tuple[int | None, float | None]:
    """The iteration and wall time (s) of metrics.csv's last row; (None, None) without rows."""
    path = run_dir / "metrics.csv"
    if not path.is_file():
        return None, None
    with open(path, newline="") as f:
        last = None
        for row in csv.DictReader(f):
            last = row
    if last is None or not (last.get("iteration") or "").isdigit():
        return None, None
    return int(last["iteration"]), float(last["wall_s"])


def record_failure(run_dir: Path, reason: str) -> None:
    save_json(run_dir / FAILURE_FILE, {"reason": reason, "time": time.strftime("%Y-%m-%d %H:%M:%S")})


def clear_failure(run_dir: Path) -> None:
    (run_dir / FAILURE_FILE).unlink(missing_ok=True)


def failure_reason(run_dir: Path) -> str | None:
    path = run_dir / FAILURE_FILE
    return str(load_json(path)["reason"]) if path.is_file() else None


def run_status(run_dir: Path, iterations: int) -> RunStatus:
    """The state of the run in `run_dir`, planned to `iterations` (module docstring)."""
    from quietpaw.policy.checkpoint import CheckpointError

    iteration, wall_s = metrics_progress(run_dir)
    note = ""
    try:
        checkpoint = checkpoint_iteration(run_dir)
    except CheckpointError as exc:
        checkpoint, note = None, str(exc)
    holder = lock_holder(run_dir) if run_dir.is_dir() else None
    reason = failure_reason(run_dir)
    if holder is not None:
        state, note = "running", holder
    elif reason is not None:
        state, note = "failed", reason
    elif finished(checkpoint, iterations):
        state = "done"
    elif iteration is not None or checkpoint is not None or (run_dir / "config.json").is_file():
        state = "interrupted"
    else:
        state = "pending"
    return RunStatus(run_dir.name, state, iterations, iteration, checkpoint, wall_s, note)


def sweep_status(root: Path, plan: SweepPlan) -> list[RunStatus]:
    return [run_status(root / run.name, plan.iterations_of(run)) for run in plan.runs]


def status_table(rows: list[RunStatus]) -> str:
    """The rows as a markdown table, then the count per state."""
    lines = ["| run | state | iteration | last checkpoint | wall time | note |", "|---|---|---|---|---|---|"]
    for r in rows:
        iteration = "—" if r.iteration is None else f"{r.iteration}/{r.planned}"
        checkpoint = "—" if r.checkpoint is None else r.checkpoint
        lines.append(f"| {r.name} | {r.state} | {iteration} | {checkpoint} | {duration_text(r.wall_s)} | "
                     f"{r.note.replace('|', '/')} |")
    counts = {state: sum(r.state == state for r in rows) for state in dict.fromkeys(r.state for r in rows)}
    lines.append("\n" + ", ".join(f"{n} {state}" for state, n in counts.items()) + f" of {len(rows)} planned runs")
    return "\n".join(lines)


def duration_text(seconds: float | None) -> str:
    if seconds is None:
        return "—"
    minutes, s = divmod(int(round(seconds)), 60)
    return f"{minutes // 60}:{minutes % 60:02d}:{s:02d}"
