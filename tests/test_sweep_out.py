"""What a sweep checks before its first run, leaving nothing behind: an --out that could not
be replaced at the end (it used to be found after every run), and steps that no run of the
specification could take (each run used to fail on its own)."""

import pandas as pd
import pytest

import sysdesc.tools.sweep as sweep
from sysdesc import SpecError, run_sweep

SPEC = """scenario = "free_space"
engine = "python"
stop_time = 0.01
[parameters]
T = ["channel.delay"]
[grid]
T = [0.01, 0.02]
"""


@pytest.fixture
def no_runs(monkeypatch):
    """Every way a sweep could start running fails the test."""
    def refuse(*args, **kwargs):
        raise AssertionError("a run started")
    monkeypatch.setattr(sweep, "_run_on_dask", refuse)


@pytest.mark.parametrize("what,make,words", [
    ("a folder", lambda p: p.mkdir(), "is a folder, not a file"),
    ("junk", lambda p: p.write_text("junk"), "not a table of results"),
    ("a table of something else", lambda p: p.write_text("a,b\n"), "no column 'id'"),
])
def test_an_out_that_cannot_be_replaced_is_refused_before_any_run(tmp_path, no_runs, what, make, words):
    (tmp_path / "s.toml").write_text(SPEC)
    out = tmp_path / ("r.csv" if "something" in what else "r.parquet")
    make(out)
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(SpecError, match=words):
        run_sweep(tmp_path / "s.toml", out, workers=1, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == before        # no .parts, no lock
    if out.is_file():
        assert out.read_text() in ("junk", "a,b\n")


@pytest.mark.parametrize("lines,words", [
    ('output_interval = 0.0015\n', "not a whole number of steps of 0.001 s"),
    ('stop_time = 1e308\n', "more than the limit"),
])
def test_steps_no_run_could_take_are_refused_before_any_run(tmp_path, no_runs, lines, words):
    text = SPEC.replace("stop_time = 0.01\n", "") if "stop_time" in lines else SPEC
    (tmp_path / "s.toml").write_text(lines + text)
    with pytest.raises(SpecError, match=words):
        run_sweep(tmp_path / "s.toml", tmp_path / "r.parquet", workers=1, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_an_out_with_runs_of_another_specification_is_refused(tmp_path):
    """Rows of an earlier version of the specification would sit beside this one's, with no
    column to tell them apart (a stop time changed: each delay twice)."""
    (tmp_path / "s.toml").write_text(SPEC)
    out = tmp_path / "r.parquet"
    assert run_sweep(tmp_path / "s.toml", out, workers=1, progress=False)["ran"] == 2
    (tmp_path / "s.toml").write_text(SPEC.replace("stop_time = 0.01", "stop_time = 0.02"))
    with pytest.raises(SpecError, match="holds 2 runs this specification does not have"):
        run_sweep(tmp_path / "s.toml", out, workers=1, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.parquet", "r.parquet.json", "s.toml"]


def test_a_swept_name_may_be_any_name_the_table_does_not_use(tmp_path):
    """The table was sorted through a column named _order, which took a swept _order with it."""
    (tmp_path / "s.toml").write_text(SPEC.replace("T = ", "_order = "))
    out = tmp_path / "r.parquet"
    run_sweep(tmp_path / "s.toml", out, workers=1, progress=False)
    assert list(pd.read_parquet(out)["_order"]) == [0.01, 0.02]


def test_tasks_are_submitted_as_others_finish(tmp_path, monkeypatch):
    """One task in flight at a time (the bound lowered from a few a worker): every run still
    runs once, its row in grid order."""
    monkeypatch.setattr(sweep, "IN_FLIGHT_PER_THREAD", 1)
    (tmp_path / "s.toml").write_text(SPEC.replace("T = [0.01, 0.02]", "T = [0.01, 0.02, 0.03, 0.04, 0.05]"))
    done = run_sweep(tmp_path / "s.toml", tmp_path / "r.parquet", workers=1, progress=False)
    assert done["ran"] == 5 and done["failed"] == 0
    assert list(pd.read_parquet(tmp_path / "r.parquet")["T"]) == [0.01, 0.02, 0.03, 0.04, 0.05]


def test_a_parameters_name_the_grid_leaves_out_is_checked_too(tmp_path, no_runs):
    """Its targets were never checked: a misspelt one went unnoticed until it was swept."""
    (tmp_path / "s.toml").write_text(SPEC.replace('T = ["channel.delay"]', 'T = ["channel.delay"]\nB = ["master.bb"]'))
    with pytest.raises(SpecError, match="component 'master' has no parameter 'bb'"):
        run_sweep(tmp_path / "s.toml", tmp_path / "r.parquet", workers=1, progress=False)


@pytest.mark.slow
def test_row_files_are_written_without_listing_the_rows_folder(tmp_path, monkeypatch):
    """A row file for each run (a sweep may have 10⁵): listing the folder for stale temporary files
    at each write would be quadratic. Only the table's write (with its record's) looks for
    them; the rows' strays are removed when a sweep starts."""
    import sysdesc.files as files
    looked = []
    real = files.remove_stale
    monkeypatch.setattr(files, "remove_stale", lambda target: looked.append(target.name) or real(target))
    s = tmp_path / "s.toml"
    s.write_text(SPEC)
    run_sweep(s, tmp_path / "r.csv", workers=1, progress=False)
    assert looked == ["r.csv.json", "r.csv"]
    assert len(pd.read_csv(tmp_path / "r.csv")) == 2


@pytest.mark.slow
def test_a_sweep_leaves_nothing_in_the_temporary_folder(tmp_path, monkeypatch):
    """Dask's workers keep their scratch space, with lock files, in $TMPDIR/dask-scratch-space
    unless told otherwise: the sweep gives them a folder of its own and removes it."""
    import tempfile
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setenv("TMPDIR", str(scratch))
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    (tmp_path / "s.toml").write_text(SPEC)
    assert run_sweep(tmp_path / "s.toml", tmp_path / "r.csv", workers=1, progress=False)["ran"] == 2
    assert list(scratch.iterdir()) == []


def test_a_full_disk_says_which_runs_are_kept_in_its_one_line(tmp_path, monkeypatch, capsys):
    """The table cannot be written (no space left): the runs finished stay in the parts
    folder, and the one line of the failure says so, and that the same command resumes."""
    import errno

    from sysdesc.cli import main
    (tmp_path / "s.toml").write_text(SPEC)

    def full(*args):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "o.csv"))
    monkeypatch.setattr(sweep, "_finish_table", full)
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "s.toml", "--out", "o.csv", "--workers", "1"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err
    assert "2 finished runs kept in o.csv.parts: the same command resumes" in err
    assert len(list((tmp_path / "o.csv.parts").glob("*.json"))) == 2


def test_a_table_of_the_earlier_energy_created_is_not_resumed(tmp_path, no_runs):
    """Its energy_created left out the dissipated energy: a resumed table would hold rows of
    both definitions. A table written before has no energy_dissipated column, which tells it."""
    (tmp_path / "s.toml").write_text(SPEC)
    out = tmp_path / "r.csv"
    spec = sweep.load_spec(tmp_path / "s.toml")
    first = spec["runs"][0]
    pd.DataFrame([{"id": first["id"], "T": 0.01, "energy_created": 0.0, "passive": True, "error": ""}]).to_csv(
        out, index=False)
    with pytest.raises(SpecError, match="its rows were written before energy_created counted the energy dissipated"):
        run_sweep(tmp_path / "s.toml", out, workers=1, progress=False)


def _row(id_, **kw):
    return {"id": id_, "error": "", "engine": "python", "scenario": "free_space", **kw}


def test_a_csv_table_resumed_keeps_its_ids_as_text_and_its_true_false_columns(tmp_path):
    """Read back with inferred types, a table whose ids all looked like numbers ('6712e7098')
    lost them (a resume then refused the table as another sweep's), and a true/false column
    blank so far (its one run failed) became floats, the resumed rows' True 1.0."""
    import json
    out = tmp_path / "t.csv"
    pd.DataFrame([_row("67121164e7098249", passive=None, bounded=None, error="failed")]).to_csv(out, index=False)
    # a table a resume wrote before this read: its true/false as 1.0/0.0, kept, not blanked
    old = tmp_path / "old.csv"
    pd.DataFrame([_row("0000000000000001", passive=1.0, bounded=0.0)]).to_csv(old, index=False)
    assert sweep.load_results(old)[["passive", "bounded"]].values.tolist() == [[True, False]]
    parts = sweep.parts_folder(out)
    parts.mkdir()
    (parts / "0123456789abcdef.json").write_text(json.dumps(_row("0123456789abcdef", passive=True, bounded=False)))
    table = sweep.load_results(out)
    assert table["id"].tolist() == ["67121164e7098249", "0123456789abcdef"]
    assert table["passive"].tolist() == [None, True] and table["bounded"].tolist() == [None, False]
    # and so written again: as a table of the same rows written at once would be
    table.to_csv(tmp_path / "again.csv", index=False)
    pd.DataFrame([_row("67121164e7098249", passive=None, bounded=None, error="failed"),
                  _row("0123456789abcdef", passive=True, bounded=False)]).to_csv(tmp_path / "once.csv", index=False)
    assert (tmp_path / "again.csv").read_text() == (tmp_path / "once.csv").read_text()


def test_what_is_no_row_file_in_the_parts_folder_is_passed_over(tmp_path):
    """A FIFO named like a row hung the sweep for ever (its read waits for a writer); a folder
    so named stopped it with 'Is a directory' (exit 1); a file of only an id was taken for a
    run that had succeeded."""
    import json
    import os
    import signal
    out = tmp_path / "t.parquet"
    parts = sweep.parts_folder(out)
    parts.mkdir()
    os.mkfifo(parts / "aaaaaaaaaaaaaaaa.json")
    (parts / "bbbbbbbbbbbbbbbb.json").mkdir()
    (parts / "cccccccccccccccc.json").write_text(json.dumps({"id": "cccccccccccccccc"}))
    (parts / "dddddddddddddddd.json").write_text(json.dumps(_row("dddddddddddddddd", passive=True)))
    def hung(signum, frame):
        raise TimeoutError("reading the parts folder hung")
    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(20)                      # a hang fails the test instead of the run
    try:
        bad = []
        table = sweep.load_results(out, bad)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    assert table["id"].tolist() == ["dddddddddddddddd"]
    assert [p.name for p in bad] == ["cccccccccccccccc.json"]
