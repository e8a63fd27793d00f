"""What ``compare``, ``plot`` and ``sweep-plot`` do with input at their edges: a reference
sampled finer than fmpy's band, time ranges that do not meet, a column named twice, a sidecar
that is not what a run writes, a column of text."""

import json
import subprocess
import sys
import warnings

import numpy as np
import pandas as pd
import pytest
from fmpy.util import validate_signal

import sysdesc
from sysdesc.cli import main
from sysdesc.tools.compare import band


def write_csv(path, rows, names=("time", "x")):
    path.write_text(",".join(f'"{n}"' for n in names) + "\n" + "".join(",".join(map(repr, r)) + "\n" for r in rows))
    return path


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def one_error_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("teleop: error: "), err
    return lines[0]


@pytest.mark.parametrize("text, words", [
    ("", "not a result CSV (it is empty: no header, no rows)"),
    ('"time","x"\n0.0,1.0\n1.0\n', "not a result CSV (line 3 has 1 fields and the header 2)"),
    ('\ufeff"time","x"\n0.0,1.0\n1.0,2.0\n', "(a byte-order mark before it), not time"),
    ('"t","x"\n0.0,1.0\n1.0,2.0\n', "its first column is 't', not time"),
    # numpy named the nameless column f1, and the comma split "x,y" into x and y, so that the
    # column z was read as y
    ('"time","","x"\n0.0,1.0,2.0\n1.0,2.0,3.0\n', "not a result CSV: column 2 of its header has no name"),
    ('"time","x,y","z"\n0.0,1.0,2.0\n1.0,2.0,3.0\n', "column 2 of its header, 'x,y', holds a comma"),
])
def test_a_csv_that_is_no_table_says_why_not_which_exception(tmp_path, capsys, text, words):
    """An empty file read as 'IndexError: list index out of range', a ragged row as a tuple
    of the wrong length: the line says what is wrong with the file."""
    path = tmp_path / "r.csv"
    path.write_text(text, encoding="utf-8")
    for command in (["compare", path, path], ["plot", path]):
        code, _, err = run(command, capsys)
        assert code == 2 and words in one_error_line(err) and "Error" not in err.replace("teleop: error:", "")


def test_a_csv_of_more_columns_than_a_result_has_is_refused_before_it_is_read(tmp_path, capsys):
    """Each column costs a field and a comparison of its own whatever the rows: a 25 MB file of
    three rows and 2·10⁶ columns took over 1.8 GB and minutes, against "about five times its
    size in memory". 10 000 columns are read; one more is refused at its header."""
    from sysdesc.tools.compare import read_table
    for n, refused in ((10_000, None), (10_001, "more than 10000 columns in its header"),
                       (200_000, "its header is longer than 1 MiB")):
        path = tmp_path / f"w{n}.csv"
        names = ["time"] + [f"c{i}" for i in range(n - 1)]
        path.write_text(",".join(names) + "\n" + "".join(f"{t}," + ",".join(["1"] * (n - 1)) + "\n" for t in range(3)))
        if not refused:
            assert len(read_table(path).dtype.names) == n
            continue
        for command in (["compare", path, path], ["plot", path]):
            code, _, err = run(command, capsys)
            assert code == 2 and refused in one_error_line(err)
    # fewer commas than columns in its first MiB: 9000 names of 120 bytes
    path = tmp_path / "long.csv"
    path.write_text(",".join(["time"] + [f"{'c' * 116}{i:04d}" for i in range(9000)]) + "\n0," + "1," * 8999 + "1\n")
    code, _, err = run(["compare", path, path], capsys)
    assert code == 2 and "its header is longer than 1 MiB" in one_error_line(err)


# -- compare: the band ------------------------------------------------------------------------

