"""Every table and figure of docs/results/ written from the saved evaluations it names (SPEC Sec. 6, paper Sec. IV).

The reports (`quietpaw report`: Tables I and II, the knob per speed, Figs. 3 and 6, the epsilon curves)
and the summary tables of docs/results/summary.md are made from the eval.csv files under docs/results/
in a few seconds each, so no table there is edited by hand. `--check` writes them into a temporary
folder and names every committed file that differs. `--simulate` also reruns the simulations behind
the tables that have no saved inputs (transfer.md, governor.md, governor-conc.md: minutes on 2 cores).

    python benchmarks/results.py [--check] [--simulate] [--out docs/results]
"""

from __future__ import annotations

import argparse
import filecmp
import math
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from quietpaw.config import atomic_write_bytes
from quietpaw.evaluation.report import (
    METHODS,
    TABLE2_SCALE,
    EvalRow,
    load_eval,
    markdown_table,
    per_seed_front_metrics,
    seed_average,
    write_report,
)

RESULTS = Path("docs/results")
EVAL = RESULTS / "eval"
# Each report's folder under docs/results/ and the evaluations it is made from (paths from the repository root).
REPORTS: dict[str, tuple[Path, ...]] = {
    ".": (EVAL / "cncp-flat-s0", EVAL / "conc-flat-s0", EVAL / "rc-flat-s0"),
    "shipped": (RESULTS / "shipped/eval",),
    "rough": (RESULTS / "rough/eval/flat-600", RESULTS / "rough/eval/rough-600"),
    "rough/1000": (EVAL / "cncp-flat-s0", EVAL / "conc-flat-s0", RESULTS / "rough/1000/eval/rough-1000"),
    "rough-40m-field": (RESULTS / "rough/eval/flat-600", RESULTS / "rough-40m-field/eval/rough-600"),
    "monotone": (RESULTS / "monotone/eval/best",),
    "monotone/last-checkpoints": (RESULTS / "monotone/eval/last",),
}
# summary.md: one table per title, one column per (label, evaluation folder).
SUMMARY: dict[str, tuple[tuple[str, Path], ...]] = {
    "Flat ground: CNCP, CONC and R&C at 1000 iterations (24.6M samples), and the shipped CNCP (41.8M)": (
        ("CNCP", EVAL / "cncp-flat-s0"), ("CONC", EVAL / "conc-flat-s0"), ("R&C", EVAL / "rc-flat-s0"),
        ("shipped CNCP", RESULTS / "shipped/eval")),
    "Rough ground: CNCP and CONC trained and evaluated there, 1000 iterations": (
        ("rough-trained", RESULTS / "rough/1000/eval/rough-1000"),),
    "Rough ground at 600 iterations: each run on the ground it was not trained on": (
        ("flat-trained, on rough", RESULTS / "rough/eval/flat-600-on-rough"),
        ("rough-trained, on flat", RESULTS / "rough/eval/rough-600-on-flat")),
}
KNOB_VX = 1.0  # m/s, the speed of the knob's headline number
QUIETPAW = str(Path(sys.executable).with_name("quietpaw"))
# The tables with no saved inputs: the command that writes them into {tmp}, and which of its files go where.
SIMULATED: tuple[tuple[str, dict[str, str]], ...] = (
    (f"{QUIETPAW} sim2sim policies/cncp-flat --compare --vx 1.0 --duration 20 --report {{tmp}}/transfer.md",
     {"transfer.md": "transfer.md"}),
    (f"{sys.executable} benchmarks/governor.py --policy policies/cncp-flat --out {{tmp}}/cncp",
     {"cncp/governor.md": "governor.md", "cncp/hard-steps.png": "governor-hard-steps.png"}),
    (f"{sys.executable} benchmarks/governor.py --policy policies/conc-flat --db-window 2 --out {{tmp}}/conc",
     {"conc/governor.md": "governor-conc.md", "conc/hard-steps.png": "governor-conc-hard-steps.png",
      "conc/rubber-steps.png": "governor-conc-rubber-steps.png"}),
)


def _mean(rows: Sequence[EvalRow], column: str, **where: float) -> float:
    cell = [getattr(r, column) for r in rows if all(getattr(r, k) == v for k, v in where.items())]
    finite = [v for v in cell if math.isfinite(v)]
    return sum(finite) / len(finite) if finite else math.nan


def _largest_rise(rows: Sequence[EvalRow], column: str) -> float:
    """The most `column` rises as epsilon falls, over every pair of epsilons at each speed (0: never)."""
    rise = 0.0
    for vx in {r.vx for r in rows}:
        by_eps = sorted((r.epsilon, _mean(rows, column, vx=vx, epsilon=r.epsilon)) for r in rows if r.vx == vx)
        for i, (_, low) in enumerate(by_eps):
            rise = max([rise, *(low - high for _, high in by_eps[i + 1:] if math.isfinite(low - high))])
    return rise


