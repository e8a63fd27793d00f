"""The packet network line: DelayLine's timing, per-packet delay and loss statistics,
ordering, receivers, passivity, counts, state and trace replay.

Expected values come from the line's definition worked by hand, from DelayLine as a second
implementation, or from the models' stationary statistics with tolerances of a few standard
errors for the sample sizes used.
"""

import json
import math
import random
import re

import pytest

from channel import (AR1Jitter, BernoulliLoss, ConstantDelay, DelayLine, ExponentialJitter,
                     GilbertElliottLoss, JitterDelay, NetworkConfig, NetworkLine, ProfileDelay, WaveChannel,
                     make_network_line, read_delay_trace)

H = 1e-3
ZERO = (0.0, 0.0, 0.0)


def signal(count, seed=0):
    rng = random.Random(seed)
    return [(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-5, 5)) for _ in range(count)]


def energy(s):
    return 0.5 * H * (s[0] ** 2 + s[1] ** 2 + s[2] ** 2)


def steps_of(delay):
    """max(1, round(T/h)), halves up, computed apart from the code."""
    return max(1, math.floor(delay / H + 0.5 + 1e-9))


# --- DelayLine's timing --------------------------------------------------------------------

@pytest.mark.parametrize("delay", [0.0, 0.0004, 0.0015, 0.0025, 0.05, 0.2])
@pytest.mark.parametrize("in_order", [False, True])
def test_one_packet_per_step_at_constant_delay_is_the_delay_line_bit_for_bit(delay, in_order):
    ref = DelayLine(ConstantDelay(delay), H)
    net = NetworkLine(ConstantDelay(delay), H, in_order=in_order)
    for s in signal(600):
        assert net.advance(s) == ref.advance(s)
        assert (net.out, net.energy_in, net.energy_out, net.credit, net.delay_now, net.last_index, net.rate) == \
               (ref.out, ref.energy_in, ref.energy_out, ref.credit, ref.delay_now, ref.last_index, ref.rate)
    assert net.lost == net.late == net.held == 0


def test_default_network_channel_is_todays_channel():
    ref, net = WaveChannel.constant(), NetworkConfig().channel(H)
    sig = signal(500, seed=3)
    for a, b in zip(sig, reversed(sig)):
        assert net.step(a, b) == ref.step(a, b)
    assert net.energy == ref.energy and net.outputs == ref.outputs


@pytest.mark.parametrize("in_order", [True, False])
def test_playout_buffer_deeper_than_every_delay_is_a_constant_delay(in_order):
    t_buf = 0.08
    cfg = NetworkConfig(delay=0.03, jitter="ar1", jitter_std=0.006, correlation_time=0.02, in_order=in_order,
                        receiver="playout", playout_delay=t_buf, seed=4)
    net = cfg.line(H, record=True)
    ref = DelayLine(ConstantDelay(t_buf), H)
    for s in signal(2000, seed=1):
        a, b = net.advance(s), ref.advance(s)
        assert a == pytest.approx(b, abs=1e-12, rel=0.0)
        assert net.energy == pytest.approx(ref.energy, abs=1e-12)
    lags = {arrival - k for k, _, arrival in net.packets}
    assert max(lags) < steps_of(t_buf) and len(lags) > 10     # the premise: deep buffer, varying delay
    assert net.late == net.lost == 0


