"""Parameter sweeps on Dask: many runs of one scenario, one row of metrics a run.

A sweep specification (TOML) names a scenario and the values to vary::

    scenario = "obstacle"
    engine = "fmu"                 # "python" (in process, any parameter of the FMUs), or
                                   # "batch": many runs at once as arrays (sysdesc.run.batch)
    batch_size = 250               # batch engine: runs in one batch (one Dask task)
    min_batch_size = 16            # batch engine: fewer run one by one, in process
    stop_time = 6.0                # optional: the scenario's own
    output_interval = 0.002        # the resolution the metrics are computed at [s]
    mode = "grid"                  # every combination; "list": the i-th values of all together

    [parameters]                   # optional names for parameters set together
    T = ["channel.delay"]
    b = ["master.b", "slave.b"]

    [set]                          # optional fixed values for every run
    "slave.wall_k" = 2e4

    [grid]                         # a list, or {start, stop, num} (linear) / {start, stop, num, log = true}
    T = {start = 0.0, stop = 1.0, num = 6}
    b = [1, 3, 10, 30, 100]
    step = [0.001]                 # built in: the communication step [s]

Each run is a Dask task in its own temporary folder (PythonFMU FMUs share ``sys.modules``
within a process, so workers are processes with one thread each); with engine "batch" a
task is a batch of runs with the same step and stop time. A failing run is recorded with
its error and does not stop the others (nor, in a batch, its batch); each finished run is
written at once as its own small file, and a sweep started again skips the runs it has.
Every name and value is checked against the FMUs' parameters before the first run.
"""

from __future__ import annotations

import csv
import errno
import fcntl
import hashlib
import io
import itertools
import json
import math
import multiprocessing
import numbers
import os
import re
import tempfile
import textwrap
import time
import tomllib
from collections import Counter
from concurrent.futures import CancelledError
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from fmus.parameters import CHANNEL_COUNTS, SAME_DELAY

from ..description.scenarios import SCENARIOS
from ..description.system import (COLUMNS, DEFAULT_STEP_SIZE, check_parameter_name, check_start_value,
                                  teleop_system)
from ..errors import (InputError, NotBatchable, ParameterError, SpecError, first_line, restore_signals, say,
                      take_signals)
from ..files import (atomic_files, ensure_open_files, held_folder, input_file, release_folder, strict_json,
                     writable_target)

ENGINES = ("fmu", "python", "batch")
TABLE_SUFFIXES = (".parquet", ".csv")  # a sweep's table, in any case (.CSV)
DEFAULT_BATCH_SIZE = 250            # runs in one batch of the batch engine (one Dask task)
# fewer runs than this go one by one to the in-process engine, which is faster for them:
# benchmarks/sweep_speed.py's small batches ran at 0.44–0.55 times its throughput at N = 8,
# 0.93–1.26 at 16 (free_space, with and without the packet network)
DEFAULT_MIN_BATCH_SIZE = 16
SCHEDULER_TIMEOUT = 5.0             # to reach a --scheduler before giving up [s]
IN_FLIGHT_PER_THREAD = 16           # tasks submitted ahead of the results, per worker thread
DEFAULT_OUTPUT_INTERVAL = 0.002     # the resolution the metrics are computed at [s]
BUILT_IN = {"step": None, "delay": ["channel.delay"], "delay_back": ["channel.delay_back"],
            "jitter": ["channel.jitter"], "seed": ["channel.seed"],
            # the packet network and the remedies (IMPLIED: what they need set with them)
            "send_period": ["channel.send_period"], "jitter_std": ["channel.jitter_std"],
            "correlation_time": ["channel.correlation_time"], "loss": ["channel.loss_probability"],
            "receiver": ["channel.receiver"], "playout": ["channel.playout_delay"],
            "wave_sampling": ["master.wave_sampling", "slave.wave_sampling"],
            "compensation": ["slave.drift_compensation"], "coupling": ["master.coupling", "slave.coupling"]}
# what a built-in name of the network needs to mean anything: the network on, and the model
# that reads it (a loss probability with no loss model loses nothing). [set] may choose others.
IMPLIED = {"send_period": {"channel.network": 1},
           "loss": {"channel.network": 1, "channel.loss_model": 1},                 # bernoulli
           "jitter_std": {"channel.network": 1, "channel.jitter_model": 1},         # gaussian
           "correlation_time": {"channel.network": 1, "channel.jitter_model": 3},   # ar1
           "receiver": {"channel.network": 1},
           "playout": {"channel.network": 1, "channel.receiver": 1}}                # playout
MAX_RUNS = 100_000                  # runs in one sweep, and values in one range
MAX_SPEC_BYTES = 16 * 2**20         # a specification's size: 10⁵ values take some 2 MB
METRICS = ("pos_rmse", "pos_max", "theta_rmse", "force_rmse", "drift", "drift_theta", "peak_force",
           "channel_energy_min", "energy_created", "energy_dissipated", "passive", "bounded", "delay_used",
           "delay_back_used",
           "lost", "late", "held", "zeroed", "tank_min", "wall_time")
# what a run over the packet network and with drift compensation adds to its metrics
NETWORK_COUNTS = tuple(c for c in CHANNEL_COUNTS if c != "sent")     # ("lost", "late", "held", "zeroed")
RESERVED = {"id", "error", "engine", "scenario", *METRICS}
UNGUARDED = ("a script that calls run_sweep must do so under `if __name__ == \"__main__\":` (each worker "
             "process imports the script)")
WORKER_FAILED = "worker failed"        # the start of the error of a run whose worker died
WORKERS_WAIT = 5.0                      # s a --scheduler may have no workers before the sweep says so
TEXT_COLUMNS = ("id", "error", "engine", "scenario")
# what every run that did not fail has a value of (the network's counts and the tank's least
# energy are a network's and drift compensation's only, and rows of before `zeroed` have none)
ALWAYS_METRICS = tuple(m for m in METRICS if m not in NETWORK_COUNTS and m != "tank_min")
RUN_ID = re.compile(r"[0-9a-f]{16}")      # a run's id: the first 16 hexadecimal digits of a SHA-256 (_case)
TRUTH_METRICS = ("passive", "bounded")         # True, False, or empty for a failed run
TRUTH_TEXTS = {"True": True, "False": False, "1.0": True, "0.0": False, "1": True, "0": False}
SPEC_KEYS = {"scenario", "engine", "mode", "parameters", "set", "grid", "stop_time", "output_interval", "batch_size",
             "min_batch_size"}


# -- the specification --------------------------------------------------------------------------

