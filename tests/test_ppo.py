"""PPO-Lagrangian: per-env Lagrangian advantage, GAE, value regression on the real Go2 task, bootstrapping."""

import math

import pytest
import torch

from quietpaw.policy.actor_critic import ActorCritic
from quietpaw.policy.conditioning import CONDITIONINGS
from quietpaw.config import ConfigError
from quietpaw.policy.config import LagrangeConfig, PPOConfig, make_train_config
from quietpaw.learn.ppo_lagrangian import PPOLagrangian, kl_target, lagrangian_advantage, standardize
from quietpaw.learn.storage import RolloutStorage, _gae, bootstrap, explained_variance
from quietpaw.learn.trainer import Trainer
from quietpaw.task.config import EnvConfig
from quietpaw.task.env import Go2Env
from quietpaw.task.rewards import RewardConfig

from tiny import NET


def test_lagrangian_advantage_uses_each_environments_own_multiplier():
    gen = torch.Generator().manual_seed(0)
    a_r, a_c = torch.randn(6, 3, generator=gen), torch.randn(6, 3, generator=gen)
    lam = torch.tensor([0.0, 1.0, 4.0])
    adv = lagrangian_advantage(a_r, a_c, lam)
    for i in range(3):
        torch.testing.assert_close(adv[:, i], (a_r[:, i] - lam[i] * a_c[:, i]) / (1 + lam[i]))
    torch.testing.assert_close(adv[:, 0], a_r[:, 0])  # lambda 0: the reward advantage alone


def test_the_multiplier_weighs_standardized_advantages_whatever_the_cost_scale():
    """The cost's unit must not set the trade-off: scaling A_c by 100 leaves the update's
    advantage unchanged, and at lambda 1 reward and cost weigh the same."""
    gen = torch.Generator().manual_seed(1)
    a_r, a_c = 0.05 * torch.randn(24, 8, generator=gen), torch.randn(24, 8, generator=gen)
    lam = torch.full((8,), 1.0)
    small = lagrangian_advantage(standardize(a_r), standardize(a_c), lam)
    large = lagrangian_advantage(standardize(a_r), standardize(100.0 * a_c), lam)
    torch.testing.assert_close(small, large)
    weight_r = torch.corrcoef(torch.stack([small.flatten(), a_r.flatten()]))[0, 1]
    weight_c = -torch.corrcoef(torch.stack([small.flatten(), a_c.flatten()]))[0, 1]
    assert abs(weight_r - weight_c) < 0.1 and weight_r > 0.6  # equal shares; raw A_c would dominate


def test_the_level_gradient_gives_a_quiet_env_the_cost_push_of_a_loud_one():
    """Raw cost advantages scale with the gait's energy; times d level / dJ (1/J for the acoustic cost)
    every env's standardized A_c has the same spread, so a quiet slow env's constraint is not drowned
    out by a loud fast one's in the batch standardization."""
    from quietpaw.task.config import CostConfig

    gen = torch.Generator().manual_seed(2)
    energy = torch.tensor([0.01, 0.1, 1.0])  # J_i: 0.5, 1 and 2 m/s gaits, 10 dB apart
    a_c = energy * torch.randn(4096, 3, generator=gen)
    slope = torch.from_numpy(CostConfig().level_slope(energy.double().numpy())).float()
    raw, scaled = standardize(a_c).std(0), standardize(a_c * slope).std(0)
    assert raw[0] < 0.02 * raw[2]  # without it the quiet env has ~1 % of the loud one's push
    torch.testing.assert_close(scaled / scaled.mean(), torch.ones(3), atol=0.05, rtol=0)


@pytest.mark.slow
def test_the_trainer_scales_cost_advantages_by_its_own_smoothed_cost():
    cfg = make_train_config("cncp", num_envs=4, network=NET, torch_threads=1, physics_threads=1)
    env = Go2Env(cfg.env, cfg.num_envs, seed=3, num_threads=1)
    try:
        trainer = Trainer(cfg, env)
        trainer.iterate(0)
        j = trainer.lagrange.cost
        torch.testing.assert_close(trainer.cost_scale(),
                                   torch.from_numpy(cfg.env.cost.level_slope(j.double().numpy())).float())
        trainer.cfg = make_train_config("cncp", num_envs=4, network=NET, lagrange=LagrangeConfig(level_gradient=False))
        assert torch.equal(trainer.cost_scale(), torch.ones(4))
    finally:
        env.close()


