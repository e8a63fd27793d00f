"""The ``teleop`` commands: a thin shell over the library (``import sysdesc``), started by
:func:`sysdesc.cli.main`.

Errors are one line on stderr, ``teleop: error: …``, with exit code 2 for bad input (a
:class:`~sysdesc.errors.InputError`: usage, files, system descriptions, parameters) and 1
for a run that failed; no traceback and no result file.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import decimal
import errno
import math
import os
import re
import sys
from pathlib import Path

from channel import DEFAULT_DELAY, ChannelConfig
from channel.delay import cut
from fmus.parameters import SAME_DELAY

from . import errors, files
from .errors import first_line, say
from .description.scenarios import SCENARIOS
from .description.system import DEFAULT_STEP_SIZE as DEFAULT_STEP
from .files import input_file
from .run.scaffold import MAX_STEPS

EXIT_FAILED, EXIT_USAGE = 1, 2


class UsageError(errors.InputError):
    """Bad use of the command line: exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(message)


def _negative_values(argv: list[str]) -> list[str]:
    """argv with a negative number after a long option joined to it (``--delay=-1e-3``):
    argparse takes only ``-1`` and ``-0.5`` for numbers, and ``-1e-3`` or ``-inf`` for an
    option of their own, which would hide the option's own refusal of a negative value."""
    out = []
    for token in argv:
        if out and out[-1].startswith("--") and out[-1] != "--" and "=" not in out[-1] \
                and token.startswith("-") and _is_float(token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


HANDED_TO = {"fmu": "handed to the FMU engine", "python": "run one by one in process (batches too small)"}
MAX_WHOLE = 2**63 - 1        # past every whole option's own bound, and what a C int64 holds


def _whole(text: str) -> int:
    """A whole number, also written as a float is ("1e8", "1e+08", the form --help prints),
    of at most MAX_WHOLE in magnitude."""
    try:
        value = int(text)
    except ValueError:
        try:
            value = decimal.Decimal(text.strip())
        except decimal.InvalidOperation:
            value = None
        if value is None or not value.is_finite() or value != value.to_integral_value():
            raise argparse.ArgumentTypeError(f"{cut(repr(text))} is not a whole number") from None
    # before int(): turning 1e1000000 into an int took minutes, in C, deaf to signals
    if decimal.Decimal(value).copy_abs() > MAX_WHOLE:      # copy_abs: no context to overflow
        raise argparse.ArgumentTypeError(f"{cut(repr(text))} is out of range: at most {MAX_WHOLE} (2**63 - 1) "
                                         "in magnitude")
    return int(value)


def _add_system_options(p, step_default_text=f"{DEFAULT_STEP:g}, or the archive's"):
    p.add_argument("--step", type=_number, default=None, metavar="H",
                   help=f"communication step [s] (default {step_default_text})")
    p.add_argument("--delay", type=_number, default=None, metavar="T",
                   help=f"one-way delay of the channel [s] (default {DEFAULT_DELAY:g}), both ways unless "
                        "--delay-back (or an archive's delay_back) gives the way back")
    p.add_argument("--delay-back", type=_number, default=None, metavar="T2",
                   help="one-way delay from slave to master [s], when it is not --delay's")
    p.add_argument("--delay-profile", default=None, metavar="FILE.csv",
                   help="a varying delay: CSV of (time [s], delay [s]) rows, linear in between")
    p.add_argument("--jitter", type=_number, default=None, metavar="STD",
                   help="Gaussian jitter of the delay, standard deviation [s]")
    p.add_argument("--seed", type=_whole, default=None, metavar="N",
                   help="seed of the jitter and of the network's loss (default 0)")
    p.add_argument("--set", action="append", default=[], metavar="COMPONENT.PARAMETER=VALUE",
                   help="override a parameter of a component; repeatable")
    _add_network_options(p)


def _add_network_options(p):
    g = p.add_argument_group("packet network and remedies (issue 12; see docs/drift_compensation.md)")
    g.add_argument("--send-period", type=_whole, default=None, metavar="N",
                   help="a packet every N communication steps (default 1)")
    g.add_argument("--jitter-model", choices=("gaussian", "exponential", "ar1"), default=None,
                   help="per-packet jitter: independent Gaussian (std --jitter), shifted exponential "
                        "(mean --jitter), or AR(1) (std --jitter, --correlation-time)")
    g.add_argument("--correlation-time", type=_number, default=None, metavar="TAU",
                   help="correlation time of AR(1) jitter [s] (default 0.1)")
    g.add_argument("--trace", default=None, metavar="FILE.csv",
                   help="replay a recorded (send_time, delay) trace; an empty or NaN delay is a lost packet")
    g.add_argument("--in-order", action="store_true", help="no packet overtakes an earlier one (FIFO link)")
    g.add_argument("--loss", type=_number, default=None, metavar="P", help="Bernoulli packet loss, probability P")
    g.add_argument("--gilbert-elliott", type=_number, nargs=4, default=None,
                   metavar=("P_GB", "P_BG", "L_GOOD", "L_BAD"),
                   help="bursty loss: good→bad and bad→good transition and per-state loss probabilities")
    g.add_argument("--playout", type=_number, default=None, metavar="T_BUF",
                   help="a playout (de-jitter) buffer: packet i plays at t_i + T_BUF [s]")
    g.add_argument("--missing", choices=("hold", "zero"), default=None,
                   help="a missing sample (lost, late) is held, paid from the energy credit, or zero (default hold)")
    g.add_argument("--wave-sampling", choices=("end", "average"), default="end",
                   help="send the wave at the end of a step (default) or its step average (passive at any step)")
    g.add_argument("--drift-compensation", action="store_true",
                   help="remove the drift on the slave, paid from an energy tank its dissipation fills")
    g.add_argument("--coupling", choices=("wave", "power"), default="wave",
                   help="wave variables (default) or the baseline without scattering: velocity forward, force back")


EXAMPLES = """examples:
  teleop run free_space                          the paper's Fig. 4: free_space.csv and .json here
  teleop run obstacle --delay 0.5 --set slave.wall_k=2e4
  teleop run handle --engine python --step 0.002 --output-interval 0.01
  teleop ssp obstacle --out obstacle.ssp && teleop run obstacle.ssp
  teleop plot obstacle.csv                       the figure of the task: obstacle.png
  teleop compare obstacle.csv tests/references/obstacle.csv --tolerance slave.env_fx=1
  teleop sweep examples/sweep_obstacle.toml --workers 2
  teleop params slave                            every parameter of SlaveSide, with unit and range
"""

RUN_EXAMPLES = """examples:
  teleop run free_space
  teleop run obstacle --engine python --delay 0.1 --stop-time 3
  teleop run bolt --delay-profile profile.csv --output-interval 0.01 --out bolt.csv
  teleop run handle --set master.hand_k=2000 --algorithm gauss-seidel
  teleop run obstacle.ssp --stop-time 2
"""


def _subparser(sub, name, help_text, epilog=None):
    return sub.add_parser(name, help=help_text, description=help_text[0].upper() + help_text[1:] + ".",
                          epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return f"teleop (ipc-teleop) {version('ipc-teleop')}"
    except PackageNotFoundError:
        return "teleop (ipc-teleop, not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="teleop", description="Bilateral teleoperation with intrinsically "
                     "passive controllers and wave variables, as an FMI co-simulation.",
                     epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    _add_run(_subparser(sub, "run", "run a scenario or an .ssp archive and write a result CSV", RUN_EXAMPLES))
    ssp = _subparser(sub, "ssp", "write a scenario as a self-contained SSP 1.0 archive",
                     "example:\n  teleop ssp obstacle --delay 0.1 --out obstacle.ssp\n")
    ssp.add_argument("scenario", help=f"one of {', '.join(SCENARIOS)}")
    _add_system_options(ssp, f"{DEFAULT_STEP:g}")
    ssp.add_argument("--out", required=True, metavar="FILE.ssp", help="the archive to write")
    _subparser(sub, "scenarios", "list the scenarios, a line each",
               "example:\n  teleop scenarios && teleop run handle\n")
    params = _subparser(sub, "params", "list the parameters of the FMUs: default, unit, range, description",
                        "example:\n  teleop params channel\n")
    params.add_argument("component", nargs="?", default=None, choices=("master", "channel", "slave"),
                        help="one component (default: all three)")
    params.add_argument("--fmu-dir", default=None, metavar="DIR", help="the FMUs to read (default: the cache)")
    _add_sweep(sub)
    build = _subparser(sub, "build", "build MasterSide.fmu, SlaveSide.fmu and Channel.fmu",
                       "example:\n  teleop build --out build/fmus && teleop run free_space --fmu-dir build/fmus\n")
    build.add_argument("--out", default=None, metavar="DIR", help="folder for the FMUs (default: build/fmus here)")
    build.add_argument("--force", action="store_true", help="rebuild even if the FMUs are current")
    _add_compare(sub)
    plot = _subparser(sub, "plot", "draw the figure of a result's task",
                      "example:\n  teleop run obstacle && teleop plot obstacle.csv --out fig5.png\n")
    plot.add_argument("result", metavar="RESULT.csv")
    plot.add_argument("--out", default=None, metavar="FIG.png", help="picture to write (default: RESULT.png)")
    return parser


def _add_run(run):
    run.add_argument("target", metavar="SCENARIO|FILE.ssp", help=f"one of {', '.join(SCENARIOS)}, or an .ssp file")
    run.add_argument("--engine", choices=("fmu", "python"), default="fmu",
                     help="fmu: the three FMUs on the orchestrator (default); python: the in-process engine")
    _add_system_options(run)
    run.add_argument("--algorithm", choices=("jacobi", "gauss-seidel"), default="jacobi",
                     help="co-simulation master algorithm, on both engines (default jacobi)")
    run.add_argument("--stop-time", type=_number, default=None, metavar="S",
                     help="stop time [s] (default: the scenario's or the archive's)")
    run.add_argument("--output-interval", type=_number, default=None, metavar="DT",
                     help="time between recorded rows [s], a whole number of steps (default: every step)")
    run.add_argument("--out", default=None, metavar="FILE.csv",
                     help="result file (default: NAME.csv here); metadata goes beside it as .json")
    run.add_argument("--fmu-dir", default=None, metavar="DIR",
                     help="the FMUs to run, as `teleop build --out DIR` writes them (default: the cache, "
                          "built on first use)")
    run.add_argument("--max-steps", type=_whole, default=None, metavar="N",
                     help=f"refuse a run of more communication steps than N, or of more RK4 substeps on a side "
                          f"(default {MAX_STEPS:.0e})")


def _add_sweep(sub):
    sweep = _subparser(sub, "sweep", "run a parameter sweep on Dask (a local cluster by default)",
                       "example:\n  teleop sweep examples/sweep_obstacle.toml --out obstacle.parquet\n")
    sweep.add_argument("spec", metavar="SPEC.toml")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="an existing Dask scheduler, e.g. tcp://host:8786 (default: a LocalCluster)")
    sweep.add_argument("--workers", type=_whole, default=2, metavar="N",
                       help="worker processes of the LocalCluster (default 2)")
    sweep.add_argument("--out", default=None, metavar="RESULTS.parquet",
                       help="the table of results, .parquet or .csv (default: SPEC.parquet here)")
    splot = _subparser(sub, "sweep-plot", "draw a heat map of a metric over two swept parameters",
                       "example:\n  teleop sweep-plot obstacle.parquet --x T --y b --metric pos_rmse\n")
    splot.add_argument("results", metavar="RESULTS.parquet")
    splot.add_argument("--x", required=True, help="parameter along x")
    splot.add_argument("--y", required=True, help="parameter along y")
    splot.add_argument("--metric", required=True, help="metric to colour, e.g. pos_rmse")
    splot.add_argument("--out", default=None, metavar="FIG.png", help="picture (default: RESULTS-METRIC.png)")


def _add_compare(sub):
    cmp_ = _subparser(sub, "compare", "compare a result with a reference (fmpy's validate_result)",
                      "examples:\n  teleop compare run.csv ref.csv --tolerance 1e-6\n"
                      "  teleop compare run.csv ref.csv --tolerance slave.env_fx=0.5 --tolerance 1e-3\n")
    cmp_.add_argument("result", metavar="RESULT.csv")
    cmp_.add_argument("reference", metavar="REFERENCE.csv")
    cmp_.add_argument("--columns", nargs="+", default=None, metavar="COLUMN",
                      help="columns to compare (default: all the two files share)")
    cmp_.add_argument("--tolerance", action="append", default=[], metavar="[COLUMN=]TOL",
                      help="also fail a column whose max |error| exceeds TOL (in its own units); "
                           "COLUMN=TOL for one column; repeatable")


# -- checks --------------------------------------------------------------------------------------

def _check_time(name, value, positive=False, signed=False):
    if value is None:
        return None
    ok = value > 0.0 if positive else signed or value >= 0.0
    if not (ok and math.isfinite(value)):
        kind = "positive" if positive else "finite" if signed else "non-negative"
        raise UsageError(f"{name} must be a {kind} number of seconds, not {value}")
    return value


def _check_out_text(path_text) -> None:
    """Refuse an ``--out`` that names no file (``files.check_output_name``): '' was taken
    for not given, and the default file written."""
    try:
        files.check_output_name(path_text, "--out")
    except errors.InputError as e:
        raise UsageError(str(e)) from None


def _check_out(path_text, default, suffixes=None, inputs=()):
    """The output path: a new file or a regular one, in a folder that exists, with one of
    ``suffixes``, that is neither of the ``inputs`` ((option, path) pairs), nor is its
    JSON sidecar (a result CSV's)."""
    _check_out_text(path_text)
    out = Path(default if path_text is None else path_text)
    if suffixes and out.suffix.lower() not in suffixes:
        raise UsageError(f"--out: {str(out)!r} must end in {' or '.join(suffixes)}")
    try:
        files.writable_target(out)
    except errors.InputError as e:
        raise UsageError(f"--out: {e}") from None
    from .run.results import sidecar_path
    written = [out] + ([sidecar_path(out)] if out.suffix.lower() == ".csv" else [])
    for option, given in inputs:
        for target in written:
            if given and target.exists() and Path(given).exists() and os.path.samefile(target, given):
                raise UsageError(f"--out {out} would write over {option} {given}, which the command reads; "
                                 "choose another --out")
    return out


def _channel_config(args) -> ChannelConfig:
    from .description.system import read_delay_profile
    _check_time("--delay", args.delay)
    _check_time("--delay-back", args.delay_back)
    _check_time("--jitter", args.jitter)
    profile = None
    if args.delay_profile:
        try:
            profile = read_delay_profile(args.delay_profile)
        except errors.InputError as e:
            raise UsageError(f"--delay-profile: {e}") from None
    try:
        return ChannelConfig(delay=DEFAULT_DELAY if args.delay is None else args.delay, profile=profile,
                             jitter=args.jitter or 0.0, seed=args.seed or 0, delay_back=args.delay_back)
    except ValueError as e:
        raise UsageError(str(e)) from None


def _start_values(sets) -> dict:
    """``--set COMPONENT.PARAMETER=VALUE`` options as start values (checked when bound)."""
    out = {}
    for text in sets:
        name, eq, value = text.partition("=")
        if not (eq and "." in name):
            raise UsageError(f"--set {text!r}: expected COMPONENT.PARAMETER=VALUE")
        if name.strip() in out:
            raise UsageError(f"--set {name.strip()} is given twice ({out[name.strip()]} and {value.strip()}); give it once")
        out[name.strip()] = value.strip()
    return out


def _channel_start_values(config: ChannelConfig, args) -> dict:
    """The channel parameters that --delay, --delay-back, --delay-profile, --jitter and --seed give."""
    from .description.system import channel_parameters
    params = channel_parameters(config)
    # on the packet network --jitter is its jitter_std (or mean), not the lines' jitter
    own = ("delay", "delay_back", "delay_profile", "seed") + (() if _network_given(args) else ("jitter",))
    keys = [key for key in own if getattr(args, key) is not None]
    return {f"channel.{key}": params[key] for key in keys}


def _scenario_or_ssp(text):
    if not text.strip():                  # Path('') is '.', a folder
        raise UsageError(f"{text!r} names no scenario or file; choose one of {', '.join(SCENARIOS)}, "
                         "or give an .ssp file")
    if text in SCENARIOS:
        return SCENARIOS[text], None
    p = Path(text)
    if p.suffix.lower() == ".ssp" or os.sep in text or p.exists():
        return None, input_file(p)
    raise UsageError(f"unknown scenario {text!r}; choose one of {', '.join(SCENARIOS)}, or give an .ssp file")


# -- commands ------------------------------------------------------------------------------------

def _summary(result, out: Path, label: str) -> str:
    m = result.meta
    rtf = m.get("real_time_factor")
    # the time simulated, from the start (an archive may start before 0): steps × h
    since = f" (from {m['start_time']:g} s)" if m.get("start_time") else ""
    if m.get("stop_time_from") == "default":
        since += " to the default stop time (the archive gives none)"
    return (f"{label}: {m['steps'] * m['step']:g} s simulated{since} in {m['wall_time']:.2f} s"
            + (f" ({rtf:.1f}x real time)" if rtf else "")
            + f", engine {m['engine']}, h = {m['step']:g} s; wrote {out} ({m['rows']} row{'s' * (m['rows'] != 1)}) and "
            f"{_sidecar_shown(out)}")


def _sidecar_shown(out: Path) -> str:
    """The JSON written beside ``out``: by its name, or by its path when a link put it elsewhere."""
    from .run.results import sidecar_path
    side = sidecar_path(out)
    return side.name if side == out.with_suffix(".json") else str(side)


NETWORK_OPTIONS = ("send_period", "jitter_model", "correlation_time", "trace", "in_order", "loss", "gilbert_elliott",
                   "playout", "missing")


def _network_given(args) -> bool:
    """Whether any option of the packet network was given."""
    return any(getattr(args, name) is not None and getattr(args, name) is not False for name in NETWORK_OPTIONS)


def _network_config(args, config: ChannelConfig):
    """The packet network the options ask for (a NetworkConfig), or None for the delay lines."""
    if not _network_given(args):
        return None
    from channel import NetworkConfig
    if args.loss is not None and args.gilbert_elliott is not None:
        raise UsageError("--loss and --gilbert-elliott are two loss models; give one")
    if args.correlation_time is not None and args.jitter_model != "ar1":
        raise UsageError("--correlation-time is for --jitter-model ar1")
    for option, value in (("--delay", args.delay), ("--delay-back", args.delay_back), ("--jitter", args.jitter),
                          ("--delay-profile", args.delay_profile)):
        if args.trace and value not in (None, ""):
            raise UsageError(f"--trace gives every packet's delay, and {option} would go unused; give one")
    settings = dict(send_period=1 if args.send_period is None else args.send_period, delay=config.delay,
                    profile=config.profile, seed=config.seed, delay_back=config.delay_back, in_order=args.in_order,
                    missing=args.missing or "hold")
    if args.jitter_model:
        if not config.jitter:
            raise UsageError("--jitter-model needs --jitter STD (the mean, for exponential) > 0")
        # the one of the two the model draws from: an exponential's mean, the others' deviation
        settings.update({"jitter": args.jitter_model,
                         "jitter_mean" if args.jitter_model == "exponential" else "jitter_std": config.jitter})
        if args.correlation_time is not None:
            settings["correlation_time"] = args.correlation_time
    elif config.jitter:
        settings.update(jitter="gaussian", jitter_std=config.jitter)
    if args.trace:
        input_file(args.trace, "--trace")
        settings["trace"] = str(args.trace)
    if args.loss is not None:
        settings.update(loss="bernoulli", loss_probability=args.loss)
    if args.gilbert_elliott is not None:
        settings.update(zip(("p_good_bad", "p_bad_good", "loss_good", "loss_bad"), args.gilbert_elliott),
                        loss="gilbert_elliott")
    if args.playout is not None:
        settings.update(receiver="playout", playout_delay=args.playout)
    try:
        return NetworkConfig(**settings)
    except (TypeError, ValueError) as e:
        raise UsageError(f"network: {str(e).splitlines()[0]}") from None


def _remedies(args, config: ChannelConfig) -> dict:
    """The keyword arguments of the remedies for ``run_python`` (empty: none)."""
    network = _network_config(args, config)
    out = {}
    if network is not None:
        out["network"] = network
    if args.wave_sampling != "end":
        out["wave_sampling"] = args.wave_sampling
    if args.drift_compensation:
        out["drift_compensation"] = True
    if args.coupling != "wave":
        out["coupling"] = args.coupling
    return out


def _remedy_options(args, remedies: dict) -> list[str]:
    """The options of the packet network and the remedies that were given."""
    given = [f"--{name.replace('_', '-')}" for name in NETWORK_OPTIONS + ("drift_compensation",)
             if getattr(args, name) is not None and getattr(args, name) is not False]
    return given + [f"--{k.replace('_', '-')} {v}" for k, v in remedies.items() if k in ("wave_sampling", "coupling")]


def _check_channel_options(args) -> None:
    """Options that contradict each other, or that nothing would use."""
    for option, value in (("--delay-profile", args.delay_profile), ("--trace", args.trace)):
        if value is not None and not str(value).strip():
            raise UsageError(f"{option} {value!r} names no file")
    if args.delay is not None and args.delay_profile:
        raise UsageError("--delay and --delay-profile both set the channel's delay; give one")
    if args.delay_back is not None and args.delay_profile:
        raise UsageError("--delay-back and --delay-profile: the profile gives both directions' delay; give one")
    if args.seed is not None and not (args.jitter or args.loss is not None or args.gilbert_elliott):
        raise UsageError("--seed seeds the jitter and the network's loss; it needs --jitter STD > 0, --loss or "
                         "--gilbert-elliott")
    given = {}
    for option, key in (("--delay", "delay"), ("--delay-back", "delay_back"), ("--delay-profile", "delay_profile"),
                        ("--jitter", "jitter"), ("--seed", "seed")):
        if getattr(args, key) not in (None, ""):
            # a constant delay and a profile are one choice: either option makes both
            for k in (("delay", "delay_profile") if key in ("delay", "delay_profile") else (key,)):
                given.setdefault(f"channel.{k}", option)
    network = [f"--{name.replace('_', '-')}" for name in NETWORK_OPTIONS if getattr(args, name) not in (None, False)]
    if network:
        # the network options make the whole NetworkConfig, every parameter of it
        from channel import NetworkConfig
        from fmus.parameters import NETWORK_RENAME, NETWORK_SHARED
        label = network[0] if len(network) == 1 else f"the network options ({', '.join(network)})"
        for f in dataclasses.fields(NetworkConfig):
            if f.name not in NETWORK_SHARED:
                given.setdefault(f"channel.{NETWORK_RENAME.get(f.name, f.name)}", label)
        given.setdefault("channel.network", label)
    for key in _start_values(args.set):
        if key in given:
            raise UsageError(f"--set {key} and {given[key]} both set {key}; give one")


def _fmus(args) -> tuple[dict, Path]:
    """The FMUs of a run: those in --fmu-dir (as `teleop build` wrote them), or the cache's."""
    from fmus.build import build_fmus, fmu_dir, fmu_paths
    if getattr(args, "fmu_dir", None) is None:           # `teleop ssp` has no --fmu-dir
        cache = fmu_dir()
        made = not os.path.lexists(cache)
        try:
            return build_fmus(cache), cache / "unzipped"
        except OSError as e:
            if made:
                with contextlib.suppress(OSError):
                    cache.rmdir()       # the folder it made, empty: a full disk left it behind
            # FileExistsError: a file where the folder would be
            reason = "a file is in the way" if isinstance(e, FileExistsError) else e.strerror or e
            if isinstance(e, IsADirectoryError) and e.filename:
                reason = f"{reason}: {Path(e.filename).name}"
            line = f"cannot build the FMUs into {cache} ({reason})"
            if e.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
                raise RuntimeError(line) from None      # a full disk fails the work (exit 1), as `teleop build`
            raise UsageError(f"{line}; set TELEOP_FMU_CACHE to a folder that can be written, or give --fmu-dir") from None
    if args.fmu_dir == "":
        raise UsageError("--fmu-dir '' names no folder")        # as a Path, '.': as --out '' is refused
    folder = Path(args.fmu_dir)
    paths = fmu_paths(folder)
    try:
        if folder.is_file():
            raise UsageError(f"--fmu-dir: {cut(str(folder))!r} is a file, not the folder `teleop build --out` writes")
        missing = [str(p) for p in paths.values() if not p.is_file()]
    except OSError as e:            # a folder on the way that cannot be entered, a name too long
        raise UsageError(f"--fmu-dir: {cut(str(folder))!r} cannot be read ({e.strerror})") from None
    if missing:
        raise UsageError(f"--fmu-dir: {missing[0]} does not exist (write them with `teleop build --out {folder}`)")
    from fmpy import read_model_description
    for name, path in paths.items():
        # a file of the right name that is another FMU ran, or was listed, as this one
        try:
            model = read_model_description(str(path)).modelName
        except Exception as e:
            raise UsageError(f"--fmu-dir: {path} is not an FMU that can be read ({type(e).__name__})") from None
        if model != name:
            raise UsageError(f"--fmu-dir: {path} is the FMU of {model!r}, not of {name!r}")
    return paths, None


def _replaced_on_archive(system, args) -> dict:
    """The start values that undo what an archive's channel binds and an option replaces: a
    constant delay replaces its profile, a profile its delay back, as they would replace each
    other on a scenario. Only what it binds: an archive of a Channel without ``delay_back``
    runs with a profile as it did before there was one."""
    try:
        bound = system.component("channel").parameters
    except KeyError:
        return {}
    out = {}
    if args.delay_back is not None and args.delay is None and bound.get("delay_profile"):
        raise UsageError(f"--delay-back: {args.target}'s channel has a delay profile, which gives both "
                         "directions' delay; give --delay too (it replaces the profile)")
    if args.delay is not None and bound.get("delay_profile"):
        out["channel.delay_profile"] = ""
    back = bound.get("delay_back", SAME_DELAY)
    if args.delay_profile and not (isinstance(back, (int, float)) and back < 0):
        out["channel.delay_back"] = SAME_DELAY
    return out


def cmd_run(args: argparse.Namespace) -> int:
    from . import run_python, simulate
    scenario, ssp_path = _scenario_or_ssp(args.target)
    _check_time("--step", args.step, positive=True)
    # an archive may start before 0 (its stop is checked against its start, below)
    _check_time("--stop-time", args.stop_time, signed=ssp_path is not None)
    _check_time("--output-interval", args.output_interval, positive=True)
    _check_channel_options(args)
    config = _channel_config(args)
    out = _check_out(args.out, f"{scenario.name if scenario else ssp_path.stem}.csv", (".csv",),
                     inputs=(("--delay-profile", args.delay_profile), ("--trace", args.trace),
                             ("the archive", ssp_path)))
    start_values = {**_channel_start_values(config, args), **_start_values(args.set)}
    options = dict(stop_time=args.stop_time, output_interval=args.output_interval, progress=True, out=out,
                   start_values=start_values, algorithm=args.algorithm,
                   max_steps=MAX_STEPS if args.max_steps is None else args.max_steps)
    remedies = _remedies(args, config)
    if args.fmu_dir is not None and (args.engine == "python" or ssp_path is not None):
        raise UsageError("--fmu-dir: " + ("the in-process engine runs no FMUs" if args.engine == "python"
                                          else f"{args.target} carries its own FMUs"))
    if args.engine == "python":
        if ssp_path is not None:
            raise UsageError("--engine python runs the built-in scenarios; an .ssp file needs --engine fmu")
        result = run_python(scenario, step_size=args.step or DEFAULT_STEP,
                            channel=None if "network" in remedies else config, **remedies, **options)
        label = scenario.name
    elif remedies and ssp_path is not None:
        raise UsageError(f"{_remedy_options(args, remedies)[0]}: an archive carries its channel and remedies; "
                         "write them into it with `teleop ssp … --out FILE.ssp`")
    elif ssp_path is not None:
        from . import Package
        with Package(ssp_path) as pkg:
            options["start_values"] = {**_replaced_on_archive(pkg.system, args), **start_values}
            step = args.step or pkg.step or DEFAULT_STEP
            _check_options_on_archive(pkg.system, args, step, options, start_values)
            # SSP gives no default stop time: the run's summary says where it took its own
            given = "--stop-time" if args.stop_time is not None else "archive" if pkg.stop_time_given else "default"
            try:
                result = simulate(pkg.system, step_size=step, meta={"source": str(ssp_path), "stop_time_from": given},
                                  **options)
            except errors.InputError as e:
                # what the archive describes (its experiment's times and step too): the line
                # names it, as its reading's errors do
                text = str(e)
                raise type(e)(text if text.startswith(str(ssp_path)) else f"{ssp_path}: {text}") from None
        label = ssp_path.name
    else:
        from . import teleop_system
        fmus, cache = _fmus(args)
        system = teleop_system(scenario, fmus, None if "network" in remedies else config, **remedies)
        result = simulate(system, step_size=args.step or DEFAULT_STEP, extract_cache=cache,
                          meta={"scenario": scenario.name}, **options)
        label = scenario.name
    _report(_summary(result, out, label))
    return 0


def _check_options_on_archive(system, args, step: float, options: dict, start_values: dict) -> None:
    """What the options given ask of an archive, checked before its run in the words they
    have on a scenario (a run's errors are the archive's, and name it): each value of --set
    alone, --output-interval in whole steps, and with --step, --stop-time or --max-steps the
    steps against the limit."""
    from .run.scaffold import recording_stride, steps_within
    system.with_start_values(start_values)
    recording_stride(options["output_interval"], step)
    if args.stop_time is not None and args.stop_time < system.start_time:
        raise UsageError(f"--stop-time {args.stop_time:g} is before {args.target}'s start time, "
                         f"{system.start_time:g} s")
    stop = system.stop_time if options["stop_time"] is None else options["stop_time"]
    if stop is not None and (args.step, args.stop_time, args.max_steps) != (None, None, None):
        steps_within(system.start_time, stop, step, options["max_steps"])


def cmd_scenarios(args: argparse.Namespace) -> int:
    width = max(map(len, SCENARIOS))
    for name, sc in SCENARIOS.items():
        _report(f"{name:<{width}}  {sc.description}; {sc.stop_time:g} s")
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    from .description.system import FMU_NAMES, parameter_table
    fmus, _ = _fmus(args)
    lines = []
    for comp in ([args.component] if args.component else list(FMU_NAMES)):
        lines.append(f"{comp} ({FMU_NAMES[comp]}.fmu):")
        cells = []
        for row in parameter_table(fmus[FMU_NAMES[comp]]):
            rng = _range_text(row)
            # the FMUs' descriptions end with the range for other tools; here it has its column
            text = row["description"].removesuffix(f" {rng}")
            cells.append((row["name"], str(row["start"]), row["unit"] or "-", rng, text))
        widths = [max(len(c[i]) for c in cells) for i in range(4)]
        lines += [f"  {n:<{widths[0]}}  {v:>{widths[1]}} {u:<{widths[2]}}  {r:<{widths[3]}}  {t}"
                  for n, v, u, r, t in cells]
    _report("\n".join(lines))
    return 0


def _range_text(row: dict) -> str:
    """A parameter's declared range in interval notation (a String takes any text)."""
    from .description.system import declared_range
    return "any text" if row["type"] == "String" else declared_range(row["min"], row["max"])


def cmd_ssp(args: argparse.Namespace) -> int:
    from . import teleop_system, write_ssp
    if args.scenario not in SCENARIOS:
        raise UsageError(f"unknown scenario {args.scenario!r}; choose one of {', '.join(SCENARIOS)}")
    _check_time("--step", args.step, positive=True)
    out = _check_out(args.out, None, (".ssp",), inputs=(("--delay-profile", args.delay_profile), ("--trace", args.trace)))
    _check_channel_options(args)
    config = _channel_config(args)
    remedies = _remedies(args, config)
    system = teleop_system(args.scenario, _fmus(args)[0], None if "network" in remedies else config,
                           {**_channel_start_values(config, args), **_start_values(args.set)}, **remedies)
    from .run.scaffold import check_work, steps_within
    h = args.step or DEFAULT_STEP
    try:
        # an archive `teleop run` would refuse is not written: its steps, and each side's substeps
        check_work(system, h, steps_within(system.start_time, system.stop_time, h, MAX_STEPS), MAX_STEPS)
    except errors.InputError as e:
        raise UsageError(str(e)) from None
    write_ssp(system, out, step=args.step or DEFAULT_STEP)
    _report(f"wrote {out}: {args.scenario}, {len(system.components)} components, "
          f"{len(system.connections)} connections, parameters bound")
    texts = [f"{c.name}.{k}" for c in system.components for k, v in c.parameters.items() if isinstance(v, str) and v]
    if texts:
        # measured: OMSimulator logs "Unknown ParameterBinding-type" and runs the default; fmpy's .ssv has no String
        say(f"teleop: warning: {', '.join(texts)} is a String parameter, which fmpy and OMSimulator do not read: "
             "there the archive runs with the constant delay; this project and libcosim read it")
    return 0


def cmd_build(args: argparse.Namespace) -> int:
    from fmus.build import DEFAULT_DIR, build, fmu_paths
    if args.out == "":
        raise UsageError("--out '' names no folder")
    out = Path(args.out) if args.out else DEFAULT_DIR
    parent = out.parent if str(out.parent) else Path(".")
    try:
        if args.out and not parent.is_dir():
            raise UsageError(f"--out: folder {str(parent)!r} does not exist")
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out: {str(out)!r} is a file, not a folder")
        made = not out.exists()
    except OSError as e:            # a folder on the way that cannot be entered, a name too long
        raise UsageError(f"--out: {cut(str(out))!r} cannot be written ({e.strerror})") from None
    try:
        built = build(out, force=args.force)
    except OSError as e:            # a read-only file system, a folder that cannot hold files
        if made:
            with contextlib.suppress(OSError):
                out.rmdir()         # the folder it made, empty: a full disk left it behind
        where = e.filename if isinstance(e, IsADirectoryError) and e.filename else str(out)
        line = f"--out: {cut(where, 240)!r} cannot be written ({e.strerror or e})"
        if e.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            raise RuntimeError(line) from None      # a full disk fails the work (exit 1), as a run's write does
        raise UsageError(line) from None
    _report(("built: " if built else "up to date: ") + ", ".join(str(p) for p in fmu_paths(out).values()))
    return 0


def _tolerances(texts) -> dict | None:
    """--tolerance TOL and --tolerance COLUMN=TOL as {None: TOL, COLUMN: TOL}."""
    out = {}
    for text in texts:
        column, eq, value = text.rpartition("=")
        try:
            tol = float(value)
        except ValueError:
            raise UsageError(f"--tolerance {text!r}: expected TOL or COLUMN=TOL, TOL a number") from None
        if not (tol >= 0 and math.isfinite(tol)):
            raise UsageError(f"--tolerance must be a non-negative number, not {value}")
        key = column.strip() if eq else None
        if key == "":
            raise UsageError(f"--tolerance {text!r}: names no column before '='")
        if key in out:
            raise UsageError(f"--tolerance {'for ' + key if key else 'for every column'} is given twice; give it once")
        out[key] = tol
    return out or None


def cmd_compare(args: argparse.Namespace) -> int:
    from . import compare
    for p in (args.result, args.reference):
        input_file(p)
    result = compare(args.result, args.reference, args.columns, _tolerances(args.tolerance))
    _report(result)
    return 0 if result.passed else EXIT_FAILED


def cmd_plot(args: argparse.Namespace) -> int:
    from . import plot_result
    input_file(args.result)
    from .run.results import sidecar_path
    sidecar = sidecar_path(args.result)
    out = _check_out(args.out, Path(args.result).with_suffix(".png"), (".png",),
                     inputs=(("the result", args.result), ("its sidecar", sidecar)))
    plot_result(args.result, out)
    if not sidecar.exists():
        say(f"teleop: warning: no {sidecar.name} beside {Path(args.result).name}: the task and the channel are "
             "unknown; drawn as free_space")
    _report(f"wrote {out}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from . import run_sweep
    if args.workers < 1:
        raise UsageError(f"--workers must be at least 1, not {args.workers}")
    if not args.spec:
        raise UsageError("the specification '' names no file")
    _check_out_text(args.out)
    spec = input_file(args.spec)        # before the table's default name is made of it ('.')
    out = Path(args.out) if args.out is not None else Path(f"{spec.stem}.parquet")
    from .tools.sweep import ClusterLost
    try:
        done = run_sweep(spec, out, scheduler=args.scheduler, workers=args.workers)
    except (KeyboardInterrupt, OSError, ClusterLost) as e:
        from .tools.sweep import parts_folder
        parts = parts_folder(out)
        kept = len(list(parts.glob("*.json"))) if parts.is_dir() else 0
        if kept and not isinstance(e, KeyboardInterrupt):   # a full disk, a lost scheduler: what is kept, in the one line
            raise RuntimeError(f"{e}; {kept} finished runs kept in {parts}: the same command resumes") from None
        if kept:
            say(f"teleop: {kept} finished runs kept in {parts}; the same command resumes")
        raise
    if done["redone"]:
        say(f"teleop: warning: {len(done['redone'])} unreadable rows in {out}.parts were run again: "
             + ", ".join(done["redone"]))
    if done["damaged"]:
        say(f"teleop: warning: {len(done['damaged'])} damaged rows of {done['table']} were left out and their runs "
            f"done again: {_first_ten(done['damaged'])}")
    handed = "".join(f"; {n} {HANDED_TO[engine]}" for engine, n in sorted(done.get("handed_over", {}).items()))
    _report(f"{spec.name}: {done['runs']} runs, {done['ran']} ran ({done['failed']} failed), "
            f"{done['skipped']} already done{handed}; wrote {done['table']}")
    if done["failed"]:
        shown = done["failures"][:10]
        say("teleop: failed runs: " + "; ".join(", ".join(f"{k} = {v:g}" if isinstance(v, (int, float)) else
                                                             f"{k} = {v}" for k, v in f.items()) for f in shown)
             + (f"; and {done['failed'] - len(shown)} more (see the error column)" if done["failed"] > len(shown)
                else ""))
        return EXIT_FAILED
    return 0


def _first_ten(places: list) -> str:
    """The first ten of the damaged rows' places, and how many more there are."""
    more = f"; and {len(places) - 10} more" if len(places) > 10 else ""
    return "; ".join(places[:10]) + more


def cmd_sweep_plot(args: argparse.Namespace) -> int:
    from . import sweep_plot
    results = input_file(args.results)
    if args.x == args.y:
        raise UsageError(f"--x and --y are both {args.x!r}: a heat map needs two different parameters")
    # the metric may be any column's name, "a/b" too: the default file name keeps it to one name
    safe = re.sub(r"[^\w.+=-]", "_", args.metric)
    out = _check_out(args.out, results.with_name(f"{results.stem}-{safe}.png"), (".png",),
                     inputs=(("the results", results),))
    damaged = []
    sweep_plot(results, args.x, args.y, args.metric, out, damaged)
    if damaged:
        say(f"teleop: warning: {len(damaged)} damaged rows of {results} were left out of the map: "
            f"{_first_ten(damaged)}")
    _report(f"wrote {out}")
    return 0


COMMANDS = {"run": cmd_run, "scenarios": cmd_scenarios, "params": cmd_params, "ssp": cmd_ssp, "build": cmd_build, "compare": cmd_compare, "plot": cmd_plot,
            "sweep": cmd_sweep, "sweep-plot": cmd_sweep_plot}


def _report(text: str) -> None:
    """A line on stdout. Writing it can fail (a full disk, a closed pipe) after the work is
    done and its files are in place: say so on stderr, and let the run count as done."""
    if sys.stdout is None:                # started with stdout closed: Python has none
        say("teleop: warning: could not write to stdout (it is closed)")
        sys.stdout = open(os.devnull, "w")    # said once: the lines after it go nowhere
        return
    try:
        print(text)
        sys.stdout.flush()
    except (OSError, ValueError, AttributeError) as e:
        say(f"teleop: warning: could not write to stdout ({getattr(e, 'strerror', None) or e})")
        try:
            # drop what is buffered, so that the interpreter's last flush does not fail again
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass


def _raise_interrupted(signum, frame):
    raise errors.Interrupted(signum)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status (0, 1 failed run, 2 bad input, 128 + the
    signal's number when interrupted: 130 for SIGINT)."""
    import signal
    # a terminating signal unwinds like Ctrl-C, so that every finally removes what was
    # being written (the FMU loop defers them to between its FMI calls)
    saved = errors.take_signals((signal.SIGTERM, signal.SIGHUP), _raise_interrupted)
    try:
        files.current_folder()
        files.ensure_open_files()
        parser = build_parser()
        args = parser.parse_args(_negative_values(sys.argv[1:] if argv is None else list(argv)))
        if args.command is None:
            say(parser.format_help().rstrip())
            return EXIT_USAGE
        return COMMANDS[args.command](args)
    except KeyboardInterrupt as e:
        line, status = errors.interruption(e)
        say(line)
        return status
    except errors.InputError as e:
        say(f"teleop: error: {first_line(e)}")
        return EXIT_USAGE
    except Exception as e:  # a failed run: one line, no traceback
        say(f"teleop: error: {first_line(e)}")
        return EXIT_FAILED
    finally:
        errors.restore_signals(saved)


if __name__ == "__main__":
    sys.exit(main())
