"""Real-time factor of the in-process engine on free_space (6 s simulated at h = 1 ms).

    python benchmarks/engine_speed.py [--repeat 5] [--against REV]

Prints the median loop time of ``run_python`` over the repetitions (the loop with its
recording of every communication point, not start-up or file writing), the real-time
factor and the time per communication step; the same for the whole ``run --engine python``
process; and the time of one ``Side.step`` and one ``Side.observe``, the parts of a
communication step that are physics (two of each per step); and the floor of a step with
these equations: the two sides' generated RK4 steps alone, their observations and the
channel, with no loop, wrapper or record, and the real-time factor it allows. A benchmark, not a test:
nothing fails. On shared cores the numbers vary from run to run; compare runs made one
after the other. With ``--against REV`` the loop of git revision REV's engine is timed too,
each round one process of each, interleaved (82202c1: the engine before issue 13's
generated step).
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sysdesc import get_scenario, run_python, teleop_system
from sysdesc.run.engine import build_physics

ROOT = Path(__file__).resolve().parents[1]
# run_python of this tree or of an older revision's
IMPORT_RUN_PYTHON = """
try:
    from sysdesc import run_python
except ImportError:                      # the layout before issue 9
    from sysdesc.engine import run_python
"""
# the loop time per step [µs] of one run of free_space, in a process of its own
LOOP = IMPORT_RUN_PYTHON + """run_python("free_space", stop_time=0.1)
r = run_python("free_space")
print(r.meta["wall_time"] / r.meta["steps"] * 1e6)
"""


def revision_env(rev: str, folder: str) -> dict:
    """An environment whose Python imports the project as it was at git revision ``rev``."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", folder], input=archive, check=True)
    return dict(os.environ, PYTHONPATH=folder)


def against(rev: str, repeat: int):
    """Median loop time per step [µs] of this tree's engine and of revision ``rev``'s."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "rev"
        folder.mkdir()
        envs = {"here": dict(os.environ, PYTHONPATH=str(ROOT)), rev: revision_env(rev, str(folder))}
        times = {name: [] for name in envs}
        for _ in range(repeat):
            for name, env in envs.items():
                out = subprocess.run([sys.executable, "-c", LOOP], check=True, capture_output=True, text=True,
                                     env=env, cwd=tmp).stdout
                times[name].append(float(out.split()[-1]))
    return {name: statistics.median(t) for name, t in times.items()}


def per_call(func, calls: int = 2000) -> float:
    """Time of one call of func() [s] over ``calls`` calls."""
    t = time.perf_counter()
    for _ in range(calls):
        func()
    return (time.perf_counter() - t) / calls


def side_times(repeat: int):
    """Median time [s] of one step and one observe of free_space's master and slave, from
    the state 0.5 s into the run (the operator still pushing)."""
    scenario = get_scenario("free_space")
    master, line, slave = build_physics(teleop_system(scenario), 1e-3)
    for _ in range(500):
        s_m, s_s = master.wave_out(), slave.wave_out()
        to_slave, to_master = line.outputs
        master.step(to_master)
        slave.step(to_slave)
        line.step(s_m, s_s)
    out = {}
    for name, side in (("master", master), ("slave", slave)):
        state, wave = side.get_state(), side.s_in
        steps, observes, advances = [], [], []
        y, t, dt = list(side.y), side.time, side.h / side.substeps
        for _ in range(repeat):
            side.set_state(state)               # every repetition steps over the same interval
            steps.append(per_call(lambda: side.step(wave), 200))
            observes.append(per_call(side.observe))
            advances.append(per_call(lambda: side._advance(y, t, dt, side.substeps, wave, side.w_in), 200))
        out[name] = statistics.median(steps), statistics.median(observes), statistics.median(advances)
    s_m, s_s = master.wave_out(), slave.wave_out()
    out["channel"] = statistics.median(per_call(lambda: line.step(s_m, s_s)) for _ in range(repeat))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--against", metavar="REV", help="also time the engine of this git revision")
    args = ap.parse_args()
    run_python("free_space", stop_time=0.1)           # warm the imports and caches
    loops, wholes = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            r = run_python("free_space")
            loops.append(r.meta["wall_time"])
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "sysdesc.cli", "run", "free_space", "--engine", "python",
                            "--out", f"{tmp}/fs.csv"], check=True, capture_output=True)
            wholes.append(time.perf_counter() - t)
    loop, whole = statistics.median(loops), statistics.median(wholes)
    simulated, steps = r.meta["stop_time"], r.meta["steps"]
    print(f"in-process engine, free_space, {simulated:g} s at h = {r.meta['step']:g} s, "
          f"median of {args.repeat}:")
    print(f"  loop            {loop:7.3f} s   real-time factor {simulated / loop:5.1f}x   "
          f"{loop / steps * 1e6:6.1f} us per communication step (fastest {min(loops) / steps * 1e6:.1f})")
    print(f"  whole process   {whole:7.3f} s   real-time factor {simulated / whole:5.1f}x   "
          f"(start-up, imports, CSV and JSON writing included)")
    times = side_times(args.repeat)
    channel = times.pop("channel")
    for name, (step, observe, _) in times.items():
        print(f"  {name:6s} Side.step {step * 1e6:6.1f} us   Side.observe {observe * 1e6:5.1f} us")
    # what a step cannot go below with these equations: the arithmetic of the generated RK4
    # step of each side, their observations for the record, the channel; no loop, no record
    advance = sum(a for _, _, a in times.values())
    observe = sum(o for _, o, _ in times.values())
    floor = advance + observe + channel
    print(f"  floor: the generated steps alone {advance * 1e6:.1f} us + observe {observe * 1e6:.1f} us + "
          f"channel {channel * 1e6:.1f} us = {floor * 1e6:.1f} us per step: real-time factor at most "
          f"{r.meta['step'] / floor:.1f}x")
    if args.against:
        medians = against(args.against, args.repeat)
        here, then = medians["here"], medians[args.against]
        print(f"  loop per step, one process each, interleaved: here {here:.1f} us, "
              f"at {args.against} {then:.1f} us: {then / here:.2f}x faster")


if __name__ == "__main__":
    main()