# A peak 10 ms wide at t = 50 s in a 100 s reference. fmpy's band has 1000 points over the
# span, every 100/999 s: the two about the peak are at 49.95 s and 50.05 s, where the
# reference is 0. Resampled, the reference is 0 throughout, its band ±0.5 (fmpy's width for a
# constant 0), and its own sample of 1 at 50 s lies outside it.
PEAK = [(0.0, 0.0), (49.99, 0.0), (50.0, 1.0), (50.01, 0.0), (100.0, 0.0)]


def test_a_file_always_passes_against_itself(tmp_path, capsys):
    t, y = np.array(PEAK).T
    _, _, _, outside = validate_signal(t=t, y=y, t_ref=t.copy(), y_ref=y)
    assert list(outside) == [False, False, True, False, False]       # fmpy's own band fails it
    path = write_csv(tmp_path / "peak.csv", PEAK)
    check = sysdesc.compare(path, path)
    assert check.passed and check.columns[0].outside_band == 0.0 and check.columns[0].max_error == 0.0
    code, out, _ = run(["compare", path, path], capsys)
    assert code == 0 and "1 of 1 columns pass" in out


def test_the_band_still_holds_the_result_to_the_peak(tmp_path):
    # the band about the peak is its window's largest value, 1, plus a tenth of the range
    # (0 to 1): 1.1. A peak of 1.05 is inside, one of 1.2 is not.
    ref = write_csv(tmp_path / "ref.csv", PEAK)
    for peak, passes in ((1.05, True), (1.2, False)):
        res = write_csv(tmp_path / "res.csv", [(t, peak if y else y) for t, y in PEAK])
        check = sysdesc.compare(res, ref)
        assert check.passed is passes and ("band" in check.columns[0].failed) is not passes
        assert check.columns[0].max_error == pytest.approx(peak - 1.0)


def test_the_band_is_fmpys_for_a_reference_sampled_on_its_points():
    t = np.linspace(0.0, 2.0, 1000)
    y = np.sin(3 * t)
    t_band, y_min, y_max, _ = validate_signal(t=t, y=y, t_ref=t.copy(), y_ref=y)
    ours = band(t, y)
    np.testing.assert_array_equal(ours[0], t_band)
    np.testing.assert_array_equal(ours[1], y_min)
    np.testing.assert_array_equal(ours[2], y_max)


# -- compare: time ranges and columns ---------------------------------------------------------

def ramp(path, t0, t1, n=11):
    return write_csv(path, [(t, t) for t in np.linspace(t0, t1, n).tolist()])


@pytest.mark.parametrize("ref_span", [(100.0, 102.0), (2.0, 4.0)])   # apart; meeting at an instant
def test_time_ranges_that_do_not_overlap_are_refused(tmp_path, capsys, ref_span):
    res, ref = ramp(tmp_path / "res.csv", 0.0, 2.0), ramp(tmp_path / "ref.csv", *ref_span)
    with pytest.raises(sysdesc.CompareError, match="time ranges do not overlap"):
        sysdesc.compare(res, ref)
    code, out, err = run(["compare", res, ref], capsys)
    assert code == 2 and out == "" and "do not overlap" in one_error_line(err)


def test_a_file_of_one_instant_is_named_as_one(tmp_path, capsys):
    """Two rows at t = 0 s against a ramp over [0, 2] s was said "do not overlap", though 0 s
    is in both: what is wrong is that one file covers no span."""
    instant, ref = write_csv(tmp_path / "one.csv", [(0.0, 1.0), (0.0, 2.0)]), ramp(tmp_path / "ref.csv", 0.0, 2.0)
    for pair in ((instant, ref), (ref, instant)):
        code, out, err = run(["compare", *pair], capsys)
        assert (code, out) == (2, "")
        assert one_error_line(err) == f"teleop: error: {instant} covers one instant, 0 s: a comparison is over a span of time"


def test_a_reference_with_no_time_inside_the_result_is_refused(tmp_path):
    # the reference spans the result but has no sample within it: no error can be measured
    res, ref = ramp(tmp_path / "res.csv", 1.0, 2.0), ramp(tmp_path / "ref.csv", 0.0, 10.0, n=2)
    with pytest.raises(sysdesc.CompareError, match="no time of"):
        sysdesc.compare(res, ref)


