"""The versions a session ran with, from the installed distributions (no pydrake import)."""

from __future__ import annotations

import sys
from importlib.metadata import PackageNotFoundError, version


def versions() -> dict[str, str]:
    """``{"hardprobe": ..., "drake": ..., "python": ...}``; ``"not installed"`` for a missing
    distribution."""

    def installed(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "not installed"

    return {
        "hardprobe": installed("hardprobe"),
        "drake": installed("drake"),
        "python": ".".join(map(str, sys.version_info[:3])),
    }
