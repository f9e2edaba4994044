"""Read training runs at equal iterations: the knob probe (`quietpaw.evaluation.probe`) on saved checkpoints.

    python benchmarks/reprobe.py CKPT.pt [CKPT.pt ...] [--out TABLE.csv] [--seed S]

Each checkpoint (a run's snapshots, e.g. RUN/snap/it*.pt, or last.pt / best.pt) is probed with
today's ProbeConfig defaults (not the config the run saved, so runs trained before the probe
scored the knob are read on the same scale), and one row per checkpoint is printed as a Markdown
table and written to TABLE.csv: the run, iteration, knob on the training model and on the elliptic
cone, the quiet end's dB(A) and tracking at 1 m/s, the gates and the score.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
from pathlib import Path

from quietpaw.cli import run_script
from quietpaw.config import atomic_write_bytes
from quietpaw.evaluation.probe import probe
from quietpaw.policy.config import ProbeConfig
from quietpaw.policy.load import load_policy
from quietpaw.outputs import Output, check_outputs

SHOWN = ("probe_knob_mjx_db", "probe_knob_cone_db", "probe_quiet_db_a", "probe_quiet_tracking_error",
         "probe_worst_tracking_error", "probe_monotone_rise_db", "probe_fall_rate", "probe_score")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoints", nargs="+", help="checkpoint files (.pt)")
    p.add_argument("--out", help="CSV table to write (default: none)")
    p.add_argument("--seed", type=int, default=ProbeConfig.seed, help="probe seed (default: the probe's)")
    p.add_argument("--physics-threads", type=int, default=1)
    args = p.parse_args(argv)
    for path in args.checkpoints:
        if not Path(path).is_file():
            raise FileNotFoundError(f"{path}: no such checkpoint file")
    check_outputs([Output("--out", args.out)], inputs=[("CHECKPOINT", path) for path in args.checkpoints])
    cfg = dataclasses.replace(ProbeConfig(), seed=args.seed)
    rows = []
    print("| run | iteration | " + " | ".join(n.removeprefix("probe_") for n in SHOWN) + " |")
    print("|---|---|" + "---|" * len(SHOWN))
    for path in args.checkpoints:
        policy = load_policy(path)
        result = probe(policy, cfg, physics_threads=args.physics_threads)
        row = {"run": str(Path(path).parent), "checkpoint": str(path), "iteration": policy.iteration,
               **result}
        rows.append(row)
        print(f"| {row['run']} | {policy.iteration} | " + " | ".join(f"{result.get(n, float('nan')):.3g}"
                                                                   for n in SHOWN) + " |", flush=True)
    if args.out:
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=list(dict.fromkeys(k for r in rows for k in r)), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        atomic_write_bytes(Path(args.out), buffer.getvalue().encode())
    return 0


if __name__ == "__main__":
    run_script(main, "reprobe.py")
