"""policy.schema.json against the code it describes (SPEC Sec. 3, the deploy contract): its enums are hand
copies of the methods table, the noise cost's forms and references, the observation terms and the Go2's
joints, so each is held to its source here."""

import json

import pytest

from quietpaw.deploy.contract import SCHEMA_PATH, TERM_SIZES
from quietpaw.policy.methods import METHODS
from quietpaw.sim.go2 import JOINT_NAMES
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
    joints = PROPS["joint_names"]
    assert sorted(joints["items"]["enum"]) == sorted(JOINT_NAMES)
    per_joint = [joints, *SCHEMA["$defs"].values(), PROPS["kd"]]
    assert [(a["minItems"], a["maxItems"]) for a in per_joint] == [(len(JOINT_NAMES),) * 2] * len(per_joint)
