"""The small sizes of every test that trains (shared by the test modules): networks of a few units, a probe of
two epsilons at one speed in 1 s episodes, 8 environments on one thread, as `make_train_config` keywords and as
`quietpaw train` flags. Tests that assert something of the probe itself choose their own."""

from quietpaw.policy.config import NetworkConfig, ProbeConfig

NET = NetworkConfig(actor_hidden=(32, 16), critic_hidden=(32, 16), epsilon_hidden=(16,), sf_dim=8)
PROBE = ProbeConfig(epsilons=(0.0, 1.0), speeds=(1.0,), duration_s=1.0, settle_s=0.4)
NUM_ENVS = 8


def train_kwargs(**fields) -> dict:
    """`make_train_config` keywords of a tiny run on one thread; `fields` on top (num_envs=4, checkpoint_interval=1)."""
    return {"num_envs": NUM_ENVS, "network": NET, "probe": PROBE, "torch_threads": 1, "physics_threads": 1, **fields}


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
