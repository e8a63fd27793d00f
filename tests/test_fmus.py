"""The three FMUs: standard conformance, their model structure, alone and wired, state,
isolation, and in libcosim."""

import json
import math
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from channel import delay_steps
from fmus.build import build_fmus, is_current, source_digest
from master_slave import NoContact, Side
from sysdesc import ChannelConfig, run_python
from sysdesc import simulate
from sysdesc import SCENARIOS
from sysdesc import teleop_system

Q0 = (-2 * math.pi / 3, 2 * math.pi / 3, math.pi / 3)


@pytest.mark.parametrize("name", ["MasterSide", "SlaveSide", "Channel"])
def test_fmpy_validates_each_fmu(fmus, name):
    assert validate_fmu(str(fmus[name])) == []


@pytest.mark.parametrize("name", ["MasterSide", "SlaveSide", "Channel"])
def test_model_structure_declares_no_feedthrough(fmus, name):
    """Every output is listed, each with an empty dependency list: in particular the wave a
    side sends does not depend on the wave it receives, so wiring the sides through the
    channel makes no algebraic loop."""
    md = read_model_description(fmus[name])
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [u.variable for u in md.outputs] == outputs
    assert all(u.dependencies == [] for u in md.outputs)
    text = zipfile.ZipFile(fmus[name]).read("modelDescription.xml").decode()
    assert text.count('dependencies=""') == len(outputs)
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    # the step is fixed by the first doStep (README: FMUs), and the flag says so
    assert md.coSimulation.canHandleVariableCommunicationStepSize is False
    units = {u.name for u in md.unitDefinitions}
    assert all(v.unit in units for v in md.modelVariables if v.unit)


@pytest.mark.parametrize("name", ["MasterSide", "SlaveSide", "Channel"])
def test_outputs_are_declared_calculated_at_initialization(fmus, name):
    """FMI 2.0 §2.2.7: ``exact`` says an output equals its start value after initialization.
    Here they are computed from the parameters (the pose from q0, the wave from the IPC), so
    each is ``calculated``, has no start value, and is an InitialUnknown (§2.2.8)."""
    md = read_model_description(fmus[name])
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert outputs and all(v.initial == "calculated" and v.start is None for v in outputs)
    assert [u.variable for u in md.initialUnknowns] == outputs


def test_an_output_after_initialization_follows_the_parameters(fmus):
    """The premise of the test above: with q0 = (0, 0, 0) the arm lies along x, its end
    effector at a1 + a2 + a3 = 3 m (Table 1), not at the default pose's 1 m."""
    fmu, vr = _instance(fmus["MasterSide"], "m")
    fmu.setReal([vr["q0_1"], vr["q0_2"], vr["q0_3"]], [0.0, 0.0, 0.0])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    assert fmu.getReal([vr["ee_x"], vr["ee_y"]]) == pytest.approx([3.0, 0.0], abs=1e-12)
    fmu.terminate()
    fmu.freeInstance()


def test_variables_cover_the_model(fmus):
    md = {n: {v.name: v for v in read_model_description(fmus[n]).modelVariables} for n in fmus}
    m, s, c = md["MasterSide"], md["SlaveSide"], md["Channel"]
    for side, w in ((m, "op"), (s, "env")):
        for name in ["ee_x", "ee_y", "ee_theta", f"{w}_fx", f"{w}_fy", f"{w}_m", "energy_stored",
                     "energy_dissipated", "energy_port", "q1", "qd3", "mass_x", "mass_omega", "node_theta",
                     "port_fx", "port_vx", "s_out_x", "s_out_y", "s_out_theta"]:
            assert side[name].causality == "output", name
        for name in ["s_in_x", "s_in_y", "s_in_theta", "ext_fx", "ext_fy", "ext_m"]:
            assert side[name].causality == "input", name
        for name in ["arm_a1", "arm_m2", "arm_lc3", "arm_I1", "ipc_mass", "ipc_inertia", "kc_t", "kc_o", "kv_t",
                     "kv_o", "bc_t", "bc_o", "bv_t", "bv_o", "b", "q0_1", "max_internal_step"]:
            assert side[name].causality == "parameter", name
        assert side["kc_t"].unit == "N/m" and side["ee_x"].unit == "m" and side["s_out_x"].unit == "sqrt(W)"
        assert side["ee_x"].description
    assert m["operator_model"].type == "Integer" and s["environment_model"].type == "Integer"
    for name in ["wall_x", "bolt_k", "handle_r", "handle_k_theta"]:
        assert s[name].causality == "parameter"
    for name in ["hand_k", "op_wrench_fx", "op_t_off", "path_r"]:
        assert m[name].causality == "parameter"
    for name in ["delay", "delay_profile", "jitter", "seed"]:
        assert c[name].causality == "parameter"
    assert c["energy"].causality == "output" and c["s_out_slave_theta"].causality == "output"
    assert c["s_in_master_x"].causality == "input"


