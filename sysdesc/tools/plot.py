"""The figure of a result's task: master solid, slave dashed.

Every task gets the positions it is about, its forces, and the energy balance of eq. (2)
per side with its residual; a run whose delay varies also gets the delay over time.

| task | panels |
|---|---|
| free space (Fig. 4) | x and y against time, the operator's force |
| obstacle (Fig. 5) | x against time with the wall, the force on the wall (the paper's sign: pushing is positive) and the operator's force, the penetration, y |
| bolt (Fig. 6 left) | the orientation, the moments, x with the bolt's centre, the bolt's force and the operator's |
| handle (Fig. 6 right) | the path with the handle's circle, the force magnitudes, the radius error, the orientation |

With a constant delay T the position panels add the master T later (the slave's reference);
the tank and the network's counts get panels when the result has them; the title names the
channel as it ran, the remedies that were on, and on a second line the parameters set apart
from the scenario's own.

A CSV is read as :func:`sysdesc.compare` reads it, and refused for the same reasons (fewer
than two rows, a time that is not finite or goes backwards). What the figure takes from the
JSON sidecar — ``scenario``, ``system``, ``engine``, ``channel.kind`` and ``channel.delay``,
and the slave's ``environment_model``, ``wall_x``, ``handle_cx``, ``handle_cy`` and
``handle_r`` — must be what a run writes there. A sidecar that is not a JSON object, or one of
those fields that is not of its kind (an ``environment_model`` no environment has; a
``rows`` that is not the CSV's: another run's sidecar), is refused with one line naming the file and the field,
rather than skipped: drawn without it, the figure would be of another task, or put the wall or
the handle where they were not. So is a task, named there, whose columns the CSV does not have.
"""

from __future__ import annotations

import contextlib
import json
import math
import numbers
import os
from pathlib import Path

import numpy as np

from channel.delay import cut, finite
from master_slave import Bolt, GripHandle, Wall

from ..description.scenarios import SCENARIOS
from ..description.system import effective_parameters, teleop_system
from ..errors import InputError
from ..files import atomic_files, output_path
from ..run.engine import energy_in_transit, power_coupled
from ..run.results import Result, register_plotter, sidecar_path, table_result, zeroed_column, zeroed_rows
from ..run.scaffold import exchange_seconds
from .compare import read_table

SIDES = (("master", "-"), ("slave", "--"))
DPI = 110
ENVIRONMENTS = {1: "obstacle", 2: "bolt", 3: "handle"}     # SlaveSide's environment_model
REQUIRED = ("master.ee_x", "slave.ee_x")
# the sides' settings the title names elsewhere (the task, the remedies), and the channel's
# only setting its delay label does not show
NAMED_ELSEWHERE = {"environment_model", "coupling", "wave_sampling", "drift_compensation", "send_payload"}
CHANNEL_CHANGES = ("seed",)
MAX_CHANGES_SHOWN = 6


def task_of(r: Result) -> str:
    """``free_space``, ``obstacle``, ``bolt`` or ``handle``: what the slave's environment
    model that ran says it is (a scenario whose environment a run changed is drawn as the
    environment it had), else the scenario's name."""
    model = ((r.meta.get("parameters") or {}).get("slave") or {}).get("environment_model")
    if model is not None:
        return ENVIRONMENTS.get(model, "free_space")
    scenario = r.meta.get("scenario")
    return scenario if scenario in ("free_space", "obstacle", "bolt", "handle") else "free_space"


