"""What a tester does to break the command line: signals, hostile archives, outputs that
are not plain files, options that demand unbounded resources."""

import json
import errno
import os
import signal
import stat
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from sysdesc.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def fmu_cache(fmus, monkeypatch):
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(fmus["MasterSide"].parent))


def run(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


# -- signals ----------------------------------------------------------------------------------

def start_teleop(args, cwd, tmp):
    env = {**os.environ, "TMPDIR": str(tmp)}
    return subprocess.Popen([sys.executable, "-m", "sysdesc.cli", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_the_loop(proc, cwd, deadline=60.0):
    """Until the run's temporary CSV has rows in it: the loop is running."""
    start = time.monotonic()
    while time.monotonic() - start < deadline:
        temps = [p for p in cwd.iterdir() if p.name.endswith(".tmp") and p.name.startswith(".r.csv.")]
        if temps and temps[0].stat().st_size > 0 or proc.poll() is not None:
            return
        time.sleep(0.05)
    raise AssertionError("the run never started")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
@pytest.mark.parametrize("target", ["scenario", "archive"])
def test_a_signal_stops_the_fmu_engine_cleanly(tmp_path, sig, target, fmus):
    work, tmp = tmp_path / "work", tmp_path / "tmp"
    work.mkdir()
    tmp.mkdir()
    what = "obstacle"
    if target == "archive":
        assert subprocess.run([sys.executable, "-m", "sysdesc.cli", "ssp", "obstacle", "--out", str(tmp_path / "o.ssp")],
                              env={**os.environ}, capture_output=True).returncode == 0
        what = str(tmp_path / "o.ssp")
    proc = start_teleop(["run", what, "--stop-time", "600", "--output-interval", "0.001", "--out", "r.csv"], work, tmp)
    wait_for_the_loop(proc, work)
    time.sleep(0.3)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err
    assert err == f"teleop: interrupted by {signal.Signals(sig).name}\n", err   # one shape, whichever signal
    assert list(work.iterdir()) == []               # neither the result nor a temporary file
    assert list(tmp.iterdir()) == []                # no extracted archive, no co-simulation folder


@pytest.mark.slow
def test_what_a_killed_run_left_in_the_temporary_folder_the_next_run_removes(tmp_path):
    """SIGKILL cannot be caught: a run of an archive killed so leaves the archive's folder and
    the co-simulation's (some 6 MB of FMUs) in TMPDIR. No process holds them, so once they
    are older than a minute the next run there removes them, and only them."""
    work, tmp = tmp_path / "work", tmp_path / "tmp"
    work.mkdir()
    tmp.mkdir()
    assert subprocess.run([sys.executable, "-m", "sysdesc.cli", "ssp", "obstacle", "--out", str(tmp_path / "o.ssp")],
                          capture_output=True).returncode == 0
    proc = start_teleop(["run", str(tmp_path / "o.ssp"), "--stop-time", "600", "--out", "r.csv"], work, tmp)
    wait_for_the_loop(proc, work)
    proc.kill()
    proc.communicate(timeout=60)
    left = sorted(p.name.split("_")[1] for p in tmp.iterdir())
    assert left == ["cosim", "ssp"], left
    other = tmp / "teleop_notes"                    # not one of ours: kept, however old
    other.mkdir()
    young = tmp / "teleop_cosim_young"              # may be a run's that has not locked it yet
    young.mkdir()
    an_hour_ago = time.time() - 3600
    for p in tmp.iterdir():
        if p != young:
            os.utime(p, (an_hour_ago, an_hour_ago))
    proc = start_teleop(["run", "bolt", "--stop-time", "0.05", "--out", "b.csv"], work, tmp)
    assert proc.wait(timeout=120) == 0
    assert sorted(p.name for p in tmp.iterdir()) == ["teleop_cosim_young", "teleop_notes"]


@pytest.mark.slow
def test_a_build_cut_short_leaves_a_folder_the_next_build_removes(tmp_path):
    """A build interrupted while it cleaned up its TemporaryDirectory left it half removed
    (2–3 MB of staged physics and FMUs), and nothing removed a teleop_build_ folder, ever.
    Killed outright in the middle of its work, a build leaves its folder unheld: a minute
    later, the next build removes it."""
    work, tmp = tmp_path / "work", tmp_path / "tmp"
    work.mkdir()
    tmp.mkdir()
    proc = start_teleop(["build", "--out", "first"], work, tmp)
    start = time.monotonic()
    while not any(p.name.startswith("teleop_build_") for p in tmp.iterdir()) and time.monotonic() - start < 60:
        time.sleep(0.01)
    proc.kill()
    proc.communicate(timeout=60)
    left = [p for p in tmp.iterdir() if p.name.startswith("teleop_build_")]
    assert len(left) == 1, list(tmp.iterdir())
    an_hour_ago = time.time() - 3600
    os.utime(left[0], (an_hour_ago, an_hour_ago))
    proc = start_teleop(["build", "--out", "second"], work, tmp)
    assert proc.wait(timeout=300) == 0, proc.stderr.read()
    assert list(tmp.iterdir()) == [] and (work / "second" / "Channel.fmu").is_file()


@pytest.mark.slow
def test_a_build_killed_inside_pythonfmus_builder_leaves_nothing_for_good(tmp_path):
    """PythonFMU's builder makes a temporary folder of its own (pythonfmu_*); a build killed
    while it was there left it in TMPDIR for good. Killed at that moment (the process kills
    itself as the builder makes it), the build leaves only its own held folder, which the next
    build removes."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    code = f"""
import os, signal, tempfile
real = tempfile.TemporaryDirectory
class Killed(real):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        if kwargs.get("prefix") == "pythonfmu_":
            os.kill(os.getpid(), signal.SIGKILL)
tempfile.TemporaryDirectory = Killed
from fmus.build import build
build({str(tmp_path / "first")!r}, force=True)
"""
    env = {**os.environ, "TMPDIR": str(tmp)}
    died = subprocess.run([sys.executable, "-c", code], env=env, cwd=Path(__file__).parents[1])
    assert died.returncode == -signal.SIGKILL
    left = list(tmp.iterdir())
    assert [p.name[:len("teleop_build_")] for p in left] == ["teleop_build_"], left
    assert any(p.name.startswith("pythonfmu_") for p in left[0].iterdir())
    an_hour_ago = time.time() - 3600
    os.utime(left[0], (an_hour_ago, an_hour_ago))
    proc = start_teleop(["build", "--out", "second"], tmp_path, tmp)
    assert proc.wait(timeout=300) == 0, proc.stderr.read()
    assert list(tmp.iterdir()) == []


def test_a_temporary_folder_a_process_holds_is_never_taken_for_abandoned(tmp_path):
    from sysdesc.files import held_folder, release_folder, remove_abandoned
    folder, fd = held_folder("teleop_cosim_", tmp_path)
    old = time.time() - 3600
    os.utime(folder, (old, old))
    assert remove_abandoned(tmp_path) == [] and os.path.isdir(folder)
    os.close(fd)                                    # its process ended without removing it
    assert remove_abandoned(tmp_path) == [folder] and not os.path.exists(folder)
    folder, fd = held_folder("teleop_ssp_", tmp_path)
    release_folder(folder, fd)
    assert list(tmp_path.iterdir()) == []


def test_a_process_killed_before_it_marked_its_folder_leaves_it_for_the_next_to_remove(tmp_path):
    """Killed between mkdtemp and writing the mark (a build killed the moment its folder
    appeared, as the test above may catch it), a process left an empty folder that nothing
    took for its own, ever. An empty folder named as ours, an hour old and held by no
    process, is now removed by the next one made beside it; a young one is left (its
    process may be about to lock it), and so is one that is not empty (the user's)."""
    code = f"""
import os, signal, tempfile
real = tempfile.mkdtemp
def killed(*args, **kwargs):
    real(*args, **kwargs)
    os.kill(os.getpid(), signal.SIGKILL)
tempfile.mkdtemp = killed
from sysdesc.files import held_folder
held_folder("teleop_build_", {str(tmp_path)!r})
"""
    died = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).parents[1])
    assert died.returncode == -signal.SIGKILL
    (left,) = tmp_path.iterdir()
    assert left.name.startswith("teleop_build_") and list(left.iterdir()) == []
    from sysdesc.files import held_folder, release_folder
    young = tmp_path / "teleop_run_abcd1234"
    young.mkdir()
    theirs = tmp_path / "teleop_run_wxyz6789"
    theirs.mkdir()
    (theirs / "notes.txt").write_text("kept\n")
    old = time.time() - 3600
    for folder in (left, theirs):
        os.utime(folder, (old, old))
    folder, fd = held_folder("teleop_cosim_", tmp_path)
    release_folder(folder, fd)
    assert sorted(tmp_path.iterdir()) == [young, theirs] and (theirs / "notes.txt").read_text() == "kept\n"


def test_a_users_folder_named_like_a_temporary_one_is_never_removed(tmp_path):
    """Folders of the user's own beside the temporary ones, old and held by no process, whose
    names begin as ours do (and one of mkdtemp's length): a new temporary folder made beside
    them leaves them, their files and all, and takes only an abandoned one of its own kind."""
    from sysdesc.files import held_folder, release_folder
    theirs = [tmp_path / n for n in ("teleop_run_results_2024", "teleop_build_notes", "teleop_cosim_abcd1234")]
    old = time.time() - 3600
    for folder in theirs:
        folder.mkdir()
        (folder / "result.csv").write_text("precious\n")
        os.utime(folder, (old, old))
    abandoned, fd = held_folder("teleop_run_", tmp_path)
    os.close(fd)                                    # its process was killed
    os.utime(abandoned, (old, old))
    folder, fd = held_folder("teleop_cosim_", tmp_path)
    try:
        assert all((f / "result.csv").read_text() == "precious\n" for f in theirs)
        assert not os.path.exists(abandoned)
    finally:
        release_folder(folder, fd)
    assert sorted(tmp_path.iterdir()) == sorted(theirs)


def signalled_sweep(folder, engine: str, stop: float, runs: int, sig, env=None):
    """An obstacle sweep of ``runs`` delays in its own process group, ``sig`` sent to the
    group once a run has finished; the process and its stderr."""
    (folder / "s.toml").write_text(f'scenario = "obstacle"\nengine = "{engine}"\nstop_time = {stop}\n'
                                   f'[grid]\ndelay = {{start = 0.0, stop = 0.5, num = {runs}}}\n')
    proc = subprocess.Popen([sys.executable, "-m", "sysdesc.cli", "sweep", "s.toml", "--workers", "2", "--out",
                             "r.parquet"], cwd=folder, env={**os.environ, **(env or {})}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    parts = folder / "r.parquet.parts"
    start = time.monotonic()
    while not list(parts.glob("*.json")) and proc.poll() is None and time.monotonic() - start < 120:
        time.sleep(0.1)
    os.killpg(proc.pid, sig)
    return proc, proc.communicate(timeout=120)[1]


@pytest.mark.slow
def test_ctrl_c_on_a_sweep_is_one_line_and_it_resumes(tmp_path):
    """A terminal's Ctrl-C reaches the whole process group, the Dask workers too: each
    printed its KeyboardInterrupt, and the scheduler its cancelled tasks (dozens of lines).
    Now the sweep alone takes it, says how many runs it keeps and that they resume, and
    "interrupted": two lines, not dozens."""
    proc, err = signalled_sweep(tmp_path, "python", 1.0, 40, signal.SIGINT)
    kept = len(list((tmp_path / "r.parquet.parts").glob("*.json")))
    assert 0 < kept < 40
    assert proc.returncode == 130 and err == (f"teleop: {kept} finished runs kept in r.parquet.parts; the same "
                                              "command resumes\nteleop: interrupted by SIGINT\n"), err
    done = subprocess.run([sys.executable, "-m", "sysdesc.cli", "sweep", "s.toml", "--workers", "2", "--out",
                           "r.parquet"], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0 and f"{40 - kept} ran" in done.stdout, done.stderr


@pytest.mark.slow
def test_a_sigterm_to_a_sweeps_process_group_leaves_no_temporary_folder(tmp_path, fmus):
    """systemd, a CI's cancel and `kill -- -PGID` signal every process of the group: the
    workers died to SIGTERM's default action inside their runs, and each run in flight left
    its folder (some 3 MB on the FMU engine) in the temporary folder for good. The runs'
    folders are in the cluster's scratch space now, which the sweep removes with it."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {"TMPDIR": str(tmp), "TELEOP_FMU_CACHE": str(fmus["MasterSide"].parent)}
    proc, err = signalled_sweep(tmp_path, "fmu", 2.0, 20, signal.SIGTERM, env)
    assert proc.returncode == 143, err
    assert 0 < len(list((tmp_path / "r.parquet.parts").glob("*.json"))) < 20
    assert list(tmp.iterdir()) == []


# interrupting `teleop` while it imports numpy and fmpy: what the import of the library
# raises when a Ctrl-C arrives in it (deterministic, unlike a signal's timing)
INTERRUPTED_IMPORT = """
import builtins, sys
real = builtins.__import__
def interrupted(name, *args, **kwargs):
    if name.split(".")[0] in ("numpy", "fmpy"):
        raise KeyboardInterrupt
    return real(name, *args, **kwargs)
builtins.__import__ = interrupted
from sysdesc.cli import main
sys.exit(main(["run", "free_space", "--out", "r.csv"]))
"""


def test_ctrl_c_while_the_library_is_imported_is_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-c", INTERRUPTED_IMPORT], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert (proc.returncode, proc.stderr, proc.stdout) == (130, "teleop: interrupted by SIGINT\n", "")
    assert list(tmp_path.iterdir()) == []



# a Ctrl-C that comes while an extension initialises, as lxml.etree's does: the handler's
# KeyboardInterrupt raised inside a call whose errors the initialisation drops, or turns into
# its own error (numpy's ImportError); raise_signal runs the handler there, deterministically
SIGNAL_IN_AN_IMPORT = """
import builtins, signal, sys
real, done = builtins.__import__, []
def importing(name, *args, **kwargs):
    if name.split(".")[0] == "lxml" and not done:
        done.append(name)
        try:
            signal.raise_signal(signal.SIGINT)
        except BaseException as e:
            if {turned!r}:
                raise ImportError("the initialisation failed") from e
    return real(name, *args, **kwargs)
builtins.__import__ = importing
from sysdesc.cli import main
sys.exit(main(["run", "free_space", "--engine", "python", "--stop-time", "1", "--out", "r.csv"]))
"""


@pytest.mark.parametrize("turned", [False, True], ids=["swallowed", "turned-into-an-ImportError"])
def test_ctrl_c_inside_an_extensions_import_is_not_lost(tmp_path, turned):
    """A real SIGINT 0.4-0.6 s into `teleop run` on a busy machine came inside lxml's
    initialisation, which dropped its KeyboardInterrupt: the run went on and exited 0."""
    proc = subprocess.run([sys.executable, "-c", SIGNAL_IN_AN_IMPORT.format(turned=turned)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert (proc.returncode, proc.stderr, proc.stdout) == (130, "teleop: interrupted by SIGINT\n", "")
    assert list(tmp_path.iterdir()) == []


# as lxml is first imported, something happens: a signal comes, or the import fails
WHILE_IMPORTING = """
import builtins, signal, sys
real, done = builtins.__import__, []
def importing(name, *args, **kwargs):
    if name.split(".")[0] == "lxml" and not done:
        done.append(name)
        {happens}
    return real(name, *args, **kwargs)
builtins.__import__ = importing
from sysdesc.cli import main
sys.exit(main(["run", "free_space", "--engine", "python", "--stop-time", "1", "--out", "r.csv"]))
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_terminating_signal_during_the_import_is_reported(tmp_path, sig):
    """SIGTERM or SIGHUP in the second the library takes to import under load killed
    `teleop` without a word (not yet taken: the default action); 128 + its number, as a
    shell reports a process it killed, and one line."""
    script = WHILE_IMPORTING.format(happens=f"signal.raise_signal({int(sig)})")
    proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 128 + sig and proc.stdout == "", proc.stderr
    assert proc.stderr == f"teleop: interrupted by {sig.name}\n"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("error", ["ImportError('failed to map segment from shared object')", "MemoryError()"])
def test_a_library_that_cannot_be_loaded_is_one_line(tmp_path, error):
    """Under `ulimit -v 150000` the dynamic loader cannot map lxml's extension: the
    ImportError's traceback was all that `teleop` said."""
    script = WHILE_IMPORTING.format(happens=f"raise {error}")
    proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    kind = error.split("(")[0]
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.startswith(f"teleop: error: the library could not be loaded: {kind}") and proc.stderr.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("engine", ["python", "fmu"])
def test_a_result_file_over_the_size_limit_is_named_not_an_fmu(tmp_path, engine):
    """A file-size limit (`ulimit -f`) stops the CSV's writing with EFBIG: the FMU engine
    said "component 'slave' failed in getReal", blaming an FMU for the result file. The
    limit is above the largest file an FMU unpacks (its 346 kB binary) and below the 1.6 MB
    of the CSV."""
    import resource
    proc = subprocess.run([sys.executable, "-m", "sysdesc.cli", "run", "free_space", "--engine", engine,
                           "--stop-time", "5", "--out", "r.csv"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300, preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (600_000, 600_000)))
    assert proc.returncode == 1 and proc.stderr.count("\n") == 1, proc.stderr
    assert "File too large" in proc.stderr and "r.csv" in proc.stderr and "component" not in proc.stderr, proc.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("sig, engine", [(signal.SIGHUP, "python"), (signal.SIGHUP, "fmu"), (signal.SIGINT, "fmu")],
                         ids=["nohup-python", "nohup-fmu", "background-job-fmu"])
def test_a_signal_the_process_was_started_ignoring_stays_ignored(tmp_path, sig, engine):
    """`nohup teleop run …` ignores SIGHUP, and a shell script's `teleop run … &` SIGINT, so
    that the run outlives the terminal: `teleop` took them anyway and stopped the run."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "sysdesc.cli", "run", "free_space", "--engine", engine,
                             "--stop-time", "20", "--out", "r.csv"], cwd=tmp_path, env={**os.environ, "TMPDIR": str(tmp)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(sig, signal.SIG_IGN))
    wait_for_the_loop(proc, tmp_path)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0 and "interrupted" not in err, err
    assert (tmp_path / "r.csv").is_file()


def test_the_package_imports_its_api_when_first_used():
    """`import sysdesc` imports nothing heavy (what keeps an early Ctrl-C to one line), and
    the API and the modules under it are there as an eager import gave them."""
    code = ("import sys, sysdesc\n"
            "light = 'numpy' not in sys.modules\n"
            "print(light, callable(sysdesc.tools.sweep.load_results), sysdesc.RunFailure.__mro__[1].__name__,\n"
            "      'run_python' in dir(sysdesc))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.split() == ["True", "True", "TeleopError", "True"], out.stderr


@pytest.mark.parametrize("after", [0.15, 0.3, 0.45])
def test_ctrl_c_in_the_first_half_second_prints_no_traceback(tmp_path, tmp_path_factory, after):
    """A real SIGINT while `teleop` starts (the import of the library took 0.3–0.6 s):
    no traceback, an interrupted status, nothing written. Timed from the end of Python's own
    start (its site import, as a sitecustomize marks it), which on a busy machine took more
    than 0.15 s, and in which Python itself prints a KeyboardInterrupt's traceback (as it does
    in the 7 ms that importing sysdesc.cli takes before main can catch one)."""
    hook = tmp_path_factory.mktemp("hook")
    mark = hook / "started"
    (hook / "sitecustomize.py").write_text(f"open({str(mark)!r}, 'w').close()\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(hook), os.environ.get("PYTHONPATH")]))}
    # as the teleop script starts: main imported, no runpy
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from sysdesc.cli import main; sys.exit(main())",
                             "run", "free_space", "--engine", "python", "--stop-time", "600", "--out", "r.csv"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 60
    while not mark.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    assert mark.exists(), proc.communicate()[1]
    time.sleep(after)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert "Traceback" not in err
    assert proc.returncode in (130, -signal.SIGINT), err       # killed before Python's handler is up
    assert err in ("", "teleop: interrupted by SIGINT\n")
    assert list(tmp_path.iterdir()) == []


# -- outputs ----------------------------------------------------------------------------------

def temporaries(folder, name="r.csv"):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(f".{name}.") and p.name.endswith(".tmp"))


def backdate(folder, names, seconds=3600):
    past = time.time() - seconds
    for n in names:
        os.utime(folder / n, (past, past))


@pytest.mark.slow
def test_a_run_killed_outright_leaves_temporaries_the_next_write_removes(tmp_path, monkeypatch, capsys):
    """SIGKILL leaves the streamed CSV (and its JSON) under their temporary names: nothing in
    the process can remove them. The next run to the same --out does, once no writer holds them."""
    work = tmp_path / "work"
    work.mkdir()
    proc = start_teleop(["run", "free_space", "--engine", "python", "--stop-time", "1000", "--out", "r.csv"],
                        work, tmp_path)
    wait_for_the_loop(proc, work)
    proc.kill()
    proc.communicate(timeout=60)
    left = temporaries(work)
    assert len(left) == 1 and len(temporaries(work, "r.json")) == 1      # the bug's premise
    backdate(work, left + temporaries(work, "r.json"))
    monkeypatch.chdir(work)
    assert main(["run", "free_space", "--engine", "python", "--stop-time", "0.05", "--out", "r.csv"]) == 0
    assert sorted(p.name for p in work.iterdir()) == ["r.csv", "r.json"]


def test_temporaries_a_writer_holds_or_just_made_are_kept(tmp_path, monkeypatch, capsys):
    import fcntl
    monkeypatch.chdir(tmp_path)
    held, young, old = ".r.csv.held0000.tmp", ".r.csv.young000.tmp", ".r.csv.old00000.tmp"
    other = ".r.csv.old.tmp"                      # no name mkstemp gives: not ours
    for n in (held, young, old, other):
        (tmp_path / n).write_text("x")
    backdate(tmp_path, [held, old, other])
    fd = os.open(tmp_path / held, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX)                # a writer still at work
    try:
        assert main(["run", "free_space", "--engine", "python", "--stop-time", "0.05", "--out", "r.csv"]) == 0
        assert temporaries(tmp_path) == sorted([held, young, other])
    finally:
        os.close(fd)
    assert main(["run", "free_space", "--engine", "python", "--stop-time", "0.05", "--out", "r.csv"]) == 0
    assert temporaries(tmp_path) == sorted([young, other])


def test_a_write_removes_the_stale_temporaries_of_the_other_outputs_of_its_folder(tmp_path, monkeypatch, capsys):
    """A process killed while writing r1.csv left its temporary file until r1.csv was written
    again: runs killed under a new --out each time (a script's r_$i.csv) left theirs for good.
    A write of r2.csv removes it, and what atomic_files did not make is kept whatever its age."""
    monkeypatch.chdir(tmp_path)
    killed = ("import os\nfrom sysdesc.files import atomic_files\nwith atomic_files('r1.csv') as (tmp,):\n"
              "    open(tmp, 'w').write('t,x\\n0,')\n    os._exit(9)\n")        # killed outright, half-written
    assert subprocess.run([sys.executable, "-c", killed], cwd=tmp_path, timeout=120).returncode == 9
    left = [p.name for p in tmp_path.iterdir()]
    assert len(left) == 1 and left[0].startswith(".r1.csv."), left          # the bug's premise
    theirs = [".notes.txt.abcd1234.tmp", ".r1.csv.teleop.tmp", ".r1.csv.abcd1234.teleop.tmpx"]
    for n in theirs:
        (tmp_path / n).write_text("x")
    backdate(tmp_path, left + theirs)
    assert main(["run", "free_space", "--engine", "python", "--stop-time", "0.05", "--out", "r2.csv"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(theirs + ["r2.csv", "r2.json"])


def test_an_out_of_the_longest_name_the_system_takes_is_written(tmp_path, monkeypatch, capsys):
    """A file name is at most 255 bytes (NAME_MAX): its temporary files, ".NAME.XXXXXXXX.tmp",
    14 bytes longer, were not, and `--out` of 241 to 250 bytes was refused "File name too
    long". Their names carry the first 200 bytes of it; a stale one is still removed."""
    monkeypatch.chdir(tmp_path)
    name = "é" * 125 + ".csv"                     # 254 bytes, its sidecar 255
    stale = "." + (name.encode()[:200]).decode() + ".old00000.tmp"
    (tmp_path / stale).write_text("x")
    backdate(tmp_path, [stale])
    assert main(["run", "free_space", "--engine", "python", "--stop-time", "0.05", "--out", name]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([name, name[:-4] + ".json"])


def test_out_refuses_what_is_not_a_regular_file(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    code, _, err = run(["run", "free_space", "--engine", "python", "--stop-time", "0.01", "--out", str(fifo)], capsys)
    assert code == 2 and "not a regular file" in err and stat.S_ISFIFO(os.stat(fifo).st_mode)
    code, _, err = run(["run", "free_space", "--engine", "python", "--stop-time", "0.01", "--out", "/dev/null"], capsys)
    assert code == 2 and stat.S_ISCHR(os.stat("/dev/null").st_mode)
    from sysdesc import InputError, write_result
    from sysdesc.run.results import Result
    r = Result(("time",), np.zeros((1, 1)))
    for target in ("/dev/null", str(fifo)):
        with pytest.raises(InputError, match="not a regular file"):
            write_result(target, r)
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    code, _, err = run(["run", "free_space", "--engine", "python", "--stop-time", "0.01", "--out", "x.json"], capsys)
    assert code == 2 and ".csv" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe.csv"]


def test_out_keeps_the_mode_and_writes_through_a_link(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    real = tmp_path / "real.csv"
    real.write_text("old\n")
    os.chmod(real, 0o640)
    (tmp_path / "link.csv").symlink_to(real)
    code, _, err = run(["run", "free_space", "--engine", "python", "--stop-time", "0.01", "--out", "link.csv"], capsys)
    assert code == 0, err
    assert (tmp_path / "link.csv").is_symlink() and real.read_text().startswith('"time"')
    assert stat.S_IMODE(os.stat(real).st_mode) == 0o640


def test_two_runs_to_one_out_leave_a_matching_pair(tmp_path):
    """The CSV and the JSON are renamed together: whichever run finishes last owns both."""
    procs = [subprocess.Popen([sys.executable, "-m", "sysdesc.cli", "run", "free_space", "--engine", "python",
                               "--stop-time", "0.3", "--delay", str(d), "--out", "r.csv"], cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for d in (0.05, 0.1, 0.15, 0.25)]
    assert [p.wait(timeout=120) for p in procs] == [0, 0, 0, 0]
    meta = json.loads((tmp_path / "r.json").read_text())
    data = np.loadtxt(tmp_path / "r.csv", delimiter=",", skiprows=1)
    header = (tmp_path / "r.csv").read_text().splitlines()[0].split(",")
    delay = data[:, header.index('"channel.delay_to_slave"')]
    assert delay[-1] == pytest.approx(meta["channel"]["delay"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv", "r.json"]


# -- compare --------------------------------------------------------------------------------

def write_csv(path, rows, names=("time", "x")):
    path.write_text(",".join(f'"{n}"' for n in names) + "\n" + "".join(",".join(map(repr, r)) + "\n" for r in rows))
    return path


def test_compare_refuses_time_that_goes_backwards(tmp_path, capsys):
    good = write_csv(tmp_path / "g.csv", [(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)])
    bad = write_csv(tmp_path / "b.csv", [(0.0, 0.0), (2.0, 1.0), (1.0, 2.0)])
    code, _, err = run(["compare", str(bad), str(good)], capsys)
    assert code == 2 and "time goes backwards at row 3" in err
    code, _, err = run(["compare", str(good), str(bad)], capsys)
    assert code == 2 and "backwards" in err


def test_compare_fails_a_column_of_nan(tmp_path, capsys):
    t = [float(a) for a in np.linspace(0, 1, 101)]
    ref = write_csv(tmp_path / "r.csv", [(a, a) for a in t])
    mostly_nan = write_csv(tmp_path / "n.csv", [(a, a if i < 2 else float("nan")) for i, a in enumerate(t)])
    code, out, _ = run(["compare", str(mostly_nan), str(ref)], capsys)
    assert code == 1 and "FAIL" in out and "0 of 1 columns pass" in out
    code, out, _ = run(["compare", str(ref), str(ref)], capsys)
    assert code == 0 and "1 of 1 columns pass" in out


# -- caches -----------------------------------------------------------------------------------

def test_a_read_only_cache_is_used_and_a_rebuild_leaves_one_copy(fmus, tmp_path, monkeypatch, capsys):
    import shutil
    cache = tmp_path / "cache"
    shutil.copytree(fmus["MasterSide"].parent, cache)
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(cache))
    code, _, err = run(["run", "bolt", "--stop-time", "0.05", "--out", str(tmp_path / "a.csv")], capsys)
    assert code == 0, err
    unzipped = cache / "unzipped"
    first = sorted(p.name for p in unzipped.iterdir())
    assert len(first) == 3
    # a newer build of the same FMUs: the cache keeps the new unpacked copy only
    for f in cache.glob("*.fmu"):
        os.utime(f, ns=(time.time_ns(), time.time_ns() + 10**9))
    assert run(["run", "bolt", "--stop-time", "0.05", "--out", str(tmp_path / "b.csv")], capsys)[0] == 0
    second = sorted(p.name for p in unzipped.iterdir())
    assert len(second) == 3 and not set(first) & set(second)
    # read-only (as root, chmod would not stop us: the file system's refusal is simulated)
    import sysdesc.run.orchestrator as orchestrator
    real = orchestrator.tempfile.mkdtemp

    def refuse_in_cache(*args, dir=None, **kw):
        if dir is not None and str(dir).startswith(str(unzipped)):
            raise PermissionError(13, "Read-only file system")
        return real(*args, dir=dir, **kw)

    monkeypatch.setattr(orchestrator.tempfile, "mkdtemp", refuse_in_cache)
    for f in cache.glob("*.fmu"):
        os.utime(f, ns=(time.time_ns(), time.time_ns() + 2 * 10**9))
    code, _, err = run(["run", "bolt", "--stop-time", "0.05", "--out", str(tmp_path / "c.csv")], capsys)
    assert code == 0, err
    assert sorted(p.name for p in unzipped.iterdir()) == second


# -- archives and descriptions that demand too much or make no sense ---------------------------

from test_cli_fmu import obstacle_ssp, rewrite  # noqa: E402, F401  (obstacle_ssp: a fixture)


@pytest.fixture
def archive(obstacle_ssp):
    return obstacle_ssp


def zeros_entry(dst, src, size):
    """An archive with an extra entry of ``size`` zero bytes (written in blocks: the archive
    stays small, the entry would not)."""
    import shutil
    shutil.copy(src, dst)
    with zipfile.ZipFile(dst, "a", zipfile.ZIP_DEFLATED) as z, z.open("resources/zeros.bin", "w", force_zip64=True) as f:
        block = bytes(1 << 20)
        for _ in range(size >> 20):
            f.write(block)
    return dst


def ssd_edit(old, new, count=1):
    return lambda s: s.replace(old, new, count)


DESCRIPTIONS = [
    ("stop before start", ssd_edit('startTime="0.0"', 'startTime="9.0"'), "before startTime"),
    ("step zero", lambda s: s.replace('step="0.001"', 'step="0.0"').replace('baseStepSize="0.001"', 'baseStepSize="0.0"')
     .replace('stepSize="0.001"', 'stepSize="0.0"'), "must be positive"),
    ("fed twice", ssd_edit('startElement="slave" startConnector="s_out_x" endElement="channel" endConnector="s_in_slave_x"',
                           'startElement="slave" startConnector="s_out_x" endElement="channel" endConnector="s_in_master_x"'),
     "is fed twice"),
    ("huge transport delay", ssd_edit('<ssd:Connection startElement="master"',
                                      '<ssd:Connection startElement="master"', 1), None),
]


@pytest.mark.parametrize("multiple,words", [("1.7", "whole number"), ("1e20", "from 1 to"), ("0", "whole number")])
def test_step_multiples_that_make_no_sense(fmus, tmp_path, capsys, multiple, words):
    import sysdesc
    system = sysdesc.teleop_system("obstacle", fmus)
    system.component("channel").step_multiple = 2
    sysdesc.write_ssp(system, tmp_path / "two.ssp")
    p = rewrite(tmp_path / "two.ssp", tmp_path / "m.ssp", edit=ssd_edit('stepMultiple="2"', f'stepMultiple="{multiple}"'))
    assert f'stepMultiple="{multiple}"' in zipfile.ZipFile(p).read("SystemStructure.ssd").decode()
    code, _, err = run(["run", str(p), "--out", str(tmp_path / "r.csv")], capsys)
    assert code == 2 and words in err and str(p) in err, err


@pytest.mark.parametrize("kind,edit,words", [d for d in DESCRIPTIONS if d[2]], ids=[d[0] for d in DESCRIPTIONS if d[2]])
def test_descriptions_that_make_no_sense(archive, tmp_path, capsys, kind, edit, words):
    p = rewrite(archive, tmp_path / "d.ssp", edit=edit)
    code, _, err = run(["run", str(p), "--out", str(tmp_path / "r.csv")], capsys)
    assert code == 2 and words in err and str(p) in err, err
    assert not (tmp_path / "r.csv").exists()


def test_an_entry_of_zeros_is_not_extracted(archive, tmp_path, capsys):
    p = zeros_entry(tmp_path / "z.ssp", archive, 64 << 20)
    assert p.stat().st_size < archive.stat().st_size + (1 << 20)
    # not referenced by the ssd: the run never extracts it (and runs)
    code, _, err = run(["run", str(p), "--stop-time", "0.01", "--out", str(tmp_path / "r.csv")], capsys)
    assert code == 0, err
    # referenced as a component's FMU: refused before extraction for its compression ratio
    q = rewrite(p, tmp_path / "z2.ssp", edit=ssd_edit('source="resources/SlaveSide.fmu"', 'source="resources/zeros.bin"'))
    code, _, err = run(["run", str(q), "--out", str(tmp_path / "s.csv")], capsys)
    assert code == 2 and "zip bomb" in err, err


@pytest.mark.parametrize("name,words", [("a" * 3000, "too long"), ("/".join(["d"] * 2000) + "/x", "too deep"),
                                        ("x" * 300 + "/y", "too long")])
def test_entry_names_no_file_system_takes(archive, tmp_path, capsys, name, words):
    p = rewrite(archive, tmp_path / "n.ssp", add=((name, b"x"),))
    code, _, err = run(["run", str(p), "--out", str(tmp_path / "r.csv")], capsys)
    assert code == 2 and "too long or too deep" in err and err.count("\n") == 1, err


def test_a_huge_transport_delay_is_refused_before_allocating(archive, tmp_path, capsys):
    def edit(s):
        return s.replace('endElement="channel" endConnector="s_in_master_x"/>',
                         'endElement="channel" endConnector="s_in_master_x"><ssd:Annotations>'
                         '<ssc:Annotation type="org.ipc-teleop"><teleop:Settings transportDelay="2e5"/>'
                         '</ssc:Annotation></ssd:Annotations></ssd:Connection>', 1)
    p = rewrite(archive, tmp_path / "t.ssp", edit=edit)
    assert "2e5" in zipfile.ZipFile(p).read("SystemStructure.ssd").decode()
    code, _, err = run(["run", str(p), "--stop-time", "100000", "--max-steps", "1000000000",
                        "--out", str(tmp_path / "r.csv")], capsys)
    assert code == 2 and "at most 10000000 in all" in err, err
    # a delay longer than the run holds only the run's steps: it runs
    code, _, err = run(["run", str(p), "--stop-time", "0.05", "--out", str(tmp_path / "r.csv")], capsys)
    assert code == 0, err


def test_transport_delays_are_bounded_together_not_one_by_one(archive, tmp_path, capsys):
    """Each of 6·10⁶ steps was under the bound on its own; 1024 such connections would have
    held some 300 GB."""
    def edit(s):
        for port in ("s_in_master_x", "s_in_master_y"):
            s = s.replace(f'endElement="channel" endConnector="{port}"/>',
                          f'endElement="channel" endConnector="{port}"><ssd:Annotations>'
                          '<ssc:Annotation type="org.ipc-teleop"><teleop:Settings transportDelay="6e3"/>'
                          '</ssc:Annotation></ssd:Annotations></ssd:Connection>', 1)
        return s
    p = rewrite(archive, tmp_path / "t.ssp", edit=edit)
    code, _, err = run(["run", str(p), "--stop-time", "10000", "--max-steps", "1000000000",
                        "--out", str(tmp_path / "r.csv")], capsys)
    assert code == 2 and "s_in_master_y" in err and "at most 10000000 in all" in err, err


def test_a_real_bound_to_an_integer_is_refused(archive, tmp_path, capsys):
    import re

    def edit(s):
        return re.sub(r'(name="environment_model">\s*)<ssv:Integer value="1"/>', r'\1<ssv:Real value="1.0"/>', s, count=1)
    p = rewrite(archive, tmp_path / "i.ssp", edit=edit)
    assert '<ssv:Real value="1.0"/>' in zipfile.ZipFile(p).read("SystemStructure.ssd").decode()
    code, _, err = run(["run", str(p), "--out", str(tmp_path / "r.csv")], capsys)
    assert code == 2 and "parameter 'environment_model' is a Real here and an Integer in its FMU" in err, err


@pytest.mark.parametrize("argv,words", [
    (["--set", "master.operator_model=4294967298"], "32-bit Integer"),
    (["--jitter", "0.01", "--seed", "2147483648"], "channel seed = 2147483648 is outside its range: a whole number "
                                                   "from 0 to 2147483647"),
    (["--set", "master.kc_t=nan"], "finite Real"),
    (["--step", "1e-9", "--stop-time", "1"], "1e+09 steps"),
])
@pytest.mark.parametrize("engine", ["fmu", "python"])
def test_values_that_do_not_fit_are_refused_on_both_engines(tmp_path, capsys, argv, words, engine, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(["run", "free_space", "--engine", engine, *argv], capsys)
    if engine == "python" and argv[0] == "--set" and "operator_model" in argv[1]:
        assert code == 2, err               # the in-process engine may refuse it for another reason
    else:
        assert code == 2 and words in err, err
    assert list(tmp_path.iterdir()) == []


# a virtual mass of 1e-9 kg; a drift correction of gain 1e4 from a tank of 1 nJ faded over its
# last pJ, which drives the slave's state to infinity within a step (math's sin then refuses it)
RUNAWAY = {"unstable": ["obstacle", "--stop-time", "0.3", "--set", "master.ipc_mass=1e-9"],
           "within a step": ["bolt", "--stop-time", "0.5", "--delay", "0.2", "--set", "master.b=3",
                             "--set", "slave.b=3", "--drift-compensation", "--set", "slave.drift_gain=1e4",
                             "--set", "slave.drift_tank_gate=1e-12", "--set", "slave.drift_tank0=1e-9",
                             "--set", "slave.drift_time=0", "--set", "slave.drift_alpha=0"]}


@pytest.mark.parametrize("case", list(RUNAWAY))
def test_a_state_that_runs_away_is_one_reason_on_both_engines(tmp_path, capsys, monkeypatch, case):
    """The in-process engine stops where the FMU does, with the FMU's reason (it used to write
    NaN rows, or say "math domain error"), and leaves nothing behind."""
    monkeypatch.chdir(tmp_path)
    reasons = []
    for engine in ("fmu", "python"):
        code, _, err = run(["run", *RUNAWAY[case], "--engine", engine], capsys)
        assert code == 1 and "state is no longer finite at t = " in err and "Traceback" not in err, err
        reasons.append(err[err.index("the "):].strip())
    assert reasons[0] == reasons[1]
    assert list(tmp_path.iterdir()) == []


def test_a_nan_in_the_metadata_is_written_as_strict_json(tmp_path):
    from sysdesc import write_result
    from sysdesc.run.results import Result
    r = Result(("time", "x"), np.array([[0.0, 1.0]]), {"odd": float("nan"), "deep": [1.0, float("inf")]})
    write_result(tmp_path / "r.csv", r)
    text = (tmp_path / "r.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"odd": None, "deep": [1.0, None]}


@pytest.mark.parametrize("grid,words", [("[grid]\ndelay = {start = 0, stop = 1, num = 100000000}\n", "num must be a whole number from 1"),
                                        ("grid = 5\n", "grid must be a table"),
                                        ("[grid]\nid = [1, 2]\n", "taken by a column"),
                                        ("[grid]\nerror = [1, 2]\n", "taken by a column"),
                                        ("[grid]\n\"channel.delay\" = {start = 0, stop = 1, num = 1000}\n"
                                         "\"slave.wall_k\" = {start = 1, stop = 2, num = 1000}\n", "more than the")])
def test_sweep_specifications_that_demand_too_much(tmp_path, capsys, grid, words, monkeypatch):
    import resource
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text('scenario = "bolt"\n' + grid)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    code, _, err = run(["sweep", "s.toml"], capsys)
    assert code == 2 and words in err, err
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000     # kB: nothing was expanded


# -- the rest of the tester's list ---------------------------------------------------------------

def test_a_binary_delay_profile_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "p.csv").write_bytes(bytes(range(256)) * 4)
    code, _, err = run(["run", "free_space", "--engine", "python", "--delay-profile", "p.csv"], capsys)
    assert code == 2 and err.count("\n") == 1 and "p.csv" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.csv"]


def test_an_fmu_that_is_no_zip_is_named(fmus, tmp_path):
    import sysdesc
    bad = tmp_path / "SlaveSide.fmu"
    bad.write_text("not an archive")
    with pytest.raises(sysdesc.InputError, match="component 'slave'.*not a zip"):
        sysdesc.simulate(sysdesc.teleop_system("obstacle", {**fmus, "SlaveSide": bad}), stop_time=0.01)


@pytest.mark.slow
def test_closed_stderr_and_a_full_stdout(tmp_path):
    """Without a stderr the run still runs; with stdout on a full disk the files are written,
    the run counts as done (exit 0), and stderr says the summary was not printed."""
    base = [sys.executable, "-m", "sysdesc.cli", "run", "free_space", "--engine", "python", "--stop-time", "0.05"]
    proc = subprocess.run(base + ["--out", "a.csv"], cwd=tmp_path, stderr=subprocess.DEVNULL, stdout=subprocess.PIPE,
                          close_fds=True, pass_fds=(), preexec_fn=lambda: os.close(2))
    assert proc.returncode == 0 and (tmp_path / "a.csv").is_file()
    with open("/dev/full", "w") as full:
        proc = subprocess.run(base + ["--out", "b.csv"], cwd=tmp_path, stdout=full, stderr=subprocess.PIPE, text=True)
    assert proc.returncode == 0 and (tmp_path / "b.csv").is_file() and (tmp_path / "b.json").is_file()
    assert "could not write to stdout" in proc.stderr and "Traceback" not in proc.stderr
    # started with stdout closed: said once, in words, not as "'NoneType' object has no attribute"
    proc = subprocess.run([sys.executable, "-m", "sysdesc.cli", "scenarios"], cwd=tmp_path, stderr=subprocess.PIPE,
                          text=True, preexec_fn=lambda: os.close(1))
    assert proc.returncode == 0
    assert proc.stderr == "teleop: warning: could not write to stdout (it is closed)\n"


def _resume_over(tmp_path, capsys, out: str, damage) -> tuple:
    """Run a three-run sweep into ``out``, write ``damage(ids)``'s {file name: text} into its
    rows folder, remove the table and run it again: the ids, the second run's stderr, the
    first table and the second."""
    import pandas as pd
    read = pd.read_csv if out.endswith(".csv") else pd.read_parquet
    (tmp_path / "s.toml").write_text('scenario = "bolt"\nengine = "python"\nstop_time = 0.2\n'
                                     '[grid]\ndelay = [0.05, 0.1, 0.15]\n')
    assert main(["sweep", "s.toml", "--out", out, "--workers", "1"]) == 0
    first = read(out).set_index("id")
    parts = tmp_path / f"{out}.parts"
    parts.mkdir()
    ids = list(first.index)
    for name, text in damage(ids).items():
        (parts / name).write_text(text)
    (tmp_path / out).unlink()
    capsys.readouterr()
    assert main(["sweep", "s.toml", "--out", out, "--workers", "1"]) == 0
    again = read(out).set_index("id")
    assert sorted(again.index) == sorted(ids) and not parts.exists()
    return ids, capsys.readouterr().err, first, again


@pytest.mark.slow
def test_a_sweep_resumes_over_unreadable_rows(tmp_path, capsys, monkeypatch):
    """A truncated row, an empty one and a stray temporary file in .parts/: the resume names
    them, runs those cases again, and the table is whole."""
    monkeypatch.chdir(tmp_path)
    ids, err, _, again = _resume_over(tmp_path, capsys, "r.csv", lambda ids: {
        f"{ids[0]}.json": '{"id": "',                 # truncated by a kill
        f"{ids[1]}.json": "",                         # empty
        f".{ids[2]}.json.abc.tmp": "half"})           # stray temporary file
    assert "unreadable" in err and ids[0] in err and ids[1] in err
    assert again["error"].isna().all()


@pytest.mark.slow
def test_a_sweep_resumes_over_a_row_of_the_wrong_kinds(tmp_path, capsys, monkeypatch):
    """A row file edited by hand whose metric is text (or a number beyond 64 bits) would stop
    the Parquet table being written, at every attempt, and one nested beyond the JSON
    parser's recursion stopped the sweep: each is taken as unreadable, named, and its run
    done again."""
    import json
    monkeypatch.chdir(tmp_path)
    ids, err, first, again = _resume_over(tmp_path, capsys, "r.parquet", lambda ids: {
        f"{ids[0]}.json": json.dumps({"id": ids[0], "delay": 0.05, "pos_rmse": "small", "error": ""}),
        f"{ids[1]}.json": json.dumps({"id": ids[1], "delay": 0.1, "pos_rmse": 10**20, "error": ""}),
        f"{ids[2]}.json": "[" * 100000 + "]" * 100000})        # beyond the parser's recursion
    assert "unreadable" in err and all(i in err for i in ids)
    assert again.loc[ids, "pos_rmse"].tolist() == first.loc[ids, "pos_rmse"].tolist()


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc, where no file can be made")
def test_an_output_folder_that_takes_no_file_is_named_not_its_temporary(tmp_path, monkeypatch, capsys):
    """Making the temporary file beside the output failed with '[Errno 2] … /proc/.x.json.q1w2.tmp',
    exit 1; it names the output now, exit 2. A sweep's folder of runs likewise."""
    monkeypatch.chdir(tmp_path)
    code, _, err = run(["run", "free_space", "--engine", "python", "--stop-time", "0.01", "--out", "/proc/x.csv"],
                       capsys)
    assert code == 2 and "'/proc/x." in err and "cannot be written" in err and ".tmp" not in err, err
    (tmp_path / "s.toml").write_text('scenario = "free_space"\nengine = "python"\nstop_time = 0.01\n'
                                     '[grid]\ndelay = [0.01]\n')
    code, _, err = run(["sweep", "s.toml", "--out", "/proc/x.parquet", "--workers", "1"], capsys)
    assert code == 2 and "/proc/x.parquet.parts" in err and "cannot be made" in err, err


def test_a_full_disk_names_the_output_and_leaves_nothing(tmp_path):
    """Writing a result on a full disk said '[Errno 28] No space left on device', naming no
    file; it names the result now, and the temporary files go."""
    import errno

    import sysdesc.run.results as results

    class Full:
        closed = False

        def write(self, text):
            raise OSError(errno.ENOSPC, "No space left on device")

        def close(self):
            self.closed = True
            raise OSError(errno.ENOSPC, "No space left on device")

    out = tmp_path / "r.csv"
    sink = results.ResultFile(out, ("time", "x"))
    sink._out.close()
    sink._out = Full()
    with pytest.raises(OSError) as e:
        sink.write(np.zeros((3, 2)))
    assert e.value.errno == errno.ENOSPC and e.value.filename == str(out)
    assert "No space left on device: " in str(e.value) and str(out) in str(e.value)
    assert list(tmp_path.iterdir()) == []


def test_a_full_disk_names_the_file_an_atomic_write_was_for(tmp_path):
    import errno

    from sysdesc.files import atomic_files
    with pytest.raises(OSError) as e:
        with atomic_files(tmp_path / "row.json") as (tmp,):
            raise OSError(errno.ENOSPC, "No space left on device")
    assert e.value.errno == errno.ENOSPC and e.value.filename == str(tmp_path / "row.json")
    assert list(tmp_path.iterdir()) == []


def test_a_result_pair_reaches_the_disk_before_its_renames_and_the_renames_after(tmp_path, monkeypatch):
    """A rename is durable only once the renamed file's data and then its folder's entry are
    on the disk (POSIX fsync; rename alone may be reordered before the data after a power
    cut, leaving an empty result under the right name). A sweep's row files, which a resume
    writes again when damaged, skip it."""
    import sysdesc
    import sysdesc.files as files
    events = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(files.os, "fsync", lambda fd: events.append(("fsync", stat.S_ISDIR(os.fstat(fd).st_mode)))
                        or real_fsync(fd))
    monkeypatch.setattr(files.os, "replace", lambda a, b: events.append(("replace", Path(b).name)) or real_replace(a, b))
    sysdesc.write_result(tmp_path / "r.csv", sysdesc.run_python("free_space", stop_time=0.01))
    assert events == [("fsync", False), ("fsync", False), ("replace", "r.json"), ("replace", "r.csv"),
                      ("fsync", True)]
    events.clear()
    from sysdesc.files import atomic_files
    with atomic_files(tmp_path / "row.json", clean=False, durable=False) as (tmp,):
        Path(tmp).write_text("{}")
    assert events == [("replace", "row.json")]


def test_a_failed_flush_names_the_output_and_leaves_the_old_file(tmp_path, monkeypatch):
    import errno

    import sysdesc.files as files

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")
    (tmp_path / "row.json").write_text("old")
    monkeypatch.setattr(files.os, "fsync", full)
    with pytest.raises(OSError) as e:
        with files.atomic_files(tmp_path / "row.json") as (tmp,):
            Path(tmp).write_text("new")
    assert e.value.errno == errno.ENOSPC and e.value.filename == str(tmp_path / "row.json")
    assert [p.name for p in tmp_path.iterdir()] == ["row.json"] and (tmp_path / "row.json").read_text() == "old"


def test_json_nested_beyond_the_parser_is_refused_or_rebuilt_not_a_crash(tmp_path, capsys):
    """A sidecar nested too deeply is refused with one line naming it (exit 2, not a
    RecursionError's exit 1); a build-info.json that is JSON but no build's record (a list,
    or too deep) makes the cache stale, to be built again, instead of failing every run."""
    import sysdesc
    from fmus.build import INFO, is_current
    path = sysdesc.write_result(tmp_path / "o.csv", sysdesc.run_python("obstacle", stop_time=0.05))
    (tmp_path / "o.json").write_text("[" * 100000 + "]" * 100000)
    assert main(["plot", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "o.json: not a JSON file of metadata (nested too deeply)" in err
    for text in ("[1]", "[" * 100000 + "]" * 100000, '{"digest": "x", "sha256": [1]}'):
        (tmp_path / INFO).write_text(text)
        assert is_current(tmp_path) is False


def test_a_run_whose_csv_could_not_fit_on_its_disk_is_refused_before_it_starts(tmp_path, monkeypatch):
    """10 bytes a value is less than any CSV row of this project takes: a disk with less free
    than that for the rows refuses the run at once, instead of hours later when full."""
    import collections
    import shutil

    import sysdesc
    usage = collections.namedtuple("usage", "total used free")
    rows, columns = 6002, 24               # 6 s at 1 ms, t = 0 and the stop: at most one more than the steps
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**12, 0, rows * columns * 10 - 1))
    with pytest.raises(sysdesc.InputError, match="6e\\+03 rows of 24 columns would take at least 1.4 MiB"):
        sysdesc.run_python("free_space", out=tmp_path / "r.csv")
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**12, 0, rows * columns * 10))
    sysdesc.run_python("free_space", out=tmp_path / "r.csv")                      # room: it runs
    assert (tmp_path / "r.csv").stat().st_size >= rows * columns * 10          # 10 bytes a value: a lower bound


@pytest.mark.parametrize("code, status", [(errno.ENOSPC, 1), (errno.EDQUOT, 1), (errno.EROFS, 2)])
def test_a_build_on_a_full_disk_fails_as_a_runs_write_does(tmp_path, monkeypatch, capsys, code, status):
    """The README puts a full disk under exit 1 (the work failed), a folder that cannot be
    written under exit 2 (bad input): `teleop build` gave 2 for both."""
    import fmus.build

    def full(out, force=False):
        raise OSError(code, os.strerror(code))
    monkeypatch.setattr(fmus.build, "build", full)
    assert main(["build", "--out", str(tmp_path / "b")]) == status
    err = capsys.readouterr().err
    assert err == f"teleop: error: --out: {str(tmp_path / 'b')!r} cannot be written ({os.strerror(code)})\n", err
    assert not (tmp_path / "b").exists()


@pytest.mark.parametrize("code, status", [(errno.ENOSPC, 1), (errno.EDQUOT, 1), (errno.EROFS, 2)])
def test_a_run_whose_fmus_cannot_be_built_on_a_full_disk_fails_as_build_does(tmp_path, monkeypatch, capsys,
                                                                           code, status):
    """`teleop run` building its FMUs into the cache on a full disk gave exit 2 (bad input),
    where `teleop build` gives 1, and left the cache's folder it had made, empty."""
    import fmus.build
    cache = tmp_path / "cache"

    def full(out, force=False):
        Path(out).mkdir(parents=True)
        raise OSError(code, os.strerror(code))
    monkeypatch.setattr(fmus.build, "build", full)
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(cache))
    monkeypatch.chdir(tmp_path)
    assert main(["run", "free_space", "--stop-time", "0.01"]) == status
    err = capsys.readouterr().err
    assert err.startswith(f"teleop: error: cannot build the FMUs into {cache} ({os.strerror(code)})") and \
        err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == []
