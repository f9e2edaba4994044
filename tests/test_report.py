"""`quietpaw report`: Tables I/II and figures from a synthetic eval.csv with known numbers."""

import argparse
import csv
import math
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from quietpaw.cli import report as report_cli
from quietpaw.evaluation.pareto import hypervolume, normalize, pareto_front, sparsity_std
from quietpaw.evaluation.report import write_report

EPSILONS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.6, 0.8, 1.0)
SPEEDS = (0.5, 1.0)
SEEDS = (0, 1)
TERRAINS = ("flat", "rough")
COLUMNS = (
    "run method seed terrain epsilon cost_weight vx episodes cost cost_std violation "
    "tracking_error tracking_error_std fall_rate impact_speed_sq impact_force_top10 db_proxy"
).split()
NAN = float("nan")
# Conditioned methods: cost = eps + offset (clipped to [0, 1]), tracking = base + slope*eps + 0.02*seed.
CONDITIONED = {"cncp": (0.05, 0.20, -0.10), "conc": (0.10, 0.30, -0.05), "rc": (0.20, 0.40, -0.02)}
MORL_COSTS = [0.95 - 0.1 * k for k in range(8)]  # run k has the k-th smallest cost weight


def row(run, method, seed, terrain, eps, weight, vx, cost, tracking):
    violation = max(0.0, cost - eps) if not math.isnan(eps) else NAN
    return {
        "run": run, "method": method, "seed": seed, "terrain": terrain, "epsilon": eps,
        "cost_weight": weight, "vx": vx, "episodes": 4, "cost": cost, "cost_std": 0.01,
        "violation": violation, "tracking_error": tracking + 0.1 * (terrain == "rough"),
        "tracking_error_std": 0.01, "fall_rate": 0.0, "impact_speed_sq": 2.0 * cost + 0.1 * vx,
        "impact_force_top10": 300.0 * cost + 50.0, "db_proxy": NAN,
    }


def synthetic_rows(morl_runs=8):
    rows = []
    for seed in SEEDS:
        for terrain in TERRAINS:
            for vx in SPEEDS:
                for method, (offset, base, slope) in CONDITIONED.items():
                    for eps in EPSILONS:
                        cost = min(1.0, eps + offset)
                        rows.append(row(f"{method}_s{seed}", method, seed, terrain, eps, NAN, vx, cost,
                                        base + slope * eps + 0.02 * seed + 0.1 * vx))
                for eps in EPSILONS:
                    rows.append(row(f"saferl_e{eps}_s{seed}", "saferl", seed, terrain, eps, NAN, vx,
                                    max(0.0, eps - 0.05) + 0.01 * (seed + 1), 0.9))
                for k in range(morl_runs):
                    rows.append(row(f"morl_w{k}_s{seed}", "morl", seed, terrain, NAN, 0.5 * (k + 1), vx,
                                    MORL_COSTS[k], 0.5))
                rows.append(row(f"ppo_s{seed}", "ppo", seed, terrain, NAN, NAN, vx, 0.9, 0.25))
    return rows


def write_csv(folder: Path, rows, columns=COLUMNS) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "eval.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return folder


def table_rows(text: str, heading: str) -> list[list[str]]:
    """Cells of the first markdown table after `heading`."""
    section = text.split(heading, 1)[1]
    lines = [ln for ln in section.split("\n\n", 2)[1].splitlines() if ln.startswith("|")]
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in lines[2:]]


def table1_cells(text: str) -> dict[tuple[str, str], list[str]]:
    """{(block, method display name): [even cell, rough cell]} of Table I."""
    cells, block = {}, None
    for cells_row in table_rows(text, "## Table I"):
        if cells_row[0].startswith("*"):
            block = cells_row[0].strip("*")
        else:
            cells[(block, cells_row[0])] = cells_row[1:]
    return cells


def stat_text(per_seed) -> str:
    return f"{np.mean(per_seed):.3f} ± {np.std(per_seed):.3f}"


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    base = tmp_path_factory.mktemp("report")
    rows = synthetic_rows()
    # two evaluation folders, pooled by the report
    dirs = [write_csv(base / "eval_a", [r for r in rows if r["seed"] == 0]),
            write_csv(base / "eval_b", [r for r in rows if r["seed"] == 1])]
    path = write_report(dirs, base / "out", ref=(1.0, 1.5))
    return path, path.read_text(), rows


