"""policy.schema.json against the code it describes (SPEC Sec. 3, the deploy contract): its enums are hand
copies of the methods table, the noise cost's forms and references, the observation terms and the Go2's
joints, so each is held to its source here."""

import json

import pytest

from quietpaw.deploy.contract import SCHEMA_PATH, TERM_SIZES
from quietpaw.policy.methods import METHODS
from quietpaw.robots.go2 import JOINT_NAMES, NUM_FEET, NUM_JOINTS
from quietpaw.task import cost

SCHEMA = json.loads(SCHEMA_PATH.read_text())
PROPS = SCHEMA["properties"]


def test_methods_enum_is_the_methods_table_in_its_order():
    assert PROPS["method"]["enum"] == list(METHODS)


@pytest.mark.parametrize("field, source", [("form", "COST_FORMS"), ("reference", "REFERENCES")])
def test_noise_cost_enums_are_the_cost_modules(field, source):
    if not hasattr(cost, source):
        pytest.skip(f"quietpaw.task.cost has no {source}")
    assert PROPS["noise_cost"]["properties"][field]["enum"] == list(getattr(cost, source))


def test_observation_term_names_are_the_contracts():
    names = PROPS["observation"]["items"]["properties"]["name"]["enum"]
    assert sorted(names) == sorted({*TERM_SIZES, "command", "epsilon"})


def test_joint_names_and_joint_array_widths_are_the_go2s():
    """The schema's joints are the robot description's, in action order, and every per-joint array
    (named or not) is NUM_JOINTS wide, every per-foot one NUM_FEET."""
    joints = PROPS["joint_names"]
    assert joints["items"]["enum"] == list(JOINT_NAMES)
    per_joint = [joints, *SCHEMA["$defs"].values(), PROPS["kd"], PROPS["joint_limits"]]
    assert [(a["minItems"], a["maxItems"]) for a in per_joint] == [(NUM_JOINTS,) * 2] * len(per_joint)
    offsets = PROPS["gait"]["properties"]["foot_phase_offsets"]
    assert (offsets["minItems"], offsets["maxItems"]) == (NUM_FEET,) * 2


def test_every_fixed_width_array_of_the_schema_is_checked_here():
    """A new per-joint or per-foot array in the schema must be added to the test above: the fixed widths
    outside it are the [lower, upper] pairs and the epsilon range."""
    def widths(node, path=""):
        if isinstance(node, dict):
            if node.get("minItems") is not None and node.get("minItems") == node.get("maxItems"):
                yield path, node["minItems"]
            for key, value in node.items():
                yield from widths(value, f"{path}/{key}")
        elif isinstance(node, list):
            for i, value in enumerate(node):
                yield from widths(value, f"{path}[{i}]")
    checked = {"/$defs/joint_array", "/$defs/positive_joint_array", "/properties/joint_names", "/properties/kd",
               "/properties/joint_limits", "/properties/gait/properties/foot_phase_offsets"}
    pairs = {"/properties/joint_limits/items", "/properties/epsilon_range/oneOf[1]"}
    assert {path for path, _ in widths(SCHEMA)} == checked | pairs
    assert {n for path, n in widths(SCHEMA) if path in pairs} == {2}