def test_packets_every_third_step_are_sampled_and_held():
    """Send period 3, constant delay d: the far side holds the newest packet i (i a multiple
    of 3) with i + d ≤ j. The signal is constant over the samples each packet pays for
    (i − 2 … i), so the hold is paid in full."""
    d, period = 5, 3
    line = NetworkLine(ConstantDelay(d * H), H, send_period=period)
    blocks = signal(200, seed=7)
    sent = [ZERO] + [blocks[(k + 2) // period] for k in range(1, 300)]
    for j, s in enumerate(sent, start=1):
        out = line.advance(s)
        i = (j - d) // period * period
        if j - d < 0:
            assert out == ZERO
        else:
            assert out == pytest.approx(sent[i], rel=1e-9, abs=1e-12)
            assert line.delay_now == j - i
    assert line.sent == math.ceil(len(sent) / period)
    assert line.rate == 1.0


# --- per-packet delay statistics -------------------------------------------------------------

def packet_delays(cfg, packets):
    line = cfg.line(H, record=True)
    for _ in range(packets * cfg.send_period):
        line.advance(ZERO)
    return [delay for _, delay, _ in line.packets]


def autocorrelation(x, lag):
    n = len(x)
    m = sum(x) / n
    var = sum((v - m) ** 2 for v in x) / n
    return sum((x[i] - m) * (x[i + lag] - m) for i in range(n - lag)) / (n - lag) / var


def moments(x):
    n = len(x)
    m = sum(x) / n
    return m, math.sqrt(sum((v - m) ** 2 for v in x) / (n - 1))


def test_ar1_jitter_has_its_std_and_correlation_time():
    sigma, tau, period, n = 0.004, 0.05, 2, 100_000
    cfg = NetworkConfig(delay=1.0, jitter="ar1", jitter_std=sigma, correlation_time=tau, send_period=period)
    x = packet_delays(cfg, n)
    a = math.exp(-period * H / tau)
    mean, std = moments(x)
    # standard errors of an AR(1)'s sample mean, std and lag-1 autocorrelation
    assert abs(mean - 1.0) < 5 * sigma * math.sqrt((1 + a) / (1 - a) / n)
    assert abs(std - sigma) < 5 * sigma * math.sqrt((1 + a * a) / (1 - a * a) / (2 * n))
    assert abs(autocorrelation(x, 1) - a) < 5 * math.sqrt((1 - a * a) / n)
    assert abs(autocorrelation(x, 10) - a ** 10) < 5 * math.sqrt((1 + a * a) * (1 - a ** 20) / (1 - a * a) / n)


def test_gaussian_jitter_is_independent_from_packet_to_packet():
    sigma, n = 0.004, 40_000
    x = packet_delays(NetworkConfig(delay=1.0, jitter="gaussian", jitter_std=sigma), n)
    mean, std = moments(x)
    assert abs(mean - 1.0) < 5 * sigma / math.sqrt(n)
    assert abs(std - sigma) < 5 * sigma / math.sqrt(2 * n)
    assert abs(autocorrelation(x, 1)) < 5 / math.sqrt(n)


def test_shifted_exponential_jitter():
    base, m, n = 0.02, 0.005, 40_000
    x = packet_delays(NetworkConfig(delay=base, jitter="exponential", jitter_mean=m), n)
    mean, std = moments(x)
    assert min(x) >= base
    assert abs(mean - (base + m)) < 5 * m / math.sqrt(n)
    assert abs(std - m) < 5 * m * math.sqrt(2 / n)            # Var s² = 8m⁴/n for Exp(m)
    assert abs(autocorrelation(x, 1)) < 5 / math.sqrt(n)


def test_delay_profile_over_send_time():
    cfg = NetworkConfig(profile=((0.0, 0.01), (0.1, 0.05)))
    x = packet_delays(cfg, 200)
    for k, d in enumerate(x):
        t = k * H
        assert d == pytest.approx(0.01 + 0.4 * t if t < 0.1 else 0.05, abs=1e-15)


def test_two_directions_and_seeds_draw_independent_streams():
    def delays(direction, seed):
        line = make_network_line(NetworkConfig(jitter="gaussian", jitter_std=0.01, seed=seed), H,
                                 direction=direction, record=True)
        for _ in range(50):
            line.advance(ZERO)
        return [d for _, d, _ in line.packets]
    assert delays(0, 1) == delays(0, 1)
    assert delays(0, 1) != delays(1, 1)
    assert delays(0, 1) != delays(0, 2)


# --- loss statistics ------------------------------------------------------------------------

def loss_sequence(cfg, packets):
    line = cfg.line(H, record=True)
    for _ in range(packets):
        line.advance(ZERO)
    assert line.lost == sum(arrival is None for _, _, arrival in line.packets)
    return [1 if arrival is None else 0 for _, _, arrival in line.packets]


def test_bernoulli_loss_rate():
    p, n = 0.1, 40_000
    lost = loss_sequence(NetworkConfig(loss="bernoulli", loss_probability=p), n)
    assert abs(sum(lost) / n - p) < 4 * math.sqrt(p * (1 - p) / n)
    assert abs(autocorrelation(lost, 1)) < 5 / math.sqrt(n)


def test_gilbert_elliott_loss_rate_and_bursts():
    pgb, pbg, lg, lb, n = 0.02, 0.2, 0.01, 0.6, 200_000
    lost = loss_sequence(NetworkConfig(loss="gilbert_elliott", p_good_bad=pgb, p_bad_good=pbg,
                                       loss_good=lg, loss_bad=lb, seed=3), n)
    pb = pgb / (pgb + pbg)
    pg = 1 - pb
    mean = pg * lg + pb * lb
    # Var of the mean of a loss indicator driven by a two-state chain: the state's
    # correlation decays as λᵏ, λ = 1 − p_gb − p_bg, so Cov(L_0, L_k) = (l_b − l_g)² π_g π_b λᵏ
    lam = 1 - pgb - pbg
    var = mean * (1 - mean) + 2 * (lb - lg) ** 2 * pg * pb * lam / (1 - lam)
    assert abs(sum(lost) / n - mean) < 4 * math.sqrt(var / n)
    # bursts: P(lost_{k+1} | lost_k) from the chain; the packet is lost in its state, then it moves
    both = pg * lg * ((1 - pgb) * lg + pgb * lb) + pb * lb * (pbg * lg + (1 - pbg) * lb)
    pairs = [a * b for a, b in zip(lost, lost[1:])]
    batches = [sum(pairs[i:i + 2000]) / 2000 for i in range(0, len(pairs) - 1999, 2000)]
    _, s = moments(batches)
    assert abs(sum(pairs) / len(pairs) - both) < 5 * s / math.sqrt(len(batches))
    assert both / mean > 3 * mean                                 # the premise: losses come in bursts


def test_gilbert_elliott_stationary_formula():
    ge = GilbertElliottLoss(0.1, 0.3, 0.05, 0.5)
    assert ge.stationary_bad() == pytest.approx(0.25)
    assert ge.stationary_loss() == pytest.approx(0.75 * 0.05 + 0.25 * 0.5)


# --- ordering ----------------------------------------------------------------------------------

def arrivals(in_order):
    cfg = NetworkConfig(delay=0.03, jitter="gaussian", jitter_std=0.02, in_order=in_order,
                        loss="bernoulli", loss_probability=0.1, seed=5)
    line = cfg.line(H, record=True)
    for s in signal(3000):
        line.advance(s)
    return line.packets


def test_in_order_link_never_reorders():
    packets = arrivals(True)
    got = [a for _, _, a in packets if a is not None]
    assert all(b >= a for a, b in zip(got, got[1:]))
    # each arrival is the running maximum of own arrivals i + d_i over the packets not lost
    latest = -1
    for k, delay, a in packets:
        if a is not None:
            latest = max(latest, k + steps_of(delay))
            assert a == latest


def test_out_of_order_link_reorders_under_large_jitter():
    packets = arrivals(False)
    got = [a for _, _, a in packets if a is not None]
    assert sum(b < a for a, b in zip(got, got[1:])) > 100
    assert all(a == k + steps_of(d) for k, d, a in packets if a is not None)


# --- passivity and counts ------------------------------------------------------------------------

SETTINGS = [(r, m, p) for r in ("newest", "playout") for m in ("hold", "zero") for p in (1, 3)]


def lossy(receiver, missing, period, seed=2):
    return NetworkConfig(send_period=period, delay=0.02, jitter="gaussian", jitter_std=0.01, loss="gilbert_elliott",
                         p_good_bad=0.02, p_bad_good=0.25, loss_good=0.02, loss_bad=0.7, receiver=receiver,
                         playout_delay=0.025, missing=missing, seed=seed)


@pytest.mark.parametrize("receiver,missing,period", SETTINGS)
def test_energy_in_transit_never_negative_and_only_arrived_energy_is_delivered(receiver, missing, period):
    line = lossy(receiver, missing, period).line(H, record=True)
    sig = signal(4000, seed=8)
    taken = [0.0]                                   # taken[i + 1]: energy of samples 0 … i
    for s in sig:
        taken.append(taken[-1] + energy(s))
    nonzero_hold = 0
    for j, s in enumerate(sig, start=1):
        held = line.held
        out = line.advance(s)
        assert line.energy >= -1e-12 and line.credit >= 0.0
        # all that was delivered, this step's sample included, was paid by packets arrived
        newest = max((k for k, _, a in line.packets if a is not None and a <= j), default=-1)
        assert line.energy_out + energy(out) <= taken[newest + 1] * (1 + 1e-12) + 1e-15
        if line.held > held:
            # a hold repeats the last fresh sample, scaled down by no more than the credit asks
            g = [o / c for o, c in zip(out, line._current) if c != 0.0]
            assert all(0.0 <= v <= 1.0 + 1e-12 and abs(v - g[0]) < 1e-12 for v in g)
            nonzero_hold += g[0] > 0.0
    assert line.lost > 0 and line.late > 0
    if missing == "hold":
        assert line.held > 0 and nonzero_hold > 0 and line.zeroed == 0
    else:
        assert line.zeroed > 0 and line.held == 0


@pytest.mark.parametrize("receiver,missing,period", SETTINGS)
def test_counts_add_up(receiver, missing, period):
    line = lossy(receiver, missing, period, seed=6).line(H, record=True)
    first = None
    for j, s in enumerate(signal(3000, seed=4), start=1):
        line.advance(s)
        assert line.sent == math.ceil(j / period)
        assert line.sent == line.delivered + line.lost + line.late + line.pending
        if first is None and line.delivered:
            first = j
    j = line.steps
    # every step from the first delivery on is fresh, held or zero
    assert line.delivered + line.held + line.zeroed == j - first + 1
    # which packets were played, from the log alone
    arrived = [(k, a) for k, _, a in line.packets if a is not None and a <= j]
    if receiver == "playout":
        D = steps_of(0.025)
        played = [k for k, a in arrived if a <= k + D and k + D <= j]
    else:
        # played iff it is the newest of all packets arrived by its own arrival
        played = [k for k, a in arrived if k == max(i for i, b in arrived if b <= a)]
    assert line.delivered == len(played)
    assert line.lost == sum(a is None for _, _, a in line.packets)
    assert line.late > 0 and line.lost > 0


# --- state ---------------------------------------------------------------------------------------

def trace_file(tmp_path, rows, name="trace.csv"):
    path = tmp_path / name
    path.write_text("\n".join(rows) + "\n")
    return str(path)


def configs(tmp_path):
    rows = ["send_time,delay"] + [f"{k * 0.004!r},{'' if k % 7 == 3 else repr(0.01 + 0.002 * (k % 5))}"
                                  for k in range(300)]
    yield NetworkConfig(send_period=2, delay=0.03, jitter="ar1", jitter_std=0.01, correlation_time=0.05,
                        loss="gilbert_elliott", p_good_bad=0.05, p_bad_good=0.3, loss_bad=0.8,
                        receiver="playout", playout_delay=0.035, seed=9)
    yield NetworkConfig(jitter="exponential", jitter_mean=0.01, delay=0.01, in_order=True, loss="bernoulli",
                        loss_probability=0.2, missing="zero", seed=1)
    yield NetworkConfig(jitter="gaussian", jitter_std=0.01, delay=0.02, send_period=3)
    yield NetworkConfig(trace=trace_file(tmp_path, rows), receiver="playout", playout_delay=0.015)


def test_state_round_trip_is_bit_exact_mid_run(tmp_path):
    sig = signal(1200, seed=5)
    for cfg in configs(tmp_path):
        ch = cfg.channel(H)
        for s in sig[:600]:
            ch.step(s, s[::-1])
        saved = json.loads(json.dumps(ch.get_state()))

        def rest(channel):
            outs = [channel.step(s, s[::-1]) for s in sig[600:]]
            return outs, channel.get_state()
        first = rest(ch)
        fresh = cfg.channel(H)
        fresh.set_state(saved)
        assert rest(fresh) == first
        ch.set_state(saved)
        assert rest(ch) == first


# --- trace replay --------------------------------------------------------------------------------

def test_trace_replay_with_lost_and_overtaking_packets(tmp_path):
    """Packets 2 and 4 lost, packet 6 (1 ms) overtakes packet 5 (3 ms): worked by hand for
    the newest-due receiver with zeros for missing samples."""
    delays = ["0.003", "0.003", "", "0.003", "NaN", "0.003", "0.001", "0.003", "0.003", "0.003", "0.003", "0.003"]
    path = trace_file(tmp_path, ["# ping log", "send_time,delay"] +
                      [f"{k / 1000},{d}" for k, d in enumerate(delays)])
    line = NetworkConfig(trace=path, missing="zero").line(H)
    sent = signal(12, seed=2)
    got = [line.advance(s) for s in sent]                           # got[j − 1]: held over step j
    fresh = {3: 0, 4: 1, 6: 3, 7: 6, 10: 7, 11: 8, 12: 9}          # step → packet delivered
    for j in range(1, 13):
        assert got[j - 1] == (sent[fresh[j]] if j in fresh else ZERO)
    assert (line.sent, line.lost, line.late, line.delivered, line.pending, line.zeroed) == (12, 2, 1, 7, 2, 3)


def test_coarse_trace_is_held_between_rows(tmp_path):
    path = trace_file(tmp_path, ["0.0,0.002", "0.005,", "0.010,0.004"])
    trace = read_delay_trace(path)
    assert [trace(k * H) for k in range(12)] == [0.002] * 5 + [None] * 5 + [0.004] * 2
    assert trace.loss_rate() == pytest.approx(1 / 3)
    line = NetworkConfig(trace=path).line(H)
    for s in signal(20):
        line.advance(s)
    assert line.lost == 5 and line.sent == 20


@pytest.mark.parametrize("rows,line_no", [
    (["0.0,0.1", "0.2,0.1", "0.1,0.1"], 3),        # times not sorted
    (["0.0,0.1", "0.1,0.1", "0.1,0.1"], 3),        # repeated time
    (["-0.1,0.1"], 1),                              # negative time
    (["t,d", "0.0,0.1", "0.1,-0.01"], 3),           # negative delay
    (["0.0,0.1", "zero,0.1"], 2),                   # not a number
    (["0.0,0.1", "0.1,fast"], 2),
    (["0.0,inf"], 1),
    (["0.0,0.1,7"], 1),
])
def test_bad_trace_names_file_and_line(tmp_path, rows, line_no):
    path = trace_file(tmp_path, rows)
    with pytest.raises(ValueError, match=rf"^{path}:{line_no}: [^\n]*$"):
        read_delay_trace(path)


def test_empty_trace_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no"):
        read_delay_trace(trace_file(tmp_path, ["send_time,delay", "# nothing"]))


# --- bad settings --------------------------------------------------------------------------------

@pytest.mark.parametrize("setting,value", [
    ("send_period", 0), ("send_period", 1.5), ("send_period", True), ("delay", -0.1), ("delay", math.nan),
    ("jitter", "pink"), ("jitter_std", -1.0), ("jitter_mean", math.inf), ("correlation_time", -0.1),
    ("in_order", "yes"), ("loss", "some"), ("loss_probability", 1.5), ("loss_probability", -0.1),
    ("p_good_bad", 2.0), ("p_bad_good", -1.0), ("loss_good", math.nan), ("loss_bad", 1.01),
    ("receiver", "oldest"), ("playout_delay", -0.01), ("missing", "repeat"), ("seed", 1.5),
    ("profile", ((0.0, 0.1), (0.0, 0.2))),
])
def test_bad_setting_raises_one_line_naming_it(setting, value):
    with pytest.raises(ValueError) as err:
        NetworkConfig(**{setting: value})
    text = str(err.value)
    assert "\n" not in text and text.startswith(f"{setting} = ") and repr(value)[:20] in text


@pytest.mark.parametrize("loss", ["none", "gilbert_elliott"])
def test_a_loss_probability_no_model_reads_is_refused(loss):
    """Only the Bernoulli model reads loss_probability: with another it would lose nothing
    (a sweep of it did, silently). 0 is every model's default, and passes."""
    with pytest.raises(ValueError, match=f"^loss_probability = 0.2 is read by loss 'bernoulli' only, and loss is '{loss}'"):
        NetworkConfig(loss=loss, loss_probability=0.2)
    NetworkConfig(loss=loss, loss_probability=0.0)
    NetworkConfig(loss="bernoulli", loss_probability=0.2)


@pytest.mark.parametrize("setting, value, choice, unread, read", [
    ("p_good_bad", 0.1, "loss", "none", "gilbert_elliott"), ("p_bad_good", 0.5, "loss", "bernoulli", "gilbert_elliott"),
    ("loss_good", 0.01, "loss", "none", "gilbert_elliott"), ("loss_bad", 0.5, "loss", "bernoulli", "gilbert_elliott"),
    ("jitter_std", 0.05, "jitter", "none", "gaussian"), ("jitter_std", 0.05, "jitter", "none", "ar1"),
    ("jitter_mean", 0.05, "jitter", "none", "exponential"),
])
def test_a_setting_its_model_is_not_there_to_read_is_refused(setting, value, choice, unread, read):
    """Each of these settings is read by one model (docstring of NetworkConfig): with none, or
    another loss model, it loses or jitters nothing, as loss_probability did with no Bernoulli
    loss. Its default passes with any model."""
    with pytest.raises(ValueError, match=f"^{setting} = {value} is read by {choice} .*'{read}'.* only, "
                                         f"and {choice} is '{unread}'"):
        NetworkConfig(**{choice: unread, setting: value})
    NetworkConfig(**{choice: unread})
    NetworkConfig(**{choice: read, setting: value})


def test_a_setting_that_qualifies_its_model_may_stand_beside_another():
    """A sweep across receivers or jitter models sets the playout wait or the correlation time
    once for all of them (examples/network_study.toml)."""
    NetworkConfig(receiver="newest", playout_delay=0.35)
    NetworkConfig(jitter="gaussian", jitter_std=0.02, correlation_time=0.05)
    NetworkConfig(jitter="exponential", jitter_std=0.02, jitter_mean=0.03)


def test_a_trace_refuses_a_delay_it_replaces(tmp_path):
    path = trace_file(tmp_path, ["0.0,0.1"])
    with pytest.raises(ValueError, match=r"delay = 0\.3 would go unused"):
        NetworkConfig(trace=path, delay=0.3)
    NetworkConfig(trace=path)


def test_bad_model_arguments_raise():
    for make, words in ((lambda: BernoulliLoss(1.2), "loss_probability = 1.2"),
                        (lambda: GilbertElliottLoss(0.1, 0.1, -0.2, 0.5), "loss_good = -0.2"),
                        (lambda: GilbertElliottLoss(1.5), "p_good_bad = 1.5"),
                        (lambda: AR1Jitter(ConstantDelay(0.1), -0.01), "jitter_std = -0.01"),
                        (lambda: AR1Jitter(ConstantDelay(0.1), 0.01, 0.1, 0.0), "period = 0.0"),
                        (lambda: ExponentialJitter(None, -1.0), "jitter_mean = -1.0"),
                        (lambda: NetworkLine(h=0.0), "step h = 0.0"),
                        (lambda: NetworkLine(receiver="fifo"), "receiver = 'fifo' is not one of"),
                        (lambda: NetworkLine(send_period=0), "send_period = 0"),
                        (lambda: NetworkLine(missing=None), "missing = None is not one of"),
                        (lambda: make_network_line(NetworkConfig(), H, direction=2), "direction = 2")):
        with pytest.raises(ValueError, match=re.escape(words)):
            make()


def test_trace_excludes_jitter(tmp_path):
    path = trace_file(tmp_path, ["0.0,0.1"])
    with pytest.raises(ValueError, match="^trace = "):
        NetworkConfig(trace=path, jitter="gaussian")
    with pytest.raises(ValueError, match=r"^.*trace\.csv:1: "):
        NetworkConfig(trace=trace_file(tmp_path, ["0.0,-1"]))


def test_jitter_delay_serves_as_packet_model():
    # an existing delay model, unchanged, as the per-packet model
    line = NetworkLine(JitterDelay(ProfileDelay((0.0, 1.0), (0.01, 0.02)), 0.002, seed=3), H, record=True)
    for s in signal(100):
        line.advance(s)
    assert all(a == k + steps_of(d) for k, d, a in line.packets)


def test_hold_is_paid_by_the_energy_of_lost_packets_once_a_later_one_arrives(tmp_path):
    """Constant 3 ms, packets 2 and 8 lost, newest-due with hold, worked by hand.
    Steps 3, 4 deliver s0, s1 and use up their credit; step 5 holds s1 with nothing to pay it:
    zero. Step 6 delivers s3 and credits e2 + e3 (the total sent up to packet 3), leaving e2.
    r̂: 1 until step 4, 0.9 at step 5, 0.9 + 0.1·(2 − 0.9) = 1.01 at step 6, then
    1 + 0.01·0.9ⁿ after n more steps of one sample each; step 11 holds s7 with r̂₁₁ = 0.9·r̂₁₀,
    attenuated by √r̂₁₁ and, if that still costs more than e2, scaled to e2."""
    rows = [f"{k / 1000},{'' if k in (2, 8) else '0.003'}" for k in range(12)]
    line = NetworkConfig(trace=trace_file(tmp_path, rows)).line(H)
    sent = signal(12, seed=3)
    got = [line.advance(s) for s in sent]
    assert got[2] == sent[0] and got[3] == sent[1] and got[4] == ZERO and got[5] == sent[3]
    assert line.held == 2 and line.lost == 2
    r10 = 1 + 0.01 * 0.9 ** 4
    r11 = 0.9 * r10
    g2 = min(r11, energy(sent[2]) / energy(sent[7]))
    assert got[10] == pytest.approx(tuple(math.sqrt(g2) * v for v in sent[7]), rel=1e-12)
    assert got[6:10] == [sent[4], sent[5], sent[6], sent[7]]


@pytest.mark.parametrize("make,name", [(lambda: BernoulliLoss("often"), "loss_probability"),
                                       (lambda: GilbertElliottLoss(0.1, None), "p_bad_good"),
                                       (lambda: ExponentialJitter(None, "big"), "jitter_mean"),
                                       (lambda: AR1Jitter(None, 0.01, True), "correlation_time")])
def test_model_arguments_that_are_not_numbers_are_named(make, name):
    with pytest.raises(ValueError, match=f"^{name} = "):
        make()


def test_a_delay_model_may_lose_packets_with_none_or_nan():
    every_third = iter([0.002, None, math.nan] * 10)
    line = NetworkLine(lambda t: next(every_third), H)
    for s in signal(30):
        line.advance(s)
    assert line.lost == 20 and line.sent == 30
