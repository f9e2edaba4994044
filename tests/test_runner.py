"""Training runs on the real Go2 task: run directory (one writer, restart, umask), resume, checkpoints, policy
loading, CLI, config errors."""

import csv
import json
import os
import shutil
import signal
import stat
import subprocess
import sys

import pytest
import torch

from quietpaw.cli import main
from quietpaw.config import ConfigError, from_dict, load_json, to_dict
from quietpaw.policy.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from quietpaw.policy.config import TrainConfig, make_train_config
from quietpaw.policy.load import load_policy
from quietpaw.learn.runner import COLUMNS, MetricsLog, Runner, RunDirectoryBusy, RunLock, read_metrics
from quietpaw.learn.trainer import METRICS, learner_device
from quietpaw.task.curriculum import CurriculumConfig, gait_reward_scale, gait_term_scales

from tiny import ONE_THREAD, PROBE, TRAIN_FLAGS, train_kwargs

SMALL = train_kwargs(checkpoint_interval=1)
SHIPPED_CONFIG = os.path.join(os.path.dirname(__file__), "..", "policies", "cncp-flat", "config.json")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A 2-iteration CNCP run (checkpoint every iteration) and its Runner."""
    run_dir = tmp_path_factory.mktemp("runs") / "cncp"
    runner = Runner.create(make_train_config("cncp", iterations=2, **SMALL), run_dir)
    runner.learn(progress=False)
    return run_dir, runner


def iterations_in_csv(run_dir) -> list[int]:
    with open(run_dir / "metrics.csv") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == COLUMNS
    return [int(r[0]) for r in rows[1:]]


@pytest.mark.slow
def test_resume_keeps_the_command_curriculum_it_had_reached(trained, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(trained[0], run_dir)
    ckpt = load_checkpoint(run_dir / "last.pt")
    start = make_train_config("cncp").env.commands.curriculum_start_vx
    assert tuple(ckpt["trainer"]["env"]["commands"]["vx_range"]) == start  # 2 iterations: not widened yet
    ckpt["trainer"]["env"]["commands"].update(vx_range=[-0.5, 1.75], episodes=100)  # as if it had widened
    save_checkpoint(run_dir / "last.pt", ckpt)

    runner = Runner.resume(run_dir, iterations=3)
    try:
        sampler = runner.setup().env.commands_sampler
        assert sampler.vx_range == (-0.5, 1.75) and sampler.state_dict()["episodes"] == 100
        assert sampler.sample(4000)[:, 0].max() > 1.5  # commands beyond the start range's 1.0 m/s
    finally:
        runner.close()


@pytest.mark.slow
def test_resume_continues_at_the_checkpoint_with_identical_optimizer_state(trained, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(trained[0], run_dir)
    ckpt = load_checkpoint(run_dir / "last.pt")
    assert ckpt["iteration"] == 2 and iterations_in_csv(run_dir) == [1, 2]
    with open(run_dir / "metrics.csv", "a") as f:  # a crash after logging iteration 3, mid-line of 4
        f.write("3" + ",0" * (len(COLUMNS) - 1) + "\n4,0.5,")

    runner = Runner.resume(run_dir, iterations=3)
    trainer = runner.setup()
    assert runner.start_iteration == 2
    saved_opt, opt = ckpt["trainer"]["ppo"]["optimizer"], trainer.ppo.optimizer.state_dict()
    assert saved_opt["state"].keys() == opt["state"].keys() and len(opt["state"]) > 0
    for key, saved in saved_opt["state"].items():
        for name in ("step", "exp_avg", "exp_avg_sq"):
            assert torch.equal(saved[name], opt["state"][key][name])
    assert trainer.ppo.learning_rate == ckpt["trainer"]["ppo"]["learning_rate"]
    assert torch.equal(trainer.lagrange.lagrange, ckpt["trainer"]["lagrange"]["lagrange"])
    assert torch.equal(trainer.model.obs_normalizer.mean, ckpt["trainer"]["model"]["obs_normalizer.mean"])

    metrics = runner.learn(progress=False)
    assert metrics["iteration"] == 3 and metrics["env_steps"] == 3 * 8 * 24
    assert iterations_in_csv(run_dir) == [1, 2, 3]
    after = load_checkpoint(run_dir / "last.pt")
    assert after["iteration"] == 3
    steps_per_update = 5 * 4  # epochs x minibatches: the optimizer went on from its saved step count
    first = next(iter(after["trainer"]["ppo"]["optimizer"]["state"].values()))["step"]
    assert first == next(iter(saved_opt["state"].values()))["step"] + steps_per_update
    with pytest.raises(ConfigError, match="iterations = 1"):
        Runner.resume(run_dir, iterations=1)


@pytest.mark.slow
def test_corrupted_checkpoint_gives_a_clear_error_naming_the_file(trained, tmp_path, capsys):
    run_dir = tmp_path / "broken"
    shutil.copytree(trained[0], run_dir)
    data = (run_dir / "last.pt").read_bytes()
    (run_dir / "last.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="last.pt is corrupted or truncated"):
        Runner.resume(run_dir)
    with pytest.raises(CheckpointError, match=str(run_dir / "last.pt")):
        load_policy(run_dir)
    code = main(["train", "--method", "cncp", "--run-dir", str(run_dir), "--resume", *ONE_THREAD])
    assert code == 2
    assert str(run_dir / "last.pt") in capsys.readouterr().err


@pytest.mark.slow
def test_loaded_policy_acts_like_the_trained_actor(trained):
    run_dir, runner = trained
    policy = load_policy(run_dir)
    model = runner.trainer.model
    assert policy.method.name == "cncp" and policy.iteration == 2
    assert policy.num_obs == runner.trainer.env.num_obs and policy.input_dim == policy.num_obs + 1
    assert model.obs_normalizer.count > 0  # normalization is part of what was saved
    obs = torch.randn(5, policy.num_obs) * 3
    eps = torch.tensor([0.0, 0.2, 0.5, 0.8, 1.0])
    with torch.no_grad():
        expected = model.distribution(model.obs_normalizer(obs), eps).mean
    torch.testing.assert_close(policy.act(obs, eps), expected)
    torch.testing.assert_close(policy.module(obs, eps[:, None]), expected)
    assert not torch.equal(policy.act(obs, 0.0), policy.act(obs, 1.0))
    with pytest.raises(ConfigError, match="epsilon"):
        policy.act(obs, 1.5)


@pytest.mark.slow
def test_existing_run_dir_is_refused_without_force(tmp_path, capsys):
    run_dir = tmp_path / "ppo"
    args = ["train", "--method", "ppo", "--run-dir", str(run_dir), "--iterations", "1"]
    assert main([*args, *TRAIN_FLAGS]) == 0
    assert main([*args, *TRAIN_FLAGS]) == 2
    err = capsys.readouterr().err
    assert "quietpaw train: error:" in err and "already holds a run" in err and "--force" in err
    assert main([*args, *TRAIN_FLAGS, "--force"]) == 0
    assert iterations_in_csv(run_dir) == [1]
    assert main([*args, *ONE_THREAD, "--resume", "--seed", "3"]) == 2  # resume with other options is refused
    assert "seed 3 (saved 0)" in capsys.readouterr().err
    assert main([*args, *ONE_THREAD, "--iterations", "2", "--resume"]) == 0  # extend the run by one iteration
    assert iterations_in_csv(run_dir) == [1, 2]


@pytest.mark.slow
def test_a_run_fine_tuned_from_a_checkpoint_continues_its_state_under_its_own_config(trained, tmp_path, capsys):
    """--init-from: the checkpoint's trainer state, iteration and metrics rows, the config changed on top,
    best.pt anew; a fine-tuning run stopped before its first checkpoint starts from the source again."""
    source, run_dir = trained[0] / "last.pt", tmp_path / "tuned"
    ckpt = load_checkpoint(source)
    args = ["train", "--init-from", str(source), "--run-dir", str(run_dir), "--no-progress", "--logger", "none"]
    assert main([*args, "--iterations", "2"]) == 2
    assert "iterations = 2: expected more than the iteration 2" in capsys.readouterr().err
    assert main([*args, "--method", "conc", "--iterations", "3"]) == 2
    assert "method = 'conc': expected 'cncp', the method of init_from" in capsys.readouterr().err
    assert not (run_dir / "config.json").exists()

    cfg = from_dict(TrainConfig, {**ckpt["config"], "iterations": 3, "init_from": str(source),
                                  "lagrange": {**ckpt["config"]["lagrange"], "lambda_max": 6.0}})
    runner = Runner.create(cfg, run_dir)
    trainer = runner.setup()  # then a crash before the first checkpoint
    runner.close()
    assert runner.start_iteration == 2 and runner.best_score == float("inf")
    assert torch.equal(trainer.lagrange.integral, ckpt["trainer"]["lagrange"]["integral"])
    assert trainer.ppo.learning_rate == ckpt["trainer"]["ppo"]["learning_rate"]
    resumed = Runner.resume(run_dir)
    assert resumed.restarted and resumed.start_iteration == 2
    resumed.close()

    assert main([*args, "--iterations", "3", "--lagrange.lambda-max", "6", "--force"]) == 0
    assert iterations_in_csv(run_dir) == [1, 2, 3]
    rows, source_rows = ((d / "metrics.csv").read_text().splitlines() for d in (run_dir, trained[0]))
    assert rows[:3] == source_rows[:3]
    saved = json.loads((run_dir / "config.json").read_text())
    assert saved["init_from"] == str(source) and saved["lagrange"]["lambda_max"] == 6.0
    assert saved["network"] == ckpt["config"]["network"]  # the checkpoint's config underneath
    assert load_checkpoint(run_dir / "last.pt")["iteration"] == 3
    assert load_checkpoint(run_dir / "best.pt")["iteration"] == 3  # the source's best score does not carry over


@pytest.mark.parametrize("kwargs, match", [
    (dict(method="cncp", num_envs=0), "num_envs = 0"),
    (dict(method="saferl", epsilon=1.5), "epsilon = 1.5"),
    (dict(method="saferl"), "epsilon = None"),
    (dict(method="cncp", epsilon=0.3), "saferl only"),
    (dict(method="morl", cost_weight=-1.0), "cost_weight = -1.0"),
    (dict(method="walk"), "method = 'walk'"),
    (dict(method="cncp", preset="gpu"), "preset = 'gpu'"),
    (dict(method="cncp", cost_weight=0.1), "morl only"),
    (dict(method="cncp", device="tpu"), "device = 'tpu'"),
])
def test_bad_config_values_are_named_in_the_error(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        make_train_config(**kwargs)


def test_a_config_saved_with_lagrange_fall_cost_loads_with_it_in_ppo():
    data = to_dict(make_train_config("cncp"))
    fall_cost = data["ppo"].pop("fall_cost")
    data["lagrange"]["fall_cost"] = 0.25  # as runs saved it before fall_cost moved to the PPO settings
    cfg = from_dict(TrainConfig, data)
    assert cfg.ppo.fall_cost == 0.25 and not hasattr(cfg.lagrange, "fall_cost") and fall_cost == 1.0
    raw = load_json(SHIPPED_CONFIG)  # the shipped policy's config, in today's layout
    assert from_dict(TrainConfig, raw).ppo.fall_cost == raw["ppo"]["fall_cost"]


def test_resume_rewrites_an_older_metrics_csv_in_todays_columns(tmp_path):
    old = [c for c in COLUMNS if not c.startswith("explained_variance")]  # a run from before those columns
    path = tmp_path / "metrics.csv"
    with open(path, "w") as f:
        f.write(",".join(old) + "\n" + "\n".join(",".join([str(k)] + ["0.5"] * (len(old) - 1)) for k in (1, 2, 3))
                + "\n")
    log = MetricsLog(path, read_metrics(path, path.read_bytes(), 2, 192, 1.0)[0])
    log.append({c: 0.25 for c in COLUMNS} | {"iteration": 3})
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == list(COLUMNS) and [r["iteration"] for r in rows] == ["1", "2", "3"]
    assert rows[0]["kl"] == "0.5" and rows[0]["explained_variance_cost"] == "" and rows[2]["kl"] == "0.25"
    with open(path, "w") as f:
        f.write("iteration,kl,made_up\n1,0.5,0\n")
    with pytest.raises(ConfigError, match="unexpected columns"):
        read_metrics(path, path.read_bytes(), 1, 192, 1.0)


@pytest.mark.slow
def test_metrics_are_declared_once_and_logged(trained):
    run_dir, _ = trained
    with open(run_dir / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == ("iteration", "env_steps", "wall_s", *METRICS)
    for key in ("explained_variance_reward", "explained_variance_cost"):
        assert float(rows[-1][key]) <= 1.0


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU")
def test_cuda_asked_for_without_one_is_a_one_line_error(tmp_path, capsys):
    with pytest.raises(ConfigError, match=r"^device = 'cuda': CUDA is not available \(.*\); train with --device cpu$"):
        learner_device("cuda")
    run_dir = tmp_path / "run"
    assert main(["train", "--method", "cncp", "--iterations", "1", *TRAIN_FLAGS, "--run-dir", str(run_dir),
                 "--device", "cuda"]) == 2
    err = capsys.readouterr().err.strip()
    assert "CUDA is not available" in err and "\n" not in err and not run_dir.exists()


@pytest.mark.slow
def test_the_method_table_and_the_train_command_import_without_torch():
    code = ("import sys, quietpaw.policy.methods, quietpaw.policy.config, quietpaw.cli.train; "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_curriculum_decays_gait_rewards_at_a_fraction_of_the_run():
    cfg = CurriculumConfig(centre_fraction=0.2, width_fraction=0.02, final_scale=0.1)
    assert gait_reward_scale(cfg, 0, 10000) > 0.999
    assert gait_reward_scale(cfg, 2000, 10000) == pytest.approx(0.55)  # halfway at the centre
    assert gait_reward_scale(cfg, 10000, 10000) == pytest.approx(0.1)
    assert gait_reward_scale(cfg, 200, 1000) == pytest.approx(gait_reward_scale(cfg, 2000, 10000))
    scales = [gait_reward_scale(cfg, k, 1000) for k in range(1000)]
    assert all(a >= b for a, b in zip(scales, scales[1:]))


def test_released_gait_terms_decay_to_zero_while_the_others_keep_the_final_scale():
    cfg = CurriculumConfig(final_scale=0.25, released=("feet_clearance",))
    start, centre, end = (gait_term_scales(cfg, k, 1000) for k in (0, 200, 1000))
    assert set(end) == {"tracking_contacts_shaped_force", "tracking_contacts_shaped_vel", "feet_clearance",
                        "raibert_heuristic"}
    assert start["feet_clearance"] > 0.999 and start["raibert_heuristic"] > 0.999
    assert centre["feet_clearance"] == pytest.approx(0.5) and centre["raibert_heuristic"] == pytest.approx(0.625)
    assert end["feet_clearance"] == pytest.approx(0.0, abs=1e-9) and end["tracking_contacts_shaped_force"] == 0.25
    with pytest.raises(ConfigError, match="'orientation' is not a gait reward term"):
        CurriculumConfig(released=("orientation",))
    old = from_dict(CurriculumConfig, {"centre_fraction": 0.2, "width_fraction": 0.02, "final_scale": 0.25})
    assert old.released == () and gait_term_scales(old, 1000, 1000)["feet_clearance"] == 0.25


def test_the_walked_speed_reference_reads_the_command_for_the_first_fraction_of_the_run():
    """The trainer tells the env, each iteration, whether the "achieved" reference still reads the commanded
    speed (`curriculum.commanded_reference_until`; the env side is tested in test_env.py), and the PPO
    update its KL target (`ppo.desired_kl_end`)."""
    from quietpaw.learn.trainer import Trainer
    from quietpaw.task.curriculum import commanded_reference
    from quietpaw.task.env import Go2Env

    cfg = CurriculumConfig(commanded_reference_until=0.6)
    assert [commanded_reference(cfg, k, 10) for k in (0, 5, 6, 9)] == [True, True, False, False]
    assert not commanded_reference(CurriculumConfig(), 0, 10)  # the default: the walked speed throughout
    train = make_train_config("cncp", iterations=5, **train_kwargs(num_envs=2, curriculum=cfg))
    train.ppo.num_steps, train.ppo.num_minibatches, train.ppo.num_epochs = 2, 1, 1
    train.ppo.desired_kl, train.ppo.desired_kl_end, train.ppo.kl_anneal = 0.01, 0.001, (0.2, 0.6)
    env = Go2Env(train.env, train.num_envs, seed=0, num_threads=1)
    try:
        trainer, held, targets = Trainer(train, env), [], []
        for k in range(5):
            trainer.iterate(k)
            held.append(env.commanded_reference)
            targets.append(trainer.ppo.desired_kl)
        assert held == [True, True, True, False, False]
        assert targets == pytest.approx([0.01, 0.01, 10 ** -2.5, 0.001, 0.001])
    finally:
        env.close()


@pytest.mark.slow
def test_a_second_writer_of_a_run_directory_is_refused_naming_the_holder(tmp_path, capsys):
    """Before the lock, two `quietpaw train` on one directory both ran and interleaved two seeds into
    one metrics.csv. The holder here is a Runner of this process; the lock is released with it."""
    run_dir = tmp_path / "run"
    holder = Runner.create(make_train_config("ppo", iterations=1, **SMALL), run_dir)
    args = ["train", "--method", "ppo", "--run-dir", str(run_dir), "--iterations", "1"]
    for extra in (TRAIN_FLAGS, [*TRAIN_FLAGS, "--force"], [*ONE_THREAD, "--resume"]):
        assert main([*args, *extra]) == 2
        err = capsys.readouterr().err
        assert f"run directory {run_dir} is in use by quietpaw train (pid {os.getpid()} on" in err, err
        assert err.count("\n") == 1
    with pytest.raises(RunDirectoryBusy):
        Runner.resume(run_dir)
    holder.close()
    assert main([*args, *TRAIN_FLAGS, "--force"]) == 0 and iterations_in_csv(run_dir) == [1]


@pytest.mark.slow
def test_the_lock_of_a_killed_writer_is_released(tmp_path):
    """flock is dropped by the kernel when its process dies, kill -9 included: no stale lock to clear."""
    run_dir = tmp_path / "run"
    code = ("import os, signal, sys; from pathlib import Path; from quietpaw.learn.runner import RunLock; "
            "RunLock(Path(sys.argv[1])); print('locked', flush=True); os.kill(os.getpid(), signal.SIGKILL)")
    done = subprocess.run([sys.executable, "-c", code, str(run_dir)], capture_output=True, text=True, timeout=60)
    assert done.returncode == -signal.SIGKILL and done.stdout == "locked\n"
    assert "pid" in (run_dir / ".lock").read_text()  # the dead holder's name is still written there
    RunLock(run_dir).release()  # ... but the lock is free


@pytest.mark.slow
def test_resume_of_a_run_stopped_before_its_first_checkpoint_starts_it_over(tmp_path, capsys):
    """Before, such a run could be neither resumed (no last.pt) nor restarted without --force. Also:
    --checkpoint-every sets the interval and may change with --resume; orphan temporaries of a crash
    are removed by the next writer."""
    run_dir = tmp_path / "run"
    runner = Runner.create(make_train_config("ppo", iterations=2, **{**SMALL, "checkpoint_interval": 50}), run_dir)
    runner.setup()  # config.json and metrics.csv written, then a crash before the first checkpoint
    runner.close()
    orphan = run_dir / ".last.pt.0123abcd.tmp"
    orphan.write_bytes(b"half a checkpoint")
    assert not (run_dir / "last.pt").exists()
    args = ["train", "--method", "ppo", "--run-dir", str(run_dir), "--resume", *ONE_THREAD]
    assert main([*args, "--checkpoint-every", "1"]) == 0
    assert "no checkpoint yet" in capsys.readouterr().err
    assert not orphan.exists() and not list(run_dir.glob(".*.tmp"))
    assert iterations_in_csv(run_dir) == [1, 2] and load_checkpoint(run_dir / "last.pt")["iteration"] == 2
    assert json.loads((run_dir / "config.json").read_text())["checkpoint_interval"] == 1
    assert main([*args, "--iterations", "3", "--checkpoint-every", "7"]) == 0  # a real resume, interval changed
    assert iterations_in_csv(run_dir) == [1, 2, 3]
    assert json.loads((run_dir / "config.json").read_text())["checkpoint_interval"] == 7
    assert main(["train", "--method", "ppo", "--run-dir", str(tmp_path / "none"), "--resume", *ONE_THREAD]) == 2
    assert "no run to resume in" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_run_files_get_the_users_umask(tmp_path, umask):
    """tempfile.mkstemp made every file 0600 whatever the umask; now 0666 & ~umask, as open() gives."""
    old = os.umask(umask)
    try:
        run_dir = tmp_path / "run"
        Runner.create(make_train_config("ppo", iterations=1, **SMALL), run_dir).learn(progress=False)
    finally:
        os.umask(old)
    for name in ("config.json", "metrics.csv", "last.pt", "best.pt"):
        assert stat.S_IMODE((run_dir / name).stat().st_mode) == 0o666 & ~umask, name


@pytest.mark.slow
def test_best_checkpoint_is_the_best_on_the_fixed_probe_not_on_training_rollouts(tmp_path):
    run_dir = tmp_path / "run"  # the probe of two epsilons: a knob of their distance in dB(A)
    Runner.create(make_train_config("cncp", iterations=3, **SMALL), run_dir).learn(progress=False)
    last, best = load_checkpoint(run_dir / "last.pt"), load_checkpoint(run_dir / "best.pt")
    p = last["probe"]
    # a conditioned method is scored on its knob: failed gates first (the tracking one graded by its miss in
    # m/s), then the knob's width in dB(A)
    failed = sum(p[g] == 0.0 for g in ("probe_gate_falls", "probe_gate_tracking", "probe_gate_monotone"))
    miss = max(0.0, p["probe_worst_tracking_error"] - PROBE.max_tracking_error)
    assert last["score"] == pytest.approx(100.0 * failed + 40.0 * miss - p["probe_knob_db"])
    assert p["probe_knob_db"] == pytest.approx(min(p["probe_knob_mjx_db"], p["probe_knob_cone_db"] + 2.0))
    # probe.csv: every checkpoint's probe, in the order they were taken, the last one as last.pt holds it
    with open(run_dir / "probe.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    assert float(rows[-1]["probe_score"]) == pytest.approx(last["score"], rel=1e-5)
    # the probe of the best checkpoint is the lowest of all; a re-probe of it gives the same score
    assert best["score"] == last["best_score"] == pytest.approx(min(float(r["probe_score"]) for r in rows), rel=1e-5)
    # the curves show the knob as the probe measured it, on both cones
    from quietpaw.learn.curves import PANELS, curves_figure

    knob_panel = curves_figure([run_dir]).axes[len(PANELS)]
    lines = {line.get_label(): list(line.get_ydata()) for line in knob_panel.get_lines()}
    assert lines["run training model"] == pytest.approx([float(r["probe_knob_mjx_db"]) for r in rows], rel=1e-5)
    assert lines["run elliptic cone"] == pytest.approx([float(r["probe_knob_cone_db"]) for r in rows], rel=1e-5)
    from quietpaw.evaluation.probe import probe as run_probe

    assert run_probe(load_policy(run_dir / "best.pt"), PROBE, physics_threads=1)["probe_score"] == pytest.approx(
        best["score"], abs=1e-6)


@pytest.mark.slow
def test_resume_continues_the_probe_history_from_the_checkpoint(trained, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(trained[0], run_dir)
    before = (run_dir / "probe.csv").read_text().splitlines()
    assert [line.split(",")[0] for line in before[1:]] == ["1", "2"]
    (run_dir / "probe.csv").write_text(before[0] + "\n")  # damaged: the checkpoint's history rewrites it
    Runner.resume(run_dir, iterations=3).learn(progress=False)
    after = (run_dir / "probe.csv").read_text().splitlines()
    assert after[:3] == before and after[3].split(",")[0] == "3"
    assert len(load_checkpoint(run_dir / "last.pt")["probe_history"]) == 3
