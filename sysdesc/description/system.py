"""A co-simulation system: components (FMUs with parameter values), connections between
their variables, and which outputs to record — the content of an SSP SystemStructure, in
plain data classes.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from channel import ChannelConfig, NetworkConfig
from channel.delay import finite, shown
from fmus.parameters import (CHANNEL_COUNTS, NETWORK_ONLY, PARAMETERS, PAYLOAD_SUFFIXES, SAME_DELAY, SIDE_CHOICES,
                             build_side, check_parameter, compensation_parameters, delay_back_of, format_profile,
                             made_once, model_parameters, network_config, network_parameters, number_text, parameter,
                             parse_profile, side_options)
from master_slave.remedies import COUPLINGS, WAVE_SAMPLINGS, as_compensation
from master_slave.side import substeps_of

from ..errors import InputError, ParameterError
from ..files import input_file
from .scenarios import Scenario, get_scenario

MASTER, CHANNEL, SLAVE = "master", "channel", "slave"
FMU_NAMES = {MASTER: "MasterSide", CHANNEL: "Channel", SLAVE: "SlaveSide"}
INT32 = (-2 ** 31, 2 ** 31 - 1)            # the range of an FMI 2.0 Integer
DEFAULT_STEP_SIZE = 1e-3                   # the communication step of docs/model.md §10 [s]

SIDE_COLUMNS = {
    MASTER: ("ee_x", "ee_y", "ee_theta", "op_fx", "op_fy", "op_m",
             "energy_stored", "energy_dissipated", "energy_port", "work_op"),
    SLAVE: ("ee_x", "ee_y", "ee_theta", "env_fx", "env_fy", "env_m",
            "energy_stored", "energy_dissipated", "energy_port", "work_env"),
}
CHANNEL_COLUMNS = ("energy", "delay_to_slave", "delay_to_master")
COLUMNS = (("time",) + tuple(f"{MASTER}.{c}" for c in SIDE_COLUMNS[MASTER])
           + tuple(f"{SLAVE}.{c}" for c in SIDE_COLUMNS[SLAVE])
           + tuple(f"{CHANNEL}.{c}" for c in CHANNEL_COLUMNS))


@dataclass
class Component:
    """An FMU instance: its name in the system, the FMU file (None for a component the
    in-process engine computes), parameter start values, and ``step_multiple``, a whole
    number m ≥ 1: the component steps by m·h every m base steps of h and holds its outputs
    in between (multi-rate; an ssd's stepMultiple annotation)."""

    name: str
    fmu: Path | None
    parameters: dict = field(default_factory=dict)
    step_multiple: int = 1            # steps every step_multiple base steps (multi-rate)


@dataclass(frozen=True)
class Connection:
    """Output ``start.start_var`` of one component feeds input ``end.end_var`` of another,
    ``delay`` [s] later (a transport delay the orchestrator realises in whole steps)."""

    start: str
    start_var: str
    end: str
    end_var: str
    delay: float = 0.0


@dataclass
class System:
    """Components, connections, the outputs to record (result column → (component,
    variable)), the default experiment [s], and ``name``, the system's name (the ssd's
    SystemStructureDescription and System name, and what errors call it)."""

    components: list[Component]
    connections: list[Connection]
    outputs: dict[str, tuple[str, str]]
    start_time: float = 0.0
    stop_time: float = 6.0
    name: str = "teleop"

    def component(self, name: str) -> Component:
        """The component called ``name``; KeyError naming the system otherwise."""
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(f"no component {name!r} in system {self.name!r}")

    def copy(self) -> "System":
        """A copy whose parameters, connections and outputs change apart from this one's."""
        return replace(self, components=[replace(c, parameters=dict(c.parameters)) for c in self.components],
                       connections=list(self.connections), outputs=dict(self.outputs))

    def with_start_values(self, start_values: dict | None) -> "System":
        """This system, changed in place, with ``start_values`` ({"component.parameter":
        value}) bound, each checked against the component's parameters (see
        :func:`check_start_value`): all are checked before any is bound, so a refused one
        leaves the system as it was."""
        if start_values is not None and not isinstance(start_values, Mapping):
            raise ParameterError("start values are a mapping of COMPONENT.PARAMETER to value, "
                                 f"not a {type(start_values).__name__}")
        checked = [check_start_value(self, key, value) for key, value in (start_values or {}).items()]
        for comp_name, param, typed in checked:
            self.component(comp_name).parameters[param] = typed
        return self


def check_system(system: System) -> None:
    """Refuse a System whose parts are not what it declares (one changed by hand after
    :func:`teleop_system` or a Package): a list of uniquely named Components, of Connections
    with a finite delay ≥ 0, outputs of column → (component, variable), a finite start and
    stop. ``simulate`` and ``write_ssp`` met them as a TypeError or AttributeError inside.

    Raises
    ------
    InputError
        Naming the part and what it must be.
    """
    def refuse(what, value, should):
        raise InputError(f"system {shown(system.name)}: {what} must be {should}, not {shown(value)}")

    if not isinstance(system.name, str) or not system.name:
        refuse("its name", system.name, "a str, not empty")
    for what in ("start_time", "stop_time"):
        if not _finite_number(getattr(system, what)):
            refuse(what, getattr(system, what), "a finite number of seconds")
    if not isinstance(system.components, list) or not all(isinstance(c, Component) for c in system.components):
        refuse("components", system.components, "a list of Component")
    if not system.components:
        refuse("components", system.components, "a list of at least one Component")
    seen = set()
    for c in system.components:
        if not isinstance(c.name, str) or not c.name or c.name in seen:
            refuse("a component's name", c.name, "a str, not empty, that no other component has")
        seen.add(c.name)
        if c.fmu is not None and not isinstance(c.fmu, (str, os.PathLike)):
            refuse(f"the fmu of component {c.name!r}", c.fmu, "a path, or None")
        if not isinstance(c.parameters, dict) or not all(
                isinstance(k, str) and isinstance(v, (numbers.Real, str)) for k, v in c.parameters.items()):
            refuse(f"the parameters of component {c.name!r}", c.parameters, "a dict of name (str) to number or str")
        _check_parameter_kinds(c, refuse)
        if isinstance(c.step_multiple, bool) or not isinstance(c.step_multiple, int) or c.step_multiple < 1:
            refuse(f"the step_multiple of component {c.name!r}", c.step_multiple, "a whole number ≥ 1")
    if not isinstance(system.connections, list) or not all(isinstance(c, Connection) for c in system.connections):
        refuse("connections", system.connections, "a list of Connection")
    for c in system.connections:
        if not all(isinstance(s, str) for s in (c.start, c.start_var, c.end, c.end_var)):
            refuse("a connection's ends", c, "str")
        if not (_finite_number(c.delay) and c.delay >= 0):
            refuse(f"the delay of {c.start}.{c.start_var} -> {c.end}.{c.end_var}", c.delay, "a finite number ≥ 0 [s]")
    if not isinstance(system.outputs, dict) or not all(
            isinstance(k, str) and isinstance(v, (tuple, list)) and len(v) == 2 and all(isinstance(s, str) for s in v)
            for k, v in system.outputs.items()):
        refuse("outputs", system.outputs, "a dict of column (str) to (component, variable)")


def _check_parameter_kinds(comp: Component, refuse) -> None:
    """A number for a declared Real, Integer or Boolean, within a double's range; a str for
    a String (its value's range is checked where it is used)."""
    try:
        declared = _parameters_of(comp)[0]
    except ParameterError:                 # no FMU, or none readable: the run's loading says so
        return
    for name, value in comp.parameters.items():
        kind = getattr(declared.get(name), "type", None)
        if kind is None:
            continue                       # not a parameter of its FMU: the run names it
        if kind == "String" and not isinstance(value, str):
            refuse(f"{comp.name}.{name}", value, "a str (a String parameter)")
        # a float's NaN or infinity is the parameter's own check's; an int past a double is refused
        if kind != "String" and not (isinstance(value, numbers.Real) and (isinstance(value, float) or finite(value))):
            article = "an" if kind == "Integer" else "a"
            refuse(f"{comp.name}.{name}", value, f"a number a double holds ({article} {kind} parameter)")


def _finite_number(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, numbers.Real) and finite(value)


def wave_connections() -> list[Connection]:
    """Only waves cross component boundaries (docs/architecture.md): side → channel → side."""
    out = []
    for c in ("x", "y", "theta"):
        out += [Connection(MASTER, f"s_out_{c}", CHANNEL, f"s_in_master_{c}"),
                Connection(SLAVE, f"s_out_{c}", CHANNEL, f"s_in_slave_{c}"),
                Connection(CHANNEL, f"s_out_slave_{c}", SLAVE, f"s_in_{c}"),
                Connection(CHANNEL, f"s_out_master_{c}", MASTER, f"s_in_{c}")]
    return out


def _fmu_paths(fmus) -> dict:
    """``teleop_system``'s fmus: a mapping of FMU names (MasterSide, Channel, SlaveSide) to
    paths, none of them another name (a misspelt one was found missing only later)."""
    if fmus is None:
        return {}
    if not isinstance(fmus, Mapping):
        raise InputError(f"fmus must be a dict of FMU name to path (fmus.build.build_fmus()), "
                         f"not {type(fmus).__name__}")
    unknown = sorted(map(str, set(fmus) - set(FMU_NAMES.values())))
    if unknown:
        raise InputError(f"fmus: {', '.join(unknown)} is not an FMU of the teleoperator "
                         f"({', '.join(FMU_NAMES.values())})")
    for name, path in fmus.items():
        if path is not None and not isinstance(path, (str, os.PathLike)):
            raise InputError(f"fmus[{name!r}] must be a path, not {type(path).__name__}")
    return fmus


def channel_parameters(config: ChannelConfig) -> dict:
    """The Channel FMU's parameters for a channel configuration."""
    if not isinstance(config, ChannelConfig):
        raise InputError(f"channel must be a ChannelConfig (or network= a NetworkConfig), "
                         f"not {type(config).__name__}")
    p = {"delay": float(config.delay), "jitter": float(config.jitter), "seed": int(config.seed)}
    if config.profile:
        p["delay_profile"] = format_profile(config.profile)
    if config.delay_back is not None:
        p["delay_back"] = float(config.delay_back)
    return p


def channel_config(parameters: dict) -> ChannelConfig:
    """The channel configuration a Channel component's parameters describe."""
    read = {name: parameters[name] for name in _CHANNEL_READS if name in parameters}
    return made_once(_CONFIGS, (), read, lambda: _channel_config(read))


_CHANNEL_READS = ("delay", "delay_profile", "jitter", "seed", "delay_back")
_CONFIGS: dict = {}             # made_once's (a batch asks for every case's several times)


def _channel_config(parameters: dict) -> ChannelConfig:
    defaults = ChannelConfig()
    profile = parameters.get("delay_profile") or None
    return ChannelConfig(delay=float(parameters.get("delay", defaults.delay)),
                         profile=tuple(parse_profile(profile)) if profile else None,
                         jitter=float(parameters.get("jitter", defaults.jitter)),
                         seed=int(parameters.get("seed", defaults.seed)),
                         delay_back=delay_back_of(float(parameters.get("delay_back", SAME_DELAY))))


def side_parameters(scenario: Scenario, role: str) -> dict:
    """The MasterSide or SlaveSide FMU's parameters that a scenario sets (their ranges are
    checked as start values are, by :func:`teleop_system`).

    Raises
    ------
    InputError
        For joint angles that are not three numbers [rad], or an operator or environment
        that is no model of this project or holds what is not a number.
    """
    q0 = scenario.q0
    if not (isinstance(q0, (tuple, list)) and len(q0) == 3
            and all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in q0)):
        # two angles left the third at the FMU's default, four named a parameter that is not there
        raise InputError(f"scenario {scenario.name!r}: q0 is the 3 joint angles [rad], not {shown(q0)}")
    try:
        model = model_parameters(scenario.operator if role == MASTER else scenario.environment, role)
    except TypeError as e:
        raise InputError(f"scenario {scenario.name!r}: {e}") from None
    return {**{f"q0_{i + 1}": float(v) for i, v in enumerate(q0)}, **model}


