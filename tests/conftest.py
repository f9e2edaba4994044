"""Shared set-up for every test module: headless rendering chosen before mujoco is imported; one torch thread."""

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
    from quietpaw.policy.config import NetworkConfig, make_train_config
    from quietpaw.policy.load import load_policy
    from quietpaw.learn.runner import Runner

    root = tmp_path_factory.mktemp("s2s")
    net = NetworkConfig(actor_hidden=(32, 16), critic_hidden=(32, 16), epsilon_hidden=(16,), sf_dim=8)
    cfg = make_train_config("cncp", iterations=1, num_envs=8, network=net, torch_threads=1, physics_threads=1)
    Runner.create(cfg, root / "run").learn(progress=False)
    policy = load_policy(root / "run" / "last.pt")
    with torch.no_grad():
        policy.actor.mean_net[-1].weight.zero_()
        policy.actor.mean_net[-1].bias.zero_()
    export_policy(policy, root / "export")
    return root / "export"
