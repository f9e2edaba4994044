"""The Go2 environment on real MuJoCo physics: standing, impacts, the noise cost, resets."""

import mujoco
import numpy as np
import pytest
import torch

from quietpaw.config import ConfigError
from quietpaw.robots.go2 import DEFAULT_JOINT_POS, JOINT_NAMES
from quietpaw.sim import go2
from quietpaw.sim.engine import State
from quietpaw.sim.mujoco_batch import MujocoBatchEngine
from quietpaw.task import commands as C
from quietpaw.task import cost as cost_mod
from quietpaw.task import randomization
from quietpaw.task.config import EnvConfig
from quietpaw.task.env import Go2Env


def quiet_cfg(**kw) -> EnvConfig:
    cfg = EnvConfig(**kw).evaluation()
    return cfg


def standing_state(n: int, height: float) -> State:
    z = np.zeros((n, 3))
    return State(np.tile([0.0, 0.0, height], (n, 1)), np.tile([1.0, 0, 0, 0], (n, 1)), z, z.copy(),
                 np.tile(DEFAULT_JOINT_POS, (n, 1)), np.zeros((n, 12)))


def test_standing_go2_stays_up_and_feet_carry_its_weight():
    eng = MujocoBatchEngine(go2.SimConfig(), 2, num_threads=1)
    eng.set_state(np.arange(2), standing_state(2, 0.33))
    targets = np.tile(DEFAULT_JOINT_POS, (2, 1))
    forces = []
    for _ in range(250):  # 5 s at 50 Hz
        sub = eng.step(targets)
        forces.append(sub.contact_force.sum(axis=2).mean(axis=1))
    st = eng.state()
    assert (st.base_pos[:, 2] > 0.22).all()
    up = np.abs(st.base_quat[:, 0]) ** 2 - np.sum(st.base_quat[:, 1:3] ** 2, axis=1)  # cos of tilt-ish
    assert (up > 0.95).all()
    weight = eng.mass * 9.81
    mean_force = np.mean(forces[-25:], axis=0)  # last 0.5 s
    np.testing.assert_allclose(mean_force, weight, rtol=0.03)
    assert sub.contact[:, -1].all()


def drop_cost(extra_height: float) -> tuple[float, float]:
    """Impact cost of dropping the robot (the largest substep cost in the first second)
    and the largest impact speed."""
    cfg = quiet_cfg()
    cfg.init_height = 0.32 + extra_height  # feet touch at 0.32 m
    env = Go2Env(cfg, 1, seed=0, num_threads=1)
    env.reset()
    costs, speeds = [], []
    for _ in range(50):
        env.step(torch.zeros(1, 12))
        costs.append(env.last_substep_cost.max())
        speeds.append(env.last_events.normal_speed.max())
    return float(np.max(costs)), float(np.max(speeds))


@pytest.mark.slow
def test_higher_drop_costs_strictly_more_and_impact_speed_matches_free_fall():
    low_cost, low_speed = drop_cost(0.05)
    high_cost, high_speed = drop_cost(0.20)
    assert high_cost > low_cost
    # touchdown speed of a free fall from that height
    assert high_speed == pytest.approx(np.sqrt(2 * 9.81 * 0.20), rel=0.1)
    assert low_speed < high_speed


def test_monotone_cost_rises_with_force_and_impact_speed_and_is_bounded():
    cfg = cost_mod.CostConfig(form="monotone")
    f = np.linspace(0, 600, 121)
    on = np.ones((f.size, 4), dtype=bool)
    by_force = cost_mod.substep_cost(cfg, np.repeat(f[:, None], 4, 1), on, np.zeros((f.size, 4)))
    assert np.all(np.diff(by_force) >= 0) and by_force[-1] > by_force[0]
    v = np.linspace(0, 5, 101)
    by_speed = cost_mod.substep_cost(cfg, np.zeros((v.size, 4)), np.ones((v.size, 4), bool),
                                     np.repeat(v[:, None], 4, 1))
    assert np.all(np.diff(by_speed) >= 0)
    assert np.all(np.diff(by_speed[v <= 3.0]) > 0)  # strictly rising over realistic speeds
    rng = np.random.default_rng(0)
    F, V = rng.uniform(0, 2000, (1000, 4)), rng.uniform(0, 20, (1000, 4))
    for form in ("monotone", "literal"):
        c = cost_mod.substep_cost(cost_mod.CostConfig(form=form), F, rng.uniform(size=(1000, 4)) < 0.5, V)
        assert c.min() >= 0 and c.max() <= 1
    # the literal (as printed) form falls as force grows
    lit = cost_mod.substep_cost(cost_mod.CostConfig(form="literal"), np.repeat(f[:, None], 4, 1), on,
                                np.zeros((f.size, 4)))
    assert np.all(np.diff(lit) <= 0) and lit[0] > lit[-1]


