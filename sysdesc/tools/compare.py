"""Comparing a result with a reference: fmpy's tolerance band (``validate_signal``, the FMI
cross-check rule) and the largest absolute error per column.

The band is fmpy's — the reference on 1000 points over its span, widened in time over a
window of 20 of them and by a tenth of its range — except that each point's limits are taken
over every sample of the reference in its window, not only over the 1000 resampled values.
fmpy's resampling steps over a peak narrower than its spacing, a thousandth of the span (0.1 s
of a 100 s run, longer than the handle's contact peaks), and its band then excludes the
reference itself: a file failed against itself.
"""

from __future__ import annotations

import numbers
import os

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from channel.delay import finite, shown

from ..errors import CompareError, InputError
from ..run.results import checked_table

# fmpy.util.validate_signal's num, dx and dy: points of the band, its width in time in points,
# its height as a fraction of the reference's range
BAND_POINTS, BAND_WIDTH, BAND_HEIGHT = 1000, 20, 0.1


@dataclass(frozen=True)
class ColumnComparison:
    """How one column of a result compares with the reference.

    Attributes
    ----------
    column : str
    max_error : float
        Largest |result − reference| at the reference's times within the result's span, the
        result interpolated linearly there [the column's unit].
    outside_band : float
        Fraction of the reference's samples where the result leaves fmpy's band.
    passed : bool
        Inside the band everywhere, and within the tolerance when one was given.
    failed : str
        Which test failed: ``band``, ``tolerance`` (both, comma separated), ``not finite``;
        empty when the column passed.
    tolerance : float or None
        The tolerance the column was held to.
    """

    column: str
    max_error: float
    outside_band: float
    passed: bool
    failed: str = ""
    tolerance: float | None = None

    def __bool__(self) -> bool:
        # `assert compare(...)` passed whatever the comparison found
        return self.passed


@dataclass(frozen=True)
class Comparison:
    """The comparison of a result with a reference: one :class:`ColumnComparison` a column,
    the reference's columns the result lacks (when no columns were chosen), and how the
    result falls short of the reference's time span (empty when it covers it). It passes
    when every column passes and nothing is missing or short: a run cut off, or missing a
    column, does not pass on what it has."""

    columns: tuple[ColumnComparison, ...]
    passed: bool
    missing: tuple[str, ...] = ()
    short: str = ""

    def __str__(self) -> str:
        return format_table(self)

    def __bool__(self) -> bool:
        """Whether it passed: ``assert compare(a, b)`` asserts it."""
        return self.passed


def read_table(path: str | os.PathLike) -> np.ndarray:
    """Read a result CSV as a structured array, refusing what cannot be compared or drawn:
    what :func:`~sysdesc.run.results.checked_table` refuses, and fewer than two rows.

    Raises
    ------
    CompareError
        For a file fmpy cannot read, one whose first column is not time, with fewer than
        two rows, or whose time is not finite or goes backwards (equal times, an event's
        two sides, are allowed).
    """
    try:
        data = checked_table(path)
    except InputError as e:
        raise CompareError(str(e)) from None
    if data.size < 2:
        raise CompareError(f"{path}: {data.size} row{'s' * (data.size != 1)} (a run of no step?): a comparison or "
                           "a figure needs at least two")
    return data