def payload_connections() -> list[Connection]:
    """The master's payload (time, node pose, ∫f dt and its flag ``valid``) to the channel,
    and the channel's to the slave (drift compensation): it travels with the master's wave
    samples."""
    return ([Connection(MASTER, f"payload_{s}", CHANNEL, f"payload_in_{s}") for s in PAYLOAD_SUFFIXES]
            + [Connection(CHANNEL, f"payload_out_{s}", SLAVE, f"payload_{s}") for s in PAYLOAD_SUFFIXES])


def remedy_parameters(channel, network, wave_sampling: str = "end", drift_compensation=None,
                      coupling: str = "wave") -> dict:
    """The parameters that turn the remedies of issue 12 on, per component (master, channel,
    slave → {parameter: value}); empty when they are all off. Arguments as for
    :func:`teleop_system`.

    Raises
    ------
    InputError
        A network that is no NetworkConfig or comes with ``channel``, an unknown sampling or
        coupling, a compensation that is none or runs without the waves.
    """
    if network is not None and not isinstance(network, NetworkConfig):
        raise InputError(f"network must be a NetworkConfig, not {network!r}")
    if network is not None and channel is not None:
        raise InputError("give the channel as channel= (delay lines) or network= (packets), not both")
    if wave_sampling not in WAVE_SAMPLINGS:
        raise InputError(f"wave_sampling must be one of {', '.join(WAVE_SAMPLINGS)}, not {wave_sampling!r}")
    if coupling not in COUPLINGS:
        raise InputError(f"coupling must be one of {', '.join(COUPLINGS)}, not {coupling!r}")
    try:
        compensation = as_compensation(drift_compensation)
        traced = network_parameters(network) if network is not None else {}
    except (TypeError, ValueError, OSError) as err:
        raise InputError(str(err)) from None
    if compensation is not None and coupling != "wave":
        raise InputError("drift compensation works on the waves: it needs coupling 'wave'")
    chosen = {name: SIDE_CHOICES[name].index(v) for name, v in (("wave_sampling", wave_sampling),
                                                                ("coupling", coupling)) if v != SIDE_CHOICES[name][0]}
    out = {MASTER: dict(chosen), CHANNEL: {**chosen, **traced}, SLAVE: dict(chosen)}
    if compensation is not None:
        out[SLAVE].update(compensation_parameters(compensation))
        out[CHANNEL]["drift_compensation"] = 1
        out[MASTER]["send_payload"] = 1
    return {name: p for name, p in out.items() if p}


