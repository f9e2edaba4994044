"""Training configuration (paper Sec. III-D, IV-A): PPO, PID Lagrangian, networks, curriculum, presets.

Every value has its unit and default documented here; a run saves its `TrainConfig`
as `config.json`, and `quietpaw.config.from_dict` reloads it exactly. Invalid values
raise `ConfigError` naming the field, the value and what was expected.
"""

from __future__ import annotations

import copy
import dataclasses
import re
from dataclasses import dataclass, field
from typing import Literal

from quietpaw.policy.methods import METHODS, get_method
from quietpaw.task.commands import CommandConfig
from quietpaw.task.config import EnvConfig
from quietpaw.task.cost import CostConfig
from quietpaw.task.curriculum import CurriculumConfig
from quietpaw.task.randomization import RandomizationConfig
from quietpaw.task.rewards import RewardConfig
from quietpaw.validate import (at_least, in_range, integer, is_number, one_of, positive, positive_int, require,
                               run_window)

PRESET_NAMES = ("cpu", "paper")
DEVICE = re.compile(r"cpu|cuda(:\d+)?")  # the learner devices TrainConfig.device accepts
CPU_HIDDEN = (256, 128, 64)  # MLP widths of the cpu preset: 1.65x the end-to-end samples/s of the paper's


def _only(flag: str) -> str:
    """'saferl only': the methods whose `flag` is set (for the messages of TrainConfig)."""
    return ", ".join(m.name for m in METHODS.values() if getattr(m, flag)) + " only"


@dataclass
class PPOConfig:
    """PPO hyperparameters; defaults are the reference values of SPEC §2."""

    num_steps: int = 24  # policy steps per environment per iteration (0.48 s of simulated time)
    num_epochs: int = 5  # passes over the rollout per iteration
    num_minibatches: int = 4  # minibatches per epoch
    clip: float = 0.2  # epsilon_clip of the clipped surrogate, eq. (10)
    gamma: float = 0.99  # discount per policy step (0.02 s)
    gae_lambda: float = 0.95  # GAE lambda
    entropy_coef: float = 0.01  # weight of the policy entropy bonus
    value_coef: float = 1.0  # weight of each critic's MSE loss, eq. (7)
    max_grad_norm: float = 1.0  # global gradient-norm clip
    learning_rate: float = 1e-3  # initial Adam step size
    schedule: Literal["adaptive", "fixed"] = "adaptive"  # adaptive: KL-driven learning rate
    desired_kl: float = 0.01  # KL target of the adaptive schedule (nats)
    # The KL target's schedule over the run (`quietpaw.learn.ppo_lagrangian.kl_target`): desired_kl until
    # the fraction kl_anneal[0] of the run, then geometric to desired_kl_end at kl_anneal[1]. Smaller
    # steps at the end let the knob settle instead of swinging between checkpoints. None: desired_kl throughout.
    desired_kl_end: float | None = None
    kl_anneal: tuple[float, float] = (0.7, 1.0)  # fractions of cfg.iterations where the target starts and ends falling
    min_learning_rate: float = 1e-5  # adaptive schedule floor
    max_learning_rate: float = 1e-2  # adaptive schedule ceiling
    init_action_std: float = 1.0  # initial std of the Gaussian policy (network-output units)
    normalize_observations: bool = True  # empirical running mean/std normalizer on obs
    # Per-step cost assumed forever after a fall (absorbing state; `storage.bootstrap`). Without it a
    # fall ends the cost stream, so a heavily constrained env would learn that falling is quiet; a
    # fall is in fact the loudest event. A falling step's cost gets gamma * fall_cost / (1 - gamma).
    fall_cost: float = 1.0

    def __post_init__(self) -> None:
        for name in ("num_steps", "num_epochs", "num_minibatches"):
            positive_int(f"ppo.{name}", getattr(self, name))
        in_range("ppo.clip", self.clip, 1e-6, 1.0)
        in_range("ppo.gamma", self.gamma, 0.0, 1.0)
        in_range("ppo.gae_lambda", self.gae_lambda, 0.0, 1.0)
        at_least("ppo.entropy_coef", self.entropy_coef, 0.0)
        at_least("ppo.fall_cost", self.fall_cost, 0.0)
        for name in ("value_coef", "max_grad_norm", "learning_rate", "desired_kl", "init_action_std",
                     "min_learning_rate", "max_learning_rate"):
            positive(f"ppo.{name}", getattr(self, name))
        if self.desired_kl_end is not None:
            positive("ppo.desired_kl_end", self.desired_kl_end)
        self.kl_anneal = tuple(self.kl_anneal)  # type: ignore[assignment]
        run_window("ppo.kl_anneal", self.kl_anneal)
        require(self.min_learning_rate <= self.learning_rate <= self.max_learning_rate,
                "ppo.learning_rate", self.learning_rate,
                f"a value in [min_learning_rate, max_learning_rate] = "
                f"[{self.min_learning_rate}, {self.max_learning_rate}]")


