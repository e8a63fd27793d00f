"""The in-process engine: master side, channel and slave side stepped in one Python loop.

It has the semantics of a fixed-step Jacobi co-simulation of the three components, so that
the FMU co-simulation reproduces it: at every communication point t_k = t0 + k·h each
component's outputs are read, then every component steps from t_k to t_{k+1} on the inputs
read at t_k. The wave a side receives is held over the step (docs/model.md §10); the channel's delay
counts the one step of exchange latency (``channel.line``).

The remedies of issue 12 (a packet network, averaged wave sampling, drift compensation,
power coupling) run in the same loop, record more (:func:`_recorder`) and add columns
(:func:`feature_columns`); with none of them on a run is what it always was.
"""

from __future__ import annotations

import os

import numpy as np

from channel import ChannelConfig, NetworkConfig
from channel.line import TooMuchInTransit
from fmus.parameters import CHANNEL_COUNTS, build_channel, build_side
from master_slave import Side
from master_slave.side import NotFinite

from ..description.scenarios import Scenario, get_scenario
from ..description.system import (CHANNEL, COLUMNS, DEFAULT_STEP_SIZE, MASTER, SLAVE, System,
                                  effective_parameters, feature_columns, remedies_of, teleop_system)
from ..errors import InputError, RunFailure
from .results import Result
from .scaffold import MAX_STEPS, RunScaffold, check_substeps, run_record

ENGINE = "python"
ALGORITHMS = ("jacobi", "gauss-seidel")


def build_physics(system: System, h: float) -> tuple:
    """The three components of a teleop system as physics objects — (master Side, channel,
    slave Side) — built from every parameter's value, the remedies' included, by the same
    functions as the FMUs build theirs, for a communication step h [s]."""
    t0 = system.start_time
    values = {name: effective_parameters(system.component(name)) for name in (MASTER, CHANNEL, SLAVE)}
    return (build_side(MASTER, values[MASTER], h, t0), build_channel(values[CHANNEL], h, t0),
            build_side(SLAVE, values[SLAVE], h, t0))


def power_coupled(result: Result) -> bool:
    """Whether a result ran under power coupling, as its metadata records the parameters."""
    params = (getattr(result, "meta", None) or {}).get("parameters") or {}
    return bool((params.get(MASTER) or {}).get("coupling"))


def energy_in_transit(result: Result) -> np.ndarray:
    """The energy in the channel [J] at every row: its own account of the waves, or under
    power coupling (no waves to account for) what the two ports put in, ∫(P_master +
    P_slave) dt, which the Channel FMU cannot see: the same on every engine."""
    if power_coupled(result):
        return result[f"{MASTER}.energy_port"] + result[f"{SLAVE}.energy_port"]
    return result[f"{CHANNEL}.energy"]


def energy_created(result: Result) -> np.ndarray:
    """Energy created since t₀ [J] at every row: stored (both sides, tanks included, less their
    start) + in transit (:func:`energy_in_transit`) + dissipated − the work of operator and
    environment. A passive teleoperator keeps it ≤ 0 up to the integrator's error; its maximum
    is what leaked in."""
    transit = energy_in_transit(result)
    total = transit - transit[0]
    for side, work in ((MASTER, "work_op"), (SLAVE, "work_env")):
        stored = result[f"{side}.energy_stored"]
        total = total + (stored - stored[0]) + result[f"{side}.energy_dissipated"] - result[f"{side}.{work}"]
    return total


