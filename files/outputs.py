"""Output files: checked before any work, written whole or not at all, never over another writer's.

The rules every command follows (README, "Guarantees"):

* Paths are compared after ``os.path.realpath`` (and by inode, for hard links): an output that
  is one of the command's inputs (or an input's sidecar), or two outputs that are one file, are
  refused before any work (``check_outputs``).
* An existing target must be a regular file. Symlinks are written through: the file the link
  points to is replaced, the link stays a link. Devices, pipes, sockets and folders are refused.
* The target's folder must accept a new file; this is probed by creating and removing an empty
  file, which catches read-only folders and file systems, ``/proc`` and ``/sys``; a file system
  with no free block at all is refused at the same time. A folder that does not exist yet
  (``--out a/b/result.json``) is created when the files are written, provided its nearest existing
  ancestor accepts new files (probed the same way, creating nothing before the work); a write
  that fails removes the folders it created.
* Content goes to a partial file unique to the writer, ``.NAME.PID-TOKEN.partial`` beside the
  target, and is renamed onto the target when complete. A target that did not exist is created
  with ``os.link`` (which refuses to replace a file); a target that exists and was modified after
  this command started (``begin_command``) was written by someone else meanwhile and is not
  replaced. Both end the command with an InputError naming the file. A replaced target keeps
  its permission bits (a 0600 file stays 0600).
* While a partial file of a live process exists for a target, the target is refused
  ("being written by another calsim process"); partial files of processes that no longer run
  (kill -9) are removed when their target is next checked.
* A failed write (full disk, I/O error) removes the partial files and is an InputError.
"""

from __future__ import annotations

import errno
import fcntl
import os
import secrets
import stat
import time
from contextlib import contextmanager
from pathlib import Path

from .exceptions import InputError
from .partials import PROBE_PREFIX, name_max, partial_path, partial_writers, remove_stale_partials

_command_start_ns: int | None = None  # set by the command line; None: no "modified meanwhile" rule
_ours: set[tuple[int, int]] = set()  # (device, inode) of files this process wrote
_checked: dict[Path, tuple | None] = {}  # target -> its state when checked (None: absent), this command


def begin_command() -> None:
    """Mark the start of a command: targets modified after this instant belong to other writers."""
    global _command_start_ns
    _command_start_ns = time.time_ns()
    _checked.clear()


def end_command() -> None:
    """Back to library use: no "modified meanwhile" rule until the next ``begin_command``."""
    global _command_start_ns
    _command_start_ns = None
    _checked.clear()


def real(path) -> Path:
    return Path(os.path.realpath(os.fspath(path)))


def reason(exc: OSError) -> str:
    """The system's words for a failed file operation ("No space left on device")."""
    return exc.strerror or str(exc)


# ---------------------------------------------------------------- checks


def check_target(path, label: str = "output", new_folder: bool = False) -> Path:
    """The real path an output will be written to, after the checks above (InputError if one fails).

    ``new_folder``: the command creates the target's folder itself (a run folder). Since every missing
    folder is created when written (write_files), this no longer changes the checks; kept for callers.
    """
    shown = Path(path)
    if not os.fspath(path) or shown.name in ("", ".", ".."):
        raise InputError(f"{label} {os.fspath(path)!r} names no file; give a file name")
    target = real(shown)
    check_name_length(target, label, shown)
    try:
        if target.is_dir():
            raise InputError(f"{label} {shown} is a directory")
        if os.path.lexists(target) and not target.is_file():
            raise InputError(f"{label} {shown} is not a regular file (a device, pipe or socket); calsim writes regular files only")
        _remember(target)
    except OSError as exc:
        raise InputError(f"{label} {shown}: {reason(exc)}") from None
    folder = target.parent
    if not folder.is_dir():  # created when written (write_files); checked to be creatable now
        check_folder_creatable(folder, f"the folder of {shown},")
        return target
    remove_stale_partials(folder, target.name)
    others = [pid for _, pid in partial_writers(folder, target.name) if pid != os.getpid()]
    if others:
        raise InputError(f"{shown} is being written by another calsim process (pid {others[0]}); wait for it or choose another name")
    probe_folder(folder, shown)
    return target


