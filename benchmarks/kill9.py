"""Crash-safety measurement of docs/reliability.md (issue 13): a small training run killed with SIGKILL again
and again, some kills landing inside a checkpoint write, each followed by `quietpaw train --resume`.

    python benchmarks/kill9.py [--kills 9] [--during-write 4] [--iterations 40] [--checkpoint-every 2]

Per kill it records the iterations completed (rows of metrics.csv), the iteration of the checkpoint the
resume continued from (iterations lost = the difference), and whether every run file could still be
read (last.pt and best.pt through `load_checkpoint`, config.json, metrics.csv). A kill "during a write"
is sent the moment a temporary `.last.pt.*.tmp` / `.best.pt.*.tmp` appears in the run directory. At the
end the run must hold iterations 1..N once each in metrics.csv, last.pt at N, and no temporary files.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

QUIETPAW = str(Path(sys.executable).with_name("quietpaw"))


def completed(run: Path) -> list[int]:
    """Iterations of the complete rows of metrics.csv (a crash may leave half a line)."""
    path = run / "metrics.csv"
    if not path.exists():
        return []
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    width = len(rows[0]) if rows else 0
    return [int(r[0]) for r in rows[1:] if len(r) == width and r[0].isdigit()]


def unreadable(run: Path) -> list[str]:
    """Run files that exist but cannot be read."""
    from quietpaw.policy.checkpoint import CheckpointError, load_checkpoint

    bad = []
    for name in ("last.pt", "best.pt"):
        if (run / name).exists():
            try:
                load_checkpoint(run / name)
            except CheckpointError:
                bad.append(name)
    if (run / "config.json").exists():
        try:
            json.loads((run / "config.json").read_text())
        except json.JSONDecodeError:
            bad.append("config.json")
    return bad


def checkpoint_iteration(run: Path) -> int:
    from quietpaw.policy.checkpoint import load_checkpoint

    return int(load_checkpoint(run / "last.pt")["iteration"]) if (run / "last.pt").exists() else 0


def writing(run: Path) -> bool:
    return any(e.name.endswith(".tmp") and e.name.startswith((".last.pt.", ".best.pt."))
               for e in os.scandir(run)) if run.is_dir() else False


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--kills", type=int, default=9)
    p.add_argument("--during-write", type=int, default=4, help="how many of the kills wait for a checkpoint write")
    p.add_argument("--iterations", type=int, default=40)
    p.add_argument("--checkpoint-every", type=int, default=2)
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--seed", type=int, default=0, help="seed of the kill times")
    args = p.parse_args()
    rng = random.Random(args.seed)
    work = Path(tempfile.mkdtemp(prefix="quietpaw-kill9-"))
    run = work / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    base = [QUIETPAW, "train", "--method", "cncp", "--num-envs", str(args.num_envs), "--iterations",
            str(args.iterations), "--checkpoint-every", str(args.checkpoint_every), "--run-dir", str(run),
            "--torch-threads", "1", "--physics-threads", "1", "--no-progress"]
    during = set(rng.sample(range(args.kills), args.during_write))
    records = []
    try:
        for k in range(args.kills + 1):
            command = base + (["--resume"] if k else [])
            proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            if k == args.kills:  # the last start runs to the end
                _, err = proc.communicate(timeout=1800)
                if proc.returncode != 0:
                    print(f"final run failed: {err.strip()}", file=sys.stderr)
                    return 1
                break
            start_rows = len(completed(run))
            if k in during:  # the moment a checkpoint's temporary file exists
                while not writing(run) and proc.poll() is None:
                    time.sleep(0.0005)
            else:  # some time after at least one new iteration
                while len(completed(run)) <= start_rows and proc.poll() is None:
                    time.sleep(0.01)
                time.sleep(rng.uniform(0.0, 1.5))
            in_write = writing(run)
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            if proc.returncode != -signal.SIGKILL:
                print(f"start {k} ended by itself ({proc.returncode}) before the kill; use more --iterations",
                      file=sys.stderr)
                return 1
            done = completed(run)
            records.append({"kill": k + 1, "during_write": in_write, "completed": done[-1] if done else 0,
                            "checkpoint": checkpoint_iteration(run), "unreadable": unreadable(run)})
        final = completed(run)
        leftovers = sorted(e.name for e in os.scandir(run) if e.name.endswith(".tmp"))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print("| kill | during a checkpoint write | iterations completed | last.pt at | iterations lost | "
          "unreadable files |\n|---|---|---|---|---|---|")
    for r in records:
        print(f"| {r['kill']} | {'yes' if r['during_write'] else 'no'} | {r['completed']} | {r['checkpoint']} | "
              f"{r['completed'] - r['checkpoint']} | {', '.join(r['unreadable']) or 'none'} |")
    lost = [r["completed"] - r["checkpoint"] for r in records]
    ok = final == list(range(1, args.iterations + 1))
    print(f"\n{len(records)} kills ({sum(r['during_write'] for r in records)} during a checkpoint write), "
          f"{len(records)} resumes; iterations lost per kill: max {max(lost)}, total {sum(lost)}; unreadable files: "
          f"{sum(len(r['unreadable']) for r in records)}; final metrics.csv holds iterations 1..{args.iterations} "
          f"once each: {'yes' if ok else 'NO: ' + str(final)}; temporary files left: {len(leftovers)}")
    return 0 if ok and not leftovers and not any(r["unreadable"] for r in records) else 1


if __name__ == "__main__":
    sys.exit(main())
