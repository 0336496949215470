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


def progress_meter(total: int, description: str, enabled: bool, unit: str = "step"):
    """A bar with ``update(n)`` and ``close()``; a no-op unless enabled and stderr is a TTY."""
    if not enabled or not sys.stderr.isatty():
        return NoProgress()
    from tqdm import tqdm

    return tqdm(total=total, desc=description, unit=unit, leave=False, file=sys.stderr)


def run_with_progress(items, steps_per_item: int, description: str, enabled: bool, simulate):
    """``[simulate(item, tick) for item in items]`` under one progress bar.

    ``simulate`` calls ``tick(k)`` with the number of steps it has done of the current item.
    """
    bar = progress_meter(len(items) * steps_per_item, description, enabled)
    results = []
    try:
        for item in items:
            done = [0]

            def tick(k, done=done):
                bar.update(k - done[0])
                done[0] = k

            results.append(simulate(item, tick))
            bar.update(steps_per_item - done[0])
    finally:
        bar.close()
    return results