def plot_result(result: Result | str | os.PathLike, out: str | os.PathLike | None = None) -> object:
    """Draw the figure of a result's task (see the module's table).

    Parameters
    ----------
    result : Result or path-like
        A result, or the CSV of one (its JSON sidecar is read when it is there).
    out : path-like, optional
        The PNG to write, atomically.

    Returns
    -------
    pathlib.Path or matplotlib.figure.Figure
        ``out`` when given, else the figure.

    Raises
    ------
    InputError
        For a file that is not a result of this project (no ``master.ee_x``, ``slave.ee_x``),
        a CSV that :func:`sysdesc.compare` refuses (a :class:`~sysdesc.CompareError`), or a
        sidecar that cannot be used (see the module's docstring).
    """
    r = result if isinstance(result, Result) else _read(result)
    missing = [c for c in REQUIRED if c not in r]
    if missing:
        raise InputError(f"{r.path or 'the result'} is not a teleoperation result: it has no column {missing[0]!r}")
    _check(r)
    _check_spans(r)
    task = task_of(r)
    panels = (PANELS[task] + ([_delay] if _delay_varies(r) else []) + [p for c, p in OPTIONAL if c in r]
              + [_balance, _residual])
    rows = 2
    cols = -(-len(panels) // rows)
    fig = new_figure(figsize=(5 * cols, 8.5))
    axes = fig.subplots(rows, cols, squeeze=False)
    # a line derived from values near the largest double (work − port) may overflow: its
    # infinite points are not drawn, and no warning is printed
    with np.errstate(over="ignore", invalid="ignore"):
        for a, panel in zip(axes.flat, panels):
            panel(a, r)
            a.title.set_wrap(True)      # a long title in the last column was cut at the figure's edge
    for a in list(axes.flat)[len(panels):]:
        a.set_visible(False)
    label = r.meta.get("scenario") or r.meta.get("system") or (r.path.stem if r.path else "result")
    if not r.meta:          # no sidecar: the task is a guess, and the figure says so
        label += f" (no {sidecar_path(r.path).name if r.path else 'metadata'}: drawn as {task})"
    elif r.meta.get("scenario") in PANELS and r.meta["scenario"] != task:
        label += f" with the slave's environment_model {r.meta['parameters']['slave']['environment_model']} ({task})"
    elif r.meta.get("scenario") not in (None, *PANELS) and task == "free_space" and not _slave_parameter(
            r, "environment_model", None):
        label += f" (no such task: drawn as {task})"      # a sidecar written by hand, say
    step = r.meta.get("step")
    h = f", h = {step:g} s" if isinstance(step, numbers.Real) and not isinstance(step, bool) else ""
    title = (f"{label}{_delay_label(r.meta)}{_remedies_label(r.meta)} (engine {r.meta.get('engine', '?')}{h}): "
             f"master solid, slave dashed{_changes_label(r.meta)}")
    fig.suptitle(title, wrap=True)
    if out is None:
        return fig
    return save_figure(fig, out)


def _read(path) -> Result:
    """The result in a CSV, read as compare reads it, and its sidecar's metadata."""
    return table_result(read_table(path), path)


def _check(r: Result) -> None:
    """Refuse what the figure cannot draw: a field of the sidecar that is not what a run
    writes (the line names the file and the field), or a column its panels need."""
    where = sidecar_path(r.path) if r.path else "the result's metadata"

    def refuse(field, value, kind):
        raise InputError(f"{where}: {field} must be {kind}, not {cut(json.dumps(value, default=repr))}")

    def mapping(field, value):
        if value is not None and not isinstance(value, dict):
            refuse(field, value, "an object")
        return value or {}

    def number(field, value, positive=False):
        # bool is an int to Python, but true is no coordinate; an int of 400 digits is no float
        if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Real)
                                  or not finite(value) or (positive and not value > 0)):
            refuse(field, value, "a positive number" if positive else "a finite number")

    for field in ("scenario", "system", "engine"):
        if r.meta.get(field) is not None and not isinstance(r.meta[field], str):
            refuse(field, r.meta[field], "a string")
    channel = mapping("channel", r.meta.get("channel"))
    if channel.get("kind") is not None and not isinstance(channel["kind"], str):
        refuse("channel.kind", channel["kind"], "a string")
    if channel.get("kind") in ("constant", "jitter", "network") and not channel.get("trace"):
        if channel.get("delay") is None:
            raise InputError(f"{where}: channel.delay is missing, and channel.kind is {channel['kind']!r}")
        number("channel.delay", channel["delay"])
    number("step", r.meta.get("step"), positive=True)
    for name in ("delay_realised", "delay_back", "delay_back_realised",
                 "jitter" if channel.get("kind") == "jitter" else "jitter_std",
                 "loss_probability", "send_period", "jitter_mean", "correlation_time", "playout_delay"):
        number(f"channel.{name}", channel.get(name))
    for name in ("coupling", "wave_sampling", "loss") + (("jitter",) if channel.get("kind") == "network" else ()):
        if channel.get(name) is not None and not isinstance(channel[name], str):
            refuse(f"channel.{name}", channel[name], "a string")
    if channel.get("drift_compensation") is not None:
        mapping("channel.drift_compensation", channel["drift_compensation"])
    end_to_end = mapping("end_to_end_delay", r.meta.get("end_to_end_delay"))
    if not end_to_end.get("varying"):
        number("end_to_end_delay.to_slave_seconds", end_to_end.get("to_slave_seconds"))
        number("end_to_end_delay.to_master_seconds", end_to_end.get("to_master_seconds"))
    slave = mapping("parameters.slave", mapping("parameters", r.meta.get("parameters")).get("slave"))
    _check_origin(r, where, slave.get("environment_model"), refuse)
    for name in ("wall_x", "bolt_cx", "handle_cx", "handle_cy"):
        number(f"parameters.slave.{name}", slave.get(name))
    number("parameters.slave.handle_r", slave.get("handle_r"), positive=True)
    task = task_of(r)
    lacking = [c for c in NEEDS[task] if c not in r]
    if lacking:
        named = (f"scenario {r.meta['scenario']!r}" if r.meta.get("scenario") == task
                 else f"parameters.slave.environment_model {slave.get('environment_model')!r}")
        raise InputError(f"{r.path or 'the result'} has no column {lacking[0]!r}, which the {task} figure needs "
                         f"({named} in {where})")
    for side, work in (("master", "work_op"), ("slave", "work_env")):
        if f"{side}.energy_stored" in r:
            for c in (f"{side}.{work}", f"{side}.energy_port", f"{side}.energy_dissipated"):
                if c not in r:
                    raise InputError(f"{r.path or 'the result'} has {side}.energy_stored but no column {c!r}, "
                                     "which the energy balance needs")


