"""The demo's numbers (paper Sec. IV-B, C on a small grid): per (epsilon, vx) cell, its table and its summary.

A `DemoCell` holds the evaluation metrics of `quietpaw.evaluation.rollout_grid` for one cell;
`demo_table` lays the cells out as a markdown table (normalized cost, its level in dB, the
simulated microphone's dB(A), touchdown speed and cadence, tracking error, falls), and
`quieter_at_low_epsilon` states, per speed, whether the smallest epsilon was quieter than the
largest: what the knob is for.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

from quietpaw.evaluation.report import markdown_table

TABLE_COLUMNS = ("epsilon", "vx (m/s)", "normalized cost", "level (dB re E_ref)", "mic dB(A)",
                 "touchdown speed (m/s)", "cadence (steps/s)", "tracking error (m/s)", "falls")
COST_DIGITS = 4  # decimals of the normalized cost in the table (and in the quieter-or-not comparison)


@dataclass(frozen=True)
class DemoCell:
    """One (epsilon, vx) cell: means over its episodes (NaN where not defined)."""

    epsilon: float
    vx: float  # commanded forward speed, m/s
    episodes: int
    cost: float  # normalized episode cost c_hat in [0, 1]
    cost_std: float  # std over episodes
    cost_db: float  # the cost's level, 10 log10(E_bar / E_ref), dB
    db_a: float  # L_Aeq of the simulated microphone, first episode, dB(A)
    touchdown_speed: float  # mean normal touchdown speed, m/s
    cadence: float  # touchdowns per second, all feet
    tracking_error: float  # m/s, mean |v_cmd - v| after the settling time
    tracking_error_std: float
    falls: int  # episodes that ended in a fall

    @classmethod
    def from_metrics(cls, epsilon: float, vx: float, metrics: dict) -> DemoCell:
        """From one cell of `rollout_grid` (its METRICS dict)."""
        episodes = int(metrics["episodes"])
        return cls(epsilon, vx, episodes, metrics["cost"], metrics["cost_std"], metrics["cost_db"],
                   metrics["db_a"], metrics["touchdown_speed"], metrics["cadence"], metrics["tracking_error"],
                   metrics["tracking_error_std"],
                   int(round(metrics["fall_rate"] * episodes)))

    def to_json(self) -> dict:
        """The cell as JSON values (NaN becomes null)."""
        return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in asdict(self).items()}


def _num(value: float, digits: int) -> str:
    return f"{value:.{digits}f}" if math.isfinite(value) else "—"


def demo_table(cells: Sequence[DemoCell]) -> str:
    """Markdown table of the cells, ordered by vx then epsilon; '—' where a value is undefined."""
    rows = [[f"{c.epsilon:g}", f"{c.vx:g}", f"{_num(c.cost, COST_DIGITS)} ± {_num(c.cost_std, COST_DIGITS)}",
             _num(c.cost_db, 1), _num(c.db_a, 1), _num(c.touchdown_speed, 2), _num(c.cadence, 1),
             _num(c.tracking_error, 3), f"{c.falls}/{c.episodes}"]
            for c in sorted(cells, key=lambda c: (c.vx, c.epsilon))]
    return markdown_table(TABLE_COLUMNS, rows)


def quieter_at_low_epsilon(cells: Sequence[DemoCell]) -> dict[float, bool]:
    """Per vx: is the normalized cost at the smallest epsilon below that at the largest, as the
    table shows it (rounded to COST_DIGITS decimals)?"""
    out = {}
    for vx in sorted({c.vx for c in cells}):
        at = sorted((c for c in cells if c.vx == vx), key=lambda c: c.epsilon)
        if len(at) >= 2:
            out[vx] = bool(round(at[0].cost, COST_DIGITS) < round(at[-1].cost, COST_DIGITS))
    return out
