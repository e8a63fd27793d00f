"""ipc-teleop: bilateral teleoperation with intrinsically passive controllers and wave
variables, as an FMI co-simulation.

One import gives the whole public API, as ``import fmpy`` does::

    import sysdesc
    r = sysdesc.run_python("obstacle", stop_time=1.0)

The layers import one way only — tools → running → description → ``fmus`` → physics
(``master_slave``, ``channel``); see docs/architecture.md.

Examples
--------
>>> import sysdesc
>>> r = sysdesc.run_python("free_space", stop_time=0.5, output_interval=0.25)
>>> r.to_pandas()["time"].tolist()
[0.0, 0.25, 0.5]
"""

import threading

__all__ = [
    "ALGORITHMS", "COLUMNS", "DEFAULT_DELAY", "SCENARIOS",
    "ChannelConfig", "Component", "Connection", "Package", "Result", "Scenario", "System",
    "ColumnComparison", "Comparison",
    "build_fmus", "compare", "fmu_dir", "get_scenario", "load_spec", "metrics", "plot_result", "read_delay_profile",
    "read_result", "read_ssd", "run_batch", "run_python", "run_sweep", "simulate", "sweep_plot", "teleop_system",
    "write_result", "write_ssp",
    "TeleopError", "InputError", "ParameterError", "SSPError", "SystemDescriptionError", "CompareError",
    "SpecError", "RunFailure", "ComponentFailure",
]

# the packages an attribute of sysdesc may name before they are imported
_SUBPACKAGES = ("commands", "description", "errors", "files", "run", "tools")
_lock = threading.RLock()
_loading = False                  # _load is importing: a submodule's import must not start it again


def _load() -> None:
    """Import the public API into this module: on the first use of one of its names, not on
    ``import sysdesc``, so that the command line starts with nothing heavy imported (a
    Ctrl-C in the first half second is then one line, not a traceback; see ``cli``). All of
    it at once, so that ``Result.plot`` finds the plotting tool as before."""
    global _loading
    with _lock:
        if "run_python" in globals() or _loading:
            return
        _loading = True
        try:
            from channel import DEFAULT_DELAY, ChannelConfig
            from fmus.build import build_fmus, fmu_dir

            from .description.scenarios import SCENARIOS, Scenario, get_scenario
            from .description.ssp import Package, read_ssd, write_ssp
            from .description.system import COLUMNS, Component, Connection, System, read_delay_profile, teleop_system
            from .errors import (CompareError, ComponentFailure, InputError, ParameterError, RunFailure, SpecError,
                                 SSPError, SystemDescriptionError, TeleopError)
            from .run.batch import run_batch
            from .run.engine import run_python
            from .run.orchestrator import ALGORITHMS, simulate
            from .run.results import Result, read_result, write_result
            from .tools.compare import ColumnComparison, Comparison, compare
            from .tools.plot import plot_result
            from .tools.sweep import load_spec, metrics, run_sweep, sweep_plot
            globals().update({k: v for k, v in locals().items() if k in __all__})
        finally:
            _loading = False


def __getattr__(name: str):
    if name in _SUBPACKAGES:
        import importlib
        module = importlib.import_module(f"{__name__}.{name}")
        _load()           # and the modules in it, as an eager `import sysdesc` gave them
        return module
    if name in __all__:
        _load()
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
