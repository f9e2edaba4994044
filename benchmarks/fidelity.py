"""Fidelity of the training model: the same joint-target sequences on scene_mjx and scene.

Replays a scripted trot (gentle and vigorous) and a 10 cm drop on both Menagerie models
(and, optionally, on scene_mjx with other solver settings) and prints, per sequence and
model, the mean per-step noise cost c_t (SPEC Sec. 2; E_t / E_ref for the acoustic form), the
peak foot contact force (largest single
substep) and the mean of the top 10 % of in-contact substep forces, with the relative
difference to the full model. Deterministic: no randomization, no noise.

    python benchmarks/fidelity.py [--json] [--cost-form acoustic] [--solver 2,5 4,8] [--speed]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from quietpaw.evaluation.calibrate import trot_actions
from quietpaw.sim.go2 import SimConfig
from quietpaw.task.config import EnvConfig
from quietpaw.task.cost import COST_FORMS, CostConfig
from quietpaw.task.env import Go2Env

SECONDS = 4.0


def replay(sim: SimConfig, actions: np.ndarray, init_height: float, form: str) -> dict:
    cfg = EnvConfig(sim=sim).evaluation()
    cfg.init_height = init_height
    cfg.cost = CostConfig(form=form)
    env = Go2Env(cfg, 1, seed=0, num_threads=1)
    env.reset()
    env.fix_commands(0.0)
    costs, forces = [], []
    for a in actions:
        s = env.step(torch.as_tensor(a[None], dtype=torch.float32))
        costs.append(float(s.cost[0]))
        forces.append(env.last_substeps.contact_force[0][env.last_substeps.contact[0]])
    f = np.sort(np.concatenate(forces))
    return {"cost": float(np.mean(costs)), "peak_force": float(f[-1]),
            "top10_force": float(f[-max(1, f.size // 10):].mean())}


def speed(sim: SimConfig, num_envs: int = 1024, steps: int = 60) -> float:
    """Bare physics policy steps per second of this model on all cores."""
    from mujoco import batch as mjb

    from quietpaw.robots.go2 import DEFAULT_JOINT_POS
    from quietpaw.sim import go2

    model = go2.build_spec(sim).compile()
    b = mjb.Batch(model, num_envs, persistent=True)
    b.reset()
    q = b.bind("qpos")
    q[:, 2], q[:, 7:] = 0.34, DEFAULT_JOINT_POS
    b.bind("ctrl")[:] = DEFAULT_JOINT_POS
    b.forward()
    b.step(nstep=sim.decimation * 10)
    t0 = time.perf_counter()
    b.step(nstep=sim.decimation * steps)
    return num_envs * steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--cost-form", choices=COST_FORMS, default=CostConfig().form)
    ap.add_argument("--solver", type=lambda v: tuple(int(x) for x in v.split(",")), nargs="*",
                    default=[(1, 5), (2, 5), (4, 8)], metavar="ITER,LS",
                    help="extra scene_mjx solver settings (iterations,ls_iterations) to compare")
    ap.add_argument("--speed", action="store_true",
                    help="also time each model's bare physics at 1024 envs (policy steps/s)")
    args = ap.parse_args()
    steps = int(SECONDS / 0.02)
    t = np.arange(steps) * 0.02
    sequences = {
        "trot_gentle": (trot_actions(t, 0.8), 0.34),
        "trot_vigorous": (trot_actions(t, 2.0, 3.0), 0.34),
        "drop_10cm": (np.zeros((steps, 12)), 0.42),
    }
    models = {"full": SimConfig(scene="full"), "mjx_default": SimConfig(scene="mjx")}
    for it, ls in args.solver:
        models[f"mjx_it{it}_ls{ls}"] = SimConfig(scene="mjx", solver_iterations=it, ls_iterations=ls)
    rows = []
    for seq, (acts, h) in sequences.items():
        ref = replay(models["full"], acts, h, args.cost_form)
        for name, sim in models.items():
            r = ref if name == "full" else replay(sim, acts, h, args.cost_form)
            rows.append({"sequence": seq, "model": name, **r,
                         "cost_rel_diff": r["cost"] / ref["cost"] - 1,
                         "peak_force_rel_diff": r["peak_force"] / ref["peak_force"] - 1,
                         "top10_force_rel_diff": r["top10_force"] / ref["top10_force"] - 1})
    if args.speed:
        for r in rows:
            r["steps_per_s"] = speed(models[r["model"]])
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    print(f"{'sequence':<14} {'model':<13} {'cost':>7} {'d cost':>8} {'peak F (N)':>11} {'d peak':>8}"
          f" {'top10% F':>9} {'d top10':>8}"
          + (f" {'steps/s':>9}" if args.speed else ""))
    for r in rows:
        print(f"{r['sequence']:<14} {r['model']:<13} {r['cost']:7.3f} {r['cost_rel_diff']:+8.1%} "
              f"{r['peak_force']:11.1f} {r['peak_force_rel_diff']:+8.1%}"
              f" {r['top10_force']:9.1f} {r['top10_force_rel_diff']:+8.1%}"
              + (f" {r['steps_per_s']:9.0f}" if args.speed else ""))


if __name__ == "__main__":
    main()
