"""The remedies of issue 12, parts 3-5 (docs/drift_compensation.md): averaged wave sampling
and its energy accounting, the tank-paid drift compensation, the power-coupling baseline,
the channel's payloads, and that none of it changes a default run.

Each check rests on the physics or on a second way of computing the same thing: eq. (3)
integrated over a step for the average, eq. (4) for the port energy, Jensen's inequality,
the energy balance of the whole teleoperator for passivity."""

import math
import random

import numpy as np
import pytest

from channel import ChannelConfig, ConstantDelay, DelayLine, NetworkConfig, NetworkLine, ProfileDelay
from master_slave import ConstantWrench, Side
from master_slave.remedies import DriftCompensation
from sysdesc.description.scenarios import get_scenario
from sysdesc.description.system import COLUMNS
from sysdesc.run.engine import energy_created, run_python

FREE = get_scenario("free_space")
PROFILE = ChannelConfig(profile=((0.0, 0.05), (1.0, 0.4), (2.0, 0.05), (3.0, 0.3), (4.0, 0.1)))
LINKS = {
    "profile": {"channel": PROFILE},
    "ar1": {"network": NetworkConfig(jitter="ar1", jitter_std=0.03, correlation_time=0.05, in_order=True)},
    # loss only in the bad state: stationary loss p_gb / (p_gb + p_bg) = 0.025 / 0.25 = 10 %
    "gilbert_elliott": {"network": NetworkConfig(loss="gilbert_elliott", p_good_bad=0.025, p_bad_good=0.225,
                                                 loss_good=0.0, loss_bad=1.0)},
}


def work(r) -> float:
    return float(r["master.work_op"][-1] + r["slave.work_env"][-1])


def balance_residual(r, side: str, work_column: str) -> np.ndarray:
    """Eq. (2) of one side: stored − stored₀ − (work − port − dissipated), the integrator's error."""
    stored = r[f"{side}.energy_stored"]
    return (stored - stored[0]) - (r[f"{side}.{work_column}"] - r[f"{side}.energy_port"]
                                   - r[f"{side}.energy_dissipated"])


def coupling_created(r) -> float:
    """energy_created less both sides' integration error: what channel and sampling created [J]."""
    e = energy_created(r) - balance_residual(r, "master", "work_op") - balance_residual(r, "slave", "work_env")
    return float(e.max())


# -- the default run ---------------------------------------------------------------------------
def test_the_remedies_left_at_their_defaults_are_the_run_of_today():
    plain = run_python("obstacle", stop_time=1.0)
    spelled = run_python("obstacle", stop_time=1.0, network=None, wave_sampling="end", drift_compensation=None,
                         coupling="wave")
    off = run_python("obstacle", stop_time=1.0, drift_compensation=DriftCompensation(enabled=False))
    assert tuple(plain.names) == tuple(spelled.names) == tuple(off.names) == COLUMNS
    assert np.array_equal(plain.data, spelled.data) and np.array_equal(plain.data, off.data)
    assert not Side("slave").features


def test_a_run_with_a_remedy_adds_only_its_columns():
    r = run_python("free_space", stop_time=0.05, network=NetworkConfig(), drift_compensation=True,
                   wave_sampling="average")
    extra = [c for c in r.names if c not in COLUMNS]
    assert tuple(r.names[:len(COLUMNS)]) == COLUMNS
    assert extra == ["slave.tank_energy"] + [f"channel.{c}_to_{d}" for d in ("slave", "master")
                                             for c in ("sent", "lost", "late", "held", "zeroed")]
    assert r["channel.sent_to_slave"][-1] == 50          # one packet a step, steps 0 … 49


