"""The batched engine against the scalar engines it batches: run_python case by case on the
four scenarios with constant, profiled and jittered delays and on parameters of every
component, with the remedies of issue 12 and over packet networks; a failure that stays in
its own case and is the one the FMU reports; what it refuses."""

import math

import numpy as np
import pytest

import sysdesc
from master_slave import models
from sysdesc import ParameterError
from sysdesc.errors import NotBatchable
from sysdesc.run.batch import ARRAY_OPS, case_physics, run_batch

STOP = 1.0
EVERY = 0.01
CHANNEL_CASES = [{"channel.delay": 0.0}, {"channel.delay": 0.05}, {"channel.delay": 0.2},
                 {"channel.delay_profile": "0 0.05; 0.4 0.3; 0.8 0.1"},          # grows, then shrinks
                 {"channel.jitter": 0.02, "channel.seed": 3}]


def what_the_rows_saw(meta) -> dict:
    """The metadata a run records from its rows, and the versions it ran on."""
    return {k: meta.get(k) for k in ("end_to_end_delay", "packets", "versions")}


def largest_difference(a, b) -> float:
    assert a.names == b.names and a.data.shape == b.data.shape
    return float(np.max(np.abs(a.data - b.data)))


@pytest.mark.parametrize("scenario", list(sysdesc.SCENARIOS))
def test_each_case_is_the_scalar_engines_run(scenario):
    """All five cases in one batch; each equals run_python with the same start values."""
    out = run_batch(scenario, CHANNEL_CASES, stop_time=STOP, output_interval=EVERY)
    for case, result in zip(CHANNEL_CASES, out):
        ref = sysdesc.run_python(scenario, stop_time=STOP, output_interval=EVERY, start_values=case)
        assert largest_difference(result, ref) <= 1e-12, case
        assert what_the_rows_saw(result.meta) == what_the_rows_saw(ref.meta), case
    assert out[4].meta["end_to_end_delay"]["varying"] and out[4].meta["versions"]["numpy"] == np.__version__
    delays = [r["channel.delay_to_slave"] for r in out]
    assert delays[0].max() == pytest.approx(1e-3) and delays[2].max() == pytest.approx(0.2)
    assert len(set(np.round(delays[4][50:], 4))) > 5          # the jitter moved the delay


def test_constant_delays_settle_into_the_shift_bit_for_bit(monkeypatch):
    """With every line's delay constant, the batch takes the shift the rules reduce to (one
    sample a step once a line's first is due, nothing before, credit 0, r̂ 1) from the first
    step's end: each case is still run_python's, to the bit, and the shortcut is taken (it
    is never taken beside a varying delay, nor beside a delay longer than the run)."""
    from sysdesc.run import batch
    taken = []
    advance = batch._Lines.advance

    def watched(self, s, payload=None):
        taken.append(self.steady)
        return advance(self, s, payload)
    monkeypatch.setattr(batch._Lines, "advance", watched)
    cases = [{"channel.delay": 0.0}, {"channel.delay": 0.003}, {"channel.delay": 0.05},
             {"master.b": 3.0, "slave.b": 3.0, "channel.delay": 0.02}]
    for scenario in sysdesc.SCENARIOS:
        taken.clear()
        for case, result in zip(cases, run_batch(scenario, cases, stop_time=0.4, output_interval=EVERY)):
            ref = sysdesc.run_python(scenario, stop_time=0.4, output_interval=EVERY, start_values=case)
            assert largest_difference(result, ref) == 0.0, case
        # the first step runs the rules, which find every line caught up or not yet due
        assert taken[0] is False and all(taken[1:]), taken.count(False)
    taken.clear()
    run_batch("obstacle", cases + [{"channel.jitter": 0.01}], stop_time=0.3)
    assert not any(taken)
    # a sample delayed past the run's end is never due: the ring holds the run, not the delay
    long = [{"channel.delay": 0.01}, {"channel.delay": 1.0}]
    taken.clear()
    for case, result in zip(long, run_batch("obstacle", long, stop_time=0.3, output_interval=EVERY)):
        ref = sysdesc.run_python("obstacle", stop_time=0.3, output_interval=EVERY, start_values=case)
        assert largest_difference(result, ref) == 0.0, case
    assert not any(taken)


