"""The training probe scores the knob (SPEC Sec. 9): on the shipped policy the knob is wide, the quiet end is
quieter, and a policy that does not walk at epsilon 0 fails a gate; on both friction cones."""

import dataclasses
import os

import pytest

from quietpaw.evaluation.probe import GATE_PENALTY, GATES, TRACKING_MISS_DB, probe
from quietpaw.policy.config import ProbeConfig
from quietpaw.policy.load import load_policy

SHIPPED = os.path.join(os.path.dirname(__file__), "..", "policies", "cncp-flat", "policy.pt")
CFG = ProbeConfig(epsilons=(0.0, 1.0), speeds=(1.0,), duration_s=6.0, settle_s=2.0)


@pytest.fixture(scope="module")
def shipped():
    policy = load_policy(SHIPPED)
    return policy, probe(policy, CFG, physics_threads=2)


@pytest.mark.slow
def test_the_shipped_policy_has_a_wide_monotone_knob_on_both_cones(shipped):
    _, p = shipped
    assert p["probe_knob_mjx_db"] > 5.0  # 8.7 dB(A) over 20 s episodes (benchmarks/knob.py)
    assert p["probe_knob_cone_db"] > 3.0  # the elliptic cone of scene.xml: 7.2 dB(A) on scene.xml itself
    assert p["probe_knob_db"] == pytest.approx(min(p["probe_knob_mjx_db"], p["probe_knob_cone_db"] + 2.0))
    assert all(p[g] == 1.0 for g in GATES)
    assert p["probe_score"] == pytest.approx(-p["probe_knob_db"])
    assert p["probe_quiet_db_a"] < 80.0  # the quiet end at 1 m/s: 75.9 dB(A) over 20 s


@pytest.mark.slow
def test_a_tighter_tracking_limit_fails_its_gate_and_costs_the_penalty(shipped):
    policy, p = shipped
    strict = dataclasses.replace(CFG, max_tracking_error=p["probe_worst_tracking_error"] / 2)
    q = probe(policy, strict, physics_threads=2)
    assert q["probe_gate_tracking"] == 0.0 and q["probe_gate_falls"] == 1.0
    miss = q["probe_worst_tracking_error"] - strict.max_tracking_error  # graded: how far the worst cell misses
    assert q["probe_score"] == pytest.approx(GATE_PENALTY + TRACKING_MISS_DB * miss - q["probe_knob_db"])
    assert q["probe_knob_db"] == pytest.approx(p["probe_knob_db"])  # the same rollouts, only the gate moved
