"""The Python API given what it does not take: one TeleopError naming the argument, as the
command line gives, not an AttributeError from deep inside."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

import sysdesc

CALLS = {
    "start values as a list": (lambda: sysdesc.run_python("free_space", stop_time=0.01,
                                                          start_values=[("master.b", 1.0)]),
                               sysdesc.ParameterError, "start values are a mapping of COMPONENT.PARAMETER to value, not a list"),
    "no scenario": (lambda: sysdesc.run_python(None, stop_time=0.01),
                    sysdesc.InputError, "a scenario is a Scenario or one of free_space, obstacle, bolt, handle, not NoneType"),
    "a scenario's number": (lambda: sysdesc.teleop_system(3, None), sysdesc.InputError, "not int"),
    "batch of nothing": (lambda: sysdesc.run_batch("free_space", None, stop_time=0.01),
                         sysdesc.ParameterError, "cases are a sequence of {COMPONENT.PARAMETER: value} mappings, not a NoneType"),
    "batch of one mapping": (lambda: sysdesc.run_batch("free_space", {"master.b": 1.0}, stop_time=0.01),
                             sysdesc.ParameterError, "not a dict"),
    "a case as a list": (lambda: sysdesc.run_batch("free_space", [{}, [("master.b", 1.0)]], stop_time=0.01),
                         sysdesc.ParameterError, "case 1 is a list, not a mapping"),
    "compare a missing file": (lambda: sysdesc.compare("missing.csv", "missing2.csv"),
                               sysdesc.CompareError, "no such file 'missing.csv'"),
    # what an argument is not, named where it is given, not an AttributeError inside
    "fmus as a folder's name": (lambda: sysdesc.teleop_system("obstacle", "fmus"), sysdesc.InputError,
                                "fmus must be a dict of FMU name to path (fmus.build.build_fmus()), not str"),
    "a misspelt FMU": (lambda: sysdesc.teleop_system("obstacle", {"Slave": "x.fmu"}), sysdesc.InputError,
                       "fmus: Slave is not an FMU of the teleoperator"),
    "an FMU's number": (lambda: sysdesc.teleop_system("obstacle", {"Channel": 5}), sysdesc.InputError,
                        "fmus['Channel'] must be a path, not int"),
    "a channel by name": (lambda: sysdesc.run_python("obstacle", channel="slow", stop_time=0.01), sysdesc.InputError,
                          "channel must be a ChannelConfig (or network= a NetworkConfig), not str"),
    "simulate a scenario's name": (lambda: sysdesc.simulate("obstacle"), sysdesc.InputError,
                                   "simulate needs a System (sysdesc.teleop_system, or a Package's system), not str"),
    "simulate in no folder": (lambda: sysdesc.simulate(sysdesc.teleop_system("bolt"), workdir="nope/x"),
                              sysdesc.InputError, "workdir 'nope/x' is not a folder"),
    "an archive of nothing": (lambda: sysdesc.write_ssp(None, "a.ssp"), sysdesc.SSPError,
                              "write_ssp needs a System (sysdesc.teleop_system), not NoneType"),
    "metrics of a file's name": (lambda: sysdesc.metrics("a.csv"), sysdesc.InputError,
                                 "metrics needs a Result (run_python, simulate, read_result), not str"),
    "metrics of another system": (lambda: sysdesc.metrics(sysdesc.Result(("time", "x"), [[0.0, 1.0]])),
                                  sysdesc.InputError, "metrics needs a teleoperator's result; this one has no"),
    "out as a number": (lambda: sysdesc.run_python("bolt", stop_time=0.01, out=5), sysdesc.InputError,
                        "out must be a str or a path, not int"),
    "a package of nothing": (lambda: sysdesc.Package(None), sysdesc.InputError,
                             "an archive must be a str or a path, not NoneType"),
    "read nothing": (lambda: sysdesc.read_result(None), sysdesc.InputError,
                     "a file to read must be a str or a path, not NoneType"),
    "compare with nothing": (lambda: sysdesc.compare(None, "b.csv"), sysdesc.CompareError, "not NoneType"),
    "a step of True": (lambda: sysdesc.run_python("bolt", stop_time=0.01, step_size=True), sysdesc.InputError,
                       "step size must be a positive number, not True"),
    "a stop time as text": (lambda: sysdesc.run_python("bolt", stop_time="0.1"), sysdesc.InputError,
                            "stop time must be a finite number, not '0.1'"),
    "a stop time of 400 digits": (lambda: sysdesc.run_batch("bolt", [{}], stop_time=10**400), sysdesc.InputError,
                                  "not 10000000000000000000… (401 characters)"),
    # math.isfinite(10**400) raised OverflowError
    "a gain past a double": (lambda: sysdesc.run_python("obstacle", stop_time=0.01, drift_compensation={"gain": 10**400}),
                             sysdesc.InputError, "drift compensation gain = 10000000000000000000… (401 characters) is "
                                                 "outside its range"),
    # os.path.isdir(1.0): TypeError; of 10**5000, OverflowError
    "a workdir of a number": (lambda: sysdesc.simulate(sysdesc.teleop_system("bolt"), workdir=1.0), sysdesc.InputError,
                              "workdir must be a str or a path, not float"),
    "an algorithm of 5001 digits": (lambda: sysdesc.simulate(sysdesc.teleop_system("bolt"), algorithm=10**5000),
                                    sysdesc.InputError, "not an integer of about 5001 digits"),
    "a cache of True": (lambda: sysdesc.simulate(sysdesc.teleop_system("bolt"), extract_cache=True), sysdesc.InputError,
                        "extract_cache must be a str or a path, not bool"),
    # names that name no file: '' was Path('.') ("has an empty name"), "x.csv/" wrote x.csv
    "out of ''": (lambda: sysdesc.run_python("bolt", stop_time=0.01, out=""), sysdesc.InputError, "out '' names no file"),
    "out ending in /": (lambda: sysdesc.run_python("bolt", stop_time=0.01, out="x.csv/"), sysdesc.InputError,
                        "out 'x.csv/' ends in '/'"),
    # '.' as a Path has no name: making its sidecar's raised a bare ValueError
    "out of '.'": (lambda: sysdesc.run_python("bolt", stop_time=0.01, out="."), sysdesc.InputError,
                   "out '.' names a folder, not a file"),
    "a result to '.'": (lambda: sysdesc.write_result(".", sysdesc.Result(("time", "x"), [[0.0, 1.0]])),
                        sysdesc.InputError, "path '.' names a folder, not a file"),
    "out with a NUL": (lambda: sysdesc.run_python("bolt", stop_time=0.01, out="a\0.csv"), sysdesc.InputError,
                       "holds a NUL character"),
    "an archive of ''": (lambda: sysdesc.write_ssp(sysdesc.teleop_system("bolt"), ""), sysdesc.SSPError,
                         "write_ssp: the path '' names no file"),
    "a result to ''": (lambda: sysdesc.write_result("", sysdesc.Result(("time", "x"), [[0.0, 1.0]])),
                       sysdesc.InputError, "path '' names no file"),
    "a package of a folder": (lambda: sysdesc.Package("."), sysdesc.SSPError, "'.' is a folder, not a file"),  # "no such file"
    # more digits than Python turns into text: the message's repr raised "Exceeds the limit (4300 digits)"
    "a seed of 5001 digits": (lambda: sysdesc.run_python("free_space", stop_time=0.01,
                                                         start_values={"channel.seed": 10**5000}),
                              sysdesc.ParameterError, "channel.seed is a 32-bit Integer; an integer of about 5001 digits"),
}


@pytest.mark.parametrize("call", list(CALLS))
def test_what_the_api_does_not_take_is_named(call, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    function, error, words = CALLS[call]
    with pytest.raises(error) as e:
        function()
    assert words in str(e.value) and "\n" not in str(e.value)
    assert list(tmp_path.iterdir()) == []


def test_a_scenario_is_taken_by_name_or_as_itself():
    """The control case: both spellings run the same scenario."""
    by_name = sysdesc.run_python("obstacle", stop_time=0.02)
    itself = sysdesc.run_python(sysdesc.get_scenario("obstacle"), stop_time=0.02)
    assert (by_name.data == itself.data).all()
    assert [r.data.tolist() for r in sysdesc.run_batch(sysdesc.SCENARIOS["obstacle"], [{}], stop_time=0.02)] == \
        [by_name.data.tolist()]


@pytest.mark.parametrize("tolerance", [float("nan"), -1.0, True, "x", {"master.ee_x": float("inf")}])
def test_compare_refuses_a_tolerance_the_command_line_refuses(tolerance, tmp_path):
    """NaN held a column to nothing and True to 1: refused as `teleop compare --tolerance` refuses them."""
    path = tmp_path / "a.csv"
    sysdesc.run_python("bolt", stop_time=0.01, out=path)
    with pytest.raises(sysdesc.CompareError, match="must be a non-negative number"):
        sysdesc.compare(path, path, tolerance=tolerance)
    assert sysdesc.compare(path, path, tolerance=0.0).passed


def test_numpy_integers_are_whole_numbers_and_a_figure_is_a_png(tmp_path):
    """max_steps=np.int64(1000) was "not a positive whole number"; plot_result(r, "r.csv")
    wrote PNG bytes over the result it drew."""
    import numpy as np
    r = sysdesc.run_python("free_space", stop_time=0.01, max_steps=np.int64(1000), out=tmp_path / "r.csv")
    assert r.meta["steps"] == 10
    before = (tmp_path / "r.csv").read_bytes()
    for out in ("r.csv", "r.json", "r.pdf"):
        with pytest.raises(sysdesc.InputError, match="a figure is written as PNG, and its name must end in .png"):
            sysdesc.plot_result(tmp_path / "r.csv", tmp_path / out)
    assert (tmp_path / "r.csv").read_bytes() == before and not (tmp_path / "r.pdf").exists()


def test_a_streamed_result_does_not_read_a_later_runs_rows(tmp_path):
    """Two runs to one out=: the first Result read the second's rows under its own metadata."""
    out = tmp_path / "r.csv"
    first = sysdesc.run_python("free_space", stop_time=0.5, out=out)
    second = sysdesc.run_python("obstacle", stop_time=0.2, out=out)
    assert second.data.shape[0] == second.meta["rows"] == 201
    with pytest.raises(sysdesc.InputError, match="no longer the file this run wrote"):
        first.data
    # and so through a column, and what reads columns: it was "KeyError: no column 'time'"
    for read in (lambda: first["time"], lambda: sysdesc.metrics(first)):
        with pytest.raises(sysdesc.InputError, match="no longer the file this run wrote"):
            read()
    again = sysdesc.run_python("free_space", stop_time=0.5, out=tmp_path / "s.csv")
    assert again.data.shape[0] == again.meta["rows"] == 501


