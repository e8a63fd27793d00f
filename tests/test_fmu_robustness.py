"""The FMUs under misuse: bad parameters, calls out of the FMI life cycle, wrong times and
steps, non-finite inputs; the parameter table against the physics' dataclasses; the model
description's ranges; and, slow, crashes and memory over many runs in one process."""

import dataclasses
import math
import subprocess
import sys
import time
import zipfile
from ctypes import byref
from pathlib import Path
from xml.etree import ElementTree

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

import master_slave as ms
from fmus import parameters as P

ROOT = Path(__file__).parents[1]
_LOG = {}          # instance name -> [(status, message)]
_CB = None


def _callbacks():
    """One set of FMI callbacks whose logger keeps each instance's messages."""
    global _CB
    if _CB is None:
        from fmpy.fmi2 import defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.logging import addLoggerProxy

        def log(env, name, status, category, message):
            _LOG.setdefault(name.decode(), []).append((status, message.decode("utf-8", "replace")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(log)
        cb.allocateMemory = defaultCallbacks.allocateMemory
        cb.freeMemory = defaultCallbacks.freeMemory
        addLoggerProxy(byref(cb))
        _CB = cb
    return _CB


_UNZIPPED = {}
_COUNT = [0]


class Instance:
    """An instantiated FMU (setupExperiment done), its value references and its log."""

    def __init__(self, path, start=0.0, stop=None):
        if path not in _UNZIPPED:
            _UNZIPPED[path] = (read_model_description(path), extract(path))
        md, unzip = _UNZIPPED[path]
        _COUNT[0] += 1
        self.name = f"robust{_COUNT[0]}"
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.var = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=self.name)
        self.fmu.instantiate(callbacks=_callbacks(), loggingOn=True)
        try:
            self.fmu.setupExperiment(startTime=start, stopTime=stop)
        except Exception:
            self.free()
            raise

    @property
    def errors(self):
        """Messages logged with status error (3) or worse, oldest first."""
        return [m for s, m in _LOG.get(self.name, []) if s >= 3]

    def set(self, name, value):
        t = self.var[name].type
        f = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "String": self.fmu.setString}[t]
        f([self.vr[name]], [value])

    def init(self, **params):
        for k, v in params.items():
            self.set(k, v)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def free(self):
        self.fmu.freeInstance()


@pytest.fixture
def make(fmus):
    made = []

    def new(name):
        made.append(Instance(fmus[name]))
        return made[-1]
    yield new
    for inst in made:
        inst.free()


def _refused(call, *args):
    """The FMI call returned an error status (fmpy raises on anything worse than warning)."""
    with pytest.raises(Exception, match="status [234]"):
        call(*args)


# -- the parameter table against the dataclasses ----------------------------------------------
# the FMU names of the dataclass fields: the FMUs' interface, written out independently here
MODEL_FIELDS = {
    ms.ConstantWrench: ("MasterSide", {"fx": "op_wrench_fx", "fy": "op_wrench_fy", "m": "op_wrench_m",
                                       "t_on": "op_t_on", "t_off": "op_t_off"}),
    ms.Hand: ("MasterSide", {"k": "hand_k", "b": "hand_b", "k_theta": "hand_k_theta", "b_theta": "hand_b_theta"}),
    ms.CircleTrajectory: ("MasterSide", {f: f"path_{f}" for f in ("cx", "cy", "r", "phi0", "turns", "duration",
                                                                    "t_start")}),
    ms.Wall: ("SlaveSide", {"x_w": "wall_x", "k": "wall_k", "b": "wall_b"}),
    ms.Bolt: ("SlaveSide", {f: f"bolt_{f}" for f in ("cx", "cy", "k", "b")}),
    ms.GripHandle: ("SlaveSide", {f: f"handle_{f}" for f in ("cx", "cy", "r", "k_r", "b_r", "k_theta", "b_theta")}),
}
ARM = {"lengths": "arm_a", "masses": "arm_m", "com": "arm_lc", "inertias": "arm_I"}
IPC = {"mass": "ipc_mass", "inertia": "ipc_inertia"}


