"""What every run does around its loop, for both engines: check the settings, count the
steps, record (in memory or streamed to a file), draw progress, time the loop and write one
record of what ran. The in-process engine and the orchestrator differ only in their loop,
so their results and JSON sidecars have the same shape.
"""

from __future__ import annotations

import math
import numbers
import signal
import sys
import time as _time
from pathlib import Path
from typing import TYPE_CHECKING

from channel import STEP_TOLERANCE, delay_steps, whole_steps
from channel.delay import shown
from fmus.parameters import CHANNEL_COUNTS

from ..description.system import check_sides, check_step
from ..errors import InputError, Interrupted, TeleopError, restore_signals, take_signals
from ..files import output_path
from .results import Recorder, Result, ResultFile, check_columns, delivered, spread, zeroed_column

if TYPE_CHECKING:
    from ..description.system import System

PROGRESS_WIDTH = 25          # characters of the progress bar
MAX_STEPS = 10 ** 8          # steps a run may take unless told it may take more (hours of wall time)
MAX_MEMORY_BYTES = 2 << 30   # rows a run keeps in memory, when it does not stream them to a file
TIME_RESOLUTION = 1e-3       # the most a time t_k may be off (its double's ulp), as a share of the step


def check_positive(name: str, value: object) -> float:
    """``value`` as a float, or an InputError naming ``name`` when it is not a positive
    finite number."""
    v = _number(name, value, "positive")
    if not (v > 0.0 and math.isfinite(v)):
        raise InputError(f"{name} must be a positive number, not {shown(value)}")
    return v


def check_non_negative(name: str, value: object) -> float:
    """``value`` as a float, or an InputError naming ``name`` when it is negative, NaN or
    infinite."""
    v = _number(name, value, "non-negative")
    if not (v >= 0.0 and math.isfinite(v)):
        raise InputError(f"{name} must be a non-negative number, not {shown(value)}")
    return v


def check_finite(name: str, value: object) -> float:
    """``value`` as a float, or an InputError naming ``name`` when it is NaN or infinite."""
    v = _number(name, value, "finite")
    if not math.isfinite(v):
        raise InputError(f"{name} must be a finite number, not {shown(value)}")
    return v


def _number(name: str, value: object, kind: str) -> float:
    # a number, not what float() also takes: True ran as 1 s, and "0.001" as a step
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"{name} must be a {kind} number, not {shown(value)}")
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{name} must be a {kind} number, not {shown(value)}") from None


def number_of_steps(span: float, h: float) -> int:
    """Communication steps of h [s] to cover ``span`` [s]: the last point is the first
    t_k ≥ t0 + span, at least one step for any span > 0 (a step far longer than the run
    takes one, not none). A count beyond any run (span/h overflowing to infinity) is
    given as 2⁶³, for the caller's limit on steps to refuse."""
    ratio = span / h
    if ratio > 2.0 ** 63:
        return 2 ** 63
    return max(1 if span > 0.0 else 0, math.ceil(ratio - STEP_TOLERANCE))


def steps_within(t0: float, stop: float, h: float, max_steps) -> int:
    """The communication steps of h [s] from t0 to ``stop`` [s] (:func:`number_of_steps`);
    InputError for a limit ``max_steps`` that is no positive whole number, or a count above it."""
    if isinstance(max_steps, bool) or not isinstance(max_steps, numbers.Integral) or max_steps < 1:
        raise InputError(f"the limit on steps (max_steps, --max-steps) must be a positive whole number, "
                         f"not {max_steps!r}")
    n = number_of_steps(stop - t0, h)
    if n > max_steps:
        # the count as the ratio: number_of_steps stops counting at 2⁶³
        raise InputError(f"{(stop - t0) / h:.3g} steps of {h:g} s to reach {stop:g} s: more than the limit of "
                         f"{max_steps:.3g} (raise it with max_steps, or --max-steps)")
    return n


