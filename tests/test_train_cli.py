"""`quietpaw train` beyond its short flags: dotted config overrides, --config, loggers, clips during training."""

import csv
import os
import signal
import subprocess
import sys
import time

import pytest

from quietpaw.cli import build_parser, main
from quietpaw.policy.overrides import FLAGS, apply_overrides
from quietpaw.cli.train import train_config
from quietpaw.config import ConfigError, flatten, load_json, save_json, to_dict
from quietpaw.demo.gl import unavailable_reason
from quietpaw.policy.checkpoint import load_checkpoint
from quietpaw.policy.config import make_train_config
from quietpaw.learn.loggers import check_logger, wandb_mode

from tiny import TRAIN_FLAGS

GL_REASON = unavailable_reason()
SMALL = [*TRAIN_FLAGS, "--iterations", "2", "--checkpoint-every", "100"]  # one checkpoint, at the end
CHANGED = ["--ppo.learning-rate", "5e-4", "--lagrange.kp", "0.5", "--env.cost.delta-l-db", "12",
           "--env.randomization.no-enabled"]
TIMING = ("wall_s", "collect_fps", "update_fps", "fps")  # metrics.csv columns that measure the machine


def rows(run_dir) -> list[dict]:
    with open(run_dir / "metrics.csv", newline="") as f:
        return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(f)]


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    """A 2-iteration CNCP run with overrides, logged to TensorBoard, with a clip at iteration 2 where OpenGL is."""
    run_dir = tmp_path_factory.mktemp("runs") / "first"
    video = ["--video-every", "2"] if GL_REASON is None else []
    assert main(["train", "--method", "cncp", "--run-dir", str(run_dir), *SMALL, *CHANGED, *video]) == 0
    return run_dir


@pytest.mark.slow
def test_every_nested_field_is_a_flag_that_parses_its_own_value():
    cfg = make_train_config("cncp", "rough", preset="paper")
    argv = []
    for name, value in flatten(to_dict(cfg)).items():
        if "." not in name:
            continue  # top-level fields are the command's own flags (--method, --seed, ...)
        flag = "--" + ".".join(part.replace("_", "-") for part in name.split("."))
        if isinstance(value, bool):
            head, _, last = flag.rpartition(".")
            argv.append(flag if value else f"{head}.no-{last}")
        else:
            argv += [str(v) for v in ([flag, *value] if isinstance(value, list) else [flag, value])]
        assert flag in FLAGS
    assert apply_overrides(cfg, argv) == cfg  # every value, written out, reads back as it was
    assert apply_overrides(cfg, ["--env.sim.scene", "full"]).env.sim.scene == "full"


@pytest.mark.slow
def test_help_lists_every_field_with_its_type_and_the_presets_value(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "160")  # no line wrapped inside what is looked for
    for argv, actor in ((["train", "--help"], "256 128 64"), (["train", "--preset", "paper", "--help"], "512 256 128")):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        out = capsys.readouterr().out
        assert exit_.value.code == 0 and "--checkpoint-every N" in out and "--video-every N" in out  # the flags
        assert "--ppo.learning-rate FLOAT" in out and "initial Adam step size (default: 0.001)" in out
        assert "--env.cost.delta-l-db FLOAT" in out and "--env.randomization.no-enabled" in out
        assert f"hidden layer widths of the actor MLP (default: {actor})" in out


@pytest.mark.slow
def test_help_into_a_closed_pipe_ends_quietly_with_the_sigpipe_status():
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader has gone before the first line (`quietpaw train --help | head -0`)
    proc = subprocess.run([sys.executable, "-c", "import sys; from quietpaw.cli import main; sys.exit(main())",
                           "train", "--help"], stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=120)
    os.close(write_end)
    assert proc.returncode == 141 and proc.stderr == ""


@pytest.mark.slow
def test_an_override_changes_the_field_and_the_saved_config(first):
    saved = load_json(first / "config.json")
    assert saved["ppo"]["learning_rate"] == 5e-4 and saved["lagrange"]["kp"] == 0.5
    assert saved["env"]["cost"]["delta_l_db"] == 12 and saved["env"]["randomization"]["enabled"] is False
    assert saved["network"]["actor_hidden"] == [32, 16] and saved["env"]["rewards"]["sigma_neg"] == 0.05  # preset kept
    assert saved["ppo"]["learning_rate"] != to_dict(make_train_config("cncp"))["ppo"]["learning_rate"]