def _expected():
    """(fmu, name, default, metadata) of every dataclass field, from the dataclasses."""
    rows = []
    for cls, (fmu, names) in MODEL_FIELDS.items():
        fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "trajectory"}
        assert set(fields) == set(names), cls          # every field has an FMU name
        rows += [(fmu, names[n], f.default, f.metadata) for n, f in fields.items()]
    for fmu in ("MasterSide", "SlaveSide"):
        for f in dataclasses.fields(ms.ArmParameters):
            rows += [(fmu, f"{ARM[f.name]}{i + 1}", f.default[i], f.metadata) for i in range(3)]
        for f in dataclasses.fields(ms.IPCParameters):
            rows.append((fmu, IPC.get(f.name, f.name), f.default, f.metadata))
    return rows


def _xml_variables(path):
    root = ElementTree.fromstring(zipfile.ZipFile(path).read("modelDescription.xml"))
    return {sv.get("name"): sv for sv in root.find("ModelVariables")}


def test_table_covers_every_dataclass_field_with_its_default_and_unit():
    for fmu, name, default, meta in _expected():
        row = P.parameter(fmu, name)
        assert row.default == default and row.unit == meta["unit"], (fmu, name)
        assert (row.min, row.max, row.open_min) == (meta["min"], meta["max"], meta["open_min"]), (fmu, name)


def test_model_description_ranges_match_the_dataclass_metadata(fmus):
    xml = {n: _xml_variables(p) for n, p in fmus.items()}
    for fmu, name, default, meta in _expected():
        real = xml[fmu][name].find("Real")
        assert real is not None and float(real.get("start")) == default, (fmu, name)
        assert real.get("unit", "") == meta["unit"], (fmu, name)
        for key in ("min", "max"):
            if meta[key] is None:
                assert real.get(key) is None, (fmu, name, key)
            elif key == "min" and meta["open_min"]:
                # FMI's min is inclusive: the least value accepted, the next double above the bound
                low = float(real.get(key))
                assert low > meta[key] and math.nextafter(low, -math.inf) == meta[key], (fmu, name)
                P.parameter(fmu, name).check(low)
                with pytest.raises(ValueError, match=f"{name} = .* is out of range"):
                    P.parameter(fmu, name).check(meta[key])
            else:
                assert float(real.get(key)) == meta[key], (fmu, name, key)
    # the model selectors: FMI Integers bounded by the codes docs/model.md defines (§7)
    master = xml["MasterSide"]["operator_model"].find("Integer")
    slave = xml["SlaveSide"]["environment_model"].find("Integer")
    assert (master.get("min"), master.get("max")) == ("0", "2") and (slave.get("min"), slave.get("max")) == ("0", "3")


def test_every_table_row_is_an_fmu_parameter_and_back(fmus):
    for fmu, path in fmus.items():
        md = read_model_description(path)
        declared = [v.name for v in md.modelVariables if v.causality == "parameter"]
        assert declared == [p.name for p in P.PARAMETERS[fmu]]


def test_q0_and_the_channel_delay_come_from_the_physics():
    from channel.delay import DEFAULT_DELAY
    assert [P.parameter("MasterSide", f"q0_{i}").default for i in (1, 2, 3)] == list(ms.models.Q0)
    assert P.parameter("Channel", "delay").default == DEFAULT_DELAY


MODELS = [ms.NoContact(), ms.ConstantWrench(1.5, -2.0, 0.25, 0.5, 3.0),
          ms.Hand(ms.CircleTrajectory(0.9, 0.1, 0.2, 0.3, 2.0, 5.0, 1.0), 900.0, 40.0, 30.0, 4.0),
          ms.Wall(1.25, 2e4, 60.0), ms.Bolt(0.8, -0.2, 5e3, 80.0), ms.GripHandle(1.1, 0.05, 0.25, 2e4, 90.0, 800.0, 15.0)]


ROLE_MODELS = [("master", m) for m in MODELS[:3]] + [("slave", MODELS[0])] + [("slave", m) for m in MODELS[3:]]


@pytest.mark.parametrize("role,model", ROLE_MODELS, ids=lambda x: x if isinstance(x, str) else type(x).__name__)
def test_model_to_parameters_to_model_is_the_same_model(role, model):
    params = P.model_parameters(model, role)
    assert P.SELECTOR[role] in params
    fmu = "MasterSide" if role == "master" else "SlaveSide"
    assert P.check_parameters(fmu, params) == params
    assert P.build_model(role, {**P.defaults(fmu), **params}) == model


