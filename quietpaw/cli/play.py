"""`quietpaw play`: a policy in the interactive MuJoCo viewer, epsilon and speed changed live (SPEC Sec. 1, job 3)."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "play", help="watch a policy in the MuJoCo viewer; keys change epsilon and speed live",
        description="Run a policy in the interactive MuJoCo viewer (needs a display), in real time, on the terrain "
                    "it was trained on (flat for an exported policy), "
                    "with its epsilon, velocity command and noise cost shown on screen. Keys: Page Up / Page Down "
                    "epsilon +-0.1; Up / Down forward speed +-0.25 m/s; Left / Right yaw rate +-0.2 rad/s; "
                    "Space pause; Backspace restart. RUN_OR_EXPORT_DIR is a training run directory (last.pt), "
                    "a shipped policy directory (policy.pt), a checkpoint file, or an exported directory "
                    "(policy.onnx + policy.json from `quietpaw export`).")
    p.add_argument("policy", metavar="RUN_OR_EXPORT_DIR", help="run directory, checkpoint, or exported directory")
    p.add_argument("--epsilon", type=float, default=0.5, help="epsilon at the start, in [0, 1] (default: 0.5)")
    p.add_argument("--vx", type=float, default=1.0, help="forward-speed command at the start, m/s (default: 1.0)")
    p.add_argument("--torch-threads", type=int, default=1, help="torch threads (default: 1)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from quietpaw.demo.play import PlaySession, run_viewer
    from quietpaw.demo.policies import load_play_policy

    if args.torch_threads < 1:
        raise ValueError(f"--torch-threads {args.torch_threads}: expected a positive integer")
    torch.set_num_threads(args.torch_threads)
    policy = load_play_policy(args.policy)
    print(f"playing {policy.description}")
    run_viewer(PlaySession(policy, epsilon=args.epsilon, vx=args.vx))
    return 0
