"""The batched engine: many cases of one scenario stepped at once, as numpy arrays over the
batch (issue 13).

Each case is what :func:`~sysdesc.run.engine.run_python` runs (a scenario with parameters
set), and the batch reproduces it case by case, to rounding. Nothing is written twice:

- a side's equations are those of ``master_slave.equations``; the straight-line RK4 step
  that :func:`master_slave.side.generate_3r` pastes together from them is the very code
  that runs here, compiled with numpy's sin and cos in place of math's, on arrays;
- the operator and environment models are ``master_slave.models.WRENCH_EQUATIONS``, called
  with the fields of every case as arrays and numpy's where/sin/atan2/hypot;
- the delay line's rules are ``channel.line``'s (sample_energy, due_index, next_rate,
  delivery), on arrays; the delays come from each case's own delay model, called in the
  order a DelayLine calls it (jitter draws included);
- the constants, initial states and RK4 substeps come from a scalar ``Side`` built for
  each case by ``fmus.parameters.build_side`` from every parameter's value, as
  ``run_python`` and the FMUs build theirs, so the batch starts where they would.

Master and slave sides of all N cases are stacked into arrays of 2N (master lanes first),
and so are the two lines of the channel (to the slave first), so every numpy operation
serves both. A case whose state stops being finite fails alone: its lanes go on as NaN and
its outcome is the error, as the FMU of that side reports it.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time as _time
import types

import numpy as np

from channel import delay_steps
from channel.line import delivery, due_index, next_rate, sample_energy
from fmus.parameters import build_side
from master_slave import Side
from master_slave import equations as eq
from master_slave.models import WRENCH_EQUATIONS
from master_slave.side import generate_3r

from ..description.scenarios import Scenario, get_scenario
from ..description.system import (CHANNEL, COLUMNS, DEFAULT_STEP_SIZE, MASTER, SLAVE, channel_config,
                                  effective_parameters, teleop_system)
from ..errors import InputError, ParameterError
from .results import Result
from .scaffold import (MAX_MEMORY_BYTES, MAX_STEPS, Progress, check_non_negative, check_positive, number_of_steps,
                       recording_stride, run_record)

ENGINE = "batch"
def _elementwise(function):
    """A math function of two floats applied element by element, as floats."""
    ufunc = np.frompyfunc(function, 2, 1)
    return lambda x, y: ufunc(x, y).astype(float)


# numpy's sin and cos are the C library's, as math's are: the same bits. Its arctan2 and
# hypot are its own and differ from math's in the last bit now and then (atan2 in about
# one case in twelve): those two go through math, element by element (only the handle uses them).
ARRAY_OPS = types.SimpleNamespace(where=np.where, sin=np.sin, cos=np.cos, atan2=_elementwise(math.atan2),
                                  hypot=_elementwise(math.hypot))
OBSERVED = len(Side.OBSERVED)               # columns of a side in a result


# -- a case's physics from its parameters -------------------------------------------------------
CHANNEL_NAMES = ("delay", "delay_profile", "jitter", "seed")     # what the batch's lines model
# run_python's options the batch does not have yet, at the values that leave them off
FEATURE_DEFAULTS = {"network": None, "wave_sampling": "end", "drift_compensation": None, "coupling": "wave"}


@functools.lru_cache(maxsize=4096)
def _side_of(role: str, items: tuple, h: float, t0: float) -> Side:
    """The Side of these parameter values, built once for all the cases that share it (the
    batch only reads it: constants, initial state, model, substeps)."""
    return build_side(role, dict(items), h, t0)


def case_physics(scenario: Scenario | str, parameters: dict | None, h: float, t0: float = 0.0):
    """The physics of one case: (master Side, ChannelConfig, slave Side) of ``scenario`` with
    ``parameters`` ({"component.parameter": value}, FMU names) set, for a step h [s], built
    from every parameter's value as ``run_python`` and the FMUs build theirs
    (``fmus.parameters``).

    Raises
    ------
    ParameterError
        For a name the FMUs do not have or a value they refuse, and for what the batched
        engine cannot run yet (it names it).
    """
    scenario = get_scenario(scenario) if isinstance(scenario, str) else scenario
    for key in parameters or {}:
        comp, _, name = str(key).partition(".")
        if comp == CHANNEL and name not in CHANNEL_NAMES:
            raise ParameterError(f"the batched engine cannot set {key} yet")
    system = teleop_system(scenario, start_values=parameters)
    try:
        master, slave = (_side_of(role, tuple(sorted(effective_parameters(system.component(role)).items())),
                                  h, t0) for role in (MASTER, SLAVE))
        config = channel_config(effective_parameters(system.component(CHANNEL)))
    except (TypeError, ValueError) as e:
        if isinstance(e, ParameterError):
            raise
        raise ParameterError(f"a case of {scenario.name}: {e}") from None
    for side in (master, slave):
        if type(side.model) not in WRENCH_EQUATIONS or side.arm.n != 3 or side.features:
            raise ParameterError(f"the batched engine cannot run the {side.role} side's "
                                 f"{type(side.model).__name__} on {side.arm.n} links yet")
    return master, config, slave


# -- the arrays ---------------------------------------------------------------------------------

@functools.cache
def _batched_make():
    """The side's generated 3R step (``generate_3r``), compiled with numpy's sin and cos: the
    same statements, on arrays."""
    make = generate_3r()
    names = make.__globals__
    if not {"sin", "cos"} <= set(names):
        raise RuntimeError("the generated step no longer takes sin and cos from its namespace")
    batched = types.FunctionType(make.__code__, dict(names, sin=np.sin, cos=np.cos), "make_batched")
    batched.constants = make.constants
    return batched


def _fields(models):
    """The fields of same-typed dataclass models as arrays, nested dataclasses as namespaces."""
    out = {}
    for f in dataclasses.fields(models[0]):
        values = [getattr(m, f.name) for m in models]
        out[f.name] = _fields(values) if dataclasses.is_dataclass(values[0]) else np.array(values, dtype=float)
    return types.SimpleNamespace(**out)


def _stacked_wrench(operators, environments):
    """W_ext of 2N stacked lanes: the operator's on the master lanes, the environment's on
    the slave lanes, each from the models' own equations on arrays."""
    n = len(operators)
    op_eq, env_eq = WRENCH_EQUATIONS[type(operators[0])], WRENCH_EQUATIONS[type(environments[0])]
    op_p, env_p = _fields(operators), _fields(environments)

    def wrench(t, pose, twist):
        out = np.empty((3, 2 * n))
        for half, equation, p in ((slice(0, n), op_eq, op_p), (slice(n, 2 * n), env_eq, env_p)):
            w = equation(t, [c[half] for c in pose], [c[half] for c in twist], p, ARRAY_OPS)
            out[0, half], out[1, half], out[2, half] = w        # a component may be a float
        return out[0], out[1], out[2]
    return wrench


