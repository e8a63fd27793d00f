"""The batch's generated steps with their temporaries in buffers (sysdesc/run/pooled.py)
against the same source run as written on arrays: bit for bit on every variant, twice in a
row, over substeps; what a step returns or hands out is never a buffer it writes again; on
small sources, the cases a rewriting of this kind gets wrong (a value read twice by one
operation, a value never read, a loop's carried value, an argument a call keeps)."""

import types

import numpy as np
import pytest

from master_slave import equations as eq
from master_slave.side import feature_functions, generate_3r, generate_3r_ext
from sysdesc.run import batch
from sysdesc.run.pooled import NotPooled, pooled

LANES = 64
FLOATS = {"t", "dt", "substeps", "w_in"}


def as_written(make, **names):
    """``make`` on arrays without the rewriting: its own code, numpy's functions."""
    return types.FunctionType(make.__code__, dict(make.__globals__, **names), make.__name__)


def wrench(t, pose, twist):
    """A made-up model that keeps what it is handed (the step must not write it again)."""
    wrench.kept.append([np.array(pose[0]), pose[0]])
    return np.sin(pose[0]) * 3.0 + twist[1] * t, pose[1] * 0.5 - twist[0], np.cos(pose[2]) + twist[2]


wrench.kept = []


def step_arguments(rng, n_states: int, extended: bool):
    y = [rng.normal(size=LANES) for _ in range(n_states)]
    three = tuple(rng.normal(size=LANES) for _ in range(3))
    args = [y, 0.25, 1e-3, 2, three, (0.0, 0.0, 0.0)]
    if extended:
        args += [tuple(rng.normal(size=LANES) for _ in range(3)), np.abs(rng.normal(size=LANES))]
    return args


def variants():
    yield "plain", generate_3r(), dict(sin=np.sin, cos=np.cos), False
    for coupling in ("wave", "power"):
        for role in ("master", "slave"):
            port, out = feature_functions(coupling, role)
            yield (f"{coupling} {role}", generate_3r_ext(port, out),
                   dict(sin=np.sin, cos=np.cos, fmin=np.minimum, fmax=np.maximum), True)


def same(a, b) -> bool:
    return len(a) == len(b) and all(np.array_equal(p, q) for p, q in zip(a, b))


@pytest.mark.parametrize("name,make,names,extended", list(variants()), ids=[v[0] for v in variants()])
def test_each_generated_step_is_the_step_as_written_bit_for_bit(name, make, names, extended):
    rng = np.random.default_rng(7)
    constants = {c: rng.uniform(0.5, 2.0, LANES) for c in make.constants}
    written = as_written(make, **names)(wrench, **constants)
    rewritten = pooled(make.source, "advance", FLOATS, names, dict(make.__globals__, **names), f"<test {name}>")
    assert rewritten.buffers > 40                        # the rewriting took the step
    fast = rewritten(wrench, **constants)
    if not extended:
        written, fast = written[0], fast[0]
    first_args = step_arguments(rng, 25 if extended else 18, extended)
    wrench.kept.clear()
    expected = written(*first_args)
    kept_before = len(wrench.kept)
    got = fast(*first_args)
    second_args = step_arguments(rng, 25 if extended else 18, extended)
    expected_again = written(*second_args)
    got_again = fast(*second_args)                     # the buffers written once more
    if extended:
        assert same(got, expected) and same(got_again, expected_again)
        assert same(got, written(*first_args))           # the first results were left alone
    else:
        assert same(got[0], expected[0]) and same(got[1], expected[1])
        assert same(got_again[0], expected_again[0]) and same(got_again[1], expected_again[1])
        assert same(got[0], written(*first_args)[0])
    kept = wrench.kept[kept_before:]
    assert kept and all(np.array_equal(copy, array) for copy, array in kept)


def test_the_batch_runs_the_rewritten_steps():
    assert batch._batched_make().buffers > 40
    for coupling in ("wave", "power"):
        port, out = feature_functions(coupling, "slave")
        assert batch._batched_make_ext(port, out).buffers > 40


SMALL = """
def make(c, keep):
    def advance(y, t, dt, substeps, s_in, w_in):
        a, b = y
        for j in range(substeps):
            u = a * a
            p = u + c
            q = p * p - c
            dead = q - c
            w = keep(q) + u * t
            a = (a + w) * 0.5 - dt * (j + 1.0)
            b = -b + sin(p)
        z = a / b
        return [a, b], (z, u * 2.0)
    return advance
"""