def test_varying_delays_are_drawn_a_chunk_at_a_time(monkeypatch):
    """The delays of varying delay models are drawn DELAY_CHUNK steps at a time, so memory does
    not grow with the run; a delay that grows past what the rings hold in a later chunk makes
    them grow, and each case is still run_python's, bit for bit."""
    from sysdesc.run import batch
    monkeypatch.setattr(batch, "DELAY_CHUNK", 100)
    cases = [{"channel.delay_profile": "0 0.01; 0.3 0.01; 0.35 0.12; 0.5 0.02"}, {"channel.jitter": 0.03},
             {"channel.delay": 0.05}]
    for case, result in zip(cases, run_batch("obstacle", cases, stop_time=0.7, output_interval=EVERY)):
        ref = sysdesc.run_python("obstacle", stop_time=0.7, output_interval=EVERY, start_values=case)
        assert largest_difference(result, ref) == 0.0, case
    monkeypatch.undo()
    lines = batch._Lines([batch.case_physics("free_space", {"channel.jitter": 0.01}, 1e-3).config], 1e-3, 0.0,
                         3_600_000)
    assert lines.delays.shape == (2, batch.DELAY_CHUNK)     # an hour of steps, one chunk drawn


def test_a_delay_longer_than_the_run_takes_no_more_memory_than_the_run():
    """Samples and packets due after the run's last step are never delivered: the rings and
    the packets' table hold the run's steps, not the delay's (1e5 s would be 10⁸ steps a
    lane), and each case is still run_python's."""
    import tracemalloc
    cases = [{"channel.delay": 1e5}, {**NETWORK, "channel.delay": 1e5},
             {**NETWORK, "channel.receiver": 1, "channel.playout_delay": 1e5}]
    run_batch("free_space", cases, stop_time=0.002)      # the generated steps, compiled once a process
    tracemalloc.start()            # it slows numpy's allocations down: a short run
    out = run_batch("free_space", cases, stop_time=0.03, output_interval=EVERY)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 20e6, peak
    for case, result in zip(cases, out):
        ref = sysdesc.run_python("free_space", stop_time=0.03, output_interval=EVERY, start_values=case)
        assert largest_difference(result, ref) == 0.0, case
    # an hour of such packets on 300 cases would not fit: refused before the run, saying why
    with pytest.raises(sysdesc.InputError, match=r"300 cases holding up to 3600002 steps .* GiB: run fewer"):
        run_batch("free_space", [cases[1]] * 300, stop_time=3600.0, output_interval=10.0)


def test_side_and_model_parameters_are_the_scalar_engines_too():
    """Any parameter of the FMUs, in one call: the IPC, the line's impedance, the arm, the
    models' values, and a model switched by its selector (its own batch)."""
    cases = [{"slave.wall_k": 2e3, "channel.delay": 0.1}, {"master.b": 3.0, "slave.b": 3.0},
             {"master.kc_t": 800.0, "slave.bv_o": 4.0, "master.arm_m2": 1.3},
             {"master.op_wrench_fx": 25.0, "master.op_t_off": 0.3, "slave.wall_x": 1.1},
             {"slave.environment_model": 2, "slave.bolt_k": 5e3}, {"master.max_internal_step": 4e-4}]
    for scenario, group in (("obstacle", cases),
                            ("handle", [{"master.hand_k": 600.0, "slave.handle_k_theta": 500.0},
                                        {"master.path_duration": 4.0}])):
        for case, result in zip(group, run_batch(scenario, group, stop_time=0.6, output_interval=EVERY)):
            ref = sysdesc.run_python(scenario, stop_time=0.6, output_interval=EVERY, start_values=case)
            assert largest_difference(result, ref) <= 1e-12, case


