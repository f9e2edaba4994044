"""The trained methods as data (paper Sec. III-D and IV-A baselines): CNCP, CONC, R&C, SafeRL, MORL, PPO.

A method fixes how epsilon conditions the networks (a `policy.conditioning` name), whether PID
Lagrange multipliers constrain the cost, how epsilon is assigned to the N environments, whether
the cost is folded into the reward (MORL's r - w c) and how reports name it. This module
imports no torch, so the command line and the report read the table cheaply; adding a method
is one entry of `METHODS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from quietpaw.config import ConfigError

# Oracle MORL's default cost weights w in r - w c, one per evaluation epsilon (SPEC Sec. 2: "weights
# spread so their noise levels span the range"). At the end of the cpu-preset CNCP run the mean
# per-step reward was 0.015 and the mean per-step cost (E_t / E_ref) 0.12, so w = 0.13 weighs them
# equally; doubling from 0.004 to 0.512 spans a penalty of 3 % to 4x the reward. A starting grid:
# the trained runs' noise levels say where it needs moving (`quietpaw report` matches each weight
# to the epsilon its level lands nearest).
MORL_COST_WEIGHTS = (0.004, 0.008, 0.016, 0.032, 0.064, 0.128, 0.256, 0.512)


@dataclass(frozen=True)
class Method:
    name: str  # the key in configs, eval.csv and run names
    label: str  # display name in reports and plots
    conditioning: str  # a key of `policy.conditioning.CONDITIONINGS`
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
