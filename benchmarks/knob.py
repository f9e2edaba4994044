"""The noise knob's acceptance measurement for one conditioned policy: epsilon 0 against 1.

    python benchmarks/knob.py POLICY [--export DIR] [--grid-csv EVAL_CSV] [--episodes K] [--out DIR]

POLICY is a training run directory or a shipped policy directory; its export (policy.onnx,
for the full-model check) is POLICY itself when it holds one, else --export. It measures

1. at 1 m/s on scene_mjx (the training model; deterministic actions, no randomization,
   K episodes of 20 s per epsilon): the simulated microphone's L_Aeq, the cost's own level
   (c_hat in dB below E_ref), the mean normal touchdown speed, tracking error and falls at
   epsilon 0, 0.25, 0.5, 0.75 and 1;
2. the same two ends on the full scene.xml through the deploy contract (`quietpaw sim2sim`,
   one 20 s run each);
3. with --grid-csv (a `quietpaw eval` table of the SPEC grid), whether at every speed c_hat
   and dB(A) never rise as epsilon falls (tolerances 0.02 and 0.5 dB) and no cell falls.

and prints each of those 12 criteria with its value and PASS or FAIL; the numbers go to
OUT/knob.json. Beside them, counted apart, the recipe's own (SPEC Sec. 9): the knob at matched
speed (epsilon 0 commanded at 1 m/s against epsilon 1 commanded to epsilon 0's achieved speed, at
least 5 dB(A) quieter), the quiet end no louder than 75.9 dB(A) at 1 m/s, epsilon 0's tracking at
most 0.25 m/s there and (with --grid-csv) at most 0.30 m/s from 0.5 to 1.5 m/s.
"""

from __future__ import annotations

import argparse
import math
from collections import defaultdict
from pathlib import Path

from quietpaw.cli import run_script
from quietpaw.config import save_json
from quietpaw.deploy.contract import load_exported
from quietpaw.deploy.sim2sim import transfer_table
from quietpaw.evaluation.report import read_eval_csv
from quietpaw.evaluation.rollout_grid import GridConfig, evaluate_runs

EPSILONS = (0.0, 0.25, 0.5, 0.75, 1.0)
COST_TOL, DB_TOL = 0.02, 0.5  # monotonicity tolerances: c_hat, dB(A)
QUIET_END_DB_A = 75.9  # epsilon 0 at 1 m/s of the policy shipped from four chained runs: the recipe's ceiling


def check(results: list, name: str, value: float, ok: bool) -> None:
    results.append({"criterion": name, "value": value, "pass": bool(ok)})
    print(f"{'PASS' if ok else 'FAIL'}  {name}: {value:.3g}")


def mjx_knob(policy: str, out: Path, episodes: int, results: list, recipe: list) -> list[dict]:
    grid = GridConfig(epsilons=EPSILONS, speeds=(1.0,), episodes=episodes, checkpoint="best", cost_form="acoustic")
    rows = evaluate_runs([policy], out / "vx1", grid, force=True, progress=False).rows
    by_eps = {r["epsilon"]: r for r in rows}
    lo, hi = by_eps[0.0], by_eps[1.0]
    print("| epsilon | c_hat | level (dB re E_ref) | mic dB(A) | touchdown (m/s) | tracking (m/s) | speed (m/s) | "
          "falls |")
    for r in rows:
        print(f"| {r['epsilon']:g} | {r['cost']:.3f} | {r['cost_db']:.1f} | {r['db_a']:.1f} | "
              f"{r['touchdown_speed']:.2f} | {r['tracking_error']:.3f} | {r['speed']:.2f} | {r['fall_rate']:.2f} |")
    mic = hi["db_a"] - lo["db_a"]
    level = hi["cost_db"] - lo["cost_db"]
    check(results, "scene_mjx 1 m/s: mic dB(A), epsilon 1 minus epsilon 0 (>= 8)", mic, mic >= 8.0)
    check(results, "scene_mjx 1 m/s: |level drop - mic drop| dB (<= 2)", abs(level - mic), abs(level - mic) <= 2.0)
    drop = 1.0 - lo["touchdown_speed"] / hi["touchdown_speed"]
    check(results, "scene_mjx 1 m/s: touchdown speed reduction (>= 0.40)", drop, drop >= 0.40)
    check(results, "scene_mjx 1 m/s: tracking error at epsilon 1, m/s (<= 0.15)", hi["tracking_error"],
          hi["tracking_error"] <= 0.15)
    check(results, "scene_mjx 1 m/s: tracking error at epsilon 0, m/s (<= 0.30)", lo["tracking_error"],
          lo["tracking_error"] <= 0.30)
    falls = max(r["fall_rate"] for r in rows)
    check(results, "scene_mjx 1 m/s: fall rate, worst epsilon (0)", falls, falls == 0.0)
    matched = matched_speed_knob(policy, out, episodes, lo)
    rows.append(matched)
    gap = matched["db_a"] - lo["db_a"]
    check(recipe, f"matched speed: epsilon 1 at epsilon 0's achieved {lo['speed']:.2f} m/s minus epsilon 0 at 1 m/s, "
          "dB(A) (>= 5)", gap, gap >= 5.0)
    check(recipe, f"scene_mjx 1 m/s: epsilon 0 dB(A) (<= {QUIET_END_DB_A})", lo["db_a"], lo["db_a"] <= QUIET_END_DB_A)
    check(recipe, "scene_mjx 1 m/s: tracking error at epsilon 0, m/s (<= 0.25)", lo["tracking_error"],
          lo["tracking_error"] <= 0.25)
    return rows


