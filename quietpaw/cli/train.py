"""`quietpaw train`: train CNCP or a baseline (paper Sec. III-D, IV-A) into a run directory."""

from __future__ import annotations

import argparse

from quietpaw.learn.methods import METHODS

# Options that define a run; with --resume, any of them given must match the saved config.
DEFINING = ("method", "terrain", "seed", "epsilon", "cost_weight", "num_envs", "preset")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "train", help="train a noise-conditioned policy or a baseline",
        description="Train one policy. saferl needs --epsilon, morl needs --cost-weight. "
                    "The run directory defaults to runs/<method>-<terrain>-s<seed>[-e<eps>|-w<weight>].")
    p.add_argument("--method", required=True, choices=tuple(METHODS))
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
    p.set_defaults(func=run)


def default_run_dir(method: str, terrain: str, seed: int, epsilon: float | None, cost_weight: float | None) -> str:
    name = f"runs/{method}-{terrain}-s{seed}"
    if epsilon is not None:
        name += f"-e{epsilon:g}"
    if cost_weight is not None:
        name += f"-w{cost_weight:g}"
    return name


def run(args: argparse.Namespace) -> int:
    import sys

    from quietpaw.config import check_output_dir
    from quietpaw.learn.config import make_train_config
    from quietpaw.learn.runner import Runner
    from quietpaw.learn.trainer import learner_device
    from quietpaw.sim.mujoco_batch import check_memory

    if args.resume and args.force:
        raise ValueError("--resume and --force exclude each other: continue the run, or start it over")
    terrain, seed, preset = args.terrain or "flat", args.seed or 0, args.preset or "cpu"
    run_dir = args.run_dir or default_run_dir(args.method, terrain, seed, args.epsilon, args.cost_weight)
    if args.device is not None:
        learner_device(args.device)  # before any run file is touched; ConfigError (one line) without that GPU
    if args.resume:
        runner = Runner.resume(run_dir, iterations=args.iterations, torch_threads=args.torch_threads,
                               physics_threads=args.physics_threads, checkpoint_interval=args.checkpoint_every,
                               device=args.device)
        given = {k: getattr(args, k) for k in DEFINING if getattr(args, k) is not None}
        differ = [f"{k} {v!r} (saved {getattr(runner.cfg, k)!r})" for k, v in given.items()
                  if v != getattr(runner.cfg, k)]
        if differ:
            runner.close()
            raise ValueError(f"--resume: options differ from the saved run in {run_dir}: {', '.join(differ)}")
        try:
            learner_device(runner.cfg.device)  # the saved device, unless --device changed it
        except ValueError:
            runner.close()
            raise
        if runner.restarted:
            print(f"{run_dir}: no checkpoint yet (stopped before its first one); starting the run over from its "
                  f"config.json", file=sys.stderr)
    else:
        cfg = make_train_config(args.method, terrain, seed, preset, epsilon=args.epsilon,
                                cost_weight=args.cost_weight, iterations=args.iterations, num_envs=args.num_envs,
                                torch_threads=args.torch_threads, physics_threads=args.physics_threads,
                                checkpoint_interval=args.checkpoint_every, device=args.device)
        check_output_dir(run_dir, "run directory")
        check_memory(cfg.num_envs)  # before Runner.create, which --force lets delete the old run
        runner = Runner.create(cfg, run_dir, force=args.force)
    metrics = runner.learn(progress=not args.no_progress)
    if metrics:
        print(f"{run_dir}: iteration {metrics['iteration']}, tracking error {metrics['tracking_error']:.3f} m/s, "
              f"cost per step {metrics['cost_per_step']:.3f}, {metrics['fps']:.0f} samples/s")
    else:
        print(f"{run_dir}: already at {runner.cfg.iterations} iterations; nothing to do")
    return 0
