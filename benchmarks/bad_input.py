"""The bad-input sweep of docs/reliability.md (issue 13): hostile and mistaken input to every subcommand,
run through the real `quietpaw` command, and what came back (exit code, message, traceback or not).

    python benchmarks/bad_input.py [--readonly DIR] [--only SUBSTRING] > table.md

Fixtures are made in a fresh temporary folder, which is also the working directory of every case, so
the commands in the table are relative: two one-iteration runs (ppo, cncp; 8 environments), an export
of the cncp run, broken copies of it, and small audio files. `--readonly DIR` names an empty folder on a
read-only file system for the read-only cases (root ignores permission bits, so a chmod'ed folder only
works for other users; without the option a 0555 folder is used). A case passes when a refusal exits
non-zero with exactly one line on stderr and no traceback, and an accepted case exits 0; a refusal that
deleted the run it was given is DATA LOST.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import wave
from pathlib import Path

import numpy as np

from quietpaw.policy.checkpoint import load_checkpoint, save_checkpoint

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the unsafe policies the tests build too
from unsafe_policies import huge_output_onnx, swap_joint_terms  # noqa: E402

QUIETPAW = str(Path(sys.executable).with_name("quietpaw"))
SMALL = ["--num-envs", "8", "--torch-threads", "1", "--physics-threads", "1", "--no-progress"]
RO = "RO"  # how the table names the read-only folder
CASE_TIMEOUT_S = 300  # a case still running then is "timeout" (--case-timeout)
DEPLOY = ["--interface", "lo", "--domain-id", "201", "--no-keyboard", "--duration", "1"]
S2S = ["--duration", "0.5", "--settle", "0"]

# (command after `quietpaw`, its arguments, what should happen: "refuse" or "accept"); "{RO}": the read-only folder.
CASES: list[tuple[str, list[str], str]] = [
    # -- train ---------------------------------------------------------------------------------
    ("train", ["--method", "walk"], "refuse"),
    ("train", ["--method", "cncp", "--iterations", "0", "--run-dir", "t0", *SMALL], "refuse"),
    ("train", ["--method", "cncp", "--iterations", "-3", "--run-dir", "t0", *SMALL], "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t0", "--num-envs", "0"], "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t0", "--num-envs", "1000000000"], "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t0", "--seed", "-1", *SMALL], "refuse"),
    ("train", ["--method", "saferl", "--epsilon", "2", "--iterations", "1", "--run-dir", "t0", *SMALL], "refuse"),
    ("train", ["--method", "saferl", "--epsilon", "nan", "--iterations", "1", "--run-dir", "t0", *SMALL], "refuse"),
    ("train", ["--method", "saferl", "--iterations", "1", "--run-dir", "t0", *SMALL], "refuse"),
    ("train", ["--method", "cncp", "--epsilon", "0.3", "--iterations", "1", "--run-dir", "t0", *SMALL], "refuse"),
    ("train", ["--method", "morl", "--cost-weight", "-1", "--iterations", "1", "--run-dir", "t0", *SMALL], "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t0", "--torch-threads", "0"], "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t0", "--checkpoint-every", "0", *SMALL],
     "refuse"),
    ("train", ["--method", "ppo", "--iterations", "1", "--run-dir", "run-ppo", *SMALL], "refuse"),  # holds a run
    ("train", ["--method", "ppo", "--run-dir", "run-ppo", "--resume", "--force", *SMALL], "refuse"),
    ("train", ["--method", "ppo", "--run-dir", "run-ppo", "--resume", "--seed", "3", *SMALL], "refuse"),
    ("train", ["--method", "ppo", "--run-dir", "run-ppo", "--resume", "--iterations", "0", *SMALL], "refuse"),
    ("train", ["--method", "ppo", "--run-dir", "nowhere", "--resume", *SMALL], "refuse"),
    ("train", ["--method", "ppo", "--run-dir", "run-truncated", "--resume", *SMALL], "refuse"),
    ("train", ["--method", "cncp", "--run-dir", "run-mixed", "--resume", "--iterations", "2", *SMALL], "refuse"),
    ("train", ["--method", "ppo", "--run-dir", "a-file.txt", "--iterations", "1", *SMALL], "refuse"),
    ("train", ["--method", "ppo", "--run-dir", "{RO}/run", "--iterations", "1", *SMALL], "refuse"),
    ("train", ["--method", "ppo", "--run-dir", "run-unstarted", "--resume", "--iterations", "1", *SMALL], "accept"),
    # config overrides (issue 16): a wrong name, a wrong type, a value out of range, one on a resume, a missing
    # --config file, a bad --video-every
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t0", "--ppo.learning-rat", "3e-4", *SMALL],
     "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t0", "--lagrange.kp", "abc", *SMALL], "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t0", "--lagrange.kp", "-1", *SMALL], "refuse"),
    ("train", ["--method", "ppo", "--run-dir", "run-ppo", "--resume", "--ppo.clip", "0.1", *SMALL], "refuse"),
    ("train", ["--config", "nowhere.json", "--run-dir", "t0", *SMALL], "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t0", "--video-every", "0", *SMALL], "refuse"),
    # -- eval -----------------------------------------------------------------------------------
    ("eval", ["nowhere", "--out", "ev"], "refuse"),
    ("eval", ["an-empty-dir", "--out", "ev"], "refuse"),
    ("eval", ["run-ppo", "--out", "a-file.txt"], "refuse"),
    ("eval", ["run-ppo", "--out", "{RO}/ev"], "refuse"),
    ("eval", ["run-cncp", "--out", "ev", "--epsilons", "2"], "refuse"),
    ("eval", ["run-cncp", "--out", "ev", "--speeds", "nan"], "refuse"),
    ("eval", ["run-cncp", "--out", "ev", "--episodes", "0"], "refuse"),
    ("eval", ["run-cncp", "--out", "ev", "--duration", "-1"], "refuse"),
    ("eval", ["run-cncp", "--out", "ev", "--duration", "3", "--settle", "5"], "refuse"),
    ("eval", ["run-cncp", "--out", "ev", "--torch-threads", "0"], "refuse"),
    ("eval", ["run-cncp", "--out", "ev", "--physics-threads", "0"], "refuse"),
    ("eval", ["run-cncp", "--out", "ev", "--speeds", "1e9"], "refuse"),
    ("eval", ["random.pt", "--out", "ev"], "refuse"),
    ("eval", ["run-mixed", "--out", "ev"], "refuse"),
    # -- report ---------------------------------------------------------------------------------
    ("report", ["nowhere", "--out", "rep"], "refuse"),
    ("report", ["an-empty-dir", "--out", "rep"], "refuse"),
    ("report", ["garbage-eval", "--out", "rep"], "refuse"),
    ("report", ["garbage-eval", "--out", "rep", "--ref-cost", "-1"], "refuse"),
    ("report", ["garbage-eval", "--out", "rep", "--ref-tracking", "nan"], "refuse"),
    ("report", ["garbage-eval", "--out", "a-file.txt"], "refuse"),
    # -- curves ---------------------------------------------------------------------------------
    ("curves", ["nowhere", "--out", "c.png"], "refuse"),
    ("curves", ["run-ppo", "--out", "c.png", "--smooth", "0"], "refuse"),
    ("curves", ["run-ppo", "--out", "c.xyz"], "refuse"),
    ("curves", ["run-ppo", "--out", "an-empty-dir"], "refuse"),
    ("curves", ["run-ppo", "--out", "{RO}/c.png"], "refuse"),
    ("curves", ["an-empty-dir", "--out", "c.png"], "refuse"),
    # -- play (refused before the viewer opens) ------------------------------------------------
    ("play", ["nowhere"], "refuse"),
    ("play", ["random.pt"], "refuse"),
    ("play", ["run-cncp", "--epsilon", "2"], "refuse"),
    ("play", ["run-cncp", "--vx", "nan"], "refuse"),
    ("play", ["run-cncp", "--vx", "1e9"], "refuse"),
    ("play", ["run-cncp", "--torch-threads", "0"], "refuse"),
    # -- demo -----------------------------------------------------------------------------------
    ("demo", ["--policy", "nowhere", "--no-video"], "refuse"),
    ("demo", ["--policy", "random.pt", "--no-video"], "refuse"),
    ("demo", ["--policy", "run-ppo", "--no-video", "--out", "dm"], "refuse"),
    ("demo", ["--policy", "run-cncp", "--no-video", "--out", "a-file.txt"], "refuse"),
    ("demo", ["--policy", "run-cncp", "--no-video", "--out", "{RO}/dm"], "refuse"),
    ("demo", ["--policy", "run-cncp", "--no-video", "--out", "dm", "--epsilons", "2"], "refuse"),
    ("demo", ["--policy", "run-cncp", "--no-video", "--out", "dm", "--speeds", "1e9"], "refuse"),
    ("demo", ["--policy", "run-cncp", "--out", "dm", "--video-vx", "-20"], "refuse"),
    ("demo", ["--policy", "run-cncp", "--no-video", "--out", "dm", "--episodes", "0"], "refuse"),
    ("demo", ["--policy", "run-cncp", "--no-video", "--out", "dm", "--duration", "-1"], "refuse"),
    ("demo", ["--policy", "run-cncp", "--out", "dm", "--clip-seconds", "-1"], "refuse"),
    # -- export ---------------------------------------------------------------------------------
    ("export", ["nowhere", "--out", "ex"], "refuse"),
    ("export", ["run-ppo", "--checkpoint", "nope.pt", "--out", "ex"], "refuse"),
    ("export", ["run-ppo", "--checkpoint", "random.pt", "--out", "ex"], "refuse"),
    ("export", ["run-ppo", "--checkpoint", "text.pt", "--out", "ex"], "refuse"),
    ("export", ["run-ppo", "--out", "a-file.txt"], "refuse"),
    ("export", ["run-ppo", "--out", "{RO}/ex"], "refuse"),
    ("export", ["run-truncated", "--checkpoint", "last", "--out", "ex"], "refuse"),
    ("export", ["run-mixed", "--checkpoint", "last", "--out", "ex"], "refuse"),
    # -- sim2sim --------------------------------------------------------------------------------
    ("sim2sim", ["nowhere", *S2S], "refuse"),
    ("sim2sim", ["an-empty-dir", *S2S], "refuse"),
    ("sim2sim", ["exp-bad-json", *S2S], "refuse"),
    ("sim2sim", ["exp-garbage-onnx", *S2S], "refuse"),
    ("sim2sim", ["exported", *S2S, "--physics-dt", "0"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--physics-dt", "-0.002"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--physics-dt", "0.003"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--physics-dt", "nan"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--vx", "1e9"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--vy", "5"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--yaw-rate", "100"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--epsilon", "2"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--epsilon-schedule", "0:1,x"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--epsilon-schedule", "0:1,0.2:5"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--vx-schedule", "0:1,0.2:1e9"], "refuse"),
    ("sim2sim", ["exported", "--duration", "0", "--settle", "0"], "refuse"),
    ("sim2sim", ["exported", "--duration", "inf", "--settle", "0"], "refuse"),
    ("sim2sim", ["exported", "--duration", "1", "--settle", "5"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--csv", "an-empty-dir"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--csv", "{RO}/s.csv"], "refuse"),
    ("sim2sim", ["exported", "--compare", "--duration", "0.5", "--settle", "0", "--report", "{RO}/t.md"], "refuse"),
    ("sim2sim", ["exp-joints-reversed", *S2S], "refuse"),
    ("sim2sim", ["exported", *S2S, "--csv", "s.csv"], "accept"),
    # -- deploy (every refusal before DDS opens) ------------------------------------------------
    ("deploy", ["nowhere", *DEPLOY], "refuse"),
    ("deploy", ["exp-joints-reversed", *DEPLOY], "refuse"),
    ("deploy", ["exp-nan-kp", *DEPLOY], "refuse"),
    ("deploy", ["exp-nan-action-scale", *DEPLOY], "refuse"),
    ("deploy", ["exp-kp-1e6", *DEPLOY], "refuse"),
    ("deploy", ["exp-kd-50", *DEPLOY], "refuse"),
    ("deploy", ["exp-control-dt-1e-9", *DEPLOY], "refuse"),
    ("deploy", ["exp-torque-limit-100", *DEPLOY], "refuse"),
    ("deploy", ["exp-joint-limits-wide", *DEPLOY], "refuse"),
    ("deploy", ["exp-default-pose-outside", *DEPLOY], "refuse"),
    ("deploy", ["exp-infinite-gait", *DEPLOY], "refuse"),
    ("deploy", ["exp-bad-json", *DEPLOY], "refuse"),
    ("deploy", ["exported", *DEPLOY, "--epsilon", "2"], "refuse"),
    ("deploy", ["exported", *DEPLOY, "--vx", "3"], "refuse"),
    ("deploy", ["exported", *DEPLOY, "--max-vx", "-1"], "refuse"),
    ("deploy", ["exported", *DEPLOY, "--vx", "50", "--max-vx", "100"], "refuse"),
    ("deploy", ["exported", *DEPLOY, "--stand-down", "-5"], "refuse"),
    ("deploy", ["exported", *DEPLOY, "--ramp", "0"], "refuse"),
    ("deploy", ["exported", *DEPLOY, "--ramp", "inf"], "refuse"),
    ("deploy", ["exported", *DEPLOY, "--duration", "-1"], "refuse"),
    ("deploy", ["exported", "--interface", "lo", "--domain-id", "999", "--no-keyboard"], "refuse"),
    ("deploy", ["exported", "--interface", "nosuch0", "--no-keyboard"], "refuse"),
    ("deploy", ["exported", "--interface", "bad name!", "--no-keyboard"], "refuse"),
    ("deploy", ["exported", *DEPLOY, "--log", "an-empty-dir"], "refuse"),
    ("deploy", ["exported", *DEPLOY, "--log", "{RO}/l.csv"], "refuse"),
    ("deploy", ["exported", *DEPLOY], "refuse"),  # no robot on that domain: no state within 3 s
    # -- audio ----------------------------------------------------------------------------------
    ("audio", ["nowhere.wav"], "refuse"),
    ("audio", ["an-empty-dir"], "refuse"),
    ("audio", ["text.npz"], "refuse"),
    ("audio", ["text.wav"], "refuse"),
    ("audio", ["tone.wav", "--channel", "5"], "accept"),  # a mono file ignores --channel
    ("audio", ["tone.wav", "--window", "0"], "refuse"),
    ("audio", ["tone.wav", "--window", "-1"], "refuse"),
    ("audio", ["tone.wav", "--gain-db", "nan"], "refuse"),
    ("audio", ["tone.wav", "--tone-db", "94"], "refuse"),
    ("audio", ["tone.wav", "--background-segment", "abc"], "refuse"),
    ("audio", ["tone.wav", "--background-segment", "0.5:0.1"], "refuse"),
    ("audio", ["tone.wav", "--background", "an-empty-dir"], "refuse"),
    ("audio", ["tone.wav", "--plot", "{RO}/p.png"], "refuse"),
    ("audio", ["tone.wav", "--plot", "an-empty-dir"], "refuse"),
    ("audio", ["tone.wav", "--simulate", "x.wav"], "refuse"),
    ("audio", ["tone.wav", "--surface", "ice"], "refuse"),
    ("audio", ["tone.wav"], "accept"),
    # -- bench ----------------------------------------------------------------------------------
    ("bench", ["env", "--num-envs", "0", "--steps", "10"], "refuse"),
    ("bench", ["env", "--num-envs", "1000000000", "--steps", "10"], "refuse"),
    ("bench", ["env", "--num-envs", "8", "--steps", "0"], "refuse"),
    ("bench", ["env", "--num-envs", "8", "--steps", "10", "--threads", "-1"], "refuse"),
    ("bench", ["train", "--num-envs", "1000000000"], "refuse"),
    ("bench", ["train", "--method", "walk", "--num-envs", "8"], "refuse"),
    ("bench", ["train", "--num-envs", "8", "--iterations", "0"], "refuse"),
]

# The third round (docs/reliability.md): no option destroys data, deploy judges a policy by its behaviour,
# nothing waits forever, messages name the thing. "refuse-before-dds": a deploy that must be refused before
# DDS opens (a "no rt/lowstate" answer means the policy was accepted and only the missing robot stopped it).
# A refused case that changed a fixture it names (`WATCHED`) is DATA LOST.
DEPLOY_NO_ROBOT = ["--interface", "lo", "--domain-id", "202", "--no-keyboard", "--duration", "1"]
ROUND3: list[tuple[str, list[str], str]] = [
    # -- train: decide, then touch; a policy directory is never a run; run records stay true -------
    ("train", ["--method", "conc", "--run-dir", "pol-conc", "--resume", "--seed", "5", *SMALL], "refuse"),
    ("train", ["--method", "conc", "--run-dir", "pol-conc", "--resume", *SMALL], "refuse"),
    ("train", ["--run-dir", "pol-conc", "--resume"], "refuse"),
    ("train", ["--method", "conc", "--run-dir", "pol-conc", "--force", "--iterations", "1", *SMALL], "refuse"),
    ("train", ["--method", "conc", "--run-dir", "pol-conc", "--iterations", "1", *SMALL], "refuse"),
    ("train", ["--method", "ppo", "--run-dir", "run-unstarted2", "--resume", "--seed", "5", *SMALL], "refuse"),
    ("train", ["--method", "cncp", "--run-dir", "run-unstarted2", "--resume", *SMALL], "refuse"),
    ("train", ["--run-dir", "run-huge", "--resume"], "refuse"),
    ("train", ["--method", "ppo", "--run-dir", "run-kept2", "--force", "--iterations", "1", "--probe.duration-s", "1e9",
               *SMALL], "refuse"),
    ("train", ["--method", "ppo", "--run-dir", "run-kept2", "--force", "--iterations", "1", "--env.sim.kp", "1e9",
               *SMALL], "refuse"),
    ("train", ["--method", "ppo", "--run-dir", "foreign", "--force", "--iterations", "1", *SMALL], "refuse"),
    ("train", ["--run-dir", "run-edited", "--resume", "--iterations", "2"], "refuse"),
    ("train", ["--run-dir", "run-cut", "--resume", "--iterations", "2", "--torch-threads", "1", "--physics-threads",
               "1", "--no-progress"], "accept"),
    ("train", ["--run-dir", "run-self", "--init-from", "run-self/last.pt", "--force", "--iterations", "2",
               "--torch-threads", "1", "--physics-threads", "1", "--no-progress"], "accept"),
    # -- train: nonsense physics, endless episodes ---------------------------------------------------
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t3", "--env.sim.kp", "1e9", *SMALL], "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t3", "--env.sim.kp", "1e-300", *SMALL],
     "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t3", "--env.sim.kd", "50", *SMALL], "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t3", "--env.init-height", "-1", *SMALL],
     "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t3", "--env.max-tilt", "1e9", *SMALL], "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t3", "--env.episode-length-s", "1e9", *SMALL],
     "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t3", "--probe.duration-s", "1e9", *SMALL],
     "refuse"),
    # -- messages name the thing ---------------------------------------------------------------------
    ("train", ["--config", "bad-utf8.json", "--run-dir", "t3", *SMALL], "refuse"),
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t3", "--seed", "9" * 30, *SMALL], "refuse"),
    ("train", ["--method", "ppo", "--iterations", "1", "--run-dir", "loop", *SMALL], "refuse"),
    ("eval", ["loop", "--out", "ev3"], "refuse"),
    ("sim2sim", ["exp-bad-utf8", *S2S], "refuse"),
    ("deploy", ["exp-bad-utf8", *DEPLOY_NO_ROBOT], "refuse"),
    ("sim2sim", ["loop", *S2S], "refuse"),
    ("bench", ["env", "--num-envs", "9" * 25, "--steps", "10"], "refuse"),
    # -- one output guard ------------------------------------------------------------------------------
    ("sim2sim", ["exported", *S2S, "--csv", "exported/policy.json"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--csv", "exported/policy.onnx"], "refuse"),
    ("sim2sim", ["exported", "--compare", *S2S, "--report", "exported/policy.onnx"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--plot", "exported/policy.onnx"], "refuse"),
    ("sim2sim", ["exported/policy.onnx", *S2S, "--csv", "exported/policy.json"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--csv", "link-to-json"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--csv", "same.png", "--plot", "same.png"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--db-target", "60", "--floor-calibration", "floor.json", "--csv", "floor.json"],
     "refuse"),
    ("deploy", ["exported", *DEPLOY_NO_ROBOT, "--log", "exported/policy.onnx"], "refuse"),
    ("deploy", ["exported", *DEPLOY_NO_ROBOT, "--log", "exported/policy.json"], "refuse"),
    ("deploy", ["exported", *DEPLOY_NO_ROBOT, "--plot", "exported/policy.onnx"], "refuse"),
    ("deploy", ["exported", *DEPLOY_NO_ROBOT, "--log", "link-to-json"], "refuse"),
    ("deploy", ["exported", *DEPLOY_NO_ROBOT, "--mic", "tone.wav", "--gain-db", "0", "--log", "tone.wav"], "refuse"),
    ("calibrate-surface", ["exported", "--out", "exported/policy.json"], "refuse"),
    ("calibrate-surface", ["exported", "--out", "link-to-json"], "refuse"),
    ("audio", ["log.npz", "--simulate", "log.npz"], "refuse"),
    ("audio", ["log.npz", "--plot", "log.npz"], "refuse"),
    ("audio", ["tone.wav", "--plot", "tone.wav"], "refuse"),
    ("audio", ["tone.wav", "--background", "tone2.wav", "--plot", "tone2.wav"], "refuse"),
    ("curves", ["run-ppo", "--out", "link-to-metrics.png"], "refuse"),
    ("report", ["garbage-eval", "--out", "garbage-eval"], "refuse"),
    ("export", ["run-cncp", "--out", "pol-conc"], "refuse"),
    ("export", ["run-ppo", "--out", "exported"], "refuse"),
    ("export", ["run-cncp", "--checkpoint", "last", "--out", "exported"], "refuse"),
    ("export", ["run-cncp", "--out", "exported"], "accept"),
    ("export", ["run-ppo", "--out", "exported-copy", "--force"], "accept"),
    # -- deploy judges behaviour (refused before DDS opens) ---------------------------------------------
    ("deploy", ["pol-scale8", *DEPLOY_NO_ROBOT], "refuse-before-dds"),
    ("deploy", ["pol-swapped", *DEPLOY_NO_ROBOT], "refuse-before-dds"),
    ("deploy", ["pol-huge", *DEPLOY_NO_ROBOT], "refuse-before-dds"),
    ("deploy", ["pol-height", *DEPLOY_NO_ROBOT], "refuse-before-dds"),
    ("deploy", ["pol-gait1000", *DEPLOY_NO_ROBOT], "refuse-before-dds"),
    ("deploy", ["pol-gait-off", *DEPLOY_NO_ROBOT], "refuse-before-dds"),
    ("deploy", ["pol-kp-tiny", *DEPLOY_NO_ROBOT], "refuse-before-dds"),
    ("deploy", ["pol-kd0", *DEPLOY_NO_ROBOT], "refuse-before-dds"),
    ("deploy", ["pol-torque1", *DEPLOY_NO_ROBOT], "refuse-before-dds"),
    ("deploy", ["pol-narrow", *DEPLOY_NO_ROBOT], "refuse-before-dds"),
    ("deploy", ["pol-vx5", *DEPLOY_NO_ROBOT], "refuse-before-dds"),
    ("deploy", ["exported", *DEPLOY_NO_ROBOT], "refuse"),  # one iteration of training: it stands, passes
    ("deploy", ["pol-cncp", *DEPLOY_NO_ROBOT], "refuse"),  # the shipped policy passes; no robot answers
    # -- nothing waits forever -----------------------------------------------------------------------
    ("sim2sim", ["exported", "--duration", "1e9", "--settle", "0"], "refuse"),
    ("sim2sim", ["exported", *S2S, "--physics-dt", "1e-7"], "refuse"),
    ("deploy", ["pol-cncp", *DEPLOY_NO_ROBOT, "--mic", "tone.wav", "--gain-db", "0", "--background", "1e9"], "refuse"),
    ("eval", ["run-cncp", "--out", "ev3", "--duration", "1e9"], "refuse"),
    ("calibrate-surface", ["exported", "--out", "f.json", "--measure", "1e9"], "refuse"),
    ("demo", ["--policy", "run-cncp", "--no-video", "--out", "dm3", "--duration", "1e9"], "refuse"),
    # -- training's action scale held to the deploy's bound; an output folder that is a run or policy read ---
    ("train", ["--method", "cncp", "--iterations", "1", "--run-dir", "t3", "--env.action-scale", "0.5", *SMALL],
     "refuse"),
    ("eval", ["run-cncp", "--out", "run-cncp"], "refuse"),
    ("eval", ["run-cncp", "--out", "link-to-run"], "refuse"),
    ("demo", ["--policy", "run-cncp/last.pt", "--no-video", "--out", "run-cncp"], "refuse"),
    ("demo", ["--policy", "pol-conc", "--no-video", "--out", "pol-conc"], "refuse"),
]
# Fixtures a refused case must leave as they were.
WATCHED = ("pol-conc", "run-unstarted2", "run-huge", "run-kept2", "foreign", "run-edited", "exported", "log.npz",
           "tone.wav", "tone2.wav", "garbage-eval", "run-ppo", "floor.json")


def _wav(path: Path, samples: np.ndarray, rate: int = 44100) -> None:
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes((np.clip(samples, -1, 1) * 32767).astype("<i2").tobytes())


def _edit(work: Path, name: str, change) -> None:
    shutil.copytree(work / "exported", work / name)
    path = work / name / "policy.json"
    meta = json.loads(path.read_text())
    change(meta)
    path.write_text(json.dumps(meta))


def fixtures(work: Path) -> None:
    """Two one-iteration runs, an export, broken copies, audio files."""
    for method in ("ppo", "cncp"):
        subprocess.run([QUIETPAW, "train", "--method", method, "--iterations", "1", "--run-dir", f"run-{method}",
                        *SMALL], cwd=work, check=True, capture_output=True)
    subprocess.run([QUIETPAW, "export", "run-cncp", "--out", "exported"], cwd=work, check=True, capture_output=True)
    shutil.copytree(work / "run-cncp", work / "run-mixed")  # a checkpoint of another method's networks
    mixed = load_checkpoint(work / "run-mixed" / "last.pt")
    mixed["trainer"] = load_checkpoint(work / "run-ppo" / "last.pt")["trainer"]
    save_checkpoint(work / "run-mixed" / "last.pt", mixed)
    shutil.copytree(work / "run-ppo", work / "run-truncated")
    last = work / "run-truncated" / "last.pt"
    last.write_bytes(last.read_bytes()[:1000])
    (work / "run-unstarted").mkdir()
    shutil.copy(work / "run-ppo" / "config.json", work / "run-unstarted")  # killed before its first checkpoint
    (work / "an-empty-dir").mkdir()
    (work / "a-file.txt").write_text("a file\n")
    (work / "random.pt").write_bytes(np.random.default_rng(0).bytes(4096))
    (work / "text.pt").write_text("not a checkpoint\n")
    (work / "text.npz").write_text("time,force\n0,1\n")
    (work / "text.wav").write_text("RIFF? no\n")
    (work / "garbage-eval").mkdir()
    (work / "garbage-eval" / "eval.csv").write_text("a,b\n1,2\n")
    t = np.arange(44100) / 44100
    _wav(work / "tone.wav", 0.1 * np.sin(2 * np.pi * 1000 * t))
    _edit(work, "exp-joints-reversed", lambda m: m["joint_names"].reverse())
    _edit(work, "exp-nan-kp", lambda m: m["kp"].__setitem__(4, math.nan))
    _edit(work, "exp-nan-action-scale", lambda m: m["action_scale"].__setitem__(0, math.nan))
    _edit(work, "exp-kp-1e6", lambda m: m.update(kp=[1e6] * 12))
    _edit(work, "exp-kd-50", lambda m: m.update(kd=[50.0] * 12))
    _edit(work, "exp-control-dt-1e-9", lambda m: m.update(control_dt=1e-9))
    _edit(work, "exp-torque-limit-100", lambda m: m["torque_limits"].__setitem__(2, 100.0))
    _edit(work, "exp-joint-limits-wide", lambda m: m["joint_limits"].__setitem__(11, [-3.0, 0.5]))
    _edit(work, "exp-default-pose-outside", lambda m: m["default_joint_pos"].__setitem__(2, 0.1))
    _edit(work, "exp-infinite-gait", lambda m: m["gait"].update(frequency_hz=math.inf))
    shutil.copytree(work / "exported", work / "exp-bad-json")
    (work / "exp-bad-json" / "policy.json").write_text('{"format": "quietpaw-policy/1", ')
    shutil.copytree(work / "exported", work / "exp-garbage-onnx")
    (work / "exp-garbage-onnx" / "policy.onnx").write_bytes(b"\x08\x01garbage")
    round3_fixtures(work)


def _policy_copy(work: Path, name: str, change=None, onnx: bytes | None = None) -> None:
    """policies/cncp-flat (its export only) with `change` made to policy.json and to the ONNX file's metadata."""
    from quietpaw.deploy.export import with_metadata

    shipped = Path(__file__).resolve().parents[1] / "policies" / "cncp-flat"
    out = work / name
    shutil.copytree(shipped, out, ignore=shutil.ignore_patterns("policy.pt", "metrics.csv", "README.md"))
    meta = json.loads((out / "policy.json").read_text())
    if change is not None:
        change(meta)
    (out / "policy.json").write_text(json.dumps(meta))
    (out / "policy.onnx").write_bytes(with_metadata(onnx or (shipped / "policy.onnx").read_bytes(), meta))


