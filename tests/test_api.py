"""The Python API (`quietpaw.train / evaluate / export`, quietpaw/api.py): a tiny real run trained, resumed,
evaluated and exported from Python, and its bad input refused in one line before any file is written."""

import csv
import json
import subprocess
import sys

import numpy as np
import onnxruntime as ort
import pytest
import torch

import quietpaw
from quietpaw.evaluation.rollout_grid import GridConfig
from quietpaw.policy.config import make_train_config
from quietpaw.policy.load import load_policy

from tiny import train_kwargs


def tiny_config(**fields):
    """A 2-iteration run at the tests' small sizes, one checkpoint (at the end)."""
    return make_train_config("cncp", "flat", iterations=2, **train_kwargs(checkpoint_interval=100, **fields))


def iterations(run_dir) -> list[int]:
    with open(run_dir / "metrics.csv", newline="") as f:
        return [int(row["iteration"]) for row in csv.DictReader(f)]


@pytest.mark.slow
def test_train_resume_evaluate_and_export_from_python(tmp_path):
    run = quietpaw.train(tiny_config(), tmp_path / "run", logger="none")
    assert run == tmp_path / "run" and iterations(run) == [1, 2]
    assert json.loads((run / "config.json").read_text())["network"]["actor_hidden"] == [32, 16]

    with pytest.raises(ValueError, match=r"options differ from the saved run .*seed 5 \(saved 0\)"):
        quietpaw.train(tiny_config(seed=5), run, resume=True)
    assert quietpaw.train(run_dir=run, resume=True, iterations=3, logger="none") == run
    assert iterations(run) == [1, 2, 3]  # extended by one iteration, the rows before kept

    grid = GridConfig(epsilons=(0.0, 1.0), speeds=(0.5, 1.0), episodes=1, duration_s=0.6, settle_s=0.2,
                      audio=False, physics_threads=1)
    result = quietpaw.evaluate([run], tmp_path / "eval", grid, torch_threads=1)
    with open(result.csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert result.csv_path == tmp_path / "eval" / "eval.csv" and result.summary_path.is_file()
    assert sorted((float(r["epsilon"]), float(r["vx"])) for r in rows) == [(0.0, 0.5), (0.0, 1.0), (1.0, 0.5),
                                                                            (1.0, 1.0)]

    exported = quietpaw.export(run, tmp_path / "export", "last")
    assert exported.onnx_path == tmp_path / "export" / "policy.onnx" and exported.json_path.is_file()
    policy = load_policy(run / "last.pt")
    assert policy.iteration == 3
    generator = torch.Generator().manual_seed(0)
    obs = torch.randn(64, policy.num_obs, generator=generator)
    eps = torch.rand(64, generator=generator)
    clip = policy.config.env.clip_actions
    expected = policy.act(obs, eps).clamp(-clip, clip).numpy()
    session = ort.InferenceSession(str(exported.onnx_path), providers=["CPUExecutionProvider"])
    onnx_in = torch.cat([obs, eps[:, None].expand(-1, policy.conditioning.actor_copies)], dim=1).numpy()
    (actions,) = session.run(["actions"], {"obs": onnx_in})
    assert np.abs(actions - expected).max() <= 1e-5
    assert np.abs(expected).max() > 0  # a real policy's actions, not zeros


@pytest.mark.parametrize("call, message", [
    (lambda tmp: quietpaw.train(None, tmp / "run"), "a new run needs cfg"),
    (lambda tmp: quietpaw.train("cncp", tmp / "run"), "cfg = 'cncp': expected a TrainConfig"),
    (lambda tmp: quietpaw.train(tiny_config(), tmp / "run", resume=True, force=True), "exclude each other"),
    (lambda tmp: quietpaw.train(tiny_config(), tmp / "run", logger="paper"), "logger = 'paper': expected one of"),
    (lambda tmp: quietpaw.train(run_dir=tmp / "run", resume=True), "no run to resume in"),
    (lambda tmp: quietpaw.evaluate(tmp / "run", tmp / "out"), "expected a list of run directories"),
    (lambda tmp: quietpaw.evaluate([tmp / "run"], tmp / "out", torch_threads=0), "expected a positive integer"),
    (lambda tmp: quietpaw.export(tmp / "run", tmp / "out"), "best.pt does not exist"),
])
def test_bad_input_is_one_line_and_writes_nothing(call, message, tmp_path):
    with pytest.raises((ValueError, OSError)) as info:
        call(tmp_path)
    assert message in str(info.value) and "\n" not in str(info.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_import_quietpaw_loads_neither_torch_nor_mujoco_until_an_api_call():
    code = ("import sys, quietpaw; assert callable(quietpaw.train) and callable(quietpaw.export); "
            "assert 'torch' not in sys.modules and 'mujoco' not in sys.modules, 'heavy import'; "
            "assert quietpaw.train.__module__ == 'quietpaw.api'")
    subprocess.run([sys.executable, "-c", code], check=True)
    with pytest.raises(AttributeError, match="no attribute 'trian'"):
        quietpaw.trian  # noqa: B018