# -- part 3: the average and Jensen -----------------------------------------------------------
@pytest.mark.parametrize("role", ["master", "slave"])
def test_the_average_is_eq_3_integrated_over_the_step(role):
    """s⁺ = σ(f + b v_n)/√(2b) (eq. 3) integrates to σ(Δ∫f dt + b Δp_n)/√(2b): the average
    from the side's force integral and node pose, not from its ∫s⁺ states."""
    side = Side(role, ConstantWrench(10.0, -3.0, 1.0, 0.0, 5.0), FREE.q0, h=0.02, wave_sampling="average")
    rng, sigma, g = random.Random(role), 1.0 if role == "master" else -1.0, math.sqrt(2.0 * side.b)
    for _ in range(5):
        before = list(side.y)
        wave = side.step(tuple(rng.uniform(-2, 2) for _ in range(3)))
        for i in range(3):
            expected = sigma * ((side.y[21 + i] - before[21 + i]) + side.b * (side.y[12 + i] - before[12 + i])) / g
            assert wave[i] == pytest.approx(expected / side.h, rel=1e-9, abs=1e-12)


def test_jensen_the_channel_never_gets_more_than_the_port_produced():
    """Over a step ∫½|s⁺|² dt = ∫f·v_n dt + h½|s⁻|² (eq. 4, s⁻ held), and the channel is sent
    h½|s̄|². The surplus is ≥ 0 (Jensen) and is booked as dissipated, so eq. (2) still closes."""
    side = Side("master", ConstantWrench(10.0, 0.0, 2.0, 0.0, 5.0), FREE.q0, h=0.05, wave_sampling="average")
    reference = Side("master", ConstantWrench(10.0, 0.0, 2.0, 0.0, 5.0), FREE.q0, h=0.05)
    rng, h = random.Random(3), side.h
    for _ in range(20):
        s_in = tuple(rng.uniform(-3, 3) for _ in range(3))
        port0, loss0 = reference.energies()["port"], side.sampling_loss
        wave = side.step(s_in)
        reference.step(s_in)
        # the same motion: averaging changes what is sent, not how the side moves
        assert side.y[:15] == reference.y[:15]
        produced = reference.energies()["port"] - port0 + 0.5 * h * sum(s * s for s in s_in)
        sent = 0.5 * h * sum(s * s for s in wave)
        assert sent <= produced
        assert side.sampling_loss - loss0 == pytest.approx(produced - sent, rel=1e-9, abs=1e-15)
    e = side.energies()
    assert e["port"] + side.sampling_loss == pytest.approx(reference.energies()["port"], rel=1e-12)
    assert e["dissipated"] - side.sampling_loss == pytest.approx(reference.energies()["dissipated"], rel=1e-12)
    # what moved from port to dissipated leaves eq. (2) as it was: the integrator's residual
    assert side.balance_residual() == pytest.approx(reference.balance_residual(), abs=1e-12)


@pytest.mark.parametrize("h", [1e-3, 5e-3, 1e-2, 2e-2, 5e-2])
def test_averaged_sampling_creates_no_energy_at_any_step(h):
    average = run_python("obstacle", step_size=h, wave_sampling="average")
    assert coupling_created(average) <= 1e-9 * work(average)
    assert average["channel.energy"].min() >= 0.0
    if h >= 1e-2:
        # the step sampled at its end does leak: the remedy is needed
        assert coupling_created(run_python("obstacle", step_size=h)) > 1e-5 * work(average)


@pytest.mark.parametrize("period", [10, 50])
def test_a_packet_of_averages_over_its_send_period_creates_no_energy(period):
    r = run_python("obstacle", network=NetworkConfig(send_period=period), wave_sampling="average")
    assert coupling_created(r) <= 1e-9 * work(r)


def test_a_packet_carries_the_mean_of_its_period():
    line = NetworkLine(ConstantDelay(0.01), 1e-3, send_period=4, average=True, missing="zero")
    samples = [(float(k), -2.0 * k, 0.5) for k in range(12)]
    delivered = [line.advance(s) for s in samples] + [line.advance((0.0, 0.0, 0.0)) for _ in range(8)]
    # packets at steps 0, 4, 8 carry the means of steps {0}, {1…4}, {5…8}; advance(k) returns
    # what is held from step k + 1, so a packet sent at step i is returned by advance(i + 9)
    assert delivered[9] == samples[0]
    assert delivered[13] == pytest.approx((2.5, -5.0, 0.5))
    assert delivered[17] == pytest.approx((6.5, -13.0, 0.5))
    assert delivered[10] == delivered[11] == delivered[12] == (0.0, 0.0, 0.0)     # missing: zero


