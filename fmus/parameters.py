"""The parameters of the three FMUs, declared once: derived from the fields of the physics'
dataclasses and their metadata (unit, description, valid range).

This module imports no pythonfmu, so the description layer (``sysdesc``) can build systems
and check values without loading it. It is bundled into every FMU beside ``support.py``,
where it uses the FMU's private copy of the physics.

- :data:`PARAMETERS`: FMU name -> the tuple of its :class:`Parameter` rows, in the order
  of their value references.
- :func:`model_parameters` / :func:`build_model`: an operator or environment model object
  <-> the FMU parameters that select and configure it, by keyword.
- :func:`check_parameter`: a value against its parameter's type and range.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Mapping

try:                                  # bundled in an FMU: the private copy beside this module
    from . import channel, master_slave
    from .channel.delay import shown
    from .channel.packets import TraceDelay
    from .master_slave.models import Q0
    from .master_slave.remedies import COUPLINGS, WAVE_SAMPLINGS, DriftCompensation
except ImportError:                   # the source tree
    import channel
    import master_slave
    from channel.delay import shown
    from channel.packets import TraceDelay
    from master_slave.models import Q0
    from master_slave.remedies import COUPLINGS, WAVE_SAMPLINGS, DriftCompensation

INT_MIN, INT_MAX = -2**31, 2**31 - 1    # fmi2Integer is a C int (FMI 2.0 §2.2.2)
N_LINKS = 3                            # the FMUs expose a three-link arm (Table 1)


@dataclass(frozen=True)
class Parameter:
    """One FMU parameter: name, FMI type ("Real", "Integer" or "String"), default (the
    start value), unit, description and valid range [min, max] (None: unbounded;
    open_min: the value must exceed min)."""

    name: str
    type: str
    default: object
    unit: str = ""
    description: str = ""
    min: float | None = None
    max: float | None = None
    open_min: bool = False

    def range_text(self) -> str:
        """The valid range in interval notation, e.g. "(0, inf)" or "[0, 2]"."""
        if self.type == "String":
            return "any text"
        lo = "-inf" if self.min is None else number_text(self.min)
        hi = "inf" if self.max is None else number_text(self.max)
        return f"{'(' if self.open_min or self.min is None else '['}{lo}, {hi}{']' if self.max is not None else ')'}"

    def check(self, value, fmu: str = ""):
        """``value`` converted to this parameter's type; ValueError (one line naming the
        parameter, the value and the range) when it has the wrong type or is out of range."""
        where = f"{fmu}.{self.name}" if fmu else self.name
        if self.type == "String":
            if not isinstance(value, str):
                raise ValueError(f"{where} = {shown(value)} must be a string")
            if self.name == "delay_profile" and value.strip():
                try:
                    rows = parse_profile(value)
                    channel.ProfileDelay(*zip(*rows)) if rows else None
                except (ValueError, TypeError) as e:
                    raise ValueError(f"{where} = {shown(value)} is not a delay profile 't0 d0; t1 d1; …' [s]: {e}") from None
            if self.name == "trace" and value.strip():
                try:
                    trace_delay(value)
                except (ValueError, TypeError) as e:
                    raise ValueError(f"{where} = {shown(value)} is not a delay trace 't0 d0; t1 ; …' [s] (sorted "
                                     f"send times ≥ 0, delays ≥ 0, empty: lost): {e}") from None
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{where} = {shown(value)} must be {'an integer' if self.type == 'Integer' else 'a number'}")
        if self.type == "Integer":
            if isinstance(value, float):
                if not value.is_integer():
                    raise ValueError(f"{where} = {shown(value)} must be an integer in {self.range_text()}")
                value = int(value)
            if not INT_MIN <= value <= INT_MAX:
                raise ValueError(f"{where} = {value} does not fit FMI's 32-bit Integer "
                                 f"[{INT_MIN}, {INT_MAX}]; valid range {self.range_text()}")
        else:
            try:
                value = float(value)
            except OverflowError:                   # an int beyond every float
                value = math.inf
            if not math.isfinite(value):
                raise ValueError(f"{where} = {shown(value)} must be finite; valid range {self.range_text()}")
        low = self.min is not None and (value <= self.min if self.open_min else value < self.min)
        if low or (self.max is not None and value > self.max):
            unit = f" [{self.unit}]" if self.unit else ""
            raise ValueError(f"{where} = {shown(value)} is out of range {self.range_text()}{unit}: {self.description}")
        return value


def number_text(v) -> str:
    """A range's bound (a number or its text) as text: a whole number without ".0", else
    the float's repr."""
    v = float(v)
    return str(int(v)) if v.is_integer() and abs(v) < 1e16 else repr(v)