class _Lines:
    """2N delay lines (to the slave for lanes 0..N−1, to the master for N..2N−1), stepped
    as ``channel.line.DelayLine`` steps one, with its rules on arrays. The samples not yet
    passed sit in a ring of as many steps as the longest delay."""

    def __init__(self, configs, h: float, t0: float, n_steps: int):
        self.h, self.k = h, 0
        lanes = 2 * len(configs)
        self.fixed = np.ones(lanes, dtype=np.int64)    # a constant delay's whole steps
        models, lane_seq = {}, []
        for lane, (direction, c) in enumerate((d, c) for d in (0, 1) for c in configs):
            if c.kind == "constant":        # as ChannelConfig.describe counts it
                self.fixed[lane] = delay_steps(c.delay, h)
            else:
                lane_seq.append((lane, models.setdefault((c, direction), len(models))))
        # each varying delay model called once per step, in order, as its DelayLine calls it
        self.delays = np.ones((len(models), max(n_steps, 1)), dtype=np.int64)
        for (config, direction), row in models.items():
            model = config.model(direction)
            self.delays[row, :n_steps] = [delay_steps(model(t0 + j * h), h) for j in range(1, n_steps + 1)]
        self.varying = np.array([lane for lane, _ in lane_seq], dtype=np.int64)
        self.seq = np.array([row for _, row in lane_seq], dtype=np.int64)
        self.cap = int(max(self.fixed.max(), self.delays.max(initial=1))) + 1
        self.ring = np.zeros((3, self.cap, lanes))
        self.flat = self.ring.reshape(3, -1)                  # a view: sample m of lane l at m·lanes + l
        self.steady = False
        self.ring_e = np.zeros((self.cap, lanes))
        self.lane = np.arange(lanes)
        self.out = np.zeros((3, lanes))
        self.current = np.zeros((3, lanes))
        self.credit, self.energy_in, self.energy_out = np.zeros(lanes), np.zeros(lanes), np.zeros(lanes)
        self.rate = np.ones(lanes)
        self.last = np.full(lanes, -1, dtype=np.int64)
        self.delay_now = np.zeros(lanes, dtype=np.int64)

    def advance(self, s):
        """Take the samples s (3 × lanes) sent at t_k; return those due at t_{k+1}."""
        h, k, o = self.h, self.k, self.out
        e = sample_energy(s[0], s[1], s[2], h)
        self.energy_in = self.energy_in + e
        self.energy_out = self.energy_out + sample_energy(o[0], o[1], o[2], h)
        self.ring[:, k % self.cap] = s
        self.ring_e[k % self.cap] = e
        j = self.k = k + 1
        if self.steady:
            # every lane a constant delay, live and caught up, its credit 0 and r̂ 1: the
            # rules below then pass exactly one sample a lane, credit its energy e and debit
            # the same e for delivering it whole (√1 and a paid delivery scale by 1.0), so
            # the line is the shift they compute, bit for bit
            self.out = self.current = self.flat[:, ((j - self.fixed) % self.cap) * len(self.lane) + self.lane]
            return self.out
        d = self.fixed
        if len(self.varying):
            d = d.copy()
            d[self.varying] = self.delays[self.seq, k]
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
        c = self.current
        s0, s1, s2, credit = delivery(c[0], c[1], c[2], self.rate, self.credit, h, np.where, np.sqrt)
        self.out = np.where(live, np.array((s0, s1, s2)), 0.0)
        self.credit = np.where(live, credit, self.credit)
        self.delay_now = np.where(live, j - last, d)
        self.steady = (not len(self.varying) and bool(np.all(last == j - d)) and not self.credit.any()
                       and bool(np.all(self.rate == 1.0)))
        return self.out


