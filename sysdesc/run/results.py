"""Results: the :class:`Result` of a run, and result files — CSV in the FMI cross-check
layout with a JSON sidecar of metadata.

The layout is fmpy's (``fmpy.util.write_csv``): comma separated, time first, quoted header
``component.variable``, no units row, each number as Python prints it (the shortest text
that reads back to the same double); a test holds the two byte for byte. fmpy's writer needs
the whole result in memory and formats it cell by cell, so a run writes through
:class:`ResultFile` instead, in blocks as it goes: an hour of simulated time streams to
disk in constant memory. The CSV and the JSON are written under temporary names beside
their targets and renamed only when both are complete, so a failed run leaves nothing.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Sequence

import numpy as np

from channel.delay import cut, table_problem

from ..description.ssp import column_problem
from ..errors import InputError

if TYPE_CHECKING:
    import pandas as pd
from ..files import atomic_files, input_file, output_path, strict_json

BLOCK_ROWS = 4096          # rows a streamed run keeps in memory before writing them


def sidecar_path(csv_path: str | os.PathLike) -> Path:
    """The metadata file that goes with a result: ``run.csv`` → ``run.json``, beside the file
    a symbolic link names (the CSV is written through the link, and its JSON goes with it)."""
    path = Path(csv_path)
    if os.path.islink(path):
        path = Path(os.path.realpath(path))
    return path.with_suffix(".json")


class Result:
    """The outcome of a run: named columns over time, and what ran.

    Parameters
    ----------
    names : tuple of str
        Column names, ``time`` first, then ``component.variable``.
    data : numpy.ndarray, optional
        Rows × columns, SI units. Omitted when the rows were streamed to ``path``: they are
        read back from there when first asked for.
    meta : dict
        What ran: engine, step, parameters, delays, wall time, versions (the JSON sidecar).
    path : path-like, optional
        The CSV the rows were written to.

    Examples
    --------
    >>> import sysdesc
    >>> r = sysdesc.run_python("free_space", stop_time=0.01)
    >>> r.names[:3]
    ('time', 'master.ee_x', 'master.ee_y')
    >>> float(r["time"][-1])
    0.01
    >>> r.to_pandas().shape
    (11, 24)
    """

    def __init__(self, names, data: np.ndarray | None = None, meta: dict | None = None, path=None):
        self.names = tuple(names)
        self.meta = dict(meta or {})
        self.path = Path(path) if path is not None else None
        if data is None and self.path is None:
            raise ValueError("a Result needs its data or the path of the file holding them")
        if data is not None:
            try:
                # doubles: integers viewed as such by structured() were other numbers
                data = np.asarray(data, dtype=np.float64)
            except (ValueError, TypeError) as e:  # ragged rows, text
                raise InputError(f"a Result's data are rows of numbers, one a column ({e})") from None
            if data.size == 0:
                data = data.reshape(0, len(self.names))
            if data.ndim != 2 or data.shape[1] != len(self.names):
                raise InputError(f"a Result's data are rows of {len(self.names)} numbers, one for each of its "
                                 f"names, not an array of shape {data.shape}")
        self._data = data
        # the file read back, wherever the process is when it is (a relative out= and a chdir)
        self._file = self.path.absolute() if self.path is not None else None
        # the file a streamed run wrote, as it was then: another run may write the same path
        self._written = _identity(self._file) if data is None else None

    @property
    def data(self) -> np.ndarray:
        """Rows × columns [SI units], read from :attr:`path` on first use after a streamed run.

        Raises
        ------
        InputError
            When the file is no longer the one the run wrote (written again since, by another
            run to the same ``out``, or removed).
        """
        if self._data is None:
            if _identity(self._file) != self._written:
                raise InputError(f"{self.path} is no longer the file this run wrote (written again since, or "
                                 "removed): its rows are not this result's; give each run its own out=")
            self._data = read_result(self._file).data
        return self._data

    def __getitem__(self, name: str) -> np.ndarray:
        # the lookup alone: reading .data may refuse (a streamed file written again since),
        # an InputError, which is a ValueError too and is no missing column
        try:
            i = self.names.index(name)
        except ValueError:
            raise KeyError(f"the result has no column {name!r}") from None
        return self.data[:, i]

    def __contains__(self, name: str) -> bool:
        return name in self.names

    def structured(self) -> np.ndarray:
        """The rows as a structured array, the form fmpy's ``write_csv`` and
        ``validate_result`` take."""
        dtype = np.dtype([(n, np.float64) for n in self.names])
        return np.ascontiguousarray(self.data).view(dtype).reshape(-1)

    def to_pandas(self) -> "pd.DataFrame":
        """The rows as a pandas DataFrame, one column a name, ``time`` included."""
        import pandas as pd
        return pd.DataFrame(self.data, columns=list(self.names))

    def plot(self, out: str | os.PathLike | None = None) -> object:
        """The figure of this result's task (see :func:`sysdesc.plot_result`); written to
        ``out`` when given, returned as a matplotlib Figure otherwise."""
        if _PLOTTER is None:
            raise RuntimeError("plotting needs sysdesc.tools.plot: import it, or use sysdesc.plot_result")
        return _PLOTTER(self, out)

    def __repr__(self):
        rows = "streamed" if self._data is None else f"{len(self._data)} rows"
        return f"<Result {self.meta.get('scenario') or self.meta.get('system', '')}: {len(self.names)} columns, {rows}>"


def _identity(path):
    """What tells one file at ``path`` from another written there later (None: no file)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


