"""Sim-to-sim: the exported ONNX on the full Go2 model with PD torques in the loop, schedules, CSV, CLI."""

import csv
import math
import os
from pathlib import Path

import numpy as np
import pytest

from quietpaw.cli import main
from quietpaw.config import ConfigError
from quietpaw.deploy.contract import ContractError, load_exported
from quietpaw.deploy.sim2sim import CSV_COLUMNS, Sim2Sim, Sim2SimConfig, parse_schedule, run_sim2sim, transfer_table
from quietpaw.robots import go2

GO2_WEIGHT = 15.21 * 9.81  # N
REPO = Path(__file__).resolve().parents[1]
TRAINED = Path(os.environ.get("QUIETPAW_TRAINED_POLICY", REPO / "policies" / "cncp-flat"))
WIDE_KNOB = REPO / "policies" / "conc-flat"  # a shipped policy whose knobs at 0.5 and 1.5 m/s overlap


def test_parse_schedule_accepts_increasing_events_and_names_bad_ones():
    assert parse_schedule("0:1.0, 10:0.0,12.5:0.25") == ((0.0, 1.0), (10.0, 0.0), (12.5, 0.25))
    for text, message in (("0:1,x", "'x' is not TIME:VALUE"), ("0:1,5", "'5' is not TIME:VALUE"),
                          ("5:1,2:0", "times must increase"), ("-1:0.5", "time >= 0"), ("0:nan", "finite")):
        with pytest.raises(ConfigError, match=message):
            parse_schedule(text, "--epsilon-schedule")


@pytest.mark.slow
def test_actuators_are_torque_motors_with_the_motor_limits(standing_policy):
    sim = Sim2Sim(load_exported(standing_policy), Sim2SimConfig(duration_s=1.0, settle_s=0.5))
    m = sim.model
    assert sim.decimation == 10 and m.opt.timestep == pytest.approx(0.002)
    np.testing.assert_array_equal(m.actuator_gainprm[:, 0], 1.0)
    np.testing.assert_array_equal(m.actuator_biasprm[:, :3], 0.0)
    limits = go2.torque_limits()
    np.testing.assert_allclose(m.actuator_ctrlrange[sim.act, 1], limits)


@pytest.mark.slow
def test_full_model_stands_on_pd_torques_and_logs_forces_cost_and_schedule(standing_policy, tmp_path):
    cfg = Sim2SimConfig(duration_s=3.0, settle_s=1.5, vx=1.0, epsilon_schedule=parse_schedule("0:1.0,2:0.0"))
    result = run_sim2sim(load_exported(standing_policy), cfg)
    result.write_csv(tmp_path / "log.csv")
    with open(tmp_path / "log.csv") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == CSV_COLUMNS and len(rows) == 150
    assert not result.fell
    late = [r for r in rows if float(r["t"]) > 1.5]
    height = np.mean([float(r["base_height"]) for r in late])
    assert 0.25 < height < 0.29  # documented: 0.27 m on scene.xml
    support = np.mean([sum(float(r[f"force_{f}"]) for f in go2.FEET) for r in late])
    assert abs(support - GO2_WEIGHT) < 0.2 * GO2_WEIGHT
    # standing still is silent (SPEC Sec. 2, 5): no touchdowns after it settled, the mic reads the background
    s = result.summary
    assert s["cost"] == 0.0 and s["cadence"] == 0.0 and s["db_a"] == pytest.approx(30.0, abs=0.5)
    assert s["peak_force"] > 0.5 * GO2_WEIGHT  # the drop onto its feet at the start
    assert result.summary["tracking_error"] == pytest.approx(1.0, abs=0.1)  # commanded 1 m/s, stands
    eps = {round(float(r["t"]), 2): float(r["epsilon"]) for r in rows}
    assert eps[2.0] == 1.0 and eps[2.02] == 0.0 and eps[3.0] == 0.0


