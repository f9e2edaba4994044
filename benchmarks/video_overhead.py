"""What `quietpaw train --video-every N` costs the training (issue 16): the same short training with and
without clips, alternating, compared within each pair.

    python benchmarks/video_overhead.py [--pairs 3] [--iterations 20] [--every 5] [--num-envs 1024]

Each pair runs `quietpaw train` (cncp, flat, cpu preset, `--logger none`, one checkpoint at the end) twice in
a fresh temporary folder, once with `--video-every N` and once without; the order alternates between pairs.
Per run it reports the training loop's time (`wall_s` of the last row of metrics.csv) and the whole
command's (start-up, the final probe and the wait for the last clip included), and per pair the ratios
with/without and the cost of one clip, (with - without) / clips, from the whole command's times.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

QUIETPAW = str(Path(sys.executable).with_name("quietpaw"))


def train(run_dir: Path, iterations: int, num_envs: int, every: int | None) -> tuple[float, float]:
    """(training-loop seconds, whole-command seconds) of one run."""
    argv = [QUIETPAW, "train", "--method", "cncp", "--run-dir", str(run_dir), "--iterations", str(iterations),
            "--num-envs", str(num_envs), "--checkpoint-every", str(iterations), "--logger", "none", "--no-progress"]
    if every:
        argv += ["--video-every", str(every)]
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL)
    whole = time.perf_counter() - t0
    with open(run_dir / "metrics.csv", newline="") as f:
        loop = float(list(csv.DictReader(f))[-1]["wall_s"])
    if every:
        clips = len(list((run_dir / "videos").iterdir()))
        assert clips == iterations // every, f"{clips} clips in {run_dir / 'videos'}"
    return loop, whole


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=3)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--every", type=int, default=5)
    parser.add_argument("--num-envs", type=int, default=1024)
    args = parser.parse_args()
    clips = args.iterations // args.every
    print(f"cncp flat, {args.num_envs} envs, {args.iterations} iterations, clips every {args.every} ({clips} clips)")
    print("| pair | order | loop with / without (s) | loop ratio | whole with / without (s) | whole ratio | "
          "s per clip |")
    print("|---|---|---|---|---|---|---|")
    ratios, per_clip = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for pair in range(args.pairs):
            order = ("with", "without") if pair % 2 == 0 else ("without", "with")
            times = {}
            for which in order:
                run_dir = Path(tmp) / f"{pair}-{which}"
                times[which] = train(run_dir, args.iterations, args.num_envs, args.every if which == "with" else None)
            (lw, ww), (lo, wo) = times["with"], times["without"]
            ratios.append(ww / wo)
            per_clip.append((ww - wo) / clips)
            print(f"| {pair + 1} | {' then '.join(order)} | {lw:.1f} / {lo:.1f} | {lw / lo:.3f} | {ww:.1f} / {wo:.1f} "
                  f"| {ww / wo:.3f} | {per_clip[-1]:.2f} |", flush=True)
    iteration_s, clip_s = lo / args.iterations, statistics.median(per_clip)
    print(f"\nwhole-command ratio: median {statistics.median(ratios):.3f}; one clip costs {clip_s:.2f} s (median), "
          f"one iteration {iteration_s:.2f} s: --video-every N slows a run by about {clip_s / iteration_s:.2f} / N")
    return 0


if __name__ == "__main__":
    sys.exit(main())
