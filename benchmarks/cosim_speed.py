"""How close the co-simulation runs to the price of its FMI calls, beside the engines a user
could pick instead. A benchmark, not a test: it asserts nothing.

    python benchmarks/cosim_speed.py [--repeat 5] [--long 600 3600]

One run, repetitions interleaved (every measurement once per round), medians reported with
their spread (min–max over the rounds, in % of the median), in wall time and in CPU time of
the process (which a busy neighbour on a shared core disturbs less):
- loop times on free_space (6 s at 1 ms, every point recorded): the in-process engine and the
  orchestrator on the three FMUs; per communication step, the FMI layer is their difference;
- the floor: the same 9 calls (3 getReal, 3 setReal, 3 doStep, as many values each as the
  orchestrator passes) on a trivial PythonFMU FMU (Real inputs and outputs, a do_step that
  returns True) under fmpy, built into a temporary folder: alone, and made at every step
  of the in-process loop (what 9 PythonFMU calls cost among Python physics); that loop is
  the fastest an FMU loop on PythonFMU can be, and bounds its real-time factor and its ratio
  to the in-process loop;
- 9 ctypes calls of the C library's labs, alone and among the physics: the share of that
  interleaving which any foreign call pays, PythonFMU or not;
- both loops again with the physics held (every step a no-op returning the outputs of the
  start; outputs still computed and recorded): the FMI layer without physics between calls;
- fmpy.ssp.simulation.simulate_ssp and libcosim (from_ssp_file) on the same SSP archive;
- whole-process times of ``teleop run free_space`` and ``teleop run free_space --engine python``;
- with --long: ``teleop run free_space --stop-time L --output-interval 0.01`` for each L,
  wall time, cost per simulated second and peak RSS of the process (constant memory).
"""

from __future__ import annotations

import argparse
import ctypes
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2ValueReference

from fmus.build import build_fmus, source_digest
from fmus.pythonfmu07 import finalize_at_exit
from sysdesc import COLUMNS, run_python, simulate, teleop_system, write_ssp
from sysdesc.run import engine
from sysdesc.run.scaffold import RunScaffold

STOP, H = 6.0, 1e-3
STEPS = round(STOP / H)
FLOORED = "in-process loop + 9 trivial calls"    # the floor made at every step of the in-process loop
TRIVIAL = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class Trivial(Fmi2Slave):
    """Real inputs u0.. and outputs y0.., and a do_step that does nothing."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for prefix, causality in (("u", Fmi2Causality.input), ("y", Fmi2Causality.output)):
            for i in range(16):
                setattr(self, f"{prefix}{i}", 0.0)
                self.register_variable(Real(f"{prefix}{i}", causality=causality))

    def do_step(self, current_time, step_size):
        return True
'''


def machine() -> str:
    """The CPU's model name (/proc/cpuinfo) and the number of cores."""
    try:
        with open("/proc/cpuinfo") as f:
            model = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), "")
    except OSError:
        model = ""
    return f"{model or platform.processor() or platform.machine()}, {os.cpu_count()} cores"


def timed(fn):
    """(wall, CPU) seconds of fn()."""
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


# -- the loops -------------------------------------------------------------------------------

def in_process_loop(calls=None, stop=STOP, held=False):
    """The in-process engine's loop on free_space (engine._loop, as run_python runs it), with
    ``calls()`` made once per communication step, in the channel's step, when given; with
    ``held``, every step of the physics a no-op that returns the outputs of the start."""
    system = teleop_system("free_space")
    with RunScaffold(COLUMNS, step_size=H, stop_time=stop) as run:
        master, line, slave = engine.build_physics(system, run.h)
        if held:
            for side in (master, slave):
                side.step = lambda s_in=None, w_in=None, wave=side.wave_out(), **_: wave
            line.step = lambda a, b, *payloads, out=line.outputs: out
        if calls is not None:
            step = line.step

            def stepped(a, b, *payloads):
                calls()
                return step(a, b, *payloads)
            line.step = stepped
        engine._loop(run, master, line, slave, False)
        run.finish({})


