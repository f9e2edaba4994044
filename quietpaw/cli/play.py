"""`quietpaw play`: a policy in the interactive MuJoCo viewer or a browser, epsilon and speed changed live
(SPEC Sec. 1, job 3)."""

from __future__ import annotations

import argparse
import signal
import threading

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8080


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "play", help="watch a policy in the MuJoCo viewer or a browser (--web); epsilon and speed change live",
        description="Run a policy in the interactive MuJoCo viewer (needs a display), in real time, on the terrain "
                    "it was trained on (flat for an exported policy), "
                    "with its epsilon, velocity command and noise cost shown on screen. Keys: Page Up / Page Down "
                    "epsilon +-0.1; Up / Down forward speed +-0.25 m/s; Left / Right yaw rate +-0.2 rad/s; "
                    "Space pause; Backspace restart. RUN_OR_EXPORT_DIR is a training run directory (last.pt), "
                    "a shipped policy directory (policy.pt), a checkpoint file, or an exported directory "
                    "(policy.onnx + policy.json from `quietpaw export`). With --web the same session is served to "
                    "a browser instead (no display needed; docs/viewer.md), its sliders in place of the keys.")
    p.add_argument("policy", metavar="RUN_OR_EXPORT_DIR", help="run directory, checkpoint, or exported directory")
    p.add_argument("--epsilon", type=float, default=0.5, help="epsilon at the start, in [0, 1] (default: 0.5)")
    p.add_argument("--vx", type=float, default=1.0, help="forward-speed command at the start, m/s (default: 1.0)")
    p.add_argument("--torch-threads", type=int, default=1, help="torch threads (default: 1)")
    p.add_argument("--surface", default="hard", help="floor the noise readout hears: hard, wood, rubber or carpet "
                                                     "(default: hard)")
    web = p.add_argument_group("browser viewer (docs/viewer.md)")
    web.add_argument("--web", action="store_true",
                     help="serve the viewer to a browser instead of opening a window (no display needed): sliders "
                          "for epsilon and the velocity command, pause, reset, floor, noise meter and plot")
    web.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"port (default: {DEFAULT_PORT})")
    web.add_argument("--fps", type=float, default=25.0,
                     help="robot poses sent to the page per second (default: 25; fewer for a slow link or browser)")
    web.add_argument("--host", default=DEFAULT_HOST,
                     help=f"address to listen on (default: {DEFAULT_HOST}, this machine only; reach it from "
                          "another with SSH port forwarding. 0.0.0.0 serves every network interface: anyone who "
                          "can reach the machine can then steer the robot)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import torch

    from quietpaw.audio.synth import get_surface
    from quietpaw.demo.play import PlaySession, require_display, run_viewer
    from quietpaw.demo.policies import load_play_policy
    from quietpaw.demo.web import WebConfig, check_address, require_viser, serve

    if args.torch_threads < 1:
        raise ValueError(f"--torch-threads {args.torch_threads}: expected a positive integer")
    get_surface(args.surface)
    if args.web:  # all said before the policy loads: a busy port at once
        check_address(args.host, args.port)
        web = WebConfig(host=args.host, port=args.port, frame_hz=args.fps)
        require_viser()
    else:
        require_display()
    torch.set_num_threads(args.torch_threads)
    policy = load_play_policy(args.policy)
    print(f"playing {policy.description}", flush=True)
    session = PlaySession(policy, epsilon=args.epsilon, vx=args.vx, surface=args.surface)
    if not args.web:
        run_viewer(session)
        return 0
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # Ctrl-C, a kill, a closed SSH: stop the server
        signal.signal(sig, lambda signum, frame: stop.set())
    try:
        serve(session, web, stop, on_ready=lambda url: print(f"serving {url} (Ctrl-C stops)", flush=True))
    finally:
        session.close()
    print("stopped", flush=True)
    return 0
