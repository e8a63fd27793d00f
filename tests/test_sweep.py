"""Sweeps: the grid, the metrics on answers known beforehand, Dask runs, resume, failures."""


import numpy as np
import pandas as pd
import pytest

from sysdesc.cli import main
from sysdesc import Result
from sysdesc import SpecError, load_spec, metrics, run_sweep


def spec(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_grid_expands_as_specified(tmp_path):
    s = load_spec(spec(tmp_path, """
scenario = "obstacle"
[parameters]
T = ["channel.delay"]
b = ["master.b", "slave.b"]
[set]
"slave.wall_k" = 2e4
[grid]
T = {start = 0.0, stop = 1.0, num = 5}
b = {start = 1, stop = 100, num = 3, log = true}
step = [0.001, 0.002]
"""))
    runs = s["runs"]
    assert len(runs) == 5 * 3 * 2 and s["names"] == ["T", "b", "step"]
    assert sorted({r["values"]["T"] for r in runs}) == pytest.approx([0, 0.25, 0.5, 0.75, 1.0])
    assert sorted({r["values"]["b"] for r in runs}) == pytest.approx([1, 10, 100])
    r = next(r for r in runs if r["values"] == {"T": 0.5, "b": pytest.approx(10), "step": 0.002})
    assert r["parameters"]["channel.delay"] == 0.5 and r["step"] == 0.002
    assert r["parameters"]["master.b"] == r["parameters"]["slave.b"] == pytest.approx(10)
    assert r["parameters"]["slave.wall_k"] == 2e4
    assert len({r["id"] for r in runs}) == len(runs)
    listed = load_spec(spec(tmp_path, 'scenario = "bolt"\nmode = "list"\n[grid]\ndelay = [0.1, 0.2]\n"slave.bolt_k" = [1e3, 1e4]\n', "l.toml"))
    assert [(r["parameters"]["channel.delay"], r["parameters"]["slave.bolt_k"]) for r in listed["runs"]] == [(0.1, 1e3), (0.2, 1e4)]


@pytest.mark.parametrize("text,words", [
    ('scenario = "moon"\n[grid]\ndelay = [0.1]\n', "must be one of"),
    ('scenario = "bolt"\n', "no [grid]"),
    ('scenario = "bolt"\n[grid]\nwhatever = [1]\n', "neither"),
    ('scenario = "bolt"\nmode = "list"\n[grid]\ndelay = [0.1, 0.2]\nstep = [0.001]\n', "same number"),
    ('scenario = "bolt"\n[grid]\ndelay = {start = 0, stop = 1}\n', "start, stop and num"),
    ('scenario = "bolt"\n[grid]\ndelay = ["x"]\n', "not a finite number"),
    ('scenario = "bolt\n', "not valid TOML"),
    # each of these used to run: with a default, a wrong range, or rows merged under one label
    ('scenario = "bolt"\nstop_tme = 0.1\n[grid]\ndelay = [0.1]\n', "unknown 'stop_tme'"),
    ('scenario = "bolt"\nstop_time = true\n[grid]\ndelay = [0.1]\n', "stop_time must be a positive number"),
    ('scenario = "bolt"\n[grid]\ndelay = {start = 0.1, stop = 1, num = 3, lg = true}\n', "not lg"),
    ('scenario = "bolt"\n[grid]\ndelay = {start = 0.1, stop = 1, num = 3, log = "no"}\n', "log must be true or false"),
    ('scenario = "bolt"\n[grid]\ndelay = {start = 0.1, stop = 1, num = 2.7}\n', "num must be a whole number"),
    ('scenario = "bolt"\n[grid]\ndelay = {start = "0.1", stop = 1, num = 2}\n', "start must be a finite number"),
    ('scenario = "bolt"\nparameters = 3\n[grid]\ndelay = [0.1]\n', "parameters must be a table"),
    ('scenario = "bolt"\nset = [1, 2]\n[grid]\ndelay = [0.1]\n', "set must be a table"),
    ('scenario = "bolt"\n[set]\n"master.b" = 1979-05-27\n[grid]\ndelay = [0.1]\n', "is not a number"),
    ('scenario = "bolt"\n[parameters]\nA = ["master.b"]\nB = ["master.b"]\n[grid]\nA = [1.0]\nB = [5.0]\n',
     "master.b is set by both 'A' and 'B'"),
    ('scenario = "bolt"\n[grid]\ndelay = [0.1]\n"channel.delay" = [0.3]\n', "channel.delay is set by both"),
    ('scenario = "bolt"\n[set]\n"channel.delay" = 0.5\n[grid]\ndelay = [0.1]\n', "by both [set] and 'delay'"),
    ('scenario = "bolt"\n[grid]\ndelay = ' + "[" * 1000 + "]" * 1000 + "\n", "nested too deeply"),
    # a table's column holds 64 bits: the run went, the table could never be written
    ('scenario = "bolt"\n[grid]\n"master.b" = [99999999999999999999]\n', "beyond a 64-bit whole number; write it as 1e+20"),
    # one run twice: the summary counted it twice, the table held it once
    ('scenario = "bolt"\n[grid]\n"master.b" = [10, 5, 10.0]\n', "run 3 (master.b = 10) is run 1 again"),
    ('scenario = "bolt"\nmode = "list"\n[grid]\ndelay = [0.1, 0.2, 0.1]\n"master.b" = [1, 2, 1]\n', "run 3 ("),
    # every negative delay_back is T₂ = delay (the Channel FMU's "unset"): one run under two names
    ('scenario = "bolt"\n[grid]\ndelay_back = [-1.0, 0.3, -0.5]\n', "run 3 (delay_back = -0.5) is run 1 again"),
    # a number for targets was "'int' object is not iterable" (exit 1), a table's keys taken for them
    ('scenario = "bolt"\n[parameters]\nT = 5\n[grid]\nT = [0.1]\n', "parameters.T must name COMPONENT.PARAMETER"),
    ('scenario = "bolt"\n[parameters]\nT = {"channel.delay" = 1}\n[grid]\nT = [0.1]\n', "(a string, or a list"),
    # step as a name for parameters was run as the step, and recorded as setting them
    ('scenario = "bolt"\n[parameters]\nstep = ["master.b", "slave.b"]\n[grid]\nstep = [0.001]\n',
     "parameters.step: step is the communication step"),
    ('scenario = "bolt"\n[grid]\n"channel.delay_back" = [-2, -1]\n', "a negative delay_back is the delay itself"),
])
def test_bad_specs(tmp_path, text, words):
    with pytest.raises(SpecError) as e:
        load_spec(spec(tmp_path, text))
    assert words in str(e.value)


def test_a_specification_is_a_regular_file_of_bounded_size(tmp_path):
    """/dev/zero as a specification grew to 2.6 GB in 3 s, then a MemoryError (exit 1)."""
    with pytest.raises(SpecError, match="'/dev/zero' is not a regular file"):
        load_spec("/dev/zero")
    with pytest.raises(SpecError, match="is a folder"):
        load_spec(tmp_path)
    big = tmp_path / "big.toml"
    big.write_text('scenario = "bolt"\n[grid]\ndelay = [' + "0.1, " * (4 * 2**20) + "0.2]\n")
    assert big.stat().st_size > 16 * 2**20
    with pytest.raises(SpecError, match="more than 16 MiB"):
        load_spec(big)


def test_the_count_of_too_many_runs_is_the_count(tmp_path):
    """50 001 × 2 runs were '1e+05 runs, more than the 100000'."""
    text = 'scenario = "bolt"\n[grid]\ndelay = {start = 0.1, stop = 1, num = 50001}\n"master.b" = [1, 2]\n'
    with pytest.raises(SpecError, match="100002 runs, more than the 100000"):
        load_spec(spec(tmp_path, text))


def synthetic(T=0.1, offset=0.0, ch_energy=None, nan=False, T2=None):
    """A result whose slave is its master delayed by exactly T, plus an offset."""
    from sysdesc import COLUMNS
    t = np.arange(0, 2.0 + 1e-9, 0.01)
    cols = {name: np.zeros_like(t) for name in COLUMNS}
    cols["time"] = t
    xm = 1 + 0.3 * np.sin(2 * t)
    cols["master.ee_x"] = xm
    cols["slave.ee_x"] = np.interp(t - T, t, xm) + offset
    cols["master.op_fx"] = 10 * (t < 1)
    cols["slave.env_fx"] = -np.interp(t - T, t, cols["master.op_fx"])
    cols["channel.delay_to_slave"] = np.full_like(t, T)
    if T2 is not None:                # nothing back before T2 (0 until then, as the engines write it)
        cols["channel.delay_to_master"] = np.where(t >= T2, T2, 0.0)
    cols["channel.energy"] = np.full_like(t, 0.1) if ch_energy is None else ch_energy(t)
    if nan:
        cols["master.ee_y"][50] = np.nan
    return Result(tuple(COLUMNS), np.column_stack([cols[n] for n in COLUMNS]))


def test_metrics_on_known_answers():
    m = metrics(synthetic(T=0.1))
    assert m["delay_used"] == pytest.approx(0.1) and m["delay_back_used"] == 0.0       # nothing came back
    assert metrics(synthetic(T=0.1, T2=0.3))["delay_back_used"] == pytest.approx(0.3)
    assert m["pos_rmse"] < 1e-12 and m["pos_max"] < 1e-12       # the slave is the delayed master
    assert m["force_rmse"] < 1e-12                                 # and mirrors the delayed push
    assert m["peak_force"] == pytest.approx(10.0)
    assert m["passive"] and m["bounded"]
    shifted = metrics(synthetic(T=0.1, offset=0.02))
    assert shifted["pos_rmse"] == pytest.approx(0.02) and shifted["drift"] == pytest.approx(abs(
        synthetic(T=0.1, offset=0.02)["master.ee_x"][-1] - synthetic(T=0.1, offset=0.02)["slave.ee_x"][-1]))
    assert not metrics(synthetic(ch_energy=lambda t: 0.1 - t))["passive"]    # energy in transit below zero
    assert not metrics(synthetic(ch_energy=lambda t: 1e6 * t))["passive"]    # energy made from nothing
    assert not metrics(synthetic(nan=True))["bounded"]


def test_the_delay_used_is_the_median_of_the_delays_delivered():
    """Under a varying delay T is the median of the delays the waves arrived with, rows of 0
    (before the first arrived) left out: 0.1 s on 120 rows and 0.4 s on 60 is 0.1 s (their
    mean, 0.2 s, is not a delay any wave had); back to the master, 0.3 s on 100 rows and
    0.05 s on 101 is 0.05 s."""
    r = synthetic(T=0.1)
    delays = np.zeros(len(r["time"]))
    delays[1:121], delays[121:181] = 0.1, 0.4
    r.data[:, r.names.index("channel.delay_to_slave")] = delays
    back = np.where(np.arange(len(delays)) < 100, 0.3, 0.05)
    r.data[:, r.names.index("channel.delay_to_master")] = back
    m = metrics(r)
    assert m["delay_used"] == 0.1 and m["delay_back_used"] == 0.05


def test_energy_dissipated_without_its_source_is_energy_created():
    """The metric left out the dissipated energy: 2 J dissipated with nothing stored, in
    transit or worked read as 0 J created and passive. Created: 0 + 0 + 2 − 0 = 2 J, beyond
    1 % of (1 J + no work)."""
    r = synthetic()
    r.data[:, r.names.index("master.energy_dissipated")] = r["time"]         # 0 to 2 J over 2 s
    m = metrics(r)
    assert m["energy_created"] == pytest.approx(2.0) and m["energy_dissipated"] == pytest.approx(2.0)
    assert not m["passive"]


def test_the_metrics_energy_is_the_engines(tmp_path):
    """One source: the sweep's energy_created is sysdesc.run.engine.energy_created's largest
    value, on delay lines and under power coupling (the ports' energy in transit)."""
    from sysdesc.run.engine import energy_created, run_python
    for options in ({}, {"coupling": "power"}):
        r = run_python("obstacle", stop_time=1.0, output_interval=0.01, **options)
        assert metrics(r)["energy_created"] == float(np.max(energy_created(r)))


@pytest.fixture(autouse=True)
def fmu_cache(fmus, monkeypatch):
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(fmus["MasterSide"].parent))