@pytest.mark.slow
def test_the_resolved_config_is_printed_and_no_opengl_means_no_clips_said_once(tmp_path, capsys, monkeypatch):
    import quietpaw.demo.gl

    monkeypatch.setattr(quietpaw.demo.gl, "unavailable_reason", lambda: "no OpenGL backend: (as if)")
    run_dir = tmp_path / "printed"
    argv = ["train", "--method", "ppo", "--run-dir", str(run_dir), *SMALL, "--iterations", "1",
            "--lagrange.kp", "0.25", "--logger", "none", "--video-every", "1"]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    line = out.splitlines()[0]
    assert line.startswith(f"{run_dir}: method=\"ppo\" seed=0 num_envs=8 iterations=1")
    assert "lagrange.kp=0.25" in line and "env.rewards.sigma_neg=0.05" in line and "ppo.clip" not in line
    assert err.strip() == "no videos: no OpenGL backend: (as if)" and not (run_dir / "videos").exists()
    assert not list(run_dir.rglob("events.out.tfevents*")) and not (run_dir / "tensorboard").exists()  # --logger none


@pytest.mark.slow
@pytest.mark.parametrize("signum, ignored_at_start", [(signal.SIGTERM, False), (signal.SIGINT, True)])
def test_a_signal_stops_the_run_after_checkpointing_the_iteration_in_progress(signum, ignored_at_start, tmp_path):
    run_dir = tmp_path / "stopped"
    argv = ["train", "--method", "ppo", "--run-dir", str(run_dir), *SMALL, "--iterations", "1000",
            "--checkpoint-every", "1000", "--logger", "none"]
    # a shell's background job starts with SIGINT ignored; training listens to it all the same
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from quietpaw.cli import main; sys.exit(main())",
                             *argv], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=(lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if ignored_at_start
                            else None)
    deadline = time.monotonic() + 300
    while not ((run_dir / "metrics.csv").exists() and len(rows(run_dir)) >= 2) and time.monotonic() < deadline:
        time.sleep(0.2)
    try:
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()  # no-op once it has exited; ends it if the signal was not honoured
    done = len(rows(run_dir))
    assert proc.returncode == 128 + signum, err
    assert f"stopped by {signal.Signals(signum).name} at iteration {done}" in err and "Traceback" not in err
    assert 2 <= done < 1000 and load_checkpoint(run_dir / "last.pt")["iteration"] == done  # nothing done is lost


@pytest.mark.slow
def test_a_saved_config_reproduces_the_run(first, tmp_path):
    again = tmp_path / "again"
    assert main(["train", "--config", str(first / "config.json"), "--run-dir", str(again), "--no-progress",
                 "--logger", "none"]) == 0
    assert load_json(again / "config.json") == load_json(first / "config.json")
    assert rows(again) == rows(first) and len(rows(first)) == 2
    assert not list(again.rglob("events.out.tfevents*"))


@pytest.mark.slow
def test_resume_needs_only_the_run_directory(first, tmp_path):
    """--resume --run-dir continues the saved config; the method and the overrides come from config.json."""
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(first, copy)
    assert main(["train", "--resume", "--run-dir", str(copy), "--iterations", "3", "--no-progress",
                 "--logger", "none"]) == 0
    assert [int(r["iteration"]) for r in rows(copy)] == [1, 2, 3] and rows(copy)[:2] == rows(first)
    assert load_json(copy / "config.json")["lagrange"] == load_json(first / "config.json")["lagrange"]


def test_a_config_saved_before_fall_cost_moved_starts_a_run_with_flags_and_overrides_on_top(tmp_path):
    old = to_dict(make_train_config("cncp", num_envs=64))
    old["lagrange"]["fall_cost"] = old["ppo"].pop("fall_cost") / 4  # as runs saved it before it moved to ppo
    save_json(tmp_path / "config.json", old)
    args, extra = build_parser().parse_known_args(["train", "--config", str(tmp_path / "config.json"), "--seed", "3",
                                                   "--terrain", "rough", "--ppo.clip", "0.1"])
    args.overrides = extra
    cfg = train_config(args)
    assert cfg.ppo.fall_cost == old["lagrange"]["fall_cost"] != make_train_config("cncp").ppo.fall_cost
    assert (cfg.seed, cfg.terrain, cfg.ppo.clip, cfg.num_envs) == (3, "rough", 0.1, 64)


