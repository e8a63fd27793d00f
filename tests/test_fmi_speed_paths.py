"""The fast paths of the FMI layer against the general ones, bit for bit: getReal and setReal
plans (fmus/support.py) against PythonFMU's own getter and setter of each variable, a step
size checked once against checking it at every step, and the orchestrator's rows built
from runs of slots against reading slot by slot. The slave classes are driven in Python
here, without the binary, so that both paths run on the same object."""

import ctypes
import math
import random

import pytest

import channel
import master_slave
from fmus import support
from sysdesc.run.orchestrator import _row_runs


class Master(support.SideComponent):
    ROLE = "master"

    def __init__(self, **kwargs):
        super().__init__(master_slave, **kwargs)


class Channel(support.ChannelComponent):
    def __init__(self, **kwargs):
        super().__init__(channel, **kwargs)


def started(cls, name="a"):
    slave = cls(instance_name=name, resources=None)
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    return slave


def refs(slave, causality):
    return [vr for vr, v in slave.vars.items() if v.causality.name == causality and v.__class__.__name__ == "Real"]


def drive(slave, steps, seed=1, h=1e-3):
    """Set random inputs and step, ``steps`` times."""
    rng = random.Random(seed)
    inputs = refs(slave, "input")
    for _ in range(steps):
        slave.set_real(inputs, [rng.uniform(-0.5, 0.5) for _ in inputs])
        assert slave.do_step(slave._k * h, h)


def bits(values):
    return [float(v).hex() for v in values]


@pytest.mark.parametrize("cls", [Master, Channel])
def test_get_plans_return_what_each_getter_returns(cls):
    slave = started(cls)
    outputs = refs(slave, "output")
    rng = random.Random(7)
    lists = [outputs, outputs[:3], outputs[::-1], outputs[1:2], [], outputs[:4] * 2,
             rng.sample(outputs, len(outputs)), [outputs[-1], outputs[0], outputs[-2], outputs[1]]]
    for step in range(4):
        drive(slave, 3, seed=step)
        for vrs in lists:
            for _ in range(2):                  # the first read makes the plan, the second uses it
                got = slave.get_real(vrs)
                assert isinstance(got, list)
                assert bits(got) == bits([float(slave.vars[vr].getter()) for vr in vrs])
    assert len(slave._get_plans) == len({tuple(v) for v in lists})


def test_a_list_with_other_than_outputs_is_read_the_long_way_and_not_planned():
    slave = started(Master)
    drive(slave, 2)
    vrs = refs(slave, "output")[:2] + refs(slave, "input")[:1] + refs(slave, "parameter")[:2]
    plans = dict(slave._get_plans)
    assert bits(slave.get_real(vrs)) == bits([float(slave.vars[vr].getter()) for vr in vrs])
    assert slave._get_plans == plans


@pytest.mark.parametrize("cls", [Master, Channel])
def test_set_plans_set_what_the_setters_set(cls):
    planned, by_setter = started(cls, "p"), started(cls, "s")
    inputs = refs(planned, "input")
    rng = random.Random(3)
    for _ in range(20):
        values = [rng.uniform(-1, 1) for _ in inputs]
        planned.set_real(inputs, values)
        for vr, value in zip(inputs, values):
            by_setter.vars[vr].setter(value)
        for slave in (planned, by_setter):
            assert slave.do_step(slave._k * 1e-3, 1e-3)
    assert tuple(inputs) in planned._set_plans
    outputs = refs(planned, "output")
    assert bits(planned.get_real(outputs)) == bits(by_setter.get_real(outputs))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_input_is_refused_with_a_plan_as_without(bad):
    messages = []
    for planned in (False, True):
        slave = started(Master, f"n{planned}")
        inputs = refs(slave, "input")[:3]
        if planned:
            slave.set_real(inputs, [0.1, 0.2, 0.3])
            assert tuple(inputs) in slave._set_plans
        with pytest.raises(support.CallRefused):
            slave.set_real(inputs, [0.1, bad, 0.3])
        messages.append(slave.log_queue[-1].msg)
    assert messages[0] == messages[1]
    assert "is not finite" in messages[0]


def test_values_whose_sum_overflows_are_each_checked_and_accepted():
    slave = started(Master)
    inputs = refs(slave, "input")[:3]
    slave.set_real(inputs, [0.0, 0.0, 0.0])
    slave.set_real(inputs, [1e308, 1e308, -1e308])              # the sum is infinite, no value is
    assert [getattr(slave, slave.vars[vr].name) for vr in inputs] == [1e308, 1e308, -1e308]
    with pytest.raises(support.CallRefused):
        slave.set_real(inputs, [math.inf, -math.inf, 0.0])      # the sum is a NaN


