"""The figure of a result's task: master solid, slave dashed.

Every task gets the positions it is about, its forces, and the energy balance of eq. (2)
per side with its residual; a run whose delay varies also gets the delay over time.

| task | panels |
|---|---|
| free space (Fig. 4) | x and y against time, the operator's force |
| obstacle (Fig. 5) | x against time with the wall, the force on the wall (the paper's sign: pushing is positive) and the operator's force |
| bolt (Fig. 6 left) | the orientation, the operator's moment and the moment at the port |
| handle (Fig. 6 right) | the path with the handle's circle, the force magnitudes, the radius error |

A CSV is read as :func:`sysdesc.compare` reads it, and refused for the same reasons (fewer
than two rows, a time that is not finite or goes backwards). What the figure takes from the
JSON sidecar — ``scenario``, ``system``, ``engine``, ``channel.kind`` and ``channel.delay``,
and the slave's ``environment_model``, ``wall_x``, ``handle_cx``, ``handle_cy`` and
``handle_r`` — must be what a run writes there. A sidecar that is not a JSON object, or one of
those fields that is not of its kind, is refused with one line naming the file and the field,
rather than skipped: drawn without it, the figure would be of another task, or put the wall or
the handle where they were not. So is a task, named there, whose columns the CSV does not have.
"""

from __future__ import annotations

import json
import math
import numbers
import os
from pathlib import Path

import numpy as np

from master_slave import GripHandle, Wall

from ..errors import InputError
from ..files import atomic_files
from ..run.results import Result, read_sidecar, register_plotter, sidecar_path
from .compare import read_table

SIDES = (("master", "-"), ("slave", "--"))
DPI = 110
ENVIRONMENTS = {1: "obstacle", 2: "bolt", 3: "handle"}     # SlaveSide's environment_model
REQUIRED = ("master.ee_x", "slave.ee_x")


def task_of(r: Result) -> str:
    """``free_space``, ``obstacle``, ``bolt`` or ``handle``: the scenario, or what the
    slave's environment model says it is."""
    scenario = r.meta.get("scenario")
    if scenario in ("free_space", "obstacle", "bolt", "handle"):
        return scenario
    model = ((r.meta.get("parameters") or {}).get("slave") or {}).get("environment_model")
    return ENVIRONMENTS.get(model, "free_space")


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
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = result if isinstance(result, Result) else _read(result)
    missing = [c for c in REQUIRED if c not in r]
    if missing:
        raise InputError(f"{r.path or 'the result'} is not a teleoperation result: it has no column {missing[0]!r}")
    _check(r)
    task = task_of(r)
    panels = PANELS[task] + ([_delay] if _delay_varies(r) else []) + [_balance, _residual]
    rows = 2
    cols = -(-len(panels) // rows)
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 8.5), constrained_layout=True, squeeze=False)
    for a, panel in zip(axes.flat, panels):
        panel(a, r)
    for a in list(axes.flat)[len(panels):]:
        a.set_visible(False)
    label = r.meta.get("scenario") or r.meta.get("system") or (r.path.stem if r.path else "result")
    fig.suptitle(f"{label}{_delay_label(r.meta)} (engine {r.meta.get('engine', '?')}): master solid, slave dashed")
    if out is None:
        return fig
    return save_figure(fig, out)


def _read(path) -> Result:
    """The result in a CSV, read as compare reads it, and its sidecar's metadata."""
    table = read_table(path)
    names = table.dtype.names
    return Result(names, np.column_stack([np.asarray(table[n], dtype=float) for n in names]), read_sidecar(path),
                  path)


def _check(r: Result) -> None:
    """Refuse what the figure cannot draw: a field of the sidecar that is not what a run
    writes (the line names the file and the field), or a column its panels need."""
    where = sidecar_path(r.path) if r.path else "the result's metadata"

    def refuse(field, value, kind):
        raise InputError(f"{where}: {field} must be {kind}, not {json.dumps(value, default=repr)}")

    def mapping(field, value):
        if value is not None and not isinstance(value, dict):
            refuse(field, value, "an object")
        return value or {}

    def number(field, value, positive=False):
        # bool is an int to Python, but true is no coordinate
        if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Real)
                                  or not math.isfinite(value) or (positive and not value > 0)):
            refuse(field, value, "a positive number" if positive else "a finite number")

    for field in ("scenario", "system", "engine"):
        if r.meta.get(field) is not None and not isinstance(r.meta[field], str):
            refuse(field, r.meta[field], "a string")
    channel = mapping("channel", r.meta.get("channel"))
    if channel.get("kind") is not None and not isinstance(channel["kind"], str):
        refuse("channel.kind", channel["kind"], "a string")
    if channel.get("kind") == "constant":
        if channel.get("delay") is None:
            raise InputError(f"{where}: channel.delay is missing, and channel.kind is 'constant'")
        number("channel.delay", channel["delay"])
    slave = mapping("parameters.slave", mapping("parameters", r.meta.get("parameters")).get("slave"))
    number("parameters.slave.environment_model", slave.get("environment_model"))
    for name in ("wall_x", "handle_cx", "handle_cy"):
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


def _delay_label(meta: dict) -> str:
    ch = meta.get("channel") or {}
    if ch.get("kind") == "constant":
        return f" — delay {ch['delay']:g} s"
    return " — varying delay" if ch.get("kind") in ("profile", "jitter") else ""


def _delay_varies(r: Result) -> bool:
    if (r.meta.get("channel") or {}).get("kind") in ("profile", "jitter"):
        return True
    # from the first step on: at t0 no wave has been delivered yet, and the delay reads 0
    return any(c in r and len(r[c]) > 2 and np.ptp(r[c][1:]) > 0
               for c in ("channel.delay_to_slave", "channel.delay_to_master"))


