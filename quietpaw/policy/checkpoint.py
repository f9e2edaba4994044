"""Training checkpoints (paper Alg. 1 state): networks, optimizer, multipliers, RNG, config; written atomically."""

from __future__ import annotations

import io
import os
import pickle
import re
from pathlib import Path

import torch

from quietpaw.config import ConfigError, atomic_write_bytes

FORMAT = "quietpaw-checkpoint"
VERSION = 1
REQUIRED = ("format", "version", "iteration", "config", "method", "num_obs", "num_critic_obs",
            "num_actions", "obs_layout", "trainer")


class CheckpointError(ConfigError):
    """A checkpoint file is missing, truncated, corrupted or of another format."""


def save_checkpoint(path: str | os.PathLike, payload: dict) -> None:
    """Write `payload` (see REQUIRED keys) to `path` atomically (temp file, then rename)."""
    buffer = io.BytesIO()
    torch.save({"format": FORMAT, "version": VERSION, **payload}, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def load_checkpoint(path: str | os.PathLike) -> dict:
    """Read a checkpoint; CheckpointError naming the file if it is unreadable or incomplete."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:  # not a torch archive at all; torch's advice (weights_only=False) is unsafe
        raise CheckpointError(f"checkpoint {path} is corrupted or truncated and cannot be read: it is not a "
                              f"PyTorch checkpoint file") from None
    except Exception as exc:  # torch raises several types for truncated/corrupted archives
        reason = str(exc).split(". ")[0]  # the first sentence; the rest is torch's advice
        raise CheckpointError(f"checkpoint {path} is corrupted or truncated and cannot be read "
                              f"({type(exc).__name__}: {reason})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path} is not a QuietPaw training checkpoint")
    if data["version"] != VERSION:
        raise CheckpointError(f"checkpoint {path} has format version {data['version']}, expected {VERSION}")
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks {missing}")
    return data


def load_state(target, state: dict, path: str | os.PathLike) -> None:
    """`target.load_state_dict(state)`; CheckpointError naming the file when the checkpoint's tensors do not
    fit the networks of the method and sizes it records (a file edited, or mixed from two runs)."""
    try:
        target.load_state_dict(state)
    except (RuntimeError, ValueError, KeyError) as exc:
        text = str(exc)
        found = re.search(r"size mismatch for (\S+): copying a param with shape torch.Size\((\[.*?\])\) from "
                          r"checkpoint, the shape in current model is torch.Size\((\[.*?\])\)", text)
        detail = (f"{found[1]} is {found[2]}, the method's network needs {found[3]}" if found
                  else " ".join(text.split())[:160])
        raise CheckpointError(f"checkpoint {path} does not fit the method and network sizes it records "
                              f"({detail}); it was edited or mixed from two runs") from None