def test_a_failing_case_fails_alone(fmus):
    """A virtual mass of 1e-9 kg makes the master unstable: that case is the error the
    master FMU reports, at the same time; the cases beside it are untouched."""
    cases = [{"channel.delay": 0.1}, {"master.ipc_mass": 1e-9}, {"channel.delay": 0.2}]
    out = run_batch("obstacle", cases, stop_time=0.3)
    with pytest.raises(sysdesc.ComponentFailure) as e:
        sysdesc.simulate(sysdesc.teleop_system("obstacle", fmus), stop_time=0.3,
                         start_values={"master.ipc_mass": 1e-9})
    assert type(out[1]) is sysdesc.RunFailure and str(out[1]) == e.value.reason
    with pytest.raises(sysdesc.RunFailure) as scalar:
        sysdesc.run_python("obstacle", stop_time=0.3, start_values=cases[1])
    assert str(scalar.value) == e.value.reason
    for i in (0, 2):
        ref = sysdesc.run_python("obstacle", stop_time=0.3, start_values=cases[i])
        assert largest_difference(out[i], ref) == 0.0


def test_masses_whose_determinant_underflows_fail_alike_on_every_engine(fmus):
    """Masses and inertias of 1e-160 kg (in range) make the mass matrix's determinant 0 in
    doubles: numpy's inf on the batch was "no longer finite", Python's ZeroDivisionError a
    bare exception (exit 1) on the scalar engine and in the FMU. All three now say the same."""
    tiny = {f"slave.arm_{p}{i}": 1e-160 for p in ("m", "I") for i in (1, 2, 3)}
    out = run_batch("free_space", [tiny, {}], stop_time=0.01)
    with pytest.raises(sysdesc.RunFailure) as scalar:
        sysdesc.run_python("free_space", stop_time=0.01, start_values=tiny)
    with pytest.raises(sysdesc.ComponentFailure) as fmu:
        sysdesc.simulate(sysdesc.teleop_system("free_space", fmus), stop_time=0.01, start_values=tiny)
    assert "no longer finite" in str(scalar.value)
    assert type(out[0]) is sysdesc.RunFailure and str(out[0]) == str(scalar.value) == fmu.value.reason
    assert largest_difference(out[1], sysdesc.run_python("free_space", stop_time=0.01)) == 0.0


def test_a_case_of_minus_zero_is_not_the_side_built_for_zero():
    """−0.0 and 0.0 compare and hash alike, so the cache of sides handed the −0.0 case the
    side built for 0.0; the sign reaches atan2 in the handle's wrench (6.7e4 N m apart)."""
    def case(z):
        return {**{f"{r}.q0_{i}": z for r in ("master", "slave") for i in (1, 2, 3)},
                "slave.handle_cx": 4.0, "slave.handle_k_theta": 1e5}
    plus, minus = (sysdesc.run_python("handle", stop_time=1.0, output_interval=0.01, start_values=case(z))
                   for z in (0.0, -0.0))
    assert largest_difference(plus, minus) > 1.0          # the sign matters to the physics
    out = run_batch("handle", [case(0.0), case(-0.0)], stop_time=1.0, output_interval=0.01)
    assert largest_difference(out[0], plus) == 0.0 and largest_difference(out[1], minus) == 0.0


@pytest.mark.parametrize("parameters", [{"master.coupling": 1, "slave.coupling": 1, "slave.drift_compensation": 1,
                                         "master.send_payload": 1},
                                        {"slave.max_internal_step": 1e-12}, {"master.b": 5e-324}])
def test_a_case_no_engine_runs_is_refused_in_the_scalar_engines_words(parameters):
    """A sweep's row gives the batch's refusal: it began "a case of handle: ", where the
    README promises the in-process engine's reason."""
    with pytest.raises(ParameterError) as batch:
        case_physics("handle", parameters, 1e-3)
    with pytest.raises(sysdesc.InputError) as scalar:
        sysdesc.run_python("handle", stop_time=0.01, start_values=parameters)
    assert str(batch.value) == str(scalar.value)