def _values(name, v, where):
    if isinstance(v, list):
        vals = v
    elif isinstance(v, dict):
        unknown = set(v) - {"start", "stop", "num", "log"}
        if unknown:
            raise SpecError(f"{where}: grid {name!r}: a range has start, stop, num and log, not {', '.join(sorted(unknown))}")
        if not {"start", "stop", "num"} <= set(v):
            raise SpecError(f"{where}: grid {name!r}: a range needs start, stop and num")
        for key in ("start", "stop"):
            if not _is_number(v[key]) or not math.isfinite(v[key]):
                raise SpecError(f"{where}: grid {name!r}: {key} must be a finite number, not {v[key]!r}")
        start, stop, num = float(v["start"]), float(v["stop"]), v["num"]
        if not (isinstance(num, int) and not isinstance(num, bool) and 1 <= num <= MAX_RUNS):
            raise SpecError(f"{where}: grid {name!r}: num must be a whole number from 1 to {MAX_RUNS}, not {num!r}")
        if not isinstance(v.get("log", False), bool):
            raise SpecError(f"{where}: grid {name!r}: log must be true or false, not {v['log']!r}")
        if v.get("log"):
            if start <= 0 or stop <= 0:
                raise SpecError(f"{where}: grid {name!r}: a log range needs positive ends")
            vals = list(np.geomspace(start, stop, num))
        else:
            # a span beyond a double (-1e308 to 1e308) made nan of every inner value: over the
            # halves instead, doubled back exactly (each other range as numpy has it: run ids)
            halves = not math.isfinite(stop - start)
            vals = list(np.linspace(start / 2, stop / 2, num) * 2 if halves else np.linspace(start, stop, num))
    else:
        raise SpecError(f"{where}: grid {name!r}: give a list or a {{start, stop, num}} range")
    if not vals:
        raise SpecError(f"{where}: grid {name!r} has no values")
    for x in vals:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            shown = float(x) if isinstance(x, float) else x            # nan, not np.float64(nan)
            raise SpecError(f"{where}: grid {name!r}: {shown!r} is not a finite number")
        if isinstance(x, int) and not -2**63 <= x < 2**63:       # a table's column holds 64 bits
            raise SpecError(f"{where}: grid {name!r}: {x} is beyond a 64-bit whole number; write it as "
                            f"{float(x):.6g}")
    return [float(x) if not isinstance(x, int) else x for x in vals]


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _read_toml(path) -> dict:
    where = str(path)
    try:
        input_file(path)
        with open(path, "rb") as f:
            data = f.read(MAX_SPEC_BYTES + 1)
        if len(data) > MAX_SPEC_BYTES:
            raise SpecError(f"{where}: more than {MAX_SPEC_BYTES // 2**20} MiB, too long to be a specification")
        return tomllib.loads(data.decode("utf-8"))
    except InputError as e:
        raise SpecError(str(e)) from None
    except FileNotFoundError:
        raise SpecError(f"no such file {where!r}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SpecError(f"{where}: cannot be read ({e})") from None
    except tomllib.TOMLDecodeError as e:
        raise SpecError(f"{where}: not valid TOML: {e}") from None
    except RecursionError:                # tomllib reads nested arrays by recursion
        raise SpecError(f"{where}: nested too deeply to be a specification") from None


def _choice(spec, key, choices, default, where):
    value = spec.get(key, default)
    if value not in choices:
        raise SpecError(f"{where}: {key} must be one of {', '.join(map(repr, choices))}, not {value!r}")
    return value


def _aliases(spec, where) -> dict:
    """Names for parameters set together: the built-ins and the specification's own."""
    aliases = dict(BUILT_IN)
    own = spec.get("parameters") or {}
    if not isinstance(own, dict):
        raise SpecError(f"{where}: parameters must be a table ([parameters] with a name = targets line each)")
    for name, targets in own.items():
        if name == "step":
            raise SpecError(f"{where}: parameters.step: step is the communication step, not a name for parameters; "
                            "choose another name")
        targets = [targets] if isinstance(targets, str) else targets
        if (not isinstance(targets, list) or not targets
                or not all(isinstance(t, str) and "." in t for t in targets)):
            raise SpecError(f"{where}: parameters.{name} must name COMPONENT.PARAMETER targets "
                            "(a string, or a list of them)")
        aliases[name] = list(targets)
    return aliases


def _axes(spec, aliases, where) -> dict:
    grid = spec.get("grid")
    if not grid:
        raise SpecError(f"{where}: no [grid] of values to sweep")
    if not isinstance(grid, dict):
        raise SpecError(f"{where}: grid must be a table ([grid] with a name = values line each), not {grid!r}")
    axes = {}
    for name, v in grid.items():
        if name in RESERVED:
            raise SpecError(f"{where}: grid {name!r}: the name is taken by a column of the results table")
        if name not in aliases and "." not in name:
            raise SpecError(f"{where}: grid {name!r} is neither a [parameters] name, a built-in "
                            f"({', '.join(BUILT_IN)}) nor COMPONENT.PARAMETER")
        axes[name] = _values(name, v, where)
    return axes


def _implied(axes: dict, aliases: dict, fixed: dict) -> dict:
    """[set] with what the built-in network names of the grid need (:data:`IMPLIED`), where
    [set] does not say otherwise; ar1 before gaussian when both jitter names are swept. A
    name [parameters] gives other targets is the specification's own, and needs nothing."""
    out = dict(fixed)
    for name in sorted(axes, key=lambda n: n != "correlation_time"):
        if aliases.get(name) != BUILT_IN.get(name):
            continue
        for key, value in IMPLIED.get(name, {}).items():
            out.setdefault(key, value)
    return out


def _check_targets(axes: dict, aliases: dict, fixed: dict, where) -> None:
    """Each parameter is set by one name: two names of the grid on one parameter (or a name
    of the grid on one of [set]) would give runs that are the same run, their rows merged
    under one label, or values silently overridden."""
    owner = {k: "[set]" for k in fixed}
    for name in axes:
        for target in aliases.get(name) or [name]:
            if target in owner:
                raise SpecError(f"{where}: {target} is set by both {owner[target]} and {name!r} "
                                f"(grid); set each parameter once")
            owner[target] = repr(name)


def _combinations(axes: dict, mode: str, where, aliases: dict) -> list:
    count = math.prod(len(v) for v in axes.values()) if mode == "grid" else max(len(v) for v in axes.values())
    if count > MAX_RUNS:
        shown = f"{count}" if count < 10**15 else f"{count:.3g}"
        raise SpecError(f"{where}: {shown} runs, more than the {MAX_RUNS} a sweep may hold; split it")
    if mode == "list":
        if len({len(v) for v in axes.values()}) != 1:
            raise SpecError(f"{where}: mode 'list' needs the same number of values for every name")
        combos = list(zip(*axes.values()))
    else:
        combos = list(itertools.product(*axes.values()))
    backs = ["channel.delay_back" in (aliases.get(n) or [n]) for n in axes]
    seen = {}
    for i, combo in enumerate(combos):
        # 10 and 10.0 are one run, and so is every negative delay_back (T2 = delay)
        key = tuple(SAME_DELAY if back and float(v) < 0 else float(v) for v, back in zip(combo, backs))
        if key in seen:
            shown = ", ".join(f"{n} = {v:g}" for n, v in zip(axes, combo))
            why = "; a negative delay_back is the delay itself" if any(backs) else ""
            raise SpecError(f"{where}: run {i + 1} ({shown}) is run {seen[key] + 1} again{why}; "
                            "give each value once")
        seen[key] = i
    return combos


def _case(values: dict, fixed: dict, aliases: dict, common: dict, where) -> dict:
    """One run: the parameters it sets, its step, and an id that hashes what it runs."""
    params, step = dict(fixed), DEFAULT_STEP_SIZE
    for name, value in values.items():
        if name == "step":
            if not value > 0:
                raise SpecError(f"{where}: step must be positive, not {value}")
            step = float(value)
            continue
        for target in aliases.get(name) or [name]:
            params[target] = value
    case = {**common, "step": step, "parameters": params}
    case["id"] = hashlib.sha256(json.dumps(case, sort_keys=True).encode()).hexdigest()[:16]
    case["values"] = values
    return case


def load_spec(path) -> dict:
    """Read and check a sweep specification.

    Parameters
    ----------
    path : path-like
        A TOML file (see the module's docstring).

    Returns
    -------
    dict
        ``path``, ``scenario``, ``engine``, the swept ``names`` and their ``targets``, the
        expanded ``runs``, and what every run shares: ``set`` (with the companions a built-in
        name brings), ``stop_time`` (None: the scenario's), ``output_interval``,
        ``batch_size`` and ``min_batch_size`` (the batch engine's; defaults 250 and 16), and
        ``unused_targets``, the sorted targets of the ``[parameters]`` names that are neither
        swept nor built in (still checked by :func:`check_spec`).

    Raises
    ------
    SpecError
        For a file that cannot be read or a specification that cannot be run.
    """
    if not isinstance(path, (str, os.PathLike)):       # an int would be read as a file descriptor
        raise SpecError(f"a specification is a path to a TOML file, not {type(path).__name__}")
    where = str(path)
    spec = _read_toml(path)
    unknown = set(spec) - SPEC_KEYS
    if unknown:
        raise SpecError(f"{where}: unknown {', '.join(map(repr, sorted(unknown)))}; a specification has "
                        f"{', '.join(sorted(SPEC_KEYS))}")
    scenario = _choice(spec, "scenario", tuple(SCENARIOS), None, where)
    engine = _choice(spec, "engine", ENGINES, "fmu", where)
    mode = _choice(spec, "mode", ("grid", "list"), "grid", where)
    aliases = _aliases(spec, where)
    axes = _axes(spec, aliases, where)
    fixed = spec.get("set") or {}
    if not isinstance(fixed, dict):
        raise SpecError(f"{where}: set must be a table ([set] with a COMPONENT.PARAMETER = value line each)")
    for k, v in fixed.items():
        if "." not in k:
            raise SpecError(f"{where}: set {k!r} must be COMPONENT.PARAMETER")
        if not isinstance(v, (int, float, str)):          # a TOML date, array or table is no parameter's
            raise SpecError(f"{where}: set {k!r}: {v!r} is not a number, a string or a boolean")
    _check_targets(axes, aliases, fixed, where)
    fixed = _implied(axes, aliases, fixed)
    stop = spec.get("stop_time")
    interval = spec.get("output_interval", DEFAULT_OUTPUT_INTERVAL)
    for label, v in (("stop_time", stop), ("output_interval", interval)):
        if v is not None and not (_is_number(v) and math.isfinite(v) and v > 0):
            raise SpecError(f"{where}: {label} must be a positive number, not {v!r}")
    sizes = {key: _positive_whole(spec, key, default, where) for key, default in
             (("batch_size", DEFAULT_BATCH_SIZE), ("min_batch_size", DEFAULT_MIN_BATCH_SIZE))}
    common = {"scenario": scenario, "engine": engine, "stop_time": stop, "output_interval": interval}
    runs = [_case(dict(zip(axes, combo)), fixed, aliases, common, where)
            for combo in _combinations(axes, mode, where, aliases)]
    unused = sorted({t for name, targets in aliases.items() if name not in axes and name not in BUILT_IN
                     for t in targets})
    return {"path": where, "scenario": scenario, "engine": engine, "names": list(axes), "runs": runs,
            **sizes, "unused_targets": unused, "set": fixed, "stop_time": stop,
            "output_interval": interval, "targets": {name: aliases.get(name, [name]) for name in axes}}


def _positive_whole(spec: dict, key: str, default: int, where) -> int:
    value = spec.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise SpecError(f"{where}: {key} must be a positive whole number, not {value!r}")
    return value


def check_spec(spec: dict, fmus: dict | None = None) -> None:
    """Check every parameter name and value of every run against the FMUs' modelDescription,
    before any run starts.

    Parameters
    ----------
    spec : dict
        From :func:`load_spec`.
    fmus : dict, optional
        ``MasterSide``, ``SlaveSide``, ``Channel`` → FMU file, to check against their
        modelDescription; without it the FMU engine's are built, and the other engines
        check against the parameter table the FMUs are made from (``fmus.parameters``).

    Raises
    ------
    SpecError
        Naming the specification, the parameter and what is wrong with it.
    """
    if fmus is None and spec["engine"] == "fmu":
        from fmus.build import build_fmus, fmu_dir
        fmus = build_fmus(fmu_dir())
    system = teleop_system(spec["scenario"], fmus)
    _check_steps(spec)
    for key in spec.get("unused_targets", ()):     # a [parameters] name the grid leaves out
        try:
            check_parameter_name(system, key)
        except ParameterError as e:
            raise SpecError(f"{spec['path']}: [parameters]: {e}") from None
    checked = set()
    for case in spec["runs"]:
        for key, value in case["parameters"].items():
            if (key, repr(value)) in checked:
                continue
            try:
                _check_typed(system, key, value)
                check_start_value(system, key, value)
            except ParameterError as e:
                raise SpecError(f"{spec['path']}: {e}") from None
            checked.add((key, repr(value)))


def _check_typed(system, key: str, value) -> None:
    """TOML types its values: a string is a value only for a String parameter (the command
    line's ``--set`` gives text, and converts it; a specification says what it means)."""
    if isinstance(value, str):
        kind = check_parameter_name(system, key)[2].type
        if kind != "String":
            article = "an" if kind[0] in "AEIOU" else "a"
            raise ParameterError(f"{key} is {article} {kind}; {value!r} is a string (write it without quotes)")


def _check_steps(spec: dict) -> None:
    """Each step of the runs against the stop time and output interval, as a run checks them
    (a whole number of steps between rows, no more steps than the limit), once per step."""
    from ..run.scaffold import MAX_STEPS, number_of_steps, recording_stride
    for step, stop, interval in sorted({(c["step"], c["stop_time"], c["output_interval"]) for c in spec["runs"]},
                                       key=repr):
        stop = SCENARIOS[spec["scenario"]].stop_time if stop is None else stop
        try:
            recording_stride(interval, step)
        except InputError as e:
            raise SpecError(f"{spec['path']}: {e}") from None
        if number_of_steps(stop, step) > MAX_STEPS:
            raise SpecError(f"{spec['path']}: a step of {step:g} s to {stop:g} s is more than the limit of "
                            f"{MAX_STEPS:.3g} steps a run")


# -- one run ------------------------------------------------------------------------------------

def metrics(r) -> dict:
    """The metrics teleoperation papers report, from a result with the columns of docs/model.md §11.

    With T the end-to-end delay the run had to the slave (T₁, the median of
    channel.delay_to_slave past its first zeros, plus what the connections add: an archive's
    transport delays, and under Gauss–Seidel a step less on each connection run after its
    source):
    pos_rmse / pos_max: |p_slave(t) − p_master(t − T)| in the plane [m], RMS and maximum over
    t ≥ T; theta_rmse: the same for the orientation [rad]; force_rmse: RMS of
    |F_env(t) + F_op(t − T)| [N], the environment's force against the operator's, delayed;
    drift / drift_theta: |p_master − p_slave| and |θ_master − θ_slave| at the end [m, rad];
    peak_force: max |F_env| [N]; channel_energy_min: the least energy in transit [J];
    energy_created: max over t of stored + in transit + dissipated − work of operator and
    environment [J] (``sysdesc.run.engine.energy_created``: 0 at t₀, ≤ 0 up to the
    integrator's and the sampling's error for a passive system); energy_dissipated: in both
    sides' dampers by the end [J]; passive: the channel never below 0 (−1e-12 × (1 J + the
    work done), rounding) and the energy created within 1 % of (1 J + the work done);
    bounded: everything finite and the stored energy within 1000 × (1 J + the work done);
    delay_used, delay_back_used: T and the same back to the master (T₂) [s]; lost, late,
    held, zeroed: the packet network's counts at the end, both directions summed (None
    without the network's columns); tank_min: the least energy in the slave's tank [J]
    (None without drift compensation).
    """
    from ..run.engine import energy_created, energy_in_transit
    from ..run.results import Result
    from ..run.scaffold import exchange_seconds
    if not isinstance(r, Result):
        raise InputError(f"metrics needs a Result (run_python, simulate, read_result), not {type(r).__name__}")
    missing = [c for c in COLUMNS if c not in r.names]
    if missing:
        raise InputError(f"metrics needs a teleoperator's result; this one has no {missing[0]!r} "
                         f"(docs/model.md §11)")
    t = r["time"]
    # the channel's count, and what the connections add end to end: their transport delays,
    # and a step less each under Gauss–Seidel (nothing for the teleoperator under Jacobi)
    shift = exchange_seconds(r.meta)
    T, T2 = (max(0.0, _delay_used(r[f"channel.delay_to_{way}"]) + shift.get(way, 0.0)) for way in ("slave", "master"))
    late = t >= t[0] + T
    if not late.any():
        late = np.ones_like(t, dtype=bool)
    back = t[late] - T

    def delayed(col):
        return np.interp(back, t, r[col])

    pos = np.hypot(r["slave.ee_x"][late] - delayed("master.ee_x"), r["slave.ee_y"][late] - delayed("master.ee_y"))
    theta = r["slave.ee_theta"][late] - delayed("master.ee_theta")
    force = np.hypot(r["slave.env_fx"][late] + delayed("master.op_fx"), r["slave.env_fy"][late] + delayed("master.op_fy"))
    stored = r["master.energy_stored"] + r["slave.energy_stored"]
    channel = energy_in_transit(r)
    created = energy_created(r)
    scale = 1.0 + float(np.max(np.abs(r["master.work_op"])) + np.max(np.abs(r["slave.work_env"])))
    ch_min = float(np.min(channel))
    finite = bool(np.all(np.isfinite(r.data)))
    return {
        "pos_rmse": float(np.sqrt(np.mean(pos ** 2))), "pos_max": float(np.max(pos)),
        "theta_rmse": float(np.sqrt(np.mean(theta ** 2))), "force_rmse": float(np.sqrt(np.mean(force ** 2))),
        "drift": float(np.hypot(r["master.ee_x"][-1] - r["slave.ee_x"][-1], r["master.ee_y"][-1] - r["slave.ee_y"][-1])),
        "drift_theta": float(abs(r["master.ee_theta"][-1] - r["slave.ee_theta"][-1])),
        "peak_force": float(np.max(np.hypot(r["slave.env_fx"], r["slave.env_fy"]))),
        "channel_energy_min": ch_min, "energy_created": float(np.max(created)),
        "energy_dissipated": float(r["master.energy_dissipated"][-1] + r["slave.energy_dissipated"][-1]),
        "passive": bool(ch_min >= -1e-12 * scale and np.max(created) <= 1e-2 * scale),
        "bounded": bool(finite and np.max(stored) <= 1e3 * scale),
        "delay_used": T, "delay_back_used": T2, **_network_metrics(r),
    }


def _delay_used(delays) -> float:
    """The delay a run had one way [s]: the median of the delays its waves arrived with (0
    before the first arrived)."""
    return float(np.median(delays[delays > 0])) if np.any(delays > 0) else 0.0


def _network_metrics(r) -> dict:
    """Packets lost and late, and steps held or zeroed, both directions, at the end (the packet
    network); the least energy in the slave's tank [J] (drift compensation); None without."""
    out = {}
    for count in NETWORK_COUNTS:
        cols = [f"channel.{count}_to_{d}" for d in ("slave", "master")]
        out[count] = float(sum(r[c][-1] for c in cols)) if all(c in r.names for c in cols) else None
    out["tank_min"] = float(np.min(r["slave.tank_energy"])) if "slave.tank_energy" in r.names else None
    return out


def run_case(case: dict) -> dict:
    """Run one case of a sweep in its own temporary folder and return its row: the values
    swept, the metrics, the wall time, and the error if it failed."""
    engine = case.get("ran_on", case["engine"])
    if "handed_over" in case:
        engine += f" (handed over: {case['handed_over']})"
    row = {"id": case["id"], **case["values"], "error": "", "engine": engine, "scenario": case["scenario"]}
    start = time.perf_counter()
    try:
        work, lock = held_folder("teleop_run_")
        try:
            result = _simulate_case(case, work)
        finally:
            release_folder(work, lock)
        row.update(metrics(result))
    except Exception as e:      # recorded, not raised: one failing run must not stop a sweep
        row.update({m: None for m in METRICS})
        _failed(row, e)
    row["wall_time"] = time.perf_counter() - start
    return row


def _failed(row: dict, error) -> None:
    row.update({m: None for m in METRICS})
    row["error"] = (str(error).splitlines() or [type(error).__name__])[0]
    row["bounded"] = False if "finite" in row["error"] else None


def run_batch_cases(cases: list) -> list:
    """Run cases of one scenario with the same step, stop time and output interval as one
    batch of the batched engine; return their rows (as :func:`run_case` does), each with
    the metrics of its own run. A case that fails fails its own row; a batch that cannot run
    as a whole (it would not fit in memory) is run in halves, and so on, so that only the
    cases that cannot run alone fail their rows, saying why."""
    start = time.perf_counter()
    outcomes = _batch_outcomes(cases)
    wall = (time.perf_counter() - start) / len(cases)
    rows = []
    for case, outcome in zip(cases, outcomes):
        row = {"id": case["id"], **case["values"], "error": "", "engine": "batch", "scenario": case["scenario"]}
        try:
            if isinstance(outcome, Exception):
                raise outcome
            row.update(metrics(outcome))
        except Exception as e:      # recorded, not raised: one failing case must not stop the batch
            _failed(row, e)
        row["wall_time"] = wall     # the batch's, shared out
        rows.append(row)
    return rows


def _batch_outcomes(cases: list) -> list:
    """run_batch's outcomes of ``cases``; a refusal of them together (one case's delay as long
    as an hour's run sized every lane's ring) splits them in halves, down to the case alone."""
    from ..run.batch import run_batch
    first = cases[0]
    try:
        return run_batch(first["scenario"], [c["parameters"] for c in cases], step_size=first["step"],
                         stop_time=first["stop_time"], output_interval=first["output_interval"])
    except InputError as e:
        if len(cases) == 1:
            return [e]
        half = len(cases) // 2
        return _batch_outcomes(cases[:half]) + _batch_outcomes(cases[half:])


def plan_tasks(cases: list, batch_size: int, workers: int, min_batch_size: int) -> list:
    """The Dask tasks of a sweep: ``(function, argument)`` pairs. Batch-engine cases go in
    batches that run as one (the same step, stop time and output interval, substeps, kinds
    of model and remedies), of at most ``batch_size`` and of no more than an equal share of
    the batched cases per worker; the cases of a batch smaller than ``min_batch_size`` run
    one by one on the in-process engine, the same numbers sooner, and their rows say so; a
    case the batched engine cannot run is handed to the FMU engine, alone, and its row says
    so; a case no engine can run fails its row on the batch engine, saying why."""
    from ..run.batch import batch_key, case_physics
    tasks, groups = [], {}
    for case in cases:
        if case["engine"] != "batch":
            tasks.append((run_case, case))
            continue
        try:
            physics = case_physics(case["scenario"], case["parameters"], case["step"])
        except NotBatchable as e:
            tasks.append((run_case, {**case, "ran_on": "fmu", "handed_over": str(e)}))
            continue
        except ParameterError as e:
            # what no engine runs (power coupling with drift compensation): its row fails
            # here, saying why, as it would on any engine
            tasks.append((run_case, {**case, "refused": str(e)}))
            continue
        # a task holds cases that run as one batch: the same step, stop time and output
        # interval, and the same substeps, kinds of model and remedies
        key = (case["step"], case["stop_time"], case["output_interval"], batch_key(physics))
        groups.setdefault(key, []).append(case)
    batched = sum(len(g) for g in groups.values())
    size = max(1, min(batch_size, math.ceil(batched / max(1, workers))))
    for group in groups.values():
        for part in (group[i:i + size] for i in range(0, len(group), size)):
            if len(part) >= min_batch_size:
                tasks.append((run_batch_cases, part))
                continue
            why = f"a batch of {len(part)}, under min_batch_size = {min_batch_size}, runs faster one by one in process"
            tasks += [(run_case, {**case, "ran_on": "python", "handed_over": why}) for case in part]
    return tasks


def _simulate_case(case, work):
    if "refused" in case:
        raise ParameterError(case["refused"])
    from ..run.engine import run_python
    options = dict(step_size=case["step"], stop_time=case["stop_time"], output_interval=case["output_interval"],
                   start_values=case["parameters"])
    if case.get("ran_on", case["engine"]) == "python":
        return run_python(case["scenario"], **options)
    from fmus.build import build_fmus, fmu_dir

    from ..description.system import teleop_system
    from ..run.orchestrator import simulate
    return simulate(teleop_system(case["scenario"], build_fmus(fmu_dir())), workdir=work, **options)


# -- the table ----------------------------------------------------------------------------------

def is_csv(out: Path) -> bool:
    """Whether a sweep's table ``out`` is a CSV (``.csv``, in any case) rather than Parquet."""
    return out.suffix.lower() == ".csv"


def table_file(out: str | os.PathLike) -> Path:
    """The table a sweep's ``out`` names: ``out``, or what its symbolic links name, so that
    two sweeps on one table by two names share its lock, its runs and its record."""
    return Path(os.path.realpath(out)) if os.path.islink(out) else Path(out)


def parts_folder(out: str | os.PathLike) -> Path:
    """The folder beside the table ``out`` that holds a sweep's finished runs until the table
    is written."""
    out = table_file(out)
    return out.with_name(out.name + ".parts")


def _read_parts(parts: Path) -> tuple[list, list]:
    """The rows in a sweep's ``.parts`` folder, and the files that hold none (truncated,
    empty, not a row): those runs are done again."""
    rows, bad = [], []
    for p in sorted(parts.glob("*.json")):
        if not p.is_file():               # a folder, or a FIFO whose read would wait for ever: no row
            continue
        try:
            row = json.loads(p.read_text())
            if not isinstance(row, dict) or row.get("id") != p.stem or not _row_fields_fit(row):
                raise ValueError("not a row of this sweep")
            rows.append(row)
        except (OSError, ValueError, RecursionError):
            bad.append(p)
    return rows, bad


def _row_fields_fit(row: dict) -> bool:
    """Whether a row's fields are of the kinds a run writes (the text fields text, the
    metrics numbers, true/false or empty, the rest numbers): an edited row that is not
    would stop the table from being written, every time. A row without its id, error and
    engine is none a run wrote (one of only an id passed for a run with no error)."""
    if not {"id", "error", "engine"} <= row.keys():
        return False
    for key, value in row.items():
        if key in TEXT_COLUMNS:
            if not isinstance(value, str):
                return False
        elif value is not None and not (isinstance(value, (int, float)) and -2**63 <= value < 2**63 or
                                        isinstance(value, float)):
            return False
    return True


AS_OUT = "; as --out, remove it or choose another"     # what to do with a table that is no sweep's


def load_results(out, unreadable: list | None = None, *, advice: str = AS_OUT, damaged: list | None = None,
                 ids: bool = True):
    """The rows a sweep has so far: its table and the runs finished since it was written.

    Parameters
    ----------
    out : path-like
        The table, ``.parquet`` or ``.csv``.
    unreadable : list, optional
        Filled with the part files that could not be read (their runs count as not done).
    advice : str
        Appended to the error for a file that is no sweep's table (by default, what to do
        with it as a sweep's ``--out``).
    damaged : list, optional
        When given, the table's rows that no run wrote whole are left out (their runs count
        as not done), and filled with where each is and why (``line 17 (cut short ...)``).
    ids : bool
        With ``damaged``, whether a row whose id is not a run's (16 hexadecimal digits) is
        damaged too: a sweep that resumes needs them, a heat map does not.

    Returns
    -------
    pandas.DataFrame

    Raises
    ------
    SpecError
        When ``out`` exists but is not a table of results.
    """
    import pandas as pd
    out = Path(out)
    frames = [_read_table(out, advice, damaged, ids)] if out.is_file() else []
    parts = parts_folder(out)
    if parts.is_dir():
        rows, bad = _read_parts(parts)
        if unreadable is not None:
            unreadable.extend(bad)
        if rows:
            frames.append(pd.DataFrame(rows))
    if not frames:
        return pd.DataFrame()
    table = pd.concat(frames, ignore_index=True)
    if "error" in table:
        table["error"] = table["error"].astype(object).where(table["error"].notna(), "").astype(str)
    return table.drop_duplicates("id", keep="last").reset_index(drop=True)


def _read_table(out: Path, advice: str, damaged: list | None = None, ids: bool = True):
    """The table of a sweep written before; SpecError when ``out`` holds something else (a
    file without the column 'id' is no sweep's, even with no rows: it is not replaced). With
    ``damaged``, its rows that no run wrote whole are left out and described there."""
    import pandas as pd
    try:
        if not is_csv(out):
            table, places = pd.read_parquet(out), None
        else:
            table, places = _read_csv(out, damaged, ids)
    except Exception as e:
        raise SpecError(f"{out}: not a table of results ({type(e).__name__}){advice}") from None
    if "id" not in table:
        raise SpecError(f"{out}: not a table of sweep results (no column 'id'; a result of `teleop run` is drawn by "
                        f"`teleop plot`){advice}")
    if damaged is not None:
        table = _finished_rows(table, places or [f"row {i + 1}" for i in range(len(table))], damaged, ids)
    return table


def _read_csv(out: Path, damaged: list | None, ids: bool = True):
    """A CSV table, and the line each of its rows starts on when ``damaged`` is given (the
    rows of other numbers of fields than the header, and a last line cut short, left out)."""
    import pandas as pd
    with open(out, encoding="utf-8-sig", newline="") as f:       # pandas too passes over a BOM
        text = f.read()
    lines = None
    if damaged is not None:
        text, lines = _whole_rows(text, damaged, ids)
    # the text and true/false columns as written: inferred, ids of digits and an 'e' were
    # numbers, and true/false columns blank so far (a failed run) floats, 1.0 after a resume
    table = pd.read_csv(io.StringIO(text), keep_default_na=False, na_values=[""],
                        dtype={c: str for c in (*TEXT_COLUMNS, *TRUTH_METRICS)})
    for c in TRUTH_METRICS:
        if c in table:
            # and 1.0/0.0, as a resume before this read wrote them
            table[c] = table[c].map(TRUTH_TEXTS).astype(object)
            table[c] = table[c].where(table[c].notna(), None)
    return table, lines


def _csv_records(text: str):
    """A CSV's records that are not blank lines (pandas passes over those), each with the line
    it starts on (a quoted field may span lines)."""
    reader = csv.reader(io.StringIO(text, newline=""))
    start = 1
    for record in reader:
        if record:
            yield start, record
        start = reader.line_num + 1


def _whole_rows(text: str, damaged: list, ids: bool = True) -> tuple[str, list]:
    """The CSV ``text`` with its header and whole rows only, and where each row is; a row of
    more or fewer fields than the header, or of no run's id, is described in ``damaged``, and
    so is the last line when it has no newline: pandas ends every line it writes with one, so
    that is a file cut short (its last number may have lost digits, and read as a number still).
    ``ids`` False: an id that is no run's is no damage."""
    records = list(_csv_records(text))
    cut = records[-1][0] if records and not text.endswith(("\n", "\r")) else None
    header = records[0][1] if records else []
    column = header.index("id") if "id" in header else None
    kept = io.StringIO()
    writer = csv.writer(kept, lineterminator="\n")
    places = []
    for i, (line, record) in enumerate(records):
        why = ["cut short: no newline at its end"] if line == cut and i else []
        if i and len(record) != len(header):
            why.append(f"{len(record)} fields, the header {len(header)}")
        if i and column is not None and ids:
            why += filter(None, [_id_fault(record[column] if column < len(record) else None)])
        if why:
            damaged.append(f"line {line} ({'; '.join(why)})")
            continue
        writer.writerow(record)
        places += [f"line {line}"] if i else []
    return kept.getvalue(), places


def _finished_rows(table, places: list, damaged: list, ids: bool = True):
    """``table`` without the rows of no run's id, and of a run with no error that lack what
    every such run has (its engine, its scenario, :data:`ALWAYS_METRICS`), each described in
    ``damaged`` at its place in ``places`` (one a row); ``ids`` False: the ids are not checked."""
    import pandas as pd
    failed = table["error"].fillna("").astype(str) != "" if "error" in table else pd.Series(False, table.index)
    needed = [c for c in ("engine", "scenario", *ALWAYS_METRICS) if c in table]
    missing = table[needed].isna().to_numpy(dtype=bool) & ~failed.to_numpy(dtype=bool)[:, None]
    faults = [_id_fault(v) if ids else None for v in table["id"]]
    bad = missing.any(axis=1) | np.array([f is not None for f in faults], dtype=bool)
    for i in np.flatnonzero(bad):
        gone = [c for c, m in zip(needed, missing[i]) if m]
        why = [faults[i]] if faults[i] else []
        why += [f"a run with no error and no {', '.join(gone)}"] if gone else []
        damaged.append(f"{places[i]} ({'; '.join(why)})")
    return table[~bad].reset_index(drop=True)


def _id_fault(value) -> str | None:
    """Why ``value`` is no run's id (of this specification or another), or None when it is one's."""
    if isinstance(value, str) and RUN_ID.fullmatch(value):
        return None
    if not isinstance(value, str) or not value:
        return "no id"
    return f"id {value!r} is not 16 hexadecimal digits, as a run's is"


def _where(out: Path, parts: Path, ids: set) -> str:
    """Where the first of ``ids`` is that a sweep read: its line of a CSV table, its row of
    Parquet, or its file in the parts folder; and how many more there are."""
    import pandas as pd
    more = f", and {len(ids) - 1} more" if len(ids) > 1 else ""
    if out.is_file() and is_csv(out):
        with open(out, encoding="utf-8-sig", newline="") as f:
            records = _csv_records(f.read())
        column = next(records)[1].index("id")         # read as a table already: it has one
        for line, record in records:
            if column < len(record) and record[column] in ids:
                return f"line {line}: id {record[column]}{more}"
    elif out.is_file():
        for i, ident in enumerate(pd.read_parquet(out, columns=["id"])["id"]):
            if ident in ids:
                return f"row {i + 1}: id {ident}{more}"
    return f"{parts / min(ids)}.json{more}"


def _check_out(out: Path) -> None:
    """What would stop the table being written, found before the first run: a folder or a
    device in its place (a file that is no sweep's table is found as the runs done are read)."""
    try:
        writable_target(out)
        writable_target(record_path(out))
    except InputError as e:
        raise SpecError(f"--out: {e}") from None


def record_path(out) -> Path:
    """The JSON beside a sweep's table that says what every run shared: ``OUT.json`` after
    the table's whole name (``r.parquet.json``), so that no run's ``r.json`` is taken."""
    out = table_file(out)
    return out.with_name(out.name + ".json")


def _record(spec: dict, table) -> dict:
    """What the table's rows do not say: the settings every run shared, what each swept name
    sets, and the versions run on."""
    from ..run.scaffold import versions
    stop = spec["stop_time"] if spec["stop_time"] is not None else SCENARIOS[spec["scenario"]].stop_time
    return {"specification": spec["path"], "scenario": spec["scenario"], "engine": spec["engine"],
            "swept": spec["targets"], "set": spec["set"], "stop_time": stop,
            "output_interval": spec["output_interval"], "runs": len(spec["runs"]), "rows": len(table),
            "versions": versions(spec["engine"] == "fmu")}


def _write_part(parts: Path, row: dict):
    # a stray temporary file among the rows is removed when the rows are read back (resume)
    with atomic_files(parts / f"{row['id']}.json", clean=False, durable=False) as (tmp,):
        Path(tmp).write_text(json.dumps(strict_json(row), sort_keys=True, allow_nan=False))


def _write_table(out: Path, table, record: dict):
    with atomic_files(record_path(out), out) as (meta, tmp):
        Path(meta).write_text(json.dumps(strict_json(record), indent=1, allow_nan=False) + "\n")
        if is_csv(out):
            table.to_csv(tmp, index=False)
        else:
            table.to_parquet(tmp, index=False)


def run_sweep(spec_path, out, scheduler: str | None = None, workers: int = 2, progress: bool = True) -> dict:
    """Run every case of a specification that ``out`` does not hold yet.

    Parameters
    ----------
    spec_path : path-like
        The TOML specification.
    out : path-like
        The table of results, ``.parquet`` or ``.csv``; finished runs go beside it, in
        ``OUT.parts/``, until the table is written.
    scheduler : str, optional
        The address of a running Dask scheduler (a LocalCluster by default).
    workers : int
        Worker processes of the LocalCluster.
    progress : bool
        Draw a progress bar on stderr when it is a terminal.

    Returns
    -------
    dict
        ``runs``, ``ran``, ``skipped``, ``failed`` (how many rows of the table hold an
        error), ``failures`` (the swept values of each), ``handed_over`` (how many
        batch-engine runs each other engine ran instead, ``{"fmu": 1, "python": 12}``),
        the ``table`` written, its rows in the order of the grid, ``redone`` (the ids of the
        part files that could not be read) and ``damaged`` (where each row of the table no
        run wrote whole was, and why: it is left out, its run done again).

    Raises
    ------
    SpecError
        For a specification that cannot be run (every name and value is checked before
        the first run), an output folder that does not exist, an ``out`` another sweep is
        writing, or a scheduler that does not answer.
    """
    if getattr(multiprocessing.current_process(), "_inheriting", False):
        # a worker re-importing a script that calls run_sweep at its top level: multiprocessing
        # marks the process so while it imports the parent's main module (its own check of
        # this, for Process.start, reads the same mark)
        raise SpecError(f"run_sweep was called in a process the sweep started; {UNGUARDED}")
    if isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or workers < 1:
        raise SpecError(f"workers must be a positive whole number, not {workers!r}")
    workers = int(workers)
    if scheduler is not None and not (isinstance(scheduler, str) and scheduler.strip()):
        raise SpecError(f"--scheduler {scheduler!r} names no scheduler (leave it out for a LocalCluster)")
    if not isinstance(out, (str, os.PathLike)):
        raise SpecError(f"out must be a path, not {type(out).__name__}")
    if Path(out).suffix.lower() not in TABLE_SUFFIXES:
        raise SpecError(f"--out: {str(out)!r} must end in .parquet or .csv")
    spec = load_spec(spec_path)
    out = table_file(out)
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise SpecError(f"--out: folder {str(folder)!r} does not exist")
    check_spec(spec)
    _check_out(out)
    parts = parts_folder(out)
    try:
        parts.mkdir(exist_ok=True)
    except OSError as e:
        raise SpecError(f"--out {out}: its folder of finished runs, {parts}, cannot be made ({e.strerror or e})") from None
    try:
        with _locked(parts, out):
            todo, redone, damaged = _todo(spec, out, parts)
            tasks = plan_tasks(todo, spec["batch_size"], workers, spec["min_batch_size"])
            if any(fn is run_case and c.get("ran_on", c["engine"]) == "fmu" for fn, c in tasks):
                from fmus.build import build_fmus, fmu_dir
                build_fmus(fmu_dir())           # once, before the workers look for them
            if tasks:
                _run_on_dask(tasks, len(todo), parts, scheduler, workers, progress)
            table = _finish_table(spec, out)
            for p in parts.glob("*.json"):
                if not p.is_dir():        # read as no row (_read_parts), and no row's to remove
                    p.unlink()
    finally:
        _remove_if_empty(parts)
    failed = table[table["error"] != ""] if "error" in table else table.iloc[:0]
    return {"runs": len(spec["runs"]), "ran": len(todo), "skipped": len(spec["runs"]) - len(todo),
            "failed": len(failed), "failures": [{n: row[n] for n in spec["names"] if n in row} for _, row
                                                 in failed.iterrows()],
            "handed_over": dict(Counter(c["ran_on"] for fn, c in tasks if "handed_over" in c)), "table": str(out),
            "redone": redone, "damaged": damaged}


def _remove_if_empty(parts: Path) -> None:
    """The finished runs stay for the next attempt to resume from; an empty folder goes,
    unless a sweep on the same table has removed it meanwhile, or put its lock in it."""
    try:
        if not any(parts.iterdir()):
            parts.rmdir()
    except FileNotFoundError:
        pass
    except OSError as e:
        if e.errno != errno.ENOTEMPTY:
            raise


@contextmanager
def _locked(parts: Path, out: Path):
    """Hold the sweep's ``.parts`` folder for this process: a second sweep on the same
    ``out`` is refused at once instead of writing the same rows."""
    lock = parts / ".lock"
    fd = _hold(lock, out)
    try:
        yield
    finally:
        # unlinked while still held, so that a sweep that locks this file after it is let go
        # finds it no longer the lock (_hold), rather than holding it beside the next one's
        lock.unlink(missing_ok=True)
        os.close(fd)


def _hold(lock: Path, out: Path) -> int:
    """A descriptor of ``lock`` that this process holds (flock), or SpecError when another
    sweep does. A file locked once the sweep before let it go may be unlinked already (and
    another made in its place, held by a third): it is opened again until the file locked is
    the file at ``lock``."""
    while True:
        try:
            fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
        except FileNotFoundError:       # a sweep on the same table finished and removed the folder
            lock.parent.mkdir(exist_ok=True)
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise SpecError(f"--out {out}: in use by another sweep (it holds {lock}); wait for it "
                            "or choose another --out") from None
        held = os.fstat(fd)
        try:
            there = os.stat(lock)
        except FileNotFoundError:
            there = None
        if there is not None and (there.st_dev, there.st_ino) == (held.st_dev, held.st_ino):
            return fd
        os.close(fd)


def _todo(spec: dict, out: Path, parts: Path):
    """The runs ``out`` and its parts do not hold yet, the unreadable parts removed, and the
    damaged rows of the table (left out of it when it is written)."""
    for stray in parts.glob(".*.tmp"):          # left by a run killed while writing its row
        stray.unlink(missing_ok=True)
    unreadable, damaged = [], []
    done = load_results(out, unreadable, damaged=damaged)
    for p in unreadable:
        p.unlink(missing_ok=True)
    have = set(done["id"]) if "id" in done else set()
    if have and "energy_dissipated" not in done:
        # rows of before it: their energy_created left out the dissipated energy (0 whenever
        # the created was less), and a table of both definitions would compare neither
        raise SpecError(f"--out {out}: its rows were written before energy_created counted the energy "
                        "dissipated; choose another --out, or remove it and its .parts folder to run them again")
    foreign = have - {c["id"] for c in spec["runs"]}
    if foreign:
        raise SpecError(f"--out {out}: holds {len(foreign)} runs this specification does not have "
                        f"({_where(out, parts, foreign)}; of an earlier version of it?); choose another --out, "
                        "or remove it and its .parts folder")
    if have and "error" in done:
        # a run whose worker died (killed for its memory, say) failed for the cluster, not for
        # what it runs: it is run again, and its new row replaces the old
        have -= set(done["id"][done["error"].str.startswith(WORKER_FAILED)])
    return [c for c in spec["runs"] if c["id"] not in have], [p.stem for p in unreadable], damaged


def _finish_table(spec: dict, out: Path):
    """Fold the parts into the table, its rows in grid order, and write it (without its
    damaged rows, which :func:`_todo` named and ran again)."""
    table = load_results(out, damaged=[])
    if len(table):
        order = {c["id"]: i for i, c in enumerate(spec["runs"])}
        # sorted by a key, not a column: a swept name may be any name the table has not
        table = table.sort_values("id", key=lambda ids: ids.map(order), kind="stable").reset_index(drop=True)
        # a run's id hashes what it runs, not the names it is swept under: rows of a
        # specification that named its axes otherwise take this one's names and values
        values = {c["id"]: c["values"] for c in spec["runs"]}
        for name in spec["names"]:
            table[name] = [values[i][name] for i in table["id"]]
        table = table.drop(columns=[c for c in table.columns if c not in RESERVED and c not in spec["names"]])
        first = ["id"] + [n for n in spec["names"] if n in table] + [m for m in METRICS if m in table] + ["error"]
        table = table[first + [c for c in table.columns if c not in first]]
        _write_table(out, table, _record(spec, table))
    return table


def _client(scheduler, workers: int):
    """A Dask client, and the LocalCluster it owns (None for a --scheduler)."""
    from dask.distributed import Client
    if scheduler:
        client = _connect(Client, scheduler)
        # as a LocalCluster's are silenced: a lost scheduler is the sweep's one line, not the
        # client's traceback of each attempt to reconnect
        _quiet_dask()
        try:
            client.wait_for_workers(1, timeout=WORKERS_WAIT)
        except TimeoutError:            # the sweep waits for them: a word, not a silence
            say(f"teleop: warning: the scheduler at {scheduler} has no workers; the sweep waits for one "
                "(Ctrl-C ends it, keeping the runs finished)")
        except BaseException:
            client.close()
            raise
        return client, None
    cluster = client = None
    try:
        with _signals_held():
            cluster = _local_cluster(workers)
            client = Client(cluster)
    except BaseException:
        # a SIGTERM noted while the cluster started is raised here, once it is whole
        if client is not None:
            client.close()
        if cluster is not None:
            _close_cluster(cluster)
        raise
    return client, cluster


@contextmanager
def _signals_held():
    """The signals while a LocalCluster starts. Ctrl-C is ignored: the workers inherit that (a
    terminal's Ctrl-C reaches the whole process group, and each worker printed its
    KeyboardInterrupt; the sweep alone takes it, and closing the cluster ends them), so one
    pressed in the second or two of the start is not seen (blocking it instead does not hold
    it: a thread this process does not own, OpenBLAS's, takes it and drops it). SIGTERM and
    SIGHUP are noted and raised once the cluster is whole: raised inside Dask's start, they
    left it half made, and Dask's exit printed its tracebacks. In the main thread only (the
    others cannot take signals); one the process ignores stays ignored."""
    import signal
    noted = []
    previous = take_signals((signal.SIGTERM, signal.SIGHUP), lambda signum, frame: noted.append(signum))
    previous.update(take_signals((signal.SIGINT,), signal.SIG_IGN))
    try:
        yield
    finally:
        restore_signals(previous)
        for s in dict.fromkeys(noted):
            signal.raise_signal(s)


def _local_cluster(workers: int):
    """A LocalCluster of ``workers`` single-threaded processes, its scratch space its own."""
    ensure_open_files()         # with too few, the cluster spun logging EMFILE, deaf to signals
    from dask.distributed import LocalCluster
    import logging
    import warnings
    # nor do the workers warn of each task an interrupt cancels, nor log as errors the
    # heartbeat that the close cuts short (thirty lines of CommClosedError after a SIGHUP):
    # a failed run is its row's error, a lost worker the sweep's; and the scheduler's HTTP
    # server (no dashboard) takes another port than a busy 8787 without saying so in four lines
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Port .* is already in use", category=UserWarning)
        # the workers' scratch space in a folder of the sweep's own, removed with the cluster
        # (Dask's default, $TMPDIR/dask-scratch-space, keeps its lock files for good), where
        # PythonFMU can load from, so that the FMU runs' folders are in it too (elsewhere they
        # went to /tmp, which a SIGTERM to the sweep's process group left them in)
        from ..run.orchestrator import work_folder
        try:
            scratch, lock = work_folder(prefix="teleop_dask_")
        except InputError:              # no such folder: only an FMU run needs one, and says so
            scratch, lock = held_folder("teleop_dask_")
        import dask
        try:
            # the nannies take theirs from the configuration, the workers from the argument
            with dask.config.set({"temporary-directory": scratch}):
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.CRITICAL,
                                       local_directory=scratch)
        except BaseException as e:
            release_folder(scratch, lock)
            if isinstance(e, RuntimeError) and "failed to start" in str(e):
                # a worker that died importing the caller's script (see run_sweep): said there
                raise SpecError(f"the sweep's workers did not start ({first_line(e)}); {UNGUARDED}") from None
            raise
    cluster.teleop_scratch, cluster.teleop_scratch_lock = scratch, lock
    return cluster


