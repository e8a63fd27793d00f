"""The batched engine: many cases of one scenario stepped at once, as numpy arrays over the
batch (issue 13), the remedies of issue 12 and the packet network included.

Each case is what :func:`~sysdesc.run.engine.run_python` runs (a scenario with parameters
set), and the batch reproduces it case by case, to rounding. Nothing is written twice:

- a side's equations are those of ``master_slave.equations``; the straight-line RK4 step
  that :func:`master_slave.side.generate_3r` (with the remedies,
  :func:`~master_slave.side.generate_3r_ext`) pastes together from them is the very code
  that runs here, compiled with numpy's sin, cos, minimum and maximum in place of math's
  and Python's, on arrays; the rest of a step with the remedies (the drift reference, a
  step taken again when it would overdraw the tank, the averaged wave's Jensen surplus) is
  the equations ``Side._step_features`` calls, on arrays;
- the operator and environment models are ``master_slave.models.WRENCH_EQUATIONS``, called
  with the fields of every case as arrays and numpy's where/sin/atan2/hypot;
- the delay line's rules are ``channel.line``'s (sample_energy, due_index, next_rate,
  delivery), on arrays; the delays come from each case's own delay model, called in the
  order a DelayLine calls it (jitter draws included), a chunk of steps at a time;
- a packet network's rules are ``channel.network``'s (credit_packet, arrival_step) and the
  delay line's, on arrays; each lane's packet delays and losses come from the models of
  the line ``fmus.parameters.build_channel`` builds for its case, called once per packet in
  sending order, as that line calls them;
- the constants, initial states and RK4 substeps come from a scalar ``Side`` built for
  each case by ``fmus.parameters.build_side`` from every parameter's value, as
  ``run_python`` and the FMUs build theirs, so the batch starts where they would.

Master and slave sides of all N cases are stacked into arrays of 2N (master lanes first),
and so are the two lines of the channel (to the slave first), so every numpy operation
serves both (under power coupling, or with different substeps, the two halves run their
own steps). A case whose state stops being finite fails alone: its lanes go on as NaN and
its outcome is the error its FMU reports (``master_slave.side.not_finite``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import time as _time
import types
from collections.abc import Iterable, Mapping

import numpy as np

from channel import delay_steps
from channel.delay import ConstantDelay
from channel.line import delivery, due_index, nearest_steps, next_rate, sample_energy
from channel.network import COUNTS as NETWORK_COUNTS
from channel.network import arrival_step, credit_packet
from fmus.parameters import CHANNEL_COUNTS, PAYLOAD_SUFFIXES, build_channel, build_side, line_modes
from master_slave import Side
from master_slave import equations as eq
from master_slave.models import WRENCH_EQUATIONS
from master_slave.side import _bind, feature_functions, generate_3r, generate_3r_ext, not_finite

from ..description.scenarios import Scenario, get_scenario
from ..description.system import (CHANNEL, COLUMNS, DEFAULT_STEP_SIZE, MASTER, SLAVE, channel_config,
                                  System, completed_remedies, effective_parameters, feature_columns, remedies_of,
                                  scenario_system, teleop_system)
from ..errors import InputError, NotBatchable, ParameterError, RunFailure
from .pooled import pooled
from .results import Result
from .scaffold import (MAX_MEMORY_BYTES, MAX_STEPS, Progress, check_non_negative, check_positive, check_substeps,
                       connection_delays, observed,
                       recording_stride, run_record, steps_within, summary_of, versions)

ENGINE = "batch"
def _elementwise(function):
    """A math function of two floats applied element by element, as floats."""
    ufunc = np.frompyfunc(function, 2, 1)
    return lambda x, y: np.asarray(ufunc(x, y), dtype=float)


def _where(condition, a, b):
    """numpy's where; for a condition of all the lanes at once (of the time and the fields
    every case shares), the branch it picks, as the scalar engine's select does."""
    if isinstance(condition, (bool, np.bool_)):
        return a if condition else b
    return np.where(condition, a, b)


# numpy's sin and cos are the C library's, as math's are: the same bits. Its arctan2 and
# hypot are its own and differ from math's in the last bit now and then (atan2 in about
# one case in twelve): those two go through math, element by element (only the handle uses them).
ARRAY_OPS = types.SimpleNamespace(where=_where, sin=np.sin, cos=np.cos, atan2=_elementwise(math.atan2),
                                  hypot=_elementwise(math.hypot))
OBSERVED = len(Side.OBSERVED)               # columns of a side in a result
PAYLOAD = len(PAYLOAD_SUFFIXES) - 1         # the values of Side.payload(): time, p_n, ∫f dt
DELAY_CHUNK = 1024                          # steps of varying delays drawn at a time


# -- a case's physics from its parameters -------------------------------------------------------
# run_python's keyword options, which the batch applies to every case; their defaults leave them off
FEATURE_DEFAULTS = {"network": None, "wave_sampling": "end", "drift_compensation": None, "coupling": "wave"}


@functools.lru_cache(maxsize=4096)
def _side_of(role: str, key: tuple, h: float, t0: float) -> Side:
    """The Side of the values of this key (:func:`_values_key`), built once for all the cases
    that share it (the batch only reads it: constants, initial state, model, substeps)."""
    return build_side(role, dict(key[0]), h, t0)


def _values_key(values: dict) -> tuple:
    """A side's parameter values as a key that tells apart values that compare and hash
    alike yet build another side: by their types (1, 1.0, True), and the names holding
    −0.0, not 0.0 (they reach atan2 apart). In the declarations' order, which every case's
    values keep (``effective_parameters``)."""
    items = tuple(values.items())
    return items, tuple(map(type, values.values())), tuple(k for k, v in items if v == 0 and math.copysign(1.0, v) < 0)


@dataclasses.dataclass(frozen=True)
class CasePhysics:
    """What one case of a batch runs: its two sides, its channel (the delay lines'
    ``ChannelConfig``, or with a packet network the case's own ``WaveChannel``), its
    remedies (``remedies_of``, None when off) and the system they were built from."""

    master: Side
    config: object
    slave: Side
    remedies: dict | None
    system: object
    network: object = None          # the WaveChannel of NetworkLines, with a packet network
    line_modes: tuple = (False, True)   # the channel's own (average, passive): fmus.parameters.line_modes


@contextlib.contextmanager
def _in_run_pythons_words():
    """A TypeError or ValueError of building a case as a ParameterError of its message:
    run_python's words, which a sweep's row gives."""
    try:
        yield
    except (TypeError, ValueError) as e:
        if isinstance(e, ParameterError):
            raise
        raise ParameterError(str(e)) from None


