"""The scattering port, eq. (3), (4), (11), (12), and the springs and dampers, eq. (7), (8)."""

import math
import random

import numpy as np
import pytest

from master_slave import IPCParameters, Side
from master_slave.scattering import MASTER, SLAVE, solve_port, wave_power
from master_slave.spatial import damper_power, damper_wrench, spring_potential, spring_wrench

B = 10.0


def cases(count=20, seed=3):
    rng = random.Random(seed)
    for _ in range(count):
        yield ([rng.uniform(-20, 20) for _ in range(3)], [rng.uniform(-2, 2) for _ in range(3)],
               [rng.uniform(-3, 3) for _ in range(3)])


@pytest.mark.parametrize("sign", [MASTER, SLAVE], ids=["master", "slave"])
@pytest.mark.parametrize("bv", [(10.0, 10.0, 10.0), (3.0, 3.0, 25.0)], ids=["matched", "mismatched"])
def test_port_solves_eq_11_12_and_power_is_eq_4(sign, bv):
    g = math.sqrt(2.0 / B)
    for fk, vm, s_in in cases():
        f, v, s_out = solve_port(fk, vm, s_in, bv, B, sign)
        for i in range(3):
            # the k_v ∥ b_v element: f = F_kv + B_v (v_M − v_n)
            assert f[i] == pytest.approx(fk[i] + bv[i] * (vm[i] - v[i]), abs=1e-12)
            # eq. (11) (master) or (12) (slave), as printed
            assert s_out[i] == pytest.approx(sign * g * f[i] - s_in[i], abs=1e-12)
            assert v[i] == pytest.approx(f[i] / B - sign * g * s_in[i], abs=1e-12)
        # eq. (4): the power into the line is the difference of the wave powers
        assert np.dot(f, v) == pytest.approx(0.5 * np.dot(s_out, s_out) - 0.5 * np.dot(s_in, s_in), abs=1e-10)
        assert wave_power(s_out, s_in) == pytest.approx(np.dot(f, v), abs=1e-10)


def test_master_waves_are_eq_3():
    """At the master, eq. (11) is eq. (3) solved for the outputs: s± = (f ± b v)/√(2b)."""
    for fk, vm, s_in in cases():
        f, v, s_out = solve_port(fk, vm, s_in, (10.0, 10.0, 10.0), B, MASTER)
        r = math.sqrt(2 * B)
        np.testing.assert_allclose(s_out, (np.array(f) + B * np.array(v)) / r, atol=1e-12)
        np.testing.assert_allclose(s_in, (np.array(f) - B * np.array(v)) / r, atol=1e-12)


@pytest.mark.parametrize("sign", [MASTER, SLAVE])
def test_matched_wave_sent_does_not_depend_on_wave_received(sign):
    fk, vm = (12.0, -3.0, 4.0), (0.4, -0.1, 0.7)
    outs = [solve_port(fk, vm, s, (B, B, B), B, sign)[2] for s in ([0, 0, 0], [5, -2, 1], [-7, 3, 9])]
    for o in outs[1:]:
        np.testing.assert_allclose(o, outs[0], atol=1e-12)
    # the closed form of docs/model.md §4: s⁺ = ±(F_kv + B v_M)/√(2b)
    np.testing.assert_allclose(outs[0], sign * (np.array(fk) + B * np.array(vm)) / math.sqrt(2 * B), atol=1e-12)
    mismatched = [solve_port(fk, vm, s, (4.0, 4.0, 4.0), B, sign)[2] for s in ([0, 0, 0], [5, -2, 1])]
    assert np.max(np.abs(np.subtract(mismatched[0], mismatched[1]))) > 0.1


def random_side_states(side, count=20, seed=7):
    """Random states of a side (M_c and the node off the end effector, moving) and waves."""
    rng = random.Random(seed)
    for _ in range(count):
        y = list(side.y)
        y[:6] = [rng.uniform(-math.pi, math.pi) for _ in range(3)] + [rng.uniform(-3, 3) for _ in range(3)]
        y[6:15] = ([rng.uniform(-2, 2) for _ in range(3)] + [rng.uniform(-2, 2) for _ in range(3)]
                   + [rng.uniform(-2, 2) for _ in range(3)])
        yield y, tuple(rng.uniform(-3, 3) for _ in range(3))


