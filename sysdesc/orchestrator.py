"""The fixed-step orchestrator on fmpy's FMU2Slave.

Jacobi exchange: at every communication point t_k = t0 + k·h the outputs of every component
are read (one getReal per component), the inputs of every component are set from them (one
setReal per component), then every component steps from t_k to t_{k+1}. This is the order
of operations of the in-process engine (sysdesc.engine), so both compute the same numbers.
"""

from __future__ import annotations

import shutil
import tempfile
import time as _time

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from .engine import Result, check_non_negative, check_positive, number_of_steps
from .system import System


class ComponentFailure(RuntimeError):
    """An FMU call failed: says which component, in which call, at what time."""


class _Instance:
    """One FMU instance with its variables by name."""

    def __init__(self, component, unzipdir, md):
        self.name = component.name
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=component.name)

    def variable(self, name):
        try:
            return self.vars[name]
        except KeyError:
            raise KeyError(f"component {self.name!r} has no variable {name!r}") from None

    def set_parameters(self, parameters: dict):
        for name, value in parameters.items():
            v = self.variable(name)
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(value)])
            elif v.type in ("Integer", "Enumeration"):
                self.fmu.setInteger([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean([v.valueReference], [bool(value)])
            else:
                self.fmu.setString([v.valueReference], [str(value)])


def _call(instance, what, t, fn, *args):
    try:
        return fn(*args)
    except Exception as e:
        raise ComponentFailure(f"component {instance.name!r} failed in {what} at t = {t:g} s: {e}") from None


def simulate(system: System, step: float = 1e-3, stop_time: float | None = None) -> Result:
    """Run ``system`` with communication step ``step`` [s] to ``stop_time`` [s]."""
    h = check_positive("step", step)
    stop = system.stop_time if stop_time is None else check_non_negative("stop time", stop_time)
    t0 = system.start_time
    n = number_of_steps(stop - t0, h)
    work = tempfile.mkdtemp(prefix="teleop_cosim_")
    instances = []
    try:
        unzipped = {}
        for comp in system.components:
            key = str(comp.fmu)
            if key not in unzipped:
                unzipped[key] = (extract(comp.fmu, unzipdir=tempfile.mkdtemp(dir=work)), read_model_description(comp.fmu))
            instances.append(_Instance(comp, *unzipped[key]))
        by_name = {i.name: i for i in instances}
        for inst, comp in zip(instances, system.components):
            _call(inst, "instantiate", t0, inst.fmu.instantiate)
            _call(inst, "setupExperiment", t0, inst.fmu.setupExperiment, None, t0)
            _call(inst, "setting parameters", t0, inst.set_parameters, comp.parameters)
            _call(inst, "enterInitializationMode", t0, inst.fmu.enterInitializationMode)
            _call(inst, "exitInitializationMode", t0, inst.fmu.exitInitializationMode)

        # what each component must give at each point: its connected and its recorded outputs
        reads = {i.name: [] for i in instances}
        def slot(comp, var):
            names = reads[comp]
            if var not in names:
                by_name[comp].variable(var)
                names.append(var)
            return names.index(var)
        wiring = {i.name: [] for i in instances}          # end component -> [(vr, start comp, slot)]
        for c in system.connections:
            end = by_name[c.end].variable(c.end_var)
            wiring[c.end].append((end.valueReference, c.start, slot(c.start, c.start_var)))
        columns = [(name, comp, slot(comp, var)) for name, (comp, var) in system.outputs.items()]
        read_vrs = {name: [by_name[name].variable(v).valueReference for v in vs] for name, vs in reads.items()}
        set_vrs = {name: [w[0] for w in ws] for name, ws in wiring.items()}
        sources = {name: [(w[1], w[2]) for w in ws] for name, ws in wiring.items()}

        names = ("time",) + tuple(c[0] for c in columns)
        data = np.empty((n + 1, len(names)))
        wall = _time.perf_counter()
        for k in range(n + 1):
            t = t0 + k * h
            values = {i.name: _call(i, "getReal", t, i.fmu.getReal, read_vrs[i.name]) for i in instances}
            data[k, 0] = t
            data[k, 1:] = [values[comp][s] for _, comp, s in columns]
            if k == n:
                break
            for i in instances:
                if set_vrs[i.name]:
                    _call(i, "setReal", t, i.fmu.setReal, set_vrs[i.name],
                          [values[c][s] for c, s in sources[i.name]])
            for i in instances:
                _call(i, "doStep", t, i.fmu.doStep, t, h)
        wall = _time.perf_counter() - wall
        for i in instances:
            _call(i, "terminate", t0 + n * h, i.fmu.terminate)
        meta = {"system": system.name, "engine": "fmu", "step": h, "steps": n, "stop_time": t0 + n * h,
                "wall_time": wall, "real_time_factor": (n * h / wall) if wall > 0 else None,
                "parameters": {c.name: dict(c.parameters) for c in system.components}}
        return Result(names, data, meta)
    finally:
        for i in instances:
            try:
                i.fmu.freeInstance()
            except Exception:
                pass
        shutil.rmtree(work, ignore_errors=True)