def _rows_of(cls, prefix: str, rename: Mapping[str, str] = {}, skip=()) -> list[Parameter]:
    """A Parameter per field of dataclass ``cls``, named prefix + field name (or rename)."""
    rows = []
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        m = f.metadata
        rows.append(Parameter(rename.get(f.name, prefix + f.name), "Real", float(f.default), m["unit"],
                              m["description"], m["min"], m["max"], m["open_min"]))
    return rows


# -- the model <-> FMU name mapping, the one place it is written --------------------------------
# FMU name prefix of each link field of ArmParameters; link i (1-based) is suffixed with i
ARM_NAMES = {"lengths": "arm_a", "masses": "arm_m", "com": "arm_lc", "inertias": "arm_I"}
IPC_RENAME = {"mass": "ipc_mass", "inertia": "ipc_inertia"}

# operator_model / environment_model codes; each model class with the FMU names of its fields
OPERATOR_MODELS = {0: master_slave.NoContact, 1: master_slave.ConstantWrench, 2: master_slave.Hand}
ENVIRONMENT_MODELS = {0: master_slave.NoContact, 1: master_slave.Wall, 2: master_slave.Bolt,
                      3: master_slave.GripHandle}
MODEL_NAMES = {
    master_slave.ConstantWrench: ("op_", {"fx": "op_wrench_fx", "fy": "op_wrench_fy", "m": "op_wrench_m"}),
    master_slave.Hand: ("hand_", {}),
    master_slave.CircleTrajectory: ("path_", {}),
    master_slave.Wall: ("wall_", {"x_w": "wall_x"}),
    master_slave.Bolt: ("bolt_", {}),
    master_slave.GripHandle: ("handle_", {}),
}
SELECTOR = {"master": "operator_model", "slave": "environment_model"}
MODEL_CODES = {"master": OPERATOR_MODELS, "slave": ENVIRONMENT_MODELS}
_NESTED = {master_slave.Hand: {"trajectory": master_slave.CircleTrajectory}}


def _model_rows(cls) -> list[Parameter]:
    prefix, rename = MODEL_NAMES[cls]
    nested = _NESTED.get(cls, {})
    rows = _rows_of(cls, prefix, rename, skip=nested)
    for sub in nested.values():
        rows += _model_rows(sub)
    return rows


def _side_rows(role: str) -> list[Parameter]:
    arm = {f.name: f for f in dataclasses.fields(master_slave.ArmParameters)}
    rows = []
    for i in range(N_LINKS):
        for field_name, name in ARM_NAMES.items():
            f = arm[field_name]
            m = f.metadata
            rows.append(Parameter(f"{name}{i + 1}", "Real", float(f.default[i]), m["unit"],
                                  f"link {i + 1}: {m['description']}", m["min"], m["max"], m["open_min"]))
    rows += _rows_of(master_slave.IPCParameters, "", IPC_RENAME)
    rows.append(Parameter("b", "Real", 10.0, "N.s/m",
                          "wave impedance of the line, all three components (eq. 3); in N.m.s/rad, "
                          "the same number, for rotation", 0.0, None, True))
    rows += [Parameter(f"q0_{i + 1}", "Real", float(Q0[i]), "rad", f"initial angle of joint {i + 1} (docs/model.md §8)")
             for i in range(3)]
    rows.append(Parameter("max_internal_step", "Real", 1e-3, "s", "largest RK4 step inside a communication step",
                          0.0, None, True))
    codes = MODEL_CODES[role]
    names = ", ".join(f"{k} {getattr(c, 'kind')}" for k, c in codes.items())
    default = 1 if role == "master" else 0     # the master is pushed by the default wrench
    rows.append(Parameter(SELECTOR[role], "Integer", default, "",
                          f"{'operator' if role == 'master' else 'environment'} model: {names} (docs/model.md §7)"
                          + ("" if role == "master" else "; the handle refuses an end effector that starts at its "
                             "centre, where the default q0 and handle_cx/cy put it: set either"),
                          min(codes), max(codes)))
    for cls in codes.values():
        if cls is not master_slave.NoContact:
            rows += _model_rows(cls)
    return rows