def test_build_is_skipped_when_current(fmus, tmp_path):
    out = fmus["MasterSide"].parent
    stamp = {p: p.stat().st_mtime_ns for p in fmus.values()}
    assert is_current(out)
    assert build_fmus(out) == fmus
    assert {p: p.stat().st_mtime_ns for p in fmus.values()} == stamp
    info = json.loads((out / "build-info.json").read_text())
    assert info["digest"] == source_digest()
    # a stale digest means a rebuild
    stale = tmp_path / "stale"
    stale.mkdir()
    for p in fmus.values():
        (stale / p.name).write_bytes(p.read_bytes())
    (stale / "build-info.json").write_text(json.dumps({**info, "digest": "0" * 64}))
    assert not is_current(stale)
    # so does an FMU damaged since the build: `teleop build` used to call it up to date
    damaged = tmp_path / "damaged"
    damaged.mkdir()
    for p in fmus.values():
        (damaged / p.name).write_bytes(p.read_bytes())
    (damaged / "build-info.json").write_text(json.dumps(info))
    assert is_current(damaged)
    (damaged / "MasterSide.fmu").write_bytes(b"junk")
    assert not is_current(damaged)


def test_master_alone_under_an_external_wrench(fmus):
    """The master side in fmpy's own simulate_fmu, no operator model, pushed through its
    external-wrench input into a line that returns nothing: the same motion as
    master_slave.Side stepped directly with that wrench."""
    h, n = 1e-3, 800
    t = np.arange(n + 1) * h
    fx, m = 8.0 * np.sin(2 * np.pi * t), 2.0 * np.cos(3 * t)
    signal = np.array(list(zip(t, fx, m)), dtype=[("time", float), ("ext_fx", float), ("ext_m", float)])
    res = simulate_fmu(fmus["MasterSide"], step_size=h, stop_time=n * h, output_interval=h,
                       start_values={"operator_model": 0}, input=signal,
                       output=["ee_x", "ee_y", "ee_theta", "s_out_x", "energy_stored", "op_fx"])
    side = Side("master", NoContact(), Q0, h)
    rows = [side.ee_pose() + (side.wave_out()[0], side.stored_energy())]
    for k in range(n):
        side.step((0.0, 0.0, 0.0), (fx[k], 0.0, m[k]))
        rows.append(side.ee_pose() + (side.wave_out()[0], side.stored_energy()))
    rows = np.array(rows)
    for j, name in enumerate(["ee_x", "ee_y", "ee_theta", "s_out_x", "energy_stored"]):
        np.testing.assert_allclose(res[name], rows[:, j], rtol=0, atol=1e-12, err_msg=name)
    assert np.ptp(res["ee_x"]) > 0.01                # it moved


