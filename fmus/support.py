"""What the three FMU slave classes share: variable declaration with units and ranges, the
model structure PythonFMU does not write, FMU state that includes the physics, the FMI
life cycle checked call by call, and the wrappers of a teleoperator side and the channel.

This module imports no physics: the FMU scripts hand it the physics package they loaded
(the source tree's, or the private copy bundled in the FMU), so it works in both. The
parameters come from ``parameters.py`` beside it, the one declaration of the mapping.
"""

from __future__ import annotations

import json
import math
import traceback
from operator import itemgetter
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from . import parameters as P
from .pythonfmu07 import Probe, drop_repeated_path, finalize_at_exit, keep_alive_through_error, rerun_by_pythonfmu  # noqa: F401

# unit name -> SI base-unit exponents (FMI 2.0 §2.2.2)
UNITS = {
    "m": {"m": 1}, "rad": {"rad": 1}, "s": {"s": 1}, "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2},
    "m/s": {"m": 1, "s": -1}, "rad/s": {"rad": 1, "s": -1},
    "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2}, "J": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1}, "N.s": {"kg": 1, "m": 1, "s": -1},
    "N.m.s": {"kg": 1, "m": 2, "s": -1}, "1/s": {"s": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1}, "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "sqrt(W)": {},   # wave variables: W^½ has no integer exponents
}

DEFAULT_STEP = 1e-3            # communication step [s] until the first doStep gives one
MAX_PLANS = 32                 # lists of value references an instance remembers (get_real, set_real)

# an FMU's bundled sources may be deleted before its first side is built (see there)
P.generate_remedy_steps()

# FMI life-cycle states (FMI 2.0 §4.2.4, co-simulation state machine)
INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED = "instantiated", "initialization mode", "stepping", "terminated"


class CallRefused(Exception):
    """Raised out of a callback, after logging why, to make PythonFMU return fmi2Fatal."""


def callback(kind: str):
    """Make a PythonFMU callback safe: no exception escapes; a failure is logged, remembered,
    and answered with the status PythonFMU allows (do_step: False → fmi2Discard; the others:
    fmi2Fatal, the only non-OK status the binary returns for them). Once failed, the
    instance refuses every call but the getters and terminate, and, after a doStep that
    failed (stepFailed), getFMUstate. (get_real, set_real and do_step, made nine times a
    communication step, do the same inline: the wrapper's frame would cost them 0.15 µs each.)"""
    after_failure = kind in ("get", "terminate")

    def wrap(fn):
        def run(self, *args):
            if self._failure is not None and not after_failure and not (kind == "state" and self._discarded):
                return self._refused_after_failure(kind, fn.__name__)
            try:
                return fn(self, *args)
            except Exception as e:
                return self._caught(kind, fn.__name__, e)
        run.__name__, run.__doc__ = fn.__name__, fn.__doc__
        return run
    return wrap


def same_step(a: float, b: float, t: float = 0.0) -> bool:
    """Importers compute a step as a difference of grid times (0.002 − 0.001 is not 0.001):
    steps within a billionth of each other are the same step, and so are those within two
    units in the last place of the time t [s] they are taken at (far from 0 the difference
    of two grid times is off by that much: at 8192 s, 1.8e-12 s, two billionths of 1 ms)."""
    return abs(a - b) <= P.channel.STEP_TOLERANCE * max(abs(a), abs(b)) + 2.0 * math.ulp(abs(t) + abs(a))


UNREADABLE = "__unreadable__"      # the key of a state deserialized from bytes that hold none


def _saved_clock(clock, physics) -> list:
    """A state's ``__clock__`` [life-cycle state, h, k, unbuilt, start, stop] as getFMUstate
    saves it; ValueError for anything else (bytes altered, yet JSON, ran into AttributeErrors
    at the next doStep)."""
    try:
        state, h, k, unbuilt, start, stop = clock
        valid = (state in (INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED)
                 and (h is None or (type(h) is float and 0.0 < h < math.inf))
                 and type(k) is int and k >= 0 and type(unbuilt) is bool
                 and type(start) is float and math.isfinite(start) and type(stop) is float and stop >= start
                 and (physics is not None or state != STEPPING))
    except (TypeError, ValueError):
        valid = False
    if not valid:
        raise ValueError(f"setFMUstate: the state's clock {str(clock)[:100]} is not one an FMU saved")
    return list(clock)


def _saved_failure(failure) -> tuple:
    """A state's ``__failure__`` [first line or None, discarded]; ValueError for anything else."""
    try:
        message, discarded = failure
        valid = (message is None and discarded is False) or (type(message) is str and type(discarded) is bool)
    except (TypeError, ValueError):
        valid = False
    if not valid:
        raise ValueError(f"setFMUstate: the state's failure {str(failure)[:100]} is not one an FMU saved")
    return message, discarded


