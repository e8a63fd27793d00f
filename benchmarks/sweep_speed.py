"""How fast sweeps run: runs per second of the scalar (in-process), FMU and batched engines,
the batched engine's throughput against the scalar engine's at N = 1, 10, 100, 1000 cases,
and with the remedies and the packet network, its memory per case, and a 1000-run obstacle
sweep on a LocalCluster of 2 workers. A benchmark, not a test; every ratio is measured
within this one run.

    python benchmarks/sweep_speed.py [--stop-time 2] [--runs 4] [--repeat 3] [--no-sweep] [--against REV]

Throughput is run-steps per second: cases × communication steps / wall time, free_space at
h = 1 ms recorded every 5 ms (the batch counts its setup and per-case results). The sweep is
examples/sweep_obstacle_batch.toml (T × b × wall stiffness, 10 values each, 6 s a run);
its wall time counts the cluster's start and the metrics of every run. Each round also runs
the batch of N = 1000 with its step as written, each operation making a new array, against
the pooled step that writes into buffers (sysdesc/run/pooled.py).

The numpy floor at N = 1000 is what the batched step cannot go below: the sin and cos calls
and the arithmetic operations of the generated step, each timed alone on 2000 lanes, nothing
else; with the scalar engine's rate it bounds the ratio any batch on numpy can reach.

With ``--against REV`` the scalar engine of git revision REV is timed too, in a process of
its own between the rounds, and the batch of N = 1000 is given against it (82202c1: the
scalar engine before issue 13, the one its trial of a batched engine was measured against).
"""

import argparse
import ast
import inspect
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
import types
from pathlib import Path

import numpy as np

import sysdesc
from master_slave.side import generate_3r
from sysdesc.run import batch as batch_module
from sysdesc.run.batch import run_batch

ROOT = Path(__file__).resolve().parents[1]
H = 1e-3
EVERY = 0.005


def cases(n):
    """n cases of free_space with different delays, all constant (10 to 200 steps)."""
    return [{"channel.delay": 0.01 + 0.19 * i / max(1, n - 1)} for i in range(n)]


def scalar_rate(stop, runs):
    """(runs per second, steps per second) of run_python, one run after another."""
    start = time.perf_counter()
    for c in cases(runs):
        sysdesc.run_python("free_space", stop_time=stop, output_interval=EVERY, start_values=c)
    wall = time.perf_counter() - start
    return runs / wall, runs * round(stop / H) / wall


# scalar_rate in a process of its own, for a revision whose run_python may predate start values
# (after engine_speed.IMPORT_RUN_PYTHON)
SCALAR = """
import sys, time
stop, runs = float(sys.argv[1]), int(sys.argv[2])
def run(delay):
    try:
        run_python("free_space", stop_time=stop, output_interval=0.005, start_values={"channel.delay": delay})
    except TypeError:                    # before start values: a ChannelConfig of the old engine
        from sysdesc.engine import ChannelConfig
        run_python("free_space", stop_time=stop, output_interval=0.005, channel=ChannelConfig(delay=delay))
run(0.1)
delays = [0.01 + 0.19 * i / max(1, runs - 1) for i in range(runs)]
start = time.perf_counter()
for d in delays:
    run(d)
print(runs * round(stop / 1e-3) / (time.perf_counter() - start))
"""