def _narrow(meta: dict) -> None:
    meta["joint_limits"][4] = [0.75, 0.8]
    meta["default_joint_pos"][4] = 0.78


def round3_fixtures(work: Path) -> None:
    """The third round's: a shipped policy directory, runs unstarted, edited, cut, a foreign folder, policy
    copies with one unsafe value each, symlinks onto inputs, a contact log."""
    shutil.copytree(Path(__file__).resolve().parents[1] / "policies" / "conc-flat", work / "pol-conc")
    for name in ("run-unstarted2", "run-huge"):
        (work / name).mkdir()
        shutil.copy(work / "run-ppo" / "metrics.csv", work / name)
    config = json.loads((work / "run-ppo" / "config.json").read_text())
    (work / "run-unstarted2" / "config.json").write_text(json.dumps(config))
    (work / "run-huge" / "config.json").write_text(json.dumps({**config, "num_envs": 1_000_000_000}))
    for name in ("run-kept2", "run-edited", "run-cut", "run-self"):
        shutil.copytree(work / "run-ppo", work / name)
    edited = json.loads((work / "run-edited" / "config.json").read_text())
    edited["ppo"]["clip"] = 0.1
    (work / "run-edited" / "config.json").write_text(json.dumps(edited))
    lines = (work / "run-cut" / "metrics.csv").read_text().splitlines(keepends=True)
    (work / "run-cut" / "metrics.csv").write_text(lines[0] + lines[1][: len(lines[1]) // 2])
    (work / "foreign").mkdir()
    (work / "foreign" / "metrics.csv").write_text("someone else's numbers\n")
    (work / "foreign" / "config.json").write_text('{"not": "a training config"}')
    (work / "bad-utf8.json").write_bytes(b'{"method": "\xff\xfe"}')
    shutil.copytree(work / "exported", work / "exp-bad-utf8")
    (work / "exp-bad-utf8" / "policy.json").write_bytes(b"\xff\xfe{}")
    os.symlink("loop", work / "loop")
    os.symlink("exported/policy.json", work / "link-to-json")
    os.symlink("run-ppo/metrics.csv", work / "link-to-metrics.png")
    os.symlink("run-cncp", work / "link-to-run")
    shutil.copy(work / "tone.wav", work / "tone2.wav")
    (work / "floor.json").write_text(json.dumps({"surface": "hard", "a": 60.0, "b": 10.0, "c": 5.0, "d": 0.0}))
    fields = {"normal_speed": (4,), "touchdown_tangential": (4,), "slide_speed": (4,), "foot_pos": (4, 3),
              "base_pos": (3,)}
    np.savez(work / "log.npz", dt=np.float64(0.002), **{k: np.zeros((500, *s)) for k, s in fields.items()})
    obs_dim = sum(t["size"] for t in json.loads((Path(__file__).resolve().parents[1] / "policies" / "cncp-flat"
                                                 / "policy.json").read_text())["observation"])
    _policy_copy(work, "pol-cncp")
    _policy_copy(work, "pol-scale8", lambda m: m.update(action_scale=[8 * a for a in m["action_scale"]]))
    _policy_copy(work, "pol-swapped", swap_joint_terms)
    _policy_copy(work, "pol-huge", onnx=huge_output_onnx(obs_dim))
    _policy_copy(work, "pol-height", lambda m: m["command_defaults"].__setitem__(9, 1.0))
    _policy_copy(work, "pol-gait1000", lambda m: (m["gait"].update(frequency_hz=1000.0),
                                                 m["command_defaults"].__setitem__(3, 1000.0)))
    _policy_copy(work, "pol-gait-off", lambda m: m["gait"].update(frequency_hz=3.5))
    _policy_copy(work, "pol-kp-tiny", lambda m: m.update(kp=[1e-300] * 12))
    _policy_copy(work, "pol-kd0", lambda m: m.update(kd=[0.0] * 12))
    _policy_copy(work, "pol-torque1", lambda m: m.update(torque_limits=[1.0] * 12))
    _policy_copy(work, "pol-narrow", _narrow)
    _policy_copy(work, "pol-vx5", lambda m: m["command_defaults"].__setitem__(0, 5.0))


def _snapshot(work: Path, args: list[str]) -> dict[str, bytes]:
    """The bytes of every file of the `WATCHED` fixtures that `args` name."""
    named = {a.split("/")[0] for a in args} & set(WATCHED)
    files = [p for name in named for p in ([work / name] if (work / name).is_file() else (work / name).rglob("*"))]
    return {str(p): p.read_bytes() for p in files if p.is_file() and p.name != ".lock"}


def run_case(work: Path, command: str, args: list[str], readonly: str, env: dict) -> dict:
    args = [a.replace("{RO}", readonly) for a in args]
    watched = _snapshot(work, args)
    t0 = time.monotonic()
    try:
        done = subprocess.run([QUIETPAW, command, *args], cwd=work, env=env, capture_output=True, text=True,
                              timeout=CASE_TIMEOUT_S)
        rc, out, err = done.returncode, done.stdout, done.stderr
    except subprocess.TimeoutExpired as exc:
        rc, out, err = "timeout", exc.stdout or "", exc.stderr or ""
        out, err = (x.decode() if isinstance(x, bytes) else x for x in (out, err))
    # MuJoCo's own stderr warnings of an unstable simulation are not QuietPaw's message
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith("WARNING: Nan, Inf")]
    message = lines[-1] if lines else (out.strip().splitlines() or [""])[-1]
    return {"command": " ".join(["quietpaw", command, *(f"'{a}'" if " " in a else a for a in args)]),
            "rc": rc, "message": message, "stderr_lines": len(lines),
            "traceback": "Traceback (most recent call last)" in out + err, "wall_s": round(time.monotonic() - t0, 1),
            "data_lost": rc != 0 and _snapshot(work, args) != watched}


def verdict(row: dict, expect: str) -> str:
    if row.get("data_lost"):
        return "DATA LOST"
    if row["traceback"]:
        return "TRACEBACK"
    if expect == "accept":
        return "ok (accepted)" if row["rc"] == 0 else "REFUSED"
    if expect == "refuse-before-dds" and "no rt/lowstate within" in row["message"]:
        return "REACHED DDS"  # the policy was accepted; only the missing robot stopped it
    if row["rc"] == 0:
        return "ACCEPTED"
    return "ok" if row["stderr_lines"] == 1 else f"UNCLEAR ({row['stderr_lines']} lines)"


def main() -> int:
    global CASE_TIMEOUT_S
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--readonly", help="an empty folder on a read-only file system (default: a 0555 folder)")
    p.add_argument("--only", help="run only the cases whose command contains this")
    p.add_argument("--json", metavar="PATH", help="also write the rows as JSON")
    p.add_argument("--round3", action="store_true", help="only the third round's cases (ROUND3)")
    p.add_argument("--case-timeout", type=float, default=CASE_TIMEOUT_S, metavar="S",
                   help=f"seconds a case may run before it is stopped as 'timeout' (default: {CASE_TIMEOUT_S})")
    args = p.parse_args()
    CASE_TIMEOUT_S = args.case_timeout
    work = Path(tempfile.mkdtemp(prefix="quietpaw-bad-input-"))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    readonly = args.readonly
    if readonly is None:
        (work / "read-only").mkdir(mode=0o555)
        readonly = "read-only"
    try:
        fixtures(work)
        rows = []
        cases = [(c, a, e) for c, a, e in (ROUND3 if args.round3 else CASES + ROUND3)
                 if not args.only or args.only in " ".join([c, *a])]
        offline = ("sim2sim", ["exported", *S2S])  # the robot model unavailable offline
        for command, case_args, expect in cases:
            rows.append((run_case(work, command, case_args, readonly, env), expect))
        if not args.only and not args.round3:
            cache = work / "empty-cache"
            cache.mkdir()
            offline_env = {k: v for k, v in env.items() if k != "MENAGERIE_ROOT"}  # as on a machine offline
            offline_env.update(MENAGERIE_CACHE_DIR=str(cache), MENAGERIE_BASE_URL=(work / "no-mirror").as_uri())
            row = run_case(work, offline[0], offline[1], readonly, offline_env)
            row["command"] = "(no MENAGERIE_ROOT, empty cache, no download source) " + row["command"]
            rows.append((row, "refuse"))
            rows.append((concurrent_writers(work, env), "refuse"))
            rows.append((forced_restart_kept(work, env), "refuse"))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print("| # | command | exit | message | verdict |\n|---|---|---|---|---|")
    for i, (row, expect) in enumerate(rows, 1):
        command, message = (text.replace(str(work) + "/", "").replace(readonly, RO)
                            .replace(socket.gethostname(), "HOST") for text in (row["command"], row["message"]))
        print(f"| {i} | `{command}` | {row['rc']} | {message.replace('|', chr(92) + '|')} | {verdict(row, expect)} |")
    tally: dict[str, int] = {}
    for row, expect in rows:
        key = verdict(row, expect).split(" (")[0]
        tally[key] = tally.get(key, 0) + 1
    print(f"\n{len(rows)} cases: " + ", ".join(f"{v} {k}" for k, v in sorted(tally.items())))
    if args.json:
        Path(args.json).write_text(json.dumps([{**r, "expect": e} for r, e in rows], indent=1))
    return 0


def concurrent_writers(work: Path, env: dict) -> dict:
    """A second `quietpaw train` on a run directory a first one is writing."""
    first = subprocess.Popen([QUIETPAW, "train", "--method", "ppo", "--iterations", "30", "--run-dir", "busy",
                              *SMALL], cwd=work, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not (work / "busy" / "config.json").exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        row = run_case(work, "train", ["--method", "ppo", "--seed", "1", "--iterations", "30", "--run-dir", "busy",
                                       "--force", *SMALL], "", env)
    finally:
        first.kill()
        first.wait()
    row["command"] = "(while another train writes busy/) " + row["command"]
    row["message"] = row["message"].replace(f"pid {first.pid}", "pid PID")
    return row


def forced_restart_kept(work: Path, env: dict) -> dict:
    """`--force` over an existing run with a setting that cannot run: the old run must survive the refusal."""
    shutil.copytree(work / "run-ppo", work / "run-kept")
    before = (work / "run-kept" / "last.pt").read_bytes()
    row = run_case(work, "train", ["--method", "ppo", "--run-dir", "run-kept", "--force", "--iterations", "1",
                                   "--num-envs", "1000000000", "--torch-threads", "1", "--physics-threads", "1"],
                   "", env)
    last = work / "run-kept" / "last.pt"
    row["data_lost"] = not (last.exists() and last.read_bytes() == before)
    row["message"] += " [afterwards run-kept/last.pt is " + ("GONE or changed]" if row["data_lost"] else "intact]")
    return row


if __name__ == "__main__":
    sys.exit(main())