def test_numpy_numbers_in_meta_are_written_and_what_json_cannot_hold_is_refused_first(fmus, tmp_path):
    """An np.int64 in meta ran the whole run, then lost it to a TypeError from json."""
    system = sysdesc.teleop_system("free_space", fmus)
    r = sysdesc.simulate(system, stop_time=0.01, out=tmp_path / "m.csv", meta={"case": np.int64(7),
                                                                              "gains": np.array([1.5, 2.0])})
    meta = json.loads((tmp_path / "m.json").read_text())
    assert (meta["case"], meta["gains"]) == (7, [1.5, 2.0]) and r.meta["case"] == 7
    with pytest.raises(sysdesc.InputError, match="meta cannot be written to the result's JSON"):
        sysdesc.simulate(system, stop_time=0.01, out=tmp_path / "n.csv", meta={"f": object()})
    assert not (tmp_path / "n.csv").exists()


def test_a_run_refuses_to_write_its_result_over_a_components_fmu(fmus, tmp_path):
    """simulate(out=the Channel's FMU) replaced the FMU with the CSV, and every later run
    failed on 'not a readable FMU'; write_ssp already refused packing over its own FMU."""
    import shutil
    copies = {name: Path(shutil.copy(path, tmp_path / Path(path).name)) for name, path in fmus.items()}
    system = sysdesc.teleop_system("free_space", copies)
    before = copies["Channel"].read_bytes()
    (tmp_path / "link.csv").symlink_to(copies["Channel"])
    for out in (copies["Channel"], tmp_path / "link.csv"):
        with pytest.raises(sysdesc.InputError, match="is the FMU of component 'channel'"):
            sysdesc.simulate(system, stop_time=0.01, out=out)
    assert copies["Channel"].read_bytes() == before
    assert sysdesc.simulate(system, stop_time=0.01).meta["steps"] == 10


