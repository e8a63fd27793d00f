"""What an operator or environment model is, for type checkers and for readers: any object
with a ``kind`` and a ``wrench(t, pose, twist)`` method (docs/model.md §7)."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

Pose = tuple[float, float, float]       # (x [m], y [m], θ [rad])
Twist = tuple[float, float, float]      # (ẋ [m/s], ẏ [m/s], ω [rad/s])
Wrench = tuple[float, float, float]     # (Fx [N], Fy [N], M [N m])


@runtime_checkable
class WrenchModel(Protocol):
    """An operator (master side) or environment (slave side) model.

    ``wrench(t, pose, twist)`` is the wrench W_ext the model applies to the end effector at
    time t [s], given the end effector's pose and twist. It must be a function of its
    arguments only (RK4 evaluates it at intermediate stages), and ``kind`` names the model
    (``none``, ``wrench``, ``hand``, ``wall``, ``bolt``, ``handle``).

    Examples
    --------
    >>> from master_slave import Wall
    >>> isinstance(Wall(), WrenchModel)
    True
    >>> Wall(x_w=1.0).wrench(0.0, (1.5, 0.0, 0.0), (0.0, 0.0, 0.0))     # 1e4 N/m × 0.5 m, pushing back
    (-5000.0, 0.0, 0.0)
    """

    kind: str

    def wrench(self, t: float, pose: Pose, twist: Twist) -> Wrench:
        ...
