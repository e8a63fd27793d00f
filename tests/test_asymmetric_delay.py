"""Different delays each way, T₁ from master to slave and T₂ back (docs/model.md §6: MODEL
§5's s⁻_slave(t) = s⁺_master(t − T₁), s⁻_master(t) = s⁺_slave(t − T₂)): the channel's
``delay_back``, on every engine, and what causality says it must do."""

import numpy as np
import pytest

import sysdesc
from channel import ChannelConfig, NetworkConfig
from sysdesc.run.batch import run_batch

H = 1e-3
T1, T2 = 0.05, 0.15
ASYM = {"channel.delay": T1, "channel.delay_back": T2}


def run(start_values, stop=0.5, **kw):
    return sysdesc.run_python("free_space", stop_time=stop, start_values=start_values, **kw)


def side(r, role):
    return np.column_stack([r[c] for c in r.names if c.startswith(role + ".")])


def test_each_way_has_its_own_delay():
    """The delay columns and the metadata give T₁ to the slave and T₂ to the master, in whole
    steps of h; nothing arrives before its delay."""
    r = run(ASYM)
    t, to_slave, to_master = r["time"], r["channel.delay_to_slave"], r["channel.delay_to_master"]
    assert set(np.round(to_slave[t >= T1] / H)) == {50} and set(np.round(to_master[t >= T2] / H)) == {150}
    e2e = r.meta["end_to_end_delay"]
    assert (e2e["to_slave_steps"], e2e["to_master_steps"]) == (50, 150)
    assert e2e["to_slave_seconds"] == pytest.approx(T1) and e2e["to_master_seconds"] == pytest.approx(T2)
    ch = r.meta["channel"]
    assert ch["delay"] == T1 and ch["delay_back"] == T2 and ch["delay_back_steps"] == 150
    m = sysdesc.metrics(r)                     # a sweep's metrics: the delay each way the waves arrived with
    assert m["delay_used"] == pytest.approx(T1) and m["delay_back_used"] == pytest.approx(T2)
    # the default, and a negative delay_back (the FMU's "unset"), are the symmetric channel, bit for bit
    same = run({"channel.delay": T1})
    np.testing.assert_array_equal(run({"channel.delay": T1, "channel.delay_back": -1.0}).data, same.data)
    assert "delay_back" not in same.meta["channel"] and "configured_back" not in same.meta["end_to_end_delay"]


def test_causality_each_side_sees_the_other_only_after_its_delay():
    """At rest a side sends s⁺ = σ(F_kv + b v_M)/√(2b) = 0, so nothing comes back before the
    master's first wave has gone to the slave (T₁) and the slave's answer has come back (T₂):
    the master runs as with no return at all until T₁ + T₂, and the slave, which hears the
    master after T₁, as under a symmetric T₁ until the master's answer to a return after
    T₁ could differ, T₁ + T₁ + T₁ (the symmetric master first hears back at 2T₁)."""
    asym = run(ASYM)
    never_back = run({"channel.delay": T1, "channel.delay_back": 100.0})
    symmetric = run({"channel.delay": T1})
    t = asym["time"]
    before = t < T1 + T2
    np.testing.assert_array_equal(side(asym, "master")[before], side(never_back, "master")[before])
    assert not np.array_equal(side(asym, "master"), side(never_back, "master"))      # the return does arrive
    early = t < 3 * T1
    np.testing.assert_array_equal(side(asym, "slave")[early], side(symmetric, "slave")[early])
    assert not np.array_equal(side(asym, "slave"), side(symmetric, "slave"))
    # the slave stands still until the master's first wave reaches it
    assert np.all(asym["slave.ee_x"][t < T1] == asym["slave.ee_x"][0]) and asym["slave.ee_x"][-1] > 1.0


def test_the_channel_stays_passive_and_each_balance_closes():
    r = run(ASYM, stop=3.0, output_interval=0.01)
    assert r["channel.energy"].min() >= 0.0
    for role, work in (("master", "work_op"), ("slave", "work_env")):
        residual = (r[f"{role}.energy_stored"] - r[f"{role}.energy_stored"][0]
                    - (r[f"{role}.{work}"] - r[f"{role}.energy_port"] - r[f"{role}.energy_dissipated"]))
        assert np.max(np.abs(residual)) < 1e-6


@pytest.mark.parametrize("extra", [{}, {"channel.jitter": 0.01, "channel.seed": 2},
                                   {"channel.network": 1, "channel.send_period": 2}])
def test_the_fmus_and_the_batch_run_what_the_in_process_engine_runs(fmus, extra):
    values = {**ASYM, **extra}
    ref = run(values, stop=0.4)
    system = sysdesc.teleop_system("free_space", fmus, start_values=values)
    np.testing.assert_array_equal(sysdesc.simulate(system, step_size=H, stop_time=0.4).data, ref.data)
    batched = run_batch("free_space", [values, {"channel.delay": T1}], stop_time=0.4)
    assert np.max(np.abs(batched[0].data - ref.data)) <= 1e-12
    assert np.max(np.abs(batched[1].data - run({"channel.delay": T1}, stop=0.4).data)) <= 1e-12


