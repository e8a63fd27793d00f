"""The orchestrator as a general co-simulation master (from an audit), on a probe FMU built
here whose outputs say what it saw: ``y`` is the time at the end of its last step and
``echo`` the input ``u`` it stepped with. So ``B.echo`` after B's step [t_j, t_j+1), wired
from A.y, is the time of the A point B saw, and the README's rules give it by hand:

- a component of step multiple m steps every m base steps and holds its outputs in
  between: B sees the latest of A's points t_0, t_m, t_2m, … that it may see;
- Jacobi: B's step from t_j sees what was read at t_j;
- Gauss–Seidel: a connection from an earlier to a later component has a latency of −1
  step, so B sees A's output at t_j+1 when A has a point there, never a later one; from a
  later to an earlier component, 0.
"""

import math

import numpy as np
import pytest

import sysdesc
from sysdesc import Component, Connection, System
from conftest import build_slave

PROBE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real

from fmus.pythonfmu07 import finalize_at_exit


class Probe(Fmi2Slave):
    """y: the time at the end of the last step (its start before any); echo: the input u it
    stepped with."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        finalize_at_exit(kwargs.get("resources"))
        self.u = self.y = self.echo = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("echo", causality=Fmi2Causality.output))

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.y = start_time

    def do_step(self, current_time, step_size):
        self.echo = self.u
        self.y = current_time + step_size
        return True
'''
H, STEPS = 1e-3, 12


@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    return build_slave(tmp_path_factory.mktemp("probe"), "Probe", PROBE)


def two(probe, order="AB", m_a=1, m_b=1, delay=0.0, bound=None):
    comps = {"A": Component("A", probe, {}, m_a), "B": Component("B", probe, dict(bound or {}), m_b)}
    return System([comps[c] for c in order], [Connection("A", "y", "B", "u", delay)],
                  {"A.y": ("A", "y"), "B.echo": ("B", "echo")}, 0.0, STEPS * H, "ab")


def seen(result, m_b=1):
    """Steps of A's point B saw at each of its steps j (B.echo after it, over h)."""
    echo = result["B.echo"]
    return [round(echo[j + m_b] / H) for j in range(0, STEPS, m_b)]


def by_hand(m_a, latency, m_b=1):
    """The latest point k·m_a of A that B's step j may see, as the README's rules give it:
    at or before t_j+1 with a latency of −1, at or before t_j with 0."""
    return [m_a * math.floor((j - latency) / m_a) for j in range(0, STEPS, m_b)]


@pytest.mark.parametrize("m_a", [1, 2, 3])
@pytest.mark.parametrize("algorithm,order,latency", [("jacobi", "AB", 0), ("jacobi", "BA", 0),
                                                     ("gauss-seidel", "AB", -1), ("gauss-seidel", "BA", 0)])
