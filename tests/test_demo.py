"""`quietpaw demo` and `quietpaw play`: valid demo outputs, a consistent noise meter, rendered frames, live keys."""

import dataclasses
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
import torch

from quietpaw.cli import main
from quietpaw.config import ConfigError
from quietpaw.demo import SHIPPED_POLICY
from quietpaw.demo import play as P
from quietpaw.demo.clip import ClipConfig, record_clips, trailing_mean
from quietpaw.demo.gl import unavailable_reason
from quietpaw.demo.policies import checkpoint_path, load_conditioned, load_play_policy
from quietpaw.demo.render import RenderConfig
from quietpaw.demo.results import TABLE_COLUMNS
from quietpaw.demo.runner import DemoConfig, run_demo
from quietpaw.demo.verify import verify_demo_output, video_frames
from quietpaw.demo.video_file import video_format, write_video
from quietpaw.task import commands as C

from tiny import train_tiny

SMALL_FRAMES = RenderConfig(width=160, height=96)
GL_REASON = unavailable_reason()
needs_gl = pytest.mark.skipif(GL_REASON is not None, reason=f"cannot render offscreen here: {GL_REASON}")


@pytest.fixture(scope="module")
def cncp(tmp_path_factory):
    return train_tiny(tmp_path_factory.mktemp("runs"), "cncp", name="cncp")


@pytest.fixture(scope="module")
def clips(cncp):
    policy = load_conditioned(cncp)
    cfg = ClipConfig(seconds=0.4, frame_every=2, window_s=0.1)
    return record_clips(policy, policy.config.env, (1.0, 0.0), 1.0, cfg), cfg


# ---------------------------------------------------------------- the demo