def test_a_partial_overlap_is_compared_over_what_is_shared_and_fails(tmp_path):
    # x = t in both: wherever the two meet they agree exactly, but 2 to 3 s is not covered
    check = sysdesc.compare(ramp(tmp_path / "res.csv", 0.0, 2.0), ramp(tmp_path / "ref.csv", 1.0, 3.0))
    assert check.columns[0].passed and check.columns[0].max_error == 0.0
    assert not check.passed and check.short == "the result covers 0 to 2 s, the reference 1 to 3 s"


@pytest.mark.parametrize("end,covers", [(1.5, False), (5.9, False), (5.999, True), (6.0, True)])
def test_a_result_cut_short_fails_though_what_it_has_agrees(tmp_path, capsys, end, covers):
    """A run stopped early (a crash, a shorter --stop-time) agrees with the reference as far
    as it goes. It covers the reference's 0 to 6 s only when it reaches to within half a
    sample (10 ms) of the end."""
    ref = ramp(tmp_path / "ref.csv", 0.0, 6.0, n=301)
    times = [t for t in np.linspace(0.0, 6.0, 301).tolist() if t < end - 1e-9] + [end]
    res = write_csv(tmp_path / "res.csv", [(t, t) for t in times])
    check = sysdesc.compare(res, ref)
    assert check.columns[0].passed and check.passed == covers
    code, out, _ = run(["compare", res, ref], capsys)
    assert code == (0 if covers else 1)
    assert out.strip().splitlines()[-1].startswith("FAIL: the result covers 0 to") != covers, out


def test_a_result_lacking_a_reference_column_fails_unless_columns_are_chosen(tmp_path, capsys):
    ref = write_csv(tmp_path / "ref.csv", [(t, t, -t) for t in (0.0, 1.0, 2.0)], ("time", "x", "y"))
    res = ramp(tmp_path / "res.csv", 0.0, 2.0, n=3)
    check = sysdesc.compare(res, ref)
    assert check.columns[0].passed and not check.passed and check.missing == ("y",)
    code, out, _ = run(["compare", res, ref], capsys)
    assert code == 1 and out.strip().splitlines()[-1] == "FAIL: the result lacks 1 of the reference's columns: y"
    assert sysdesc.compare(res, ref, ["x"]).passed


def test_a_column_named_twice_is_compared_once(tmp_path, capsys):
    path = ramp(tmp_path / "r.csv", 0.0, 1.0)
    assert [c.column for c in sysdesc.compare(path, path, ["x", "x"]).columns] == ["x"]
    code, out, _ = run(["compare", path, path, "--columns", "x", "x"], capsys)
    assert code == 0 and "1 of 1 columns pass" in out


# -- plot: what compare refuses, and the sidecar ------------------------------------------------

NAMES = ("time", "master.ee_x", "slave.ee_x")
GOOD = [(0.0, 1.0, 1.0), (1.0, 1.1, 1.05), (2.0, 1.2, 1.1)]


@pytest.mark.parametrize("rows, words", [
    ([(0.0, 1.0, 1.0)], "1 row (a run of no step?): a comparison or a figure needs at least two"),
    ([(0.0, 1.0, 1.0), (float("nan"), 1.0, 1.0), (2.0, 1.0, 1.0)], "not a finite number"),
    ([(0.0, 1.0, 1.0), (2.0, 1.0, 1.0), (1.0, 1.0, 1.0)], "time goes backwards at row 3"),
])
def test_plot_refuses_what_compare_refuses(tmp_path, capsys, rows, words):
    path = write_csv(tmp_path / "r.csv", rows, NAMES)
    code, _, err = run(["compare", path, path], capsys)
    assert code == 2 and words in err
    code, _, err = run(["plot", path], capsys)
    assert code == 2 and words in one_error_line(err)
    assert not (tmp_path / "r.png").exists()


