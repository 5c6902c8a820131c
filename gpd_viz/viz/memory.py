"""Handing freed memory back to the system between runs."""

from __future__ import annotations

import ctypes
import ctypes.util
import functools


@functools.cache
def _malloc_trim():
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name).malloc_trim if name else None
    except (OSError, AttributeError):  # not glibc (macOS, musl): nothing to call
        return None


def give_back_freed_memory() -> None:
    """Return the C heap's free pages to the system, where the C library is glibc (``malloc_trim``).

    A run allocates and frees hundreds of megabytes in pieces (the guides' batches, forward kinematics,
    the drawing arrays); glibc keeps freed pieces for reuse, so without this the server's resident memory
    stays at the largest run's high-water mark long after it.
    """
    trim = _malloc_trim()
    if trim is not None:
        trim(0)