def _close_cluster(cluster) -> None:
    """Close a cluster of :func:`_local_cluster` and remove its scratch space."""
    try:
        cluster.close()
    finally:
        release_folder(cluster.teleop_scratch, cluster.teleop_scratch_lock)


def _connect(Client, scheduler: str):
    """A client of the scheduler at ``scheduler``, or SpecError when none answers within
    SCHEDULER_TIMEOUT. Dask's own timeout covers opening the connection, not the handshake:
    a server that accepts and says nothing (not a Dask scheduler) held it forever. So the
    client is made in a thread of its own, waited for no longer than that."""
    import threading
    made = {}

    def connect():
        try:
            made["client"] = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
        except Exception as e:            # whatever the address answered: reported below
            made["error"] = e

    thread = threading.Thread(target=connect, name="teleop-connect", daemon=True)
    thread.start()
    thread.join(SCHEDULER_TIMEOUT + 1.0)
    if "client" in made:
        return made["client"]
    why = type(made["error"]).__name__ if "error" in made else "no answer"
    raise SpecError(f"--scheduler {scheduler}: no Dask scheduler answered within {SCHEDULER_TIMEOUT:g} s ({why})")


def _cluster_lost(e: BaseException) -> ClusterLost:
    """The sweep's error for a cluster that cancelled its runs or whose scheduler went away."""
    # a result being gathered as the scheduler went raises CommClosedError, not CancelledError:
    # taken for a dead worker, its run was kept as failed and counted as finished
    why = first_line(e) if isinstance(e, CancelledError) else \
        f"the connection to its scheduler was lost: {first_line(e).rpartition('>: ')[2]}"
    return ClusterLost(f"the Dask cluster cancelled the runs ({why})")


