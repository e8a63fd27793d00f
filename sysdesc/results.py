"""Result files: CSV in the FMI cross-check layout, with a JSON sidecar of metadata.

The layout is fmpy's (``fmpy.util.write_csv``): comma separated, time first, quoted header
``component.variable``, no units row, each number as Python prints it (the shortest text
that reads back to the same double); a test holds the two byte for byte. fmpy's writer needs
the whole result in memory and formats it cell by cell, so a run writes through
:class:`ResultFile` instead, in chunks as it goes: an hour of simulated time streams to disk
in constant memory. The CSV and the JSON are written under temporary names beside their
targets and renamed only when both are complete, so a failed run leaves nothing.
"""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np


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


class ResultFile:
    """A result CSV written as the run goes: ``write(rows)`` appends a block of rows;
    ``commit(meta)`` writes the JSON and renames both into place; ``abort()`` (or leaving a
    ``with`` block by an exception) removes what was written."""

    def __init__(self, path: str | os.PathLike, names):
        self.path = Path(path)
        self.names = tuple(names)
        self.rows = 0
        self.done = False
        self._files = atomic_files(sidecar_path(self.path), self.path)
        self._json, self._csv = self._files.__enter__()
        self._out = open(self._csv, "w", newline="")
        self._out.write(",".join(f'"{n}"' for n in self.names) + "\n")

    def write(self, block: np.ndarray) -> None:
        out = self._out
        for row in block.tolist():
            out.write(",".join(map(repr, row)) + "\n")
        self.rows += len(block)

    def commit(self, meta: dict) -> Path:
        self.done = True
        self._out.close()
        with open(self._json, "w") as f:
            json.dump(meta, f, indent=2, sort_keys=True)
            f.write("\n")
        self._files.__exit__(None, None, None)
        return self.path

    def abort(self) -> None:
        if self.done:
            return
        self.done = True
        if not self._out.closed:
            self._out.close()
        try:
            self._files.__exit__(RuntimeError, RuntimeError("aborted"), None)
        except RuntimeError:
            pass

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        if kind is not None:
            self.abort()


class Recorder:
    """Rows of a run, kept in a block of ``block`` rows: handed to ``sink`` (a ResultFile)
    whenever the block is full, or kept in memory when there is no sink."""

    def __init__(self, names, rows_hint: int, sink: ResultFile | None = None, block: int = 4096):
        self.width = len(names)
        self.sink = sink
        size = min(rows_hint, block) if sink is not None else rows_hint
        self.block = np.empty((max(1, size), self.width))
        self.n = 0
        self.rows = 0
        self.kept = []

    def add(self, values) -> None:
        if self.n == len(self.block):
            self._flush()
        self.block[self.n] = values
        self.n += 1
        self.rows += 1

    def _flush(self):
        if self.sink is not None:
            self.sink.write(self.block[:self.n])
        else:
            self.kept.append(self.block[:self.n].copy())
        self.n = 0

    def finish(self):
        """All rows (in memory) or None (streamed to the sink)."""
        self._flush()
        if self.sink is not None:
            return None
        return np.concatenate(self.kept) if self.kept else np.empty((0, self.width))


def write_result(path: str | os.PathLike, result) -> Path:
    """Write an in-memory ``result`` (an engine Result) to ``path`` and its metadata beside it."""
    sink = ResultFile(path, result.names)
    try:
        sink.write(result.data)
    except BaseException:
        sink.abort()
        raise
    return sink.commit(result.meta)