def test_what_it_cannot_run_it_refuses_by_name(monkeypatch):
    with pytest.raises(ParameterError, match="no parameter 'friction'"):
        case_physics("obstacle", {"master.friction": 1.0}, 1e-3)
    with pytest.raises(sysdesc.InputError, match="Jacobi"):
        run_batch("obstacle", [{}], stop_time=0.1, algorithm="gauss-seidel")
    with pytest.raises(sysdesc.InputError, match="whole number of steps"):
        run_batch("obstacle", [{}], stop_time=0.1, output_interval=0.0015)
    with pytest.raises(TypeError, match="unexpected keyword argument 'loss'"):
        run_batch("obstacle", [{}], stop_time=0.1, loss=0.1)
    # a model that has no equation on arrays (as a model added later would be) is refused by name
    monkeypatch.delitem(models.WRENCH_EQUATIONS, models.Bolt)
    with pytest.raises(ParameterError, match="^the batched engine cannot run the slave side's Bolt"):
        run_batch("bolt", [{}], stop_time=0.1)
    # one of several: the refusal says which, and keeps its kind
    with pytest.raises(NotBatchable, match="^case 0 of 2: the batched engine cannot run the slave side's Bolt"):
        run_batch("bolt", [{}, {"channel.delay": 0.1}], stop_time=0.1)


# the remedies of issue 12 and the packet network, as the sweep sets them (sysdesc.tools.sweep.BUILT_IN)
NETWORK = {"channel.network": 1}
REMEDY_CASES = [{"channel.delay": 0.05}, {"channel.delay": 0.2, "master.b": 3.0, "slave.b": 3.0},
                {"channel.jitter": 0.02, "channel.seed": 3}, {"channel.delay_profile": "0 0.05; 0.4 0.3; 0.8 0.1"},
                {**NETWORK}, {**NETWORK, "channel.loss_model": 1, "channel.loss_probability": 0.2, "channel.seed": 4},
                {**NETWORK, "channel.jitter_model": 1, "channel.jitter_std": 0.02, "channel.receiver": 1},
                {**NETWORK, "channel.send_period": 3, "channel.missing": 1, "channel.in_order": 1}]
REMEDIES = {"average": {"wave_sampling": "average"}, "power": {"coupling": "power"},
            "compensation": {"drift_compensation": True},
            "compensation, averaged": {"drift_compensation": {"gain": 5.0, "drift_time": 0.0},
                                       "wave_sampling": "average"}}


@pytest.mark.parametrize("remedy", list(REMEDIES))
def test_the_remedies_and_the_network_are_the_scalar_engines_too(remedy):
    """Each remedy on delay lines (constant, profiled, jittered) and on packet networks (loss,
    jitter into a playout buffer, a packet every third step zeroed in between, in order):
    each case is run_python's, bit for bit, with the remedies' columns."""
    scenario = "handle" if remedy == "power" else "obstacle"
    out = run_batch(scenario, REMEDY_CASES, stop_time=0.8, output_interval=EVERY, **REMEDIES[remedy])
    for case, result in zip(REMEDY_CASES, out):
        ref = sysdesc.run_python(scenario, stop_time=0.8, output_interval=EVERY, start_values=case,
                                 **REMEDIES[remedy])
        assert largest_difference(result, ref) == 0.0, case
        assert result.meta["channel"] == ref.meta["channel"] and result.meta["parameters"] == ref.meta["parameters"]
    assert "slave.tank_energy" in out[0].names if "compensation" in remedy else "slave.tank_energy" not in out[0].names
    assert "channel.lost_to_slave" in out[5].names and out[5]["channel.lost_to_slave"][-1] > 0


# every setting of the packet network, most of them more than once and mixed
NETWORK_CASES = [
    {**NETWORK, "channel.delay": 0.0},
    {**NETWORK, "channel.jitter_model": 1, "channel.jitter_std": 0.03, "channel.seed": 1},            # reorders
    {**NETWORK, "channel.jitter_model": 1, "channel.jitter_std": 0.03, "channel.seed": 1, "channel.in_order": 1},
    {**NETWORK, "channel.jitter_model": 2, "channel.jitter_mean": 0.05, "channel.receiver": 1,
     "channel.playout_delay": 0.25},
    {**NETWORK, "channel.jitter_model": 3, "channel.jitter_std": 0.02, "channel.correlation_time": 0.05,
     "channel.send_period": 2, "channel.receiver": 1, "channel.playout_delay": 0.0, "channel.missing": 1},
    {**NETWORK, "channel.loss_model": 2, "channel.p_good_bad": 0.05, "channel.p_bad_good": 0.3,
     "channel.loss_bad": 0.8, "channel.send_period": 5},
    {**NETWORK, "channel.delay_profile": "0 0.01; 0.3 0.15; 0.6 0.02", "channel.loss_model": 1,
     "channel.loss_probability": 0.5, "channel.missing": 1},
    {**NETWORK, "channel.trace": "0 0.05; 0.1; 0.2 0.3; 0.4 0.01"},                       # lost over 0.1-0.2 s
]


