"""Exclusive advisory locks on a file, on POSIX (`flock`) and Windows (`msvcrt.locking`).

A lock is held by an open file and ends when that file is closed (or its process ends, killed
or not), so a crashed build never leaves a store locked.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import IO

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None  # type: ignore[assignment]
    import msvcrt


def lock(path: Path, *, wait: bool) -> IO[bytes] | None:
    """`path` opened (created if needed) and exclusively locked, held until the file is closed;
    None if another process holds it and `wait` is false (with `wait`, until it is free)."""
    f = open(path, "a+b")
    try:
        if fcntl is not None:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
            except BlockingIOError:
                f.close()
                return None
            return f
        f.seek(0)
        while True:
            try:
                # The first byte stands for the file (a lock may lie past its end).
                msvcrt.locking(f.fileno(), msvcrt.LK_NBLCK, 1)
                return f
            except OSError:
                if not wait:
                    f.close()
                    return None
                time.sleep(0.05)
    except BaseException:
        f.close()
        raise
