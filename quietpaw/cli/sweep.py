"""`quietpaw sweep`: the paper's training grid on Ray (`sweep paper`), and where its runs stand (`sweep status`)."""

from __future__ import annotations

import argparse
import os
import sys
from collections import Counter
from pathlib import Path

from quietpaw.cli.grid_args import add_grid_arguments
from quietpaw.learn.loggers import LOGGERS
from quietpaw.policy.methods import METHODS


def register(subparsers) -> None:
    p = subparsers.add_parser("sweep", help="train the paper's grid of runs on Ray, and follow it",
                              description="The paper's grid of training runs as Ray tasks, one per run directory "
                                          "(docs/sweep.md).")
    sub = p.add_subparsers(dest="what", metavar="WHAT")
    sub.required = True

    paper = sub.add_parser(
        "paper", help="train (or resume) every run of the grid, then evaluate and report each terrain",
        description="Per terrain and seed: CNCP, CONC, R&C, Oracle SafeRL at each evaluation epsilon, Oracle MORL at "
                    "each --morl-weights value, and PPO, each a Ray task training ROOT/<run> (the name quietpaw train "
                    "gives it). A rerun skips done runs and resumes interrupted ones. When a terrain's runs have "
                    "finished, its runs are evaluated and reported into ROOT/report/<terrain>/. Dotted config "
                    "overrides (quietpaw train --help) apply to every run.")
    paper.add_argument("--terrain", choices=("flat", "rough", "both"), default="both", help="(default: both)")
    paper.add_argument("--seeds", type=int, default=3, metavar="N", help="seeds 0 .. N-1 (default: 3)")
    paper.add_argument("--oracle-seeds", type=int, metavar="N",
                       help="seeds 0 .. N-1 of Oracle SafeRL, Oracle MORL and PPO (default: --seeds)")
    paper.add_argument("--methods", nargs="+", choices=tuple(METHODS), default=tuple(METHODS), metavar="METHOD",
                       help=f"a subset of {', '.join(METHODS)} (default: all)")
    paper.add_argument("--morl-weights", type=float, nargs="+", default=(), metavar="W",
                       help="Oracle MORL's cost weights w in r - w*c, one per evaluation epsilon (default: "
                            "0.004 0.008 ... 0.512, doubling; needed with an --epsilons grid of another size)")
    paper.add_argument("--preset", choices=("cpu", "paper"), default="cpu", help="sizes (default: cpu)")
    paper.add_argument("--root", default="runs", help="folder of the run directories and the report (default: runs); "
                                                      "on a cluster, a path every node sees")
    paper.add_argument("--address", help="a Ray cluster to join (e.g. auto, or HOST:6379; default: a local Ray on "
                                         "this machine's cores)")
    paper.add_argument("--max-parallel", type=int, metavar="N", help="at most N runs at once (default: as many as "
                                                                     "the cluster's CPUs and GPUs allow)")
    paper.add_argument("--max-retries", type=int, default=3, metavar="N",
                       help="Ray retries of a run whose worker died (default: 3); each resumes")
    paper.add_argument("--dry-run", action="store_true",
                       help="print the plan, its resources, samples and estimated wall time; train nothing")
    paper.add_argument("--samples-per-s", type=float, metavar="S",
                       help="with --dry-run: one run's throughput (default: measured here, as quietpaw bench train)")
    train = paper.add_argument_group("every run's config (default: the preset's)")
    train.add_argument("--iterations", type=int, metavar="N", help="PPO iterations of each run")
    train.add_argument("--oracle-iterations", type=int, metavar="N",
                       help="PPO iterations of each saferl, morl and ppo run (default: --iterations); each learns "
                            "one level only")
    train.add_argument("--num-envs", type=int, metavar="N", help="parallel environments of each run")
    train.add_argument("--checkpoint-every", type=int, metavar="N",
                       help="write last.pt (and best.pt) every N iterations")
    train.add_argument("--torch-threads", type=int, metavar="N",
                       help="torch threads; a run's task declares the larger of the two thread counts as its CPUs")
    train.add_argument("--physics-threads", type=int, metavar="N", help="simulation threads")
    train.add_argument("--device", choices=("cpu", "cuda"), help="the learner's device; cuda: each task asks Ray for "
                                                                 "a GPU")
    train.add_argument("--logger", choices=LOGGERS, default="tensorboard", help="(default: tensorboard)")
    evaluation = paper.add_argument_group("evaluation (default: the protocol, as quietpaw eval)")
    add_grid_arguments(evaluation, prefix="eval-", nargs="+", epsilons_also=", and Oracle SafeRL's training levels")
    paper.set_defaults(func=run_paper, overrides=[],
                       own_flags=tuple(s for a in paper._actions for s in a.option_strings))

    status = sub.add_parser("status", help="the state of every planned run",
                            description="One row per run of the last sweep planned in ROOT: pending, running, done, "
                                        "failed (with the reason) or interrupted, its iteration, last checkpoint and "
                                        "training time.")
    status.add_argument("--root", default="runs", help="the sweep's --root (default: runs)")
    status.set_defaults(func=run_status)