class TeleopSlave(Fmi2Slave):
    """Base of MasterSide, SlaveSide and Channel."""

    FMU = ""                       # its name in parameters.PARAMETERS
    author = "ipc-teleop"
    license = "MIT"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=6.0, step_size=1e-3)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        drop_repeated_path(kwargs.get("resources"))
        finalize_at_exit(kwargs.get("resources"))
        self._units = {}
        self._ranges = {}                 # name -> (min, max) for the model description
        self._outputs = []
        self._parameters = {}             # value reference -> Parameter row
        self._inputs = set()              # value references of the inputs
        self.start_time = 0.0
        self._stop = math.inf             # setupExperiment's stopTime: no step ends beyond it
        self._state = INSTANTIATED
        self._failure = None              # first line of the first failure
        self._discarded = False           # it was a doStep's (fmi2Discard): a saved state undoes it
        self._h = None                    # communication step, fixed by the first doStep
        self._k = 0                       # communication steps taken
        # outputs come in groups computed at most once per communication point, and only
        # when read: a run that records every tenth point pays for the rest only in waves
        self._groups = {}                 # group -> function returning its values
        self._cache = {}                  # group -> values at the current point
        self._fast = {}                   # value reference -> (group, index) or a getter
        self._setters = {}                # state -> {value reference: attribute} settable by setReal
        self._get_plans = {}              # tuple of value references -> plan of get_real
        self._set_plans = {}              # tuple of input value references -> their attributes
        self._checked_step = None         # a step size do_step has found valid (see there)
        self._unbuilt = False             # parameters set since the physics was built (before it runs)
        for row in P.PARAMETERS[self.FMU]:
            self.parameter(row)

    # -- declarations ---------------------------------------------------------------------
    def _declare(self, var, value, unit):
        setattr(self, var.local_name, value)
        self.register_variable(var)
        if unit:
            if unit not in UNITS:
                raise ValueError(f"unit {unit!r} has no definition")
            self._units[var.name] = unit

    def parameter(self, row: P.Parameter):
        """A fixed parameter from its row of the parameter table."""
        kind = {"Real": Real, "Integer": Integer, "String": String}[row.type]
        var = kind(row.name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                   description=f"{row.description} {row.range_text()}" if row.type != "String" else row.description)
        self._declare(var, row.default, row.unit if kind is Real else "")
        self._parameters[var.value_reference] = row
        if row.min is not None or row.max is not None:
            # FMI's min is inclusive: an open bound is declared as the next double above it
            low = math.nextafter(row.min, math.inf) if row.open_min and row.min is not None else row.min
            self._ranges[row.name] = (low, row.max)

    def input(self, name, unit="", description=""):
        self._declare(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                           description=description), 0.0, unit)
        self._inputs.add(len(self.vars) - 1)

    def output(self, name, unit="", description="", group=None, index=0):
        """An output read from ``group``'s values at ``index`` (see :meth:`outputs_of`)."""
        # initial=exact for PythonFMU (without one its description fails fmpy validate);
        # to_xml declares them calculated
        var = Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                   initial=Fmi2Initial.exact, description=description,
                   getter=lambda: self._value(group, index))
        self.register_variable(var)
        if unit:
            self._units[name] = unit
        self._outputs.append(name)
        self._fast[var.value_reference] = (group, index)

    def outputs_of(self, group, compute, declarations):
        """Declare the outputs (name, unit, description) that ``compute()`` returns, in order."""
        self._groups[group] = compute
        for i, (name, unit, description) in enumerate(declarations):
            self.output(name, unit, description, group, i)

    def _value(self, group, index):
        values = self._cache.get(group)
        if values is None:
            values = self._cache[group] = self._groups[group]()
        return values[index]

    def invalidate(self):
        """The physics moved on: every output group is stale."""
        self._cache.clear()

    def parameter_values(self) -> dict:
        """name -> current value of every parameter."""
        return {row.name: getattr(self, row.name) for row in self._parameters.values()}

    # -- failures ---------------------------------------------------------------------------
    def _refuse(self, kind: str, message: str):
        """Log ``message`` (its first line the cause) as an error, remember the first failure,
        and answer as PythonFMU allows: False from do_step, otherwise an exception that the
        binary turns into fmi2Fatal, after taking the references it will drop."""
        self.log(message, Fmi2Status.error)
        if self._failure is None:
            self._failure = message.split("\n", 1)[0]
            self._discarded = kind == "do_step"
        elif kind != "do_step":           # refused since with fmi2Fatal: past undoing
            self._discarded = False
        if kind == "do_step":
            return False
        keep_alive_through_error(self)
        raise CallRefused(message.split("\n", 1)[0])

    def _caught(self, kind: str, name: str, error: Exception):
        """The answer to ``error`` raised in callback ``name`` (called in its except block)."""
        if isinstance(error, CallRefused):
            raise error
        if isinstance(error, (ValueError, TypeError)):    # a refused value or call: its message says it all
            return self._refuse(kind, str(error))
        # a bug: the first line says what, then where
        return self._refuse(kind, f"{type(error).__name__}: {error} (in {name})\n{traceback.format_exc()}")

    def _refused_after_failure(self, kind: str, name: str):
        return self._refuse(kind, f"{name} refused: the instance failed before: {self._failure}")

    def fail(self, message: str) -> bool:
        """Log an error and return False from do_step (fmi2Discard) instead of raising."""
        return self._refuse("do_step", message)

    # -- getters and setters ----------------------------------------------------------------
    def get_real(self, vrs):
        # an importer asks for the same lists of outputs again and again: each list read once
        # becomes a plan, runs of outputs of one group picked at once
        try:
            if self._unbuilt:
                self._rebuild()
            plan = self._get_plans.get(tuple(vrs))
            if plan is None:
                plan = self._get_plan(vrs)
                if plan is None:
                    return self._get_each(vrs)
            cache, out = self._cache, []
            for group, pick in plan:
                values = cache.get(group)
                if values is None:
                    values = cache[group] = self._groups[group]()
                out += pick(values)
            return out
        except Exception as e:          # as @callback("get") does
            return self._caught("get", "get_real", e)

    def _get_plan(self, vrs):
        """[(group, function picking the values of a run of ``vrs`` from it)], kept for the
        next read of ``vrs``; None when a valueReference is no output, or when enough plans
        are kept already (an importer reading ever other lists reads value by value)."""
        if len(self._get_plans) >= MAX_PLANS:
            return None
        runs = []
        for vr in vrs:
            where = self._fast.get(vr)
            if where is None:
                return None
            if runs and runs[-1][0] == where[0]:
                runs[-1][1].append(where[1])
            else:
                runs.append((where[0], [where[1]]))
        plan = self._get_plans[tuple(vrs)] = tuple(
            (group, itemgetter(*at) if len(at) > 1 else lambda v, i=at[0]: (v[i],)) for group, at in runs)
        return plan

    def _rebuild(self):
        """Build the physics of the parameters set so far: outputs read before initialization
        ends are the initial unknowns of those (FMI 2.0 §4.2.4), not of the defaults."""
        self._unbuilt = False
        for name, value in self.parameter_values().items():
            setattr(self, name, P.check_parameter(self.FMU, name, value))
        # a placeholder step until the first doStep gives one: one whose substeps no check
        # refuses (a max_internal_step of 1e-10 s is no reason to refuse the FMU here)
        self._build(min(DEFAULT_STEP, self.max_step()))

    def _get_each(self, vrs):
        """getReal value by value, for any Real variable."""
        out = []
        for vr in vrs:
            where = self._fast.get(vr)
            if where is not None:
                out.append(self._value(*where))
                continue
            var = self.vars.get(vr)
            if not isinstance(var, Real):
                raise TypeError(f"getReal: valueReference {vr} is not a Real variable of {self.FMU}")
            out.append(float(var.getter()))
        return out

    def _settable(self, vr, kind, what):
        """The variable behind ``vr`` if it may be set now (FMI 2.0 §4.2.4), else TypeError."""
        var = self.vars.get(vr)
        if not isinstance(var, kind) or var.setter is None:
            raise TypeError(f"{what}: valueReference {vr} is not a settable {kind.__name__} variable of {self.FMU}")
        if vr in self._parameters:
            if self._state not in (INSTANTIATED, INITIALIZATION):
                raise TypeError(f"{what}: parameter {var.name} is fixed after initialization "
                                f"(FMI 2.0 §4.2.4); the instance is {self._state}")
        elif self._state == TERMINATED:
            raise TypeError(f"{what}: input {var.name} set after terminate")
        return var

    def set_real(self, vrs, values):
        # inputs and Real parameters are plain attributes of this object: set them directly.
        # The common call sets inputs only: one finite sum says all its values are finite
        # (a NaN or an infinity makes it so; an overflow only sends it the long way)
        if self._failure is not None:   # as @callback("set") does
            return self._refused_after_failure("set", "set_real")
        try:
            names = self._set_plans.get(tuple(vrs))
            if names is not None and math.isfinite(sum(values)):
                self.__dict__.update(zip(names, values))
            else:
                self._set_each(vrs, values)
        except Exception as e:
            return self._caught("set", "set_real", e)

    def _set_each(self, vrs, values):
        """setReal value by value, checking each; remembers a list of inputs for next time."""
        names = self._setters.get(self._state)
        if names is None:       # parameters only before initialization ends, nothing after terminate
            early = self._state in (INSTANTIATED, INITIALIZATION)     # (FMI 2.0 §4.2.4)
            names = self._setters[self._state] = {} if self._state == TERMINATED else {
                vr: v.local_name for vr, v in self.vars.items() if isinstance(v, Real) and v.setter is not None
                and (vr in self._inputs or (early and vr in self._parameters))}
        d = self.__dict__
        for vr, value in zip(vrs, values):
            name = names.get(vr)
            if name is None:
                self._settable(vr, Real, "setReal")      # raises, saying why
            if not math.isfinite(value) and vr in self._inputs:
                raise ValueError(f"input {name} = {value!r} is not finite (t = {self._time():g} s)")
            d[name] = value
            if vr in self._parameters:
                self._unbuilt = True
        if len(self._set_plans) < MAX_PLANS and all(vr in self._inputs for vr in vrs):   # until terminate
            self._set_plans[tuple(vrs)] = tuple(names[vr] for vr in vrs)

    @callback("set")
    def set_integer(self, vrs, values):
        for vr, value in zip(vrs, values):
            var = self._settable(vr, Integer, "setInteger")
            if isinstance(value, bool) or not isinstance(value, int) or not P.INT_MIN <= value <= P.INT_MAX:
                raise ValueError(f"{var.name} = {value!r} does not fit FMI's 32-bit Integer")
            var.setter(value)
            self._unbuilt = True

    @callback("set")
    def set_string(self, vrs, values):
        for vr, value in zip(vrs, values):
            self._settable(vr, String, "setString").setter(value)
            self._unbuilt = True

    @callback("set")
    def set_boolean(self, vrs, values):
        if len(vrs):
            raise TypeError(f"setBoolean: {self.FMU} has no Boolean variables (valueReference {vrs[0]})")

    @callback("get")
    def get_integer(self, vrs):
        self._of_type(vrs, Integer, "getInteger")
        return super().get_integer(vrs)

    @callback("get")
    def get_string(self, vrs):
        self._of_type(vrs, String, "getString")
        return super().get_string(vrs)

    @callback("get")
    def get_boolean(self, vrs):
        if len(vrs):
            raise TypeError(f"getBoolean: {self.FMU} has no Boolean variables (valueReference {vrs[0]})")
        return []

    def _of_type(self, vrs, kind, call: str) -> None:
        """Refuse, as getReal does, a value reference that is no variable of type ``kind``."""
        for vr in vrs:
            if not isinstance(self.vars.get(vr), kind):
                raise TypeError(f"{call}: valueReference {vr} is not {'an' if kind is Integer else 'a'} "
                                f"{kind.__name__} variable of {self.FMU}")

    # -- model description ------------------------------------------------------------------
    def to_xml(self, model_options=dict()):
        """PythonFMU's description plus units, parameter ranges and the outputs' dependencies.

        Every output is sampled at the end of doStep (and when initialization ends), from the
        inputs held over the step just taken; none changes when an input is set between two
        steps. So no output depends on an input at the same communication point: each is
        listed with an empty dependency list, and an importer sees no algebraic loop.
        """
        root = super().to_xml(model_options)
        _name_the_build(root)
        if self._units:
            units = Element("UnitDefinitions")
            for name in sorted(set(self._units.values())):
                u = SubElement(units, "Unit", name=name)
                if UNITS[name]:
                    SubElement(u, "BaseUnit", {k: str(v) for k, v in UNITS[name].items()})
            children = list(root)
            at = next(i for i, c in enumerate(children) if c.tag == "CoSimulation") + 1
            root.insert(at, units)
        defaults = {row.name: row.default for row in self._parameters.values()}
        for sv in root.find("ModelVariables"):
            name = sv.get("name")
            typed = sv.find("Real")
            if typed is None:
                typed = sv.find("Integer")
            unit = self._units.get(name)
            if unit:
                typed.set("unit", unit)
            if typed is not None and typed.tag == "Real" and name in defaults:
                # PythonFMU writes 16 digits: π/2 would not read back as the default
                typed.set("start", repr(float(defaults[name])))
            # min/max (FMI 2.0 §2.2.7) for Real and Integer; PythonFMU writes neither
            lo, hi = self._ranges.get(name, (None, None))
            if typed is not None and lo is not None:
                typed.set("min", repr(float(lo)) if typed.tag == "Real" else str(int(lo)))
            if typed is not None and hi is not None:
                typed.set("max", repr(float(hi)) if typed.tag == "Real" else str(int(hi)))
        self._calculated_outputs(root)
        return root

    @staticmethod
    def _calculated_outputs(root) -> None:
        """Every output is calculated at initialization from the parameters (an end-effector
        pose from q0, a wave from the IPC's impedances): ``initial="calculated"``, no start
        value, and each an InitialUnknown depending on every known (FMI 2.0 §2.2.7–2.2.8).
        PythonFMU writes them ``exact`` with the start value of the defaults, which is
        untrue once a parameter is set."""
        structure = root.find("ModelStructure")
        unknowns = Element("InitialUnknowns")
        outputs = structure.find("Outputs")
        for index, sv in enumerate(root.find("ModelVariables"), 1):
            if sv.get("causality") == "output":
                sv.set("initial", "calculated")
                for typed in sv:
                    typed.attrib.pop("start", None)
                SubElement(unknowns, "Unknown", index=str(index))
        if outputs is not None:
            for unknown in outputs:
                unknown.set("dependencies", "")
        if len(unknowns):
            # after Outputs and Derivatives (the schema's order)
            structure.append(unknowns)

    # -- FMU state --------------------------------------------------------------------------
    def physics_state(self) -> dict:
        raise NotImplementedError

    def restore_physics(self, state: dict) -> None:
        raise NotImplementedError

    @callback("state")
    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state["__physics__"] = self.physics_state()
        # setupExperiment's times too: a state restored into a new instance runs on its clock
        state["__clock__"] = [self._state, self._h, self._k, self._unbuilt, self.start_time, self._stop]
        state["__fmu__"] = [self.FMU, P.__name__]      # the module names the build (its digest)
        # a state saved in stepFailed restores a failed instance, which a state before undoes
        state["__failure__"] = [self._failure, self._discarded]
        return state

    @staticmethod
    def _fmu_state_from_bytes(data) -> dict:
        """The state that fmi2DeSerializeFMUstate's bytes hold. It never raises: PythonFMU calls
        it on the class, where an exception escapes with no slave to keep alive and the host
        crashes later; bytes that hold no state give one that setFMUstate refuses, naming why."""
        try:
            state = json.loads(bytes(data).decode("utf-8"))
        except Exception as e:            # any: nothing may escape here (above)
            return {UNREADABLE: f"{type(e).__name__}: {e}"[:200]}
        return state if isinstance(state, dict) else {UNREADABLE: f"a JSON {type(state).__name__}, not an object"}

    def _set_fmu_state(self, state):
        """Restore a state of this FMU (FMI 2.0 §4.2.4): allowed after a doStep that failed
        (fmi2Discard, stepFailed), which it undoes; a state of another FMU or build is
        refused before anything of it is applied."""
        if self._failure is not None and not self._discarded:
            return self._refused_after_failure("state", "_set_fmu_state")
        try:
            state = dict(state)           # the importer may restore the same state again
            if UNREADABLE in state:
                raise ValueError(f"setFMUstate: the state was deserialized from bytes that hold no state "
                                 f"of an FMU ({state[UNREADABLE]})")
            fmu, build = state.pop("__fmu__", (None, None))
            if [fmu, build] != [self.FMU, P.__name__]:
                raise ValueError(f"setFMUstate: the state is one of {fmu or 'another FMU'} ({build}), not of this "
                                 f"{self.FMU} ({P.__name__})")
            physics = state.pop("__physics__", None)
            clock = _saved_clock(state.pop("__clock__", None), physics)
            failure = _saved_failure(state.pop("__failure__", [None, False]))
            # with whether its physics were of parameters set since: a read builds them then
            self._state, self._h, self._k, unbuilt, self.start_time, self._stop = clock
            self._checked_step = None        # the step and the parameters may be others now
            self._set_plans.clear()          # they skip the state's checks: a terminated one takes no input
            super()._set_fmu_state(state)
            try:
                self.restore_physics(physics)
            except (KeyError, IndexError, TypeError, ValueError, AttributeError) as e:
                raise ValueError(f"setFMUstate: the state's physics are not ones an FMU saved "
                                 f"({type(e).__name__}: {str(e)[:100]})") from None
            self._unbuilt = unbuilt
            self._failure, self._discarded = failure
        except Exception as e:
            return self._caught("state", "_set_fmu_state", e)

    # -- life cycle -------------------------------------------------------------------------
    def _expect(self, *states):
        if self._state not in states:
            raise TypeError(f"not allowed when the instance is {self._state} (FMI 2.0 §4.2.4)")

    def _time(self) -> float:
        return self.start_time + self._k * (self._h or 0.0)

    @callback("setup")
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._expect(INSTANTIATED)
        if not math.isfinite(start_time):
            raise ValueError(f"start time {start_time!r} is not finite")
        if stop_time is not None and not stop_time >= start_time:        # NaN too
            raise ValueError(f"stop time {stop_time!r} is before the start time {start_time!r}")
        self.start_time = float(start_time)
        self._stop = math.inf if stop_time is None else float(stop_time)
        self._unbuilt = True                # a model of time (the operator's switch) reads it

    @callback("init")
    def enter_initialization_mode(self):
        self._expect(INSTANTIATED)
        self._state = INITIALIZATION

    @callback("init")
    def exit_initialization_mode(self):
        self._expect(INITIALIZATION)
        self._rebuild()
        self._state = STEPPING

    def do_step(self, current_time, step_size):
        if self._failure is not None:   # as @callback("do_step") does
            return self._refused_after_failure("do_step", "do_step")
        try:
            if self._state != STEPPING:
                return self.fail(f"doStep refused: the instance is {self._state} (FMI 2.0 §4.2.4)")
            # the checks of a step size depend on it, the first step and the parameters, all
            # fixed while stepping: a size that passed them once is not checked again
            checked = step_size == self._checked_step
            if not checked:
                if self._remnant(current_time, step_size):
                    return True
                if not self._step_size_valid(step_size, current_time):
                    return False
            h = self._h or step_size
            now = self.start_time + self._k * h
            # an importer that adds up its steps (tc += h, FMI 2.0 §4.2.2) drifts from t0 + k·h
            # by rounding, k·h·1e-16 and more; a point within half a step of this one names
            # this step, and a step repeated or skipped is a whole step away (NaN is neither)
            if not (current_time == now or abs(current_time - now) < 0.5 * h):    # half of 5e-324 is 0
                return self.fail(f"doStep refused: currentCommunicationPoint {current_time!r} s is not this "
                                 f"instance's time, {now!r} s")
            # within rounding of the grid (k·h is off by up to two units in the last place of
            # the time: at 1e6 s, 2.3e-10 s), not within a billionth of the time (1 ms there)
            if now + h - self._stop > P.channel.STEP_TOLERANCE * h + 4.0 * math.ulp(self._stop):
                # FMI 2.0 §2.1.6: past a defined stopTime the FMU returns an error (PythonFMU
                # 0.7's doStep can answer only fmi2Discard or fmi2Fatal)
                return self.fail(f"doStep refused: the step to {now + h!r} s ends after the stopTime "
                                 f"{self._stop!r} s of setupExperiment")
            if not checked and not self._first_of_size(step_size):
                return False
            ok = self.advance()
            self._k += 1
            return ok
        except Exception as e:
            return self._caught("do_step", "do_step", e)

    def _remnant(self, current_time, step_size) -> bool:
        """A step of less than a millionth of h at this instance's time: what an importer that
        adds up its steps sends last to land on its stop time (OMSimulator: 7.6e-14 s after
        1700 steps of 1 ms). Nothing happens in it: the step is taken as done, not as a
        change of h."""
        h = self._h
        return (h is not None and 0.0 < step_size <= 1e-6 * h
                and abs(current_time + step_size - (self.start_time + self._k * h)) <= 1e-6 * h)

    def _step_size_valid(self, step_size, current_time) -> bool:
        if not (math.isfinite(step_size) and step_size > 0.0):
            return self.fail(f"doStep refused: communication step {step_size!r} s must be positive and finite")
        if self._h is not None and step_size != self._h and not same_step(step_size, self._h, current_time):
            return self.fail(f"communication step {step_size} s differs from the first, {self._h} s")
        return True

    def _first_of_size(self, step_size) -> bool:
        """The last checks of a new step size (the substeps it takes), then the first step
        fixes the communication step."""
        try:
            P.master_slave.side.substeps_of(step_size, self.max_step())
        except ValueError as err:
            return self.fail(f"doStep refused: {err}")
        if self._h is None:
            if same_step(step_size, self._built_h):
                self._h = self._built_h
            else:
                self._h = step_size
                self._build(step_size)
        self._checked_step = step_size
        return True

    @callback("terminate")
    def terminate(self):
        if self._failure is None:
            self._expect(STEPPING)
        self._state = TERMINATED
        self._set_plans.clear()             # inputs are set no more (FMI 2.0 §4.2.4)

    def max_step(self) -> float:
        """The longest internal integration step [s]."""
        return math.inf

    def advance(self) -> bool:
        """Take one communication step of the physics; False (after fail()) if it failed."""
        raise NotImplementedError

    def _build(self, h):
        """Build the physics for a communication step h [s], and keep h as ``_built_h``."""
        raise NotImplementedError


