"""`quietpaw sim2sim`: run an exported policy on the full Go2 model (paper Sec. IV-D, sim-to-sim)."""

from __future__ import annotations

import argparse
import json

from quietpaw.cli.governor_args import add_governor_arguments, governor_options, print_governor_events


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sim2sim", help="run an exported policy (ONNX) on the full MuJoCo model with PD torques in the loop",
        description="Runs DIR/policy.onnx with onnxruntime on scene.xml at a finer physics step, 50 Hz policy, "
                    "PD torques computed every physics step. Headless by default; with --viewer: up/down vx "
                    "+-0.1 m/s, left/right yaw rate, ] / [ epsilon +-0.1. Logs one CSV row per policy step.")
    p.add_argument("dir", metavar="DIR", help="exported policy directory (quietpaw export)")
    p.add_argument("--scene", choices=("full", "mjx"), default="full", help="model (default: full scene.xml)")
    p.add_argument("--physics-dt", type=float, default=0.002, help="physics step in s (default: 0.002)")
    p.add_argument("--vx", type=float, default=1.0, help="forward velocity command in m/s (default: 1.0)")
    p.add_argument("--vy", type=float, default=0.0, help="lateral velocity command in m/s (default: 0)")
    p.add_argument("--yaw-rate", type=float, default=0.0, help="yaw rate command in rad/s (default: 0)")
    p.add_argument("--epsilon", type=float, help="noise level (default: the middle of the policy's range)")
    p.add_argument("--epsilon-schedule", metavar="T:EPS,...", help="set epsilon at times, e.g. 0:1.0,10:0.0")
    p.add_argument("--vx-schedule", metavar="T:VX,...", help="set vx at times, e.g. 0:0.5,10:1.5")
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds (default: 20)")
    p.add_argument("--settle", type=float, default=2.0,
                   help="tracking error is averaged after this many s (default: 2)")
    p.add_argument("--viewer", action="store_true", help="show the MuJoCo viewer, in real time")
    p.add_argument("--csv", default="sim2sim.csv", help="per-step log (default: sim2sim.csv)")
    p.add_argument("--compare", action="store_true",
                   help="instead: tracking error and cost at epsilon 0 / 0.5 / 1 on the training model and the "
                        "full model, as a markdown table")
    p.add_argument("--report", metavar="PATH", help="with --compare: also write the table to PATH")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--surface", default="hard", metavar="NAME",
                   help="floor the simulated microphone hears: hard, wood, rubber or carpet (default: hard)")
    add_governor_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from quietpaw.config import atomic_write_bytes
    from quietpaw.deploy import sim2sim as s2s
    from quietpaw.deploy.contract import load_exported, policy_reads
    from quietpaw.outputs import Output, check_outputs

    # output paths first, never on an input: a bad one must not cost the run, nor overwrite the policy
    check_outputs([Output("--report", args.report if args.compare else None),
                   Output("--csv", None if args.compare else args.csv), Output("--plot", args.plot)],
                  [*policy_reads(args.dir)[0], ("--floor-calibration", args.floor_calibration)],
                  policy_reads(args.dir)[1])
    governor, floor = governor_options(args)
    if args.compare and (governor is not None or args.plot):
        raise ValueError("--db-target and --plot do not apply to --compare")
    policy = load_exported(args.dir)
    if args.compare:
        rows = s2s.transfer_table(policy, vx=args.vx, duration_s=args.duration, physics_dt=args.physics_dt,
                                  settle_s=args.settle)
        table = s2s.markdown_table(rows)
        if args.report:
            atomic_write_bytes(args.report, table.encode())
        print(json.dumps(rows, indent=2) if args.json else table, end="" if not args.json else "\n")
        return 0
    schedule = {name: s2s.parse_schedule(text, f"--{name.replace('_', '-')}") if text else ()
                for name, text in (("epsilon_schedule", args.epsilon_schedule), ("vx_schedule", args.vx_schedule))}
    cfg = s2s.Sim2SimConfig(scene=args.scene, physics_dt=args.physics_dt, duration_s=args.duration,
                            settle_s=args.settle, vx=args.vx, vy=args.vy, yaw_rate=args.yaw_rate, epsilon=args.epsilon,
                            surface=args.surface, db_window_s=args.db_window, governor=governor,
                            floor_calibration=floor, **schedule)
    result = s2s.run_sim2sim(policy, cfg, viewer=args.viewer)
    result.write_csv(args.csv)
    if args.plot:
        from quietpaw.deploy.governor_plot import plot_governed

        target = "" if governor is None else f", target {governor.target_db:g} dB(A)"
        plot_governed(result.columns(), args.plot, f"sim2sim {policy.directory.name} on {args.surface}{target}")
    if args.json:
        events = {"governor_events": result.governor_events} if governor is not None else {}
        print(json.dumps({**result.summary, **events}))
    else:
        s = result.summary
        print(f"{args.csv}: {s['duration_s']:.2f} s{' (fell)' if result.fell else ''}, tracking error "
              f"{s['tracking_error']:.3f} m/s, mean vx {s['vx']:.3f} m/s, normalized cost {s['cost']:.3f} "
              f"({s['cost_db']:.1f} dB re E_ref), mic {s['db_a']:.1f} dB(A), touchdowns {s['touchdown_speed']:.2f} m/s "
              f"at {s['cadence']:.1f} steps/s")
        print_governor_events(result.governor_events)
    return 0
