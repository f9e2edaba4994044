"""`quietpaw calibrate-surface`: fit a floor's level L(epsilon, speed) for the noise governor from a short sweep."""

from __future__ import annotations

import argparse
import json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate-surface", help="sweep epsilon and speed on one floor and fit the noise governor's level model",
        description="Runs the exported policy sim-to-sim at each epsilon of a grid at a few forward speeds, hears "
                    "each run with the simulated microphone on --surface, and fits the level L(eps, v) = a + b eps "
                    "+ c log10 v + d eps log10 v (dB(A), monotone in both) that sim2sim and deploy read with "
                    "--floor-calibration.")
    p.add_argument("dir", metavar="DIR", help="exported policy directory (quietpaw export)")
    p.add_argument("--surface", default="hard", metavar="NAME",
                   help="the floor: hard, wood, rubber or carpet (default: hard)")
    p.add_argument("--out", required=True, metavar="FILE.json", help="where to write the floor calibration")
    p.add_argument("--epsilons", type=float, nargs="+", default=[0.0, 0.5, 1.0], metavar="EPS",
                   help="epsilon grid (default: 0 0.5 1)")
    p.add_argument("--speeds", type=float, nargs="+", default=[0.5, 1.0, 1.5], metavar="VX",
                   help="forward speeds, m/s (default: 0.5 1.0 1.5)")
    p.add_argument("--measure", type=float, default=5.0, metavar="S", help="seconds heard per point (default: 5)")
    p.add_argument("--settle", type=float, default=2.0, metavar="S", help="seconds before hearing (default: 2)")
    p.add_argument("--db-window", type=float, default=1.0, metavar="S",
                   help="the microphone's sliding window, s, as the governor will use (default: 1)")
    p.add_argument("--scene", choices=("full", "mjx"), default="full", help="model (default: full scene.xml)")
    p.add_argument("--physics-dt", type=float, default=0.002, help="physics step in s (default: 0.002)")
    p.add_argument("--json", action="store_true", help="print the calibration as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from quietpaw.config import to_dict
    from quietpaw.deploy.contract import load_exported, policy_reads
    from quietpaw.outputs import Output, check_outputs
    from quietpaw.deploy.sim2sim import Sim2SimConfig
    from quietpaw.deploy.surface_sweep import SweepConfig, calibrate_surface

    check_outputs([Output("--out", args.out)], *policy_reads(args.dir))
    cfg = SweepConfig(tuple(args.epsilons), tuple(args.speeds), args.measure)  # the grid and --measure first
    cfg = replace(cfg, base=Sim2SimConfig(scene=args.scene, physics_dt=args.physics_dt, settle_s=args.settle,
                                          duration_s=args.settle + args.db_window + args.measure,
                                          surface=args.surface, db_window_s=args.db_window))
    policy = load_exported(args.dir)
    for eps in cfg.epsilons:
        policy.contract.check_epsilon(eps)

    def progress(sample: tuple[float, float, float]) -> None:
        if not args.json:
            print(f"  epsilon {sample[0]:g}, {sample[1]:g} m/s: {sample[2]:.1f} dB(A)", flush=True)

    model = calibrate_surface(policy, cfg, progress)
    model.save(args.out)
    if args.json:
        print(json.dumps(to_dict(model), indent=2))
        return 0
    print(f"{args.out}: L = {model.a:.1f} {model.b:+.2f} eps {model.c:+.1f} log10(v) {model.d:+.2f} eps log10(v) "
          f"dB(A) on {model.surface}, rms residual {model.rms_residual_db:.2f} dB")
    print("| vx (m/s) | epsilon 0 (dB(A)) | epsilon 1 (dB(A)) | knob (dB) |\n|---|---|---|---|")
    for v in cfg.speeds:
        print(f"| {v:g} | {model.level(0.0, v):.1f} | {model.level(1.0, v):.1f} | {model.eps_slope(v):.1f} |")
    return 0
