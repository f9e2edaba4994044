"""`quietpaw demo`: the shipped noise-conditioned policy at a few epsilons and speeds (SPEC Sec. 1, job 3)."""

from __future__ import annotations

import argparse

from quietpaw.demo import SHIPPED_POLICY


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo", help="run the shipped CNCP policy at epsilon 0 / 0.5 / 1: table, plots and a video",
        description="Roll an epsilon-conditioned policy out on flat ground at each epsilon and forward speed "
                    "(deterministic actions, no domain randomization), print a table of normalized cost, dB proxy, "
                    "tracking error and falls, and write DIR/table.md, summary.json, pareto.png, epsilon_curves.png "
                    "and demo.mp4 (or .gif): the robot at epsilon 1 then 0 with a live noise meter. The video "
                    "needs an offscreen OpenGL backend (EGL: apt-get install libegl1 libgl1-mesa-dri; "
                    "MUJOCO_GL=egl is used when unset); without one the table and plots are still written.")
    p.add_argument("--policy", default=str(SHIPPED_POLICY), metavar="PATH",
                   help="checkpoint (.pt), shipped policy directory (policy.pt) or training run directory "
                        f"(last.pt) (default: {SHIPPED_POLICY})")
    p.add_argument("--out", default="demo-output", metavar="DIR", help="output folder (default: demo-output)")
    p.add_argument("--epsilons", type=float, nargs="+", metavar="EPS",
                   help="constraint levels in [0, 1] (default: 0 0.5 1)")
    p.add_argument("--speeds", type=float, nargs="+", metavar="VX",
                   help="forward-speed commands, m/s (default: 1.0 1.5)")
    p.add_argument("--episodes", type=int, metavar="K", help="episodes per cell (default: 3)")
    p.add_argument("--duration", type=float, metavar="S", help="episode length, s (default: 10)")
    p.add_argument("--video-vx", type=float, metavar="VX", help="speed of the video clips, m/s (default: the fastest)")
    p.add_argument("--clip-seconds", type=float, metavar="S", help="length of each video clip, s (default: 4)")
    p.add_argument("--no-video", action="store_true", help="skip the video")
    p.add_argument("--seed", type=int, default=0, help="evaluation seed of the initial states (default: 0)")
    p.add_argument("--torch-threads", type=int, default=2, help="torch threads (default: 2)")
    p.add_argument("--physics-threads", type=int, default=2, help="simulation threads (default: 2)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from quietpaw.demo.gl import prefer_headless

    prefer_headless()  # before mujoco is imported: MuJoCo reads MUJOCO_GL once
    import torch

    from quietpaw.task.commands import check_speeds
    from pathlib import Path

    from quietpaw.demo.clip import ClipConfig
    from quietpaw.demo.runner import OUTPUT_NAMES, DemoConfig, run_demo
    from quietpaw.policy.load import policy_home
    from quietpaw.outputs import Output, check_outputs

    if args.torch_threads < 1:
        raise ValueError(f"--torch-threads {args.torch_threads}: expected a positive integer")
    policy = Path(args.policy)
    check_outputs([Output("--out", args.out, directory=True, names=OUTPUT_NAMES)],  # before the rollouts
                  [("--policy", args.policy if policy.is_file() else None)],
                  [("policy", policy_home(policy))])  # a run's or shipped policy's checkpoint: its directory too
    check_speeds("--speeds", args.speeds or ())
    check_speeds("--video-vx", () if args.video_vx is None else (args.video_vx,))
    torch.set_num_threads(args.torch_threads)
    given = {"epsilons": args.epsilons and tuple(args.epsilons), "speeds": args.speeds and tuple(args.speeds),
             "episodes": args.episodes, "duration_s": args.duration, "video_vx": args.video_vx}
    clip = {"seconds": args.clip_seconds}
    cfg = DemoConfig(**{k: v for k, v in given.items() if v is not None}, seed=args.seed,
                     physics_threads=args.physics_threads, video=not args.no_video,
                     clip=ClipConfig(**{k: v for k, v in clip.items() if v is not None}, seed=args.seed))
    result = run_demo(args.policy, args.out, cfg, progress=not args.no_progress)
    written = ", ".join(sorted(p.name for p in result.files.values()))
    print(f"wrote {result.out_dir}/: {written} ({result.wall_s:.0f} s)")
    return 0
