"""The run scaffold both engines share: the same record of what ran, the same checks, and
an orchestrator whose log capture belongs to each call."""

import threading

import numpy as np
import pytest

import sysdesc
from sysdesc.run.scaffold import RunScaffold, number_of_steps


def test_both_engines_write_the_same_record(fmus):
    py = sysdesc.run_python("bolt", stop_time=0.05)
    fmu = sysdesc.simulate(sysdesc.teleop_system("bolt", fmus), stop_time=0.05, meta={"scenario": "bolt"})
    assert set(py.meta) == set(fmu.meta)
    for key in ("steps", "step", "stop_time", "rows", "algorithm", "connections", "end_to_end_delay",
                "channel", "step_multiples"):
        assert py.meta[key] == fmu.meta[key], key
    # the parameters both record are those of one system description
    assert py.meta["parameters"] == fmu.meta["parameters"]
    assert py.meta["engine"] == "python" and fmu.meta["engine"] == "fmu"
    assert set(fmu.meta["fmus"]) == {"MasterSide.fmu", "SlaveSide.fmu", "Channel.fmu"}
    np.testing.assert_array_equal(py.data, fmu.data)


@pytest.mark.parametrize("span,h,steps", [(6.0, 1e-3, 6000), (0.3, 0.1, 3), (0.0, 1e-3, 0), (0.25, 0.1, 3)])
def test_steps_cover_the_span(span, h, steps):
    # the last point is the first t_k ≥ span: k = ⌈span/h⌉, with 0.3/0.1 = 2.9999999999999996 taken as 3
    assert number_of_steps(span, h) == steps


@pytest.mark.parametrize("kwargs,words", [
    (dict(step_size=0.0, stop_time=1.0), "step size"),
    (dict(step_size=float("nan"), stop_time=1.0), "step size"),
    (dict(step_size=1e-3, stop_time=-1.0), "stop time"),
    (dict(step_size=1e-3, start_time=2.0, stop_time=1.0), "before the start"),
    (dict(step_size=1e-3, stop_time=1.0, output_interval=0.0), "output interval"),
])
def test_scaffold_refuses_settings_that_make_no_run(kwargs, words):
    with pytest.raises(sysdesc.InputError, match=words):
        RunScaffold(("time",), **kwargs)


