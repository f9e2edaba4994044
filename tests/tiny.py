"""The small sizes of every test that trains (shared by the test modules): networks of a few units, a probe of
two epsilons at one speed in 1 s episodes, 8 environments on one thread, as `make_train_config` keywords and as
`quietpaw train` flags. Tests that assert something of the probe itself choose their own."""

import dataclasses
from pathlib import Path

from quietpaw.learn.runner import Runner
from quietpaw.policy.config import NetworkConfig, ProbeConfig, make_train_config

NET = NetworkConfig(actor_hidden=(32, 16), critic_hidden=(32, 16), epsilon_hidden=(16,), sf_dim=8)
PROBE = ProbeConfig(epsilons=(0.0, 1.0), speeds=(1.0,), duration_s=1.0, settle_s=0.4)
NUM_ENVS = 8


def train_kwargs(**fields) -> dict:
    """`make_train_config` keywords of a tiny run on one thread; `fields` on top (num_envs=4, checkpoint_interval=1)."""
    return {"num_envs": NUM_ENVS, "network": NET, "probe": PROBE, "torch_threads": 1, "physics_threads": 1, **fields}


# A one-iteration policy barely steps: its noise lies 10-20 dB under E_ref, below the cpu preset's span dL of
# 10 dB, where c_hat is 0 in every cell. Tiny runs whose tests read the cost measure it over the TrainConfig
# default span, 20 dB, where it is neither 0 nor 1.
TINY_DELTA_L_DB = 20.0


def train_tiny(root: Path, method: str, terrain: str = "flat", name: str | None = None, **fields) -> Path:
    """A real one-iteration run at the tiny sizes (4 envs) in ROOT/NAME (default METHOD-TERRAIN), its cost over
    a 20 dB span; `fields` as `make_train_config` keywords (e.g. epsilon, env)."""
    cfg = make_train_config(method, terrain, iterations=1, **train_kwargs(num_envs=4, **fields))
    cfg.env = dataclasses.replace(cfg.env, cost=dataclasses.replace(cfg.env.cost, delta_l_db=TINY_DELTA_L_DB))
    run_dir = root / (name or f"{method}-{terrain}")
    Runner.create(cfg, run_dir).learn(progress=False)
    return run_dir


def _flag(section: str, cfg, field: str) -> list[str]:
    value = getattr(cfg, field)
    return [f"--{section}.{field.replace('_', '-')}", *map(str, value if isinstance(value, tuple) else (value,))]


THREADS = ["--torch-threads", "1", "--physics-threads", "1"]
ONE_THREAD = [*THREADS, "--no-progress"]  # what a --resume takes too (it refuses any dotted override)
# the networks and the probe of train_kwargs() as dotted overrides (quietpaw train and quietpaw sweep)
OVERRIDES = [*(word for field in ("actor_hidden", "critic_hidden", "epsilon_hidden", "sf_dim")
               for word in _flag("network", NET, field)),
             *(word for field in ("epsilons", "speeds", "duration_s", "settle_s")
               for word in _flag("probe", PROBE, field))]
TRAIN_FLAGS = [*ONE_THREAD, "--num-envs", str(NUM_ENVS), *OVERRIDES]  # a new run of quietpaw train at these sizes