def compare(result_path: str | os.PathLike, reference_path: str | os.PathLike, columns: list[str] | None = None,
            tolerance: float | dict | None = None) -> Comparison:
    """Compare a result CSV with a reference CSV, column by column.

    Parameters
    ----------
    result_path, reference_path : path-like
        Result CSVs in the cross-check layout.
    columns : list of str, or str, optional
        The columns to compare (default: all the two files share; a str: that one); a
        column named twice is compared once.
    tolerance : float or dict, optional
        Also fail a column whose largest absolute error exceeds this [its unit]; a dict
        gives it per column, its key None for every other column.

    Notes
    -----
    fmpy's band alone is loose for teleoperation results: it widens the reference by a tenth
    of its range and by 2 % of its span in time, so Gauss–Seidel against Jacobi on
    ``obstacle`` passes it although ``slave.env_fx`` differs by 29 N at the impact. Give a
    tolerance to hold a column to a number.

    Like fmpy's band, the comparison is over the time the two files share: the band counts
    the result's samples inside the reference's span, the error the reference's samples
    inside the result's. Files whose time ranges do not overlap (by more than an instant),
    a reference without a sample in the result's span, or a result without one strictly
    inside the reference's (only its first and last times), have nothing to compare, and are
    refused rather than passed. A result that overlaps the reference but does not cover its
    span (to within half its sample spacing), or lacks some of its columns (unless
    ``columns`` chooses), is compared on what it has and fails.

    Returns
    -------
    Comparison

    Raises
    ------
    CompareError
        For a file that is not a result CSV, columns the two do not share, or time ranges
        that do not overlap (see the notes).
    """
    if isinstance(columns, str):
        columns = [columns]          # one column's name, not its letters ("column 'm' is not in both")
    res, ref = read_table(result_path), read_table(reference_path)
    have = set(res.dtype.names)
    shared = [n for n in ref.dtype.names[1:] if n in have]
    missing = () if columns else tuple(n for n in ref.dtype.names[1:] if n not in have)
    if columns:
        both = set(shared)
        if "time" in columns:
            raise CompareError("column 'time' is the axis every column is compared over, not a column to compare")
        absent = [c for c in columns if c not in both]
        if absent:
            raise CompareError(f"column {absent[0]!r} is not in both {result_path} and {reference_path}")
        shared = list(dict.fromkeys(columns))
    if not shared:
        raise CompareError(f"{result_path} and {reference_path} share no column")
    t, t_ref = np.asarray(res["time"], dtype=float), np.asarray(ref["time"], dtype=float)
    for path, times in ((result_path, t), (reference_path, t_ref)):
        if times[0] == times[-1]:
            raise CompareError(f"{path} covers one instant, {times[0]:g} s: a comparison is over a span of time")
    if not max(t[0], t_ref[0]) < min(t[-1], t_ref[-1]):
        raise CompareError(f"the time ranges do not overlap: {result_path} covers {t[0]:g} to {t[-1]:g} s, "
                           f"{reference_path} {t_ref[0]:g} to {t_ref[-1]:g} s")
    inside = (t_ref >= t[0]) & (t_ref <= t[-1])
    if not inside.any():
        raise CompareError(f"no time of {reference_path} lies within {result_path}'s {t[0]:g} to {t[-1]:g} s: "
                           "the largest error has nowhere to be measured")
    if not np.any((t > t_ref[0]) & (t < t_ref[-1])):
        # the band counts only those (as fmpy does): with none, it passed whatever the values
        raise CompareError(f"no time of {result_path} lies strictly within {reference_path}'s {t_ref[0]:g} to "
                           f"{t_ref[-1]:g} s: the band has no sample to test")
    rows = []
    per_column = tolerance if isinstance(tolerance, dict) else {None: tolerance}
    for key, tol in per_column.items():
        # as --tolerance refuses them: NaN held nothing, True held to 1, "x" failed in numpy
        if tol is not None and (isinstance(tol, bool) or not isinstance(tol, numbers.Real)
                                or not (tol >= 0 and finite(tol))):
            raise CompareError(f"tolerance{'' if key is None else ' for ' + str(key)} must be a non-negative "
                               f"number, not {shown(tol)}")
    unknown = [c for c in per_column if c is not None and c not in shared]
    if unknown:
        raise CompareError(f"--tolerance {unknown[0]}: not a column both files share")
    for name in shared:
        tol = per_column.get(name, per_column.get(None))
        rows.append(_compare_column(name, t, np.asarray(res[name], float), t_ref, np.asarray(ref[name], float),
                                    inside, tol))
    short = _short_of(t, t_ref)
    return Comparison(tuple(rows), all(r.passed for r in rows) and not missing and not short, missing, short)


def _short_of(t, t_ref) -> str:
    """How the result's times t fall short of the reference's span (empty when they cover
    it to within half the reference's sample spacing)."""
    slack = 0.5 * float(np.median(np.diff(t_ref))) if len(t_ref) > 1 else 0.0
    if t[0] <= t_ref[0] + slack and t[-1] >= t_ref[-1] - slack:
        return ""
    return f"the result covers {t[0]:g} to {t[-1]:g} s, the reference {t_ref[0]:g} to {t_ref[-1]:g} s"


