"""Reliability (issue 13): divergence is always caught, NaN actions are counted, and bad command-line input
gets one clear line, checked before any work. (The run directory's lock, restart and umask are tested in
test_runner.py, the deploy checks in test_deploy.py, the kept export in test_export.py.)"""

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from quietpaw.task.config import EnvConfig
from quietpaw.task.env import Go2Env

from cli_errors import one_line_error



@pytest.fixture(scope="module")
def env():
    e = Go2Env(EnvConfig().evaluation(), 3, seed=0, num_threads=1)
    e.reset()
    yield e
    e.close()


def test_a_blow_up_at_any_state_index_of_any_environment_is_caught(env):
    """A NaN at every qpos and qvel index, in environment index % 3 (so environment 0 and element 0
    too). Before the fix the engine read MuJoCo's `lastinfo` (the bad element's index) instead of the
    warning count: element 0 read 0, MuJoCo reset that simulation to the model's default pose and the
    episode went on with neither done nor diverged."""
    nq, nv = env.engine.model.nq, env.engine.model.nv
    injections = [("qpos", j) for j in range(nq)] + [("qvel", j) for j in range(nv)]
    missed = []
    for k, (field, j) in enumerate(injections):
        i = k % env.num_envs
        getattr(env.engine, f"_{field}")[i, j] = np.nan
        s = env.step(torch.zeros(env.num_envs, 12))
        expected = [e == i for e in range(env.num_envs)]
        if s.info["diverged"] != 1 or s.done.tolist() != expected or env.episode_steps[i] != 0:
            missed.append((field, j, i))
        assert torch.isfinite(s.obs).all() and torch.isfinite(s.reward).all() and torch.isfinite(s.cost).all()
    assert missed == []
    assert env.step(torch.zeros(env.num_envs, 12)).info["diverged"] == 0  # reset, nothing lingers


def test_nan_actions_are_zeroed_and_counted(env):
    """NaN and infinite actions are replaced by zero (not by +-clip for inf) and counted per environment in
    info["nan_actions"], like divergences; before, they were zeroed silently."""
    actions = torch.full((env.num_envs, 12), 0.5)
    actions[0, 3] = float("nan")
    actions[2, :] = float("inf")
    s = env.step(actions)
    assert s.info["nan_actions"] == 2 and s.info["diverged"] == 0
    assert env.actions[0, 3] == 0.0 and (env.actions[2] == 0.0).all()
    assert (np.delete(env.actions[0], 3) == 0.5).all() and (env.actions[1] == 0.5).all()
    assert torch.isfinite(s.obs).all()
    assert env.step(torch.zeros(env.num_envs, 12)).info["nan_actions"] == 0


# -- one clear line for every bad input -------------------------------------------------------------

def test_output_paths_are_checked_before_any_work(capsys, tmp_path):
    """--csv naming a directory was refused only after the simulation (losing it), a read-only or
    file-blocked --out raised tracebacks. The policy path here does not exist: the output error coming
    first shows the paths are checked before anything is loaded or run."""
    (tmp_path / "a-file").write_text("x")
    one_line_error(capsys, ["sim2sim", "nowhere", "--csv", str(tmp_path)], f"--csv {tmp_path} is a directory")
    one_line_error(capsys, ["sim2sim", "nowhere", "--compare", "--report", str(tmp_path)], "--report")
    one_line_error(capsys, ["eval", "nowhere", "--out", str(tmp_path / "a-file")], "is an existing file")
    one_line_error(capsys, ["demo", "--policy", "nowhere", "--out", str(tmp_path / "a-file")], "existing file")
    one_line_error(capsys, ["report", "nowhere", "--out", str(tmp_path / "a-file" / "sub")],
                   f"{tmp_path / 'a-file'} is a file, not a directory")
    one_line_error(capsys, ["curves", "nowhere", "--out", str(tmp_path)], "expected an image file name")
    one_line_error(capsys, ["train", "--method", "ppo", "--run-dir", str(tmp_path / "a-file")], "existing file")
    one_line_error(capsys, ["deploy", "nowhere", "--log", str(tmp_path)], "--log")
    one_line_error(capsys, ["audio", "nowhere.wav", "--plot", str(tmp_path)], "--plot")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only (0555) folders anyway")
