"""Clips of the policy while it trains (`quietpaw train --video-every N`): epsilon 1, then 0, with the demo's meter.

Every N iterations the runner hands `ClipWorker.submit` a CPU copy of the current policy. One
background process, started once at the lowest CPU priority, records the clips like the demo
(`quietpaw.demo.clip`: evaluation environment, one forward-speed command, noise measured with the
acoustic cost), renders them offscreen with the demo's renderer and noise meter
(`quietpaw.demo.render`) and writes RUN/videos/iter_000500.mp4 (`quietpaw.demo.video_file`; GIF
without ffmpeg), and a small animated GIF of it for the logger. The training loop never waits for
it: `finished()` returns the clips done so far, `close()` waits for the last ones. A process, not
a thread, because the environment's numpy code and the overlay hold the GIL the training loop needs.
Rendering needs an offscreen OpenGL backend (`quietpaw.demo.gl`); without one there are no clips.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import pickle
import queue
from dataclasses import dataclass
from pathlib import Path

from quietpaw.demo.clip import ClipConfig, record_clips
from quietpaw.demo.render import RenderConfig, recording_frames
from quietpaw.demo.video_file import gif_bytes, write_video
from quietpaw.policy.load import LoadedPolicy
from quietpaw.task.cost import measured_with
from quietpaw.validate import positive_int

VIDEO_DIR = "videos"  # inside the run directory


@dataclass(frozen=True)
class VideoConfig:
    """The clips of a training run.

    every: iterations between clips (a clip at every multiple of it).
    vx: forward-speed command of the clips (m/s).
    clip: length and frame rate of each clip (2 s at 12.5 frames per s).
    render: frame size and camera; no floor reflection and no anti-aliasing, which make a frame about 4x faster
        with Mesa's software renderer.
    """

    every: int
    vx: float = 1.0
    clip: ClipConfig = ClipConfig(seconds=2.0, frame_every=4)
    render: RenderConfig = RenderConfig(width=320, height=180, reflection=False, multisample=0)

    def __post_init__(self) -> None:
        positive_int("video_every", self.every, "a positive number of iterations")


def clip_path_stem(out_dir: Path, iteration: int) -> Path:
    """RUN/videos/iter_000500 (the file adds .mp4 or .gif)."""
    return out_dir / f"iter_{iteration:06d}"


@dataclass(frozen=True)
class ClipDone:
    """A finished clip: its file and a small GIF of it, or why there is none."""

    iteration: int
    path: Path | None
    gif: bytes
    error: str | None


def render_clip(policy: LoadedPolicy, cfg: VideoConfig, stem: Path) -> tuple[Path, bytes]:
    """Record and render `policy` at epsilon 1 then 0 into STEM.mp4 (or .gif); (the file, a half-size GIF)."""
    from quietpaw.demo.runner import VIDEO_EPSILONS  # the demo's order; its module imports matplotlib

    env = dataclasses.replace(policy.config.env, cost=measured_with(policy.config.env.cost))
    recording = record_clips(policy, env, VIDEO_EPSILONS, cfg.vx, cfg.clip, num_threads=1)
    frames = list(recording_frames(recording, cfg.render))
    fps = recording.clips[0].fps
    return write_video(frames, stem, fps), gif_bytes(frames, fps)


def _serve(cfg: VideoConfig, out_dir: Path, jobs, results) -> None:
    """The worker process: render each (iteration, policy) job until None, or until the training process is gone."""
    os.nice(19)  # the training's processes first; a clip takes the CPU they leave
    import torch

    torch.set_num_threads(1)
    parent = multiprocessing.parent_process()
    while True:
        try:
            job = jobs.get(timeout=1.0)
        except queue.Empty:
            if parent.is_alive():
                continue
            return  # the training process was killed: nothing will come
        if job is None:
            return
        iteration, policy = job[0], pickle.loads(job[1])
        try:
            path, gif = render_clip(policy, cfg, clip_path_stem(out_dir, iteration))
            results.put(ClipDone(iteration, path, gif, None))
        except Exception as exc:  # a failed clip is reported, and training goes on
            results.put(ClipDone(iteration, None, b"", f"{type(exc).__name__}: {' '.join(str(exc).split())}"))


class ClipWorker:
    """The background process that renders clips into `out_dir`, in the order submitted."""

    def __init__(self, cfg: VideoConfig, out_dir: Path) -> None:
        context = multiprocessing.get_context("spawn")  # a fresh interpreter: no copy of the trainer's threads
        self.jobs, self.results = context.Queue(), context.Queue()
        self.process = context.Process(target=_serve, args=(cfg, out_dir, self.jobs, self.results),
                                       name="quietpaw-clips", daemon=True)
        self.process.start()
        self.pending = 0

    def submit(self, iteration: int, policy: LoadedPolicy) -> None:
        """Queue a clip of `policy` (a CPU copy, pickled now: later training steps do not change it)."""
        self.jobs.put((iteration, pickle.dumps(policy)))
        self.pending += 1

    def finished(self) -> list[ClipDone]:
        """The clips finished since the last call, without waiting."""
        done = []
        while self.pending:
            try:
                done.append(self.results.get_nowait())
            except queue.Empty:
                break
            self.pending -= 1
        return done

    def close(self, wait: bool = True) -> list[ClipDone]:
        """Stop the worker; with `wait`, after the submitted clips are done (returned), else at once."""
        done = []
        if wait:
            self.jobs.put(None)
            while self.pending and (self.process.is_alive() or not self.results.empty()):
                try:
                    done.append(self.results.get(timeout=1.0))
                    self.pending -= 1
                except queue.Empty:
                    continue
            self.process.join()
        else:
            self.process.terminate()
            self.process.join()
        return done