def remedies_of(system: System) -> dict | None:
    """The remedies a teleop system runs with, from its components' parameters: network
    (a NetworkConfig or None), wave_sampling, coupling (the master's) and
    drift_compensation (the slave's DriftCompensation, or None); None when all are off."""
    values = {name: effective_parameters(system.component(name)) for name in (MASTER, CHANNEL, SLAVE)}
    side = side_options(MASTER, values[MASTER])
    remedies = {"network": network_config(values[CHANNEL]), **side,
                "drift_compensation": as_compensation(side_options(SLAVE, values[SLAVE])["compensation"])}
    if (remedies["network"] is None and remedies["drift_compensation"] is None
            and all(side[n] == c[0] for n, c in SIDE_CHOICES.items())):
        return None
    return remedies


def feature_columns(remedies: dict) -> tuple[str, ...]:
    """The columns a run with ``remedies`` adds to ``COLUMNS``: the slave's tank energy [J]
    (compensation), and per direction the packets sent, lost and late and the steps held
    (network)."""
    extra = ()
    if remedies["drift_compensation"] is not None:
        extra += (f"{SLAVE}.tank_energy",)
    if remedies["network"] is not None:
        extra += tuple(f"{CHANNEL}.{c}_to_{d}" for d in (SLAVE, MASTER) for c in CHANNEL_COUNTS)
    return extra


