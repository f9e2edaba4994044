"""Vectorised PID Lagrange multipliers: one controller per environment."""

import pytest
import torch

from quietpaw.config import ConfigError
from quietpaw.learn.config import LagrangeConfig
from quietpaw.learn.lagrange import PIDLagrangian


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