@pytest.mark.slow
def test_same_seed_same_trajectory_other_seed_differs():
    def run(seed):
        env = Go2Env(EnvConfig(), 4, seed=seed, num_threads=1)
        obs, _ = env.reset()
        g = torch.Generator().manual_seed(0)
        out = [obs]
        for _ in range(30):
            out.append(env.step(torch.randn(4, 12, generator=g) * 0.5).obs)
        return torch.stack(out)

    a, b, c = run(3), run(3), run(4)
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)


def test_injected_nan_resets_only_that_environment():
    env = Go2Env(quiet_cfg(), 4, seed=0, num_threads=1)
    env.reset()
    for _ in range(5):
        env.step(torch.zeros(4, 12))
    env.engine._qpos[2, 7] = np.nan
    s = env.step(torch.zeros(4, 12))
    assert s.info["diverged"] == 1
    assert s.done.tolist() == [False, False, True, False]
    assert env.episode_steps.tolist() == [6, 6, 0, 6]
    assert torch.isfinite(s.obs).all() and torch.isfinite(s.reward).all() and torch.isfinite(s.cost).all()
    s = env.step(torch.zeros(4, 12))
    assert s.info["diverged"] == 0 and not s.done.any()


def test_observation_layout_shapes_and_values():
    env = Go2Env(quiet_cfg(), 8, seed=1, num_threads=1)
    obs, critic = env.reset()
    assert obs.shape == (8, env.num_obs) and critic.shape == (8, env.num_critic_obs)
    assert sum(n for _, n in env.obs_layout) == env.num_obs == 56
    assert [name for name, _ in env.obs_layout] == ["projected_gravity", "base_ang_vel", "command", "joint_pos",
                                                     "joint_vel", "last_action", "gait_clock"]
    for _ in range(10):
        s = env.step(torch.zeros(8, 12))
    sl, start = {}, 0
    for name, size in env.obs_layout:
        sl[name] = slice(start, start + size)
        start += size
    o = s.obs.numpy()
    np.testing.assert_allclose(np.linalg.norm(o[:, sl["projected_gravity"]], axis=1), 1.0, atol=1e-5)
    assert (o[:, sl["projected_gravity"]][:, 2] < -0.9).all()  # standing upright
    assert np.abs(o[:, sl["gait_clock"]]).max() <= 1.0
    st = env.engine.state()
    np.testing.assert_allclose(o[:, sl["joint_pos"]], st.joint_pos - DEFAULT_JOINT_POS, atol=1e-6)
    # the critic sees the actor's observation first, then the privileged terms
    np.testing.assert_allclose(s.critic_obs[:, :env.num_obs], s.obs)
    cmd = o[:, sl["command"]]
    cc = env.cfg.commands
    assert ((cmd[:, C.VX] >= cc.vx[0]) & (cmd[:, C.VX] <= cc.vx[1])).all()
    assert ((cmd[:, C.FREQ] >= cc.gait_frequency[0]) & (cmd[:, C.FREQ] <= cc.gait_frequency[1])).all()
    assert np.allclose(cmd[:, C.PHASE:C.BOUND + 1], [0.5, 0.0, 0.0])  # trot