@pytest.mark.parametrize("sidecar, words", [
    ("[1, 2]", "not a JSON object"),
    ("{not json", "not a JSON file"),
    ('{"channel": "x"}', "channel must be an object"),
    ('{"channel": {"kind": "constant", "delay": "x"}}', "channel.delay must be a finite number"),
    ('{"scenario": 3}', "scenario must be a string"),
    ('{"parameters": {"slave": {"environment_model": [1]}}}', "parameters.slave.environment_model"),
    ('{"scenario": "obstacle", "parameters": {"slave": {"wall_x": "abc"}}}', "parameters.slave.wall_x"),
    ('{"parameters": {"slave": {"handle_r": 0}}}', "handle_r must be a positive number"),
    ('{"scenario": "handle"}', "no column 'master.ee_y', which the handle figure needs (scenario 'handle'"),
    ('{"parameters": {"slave": {"environment_model": 1}}}', "the obstacle figure needs"),
    # no environment model: it was drawn as free space
    ('{"parameters": {"slave": {"environment_model": 9}}}', "environment_model must be one of 0, 1, 2, 3, not 9"),
    ('{"parameters": {"slave": {"environment_model": -1.5}}}', "must be one of 0, 1, 2, 3, not -1.5"),
    # another run's sidecar, beside this CSV
    ('{"rows": 1001}', "r.json says 1001 rows and"),
    # numbers no double holds, and text where the title formats a number: exit 1 before
    ('{"scenario": "obstacle", "parameters": {"slave": {"wall_x": 1' + "0" * 400 + '}}}',
     "parameters.slave.wall_x must be a finite number, not 10000000000000000000… (401 characters)"),
    ('{"step": 1' + "0" * 400 + '}', "step must be a positive number"),
    ('{"channel": {"kind": "constant", "delay": 1' + "0" * 400 + '}}', "channel.delay must be a finite number"),
    ('{"channel": {"kind": "network", "delay": 0.1, "receiver": "playout", "playout_delay": "q"}}',
     'channel.playout_delay must be a finite number, not "q"'),
    ('{"channel": {"kind": "network", "delay": 0.1, "jitter": "exponential", "jitter_mean": "x"}}',
     "channel.jitter_mean must be a finite number"),
    ('{"channel": {"kind": "network", "delay": 0.1, "jitter": "ar1", "correlation_time": [1]}}',
     "channel.correlation_time must be a finite number"),
    ('{"rows": "3"}', 'rows must be a whole number, not "3"'),
    ('{"rows": 3.0}', "rows must be a whole number, not 3.0"),
])
def test_plot_refuses_a_sidecar_it_cannot_use_naming_file_and_field(tmp_path, capsys, sidecar, words):
    path = write_csv(tmp_path / "r.csv", GOOD, NAMES)
    (tmp_path / "r.json").write_text(sidecar)
    code, _, err = run(["plot", path], capsys)
    line = one_error_line(err)
    assert code == 2 and "r.json" in line and words in line, line
    assert not (tmp_path / "r.png").exists()


def test_plot_draws_a_bare_result_without_warnings(tmp_path, capsys):
    # no energy columns: the balance panels stay empty, with no legend to warn about
    path = write_csv(tmp_path / "r.csv", GOOD, NAMES)
    meta = {"scenario": "free_space", "channel": {"kind": "constant", "delay": 0.1}}
    (tmp_path / "r.json").write_text(json.dumps(meta))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig = sysdesc.plot_result(path)
    assert "delay 0.1 s" in fig._suptitle.get_text()
    code, out, err = run(["plot", path], capsys)
    assert code == 0 and err == "" and (tmp_path / "r.png").is_file()


# -- sweep-plot: columns of text ----------------------------------------------------------------