@pytest.mark.slow
def test_sweep_on_a_local_cluster_resumes_and_records_failures(tmp_path, capsys):
    """Two delays and a virtual mass that makes the master unstable: the good runs carry the
    delay they were given and stay passive; the bad one is a row with its error. Started
    again with one delay more, the sweep runs only the new ones."""
    text = """
scenario = "obstacle"
stop_time = 1.5
output_interval = 0.005
[parameters]
T = ["channel.delay"]
mass = ["master.ipc_mass"]
[grid]
T = [0.05, 0.2]
mass = [0.1, 1e-9]
"""
    out = tmp_path / "r.parquet"
    done = run_sweep(spec(tmp_path, text), out, workers=2, progress=False)
    assert (done["runs"], done["ran"], done["failed"]) == (4, 4, 2)
    table = pd.read_parquet(out)
    good = table[table["mass"] == 0.1].set_index("T")
    assert list(good.index.sort_values()) == [0.05, 0.2]
    assert good.loc[0.05, "delay_used"] == pytest.approx(0.05) and good.loc[0.2, "delay_used"] == pytest.approx(0.2)
    assert good["passive"].all() and good["bounded"].all() and (good["error"] == "").all()
    assert good.loc[0.05, "peak_force"] > 10.0          # reached the wall at 1.3 m within 1.5 s
    bad = table[table["mass"] == 1e-9]
    assert len(bad) == 2 and bad["error"].str.contains("no longer finite").all()
    assert (bad["bounded"] == False).all()              # noqa: E712
    assert not (tmp_path / "r.parquet.parts").exists()
    first = table.set_index("id")["wall_time"]
    again = run_sweep(spec(tmp_path, text.replace("T = [0.05, 0.2]", "T = [0.05, 0.2, 0.1]")), out, workers=2,
                      progress=False)
    assert (again["runs"], again["ran"], again["skipped"]) == (6, 2, 4)
    table = pd.read_parquet(out).set_index("id")
    assert len(table) == 6
    assert table.loc[first.index, "wall_time"].tolist() == first.tolist()     # untouched