def _finish(a, xlabel, ylabel, title):
    a.set(xlabel=xlabel, ylabel=ylabel, title=title)
    a.grid(alpha=0.3)
    # a panel whose columns the result lacks is left empty, and an empty legend is a warning
    if a.get_legend_handles_labels()[0]:
        a.legend(fontsize=8)


def _pair(a, r: Result, var: str, ylabel: str, title: str):
    for side, style in SIDES:
        if f"{side}.{var}" in r:
            a.plot(r["time"], r[f"{side}.{var}"], style, label=side, lw=1.4)
    _finish(a, "time [s]", ylabel, title)


def _columns(a, r: Result, title: str, ylabel: str, lines):
    """Lines (label, style, values) against time."""
    for label, style, values in lines:
        a.plot(r["time"], values, linestyle=style, label=label, lw=1.4)
    _finish(a, "time [s]", ylabel, title)


def _slave_parameter(r: Result, name: str, default):
    return ((r.meta.get("parameters") or {}).get("slave") or {}).get(name, default)


def _x(a, r):
    _pair(a, r, "ee_x", "end-effector x [m]", "position along x (Fig. 4)")


def _y(a, r):
    _pair(a, r, "ee_y", "end-effector y [m]", "position along y")


def _x_and_wall(a, r):
    x_w = _slave_parameter(r, "wall_x", Wall().x_w)
    a.axhline(x_w, color="grey", lw=1.0, label=f"wall, x = {x_w:g} m")
    _pair(a, r, "ee_x", "end-effector x [m]", "position along x, and the wall (Fig. 5)")


def _operator_force(a, r):
    _columns(a, r, "operator's force on the master", "force [N]",
             [(f"operator {c[-2:]}", "-", r[f"master.op_{c}"]) for c in ("fx", "fy") if f"master.op_{c}" in r])


def _wall_force(a, r):
    _columns(a, r, "force on the wall and operator's force (Fig. 5)", "force [N]",
             [("on the wall, Fx (= −env_fx)", "--", -r["slave.env_fx"]), ("operator on master, Fx", "-", r["master.op_fx"])])


def _theta(a, r):
    _pair(a, r, "ee_theta", "end-effector orientation θ [rad]", "orientation (Fig. 6 left)")


def _moments(a, r):
    _columns(a, r, "moments", "moment [N m]",
             [("operator on master", "-", r["master.op_m"]), ("environment on slave", "--", r["slave.env_m"])])


def _path(a, r):
    for side, style in SIDES:
        a.plot(r[f"{side}.ee_x"], r[f"{side}.ee_y"], style, label=side, lw=1.4)
    c, rad = _handle(r)
    phi = np.linspace(0, 2 * np.pi, 200)
    a.plot(c[0] + rad * np.cos(phi), c[1] + rad * np.sin(phi), color="grey", lw=0.8, label="handle circle")
    a.set_aspect("equal", adjustable="datalim")
    _finish(a, "x [m]", "y [m]", "path in the plane (Fig. 6 right)")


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
    _columns(a, r, "radius error |p − c| − r", "[m]",
             [(side, style, np.hypot(r[f"{side}.ee_x"] - cx, r[f"{side}.ee_y"] - cy) - rad) for side, style in SIDES])


def _delay(a, r):
    _columns(a, r, "end-to-end delay of the wave delivered", "delay [s]",
             [(f"to the {d}", style, r[f"channel.delay_to_{d}"]) for d, style in (("slave", "--"), ("master", "-"))
              if f"channel.delay_to_{d}" in r])


def _balance_terms(r, side):
    work = r[f"{side}.work_op"] if side == "master" else r[f"{side}.work_env"]
    stored = r[f"{side}.energy_stored"] - r[f"{side}.energy_stored"][0]
    return stored, work - r[f"{side}.energy_port"] - r[f"{side}.energy_dissipated"]


def _balance(a, r):
    lines = []
    for side, style in SIDES:
        if f"{side}.energy_stored" in r:
            stored, supplied = _balance_terms(r, side)
            lines += [(f"{side}: stored − stored(0)", style, stored),
                      (f"{side}: work − port − dissipated", ":" if side == "master" else "-.", supplied)]
    if "channel.energy" in r:
        lines.append(("in the channel", (0, (1, 3)), r["channel.energy"]))
    _columns(a, r, "energy balance of each side (eq. 2)", "energy [J]", lines)


def _residual(a, r):
    lines = []
    for side, style in SIDES:
        if f"{side}.energy_stored" in r:
            stored, supplied = _balance_terms(r, side)
            lines.append((side, style, stored - supplied))
    _columns(a, r, "residual of eq. (2): stored − stored(0) − (work − port − dissipated)", "energy [J]", lines)


PANELS = {
    "free_space": [_x, _y, _operator_force],
    "obstacle": [_x_and_wall, _wall_force, _y],
    "bolt": [_theta, _moments, _x],
    "handle": [_path, _force_magnitudes, _radius_error],
}
# the columns each task's panels cannot be drawn without (the others skip a missing column)
NEEDS = {
    "free_space": (),
    "obstacle": ("slave.env_fx", "master.op_fx"),
    "bolt": ("master.op_m", "slave.env_m"),
    "handle": ("master.ee_y", "slave.ee_y", "master.op_fx", "master.op_fy", "slave.env_fx", "slave.env_fy"),
}


def save_figure(fig: object, out_path: str | os.PathLike) -> Path:
    """Write a matplotlib figure as PNG, atomically, and close it."""
    import matplotlib.pyplot as plt
    out = Path(out_path)
    try:
        with atomic_files(out) as (tmp,):
            fig.savefig(tmp, dpi=DPI, format="png")
    finally:
        plt.close(fig)
    return out


register_plotter(plot_result)