def test_a_read_only_output_folder_is_one_line(capsys, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    one_line_error(capsys, ["sim2sim", "nowhere", "--csv", str(locked / "x.csv")], "cannot write in")
    one_line_error(capsys, ["train", "--method", "ppo", "--run-dir", str(locked / "run")], "cannot write in")


def test_unclear_and_traceback_cases_of_the_issue_are_one_clear_line(capsys, tmp_path):
    """Each of these printed a traceback or an unclear message (issue 13) and now names the value."""
    random_pt = tmp_path / "random.pt"
    random_pt.write_bytes(np.random.default_rng(0).bytes(2048))
    err = one_line_error(capsys, ["export", str(tmp_path), "--checkpoint", str(random_pt), "--out",
                                  str(tmp_path / "x")], "not a PyTorch checkpoint file")
    assert "weights_only" not in err  # torch's unsafe advice
    text_npz = tmp_path / "log.npz"
    text_npz.write_text("t,force\n0,1\n")
    one_line_error(capsys, ["audio", str(text_npz)], "is not a .npz archive")
    one_line_error(capsys, ["audio", str(tmp_path)], "is a directory; expected a WAV/FLAC file")
    one_line_error(capsys, ["train", "--method", "cncp", "--num-envs", "1000000000", "--run-dir",
                            str(tmp_path / "r")], "num_envs = 1000000000", "GB of memory")
    assert not (tmp_path / "r").exists()
    one_line_error(capsys, ["train", "--method", "walk"], "invalid choice: 'walk'", "(see quietpaw train --help)")


def test_deploy_options_name_themselves_before_anything_is_loaded(capsys):
    """`--max-vx -1` named vx, `--stand-down -5` was refused only after StandDown was sent, and
    `--vx 50 --max-vx 100` was accepted; all are now refused while building the configuration."""
    one_line_error(capsys, ["deploy", "nowhere", "--max-vx", "-1"], "max_vx = -1.0: expected a limit in (0, 2.25]")
    one_line_error(capsys, ["deploy", "nowhere", "--vx", "50", "--max-vx", "100"], "max_vx = 100.0")
    one_line_error(capsys, ["deploy", "nowhere", "--stand-down", "-5"], "stand_down_s = -5.0")
    one_line_error(capsys, ["deploy", "nowhere", "--ramp", "nan"], "safety.ramp_s = nan")


def test_play_without_a_display_is_one_line_pointing_to_the_browser(capsys, monkeypatch):
    """Printed GLFW's warning and "ERROR: could not initialize GLFW", then exited 0 as if it had played."""
    monkeypatch.setenv("DISPLAY", ":97531")  # no such X display, on a machine with a screen or without
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    shipped = Path(__file__).parents[1] / "policies" / "cncp-flat"
    one_line_error(capsys, ["play", str(shipped)], "no display for the MuJoCo viewer", "Failed to open display :97531",
                   "add --web")


def test_the_robot_model_unavailable_offline_names_menagerie_root(capsys, tmp_path, monkeypatch):
    """Was a 95-line download traceback that never mentioned MENAGERIE_ROOT. No local copy, an empty cache
    and a download source that does not exist (so the test needs no network and fails at once)."""
    monkeypatch.delenv("MENAGERIE_ROOT", raising=False)
    monkeypatch.setenv("MENAGERIE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("MENAGERIE_BASE_URL", (tmp_path / "no-such-mirror").as_uri())
    err = one_line_error(capsys, ["bench", "env", "--num-envs", "1", "--steps", "5"],
                         "the Go2 model (mujoco-menagerie unitree_go2) is not available", "set MENAGERIE_ROOT")
    assert "Traceback" not in err


@pytest.mark.slow
def test_sim2sim_refuses_a_zero_physics_step_and_commands_beyond_training(capsys, standing_policy):
    """--physics-dt 0 divided by zero (traceback); --vx 1e9 was accepted."""
    one_line_error(capsys, ["sim2sim", str(standing_policy), "--physics-dt", "0"],
                   "physics_dt = 0.0 s: expected a physics step")
    one_line_error(capsys, ["sim2sim", str(standing_policy), "--vx", "1e9"], "vx = 1000000000.0", "+-2.25")
    one_line_error(capsys, ["sim2sim", str(standing_policy), "--vx-schedule", "0:1,1:9"], "vx = 9.0")


def test_a_script_prints_bad_input_on_one_line_and_exits_2(capsys):
    from quietpaw.cli import run_script

    def bad():
        raise ValueError("--speeds [5.0]:\n expected speeds in (0, 3] m/s")

    with pytest.raises(SystemExit) as exit_info:
        run_script(bad, "knob_limits.py")
    assert exit_info.value.code == 2
    assert capsys.readouterr().err == "knob_limits.py: error: --speeds [5.0]: expected speeds in (0, 3] m/s\n"
    with pytest.raises(SystemExit) as exit_info:
        run_script(lambda: 3, "knob.py")
    assert exit_info.value.code == 3
