"""The fixed-step orchestrator on fmpy's FMU2Slave.

Base communication step h; time t_k = t0 + k·h from the step counter. A component with step
multiple m steps every m base steps, by m·h, and holds its outputs in between (multi-rate).

- Jacobi (default): at t_k the outputs of every component are read (one getReal each), the
  inputs of every component about to step are set (one setReal each), then they all step.
  A connection has no exchange latency of its own: the input held over [t_k, t_k+m·h) is
  the output read at t_k. This is the order of the in-process engine (sysdesc.engine).
- Gauss–Seidel: the components step one after another in the system's order, each reading
  the outputs of those before it after their step: a connection from an earlier to a later
  component delivers the output of t_{k+1} to the step [t_k, t_{k+1}) (latency −1 step).

A connection may carry a transport delay, realised as a FIFO of whole base steps,
round(delay/h) (halves up); the delays a run really had go into its metadata.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time as _time
from collections import deque
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from .results import Recorder, ResultFile
from .engine import Progress, Result, check_non_negative, check_positive, number_of_steps, recording_stride, versions, whole_steps
from .system import System
from channel import delay_steps

ALGORITHMS = ("jacobi", "gauss-seidel")


class ComponentFailure(RuntimeError):
    """An FMU call failed: says which component, in which call, at what time."""


class SystemError_(ValueError):
    """The system cannot be run as described (a variable that does not exist, a type
    mismatch): says where."""


class _Instance:
    """One FMU instance with its variables by name."""

    def __init__(self, component, unzipdir, md):
        self.name = component.name
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.multiple = int(getattr(component, "step_multiple", 1) or 1)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=component.name)
        self.messages = _MESSAGES.setdefault(component.name, [])
        self.messages.clear()
        self.callbacks = _callbacks()
        self.reads, self.read_vrs = [], []
        self.inputs, self.input_vrs = [], []      # (connection index), value reference
        self.values = []

    def variable(self, name, causality=None):
        v = self.vars.get(name)
        if v is None:
            raise SystemError_(f"component {self.name!r} has no variable {name!r}")
        if causality and v.causality not in causality:
            raise SystemError_(f"{self.name}.{name} is {v.causality}, not {' or '.join(causality)}")
        return v

    def read_slot(self, name):
        if name not in self.reads:
            v = self.variable(name, ("output", "local", "parameter", "calculatedParameter", "input"))
            if v.type != "Real":
                raise SystemError_(f"{self.name}.{name} is {v.type}; only Real variables are exchanged")
            self.reads.append(name)
            self.read_vrs.append(v.valueReference)
        return self.reads.index(name)

    def bind(self, exchanged: int):
        """Prepare the arrays of the batched calls: one getReal for the first ``exchanged``
        read slots (or for all of them), one setReal for all inputs, one doStep."""
        from fmpy.fmi2 import fmi2Real, fmi2True, fmi2ValueReference
        f = self.fmu
        self._component, self._true = f.component, fmi2True
        self._get, self._set, self._do = f.fmi2GetReal, f.fmi2SetReal, f.fmi2DoStep
        self._n_all, self._n_exchanged = len(self.read_vrs), exchanged
        self._read_vrs = (fmi2ValueReference * max(1, self._n_all))(*self.read_vrs)
        self.values = (fmi2Real * max(1, self._n_all))()
        self._n_in = len(self.input_vrs)
        self._input_vrs = (fmi2ValueReference * max(1, self._n_in))(*self.input_vrs)
        self._inputs = (fmi2Real * max(1, self._n_in))()

    def read(self, everything: bool):
        n = self._n_all if everything else self._n_exchanged
        if n:
            self._get(self._component, self._read_vrs, n, self.values)

    def write(self, values):
        self._inputs[:self._n_in] = values
        self._set(self._component, self._input_vrs, self._n_in, self._inputs)

    def step(self, t, h):
        self._do(self._component, t, h, self._true)

    def set_parameters(self, parameters: dict):
        for name, value in parameters.items():
            v = self.variable(name, ("parameter", "input"))
            try:
                if v.type == "Real":
                    self.fmu.setReal([v.valueReference], [float(value)])
                elif v.type in ("Integer", "Enumeration"):
                    self.fmu.setInteger([v.valueReference], [int(value)])
                elif v.type == "Boolean":
                    self.fmu.setBoolean([v.valueReference], [str(value).lower() in ("1", "true")])
                else:
                    self.fmu.setString([v.valueReference], [str(value)])
            except ValueError:
                raise SystemError_(f"{self.name}.{name} is {v.type}: cannot take {value!r}") from None


_MESSAGES: dict[str, list] = {}     # instance name -> what it logged: (status, text)
_CALLBACKS = None


def _callbacks():
    """FMI callbacks whose logger keeps each instance's messages, so a failure can say why.

    fmpy's logger proxy holds one Python logger for the whole process, so there is one set
    of callbacks, and messages are told apart by the instance name the FMU passes."""
    global _CALLBACKS
    if _CALLBACKS is None:
        from ctypes import byref

        from fmpy.fmi2 import defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.logging import addLoggerProxy

        def log(env, name, status, category, message):
            box = _MESSAGES.setdefault(name.decode("utf-8", "replace") if name else "", [])
            box.append((status, message.decode("utf-8", "replace") if message else ""))
            del box[:-20]

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(log)
        cb.allocateMemory = defaultCallbacks.allocateMemory
        cb.freeMemory = defaultCallbacks.freeMemory
        addLoggerProxy(byref(cb))
        _CALLBACKS = cb
    return _CALLBACKS


def _unzip(fmu, work, cache) -> str:
    """The folder an FMU is unpacked in: a new one under ``work``, or one under ``cache``
    named after the file's path, size and time, unpacked by whichever run needs it first."""
    if cache is None:
        return extract(fmu, unzipdir=tempfile.mkdtemp(dir=work))
    st = os.stat(fmu)
    key = hashlib.sha256(f"{os.path.abspath(fmu)}:{st.st_size}:{st.st_mtime_ns}".encode()).hexdigest()[:16]
    target = Path(cache) / f"{Path(fmu).stem}-{key}"
    if not (target / "modelDescription.xml").is_file():
        Path(cache).mkdir(parents=True, exist_ok=True)
        tmp = tempfile.mkdtemp(prefix=".unzip-", dir=cache)
        extract(fmu, unzipdir=tmp)
        try:
            os.rename(tmp, target)
        except OSError:                 # another run got there first
            shutil.rmtree(tmp, ignore_errors=True)
    return str(target)