class _Batch:
    """N cases with the same step, substeps and kinds of model, stacked as 2N side lanes
    (when the master's substeps differ from the slave's, every step takes a second pass)."""

    def __init__(self, physics, h: float, t0: float, n_steps: int):
        masters, configs, slaves = zip(*physics)
        sides = masters + slaves
        self.n, self.h, self.t0 = len(masters), h, t0
        self.substeps = (masters[0].substeps, slaves[0].substeps)
        self.is_master = np.arange(2 * self.n) < self.n
        make = _batched_make()
        consts = [s._constants() for s in sides]
        self.constants = {p: np.array([c[p] for c in consts]) for p in make.constants}
        wrench = _stacked_wrench([s.model for s in masters], [s.model for s in slaves])
        self.advance, self.observe = make(wrench, **self.constants)
        self.y = [np.array(col) for col in zip(*(s.y for s in sides))]
        self.lines = _Lines(configs, h, t0, n_steps)
        self.zero = np.zeros(2 * self.n)
        self.swap = np.concatenate((np.arange(self.n, 2 * self.n), np.arange(self.n)))
        self.failed = {}                                  # case -> (role, time)

    def first_waves(self):
        """The waves both sides send at t0 (nothing received yet), as ``Side.wave_out``."""
        c = self.constants
        names = ("kvt", "kvo", "bvt", "bvo", "sbt", "sbo", "gt", "go", "sg", "ib")
        return np.array(eq.sent_wave(*self.y[6:15], self.zero, self.zero, self.zero,
                                     *(c[p] for p in names), np.sin))

    def step(self, k: int, wave, line_out):
        """Step k: both sides from t_{k−1} holding what the lines delivered, the lines
        taking the waves sent at t_{k−1}; returns the new waves and deliveries."""
        t = self.t0 + (k - 1) * self.h
        s_in = tuple(line_out[:, self.swap])           # to_master feeds the master, to_slave the slave
        m, sl = self.substeps
        y, sent = self.advance(self.y, t, self.h / m, m, s_in, (0.0, 0.0, 0.0))
        if sl != m:         # the lanes are independent: the slave's from a second pass at its substeps
            y_s, sent_s = self.advance(self.y, t, self.h / sl, sl, s_in, (0.0, 0.0, 0.0))
            y = [np.where(self.is_master, a, b) for a, b in zip(y, y_s)]
            sent = [np.where(self.is_master, a, b) for a, b in zip(sent, sent_s)]
        self.y = y
        out = self.lines.advance(wave)
        self._check(k)
        return np.array(sent), out

    def _check(self, k: int):
        bad = ~np.isfinite(functools.reduce(np.add, self.y))
        if bad.any():
            for lane in np.flatnonzero(bad):
                case = int(lane) % self.n
                if case not in self.failed:
                    role = MASTER if lane < self.n else SLAVE
                    self.failed[case] = (role, self.t0 + k * self.h)

    def row(self, k: int):
        """The result columns of every case at t_k, as (columns, N)."""
        n, lines = self.n, self.lines
        t = self.t0 + k * self.h
        obs = np.array(np.broadcast_arrays(*self.observe(self.y, t, (0.0, 0.0, 0.0))))
        energy = lines.energy_in - lines.energy_out
        return np.vstack((np.full((1, n), t), obs[:, :n], obs[:, n:], (energy[:n] + energy[n:])[None],
                          (lines.delay_now[:n] * self.h)[None], (lines.delay_now[n:] * self.h)[None]))


