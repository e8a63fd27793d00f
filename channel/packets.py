"""Per-packet delay and loss models of the packet network (issue 12).

A packet delay model is called once per packet, in sending order, with the packet's send
time t [s] and returns its one-way delay [s], or None when the packet is lost (a recorded
trace). :class:`~channel.delay.ConstantDelay`, :class:`~channel.delay.ProfileDelay` (a profile
over send time) and :class:`~channel.delay.JitterDelay` (independent Gaussian jitter) serve
as they are; this module adds shifted-exponential and first-order autoregressive jitter and
trace replay. A loss model is asked once per packet whether it is lost.

Random models draw from the standard library's generator seeded like ``JitterDelay`` (the
text of an int or of a tuple of ints, one tuple per independent stream), and their state is
JSON-ready so a run can be saved and resumed bit for bit. Plain Python: the FMUs carry this
package and need nothing beyond Python itself.
"""

from __future__ import annotations

import bisect
import csv
import math
import os
import random
import stat

from .delay import ConstantDelay, bounded_lines, check_table_rows, is_header, shown, table_problem


def random_stream(seed) -> random.Random:
    """A generator for ``seed``: an int, or a tuple of ints naming an independent stream
    (the convention of :class:`~channel.delay.JitterDelay`)."""
    key = ":".join(str(int(v)) for v in seed) if isinstance(seed, (tuple, list)) else str(int(seed))
    return random.Random(key)


def rng_state(rng: random.Random) -> list:
    """A generator's state as JSON-ready lists."""
    version, internal, gauss = rng.getstate()
    return [version, list(internal), gauss]


def set_rng_state(rng: random.Random, state) -> None:
    version, internal, gauss = state
    rng.setstate((version, tuple(internal), gauss))


def _number(value) -> float:
    if isinstance(value, bool):
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan          # refused below, with the setting's name


def _check_probability(name: str, value) -> float:
    v = _number(value)
    if not (0.0 <= v <= 1.0):
        raise ValueError(f"{name} = {shown(value)} is outside its range [0, 1]")
    return v


def _check_non_negative(name: str, value) -> float:
    v = _number(value)
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name} = {shown(value)} is outside its range: finite and ≥ 0 [s]")
    return v


class ExponentialJitter:
    """T = base(t) + X, X ~ Exp(mean) independent from packet to packet: the shifted
    exponential often fitted to Internet delays (a propagation floor plus queueing).

    Parameters
    ----------
    base : delay model
        The floor base(t) [s], e.g. ``ConstantDelay`` or ``ProfileDelay``.
    mean : float
        Mean of the exponential part [s], ≥ 0 (0: the base alone).
    seed : int or tuple of int
        The random stream.
    """

    kind = "exponential"

    def __init__(self, base=None, mean: float = 0.01, seed=0):
        self.base = base if base is not None else ConstantDelay()
        self.mean = _check_non_negative("jitter_mean", mean)
        self.seed = seed
        self.rng = random_stream(seed)

    def __call__(self, t: float) -> float:
        # always one draw per packet, so the stream does not depend on the mean being zero
        u = self.rng.random()
        return self.base(t) - self.mean * math.log(1.0 - u)

    def get_state(self):
        """The generator's state as JSON-ready lists."""
        return rng_state(self.rng)

    def set_state(self, state):
        """Restore the generator from a :meth:`get_state` list."""
        set_rng_state(self.rng, state)


class AR1Jitter:
    """T_k = max(0, base(t_k) + e_k) with correlated jitter, a first-order autoregression
    e_{k+1} = a e_k + σ √(1 − a²) w_k, w_k ~ N(0, 1), a = exp(−Δt/τ_c): a sampled
    Ornstein–Uhlenbeck process. e_0 ~ N(0, σ²), so the jitter is stationary from the first
    packet with std σ and lag-n autocorrelation aⁿ.

    Parameters
    ----------
    base : delay model
        The mean delay base(t) [s].
    std : float
        Stationary standard deviation σ [s], ≥ 0.
    correlation_time : float
        τ_c [s], ≥ 0; 0 makes the jitter independent from packet to packet.
    period : float
        Δt, the time between packets [s], > 0.
    seed : int or tuple of int
        The random stream.
    """

    kind = "ar1"

    def __init__(self, base=None, std: float = 0.01, correlation_time: float = 0.1,
                 period: float = 1e-3, seed=0):
        self.base = base if base is not None else ConstantDelay()
        self.std = _check_non_negative("jitter_std", std)
        self.correlation_time = _check_non_negative("correlation_time", correlation_time)
        self.period = _number(period)
        if not (math.isfinite(self.period) and self.period > 0.0):
            raise ValueError(f"period = {period!r} is outside its range: finite and > 0 [s]")
        self.a = math.exp(-self.period / self.correlation_time) if self.correlation_time > 0.0 else 0.0
        self.innovation = self.std * math.sqrt(1.0 - self.a * self.a)
        self.seed = seed
        self.rng = random_stream(seed)
        self.e = None                  # the jitter of the last packet [s]; None: none yet

    def __call__(self, t: float) -> float:
        w = self.rng.normalvariate(0.0, 1.0)
        self.e = self.std * w if self.e is None else self.a * self.e + self.innovation * w
        return max(0.0, self.base(t) + self.e)

    def get_state(self):
        """JSON-ready: the generator's state (``rng``) and the last packet's jitter e [s] (``e``,
        None before the first)."""
        return {"rng": rng_state(self.rng), "e": self.e}

    def set_state(self, state):
        """Restore the generator and e from a :meth:`get_state` dict."""
        set_rng_state(self.rng, state["rng"])
        self.e = None if state["e"] is None else float(state["e"])