@pytest.mark.parametrize("remedy", [None, "average", "power", "compensation"])
def test_every_network_setting_is_the_scalar_engines_too(monkeypatch, remedy):
    """Reordering, in-order links, playout buffers, send periods, zeros, bursts of loss, a
    profile and a trace, in one batch: each case is run_python's, bit for bit, packet
    counts included. Delays are drawn 50 steps at a time here, so the packets' table grows
    while packets are on their way (the profile's delay and the jitter outgrow the first
    chunk's)."""
    from sysdesc.run import batch
    monkeypatch.setattr(batch, "DELAY_CHUNK", 50)
    options = REMEDIES.get(remedy, {})
    out = run_batch("obstacle", NETWORK_CASES, stop_time=0.9, output_interval=0.003, **options)
    for case, result in zip(NETWORK_CASES, out):
        ref = sysdesc.run_python("obstacle", stop_time=0.9, output_interval=0.003, start_values=case, **options)
        assert largest_difference(result, ref) == 0.0, case
        assert what_the_rows_saw(result.meta) == what_the_rows_saw(ref.meta), case
        assert result.meta["packets"]["lost_to_slave"] == result["channel.lost_to_slave"][-1]
    # in order, no packet comes after a newer one: only those overtaken in their own step are late
    assert 0 < out[2]["channel.late_to_slave"][-1] < out[1]["channel.late_to_slave"][-1]
    # the trace's lost row is held from 0.1 s to its next row at 0.2 s: 100 packets of 1 ms
    assert out[5]["channel.lost_to_master"][-1] > 0 and out[7]["channel.lost_to_slave"][-1] == 100


def test_a_burst_of_credits_sums_as_the_line_does_one_after_the_other():
    """Packets arriving together on one lane are credited at once (add.accumulate over each
    lane's gaps and energies): bit for bit what NetworkLine's credit_packet gives applied one
    packet after the other, on floats, with gaps (lost packets) between some of them."""
    from channel.line import select
    from channel.network import credit_packet
    from sysdesc.run import batch
    net = batch._Network([batch.case_physics("free_space", NETWORK, 1e-3).network for _ in range(3)], 1e-3, 0.0,
                         100)
    rng = np.random.default_rng(5)
    # energies over many orders of magnitude, so that any other order of the sums shows
    sent = np.cumsum(rng.lognormal(-12.0, 4.0, (6, 40)), axis=1)       # energy sent before each packet
    net.before[:, :40] = sent
    net.energy[:, :40] = np.diff(sent, axis=1, append=sent[:, -1:] + 1e-4)
    net.energy[:, ::7] *= 0.5                                          # some lost in between: gaps
    net.index[:, :40] = np.arange(40)
    net.credit[:] = rng.lognormal(-12.0, 4.0, 6)
    net.seen[:] = sent[:, 0] * 0.5
    start_credit, start_seen = net.credit.copy(), net.seen.copy()
    # lanes 0 and 3 take bursts of 12 and 5, lane 4 one packet, rank by rank
    lanes = np.array([0, 3, 4] + [0, 3] * 4 + [0] * 7)
    slots = np.array([2, 10, 1] + [s for k in range(4) for s in (3 + k, 11 + k)] + list(range(7, 14)))
    net._credit(lanes, slots)
    for lane in (0, 3, 4):
        credit, seen = float(start_credit[lane]), float(start_seen[lane])
        for slot in slots[lanes == lane]:
            credit, seen = credit_packet(credit, seen, float(net.before[lane, slot]), float(net.energy[lane, slot]),
                                         select)
        assert (net.credit[lane], net.seen[lane]) == (credit, seen), lane
        assert net.credited[lane] == slots[lanes == lane][-1]