@pytest.mark.parametrize("axes", [("delay", "b", "error"), ("delay", "b", "id"), ("id", "b", "pos_rmse")])
def test_sweep_plot_refuses_a_column_of_text(tmp_path, capsys, axes):
    rows = [{"id": f"{d}-{b}", "delay": d, "b": b, "pos_rmse": 0.01 + d * b, "passive": b > 1.0, "error": ""}
            for d in (0.0, 0.2) for b in (1.0, 10.0)]
    table = tmp_path / "g.parquet"
    pd.DataFrame(rows).to_parquet(table)
    x, y, metric = axes
    code, _, err = run(["sweep-plot", table, "--x", x, "--y", y, "--metric", metric], capsys)
    line = one_error_line(err)
    text = next(n for n in axes if n in ("id", "error"))
    assert code == 2 and f"'{text}' is not a column of numbers" in line
    assert "delay, b, pos_rmse, passive" in line


@pytest.mark.parametrize("n", [5, 20, 25, 1000])
def test_the_bands_running_extremes_are_scipys_filters(n):
    """compare's window and border are those of the scipy.ndimage filters fmpy's band uses,
    computed without scipy, which a plain install does not have."""
    ndimage = pytest.importorskip("scipy.ndimage")
    from sysdesc.tools.compare import _running
    x = np.random.default_rng(n).normal(size=n)
    assert np.array_equal(_running(np.max, x), ndimage.maximum_filter1d(x, 20))
    assert np.array_equal(_running(np.min, x), ndimage.minimum_filter1d(x, 20))


def test_the_library_imports_no_scipy():
    """scipy is a test dependency only: `pip install .` has none, and `teleop` must run there."""
    code = "import sys, sysdesc, sysdesc.cli, sysdesc.tools.compare, sysdesc.tools.plot; print('scipy' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"


def test_a_result_too_large_to_read_whole_is_refused_before_it_is_read(tmp_path, capsys, monkeypatch):
    """compare, plot and read_result read a CSV whole, at about five times its size: beyond
    the bound they say so in one line instead of running the machine out of memory."""
    import fmpy.util
    from sysdesc.run import results as module
    path = write_csv(tmp_path / "r.csv", [(0.0, 1.0, 1.0), (1.0, 2.0, 2.0)], NAMES)
    monkeypatch.setattr(module, "MAX_TABLE_BYTES", path.stat().st_size - 1)
    monkeypatch.setattr(fmpy.util, "read_csv", lambda p: pytest.fail("read"))
    for command in (["compare", path, path], ["plot", path]):
        code, _, err = run(command, capsys)
        assert code == 2 and "results are read whole, up to 0 GiB" in one_error_line(err)
    with pytest.raises(sysdesc.InputError, match="results are read whole"):
        sysdesc.read_result(path)


@pytest.mark.parametrize("rows,words", [
    ([(0.0, 1.0, 1.0), (2.0, 2.0, 2.0), (1.0, 3.0, 3.0)], "time goes backwards at row 3 (2 s, then 1 s)"),
    ([(0.0, 1.0, 1.0), (float("nan"), 2.0, 2.0)], "its time column holds a value that is not a finite number"),
    ([], "not a result CSV (a header and no rows)"),
])
def test_read_result_refuses_what_compare_refuses(tmp_path, rows, words):
    """read_result took time going backwards (metrics then interpolated on unsorted times),
    a NaN time, and named a header alone an IndexError."""
    path = write_csv(tmp_path / "r.csv", rows, NAMES)
    with pytest.raises(sysdesc.InputError) as caught:
        sysdesc.read_result(path)
    assert words in str(caught.value)


def test_read_result_takes_a_run_of_one_row(tmp_path):
    """A run of no step (stop time = start time) writes one row, and reads back."""
    out = tmp_path / "one.csv"
    sysdesc.run_python("free_space", stop_time=0.0, out=out)
    back = sysdesc.read_result(out)
    assert back.data.shape == (1, len(back.names)) and back["time"].tolist() == [0.0]