def case_physics(scenario: Scenario | str, parameters: dict | None, h: float, t0: float = 0.0,
                 base: System | None = None, **features) -> CasePhysics:
    """The physics of one case of ``scenario`` with ``parameters`` ({"component.parameter":
    value}, FMU names) set, for a step h [s], built from every parameter's value as
    ``run_python`` and the FMUs build theirs (``fmus.parameters``), the remedies included.

    features: run_python's ``network``, ``wave_sampling``, ``drift_compensation`` and
    ``coupling``, for the case. base: ``scenario_system`` of the scenario and features (which
    are then the base's), of which the case's system is a copy: many cases then bind and
    check only their own values.

    Raises
    ------
    ParameterError
        For a name the FMUs do not have or a value they refuse; its subclass NotBatchable
        for what the batched engine cannot run yet (it names it).
    """
    scenario = get_scenario(scenario)
    with _in_run_pythons_words():
        if base is None:
            system = teleop_system(scenario, start_values=parameters, **features)
            remedies = remedies_of(system)
        else:
            system, remedies = completed_remedies(base.copy().with_start_values(parameters))
        values = {role: effective_parameters(system.component(role)) for role in (MASTER, CHANNEL, SLAVE)}
        master, slave = (_side_of(role, _values_key(values[role]), h, t0) for role in (MASTER, SLAVE))
        network = None
        if remedies is not None and remedies["network"] is not None:
            network = build_channel(values[CHANNEL], h, t0)
        config = channel_config(values[CHANNEL])
        modes = line_modes(values[CHANNEL])
    for side in (master, slave):
        if type(side.model) not in WRENCH_EQUATIONS or side.arm.n != 3:
            raise NotBatchable(f"the batched engine cannot run the {side.role} side's "
                               f"{type(side.model).__name__} on {side.arm.n} links yet")
    if master.features != slave.features:
        raise NotBatchable("the batched engine cannot run one side with the remedies and the other without")
    return CasePhysics(master, config, slave, remedies, system, network, modes)


# -- the arrays ---------------------------------------------------------------------------------

def _on_arrays(function, steps=("advance",), **names):
    """A generated ``make`` run on arrays: the same code with numpy's functions for the
    names given (sin and cos, min and max) in its namespace, the temporaries of its
    ``steps`` kept in buffers (:mod:`.pooled`)."""
    namespace = function.__globals__
    if not set(names) <= set(namespace):
        raise RuntimeError(f"the generated step no longer takes {', '.join(set(names) - set(namespace))} "
                           "from its namespace")
    batched = pooled(function.source, steps, {"t", "dt", "substeps", "w_in"}, names,
                     dict(namespace, **names), f"<pooled {function.__code__.co_filename.strip('<>')}>")
    batched.constants = function.constants
    return batched


@functools.cache
def _batched_make():
    """The side's generated 3R step (``generate_3r``, with advance_observed), compiled with
    numpy's sin and cos: the same statements, on arrays."""
    return _on_arrays(generate_3r(observed=True), ("advance", "advance_observed"), sin=np.sin, cos=np.cos)


@functools.cache
def _batched_make_ext(port, out):
    """The generated 3R step with the remedies (``generate_3r_ext``) on arrays: numpy's sin,
    cos, minimum and maximum for math's and Python's min and max, which give the same
    value for every pair of numbers (the min and max of a NaN are NaN here, and the lane
    fails either way)."""
    return _on_arrays(generate_3r_ext(port, out), sin=np.sin, cos=np.cos, fmin=np.minimum, fmax=np.maximum)


def _fields(models):
    """The fields of same-typed dataclass models as arrays, nested dataclasses as namespaces;
    a field with one value in every model as that float, as the scalar engine has it (an
    equation then does its work once, not on every lane)."""
    out = {}
    for f in dataclasses.fields(models[0]):
        values = [getattr(m, f.name) for m in models]
        if dataclasses.is_dataclass(values[0]):
            out[f.name] = _fields(values)
            continue
        column = np.array(values, dtype=float)
        # one value: equal everywhere and of one sign (−0.0 == 0.0, and they reach atan2 apart)
        if np.all(column == column[0]) and np.all(np.signbit(column) == np.signbit(column[0])):
            out[f.name] = float(column[0])
        else:
            out[f.name] = column
    return types.SimpleNamespace(**out)


def _lanes_wrench(groups, lanes: int):
    """W_ext of ``lanes`` stacked lanes: groups of (slice of lanes, same-typed models), each
    from its models' own equations on arrays (the operator's on master lanes, the
    environment's on slave lanes)."""
    parts = [(sl, WRENCH_EQUATIONS[type(models[0])], _fields(models)) for sl, models in groups]
    last = [None, None]         # (floats, arrays): the wrench of every group a float, and its lanes

    def wrench(t, pose, twist):
        found = [equation(t, [c[sl] for c in pose], [c[sl] for c in twist], p, ARRAY_OPS) for sl, equation, p in parts]
        # a wrench the same floats as the last (a constant force, no contact) is the same
        # lanes: the step only reads them. By value and sign, which tells −0.0 from 0.0
        floats = tuple((c, math.copysign(1.0, c)) if isinstance(c, float) else None for w in found for c in w)
        if None not in floats and floats == last[0]:
            return last[1]
        out = np.empty((3, lanes))
        for (sl, _, _), w in zip(parts, found):
            out[0, sl], out[1, sl], out[2, sl] = w        # a component may be a float
        last[:] = floats, (out[0], out[1], out[2])
        return last[1]
    return wrench


def _stacked_wrench(operators, environments):
    """W_ext of 2N stacked lanes: the operator's on the master lanes, the environment's on
    the slave lanes."""
    n = len(operators)
    return _lanes_wrench([(slice(0, n), operators), (slice(n, 2 * n), environments)], 2 * n)


def _delay_steps(delays, h: float):
    """``channel.delay_steps`` of every delay [s] of a sequence (NaN gives garbage: mask it)."""
    with np.errstate(invalid="ignore"):
        return np.maximum(1, nearest_steps(np.asarray(delays, dtype=float), h, np.floor, np.minimum)).astype(np.int64)


def _check_transit(lanes: int, steps: int, slot_bytes: int) -> None:
    """Refuse to hold ``steps`` steps of samples on their way on every lane when that would
    not fit in memory (a delay of as many steps as the run is long, on many cases)."""
    if lanes * steps * slot_bytes > MAX_MEMORY_BYTES:
        raise InputError(f"{lanes // 2} cases holding up to {steps} steps of samples on their way would need "
                         f"{lanes * steps * slot_bytes / 2**30:.1f} GiB: run fewer at once, or shorter delays")


def _deliver(line, live) -> None:
    """What the lanes in ``live`` hand out (``channel.line.deliver`` on arrays), 0 on the
    others: the current sample, scaled by √r̂ and paid from the credit on a passive line,
    as it is on a line that is not (power coupling)."""
    c = line.current
    if line.passive:
        s0, s1, s2, credit = delivery(c[0], c[1], c[2], line.rate, line.credit, line.h, np.where, np.sqrt)
        line.out = np.where(live, np.array((s0, s1, s2)), 0.0)
        line.credit = np.where(live, credit, line.credit)
    else:
        line.out = np.where(live, c, 0.0)


class _TwoWay:
    """Lines to the slave on lanes 0..N−1, to the master on N..2N−1."""

    @property
    def energy_in_transit(self):
        """Energy in transit of each case [J], both directions (``WaveChannel.energy``)."""
        e = self.energy_in - self.energy_out
        return e[:self.n] + e[self.n:]


