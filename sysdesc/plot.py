"""The paper's figures from a result CSV: master solid, slave dashed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from fmpy.util import read_csv

from .results import atomic_files, sidecar_path


def plot_result(result_path, out_path) -> Path:
    """Write a picture of x against time (Fig. 4), the contact force (Fig. 5), the
    orientation (Fig. 6 left), the x–y path (Fig. 6 right), y against time and the energies."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = read_csv(result_path)
    names = set(r.dtype.names)
    meta = {}
    side = sidecar_path(result_path)
    if side.is_file():
        try:
            meta = json.loads(side.read_text())
        except ValueError:
            meta = {}
    t = r["time"]
    fig, ax = plt.subplots(2, 3, figsize=(15, 8.5), constrained_layout=True)
    title = meta.get("scenario") or meta.get("system") or Path(result_path).stem
    ch = meta.get("channel") or {}
    if ch.get("kind") == "constant":
        title += f" — delay {ch['delay']:g} s"
    elif ch.get("kind") == "profile":
        title += " — varying delay"
    fig.suptitle(f"{title} (engine {meta.get('engine', '?')}): master solid, slave dashed")

    def pair(a, var, label):
        for side, style in (("master", "-"), ("slave", "--")):
            col = f"{side}.{var}"
            if col in names:
                a.plot(t, r[col], style, label=f"{side}", lw=1.4)
        a.set_xlabel("time [s]")
        a.set_ylabel(label)
        a.grid(alpha=0.3)
        a.legend()

    pair(ax[0, 0], "ee_x", "end-effector x [m]")
    ax[0, 0].set_title("position along x (Fig. 4)")
    a = ax[0, 1]
    for col, style, label in (("slave.env_fx", "--", "environment on slave, Fx"),
                              ("slave.env_fy", ":", "environment on slave, Fy"),
                              ("master.op_fx", "-", "operator on master, Fx")):
        if col in names:
            a.plot(t, r[col], style, label=label, lw=1.4)
    a.set(xlabel="time [s]", ylabel="force [N]", title="contact and operator force (Fig. 5)")
    a.grid(alpha=0.3)
    a.legend()
    pair(ax[0, 2], "ee_theta", "end-effector orientation θ [rad]")
    ax[0, 2].set_title("orientation (Fig. 6 left)")
    a = ax[1, 0]
    for side, style in (("master", "-"), ("slave", "--")):
        if f"{side}.ee_x" in names:
            a.plot(r[f"{side}.ee_x"], r[f"{side}.ee_y"], style, label=side, lw=1.4)
    handle = (meta.get("parameters") or {}).get("slave", {})
    if meta.get("scenario") == "handle" or handle.get("environment_model") == 3:
        c = (handle.get("handle_cx", 1.0), handle.get("handle_cy", 0.0))
        rad = handle.get("handle_r", 0.3)
        phi = np.linspace(0, 2 * np.pi, 200)
        a.plot(c[0] + rad * np.cos(phi), c[1] + rad * np.sin(phi), color="grey", lw=0.8, label="handle circle")
    a.set(xlabel="x [m]", ylabel="y [m]", title="path in the plane (Fig. 6 right)")
    a.set_aspect("equal", adjustable="datalim")
    a.grid(alpha=0.3)
    a.legend()
    pair(ax[1, 1], "ee_y", "end-effector y [m]")
    ax[1, 1].set_title("position along y")
    a = ax[1, 2]
    for col, style, label in (("master.energy_stored", "-", "master stored"),
                              ("slave.energy_stored", "--", "slave stored"),
                              ("channel.energy", "-.", "in the channel"),
                              ("master.energy_dissipated", ":", "master dissipated"),
                              ("slave.energy_dissipated", (0, (1, 3)), "slave dissipated")):
        if col in names:
            a.plot(t, r[col], linestyle=style, label=label, lw=1.4)
    a.set(xlabel="time [s]", ylabel="energy [J]", title="energies")
    a.grid(alpha=0.3)
    a.legend()
    return save_figure(fig, out_path)


def save_figure(fig, out_path) -> Path:
    """Write a matplotlib figure as PNG, atomically, and close it."""
    import matplotlib.pyplot as plt
    out = Path(out_path)
    try:
        with atomic_files(out) as (tmp,):
            fig.savefig(tmp, dpi=110, format="png")
    finally:
        plt.close(fig)
    return out