@pytest.mark.slow
def test_sweep_command_csv_and_heat_map(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    spec(tmp_path, 'scenario = "bolt"\nengine = "python"\nstop_time = 1.0\n[grid]\ndelay = [0.05, 0.1]\nstep = [0.001, 0.002]\n')
    assert main(["sweep", "s.toml", "--out", "r.csv", "--workers", "2"]) == 0
    assert "4 runs, 4 ran (0 failed)" in capsys.readouterr().out
    table = pd.read_csv(tmp_path / "r.csv")
    assert len(table) == 4 and table["passive"].all()
    assert set(zip(table["delay"], table["step"])) == {(0.05, 0.001), (0.05, 0.002), (0.1, 0.001), (0.1, 0.002)}
    assert main(["sweep-plot", "r.csv", "--x", "delay", "--y", "step", "--metric", "pos_rmse"]) == 0
    assert (tmp_path / "r-pos_rmse.png").read_bytes()[:4] == b"\x89PNG"
    from sysdesc.tools.sweep import heat_map                 # the rows name their task, and so does the map
    assert (table["scenario"] == "bolt").all()
    assert heat_map(tmp_path / "r.csv", "delay", "step", "pos_rmse").axes[0].get_title().startswith("bolt: ")
    assert main(["sweep-plot", "r.csv", "--x", "delay", "--y", "step", "--metric", "nothing"]) == 2
    assert "no column 'nothing'" in capsys.readouterr().err
    assert main(["sweep", "missing.toml"]) == 2


# -- issue 11: checks before the first run, failures, order, locks, schedulers, heat maps ------

def test_unknown_names_and_bad_values_are_refused_before_any_run(tmp_path, capsys):
    """Checked against the FMUs' modelDescription: exit 2, no Dask started, no table."""
    bad_name = spec(tmp_path, 'scenario = "obstacle"\nstop_time = 0.1\n[grid]\n"slave.wall_kk" = [1e3, 2e3]\n', "n.toml")
    with pytest.raises(SpecError, match="slave.wall_kk"):
        run_sweep(bad_name, tmp_path / "n.parquet", progress=False)
    bad_value = spec(tmp_path, 'scenario = "obstacle"\nstop_time = 0.1\n[grid]\nseed = [1, 2.5]\n', "v.toml")
    assert main(["sweep", str(bad_value), "--out", str(tmp_path / "v.csv")]) == 2
    assert "channel.seed is a 32-bit Integer; 2.5 is not one" in capsys.readouterr().err
    assert not (tmp_path / "v.csv").exists() and not (tmp_path / "n.parquet").exists()


@pytest.mark.parametrize("line, words", [('"master.b" = "12"', "master.b is a Real; '12' is a string"),
                                         ('"channel.seed" = "3"', "channel.seed is an Integer; '3' is a string")])
def test_a_string_for_a_number_in_set_is_refused(tmp_path, capsys, line, words):
    """TOML types its values: a quoted number is text, not converted as --set converts it."""
    s = spec(tmp_path, f'scenario = "free_space"\nstop_time = 0.1\n[set]\n{line}\n[grid]\ndelay = [0.1]\n', "q.toml")
    assert main(["sweep", str(s), "--out", str(tmp_path / "q.csv")]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1
    assert not (tmp_path / "q.csv").exists()


def test_a_sweep_already_writing_an_out_refuses_a_second(tmp_path):
    import fcntl
    import os
    text = 'scenario = "bolt"\nengine = "python"\nstop_time = 0.1\n[grid]\ndelay = [0.1]\n'
    parts = tmp_path / "r.parquet.parts"
    parts.mkdir()
    fd = os.open(parts / ".lock", os.O_CREAT | os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)                # what a running sweep holds
    try:
        with pytest.raises(SpecError, match="in use by another sweep"):
            run_sweep(spec(tmp_path, text), tmp_path / "r.parquet", progress=False)
    finally:
        os.close(fd)


def test_a_lock_taken_as_the_sweep_before_lets_it_go_is_not_held_beside_the_next(tmp_path, monkeypatch):
    """Sweep A holds the lock; B opens the file; A, finished, unlinks it and lets it go; C
    makes a new one and holds it; B then locks the file it opened, which no one holds: B and
    C held the lock at once. B must find the file it locked gone from the path, and be
    refused by C's."""
    import fcntl
    import types

    import sysdesc.tools.sweep as sweep
    parts, out = tmp_path / "r.parquet.parts", tmp_path / "r.parquet"
    parts.mkdir()
    a = sweep._locked(parts, out)
    a.__enter__()
    held = []

    def flock(fd, how):
        if not held:                  # B's flock, between its open and its lock: A ends, C starts
            held.append(sweep._locked(parts, out))
            a.__exit__(None, None, None)
            held[0].__enter__()
        fcntl.flock(fd, how)
    monkeypatch.setattr(sweep, "fcntl", types.SimpleNamespace(flock=flock, LOCK_EX=fcntl.LOCK_EX,
                                                               LOCK_NB=fcntl.LOCK_NB))
    try:
        with pytest.raises(SpecError, match="in use by another sweep"):
            with sweep._locked(parts, out):
                pass
    finally:
        held[0].__exit__(None, None, None)
    assert not (parts / ".lock").exists()


@pytest.mark.slow
def test_an_unreachable_scheduler_fails_within_ten_seconds(tmp_path):
    import socket
    import time
    with socket.socket() as s:                    # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    text = 'scenario = "bolt"\nengine = "python"\nstop_time = 0.1\n[grid]\ndelay = [0.1]\n'
    start = time.monotonic()
    with pytest.raises(SpecError, match="no Dask scheduler answered"):
        run_sweep(spec(tmp_path, text), tmp_path / "r.parquet", scheduler=f"tcp://127.0.0.1:{port}", progress=False)
    assert time.monotonic() - start < 10.0


@pytest.mark.slow
def test_a_server_that_accepts_and_says_nothing_is_no_scheduler(tmp_path):
    """Dask's timeout covers the connection, not the handshake: a sweep on such a server (not
    a Dask scheduler) waited for as long as it kept the connection open, here 30 s."""
    import socket
    import threading
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    server.settimeout(0.2)
    held, stop = [], threading.Event()

    def accept():
        while not stop.wait(0.0):
            try:
                held.append(server.accept()[0])
            except OSError:
                pass
    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    timer = threading.Timer(30.0, stop.set)
    timer.start()
    text = 'scenario = "bolt"\nengine = "python"\nstop_time = 0.1\n[grid]\ndelay = [0.1]\n'
    try:
        with pytest.raises(SpecError, match=r"no Dask scheduler answered within 5 s \(no answer\)"):
            run_sweep(spec(tmp_path, text), tmp_path / "r.parquet",
                      scheduler=f"tcp://127.0.0.1:{server.getsockname()[1]}", progress=False)
    finally:
        stop.set()
        timer.cancel()
        thread.join()
        for c in held:
            c.close()
        server.close()


@pytest.mark.slow
def test_batch_sweep_rows_in_grid_order_failures_named_and_equal_to_single_runs(tmp_path, capsys):
    """On the batch engine: one unstable case among good ones fails its own row and the
    command exits 1 naming it; the rows come in the order of the grid; a good row's metrics
    are those of the same case run alone on the FMU engine."""
    text = """
scenario = "obstacle"
engine = "batch"
min_batch_size = 1
stop_time = 0.4
output_interval = 0.005
[parameters]
T = ["channel.delay"]
mass = ["master.ipc_mass"]
[grid]
mass = [0.1, 1e-9]
T = [0.2, 0.05, 0.1]
"""
    path = spec(tmp_path, text)
    assert main(["sweep", str(path), "--out", str(tmp_path / "r.csv"), "--workers", "2"]) == 1
    captured = capsys.readouterr()
    assert "6 runs, 6 ran (3 failed)" in captured.out
    assert "failed runs: mass = 1e-09, T = 0.2; mass = 1e-09, T = 0.05; mass = 1e-09, T = 0.1" in captured.err
    table = pd.read_csv(tmp_path / "r.csv", keep_default_na=False, na_values=[""])
    assert list(table["id"]) == [r["id"] for r in load_spec(path)["runs"]]
    assert list(zip(table["mass"], table["T"])) == [(0.1, 0.2), (0.1, 0.05), (0.1, 0.1),
                                                    (1e-9, 0.2), (1e-9, 0.05), (1e-9, 0.1)]
    assert (table["engine"] == "batch").all() and (table["scenario"] == "obstacle").all()
    assert table["error"].iloc[3:].str.contains("master side's state is no longer finite").all()
    again = run_sweep(path, tmp_path / "r.csv", progress=False)       # everything is done: nothing runs
    assert (again["ran"], again["skipped"], again["failed"]) == (0, 6, 3)
    from sysdesc.tools.sweep import run_case
    alone = run_case({**load_spec(path)["runs"][1], "engine": "fmu"})
    for m in ("pos_rmse", "force_rmse", "energy_created", "delay_used"):
        assert table[m].iloc[1] == pytest.approx(alone[m], abs=1e-12)


def test_a_case_the_batch_cannot_run_goes_to_the_fmu_engine_and_says_so(monkeypatch):
    """A model without an equation on arrays (as a model added later would be: the bolt's,
    removed here) is handed to the FMU engine; the packet network and the remedies are not."""
    from master_slave import models
    from sysdesc.tools.sweep import plan_tasks, run_batch_cases, run_case
    monkeypatch.delitem(models.WRENCH_EQUATIONS, models.Bolt)
    common = {"scenario": "obstacle", "engine": "batch", "step": 1e-3, "stop_time": 0.1, "output_interval": None}
    cases = [{**common, "id": str(i), "values": {"i": i}, "parameters": p}
             for i, p in enumerate([{"channel.delay": 0.1}, {"slave.environment_model": 2}, {"channel.delay": 0.2},
                                    {"channel.network": 1, "channel.loss_model": 1, "master.wave_sampling": 1,
                                     "slave.wave_sampling": 1}])]
    tasks = plan_tasks(cases, batch_size=10, workers=1, min_batch_size=1)
    assert [fn for fn, _ in tasks] == [run_case, run_batch_cases, run_batch_cases]
    handed = tasks[0][1]
    assert handed["ran_on"] == "fmu" and "cannot run the slave side's Bolt" in handed["handed_over"]
    # a batch is cases that run as one: the network case with averaged waves is a batch of its own
    assert [[c["id"] for c in arg] for _, arg in tasks[1:]] == [["0", "2"], ["3"]]


def test_a_batch_too_small_to_pay_runs_in_process_and_says_so(tmp_path, capsys):
    """30 cases of random kinds made as many batches of one or two, each 10 times slower than
    the in-process engine (a batch's numpy calls cost the same for 1 case as for 16): a sweep
    on the batched engine took 3 min 26 s against 32 s. A batch under min_batch_size now runs
    its cases one by one in process; their rows say so, and their metrics are run_python's."""
    import sysdesc
    import sysdesc.tools.sweep as sweep
    from sysdesc.tools.sweep import DEFAULT_MIN_BATCH_SIZE, plan_tasks, run_batch_cases, run_case
    common = {"scenario": "free_space", "engine": "batch", "step": 1e-3, "stop_time": 0.1, "output_interval": None}
    plain = [{**common, "id": f"p{i}", "values": {"i": i}, "parameters": {"channel.delay": 0.01 * (i + 1)}}
             for i in range(DEFAULT_MIN_BATCH_SIZE)]
    averaged = [{**common, "id": f"a{i}", "values": {"i": i}, "parameters": {
        "channel.delay": 0.01 * (i + 1), "master.wave_sampling": 1, "slave.wave_sampling": 1}} for i in range(3)]
    tasks = plan_tasks(plain + averaged, batch_size=250, workers=1, min_batch_size=DEFAULT_MIN_BATCH_SIZE)
    assert [fn for fn, _ in tasks] == [run_batch_cases] + [run_case] * 3
    assert len(tasks[0][1]) == DEFAULT_MIN_BATCH_SIZE
    assert all(c["ran_on"] == "python" and "a batch of 3, under min_batch_size = 16, runs faster" in c["handed_over"] for _, c in tasks[1:])
    # two workers halve the group: two batches of 8, under the least, run in process too
    halves = plan_tasks(plain, batch_size=250, workers=2, min_batch_size=DEFAULT_MIN_BATCH_SIZE)
    assert [fn for fn, _ in halves] == [run_case] * DEFAULT_MIN_BATCH_SIZE

    path = spec(tmp_path, 'scenario = "free_space"\nengine = "batch"\nstop_time = 0.2\n'
                          '[parameters]\nT = ["channel.delay"]\n[grid]\nT = [0.05, 0.1, 0.15]\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "r.csv"), "--workers", "1"]) == 0
    assert "3 run one by one in process (batches too small)" in capsys.readouterr().out
    table = pd.read_csv(tmp_path / "r.csv", keep_default_na=False, na_values=[""])
    assert table["engine"].str.startswith("python (handed over: a batch of 3, under min_batch_size = 16, runs faster").all()
    for T, rmse in zip(table["T"], table["pos_rmse"]):
        alone = sysdesc.metrics(sysdesc.run_python("free_space", stop_time=0.2, output_interval=sweep.DEFAULT_OUTPUT_INTERVAL,
                                                   start_values={"channel.delay": T}))
        assert rmse == alone["pos_rmse"]
    for bad in ("0", "2.5", "true"):
        with pytest.raises(SpecError, match=f"min_batch_size must be a positive whole number, not {bad.title() if bad == 'true' else bad}"):
            load_spec(spec(tmp_path, f'scenario = "free_space"\nmin_batch_size = {bad}\n[grid]\nstep = [0.001]\n', "bad.toml"))


def test_a_case_no_engine_runs_fails_its_row_on_the_batch_engine_not_handed_over():
    """Power coupling with drift compensation is refused by every engine: the batch does not
    hand it to the FMU engine as one it cannot run yet, and its row says the reason the
    in-process engine gives."""
    import sysdesc
    from sysdesc.tools.sweep import plan_tasks, run_case
    common = {"scenario": "obstacle", "engine": "batch", "step": 1e-3, "stop_time": 0.05, "output_interval": None}
    bad = {"slave.drift_compensation": 1, "master.coupling": 1, "slave.coupling": 1}
    case = {**common, "id": "x", "values": {"i": 0}, "parameters": bad}
    (fn, arg), = plan_tasks([case], batch_size=10, workers=1, min_batch_size=1)
    assert fn is run_case and "handed_over" not in arg and "ran_on" not in arg
    row = run_case(arg)
    with pytest.raises(sysdesc.TeleopError) as scalar:
        sysdesc.run_python("obstacle", stop_time=0.05, start_values=bad)
    assert row["engine"] == "batch" and str(scalar.value) in row["error"]


def test_a_batch_that_would_not_fit_runs_in_parts_and_only_the_case_too_big_alone_fails(monkeypatch):
    """One case's delay sized every lane's ring, and the batch's refusal failed all its rows
    (299 cases of a 0.1 s delay with one of an hour). The batch now runs in halves: with room
    for 2 lanes of 200 steps of 32 B, the case of a 0.5 s delay over a 0.3 s run (a ring of
    the run's 301 steps + 1) fails alone, saying why, and the others match run_python."""
    import sysdesc
    import sysdesc.run.batch as batch
    from sysdesc.tools.sweep import run_batch_cases
    monkeypatch.setattr(batch, "MAX_MEMORY_BYTES", 2 * 200 * 32)
    common = {"scenario": "free_space", "engine": "batch", "step": 1e-3, "stop_time": 0.3, "output_interval": 0.01}
    delays = [0.05, 0.02, 0.5, 0.01, 0.03]
    rows = run_batch_cases([{**common, "id": str(i), "values": {"T": T}, "parameters": {"channel.delay": T}}
                            for i, T in enumerate(delays)])
    assert [r["T"] for r in rows] == delays
    assert "would need" in rows[2]["error"] and rows[2]["pos_rmse"] is None
    for row, T in zip(rows, delays):
        if T != 0.5:
            ref = sysdesc.metrics(sysdesc.run_python("free_space", stop_time=0.3, output_interval=0.01,
                                                     channel=sysdesc.ChannelConfig(delay=T)))
            assert row["error"] == "" and row["pos_rmse"] == ref["pos_rmse"] and row["energy_created"] == ref["energy_created"]


def sweep_table(tmp_path):
    """A small sweep table written as run_sweep writes one: T × b, a delay of 0 among them."""
    rows = []
    for T in (0.0, 0.2):
        for b in (1.0, 10.0):
            rows.append({"id": f"{T}-{b}", "T": T, "b": b, "pos_rmse": 0.01 + T * b, "passive": b > 1.0,
                         "delay_used": max(T, 0.001), "error": ""})
    path = tmp_path / "t.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def test_sweep_plot_refuses_a_run_result_and_the_same_axis_twice(tmp_path, capsys):
    result = tmp_path / "run.csv"
    assert main(["run", "bolt", "--engine", "python", "--stop-time", "0.05", "--out", str(result)]) == 0
    assert main(["sweep-plot", str(result), "--x", "T", "--y", "b", "--metric", "pos_rmse"]) == 2
    assert "not a table of sweep results" in capsys.readouterr().err
    assert main(["sweep-plot", str(sweep_table(tmp_path)), "--x", "T", "--y", "T", "--metric", "pos_rmse"]) == 2
    assert "a heat map needs two different parameters" in capsys.readouterr().err



def test_sweep_plot_leaves_out_the_damaged_rows_of_a_table_and_says_so(tmp_path, capsys):
    """A sweep leaves out and reruns the rows no run wrote whole; `teleop sweep-plot` read
    them as rows: a row of too few fields, or a last line cut short ("5" of "5.01"), took its
    run's cell (the last row of an id wins) and drew NaN or the cut number there. The map is
    now drawn from the whole rows only, the warning names each line, and the title counts them."""
    import matplotlib
    matplotlib.use("Agg")
    from sysdesc.tools.sweep import heat_map
    path = sweep_table(tmp_path)
    whole = pd.read_csv(path)
    with open(path, "a", encoding="utf-8") as f:
        f.write("0.0-1.0,0.0,1.0\n")                  # too few fields (the header has 7)
        f.write("0.2-10.0,0.2,10.0,5")                 # cut short: no newline at its end
    code = main(["sweep-plot", str(path), "--x", "T", "--y", "b", "--metric", "pos_rmse",
                 "--out", str(tmp_path / "m.png")])
    err = capsys.readouterr().err
    assert code == 0 and (tmp_path / "m.png").stat().st_size > 0
    assert "2 damaged rows" in err and "line 6 (3 fields, the header 7)" in err and "line 7 (cut short" in err
    ax = heat_map(path, "T", "b", "pos_rmse").axes[0]
    assert "2 damaged rows of the table left out" in ax.get_title()
    # the cells are the whole rows' values, 0.01 + T b, one run each
    assert sorted(float(t.get_text()) for t in ax.texts) == sorted(float(f"{v:.3g}") for v in 0.01 + whole["T"] * whole["b"])


def test_heat_map_ticks_tell_values_apart_titles_fit_and_network_names_have_units(tmp_path):
    """Ticks of log-spaced values were printed to six digits ('59.9484'), values that differ
    in the fifth digit would share a label at three; a network study's [set] made a title line
    that ran off both edges; jitter_std and the other built-in network names had no unit."""
    import json
    import pandas as pd
    from sysdesc.tools.sweep import _tick_labels, heat_map
    assert _tick_labels([1.0, 35.93813663804626, 59.94842503189409], "b", pd.DataFrame()) == ["1", "35.9", "59.9"]
    assert _tick_labels([1.0, 1.0001, 1.0002], "b", pd.DataFrame()) == ["1", "1.0001", "1.0002"]
    assert _tick_labels([5000.0, 1e4, 2e4], "wall_k", pd.DataFrame()) == ["5000", "10000", "20000"]   # not 5e+03
    rows = [{"id": f"{i:016x}", "jitter_std": j, "playout": p, "pos_rmse": 0.1 * i, "error": "",
             "engine": "python", "scenario": "obstacle"}
            for i, (j, p) in enumerate((j, p) for j in (0.0, 0.01) for p in (0.1, 0.2))]
    path = tmp_path / "t.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    (tmp_path / "t.csv.json").write_text(json.dumps({"stop_time": 10.0, "set": {
        f"channel.setting_{k}": k for k in range(12)}}))
    ax = heat_map(path, "jitter_std", "playout", "pos_rmse").axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("jitter_std [s]", "playout [s]")
    lines = ax.get_title().split("\n")
    assert max(map(len, lines)) <= 80 and "10 s runs" in ax.get_title() and "channel.setting_11 = 11" in ax.get_title()