def teleop_system(scenario: Scenario | str, fmus: dict[str, Path] | None = None,
                  channel: ChannelConfig | None = None, start_values: dict | None = None, *,
                  network: NetworkConfig | None = None, wave_sampling: str = "end", drift_compensation=None,
                  coupling: str = "wave") -> System:
    """The three-component system of a scenario, parameters bound as the in-process engine
    runs it.

    Parameters
    ----------
    scenario : Scenario or str
        A scenario or its name (``free_space``, ``obstacle``, ``bolt``, ``handle``).
    fmus : dict, optional
        ``MasterSide``, ``SlaveSide`` and ``Channel`` → FMU file; without it the
        components have no FMU, and only the in-process engine runs the system.
    channel : ChannelConfig, optional
        The delay model (a constant ``channel.DEFAULT_DELAY`` by default).
    start_values : dict, optional
        ``{"component.parameter": value}`` bound on top, checked.
    network : NetworkConfig, optional
        A packet network for both directions instead of ``channel``'s delay lines: the
        Channel's ``network`` 1 and the parameters of every setting (issue 12).
    wave_sampling : {"end", "average"}
        The wave the sides send: at the end of the step, or its step average; the
        ``wave_sampling`` parameter of all three components.
    drift_compensation : DriftCompensation, dict or bool, optional
        The slave's tank-paid drift compensation (its ``drift_*`` parameters); the master's
        payload then travels to it through the channel (``payload_*`` connections).
    coupling : {"wave", "power"}
        Scattering, or the baseline without it; the ``coupling`` parameter of all three.

    The remedies' parameters are set, and their connections and result columns (the
    slave's ``tank_energy``, the channel's packet counts) added, only for a remedy that is
    on: the default system is the one of docs/model.md §11.

    Returns
    -------
    System

    Raises
    ------
    InputError
        For remedies that do not go together (see :func:`remedy_parameters`).

    Examples
    --------
    >>> s = teleop_system("obstacle", start_values={"slave.wall_k": 2e4})
    >>> [c.name for c in s.components], s.component("slave").parameters["wall_k"]
    (['master', 'channel', 'slave'], 20000.0)
    """
    system = scenario_system(scenario, fmus, channel, network=network, wave_sampling=wave_sampling,
                             drift_compensation=drift_compensation, coupling=coupling)
    system.with_start_values(start_values)
    complete_remedies(system)
    return system


