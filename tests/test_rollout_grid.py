"""Evaluation rollouts on the (epsilon, vx) grid: eval.csv schema, agreement with direct rollouts, report, errors."""

import csv
import dataclasses
import itertools
import math
import shutil

import numpy as np
import pytest
import torch

from quietpaw.cli import main
from quietpaw.config import ConfigError
from quietpaw.evaluation.report import REQUIRED_COLUMNS, write_report
from quietpaw.evaluation.rollout_grid import (
    COLUMNS,
    DEFAULT_EPSILONS,
    GridConfig,
    episode_seed,
    evaluate_runs,
    plan_run,
    plan_runs,
)
from quietpaw.policy.checkpoint import load_checkpoint, save_checkpoint
from quietpaw.policy.methods import METHODS
from quietpaw.policy.load import load_policy
from quietpaw.task.config import EnvConfig
from quietpaw.task.env import Go2Env
from quietpaw.task.kinematics import quat_rotate_inverse

from tiny import train_tiny

SPEEDS = (0.5, 1.5)
DURATION, SETTLE = 1.0, 0.4  # s: 50 policy steps, tracking averaged over the last 30
GRID = GridConfig(speeds=SPEEDS, episodes=2, duration_s=DURATION, settle_s=SETTLE, physics_threads=1)
FAST = ["--speeds", "1.0", "--episodes", "1", "--duration", "0.3", "--settle", "0.1", "--no-audio",
        "--no-progress", "--torch-threads", "1", "--physics-threads", "1"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    return {"cncp": train_tiny(root, "cncp"), "saferl": train_tiny(root, "saferl", epsilon=0.2)}


@pytest.fixture(scope="module")
def evaluated(runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("eval")
    result = evaluate_runs([runs["cncp"], runs["saferl"]], out, GRID, progress=False)
    with open(result.csv_path, newline="") as f:
        reader = csv.DictReader(f)
        header, rows = reader.fieldnames, list(reader)
    return out, header, rows


def reference_episode(run_dir, epsilon, vx, episode):
    """The first episode of a direct single-environment rollout: normalized cost, mean tracking
    error after settling (NaN if it ended before), touchdown speeds, in-contact substep forces, fell, and the
    mean forward (body x) trunk speed over the tracking steps."""
    policy = load_policy(run_dir)
    cfg = policy.config.env.evaluation()
    cfg.episode_length_s = DURATION
    env = Go2Env(cfg, 1, seed=episode_seed(0, episode), num_threads=1)
    env.fix_commands(vx)
    obs, _ = env.reset()
    tracking, impacts, forces, speed = [], [], [], []
    for t in range(env.max_episode_steps):
        step = env.step(policy.act(obs, epsilon))
        obs = step.obs
        if t >= round(SETTLE / env.dt):
            tracking.append(float(step.info["tracking_error"][0]))
            st = env.last_state
            speed.append(float(quat_rotate_inverse(st.base_quat, st.base_lin_vel)[0, 0]))
        ev = env.last_events[0]
        impacts += list(ev.normal_speed[ev.touchdown])  # normal touchdown speeds
        sub = env.last_substeps
        forces += list(sub.contact_force[0][sub.contact[0]])
        if step.done[0]:
            break
    env.close()
    tracking = float(np.mean(tracking)) if tracking else math.nan
    return (float(step.info["episode_cost"][0]), tracking, impacts, forces, bool(step.info["fell"][0]),
            float(np.mean(speed)))


@pytest.mark.slow
def test_eval_csv_has_the_report_schema_and_one_row_per_cell(runs, evaluated):
    _, header, rows = evaluated
    assert tuple(header) == COLUMNS and set(REQUIRED_COLUMNS) <= set(header)
    cncp = [(float(r["epsilon"]), float(r["vx"])) for r in rows if r["method"] == "cncp"]
    assert sorted(cncp) == sorted(itertools.product(DEFAULT_EPSILONS, SPEEDS))  # each cell exactly once
    saferl = [r for r in rows if r["method"] == "saferl"]
    assert [(float(r["epsilon"]), float(r["vx"])) for r in saferl] == [(0.2, 0.5), (0.2, 1.5)]  # its own eps only
    for r in rows:
        assert r["run"] in (runs["cncp"].name, runs["saferl"].name) and r["terrain"] == "flat"
        assert r["seed"] == "0" and r["cost_weight"] == "" and r["episodes"] == "2"
        cost, eps = float(r["cost"]), float(r["epsilon"])
        # the mean over episodes of max(0, c - eps) is at least max(0, mean c - eps) (Jensen)
        assert 0 < cost < 1 and float(r["violation"]) >= max(0.0, cost - eps) - 1e-9
        assert float(r["fall_rate"]) == 0.0 and float(r["cost_std"]) > 0  # two different starts
        assert 30 < float(r["db_a"]) < 120 and float(r["impact_force_top10"]) > 0
        assert float(r["cadence"]) > 0 and 0 < float(r["touchdown_speed"]) < 3 and float(r["cost_db"]) < 0
    assert any(float(r["violation"]) > 0 for r in rows) and any(float(r["violation"]) == 0 for r in rows)


@pytest.mark.slow
@pytest.mark.parametrize("method, epsilon, vx", [("cncp", 0.0, 1.5), ("cncp", 1.0, 1.5), ("saferl", 0.2, 0.5)])
def test_a_cell_matches_direct_single_env_rollouts(runs, evaluated, method, epsilon, vx):
    _, _, rows = evaluated
    row = next(r for r in rows if r["method"] == method and float(r["epsilon"]) == epsilon and float(r["vx"]) == vx)
    episodes = [reference_episode(runs[method], epsilon, vx, k) for k in range(2)]
    assert not any(e[4] for e in episodes)  # full episodes
    costs = np.array([e[0] for e in episodes])
    # the physics is bit-identical per environment and the batched policy matches to float32 rounding
    assert float(row["cost"]) == pytest.approx(costs.mean(), abs=1e-6)
    assert float(row["cost_std"]) == pytest.approx(costs.std(), abs=1e-6)
    assert float(row["violation"]) == pytest.approx(np.maximum(costs - epsilon, 0).mean(), abs=1e-6)
    assert float(row["tracking_error"]) == pytest.approx(np.mean([e[1] for e in episodes]), abs=1e-6)
    assert float(row["speed"]) == pytest.approx(np.mean([e[5] for e in episodes]), abs=1e-5)
    impacts = np.concatenate([e[2] for e in episodes])
    assert float(row["impact_speed_sq"]) == pytest.approx(np.mean(impacts ** 2), rel=1e-6)
    assert float(row["touchdown_speed"]) == pytest.approx(np.mean(impacts), rel=1e-6)
    assert float(row["cadence"]) == pytest.approx(impacts.size / (2 * DURATION), rel=1e-6)
    forces = np.sort(np.concatenate([e[3] for e in episodes]))
    top = forces[-math.ceil(0.1 * forces.size):]
    assert float(row["impact_force_top10"]) == pytest.approx(top.mean(), rel=1e-6)


@pytest.mark.slow
def test_only_the_first_episode_of_each_environment_counts(tmp_path):
    # A real run whose task ends an episode at 0.02 rad of trunk tilt: it "falls" within a few
    # steps, is reset by Go2Env and falls again; only the first episode may count.
    run = train_tiny(tmp_path, "cncp", env=EnvConfig(max_tilt=0.02))
    result = evaluate_runs([run], tmp_path / "out", dataclasses.replace(GRID, epsilons=(0.5,), speeds=(1.0,)),
                           progress=False)
    (row,) = result.rows
    episodes = [reference_episode(run, 0.5, 1.0, k) for k in range(2)]
    assert all(e[4] for e in episodes) and row["fall_rate"] == 1.0
    assert row["cost"] == pytest.approx(np.mean([e[0] for e in episodes]), abs=1e-6)
    impacts = np.concatenate([e[2] for e in episodes])
    assert row["impact_speed_sq"] == pytest.approx(np.mean(impacts ** 2), rel=1e-6)
    assert math.isnan(row["tracking_error"])  # both fell before the settling time
    assert math.isfinite(row["db_a"])


@pytest.mark.slow
def test_epsilon_reaches_the_conditioned_policy(evaluated):
    _, _, rows = evaluated
    costs = {float(r["epsilon"]): float(r["cost"]) for r in rows if r["method"] == "cncp" and float(r["vx"]) == 1.5}
    assert len(set(costs.values())) == len(DEFAULT_EPSILONS)  # each cell ran with its own epsilon


@pytest.mark.slow
def test_report_reads_the_eval_dir(evaluated, tmp_path):
    out, _, _ = evaluated
    text = write_report([out], tmp_path / "report").read_text()
    assert METHODS["cncp"].label in text and METHODS["saferl"].label in text


@pytest.mark.slow
def test_cli_writes_refuses_to_overwrite_and_forces(runs, tmp_path, capsys):
    out = tmp_path / "cli"
    args = ["eval", str(runs["cncp"]), "--out", str(out), "--epsilons", "0.5", *FAST]
    assert main(args) == 0
    with open(out / "eval.csv", newline="") as f:
        (row,) = list(csv.DictReader(f))
    assert row["epsilon"] == "0.5" and row["vx"] == "1.0" and row["db_a"] == ""  # --no-audio
    assert (out / "summary.json").is_file()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "eval.csv exists" in err and "--force" in err
    assert main([*args, "--force"]) == 0


@pytest.mark.slow
def test_terrain_mismatches_warn(runs, tmp_path, capsys):
    _, warnings = plan_runs([runs["cncp"]], GridConfig(terrain="rough", physics_threads=1))
    assert warnings == [f"run {runs['cncp'].name} was trained on flat terrain and is evaluated on rough"]
    rough = train_tiny(tmp_path, "ppo", "rough")
    _, warnings = plan_runs([runs["cncp"], rough], GridConfig(physics_threads=1))
    assert len(warnings) == 1 and "different terrains" in warnings[0] and "ppo-rough: rough" in warnings[0]
    assert main(["eval", str(runs["cncp"]), str(rough), "--out", str(tmp_path / "mixed"), *FAST]) == 0
    assert "quietpaw eval: warning: runs were trained on different terrains" in capsys.readouterr().err
    with open(tmp_path / "mixed" / "eval.csv", newline="") as f:
        assert {(r["method"], r["terrain"], r["epsilon"]) for r in csv.DictReader(f)} == {
            ("cncp", "flat", f"{e}") for e in DEFAULT_EPSILONS} | {("ppo", "rough", "")}


@pytest.mark.slow
def test_a_rough_field_too_small_for_an_episode_is_refused_but_never_held_against_a_flat_run(tmp_path, capsys):
    """A run keeps the rough-ground settings of its day (here the 40 m field, before the field held a
    whole episode); only a run trained on rough ground used them."""
    from quietpaw.sim.terrain import TerrainConfig

    def saved_with_the_old_field(run_dir):
        ckpt = torch.load(run_dir / "last.pt", weights_only=False)
        ckpt["config"]["env"]["rough"]["size_m"] = 40.0
        torch.save(ckpt, run_dir / "last.pt")
        return run_dir

    flat = saved_with_the_old_field(train_tiny(tmp_path, "ppo", "flat"))
    (plan,), _ = plan_runs([flat], GridConfig(terrain="rough", physics_threads=1))
    assert plan.env.terrain == "rough" and plan.env.rough == TerrainConfig()
    rough = saved_with_the_old_field(train_tiny(tmp_path, "ppo", "rough"))
    assert main(["eval", str(rough), "--out", str(tmp_path / "e"), *FAST]) == 2
    assert "rough.size_m = 40 m: too small" in capsys.readouterr().err


@pytest.mark.slow
def test_unknown_method_and_missing_checkpoint_name_the_run(runs, tmp_path):
    odd = tmp_path / "odd"
    shutil.copytree(runs["cncp"], odd)
    ckpt = load_checkpoint(odd / "last.pt")
    ckpt["method"] = ckpt["config"]["method"] = "dance"
    save_checkpoint(odd / "last.pt", ckpt)
    with pytest.raises(ConfigError, match=r"run .*odd.*method = 'dance': expected one of"):
        plan_run(odd, GRID)
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match=r"empty: no last.pt checkpoint; train it first"):
        plan_run(tmp_path / "empty", GRID)
    (odd / "last.pt").unlink()
    with pytest.raises(FileNotFoundError, match=r"no last.pt checkpoint; it holds best.pt: pick that"):
        plan_run(odd, GRID)


@pytest.mark.slow
@pytest.mark.parametrize("extra, message", [
    (["--epsilons", "0.1"], "(method saferl) is not conditioned on epsilon: it is evaluated at its training "
                            "epsilon 0.2 only"),
    (["--epsilons", "1.5"], "epsilons: [1.5] outside [0, 1]"),
    (["--speeds"], "speeds: empty list"),
    (["--speeds", "1", "3"], "speeds = [3.0]: expected speeds within +-2.25 m/s (the training command range)"),
    (["--duration", "0.1"], "settle_s = 0.1 s: expected less than the episode length 0.1 s"),
    (["--episodes", "0"], "episodes = 0: expected a positive integer"),
])
def test_bad_inputs_give_clear_errors(runs, tmp_path, capsys, extra, message):
    out = tmp_path / "bad"
    assert main(["eval", str(runs["saferl"]), "--out", str(out), *FAST, *extra]) == 2
    assert message in capsys.readouterr().err
    assert not (out / "eval.csv").exists()


@pytest.mark.slow
def test_probe_is_a_fixed_evaluation_from_the_same_initial_states(runs):
    from quietpaw.evaluation.probe import ProbeConfig, probe

    cfg = ProbeConfig(epsilons=(0.0, 1.0), speeds=SPEEDS, duration_s=DURATION, settle_s=SETTLE, seed=0,
                      knob_speed=SPEEDS[-1])
    policy = load_policy(runs["cncp"])
    first, again = probe(policy, cfg, physics_threads=1), probe(policy, cfg, physics_threads=1)
    assert first == again  # the same cells and initial states every time
    # each cell is the first episode of a direct rollout from the same initial state
    direct = [reference_episode(runs["cncp"], eps, vx, 0) for eps in (0.0, 1.0) for vx in SPEEDS]
    assert first["probe_tracking_error"] == pytest.approx(np.mean([d[1] for d in direct]), abs=1e-6)
    assert first["probe_cost"] == pytest.approx(np.mean([d[0] for d in direct]), abs=1e-6)
    saferl = probe(load_policy(runs["saferl"]), cfg, physics_threads=1)  # probed at its own epsilon, no knob
    assert saferl["probe_score"] == pytest.approx(
        saferl["probe_tracking_error"] + saferl["probe_violation"] + saferl["probe_fall_rate"])
    assert "probe_knob_db" not in saferl


@pytest.mark.slow
def test_cost_form_measures_a_run_with_another_noise_cost(runs, tmp_path):
    grid = dataclasses.replace(GRID, epsilons=(1.0,), speeds=(1.0,), episodes=1, audio=False)
    own = evaluate_runs([runs["cncp"]], tmp_path / "own", grid, progress=False).rows[0]
    mono = evaluate_runs([runs["cncp"]], tmp_path / "mono", dataclasses.replace(grid, cost_form="monotone"),
                         progress=False).rows[0]
    assert math.isfinite(own["cost_db"]) and math.isnan(mono["cost_db"])  # dB only for the acoustic form
    assert mono["cost"] != own["cost"] and mono["tracking_error"] == own["tracking_error"]  # same rollout