def band(t_ref, y_ref) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """fmpy's tolerance band about a reference, its limits over every sample of it.

    Parameters
    ----------
    t_ref : array_like
        The reference's times, not decreasing, spanning more than an instant [s].
    y_ref : array_like
        Its values, finite.

    Returns
    -------
    t_band, y_min, y_max : numpy.ndarray
        The band's points in time and its lower and upper limits there, as
        ``fmpy.util.validate_signal`` returns them.

    Notes
    -----
    fmpy takes each point's limits over the reference resampled on the band's points; here
    they are over the reference read as straight lines between its samples, so over its
    samples and those points alike. The band holds fmpy's and, between two of its points,
    every sample of the reference: a file always passes against itself.
    """
    t_ref, y_ref = np.asarray(t_ref, dtype=float), np.asarray(y_ref, dtype=float)
    t_band = np.linspace(t_ref[0], t_ref[-1], BAND_POINTS)
    order = np.argsort(np.concatenate([t_ref, t_band]), kind="stable")
    t_all = np.concatenate([t_ref, t_band])[order]
    y_all = np.concatenate([y_ref, np.interp(t_band, t_ref, y_ref)])[order]
    # piece k: from band point k up to point k + 1; each starts at its point, so none is empty
    starts = np.searchsorted(t_all, t_band)
    piece_max, piece_min = np.maximum.reduceat(y_all, starts), np.minimum.reduceat(y_all, starts)
    low, high = y_ref.min(), y_ref.max()
    with np.errstate(over="ignore"):
        w = (high - low) * BAND_HEIGHT if high > low else (0.5 if low == 0 else abs(low) * BAND_HEIGHT)
        if not np.isfinite(w):
            # a span beyond a double made the band infinite, and everything passed inside it
            w = high * BAND_HEIGHT - low * BAND_HEIGHT
        # a limit past the largest double is infinite, which bounds nothing on that side
        return t_band, _running(np.min, piece_min) - w, _running(np.max, piece_max) + w


def _running(reduce, x):
    """``reduce`` over a window of BAND_WIDTH points about each point: the window and border
    of scipy.ndimage's minimum_filter1d and maximum_filter1d, which fmpy's band uses
    (points i − w/2 … i + w/2 − 1, the signal mirrored at its ends), in numpy alone: scipy is
    no dependency of a plain install."""
    left = BAND_WIDTH // 2
    padded = np.pad(x, (left, BAND_WIDTH - 1 - left), mode="symmetric")
    return reduce(sliding_window_view(padded, BAND_WIDTH), axis=1)


def _compare_column(name, t, y, t_ref, y_ref, inside, tolerance) -> ColumnComparison:
    """One column: a NaN or an infinity in either file fails it, with an error of NaN."""
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(y_ref))):
        return ColumnComparison(name, float("nan"), 1.0, False, "not finite", tolerance)
    t_band, y_min, y_max = band(t_ref, y_ref)
    # as fmpy counts them: the result's samples strictly inside the reference's span
    within = (t > t_band[0]) & (t < t_band[-1])
    outside = within & ((y < np.interp(t, t_band, y_min)) | (y > np.interp(t, t_band, y_max)))
    with np.errstate(over="ignore"):            # an error beyond a double is inf, and fails
        err = np.abs(np.interp(t_ref[inside], t, y) - y_ref[inside]).max()
    fraction = float(np.sum(outside)) / len(outside)
    failed = [test for test, bad in (("band", fraction > 0.0),
                                     ("tolerance", tolerance is not None and not err <= tolerance)) if bad]
    return ColumnComparison(name, float(err), fraction, not failed, ", ".join(failed), tolerance)


def format_table(comparison: Comparison) -> str:
    """The comparison as a text table, a line a column and a last line of counts."""
    rows = comparison.columns
    width = max(len("column"), *(len(r.column) for r in rows))
    lines = [f"{'column':<{width}}  {'max |error|':>12}  {'tolerance':>10}  {'outside band':>12}  result"]
    for r in rows:
        tol = f"{r.tolerance:10.3g}" if r.tolerance is not None else f"{'-':>10}"
        lines.append(f"{r.column:<{width}}  {r.max_error:12.3e}  {tol}  {100 * r.outside_band:11.1f}%  "
                     + ("pass" if r.passed else f"FAIL ({r.failed})"))
    lines.append(f"{sum(r.passed for r in rows)} of {len(rows)} columns pass")
    if comparison.missing:
        shown = ", ".join(comparison.missing[:5]) + (f" and {len(comparison.missing) - 5} more"
                                                     if len(comparison.missing) > 5 else "")
        lines.append(f"FAIL: the result lacks {len(comparison.missing)} of the reference's columns: {shown}")
    if comparison.short:
        lines.append(f"FAIL: {comparison.short}")
    return "\n".join(lines)