def scenario_system(scenario: Scenario | str, fmus: dict[str, Path] | None = None,
                    channel: ChannelConfig | None = None, *, network: NetworkConfig | None = None,
                    wave_sampling: str = "end", drift_compensation=None, coupling: str = "wave") -> System:
    """:func:`teleop_system` before its start values and :func:`complete_remedies`: the
    scenario's and the remedies' parameters bound and checked. Many systems that differ only
    in their start values are each a :meth:`System.copy` of one, those bound, then completed.

    Parameters
    ----------
    scenario, fmus, channel, network, wave_sampling, drift_compensation, coupling
        As :func:`teleop_system`'s.

    Returns
    -------
    System
        ``teleop_system(...)`` is ``complete_remedies(scenario_system(...).with_start_values(start_values))``.
    """
    scenario = get_scenario(scenario)
    fmus = _fmu_paths(fmus)

    def fmu(role):
        path = fmus.get(FMU_NAMES[role])
        return Path(path) if path is not None else None

    remedies = remedy_parameters(channel, network, wave_sampling, drift_compensation, coupling)
    components = [Component(MASTER, fmu(MASTER), side_parameters(scenario, MASTER)),
                  Component(CHANNEL, fmu(CHANNEL), channel_parameters(channel or ChannelConfig())),
                  Component(SLAVE, fmu(SLAVE), side_parameters(scenario, SLAVE))]
    outputs = {name: tuple(name.split(".", 1)) for name in COLUMNS[1:]}
    connections = wave_connections()
    if SLAVE in remedies and "drift_compensation" in remedies[SLAVE]:
        connections += payload_connections()
    system = System(components, connections, outputs, 0.0, scenario.stop_time, scenario.name)
    # the remedies' settings are checked as start values are: a send period beyond a 32-bit
    # Integer is refused here as the FMU would refuse it, not run by the in-process engine alone;
    # so are a Scenario's own (a Wall of k = -1 ran)
    system.with_start_values({f"{c.name}.{name}": value for c in (components[0], components[2])
                              for name, value in c.parameters.items()})
    system.with_start_values({f"{role}.{name}": value for role, values in remedies.items()
                              for name, value in values.items()})
    return system


def complete_remedies(system: System) -> System:
    """Make a teleop system's remedies whole, however their parameters were set (keywords
    of :func:`teleop_system` or start values): the channel takes the sides' wave sampling and
    coupling, which must agree; with drift compensation on, the master sends its payload, the
    channel carries it and the payload connections are there; the result records the columns
    of the remedies that are on (:func:`feature_columns`).

    Raises
    ------
    ParameterError
        For sides that disagree, or settings each in range that the physics refuses together.
    """
    return completed_remedies(system)[0]


