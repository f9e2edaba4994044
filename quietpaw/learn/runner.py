"""The training run (paper Alg. 1, outer loop): run directory, logs, checkpoints, resume.

Run directory layout:
    config.json     the TrainConfig (written at start, rewritten when a resume extends the run)
    metrics.csv     one row per iteration (columns `COLUMNS`: `trainer.METRICS` after the iteration's count,
                    samples and wall time), appended as the run goes
    tensorboard/    the same metrics plus the env's episode terms, for TensorBoard (`--logger tensorboard`, the
                    default; wandb/ with `--logger wandb`, neither with `--logger none`: `learn.loggers`)
    videos/         iter_000500.mp4 ...: clips of the policy at epsilon 1 and 0 (`--video-every`, `learn.videos`)
    last.pt         latest checkpoint (every checkpoint_interval iterations and at the end)
    best.pt         checkpoint with the lowest score so far on a fixed evaluation (`quietpaw.evaluation.probe`)
    .lock           the advisory lock of the one process writing the run (`RunLock`), and its name

One writer per run directory: `Runner.create` and `Runner.resume` take the lock first and refuse a
directory another process holds. Files are written atomically (a temporary file, then a rename);
temporaries a crash left behind are removed when the next writer starts.

Fine-tuning (`TrainConfig.init_from`): a new run may start from another run's checkpoint, under its own
config (changed cost weights, multiplier cap, ...). It takes the checkpoint's whole trainer state and
iteration, and the source run's metrics.csv rows up to it, so its curves and its curriculum continue where
the source stopped; its best.pt starts afresh, since its probe scores answer to the new config.

A checkpoint holds networks, normalizers, optimizer and learning rate, PID multiplier
state, the RNG state, the iteration count, the config and its probe score, so
`Runner.resume` continues at the checkpointed iteration (iterations after it are
redone; their CSV rows and TensorBoard events are dropped). A run stopped before its first
checkpoint is started over by `Runner.resume`, from its saved config.json. The simulator's own state
is not checkpointed: a resumed run starts fresh episodes, seeded by (seed, iteration).

Stopping (`StopSignals`, what `quietpaw train` listens with): the first SIGINT or SIGTERM lets the
iteration in progress finish, checkpoints it and ends the run with `TrainingStopped`, so nothing done is
lost; a second one stops at once, from the last checkpoint.
"""

from __future__ import annotations

import copy
import csv
import fcntl
import io
import json
import math
import os
import shutil
import signal
import socket
import sys
import time
from pathlib import Path

import numpy as np

from quietpaw.config import (TEMP_SUFFIX, ConfigError, atomic_write_bytes, flatten, from_dict, load_json, save_json,
                             to_dict, writing)
from quietpaw.policy.checkpoint import CheckpointError, load_checkpoint, load_state, save_checkpoint
from quietpaw.policy.config import TrainConfig
from quietpaw.learn.loggers import TENSORBOARD_DIR, WANDB_DIR, Logger, make_logger
from quietpaw.learn.trainer import METRICS, Trainer
from quietpaw.learn.videos import VIDEO_DIR, ClipDone, ClipWorker, VideoConfig

COLUMNS = ("iteration", "env_steps", "wall_s", *METRICS)
PROBE_FILE = "probe.csv"  # the probe's history, one row per checkpoint (`write_probe_csv`)
RUN_FILES = ("config.json", "metrics.csv", "last.pt", "best.pt", PROBE_FILE, TENSORBOARD_DIR, WANDB_DIR,
             VIDEO_DIR)
POLICY_FILES = ("policy.pt", "policy.json", "policy.onnx")  # an exported or shipped policy, never a run
# Fields a resume may change (`Runner.resume`); config.json may differ from last.pt's config in these only.
RESUME_CHANGES = ("iterations", "torch_threads", "physics_threads", "checkpoint_interval", "device")
CLIP_TAG = "video/policy"  # the logger's name of the clips
LOCK_FILE = ".lock"


class RunDirectoryBusy(ConfigError):
    """Another process is writing the run directory."""


class TrainingStopped(KeyboardInterrupt):
    """The run stopped on a signal after checkpointing its last iteration; `exit_code` is the shell's 128 + signal."""

    def __init__(self, message: str, signum: int) -> None:
        super().__init__(message)
        self.exit_code = 128 + signum