def check_name_length(target: Path, label: str, shown) -> None:
    """InputError, before any work, for a name or path the file system cannot hold (ENAMETOOLONG later)."""
    folder = target.parent
    while not os.path.isdir(folder) and folder != folder.parent:  # isdir: no ENAMETOOLONG raised  # a folder the command creates: its existing ancestor's limit
        folder = folder.parent
    limit = name_max(folder)
    for part in target.parts[1:]:
        if len(os.fsencode(part)) > limit:
            raise InputError(f"{label} {shown}: the name {part[:40]}... is {len(os.fsencode(part))} bytes; file names are at most {limit} bytes")
    if len(os.fsencode(str(target))) >= 4096:  # PATH_MAX
        raise InputError(f"{label} {shown}: the path is longer than 4095 bytes")


def probe_folder(folder: Path, shown) -> None:
    """InputError unless a new file can be created in ``folder`` (read-only, /proc, no permission, full)."""
    try:
        space = os.statvfs(folder)
    except OSError:
        space = None
    if space is not None and space.f_blocks > 0 and space.f_bavail == 0:
        raise InputError(f"cannot write {shown}: No space left on device (the file system of {folder} is full)")
    probe = Path(folder) / f"{PROBE_PREFIX}{os.getpid()}-{secrets.token_hex(4)}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as exc:
        raise InputError(f"cannot write {shown}: folder {folder} does not accept new files ({reason(exc)})") from None
    os.close(fd)
    os.unlink(probe)


def _identity(path: Path) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def check_outputs(outputs, inputs=()) -> dict[Path, str]:
    """Check every output (``check_target``) and refuse collisions, before any work.

    outputs, inputs: (label, path) pairs, e.g. ("--out", p), ("DATA's sidecar", s); an output may
    be (label, path, True) when the command creates its folder. None paths are skipped. Returns
    {real target path: label}.
    """
    seen: dict[Path, tuple[str, Path]] = {}
    for label, path, *new_folder in outputs:
        if path is None:
            continue
        target = check_target(path, label, bool(new_folder and new_folder[0]))
        if target in seen:
            other, other_path = seen[target]
            raise InputError(f"{label} {path} and {other} {other_path} are the same file; outputs must be different files")
        seen[target] = (label, Path(path))
    by_inode = {_identity(t): v for t, v in seen.items() if _identity(t) is not None}
    for label, path in inputs:
        if path is None:
            continue
        hit = seen.get(real(path))
        if hit is None and os.path.exists(path):
            hit = by_inode.get(_identity(path))
        if hit:
            raise InputError(f"{hit[0]} {hit[1]} is the input {label} {path}: it would be overwritten; choose another output name")
    return {t: v[0] for t, v in seen.items()}


# ---------------------------------------------------------------- writing


def _state(st: os.stat_result) -> tuple:
    return st.st_dev, st.st_ino, st.st_mtime_ns, st.st_ctime_ns, st.st_size


def _remember(target: Path) -> None:
    """Note an existing target's state when it is checked (before the work), so that a change is seen at commit."""
    if _command_start_ns is None:
        return
    try:
        _checked[target] = _state(os.stat(target))
    except (FileNotFoundError, NotADirectoryError):  # no such file yet (its folder may not exist: checked next)
        _checked[target] = None


def _modified_meanwhile(target: Path) -> bool:
    """Whether another writer changed ``target`` during the command.

    A target checked before the work (``check_target``) was changed if its file, time stamps or
    size differ from what the check saw; a time stamp in the future (``cp -p``, rsync, clock
    skew) is no sign of a writer. An unchecked target: modified after the command started.
    """
    try:
        st = os.stat(target)
    except FileNotFoundError:
        return False
    if (st.st_dev, st.st_ino) in _ours:
        return False
    if _command_start_ns is None:
        return False
    if target in _checked:
        return _checked[target] != _state(st)  # absent when checked and present now: another writer's
    return st.st_mtime_ns > _command_start_ns


def _commit(tmp: Path, target: Path, shown, derived: bool = False) -> None:
    """Rename the finished partial file onto ``target`` without replacing another writer's file."""
    if not os.path.lexists(target):
        try:
            os.link(tmp, target)
        except FileExistsError:
            raise InputError(f"{shown} was created by another process while this command ran; it was not replaced") from None
        except OSError as exc:
            if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK):
                raise
            os.replace(tmp, target)  # a file system without hard links: plain rename
        else:
            os.unlink(tmp)
    else:
        if not os.path.isfile(target):
            raise InputError(f"{shown} is not a regular file; calsim writes regular files only")
        if not derived and _modified_meanwhile(target):
            raise InputError(f"{shown} was written by another process while this command ran; it was not replaced")
        os.replace(tmp, target)
    ident = _identity(target)
    if ident is not None:
        _ours.add(ident)


