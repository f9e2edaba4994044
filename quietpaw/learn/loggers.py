"""Where a training run's scalars, config and clips go: TensorBoard (default), Weights & Biases, or nowhere.

Every logger takes the same calls from the runner: `config` once at the start, `scalars` once per
iteration (`train/...`, `episode/...`) and per checkpoint (`probe/...`), `clip` for each clip of
`--video-every`. W&B is an optional extra (`pip install 'quietpaw[wandb]'`), imported only when
asked for; it logs offline (files under RUN/wandb, `wandb sync` uploads them) unless the user set
WANDB_MODE, or configured a server (WANDB_API_KEY, or a `wandb login` entry in ~/.netrc).
"""

from __future__ import annotations

import importlib.util
import io
import json
import netrc
import os
from collections.abc import Mapping
from pathlib import Path
from urllib.parse import urlparse

from quietpaw.config import ConfigError

LOGGERS = ("tensorboard", "wandb", "none")
TENSORBOARD_DIR, WANDB_DIR = "tensorboard", "wandb"  # inside the run directory
WANDB_SERVER = "https://api.wandb.ai"  # W&B's default server, WANDB_BASE_URL replaces it


class Logger:
    """`--logger none`: writes nothing (the run directory still has metrics.csv). The base of the others."""

    def config(self, config: dict, step: int) -> None:
        """The run's TrainConfig as a dict, logged when the run (re)starts at iteration `step`."""

    def scalars(self, values: Mapping[str, float], step: int) -> None:
        """Named scalars of iteration `step`."""

    def clip(self, tag: str, path: Path, gif: bytes, step: int) -> None:
        """A clip of iteration `step`: its MP4/GIF file `path`, and a small animated GIF of it."""

    def close(self) -> None:
        """Flush and release."""


class TensorBoardLogger(Logger):
    """Event files in RUN/tensorboard; a resumed run purges the events after its checkpoint (`purge_step`)."""

    def __init__(self, run_dir: Path, purge_step: int | None) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(str(run_dir / TENSORBOARD_DIR), purge_step=purge_step)

    def config(self, config: dict, step: int) -> None:
        self.writer.add_text("config", f"```json\n{json.dumps(config, indent=2)}\n```", step)

    def scalars(self, values: Mapping[str, float], step: int) -> None:
        for tag, value in values.items():
            self.writer.add_scalar(tag, value, step)

    def clip(self, tag: str, path: Path, gif: bytes, step: int) -> None:
        # What SummaryWriter.add_video writes (an animated GIF as an image summary, shown animated in the
        # IMAGES tab), encoded here with Pillow, so moviepy, which add_video needs, is not required.
        from PIL import Image
        from tensorboard.compat.proto.summary_pb2 import Summary

        width, height = Image.open(io.BytesIO(gif)).size
        image = Summary.Image(height=height, width=width, colorspace=3, encoded_image_string=gif)
        self.writer._get_file_writer().add_summary(Summary(value=[Summary.Value(tag=tag, image=image)]), step)
        self.writer.add_text(f"{tag}/file", str(path), step)

    def close(self) -> None:
        self.writer.close()


def wandb_mode(environ: Mapping[str, str] = os.environ, netrc_path: str | None = None) -> str:
    """WANDB_MODE when set; otherwise 'online' if a server is configured (WANDB_API_KEY, or a ~/.netrc
    entry for WANDB_BASE_URL's host, as `wandb login` writes it), else 'offline'."""
    if environ.get("WANDB_MODE"):
        return environ["WANDB_MODE"]
    if environ.get("WANDB_API_KEY"):
        return "online"
    host = urlparse(environ.get("WANDB_BASE_URL") or WANDB_SERVER).hostname or ""
    try:
        known = netrc.netrc(netrc_path).authenticators(host) is not None
    except (OSError, netrc.NetrcParseError):  # no ~/.netrc, or one netrc cannot read
        known = False
    return "online" if known else "offline"


def check_logger(kind: str) -> None:
    """ConfigError (one line) for an unknown kind, or wandb asked for and not installed; imports nothing."""
    if kind not in LOGGERS:
        raise ConfigError(f"logger = {kind!r}: expected one of {list(LOGGERS)}")
    if kind == "wandb" and importlib.util.find_spec("wandb") is None:
        raise ConfigError("--logger wandb: the wandb package is not installed; pip install 'quietpaw[wandb]', "
                          "or use --logger tensorboard")


class WandbLogger(Logger):
    """A W&B run named after the run directory, its files in RUN/wandb (WANDB_DIR); the x axis is the iteration."""

    def __init__(self, run_dir: Path, project: str) -> None:
        check_logger("wandb")
        import wandb

        self.wandb = wandb
        self.run = wandb.init(project=project, name=run_dir.name, dir=str(run_dir), mode=wandb_mode())
        self.run.define_metric("iteration")
        self.run.define_metric("*", step_metric="iteration")

    def config(self, config: dict, step: int) -> None:
        self.run.config.update(config, allow_val_change=True)

    def scalars(self, values: Mapping[str, float], step: int) -> None:
        self.run.log({**values, "iteration": step})

    def clip(self, tag: str, path: Path, gif: bytes, step: int) -> None:
        self.run.log({tag: self.wandb.Video(str(path)), "iteration": step})

    def close(self) -> None:
        self.run.finish()


def make_logger(kind: str, run_dir: Path, purge_step: int | None = None) -> Logger:
    """The logger `kind` (LOGGERS) of a run in `run_dir`; `purge_step`: the iteration a resumed run
    restarts after (TensorBoard drops its later events)."""
    check_logger(kind)
    if kind == "tensorboard":
        return TensorBoardLogger(run_dir, purge_step)
    if kind == "wandb":
        return WandbLogger(run_dir, os.environ.get("WANDB_PROJECT", "quietpaw"))
    return Logger()