@pytest.mark.parametrize("delay", [0.0104, 0.0105, 0.0004, 0.0])
def test_channel_alone_delays_by_whole_steps(fmus, delay):
    """A delay that is not a whole number of steps is rounded to the nearest step, halves
    up, and never below one step (the exchange latency): an impulse sent at t_5 comes out
    at t_{5+d}."""
    h = 1e-3
    d = {0.0104: 10, 0.0105: 11, 0.0004: 1, 0.0: 1}[delay]     # by hand
    assert delay_steps(delay, h) == d
    t = np.arange(41) * h
    pulse = np.where(np.arange(41) == 5, 1.0, 0.0)
    signal = np.array(list(zip(t, pulse)), dtype=[("time", float), ("s_in_master_y", float)])
    res = simulate_fmu(fmus["Channel"], step_size=h, stop_time=0.04, output_interval=h, input=signal,
                       start_values={"delay": delay}, output=["s_out_slave_y", "s_out_master_y", "delay_to_slave"])
    assert np.flatnonzero(res["s_out_slave_y"]).tolist() == [5 + d]
    assert res["s_out_slave_y"][5 + d] == 1.0
    assert not res["s_out_master_y"].any()
    assert res["delay_to_slave"][-1] == pytest.approx(d * h)


@pytest.mark.parametrize("back,d2", [(0.0305, 31), (-1.0, 10), (0.0, 1)])
def test_channel_alone_delays_each_way_by_its_own_steps(fmus, back, d2):
    """Under fmpy's own simulate_fmu: with delay_back set, an impulse from the slave reaches
    the master d₂ steps after it was sent and one from the master the slave d₁ = 10 steps
    after (delay 0.0104 s); delay_back negative is delay's, 0 the one step of latency."""
    h, d1 = 1e-3, 10
    t = np.arange(61) * h
    signal = np.array(list(zip(t, np.where(np.arange(61) == 5, 1.0, 0.0), np.where(np.arange(61) == 7, 1.0, 0.0))),
                      dtype=[("time", float), ("s_in_master_y", float), ("s_in_slave_y", float)])
    res = simulate_fmu(fmus["Channel"], step_size=h, stop_time=0.06, output_interval=h, input=signal,
                       start_values={"delay": 0.0104, "delay_back": back},
                       output=["s_out_slave_y", "s_out_master_y"])
    assert np.flatnonzero(res["s_out_slave_y"]).tolist() == [5 + d1]
    assert np.flatnonzero(res["s_out_master_y"]).tolist() == [7 + d2]


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_three_fmus_reproduce_the_in_process_engine(fmus, name):
    r = simulate(teleop_system(name, fmus))
    e = run_python(name)
    assert r.names == e.names and r.data.shape == e.data.shape
    np.testing.assert_allclose(r.data, e.data, rtol=0, atol=1e-9)


def test_three_fmus_reproduce_a_varying_delay(fmus):
    config = ChannelConfig(profile=((0.0, 0.05), (0.5, 0.3), (1.0, 0.02)), jitter=0.01, seed=4)
    r = simulate(teleop_system("obstacle", fmus, config), stop_time=1.5)
    e = run_python("obstacle", stop_time=1.5, channel=config)
    np.testing.assert_allclose(r.data, e.data, rtol=0, atol=1e-9)
    assert len(set(r["channel.delay_to_slave"])) > 10


def _instance(path, name, unzipdir=None):
    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir or extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vr


def test_two_instances_keep_separate_state(fmus):
    unzip = extract(fmus["MasterSide"])
    a, vr = _instance(fmus["MasterSide"], "a", unzip)
    b, _ = _instance(fmus["MasterSide"], "b", unzip)
    a.setInteger([vr["operator_model"]], [0])
    b.setInteger([vr["operator_model"]], [1])          # b is pushed by the default wrench
    for f in (a, b):
        f.enterInitializationMode()
        f.exitInitializationMode()
    a.setReal([vr["ext_fy"]], [5.0])
    for k in range(300):
        a.doStep(k * 1e-3, 1e-3)
        b.doStep(k * 1e-3, 1e-3)
    got_a = a.getReal([vr["ee_x"], vr["ee_y"]])
    got_b = b.getReal([vr["ee_x"], vr["ee_y"]])
    from master_slave import ConstantWrench
    ref_a, ref_b = Side("master", NoContact(), Q0), Side("master", ConstantWrench(10.0, 0, 0, 0, 2.0), Q0)
    for _ in range(300):
        ref_a.step((0, 0, 0), (0.0, 5.0, 0.0))
        ref_b.step((0, 0, 0))
    np.testing.assert_allclose(got_a, ref_a.ee_pose()[:2], atol=1e-12)
    np.testing.assert_allclose(got_b, ref_b.ee_pose()[:2], atol=1e-12)
    for f in (a, b):
        f.terminate()
        f.freeInstance()