@dataclass
class LagrangeConfig:
    """PID Lagrange multiplier per environment (see `quietpaw.learn.lagrange` for why these values).

    The cost is the per-policy-step noise cost c_t in [0, 1]; J and epsilon are in the same
    unit (normalized cost, the mean of c_t). Multiplier updates happen once per iteration.
    """

    kp: float = 1.0  # proportional gain, on the EMA of (J - epsilon)
    ki: float = 0.05  # integral gain, per iteration
    kd: float = 0.5  # derivative gain, on the rise of J's EMA over d_delay iterations
    d_delay: int = 10  # iterations between the two J samples of the derivative term
    p_ema_alpha: float = 0.9  # EMA weight of the past for the P term's (J - epsilon)
    d_ema_alpha: float = 0.9  # EMA weight of the past for the D term's J
    cost_ema_alpha: float = 0.9  # EMA weight of the past for J across iterations (cost smoothing)
    lambda_init: float = 0.0  # initial multiplier (starts the integral term)
    lambda_max: float = 3.0  # multiplier cap (standardized advantages: the reward keeps 1/4); caps the integral
    # The cap's schedule over the run (`quietpaw.learn.lagrange.lambda_cap`): lambda_max_start until the
    # fraction cap_rise[0] of the run, then linear to lambda_max at cap_rise[1]. None: lambda_max throughout.
    # A low cap early lets the whole policy learn to walk before the quiet epsilons are held to their level.
    lambda_max_start: float | None = None
    cap_rise: tuple[float, float] = (0.25, 0.5)  # fractions of cfg.iterations where the cap starts and ends rising
    # Cost advantages in the constraint's own units: env i's A_c times d level / dJ at its smoothed J_i
    # (the chain rule through c_hat's dB level; 1/J_i for the acoustic cost), so a quiet slow gait's
    # constraint pushes as hard as a loud fast one's (`quietpaw.learn.ppo_lagrangian`, "Scales").
    level_gradient: bool = True

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "lambda_init"):
            at_least(f"lagrange.{name}", getattr(self, name), 0.0)
        positive_int("lagrange.d_delay", self.d_delay)
        for name in ("p_ema_alpha", "d_ema_alpha", "cost_ema_alpha"):
            in_range(f"lagrange.{name}", getattr(self, name), 0.0, 0.999999)
        positive("lagrange.lambda_max", self.lambda_max)
        if self.lambda_max_start is not None:
            positive("lagrange.lambda_max_start", self.lambda_max_start)
            require(self.lambda_max_start <= self.lambda_max, "lagrange.lambda_max_start", self.lambda_max_start,
                    f"at most lambda_max = {self.lambda_max} (the cap rises to it)")
        self.cap_rise = tuple(self.cap_rise)  # type: ignore[assignment]
        run_window("lagrange.cap_rise", self.cap_rise)
        cap0 = self.lambda_max if self.lambda_max_start is None else self.lambda_max_start
        require(self.lambda_init <= cap0, "lagrange.lambda_init", self.lambda_init,
                f"at most the starting cap = {cap0}")

    @staticmethod
    def upgrade(data: dict) -> dict:
        """Runs saved before `level_gradient` existed were trained on raw cost advantages."""
        return {"level_gradient": False, **data}


@dataclass
class NetworkConfig:
    """Actor and critic sizes (paper Sec. IV-A: [512, 256, 128] ELU, 64-d successor features)."""

    actor_hidden: tuple[int, ...] = (512, 256, 128)  # hidden layer widths of the actor MLP
    critic_hidden: tuple[int, ...] = (512, 256, 128)  # plain critics, and xi_f(s) of the SF critics
    activation: Literal["elu", "relu", "tanh"] = "elu"
    sf_dim: int = 64  # length of xi_f(s) and w_f(epsilon), eq. (6)
    epsilon_hidden: tuple[int, ...] = (64, 64)  # hidden widths of the w_f(epsilon) MLP

    def __post_init__(self) -> None:
        for name in ("actor_hidden", "critic_hidden", "epsilon_hidden"):
            sizes = getattr(self, name)
            require(len(sizes) > 0 and all(isinstance(s, int) and s > 0 for s in sizes),
                    f"network.{name}", sizes, "a non-empty list of positive integers")
        positive_int("network.sf_dim", self.sf_dim)


