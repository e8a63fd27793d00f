"""What a delay model is: a callable T(t) [s] with a ``kind`` and a ``max_delay()``."""

from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class DelayModel(Protocol):
    """The delay T(t) [s] of the sample received at time t, as in s⁻(t) = s⁺(t − T(t))
    (docs/model.md §6); ``max_delay()`` bounds it [s] and ``kind`` names the model (``constant``,
    ``profile``, ``jitter``). A model that draws random numbers keeps its generator's state
    in ``get_state()``/``set_state()``, so that an FMU's state holds it.

    Examples
    --------
    >>> from channel import ProfileDelay
    >>> d = ProfileDelay((0.0, 1.0), (0.1, 0.3))
    >>> isinstance(d, DelayModel), d(0.5), d.max_delay()
    (True, 0.2, 0.3)
    """

    kind: str

    def __call__(self, t: float) -> float:
        ...

    def max_delay(self) -> float:
        ...