def test_outputs_read_in_initialization_mode_are_those_of_the_parameters_set(fmus):
    """The outputs are initial unknowns calculated from the parameters (initial="calculated"):
    read in Initialization Mode, after the parameters are set, they are of those values, by
    hand: the 3R arm's forward kinematics, and a wall's spring on an arm at rest inside it."""
    import math
    fmu, vr = _instance(fmus["MasterSide"], "m")
    fmu.enterInitializationMode()
    q = (0.3, 1.1, -0.4)
    fmu.setReal([vr[f"q0_{i}"] for i in (1, 2, 3)], list(q))
    a1, a2, a3 = fmu.getReal([vr["arm_a1"], vr["arm_a2"], vr["arm_a3"]])
    x = a1 * math.cos(q[0]) + a2 * math.cos(q[0] + q[1]) + a3 * math.cos(sum(q))
    y = a1 * math.sin(q[0]) + a2 * math.sin(q[0] + q[1]) + a3 * math.sin(sum(q))
    np.testing.assert_allclose(fmu.getReal([vr["ee_x"], vr["ee_y"], vr["ee_theta"]]), [x, y, sum(q)],
                               rtol=0, atol=1e-12)
    # a state saved before the read, restored after it: the read after the restore is of
    # the parameters then set, as the first was
    fmu.setReal([vr["q0_1"]], [q[0] + 0.5])
    saved = fmu.getFMUstate()
    moved = fmu.getReal([vr["ee_x"]])
    fmu.setFMUstate(saved)
    assert fmu.getReal([vr["ee_x"]]) == moved and moved != [x]
    fmu.setReal([vr["q0_1"]], [q[0]])
    fmu.exitInitializationMode()
    np.testing.assert_allclose(fmu.getReal([vr["ee_x"], vr["ee_y"]]), [x, y], rtol=0, atol=1e-12)
    fmu.terminate()
    fmu.freeInstance()
    fmu, vr = _instance(fmus["SlaveSide"], "s")
    fmu.enterInitializationMode()
    before = fmu.getReal([vr["ee_x"], vr["env_fx"]])
    fmu.setInteger([vr["environment_model"]], [1])
    fmu.setReal([vr["wall_x"], vr["wall_k"]], [before[0] - 0.5, 1e4])
    assert fmu.getReal([vr["env_fx"]]) == pytest.approx([-1e4 * 0.5], abs=1e-9)    # at rest: −k·depth
    fmu.exitInitializationMode()
    fmu.terminate()
    fmu.freeInstance()


@pytest.mark.parametrize("name,params", [("MasterSide", {}), ("Channel", {"jitter": 0.004, "delay": 0.01, "seed": 3})])
def test_state_get_set_and_serialize(fmus, name, params):
    """Run, save, run on, restore, run again: the same outputs, bit for bit; and the same
    from the serialized bytes in a fresh instance."""
    fmu, vr = _instance(fmus[name], "x")
    md = read_model_description(fmus[name])
    for k, v in params.items():
        (fmu.setInteger if isinstance(v, int) else fmu.setReal)([vr[k]], [v])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    ins = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    rng = np.random.default_rng(0)
    drive = rng.normal(size=(200, len(ins)))

    def run(f, k0):
        rows = []
        for k in range(k0, k0 + 100):
            f.setReal(ins, list(drive[k]))
            f.doStep(k * 1e-3, 1e-3)
            rows.append(f.getReal(outs))
        return rows

    run(fmu, 0)
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)
    first = run(fmu, 100)
    fmu.setFMUstate(state)
    again = run(fmu, 100)
    assert first == again
    fresh, _ = _instance(fmus[name], "y")
    for k, v in params.items():
        (fresh.setInteger if isinstance(v, int) else fresh.setReal)([vr[k]], [v])
    fresh.enterInitializationMode()
    fresh.exitInitializationMode()
    fresh.setFMUstate(fresh.deSerializeFMUstate(blob))
    assert run(fresh, 100) == first
    assert np.ptp(np.array(first), axis=0).max() > 0


