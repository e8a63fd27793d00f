"""Build MasterSide.fmu, SlaveSide.fmu and Channel.fmu with PythonFMU.

Each FMU carries a private copy of the physics (``master_slave``, ``channel`` and
``fmus/parameters.py``, ``fmus/pythonfmu07.py``, ``fmus/support.py``) as one package named after the digest of the sources,
``teleop_physics_<digest>``, and its script, named after the digest too, is told that name. So an FMU runs on its own in
another Python host, two builds of different sources can run in one process, and an FMU
never imports, nor replaces, the ``master_slave`` of an installed copy of the project.
A build is skipped when the folder already holds the FMUs of the same digest.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import shutil
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from importlib.metadata import distribution, version

from .folders import held_folder, release_folder, remove_unheld

HERE = Path(__file__).resolve().parent
SCRIPTS = {"MasterSide": "teleop_master_side.py", "SlaveSide": "teleop_slave_side.py",
           "Channel": "teleop_channel.py"}
DEFAULT_DIR = Path("build") / "fmus"
INFO = "build-info.json"
BUNDLED = ("parameters.py", "pythonfmu07.py", "support.py")     # fmus/ modules packed beside the physics
OPTIONS = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True,
           "canHandleVariableCommunicationStepSize": False}


def _physics_dirs() -> list[Path]:
    import channel
    import master_slave
    return [Path(master_slave.__file__).parent, Path(channel.__file__).parent]


def _sources() -> list[tuple[str, Path]]:
    # this file too: how an FMU is packed (its scripts' names, say) is part of what it is
    files = [(f"fmus/{p.name}", p) for p in [HERE / m for m in BUNDLED] + [HERE / s for s in SCRIPTS.values()]
             + [Path(__file__).resolve()]]
    for d in _physics_dirs():
        files += [(f"{d.name}/{p.name}", p) for p in sorted(d.glob("*.py"))]
    return files


def script_module(script: str, digest: str) -> str:
    """The file name of ``script`` in the FMUs of sources ``digest``: PythonFMU's binary imports
    it by that name, and Python keeps the first module of a name, so a name of its own lets
    two builds run in one process, each on its own bundle."""
    return f"{Path(script).stem}_{digest[:16]}.py"


def _pythonfmu_version() -> str:
    # read from the installed metadata: hashing the sources needs no import of PythonFMU
    return version("pythonfmu")


def source_digest() -> str:
    """SHA-256 of everything an FMU is built from, PythonFMU's version included."""
    h = hashlib.sha256(f"pythonfmu {_pythonfmu_version()}\n".encode())
    for name, path in _sources():
        h.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def fmu_paths(out_dir: str | os.PathLike = DEFAULT_DIR) -> dict[str, Path]:
    return {name: Path(out_dir) / f"{name}.fmu" for name in SCRIPTS}


def is_current(out_dir: str | os.PathLike = DEFAULT_DIR) -> bool:
    out = Path(out_dir)
    try:
        info = json.loads((out / INFO).read_text())
    except (OSError, ValueError, RecursionError):
        return False
    if not isinstance(info, dict) or not isinstance(info.get("sha256") or {}, dict):
        return False                     # not what a build writes: build again
    paths = fmu_paths(out)
    # the FMUs' own digests too: a file damaged or replaced since the build is not current
    files = info.get("sha256") or {}
    return (info.get("digest") == source_digest()
            and all(p.is_file() and files.get(name) == _file_digest(p) for name, p in paths.items()))


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _replace_all(files: dict[Path, bytes]) -> None:
    """Write each file through a uniquely named temporary file beside it, all of them before
    any is replaced: processes building at the same time (the workers of a sweep) never see,
    or make, a half-written file, and a disk that fills up leaves the build before whole."""
    staged = {}
    try:
        for path, data in files.items():
            if path.is_dir():
                raise IsADirectoryError(errno.EISDIR, "a folder is in the way", str(path))
            fd, staged[path] = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.chmod(staged[path], 0o644)
        for path in list(staged):
            os.replace(staged[path], path)
            del staged[path]
    finally:
        for tmp in staged.values():
            Path(tmp).unlink(missing_ok=True)


