"""SSP archives: schema, round trip, other engines on the same archive, and the
orchestrator's algorithms, transport delays, multi-rate and decimation."""

import zipfile

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd as fmpy_read_ssd
from fmpy.ssp.ssd import read_ssv
from fmpy.ssp.simulation import simulate_ssp

from sysdesc import COLUMNS, ChannelConfig, run_python
from sysdesc import simulate
from sysdesc import SCENARIOS
from sysdesc import Package, SSPError, write_ssp
from sysdesc import Connection, System, teleop_system
from sysdesc.description.system import CHANNEL, MASTER, SLAVE


@pytest.fixture(scope="module")
def archives(fmus, tmp_path_factory):
    d = tmp_path_factory.mktemp("ssp")
    return {name: write_ssp(teleop_system(name, fmus), d / f"{name}.ssp") for name in SCENARIOS}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_archive_follows_the_schema_and_round_trips(archives, fmus, name):
    ssd = fmpy_read_ssd(str(archives[name]))        # fmpy's reader validates against the schema
    assert [c.name for c in ssd.system.elements] == [MASTER, CHANNEL, SLAVE]
    names = zipfile.ZipFile(archives[name]).namelist()
    assert {"SystemStructure.ssd", "resources/MasterSide.fmu", "resources/SlaveSide.fmu",
            "resources/Channel.fmu", "resources/parameters.ssv"} <= set(names)
    original = teleop_system(name, fmus)
    with Package(archives[name]) as pkg:
        assert pkg.step == 1e-3
        assert pkg.system.connections == original.connections
        assert [c.parameters for c in pkg.system.components] == [c.parameters for c in original.components]
        assert pkg.system.outputs == original.outputs
        assert (pkg.system.start_time, pkg.system.stop_time) == (0.0, SCENARIOS[name].stop_time)


@pytest.mark.parametrize("name", ["obstacle", "handle"])
def test_fmpy_simulate_ssp_agrees(archives, name):
    """fmpy.ssp.simulate_ssp on the archive as it is, with its parameter file. fmpy labels
    the values after the step from t_k with t_k, so its row k is the engine's row k + 1."""
    ssp = str(archives[name])
    got = simulate_ssp(ssp, stop_time=SCENARIOS[name].stop_time, step_size=1e-3,
                       parameter_set=read_ssv(ssp, resource="resources/parameters.ssv"))
    ref = run_python(name)
    m = min(len(got), len(ref["time"]) - 1)
    assert m == len(ref["time"]) - 1          # every step compared: fmpy gave a row for each
    for column in COLUMNS[1:]:
        np.testing.assert_allclose(got[column][:m], ref[column][1:m + 1], rtol=0, atol=1e-9, err_msg=column)


@pytest.mark.parametrize("name", ["free_space", "bolt"])
def test_libcosim_from_ssp_file_agrees(archives, name):
    pytest.importorskip("libcosimpy")
    from engines import run_libcosim_ssp
    got = run_libcosim_ssp(archives[name], COLUMNS[1:], 1e-3, SCENARIOS[name].stop_time)
    ref = run_python(name)
    for column, values in got.items():
        np.testing.assert_allclose(values, ref[column][1:], rtol=0, atol=1e-9, err_msg=column)


def test_orchestrator_on_the_archive_agrees(archives):
    with Package(archives["bolt"]) as pkg:
        got = simulate(pkg.system, pkg.step)
    np.testing.assert_allclose(got.data, run_python("bolt").data, rtol=0, atol=1e-9)


def direct_system(fmus, delay):
    """Master and slave wired to each other without the channel FMU: the orchestrator's
    transport delay carries the waves."""
    full = teleop_system("obstacle", fmus)
    comps = [full.component(MASTER), full.component(SLAVE)]
    conns = [Connection(MASTER, f"s_out_{c}", SLAVE, f"s_in_{c}", delay) for c in ("x", "y", "theta")]
    conns += [Connection(SLAVE, f"s_out_{c}", MASTER, f"s_in_{c}", delay) for c in ("x", "y", "theta")]
    outputs = {k: v for k, v in full.outputs.items() if v[0] != CHANNEL}
    return System(comps, conns, outputs, 0.0, 6.0, "obstacle-direct")


