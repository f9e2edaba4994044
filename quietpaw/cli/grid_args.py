"""The evaluation grid's options (paper Sec. IV-B, C: epsilon x vx cells, episodes per cell), shared by
`quietpaw eval` and `quietpaw sweep paper`."""

from __future__ import annotations

import argparse

# rollout_grid.DEFAULT_EPSILONS and DEFAULT_SPEEDS as --help shows them (the parser imports no numerics)
DEFAULT_EPSILONS_TEXT = "0 0.1 0.2 0.3 0.4 0.6 0.8 1"
DEFAULT_SPEEDS_TEXT = "0.5 0.75 ... 2.25"


def add_grid_arguments(group: argparse._ActionsContainer, prefix: str = "", nargs: str = "*",
                       epsilons_also: str = "") -> None:
    """--epsilons and --speeds (the grid; `nargs` "*" leaves an empty list to the grid's own check), and
    --{prefix}episodes, --{prefix}duration and --{prefix}settle (each cell's episodes)."""
    group.add_argument("--epsilons", type=float, nargs=nargs, metavar="EPS",
                       help=f"constraint levels in [0, 1] for conditioned runs{epsilons_also} "
                            f"(default: {DEFAULT_EPSILONS_TEXT})")
    group.add_argument("--speeds", type=float, nargs=nargs, metavar="VX",
                       help=f"target forward speeds, m/s (default: {DEFAULT_SPEEDS_TEXT})")
    group.add_argument(f"--{prefix}episodes", type=int, default=4, metavar="K", help="episodes per cell (default: 4)")
    group.add_argument(f"--{prefix}duration", type=float, metavar="S",
                       help="episode length, s (default: the run's, 20 s)")
    group.add_argument(f"--{prefix}settle", type=float, default=2.0, metavar="S",
                       help="tracking error is averaged after this time into the episode, s (default: 2)")