def fmu_loop(fmus, cache, stop=STOP, held=False):
    """The orchestrator on the three FMUs; with ``held``, the FMUs' physics steps are no-ops
    (their outputs stay those of the start, computed as often as in a real run)."""
    if not held:
        simulate(teleop_system("free_space", fmus), stop_time=stop, extract_cache=cache)
        return
    support = sys.modules[f"teleop_physics_{source_digest()[:16]}.support"]     # the FMUs' own copy
    real = support.SideComponent.advance, support.ChannelComponent.advance

    def hold_side(self):
        wave = self._cache.get("wave") or self.side.wave_out()
        self._cache.clear()
        self._cache["wave"] = wave
        return True
    support.SideComponent.advance, support.ChannelComponent.advance = hold_side, lambda self: self.invalidate() or True
    try:
        simulate(teleop_system("free_space", fmus), stop_time=stop, extract_cache=cache)
    finally:
        support.SideComponent.advance, support.ChannelComponent.advance = real


def loop_time(fn, *args, **kwargs):
    """(wall, CPU) of a 6 s loop, less those of a loop of no step (the setting up)."""
    wall, cpu = timed(lambda: fn(*args, **kwargs))
    wall0, cpu0 = timed(lambda: fn(*args, stop=0.0, **kwargs))
    return wall - wall0, cpu - cpu0


# -- the floor: the same 9 calls on a trivial PythonFMU FMU ------------------------------------------

def build_trivial(folder: Path) -> Path:
    from pythonfmu import FmuBuilder
    script = folder / "trivial.py"
    script.write_text(TRIVIAL)
    FmuBuilder.build_FMU(script, dest=folder)
    return folder / "Trivial.fmu"


def trivial_calls(fmu: Path, sizes):
    """One instance per (getReal values, setReal values) of ``sizes``; returns calls() making
    the 3 getReal, 3 setReal and 3 doStep of one step, through fmpy's ctypes functions as
    the orchestrator makes them, and the instances."""
    md = read_model_description(str(fmu))
    folder = extract(str(fmu))
    finalize_at_exit(os.path.join(folder, "resources"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    gets, sets, steps, instances = [], [], [], []
    for i, (n_out, n_in) in enumerate(sizes):
        f = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f"trivial{i}")
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        outs = (fmi2ValueReference * n_out)(*[vr[f"y{j}"] for j in range(n_out)])
        ins = (fmi2ValueReference * n_in)(*[vr[f"u{j}"] for j in range(n_in)])
        gets.append(partial(f.dll.fmi2GetReal, f.component, outs, n_out, (fmi2Real * n_out)()))
        sets.append(partial(f.dll.fmi2SetReal, f.component, ins, n_in, (fmi2Real * n_in)()))
        steps.append(partial(f.dll.fmi2DoStep, f.component))
        instances.append(f)
    k = [0]

    def calls():
        t = k[0] * H
        k[0] += 1
        for get in gets:
            if get() > 1:
                raise RuntimeError("getReal failed")
        for set_ in sets:
            if set_() > 1:
                raise RuntimeError("setReal failed")
        for do in steps:
            if do(t, H, 1) > 1:
                raise RuntimeError("doStep failed")
    return calls, instances


def call_sizes(fmus):
    """(values per getReal, per setReal) of each component in the orchestrator's run of
    free_space, recording every point: its inputs, and what it exchanges and records."""
    system = teleop_system("free_space", fmus)
    sizes = []
    for comp in system.components:
        reads = {c.start_var for c in system.connections if c.start == comp.name}
        reads |= {var for name, var in system.outputs.values() if name == comp.name}
        sizes.append((len(reads), sum(c.end == comp.name for c in system.connections)))
    return sizes


def c_calls():
    """calls() making 9 calls of the C library's labs through ctypes (as fmpy calls an FMU,
    releasing the GIL): what any foreign call costs, alone and among the physics."""
    labs = ctypes.CDLL(None).labs
    labs.argtypes, labs.restype = [ctypes.c_long], ctypes.c_long

    def calls():
        for _ in range(9):
            labs(-3)
    return calls


def floor_alone(calls):
    def run():
        for _ in range(STEPS):
            calls()
    return timed(run)


# -- the other engines -------------------------------------------------------------------------

def run_fmpy_ssp(ssp):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv
    return timed(lambda: simulate_ssp(str(ssp), stop_time=STOP, step_size=H,
                                      parameter_set=read_ssv(str(ssp), resource="resources/parameters.ssv")))


def run_libcosim(ssp):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.WARNING)

    def run():
        ex = CosimExecution.from_ssp_file(ssp_path=str(ssp), step_size=int(H * 1e9))
        ts = CosimObserver.create_time_series(buffer_size=STEPS + 10)
        ex.add_observer(observer=ts)
        for column in COLUMNS[1:]:           # record what the other engines record
            comp, var = column.split(".", 1)
            i = ex.slave_index_from_instance_name(comp)
            refs = {v.name.decode(): v.reference for v in ex.slave_variables(i)}
            ts.start_time_series(i, refs[var], CosimVariableType.REAL)
        ex.step(step_count=STEPS)
    return timed(run)


