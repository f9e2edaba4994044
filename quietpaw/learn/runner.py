"""The training run (paper Alg. 1, outer loop): run directory, logs, checkpoints, resume.

Run directory layout:
    config.json     the TrainConfig (written at start, rewritten when a resume extends the run)
    metrics.csv     one row per iteration (columns `COLUMNS`), appended as the run goes
    tensorboard/    the same metrics plus the env's episode terms, for TensorBoard
    last.pt         latest checkpoint (every checkpoint_interval iterations and at the end)
    best.pt         checkpoint with the lowest score so far (see `score`)

A checkpoint holds networks, normalizers, optimizer and learning rate, PID multiplier
state, the RNG state, the iteration count, the config and the score window, so
`Runner.resume` continues at the checkpointed iteration (iterations after it are
redone; their CSV rows and TensorBoard events are dropped). The simulator's own state
is not checkpointed: a resumed run starts fresh episodes, seeded by (seed, iteration).
"""

from __future__ import annotations

import csv
import io
import math
import shutil
import time
from collections import deque
from pathlib import Path

import numpy as np

from quietpaw.config import ConfigError, atomic_write_bytes, from_dict, save_json, to_dict
from quietpaw.learn.checkpoint import load_checkpoint, save_checkpoint
from quietpaw.learn.config import TrainConfig
from quietpaw.learn.trainer import EPSILON_BINS, Trainer, bin_name

COLUMNS = (
    "iteration", "env_steps", "wall_s", "reward_per_step", "episode_return", "cost_per_step", "episode_cost",
    "cost_violation", "lagrange_mean", "lagrange_max", "tracking_error", "gait_reward_scale",
    "surrogate_loss", "value_loss_reward", "value_loss_cost", "entropy", "kl", "clip_fraction",
    "learning_rate", "action_std", "diverged", "collect_fps", "update_fps", "fps",
    *(bin_name(lo, hi) for lo, hi in EPSILON_BINS),
)
RUN_FILES = ("config.json", "metrics.csv", "last.pt", "best.pt", "tensorboard")
SCORE_WINDOW = 10  # iterations averaged by the best-checkpoint score


def score(metrics: dict[str, float]) -> float:
    """Best-checkpoint criterion, lower is better: training tracking error (m/s) plus the mean
    constraint violation max(0, J_i - eps_i) (normalized cost); the two quantities of the
    paper's Table I. Unconstrained methods have no violation term. (Episode return is not
    used: the curriculum lowers the gait rewards during the run, so returns are not comparable.)"""
    return metrics["tracking_error"] + metrics["cost_violation"]


def env_seed(seed: int, iteration: int) -> int:
    """The simulator seed of a run started (or resumed) at `iteration`."""
    return seed if iteration == 0 else int(np.random.SeedSequence([seed, iteration]).generate_state(1)[0])


class MetricsLog:
    """metrics.csv: a header, then one row per completed iteration."""

    def __init__(self, path: Path, keep_through: int | None) -> None:
        """Start a new file, or (keep_through = k) keep the rows of iterations 1..k of the existing one."""
        self.path = path
        rows: list[str] = []
        if keep_through is not None and path.exists():
            with open(path, newline="") as f:
                reader = csv.reader(f)
                header = next(reader, None)
                if header is not None and tuple(header) != COLUMNS:
                    raise ConfigError(f"{path}: unexpected columns {header}; expected {list(COLUMNS)}")
                for row in reader:
                    if len(row) == len(COLUMNS) and row[0].isdigit() and int(row[0]) <= keep_through:
                        rows.append(_csv_line(row))
        atomic_write_bytes(path, (_csv_line(COLUMNS) + "".join(rows)).encode())

    def append(self, metrics: dict[str, float]) -> None:
        with open(self.path, "a", newline="") as f:
            f.write(_csv_line([_fmt(metrics[c]) for c in COLUMNS]))


def _csv_line(values) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(values)
    return buffer.getvalue()


def _fmt(value: float) -> str:
    if isinstance(value, int):
        return str(value)
    return "nan" if math.isnan(value) else f"{value:.6g}"