def test_heat_map_title_annotations_booleans_and_zero_delay(tmp_path):
    import matplotlib.colors as mcolors
    from sysdesc.tools.sweep import DESCRIPTIONS, heat_map
    table = sweep_table(tmp_path)
    fig = heat_map(table, "T", "b", "pos_rmse")
    ax = fig.axes[0]
    assert DESCRIPTIONS["pos_rmse"] in ax.get_title() and "pos_rmse" not in ax.get_title()
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0 (used 0.001)", "0.2"]
    im = ax.images[0]
    for text in ax.texts:                         # black on light cells, white on dark ones
        r, g, b, _ = im.cmap(im.norm(float(text.get_text())))
        light = 0.2126 * r + 0.7152 * g + 0.0722 * b > 0.5
        assert mcolors.to_hex(text.get_color()) == ("#000000" if light else "#ffffff")
    assert {mcolors.to_hex(t.get_color()) for t in ax.texts} == {"#000000", "#ffffff"}
    fig = heat_map(table, "T", "b", "passive")
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["true", "some runs", "false"]
    assert ax.images[0].cmap.N == 3 and len(fig.axes) == 1            # three colours, no colour bar
    assert sorted(t.get_text() for t in ax.texts) == ["false", "false", "true", "true"]


def test_a_true_false_cell_over_runs_that_disagree_says_how_many_hold(tmp_path):
    """A cell of T × b averaged over k holds runs passive and not: it is neither the colour
    of true nor of false, and it says "1 of 2"; a zero delay whose runs used two different
    delays (at two steps) is labelled with both."""
    from sysdesc.tools.sweep import heat_map
    rows = [{"id": f"{T}-{b}-{k}", "T": T, "b": b, "k": k, "passive": not (b == 10.0 and k == 3.0),
             "delay_used": max(T, k * 1e-3), "error": ""}
            for T in (0.0, 0.2) for b in (1.0, 10.0) for k in (1.0, 3.0)]
    path = tmp_path / "t.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    ax = heat_map(path, "T", "b", "passive").axes[0]
    cells = {(round(t.get_position()[0]), round(t.get_position()[1])): t.get_text() for t in ax.texts}
    assert cells == {(0, 0): "true", (1, 0): "true", (0, 1): "1 of 2", (1, 1): "1 of 2"}
    shown = ax.images[0].get_array()
    assert shown[1, 0] != shown[0, 0] and shown[1, 0] == shown[1, 1]           # b = 10: the "some" colour
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0 (used 0.001–0.003)", "0.2"]