def completed_remedies(system: System) -> tuple[System, dict | None]:
    """:func:`complete_remedies` of ``system``, and the remedies it then runs with
    (``remedies_of``; None when all are off, or for a system that is no teleoperator)."""
    names = {c.name for c in system.components}
    if not {MASTER, CHANNEL, SLAVE} <= names:
        return system, None
    values = {name: effective_parameters(system.component(name)) for name in (MASTER, SLAVE)}
    for choice in SIDE_CHOICES:
        if values[MASTER].get(choice, 0) != values[SLAVE].get(choice, 0):
            raise ParameterError(f"master.{choice} = {values[MASTER].get(choice)} and slave.{choice} = "
                                 f"{values[SLAVE].get(choice)}: both sides must have the same {choice}")
        if values[MASTER].get(choice, 0):
            system.component(CHANNEL).parameters[choice] = values[MASTER][choice]
    channel = effective_parameters(system.component(CHANNEL))
    _check_network_only(channel)
    try:
        # the delay lines' settings refused as the Channel would refuse them, at its initialization
        for name in ("delay_profile", "trace"):      # an archive's, named as a --set's are
            if isinstance(channel.get(name), str):
                parameter("Channel", name).check(channel[name], CHANNEL)
        channel_config(channel)
        on = remedies_of(system)
    except ValueError as err:
        raise ParameterError(str(err)) from None
    if on is None:
        return system, None
    if on["drift_compensation"] is not None:
        system.component(MASTER).parameters["send_payload"] = 1
        system.component(CHANNEL).parameters["drift_compensation"] = 1
        present = set(system.connections)
        system.connections += [c for c in payload_connections() if c not in present]
    system.outputs.update((name, tuple(name.split(".", 1))) for name in feature_columns(on))
    return system, remedies_of(system)


def _check_network_only(values: dict) -> None:
    """ParameterError for a setting of the packet network given to a channel of delay lines
    (``network`` 0): nothing would read it, and the run would silently ignore it."""
    if values.get("network", 0):
        return
    for name in NETWORK_ONLY:
        if name in values and values[name] != parameter("Channel", name).default:
            raise ParameterError(f"channel.{name} = {values[name]!r} is a setting of the packet network, and "
                                 "channel.network is 0 (the delay lines): nothing would read it; set "
                                 "channel.network 1, or leave it")


# -- checking start values ----------------------------------------------------------------------

_DESCRIBED: dict = {}


def _parameters_of(comp: Component) -> tuple[dict, str | None]:
    """The parameters a component declares (name → fmpy ScalarVariable, or the table's
    row), and the name of the project's FMU it is (None for another FMU)."""
    if comp.fmu is None:
        model = FMU_NAMES.get(comp.name)
        if model is None:
            raise ParameterError(f"component {comp.name!r} has no FMU whose parameters could be checked")
        return _BY_NAME[model], model
    key = str(comp.fmu)
    if key not in _DESCRIBED:
        from fmpy import read_model_description
        try:
            input_file(comp.fmu)            # a FIFO held the reader, /dev/zero filled the memory
        except InputError as e:
            raise ParameterError(f"component {comp.name!r}: {e}") from None
        try:
            md = read_model_description(key)
        except Exception as e:
            raise ParameterError(f"component {comp.name!r}: {comp.fmu} has no readable modelDescription ({e})") from None
        _DESCRIBED[key] = ({v.name: v for v in md.modelVariables if v.causality == "parameter"},
                           md.modelName if md.modelName in PARAMETERS else None)
    return _DESCRIBED[key]


_BY_NAME = {model: {row.name: row for row in rows} for model, rows in PARAMETERS.items()}


def effective_parameters(comp: Component) -> dict:
    """Every parameter of a component with the value it runs with: the declared start
    value, or the value bound."""
    declared, _ = _parameters_of(comp)
    starts = _STARTS.get(id(declared))
    if starts is None or starts[0] is not declared:
        # the declarations are kept for the process (_BY_NAME, _DESCRIBED): their start
        # values are read once, not once per run of a sweep
        starts = _STARTS[id(declared)] = (declared, {
            name: getattr(v, "default", None) if not hasattr(v, "start") else _start(v)
            for name, v in declared.items()})
    return {**starts[1], **comp.parameters}


_STARTS: dict = {}          # id of a declaration table -> (the table, its start values)


def _start(variable):
    """A modelDescription start value as the Python value of its type."""
    text = variable.start
    if text is None:
        return None
    try:
        return _typed(variable.type, text if variable.type != "Real" else float(text))
    except (TypeError, ValueError):
        return text