def _run_on_dask(tasks: list, runs: int, parts: Path, scheduler, workers: int, progress: bool) -> None:
    """Run the tasks on Dask, writing each row into ``parts`` as its task finishes."""
    from dask.distributed import as_completed
    from distributed.comm import CommClosedError

    from ..run.scaffold import Progress
    # a worker more than there are tasks would only take memory (some 75 MB a process)
    client, cluster = _client(scheduler, min(workers, len(tasks)))
    bar = Progress(runs, progress)
    finished = 0
    try:
        # a few tasks a worker thread in flight, the next submitted as one finishes: 10⁵ runs
        # submitted at once took a minute before the first ran, and 1.4 GB in this process
        threads = sum(client.nthreads().values()) or workers
        waiting = iter(tasks)
        by_future = {}
        done = as_completed()

        # on a LocalCluster of the sweep's own, the runs' temporary folders in its scratch
        # space: a SIGTERM to the process group ends the workers before they remove theirs
        scratch = getattr(cluster, "teleop_scratch", None)

        def submit(task):
            fut = (client.submit(task[0], task[1], pure=False) if scratch is None
                   else client.submit(_with_temporary_folder, scratch, *task, pure=False))
            by_future[fut] = task
            done.add(fut)

        for task in itertools.islice(waiting, IN_FLIGHT_PER_THREAD * threads):
            submit(task)
        for fut in done:
            try:
                rows = fut.result()
            except (CancelledError, CommClosedError) as e:
                # the scheduler, or the connection to it, is gone: no run in flight will
                # finish, and none of them failed; what Dask logs of it from here on is no news
                _quiet_dask()
                raise _cluster_lost(e) from None
            except Exception as e:       # the worker itself died
                rows = [_worker_failed(c, e) for c in _cases_of(by_future[fut])]
            del by_future[fut]
            fut.release()
            for row in rows if isinstance(rows, list) else [rows]:
                _write_part(parts, row)
                finished += 1
            bar.update(finished)
            task = next(waiting, None)
            if task is not None:
                submit(task)
    except KeyboardInterrupt:
        _quiet_dask()           # the runs finished are kept; what Dask logs of the tasks cut short is no news
        raise
    finally:
        bar.close()
        # a second Ctrl-C while the cluster closes left its scratch space, and Dask's exit
        # handler printed its traceback: the sweep is ending already, so it waits for the close
        with _signals_held():
            client.close()
            if cluster is not None:
                _close_cluster(cluster)