def test_a_tank_that_would_be_overdrawn_takes_the_step_again_lane_by_lane(monkeypatch):
    """A strong correction from a nearly empty tank: the steps that would overdraw it are taken
    again with less gain on their own lanes, and each case is still run_python's."""
    from master_slave import equations
    calls = []
    reduced = equations.reduced_gain
    monkeypatch.setattr(equations, "reduced_gain", lambda *a: calls.append(a) or reduced(*a))
    # a tank of 0.1 µJ faded over its last nJ, no inflow: a step's draw outruns the fade
    comp = {"tank_gate": 1e-9, "tank0": 1e-7, "alpha": 0.0, "drift_time": 0.0}
    cases = [{"slave.drift_gain": g, "channel.delay": 0.2, "master.b": 3.0, "slave.b": 3.0} for g in (1e3, 2.0, 300.0)]
    out = run_batch("obstacle", cases, stop_time=1.0, output_interval=EVERY, drift_compensation=comp)
    assert calls, "no step was taken again"
    for case, result in zip(cases, out):
        ref = sysdesc.run_python("obstacle", stop_time=1.0, output_interval=EVERY, start_values=case,
                                 drift_compensation=comp)
        assert largest_difference(result, ref) == 0.0, case
        assert result["slave.tank_energy"].min() >= 0.0


def test_wrench_equations_on_arrays_are_the_methods_on_floats():
    """Each model's one formulation: on arrays of poses and twists (numpy's ops), element by
    element what the model's wrench method gives on floats, bit for bit; across the
    branches (the wall's contact, the operator letting go, the hand before, during and
    after its path, the handle's hub)."""
    rng = np.random.default_rng(7)
    n = 64
    pose = [rng.uniform(0.6, 1.6, n), rng.uniform(-0.6, 0.6, n), rng.uniform(-3, 3, n)]
    twist = [rng.uniform(-2, 2, n) for _ in range(3)]
    pose[0][:4], pose[1][:4] = 1.0, 0.0                            # at the handle's hub
    times = rng.choice([-1.0, 0.0, 1.0, 1.9999, 2.0, 5.0, 8.0, 9.0], n)
    for model in (models.NoContact(), models.ConstantWrench(3.0, -2.0, 1.5, 0.5, 2.0), models.Hand(),
                  models.Wall(x_w=1.1), models.Bolt(), models.GripHandle()):
        equation = models.WRENCH_EQUATIONS[type(model)]
        for t in (0.3, 2.0, 6.0):
            batch = np.broadcast_arrays(*equation(t, pose, twist, model, ARRAY_OPS), pose[0])[:3]
            for i in range(n):
                one = model.wrench(t, (pose[0][i], pose[1][i], pose[2][i]), (twist[0][i], twist[1][i], twist[2][i]))
                assert [float(c[i]).hex() for c in batch] == [float(v).hex() for v in one], (model, t, i)
        on = models.constant_wrench(times, pose, twist, models.ConstantWrench(1.0, 0.0, 0.0, 0.0, 2.0), ARRAY_OPS)
        assert list(on[0]) == [1.0 if 0.0 <= t < 2.0 else 0.0 for t in times]



def test_a_case_built_from_the_batchs_base_system_is_teleop_systems_and_leaves_the_base_alone():
    """run_batch binds the scenario's and the remedies' parameters once (scenario_system) and
    each case's on a copy: the same System as teleop_system's, remedies switched on by a
    case included (their connections and columns), the same refusal, and the base as made."""
    from sysdesc.description.system import scenario_system, teleop_system
    for features in ({}, {"wave_sampling": "average"}):
        base = scenario_system("obstacle", **features)
        fresh = scenario_system("obstacle", **features)
        for case in ({"channel.delay": 0.1}, {"slave.drift_compensation": 1, "master.wave_sampling": 1,
                                              "slave.wave_sampling": 1}, {"slave.wall_k": 3e3}, {}):
            got = case_physics("obstacle", case, 1e-3, base=base).system
            assert got == teleop_system("obstacle", start_values=case, **features), (features, case)
        assert base == fresh
    bad = {"slave.wall_k": -1.0}
    with pytest.raises(ParameterError) as plain:
        case_physics("obstacle", bad, 1e-3)
    with pytest.raises(ParameterError) as based:
        case_physics("obstacle", bad, 1e-3, base=scenario_system("obstacle"))
    assert str(based.value) == str(plain.value) and "wall_k" in str(plain.value)