VIOLATION, TRACKING = "Avg normalized cost violation ↓", "Avg tracking error (m/s) ↓"


@pytest.mark.slow
def test_table1_cells_are_seed_means_with_the_lowest_in_bold(report):
    _, text, rows = report
    cells = table1_cells(text)
    saferl = [np.mean([r["violation"] for r in rows if r["method"] == "saferl" and r["seed"] == s
                       and r["terrain"] == "flat"]) for s in SEEDS]
    assert cells[(VIOLATION, "Oracle SafeRL")][0] == f"**{stat_text(saferl)}**"
    cncp = [np.mean([r["tracking_error"] for r in rows if r["method"] == "cncp" and r["seed"] == s
                     and r["terrain"] == "rough"]) for s in SEEDS]
    assert cells[(TRACKING, "CNCP")][1] == f"**{stat_text(cncp)}**"
    assert not cells[(VIOLATION, "CONC")][0].startswith("**")
    assert cells[(TRACKING, "PPO (unconstrained)")][0] == "0.250 ± 0.000"


@pytest.mark.slow
def test_table1_morl_violation_uses_descending_epsilon_matching(report):
    cells = table1_cells(report[1])
    # weights ascending -> eps 1.0, 0.8, ..., 0; violations 0, .05, .15, .25 x5 -> 1.45 / 8
    assert cells[(VIOLATION, "Oracle MORL")] == ["0.181 ± 0.000", "0.181 ± 0.000"]


@pytest.mark.slow
def test_table1_shows_dash_without_data(report):
    cells = table1_cells(report[1])
    assert cells[(VIOLATION, "PPO (unconstrained)")] == ["—", "—"]


@pytest.mark.slow
def test_morl_without_one_run_per_epsilon_shows_dash(tmp_path):
    folder = write_csv(tmp_path / "eval", synthetic_rows(morl_runs=7))
    cells = table1_cells(write_report([folder], tmp_path / "out").read_text())
    assert cells[(VIOLATION, "Oracle MORL")] == ["—", "—"]
    assert cells[(TRACKING, "Oracle MORL")] == ["0.500 ± 0.000", "0.600 ± 0.000"]


@pytest.mark.slow
def test_a_preface_stands_right_after_the_title(tmp_path):
    folder = write_csv(tmp_path / "eval", synthetic_rows())
    plain = write_report([folder], tmp_path / "plain").read_text().split("\n\n")
    with_preface = write_report([folder], tmp_path / "out", preface="Partial: two runs missing.").read_text()
    assert with_preface.split("\n\n") == [plain[0], "Partial: two runs missing.", *plain[1:]]


def expected_front_metric(rows, method, terrain, vx, seed, ref=(1.0, 1.5)):
    points = np.array([(r["cost"], r["tracking_error"]) for r in rows if r["method"] == method
                       and r["terrain"] == terrain and r["vx"] == vx and r["seed"] == seed])
    front = pareto_front(normalize(points, (0, 0), ref))
    return 100 * hypervolume(front, (1, 1)), 100 * sparsity_std(front)


@pytest.mark.slow
def test_table2_hypervolume_per_speed_and_average_with_best_in_bold(report):
    _, text, rows = report
    table = {r[0]: r[1:] for r in table_rows(text, "### Even terrain")}
    assert set(table) == {"0.5", "1", "Avg."}
    hv = {(m, vx, s): expected_front_metric(rows, m, "flat", vx, s)[0]
          for m in CONDITIONED for vx in SPEEDS for s in SEEDS}
    cncp_05 = [hv[("cncp", 0.5, s)] for s in SEEDS]
    assert table["0.5"][0] == f"**{stat_text(cncp_05)}**"  # CNCP has the largest hypervolume
    assert table["0.5"][1] == stat_text([hv[("conc", 0.5, s)] for s in SEEDS])
    avg_conc = [np.mean([hv[("conc", vx, s)] for vx in SPEEDS]) for s in SEEDS]
    assert table["Avg."][1] == stat_text(avg_conc)
    sparsity = [expected_front_metric(rows, "rc", "flat", 1.0, s)[1] for s in SEEDS]
    assert stat_text(sparsity) in table["1"][5]  # columns: HV x3, sparsity-std x3, PGMORL x3


