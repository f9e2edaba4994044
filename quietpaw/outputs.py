"""The one output guard of every command (SPEC Sec. 6, "bad input"; docs/reliability.md, "One output guard"):
no output path lands on an input.

Each command names what it will write (`Output`: a file, or a directory and the names it writes into it),
what it reads (input files) and the policy, run or export directories it reads. Before any work,
`check_outputs` resolves every path with symlinks followed and refuses, in one line, an output file (or a
file a directory output gets) that is an input, a file of a directory read, or another output of the same
command, and a directory output that is itself a directory read. The writability checks of
`quietpaw.config` (`check_output_file`, `check_output_dir`) run on the same paths.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from quietpaw.config import ConfigError, check_output_dir, check_output_file

PathLike = str | os.PathLike


@dataclass(frozen=True)
class Output:
    """One output of a command: `option` (as the user typed it, e.g. "--csv"), `path`, and for a directory
    output the file names the command writes into it (`names`: what is checked; a file output has none)."""

    option: str
    path: PathLike | None
    directory: bool = False
    names: tuple[str, ...] = ()


def resolved(path: PathLike, what: str) -> Path:
    """`path` absolute, with every symlink followed (it need not exist); ConfigError for a symlink loop."""
    try:
        return Path(path).resolve()
    except (RuntimeError, OSError) as exc:  # Python 3.11 raises RuntimeError for a loop, 3.13 OSError
        raise ConfigError(f"{what} {path}: cannot be resolved ({' '.join(str(exc).split())}); expected a path "
                          f"that is not a symlink loop") from None


def check_outputs(outputs: Iterable[Output], inputs: Iterable[tuple[str, PathLike | None]] = (),
                  read_dirs: Iterable[tuple[str, PathLike | None]] = ()) -> None:
    """ConfigError naming the option if an output is not writable, or would land on an input (`inputs`:
    (what, path) pairs, e.g. ("RECORDING", "log.npz")), on a file inside a directory the command reads
    (`read_dirs`: (what, directory)), on such a directory itself, or on another output."""
    protected: dict[Path, str] = {}
    for what, path in inputs:
        if path is not None:
            protected.setdefault(resolved(path, what), f"the input {what} {path}")
    for what, directory in read_dirs:
        if directory is None or not Path(directory).is_dir():
            continue
        root = resolved(directory, what)
        protected.setdefault(root, f"the {what} {directory} this command reads")
        for file in root.rglob("*"):
            if file.is_file():
                protected.setdefault(file.resolve(), f"{file.relative_to(root)} of the {what} {directory} this "
                                                     f"command reads")
    written: dict[Path, str] = {}
    for out in outputs:
        if out.path is None:
            continue
        (check_output_dir if out.directory else check_output_file)(out.path, out.option)
        target = resolved(out.path, out.option)
        shown = f"{out.option} {out.path}" + ("" if Path(out.path).absolute() == target else f" (= {target})")
        # a directory output may be neither a directory read nor hold a file of one among the names it writes
        for path in (*(target / name for name in out.names), target) if out.directory else (target,):
            if path in protected:
                inside = f": its {path.name}" if path != target else ""
                raise ConfigError(f"{shown}{inside} is {protected[path]}; expected an output path apart from "
                                  f"every input")
            if path in written:
                raise ConfigError(f"{shown} is also where {written[path]} writes; expected a path of its own")
            written[path] = out.option