def _check_spans(r: Result) -> None:
    """Refuse a column whose values span more than a double: no axis can be drawn over it
    (matplotlib stopped on its ticks, "arange: cannot compute length")."""
    for name in r.names:
        values = np.asarray(r[name], dtype=float)
        values = values[np.isfinite(values)]
        if values.size:
            with np.errstate(over="ignore"):
                span = values.max() - values.min()
            if not np.isfinite(span):
                raise InputError(f"{r.path or 'the result'}: column {name!r} spans {values.min():g} to "
                                 f"{values.max():g}, more than an axis can be drawn over (the span overflows a double)")


def _check_origin(r: Result, where, model, refuse) -> None:
    """Refuse an environment model no environment has, and another run's sidecar (its row
    count not the CSV's): drawn with either, the figure would be of the wrong task or delay."""
    if model not in (None, *range(len(ENVIRONMENTS) + 1)) or isinstance(model, bool):
        refuse("parameters.slave.environment_model", model, f"one of {', '.join(map(str, range(len(ENVIRONMENTS) + 1)))}")
    rows = r.meta.get("rows")
    if rows is not None and (isinstance(rows, bool) or not isinstance(rows, int) or rows < 0):
        refuse("rows", rows, "a whole number")
    if rows is not None and r.path and rows != len(r["time"]):
        raise InputError(f"{where} says {rows} rows and {r.path} has {len(r['time'])}: it is not this "
                         "result's sidecar")


