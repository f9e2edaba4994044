"""The acoustic noise cost and the simulated microphone (SPEC Sec. 2, 5): the checks each must pass."""

import math

import numpy as np
import pytest
import torch

from quietpaw.audio import synth
from quietpaw.config import ConfigError
from quietpaw.robots import go2
from quietpaw.sim.engine import State
from quietpaw.task import cost as cost_mod
from quietpaw.task.config import EnvConfig
from quietpaw.task.env import Go2Env

DT = 0.005  # physics substep, s
MASS = 15.2  # kg, the Go2's
CFG = cost_mod.CostConfig()
QUIET_MIC = synth.MicConfig(background_db=-60.0)  # background far below every footstep


def energy(events: cost_mod.FootEvents, contact: np.ndarray) -> float:
    """Total acoustic energy sum e_ik of a (1, T, 4) event sequence."""
    return float(cost_mod.substep_energy(CFG, events, contact, DT).sum())


def log_of(events: cost_mod.FootEvents, steps: int) -> synth.ContactLog:
    """A ContactLog of (1, T, 4) events, feet 0.35 m below the mic, under the trunk."""
    foot_pos = np.zeros((steps, 4, 3))
    foot_pos[:, :, 0] = [0.19, 0.19, -0.19, -0.19]
    foot_pos[:, :, 1] = [0.13, -0.13, 0.13, -0.13]
    base = np.tile([0.0, 0.0, 0.27], (steps, 1))
    return synth.ContactLog(DT, events.normal_speed[0], events.touchdown_tangential[0], events.slide_speed[0],
                            foot_pos, base)


def scripted(contact: np.ndarray, vel: np.ndarray, force: np.ndarray | None = None):
    """Foot events of a scripted foot-kinematics sequence: contact (T, 4), velocity (T, 4, 3)."""
    force = np.zeros(contact.shape) if force is None else force
    ev = cost_mod.foot_events(contact[None], vel[None], force[None], np.zeros((1, 4), bool), np.zeros((1, 4, 3)),
                              MASS)
    return ev, contact[None]