def test_what_makes_no_sense_is_refused():
    with pytest.raises(ValueError, match="the profile gives both directions' delay"):
        ChannelConfig(profile=((0.0, 0.1), (1.0, 0.2)), delay_back=0.3)
    with pytest.raises(ValueError, match="delay_back must be a non-negative number"):
        ChannelConfig(delay_back=-0.1)
    with pytest.raises(ValueError, match="delay_back must be a non-negative number"):
        ChannelConfig(delay_back=10**400)                     # no OverflowError from an int beyond floats
    with pytest.raises(sysdesc.ParameterError, match="channel.delay_back is a finite Real"):
        run({"channel.delay_back": 10**400})
    # −0 s is 0 s, in the record too
    assert ChannelConfig(delay=-0.0, delay_back=-0.0).describe(H)["delay_back"] == 0.0
    assert str(ChannelConfig(delay=-0.0).describe(H)["delay"]) == "0.0"
    assert str(run({"channel.delay": -0.0}, stop=0.01).meta["end_to_end_delay"]["configured"]) == "0.0"
    with pytest.raises(ValueError, match="would go unused"):
        NetworkConfig(trace="t.csv", delay_back=0.3)
    with pytest.raises(sysdesc.ParameterError, match="the profile gives both"):
        sysdesc.teleop_system("free_space", start_values={**ASYM, "channel.delay_profile": "0 0.1; 1 0.2"})
    with pytest.raises(sysdesc.ParameterError, match="would go unused"):
        sysdesc.teleop_system("free_space", start_values={**ASYM, "channel.network": 1, "channel.trace": "0 0.1; 1 0.2"})


def test_the_figure_and_an_archive_say_it(fmus, tmp_path):
    r = run(ASYM, stop=0.3, output_interval=0.01)
    assert "delay 0.05 s to the slave, 0.15 s to the master (engine" in sysdesc.plot_result(r)._suptitle.get_text()
    path = sysdesc.write_ssp(sysdesc.teleop_system("free_space", fmus, start_values=ASYM), tmp_path / "a.ssp")
    with sysdesc.Package(path) as pkg:
        assert pkg.system.component("channel").parameters["delay_back"] == T2
        np.testing.assert_array_equal(sysdesc.simulate(pkg.system, step_size=H, stop_time=0.3,
                                                       output_interval=0.01).data, r.data)
    # a system without FMUs (the in-process engine's) is no archive: one line, no file
    with pytest.raises(sysdesc.SSPError, match="component 'master' has no FMU"):
        sysdesc.write_ssp(sysdesc.teleop_system("free_space"), tmp_path / "b.ssp")
    assert not (tmp_path / "b.ssp").exists()


@pytest.mark.parametrize("key,value", [("channel.trace", "0 0.1; 1 0.2"), ("channel.loss_probability", 0.1),
                                       ("channel.send_period", 3), ("channel.receiver", 1)])
def test_a_network_setting_on_the_delay_lines_is_refused(key, value):
    """channel.network 0 runs the delay lines, which read none of the packet network's
    settings: one given there would be ignored without a word, so it is refused (its default
    is not), and runs with network 1."""
    with pytest.raises(sysdesc.ParameterError, match=f"{key} = .* is a setting of the packet network"):
        run({key: value}, stop=0.1)
    run({key: parameter_default(key)}, stop=0.1)
    run({key: value, "channel.network": 1, **({"channel.loss_model": 1} if "loss" in key else {})}, stop=0.1)


def parameter_default(key):
    from fmus.parameters import parameter
    return parameter("Channel", key.split(".", 1)[1]).default


def test_fmpy_and_libcosim_run_an_archive_with_a_delay_each_way(fmus, tmp_path):
    """Two other hosts on the same archive: fmpy.ssp (its row k is the engine's row k + 1, as
    in tests/test_ssp.py) and libcosim's from_ssp_file, each equal to run_python."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv
    from sysdesc.description.system import COLUMNS
    path = str(sysdesc.write_ssp(sysdesc.teleop_system("obstacle", fmus, start_values=ASYM), tmp_path / "a.ssp"))
    ref = sysdesc.run_python("obstacle", stop_time=1.0, start_values=ASYM)
    got = simulate_ssp(path, stop_time=1.0, step_size=H, parameter_set=read_ssv(path, resource="resources/parameters.ssv"))
    m = min(len(got), len(ref["time"]) - 1)
    assert m == len(ref["time"]) - 1          # every step compared: fmpy gave a row for each
    for column in COLUMNS[1:]:
        np.testing.assert_allclose(got[column][:m], ref[column][1:m + 1], rtol=0, atol=1e-9, err_msg=column)
    pytest.importorskip("libcosimpy")
    from engines import run_libcosim_ssp
    for column, values in run_libcosim_ssp(path, COLUMNS[1:], H, 1.0).items():
        np.testing.assert_allclose(values, ref[column][1:], rtol=0, atol=1e-9, err_msg=column)