# the tools layer registers its figure writer here, so that a Result can draw itself
# without the running layer importing the tools above it
_PLOTTER = None


def register_plotter(function: Callable) -> None:
    """Install the function behind :meth:`Result.plot` (done by ``sysdesc.tools.plot``)."""
    global _PLOTTER
    _PLOTTER = function


def read_result(path: str | os.PathLike) -> Result:
    """Read a result CSV (and its JSON sidecar, when there is one).

    Parameters
    ----------
    path : str or os.PathLike
        A CSV in the cross-check layout, as ``teleop run`` writes it.

    Returns
    -------
    Result

    Raises
    ------
    InputError
        When the file is missing or cannot be read, or is not a result CSV (too large to
        read whole, no table fmpy reads, a first column other than time, or a time that is
        not finite or goes backwards).
    """
    return table_result(checked_table(path), path)


def table_result(table: np.ndarray, path: str | os.PathLike) -> Result:
    """The Result of a CSV's rows read as :func:`checked_table` reads them, with its sidecar's
    metadata; InputError for a sidecar of another row count."""
    names = table.dtype.names
    data = np.column_stack([np.asarray(table[n], dtype=float) for n in names]).reshape(len(table), len(names))
    meta = read_sidecar(path)
    rows = meta.get("rows")
    if isinstance(rows, int) and not isinstance(rows, bool) and rows != len(data):
        # another run's sidecar, or the pair caught between its two renames
        raise InputError(f"{sidecar_path(path)} says {rows} rows and {path} has {len(data)}: it is not this "
                         "result's sidecar")
    return Result(names, data, meta, Path(path))


MAX_TABLE_BYTES = 1 << 30         # a result CSV read whole: about 5 GiB of memory
MAX_COLUMNS = 10_000              # of a result CSV: this project's have 24 to 33, an archive's one an output
MAX_HEADER_BYTES = 1 << 20        # of a result CSV's header line


def checked_table(path: str | os.PathLike) -> np.ndarray:
    """Read a result CSV as a structured array (fmpy's ``read_csv``), one field a column,
    ``time`` first, refusing what is no result.

    Raises
    ------
    InputError
        For a missing file, one of more than ``MAX_TABLE_BYTES``, one fmpy cannot read (why
        it has no table's shape, when that is why), one whose first column is not time, or
        whose time is not finite or goes backwards (equal times, an event's two sides, are
        allowed), or that cannot be read (an I/O error).
    """
    path = input_file(path)
    try:
        return _read_table(path)
    except OSError as e:
        # a regular file whose reading fails (/proc/self/mem): the file named, bad input
        raise InputError(table_problem(path, e)) from None


