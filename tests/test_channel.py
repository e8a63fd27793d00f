"""The wave delay line: exact shift for a constant delay, passivity for any delay."""

import math
import random

import numpy as np
import pytest

from channel import ChannelConfig, ConstantDelay, DelayLine, JitterDelay, ProfileDelay, WaveChannel, delay_steps

H = 1e-3


def signal(count, seed=0):
    rng = random.Random(seed)
    return [(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-5, 5)) for _ in range(count)]


@pytest.mark.parametrize("delay,steps", [(0.2, 200), (0.0, 1), (0.0004, 1), (0.0015, 2), (0.0024, 2),
                                         (0.0025, 3), (0.05, 50)])
def test_delay_rounds_to_nearest_whole_step(delay, steps):
    assert delay_steps(delay, H) == steps


def test_constant_delay_is_an_exact_shift_of_whole_steps():
    """What the far side holds from t_j is what was sent at t_{j−d}, d = T/h, zero before."""
    d = 7
    line = DelayLine(ConstantDelay(d * H), H)
    sent = signal(60)
    received = [line.out] + [line.advance(s) for s in sent]   # received[j]: held over step j
    for j, r in enumerate(received):
        assert r == (sent[j - d] if j >= d else (0.0, 0.0, 0.0))
    # energy in transit = the energy of the d samples in flight, h·½|s|² each
    in_flight = sum(0.5 * H * np.dot(s, s) for s in sent[-d:])
    assert line.energy == pytest.approx(in_flight, rel=1e-12)
    assert line.credit == 0.0


def profiles():
    rng = random.Random(5)
    yield "growing fast", ProfileDelay((0.0, 0.3, 0.6), (0.01, 0.25, 0.02))
    yield "faster than time", ProfileDelay((0.0, 0.1, 0.101, 0.5), (0.01, 0.01, 0.2, 0.2))
    yield "saw-tooth", ProfileDelay(tuple(0.05 * i for i in range(13)),
                                    tuple(rng.uniform(0.0, 0.15) for _ in range(13)))
    yield "jitter", JitterDelay(ConstantDelay(0.05), 0.02, seed=11)


@pytest.mark.parametrize("name,model", list(profiles()), ids=[p[0] for p in profiles()])
def test_energy_in_transit_never_negative_for_varying_delay(name, model):
    line = DelayLine(model, H)
    delivered = []
    for s in signal(700, seed=2):
        line.advance(s)
        assert line.energy >= -1e-12
        delivered.append(line.last_index)
    # the output never goes back to an older sample
    assert all(b >= a for a, b in zip(delivered, delivered[1:]))


def test_repeated_samples_are_attenuated_when_the_delay_grows():
    """A growing delay delivers a sample twice; handed out as it is, the line would give
    more energy than the samples it passed carried. The line scales the repeats instead."""
    model = ProfileDelay((0.0, 0.1), (0.001, 0.05))       # dT/dt ≈ 0.5
    line = DelayLine(model, H)
    sent = signal(100, seed=9)
    out, raw = [], []
    for s in sent:
        out.append(line.advance(s))
        raw.append(sent[line.last_index] if line.last_index >= 0 else (0.0, 0.0, 0.0))
    e = lambda s: 0.5 * H * float(np.dot(s, s))
    passed = sum(e(s) for s in sent[:line.last_index + 1])
    assert sum(e(s) for s in raw) > 1.2 * passed              # the naive line is not passive
    assert sum(e(s) for s in out) <= passed * (1 + 1e-12)     # this one is
    assert any(0.0 < e(o) < e(r) for o, r in zip(out, raw))   # by scaling repeats down


def test_jitter_is_reproducible_from_its_seed():
    def run(seed):
        line = DelayLine(JitterDelay(ConstantDelay(0.02), 0.005, seed=seed), H)
        return [line.advance(s) for s in signal(300)]
    assert run(4) == run(4)
    assert run(4) != run(5)


