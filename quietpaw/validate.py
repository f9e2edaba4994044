"""The range checks of every config dataclass (SPEC Sec. 6, "bad input"): one line naming the value and
what was expected.

Each check raises `ConfigError("{name} = {value!r}: expected {what}")` when `value` fails it (with
`unit`: "{name} = {value!r} {unit}: ..."); `what` defaults to a description of the check and a caller
may pass a more telling one (the reason of a bound). Numbers are real numbers and never booleans, NaN
and infinity fail every number check (an unbounded side is open: `in_range(name, x, 0, math.inf)` takes
every finite x >= 0), and integers are `int`s, never booleans or floats.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable

from quietpaw.config import ConfigError


def shown(value: object) -> str:
    """`value` as the messages write it: its repr, with a numpy scalar as the Python number it holds."""
    item = getattr(value, "item", None)
    if isinstance(value, numbers.Number) and callable(item):
        value = item()
    return repr(value)


def require(ok: bool, name: str, value: object, expected: str, *, unit: str = "") -> None:
    """ConfigError `{name} = {value!r} {unit}: expected {expected}` unless `ok`."""
    if not ok:
        raise ConfigError(f"{name} = {shown(value)}{' ' + unit if unit else ''}: expected {expected}")


def is_number(value: object) -> bool:
    """Whether `value` is a finite real number (not a boolean, NaN or infinity)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


def is_int(value: object) -> bool:
    """Whether `value` is an integer (an `int`, not a boolean or a float)."""
    return isinstance(value, int) and not isinstance(value, bool)


def interval(lo: float, hi: float, open_lo: bool = False, open_hi: bool = False) -> str:
    """'[0, 1]', '(0, 600]', '>= 0' (an infinite `hi`), '<= 1' (an infinite `lo`): how a message writes a range."""
    if math.isinf(hi) and math.isinf(lo):
        return "any value"
    if math.isinf(hi):
        return f"{'>' if open_lo else '>='} {lo:g}"
    if math.isinf(lo):
        return f"{'<' if open_hi else '<='} {hi:g}"
    return f"{'(' if open_lo else '['}{lo:g}, {hi:g}{')' if open_hi else ']'}"


def finite(name: str, value: object, what: str = "a finite number", *, unit: str = "") -> None:
    """A finite real number."""
    require(is_number(value), name, value, what, unit=unit)


def in_range(name: str, value: object, lo: float, hi: float, what: str | None = None, *,
             open_lo: bool = False, open_hi: bool = False, unit: str = "") -> None:
    """A finite number in [lo, hi]; `open_lo` / `open_hi` leave that bound out."""
    ok = is_number(value) and (lo < value if open_lo else lo <= value) and (  # type: ignore[operator]
        value < hi if open_hi else value <= hi)  # type: ignore[operator]
    require(ok, name, value, what or f"a number {'in ' if not math.isinf(lo + hi) else ''}"
                                      f"{interval(lo, hi, open_lo, open_hi)}", unit=unit)


def positive(name: str, value: object, what: str = "a positive number", *, unit: str = "") -> None:
    """A finite number > 0."""
    in_range(name, value, 0.0, math.inf, what, open_lo=True, unit=unit)


def at_least(name: str, value: object, lo: float, what: str | None = None, *, unit: str = "") -> None:
    """A finite number >= lo."""
    in_range(name, value, lo, math.inf, what, unit=unit)


def integer(name: str, value: object, lo: int = 0, hi: float = math.inf, what: str | None = None) -> None:
    """An integer in [lo, hi] (default: >= 0)."""
    ok = is_int(value) and lo <= value <= hi  # type: ignore[operator]
    require(ok, name, value, what or f"an integer {'in ' if not math.isinf(hi) else ''}{interval(lo, hi)}")


def positive_int(name: str, value: object, what: str = "a positive integer") -> None:
    """An integer >= 1."""
    integer(name, value, 1, math.inf, what)


def one_of(name: str, value: object, choices: Iterable[object], what: str | None = None) -> None:
    """One of `choices`."""
    options = list(choices)
    require(value in options, name, value, what or f"one of {options}")


def low_high(name: str, value: object, what: str | None = None) -> None:
    """A range (low, high) of two finite numbers with low <= high."""
    ok = (isinstance(value, (tuple, list)) and len(value) == 2 and all(is_number(v) for v in value)
          and value[0] <= value[1])
    require(ok, name, value, what or "(low, high) with low <= high")


def run_window(name: str, value: object) -> None:
    """A window (start, end) of a schedule, as fractions of the run: 0 <= start <= end <= 1."""
    what = "two fractions of the run, 0 <= start <= end <= 1"
    low_high(name, value, what)
    require(0.0 <= value[0] and value[1] <= 1.0, name, value, what)  # type: ignore[index]