def test_small_steps_keep_what_they_hand_out():
    """A value read twice by one operation (p * p), one never read (dead), one carried
    from substep to substep (a, b), one read after the loop (u), one handed to a call that
    keeps it (q)."""
    namespace = {"sin": np.sin}
    exec(compile(SMALL, "<small>", "exec"), namespace)
    fast_make = pooled(SMALL, "advance", FLOATS, {"sin": np.sin}, {"sin": np.sin}, "<small pooled>")
    kept_plain, kept_fast = [], []

    def keeper(into):
        return lambda v: (into.append(v), v * 3.0)[1]
    rng = np.random.default_rng(3)
    c = rng.normal(size=LANES)
    y = [rng.normal(size=LANES), rng.normal(size=LANES) + 3.0]
    s = (np.zeros(LANES),) * 3
    ref = namespace["make"](c, keeper(kept_plain))(y, 0.5, 0.01, 3, s, (0.0, 0.0, 0.0))
    fast = fast_make(c, keeper(kept_fast))
    got = fast(y, 0.5, 0.01, 3, s, (0.0, 0.0, 0.0))
    kept_first = [np.array(v) for v in kept_fast]
    again = fast([v + 1.0 for v in y], 0.5, 0.01, 3, s, (0.0, 0.0, 0.0))
    assert fast_make.buffers >= 2
    assert same(got[0], ref[0]) and same(got[1], ref[1])
    assert not same(again[0], got[0])
    assert same(kept_fast[:3], kept_plain) and same(kept_fast[:3], kept_first)


@pytest.mark.parametrize("statement", ["a[0] = b", "a += b", "x = a if b else c", "x = a ** 2",
                                       "x = sin(*y)", "x = sin(a, out=b)", "x = (a < b)"])
def test_what_it_does_not_take_it_refuses(statement):
    source = f"def make():\n    def advance(y, t, dt, substeps, s_in, w_in):\n        a, b = y\n        c = a\n" \
             f"        {statement}\n        return a\n    return advance\n"
    with pytest.raises(NotPooled):
        pooled(source, "advance", FLOATS, {"sin": np.sin}, {"sin": np.sin}, "<refused>")


def test_the_steps_of_the_equations_module_are_all_taken():
    """Every pair of port and output the remedies' step is generated for."""
    names = dict(sin=np.sin, cos=np.cos, fmin=np.minimum, fmax=np.maximum)
    for port in (eq.port_node, eq.port_power_master, eq.port_power_slave):
        for out in (eq.out_wave, eq.out_velocity, eq.out_force):
            make = generate_3r_ext(port, out)
            assert pooled(make.source, "advance", FLOATS, names, dict(make.__globals__, **names),
                          "<all>").buffers > 40


def pooled_source(source: str, filename: str) -> tuple:
    """``pooled`` of ``source`` and the lines it compiled."""
    import linecache
    made = pooled(source, "advance", FLOATS, {"sin": np.sin}, {"sin": np.sin}, filename)
    return made, "".join(linecache.getlines(filename))


REPEATED = """
def make(c):
    def advance(y, t, dt, substeps, s_in, w_in):
        a, b = y
        for j in range(substeps):
            k = a
            u = a * b + c
            v = sin(k * b) - (a * b + c)
            a = a * b - v
            w = a * b + u
            b = b + dt * (j + 1.0) * w
        return [a, b], (u, v, w)
    return advance
"""


def test_an_operation_repeated_on_the_same_values_is_done_once():
    """a·b + c three times (k = a is the same value, sin(k·b) reads it too), until a is bound
    again: a·b is then a new value, done once more and shared by its two reads."""
    namespace = {"sin": np.sin}
    exec(compile(REPEATED, "<repeated>", "exec"), namespace)
    made, text = pooled_source(REPEATED, "<repeated pooled>")
    assert text.count("_mul(") + text.count(" * ") == 2 + 2        # a·b twice; dt·(j + 1) and ·w
    assert text.count("_add(") + text.count(" + ") == 2 + 2        # + c once, + u, b + …, j + 1.0
    rng = np.random.default_rng(5)
    c = rng.normal(size=LANES)
    for dt, substeps in ((0.01, 1), (0.02, 3)):
        y = [rng.normal(size=LANES), rng.normal(size=LANES)]
        ref = namespace["make"](c)(y, 0.0, dt, substeps, None, (0.0, 0.0, 0.0))
        got = made(c)(y, 0.0, dt, substeps, None, (0.0, 0.0, 0.0))
        assert same(got[0], ref[0]) and same(got[1], ref[1])


FLOAT_OPERANDS = """
def make(c):
    def advance(y, t, dt, substeps, s_in, w_in):
        a, = y
        half = 0.5 * dt
        for j in range(substeps):
            g = dt * (j + 1.0)
            a = 2.0 * a + half * c - g * a
        return [a]
    return advance
"""


def test_a_float_operand_is_a_row_of_lanes_filled_where_it_is_bound():
    """2.0 a row filled once; half filled at each call (dt changes between calls); g bound
    again at every substep, so filled again there. Each result is the source's."""
    namespace = {}
    exec(compile(FLOAT_OPERANDS, "<floats>", "exec"), namespace)
    made, text = pooled_source(FLOAT_OPERANDS, "<floats pooled>")
    assert "2.0," not in text and ".fill(half)" in text and ".fill(g)" in text
    rng = np.random.default_rng(9)
    c = rng.normal(size=LANES)
    step = made(c)
    for dt, substeps in ((0.1, 1), (0.3, 1), (0.2, 4)):
        y = [rng.normal(size=LANES)]
        assert same(step(y, 0.0, dt, substeps, None, None), namespace["make"](c)(y, 0.0, dt, substeps, None, None))