def run_python(scenario: Scenario | str, *, step_size: float = DEFAULT_STEP_SIZE, stop_time: float | None = None,
               channel: ChannelConfig | None = None, start_values: dict | None = None,
               algorithm: str = "jacobi", output_interval: float | None = None, progress: bool = False,
               out: str | os.PathLike | None = None, max_steps: int = MAX_STEPS, network: NetworkConfig | None = None,
               wave_sampling: str = "end", drift_compensation: object = None, coupling: str = "wave") -> Result:
    """Run a scenario in process, without FMI.

    Parameters
    ----------
    scenario : Scenario or str
        The task, or its name.
    step_size : float
        Communication step h [s].
    stop_time : float, optional
        End of the run [s]; the scenario's own by default.
    channel : ChannelConfig, optional
        The delay model (a constant ``channel.DEFAULT_DELAY`` by default).
    start_values : dict, optional
        ``{"channel.delay": 0.05, …}``: parameters by their FMU names, checked as for the
        FMU engine.
    algorithm : {"jacobi", "gauss-seidel"}
        The order of a co-simulation of the same three components (see
        :func:`~sysdesc.run.orchestrator.simulate`), which this engine reproduces.
    output_interval, progress, out, max_steps
        As for :class:`~sysdesc.run.scaffold.RunScaffold`: the time between recorded rows
        [s], a progress bar on a terminal, a CSV to stream the rows to, and the most steps.
    network : NetworkConfig, optional
        A packet network for both directions instead of ``channel``'s delay lines (issue 12).
    wave_sampling : {"end", "average"}
        The wave a side sends: sampled at the end of the step (default), or its step average
        (1/h)∫s⁺ dt, energy-consistent at any step (docs/drift_compensation.md §1).
    drift_compensation : DriftCompensation, dict or bool, optional
        The tank-paid drift compensation, on the slave side (``master_slave.remedies``); None or
        False: off (default).
    coupling : {"wave", "power"}
        Scattering (default), or the baseline without it: the master's node twist goes to the
        slave, the slave's port force comes back; ``channel.energy`` is then
        ∫(P_master + P_slave) dt, the sum of the sides' port energies.

    Returns
    -------
    Result
        The columns of docs/model.md §11 (``COLUMNS``) and what ran; a run with remedies adds
        ``slave.tank_energy`` [J] (drift compensation) and, per direction, the packet network's
        counts ``channel.sent_to_slave`` … ``channel.zeroed_to_master``
        (``sysdesc.description.system.feature_columns``).

    Raises
    ------
    InputError
        For a step that is not positive, a negative stop time, an unknown scenario or
        parameter.
    RunFailure
        When a side's state stops being finite (the reason and time its FMU would give).

    Examples
    --------
    >>> r = run_python("obstacle", stop_time=0.5, output_interval=0.1)
    >>> [round(float(t), 3) for t in r["time"]]
    [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    >>> r.meta["engine"], r.meta["end_to_end_delay"]["to_slave_seconds"]
    ('python', 0.2)
    """
    if algorithm not in ALGORITHMS:
        raise InputError(f"algorithm must be one of {', '.join(ALGORITHMS)}, not {algorithm!r}")
    scenario = get_scenario(scenario)
    # the remedies become the system's parameters, as for the FMUs, and are read back from them
    system = teleop_system(scenario, None, channel, start_values, network=network, wave_sampling=wave_sampling,
                           drift_compensation=drift_compensation, coupling=coupling)
    try:
        remedies = remedies_of(system)
    except ValueError as err:            # settings the physics refuses together, as an FMU would
        raise InputError(str(err)) from None
    stop = scenario.stop_time if stop_time is None else stop_time
    columns = COLUMNS + (feature_columns(remedies) if remedies else ())
    with RunScaffold(columns, step_size=step_size, start_time=system.start_time, stop_time=stop,
                     output_interval=output_interval, progress=progress, out=out, max_steps=max_steps) as run:
        try:
            master, line, slave = build_physics(system, run.h)
        except ValueError as err:        # what the physics refuses of this step (its substeps)
            raise InputError(str(err)) from None
        for name, side in (("master", master), ("slave", slave)):
            check_substeps(name, run.n, side.substeps, run.max_steps)
        meta = {"scenario": scenario.name, **run_record(system, engine=ENGINE, algorithm=algorithm, h=run.h)}
        try:
            _loop(run, master, line, slave, algorithm == "gauss-seidel", remedies)
        except (NotFinite, TooMuchInTransit) as err:    # the run stops there, as a co-simulation would, and says why
            raise RunFailure(str(err)) from None
        return run.finish(meta)


def _recorder(run: RunScaffold, master: Side, line, slave: Side, gauss_seidel: bool, remedies: dict | None):
    """The function that records a row: the columns of docs/model.md §11, and with remedies those of
    :func:`feature_columns`. Under power coupling the channel's energy is ∫(P_master +
    P_slave) dt, the sum of the sides' port energies; with remedies in Gauss–Seidel order the
    energy in transit leaves out the sample the slave already held (the line books it a step
    later; without remedies the booked value is kept, as the FMUs report it)."""
    h = run.h
    lines = (line.to_slave, line.to_master)
    if not remedies:
        def record():
            run.record((master.time,) + master.observe() + slave.observe()
                       + (line.energy, lines[0].delay_now * h, lines[1].delay_now * h))
        return record
    power = remedies["coupling"] == "power"
    tanks = remedies["drift_compensation"] is not None
    counts = remedies["network"] is not None

    def record():
        m, s = master.observe(), slave.observe()
        energy = m[8] + s[8] if power else line.energy
        if gauss_seidel and not power:
            o = lines[0].out
            energy -= 0.5 * h * (o[0] * o[0] + o[1] * o[1] + o[2] * o[2])
        row = (master.time,) + m + s + (energy, lines[0].delay_now * h, lines[1].delay_now * h)
        if tanks:
            row += (slave.tank_energy,)
        if counts:
            row += tuple(getattr(ln, c) for ln in lines for c in CHANNEL_COUNTS)
        run.record(row)
    return record


def _loop(run: RunScaffold, master: Side, line, slave: Side, gauss_seidel: bool, remedies: dict | None = None) -> None:
    """Step the three components in the order of a Jacobi or a Gauss–Seidel co-simulation
    of master, channel and slave, recording as ``run`` asks. With drift compensation the
    master's pose travels as the payload of its samples, to the slave."""
    record = _recorder(run, master, line, slave, gauss_seidel, remedies)
    to_slave_line = line.to_slave
    pay = master.payload if remedies and remedies["drift_compensation"] is not None else (lambda: None)
    s_m, s_s, p_m = master.wave_out(), slave.wave_out(), pay()
    to_slave, to_master = line.outputs
    run.start()
    record()
    for k in range(1, run.n + 1):
        if gauss_seidel:
            # each component sees what those before it produced in this very step
            s_m = master.step(to_master)
            to_slave, to_master = line.step(s_m, s_s, pay(), None)
            s_s = slave.step(to_slave, payload=to_slave_line.payload_out)
        else:
            next_m = master.step(to_master)
            next_s = slave.step(to_slave, payload=to_slave_line.payload_out)
            to_slave, to_master = line.step(s_m, s_s, p_m, None)
            s_m, s_s, p_m = next_m, next_s, pay()
        if run.recorded(k):
            record()
            run.bar.update(k)
