"""Which difference between scene_mjx and scene.xml moves a trained policy's knob.

The two Menagerie models differ in four ways that touch a gait: foot spheres of 17.5 against 22
mm, no joint friction loss against 0.2 N m, the pyramidal against the elliptic friction cone,
and the solver (3 / 5 iterations here against the file's 100 / 50). This evaluates one policy
with deterministic actions at one speed, epsilon 0 and 1, on scene_mjx edited toward scene.xml
one difference at a time, and on scene.xml itself (position actuators, as in training), and
prints the simulated microphone's dB(A), the cost's level, the touchdowns and the tracking.

The edits are made where the scene is loaded (`go2.load_spec`, `go2.SCENE_SOLVER`), so the
evaluation grid (`quietpaw eval`) runs on the edited model unchanged.

    python benchmarks/model_gap.py POLICY_DIR [--edits base foot cone ...] [--speed 1.0] [--out DIR]
"""

from __future__ import annotations

import argparse
import csv
import json
import tempfile
from pathlib import Path

import mujoco

from quietpaw import cli
from quietpaw.robots.go2 import FEET
from quietpaw.sim import go2

FULL_FOOT_RADIUS_M = 0.022  # scene.xml's foot spheres (scene_mjx: 0.0175)
FULL_JOINT_FRICTIONLOSS = 0.2  # N m, scene.xml's joint default (scene_mjx: none)
FULL_SOLVER = (100, 50)  # MuJoCo's defaults, which scene.xml keeps

# name -> (what it changes, whether it edits each part: foot, friction loss, cone, solver, whole scene)
EDITS = {
    "base": ("scene_mjx as trained", ()),
    "foot": ("feet 22 mm", ("foot",)),
    "frictionloss": ("joint friction loss 0.2 N m", ("frictionloss",)),
    "solver": ("solver 100 / 50", ("solver",)),
    "cone": ("elliptic cone, solver 30 / 30", ("cone",)),
    "cone+foot+frictionloss": ("all three", ("cone", "foot", "frictionloss")),
    "scene.xml": ("the full model", ("full",)),
}
COLUMNS = ("epsilon", "db_a", "cost_db", "touchdown_speed", "cadence", "tracking_error", "fall_rate")


def edited_loader(parts: tuple[str, ...], load=go2.load_spec):
    """go2.load_spec with `parts` of scene.xml carried onto scene_mjx."""

    def load_spec(scene: str) -> mujoco.MjSpec:
        if "full" in parts:
            return load("full")
        spec = load(scene)
        for geom in spec.geoms:
            if "foot" in parts and geom.name in FEET:  # the foot geoms carry the legs' names
                geom.size = [FULL_FOOT_RADIUS_M, 0, 0]
        for joint in spec.joints:
            if "frictionloss" in parts and joint.name.endswith("_joint"):
                joint.frictionloss = FULL_JOINT_FRICTIONLOSS
        if "cone" in parts:
            spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        return spec

    return load_spec


def solver_for(parts: tuple[str, ...]) -> tuple[int, int]:
    if "full" in parts or "solver" in parts:
        return FULL_SOLVER
    if "cone" in parts:
        return go2.ELLIPTIC_SOLVER
    return go2.SCENE_SOLVER["mjx"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", type=Path, help="a policy directory (policy.pt, config.json) or a run directory")
    ap.add_argument("--edits", nargs="+", default=list(EDITS), choices=list(EDITS))
    ap.add_argument("--speed", type=float, default=1.0, help="forward speed command, m/s")
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--duration", type=float, default=10.0, help="episode length, s")
    ap.add_argument("--out", type=Path, default=None, help="keep each edit's eval.csv here")
    args = ap.parse_args()

    load, mjx_solver = go2.load_spec, go2.SCENE_SOLVER["mjx"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.edits:
            label, parts = EDITS[name]
            go2.load_spec, go2.SCENE_SOLVER["mjx"] = edited_loader(parts, load), solver_for(parts)
            out = (args.out or Path(tmp)) / name
            try:
                code = cli.main(["eval", str(args.policy), "--out", str(out), "--epsilons", "0", "1",
                                 "--speeds", str(args.speed), "--episodes", str(args.episodes),
                                 "--duration", str(args.duration), "--torch-threads", "1",
                                 "--physics-threads", "1", "--no-progress", "--force"])
            finally:
                go2.load_spec, go2.SCENE_SOLVER["mjx"] = load, mjx_solver
            if code:
                raise SystemExit(code)
            with open(out / "eval.csv", newline="") as f:
                rows += [{"edit": name, "what": label, **{c: float(r[c]) for c in COLUMNS}} for r in csv.DictReader(f)]
    if args.out:
        tmp_path = args.out / "table.json.tmp"
        tmp_path.write_text(json.dumps(rows, indent=1))
        tmp_path.replace(args.out / "table.json")
    print(f"{'edit':24} {'what':30} " + " ".join(f"{c:>15}" for c in COLUMNS))
    for r in rows:
        print(f"{r['edit']:24} {r['what']:30} " + " ".join(f"{r[c]:15.3f}" for c in COLUMNS))
    by = {(r["edit"], r["epsilon"]): r for r in rows}
    print("\nknob (mic dB(A), epsilon 1 - 0): " + ", ".join(
        f"{e} {by[(e, 1.0)]['db_a'] - by[(e, 0.0)]['db_a']:.1f}" for e in args.edits))


if __name__ == "__main__":
    main()