def test_transport_delay_replaces_the_channel(fmus, tmp_path):
    """A FIFO of 200 steps on a direct connection is the channel's 0.2 s: the same motion to
    the last bit, and the delay survives a trip through an SSP file."""
    system = direct_system(fmus, 0.2)
    path = write_ssp(system, tmp_path / "direct.ssp")
    with Package(path) as pkg:
        assert [c.delay for c in pkg.system.connections] == [0.2] * 6
        got = simulate(pkg.system, 1e-3)
    ref = run_python("obstacle")
    for column in got.names[1:]:
        np.testing.assert_allclose(got[column], ref[column], rtol=0, atol=1e-9, err_msg=column)
    d = got.meta["connections"][0]
    assert (d["delay"], d["delay_steps"], d["exchange_latency_steps"], d["total_steps"]) == (0.2, 200, 0, 200)


def test_gauss_seidel_shortens_the_forward_path_by_its_latency(fmus):
    """Gauss–Seidel hands master → channel → slave the outputs of the step just taken: each
    of the two connections is one step shorter, so the first wave reaches the slave for the
    step from t_199 (Jacobi: t_201)."""
    r = simulate(teleop_system("free_space", fmus), stop_time=0.5, algorithm="gauss-seidel")
    x = r["slave.ee_x"]
    assert np.all(x[:200] == x[0]) and x[200] != x[0]
    lat = {(c["from"].split(".")[0], c["to"].split(".")[0]): c["exchange_latency_steps"] for c in r.meta["connections"]}
    assert lat[(MASTER, CHANNEL)] == -1 and lat[(CHANNEL, SLAVE)] == -1
    assert lat[(SLAVE, CHANNEL)] == 0 and lat[(CHANNEL, MASTER)] == 0
    assert r.meta["algorithm"] == "gauss-seidel"


def test_multi_rate_holds_outputs_between_steps(fmus):
    system = teleop_system("free_space", fmus)
    system.component(SLAVE).step_multiple = 2
    r = simulate(system, stop_time=0.6)
    x = r["slave.ee_x"]
    moving = np.flatnonzero(np.diff(x))
    assert len(moving) > 50 and np.all(moving % 2 == 1)     # changes only at its own points
    assert r.meta["step_multiples"] == {MASTER: 1, CHANNEL: 1, SLAVE: 2}
    assert abs(x[-1] - run_python("free_space", stop_time=0.6)["slave.ee_x"][-1]) < 0.01


def test_output_interval_decimates(fmus):
    full = simulate(teleop_system("bolt", fmus), stop_time=0.5)
    every = simulate(teleop_system("bolt", fmus), stop_time=0.5, output_interval=0.01)
    assert every.data.shape[0] == 51
    np.testing.assert_array_equal(every.data, full.data[::10])
    py = run_python("bolt", stop_time=0.5, output_interval=0.01)
    np.testing.assert_allclose(py.data, every.data, rtol=0, atol=1e-9)


def test_varying_delay_written_to_the_archive(fmus, tmp_path):
    config = ChannelConfig(profile=((0.0, 0.05), (0.4, 0.25)), jitter=0.005, seed=2)
    path = write_ssp(teleop_system("obstacle", fmus, config), tmp_path / "vary.ssp")
    with Package(path) as pkg:
        assert pkg.system.component(CHANNEL).parameters["delay_profile"]
        got = simulate(pkg.system, 1e-3, stop_time=0.8)
    np.testing.assert_allclose(got.data, run_python("obstacle", stop_time=0.8, channel=config).data, rtol=0, atol=1e-9)


@pytest.mark.parametrize("step", [0, -1e-3, float("nan"), True, "x"])
def test_write_ssp_refuses_a_step_its_reader_would(fmus, tmp_path, step):
    """An archive of a step that is not a positive number of seconds was written, and then
    refused by Package and by `teleop run`: it is refused before, and nothing is written."""
    with pytest.raises(SSPError, match="the step must be a positive number of seconds"):
        write_ssp(teleop_system("bolt", fmus), tmp_path / "a.ssp", step=step)
    assert not (tmp_path / "a.ssp").exists()
    with pytest.raises(SSPError, match="needs a System"):
        write_ssp("bolt", tmp_path / "a.ssp")