def test_a_serialized_state_keeps_the_experiments_start_time(fmus):
    """A state saved at t0 + 200 h of an experiment started at 0.25 s, restored into a fresh
    instance (only instantiated: its own start time 0), steps on from 0.45 s as the first
    would have: the state held the step counter but not the start time, and the fresh
    instance refused 0.45 s as 'not this instance's time, 0.2 s'."""
    md = read_model_description(fmus["MasterSide"])
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    fmu, _ = _instance(fmus["MasterSide"], "late")
    fmu.reset()
    fmu.setupExperiment(startTime=0.25)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    t = [0.25 + k * 1e-3 for k in range(301)]
    for k in range(200):
        fmu.doStep(t[k], t[k + 1] - t[k])
    blob = fmu.serializeFMUstate(fmu.getFMUstate())
    fmu.doStep(t[200], t[201] - t[200])
    expected = fmu.getReal(outs)
    fresh = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmus["MasterSide"]),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fresh")
    fresh.instantiate()
    fresh.setFMUstate(fresh.deSerializeFMUstate(blob))
    fresh.doStep(t[200], t[201] - t[200])
    assert fresh.getReal(outs) == expected


def test_fmpy_runs_an_fmu_far_from_time_zero(fmus):
    """fmpy steps by differences of grid times, t0 + (n + 1)h − (t0 + nh): at 8200 s they are
    off from 1 ms by ulp(8200 s) = 1.8e-12 s, two billionths, and the Channel cut the run off
    after 5 steps ('communication step … differs from the first'). Every step of the second
    of 8200 to 8201 s is taken; the channel's delay, constant, reads 0.2 s throughout."""
    r = simulate_fmu(fmus["Channel"], start_time=8200.0, stop_time=8201.0, output_interval=1e-3,
                     output=["delay_to_slave"])
    assert len(r) == 1001 and r["time"][-1] == pytest.approx(8201.0)
    assert np.all(r["delay_to_slave"][1:] == pytest.approx(0.2))


