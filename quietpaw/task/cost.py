"""The noise cost of the paper, Eq. (1), in the monotone form QuietPaw uses (SPEC Sec. 2).

Per physics substep, per foot i with contact force magnitude F_i (N), contact flag
contact_i and impact speed v_i (m/s, the foot's speed just before a touchdown, 0 on every
other substep):

    c = (1/4) sum_i [ l1 * exp(min(F_i - Fmax, 0) / sF) * contact_i
                    + l2 * (1 - exp(-v_i^2 / sv)) ]                         in [0, 1]

It rises with force and with impact speed, as the paper's text and Fig. 6 describe. Eq. (1)
as printed, l1 exp((Fmax - F)/sF) + l2 exp(-v^2/sv), falls as they grow; it is kept as
`form="literal"`, divided by its value at F = v = 0 so that it also lies in [0, 1].
The per-step cost is the mean over the policy step's substeps, and the normalized episode
cost (what epsilon is compared with) is the mean of the per-step costs over the episode.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quietpaw.config import ConfigError

COST_FORMS = ("monotone", "literal")


@dataclass
class CostConfig:
    """Constants of Eq. (1).

    form: "monotone" (default, rises with force and impact speed) or "literal" (as printed).
    l1, l2: weights of the force and impact-speed terms (paper: 0.5 each).
    sigma_force: sF (N) (paper: 50).  sigma_vel: sv (m^2/s^2) (paper: 0.5).
    f_max: Fmax (N), not given by the paper. 150 N, twice the load of a stance foot in a
        trot (half the Go2's 149 N weight): the static load costs little (0.05 standing),
        impact peaks of 200-400 N cost most; measured numbers in docs/environment.md.
    """

    form: str = "monotone"
    l1: float = 0.5
    l2: float = 0.5
    sigma_force: float = 50.0
    sigma_vel: float = 0.5
    f_max: float = 150.0

    def __post_init__(self) -> None:
        if self.form not in COST_FORMS:
            raise ConfigError(f"cost.form: unknown form {self.form!r}; expected one of {list(COST_FORMS)}")
        if self.sigma_force <= 0 or self.sigma_vel <= 0:
            raise ConfigError(
                f"cost: sigma_force and sigma_vel must be > 0, got {self.sigma_force}, {self.sigma_vel}"
            )
        if self.l1 < 0 or self.l2 < 0 or self.l1 + self.l2 > 1 + 1e-9:
            raise ConfigError(f"cost: need l1, l2 >= 0 and l1 + l2 <= 1, got l1={self.l1}, l2={self.l2}")


def impact_speed(contact: np.ndarray, foot_vel: np.ndarray, prev_contact: np.ndarray,
                 prev_foot_vel: np.ndarray) -> np.ndarray:
    """Impact speed per substep and foot (N, S, 4): |v| of the substep before a touchdown.

    contact (N, S, 4) bool and foot_vel (N, S, 4, 3) of this policy step; prev_contact
    (N, 4) and prev_foot_vel (N, 4, 3) of the last substep before it.
    """
    before = np.concatenate([prev_contact[:, None], contact[:, :-1]], axis=1)
    vel_before = np.concatenate([prev_foot_vel[:, None], foot_vel[:, :-1]], axis=1)
    touchdown = contact & ~before
    return np.where(touchdown, np.linalg.norm(vel_before, axis=-1), 0.0)


def substep_cost(cfg: CostConfig, force: np.ndarray, contact: np.ndarray, v_impact: np.ndarray) -> np.ndarray:
    """Eq. (1) per substep, (...) from per-foot arrays (..., 4); in [0, 1]."""
    if cfg.form == "monotone":
        force_term = cfg.l1 * np.exp(np.minimum(force - cfg.f_max, 0.0) / cfg.sigma_force) * contact
        speed_term = cfg.l2 * (1.0 - np.exp(-np.square(v_impact) / cfg.sigma_vel))
        return (force_term + speed_term).mean(axis=-1)
    # literal: as printed, normalized by its largest value (F = 0, v = 0)
    top = cfg.l1 * np.exp(cfg.f_max / cfg.sigma_force) + cfg.l2
    raw = cfg.l1 * np.exp((cfg.f_max - force) / cfg.sigma_force) + cfg.l2 * np.exp(-np.square(v_impact) / cfg.sigma_vel)
    return (raw / top).mean(axis=-1)