def _read_table(path: Path) -> np.ndarray:
    from fmpy.util import read_csv
    size = os.path.getsize(path)
    if size > MAX_TABLE_BYTES:
        # read whole, a CSV takes about five times its size in memory
        raise InputError(f"{path}: {size / 2**30:.1f} GiB; results are read whole, up to "
                         f"{MAX_TABLE_BYTES >> 30} GiB (millions of rows): record less often (--output-interval)")
    head = _header_line(path)
    if head is None:
        raise InputError(f"{path}: its header is longer than {MAX_HEADER_BYTES >> 20} MiB; a result's "
                         f"{MAX_COLUMNS} columns at most take less")
    if head.count(b",") + 1 > MAX_COLUMNS:
        # each costs a field of the array and a comparison or line of its own: 2·10⁶ columns
        # of three rows (25 MB) took over 1.8 GB and minutes
        raise InputError(f"{path}: more than {MAX_COLUMNS} columns in its header; a result has at most "
                         f"{MAX_COLUMNS}")
    try:
        data = read_csv(str(path))
    except Exception as e:
        raise InputError(f"{path}: not a result CSV ({_shape_problem(path) or f'{type(e).__name__}: {e}'})") from None
    _check_header(path, head)
    if data.dtype.names is None or data.dtype.names[0] != "time":
        first = repr(data.dtype.names[0]) if data.dtype.names else "none"
        bom = " (a byte-order mark before it)" if data.dtype.names and data.dtype.names[0].startswith("\ufeff") else ""
        raise InputError(f"{path}: not a result CSV: its first column is {cut(first, 160)}{bom}, not time")
    t = np.atleast_1d(np.asarray(data["time"], dtype=float))
    if not np.all(np.isfinite(t)):
        raise InputError(f"{path}: its time column holds a value that is not a finite number")
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        raise InputError(f"{path}: time goes backwards at row {back[0] + 2} ({t[back[0]]:g} s, then {t[back[0] + 1]:g} s)")
    return np.atleast_1d(data)


def _check_header(path, head: bytes) -> None:
    """Refuse a header (``head``, the file's first line) whose names fmpy's reader would not
    keep: an empty one (named ``f1`` by numpy) or a quoted one holding a comma (split in two,
    the columns after it shifted: the CSV of FMI results quotes nothing)."""
    header = next(csv.reader([head.decode(errors="replace").rstrip("\r\n")]), [])
    for i, name in enumerate(header, 1):
        if not name.strip():
            raise InputError(f"{path}: not a result CSV: column {i} of its header has no name")
        if "," in name:
            raise InputError(f"{path}: not a result CSV: column {i} of its header, {cut(repr(name), 80)}, holds a "
                             "comma, which the CSV of FMI results cannot quote")


def _header_line(path) -> bytes | None:
    """A CSV's first line, or None for one longer than MAX_HEADER_BYTES (20 000 columns of
    long names count fewer commas in its first MiB than they are)."""
    with open(path, "rb") as f:
        head = f.readline(MAX_HEADER_BYTES + 1)
    return None if len(head) > MAX_HEADER_BYTES else head


def _shape_problem(path) -> str | None:
    """Why a CSV fmpy could not read has no table's shape (read again only on that failure):
    empty, a header and no rows, or a row of another number of fields than the header's;
    None otherwise."""
    import csv
    try:
        with open(path, newline="", encoding="utf-8", errors="replace") as f:
            rows = csv.reader(f)
            header = next(rows, None)
            if not header:
                return "it is empty: no header, no rows"
            n = 1
            for n, row in enumerate(rows, start=2):
                if len(row) != len(header):
                    return f"line {n} has {len(row)} fields and the header {len(header)}"
            if n == 1:
                return "a header and no rows"
    except (OSError, csv.Error):
        return None
    return None


