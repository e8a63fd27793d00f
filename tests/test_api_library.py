"""The Python API as a library user meets it, in a notebook or a script (from an audit):
figures that are freed and leave the caller's backend alone, a Result of doubles, a
comparison that is false when it fails, paths that hold after a change of folder, results
that share nothing, numpy's scalars taken as numbers, and a sweep called from a script
without a main guard said in one line."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import sysdesc


def test_figures_handed_back_are_not_kept_and_the_backend_is_the_callers():
    """Each r.plot() stayed in pyplot's registry (memory doubled over 40, and a RuntimeWarning
    past 20), and every call switched the caller's backend to Agg (a notebook's inline one
    stopped showing figures)."""
    code = textwrap.dedent("""
        import warnings, matplotlib
        matplotlib.use("svg")
        import matplotlib.pyplot as plt
        import sysdesc
        warnings.simplefilter("error")
        r = sysdesc.run_python("obstacle", stop_time=0.05, output_interval=0.01)
        figures = [r.plot() for _ in range(25)]
        print(len(plt.get_fignums()), matplotlib.get_backend(), type(figures[0]).__name__)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["0", "svg", "Figure"]


def test_a_result_of_integers_holds_their_values_as_doubles():
    """structured() viewed int64 bits as doubles: the row (0, 1) read as (0, 5e-324)."""
    r = sysdesc.Result(["time", "a.x"], [[0, 1], [1, 2]])
    assert r.data.dtype == np.float64
    assert r.structured().tolist() == [(0.0, 1.0), (1.0, 2.0)]
    with pytest.raises(sysdesc.InputError, match=r"rows of 2 numbers, one for each of its names, not an array "
                                                 r"of shape \(3, 5\)"):
        sysdesc.Result(["time", "a.x"], np.zeros((3, 5)))
    with pytest.raises(sysdesc.InputError, match="rows of numbers"):
        sysdesc.Result(["time", "a.x"], [["0", "x"]])


def test_a_failed_comparison_is_false(tmp_path):
    """`assert sysdesc.compare(a, b)` passed a comparison whose .passed was False."""
    t = np.linspace(0.0, 1.0, 11)
    for name, y in (("a.csv", t), ("b.csv", 1.0 - t)):
        (tmp_path / name).write_text("time,x\n" + "".join(f"{float(u)!r},{float(v)!r}\n" for u, v in zip(t, y)))
    failed = sysdesc.compare(tmp_path / "a.csv", tmp_path / "b.csv")
    same = sysdesc.compare(tmp_path / "a.csv", tmp_path / "a.csv")
    assert (failed.passed, bool(failed), bool(failed.columns[0])) == (False, False, False)
    assert (same.passed, bool(same), bool(same.columns[0])) == (True, True, True)


def test_a_streamed_result_of_a_relative_out_reads_back_after_a_change_of_folder(tmp_path, monkeypatch):
    """After os.chdir the rows were looked up from the new folder, and the error blamed a
    rewrite that had not happened."""
    (tmp_path / "d1").mkdir()
    (tmp_path / "d2").mkdir()
    monkeypatch.chdir(tmp_path / "d1")
    r = sysdesc.run_python("bolt", stop_time=0.01, out="r.csv")
    kept = sysdesc.run_python("bolt", stop_time=0.01)
    monkeypatch.chdir(tmp_path / "d2")
    assert np.array_equal(r.data, kept.data)


def test_fmus_built_into_a_relative_folder_are_named_absolutely(fmus, monkeypatch):
    monkeypatch.chdir(fmus["MasterSide"].parent.parent)
    built = sysdesc.build_fmus(fmus["MasterSide"].parent.name)
    assert all(p.is_absolute() and p == fmus[name] for name, p in built.items())


def test_results_of_one_batch_share_nothing():
    """The cases' metadata held one dict of versions: editing one result's changed its
    siblings'."""
    a, b = sysdesc.run_batch("obstacle", [{}, {}], stop_time=0.01)
    a.meta["versions"]["numpy"] = "edited"
    assert b.meta["versions"]["numpy"] == np.__version__


def test_numpy_scalars_are_numbers_to_the_channel():
    """np.int64(0) and np.float32(0.1) were refused as no number, np.float64 taken."""
    import channel
    assert channel.ChannelConfig(delay=np.int64(0)).delay == 0
    assert channel.ChannelConfig(delay=np.float32(0.25)).delay == 0.25
    with pytest.raises(ValueError, match="must be a non-negative number of seconds"):
        channel.ChannelConfig(delay=np.float64(-1.0))


def test_a_sweep_called_by_a_script_without_a_main_guard_says_so(tmp_path):
    """Each worker imports the script and ran the sweep again: "--out r.csv: in use by another
    sweep", then "Nanny failed to start" in a RuntimeError. Now the worker's and the
    script's errors say what to do, and the sweep leaves nothing."""
    (tmp_path / "s.toml").write_text('scenario = "free_space"\nengine = "python"\nstop_time = 0.01\n'
                                     '[grid]\ndelay = [0.01, 0.02]\n')
    (tmp_path / "unguarded.py").write_text('import sysdesc\nsysdesc.run_sweep("s.toml", "r.csv", workers=1, '
                                           'progress=False)\n')
    proc = subprocess.run([sys.executable, "unguarded.py"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    advice = 'must do so under `if __name__ == "__main__":`'
    assert proc.returncode != 0 and proc.stderr.strip().splitlines()[-1].startswith(
        "sysdesc.errors.SpecError: the sweep's workers did not start") and advice in proc.stderr.splitlines()[-1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml", "unguarded.py"]
