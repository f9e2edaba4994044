"""The noise governor's options, shared by `quietpaw sim2sim` and `quietpaw deploy`."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from quietpaw.deploy.governor import GovernorConfig
    from quietpaw.deploy.level_model import LevelModel


def add_governor_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("noise governor (hold a dB(A) target by setting epsilon in closed loop)")
    g.add_argument("--db-target", type=float, metavar="DB",
                   help="keep the footstep level at the microphone at or under DB dB(A); epsilon is then the "
                        "governor's")
    g.add_argument("--db-window", type=float, default=1.0, metavar="S",
                   help="sliding window of the measured level, s (default: 1)")
    g.add_argument("--allow-slowdown", action="store_true",
                   help="with --db-target: lower the speed when even epsilon 0 is too loud")
    g.add_argument("--floor-calibration", metavar="FILE",
                   help="with --db-target: the floor's level model from quietpaw calibrate-surface (default: "
                        "the policy's design knob, no feed-forward: slower to settle)")
    g.add_argument("--plot", metavar="OUT.png", help="draw level, target, epsilon and speed over time (Fig. 5)")


def governor_options(args: argparse.Namespace) -> tuple[GovernorConfig | None, LevelModel | None]:
    """The governor's config and floor model from the options; (None, None) without --db-target."""
    from quietpaw.audio.level_source import check_window
    from quietpaw.config import check_output_file
    from quietpaw.deploy.governor import GovernorConfig
    from quietpaw.deploy.level_model import LevelModel

    check_window(args.db_window)
    if args.plot:
        check_output_file(args.plot, "--plot")
    if args.db_target is None:
        for option, given in (("--allow-slowdown", args.allow_slowdown),
                              ("--floor-calibration", args.floor_calibration is not None)):
            if given:
                raise ValueError(f"{option} needs --db-target")
        return None, None
    model = LevelModel.load(args.floor_calibration) if args.floor_calibration else None
    return GovernorConfig(args.db_target, allow_slowdown=args.allow_slowdown), model


def print_governor_events(events: list[tuple[float, str]]) -> None:
    for t, what in events:
        print(f"{t:8.2f} s  governor: {what}")
