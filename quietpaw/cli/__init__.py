"""The `quietpaw` command line: a thin layer of subcommands over the library.

Each subcommand lives in its own module `quietpaw.cli.<name>` that defines
`register(subparsers)`; it adds its parser and sets `func(args) -> int`. Heavy imports
(torch, mujoco) happen inside `func`, so `quietpaw --help` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Callable

from quietpaw.errors import one_line

# Subcommand modules, in the order `quietpaw --help` lists them.
COMMANDS = ("train", "sweep", "eval", "report", "curves", "play", "demo", "export", "sim2sim", "deploy", "audio",
            "calibrate", "calibrate_surface", "bench")


class Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (the usage block is one `--help` away); subcommand parsers
    inherit it."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="quietpaw",
        description="Noise-conditioned Go2 locomotion: train, evaluate, export, deploy, measure.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"quietpaw.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand (`run`); a reader of stdout that goes away (`quietpaw train --help | head`)
    ends it quietly with the shell's SIGPIPE status, 141, instead of a traceback."""
    try:
        return run(argv)
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # the exit's own flush would fail again
        return 141


def run(argv: list[str] | None = None) -> int:
    """Run one subcommand. Bad input (ValueError, which ConfigError is) and file-system refusals (OSError:
    missing, read-only, a file where a folder belongs) print one line, `quietpaw CMD: error: ...`, and
    exit 2; anything else unexpected prints one line too, marked as such (QUIETPAW_DEBUG=1 re-raises it
    with its traceback)."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # only a command that takes config overrides (`overrides` in its defaults) gets them
        if not hasattr(args, "overrides"):
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
        args.overrides = extra
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt as exc:  # TrainingStopped says where the run stopped and exits 128 + its signal
        print(one_line(exc) if str(exc) else "interrupted", file=sys.stderr)
        return getattr(exc, "exit_code", 130)
    except BrokenPipeError:
        raise
    except (ValueError, OSError, MemoryError) as exc:
        print(f"quietpaw {args.command}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        if os.environ.get("QUIETPAW_DEBUG"):
            raise
        print(f"quietpaw {args.command}: unexpected error: {type(exc).__name__}: {one_line(exc)} (set "
              f"QUIETPAW_DEBUG=1 for the traceback)", file=sys.stderr)
        return 1


def run_script(script_main: Callable[[], int | None], name: str) -> None:
    """Exit with what a script's `script_main()` returns; bad input (ValueError, OSError) prints one
    line, `NAME: error: ...`, and exits 2, as the quietpaw commands do (the benchmarks use it)."""
    try:
        code = script_main()
    except (ValueError, OSError) as exc:
        print(f"{name}: error: {one_line(exc)}", file=sys.stderr)
        sys.exit(2)
    sys.exit(int(code or 0))


if __name__ == "__main__":
    sys.exit(main())
