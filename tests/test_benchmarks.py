"""The benchmark scripts (benchmarks/README.md) stay runnable: each is listed with the docs section that
holds its figure, each one's --help works, and those whose smallest real run takes under ~20 s on the
2-core machine (fidelity, cost_gradient, model_gap) do it here, marked slow."""

import ast
import json
import math
import re
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "benchmarks"
SCRIPTS = sorted(p.name for p in BENCH.glob("*.py"))
GO2_WEIGHT_N = 15.21 * 9.81
# | [name.py](name.py) | what it measures | docs/file.md, "heading" |
ROW = re.compile(r'^\| \[(?P<name>[\w.]+\.py)\]\((?P=name)\) \| .+ \| (?P<doc>[\w/.-]+\.md), "(?P<heading>[^"]+)" \|$')


def readme_rows() -> list[re.Match]:
    lines = (BENCH / "README.md").read_text().splitlines()
    return [m for m in map(ROW.match, lines) if m]


def test_readme_lists_every_script_once_with_a_heading_that_exists():
    rows = readme_rows()
    assert sorted(m["name"] for m in rows) == SCRIPTS
    for m in rows:
        headings = [line.lstrip("#").strip() for line in (REPO / m["doc"]).read_text().splitlines()
                    if line.startswith("#")]
        assert any(h.startswith(m["heading"]) for h in headings), f"{m['name']}: {m['heading']!r} not in {m['doc']}"


@pytest.mark.parametrize("name", SCRIPTS)
def test_help_prints_the_scripts_description_and_exits_0(name, monkeypatch, capsys):
    path = BENCH / name
    monkeypatch.setattr(sys, "argv", [str(path), "--help"])
    with pytest.raises(SystemExit) as exit_:
        runpy.run_path(str(path), run_name="__main__")
    assert exit_.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    summary = " ".join(ast.get_docstring(ast.parse(path.read_text())).splitlines()[0].split())
    assert out.startswith(f"usage: {name}") and summary in out


def run_script(name: str, *args: str, timeout: float = 300) -> str:
    """Run benchmarks/NAME as a newcomer does (from the repository root); its stdout, or the failure."""
    proc = subprocess.run([sys.executable, str(BENCH / name), *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


@pytest.mark.slow
def test_fidelity_compares_each_sequence_with_the_full_model_itself():
    rows = json.loads(run_script("fidelity.py", "--json", "--solver"))
    assert sorted({(r["sequence"], r["model"]) for r in rows}) == sorted(
        (s, m) for s in ("trot_gentle", "trot_vigorous", "drop_10cm") for m in ("full", "mjx_default"))
    for r in rows:
        assert r["cost"] > 0 and r["peak_force"] >= r["top10_force"] > 0
        if r["model"] == "full":
            assert r["cost_rel_diff"] == r["peak_force_rel_diff"] == r["top10_force_rel_diff"] == 0
    drop = {r["model"]: r for r in rows if r["sequence"] == "drop_10cm"}
    assert all(r["peak_force"] > GO2_WEIGHT_N for r in drop.values())  # landing from 10 cm exceeds standing


@pytest.mark.slow
def test_cost_gradient_reports_every_speed_of_a_real_run(standing_policy):
    run = standing_policy.parent / "run"
    out = run_script("cost_gradient.py", str(run), "--envs", "8", "--warmup", "0")
    table = [line.split() for line in out.splitlines()[2:]]
    assert [float(r[0]) for r in table] == [0.5, 1.0, 1.5, 2.0]
    for _speed, j, level, raw, scaled in ((float(c) for c in r) for r in table):
        assert j > 0 and level == pytest.approx(10 * math.log10(j), abs=0.06) and raw >= 0 and scaled >= 0


@pytest.mark.slow
def test_model_gap_evaluates_both_ends_of_the_knob_on_the_training_model(tmp_path):
    out = run_script("model_gap.py", "policies/cncp-flat", "--edits", "base", "--episodes", "1", "--duration", "3",
                     "--out", str(tmp_path))
    rows = json.loads((tmp_path / "table.json").read_text())
    assert [(r["edit"], r["epsilon"]) for r in rows] == [("base", 0.0), ("base", 1.0)]
    assert all(math.isfinite(r["db_a"]) for r in rows)
    knob = rows[1]["db_a"] - rows[0]["db_a"]
    assert f"base {knob:.1f}" in out


def _seed_run(root: Path, name: str, knobs: list[float], scores: list[float]) -> Path:
    """A run directory's probe.csv (written by the runner's own writer) and metrics.csv, one probe per 50."""
    from quietpaw.learn.runner import write_probe_csv

    run = root / name
    run.mkdir()
    history = [{"iteration": 50 * (k + 1), "env_steps": 50 * (k + 1) * 24576, "probe_knob_mjx_db": knob,
                "probe_knob_cone_db": knob - 2, "probe_quiet_db_a": 75.0, "probe_quiet_tracking_error": 0.2,
                "probe_worst_tracking_error": 0.3, "probe_gate_falls": 1.0, "probe_gate_tracking": float(score < 0),
                "probe_gate_monotone": 1.0, "probe_score": score} for k, (knob, score) in enumerate(zip(knobs, scores))]
    write_probe_csv(run / "probe.csv", history)
    rows = "".join(f"{it},{it * 6.0}\n" for it in range(1, 50 * len(knobs) + 1))
    (run / "metrics.csv").write_text("iteration,wall_s\n" + rows)
    return run


def test_seeds_selects_best_pt_s_checkpoint_settling_and_the_median_run(tmp_path):
    seeds = runpy.run_path(str(BENCH / "seeds.py"))
    knobs = [2.0, 9.0, 8.0, 7.0, 9.0, 10.0, 8.0, 9.0]
    scores = [90.0, -9.0, -8.0, -7.0, -9.0, 95.0, -8.0, -9.0]  # two equal bests: the first is kept
    a = seeds["seed_summary"](_seed_run(tmp_path, "a", knobs, scores), 6)
    assert (a["iteration"], a["knob_mjx"], a["knob_cone"]) == (100, 9.0, 7.0)
    assert a["wall_min"] == pytest.approx(100 * 6.0 / 60) and a["failed"] == []
    tail = knobs[-6:]  # the last six probes, not the whole run
    assert a["settle_std"] == pytest.approx(math.sqrt(sum((k - sum(tail) / 6) ** 2 for k in tail) / 6))
    b = seeds["seed_summary"](_seed_run(tmp_path, "b", [5.0, 6.0], [-5.0, -6.0]), 6)
    c = seeds["seed_summary"](_seed_run(tmp_path, "c", [7.5], [50.0]), 6)
    assert c["failed"] == ["tracking"] and math.isnan(c["settle_std"])
    assert seeds["median_run"]([a, b, c])["run"] == "c"  # knobs 9, 6, 7.5
