"""Verdicts on the paper's claims (Sec. IV-B, IV-C; SPEC §9 "Seeds"), from the report's per-seed values.

Per terrain, each claim compares per-seed values (Table I's average violation, Table II's
hypervolume averaged over speeds) of two methods:

    (a) CNCP has the lowest average violation of the conditioned methods (vs CONC, vs R&C);
    (b) CNCP has the highest hypervolume of the conditioned methods (vs CONC, vs R&C);
    (c) the oracles bound the conditioned methods: each oracle's average violation is at most,
        and its hypervolume at least, each conditioned method's;
    (d) CNCP's noise falls as epsilon falls: per seed and speed, its normalized cost is
        non-decreasing in epsilon within `MONOTONE_TOLERANCE`.

(a)-(c) are two-sided t-tests at `ALPHA`: Welch's when both methods have two or more seeds; a
one-sample t-test of the other method's seeds against the value when one method has a single
seed (that value taken as exact, as an oracle trained at one seed is) or seeds without spread. A claim holds when the
difference is significant in the claimed direction, fails when it is significant the other way,
and is undecided otherwise. (d) is a check of every seed: it fails when one seed breaks it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from quietpaw.evaluation.report import (
    CONDITIONED,
    EvalRow,
    TERRAINS,
    markdown_table,
    per_seed_average,
    per_seed_front_average,
)
from quietpaw.policy.methods import METHODS

ALPHA = 0.05  # two-sided significance level of every test
MONOTONE_TOLERANCE = 0.01  # normalized cost: how far a smaller epsilon's cost may exceed a larger one's
ORACLES = tuple(m.name for m in METHODS.values() if m.takes_epsilon or m.takes_cost_weight)
HOLDS, FAILS = "holds", "fails"


@dataclass(frozen=True)
class Comparison:
    """A t-test of mean(a) - mean(b) (per-seed values), two-sided."""

    a: tuple[float, ...]
    b: tuple[float, ...]
    test: str  # "Welch t", "one-sample t against b", "one-sample t against a" or "no spread: exact"
    difference: float  # mean(a) - mean(b)
    p_value: float
    ci_low: float  # the difference's 95 % confidence interval (1 - ALPHA)
    ci_high: float


@dataclass(frozen=True)
class Claim:
    """One row of the report's Claims table (and of claims.json)."""

    label: str  # (a), (b), (c) or (d)
    terrain: str  # a key of report.TERRAINS
    claim: str  # what the paper claims, in words
    verdict: str  # holds, fails, or "undecided at n = N"
    evidence: str  # the means, the difference, the p-value and the confidence interval, or the worst case
    n: str  # seeds on each side
    test: str
    p_value: float | None = None  # (a)-(c)
    difference: float | None = None


def compare(a: Sequence[float], b: Sequence[float]) -> Comparison | None:
    """The t-test of mean(a) - mean(b) (module docstring); None when neither side has two seeds. A side of one
    seed or without spread (every seed equal) is taken as exact: the other side's seeds are tested against its
    value (Welch's test with that side's variance 0); both such sides make the difference exact: p = 0 when
    the means differ, else 1."""
    a, b = _without_rounding_spread(a), _without_rounding_spread(b)
    if not a or not b or max(len(a), len(b)) < 2:
        return None
    difference = float(np.mean(a) - np.mean(b))
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        p = 0.0 if difference != 0 else 1.0
        return Comparison(a, b, "no spread: exact", difference, p, difference, difference)
    if np.ptp(a) > 0 and np.ptp(b) > 0:
        result = stats.ttest_ind(a, b, equal_var=False)
        test = "Welch t"
        low, high = result.confidence_interval(1 - ALPHA)
    elif np.ptp(b) == 0:  # one seed, or seeds without spread: Welch's test reduces to this one
        result = stats.ttest_1samp(a, b[0])
        test = "one-sample t against b"
        low, high = result.confidence_interval(1 - ALPHA)
        low, high = low - b[0], high - b[0]  # the interval of mean(a), moved to the difference
    else:
        result = stats.ttest_1samp(b, a[0])
        test = "one-sample t against a"
        low, high = result.confidence_interval(1 - ALPHA)
        low, high = a[0] - high, a[0] - low
    return Comparison(a, b, test, difference, float(result.pvalue), float(low), float(high))


