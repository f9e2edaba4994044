"""Gait-reward curriculum (paper Sec. IV-A): gait rewards on, then a sigmoid decay towards quiet walking;
and the noise cost's walked-speed reference held at the commanded speed while the policy learns to walk.

It sits beside the command curriculum (`commands.CommandSampler`, which widens the vx range as
tracking improves): both shape the task over a run, the learner only reports its iteration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quietpaw.config import ConfigError
from quietpaw.task.rewards import TERMS
from quietpaw.validate import in_range


@dataclass
class CurriculumConfig:
    """Two-stage curriculum (paper Sec. IV-A): gait rewards on, then a sigmoid decay.

    scale(k) = final_scale + (1 - final_scale) * (1 - sigmoid((k - c) / w)) with
    c = centre_fraction * iterations and w = width_fraction * iterations (k: iteration).
    The gait terms named in `released` decay to 0 instead of final_scale.
    """

    centre_fraction: float = 0.2  # decay centre as a fraction of the run (paper: 2k of 10k)
    width_fraction: float = 0.02  # sigmoid width w as a fraction of the run; 95% -> 5% takes ~6 w
    # Gait-reward multiplier reached at the end of the decay. The paper decays them to 0; kept at 0.25 the
    # gait clock still asks for steps, so a strict epsilon softens its touchdowns instead of halving its
    # cadence or standing (docs/training.md, "Cost gradient per speed").
    final_scale: float = 0.25
    # Gait terms that decay to 0 all the same. The swing-height profile asks every step to lift
    # the foot to the commanded apex, which sets the touchdown speed a quiet epsilon must lower; the
    # contact schedule (the steps themselves) and the footholds keep final_scale.
    released: tuple[str, ...] = ("feet_clearance",)
    # Fraction of the run during which the cost's walked-speed reference (`cost.reference` "achieved")
    # reads the commanded speed instead. Under the walked speed from the start a policy that does not
    # walk yet finds standing the cheapest quiet (E_ref at the floor speed is 8x stricter than at
    # 1 m/s) and the quiet epsilons never learn to walk; under the commanded speed they walk, but
    # slowly, since walking slower is cheaper against a fixed E_ref (docs/experiments/2026-12-21-*).
    # No effect under the other references.
    commanded_reference_until: float = 0.0

    def __post_init__(self) -> None:
        for name, lo in (("centre_fraction", 0.0), ("width_fraction", 1e-6), ("final_scale", 0.0),
                         ("commanded_reference_until", 0.0)):
            in_range(f"curriculum.{name}", getattr(self, name), lo, 1.0)
        self.released = tuple(self.released)
        gait = [name for name, term in TERMS.items() if term.gait]
        for name in self.released:
            if name not in gait:
                raise ConfigError(f"curriculum.released: {name!r} is not a gait reward term (expected some of {gait})")

    @staticmethod
    def upgrade(data: dict) -> dict:
        """Runs saved before `released` existed kept every gait term at final_scale."""
        return {"released": [], **data}


def _decay(cfg: CurriculumConfig, iteration: int, iterations: int) -> float:
    """1 - sigmoid((k - c) / w) at iteration k, c = centre_fraction * iterations, w = width_fraction *
    iterations: 1 before the decay, 0 after it (the centre moves with the run length)."""
    centre = cfg.centre_fraction * iterations
    width = max(cfg.width_fraction * iterations, 1e-9)
    z = (iteration - centre) / width
    return 1.0 / (1.0 + math.exp(z)) if z < 700 else 0.0


def gait_reward_scale(cfg: CurriculumConfig, iteration: int, iterations: int) -> float:
    """Multiplier in [final_scale, 1] of the gait reward terms at `iteration` of a run of `iterations`
    (2k of the paper's 10k for the decay centre): the decay rescaled to end at `final_scale`."""
    return cfg.final_scale + (1.0 - cfg.final_scale) * _decay(cfg, iteration, iterations)


def gait_term_scales(cfg: CurriculumConfig, iteration: int, iterations: int) -> dict[str, float]:
    """The multiplier of each gait reward term at `iteration`: `gait_reward_scale`, and for the
    `released` terms the same decay ending at 0."""
    decay = _decay(cfg, iteration, iterations)
    kept = gait_reward_scale(cfg, iteration, iterations)
    return {name: decay if name in cfg.released else kept for name, term in TERMS.items() if term.gait}


def commanded_reference(cfg: CurriculumConfig, iteration: int, iterations: int) -> bool:
    """Whether the walked-speed cost reference reads the commanded speed at `iteration` of a run of
    `iterations` (the first `commanded_reference_until` of the run)."""
    return iteration < cfg.commanded_reference_until * iterations
