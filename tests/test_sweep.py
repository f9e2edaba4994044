"""`quietpaw sweep` on a real local Ray instance: a tiny grid trains, reports, reruns without training, resumes runs
killed mid-way (a `quietpaw train` process, and a Ray worker that Ray retries), and `sweep status` tells each state."""

import contextlib
import csv
import io
import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from quietpaw.cli import main
from quietpaw.policy.checkpoint import load_checkpoint
from quietpaw.policy.methods import MORL_COST_WEIGHTS
from quietpaw.learn.runner import RunLock
from quietpaw.evaluation.rollout_grid import DEFAULT_EPSILONS
from quietpaw.sweep.plan import make_plan, save_plan
from quietpaw.sweep.tasks import RunOutcome

from tiny import NUM_ENVS, OVERRIDES as TINY, THREADS

ITERATIONS = 4  # a kill after the second iteration still lands mid-way
SIZES = ["--num-envs", str(NUM_ENVS), "--checkpoint-every", "1", *THREADS, "--logger", "none"]
EVAL = ["--epsilons", "0", "1", "--speeds", "1.0", "--eval-episodes", "1", "--eval-duration", "1.0",
        "--eval-settle", "0.5"]
METHODS = ("cncp", "conc", "rc")  # rc's run directory is given a corrupt config.json: it fails


def sweep(root, *extra) -> int:
    return main(["sweep", "paper", "--root", str(root), "--terrain", "flat", "--seeds", "1", "--methods", *METHODS,
                 "--iterations", str(ITERATIONS), *SIZES, *EVAL, *extra, *TINY])


def metrics_rows(run_dir) -> list[list[str]]:
    if not (run_dir / "metrics.csv").is_file():
        return []
    with open(run_dir / "metrics.csv", newline="") as f:
        return list(csv.reader(f))[1:]


def wait_for_rows(run_dir, rows: int, alive=lambda: True, timeout=600.0) -> None:
    # a deadline, not a wait: a Ray worker's start and two tiny iterations took over 180 s beside a training run
    deadline = time.monotonic() + timeout
    while len(metrics_rows(run_dir)) < rows:
        assert alive() and time.monotonic() < deadline, f"{run_dir} never reached {rows} rows of metrics.csv"
        time.sleep(0.02)


def kill_the_worker_once_it_has_trained(run_dir, killed: dict) -> None:
    """SIGKILL the Ray worker training `run_dir` (its pid is in the run's lock) once metrics.csv has 2 rows."""
    try:
        wait_for_rows(run_dir, 2)
        pid = int(re.search(r"pid (\d+)", (run_dir / ".lock").read_text())[1])
        assert pid != os.getpid()
        os.kill(pid, signal.SIGKILL)
        killed["rows"] = metrics_rows(run_dir)
    except BaseException as exc:  # the test fails on it, not the thread
        killed["error"] = exc


def status_of(root) -> dict[str, list[str]]:
    """`quietpaw sweep status`'s table: run -> [state, iteration, last checkpoint, wall time, note]."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["sweep", "status", "--root", str(root)]) == 0
    lines = [line for line in out.getvalue().splitlines() if line.startswith("| ")][1:]  # below the header
    return {cells[0]: cells[1:] for cells in ([c.strip() for c in line.strip("|").split("|")] for line in lines)}


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """One sweep over cncp, conc and rc on flat ground, and what it printed. Before it, a `quietpaw train` of
    conc-flat-s0 is killed after its second iteration, and rc-flat-s0 gets a corrupt config.json; during it, the
    Ray worker training cncp-flat-s0 is killed after that run's second iteration."""
    root = tmp_path_factory.mktemp("sweep") / "runs"
    conc = root / "conc-flat-s0"
    cli = "import sys; from quietpaw.cli import main; sys.exit(main())"
    train = subprocess.Popen([sys.executable, "-c", cli, "train", "--method", "conc", "--run-dir", str(conc),
                              "--iterations", "50", "--no-progress", *SIZES, *TINY], stdout=subprocess.DEVNULL)
    try:
        wait_for_rows(conc, 2, alive=lambda: train.poll() is None)
    finally:
        train.send_signal(signal.SIGKILL)
        train.wait()
    killed = {"conc-flat-s0": metrics_rows(conc)}
    (root / "rc-flat-s0").mkdir()
    (root / "rc-flat-s0" / "config.json").write_text("{not json")
    save_plan(root, make_plan("flat", 1, METHODS, iterations=ITERATIONS))  # what the sweep saves first
    status_before = status_of(root)

    import ray  # here, not at the top: only the worker that runs the sweep pays for importing it

    # Ray starts its workers 15 nice steps below this process; in a parallel suite that starves them behind the
    # other test workers, so here they run at this process's priority (the sweep itself keeps Ray's default)
    with pytest.MonkeyPatch.context() as env:
        env.setenv("RAY_worker_niceness", "0")
        ray.init(num_cpus=2, include_dashboard=False)
    try:
        worker: dict = {}
        killer = threading.Thread(target=kill_the_worker_once_it_has_trained, args=(root / "cncp-flat-s0", worker))
        killer.start()
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            code = sweep(root)
        killer.join()
        assert "error" not in worker, worker.get("error")
        killed["cncp-flat-s0"] = worker["rows"]
        yield {"root": root, "code": code, "out": out.getvalue(), "killed": killed, "status_before": status_before}
    finally:
        ray.shutdown()


