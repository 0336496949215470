"""Silence what a native solver library writes to the process's stdout (file descriptor 1).

HiGHS prints a banner from its constructor before any option can be set, and OSQP prints
"Polishing not needed" even with ``verbose=False``; a library must not write to a user's
terminal, so both are called with descriptor 1 pointed at the null device.
"""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def quiet_stdout():
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no descriptor 1 (embedded interpreters): nothing to hide
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
