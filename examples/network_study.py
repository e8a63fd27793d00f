"""The remedies of issue 12, measured: energy created per communication step and send
period ("end" against "average" wave sampling), drift per link with and without the
tank-paid compensation, the wall, the tracking RMSE under a constant delay, and the power
coupling baseline. Runs the in-process engine; about a minute.

    python examples/network_study.py
"""

from __future__ import annotations

import math

import numpy as np

from channel import ChannelConfig, NetworkConfig
from sysdesc.run.engine import energy_created, run_python

PROFILE = ChannelConfig(profile=((0.0, 0.05), (1.0, 0.4), (2.0, 0.05), (3.0, 0.3), (4.0, 0.1)))
# Gilbert–Elliott with loss only in the bad state: stationary loss p_gb/(p_gb + p_bg) = 10 %
LINKS = {
    "constant 0.2 s": {},
    "(a) profile": {"channel": PROFILE},
    "(b) AR(1) jitter": {"network": NetworkConfig(jitter="ar1", jitter_std=0.03, correlation_time=0.05,
                                                  in_order=True)},
    "(c) Gilbert-Elliott 10 %": {"network": NetworkConfig(loss="gilbert_elliott", p_good_bad=0.025,
                                                          p_bad_good=0.225, loss_good=0.0, loss_bad=1.0)},
}
STEPS = (1e-3, 5e-3, 1e-2, 2e-2, 5e-2)


def work(r) -> float:
    """Work of operator and environment at the end [J]."""
    return float(r["master.work_op"][-1] + r["slave.work_env"][-1])


def coupling_created(r) -> float:
    """max over t of E_ch − Σ E_port [J]: what channel and sampling created, the sides'
    integration error left out (energy_created less each side's eq. 2 residual)."""
    return float(np.max(r["channel.energy"] - r["master.energy_port"] - r["slave.energy_port"]))


def drift(r) -> tuple[float, float]:
    """|p_m − p_s| [m] and |θ_m − θ_s| [rad] at the end."""
    return (math.hypot(r["master.ee_x"][-1] - r["slave.ee_x"][-1], r["master.ee_y"][-1] - r["slave.ee_y"][-1]),
            abs(r["master.ee_theta"][-1] - r["slave.ee_theta"][-1]))


def tracking_rmse(r, delay: float) -> float:
    """RMS over t ≥ T of |p_slave(t) − p_master(t − T)| [m], T a whole number of rows."""
    d = int(round(delay / float(r["time"][1] - r["time"][0])))
    e = np.hypot(r["slave.ee_x"][d:] - r["master.ee_x"][:-d], r["slave.ee_y"][d:] - r["master.ee_y"][:-d])
    return float(np.sqrt(np.mean(e * e)))


def energy_table() -> None:
    print("energy created [J] (max over t; total = stored + in transit + dissipated - work; "
          "coupling = total less the sides' integration error)")
    for scenario in ("obstacle", "free_space"):
        for h in STEPS:
            row = [f"{scenario:10s} h = {h * 1e3:4.0f} ms"]
            for sampling in ("end", "average"):
                r = run_python(scenario, step_size=h, wave_sampling=sampling)
                row.append(f"{sampling}: total {energy_created(r).max():9.3g} coupling {coupling_created(r):9.3g} "
                           f"(/work {coupling_created(r) / work(r):8.2g})")
            print("  " + "   ".join(row))
    for period in (1, 5, 10, 20, 50):
        r = run_python("obstacle", network=NetworkConfig(send_period=period), wave_sampling="average")
        print(f"  obstacle send period {period:2d} steps, average: total {energy_created(r).max():9.3g} "
              f"coupling {coupling_created(r):9.3g}, channel min {r['channel.energy'].min():.3g}")


def drift_table() -> None:
    print("free_space to 10 s, wave_sampling average: drift |p_m - p_s| [m], |th_m - th_s| [rad]; tank min [J]")
    for name, link in LINKS.items():
        for comp in (None, True):
            r = run_python("free_space", stop_time=10.0, wave_sampling="average", drift_compensation=comp, **link)
            dp, dth = drift(r)
            tank = f"tank min {r['slave.tank_energy'].min():.3g}" if comp else ""
            print(f"  {name:26s} {'compensated' if comp else 'none       '} {dp:9.3g} m {dth:9.3g} rad  "
                  f"rmse {tracking_rmse(r, 0.2):.4f} m  created/work {coupling_created(r) / work(r):.2g} {tank}")
        r = run_python("obstacle", wave_sampling="average", drift_compensation=True, **link)
        print(f"  {name:26s} obstacle, compensated: max slave x {r['slave.ee_x'].max():.4f} m")


def power_table() -> None:
    print("power coupling (no scattering), the paper's gains and delay 0.2 s:")
    for scenario in ("free_space", "obstacle"):
        for stop in (6.0, 20.0):
            r = run_python(scenario, coupling="power", stop_time=stop, output_interval=0.01)
            print(f"  {scenario:10s} to {stop:4.0f} s: channel energy min {np.nanmin(r['channel.energy']):.3g} J, "
                  f"max |slave x| {np.nanmax(np.abs(r['slave.ee_x'])):.3g} m, "
                  f"max stored {np.nanmax(r['slave.energy_stored'] + r['master.energy_stored']):.3g} J")


if __name__ == "__main__":
    import argparse
    import sys
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " ")).parse_args()
    try:
        energy_table()
        drift_table()
        power_table()
    except KeyboardInterrupt:
        print("network_study.py: interrupted", file=sys.stderr)
        sys.exit(130)
