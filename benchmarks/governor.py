"""Acceptance of the noise governor in simulation (docs/deployment.md, "Noise governor"), on any exported policy.

Per floor (default: hard and rubber, the hardest and a soft covering of the simulated microphone):
1. calibrate-surface: epsilon 0, 0.5, 1 at 0.5, 1.0, 1.5 m/s, 5 s heard per point;
2. hold: 1.0 m/s, the target in the middle of the calibrated knob there;
3. steps: the speed request stepping 0.5, 1.5, 0.5, 1.5 m/s, 10 s each; the target in the middle of
   the overlap of the knobs at 0.5 and 1.5 m/s when they overlap (then no slowdown is needed), else in
   the middle of the 0.5 m/s knob with --allow-slowdown (the governor slows the 1.5 m/s segments);
4. unreachable: 1.5 m/s, the target 5 dB under epsilon 0's calibrated level, with and without
   --allow-slowdown.
Settling is the time from the start of a segment (for the first: the first whole level window) after
which the level stays within 1.5 dB of the target to the segment's end. Writes governor.md (the
table), one CSV and one Fig. 5-style plot per run into --out.

    python benchmarks/governor.py [--policy policies/cncp-flat] [--surfaces hard rubber] [--db-window S] [--out DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from quietpaw.deploy.contract import load_exported
from quietpaw.deploy.governor import GovernorConfig
from quietpaw.deploy.governor_plot import plot_governed
from quietpaw.deploy.level_model import LevelModel
from quietpaw.deploy.sim2sim import Sim2Sim, Sim2SimConfig, parse_schedule
from quietpaw.deploy.surface_sweep import SweepConfig, calibrate_surface

BAND_DB = 1.5
SETTLE_S = 2.0  # the microphone listens from 2 s; its first whole window ends one window later
WINDOW_S = 1.0  # the default sliding window of the level, s (--db-window)
SEGMENT_S = 10.0


def settling(log: dict, target: float, start: float, end: float) -> tuple[float, float]:
    """(seconds from `start` until the level stays within BAND_DB of `target` up to `end`, or NaN if never;
    the largest |level - target| after that, dB)."""
    part = (log["t"] > start) & (log["t"] <= end)
    t, err = log["t"][part], np.abs(log["level_db"][part] - target)
    off = np.flatnonzero(~(err <= BAND_DB))
    if off.size == len(t):
        return float("nan"), float(np.nanmin(err))
    first = 0 if off.size == 0 else off[-1] + 1
    return float(t[first] - start), float(err[first:].max())


def run(policy, surface: str, floor: LevelModel, target: float, out: Path, name: str, schedule: str,
        window: float, slowdown: bool = False) -> dict:
    duration = max(t for t, _ in parse_schedule(schedule)) + SEGMENT_S
    cfg = Sim2SimConfig(duration_s=duration, settle_s=SETTLE_S, db_window_s=window, surface=surface,
                        vx_schedule=parse_schedule(schedule), governor=GovernorConfig(target, allow_slowdown=slowdown),
                        floor_calibration=floor)
    result = Sim2Sim(policy, cfg).run()
    result.write_csv(out / f"{surface}-{name}.csv")
    log = result.columns()
    plot_governed(log, out / f"{surface}-{name}.png", f"{policy.directory.name} on {surface}: {name}, target "
                  f"{target:.1f} dB(A){', slowdown allowed' if slowdown else ''}")
    segments = []
    for t0, v in parse_schedule(schedule):
        start = max(t0, SETTLE_S + window)
        end = t0 + SEGMENT_S
        seconds, worst = settling(log, target, start, end)
        part = (log["t"] > start) & (log["t"] <= end)
        segments.append({"vx": v, "settle_s": seconds, "worst_db": worst,
                         "eps": (float(log["epsilon"][part].min()), float(log["epsilon"][part].max())),
                         "vx_cmd": (float(log["vx_cmd"][part].min()), float(log["vx_cmd"][part].max())),
                         "level": (float(np.min(log["level_db"][part])), float(np.max(log["level_db"][part]))),
                         "unreachable": bool(log["unreachable"][part].any())})
    return {"name": name, "target": target, "slowdown": slowdown, "fell": result.fell, "segments": segments,
            "events": result.governor_events}


def floor_rows(policy, surface: str, out: Path, window: float) -> tuple[LevelModel, list[dict]]:
    floor = calibrate_surface(policy, SweepConfig(base=Sim2SimConfig(duration_s=8.0, settle_s=SETTLE_S,
                                                                     db_window_s=window, surface=surface)))
    floor.save(out / f"floor-{surface}.json")
    low = max(floor.level(0, 0.5), floor.level(0, 1.5))  # a target both speeds reach lies in [low, high]
    high = min(floor.level(1, 0.5), floor.level(1, 1.5))
    steps_target, steps_slowdown = ((low + high) / 2, False) if low < high else (
        (floor.level(0, 0.5) + floor.level(1, 0.5)) / 2, True)
    unreachable = floor.level(0, 1.5) - 5.0
    runs = [run(policy, surface, floor, (floor.level(0, 1.0) + floor.level(1, 1.0)) / 2, out, "hold", "0:1.0", window),
            run(policy, surface, floor, steps_target, out, "steps", "0:0.5,10:1.5,20:0.5,30:1.5", window,
                steps_slowdown),
            run(policy, surface, floor, unreachable, out, "unreachable", "0:1.5", window),
            run(policy, surface, floor, unreachable, out, "unreachable-slowdown", "0:1.5", window, True)]
    return floor, runs


def markdown(policy_name: str, floors: list[tuple[str, LevelModel, list[dict]]], window: float) -> str:
    lines = [f"Noise governor on `{policy_name}` (sim2sim, scene.xml, dt 0.002 s; simulated microphone, "
             f"{window:g} s window, listening from {SETTLE_S:g} s)", "",
             "| floor | calibrated L(eps 0 / 1) at 0.5, 1.0, 1.5 m/s (dB(A)) | fit rms (dB) |", "|---|---|---|"]
    for surface, floor, _ in floors:
        levels = ", ".join(f"{floor.level(0, v):.1f} / {floor.level(1, v):.1f}" for v in (0.5, 1.0, 1.5))
        lines.append(f"| {surface} | {levels} | {floor.rms_residual_db:.2f} |")
    lines += ["", "| floor | run | target (dB(A)) | slowdown | segment vx (m/s) | settled within 1.5 dB after (s) | "
              "worst after (dB) | level (dB(A)) | epsilon | vx commanded (m/s) | unreachable reported | fell |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for surface, _, runs in floors:
        for r in runs:
            for s in r["segments"]:
                settle = "never" if np.isnan(s["settle_s"]) else f"{s['settle_s']:.1f}"
                lines.append(f"| {surface} | {r['name']} | {r['target']:.1f} | {'yes' if r['slowdown'] else 'no'} | "
                             f"{s['vx']:g} | {settle} | {s['worst_db']:.2f} | {s['level'][0]:.1f}-{s['level'][1]:.1f}"
                             f" | {s['eps'][0]:.2f}-{s['eps'][1]:.2f} | {s['vx_cmd'][0]:.2f}-{s['vx_cmd'][1]:.2f} | "
                             f"{'yes' if s['unreachable'] else 'no'} | {'yes' if r['fell'] else 'no'} |")
    lines += ["", "Governor reports:", ""]
    for surface, _, runs in floors:
        for r in runs:
            lines += [f"- {surface} {r['name']}: {t:.2f} s {what}" for t, what in r["events"]]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="policies/cncp-flat", help="exported policy directory")
    parser.add_argument("--surfaces", nargs="+", default=["hard", "rubber"])
    parser.add_argument("--out", default="governor-bench", help="output folder (default: governor-bench)")
    parser.add_argument("--db-window", type=float, default=WINDOW_S, help="the level's sliding window, s (default: 1)")
    args = parser.parse_args()
    if not args.db_window > 0:
        parser.error(f"--db-window {args.db_window}: expected a window longer than 0 s")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    policy = load_exported(args.policy)
    floors = []
    for surface in args.surfaces:
        floor, runs = floor_rows(policy, surface, out, args.db_window)
        floors.append((surface, floor, runs))
    text = markdown(args.policy, floors, args.db_window)
    (out / "governor.md").write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