def test_a_slower_source_is_seen_at_its_own_points_only(probe, m_a, algorithm, order, latency):
    """Under Gauss–Seidel a slower A was read at once after its step of m·h, so a later B saw
    its output of t_k+m during the steps ending before it (from the future: lags of −2 and
    −3 steps at m = 2, 3), and an earlier B saw it a step early."""
    r = sysdesc.simulate(two(probe, order, m_a=m_a), H, algorithm=algorithm)
    assert seen(r) == by_hand(m_a, latency)
    # the recorded output holds between A's points, in both algorithms
    assert [round(v / H) for v in r["A.y"]] == [m_a * (k // m_a) for k in range(STEPS + 1)]


@pytest.mark.parametrize("algorithm,latency", [("jacobi", 0), ("gauss-seidel", -1)])
def test_a_transport_delay_of_whole_steps_adds_them(probe, algorithm, latency):
    """A delay of 3 steps: B sees A's point 3 steps earlier than without it, zeros before the
    first value arrives (the FIFO starts empty of values: 0)."""
    r = sysdesc.simulate(two(probe, delay=3 * H), H, algorithm=algorithm)
    want = [max(j - latency - 3, 0) for j in range(STEPS)]
    assert seen(r) == want
    link = r.meta["connections"][0]
    assert (link["delay_steps"], link["exchange_latency_steps"], link["total_steps"]) == (3, latency, 3 + latency)


def test_a_binding_of_a_connected_input_is_refused(probe):
    """B.u = 5 bound and fed by A.y: the connection set u before the first step, 5 never
    reached the FMU, and the sidecar listed it among the parameters."""
    with pytest.raises(sysdesc.SystemDescriptionError,
                       match=r"connection A\.y -> B\.u: B\.u is also bound, to 5\.0, which the connection would "
                             r"replace before the first step"):
        sysdesc.simulate(two(probe, bound={"u": 5.0}), H)


def test_a_system_without_components_is_refused_in_one_line():
    """It raised a bare IndexError inside the loop."""
    with pytest.raises(sysdesc.InputError, match=r"components must be a list of at least one Component, not \[\]"):
        sysdesc.simulate(System([], [], {}, 0.0, 0.01, "empty"), H)


def test_a_system_without_connections_is_written_and_read_back(probe, tmp_path):
    """write_ssp wrote an empty ssd:Connections, which SSP 1.0's schema refuses (one
    Connection at least), so it could not write what simulate runs."""
    system = System([Component("A", probe, {}, 1)], [], {"A.y": ("A", "y")}, 0.0, 5 * H, "one")
    archive = sysdesc.write_ssp(system, tmp_path / "one.ssp")
    with sysdesc.Package(archive) as pkg:
        r = sysdesc.simulate(pkg.system, H)
    assert np.array_equal(r["A.y"], np.arange(6) * H)


def test_a_recorded_connected_input_is_written_as_the_input_it_is(probe, tmp_path):
    """Recording B.u declared it twice, as an input and as an output, and the archive was
    refused on reading back: B.u is an input of its FMU."""
    system = two(probe)
    system.outputs["B.u"] = ("B", "u")
    archive = sysdesc.write_ssp(system, tmp_path / "ab.ssp")
    with sysdesc.Package(archive) as pkg:
        assert pkg.system.outputs["B.u"] == ("B", "u")
        r = sysdesc.simulate(pkg.system, H)
    # a row holds u as last set, the value B stepped with: its echo, in the same row
    assert np.array_equal(r["B.u"], r["B.echo"]) and r["B.u"][-1] == (STEPS - 1) * H


def test_no_one_end_to_end_delay_is_claimed_when_the_axes_are_delayed_unalike(fmus):
    """A 3 ms transport delay on master.s_out_x alone: the x wave takes 13 steps to the slave,
    y and θ 10. The sidecar kept the last connection of each pair and said 13 (or 10) for
    all three, and metrics took that T; there is no one delay each way."""
    import dataclasses
    system = sysdesc.teleop_system("obstacle", fmus, sysdesc.ChannelConfig(delay=0.01))
    system.connections = [dataclasses.replace(c, delay=0.003) if (c.start, c.start_var) == ("master", "s_out_x")
                          else c for c in system.connections]
    said = sysdesc.simulate(system, H, stop_time=0.02).meta["end_to_end_delay"]
    # what the rows' delay columns saw instead, the channel's own count (docs/model.md §11)
    assert "to_slave_steps" not in said and said["to_slave_seconds"]["max"] == pytest.approx(0.01, abs=1e-12)
    plain = sysdesc.teleop_system("obstacle", fmus, sysdesc.ChannelConfig(delay=0.01))
    assert sysdesc.simulate(plain, H, stop_time=0.02).meta["end_to_end_delay"]["to_slave_steps"] == 10


def test_the_end_to_end_delay_counts_the_channels_own_steps(fmus):
    """A channel of step multiple 2 rounds 0.0105 s in its own steps of 2 ms: 5.25 → 5, 10 base
    steps, as its own delay_to_slave column says (0.010 s); the sidecar said 11 (0.0105 in
    steps of 1 ms)."""
    system = sysdesc.teleop_system("obstacle", fmus, sysdesc.ChannelConfig(delay=0.0105))
    system.component("channel").step_multiple = 2
    r = sysdesc.simulate(system, H, stop_time=0.05)
    counted = round(r["channel.delay_to_slave"][-1] / H)
    assert counted == 10 and r.meta["end_to_end_delay"]["to_slave_steps"] == counted


def latency_seen(result, m_a, m_b, d):
    """The exchange latency that B's steps show on the probe: −1 at a step j when the A point
    B saw is t_j−d+1's, 0 when it is A's latest at or before t_j−d (a held output is no
    latency); None when B's steps differ."""
    found = set()
    for j, point in zip(range(0, STEPS, m_b), seen(result, m_b)):
        if j < d:
            continue                      # the FIFO's zeros, before A's first value arrives
        if point == j - d + 1:
            found.add(-1)
        else:
            assert point == m_a * ((j - d) // m_a), (j, point)
            found.add(0)
    return found.pop() if len(found) == 1 else None


@pytest.mark.parametrize("delay", [0, 1])
@pytest.mark.parametrize("m_a,m_b", [(a, b) for a in (2, 3) for b in (1, 2, 3)])
def test_the_exchange_latency_recorded_is_the_one_the_probe_saw(probe, m_a, m_b, delay):
    """A slower A before B under Gauss–Seidel (the only case with a latency other than 0):
    with both at m = 2, B saw A at t_j, not t_j+1, and the sidecar said −1 step; with A at 2
    and B at 1 some of B's steps see A's new point and others not, and no one latency holds
    (None); a delay of one step moves B's steps onto A's points (−1 at m = 2 for both)."""
    r = sysdesc.simulate(two(probe, "AB", m_a=m_a, m_b=m_b, delay=delay * H), H, algorithm="gauss-seidel")
    want = latency_seen(r, m_a, m_b, delay)
    link = r.meta["connections"][0]
    assert (link["exchange_latency_steps"], link["total_steps"]) == (want, None if want is None else delay + want)


def test_the_end_to_end_delay_of_equal_runs_is_equal(fmus):
    """Master, channel and slave all at m = 2: Gauss–Seidel's run is Jacobi's bit for bit (no
    component sees another's point before its own next step), so the same delay went to the
    slave; the sidecar said 0.010 s under Jacobi and 0.008 s under Gauss–Seidel."""
    runs = {}
    for algorithm in ("jacobi", "gauss-seidel"):
        system = sysdesc.teleop_system("obstacle", fmus, sysdesc.ChannelConfig(delay=0.01))
        for name in ("master", "channel", "slave"):
            system.component(name).step_multiple = 2
        runs[algorithm] = sysdesc.simulate(system, H, stop_time=0.5, algorithm=algorithm)
    jacobi, gauss_seidel = runs["jacobi"], runs["gauss-seidel"]
    assert all(np.array_equal(jacobi[c], gauss_seidel[c]) for c in jacobi.names)
    assert gauss_seidel.meta["end_to_end_delay"] == jacobi.meta["end_to_end_delay"]
    assert jacobi.meta["end_to_end_delay"]["to_slave_seconds"] == pytest.approx(0.01, abs=1e-12)
