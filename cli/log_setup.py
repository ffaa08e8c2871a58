"""The command's logging: diagnostics go to stderr through :mod:`logging`, at a level set by
``-v``/``-q``; results (tables, the resume command) stay on stdout as plain prints.

Levels: default INFO (what the command is doing: the session line, the Meshcat URL, files
written), ``-q`` WARNING, ``-qq`` ERROR, ``-v`` DEBUG. Python warnings (``warnings.warn`` in
the core) are logged as warnings. Drake's own log (the ``drake`` logger, where pydrake sends
its spdlog messages, e.g. Meshcat's "listening for connections" line) shows from ``-v`` on.
"""

from __future__ import annotations

import logging
import sys

#: The package's logger; modules log to children of it (``hardprobe.cli`` ...).
LOGGER = "hardprobe"


class _Stderr(logging.StreamHandler):
    """A stream handler on whatever ``sys.stderr`` is when it writes (pytest swaps it)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


class _AtLeast(logging.Filter):
    """Drops records below ``level``: pydrake sets the ``drake`` logger's level to INFO when
    it is imported (after this set-up), a filter stays."""

    def __init__(self, level: int) -> None:
        super().__init__()
        self.level = level

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= self.level


class _Format(logging.Formatter):
    """INFO and DEBUG as the bare message; warnings and errors as ``hardprobe: <level>: ...``,
    one line."""

    def format(self, record: logging.LogRecord) -> str:
        message = record.getMessage()
        if record.levelno >= logging.WARNING:
            return f"hardprobe: {record.levelname.lower()}: {message}"
        return message


def configure_logging(verbose: int = 0, quiet: int = 0) -> None:
    """Sets the level of the ``hardprobe`` and ``drake`` loggers from the ``-v``/``-q`` counts
    and gives them one stderr handler (replacing the one of an earlier call)."""
    level = {-2: logging.ERROR, -1: logging.WARNING, 0: logging.INFO}.get(
        max(min(verbose - quiet, 1), -2), logging.DEBUG
    )
    handler = _Stderr()
    handler.setFormatter(_Format())
    for name, name_level in (
        (LOGGER, level),
        ("py.warnings", max(level, logging.WARNING)),
        ("drake", logging.INFO if verbose else max(level, logging.WARNING)),
    ):
        logger = logging.getLogger(name)
        for old in [h for h in logger.handlers if isinstance(h, _Stderr)]:
            logger.removeHandler(old)
        for old in [f for f in logger.filters if isinstance(f, _AtLeast)]:
            logger.removeFilter(old)
        logger.addHandler(handler)
        logger.addFilter(_AtLeast(name_level))
        logger.setLevel(name_level)
        logger.propagate = False
    logging.captureWarnings(True)
