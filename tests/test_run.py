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