def test_start_values_refused_bind_none_of_them(fmus):
    """A refused start value left those before it bound: the system ran on with a delay of
    0.3 s that no call had accepted."""
    system = sysdesc.teleop_system("free_space", fmus)
    before = dict(system.component("channel").parameters)
    with pytest.raises(sysdesc.ParameterError, match="master.kc_t"):
        sysdesc.simulate(system, stop_time=0.01, start_values={"channel.delay": 0.3, "master.kc_t": "soft"})
    assert system.component("channel").parameters == before


def test_write_result_writes_only_what_read_result_reads_back(tmp_path):
    """It wrote files read_result then refused (ragged, time second or backwards, a name
    twice or with a comma, rows the sidecar miscounts), and raised TypeError or
    AttributeError for data or metadata of the wrong kind. Each is one InputError now, and
    no file is written; a good result still round-trips."""
    import numpy as np
    from sysdesc import Result
    t = np.array([[0.0, 1.0], [0.1, 2.0]])
    bad = [
        (None, "needs a Result"),
        (Result(("x", "time"), t[:, ::-1].copy()), "first column is time, not 'x'"),
        (Result(("time", "a", "a"), np.column_stack([t, t[:, 1]])), "result column 'a' appears twice"),
        (Result(("time", "a,b"), t), "result column 'a,b'"),
        (Result(("time", "a"), t[::-1].copy()), "never go backwards"),
        (Result(("time", "a"), t, {"rows": 99}), "says 99 rows and its data hold 2"),
        (Result(("time", "a"), t, {"when": object()}), "metadata must be JSON"),
    ]
    for i, (result, words) in enumerate(bad):
        with pytest.raises(sysdesc.InputError, match=re.escape(words)):
            sysdesc.write_result(tmp_path / f"r{i}.csv", result)
    with pytest.raises(sysdesc.InputError, match="rows of 3 numbers"):      # refused as it is made
        Result(("time", "a", "b"), t)
    assert list(tmp_path.iterdir()) == []
    path = sysdesc.write_result(tmp_path / "good.csv", Result(("time", "a"), t, {"rows": 2}))
    assert sysdesc.read_result(path).data.tolist() == t.tolist()


