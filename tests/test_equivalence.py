"""Refactors keep training bit for bit: 20 CNCP iterations match a reference recorded before (issue 14).

tests/data/cncp_reference_metrics.csv holds the per-iteration metrics of 20 iterations of
`cncp` (16 envs, seed 0, one thread each) written by this file's `training_metrics` under the
code before the refactor. Timing columns are left out; columns added since are not compared.
The same code on another CPU (AVX2 against AVX-512 kernels) drifts by up to 4e-5 relative over
the 20 iterations, so values are compared to 2e-4; a change of results moves them by far more
(the sliding weight 0.5 -> 0.1 moved the first iteration's cost by 12 %).
The config is pinned here, not taken from the cpu preset: the reference was recorded under the
preset of the time (one E_ref for all speeds, dL 20 dB, cap 3, one friction cone), which the
knob's recipe has since replaced, and a change of defaults is not a change of results.
Regenerate (only for an intended change of results): python tests/test_equivalence.py
"""

import csv
import math
import sys
from pathlib import Path

import pytest

from quietpaw.policy.config import LagrangeConfig, make_train_config
from quietpaw.task.config import EnvConfig
from quietpaw.task.rewards import RewardConfig
from quietpaw.learn.trainer import Trainer
from quietpaw.task.env import Go2Env

REFERENCE = Path(__file__).parent / "data" / "cncp_reference_metrics.csv"
RELATIVE = 2e-4  # across CPUs, see the module docstring
TIMING = ("collect_s", "update_s", "collect_fps", "update_fps", "fps")


def training_metrics(iterations: int = 20) -> list[dict[str, float]]:
    """The metrics of each iteration of a small CNCP run (no files written)."""
    cfg = make_train_config("cncp", num_envs=16, iterations=iterations, torch_threads=1, physics_threads=1,
                            env=EnvConfig(rewards=RewardConfig(sigma_neg=0.05)), lagrange=LagrangeConfig())
    env = Go2Env(cfg.env, cfg.num_envs, seed=cfg.seed, num_threads=cfg.physics_threads)
    try:
        trainer = Trainer(cfg, env)
        rows = []
        for k in range(iterations):
            metrics = trainer.iterate(k)
            rows.append({key: float(v) for key, v in metrics.items() if key not in (*TIMING, "episode")})
        return rows
    finally:
        env.close()


@pytest.mark.slow
def test_twenty_cncp_iterations_match_the_reference():
    with open(REFERENCE, newline="") as f:
        reference = list(csv.DictReader(f))
    rows = training_metrics(len(reference))
    for k, (want, got) in enumerate(zip(reference, rows), start=1):
        for key, value in want.items():
            expected = float(value)
            assert key in got, f"iteration {k}: metric {key} is gone"
            if math.isnan(expected):
                assert math.isnan(got[key]), f"iteration {k}: {key} = {got[key]}, reference NaN"
            else:
                assert got[key] == pytest.approx(expected, rel=RELATIVE, abs=1e-7), f"iteration {k}: {key}"


if __name__ == "__main__":
    rows = training_metrics()
    with open(sys.argv[1] if len(sys.argv) > 1 else REFERENCE, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows({k: f"{v:.9g}" for k, v in row.items()} for row in rows)
