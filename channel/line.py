"""Wave delay line and the two-way channel (docs/model.md §6; paper eq. 4).

Waves are sampled once per communication step h and held over the step, so a line moves
samples: the sample a side sends at t_i is the one the other side holds from t_j on, with
j − i = d_j whole steps, d_j = max(1, round(T(t_j)/h)), halves rounding up. The one step
of the minimum is the exchange latency of a fixed-step co-simulation (a component's output
at t_k reaches another component's input at t_{k+1} in a Jacobi exchange); counting it in
the delay keeps the end-to-end delay the configured one, not one step more.

Passivity with a varying delay. In continuous time a line with s⁻(t) = s⁺(t − T(t))
delivers ∫½|s⁺(τ)|² dτ / (1 − Ṫ): it stays passive without help only while Ṫ ≤ 0, and for
0 < Ṫ < 1 it needs an attenuation √(1 − Ṫ) (Lozano, Chopra and Spong; Niemeyer and
Slotine); at Ṫ ≥ 1 the output would run backwards in time. Sampled, a growing delay shows
as the same sample delivered twice, a shrinking one as samples skipped, and Ṫ ≥ 1 as an
older sample than one already delivered. This line therefore
  1. never goes back: it delivers the newest sample that is due, holding the last one
     delivered when the delay grows faster than time (Ṫ ≥ 1);
  2. scales each delivery by √r̂ while r̂ < 1, r̂ a running mean of how many samples the
     output advanced per step (the discrete 1 − Ṫ, above 1 while the delay shrinks, when
     nothing is scaled): a delay growing at Ṫ = ½ delivers every sample twice at √½ of its
     amplitude rather than once whole and once as nothing;
  3. keeps an energy credit, the hard guarantee: the energy h·½|s|² of every sample the
     output has passed is credited once, each delivery is debited, and a delivery worth
     more than the credit is scaled down to it. What skipped samples carried (a shrinking
     delay) can pay for later repeats.
So the energy in transit, E = Σ h·½|s_in|² − Σ h·½|s_out|², is never negative, whatever the
delay does; with a constant delay the line is an exact shift and the credit stays zero.

A sample may carry a payload (issue 12: the sender's node pose, port-force integral and send
time, for the drift compensation); it travels with its sample, is delivered with it and has
no energy. A line made with ``passive=False`` delivers its samples as they are (no √r̂, no
credit): for the velocity and force samples of power coupling, which carry no wave energy.

The rules of a step (:func:`sample_energy`, :func:`due_index`, :func:`next_rate`,
:func:`delivery`) are functions of scalars whose branches are a ``where`` passed in, so
that they serve one line on floats (:class:`DelayLine`) and many lines at once on arrays
(the batched engine, ``sysdesc.run.batch``) with the same operations.
"""

from __future__ import annotations

import math
from collections import deque

from .delay import DEFAULT_DELAY, ConstantDelay, JitterDelay

ZERO = (0.0, 0.0, 0.0)
RATE_WEIGHT = 0.1   # of the newest step in r̂: a memory of about ten steps
# Durations are given in seconds and counted in steps: a ratio within this of a half (or a
# whole) is taken as exact, so that 0.0105/0.001 rounds as the 10.5 it is meant to be.
STEP_TOLERANCE = 1e-9


# steps beyond any run: a longer duration (1e308 s) counts as this many, not as an overflow
MAX_COUNT = 2 ** 62


# samples one line may hold on their way: a delay (or a playout wait) as long as a run of
# more steps than this would hold one per step, about 300 B each (1.2 GiB here)
MAX_HELD = 2 ** 22


class TooMuchInTransit(ValueError):
    """A line would hold more than MAX_HELD samples on their way."""


def too_much_in_transit(h: float) -> TooMuchInTransit:
    """The error of a line past MAX_HELD samples on their way, sent every h [s] or less often."""
    return TooMuchInTransit(f"the channel would hold more than {MAX_HELD} samples on their way on one line "
                            f"(a delay of {MAX_HELD * h:g} s or more at a step of {h:g} s, with the run "
                            "longer still): shorten the delay or the playout wait, or run less long")


