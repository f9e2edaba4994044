"""Training refuses nonsense physics with the deploy's bounds, and nothing waits forever (docs/reliability.md,
third round): every case is one line, before any file or simulation."""

import wave

import numpy as np
import pytest

from quietpaw.config import ConfigError
from quietpaw.robots import go2
from quietpaw.task.config import EnvConfig

from cli_errors import one_line_error as refused
from tiny import TRAIN_FLAGS


TRAIN = ["train", "--method", "cncp", "--iterations", "1", *TRAIN_FLAGS]


@pytest.mark.parametrize("override, named", [
    (["--env.sim.kp", "1e9"], "kp = 1000000000.0 N m/rad"), (["--env.sim.kp", "1e-300"], "kp = 1e-300"),
    (["--env.sim.kd", "50"], "kd = 50"), (["--env.init-height", "-1"], "init_height = -1.0 m"),
    (["--env.max-tilt", "1e9"], "max_tilt = 1000000000.0 rad"), (["--env.episode-length-s", "1e9"], "episode_length_s"),
    (["--env.action-scale", "0.5"], "action_scale of FL_calf_joint = 0.5 rad: expected a scale in (0, 0.471] rad"),
    (["--env.hip-scale", "0"], "action_scale of FL_hip_joint = 0 rad"),
    (["--env.action-scale", "nan"], "action_scale of FL_hip_joint = nan rad"),
])
def test_training_refuses_nonsense_physics(tmp_path, capsys, override, named):
    run_dir = tmp_path / "run"
    refused(capsys, [*TRAIN, "--run-dir", str(run_dir), *override], named, "expected")
    assert not run_dir.exists()


def test_training_holds_the_action_scale_to_the_deploy_bound():
    """The largest action scale a policy.json may carry (a quarter of the calf's 1.885 rad range: 0.471 rad) is
    the largest training takes, and a larger one is refused with the deploy's own words."""
    calf = go2.joint_limits()[go2.JOINT_NAMES.index("FL_calf_joint")]
    largest = (calf[1] - calf[0]) / go2.ACTION_REACH
    assert go2.action_scale_fault(EnvConfig(action_scale=largest).joint_action_scale) is None
    too_large = np.full(12, 0.125)
    too_large[2::3] = largest * 1.01
    with pytest.raises(ConfigError) as refusal:
        EnvConfig(action_scale=largest * 1.01, hip_scale=0.125 / (largest * 1.01))
    assert str(go2.action_scale_fault(too_large)) in str(refusal.value)


@pytest.mark.slow
@pytest.mark.parametrize("options, named", [(["--duration", "1e9"], "duration_s = 1000000000.0 s"),
                                            (["--physics-dt", "1e-7"], "physics_dt = 1e-07 s")])
def test_sim2sim_has_bounded_durations_and_steps(standing_policy, tmp_path, capsys, options, named):  # noqa: F811
    refused(capsys, ["sim2sim", str(standing_policy), "--settle", "0", "--csv", str(tmp_path / "s.csv"), *options],
            named)
    assert not (tmp_path / "s.csv").exists()


@pytest.mark.slow
def test_deploy_refuses_an_endless_background_before_anything_moves(standing_policy, tmp_path, capsys):  # noqa: F811
    mic = tmp_path / "mic.wav"
    with wave.open(str(mic), "wb") as w:
        w.setnchannels(1), w.setsampwidth(2), w.setframerate(44100)
        w.writeframes(np.zeros(4410, dtype="<i2").tobytes())
    refused(capsys, ["deploy", str(standing_policy), "--interface", "lo", "--no-keyboard", "--mic", str(mic),
                     "--gain-db", "0", "--background", "1e9"], "background = 1000000000.0 s: expected at most 60 s")


def test_an_endless_evaluation_is_refused_before_allocating(tmp_path, capsys):
    refused(capsys, ["eval", str(tmp_path / "run"), "--out", str(tmp_path / "ev"), "--duration", "1e9"],
            "duration_s = 1000000000.0: expected at most 600 s")
