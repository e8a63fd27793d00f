"""A packet network as one direction of the wave channel (issue 12).

The sender puts the wave sample of every ``send_period``-th communication step in a packet;
each packet gets its own delay and may be lost or, if the link is in-order, wait for the one
before it; the receiver turns the packets that arrived into the sample held over each step.
:class:`NetworkLine` is a drop-in for :class:`~channel.line.DelayLine` inside
:class:`~channel.line.WaveChannel`.

Timing, as in ``DelayLine``: a packet sent at step i with delay T arrives at step
i + max(1, round(T/h)) (halves up), the one-step minimum being the co-simulation's exchange
latency, and a sample due at step j is held from t_j. With one packet per step, a constant
delay, no loss and the newest-due receiver the line is ``DelayLine`` bit for bit.

Receivers. ``newest``: the newest packet that has arrived, never going back to an older one
(``DelayLine``'s rule); an older packet arriving after, or together with, a newer one is late.
``playout``: a de-jitter buffer; the packet sent at step i plays at step i + D,
D = max(1, round(T_buf/h)), if it has arrived by then, else it is late and dropped.

Missing samples (a packet lost or late, or the steps between packets) are held or zero.
Zero is passive by itself: each packet's sample is delivered once, whole (its own energy
was credited). A hold repeats a sample and is paid from the credit, as below.

Energy. Each packet carries the energy h·½|s|² of the samples that entered the line since
the previous packet and the running total sent before it, as the time-domain passivity
schemes transmit the energy put in (Ryu, Artigas and Preusche, Mechatronics 20, 2010). The
receiver credits, once, the total up to the newest packet it has passed (newest-due: arrived;
playout: played, or arrived late): so the energy of lost packets, and of samples never
sent, is credited when a later packet arrives, never before. Every delivery, a hold
included, is attenuated by √r̂ and paid from that credit by
:func:`~channel.line.paid_delivery`, ``DelayLine``'s own rule; with hold, r̂ is updated
once per send period with the samples the output advanced divided by the period, so a
steady stream of packets keeps r̂ = 1 whatever the period. With send_period > 1 a sample
held over its period is paid by the energy of the samples of that period: equal for a
signal that changes little over a period, scaled down to it otherwise. So the
energy in transit, Σ h·½|s_in|² − Σ h·½|s_out|², is never negative under any setting.

Issue 12, parts 3-5. ``average=True`` makes a packet carry the mean of the samples taken
since the previous packet instead of the newest one: with samples that are step averages of
the wave a side produced, the packet's sample is the average over its send period, and by
Jensen's inequality P·h·½|mean|² ≤ the energy it carries, so holding it for its period
needs no scaling. A packet may carry a payload (``advance(sample, payload)``, the drift
compensation's pose and time stamp), delivered with its sample, without energy.
``passive=False`` delivers samples unscaled (power coupling's velocities and forces).
"""

from __future__ import annotations

import heapq
import math
import numbers
from dataclasses import dataclass, field, fields

from .delay import (DEFAULT_DELAY, ConstantDelay, JitterDelay, ProfileDelay, check_delay_back, checked_seed,
                    direction_delay, finite, shown, unsigned_zero)
from .line import (MAX_HELD, ZERO, WaveChannel, delay_steps, deliver, next_rate, restore_delivery, select, take_in,
                   too_much_in_transit)
from .packets import (AR1Jitter, BernoulliLoss, ExponentialJitter, GilbertElliottLoss,
                      read_delay_trace)

RECEIVERS = ("newest", "playout")
MISSING = ("hold", "zero")
JITTERS = ("none", "gaussian", "exponential", "ar1")
LOSSES = ("none", "bernoulli", "gilbert_elliott")
# the Channel FMU's names of the settings it names otherwise (fmus/parameters.py exposes them)
PARAMETER_NAMES = {"profile": "delay_profile", "jitter": "jitter_model", "loss": "loss_model"}
# settings that some values of one choice alone read: (the choice, those values, the values under
# which one off its default is refused). A loss or jitter setting with none of them would lose or
# jitter nothing; one that qualifies its model (a correlation time, a playout wait) may stand
# beside another, as a sweep across the models sets it once for all of them
READ_BY = {"jitter_std": ("jitter", ("gaussian", "ar1"), ("none",)),
           "jitter_mean": ("jitter", ("exponential",), ("none",)),
           "loss_probability": ("loss", ("bernoulli",), ("none", "gilbert_elliott")),
           **dict.fromkeys(("p_good_bad", "p_bad_good", "loss_good", "loss_bad"),
                           ("loss", ("gilbert_elliott",), ("none", "bernoulli")))}