def plan_from(args: argparse.Namespace):
    """The sweep's plan and every run's config (checked: a bad value is one ConfigError line)."""
    from quietpaw.task.commands import check_speeds
    from quietpaw.evaluation.rollout_grid import DEFAULT_EPSILONS, DEFAULT_SPEEDS
    from quietpaw.sweep.plan import EvalSettings, make_plan, train_configs

    check_speeds("--speeds", args.speeds or ())
    evaluation = EvalSettings(epsilons=tuple(args.epsilons or DEFAULT_EPSILONS),
                              speeds=tuple(args.speeds or DEFAULT_SPEEDS), episodes=args.eval_episodes,
                              duration_s=args.eval_duration, settle_s=args.eval_settle)
    plan = make_plan(args.terrain, args.seeds, args.methods, tuple(args.morl_weights), args.preset, args.iterations,
                     evaluation, oracle_seeds=args.oracle_seeds, oracle_iterations=args.oracle_iterations,
                     num_envs=args.num_envs, checkpoint_interval=args.checkpoint_every,
                     torch_threads=args.torch_threads, physics_threads=args.physics_threads, device=args.device,
                     overrides=tuple(args.overrides), logger=args.logger)
    return plan, train_configs(plan, args.own_flags)


def run_paper(args: argparse.Namespace) -> int:
    from quietpaw.config import check_output_dir
    from quietpaw.learn.loggers import check_logger

    check_logger(args.logger)
    plan, configs = plan_from(args)
    check_output_dir(args.root, "--root")
    if args.dry_run:
        return _dry_run(args, plan, configs)
    from quietpaw.sweep.tasks import run_sweep

    result = run_sweep(args.root, plan, configs, address=args.address, max_parallel=args.max_parallel,
                       max_retries=args.max_retries, say=lambda line: print(line, flush=True))
    done = list(result.outcomes.values())
    trained = sum(o.action != "skipped" for o in done)
    print(f"sweep {args.root}: {len(done)} of {len(plan.runs)} runs done ({trained} trained now, "
          f"{len(done) - trained} done already), {len(result.failures)} failed; "
          f"quietpaw sweep status --root {args.root}")
    return 1 if result.failures else 0


def _dry_run(args: argparse.Namespace, plan, configs) -> int:
    """The plan: every run with its state, resources and remaining samples, then the estimated wall time."""
    from quietpaw.sweep.plan import estimate, measure_samples_per_s, remaining_samples, resources
    from quietpaw.sweep.status import duration_text, run_status

    root = Path(args.root)
    states = {run.name: run_status(root / run.name, plan.iterations_of(run)) for run in plan.runs}
    samples = {name: 0 if states[name].state == "done" else remaining_samples(cfg, states[name].checkpoint)
               for name, cfg in configs.items()}
    first = next(iter(configs.values()))
    per_run = resources(first)["num_cpus"]
    if args.max_parallel is not None:
        slots, why = args.max_parallel, "--max-parallel"
    else:
        slots = max(1, (os.cpu_count() or 1) // per_run)
        why = f"this machine's {os.cpu_count()} cores / {per_run} per run"
    if args.samples_per_s is not None:
        samples_per_s, source = args.samples_per_s, "--samples-per-s"
    else:
        print(f"measuring one run's throughput here ({first.num_envs} envs; --samples-per-s skips this) ...",
              file=sys.stderr, flush=True)
        samples_per_s, source = measure_samples_per_s(first), "measured here, quietpaw bench train"
    est = estimate(list(samples.values()), samples_per_s, slots)  # a bad value is one line, before the table
    print("| run | state | iterations | CPUs | GPUs | samples to train |\n|---|---|---|---|---|---|")
    for name, cfg in configs.items():
        need = resources(cfg)
        print(f"| {name} | {states[name].state} | {cfg.iterations} | {need['num_cpus']} | {need['num_gpus']} | "
              f"{samples[name]:,} |")
    counts = Counter(cfg.iterations for cfg in configs.values())
    per_count = ", ".join(f"{n} at {iterations} iterations" for iterations, n in sorted(counts.items(), reverse=True))
    print(f"\n{len(plan.runs)} planned runs ({per_count}), {est.runs} to train: {est.samples:,} samples at "
          f"{est.samples_per_s:,.0f} samples/s per run ({source}), {est.slots} at once ({why}): about "
          f"{duration_text(est.wall_s)} (h:mm:ss) of wall time, then the evaluation. Nothing was started (--dry-run).")
    return 0


def run_status(args: argparse.Namespace) -> int:
    from quietpaw.sweep.plan import load_plan
    from quietpaw.sweep.status import status_table, sweep_status

    plan = load_plan(args.root)
    print(status_table(sweep_status(Path(args.root), plan)))
    return 0
