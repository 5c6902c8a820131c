"""Where a recording that a browser asks for may be written: one folder, plain names, nothing overwritten unasked.

Whatever a browser sends is untrusted: anyone who reaches the app's port can press **Save**. So the name
typed into *Recording file* is reduced to a plain file name inside the recordings folder (``--recordings-dir``):
characters other than letters, digits and ``._-`` become ``_``, and ``.rrd`` is added if missing. A name that
would leave the folder (a path, ``..``, an absolute path) or that holds control characters such as NUL is
refused with the reason, and so is an existing file unless *Overwrite* is ticked.
"""

from __future__ import annotations

import ipaddress
import re
from pathlib import Path

SUFFIX = ".rrd"
MAX_NAME = 120  # characters, suffix included
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")


class SaveRefused(ValueError):
    """The name cannot be saved under: the message says why and what to type instead."""


def recording_path(folder: Path, name: str, overwrite: bool = False) -> Path:
    """The file in ``folder`` that ``name`` (from a client) stands for; raises :class:`SaveRefused`."""
    text = name.strip()
    if not text:
        raise SaveRefused("give the recording a file name, such as run.rrd")
    if any(ord(ch) < 32 or ord(ch) == 127 for ch in text):
        raise SaveRefused(f"{text!r} holds control characters (such as NUL); give a plain file name such as run.rrd")
    if "/" in text or "\\" in text or text.strip(".") == "":
        raise SaveRefused(
            f"`{text}` is a path, not a file name: recordings are written only inside `{folder}`; "
            "give a plain file name such as run.rrd"
        )
    stem = _UNSAFE.sub("_", text).lstrip(".")  # no hidden files
    file_name = stem if stem.endswith(SUFFIX) else stem + SUFFIX
    if len(file_name) > MAX_NAME:
        raise SaveRefused(f"the file name is {len(file_name)} characters long; at most {MAX_NAME}")
    path = folder / file_name
    if path.is_symlink():  # it could point anywhere
        raise SaveRefused(f"`{path}` is a symbolic link; choose another name")
    if path.exists() and not overwrite:
        raise SaveRefused(f"`{path}` exists: tick **Overwrite** to replace it, or choose another name")
    return path


def is_loopback(host: str) -> bool:
    """Whether only this machine can reach an app listening on ``host``."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to anything
        return False