def test_a_cell_with_failed_runs_says_so_and_counts_them_as_not_holding(tmp_path):
    """A cell of T × b over k where one of two runs stopped (its state not finite) drew
    "true" for passive, the other run's number for pos_rmse and "1 of 2" for bounded: the
    failed row has no passive and no pos_rmse, and pandas' mean and count skip it. By hand:
    passive holds in 1 of the 2 runs of (0.2, 10), its pos_rmse is the one run's 0.3, and
    the cell with no finished run is blank but for its count."""
    from sysdesc.tools.sweep import heat_map
    rows = []
    for T in (0.0, 0.2):
        for b in (1.0, 10.0):
            for k in (1.0, 3.0):
                fails = (T, b) == (0.0, 1.0) or (T, b, k) == (0.2, 10.0, 3.0)
                rows.append({"id": f"{T}-{b}-{k}", "T": T, "b": b, "k": k, "delay_used": max(T, 1e-3),
                             "passive": None if fails else True, "bounded": not fails,
                             "pos_rmse": None if fails else T + b / 100,
                             "error": "the slave side's state is no longer finite at t = 0.85 s" if fails else ""})
    path = tmp_path / "t.csv"
    pd.DataFrame(rows).to_csv(path, index=False)

    def cells(metric):
        ax = heat_map(path, "T", "b", metric).axes[0]
        return {(round(t.get_position()[0]), round(t.get_position()[1])): t.get_text() for t in ax.texts}, ax

    for metric in ("passive", "bounded"):
        drawn, ax = cells(metric)
        assert drawn == {(0, 0): "2 failed" if metric == "passive" else "false\n2 failed", (1, 0): "true",
                         (0, 1): "true", (1, 1): "1 of 2\n1 failed"}, metric
        shade = ax.images[0].get_array()
        assert shade[1, 1] == 1.0 and shade[1, 0] == 2.0                       # "some runs", "true"
    drawn, _ = cells("pos_rmse")
    assert drawn == {(0, 0): "2 failed", (1, 0): "0.21", (0, 1): "0.1", (1, 1): "0.3\n1 failed"}