class StopSignals:
    """A context that turns the first SIGINT or SIGTERM into a request `Runner.learn` honours at the end of the
    iteration in progress; a second signal raises KeyboardInterrupt at once. It listens to SIGINT even where
    the process started with SIGINT ignored (a job a shell put in the background). Main thread only."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: int | None = None
        self._previous: dict[int, object] = {}

    def __enter__(self) -> StopSignals:
        for signum in self.SIGNALS:
            self._previous[signum] = signal.signal(signum, self._on_signal)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)

    def _on_signal(self, signum: int, frame) -> None:
        if self.received is not None:
            raise KeyboardInterrupt
        self.received = signum


class RunLock:
    """The one-writer lock of a run directory: an exclusive `flock` on RUN/.lock, which also holds the
    holder's pid, host and start time for the refusal message. Advisory, and dropped by the kernel when
    the holder's process ends however it ends (kill -9 included), so a crash never leaves it held."""

    def __init__(self, run_dir: Path) -> None:
        self._fd: int | None = None
        run_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(run_dir / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = read_holder(fd)
            os.close(fd)
            raise RunDirectoryBusy(f"run directory {run_dir} is in use by {holder}: one writer per run; wait for "
                                   f"it to end (or stop it), or choose another --run-dir") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"quietpaw train (pid {os.getpid()} on {socket.gethostname()}, since "
                     f"{time.strftime('%Y-%m-%d %H:%M:%S')})\n".encode())
        self._fd = fd
        for orphan in run_dir.glob(f".*{TEMP_SUFFIX}"):  # an atomic write a crash interrupted
            orphan.unlink()

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None

    __del__ = release


def read_holder(fd: int) -> str:
    """Who holds a run's lock, as `RunLock` wrote it into the file open at `fd` (pid, host and start)."""
    return os.read(fd, 512).decode(errors="replace").strip() or "another process"


def env_seed(seed: int, iteration: int) -> int:
    """The simulator seed of a run started (or resumed) at `iteration`."""
    return seed if iteration == 0 else int(np.random.SeedSequence([seed, iteration]).generate_state(1)[0])


class MetricsLog:
    """metrics.csv: a header, then one row per completed iteration."""

    def __init__(self, path: Path, rows: list[str]) -> None:
        """Start the file with `rows` (CSV lines of `COLUMNS`, from `read_metrics`; none for a new run)."""
        self.path = path
        atomic_write_bytes(path, (_csv_line(COLUMNS) + "".join(rows)).encode())

    def append(self, metrics: dict[str, float]) -> None:
        with writing(self.path, "its last row may be cut, which --resume rebuilds from the checkpoint"), \
                open(self.path, "a", newline="") as f:
            f.write(_csv_line([_fmt(metrics[c]) for c in COLUMNS]))


def read_metrics(path: Path, data: bytes | None, keep_through: int, steps_per_iteration: int,
                 wall_s: float) -> tuple[list[str], list[int]]:
    """The rows of iterations 1..keep_through of metrics.csv (`data`, its bytes; None: no file), in
    today's `COLUMNS` (a file from before a column was added gets it empty), and the iterations whose
    rows were damaged (cut, not numbers, the wrong width) or missing: those are rebuilt from what the
    checkpoint knows (the iteration, its samples, and at keep_through its wall time; the rest nan), so
    a resume never leaves a gap. ConfigError for a file that is not a metrics.csv. Touches nothing."""
    kept: dict[int, str] = {}
    if data is not None:
        try:
            text = data.decode()
        except UnicodeDecodeError as exc:
            raise ConfigError(f"{path}: not UTF-8 text at byte {exc.start}; expected the run's metrics.csv "
                              f"(move it away to resume without its rows)") from None
        reader = csv.reader(io.StringIO(text))
        header = next(reader, None) or list(COLUMNS)
        unknown = [c for c in header if c not in COLUMNS]
        if unknown or header[0] != COLUMNS[0]:
            raise ConfigError(f"{path}: unexpected columns {header}; expected {list(COLUMNS)}")
        for row in reader:
            if len(row) != len(header) or not row[0].isdigit() or not _numbers(row[1:]):
                continue
            iteration = int(row[0])
            if 1 <= iteration <= keep_through and iteration not in kept:
                values = dict(zip(header, row))
                kept[iteration] = _csv_line([values.get(c, "") for c in COLUMNS])
    missing = [k for k in range(1, keep_through + 1) if k not in kept]
    for k in missing:
        known = {"iteration": k, "env_steps": k * steps_per_iteration, "wall_s": wall_s if k == keep_through
                 else math.nan}
        kept[k] = _csv_line([_fmt(known.get(c, math.nan)) for c in COLUMNS])
    return [kept[k] for k in sorted(kept)], missing