def revision_rate(env, stop, runs, cwd):
    """Steps per second of the scalar engine that ``env`` imports (``SCALAR``)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from engine_speed import IMPORT_RUN_PYTHON
    out = subprocess.run([sys.executable, "-c", IMPORT_RUN_PYTHON + SCALAR, str(stop), str(runs)], check=True,
                         capture_output=True, text=True, env=env, cwd=cwd).stdout
    return float(out.split()[-1])


def against(rev, stop, runs, repeat):
    """Median ratios of a batch of 1000 to this tree's scalar engine and to revision ``rev``'s,
    each round: this tree's scalar, rev's, the batch, this tree's, rev's again."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from engine_speed import revision_env
    here_env = dict(os.environ, PYTHONPATH=str(ROOT))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "rev"
        folder.mkdir()
        then_env = revision_env(rev, str(folder))
        rows = []
        for _ in range(repeat):
            here, then = revision_rate(here_env, stop, runs, tmp), revision_rate(then_env, stop, runs, tmp)
            _, steps = batch_rate(stop, 1000)
            here2, then2 = revision_rate(here_env, stop, runs, tmp), revision_rate(then_env, stop, runs, tmp)
            rows.append((0.5 * (here + here2), 0.5 * (then + then2), steps))
    here, then, steps = (statistics.median(v) for v in zip(*rows))
    return here, then, steps


def fmu_rate(stop, runs):
    fmus = sysdesc.build_fmus()
    start = time.perf_counter()
    for c in cases(runs):
        sysdesc.simulate(sysdesc.teleop_system("free_space", fmus), stop_time=stop, output_interval=EVERY,
                         start_values=c)
    return runs / (time.perf_counter() - start)


def as_written():
    """The batch's ``make`` without its buffers (sysdesc/run/pooled.py): generate_3r's own
    code on numpy's sin and cos, each operation making a new array, as before issue 13's
    third round."""
    make = generate_3r(observed=True)
    written = types.FunctionType(make.__code__, dict(make.__globals__, sin=np.sin, cos=np.cos), make.__name__)
    written.constants = make.constants
    return written


def batch_rate(stop, n, written=False):
    """(runs per second, run-steps per second) of one batch of n cases; ``written``: with
    the step as written (:func:`as_written`) instead of the pooled one."""
    pooled = batch_module._batched_make
    if written:
        batch_module._batched_make = as_written
    try:
        start = time.perf_counter()
        out = run_batch("free_space", cases(n), stop_time=stop, output_interval=EVERY)
        wall = time.perf_counter() - start
    finally:
        batch_module._batched_make = pooled
    assert all(isinstance(r, sysdesc.Result) for r in out)
    return n / wall, n * round(stop / H) / wall


# the remedies of issue 12 and the packet network, as start values (the names of the sweeps)
FEATURES = {
    "averaged waves + drift compensation": {"master.wave_sampling": 1, "slave.wave_sampling": 1,
                                            "slave.drift_compensation": 1},
    "network, AR(1) jitter, playout": {"channel.network": 1, "channel.jitter_model": 3, "channel.jitter_std": 0.03,
                                       "channel.in_order": 1, "channel.receiver": 1, "channel.playout_delay": 0.35},
    "network, 10 % loss, compensation": {"channel.network": 1, "channel.loss_model": 1,
                                         "channel.loss_probability": 0.1, "master.wave_sampling": 1,
                                         "slave.wave_sampling": 1, "slave.drift_compensation": 1},
}


def feature_rates(stop, n, runs, extra):
    """(scalar steps/s, batch run-steps/s) of free_space with the start values ``extra`` on
    every case: run_python over ``runs`` cases, then one batch of n."""
    start = time.perf_counter()
    for c in cases(runs):
        sysdesc.run_python("free_space", stop_time=stop, output_interval=EVERY, start_values={**c, **extra})
    scalar = runs * round(stop / H) / (time.perf_counter() - start)
    start = time.perf_counter()
    out = run_batch("free_space", [{**c, **extra} for c in cases(n)], stop_time=stop, output_interval=EVERY)
    assert all(isinstance(r, sysdesc.Result) for r in out)
    return scalar, n * round(stop / H) / (time.perf_counter() - start)


SMALL_BATCHES = (8, 16, 32)


def small_batches(stop, runs):
    """{(label, n): batch × scalar} for batches of SMALL_BATCHES cases, plain and over the
    packet network: where a batch starts to pay, which the sweep's min_batch_size rests on."""
    out = {}
    for label, extra in (("plain", {}), ("network", FEATURES["network, AR(1) jitter, playout"])):
        for n in SMALL_BATCHES:
            scalar, batch = feature_rates(stop, n, runs, extra)
            out[label, n] = batch / scalar
    return out