def _delay_label(meta: dict) -> str:
    """The channel as it ran: the delay realised (whole steps), its jitter (σ, its standard
    deviation; an exponential's mean) or profile, and over a packet network its loss, send
    period, ordering, missing samples and playout buffer; under Gauss–Seidel the end-to-end
    delays, shorter than the channel's by the exchange latencies."""
    ch = meta.get("channel") or {}
    kind = ch.get("kind")
    if kind == "constant":
        used = _field(ch, "delay_realised", ch["delay"])
        asked = "" if used == ch["delay"] else f" (asked {ch['delay']:g} s)"
        back = ch.get("delay_back")
        if back is None:
            return f" — delay {used:g} s{asked}{_end_to_end_label(meta, used, used)}"
        used_back = _field(ch, "delay_back_realised", back)
        asked_back = "" if used_back == back else f" (asked {back:g} s)"
        return (f" — delay {used:g} s{asked} to the slave, {used_back:g} s{asked_back} to the master"
                f"{_end_to_end_label(meta, used, used_back)}")
    if kind == "jitter":
        return f" — delay {_both_ways(ch)}, jitter σ {_field(ch, 'jitter', 0.0):g} s{_exchange_label(meta)}"
    if kind == "profile":
        return f" — delay profile{_exchange_label(meta)}"
    if kind != "network":
        return ""
    parts = ["delays of a trace" if ch.get("trace") else "delay profile" if ch.get("profile")
             else f"delay {_both_ways(ch)}"]
    jitter = ch.get("jitter")          # none with a trace, which refuses one
    if jitter == "exponential":
        parts[0] += f", exponential jitter of mean {_field(ch, 'jitter_mean', 0.0):g} s"
    elif jitter == "ar1":
        parts[0] += (f", AR(1) jitter σ {_field(ch, 'jitter_std', 0.0):g} s, "
                     f"τ {_field(ch, 'correlation_time', 0.0):g} s")
    elif jitter not in (None, "none"):
        parts[0] += f", {jitter} jitter σ {_field(ch, 'jitter_std', 0.0):g} s"
    if ch.get("loss") == "bernoulli":
        parts.append(f"{100 * _field(ch, 'loss_probability', 0.0):g} % loss")
    elif ch.get("loss") not in (None, "none"):
        parts.append(f"{ch['loss'].replace('_', '–').title()} loss")
    if _field(ch, "send_period", 1) != 1:
        parts.append(f"a packet every {ch['send_period']:g} steps")
    if ch.get("in_order"):
        parts.append("in order")
    if ch.get("missing") not in (None, "hold"):
        parts.append(f"a missing sample {'zeroed' if ch['missing'] == 'zero' else ch['missing']}")
    if ch.get("receiver") == "playout":
        parts.append(f"playout buffer {_field(ch, 'playout_delay', 0.0):g} s")
    return " — network: " + ", ".join(parts) + _exchange_label(meta)


def _exchange_label(meta: dict) -> str:
    """What the exchange takes off a varying delay end to end (Gauss–Seidel), when it does."""
    shift = exchange_seconds(meta)
    ways = [f"{-v:g} s less to the {way}" for way, v in shift.items() if v < 0]
    if not ways:
        return ""
    algorithm = str(meta.get("algorithm", "")).replace("-", "–").title()
    return f"; {algorithm}: {' and '.join(ways)} end to end"


def _both_ways(ch: dict) -> str:
    """The channel's configured delay: one, or T₁ to the slave and T₂ to the master."""
    back = ch.get("delay_back")
    if back is None:
        return f"{ch['delay']:g} s"
    return f"{ch['delay']:g} s to the slave, {back:g} s to the master"


def _end_to_end_label(meta: dict, to_slave: float, to_master: float) -> str:
    """The end-to-end delays each way [s] when they are not the channel's (Gauss–Seidel)."""
    e2e = meta.get("end_to_end_delay") or {}
    ways = [e2e.get("to_slave_seconds"), e2e.get("to_master_seconds")]
    if not all(isinstance(w, numbers.Real) for w in ways) or all(
            math.isclose(w, d) for w, d in zip(ways, (to_slave, to_master))):
        return ""
    algorithm = str(meta.get("algorithm", "")).replace("-", "–").title()
    return f" in the channel; {algorithm}: {ways[0]:g} s to the slave, {ways[1]:g} s to the master end to end"


def _remedies_label(meta: dict) -> str:
    """The remedies that were on, named (they change what the figure shows)."""
    ch = meta.get("channel") or {}
    on = []
    if ch.get("coupling") == "power":
        on.append("power coupling")
    if isinstance(ch.get("drift_compensation"), dict) and ch["drift_compensation"].get("enabled", True):
        on.append("drift compensation")
    if ch.get("wave_sampling") == "average":
        on.append("average wave sampling")
    if ch.get("channel_wave_sampling") == "average":
        on.append("the channel averaging its packets (the sides sending end samples)")
    if ch.get("channel_coupling") == "power":
        on.append("the channel passing samples unscaled (power coupling in the channel only)")
    return "; " + ", ".join(on) if on else ""