def summary_column(rows: Sequence[EvalRow]) -> list[str]:
    """One run's column of the summary: Table I, Table II's averages, the knob and its monotonicity."""
    eps_lo, eps_hi = min(r.epsilon for r in rows), max(r.epsilon for r in rows)
    fronts = next(iter(per_seed_front_metrics(rows, ref=(1.0, 1.5)).values()))
    knob = {vx: _mean(rows, "db_a", vx=vx, epsilon=eps_hi) - _mean(rows, "db_a", vx=vx, epsilon=eps_lo)
            for vx in sorted({r.vx for r in rows})}
    stats = [seed_average(rows, c) for c in ("violation", "tracking_error", "fall_rate")]
    quiet, loud = (_mean(rows, "db_a", vx=KNOB_VX, epsilon=eps) for eps in (eps_lo, eps_hi))
    return [
        f"{stats[0].mean:.3f}" if stats[0] else "—",
        f"{stats[1].mean:.3f}" if stats[1] else "—",
        f"{TABLE2_SCALE * sum(f.hypervolume for f in fronts.values()) / len(fronts):.1f}",
        f"{TABLE2_SCALE * sum(f.sparsity_std for f in fronts.values()) / len(fronts):.2f}",
        f"{quiet:.1f} / {loud:.1f}",
        f"{knob.get(KNOB_VX, math.nan):.1f}",
        f"{min(knob.values()):.1f}-{max(knob.values()):.1f}",
        f"{_largest_rise(rows, 'cost'):.3f} / {_largest_rise(rows, 'db_a'):.2f}",
        f"{stats[2].mean:.3f}" if stats[2] else "—",
    ]


SUMMARY_ROWS = ("avg cost violation (Table I)", "avg tracking error, m/s (Table I)",
                "hypervolume, avg over speeds (x10^-2, ref (1, 1.5 m/s))", "sparsity, paper's definition (x10^-2)",
                f"mic dB(A) at {KNOB_VX:g} m/s, smallest / largest epsilon",
                f"knob at {KNOB_VX:g} m/s, dB(A)", "knob over the grid's speeds, dB(A)",
                "largest rise of c_hat / dB(A) as epsilon falls", "falls (share of episodes)")


def write_summary(path: Path) -> None:
    """summary.md: per title, a column for every run of its evaluation folders."""
    parts = ["# Summary of the saved evaluations",
             "Written by `benchmarks/results.py` from the eval.csv files named under each column: the SPEC grid "
             "(8 epsilons x 8 speeds, 4 episodes of 20 s per cell, deterministic actions, no randomization, hard "
             "floor). The knob is the simulated microphone's dB(A) at the largest epsilon minus the smallest; a rise "
             "as epsilon falls is taken over every pair of epsilons at each speed. One seed per run."]
    for title, columns in SUMMARY.items():
        header, body = [""], [[name] for name in SUMMARY_ROWS]
        for label, folder in columns:
            rows = load_eval([folder])
            for run in sorted({r.run for r in rows}, key=lambda n: list(METHODS).index(n.split("-")[0])):
                run_rows = [r for r in rows if r.run == run]
                name = label if len({r.run for r in rows}) == 1 else f"{METHODS[run_rows[0].method].label} ({label})"
                header.append(f"{name}: `{folder.relative_to(RESULTS)}`")
                for line, cell in zip(body, summary_column(run_rows)):
                    line.append(cell)
        parts += [f"## {title}", markdown_table(header, body)]
    atomic_write_bytes(path, ("\n\n".join(parts) + "\n").encode())


def write_all(out: Path, simulate: bool) -> None:
    """Every report and the summary under `out` (laid out as docs/results/), the simulations too if asked."""
    for folder, inputs in REPORTS.items():
        write_report(inputs, out / folder)
    write_summary(out / "summary.md")
    if simulate:
        with tempfile.TemporaryDirectory() as tmp:
            for command, files in SIMULATED:
                subprocess.run(command.format(tmp=tmp).split(), check=True)
                for src, dst in files.items():
                    shutil.copyfile(Path(tmp) / src, out / dst)


def differing(written: Path, committed: Path) -> list[str]:
    """The files under `written` that are missing under `committed` or differ from it byte for byte."""
    stale = []
    for path in sorted(p for p in written.rglob("*") if p.is_file()):
        theirs = committed / path.relative_to(written)
        if not theirs.is_file() or not filecmp.cmp(path, theirs, shallow=False):
            stale.append(str(path.relative_to(written)))
    return stale


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="results.py", description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="write into a temporary folder and list the committed files that differ (exit 1 if any)")
    parser.add_argument("--simulate", action="store_true",
                        help="also rerun the simulations of transfer.md and the governor tables (minutes)")
    parser.add_argument("--out", type=Path, default=RESULTS, help="where to write (default: docs/results)")
    args = parser.parse_args(argv)
    if not args.check:
        write_all(args.out, args.simulate)
        print(f"wrote {len(REPORTS)} reports and summary.md under {args.out}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        write_all(Path(tmp), args.simulate)
        stale = differing(Path(tmp), args.out)
    for name in stale:
        print(f"differs from what its inputs give: {args.out / name}")
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