class TraceDelay:
    """A recorded trace of (send time [s], delay [s] or None for a lost packet), replayed
    over send time: a packet takes the row with the latest send time at or before its own
    (the first row before the trace starts), so a trace recorded at the send period maps
    one row to one packet and a coarser one (a ``ping`` log) is held between its rows.

    Parameters
    ----------
    times : sequence of float
        Send times [s], non-negative, increasing.
    delays : sequence of float or None
        Delays [s], non-negative; None or NaN: the packet was lost.
    source : str
        What the errors name the trace by (:func:`read_delay_trace` gives the file's path).
        Default "trace".
    """

    kind = "trace"
    TOLERANCE = 1e-9   # [s]: a packet sent at a row's time, up to rounding, takes that row

    def __init__(self, times, delays, source: str = "trace"):
        self.times = tuple(float(v) for v in times)
        self.delays = tuple(None if v is None or math.isnan(float(v)) else float(v) for v in delays)
        self.source = source
        if not self.times or len(self.times) != len(self.delays):
            raise ValueError(f"{source}: a delay trace needs as many send times as delays, at least one")
        check_table_rows(len(self.times), source)
        for i, (t, d) in enumerate(zip(self.times, self.delays)):
            if not (math.isfinite(t) and t >= 0.0):
                raise ValueError(f"{source}: row {i + 1}: send time {t!r} must be finite and ≥ 0")
            if i and t <= self.times[i - 1]:
                raise ValueError(f"{source}: row {i + 1}: send time {t!r} must exceed the previous one")
            if d is not None and not (math.isfinite(d) and d >= 0.0):
                raise ValueError(f"{source}: row {i + 1}: delay {d!r} must be finite and ≥ 0")

    def __call__(self, t: float):
        i = bisect.bisect_right(self.times, t + self.TOLERANCE)
        return self.delays[max(i - 1, 0)]

    def loss_rate(self) -> float:
        """Fraction of the trace's rows that are lost."""
        return sum(d is None for d in self.delays) / len(self.delays)


def read_delay_trace(path) -> TraceDelay:
    """Read a per-packet delay trace from a CSV file of ``send_time,delay`` rows [s].

    An empty or NaN delay marks a lost packet. Blank lines and lines starting with ``#`` are
    skipped; a first row that is not numeric is a header.

    Parameters
    ----------
    path : str or path-like
        The CSV file.

    Returns
    -------
    TraceDelay

    Raises
    ------
    ValueError
        One line naming the file and line: a malformed number, a negative or decreasing
        send time, a negative or infinite delay, or no rows at all; or naming the file that
        cannot be read or is no regular file, or saying that ``path`` is no path.
    """
    # open() takes a number for a file descriptor: trace=1 read stdout and closed it
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"a trace is the path of a CSV file, not {type(path).__name__}")
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            # a FIFO held the reader for good, /dev/zero filled the memory
            raise ValueError(f"{path}: not a regular file (a folder, device, FIFO or socket)")
        times, delays = _trace_rows(path)
    except (UnicodeDecodeError, csv.Error, OSError) as e:
        raise ValueError(table_problem(path, e)) from None
    if not times:
        raise ValueError(f"{path}: no (send_time, delay) rows")
    return TraceDelay(times, delays, source=str(path))


