"""The communication channel: wave delay lines with constant, profiled or jittered delay,
and the energy in transit (MODEL.md §5). Plain Python, no FMI."""

from .delay import ConstantDelay, JitterDelay, ProfileDelay, make_delay_model
from .line import DelayLine, WaveChannel, delay_steps

__all__ = ["ConstantDelay", "ProfileDelay", "JitterDelay", "make_delay_model", "DelayLine", "WaveChannel", "delay_steps"]