@pytest.mark.slow
def test_report_states_reference_point_and_normalization(report):
    text = report[1]
    assert "×10⁻²" in text
    assert text.count("Reference point (normalized cost, tracking error) = (1, 1.5 m/s)") == 2
    assert "tracking error / 1.5 m/s" in text


@pytest.mark.slow
def test_figures_are_linked_and_decode(report):
    path, text, _ = report
    names = {"pareto_flat.png", "pareto_rough.png", "epsilon_curves_flat.png",
             "epsilon_curves_rough.png", "cost_vs_impacts.png"}
    for name in names:
        assert f"]({name})" in text
        image = matplotlib.image.imread(path.parent / name)
        assert image.shape[0] > 100 and image.shape[1] > 100
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")]  # no temp files left


def test_missing_csv_and_missing_columns_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nowhere: no eval\.csv"):
        write_report([tmp_path / "nowhere"], tmp_path / "out")
    folder = write_csv(tmp_path / "partial", synthetic_rows()[:3],
                       [c for c in COLUMNS if c not in ("tracking_error", "vx")])
    with pytest.raises(ValueError, match="missing required column.*vx, tracking_error"):
        write_report([folder], tmp_path / "out")


def test_bad_values_are_named(tmp_path):
    rows = synthetic_rows()[:3]
    rows[1] = {**rows[1], "method": "sac"}
    with pytest.raises(ValueError, match=r"eval\.csv:3: method 'sac' is not one of"):
        write_report([write_csv(tmp_path / "bad", rows)], tmp_path / "out")
    with pytest.raises(ValueError, match="ref: expected two positive numbers"):
        write_report([tmp_path / "bad"], tmp_path / "out", ref=(1.0, 0.0))


@pytest.mark.slow
def test_cli_writes_the_report_for_the_terrains_present(tmp_path, capsys):
    rows = [r for r in synthetic_rows() if r["method"] == "cncp" and r["terrain"] == "rough"]
    folder = write_csv(tmp_path / "eval", rows)
    parser = argparse.ArgumentParser()
    report_cli.register(parser.add_subparsers())
    args = parser.parse_args(["report", str(folder), "--out", str(tmp_path / "out"), "--ref-tracking", "2"])
    assert args.func(args) == 0
    out = tmp_path / "out"
    text = (out / "report.md").read_text()
    assert "(1, 2 m/s)" in text and "CONC" not in text
    assert table1_cells(text)[(TRACKING, "CNCP")][0] == "—"  # no even-terrain rows
    assert "No conditioned method evaluated here." in text.split("### Even terrain")[1].split("###")[0]
    assert (out / "pareto_rough.png").is_file() and not (out / "pareto_flat.png").exists()
    assert str(out / "report.md") in capsys.readouterr().out


def test_noise_knob_table_reads_the_optional_noise_columns(tmp_path):
    from quietpaw.evaluation.report import binding_table, knob_table, load_eval

    rows = synthetic_rows()
    for r in rows:  # the level follows c_hat (dL 20), the microphone the level plus 90 dB
        r["cost_db"] = 20 * (r["cost"] - 1)
        r["db_a"], r["touchdown_speed"], r["cadence"] = 90 + r["cost_db"], 0.3 + r["cost"], 12.0
    loaded = load_eval([write_csv(tmp_path / "with", rows, COLUMNS + ["cost_db", "db_a", "touchdown_speed",
                                                                       "cadence"])])
    lines = knob_table(loaded).splitlines()[2:]
    cncp = [line.split("|")[1:-1] for line in lines if line.startswith("| CNCP | Even")]
    assert [c[2].strip() for c in cncp] == ["0", "1"]
    # CNCP: c_hat = eps + 0.05 at both speeds and seeds -> level -19.0 / 0.0 dB, mic 71.0 / 90.0 dB(A)
    assert [float(c[4]) for c in cncp] == [-19.0, 0.0] and [float(c[5]) for c in cncp] == [71.0, 90.0]
    per_speed = [line.split("|")[1:-1] for line in binding_table(loaded).splitlines()[2:]
                 if line.startswith("| CNCP | Even")]
    # c_hat = min(1, eps + 0.05): at eps 1 it is 1, so the constraint binds below 1; -19 dB and -19 dB(A)
    assert [c[2].strip() for c in per_speed] == [f"{v:g}" for v in SPEEDS]
    assert all((float(c[3]), float(c[4]), float(c[5])) == (1.0, -19.0, -19.0) for c in per_speed)
    without = knob_table(load_eval([write_csv(tmp_path / "without", rows)]))
    assert "| CNCP | Even | 0 | 0.050 | — | — | — | — |" in without  # older eval.csv: not measured


