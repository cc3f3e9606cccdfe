"""Progress lines that other lines never glue onto.

A progress line is rewritten in place (a carriage return and no newline). Whatever is printed
next, an error, a warning or the result, must start on a fresh line: :func:`progress` remembers
the open line and :func:`fresh_line` (called by :func:`error`, :func:`warning` and the command
line's error path) ends it first.
"""

from __future__ import annotations

import sys
from typing import TextIO

_open: list[TextIO] = []


def progress(text: str, stream: TextIO | None = None) -> None:
    """Rewrite the progress line on ``stream`` (stderr by default) with ``text``."""
    stream = stream or sys.stderr
    try:
        stream.write("\r" + text)
        stream.flush()
    except (OSError, ValueError):
        return
    if not any(s is stream for s in _open):
        _open.append(stream)


def fresh_line() -> None:
    """End every open progress line, so that the next line starts at the left margin."""
    while _open:
        stream = _open.pop()
        try:
            stream.write("\n")
            stream.flush()
        except (OSError, ValueError):
            pass


def error(text: str, stream: TextIO | None = None) -> None:
    """``ride-sim: error: text`` on a line of its own."""
    fresh_line()
    (stream or sys.stderr).write(f"ride-sim: error: {' '.join(text.split())}\n")


def warning(text: str, stream: TextIO | None = None) -> None:
    """Write ``ride-sim: warning: TEXT`` as one line to ``stream`` (stderr by default).

    Ends an open progress line first; whitespace in ``text`` (newlines included) collapses to
    single spaces, so a warning is always one line.
    """
    fresh_line()
    (stream or sys.stderr).write(f"ride-sim: warning: {' '.join(text.split())}\n")
    (stream or sys.stderr).flush()