def _name_the_build(root) -> None:
    """The FMU's version is the project's, and the tool that made it this project on PythonFMU
    (whose description it rewrites: units, ranges, initial values, ModelStructure). Read at
    build time, where the project is installed; left as PythonFMU wrote it elsewhere.

    The guid names what the description is made from: the FMU, the digest of the sources
    (the bundle's name, ``P.__name__``) and PythonFMU's version. PythonFMU's own is a new
    uuid1 at every build, so two builds of the same sources looked like two models and a
    rebuild of other sources kept no mark of it. ``SOURCE_DATE_EPOCH`` sets the date, as
    reproducible builds ask."""
    import os
    import uuid
    from datetime import datetime, timezone
    from importlib.metadata import PackageNotFoundError, version
    try:
        ours = version("ipc-teleop")
    except PackageNotFoundError:
        return
    root.set("version", ours)
    root.set("generationTool", f"ipc-teleop {ours} ({root.get('generationTool')})")
    made_of = f"ipc-teleop:{root.get('modelName')}:{P.__name__}:{version('pythonfmu')}"
    root.set("guid", str(uuid.uuid5(uuid.NAMESPACE_URL, made_of)))
    epoch = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if epoch.isdigit():
        when = datetime.fromtimestamp(int(epoch), timezone.utc)
        root.set("generationDateAndTime", when.strftime("%Y-%m-%dT%H:%M:%SZ"))