@pytest.mark.slow
def test_fmus_do_not_shadow_an_installed_project(fmus, tmp_path):
    """In a process that has the project's own master_slave imported, an FMU uses its
    bundled copy and leaves the project's module where it was."""
    code = f"""
import sys, master_slave
mine = master_slave
from fmpy import simulate_fmu
r = simulate_fmu({str(fmus['MasterSide'])!r}, stop_time=0.05, step_size=1e-3, output=['ee_x'])
assert sys.modules['master_slave'] is mine, 'project module replaced'
bundled = [m for m in sys.modules if m.startswith('teleop_physics_') and m.endswith('.master_slave')]
assert len(bundled) == 1, bundled
assert sys.modules[bundled[0]] is not mine
assert sys.modules[bundled[0]].__file__ != mine.__file__
print(r['ee_x'][-1])
"""
    proc = subprocess.run([sys.executable, "-c", code], cwd=Path(__file__).parents[1], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert float(proc.stdout.split()[-1]) > 1.0


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_libcosim_runs_the_same_fmus_and_agrees(fmus, name):
    pytest.importorskip("libcosimpy")
    from engines import run_libcosim
    got = run_libcosim(teleop_system(name, fmus))
    ref = run_python(name)
    for column, values in got.items():
        np.testing.assert_allclose(values, ref[column][1:], rtol=0, atol=1e-9, err_msg=column)


@pytest.mark.slow
def test_concurrent_builds_leave_valid_fmus(tmp_path):
    """Two processes building into one folder at once (as a sweep's workers may) leave three
    valid FMUs and a build record that says they are current."""
    code = f"from fmus.build import build_fmus; build_fmus({str(tmp_path)!r}, force=True)"
    procs = [subprocess.Popen([sys.executable, "-c", code], cwd=Path(__file__).parents[1]) for _ in range(2)]
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    assert is_current(tmp_path)
    for path in (tmp_path / n for n in ("MasterSide.fmu", "SlaveSide.fmu", "Channel.fmu")):
        assert validate_fmu(str(path)) == []
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_a_build_after_an_fmu_ran_in_the_process_packs_the_binaries(fmus, tmp_path):
    """An FMU run in a process imports the pythonfmu it carries, which has no binaries; a build
    later in that process used PythonFMU's builder of that copy and wrote FMUs without them,
    which no importer can load. A fresh process, as a user's session would be."""
    paths = {name: str(path) for name, path in fmus.items()}
    code = f"""
import sys, zipfile, sysdesc
from pathlib import Path
from fmus.build import build_fmus
sysdesc.simulate(sysdesc.teleop_system("free_space", {paths!r}), stop_time=0.01)
carried = Path(sys.modules["pythonfmu"].__file__).parent
assert not (carried / "resources" / "binaries").is_dir(), carried      # the FMU's own copy came first
built = build_fmus({str(tmp_path / "again")!r})
for path in built.values():
    assert any(n.startswith("binaries/linux64/") for n in zipfile.ZipFile(path).namelist()), path
r = sysdesc.simulate(sysdesc.teleop_system("free_space", built), stop_time=0.01)
print(len(r["time"]))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-1] == "11"
    # the guid names the model description (FMI 2.0 §2.2.1): the same sources built again give
    # the same guid, and the three FMUs three different ones
    guids = {name: read_model_description(str(path)).guid for name, path in fmus.items()}
    again = {name: read_model_description(str(tmp_path / "again" / path.name)).guid for name, path in fmus.items()}
    assert again == guids and len(set(guids.values())) == 3


def test_the_default_cache_keeps_a_few_builds_and_none_in_use(tmp_path, monkeypatch):
    """Each change of the sources built a new cache folder of some 6 MB, and none was ever
    removed. A build into the default cache now removes the builds of other sources but the
    two made last, leaving one a run holds (a shared lock on its unpacked copy, as runs take)
    and every folder that is not a cached build."""
    import fcntl
    import os
    import time
    from fmus import build as B
    monkeypatch.delenv("TELEOP_FMU_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    current = B.fmu_dir()
    place = current.parent
    place.mkdir(parents=True)
    now = time.time()
    builds = {}
    for age, name in enumerate(["a" * 16, "b" * 16, "c" * 16, "d" * 16, "e" * 16]):
        folder = place / name
        (folder / "unzipped" / "Channel-0123456789abcdef").mkdir(parents=True)
        (folder / B.INFO).write_text("{}")
        os.utime(folder / B.INFO, (now - 3600 * (age + 1),) * 2)
        builds[name] = folder
    (place / "notes").mkdir()                               # not a build
    (place / ("f" * 16)).mkdir()                            # no build record: not one of ours
    held = os.open(builds["e" * 16] / "unzipped" / "Channel-0123456789abcdef", os.O_RDONLY | os.O_DIRECTORY)
    fcntl.flock(held, fcntl.LOCK_SH)
    monkeypatch.setattr(B, "_build_into", lambda out, paths: (out / B.INFO).write_text("{}"))
    try:
        assert B.build(current, force=True)
    finally:
        os.close(held)
    assert sorted(p.name for p in place.iterdir()) == sorted(
        [current.name, "a" * 16, "b" * 16, "e" * 16, "notes", "f" * 16])
    assert B.build(tmp_path / "elsewhere", force=True)       # not the cache: nothing removed
    assert (place / ("e" * 16)).is_dir()


def test_a_build_waiting_for_another_says_so_once(tmp_path, monkeypatch, capsys):
    """A build held by a stopped process made every run wait two minutes without a word."""
    import fcntl
    import os
    from fmus import build as B
    monkeypatch.setattr(B, "WAIT_FOR_BUILD", 0.6)
    monkeypatch.setattr(B, "SAY_WAITING_AFTER", 0.1)
    monkeypatch.setattr(B, "_build_into", lambda out, paths: (out / B.INFO).write_text("{}"))
    out = tmp_path / "fmus"
    out.mkdir()
    other = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
    fcntl.flock(other, fcntl.LOCK_EX)                  # another process's build, stopped
    try:
        assert B.build(out, force=True)
    finally:
        os.close(other)
    err = capsys.readouterr().err
    assert err == f"ipc-teleop: waiting for another process's build of the FMUs in {out} (passed over after 0.6 s)\n"