def _numbers(values: list[str]) -> bool:
    try:
        [float(v) for v in values if v != ""]
    except ValueError:
        return False
    return True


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

    def __init__(self, cfg: TrainConfig, run_dir: Path, checkpoint: dict | None, lock: RunLock,
                 restarted: bool = False, forked: bool = False, start_over: bool = False,
                 metrics: bytes | None = None) -> None:
        """Use `create` or `resume`, which take `lock` and decide; nothing in `run_dir` changes before
        `setup`. `restarted`: a resume found no checkpoint and starts the run over; `forked`: `checkpoint`
        is `cfg.init_from`'s, not the run's own; `start_over`: `setup` first empties the run directory;
        `metrics`: the bytes of the metrics.csv whose rows up to the checkpoint the run keeps (read now,
        so a fine-tuning run into its own source's directory keeps them)."""
        self.cfg, self.run_dir, self.checkpoint, self.lock = cfg, Path(run_dir), checkpoint, lock
        self.restarted = restarted
        self.start_iteration = int(checkpoint["iteration"]) if checkpoint else 0
        self.forked = forked
        self.start_over = start_over
        self.rows, self.repaired = ([], []) if checkpoint is None or (forked and metrics is None) else read_metrics(
            self.run_dir / "metrics.csv", metrics, self.start_iteration, cfg.num_envs * cfg.ppo.num_steps,
            float(checkpoint["wall_s"]))
        self.env = None
        self.trainer: Trainer | None = None
        self.log: MetricsLog | None = None
        self.wall_before, self.best_score = 0.0, math.inf
        self.probe_history: list[dict[str, float]] = []  # one probe per checkpoint, probe.csv

    @classmethod
    def create(cls, cfg: TrainConfig, run_dir: str | Path, force: bool = False) -> Runner:
        """A new run; an existing run directory is refused unless `force` (which deletes its run files)."""
        run_dir = Path(run_dir)
        if run_dir.exists() and not run_dir.is_dir():
            raise ConfigError(f"run directory {run_dir} is an existing file; expected a directory")
        check_not_a_policy(run_dir)
        lock = RunLock(run_dir)
        try:
            present = [name for name in RUN_FILES if (run_dir / name).exists()]
            if present and not force:
                raise FileExistsError(f"run directory {run_dir} already holds a run ({', '.join(present)}); "
                                      "use --resume to continue it or --force to start over")
            if present:
                _check_is_run(run_dir, present)
            source, metrics = _init_checkpoint(cfg)
            return cls(cfg, run_dir, source, lock, forked=source is not None, start_over=True, metrics=metrics)
        except BaseException:
            lock.release()
            raise

    @classmethod
    def resume(cls, run_dir: str | Path, iterations: int | None = None, torch_threads: int | None = None,
               physics_threads: int | None = None, checkpoint_interval: int | None = None,
               device: str | None = None) -> Runner:
        """Continue the run in `run_dir` from last.pt with its saved config; `iterations` may extend
        (not shorten) the run, and the thread counts, the checkpoint interval and the learner's device may
        change (they do not change the results' meaning). A run stopped before its first checkpoint
        (config.json, no last.pt) is started over from its config.json (`restarted`)."""
        run_dir = Path(run_dir)
        missing = FileNotFoundError(f"no run to resume in {run_dir} (neither last.pt nor config.json); start it "
                                    f"without --resume")
        if not run_dir.is_dir():
            raise missing
        check_not_a_policy(run_dir)
        lock = RunLock(run_dir)  # first: a run another process is writing is named as such
        try:
            if not ((run_dir / "last.pt").exists() or (run_dir / "config.json").is_file()):
                raise missing
            changes = {"iterations": iterations, "torch_threads": torch_threads, "physics_threads": physics_threads,
                       "checkpoint_interval": checkpoint_interval, "device": device}
            changes = {k: v for k, v in changes.items() if v is not None}
            if not (run_dir / "last.pt").exists():
                cfg = from_dict(TrainConfig, {**_saved_config(run_dir / "config.json"), **changes})
                source, metrics = _init_checkpoint(cfg)
                return cls(cfg, run_dir, source, lock, restarted=True, forked=source is not None, start_over=True,
                           metrics=metrics)
            checkpoint = load_checkpoint(run_dir / "last.pt")
            if iterations is not None and iterations < checkpoint["iteration"]:
                raise ConfigError(f"iterations = {iterations}: expected at least the checkpointed "
                                  f"iteration {checkpoint['iteration']} of {run_dir / 'last.pt'}")
            _check_unedited(run_dir / "config.json", checkpoint["config"])
            metrics = run_dir / "metrics.csv"
            return cls(from_dict(TrainConfig, {**checkpoint["config"], **changes}), run_dir, checkpoint, lock,
                       metrics=metrics.read_bytes() if metrics.is_file() else None)
        except BaseException:
            lock.release()
            raise

    def setup(self) -> Trainer:
        """Write config.json, start metrics.csv (kept through the checkpoint), build the env and
        the trainer, and restore the checkpoint's state."""
        from quietpaw.task.env import Go2Env

        if self.trainer is not None:
            return self.trainer
        cfg, ckpt, start = self.cfg, self.checkpoint, self.start_iteration
        try:
            if self.start_over:
                _remove_run_files(self.run_dir)
                self.start_over = False
            save_json(self.run_dir / "config.json", cfg)
            self.log = MetricsLog(self.run_dir / "metrics.csv", self.rows)
            if self.repaired:
                print(f"{self.log.path}: the rows of iteration(s) {_ranges(self.repaired)} were damaged or missing; "
                      f"rebuilt from the checkpoint (iteration and samples, the wall time at {start}; the rest "
                      f"nan)", file=sys.stderr)
            self.env = Go2Env(cfg.env, cfg.num_envs, seed=env_seed(cfg.seed, start), num_threads=cfg.physics_threads)
            self.trainer = Trainer(cfg, self.env)
        except BaseException:
            self.close()
            raise
        if ckpt:
            try:
                load_state(self.trainer, ckpt["trainer"], self.run_dir / "last.pt")
            except CheckpointError:
                self.close()
                raise
            self.wall_before = ckpt["wall_s"]
            self.best_score = math.inf if self.forked else ckpt["best_score"]
            self.probe_history = [] if self.forked else list(ckpt.get("probe_history", []))
        return self.trainer

    def close(self) -> None:
        """Release the simulator and the run directory's lock (the trainer is unusable afterwards)."""
        if self.env is not None:
            self.env.close()
            self.env = None
        self.lock.release()

    def learn(self, progress: bool = True, logger: str = "tensorboard", video: VideoConfig | None = None,
              stop: StopSignals | None = None) -> dict[str, float]:
        """Train until cfg.iterations; returns the last iteration's metrics ({} if none ran). `logger`: where
        the scalars go (`learn.loggers.LOGGERS`); `video`: clips every `video.every` iterations (needs OpenGL);
        `stop`: once it has received a signal, checkpoint the iteration just done and raise TrainingStopped."""
        from tqdm import tqdm

        cfg, start = self.cfg, self.start_iteration
        trainer = self.setup()
        clips = None
        try:
            sink = make_logger(logger, self.run_dir, purge_step=start + 1 if self.checkpoint else None)
        except BaseException:
            self.close()
            raise
        try:
            sink.config(to_dict(cfg), start)
            clips = ClipWorker(video, self.run_dir / VIDEO_DIR) if video else None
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
                sink.scalars({**{f"train/{name}": metrics[name] for name in COLUMNS[1:]},
                              **{f"episode/{name}": value for name, value in episode.items()}}, done)
                if clips is not None:
                    if done % video.every == 0:
                        clips.submit(done, self._policy(done, cpu_copy=True))
                    self._log_clips(clips.finished(), sink)
                bar.set_postfix(reward=f"{metrics['reward_per_step']:.3g}", cost=f"{metrics['cost_per_step']:.3f}",
                                track=f"{metrics['tracking_error']:.3f}")
                stopping = stop is not None and stop.received is not None and done < cfg.iterations
                if done % cfg.checkpoint_interval == 0 or done == cfg.iterations or stopping:
                    self._checkpoint(done, metrics["wall_s"], sink)
                if stopping:
                    bar.close()
                    raise TrainingStopped(f"{self.run_dir}: stopped by {signal.Signals(stop.received).name} at "
                                          f"iteration {done}, checkpointed in last.pt; `quietpaw train --resume "
                                          f"--run-dir {self.run_dir}` continues", stop.received)
            bar.close()
            if clips is not None:
                self._log_clips(clips.close(), sink)
                clips = None
            return metrics
        finally:
            if clips is not None:
                clips.close(wait=False)
            sink.close()
            self.close()

    def _log_clips(self, done: list[ClipDone], sink: Logger) -> None:
        """Finished clips to the logger; a failed one is said in one line."""
        from tqdm import tqdm

        for clip in done:
            if clip.error:
                tqdm.write(f"{self.run_dir}: no clip at iteration {clip.iteration}: {clip.error}", file=sys.stderr)
            else:
                sink.clip(CLIP_TAG, clip.path, clip.gif, clip.iteration)

    def _policy(self, iteration: int, cpu_copy: bool = False):
        """The current policy as a `LoadedPolicy` (the trainer's own modules, or a CPU copy of them)."""
        from quietpaw.policy.load import LoadedPolicy, PolicyModule

        trainer, env = self.trainer, self.env
        model = trainer.model
        module = PolicyModule(model.obs_normalizer, model.actor, model.conditioning)
        if cpu_copy:
            module = copy.deepcopy(module).cpu().eval()
        return LoadedPolicy(module, trainer.method, self.cfg, iteration, list(env.obs_layout), env.dt,
                            self.run_dir / "last.pt")

    def _probe(self, iteration: int) -> dict[str, float]:
        """The current policy on the fixed evaluation grid (`quietpaw.evaluation.probe`)."""
        from quietpaw.evaluation.probe import probe

        return probe(self._policy(iteration), self.cfg.probe, physics_threads=self.cfg.physics_threads)

    def _checkpoint(self, iteration: int, wall_s: float, sink: Logger | None = None) -> None:
        """Probe the policy; save last.pt, and best.pt when the probe score improved."""
        env, probed = self.env, self._probe(iteration)
        current = probed["probe_score"]
        if sink is not None:
            sink.scalars({f"probe/{name.removeprefix('probe_')}": value for name, value in probed.items()},
                           iteration)
        self.probe_history.append({"iteration": iteration, "env_steps": iteration * self.cfg.num_envs *
                                   self.cfg.ppo.num_steps, **probed})
        payload = {"iteration": iteration, "config": to_dict(self.cfg), "method": self.cfg.method,
                   "num_obs": env.num_obs, "num_critic_obs": env.num_critic_obs, "num_actions": env.num_actions,
                   "obs_layout": list(env.obs_layout), "dt": env.dt, "trainer": self.trainer.state_dict(),
                   "wall_s": wall_s, "score": current, "best_score": min(self.best_score, current),
                   "probe": probed, "probe_history": self.probe_history}
        if current < self.best_score:
            self.best_score = current
            save_checkpoint(self.run_dir / "best.pt", payload)
        save_checkpoint(self.run_dir / "last.pt", payload)
        write_probe_csv(self.run_dir / PROBE_FILE, self.probe_history)


