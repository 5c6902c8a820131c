"""Silence C libraries that print on import or parse (pybullet's build banner, URDF tag warnings)."""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def silenced():
    """Send stdout and stderr to /dev/null, for C code (file descriptors) and Python (sys.std*)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            os.dup2(devnull.fileno(), 2)
            with contextlib.redirect_stdout(devnull), contextlib.redirect_stderr(devnull):
                yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved:
            os.close(fd)


def import_pybullet():
    """pybullet, imported without its build-time banner on stdout."""
    if "pybullet" not in sys.modules:
        with silenced():
            import pybullet  # noqa: F401
    return sys.modules["pybullet"]
