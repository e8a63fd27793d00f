"""Engines no one here wrote, driven on the project's systems for comparison."""

from __future__ import annotations

import numpy as np


def run_libcosim(system, step: float = 1e-3, stop_time: float | None = None) -> dict[str, np.ndarray]:
    """Run a sysdesc.system.System in libcosim (libcosimpy): every component a local slave,
    parameters as initial values, connections as libcosim connections, the recorded outputs
    through a time-series observer. Returns column -> values at t_1 … t_n (libcosim's
    wrapper cannot return the sample of step 0)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    stop = system.stop_time if stop_time is None else stop_time
    n = int(round((stop - system.start_time) / step))
    ex = CosimExecution.from_step_size(step_size=int(round(step * 1e9)))
    keep, index, refs = [], {}, {}
    for comp in system.components:
        if not comp.fmu.is_file():
            raise FileNotFoundError(comp.fmu)
        slave = CosimLocalSlave(fmu_path=str(comp.fmu), instance_name=comp.name)
        keep.append(slave)                     # its destructor would remove the slave
        index[comp.name] = ex.add_local_slave(local_slave=slave)
        refs[comp.name] = {v.name.decode(): (v.reference, v.type) for v in ex.slave_variables(index[comp.name])}
    for comp in system.components:
        i = index[comp.name]
        for name, value in comp.parameters.items():
            vr, kind = refs[comp.name][name]
            if isinstance(value, str):
                ok = ex.string_initial_value(i, vr, value)
            elif isinstance(value, int):
                ok = ex.integer_initial_value(i, vr, value)
            else:
                ok = ex.real_initial_value(i, vr, float(value))
            assert ok, f"libcosim refused {comp.name}.{name} = {value!r}"
    for c in system.connections:
        rc = ex.connect_real_variables(index[c.start], refs[c.start][c.start_var][0],
                                       index[c.end], refs[c.end][c.end_var][0])
        assert rc == 0, f"libcosim refused {c}"
    ts = CosimObserver.create_time_series(buffer_size=n + 10)
    ex.add_observer(observer=ts)
    for column, (comp, var) in system.outputs.items():
        ts.start_time_series(index[comp], refs[comp][var][0], CosimVariableType.REAL)
    assert ex.step(step_count=n), "libcosim failed to step"
    out = {}
    for column, (comp, var) in system.outputs.items():
        _, steps, values = ts.time_series_real_samples(index[comp], refs[comp][var][0], from_step=1, sample_count=n)
        assert list(steps) == list(range(1, n + 1)), f"libcosim returned steps {steps[0]}…{steps[-1]}"
        out[column] = np.asarray(values)
    return out


def run_libcosim_ssp(path, columns, step: float = 1e-3, stop_time: float = 6.0) -> dict[str, np.ndarray]:
    """Run an .ssp archive as it is with libcosim's own SSP loader
    (CosimExecution.from_ssp_file) and return the ``columns`` ("component.variable") at
    t_1 … t_n."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    n = int(round(stop_time / step))
    ex = CosimExecution.from_ssp_file(ssp_path=str(path), step_size=int(round(step * 1e9)))
    ts = CosimObserver.create_time_series(buffer_size=n + 10)
    ex.add_observer(observer=ts)
    where = {}
    for column in columns:
        comp, var = column.split(".", 1)
        index = ex.slave_index_from_instance_name(comp)
        refs = {v.name.decode(): v.reference for v in ex.slave_variables(index)}
        where[column] = (index, refs[var])
        ts.start_time_series(index, refs[var], CosimVariableType.REAL)
    assert ex.step(step_count=n), "libcosim failed to step"
    out = {}
    for column, (index, vr) in where.items():
        _, steps, values = ts.time_series_real_samples(index, vr, from_step=1, sample_count=n)
        out[column] = np.asarray(values)
    return out
