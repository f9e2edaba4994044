"""Simulated microphone (SPEC Sec. 5): touchdown impulses to levels and to a sound track that measures the same."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from quietpaw.audio.spl import Calibration, SplConfig, load_audio, measure_spl
from quietpaw.audio.synth import (
    SURFACES,
    ContactLog,
    MicConfig,
    db_proxy,
    level_timeline,
    measure_rollout,
    pulse_energy,
    simulate_recording,
    write_wav,
)

DT = 0.005
SIX_DB = 20 * math.log10(2)
QUIET = MicConfig(background_db=-60.0)


def gait_log(speed: float = 0.5, foot_z: float = 0.0, steps: int = 400, slide: float = 0.0) -> ContactLog:
    """A trot-like log: diagonal pairs touch down alternately at 2 Hz at `speed` m/s (normal)."""
    normal = np.zeros((steps, 4))
    for i, offset in enumerate((0, 50, 50, 0)):
        normal[(np.arange(steps) - offset) % 100 == 0, i] = speed
    foot_pos = np.zeros((steps, 4, 3))
    foot_pos[:, :, 0] = [0.19, 0.19, -0.19, -0.19]
    foot_pos[:, :, 1] = [0.13, -0.13, 0.13, -0.13]
    foot_pos[:, :, 2] = foot_z
    base_pos = np.tile([0.0, 0.0, 0.27], (steps, 1))
    return ContactLog(DT, normal, np.zeros((steps, 4)), np.full((steps, 4), slide), foot_pos, base_pos)


def test_pulse_energy_is_the_half_sine_integral_and_a_weighting_cuts_long_pulses():
    j, tau = np.array([0.3]), np.array([0.002])
    # integral of F^2 dt of F = (pi J / 2 tau) sin(pi t / tau) over one half period
    t = np.linspace(0, tau[0], 200001)
    exact = np.trapezoid((math.pi * j[0] / (2 * tau[0]) * np.sin(math.pi * t / tau[0])) ** 2, t)
    assert pulse_energy(j, tau, "Z")[0] == pytest.approx(exact, rel=1e-4)
    short, long = np.array([1e-4]), np.array([5e-3])
    cut_short = pulse_energy(j, short, "A") / pulse_energy(j, short, "Z")
    cut_long = pulse_energy(j, long, "A") / pulse_energy(j, long, "Z")
    assert cut_long < 0.1 * cut_short  # a 5 ms thud lies below 200 Hz, where A-weighting cuts


def test_sound_spreads_spherically_from_foot_to_mic():
    # Mic 0.08 m above a base at 0.27 m: feet right below it at 0.20 m or 0.40 m distance.
    near, far = gait_log(), gait_log()
    for log, distance in ((near, 0.2), (far, 0.4)):
        log.foot_pos[:, :, :2] = 0.0
        log.foot_pos[:, :, 2] = 0.35 - distance
    assert db_proxy(near, mic=QUIET) - db_proxy(far, mic=QUIET) == pytest.approx(SIX_DB, abs=0.05)


def test_lighter_floors_radiate_more_and_soft_coverings_less():
    log = gait_log()
    levels = {name: db_proxy(log, name, QUIET) for name in SURFACES}
    assert levels["wood"] > levels["hard"] + 10 > levels["rubber"] + 10
    assert levels["rubber"] > levels["carpet"]
    cut = {name: db_proxy(log, name, QUIET, "Z") - levels[name] for name in SURFACES}
    assert cut["carpet"] > cut["hard"] + 3  # the carpet's longer thud is mostly below the A band


def test_the_track_measures_what_the_levels_say(tmp_path):
    log = gait_log(slide=0.0)
    audio, calibration = simulate_recording(log, "rubber")
    assert np.max(np.abs(audio.samples)) == pytest.approx(MicConfig().peak_full_scale)
    write_wav(tmp_path / "sim.wav", audio)
    replay = measure_spl(load_audio(tmp_path / "sim.wav"), Calibration.from_gain_db(calibration.gain_db))
    direct = measure_rollout(log, "rubber")
    assert replay.spl_db == pytest.approx(direct.spl_db, abs=0.01)
    assert "a proxy, not a measurement" in direct.calibration
    # the track through the recording pipeline agrees with the pulse-energy levels (no background)
    assert direct.spl_db == pytest.approx(db_proxy(log, "rubber", QUIET, "Z"), abs=0.1)
    weighted = measure_rollout(log, "rubber", config=SplConfig(weighting="A"))
    assert weighted.spl_db == pytest.approx(db_proxy(log, "rubber", QUIET, "A"), abs=0.3)


def test_timeline_windows_read_the_background_when_quiet_and_add_up_to_the_whole():
    log = gait_log(steps=400)
    speeds = log.normal_speed.copy()
    speeds[200:] = 0.0  # footsteps in the first second only
    half = dataclasses.replace(log, normal_speed=speeds)
    whole = level_timeline(half, ends_s=np.array([2.0]), window_s=2.0)
    assert whole[0] == pytest.approx(db_proxy(half), abs=1e-6)
    windows = level_timeline(half, ends_s=np.array([0.5, 1.0, 1.6, 2.0]), window_s=0.5)
    assert windows[0] == pytest.approx(windows[1], abs=0.5) and windows[0] > 50
    assert windows[2:] == pytest.approx([MicConfig().background_db] * 2, abs=1e-6)
    with pytest.raises(ValueError, match="makes no sound"):
        simulate_recording(dataclasses.replace(half, normal_speed=np.zeros_like(speeds)))


def test_contact_log_round_trips_and_rejects_bad_arrays(tmp_path):
    log = gait_log(steps=40)
    log.save(tmp_path / "log.npz")
    again = ContactLog.load(tmp_path / "log.npz")
    assert again.dt == DT and np.array_equal(again.normal_speed, log.normal_speed)
    np.savez(tmp_path / "partial.npz", dt=DT, normal_speed=log.normal_speed)
    with pytest.raises(ValueError, match=r"lacks \['touchdown_tangential', 'slide_speed', 'foot_pos', 'base_pos'\]"):
        ContactLog.load(tmp_path / "partial.npz")
    arrays = dict(normal_speed=log.normal_speed, touchdown_tangential=log.touchdown_tangential,
                  slide_speed=log.slide_speed, foot_pos=log.foot_pos, base_pos=log.base_pos)
    with pytest.raises(ValueError, match=r"foot_pos: shape \(40, 3\), expected \(Tx4x3\)"):
        ContactLog(DT, **{**arrays, "foot_pos": log.foot_pos[:, 0]})
    with pytest.raises(ValueError, match="negative"):
        ContactLog(DT, **{**arrays, "slide_speed": -log.slide_speed - 1})
    with pytest.raises(ValueError, match="dt"):
        ContactLog(0.0, **arrays)
    (tmp_path / "junk.npz").write_bytes(b"nope")
    with pytest.raises(ValueError, match="cannot read contact log"):
        ContactLog.load(tmp_path / "junk.npz")
    with pytest.raises(FileNotFoundError, match="is not a file"):
        ContactLog.load(tmp_path)


def test_touchdown_stats_give_speed_and_cadence():
    speed, cadence = gait_log(speed=0.4).touchdown_stats()
    assert speed == pytest.approx(0.4) and cadence == pytest.approx(8.0)  # 4 feet x 2 Hz