def write_files(files: dict, *, derived: bool = False, durable: bool = False) -> None:
    """Write {path: bytes or str} so that each file appears complete, or the command fails cleanly.

    Every target is written to its own partial file first; nothing is renamed until all are
    complete, and no target another writer finished meanwhile is replaced (module docstring).
    ``derived``: the files are recomputed from other files (a study's summary), so a newer copy
    written meanwhile (``study --summary`` in another terminal) may be replaced.
    ``durable``: also fsync each file and its folder, so the new content survives a power cut
    (the study results file, which a resumed study trusts).
    """
    plan = [(Path(p), real(p), data.encode() if isinstance(data, str) else bytes(data)) for p, data in files.items()]
    temps: list[Path] = []
    created: list[Path] = []  # folders made here, removed again if the write fails
    current = None
    done = False
    try:
        for shown, target, data in plan:
            current = shown
            _make_parents(target.parent, created)
        for shown, target, data in plan:
            current = shown
            if not derived and _modified_meanwhile(target):
                raise InputError(f"{shown} was written by another process while this command ran; it was not replaced")
            tmp = partial_path(target)
            mode = _kept_mode(target)
            # a replaced file keeps its mode (a 0600 file stays private, from the first byte on); a new one gets the umask's
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666 if mode is None else 0o600)
            temps.append(tmp)
            with os.fdopen(fd, "wb") as fh:
                if mode is not None:
                    os.fchmod(fh.fileno(), mode)
                fh.write(data)
                if durable:
                    fh.flush()
                    os.fsync(fh.fileno())
        for (shown, target, _), tmp in zip(plan, temps):
            current = shown
            _commit(tmp, target, shown, derived)
        if durable:
            for folder in {target.parent for _, target, _ in plan}:
                fsync_dir(folder)
        done = True
    except OSError as exc:
        raise InputError(f"cannot write {current}: {reason(exc)}") from None
    finally:
        for tmp in temps:
            if os.path.lexists(tmp):
                os.unlink(tmp)
        if not done:
            for folder in reversed(created):
                try:
                    folder.rmdir()  # only if still empty: another writer's files stay
                except OSError:
                    pass


def _kept_mode(target: Path) -> int | None:
    """The permission bits of an existing regular target (which its replacement keeps), else None."""
    try:
        st = os.stat(target)
    except OSError:
        return None
    return stat.S_IMODE(st.st_mode) if stat.S_ISREG(st.st_mode) else None


def _make_parents(folder: Path, created: list[Path]) -> None:
    """Create ``folder`` and its missing parents, appending each one made to ``created`` (outermost first)."""
    missing = []
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    for path in reversed(missing):
        try:
            path.mkdir()
        except FileExistsError:
            continue
        created.append(path)


def fsync_dir(folder: Path) -> None:
    """Make a rename or a new file in ``folder`` durable."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# ---------------------------------------------------------------- folders


@contextmanager
def folder_lock(folder: Path, what: str = "folder"):
    """Hold an exclusive lock on ``folder`` itself (no lock file); a second holder is refused."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise InputError(f"{what} {folder} is in use by another calsim process") from None
    try:
        yield
    finally:
        os.close(fd)


def check_folder_creatable(folder: Path, what: str = "folder") -> None:
    """InputError unless ``folder`` exists and accepts files, or can be created; creates nothing."""
    folder = Path(folder)
    check_name_length(real(folder), what, folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{what} {folder} is a file")
    ancestor = folder
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise InputError(f"cannot create {what} {folder}: {ancestor} is a file")
    probe_folder(ancestor, folder)


def make_folder(folder: Path, what: str = "folder") -> None:
    """Create ``folder`` (and parents), or an InputError saying why it cannot be."""
    folder = Path(folder)
    check_folder_creatable(folder, what)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create {what} {folder}: {reason(exc)}") from None
    probe_folder(folder, folder)