def test_a_step_size_checked_once_steps_as_one_checked_every_step():
    once, every = started(Master, "o"), started(Master, "e")
    h = 1e-3
    for k in range(50):
        every._checked_step = None              # the full checks at every step
        for slave in (once, every):
            assert slave.do_step(k * h * (1 + 1e-12), h)
    outputs = refs(once, "output")
    assert bits(once.get_real(outputs)) == bits(every.get_real(outputs))
    assert once._checked_step == h


@pytest.mark.parametrize("t, h, says", [(0.5, 1e-3, "is not this instance's time"),
                                        (math.nan, 1e-3, "is not this instance's time"),
                                        (math.inf, 1e-3, "is not this instance's time"),
                                        (None, 2e-3, "differs from the first"),
                                        (None, -1e-3, "must be positive")])
def test_a_checked_step_size_still_refuses_a_wrong_time_or_step(t, h, says):
    slave = started(Master)
    for k in range(3):
        assert slave.do_step(k * 1e-3, 1e-3)
    assert not slave.do_step(3e-3 if t is None else t, h)
    assert says in slave.log_queue[-1].msg


def test_a_restored_state_has_its_step_size_checked_again():
    one, two = started(Master, "one"), started(Master, "two")
    assert one.do_step(0.0, 1e-3)
    assert two.do_step(0.0, 2e-3) and two.do_step(2e-3, 2e-3)
    two._set_fmu_state(one._get_fmu_state())        # h is 1 ms again, one step taken
    assert not two.do_step(1e-3, 2e-3)
    assert "differs from the first" in two.log_queue[-1].msg


def test_rows_from_runs_of_slots_are_the_slots_read_one_by_one():
    class Inst:
        def __init__(self, n):
            self.values = (ctypes.c_double * n)(*[random.random() for _ in range(n)])
    a, b, c = Inst(13), Inst(9), Inst(4)
    columns = ([(a, s) for s in range(3, 13)] + [(b, 6), (b, 7), (a, 0), (c, 3), (c, 1), (c, 2), (b, 8)]
               + [(a, 5), (a, 5)])
    row = []
    for values, start, stop in _row_runs(columns):
        row += values[start:stop]
    assert row == [inst.values[slot] for inst, slot in columns]
    assert len(_row_runs(columns)) == 8


