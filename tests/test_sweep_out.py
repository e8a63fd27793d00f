"""What a sweep checks before its first run, leaving nothing behind: an --out that could not
be replaced at the end (it used to be found after every run), and steps that no run of the
specification could take (each run used to fail on its own)."""

import os
from pathlib import Path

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
    first = sweep.load_spec(tmp_path / "s.toml")["runs"][0]["id"]
    (tmp_path / "s.toml").write_text(SPEC.replace("stop_time = 0.01", "stop_time = 0.02"))
    with pytest.raises(SpecError, match=f"holds 2 runs this specification does not have \\(row 1: id {first}, "
                                        "and 1 more; of an earlier version of it"):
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


@pytest.mark.slow
def test_runs_whose_workers_died_are_run_again_by_the_same_command(tmp_path):
    """A worker killed under its run (here by its nanny, for its memory, as an OOM killer
    would, with no retry allowed) fails that run for the cluster, not for its case: the row
    says so, and the same command runs it again and gives the row an uninterrupted sweep has."""
    import subprocess
    import sys
    (tmp_path / "s.toml").write_text(SPEC)
    teleop = [sys.executable, "-c", "import sys; from sysdesc.cli import main; sys.exit(main())",
              "sweep", "s.toml", "--workers", "1"]
    dying = {**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0",
             "DASK_DISTRIBUTED__WORKER__MEMORY__TERMINATE": "0.00001"}
    first = subprocess.run(teleop + ["--out", "r.csv"], cwd=tmp_path, env=dying, capture_output=True, text=True,
                           timeout=300)
    assert first.returncode == 1, first.stderr
    table = pd.read_csv(tmp_path / "r.csv")
    assert table["error"].str.startswith("worker failed (KilledWorker: ").all() and table["pos_rmse"].isna().all()
    assert "Traceback" not in first.stderr and first.stderr.count("\n") == 1, first.stderr
    again = subprocess.run(teleop + ["--out", "r.csv"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "2 ran (0 failed), 0 already done" in again.stdout, again.stderr
    whole = subprocess.run(teleop + ["--out", "w.csv"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert whole.returncode == 0, whole.stderr
    a, b = (pd.read_csv(tmp_path / f).drop(columns="wall_time") for f in ("r.csv", "w.csv"))
    pd.testing.assert_frame_equal(a, b)
    assert a["error"].isna().all()


@pytest.mark.slow
def test_a_cluster_that_cancels_the_runs_ends_the_sweep_in_one_line_and_it_resumes(tmp_path, monkeypatch, capsys):
    """A lost scheduler cancels every run in flight (Dask's FutureCancelledError): none of
    them failed, so none gets a row; the sweep ends with one line and no table, and the same
    command runs what is left."""
    from sysdesc.cli import main
    (tmp_path / "s.toml").write_text(SPEC)
    real_client = sweep._client

    def cancelling(scheduler, workers):
        client, cluster = real_client(scheduler, workers)
        submit = client.submit

        def submit_and_cancel(*args, **kwargs):
            fut = submit(*args, **kwargs)
            client.cancel(fut)
            return fut
        client.submit = submit_and_cancel
        return client, cluster
    monkeypatch.setattr(sweep, "_client", cancelling)
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "s.toml", "--out", "o.csv", "--workers", "1"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("teleop: error: the Dask cluster cancelled the runs ("), err
    assert not (tmp_path / "o.csv").exists() and not list((tmp_path / "o.csv.parts").glob("*.json"))
    monkeypatch.setattr(sweep, "_client", real_client)
    assert main(["sweep", "s.toml", "--out", "o.csv", "--workers", "1"]) == 0
    assert "2 runs, 2 ran (0 failed), 0 already done" in capsys.readouterr().out
    assert (pd.read_csv(tmp_path / "o.csv")["error"].isna()).all()


@pytest.mark.slow
def test_the_scratch_space_is_where_pythonfmu_can_load_from_whatever_tmpdir_is(tmp_path, monkeypatch):
    """The FMU runs' folders go in the cluster's scratch space, which the sweep removes even
    when a SIGTERM ends its workers first: under a TMPDIR whose file URI escapes a character
    (PythonFMU cannot load from it) they went to /tmp instead, and stayed there."""
    import tempfile
    odd = tmp_path / "t+mp"
    odd.mkdir()
    monkeypatch.setenv("TMPDIR", str(odd))
    monkeypatch.setattr(tempfile, "tempdir", None)
    cluster = sweep._local_cluster(1)
    try:
        scratch = Path(cluster.teleop_scratch)
        assert scratch.as_uri() == "file://" + str(scratch) and scratch.parent == Path("/tmp")
    finally:
        cluster.close()
        import shutil
        shutil.rmtree(scratch, ignore_errors=True)
    assert list(odd.iterdir()) == []


def test_a_table_named_through_a_symbolic_link_is_the_table_it_names(tmp_path, monkeypatch):
    """The runs, the lock and the record of a sweep go beside the table, not beside the link:
    a sweep through the link and one on the table share them (one of them used to record the
    other's runs, and a race of the two ended in a KeyError)."""
    (tmp_path / "s.toml").write_text(SPEC)
    monkeypatch.chdir(tmp_path)
    os.symlink("r.csv", "link.csv")                       # dangling until the table is written
    assert run_sweep("s.toml", "link.csv", workers=1, progress=False)["ran"] == 2
    assert os.path.islink("link.csv") and len(pd.read_csv("r.csv")) == 2
    assert sorted(os.listdir()) == ["link.csv", "r.csv", "r.csv.json", "s.toml"]
    again = run_sweep("s.toml", "r.csv", workers=1, progress=False)
    assert (again["ran"], again["skipped"]) == (0, 2)
    (tmp_path / "r.csv.parts").mkdir()
    with sweep._locked(tmp_path / "r.csv.parts", tmp_path / "r.csv"):
        with pytest.raises(SpecError, match="in use by another sweep"):
            run_sweep("s.toml", "link.csv", workers=1, progress=False)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:Port .* is already in use")      # the test's own cluster's HTTP server
def test_a_scheduler_without_workers_is_said_and_waited_for(tmp_path):
    """Runs submitted to a scheduler that has no worker wait for one: the sweep says so within
    seconds, then runs them when a worker comes (it used to wait without a word)."""
    import subprocess
    import sys
    import threading
    import time

    from dask.distributed import LocalCluster
    (tmp_path / "s.toml").write_text(SPEC)
    with LocalCluster(n_workers=0, processes=True, threads_per_worker=1, dashboard_address=None) as cluster:
        proc = subprocess.Popen([sys.executable, "-c", "import sys; from sysdesc.cli import main; sys.exit(main())",
                                 "sweep", "s.toml", "--out", "r.csv", "--scheduler", cluster.scheduler_address],
                                cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        guard = threading.Timer(60, proc.kill)     # a sweep that says nothing would block the read
        guard.start()
        try:
            line = proc.stderr.readline()            # blocks until the warning, or the end
            assert "has no workers; the sweep waits for one" in line and proc.poll() is None, line
            time.sleep(0.5)
            cluster.scale(1)
            out, err = proc.communicate(timeout=120)
        finally:
            guard.cancel()
            proc.kill()
    assert proc.returncode == 0 and "2 ran (0 failed)" in out, err
    assert len(pd.read_csv(tmp_path / "r.csv")) == 2


@pytest.mark.slow
def test_a_scheduler_killed_under_a_sweep_is_one_line_and_the_sweep_resumes(tmp_path):
    """A real loss: the scheduler at --scheduler killed while the runs go. Dask's client used to
    log a traceback for each attempt to reconnect, and every run in flight became a row
    'worker failed' that no resume ran again."""
    import signal
    import socket
    import subprocess
    import sys
    import time
    dask = str(Path(sys.executable).with_name("dask"))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    (tmp_path / "s.toml").write_text(SPEC.replace("stop_time = 0.01", "stop_time = 0.5").replace(
        "T = [0.01, 0.02]", "T = {start = 0.01, stop = 0.2, num = 30}"))
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True}
    scheduler = subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                                 cwd=tmp_path, **quiet)
    worker = subprocess.Popen([dask, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
                              cwd=tmp_path, **quiet)
    try:
        proc = subprocess.Popen([sys.executable, "-c", "import sys; from sysdesc.cli import main; sys.exit(main())",
                                 "sweep", "s.toml", "--out", "r.csv", "--scheduler", address], cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        parts, start = tmp_path / "r.csv.parts", time.monotonic()
        while len(list(parts.glob("*.json"))) < 3 and proc.poll() is None and time.monotonic() - start < 120:
            time.sleep(0.05)
        scheduler.kill()
        out, err = proc.communicate(timeout=120)
    finally:
        for p in (scheduler, worker):
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    kept = len(list(parts.glob("*.json")))
    assert proc.returncode == 1 and 3 <= kept < 30, (out, err)
    assert err.count("\n") == 1 and err.startswith("teleop: error: the Dask cluster cancelled the runs ("), err
    assert "lost" in err and err.endswith(f"; {kept} finished runs kept in r.csv.parts: the same command resumes\n")
    again = subprocess.run([sys.executable, "-c", "import sys; from sysdesc.cli import main; sys.exit(main())",
                            "sweep", "s.toml", "--out", "r.csv", "--workers", "1"], cwd=tmp_path,
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and f"30 runs, {30 - kept} ran (0 failed), {kept} already done" in again.stdout


def _gathered_as_the_scheduler_went(case):
    from distributed.comm import CommClosedError
    raise CommClosedError("in <TCP (closed) ConnectionPool.gather local=tcp://127.0.0.1:40000 "
                          "remote=tcp://127.0.0.1:40001>: Stream is closed")


@pytest.mark.filterwarnings("ignore:Port .* is already in use")     # the HTTP server of another test's cluster
def test_a_result_lost_with_its_scheduler_is_the_cluster_lost_not_a_failed_run(tmp_path):
    """What the real loss above hits in about a third of its runs, made certain: a result
    gathered as the scheduler goes raises distributed's CommClosedError. That is no failure of
    the run (its row 'worker failed' was kept, counted as finished and run again on resume) but
    the cluster lost, as a cancelled future is."""
    from dask.distributed import LocalCluster
    parts = tmp_path / "r.csv.parts"
    parts.mkdir()
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with pytest.raises(sweep.ClusterLost) as lost:
            sweep._run_on_dask([(_gathered_as_the_scheduler_went, {"T": 0.01})], 1, parts,
                               cluster.scheduler_address, 1, False)
    assert str(lost.value) == ("the Dask cluster cancelled the runs "
                               "(the connection to its scheduler was lost: Stream is closed)")
    assert list(parts.iterdir()) == []


def test_a_table_of_before_the_zeroed_count_resumes_and_the_new_rows_count_it(tmp_path):
    """``zeroed`` came after tables were written: one of before (no such column) resumes, its
    rows without a value, the new rows with their count, which is the zeroed steps at the end
    of each way's column of the same run (``teleop run``'s CSV)."""
    from channel import NetworkConfig
    from sysdesc import run_python
    spec = """scenario = "free_space"
engine = "python"
stop_time = 0.3
[set]
"channel.network" = 1
"channel.loss_model" = 1
"channel.loss_probability" = 0.2
"channel.missing" = 1
[parameters]
T = ["channel.delay"]
[grid]
T = GRID
"""
    (tmp_path / "s.toml").write_text(spec.replace("GRID", "[0.02, 0.03]"))
    run_sweep(tmp_path / "s.toml", tmp_path / "r.csv", workers=1, progress=False)
    old = pd.read_csv(tmp_path / "r.csv")
    assert (old["zeroed"] > 0).all() and (old["held"] == 0).all()
    old.drop(columns="zeroed").to_csv(tmp_path / "r.csv", index=False)
    (tmp_path / "s.toml").write_text(spec.replace("GRID", "[0.02, 0.03, 0.04]"))
    done = run_sweep(tmp_path / "s.toml", tmp_path / "r.csv", workers=1, progress=False)
    assert (done["ran"], done["skipped"]) == (1, 2)
    table = pd.read_csv(tmp_path / "r.csv")
    assert table["zeroed"].isna().tolist() == [True, True, False]
    r = run_python("free_space", stop_time=0.3, network=NetworkConfig(delay=0.04, loss="bernoulli",
                                                                      loss_probability=0.2, missing="zero"))
    assert table["zeroed"][2] == r["channel.zeroed_to_slave"][-1] + r["channel.zeroed_to_master"][-1] > 0


def test_a_tables_suffix_is_read_in_any_case_and_another_is_refused(tmp_path, no_runs):
    """`teleop run --out x.CSV` writes a CSV; `teleop sweep --out x.CSV` was refused while the
    API wrote x.CSV and x.txt as Parquet. The format follows the suffix in any case; the API
    refuses what the command line does. A CSV table is text that pandas reads back as one, a
    Parquet table starts with the format's magic bytes, b'PAR1'."""
    (tmp_path / "s.toml").write_text(SPEC)
    with pytest.raises(SpecError, match=r"^--out: '.*r\.txt' must end in \.parquet or \.csv$"):
        run_sweep(tmp_path / "s.toml", tmp_path / "r.txt", workers=1, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]
    rows = pd.DataFrame([{"id": "a", "T": 0.01, "error": ""}, {"id": "b", "T": 0.02, "error": ""}])
    record = {"scenario": "free_space"}
    for name, is_csv in (("r.CSV", True), ("r.Parquet", False)):
        sweep._write_table(tmp_path / name, rows, record)
        assert ((tmp_path / name).read_bytes()[:4] == b"PAR1") is not is_csv
        assert list(sweep._read_table(tmp_path / name, "")["id"]) == ["a", "b"]


@pytest.fixture
def in_process(monkeypatch):
    """The runs in this process, not on a cluster: what is tested is what the sweep reads and
    writes around them."""
    def run(tasks, runs, parts, scheduler, workers, progress):
        for fn, arg in tasks:
            rows = fn(arg)
            for row in rows if isinstance(rows, list) else [rows]:
                sweep._write_part(parts, row)
    monkeypatch.setattr(sweep, "_run_on_dask", run)


FOUR = SPEC.replace("T = [0.01, 0.02]", "T = [0.01, 0.02, 0.03, 0.04]")


def _but_wall_time(path):
    return pd.read_csv(path, dtype={"id": str}).drop(columns="wall_time")


def _cut_last_line(keep):
    """The table with its last line (line 5) cut after ``keep(line)`` characters, its newline gone."""
    def cut(text):
        lines = text.split("\n")
        return "\n".join(lines[:-2]) + "\n" + lines[-2][:keep(lines[-2])]
    return cut


def _blank_line_3(text):
    """Line 3 edited by hand: its pos_rmse and engine blank, its fields and newline kept."""
    lines = text.split("\n")
    names, fields = lines[0].split(","), lines[2].split(",")
    for name in ("pos_rmse", "engine"):
        fields[names.index(name)] = ""
    lines[2] = ",".join(fields)
    return "\n".join(lines)


@pytest.mark.parametrize("damage,line", [
    (_cut_last_line(lambda line: 8), 5),                                # in the id
    (_cut_last_line(lambda line: line.index(",", line.index(",") + 1) + 8), 5),    # in pos_rmse
    (_cut_last_line(lambda line: len(line) - 3), 5),                    # in the scenario, every field there
    (_cut_last_line(len), 5),                                           # only its newline
    (_blank_line_3, 3),
], ids=["in the id", "in pos_rmse", "in the scenario", "its newline", "blanks by hand"])
def test_a_damaged_row_of_a_csv_table_is_not_done_and_its_run_is_done_again(tmp_path, monkeypatch, capsys,
                                                                             in_process, damage, line):
    """A table cut short by hand was resumed as complete: pandas pads a short row with
    blanks, and the cut row stayed a success with half its fields (and a number cut in its
    digits is a number still). A row of other numbers of fields than the header, a last line
    without its newline (pandas ends each line with one) and a run with no error that lacks
    what every such run has are no run's row: named on stderr in one line, run again, and the
    table written is the table of the sweep whole."""
    from sysdesc.cli import main
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(FOUR)
    assert main(["sweep", "s.toml", "--out", "m.csv", "--workers", "1"]) == 0
    whole = _but_wall_time(tmp_path / "m.csv")
    assert whole["error"].isna().all() and len(whole) == 4
    (tmp_path / "t.csv").write_text(damage((tmp_path / "m.csv").read_text()))
    (tmp_path / "t.csv.json").write_text((tmp_path / "m.csv.json").read_text())
    capsys.readouterr()
    assert main(["sweep", "s.toml", "--out", "t.csv", "--workers", "1"]) == 0
    out, err = capsys.readouterr()
    assert "4 runs, 1 ran (0 failed), 3 already done" in out
    assert err.count("\n") == 1 and "1 damaged rows of t.csv" in err and f"line {line} (" in err
    pd.testing.assert_frame_equal(_but_wall_time(tmp_path / "t.csv"), whole)
    assert (tmp_path / "t.csv").read_text().endswith("\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.csv", "m.csv.json", "s.toml", "t.csv", "t.csv.json"]


def test_a_row_of_a_parquet_table_without_what_every_run_has_is_not_done(tmp_path, in_process):
    """A Parquet table cannot be cut and read, but its rows can be edited: a run with no error
    and no pos_rmse is no run's row, as in a CSV (named by its row, there are no lines)."""
    (tmp_path / "s.toml").write_text(FOUR)
    out = tmp_path / "r.parquet"
    run_sweep(tmp_path / "s.toml", out, workers=1, progress=False)
    whole = pd.read_parquet(out).drop(columns="wall_time")
    edited = pd.read_parquet(out)
    edited.loc[1, "pos_rmse"] = None
    edited.to_parquet(out, index=False)
    done = run_sweep(tmp_path / "s.toml", out, workers=1, progress=False)
    assert (done["ran"], done["skipped"]) == (1, 3)
    assert done["damaged"] == ["row 2 (a run with no error and no pos_rmse)"]
    pd.testing.assert_frame_equal(pd.read_parquet(out).drop(columns="wall_time"), whole)


def _id_of_line_3(new):
    def edit(text):
        lines = text.split("\n")
        lines[2] = new(lines[2][:16]) + lines[2][16:]
        return "\n".join(lines)
    return edit


@pytest.mark.parametrize("damage,line,shown", [
    (_id_of_line_3(lambda ident: ident[:8]), 3, "id '{id}' is not 16 hexadecimal digits"),
    (_id_of_line_3(str.upper), 3, "id '{id}' is not 16 hexadecimal digits"),
    (_cut_last_line(lambda line: 8), 5, "cut short: no newline at its end; 1 fields, the header {fields}; id '{id}' is not"),
], ids=["line 3's cut", "line 3's in capitals", "the last line cut in its id"])
def test_a_row_of_no_runs_id_is_a_damaged_row(tmp_path, monkeypatch, capsys, in_process, damage, line, shown):
    """A row whose id is not a run's (16 lowercase hexadecimal digits of a SHA-256) was taken
    for a run of another specification, and the sweep refused the table as one: the row is
    damaged, named by its line and its id, and its run done again."""
    from sysdesc.cli import main
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(FOUR)
    assert main(["sweep", "s.toml", "--out", "m.csv", "--workers", "1"]) == 0
    whole = _but_wall_time(tmp_path / "m.csv")
    damaged = damage((tmp_path / "m.csv").read_text())
    (tmp_path / "t.csv").write_text(damaged)
    capsys.readouterr()
    assert main(["sweep", "s.toml", "--out", "t.csv", "--workers", "1"]) == 0
    out, err = capsys.readouterr()
    assert "4 runs, 1 ran (0 failed), 3 already done" in out
    lines = damaged.split("\n")
    shown = shown.format(id=lines[line - 1].split(",")[0], fields=len(lines[0].split(",")))
    assert err.count("\n") == 1 and f"line {line} ({shown}" in err
    pd.testing.assert_frame_equal(_but_wall_time(tmp_path / "t.csv"), whole)


def test_a_row_of_a_run_the_specification_does_not_have_is_named_by_its_line(tmp_path, monkeypatch, capsys,
                                                                             in_process):
    """Told apart from a damaged row: an id a run could have, of no run of this specification,
    refuses the table (exit 2, one line, nothing written), naming where it is."""
    from sysdesc.cli import main
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text(FOUR)
    assert main(["sweep", "s.toml", "--out", "t.csv", "--workers", "1"]) == 0
    text = _id_of_line_3(lambda ident: "0123456789abcdef")((tmp_path / "t.csv").read_text())
    (tmp_path / "t.csv").write_text(text)
    before = sorted(p.name for p in tmp_path.iterdir())
    capsys.readouterr()
    assert main(["sweep", "s.toml", "--out", "t.csv", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "holds 1 runs this specification does not have (line 3: id 0123456789abcdef; of an earlier" in err
    assert (tmp_path / "t.csv").read_text() == text and sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_row_file_of_a_run_the_specification_does_not_have_is_named(tmp_path, no_runs):
    """With no table, the run the specification does not have is a row file of the parts folder."""
    import json
    import re
    (tmp_path / "s.toml").write_text(SPEC)
    parts = sweep.parts_folder(tmp_path / "r.parquet")
    parts.mkdir()
    row = _row("0123456789abcdef", passive=True, energy_dissipated=0.0)
    (parts / "0123456789abcdef.json").write_text(json.dumps(row))
    with pytest.raises(SpecError, match=re.escape(f"does not have ({parts}/0123456789abcdef.json; of an earlier")):
        run_sweep(tmp_path / "s.toml", tmp_path / "r.parquet", workers=1, progress=False)


def test_a_lock_made_in_the_parts_folder_as_it_is_removed_does_not_fail_the_sweep(tmp_path, monkeypatch,
                                                                                    in_process):
    """A sweep on the same table puts its lock in the emptied parts folder between this sweep's
    look at it and its rmdir: 'Directory not empty' was this sweep's exit 1, its table written.
    The sweep returns, its table written, and the other's lock stays where it was put."""
    (tmp_path / "s.toml").write_text(SPEC)
    out = tmp_path / "r.csv"
    parts = sweep.parts_folder(out)
    real = type(parts).rmdir

    def rmdir(path):
        if path == parts:
            (parts / ".lock").touch()         # the other sweep, just in time
        real(path)
    monkeypatch.setattr(type(parts), "rmdir", rmdir)
    done = run_sweep(tmp_path / "s.toml", out, workers=1, progress=False)
    assert (done["ran"], done["failed"]) == (2, 0)
    assert len(pd.read_csv(out)) == 2 and [p.name for p in parts.iterdir()] == [".lock"]

