"""PID Lagrange multipliers, one per environment (paper Sec. III-D; Stooke, Achiam & Abbeel 2020, Alg. 2).

Environment i has its own constraint level eps_i and its own multiplier lambda_i; all
N controllers are updated together with vector operations, once per iteration:

    J_i     <- a_J J_i + (1 - a_J) Jhat_i                  cost smoothing across iterations
    delta_i  = L(J_i) - eps_i
    I_i     <- clip(I_i + K_i delta_i, 0, lambda_max)      integral (capped: anti-windup)
    P_i     <- a_P P_i + (1 - a_P) delta_i                 proportional term on an EMA of delta
    Jd_i    <- a_D Jd_i + (1 - a_D) J_i
    D_i      = max(0, L(Jd_i) - L(Jd_i[d_delay ago]))      derivative term: only rises count
    lambda_i = clip(K_p P_i + I_i + K_d D_i, 0, lambda_max)

J is smoothed in the cost's own units (a mean of energies, for the acoustic cost); L maps
it to the normalized units epsilon is in. For the acoustic cost (SPEC Sec. 2) L(J) =
1 + (10/dL) log10(J), J = E_bar / E_ref, unclipped: the error is in dB scaled by the knob's
span (1 dB = 1/dL = 0.05 at dL 20), so a gait 6 dB too loud pushes as hard at epsilon 0.1
as at 0.9. For the monotone and literal costs L is the identity.

Which J. The constraint is on the normalized episode cost, the mean of c_t over an
episode. Episodes last 20 s = 1000 policy steps, so with 24 steps per iteration an
environment finishes an episode only every ~40 iterations: waiting for episode ends
would update each lambda_i about 40x too rarely. Instead Jhat_i is the environment's
mean per-step cost over the current iteration's rollout, an unbiased (noisier)
estimate of the same quantity, and J_i is its EMA across iterations (a_J = 0.9: a
time constant of ~10 iterations, 4.8 s of walking, 10-20 gait cycles). At the first
update every EMA starts at its first sample, so no term starts from an artificial zero.

Why these gains (`LagrangeConfig` defaults: K_p 1.0, K_i 0.05, K_d 0.5, delay 10,
a_P = a_D = 0.9, lambda_max 3). The reference implementation's K_p 0.1, K_i 0.01,
K_d 0.01 are for episode-summed costs with budgets around 25, updated once per epoch
of ~20 episodes. Here delta is a normalized level (|delta| <= 1, typically 0.05-0.5,
i.e. 1-10 dB at dL 20), about 100x smaller, and an iteration is ~20x shorter than such an epoch. With K_i 0.05 a
constant violation of 0.2 adds 0.01 per iteration, i.e. lambda 1 after ~100 iterations
(~5% of a CPU run), fast enough to act within the run yet slow against the per-env noise
of Jhat (its random walk in I stays ~10x below its drift). K_p 1.0 gives an immediate
response of the size of the violation; K_d 0.5 damps overshoot when J climbs quickly.
The EMAs stay at 0.9 (not the reference 0.95) because J is already smoothed: more lag
in the loop would make the controller oscillate. lambda_max 3: eq. (8) weighs the
standardized A_r by 1/(1+lambda) and the standardized A_c by lambda/(1+lambda)
(`quietpaw.learn.ppo_lagrangian`), so at 3 the reward keeps 1/4 of the weight. The
cap is what bounds how much tracking the lowest-eps environments give up when their
level is out of reach while walking, and on the acoustic cost (standing is silent) it
decides whether they walk at all: in a run capped at 5 with the gait rewards decayed to 0,
the deterministic policy stood still at 1 m/s wherever its multiplier had passed ~2
(epsilon <= 0.25 at iteration 400) and walked, quieter, below it (docs/training.md,
"Advantage scales"). With a quarter of the gait rewards kept (`CurriculumConfig.final_scale`)
the run capped at 2 walked at every epsilon and checkpoint measured; capped at 3 it stood
again, until a walking command the trunk does not follow ended the episode as a stall, with
the fall cost (`EnvConfig.stall_s`): with stalls, the cap of 3 walks at every epsilon and its
knob is wider than the cap of 2's (docs/experiments/2026-12-15-stalls.md). At 3 every environment below epsilon ~0.4
sits at the cap; fine-tuned for 300 iterations at 6, the shipped run's knob widened from 5.4 to 7.8
dB(A) at 1 m/s, walking at every epsilon (docs/experiments/2026-12-17-multiplier-cap-6.md), and with both
friction cones and a last 100 iterations at 8, to 8.7 (docs/benchmarks.md, "The shipped policy").
From scratch at 6 the knob is 6.1 dB(A) at 1000 iterations (3 gives 5.4), short of the
fine-tuning, so the default stays 3 ("CNCP, CONC and R&C from scratch at the multiplier cap 6").
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from quietpaw.config import ConfigError
from quietpaw.policy.config import LagrangeConfig


def identity_level(cost: torch.Tensor) -> torch.Tensor:
    return cost


def window_progress(window: tuple[float, float], iteration: int, iterations: int) -> float:
    """How far `iteration` (0-based) of a run of `iterations` is through `window` (fractions of the run):
    0 up to its start, 1 from its end on, linear between."""
    start, end = (f * iterations for f in window)
    return 1.0 if iteration >= end else 0.0 if iteration <= start else (iteration - start) / (end - start)


def lambda_cap(cfg: LagrangeConfig, iteration: int, iterations: int) -> float:
    """The multiplier cap at `iteration` (0-based) of a run of `iterations`: cfg.lambda_max_start
    until cap_rise[0] * iterations, linear to cfg.lambda_max at cap_rise[1] * iterations, then
    lambda_max (lambda_max throughout when lambda_max_start is None)."""
    if cfg.lambda_max_start is None:
        return cfg.lambda_max
    rise = window_progress(cfg.cap_rise, iteration, iterations)
    return cfg.lambda_max_start + rise * (cfg.lambda_max - cfg.lambda_max_start)


class PIDLagrangian:
    """Vectorised PID Lagrange multipliers for constraint levels `epsilon` [N].

    `level` maps the smoothed mean per-step cost J to the normalized units epsilon is in
    (for the acoustic cost: 1 + (10/dL) log10(J), `CostConfig.level`; the identity for the
    costs that are already normalized), so delta = level(J) - eps is a dB error scaled by dL.
    """

    def __init__(self, cfg: LagrangeConfig, epsilon: torch.Tensor,
                 level: Callable[[torch.Tensor], torch.Tensor] = identity_level) -> None:
        if epsilon.ndim != 1 or not bool(torch.isfinite(epsilon).all()):
            raise ConfigError(f"epsilon: expected a 1-d tensor of finite constraint levels, got {epsilon}")
        self.cfg = cfg
        self.level = level
        self.epsilon = epsilon.float().clone()
        n = epsilon.shape[0]
        self.cost = torch.zeros(n)  # J_i, smoothed normalized cost
        self.integral = torch.full((n,), cfg.lambda_init)  # I_i
        self.delta_p = torch.zeros(n)  # P_i, EMA of delta
        self.cost_d = torch.zeros(n)  # Jd_i, EMA of J for the derivative
        self.cost_d_history = torch.zeros(cfg.d_delay, n)  # Jd_i of the last d_delay iterations
        self.lagrange = torch.full((n,), cfg.lambda_init)  # lambda_i
        self.initialized = False

    def update(self, iteration_cost: torch.Tensor, cap: float | None = None) -> torch.Tensor:
        """Update with each env's mean per-step cost of this iteration [N]; returns lambda [N].
        `cap`: this iteration's lambda_max (`lambda_cap`), cfg.lambda_max if None."""
        c = self.cfg
        cap = c.lambda_max if cap is None else cap
        if iteration_cost.shape != self.epsilon.shape:
            raise ConfigError(f"iteration_cost: expected shape {tuple(self.epsilon.shape)}, "
                              f"got {tuple(iteration_cost.shape)}")
        j_hat = iteration_cost.float()
        if not self.initialized:
            self.cost = j_hat.clone()
            self.delta_p = self.cost - self.epsilon
            self.cost_d = self.cost.clone()
            self.cost_d_history[:] = self.cost_d
            self.initialized = True
        else:
            self.cost = c.cost_ema_alpha * self.cost + (1 - c.cost_ema_alpha) * j_hat
        delta = self.level(self.cost) - self.epsilon
        self.integral = (self.integral + c.ki * delta).clamp(0.0, cap)
        self.delta_p = c.p_ema_alpha * self.delta_p + (1 - c.p_ema_alpha) * delta
        self.cost_d = c.d_ema_alpha * self.cost_d + (1 - c.d_ema_alpha) * self.cost
        derivative = (self.level(self.cost_d) - self.level(self.cost_d_history[0])).clamp(min=0.0)
        self.cost_d_history = torch.cat([self.cost_d_history[1:], self.cost_d[None]])
        self.lagrange = (c.kp * self.delta_p + self.integral + c.kd * derivative).clamp(0.0, cap)
        return self.lagrange

    def violation(self) -> torch.Tensor:
        """max(0, level(J_i) - eps_i) per environment [N] (0 before the first update)."""
        if not self.initialized:
            return torch.zeros_like(self.cost)
        return (self.level(self.cost) - self.epsilon).clamp(min=0.0)

    _STATE = ("epsilon", "cost", "integral", "delta_p", "cost_d", "cost_d_history", "lagrange")

    def state_dict(self) -> dict:
        return {**{k: getattr(self, k).clone() for k in self._STATE}, "initialized": self.initialized}

    def load_state_dict(self, state: dict) -> None:
        for k in self._STATE:
            if state[k].shape != getattr(self, k).shape:
                raise ConfigError(f"lagrange state {k}: expected shape {tuple(getattr(self, k).shape)}, "
                                  f"got {tuple(state[k].shape)}")
            setattr(self, k, state[k].clone())
        self.initialized = bool(state["initialized"])
