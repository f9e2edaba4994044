"""Simulated microphone: impacts and force changes to a sound track, its dB proxy, real Go2 drops."""

from __future__ import annotations

import math

import mujoco
import mujoco_menagerie
import numpy as np
import pytest

from quietpaw.audio.spl import Calibration, load_audio, measure_spl
from quietpaw.audio.synth import (
    FEET,
    SURFACES,
    ContactLog,
    MicConfig,
    db_proxy,
    measure_rollout,
    simulate_recording,
    write_wav,
)

DT = 0.005
SIX_DB = 20 * math.log10(2)


def gait_log(speed: float = 0.5, force: float = 150.0, foot_z: float = 0.0, steps: int = 400) -> ContactLog:
    """A trot-like log: diagonal pairs touch down alternately at 2 Hz, standing force `force` N."""
    impact_speed, contact_force = np.zeros((steps, 4)), np.zeros((steps, 4))
    for i, offset in enumerate((0, 50, 50, 0)):
        phase = (np.arange(steps) - offset) % 100
        contact_force[:, i] = np.where(phase < 50, force, 0.0)
        impact_speed[phase == 0, i] = speed
    foot_pos = np.zeros((steps, 4, 3))
    foot_pos[:, :, 0] = [0.19, 0.19, -0.19, -0.19]
    foot_pos[:, :, 1] = [0.13, -0.13, 0.13, -0.13]
    foot_pos[:, :, 2] = foot_z
    base_pos = np.tile([0.0, 0.0, 0.27], (steps, 1))
    return ContactLog(DT, impact_speed, contact_force, foot_pos, base_pos)


def test_faster_impacts_are_louder_by_their_energy():
    # Energy 0.5 m v^2 sets the amplitude squared: twice the speed is +6.02 dB.
    slow, fast = gait_log(speed=0.5, force=0.0), gait_log(speed=1.0, force=0.0)
    assert db_proxy(fast) - db_proxy(slow) == pytest.approx(SIX_DB, abs=0.05)


def test_contact_force_changes_make_sound_proportional_to_their_rate():
    soft, hard = gait_log(speed=0.0, force=100.0), gait_log(speed=0.0, force=200.0)
    assert db_proxy(hard) - db_proxy(soft) == pytest.approx(SIX_DB, abs=0.05)
    steady = gait_log(speed=0.0, force=100.0)
    constant = ContactLog(DT, steady.impact_speed, np.full_like(steady.contact_force, 100.0),
                          steady.foot_pos, steady.base_pos)
    with pytest.raises(ValueError, match="makes no sound"):
        db_proxy(constant)


def test_sound_spreads_spherically_from_foot_to_mic():
    # Mic 0.08 m above a base at 0.27 m: feet right below it at 0.20 m or 0.40 m distance.
    near, far = gait_log(force=0.0), gait_log(force=0.0)
    for log, distance in ((near, 0.2), (far, 0.4)):
        log.foot_pos[:, :, :2] = 0.0
        log.foot_pos[:, :, 2] = 0.35 - distance
    assert db_proxy(near) - db_proxy(far) == pytest.approx(SIX_DB, abs=0.05)


def test_hard_floor_is_louder_than_rubber_and_carpet():
    log = gait_log()
    levels = {name: db_proxy(log, name) for name in ("hard", "rubber", "carpet")}
    assert levels["hard"] > levels["rubber"] + 3 > levels["carpet"] + 6
    assert db_proxy(log, "carpet", weighting="A") < levels["carpet"]  # 250 Hz thud: A cuts it


def test_written_wav_measures_the_same_with_its_gain(tmp_path):
    log = gait_log()
    audio, calibration = simulate_recording(log, "rubber")
    assert np.max(np.abs(audio.samples)) == pytest.approx(MicConfig().peak_full_scale)
    write_wav(tmp_path / "sim.wav", audio)
    replay = measure_spl(load_audio(tmp_path / "sim.wav"), Calibration.from_gain_db(calibration.gain_db))
    direct = measure_rollout(log, "rubber")
    assert replay.spl_db == pytest.approx(direct.spl_db, abs=0.01)
    assert direct.spl_db == pytest.approx(db_proxy(log, "rubber"), abs=1e-9)
    assert "a proxy, not a measurement" in direct.calibration