# ---------------------------------------------------------------- the claims' verdicts

CLAIM_EPSILONS = (0.0, 0.2, 0.4)  # small enough that cost = eps + offset never clips: violation = offset
CLAIM_SPEEDS = (0.5, 1.0)
SPREAD = (-1.0, 0.0, 1.0)  # per-seed deviations, in units of a method's own scale


def claim_rows(offsets, tracking, scales=None, oracle_seeds=1, rise=None):
    """eval.csv rows of the conditioned methods (3 seeds) and any oracles in `offsets` (`oracle_seeds` seeds):
    method m's seed s has cost eps + offsets[m] + scales[m] * SPREAD[s] (so that average violation) and
    tracking error tracking[m] + scales[m] * SPREAD[s] at every eps (so its front is its eps-0 point).
    rise = (seed, vx, amount): CNCP's cost at eps 0 of that cell is raised to amount above its eps 0.2 cost."""
    scales = scales or {}
    rows = []
    for method, offset in offsets.items():
        seeds = range(3) if method in CONDITIONED else range(oracle_seeds)
        for seed in seeds:
            jitter = scales.get(method, 0.01) * SPREAD[seed]
            for vx in CLAIM_SPEEDS:
                for k, eps in enumerate(CLAIM_EPSILONS):
                    cost = eps + offset + jitter
                    if rise is not None and method == "cncp" and (seed, vx) == rise[:2] and eps == 0.0:
                        cost = CLAIM_EPSILONS[1] + offset + jitter + rise[2]
                    run = {"saferl": f"saferl_e{eps}_s{seed}", "morl": f"morl_w{k}_s{seed}"}.get(method,
                                                                                             f"{method}_s{seed}")
                    rows.append(row(run, method, seed, "flat", NAN if method == "morl" else eps,
                                    0.1 * (k + 1) if method == "morl" else NAN, vx, cost,
                                    tracking[method] + scales.get(method, 0.01) * SPREAD[seed]))
    return rows


def claims_of(tmp_path, rows):
    from quietpaw.evaluation.claims import evaluate_claims
    from quietpaw.evaluation.report import load_eval

    return {(c.label, c.claim): c for c in evaluate_claims(load_eval([write_csv(tmp_path / "eval", rows)]),
                                                           ref=(1.0, 1.5))}


def welch_p(a, b):
    """Welch's two-sided p-value from its formula (unequal variances, Welch-Satterthwaite df)."""
    from scipy.stats import t

    va, vb = np.var(a, ddof=1) / len(a), np.var(b, ddof=1) / len(b)
    df = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1))
    return 2 * t.sf(abs(np.mean(a) - np.mean(b)) / math.sqrt(va + vb), df)


def seed_values(offset, scale):
    return [offset + scale * d for d in SPREAD]


BASE_TRACKING = {"cncp": 0.3, "conc": 0.4, "rc": 0.4}


@pytest.mark.parametrize("rc_offset, expected", [(0.10, "holds"), (0.02, "fails"), (0.053, "undecided at n = 3")])
def test_violation_claim_comes_out_each_way_by_welchs_test(tmp_path, rc_offset, expected):
    scales = {"cncp": 0.005, "rc": 0.01}  # unequal spreads: Welch's df (so its p) differs from Student's
    claims = claims_of(tmp_path, claim_rows({"cncp": 0.05, "conc": 0.10, "rc": rc_offset}, BASE_TRACKING, scales))
    claim = claims[("(a)", "CNCP average violation < R&C's")]
    assert claim.verdict == expected and claim.n == "3 vs 3" and claim.test == "Welch t"
    cncp, rc = seed_values(0.05, 0.005), seed_values(rc_offset, 0.01)
    assert claim.p_value == pytest.approx(welch_p(cncp, rc), rel=1e-9)
    from scipy.stats import ttest_ind
    assert claim.p_value != pytest.approx(ttest_ind(cncp, rc).pvalue, rel=1e-3)  # not Student's pooled test
    assert claim.difference == pytest.approx(0.05 - rc_offset)
    assert f"means 0.050 vs {rc_offset:.3f}" in claim.evidence and f"p = {claim.p_value:.3g}" in claim.evidence
    assert claims[("(a)", "CNCP average violation < CONC's")].verdict == "holds"