class ClusterLost(RuntimeError):
    """The Dask scheduler, or this process's connection to it, was lost during a sweep."""


def _quiet_dask() -> None:
    """No more of Dask's logging in this process. Its configuration gives some loggers levels
    of their own (distributed.client: warning), which their parent's does not override."""
    import logging
    names = [n for n in logging.root.manager.loggerDict if n.split(".")[0] in ("distributed", "tornado")]
    for name in ["distributed", "tornado", *names]:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _with_temporary_folder(folder: str, fn, arg):
    """``fn(arg)`` in a worker, its temporary files (``tempfile``'s) made in ``folder``."""
    tempfile.tempdir = folder
    return fn(arg)


def _cases_of(task) -> list:
    fn, arg = task
    return arg if isinstance(arg, list) else [arg]


def _worker_failed(case: dict, error) -> dict:
    """The row of a run whose worker died; :func:`_todo` runs it again on a resume."""
    return {"id": case["id"], **case["values"], **{m: None for m in METRICS}, "engine": case["engine"],
            "scenario": case["scenario"],
            "error": f"{WORKER_FAILED} ({type(error).__name__}: {first_line(error)}); the same command runs it again"}


# -- the picture --------------------------------------------------------------------------------

TITLE_CHARACTERS = 80              # a heat map title's line, at its figure's width
UNITS = {"T": "s", "delay": "s", "channel.delay": "s", "delay_back": "s", "channel.delay_back": "s", "step": "s",
         "jitter": "s", "channel.jitter": "s",
         "b": "N s/m", "master.b": "N s/m", "slave.b": "N s/m", "wall_k": "N/m", "slave.wall_k": "N/m",
         "pos_rmse": "m", "pos_max": "m", "theta_rmse": "rad", "force_rmse": "N", "drift": "m",
         "drift_theta": "rad", "peak_force": "N", "channel_energy_min": "J", "energy_created": "J",
         "energy_dissipated": "J",
         "delay_used": "s", "delay_back_used": "s", "wall_time": "s",
         "passive": "1 = passive", "bounded": "1 = bounded",
         "lost": "packets", "late": "packets", "held": "steps", "zeroed": "steps", "tank_min": "J", "channel.jitter_std": "s",
         "loss": "1", "channel.loss_probability": "1",
         # the other built-in names of the network and what they set
         "jitter_std": "s", "correlation_time": "s", "channel.correlation_time": "s", "playout": "s",
         "channel.playout_delay": "s", "send_period": "steps", "channel.send_period": "steps"}