def write_probe_csv(path: Path, history: list[dict[str, float]]) -> None:
    """probe.csv: one row per checkpoint's probe (`quietpaw.evaluation.probe`), rewritten whole and atomically
    from the history the checkpoint holds, so it always agrees with last.pt."""
    columns = list(dict.fromkeys(name for row in history for name in row))
    body = "".join(_csv_line([_fmt(row.get(c, math.nan)) for c in columns]) for row in history)
    atomic_write_bytes(path, (_csv_line(columns) + body).encode())


def _init_checkpoint(cfg: TrainConfig) -> tuple[dict | None, bytes | None]:
    """The checkpoint `cfg.init_from` names and its run's metrics.csv bytes (None, None for a run from
    scratch; no bytes where the checkpoint lies outside a run directory), checked against `cfg`: the
    same method and number of environments (one multiplier each), and more iterations than it has."""
    if not cfg.init_from:
        return None, None
    checkpoint = load_checkpoint(cfg.init_from)
    saved = checkpoint["config"]
    for name in ("method", "num_envs"):
        if saved[name] != getattr(cfg, name):
            raise ConfigError(f"{name} = {getattr(cfg, name)!r}: expected {saved[name]!r}, the {name} of "
                              f"init_from {cfg.init_from}")
    if cfg.iterations <= checkpoint["iteration"]:
        raise ConfigError(f"iterations = {cfg.iterations}: expected more than the iteration "
                          f"{checkpoint['iteration']} that init_from {cfg.init_from} starts at")
    metrics = Path(cfg.init_from).parent / "metrics.csv"
    return checkpoint, metrics.read_bytes() if metrics.is_file() else None


