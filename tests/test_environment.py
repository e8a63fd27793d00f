"""What the machine around a run does to it: other runs sharing the FMU cache, few file
descriptors, a current folder deleted, paths the system cannot take."""

import errno
import os
import resource
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from sysdesc.cli import main
from sysdesc.run import orchestrator

TELEOP = [sys.executable, "-m", "sysdesc.cli"]
TOO_LONG = "x/" * 2100                  # past PATH_MAX (4096): ENAMETOOLONG, even for root


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("teleop: error: ") and "Traceback" not in err, err
    return lines[0]


# -- the FMU cache shared by runs -------------------------------------------------------------

def test_a_folder_a_run_holds_is_not_removed_as_stale(fmus, tmp_path):
    """Runs that rebuild the FMUs at one moment each find the others' unpacked folders stale
    (another file time); removing the one a run was loading crashed it (exit 139, or "failed
    in instantiate"). A held folder stays; once released, the next run removes it."""
    fmu = tmp_path / "Channel.fmu"
    shutil.copy(fmus["Channel"], fmu)
    cache = tmp_path / "cache"
    first, second, third = [], [], []
    a = Path(orchestrator._unzip(fmu, tmp_path, cache, first))
    os.utime(fmu, ns=(0, os.stat(fmu).st_mtime_ns + 10**9))       # rebuilt by another run
    b = Path(orchestrator._unzip(fmu, tmp_path, cache, second))
    assert a != b and a.parent == b.parent == cache
    assert (a / "modelDescription.xml").is_file() and (b / "modelDescription.xml").is_file()
    for fd in first:                                                 # the first run ends
        os.close(fd)
    assert Path(orchestrator._unzip(fmu, tmp_path, cache, third)) == b
    assert not a.exists()                                            # stale, no longer held
    for fd in second + third:
        os.close(fd)


def test_a_folder_removed_before_it_is_held_is_unpacked_again(fmus, tmp_path, monkeypatch):
    fmu = tmp_path / "Channel.fmu"
    shutil.copy(fmus["Channel"], fmu)
    cache, held = tmp_path / "cache", []
    target = Path(orchestrator._unzip(fmu, tmp_path, cache, held))
    os.close(held.pop())
    hold = orchestrator._hold
    calls = []

    def removed_first(folder):
        if not calls:
            shutil.rmtree(folder)                    # another run's clean-up, just before
        calls.append(folder)
        return hold(folder)
    monkeypatch.setattr(orchestrator, "_hold", removed_first)
    assert Path(orchestrator._unzip(fmu, tmp_path, cache, held)) == target
    assert len(calls) == 2 and (target / "modelDescription.xml").is_file() and len(held) == 1
    os.close(held.pop())


def test_a_cache_that_cannot_take_the_fmu_keeps_no_partial_copy(fmus, tmp_path, monkeypatch):
    """A full cache left a partly unpacked .unzip-* folder at every run; the run now unpacks
    into its own folder instead."""
    real = orchestrator.extract
    cache = tmp_path / "cache"

    def full(fmu, unzipdir):
        if Path(unzipdir).parent == cache:
            (Path(unzipdir) / "part").write_bytes(b"x")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fmu, unzipdir=unzipdir)
    monkeypatch.setattr(orchestrator, "extract", full)
    held = []
    (tmp_path / "work").mkdir()
    folder = Path(orchestrator._unzip(fmus["Channel"], tmp_path / "work", cache, held))
    assert folder.parent == tmp_path / "work" and (folder / "modelDescription.xml").is_file()
    assert list(cache.iterdir()) == [] and held == []


def test_an_fmu_left_half_unpacked_by_a_killed_run_is_removed_by_the_next(fmus, tmp_path):
    """A run killed while it unpacked an FMU into the cache left that folder there for good
    (300 KB each time); the next run to unpack beside it removes it once no process holds it."""
    from sysdesc.files import STALE_AFTER, held_folder
    cache, work = tmp_path / "cache", tmp_path / "work"
    cache.mkdir()
    work.mkdir()
    left, fd = held_folder("teleop_unzip_", cache)
    (Path(left) / "modelDescription.xml").write_text("<half/>")
    os.close(fd)                                     # its run was killed
    old = os.stat(left).st_mtime - 2 * STALE_AFTER
    os.utime(left, (old, old))
    held = []
    try:
        folder = Path(orchestrator._unzip(fmus["Channel"], work, cache, held))
    finally:
        for h in held:
            os.close(h)
    assert folder.parent == cache and (folder / "modelDescription.xml").is_file()
    assert sorted(cache.iterdir()) == [folder]          # no mark of a temporary folder left in it
    with zipfile.ZipFile(fmus["Channel"]) as z:
        assert sorted(p.name for p in folder.iterdir()) == sorted({n.split("/")[0] for n in z.namelist()})


