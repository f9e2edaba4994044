"""One output guard (docs/reliability.md, third round): no output option of any command lands on an
input or on a file of a policy or run directory the command reads, symlinks followed; an export over
another policy's export needs --force."""

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from quietpaw.cli import main
from quietpaw.config import ConfigError
from quietpaw.outputs import Output, check_outputs

from cli_errors import one_line_error as refused


SHIPPED = Path(__file__).resolve().parent.parent / "policies" / "conc-flat"


def snapshot(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir()) if p.is_file()}


@pytest.fixture
def export(standing_policy, tmp_path):
    copy = tmp_path / "export"
    shutil.copytree(standing_policy, copy)
    return copy


@pytest.mark.slow
@pytest.mark.parametrize("command", [
    ["sim2sim", "{E}", "--duration", "0.5", "--settle", "0", "--csv", "{E}/policy.json"],
    ["sim2sim", "{E}", "--compare", "--duration", "0.5", "--settle", "0", "--report", "{E}/policy.onnx"],
    ["sim2sim", "{E}", "--duration", "0.5", "--settle", "0", "--plot", "{E}/policy.onnx"],
    ["sim2sim", "{E}/policy.onnx", "--duration", "0.5", "--settle", "0", "--csv", "{E}/policy.json"],
    ["deploy", "{E}", "--interface", "lo", "--domain-id", "201", "--no-keyboard", "--log", "{E}/policy.onnx"],
    ["calibrate-surface", "{E}", "--out", "{E}/policy.json"],
    ["sim2sim", "{E}", "--duration", "0.5", "--settle", "0", "--csv", "{T}/link-to-json"],
    ["sim2sim", "{E}", "--duration", "0.5", "--settle", "0", "--csv", "{T}/same.png", "--plot", "{T}/same.png"],
])
def test_no_output_lands_on_the_policy_it_reads(export, tmp_path, capsys, command):
    os.symlink(export / "policy.json", tmp_path / "link-to-json")
    before = snapshot(export)
    argv = [a.replace("{E}", str(export)).replace("{T}", str(tmp_path)) for a in command]
    refused(capsys, argv, "expected")
    assert snapshot(export) == before


@pytest.mark.slow
def test_the_message_names_the_option_the_file_and_where_a_symlink_leads(export, tmp_path, capsys):
    os.symlink(export / "policy.json", tmp_path / "link")
    err = refused(capsys, ["sim2sim", str(export), "--duration", "0.5", "--csv", str(tmp_path / "link")],
                  "--csv", f"(= {export / 'policy.json'})", "policy.json of the policy directory")
    assert err.startswith("quietpaw sim2sim: error: --csv ")


def test_audio_never_writes_over_its_recording(tmp_path, capsys):
    log = tmp_path / "log.npz"
    np.savez(log, dt=0.002)
    before = log.read_bytes()
    refused(capsys, ["audio", str(log), "--simulate", str(log)], "--simulate", "the input RECORDING")
    refused(capsys, ["audio", str(log), "--plot", str(log)], "--plot", "the input RECORDING")
    assert log.read_bytes() == before


def test_curves_and_eval_never_write_over_a_run_file(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.csv").write_text("iteration\n1\n")
    (run / "eval.csv").write_text("kept\n")
    os.symlink(run / "metrics.csv", tmp_path / "m.png")
    refused(capsys, ["curves", str(run), "--out", str(tmp_path / "m.png")], "metrics.csv of the run")
    refused(capsys, ["eval", str(run), "--out", str(run)], "its eval.csv", "of the run")
    assert (run / "metrics.csv").read_text() == "iteration\n1\n" and (run / "eval.csv").read_text() == "kept\n"


def test_eval_and_demo_never_write_into_a_run_or_policy_they_read(tmp_path, capsys):
    """An output folder that is the run read (directly, by a checkpoint in it or through a symlink) is refused
    even where none of its files would be replaced; inside one, every file the demo writes is checked."""
    run = tmp_path / "run"
    (run / "clips").mkdir(parents=True)
    for name, text in (("config.json", "{}"), ("metrics.csv", "iteration\n1\n"), ("last.pt", "x"),
                       ("clips/demo.mp4", "an earlier clip")):
        (run / name).write_text(text)
    os.symlink(run, tmp_path / "link-to-run")
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    refused(capsys, ["eval", str(run), "--out", str(run)], f"--out {run} is the run {run} this command reads")
    refused(capsys, ["eval", str(run), "--out", str(tmp_path / "link-to-run")], f"(= {run})", "is the run")
    for policy in (run, run / "last.pt"):
        refused(capsys, ["demo", "--policy", str(policy), "--out", str(run), "--no-video"],
                f"--out {run} is the policy {run} this command reads")
    refused(capsys, ["demo", "--policy", str(run), "--out", str(run / "clips")], "its demo.mp4",
            "clips/demo.mp4 of the policy")
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before
    assert sorted(p.name for p in run.iterdir()) == ["clips", "config.json", "last.pt", "metrics.csv"]


def test_a_symlink_loop_is_named_not_a_traceback(tmp_path):
    loop = tmp_path / "loop"
    os.symlink(loop, loop)
    with pytest.raises(ConfigError, match="symlink loop"):
        check_outputs([Output("--csv", loop / "x.csv")])


@pytest.mark.slow
def test_export_over_another_policys_export_needs_force(tmp_path, capsys):
    out = tmp_path / "conc-flat"
    shutil.copytree(SHIPPED, out)
    before = snapshot(out)
    cncp = SHIPPED.parent / "cncp-flat"
    refused(capsys, ["export", str(cncp), "--out", str(out)], "holds the export of another policy",
            "conc (policy.pt, iteration 1000)", "--force")
    assert snapshot(out) == before
    assert main(["export", str(SHIPPED), "--out", str(out)]) == 0  # the same policy again: no --force needed
    assert json.loads((out / "policy.json").read_text())["method"] == "conc"
    assert main(["export", str(cncp), "--out", str(out), "--force"]) == 0
    assert json.loads((out / "policy.json").read_text())["method"] == "cncp"
    assert (out / "policy.pt").read_bytes() == before["policy.pt"]  # the rest of the folder kept
