"""Comparing a result with a reference: fmpy's tolerance band (``validate_result``, the FMI
cross-check rule) and the largest absolute error per column."""

from __future__ import annotations

import numpy as np
from fmpy.util import read_csv, validate_result, validate_signal


class CompareError(ValueError):
    """A file that cannot be compared: names the file and what is wrong."""


def _read(path):
    try:
        data = read_csv(path)
    except Exception as e:
        raise CompareError(f"{path}: not a result CSV ({type(e).__name__}: {e})") from None
    if data.dtype.names is None or data.dtype.names[0] != "time" or data.size < 2:
        raise CompareError(f"{path}: not a result CSV (time first, at least two rows)")
    return data


def compare(result_path, reference_path, columns=None, tolerance=None):
    """Rows of (column, max |error|, fraction outside the band, passed) and whether all passed.

    A column passes when no point of the result leaves fmpy's band around the reference
    and, if ``tolerance`` is given, its max |error| is at most that.

    The error is taken at the reference's times within the result's time span, the result
    interpolated linearly there."""
    res, ref = _read(result_path), _read(reference_path)
    shared = [n for n in ref.dtype.names[1:] if n in res.dtype.names]
    if columns:
        missing = [c for c in columns if c not in shared]
        if missing:
            raise CompareError(f"column {missing[0]!r} is not in both {result_path} and {reference_path}")
        shared = list(columns)
    if not shared:
        raise CompareError(f"{result_path} and {reference_path} share no column")
    t, t_ref = res["time"], np.array(ref["time"], dtype=float)
    inside = (t_ref >= t[0]) & (t_ref <= t[-1])
    rows = []
    for name in shared:
        y, y_ref = np.asarray(res[name], float), np.asarray(ref[name], float)
        _, _, _, outside = validate_signal(t=t, y=y, t_ref=t_ref.copy(), y_ref=y_ref)
        err = np.abs(np.interp(t_ref[inside], t, y) - y_ref[inside]).max() if inside.any() else float("nan")
        fraction = float(np.sum(outside)) / len(outside)
        ok = fraction == 0.0 and (tolerance is None or err <= tolerance)
        rows.append((name, float(err), fraction, ok))
    overall = validate_result(res[["time"] + shared], ref)
    return rows, overall == 0 and all(r[3] for r in rows)


def format_table(rows) -> str:
    width = max(len("column"), *(len(r[0]) for r in rows))
    lines = [f"{'column':<{width}}  {'max |error|':>12}  {'outside band':>12}  result"]
    for name, err, fraction, ok in rows:
        lines.append(f"{name:<{width}}  {err:12.3e}  {100 * fraction:11.1f}%  {'pass' if ok else 'FAIL'}")
    passed = sum(r[3] for r in rows)
    lines.append(f"{passed} of {len(rows)} columns pass")
    return "\n".join(lines)