@pytest.mark.slow
def test_a_tiny_sweep_trains_its_runs_and_reports_both_methods(swept):
    root = swept["root"]
    assert swept["code"] == 1  # rc failed
    for name in ("cncp-flat-s0", "conc-flat-s0"):
        assert load_checkpoint(root / name / "last.pt")["iteration"] == ITERATIONS
    report = (root / "report" / "flat" / "report.md").read_text()
    table1 = report.split("## Table I")[1].split("##")[0]
    assert "| CNCP |" in table1 and "| CONC |" in table1 and "R&C" not in table1
    assert "| 1 |" in report.split("## Table II")[1]  # Table II: a row per target speed
    assert (root / "report" / "flat" / "pareto_flat.png").is_file()  # Fig. 3


@pytest.mark.slow
def test_a_failed_run_makes_the_report_partial_and_names_it(swept):
    report = (swept["root"] / "report" / "flat" / "report.md").read_text()
    header = report.split("## Table I")[0]
    assert "Partial report" in header and "1 of 3 planned runs are missing" in header
    assert re.search(r"rc-flat-s0 \(failed: .*config\.json", header)
    assert re.search(r"rc-flat-s0: failed: .*config\.json", swept["out"])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["conc-flat-s0", "cncp-flat-s0"])  # a killed `quietpaw train`; a killed Ray worker
def test_a_run_killed_mid_way_is_resumed_with_each_iteration_once(swept, name):
    before = swept["killed"][name]
    assert 2 <= len(before) < ITERATIONS  # killed mid-way
    rows = metrics_rows(swept["root"] / name)
    assert [int(r[0]) for r in rows] == list(range(1, ITERATIONS + 1))
    # resumed from its checkpoint, not started over: the rows through it are the killed process's own
    start = int(re.search(rf"{name}: resumed from iteration (\d+), trained to {ITERATIONS}", swept["out"])[1])
    assert 1 <= start <= len(before) and rows[:start] == before[:start]


@pytest.mark.slow
def test_a_second_sweep_trains_nothing(swept, capsys):
    root = swept["root"]
    files = [root / n / f for n in ("cncp-flat-s0", "conc-flat-s0") for f in ("metrics.csv", "last.pt", "config.json")]
    files.append(root / "report" / "flat" / "report.md")
    stamps = [f.stat().st_mtime_ns for f in files]
    capsys.readouterr()
    assert sweep(root) == 1  # rc fails again
    out = capsys.readouterr().out
    assert [f.stat().st_mtime_ns for f in files] == stamps
    assert f"cncp-flat-s0: done already (iteration {ITERATIONS}); skipped" in out
    assert f"conc-flat-s0: done already (iteration {ITERATIONS}); skipped" in out
    assert "report flat: up to date" in out and "0 trained now" in out


@pytest.mark.slow
def test_status_tells_every_state(swept):
    before = swept["status_before"]  # after the kill, before the sweep
    assert before["cncp-flat-s0"][:3] == ["pending", "—", "—"]
    conc = swept["killed"]["conc-flat-s0"]
    assert before["conc-flat-s0"][:2] == ["interrupted", f"{len(conc)}/{ITERATIONS}"]

    root = swept["root"]
    save_plan(root, make_plan("flat", 1, [*METHODS, "ppo"], iterations=ITERATIONS))  # ppo: planned, never started
    lock = RunLock(root / "cncp-flat-s0")  # held here, through a descriptor of its own
    try:
        rows = status_of(root)
    finally:
        lock.release()
    assert rows["cncp-flat-s0"][0] == "running" and f"pid {os.getpid()}" in rows["cncp-flat-s0"][4]
    assert rows["conc-flat-s0"][:3] == ["done", f"{ITERATIONS}/{ITERATIONS}", str(ITERATIONS)]
    assert rows["rc-flat-s0"][0] == "failed" and "config.json" in rows["rc-flat-s0"][4]
    assert rows["ppo-flat-s0"][:3] == ["pending", "—", "—"]
    assert status_of(root)["cncp-flat-s0"][0] == "done"  # the lock released


