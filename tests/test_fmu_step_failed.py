"""The FMUs after a doStep that failed (fmi2Discard, FMI 2.0's stepFailed), and the checks
of a restored state and of a stopTime far from t = 0."""

import json
import math

import pytest
from fmpy.fmi1 import FMICallException

from test_fmu_robustness import Instance, _refused


def outputs(inst):
    return [inst.vr[n] for n, v in inst.var.items() if v.causality == "output"]


def failing_step(inst, t, h=1e-3):
    with pytest.raises(FMICallException, match="status 2"):
        inst.fmu.doStep(t, h)
    assert "no longer finite" in inst.errors[-1]


def test_after_a_failed_step_the_outputs_are_those_of_the_last_successful_time(fmus):
    """A spring of 1e12 N/m with no damping runs away within a few steps. Read only after
    the step that failed, every output is the twin's at the last successful time: the
    physics had moved on to the non-finite state (q1 NaN, port_fx 1e31) while the output
    groups read before held t_k."""
    params = {"kc_t": 1e12, "bc_t": 0.0}
    failed, twin = Instance(fmus["MasterSide"]), Instance(fmus["MasterSide"])
    try:
        failed.init(**params)
        twin.init(**params)
        taken = 0
        while taken < 1000:
            try:
                failed.fmu.doStep(taken * 1e-3, 1e-3)
            except FMICallException:
                break
            taken += 1
        assert 0 < taken < 1000 and "no longer finite" in failed.errors[-1]
        for k in range(taken):
            twin.fmu.doStep(k * 1e-3, 1e-3)
        got, want = failed.fmu.getReal(outputs(failed)), twin.fmu.getReal(outputs(twin))
        assert all(math.isfinite(v) for v in want)
        assert got == want
    finally:
        failed.free()
        twin.free()


@pytest.mark.parametrize("features", [{}, {"wave_sampling": 1}], ids=["plain", "averaged-waves"])
def test_get_fmu_state_is_answered_in_step_failed_and_a_state_before_undoes_the_failure(fmus, features):
    """FMI 2.0 §4.2.4 allows fmi2GetFMUstate and fmi2SetFMUstate in stepFailed. getFMUstate
    there was answered with fmi2Fatal, after which setFMUstate was refused too. A state
    saved in stepFailed restores a failed instance; one saved before undoes either."""
    inst, twin = Instance(fmus["MasterSide"]), Instance(fmus["MasterSide"])
    vrs = outputs(inst)
    try:
        for i in (inst, twin):
            i.init(**features)
            i.fmu.doStep(0.0, 1e-3)
        good = inst.fmu.getFMUstate()
        inst.set("s_in_x", 1e200)                   # finite, yet the port force runs away
        failing_step(inst, 1e-3)
        failed = inst.fmu.getFMUstate()
        for restored in range(2):
            inst.fmu.setFMUstate(good)
            inst.set("s_in_x", 0.0)
            inst.fmu.doStep(1e-3, 1e-3)
            if restored == 0:
                twin.fmu.doStep(1e-3, 1e-3)
            assert inst.fmu.getReal(vrs) == twin.fmu.getReal(vrs)
            inst.fmu.setFMUstate(failed)
            _refused(inst.fmu.doStep, 2e-3, 1e-3)
            assert "failed before" in inst.errors[-1]
        inst.fmu.freeFMUstate(good)
        inst.fmu.freeFMUstate(failed)
    finally:
        inst.free()
        twin.free()


@pytest.mark.parametrize("fmu", ["MasterSide", "Channel"])
def test_no_step_ends_after_a_stop_time_far_from_zero(fmus, fmu):
    """FMI 2.0 §2.1.6 at a stopTime of 1e6 s: the grid's rounding there is about 1e-10 s
    (an ulp of 1e6 is 1.16e-10 s), so a step of 1 ms past it is past it; a tolerance of a
    billionth of the time (1 ms) took one whole step more."""
    h, stop = 1e-3, 1e6
    start = stop - 2 * h
    inst = Instance(fmus[fmu], start, stop)
    try:
        inst.init()
        inst.fmu.doStep(start, h)
        inst.fmu.doStep(start + h, h)
        _refused(inst.fmu.doStep, start + 2 * h, h)
        assert "ends after the stopTime" in inst.errors[-1]
    finally:
        inst.free()


def _altered(inst, state, change):
    saved = json.loads(bytes(inst.fmu.serializeFMUstate(state)))
    change(saved)
    return inst.fmu.deSerializeFMUstate(json.dumps(saved).encode())


@pytest.mark.parametrize("change, words", [
    (lambda s: s["__clock__"].__setitem__(2, -5), "clock"),
    (lambda s: s["__clock__"].__setitem__(0, "bogus"), "clock"),
    (lambda s: s["__clock__"].pop(), "clock"),
    (lambda s: s.__setitem__("__physics__", None), "clock"),
    (lambda s: s["__physics__"].pop("side"), "physics"),
    (lambda s: s.__setitem__("__failure__", 5), "failure"),
], ids=["negative-steps", "no-such-state", "short-clock", "no-physics", "physics-without-side", "failure"])
def test_a_state_altered_into_other_json_is_refused_at_set_fmu_state(fmus, change, words):
    """Bytes that are still a JSON object of a state, but one no FMU saved, were taken with
    fmi2OK and failed at the next doStep, one as an AttributeError inside the FMU."""
    inst = Instance(fmus["MasterSide"])
    try:
        inst.init()
        inst.fmu.doStep(0.0, 1e-3)
        state = inst.fmu.getFMUstate()
        bad = _altered(inst, state, change)
        _refused(inst.fmu.setFMUstate, bad)
        ours = [e for e in inst.errors if e.startswith("setFMUstate")]
        assert len(ours) == 1 and f"the state's {words}" in ours[0] and "\n" not in ours[0]
    finally:
        inst.free()