def test_a_heat_map_says_what_it_averages_over_and_refuses_an_empty_metric(tmp_path, capsys):
    """A cell over T and b of a T × b × k sweep is the mean over k: the title says so. A
    metric no run has (a network's count, without a network) is refused, not drawn blank."""
    from sysdesc.tools.sweep import heat_map
    rows = [{"id": f"{T}-{b}-{k}", "T": T, "b": b, "k": k, "peak_force": 10.0 * k + T, "lost": None, "error": ""}
            for T in (0.1, 0.2) for b in (1.0, 10.0) for k in (1.0, 3.0)]
    path = tmp_path / "t3.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    ax = heat_map(path, "T", "b", "peak_force").axes[0]
    assert ax.get_title().endswith("over T and b, the mean over k")
    assert sorted(t.get_text() for t in ax.texts) == ["20.1", "20.1", "20.2", "20.2"]     # (10 + 30) / 2 + T
    assert main(["sweep-plot", str(path), "--x", "T", "--y", "b", "--metric", "lost"]) == 2
    assert "no run has a value of 'lost'" in capsys.readouterr().err
    assert not (tmp_path / "t3-lost.png").exists()


def test_a_network_name_sets_what_it_needs_unless_set_says_otherwise(tmp_path):
    """A grid of `loss` with no loss model lost nothing, run after run, and the table looked
    fine. Each network name brings the network and the model that reads it; [set] wins."""
    s = load_spec(spec(tmp_path, 'scenario = "obstacle"\n[grid]\nloss = [0.0, 0.2]\njitter_std = [0.01]\n'
                                 'correlation_time = [0.05]\nplayout = [0.3]\n'))
    for run in s["runs"]:
        p = run["parameters"]
        assert (p["channel.network"], p["channel.loss_model"], p["channel.jitter_model"], p["channel.receiver"]) == \
            (1, 1, 3, 1)                                   # bernoulli, ar1 (it reads both), playout
    s = load_spec(spec(tmp_path, 'scenario = "obstacle"\n[set]\n"channel.loss_model" = 2\n[grid]\nloss = [0.0]\n',
                       "ge.toml"))
    assert s["runs"][0]["parameters"]["channel.loss_model"] == 2
    own = load_spec(spec(tmp_path, 'scenario = "obstacle"\n[parameters]\nloss = ["slave.wall_k"]\n[grid]\nloss = [1e3]\n',
                         "own.toml"))
    assert own["runs"][0]["parameters"] == {"slave.wall_k": 1e3}        # a name of its own brings nothing