# The drift compensation's payload (Side.payload()) as seven Reals, send time, node pose and
# ∫f dt, and a flag: payload_valid 1 for a payload, 0 for none (a master without remedies,
# the slave before the first delivery: the in-process engine's None). A flag, not a NaN:
# importers refuse NaN outputs (OMSimulator), and an unconnected input's 0 then means none.
PAYLOAD = tuple(zip(P.PAYLOAD_SUFFIXES, ("s", "m", "m", "rad", "N.s", "N.s", "N.m.s", ""), (
    "time the master sent it", "master's port node x", "master's port node y", "master's port node orientation",
    "master's ∫f dt, x", "master's ∫f dt, y", "master's ∫f dt, moment", "1: a payload, 0: none (yet)")))
PAYLOAD_NONE = (0.0,) * len(PAYLOAD)


def payload_values(payload) -> tuple:
    """A payload (or None) as the Reals of the payload variables, the flag last."""
    return PAYLOAD_NONE if payload is None else tuple(payload) + (1.0,)


def payload_variables(what: str):
    """(suffix, unit, description) of each payload variable."""
    return [(suffix, unit, f"drift-compensation payload {what}: {text}") for suffix, unit, text in PAYLOAD]


def payload_read(slave, prefix: str):
    """The payload the inputs ``prefix0`` … ``prefix6`` hold, None when ``prefix`` valid is 0."""
    if getattr(slave, prefix + "valid") != 1.0:
        return None
    return tuple(getattr(slave, prefix + suffix) for suffix, _, _ in PAYLOAD[:-1])


