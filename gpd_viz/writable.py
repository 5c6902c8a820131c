"""One check that an output path can be written, made before the minutes of work that would end in writing it."""

from __future__ import annotations

from pathlib import Path


def check_writable(target: Path, flag: str, *, folder: bool = False, example: str = "out") -> None:
    """ValueError naming ``flag`` and ``target`` unless a file can be written at ``target`` (a folder of
    files with ``folder``); the folders above it are made. The probe is the sibling ``.tmp`` that atomic
    saves write, so a file that already exists is left as it is. ``example``: a file name to suggest when
    ``target`` is a folder but a file was wanted."""
    target = Path(target)
    if target.is_dir() and not folder:
        raise ValueError(f"{flag} {target}: a folder; give the file to write, e.g. {target / example}")
    probe = target / ".write_test" if folder else target.with_name(target.name + ".tmp")
    try:
        probe.parent.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        blocker = next((p for p in (probe.parent, *probe.parent.parents) if p.is_file()), None)
        reason = f"{blocker} is a file, not a folder" if blocker else e.strerror or str(e)
        raise ValueError(f"{flag} {target}: cannot write there ({reason})") from None
