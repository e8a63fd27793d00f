"""Build MasterSide.fmu, SlaveSide.fmu and Channel.fmu with PythonFMU.

Each FMU carries a private copy of the physics (``master_slave``, ``channel`` and
``fmus/parameters.py``, ``fmus/pythonfmu07.py``, ``fmus/support.py``) as one package named after the digest of the sources,
``teleop_physics_<digest>``, and its script is told that name. So an FMU runs on its own in
another Python host, two builds of different sources can run in one process, and an FMU
never imports, nor replaces, the ``master_slave`` of an installed copy of the project.
A build is skipped when the folder already holds the FMUs of the same digest.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from importlib.metadata import version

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
    files = [(f"fmus/{p.name}", p) for p in [HERE / m for m in BUNDLED] + [HERE / s for s in SCRIPTS.values()]]
    for d in _physics_dirs():
        files += [(f"{d.name}/{p.name}", p) for p in sorted(d.glob("*.py"))]
    return files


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
    except (OSError, ValueError):
        return False
    paths = fmu_paths(out)
    # the FMUs' own digests too: a file damaged or replaced since the build is not current
    files = info.get("sha256") or {}
    return (info.get("digest") == source_digest()
            and all(p.is_file() and files.get(name) == _file_digest(p) for name, p in paths.items()))


def _file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _replace_atomically(path: Path, data: bytes) -> None:
    """Write ``path`` through a uniquely named temporary file, so that processes building at
    the same time (the workers of a sweep) never see, or make, a half-written file."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def build_fmus(out_dir: str | os.PathLike = DEFAULT_DIR, force: bool = False) -> dict[str, Path]:
    """Build the three FMUs into ``out_dir`` unless they are current; return their paths."""
    out = Path(out_dir)
    paths = fmu_paths(out)
    if not force and is_current(out):
        return paths
    from pythonfmu import FmuBuilder
    out.mkdir(parents=True, exist_ok=True)
    digest = source_digest()
    bundle = f"teleop_physics_{digest[:16]}"
    known = set(sys.modules)
    path_before = list(sys.path)
    with tempfile.TemporaryDirectory(prefix="teleop_build_") as tmp:
        src = Path(tmp) / "src"
        pkg = src / bundle
        pkg.mkdir(parents=True)
        for d in _physics_dirs():
            shutil.copytree(d, pkg / d.name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        for name in BUNDLED:
            shutil.copy2(HERE / name, pkg / name)
        (pkg / "__init__.py").write_text(
            f'"""Physics of ipc-teleop bundled into an FMU (sources {digest[:16]})."""\n'
            "from . import channel, master_slave, parameters, pythonfmu07, support\n")
        staged = Path(tmp) / "fmus"
        staged.mkdir()
        for name, script in SCRIPTS.items():
            text = (HERE / script).read_text()
            if text.count("\nBUNDLE = None\n") != 1:
                raise RuntimeError(f"{script} must set BUNDLE = None exactly once")
            (src / script).write_text(text.replace("\nBUNDLE = None\n", f"\nBUNDLE = {bundle!r}\n"))
            FmuBuilder.build_FMU(src / script, dest=staged / f"{name}.fmu",
                                           project_files=[pkg], **OPTIONS)
        for name, path in paths.items():
            _replace_atomically(path, (staged / f"{name}.fmu").read_bytes())
    # PythonFMU's builder imports the scripts in this process and leaves them, and their
    # folder, behind; an FMU loaded later in this process must import its own copy.
    for mod in set(sys.modules) - known:
        if mod.startswith(bundle) or mod in {Path(s).stem for s in SCRIPTS.values()}:
            del sys.modules[mod]
    sys.path[:] = path_before
    info = {"digest": digest, "pythonfmu": _pythonfmu_version(), "bundle": bundle,
            "fmus": {name: p.name for name, p in paths.items()},
            "sha256": {name: _file_digest(p) for name, p in paths.items()}}
    # written last: a build another process interrupts is never taken for current
    _replace_atomically(out / INFO, (json.dumps(info, indent=2) + "\n").encode())
    return paths


def fmu_dir() -> Path:
    """Where ``teleop run`` keeps the FMUs it builds on first use: ``$TELEOP_FMU_CACHE``, or
    ``~/.cache/ipc-teleop/fmus/<digest of the sources>`` (``$XDG_CACHE_HOME`` honoured), so
    that a change of the sources builds anew and never reuses a stale FMU."""
    base = os.environ.get("TELEOP_FMU_CACHE")
    if base:
        return Path(base)
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "ipc-teleop" / "fmus" / source_digest()[:16]