class SideComponent(TeleopSlave):
    """A teleoperator side as an FMU: arm + IPC + scattering port (master_slave.Side)."""

    ROLE = "master"

    def __init__(self, physics, **kwargs):
        self.physics = physics
        self.FMU = "MasterSide" if self.ROLE == "master" else "SlaveSide"
        super().__init__(**kwargs)
        master = self.ROLE == "master"
        self.description = (f"{'Master' if master else 'Slave'} side of a bilateral teleoperator: planar 3R arm, "
                            "intrinsically passive controller and scattering port (eq. 11/12).")
        for c, unit in (("x", "sqrt(W)"), ("y", "sqrt(W)"), ("theta", "sqrt(W)")):
            self.input(f"s_in_{c}", unit, f"wave received s⁻, {c} component (from the channel)")
        for c, unit in (("fx", "N"), ("fy", "N"), ("m", "N.m")):
            self.input(f"ext_{c}", unit, "external wrench on the end effector, added to the "
                       + ("operator" if master else "environment") + " model")
        w = "op" if master else "env"
        who = "operator" if master else "environment"

        def held(c):
            # the input wrench is held over the step it is taken in (w_in), as the sides' ODE sees it
            return f"(its model's at the step's end plus the ext_{c} held over that step; its model's alone at the start)"
        self.outputs_of("observed", lambda: self.side.observe(), (
            ("ee_x", "m", "end-effector x"), ("ee_y", "m", "end-effector y"),
            ("ee_theta", "rad", "end-effector orientation, not wrapped"),
            (f"{w}_fx", "N", f"{who} wrench on the end effector, Fx {held('fx')}"),
            (f"{w}_fy", "N", f"{who} wrench on the end effector, Fy {held('fy')}"),
            (f"{w}_m", "N.m", f"{who} wrench on the end effector, moment {held('m')}"),
            ("energy_stored", "J", "kinetic energy of arm and M_c plus potentials of k_c and k_v"
             + ("" if master else ", and the drift compensation's tank when it is on")),
            ("energy_dissipated", "J", "energy dissipated in b_c and b_v since the start; with averaged wave "
             "sampling also what the port produced and the channel was not sent (docs/drift_compensation.md §1)"
             + ("" if master else "; with drift compensation on, less what flowed into the tank and plus "
                "what a full tank refused (docs/drift_compensation.md §4)")),
            ("energy_port", "J", "energy delivered into the channel, integral of f·v_n; with averaged wave "
             "sampling the sampled sum of h(½|s̄|² − ½|s⁻|²) (docs/drift_compensation.md §1)"),
            ("work_" + w, "J", f"work done on the arm by the {who}: its model's wrench plus ext_*")))
        self.outputs_of("state", lambda: self.side.y[:15], (
            [(f"q{i + 1}", "rad", f"joint {i + 1} angle") for i in range(3)]
            + [(f"qd{i + 1}", "rad/s", f"joint {i + 1} rate") for i in range(3)]
            + [(name, unit, "virtual mass M_c pose and twist") for name, unit in (
                ("mass_x", "m"), ("mass_y", "m"), ("mass_theta", "rad"), ("mass_vx", "m/s"),
                ("mass_vy", "m/s"), ("mass_omega", "rad/s"))]
            + [(name, unit, "port node pose") for name, unit in (("node_x", "m"), ("node_y", "m"),
                                                                 ("node_theta", "rad"))]))
        self.outputs_of("port", lambda: sum(self.side.port(), ()), [
            (name, unit, "port force f and velocity v_n (eq. 11/12)") for name, unit in (
                ("port_fx", "N"), ("port_fy", "N"), ("port_m", "N.m"), ("port_vx", "m/s"),
                ("port_vy", "m/s"), ("port_omega", "rad/s"))])
        self.outputs_of("wave", lambda: self.side.wave_out(), [
            (f"s_out_{c}", "sqrt(W)", f"wave sent s⁺, {c} component (to the channel)") for c in ("x", "y", "theta")])
        if master:
            self.outputs_of("payload", lambda: payload_values(self.side.payload()), [
                ("payload_" + suffix, unit, text) for suffix, unit, text in payload_variables("sent with the wave")])
        else:
            for suffix, unit, text in payload_variables("received with the wave"):
                self.input("payload_" + suffix, unit, text)
            self.outputs_of("tank", lambda: (self.side.tank_energy,), [
                ("tank_energy", "J", "energy in the drift compensation's tank (0 without one)")])
        self._pays = False            # the slave reads its payload inputs (compensation on)
        self.side = None
        self._build(DEFAULT_STEP)     # outputs can be read before initialization ends

    def max_step(self):
        return self.max_internal_step

    def _build(self, h):
        self._built_h = h
        self.side = P.build_side(self.ROLE, self.parameter_values(), h, self.start_time)
        self._pays = self.side.compensation is not None
        self.invalidate()

    def advance(self):
        s = self.side
        wave = s.step((self.s_in_x, self.s_in_y, self.s_in_theta), (self.ext_fx, self.ext_fy, self.ext_m),
                      payload_read(self, "payload_") if self._pays else None)
        cache = self._cache
        cache.clear()
        cache["wave"] = wave                # step() has just computed it
        return True

    def physics_state(self):
        return {"h": self.side.h, "side": self.side.get_state()} if self.side is not None else None

    def restore_physics(self, state):
        if state is None:
            self.side = None
            return
        self._build(state["h"])
        self.side.set_state(state["side"])
        self.invalidate()


