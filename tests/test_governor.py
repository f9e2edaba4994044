"""The noise governor's floor model (monotone fit, inverse, file) and its law on a synthetic plant: settling,
speed steps, anti-windup at both ends of epsilon, the unreachable report, slowdown only when allowed."""

import math

import numpy as np
import pytest

from quietpaw.config import ConfigError
from quietpaw.deploy.governor import Governor, GovernorConfig, prior_model
from quietpaw.deploy.level_model import MIN_EPS_SLOPE_DB, MIN_SPEED_SLOPE_DB, LevelModel, fit_level_model

DT = 0.02  # the policy's control period, s
WIDE = (60.0, 12.0, 20.0, -2.0)  # (a, b, c, d): a knob 12 dB wide at 1 m/s; 0.5 and 1.5 m/s overlap in 63.5-66.6


def plant_level(coef, eps, v):
    a, b, c, d = coef
    x = math.log10(max(v, 0.05))
    return a + b * eps + c * x + d * eps * x


def grid(coef, epsilons=(0.0, 0.5, 1.0), speeds=(0.5, 1.0, 1.5)):
    return [(e, v, plant_level(coef, e, v)) for e in epsilons for v in speeds]


def run(governor, speed_at, coef=WIDE, seconds=30.0, bias_db=0.0, window_s=1.0, lag_s=0.3, seed=0):
    """The governor on a plant that answers its output after `lag_s`, heard over a `window_s` energy mean with
    0.5 dB of gait-to-gait scatter; rows (t, level or NaN, epsilon, speed out, speed asked, unreachable)."""
    rng = np.random.default_rng(seed)
    steps, window, lag = int(seconds / DT), int(window_s / DT), int(lag_s / DT)
    applied, energy, rows = [(0.5, speed_at(0.0))] * (lag + 1), [], []
    for k in range(steps):
        t = k * DT
        eps, v = applied[-lag - 1]
        energy.append(10 ** ((plant_level(coef, eps, v) + bias_db + rng.normal(0, 0.5)) / 10))
        level = 10 * math.log10(np.mean(energy[-window:])) if len(energy) >= window else None
        out = governor.update(t, level, speed_at(t))
        applied.append((out.epsilon, out.speed))
        rows.append((t, np.nan if level is None else level, out.epsilon, out.speed, speed_at(t), out.unreachable))
    return np.array(rows, dtype=float)


def settle_time(rows, target, start, end, band=1.5):
    """Seconds after `start` from which the level stays within `band` of `target` until `end`."""
    part = rows[(rows[:, 0] >= start) & (rows[:, 0] < end)]
    off = part[np.abs(part[:, 1] - target) > band]
    return 0.0 if off.size == 0 else off[-1, 0] + DT - start


# ---------------------------------------------------------------- the floor model


def test_fit_recovers_a_bilinear_floor_and_inverts_it():
    model = fit_level_model(grid(WIDE), "hard", "synthetic")
    assert (model.a, model.b, model.c, model.d) == pytest.approx(WIDE, abs=1e-9)
    assert model.rms_residual_db < 1e-9 and model.speed_range == (0.5, 1.5)
    for eps in (0.0, 0.7):
        for v in (0.3, 0.8, 1.4, 2.0):  # inside and outside the calibrated speeds
            assert model.speed_for(model.level(eps, v), eps) == pytest.approx(v, rel=1e-9)
    assert model.eps_slope(3.0) == model.eps_slope(1.5)  # held at the nearer end outside the range


def test_fit_is_monotone_even_when_the_sweep_is_not():
    samples = grid((70.0, 1.0, 20.0, 0.0))
    samples = [(e, v, lvl - (3.0 * e if v == 1.5 else 0.0)) for e, v, lvl in samples]  # louder at eps 0 at 1.5 m/s
    model = fit_level_model(samples, "hard", "synthetic")
    for v in np.linspace(0.5, 1.5, 11):
        assert model.eps_slope(v) >= MIN_EPS_SLOPE_DB - 1e-9
    assert min(model.c, model.c + model.d) >= MIN_SPEED_SLOPE_DB - 1e-9
    unconstrained, *_ = np.linalg.lstsq(np.array([[1, e, math.log10(v), e * math.log10(v)] for e, v, _ in samples]),
                                        np.array([s[2] for s in samples]), rcond=None)
    assert unconstrained[1] + unconstrained[3] * math.log10(1.5) < 0  # the raw fit would have a negative knob there


def test_fit_and_file_refuse_what_the_governor_cannot_use(tmp_path):
    with pytest.raises(ConfigError, match="at least two epsilons and two speeds"):
        fit_level_model(grid(WIDE, speeds=(1.0,)), "hard", "synthetic")
    with pytest.raises(ConfigError, match="not finite"):
        fit_level_model([(0.0, 1.0, -math.inf), (1.0, 1.5, 80.0)], "hard", "synthetic")
    model = fit_level_model(grid(WIDE), "rubber", "synthetic")
    model.save(tmp_path / "floor.json")
    assert LevelModel.load(tmp_path / "floor.json") == model
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ConfigError, match="is not JSON"):
        LevelModel.load(tmp_path / "bad.json")
    with pytest.raises(FileNotFoundError, match="calibrate-surface"):
        LevelModel.load(tmp_path / "missing.json")
    (tmp_path / "flat.json").write_text((tmp_path / "floor.json").read_text().replace('"b": 12.0', '"b": -5.0'))
    with pytest.raises(ConfigError, match="must rise with epsilon"):
        LevelModel.load(tmp_path / "flat.json")
    for bad in (dict(target_db=math.nan), dict(target_db=60.0, ki=0.0), dict(target_db=60.0, eps_rate=-1.0)):
        with pytest.raises(ConfigError):
            GovernorConfig(**bad)