def nearest_steps(duration, h: float, floor=math.floor, minimum=min):
    """The nearest whole number of steps of h [s] in a duration [s], halves up: floor(d/h + ½),
    within STEP_TOLERANCE of a half taken as one, and at most MAX_COUNT. ``floor`` and
    ``minimum`` are numpy's for an array of durations."""
    return floor(minimum(duration, MAX_COUNT * h) / h + 0.5 + STEP_TOLERANCE)


def whole_steps(duration: float, h: float) -> int:
    """A duration [s] in whole steps of h [s]: the nearest, halves up."""
    return int(nearest_steps(duration, h))


def delay_steps(delay: float, h: float) -> int:
    """Whole communication steps for a delay [s]: the nearest, halves up, at least one."""
    return max(1, whole_steps(delay, h))


def select(condition, a, b):
    """``a`` where ``condition`` holds, ``b`` elsewhere: ``numpy.where`` for one float."""
    return a if condition else b


def sample_energy(s0, s1, s2, h):
    """h·½|s|² [J]: the energy of a wave sample s [√W] held over a step h [s]."""
    return 0.5 * h * (s0 * s0 + s1 * s1 + s2 * s2)


def due_index(j, d, last, where):
    """The index of the newest sample due at the far end at step j with a delay of d whole
    steps, never older than ``last``, the one on the output (the line never goes back)."""
    due = j - d
    return where(due <= last, last, due)


def next_rate(rate: float, advance) -> float:
    """The running mean r̂ after one more observation.

    Parameters
    ----------
    rate : float
        r̂ so far [samples per step].
    advance : float
        Samples the output advanced over the newest step (or send period, normalised).

    Returns
    -------
    float
        r̂ with the newest observation weighted by RATE_WEIGHT; exact for a constant delay,
        where a mean of ones stays one.
    """
    return rate + RATE_WEIGHT * (advance - rate)


def delivery(s0, s1, s2, rate, credit, h, where, sqrt):
    """The sample (s0, s1, s2) [√W] scaled by √r̂ when r̂ < 1 and paid from the energy
    credit [J]; returns the three components delivered and the credit left (see
    :func:`paid_delivery`). ``where`` and ``sqrt`` as numpy's, or their float forms."""
    # √max(r̂, 0) as Python's max has it below 1, and exactly 1 from 1 on (√1 is 1)
    g = sqrt(where(rate < 1.0, where(0.0 > rate, 0.0, rate), 1.0))
    s0, s1, s2 = g * s0, g * s1, g * s2
    en = sample_energy(s0, s1, s2, h)
    paid = en <= credit
    # scaled down to the credit when worth more: en > credit ≥ 0 there, and en + paid is en
    # (+ 0); where it is paid the quotient is not used, and en + 1 keeps it from 0/0
    g = where(paid, 1.0, sqrt(credit / (en + paid)))
    return g * s0, g * s1, g * s2, where(paid, credit - en, 0.0)


def paid_delivery(sample, rate: float, credit: float, h: float):
    """Scale a sample for delivery by √r̂ when r̂ < 1, then pay it from the energy credit.

    Parameters
    ----------
    sample : tuple of 3 float
        The sample the output would hold over the step [√W].
    rate : float
        r̂, samples the output advanced per step (the discrete 1 − Ṫ).
    credit : float
        Energy passed by the output and not yet delivered [J].
    h : float
        Communication step [s].

    Returns
    -------
    delivered : tuple of 3 float
        The sample, attenuated and, if worth more than the credit, scaled down to it.
    credit : float
        The credit left after paying h·½|delivered|² [J], never negative.
    """
    s0, s1, s2, credit = delivery(sample[0], sample[1], sample[2], rate, credit, h, select, math.sqrt)
    return (s0, s1, s2), credit


def take_in(line, sample) -> tuple[tuple[float, float, float], float]:
    """Book a step of a line: the sample sent in (as floats) and its energy h·½|s|² [J] on
    ``energy_in``, the sample held on the output over the step on ``energy_out``; returns
    the sample and its energy."""
    h = line.h
    s = (float(sample[0]), float(sample[1]), float(sample[2]))
    e = sample_energy(s[0], s[1], s[2], h)
    o = line.out
    line.energy_in += e
    line.energy_out += sample_energy(o[0], o[1], o[2], h)
    return s, e