def whole(args, tmp):
    """Wall time of a ``teleop run free_space`` process, and the CPU time of that child."""
    before = os.times()
    w = time.perf_counter()
    subprocess.run([sys.executable, "-m", "sysdesc.cli", "run", "free_space", "--out", f"{tmp}/w.csv", *args],
                   check=True, capture_output=True, env=os.environ)
    after = os.times()
    return time.perf_counter() - w, (after.children_user + after.children_system
                                     - before.children_user - before.children_system)


def long_runs(lengths, tmp):
    rows = []
    for length in lengths:
        code = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
                f"subprocess.run([sys.executable, '-m', 'sysdesc.cli', 'run', 'free_space', '--stop-time', '{length}', "
                f"'--output-interval', '0.01', '--out', '{tmp}/long.csv'], check=True, capture_output=True); "
                "print(time.perf_counter() - t, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
        out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.split()
        wall, rss_kb = float(out[0]), int(out[1])
        rows.append((length, wall, rss_kb / 1024, os.path.getsize(f"{tmp}/long.csv") / 1e6))
    return rows


# -- the report --------------------------------------------------------------------------------

def measure(args, tmp):
    """{name: [(wall, CPU) per round]}, every measurement once per round."""
    fmus = build_fmus(Path(tmp) / "fmus")
    cache = str(Path(tmp) / "cache")
    os.environ["TELEOP_FMU_CACHE"] = cache
    ssp = write_ssp(teleop_system("free_space", fmus), Path(tmp) / "free_space.ssp")
    try:
        import libcosimpy  # noqa: F401
        have_libcosim = True
    except ImportError:
        have_libcosim = False
    calls, _instances = trivial_calls(build_trivial(Path(tmp)), call_sizes(fmus))
    rounds = {
        "in-process loop": lambda: loop_time(in_process_loop),
        "FMU loop": lambda: loop_time(fmu_loop, fmus, cache),
        "in-process loop + a no-op call": lambda: loop_time(in_process_loop, lambda: None),
        FLOORED: lambda: loop_time(in_process_loop, calls),
        "9 trivial calls alone": lambda: floor_alone(calls),
        "in-process loop + 9 ctypes calls of labs": lambda: loop_time(in_process_loop, c_calls()),
        "9 ctypes calls of labs alone": lambda: floor_alone(c_calls()),
        "in-process loop, physics held": lambda: loop_time(in_process_loop, held=True),
        "FMU loop, physics held": lambda: loop_time(fmu_loop, fmus, cache, held=True),
        "fmpy.ssp": lambda: run_fmpy_ssp(ssp),
        "teleop run": lambda: whole([], tmp),
        "teleop run --engine python": lambda: whole(["--engine", "python"], tmp),
    }
    if have_libcosim:
        rounds["libcosim"] = lambda: run_libcosim(ssp)
    for fn in rounds.values():               # warm up imports and caches
        fn()
    times = {name: [] for name in rounds}
    for _ in range(args.repeat):
        for name, fn in rounds.items():
            times[name].append(fn())
    return times


def summary(times):
    """{name: (median wall, median CPU, spread of the wall times in % of their median)}."""
    out = {}
    for name, pairs in times.items():
        walls, cpus = [w for w, _ in pairs], [c for _, c in pairs]
        wall = statistics.median(walls)
        out[name] = (wall, statistics.median(cpus), 100 * (max(walls) - min(walls)) / wall)
    return out


