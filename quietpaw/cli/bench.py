"""`quietpaw bench`: throughput measurements (environment, training)."""

from __future__ import annotations

import argparse
import json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure throughput")
    bsub = p.add_subparsers(dest="what", metavar="WHAT")
    bsub.required = True

    e = bsub.add_parser("env", help="task steps/s against bare physics steps/s")
    e.add_argument("--num-envs", type=int, default=1024)
    e.add_argument("--steps", type=int, default=200, help="policy steps to time (per measurement)")
    e.add_argument("--scene", choices=("mjx", "full"), default="mjx")
    e.add_argument("--terrain", choices=("flat", "rough"), default="flat")
    e.add_argument("--threads", type=int, default=None, help="physics threads (default: all cores)")
    e.add_argument("--no-randomization", action="store_true", help="switch domain randomization off")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=_bench_env)

    t = bsub.add_parser("train", help="samples/s of collection and of the update, per iteration")
    t.add_argument("--num-envs", type=int, default=1024)
    t.add_argument("--iterations", type=int, default=3, help="timed iterations (after one warm-up)")
    t.add_argument("--method", default="cncp")
    t.add_argument("--preset", choices=("cpu", "paper"), default="cpu")
    t.add_argument("--terrain", choices=("flat", "rough"), default="flat")
    t.add_argument("--torch-threads", type=int, default=None)
    t.add_argument("--physics-threads", type=int, default=None)
    t.add_argument("--device", default="cpu", help="torch device of the learner: cpu, cuda or cuda:K (default: cpu)")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=_bench_train)


def _bench_env(args: argparse.Namespace) -> int:
    from quietpaw.sim.go2 import SimConfig
    from quietpaw.task.bench import bench_env
    from quietpaw.task.config import EnvConfig

    if args.threads is not None and args.threads < 1:
        raise ValueError(f"--threads {args.threads}: expected a positive number of physics threads")
    cfg = EnvConfig(terrain=args.terrain, sim=SimConfig(scene=args.scene))
    cfg.randomization.enabled = not args.no_randomization
    r = bench_env(cfg, args.num_envs, args.steps, args.threads)
    if args.json:
        print(json.dumps(r))
    else:
        print(f"{r['num_envs']} envs, {r['scene']}/{r['terrain']}, {r['threads']} threads: "
              f"task {r['env_steps_per_s']:,.0f} steps/s, bare physics {r['raw_steps_per_s']:,.0f} steps/s, "
              f"ratio {r['ratio']:.3f}")
    return 0


def _bench_train(args: argparse.Namespace) -> int:
    from quietpaw.learn.bench import bench_train

    r = bench_train(args.num_envs, args.iterations, args.method, args.preset, args.terrain,
                    torch_threads=args.torch_threads, physics_threads=args.physics_threads, device=args.device)
    if args.json:
        print(json.dumps(r))
    else:
        print(f"{r['method']} ({r['preset']}, learner on {r['device']}), {r['num_envs']} envs x "
              f"{r['steps_per_env']} steps: "
              f"collect {r['collect_fps']:,.0f} samples/s, update {r['update_fps']:,.0f} samples/s, "
              f"end to end {r['fps']:,.0f} samples/s")
    return 0