COUNTS = ("sent", "lost", "late", "delivered", "held", "zeroed")
MAX_JITTER = 1e300   # [s]


def _whole(name, value, low):
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name} = {shown(value)} is outside its range: a whole number ≥ {low}")
    return value


def _non_negative(name, value, unit="s"):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (finite(value) and value >= 0.0):
        raise ValueError(f"{name} = {shown(value)} is outside its range: finite and ≥ 0 [{unit}]")
    return float(value)


def _probability(name, value):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (0.0 <= value <= 1.0):
        raise ValueError(f"{name} = {shown(value)} is outside its range [0, 1]")
    return float(value)


def _choice(name, value, choices):
    if value not in choices:
        raise ValueError(f"{name} = {shown(value)} is not one of {', '.join(choices)}")
    return value


def credit_packet(credit, seen, before, e, where):
    """The credit [J] and the running total seen [J] after crediting a packet that carried e
    [J] and followed ``before`` [J] sent in all: what the packets between the one credited
    last and this one carried (lost, or late) passed unseen, and is credited with it.
    ``where`` is numpy's, or :func:`~channel.line.select` for floats."""
    credit = where(before != seen, credit + (before - seen), credit)
    return credit + e, before + e


def arrival_step(k, d, last_arrival, in_order, where):
    """The step a packet sent at step k with a delay of d whole steps arrives at: k + d, and on
    an in-order link not before the packet sent before it (``last_arrival``)."""
    arrival = k + d
    return where(in_order & (arrival < last_arrival), last_arrival, arrival)