def test_contact_log_round_trips_and_rejects_bad_arrays(tmp_path):
    log = gait_log(steps=40)
    log.save(tmp_path / "log.npz")
    again = ContactLog.load(tmp_path / "log.npz")
    assert again.dt == DT and np.array_equal(again.contact_force, log.contact_force)
    np.savez(tmp_path / "partial.npz", dt=DT, impact_speed=log.impact_speed)
    with pytest.raises(ValueError, match=r"lacks \['contact_force', 'foot_pos', 'base_pos'\]"):
        ContactLog.load(tmp_path / "partial.npz")
    with pytest.raises(ValueError, match=r"foot_pos: shape \(40, 3\), expected \(Tx4x3\)"):
        ContactLog(DT, log.impact_speed, log.contact_force, log.foot_pos[:, 0], log.base_pos)
    with pytest.raises(ValueError, match="negative"):
        ContactLog(DT, -log.impact_speed - 1, log.contact_force, log.foot_pos, log.base_pos)
    with pytest.raises(ValueError, match="dt"):
        ContactLog(0.0, log.impact_speed, log.contact_force, log.foot_pos, log.base_pos)
    (tmp_path / "junk.npz").write_bytes(b"nope")
    with pytest.raises(ValueError, match="cannot read contact log"):
        ContactLog.load(tmp_path / "junk.npz")


def drop_go2(model: mujoco.MjModel, height_m: float, steps: int = 200) -> ContactLog:
    """Drop the Go2 (home pose held by its actuators) with its lowest foot `height_m` above the floor."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_kinematics(model, data)
    geoms = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f) for f in FEET]
    sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{f}_foot") for f in FEET]
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")
    lowest = min(data.geom_xpos[g][2] - model.geom_size[g][0] for g in geoms)
    data.qpos[2] += height_m - lowest
    speed, force = np.zeros((steps, 4)), np.zeros((steps, 4))
    foot_pos, base_pos = np.zeros((steps, 4, 3)), np.zeros((steps, 3))
    in_contact, wrench, velocity = np.zeros(4, bool), np.zeros(6), np.zeros(6)
    for k in range(steps):
        mujoco.mj_step(model, data)  # contacts, forces and cvel below belong to this step's start
        touching = np.zeros(4, bool)
        for i in range(data.ncon):
            contact = data.contact[i]
            for j, g in enumerate(geoms):
                if g in (contact.geom1, contact.geom2):
                    mujoco.mj_contactForce(model, data, i, wrench)
                    force[k, j] += np.linalg.norm(wrench[:3])
                    touching[j] = True
        for j in np.flatnonzero(touching & ~in_contact):
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_SITE, sites[j], velocity, 0)
            speed[k, j] = np.linalg.norm(velocity[3:])
        in_contact = touching
        foot_pos[k], base_pos[k] = data.site_xpos[sites], data.xpos[base]
    return ContactLog(model.opt.timestep, speed, force, foot_pos, base_pos)


@pytest.fixture(scope="module")
def go2() -> mujoco.MjModel:
    model = mujoco_menagerie.get("unitree_go2").model("scene_mjx")
    model.opt.timestep = DT
    return model


def test_higher_drop_of_the_real_go2_is_louder(go2):
    low, high = drop_go2(go2, 0.05), drop_go2(go2, 0.20)
    for log, h in ((low, 0.05), (high, 0.20)):  # free fall: v = sqrt(2 g h) at first touchdown
        first = log.impact_speed[np.argmax(log.impact_speed.max(axis=1) > 0)]
        assert first == pytest.approx(math.sqrt(2 * 9.81 * h), rel=0.1)
    for surface in SURFACES:
        assert db_proxy(high, surface) > db_proxy(low, surface) + 3.0