# -- part 4: drift compensation ---------------------------------------------------------------
@pytest.mark.parametrize("link", sorted(LINKS))
def test_compensation_removes_the_drift_and_stays_passive(link):
    runs = {c: run_python("free_space", stop_time=10.0, wave_sampling="average", drift_compensation=c,
                          output_interval=0.01, **LINKS[link]) for c in (None, True)}
    for comp, r in runs.items():
        dp = math.hypot(r["master.ee_x"][-1] - r["slave.ee_x"][-1], r["master.ee_y"][-1] - r["slave.ee_y"][-1])
        dth = abs(r["master.ee_theta"][-1] - r["slave.ee_theta"][-1])
        if comp:
            assert dp < 1e-3 and dth < 1e-3
            assert r["slave.tank_energy"].min() >= 0.0
        else:
            assert dp > 1e-3                               # the drift the compensation removes
        assert r["channel.energy"].min() >= 0.0
        assert coupling_created(r) <= 1e-9 * work(r)


def test_the_slave_still_stops_at_the_wall():
    r = run_python("obstacle", wave_sampling="average", drift_compensation=True, output_interval=0.01, **LINKS["profile"])
    assert r["slave.ee_x"].max() <= 1.31
    assert r["slave.tank_energy"].min() >= 0.0


def test_under_a_constant_delay_compensation_barely_changes_the_tracking():
    """The offset the waves put between the nodes is left alone: RMSE of |p_s(t) − p_m(t − T)|."""
    def rmse(r):
        d = 200
        e = np.hypot(r["slave.ee_x"][d:] - r["master.ee_x"][:-d], r["slave.ee_y"][d:] - r["master.ee_y"][:-d])
        return math.sqrt(float(np.mean(e * e)))
    plain = rmse(run_python("free_space", wave_sampling="average"))
    compensated = rmse(run_python("free_space", wave_sampling="average", drift_compensation=True))
    assert abs(compensated / plain - 1.0) < 0.05


def test_an_empty_tank_pays_for_nothing():
    """No energy in the tank and no inflow (α = 0): however far the master's pose, the slave's
    node does not move and no energy appears."""
    comp = DriftCompensation(enabled=True, gain=5.0, alpha=0.0, tank0=0.0)
    side = Side("slave", None, FREE.q0, h=1e-3, compensation=comp)
    far = (0.0, 1.3, -0.2, 0.4, 0.0, 0.0, 0.0)        # a master pose 0.3 m away, no force integral
    node = side.node_pose
    for _ in range(200):
        side.step((0.0, 0.0, 0.0), payload=far)
    assert side.node_pose == node and side.tank_energy == 0.0
    assert side.stored_energy() == side.stored0


def test_a_draining_tank_never_goes_negative_and_its_balance_is_the_integrators():
    """A tank of 0.05 J asked for far more: it empties, never below zero, and the side's eq. (2)
    residual is integration error: it shrinks with the internal step, at least like h² (the
    fade and a retaken step are kinks, so not like RK4's h⁴ on smooth motion)."""
    far = (0.0, 1.3, -0.2, 0.4, 0.0, 0.0, 0.0)
    residuals = []
    for internal in (1e-3, 2.5e-4):
        comp = DriftCompensation(enabled=True, gain=5.0, alpha=0.0, tank0=0.05)
        side = Side("slave", None, FREE.q0, h=1e-3, compensation=comp, max_internal_step=internal)
        tanks = []
        for _ in range(600):
            side.step((0.0, 0.0, 0.0), payload=far)
            tanks.append(side.tank_energy)
        assert min(tanks) >= 0.0 and tanks[-1] < 1e-3 * comp.tank0
        # the energy the correction put in went out through the port and the dampers
        e = side.energies()
        assert e["port"] + e["dissipated"] == pytest.approx(comp.tank0, rel=0.05)
        residuals.append(abs(side.balance_residual()))
    assert residuals[1] < residuals[0] / 4.0 ** 2 * 1.1 and residuals[0] < 1e-3 * 0.05


