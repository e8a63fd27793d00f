"""``teleop run``: the result file, its layout, and bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest
from fmpy.util import read_csv

from sysdesc.cli import main
from sysdesc import COLUMNS

REQUIRED = ["time", "master.ee_x", "master.ee_y", "master.ee_theta", "slave.ee_x", "slave.ee_y",
            "slave.ee_theta", "master.op_fx", "master.op_fy", "master.op_m", "slave.env_fx",
            "slave.env_fy", "slave.env_m", "channel.energy", "master.energy_stored",
            "master.energy_dissipated", "slave.energy_stored", "slave.energy_dissipated"]


def test_run_writes_csv_in_cross_check_layout(tmp_path, capsys):
    out = tmp_path / "fs.csv"
    assert main(["run", "free_space", "--engine", "python", "--stop-time", "0.5",
                 "--step", "0.002", "--delay", "0.1", "--out", str(out)]) == 0
    summary = capsys.readouterr().out
    assert "free_space" in summary and "real time" in summary
    header = out.read_text().splitlines()[0].split(",")
    assert [h.strip('"') for h in header] == list(COLUMNS)
    assert set(REQUIRED) <= set(COLUMNS) and COLUMNS[0] == "time"
    data = read_csv(out)                     # fmpy's own reader takes it back
    np.testing.assert_allclose(data["time"], np.arange(251) * 0.002, atol=1e-12)
    assert data["master.op_fx"][0] == 10.0
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["channel"]["delay_steps"] == 50 and meta["step"] == 0.002 and meta["steps"] == 250


BAD = [
    (["run", "no_such_task"], "unknown scenario"),
    (["run", "free_space", "--step", "0"], "--step"),
    (["run", "free_space", "--step", "-1e-3"], "--step"),
    (["run", "free_space", "--step", "nan"], "--step"),
    (["run", "free_space", "--step", "fast"], "not a number"),
    (["run", "free_space", "--stop-time", "-1"], "--stop-time"),
    (["run", "free_space", "--delay", "-0.1"], "--delay"),
    (["run", "free_space", "--delay", "nan"], "--delay"),
    (["run", "free_space", "--out", "missing/dir/x.csv"], "does not exist"),
    (["walk"], "invalid choice"),
]


@pytest.mark.parametrize("argv,words", BAD, ids=[" ".join(a[1:]) or a[0] for a, _ in BAD])
def test_bad_input_one_line_exit_2_no_file(tmp_path, monkeypatch, capsys, argv, words):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("teleop: error:") and words in err
    assert list(tmp_path.iterdir()) == []


def test_no_traceback_from_the_console(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "sysdesc.cli", "run", "free_space", "--step", "nan"],
                          cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_failed_run_leaves_nothing(tmp_path, monkeypatch, capsys, fmus):
    """A run that fails after it started (here: a result that cannot be renamed into place)
    exits 1 and leaves neither the result nor a temporary file behind."""
    import sysdesc.files as results
    # the session's FMUs, built before: the failure is the result's (and HOME's cache untouched)
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(fmus["MasterSide"].parent))

    def broken(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(results.os, "replace", broken)
    out = tmp_path / "r.csv"
    assert main(["run", "free_space", "--stop-time", "0.01", "--out", str(out)]) == 1
    assert "disk full" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_result_file_is_byte_for_byte_fmpys_layout(tmp_path):
    """The streaming writer writes what fmpy.util.write_csv writes, byte for byte, including
    numbers that need exponents and all 17 digits."""
    from fmpy.util import write_csv

    from sysdesc import run_python
    from sysdesc import write_result
    r = run_python("handle", stop_time=0.05)
    r.data[3, 5] = 1.2345678901234567e-300
    r.data[4, 6] = -6.02e23
    write_result(tmp_path / "ours.csv", r)
    write_csv(tmp_path / "fmpy.csv", r.structured())
    assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "fmpy.csv").read_bytes()


def test_streamed_rows_equal_the_rows_in_memory(tmp_path):
    from sysdesc.run import results
    from sysdesc import run_python
    kept = run_python("obstacle", stop_time=0.3)
    streamed = run_python("obstacle", stop_time=0.3, out=tmp_path / "s.csv")
    assert streamed.meta["rows"] == 301 and streamed.path == tmp_path / "s.csv"
    back = read_csv(tmp_path / "s.csv")
    np.testing.assert_array_equal(np.column_stack([back[n] for n in kept.names]), kept.data)
    # the streamed Result keeps no rows, and reads them back from its file when asked
    assert streamed._data is None
    np.testing.assert_array_equal(streamed.data, kept.data)
    # blocks smaller than the run: the rows arrive in several writes, in order
    sink = results.ResultFile(tmp_path / "b.csv", kept.names)
    rec = results.Recorder(kept.names, len(kept.data), sink, block=7)
    for row in kept.data:
        rec.add(row)
    assert rec.finish() is None
    sink.commit({})
    assert (tmp_path / "b.csv").read_bytes() == (tmp_path / "s.csv").read_bytes()


def test_the_mean_delay_of_equal_delays_is_that_delay():
    """Three delivered delays of 0.1 s: in doubles 0.1 + 0.1 + 0.1 = 0.30000000000000004, and
    a third of it is above 0.1, so the sidecar's mean exceeded its max; the mean of equal
    values is the value, in memory and streamed alike."""
    from sysdesc.run import results
    from sysdesc.run.scaffold import summary_of
    names = ("time", "channel.delay_to_slave")
    data = np.array([[0.0, 0.1], [1.0, 0.1], [2.0, 0.1], [3.0, 0.1]])
    rec = results.Recorder(names, len(data), None, summarise=names[1:])
    for row in data:
        rec.add(row)
    rec.finish()
    assert summary_of(names, data) == rec.summary() == {names[1]: {"min": 0.1, "mean": 0.1, "max": 0.1}}


@pytest.mark.parametrize("value, words", [("", "--fmu-dir '' names no folder"),
                                          ("f.csv", "--fmu-dir: 'f.csv' is a file, not the folder")])
def test_an_fmu_dir_that_names_no_folder_says_so(tmp_path, monkeypatch, capsys, value, words):
    """--fmu-dir '' meant the current folder (--out '' is refused), and a file advised
    `teleop build --out f.csv`, which cannot write a folder there."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f.csv").write_text("time\n")
    for argv in (["run", "free_space", "--fmu-dir", value], ["params", "--fmu-dir", value]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"teleop: error: {words}") and err.count("\n") == 1, err