@pytest.mark.slow
def test_run_demo_writes_valid_outputs(cncp, tmp_path):
    cfg = DemoConfig(epsilons=(0.0, 1.0), speeds=(0.5, 1.5), episodes=1, duration_s=1.0, settle_s=0.4,
                     physics_threads=1, video=True, clip=ClipConfig(seconds=0.4),
                     render=SMALL_FRAMES)
    said = []
    result = run_demo(cncp, tmp_path, cfg, progress=False, echo=said.append)

    for name in ("pareto.png", "epsilon_curves.png"):
        image = matplotlib.image.imread(tmp_path / name)
        assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100 and np.ptp(image) > 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    cells = {(c["epsilon"], c["vx"]): c for c in summary["cells"]}
    assert sorted(cells) == [(0.0, 0.5), (0.0, 1.5), (1.0, 0.5), (1.0, 1.5)] and len(summary["cells"]) == 4
    for (_eps, vx), c in cells.items():
        assert 0.0 < c["cost"] < 1.0 and c["episodes"] == 1 and c["falls"] in (0, 1)
        # A policy trained for one iteration stands still: its tracking error is about the command,
        # which also checks that each cell's numbers landed in that cell.
        assert c["tracking_error"] == pytest.approx(vx, abs=0.3)
        assert 30.0 <= c["db_a"] < 120.0 and c["cadence"] >= 0

    lines = (tmp_path / "table.md").read_text().splitlines()
    assert [h.strip() for h in lines[0].strip("|").split("|")] == list(TABLE_COLUMNS)
    assert len(lines) == 2 + 4 and said[0] == result.table == "\n".join(lines)
    assert set(result.quieter) == {0.5, 1.5} and "quieter" in said[1]

    if GL_REASON is None:
        frames = 2 * (20 // 2)  # two clips of 0.4 s at 50 Hz, every 2nd step
        assert result.video is not None and result.video_note is None and result.video.stat().st_size > 0
        assert video_frames(result.video) == frames
    else:
        assert result.video is None and "OpenGL" in result.video_note and "libegl1" in result.video_note
    assert summary["video_note"] == result.video_note
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary files left

    # what a new user's check of the folder finds: nothing, except a quiet-enough verdict it does not have
    assert verify_demo_output(tmp_path, require_quieter=False) == []
    assert bool(verify_demo_output(tmp_path)) == (not all(result.quieter.values()))
    (tmp_path / "pareto.png").write_bytes(b"not a png")
    (tmp_path / "table.md").write_text("| epsilon | cost |\n")
    problems = verify_demo_output(tmp_path, require_quieter=False)
    assert len(problems) == 2 and "pareto.png does not decode" in problems[0] and "table.md" in problems[1]


@pytest.mark.slow
def test_demo_cli_prints_the_table(cncp, tmp_path, capsys):
    rc = main(["demo", "--policy", str(cncp), "--out", str(tmp_path), "--epsilons", "0", "1", "--speeds", "1",
               "--episodes", "1", "--duration", "2.2", "--no-video", "--no-progress", "--torch-threads", "1",
               "--physics-threads", "1"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "| epsilon | vx (m/s) | normalized cost |" in out and "no video: video off" in out
    assert "table.md" in out and (tmp_path / "summary.json").is_file()


@pytest.mark.slow
def test_demo_errors_name_the_problem(cncp, tmp_path, capsys):
    missing = tmp_path / "no-such-policy"
    assert main(["demo", "--policy", str(missing), "--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "quietpaw train --method cncp" in err
    with pytest.raises(ConfigError, match="settle_s"):
        DemoConfig(duration_s=1.0, settle_s=2.0)
    with pytest.raises(ConfigError, match="outside"):
        DemoConfig(epsilons=(0.0, 1.5))
    with pytest.raises(ConfigError, match="at least two"):
        DemoConfig(epsilons=(0.5,))
    ppo = train_tiny(tmp_path, "ppo", name="ppo")
    with pytest.raises(ConfigError, match="without an epsilon input"):
        load_conditioned(ppo)


@pytest.mark.slow
def test_checkpoint_path_resolution(cncp, tmp_path):
    assert checkpoint_path(cncp) == cncp / "last.pt"
    assert checkpoint_path(cncp / "best.pt") == cncp / "best.pt"
    shipped = tmp_path / "cncp-flat"
    shipped.mkdir()
    (shipped / "policy.pt").write_bytes((cncp / "best.pt").read_bytes())
    (shipped / "last.pt").write_bytes(b"not this one")
    assert checkpoint_path(shipped) == shipped / "policy.pt"
    assert load_conditioned(shipped).path == shipped / "policy.pt"
    with pytest.raises(FileNotFoundError, match="neither policy.pt"):
        checkpoint_path(tmp_path)


SHIPPED = Path(__file__).resolve().parents[1] / SHIPPED_POLICY


@pytest.mark.slow
@pytest.mark.skipif(not SHIPPED.is_dir(), reason=f"no shipped policy at {SHIPPED_POLICY} yet")
def test_shipped_policy_is_quieter_at_epsilon_0(tmp_path):
    cfg = DemoConfig(epsilons=(0.0, 1.0), episodes=1, duration_s=6.0, physics_threads=1, video=False)
    result = run_demo(SHIPPED, tmp_path, cfg, progress=False, echo=lambda text: None)
    assert result.quieter and all(result.quieter.values()), result.table
    assert verify_demo_output(tmp_path) == []


# ---------------------------------------------------------------- clips and the noise meter


@pytest.mark.slow
def test_clips_hold_frames_and_a_consistent_meter(clips):
    recording, cfg = clips
    assert [c.epsilon for c in recording.clips] == [1.0, 0.0]
    for clip in recording.clips:
        assert clip.num_frames == 10 and clip.fps == pytest.approx(25.0)
        assert np.allclose(clip.time_s, np.arange(1, 11) * 0.04)
        assert clip.qpos.shape == (10, recording.model.nq) and np.isfinite(clip.qpos).all()
        # it lands on its feet after the first steps in the air: the meter moves, and stays in [0, 1]
        assert ((clip.cost >= 0) & (clip.cost <= 1)).all() and clip.cost.max() > 0
        finite = np.isfinite(clip.level_db)
        # the mic reads the 30 dB background where nothing lands, louder around the landing
        assert finite.all() and ((clip.level_db >= 30) & (clip.level_db < 130)).all() and clip.level_db.max() > 50


def test_trailing_mean():
    values = np.arange(10.0)
    ends = np.array([1, 3, 10])
    assert np.allclose(trailing_mean(values, ends, 4), [0.0, 1.0, 7.5])


# ---------------------------------------------------------------- frames and video files


@pytest.mark.slow
@needs_gl
def test_renders_frames_with_overlay(clips):
    from quietpaw.demo.render import ClipRenderer, draw_overlay, heading_deg

    recording, _ = clips
    clip = recording.clips[0]
    with ClipRenderer(recording.model, SMALL_FRAMES) as renderer:
        azimuth = heading_deg(clip.qpos[0]) + 90.0
        raw = [renderer.render(clip.qpos[f], azimuth) for f in (0, 4, 9)]
        drawn = list(renderer.clip_frames(clip))[:3]
    for image in raw + drawn:
        assert image.shape == (96, 160, 3) and image.dtype == np.uint8
        assert image.std() > 5  # not a constant (blank) image
    # the overlay changes the picture, and frames at different times differ
    assert np.abs(draw_overlay(raw[0], clip, 0, (50.0, 100.0)).astype(int) - raw[0]).mean() > 1
    assert np.abs(drawn[0].astype(int) - drawn[2]).mean() > 0.1


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["mp4", "gif"])
def test_write_video_round_trip(tmp_path, fmt):
    if fmt == "mp4" and video_format() != "mp4":
        pytest.skip("imageio-ffmpeg is not installed")
    frames = [np.full((64, 96, 3), 20 * i, dtype=np.uint8) for i in range(12)]
    path = write_video(iter(frames), tmp_path / "clip", fps=25, fmt=fmt)
    assert path == tmp_path / f"clip.{fmt}" and video_frames(path) == 12
    assert [p.name for p in tmp_path.iterdir()] == [path.name]
    with pytest.raises(ValueError, match="no frames"):
        write_video(iter([]), tmp_path / "empty", fps=25, fmt=fmt)
    assert not (tmp_path / f"empty.{fmt}").exists() and len(list(tmp_path.iterdir())) == 1


# ---------------------------------------------------------------- quietpaw play


@pytest.mark.slow
def test_play_session_applies_keys_between_steps(cncp):
    session = P.PlaySession(load_play_policy(cncp), epsilon=0.5, vx=1.0)
    try:
        command = session._command_obs
        assert session.step() and math.isfinite(session.recent_cost) and session.time_s == pytest.approx(0.02)
        for key in (P.KEY_PAGE_UP, P.KEY_PAGE_UP, P.KEY_UP, P.KEY_LEFT):
            session.press(key)
        assert session.epsilon == 0.5  # queued, not yet applied
        session.step()
        assert session.epsilon == pytest.approx(0.7) and session.vx == pytest.approx(1.25)
        assert session.yaw_rate == pytest.approx(0.2)
        assert session.env.commands[0, C.VX] == pytest.approx(1.25)
        assert float(session.obs[0, command][C.VX]) == pytest.approx(1.25)  # the next step sees it
        for _ in range(20):
            session.press(P.KEY_PAGE_DOWN)
            session.press(P.KEY_DOWN)
        session.step()
        assert session.epsilon == 0.0 and session.vx == pytest.approx(session.vx_range[0])
        session.press(P.KEY_SPACE)
        t = session.time_s
        assert not session.step() and session.time_s == t
        labels, values = session.readout()
        assert labels.count("\n") == values.count("\n") and "PAUSED" in values and "0.00" in values
        assert "cost (1 s)" in labels
        session.press(P.KEY_SPACE)
        session.press(P.KEY_BACKSPACE)
        assert session.step() and session.time_s == pytest.approx(0.02)
    finally:
        session.close()
    with pytest.raises(ConfigError, match="epsilon"):
        P.PlaySession(load_play_policy(cncp), epsilon=1.5)
    with pytest.raises(ConfigError, match="trained range"):
        P.PlaySession(load_play_policy(cncp), vx=5.0)


@pytest.mark.slow
def test_play_runs_an_exported_policy_like_its_checkpoint(cncp, tmp_path):
    from quietpaw.deploy.contract import ContractError
    from quietpaw.deploy.export import export_run

    export_run(cncp, tmp_path / "export", "last")
    exported, checkpoint = load_play_policy(tmp_path / "export"), load_play_policy(cncp)
    assert exported.conditioned and exported.description.startswith("exported cncp")
    session = P.PlaySession(checkpoint, epsilon=0.3)
    try:
        obs = session.obs
        eps = torch.tensor([0.3])
        assert torch.allclose(exported.act(obs, eps), checkpoint.act(obs, eps), atol=1e-4)
    finally:
        session.close()
    meta_path = tmp_path / "export" / "policy.json"
    meta = json.loads(meta_path.read_text())
    meta["kp"] = [30.0] * 12
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(ContractError, match="kp"):
        load_play_policy(tmp_path / "export")


@pytest.mark.slow
def test_an_export_for_another_environment_is_named_by_its_field(cncp, tmp_path):
    """`exported_env` checks every field the export writes from the environment (`env_contract`)."""
    from quietpaw.demo.policies import exported_env
    from quietpaw.deploy.contract import ContractError, load_exported
    from quietpaw.deploy.export import export_run

    export_run(cncp, tmp_path / "export", "last")
    contract = load_exported(tmp_path / "export").contract
    exported_env(contract, tmp_path / "export")  # the training environment's own export fits
    for field, value in (("action_scale", np.full(12, 0.25)), ("command_defaults", np.zeros(10)),
                         ("control_dt", 0.01), ("joint_names", tuple(reversed(contract.joint_names))),
                         ("observation", (("gravity", 3), *contract.observation[1:]))):
        with pytest.raises(ContractError, match=f"{field} = .* differs from the training environment's"):
            exported_env(dataclasses.replace(contract, **{field: value}), tmp_path / "export")


def test_quieter_verdict_compares_what_the_table_shows():
    from quietpaw.demo.results import DemoCell, demo_table, quieter_at_low_epsilon

    def cell(eps, vx, cost):
        return DemoCell(eps, vx, 2, cost, 0.001, math.nan, math.nan, math.nan, math.nan, 0.2, 0.01, 0)

    cells = [cell(1.0, 1.0, 0.0900), cell(0.0, 1.0, 0.0612), cell(0.5, 1.0, 0.2),  # middle epsilon ignored
             cell(0.0, 1.5, 0.05351), cell(1.0, 1.5, 0.05349)]  # equal at the table's 4 decimals
    assert quieter_at_low_epsilon(cells) == {1.0: True, 1.5: False}
    rows = demo_table(cells).splitlines()[2:]
    assert rows[0].startswith("| 0 | 1 | 0.0612 ± 0.0010 | — | — | — | — | 0.200 | 0/2 |")
    assert [r.split("|")[1].strip() for r in rows] == ["0", "0.5", "1", "0", "1"]  # by vx, then epsilon


@pytest.mark.slow
def test_demo_without_opengl_still_writes_table_and_plots(cncp, tmp_path):
    # MUJOCO_GL=disable: mujoco imports but has no OpenGL at all, on any machine.
    cmd = [sys.executable, "-c", "import sys; from quietpaw.cli import main; sys.exit(main())", "demo",
           "--policy", str(cncp), "--out", str(tmp_path), "--epsilons", "0", "1", "--speeds", "1", "--episodes", "1",
           "--duration", "2.1", "--clip-seconds", "0.2", "--no-progress", "--torch-threads", "1",
           "--physics-threads", "1"]
    done = subprocess.run(cmd, env={**os.environ, "MUJOCO_GL": "disable"}, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "no video: no OpenGL backend" in done.stdout and "apt-get install libegl1" in done.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["epsilon_curves.png", "pareto.png", "summary.json",
                                                          "table.md"]
    assert "MUJOCO_GL=disable" in json.loads((tmp_path / "summary.json").read_text())["video_note"]