def test_arm_and_ipc_parameters_are_built_by_keyword():
    values = {**P.defaults("MasterSide"), "arm_a2": 0.7, "arm_I3": 0.05, "kv_o": 123.0, "ipc_mass": 0.3}
    arm, ipc = P.arm_parameters(values), P.ipc_parameters(values)
    assert arm.lengths == (1.0, 0.7, 1.0) and arm.inertias[2] == 0.05
    assert ipc == dataclasses.replace(ms.IPCParameters(), kv_o=123.0, mass=0.3)


BAD_VALUES = [("MasterSide", "b", -1.0), ("MasterSide", "b", 0.0), ("MasterSide", "ipc_mass", 0.0),
              ("SlaveSide", "ipc_inertia", -0.1), ("MasterSide", "max_internal_step", 0.0),
              ("SlaveSide", "max_internal_step", -1.0), ("MasterSide", "kc_t", -5.0),
              ("MasterSide", "kc_t", math.nan), ("SlaveSide", "bv_o", math.inf), ("MasterSide", "arm_a1", 0.0),
              ("SlaveSide", "arm_m2", -1.0), ("MasterSide", "hand_k", -1.0), ("MasterSide", "path_duration", 0.0),
              ("SlaveSide", "wall_k", -1.0), ("SlaveSide", "handle_r", 0.0), ("MasterSide", "operator_model", 7),
              ("MasterSide", "operator_model", -1), ("SlaveSide", "environment_model", 4),
              ("Channel", "delay", -0.1), ("Channel", "jitter", -1e-3), ("Channel", "seed", -1),
              # the remedies of issue 12
              ("Channel", "loss_probability", 1.5), ("Channel", "send_period", 0), ("Channel", "p_good_bad", -0.1),
              ("Channel", "jitter_model", 4), ("Channel", "network", 2), ("SlaveSide", "drift_alpha", 2.0),
              ("SlaveSide", "drift_tank_gate", 0.0), ("MasterSide", "coupling", 2), ("SlaveSide", "wave_sampling", -1)]


@pytest.mark.parametrize("fmu,name,value", BAD_VALUES, ids=[f"{f}.{n}={v}" for f, n, v in BAD_VALUES])
def test_check_parameter_names_the_parameter_value_and_range(fmu, name, value):
    with pytest.raises(ValueError) as e:
        P.check_parameter(fmu, name, value)
    text = str(e.value)
    assert "\n" not in text and name in text and repr(float(value) if isinstance(value, float) else value) in text
    assert P.parameter(fmu, name).range_text() in text


@pytest.mark.parametrize("fmu,name,value", [("MasterSide", "operator_model", 4294967298), ("Channel", "seed", 2**31),
                                             ("SlaveSide", "environment_model", -2**31 - 1)])
def test_integers_beyond_32_bits_are_refused(fmu, name, value):
    with pytest.raises(ValueError, match="32-bit"):
        P.check_parameter(fmu, name, value)


def test_check_parameter_refuses_wrong_types_and_bad_profiles():
    for fmu, name, value in [("MasterSide", "kc_t", "soft"), ("MasterSide", "operator_model", 1.5),
                             ("Channel", "delay_profile", 3.0), ("Channel", "delay_profile", "0 0.1; 0 0.2"),
                             ("Channel", "delay_profile", "0 0.1 5"), ("MasterSide", "kc_t", True),
                             # separators of rows and no row: it said a constant delay
                             ("Channel", "delay_profile", ";;;;"), ("Channel", "delay_profile", " ; ,")]:
        with pytest.raises(ValueError, match=name):
            P.check_parameter(fmu, name, value)
    assert P.check_parameter("Channel", "delay_profile", "0 0.1; 1 0.2") == "0 0.1; 1 0.2"
    assert P.check_parameter("Channel", "delay_profile", " ") == " "        # blank: no profile
    assert P.check_parameter("MasterSide", "operator_model", 2.0) == 2


# -- the built FMUs under misuse ----------------------------------------------------------------
@pytest.mark.parametrize("fmu,name,value", BAD_VALUES, ids=[f"{f}.{n}={v}" for f, n, v in BAD_VALUES])
def test_bad_parameter_is_refused_at_initialization_and_says_why(make, fmu, name, value):
    inst = make(fmu)
    inst.set(name, value)
    inst.fmu.enterInitializationMode()
    _refused(inst.fmu.exitInitializationMode)
    first = inst.errors[0].split("\n")[0]
    assert name in first and P.parameter(fmu, name).range_text() in first, first
    # the instance refuses what follows, and says it failed before
    _refused(inst.fmu.doStep, 0.0, 1e-3)
    assert "failed before" in inst.errors[-1]