def test_profile_interpolates_and_holds():
    p = ProfileDelay((1.0, 2.0), (0.1, 0.3))
    assert p(0.0) == 0.1 and p(1.5) == pytest.approx(0.2) and p(9.0) == 0.3
    assert p.max_rate() == pytest.approx(0.2)
    with pytest.raises(ValueError, match="times of a delay profile must increase strictly"):
        ProfileDelay((0.0, 0.0), (0.1, 0.2))
    with pytest.raises(ValueError, match="delays of a delay profile must be non-negative"):
        ProfileDelay((0.0, 1.0), (0.1, -0.2))
    with pytest.raises(ValueError, match="delay must be finite and non-negative, not nan"):
        ConstantDelay(float("nan"))


@pytest.mark.parametrize("model", [ConstantDelay(0.01), JitterDelay(ConstantDelay(0.02), 0.01, seed=1)])
def test_state_round_trip(model):
    ch = WaveChannel(DelayLine(model, H), DelayLine(ConstantDelay(0.03), H))
    sig = signal(120)
    for s in sig[:50]:
        ch.step(s, s[::-1])
    saved = ch.get_state()
    first = [ch.step(s, s[::-1]) for s in sig[50:]]
    ch.set_state(saved)
    again = [ch.step(s, s[::-1]) for s in sig[50:]]
    assert first == again


class RulesDelay(ConstantDelay):
    """A constant delay the line does not recognise as one: it always takes the full rules."""


@pytest.mark.parametrize("delay", [0.0, 0.001, 0.0105, 0.2])
def test_a_caught_up_constant_line_is_the_full_rules_bit_for_bit(delay, monkeypatch):
    """The shift a caught-up constant-delay line takes equals its rules (due index, r̂,
    credit, paid delivery), output, state and energies, to the bit, also after a NaN or an
    infinite sample and after its delay is changed in place."""
    import channel.line
    ruled = []
    due_index = channel.line.due_index
    monkeypatch.setattr(channel.line, "due_index", lambda *a: ruled.append(1) or due_index(*a))
    rng = random.Random(3)
    fast, full = DelayLine(ConstantDelay(delay)), DelayLine(RulesDelay(delay))
    for k in range(600):
        s = tuple(rng.uniform(-3.0, 3.0) for _ in range(3))
        if k in (250, 251):
            s = (math.nan, 0.0, 1.0) if k == 250 else (math.inf, -1.0, 0.0)
        if k == 400:
            fast.delay_model.delay = full.delay_model.delay = delay + 0.004
        before = len(ruled)
        a = fast.advance(s)
        if k == 300:
            assert len(ruled) == before        # the shift was taken
        b = full.advance(s)
        assert np.array_equal(a, b, equal_nan=True), k
        sa, sb = fast.get_state(), full.get_state()
        assert repr(sa) == repr(sb), k


def _bound_held(monkeypatch, most: int, modules=None):
    """Lower MAX_HELD to ``most`` in the channel's modules (and an FMU's bundled copies)."""
    import sys
    for name in modules or ("channel.line", "channel.network"):
        monkeypatch.setattr(sys.modules[name], "MAX_HELD", most)


@pytest.mark.parametrize("network", [False, True])
def test_a_line_holding_more_samples_than_it_may_stops_the_run_saying_why(monkeypatch, tmp_path, network):
    """A constant delay of d steps holds d samples on their way; one as long as the run held
    every step's sample, about 300 B each, until the machine ran out of memory (a delay of
    1e9 s over 10⁸ steps). Past MAX_HELD the run stops, naming it, and writes nothing."""
    import sysdesc
    from channel import NetworkConfig
    _bound_held(monkeypatch, 500)

    def run(delay, out=None):
        if network:
            return sysdesc.run_python("free_space", stop_time=1.0, out=out,
                                      network=NetworkConfig(delay=delay, loss="bernoulli", loss_probability=0.1))
        return sysdesc.run_python("free_space", stop_time=1.0, out=out, channel=ChannelConfig(delay=delay))
    assert run(0.45).meta["steps"] == 1000        # 450 held at most, under the bound
    for delay in (0.6, 1e9):
        with pytest.raises(sysdesc.RunFailure, match="more than 500 samples on their way on one line"):
            run(delay, out=tmp_path / "r.csv")
    assert list(tmp_path.iterdir()) == []


