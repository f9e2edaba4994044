"""Run directories stay true (docs/reliability.md, third round): every refusal of `quietpaw train` comes
before any file changes, a policy directory is never taken for a run, a damaged metrics.csv is rebuilt
from the checkpoint, a hand-edited config.json is named, and a fine-tuning run into its own source keeps
the source's rows."""

import csv
import json
import shutil
from pathlib import Path

import pytest

from quietpaw.cli import main
from quietpaw.policy.checkpoint import load_checkpoint
from quietpaw.policy.config import make_train_config
from quietpaw.learn.runner import COLUMNS, Runner

from tiny import ONE_THREAD as SMALL, train_kwargs

SHIPPED = Path(__file__).resolve().parent.parent / "policies" / "conc-flat"


@pytest.fixture(scope="module")
def run2(tmp_path_factory):
    """A 2-iteration PPO run, checkpoint every iteration."""
    run_dir = tmp_path_factory.mktemp("runs") / "ppo"
    cfg = make_train_config("ppo", iterations=2, **train_kwargs(checkpoint_interval=1))
    Runner.create(cfg, run_dir).learn(progress=False)
    return run_dir


def snapshot(directory: Path) -> dict[str, bytes]:
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*"))
            if p.is_file() and p.name != ".lock"}


def refused(capsys, argv, *fragments) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err, err
    for fragment in fragments:
        assert fragment in err, err
    return err


@pytest.mark.parametrize("extra", [["--resume", "--seed", "5"], ["--resume"], ["--force", "--iterations", "1"]])
def test_a_policy_directory_is_never_taken_for_a_run(tmp_path, capsys, extra):
    policy = tmp_path / "conc-flat"
    shutil.copytree(SHIPPED, policy)
    before = snapshot(policy)
    refused(capsys, ["train", "--method", "conc", "--run-dir", str(policy), *extra, *SMALL], "holds a policy",
            "policy.pt")
    assert snapshot(policy) == before


@pytest.mark.slow
def test_a_resume_refused_for_its_options_leaves_an_unstarted_run_as_it_was(run2, tmp_path, capsys):
    unstarted = tmp_path / "unstarted"
    unstarted.mkdir()
    shutil.copy(run2 / "config.json", unstarted)
    shutil.copy(run2 / "metrics.csv", unstarted)
    before = snapshot(unstarted)
    refused(capsys, ["train", "--method", "ppo", "--run-dir", str(unstarted), "--resume", "--seed", "5", *SMALL],
            "options differ", "seed 5")
    assert snapshot(unstarted) == before


@pytest.mark.slow
def test_the_memory_check_of_a_restart_comes_before_its_files_change(run2, tmp_path, capsys):
    unstarted = tmp_path / "unstarted"
    unstarted.mkdir()
    config = json.loads((run2 / "config.json").read_text())
    (unstarted / "config.json").write_text(json.dumps({**config, "num_envs": 1_000_000_000}))
    shutil.copy(run2 / "metrics.csv", unstarted)
    before = snapshot(unstarted)
    refused(capsys, ["train", "--run-dir", str(unstarted), "--resume"], "num_envs = 1000000000", "memory")
    assert snapshot(unstarted) == before


@pytest.mark.slow
def test_force_with_an_impossible_probe_keeps_the_old_run(run2, tmp_path, capsys):
    kept = tmp_path / "kept"
    shutil.copytree(run2, kept)
    before = snapshot(kept)
    refused(capsys, ["train", "--method", "ppo", "--run-dir", str(kept), "--force", "--iterations", "1",
                     "--probe.duration-s", "1e9", "--num-envs", "8", *SMALL], "probe.duration_s")
    assert snapshot(kept) == before


def test_force_never_deletes_a_directory_that_is_not_a_run(tmp_path, capsys):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "metrics.csv").write_text("someone else's numbers\n")
    (foreign / "config.json").write_text('{"not": "a training config"}')
    before = snapshot(foreign)
    refused(capsys, ["train", "--method", "ppo", "--run-dir", str(foreign), "--force", "--iterations", "1", *SMALL],
            "not a run of quietpaw train")
    assert snapshot(foreign) == before


def iterations(run_dir: Path) -> list[dict]:
    with open(run_dir / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == list(COLUMNS)
    return rows


@pytest.mark.slow
def test_a_metrics_csv_cut_in_a_row_is_rebuilt_from_the_checkpoint_without_a_gap(run2, tmp_path, capsys):
    run_dir = tmp_path / "cut"
    shutil.copytree(run2, run_dir)
    lines = (run_dir / "metrics.csv").read_text().splitlines(keepends=True)
    (run_dir / "metrics.csv").write_text("".join(lines[:2]) + lines[2][: len(lines[2]) // 2])  # row 2 cut
    assert main(["train", "--run-dir", str(run_dir), "--resume", "--iterations", "3", *SMALL]) == 0
    assert "iteration(s) 2 were damaged or missing" in capsys.readouterr().err
    rows = iterations(run_dir)
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    wall = load_checkpoint(run2 / "last.pt")["wall_s"]
    assert int(rows[1]["env_steps"]) == 2 * 8 * 24 and float(rows[1]["wall_s"]) == pytest.approx(wall, rel=1e-5)
    assert rows[1]["reward_per_step"] == "nan" and rows[0]["reward_per_step"] != "nan"


@pytest.mark.slow
def test_a_hand_edited_config_json_is_named_on_resume_and_never_overwritten(run2, tmp_path, capsys):
    run_dir = tmp_path / "edited"
    shutil.copytree(run2, run_dir)
    config = json.loads((run_dir / "config.json").read_text())
    config["ppo"]["clip"] = 0.1
    edited = json.dumps(config)
    (run_dir / "config.json").write_text(edited)
    refused(capsys, ["train", "--run-dir", str(run_dir), "--resume", "--iterations", "3"],
            f"{run_dir / 'config.json'} was edited", "ppo.clip (0.1 in the file, 0.2 in last.pt)")
    assert (run_dir / "config.json").read_text() == edited
    config["ppo"]["clip"] = 0.2
    config["iterations"] = 7  # what an earlier --resume --iterations 7 wrote before its first checkpoint
    (run_dir / "config.json").write_text(json.dumps(config))
    runner = Runner.resume(run_dir, iterations=3)
    runner.close()


@pytest.mark.slow
def test_init_from_the_runs_own_checkpoint_with_force_keeps_its_rows(run2, tmp_path):
    run_dir = tmp_path / "again"
    shutil.copytree(run2, run_dir)
    before = iterations(run_dir)
    assert main(["train", "--run-dir", str(run_dir), "--init-from", str(run_dir / "last.pt"), "--force",
                 "--iterations", "3", *SMALL]) == 0
    rows = iterations(run_dir)
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3] and rows[:2] == before