def deliver(line, j: int):
    """Hand the line's current sample out at step j: as it is on a line that is not passive
    (power coupling), else scaled by √r̂ and paid from the credit (:func:`paid_delivery`).
    Sets ``line.out`` and ``line.delay_now``; returns the sample delivered."""
    if line.passive:
        smp, line.credit = paid_delivery(line._current, line.rate, line.credit, line.h)
    else:
        smp = line._current
    line.out = smp
    line.delay_now = j - line.last_index
    return smp


def restore_delivery(line, state: dict) -> None:
    """Set what both kinds of line keep about their output from a ``get_state()`` dict: the
    sample on it and its index, the credit, the energies, the delay and r̂."""
    line.last_index = int(state["last_index"])
    line._current = tuple(float(v) for v in state["current"])
    line.out = tuple(float(v) for v in state["out"])
    line.credit = float(state["credit"])
    line.energy_in = float(state["energy_in"])
    line.energy_out = float(state["energy_out"])
    line.delay_now = int(state["delay_now"])
    line.rate = float(state["rate"])


class DelayLine:
    """One direction of the channel: samples in at t_k, delayed samples out at t_{k+1}.

    Parameters
    ----------
    delay_model : callable, optional
        T(t) [s] of the sample received at time t (:mod:`channel.delay`), read once per
        step at t_{k+1} = t0 + (k+1)·h. Default ``ConstantDelay()``, 0.2 s.
    h : float
        Communication step [s], finite and > 0 (ValueError otherwise). Default 1e-3.
    t0 : float
        Time of step 0 [s]. Default 0.
    passive : bool
        Scale deliveries by √r̂ and pay them from the energy credit (waves); False delivers
        samples as they are (power coupling). Default True.
    """

    def __init__(self, delay_model=None, h: float = 1e-3, t0: float = 0.0, *, passive: bool = True):
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError(f"communication step must be positive and finite, not {h}")
        self.delay_model = delay_model if delay_model is not None else ConstantDelay()
        self.h = float(h)
        self.t0 = float(t0)
        self.steps = 0                 # samples pushed so far; the next one has this index
        self.buffer = deque()          # (index, sample, energy) not yet passed by the output
        self.last_index = -1           # index of the sample on the output (−1: none yet)
        self.out = ZERO                # what the receiving side holds over the current step
        self._current = ZERO           # the sample at last_index, before any attenuation
        self.credit = 0.0              # energy passed by the output and not yet delivered [J]
        self.energy_in = 0.0           # Σ h·½|s_in|² [J]
        self.energy_out = 0.0          # Σ h·½|s_out|² [J]
        self.delay_now = 0             # end-to-end delay of the output sample [steps]
        self.rate = 1.0                # running mean of samples passed per step, r̂
        self.passive = bool(passive)   # attenuate and pay deliveries (waves), or not
        self.payload_out = None        # the payload of the sample on the output
        self._payloads = {}            # index → payload, of the samples that carry one
        self._fixed = (None, 0)        # a constant delay [s] and its whole steps

    @property
    def energy(self) -> float:
        """Energy in transit, ∫ (power in − power out) dt [J]; never negative."""
        return self.energy_in - self.energy_out

    def advance(self, sample, payload=None) -> tuple[float, float, float]:
        """Take the sample sent at t_k (and its payload, any tuple of floats, or None),
        account for the step t_k → t_{k+1}, and return the sample due at the far end at
        t_{k+1}; its payload is then :attr:`payload_out`."""
        h = self.h
        s, e = take_in(self, sample)
        k = self.steps
        buf = self.buffer
        buf.append((k, s, e))
        self.steps = j = k + 1
        model = self.delay_model
        if payload is None and type(model) is ConstantDelay and not self._payloads:
            if model.delay != self._fixed[0]:
                self._fixed = (model.delay, delay_steps(model.delay, h))
            d = self._fixed[1]
            if (self.last_index == k - d and self.rate == 1.0 and self.credit == 0.0 and self.passive
                    and buf[0][2] < math.inf):
                # caught up on a constant delay, r̂ 1 and no credit: the rules below pass the
                # one sample due, credit its energy and debit the same energy for handing it
                # out whole (√1 and a paid delivery scale by 1.0), leaving r̂ 1 and the credit
                # 0. That is this shift, bit for bit (a sample of infinite or NaN energy
                # takes the rules, which then keep no credit).
                idx, smp, _ = buf.popleft()
                self._current = self.out = smp
                self.last_index = idx
                self.delay_now = d
                return smp
        elif payload is not None:
            self._payloads[k] = tuple(payload)
        if len(buf) > MAX_HELD:
            raise too_much_in_transit(h)
        d = delay_steps(model(self.t0 + j * h), h)
        due = due_index(j, d, self.last_index, select)
        if self.last_index >= 0:
            self.rate = next_rate(self.rate, due - self.last_index)
        while buf and buf[0][0] <= due:
            idx, smp, en = buf.popleft()
            self.credit += en
            self._current = smp
            self.last_index = idx
            if self._payloads:
                self.payload_out = self._payloads.pop(idx, self.payload_out)
        if self.last_index < 0:
            self.out = ZERO
            self.delay_now = d
            return ZERO
        return deliver(self, j)

    def get_state(self) -> dict:
        """The line's state, JSON-ready (with a JitterDelay's generator); :meth:`set_state`
        restores it bit for bit."""
        state = {"steps": self.steps, "buffer": [[i, *s, e] for i, s, e in self.buffer],
                 "last_index": self.last_index, "current": list(self._current),
                 "out": list(self.out), "credit": self.credit, "energy_in": self.energy_in,
                 "energy_out": self.energy_out, "delay_now": self.delay_now, "rate": self.rate}
        if self._payloads or self.payload_out is not None:
            state["payloads"] = [[i, *p] for i, p in self._payloads.items()]
            state["payload_out"] = list(self.payload_out) if self.payload_out is not None else None
        if isinstance(self.delay_model, JitterDelay):
            state["rng"] = self.delay_model.get_state()
        return state

    def set_state(self, state: dict) -> None:
        """Restore a :meth:`get_state` dict into a line of the same delay model and step."""
        self.steps = int(state["steps"])
        self.buffer = deque((int(r[0]), (float(r[1]), float(r[2]), float(r[3])), float(r[4]))
                            for r in state["buffer"])
        restore_delivery(self, state)
        self._payloads = {int(r[0]): tuple(float(v) for v in r[1:]) for r in state.get("payloads", [])}
        out = state.get("payload_out")
        self.payload_out = tuple(float(v) for v in out) if out is not None else None
        if "rng" in state:
            self.delay_model.set_state(state["rng"])


