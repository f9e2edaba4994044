"""Shared set-up for every test module: headless rendering chosen before mujoco is imported; one torch thread."""

from quietpaw.demo.gl import prefer_headless

prefer_headless()  # MUJOCO_GL is read once, at mujoco's first import

import torch  # noqa: E402

torch.set_num_threads(1)