def test_a_field_with_one_value_in_every_case_is_that_float_and_the_others_arrays():
    """What the wrench equations get: a field all cases share as the float the scalar engine
    has (its equation then does its work once), one that differs, or that is 0.0 in some
    cases and −0.0 in others (equal, but apart to atan2), as the cases' array; nested
    fields alike. The cases' runs are run_python's either way (the tests above)."""
    from sysdesc.run.batch import _fields
    pushes = [models.ConstantWrench(fx=5.0, m=-0.0), models.ConstantWrench(fx=5.0, fy=1.0, m=0.0)]
    p = _fields(pushes)
    assert type(p.fx) is float and p.fx == 5.0 and type(p.t_off) is float
    assert list(p.fy) == [0.0, 1.0] and [np.signbit(v) for v in p.m] == [True, False]
    hands = _fields([models.Hand(k=600.0), models.Hand(k=700.0)])
    assert type(hands.trajectory.r) is float and list(hands.k) == [600.0, 700.0]
    assert np.isnan(_fields([models.ConstantWrench(fx=math.nan)] * 2).fx).all()      # NaN: not one value
    # a branch on what every lane shares (the time, such a field) is picked once, as run_python picks it
    assert type(ARRAY_OPS.where(np.bool_(False), 2.0, -1.0)) is float and ARRAY_OPS.where(True, 2.0, 0.0) == 2.0
    assert list(ARRAY_OPS.where(np.array([True, False]), 1.0, 0.0)) == [1.0, 0.0]


def test_cases_that_differ_in_the_channels_own_modes_run_apart():
    """The channel's wave_sampling and coupling set alone (the sides left as they are) change
    what its lines do: a packet carries its period's mean, samples go unscaled. Such cases
    used to share a batch and all run with the first case's modes."""
    net = {"channel.network": 1, "channel.send_period": 5}
    cases = [net, {**net, "channel.wave_sampling": 1}, {**net, "channel.coupling": 1}, {"channel.coupling": 1},
             {"channel.delay": 0.05}]
    out = run_batch("obstacle", cases, stop_time=0.5, output_interval=EVERY)
    runs = [sysdesc.run_python("obstacle", stop_time=0.5, output_interval=EVERY, start_values=c) for c in cases]
    assert largest_difference(runs[0], runs[1]) > 0 and largest_difference(runs[0], runs[2]) > 0
    for result, ref in zip(out, runs):
        assert largest_difference(result, ref) == 0.0


def test_delays_beyond_any_run_are_the_scalar_engines_too():
    """Delays of 1e16 to 1e300 s, constant, in a profile or drawn, used to overflow int64 and
    fail the whole batch, or come out negative: each case is run_python's."""
    net = {"channel.network": 1}
    cases = [{"channel.delay": 1e16}, {"channel.delay_profile": "0 1e17; 0.1 0"}, {"channel.jitter": 1e300},
             {**net, "channel.jitter_model": 2, "channel.jitter_mean": 1e17},
             {**net, "channel.jitter_model": 1, "channel.jitter_std": 1e17},
             {**net, "channel.receiver": 1, "channel.playout_delay": 1e300}]
    out = run_batch("free_space", cases, stop_time=0.2, output_interval=EVERY)
    for case, result in zip(cases, out):
        ref = sysdesc.run_python("free_space", stop_time=0.2, output_interval=EVERY, start_values=case)
        assert largest_difference(result, ref) == 0.0, case
        assert (result["channel.delay_to_slave"] >= 0).all()


