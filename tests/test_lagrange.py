"""Vectorised PID Lagrange multipliers: one controller per environment."""

import pytest
import torch

from quietpaw.config import ConfigError
from quietpaw.policy.config import LagrangeConfig
from quietpaw.learn.lagrange import PIDLagrangian, lambda_cap


def run(pid: PIDLagrangian, cost: list[float], iterations: int) -> list[torch.Tensor]:
    return [pid.update(torch.tensor(cost)).clone() for _ in range(iterations)]


def test_multiplier_rises_over_its_own_epsilon_and_falls_back_to_zero():
    pid = PIDLagrangian(LagrangeConfig(lambda_max=10.0), torch.tensor([0.1, 0.4, 0.9]))  # cap out of reach
    rising = torch.stack(run(pid, [0.6, 0.6, 0.6], 60))
    # envs 0 and 1 violate (0.6 > eps): their lambda keeps growing; env 2 (eps 0.9) never does
    assert (rising[10:, :2].diff(dim=0) > 0).all()
    assert rising[-1, 0] > rising[-1, 1] > 0.5
    assert (rising[:, 2] == 0).all()
    # once every env's cost stays below its epsilon, all multipliers return to exactly 0
    falling = torch.stack(run(pid, [0.0, 0.0, 0.0], 500))
    assert (falling[-1] == 0).all()
    assert (falling[10:].diff(dim=0) <= 0).all()  # after the smoothed J has crossed eps
    assert falling[0, 0] > 0  # and not instantly: the integral remembers the violation


def test_integral_is_capped_so_the_multiplier_recovers_quickly():
    cfg = LagrangeConfig(lambda_max=10.0)
    pid = PIDLagrangian(cfg, torch.tensor([0.5]))
    lam = run(pid, [1.0], 1000)  # an uncapped integral would reach 0.05 * 0.5 * 1000 = 25
    assert lam[-1].item() == cfg.lambda_max
    assert pid.integral.item() <= cfg.lambda_max
    after = torch.stack(run(pid, [0.0], 40))
    assert after[-1].item() < cfg.lambda_max - 1.0


def test_the_cap_schedule_holds_the_start_then_rises_linearly_to_lambda_max():
    cfg = LagrangeConfig(lambda_max=8.0, lambda_max_start=2.0, cap_rise=(0.25, 0.5))
    caps = [lambda_cap(cfg, k, 1000) for k in range(1000)]
    assert caps[0] == caps[250] == 2.0 and caps[500] == caps[999] == 8.0
    assert caps[375] == pytest.approx(5.0)  # halfway through the rise
    assert all(b >= a for a, b in zip(caps, caps[1:]))
    assert lambda_cap(LagrangeConfig(lambda_max=8.0), 0, 1000) == 8.0  # no start: the cap throughout


def test_a_violating_multiplier_follows_the_rising_cap_and_never_passes_it():
    cfg = LagrangeConfig(lambda_max=8.0, lambda_max_start=1.0, cap_rise=(0.2, 0.6))
    pid = PIDLagrangian(cfg, torch.tensor([0.0]))
    lam = [pid.update(torch.tensor([1.0]), lambda_cap(cfg, k, 500)).item() for k in range(500)]
    assert max(lam[:100]) == 1.0  # held at the starting cap while the violation lasts
    assert all(v <= lambda_cap(cfg, k, 500) + 1e-6 for k, v in enumerate(lam))
    assert lam[-1] == 8.0 and lam[200] < 8.0  # the integral climbs with the cap, not at once


@pytest.mark.parametrize("overrides", [dict(lambda_max_start=4.0, lambda_max=3.0), dict(lambda_max_start=0.0),
                                       dict(lambda_max_start=1.0, cap_rise=(0.6, 0.3)),
                                       dict(lambda_max_start=1.0, cap_rise=(0.2, 1.5)),
                                       dict(lambda_max_start=1.0, lambda_init=2.0)])
def test_a_bad_cap_schedule_is_refused(overrides):
    with pytest.raises(ConfigError, match="lagrange"):
        LagrangeConfig(**overrides)


def test_derivative_term_reacts_only_to_rising_cost():
    cfg = LagrangeConfig(kp=0.0, ki=0.0, kd=1.0, d_delay=3, d_ema_alpha=0.0, cost_ema_alpha=0.0)
    pid = PIDLagrangian(cfg, torch.tensor([1.0]))  # no violation, so only D can act
    up = [pid.update(torch.tensor([c])).item() for c in (0.1, 0.2, 0.3, 0.4)]
    assert up[0] == 0.0
    assert up[3] == pytest.approx(0.4 - 0.1)  # J now minus J three iterations ago
    down = [pid.update(torch.tensor([c])).item() for c in (0.3, 0.2, 0.1, 0.0)]
    assert down[-1] == 0.0


def test_state_dict_restores_the_controller_exactly():
    eps = torch.linspace(0, 1, 5)
    a = PIDLagrangian(LagrangeConfig(), eps)
    costs = torch.rand(40, 5, generator=torch.Generator().manual_seed(0))
    for c in costs[:20]:
        a.update(c)
    b = PIDLagrangian(LagrangeConfig(), eps)
    b.load_state_dict(a.state_dict())
    for c in costs[20:]:
        assert torch.equal(a.update(c), b.update(c))


def test_bad_shapes_are_rejected():
    pid = PIDLagrangian(LagrangeConfig(), torch.zeros(4))
    with pytest.raises(ConfigError, match="iteration_cost"):
        pid.update(torch.zeros(3))
    with pytest.raises(ConfigError, match="epsilon"):
        PIDLagrangian(LagrangeConfig(), torch.tensor([float("nan")]))