SAME_DELAY = -1.0      # delay_back's "unset": T2 = T1 = delay


def delay_back_of(value: float) -> float | None:
    """The physics' T2 [s] from the Channel's ``delay_back``: None (T2 = T1) when negative."""
    return None if value < 0.0 else float(value) + 0.0         # + 0.0: −0 s is 0 s


def _channel_rows() -> list[Parameter]:
    return [Parameter("delay", "Real", float(channel.delay.DEFAULT_DELAY), "s",
                      "one-way delay T1 master to slave, and T2 back unless delay_back is set; rounded to "
                      "whole communication steps (at least one)", 0.0),
            Parameter("delay_back", "Real", SAME_DELAY, "s",
                      "one-way delay T2 slave to master when it is not T1; negative (the default): T2 = delay "
                      "(refused with a delay_profile or a trace)"),
            Parameter("delay_profile", "String", "", "",
                      "optional (time delay) rows 't0 d0; t1 d1; …' [s]; overrides delay. On the delay lines "
                      "the delay at the time a sample is due, over the packet network at the time it is sent"),
            Parameter("jitter", "Real", 0.0, "s", "standard deviation of Gaussian delay jitter drawn each step, "
                      "on the delay lines (refused with network 1, whose jitter is jitter_model's)", 0.0),
            Parameter("seed", "Integer", 0, "", "seed of the random generators: the jitter, and the network's "
                      "delay and loss", 0, channel.delay.MAX_SEED)]


# -- the remedies of issue 12 ---------------------------------------------------------------------
# a choice is an Integer code, its index in the physics' tuple of values (as operator_model)
SIDE_CHOICES = {"wave_sampling": WAVE_SAMPLINGS, "coupling": COUPLINGS}
NETWORK_RENAME = channel.network.PARAMETER_NAMES
NETWORK_SHARED = ("delay", "profile", "seed", "delay_back")     # the delay lines' own parameters, reused
DRIFT_RENAME = {"enabled": "drift_compensation", "drift_time": "drift_time"}
_CHOICE_TEXT = {"wave_sampling": "wave a side sends: {} (docs/drift_compensation.md §1)",
                "coupling": "coupling of the sides: {} (power: no scattering, the baseline)"}


def _codes(choices) -> str:
    return ", ".join(f"{i} {c}" for i, c in enumerate(choices))


def _field_row(f, name: str) -> Parameter:
    """The Parameter of a remedy's dataclass field: a choice or a flag as an Integer code, a
    whole number as an Integer, a number as a Real; the trace as its rows' text."""
    m = f.metadata
    choices = m.get("choices", ())
    if choices:
        return Parameter(name, "Integer", choices.index(f.default), "", f"{m['description']}: {_codes(choices)}",
                         0, len(choices) - 1)
    if f.name == "trace":
        return Parameter(name, "String", "", "", "optional per-packet rows 't0 d0; t1 ; …' [s], an empty "
                         "delay = lost; replaces delay (network 1; with a delay_profile or a jitter_model it is refused)")
    if isinstance(f.default, bool):
        return Parameter(name, "Integer", int(f.default), "", f"{m['description']}: 0 no, 1 yes", 0, 1)
    if isinstance(f.default, int):
        return Parameter(name, "Integer", f.default, m["unit"], m["description"], m["min"], INT_MAX)
    return Parameter(name, "Real", float(f.default), m["unit"], m["description"], m["min"], m["max"],
                     m["open_min"])


_CHANNEL_NOTE = {"wave_sampling": "; the sides' value: with network 1 a packet then carries its period's mean",
                 "coupling": "; the sides' value: with power the samples are delivered unscaled"}


def _choice_rows(fmu: str) -> list[Parameter]:
    """wave_sampling and coupling; on the Channel, what it does with the sides' choice."""
    return [Parameter(n, "Integer", 0, "", _CHOICE_TEXT[n].format(_codes(c))
                      + (_CHANNEL_NOTE[n] if fmu == "Channel" else ""), 0, len(c) - 1)
            for n, c in SIDE_CHOICES.items()]