def numpy_floor(n, repeat=2000):
    """A lower bound on the batch's time per run-step [µs] at n cases: only the sin and cos
    calls and the arithmetic operations of the step the batch runs (one substep, as
    free_space takes; the pooled step, which does an operation repeated on the same values
    once, and fills the rows that hold its floats), each timed alone on 2n lanes (into a
    buffer, as the pooled step writes them, called as it calls them: ten calls a pass of a
    loop, with no lambda between), nothing else (wrenches, lines, records, checks).
    Returns (µs a run-step, sin and cos calls, operations, µs a trig call, µs an operation)."""
    advance = next(f for f in ast.walk(ast.parse(inspect.getsource(batch_module._batched_make())))
                   if isinstance(f, ast.FunctionDef) and f.name == "advance")
    calls = [getattr(e.func, "id", getattr(e.func, "attr", "")) for e in ast.walk(advance) if isinstance(e, ast.Call)]
    trig = sum(c in ("sin", "cos") for c in calls)
    ops = sum(isinstance(e, (ast.BinOp, ast.UnaryOp)) for e in ast.walk(advance))
    ops += sum(c in ("_add", "_sub", "_mul", "_div", "_neg", "fill") for c in calls)
    rng = np.random.default_rng(1)
    names = dict(a=rng.uniform(-np.pi, np.pi, 2 * n), b=rng.uniform(-np.pi, np.pi, 2 * n), out=np.empty(2 * n),
                 sin=np.sin, cos=np.cos, mul=np.multiply)

    def each(call: str) -> float:
        # ten calls a pass of a loop in a function of its own, as the generated step makes
        # them (a name looked up, no lambda between): µs a call
        namespace = dict(names)
        exec("def run(n):\n    for _ in range(n):\n" + f"        {call}\n" * 10, namespace)
        start = time.perf_counter()
        namespace["run"](repeat)
        return (time.perf_counter() - start) / (10 * repeat) * 1e6
    # into a buffer, as the pooled step writes them
    t_trig = min(0.5 * (each("sin(a, out=out)") + each("cos(a, out=out)")) for _ in range(3))
    t_op = min(each("mul(a, b, out)") for _ in range(3))
    return (trig * t_trig + ops * t_op) / n, trig, ops, t_trig, t_op


def memory_per_case(stop, n, extra=None):
    """Peak bytes a batch of n cases allocates, per case."""
    tracemalloc.start()
    run_batch("free_space", [{**c, **(extra or {})} for c in cases(n)], stop_time=stop, output_interval=EVERY)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / n