@pytest.mark.parametrize("profile", ["0 0.1; 0 0.2", ";;"])
def test_bad_delay_profile_is_refused_at_initialization(make, profile):
    inst = make("Channel")
    inst.set("delay_profile", profile)
    inst.fmu.enterInitializationMode()
    _refused(inst.fmu.exitInitializationMode)
    assert "delay_profile" in inst.errors[0]


def test_seed_wrapped_by_a_32_bit_importer_is_refused(make):
    """An importer (fmpy, ctypes) wraps 2**31 to −2**31: the FMU refuses the negative seed."""
    inst = make("Channel")
    inst.set("seed", 2**31)
    inst.fmu.enterInitializationMode()
    _refused(inst.fmu.exitInitializationMode)
    assert "seed" in inst.errors[0]


@pytest.mark.parametrize("fmu,name,value", [("MasterSide", "kc_t", 1.0), ("SlaveSide", "b", 20.0),
                                             ("Channel", "delay", 0.05), ("MasterSide", "operator_model", 0),
                                             ("Channel", "delay_profile", "0 0.1")])
def test_parameters_are_fixed_after_initialization(make, fmu, name, value):
    """FMI 2.0 §4.2.4: a fixed parameter may be set only before exitInitializationMode."""
    inst = make(fmu)
    inst.init()
    get = {"Real": inst.fmu.getReal, "Integer": inst.fmu.getInteger, "String": inst.fmu.getString}
    kind = inst.var[name].type
    before = get[kind]([inst.vr[name]])
    _refused(inst.set, name, value)
    assert name in inst.errors[0] and "fixed" in inst.errors[0]
    assert get[kind]([inst.vr[name]]) == before


@pytest.mark.parametrize("fmu", ["MasterSide", "Channel"])
def test_do_step_outside_the_life_cycle_is_refused(make, fmu):
    inst = make(fmu)
    _refused(inst.fmu.doStep, 0.0, 1e-3)                  # before initialization
    assert "instantiated" in inst.errors[0]
    done = make(fmu)
    done.init()
    done.fmu.doStep(0.0, 1e-3)
    done.fmu.terminate()
    _refused(done.fmu.doStep, 1e-3, 1e-3)                 # after terminate
    assert "terminated" in done.errors[0]


@pytest.mark.parametrize("t,h", [(100.0, 1e-3), (-5.0, 1e-3), (0.0005, 1e-3), (math.nan, 1e-3), (0.0, math.inf),
                                 (0.0, math.nan), (0.0, 0.0), (0.0, -1e-3)])
@pytest.mark.parametrize("fmu", ["SlaveSide", "Channel"])
def test_wrong_time_or_step_is_refused(make, fmu, t, h):
    inst = make(fmu)
    inst.init()
    _refused(inst.fmu.doStep, t, h)
    assert inst.errors and "\n" not in inst.errors[0]


@pytest.mark.parametrize("fmu", ["MasterSide", "Channel"])
def test_no_step_ends_after_a_defined_stop_time(fmus, fmu):
    """FMI 2.0 §2.1.6: with stopTimeDefined, computing past stopTime is an error; a step that
    ends on it (as importers compute it, within rounding) is not; a stopTime before the
    start time is refused."""
    inst = Instance(fmus[fmu], 0.0, 0.003)
    inst.init()
    t = 0.0
    for _ in range(3):
        inst.fmu.doStep(t, 1e-3)
        t += 1e-3                                          # 0.003 by sums: 0.0030000000000000005
    _refused(inst.fmu.doStep, t, 1e-3)
    assert "ends after the stopTime 0.003 s" in inst.errors[0]
    inst.free()
    with pytest.raises(Exception, match="status [34]"):
        Instance(fmus[fmu], 1.0, 0.5)


def test_the_smallest_step_is_taken_at_its_own_time(make):
    """5e-324 s is positive and finite: half of it rounds to 0, which is no reason to find
    the step at another instance's time."""
    inst = make("MasterSide")
    inst.init()
    inst.fmu.doStep(0.0, 5e-324)
    assert not inst.errors


