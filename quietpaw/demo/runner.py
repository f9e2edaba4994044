"""`quietpaw demo` (SPEC Sec. 1, jobs 2-3; paper Sec. IV): one policy, the noise knob turned, in numbers, plots, video.

`run_demo` loads an epsilon-conditioned policy, rolls it out on a small (epsilon, vx) grid
on flat ground with `quietpaw.evaluation.rollout_grid` (one batched environment holding every
cell's episodes, deterministic actions, no domain randomization or observation noise), and
writes into the output folder:

    table.md            normalized cost, its dB level, mic dB(A), touchdown speed, cadence,
                        tracking error and falls per cell
    summary.json        the same numbers, the settings and what was written
    pareto.png          per speed, cost against tracking error with the Pareto front
    epsilon_curves.png  cost and tracking error against epsilon, one curve per speed
    demo.mp4 / .gif     the robot at epsilon 1 then 0, with epsilon, speed and a noise meter

The video needs an offscreen OpenGL backend (`quietpaw.demo.gl`); without one the rest is
written and `DemoResult.video_note` says why there is no video.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from quietpaw.config import atomic_write_bytes, save_json, to_dict
from quietpaw.demo.clip import ClipConfig, record_clips
from quietpaw.demo.figures import epsilon_figure, pareto_figure
from quietpaw.demo.gl import unavailable_reason
from quietpaw.demo.policies import load_conditioned
from quietpaw.demo.render import RenderConfig, recording_frames
from quietpaw.demo.results import DemoCell, demo_table, quieter_at_low_epsilon
from quietpaw.demo.video_file import write_video
from quietpaw.evaluation.rollout_grid import GridConfig, RunPlan, rollout_grid
from quietpaw.task.cost import measured_with
from quietpaw.policy.load import LoadedPolicy
from quietpaw.task.config import EnvConfig
from quietpaw.validate import finite, positive_int, require

VIDEO_EPSILONS = (1.0, 0.0)  # the clips, in this order: unconstrained, then quietest
HYPERVOLUME_REF = (1.0, 1.5)  # (normalized cost, tracking error m/s), the report's reference point
TABLE_NAME, SUMMARY_NAME = "table.md", "summary.json"
PARETO_NAME, CURVES_NAME, VIDEO_STEM = "pareto.png", "epsilon_curves.png", "demo"
OUTPUT_NAMES = (TABLE_NAME, SUMMARY_NAME, PARETO_NAME, CURVES_NAME, f"{VIDEO_STEM}.mp4", f"{VIDEO_STEM}.gif")


@dataclass(frozen=True)
class DemoConfig:
    """What the demo rolls out.

    epsilons: constraint levels in [0, 1].  speeds: forward-speed commands vx (m/s), flat ground.
    episodes: episodes per (epsilon, vx) cell.  duration_s: episode length (s).
    settle_s: tracking error is averaged after this time into the episode (s).
    surface: floor of the simulated microphone (`quietpaw.audio.synth.SURFACES`).
    seed: evaluation seed of the initial states.  physics_threads: simulation threads.
    video: render the clips (needs an offscreen OpenGL backend).
    video_vx: forward-speed command of the clips (m/s); None: the fastest of `speeds`.
    clip: length, frame rate and noise-meter window of each clip.  render: frame size and camera.
    """

    epsilons: tuple[float, ...] = (0.0, 0.5, 1.0)
    speeds: tuple[float, ...] = (1.0, 1.5)
    episodes: int = 3
    duration_s: float = 10.0
    settle_s: float = 2.0
    surface: str = "hard"
    seed: int = 0
    physics_threads: int = 2
    video: bool = True
    video_vx: float | None = None
    clip: ClipConfig = field(default_factory=ClipConfig)
    render: RenderConfig = field(default_factory=RenderConfig)

    def __post_init__(self) -> None:
        # The grid's own checks (epsilons in [0, 1], distinct finite speeds, episodes, times, surface).
        GridConfig(epsilons=tuple(self.epsilons), speeds=tuple(self.speeds), episodes=self.episodes,
                   duration_s=self.duration_s, settle_s=self.settle_s, surface=self.surface, seed=self.seed)
        require(self.settle_s < self.duration_s, "settle_s", self.settle_s,
                f"less than duration_s = {self.duration_s:g} s")
        require(len(self.epsilons) >= 2, "epsilons", list(self.epsilons), "at least two: the demo compares them")
        positive_int("physics_threads", self.physics_threads)
        if self.video_vx is not None:
            finite("video_vx", self.video_vx, "a finite speed in m/s")

    @property
    def clip_vx(self) -> float:
        return max(self.speeds) if self.video_vx is None else float(self.video_vx)


@dataclass
class DemoResult:
    """What `run_demo` measured and wrote."""

    out_dir: Path
    cells: list[DemoCell]
    table: str  # markdown
    quieter: dict[float, bool]  # per vx: cost at the smallest epsilon below that at the largest
    files: dict[str, Path]  # name -> path of everything written
    video: Path | None
    video_note: str | None  # why there is no video (None when there is one)
    wall_s: float


def run_demo(policy_path: str | os.PathLike, out_dir: str | os.PathLike, cfg: DemoConfig = DemoConfig(),
             progress: bool = True, echo: Callable[[str], None] = print) -> DemoResult:
    """Roll `policy_path` (checkpoint, shipped policy or run directory) out on `cfg` and write
    the demo's files into `out_dir`; `echo` receives the table and notes as they come."""
    t0 = time.perf_counter()
    policy = load_conditioned(policy_path)
    out = Path(out_dir)
    # noise is measured with the acoustic cost (SPEC Sec. 2), whatever cost the policy was trained on
    env = dataclasses.replace(policy.config.env.evaluation(), terrain="flat", episode_length_s=cfg.duration_s,
                              cost=measured_with(policy.config.env.cost))
    plan = RunPlan(policy.path.parent.name, policy.path.parent, policy, tuple(cfg.epsilons), tuple(cfg.speeds), env)
    grid = GridConfig(epsilons=plan.epsilons, speeds=plan.speeds, terrain="flat", episodes=cfg.episodes,
                      duration_s=cfg.duration_s, settle_s=cfg.settle_s, audio=True, surface=cfg.surface,
                      seed=cfg.seed, physics_threads=cfg.physics_threads)
    eval_steps = int(round(cfg.duration_s / env.policy_dt))
    clip_steps = int(round(cfg.clip.seconds / env.policy_dt))
    frames = clip_steps // cfg.clip.frame_every * len(VIDEO_EPSILONS)
    total = eval_steps + (clip_steps + frames if cfg.video else 0)
    with tqdm(total=total, disable=not progress, unit="step", desc="demo", dynamic_ncols=True) as bar:
        bar.set_postfix_str(f"evaluating {plan.num_cells} cells x {cfg.episodes} episodes")
        metrics = rollout_grid(plan, grid, bar.update)
        cells = [DemoCell.from_metrics(e, v, m) for (e, v), m in zip(
            ((e, v) for e in plan.epsilons for v in plan.speeds), metrics)]
        table = demo_table(cells)
        quieter = quieter_at_low_epsilon(cells)
        label = policy.method.label
        files = {TABLE_NAME: out / TABLE_NAME}
        atomic_write_bytes(files[TABLE_NAME], (table + "\n").encode())
        if pareto_figure(cells, label, HYPERVOLUME_REF, out / PARETO_NAME):
            files[PARETO_NAME] = out / PARETO_NAME
        epsilon_figure(cells, label, out / CURVES_NAME)
        files[CURVES_NAME] = out / CURVES_NAME
        bar.clear()
        echo(table)
        echo(_verdict(quieter))
        video, note = None, "video off"
        if cfg.video:
            bar.set_postfix_str("video")
            video, note = _video(policy, env, cfg, out, bar.update)
            if video is not None:
                files[video.name] = video
    if note:
        echo(f"no video: {note}")
    wall = time.perf_counter() - t0
    result = DemoResult(out, cells, table, quieter, files, video, note, wall)
    files[SUMMARY_NAME] = out / SUMMARY_NAME
    save_json(files[SUMMARY_NAME], {
        "policy": str(policy.path), "method": policy.method.name, "iteration": policy.iteration,
        "settings": to_dict(cfg), "cells": [c.to_json() for c in cells],
        "quieter_at_lowest_epsilon": {f"{vx:g}": q for vx, q in quieter.items()},
        "files": {name: path.name for name, path in files.items()}, "video_note": note, "wall_s": wall})
    return result


def _verdict(quieter: dict[float, bool]) -> str:
    lo_hi = ", ".join(f"vx {vx:g} m/s: {'yes' if q else 'NO'}" for vx, q in quieter.items())
    return f"quieter at the smallest epsilon than at the largest? {lo_hi}"


def _video(policy: LoadedPolicy, env: EnvConfig, cfg: DemoConfig, out: Path, on_step: Callable[[int], None]
           ) -> tuple[Path | None, str | None]:
    """Record, render and write the clips; (path, None), or (None, why not) without OpenGL."""
    reason = unavailable_reason()
    if reason:
        return None, reason
    recording = record_clips(policy, env, VIDEO_EPSILONS, cfg.clip_vx, cfg.clip, cfg.physics_threads, on_step)
    frames = recording_frames(recording, cfg.render, on_step)
    return write_video(frames, out / VIDEO_STEM, recording.clips[0].fps), None
