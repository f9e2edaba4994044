"""docs/results/ is what benchmarks/results.py writes from the saved evaluations there: no table is edited by hand."""

import importlib.util
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def results():
    spec = importlib.util.spec_from_file_location("results_script", REPO / "benchmarks" / "results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow  # seven reports with their figures: about 20 s of one core
def test_committed_tables_and_figures_are_what_their_inputs_give(results, tmp_path, monkeypatch):
    monkeypatch.chdir(REPO)  # the reports name their inputs by paths from the repository root
    results.write_all(tmp_path, simulate=False)
    written = {str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file()}
    assert {"report.md", "summary.md", "shipped/report.md", "rough/1000/report.md"} <= written
    assert results.differing(tmp_path, REPO / "docs" / "results") == []


def test_every_saved_evaluation_is_an_input_of_a_table(results):
    used = {REPO / p for inputs in results.REPORTS.values() for p in inputs}
    used |= {REPO / p for columns in results.SUMMARY.values() for _, p in columns}
    saved = {p.parent for p in (REPO / "docs" / "results").rglob("eval.csv")}
    assert saved == used


def test_differing_names_a_changed_and_a_missing_file(results, tmp_path):
    written, committed = tmp_path / "written", tmp_path / "committed"
    for root in (written, committed):
        (root / "sub").mkdir(parents=True)
        (root / "same.md").write_text("| a |\n")
        (root / "sub" / "changed.md").write_text("| 0.130 |\n")
    (committed / "sub" / "changed.md").write_text("| 0.131 |\n")  # same size, one byte differs
    (written / "new.md").write_text("x")
    mine = os.stat(written / "sub" / "changed.md")  # same size and time: only the bytes tell them apart
    os.utime(committed / "sub" / "changed.md", ns=(mine.st_atime_ns, mine.st_mtime_ns))
    assert results.differing(written, committed) == ["new.md", "sub/changed.md"]