def test_trot_clock_pairs_diagonal_feet():
    env = Go2Env(quiet_cfg(), 2, seed=0, num_threads=1)
    env.reset()
    env.fix_commands(1.0)
    s = env.step(torch.zeros(2, 12))
    clock = s.obs[:, -4:].numpy()  # FL, FR, RL, RR
    np.testing.assert_allclose(clock[:, 0], clock[:, 3], atol=1e-6)
    np.testing.assert_allclose(clock[:, 1], clock[:, 2], atol=1e-6)
    np.testing.assert_allclose(clock[:, 0], -clock[:, 1], atol=1e-6)  # half a cycle apart
    assert np.allclose(s.obs[:, 6], 1.0)  # vx command


@pytest.mark.slow
def test_rough_heightmap_matches_the_simulated_ground():
    cfg = quiet_cfg(terrain="rough")
    eng = MujocoBatchEngine(cfg.sim, 1, "rough", cfg.rough, num_threads=1)
    rng = np.random.default_rng(0)
    xy = rng.uniform(-5, 5, (20, 2))
    pnt = np.column_stack([xy, np.full(20, 2.0)])
    dist, geom = eng.batch.ray(pnt, np.tile([0.0, 0.0, -1.0], (20, 1)))
    ground = 2.0 - dist[0]
    assert (geom[0] == eng.index.floor_geom).all()
    np.testing.assert_allclose(eng.ground_height(xy[None])[0], ground, atol=0.01)
    assert np.ptp(ground) > 0.02  # it is really rough


@pytest.mark.slow
def test_rough_spawns_leave_a_whole_episode_at_the_fastest_command_on_the_field():
    """Off the heightfield there is no ground: every spawn must be an episode's walk from its edge."""
    from quietpaw.sim.terrain import TerrainConfig

    cfg = EnvConfig(terrain="rough")
    env = Go2Env(cfg, 64, seed=0, num_threads=1)
    env.reset()
    xy = env.engine.state().base_pos[:, :2]
    half = cfg.rough.size_m / 2
    assert (np.abs(xy).max(axis=0) + cfg.reach_m < half).all()
    assert np.ptp(xy[:, 0]) > 1.0  # still spread out
    assert cfg.reach_m == pytest.approx(20.0 * np.hypot(2.25, 0.4))
    with pytest.raises(ConfigError, match=r"rough.size_m = 40 m.*at least 93.4 m"):
        EnvConfig(terrain="rough", rough=TerrainConfig(size_m=40.0))
    EnvConfig(terrain="flat", rough=TerrainConfig(size_m=40.0))  # flat ground has no edge


@pytest.mark.slow
def test_bad_config_values_raise_clear_errors():
    with pytest.raises(ConfigError, match="-3"):
        Go2Env(EnvConfig(), -3)
    with pytest.raises(ConfigError, match="lava"):
        EnvConfig(terrain="lava")
    with pytest.raises(ConfigError, match="steel"):
        cost_mod.CostConfig(form="steel")
    with pytest.raises(ValueError, match="1.5"):
        Go2Env(quiet_cfg(), 1, num_threads=1).set_gait_reward_scales({"feet_clearance": 1.5})
    with pytest.raises(ValueError, match="orientation"):
        Go2Env(quiet_cfg(), 1, num_threads=1).set_gait_reward_scales({"orientation": 0.5})
    env = Go2Env(quiet_cfg(), 2, num_threads=1)
    env.reset()
    with pytest.raises(ValueError, match=r"\(2, 12\)"):
        env.step(torch.zeros(3, 12))


def test_command_curriculum_widens_only_after_good_tracking():
    cc = C.CommandConfig(curriculum_episodes=4)
    sampler = C.CommandSampler(cc, np.random.default_rng(0))
    assert sampler.vx_range == cc.curriculum_start_vx
    assert sampler.sample(2000)[:, C.VX].max() <= cc.curriculum_start_vx[1]
    four = np.arange(4)
    sampler.record_episodes(four, np.array([0.9, 0.2, 0.3, 0.4]))  # mean 0.45: stays
    assert sampler.vx_range == cc.curriculum_start_vx
    sampler.record_episodes(four[:2], np.array([0.8, 0.75]))
    sampler.record_episodes(four[2:], np.array([0.9, 0.7]))  # mean 0.79 over 4 episodes: widens
    assert sampler.vx_range == (cc.vx[0], cc.curriculum_start_vx[1] + cc.curriculum_step)
    for _ in range(20):
        sampler.record_episodes(four, np.ones(4))
    assert sampler.vx_range == cc.vx  # never beyond the configured range


