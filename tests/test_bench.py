"""`quietpaw bench env` prints the documented JSON contract."""

import json

import pytest

from quietpaw.cli import main


@pytest.mark.slow
def test_bench_env_json_contract(capsys):
    assert main(["bench", "env", "--num-envs", "8", "--steps", "10", "--threads", "1", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["num_envs"] == 8 and r["steps"] == 10 and r["threads"] == 1
    assert r["env_steps_per_s"] > 0 and r["raw_steps_per_s"] > 0
    assert abs(r["ratio"] - r["env_steps_per_s"] / r["raw_steps_per_s"]) < 1e-9
    # the full task step cannot be faster than the bare physics it contains, beyond timing noise
    assert r["ratio"] < 1.5


def test_bench_env_rejects_bad_sizes(capsys):
    assert main(["bench", "env", "--num-envs", "-4", "--steps", "10", "--json"]) == 2
    assert "-4" in capsys.readouterr().err