def _changes_label(meta: dict) -> str:
    """A second line naming the parameters a run of a scenario set to other values than the
    scenario's own (``--set``, a sweep's case): the sides', and the channel's seed."""
    own = _scenario_parameters(meta.get("scenario"))
    ran = meta.get("parameters")
    if own is None or not isinstance(ran, dict):
        return ""
    changed = []
    for role, names in (("master", None), ("slave", None), ("channel", CHANNEL_CHANGES)):
        values = ran.get(role)
        if not isinstance(values, dict):
            continue
        for name in sorted(values):
            if (name in NAMED_ELSEWHERE or (names is not None and name not in names) or name not in own[role]
                    or values[name] == own[role][name]):
                continue
            value = values[name]
            text = _number(value) if isinstance(value, float) else json.dumps(value, default=repr)
            changed.append(f"{role}.{name} = {text}")
    if not changed:
        return ""
    more = len(changed) - MAX_CHANGES_SHOWN
    shown = changed[:MAX_CHANGES_SHOWN] if more > 1 else changed
    tail = f" and {more} more (in the sidecar's parameters)" if more > 1 else ""
    return f"\nparameters changed from {meta['scenario']}'s: {', '.join(shown)}{tail}"


def _number(value: float) -> str:
    """A value as short as %g writes it, unless that would round it (then all its digits)."""
    short = f"{value:g}"
    return short if float(short) == value else repr(value)


def _scenario_parameters(name) -> dict | None:
    """Every parameter of each component of scenario ``name`` as the scenario sets it, or
    None for what is no scenario's name."""
    if not isinstance(name, str) or name not in SCENARIOS:
        return None
    return {c.name: effective_parameters(c) for c in teleop_system(name).components}


def _field(ch: dict, name: str, default):
    """A number of the sidecar's channel (checked by _check), or ``default`` without one."""
    value = ch.get(name)
    return default if value is None else value


def _delay_varies(r: Result) -> bool:
    if (r.meta.get("channel") or {}).get("kind") in ("profile", "jitter"):
        return True
    # from the first step on: at t0 no wave has been delivered yet, and the delay reads 0
    return any(len(values) > 2 and np.nanmax(values[1:]) > np.nanmin(values[1:])
               for values in (_delivered_delay(r, d) for d in ("slave", "master")) if values is not None)


def _delivered_delay(r: Result, way: str):
    """The delay column toward ``way`` [s], NaN at the rows where the side got zero for want
    of a fresh sample (``missing = zero``): the column holds the last sample's age there, and
    no wave was delivered; None without the column."""
    name = f"channel.delay_to_{way}"
    if name not in r:
        return None
    values = np.array(r[name], dtype=float)
    zeroed = r[zeroed_column(name)] if zeroed_column(name) in r else None
    if zeroed is not None and len(values) > 1:
        values[1:][zeroed_rows(zeroed[1:], zeroed[0])] = np.nan
    return values


def _finish(a, xlabel, ylabel, title, legend=None):
    a.set(xlabel=xlabel, ylabel=ylabel, title=title)
    a.grid(alpha=0.3)
    # a short run moves little: "1e-5+1.047" above an axis reads as nothing, the values do
    a.ticklabel_format(useOffset=False)
    # a panel whose columns the result lacks is left empty, and an empty legend is a warning
    if a.get_legend_handles_labels()[0]:
        a.legend(fontsize=8, **(legend or {}))


def _pair(a, r: Result, var: str, ylabel: str, title: str, delayed: bool = False):
    for side, style in SIDES:
        if f"{side}.{var}" in r:
            a.plot(r["time"], r[f"{side}.{var}"], style, label=side, lw=1.4)
    late = _constant_delay(r) if delayed and f"master.{var}" in r else None
    if late:
        # p_master(t − T): what the slave should track, and what the sweep's errors compare with
        t = r["time"] + late
        keep = t <= r["time"][-1]
        a.plot(t[keep], r[f"master.{var}"][keep], ":", color="grey", lw=1.2, label=f"master, {late:g} s later")
    _finish(a, "time [s]", ylabel, title)