def check_substeps(side: str, steps: int, substeps: int, max_steps: int) -> None:
    """Refuse a side's ``steps`` communication steps of ``substeps`` RK4 substeps each when
    together they are more than ``max_steps``: the limit on a run's steps bounds its work
    too (10⁶ substeps a step, each allowed, ran 10 steps in 3 minutes: hours at 6 s).

    Raises
    ------
    InputError
        Naming the side (``side``, its component's name), the count and the limit.
    """
    if steps * substeps > max_steps:
        # a sweep's row says it too, and a sweep has no option of the limit: say where it is one
        raise InputError(f"{side}: {steps} steps of {substeps} RK4 substeps each: {steps * substeps:.3g} substeps, more "
                         f"than the limit of {max_steps:.3g} (raise max_internal_step; or the limit: max_steps in the "
                         "API, --max-steps of `teleop run`)")


def check_work(system: System, h: float, steps: int, max_steps: int) -> None:
    """Refuse ``steps`` communication steps of h [s] of a system's sides that take RK4
    substeps (:func:`~sysdesc.description.system.check_step`) more than ``max_steps`` in all,
    each side at its own step multiple (:func:`check_substeps`), and sides whose parameters
    give them no finite start (:func:`~sysdesc.description.system.check_sides`)."""
    for name, multiple, substeps in check_step(system, h):
        check_substeps(name, -(-steps // multiple), substeps, max_steps)
    check_sides(system, h)


def recording_stride(output_interval: float | None, h: float) -> int:
    """Steps between recorded rows: ``output_interval`` [s] in whole steps of h [s] (every
    step when None).

    Raises
    ------
    InputError
        When the interval is not a positive whole number of steps; the message names the
        nearest intervals that are.
    """
    if output_interval is None:
        return 1
    interval = check_positive("output interval", output_interval)
    steps = whole_steps(interval, h)
    if interval / h >= 2.0 ** 53:
        # longer than any run (a double no longer tells whole steps apart there): the run's
        # first and last rows, as for any interval beyond its length
        return steps
    if steps < 1 or abs(interval / h - steps) > STEP_TOLERANCE * max(1.0, interval / h):
        below, above = max(1, math.floor(interval / h)), max(1, math.ceil(interval / h))
        nearest = f"{below * h:g} s" + (f" or {above * h:g} s" if above != below else "")
        raise InputError(f"output interval {interval:g} s is not a whole number of steps of {h:g} s; "
                         f"the nearest that are: {nearest}")
    return steps


BYTES_PER_VALUE = 10           # a value of a result CSV as written, at the least (measured: 12)


def _check_room(out: Path, rows: int, columns: int) -> None:
    """Refuse, before it starts, a run whose CSV could not fit on the disk that would hold
    it (hours of steps recorded at every one): it would fail when the disk is full."""
    import shutil
    try:
        usage = shutil.disk_usage(out.parent if str(out.parent) else ".")
    except OSError:
        return                        # the write itself will say what is wrong with the folder
    if usage.total == 0:
        return                        # no disk (/proc): the write says the folder takes no file
    free = usage.free
    need = rows * columns * BYTES_PER_VALUE
    if need > free:
        raise InputError(f"{rows:.3g} rows of {columns} columns would take at least {_bytes(need)}, and "
                         f"{out.parent or '.'} has {_bytes(free)} free: record less often (output_interval) "
                         "or run less long")


def _bytes(n: float) -> str:
    """A size in the largest binary unit it reaches: 0.5 MiB is 512 KiB, not 0.0 GiB."""
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"


def versions(fmi: bool = True) -> dict:
    """Versions of Python and of the packages a result depends on: fmpy and pythonfmu only
    for a run through the FMUs (``fmi``)."""
    from importlib.metadata import PackageNotFoundError, version
    out = {"python": sys.version.split()[0]}
    for pkg in ("ipc-teleop", "numpy") + (("fmpy", "pythonfmu") if fmi else ()):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    return out


def observed(meta: dict, names, last, summary: dict) -> dict:
    """``meta`` completed with what the rows saw: under a varying delay, the min, mean and
    max of each way's delay [s] over the rows after the first (``summary``, by column), and
    over the packet network the counts in the last row ``last``."""
    meta = dict(meta)
    if meta.get("end_to_end_delay") is None and summary:
        # over the recorded rows only: a coarser output interval sees fewer of the delays, and
        # the record says over how many rows its figures are
        rows = meta.get("rows")
        shift = exchange_seconds(meta)
        meta["end_to_end_delay"] = {"varying": True, "over_rows": rows - 1 if isinstance(rows, int) else None, **{
            f"to_{way}_seconds": stats if not shift.get(way) else {k: v + shift[way] for k, v in stats.items()}
            for way, stats in ((name.rsplit("_", 1)[1], stats) for name, stats in summary.items())}}
    packets = {name.split(".", 1)[1]: float(value) for name, value in zip(names, last if last is not None else ())
               if name.startswith("channel.") and name.split("_to_")[0][8:] in PACKET_COUNTS}
    if packets:
        meta["packets"] = packets
    return meta


def exchange_steps(connections) -> dict | None:
    """way ("slave", "master") -> the steps the connections take on the way there, side to
    channel and channel to side (``total_steps`` of :func:`connection_delays`' rows); None
    when a way lacks a connection, or two between the same components differ (a transport
    delay on one wave's axis), or one takes no single number of steps (a multi-rate
    exchange that sees its source's new point at some steps only)."""
    steps = {}
    for c in connections:
        if c["total_steps"] is None:
            return None
        steps.setdefault((c["from"].split(".")[0], c["to"].split(".")[0]), set()).add(int(c["total_steps"]))
    if any(len(v) > 1 for v in steps.values()):
        return None
    try:
        return {"slave": steps[("master", "channel")].pop() + steps[("channel", "slave")].pop(),
                "master": steps[("slave", "channel")].pop() + steps[("channel", "master")].pop()}
    except KeyError:
        return None


def exchange_seconds(meta: dict) -> dict:
    """way ("slave", "master") -> what the connections add to the channel's delay column on
    the way there [s]: their own delays and exchange latencies (under Gauss–Seidel a step
    less on each connection run after its source), as :func:`end_to_end_delay` counts them.
    Empty for metadata that does not say (a sidecar of another make), and for connections
    between the same two components that take unalike steps (:func:`exchange_steps`)."""
    h = meta.get("step")
    try:
        steps = exchange_steps(meta.get("connections") or ())
        if steps is None or not isinstance(h, float) or not math.isfinite(h):
            return {}
        return {way: n * h for way, n in steps.items()}
    except (KeyError, TypeError, AttributeError, ValueError, OverflowError):
        return {}


def summary_of(names, data) -> dict:
    """min, mean and max [s] of the delay columns of rows ``data`` after the first, as
    :meth:`Recorder.summary` keeps them for a run recorded in memory."""
    out, names = {}, list(names)
    if len(data) > 1:
        for name in (n for n in DELAY_COLUMNS if n in names):
            gate = zeroed_column(name)
            zeroed, before = (data[1:, names.index(gate)], data[0, names.index(gate)]) if gate in names else (None, 0.0)
            values = delivered(data[1:, names.index(name)], zeroed, before)
            if len(values):
                out[name] = spread(float(values.min()), float(values.sum()), float(values.max()), len(values))
    return out


PACKET_COUNTS = CHANNEL_COUNTS             # the Channel FMU's, recorded alike by every engine
DELAY_COLUMNS = ("channel.delay_to_slave", "channel.delay_to_master")
CAUGHT_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class DeferredSignals:
    """Within the block, SIGINT, SIGTERM and SIGHUP only note that they came; :meth:`check`
    raises :class:`Interrupted` for them where the caller chooses.

    An FMU made with PythonFMU runs its Python code inside the FMI call: an interrupt raised
    there would become a "fatal" FMU error and lose the reason. Deferred to the orchestrator's
    own code between calls, it becomes a clean interrupt, and every ``finally`` removes what
    was being written. Outside the main thread (where Python cannot install handlers) it
    does nothing.
    """

    def __init__(self):
        self.signum = None
        self._saved = {}

    def _note(self, signum, frame):
        if self.signum is None:
            self.signum = signum

    def check(self) -> None:
        if self.signum is not None:
            raise Interrupted(self.signum)

    def __enter__(self):
        self._saved = take_signals(CAUGHT_SIGNALS, self._note)
        return self

    def __exit__(self, kind, value, tb):
        restore_signals(self._saved)
        if kind is None:
            self.check()


class Progress:
    """A one-line progress bar on stderr, drawn only when stderr is a terminal."""

    def __init__(self, total: int, enabled: bool = True):
        self.total, self.last = total, -1
        stream = sys.stderr
        self.enabled = bool(enabled and total > 0 and stream is not None and stream.isatty())

    def update(self, k: int) -> None:
        if self.enabled:
            pct = 100 * k // self.total
            if pct != self.last:
                self.last = pct
                sys.stderr.write(f"\r[{'#' * (pct * PROGRESS_WIDTH // 100):<{PROGRESS_WIDTH}}] {pct:3d}%")
                sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r" + " " * (PROGRESS_WIDTH + 9) + "\r")
            sys.stderr.flush()
            self.enabled = False


def exchange_latency(gauss_seidel: bool, source_first: bool, m_source: int, m_end: int,
                     delay: int) -> int | None:
    """The steps a connection's exchange adds to its ``delay`` whole steps: −1 where every
    step of its end sees the point its source reaches at that step's end, 0 where none
    does (a slower source's hold is not counted), None where some steps do and others not.

    Only under Gauss–Seidel from an earlier component (``source_first``) can one: its end
    steps at k = j·m_end and sees the source's last point at or before k − delay + 1, a
    point of the source when m_source divides it (the source is read in the last base step
    of its own). So always for m_source = 1, never for m_source = m_end > 1 undelayed."""
    if not (gauss_seidel and source_first):
        return 0
    if (delay - 1) % m_source == 0 and m_end % m_source == 0:
        return -1
    # j·m_end ≡ delay − 1 (mod m_source) has a solution j only when the gcd divides delay − 1
    return 0 if (delay - 1) % math.gcd(m_source, m_end) else None


def connection_delays(system: System, h: float, algorithm: str) -> list[dict]:
    """Per connection of ``system``: the transport delay asked for [s], the whole steps
    realised, and the exchange latency of the algorithm (:func:`exchange_latency`; None,
    and so the total, where it differs from step to step)."""
    order = {c.name: i for i, c in enumerate(system.components)}
    multiple = {c.name: int(c.step_multiple) for c in system.components}
    out = []
    for c in system.connections:
        d = whole_steps(c.delay, h)
        latency = exchange_latency(algorithm == "gauss-seidel", order[c.start] < order[c.end], multiple[c.start],
                                   multiple[c.end], d)
        out.append({"from": f"{c.start}.{c.start_var}", "to": f"{c.end}.{c.end_var}", "delay": float(c.delay),
                    "delay_steps": d, "exchange_latency_steps": latency,
                    "total_steps": None if latency is None else d + latency})
    return out


def end_to_end_delay(system: System, connections: list[dict], h: float) -> dict | None:
    """For a teleoperator with a constant channel delay: the delay each way from a side's
    output to the other side's input [steps and s], the channel's whole steps (of its own
    step, m·h) plus the connections' delays and latencies. None for other systems, varying
    delays, and connections between the same two components delayed unalike (a transport
    delay on one wave's axis). The hold of a slower component's outputs between its points
    (up to m − 1 steps more) is not counted."""
    from ..description.system import channel_config
    try:
        params = system.component("channel").parameters
        config = channel_config(params)
    except (KeyError, TypeError, ValueError):
        return None
    if config.kind != "constant" or params.get("network") or "delay" not in params:
        return None         # a varying delay, or the packets': finish() records what the rows saw
    lat = exchange_steps(connections)
    if lat is None:
        return None         # not a teleoperator's wiring, or the waves' axes delayed unalike
    # the channel rounds its delay in steps of its own, m·h
    m = system.component("channel").step_multiple
    d, d_back = (delay_steps(config.delay_of(direction), m * h) * m for direction in (0, 1))
    steps = {"to_slave": d + lat["slave"], "to_master": d_back + lat["master"]}
    # the keys of a symmetric channel as they were; T₂'s own beside them when it differs
    asym = ({} if config.delay_back is None
            else {"configured_back": config.delay_back, "channel_steps_back": d_back})
    return {"configured": config.delay, "channel_steps": d, **asym, **{f"{k}_steps": v for k, v in steps.items()},
            **{f"{k}_seconds": v * h for k, v in steps.items()}}


class RunScaffold:
    """The frame of one run: its steps, its recorder, its progress bar and its clock.

    Parameters
    ----------
    names : sequence of str
        Result columns, ``time`` first.
    step_size : float
        Communication step h [s], positive.
    start_time, stop_time : float
        The run covers [start_time, stop_time] [s]; the last point is the first
        t_k = start_time + k·h ≥ stop_time.
    output_interval : float, optional
        Time between recorded rows [s], a whole number of steps (every step by default; the
        last point is always recorded).
    progress : bool
        Draw a progress bar on stderr when it is a terminal.
    out : path-like, optional
        Stream the rows to this CSV (and the metadata to its JSON) as the run goes.
    max_steps : int
        Refuse a run of more steps than this (``MAX_STEPS`` by default: hours of wall time).

    Raises
    ------
    InputError
        For a step that is not positive, a stop time that is not finite or before the start,
        more steps than ``max_steps``, or more rows than fit in memory without ``out``.
    """

    def __init__(self, names, *, step_size: float, start_time: float = 0.0, stop_time: float,
                 output_interval: float | None = None, progress: bool = False, out=None,
                 max_steps: int = MAX_STEPS):
        self.h = check_positive("step size", step_size)
        self.t0 = float(start_time)
        stop = check_finite("stop time", stop_time)     # an archive may start before 0 s
        if stop < self.t0:
            raise InputError(f"stop time {stop:g} s is before the start time {self.t0:g} s")
        self.n = steps_within(self.t0, stop, self.h, max_steps)
        self.max_steps = int(max_steps)
        far = max(abs(self.t0), abs(stop))
        if math.ulp(far) > TIME_RESOLUTION * self.h:
            # t_k = t0 + k·h must tell the steps apart: a double holds 1e16 s only to 2 s
            raise InputError(f"a time of {far:g} s is held only to {math.ulp(far):.3g} s, more than "
                             f"{TIME_RESOLUTION:g} of the step of {self.h:g} s: the result's times would not "
                             "tell the steps apart; start and stop nearer 0 s")
        self.every = recording_stride(output_interval, self.h)
        self.names = tuple(names)
        check_columns(self.names)   # an archive's are checked as it is read; a System built in Python's here
        rows = self.n // self.every + 2
        if out is None and rows * len(self.names) * 8 > MAX_MEMORY_BYTES:
            raise InputError(f"{rows:.3g} rows of {len(self.names)} columns would take "
                             f"{rows * len(self.names) * 8 / 2**30:.1f} GiB of memory: stream them to a file "
                             "(out=) or record less often (output_interval=)")
        if out is not None:
            out = output_path(out, "out")
            _check_room(out, rows, len(self.names))
        self.sink = ResultFile(out, self.names) if out is not None else None
        self.recorder = Recorder(self.names, rows, self.sink, summarise=DELAY_COLUMNS)
        self.record = self.recorder.add
        self.bar = Progress(self.n, progress)
        self.wall = None
        self._started = None

    def time(self, k: int) -> float:
        """t_k = t0 + k·h [s], from the step counter (never summed)."""
        return self.t0 + k * self.h

    def recorded(self, k: int) -> bool:
        """Whether point k is recorded: every ``output_interval``, and the last."""
        return k % self.every == 0 or k == self.n

    def start(self) -> None:
        self._started = _time.perf_counter()

    def finish(self, meta: dict) -> Result:
        """Stop the clock, complete ``meta`` with what every run records, commit the file
        (when streaming) and return the Result."""
        self.wall = _time.perf_counter() - self._started
        self.bar.close()
        simulated = self.n * self.h
        meta = {**meta, "step": self.h, "steps": self.n, "start_time": self.t0,
                "stop_time": self.t0 + simulated, "output_interval": self.every * self.h,
                "rows": self.recorder.rows, "wall_time": self.wall,
                "real_time_factor": (simulated / self.wall) if self.wall > 0 else None,
                "versions": versions(meta.get("engine") == "fmu")}
        data = self.recorder.finish()
        meta = observed(meta, self.names, self.recorder.last, self.recorder.summary())
        if self.sink is not None:
            self.sink.commit(meta)
            return Result(self.names, None, meta, self.sink.path)
        return Result(self.names, data, meta)

    def abort(self) -> None:
        """Remove what was written; a no-op once committed."""
        self.bar.close()
        if self.sink is not None:
            self.sink.abort()

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        if kind is not None:
            self.abort()


def _all_parameters(component) -> dict:
    """Every parameter of a component with the value it runs with (the bound ones only, for
    an FMU whose modelDescription cannot be read)."""
    from ..description.system import effective_parameters
    try:
        return effective_parameters(component)
    except TeleopError:
        return dict(component.parameters)


def _network_record(network) -> dict:
    """A NetworkConfig's settings; a trace's rows (of an FMU parameter) summed up as their
    count, lost rows and send times, without the delays the trace replaces."""
    from dataclasses import asdict
    record = {"kind": "network", **asdict(network)}
    rows = record.pop("rows", ())
    if rows:
        for name in ("delay", "delay_back"):
            record.pop(name, None)
        record["trace"] = {"rows": len(rows), "lost": sum(d is None for _, d in rows),
                           "send_times": [rows[0][0], rows[-1][0]]}
    return record


_FIND = object()         # an argument that the function finds itself when not given


def channel_record(system: System, h: float, remedies=_FIND) -> dict | None:
    """The channel's delay model and its settings (``kind`` constant, profile, jitter or
    network) and the remedies a teleop system runs with, from its parameters — what either
    engine ran; None for a system without a channel whose parameters can be read."""
    from dataclasses import asdict

    from fmus.parameters import line_modes

    from ..description.system import channel_config, effective_parameters, remedies_of
    try:
        config = channel_config(system.component("channel").parameters)
        if remedies is _FIND:
            remedies = remedies_of(system)
        average, passive = line_modes(effective_parameters(system.component("channel")))
    except (KeyError, TypeError, ValueError):
        return None
    if not remedies:
        record = config.describe(h)
        sides = {"wave_sampling": "end", "coupling": "wave"}
    else:
        channel = (_network_record(remedies["network"]) if remedies["network"] is not None
                   else config.describe(h))
        comp = remedies["drift_compensation"]
        record = {**channel, "wave_sampling": remedies["wave_sampling"], "coupling": remedies["coupling"],
                  "drift_compensation": asdict(comp) if comp is not None else None}
        sides = record
    # the channel's own modes, set apart from the sides': what its lines did
    own = {"wave_sampling": "average" if average else "end", "coupling": "wave" if passive else "power"}
    record.update({f"channel_{k}": v for k, v in own.items() if v != sides[k]})
    return record


def run_record(system: System, *, engine: str, algorithm: str, h: float,
               step_multiples: dict | None = None, fmus: dict | None = None, connections: list | None = None,
               remedies=_FIND) -> dict:
    """The part of the metadata that says what ran, the same keys for both engines.
    ``connections`` (``connection_delays(system, h, algorithm)``) and ``remedies``
    (``remedies_of(system)``), when the caller has them (a batch), are taken as given."""
    if connections is None:
        connections = connection_delays(system, h, algorithm)
    return {"engine": engine, "algorithm": algorithm, "system": system.name,
            "parameters": {c.name: _all_parameters(c) for c in system.components},
            "step_multiples": step_multiples or {c.name: c.step_multiple for c in system.components},
            "connections": connections, "end_to_end_delay": end_to_end_delay(system, connections, h),
            "channel": channel_record(system, h, remedies), "fmus": fmus or {}}