def check_not_a_policy(directory: Path) -> None:
    """ConfigError if `directory` holds an exported or shipped policy (`POLICY_FILES`) and no last.pt of a
    run (a run may hold its own export): never a run."""
    held = [name for name in POLICY_FILES if (directory / name).exists()]
    if held and not (directory / "last.pt").exists():
        raise ConfigError(f"run directory {directory} holds a policy ({', '.join(held)}), not a training run; "
                          f"train into another --run-dir (--init-from {directory / 'policy.pt'} fine-tunes it)"
                          if "policy.pt" in held else
                          f"run directory {directory} holds a policy ({', '.join(held)}), not a training run; "
                          f"train into another --run-dir")


def _check_is_run(run_dir: Path, present: list[str]) -> None:
    """ConfigError unless `run_dir`, which holds `present` run files, is a run of this tool (a last.pt, or
    a config.json that is a training config): what --force may delete."""
    if (run_dir / "last.pt").is_file():
        return
    try:
        _saved_config(run_dir / "config.json")
    except (OSError, ValueError) as exc:
        raise ConfigError(f"run directory {run_dir} holds {', '.join(present)} but is not a run of quietpaw train "
                          f"({exc}); --force deletes only a run's files: choose another --run-dir") from None


def _saved_config(path: Path) -> dict:
    """config.json of a run as a dict, checked to be a training config; ConfigError naming the file."""
    try:
        data = load_json(path)
        from_dict(TrainConfig, data)
    except FileNotFoundError:
        raise ConfigError(f"{path} does not exist; expected the run's config.json") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text at byte {exc.start}; expected the run's config.json") from None
    except ValueError as exc:  # json.JSONDecodeError, ConfigError
        raise ConfigError(f"{path}: {' '.join(str(exc).split())}; expected the run's config.json") from None
    return data