def test_a_config_saved_before_the_level_gradient_loads_as_it_was_trained():
    from quietpaw.config import from_dict, to_dict
    from quietpaw.policy.config import TrainConfig

    saved = to_dict(make_train_config("cncp"))
    assert saved["lagrange"].pop("level_gradient") is True  # new runs have it
    assert from_dict(TrainConfig, saved).lagrange.level_gradient is False


def bandit_update(lagrange: list[float], cost_scale: list[float] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Two envs (eps 0 and 1, CONC actor) where both reward and cost equal the first action;
    returns that action's mean per env before and after one update (with `cost_scale` on each env's A_c)."""
    torch.manual_seed(0)
    m = ActorCritic(CONDITIONINGS["concat"], 4, 4, 12, NET, 1.0, False)
    eps, obs, zeros = torch.tensor([0.0, 1.0]), torch.zeros(2, 4), torch.zeros(2)
    no = torch.zeros(2, dtype=torch.bool)
    st = RolloutStorage(256, 2, 4, 4, 12, eps)
    with torch.no_grad():
        for _ in range(256):
            dist = m.distribution(obs, eps)
            a = dist.sample()
            st.add(obs, obs, a, dist.log_prob(a).sum(-1), dist.mean, dist.stddev, a[:, 0], a[:, 0], no, no,
                   zeros, zeros)
        st.compute_returns(zeros, zeros, gamma=0.0, gae_lambda=0.95)  # advantage = the action itself
        before = m.distribution(obs, eps).mean[:, 0]
    cfg = PPOConfig(num_minibatches=1, entropy_coef=0.0, schedule="fixed", learning_rate=3e-3)
    PPOLagrangian(m, cfg).update(st, torch.tensor(lagrange), torch.Generator().manual_seed(0),
                                 None if cost_scale is None else torch.tensor(cost_scale))
    with torch.no_grad():
        return before, m.distribution(obs, eps).mean[:, 0]


@pytest.mark.slow
def test_update_follows_each_environments_lagrangian_advantage():
    before, after = bandit_update([0.0, 0.0])
    assert (after > before).all()  # lambda 0 everywhere: maximize the reward, a0 up in both envs
    before, after = bandit_update([0.0, 10.0])
    assert after[0] > before[0]  # env 0 (lambda 0) still pushes a0 up
    assert after[1] < before[1]  # env 1: (A_r - 10 A_c) / 11 < 0, its cost wins and a0 goes down
    before, after = bandit_update([0.0, 10.0], cost_scale=[1.0, 1e-3])
    assert after[1] > before[1]  # env 1's cost advantages scaled to ~0 before standardizing: its reward wins


def test_gae_matches_hand_computation_and_stops_at_dones():
    r = torch.tensor([[1.0], [2.0], [3.0]])
    v = torch.tensor([[0.5], [1.0], [1.5]])
    done = torch.tensor([[False], [True], [False]])
    adv, ret = _gae(r, v, torch.tensor([2.0]), done, gamma=0.9, gae_lambda=0.5)
    d2 = 3.0 + 0.9 * 2.0 - 1.5
    d1 = 2.0 - 1.0  # episode ended at t=1: no bootstrap from t=2
    d0 = 1.0 + 0.9 * 1.0 - 0.5
    expected = torch.tensor([[d0 + 0.45 * d1], [d1], [d2]])
    torch.testing.assert_close(adv, expected)
    torch.testing.assert_close(ret, expected + v)


def test_adaptive_kl_schedule_moves_the_learning_rate_towards_the_target():
    m = ActorCritic(CONDITIONINGS["none"], 4, 4, 12, NET, 1.0, False)
    ppo = PPOLagrangian(m, PPOConfig(learning_rate=1e-3, desired_kl=0.01))
    ppo._adapt_learning_rate(0.05)
    assert ppo.learning_rate == pytest.approx(1e-3 / 1.5)
    ppo._adapt_learning_rate(0.001)
    ppo._adapt_learning_rate(0.001)
    assert ppo.learning_rate == pytest.approx(1.5e-3)
    assert all(g["lr"] == ppo.learning_rate for g in ppo.optimizer.param_groups)
    ppo._adapt_learning_rate(0.01)  # on target: unchanged
    assert ppo.learning_rate == pytest.approx(1.5e-3)
    ppo.desired_kl = 0.004  # the annealed target (`kl_target`) rules, not the config's
    ppo._adapt_learning_rate(0.01)
    assert ppo.learning_rate == pytest.approx(1e-3)


def test_the_kl_target_falls_geometrically_over_its_window():
    cfg = PPOConfig(desired_kl=0.01, desired_kl_end=0.0025, kl_anneal=(0.5, 1.0))
    targets = [kl_target(cfg, k, 100) for k in (0, 50, 75, 100)]
    assert targets == pytest.approx([0.01, 0.01, 0.005, 0.0025])  # halfway through the window: the geometric mean
    assert kl_target(PPOConfig(desired_kl=0.02), 99, 100) == 0.02  # no end: the target throughout
    with pytest.raises(ConfigError, match=r"ppo.kl_anneal = \(0.9, 0.5\): expected two fractions of the run"):
        PPOConfig(desired_kl_end=0.001, kl_anneal=(0.9, 0.5))


# The paper's cost normalization (one E_ref for every speed, 20 dB of span; the TrainConfig defaults) rather than
# the cpu preset's tight one (E_ref(v) a few dB above a trained gait, 10 dB): under it an untrained policy's
# epsilon 1 is within its bound and its per-step costs are small, as the two tests below assume.
LOOSE = EnvConfig(rewards=RewardConfig(sigma_neg=0.05))


def value_losses(trainer: Trainer) -> tuple[float, float]:
    st = trainer.storage
    eps = st.epsilon.expand(st.num_steps, -1).flatten()
    with torch.no_grad():
        v_r, v_c = trainer.model.values(st.critic_obs.flatten(0, 1), eps)
    return (float((v_r - st.reward_returns.flatten()).square().mean()),
            float((v_c - st.cost_returns.flatten()).square().mean()))


@pytest.mark.slow
def test_updates_on_the_real_go2_task_reduce_the_value_losses():
    # fall_cost 0: the regression is checked on the plain cost stream (falls add a large
    # constant target that one update cannot fit)
    cfg = make_train_config("cncp", num_envs=8, iterations=10, network=NET, torch_threads=1, physics_threads=1,
                            ppo=PPOConfig(init_action_std=0.5, fall_cost=0.0), env=LOOSE)
    env = Go2Env(cfg.env, cfg.num_envs, seed=0, num_threads=1)
    try:
        trainer = Trainer(cfg, env)
        for k in range(3):  # a few real iterations first, then one more rollout to regress on
            trainer.iterate(k)
        trainer.collect()
        before = value_losses(trainer)
        trainer.ppo.update(trainer.storage, trainer.current_lagrange(), trainer.generator)
        after = value_losses(trainer)
    finally:
        env.close()
    assert after[1] < 0.7 * before[1]  # cost critic on this batch
    assert after[0] < before[0]  # reward critic on this batch


class Recorder:
    """Passes everything through to the real env and keeps each step's result."""

    def __init__(self, env: Go2Env) -> None:
        self.env, self.steps = env, []

    def __getattr__(self, name):
        return getattr(self.env, name)

    def step(self, actions):
        s = self.env.step(actions)
        self.steps.append(s)
        return s


