"""`quietpaw eval`: roll trained runs out on the paper's evaluation grid (Sec. IV-B, C) into eval.csv."""

from __future__ import annotations

import argparse
import sys

from quietpaw.cli.grid_args import add_grid_arguments


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "eval", help="evaluate trained runs per epsilon and target speed (eval.csv for `quietpaw report`)",
        description="Roll every RUN out on the (epsilon, vx) grid with deterministic actions and no domain "
                    "randomization, and write DIR/eval.csv (one row per run, epsilon and vx) and DIR/summary.json. "
                    "Unconditioned runs are evaluated at their own epsilon (saferl) or at none (morl, ppo).")
    p.add_argument("runs", nargs="+", metavar="RUN",
                   help="training run directory (holds last.pt / best.pt) or a shipped policy directory (policy.pt)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--terrain", choices=("flat", "rough"),
                   help="evaluation ground (default: each run's training terrain)")
    add_grid_arguments(p)
    p.add_argument("--checkpoint", choices=("best", "last"), default="last",
                   help="which checkpoint of each run (default: last)")
    p.add_argument("--no-audio", action="store_true", help="skip the simulated microphone's dB(A)")
    p.add_argument("--surface", default="hard", metavar="NAME",
                   help="floor of the simulated microphone: hard, wood, rubber or carpet (default: hard)")
    p.add_argument("--cost-form", choices=("acoustic", "monotone", "literal"), metavar="FORM",
                   help="measure the noise cost in this form (acoustic, monotone, literal; default: each run's own)")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed of the initial states (default: 0)")
    p.add_argument("--torch-threads", type=int, default=2, metavar="N", help="torch threads (default: 2)")
    p.add_argument("--physics-threads", type=int, default=2, metavar="N", help="simulation threads (default: 2)")
    p.add_argument("--force", action="store_true", help="overwrite an existing DIR/eval.csv")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from quietpaw.api import evaluate
    from quietpaw.evaluation.rollout_grid import DEFAULT_SPEEDS, GridConfig

    grid = GridConfig(
        epsilons=None if args.epsilons is None else tuple(args.epsilons),
        speeds=DEFAULT_SPEEDS if args.speeds is None else tuple(args.speeds),
        terrain=args.terrain, episodes=args.episodes, duration_s=args.duration, settle_s=args.settle,
        checkpoint=args.checkpoint, audio=not args.no_audio, surface=args.surface, cost_form=args.cost_form,
        seed=args.seed, physics_threads=args.physics_threads)
    result = evaluate(args.runs, args.out, grid, force=args.force, torch_threads=args.torch_threads,
                      progress=not args.no_progress,
                      on_warning=lambda text: print(f"quietpaw eval: warning: {text}", file=sys.stderr))
    print(f"wrote {result.csv_path} ({len(result.rows)} rows) and {result.summary_path}")
    return 0
