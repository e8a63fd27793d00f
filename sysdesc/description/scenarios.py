"""The four scenarios of the paper's §4, as data (docs/model.md §9)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from master_slave import Bolt, CircleTrajectory, ConstantWrench, GripHandle, Hand, NoContact, PlanarArm, Wall
from master_slave.models import Q0

from ..errors import InputError

@dataclass(frozen=True)
class Scenario:
    """A teleoperation task: initial joint angles q0 [rad] (both arms), the operator model
    on the master, the environment model on the slave, and the default stop time [s]."""

    name: str
    description: str
    q0: tuple[float, float, float]
    operator: object
    environment: object
    stop_time: float


def _handle_q0():
    return tuple(PlanarArm().inverse_kinematics((1.0, 0.3, math.pi / 2)))


SCENARIOS = {
    "free_space": Scenario(
        "free_space", "push of (10 N, 0, 0) for 2 s, no environment (Fig. 4)",
        Q0, ConstantWrench(fx=10.0, fy=0.0, m=0.0, t_on=0.0, t_off=2.0), NoContact(), 6.0),
    "obstacle": Scenario(
        "obstacle", "push of (10 N, 0, 0) for 2 s against a wall at x = 1.3 m (Fig. 5)",
        Q0, ConstantWrench(fx=10.0, fy=0.0, m=0.0, t_on=0.0, t_off=2.0), Wall(x_w=1.3), 6.0),
    "bolt": Scenario(
        "bolt", "torque of 10 N m for 2 s on a bolt at (1, 0) (Fig. 6 left)",
        Q0, ConstantWrench(fx=0.0, fy=0.0, m=10.0, t_on=0.0, t_off=2.0), Bolt(cx=1.0, cy=0.0), 6.0),
    "handle": Scenario(
        "handle", "hand turning a grip handle about (1, 0), r = 0.3 m, once in 8 s (Fig. 6 right)",
        _handle_q0(),
        Hand(trajectory=CircleTrajectory(cx=1.0, cy=0.0, r=0.3, phi0=math.pi / 2, turns=1.0, duration=8.0)),
        GripHandle(cx=1.0, cy=0.0, r=0.3), 10.0),
}


def get_scenario(name: str | Scenario) -> Scenario:
    """The scenario called ``name`` (a Scenario is itself); an InputError listing the
    scenarios otherwise."""
    if isinstance(name, Scenario):
        return name
    if not isinstance(name, str):
        raise InputError(f"a scenario is a Scenario or one of {', '.join(SCENARIOS)}, not {type(name).__name__}")
    try:
        return SCENARIOS[name]
    except KeyError:
        raise InputError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}") from None
