"""Temporary folders a killed process cannot remove: each is held by a lock (flock) on the
folder while it is in use, and the next one made beside it removes those no process holds.

Here, below the FMUs' build (which makes one) and sysdesc.files (which gives them to runs,
archives and sweeps), so that both use one rule.
"""

from __future__ import annotations

import fcntl
import os
import re
import shutil
import tempfile
import time


# a temporary file or folder younger than this may be one a writer has made and not yet locked
STALE_AFTER = 60.0                      # s

# the temporary folders of builds, runs, archives, sweeps and FMUs being unpacked
TEMPORARY_FOLDERS = ("teleop_build_", "teleop_cosim_", "teleop_ssp_", "teleop_dask_", "teleop_run_",
                     "teleop_unzip_")
# the file each holds from its making: only a folder with it is one of ours (a user's
# teleop_run_results/ is not), and the 8 characters mkdtemp adds end its name
MARK = ".ipc-teleop-temporary"
_MKDTEMP = re.compile(r"[a-z0-9_]{8}")


def held_folder(prefix: str, dir: str | os.PathLike | None = None) -> tuple[str, int]:
    """A new temporary folder (``tempfile.mkdtemp``) and a descriptor that holds it until
    :func:`release_folder`. First, the folders of :data:`TEMPORARY_FOLDERS` beside it that
    no process holds are removed (:func:`remove_abandoned`)."""
    if not prefix.startswith(TEMPORARY_FOLDERS):
        raise ValueError(f"{prefix!r} is no prefix of TEMPORARY_FOLDERS")
    folder = tempfile.mkdtemp(prefix=prefix, dir=dir)
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except BaseException:
        os.rmdir(folder)
        raise
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        pass                # a file system without locks: nor can any folder there be found abandoned
    try:
        with open(os.path.join(folder, MARK), "x"):
            pass
    except BaseException:
        release_folder(folder, fd)
        raise
    remove_abandoned(os.path.dirname(folder))
    return folder, fd


def _named_as_ours(path: str | os.PathLike) -> bool:
    """Whether ``path`` is named as :func:`held_folder` names its folders: a prefix of
    :data:`TEMPORARY_FOLDERS` and mkdtemp's 8 characters; not a link."""
    name = os.path.basename(os.fspath(path))
    prefix = next((p for p in TEMPORARY_FOLDERS if name.startswith(p)), None)
    return prefix is not None and _MKDTEMP.fullmatch(name[len(prefix):]) is not None and not os.path.islink(path)


def is_temporary(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a folder :func:`held_folder` made: named as it names them
    (:data:`TEMPORARY_FOLDERS`, mkdtemp's 8 characters), and holding :data:`MARK`."""
    return _named_as_ours(path) and os.path.isfile(os.path.join(path, MARK))


def _empty(path: str) -> bool:
    """Whether ``path`` is an empty folder."""
    try:
        return os.path.isdir(path) and not os.listdir(path)
    except OSError:
        return False


def release_folder(folder: str | os.PathLike, fd: int) -> None:
    """Remove a folder of :func:`held_folder`, then let it go."""
    try:
        shutil.rmtree(folder, ignore_errors=True)
    finally:
        os.close(fd)


def remove_abandoned(place: str | os.PathLike) -> list[str]:
    """Remove the folders :func:`held_folder` made in ``place`` (:func:`is_temporary`) that no
    process holds and that are older than :data:`STALE_AFTER`: left by a process killed
    (SIGKILL, the OOM killer) while it ran. A folder this user cannot open is left alone, and
    so is any other, whatever its name, but an empty one named as ours: what a process killed
    between mkdtemp and writing :data:`MARK` leaves (removing it loses nothing, whoever made
    it). Returns what it removed."""
    try:
        entries = [e.path for e in os.scandir(place) if _named_as_ours(e.path)]
    except OSError:
        return []
    removed = []
    for path in entries:
        marked = os.path.isfile(os.path.join(path, MARK))
        # a younger one may be one its process has made and not yet locked
        if (marked or _empty(path)) and remove_unheld(path, older_than=STALE_AFTER, empty_only=not marked):
            removed.append(path)
    return removed


def remove_unheld(folder: str | os.PathLike, older_than: float = 0.0, empty_only: bool = False) -> bool:
    """Remove ``folder`` unless a process holds a lock on it (flock) or it was changed less
    than ``older_than`` seconds ago (with ``empty_only``, only while it is empty); whether
    it was removed."""
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError:
        return False
    try:
        if time.time() - os.fstat(fd).st_mtime < older_than:
            return False
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)    # refused while a process holds it
        if empty_only:
            os.rmdir(folder)                               # refused unless it is still empty
        else:
            shutil.rmtree(folder, ignore_errors=True)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)
