"""Partial files: the names a writer gives its unfinished outputs, and who is still writing them.

A partial file ``.NAME.PID-TOKEN.partial`` sits beside its target until it is renamed onto it
(files/outputs.py). Its name carries the writer's pid, so a later command can tell a live
writer's file (the target is busy) from what a killed one left (removed).
"""

from __future__ import annotations

import os
import re
import secrets
import zlib
from pathlib import Path

_PARTIAL = re.compile(r"(\d+)-[0-9a-f]+\.partial")
PROBE_PREFIX = ".calsim-probe-"  # the empty files files/outputs.py creates to probe a folder
_PROBE = re.compile(r"\.calsim-probe-(\d+)-[0-9a-f]+")

NAME_MAX = 255  # bytes in one file name (Linux file systems); the folder's own limit is asked when it can be


def name_max(folder: Path) -> int:
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        return NAME_MAX


def _partial_stem(name: str, name_max: int = NAME_MAX) -> str:
    """The target part of its partial files' names: the target's own name, or, where ``.NAME.PID-TOKEN.partial``
    would pass the file system's name limit, ``calsim-CRC`` (a CRC-32 of the name), so a partial
    file's name is never longer than a long target's and every name that can be written can be
    written through a partial file."""
    longest = len(os.fsencode(name)) + len(f"..{2**22}-{'0' * 8}.partial")  # pids stay below 2**22 on Linux
    return name if longest <= name_max else f"calsim-{zlib.crc32(os.fsencode(name)):08x}"


def partial_path(target: Path) -> Path:
    """A partial file name for ``target`` unique to this writer: ``.NAME.PID-TOKEN.partial`` (``_partial_stem``)."""
    target = Path(target)
    stem = _partial_stem(target.name, name_max(target.parent))
    return target.with_name(f".{stem}.{os.getpid()}-{secrets.token_hex(4)}.partial")


def _alive(pid: int) -> bool:
    """Whether a writer still runs: the process exists and, where /proc tells, is a Python or calsim one.

    The second test keeps a recycled pid (an unrelated process that got the dead writer's
    number) from holding a partial file forever.
    """
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        return True
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            command = fh.read()
    except OSError:
        return True
    if not command:  # a zombie, or a process in the middle of exec (a writer just started): only the zombie is dead
        return not _zombie(pid)
    return b"python" in command or b"calsim" in command


def _zombie(pid: int) -> bool:
    """Whether /proc says the process has exited and waits for its parent (state Z)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            stat = fh.read()
    except OSError:
        return True
    return stat[stat.rfind(b")") + 2:][:1] == b"Z"  # the state follows the command name in parentheses


def partial_writers(folder: Path, name: str | None = None) -> list[tuple[Path, int]]:
    """(partial file, writer pid) in ``folder``, for the target ``name`` or for every target."""
    try:
        entries = os.listdir(folder)
    except OSError:
        return []
    out = []
    for entry in entries:
        probe = _PROBE.fullmatch(entry)
        if probe and name is None:  # a folder probe of a writer killed within microseconds
            out.append((Path(folder) / entry, int(probe.group(1))))
            continue
        if not entry.startswith(".") or not entry.endswith(".partial"):
            continue
        stem, _, tail = entry[1:-len(".partial")].rpartition(".")
        match = _PARTIAL.fullmatch(tail + ".partial")
        if match and stem and (name is None or stem == _partial_stem(name, name_max(folder))):
            out.append((Path(folder) / entry, int(match.group(1))))
    return out


def remove_stale_partials(folder: Path, name: str | None = None) -> int:
    """Delete the partial files of writers that no longer run; returns how many were removed."""
    removed = 0
    for path, pid in partial_writers(folder, name):
        if not _alive(pid):
            try:
                path.unlink()
                removed += 1
            except FileNotFoundError:
                pass
            except OSError:
                continue
    return removed