@contextmanager
def _build_lock(out: Path, wait: float | None = None):
    """An exclusive flock on the folder ``out`` while a build goes into it, so that runs
    started together on an empty cache build once, the others waiting for it. After ``wait``
    seconds (:data:`WAIT_FOR_BUILD`) without the lock (a build held stopped), or on a file
    system without flock, the build goes ahead unlocked: the files are replaced whole either
    way. A wait of over :data:`SAY_WAITING_AFTER` seconds is said on stderr, once."""
    try:
        fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        fd = None
    try:
        started = time.monotonic()
        wait = WAIT_FOR_BUILD if wait is None else wait
        said = False
        while fd is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                waited = time.monotonic() - started
                if waited > wait:
                    break
                if not said and waited > SAY_WAITING_AFTER:
                    # a stopped build looked like a hang: nothing was said for two minutes
                    print(f"ipc-teleop: waiting for another process's build of the FMUs in {out} "
                          f"(passed over after {wait:g} s)", file=sys.stderr, flush=True)
                    said = True
                time.sleep(0.05)
            except OSError:
                break
        yield
    finally:
        if fd is not None:
            os.close(fd)


def build_fmus(out_dir: str | os.PathLike = DEFAULT_DIR, force: bool = False) -> dict[str, Path]:
    """Build the three FMUs into ``out_dir`` unless they are current; return their paths.

    Parameters
    ----------
    out_dir : str or os.PathLike
        The folder for the FMUs. Default ``build/fmus``, relative to the current folder (not
        the cache ``teleop run`` uses, :func:`fmu_dir`).
    force : bool
        Build even when they are current. Default False.

    Returns
    -------
    dict of str to Path
        ``MasterSide``, ``SlaveSide`` and ``Channel`` → ``out_dir/<name>.fmu``.
    """
    build(out_dir, force)
    # absolute: a system made of them still runs after the caller changes folder
    return {name: path.absolute() for name, path in fmu_paths(out_dir).items()}


def build(out_dir: str | os.PathLike = DEFAULT_DIR, force: bool = False) -> bool:
    """Build the three FMUs into ``out_dir`` unless they are current (``force``: even then).

    Returns
    -------
    bool
        True when this call built them; False when they were current, or another process
        built them while this one waited for it.
    """
    out = Path(out_dir)
    paths = fmu_paths(out)
    if not force and is_current(out):
        return False
    out.mkdir(parents=True, exist_ok=True)
    for path in paths.values():             # before the build: it takes a second or two
        if path.is_dir():
            raise IsADirectoryError(errno.EISDIR, "a folder is in the way", str(path))
    with _build_lock(out):
        if not force and is_current(out):
            return False
        _build_into(out, paths)
    if not os.environ.get("TELEOP_FMU_CACHE") and out == fmu_dir():
        prune_cache(out)
    return True


# how long a build waits for another going into the same folder, and after what it says so [s]
WAIT_FOR_BUILD = 120.0
SAY_WAITING_AFTER = 5.0

# builds of other sources the default cache keeps beside the current one: a few versions
# installed side by side (two virtual environments) do not rebuild each other's
KEPT_BUILDS = 3


def prune_cache(current: Path, kept: int = KEPT_BUILDS) -> list[Path]:
    """Remove from the default cache (:func:`fmu_dir`) the builds of other sources but the
    ``kept`` − 1 made last, skipping one a build holds or whose unpacked copy a run holds:
    each change of the sources made a new folder of some 6 MB, and none was ever removed.
    Only folders of this cache's making are looked at (16 hex digits, a build record).
    Returns those removed."""
    builds = []
    try:
        for entry in current.parent.iterdir():
            info = entry / INFO
            if entry != current and _is_digest(entry.name) and not entry.is_symlink() and info.is_file():
                builds.append((info.stat().st_mtime, entry))
    except OSError:
        return []
    builds.sort(reverse=True)
    return [old for _, old in builds[max(kept - 1, 0):] if _remove_build(old)]


def _is_digest(name: str) -> bool:
    return len(name) == 16 and all(c in "0123456789abcdef" for c in name)


def _remove_build(folder: Path) -> bool:
    """Remove a cached build unless a build goes into it (its lock) or a run holds one of
    its unpacked copies (their shared locks, ``sysdesc.run.orchestrator``)."""
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        unzipped = folder / "unzipped"
        if unzipped.is_dir():
            for copy in list(unzipped.iterdir()):
                remove_unheld(copy)
            if any(unzipped.iterdir()):
                return False
        shutil.rmtree(folder)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def _build_into(out: Path, paths: dict[str, Path]) -> None:
    digest = source_digest()
    bundle = f"teleop_physics_{digest[:16]}"
    # a held folder: one an interrupt leaves half removed, the next build or run removes
    tmp, hold = held_folder("teleop_build_")
    try:
        with _builder_imports(bundle, digest):
            _build_in(Path(tmp), paths, digest, bundle)
    finally:
        release_folder(tmp, hold)
    info = {"digest": digest, "pythonfmu": _pythonfmu_version(), "bundle": bundle,
            "fmus": {name: p.name for name, p in paths.items()},
            "sha256": {name: _file_digest(p) for name, p in paths.items()}}
    # written last: a build another process interrupts is never taken for current
    _replace_all({out / INFO: (json.dumps(info, indent=2) + "\n").encode()})


