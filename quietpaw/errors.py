"""Bad input on one line (SPEC Sec. 6): the message of an exception as the commands and the sweep print it."""

from __future__ import annotations


def one_line(exc: BaseException) -> str:
    """The exception's message on one line (OSError's own form names the errno and the path)."""
    return " ".join(str(exc).split()) or type(exc).__name__
