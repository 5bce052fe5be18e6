"""The process's C library through ``ctypes``, loaded once (sweep workers' ``prctl``,
training's ``mallopt``)."""

from __future__ import annotations

import ctypes
import ctypes.util
import functools


@functools.cache
def c_library() -> ctypes.CDLL | None:
    """The C library, or None where it cannot be found or loaded.

    ``find_library`` runs ``ldconfig`` on Linux (a few milliseconds), hence the cache; where it
    finds nothing there, glibc's usual name is tried.
    """
    name = ctypes.util.find_library("c") or "libc.so.6"
    try:
        return ctypes.CDLL(name, use_errno=True)
    except OSError:
        return None