def _constant_delay(r: Result) -> float | None:
    """The end-to-end delay to the slave [s] when it is one for the whole run."""
    e2e = r.meta.get("end_to_end_delay") or {}
    value = e2e.get("to_slave_seconds")
    return value if not e2e.get("varying") and isinstance(value, numbers.Real) and value > 0 else None


def _columns(a, r: Result, title: str, ylabel: str, lines, colours=None, start: int = 0):
    """Lines (label, style, values) against time, from row ``start``."""
    for i, (label, style, values) in enumerate(lines):
        a.plot(r["time"][start:], values[start:], linestyle=style, label=label, lw=1.4,
               **({"color": colours[i]} if colours else {}))
    _finish(a, "time [s]", ylabel, title)


def _slave_parameter(r: Result, name: str, default):
    return ((r.meta.get("parameters") or {}).get("slave") or {}).get(name, default)


def _x(a, r):
    _pair(a, r, "ee_x", "end-effector x [m]", "position along x (Fig. 4)", delayed=True)


def _y(a, r):
    _pair(a, r, "ee_y", "end-effector y [m]", "position along y", delayed=True)


def _x_and_wall(a, r):
    x_w = _wall_x(r)
    a.axhline(x_w, color="grey", lw=1.0, label=f"wall, x = {x_w:g} m")
    _pair(a, r, "ee_x", "end-effector x [m]", "position along x, and the wall (Fig. 5)", delayed=True)


def _penetration(a, r):
    x_w = _wall_x(r)
    depth = np.maximum(r["slave.ee_x"] - x_w, 0.0) * 1e3
    _columns(a, r, f"slave's penetration into the wall (largest {depth.max():.3g} mm)", "x − x_w [mm]",
             [("slave", "--", depth)], colours=["C1"])


def _bolt_position(a, r):
    """Where the bolt holds the slave: its position against the bolt's centre, and the master's."""
    _pair(a, r, "ee_x", "end-effector x [m]", "position along x (the bolt holds the slave)", delayed=True)
    cx = _slave_parameter(r, "bolt_cx", Bolt().cx)
    a.axhline(cx, color="grey", lw=1.0, label=f"bolt centre, x = {cx:g} m")
    a.legend(fontsize=8)


def _component_colour(side: str, component: str):
    """A side's colour for x, a darker shade of it for y: the hue still tells the side."""
    from matplotlib.colors import to_rgb
    base = to_rgb("C0" if side == "master" else "C1")
    return base if component == "fx" else tuple(0.55 * c for c in base)


def _bolt_force(a, r):
    lines = [(f"operator {c}", "-", r[f"master.op_{c}"]) for c in ("fx", "fy")] \
        + [(f"bolt {c}", "--", r[f"slave.env_{c}"]) for c in ("fx", "fy")]
    _columns(a, r, "force the bolt holds the slave with (env), and the operator's", "force [N]", lines,
             colours=[_component_colour(side, c) for side in ("master", "slave") for c in ("fx", "fy")])


def _operator_force(a, r):
    drawn = [c for c in ("fx", "fy") if f"master.op_{c}" in r]
    _columns(a, r, "operator's force on the master", "force [N]",
             [(f"operator {c}", "-", r[f"master.op_{c}"]) for c in drawn],
             colours=[_component_colour("master", c) for c in drawn])


def _wall_force(a, r):
    # master's colour and line first, as in every panel
    _columns(a, r, "force on the wall and operator's force (Fig. 5)", "force [N]",
             [("operator on master, Fx", "-", r["master.op_fx"]), ("on the wall, Fx (= −env_fx)", "--", -r["slave.env_fx"])])


def _theta(a, r):
    _pair(a, r, "ee_theta", "end-effector orientation θ [rad]", "orientation (Fig. 6)", delayed=True)