def test_the_dry_run_prints_every_run_with_its_samples_and_starts_nothing(tmp_path, capsys):
    root = tmp_path / "runs"
    weights = [str(0.01 * k) for k in range(1, 9)]
    assert main(["sweep", "paper", "--root", str(root), "--dry-run", "--seeds", "2", "--methods", "saferl", "morl",
                 "--morl-weights", *weights, "--iterations", "10", "--num-envs", "100", "--samples-per-s", "1000",
                 "--max-parallel", "4"]) == 0
    out = capsys.readouterr().out
    runs = re.findall(r"^\| (\S+-s\d\S*) \| pending \| 10 \| 2 \| 0 \| 24,000 \|$", out, re.M)
    assert len(runs) == 2 * 2 * 16 and "saferl-rough-s1-e0.6" in runs and "morl-flat-s0-w0.03" in runs
    # 64 runs of 24,000 samples at 1,000 samples/s, 4 at once: 16 rounds of 24 s
    assert "1,536,000 samples" in out and "about 0:06:24" in out
    assert not root.exists()
    assert main(["sweep", "paper", "--root", str(root), "--dry-run", "--terrain", "flat", "--methods", "morl",
                 "--samples-per-s", "1000"]) == 0  # without --morl-weights: the default grid, one per epsilon
    out = capsys.readouterr().out
    assert [f"morl-flat-s{s}-w{w:g}" for s in range(3) for w in MORL_COST_WEIGHTS] == re.findall(
        r"^\| (morl-flat-s\d-w\S+) \|", out, re.M)


def test_oracles_train_their_own_seeds_and_iterations(tmp_path, capsys):
    root = tmp_path / "runs"
    assert main(["sweep", "paper", "--root", str(root), "--dry-run", "--terrain", "flat", "--oracle-seeds", "1",
                 "--iterations", "10", "--oracle-iterations", "4", "--num-envs", "100", "--samples-per-s", "1000",
                 "--max-parallel", "1"]) == 0
    out = capsys.readouterr().out
    rows = {m[0]: m[1:] for m in re.findall(r"^\| (\S+-s\d\S*) \| pending \| (\d+) \| 2 \| 0 \| ([\d,]+) \|$",
                                            out, re.M)}
    conditioned = {f"{m}-flat-s{s}" for m in ("cncp", "conc", "rc") for s in range(3)}
    oracles = {*(f"saferl-flat-s0-e{e:g}" for e in DEFAULT_EPSILONS),
               *(f"morl-flat-s0-w{w:g}" for w in MORL_COST_WEIGHTS), "ppo-flat-s0"}
    assert set(rows) == conditioned | oracles  # one oracle seed: no saferl-flat-s1-..., no ppo-flat-s2
    assert all(rows[n] == ("10", "24,000") for n in conditioned)  # 10 iterations x 100 envs x 24 steps
    assert all(rows[n] == ("4", "9,600") for n in oracles)
    # 9 x 24,000 + 17 x 9,600 samples, one run at a time at 1,000 samples/s
    assert "26 planned runs (9 at 10 iterations, 17 at 4 iterations), 26 to train: 379,200 samples" in out
    assert "about 0:06:19" in out