def test_a_playout_wait_is_held_too(monkeypatch):
    from channel import NetworkConfig
    _bound_held(monkeypatch, 500)
    line = NetworkConfig(delay=0.01, receiver="playout", playout_delay=1e9).line(1e-3)
    with pytest.raises(ValueError, match="more than 500 samples"):
        for _ in range(1000):
            line.advance((1.0, 0.0, 0.0))
    assert len(line.buffer) + len(line.in_flight) == 501


def test_the_channel_fmu_stops_as_the_in_process_engine_does(fmus, monkeypatch):
    """The FMU runs its own copy of the channel: it stops with the same reason."""
    import sys

    import sysdesc
    sysdesc.simulate(sysdesc.teleop_system("free_space", fmus), stop_time=0.002)     # loads the copy
    copies = [m for m in sys.modules if m.endswith((".channel.line", ".channel.network")) and not m.startswith("channel")]
    assert copies
    _bound_held(monkeypatch, 500, copies)
    with pytest.raises(sysdesc.RunFailure, match="more than 500 samples on their way on one line"):
        sysdesc.simulate(sysdesc.teleop_system("free_space", fmus, ChannelConfig(delay=1e9)), stop_time=1.0)


@pytest.mark.parametrize("kwargs, words", [
    ({"delay": True}, "channel delay must be a non-negative number of seconds, not True"),
    ({"jitter": False}, "channel jitter must be a non-negative number of seconds, not False"),
    ({"seed": 1.5}, "channel seed = 1.5 is outside its range: a whole number from 0 to 2147483647"),
    ({"seed": "x"}, "channel seed = 'x' is outside its range: a whole number from 0 to 2147483647"),
    # the FMU's Integer range: the in-process engine ran these, the FMU engine refused them
    ({"seed": -1}, "channel seed = -1 is outside its range: a whole number from 0 to 2147483647"),
    ({"seed": 2**31}, "channel seed = 2147483648 is outside its range: a whole number from 0 to 2147483647"),
    ({"profile": 3}, "channel profile must be (time, delay) pairs [s], not 3"),
    ({"profile": [(0.0,)]}, "channel profile must be (time, delay) pairs [s], not [(0.0,)]"),
])
def test_channel_config_refuses_what_is_no_delay_or_seed(kwargs, words):
    """True ran as a delay of 1 s, and a seed of 1.5 as 1, recorded as 1; NetworkConfig
    refused both already. A profile of no pairs raised TypeError or 'not enough values to
    unpack'."""
    import re
    with pytest.raises(ValueError, match=f"^{re.escape(words)}$"):
        ChannelConfig(**kwargs)


def test_a_seed_is_what_the_fmu_takes_on_every_engine(fmus):
    """The FMU declares its seed 0 … 2³¹ − 1 (an FMI Integer); the configs take the same,
    numpy's integers too, and refuse the rest as the FMU does."""
    import numpy as np
    from fmpy import read_model_description
    from channel.network import NetworkConfig
    seed = next(v for v in read_model_description(fmus["Channel"]).modelVariables if v.name == "seed")
    assert (int(seed.min), int(seed.max)) == (0, 2**31 - 1)
    assert ChannelConfig(seed=np.int64(2**31 - 1)).seed == 2**31 - 1 and NetworkConfig(seed=np.int32(0)).seed == 0
    for bad in (-1, 2**31):
        with pytest.raises(ValueError, match="outside its range"):
            NetworkConfig(seed=bad)