class _Lines(_TwoWay):
    """2N delay lines (to the slave for lanes 0..N−1, to the master for N..2N−1), stepped
    as ``channel.line.DelayLine`` steps one, with its rules on arrays. The samples not yet
    passed sit in a ring of as many steps as the longest delay, with the master's payloads
    (drift compensation) beside those to the slave."""

    def __init__(self, configs, h: float, t0: float, n_steps: int, passive: bool = True, payloads: bool = False):
        self.h, self.k = h, 0
        lanes = 2 * len(configs)
        self.n = len(configs)
        self.fixed = np.ones(lanes, dtype=np.int64)    # a constant delay's whole steps
        models, lane_seq = {}, []
        for lane, (direction, c) in enumerate((d, c) for d in (0, 1) for c in configs):
            if c.kind == "constant":        # as ChannelConfig.describe counts it
                self.fixed[lane] = delay_steps(c.delay_of(direction), h)
            else:
                lane_seq.append((lane, models.setdefault((c, direction), len(models))))
        # each varying delay model called once per step, in order, as its DelayLine calls it,
        # DELAY_CHUNK steps at a time (memory that does not grow with the run)
        self.t0, self.n_steps = t0, n_steps
        self.models = [config.model(direction) for config, direction in models]
        self.delays, self.chunk = np.ones((len(models), 0), dtype=np.int64), 0
        self.varying = np.array([lane for lane, _ in lane_seq], dtype=np.int64)
        self.seq = np.array([row for _, row in lane_seq], dtype=np.int64)
        # a line that is not passive (power coupling) hands its samples out as they are
        self.passive = passive
        self.steady = False
        self.read = None                               # in the shift: where each lane's sample out sits
        self.cap = 0
        self.ring = np.zeros((3, 0, lanes))
        self.ring_e = np.zeros((0, lanes))
        self.payloads = np.zeros((PAYLOAD, 0, self.n)) if payloads else None
        self._hold(int(self.fixed.max()))
        if self.models:
            self._draw(0)
        self.lane = np.arange(lanes)
        self.out = np.zeros((3, lanes))
        self.current = np.zeros((3, lanes))
        self.credit, self.energy_in, self.energy_out = np.zeros(lanes), np.zeros(lanes), np.zeros(lanes)
        self.rate = np.ones(lanes)
        self.last = np.full(lanes, -1, dtype=np.int64)
        self.delay_now = np.zeros(lanes, dtype=np.int64)

    def _draw(self, k: int) -> None:
        """The varying delays [whole steps] of steps k … k + DELAY_CHUNK − 1."""
        h, t0 = self.h, self.t0
        steps = range(k + 1, min(k + DELAY_CHUNK, self.n_steps) + 1)
        self.delays = np.ones((len(self.models), DELAY_CHUNK), dtype=np.int64)
        for row, model in enumerate(self.models):
            self.delays[row, :len(steps)] = _delay_steps([model(t0 + j * h) for j in steps], h)
        self.chunk = k
        self._hold(int(self.delays.max(initial=1)))

    def _hold(self, delay: int) -> None:
        """Make the rings hold samples of a delay of ``delay`` steps, keeping those they hold
        (sample m of a ring of cap steps sits at m mod cap). A sample delayed past the run's
        last step is never handed out: a ring of the run's steps holds every one."""
        cap = min(delay, self.n_steps) + 1
        if cap <= self.cap:
            return
        _check_transit(self.ring.shape[2], cap, (4 + (PAYLOAD if self.payloads is not None else 0)) * 8)
        ring, ring_e = np.zeros((3, cap, self.ring.shape[2])), np.zeros((cap, self.ring.shape[2]))
        payloads = np.zeros((PAYLOAD, cap, self.n)) if self.payloads is not None else None
        for m in range(max(0, self.k - self.cap), self.k):        # the samples taken so far that it keeps
            ring[:, m % cap], ring_e[m % cap] = self.ring[:, m % self.cap], self.ring_e[m % self.cap]
            if payloads is not None:
                payloads[:, m % cap] = self.payloads[:, m % self.cap]
        self.ring, self.ring_e, self.payloads, self.cap = ring, ring_e, payloads, cap
        self.flat = self.ring.reshape(3, -1)                  # a view: sample m of lane l at m·lanes + l

    def payload_out(self):
        """(payloads, valid): the payload of the sample each line to the slave holds (the
        sender's, as ``Side.payload`` gave it), and whether it has one yet."""
        index = (self.k - self.fixed[:self.n]) if self.steady else self.last[:self.n]
        return self.payloads[:, index % self.cap, self.lane[:self.n]], index >= 0

    def advance(self, s, payload=None):
        """Take the samples s (3 × lanes) sent at t_k, and the payloads (7 × N) sent with
        those to the slave; return the samples due at t_{k+1}."""
        h, k, o = self.h, self.k, self.out
        e = sample_energy(s[0], s[1], s[2], h)
        self.energy_in = self.energy_in + e
        self.energy_out = self.energy_out + sample_energy(o[0], o[1], o[2], h)
        self.ring[:, k % self.cap] = s
        if not self.steady:                     # the shift credits no energy (below): it never reads them
            self.ring_e[k % self.cap] = e
        if payload is not None:
            self.payloads[:, k % self.cap] = payload
        j = self.k = k + 1
        if self.steady:
            # every lane a constant delay, caught up or its first sample not yet due, its
            # credit 0 and r̂ 1: the rules below then pass one sample a lane (none before the
            # first is due), credit its energy e and debit the same e for delivering it whole
            # (√1 and a paid delivery scale by 1.0), so the line is the shift they compute,
            # bit for bit: each lane's next sample, one slot on (np.take gathers them faster
            # than an index does)
            read, end = self.read, self.flat.shape[1]
            np.add(read, len(self.lane), out=read)
            np.subtract(read, end, out=read, where=read >= end)
            self.out = self.current = np.take(self.flat, read, axis=1)
            return self.out
        d = self.fixed
        if len(self.varying):
            if k - self.chunk >= DELAY_CHUNK:
                self._draw(k)
            d = d.copy()
            d[self.varying] = self.delays[self.seq, k - self.chunk]
        last = self.last
        due = due_index(j, d, last, np.where)
        self.rate = np.where(last >= 0, next_rate(self.rate, due - last), self.rate)
        passed = due - last
        for m in range(1, int(passed.max()) + 1):       # credit each sample passed, oldest first
            self.credit = np.where(m <= passed, self.credit + self.ring_e[(last + m) % self.cap, self.lane],
                                   self.credit)
        moved = passed > 0
        self.current = np.where(moved, self.ring[:, due % self.cap, self.lane], self.current)
        last = self.last = np.where(moved, due, last)
        live = last >= 0
        _deliver(self, live)
        self.delay_now = np.where(live, j - last, d)
        # a lane whose first sample is not due yet (j − d < 0) hands out 0, as the shift does
        # from its slot of sample j − d, not yet written (+0.0) while d < cap: so the shift
        # can start at the first step
        self.steady = (self.passive and not len(self.varying) and bool(np.all(last == np.maximum(j - d, -1)))
                       and bool(np.all(d < self.cap)) and not self.credit.any() and bool(np.all(self.rate == 1.0)))
        if self.steady:
            self.read = ((j - d) % self.cap) * len(self.lane) + self.lane
        return self.out