def test_a_restored_terminated_state_takes_no_input(make):
    """FMI 2.0 §4.2.4: after terminate no input is set; a state saved then and restored into
    an instance that has been setting its inputs is terminated too."""
    inst = make("MasterSide")
    inst.init()
    inst.fmu.doStep(0.0, 1e-3)
    inst.fmu.terminate()
    ended = inst.fmu.getFMUstate()
    live = make("MasterSide")
    live.init()
    vrs = [live.vr["s_in_x"], live.vr["s_in_y"]]
    live.fmu.setReal(vrs, [0.1, 0.2])
    live.fmu.doStep(0.0, 1e-3)
    live.fmu.setReal(vrs, [0.1, 0.2])                      # the same list again: its fast path
    live.fmu.setFMUstate(ended)
    _refused(live.fmu.setReal, vrs, [0.3, 0.4])
    assert "set after terminate" in live.errors[0]
    inst.fmu.freeFMUstate(ended)


def test_time_is_checked_against_the_steps_taken(make):
    inst = make("MasterSide")
    inst.init()
    for k in range(5):
        inst.fmu.doStep(k * 1e-3, 1e-3)
    _refused(inst.fmu.doStep, 0.0, 1e-3)                  # a step repeated
    assert "0.005" in inst.errors[0]


@pytest.mark.parametrize("h", [1e6, 1e4])
def test_a_huge_first_step_is_refused_at_once(make, h):
    """Refused before any substep (10⁹ of them would run for hours): the state is the start's."""
    inst = make("MasterSide")
    inst.init(operator_model=1)
    state = [inst.vr[n] for n in ("q1", "q2", "q3", "qd1", "mass_x")]
    before = inst.fmu.getReal(state)
    _refused(inst.fmu.doStep, 0.0, h)
    assert "substeps" in inst.errors[0]
    assert inst.fmu.getReal(state) == before


@pytest.mark.parametrize("fmu,name", [("Channel", "s_in_master_x"), ("Channel", "s_in_slave_theta"),
                                      ("MasterSide", "s_in_y"), ("SlaveSide", "ext_fx")])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_inputs_are_refused(make, fmu, name, value):
    inst = make(fmu)
    inst.init()
    inst.fmu.doStep(0.0, 1e-3)
    _refused(inst.fmu.setReal, [inst.vr[name]], [value])
    assert name in inst.errors[0] and "finite" in inst.errors[0]
    _refused(inst.fmu.doStep, 1e-3, 1e-3)
    out = inst.fmu.getReal([v for n, v in inst.vr.items() if inst.var[n].causality == "output"])
    assert all(math.isfinite(x) for x in out)


@pytest.mark.parametrize("call,kind,other", [("getReal", "Real", "operator_model"),
                                             ("getInteger", "Integer", "ee_x"), ("getString", "String", "ee_x")])
def test_getting_what_is_no_variable_of_the_type_is_refused_saying_so(make, call, kind, other):
    """FMI 2.0 §2.1.7: a value reference must be one of a variable of the called type. Both an
    unknown one and one of another type get the same one line, not a KeyError's traceback."""
    for vr in (99999, None):
        inst = make("MasterSide")
        vr = inst.vr[other] if vr is None else vr
        _refused(getattr(inst.fmu, call), [vr])
        article = "an" if kind == "Integer" else "a"
        assert inst.errors[0] == f"{call}: valueReference {vr} is not {article} {kind} variable of MasterSide"


def test_setting_an_output_is_refused(make):
    inst = make("MasterSide")
    _refused(inst.fmu.setReal, [inst.vr["ee_x"]], [1.0])
    assert "ee_x" in inst.errors[0] or str(inst.vr["ee_x"]) in inst.errors[0]


def test_many_failures_leave_the_fmu_class_alive(fmus):
    """PythonFMU 0.7 drops a reference to the slave class at each exception that escapes a
    callback; the FMU's own failures must leave its reference count as it was."""
    import gc
    Instance(fmus["SlaveSide"]).free()            # the FMU's module is loaded
    from fmus.build import SCRIPTS, script_module, source_digest
    cls = sys.modules[Path(script_module(SCRIPTS["SlaveSide"], source_digest())).stem].SlaveSide
    gc.collect()
    before = sys.getrefcount(cls)
    inst = Instance(fmus["SlaveSide"])
    for _ in range(20):
        _refused(inst.fmu.setReal, [inst.vr["q1"]], [1.0])
    inst.free()
    bad = [Instance(fmus["SlaveSide"]) for _ in range(5)]
    for b in bad:
        b.set("b", -1.0)
        b.fmu.enterInitializationMode()
        _refused(b.fmu.exitInitializationMode)
        b.free()
    gc.collect()                                  # the instances are in reference cycles
    assert sys.getrefcount(cls) == before