def test_time_outs_are_bootstrapped_and_morl_pays_the_weighted_cost():
    env_cfg = EnvConfig(episode_length_s=0.1)  # 5 policy steps: several time-outs per rollout
    cfg = make_train_config("morl", cost_weight=0.5, num_envs=8, iterations=2, network=NET, env=env_cfg,
                            torch_threads=1, physics_threads=1)
    env = Go2Env(cfg.env, cfg.num_envs, seed=1, num_threads=1)
    try:
        rec = Recorder(env)
        trainer = Trainer(cfg, rec)
        trainer.collect()
    finally:
        env.close()
    st, gamma = trainer.storage, cfg.ppo.gamma
    assert st.time_outs.any() and not st.time_outs.all()
    for t, s in enumerate(rec.steps):
        to = s.time_out.float()
        torch.testing.assert_close(st.rewards[t], s.reward - 0.5 * s.cost + gamma * st.reward_values[t] * to)
        fell = (s.done & ~s.time_out).float()
        fall_value = cfg.ppo.fall_cost / (1 - gamma)
        torch.testing.assert_close(st.costs[t], s.cost + gamma * (st.cost_values[t] * to + fall_value * fell))
        assert torch.equal(st.dones[t], s.done)
    assert (trainer.current_lagrange() == 0).all()  # MORL is unconstrained


