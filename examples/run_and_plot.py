"""Run the obstacle scenario as a co-simulation of the three FMUs through the Python API,
check it against the in-process engine, and plot it.

    python examples/run_and_plot.py [OUT_FOLDER]

Writes obstacle.csv, its obstacle.json and obstacle.png into OUT_FOLDER (default: here); the
FMUs are built where `teleop run` keeps them (``sysdesc.fmu_dir()``), once.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

import sysdesc


def main(out: Path) -> None:
    fmus = sysdesc.build_fmus(sysdesc.fmu_dir())                     # skipped when already current
    system = sysdesc.teleop_system("obstacle", fmus, sysdesc.ChannelConfig(delay=0.2))
    stiff = {"slave.wall_k": 2e4}                                    # any FMU parameter, by name
    result = sysdesc.simulate(system, step_size=1e-3, output_interval=2e-3, start_values=stiff)
    sysdesc.write_result(out / "obstacle.csv", result)
    result.plot(out / "obstacle.png")

    t = result["time"]
    peak = -result["slave.env_fx"].min()
    holding = -result["slave.env_fx"][np.searchsorted(t, 1.9)]
    print(f"contact force: peak {peak:.1f} N at impact, {holding:.1f} N at t = 1.9 s against the 10 N push;"
          f" real-time factor {result.meta['real_time_factor']:.1f}")
    print(f"wrote {out / 'obstacle.csv'} and {out / 'obstacle.png'}")

    # the check: the in-process engine on the same parameters gives the same numbers
    reference = sysdesc.run_python("obstacle", output_interval=2e-3, start_values=stiff)
    worst = max(np.abs(result[c] - reference[c]).max() for c in result.names if c != "time")
    print(f"co-simulation against the in-process engine, same parameters: largest difference {worst:.1e}"
          f" ({'equal' if worst <= 1e-9 else 'NOT equal'} to 1e-9)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    parser.add_argument("out", nargs="?", default=".", type=Path, metavar="OUT_FOLDER",
                        help="where the result and its figure go (made if missing; default: here)")
    folder = parser.parse_args().out
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        parser.error(f"OUT_FOLDER {str(folder)!r} cannot be a folder ({e.strerror or e})")
    try:
        main(folder)
    except sysdesc.TeleopError as e:
        parser.error(str(e))
    except KeyboardInterrupt:
        print("run_and_plot.py: interrupted", file=sys.stderr)
        sys.exit(130)
