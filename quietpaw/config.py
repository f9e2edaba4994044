"""Typed configuration: dataclass <-> JSON with validation (configs are saved with every run).

Every config in QuietPaw is a (nested) dataclass with documented units and defaults.
`to_dict` / `from_dict` round-trip them through plain JSON types; `from_dict` rejects
unknown keys and wrong types with a message naming the offending field, so a config
saved with a run can always be reloaded exactly, and a typo never passes silently. A
dataclass whose saved form changed defines a static `upgrade(data) -> data` that maps an
older saved dict to its current fields; `from_dict` applies it first.
"""

from __future__ import annotations

import csv
import dataclasses
import errno
import io
import json
import os
import secrets
import typing
from pathlib import Path
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value is missing, unknown or out of its documented range."""


def to_dict(cfg: Any) -> dict:
    """The dataclass `cfg` as nested plain dicts/lists (tuples become lists)."""
    if not dataclasses.is_dataclass(cfg) or isinstance(cfg, type):
        raise TypeError(f"expected a dataclass instance, got {type(cfg).__name__}")
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


def flatten(data: dict, prefix: str = "") -> dict[str, Any]:
    """Nested dicts as one dict of dotted names (`{"ppo": {"clip": 0.2}}` -> `{"ppo.clip": 0.2}`)."""
    flat: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            flat.update(flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def from_dict(cls: type[T], data: dict, path: str = "") -> T:
    """Build dataclass `cls` from `data`, recursively; unknown keys raise ConfigError."""
    if not isinstance(data, dict):
        raise ConfigError(f"{path or cls.__name__}: expected a mapping, got {data!r}")
    upgrade = getattr(cls, "upgrade", None)
    if upgrade is not None:
        data = upgrade(data)
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]  # T: a dataclass
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(
            f"{path or cls.__name__}: unknown key(s) {unknown}; expected some of {sorted(names)}"
        )
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _coerce(hints[name], value, f"{path}.{name}" if path else name)
    return cls(**kwargs)


def _coerce(tp: Any, value: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return from_dict(tp, value, path)
    if origin is typing.Union or (origin is not None and str(origin) == "<class 'types.UnionType'>"):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(inner[0], value, path)
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{path}: {value!r} is not one of {list(args)}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path}: expected a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"{path}: expected {len(args)} values, got {len(value)}")
            return tuple(_coerce(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
        item = args[0] if args else Any
        seq = [_coerce(item, v, f"{path}[{i}]") for i, v in enumerate(value)]
        return tuple(seq) if origin is tuple else seq
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: expected a mapping, got {value!r}")
        return {k: _coerce(args[1], v, f"{path}.{k}") for k, v in value.items()} if args else dict(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true/false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    return value


TEMP_SUFFIX = ".tmp"  # atomic_write_bytes writes `.<name>.<random>.tmp` next to the target first


@contextmanager
def writing(path: str | os.PathLike, left: str = "the file is left as it was",
            temp: str | os.PathLike | None = None) -> Iterator[None]:
    """Name `path` in an OSError of writing it that names no file, or only the temporary file `temp`: a
    full disk (ENOSPC, EDQUOT) or a read-only file system (EROFS) fails a write, flush or fsync without a
    filename. The error becomes "[Errno 28] cannot write PATH: No space left on device (ENOSPC); LEFT",
    `left` saying what remains of the file."""
    try:
        yield
    except OSError as exc:
        if exc.filename is not None and (temp is None or os.fspath(exc.filename) != os.fspath(temp)):
            raise
        code = errno.errorcode.get(exc.errno or 0)
        what = (exc.strerror or str(exc) or type(exc).__name__) + (f" ({code})" if code else "")
        raise OSError(exc.errno, f"cannot write {path}: {what}; {left}") from exc


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` via a temporary file in the same folder, then rename: a reader (or a crash)
    sees the old file or the new one, never a part. The file gets the user's umask (0o666 & ~umask),
    as `open` would give it (tempfile.mkstemp would make it 0600)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}{TEMP_SUFFIX}"
        try:
            with writing(path, temp=tmp):
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            break
        except FileExistsError:
            continue
    try:
        with writing(path, temp=tmp), os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        with writing(path, temp=tmp):
            os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _nearest_existing(path: Path) -> Path:
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _check_writable_parent(path: Path, what: str) -> None:
    parent = _nearest_existing(path.parent)
    if not parent.is_dir():
        raise ConfigError(f"{what} {path}: {parent} is a file, not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{what} {path}: cannot write in {parent} (permission denied or read-only file system)")


def check_output_file(path: str | os.PathLike, what: str = "output file") -> Path:
    """`path` as a Path if a file can be written there (its folder may not exist yet); ConfigError naming
    it otherwise (a directory, a folder that is a file, no write permission). Called before the work
    that produces the file, so a bad path never costs a run."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{what} {path} is a directory; expected a file name")
    if path.exists() and not path.is_file():  # an atomic write would rename a new file over a device or pipe
        raise ConfigError(f"{what} {path} is a device or other special file; expected a regular file name")
    _check_writable_parent(path, what)
    return path


def check_output_dir(path: str | os.PathLike, what: str = "output directory") -> Path:
    """`path` as a Path if it is, or can be made, a writable directory; ConfigError naming it otherwise
    (an existing file, no write permission). Called before the work that fills it."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{what} {path} is an existing file; expected a directory")
    if path.is_dir():
        if not os.access(path, os.W_OK | os.X_OK):
            raise ConfigError(f"{what} {path}: cannot write in it (permission denied or read-only file system)")
    else:
        _check_writable_parent(path, what)
    return path


def save_json(path: str | os.PathLike, obj: Any) -> None:
    """Atomically write `obj` (a dataclass or JSON-able value) as indented JSON."""
    if dataclasses.is_dataclass(obj):
        obj = to_dict(obj)
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=False) + "\n").encode())


def save_csv(path: str | os.PathLike, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    """Atomically write a CSV file: `header`, then one line per row."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    atomic_write_bytes(path, buf.getvalue().encode())


def load_json(path: str | os.PathLike, cls: type[T] | None = None) -> Any:
    """Read JSON from `path`; with `cls`, build that dataclass from it."""
    with open(path) as f:
        data = json.load(f)
    return from_dict(cls, data) if cls is not None else data