def test_command_curriculum_judges_only_the_environments_at_or_above_its_epsilon():
    cc = C.CommandConfig(curriculum_episodes=4, curriculum_epsilon=0.5)
    sampler = C.CommandSampler(cc, np.random.default_rng(0))
    sampler.set_judged(np.linspace(0.0, 1.0, 8))  # environments 4..7 have epsilon >= 0.5
    ids = np.arange(8)
    # the constrained half walks slowly (kernel 0.3), the free half tracks (0.9): the mean over all
    # eight (0.6) would hold the range, the free half's (0.9) widens it
    sampler.record_episodes(ids, np.array([0.3] * 4 + [0.9] * 4))
    assert sampler.vx_range[1] == cc.curriculum_start_vx[1] + cc.curriculum_step
    # the constrained half alone never counts, however well it tracks
    for _ in range(3):
        sampler.record_episodes(ids[:4], np.ones(4))
    assert sampler.vx_range[1] == cc.curriculum_start_vx[1] + cc.curriculum_step
    sampler.record_episodes(ids[4:], np.array([0.2, 0.2, 0.3, 0.3]))  # the free half tracks badly: holds
    assert sampler.vx_range[1] == cc.curriculum_start_vx[1] + cc.curriculum_step
    # one fixed epsilon below the threshold (an Oracle at 0.2), or none: every episode counts
    for eps in (np.full(4, 0.2), np.full(4, np.nan)):
        fixed = C.CommandSampler(cc, np.random.default_rng(0))
        fixed.set_judged(eps)
        fixed.record_episodes(np.arange(4), np.full(4, 0.9))
        assert fixed.vx_range[1] == cc.curriculum_start_vx[1] + cc.curriculum_step
    with pytest.raises(ConfigError, match=r"commands.curriculum_epsilon.*1.5"):
        C.CommandConfig(curriculum_epsilon=1.5)


def test_env_config_gives_the_action_mapping_and_command_defaults_the_export_writes():
    from quietpaw.deploy.export import env_contract

    cfg = EnvConfig(action_scale=0.3, hip_scale=0.5)
    hips = [i for i, n in enumerate(JOINT_NAMES) if n.endswith("_hip_joint")]
    assert np.allclose(cfg.joint_action_scale[hips], 0.15) and np.allclose(np.delete(cfg.joint_action_scale, hips), 0.3)
    env = Go2Env(cfg, 2, num_threads=1)
    try:
        assert np.array_equal(env.action_scale, cfg.joint_action_scale)
        env.fix_commands(0.0)
        assert np.array_equal(env.commands[0], cfg.command_defaults)  # standing still, mid-range gait
    finally:
        env.close()
    fixed = env_contract(cfg)
    assert fixed["action_scale"] == cfg.joint_action_scale.tolist()
    assert fixed["command_defaults"] == cfg.command_defaults.tolist() and fixed["control_dt"] == cfg.policy_dt


def test_kinematics_of_a_tilted_moving_trunk():
    from quietpaw.task.kinematics import Kinematics, feet_in_yaw_frame

    half = np.pi / 4  # 90 degrees of yaw, then the trunk 0.3 m above a flat ground at 0.1 m
    st = State(np.array([[1.0, 2.0, 0.4]]), np.array([[np.cos(half), 0.0, 0.0, np.sin(half)]]),
               np.array([[1.0, 0.0, 0.5]]), np.zeros((1, 3)), np.zeros((1, 12)), np.zeros((1, 12)))
    kin = Kinematics.of(st, lambda xy: np.full(xy.shape[:-1], 0.1))
    np.testing.assert_allclose(kin.gravity_b, [[0.0, 0.0, -1.0]], atol=1e-12)  # yaw does not tilt
    np.testing.assert_allclose(kin.lin_vel_b, [[0.0, -1.0, 0.5]], atol=1e-12)  # world +x is the body's -y
    np.testing.assert_allclose(kin.base_height, [0.3])
    feet = np.array([[[1.0, 2.5, 0.0], [2.0, 2.0, 0.0], [1.0, 2.0, 0.0], [1.0, 1.0, 0.0]]])
    np.testing.assert_allclose(feet_in_yaw_frame(st, feet), [[[0.5, 0.0], [0.0, -1.0], [0.0, 0.0], [-1.0, 0.0]]],
                               atol=1e-12)


