"""The two sides of the bilateral teleoperator: planar arms, intrinsically passive
controllers and scattering ports, in plain Python (no FMI). See docs/model.md."""

from .arm import ArmParameters, PlanarArm
from .models import Bolt, CircleTrajectory, ConstantWrench, GripHandle, Hand, NoContact, Wall
from .side import IPCParameters, Side

__all__ = ["ArmParameters", "PlanarArm", "IPCParameters", "Side", "NoContact", "ConstantWrench",
           "Hand", "CircleTrajectory", "Wall", "Bolt", "GripHandle"]