class NetworkLine:
    """One direction of the channel as a packet network: samples in at t_k, the sample the
    receiver holds out at t_{k+1}. Same interface as :class:`~channel.line.DelayLine`.

    Parameters
    ----------
    delay_model : callable, optional
        Packet delay [s] from the send time [s], called once per packet in sending order;
        None or NaN from it means the packet is lost (a trace). Default ``ConstantDelay()``, 0.2 s.
    h : float
        Communication step [s], default 1e-3.
    t0 : float
        Time of step 0 [s], default 0.
    send_period : int
        Steps between packets, ≥ 1, default 1 (a packet every step).
    in_order : bool
        FIFO link: a packet never arrives before the one sent before it. Default False.
    loss : loss model, optional
        An object with ``lost() -> bool`` (``BernoulliLoss``, ``GilbertElliottLoss``); None:
        no loss.
    receiver : {"newest", "playout"}
        The newest packet arrived (``DelayLine``'s rule), or a playout buffer. Default newest.
    playout_delay : float
        T_buf [s] of the playout buffer, ≥ 0 (at least one step is used). Default 0.2.
    missing : {"hold", "zero"}
        What a step without a fresh sample delivers: the last one, paid from the energy
        credit, or zero. Default hold.
    record : bool
        Keep ``packets``, a list of (send step, delay [s] or None, arrival step or None when
        lost) for analysis; not part of the state. Default False.
    average : bool
        A packet carries the mean of the samples taken since the previous packet, not the
        newest one (see the module's docstring). Default False.
    passive : bool
        Scale deliveries by √r̂ and pay them from the energy credit (waves); False delivers
        samples as they are (power coupling). Default True.

    Attributes
    ----------
    sent, lost, late, delivered : int
        Packets sent, lost, arrived too late to be played, and played.
        ``sent = delivered + lost + late + pending`` at every step.
    held, zeroed : int
        Steps on which the output held an older sample, or zero, for want of a fresh one.
    """

    def __init__(self, delay_model=None, h: float = 1e-3, t0: float = 0.0, *, send_period: int = 1,
                 in_order: bool = False, loss=None, receiver: str = "newest", playout_delay: float = DEFAULT_DELAY,
                 missing: str = "hold", record: bool = False, average: bool = False, passive: bool = True):
        if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0.0):
            raise ValueError(f"communication step h = {h!r} is outside its range: finite and > 0 [s]")
        self.delay_model = delay_model if delay_model is not None else ConstantDelay()
        self.h = float(h)
        self.t0 = float(t0)
        self.send_period = _whole("send_period", send_period, 1)
        if not isinstance(in_order, bool):
            raise ValueError(f"in_order = {in_order!r} is not one of True, False")
        self.in_order = in_order
        self.loss = loss
        self.receiver = _choice("receiver", receiver, RECEIVERS)
        self.playout_delay = _non_negative("playout_delay", playout_delay)
        self.playout_steps = delay_steps(self.playout_delay, self.h)
        self.missing = _choice("missing", missing, MISSING)
        self.packets = [] if record else None
        self.steps = 0                 # samples taken so far; the next one has this index
        self.in_flight = []            # heap of (arrival step, send step, sample, energy, sent before)
        self.buffer = {}               # playout: send step → (sample, energy, sent before), on time
        self.last_arrival = -1         # arrival step of the last packet not lost (in-order link)
        self.unsent = 0.0              # energy of the samples taken since the last packet [J]
        self.energy_sent = 0.0         # running total of the energy the packets carried [J]
        self.energy_seen = 0.0         # that total up to the newest packet credited [J]
        self.credited_index = -1       # send step of the newest packet credited
        self.last_index = -1           # send step of the sample on the output (−1: none yet)
        self.tick_index = -1           # last_index at the last rate update
        self._current = ZERO           # the sample at last_index, before any attenuation
        self.out = ZERO                # what the receiving side holds over the current step
        self.credit = 0.0              # energy passed by the output and not yet delivered [J]
        self.energy_in = 0.0           # Σ h·½|s_in|² [J]
        self.energy_out = 0.0          # Σ h·½|s_out|² [J]
        self.delay_now = self.playout_steps if self.receiver == "playout" else 0
        self.newest_delay = 0          # delay of the newest packet on its way [steps]
        self.rate = 1.0                # running mean of samples passed per step, r̂
        for name in COUNTS:
            setattr(self, name, 0)
        self.average = bool(average)   # a packet carries the mean of its period's samples
        self.passive = bool(passive)   # attenuate and pay deliveries (waves), or not
        self._sum, self._count = ZERO, 0
        self._payloads = {}            # send step → payload, of packets on their way
        self.payload_out = None        # the payload of the sample on the output

    @property
    def energy(self) -> float:
        """Energy in transit, ∫ (power in − power out) dt [J]; never negative."""
        return self.energy_in - self.energy_out

    @property
    def pending(self) -> int:
        """Packets neither lost, late nor played yet: in flight or in the playout buffer."""
        return len(self.in_flight) + len(self.buffer)

    def _send(self, k: int, s, e: float, payload=None) -> None:
        delay = self.delay_model(self.t0 + k * self.h)
        lost = self.loss.lost() if self.loss is not None else False
        before = self.energy_sent
        self.energy_sent = before + e
        self.sent += 1
        if delay is None or delay != delay or lost:     # None or NaN: lost on the way
            self.lost += 1
            if self.packets is not None:
                self.packets.append((k, delay, None))
            return
        d = delay_steps(delay, self.h)
        arrival = self.last_arrival = arrival_step(k, d, self.last_arrival, self.in_order, select)
        self.newest_delay = d
        heapq.heappush(self.in_flight, (arrival, k, s, e, before))
        if len(self.in_flight) + len(self.buffer) > MAX_HELD:
            raise too_much_in_transit(self.h)
        if payload is not None:
            self._payloads[k] = tuple(payload)
        if self.packets is not None:
            self.packets.append((k, delay, arrival))

    def _credit(self, index: int, e: float, before: float) -> None:
        """Credit the energy sent up to packet ``index``, once; older packets add nothing."""
        if index <= self.credited_index:
            return
        self.credit, self.energy_seen = credit_packet(self.credit, self.energy_seen, before, e, select)
        self.credited_index = index

    def _receive_newest(self, j: int):
        """(index, sample) of the newest packet arrived by step j, if it is newer than the
        one on the output; older arrivals are late."""
        fresh = None
        flight = self.in_flight
        while flight and flight[0][0] <= j:
            _, idx, smp, en, before = heapq.heappop(flight)
            if idx > self.credited_index:
                self._credit(idx, en, before)
                if fresh is not None:
                    self.late += 1             # overtaken on arrival by a newer one
                fresh = (idx, smp)
            else:
                self.late += 1                 # a newer one is already out
        return fresh

    def _receive_playout(self, j: int):
        """(index, sample) of the packet whose play time is step j, if it came in time;
        arrivals after their play time are late."""
        D = self.playout_steps
        flight = self.in_flight
        while flight and flight[0][0] <= j:
            arrival, idx, smp, en, before = heapq.heappop(flight)
            if arrival > idx + D:
                self.late += 1
                self._credit(idx, en, before)
            else:
                self.buffer[idx] = (smp, en, before)
        slot = self.buffer.pop(j - D, None)
        if slot is None:
            return None
        smp, en, before = slot
        self._credit(j - D, en, before)
        return (j - D, smp)

    def advance(self, sample, payload=None) -> tuple[float, float, float]:
        """Take the sample sent at t_k (and its payload, a tuple of floats, or None), account
        for the step t_k → t_{k+1}, and return the sample due at the far end at t_{k+1}; its
        payload is then :attr:`payload_out`."""
        s, e = take_in(self, sample)
        k = self.steps
        self.unsent += e
        if self.average:
            m = self._sum
            self._sum, self._count = (m[0] + s[0], m[1] + s[1], m[2] + s[2]), self._count + 1
        if k % self.send_period == 0:
            e_packet, self.unsent = self.unsent, 0.0
            if self.average:
                m, c = self._sum, self._count
                s = (m[0] / c, m[1] / c, m[2] / c)
                self._sum, self._count = ZERO, 0
            self._send(k, s, e_packet, payload)
        self.steps = j = k + 1
        fresh = self._receive_newest(j) if self.receiver == "newest" else self._receive_playout(j)
        if fresh is not None:
            self.delivered += 1
            self.last_index, self._current = fresh
            if self._payloads:
                self._take_payload(self.last_index)
        # r̂ spreads repeats; with zeros for missing samples nothing is repeated, no update
        if j % self.send_period == 0 and self.missing == "hold":
            if self.tick_index >= 0:
                advance = self.last_index - self.tick_index
                self.rate = next_rate(self.rate, advance if self.send_period == 1 else advance / self.send_period)
            self.tick_index = self.last_index
        if self.last_index < 0:
            self.out = ZERO
            if self.receiver == "newest":
                self.delay_now = self.newest_delay
            return ZERO
        if fresh is None:
            if self.missing == "zero":
                self.zeroed += 1
                self.out = ZERO
                self.delay_now = j - self.last_index
                return ZERO
            self.held += 1
        return deliver(self, j)

    def _take_payload(self, index: int) -> None:
        """The payload of packet ``index`` onto the output; older ones are late or lost."""
        pay = self._payloads
        while pay:
            first = next(iter(pay))
            if first > index:
                break
            p = pay.pop(first)
            if first == index:
                self.payload_out = p

    def get_state(self) -> dict:
        """The line's state, JSON-ready; :meth:`set_state` restores it bit for bit."""
        state = {"steps": self.steps,
                 "in_flight": [[a, i, *s, e, b] for a, i, s, e, b in self.in_flight],
                 "buffer": [[i, *s, e, b] for i, (s, e, b) in self.buffer.items()],
                 "last_arrival": self.last_arrival, "unsent": self.unsent,
                 "energy_sent": self.energy_sent, "energy_seen": self.energy_seen,
                 "credited_index": self.credited_index, "last_index": self.last_index,
                 "tick_index": self.tick_index, "current": list(self._current), "out": list(self.out),
                 "credit": self.credit, "energy_in": self.energy_in, "energy_out": self.energy_out,
                 "delay_now": self.delay_now, "newest_delay": self.newest_delay, "rate": self.rate,
                 "counts": {name: getattr(self, name) for name in COUNTS}}
        if self.average:
            state["average"] = [*self._sum, self._count]
        if self._payloads or self.payload_out is not None:
            state["payloads"] = [[i, *p] for i, p in self._payloads.items()]
            state["payload_out"] = list(self.payload_out) if self.payload_out is not None else None
        if hasattr(self.delay_model, "get_state"):
            state["delay_model"] = self.delay_model.get_state()
        if self.loss is not None and hasattr(self.loss, "get_state"):
            state["loss"] = self.loss.get_state()
        return state

    def set_state(self, state: dict) -> None:
        """Restore a :meth:`get_state` dict into a line made with the same settings (its delay
        and loss models take their generators' states back); ``packets`` is left as it is."""
        self.steps = int(state["steps"])
        # the stored list keeps the heap's order, so it is a heap again
        self.in_flight = [(int(r[0]), int(r[1]), (float(r[2]), float(r[3]), float(r[4])), float(r[5]), float(r[6]))
                          for r in state["in_flight"]]
        self.buffer = {int(r[0]): ((float(r[1]), float(r[2]), float(r[3])), float(r[4]), float(r[5]))
                       for r in state["buffer"]}
        self.last_arrival = int(state["last_arrival"])
        self.unsent = float(state["unsent"])
        self.energy_sent = float(state["energy_sent"])
        self.energy_seen = float(state["energy_seen"])
        self.credited_index = int(state["credited_index"])
        restore_delivery(self, state)
        self.tick_index = int(state["tick_index"])
        self.newest_delay = int(state["newest_delay"])
        for name in COUNTS:
            setattr(self, name, int(state["counts"][name]))
        if "average" in state:
            *m, c = state["average"]
            self._sum, self._count = tuple(float(v) for v in m), int(c)
        self._payloads = {int(r[0]): tuple(float(v) for v in r[1:]) for r in state.get("payloads", [])}
        out = state.get("payload_out")
        self.payload_out = tuple(float(v) for v in out) if out is not None else None
        if "delay_model" in state:
            self.delay_model.set_state(state["delay_model"])
        if "loss" in state:
            self.loss.set_state(state["loss"])