def _group_key(physics):
    master, _, slave = physics
    return (master.substeps, slave.substeps, type(master.model), type(slave.model))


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
        One ``{"component.parameter": value}`` per case (FMU names; any real parameter of
        the sides, the channel's delay, delay_profile, jitter and seed).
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
        ``coupling``: the batched engine cannot run them yet, and refuses any but their
        defaults by name.

    Returns
    -------
    list
        Per case, in order: a :class:`Result` with the columns of ``run_python`` (its
        ``data`` a view into the batch's arrays), or the :class:`InputError` saying why
        that case failed (its state stopped being finite).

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
    for name, value in features.items():
        if name not in FEATURE_DEFAULTS:
            raise TypeError(f"run_batch() got an unexpected keyword argument {name!r}")
        if value != FEATURE_DEFAULTS[name]:
            raise InputError(f"the batched engine cannot run {name}={value!r} yet (run_python can)")
    scenario = get_scenario(scenario) if isinstance(scenario, str) else scenario
    h = check_positive("step size", step_size)
    stop = check_non_negative("stop time", scenario.stop_time if stop_time is None else stop_time)
    n = number_of_steps(stop, h)
    if n > max_steps:
        raise InputError(f"{n:.3g} steps of {h:g} s to reach {stop:g} s: more than the limit of {max_steps:.3g}")
    every = recording_stride(output_interval, h)
    cases = [dict(c or {}) for c in cases]
    rows = len(range(0, n + 1, every)) + (n % every != 0)
    if rows * len(COLUMNS) * 8 * len(cases) > MAX_MEMORY_BYTES:
        raise InputError(f"{len(cases)} cases of {rows} rows would not fit in memory: run fewer at once "
                         "or record less often (output_interval=)")
    physics = [case_physics(scenario, c, h) for c in cases]
    groups = {}
    for i, p in enumerate(physics):
        groups.setdefault(_group_key(p), []).append(i)
    outcomes = [None] * len(cases)
    for members in groups.values():
        done = _run_group([physics[i] for i in members], [cases[i] for i in members], scenario, h, n, every,
                          progress)
        for i, outcome in zip(members, done):
            outcomes[i] = outcome
    return outcomes


def _run_group(physics, cases, scenario, h, n, every, progress):
    started = _time.perf_counter()
    batch = _Batch(physics, h, 0.0, n)
    recorded = [k for k in range(0, n + 1) if k % every == 0 or k == n]
    data = np.empty((batch.n, len(recorded), len(COLUMNS)))      # case × rows × columns: a block a case
    bar = Progress(n, progress)
    wave = batch.first_waves()
    out = batch.lines.out
    data[:, 0] = batch.row(0).T
    r = 1
    with np.errstate(all="ignore"):               # a failing case's lanes go NaN, alone
        for k in range(1, n + 1):
            wave, out = batch.step(k, wave, out)
            if r < len(recorded) and recorded[r] == k:
                data[:, r] = batch.row(k).T
                r += 1
                bar.update(k)
    bar.close()
    wall = _time.perf_counter() - started
    return [_outcome(batch, i, data[i], case, p[1], scenario, h, n, every, wall)
            for i, (case, p) in enumerate(zip(cases, physics))]


def _outcome(batch, i, data, case, config, scenario, h, n, every, wall):
    if i in batch.failed:
        role, t = batch.failed[i]
        return InputError(f"the {role} side's state is no longer finite at t = {t:g} s "
                          "(unstable parameters or too long a step?)")
    system = teleop_system(scenario, channel=config)
    meta = {"scenario": scenario.name, **run_record(system, engine=ENGINE, algorithm="jacobi", h=h),
            "start_values": dict(case), "batch_size": batch.n, "step": h, "steps": n, "start_time": 0.0,
            "stop_time": n * h, "output_interval": every * h, "rows": len(data),
            "wall_time": wall / batch.n, "batch_wall_time": wall}
    return Result(COLUMNS, data, meta)