class _Network(_TwoWay):
    """2N packet-network lines (to the slave for lanes 0..N−1, to the master for N..2N−1),
    stepped as ``channel.network.NetworkLine`` steps one, on arrays, with its rules
    (``credit_packet``, ``arrival_step``, and ``channel.line``'s ``sample_energy``,
    ``next_rate``, ``delivery``).

    Each lane's packet delays and losses are drawn from its own line's models, once per
    packet in sending order as the line draws them, a chunk of steps at a time. Packets on
    their way sit in a table by send step (slot = step mod capacity); a calendar by arrival
    step links those arriving at one step in the order they were sent, which is the order the
    line's heap pops them in."""

    def __init__(self, channels, h: float, t0: float, n_steps: int, payloads: bool = False):
        lines = [c.to_slave for c in channels] + [c.to_master for c in channels]
        self.n, self.h, self.t0, self.n_steps, self.k = len(channels), h, t0, n_steps, 0
        lanes = len(lines)
        self.lane = np.arange(lanes)
        self.period = np.array([ln.send_period for ln in lines], dtype=np.int64)
        self.in_order = np.array([ln.in_order for ln in lines])
        self.playout = np.array([ln.receiver == "playout" for ln in lines])
        self.wait = np.array([ln.playout_steps for ln in lines], dtype=np.int64)
        self.hold = np.array([ln.missing == "hold" for ln in lines])
        self.average, self.passive = lines[0].average, lines[0].passive
        # a constant delay without loss is one number; every other lane calls its models
        self.fixed = np.array([delay_steps(ln.delay_model.delay, h) if type(ln.delay_model) is ConstantDelay
                               and ln.loss is None else -1 for ln in lines], dtype=np.int64)
        self.drawn = np.flatnonzero(self.fixed < 0)
        self.models = [(lines[i].delay_model, lines[i].loss, lines[i].send_period) for i in self.drawn]
        self.out, self.current = np.zeros((3, lanes)), np.zeros((3, lanes))
        zeros = functools.partial(np.zeros, lanes)
        self.energy_in, self.energy_out, self.unsent, self.energy_sent = zeros(), zeros(), zeros(), zeros()
        self.seen, self.credit, self.rate = zeros(), zeros(), np.ones(lanes)
        self.sum, self.count = [zeros() for _ in range(3)], zeros(dtype=np.int64)
        minus = functools.partial(np.full, lanes, -1, dtype=np.int64)
        self.last_arrival, self.credited, self.last_index, self.tick_index = minus(), minus(), minus(), minus()
        self.newest_delay = zeros(dtype=np.int64)
        self.delay_now = np.where(self.playout, self.wait, 0)
        self.counts = {name: zeros(dtype=np.int64) for name in NETWORK_COUNTS}
        self.payload_current = np.zeros((PAYLOAD, self.n)) if payloads else None
        self.cap = 0
        self._grow(int(max(self.fixed.max(initial=1), self.wait.max(initial=1))))
        self._draw(0)

    # -- the packets' delays and the table ---------------------------------------------------
    def _draw(self, k: int) -> None:
        """The delays [whole steps, −1 lost] of the packets sent on steps k … k + DELAY_CHUNK − 1
        of the lanes that draw them."""
        h, t0 = self.h, self.t0
        end = min(k + DELAY_CHUNK, self.n_steps)
        self.delays = np.full((len(self.drawn), DELAY_CHUNK), -1, dtype=np.int64)
        for row, (model, loss, period) in enumerate(self.models):
            sent = range(k + (-k) % period, end, period)
            # the line draws a packet's delay, then whether it is lost: two streams of their own
            delays = [model(t0 + i * h) for i in sent]
            lost = [loss.lost() for _ in sent] if loss is not None else [False] * len(sent)
            raw = np.array([math.nan if d is None or x else d for d, x in zip(delays, lost)], dtype=float)
            self.delays[row, np.array(sent, dtype=np.int64) - k] = np.where(np.isnan(raw), -1, _delay_steps(raw, h))
        self.chunk = k
        if len(self.drawn):
            self._grow(int(self.delays.max(initial=1)))

    def _grow(self, delay: int) -> None:
        """Make the table and the calendar hold packets of a delay (or a playout wait) of
        ``delay`` steps, moving the packets they hold. A packet due after the run's last step
        never comes: a table of the run's steps holds every one, and it is not booked."""
        cap = min(delay, self.n_steps) + 2
        if cap <= self.cap:
            return
        _check_transit(len(self.lane), cap, 10 * 8 + 1 + (PAYLOAD * 4 if self.payload_current is not None else 0))
        old = self.__dict__.copy() if self.cap else None
        lanes = len(self.lane)
        self.index = np.full((lanes, cap), -1, dtype=np.int64)      # the send step in the slot, −1 none
        self.arrival = np.zeros((lanes, cap), dtype=np.int64)
        self.arrived = np.zeros((lanes, cap), dtype=bool)            # on time in a playout buffer
        self.before, self.energy = np.zeros((lanes, cap)), np.zeros((lanes, cap))
        self.samples = np.zeros((3, lanes, cap))
        self.payloads = np.zeros((PAYLOAD, self.n, cap)) if self.payload_current is not None else None
        self.head, self.tail = np.full((lanes, cap), -1, dtype=np.int64), np.zeros((lanes, cap), dtype=np.int64)
        self.next = np.full((lanes, cap), -1, dtype=np.int64)
        self.cap = cap
        if old is None:
            return
        for m in range(max(0, self.k - old["cap"]), self.k):          # oldest first: the calendar's order
            slot = m % old["cap"]
            ls = np.flatnonzero(old["index"][:, slot] == m)
            if not len(ls):
                continue
            self.index[ls, m % cap] = m
            for name in ("arrival", "arrived", "before", "energy"):
                getattr(self, name)[ls, m % cap] = old[name][ls, slot]
            self.samples[:, ls, m % cap] = old["samples"][:, ls, slot]
            if self.payloads is not None:
                to_slave = ls[ls < self.n]
                self.payloads[:, to_slave, m % cap] = old["payloads"][:, to_slave, slot]
            waiting = ls[~old["arrived"][ls, slot] & (old["arrival"][ls, slot] <= self.n_steps)]
            self._book(waiting, m % cap, self.arrival[waiting, m % cap])

    def _book(self, lanes, slot: int, arrival) -> None:
        """Put the packets in ``slot`` of ``lanes`` last on the calendar of their arrival step."""
        key = arrival % self.cap
        first = self.head[lanes, key] < 0
        self.head[lanes[first], key[first]] = slot
        self.next[lanes[~first], self.tail[lanes[~first], key[~first]]] = slot
        self.tail[lanes, key] = slot
        self.next[lanes, slot] = -1

    def _credit(self, lanes, slots) -> None:
        """Credit the packets in ``slots`` of ``lanes`` (``NetworkLine._credit``), each lane's in
        the order given, one after the other: the sums run in the order the line's run."""
        if not len(lanes):
            return
        order = np.argsort(lanes, kind="stable")
        lanes, slots = lanes[order], slots[order]
        before, e = self.before[lanes, slots], self.energy[lanes, slots]
        first = np.ones(len(lanes), dtype=bool)
        first[1:] = lanes[1:] != lanes[:-1]
        if first.all():                           # a packet a lane: the rule as it is
            self.credit[lanes], self.seen[lanes] = credit_packet(self.credit[lanes], self.seen[lanes], before, e,
                                                                 np.where)
            self.credited[lanes] = self.index[lanes, slots]
            return
        # a burst: the total seen before a packet is the one after the packet before it, so the
        # credit is the lane's credit plus, in order, each packet's gap (0 when none) and energy,
        # summed left to right by add.accumulate (x + 0.0 is x: the credit is never −0.0)
        seen = np.where(first, self.seen[lanes], np.concatenate(([0.0], before[:-1] + e[:-1])))
        gap = np.where(before != seen, before - seen, 0.0)
        starts = np.flatnonzero(first)
        last = np.append(starts[1:], len(lanes)) - 1
        row = np.cumsum(first) - 1
        ordinal = np.arange(len(lanes)) - starts[row]
        owners = lanes[starts]
        terms = np.zeros((len(starts), 1 + 2 * (int(ordinal.max()) + 1)))
        terms[:, 0] = self.credit[owners]
        terms[row, 1 + 2 * ordinal], terms[row, 2 + 2 * ordinal] = gap, e
        self.credit[owners] = np.add.accumulate(terms, axis=1)[:, -1]
        self.seen[owners] = before[last] + e[last]
        self.credited[owners] = self.index[lanes[last], slots[last]]

    def _arrivals(self, j: int):
        """(lanes, slots) of the packets that arrive at step j, taken off the calendar rank by
        rank: each lane's in the order they were sent."""
        key = j % self.cap
        ls = np.flatnonzero(self.head[:, key] >= 0)
        sl = self.head[ls, key]
        self.head[:, key] = -1
        found = [(ls, sl)]
        while len(ls):
            nxt = self.next[ls, sl]
            more = nxt >= 0
            ls, sl = ls[more], nxt[more]
            found.append((ls, sl))
        return np.concatenate([f[0] for f in found]), np.concatenate([f[1] for f in found])

    # -- a step ------------------------------------------------------------------------------
    def counts_of(self, names):
        """The packet counts ``names`` of the lines to the slave, then of those to the master,
        as (2·len(names), N)."""
        return np.array([self.counts[name][half] for half in (slice(0, self.n), slice(self.n, None))
                         for name in names], dtype=float)

    def payload_out(self):
        """(payloads, valid): the payload of the sample each line to the slave holds, and
        whether it has one yet."""
        return self.payload_current, self.last_index[:self.n] >= 0

    def advance(self, s, payload=None):
        """Take the samples s (3 × lanes) sent at t_k (and the payloads, 7 × N, sent with
        those to the slave); return the samples due at t_{k+1} (``NetworkLine.advance``)."""
        h, k, o, c = self.h, self.k, self.out, self.counts
        e = sample_energy(s[0], s[1], s[2], h)
        self.energy_in = self.energy_in + e
        self.energy_out = self.energy_out + sample_energy(o[0], o[1], o[2], h)
        self.unsent = self.unsent + e
        if self.average:
            self.sum = [m + x for m, x in zip(self.sum, s)]
            self.count = self.count + 1
        send = k % self.period == 0
        if send.any():
            self._send(k, send, s, payload)
        self.k = j = k + 1
        fresh = self._receive(j)
        got = fresh >= 0
        c["delivered"] += got
        self.last_index = np.where(got, fresh, self.last_index)
        slot = np.where(got, fresh, 0) % self.cap
        self.current = np.where(got, self.samples[:, self.lane, slot], self.current)
        if self.payload_current is not None:
            n = self.n
            self.payload_current = np.where(got[:n], self.payloads[:, self.lane[:n], slot[:n]], self.payload_current)
        # r̂ spreads repeats; with zeros for missing samples nothing is repeated, no update
        tick = (j % self.period == 0) & self.hold
        moved = self.last_index - self.tick_index
        self.rate = np.where(tick & (self.tick_index >= 0), next_rate(self.rate, moved / self.period), self.rate)
        self.tick_index = np.where(tick, self.last_index, self.tick_index)
        none = self.last_index < 0
        zero = ~none & ~got & ~self.hold
        c["zeroed"] += zero
        c["held"] += ~none & ~got & self.hold
        _deliver(self, ~none & ~zero)
        self.delay_now = np.where(none, np.where(self.playout, self.delay_now, self.newest_delay), j - self.last_index)
        return self.out

    def _send(self, k: int, send, s, payload) -> None:
        """The packets of step k, on the lanes that send one (``NetworkLine._send``)."""
        c = self.counts
        e_packet = self.unsent
        self.unsent = np.where(send, 0.0, self.unsent)
        sample = s
        if self.average:
            sample = [m / self.count for m in self.sum]
            self.sum = [np.where(send, 0.0, m) for m in self.sum]
            self.count = np.where(send, 0, self.count)
        if k - self.chunk >= DELAY_CHUNK:
            self._draw(k)
        d = self.fixed.copy()
        d[self.drawn] = self.delays[:, k - self.chunk]
        before = self.energy_sent
        self.energy_sent = np.where(send, before + e_packet, before)
        c["sent"] += send
        c["lost"] += send & (d < 0)
        ls = np.flatnonzero(send & (d >= 0))
        arrival = arrival_step(k, d[ls], self.last_arrival[ls], self.in_order[ls], np.where)
        self.last_arrival[ls] = arrival
        self.newest_delay[ls] = d[ls]
        slot = k % self.cap
        self.index[ls, slot], self.arrival[ls, slot], self.arrived[ls, slot] = k, arrival, False
        self.before[ls, slot], self.energy[ls, slot] = before[ls], e_packet[ls]
        self.samples[:, ls, slot] = np.array(sample)[:, ls]
        if self.payloads is not None and payload is not None:
            to_slave = ls[ls < self.n]
            self.payloads[:, to_slave, slot] = payload[:, to_slave]
        due = arrival <= self.n_steps
        self._book(ls[due], slot, arrival[due])

    def _receive(self, j: int):
        """The send step of the packet each lane's receiver takes up at step j, −1 none: the
        newest arrived (later than the one out), or the one whose playout time it is."""
        c = self.counts
        fresh = np.full(len(self.lane), -1, dtype=np.int64)
        lanes, slots = self._arrivals(j)
        if len(lanes):
            index = self.index[lanes, slots]
            playout = self.playout[lanes]
            # a lane's arrivals come oldest first: one is newer than every packet credited
            # before it exactly when it is newer than the last credited before this step
            newer = index > self.credited[lanes]
            late = playout & (self.arrival[lanes, slots] > index + self.wait[lanes])
            # newest: a packet newer than the one out is credited and taken, and the one it
            # overtakes on arrival is late; an older one is late
            taken = ~playout & newer
            np.add.at(c["late"], lanes, late | (~playout & ~newer) | taken)
            c["late"][np.unique(lanes[taken])] -= 1
            np.maximum.at(fresh, lanes[taken], index[taken])
            credited = newer & (late | ~playout)
            self._credit(lanes[credited], slots[credited])
            waiting = playout & ~late                            # in the playout buffer
            self.arrived[lanes[waiting], slots[waiting]] = True
            self.index[lanes[~waiting], slots[~waiting]] = -1
        # playout: the packet sent D steps ago plays now, if it came in time (it is newer
        # than any credited: those were late, sent before it)
        play = j - self.wait
        ps = play % self.cap
        on = self.playout & (play >= 0) & (self.index[self.lane, ps] == play) & self.arrived[self.lane, ps]
        ls = np.flatnonzero(on)
        self._credit(ls, ps[ls])
        fresh[ls] = play[ls]
        self.index[ls, ps[ls]] = -1
        return fresh