def front_hypervolume(cost, tracking):
    """Hypervolume of the one-point front (cost, tracking) in the (1, 1.5 m/s) box."""
    return (1 - cost) * (1 - tracking / 1.5)


@pytest.mark.parametrize("rc_tracking, expected", [(0.6, "holds"), (0.1, "fails"), (0.302, "undecided at n = 3")])
def test_hypervolume_claim_comes_out_each_way(tmp_path, rc_tracking, expected):
    offsets = {"cncp": 0.05, "conc": 0.05, "rc": 0.05}
    claims = claims_of(tmp_path, claim_rows(offsets, {**BASE_TRACKING, "rc": rc_tracking}))
    claim = claims[("(b)", "CNCP hypervolume (mean over vx) > R&C's")]
    assert claim.verdict == expected
    # each seed's front is its eps-0 point (cost 0.05 + j, tracking + j), the same at both speeds
    cncp = [front_hypervolume(0.05 + 0.01 * d, 0.3 + 0.01 * d) for d in SPREAD]
    rc = [front_hypervolume(0.05 + 0.01 * d, rc_tracking + 0.01 * d) for d in SPREAD]
    assert claim.difference == pytest.approx(np.mean(cncp) - np.mean(rc))
    assert claim.p_value == pytest.approx(welch_p(cncp, rc), rel=1e-9)


@pytest.mark.parametrize("saferl, expected", [
    ((0.01, 0.1), ("holds", "holds")),  # less violation and a better front than CNCP's every seed
    ((0.20, 0.9), ("fails", "fails")),
    ((0.052, 0.302), ("undecided at n = 3", "undecided at n = 3")),  # inside CNCP's seeds' spread
])
def test_an_oracle_of_one_seed_is_tested_against_the_conditioned_seeds(tmp_path, saferl, expected):
    from scipy.stats import ttest_1samp

    offset, tracking = saferl
    claims = claims_of(tmp_path, claim_rows({"cncp": 0.05, "saferl": offset}, {"cncp": 0.3, "saferl": tracking},
                                            {"saferl": 0.0}))
    violation = claims[("(c)", "Oracle SafeRL average violation < CNCP's")]
    volume = claims[("(c)", "Oracle SafeRL hypervolume (mean over vx) > CNCP's")]
    assert (violation.verdict, volume.verdict) == expected
    assert violation.n == "1 vs 3" and violation.test == "one-sample t against Oracle SafeRL's value"
    cncp = seed_values(0.05, 0.01)
    assert violation.p_value == pytest.approx(ttest_1samp(cncp, offset).pvalue, rel=1e-9)
    assert violation.difference == pytest.approx(offset - 0.05)
    low, high = (float(v) for v in violation.evidence.split("95 % CI [")[1].split("]")[0].split(", "))
    half = 4.302653 * np.std(cncp, ddof=1) / math.sqrt(3)  # t(0.975, df 2): the CI of CNCP's mean, moved
    assert (low, high) == pytest.approx((offset - 0.05 - half, offset - 0.05 + half), abs=1e-3)
    saferl_front = front_hypervolume(offset, tracking)  # the lowest-cost run's point is its front
    cncp_fronts = [front_hypervolume(0.05 + 0.01 * d, 0.3 + 0.01 * d) for d in SPREAD]
    assert volume.p_value == pytest.approx(ttest_1samp(cncp_fronts, saferl_front).pvalue, rel=1e-9)
    assert not any(c.claim.startswith("Oracle MORL") for c in claims.values())  # no morl rows: not claimed