def test_an_importer_reading_ever_other_lists_keeps_a_bounded_number_of_plans():
    slave = started(Master)
    outputs = refs(slave, "output")
    for i in range(3 * support.MAX_PLANS):
        vrs = [outputs[i % len(outputs)], outputs[(7 * i + 1) % len(outputs)], outputs[i // len(outputs)]]
        assert bits(slave.get_real(vrs)) == bits([float(slave.vars[vr].getter()) for vr in vrs])
    assert len(slave._get_plans) == support.MAX_PLANS


def started_at(cls, t0, name="a"):
    slave = cls(instance_name=name, resources=None)
    slave.setup_experiment(t0)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    return slave


def test_an_importer_that_adds_up_its_steps_is_followed():
    """FMI 2.0 §4.2.2: the master's time is tc + h, summed. From t0 = 1000 s at h = 1 ms the
    sum is 1e-9 s off t0 + k·h after 44 159 steps (worked out here, not taken from the FMU);
    the instance steps on as one given t0 + k·h, bit for bit (its physics runs on t0 + k·h)."""
    h, t0, steps = 1e-3, 1000.0, 45_000
    summed, exact = started_at(Master, t0, "s"), started_at(Master, t0, "e")
    t, drift = t0, 0.0
    for k in range(steps):
        assert summed.do_step(t, h), summed.log_queue[-1].msg
        assert exact.do_step(t0 + k * h, h)
        t += h
        drift = max(drift, abs(t - (t0 + (k + 1) * h)))
    assert drift > 1e-6 * h                       # the premise: beyond the old millionth of h
    outputs = refs(summed, "output")
    assert bits(summed.get_real(outputs)) == bits(exact.get_real(outputs))


def test_a_step_repeated_or_skipped_is_refused_at_any_start_time():
    """At t0 = 1e9 s a twelfth-digit tolerance was a whole step: a repeated step passed."""
    h, t0 = 1e-3, 1e9
    for wrong in (t0 + h, t0 + 3 * h):            # the instance is at t0 + 2h
        slave = started_at(Master, t0)
        assert slave.do_step(t0, h) and slave.do_step(t0 + h, h)
        assert not slave.do_step(wrong, h)
        assert "is not this instance's time" in slave.log_queue[-1].msg


def test_the_remnant_a_summing_importer_sends_last_is_taken_as_done():
    """OMSimulator, summing 1 ms 1700 times, lands 7.6e-14 s short of 1.7 s and steps that
    remnant: nothing happens in it, and the step after it is the next whole one."""
    h = 1e-3
    slave, exact = started(Master, "r"), started(Master, "x")
    t = 0.0
    for k in range(1700):
        assert slave.do_step(t, h) and exact.do_step(k * h, h)
        t += h
    remnant = 1.7 - t
    assert 0.0 < remnant < 1e-12
    assert slave.do_step(t, remnant), slave.log_queue[-1].msg
    outputs = refs(slave, "output")
    assert bits(slave.get_real(outputs)) == bits(exact.get_real(outputs))
    assert slave.do_step(1.7, h) and exact.do_step(1.7, h)
    assert bits(slave.get_real(outputs)) == bits(exact.get_real(outputs))
    assert not slave.do_step(1.7 + h + 0.4 * h, 0.2 * h)          # a short step is no remnant
    assert "differs from the first" in slave.log_queue[-1].msg


@pytest.mark.parametrize("cls", [Master, Channel])
def test_no_input_is_set_after_terminate(cls):
    """FMI 2.0 §4.2.4: fmi2SetReal is not allowed once terminated, not even for a list of
    inputs set at every step before (the fast path)."""
    for first in (True, False):                  # the list set before, and one never set
        slave = started(cls)
        inputs = refs(slave, "input")
        for k in range(3):
            slave.set_real(inputs, [0.1] * len(inputs))
            assert slave.do_step(k * 1e-3, 1e-3)
        slave.terminate()
        vrs = inputs if first else inputs[:1]
        with pytest.raises(support.CallRefused, match="^setReal: input .* set after terminate$"):
            slave.set_real(vrs, [0.2] * len(vrs))


def test_waves_too_large_for_the_energy_fail_the_channel_not_its_outputs():
    """Waves of 1e155 √W are finite, but h·½|s|² overflows: the energy in transit would be
    infinite and the passive scaling 0/0 (NaN outputs with fmi2OK). Refused instead, as a
    side refuses a state that is no longer finite; 1e100 √W (energies near 1e197 J) runs."""
    for s, fails in ((1e100, False), (1e155, True)):
        slave = started(Channel)
        inputs = refs(slave, "input")
        waves = [vr for vr in inputs if slave.vars[vr].name.startswith("s_in_")]
        slave.set_real(waves, [s] * len(waves))
        ok = [slave.do_step(k * 1e-3, 1e-3) for k in range(5)]
        outputs = slave.get_real(refs(slave, "output"))
        if fails:
            assert False in ok and "no longer finite" in slave.log_queue[-1].msg
        else:
            assert all(ok) and all(math.isfinite(v) for v in outputs)


def test_a_saved_state_undoes_a_step_that_failed():
    """FMI 2.0 §4.2.4 allows fmi2SetFMUstate in stepFailed: rolling back a discarded step is
    what canGetAndSetFMUstate is for. After it, the instance steps as one that never failed."""
    rolled, clean = started(Master, "r"), started(Master, "c")
    for slave in (rolled, clean):
        assert slave.do_step(0.0, 1e-3)
    saved = rolled._get_fmu_state()
    assert not rolled.do_step(1e-3, 2e-3)                       # fmi2Discard: another step size
    rolled._set_fmu_state(saved)
    for k in range(1, 4):
        assert rolled.do_step(k * 1e-3, 1e-3) and clean.do_step(k * 1e-3, 1e-3)
    outputs = refs(rolled, "output")
    assert bits(rolled.get_real(outputs)) == bits(clean.get_real(outputs))


def test_no_state_undoes_a_refusal_that_was_fatal():
    slave = started(Master)
    saved = slave._get_fmu_state()
    inputs = refs(slave, "input")
    with pytest.raises(support.CallRefused, match="not finite"):
        slave.set_real(inputs[:1], [math.nan])                 # answered fmi2Fatal
    with pytest.raises(support.CallRefused, match="failed before"):
        slave._set_fmu_state(saved)


def test_a_state_of_another_fmu_is_refused_before_any_of_it_is_applied():
    master, line = started(Master), started(Channel)
    before = dict(vars(line))
    with pytest.raises(support.CallRefused, match="^setFMUstate: the state is one of MasterSide .* not of this Channel"):
        line._set_fmu_state(master._get_fmu_state())
    after = vars(line)
    assert set(after) == set(before) and after["_k"] == before["_k"] and after["line"] is before["line"]
