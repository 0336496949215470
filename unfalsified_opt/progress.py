"""Pluggable progress meters: none, or a tqdm bar on a terminal."""

from __future__ import annotations

import sys


class NoProgress:
    def __init__(self, *_, **__):
        pass

    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def progress_meter(total: int, description: str, enabled: bool):
    """A bar with ``update(n)`` and ``close()``; a no-op unless enabled and stderr is a TTY."""
    if not enabled or not sys.stderr.isatty():
        return NoProgress()
    from tqdm import tqdm

    return tqdm(total=total, desc=description, unit="step", leave=False, file=sys.stderr)
