"""Shared set-up for every test module: headless rendering chosen before mujoco is imported; one torch thread;
under pytest-xdist, which tests share a worker and which give way to the real-time ones."""

import os

from quietpaw.demo.gl import prefer_headless

prefer_headless()  # MUJOCO_GL is read once, at mujoco's first import

import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def standing_policy(tmp_path_factory):
    """A real one-iteration CNCP checkpoint whose actor's output layer is zeroed, exported: it
    commands the default pose whatever it sees, so the physics alone decides what happens.
    Trained once per test run (its run directory beside it, ../run); tests that change it work on a copy."""
    from quietpaw.deploy.export import export_policy
    from quietpaw.policy.config import make_train_config
    from quietpaw.policy.load import load_policy
    from quietpaw.learn.runner import Runner
    from tiny import train_kwargs

    root = tmp_path_factory.mktemp("s2s")
    cfg = make_train_config("cncp", iterations=1, **train_kwargs())
    Runner.create(cfg, root / "run").learn(progress=False)
    policy = load_policy(root / "run" / "last.pt")
    with torch.no_grad():
        policy.actor.mean_net[-1].weight.zero_()
        policy.actor.mean_net[-1].bias.zero_()
    export_policy(policy, root / "export")
    return root / "export"


# `make test` spreads the tests over pytest-xdist workers (--dist loadgroup). The tests of a module that share
# its trained runs (module-scoped fixtures) stay on one worker, which trains them once. The real-time tests (the
# DDS bridge beside a simulated robot, the browser viewer) run one at a time, first on their worker (the group of
# the most tests is handed out first): every other test lowers its worker's priority for good (YIELD nice steps),
# so on a 2-core machine the robot, bridge and viewer processes get the cores first (nothing changes where the
# suite already runs at nice 19, the lowest priority).
SHARED_RUNS = {"test_demo", "test_export", "test_rollout_grid", "test_run_records", "test_runner", "test_sweep",
               "test_train_cli"}
REAL_TIME = {"test_deploy", "test_sdk_robot", "test_web"}
YIELD = 10


def pytest_collection_modifyitems(items):
    for item in items:
        module = item.module.__name__
        if module in REAL_TIME:
            item.add_marker(pytest.mark.xdist_group("real-time"))
        elif module in SHARED_RUNS:
            item.add_marker(pytest.mark.xdist_group(module))


_yielded = False


def pytest_runtest_setup(item):
    global _yielded
    if not _yielded and "PYTEST_XDIST_WORKER" in os.environ and item.module.__name__ not in REAL_TIME:
        os.nice(YIELD)  # this worker and the processes it starts, from now on
        _yielded = True