def test_the_table_has_a_record_of_what_every_run_shared(tmp_path, capsys):
    """The rows say what was swept; what every run shared ([set], the runs' length, the
    names' targets) is in RESULTS.json beside the table, named after the table's whole name
    (a run's r.json beside it is not taken), and the heat map's title says it."""
    import json
    path = spec(tmp_path, 'scenario = "obstacle"\nengine = "python"\nstop_time = 0.2\n[parameters]\n'
                          'T = ["channel.delay"]\nb = ["master.b", "slave.b"]\n[grid]\nT = [0.05, 0.1]\nb = [5.0, 10.0]\n'
                          '[set]\n"slave.wall_k" = 2e4\n')
    (tmp_path / "r.json").write_text("a run's own")
    out = tmp_path / "r.parquet"
    run_sweep(path, out, workers=1, progress=False)
    record = json.loads((tmp_path / "r.parquet.json").read_text())
    assert record["set"] == {"slave.wall_k": 2e4} and record["stop_time"] == 0.2 and record["scenario"] == "obstacle"
    assert record["swept"]["T"] == ["channel.delay"] and record["runs"] == record["rows"] == 4
    assert (tmp_path / "r.json").read_text() == "a run's own"
    from sysdesc.tools.sweep import heat_map
    title = heat_map(out, "T", "b", "pos_rmse").axes[0].get_title()
    assert title.startswith("obstacle: ") and title.endswith("\n0.2 s runs, slave.wall_k = 20000")
    (tmp_path / "r.parquet.json").write_text("{")
    assert main(["sweep-plot", str(out), "--x", "T", "--y", "b", "--metric", "pos_rmse"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "r.parquet.json: not the record of a sweep" in err


def test_a_heat_map_of_too_many_values_a_side_is_refused_before_it_is_drawn(tmp_path, capsys):
    """A list-mode sweep has a value of x and y per run: 3000 runs made a 3000 × 3000 map, a
    minute and a gigabyte; it is refused with one line, and nothing is written."""
    n = 201
    pd.DataFrame({"id": [f"{i:016x}" for i in range(n)], "T": np.arange(n) * 1e-3, "b": np.arange(n) * 1.0,
                  "pos_rmse": np.ones(n), "error": [""] * n}).to_csv(tmp_path / "t.csv", index=False)
    assert main(["sweep-plot", str(tmp_path / "t.csv"), "--x", "T", "--y", "b", "--metric", "pos_rmse"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--x 'T' has 201 distinct values; a heat map draws at most 200" in err
    assert not (tmp_path / "t-pos_rmse.png").exists()


def test_a_swept_delay_back_of_zero_is_labelled_with_the_delay_it_had(tmp_path):
    """delay_back 0 rounds to one step, as delay 0 does: the heat map's axis says so, from the
    runs' delay_back_used (not delay_used, the other way's); a negative one is the delay."""
    from sysdesc.tools.sweep import heat_map
    rows = [{"id": f"{T2}-{b}", "delay_back": T2, "b": b, "pos_rmse": 0.01 + T2 * b, "delay_used": 0.2,
             "delay_back_used": max(T2, 0.001) if T2 >= 0 else 0.2, "error": ""}
            for T2 in (-1.0, 0.0, 0.2) for b in (1.0, 10.0)]
    path = tmp_path / "t.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    ax = heat_map(path, "delay_back", "b", "pos_rmse").axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["-1 (= delay)", "0 (used 0.001)", "0.2"]


@pytest.mark.parametrize("kw,words", [({"workers": 0}, "workers must be a positive whole number, not 0"),
                                      ({"workers": 1.5}, "not 1.5"), ({"workers": True}, "not True"),
                                      ({"out": None}, "out must be a path, not NoneType"),
                                      ({"scheduler": ""}, "--scheduler '' names no scheduler")])
def test_run_sweep_refuses_what_would_run_nothing_or_read_elsewhere(tmp_path, kw, words):
    """workers = 0 submitted no task and reported every run done, with no table."""
    args = {"out": tmp_path / "o.csv", "workers": 2, **kw}
    with pytest.raises(SpecError, match=words):
        run_sweep(spec(tmp_path, 'scenario = "bolt"\nengine = "python"\nstop_time = 0.01\n[grid]\ndelay = [0.1]\n'),
                  args.pop("out"), progress=False, **args)
    assert not (tmp_path / "o.csv").exists() and not (tmp_path / "o.csv.parts").exists()
    with pytest.raises(SpecError, match="a path to a TOML file, not int"):
        load_spec(0)                      # not standard input, read as file descriptor 0


def test_a_sigterm_while_the_cluster_starts_is_raised_once_it_is_whole(monkeypatch, tmp_path):
    """A SIGTERM inside Dask's start left a cluster half made (and Dask's exit printed its
    tracebacks): it is noted, raised when the client and cluster exist, and both are closed,
    the scratch folder removed."""
    import os
    import signal

    import dask.distributed

    from sysdesc.tools import sweep
    closed = []

    class Cluster:
        def __init__(self):
            self.teleop_scratch = str(tmp_path / "scratch")
            os.mkdir(self.teleop_scratch)
            self.teleop_scratch_lock = os.open(self.teleop_scratch, os.O_RDONLY)

        def close(self):
            closed.append("cluster")

    class Client:
        def __init__(self, cluster):
            os.kill(os.getpid(), signal.SIGTERM)            # arrives while the client is made
            closed.append("made")

        def close(self):
            closed.append("client")

    class Term(Exception):
        pass

    def term(signum, frame):
        raise Term()
    monkeypatch.setattr(sweep, "_local_cluster", lambda workers: Cluster())
    monkeypatch.setattr(dask.distributed, "Client", Client)
    previous = signal.signal(signal.SIGTERM, term)
    try:
        with pytest.raises(Term):
            sweep._client(None, 1)
        assert signal.getsignal(signal.SIGTERM) is term and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert closed == ["made", "client", "cluster"] and not os.path.exists(tmp_path / "scratch")


def test_a_sweep_resumed_under_other_names_takes_them(tmp_path):
    """A run's id hashes what it runs: the same runs swept as T (channel.delay) and then as the
    built-in delay are one sweep, and the table is this specification's, its axis `delay`
    with every value, no column `T` left."""
    out = tmp_path / "o.csv"
    head = 'scenario = "bolt"\nengine = "python"\nstop_time = 0.02\n'
    first = spec(tmp_path, head + '[parameters]\nT = ["channel.delay"]\n[grid]\nT = [0.01, 0.02]\n', "a.toml")
    assert run_sweep(first, out, workers=1, progress=False)["ran"] == 2
    again = run_sweep(spec(tmp_path, head + "[grid]\ndelay = [0.01, 0.02]\n", "b.toml"), out, workers=1,
                      progress=False)
    assert again["ran"] == 0 and again["skipped"] == 2
    table = pd.read_csv(out)
    assert "T" not in table and list(table["delay"]) == [0.01, 0.02]
    assert list(table["delay_used"]) == pytest.approx([0.01, 0.02])


def test_a_metric_named_with_a_slash_gets_a_figure_of_one_file_name(tmp_path, capsys):
    """A sweep takes the name "a/b" for a parameter; sweep-plot made its default figure's
    name of it, 'r-a/b.png', and failed (exit 1) naming a file the user never typed."""
    rows = [{"id": f"{T}-{b}", "T": T, "b": b, "a/b": T * b, "error": ""} for T in (0.1, 0.2) for b in (1.0, 2.0)]
    pd.DataFrame(rows).to_csv(tmp_path / "r.csv", index=False)
    assert main(["sweep-plot", str(tmp_path / "r.csv"), "--x", "T", "--y", "b", "--metric", "a/b"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r-a_b.png", "r.csv"]
    assert capsys.readouterr().out == f"wrote {tmp_path / 'r-a_b.png'}\n"


def test_a_specification_that_is_a_folder_is_named_before_the_tables_default(tmp_path, monkeypatch, capsys):
    """`teleop sweep .` said "--out: '.parquet' must end in .parquet or .csv": the default
    table's name was made of the folder's, and --out, which was not given, took the blame."""
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "."]) == 2
    assert capsys.readouterr().err == "teleop: error: '.' is a folder, not a file\n"
    assert list(tmp_path.iterdir()) == []


def test_a_range_whose_span_is_beyond_a_double_has_its_values(tmp_path):
    """{start = -1e308, stop = 1e308, num = 3} was refused as "nan is not a finite number",
    a value nobody wrote: the span, 2e308, overflowed in numpy's linspace. By hand its values
    are -1e308, 0 and 1e308; a range within a double keeps numpy's values, bit for bit (the
    runs' ids are made of them)."""
    wide = load_spec(spec(tmp_path, 'scenario = "free_space"\n[grid]\ndelay_back = {start = -1e308, stop = 1e308, num = 3}\n'))
    assert [r["values"]["delay_back"] for r in wide["runs"]] == [-1e308, 0.0, 1e308]
    plain = load_spec(spec(tmp_path, 'scenario = "free_space"\n[grid]\ndelay = {start = 0.1, stop = 0.7, num = 7}\n', "p.toml"))
    assert [r["values"]["delay"] for r in plain["runs"]] == list(np.linspace(0.1, 0.7, 7))


def test_one_case_too_big_for_memory_is_one_case():
    import sysdesc
    from sysdesc.run.batch import _check_memory
    with pytest.raises(sysdesc.InputError, match="^1 case of 50000001 rows would not fit in memory"):
        _check_memory(1, 50_000_001, 40)


def test_sweep_plot_of_a_missing_table_is_no_such_file(tmp_path):
    """Called from Python it said "not a table of sweep results (no column 'id' …)" of a file
    that is not there; the command line says no such file, and so does the API now."""
    import sysdesc
    with pytest.raises(sysdesc.InputError, match=r"^no such file '.*gone\.parquet'$"):
        sysdesc.sweep_plot(tmp_path / "gone.parquet", "T", "b", "pos_rmse", tmp_path / "m.png")
    assert list(tmp_path.iterdir()) == []