def test_rows_observed_by_the_next_step_are_the_scalar_engines(monkeypatch):
    """Without the remedies, a row is made by the step after it (advance_observed) from what
    the lines held at its time; the last row by observe. Recorded every step and every 7,
    with three substeps on both sides (one part): each case is run_python's, bit for bit."""
    from sysdesc.run import batch
    observed = []
    step = batch._Batch.step

    def watched(self, k, wave, line_out, observe=False):
        observed.append(observe)
        return step(self, k, wave, line_out, observe)
    monkeypatch.setattr(batch._Batch, "step", watched)
    cases = [{"channel.delay": 0.004}, {"master.max_internal_step": 4e-4, "slave.max_internal_step": 4e-4,
                                        "channel.delay": 0.02}]
    for every in (None, 0.007):
        observed.clear()
        for case, result in zip(cases[:1], run_batch("obstacle", cases[:1], stop_time=0.1, output_interval=every)):
            ref = sysdesc.run_python("obstacle", stop_time=0.1, output_interval=every, start_values=case)
            assert largest_difference(result, ref) == 0.0, (case, every)
        assert observed.count(True) == (100 if every is None else 15)      # rows 0 … of all but the last
    result = run_batch("obstacle", cases[1:], stop_time=0.1, output_interval=0.007)[0]
    ref = sysdesc.run_python("obstacle", stop_time=0.1, output_interval=0.007, start_values=cases[1])
    assert largest_difference(result, ref) == 0.0


def test_each_cases_metadata_is_the_scalar_engines():
    """Everything a case's metadata says but the engine's own (its name, the batch, its
    times, the case's start values) is what run_python records for the same run: constant,
    profiled and jittered delays, −0.0 s, a side's parameter and the remedies, some cases
    sharing the settings the batch makes once for all (sides, channel configurations)."""
    own = {"engine", "batch_size", "batch_wall_time", "wall_time", "real_time_factor", "start_values"}
    cases = [{"channel.delay": 0.05}, {"channel.delay": -0.0, "master.b": 3.0, "slave.b": 3.0},
             {"channel.delay": 0.0, "master.b": 3.0, "slave.b": 3.0}, {"channel.delay": 0.05, "master.b": 3},
             {"channel.delay_profile": "0 0.05; 0.1 0.02"}, {"channel.jitter": 0.02, "channel.seed": 3}]
    for features in ({}, {"drift_compensation": True}):
        for case, result in zip(cases, run_batch("obstacle", cases, stop_time=0.2, output_interval=EVERY, **features)):
            ref = sysdesc.run_python("obstacle", stop_time=0.2, output_interval=EVERY, start_values=case, **features)
            assert {k: v for k, v in result.meta.items() if k not in own} == \
                {k: v for k, v in ref.meta.items() if k not in own}, (case, features)
            assert largest_difference(result, ref) == 0.0
    assert repr(run_batch("obstacle", cases[1:2], stop_time=0.01)[0].meta["parameters"]["channel"]["delay"]) == "-0.0"


def test_a_sides_key_tells_apart_what_builds_another_side():
    """Values equal under == yet not the same side's: −0.0 and 0.0, 1 and 1.0 and True."""
    from sysdesc.run.batch import _values_key
    keys = {_values_key({"x": v, "y": 2.0}) for v in (0.0, -0.0, 1, 1.0, True)}
    assert len(keys) == 5 and _values_key({"x": -0.0}) == _values_key({"x": -0.0})


def test_a_wrench_of_the_same_floats_is_the_same_lanes_and_no_other():
    """The stacked wrench hands the same lanes again while every group's wrench is the same
    floats (a constant push, no contact), and new ones when it changes, −0.0 to 0.0 included:
    each lane is its model's own wrench, sign of zero too."""
    from master_slave.models import ConstantWrench, NoContact
    from sysdesc.run.batch import _lanes_wrench
    ops = [ConstantWrench(fx=-0.0, fy=2.0, t_on=0.1, t_off=0.3)] * 2
    wrench = _lanes_wrench([(slice(0, 2), ops), (slice(2, 4), [NoContact()] * 2)], 4)
    pose = twist = [np.zeros(4)] * 3
    seen = []
    for t in (0.0, 0.05, 0.2, 0.25, 0.3):
        got = wrench(t, pose, twist)
        seen.append(got)
        expected = [ops[0].wrench(t, None, None)] * 2 + [NoContact().wrench(t, None, None)] * 2
        for lane, w in enumerate(expected):
            assert [float(c[lane]) for c in got] == list(w)
            assert [np.signbit(c[lane]) for c in got] == [np.signbit(v) for v in w]
    assert seen[1] is seen[0] and seen[3] is seen[2] and seen[2] is not seen[1] and seen[4] is not seen[3]
    assert np.signbit(seen[2][0][0]) and not np.signbit(seen[4][0][0])      # −0.0 pushed, +0.0 after