def _moments(a, r):
    _columns(a, r, "moments (the bolt leaves the rotation free)", "moment [N m]",
             [("operator on master", "-", r["master.op_m"]), ("environment on slave", "--", r["slave.env_m"])])


def _path(a, r):
    for side, style in SIDES:
        a.plot(r[f"{side}.ee_x"], r[f"{side}.ee_y"], style, label=side, lw=1.4)
    c, rad = _handle(r)
    phi = np.linspace(0, 2 * np.pi, 200)
    a.plot(c[0] + rad * np.cos(phi), c[1] + rad * np.sin(phi), color="grey", lw=0.8, label="handle circle")
    a.set_aspect("equal", adjustable="datalim")
    _finish(a, "x [m]", "y [m]", "path in the plane (Fig. 6 right)")


def _wall_x(r) -> float:
    return _slave_parameter(r, "wall_x", Wall().x_w)


def _handle(r):
    default = GripHandle()
    return ((_slave_parameter(r, "handle_cx", default.cx), _slave_parameter(r, "handle_cy", default.cy)),
            _slave_parameter(r, "handle_r", default.r))


def _force_magnitudes(a, r):
    _columns(a, r, "force magnitudes", "|F| [N]",
             [("|operator on master|", "-", np.hypot(r["master.op_fx"], r["master.op_fy"])),
              ("|environment on slave|", "--", np.hypot(r["slave.env_fx"], r["slave.env_fy"]))])


def _radius_error(a, r):
    (cx, cy), rad = _handle(r)
    _columns(a, r, "radius error |p − c| − r", "radius error [m]",
             [(side, style, np.hypot(r[f"{side}.ee_x"] - cx, r[f"{side}.ee_y"] - cy) - rad) for side, style in SIDES])


def _delay(a, r):
    # from the first step: at t0 no wave has been delivered, and the delay reads 0; the
    # columns are the channel's count, to which the exchange adds its latencies end to end
    shift = exchange_seconds(r.meta)
    lines = [(f"to the {d}", style, _delivered_delay(r, d) + shift.get(d, 0.0))
             for d, style in (("master", "-"), ("slave", "--")) if f"channel.delay_to_{d}" in r]
    gaps = any(np.isnan(values[1:]).any() for _, _, values in lines)
    _columns(a, r, "end-to-end delay of the wave delivered" + (" (gaps: steps that got zero)" if gaps else ""),
             "delay [s]", lines, start=1)


def _tank(a, r):
    _columns(a, r, "energy tank of the drift compensation", "energy [J]", [("slave's tank", "--", r["slave.tank_energy"])],
             colours=["C1"])


PACKET_KINDS = {"lost": ("lost", "C3"), "late": ("late or overtaken", "C4"), "held": ("held", "C2"),
                "zeroed": ("zeroed", "C5")}


def _packets(a, r):
    # a colour a kind and a line style a direction, as sides are drawn; a count that stays 0
    # (held under missing = zero, zeroed under hold) is left out, but for the losses
    lines, colours = [], []
    for what, (label, colour) in PACKET_KINDS.items():
        for d, style in SIDES:
            name = f"channel.{what}_to_{d}"
            if name in r and (what == "lost" or r[name].any()):
                lines.append((f"{label} to the {d}", style, r[name]))
                colours.append(colour)
    held = " or ".join(k for k in ("held", "zeroed") if any(label.startswith(k) for label, _, _ in lines)) or "held"
    _columns(a, r, f"packets lost, late, and steps {held} (so far)", "count", lines, colours=colours)


def _balance_terms(r, side):
    work = r[f"{side}.work_op"] if side == "master" else r[f"{side}.work_env"]
    stored = r[f"{side}.energy_stored"] - r[f"{side}.energy_stored"][0]
    return stored, work - r[f"{side}.energy_port"] - r[f"{side}.energy_dissipated"]


