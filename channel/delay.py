"""Delay models for the communication channel (docs/model.md §6).

A delay model gives the delay T(t) [s] of the sample received at time t, as in
s⁻(t) = s⁺(t − T(t)). The line turns it into whole communication steps.
"""

from __future__ import annotations

import bisect
import csv
import itertools
import math
import numbers
import random
from dataclasses import dataclass, field

DEFAULT_DELAY = 0.2   # one-way delay of the paper's experiments [s] (docs/model.md §6)
# rows of a delay profile or trace: over three minutes of a 1 kHz log, tens of MB in memory;
# a larger table would take minutes to check and copy into every result's metadata
MAX_TABLE_ROWS = 200_000
MAX_LINE = 4096        # characters of a line of a delay table: a row is two numbers, a comment
# lines of a delay table, blank and comment lines too: 20 million newlines took a minute to skip
MAX_TABLE_LINES = 4 * MAX_TABLE_ROWS


def check_table_rows(n: int, what: str) -> None:
    """ValueError when a table of ``what`` has more than MAX_TABLE_ROWS rows."""
    if n > MAX_TABLE_ROWS:
        raise ValueError(f"{what} has more than {MAX_TABLE_ROWS} rows, the limit")


def bounded_lines(f, most: int = MAX_LINE):
    """The lines of text file ``f``, each read at most ``most`` characters at a time:
    csv.Error for a longer one (a line of 10⁸ commas took 9 times its size as cells), and
    past MAX_TABLE_LINES lines."""
    for n in itertools.count(1):
        line = f.readline(most + 1)
        if not line:
            return
        if n > MAX_TABLE_LINES:
            raise csv.Error(f"more than {MAX_TABLE_LINES} lines, blank and comment lines included; a table "
                            f"holds at most {MAX_TABLE_ROWS} rows")
        if len(line) > most:
            raise csv.Error(f"line {n} has more than {most} characters; a row is two numbers")
        yield line


def table_problem(path, error: Exception) -> str:
    """The one line that says why ``path`` is no CSV table of numbers: not UTF-8 text, a
    field beyond the csv module's limit (a line of megabytes), or a file that cannot be read
    (a missing one, an I/O error), naming the file."""
    if isinstance(error, OSError):
        return f"{path}: cannot be read ({error.strerror or error})"
    if isinstance(error, UnicodeDecodeError):
        return f"{path}: not a text file in UTF-8 (byte {error.object[error.start]:#04x} at {error.start})"
    return f"{path}: not a CSV table ({error})"


def is_header(cells) -> bool:
    """Whether a table's first row is a header: none of its cells is a number (a row that
    is partly numbers is a malformed row, not a header)."""
    for cell in cells:
        try:
            float(cell)
        except ValueError:
            continue
        return False
    return True


@dataclass
class ConstantDelay:
    """T(t) = delay [s]."""

    delay: float = DEFAULT_DELAY
    kind = "constant"

    def __post_init__(self):
        if not (math.isfinite(self.delay) and self.delay >= 0.0):
            raise ValueError(f"delay must be finite and non-negative, not {self.delay}")

    def __call__(self, t: float) -> float:
        return self.delay

    def max_delay(self) -> float:
        """The largest T(t) [s]: ``delay``."""
        return self.delay


@dataclass
class ProfileDelay:
    """T(t) interpolated linearly in a table of (time [s], delay [s]), held constant
    before the first and after the last row."""

    times: tuple[float, ...]
    delays: tuple[float, ...]
    kind = "profile"

    def __post_init__(self):
        self.times = tuple(float(v) for v in self.times)
        self.delays = tuple(float(v) for v in self.delays)
        if len(self.times) == 0 or len(self.times) != len(self.delays):
            raise ValueError("a delay profile needs as many times as delays, at least one")
        check_table_rows(len(self.times), "a delay profile")
        if not all(math.isfinite(v) for v in self.times + self.delays):
            raise ValueError("a delay profile must hold finite numbers")
        if any(b <= a for a, b in zip(self.times, self.times[1:])):
            raise ValueError("the times of a delay profile must increase strictly")
        if min(self.delays) < 0.0:
            raise ValueError("the delays of a delay profile must be non-negative")

    def __call__(self, t: float) -> float:
        ts, ds = self.times, self.delays
        i = bisect.bisect_right(ts, t)
        if i == 0:
            return ds[0]
        if i == len(ts):
            return ds[-1]
        w = (t - ts[i - 1]) / (ts[i] - ts[i - 1])
        return ds[i - 1] + w * (ds[i] - ds[i - 1])

    def max_delay(self) -> float:
        """The largest T(t) [s]: the largest delay of the table."""
        return max(self.delays)

    def max_rate(self) -> float:
        """max dT/dt over the table [s/s]: the line is passive without attenuation only
        while dT/dt ≤ 0 (see channel.line)."""
        rates = [(d1 - d0) / (t1 - t0) for t0, t1, d0, d1 in
                 zip(self.times, self.times[1:], self.delays, self.delays[1:])]
        return max(rates, default=0.0)