# -- slow: loops in fresh processes ---------------------------------------------------------------
FAILING_THEN_GOOD = """
import sys, tempfile
import sysdesc
import sysdesc.run.orchestrator
import sysdesc.run.scaffold
from sysdesc.cli import main
# the FMU's own check is the point: simulate's checks of the settings together are passed by
sysdesc.run.orchestrator.complete_remedies = lambda system: system
sysdesc.run.scaffold.check_sides = lambda system, h: None
d = tempfile.mkdtemp()
fmus = sysdesc.build_fmus(sysdesc.fmu_dir())
for i in range(6):
    # a tank gate above the tank's top passes each declared range and reaches the FMU, whose
    # own check of the two together refuses it in exitInitializationMode: the path that used
    # to crash (b = 0 did, until the declared min became the least value accepted)
    system = sysdesc.teleop_system("obstacle", fmus)
    system.component("slave").parameters["drift_tank_gate"] = 2.0
    try:
        sysdesc.simulate(system, stop_time=0.3)
    except sysdesc.ComponentFailure as e:
        print(f"failed in {e.call}: {e.reason}", file=sys.stderr)
for i in range(3):
    assert main(["run", "obstacle", "--stop-time", "0.3", "--out", f"{d}/good{i}.csv"]) == 0
"""


@pytest.mark.slow
def test_failed_runs_then_good_runs_in_one_process_do_not_crash(fmus):
    """Issue 10 (1): failing runs in one process used to end in a segfault (exit 139)."""
    import os
    env = {**os.environ, "TELEOP_FMU_CACHE": str(fmus["MasterSide"].parent)}      # not HOME's cache
    for _ in range(3):
        proc = subprocess.run([sys.executable, "-c", FAILING_THEN_GOOD], cwd=ROOT, capture_output=True, text=True,
                              timeout=120, env=env)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert proc.stderr.count("failed in exitInitializationMode: ") == 6, proc.stderr[-2000:]
        assert proc.stderr.count("needs 0 < tank_gate < tank_max, not 2.0 and 1.0") == 6     # the FMU's own reason


@pytest.mark.slow
def test_memory_per_instance_is_bounded(fmus):
    """RSS growth over 3000 instantiate/free cycles in a fresh process (this one's heap
    holds too much else to measure in)."""
    import json
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "fmu_leak.py"), "--cycles", "3000", "--json",
                           "--out", str(fmus["MasterSide"].parent)], cwd=ROOT, capture_output=True, text=True,
                          timeout=180)
    assert proc.returncode == 0, proc.stderr[-2000:]
    r = json.loads(proc.stdout.splitlines()[-1])
    # a slave class made anew at each instantiation leaked 5 KB, 37 Python objects; what
    # PythonFMU keeps whatever the script does is a list (and its items) and two byte strings
    assert r["python_blocks_per_cycle"] < 4.5, r
    assert r["bytes_per_cycle"] < 1024, r
    assert r["sys_path_growth"] == 0

