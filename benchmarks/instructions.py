"""The ratios of the performance targets in instructions executed, which a busy or throttled
machine does not change: callgrind counts them (valgrind, on every machine here), where wall
times on a shared core vary by a quarter from minute to minute. A benchmark, not a test.

    python benchmarks/instructions.py [--steps 500] [--against REV]

Each measurement is one Python process under ``valgrind --tool=callgrind``, run at two
lengths; the difference of their instruction counts, over the difference of their steps,
is the cost of a step without the start-up (imports, building, the first call):
- the in-process engine on free_space, recording every step (``run_python``);
- the orchestrator on the three FMUs, the same run (``simulate``);
- the floor: the 9 calls of a step (3 getReal, 3 setReal, 3 doStep) on a trivial PythonFMU
  FMU, as many values each as the orchestrator passes (``cosim_speed.py`` builds it);
- the batched engine, N = 1000 cases of free_space, per run-step;
- with ``--against REV``: the in-process engine of git revision REV (``git archive``), for
  the speed-up of the physics on this machine's instruction set (82202c1 is the engine before
  the generated step of issue 13).
Instructions are not time: cache misses and mispredicted branches, which the interleaving of
PythonFMU's calls with the physics adds, cost cycles they do not count. cosim_speed.py
measures the time.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
H = 1e-3

ENGINE = 'run_python("free_space", stop_time={stop})\n'    # after engine_speed.IMPORT_RUN_PYTHON
FMU = """
import sysdesc
sysdesc.simulate(sysdesc.teleop_system("free_space", sysdesc.build_fmus()), stop_time={stop})
"""
FLOOR = """
import sys
sys.path.insert(0, {benchmarks!r})
from pathlib import Path
import cosim_speed as c
from fmus.build import build_fmus
calls, keep = c.trivial_calls(Path({trivial!r}), c.call_sizes(build_fmus()))
for _ in range(round({stop} / {h})):
    calls()
"""
BATCH = """
from sysdesc.run.batch import run_batch
run_batch("free_space", [{{"channel.delay": 0.01 + 0.19 * i / 999}} for i in range(1000)], stop_time={stop})
"""


def instructions(code: str, env=None) -> int:
    """Instructions (callgrind's Ir) of a Python process running ``code``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        done = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable, "-c",
                               code], capture_output=True, text=True, env=env, cwd=tmp)
        if done.returncode != 0:
            raise RuntimeError(f"the measured process failed:\n{done.stderr[-2000:]}")
        match = re.search(r"^summary:\s*(\d+)", out.read_text(), re.M)
        return int(match.group(1))


def per_step(template: str, short: float, long: float, env=None, **fields) -> float:
    """Instructions per step of ``template`` between runs of ``short`` and ``long`` seconds."""
    a = instructions(template.format(stop=short, h=H, **fields), env)
    b = instructions(template.format(stop=long, h=H, **fields), env)
    return (b - a) / round((long - short) / H)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=500, help="steps between the two lengths of a measurement")
    ap.add_argument("--against", metavar="REV", help="also count the in-process engine of this git revision")
    args = ap.parse_args()
    short, long = 0.05, 0.05 + args.steps * H
    here = dict(os.environ, PYTHONPATH=str(ROOT))
    with tempfile.TemporaryDirectory() as tmp:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from cosim_speed import build_trivial
        from engine_speed import IMPORT_RUN_PYTHON, revision_env
        engine = IMPORT_RUN_PYTHON + ENGINE
        trivial = str(build_trivial(Path(tmp)))
        counts = {
            "in-process engine, a step": per_step(engine, short, long, here),
            "FMU co-simulation, a step": per_step(FMU, short, long, here),
            "9 trivial FMU calls": per_step(FLOOR, short, long, here, benchmarks=str(ROOT / "benchmarks"),
                                            trivial=trivial),
            "batched engine, N = 1000, a run-step": per_step(BATCH, short / 5, long / 5, here) / 1000,
        }
        if args.against:
            old = Path(tmp) / "old"
            old.mkdir()
            counts[f"in-process engine at {args.against}, a step"] = per_step(engine, short, long,
                                                                             revision_env(args.against, str(old)))
    print(f"instructions (callgrind), free_space at h = 1 ms, {args.steps} steps between two lengths:")
    for name, n in counts.items():
        print(f"  {name:44s} {n:12,.0f}")
    engine, fmu, floor = (counts[k] for k in ("in-process engine, a step", "FMU co-simulation, a step",
                                              "9 trivial FMU calls"))
    batch = counts["batched engine, N = 1000, a run-step"]
    print("ratios (target):")
    print(f"  FMU loop / in-process loop          {fmu / engine:6.2f}   (<= 1.5)")
    print(f"  FMI layer / the floor               {(fmu - engine) / floor:6.2f}   (<= 1.5)")
    print(f"  batched engine, × the scalar engine {engine / batch:6.1f}   (>= 25)")
    if args.against:
        old = counts[f"in-process engine at {args.against}, a step"]
        print(f"  in-process engine, × {args.against:12s}   {old / engine:6.2f}   (>= 1.4)")


if __name__ == "__main__":
    main()