class Runner:
    """Trains `cfg` into `run_dir`; build with `Runner.create` (new run) or `Runner.resume`."""

    def __init__(self, cfg: TrainConfig, run_dir: Path, checkpoint: dict | None) -> None:
        self.cfg, self.run_dir, self.checkpoint = cfg, Path(run_dir), checkpoint
        self.start_iteration = int(checkpoint["iteration"]) if checkpoint else 0
        self.env = None
        self.trainer: Trainer | None = None
        self.log: MetricsLog | None = None
        self.wall_before, self.best_score = 0.0, math.inf
        self.window: deque[float] = deque(maxlen=SCORE_WINDOW)

    @classmethod
    def create(cls, cfg: TrainConfig, run_dir: str | Path, force: bool = False) -> Runner:
        """A new run; an existing run directory is refused unless `force` (which deletes its run files)."""
        run_dir = Path(run_dir)
        present = [name for name in RUN_FILES if (run_dir / name).exists()]
        if present and not force:
            raise FileExistsError(f"run directory {run_dir} already holds a run ({', '.join(present)}); "
                                  "use --resume to continue it or --force to start over")
        for name in present:
            _remove(run_dir / name)
        run_dir.mkdir(parents=True, exist_ok=True)
        return cls(cfg, run_dir, None)

    @classmethod
    def resume(cls, run_dir: str | Path, iterations: int | None = None, torch_threads: int | None = None,
               physics_threads: int | None = None) -> Runner:
        """Continue the run in `run_dir` from last.pt with its saved config; `iterations` may extend
        (not shorten) the run, and the thread counts may change (they do not change the results' meaning)."""
        run_dir = Path(run_dir)
        checkpoint = load_checkpoint(run_dir / "last.pt")
        if iterations is not None and iterations < checkpoint["iteration"]:
            raise ConfigError(f"iterations = {iterations}: expected at least the checkpointed "
                              f"iteration {checkpoint['iteration']} of {run_dir / 'last.pt'}")
        changes = {"iterations": iterations, "torch_threads": torch_threads, "physics_threads": physics_threads}
        data = {**checkpoint["config"], **{k: v for k, v in changes.items() if v is not None}}
        return cls(from_dict(TrainConfig, data), run_dir, checkpoint)

    def setup(self) -> Trainer:
        """Write config.json, start metrics.csv (kept through the checkpoint), build the env and
        the trainer, and restore the checkpoint's state."""
        from quietpaw.task.env import Go2Env

        if self.trainer is not None:
            return self.trainer
        cfg, ckpt, start = self.cfg, self.checkpoint, self.start_iteration
        save_json(self.run_dir / "config.json", cfg)
        self.log = MetricsLog(self.run_dir / "metrics.csv", start if ckpt else None)
        self.env = Go2Env(cfg.env, cfg.num_envs, seed=env_seed(cfg.seed, start), num_threads=cfg.physics_threads)
        try:
            self.trainer = Trainer(cfg, self.env)
        except BaseException:
            self.close()
            raise
        if ckpt:
            self.trainer.load_state_dict(ckpt["trainer"])
            self.wall_before, self.best_score = ckpt["wall_s"], ckpt["best_score"]
            self.window.extend(ckpt["score_window"])
        return self.trainer

    def close(self) -> None:
        """Release the simulator (the trainer is unusable afterwards)."""
        if self.env is not None:
            self.env.close()
            self.env = None

    def learn(self, progress: bool = True) -> dict[str, float]:
        """Train until cfg.iterations; returns the last iteration's metrics ({} if none ran)."""
        from torch.utils.tensorboard import SummaryWriter
        from tqdm import tqdm

        cfg, start = self.cfg, self.start_iteration
        trainer = self.setup()
        writer = SummaryWriter(str(self.run_dir / "tensorboard"), purge_step=start + 1 if self.checkpoint else None)
        try:
            t_start = time.perf_counter()
            metrics: dict = {}
            bar = tqdm(range(start, cfg.iterations), initial=start, total=cfg.iterations, disable=not progress,
                       desc=f"{cfg.method}-{cfg.terrain}", unit="it", dynamic_ncols=True)
            for k in bar:
                metrics = trainer.iterate(k)
                done = k + 1
                episode = metrics.pop("episode")
                metrics.update(iteration=done, env_steps=done * cfg.num_envs * cfg.ppo.num_steps,
                               wall_s=self.wall_before + time.perf_counter() - t_start)
                self.log.append(metrics)
                for name in COLUMNS[1:]:
                    writer.add_scalar(f"train/{name}", metrics[name], done)
                for name, value in episode.items():
                    writer.add_scalar(f"episode/{name}", value, done)
                self.window.append(score(metrics))
                bar.set_postfix(reward=f"{metrics['reward_per_step']:.3g}", cost=f"{metrics['cost_per_step']:.3f}",
                                track=f"{metrics['tracking_error']:.3f}")
                if done % cfg.checkpoint_interval == 0 or done == cfg.iterations:
                    self._checkpoint(done, metrics["wall_s"])
            bar.close()
            return metrics
        finally:
            writer.close()
            self.close()

    def _checkpoint(self, iteration: int, wall_s: float) -> None:
        """Save last.pt, and best.pt when the windowed score improved."""
        env, current = self.env, sum(self.window) / len(self.window)
        payload = {"iteration": iteration, "config": to_dict(self.cfg), "method": self.cfg.method,
                   "num_obs": env.num_obs, "num_critic_obs": env.num_critic_obs, "num_actions": env.num_actions,
                   "obs_layout": list(env.obs_layout), "dt": env.dt, "trainer": self.trainer.state_dict(),
                   "wall_s": wall_s, "score": current, "best_score": min(self.best_score, current),
                   "score_window": list(self.window)}
        if current < self.best_score:
            self.best_score = current
            save_checkpoint(self.run_dir / "best.pt", payload)
        save_checkpoint(self.run_dir / "last.pt", payload)


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    else:
        path.unlink()