def parameter_table(fmu: str | os.PathLike) -> list[dict]:
    """Every parameter an FMU declares, read from its modelDescription: name, type, start,
    unit, min, max and description, in the order declared."""
    from fmpy import read_model_description
    try:
        md = read_model_description(str(fmu))
    except Exception as e:
        raise InputError(f"{fmu}: no readable modelDescription ({e})") from None
    return [{"name": v.name, "type": v.type, "start": v.start, "unit": v.unit or getattr(v, "declaredType", None),
             "min": v.min, "max": v.max, "description": v.description or ""}
            for v in md.modelVariables if v.causality == "parameter"]


def _typed(kind: str, value):
    """``value`` as the Python value of an FMI type; ValueError when it is not one."""
    if kind == "Real":
        if isinstance(value, bool):
            raise ValueError
        v = float(value)
        if not math.isfinite(v):
            raise ValueError
        return v
    if kind in ("Integer", "Enumeration"):
        if isinstance(value, (bool, float)):
            raise ValueError            # a Real is no Integer, even 2.0: SSP types its values
        v = int(value) if not isinstance(value, str) else int(value.strip())
        if not INT32[0] <= v <= INT32[1]:
            raise ValueError
        return v
    if kind == "Boolean":
        if isinstance(value, bool):
            return value
        text = str(value).strip().lower()
        if text not in ("true", "false", "1", "0"):
            raise ValueError
        return text in ("true", "1")
    return str(value)


def check_parameter_name(system: System, key: str):
    """The component, parameter, declared variable and FMU model name (None for another FMU)
    that ``component.parameter`` names.

    Raises
    ------
    ParameterError
        For a key that is not ``component.parameter``, or an unknown component or parameter.
    """
    comp_name, dot, param = str(key).partition(".")
    if not (dot and comp_name and param):
        raise ParameterError(f"{key!r}: expected COMPONENT.PARAMETER")
    try:
        comp = system.component(comp_name)
    except KeyError:
        raise ParameterError(f"{key}: the system has no component {comp_name!r} "
                             f"(it has {', '.join(c.name for c in system.components)})") from None
    declared, model = _parameters_of(comp)
    v = declared.get(param)
    if v is None:
        raise ParameterError(f"{key}: component {comp_name!r} has no parameter {param!r}")
    return comp_name, param, v, model


def check_sides(system: System, h: float) -> None:
    """Refuse before a run the parameters of a side, each in range, that it cannot start from
    together (b = 1e-320 divides its waves by zero: ``master_slave.Side`` refuses a start
    that is not finite), by building the side as its FMU and the in-process engine do
    (``fmus.parameters.build_side``), for steps of h [s] at its step multiple: its FMU
    refuses them only at its initialisation, as a failed run.

    Raises
    ------
    ParameterError
        The side's reason, as the in-process engine gives it.
    """
    for comp in system.components:
        try:
            model = _parameters_of(comp)[1]
        except ParameterError:            # no FMU, or none readable: the run's loading says so
            continue
        if model in SIDE_MODELS:
            try:
                build_side(SIDE_MODELS[model], effective_parameters(comp), h * comp.step_multiple, system.start_time)
            except ValueError as e:
                # "operator_model = 3 …" of an archive's binding: named as a --set names it
                reason, first = str(e), str(e).split(" ", 1)[0]
                raise ParameterError(f"{comp.name}.{reason}" if first in _parameters_of(comp)[0] else reason) from None


SIDE_MODELS = {"MasterSide": MASTER, "SlaveSide": SLAVE}       # a side FMU's model → its role


def check_step(system: System, h: float) -> list[tuple[str, int, int]]:
    """Refuse before a run a communication step h [s] that a side of this project cannot take
    (more RK4 substeps than ``master_slave.side.substeps_of`` allows): its FMU refuses it only
    at the first doStep, as a failed run.

    Returns
    -------
    list of (str, int, int)
        Each side's component name, step multiple and RK4 substeps a step of its own.

    Raises
    ------
    InputError
        The substeps' reason, as the in-process engine gives it.
    """
    out = []
    for comp in system.components:
        try:
            model = _parameters_of(comp)[1]
        except ParameterError:            # no FMU, or none readable: the run's loading says so
            continue
        if model in ("MasterSide", "SlaveSide"):
            largest = effective_parameters(comp).get("max_internal_step")
            if not (isinstance(largest, float) and largest > 0.0):
                continue                  # not a step at all: the parameter's own check says so
            try:
                out.append((comp.name, comp.step_multiple, substeps_of(h * comp.step_multiple, largest)))
            except ValueError as e:
                raise InputError(str(e)) from None
    return out