def _network_rows() -> list[Parameter]:
    rows = [Parameter("network", "Integer", 0, "", "the channel: 0 delay lines (delay, delay_profile, jitter), "
                      "1 a packet network (issue 12)", 0, 1)]
    rows += [_field_row(f, NETWORK_RENAME.get(f.name, f.name)) for f in dataclasses.fields(channel.NetworkConfig)
             if f.name not in NETWORK_SHARED]
    rows += _choice_rows("Channel")
    rows.append(Parameter("drift_compensation", "Integer", 0, "", "carry the master's payload (pose, time, "
                          "∫f dt) to the slave, for its drift compensation: 0 no, 1 yes", 0, 1))
    return rows


def _drift_rows() -> list[Parameter]:
    return [_field_row(f, DRIFT_RENAME.get(f.name, "drift_" + f.name)) for f in dataclasses.fields(DriftCompensation)]


# the Channel's parameters that only the packet network (network 1) reads
NETWORK_ONLY = tuple(NETWORK_RENAME.get(f.name, f.name) for f in dataclasses.fields(channel.NetworkConfig)
                     if f.name not in NETWORK_SHARED)

PARAMETERS: dict[str, tuple[Parameter, ...]] = {
    "MasterSide": tuple(_side_rows("master") + _choice_rows("MasterSide") + [
        Parameter("send_payload", "Integer", 0, "", "send the port node's pose and ∫f dt with the waves, for the "
                  "slave's drift compensation: 0 no, 1 yes", 0, 1)]),
    "SlaveSide": tuple(_side_rows("slave") + _choice_rows("SlaveSide") + _drift_rows()),
    "Channel": tuple(_channel_rows() + _network_rows()),
}
ROLES = {"MasterSide": "master", "SlaveSide": "slave"}
_BY_NAME = {fmu: {p.name: p for p in rows} for fmu, rows in PARAMETERS.items()}


def parameter(fmu: str, name: str) -> Parameter:
    """The row of parameter ``name`` of FMU ``fmu`` (KeyError naming both if none)."""
    try:
        return _BY_NAME[fmu][name]
    except KeyError:
        if fmu not in _BY_NAME:
            raise KeyError(f"no FMU {fmu!r}; choose one of {', '.join(PARAMETERS)}") from None
        raise KeyError(f"{fmu} has no parameter {name!r}") from None


def defaults(fmu: str) -> dict:
    """Every parameter of ``fmu`` at its default value."""
    return {p.name: p.default for p in PARAMETERS[fmu]}


def check_parameter(fmu: str, name: str, value):
    """``value`` checked against the type and range of parameter ``name`` of ``fmu``.

    Returns
    -------
    The value as the parameter's type (float, int or str).

    Raises
    ------
    KeyError
        No such FMU or parameter.
    ValueError
        Wrong type, not finite, not a 32-bit integer, or out of range; one line naming the
        parameter, the value and the valid range.
    """
    return parameter(fmu, name).check(value, fmu)


def check_parameters(fmu: str, values: Mapping) -> dict:
    """Every value of ``values`` (name -> value) checked as by :func:`check_parameter`."""
    return {name: check_parameter(fmu, name, v) for name, v in values.items()}


# -- model objects <-> parameter values -----------------------------------------------------------
def _fields_to_values(obj, where: str = "") -> dict:
    """A model's fields as its FMU's parameters; TypeError naming a field that is not a
    number, or a part that is not the model it must be (a Hand's trajectory)."""
    if type(obj) not in MODEL_NAMES:
        raise TypeError(f"{where or 'a model'} is {type(obj).__name__}, not a model of this project")
    prefix, rename = MODEL_NAMES[type(obj)]
    nested = _NESTED.get(type(obj), {})
    out = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.name in nested:
            out.update(_fields_to_values(value, f"{type(obj).__name__}.{f.name}"))
        elif isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise TypeError(f"{type(obj).__name__}.{f.name} = {shown(value)} is not a number")
        else:
            out[rename.get(f.name, prefix + f.name)] = float(value)
    return out


def _values_to_model(cls, values: Mapping):
    prefix, rename = MODEL_NAMES[cls]
    nested = _NESTED.get(cls, {})
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name in nested:
            kwargs[f.name] = _values_to_model(nested[f.name], values)
        else:
            kwargs[f.name] = values[rename.get(f.name, prefix + f.name)]
    return cls(**kwargs)