def touchdowns(normal: float, tangential: float = 0.0, period_steps: int = 100, steps: int = 400):
    """Every foot lands every `period_steps` substeps (staggered), lifts 40 substeps later;
    it approaches at `normal` m/s down and `tangential` m/s forward, and stands still in stance."""
    contact, vel = np.zeros((steps, 4), bool), np.zeros((steps, 4, 3))
    for i, offset in enumerate((0, period_steps // 2, period_steps // 2, 0)):
        phase = (np.arange(steps) - offset - 1) % period_steps
        contact[:, i] = phase < 40
        before = phase == period_steps - 1
        vel[before, i] = [tangential, 0.0, -normal]
    return scripted(contact, vel)


# ---------------------------------------------------------------- the cost itself


def test_events_are_normal_approach_speeds_on_touchdown_substeps_only():
    contact = np.array([[0, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1]], dtype=bool)
    vel = np.zeros((4, 4, 3))
    vel[0, 0] = [1.2, 0.0, -0.5]  # FL: forward swing and falling before it lands on substep 1
    vel[2, 3] = [0.0, 0.6, -0.8]  # RR before it lands on substep 3
    vel[2, 0] = [0.3, 0.4, 0.0]  # FL slides while in contact on substep 2
    ev, _ = scripted(contact, vel)
    expected = np.zeros((1, 4, 4))
    expected[0, 1, 0], expected[0, 3, 3] = 0.5, 0.8  # the normal part only, not 1.3 / 1.0
    np.testing.assert_allclose(ev.normal_speed, expected)
    assert ev.touchdown_tangential[0, 1, 0] == pytest.approx(1.2) and ev.touchdown_tangential[0, 3, 3] == 0.6
    assert ev.slide_speed[0, 2, 0] == pytest.approx(0.5) and ev.slide_speed[0, 0].sum() == 0  # air: no slide
    assert ev.impact_speed[0, 1, 0] == pytest.approx(math.hypot(1.2, 0.5))  # the monotone form's full speed


def test_a_foot_rising_into_contact_has_no_approach_speed_and_normals_follow_the_slope():
    contact = np.array([[0, 0, 0, 0], [1, 1, 0, 0]], dtype=bool)
    vel = np.zeros((2, 4, 3))
    vel[0, 0] = [0.0, 0.0, 0.3]  # moving up (a bump came to it): no impact
    vel[0, 1] = [0.0, 0.0, -0.4]
    normal = np.broadcast_to(np.array([0.6, 0.0, 0.8]), (1, 2, 4, 3))  # a 37 degree slope
    ev = cost_mod.foot_events(contact[None], vel[None], np.zeros((1, 2, 4)), np.zeros((1, 4), bool),
                              np.zeros((1, 4, 3)), MASS, normal)
    assert ev.normal_speed[0, 1, 0] == 0.0
    assert ev.normal_speed[0, 1, 1] == pytest.approx(0.32)  # 0.4 * 0.8 along that normal
    assert ev.touchdown_tangential[0, 1, 1] == pytest.approx(0.24)


def test_stance_load_up_to_the_static_share_is_free_and_the_excess_is_squared():
    contact = np.ones((3, 4), bool)
    share = MASS * cost_mod.GRAVITY / 2
    force = np.array([[share * 0.5] * 4, [share] * 4, [share + 50.0] * 4])
    ev, c = scripted(contact, np.zeros((3, 4, 3)), force)
    e = cost_mod.substep_energy(CFG, ev, c, DT)[0]
    assert np.all(e[:2] == 0.0)
    # a 50 N excess held for T_F = 0.1 s costs as much as one touchdown at u^2 = sv
    assert e[2, 0] * (CFG.force_time_s / DT) == pytest.approx(CFG.l2 * 1.0)


@pytest.mark.slow
def test_standing_go2_costs_nothing_and_its_microphone_reads_the_background():
    cfg = EnvConfig().evaluation()
    env = Go2Env(cfg, 2, seed=0, num_threads=1)
    env.reset()
    env.fix_commands(0.0)
    for _ in range(100):  # 2 s: it lands and settles
        env.step(torch.zeros(2, 12))
    arrays = {k: [] for k in synth.LOG_FIELDS}
    costs = []
    for _ in range(50):
        step = env.step(torch.zeros(2, 12))
        costs.append(step.cost.numpy())
        base = np.broadcast_to(env.last_state.base_pos[:, None], (2, 4, 3))
        for k, v in synth.step_log_arrays(env.last_events, env.last_substeps.foot_pos, base).items():
            arrays[k].append(v[0])
    assert env.last_substeps.contact.all()  # standing on four feet
    # what is left is the creep of soft contacts, over 40 dB below E_ref: c_hat is exactly 0
    np.testing.assert_array_less(np.array(costs), 1e-4)
    assert cfg.cost.normalized(np.mean(costs)) == 0.0
    log = synth.ContactLog(DT, **{k: np.concatenate(v) for k, v in arrays.items()})
    assert synth.db_proxy(log) == pytest.approx(synth.MicConfig().background_db, abs=0.1)


FREE_FALL = {h: math.sqrt(2 * 9.81 * h) for h in (0.02, 0.05, 0.10, 0.20)}  # touchdown speed of a drop, m/s


def test_a_drop_rises_20_db_per_decade_of_impact_speed_in_the_cost_and_the_microphone():
    speeds = np.array(list(FREE_FALL.values()))
    cost_db, mic_db = [], []
    for u in speeds:  # one vertical touchdown of each foot, 2 s of standing after it
        ev, contact = touchdowns(u, period_steps=400, steps=400)
        cost_db.append(10 * math.log10(energy(ev, contact)))
        mic_db.append(synth.db_proxy(log_of(ev, 400), mic=QUIET_MIC))
    per_decade = np.log10(speeds)
    assert np.polyfit(per_decade, cost_db, 1)[0] == pytest.approx(20.0, abs=2.0)
    assert np.polyfit(per_decade, mic_db, 1)[0] == pytest.approx(20.0, abs=2.0)


@pytest.mark.slow
def test_a_real_go2_drop_lands_at_free_fall_speed_and_is_louder_from_higher():
    def drop(h: float) -> tuple[float, float, float]:
        cfg = EnvConfig().evaluation()
        env = Go2Env(cfg, 1, seed=0, num_threads=1)
        env.reset()
        lowest = 0.32  # trunk height at which the default pose's feet touch the floor
        env.engine.set_state(np.arange(1), State(np.array([[0.0, 0.0, lowest + h]]), np.array([[1.0, 0, 0, 0]]),
                                                 np.zeros((1, 3)), np.zeros((1, 3)), go2.DEFAULT_JOINT_POS[None].copy(),
                                                 np.zeros((1, 12))))
        arrays, total = {k: [] for k in synth.LOG_FIELDS}, 0.0
        for _ in range(50):
            total += float(env.step(torch.zeros(1, 12)).cost[0])
            base = np.broadcast_to(env.last_state.base_pos[:, None], (1, 4, 3))
            for k, v in synth.step_log_arrays(env.last_events, env.last_substeps.foot_pos, base).items():
                arrays[k].append(v[0])
        log = synth.ContactLog(DT, **{k: np.concatenate(v) for k, v in arrays.items()})
        return float(log.normal_speed.max()), 10 * math.log10(total), synth.db_proxy(log, mic=QUIET_MIC)

    low, high = drop(0.05), drop(0.20)
    assert high[0] == pytest.approx(FREE_FALL[0.20], rel=0.1) and low[0] < high[0]
    assert high[1] > low[1] + 6.0 and high[2] > low[2] + 6.0  # about 12 dB for twice the speed


def test_a_grazing_touchdown_reads_10_db_below_a_vertical_one():
    vertical = touchdowns(0.5)
    grazing = touchdowns(0.1, tangential=1.5)
    assert synth.db_proxy(log_of(vertical[0], 400), mic=QUIET_MIC) >= synth.db_proxy(
        log_of(grazing[0], 400), mic=QUIET_MIC) + 10.0
    assert energy(*vertical) >= 10 * energy(*grazing)  # the cost: at least 10 dB too


def test_a_shuffle_costs_more_than_a_soft_trot_at_the_same_speed():
    steps, v = 400, 1.0  # 2 s at 1 m/s
    # shuffle: every foot stays on the floor and slides along with the trunk
    shuffle = scripted(np.ones((steps, 4), bool), np.broadcast_to([v, 0.0, 0.0], (steps, 4, 3)).copy())
    # soft trot at 2 Hz: feet planted in stance, 0.3 m/s down and 0.2 m/s forward at touchdown
    trot = touchdowns(0.3, tangential=0.2)
    assert energy(*shuffle) > 3 * energy(*trot)
    assert synth.db_proxy(log_of(shuffle[0], steps), mic=QUIET_MIC) > synth.db_proxy(
        log_of(trot[0], steps), mic=QUIET_MIC) + 1.0


def test_the_scuff_weight_matched_to_the_hard_floor_costs_a_tangential_touchdown_as_the_microphone_hears_it():
    """l4 = scuff_efficiency l2: a touchdown at 1 m/s along the floor reads as far below one at 1 m/s
    along the normal in the cost as at the microphone (-25 dB); with l4 = 0 the cost does not see it."""
    cfg = cost_mod.CostConfig(l4=synth.SURFACES["hard"].scuff_efficiency * CFG.l2)
    normal, scuff = touchdowns(1.0), touchdowns(0.0, tangential=1.0)
    mic = [synth.db_proxy(log_of(ev, 400), mic=QUIET_MIC) for ev, _ in (normal, scuff)]
    cost = [float(cost_mod.substep_energy(cfg, *ev, DT).sum()) for ev in (normal, scuff)]
    expected = 10 * math.log10(synth.SURFACES["hard"].scuff_efficiency)
    assert mic[1] - mic[0] == pytest.approx(expected, abs=0.5)
    assert 10 * math.log10(cost[1] / cost[0]) == pytest.approx(expected, abs=0.5)
    assert energy(*scuff) == 0.0


def test_twice_the_cadence_at_equal_impacts_adds_3_db():
    slow, fast = touchdowns(0.5, period_steps=100), touchdowns(0.5, period_steps=50)
    mic = [synth.db_proxy(log_of(ev, 400), mic=QUIET_MIC) for ev, _ in (slow, fast)]
    assert mic[1] - mic[0] == pytest.approx(10 * math.log10(2), abs=0.5)
    assert 10 * math.log10(energy(*fast) / energy(*slow)) == pytest.approx(10 * math.log10(2), abs=0.5)


# ---------------------------------------------------------------- normalization and constants


def test_normalized_cost_is_dB_linear_and_its_threshold_mapping_is_exact():
    cfg = cost_mod.CostConfig(e_ref=2.0, delta_l_db=20.0)
    assert cfg.normalized(1.0) == 1.0 and cfg.normalized(0.1) == pytest.approx(0.5)  # 10 dB below E_ref
    assert cfg.normalized(1e-3) == 0.0 and cfg.normalized(0.0) == 0.0 and cfg.normalized(5.0) == 1.0
    rng = np.random.default_rng(0)
    mean_cost = 10 ** rng.uniform(-3, 0.5, 5000)  # E_bar / E_ref
    eps = rng.uniform(0, 1, 5000)
    inside = mean_cost <= cfg.threshold(eps)
    assert inside.any() and (~inside).any()
    ok = np.abs(cfg.level(mean_cost) - eps) > 1e-9  # away from equality, where rounding may differ
    np.testing.assert_array_equal((cfg.normalized(mean_cost) <= eps)[ok], inside[ok])
    assert cfg.threshold(1.0) == 1.0 and cfg.threshold(0.0) == pytest.approx(0.01)
    mono = cost_mod.CostConfig(form="monotone")
    assert mono.normalized(0.07) == 0.07 and mono.threshold(0.3) == 0.3  # the old forms: c_hat is the mean


@pytest.mark.parametrize("field, value", [("delta_l_db", 0.0), ("delta_l_db", -3.0), ("e_ref", 0.0),
                                          ("e_ref", -1.0), ("e_ref", float("nan")), ("sigma_vel", float("inf")),
                                          ("l3", float("nan")), ("force_time_s", 0.0)])
def test_bad_constants_are_refused_naming_the_value(field, value):
    with pytest.raises(ConfigError, match=rf"cost\.{field} = {value!r}"):
        cost_mod.CostConfig(**{field: value})


def test_the_pid_error_is_in_normalized_db_units():
    from quietpaw.policy.config import LagrangeConfig
    from quietpaw.learn.lagrange import PIDLagrangian

    cfg = cost_mod.CostConfig(delta_l_db=20.0)
    level = lambda j: torch.from_numpy(cfg.level(j.double().numpy())).float()  # noqa: E731
    eps = torch.tensor([0.1, 0.5, 0.9])
    pid = PIDLagrangian(LagrangeConfig(kp=0.0, ki=1.0, kd=0.0), eps, level)
    # every env 6 dB above its own threshold: the same error, 6/20 = 0.3, whatever its epsilon
    pid.update(torch.from_numpy(cfg.threshold(eps.double().numpy()) * 10 ** 0.6).float())
    np.testing.assert_allclose(pid.integral.numpy(), 0.3, atol=1e-5)
    np.testing.assert_allclose(pid.violation().numpy(), 0.3, atol=1e-5)


@pytest.mark.slow
def test_calibrate_cost_measures_a_reference_energy_and_states_it_in_db(capsys):
    import json

    from quietpaw.cli import main
    from quietpaw.evaluation.calibrate import measure_trot

    ref = measure_trot(seconds=2.0, settle_s=1.0)
    assert ref.energy > 0 and ref.name == "trot"
    assert main(["calibrate-cost", "trot", "--duration", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["e_ref"] > 0 and out["delta_l_db"] == CFG.delta_l_db
    assert out["configured_db"] == pytest.approx(10 * math.log10(out["e_ref"] / CFG.e_ref))
    assert main(["calibrate-cost", "trot", "--delta-l", "-3"]) == 2
    assert "cost.delta_l_db = -3.0" in capsys.readouterr().err
    # every bad value is refused in one line, before any rollout
    for argv, message in ((["trot", "--episodes", "0"], "--episodes 0:"),
                          (["trot", "--duration", "-1"], "--duration -1.0:"),
                          (["trot", "--duration", "nan"], "--duration nan:"), (["trot", "--vx", "nan"], "--vx nan:"),
                          (["nowhere"], "REFERENCE nowhere: not a directory"),
                          (["trot", "--knob", "nowhere"], "--knob nowhere: not a directory")):
        assert main(["calibrate-cost", *argv]) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1


def test_rough_ground_normals_are_the_slope_of_the_height_field():
    from quietpaw.sim.terrain import HeightMap, TerrainConfig

    hm = HeightMap("rough", TerrainConfig())
    rng = np.random.default_rng(1)
    xy = rng.uniform(-10, 10, (200, 2))
    h = 1e-5
    dx = (hm(xy + [h, 0]) - hm(xy - [h, 0])) / (2 * h)
    dy = (hm(xy + [0, h]) - hm(xy - [0, h])) / (2 * h)
    expected = np.stack([-dx, -dy, np.ones_like(dx)], -1)
    expected /= np.linalg.norm(expected, axis=-1, keepdims=True)
    normals = hm.normal(xy)
    assert np.abs(normals[:, :2]).max() > 0.05  # the field is not flat
    np.testing.assert_allclose(normals, expected, atol=1e-4)
    np.testing.assert_array_equal(HeightMap("flat", TerrainConfig()).normal(xy)[:, 2], 1.0)
    # a diverged environment's NaN feet must not crash the batch
    assert np.isfinite(hm.normal(np.array([[np.nan, 1.0]]))).all() and np.isfinite(hm(np.array([[np.inf, 0]]))).all()


def test_measurement_form_replaces_only_a_different_cost_form():
    own = cost_mod.CostConfig(e_ref=3.0)
    assert cost_mod.measured_with(own) is own  # the run's own acoustic constants are kept
    other = cost_mod.measured_with(cost_mod.CostConfig(form="monotone"))
    assert other == cost_mod.CostConfig()  # a monotone-trained policy is measured with the default acoustic cost
    assert cost_mod.measured_with(own, "literal").form == "literal"


def test_the_level_slope_is_the_derivative_of_the_level_down_to_the_zero_of_c_hat():
    cfg = cost_mod.CostConfig()
    j = np.array([0.02, 0.1, 0.5, 2.0])
    h = 1e-6 * j
    numeric = (cfg.level(j + h) - cfg.level(j - h)) / (2 * h)
    np.testing.assert_allclose(cfg.level_slope(j), numeric, rtol=1e-6)
    floor = cfg.threshold(0.0)  # c_hat is 0 below it, whatever epsilon: the slope stops growing there
    assert cfg.level_slope(0.0) == cfg.level_slope(floor / 10) == cfg.level_slope(floor)
    np.testing.assert_array_equal(cost_mod.CostConfig(form="monotone").level_slope(j), np.ones(4))


def test_the_energy_splits_into_its_impact_force_slide_and_scuff_terms():
    """A touchdown at 1 m/s down and 0.4 m/s along the floor, then 0.1 s of sliding at 0.5 m/s with
    50 N above the stance share: each term sees only its own event and the terms add up to the energy."""
    steps = 1 + round(0.1 / DT)
    contact = np.zeros((steps + 1, 4), bool)
    contact[1:, 0] = True
    vel = np.zeros((steps + 1, 4, 3))
    vel[0, 0] = [0.4, 0.0, -1.0]
    vel[2:, 0] = [0.5, 0.0, 0.0]
    force = np.zeros((steps + 1, 4))
    force[2:, 0] = MASS * cost_mod.GRAVITY / 2 + 50.0
    ev, c = scripted(contact, vel, force)
    cfg = cost_mod.CostConfig(l4=0.01)
    terms = {k: float(v.sum()) for k, v in cost_mod.substep_energy_terms(cfg, ev, c, DT).items()}
    assert terms["impact"] == pytest.approx(cfg.l2 * 1.0 / cfg.sigma_vel)
    held = (steps - 1) * DT
    assert terms["force"] == pytest.approx(cfg.l1 * held / cfg.force_time_s)
    assert terms["slide"] == pytest.approx(cfg.l3 * (0.25 / cfg.sigma_vel) * held / cfg.slide_time_s)
    assert terms["scuff"] == pytest.approx(cfg.l4 * 0.16 / cfg.sigma_vel)
    assert sum(terms.values()) == pytest.approx(float(cost_mod.substep_energy(cfg, ev, c, DT).sum()))


def test_a_speed_reference_puts_epsilon_at_the_same_level_below_the_reference_at_every_speed():
    from quietpaw.task.cost import FootEvents, step_cost

    cfg = cost_mod.CostConfig(reference="speed", e_ref=0.4, ref_exponent=1.75, ref_floor_mps=0.3, delta_l_db=10.0)
    speeds = np.array([0.0, 0.3, 0.5, 1.0, 2.0])
    ref = cfg.reference_energy(speeds)
    assert ref[0] == ref[1] == pytest.approx(0.4 * 0.3 ** 1.75)  # standing and turning: the floor's
    assert ref[3] == pytest.approx(0.4) and ref[4] / ref[3] == pytest.approx(2 ** 1.75)
    # one touchdown at u per policy step, at each speed: c_t = E_t / E_ref(v)
    n, S = speeds.size, 4
    u = np.zeros((n, S, 4))
    u[:, 0, 0] = 0.5
    zero = np.zeros((n, S, 4))
    ev = FootEvents(u, zero, zero, zero, zero, u > 0)
    c_speed, _ = step_cost(cfg, ev, u > 0, zero, 0.005, speeds)
    energy = cfg.l2 * 0.25 / cfg.sigma_vel
    assert c_speed == pytest.approx(energy / ref)
    constant = cost_mod.CostConfig(e_ref=0.4, delta_l_db=10.0)  # one E_ref: the same energy reads the same everywhere
    c_const, _ = step_cost(constant, ev, u > 0, zero, 0.005, speeds)
    assert c_const == pytest.approx(np.full(n, energy / 0.4))
    # a gait x dB under the reference at its own speed has c_hat 1 - x / dL, whatever the speed
    for x_db in (2.0, 5.0, 9.0):
        c_hat = cfg.normalized(10 ** (-x_db / 10) * np.ones(n))
        assert c_hat == pytest.approx(np.full(n, 1 - x_db / 10.0))


def test_an_unknown_reference_is_refused_in_one_line():
    with pytest.raises(ConfigError,
                       match=r"^cost\.reference = 'fast': expected one of \['constant', 'speed', 'achieved'\]$"):
        cost_mod.CostConfig(reference="fast")