ONE_RUN = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
f = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="v")
f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
f.doStep(0.0, 1e-3); f.terminate(); f.freeInstance()
"""


@pytest.mark.slow
def test_process_exit_reads_no_freed_memory_in_pythonfmu(fmus):
    """Issue 10 (2), upstream #228: at exit PythonFMU's unload hook read the interpreter
    state the C++ exit handlers had freed ("corrupted double-linked list"). Under valgrind,
    no invalid access may come from finalizePythonInterpreter."""
    import shutil
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind is not installed")
    proc = subprocess.run(["valgrind", "--error-limit=no", sys.executable, "-c", ONE_RUN, str(fmus["Channel"])],
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "ERROR SUMMARY" in proc.stderr                    # valgrind did run
    assert "finalizePythonInterpreter" not in proc.stderr, proc.stderr[-3000:]


def test_each_fmu_names_the_project_version_that_made_it(fmus):
    """The modelDescription carries the project's version (pyproject's), and says that this
    project made it on PythonFMU, whose description it rewrites."""
    import tomllib
    from pathlib import Path
    declared = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]["version"]
    for path in fmus.values():
        root = ElementTree.fromstring(zipfile.ZipFile(path).read("modelDescription.xml"))
        assert root.get("version") == declared
        assert root.get("generationTool").startswith(f"ipc-teleop {declared} (PythonFMU ")


def test_a_short_internal_step_is_checked_at_the_step_that_needs_it(make):
    """max_internal_step = 1e-10 s takes 1e5 substeps at h = 10 µs, within the 10⁶ allowed:
    the FMU initialises (it was refused there, against its 1 ms placeholder) and steps; a step
    of 1 ms, 10⁷ substeps, is refused at that doStep."""
    inst = make("MasterSide")
    inst.init(max_internal_step=1e-10)
    inst.fmu.doStep(0.0, 1e-5)
    assert not inst.errors
    other = make("MasterSide")
    other.init(max_internal_step=1e-10)
    _refused(other.fmu.doStep, 0.0, 1e-3)
    assert "substeps" in other.errors[0]


BAD_STATES = """
import gc, sys
from ctypes import byref
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.logging import addLoggerProxy
errors = []
cb = fmi2CallbackFunctions()
cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: errors.append(msg.decode()) if status >= 3 else None)
cb.allocateMemory, cb.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
addLoggerProxy(byref(cb))
for path in sys.argv[1:]:
    md, unzip = read_model_description(path), extract(path)
    for i, blob in enumerate([b'{"not json', b'\\xff\\xfe', b'[1, 2]', b'[' * 100000, b'{}'] * 2):
        f = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f"bad{i}")
        f.instantiate(callbacks=cb, loggingOn=True)
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        f.doStep(0.0, 1e-3)
        state = f.deSerializeFMUstate(blob)
        before = len(errors)
        try:
            f.setFMUstate(state)
            print("restored", path, blob[:20])
        except Exception as e:
            print("refused:", errors[before].splitlines()[0])
        f.freeFMUstate(state)
        f.terminate()
        f.freeInstance()
        gc.collect()
print("done")
"""


@pytest.mark.slow
def test_bytes_that_hold_no_state_are_refused_without_crashing_the_host(fmus):
    """fmi2DeSerializeFMUstate of bytes that are no JSON object: PythonFMU 0.7 lets the
    exception of its class-level decoder escape, drops references it does not own, and the
    host failed to instantiate or segfaulted a few cycles later. Each is now refused at
    setFMUstate, with its reason, and the process ends normally."""
    proc = subprocess.run([sys.executable, "-c", BAD_STATES, *(str(fmus[n]) for n in ("MasterSide", "Channel"))],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    assert lines[-1] == "done" and len(lines) == 21, proc.stdout[-2000:]
    # '{}' holds no __fmu__: refused as a state of another FMU; the others as no state at all
    assert sum("hold no state of an FMU" in line for line in lines) == 16, proc.stdout
    assert sum("the state is one of another FMU" in line for line in lines) == 4, proc.stdout
    assert not any(line.startswith("restored") for line in lines)


TWO_BUILDS = """
import json, shutil, sys
from pathlib import Path
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
import channel, master_slave
import fmus.build as B
first, tmp = Path(sys.argv[1]), Path(sys.argv[2])
for pkg in (master_slave, channel):          # the same physics with one comment more: other sources
    shutil.copytree(Path(pkg.__file__).parent, tmp / "src" / pkg.__name__)
with open(tmp / "src" / "channel" / "config.py", "a") as f:
    f.write("# another build\\n")
B._physics_dirs = lambda: [tmp / "src" / "master_slave", tmp / "src" / "channel"]
B.build_fmus(tmp / "second")
for folder in (first, tmp / "second", first):
    path = folder / "MasterSide.fmu"
    md = read_model_description(path)
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="MasterSide", instanceName="m")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    ran = json.loads(bytes(f.serializeFMUstate(f.getFMUstate())))["__fmu__"][1].split(".")[0]
    print(json.dumps([json.loads((folder / "build-info.json").read_text())["bundle"], ran]))
    f.terminate()
    f.freeInstance()
"""


@pytest.mark.slow
def test_two_builds_of_different_sources_run_side_by_side(fmus, tmp_path):
    """Two builds in one process each run their own physics: their scripts had one module
    name, which Python imports once, so the second build's script was the first's, and ran
    the first's bundle under the second's model description."""
    first = Path(fmus["MasterSide"]).parent
    proc = subprocess.run([sys.executable, "-c", TWO_BUILDS, str(first), str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    import json
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    assert len(rows) == 3 and rows[0][0] != rows[1][0]
    assert all(bundle == ran for bundle, ran in rows), rows
