"""Result files: CSV in the FMI cross-check layout, with a JSON sidecar of metadata.

The CSV is written by fmpy's own writer (comma separated, time first, quoted header
``component.variable``, no units row). Both files are written under temporary names beside
their targets and renamed only when both are complete, so a failed run leaves nothing.
"""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

from fmpy.util import write_csv


def sidecar_path(csv_path: str | os.PathLike) -> Path:
    """The metadata file that goes with a result: ``run.csv`` → ``run.json``."""
    return Path(csv_path).with_suffix(".json")


@contextmanager
def atomic_files(*paths):
    """Temporary files beside each of ``paths``, renamed onto them (last path last) only when
    the block completes; removed otherwise. Yields their names in the same order."""
    targets = [Path(p) for p in paths]
    for t in targets:
        folder = t.parent if str(t.parent) else Path(".")
        if not folder.is_dir():
            raise FileNotFoundError(f"output folder {str(folder)!r} does not exist")
    mask = os.umask(0)
    os.umask(mask)
    temps = []
    try:
        for t in targets:
            fd, tmp = tempfile.mkstemp(prefix=f".{t.name}.", suffix=".tmp", dir=t.parent if str(t.parent) else ".")
            os.close(fd)
            os.chmod(tmp, 0o666 & ~mask)      # mkstemp makes 0600 files; these are ordinary ones
            temps.append(tmp)
        yield temps
        for tmp, t in zip(temps, targets):
            os.replace(tmp, t)
        temps.clear()
    finally:
        for tmp in temps:
            Path(tmp).unlink(missing_ok=True)


def write_result(path: str | os.PathLike, result) -> Path:
    """Write ``result`` (an engine Result) to ``path`` and its metadata beside it, atomically."""
    path = Path(path)
    with atomic_files(sidecar_path(path), path) as (tmp_json, tmp_csv):
        write_csv(tmp_csv, result.structured())
        with open(tmp_json, "w") as f:
            json.dump(result.meta, f, indent=2, sort_keys=True)
            f.write("\n")
    return path