@dataclass
class JitterDelay:
    """T(t) = base(t) + e_k with e_k ~ N(0, std²) drawn afresh at every communication
    step, clipped at zero. std [s]; seed: an int, or (int, stream) for independent streams.

    The generator is the standard library's (Mersenne Twister, seeded from the text of the
    seed), so the FMUs that carry this module need nothing beyond Python itself.
    """

    base: object = field(default_factory=ConstantDelay)
    std: float = 0.01
    seed: object = 0
    kind = "jitter"

    def __post_init__(self):
        if not (math.isfinite(self.std) and self.std >= 0.0):
            raise ValueError(f"jitter std must be finite and non-negative, not {self.std}")
        key = ":".join(str(int(v)) for v in self.seed) if isinstance(self.seed, (tuple, list)) else str(int(self.seed))
        self.rng = random.Random(key)

    def __call__(self, t: float) -> float:
        return max(0.0, self.base(t) + self.std * self.rng.normalvariate(0.0, 1.0))

    def max_delay(self) -> float:
        """The base's largest delay plus 6·std [s], which a draw exceeds with a probability of
        about 10⁻⁹."""
        # beyond six standard deviations a sample is as good as lost
        return self.base.max_delay() + 6.0 * self.std

    def get_state(self):
        """The generator's state as JSON-ready lists."""
        version, internal, gauss = self.rng.getstate()
        return [version, list(internal), gauss]

    def set_state(self, state):
        """Restore the generator from a :meth:`get_state` list."""
        version, internal, gauss = state
        self.rng.setstate((version, tuple(internal), gauss))

def finite(value) -> bool:
    """math.isfinite, and False for an int too large for a float (10**400) instead of OverflowError."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def cut(text: str, most: int = 40) -> str:
    """``text`` for a message, cut to its first most/2 characters when longer than ``most``
    (a trace of 10⁵ rows made one line of megabytes)."""
    return text if len(text) <= most else f"{text[:most // 2]}… ({len(text)} characters)"


MAX_SEED = 2**31 - 1        # the seeds every engine takes: the Channel FMU's, an FMI Integer (a C int)


def checked_seed(value, what: str = "seed") -> int:
    """``value`` as a seed, a whole number from 0 to MAX_SEED (numpy's integers too);
    ValueError otherwise: the in-process engine ran seeds the FMU refused (−1, 2⁷⁰)."""
    integral = type(value) is int or (not isinstance(value, bool) and isinstance(value, numbers.Integral))
    if not (integral and 0 <= value <= MAX_SEED):
        raise ValueError(f"{what} = {shown(value)} is outside its range: a whole number from 0 to {MAX_SEED}")
    return int(value)


def shown(value, most: int = 40) -> str:
    """``repr(value)`` for a message, cut short as :func:`cut` does."""
    try:
        return cut(repr(value), most)
    except ValueError:
        # an int of more digits than Python turns into text (4300, sys.set_int_max_str_digits)
        return f"an integer of about {math.floor(math.log10(abs(value))) + 1} digits"


def unsigned_zero(value):
    """``value``, with −0.0 made 0.0 (None and every other value as they are)."""
    return 0.0 if value is not None and value == 0 and math.copysign(1.0, value) < 0 else value


def direction_delay(delay: float, delay_back: float | None, direction: int) -> float:
    """The constant delay [s] of one direction (0 to the slave, 1 to the master): T₁ =
    ``delay``, and T₂ = ``delay_back``, or ``delay`` too when that is None (docs/model.md §6)."""
    return delay if direction == 0 or delay_back is None else delay_back


def check_delay_back(delay_back, profile) -> None:
    """ValueError for a T₂ [s] that is neither None nor a non-negative number, or that is
    given beside a ``profile`` (whose rows are both directions' delay)."""
    if delay_back is None:
        return
    if isinstance(delay_back, bool) or not isinstance(delay_back, numbers.Real) \
            or not (finite(delay_back) and delay_back >= 0.0):
        raise ValueError(f"delay_back must be a non-negative number of seconds (or unset), "
                         f"not {delay_back!r}")
    if profile:
        raise ValueError(f"delay_back = {delay_back!r} beside a delay profile: the profile gives both "
                         "directions' delay; unset one (delay_back None, −1 on the Channel FMU; or the profile)")


def make_delay_model(delay: float = DEFAULT_DELAY, profile=None, jitter: float = 0.0, seed: int = 0, stream: int = 0,
                     delay_back: float | None = None):
    """The delay model of direction ``stream`` of the channel (0 to the slave, 1 to the
    master): a constant delay [s] (:func:`direction_delay`) or a ``profile`` of (time,
    delay) rows, plus Gaussian ``jitter`` [s] drawn from the random stream (seed, stream)
    when jitter > 0, so the two directions draw independently. ``delay_back``: T₂ [s], the
    constant delay of stream 1 when it is not ``delay`` (None: ``delay``); ValueError beside
    a profile (:func:`check_delay_back`)."""
    check_delay_back(delay_back, profile)
    base = ProfileDelay(*zip(*profile)) if profile else ConstantDelay(direction_delay(delay, delay_back, stream))
    if jitter > 0.0:
        return JitterDelay(base, jitter, (int(seed), int(stream)))
    return base
