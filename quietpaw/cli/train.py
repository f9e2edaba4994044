"""`quietpaw train`: train CNCP or a baseline (paper Sec. III-D, IV-A) into a run directory.

The config is the preset's (or a saved one's, `--config`), then the top-level flags below, then the dotted
overrides of every nested field (`quietpaw.policy.overrides`).
"""

from __future__ import annotations

import argparse
import json
import sys

from quietpaw.learn.loggers import LOGGERS
from quietpaw.policy.methods import METHODS

# The top-level TrainConfig fields the flags set, by flag (--terrain sets env.terrain, --preset picks the start).
FIELDS = {**{name: name for name in ("method", "seed", "epsilon", "cost_weight", "iterations", "num_envs",
                                     "torch_threads", "physics_threads", "device")},
          "checkpoint_every": "checkpoint_interval"}


class _Help(argparse.Action):
    """--help: the flags, then every config field with its type and default (of the --preset/--terrain given
    before it)."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        from quietpaw.policy.overrides import print_help
        from quietpaw.policy.config import make_train_config

        parser.print_help()
        print("\nConfig overrides: every nested field of the training config, applied last "
              "(e.g. --ppo.learning-rate 3e-4 --lagrange.kp 0.5 --env.cost.delta-l-db 12).\n")
        sys.stdout.flush()
        print_help(make_train_config("cncp", namespace.terrain or "flat", preset=namespace.preset or "cpu"))


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "train", help="train a noise-conditioned policy or a baseline", add_help=False,
        description="Train one policy. saferl needs --epsilon, morl needs --cost-weight. "
                    "The run directory defaults to runs/<method>-<terrain>-s<seed>[-e<eps>|-w<weight>]. "
                    "Any field of the training config can be set with a dotted flag (listed below the options).")
    p.add_argument("-h", "--help", action=_Help, nargs=0,
                   help="show this help, with every config field, its type and default, and exit")
    p.add_argument("--method", choices=tuple(METHODS), help="required, unless --config gives it")
    p.add_argument("--terrain", choices=("flat", "rough"), help="ground (default: flat)")
    p.add_argument("--seed", type=int, help="random seed (default: 0)")
    p.add_argument("--epsilon", type=float, help="saferl: the constraint level (normalized cost, 0..1)")
    p.add_argument("--cost-weight", type=float, help="morl: w in the reward r - w*c")
    p.add_argument("--iterations", type=int, help="PPO iterations (default: the preset's; with --resume, "
                                                   "a larger value extends the run)")
    p.add_argument("--num-envs", type=int, help="parallel environments (default: the preset's)")
    p.add_argument("--preset", choices=("cpu", "paper"), help="sizes (default: cpu)")
    p.add_argument("--torch-threads", type=int, help="torch threads (default: 2)")
    p.add_argument("--physics-threads", type=int, help="simulation threads (default: 2)")
    p.add_argument("--device", help="torch device of the learner (networks, rollout storage, update): cpu, cuda or "
                                    "cuda:K (default: cpu; the simulation always runs on the CPU; may change with "
                                    "--resume)")
    p.add_argument("--checkpoint-every", type=int, metavar="N",
                   help="write last.pt (and best.pt) every N iterations (default: the preset's, 50 on cpu; may "
                        "change with --resume)")
    p.add_argument("--run-dir", help="output directory (default: see above)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in the run directory from last.pt (a run stopped before its first "
                        "checkpoint starts over)")
    p.add_argument("--force", action="store_true", help="delete an existing run in the run directory first")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--config", metavar="FILE.json",
                   help="start from a saved training config (a run's config.json reproduces the run) instead of a "
                        "preset; the flags and overrides apply on top")
    p.add_argument("--init-from", metavar="CKPT.pt",
                   help="fine-tune: start from another run's checkpoint (its networks, optimizer, multipliers, "
                        "curriculum and iteration; its metrics.csv rows up to there) under its config with the "
                        "flags and overrides given on top; --iterations counts from the source's start")
    p.add_argument("--logger", choices=LOGGERS, default="tensorboard",
                   help="where the scalars, the config and the clips go (default: tensorboard; wandb needs "
                        "pip install 'quietpaw[wandb]', and logs offline unless a W&B server is configured)")
    p.add_argument("--video-every", type=int, metavar="N",
                   help="every N iterations, a 2 s clip of the policy at epsilon 1 and 0 into RUN/videos/ and the "
                        "logger, rendered in a background process (needs an offscreen OpenGL backend)")
    p.set_defaults(func=run, overrides=[], own_flags=tuple(s for a in p._actions for s in a.option_strings))


def run(args: argparse.Namespace) -> int:
    from quietpaw.config import ConfigError
    from quietpaw.learn.loggers import check_logger
    from quietpaw.learn.start import DEFINING, default_run_dir, open_run, video_config

    if args.resume and args.force:
        raise ValueError("--resume and --force exclude each other: continue the run, or start it over")
    if args.method is None and args.config is None and args.init_from is None and not (args.resume and args.run_dir):
        raise ConfigError("the following arguments are required: --method (or --config FILE.json, --init-from "
                          "CKPT.pt, or --resume with --run-dir)")
    if args.resume and (args.config or args.init_from or args.overrides):
        given = "--config" if args.config else "--init-from" if args.init_from else args.overrides[0].split("=", 1)[0]
        raise ConfigError(f"--resume continues the saved config; {given} would change it (only --iterations, "
                          f"--torch-threads, --physics-threads, --checkpoint-every and --device may change)")
    check_logger(args.logger)
    video = video_config(args.video_every) if args.video_every is not None else None  # before mujoco is imported

    from quietpaw.learn.runner import StopSignals

    if args.resume:
        run_dir = args.run_dir or default_run_dir(args.method, args.terrain or "flat", args.seed or 0, args.epsilon,
                                                  args.cost_weight)
        runner = open_run(run_dir, resume=True,
                          expect={k: getattr(args, k) for k in DEFINING if getattr(args, k) is not None},
                          iterations=args.iterations, torch_threads=args.torch_threads,
                          physics_threads=args.physics_threads, checkpoint_interval=args.checkpoint_every,
                          device=args.device)
        if runner.restarted:
            print(f"{run_dir}: no checkpoint yet (stopped before its first one); starting the run over from its "
                  f"config.json", file=sys.stderr)
    else:
        cfg = train_config(args)
        run_dir = args.run_dir or default_run_dir(cfg.method, cfg.terrain, cfg.seed, cfg.epsilon, cfg.cost_weight)
        runner = open_run(run_dir, cfg, force=args.force)
    print(f"{run_dir}: {compact(runner.cfg)} (in full: {run_dir}/config.json)")
    with StopSignals() as stop:  # SIGINT / SIGTERM: finish the iteration, checkpoint it, stop
        metrics = runner.learn(progress=not args.no_progress, logger=args.logger, video=video, stop=stop)
    if metrics:
        print(f"{run_dir}: iteration {metrics['iteration']}, tracking error {metrics['tracking_error']:.3f} m/s, "
              f"cost per step {metrics['cost_per_step']:.3f}, {metrics['fps']:.0f} samples/s")
    else:
        print(f"{run_dir}: already at {runner.cfg.iterations} iterations; nothing to do")
    return 0


def train_config(args: argparse.Namespace):
    """The new run's TrainConfig (`quietpaw.learn.start.new_config`) from the flags and the overrides."""
    from quietpaw.learn.start import new_config

    return new_config({field: getattr(args, flag) for flag, field in FIELDS.items() if getattr(args, flag) is not None},
                      terrain=args.terrain, preset=args.preset, config_file=args.config, init_from=args.init_from,
                      overrides=args.overrides, other_flags=args.own_flags)


def compact(cfg) -> str:
    """The config on one line: its top-level fields, then the nested ones that differ from TrainConfig's
    defaults, as name=value."""
    from quietpaw.config import flatten, to_dict
    from quietpaw.policy.config import TrainConfig

    values, defaults = flatten(to_dict(cfg)), flatten(to_dict(TrainConfig()))
    shown = [k for k in values if "." not in k] + [k for k in values if "." in k and values[k] != defaults.get(k)]
    return " ".join(f"{k}={json.dumps(values[k]) if isinstance(values[k], (list, str)) else values[k]}"
                    for k in shown)