def _raise(e):
    raise e


def _call(instance, what, t, fn, *args):
    try:
        return fn(*args)
    except Exception as e:
        said = [m for status, m in instance.messages if status >= 2]
        why = f"{said[-1]} ({e})" if said else str(e)
        raise ComponentFailure(f"component {instance.name!r} failed in {what} at t = {t:.6g} s: {why}") from None


def simulate(system: System, step: float = 1e-3, stop_time: float | None = None, *,
             algorithm: str = "jacobi", output_interval: float | None = None, progress: bool = False,
             out=None, meta: dict | None = None, workdir=None, extract_cache=None) -> Result:
    """Run ``system`` with base communication step ``step`` [s] to ``stop_time`` [s],
    recording every ``output_interval`` [s] (a whole number of steps; every step by default).
    With ``out`` (a CSV path) the rows stream to that file, with ``meta`` added to its JSON,
    and the Result keeps none of them (``data`` is None). FMUs are extracted under
    ``workdir`` (a new temporary folder by default), or once and for all into
    ``extract_cache``, where later runs find them unpacked, their Python already compiled."""
    h = check_positive("step", step)
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}, not {algorithm!r}")
    stop = system.stop_time if stop_time is None else check_non_negative("stop time", stop_time)
    t0 = system.start_time
    n = number_of_steps(stop - t0, h)
    every = recording_stride(output_interval, h)
    work = tempfile.mkdtemp(prefix="teleop_cosim_", dir=workdir)
    instances = []
    sink = None
    try:
        unzipped = {}
        for comp in system.components:
            key = str(comp.fmu)
            if key not in unzipped:
                folder = _unzip(comp.fmu, work, extract_cache)
                md = read_model_description(folder)
                if md.coSimulation is None:
                    raise SystemError_(f"{comp.fmu} is not a co-simulation FMU")
                unzipped[key] = (folder, md)
            instances.append(_Instance(comp, *unzipped[key]))
        by_name = {i.name: i for i in instances}

        # the wiring, checked before anything is instantiated
        links = []          # (start instance, slot, fifo or None, delay steps)
        for c in system.connections:
            for end in (c.start, c.end):
                if end not in by_name:
                    raise SystemError_(f"connection {c.start}.{c.start_var} -> {c.end}.{c.end_var}: "
                                       f"no component {end!r}")
            src, dst = by_name[c.start], by_name[c.end]
            src.variable(c.start_var, ("output",))
            v = dst.variable(c.end_var, ("input",))
            if src.vars[c.start_var].type != v.type:
                raise SystemError_(f"connection {c.start}.{c.start_var} -> {c.end}.{c.end_var}: "
                                   f"{src.vars[c.start_var].type} to {v.type}")
            d = whole_steps(getattr(c, "delay", 0.0) or 0.0, h)
            fifo = deque([0.0] * d) if d else None
            links.append((src, src.read_slot(c.start_var), fifo, d))
            dst.inputs.append(len(links) - 1)
            dst.input_vrs.append(v.valueReference)
        exchanged = {i.name: len(i.reads) for i in instances}     # slots read at every point
        columns = []
        for name, (comp, var) in system.outputs.items():
            if comp not in by_name:
                raise SystemError_(f"output {name}: no component {comp!r}")
            columns.append((by_name[comp], by_name[comp].read_slot(var)))

        for inst, comp in zip(instances, system.components):
            _call(inst, "instantiate", t0, inst.fmu.instantiate, False, inst.callbacks, True)
            _call(inst, "setupExperiment", t0, inst.fmu.setupExperiment, None, t0)
            _call(inst, "setting parameters", t0, inst.set_parameters, comp.parameters)
            _call(inst, "enterInitializationMode", t0, inst.fmu.enterInitializationMode)
            _call(inst, "exitInitializationMode", t0, inst.fmu.exitInitializationMode)
            inst.bind(exchanged[inst.name])

        names = ("time",) + tuple(system.outputs)
        sink = ResultFile(out, names) if out is not None else None
        rec = Recorder(names, n // every + 2, sink)
        link_values = [0.0] * len(links)
        gauss_seidel = algorithm == "gauss-seidel"
        bar = Progress(n, progress)
        inst, what, t = instances[0], "getReal", t0
        wall = _time.perf_counter()
        try:
            for inst in instances:
                inst.read(True)

            def pull(i):
                src, slot, fifo, _ = links[i]
                v = src.values[slot]
                if fifo is not None:
                    fifo.append(v)
                    v = fifo.popleft()
                link_values[i] = v

            wires = [(i, src.values, slot, fifo) for i, (src, slot, fifo, _) in enumerate(links)]
            for k in range(n + 1):
                t = t0 + k * h
                if k % every == 0 or k == n:
                    rec.add([t] + [i.values[s] for i, s in columns])
                if k == n:
                    break
                # read everything at the next recording point, only what is exchanged otherwise
                full = (k + 1) % every == 0 or k + 1 == n
                if not gauss_seidel:
                    for i, values, slot, fifo in wires:
                        v = values[slot]
                        if fifo is not None:
                            fifo.append(v)
                            v = fifo.popleft()
                        link_values[i] = v
                for inst in instances:
                    if gauss_seidel:
                        for i in inst.inputs:
                            pull(i)
                    if k % inst.multiple:
                        continue
                    if inst.inputs:
                        what = "setReal"
                        inst.write([link_values[i] for i in inst.inputs])
                    what = "doStep"
                    inst.step(t, inst.multiple * h)
                    if gauss_seidel:
                        what = "getReal"
                        inst.read(full or inst.multiple > 1)
                if not gauss_seidel:
                    what = "getReal"
                    for inst in instances:
                        # a slower component is read only at its own points: in between, its
                        # outputs would already be those of the end of its current step
                        if (k + 1) % inst.multiple == 0:
                            inst.read(full or inst.multiple > 1)
                if full:
                    bar.update(k + 1)
        except Exception as e:
            bar.close()
            if sink is not None:
                sink.abort()
            _call(inst, what, t, _raise, e)
        wall = _time.perf_counter() - wall
        bar.close()
        for i in instances:
            _call(i, "terminate", t0 + n * h, i.fmu.terminate)
        meta = {"system": system.name, "engine": "fmu", "algorithm": algorithm, "step": h, "steps": n,
                "stop_time": t0 + n * h, "output_interval": every * h, "wall_time": wall,
                "real_time_factor": (n * h / wall) if wall > 0 else None,
                "step_multiples": {i.name: i.multiple for i in instances},
                "connections": _connection_delays(system, instances, links, gauss_seidel),
                "parameters": {c.name: dict(c.parameters) for c in system.components},
                "versions": versions(), "rows": rec.rows, **(meta or {})}
        _end_to_end(meta)
        data = rec.finish()
        if sink is not None:
            sink.commit(meta)
        return Result(names, data, meta)
    finally:
        if sink is not None:
            sink.abort()              # nothing, once committed
        for i in instances:
            try:
                i.fmu.freeInstance()
            except Exception:
                pass
        shutil.rmtree(work, ignore_errors=True)


def _end_to_end(meta):
    """For a teleoperator run with a constant delay: the delay each way from a side's output
    to the other side's input, the channel's whole steps plus the exchange latencies."""
    params = (meta.get("parameters") or {}).get("channel")
    if not params or params.get("delay_profile") or params.get("jitter"):
        return
    lat = {(c["from"].split(".")[0], c["to"].split(".")[0]): c["total_steps"] for c in meta["connections"]}
    h, d = meta["step"], delay_steps(params["delay"], meta["step"])
    try:
        steps = {"to_slave": d + lat[("master", "channel")] + lat[("channel", "slave")],
                 "to_master": d + lat[("slave", "channel")] + lat[("channel", "master")]}
    except KeyError:
        return
    meta["end_to_end_delay"] = {"configured": params["delay"], "channel_steps": d,
                                **{f"{k}_steps": v for k, v in steps.items()},
                                **{f"{k}_seconds": v * h for k, v in steps.items()}}


def _connection_delays(system, instances, links, gauss_seidel):
    """Per connection: the transport delay asked for, the whole steps realised, and the
    exchange latency of the algorithm, so that no one has to guess the delay a run had."""
    order = {inst.name: i for i, inst in enumerate(instances)}
    out = []
    for c, (_, _, _, d) in zip(system.connections, links):
        latency = -1 if gauss_seidel and order[c.start] < order[c.end] else 0
        out.append({"from": f"{c.start}.{c.start_var}", "to": f"{c.end}.{c.end_var}",
                    "delay": float(getattr(c, "delay", 0.0) or 0.0), "delay_steps": d,
                    "exchange_latency_steps": latency, "total_steps": d + latency})
    return out