def test_the_trainer_tells_the_command_curriculum_which_environments_it_judges():
    """The cpu preset's curriculum counts only the envs at epsilon >= 0.5: CNCP's louder half, a fixed
    epsilon's every env (an Oracle below 0.5 has no env above it), and every env of a method without epsilon."""
    judged = {}
    for method, extra in (("cncp", {}), ("saferl", {"epsilon": 0.2}), ("ppo", {})):
        cfg = make_train_config(method, num_envs=8, iterations=1, network=NET, torch_threads=1, physics_threads=1,
                                **extra)
        assert cfg.env.commands.curriculum_epsilon == 0.5
        env = Go2Env(cfg.env, cfg.num_envs, seed=0, num_threads=1)
        try:
            Trainer(cfg, env)
            judged[method] = env.commands_sampler.judged
        finally:
            env.close()
    assert judged["cncp"].tolist() == [False] * 4 + [True] * 4  # eps_i = i / 7
    assert judged["saferl"] is None and judged["ppo"] is None


@pytest.mark.slow
def test_cncp_has_a_multiplier_per_env_and_saferl_one_shared():
    lagrange = {}
    for method, extra in (("cncp", {}), ("saferl", {"epsilon": 0.0})):
        cfg = make_train_config(method, num_envs=8, iterations=3, network=NET, torch_threads=1, physics_threads=1,
                                env=LOOSE, **extra)
        env = Go2Env(cfg.env, cfg.num_envs, seed=2, num_threads=1)
        try:
            trainer = Trainer(cfg, env)
            for k in range(2):
                trainer.iterate(k)
        finally:
            env.close()
        lagrange[method] = trainer.current_lagrange()
    cncp = lagrange["cncp"]  # eps_i = i / 7: the strictest env pays most, the loosest (eps 1) nothing
    assert cncp[0] > 0 and cncp[-1] == 0 and cncp[0] == cncp.max()
    saferl = lagrange["saferl"]  # eps 0 is violated by any step: one positive multiplier for all envs
    assert saferl.shape == (8,) and (saferl == saferl[0]).all() and saferl[0] > 0


def test_bootstrap_adds_the_value_on_time_outs_and_the_absorbing_fall_cost_on_falls():
    reward, cost = torch.tensor([1.0, 1.0, 1.0]), torch.tensor([0.1, 0.1, 0.1])
    v_r, v_c = torch.tensor([10.0, 10.0, 10.0]), torch.tensor([2.0, 2.0, 2.0])
    time_out, fell = torch.tensor([False, True, False]), torch.tensor([False, False, True])
    r, c = bootstrap(reward, cost, v_r, v_c, time_out, fell, gamma=0.5, fall_cost=1.0)
    torch.testing.assert_close(r, torch.tensor([1.0, 1.0 + 0.5 * 10.0, 1.0]))  # a fall adds no reward
    # time-out: + gamma V_c; fall: + gamma fall_cost / (1 - gamma) = 0.5 * 2
    torch.testing.assert_close(c, torch.tensor([0.1, 0.1 + 0.5 * 2.0, 0.1 + 0.5 * 2.0]))


def test_explained_variance():
    returns = torch.tensor([1.0, 2.0, 3.0, 4.0])
    assert explained_variance(returns, returns) == pytest.approx(1.0)
    assert explained_variance(torch.full((4,), 2.5), returns) == pytest.approx(0.0)
    assert math.isnan(explained_variance(returns, torch.ones(4)))