DESCRIPTIONS = {
    "pos_rmse": "position tracking error, RMS of |p_slave(t) − p_master(t − T)|",
    "pos_max": "largest position tracking error |p_slave(t) − p_master(t − T)|",
    "theta_rmse": "orientation tracking error, RMS of θ_slave(t) − θ_master(t − T)",
    "force_rmse": "force tracking error, RMS of |F_env(t) + F_op(t − T)|",
    "drift": "position drift between master and slave at the end",
    "drift_theta": "orientation drift between master and slave at the end",
    "peak_force": "largest environment force |F_env|",
    "channel_energy_min": "least energy in transit in the channel",
    "energy_created": "energy created: max of stored + in transit + dissipated − work done",
    "energy_dissipated": "energy dissipated in both sides' dampers by the end (and, with averaged waves, not sent)",
    "passive": "passive: no energy in transit below zero, none created (to 1 % of 1 J + the work)",
    "bounded": "bounded: finite, stored energy within 1000 × (1 J + work)",
    "delay_used": "the delay the run had to the slave",
    "delay_back_used": "the delay the run had back to the master",
    "wall_time": "wall time of the run",
    "lost": "packets lost, both directions",
    "late": "packets late (or overtaken), both directions",
    "held": "steps a sample was held, both directions",
    "zeroed": "steps a missing sample was zero, both directions",
    "tank_min": "least energy in the drift compensation's tank",
}
# a swept delay, and the metric that says what its runs had
DELAY_NAMES = {"T": "delay_used", "delay": "delay_used", "channel.delay": "delay_used",
               "delay_back": "delay_back_used", "channel.delay_back": "delay_back_used"}