@pytest.mark.slow
def test_transfer_table_covers_both_models_and_three_epsilons(standing_policy):
    rows = transfer_table(load_exported(standing_policy), duration_s=1.0, settle_s=0.5)
    assert [(r["model"].split(",")[0], r["epsilon"]) for r in rows] == [
        (f"{scene}.xml", e) for scene in ("scene_mjx", "scene") for e in (0.0, 0.5, 1.0)]
    assert all(0 <= r["cost"] < 1 and math.isfinite(r["db_a"]) and not r["fell"] for r in rows)


@pytest.mark.slow
def test_bad_inputs_are_refused_before_simulating(standing_policy):
    policy = load_exported(standing_policy)
    with pytest.raises(ContractError, match=r"epsilon = 1.5: expected a number in the policy's range \[0.0, 1.0\]"):
        Sim2Sim(policy, Sim2SimConfig(epsilon=1.5))
    with pytest.raises(ContractError, match="epsilon = -0.5"):
        Sim2Sim(policy, Sim2SimConfig(epsilon_schedule=((0.0, 0.5), (1.0, -0.5))))
    with pytest.raises(ConfigError, match="whole multiple"):
        Sim2Sim(policy, Sim2SimConfig(physics_dt=0.003))


@pytest.mark.slow
def test_cli_sim2sim_writes_the_csv(standing_policy, tmp_path, capsys):
    out = tmp_path / "run.csv"
    args = ["sim2sim", str(standing_policy), "--duration", "1", "--settle", "0.5", "--vx", "0.5", "--csv", str(out)]
    assert main(args) == 0
    assert out.is_file() and "tracking error" in capsys.readouterr().out
    assert main(["sim2sim", str(standing_policy), "--epsilon-schedule", "0:2.0", "--csv", str(out)]) == 2
    assert "epsilon = 2.0" in capsys.readouterr().err


@pytest.mark.slow
def test_governor_on_a_silent_robot_opens_epsilon_and_logs_the_level(standing_policy, tmp_path, capsys):
    from quietpaw.deploy.governor import GovernorConfig

    cfg = Sim2SimConfig(duration_s=5.0, settle_s=0.5, db_window_s=0.5, governor=GovernorConfig(60.0))
    result = Sim2Sim(load_exported(standing_policy), cfg).run()
    log = result.columns()
    heard = log["t"] >= 1.0  # settle + one window
    assert np.isnan(log["level_db"][~heard]).all() and (log["level_db"][heard] == -np.inf).all()  # standing is silent
    assert (log["target_db"] == 60.0).all() and log["epsilon"][-1] == 1.0  # as quiet as can be: epsilon fully open
    assert np.diff(log["epsilon"]).max() <= 1.0 * 0.02 + 1e-9  # rate limited
    assert not result.fell and not result.governor_events
    out = tmp_path / "g.csv"
    assert main(["sim2sim", str(standing_policy), "--duration", "2", "--settle", "0.5", "--db-target", "60",
                 "--csv", str(out), "--plot", str(tmp_path / "g.png")]) == 0
    assert (tmp_path / "g.png").stat().st_size > 0
    for bad, message in ((["--db-target", "60", "--epsilon", "0.5"], "sets epsilon itself"),
                         (["--allow-slowdown"], "--allow-slowdown needs --db-target"),
                         (["--db-target", "60", "--floor-calibration", str(tmp_path / "none.json")], "does not exist"),
                         (["--db-target", "60", "--surface", "ice"], "'ice' is not one of")):
        assert main(["sim2sim", str(standing_policy), "--csv", str(out), *bad]) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1


