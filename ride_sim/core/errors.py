"""One error type for every user mistake, printed as one line with exit code 2.

Library code raises :class:`ConfigError` with the file, the key and the offending value; the
command line catches it and prints ``ride-sim: error: <message>`` without a traceback.
"""

from __future__ import annotations

EXIT_USAGE = 2


class ConfigError(ValueError):
    """A configuration, input file or argument that cannot be used.

    ``source`` is the file (or "argument", "message", ...), ``key`` the dotted key inside it.
    """

    def __init__(self, message: str, *, source: str | None = None, key: str | None = None):
        self.source = source
        self.key = key
        self.detail = message
        where = ": ".join(_printable(part) for part in (source, key) if part)
        text = f"{where}: {message}" if where else message
        super().__init__(" ".join(text.split()))  # always one line, whatever a key holds


def _printable(part: str) -> str:
    part = str(part)
    return part if part.isprintable() else repr(part)


def one_line(error: BaseException) -> str:
    """The error as a single line (newlines folded), for printing to a user."""
    return " ".join(str(error).split())
