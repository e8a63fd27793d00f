"""Files written atomically: under a temporary name beside the target, renamed into place
only when complete, so that a failed or interrupted write leaves nothing behind.

A target may be a new path or an existing regular file (its mode is kept); a symbolic link
is written through, to the file it names. Anything else — a device, a FIFO, a socket, a
folder — is refused: as root, ``--out /dev/null`` must not replace the system's /dev/null.
Files written together (a result's CSV and JSON) are renamed under a lock on their folder,
so two runs writing the same target leave one run's pair, never a mix.

A writer holds a lock on each of its temporary files while it writes. A process killed
outright (SIGKILL, the OOM killer, a CI timeout) cannot remove its own: the next write of the
same target removes those no living writer holds (a streamed result may be gigabytes).
"""

from __future__ import annotations

import errno
import fcntl
import math
import os
import re
import stat
import time
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from channel.delay import cut
from fmus.folders import (MARK, STALE_AFTER, TEMPORARY_FOLDERS, held_folder, is_temporary,  # noqa: F401 (the API)
                          release_folder, remove_abandoned, remove_unheld)

from .errors import InputError


def folder_of(path: str | os.PathLike) -> Path:
    """The folder a file is (to be) written in: ``.`` for a bare file name."""
    parent = Path(path).parent
    return parent if str(parent) else Path(".")


def as_path(path, what: str = "a path") -> Path:
    """``path`` as a Path; InputError for what is neither a str nor a path-like object (None,
    a number: ``open(5)`` would read file descriptor 5)."""
    if not isinstance(path, (str, os.PathLike)):
        raise InputError(f"{what} must be a str or a path, not {type(path).__name__}")
    name = os.fspath(path)
    if ("\0" if isinstance(name, str) else b"\0") in name:
        # os.stat's "embedded null byte", a ValueError naming nothing
        raise InputError(f"{what} {cut(repr(name))} holds a NUL character, which no file name can")
    return Path(path)


def check_output_name(path, what: str = "") -> None:
    """InputError for an output's name that names no file: '' (a Path makes it '.'), or one
    ending in '/' (a Path drops the slash: ``o.csv/`` wrote ``o.csv``); ``what``, the
    argument's name, starts the line."""
    prefix = f"{what} " if what else ""
    if isinstance(path, str) and not path:
        raise InputError(f"{prefix}'' names no file")
    if isinstance(path, str) and path.endswith(("/", os.sep)):
        raise InputError(f"{prefix}{cut(repr(path))} ends in '/', as a folder does: it names no file")
    if isinstance(path, (str, os.PathLike)) and os.path.basename(os.fspath(path)) in ("", ".", ".."):
        # a Path of '.' has no name: the sidecar's name made of it raised a bare ValueError
        raise InputError(f"{prefix}{cut(repr(os.fspath(path)))} names a folder, not a file")


def output_path(path, what: str) -> Path:
    """``path`` as the Path of a file to write (:func:`as_path`, :func:`check_output_name`)."""
    p = as_path(path, what)
    check_output_name(path, what)
    return p


def input_file(path: str | os.PathLike, what: str = "") -> Path:
    """``path`` as a Path when it is a regular file to read.

    Raises
    ------
    InputError
        Saying which it is not: there is nothing there, a folder, or a device, FIFO or
        socket (``what``, an option's name, prefixes the line).
    """
    prefix = f"{what}: " if what else ""
    if isinstance(path, str) and not path:
        raise InputError(f"{prefix}'' names no file")        # as a Path it is '.', a folder
    p = as_path(path, what or "a file to read")
    try:
        mode = os.stat(p).st_mode
    except FileNotFoundError:
        raise InputError(f"{prefix}no such file {str(path)!r}") from None
    except OSError as e:
        raise InputError(f"{prefix}{str(path)!r} cannot be read ({e.strerror})") from None
    problem = _not_a_file(path, mode)
    if problem:
        raise InputError(prefix + problem)
    return p


OPEN_FILES = 256          # descriptors a run or a sweep (its cluster's sockets) may need