PROBE_MAX_S = 60.0  # longest probe episode (s): 10x the default, and still minutes per checkpoint on a CPU


@dataclass
class ProbeConfig:
    """The fixed evaluation that decides best.pt (`quietpaw.evaluation.probe`): one episode per
    (epsilon, vx) cell from fixed initial states, deterministic actions, no randomization.

    epsilons: constraint levels of conditioned methods.  speeds: forward-speed commands (m/s).
    duration_s: episode length (s).  settle_s: tracking is averaged after this time (s).
    seed: evaluation seed of the initial states, the same at every checkpoint.
    The knob's criteria (conditioned methods; `quietpaw.evaluation.probe`):
    knob_speed: the speed (m/s, one of `speeds`) the knob's width is read at, on both friction cones.
    cone_allowance_db: how much narrower (dB) the knob may be on the elliptic cone than on the
        training model before it, not the training model, sets the score (the acceptance targets:
        8 dB(A) on scene_mjx, 6 on scene.xml).
    max_tracking_error: the tracking limit (m/s) of every cell.
    monotone_tol_db: how far (dB(A)) a cell may be louder than one of a higher epsilon at its speed.
    """

    epsilons: tuple[float, ...] = (0.0, 0.5, 1.0)
    speeds: tuple[float, ...] = (0.5, 1.0, 1.5)
    duration_s: float = 10.0
    settle_s: float = 2.0
    seed: int = 7
    knob_speed: float = 1.0
    cone_allowance_db: float = 2.0
    max_tracking_error: float = 0.30
    monotone_tol_db: float = 0.5

    def __post_init__(self) -> None:
        require(len(self.epsilons) > 0 and all(0.0 <= e <= 1.0 for e in self.epsilons), "probe.epsilons",
                self.epsilons, "a non-empty list of constraint levels in [0, 1]")
        require(len(self.speeds) > 0 and all(is_number(v) and 0 < v <= 3 for v in self.speeds),
                "probe.speeds", self.speeds, "a non-empty list of speeds in (0, 3] m/s")
        positive("probe.duration_s", self.duration_s)
        require(self.duration_s <= PROBE_MAX_S, "probe.duration_s", self.duration_s,
                f"at most {PROBE_MAX_S:g} s (the probe runs at every checkpoint)")
        in_range("probe.settle_s", self.settle_s, 0.0, self.duration_s,
                 f"a time in [0, duration_s = {self.duration_s}) s", open_hi=True)
        integer("probe.seed", self.seed)
        require(self.knob_speed in self.speeds, "probe.knob_speed", self.knob_speed,
                f"one of probe.speeds {list(self.speeds)}")
        in_range("probe.cone_allowance_db", self.cone_allowance_db, 0.0, 40.0)
        positive("probe.max_tracking_error", self.max_tracking_error)
        in_range("probe.monotone_tol_db", self.monotone_tol_db, 0.0, 40.0)