def test_calibrate_surface_names_a_bad_measure_time_before_any_run(tmp_path, capsys):
    """--measure sets each point's run length; a bad value is named as itself, not as a run-length clash."""
    out = tmp_path / "floor.json"
    assert main(["calibrate-surface", str(tmp_path / "no-policy"), "--out", str(out), "--measure", "-1"]) == 2
    err = capsys.readouterr().err
    assert err == "quietpaw calibrate-surface: error: measure_s = -1.0: expected at least 1 s per grid point\n"
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.skipif(not (TRAINED / "policy.onnx").is_file(),
                    reason=f"no trained exported policy at {TRAINED} (set QUIETPAW_TRAINED_POLICY)")
def test_calibrate_surface_then_govern_a_trained_policy(tmp_path, capsys):
    import json

    from quietpaw.deploy.level_model import LevelModel

    floor = tmp_path / "rubber.json"
    assert main(["calibrate-surface", str(TRAINED), "--surface", "rubber", "--out", str(floor), "--epsilons", "0", "1",
                 "--speeds", "0.5", "1.0", "--measure", "1", "--settle", "1", "--db-window", "0.5"]) == 0
    model = LevelModel.load(floor)
    assert model.surface == "rubber" and len(model.samples) == 4
    assert all(model.eps_slope(v) > 0 for v in (0.5, 1.0)) and model.level(0, 1.0) > model.level(0, 0.5)
    target = model.level(0.0, 1.0) - 6.0  # below epsilon 0 at 1 m/s
    args = ["sim2sim", str(TRAINED), "--surface", "rubber", "--duration", "5", "--settle", "1", "--db-window", "0.5",
            "--db-target", f"{target:.2f}", "--floor-calibration", str(floor), "--csv", str(tmp_path / "u.csv")]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "unreachable" in out and "--allow-slowdown" in out
    with open(tmp_path / "u.csv") as f:
        rows = [r for r in csv.DictReader(f) if float(r["t"]) > 2.5]
    assert all(float(r["epsilon"]) == 0.0 and float(r["vx_cmd"]) == 1.0 for r in rows)  # held at 0, no slowdown
    assert float(rows[-1]["unreachable"]) == 1.0
    assert main([*args, "--allow-slowdown", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert not summary["fell"] and summary["vx"] < 0.9  # slowed down instead


@pytest.mark.slow
@pytest.mark.skipif(not (WIDE_KNOB / "policy.onnx").is_file(), reason=f"no exported policy at {WIDE_KNOB}")
def test_governor_holds_one_target_through_a_speed_step_without_slowing_down(tmp_path):
    """A target inside both the 0.5 and the 1.5 m/s knob: epsilon falls when the speed rises, the level
    stays at the target in both segments, and the operator's speed is never lowered."""
    from quietpaw.deploy.governor import GovernorConfig
    from quietpaw.deploy.surface_sweep import SweepConfig, calibrate_surface

    policy = load_exported(WIDE_KNOB)
    base = Sim2SimConfig(duration_s=6.0, settle_s=1.0, db_window_s=2.0, surface="hard")
    floor = calibrate_surface(policy, SweepConfig(base=base, epsilons=(0.0, 1.0), speeds=(0.5, 1.5), measure_s=3.0))
    low, high = floor.level(0, 1.5), floor.level(1, 0.5)
    assert low + 1.0 < high  # the knobs overlap
    target = (low + high) / 2
    cfg = Sim2SimConfig(duration_s=20.0, settle_s=1.0, db_window_s=2.0, surface="hard",
                        vx_schedule=parse_schedule("0:0.5,10:1.5"), governor=GovernorConfig(target),
                        floor_calibration=floor)
    result = Sim2Sim(policy, cfg).run()
    log = result.columns()
    assert not result.fell and not result.governor_events and not log["unreachable"].any()
    assert np.all(log["vx_cmd"] == log["vx_request"])  # no slowdown
    slow, fast = (log["t"] > 5) & (log["t"] <= 10), log["t"] > 15
    for part in (slow, fast):
        assert abs(np.mean(log["level_db"][part]) - target) < 1.0
    assert np.mean(log["epsilon"][slow]) > np.mean(log["epsilon"][fast]) + 0.3
