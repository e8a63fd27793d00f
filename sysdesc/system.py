"""A co-simulation system: components (FMUs with parameter values), connections between
their variables, and which outputs to record — the content of an SSP SystemStructure, in
plain data classes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from fmus.support import format_profile, model_parameters

from .engine import COLUMNS, ChannelConfig
from .scenarios import Scenario, get_scenario

MASTER, CHANNEL, SLAVE = "master", "channel", "slave"


@dataclass
class Component:
    """An FMU instance: its name in the system, the FMU file and parameter start values."""

    name: str
    fmu: Path
    parameters: dict = field(default_factory=dict)
    step_multiple: int = 1            # steps every step_multiple base steps (multi-rate)


@dataclass(frozen=True)
class Connection:
    """Output ``start.var`` of one component feeds input ``end.var`` of another."""

    start: str
    start_var: str
    end: str
    end_var: str
    delay: float = 0.0                # transport delay [s], realised by the orchestrator


@dataclass
class System:
    components: list[Component]
    connections: list[Connection]
    outputs: dict[str, tuple[str, str]]          # result column -> (component, variable)
    start_time: float = 0.0
    stop_time: float = 6.0
    name: str = "teleop"

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(f"no component {name!r} in system {self.name!r}")


def wave_connections() -> list[Connection]:
    """Only waves cross component boundaries (ARCHITECTURE.md): side → channel → side."""
    out = []
    for c in ("x", "y", "theta"):
        out += [Connection(MASTER, f"s_out_{c}", CHANNEL, f"s_in_master_{c}"),
                Connection(SLAVE, f"s_out_{c}", CHANNEL, f"s_in_slave_{c}"),
                Connection(CHANNEL, f"s_out_slave_{c}", SLAVE, f"s_in_{c}"),
                Connection(CHANNEL, f"s_out_master_{c}", MASTER, f"s_in_{c}")]
    return out


def channel_parameters(config: ChannelConfig) -> dict:
    p = {"delay": float(config.delay), "jitter": float(config.jitter), "seed": int(config.seed)}
    if config.profile:
        p["delay_profile"] = format_profile(config.profile)
    return p


def teleop_system(scenario: Scenario | str, fmus: dict[str, Path], channel: ChannelConfig | None = None) -> System:
    """The three-component system of a scenario, parameters bound as the in-process engine
    runs it. ``fmus`` maps MasterSide, SlaveSide and Channel to FMU files."""
    if isinstance(scenario, str):
        scenario = get_scenario(scenario)
    q0 = {f"q0_{i + 1}": float(v) for i, v in enumerate(scenario.q0)}
    master = {**q0, "operator_model": 0, **model_parameters(scenario.operator)}
    slave = {**q0, "environment_model": 0, **model_parameters(scenario.environment)}
    components = [Component(MASTER, Path(fmus["MasterSide"]), master),
                  Component(CHANNEL, Path(fmus["Channel"]), channel_parameters(channel or ChannelConfig())),
                  Component(SLAVE, Path(fmus["SlaveSide"]), slave)]
    outputs = {name: tuple(name.split(".", 1)) for name in COLUMNS[1:]}
    return System(components, wave_connections(), outputs, 0.0, scenario.stop_time, scenario.name)