@dataclass
class TrainConfig:
    """One training run. `epsilon` is for saferl only, `cost_weight` for morl only.

    The defaults are the `cpu` preset's sizes with the reference hyperparameters; build
    runs with `make_train_config`, which applies a preset (`cpu` or `paper`).
    """

    method: str = "cncp"  # a key of `policy.methods.METHODS`
    seed: int = 0
    num_envs: int = 1024  # parallel environments N
    iterations: int = 1500  # PPO iterations (each num_envs * ppo.num_steps samples)
    epsilon: float | None = None  # saferl's single constraint level, normalized cost in [0, 1]
    cost_weight: float | None = None  # morl's w in r - w * c (reward units per unit cost per step)
    preset: str = "cpu"  # the preset these values started from (recorded, see PRESET_NAMES)
    checkpoint_interval: int = 50  # iterations between checkpoints (last.pt, best.pt)
    torch_threads: int = 2  # torch intra-op threads (collection and update alternate with physics)
    physics_threads: int = 2  # threads stepping the simulation batch
    device: str = "cpu"  # torch device of the learner (networks, storage, update): "cpu", "cuda" or "cuda:K"
    init_from: str = ""  # checkpoint the run started from (fine-tuning, `Runner.create`); "" = from scratch
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    lagrange: LagrangeConfig = field(default_factory=LagrangeConfig)
    network: NetworkConfig = field(default_factory=lambda: NetworkConfig(actor_hidden=CPU_HIDDEN,
                                                                         critic_hidden=CPU_HIDDEN))
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    probe: ProbeConfig = field(default_factory=ProbeConfig)

    @staticmethod
    def upgrade(data: dict) -> dict:
        """A saved config in today's fields (`quietpaw.config.from_dict` calls it first): runs saved
        before `fall_cost` moved from the Lagrange settings to the PPO ones keep it under `lagrange`."""
        lagrange, ppo = data.get("lagrange"), data.get("ppo", {})
        if isinstance(lagrange, dict) and "fall_cost" in lagrange and isinstance(ppo, dict):
            data = {**data, "lagrange": {k: v for k, v in lagrange.items() if k != "fall_cost"},
                    "ppo": {"fall_cost": lagrange["fall_cost"], **ppo}}
        return data

    @property
    def terrain(self) -> str:
        """The terrain kind, held by the environment config ("flat" or "rough")."""
        return self.env.terrain

    def __post_init__(self) -> None:
        method = get_method(self.method)
        one_of("preset", self.preset, PRESET_NAMES)
        for name in ("num_envs", "iterations", "checkpoint_interval", "torch_threads", "physics_threads"):
            positive_int(name, getattr(self, name))
        integer("seed", self.seed)
        require(DEVICE.fullmatch(self.device) is not None, "device", self.device, "'cpu', 'cuda' or 'cuda:K'")
        if method.takes_epsilon:
            require(self.epsilon is not None, "epsilon", self.epsilon,
                    f"a constraint level in [0, 1] for method {self.method}")
            in_range("epsilon", self.epsilon, 0.0, 1.0)
        else:
            require(self.epsilon is None, "epsilon", self.epsilon,
                    f"no value: method {self.method} does not take a fixed epsilon ({_only('takes_epsilon')})")
        if method.takes_cost_weight:
            require(self.cost_weight is not None, "cost_weight", self.cost_weight,
                    f"a weight >= 0 for method {self.method}")
            at_least("cost_weight", self.cost_weight, 0.0)
        else:
            require(self.cost_weight is None, "cost_weight", self.cost_weight,
                    f"no value: method {self.method} does not take a cost weight ({_only('takes_cost_weight')})")
        require(self.num_envs * self.ppo.num_steps >= self.ppo.num_minibatches, "ppo.num_minibatches",
                self.ppo.num_minibatches, f"at most num_envs * num_steps = {self.num_envs * self.ppo.num_steps}")


# Changes from the TrainConfig defaults per preset. cpu: sized for 2 cores (timings in
# docs/training.md); paper: Sec. IV-A (4000 envs, 10k iterations, [512, 256, 128]).
# The cpu preset also softens the start of learning, which its ~30M samples cannot afford
# to spend in a flat landscape: with the reference initial action std 1.0 and
# sigma_neg 0.02, the action-noise penalties make r_pos * exp(r_neg / sigma_neg) about
# 1e-5 of its maximum, and a reference run learned nothing in 35 iterations (its
# adaptive learning rate fell to 2e-5). std 0.5 and sigma_neg 0.05 keep the same terms
# and scales (docs/training.md).
_PRESETS: dict[str, dict] = {
    "cpu": dict(iterations=1000,
                env=EnvConfig(rewards=RewardConfig(sigma_neg=0.05),
                              commands=CommandConfig(curriculum_epsilon=0.5),
                              cost=CostConfig(reference="achieved", e_ref=0.44, delta_l_db=10.0),
                              randomization=RandomizationConfig(elliptic_cone_share=0.5)),
                ppo=PPOConfig(init_action_std=0.5),
                lagrange=LagrangeConfig(lambda_max=10.0, lambda_max_start=6.0, cap_rise=(0.6, 0.8)),
                curriculum=CurriculumConfig(commanded_reference_until=0.6)),
    "paper": dict(num_envs=4000, iterations=10000, checkpoint_interval=500, network=NetworkConfig()),
}


def make_train_config(method: str, terrain: str = "flat", seed: int = 0, preset: str = "cpu",
                      **overrides) -> TrainConfig:
    """A `TrainConfig` from a preset, with `terrain` set in the env config and other fields
    (e.g. epsilon, cost_weight, num_envs, iterations) overridden by keyword."""
    one_of("preset", preset, _PRESETS)
    values = copy.deepcopy(_PRESETS[preset])
    values.update({k: v for k, v in overrides.items() if v is not None})
    env = values.pop("env", EnvConfig())
    return TrainConfig(method=method, seed=seed, preset=preset,
                       env=dataclasses.replace(env, terrain=terrain), **values)
