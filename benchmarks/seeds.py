"""The recipe over seeds: each run's selected checkpoint, how settled its knob is, and the spread.

    python benchmarks/seeds.py RUN_DIR [RUN_DIR ...] [--last 6]

For each run directory (one seed of one config), from its probe.csv and metrics.csv alone:
the checkpoint best.pt holds (the first lowest probe score, `quietpaw.learn.runner`), its knob
at the probe's speed on the training model and on the elliptic cone (dB(A), epsilon 1 minus 0),
epsilon 0's level and tracking error there, the worst cell's tracking error, the gates it
failed, the samples and wall time from the start to that checkpoint, and the std of the knob
over the run's last `--last` probes (every 50 iterations: six is its last 300). Then the mean
and std over the runs and the median run by knob width, the one to ship.
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path

from quietpaw.cli import run_script

GATES = ("falls", "tracking", "monotone")


def _rows(path: Path) -> list[dict[str, float]]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (a run directory with at least one checkpoint?)")
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items() if v != ""} for row in csv.DictReader(f)]


def seed_summary(run_dir: Path, last: int) -> dict:
    """One run's selected checkpoint and the spread of its last `last` probes' knob."""
    probes = _rows(run_dir / "probe.csv")
    if not probes:
        raise ValueError(f"{run_dir}/probe.csv: no probe rows (no checkpoint yet)")
    best = min(probes, key=lambda r: r["probe_score"])  # min keeps the first of equals, as the runner
    wall = {int(r["iteration"]): r["wall_s"] for r in _rows(run_dir / "metrics.csv")}
    tail = [r["probe_knob_mjx_db"] for r in probes[-last:]]
    return {"run": run_dir.name, "iteration": int(best["iteration"]), "env_steps": best["env_steps"],
            "wall_min": wall.get(int(best["iteration"]), float("nan")) / 60,
            "knob_mjx": best["probe_knob_mjx_db"], "knob_cone": best["probe_knob_cone_db"],
            "quiet_db_a": best["probe_quiet_db_a"], "quiet_tracking": best["probe_quiet_tracking_error"],
            "worst_tracking": best["probe_worst_tracking_error"],
            "failed": [g for g in GATES if best[f"probe_gate_{g}"] < 0.5],
            "settle_std": statistics.pstdev(tail) if len(tail) > 1 else float("nan"), "settle_n": len(tail)}


def median_run(summaries: list[dict]) -> dict:
    """The run whose knob width (the training model's) is the median; the lower middle of an even count."""
    ranked = sorted(summaries, key=lambda s: s["knob_mjx"])
    return ranked[(len(ranked) - 1) // 2]


def _mean_std(values: list[float]) -> str:
    return f"{statistics.mean(values):.2f} ± {statistics.stdev(values) if len(values) > 1 else 0.0:.2f}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", help="run directories (one per seed)")
    p.add_argument("--last", type=int, default=6, help="probes the settling std is taken over (default 6)")
    args = p.parse_args(argv)
    if args.last < 2:
        raise ValueError(f"--last {args.last}: expected at least 2 probes for a std")
    summaries = [seed_summary(Path(run), args.last) for run in args.runs]
    print("| run | best.pt iteration | samples | wall min | knob mjx / cone dB(A) | eps 0 dB(A), tracking m/s "
          f"| worst tracking m/s | gates failed | knob std, last {args.last} probes |")
    print("|---|---|---|---|---|---|---|---|---|")
    for s in summaries:
        print(f"| {s['run']} | {s['iteration']} | {s['env_steps'] / 1e6:.1f}M | {s['wall_min']:.1f} "
              f"| {s['knob_mjx']:.1f} / {s['knob_cone']:.1f} | {s['quiet_db_a']:.1f}, {s['quiet_tracking']:.2f} "
              f"| {s['worst_tracking']:.2f} | {', '.join(s['failed']) or 'none'} "
              f"| {s['settle_std']:.2f} (of {s['settle_n']}) |")
    print(f"\nmean ± std over {len(summaries)}: knob {_mean_std([s['knob_mjx'] for s in summaries])} dB(A) on "
          f"the training model, {_mean_std([s['knob_cone'] for s in summaries])} on the elliptic cone; "
          f"eps 0 {_mean_std([s['quiet_db_a'] for s in summaries])} dB(A)")
    print(f"median run by knob width: {median_run(summaries)['run']}")
    return 0


if __name__ == "__main__":
    run_script(main, "seeds.py")