def _label(name):
    return f"{name} [{UNITS[name]}]" if name in UNITS else name


def _tick_labels(values, name, data):
    """Tick labels of a heat map axis, each value to the fewest digits (3 or more) that tell
    them apart; a delay of 0 is labelled with the delay it really had (at least one step,
    the delay_used or delay_back_used of those runs), and a negative delay_back as the
    delay itself."""
    labels = []
    metric = DELAY_NAMES.get(name)
    def shown(v, p):        # p digits, and at least the whole part's (5000, not 5e+03)
        whole = len(str(int(abs(v)))) if 1.0 <= abs(v) < 1e15 else 0
        return f"{v:.{max(p, whole)}g}"

    values = [float(v) for v in values]
    digits = next((p for p in range(3, 18) if len({shown(v, p) for v in values}) == len(values)), 17)
    for v in values:
        text = shown(v, digits)
        if metric == "delay_back_used" and v < 0:
            text = f"{v:g} (= delay)"               # the Channel's "unset": T2 = T1
        elif metric is not None and v == 0 and metric in data:
            used = data.loc[data[name] == v, metric].astype(float).dropna()
            if len(used):
                low, high = used.min(), used.max()
                text = f"0 (used {low:.3g})" if low == high else f"0 (used {low:.3g}–{high:.3g})"
        labels.append(text)
    return labels


def _text_colour(rgba) -> str:
    """Black on light cells, white on dark ones, by the cell's relative luminance."""
    r, g, b = rgba[:3]
    return "black" if 0.2126 * r + 0.7152 * g + 0.0722 * b > 0.5 else "white"


def _shared_settings(results) -> str:
    """What every run of the table shared and its rows do not say (the record beside it):
    its [set] values and the runs' length; "" without a record."""
    path = record_path(results)
    if not path.is_file():
        return ""
    try:
        record = json.loads(path.read_text())
        fixed, stop = record["set"], float(record["stop_time"])
        text = ", ".join(f"{k} = {v:g}" if _is_number(v) else f"{k} = {v!r}" for k, v in fixed.items())
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError):
        raise SpecError(f"{path}: not the record of a sweep (remove it to draw {Path(results).name} without it)") from None
    return f"{stop:g} s runs" + (f", {text}" if text else "")


def sweep_plot(results, x, y, metric, out, damaged: list | None = None) -> Path:
    """A heat map of ``metric`` over the parameters ``x`` and ``y`` (the mean over any other
    parameter) written to ``out``; a cell says how many of its runs failed (see :func:`heat_map`).

    Parameters
    ----------
    results : path-like
        A sweep's table, ``.parquet`` or ``.csv`` (with the runs finished since it was written).
    x, y : str
        The columns along x and y, two different parameters.
    metric : str
        The column to colour, a metric of :func:`metrics` or any column of numbers.
    out : path-like
        The PNG to write; required here (``teleop sweep-plot`` defaults it to
        RESULTS-METRIC.png).
    damaged : list, optional
        Filled with the table's rows that no run wrote whole (a line cut short, a row of too
        few fields): they are left out of the map, and its title says how many.

    Returns
    -------
    Path
        ``out``, as a Path.

    Raises
    ------
    SpecError
        For a file that is not a sweep table, the same parameter for x and y, or a column
        the table does not have or that does not hold numbers (true/false counts as 1/0).
    InputError
        For an ``out`` that names no file or does not end in ``.png``.
    """
    from .plot import quiet_drawing, save_figure
    with quiet_drawing():
        fig = heat_map(results, x, y, metric, damaged)
    return save_figure(fig, out)