def _lanes(value, lanes: slice):
    """The part of a step's argument on some lanes: of an array, of each array of a tuple."""
    if isinstance(value, np.ndarray):
        return value[lanes]
    if isinstance(value, tuple):
        return tuple(_lanes(v, lanes) for v in value)
    return value


class _Part:
    """Lanes of a batch that run one generated step: its function on their constants."""

    def __init__(self, lanes: slice, side, constants: dict, make, wrench_groups, features: bool):
        """side: the first of the part's sides (its substeps, coupling and role are theirs);
        constants: every constant of the batch's lanes, by name (``Side._constants``)."""
        k = {name: v[lanes] for name, v in constants.items()}
        self.lanes, self.substeps = lanes, side.substeps
        step = make(_lanes_wrench(wrench_groups, lanes.stop - lanes.start), **{p: k[p] for p in make.constants})
        self.advance = step if features else step[0]
        # without the remedies: advance, which also observes the state it starts from
        self.advance_observed = None if features else step[2]
        port, out = feature_functions(side.coupling, side.role)
        self.port, self.out = _bind(port, k, sin=np.sin), _bind(out, k)

    def output_at(self, y, u):
        """What the lanes send from the states y holding the samples u (``Side._output_at``,
        and ``Side.wave_out`` without the remedies: the same port and wave)."""
        return self.out(*self.port(*y[6:15], *u), *u)


