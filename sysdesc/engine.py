"""The in-process engine: master side, channel and slave side stepped in one Python loop.

It has the semantics of a fixed-step Jacobi co-simulation of the three components, so that
the FMU co-simulation can reproduce it: at every communication point t_k = t0 + k·h each
component's outputs are read, then every component steps from t_k to t_{k+1} on the inputs
read at t_k. The wave a side receives is held over the step (MODEL.md §9); the channel's
delay counts the one step of exchange latency (channel.line).
"""

from __future__ import annotations

import contextlib
import math
import sys
import time as _time
from dataclasses import dataclass, field

import numpy as np

from channel import DelayLine, WaveChannel, delay_steps, make_delay_model
from master_slave import Side

from .results import Recorder, ResultFile
from .scenarios import Scenario, get_scenario

SIDE_COLUMNS = {
    "master": ("ee_x", "ee_y", "ee_theta", "op_fx", "op_fy", "op_m",
               "energy_stored", "energy_dissipated", "energy_port", "work_op"),
    "slave": ("ee_x", "ee_y", "ee_theta", "env_fx", "env_fy", "env_m",
              "energy_stored", "energy_dissipated", "energy_port", "work_env"),
}
CHANNEL_COLUMNS = ("energy", "delay_to_slave", "delay_to_master")
COLUMNS = (("time",) + tuple(f"master.{c}" for c in SIDE_COLUMNS["master"])
           + tuple(f"slave.{c}" for c in SIDE_COLUMNS["slave"])
           + tuple(f"channel.{c}" for c in CHANNEL_COLUMNS))


def check_positive(name: str, value: float) -> float:
    value = float(value)
    if not (value > 0.0 and math.isfinite(value)):
        raise ValueError(f"{name} must be a positive number, not {value}")
    return value


def check_non_negative(name: str, value: float) -> float:
    value = float(value)
    if not (value >= 0.0 and math.isfinite(value)):
        raise ValueError(f"{name} must be a non-negative number, not {value}")
    return value


def number_of_steps(stop_time: float, h: float) -> int:
    """Communication steps to reach stop_time [s]: the last point is the first t_k ≥ stop."""
    return max(0, math.ceil(stop_time / h - 1e-9))


@dataclass
class ChannelConfig:
    """The channel's delay model: constant ``delay`` [s], or a ``profile`` of (time [s],
    delay [s]) rows, with optional Gaussian ``jitter`` [s] from ``seed``."""

    delay: float = 0.2
    profile: tuple | None = None
    jitter: float = 0.0
    seed: int = 0

    def __post_init__(self):
        check_non_negative("delay", self.delay)
        check_non_negative("jitter", self.jitter)

    def model(self, direction: int):
        return make_delay_model(self.delay, self.profile, self.jitter, self.seed, direction)

    def build(self, h: float, t0: float = 0.0) -> WaveChannel:
        return WaveChannel(DelayLine(self.model(0), h, t0), DelayLine(self.model(1), h, t0))

    def describe(self, h: float) -> dict:
        if self.profile:
            d = {"kind": "profile", "profile": [list(r) for r in self.profile]}
        else:
            d = {"kind": "constant", "delay": self.delay, "delay_steps": delay_steps(self.delay, h),
                 "delay_realised": delay_steps(self.delay, h) * h}
        if self.jitter > 0.0:
            d.update(jitter=self.jitter, seed=self.seed)
        return d


@dataclass
class Result:
    """A run: ``names`` of the columns (time first), ``data`` (rows × columns) and metadata."""

    names: tuple[str, ...]
    data: np.ndarray
    meta: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, self.names.index(name)]

    def structured(self) -> np.ndarray:
        """The result as a structured array, the form fmpy's CSV writer and
        ``validate_result`` take."""
        dtype = np.dtype([(n, np.float64) for n in self.names])
        return np.ascontiguousarray(self.data).view(dtype).reshape(-1)


def build_system(scenario: Scenario, h: float = 1e-3, channel: ChannelConfig | None = None):
    """The three components of a scenario: (master side, channel, slave side)."""
    master = Side("master", scenario.operator, scenario.q0, h)
    slave = Side("slave", scenario.environment, scenario.q0, h)
    return master, (channel or ChannelConfig()).build(h), slave


class Progress:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal."""

    def __init__(self, total: int, enabled: bool = True):
        self.total, self.last = total, -1
        self.enabled = enabled and total > 0 and sys.stderr.isatty()

    def update(self, k: int) -> None:
        if self.enabled:
            pct = 100 * k // self.total
            if pct != self.last:
                self.last = pct
                sys.stderr.write(f"\r[{'#' * (pct // 4):<25}] {pct:3d}%")
                sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r" + " " * 34 + "\r")
            sys.stderr.flush()


def whole_steps(duration: float, h: float) -> int:
    """A duration [s] in whole steps of h: the nearest, halves up."""
    return int(math.floor(duration / h + 0.5 + 1e-9))


def recording_stride(output_interval: float | None, h: float) -> int:
    """Steps between recorded rows: output_interval [s] rounded to whole steps, at least one."""
    if output_interval is None:
        return 1
    return max(1, whole_steps(check_positive("output interval", output_interval), h))


def versions() -> dict:
    """Versions of Python and of the packages a result depends on."""
    from importlib.metadata import PackageNotFoundError, version
    out = {"python": sys.version.split()[0]}
    for pkg in ("ipc-teleop", "numpy", "fmpy", "pythonfmu"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def run_python(scenario: Scenario | str, step: float = 1e-3, stop_time: float | None = None,
               channel: ChannelConfig | None = None, output_interval: float | None = None,
               progress: bool = False, out=None) -> Result:
    """Run a scenario in process with communication step ``step`` [s] up to ``stop_time`` [s]
    (the scenario's own by default), recording every ``output_interval`` [s] (every step by
    default, and always the last point). With ``out`` (a CSV path) the rows stream to that
    file as the run goes and the Result keeps none of them (``data`` is None)."""
    if isinstance(scenario, str):
        scenario = get_scenario(scenario)
    h = check_positive("step", step)
    stop = scenario.stop_time if stop_time is None else check_non_negative("stop time", stop_time)
    channel = channel or ChannelConfig()
    master, line, slave = build_system(scenario, h, channel)
    n = number_of_steps(stop, h)
    every = recording_stride(output_interval, h)
    sink = ResultFile(out, COLUMNS) if out is not None else None
    with sink or contextlib.nullcontext():
        rec = Recorder(COLUMNS, n // every + 2, sink)
        bar = Progress(n, progress)
        wall = _time.perf_counter()

        def record():
            rec.add((master.time,) + master.observe() + slave.observe()
                    + (line.energy, line.to_slave.delay_now * h, line.to_master.delay_now * h))

        s_m, s_s = master.wave_out(), slave.wave_out()
        to_slave, to_master = line.outputs
        record()
        for k in range(n):
            next_m = master.step(to_master)
            next_s = slave.step(to_slave)
            to_slave, to_master = line.step(s_m, s_s)
            s_m, s_s = next_m, next_s
            if (k + 1) % every == 0 or k + 1 == n:
                record()
                bar.update(k + 1)
        bar.close()
        wall = _time.perf_counter() - wall
        data = rec.finish()
        meta = {"scenario": scenario.name, "engine": "python", "step": h, "steps": n,
                "stop_time": n * h, "output_interval": every * h, "rows": rec.rows,
                "channel": channel.describe(h), "wall_time": wall,
                "real_time_factor": (n * h / wall) if wall > 0 else None, "versions": versions()}
        if sink is not None:
            sink.commit(meta)
    return Result(COLUMNS, data, meta)