def ensure_open_files(needed: int = OPEN_FILES) -> None:
    """Raise this process's soft limit of open files to ``needed`` when it is lower and the
    hard limit allows. Below a few dozen a Dask cluster failed to start, or spun forever
    logging EMFILE, deaf to signals; a run could not remove its temporary folder.

    Raises
    ------
    InputError
        When the hard limit is below ``needed``.
    """
    import resource
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft == resource.RLIM_INFINITY or soft >= needed:
        return
    if hard != resource.RLIM_INFINITY and hard < needed:
        raise InputError(f"at most {hard} files may be open (ulimit -n), and teleop needs {needed}")
    resource.setrlimit(resource.RLIMIT_NOFILE, (needed, hard))


def current_folder() -> Path:
    """The current folder; InputError, naming it, when it no longer exists."""
    try:
        return Path(os.getcwd())
    except FileNotFoundError:
        raise InputError("the current folder no longer exists (deleted while teleop ran in it?)") from None


def _not_a_file(path, mode: int) -> str | None:
    """What a path of this st_mode is instead of a regular file, or None."""
    if stat.S_ISDIR(mode):
        return f"{str(path)!r} is a folder, not a file"
    if not stat.S_ISREG(mode):
        return f"{str(path)!r} is not a regular file (a device, FIFO or socket)"
    return None


def writable_target(path: str | os.PathLike) -> Path:
    """The file that writing ``path`` replaces: ``path``, or what its symbolic links name.

    Raises
    ------
    InputError
        When the folder does not exist, the target exists and is not a regular file, or
        the name names no file (:func:`check_output_name`).
    """
    check_output_name(path)
    path = as_path(path, "an output")
    target = Path(os.path.realpath(path)) if os.path.islink(path) else path
    try:
        is_dir = folder_of(target).is_dir()
    except OSError as e:        # a folder on the way that cannot be entered, a name too long
        raise InputError(f"{cut(str(path))!r} cannot be written ({e.strerror})") from None
    if not is_dir:
        raise InputError(f"output folder {str(folder_of(target))!r} does not exist")
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target
    except OSError as e:
        raise InputError(f"{str(path)!r} cannot be written ({e.strerror})") from None
    problem = _not_a_file(path, mode)
    if problem:
        raise InputError(problem + ("" if stat.S_ISDIR(mode) else "; refusing to replace it"))
    return target


def _mode_for(target: Path, mask: int) -> int:
    try:
        return stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        return 0o666 & ~mask            # mkstemp makes 0600 files; these are ordinary ones


@contextmanager
def _folder_lock(folders):
    """An exclusive lock on each folder (flock on the folder itself), in a fixed order."""
    fds = []
    try:
        for folder in sorted({os.path.realpath(f) for f in folders}):
            fd = os.open(folder, os.O_RDONLY)
            fds.append(fd)
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        for fd in fds:
            os.close(fd)            # closing releases the lock


TEMPORARY_NAME_BYTES = 200             # of a target's name in its temporary files' (NAME_MAX 255)


def _temporary_stem(target: Path) -> str:
    """``target``'s name as its temporary files carry it, ``.NAME.XXXXXXXX.teleop.tmp``: cut to
    TEMPORARY_NAME_BYTES, so that a file name the system takes has temporary files it takes."""
    # cut on a character: a UTF-8 name cut inside one made a name no tool shows right
    return os.fsencode(target.name)[:TEMPORARY_NAME_BYTES].decode("utf-8", "ignore")


# what marks a temporary file as atomic_files's, whatever its target: one of another output
# of the folder, left by a killed run, is removed too (before, only a write of that same name
# did, and a run killed under --out of a new name each time left its file for good)
TEMPORARY_SUFFIX = ".teleop.tmp"
_ANY_TEMPORARY = re.compile(rf"\..+\.[A-Za-z0-9_]{{8}}{re.escape(TEMPORARY_SUFFIX)}", re.DOTALL)


def _temporary_pattern(target: Path):
    """The names atomic_files gave the temporary files of ``target`` before
    :data:`TEMPORARY_SUFFIX`, ``.NAME.XXXXXXXX.tmp``: told from another program's by their
    target's name alone (today's, any target's, by :data:`_ANY_TEMPORARY`)."""
    return re.compile(rf"\.{re.escape(_temporary_stem(target))}\.[A-Za-z0-9_]{{8}}\.tmp", re.DOTALL)