@pytest.mark.parametrize("role", ["master", "slave"])
@pytest.mark.parametrize("ipc,b", [(IPCParameters(), B), (IPCParameters(bv_t=3.0, bv_o=25.0, kv_o=40.0), 6.0)],
                         ids=["matched", "mismatched"])
def test_side_port_solves_eq_11_12_and_power_is_eq_4(role, ipc, b):
    """The port solution a Side runs: f = F_kv + B_v (v_M − v_n) with F_kv the k_v spring of
    eq. (7) on the node, eq. (11)/(12) as printed, and eq. (4) for the power into the line."""
    side = Side(role, q0=(0.3, 1.2, -0.4), ipc=ipc, b=b)
    sign, g = (MASTER if role == "master" else SLAVE), math.sqrt(2.0 / b)
    bv = (ipc.bv_t, ipc.bv_t, ipc.bv_o)
    for y, s_in in random_side_states(side):
        side.y, side.s_in = y, s_in
        (f, v), s_out = side.port(), side.wave_out()
        fk = spring_wrench(side.mass_pose, side.node_pose, ipc.kv_t, ipc.kv_o)
        vm = side.mass_twist
        for i in range(3):
            assert f[i] == pytest.approx(fk[i] + bv[i] * (vm[i] - v[i]), abs=1e-12)
            assert s_out[i] == pytest.approx(sign * g * f[i] - s_in[i], abs=1e-12)
            assert v[i] == pytest.approx(f[i] / b - sign * g * s_in[i], abs=1e-12)
        assert np.dot(f, v) == pytest.approx(0.5 * np.dot(s_out, s_out) - 0.5 * np.dot(s_in, s_in), abs=1e-10)
        # the right-hand side integrates that v_n and that power f·v_n, not another copy
        rates = side.derivatives(0.0, y)
        assert rates[12:15] == list(v) and rates[16] == f[0] * v[0] + f[1] * v[1] + f[2] * v[2]
        # and the wave a step returns is wave_out() of the state it reaches
        assert side.step(s_in) == side.wave_out()


@pytest.mark.parametrize("role", ["master", "slave"])
def test_side_wave_out_feedthrough(role):
    """A side with b_v = b has no feed-through from s⁻ to s⁺; with b_v ≠ b it has."""
    for ipc, feeds in ((IPCParameters(), False), (IPCParameters(bv_t=4.0, bv_o=4.0), True)):
        side = Side(role, q0=(-2 * math.pi / 3, 2 * math.pi / 3, math.pi / 3), ipc=ipc)
        side.step((0.3, -0.2, 0.1))           # move it off rest so the waves are not zero
        before = side.wave_out()
        side.s_in = (4.0, -3.0, 2.0)
        after = side.wave_out()
        changed = max(abs(a - b) for a, b in zip(before, after))
        assert (changed > 1e-3) == feeds, (ipc, changed)


def test_side_state_layout():
    """q, q̇ (3 each), p_M, v_M, p_n (3 each) and three energy flows: 18 numbers that a step keeps."""
    side = Side("master", q0=(0.1, 0.2, 0.3))
    assert len(side.y) == 18 and len(side.derivatives(0.0, side.y)) == 18
    side.step((1.0, 0.0, 0.0))
    assert len(side.y) == 18


def test_spring_and_damper_wrenches_restore():
    """Eq. (7), (8) in the restoring form: the wrench on b pulls b toward a, and the spring's
    wrench is minus the gradient of its potential with respect to b's pose."""
    pa, pb = (1.0, 2.0, 0.8), (0.7, 2.5, 0.1)
    w = spring_wrench(pa, pb, 500.0, 50.0)
    assert w[0] > 0 and w[1] < 0 and w[2] > 0
    eps = 1e-6
    for i in range(3):
        up, dn = list(pb), list(pb)
        up[i] += eps
        dn[i] -= eps
        grad = (spring_potential(pa, up, 500.0, 50.0) - spring_potential(pa, dn, 500.0, 50.0)) / (2 * eps)
        assert w[i] == pytest.approx(-grad, rel=1e-7)
    va, vb = (0.2, -0.1, 1.0), (-0.3, 0.4, 0.5)
    d = damper_wrench(va, vb, 10.0, 2.0)
    assert damper_power(va, vb, 10.0, 2.0) == pytest.approx(np.dot(d, np.subtract(va, vb)))
    assert damper_power(va, vb, 10.0, 2.0) > 0