def test_every_claim_is_listed_for_a_full_grid(tmp_path):
    offsets = {"cncp": 0.05, "conc": 0.1, "rc": 0.1, "saferl": 0.01, "morl": 0.3}
    claims = claims_of(tmp_path, claim_rows(offsets, {**BASE_TRACKING, "saferl": 0.5, "morl": 0.2},
                                            {"saferl": 0.0, "morl": 0.0}))
    labels = [label for label, _ in claims]
    assert labels.count("(a)") == 2 and labels.count("(b)") == 2 and labels.count("(d)") == 1
    assert labels.count("(c)") == 2 * 2 * 3  # two oracles x violation, hypervolume x three conditioned methods
    # MORL's run k (weight 0.1 (k + 1)) costs eps_k + 0.3 = 0.3, 0.5, 0.7; matched to eps descending (weights
    # ascending: 0.4, 0.2, 0) its violations are 0, 0.3, 0.7: 0.333 on average, against CONC's 0.1
    morl = claims[("(c)", "Oracle MORL average violation < CONC's")]
    assert "means 0.333 vs 0.100" in morl.evidence and morl.verdict == "fails"


@pytest.mark.parametrize("rise, expected", [(None, "holds"), ((1, 1.0, 0.005), "holds"),
                                            ((2, 0.5, 0.02), "fails")])
def test_monotone_noise_claim_fails_when_one_seed_breaks_it(tmp_path, rise, expected):
    offsets = {"cncp": 0.05}
    claims = claims_of(tmp_path, claim_rows(offsets, {"cncp": 0.3}, rise=rise))
    [claim] = [c for (label, _), c in claims.items() if label == "(d)"]
    assert claim.verdict == expected and claim.n == "3"
    if rise is None:  # the cost rises 0.2 with every step of eps
        assert "the cost falls at every smaller ε; least fall 0.2000" in claim.evidence
    else:
        seed, vx, amount = rise
        assert f"{amount:+.4f} (seed {seed}, vx {vx:g} m/s, ε 0.2 → 0)" in claim.evidence


def test_a_difference_without_spread_is_exact_and_one_seed_each_is_untested():
    from quietpaw.evaluation.claims import compare, verdict

    assert compare([0.1] * 3, [0.2] * 3).p_value == 0.0
    assert verdict(compare([0.1] * 3, [0.2] * 3), lower=True, n=3) == "holds"
    assert verdict(compare([0.2] * 3, [0.2] * 3), lower=True, n=3) == "undecided at n = 3"
    assert compare([0.1], [0.2]) is None and verdict(None, lower=True, n=1) == "undecided at n = 1"


@pytest.mark.slow
def test_the_report_states_each_verdict_and_writes_claims_json(tmp_path):
    import json

    offsets = {"cncp": 0.05, "conc": 0.10, "rc": 0.02, "saferl": 0.052}
    rows = claim_rows(offsets, {**BASE_TRACKING, "rc": 0.302, "saferl": 0.9}, {"saferl": 0.0})
    path = write_report([write_csv(tmp_path / "eval", rows)], tmp_path / "out")
    table = {(r[0], r[2]): r for r in table_rows(path.read_text(), "## Claims")}
    assert table[("(a)", "CNCP average violation < CONC's")][3] == "**holds**"
    assert table[("(a)", "CNCP average violation < R&C's")][3] == "**fails**"
    assert table[("(b)", "CNCP hypervolume (mean over vx) > R&C's")][3] == "**undecided at n = 3**"
    assert table[("(c)", "Oracle SafeRL hypervolume (mean over vx) > CNCP's")][3] == "**fails**"
    assert table[("(c)", "Oracle SafeRL average violation < CNCP's")][5] == "1 vs 3"
    saved = json.loads((tmp_path / "out" / "claims.json").read_text())
    assert [(c["label"], c["claim"], f"**{c['verdict']}**") for c in saved] == [(r[0], r[2], r[3])
                                                                               for r in table.values()]
    assert "Welch's t-test" in path.read_text().split("## Claims")[1]


def test_seeds_equal_up_to_rounding_have_no_spread(recwarn):
    from scipy.stats import ttest_1samp

    from quietpaw.evaluation.claims import compare

    result = compare([0.1 + 0.2, 0.3, 0.3], [0.2, 0.25, 0.3])  # 0.1 + 0.2 != 0.3 in floating point
    assert result.a[0] == result.a[1] == result.a[2] and result.test == "one-sample t against a"
    # Welch's test against a side without spread is the one-sample test of the other side
    assert result.p_value == pytest.approx(ttest_1samp([0.2, 0.25, 0.3], 0.3).pvalue, rel=1e-9)
    assert not [w for w in recwarn if "catastrophic" in str(w.message)]