@pytest.mark.parametrize("argv, fragments", [
    (["--method", "cncp", "--ppo.learning-rat", "3e-4"], ["unknown option --ppo.learning-rat",
                                                          "did you mean --ppo.learning-rate?"]),
    (["--method", "cncp", "--env.cost.delta-l", "12"], ["did you mean --env.cost.delta-l-db?"]),
    (["--method", "cncp", "--checkpoint-interval", "5"], ["did you mean --checkpoint-every?"]),
    (["--method", "cncp", "--lagrange.kp", "abc"], ["--lagrange.kp", "'abc'", "expected FLOAT"]),
    (["--method", "cncp", "--ppo.schedule", "cosine"], ["--ppo.schedule 'cosine'", "['adaptive', 'fixed']"]),
    (["--method", "cncp", "--lagrange.kp", "-1"], ["lagrange.kp = -1.0: expected a number >= 0"]),
    (["--method", "cncp", "--env.randomization.enabled", "no"], ["unexpected value(s) no", "--x.no-y"]),
    (["--method", "cncp", "--resume", "--ppo.clip", "0.1"], ["--resume", "--ppo.clip would change it"]),
    (["--method", "cncp", "--config", "nowhere.json"], ["--config nowhere.json: No such file or directory"]),
    (["--config", "x.json", "--preset", "paper"], ["--config and --preset exclude each other"]),
    (["--seed", "1"], ["required: --method"]),
])
def test_a_wrong_field_name_or_value_is_one_line_naming_it(argv, fragments, tmp_path, capsys):
    assert main(["train", *argv, "--run-dir", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("quietpaw train: error: ") and "Traceback" not in err, err
    for fragment in fragments:
        assert fragment in err
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_tensorboard_gets_the_scalars_and_the_config(first):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(first / "tensorboard"))
    events.Reload()
    assert [e.step for e in events.Scalars("train/reward_per_step")] == [1, 2]
    assert [e.step for e in events.Scalars("probe/score")] == [2]
    assert "config/text_summary" in events.Tags()["tensors"]


@pytest.mark.slow
@pytest.mark.skipif(GL_REASON is not None, reason=f"cannot render offscreen here: {GL_REASON}")
def test_a_clip_appears_at_the_requested_iteration(first):
    import imageio.v2 as imageio
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    clips = sorted(p.name for p in (first / "videos").iterdir())
    assert clips == ["iter_000002.mp4"]
    reader = imageio.get_reader(first / "videos" / clips[0])
    assert reader.count_frames() == 2 * 25 and reader.get_data(0).shape == (180, 320, 3)  # eps 1 then 0, 2 s each
    events = EventAccumulator(str(first / "tensorboard"))
    events.Reload()
    gifs = events.Images("video/policy")
    assert [g.step for g in gifs] == [2] and gifs[0].encoded_image_string.startswith(b"GIF8")


def test_the_wandb_mode_is_offline_unless_a_server_is_configured(tmp_path):
    none = str(tmp_path / "no-netrc")
    assert wandb_mode({}, none) == "offline"
    assert wandb_mode({"WANDB_MODE": "disabled"}, none) == "disabled"
    assert wandb_mode({"WANDB_API_KEY": "k"}, none) == "online"
    netrc = tmp_path / "netrc"
    netrc.write_text("machine wandb.example.org\n  login user\n  password key\n")
    assert wandb_mode({}, str(netrc)) == "offline"  # a login for another server
    assert wandb_mode({"WANDB_BASE_URL": "https://wandb.example.org"}, str(netrc)) == "online"


def test_wandb_asked_for_without_it_installed_is_one_line(tmp_path, capsys, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "wandb" else real(name, *a))
    with pytest.raises(ConfigError, match=r"pip install 'quietpaw\[wandb\]'"):
        check_logger("wandb")
    assert main(["train", "--method", "cncp", "--run-dir", str(tmp_path / "run"), "--logger", "wandb"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "wandb package is not installed" in err and not (tmp_path / "run").exists()


def test_wandb_logs_offline_into_the_run_directory(tmp_path, monkeypatch):
    pytest.importorskip("wandb", reason="wandb is not installed (pip install 'quietpaw[wandb]')")
    monkeypatch.delenv("WANDB_MODE", raising=False)
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    run_dir = tmp_path / "wb"
    assert main(["train", "--method", "ppo", "--run-dir", str(run_dir), *SMALL, "--iterations", "1",
                 "--logger", "wandb"]) == 0
    assert list((run_dir / "wandb").glob("offline-run-*")) and not (run_dir / "tensorboard").exists()
