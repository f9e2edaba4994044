"""`quietpaw calibrate-cost`: measure the acoustic cost's loud reference E_ref and show the knob's reach."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate-cost", help="measure E_ref of the acoustic cost and what the epsilon knob then covers",
        description="Measure the mean step energy E_bar of a loud reference with the acoustic cost (SPEC Sec. 2): "
                    "a policy at epsilon 1 and the fastest evaluated speed, or the scripted vigorous trot "
                    "('trot'). With --knob POLICY, print per evaluated speed that policy's epsilon-1 level in dB "
                    "below E_ref and the epsilon below which that speed's constraint binds.")
    p.add_argument("reference", metavar="REFERENCE", help="'trot' or a run / shipped policy directory")
    p.add_argument("--vx", type=float, default=2.25, help="forward speed of a policy reference, m/s (default 2.25)")
    p.add_argument("--episodes", type=int, default=4, help="episodes of a policy reference (default 4)")
    p.add_argument("--duration", type=float, default=20.0, metavar="S", help="episode length, s (default 20)")
    p.add_argument("--delta-l", type=float, default=None, metavar="DB",
                   help="the knob's span dL in dB (default: the configured one)")
    p.add_argument("--knob", metavar="POLICY", help="a conditioned policy whose epsilon-1 levels per speed to show")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from quietpaw.evaluation import calibrate
    from quietpaw.task.cost import CostConfig

    # every input is checked before any rollout: a bad --knob must not cost a measurement first
    if not (math.isfinite(args.vx) and 0 < args.vx < 10):
        raise ValueError(f"--vx {args.vx}: expected a forward speed in (0, 10) m/s")
    if args.episodes < 1:
        raise ValueError(f"--episodes {args.episodes}: expected a positive number of episodes")
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise ValueError(f"--duration {args.duration}: expected a positive episode length in seconds")
    policies = [("--knob", args.knob)] if args.knob is not None else []
    if args.reference != calibrate.TROT:
        policies.append(("REFERENCE", args.reference))
    for option, path in policies:
        if not Path(path).is_dir():
            raise FileNotFoundError(f"{option} {path}: not a directory; expected a run or shipped policy directory"
                                    + (" (or 'trot')" if option == "REFERENCE" else ""))
    cost = CostConfig() if args.delta_l is None else CostConfig(delta_l_db=args.delta_l)
    if args.reference == calibrate.TROT:
        ref = calibrate.measure_trot(args.duration)
    else:
        ref = calibrate.measure_policy(args.reference, args.vx, args.episodes, args.duration)
    out = {"reference": ref.name, "vx": ref.vx, "e_ref": ref.energy, "episodes": ref.episodes,
           "seconds": ref.seconds, "delta_l_db": cost.delta_l_db, "configured_e_ref": cost.e_ref,
           "configured_db": 10 * math.log10(ref.energy / cost.e_ref)}
    if args.knob:
        out["knob"] = calibrate.knob_table(args.knob, ref.energy, cost.delta_l_db)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"E_ref = {ref.energy:.4g} (mean step energy of {ref.name} at {ref.vx:g} m/s, {ref.episodes} x "
          f"{ref.seconds:g} s): {out['configured_db']:+.1f} dB re the configured E_ref {cost.e_ref:g}")
    print(f"with dL = {cost.delta_l_db:g} dB, epsilon 0 asks for {cost.delta_l_db:g} dB below E_ref, "
          f"epsilon 0.5 for {cost.delta_l_db / 2:g} dB")
    if args.knob:
        print(f"\n{args.knob} at epsilon 1:")
        print("| vx (m/s) | E_bar | dB re E_ref | constraint binds below epsilon |\n|---|---|---|---|")
        for r in out["knob"]:
            print(f"| {r['vx']:g} | {r['energy']:.4g} | {r['db_re_ref']:.1f} | {r['binds_below_epsilon']:.2f} |")
    return 0
