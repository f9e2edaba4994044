"""The `quietpaw` command line: a thin layer of subcommands over the library.

Each subcommand lives in its own module `quietpaw.cli.<name>` that defines
`register(subparsers)`; it adds its parser and sets `func(args) -> int`. Heavy imports
(torch, mujoco) happen inside `func`, so `quietpaw --help` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Subcommand modules, in the order `quietpaw --help` lists them.
COMMANDS = ("train", "eval", "report", "curves", "play", "demo", "export", "sim2sim", "deploy", "audio", "bench")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="quietpaw",
        description="Noise-conditioned Go2 locomotion: train, evaluate, export, deploy, measure.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"quietpaw.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError, FileExistsError) as exc:
        print(f"quietpaw {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