@pytest.mark.slow
def test_standing_under_a_walking_command_ends_the_episode_as_a_stall_after_stall_s():
    """Zero actions hold the default pose: the robot stands. Under 1 m/s it stalls after stall_s
    (a terminal, not a time-out, so the trainer gives it the fall cost); under 0.1 m/s, below
    stall_min_speed, it never does; the evaluation config has no stalls."""
    cfg = EnvConfig(stall_s=1.0)
    cfg.randomization.enabled = False
    cfg.observation.noise = False
    env = Go2Env(cfg, 2, seed=0, num_threads=1)
    env.reset()
    env.fix_commands(np.array([1.0, 0.1]))
    steps = round(1.0 / env.dt)
    for k in range(steps - 1):
        s = env.step(torch.zeros(2, 12))
        assert not s.done.any(), f"ended at step {k + 1}, before stall_s"
    s = env.step(torch.zeros(2, 12))
    assert s.done.tolist() == [True, False] and not s.time_out.any() and not s.info["fell"].any()
    assert s.info["episode"]["stall"] == 1.0 and s.info["episode"]["fall"] == 0.0
    assert cfg.evaluation().stall_s == 0.0
    still = Go2Env(cfg.evaluation(), 1, seed=0, num_threads=1)
    still.reset()
    still.fix_commands(1.0)
    assert not any(bool(still.step(torch.zeros(1, 12)).done[0]) for _ in range(3 * steps))
    with pytest.raises(ConfigError, match="stall_fraction"):
        EnvConfig(stall_fraction=0.0)


def test_configs_saved_before_stalls_load_without_them():
    from quietpaw.config import from_dict, to_dict

    saved = {k: v for k, v in to_dict(EnvConfig()).items() if k != "stall_s"}
    assert from_dict(EnvConfig, saved).stall_s == 0.0 and EnvConfig().stall_s > 0


@pytest.mark.slow
def test_elliptic_cone_environments_step_as_a_model_compiled_with_that_cone(monkeypatch):
    """randomize(elliptic_cone) gives those environments exactly the physics of a scene_mjx
    compiled with the elliptic cone (and its solver iterations), as `sim.cone = "elliptic"` does for
    all; the others stay pyramidal."""

    def walk(eng: MujocoBatchEngine) -> np.ndarray:
        eng.set_state(np.arange(eng.num_envs), standing_state(eng.num_envs, 0.30))
        for k in range(60):  # a 3 Hz joint wave: feet lift, land and slide
            wave = 0.3 * np.sin(2 * np.pi * 3 * k * 0.02 + np.arange(12))
            eng.step(np.tile(DEFAULT_JOINT_POS + wave, (eng.num_envs, 1)))
        return eng.state().joint_pos

    mixed = MujocoBatchEngine(go2.SimConfig(), 2, num_threads=1)
    mixed.randomize(np.arange(2), {"elliptic_cone": np.array([True, False])})
    q_mixed = walk(mixed)
    pyramidal = walk(MujocoBatchEngine(go2.SimConfig(), 1, num_threads=1))
    everywhere = walk(MujocoBatchEngine(go2.SimConfig(cone="elliptic"), 1, num_threads=1))  # sim.cone

    load = go2.load_spec

    def load_elliptic(scene):
        spec = load(scene)
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        return spec

    monkeypatch.setattr(go2, "load_spec", load_elliptic)
    monkeypatch.setitem(go2.SCENE_SOLVER, "mjx", go2.ELLIPTIC_SOLVER)
    elliptic = walk(MujocoBatchEngine(go2.SimConfig(), 1, num_threads=1))
    np.testing.assert_allclose(q_mixed[0], elliptic[0], atol=1e-9)
    np.testing.assert_allclose(q_mixed[1], pyramidal[0], atol=1e-9)
    np.testing.assert_allclose(everywhere[0], elliptic[0], atol=1e-9)
    assert np.abs(q_mixed[0] - q_mixed[1]).max() > 1e-2  # the cone matters for this motion