class _Batch:
    """N cases with the same step, substeps, kinds of model and remedies, stacked as 2N side
    lanes; the master and slave lanes run apart (two parts) when their substeps or, under
    power coupling, their generated steps differ."""

    def __init__(self, physics, h: float, t0: float, n_steps: int):
        masters = tuple(p.master for p in physics)
        slaves = tuple(p.slave for p in physics)
        sides = masters + slaves
        n = len(masters)
        self.n, self.h, self.t0 = n, h, t0
        self.remedies = physics[0].remedies
        self.features = masters[0].features
        ops, envs = [s.model for s in masters], [s.model for s in slaves]
        consts = [s._constants() for s in sides]
        constants = {name: np.array([c[name] for c in consts]) for name in consts[0]}
        plain = _batched_make()
        self.observe = plain(_stacked_wrench(ops, envs), **{p: constants[p] for p in plain.constants})[1]
        if self.features:
            makes = [_batched_make_ext(*feature_functions(s.coupling, s.role)) for s in (masters[0], slaves[0])]
        else:
            makes = [plain, plain]
        if makes[0] is makes[1] and masters[0].substeps == slaves[0].substeps:
            self.parts = [_Part(slice(0, 2 * n), masters[0], constants, makes[0],
                                [(slice(0, n), ops), (slice(n, 2 * n), envs)], self.features)]
        else:
            self.parts = [_Part(slice(0, n), masters[0], constants, makes[0], [(slice(0, n), ops)], self.features),
                          _Part(slice(n, 2 * n), slaves[0], constants, makes[1], [(slice(0, n), envs)],
                                self.features)]
        self.y = [np.array(col) for col in zip(*(s.y for s in sides))]
        if physics[0].network is not None:
            self.lines = _Network([p.network for p in physics], h, t0, n_steps, payloads=self._compensated)
        else:
            self.lines = _Lines([p.config for p in physics], h, t0, n_steps,
                                passive=physics[0].line_modes[1], payloads=self._compensated)
        self.zero = np.zeros(2 * n)
        self.total = np.empty(2 * n)                      # _check's
        self.failed = {}                                  # case -> (role, time)
        self.payload = None                               # what the master sends with its waves
        if self.features:
            self._features(slaves)

    @property
    def _compensated(self) -> bool:
        return self.remedies is not None and self.remedies["drift_compensation"] is not None

    def _features(self, slaves):
        """The remedies' per-lane settings and state (``Side._step_features``): K_d, the
        low-pass factor and 1/b of the drift compensation (0 on lanes without it), the
        reference r and the low-passed offset L."""
        n = self.n
        comp = [s.compensation is not None for s in slaves]
        self.gain = np.concatenate((np.zeros(n), [s.compensation.gain if c else 0.0 for s, c in zip(slaves, comp)]))
        self.lowpass = np.array([s.lowpass_factor() if c else 1.0 for s, c in zip(slaves, comp)])
        self.ib = np.array([1.0 / s.b for s in slaves])
        self.takes_payload = np.concatenate((np.zeros(n, dtype=bool), comp))
        self.reference = [np.zeros(2 * n) for _ in range(3)]
        self.offset = [np.zeros(n) for _ in range(3)]
        self.average = slaves[0].wave_sampling == "average"
        self.wave = slaves[0].coupling == "wave"
        self.payload = self.master_payload(0) if self._compensated else None

    def master_payload(self, k: int):
        """The payload the master lanes send with their samples at t_k (``Side.payload``)."""
        y, n = self.y, self.n
        return np.array([np.full(n, self.t0 + k * self.h)] + [y[i][:n] for i in (12, 13, 14, 21, 22, 23)])

    def _advance(self, y, t, *args):
        """The generated step of every part on its lanes; the lanes' new states (and, without
        the remedies, the waves they send and the sum of each lane's new states)."""
        if len(self.parts) == 1:
            part = self.parts[0]
            return part.advance(y, t, self.h / part.substeps, part.substeps, *args)
        outs = []
        for part in self.parts:
            sl = part.lanes
            local = [_lanes(a, sl) for a in args]
            outs.append(part.advance([c[sl] for c in y], t, self.h / part.substeps, part.substeps, *local))
        if self.features:
            return [np.concatenate(c) for c in zip(*outs)]
        return ([np.concatenate(c) for c in zip(*(o[0] for o in outs))],
                [np.concatenate(c) for c in zip(*(o[1] for o in outs))], np.concatenate([o[2] for o in outs]))

    def output_at(self, y, u):
        """What every lane sends from states y holding samples u (``Side._output_at``)."""
        if len(self.parts) == 1:
            return self.parts[0].output_at(y, u)
        outs = [p.output_at([c[p.lanes] for c in y], [c[p.lanes] for c in u]) for p in self.parts]
        return [np.concatenate(c) for c in zip(*outs)]

    def first_waves(self):
        """The waves both sides send at t0 (nothing received yet), as ``Side.wave_out``."""
        return np.array(self.output_at(self.y, (self.zero, self.zero, self.zero)))

    def step(self, k: int, wave, line_out, observe: bool = False):
        """Step k: both sides from t_{k−1} holding what the lines delivered, the lines
        taking the waves (and the master's payloads) sent at t_{k−1}; returns the new waves
        and deliveries, and with ``observe`` (when :attr:`fused`) what observe gives of the
        states at t_{k−1}, found by the step as it goes."""
        t = self.t0 + (k - 1) * self.h
        n = self.n
        # to_master (the lines' lanes N..2N−1) feeds the master, to_slave the slave
        s_in = tuple(np.concatenate((line_out[:, n:], line_out[:, :n]), axis=1))
        total = None                  # the plain step sums its new state (Side.step's test) itself
        if self.features:
            sent = self._step_features(t, s_in)
        elif observe:
            part = self.parts[0]
            self.y, sent, observed, total = part.advance_observed(self.y, t, self.h / part.substeps, part.substeps,
                                                                  s_in, (0.0, 0.0, 0.0))
        else:
            self.y, sent, total = self._advance(self.y, t, s_in, (0.0, 0.0, 0.0))
        out = self.lines.advance(wave, self.payload)
        if self.payload is not None:
            self.payload = self.master_payload(k)
        self._check(k, total)
        return (np.array(sent), out, observed) if observe else (np.array(sent), out)

    def _step_features(self, t, u):
        """``Side._step_features`` on every lane: the drift reference from the payload the
        line to the slave holds, the extended RK4 step (taken again with less correction on
        the lanes where it would overdraw the tank), the output sampled or averaged."""
        n, h = self.n, self.h
        kd = self.zero
        if self.payload is not None:
            payload, valid = self.lines.payload_out()
            take = self.takes_payload[n:] & valid
            if take.any():
                kd = np.where(np.concatenate((np.zeros(n, dtype=bool), take)), self.gain, 0.0)
                y = self.y
                for i in range(3):
                    low, r = eq.drift_reference(payload[1 + i], payload[4 + i], y[21 + i][n:], self.offset[i],
                                                self.lowpass, self.ib)
                    self.offset[i] = np.where(take, low, self.offset[i])
                    self.reference[i] = np.concatenate((self.reference[i][:n],
                                                        np.where(take, r, self.reference[i][n:])))
        start = list(self.y)
        start[18] = start[19] = start[20] = self.zero              # ∫o dt over this step only
        ref = tuple(self.reference)
        y = self._advance(start, t, u, (0.0, 0.0, 0.0), ref, kd)
        redo = (y[24] < 0.0) & (kd > 0.0)
        while redo.any():
            kd = np.where(redo, eq.reduced_gain(kd, self.gain, np.where), kd)
            again = self._advance(start, t, u, (0.0, 0.0, 0.0), ref, kd)
            y = [np.where(redo, a, b) for a, b in zip(again, y)]
            redo = redo & (y[24] < 0.0) & (kd > 0.0)
        if self.average:
            out = (y[18] / h, y[19] / h, y[20] / h)
            if self.wave:
                loss = eq.sampling_loss(y[16] - start[16], *u, *out, h)
                y[16] = y[16] - loss
                y[17] = y[17] + loss
        else:
            out = self.output_at(y, u)
        self.y = y
        return out

    def _check(self, k: int, total=None):
        # the scalar engine's test: the sum of the states, in their order, is not finite
        if total is None:
            y, total = self.y, self.total
            np.add(y[0], y[1], out=total)
            for state in y[2:]:
                np.add(total, state, out=total)
        bad = ~np.isfinite(total)
        if bad.any():
            for lane in np.flatnonzero(bad):
                case = int(lane) % self.n
                if case not in self.failed:
                    role = MASTER if lane < self.n else SLAVE
                    self.failed[case] = (role, self.t0 + k * self.h)

    @property
    def fused(self) -> bool:
        """Whether a step can observe the states it starts from (``advance_observed``): one
        part, without the remedies. The row of t_k is then made at step k + 1, from what
        the lines held at t_k (:meth:`taken`)."""
        return len(self.parts) == 1 and self.parts[0].advance_observed is not None and self.remedies is None

    def taken(self):
        """What a row takes of the lines: the energy in transit [J] and each way's delay [s]."""
        lines, n = self.lines, self.n
        return lines.energy_in_transit, lines.delay_now[:n] * self.h, lines.delay_now[n:] * self.h

    def row(self, k: int, observed=None, taken=None):
        """The result columns of every case at t_k, as (columns, N): those of COLUMNS, then
        the remedies' (``feature_columns``). ``observed`` and ``taken``: what observe gives
        of the states at t_k and what :meth:`taken` gave at t_k, for a row made later."""
        n, lines = self.n, self.lines
        t = self.t0 + k * self.h
        y = self.y
        obs = np.array(np.broadcast_arrays(*(observed or self.observe(y[:18], t, (0.0, 0.0, 0.0)))))
        remedies = self.remedies
        if self.features:
            obs[6] = obs[6] + y[24]                      # the tank's energy is stored too
        energy, to_slave, to_master = taken or self.taken()
        if remedies is not None and remedies["coupling"] == "power":
            energy = obs[8][:n] + obs[8][n:]              # ∫(P_master + P_slave) dt
        rows = [np.full((1, n), t), obs[:, :n], obs[:, n:], energy[None], to_slave[None], to_master[None]]
        if remedies is not None:
            if remedies["drift_compensation"] is not None:
                rows.append(y[24][n:][None])
            if remedies["network"] is not None:
                rows.append(lines.counts_of(CHANNEL_COUNTS))
        return np.vstack(rows)


