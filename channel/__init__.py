"""The communication channel: wave delay lines with constant, profiled or jittered delay,
a packet network (per-packet delay, ordering, loss, receivers), and the energy in transit
(docs/model.md §6). Plain Python, no FMI."""

from .config import ChannelConfig
from .delay import DEFAULT_DELAY, ConstantDelay, JitterDelay, ProfileDelay, make_delay_model
from .line import STEP_TOLERANCE, DelayLine, WaveChannel, delay_steps, whole_steps
from .network import NetworkConfig, NetworkLine, make_network_line
from .packets import (AR1Jitter, BernoulliLoss, ExponentialJitter, GilbertElliottLoss, TraceDelay,
                      read_delay_trace)

__all__ = ["ChannelConfig", "DEFAULT_DELAY", "ConstantDelay", "ProfileDelay", "JitterDelay", "make_delay_model",
           "DelayLine", "WaveChannel", "delay_steps", "whole_steps", "STEP_TOLERANCE",
           "NetworkConfig", "NetworkLine", "make_network_line", "ExponentialJitter", "AR1Jitter",
           "TraceDelay", "read_delay_trace", "BernoulliLoss", "GilbertElliottLoss"]