MAX_MAP_SIDE = 200                # distinct values of a heat map's axis


def heat_map(results, x, y, metric, damaged: list | None = None):
    """The heat map of :func:`sweep_plot` as a matplotlib Figure.

    The title is the scenario and the metric's description; a true/false metric is drawn in
    three colours with a legend: true where every run of the cell holds it, false where none
    does, and "k of n" between; a cell with failed runs says how many (a failed run does not
    hold a true/false metric, and a mean is over the others); each cell is annotated in black
    or white, whichever reads on its colour (by its luminance); a delay of 0 is labelled with
    the delay the runs really had. The table's damaged rows are left out, named in ``damaged``
    (see :func:`sweep_plot`) and counted in the title.
    """
    import matplotlib

    from .plot import new_figure

    damaged = [] if damaged is None else damaged
    data = _map_table(results, x, y, metric, damaged)
    boolean = metric in ("passive", "bounded") or data[metric].dtype == bool
    data[metric] = data[metric].astype(float)
    grid = data.pivot_table(index=y, columns=x, values=metric, aggfunc="mean", dropna=False)
    values = grid.values
    failed, unvalued = (_failed_runs(data, x, y, grid, metric, only_unvalued) for only_unvalued in (False, True))
    _check_values(results, metric, values)
    fig = new_figure(figsize=(7.5, 5.5))
    ax = fig.subplots()
    if boolean:
        counts = data.pivot_table(index=y, columns=x, values=metric, aggfunc="count", dropna=False)
        values, shade, texts = _truth_cells(values, counts.reindex(index=grid.index, columns=grid.columns), unvalued)
        cmap = matplotlib.colors.ListedColormap(["#d62728", "#ff7f0e", "#2ca02c"])
        im = ax.imshow(shade, origin="lower", aspect="auto", cmap=cmap, vmin=0, vmax=2)
        from matplotlib.patches import Patch
        ax.legend(handles=[Patch(color="#2ca02c", label="true"), Patch(color="#ff7f0e", label="some runs"),
                           Patch(color="#d62728", label="false")],
                  loc="upper left", bbox_to_anchor=(1.01, 1.0), title=metric)
    else:
        shade, texts = values, np.char.mod("%.3g", values.astype(float))
        im = ax.imshow(values, origin="lower", aspect="auto", cmap="viridis")
        fig.colorbar(im, ax=ax, label=_label(metric))
    # a cell's failed runs are named in it: a mean of the rest, or a count, would pass for the cell's
    texts = np.where(failed > 0, np.char.add(np.char.add(np.where(np.isfinite(values.astype(float)), np.char.add(
        texts, "\n"), ""), np.char.mod("%.0f", failed)), " failed"), texts)
    ax.set_xticks(range(len(grid.columns)), _tick_labels(grid.columns, x, data))
    if sum(len(t.get_text()) for t in ax.get_xticklabels()) > 60:    # they would run into each other
        ax.tick_params(axis="x", labelrotation=30)
        for label in ax.get_xticklabels():
            label.set(ha="right", rotation_mode="anchor")
    ax.set_yticks(range(len(grid.index)), _tick_labels(grid.index, y, data))
    ax.set(xlabel=_label(x), ylabel=_label(y))
    for i, j in zip(*np.nonzero(np.isfinite(values.astype(float)) | (failed > 0))):
        blank = not np.isfinite(shade[i, j])
        ax.text(j, i, texts[i, j], ha="center", va="center", fontsize=8,
                color="black" if blank else _text_colour(im.cmap(im.norm(shade[i, j]))))
    ax.set_title(_map_title(results, data, x, y, metric, len(damaged)), fontsize=9)
    return fig


def _map_table(results, x, y, metric, damaged: list):
    """The rows of a sweep's table a heat map of ``metric`` over ``x`` and ``y`` draws, a
    copy; SpecError for what it cannot draw (see :func:`sweep_plot`)."""
    if x == y:
        raise SpecError(f"--x and --y are both {x!r}: a heat map needs two different parameters")
    if metric in (x, y):
        # pandas' pivot cannot group by the column it takes the values of
        raise SpecError(f"--metric {metric!r} is also {'--x' if metric == x else '--y'}: a heat map colours a "
                        "third column over the two it is drawn on")
    input_file(results)        # a missing file is no such file, not a table without a column 'id'
    table = load_results(results, advice="", damaged=damaged, ids=False)
    if "id" not in table:
        raise SpecError(f"{results}: not a table of sweep results (no column 'id'; a result of "
                        "`teleop run` is drawn by `teleop plot`)")
    for name in (x, y, metric):
        if name not in table:
            raise SpecError(f"{results}: no column {name!r} (it has {', '.join(map(str, table.columns))})")
    import pandas as pd
    # what pandas infers past the missing values: a metric of failed runs is NaN, and a
    # true/false column read back from CSV with a blank is of objects
    numeric = [str(c) for c in table.columns if pd.api.types.infer_dtype(table[c], skipna=True)
               in ("integer", "floating", "mixed-integer-float", "boolean", "empty")]
    for option, name in (("--x", x), ("--y", y), ("--metric", metric)):
        if str(name) not in numeric:
            raise SpecError(f"{results}: {option} {name!r} is not a column of numbers (those are: "
                            f"{', '.join(numeric) or 'none'})")
    for option, name in (("--x", x), ("--y", y)):
        distinct = table[name].nunique(dropna=False)
        if distinct > MAX_MAP_SIDE:
            # a map of more is unreadable, and its cells grow as the square
            raise SpecError(f"{results}: {option} {name!r} has {distinct} distinct values; a heat map draws at "
                            f"most {MAX_MAP_SIDE} a side (draw a part of the table, or round the values)")
    return table.copy()


def _truth_cells(means, counts, unvalued):
    """The fraction of each cell's runs that hold a true/false metric, its shade (0 none,
    1 some, 2 all) and its text: a cell over runs that disagree is neither, and says how
    many hold; a failed run with no value is one that did not show it."""
    counts = counts.fillna(0).values
    held = np.round(np.nan_to_num(means) * counts)
    runs = counts + unvalued
    values = np.where(counts > 0, held / np.maximum(runs, 1), np.nan)
    shade = np.where(held == runs, 2.0, np.where(held == 0, 0.0, 1.0))
    shade[~np.isfinite(values)] = np.nan
    texts = np.where(shade == 2.0, "true", np.where(shade == 0.0, "false", np.char.add(
        np.char.add(np.char.mod("%.0f", held), " of "), np.char.mod("%.0f", runs))))
    return values, shade, texts


def _failed_runs(data, x, y, grid, metric, only_unvalued) -> np.ndarray:
    """How many runs of each cell of ``grid`` failed (a non-empty error), as floats; with
    ``only_unvalued``, those that left ``metric`` without a value (a run whose state stopped
    being finite was not bounded: its row says False)."""
    if "error" not in data:
        return np.zeros(grid.shape)
    error = data["error"].fillna("").astype(str) != ""
    if only_unvalued:
        error &= data[metric].isna()
    counts = data.assign(failed=error).pivot_table(index=y, columns=x, values="failed", aggfunc="sum", dropna=False)
    return counts.reindex(index=grid.index, columns=grid.columns).fillna(0).values.astype(float)


def _check_values(results, metric, values) -> None:
    """SpecError for cells no colour scale can show: none with a value, or a span beyond a double."""
    shown = values[np.isfinite(values.astype(float))].astype(float)
    if not shown.size:
        raise SpecError(f"{results}: no run has a value of {metric!r} (failed runs, or a metric these runs do not "
                        "have, such as a network's count without a network)")
    with np.errstate(over="ignore"):
        span = shown.max() - shown.min()
    if not np.isfinite(span):
        raise SpecError(f"{results}: {metric!r} spans {shown.min():g} to {shown.max():g}, more than a colour "
                        "scale can (the span overflows a double)")


def _map_title(results, data, x, y, metric, damaged: int = 0) -> str:
    """The scenario, the metric's description, what the cells average over, what every run
    shared (the table's record), and how many damaged rows were left out."""
    # the cells average over every other parameter the sweep varies: say which
    others = [str(c) for c in data.columns if c not in (x, y) and c not in RESERVED
              and data[c].nunique(dropna=False) > 1]
    boolean = metric in TRUTH_METRICS
    mean = f", {'the runs' if boolean else 'the mean'} over {', '.join(others)}" if others else ""
    # a table written before rows named their scenario has no such column
    scenarios = sorted(set(data["scenario"].dropna().astype(str))) if "scenario" in data else []
    task = f"{', '.join(scenarios)}: " if scenarios else ""
    fixed = _shared_settings(results)
    # wrapped to the figure's width: a network study's [set] ran off both edges on one line
    lines = [f"{task}{DESCRIPTIONS.get(metric, metric)}", f"over {x} and {y}{mean}"] + ([fixed] if fixed else [])
    lines += [f"{damaged} damaged row{'s' if damaged != 1 else ''} of the table left out"] if damaged else []
    return "\n".join(textwrap.fill(line, TITLE_CHARACTERS) for line in lines)