def batch_key(physics: CasePhysics):
    """Cases that run in one batch share their substeps, kinds of model, remedies and the
    channel's own modes (its lines' averaging and passivity)."""
    master, slave, r = physics.master, physics.slave, physics.remedies
    remedies = None if r is None else (r["network"] is not None, r["wave_sampling"], r["coupling"],
                                       r["drift_compensation"] is not None)
    return (master.substeps, slave.substeps, type(master.model), type(slave.model), remedies, physics.line_modes)


def _columns(physics: CasePhysics) -> tuple:
    return COLUMNS + (feature_columns(physics.remedies) if physics.remedies else ())


def run_batch(scenario: Scenario | str, cases, *, step_size: float = DEFAULT_STEP_SIZE,
              stop_time: float | None = None, output_interval: float | None = None,
              algorithm: str = "jacobi", progress: bool = False, max_steps: int = MAX_STEPS,
              **features) -> list:
    """Run many cases of one scenario at once, as arrays over the cases.

    Parameters
    ----------
    scenario : Scenario or str
        The task, or its name.
    cases : sequence of dict
        One ``{"component.parameter": value}`` per case (FMU names: any parameter of the
        FMUs, the remedies' and the packet network's included).
    step_size : float
        Communication step h [s], the same for every case.
    stop_time : float, optional
        End of the runs [s]; the scenario's own by default.
    output_interval : float, optional
        Time between recorded rows [s], a whole number of steps (every step by default).
    algorithm : {"jacobi"}
        The batched engine runs the Jacobi order only; anything else is refused.
    progress : bool
        A progress bar on stderr when it is a terminal.
    max_steps : int
        Refuse runs of more steps than this.
    **features
        ``run_python``'s ``network``, ``wave_sampling``, ``drift_compensation`` and
        ``coupling``, for every case (a case's parameters may set them too).

    Returns
    -------
    list
        Per case, in order: a :class:`Result` with the columns of ``run_python``, the
        remedies' included (its ``data`` a view into the batch's arrays), and its metadata
        (what ran, what the rows saw: a varying delay's range, the packet counts; the
        versions), with the batch's size and wall time, ``wall_time`` its share; or the
        :class:`~sysdesc.errors.RunFailure` saying why that case failed (its state stopped
        being finite).

    Raises
    ------
    ParameterError
        For a parameter the batched engine cannot set (named), or a value it cannot take.
    InputError
        For a step that is not positive, a bad stop time or output interval, or rows that
        would not fit in memory.

    Examples
    --------
    >>> out = run_batch("obstacle", [{"channel.delay": 0.1}, {"channel.delay": 0.2}], stop_time=0.5,
    ...                 output_interval=0.1)
    >>> [r.meta["end_to_end_delay"]["to_slave_seconds"] for r in out]
    [0.1, 0.2]
    """
    if algorithm != "jacobi":
        raise InputError(f"the batched engine runs the Jacobi order only, not {algorithm!r}")
    for name in features:
        if name not in FEATURE_DEFAULTS:
            raise TypeError(f"run_batch() got an unexpected keyword argument {name!r}")
    scenario = get_scenario(scenario)
    h = check_positive("step size", step_size)
    stop = check_non_negative("stop time", scenario.stop_time if stop_time is None else stop_time)
    n = steps_within(0.0, stop, h, max_steps)
    every = recording_stride(output_interval, h)
    cases = _cases(cases)
    rows = len(range(0, n + 1, every)) + (n % every != 0)
    _check_memory(len(cases), rows, len(cases) * len(COLUMNS))         # before building anything
    base = _named(0, len(cases), _base_system, scenario, features)
    physics = [_case_at(i, cases, scenario, h, base) for i in range(len(cases))]
    for i, p in enumerate(physics):
        for name, side in (("master", p.master), ("slave", p.slave)):
            _named(i, len(cases), check_substeps, name, n, side.substeps, max_steps)
    _check_memory(len(cases), rows, sum(len(_columns(p)) for p in physics))
    groups = {}
    for i, p in enumerate(physics):
        groups.setdefault(batch_key(p), []).append(i)
    outcomes = [None] * len(cases)
    for members in groups.values():
        done = _run_group([physics[i] for i in members], [cases[i] for i in members], scenario, h, n, every,
                          progress)
        for i, outcome in zip(members, done):
            outcomes[i] = outcome
    return outcomes