class WaveChannel:
    """The two-way channel: master → slave and slave → master delay lines.

    Stepped like a co-simulation component: :meth:`step` takes the waves both sides sent at
    t_k and returns the waves they receive at t_{k+1}.
    """

    def __init__(self, to_slave: DelayLine, to_master: DelayLine):
        self.to_slave = to_slave
        self.to_master = to_master

    @classmethod
    def constant(cls, delay: float = DEFAULT_DELAY, h: float = 1e-3, t0: float = 0.0) -> "WaveChannel":
        """T₁ = T₂ = delay [s]."""
        return cls(DelayLine(ConstantDelay(delay), h, t0), DelayLine(ConstantDelay(delay), h, t0))

    @property
    def outputs(self):
        """(wave to the slave, wave to the master) held over the current step."""
        return self.to_slave.out, self.to_master.out

    @property
    def energy(self) -> float:
        """Energy in transit in both directions [J] (docs/model.md §6)."""
        return self.to_slave.energy + self.to_master.energy

    def step(self, s_master, s_slave, payload_master=None, payload_slave=None):
        """The samples due at t_{k+1} from those sent at t_k (and their payloads)."""
        if payload_master is None and payload_slave is None:
            return self.to_slave.advance(s_master), self.to_master.advance(s_slave)
        return self.to_slave.advance(s_master, payload_master), self.to_master.advance(s_slave, payload_slave)

    def get_state(self) -> dict:
        """Both lines' states, JSON-ready, under ``to_slave`` and ``to_master``."""
        return {"to_slave": self.to_slave.get_state(), "to_master": self.to_master.get_state()}

    def set_state(self, state: dict) -> None:
        """Restore both lines from a :meth:`get_state` dict."""
        self.to_slave.set_state(state["to_slave"])
        self.to_master.set_state(state["to_master"])