def _check_unedited(path: Path, saved: dict) -> None:
    """ConfigError listing the differences if config.json says other than the checkpoint's config (a
    hand edit a resume would otherwise overwrite); the fields a resume may change (`RESUME_CHANGES`) and a
    missing file are fine."""
    if not path.exists():
        return
    flat = lambda data: flatten(to_dict(from_dict(TrainConfig, data)))  # noqa: E731
    file, checkpoint = flat(_saved_config(path)), flat(saved)
    differ = [f"{k} ({json.dumps(file.get(k))} in the file, {json.dumps(checkpoint.get(k))} in last.pt)"
              for k in sorted(set(file) | set(checkpoint))
              if k not in RESUME_CHANGES and file.get(k) != checkpoint.get(k)]
    if differ:
        shown = ", ".join(differ[:4]) + (f" and {len(differ) - 4} more" if len(differ) > 4 else "")
        raise ConfigError(f"{path} was edited after last.pt was written: {shown}; --resume continues last.pt's "
                          f"config: undo the edit, or start a new run from the file with --config {path} "
                          f"--run-dir NEW")


def _ranges(numbers: list[int]) -> str:
    """1, 2, 3, 5 as '1-3, 5'."""
    spans: list[list[int]] = []
    for n in numbers:
        if spans and n == spans[-1][1] + 1:
            spans[-1][1] = n
        else:
            spans.append([n, n])
    return ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in spans)


def _remove_run_files(run_dir: Path) -> None:
    for name in RUN_FILES:
        path = run_dir / name
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