def _base_system(scenario, features: dict) -> System:
    """``scenario_system`` of the cases' scenario and features, refused in run_python's words."""
    with _in_run_pythons_words():
        return scenario_system(scenario, **features)


def _case_at(i: int, cases: list, scenario, h: float, base: System) -> CasePhysics:
    """case_physics of case i; a refusal of one of several names the case."""
    return _named(i, len(cases), case_physics, scenario, cases[i], h, base=base)


def _named(i: int, count: int, fn, *args, **kwargs):
    """``fn(*args, **kwargs)``; its refusal, for case i of ``count`` > 1, naming the case."""
    try:
        return fn(*args, **kwargs)
    except InputError as e:
        if count == 1:
            raise
        raise type(e)(f"case {i} of {count}: {e}") from None


def _cases(cases) -> list[dict]:
    """The cases as dicts; ParameterError for what is no sequence of mappings."""
    if isinstance(cases, (str, bytes, Mapping)) or not isinstance(cases, Iterable):
        raise ParameterError(f"cases are a sequence of {{COMPONENT.PARAMETER: value}} mappings, not a "
                             f"{type(cases).__name__}")
    out = []
    for i, c in enumerate(cases):
        if c is not None and not isinstance(c, Mapping):
            raise ParameterError(f"case {i} is a {type(c).__name__}, not a mapping of COMPONENT.PARAMETER to value")
        out.append(dict(c or {}))
    return out


def _check_memory(cases: int, rows: int, columns: int) -> None:
    """Refuse results of ``columns`` columns over all cases, ``rows`` rows each, that would
    not fit in memory."""
    if rows * columns * 8 > MAX_MEMORY_BYTES:
        raise InputError(f"{cases} case{'s' if cases != 1 else ''} of {rows} rows would not fit in memory: run fewer at once "
                         "or record less often (output_interval=)")


def _run_group(physics, cases, scenario, h, n, every, progress):
    started = _time.perf_counter()
    batch = _Batch(physics, h, 0.0, n)
    recorded = [k for k in range(0, n + 1) if k % every == 0 or k == n]
    columns = _columns(physics[0])
    data = np.empty((batch.n, len(recorded), len(columns)))      # case × rows × columns: a block a case
    bar = Progress(n, progress)
    wave = batch.first_waves()
    out = batch.lines.out
    fused = batch.fused
    pending = None                    # (row, step, what the lines held) of a row the next step observes
    if fused:
        pending = (0, 0, batch.taken())
    else:
        data[:, 0] = batch.row(0).T
    r = 1
    with np.errstate(all="ignore"):               # a failing case's lanes go NaN, alone
        for k in range(1, n + 1):
            if pending is not None:
                wave, out, observed = batch.step(k, wave, out, observe=True)
                data[:, pending[0]] = batch.row(pending[1], observed, pending[2]).T
                pending = None
            else:
                wave, out = batch.step(k, wave, out)
            if r < len(recorded) and recorded[r] == k:
                if fused and k < n:
                    pending = (r, k, batch.taken())
                else:
                    data[:, r] = batch.row(k).T
                r += 1
                bar.update(k)
    bar.close()
    wall = _time.perf_counter() - started
    found = versions(fmi=False)                   # names to strings: each case gets a copy
    # the cases' systems are copies of one, wired alike: their connections' delays found once
    first = physics[0].system
    wired = (first, connection_delays(first, h, "jacobi"))
    return [_outcome(batch, i, data[i], columns, case, p, scenario, h, n, every, wall, found, wired)
            for i, (case, p) in enumerate(zip(cases, physics))]


def _wired_alike(a: System, b: System) -> bool:
    """Whether two systems hold the same connections (the very objects) between components
    of the same names, order and steps: what connection_delays reads."""
    return (len(a.connections) == len(b.connections) and all(x is y for x, y in zip(a.connections, b.connections))
            and [(c.name, c.step_multiple) for c in a.components] == [(c.name, c.step_multiple) for c in b.components])


def _outcome(batch, i, data, columns, case, physics, scenario, h, n, every, wall, found, wired):
    system = physics.system
    if i in batch.failed:
        role, t = batch.failed[i]
        return RunFailure(str(not_finite(role, t)))
    connections = [dict(c) for c in wired[1]] if _wired_alike(system, wired[0]) else None
    meta = {"scenario": scenario.name, **run_record(system, engine=ENGINE, algorithm="jacobi", h=h,
                                                    connections=connections, remedies=physics.remedies),
            "start_values": dict(case), "batch_size": batch.n, "step": h, "steps": n, "start_time": 0.0,
            "stop_time": n * h, "output_interval": every * h, "rows": len(data),
            "wall_time": wall / batch.n, "batch_wall_time": wall,
            "real_time_factor": n * h * batch.n / wall if wall > 0 else None, "versions": dict(found)}
    # what the delay columns saw: observed reads it only when the delay was not constant
    summary = summary_of(columns, data) if meta["end_to_end_delay"] is None else {}
    return Result(columns, data, observed(meta, columns, data[-1], summary))