def _trace_rows(path):
    times, delays = [], []
    first = True                                        # the first row that is neither blank nor comment
    with open(path, newline="", encoding="utf-8-sig") as f:   # a byte-order mark is no part of a cell
        for lineno, row in enumerate(csv.reader(bounded_lines(f)), start=1):
            where = f"{path}:{lineno}"
            if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                continue
            if len(row) > 2:
                raise ValueError(f"{where}: expected 'send_time,delay', got {len(row)} fields")
            header, first = first, False
            if header and is_header(row):
                continue
            check_table_rows(len(times) + 1, str(path))
            try:
                t = float(row[0])
            except ValueError:
                raise ValueError(f"{where}: send time {row[0].strip()!r} is not a number") from None
            text = row[1].strip() if len(row) > 1 else ""
            try:
                d = math.nan if text == "" else float(text)
            except ValueError:
                raise ValueError(f"{where}: delay {text!r} is not a number (empty or NaN: lost)") from None
            if not (math.isfinite(t) and t >= 0.0):
                raise ValueError(f"{where}: send time {t!r} must be finite and ≥ 0")
            if times and t <= times[-1]:
                raise ValueError(f"{where}: send time {t!r} must exceed the previous one, {times[-1]!r}")
            if not math.isnan(d) and not (math.isfinite(d) and d >= 0.0):
                raise ValueError(f"{where}: delay {d!r} must be finite and ≥ 0 (empty or NaN: lost)")
            times.append(t)
            delays.append(None if math.isnan(d) else d)
    return times, delays


class BernoulliLoss:
    """Each packet lost independently with probability p.

    Parameters
    ----------
    p : float
        Loss probability, in [0, 1].
    seed : int or tuple of int
        The random stream.
    """

    kind = "bernoulli"

    def __init__(self, p: float = 0.0, seed=0):
        self.p = _check_probability("loss_probability", p)
        self.rng = random_stream(seed)

    def lost(self) -> bool:
        """Whether the next packet is lost: one draw per packet."""
        return self.rng.random() < self.p

    def stationary_loss(self) -> float:
        """The mean fraction of packets lost: p."""
        return self.p

    def get_state(self):
        """The generator's state, JSON-ready (``rng``)."""
        return {"rng": rng_state(self.rng)}

    def set_state(self, state):
        """Restore the generator from a :meth:`get_state` dict."""
        set_rng_state(self.rng, state["rng"])


class GilbertElliottLoss:
    """Bursty loss: a two-state Markov chain (good, bad) stepped once per packet; a packet is
    lost with probability ``loss_good`` or ``loss_bad`` of the state it is sent in, and then
    the state moves (Gilbert 1960; Elliott 1963). Stationary: π_bad = p_gb / (p_gb + p_bg),
    mean loss π_good·loss_good + π_bad·loss_bad, mean stay in the bad state 1/p_bg packets.

    Parameters
    ----------
    p_good_bad, p_bad_good : float
        Transition probabilities per packet, in [0, 1].
    loss_good, loss_bad : float
        Loss probability in each state, in [0, 1].
    seed : int or tuple of int
        The random stream. The first state is drawn from the stationary distribution (good
        if both transition probabilities are zero), so the loss is stationary from the start.
    """

    kind = "gilbert_elliott"

    def __init__(self, p_good_bad: float = 0.0, p_bad_good: float = 1.0, loss_good: float = 0.0,
                 loss_bad: float = 1.0, seed=0):
        self.p_good_bad = _check_probability("p_good_bad", p_good_bad)
        self.p_bad_good = _check_probability("p_bad_good", p_bad_good)
        self.loss_good = _check_probability("loss_good", loss_good)
        self.loss_bad = _check_probability("loss_bad", loss_bad)
        self.rng = random_stream(seed)
        self.bad = self.rng.random() < self.stationary_bad()

    def stationary_bad(self) -> float:
        """π_bad, the fraction of packets sent in the bad state."""
        total = self.p_good_bad + self.p_bad_good
        return self.p_good_bad / total if total > 0.0 else 0.0

    def stationary_loss(self) -> float:
        """The mean fraction of packets lost, π_good·loss_good + π_bad·loss_bad."""
        pb = self.stationary_bad()
        return (1.0 - pb) * self.loss_good + pb * self.loss_bad

    def lost(self) -> bool:
        """Whether the next packet is lost, by the state it is sent in; the state then moves."""
        # two draws per packet whatever the state, so the stream stays aligned
        u_loss, u_move = self.rng.random(), self.rng.random()
        lost = u_loss < (self.loss_bad if self.bad else self.loss_good)
        if self.bad:
            self.bad = not (u_move < self.p_bad_good)
        else:
            self.bad = u_move < self.p_good_bad
        return lost

    def get_state(self):
        """JSON-ready: the generator's state (``rng``) and whether the chain is in the bad
        state (``bad``)."""
        return {"rng": rng_state(self.rng), "bad": self.bad}

    def set_state(self, state):
        """Restore the generator and the chain's state from a :meth:`get_state` dict."""
        set_rng_state(self.rng, state["rng"])
        self.bad = bool(state["bad"])
