"""Result files: CSV in the FMI cross-check layout, with a JSON sidecar of metadata.

The CSV is written by fmpy's own writer (comma separated, time first, quoted header
``component.variable``, no units row). Both files are written under temporary names beside
their targets and renamed only when both are complete, so a failed run leaves nothing.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from fmpy.util import write_csv


def sidecar_path(csv_path: str | os.PathLike) -> Path:
    """The metadata file that goes with a result: ``run.csv`` → ``run.json``."""
    return Path(csv_path).with_suffix(".json")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_result(path: str | os.PathLike, result) -> Path:
    """Write ``result`` (an engine Result) to ``path`` and its metadata beside it, atomically."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(f"output folder {str(folder)!r} does not exist")
    temps = []
    mode = 0o666 & ~_umask()   # mkstemp makes 0600 files; a result is an ordinary file
    try:
        fd, tmp_csv = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
        os.close(fd)
        temps.append(tmp_csv)
        write_csv(tmp_csv, result.structured())
        fd, tmp_json = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".json.tmp", dir=folder)
        temps.append(tmp_json)
        with os.fdopen(fd, "w") as f:
            json.dump(result.meta, f, indent=2, sort_keys=True)
            f.write("\n")
        for t in temps:
            os.chmod(t, mode)
        os.replace(tmp_json, sidecar_path(path))
        os.replace(tmp_csv, path)
        temps.clear()
    finally:
        for t in temps:
            try:
                os.unlink(t)
            except FileNotFoundError:
                pass
    return path