def _setting(default, unit: str, description: str, min=None, max=None, *, choices=()):
    """A NetworkConfig field with the metadata a tool needs to expose it as a parameter
    (unit, description, closed range [min, max], the values of a choice); the checks of
    ``NetworkConfig.__post_init__`` are the physics' own."""
    return field(default=default, metadata={"unit": unit, "description": description, "min": min, "max": max,
                                            "open_min": False, "choices": tuple(choices)})


@dataclass
class NetworkConfig:
    """Every setting of the packet network, for both directions of the channel.

    Parameters
    ----------
    send_period : int
        Communication steps between packets, ≥ 1. Default 1.
    delay : float
        Constant base delay [s], ≥ 0. Default 0.2.
    profile : sequence of (time [s], delay [s]) rows, optional
        Base delay over send time, linear between rows (``ProfileDelay``); replaces ``delay``.
    jitter : {"none", "gaussian", "exponential", "ar1"}
        Added to the base per packet: independent N(0, jitter_std²) clipped at zero delay;
        independent Exp(jitter_mean) (a shifted exponential); or an AR(1) of stationary std
        ``jitter_std`` and correlation time ``correlation_time``. Default none.
    jitter_std : float
        [s], ≥ 0, for gaussian and ar1. Default 0.01.
    jitter_mean : float
        [s], ≥ 0, for exponential. Default 0.01.
    correlation_time : float
        τ_c [s], ≥ 0, for ar1 (a = exp(−send_period·h/τ_c); 0: independent). Default 0.1.
    trace : str, optional
        CSV of (send_time, delay) per packet, empty or NaN delay = lost (``read_delay_trace``);
        replaces delay, profile and jitter; both directions replay it.
    in_order : bool
        FIFO link, no packet overtakes an earlier one. Default False.
    loss : {"none", "bernoulli", "gilbert_elliott"}
        Default none.
    loss_probability : float
        Bernoulli p, in [0, 1]. Default 0.
    p_good_bad, p_bad_good, loss_good, loss_bad : float
        Gilbert–Elliott transition and per-state loss probabilities, in [0, 1]. Defaults
        0, 1, 0, 1.
    receiver : {"newest", "playout"}
        Default newest.
    playout_delay : float
        T_buf [s], ≥ 0, for playout. Default 0.2.
    missing : {"hold", "zero"}
        Default hold.
    seed : int
        The random streams: direction d draws its delay from (seed, d, 0) and its loss from
        (seed, d, 1), so the two directions and the two processes are independent. Default 0.
    delay_back : float, optional
        The constant base delay from slave to master [s], when it is not ``delay`` (refused
        with a profile or a trace). Default None: ``delay`` both ways.

    The defaults make the channel of today: DelayLine with a constant 0.2 s.
    """

    # the metadata describes each setting to the Channel FMU (fmus/parameters.py): unit,
    # description, range, and for a choice its values, coded 0, 1, … in this order
    send_period: int = _setting(1, "", "communication steps between packets", 1)
    delay: float = _setting(DEFAULT_DELAY, "s", "constant base delay", 0.0)
    profile: tuple | None = _setting(None, "s", "base delay over send time, (time, delay) rows")
    jitter: str = _setting("none", "", "packet delay jitter added to the base", choices=JITTERS)
    # at most 1e300 s: the ar1 recursion's sums of such draws stay within a double
    jitter_std: float = _setting(0.01, "s", "standard deviation of the gaussian and ar1 jitter", 0.0, MAX_JITTER)
    jitter_mean: float = _setting(0.01, "s", "mean of the exponential jitter", 0.0, MAX_JITTER)
    correlation_time: float = _setting(0.1, "s", "correlation time of the ar1 jitter (0: independent)", 0.0)
    trace: str | None = _setting(None, "s", "per-packet (send time, delay) rows, empty delay = lost")
    in_order: bool = _setting(False, "", "FIFO link: no packet overtakes an earlier one", 0, 1)
    loss: str = _setting("none", "", "packet loss model", choices=LOSSES)
    loss_probability: float = _setting(0.0, "", "Bernoulli loss probability", 0.0, 1.0)
    p_good_bad: float = _setting(0.0, "", "Gilbert-Elliott probability of going from good to bad", 0.0, 1.0)
    p_bad_good: float = _setting(1.0, "", "Gilbert-Elliott probability of going from bad to good", 0.0, 1.0)
    loss_good: float = _setting(0.0, "", "Gilbert-Elliott loss probability in the good state", 0.0, 1.0)
    loss_bad: float = _setting(1.0, "", "Gilbert-Elliott loss probability in the bad state", 0.0, 1.0)
    receiver: str = _setting("newest", "", "receiver", choices=RECEIVERS)
    playout_delay: float = _setting(DEFAULT_DELAY, "s", "playout buffer delay T_buf (at least one step)", 0.0)
    missing: str = _setting("hold", "", "what a step without a fresh sample delivers", choices=MISSING)
    seed: int = _setting(0, "", "seed of the random streams of delay and loss")
    delay_back: float | None = _setting(None, "s", "constant base delay from slave to master, when not delay")

    def __post_init__(self):
        _whole("send_period", self.send_period, 1)
        _non_negative("delay", self.delay)
        check_delay_back(self.delay_back, self.profile)
        self.delay, self.delay_back = unsigned_zero(self.delay), unsigned_zero(self.delay_back)
        if self.trace is not None and self.delay_back is not None:
            raise ValueError(f"trace = {shown(self.trace)} gives every packet's delay; delay_back "
                             f"{self.delay_back!r} would go unused: set it None")
        if self.profile is not None:
            try:
                ProfileDelay(*zip(*self.profile))
            except (TypeError, ValueError) as err:
                raise ValueError(f"profile = {shown(self.profile)} is not a table of (time [s], delay ≥ 0 [s]) rows "
                                 f"with increasing times: {err}") from None
        _choice("jitter", self.jitter, JITTERS)
        for name in ("jitter_std", "jitter_mean"):
            if _non_negative(name, getattr(self, name)) > MAX_JITTER:
                raise ValueError(f"{name} = {getattr(self, name)!r} is outside its range [0, {MAX_JITTER:g}] [s]")
        _non_negative("correlation_time", self.correlation_time)
        if self.trace is not None:
            if self.jitter != "none" or self.profile is not None:
                raise ValueError(f"trace = {shown(self.trace)} replaces profile and jitter; set profile None "
                                 "and jitter 'none'")
            read_delay_trace(self.trace)       # fail now, with the file and line
        if not isinstance(self.in_order, bool):
            raise ValueError(f"in_order = {self.in_order!r} is not one of True, False")
        _choice("loss", self.loss, LOSSES)
        for name in ("loss_probability", "p_good_bad", "p_bad_good", "loss_good", "loss_bad"):
            _probability(name, getattr(self, name))
        _choice("receiver", self.receiver, RECEIVERS)
        _non_negative("playout_delay", self.playout_delay)
        _choice("missing", self.missing, MISSING)
        object.__setattr__(self, "seed", checked_seed(self.seed))
        self._check_read()

    def _check_read(self) -> None:
        """Refuse a loss or jitter setting off its default that nothing would read (READ_BY): a
        loss probability with another loss model lost nothing, silently, and a sweep of it ran
        one run many times."""
        for name, (choice, readers, refused) in READ_BY.items():
            if getattr(self, choice) in refused and getattr(self, name) != _DEFAULTS[name]:
                code = f" ({PARAMETER_NAMES.get(choice, choice)} {_CHOICES[choice].index(readers[0])})"
                raise ValueError(f"{name} = {shown(getattr(self, name))} is read by {choice} "
                                 f"{' or '.join(map(repr, readers))} only, and {choice} is {getattr(self, choice)!r}: "
                                 f"set {choice} {readers[0]!r}{code}, or leave {name}")
        if self.trace is not None and self.delay != DEFAULT_DELAY:
            raise ValueError(f"trace = {shown(self.trace)} gives every packet's delay; delay = {self.delay!r} "
                             f"would go unused: leave it {DEFAULT_DELAY:g}")

    def delay_model(self, h: float, direction: int):
        """The packet delay model of one direction (0: to the slave, 1: to the master)."""
        if self.trace is not None:
            return read_delay_trace(self.trace)
        base = (ProfileDelay(*zip(*self.profile)) if self.profile
                else ConstantDelay(direction_delay(self.delay, self.delay_back, direction)))
        stream = (self.seed, direction, 0)
        if self.jitter == "gaussian":
            return JitterDelay(base, self.jitter_std, stream)
        if self.jitter == "exponential":
            return ExponentialJitter(base, self.jitter_mean, stream)
        if self.jitter == "ar1":
            return AR1Jitter(base, self.jitter_std, self.correlation_time, self.send_period * h, stream)
        return base

    def loss_model(self, direction: int):
        """The loss model of one direction, or None."""
        stream = (self.seed, direction, 1)
        if self.loss == "bernoulli":
            return BernoulliLoss(self.loss_probability, stream)
        if self.loss == "gilbert_elliott":
            return GilbertElliottLoss(self.p_good_bad, self.p_bad_good, self.loss_good, self.loss_bad, stream)
        return None

    def line(self, h: float = 1e-3, t0: float = 0.0, direction: int = 0, record: bool = False, *,
             average: bool = False, passive: bool = True) -> NetworkLine:
        """One direction of the channel; see :func:`make_network_line`."""
        return make_network_line(self, h, t0, direction, record, average=average, passive=passive)

    def channel(self, h: float = 1e-3, t0: float = 0.0, *, average: bool = False, passive: bool = True) -> WaveChannel:
        """The two-way channel: direction 0 to the slave, 1 to the master; ``average`` and
        ``passive`` as for :class:`NetworkLine`."""
        return WaveChannel(self.line(h, t0, 0, average=average, passive=passive),
                           self.line(h, t0, 1, average=average, passive=passive))