def _balance(a, r):
    # the two sides of eq. (2) lie on each other: the supplied energy as markers on the line
    # of the stored one, in its colour, so that both are seen and the legend says which is which
    t = r["time"]
    every = max(1, len(t) // 25)
    for (side, style), colour in zip(SIDES, ("C0", "C1")):
        if f"{side}.energy_stored" in r:
            stored, supplied = _balance_terms(r, side)
            tank = " (tank included)" if side == "slave" and "slave.tank_energy" in r else ""
            a.plot(t, stored, linestyle=style, color=colour, lw=1.4, label=f"{side}: stored − stored(0){tank}")
            a.plot(t, supplied, linestyle="none", marker="o" if side == "master" else "x", markevery=every,
                   color=colour, ms=4, label=f"{side}: work − port − dissipated")
    if "channel.energy" in r:
        label = "in the channel: ∫(P_master + P_slave) dt (< 0: it gave energy)" if power_coupled(r) else "in the channel"
        a.plot(t, _in_transit(r), linestyle=(0, (1, 3)), color="C2", lw=1.4, label=label)
    # five entries: room above the lines for them, rather than on top of them
    low, high = a.get_ylim()
    a.set_ylim(low, low + (high - low) / 0.62)
    _finish(a, "time [s]", "energy [J]", "energy balance of each side (eq. 2)", legend={"loc": "upper left"})


def _in_transit(r):
    """The energy in transit [J]: under power coupling what the two ports put in, as on every
    engine's metrics; the Channel FMU's own ``energy`` (that column on the FMU engine) is then
    its account of the samples it carries, no energy."""
    if all(f"{side}.energy_port" in r for side, _ in SIDES):
        return energy_in_transit(r)
    return r["channel.energy"]


def _residual(a, r):
    lines = []
    for side, style in SIDES:
        if f"{side}.energy_stored" in r:
            stored, supplied = _balance_terms(r, side)
            lines.append((side, style, stored - supplied))
    _columns(a, r, "residual of eq. (2):\nstored − stored(0) − (work − port − dissipated)", "energy [J]", lines)


PANELS = {
    "free_space": [_x, _y, _operator_force],
    "obstacle": [_x_and_wall, _wall_force, _penetration, _y],
    "bolt": [_theta, _moments, _bolt_position, _bolt_force],
    "handle": [_path, _force_magnitudes, _radius_error, _theta],
}
# panels a result gets when it has the column: the remedies' tank, the network's counts
OPTIONAL = (("slave.tank_energy", _tank), ("channel.lost_to_slave", _packets))
# the columns each task's panels cannot be drawn without (the others skip a missing column)
NEEDS = {
    "free_space": (),
    "obstacle": ("slave.env_fx", "master.op_fx"),
    "bolt": ("master.op_m", "slave.env_m", "master.op_fx", "master.op_fy", "slave.env_fx", "slave.env_fy"),
    "handle": ("master.ee_y", "slave.ee_y", "master.op_fx", "master.op_fy", "slave.env_fx", "slave.env_fy"),
}


@contextlib.contextmanager
def quiet_drawing():
    """Silence what matplotlib says on the way that is not about the result: a legend placed
    among millions of points, scales and ticks of values near the largest double."""
    import warnings
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Creating legend with loc", category=UserWarning)
        warnings.filterwarnings("ignore", category=RuntimeWarning, module="matplotlib")
        yield


def new_figure(figsize) -> object:
    """A matplotlib Figure of its own on an Agg canvas, laid out constrained: not pyplot's,
    which would keep every figure handed back (and warn past 20), nor in a backend chosen
    here, which would replace a notebook's."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=figsize, constrained_layout=True)
    FigureCanvasAgg(fig)                     # drawn as pyplot's Agg would, fig.canvas.draw() too
    return fig


def save_figure(fig: object, out_path: str | os.PathLike) -> Path:
    """Write a matplotlib figure as PNG, atomically; InputError for a path
    that does not end in ``.png`` (PNG bytes under another name, over a result CSV or a
    sweep's table the figure was drawn from, say)."""
    out = output_path(out_path, "a figure's path")
    if out.suffix.lower() != ".png":
        raise InputError(f"{cut(str(out))}: a figure is written as PNG, and its name must end in .png")
    with atomic_files(out) as (tmp,), quiet_drawing():
        fig.savefig(tmp, dpi=DPI, format="png")
    return out


register_plotter(plot_result)