def test_a_relative_workdir_is_the_folder_it_names(fmus, tmp_path, monkeypatch):
    """simulate(workdir=".") failed as "component 'master' failed in instantiate": fmpy could
    make no file URI of a relative folder."""
    import sysdesc
    monkeypatch.chdir(tmp_path)
    result = sysdesc.simulate(sysdesc.teleop_system("free_space", fmus), stop_time=0.01, workdir=".")
    assert len(result["time"]) == 11


@pytest.mark.slow
def test_three_first_runs_at_once_all_succeed(tmp_path):
    """Three `teleop run` on an empty FMU cache, started together: each builds, unpacks and
    runs; 8 of 10 such batches had a run crash or fail."""
    env = {**os.environ, "TELEOP_FMU_CACHE": str(tmp_path / "cache")}
    procs = []
    for i in range(3):
        (tmp_path / f"c{i}").mkdir()
        procs.append(subprocess.Popen(TELEOP + ["run", "free_space", "--stop-time", "0.3"], cwd=tmp_path / f"c{i}",
                                      env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    for i in range(3):
        assert sorted(p.name for p in (tmp_path / f"c{i}").iterdir()) == ["free_space.csv", "free_space.json"]
    assert not [p for p in (tmp_path / "cache" / "unzipped").iterdir() if p.name.startswith("teleop_unzip_")]


def test_fmus_run_from_folders_whose_uri_is_escaped(fmus, tmp_path):
    """A cache and a TMPDIR named with é and + (a home folder's name, say): PythonFMU 0.7's
    binary takes the percent-escaped resource URI fmpy passes for a path, finds no slave class
    and crashed the run at fmi2Instantiate (exit 139, no word)."""
    cache, tmp = tmp_path / "cach\u00e9", tmp_path / "tmp+\u00e9"
    cache.mkdir()
    for name in ("MasterSide.fmu", "SlaveSide.fmu", "Channel.fmu", "build-info.json"):
        shutil.copy2(fmus["MasterSide"].parent / name, cache)   # not the unpacked FMUs other tests left
    tmp.mkdir()
    env = {**os.environ, "TELEOP_FMU_CACHE": str(cache), "TMPDIR": str(tmp)}
    proc = subprocess.run(TELEOP + ["run", "free_space", "--stop-time", "0.05", "--out", str(tmp_path / "r.csv")],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert len((tmp_path / "r.csv").read_text().splitlines()) == 1 + 51
    assert list(tmp.iterdir()) == [] and not (cache / "unzipped").exists()


@pytest.mark.parametrize("name, plain", [("a b", True), ("a_b-c.d~e", True), ("caf\u00e9", False),
                                         ("a+b", False), ("a@b", False), ("a%20b", False)])
def test_a_folder_is_loadable_when_its_file_uri_escapes_nothing_but_spaces(tmp_path, name, plain):
    # RFC 3986 leaves unreserved characters (letters, digits, - . _ ~) and the slashes as they are
    assert orchestrator._uri_plain(tmp_path / name) is plain


def test_a_workdir_fmus_cannot_be_loaded_from_is_passed_over(tmp_path):
    plain, escaped = tmp_path / "w", tmp_path / "w+\u00e9"
    plain.mkdir()
    escaped.mkdir()
    made = [orchestrator.work_folder(plain), orchestrator.work_folder(escaped)]
    try:
        assert Path(made[0][0]).parent == plain
        assert Path(made[1][0]).parent != escaped and orchestrator._uri_plain(made[1][0])
    finally:
        for folder, fd in made:
            orchestrator.release_folder(folder, fd)


# -- builds into one folder ---------------------------------------------------------------------

def test_a_folder_in_the_way_of_an_fmu_is_refused_before_any_is_written(tmp_path, capsys):
    """`build --out s2` with a folder s2/SlaveSide.fmu replaced MasterSide.fmu, then failed
    naming s2."""
    (tmp_path / "s2" / "SlaveSide.fmu").mkdir(parents=True)
    assert main(["build", "--out", str(tmp_path / "s2")]) == 2
    line = one_line(capsys.readouterr().err)
    assert str(tmp_path / "s2" / "SlaveSide.fmu") in line and "folder is in the way" in line
    assert [p.name for p in (tmp_path / "s2").iterdir()] == ["SlaveSide.fmu"]


def test_a_folder_in_the_way_in_the_fmu_cache_is_named(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(tmp_path / "cache"))
    (tmp_path / "cache" / "Channel.fmu").mkdir(parents=True)
    assert main(["run", "free_space", "--stop-time", "0.01", "--out", str(tmp_path / "r.csv")]) == 2
    assert "a folder is in the way: Channel.fmu" in one_line(capsys.readouterr().err)
    assert [p.name for p in (tmp_path / "cache").iterdir()] == ["Channel.fmu"]


def test_files_of_a_build_are_all_written_before_any_is_replaced(tmp_path):
    """The second of three files cannot be written: the first is not replaced either, and no
    temporary file is left."""
    from fmus.build import _replace_all
    (tmp_path / "a").write_bytes(b"old a")
    (tmp_path / "c").write_bytes(b"old c")
    with pytest.raises(FileNotFoundError):
        _replace_all({tmp_path / "a": b"new a", tmp_path / "gone" / "b": b"new b", tmp_path / "c": b"new c"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "c"]
    assert (tmp_path / "a").read_bytes() == b"old a" and (tmp_path / "c").read_bytes() == b"old c"


@pytest.mark.slow
def test_builds_started_together_build_once(tmp_path):
    """Three `teleop build` into one empty folder at once: one builds, the others wait for it
    and find the FMUs current (each built them again, as each first run on an empty cache did)."""
    procs = [subprocess.Popen(TELEOP + ["build", "--out", str(tmp_path / "b")], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(3)]
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
        outs.append(out.split(":")[0])
    assert sorted(outs) == ["built", "up to date", "up to date"]
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == [
        "Channel.fmu", "MasterSide.fmu", "SlaveSide.fmu", "build-info.json"]


def test_a_build_lock_held_for_good_is_passed_over(tmp_path):
    """A build stopped while it holds the folder's lock does not hang the next build for good."""
    import fcntl
    from fmus.build import _build_lock
    fd = os.open(tmp_path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        entered = False
        with _build_lock(tmp_path, wait=0.2):
            entered = True
        assert entered
    finally:
        os.close(fd)


# -- limits of the process ----------------------------------------------------------------------

def limit_files(soft, hard):
    return lambda: resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


def test_too_few_file_descriptors_are_one_line():
    """Under `ulimit -n 12` a sweep's cluster spun at full CPU, deaf to SIGTERM, logging EMFILE
    tracebacks (923 MB in 10 minutes); a run left its unpacked FMUs in TMPDIR."""
    proc = subprocess.run(TELEOP + ["run", "free_space", "--engine", "python", "--stop-time", "0.1", "--out", "r.csv"],
                          preexec_fn=limit_files(12, 12), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "12" in one_line(proc.stderr) and "ulimit -n" in proc.stderr


@pytest.mark.slow
def test_a_low_soft_limit_of_file_descriptors_is_raised_for_a_sweep(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text('scenario = "free_space"\nengine = "python"\nstop_time = 0.1\n[grid]\ndelay = [0.1, 0.2]\n')
    hard = resource.getrlimit(resource.RLIMIT_NOFILE)[1]
    proc = subprocess.run(TELEOP + ["sweep", str(spec), "--workers", "1", "--out", str(tmp_path / "r.csv")],
                          cwd=tmp_path, preexec_fn=limit_files(12, hard), capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "2 ran (0 failed)" in proc.stdout


def test_a_deleted_current_folder_is_one_line(tmp_path):
    """It was "[Errno 2] No such file or directory", naming nothing, exit 1."""
    gone = tmp_path / "gone"
    gone.mkdir()
    script = f"import os, sys; os.chdir({str(gone)!r}); os.rmdir({str(gone)!r}); " \
             "from sysdesc.cli import main; sys.exit(main())"
    proc = subprocess.run([sys.executable, "-c", script, "run", "free_space", "--stop-time", "0.1",
                           "--out", str(tmp_path / "r.csv")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "current folder no longer exists" in one_line(proc.stderr)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv", [
    ["run", "free_space", "--engine", "python", "--out", TOO_LONG + "r.csv"],
    ["ssp", "free_space", "--out", TOO_LONG + "a.ssp"],
    ["build", "--out", TOO_LONG + "b"],
    ["run", "free_space", "--fmu-dir", TOO_LONG + "b"],
], ids=["run", "ssp", "build", "fmu-dir"])


def test_a_path_too_long_for_the_system_is_one_line(argv, capsys, tmp_path, monkeypatch):
    """These were "[Errno 36] File name too long: '<the whole 4 KB path>'", exit 1."""
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    line = one_line(capsys.readouterr().err)
    assert "File name too long" in line and len(line) < 200


def test_a_file_size_limit_while_an_archive_unpacks_is_not_a_damaged_archive(tmp_path, fmus, monkeypatch):
    """Under `ulimit -f 50` the archive's FMUs could not be unpacked, and the archive was
    called damaged."""
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(fmus["MasterSide"].parent))
    ssp = tmp_path / "o.ssp"
    assert main(["ssp", "free_space", "--out", str(ssp)]) == 0
    proc = subprocess.run(TELEOP + ["run", str(ssp), "--stop-time", "0.1", "--out", str(tmp_path / "o.csv")],
                          preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (50 * 1024, 50 * 1024)),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    line = one_line(proc.stderr)
    assert "cannot be unpacked into" in line and "File too large" in line and "damaged" not in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.ssp"]
