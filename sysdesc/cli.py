"""The ``teleop`` command line.

Errors are one line on stderr, ``teleop: error: …``, with exit code 2 for bad usage and 1
for a run that failed; no traceback and no result file.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from .scenarios import SCENARIOS


class UsageError(Exception):
    """Bad input on the command line: exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="teleop", description="Bilateral teleoperation with intrinsically "
                     "passive controllers and wave variables (MODEL.md).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="run a scenario and write a result CSV")
    run.add_argument("scenario", help=f"one of: {', '.join(SCENARIOS)}")
    run.add_argument("--engine", choices=("python",), default="python",
                     help="python: the in-process engine (default)")
    run.add_argument("--step", type=_number, default=1e-3, metavar="H",
                     help="communication step [s] (default 0.001)")
    run.add_argument("--delay", type=_number, default=0.2, metavar="T",
                     help="one-way delay of the channel [s] (default 0.2)")
    run.add_argument("--stop-time", type=_number, default=None, metavar="S",
                     help="stop time [s] (default: the scenario's)")
    run.add_argument("--out", default=None, metavar="FILE.csv",
                     help="result file (default: SCENARIO.csv here); metadata goes beside it as .json")
    build = sub.add_parser("build", help="build MasterSide.fmu, SlaveSide.fmu and Channel.fmu")
    build.add_argument("--out", default=None, metavar="DIR",
                       help="folder for the FMUs (default: build/fmus here)")
    build.add_argument("--force", action="store_true", help="rebuild even if the FMUs are current")
    return parser


def cmd_build(args) -> int:
    from fmus.build import DEFAULT_DIR, build_fmus, is_current

    out = Path(args.out) if args.out else DEFAULT_DIR
    parent = out.parent if str(out.parent) else Path(".")
    if args.out and not parent.is_dir():
        raise UsageError(f"--out: folder {str(parent)!r} does not exist")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: {str(out)!r} is a file, not a folder")
    current = not args.force and is_current(out)
    paths = build_fmus(out, force=args.force)
    print(("up to date: " if current else "built: ") + ", ".join(str(p) for p in paths.values()))
    return 0


def _check_run_args(args) -> None:
    if args.scenario not in SCENARIOS:
        raise UsageError(f"unknown scenario {args.scenario!r}; choose one of {', '.join(SCENARIOS)}")
    if not (args.step > 0.0 and math.isfinite(args.step)):
        raise UsageError(f"--step must be a positive number of seconds, not {args.step}")
    if not (args.delay >= 0.0 and math.isfinite(args.delay)):
        raise UsageError(f"--delay must be a non-negative number of seconds, not {args.delay}")
    if args.stop_time is not None and not (args.stop_time >= 0.0 and math.isfinite(args.stop_time)):
        raise UsageError(f"--stop-time must be a non-negative number of seconds, not {args.stop_time}")
    out = Path(args.out if args.out else f"{args.scenario}.csv")
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.is_dir():
        raise UsageError(f"--out: folder {str(folder)!r} does not exist")
    if out.is_dir():
        raise UsageError(f"--out: {str(out)!r} is a folder, not a file")
    args.out = out


def _summary(result, out: Path) -> str:
    m = result.meta
    ch = m["channel"]
    x = {c: result[c][-1] for c in ("master.ee_x", "master.ee_y", "master.ee_theta",
                                   "slave.ee_x", "slave.ee_y", "slave.ee_theta")}
    env = max(math.hypot(a, b) for a, b in zip(result["slave.env_fx"], result["slave.env_fy"]))
    delay = (f"delay {ch['delay']:g} s = {ch['delay_steps']} steps" if ch["kind"] == "constant"
             else "delay profile")
    rtf = m["real_time_factor"]
    return (f"{m['scenario']} (engine {m['engine']}, h = {m['step']:g} s, {delay}): "
            f"{m['stop_time']:g} s simulated in {m['wall_time']:.2f} s"
            + (f" ({rtf:.1f}x real time)" if rtf else "") + "\n"
            f"  end pose  master ({x['master.ee_x']:.4f}, {x['master.ee_y']:.4f}, {x['master.ee_theta']:.4f})"
            f"  slave ({x['slave.ee_x']:.4f}, {x['slave.ee_y']:.4f}, {x['slave.ee_theta']:.4f})\n"
            f"  peak contact force {env:.2f} N; channel energy min {result['channel.energy'].min():.3g} J\n"
            f"  wrote {out} ({result.data.shape[0]} rows x {result.data.shape[1]} columns) and {out.with_suffix('.json')}")


def cmd_run(args) -> int:
    from .engine import ChannelConfig, run_python
    from .results import write_result

    _check_run_args(args)
    result = run_python(args.scenario, step=args.step, stop_time=args.stop_time,
                        channel=ChannelConfig(delay=args.delay))
    write_result(args.out, result)
    print(_summary(result, args.out))
    return 0


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return {"run": cmd_run, "build": cmd_build}[args.command](args)
    except UsageError as e:
        print(f"teleop: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("teleop: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # a failed run: one line, no traceback
        print(f"teleop: error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