def model_parameters(model, role: str | None = None) -> dict:
    """The FMU parameters that select and configure an operator or environment model.

    Parameters
    ----------
    model
        A ``master_slave`` operator or environment model (NoContact, ConstantWrench, Hand,
        Wall, Bolt, GripHandle).
    role
        "master" or "slave": needed only to select NoContact, which both sides accept; without
        it NoContact gives no parameters.
    """
    cls = type(model)
    if cls is master_slave.NoContact:
        return {SELECTOR[role]: 0} if role else {}
    for side, codes in MODEL_CODES.items():
        for code, c in codes.items():
            if c is cls:
                return {SELECTOR[side]: code, **_fields_to_values(model)}
    raise TypeError(f"{cls.__name__} is not an operator or environment model")


def build_model(role: str, values: Mapping):
    """The operator ("master") or environment ("slave") model that parameter ``values``
    (FMU name -> value; all those of the selected model) describe, built by keyword."""
    code = values[SELECTOR[role]]
    try:
        cls = MODEL_CODES[role][code]
    except KeyError:
        p = parameter("MasterSide" if role == "master" else "SlaveSide", SELECTOR[role])
        raise ValueError(f"{SELECTOR[role]} = {code!r} is out of range {p.range_text()}: {p.description}") from None
    return cls() if cls is master_slave.NoContact else _values_to_model(cls, values)


def arm_parameters(values: Mapping):
    """ArmParameters from the arm_* parameter values, by keyword."""
    return master_slave.ArmParameters(**{f: tuple(values[f"{n}{i + 1}"] for i in range(N_LINKS))
                                         for f, n in ARM_NAMES.items()})


def ipc_parameters(values: Mapping):
    """IPCParameters from the IPC parameter values, by keyword."""
    return master_slave.IPCParameters(**{f.name: values[IPC_RENAME.get(f.name, f.name)]
                                         for f in dataclasses.fields(master_slave.IPCParameters)})


# the Channel's packet counts (of channel.network.COUNTS) that it outputs per direction
CHANNEL_COUNTS = ("sent", "lost", "late", "held", "zeroed")
# the payload variables: the seven of Side.payload(), then a flag (1 a payload, 0 none)
PAYLOAD_SUFFIXES = tuple(str(i) for i in range(7)) + ("valid",)


def generate_remedy_steps() -> None:
    """Generate the side's step of every remedy variant now. The step is generated from the
    physics' source (``inspect.getsource``): an FMU imports this while its files exist; by
    the time a side with remedies is built, another host may have deleted them."""
    for coupling in COUPLINGS:
        for role in ("master", "slave"):
            master_slave.side.generate_3r_ext(*master_slave.side.feature_functions(coupling, role))


_ABSENT = object()


def _value(fmu: str, values: Mapping, name: str):
    """A parameter's value, its default when ``values`` lacks it (an FMU built before it)."""
    value = values.get(name, _ABSENT)
    return parameter(fmu, name).default if value is _ABSENT else value


def _choice(fmu: str, values: Mapping, name: str) -> str:
    """The physics' value of a choice parameter from its Integer code."""
    return SIDE_CHOICES[name][_value(fmu, values, name)]


def side_options(role: str, values: Mapping) -> dict:
    """The remedies of a side (``Side``'s keyword arguments wave_sampling, coupling and, for
    the slave, compensation) from its FMU parameter values."""
    # a batch asks this of every case, and its cases mostly share these few values: the
    # options are made once for each set of them (by repr, which tells 0.0 from -0.0)
    read = {name: values[name] for name in _SIDE_READS[role] if name in values}
    return dict(made_once(_SIDE_MADE, (role,), read, lambda: _side_options(role, read)))


def made_once(cache: dict, key: tuple, values: Mapping, make):
    """``make()``, a pure function of ``values`` (and of what ``key`` holds), made once for
    each set of them and kept in ``cache`` (a few hundred at most). The values are told
    apart by their repr, which sets 0.0 apart from -0.0 and 1 from 1.0; what ``make``
    raises is not kept."""
    key = key + tuple((name, repr(v)) for name, v in values.items())
    made = cache.get(key, _ABSENT)
    if made is _ABSENT:
        made = make()
        if len(cache) >= 256:
            cache.clear()
        cache[key] = made
    return made