def check_start_value(system: System, key: str, value: object) -> tuple[str, str, object]:
    """Check ``component.parameter`` = ``value`` against the component's modelDescription.

    Returns
    -------
    (component, parameter, typed value)

    Raises
    ------
    ParameterError
        For a key that is not ``component.parameter``, an unknown component or parameter,
        or a value that is not of the parameter's type (a 32-bit Integer, a finite Real)
        or outside its declared ``min``/``max``.
    """
    comp_name, param, v, model = check_parameter_name(system, key)
    typed = check_value(key, v, value, ranges=model is None)
    if model is not None:
        # the project's FMUs: the ranges of the physics (an open bound, a profile's rows), as the
        # FMU itself checks them at initialization
        try:
            typed = check_parameter(model, param, typed)
        except ValueError as e:
            raise ParameterError(f"{comp_name}.{str(e).split('.', 1)[1] if str(e).startswith(model) else e}") from None
    return comp_name, param, typed


def check_value(key: str, variable: object, value: object, ranges: bool = True) -> object:
    """``value`` as the type of ``variable`` (an fmpy ScalarVariable, or what has its
    ``type``, ``min`` and ``max``), checked against its range.

    Raises
    ------
    ParameterError
        One line naming ``key``, the value and what it must be.
    """
    try:
        typed = _typed(variable.type, value)
    except (TypeError, ValueError, OverflowError):          # OverflowError: an int beyond any float
        kind = variable.type
        what = "a 32-bit Integer" if kind == "Integer" else "a finite Real" if kind == "Real" else kind
        low, high = getattr(variable, "min", None), getattr(variable, "max", None)
        # a number that is no whole number: say which whole numbers are
        valid = "" if kind != "Integer" or not isinstance(value, float) or (low is None and high is None) else \
            f" (valid range [{low if low is not None else '-inf'}, {high if high is not None else 'inf'}])"
        raise ParameterError(f"{key} is {what}; {shown(value)} is not one{valid}") from None
    low, high = getattr(variable, "min", None), getattr(variable, "max", None)
    if ranges and variable.type in ("Real", "Integer") and ((low is not None and typed < float(low))
                                                 or (high is not None and typed > float(high))):
        raise ParameterError(f"{key} = {shown(value)} is outside its range {declared_range(low, high)}")
    return typed


def declared_range(low, high) -> str:
    """A modelDescription's min and max (text or numbers, None for none) in interval
    notation; a min of the smallest positive double is how this project's FMUs declare
    "above 0" (FMI's min is inclusive), written (0."""
    if low is not None and float(low) == math.ulp(0.0):
        left = "(0"
    else:
        left = "(-inf" if low is None else f"[{number_text(low)}"
    return f"{left}, {'inf)' if high is None else f'{number_text(high)}]'}"


def read_delay_profile(path: str | os.PathLike) -> tuple:
    """Rows of (time [s], delay [s]) from a CSV file of two columns; a header line is allowed.

    Raises
    ------
    InputError
        For a missing or unreadable file, a row that is not two numbers, no rows, or rows
        that are no delay profile (times not increasing, negative delays).
    """
    import csv

    from channel import ProfileDelay
    from channel.delay import bounded_lines, check_table_rows, is_header, table_problem
    p = input_file(path)
    rows = []
    try:
        # utf-8-sig: a byte-order mark (as spreadsheets write) is no part of the first cell
        with open(p, newline="", encoding="utf-8-sig") as f:
            for line_no, rec in enumerate(csv.reader(bounded_lines(f)), 1):
                if not rec or all(not c.strip() for c in rec):
                    continue
                if line_no == 1 and is_header(rec):
                    continue
                try:
                    if len(rec) != 2:
                        raise ValueError
                    t, d = (float(c) for c in rec)
                except ValueError:
                    raise InputError(f"{p}:{line_no}: expected two numbers, time and delay") from None
                try:
                    check_table_rows(len(rows) + 1, str(p))
                except ValueError as e:
                    raise InputError(str(e)) from None
                rows.append((t, d))
    except (UnicodeDecodeError, csv.Error, OSError) as e:
        raise InputError(table_problem(p, e)) from None
    if not rows:
        raise InputError(f"{p} holds no (time, delay) rows")
    try:
        ProfileDelay(*zip(*rows))
    except ValueError as e:
        raise InputError(f"{p}: {e}") from None
    return tuple(rows)