def test_a_heat_map_of_values_near_the_largest_double_draws_quietly_or_is_refused(tmp_path, capsys):
    """Values of ±1e308 made the colour scale's span overflow (exit 1, 'Axis limits cannot be
    NaN or Inf', after six warnings); one value of 1e308 drew with six warnings. The first
    is refused in one line, the second drawn without a word."""
    ids = [f"{i:016x}" for i in range(4)]
    for name, values in (("both", [1e308, -1e308, 1.0, 2.0]), ("one", [1e308, 0.0, 1.0, 2.0])):
        pd.DataFrame({"id": ids, "T": [0, 0, 1, 1], "b": [0, 1, 0, 1], "pos_rmse": values,
                      "error": [""] * 4}).to_csv(tmp_path / f"{name}.csv", index=False)
    code, _, err = run(["sweep-plot", tmp_path / "both.csv", "--x", "T", "--y", "b", "--metric", "pos_rmse"], capsys)
    assert code == 2 and "spans -1e+308 to 1e+308" in one_error_line(err)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code, _, err = run(["sweep-plot", tmp_path / "one.csv", "--x", "T", "--y", "b", "--metric", "pos_rmse"], capsys)
    assert code == 0 and err == ""


@pytest.mark.parametrize("how", ["a link to the result", "the result itself"])
def test_plot_does_not_write_its_figure_over_the_result_it_reads(tmp_path, capsys, how):
    """`--out fig.png`, a link to the result CSV, turned the result into a PNG; so did a
    result whose own name ends in .png drawn onto itself."""
    result = tmp_path / "r.csv"
    sysdesc.run_python("free_space", stop_time=0.05, out=result)
    if how == "a link to the result":
        out = tmp_path / "fig.png"
        out.symlink_to(result)
    else:
        out = tmp_path / "r.png"
        result.rename(out)
        result.with_suffix(".json").rename(out.with_suffix(".json"))
        result = out
    before = result.read_bytes()
    code, _, err = run(["plot", result, "--out", out], capsys)
    assert code == 2 and "would write over the result" in one_error_line(err)
    assert result.read_bytes() == before


def test_the_json_of_a_result_written_through_a_link_goes_beside_the_file_written(tmp_path, capsys):
    """The CSV is written through the link; its JSON went beside the link, leaving a stale
    one beside the CSV. Read back through the link, the result finds it."""
    target, link = tmp_path / "keep.csv", tmp_path / "link.csv"
    target.write_text("")
    (tmp_path / "keep.json").write_text("{}")
    link.symlink_to(target)
    code, out, err = run(["run", "free_space", "--engine", "python", "--stop-time", "0.05", "--out", link], capsys)
    assert code == 0, err
    assert not (tmp_path / "link.json").exists() and f"and {tmp_path / 'keep.json'}" in out
    assert json.loads((tmp_path / "keep.json").read_text())["rows"] == 51
    assert sysdesc.read_result(link).meta["scenario"] == "free_space"


@pytest.mark.parametrize("kind", ["folder", "FIFO", "link to /dev/zero"])
def test_a_sidecar_that_is_no_regular_file_is_named_not_dropped(tmp_path, capsys, kind):
    """It was dropped without a word (the warning asked whether it existed, the reader whether
    it was a file), and the figure drawn as free_space; a FIFO would have blocked a reader."""
    import os
    path = write_csv(tmp_path / "r.csv", GOOD, NAMES)
    side = tmp_path / "r.json"
    if kind == "folder":
        side.mkdir()
    elif kind == "FIFO":
        os.mkfifo(side)
    else:
        side.symlink_to("/dev/zero")
    code, _, err = run(["plot", path], capsys)
    assert code == 2 and "r.json: not a regular file" in one_error_line(err)
    with pytest.raises(sysdesc.InputError, match="not a regular file"):
        sysdesc.read_result(path)