def _without_rounding_spread(values: Sequence[float]) -> tuple[float, ...]:
    """The values, or their mean each when they differ by rounding only (1e-12 relative): equal seeds whose
    means were summed in another order have no spread to test."""
    values = tuple(float(v) for v in values)
    if values and np.ptp(values) <= 1e-12 * max(1.0, float(np.max(np.abs(values)))):
        return (float(np.mean(values)),) * len(values)
    return values


def verdict(comparison: Comparison | None, lower: bool, n: int) -> str:
    """holds / fails / undecided for the claim mean(a) < mean(b) (`lower`) or mean(a) > mean(b)."""
    if comparison is None or not comparison.p_value < ALPHA:
        return f"undecided at n = {n}"
    return HOLDS if (comparison.difference < 0) == lower else FAILS


def evaluate_claims(rows: Sequence[EvalRow], ref: tuple[float, float]) -> list[Claim]:
    """Every claim (module docstring) that the rows hold both sides of, per terrain in TERRAINS order."""
    claims: list[Claim] = []
    for terrain in TERRAINS:
        by_method = {m: [r for r in rows if r.method == m and r.terrain == terrain] for m in METHODS}
        present = [m for m in METHODS if by_method[m]]
        violation = {m: per_seed_average(by_method[m], "violation") for m in present}
        volume = {m: per_seed_front_average(by_method[m], ref, "hypervolume") for m in present}
        pairs = [("(a)", "cncp", other, "violation", True) for other in CONDITIONED[1:]]
        pairs += [("(b)", "cncp", other, "hypervolume", False) for other in CONDITIONED[1:]]
        pairs += [("(c)", oracle, m, metric, metric == "violation") for oracle in ORACLES
                  for metric in ("violation", "hypervolume") for m in CONDITIONED]
        for label, a, b, metric, lower in pairs:
            values = violation if metric == "violation" else volume
            if a in present and b in present:
                claims.append(_comparison_claim(label, terrain, a, b, metric, lower, values[a], values[b]))
        if "cncp" in present:
            claims.append(monotone_claim(by_method["cncp"], terrain))
    return claims


def _comparison_claim(label: str, terrain: str, a: str, b: str, metric: str, lower: bool,
                      a_values: Mapping[int, float], b_values: Mapping[int, float]) -> Claim:
    a_seeds = [v for v in a_values.values() if math.isfinite(v)]
    b_seeds = [v for v in b_values.values() if math.isfinite(v)]
    name = "average violation" if metric == "violation" else "hypervolume (mean over vx)"
    relation = "<" if lower else ">"
    text = f"{METHODS[a].label} {name} {relation} {METHODS[b].label}'s"
    n = max(len(a_seeds), len(b_seeds))
    seeds = f"{len(a_seeds)} vs {len(b_seeds)}"
    if not a_seeds or not b_seeds:
        return Claim(label, terrain, text, verdict(None, lower, n), "no finite per-seed value on one side", seeds,
                     "none")
    result = compare(a_seeds, b_seeds)
    scale = 100.0 if metric == "hypervolume" else 1.0  # hypervolume in units of 1e-2, as Table II
    unit = " (×10⁻²)" if scale != 1 else ""
    difference = float(np.mean(a_seeds) - np.mean(b_seeds))
    evidence = (f"means {np.mean(a_seeds) * scale:.3f} vs {np.mean(b_seeds) * scale:.3f}{unit}, difference "
                f"{difference * scale:+.3f}, ")
    if result is None:
        return Claim(label, terrain, text, verdict(None, lower, n), evidence + "no test (one seed on each side)",
                     seeds, "none", None, difference)
    evidence += (f"95 % CI [{result.ci_low * scale:+.3f}, {result.ci_high * scale:+.3f}], "
                 f"p = {result.p_value:.3g}")
    test = result.test.replace("against a", f"against {METHODS[a].label}'s value").replace(
        "against b", f"against {METHODS[b].label}'s value")
    return Claim(label, terrain, text, verdict(result, lower, n), evidence, seeds, test, result.p_value, difference)


