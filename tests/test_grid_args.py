"""The evaluation grid's options, defined once (quietpaw.cli.grid_args) for `quietpaw eval` and `quietpaw sweep
paper`: both read the same values from the same flags, and --help states the grid's real defaults."""

import pytest

from quietpaw.cli import build_parser
from quietpaw.cli.grid_args import DEFAULT_EPSILONS_TEXT, DEFAULT_SPEEDS_TEXT
from quietpaw.evaluation.rollout_grid import DEFAULT_EPSILONS, DEFAULT_SPEEDS

GRID = ["--epsilons", "0", "0.5", "--speeds", "1.0", "1.5"]
CELL = {"episodes": "3", "duration": "4.5", "settle": "1.5"}


def test_eval_and_sweep_read_the_same_grid():
    parser = build_parser()
    ev = parser.parse_args(["eval", "RUN", "--out", "OUT", *GRID, *(f for k, v in CELL.items() for f in (f"--{k}", v))])
    sw = parser.parse_args(["sweep", "paper", *GRID, *(f for k, v in CELL.items() for f in (f"--eval-{k}", v))])
    for args, prefix in ((ev, ""), (sw, "eval_")):
        assert (args.epsilons, args.speeds) == ([0.0, 0.5], [1.0, 1.5])
        assert [getattr(args, prefix + k) for k in CELL] == [3, 4.5, 1.5]


def test_sweep_refuses_a_grid_flag_without_values(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["sweep", "paper", "--epsilons"])
    assert "--epsilons: expected at least one argument" in capsys.readouterr().err


def test_help_states_the_grids_defaults():
    assert DEFAULT_EPSILONS_TEXT == " ".join(f"{e:g}" for e in DEFAULT_EPSILONS)
    first, second, *_, last = (f"{v:g}" for v in DEFAULT_SPEEDS)
    assert DEFAULT_SPEEDS_TEXT == f"{first} {second} ... {last}"
    assert all(b - a == pytest.approx(DEFAULT_SPEEDS[1] - DEFAULT_SPEEDS[0])
               for a, b in zip(DEFAULT_SPEEDS, DEFAULT_SPEEDS[1:]))  # "..." is an even step
