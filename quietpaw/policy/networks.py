"""Networks (paper Sec. III-C, IV-A): Gaussian actor, MLP critic, successor-feature critic eq. (6), obs normalizer.

All modules take float32 tensors with a leading batch dimension.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

ACTIVATIONS: dict[str, type[nn.Module]] = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh}


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int, activation: str = "elu") -> nn.Sequential:
    """Linear layers of widths `hidden` with `activation` between them, linear output."""
    layers: list[nn.Module] = []
    widths = [in_dim, *hidden]
    for a, b in zip(widths[:-1], widths[1:]):
        layers += [nn.Linear(a, b), ACTIVATIONS[activation]()]
    layers.append(nn.Linear(widths[-1], out_dim))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """pi(a | x) = Normal(mu(x), diag(exp(log_std))^2), log_std learnable and state-independent."""

    def __init__(self, in_dim: int, num_actions: int, hidden: Sequence[int], activation: str,
                 init_std: float) -> None:
        super().__init__()
        self.mean_net = mlp(in_dim, hidden, num_actions, activation)
        self.log_std = nn.Parameter(torch.full((num_actions,), float(init_std)).log())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The deterministic action: the Gaussian's mean, [B, num_actions]."""
        return self.mean_net(x)

    def distribution(self, x: torch.Tensor) -> torch.distributions.Normal:
        mean = self.mean_net(x)
        return torch.distributions.Normal(mean, self.log_std.exp().expand_as(mean))


class MLPCritic(nn.Module):
    """V(x): a scalar value per input row, [B]."""

    def __init__(self, in_dim: int, hidden: Sequence[int], activation: str) -> None:
        super().__init__()
        self.net = mlp(in_dim, hidden, 1, activation)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).squeeze(-1)


class SuccessorFeatureCritic(nn.Module):
    """V_f(s, eps) = xi_f(s) . w_f(eps), eq. (6): state features times constraint-dependent weights."""

    def __init__(self, obs_dim: int, hidden: Sequence[int], epsilon_hidden: Sequence[int],
                 sf_dim: int, activation: str) -> None:
        super().__init__()
        self.xi = mlp(obs_dim, hidden, sf_dim, activation)
        self.w = mlp(1, epsilon_hidden, sf_dim, activation)

    def forward(self, obs: torch.Tensor, epsilon: torch.Tensor) -> torch.Tensor:
        """Values [B] for observations [B, obs_dim] and constraint levels [B]."""
        return (self.xi(obs) * self.w(epsilon.unsqueeze(-1))).sum(-1)


class ObservationNormalizer(nn.Module):
    """Running mean and variance of observations (buffers, so they travel with the policy).

    forward(x) = (x - mean) / (std + eps_std); `update` merges a batch's moments exactly
    (parallel-variance formula), so the statistics equal those of all data seen so far.
    With `enabled=False` it is the identity.
    """

    mean: torch.Tensor
    var: torch.Tensor
    count: torch.Tensor

    def __init__(self, dim: int, enabled: bool = True, eps_std: float = 1e-2) -> None:
        super().__init__()
        self.enabled = enabled
        self.eps_std = eps_std
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Merge the batch x [B, dim] into the running statistics."""
        if not self.enabled:
            return
        n = float(self.count)
        b = x.shape[0]
        batch_mean = x.mean(0)
        batch_var = x.var(0, unbiased=False)
        total = n + b
        delta = batch_mean - self.mean
        self.mean += delta * (b / total)
        self.var.copy_((self.var * n + batch_var * b + delta.square() * (n * b / total)) / total)
        self.count.fill_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return x
        return (x - self.mean) / (self.var.sqrt() + self.eps_std)
