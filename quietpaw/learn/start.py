"""Starting a training run (paper Alg. 1; SPEC §2): the new run's config, its run directory, resuming.

`quietpaw train` and `quietpaw.train` start runs here. A new run's `TrainConfig` is a preset's (or a saved
config's, or a checkpoint's) with the given top-level fields, then the dotted overrides (`new_config`); its
run directory defaults to runs/<method>-<terrain>-s<seed>[-e<eps>|-w<weight>] (`default_run_dir`). A resumed
run keeps its saved config: only the RESUMABLE fields may change, and the DEFINING ones given must match
(`open_run`). Every refusal (ConfigError / ValueError, one line) comes before a run file changes.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from quietpaw.config import ConfigError, check_output_dir, from_dict, load_json
from quietpaw.policy.config import TrainConfig, make_train_config
from quietpaw.policy.overrides import apply_overrides

if TYPE_CHECKING:
    from quietpaw.learn.runner import Runner
    from quietpaw.learn.videos import VideoConfig

# The fields that define a run; on resume, any of them given must match the saved config.
DEFINING = ("method", "terrain", "seed", "epsilon", "cost_weight", "num_envs", "preset")
# The fields a resumed run may change (they do not change what the run means): `Runner.resume`'s.
RESUMABLE = ("iterations", "torch_threads", "physics_threads", "checkpoint_interval", "device")


def default_run_dir(method: str, terrain: str, seed: int, epsilon: float | None, cost_weight: float | None) -> str:
    """runs/<method>-<terrain>-s<seed>, with -e<epsilon> (saferl) or -w<cost_weight> (morl)."""
    name = f"runs/{method}-{terrain}-s{seed}"
    if epsilon is not None:
        name += f"-e{epsilon:g}"
    if cost_weight is not None:
        name += f"-w{cost_weight:g}"
    return name


def new_config(fields: Mapping[str, Any], terrain: str | None = None, preset: str | None = None,
               config_file: str | None = None, init_from: str | None = None, overrides: Sequence[str] = (),
               other_flags: Iterable[str] = ()) -> TrainConfig:
    """A new run's TrainConfig: the preset's (default cpu; or the saved config in `config_file`, or the
    checkpoint `init_from`'s, which the run then fine-tunes), the top-level `fields` given (method, seed,
    iterations ...), then the dotted `overrides` (`quietpaw.policy.overrides`; `other_flags` are the caller's
    own flags, for the closest-name hint). `terrain` None keeps the source's (flat for a preset)."""
    given = dict(fields)
    if init_from:
        given["init_from"] = init_from
    if config_file or init_from:
        if config_file and init_from:
            raise ConfigError("--config and --init-from exclude each other: the checkpoint holds its run's config")
        source = "--config" if config_file else "--init-from"
        if preset:
            raise ConfigError(f"{source} and --preset exclude each other: a saved config already holds its "
                              f"preset's values")
        from quietpaw.policy.checkpoint import load_checkpoint  # torch

        try:
            saved = (load_json(config_file, TrainConfig) if config_file
                     else from_dict(TrainConfig, load_checkpoint(init_from)["config"]))
        except OSError as exc:
            raise ConfigError(f"{source} {config_file or init_from}: {exc.strerror or exc}") from None
        except ValueError as exc:  # not JSON, or not a training config
            raise ConfigError(f"{source} {config_file or init_from}: {exc}") from None
        env = dataclasses.replace(saved.env, terrain=terrain) if terrain else saved.env
        cfg = dataclasses.replace(saved, env=env, **given)
    else:
        if "method" not in given:
            raise ConfigError("a new run needs its method (or a saved config or checkpoint to start from)")
        cfg = make_train_config(given.pop("method"), terrain or "flat", given.pop("seed", 0), preset or "cpu",
                                **given)
    return apply_overrides(cfg, overrides, other_flags)


def open_run(run_dir: str, cfg: TrainConfig | None = None, resume: bool = False, force: bool = False,
             expect: Mapping[str, object] | None = None, **changes: Any) -> Runner:
    """The runner of a new run of `cfg` in `run_dir` (an existing run there is refused unless `force`), or
    with `resume` of the run saved in `run_dir`, with the RESUMABLE `changes` given (None: keep) and
    refused where a DEFINING value in `expect` differs from the saved one. Decides without touching a run
    file: they change only in `Runner.learn`."""
    from quietpaw.learn.runner import Runner
    from quietpaw.learn.trainer import learner_device
    from quietpaw.sim.mujoco_batch import check_memory

    unknown = sorted(set(changes) - set(RESUMABLE))
    if unknown:
        raise TypeError(f"open_run: unexpected change(s) {unknown}; expected some of {list(RESUMABLE)}")
    if changes.get("device") is not None:
        learner_device(changes["device"])  # ConfigError (one line) without that GPU
    if not resume:
        if cfg is None:
            raise ConfigError("a new run needs its training config")
        learner_device(cfg.device)
        check_output_dir(run_dir, "run directory")
        check_memory(cfg.num_envs)
        return Runner.create(cfg, run_dir, force=force)
    runner = Runner.resume(run_dir, **changes)
    try:
        differ = [f"{k} {v!r} (saved {getattr(runner.cfg, k)!r})" for k, v in (expect or {}).items()
                  if v != getattr(runner.cfg, k)]
        if differ:
            raise ValueError(f"--resume: options differ from the saved run in {run_dir}: {', '.join(differ)}")
        learner_device(runner.cfg.device)  # the saved device, unless the changes moved it
        check_memory(runner.cfg.num_envs)
    except ValueError:
        runner.close()
        raise
    return runner


def video_config(every: int) -> VideoConfig | None:
    """Clips every `every` iterations, or None (said in one line on stderr) without an offscreen OpenGL
    backend. Call it before mujoco is imported: MuJoCo reads MUJOCO_GL once."""
    from quietpaw.demo.gl import prefer_headless, unavailable_reason

    prefer_headless()
    from quietpaw.learn.videos import VideoConfig

    video = VideoConfig(every=every)
    reason = unavailable_reason()
    if reason:
        print(f"no videos: {reason}", file=sys.stderr)
        return None
    return video