def test_the_compensation_settings_are_checked():
    for bad in (dict(alpha=1.5), dict(gain=-1.0), dict(tank0=2.0), dict(tank_gate=0.0), dict(drift_time=math.nan)):
        name = next(iter(bad))
        with pytest.raises(ValueError, match=f"^drift compensation .*{name}"):
            DriftCompensation(enabled=True, **bad)
    with pytest.raises(ValueError, match="it needs coupling 'wave'"):
        Side("slave", compensation=True, coupling="power")


# -- part 5: power coupling -------------------------------------------------------------------
def test_power_coupling_lets_the_channel_energy_go_negative():
    """Velocity forward and force back, each delayed, are not passive: ∫(P_m + P_s) dt < 0."""
    r = run_python("free_space", coupling="power", stop_time=3.0, output_interval=0.01)
    assert np.array_equal(r["channel.energy"], r["master.energy_port"] + r["slave.energy_port"])
    assert r["channel.energy"].min() < -1e-3 * work(r)


def test_power_ports_follow_their_samples():
    """The slave's node moves at the velocity received, the master's node is held by minus the
    force received (F_kv + B_v (v_M − v_n) = −u)."""
    master = Side("master", None, FREE.q0, coupling="power")
    slave = Side("slave", None, FREE.q0, coupling="power")
    u = (0.3, -0.2, 0.1)
    v = slave._port_ext(*slave.y[6:15], *u)[3:]
    assert v == u
    fm = master._port_ext(*master.y[6:15], *u)
    assert fm[:3] == tuple(-x for x in u)
    assert slave.wave_out() == slave._port_ext(*slave.y[6:15], *slave.s_in)[:3]


# -- the channel's payload and unscaled lines ---------------------------------------------------
def test_a_payload_travels_with_its_sample_and_changes_no_number():
    rng = random.Random(5)
    profile = ProfileDelay((0.0, 0.1, 0.2), (0.005, 0.02, 0.003))
    plain, carrying = DelayLine(profile, 1e-3), DelayLine(profile, 1e-3)
    for k in range(250):
        s = tuple(rng.uniform(-1, 1) for _ in range(3))
        assert plain.advance(s) == carrying.advance(s, payload=(float(k), 2.0 * k))
        if carrying.last_index >= 0:
            # the payload names the sample on the output: sent delay_now steps ago
            assert carrying.payload_out == (float(carrying.last_index), 2.0 * carrying.last_index)
    assert plain.energy == carrying.energy


def test_a_network_payload_belongs_to_the_packet_played():
    line = NetworkLine(ConstantDelay(0.005), 1e-3, send_period=3)
    for k in range(40):
        line.advance((1.0, 0.0, 0.0), payload=(float(k),))
        if line.last_index >= 0:
            assert line.payload_out == (float(line.last_index),)


def test_an_unscaled_line_delivers_its_samples_as_they_are():
    """With a growing delay a passive line attenuates repeats; a power-coupling line must not."""
    growing = ProfileDelay((0.0, 0.1), (0.001, 0.05))
    passive, raw = DelayLine(growing, 1e-3), DelayLine(growing, 1e-3, passive=False)
    sent = [(1.0 + k, 0.0, 0.0) for k in range(100)]
    out_raw = [raw.advance(s) for s in sent]
    out_passive = [passive.advance(s) for s in sent]
    assert all(o in sent or o == (0.0, 0.0, 0.0) for o in out_raw)
    assert any(p != r for p, r in zip(out_passive, out_raw))


# -- the generated step with the remedies -------------------------------------------------------
def bits(values):
    return [float(v).hex() for v in values]


@pytest.mark.parametrize("options", [dict(wave_sampling="average"), dict(coupling="power"),
                                     dict(compensation=DriftCompensation(enabled=True, tank0=0.004))],
                         ids=["average", "power", "compensation"])