def test_logs_are_captured_per_call(fmus):
    """Two runs at once, one failing: each failure names its own component's message, and a
    run that succeeds sees none of the other's."""
    import os
    outcome, start = {}, os.getcwd()

    def failing():
        try:
            sysdesc.simulate(sysdesc.teleop_system("obstacle", fmus), stop_time=0.2,
                             start_values={"master.ipc_mass": 1e-9})
        except sysdesc.ComponentFailure as e:
            outcome["failing"] = e

    def good():
        outcome["good"] = sysdesc.simulate(sysdesc.teleop_system("free_space", fmus), stop_time=0.2)

    threads = [threading.Thread(target=failing), threading.Thread(target=good)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    e = outcome["failing"]
    assert e.component == "master" and e.call == "doStep" and "no longer finite" in e.reason
    import os
    assert os.getcwd() == start          # fmpy changes folders to load a library: not left elsewhere
    assert 0.0 <= e.time < 0.2 and isinstance(e, sysdesc.TeleopError)
    assert outcome["good"].meta["rows"] == 201


def test_component_failure_carries_what_fmpy_reports(fmus):
    with pytest.raises(sysdesc.ComponentFailure) as info:
        sysdesc.simulate(sysdesc.teleop_system("obstacle", fmus), stop_time=0.2,
                         start_values={"master.ipc_mass": 1e-9})
    e = info.value
    assert (e.component, e.call) == ("master", "doStep") and e.status in (2, 3)   # fmi2Discard or fmi2Error
    assert str(e).startswith(f"component 'master' failed in doStep at t = {e.time:.6g} s: ")


@pytest.mark.parametrize("name", ["obstacle", "handle"])
def test_gauss_seidel_in_process_is_the_fmus_gauss_seidel(fmus, name):
    fmu = sysdesc.simulate(sysdesc.teleop_system(name, fmus), stop_time=1.0, algorithm="gauss-seidel")
    py = sysdesc.run_python(name, stop_time=1.0, algorithm="gauss-seidel")
    np.testing.assert_array_equal(py.data, fmu.data)
    # and it is not the Jacobi run: the forward path is two steps shorter
    assert not np.array_equal(py.data, sysdesc.run_python(name, stop_time=1.0).data)
    assert py.meta["connections"] == fmu.meta["connections"]


def test_output_interval_must_be_whole_steps():
    with pytest.raises(sysdesc.InputError, match="nearest that are: 0.001 s or 0.002 s"):
        sysdesc.run_python("bolt", stop_time=0.01, output_interval=0.0015)


def test_logs_survive_another_fmpy_user(fmus):
    """fmpy's simulate_fmu registers its own logger with the native proxy; a later run still
    hears why its component failed."""
    import fmpy
    fmpy.simulate_fmu(str(fmus["Channel"]), stop_time=0.01, step_size=1e-3)
    with pytest.raises(sysdesc.ComponentFailure, match="no longer finite"):
        sysdesc.simulate(sysdesc.teleop_system("obstacle", fmus), stop_time=0.2, start_values={"master.ipc_mass": 1e-9})


@pytest.mark.parametrize("name,words", [("time", "is the name of the time column"), ('a"b', "holds '\"'"),
                                        ("", "is empty")])
def test_a_system_built_in_python_gets_the_archives_rule_for_columns(fmus, name, words):
    """An archive's result columns were checked as it was read; one built with the API wrote
    a CSV with two 'time' columns, or a broken header."""
    system = sysdesc.teleop_system("free_space", fmus)
    system.outputs[name] = ("master", "ee_x")
    with pytest.raises(sysdesc.InputError, match=words):
        sysdesc.simulate(system, stop_time=0.01)
    with pytest.raises(sysdesc.InputError, match="'master.ee_x' appears twice"):
        RunScaffold(["time", "master.ee_x", "master.ee_x"], step_size=1e-3, stop_time=0.01)


def test_the_limit_on_steps_bounds_the_substeps_too(fmus):
    """10 steps of 1 ms with RK4 substeps of at most 10 µs are 10 × 100 = 1000 substeps a
    side: each step is allowed (10⁶ substeps), so max_internal_step = 1e-9 ran 10 steps in
    3 minutes and 6 s in hours. With the limit at 999 every engine refuses the run before it
    starts, with the same line; at 1000 each runs it."""
    start = {"master.max_internal_step": 1e-5}
    runs = {
        "python": lambda limit: sysdesc.run_python("free_space", stop_time=0.01, start_values=start,
                                                   max_steps=limit),
        "fmu": lambda limit: sysdesc.simulate(sysdesc.teleop_system("free_space", fmus), stop_time=0.01,
                                              start_values=start, max_steps=limit),
        "batch": lambda limit: sysdesc.run_batch("free_space", [start], stop_time=0.01, max_steps=limit)[0],
    }
    for name, run in runs.items():
        with pytest.raises(sysdesc.InputError) as e:
            run(999)
        assert str(e.value) == ("master: 10 steps of 100 RK4 substeps each: 1e+03 substeps, more than the limit of 999 "
                                "(raise max_internal_step; or the limit: max_steps in the API, --max-steps of "
                                "`teleop run`)"), name
        assert run(1000).meta["steps"] == 10, name


def test_rows_kept_in_memory_are_bounded_before_the_run():
    """2 GiB of rows at most without out=: free_space's 24 columns (time and docs/model.md
    §11's 23) of 8 bytes are 192 bytes a row, so 12 000 s at 1 ms (12 000 002 rows as the
    scaffold counts them, 2.15 GiB) is refused before its first step, and so are two batched
    cases of 6000 s (6 000 001 rows each, 2.15 GiB together) though each alone would fit."""
    with pytest.raises(sysdesc.InputError, match=r"^1\.2e\+07 rows of 24 columns would take 2\.1 GiB of memory"):
        sysdesc.run_python("free_space", stop_time=12000.0)
    with pytest.raises(sysdesc.InputError, match="^2 cases of 6000001 rows would not fit in memory"):
        sysdesc.run_batch("free_space", [{}, {}], stop_time=6000.0)
