"""Every nested field of the training config as a dotted command-line flag, parsed by tyro.

`quietpaw train` takes the top-level fields of `TrainConfig` as its own flags (`--method`,
`--seed`, `--num-envs`, `--checkpoint-every` ...); the sections below them (`env`, `ppo`,
`lagrange`, `network`, `curriculum`, `probe`, and inside `env` the simulation, terrain,
commands, observations, rewards, cost and randomization) are open here, e.g.
`--ppo.learning-rate 3e-4`, `--env.cost.delta-l-db 12`, `--network.actor-hidden 128 64`,
`--env.randomization.no-enabled`. The flag of a field is its dotted path with `-` for `_`;
a boolean is a pair of flags (`--x.y` / `--x.no-y`); a tuple takes its values one after the
other. Overrides are applied on top of a complete config (a preset's, or a saved one), whose
values `--help` shows as the defaults. A wrong name or value is one `ConfigError` line naming
the flag (and, for a name, the closest valid one).
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from collections.abc import Iterable, Sequence

from quietpaw.config import ConfigError
from quietpaw.policy.config import TrainConfig

PROG = "quietpaw train"


_TYPES = typing.get_type_hints(TrainConfig)
SECTIONS = tuple(f.name for f in dataclasses.fields(TrainConfig) if dataclasses.is_dataclass(_TYPES[f.name]))
# What tyro parses: the nested sections of TrainConfig (its top-level fields are the command's own flags).
Sections = dataclasses.make_dataclass("Sections", [(name, _TYPES[name]) for name in SECTIONS])
Sections.__doc__ = ("The sections of the training config (defaults: the preset's, or the --config file's, with the "
                    "flags above applied).")


def _flags_of(cls: type, prefix: str) -> Iterable[str]:
    for f in dataclasses.fields(cls):
        tp, name = typing.get_type_hints(cls)[f.name], f.name.replace("_", "-")
        if dataclasses.is_dataclass(tp):
            yield from _flags_of(tp, f"{prefix}{name}.")
        elif tp is bool:
            yield from (f"--{prefix}{name}", f"--{prefix}no-{name}")
        else:
            yield f"--{prefix}{name}"


FLAGS = tuple(_flags_of(Sections, ""))  # every override flag tyro accepts


def check_names(argv: Sequence[str], other_flags: Iterable[str] = ()) -> None:
    """ConfigError naming the first token of `argv` that is neither an override flag nor a value, with the
    closest of FLAGS and `other_flags` (the command's own flags)."""
    for token in argv:
        name = token.split("=", 1)[0]
        if name.startswith("--") and name not in FLAGS:
            closest = difflib.get_close_matches(name, [*FLAGS, *other_flags], n=1, cutoff=0.5)
            hint = f"; did you mean {closest[0]}?" if closest else ""
            raise ConfigError(f"unknown option {name}{hint} ({PROG} --help lists every config field)")


def apply_overrides(cfg: TrainConfig, argv: Sequence[str], other_flags: Iterable[str] = ()) -> TrainConfig:
    """`cfg` with the dotted flags in `argv` applied (and validated, `TrainConfig.__post_init__` included)."""
    if not argv:
        return cfg
    check_names(argv, other_flags)
    parsed = _parse(cfg, list(argv), help_only=False)
    return dataclasses.replace(cfg, **{name: getattr(parsed, name) for name in SECTIONS})


def print_help(cfg: TrainConfig) -> None:
    """Print the override flags with their types and `cfg`'s values as defaults (tyro exits afterwards)."""
    _parse(cfg, ["--help"], help_only=True)


def _parse(cfg: TrainConfig, argv: list[str], help_only: bool):
    import tyro
    from tyro import _errors  # the parse-error hook, private: tyro's version is pinned in pyproject.toml

    default = Sections(**{name: getattr(cfg, name) for name in SECTIONS})
    try:
        with _errors.on_parse_error(_raise_config_error):
            return tyro.cli(Sections, default=default, args=argv, prog=PROG, console_outputs=help_only,
                            add_help=help_only)
    except SystemExit as exc:
        if help_only:
            raise
        raise ConfigError(f"config overrides {' '.join(argv)}: not understood (see {PROG} --help)") from exc


def _flag(argument) -> str:
    return "/".join(argument.lowered.name_or_flags)


def _expected(argument) -> str:
    return f"expected {argument.lowered.metavar}" if argument.lowered.metavar else "expected a value"


def _raise_config_error(event) -> None:
    """tyro's parse error as one ConfigError line (events this does not know fall through to `_parse`)."""
    from tyro import _errors

    if isinstance(event, _errors.InstantiationFailure):
        if event.argument is None:  # a section's own check (`__post_init__`): its message names the field
            raise ConfigError(event.message)
        raise ConfigError(f"{_flag(event.argument)}: {event.message}; {_expected(event.argument)}")
    if isinstance(event, _errors.InvalidChoice):
        raise ConfigError(f"{_flag(event.argument)} {event.value!r}: expected one of {list(event.choices)}")
    if isinstance(event, _errors.BadValue):
        raise ConfigError(f"{_flag(event.argument)}: {_expected(event.argument)}")
    if isinstance(event, _errors.UnrecognizedArgs):
        raise ConfigError(f"unexpected value(s) {' '.join(event.tokens)} (a boolean field is a pair of flags, "
                          f"--x.y / --x.no-y; see {PROG} --help)")
