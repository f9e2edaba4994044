"""Networks and epsilon conditioning: SF critic, R&C / CONC inputs, normalizer."""

import pytest
import torch

from quietpaw.policy.actor_critic import ActorCritic
from quietpaw.policy.conditioning import CONDITIONINGS
from quietpaw.policy.networks import Actor, ObservationNormalizer, SuccessorFeatureCritic

from tiny import NET


def model(conditioning: str, num_obs: int = 6, num_critic_obs: int = 9) -> ActorCritic:
    torch.manual_seed(0)
    return ActorCritic(CONDITIONINGS[conditioning], num_obs, num_critic_obs, 12, NET, 1.0, True)


def first_layer_inputs(module: torch.nn.Module) -> list[torch.Tensor]:
    """Record what the first Linear layer of `module` receives."""
    seen: list[torch.Tensor] = []
    first = next(m for m in module.modules() if isinstance(m, torch.nn.Linear))
    first.register_forward_pre_hook(lambda _, args: seen.append(args[0].detach().clone()))
    return seen


def test_successor_feature_value_is_dot_product_and_depends_on_epsilon():
    torch.manual_seed(0)
    critic = SuccessorFeatureCritic(9, (32, 16), (16,), 8, "elu")
    obs = torch.randn(5, 9)
    eps = torch.tensor([0.0, 0.25, 0.5, 0.75, 1.0])
    xi, w = critic.xi(obs), critic.w(eps[:, None])
    assert xi.shape == w.shape == (5, 8)
    torch.testing.assert_close(critic(obs, eps), (xi * w).sum(-1))
    same_obs = obs[:1].expand(5, -1)
    values = critic(same_obs, eps)
    assert values.unique().numel() == 5  # one state, five constraint levels, five values


def test_cncp_feeds_epsilon_to_the_actor_input_and_to_w_not_to_xi():
    m = model("sf")
    actor_in = first_layer_inputs(m.actor)
    xi_in = first_layer_inputs(m.reward_critic.xi)
    obs, critic_obs, eps = torch.randn(4, 6), torch.randn(4, 9), torch.rand(4)
    m.distribution(obs, eps)
    m.values(critic_obs, eps)
    assert actor_in[0].shape == (4, 7) and torch.equal(actor_in[0][:, -1], eps)
    assert torch.equal(xi_in[0], critic_obs)


@pytest.mark.parametrize("conditioning, copies", [("repeat", 10), ("concat", 1), ("none", 0)])
def test_inputs_carry_the_method_number_of_epsilon_copies(conditioning, copies):
    m = model(conditioning)
    actor_in = first_layer_inputs(m.actor)
    critic_in = first_layer_inputs(m.cost_critic)
    obs, critic_obs, eps = torch.randn(4, 6), torch.randn(4, 9), torch.tensor([0.0, 0.3, 0.7, 1.0])
    m.distribution(obs, eps)
    m.values(critic_obs, eps)
    assert actor_in[0].shape == (4, 6 + copies)
    assert critic_in[0].shape == (4, 9 + copies)
    assert torch.equal(actor_in[0][:, :6], obs)
    for recorded in (actor_in[0], critic_in[0]):
        assert torch.equal(recorded[:, recorded.shape[1] - copies:], eps[:, None].expand(-1, copies))
    mean_a = m.distribution(obs, torch.zeros(4)).mean
    mean_b = m.distribution(obs, torch.ones(4)).mean
    assert torch.equal(mean_a, mean_b) == (copies == 0)  # only conditioned actors react to epsilon


def test_actor_is_gaussian_with_learnable_state_independent_std():
    actor = Actor(5, 12, (16,), "elu", init_std=0.5)
    x = torch.randn(3, 5)
    dist = actor.distribution(x)
    torch.testing.assert_close(dist.stddev, torch.full((3, 12), 0.5))
    torch.testing.assert_close(actor(x), dist.mean)  # the deterministic action is the mean
    dist.log_prob(dist.mean).sum().backward()
    assert actor.log_std.grad is not None and actor.log_std.grad.abs().sum() > 0


def test_normalizer_statistics_equal_those_of_all_data_seen():
    gen = torch.Generator().manual_seed(0)
    data = torch.randn(300, 4, generator=gen) * torch.tensor([1.0, 5.0, 0.1, 2.0]) + torch.tensor([3.0, -1.0, 0.0, 7.0])
    norm = ObservationNormalizer(4)
    for chunk in data.split([10, 90, 200]):
        norm.update(chunk)
    torch.testing.assert_close(norm.mean, data.mean(0))
    torch.testing.assert_close(norm.var, data.var(0, unbiased=False))
    assert norm.count.item() == 300
    out = norm(data)
    torch.testing.assert_close(out.mean(0), torch.zeros(4), atol=1e-5, rtol=0)
    assert ((out.std(0) - 1).abs() < 0.1).all()
    assert {"mean", "var", "count"} <= set(norm.state_dict())
    assert torch.equal(ObservationNormalizer(4, enabled=False)(data), data)
