"""Issue 12 §6 on the FMUs: every remedy is a parameter of the Channel or side FMUs, means
the same on both engines, and survives the SSP round trip.

The second method each test asserts against is the other engine: the in-process engine
(``run_python``) and the FMUs on fmpy (``simulate``) are given the same keyword arguments and
must give the same numbers, bit for bit.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import sysdesc
import sysdesc.run.orchestrator
from channel import ChannelConfig, NetworkConfig
from fmus.parameters import PARAMETERS, network_config
from sysdesc.description.system import COLUMNS, remedies_of

# a lossy, jittery network with a playout buffer: every part of the packet model working
LOSSY = NetworkConfig(delay=0.03, jitter="ar1", jitter_std=0.01, correlation_time=0.02, loss="gilbert_elliott",
                      p_good_bad=0.05, p_bad_good=0.3, loss_good=0.02, loss_bad=0.6, receiver="playout",
                      playout_delay=0.04, seed=5)
PROFILE = ChannelConfig(profile=((0.0, 0.02), (0.2, 0.08), (0.4, 0.03)))


def both(scenario, fmus, stop_time, step_size=1e-3, channel=None, **remedies):
    """(in-process result, FMU result) of the same scenario with the same remedies."""
    python = sysdesc.run_python(scenario, stop_time=stop_time, step_size=step_size, channel=channel, **remedies)
    system = sysdesc.teleop_system(scenario, fmus, channel, **remedies)
    return python, sysdesc.simulate(system, step_size=step_size, stop_time=stop_time)


def assert_same(python, fmu, skip=()):
    assert python.names == fmu.names
    for name in python.names:
        if name not in skip:
            np.testing.assert_array_equal(fmu[name], python[name], err_msg=name)


def test_a_lost_sample_is_counted_held_or_zeroed_as_the_missing_policy_says(fmus):
    """With no jitter each lost packet leaves one step without a fresh sample, d steps after it
    was sent (d the delay of every fresh sample): the output holds the last sample then, or
    under ``missing="zero"`` gives zero, and the column of that policy counts it; the other
    stays 0. Both policies see the same losses (the same seed), on both engines."""
    runs = {}
    for missing in ("hold", "zero"):
        net = NetworkConfig(delay=0.02, loss="bernoulli", loss_probability=0.1, missing=missing, seed=3)
        python, fmu = both("obstacle", fmus, 0.5, network=net)
        assert_same(python, fmu)
        runs[missing] = python
    hold, zero = runs["hold"], runs["zero"]
    assert (hold["channel.zeroed_to_slave"] == 0).all() and (zero["channel.held_to_slave"] == 0).all()
    np.testing.assert_array_equal(zero["channel.zeroed_to_master"], hold["channel.held_to_master"])
    for way in ("slave", "master"):
        # the delay of a fresh sample; a zeroed step's column is the age of the last one
        d = int(np.bincount(np.rint(zero[f"channel.delay_to_{way}"][100:] / 1e-3).astype(int)).argmax())
        lost, zeroed = zero[f"channel.lost_to_{way}"], zero[f"channel.zeroed_to_{way}"]
        assert lost[-1] > 20 and np.abs(zeroed[d:] - lost[:-d]).max() <= 1


def test_a_lossy_jittery_network_with_a_playout_buffer_is_the_same_on_both_engines(fmus):
    python, fmu = both("obstacle", fmus, 0.4, network=LOSSY)
    assert python.names[len(COLUMNS):] == tuple(f"channel.{c}_to_{d}" for d in ("slave", "master")
                                                for c in ("sent", "lost", "late", "held", "zeroed"))
    assert_same(python, fmu)
    assert fmu["channel.lost_to_slave"][-1] > 0 and fmu["channel.late_to_master"][-1] > 0


def test_a_trace_file_and_the_trace_parameter_replay_the_same_packets(fmus, tmp_path):
    path = tmp_path / "trace.csv"
    path.write_text("send_time,delay\n0.0,0.02\n0.05,\n0.1,0.04\n0.2,0.01\n")
    python, fmu = both("free_space", fmus, 0.3, network=NetworkConfig(trace=str(path)))
    assert_same(python, fmu)
    system = sysdesc.teleop_system("free_space", fmus, network=NetworkConfig(trace=str(path)))
    assert system.component("channel").parameters["trace"] == "0.0 0.02; 0.05; 0.1 0.04; 0.2 0.01"
    assert fmu["channel.lost_to_slave"][-1] == 50       # the 50 packets sent in [0.05, 0.1)


def test_averaged_wave_sampling_at_a_long_step_is_the_same_on_both_engines(fmus):
    python, fmu = both("obstacle", fmus, 0.5, step_size=0.01, wave_sampling="average")
    assert python.names == COLUMNS
    assert_same(python, fmu)


def test_drift_compensation_under_a_delay_profile_is_the_same_on_both_engines(fmus):
    python, fmu = both("free_space", fmus, 0.5, channel=PROFILE, wave_sampling="average", drift_compensation=True)
    assert python.names == COLUMNS + ("slave.tank_energy",)
    assert_same(python, fmu)
    # the tank moved: the compensation ran on the payload the channel carried
    assert np.ptp(fmu["slave.tank_energy"]) > 0


def test_power_coupling_is_the_same_on_both_engines_but_for_the_channel_energy(fmus):
    python, fmu = both("free_space", fmus, 0.5, coupling="power")
    assert_same(python, fmu, skip=("channel.energy",))
    # run_python's channel.energy under power coupling is ∫(P_master + P_slave) dt, the sum of
    # the sides' port energies; the Channel FMU cannot see them (see the report)
    np.testing.assert_array_equal(python["channel.energy"], fmu["master.energy_port"] + fmu["slave.energy_port"])


def test_the_ssp_round_trip_keeps_every_remedy_and_its_numbers(fmus, tmp_path):
    path = tmp_path / "trace.csv"
    path.write_text("0.0,0.02\n0.05,\n0.1,0.03\n")
    remedies = dict(network=NetworkConfig(trace=str(path), send_period=2, loss="bernoulli", loss_probability=0.1,
                                          in_order=True, missing="zero", seed=3),
                    wave_sampling="average", drift_compensation=dict(gain=3.0, drift_time=0.5))
    system = sysdesc.teleop_system("obstacle", fmus, **remedies)
    archive = sysdesc.write_ssp(system, tmp_path / "remedies.ssp")
    with sysdesc.Package(archive) as pkg:
        for comp in system.components:
            assert pkg.system.component(comp.name).parameters == comp.parameters
        assert set(pkg.system.connections) == set(system.connections)
        assert pkg.system.outputs == system.outputs
        assert remedies_of(pkg.system)["network"] == remedies_of(system)["network"]
        again = sysdesc.simulate(pkg.system, stop_time=0.3)
    assert_same(sysdesc.simulate(system, stop_time=0.3), again)
    assert_same(sysdesc.run_python("obstacle", stop_time=0.3, **remedies), again)


def test_the_default_system_is_the_one_of_today():
    system = sysdesc.teleop_system("obstacle")
    plain = sysdesc.teleop_system("obstacle", network=None, wave_sampling="end", drift_compensation=None,
                                  coupling="wave")
    assert tuple(system.outputs) == COLUMNS[1:] == tuple(plain.outputs)
    assert [c.parameters for c in system.components] == [c.parameters for c in plain.components]
    assert not any("payload" in c.start_var for c in system.connections)
    assert remedies_of(system) is None


def test_every_network_setting_is_a_channel_parameter():
    names = {p.name for p in PARAMETERS["Channel"]}
    renamed = {"profile": "delay_profile", "jitter": "jitter_model", "loss": "loss_model"}
    assert {renamed.get(f, f) for f in NetworkConfig.__dataclass_fields__} <= names
    # the parameters' defaults with network 1 are NetworkConfig's defaults
    values = {p.name: p.default for p in PARAMETERS["Channel"]}
    assert network_config({**values, "network": 1}) == network_config(
        {**values, **sysdesc.teleop_system("free_space", network=NetworkConfig()).component("channel").parameters})


@pytest.mark.parametrize("key,value,words", [
    ("channel.loss_probability", 1.5, ("loss_probability", "1.5", "[0, 1]")),
    ("channel.p_bad_good", -0.1, ("p_bad_good", "-0.1", "[0, 1]")),
    ("channel.send_period", 0, ("send_period", "0", "[1, 2147483647]")),
    ("channel.send_period", 1.5, ("send_period", "1.5", "[1, 2147483647]")),
    ("channel.trace", "0.1 0.02; 0.05 0.02", ("trace", "0.1 0.02; 0.05 0.02", "sorted")),
    ("channel.trace", "-0.1 0.02", ("trace", "-0.1 0.02", "≥ 0")),
    ("slave.drift_alpha", 2.0, ("drift_alpha", "2.0", "[0, 1]")),
    ("master.coupling", 2, ("coupling", "2", "[0, 1]")),
])
def test_bad_values_are_refused_naming_parameter_value_and_range(key, value, words):
    with pytest.raises(sysdesc.ParameterError) as err:
        sysdesc.teleop_system("free_space", start_values={key: value})
    text = str(err.value)
    assert "\n" not in text and all(w in text for w in words), text


@pytest.mark.parametrize("component,values,words", [
    ("channel", {"trace": "0.1 0.02; 0.05 0.02"}, ("trace", "0.1 0.02; 0.05 0.02", "must exceed")),
    ("channel", {"trace": "-0.1 0.02"}, ("trace", "-0.1 0.02", "≥ 0")),
    ("channel", {"trace": "0 0.02", "jitter_model": 1}, ("trace", "jitter_model")),
    ("slave", {"drift_tank_gate": 2.0}, ("tank_gate", "2.0")),
])
def test_the_fmus_refuse_bad_values_at_initialization(fmus, component, values, words, monkeypatch):
    """The FMU's own checks, past the description's (bound here without them, and without
    the checks simulate makes of a system's settings together): the run fails at
    initialization, and what the FMU logged names the parameter and the value. (Values out
    of a parameter's declared range: tests/test_fmu_robustness.py, BAD_VALUES.)"""
    monkeypatch.setattr(sysdesc.run.orchestrator, "complete_remedies", lambda system: system)
    monkeypatch.setattr(sysdesc.run.scaffold, "check_sides", lambda system, h: None)
    system = sysdesc.teleop_system("free_space", fmus, network=NetworkConfig(), wave_sampling="average",
                                   drift_compensation=True)
    system.component(component).parameters.update(values)
    with pytest.raises(sysdesc.ComponentFailure) as err:
        sysdesc.simulate(system, stop_time=0.01)
    text = str(err.value)
    assert "exitInitializationMode" in text and all(w in text for w in words), text


def test_settings_the_physics_refuses_together_are_refused_by_both_engines():
    """tank_gate < tank_max is one check of two parameters, made when the side is built."""
    with pytest.raises(sysdesc.ParameterError, match="tank_gate"):
        sysdesc.teleop_system("free_space", wave_sampling="average", drift_compensation=True,
                              start_values={"slave.drift_tank_gate": 2.0})
    with pytest.raises(sysdesc.InputError, match="tank_gate"):
        sysdesc.run_python("free_space", stop_time=0.01, wave_sampling="average",
                           start_values={"slave.drift_compensation": 1, "slave.drift_tank_gate": 2.0})


def test_no_payload_yet_is_a_zero_flag_on_the_fmus_and_none_in_process(fmus):
    """Under a 0.05 s delay the first payload reaches the slave at t = 0.05 s: before, the
    Channel's payload_out_valid is 0 (the in-process line's payload_out None), after, 1 with
    the time the master sent it. Every payload output is finite, for importers that refuse NaN."""
    system = sysdesc.teleop_system("free_space", fmus, ChannelConfig(delay=0.05), wave_sampling="average",
                                   drift_compensation=True)
    for name in ("payload_out_0", "payload_out_valid"):
        system.outputs[f"channel.{name}"] = ("channel", name)
    r = sysdesc.simulate(system, stop_time=0.1)
    t, sent, valid = r["time"], r["channel.payload_out_0"], r["channel.payload_out_valid"]
    before = t < 0.05 - 1e-12
    assert (valid[before] == 0).all() and (valid[~before] == 1).all() and (sent[before] == 0).all()
    np.testing.assert_allclose(sent[~before], t[~before] - 0.05, atol=1e-12)


def test_without_remedies_the_master_sends_no_payload(fmus):
    system = sysdesc.teleop_system("free_space", fmus)
    system.outputs["master.payload_valid"] = ("master", "payload_valid")
    assert (sysdesc.simulate(system, stop_time=0.01)["master.payload_valid"] == 0).all()


def test_the_remedies_run_after_another_fmpy_user_removed_its_copy_of_the_physics(fmus):
    """fmpy.simulate_fmu extracts a SlaveSide, imports its bundled physics and deletes the
    files; the remedies' steps, generated from those sources, must already exist. In a fresh
    process, so that nothing was generated before."""
    code = f"""
import fmpy, numpy as np, sysdesc
fmus = {({k: str(v) for k, v in fmus.items()})!r}
fmpy.simulate_fmu(fmus["SlaveSide"], stop_time=0.01, step_size=1e-3)
for kw in (dict(coupling="power"), dict(wave_sampling="average", drift_compensation=True)):
    fmu = sysdesc.simulate(sysdesc.teleop_system("free_space", fmus, **kw), stop_time=0.05)
    py = sysdesc.run_python("free_space", stop_time=0.05, **kw)
    skip = ("channel.energy",) if kw.get("coupling") else ()
    assert all(np.array_equal(fmu[n], py[n]) for n in py.names if n not in skip)
print("ok")
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stdout.strip().endswith("ok"), done.stderr[-3000:]


def test_start_values_alone_turn_a_remedy_on_in_both_engines(fmus):
    """The system's parameters are the one source: set by start values, not keywords, the
    remedies run the same (without their extra columns)."""
    values = {"master.wave_sampling": 1, "channel.wave_sampling": 1, "slave.wave_sampling": 1}
    python = sysdesc.run_python("obstacle", stop_time=0.3, start_values=values)
    fmu = sysdesc.simulate(sysdesc.teleop_system("obstacle", fmus, start_values=values), stop_time=0.3)
    assert_same(python, fmu)
    keyword = sysdesc.run_python("obstacle", stop_time=0.3, wave_sampling="average")
    assert_same(keyword, fmu)
    # the slave moves on the master's waves, which the sampling changed
    assert not np.array_equal(python["slave.ee_x"], sysdesc.run_python("obstacle", stop_time=0.3)["slave.ee_x"])


def test_compensation_alone_runs_the_same_on_both_engines(fmus):
    import numpy as np

    import sysdesc
    from channel import ChannelConfig
    profile = ChannelConfig(profile=((0.0, 0.05), (0.5, 0.3)))
    kw = dict(drift_compensation=True)
    fmu = sysdesc.simulate(sysdesc.teleop_system("free_space", fmus, profile, **kw), stop_time=0.8)
    py = sysdesc.run_python("free_space", stop_time=0.8, channel=profile, **kw)
    assert fmu.names == py.names and "slave.tank_energy" in py.names
    np.testing.assert_array_equal(fmu.data, py.data)


def test_remedies_by_start_values_alone_run_the_same_on_both_engines(fmus):
    """Setting the slave's compensation as a start value (as a sweep does) completes the rest
    — the master sends its payload, the channel carries it and connects it — on both engines."""
    import numpy as np

    import sysdesc
    sv = {"channel.delay_profile": "0.0 0.05; 0.5 0.3", "slave.drift_compensation": 1,
          "master.wave_sampling": 1, "slave.wave_sampling": 1}
    fmu = sysdesc.simulate(sysdesc.teleop_system("free_space", fmus), stop_time=0.8, start_values=sv)
    py = sysdesc.run_python("free_space", stop_time=0.8, start_values=sv)
    assert fmu.names == py.names and "slave.tank_energy" in py.names
    np.testing.assert_array_equal(fmu.data, py.data)
    ref = sysdesc.run_python("free_space", stop_time=0.8, wave_sampling="average", drift_compensation=True,
                             channel=sysdesc.ChannelConfig(profile=((0.0, 0.05), (0.5, 0.3))))
    np.testing.assert_array_equal(py.data, ref.data)
    with pytest.raises(sysdesc.ParameterError, match="both sides must have the same wave_sampling"):
        sysdesc.teleop_system("free_space", start_values={"master.wave_sampling": 1})


def test_power_coupling_is_flagged_not_passive_on_both_engines(fmus):
    """Under power coupling the energy in transit is what the ports put in; it goes negative
    at once, and the sweep's passive flag says so whichever engine ran."""
    import sysdesc
    py = sysdesc.run_python("obstacle", stop_time=1.0, coupling="power")
    fmu = sysdesc.simulate(sysdesc.teleop_system("obstacle", fmus, coupling="power"), stop_time=1.0)
    for r in (py, fmu):
        m = sysdesc.metrics(r)
        assert m["passive"] is False and m["channel_energy_min"] < 0
    assert sysdesc.metrics(py)["channel_energy_min"] == sysdesc.metrics(fmu)["channel_energy_min"]
    wave = sysdesc.metrics(sysdesc.run_python("obstacle", stop_time=1.0))
    assert wave["passive"] is True


def test_the_sidecar_counts_the_packets(fmus, tmp_path):
    import json

    import sysdesc
    from channel import NetworkConfig
    net = NetworkConfig(loss="bernoulli", loss_probability=0.1, seed=4)
    sysdesc.run_python("free_space", stop_time=1.0, network=net, out=tmp_path / "p.csv")
    sysdesc.simulate(sysdesc.teleop_system("free_space", fmus, network=net), stop_time=1.0, out=tmp_path / "f.csv")
    for name in ("p", "f"):
        meta = json.loads((tmp_path / f"{name}.json").read_text())
        data = sysdesc.read_result(tmp_path / f"{name}.csv")
        assert meta["packets"]["lost_to_slave"] == data["channel.lost_to_slave"][-1] > 0
        assert meta["packets"]["sent_to_master"] == 1000


def test_gauss_seidel_with_remedies_differs_only_by_the_sample_the_slave_holds(fmus):
    """In Gauss–Seidel order with a remedy on, every column is the same on both engines but
    channel.energy: the in-process engine leaves out h·½|s|² of the wave the slave already
    holds, which the channel FMU (blind to the importer's order) still books as in transit."""
    kw = dict(wave_sampling="average", drift_compensation=True)
    python = sysdesc.run_python("obstacle", stop_time=0.4, algorithm="gauss-seidel", **kw)
    system = sysdesc.teleop_system("obstacle", fmus, **kw)
    held = [f"channel.s_out_slave_{c}" for c in ("x", "y", "theta")]
    system.outputs.update((name, tuple(name.split(".", 1))) for name in held)
    fmu = sysdesc.simulate(system, stop_time=0.4, algorithm="gauss-seidel")
    for name in python.names:
        if name != "channel.energy":
            np.testing.assert_array_equal(fmu[name], python[name], err_msg=name)
    o = [fmu[name] for name in held]
    h = 1e-3
    np.testing.assert_array_equal(python["channel.energy"],
                                  fmu["channel.energy"] - 0.5 * h * (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]))
    assert np.max(fmu["channel.energy"] - python["channel.energy"]) > 0.0
