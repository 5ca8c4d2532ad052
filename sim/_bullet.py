"""Lazy, quiet loading of pybullet.

pybullet prints its build time when it is first imported, which would clutter the output of
commands and benchmarks; the import here sends that line to /dev/null.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from typing import Any

from ._errors import INSTALL_HINT, SimUnavailableError

__all__ = ["bullet"]

_MODULE: Any = None


def bullet() -> Any:
    """Return the ``pybullet`` module, importing it on first use.

    Raises
    ------
    SimUnavailableError
        If pybullet is not installed.
    """
    global _MODULE
    if _MODULE is None:
        with _silenced_fds(1, 2):
            try:
                import pybullet
            except ImportError as exc:
                raise SimUnavailableError(
                    f"the simulator needs pybullet, which is not installed: {INSTALL_HINT}"
                ) from exc
        _MODULE = pybullet
    return _MODULE


@contextlib.contextmanager
def _silenced_fds(*fds: int) -> Any:
    """Point the given file descriptors at /dev/null for the duration of the block."""
    saved: list[tuple[int, int]] = []
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    try:
        with open(os.devnull, "w") as devnull:
            for fd in fds:
                try:
                    saved.append((fd, os.dup(fd)))
                    os.dup2(devnull.fileno(), fd)
                except OSError:
                    continue
            yield
    finally:
        with contextlib.suppress(OSError, AttributeError, TypeError):
            ctypes.CDLL(None).fflush(None)
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