def monotone_claim(rows: Sequence[EvalRow], terrain: str, tolerance: float = MONOTONE_TOLERANCE) -> Claim:
    """(d): per seed and vx, no cost at a smaller epsilon exceeds the cost at a larger one by more than
    `tolerance`; evidence: the largest such excess (its seed, vx and the two epsilons)."""
    cells: dict[tuple[int, float], dict[float, list[float]]] = {}
    for r in rows:
        if math.isfinite(r.epsilon) and math.isfinite(r.cost):
            cells.setdefault((r.seed, r.vx), {}).setdefault(r.epsilon, []).append(r.cost)
    seeds = len({seed for seed, _ in cells})
    text = f"CNCP noise falls as ε falls (cost non-decreasing in ε, every seed and vx, tolerance {tolerance:g})"
    worst: tuple[float, int, float, float, float] | None = None
    for (seed, vx), by_eps in sorted(cells.items()):
        costs = {eps: float(np.mean(c)) for eps, c in by_eps.items()}
        for lo, hi in itertools.combinations(sorted(costs), 2):
            excess = costs[lo] - costs[hi]
            if worst is None or excess > worst[0]:
                worst = (excess, seed, vx, lo, hi)
    if worst is None:  # fewer than two epsilons anywhere
        return Claim("(d)", terrain, text, f"undecided at n = {seeds}", "fewer than 2 ε per seed and vx",
                     str(seeds), "every seed")
    excess, seed, vx, lo, hi = worst
    where = f"(seed {seed}, vx {vx:g} m/s, ε {hi:g} → {lo:g})"
    evidence = (f"largest rise of cost as ε falls: {excess:+.4f} {where}" if excess > 0 else
                f"the cost falls at every smaller ε; least fall {-excess:.4f} {where}")
    return Claim("(d)", terrain, text, FAILS if excess > tolerance else HOLDS, evidence, str(seeds), "every seed")


def claims_markdown(claims: Sequence[Claim]) -> str:
    """The Claims table: one row per claim, with its verdict and evidence."""
    return markdown_table(["", "Terrain", "Claim", "Verdict", "Evidence", "n (seeds)", "Test"],
                          [[c.label, TERRAINS[c.terrain], c.claim, f"**{c.verdict}**", c.evidence, c.n, c.test]
                           for c in claims])


def claims_note() -> str:
    """What the verdicts mean and how they are computed (under the Claims table)."""
    return (f"Each row is one two-sided test at {ALPHA * 100:g} % (no correction for the number of rows): **holds** "
            "when the difference is significant in the claimed direction, **fails** when it is significant the "
            "other way, **undecided at n = N** otherwise. Per-seed values: the average violation of Table I and "
            "the hypervolume of Table II averaged over vx (its Avg. row; the oracles' fronts pool their runs of a "
            "seed). Welch's t-test (scipy.stats.ttest_ind, unequal variances) when both methods have two or more "
            "seeds; when one has a single seed (an oracle trained once) or no spread, a one-sample t-test of the "
            "other's seeds against that value, taken as exact; the CI is the 95 % interval of the difference of "
            "means (first minus second). Seeds without spread on both sides make the difference exact (p = 0 "
            "when the means differ). (d) checks every seed and speed: it fails when a cost at a smaller ε exceeds "
            f"the cost at a larger ε by more than {MONOTONE_TOLERANCE:g} (normalized cost).")