_DEFAULTS = {f.name: f.default for f in fields(NetworkConfig)}
_CHOICES = {f.name: f.metadata["choices"] for f in fields(NetworkConfig) if f.metadata["choices"]}


def make_network_line(config: NetworkConfig | None = None, h: float = 1e-3, t0: float = 0.0,
                      direction: int = 0, record: bool = False, *, average: bool = False,
                      passive: bool = True) -> NetworkLine:
    """One direction of the packet network.

    Parameters
    ----------
    config : NetworkConfig, optional
        The settings; default ``NetworkConfig()``.
    h : float
        Communication step [s].
    t0 : float
        Time of step 0 [s].
    direction : int
        0 (master → slave) or 1 (slave → master): picks the independent random streams.
    record : bool
        Keep the packet log ``NetworkLine.packets``.
    average, passive : bool
        A packet carries the mean of its period's samples; deliveries are attenuated and
        paid (waves). Defaults False, True: the line of parts 1-2.

    Returns
    -------
    NetworkLine
    """
    config = config if config is not None else NetworkConfig()
    if direction not in (0, 1):
        raise ValueError(f"direction = {direction!r} is not one of 0, 1")
    return NetworkLine(config.delay_model(h, direction), h, t0, send_period=config.send_period,
                       in_order=config.in_order, loss=config.loss_model(direction), receiver=config.receiver,
                       playout_delay=config.playout_delay, missing=config.missing, record=record,
                       average=average, passive=passive)