@pytest.mark.slow
def test_a_changed_oracle_iteration_count_follows_the_resume_rules(tmp_path, capsys):
    """An oracle trained to its count is done; a larger --oracle-iterations resumes it (each iteration once); a
    smaller one leaves it as it is (a run is never cut back), in the task, `sweep status`, the dry run and the
    terrain's report, while the unfinished conditioned run is missing from the report."""
    from quietpaw.sweep.plan import EvalSettings, train_configs
    from quietpaw.sweep.results import report_terrain
    from quietpaw.sweep.tasks import train_run

    root = tmp_path / "runs"
    ppo = root / "ppo-flat-s0"
    evaluation = EvalSettings(epsilons=(0.0, 1.0), speeds=(1.0,), episodes=1, duration_s=1.0, settle_s=0.5)

    def plan(oracle_iterations):
        p = make_plan("flat", 1, ["cncp", "ppo"], iterations=ITERATIONS, oracle_iterations=oracle_iterations,
                      evaluation=evaluation, num_envs=NUM_ENVS, checkpoint_interval=1, torch_threads=1,
                      physics_threads=1, overrides=tuple(TINY), logger="none")
        save_plan(root, p)
        return p, train_configs(p)["ppo-flat-s0"]

    p, cfg = plan(2)
    assert (cfg.iterations, train_configs(p)["cncp-flat-s0"].iterations) == (2, ITERATIONS)
    assert train_run(cfg, str(ppo), "none") == RunOutcome("ppo-flat-s0", "created", 0, 2)
    status = status_of(root)
    assert status["ppo-flat-s0"][:3] == ["done", "2/2", "2"] and status["cncp-flat-s0"][0] == "pending"

    p, cfg = plan(3)
    assert status_of(root)["ppo-flat-s0"][:2] == ["interrupted", "2/3"]
    assert train_run(cfg, str(ppo), "none") == RunOutcome("ppo-flat-s0", "resumed", 2, 3)
    assert [int(r[0]) for r in metrics_rows(ppo)] == [1, 2, 3]

    p, cfg = plan(2)
    stamps = [(ppo / f).stat().st_mtime_ns for f in ("metrics.csv", "last.pt")]
    assert train_run(cfg, str(ppo), "none") == RunOutcome("ppo-flat-s0", "skipped", 3, 3)
    assert [(ppo / f).stat().st_mtime_ns for f in ("metrics.csv", "last.pt")] == stamps
    assert status_of(root)["ppo-flat-s0"][:3] == ["done", "3/2", "3"]
    capsys.readouterr()
    assert main(["sweep", "paper", "--root", str(root), "--dry-run", "--terrain", "flat", "--seeds", "1",
                 "--methods", "cncp", "ppo", "--iterations", str(ITERATIONS), "--oracle-iterations", "2", *SIZES,
                 "--samples-per-s", "1000", *TINY]) == 0
    assert re.search(r"^\| ppo-flat-s0 \| done \| 2 \| 1 \| 0 \| 0 \|$", capsys.readouterr().out, re.M)

    outcome = report_terrain(str(root), p, "flat", 1)
    assert (outcome.runs, outcome.missing) == (1, {"cncp-flat-s0": "not finished"})
    assert (root / "report" / "flat" / "eval" / "unconditioned" / "eval.csv").is_file()


@pytest.mark.parametrize("argv, expected", [
    (["--methods", "morl", "--morl-weights", "0.1", "0.2"], "morl needs --morl-weights: 8 distinct cost weights"),
    (["--methods", "cncp", "--ppo.learning-rat", "3e-4"], "did you mean --ppo.learning-rate?"),
    (["--methods", "cncp", "--eval-duration", "1", "--eval-settle", "2"], "--eval-settle 2: expected less than"),
    (["--methods", "saferl", "--epsilons", "0", "1.5"], "epsilons: [1.5] outside [0, 1]"),
    (["--methods", "cncp", "--dry-run", "--samples-per-s", "100", "--max-parallel", "0"],
     "--max-parallel 0: expected a positive number of runs"),
    (["--oracle-seeds", "0"], "--oracle-seeds 0: expected a positive number of seeds"),
    (["--oracle-iterations", "-3", "--dry-run", "--samples-per-s", "100"],
     "--oracle-iterations -3: expected a positive number of iterations"),
    (["--iterations", "0"], "--iterations 0: expected a positive number of iterations"),
])
def test_bad_input_is_one_line_and_touches_nothing(argv, expected, tmp_path, capsys):
    assert main(["sweep", "paper", "--root", str(tmp_path / "runs"), *argv]) == 2
    out, err = capsys.readouterr()
    assert expected in err and len(err.splitlines()) == 1 and out == ""
    assert not (tmp_path / "runs").exists()


def test_without_ray_the_sweep_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    assert main(["sweep", "paper", "--root", str(tmp_path / "runs"), "--methods", "cncp"]) == 2
    assert capsys.readouterr().err == "quietpaw sweep: error: quietpaw sweep needs Ray: pip install 'quietpaw[sweep]'\n"