# the Channel's packet counts (channel.network.COUNTS), as Real outputs a run records
COUNTS = tuple(zip(P.CHANNEL_COUNTS, ("packets sent", "packets lost", "packets too late to be played",
                                      "steps that held an older sample", "steps that got zero for want of a fresh "
                                      "sample (missing = zero)")))


class ChannelComponent(TeleopSlave):
    """The communication channel as an FMU: two wave delay lines (channel.WaveChannel)."""

    FMU = "Channel"

    def __init__(self, physics, **kwargs):
        self.physics = physics
        super().__init__(**kwargs)
        self.description = ("Communication channel of a bilateral teleoperator: wave delay lines both ways with "
                            "constant, profiled or jittered delay, or a packet network (network 1) with loss, "
                            "jitter and a playout buffer; the delay counts the one-step exchange latency.")
        for side in ("master", "slave"):
            for c in ("x", "y", "theta"):
                self.input(f"s_in_{side}_{c}", "sqrt(W)", f"wave sent by the {side} side, {c} component")
        self.outputs_of("out", self._outputs_now, [
            (f"s_out_{side}_{c}", "sqrt(W)", f"wave delivered to the {side} side, {c} component")
            for side in ("master", "slave") for c in ("x", "y", "theta")] + [
            ("energy", "J", "energy in transit in both directions, never negative (of the waves; under power "
             "coupling its account of the samples it carries, not the ports' energy)"),
            ("delay_to_slave", "s", "delay of the wave now delivered to the slave, exchange latency included "
             "(end to end under Jacobi)"),
            ("delay_to_master", "s", "delay of the wave now delivered to the master, exchange latency included "
             "(end to end under Jacobi)")])
        for suffix, unit, text in payload_variables("from the master"):
            self.input("payload_in_" + suffix, unit, text)
        self.outputs_of("payload", lambda: payload_values(self.line.to_slave.payload_out), [
            ("payload_out_" + suffix, unit, text) for suffix, unit, text in payload_variables("to the slave")])
        self.outputs_of("counts", self._counts, [
            (f"{c}_to_{d}", "", f"{what} to the {d} so far (network 1; 0 on delay lines)")
            for d in ("slave", "master") for c, what in COUNTS])
        self._carries = False         # the channel carries the master's payload to the slave
        self.line = None
        self._build(DEFAULT_STEP)

    def _build(self, h):
        self._built_h = h
        self.line = P.build_channel(self.parameter_values(), h, self.start_time)
        self._carries = bool(self.drift_compensation)
        self.invalidate()

    def _counts(self):
        # a delay line counts nothing: it loses, delays out of order and holds no packet
        return tuple(float(getattr(ln, c, 0)) for ln in (self.line.to_slave, self.line.to_master) for c, _ in COUNTS)

    def _outputs_now(self):
        line = self.line
        if line is None:       # read before initialization: the start values
            return (0.0,) * 6 + (0.0, self.delay, self.delay)
        to_slave, to_master = line.outputs
        return to_master + to_slave + (line.energy, line.to_slave.delay_now * line.to_slave.h,
                                       line.to_master.delay_now * line.to_master.h)

    def advance(self):
        line = self.line
        a, b = line.step((self.s_in_master_x, self.s_in_master_y, self.s_in_master_theta),
                         (self.s_in_slave_x, self.s_in_slave_y, self.s_in_slave_theta),
                         payload_read(self, "payload_in_") if self._carries else None, None)
        self.invalidate()
        # finite inputs so large that h·½|s|² overflows make the energy infinite and the
        # passive scaling 0/0: refused as the sides refuse a state that is no longer finite
        if not math.isfinite(a[0] + a[1] + a[2] + b[0] + b[1] + b[2] + line.energy):
            return self.fail(f"the channel's waves or energy in transit are no longer finite at "
                             f"t = {self._time() + line.to_slave.h:g} s (waves too large for h·½|s|²?)")
        return True

    def physics_state(self):
        return {"h": self.line.to_slave.h, "line": self.line.get_state()} if self.line is not None else None

    def restore_physics(self, state):
        if state is None:
            self.line = None
            return
        self._build(state["h"])
        self.line.set_state(state["line"])
        self.invalidate()