_DRIFT_FIELDS = tuple((f.name, DRIFT_RENAME.get(f.name, "drift_" + f.name)) for f in dataclasses.fields(DriftCompensation))
_SIDE_READS = {"master": (*SIDE_CHOICES, "send_payload"), "slave": (*SIDE_CHOICES, *(p for _, p in _DRIFT_FIELDS))}
_SIDE_MADE: dict = {}


def _side_options(role: str, values: Mapping) -> dict:
    fmu = "MasterSide" if role == "master" else "SlaveSide"
    options = {name: _choice(fmu, values, name) for name in SIDE_CHOICES}
    if role == "master":
        options["sends_payload"] = bool(_value(fmu, values, "send_payload"))
    if role == "slave":
        options["compensation"] = DriftCompensation(**{
            name: (bool if name == "enabled" else float)(_value(fmu, values, parameter)) for name, parameter in _DRIFT_FIELDS})
    return options


def compensation_parameters(compensation) -> dict:
    """The SlaveSide parameters of a ``DriftCompensation`` (on when it is enabled)."""
    return {DRIFT_RENAME.get(k, "drift_" + k): int(v) if k == "enabled" else float(v)
            for k, v in dataclasses.asdict(compensation).items()}


def build_side(role: str, values: Mapping, h: float, t0: float = 0.0):
    """The ``master_slave.Side`` that a MasterSide ("master") or SlaveSide ("slave") FMU's
    parameter ``values`` describe, for a communication step h [s] from time t0 [s]: what the
    FMU runs, and what the in-process engine runs for the same values, the remedies
    (:func:`side_options`) included."""
    return master_slave.Side(role, build_model(role, values), tuple(values[f"q0_{i + 1}"] for i in range(N_LINKS)),
                             h, arm=master_slave.PlanarArm(arm_parameters(values)), ipc=ipc_parameters(values),
                             b=values["b"], t0=t0, max_internal_step=values["max_internal_step"],
                             **side_options(role, values))


@dataclass
class _TextTrace(channel.NetworkConfig):
    """A NetworkConfig whose trace is the rows of the ``trace`` parameter, not a file: an
    FMU has its parameters, not the files of the machine that set them."""

    rows: tuple = ()

    def delay_model(self, h: float, direction: int):
        if self.rows:
            return trace_delay(self.rows)
        return super().delay_model(h, direction)


def network_config(values: Mapping):
    """The ``channel.NetworkConfig`` that a Channel's parameter ``values`` describe, None
    with ``network`` 0 (the delay lines)."""
    if not _value("Channel", values, "network"):
        return None
    if _value("Channel", values, "jitter"):
        # the delay lines' jitter: a network run with it would ignore it, yet record it
        raise ValueError(f"Channel.jitter = {_value('Channel', values, 'jitter')!r} is the delay lines' jitter, "
                         "which the packet network (network 1) does not use: set it 0, and give jitter_model "
                         "and jitter_std")
    kwargs = {}
    for f in dataclasses.fields(channel.NetworkConfig):
        v = _value("Channel", values, NETWORK_RENAME.get(f.name, f.name))
        if f.metadata.get("choices"):
            v = f.metadata["choices"][v]
        elif f.name == "profile":
            v = tuple(parse_profile(v)) if v.strip() else None
        elif f.name == "trace":
            continue
        elif f.name == "delay_back":
            v = delay_back_of(v)
        elif isinstance(f.default, bool):
            v = bool(v)
        kwargs[f.name] = v
    rows = parse_trace(_value("Channel", values, "trace"))
    if rows and kwargs["delay_back"] is not None:
        raise ValueError(f"Channel.trace = {shown(format_trace(rows))} gives every packet's delay, and delay_back "
                         f"{kwargs['delay_back']!r} would go unused: set it {SAME_DELAY:g}")
    if rows and kwargs["delay"] != channel.DEFAULT_DELAY:
        raise ValueError(f"Channel.trace = {shown(format_trace(rows))} gives every packet's delay, and delay = "
                         f"{kwargs['delay']!r} would go unused: leave it {channel.DEFAULT_DELAY:g}")
    if rows and (kwargs["jitter"] != "none" or kwargs["profile"] is not None):
        raise ValueError(f"Channel.trace = {shown(format_trace(rows))} replaces delay_profile and jitter_model; "
                         "set delay_profile '' and jitter_model 0")
    return _TextTrace(**kwargs, rows=tuple(rows))