def _build_in(tmp: Path, paths: dict[str, Path], digest: str, bundle: str) -> None:
    """Stage the bundle and the scripts in ``tmp``, build the FMUs there, and replace those at
    ``paths`` with them, all together."""
    from pythonfmu import FmuBuilder
    src = tmp / "src"
    pkg = src / bundle
    pkg.mkdir(parents=True)
    for d in _physics_dirs():
        shutil.copytree(d, pkg / d.name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for name in BUNDLED:
        shutil.copy2(HERE / name, pkg / name)
    (pkg / "__init__.py").write_text(
        f'"""Physics of ipc-teleop bundled into an FMU (sources {digest[:16]})."""\n'
        "from . import channel, master_slave, parameters, pythonfmu07, support\n")
    staged = tmp / "fmus"
    staged.mkdir()
    for name, script in SCRIPTS.items():
        text = (HERE / script).read_text()
        if text.count("\nBUNDLE = None\n") != 1:
            raise RuntimeError(f"{script} must set BUNDLE = None exactly once")
        staged_script = src / script_module(script, digest)
        staged_script.write_text(text.replace("\nBUNDLE = None\n", f"\nBUNDLE = {bundle!r}\n"))
        with _temporary_files_in(tmp):
            FmuBuilder.build_FMU(staged_script, dest=staged / f"{name}.fmu", project_files=[pkg], **OPTIONS)
    _replace_all({path: (staged / f"{name}.fmu").read_bytes() for name, path in paths.items()})


@contextmanager
def _temporary_files_in(folder: Path):
    """PythonFMU's builder makes its own temporary folder (``pythonfmu_*``) in the default
    place, which a build killed there left for good: while it runs, the default is the
    build's held folder, which the next build or run removes if this one is killed."""
    before = tempfile.tempdir
    tempfile.tempdir = str(folder)
    try:
        yield
    finally:
        tempfile.tempdir = before


@contextmanager
def _builder_imports(bundle: str, digest: str):
    """The imports of PythonFMU's builder, which imports the scripts, and through them the
    bundle and pythonfmu, in this process, and leaves them behind: they are dropped after
    the block, so that an FMU loaded later imports its own copies.

    An FMU run in this process before may have imported the copy of pythonfmu it carries,
    which has no binaries (the builder packs those it finds beside its own file: an FMU built
    by that copy would load nowhere), and the bundle and scripts on it. Those are set aside
    while the block runs, the installed pythonfmu imported instead, and put back after it for
    the FMUs still loaded."""
    scripts = {Path(script_module(s, digest)).stem for s in SCRIPTS.values()}

    def built(name):
        return name.split(".")[0] in {bundle, *scripts}

    carried = sys.modules.get("pythonfmu")
    aside = {}
    if carried is not None and not (Path(carried.__file__).parent / "resources" / "binaries").is_dir():
        aside = {n: m for n, m in sys.modules.items() if built(n) or n.split(".")[0] == "pythonfmu"}
        for name in aside:
            del sys.modules[name]
    known, path_before = set(sys.modules), list(sys.path)
    if aside:
        sys.path.insert(0, str(distribution("pythonfmu").locate_file("")))
    try:
        yield
    finally:
        for name in set(sys.modules) - known:
            if built(name) or (aside and name.split(".")[0] == "pythonfmu"):
                del sys.modules[name]
        sys.path[:] = path_before
        sys.modules.update(aside)


def fmu_dir() -> Path:
    """Where ``teleop run`` keeps the FMUs it builds on first use: ``$TELEOP_FMU_CACHE``, or
    ``~/.cache/ipc-teleop/fmus/<digest of the sources>`` (``$XDG_CACHE_HOME`` honoured), so
    that a change of the sources builds anew and never reuses a stale FMU."""
    base = os.environ.get("TELEOP_FMU_CACHE")
    if base:
        return Path(base)
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "ipc-teleop" / "fmus" / source_digest()[:16]