# ---------------------------------------------------------------- the law


def test_settles_within_5_s_and_holds_through_speed_steps():
    model = fit_level_model(grid(WIDE), "hard", "synthetic")
    target = 65.0  # within the knob at 0.5, 1.0 and 1.5 m/s
    steps = lambda t: (1.0, 0.5, 1.5, 0.5)[min(int(t // 10), 3)]  # noqa: E731
    for bias in (0.0, 2.0, -2.0):  # the floor calibration off by 2 dB either way
        rows = run(Governor(GovernorConfig(target), model), steps, seconds=40.0, bias_db=bias)
        for start in (1.0, 10.0, 20.0, 30.0):  # the first whole window, then each speed step
            assert settle_time(rows, target, start, start + 9.0) <= 5.0
        assert not rows[:, 5].any() and (rows[:, 3] == rows[:, 4]).all()  # reachable: no report, no slowdown
        assert np.abs(np.diff(rows[:, 2])).max() <= GovernorConfig(target).eps_rate * DT + 1e-12


def test_without_a_calibration_the_prior_is_slower_but_stable():
    target = 65.0
    rows = run(Governor(GovernorConfig(target), prior_model(target, 20.0)), lambda t: 1.0, seconds=40.0)
    assert settle_time(rows, target, 1.0, 40.0) <= 25.0  # the prior's 20 dB knob against the plant's 12
    late = rows[rows[:, 0] > 30.0]
    assert np.abs(late[:, 1] - target).max() <= 1.5


def test_unreachable_holds_epsilon_0_reports_it_and_leaves_nothing_to_unwind():
    model = fit_level_model(grid(WIDE), "hard", "synthetic")
    target = plant_level(WIDE, 0.0, 1.5) - 4.0  # below epsilon 0 at 1.5 m/s, reachable at 0.5 m/s
    governor = Governor(GovernorConfig(target), model)
    rows = run(governor, lambda t: 1.5 if t < 30.0 else 0.5, seconds=40.0)
    spell = rows[(rows[:, 0] > 3.0) & (rows[:, 0] < 30.0)]
    assert (spell[:, 2] == 0.0).all() and (spell[:, 3] == 1.5).all()  # epsilon held at 0, the speed untouched
    assert spell[:, 5].all()
    (t0, first), (t1, second) = governor.events
    assert t0 < 3.0 and "unreachable" in first and "at epsilon 0 at 1.50 m/s" in first and "--allow-slowdown" in first
    assert 30.0 < t1 < 35.0 and "met again" in second
    assert settle_time(rows, target, 30.0, 40.0) <= 5.0  # 27 s at the limit left no windup behind


def test_anti_windup_at_epsilon_1():
    model = fit_level_model(grid(WIDE), "hard", "synthetic")
    quiet = plant_level(WIDE, 1.0, 1.0) + 5.0  # above epsilon 1's level: nothing more to give
    target = 65.0
    governor = Governor(GovernorConfig(quiet), model)
    integral = []

    def speed(t):
        if t >= 20.0:
            governor.target_db = target  # the operator lowers the target
        integral.append(governor.integral)
        return 1.0

    rows = run(governor, speed, seconds=30.0)
    assert (rows[(rows[:, 0] > 3.0) & (rows[:, 0] < 20.0), 2] == 1.0).all()
    assert max(abs(i) for i in integral[:int(20.0 / DT)]) < 1.0  # held while saturated
    assert settle_time(rows, target, 20.0, 30.0) <= 5.0 and not governor.events


def test_slowdown_only_when_allowed_never_above_the_request_and_given_back():
    model = fit_level_model(grid(WIDE), "hard", "synthetic")
    target = plant_level(WIDE, 0.0, 1.5) - 4.0
    governor = Governor(GovernorConfig(target, allow_slowdown=True), model)
    rows = run(governor, lambda t: 1.5 if t < 20.0 else 0.5, seconds=30.0, bias_db=1.0)
    assert (rows[:, 3] <= rows[:, 4] + 1e-12).all()
    slowed = rows[(rows[:, 0] > 8.0) & (rows[:, 0] < 20.0)]
    assert slowed[:, 3].max() < 1.2 and (slowed[:, 2] == 0.0).all()  # epsilon 0 first, then the speed
    assert settle_time(rows, target, 1.0, 20.0) <= 5.0 and not governor.events
    back = rows[rows[:, 0] > 25.0]
    assert (back[:, 3] == 0.5).all() and back[:, 2].min() > 0.0  # the full (lower) request, epsilon up again
    floor = Governor(GovernorConfig(target - 40.0, allow_slowdown=True, min_speed=0.3), model)
    rows = run(floor, lambda t: 1.5, seconds=10.0)
    assert rows[-1, 3] == 0.3 and rows[-1, 2] == 0.0 and "and 0.3 m/s" in floor.events[0][1]