def report(med, repeat):
    us = lambda name, i: med[name][i] / STEPS * 1e6          # noqa: E731
    print(f"machine: {machine()}")
    print(f"free_space, {STOP:g} s at h = {H:g} s, every point recorded; medians of {repeat} interleaved rounds")
    print(f"  {'':36s} {'wall':>8s} {'CPU':>8s} {'spread':>7s} {'real time':>10s}")
    for name, (wall, cpu, spread) in med.items():
        print(f"  {name:36s} {wall:7.3f}s {cpu:7.3f}s {spread:6.0f}% {STOP / wall:9.1f}x")
    print("per communication step [µs]            wall     CPU")
    layer = [us("FMU loop", i) - us("in-process loop", i) for i in (0, 1)]
    among = [us(FLOORED, i) - us("in-process loop + a no-op call", i) for i in (0, 1)]
    alone = [us("9 trivial calls alone", i) for i in (0, 1)]
    held = [us("FMU loop, physics held", i) - us("in-process loop, physics held", i) for i in (0, 1)]
    c_among = [us("in-process loop + 9 ctypes calls of labs", i) - us("in-process loop + a no-op call", i)
               for i in (0, 1)]
    c_alone = [us("9 ctypes calls of labs alone", i) for i in (0, 1)]
    for label, pair in (("in-process loop", [us("in-process loop", i) for i in (0, 1)]),
                        ("FMU loop", [us("FMU loop", i) for i in (0, 1)]),
                        ("FMI layer (FMU loop - in-process loop)", layer),
                        ("  the same with the physics held", held),
                        ("floor: 9 trivial calls alone", alone),
                        ("floor: 9 trivial calls among the physics", among),
                        ("9 ctypes calls of labs alone", c_alone),
                        ("9 ctypes calls of labs among the physics", c_among)):
        print(f"  {label:38s} {pair[0]:6.1f}  {pair[1]:6.1f}")
    ratio = lambda a, b, i=0: med[a][i] / med[b][i]          # noqa: E731
    print("ratios (target), wall [CPU]:")
    print(f"  FMU loop / in-process loop            {ratio('FMU loop', 'in-process loop'):5.2f} "
          f"[{ratio('FMU loop', 'in-process loop', 1):4.2f}]   (<= 1.5)")
    print(f"  FMI layer / floor alone               {layer[0] / alone[0]:5.2f} [{layer[1] / alone[1]:4.2f}]   (<= 1.5)")
    print(f"  FMI layer / floor among the physics   {layer[0] / among[0]:5.2f} [{layer[1] / among[1]:4.2f}]")
    print(f"  FMI layer, physics held / floor alone {held[0] / alone[0]:5.2f} [{held[1] / alone[1]:4.2f}]")
    print(f"  real-time factor, in-process loop     {STOP / med['in-process loop'][0]:5.1f}   (>= 20)")
    print(f"  real-time factor, FMU loop            {STOP / med['FMU loop'][0]:5.1f}   (>= 12)")
    # no FMU loop on PythonFMU does better than the in-process loop making the same 9 calls on a
    # trivial FMU: the ceiling the two targets above meet
    print(f"  real-time factor, in-process loop + 9 trivial calls {STOP / med[FLOORED][0]:5.1f}   "
          f"(the most an FMU loop can reach)")
    print(f"  in-process loop + 9 trivial calls / in-process loop {ratio(FLOORED, 'in-process loop'):5.2f}   "
          f"(the least FMU loop / in-process loop can be)")
    print(f"  fmpy.ssp / FMU loop                   {ratio('fmpy.ssp', 'FMU loop'):5.2f}   (> 1)")
    if "libcosim" in med:
        print(f"  libcosim / FMU loop                   {ratio('libcosim', 'FMU loop'):5.2f}   (> 1)")
    print(f"  teleop run / teleop run --engine python {ratio('teleop run', 'teleop run --engine python'):5.2f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--long", type=float, nargs="*", default=[], metavar="SECONDS",
                    help="simulated lengths for the streaming runs, e.g. 600 3600")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        report(summary(measure(args, tmp)), args.repeat)
        if args.long:
            print("streaming runs, teleop run free_space --output-interval 0.01:")
            rows = long_runs(args.long, tmp)
            for length, wall, rss, mb in rows:
                print(f"  {length:7g} s simulated: {wall:7.1f} s wall, {1e3 * wall / length:6.1f} ms per simulated s, "
                      f"peak RSS {rss:5.0f} MB, CSV {mb:.0f} MB")
            if len(rows) > 1:
                (l0, _, r0, _), (l1, _, r1, _) = rows[0], rows[-1]
                print(f"  peak RSS from {l0:g} s to {l1:g} s simulated: {r1 - r0:+.1f} MB ({100 * (r1 - r0) / r0:+.1f} %)"
                      f" — constant memory {'yes' if abs(r1 - r0) <= 0.05 * r0 else 'NO'} (within 5 %)")


if __name__ == "__main__":
    main()
