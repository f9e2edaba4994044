"""Reliability (issue 13): divergence is always caught, NaN actions are counted, a run directory has one
writer and survives crashes, files keep the user's umask, and bad command-line input gets one clear line."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from quietpaw.task.config import EnvConfig
from quietpaw.task.env import Go2Env

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def env():
    e = Go2Env(EnvConfig().evaluation(), 3, seed=0, num_threads=1)
    e.reset()
    yield e
    e.close()


def test_a_blow_up_at_any_state_index_of_any_environment_is_caught(env):
    """A NaN at every qpos and qvel index, in environment index % 3 (so environment 0 and element 0
    too). Before the fix the engine read MuJoCo's `lastinfo` (the bad element's index) instead of the
    warning count: element 0 read 0, MuJoCo reset that simulation to the model's default pose and the
    episode went on with neither done nor diverged."""
    nq, nv = env.engine.model.nq, env.engine.model.nv
    injections = [("qpos", j) for j in range(nq)] + [("qvel", j) for j in range(nv)]
    missed = []
    for k, (field, j) in enumerate(injections):
        i = k % env.num_envs
        getattr(env.engine, f"_{field}")[i, j] = np.nan
        s = env.step(torch.zeros(env.num_envs, 12))
        expected = [e == i for e in range(env.num_envs)]
        if s.info["diverged"] != 1 or s.done.tolist() != expected or env.episode_steps[i] != 0:
            missed.append((field, j, i))
        assert torch.isfinite(s.obs).all() and torch.isfinite(s.reward).all() and torch.isfinite(s.cost).all()
    assert missed == []
    assert env.step(torch.zeros(env.num_envs, 12)).info["diverged"] == 0  # reset, nothing lingers


def test_nan_actions_are_zeroed_and_counted(env):
    """NaN and infinite actions are replaced by zero (not by +-clip for inf) and counted per environment in
    info["nan_actions"], like divergences; before, they were zeroed silently."""
    actions = torch.full((env.num_envs, 12), 0.5)
    actions[0, 3] = float("nan")
    actions[2, :] = float("inf")
    s = env.step(actions)
    assert s.info["nan_actions"] == 2 and s.info["diverged"] == 0
    assert env.actions[0, 3] == 0.0 and (env.actions[2] == 0.0).all()
    assert (np.delete(env.actions[0], 3) == 0.5).all() and (env.actions[1] == 0.5).all()
    assert torch.isfinite(s.obs).all()
    assert env.step(torch.zeros(env.num_envs, 12)).info["nan_actions"] == 0
