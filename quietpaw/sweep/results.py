"""A terrain's evaluation and report once its runs have finished (paper Tables I, II and Fig. 3).

The terrain's finished runs are evaluated by `quietpaw eval`'s library call, `evaluate_runs`: the
conditioned ones on the plan's epsilon grid into ROOT/report/TERRAIN/eval/conditioned/, the others
at their own epsilon (saferl) or none (morl, ppo) into .../eval/unconditioned/ (one call cannot do
both). `quietpaw report`'s `write_report` turns them into ROOT/report/TERRAIN/report.md (every
aggregate per seed first, then mean ± std over seeds) and its figures. A header names what went
in; a run of the plan that is not done is listed there as missing, with why, and is in no mean.
ROOT/report/TERRAIN/sweep-inputs.json records the inputs: a sweep that finds the same runs at the
same checkpoints, to be evaluated the same way, leaves the report as it is.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from quietpaw.config import load_json, save_json, to_dict
from quietpaw.evaluation.report import TERRAINS
from quietpaw.policy.methods import METHODS
from quietpaw.sweep.plan import SweepPlan
from quietpaw.sweep.status import checkpoint_iteration, failure_reason, finished

REPORT_DIR = "report"  # ROOT/report/TERRAIN/
INPUTS_FILE = "sweep-inputs.json"


@dataclass(frozen=True)
class ReportOutcome:
    terrain: str
    path: Path | None  # report.md; None when no run of the terrain is done (an earlier sweep's may be there)
    written: bool  # False: the report was up to date (or there is none)
    runs: int  # runs in it
    missing: dict[str, str]  # planned runs left out -> why


def report_terrain(root: str, plan: SweepPlan, terrain: str, threads: int) -> ReportOutcome:
    """Evaluate the done runs of `terrain` and write its report (module docstring), with `threads` torch
    and physics threads."""
    import torch

    from quietpaw.evaluation.report import REPORT_NAME, write_report
    from quietpaw.evaluation.rollout_grid import evaluate_runs

    base = Path(root)
    out = base / REPORT_DIR / terrain
    planned = [run for run in plan.runs if run.terrain == terrain]
    failed = {run.name: reason for run in planned if (reason := failure_reason(base / run.name)) is not None}
    checkpoints = {run.name: checkpoint_iteration(base / run.name) for run in planned if run.name not in failed}
    runs = [run for run in planned
            if run.name in checkpoints and finished(checkpoints[run.name], plan.iterations_of(run))]
    missing = {run.name: f"failed: {failed[run.name]}" if run.name in failed else "not finished"
               for run in planned if run not in runs}
    if not runs:
        return ReportOutcome(terrain, None, False, 0, missing)
    inputs = json.loads(json.dumps({"runs": {run.name: checkpoints[run.name] for run in runs},
                                    "missing": missing, "evaluation": to_dict(plan.evaluation)}))
    report = out / REPORT_NAME
    if report.is_file() and (out / INPUTS_FILE).is_file() and load_json(out / INPUTS_FILE) == inputs:
        return ReportOutcome(terrain, report, False, len(runs), missing)
    torch.set_num_threads(threads)
    eval_dirs = []
    for group, conditioned in (("conditioned", True), ("unconditioned", False)):
        members = [base / run.name for run in runs if METHODS[run.method].conditioned == conditioned]
        if members:
            eval_dirs.append(out / "eval" / group)
            evaluate_runs(members, eval_dirs[-1], plan.evaluation.grid(conditioned, terrain, threads), force=True,
                          progress=False, on_warning=lambda text: print(f"eval {terrain}: warning: {text}"))
    report = write_report(eval_dirs, out, preface=_header(terrain, len(planned), missing))
    save_json(out / INPUTS_FILE, inputs)
    return ReportOutcome(terrain, report, True, len(runs), missing)


def _header(terrain: str, planned: int, missing: dict[str, str]) -> str:
    """What of the sweep is in the report: all its planned runs, or which are missing and why."""
    ground = f"{TERRAINS[terrain].lower()} terrain"
    if not missing:
        return f"Sweep, {ground}: all {planned} planned runs."
    left_out = "; ".join(f"{name} ({why})" for name, why in missing.items())
    return (f"**Partial report — {ground}: {len(missing)} of {planned} planned runs are missing** and are in no "
            f"table, mean or figure: {left_out}.")