def test_elliptic_cone_share_is_drawn_per_environment_and_only_when_asked():
    rng = np.random.default_rng(0)
    cfg = randomization.RandomizationConfig(elliptic_cone_share=0.25)
    drawn = randomization.sample_static(cfg, 20000, rng)["elliptic_cone"]
    assert abs(drawn.mean() - 0.25) < 0.01
    # at the default 0 nothing is drawn: the random stream (and every run made before) is unchanged
    plain = randomization.sample_static(randomization.RandomizationConfig(), 5, np.random.default_rng(1))
    assert "elliptic_cone" not in plain
    env = Go2Env(EnvConfig(randomization=randomization.RandomizationConfig(elliptic_cone_share=1.0)), 3,
                 num_threads=1)
    assert (env.engine.batch.expand("opt.cone") == mujoco.mjtCone.mjCONE_ELLIPTIC).all()
    assert (env.engine.batch.expand("opt.iterations") >= go2.ELLIPTIC_SOLVER[0]).all()
    with pytest.raises(ConfigError, match="elliptic_cone_share.*1.5"):
        randomization.RandomizationConfig(elliptic_cone_share=1.5)


def test_an_achieved_speed_reference_divides_by_the_reference_at_the_walked_speed():
    """Commanded 1 m/s, stepping in place: reference "speed" divides E_t by E_ref(1 m/s) at every step,
    "achieved" by E_ref at the trunk's speed, smoothed over 0.5 s from the command at the episode's start
    and floored at ref_floor_mps. Same seed and actions, so the same physics and the same E_t."""
    from quietpaw.robots.go2 import NUM_JOINTS

    n, steps = 2, 100
    actions = torch.from_numpy(np.random.default_rng(3).uniform(-0.3, 0.3, (steps, n, NUM_JOINTS)).astype(np.float32))
    runs = {}
    for name, reference in (("speed", "speed"), ("achieved", "achieved"), ("held", "achieved")):
        cfg = quiet_cfg()
        cfg.cost = cost_mod.CostConfig(reference=reference, e_ref=0.44, ref_exponent=1.75, ref_floor_mps=0.3)
        env = Go2Env(cfg, n, seed=0, num_threads=1)
        env.fix_commands(1.0)
        env.reset()
        costs = []
        for k, a in enumerate(actions):
            if name == "held":  # the curriculum holds the commanded speed for the first half
                env.set_commanded_reference(k < steps // 2)
            costs.append(env.step(a).cost.numpy().astype(np.float64))
        runs[name] = np.array(costs), env
    c_speed, c_achieved, c_held = runs["speed"][0], runs["achieved"][0], runs["held"][0]
    # held: the commanded speed's reference, then the walked one, which kept smoothing meanwhile
    np.testing.assert_allclose(c_held[: steps // 2], c_speed[: steps // 2], rtol=1e-12)
    np.testing.assert_allclose(c_held[steps // 2:], c_achieved[steps // 2:], rtol=1e-12)
    assert (c_speed > 0).mean() > 0.5  # stepping in place makes noise
    walked = runs["achieved"][1].walked_speed
    assert (walked < 0.3).all()  # it barely moves: by the end the reference reads the floor
    ratio = (1.0 / 0.3) ** 1.75  # E_ref(1 m/s) / E_ref(floor)
    live = c_speed[-10:] > 0
    np.testing.assert_allclose(c_achieved[-10:][live] / c_speed[-10:][live], ratio, rtol=1e-5)
    # on the first step the smoothed speed starts at the command: both read nearly the same reference
    assert c_achieved[0] == pytest.approx(c_speed[0], rel=0.2, abs=1e-9)
