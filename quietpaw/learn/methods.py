"""The trained methods as data (paper Sec. III-D and IV-A baselines): CNCP, CONC, R&C, SafeRL, MORL, PPO.

A method fixes how epsilon conditions the networks (a `learn.conditioning` name), whether PID
Lagrange multipliers constrain the cost, how epsilon is assigned to the N environments, whether
the cost is folded into the reward (MORL's r - w c) and how reports name it. This module
imports no torch, so the command line and the report read the table cheaply; adding a method
is one entry of `METHODS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from quietpaw.config import ConfigError


@dataclass(frozen=True)
class Method:
    name: str  # the key in configs, eval.csv and run names
    label: str  # display name in reports and plots
    conditioning: str  # a key of `learn.conditioning.CONDITIONINGS`
    constrained: bool  # PID Lagrange multipliers; otherwise lambda = 0
    shared_lagrange: bool  # one multiplier on the mean cost of all envs (one epsilon), else one per env
    # uniform: eps_i spread over [0, 1] (conditioned); fixed: the run's own `epsilon`; none: no epsilon
    epsilon_assignment: Literal["uniform", "fixed", "none"]
    takes_cost_weight: bool  # trains on r - cost_weight * c (MORL scalarization)

    @property
    def conditioned(self) -> bool:
        """One policy for every epsilon: it takes epsilon as an input (Table II, Fig. 3)."""
        return self.epsilon_assignment == "uniform"

    @property
    def takes_epsilon(self) -> bool:
        """Trained for one constraint level, the run's `epsilon` (Oracle SafeRL)."""
        return self.epsilon_assignment == "fixed"

    @property
    def unconstrained(self) -> bool:
        """Neither constrained nor scalarized: the same policy at every epsilon (a constant in the epsilon curves)."""
        return not self.constrained and not self.takes_cost_weight


METHODS: dict[str, Method] = {  # in report order
    m.name: m
    for m in (
        Method("cncp", "CNCP", "sf", True, False, "uniform", False),
        Method("conc", "CONC", "concat", True, False, "uniform", False),
        Method("rc", "R&C", "repeat", True, False, "uniform", False),
        # one PPO-Lagrangian policy for one epsilon: the classic single multiplier (Stooke et al.)
        Method("saferl", "Oracle SafeRL", "none", True, True, "fixed", False),
        Method("morl", "Oracle MORL", "none", False, False, "none", True),
        Method("ppo", "PPO (unconstrained)", "none", False, False, "none", False),
    )
}


def get_method(name: str) -> Method:
    if name not in METHODS:
        raise ConfigError(f"method = {name!r}: expected one of {list(METHODS)}")
    return METHODS[name]