def test_a_trace_given_as_a_number_opens_no_file_descriptor(tmp_path):
    """open() takes an int for a file descriptor: trace=1 read the process's stdout, and
    closed it; in a fresh process, so that this one's stays open whatever happens."""
    import subprocess
    import sys
    code = ("import channel\n"
            "try:\n    channel.NetworkConfig(trace=1)\n"
            "except ValueError as e:\n    print(e)\n"
            "print('stdout still open')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.stdout.splitlines() == ["a trace is the path of a CSV file, not int", "stdout still open"], proc.stderr


@pytest.fixture
def fifo(tmp_path):
    """A FIFO no one writes to (opening it to read blocks), and an alarm that turns a
    block into a failure rather than a hung test."""
    import os
    import signal
    path = tmp_path / "fifo"
    os.mkfifo(path)

    def late(signum, frame):
        raise TimeoutError("blocked on the FIFO")
    previous = signal.signal(signal.SIGALRM, late)
    signal.alarm(30)
    yield path
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


def test_a_fifo_is_refused_without_reading_it(fmus, fifo, tmp_path):
    """Each of these blocked for good opening the FIFO to read (and /dev/zero, read as an
    FMU, filled the memory)."""
    import channel
    with pytest.raises(ValueError, match="fifo: not a regular file"):
        channel.NetworkConfig(trace=str(fifo))
    with pytest.raises(sysdesc.ParameterError, match="component 'master': .*fifo' is not a regular file"):
        sysdesc.simulate(sysdesc.teleop_system("free_space", {**fmus, "MasterSide": fifo}), stop_time=0.01)
    system = sysdesc.teleop_system("free_space", fmus)
    system.component("master").fmu = fifo
    with pytest.raises(sysdesc.SSPError, match="not written: resources/fifo is not a readable FMU .*not a regular file"):
        sysdesc.write_ssp(system, tmp_path / "a.ssp")
    with pytest.raises(sysdesc.SSPError, match="fifo' is not a regular file"):
        sysdesc.Package(fifo)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo"]


def test_a_tolerance_past_a_double_is_refused(tmp_path):
    """math.isfinite(10**400) raised OverflowError."""
    sysdesc.run_python("bolt", stop_time=0.01, out=tmp_path / "r.csv")
    with pytest.raises(sysdesc.CompareError, match=r"not 10000000000000000000… \(401 characters\)"):
        sysdesc.compare(tmp_path / "r.csv", tmp_path / "r.csv", tolerance=10**400)


def test_a_relative_extract_cache_is_the_working_folders(fmus, tmp_path, monkeypatch):
    """fmpy instantiates from a file URI, which a relative folder is not: the run failed in
    instantiate, as a component's failure, and left the FMUs unpacked."""
    monkeypatch.chdir(tmp_path)
    absolute = {name: Path(path).resolve() for name, path in fmus.items()}
    result = sysdesc.simulate(sysdesc.teleop_system("bolt", absolute), stop_time=0.01, extract_cache="cache")
    assert len(result.data) == 11
    assert sorted(p.name.split("-")[0] for p in (tmp_path / "cache").iterdir()) == ["Channel", "MasterSide", "SlaveSide"]


def _scenario(name, **changes):
    import dataclasses
    from sysdesc.description.scenarios import SCENARIOS
    base = SCENARIOS[name]
    parts = {part: dataclasses.replace(getattr(base, part), **fields) if isinstance(fields, dict) else fields
             for part, fields in changes.items()}
    return dataclasses.replace(base, **parts)


def _handle_path(**fields):
    import dataclasses
    from sysdesc.description.scenarios import SCENARIOS
    hand = SCENARIOS["handle"].operator
    return dataclasses.replace(hand, trajectory=dataclasses.replace(hand.trajectory, **fields))


@pytest.mark.parametrize("scenario,error,words", [
    # TypeErrors from inside: float(None), 'NoneType' is not iterable, KeyError <class 'NoneType'>
    (lambda: _scenario("obstacle", operator={"fx": None}), sysdesc.InputError, "ConstantWrench.fx = None is not a number"),
    (lambda: _scenario("obstacle", q0=None), sysdesc.InputError, "q0 is the 3 joint angles [rad], not None"),
    (lambda: _scenario("handle", operator={"trajectory": None}), sysdesc.InputError, "Hand.trajectory is NoneType"),
    # two angles ran with the FMU's third
    (lambda: _scenario("obstacle", q0=(0.1, 0.2)), sysdesc.InputError, "not (0.1, 0.2)"),
    # ran, though start values refuse the same: a wall that pulls, a path of no time (ZeroDivisionError mid-run)
    (lambda: _scenario("obstacle", environment={"k": -1.0}), sysdesc.ParameterError, "slave.wall_k = -1.0 is out of range"),
    (lambda: _scenario("obstacle", environment={"x_w": float("nan")}), sysdesc.ParameterError, "slave.wall_x is a finite Real"),
    (lambda: _scenario("handle", operator=_handle_path(duration=0.0)), sysdesc.ParameterError,
     "master.path_duration = 0.0 is out of range (0, inf)"),
], ids=["a wrench of None", "no joint angles", "a hand of no path", "two joint angles", "a wall of k < 0",
        "a wall at NaN", "a path of no time"])
def test_a_scenario_built_by_hand_is_checked_as_start_values_are(scenario, error, words):
    with pytest.raises(error) as e:
        sysdesc.run_python(scenario(), stop_time=0.01)
    assert words in str(e.value) and "\n" not in str(e.value), str(e.value)


def _replace_connection(system, **fields):
    import dataclasses
    system.connections[0] = dataclasses.replace(system.connections[0], **fields)


# a System changed by hand: each was a TypeError, AttributeError, ZeroDivisionError or
# OverflowError inside simulate or write_ssp, or (a negative delay, two masters) ran
MUTATIONS = {
    "no components": (lambda s: setattr(s, "components", None), "components must be a list of Component, not None"),
    "a str among the connections": (lambda s: s.connections.append("x"), "connections must be a list of Connection"),
    "parameters of None": (lambda s: setattr(s.components[0], "parameters", None),
                           "the parameters of component 'master' must be a dict"),
    "a String for a Real": (lambda s: s.components[0].parameters.update(kc_t="soft"),
                            "master.kc_t must be a number a double holds (a Real parameter), not 'soft'"),
    "a Real past a double": (lambda s: s.components[0].parameters.update(kc_t=10**400), "master.kc_t must be a number"),
    "a step multiple of 0": (lambda s: setattr(s.components[2], "step_multiple", 0),
                             "the step_multiple of component 'slave' must be a whole number ≥ 1, not 0"),
    "a delay of None": (lambda s: _replace_connection(s, delay=None),
                        "the delay of master.s_out_x -> channel.s_in_master_x must be a finite number ≥ 0 [s], not None"),
    "a negative delay": (lambda s: _replace_connection(s, delay=-1.0), "must be a finite number ≥ 0 [s], not -1.0"),
    "a start of NaN": (lambda s: setattr(s, "start_time", float("nan")), "start_time must be a finite number of seconds"),
    "an output of a str": (lambda s: s.outputs.update(q="master.x"), "outputs must be a dict of column (str) to"),
    "two masters": (lambda s: s.components.append(s.components[0]), "that no other component has, not 'master'"),
}


@pytest.mark.parametrize("write", [False, True], ids=["simulate", "write_ssp"])
@pytest.mark.parametrize("mutation", list(MUTATIONS))
def test_a_system_changed_by_hand_is_refused_naming_the_part(fmus, tmp_path, mutation, write):
    change, words = MUTATIONS[mutation]
    system = sysdesc.teleop_system("free_space", fmus)
    change(system)
    error = sysdesc.SSPError if write else sysdesc.InputError
    with pytest.raises(error) as e:
        sysdesc.write_ssp(system, tmp_path / "a.ssp") if write else sysdesc.simulate(system, stop_time=0.01)
    assert words in str(e.value) and "\n" not in str(e.value), str(e.value)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("field,value,words", [
    ("loss", "x", "loss = 'x' is not one of none, bernoulli, gilbert_elliott"),      # "tuple.index(x): x not in tuple"
    ("in_order", 3, "in_order = 3 is not one of True, False"),
    ("receiver", None, "receiver = None is not one of newest, playout"),
])
def test_a_network_changed_after_it_was_made_is_checked_again(field, value, words):
    """A NetworkConfig is not frozen: a field set after its construction reached the
    parameters unchecked."""
    import channel
    network = channel.NetworkConfig()
    setattr(network, field, value)
    with pytest.raises(sysdesc.InputError) as e:
        sysdesc.run_python("obstacle", stop_time=0.01, network=network)
    assert words in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_compare_takes_one_columns_name_as_that_column(tmp_path):
    """A str was iterated: "column 'm' is not in both"."""
    sysdesc.run_python("bolt", stop_time=0.01, out=tmp_path / "r.csv")
    check = sysdesc.compare(tmp_path / "r.csv", tmp_path / "r.csv", columns="master.ee_x")
    assert [c.column for c in check.columns] == ["master.ee_x"] and check.passed


@pytest.mark.parametrize("start_values,step,words", [
    # 1e308 s in RK4 substeps of at most 1 ms: more than a double counts
    ({}, 1e308, "a step of 1e+308 s needs inf RK4 substeps"),
    # the wave impedance 1e-320 divides the first waves by a number that is zero in doubles
    ({"master.b": 1e-320}, 1e-3, "the master side's s_out_x at the start is nan"),
])
def test_write_ssp_refuses_an_archive_every_run_would_refuse(fmus, tmp_path, start_values, step, words):
    """The API wrote these archives, and `teleop run` refused each (the command line's
    `teleop ssp` checked them first); the run refuses the same system in the same words."""
    system = sysdesc.teleop_system("free_space", fmus, start_values=start_values)
    with pytest.raises(sysdesc.SSPError, match=rf"a\.ssp: not written: {re.escape(words)}"):
        sysdesc.write_ssp(system, tmp_path / "a.ssp", step=step)
    with pytest.raises(sysdesc.InputError, match=re.escape(words)):
        sysdesc.simulate(system, step, stop_time=0.01)
    assert list(tmp_path.iterdir()) == []