def read_sidecar(path: str | os.PathLike) -> dict:
    """The metadata in a result CSV's JSON sidecar ({} when there is none).

    Raises
    ------
    InputError
        For a sidecar that cannot be read or is not a JSON object (it used to be dropped
        without a word, or to fail later on a list's missing keys).
    """
    side = sidecar_path(path)
    if not side.is_file():
        if os.path.lexists(side):                # a folder, a FIFO, /dev/zero: not to be read, nor dropped unsaid
            raise InputError(f"{side}: not a regular file; a result's metadata is a JSON file beside it")
        return {}
    try:
        meta = json.loads(side.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise InputError(f"{side}: not a JSON file of metadata ({e})") from None
    except RecursionError:
        raise InputError(f"{side}: not a JSON file of metadata (nested too deeply)") from None
    if not isinstance(meta, dict):
        raise InputError(f"{side}: not a JSON object of metadata, but a {type(meta).__name__}")
    return meta


class ResultFile:
    """A result CSV written as the run goes.

    ``write(rows)`` appends a block of rows; ``commit(meta)`` writes the JSON and renames
    both into place; ``abort()`` (or leaving a ``with`` block by an exception) removes what
    was written.
    """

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
        try:
            for row in block.tolist():
                out.write(",".join(map(repr, row)) + "\n")
        except OSError as e:
            raise self._failed(e, self.path) from None
        self.rows += len(block)

    def commit(self, meta: dict) -> Path:
        self.done = True
        try:
            self._out.close()
        except OSError as e:
            raise self._failed(e, self.path) from None
        try:
            with open(self._json, "w") as f:
                json.dump(strict_json(meta), f, indent=2, sort_keys=True, allow_nan=False)
                f.write("\n")
        except OSError as e:
            raise self._failed(e, sidecar_path(self.path)) from None
        self._files.__exit__(None, None, None)
        return self.path

    def _failed(self, error: OSError, path: Path) -> OSError:
        """The error of writing, named by the output it was for (a full disk named no file,
        the temporary one being written is no name a user knows); what was written goes."""
        self.done = False
        self.abort()
        return OSError(error.errno, error.strerror or str(error), str(path))

    def abort(self) -> None:
        if self.done:
            return
        self.done = True
        if not self._out.closed:
            try:
                self._out.close()
            except OSError:                  # a full disk fails the flush: the file goes anyway
                pass
        try:
            self._files.__exit__(RuntimeError, RuntimeError("aborted"), None)
        except RuntimeError:
            pass

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        if kind is not None:
            self.abort()


def zeroed_column(delay_column: str) -> str:
    """The count of steps that got zero on the way of ``delay_column`` (channel.delay_to_X)."""
    return delay_column.replace("delay_to", "zeroed_to")


def zeroed_rows(zeroed: np.ndarray, before: float) -> np.ndarray:
    """Whether each row is a step the side got zero at, for want of a fresh sample (missing =
    zero): where the count ``zeroed`` grew, from ``before``, its value at the row before."""
    return np.diff(zeroed, prepend=before) > 0


def spread(low: float, total: float, high: float, n: int) -> dict:
    """min, mean and max of ``n`` values of sum ``total`` between ``low`` and ``high``: the
    mean held within them (a sum of delays near 1e308 overflows, and rounding can pass the
    largest)."""
    return {"min": low, "mean": min(max(total / n, low), high), "max": high}


def delivered(values: np.ndarray, zeroed: np.ndarray | None = None, before: float = 0.0) -> np.ndarray:
    """The values of a delay column that are delays of a wave delivered [s]: not a 0, none
    known (a network's column before its first packet that was not lost; a delay is at least
    a step), nor one at a row that got zero (:func:`zeroed_rows`), the last sample's age."""
    keep = values != 0.0
    if zeroed is not None:
        keep &= ~zeroed_rows(zeroed, before)
    return values[keep]


def _index(names: list, name: str) -> int | None:
    return names.index(name) if name in names else None


class Recorder:
    """Rows of a run, kept in a block of at most ``block`` rows: handed to ``sink`` (a
    ResultFile) whenever the block is full, or kept in memory when there is no sink."""

    def __init__(self, names, rows_hint: int, sink: ResultFile | None = None, block: int = BLOCK_ROWS,
                 summarise=()):
        self.width = len(names)
        self.sink = sink
        # running min, sum, max and count of delay columns, from the second row on, of the
        # delays of waves delivered (:func:`delivered`), each gated by its way's zeroed count
        names = list(names)
        self._summarised = [(name, names.index(name), _index(names, zeroed_column(name)))
                            for name in summarise if name in names]
        self._stats = {name: [math.inf, 0.0, -math.inf, 0] for name, *_ in self._summarised}
        self._before = {name: 0.0 for name, *_ in self._summarised}    # the gate at the row before
        size = min(rows_hint, block) if sink is not None else rows_hint
        self.block = np.empty((max(1, size), self.width))
        self.n = 0
        self.rows = 0
        self.kept = []
        self.last = None                  # the newest row

    def add(self, values: Sequence[float]) -> None:
        if self.n == len(self.block):
            self._flush()
        self.block[self.n] = values
        self.last = values
        self.n += 1
        self.rows += 1

    def _flush(self):
        first = 1 if self.rows == self.n else 0         # this block holds the run's first row
        for name, i, gate in self._summarised:
            zeroed, before = None, 0.0
            if gate is not None and self.n:
                before = self.block[0, gate] if first else self._before[name]
                zeroed, self._before[name] = self.block[first:self.n, gate], self.block[self.n - 1, gate]
            values = delivered(self.block[first:self.n, i], zeroed, before)
            if len(values):
                st = self._stats[name]
                st[0], st[1] = min(st[0], float(values.min())), st[1] + float(values.sum())
                st[2], st[3] = max(st[2], float(values.max())), st[3] + len(values)
        if self.sink is not None:
            self.sink.write(self.block[:self.n])
        else:
            self.kept.append(self.block[:self.n].copy())
        self.n = 0

    def summary(self) -> dict:
        """min, mean and max of each summarised column over the rows after the first, of the
        waves delivered (:func:`delivered`)."""
        return {name: spread(*st) for name, st in self._stats.items() if st[3]}

    def finish(self) -> np.ndarray | None:
        """All rows (in memory) or None (streamed to the sink)."""
        self._flush()
        if self.sink is not None:
            return None
        return np.concatenate(self.kept) if self.kept else np.empty((0, self.width))


def check_columns(names) -> None:
    """InputError for result columns after ``time`` that a CSV cannot carry (see
    :func:`~sysdesc.description.ssp.column_problem`) or that appear twice."""
    seen = set()
    for name in names[1:]:
        problem = (column_problem(name) if isinstance(name, str) else "is not a string") or (
            "appears twice" if name in seen else None)
        if problem:
            raise InputError(f"result column {name!r} {problem}")
        seen.add(name)


def _check_writable(result) -> None:
    """InputError for a result :func:`write_result` would write and :func:`read_result` refuse."""
    if not isinstance(result, Result):
        raise InputError(f"write_result needs a Result (run_python, simulate, read_result), not {type(result).__name__}")
    names = result.names
    if not names or names[0] != "time":
        raise InputError(f"a result's first column is time, not {cut(repr(names[0]) if names else 'none')}")
    check_columns(names)
    data = result.data
    if data.ndim != 2 or data.shape[1] != len(names) or not len(data) or data.dtype.kind not in "fiu":
        raise InputError(f"a result's data are rows of {len(names)} numbers, one a column, not an array of "
                         f"shape {data.shape} and type {data.dtype}")
    t = data[:, 0].astype(float)
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise InputError("a result's time must be finite and never go backwards")
    rows = result.meta.get("rows")
    if rows is not None and rows != len(data):
        raise InputError(f"the result's metadata says {cut(repr(rows))} rows and its data hold {len(data)}")
    try:
        json.dumps(strict_json(result.meta), allow_nan=False)
    except (TypeError, ValueError, RecursionError) as e:
        raise InputError(f"a result's metadata must be JSON ({cut(str(e))})") from None


def write_result(path: str | os.PathLike, result: Result) -> Path:
    """Write ``result`` to ``path`` (CSV) and its metadata beside it (JSON), atomically.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV to write; the JSON goes beside it, ``.json`` for ``.csv``.
    result : Result

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    InputError
        For what :func:`read_result` would refuse to read back: no Result, names that are not
        ``time`` first and then unique result columns, data that are not one finite, never
        decreasing time and one column a name, or metadata that is not JSON or counts other
        rows; nothing is written then.
    """
    _check_writable(result)
    sink = ResultFile(output_path(path, "path"), result.names)
    try:
        sink.write(result.data)
    except BaseException:
        sink.abort()
        raise
    return sink.commit(result.meta)