def sweep_time():
    """Wall time [s] of the 1000-run obstacle sweep on 2 workers, and its summary."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        done = sysdesc.run_sweep(ROOT / "examples" / "sweep_obstacle_batch.toml", Path(tmp) / "r.parquet",
                                 workers=2, progress=False)
        return time.perf_counter() - start, done


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop-time", type=float, default=2.0, help="simulated time of a run [s]")
    ap.add_argument("--runs", type=int, default=4, help="runs of the scalar and FMU engines in a measurement")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved rounds")
    ap.add_argument("--no-sweep", action="store_true", help="skip the 1000-run sweep")
    ap.add_argument("--against", metavar="REV", help="also the batch against the scalar engine of this git revision")
    args = ap.parse_args()
    stop = args.stop_time
    sysdesc.run_python("free_space", stop_time=0.01)                # imports, the generated step
    run_batch("free_space", cases(2), stop_time=0.01)
    if args.against:
        here, then, steps = against(args.against, stop, args.runs, args.repeat)
        print(f"batch of N = 1000 against the scalar engine, each in a process of its own, medians of "
              f"{args.repeat} rounds: {steps:.0f} run-steps/s; this tree's scalar engine {here:.0f} steps/s "
              f"({steps / here:.1f}x), {args.against}'s {then:.0f} steps/s ({steps / then:.1f}x)")
        return
    print(f"free_space, {stop:g} s a run at h = 1 ms, {os.cpu_count()} cores, one process, "
          f"medians of {args.repeat} interleaved rounds:")
    # the machine's speed drifts by a quarter from minute to minute: each batch is measured
    # between two runs of the scalar engine, and its ratio is to their mean
    scalar, fmu, batch, written = [], [], {n: [] for n in (1, 10, 100, 1000)}, []
    for _ in range(args.repeat):
        fmu.append(fmu_rate(stop, args.runs))
        for n in batch:
            before = scalar_rate(stop, args.runs)
            runs, steps = batch_rate(stop, n)
            after = scalar_rate(stop, args.runs)
            scalar += [before, after]
            batch[n].append((runs, steps, steps / (0.5 * (before[1] + after[1]))))
        written.append(batch_rate(stop, 1000, written=True)[1] / batch[1000][-1][1])
    s_runs, s_steps = (statistics.median(v) for v in zip(*scalar))
    rows = {n: [statistics.median(v) for v in zip(*m)] for n, m in batch.items()}
    print(f"  runs per second   scalar {s_runs:7.2f}   FMU {statistics.median(fmu):7.2f}   "
          f"batch (N = 1000) {rows[1000][0]:7.2f}")
    print(f"  scalar engine: {s_steps:9.0f} steps/s ({1e6 / s_steps:.1f} µs a step)")
    print("  batched engine:       N   run-steps/s   µs a run-step   × scalar")
    for n, (_, steps, ratio) in rows.items():
        print(f"                     {n:5d}   {steps:11.0f}   {1e6 / steps:13.2f}   {ratio:7.1f}")
    print(f"  N = 1000 with the step as written (a new array an operation): {statistics.median(written):.3f} "
          "times the pooled step's run-steps/s")
    floor, trig, ops, t_trig, t_op = numpy_floor(1000)
    print(f"  numpy floor at N = 1000: {trig} sin/cos ({t_trig:.1f} µs each) and {ops} operations "
          f"({t_op:.2f} µs each) on 2000 lanes = {floor:.2f} µs a run-step, at most "
          f"{1e6 / floor / s_steps:.1f}x the scalar engine")
    print("  memory per case (peak allocated / N, 0.5 s runs):",
          ", ".join(f"N = {n}: {memory_per_case(0.5, n) / 1024:.0f} KiB" for n in (10, 100, 1000)))
    print("  with the remedies and the packet network (0.5 s runs, batch of N = 1000, one round):")
    print("                                          scalar µs a step   batch µs a run-step   × scalar")
    for name, extra in FEATURES.items():
        scalar, steps = feature_rates(0.5, 1000, args.runs, extra)
        print(f"    {name:36s} {1e6 / scalar:12.1f}   {1e6 / steps:19.2f}   {steps / scalar:8.1f}")
    from sysdesc.tools.sweep import DEFAULT_MIN_BATCH_SIZE
    small = small_batches(0.5, args.runs)
    print(f"  small batches, × scalar (0.5 s runs; a sweep runs a batch under min_batch_size = "
          f"{DEFAULT_MIN_BATCH_SIZE} one by one in process):")
    for label in ("plain", "network"):
        print(f"    {label:8s}" + "".join(f"   N = {n}: {small[label, n]:4.2f}" for n in SMALL_BATCHES))
    print("  memory per case with the network:",
          ", ".join(f"N = {n}: {memory_per_case(0.5, n, FEATURES['network, 10 % loss, compensation']) / 1024:.0f} KiB"
                    for n in (10, 100, 1000)))
    if not args.no_sweep:
        wall, done = sweep_time()
        print(f"obstacle sweep, {done['runs']} runs of 6 s on the batch engine, LocalCluster of 2 workers: "
              f"{wall:.1f} s wall, cluster start included ({done['failed']} failed, aim ≤ 60 s)")


if __name__ == "__main__":
    main()
