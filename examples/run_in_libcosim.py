"""Run an archive written by ``teleop ssp`` in libcosim (libcosimpy) and write its result
as ``teleop run`` does: the same columns, ``time`` first, in fmpy's CSV layout.

    teleop ssp free_space --out free_space.ssp
    python examples/run_in_libcosim.py free_space.ssp [--out FILE.csv] [--step H] [--stop-time S]

libcosim reads the archive itself (``CosimExecution.from_ssp_file``), inline parameter
bindings included; this script only picks the columns, steps and collects the samples.
"""

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
from fmpy.util import write_csv
from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

from sysdesc import Package, TeleopError


def samples(observer, index, vr, n):
    """Steps 0 … n of one variable. libcosimpy drops a sample whenever the ones asked for
    include step 0 (it counts the step number 0 as an empty slot), so step 0 is read alone."""
    _, first, head = observer.time_series_real_samples(index, vr, from_step=0, sample_count=2)
    _, steps, rest = observer.time_series_real_samples(index, vr, from_step=1, sample_count=n)
    steps, values = [first[0]] + list(steps), [head[0]] + list(rest)
    if steps != list(range(n + 1)):
        raise RuntimeError(f"libcosim returned steps {steps[0]} … {steps[-1]}, not 0 … {n}")
    return values


def nanoseconds(h):
    """The step h [s] in libcosim's whole nanoseconds; TeleopError for one that is not a whole
    number of them (libcosim would run round(h·1e9) ns and the times k·h would be wrong)."""
    ns = round(h * 1e9)
    if ns < 1 or abs(ns / 1e9 - h) > 1e-12 * h:
        raise TeleopError(f"a step of {h!r} s is not a whole number of nanoseconds, which libcosim steps in")
    return ns


def run(archive, step=None, stop_time=None):
    """Run ``archive`` in libcosim with communication step ``step`` [s] (the archive's by
    default) up to ``stop_time`` [s] (the archive's); return the result as a structured
    array with ``time`` and the archive's result columns."""
    with Package(archive) as pkg:                  # the columns, step and stop teleop run uses
        columns, start = dict(pkg.system.outputs), pkg.system.start_time
        h = step if step is not None else pkg.step or 1e-3
        stop = pkg.system.stop_time if stop_time is None else stop_time
    n = math.ceil((stop - start) / h - 1e-9)
    if n < 1:                         # libcosim keeps no sample before its first step
        raise TeleopError(f"--stop-time {stop:g} s: libcosim needs at least one step after the start, {start:g} s")
    log_output_level(CosimLogLevel.WARNING)
    # libcosim counts time in nanoseconds, and needs the step given
    execution = CosimExecution.from_ssp_file(ssp_path=str(archive), step_size=nanoseconds(h))
    # the default buffer keeps the last 10,000 samples only
    observer = CosimObserver.create_time_series(buffer_size=n + 10)
    execution.add_observer(observer=observer)
    where = {}
    for column, (component, variable) in columns.items():
        index = execution.slave_index_from_instance_name(component)
        if index is None:
            raise KeyError(f"{archive}: libcosim has no component {component!r}")
        refs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
        where[column] = (index, refs[variable])
        observer.start_time_series(index, refs[variable], CosimVariableType.REAL)
    if n and not execution.step(step_count=n):
        raise RuntimeError(f"{archive}: libcosim failed to step")
    result = np.zeros(n + 1, dtype=[("time", np.float64)] + [(c, np.float64) for c in columns])
    result["time"] = [start + k * h for k in range(n + 1)]    # t_k = t0 + k·h, as teleop run
    for column, (index, vr) in where.items():
        result[column] = samples(observer, index, vr, n)
    return result


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("archive", type=Path)
    parser.add_argument("--out", type=Path, help="result CSV (default: ARCHIVE_libcosim.csv here)")
    parser.add_argument("--step", type=float, help="communication step [s] (default: the archive's)")
    parser.add_argument("--stop-time", type=float, help="[s] (default: the archive's)")
    args = parser.parse_args(argv)
    if args.step is not None and not (math.isfinite(args.step) and args.step > 0):
        parser.error(f"--step must be a positive number of seconds, not {args.step!r}")
    if args.stop_time is not None and not math.isfinite(args.stop_time):
        parser.error(f"--stop-time must be a finite number of seconds, not {args.stop_time!r}")
    out = args.out or Path(f"{args.archive.stem}_libcosim.csv")
    if out.suffix.lower() != ".csv":
        parser.error(f"--out {str(out)!r} must end in .csv")
    if out.exists() and args.archive.exists() and os.path.samefile(out, args.archive):
        parser.error(f"--out {str(out)!r} is the archive it would run")
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        parser.error(f"--out {str(out)!r}: no folder {str(out.parent)!r}")
    try:
        result = run(args.archive, args.step, args.stop_time)
        write(out, result)
    except TeleopError as e:
        parser.error(str(e))
    except KeyboardInterrupt:
        print("run_in_libcosim.py: interrupted; nothing written", file=sys.stderr)
        return 130
    print(f"{args.archive}: {result['time'][-1]:g} s in libcosim; wrote {out} ({len(result)} rows)")
    return 0


def write(out, result):
    """Write the result to ``out`` whole or not at all: a CSV beside it, renamed onto it."""
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=out.parent if str(out.parent) else ".")
    os.close(fd)
    try:
        write_csv(tmp, result)
        os.replace(tmp, out)
    except BaseException:
        os.unlink(tmp)
        raise


if __name__ == "__main__":
    sys.exit(main())