def test_what_it_does_not_take_in_a_loop_it_refuses_too():
    """A loop's body is checked as the function's is (it raised AttributeError, not NotPooled)."""
    source = ("def make():\n    def advance(y, t, dt, substeps, s_in, w_in):\n        a, b = y\n"
              "        for j in range(substeps):\n            a += b\n        return a\n    return advance\n")
    with pytest.raises(NotPooled, match=r"a \+= b"):
        pooled(source, "advance", FLOATS, {"sin": np.sin}, {"sin": np.sin}, "<refused in a loop>")


NAMED_TWICE = """
def make(c):
    def advance(y, t, dt, substeps, s_in, w_in):
        a, b = y
        p = a + b
        q = a + b
        r = sin(p) * c + sin(q)
        return [r, b]
    return advance
"""


def test_two_names_bound_to_one_operation_are_one_value():
    """p and q are both a + b: sin(p) and sin(q) are the same operation on the same value,
    done once (the inlined equations name an angle's sum, q₁ + q₂, once in each)."""
    namespace = {"sin": np.sin}
    exec(compile(NAMED_TWICE, "<named twice>", "exec"), namespace)
    made, text = pooled_source(NAMED_TWICE, "<named twice pooled>")
    assert text.count("sin(") == 1 and text.count("_add(") + text.count(" + ") == 2      # a + b, · c + sin
    rng = np.random.default_rng(11)
    c = rng.normal(size=LANES)
    y = [rng.normal(size=LANES), rng.normal(size=LANES)]
    assert same(made(c)(y, 0.0, 0.1, 1, None, None), namespace["make"](c)(y, 0.0, 0.1, 1, None, None))


BEFORE_A_LOOP = """
def make(c):
    def advance(y, t, dt, substeps, s_in, w_in):
        a, b = y
        u = a * c
        v = u + b
        for j in range(1, substeps):
            u = v * c
            v = u + b
        return [v, b]
    return advance
"""


def test_a_value_a_later_loop_binds_before_reading_stays_in_a_buffer():
    """u before the loop is read there only after the loop binds it again: it lives into
    nothing after its block and takes a buffer (the substep unrolled before the loop, as
    advance_observed has it); v lives into the loop, which may run no time, and after it."""
    namespace = {}
    exec(compile(BEFORE_A_LOOP, "<before a loop>", "exec"), namespace)
    made, text = pooled_source(BEFORE_A_LOOP, "<before a loop pooled>")
    assert made.buffers == 1 and "_mul(a, c, _b0)" in text
    rng = np.random.default_rng(13)
    c = rng.normal(size=LANES)
    for substeps in (1, 2, 4):
        y = [rng.normal(size=LANES), rng.normal(size=LANES)]
        assert same(made(c)(y, 0.0, 0.1, substeps, None, None), namespace["make"](c)(y, 0.0, 0.1, substeps, None, None))


@pytest.mark.parametrize("substeps", [1, 3])
def test_advance_observed_is_observe_then_advance_bit_for_bit(substeps):
    """generate_3r(observed=True)'s third function returns what advance returns and what
    observe gives of the state it starts from, to the bit: on floats (math), and on arrays
    with its temporaries in buffers against advance and observe as written. Both return
    last the sum of the new state, Side.step's test of it: sum() on floats, the states
    added one after the other on arrays."""
    import math
    rng = np.random.default_rng(17)
    make = generate_3r(observed=True)
    assert "advance_observed" not in generate_3r().source          # the scalar engine's is as it was
    constants = {c: float(rng.uniform(0.5, 2.0)) for c in make.constants}

    def scalar_wrench(t, pose, twist):
        return math.sin(pose[0]) * 3.0 + twist[1] * t, pose[1] * 0.5 - twist[0], math.cos(pose[2]) + twist[2]
    advance, observe, fused = make(scalar_wrench, **constants)
    y = [float(v) for v in rng.normal(size=18)]
    args = (0.25, 1e-3, substeps, tuple(rng.normal(size=3)), (0.1, -0.2, 0.3))
    new, sent, seen, total = fused(y, *args)
    assert (new, sent, seen, total) == (*advance(y, *args)[:2], observe(y, args[0], args[-1]), sum(new))
    assert advance(y, *args)[2] == sum(new)
    names = dict(sin=np.sin, cos=np.cos)
    arrays = {c: rng.uniform(0.5, 2.0, LANES) for c in make.constants}
    written = as_written(make, **names)(wrench, **arrays)
    fast = batch._batched_make()(wrench, **arrays)
    for _ in range(2):                                   # the buffers written once more
        y = [rng.normal(size=LANES) for _ in range(18)]
        args = (0.25, 1e-3, substeps, tuple(rng.normal(size=LANES) for _ in range(3)), (0.0, 0.0, 0.0))
        new, sent, seen, total = fast[2](y, *args)
        ref_new, ref_sent, _ = written[0](y, *args)
        assert same(new, ref_new) and same(sent, ref_sent)
        added = new[0].copy()
        for state in new[1:]:
            added += state
        assert same([total, fast[0](y, *args)[2]], [added, added])
        assert same(np.broadcast_arrays(*seen), np.broadcast_arrays(*written[1](y, args[0], args[-1])))