def test_read_result_refuses_a_sidecar_of_another_row_count(tmp_path):
    """Another run's JSON beside the CSV (or a pair caught between its two renames) gave the
    rows of one run the metadata of another; plot already refused it."""
    out = tmp_path / "r.csv"
    sysdesc.run_python("free_space", stop_time=0.05, out=out)
    assert sysdesc.read_result(out).meta["rows"] == 51
    side = out.with_suffix(".json")
    side.write_text(side.read_text().replace('"rows": 51', '"rows": 101'))
    with pytest.raises(sysdesc.InputError, match="r.json says 101 rows and .* has 51: it is not this result's"):
        sysdesc.read_result(out)


def test_a_result_with_no_sample_inside_the_references_span_is_refused_not_passed(tmp_path, capsys):
    """The band counts the result's samples strictly inside the reference's span (fmpy's
    rule): a result sampled only at the span's two ends had none, and x = t passed against
    x = 1 − t, 0 % outside."""
    res = write_csv(tmp_path / "res.csv", [(0.0, 0.0), (1.0, 1.0)])
    ref = write_csv(tmp_path / "ref.csv", [(0.0, 1.0), (1.0, 0.0)])
    with pytest.raises(sysdesc.CompareError, match="no time of .*res.csv lies strictly within"):
        sysdesc.compare(res, ref)
    code, out, err = run(["compare", res, ref], capsys)
    assert code == 2 and out == "" and "the band has no sample to test" in one_error_line(err)


def test_values_whose_range_overflows_a_double_still_get_a_band(tmp_path, capsys):
    """A reference from +1e308 to −1e308: its range, 2e308, is no double, so the band's
    height was infinite and every result passed, with overflow warnings. The height is a
    tenth of the range, taken as a tenth of each end: the reference negated is far outside
    it (by hand: it is inside only where cos t is near 0), and a file passes against itself."""
    t = np.linspace(0.0, 10.0, 101)
    ref = write_csv(tmp_path / "ref.csv", [(float(a), float(1e308 * np.cos(a))) for a in t])
    res = write_csv(tmp_path / "res.csv", [(float(a), float(-1e308 * np.cos(a))) for a in t])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        worse = sysdesc.compare(res, ref)
        same = sysdesc.compare(ref, ref)
    assert not worse.passed and worse.columns[0].outside_band > 0.5
    assert same.passed and same.columns[0].max_error == 0.0
    code, out, err = run(["compare", res, ref], capsys)
    assert code == 1 and "FAIL (band)" in out and err == ""


def test_plot_refuses_a_column_beyond_an_axis_and_draws_an_overflowing_sum_quietly(tmp_path, capsys):
    """An edited result with master.ee_x at +1e308 and −1e308 stopped in matplotlib's ticks
    ("arange: cannot compute length", exit 1); work_op and energy_port at ±1.7e308 in one
    row made work − port overflow, with a RuntimeWarning on stderr."""
    r = sysdesc.run_python("obstacle", stop_time=0.05)
    table = pd.DataFrame({name: r[name] for name in r.names})
    edited = table.copy()
    edited.loc[5, "master.ee_x"], edited.loc[6, "master.ee_x"] = 1e308, -1e308
    edited.to_csv(tmp_path / "span.csv", index=False)
    code, _, err = run(["plot", tmp_path / "span.csv"], capsys)
    assert code == 2 and "column 'master.ee_x' spans -1e+308 to 1e+308" in one_error_line(err)
    assert not (tmp_path / "span.png").exists()
    edited = table.copy()
    edited.loc[5, "master.work_op"], edited.loc[5, "master.energy_port"] = 1.7e308, -1.7e308
    edited.to_csv(tmp_path / "sum.csv", index=False)
    code, out, err = run(["plot", tmp_path / "sum.csv"], capsys)
    assert code == 0 and "Warning" not in err and "overflow" not in err and (tmp_path / "sum.png").is_file()
