"""`quietpaw audio`: JSON report, calibration tone, simulated rollouts, and bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import soundfile

from quietpaw.audio.synth import ContactLog
from quietpaw.cli import main

FS = 44100


def write(path, samples, fs=FS):
    soundfile.write(path, samples, fs, subtype="PCM_24")
    return str(path)


def junk(path):
    path.write_bytes(b"RIFF, but not a wave file")
    return str(path)


def sine(rms, seconds=1.0, freq_hz=1000.0, fs=FS):
    t = np.arange(round(seconds * fs)) / fs
    return math.sqrt(2) * rms * np.sin(2 * np.pi * freq_hz * t)


def noise(rms, seconds, seed):
    return rms * np.random.default_rng(seed).standard_normal(round(seconds * FS))


def run_json(capsys, *argv):
    code = main(["audio", *map(str, argv), "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out), err


def test_json_report_with_tone_calibration_and_background_segment(tmp_path, capsys):
    tone = write(tmp_path / "tone.wav", sine(0.3))  # a 94 dB calibrator recorded at 0.3 RMS
    # 1 s of ambient at 0.003 RMS (54 dB after calibration), then walking at 0.03 RMS (74 dB).
    rec = noise(0.003, 3.0, seed=1) + np.concatenate([np.zeros(FS), noise(0.03, 2.0, seed=2)])
    path = write(tmp_path / "walk.wav", rec)
    report, err = run_json(capsys, path, "--calibration-tone", tone, "--tone-db", 94,
                           "--background-segment", "0:1", "--window", 0.5)
    for key in ("spl_db", "spl_db_raw", "background_db", "weighting", "calibration", "timeline"):
        assert key in report
    assert report["background_db"] == pytest.approx(94 + 20 * math.log10(0.003 / 0.3), abs=0.2)
    assert report["spl_db"] == pytest.approx(94 + 20 * math.log10(0.03 / 0.3), abs=0.2)
    assert report["calibration"].startswith("reference tone tone.wav = 94 dB SPL")
    assert report["weighting"] == "Z" and err == ""
    assert [t for t, _ in report["timeline"]] == pytest.approx([0.25, 0.75, 1.25, 1.75, 2.25, 2.75])


def test_uncalibrated_text_output_says_so_and_gain_shifts_level(tmp_path, capsys):
    path = write(tmp_path / "r.wav", sine(0.1))
    assert main(["audio", path]) == 0
    out = capsys.readouterr().out
    assert "uncalibrated (full scale = 1 Pa)" in out and "74.0 dB SPL" in out
    report, _ = run_json(capsys, path, "--gain-db", 20, "--weighting", "A")
    assert report["spl_db"] == pytest.approx(94.0, abs=0.1) and report["weighting"] == "A"


def test_quieter_than_background_reports_null_with_a_message(tmp_path, capsys):
    rec = write(tmp_path / "rec.wav", noise(0.01, 1.0, seed=3))
    bg = write(tmp_path / "bg.wav", noise(0.02, 1.0, seed=4))
    report, err = run_json(capsys, rec, "--background", bg)
    assert report["spl_db"] is None and "not louder than its background" in report["message"]
    assert "not louder than its background" in err


def test_clipping_warns_on_stderr_with_the_fraction(tmp_path, capsys):
    path = write(tmp_path / "hot.wav", np.clip(sine(1.0), -1, 1))
    report, err = run_json(capsys, path)
    assert "quietpaw audio: warning: hot.wav:" in err and "clipped" in err
    assert report["clipped_fraction"] == pytest.approx(0.5, abs=0.05)


@pytest.mark.parametrize(
    "make, extra, message",
    [
        (lambda d: write(d / "mute.wav", np.zeros(FS)), [], "is silent"),
        (lambda d: write(d / "empty.wav", np.zeros(0)), [], "contains no samples"),
        (lambda d: junk(d / "junk.wav"), [], "cannot read audio file"),
        (lambda d: write(d / "r.wav", sine(0.1)), ["--background-segment", "0.5:4"], "outside recording r.wav"),
        (lambda d: write(d / "r.wav", sine(0.1)), ["--calibration-tone", "TONE48K"], "sampled at 48000 Hz"),
        (lambda d: write(d / "r.wav", sine(0.1)), ["--background", "TONE48K"], "sampled at 48000 Hz"),
        (lambda d: write(d / "r.wav", sine(0.1)), ["--tone-db", "94"], "--tone-db needs --calibration-tone"),
        (lambda d: write(d / "st.wav", np.zeros((FS, 2)) + 0.1), [], "has 2 channels"),
        (lambda d: str(d / "missing.wav"), [], "does not exist"),
    ],
)
def test_bad_input_exits_2_with_a_clear_error(tmp_path, capsys, make, extra, message):
    tone48k = write(tmp_path / "tone48k.wav", sine(0.3, fs=48000), fs=48000)
    argv = ["audio", make(tmp_path), *[tone48k if a == "TONE48K" else a for a in extra]]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("quietpaw audio: error:") and message in err


def test_simulated_rollout_writes_a_wav_that_measures_the_same(tmp_path, capsys):
    steps = 200
    speed, zero = np.zeros((steps, 4)), np.zeros((steps, 4))
    speed[::50, :] = 0.8  # normal touchdown speeds
    foot_pos = np.tile([[0.19, 0.13, 0.0], [0.19, -0.13, 0.0], [-0.19, 0.13, 0.0], [-0.19, -0.13, 0.0]], (steps, 1, 1))
    ContactLog(0.005, speed, zero, zero, foot_pos, np.tile([0, 0, 0.27], (steps, 1))).save(tmp_path / "roll.npz")
    wav = tmp_path / "roll.wav"
    hard, _ = run_json(capsys, tmp_path / "roll.npz", "--simulate", wav, "--plot", tmp_path / "roll.png")
    carpet, _ = run_json(capsys, tmp_path / "roll.npz", "--surface", "carpet")
    assert hard["spl_db"] > carpet["spl_db"] + 6
    assert "a proxy, not a measurement" in hard["calibration"]
    assert (tmp_path / "roll.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    replay, _ = run_json(capsys, wav, "--gain-db", hard["simulated_wav"]["gain_db"])
    assert replay["spl_db"] == pytest.approx(hard["spl_db"], abs=0.01)
    assert main(["audio", str(tmp_path / "roll.npz"), "--gain-db", "3"]) == 2
    assert "do not apply to a simulated rollout" in capsys.readouterr().err