def matched_speed_knob(policy: str, out: Path, episodes: int, quiet: dict) -> dict:
    """Epsilon 1 commanded to the speed the quiet end achieved (part of its quiet is being slower)."""
    speed = round(max(quiet["speed"], 0.05), 2)
    grid = GridConfig(epsilons=(1.0,), speeds=(speed,), episodes=episodes, checkpoint="best", cost_form="acoustic")
    (row,) = evaluate_runs([policy], out / "matched", grid, force=True, progress=False).rows
    print(f"matched speed: epsilon 1 commanded to {speed:g} m/s: {row['db_a']:.1f} dB(A), achieved "
          f"{row['speed']:.2f} m/s (epsilon 0 at 1 m/s: {quiet['db_a']:.1f} dB(A) at {quiet['speed']:.2f} m/s)")
    return {**row, "matched_to": "epsilon 0 at 1 m/s"}


def full_model_knob(export: str, results: list) -> list[dict]:
    rows = [r for r in transfer_table(load_exported(export), epsilons=(0.0, 1.0), vx=1.0)
            if r["model"].startswith("scene.xml")]
    by_eps = {r["epsilon"]: r for r in rows}
    mic = by_eps[1.0]["db_a"] - by_eps[0.0]["db_a"]
    check(results, "scene.xml sim2sim 1 m/s: mic dB(A), epsilon 1 minus epsilon 0 (>= 6)", mic, mic >= 6.0)
    check(results, "scene.xml sim2sim 1 m/s: falls", sum(r["fell"] for r in rows), not any(r["fell"] for r in rows))
    return rows


def grid_monotone(eval_csv: str, results: list, recipe: list) -> None:
    cells = defaultdict(list)
    for row in read_eval_csv(Path(eval_csv)):
        cells[(row.run, row.vx)].append(row)
    worst_cost = worst_db = 0.0
    for rows in cells.values():
        rows.sort(key=lambda r: r.epsilon)
        for i, a in enumerate(rows):  # a: the lower epsilon; its noise must not exceed any higher epsilon's
            for b in rows[i + 1:]:
                worst_cost = max(worst_cost, a.cost - b.cost)
                if math.isfinite(a.db_a) and math.isfinite(b.db_a):
                    worst_db = max(worst_db, a.db_a - b.db_a)
    every = [r for rows in cells.values() for r in rows]
    sems = [r.cost_std / math.sqrt(r.episodes) for r in every]  # NaN (a column missing) fails the check
    falls = [r.fall_rate for r in every]
    check(results, f"grid: largest rise of c_hat as epsilon falls (<= {COST_TOL})", worst_cost, worst_cost <= COST_TOL)
    check(results, f"grid: largest rise of dB(A) as epsilon falls (<= {DB_TOL})", worst_db, worst_db <= DB_TOL)
    check(results, f"grid: largest std of the mean of c_hat (< {COST_TOL})", max(sems),
          all(sem < COST_TOL for sem in sems))
    check(results, "grid: worst fall rate", max(falls), all(f == 0.0 for f in falls))
    quiet = [r.tracking_error for r in every if r.epsilon == 0.0 and 0.5 <= r.vx <= 1.5]
    check(recipe, "grid: worst tracking error at epsilon 0 from 0.5 to 1.5 m/s (<= 0.30)", max(quiet, default=math.nan),
          bool(quiet) and max(quiet) <= 0.30)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("policy", help="training run directory or shipped policy directory")
    p.add_argument("--export", help="exported policy directory (default: POLICY when it holds policy.onnx)")
    p.add_argument("--grid-csv", help="a `quietpaw eval` eval.csv of the SPEC grid to check for monotonicity")
    p.add_argument("--episodes", type=int, default=8, help="episodes per epsilon at 1 m/s (default: 8)")
    p.add_argument("--out", default="eval/knob", help="output folder (default: eval/knob)")
    args = p.parse_args(argv)
    out = Path(args.out)
    export = args.export or (args.policy if (Path(args.policy) / "policy.onnx").exists() else None)
    results: list[dict] = []
    recipe: list[dict] = []
    record = {"policy": args.policy, "mjx_vx1": mjx_knob(args.policy, out, args.episodes, results, recipe)}
    if export:
        record["full_vx1"] = full_model_knob(export, results)
    else:
        print("skipped the full-model check: no export (pass --export DIR)")
    if args.grid_csv:
        grid_monotone(args.grid_csv, results, recipe)
    record["criteria"], record["recipe_criteria"] = results, recipe
    save_json(out / "knob.json", record)
    print(f"{sum(r['pass'] for r in results)}/{len(results)} criteria pass, and {sum(r['pass'] for r in recipe)}/"
          f"{len(recipe)} of the recipe's; numbers in {out / 'knob.json'}")
    return 0 if all(r["pass"] for r in results) else 1


if __name__ == "__main__":
    run_script(main, "knob.py")
