"""The settings of the channel as one record, shared by the in-process engine, the Channel
FMU's parameters and the command line."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from .delay import (DEFAULT_DELAY, check_delay_back, checked_seed, direction_delay, finite, make_delay_model, shown,
                    unsigned_zero)
from .line import DelayLine, WaveChannel, delay_steps


def _non_negative(name: str, value: float) -> None:
    # numbers.Real: numpy's scalars too (an np.int64 0 was refused as no number)
    real = type(value) is float or (not isinstance(value, bool) and isinstance(value, numbers.Real))
    if not (real and finite(value) and value >= 0.0):
        raise ValueError(f"channel {name} must be a non-negative number of seconds, not {shown(value)}")


@dataclass(frozen=True)
class ChannelConfig:
    """The channel's delay model (docs/model.md §6).

    Parameters
    ----------
    delay : float
        Constant one-way delay [s] from master to slave, T₁, and back, T₂, unless
        ``delay_back`` is given; ignored when ``profile`` is given.
    profile : tuple of (float, float), optional
        A varying delay: rows of (time [s], delay [s]), linear in between, held outside.
    jitter : float
        Standard deviation of Gaussian jitter drawn each step and added to the delay [s].
    seed : int
        Seed of the jitter's random generator.
    delay_back : float, optional
        T₂ [s] from slave to master, when it is not T₁ (refused with a profile).

    Examples
    --------
    >>> ChannelConfig(delay=0.05).describe(1e-3)["delay_steps"]
    50
    """

    delay: float = DEFAULT_DELAY
    profile: tuple | None = None
    jitter: float = 0.0
    seed: int = 0
    delay_back: float | None = None

    def __post_init__(self):
        _non_negative("delay", self.delay)
        _non_negative("jitter", self.jitter)
        object.__setattr__(self, "seed", checked_seed(self.seed, "channel seed"))
        check_delay_back(self.delay_back, self.profile)
        # −0 s is 0 s: recorded, and titled, as such
        object.__setattr__(self, "delay", unsigned_zero(self.delay))
        object.__setattr__(self, "delay_back", unsigned_zero(self.delay_back))
        if self.profile is not None:
            try:
                rows = tuple((float(t), float(d)) for t, d in self.profile)
            except (TypeError, ValueError, OverflowError):
                raise ValueError(f"channel profile must be (time, delay) pairs [s], not {shown(self.profile)}") from None
            object.__setattr__(self, "profile", rows)
            make_delay_model(profile=self.profile)       # checks the rows

    @property
    def kind(self) -> str:
        """``constant``, ``profile`` or ``jitter``: the delay model a run has."""
        return "jitter" if self.jitter > 0.0 else "profile" if self.profile else "constant"

    def delay_of(self, direction: int) -> float:
        """The constant delay [s] of one direction (0 to the slave, 1 to the master): T₁ or T₂."""
        return direction_delay(self.delay, self.delay_back, direction)

    def model(self, direction: int):
        """The delay model of one direction (0 to the slave, 1 to the master)."""
        return make_delay_model(self.delay, self.profile, self.jitter, self.seed, direction, self.delay_back)

    def build(self, h: float, t0: float = 0.0, *, passive: bool = True) -> WaveChannel:
        """The two delay lines for a communication step h [s] from time t0 [s]; with
        ``passive=False`` they deliver samples unscaled (power coupling)."""
        return WaveChannel(DelayLine(self.model(0), h, t0, passive=passive),
                           DelayLine(self.model(1), h, t0, passive=passive))

    def describe(self, h: float) -> dict:
        """The delay model and its settings as a JSON-ready dict, for a step h [s]."""
        d = {"kind": self.kind}
        if self.profile:
            d["profile"] = [list(r) for r in self.profile]
        else:
            d.update(delay=self.delay, delay_steps=delay_steps(self.delay, h),
                     delay_realised=delay_steps(self.delay, h) * h)
            if self.delay_back is not None:
                back = self.delay_of(1)
                d.update(delay_back=back, delay_back_steps=delay_steps(back, h),
                         delay_back_realised=delay_steps(back, h) * h)
        if self.jitter > 0.0:
            d.update(jitter=self.jitter, seed=self.seed)
        return d
