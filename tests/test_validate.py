"""The range checks of the config dataclasses (`quietpaw.validate`): what each takes and refuses, and its
one-line message naming the value and what was expected."""

import dataclasses
import importlib
import math

import numpy as np
import pytest

from quietpaw.config import ConfigError
from quietpaw.validate import at_least, finite, in_range, integer, one_of, positive, positive_int, require

NOT_NUMBERS = [math.nan, math.inf, -math.inf, True, False, "1", None]


def refused(check, *args, **kwargs) -> str:
    with pytest.raises(ConfigError) as info:
        check(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize("value", NOT_NUMBERS)
@pytest.mark.parametrize("check", [
    lambda v: finite("x", v), lambda v: positive("x", v), lambda v: at_least("x", v, -math.inf),
    lambda v: in_range("x", v, -math.inf, math.inf), lambda v: in_range("x", v, 0, 1),
])
def test_number_checks_refuse_nan_inf_bool_and_non_numbers(check, value):
    assert refused(check, value).startswith(f"x = {value!r}: expected ")


@pytest.mark.parametrize("value", [True, False, 1.0, 2.5, math.nan, "3", None])
def test_integer_checks_refuse_bools_floats_and_non_numbers(value):
    assert refused(integer, "n", value).startswith(f"n = {value!r}: expected an integer")
    assert refused(positive_int, "n", value) == f"n = {value!r}: expected a positive integer"


def test_in_range_bounds_are_inclusive_unless_open():
    for value in (0, 0.5, 1):
        in_range("e", value, 0, 1)
    assert refused(in_range, "e", 1.5, 0, 1) == "e = 1.5: expected a number in [0, 1]"
    assert refused(in_range, "e", -1e-9, 0, 1) == "e = -1e-09: expected a number in [0, 1]"
    assert refused(in_range, "t", 0.0, 0, 600, open_lo=True) == "t = 0.0: expected a number in (0, 600]"
    in_range("t", 600, 0, 600, open_lo=True)
    assert refused(in_range, "a", math.pi / 2, 0, math.pi / 2, open_lo=True, open_hi=True) \
        == f"a = {math.pi / 2!r}: expected a number in (0, 1.5708)"
    in_range("a", 1.5, 0, math.pi / 2, open_lo=True, open_hi=True)


def test_an_infinite_bound_is_written_as_one_side_and_takes_every_finite_number():
    at_least("k", 0.0, 0.0)
    at_least("k", 1e300, 0.0)
    assert refused(at_least, "k", -1.0, 0.0) == "k = -1.0: expected a number >= 0"
    assert refused(in_range, "k", 2.0, -math.inf, 1.0) == "k = 2.0: expected a number <= 1"
    positive("p", 1e-300)
    assert refused(positive, "p", 0.0) == "p = 0.0: expected a positive number"


def test_integer_bounds_are_inclusive():
    integer("seed", 0)
    integer("d", 231, 0, 231)
    assert refused(integer, "seed", -1) == "seed = -1: expected an integer >= 0"
    assert refused(integer, "d", 232, 0, 231) == "d = 232: expected an integer in [0, 231]"
    positive_int("n", 1)
    assert refused(positive_int, "n", 0) == "n = 0: expected a positive integer"


def test_numpy_numbers_are_numbers_and_written_as_python_numbers():
    positive("p", np.float32(0.5))
    in_range("e", np.float64(1.0), 0, 1)
    assert refused(in_range, "e", np.float64(1.5), 0, 1) == "e = 1.5: expected a number in [0, 1]"
    assert refused(positive, "p", np.float64(math.nan)) == "p = nan: expected a positive number"


def test_the_caller_says_what_was_expected():
    assert refused(in_range, "init_height", 0.1, 0.25, 0.5, "a trunk height in [0.25, 0.5] m") \
        == "init_height = 0.1: expected a trunk height in [0.25, 0.5] m"
    assert refused(require, False, "preset", "gpu", "a preset") == "preset = 'gpu': expected a preset"
    require(True, "preset", "gpu", "never shown")


def test_one_of_names_the_choices():
    one_of("cone", "elliptic", ("pyramidal", "elliptic"))
    assert refused(one_of, "cone", "round", ("pyramidal", "elliptic")) \
        == "cone = 'round': expected one of ['pyramidal', 'elliptic']"


def test_a_unit_follows_the_value():
    assert refused(in_range, "init_height", -1.0, 0.25, 0.5, "a trunk height in [0.25, 0.5] m", unit="m") \
        == "init_height = -1.0 m: expected a trunk height in [0.25, 0.5] m"
    assert refused(positive, "physics_dt", 0.0, "a physics step > 0 s", unit="s") \
        == "physics_dt = 0.0 s: expected a physics step > 0 s"


SURFACE = "quietpaw.audio.synth:Surface"
# (config class, the values it needs, one bad value, the field its message names); one case per class.
BAD_VALUES = [
    ("quietpaw.policy.config:PPOConfig", {}, {"clip": 0.0}, "ppo.clip"),
    ("quietpaw.policy.config:LagrangeConfig", {}, {"d_delay": True}, "lagrange.d_delay"),
    ("quietpaw.policy.config:NetworkConfig", {}, {"sf_dim": 0}, "network.sf_dim"),
    ("quietpaw.policy.config:ProbeConfig", {}, {"settle_s": 10.0}, "probe.settle_s"),
    ("quietpaw.policy.config:TrainConfig", {}, {"seed": -1}, "seed"),
    ("quietpaw.sim.go2:SimConfig", {}, {"timestep_s": 0.0}, "sim.timestep_s"),
    ("quietpaw.sim.terrain:TerrainConfig", {}, {"amplitude_m": math.nan}, "terrain.amplitude_m"),
    ("quietpaw.task.cost:CostConfig", {}, {"e_ref": math.inf}, "cost.e_ref"),
    ("quietpaw.task.config:EnvConfig", {}, {"init_height": 0.1}, "init_height"),
    ("quietpaw.task.curriculum:CurriculumConfig", {}, {"width_fraction": 0.0}, "curriculum.width_fraction"),
    ("quietpaw.task.commands:CommandConfig", {}, {"vx": (1.0, -1.0)}, "commands.vx"),
    ("quietpaw.task.observations:ObservationConfig", {}, {"joint_vel": -0.1}, "observation.joint_vel"),
    ("quietpaw.task.randomization:RandomizationConfig", {}, {"elliptic_cone_share": math.nan},
     "randomization.elliptic_cone_share"),
    ("quietpaw.deploy.safety:SafetyConfig", {}, {"max_tilt": math.pi / 2}, "safety.max_tilt"),
    ("quietpaw.deploy.sim2sim:Sim2SimConfig", {}, {"physics_dt": 0.0}, "physics_dt"),
    ("quietpaw.deploy.go2_bridge:BridgeConfig", {}, {"domain_id": 232}, "domain_id"),
    ("quietpaw.deploy.sim_robot:SimRobotConfig", {}, {"lose_answers": -1}, "lose_answers"),
    ("quietpaw.deploy.governor:GovernorConfig", {"target_db": 60.0}, {"ki": 0.0}, "GovernorConfig.ki"),
    ("quietpaw.deploy.surface_sweep:SweepConfig", {}, {"measure_s": 0.5}, "measure_s"),
    ("quietpaw.evaluation.rollout_grid:GridConfig", {}, {"episodes": 0}, "episodes"),
    ("quietpaw.audio.live_mic:LiveMicConfig", {}, {"warmup_s": -1.0}, "LiveMicConfig.warmup_s"),
    ("quietpaw.audio.spl:SplConfig", {}, {"min_margin_db": -1.0}, "min_margin_db"),
    (SURFACE, {}, {"radiation_efficiency": 1.5}, "Surface.radiation_efficiency"),
    ("quietpaw.audio.synth:MicConfig", {}, {"peak_full_scale": 1.0}, "MicConfig.peak_full_scale"),
    ("quietpaw.demo.clip:ClipConfig", {}, {"frame_every": 1.5}, "clip frame_every"),
    ("quietpaw.demo.render:RenderConfig", {}, {"width": 63}, "render width"),
    ("quietpaw.demo.runner:DemoConfig", {}, {"physics_threads": 0}, "physics_threads"),
    ("quietpaw.demo.web:WebConfig", {"host": "127.0.0.1", "port": 8080}, {"plot_s": math.inf}, "WebConfig.plot_s"),
    ("quietpaw.learn.videos:VideoConfig", {"every": 1}, {"every": 0}, "video_every"),
]


@pytest.mark.parametrize("target, needs, bad, name", BAD_VALUES, ids=[case[0].split(":")[1] for case in BAD_VALUES])
def test_a_bad_value_of_each_config_is_one_line_naming_the_field(target, needs, bad, name):
    module, cls_name = target.split(":")
    cls = getattr(importlib.import_module(module), cls_name)
    if target == SURFACE:
        needs = dataclasses.asdict(importlib.import_module(module).get_surface("hard"))
    cls(**needs)  # the values it needs are good on their own
    with pytest.raises(ConfigError) as info:
        cls(**{**needs, **bad})
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{name} = ") and ": expected " in message, message
