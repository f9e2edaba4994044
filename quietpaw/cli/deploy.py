"""`quietpaw deploy`: run an exported policy on a Unitree Go2 over DDS (paper Sec. IV-D, hardware)."""

from __future__ import annotations

import argparse

from quietpaw.cli.audio import add_calibration_arguments
from quietpaw.cli.governor_args import add_governor_arguments, governor_options


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "deploy", help="run an exported policy on a real (or simulated) Go2 over DDS at 50 Hz",
        description="Checks DIR, releases the robot's sport mode, ramps slowly to the standing pose, then runs "
                    "the policy at its control rate. Any fault (tilt, stale state, bad policy output), the space "
                    "key, remote L2+B and Ctrl-C switch to damping. Keys: w/s vx, a/d vy, q/e yaw rate, x stop "
                    "moving, +/- epsilon; remote: sticks for velocity, up/down pad for epsilon.")
    p.add_argument("dir", metavar="DIR", help="exported policy directory (quietpaw export)")
    p.add_argument("--interface", default="eth0", help="network interface facing the robot (default: eth0)")
    p.add_argument("--domain-id", type=int, default=0, help="DDS domain (default: 0, the Go2's)")
    p.add_argument("--epsilon", type=float, help="noise level at start (default: the middle of the policy's range)")
    p.add_argument("--vx", type=float, default=0.0, help="forward velocity command at start, m/s (default: 0)")
    p.add_argument("--max-vx", type=float, default=1.5, help="vx at full stick, and its limit, m/s (default: 1.5)")
    p.add_argument("--duration", type=float, help="stop into damping after this many seconds (default: Ctrl-C)")
    p.add_argument("--ramp", type=float, default=3.0, help="seconds to ramp to the standing pose (default: 3)")
    p.add_argument("--stand-down", type=float, default=3.0,
                   help="seconds the sport mode gets to lie down before it is released (default: 3)")
    p.add_argument("--log", metavar="PATH", help="write a CSV log of the control loop")
    p.add_argument("--no-keyboard", action="store_true", help="do not read keys from the terminal")
    p.add_argument("--skip-preflight", action="store_true",
                   help="do NOT first run the policy for 3 s in simulation (full model, from standing, the start "
                        "command): a policy that falls, leaves its action clip or moves its joint targets faster "
                        "than 60 rad/s is then not refused before it reaches the motors")
    add_governor_arguments(p)
    m = p.add_argument_group("live microphone (the governor's level; logged without --db-target)")
    m.add_argument("--mic", metavar="DEVICE", help="input device name or index (pip install -e .[mic]), or a "
                                                   "WAV/FLAC file played in real time as a virtual microphone")
    m.add_argument("--mic-rate", type=float, default=44100.0, metavar="HZ", help="sample rate (default: 44100)")
    m.add_argument("--mic-channel", type=int, metavar="N", help="input channel, 0-based (default: 0)")
    m.add_argument("--background", type=float, default=3.0, metavar="S",
                   help="seconds of background measured at start, before the robot moves (default: 3)")
    add_calibration_arguments(m)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import sys

    from pathlib import Path

    from quietpaw.deploy.contract import policy_reads
    from quietpaw.deploy.go2_bridge import BridgeConfig, BridgeError, run_deploy
    from quietpaw.outputs import Output, check_outputs
    from quietpaw.errors import one_line
    from quietpaw.deploy.safety import SafetyConfig

    governor, floor = governor_options(args)
    cfg = BridgeConfig(interface=args.interface, domain_id=args.domain_id, epsilon=args.epsilon, vx=args.vx,
                       max_vx=args.max_vx, duration_s=args.duration, stand_down_s=args.stand_down,
                       safety=SafetyConfig(ramp_s=args.ramp), governor=governor, floor_calibration=floor,
                       preflight=not args.skip_preflight)
    inputs, directories = policy_reads(args.dir)
    mic_file = args.mic if args.mic is not None and Path(args.mic).is_file() else None
    check_outputs([Output("--log", args.log), Output("--plot", args.plot)],  # before the robot moves
                  [*inputs, ("--floor-calibration", args.floor_calibration), ("--mic", mic_file),
                   ("--calibration-tone", args.calibration_tone)], directories)
    mic = _microphone(args)
    try:
        result = run_deploy(args.dir, cfg, keyboard=not args.no_keyboard, mic=mic)
    except BridgeError as exc:
        print(f"quietpaw deploy: error: {one_line(exc)}", file=sys.stderr)
        return 1
    if args.log:
        result.write_log(args.log)
    if args.plot:
        from quietpaw.deploy.governor_plot import plot_governed

        plot_governed(result.columns(), args.plot, f"deploy {args.dir}" + (
            "" if governor is None else f", target {governor.target_db:g} dB(A)"))
    for t, mode, why in result.events:
        print(f"{t:8.2f} s  {mode:8s} {why}")
    print(f"{result.commands_sent} commands sent; robot left in damping ({result.final_reason})")
    return 0 if result.final_reason in ("end of run", "operator interrupt (Ctrl-C)") else 1


def _microphone(args: argparse.Namespace):
    """The LiveMic the --mic options name, or None; calibration options without --mic are refused."""
    from quietpaw.audio.live_mic import LiveMic, LiveMicConfig, open_input
    from quietpaw.cli.audio import calibration_from_args

    if args.mic is None:
        given = [o for o, v in (("--calibration-tone", args.calibration_tone), ("--gain-db", args.gain_db),
                                ("--tone-db", args.tone_db), ("--mic-channel", args.mic_channel)) if v is not None]
        if given:
            raise ValueError(f"{', '.join(given)} {'needs' if len(given) == 1 else 'need'} --mic")
        return None
    calibration = calibration_from_args(args, args.mic_channel)
    cfg = LiveMicConfig(window_s=args.db_window, background_s=args.background)
    return LiveMic(open_input(args.mic, args.mic_rate, args.mic_channel), calibration, cfg)