def remove_stale(target: Path) -> list[Path]:
    """Remove the temporary files of ``target``, and those of atomic_files in its folder, that
    no writer holds and that are older than :data:`STALE_AFTER`: left by a process killed
    while writing. Returns what it removed."""
    pattern, folder, removed = _temporary_pattern(target), folder_of(target), []
    try:
        entries = [e for e in os.scandir(folder) if pattern.fullmatch(e.name) or _ANY_TEMPORARY.fullmatch(e.name)]
    except OSError:
        return removed
    for entry in entries:
        try:
            fd = os.open(entry.path, os.O_RDONLY | os.O_NOFOLLOW)
        except OSError:
            continue
        try:
            info = os.fstat(fd)
            if not stat.S_ISREG(info.st_mode) or time.time() - info.st_mtime < STALE_AFTER:
                continue
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)    # refused while its writer lives
            os.unlink(entry.path)
            removed.append(Path(entry.path))
        except OSError:
            continue
        finally:
            os.close(fd)
    return removed


@contextmanager
def atomic_files(*paths: str | os.PathLike, clean: bool = True, durable: bool = True) -> Iterator[list[str]]:
    """Temporary files beside each of ``paths``, renamed onto them (last path last) only
    when the block completes, and removed otherwise.

    Parameters
    ----------
    *paths : str or os.PathLike
        The files to write: new paths, regular files or symbolic links to them.
    clean : bool
        Remove the targets' stale temporary files first (:func:`remove_stale`, which lists
        the folder). False for a writer of many files into one folder that cleans up after
        itself (a sweep's row files: each write would list them all).
    durable : bool
        Flush the files to the disk before the renames, and the renames after, so that a
        power cut leaves the old files or the new ones, whole. False for files whose loss
        costs only their writing again (a sweep's row files: about a millisecond each).

    Yields
    ------
    list of str
        The temporary names, in the order of ``paths``.

    Raises
    ------
    InputError
        When a folder does not exist, a target is not a regular file, or two paths name
        the same file.
    """
    targets = [writable_target(p) for p in paths]
    if len({os.path.realpath(t) for t in targets}) != len(targets):
        raise InputError(f"{', '.join(map(str, paths))}: two outputs would be the same file")
    mask = os.umask(0)
    os.umask(mask)
    temps, held = [], []
    try:
        for t, path in zip(targets, paths):
            if clean:
                remove_stale(t)
            try:
                fd, tmp = tempfile.mkstemp(prefix=f".{_temporary_stem(t)}.", suffix=TEMPORARY_SUFFIX, dir=folder_of(t))
            except OSError as e:                # named by the output, not the temporary file
                raise InputError(f"{str(path)!r} cannot be written ({e.strerror or e})") from None
            held.append(fd)
            temps.append(tmp)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)  # while it lives: see remove_stale
            except OSError:                     # a file system without locks: kept, unlocked
                pass
        try:
            yield temps
        except OSError as e:
            # a full disk names no file, and a temporary file is no name a user knows
            if e.filename is None or e.filename in temps:
                raise OSError(e.errno, e.strerror or str(e), ", ".join(map(str, paths))) from None
            raise
        if durable:
            _flush(held, paths)
        with _folder_lock(folder_of(t) for t in targets):
            for tmp, t in zip(temps, targets):
                os.chmod(tmp, _mode_for(t, mask))
                os.replace(tmp, t)
        temps.clear()
        if durable:
            _sync_folders({folder_of(t) for t in targets})
    finally:
        for tmp in temps:
            Path(tmp).unlink(missing_ok=True)
        for fd in held:
            os.close(fd)


def _flush(fds, paths) -> None:
    """fsync each file; a failure to write (a full disk) named by the outputs, as a write's."""
    for fd in fds:
        try:
            os.fsync(fd)
        except OSError as e:
            if e.errno not in (errno.EINVAL, errno.ENOTSUP):    # a file system that cannot
                raise OSError(e.errno, e.strerror or str(e), ", ".join(map(str, paths))) from None


def _sync_folders(folders) -> None:
    """Flush each folder's entries (the renames into it) to the disk, where it can."""
    for folder in folders:
        try:
            fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        except OSError:
            continue
        try:
            os.fsync(fd)
        except OSError:                         # a file system that cannot: the renames stand
            pass
        finally:
            os.close(fd)


def strict_json(value: object) -> object:
    """``value`` with every NaN and infinity replaced by None, so that it is strict JSON
    (RFC 8259 has no NaN) and any JSON reader takes it; numpy's numbers and arrays as
    Python's."""
    if type(value).__module__ == "numpy" and hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    return value