def network_parameters(config) -> dict:
    """The Channel parameters of a ``channel.NetworkConfig`` (``network`` 1); its trace file
    is read into the ``trace`` parameter's rows."""
    # checked again as at its construction: a NetworkConfig is not frozen, and a field set
    # since (loss = "x") failed here with "tuple.index(x): x not in tuple"
    dataclasses.replace(config)
    out = {"network": 1}
    for f in dataclasses.fields(channel.NetworkConfig):
        v = getattr(config, f.name)
        name = NETWORK_RENAME.get(f.name, f.name)
        if f.metadata.get("choices"):
            v = f.metadata["choices"].index(v)
        elif f.name in ("profile", "trace"):
            if not v:
                continue        # the default, unbound: OMSimulator logs an error for each String bound
            v = format_profile(v) if f.name == "profile" else format_trace(zip(*_trace_columns(v)))
        elif f.name == "delay_back":
            if v is None:
                continue        # unset, as channel_parameters leaves it: a Channel of before T2 runs too
        elif isinstance(f.default, bool):
            v = int(v)
        out[name] = v
    return out


def _trace_columns(path):
    trace = channel.packets.read_delay_trace(path)
    return trace.times, trace.delays


def build_channel(values: Mapping, h: float, t0: float = 0.0):
    """The ``channel.WaveChannel`` that a Channel FMU's parameter ``values`` describe, for a
    communication step h [s] from time t0 [s]: delay lines, or a packet network (``network``
    1); a packet carries its period's mean with ``wave_sampling`` 1, and samples are
    delivered unscaled with ``coupling`` 1 (power)."""
    average, passive = line_modes(values)
    network = network_config(values)
    if network is not None:
        return network.channel(h, t0, average=average, passive=passive)
    profile = parse_profile(values["delay_profile"]) if values.get("delay_profile") else None
    back = delay_back_of(_value("Channel", values, "delay_back"))
    models = [channel.make_delay_model(values["delay"], profile, values["jitter"], values["seed"], k, back)
              for k in (0, 1)]
    return channel.WaveChannel(channel.DelayLine(models[0], h, t0, passive=passive),
                               channel.DelayLine(models[1], h, t0, passive=passive))


def line_modes(values: Mapping) -> tuple[bool, bool]:
    """(average, passive) of the lines a Channel FMU's parameter ``values`` describe: a
    packet carries its period's mean (``wave_sampling`` 1), and samples are attenuated and
    paid for as waves, not delivered unscaled (``coupling`` 0)."""
    return (_choice("Channel", values, "wave_sampling") == "average",
            _choice("Channel", values, "coupling") == "wave")


def parse_trace(text: str):
    """A trace parameter, "t0 d0; t1 ; t2 d2" [s], as (send time, delay or None = lost) rows."""
    rows = []
    for part in text.replace(",", " ").split(";"):
        items = part.split()
        if not items:
            continue
        if len(items) > 2:
            raise ValueError(f"row {part.strip()!r} needs a send time and a delay (or none: lost)")
        d = float(items[1]) if len(items) == 2 else None
        rows.append((float(items[0]), None if d is None or d != d else d))
    return rows


def format_trace(rows) -> str:
    """(send time, delay or None) rows [s] as the text of the trace parameter."""
    return "; ".join(f"{float(t)!r} {float(d)!r}" if d is not None else f"{float(t)!r}" for t, d in rows)


def trace_delay(trace) -> TraceDelay:
    """The delay model of a trace parameter's text, or of its rows; ValueError if they are none."""
    rows = parse_trace(trace) if isinstance(trace, str) else list(trace)
    if not rows:
        raise ValueError("no (send time, delay) rows")
    return TraceDelay(*zip(*rows), source="trace")


def parse_profile(text: str):
    """A delay profile parameter, "t0 d0; t1 d1; …" [s], as (time, delay) rows."""
    rows = []
    for part in text.replace(",", " ").split(";"):
        if part.strip():
            items = part.split()
            if len(items) != 2:
                raise ValueError(f"row {part.strip()!r} needs a time and a delay")
            t, d = (float(v) for v in items)
            rows.append((t, d))
    if not rows and text.strip():
        raise ValueError("no (time, delay) rows")     # ";;" says a profile and gives none
    return rows


def format_profile(rows) -> str:
    """(time, delay) rows [s] as the text of the delay_profile parameter."""
    return "; ".join(f"{float(t)!r} {float(d)!r}" for t, d in rows)
