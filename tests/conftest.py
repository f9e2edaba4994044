"""Shared fixtures: the Go2 model must be reachable (MENAGERIE_ROOT offline)."""

import os

import pytest
import torch

torch.set_num_threads(1)


def pytest_collection_modifyitems(config, items):
    # Nothing to skip: the model is required. Fail early with a clear message instead.
    if not os.environ.get("MENAGERIE_ROOT"):
        import mujoco_menagerie  # noqa: F401  (online machines download the model)