@pytest.mark.parametrize("role", ["master", "slave"])
def test_the_generated_remedies_step_equals_the_readable_equations(role, options):
    rng = random.Random(f"{role} {options}")
    side = Side(role, ConstantWrench(3.0, -2.0, 1.5, 0.0, 1.9995), (0.3, 1.2, -0.4), h=2.5e-3, **options)
    assert side._advance_ext is not side._advance_ext_readable
    for k in range(6):
        y = [v + rng.uniform(-0.2, 0.2) for v in side.y]
        y[24] = abs(y[24]) * (k % 2)                       # an empty tank, or some energy
        args = (y, rng.uniform(0.0, 3.0), side.h / side.substeps, side.substeps,
                tuple(rng.uniform(-3, 3) for _ in range(3)), tuple(rng.uniform(-5, 5) for _ in range(3)),
                tuple(rng.uniform(-1, 2) for _ in range(3)), rng.choice([0.0, 2.0]))
        assert bits(side._advance_ext(*args)) == bits(side._advance_ext_readable(*args))


def test_the_remedies_run_in_gauss_seidel_order_too():
    jacobi = run_python("free_space", stop_time=1.0, wave_sampling="average", drift_compensation=True)
    seidel = run_python("free_space", stop_time=1.0, wave_sampling="average", drift_compensation=True,
                        algorithm="gauss-seidel")
    assert coupling_created(seidel) <= 1e-9 * work(seidel)
    # one step less latency each way changes the motion a little, not its course
    assert np.max(np.abs(seidel["slave.ee_x"] - jacobi["slave.ee_x"])) < 0.01


def test_a_side_with_remedies_resumes_bit_for_bit():
    import pickle
    side = Side("slave", None, FREE.q0, wave_sampling="average", compensation=True)
    payload = (0.0, 1.01, 0.0, 1.05, 0.2, 0.0, 0.0)
    for _ in range(20):
        side.step((0.1, 0.0, -0.1), payload=payload)
    saved, copy = side.get_state(), pickle.loads(pickle.dumps(side))
    ahead = [side.step((0.2, 0.1, 0.0), payload=payload) for _ in range(10)]
    again = Side("slave", None, FREE.q0, wave_sampling="average", compensation=True)
    again.set_state(saved)
    assert [again.step((0.2, 0.1, 0.0), payload=payload) for _ in range(10)] == ahead
    assert [copy.step((0.2, 0.1, 0.0), payload=payload) for _ in range(10)] == ahead
    assert again.y == side.y == copy.y


def test_compensation_alone_removes_the_drift():
    """Drift compensation needs no other remedy: with the end-of-step sampling the master
    still sends its pose and ∫f dt, and the slave ends within 1 mm and 1 mrad of it."""
    import math

    import sysdesc
    from channel import ChannelConfig
    profile = ChannelConfig(profile=((0.0, 0.05), (1.0, 0.4), (2.0, 0.05), (3.0, 0.3), (4.0, 0.1)))
    drifts = []
    for compensation in (None, True):
        r = sysdesc.run_python("free_space", stop_time=10.0, channel=profile, drift_compensation=compensation,
                               output_interval=0.01)
        drifts.append((math.hypot(r["master.ee_x"][-1] - r["slave.ee_x"][-1], r["master.ee_y"][-1] - r["slave.ee_y"][-1]),
                       abs(r["master.ee_theta"][-1] - r["slave.ee_theta"][-1])))
    assert drifts[0][0] > 0.05                      # the profile's drift, uncompensated
    assert drifts[1][0] < 1e-3 and drifts[1][1] < 1e-3


@pytest.mark.parametrize("option", [{"wave_sampling": "average"}, {"coupling": "power"}, {"sends_payload": True}])
def test_a_remedy_on_an_arm_of_two_links_is_refused_naming_the_options(option):
    """The remedies' step is the 3R arm's; sends_payload needs it too, and the message left
    it out (naming three options, none of them the one given)."""
    from master_slave import ArmParameters, PlanarArm
    arm = PlanarArm(ArmParameters(lengths=(1.2, 0.7), masses=(2.0, 1.5), com=(0.5, 0.3), inertias=(0.2, 0.1)))
    with pytest.raises(ValueError, match=rf"^wave_sampling, coupling, compensation and sends_payload need the 3R arm$"):
        Side("master", None, (0.3, 0.4), arm=arm, **option)
