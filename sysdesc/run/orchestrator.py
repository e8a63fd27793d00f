"""The fixed-step orchestrator on fmpy's FMU2Slave.

Base communication step h; time t_k = t0 + k·h from the step counter. A component with step
multiple m steps every m base steps, by m·h, and holds its outputs in between (multi-rate).

- Jacobi (default): at t_k the outputs of every component are read (one getReal each), the
  inputs of every component about to step are set (one setReal each), then they all step.
  A connection has no exchange latency of its own: the input held over [t_k, t_k+m·h) is
  the output read at t_k. This is the order of the in-process engine (``run.engine``).
- Gauss–Seidel: the components step one after another in the system's order, each reading
  the outputs of those before it after their step: a connection from an earlier to a later
  component delivers the output of t_{k+1} to the step [t_k, t_{k+1}) (latency −1 step).

A connection may carry a transport delay, realised as a FIFO of whole base steps,
round(delay/h) (halves up); the delays a run really had go into its metadata.
"""

from __future__ import annotations

import fcntl
import hashlib
import itertools
import json
import os
import tempfile
import threading
from collections import deque
from ctypes import byref, c_void_p
from functools import partial
from pathlib import Path

from fmpy import extract, read_model_description, sharedLibraryExtension
from fmpy import platform as fmpy_platform
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2Discard, fmi2Real, fmi2ValueReference, fmi2Warning

from channel import whole_steps
from channel.delay import shown

from ..description.system import DEFAULT_STEP_SIZE, System, check_system, check_value, complete_remedies
from ..errors import ComponentFailure, InputError, Interrupted, ParameterError, SystemDescriptionError
from ..files import MARK, as_path, current_folder, held_folder, release_folder, remove_unheld, strict_json
from .results import Result, sidecar_path
from .engine import ALGORITHMS
from .scaffold import MAX_STEPS, DeferredSignals, RunScaffold, check_work, run_record

ENGINE = "fmu"
MAX_DELAY_STEPS = 10 ** 7   # values the transport delays hold, all connections together (~0.3 GB)
_LOADING = threading.Lock()
KEPT_MESSAGES = 20          # of each instance's log, for saying why it failed
READABLE = ("output", "local", "parameter", "calculatedParameter", "input")


# -- logging ---------------------------------------------------------------------------------

class _Logs:
    """FMI logger callbacks that keep each run's messages apart.

    fmpy's logger proxy (the native function that formats the variadic message) forwards to
    one Python logger for the whole process: the one registered last. So each run registers
    ours again (anything else that ran an FMU through fmpy in between, ``simulate_fmu`` for
    one, took the proxy over), with a callback record whose ``componentEnvironment`` is the
    run's key, which the FMU hands back with every message."""

    _python_logger = None
    _runs: dict = {}
    _keys = itertools.count(1)

    @classmethod
    def _log(cls, env, name, status, category, message):
        box = cls._runs.get(env or 0)
        if box is not None:
            messages = box.setdefault(name.decode("utf-8", "replace") if name else "", [])
            messages.append((status, message.decode("utf-8", "replace") if message else ""))
            del messages[:-KEPT_MESSAGES]

    def __init__(self):
        from fmpy.fmi2 import defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.logging import addLoggerProxy
        cls = type(self)
        if cls._python_logger is None:
            cls._python_logger = fmi2CallbackLoggerTYPE(cls._log)       # kept alive for the process
        self.key = next(cls._keys)
        self.messages = cls._runs[self.key] = {}
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = cls._python_logger
        self.callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self.callbacks.freeMemory = defaultCallbacks.freeMemory
        self.callbacks.componentEnvironment = c_void_p(self.key)
        addLoggerProxy(byref(self.callbacks))       # the logger field now holds the native proxy

    def of(self, instance: str) -> list:
        return self.messages.get(instance, [])

    def close(self):
        type(self)._runs.pop(self.key, None)


# -- one instance ----------------------------------------------------------------------------

class _Instance:
    """One FMU instance with its variables by name and the arrays of its batched calls."""

    def __init__(self, component, unzipdir, md, logs: _Logs):
        self.name = component.name
        self.component = component
        self.vars = {v.name: v for v in md.modelVariables}
        self.multiple = int(component.step_multiple)
        # fmpy loads the library with the FMU's binaries folder as the working directory and
        # changes back afterwards: two runs in threads doing so at once would leave the
        # process in the other's folder, which is removed when that run ends
        with _LOADING:
            cwd = os.getcwd()
            try:
                self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                                     modelIdentifier=md.coSimulation.modelIdentifier, instanceName=component.name)
            except Exception as e:
                os.chdir(cwd)                # fmpy does not change back when the loader fails
                # the loader's reason (not an ELF file, …) is the end of fmpy's message
                reason = str(e).rsplit(": ", 1)[-1]
                raise SystemDescriptionError(f"component {component.name!r}: the binary of "
                                             f"{Path(component.fmu).name} cannot be loaded: {reason}") from None
        self.logs = logs
        self.instantiated = False
        self.reads, self.read_vrs = [], []
        self.inputs, self.input_vrs = [], []      # connection indices, value references
        self.values = []

    def variable(self, name, causality=None):
        v = self.vars.get(name)
        if v is None:
            raise SystemDescriptionError(f"component {self.name!r} has no variable {name!r}")
        if causality and v.causality not in causality:
            raise SystemDescriptionError(f"{self.name}.{name} is {v.causality}, not {' or '.join(causality)}")
        return v

    def read_slot(self, name):
        if name not in self.reads:
            v = self.variable(name, READABLE)
            if v.type != "Real":
                raise SystemDescriptionError(f"{self.name}.{name} is {v.type}; only Real variables are exchanged")
            self.reads.append(name)
            self.read_vrs.append(v.valueReference)
        return self.reads.index(name)

    def bind(self, exchanged: int):
        """Prepare the batched calls: one getReal for the first ``exchanged`` read slots (or
        for all of them), one setReal for all inputs, one doStep. Each is fmpy's ctypes
        function with its arguments bound (``partial`` adds no Python frame), returning the
        FMI status for the caller to check: fmpy's method around it costs a Python call and
        a logger check per FMI call, a fifth of what a trivial FMU's call costs."""
        f = self.fmu
        get, set_, do = (getattr(f.dll, name) for name in ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep"))
        n_all, n_in = len(self.read_vrs), len(self.input_vrs)
        read_vrs = (fmi2ValueReference * max(1, n_all))(*self.read_vrs)
        self.values = (fmi2Real * max(1, n_all))()
        self.inputs_array = (fmi2Real * max(1, n_in))()
        # nothing to read: no call (int() is 0, fmi2OK, at the price of a C call)
        self.get_all = partial(get, f.component, read_vrs, n_all, self.values) if n_all else int
        self.get_exchanged = partial(get, f.component, read_vrs, exchanged, self.values) if exchanged else int
        self.set_inputs = partial(set_, f.component, (fmi2ValueReference * max(1, n_in))(*self.input_vrs),
                                  n_in, self.inputs_array)
        self.do_step = partial(do, f.component)

    def read(self, everything: bool):
        status = (self.get_all if everything else self.get_exchanged)()
        if status > fmi2Warning:
            raise FMICallException("fmi2GetReal", status)

    def check_parameters(self) -> dict:
        """The component's parameter values, each checked against the modelDescription (type,
        32-bit range, min and max) before the FMU sees any."""
        return {name: check_value(f"{self.name}.{name}", self.variable(name, ("parameter", "input")), value)
                for name, value in self.component.parameters.items()}

    def set_parameters(self, parameters: dict):
        for name, value in parameters.items():
            v = self.vars[name]
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [value])
            elif v.type in ("Integer", "Enumeration"):
                self.fmu.setInteger([v.valueReference], [value])
            elif v.type == "Boolean":
                self.fmu.setBoolean([v.valueReference], [value])
            else:
                self.fmu.setString([v.valueReference], [value])

    def failure(self, call: str, t: float, error: Exception) -> ComponentFailure:
        """What the instance said when ``call`` failed: the first line of its last error
        message (a traceback's lines follow it), with the exception's own text after it when
        the failure was not the FMU's returned status (a ctypes or Python error)."""
        status = getattr(error, "status", None)
        # PythonFMU adds its own "Fatal py exception encountered" line, which has no cause in it
        said = [m for s, m in self.logs.of(self.name)
                if s >= fmi2Discard and not m.startswith("Fatal py exception encountered")]
        reason = said[-1].strip().splitlines()[0] if said else str(error)
        if said and str(error) and not isinstance(error, FMICallException):
            reason = f"{reason} ({error})"
        return ComponentFailure(self.name, call, t, status, reason)


def _call(instance: _Instance, call: str, t: float, fn, *args):
    try:
        return fn(*args)
    except (SystemDescriptionError, ParameterError):
        raise
    except Exception as e:
        raise instance.failure(call, t, e) from None


# -- the phases of a run -----------------------------------------------------------------------

def _unzip(fmu, work, cache, held: list) -> str:
    """The folder an FMU is unpacked in: a new one under ``work``, or one under ``cache``
    named after the file's path, size and time, unpacked by whichever run needs it first.
    A cache that cannot be written (read-only, full) is passed over for ``work``.

    A folder of the cache is held while the run uses it (a shared flock on the folder, its
    descriptor appended to ``held``): runs that rebuild the FMUs at the same moment find
    each other's folders stale, and removing one a run was loading crashed that run."""
    if cache is None:
        return extract(fmu, unzipdir=tempfile.mkdtemp(dir=work))
    st = os.stat(fmu)
    stem = Path(fmu).stem
    key = hashlib.sha256(f"{os.path.abspath(fmu)}:{st.st_size}:{st.st_mtime_ns}".encode()).hexdigest()[:16]
    target = Path(cache) / f"{stem}-{key}"
    for _ in range(3):              # a folder removed between finding and holding it
        if not (target / "modelDescription.xml").is_file() and not _unpack(fmu, cache, target):
            break
        fd = _hold(target)
        if fd is not None:
            held.append(fd)
            _remove_stale(Path(cache), stem, target)
            return str(target)
    return extract(fmu, unzipdir=tempfile.mkdtemp(dir=work))


def _uri_plain(folder) -> bool:
    """Whether the file URI of ``folder`` is its absolute path as it is (a space aside, %20).
    PythonFMU 0.7's binary reads the resource URI that fmpy passes (``Path.as_uri()``,
    percent-escaped as RFC 3986 asks) as that path, and decodes no other escape: from a
    folder named with é, + or @ it found no slave class and crashed the host (exit 139)."""
    path = os.path.abspath(folder)
    return Path(path).as_uri() == "file://" + path.replace(" ", "%20")


def work_folder(workdir=None, prefix: str = "teleop_cosim_") -> tuple[str, int]:
    """A new temporary folder to unpack FMUs in, or to hold folders that will, and the
    descriptor that holds it (``sysdesc.files.held_folder``; ``release_folder`` removes it):
    under ``workdir``, unless PythonFMU cannot load from its path (:func:`_uri_plain`); then
    under the temporary folder, /tmp or /var/tmp, the first it can load from.

    Raises
    ------
    InputError
        When there is no such folder to write in."""
    if workdir is not None and _uri_plain(workdir):
        # absolute: fmpy makes a file URI of the unpacked folder, which a relative path has none of
        return held_folder(prefix, os.path.abspath(workdir))
    for place in (tempfile.gettempdir(), "/tmp", "/var/tmp"):
        if _uri_plain(place) and os.path.isdir(place) and os.access(place, os.W_OK | os.X_OK):
            return held_folder(prefix, place)
    first = tempfile.gettempdir() if workdir is None else os.fspath(workdir)
    raise InputError(f"no folder to unpack the FMUs in that PythonFMU 0.7 can load from: the path of "
                     f"{shown(first)} has characters that a file URI escapes (only ASCII letters, digits, "
                     f"spaces and / . _ - ~ can be loaded), and /tmp cannot be written; set TMPDIR to such a folder")


def _unpack(fmu, cache, target: Path) -> bool:
    """Unpack ``fmu`` into the cache as ``target`` (unless another run got there first);
    False when the cache cannot take it."""
    try:
        Path(cache).mkdir(parents=True, exist_ok=True)
        # held: one a run killed while it unpacked is removed by the next one made there
        tmp, fd = held_folder("teleop_unzip_", cache)
    except OSError:
        return False
    try:
        extract(fmu, unzipdir=tmp)
        os.unlink(os.path.join(tmp, MARK))            # no longer a temporary folder once renamed
        os.rename(tmp, target)
    except OSError:                 # a full cache; or the target is there: another run's
        release_folder(tmp, fd)
        return (target / "modelDescription.xml").is_file()
    except BaseException:
        release_folder(tmp, fd)
        raise
    os.close(fd)
    return True


def _hold(folder: Path) -> int | None:
    """A descriptor holding a shared lock on ``folder``, or None when it was removed first."""
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH)
    except OSError:                 # a file system without flock: held as before, unlocked
        pass
    try:
        if os.path.samestat(os.fstat(fd), os.stat(folder)) and (folder / "modelDescription.xml").is_file():
            return fd
    except OSError:
        pass
    os.close(fd)
    return None


def _remove_stale(cache: Path, stem: str, keep: Path) -> None:
    """Remove the copies of earlier builds of this FMU that no run holds: a cache keeps one
    per FMU."""
    for old in cache.glob(f"{stem}-*"):
        if old != keep and len(old.name) == len(keep.name):
            remove_unheld(old)              # not while a run holds it (_hold)


def _digest(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _load(system: System, work, cache, logs: _Logs, held: list) -> tuple[list[_Instance], dict]:
    """Unpack each FMU once and make an (uninstantiated) instance per component; the
    descriptors holding the cache's folders are appended to ``held``."""
    unzipped, digests, instances = {}, {}, []
    for comp in system.components:
        if comp.fmu is None:
            raise SystemDescriptionError(f"component {comp.name!r} has no FMU")
        key = str(comp.fmu)
        if key not in unzipped:
            try:
                folder = _unzip(comp.fmu, work, cache, held)
                md = read_model_description(folder)
            except Exception as e:
                raise SystemDescriptionError(f"component {comp.name!r}: {comp.fmu} is not a readable FMU ({e})") from None
            if md.coSimulation is None:
                raise SystemDescriptionError(f"component {comp.name!r}: {comp.fmu} is not a co-simulation FMU")
            _check_binary(comp, folder, md)
            unzipped[key] = (folder, md)
            digests[Path(key).name] = _digest(key)
        instances.append(_Instance(comp, *unzipped[key], logs))
    return instances, digests


def _check_meta(meta) -> None:
    """InputError, before the run, for metadata its JSON sidecar could not hold."""
    if meta is None:
        return
    if not isinstance(meta, dict):
        raise InputError(f"meta must be a dict, not {type(meta).__name__}")
    try:
        json.dumps(strict_json(meta))
    except (TypeError, ValueError, RecursionError) as e:
        raise InputError(f"meta cannot be written to the result's JSON: {e}") from None


def _check_binary(comp, folder, md) -> None:
    """SystemDescriptionError unless the unpacked FMU has the shared library fmpy will load
    on this platform (binaries/PLATFORM/modelIdentifier.so)."""
    library = f"binaries/{fmpy_platform}/{md.coSimulation.modelIdentifier}{sharedLibraryExtension}"
    if not (Path(folder) / library).is_file():
        raise SystemDescriptionError(f"component {comp.name!r}: {Path(comp.fmu).name} has no {library}, "
                                     "the binary this platform runs")


def _wire(system: System, instances: list[_Instance], h: float, n: int):
    """Check every connection and output against the modelDescriptions and prepare the
    links (source instance, read slot, FIFO or None) and the recorded columns."""
    by_name = {i.name: i for i in instances}
    links = []
    held = 0                                     # steps the delays hold so far
    for c in system.connections:
        where = f"connection {c.start}.{c.start_var} -> {c.end}.{c.end_var}"
        for end in (c.start, c.end):
            if end not in by_name:
                raise SystemDescriptionError(f"{where}: no component {end!r}")
        src, dst = by_name[c.start], by_name[c.end]
        out_var = src.variable(c.start_var, ("output",))
        in_var = dst.variable(c.end_var, ("input",))
        if out_var.type != in_var.type:
            raise SystemDescriptionError(f"{where}: {out_var.type} to {in_var.type}")
        if in_var.valueReference in dst.input_vrs:
            raise SystemDescriptionError(f"{where}: {c.end}.{c.end_var} is already fed by another connection")
        if c.end_var in dst.component.parameters:
            # the connection sets the input before every step: the bound value never reached it
            raise SystemDescriptionError(f"{where}: {c.end}.{c.end_var} is also bound, to "
                                         f"{dst.component.parameters[c.end_var]!r}, which the connection would "
                                         "replace before the first step; leave one out")
        # a delay longer than the run delivers only the initial zeros: no need to hold more
        d = min(whole_steps(c.delay, h), n + 1)
        held += d
        if held > MAX_DELAY_STEPS:
            raise SystemDescriptionError(f"{where}: a transport delay of {c.delay:g} s is {d} steps of {h:g} s; "
                                         f"the connections' delays may hold at most {MAX_DELAY_STEPS} in all")
        links.append((src, src.read_slot(c.start_var), deque([0.0] * d) if d else None))
        dst.inputs.append(len(links) - 1)
        dst.input_vrs.append(in_var.valueReference)
    exchanged = {i.name: len(i.reads) for i in instances}       # slots read at every point
    columns = []
    for name, (comp, var) in system.outputs.items():
        if comp not in by_name:
            raise SystemDescriptionError(f"output {name}: no component {comp!r}")
        columns.append((by_name[comp], by_name[comp].read_slot(var)))
    return links, columns, exchanged


def _initialize(instances: list[_Instance], t0: float, exchanged: dict, logs: _Logs) -> None:
    checked = [inst.check_parameters() for inst in instances]
    for inst, parameters in zip(instances, checked):
        _call(inst, "instantiate", t0, inst.fmu.instantiate, False, logs.callbacks, True)
        inst.instantiated = True
        _call(inst, "setupExperiment", t0, inst.fmu.setupExperiment, None, t0)
        _call(inst, "setting parameters", t0, inst.set_parameters, parameters)
        _call(inst, "enterInitializationMode", t0, inst.fmu.enterInitializationMode)
        _call(inst, "exitInitializationMode", t0, inst.fmu.exitInitializationMode)
        inst.bind(exchanged[inst.name])


def _free(instances: list[_Instance]) -> None:
    for inst in instances:
        if inst.instantiated:
            try:
                inst.fmu.freeInstance()
            except Exception:       # freeing what failed must not hide why it failed
                pass


# -- the loop --------------------------------------------------------------------------------

class _Loop:
    """The stepping of a run: what it is doing now, so a failure can say where.

    Each component's turn is one tuple made before the run (:meth:`_turn`), and each FMI
    call is a bound ctypes function whose status is checked inline: per communication step
    the loop does little in Python beyond the nine calls and the copies of the exchanged
    values from the sources' output arrays into the inputs' array."""

    def __init__(self, run: RunScaffold, instances, links, columns, gauss_seidel: bool, signals: DeferredSignals):
        self.run, self.instances, self.links = run, instances, links
        self.signals = signals
        self.gauss_seidel = gauss_seidel
        self.inst, self.call, self.t = instances[0], "getReal", run.t0
        self.turns = [self._turn(inst) for inst in instances]
        self.reads = [(inst, m, get_all, get_part) for inst, m, *_, get_all, get_part in self.turns]
        self.row = _row_runs(columns)

    def _turn(self, inst: _Instance) -> tuple:
        """(instance, step multiple, FIFO pulls, copies, inputs' array, setReal or None,
        doStep, getReal of all read slots, getReal of those read when not recording)."""
        fifos, copies = [], []
        for pos, i in enumerate(inst.inputs):
            src, slot, fifo = self.links[i]
            if fifo is None:
                copies.append((pos, src.values, slot))
            else:
                fifos.append((fifo, src.values, slot, pos))
        # a slower component is always read whole: in between its points it is not read
        partial_read = inst.get_all if inst.multiple > 1 else inst.get_exchanged
        return (inst, inst.multiple, tuple(fifos), tuple(copies), inst.inputs_array,
                inst.set_inputs if inst.inputs else None, inst.do_step, inst.get_all, partial_read)

    def failed(self, inst: _Instance, call: str, status: int) -> FMICallException:
        self.inst, self.call = inst, call
        return FMICallException("fmi2" + call[0].upper() + call[1:], status)

    def record(self, t: float) -> None:
        row = [t]
        for values, start, stop in self.row:
            row += values[start:stop]
        try:
            self.run.record(row)
        except Exception:
            self.call = None            # the result file's failure (a full disk), no FMU's
            raise

    def step_all(self, k: int, full: bool) -> None:
        """Steps [t_k, t_k+1) of every component due, and the reads after them; ``full``
        reads every recorded output, not only the exchanged ones.

        A transport delay's FIFO moves every base step, at its destination's turn; the
        other inputs are copied only when their component steps. In a Jacobi step no output
        array changes before the reads at its end, so copying at each component's turn
        delivers what was read at t_k; in Gauss–Seidel the turn comes after the
        predecessors' reads, as it should. A slower component (multiple m) is read, in
        Gauss–Seidel too, in the last base step of its own, [t_k+m-1, t_k+m): read at once,
        its outputs of t_k+m reached the others' steps that end before t_k+m."""
        h, t, gauss_seidel = self.run.h, self.t, self.gauss_seidel
        for inst, m, fifos, copies, inputs, set_inputs, do_step, get_all, get_part in self.turns:
            for fifo, src, slot, pos in fifos:
                fifo.append(src[slot])
                inputs[pos] = fifo.popleft()
            if k % m == 0:
                for pos, src, slot in copies:
                    inputs[pos] = src[slot]
                if set_inputs is not None:
                    status = set_inputs()
                    if status > fmi2Warning:
                        raise self.failed(inst, "setReal", status)
                status = do_step(t, m * h, 1)
                if status > fmi2Warning:
                    raise self.failed(inst, "doStep", status)
            if gauss_seidel and (k + 1) % m == 0:
                status = (get_all if full else get_part)()
                if status > fmi2Warning:
                    raise self.failed(inst, "getReal", status)
        if not gauss_seidel:
            k += 1
            for inst, m, get_all, get_part in self.reads:
                # a slower component is read only at its own points: in between, its outputs
                # would already be those of the end of its current step
                if k % m == 0:
                    status = (get_all if full else get_part)()
                    if status > fmi2Warning:
                        raise self.failed(inst, "getReal", status)

    def __call__(self) -> None:
        run, signals = self.run, self.signals
        self.call = "getReal"
        for inst in self.instances:
            self.inst = inst
            inst.read(True)
        t0, h, n, every = run.t0, run.h, run.n, run.every
        for k in range(n + 1):
            self.t = t = t0 + k * h                 # run.time(k), inlined
            if k % every == 0 or k == n:            # run.recorded(k), inlined
                self.record(t)
            if k == n:
                break
            full = (k + 1) % every == 0 or k + 1 == n
            self.step_all(k, full)
            if full:
                run.bar.update(k + 1)
            if signals.signum is not None:
                raise Interrupted(signals.signum)


def _row_runs(columns) -> list:
    """The recorded columns as runs (output array, first slot, end slot) of consecutive
    slots, so that a row is built from a few slices rather than value by value."""
    runs = []
    for inst, slot in columns:
        if runs and runs[-1][0] is inst.values and runs[-1][2] == slot:
            runs[-1][2] = slot + 1
        else:
            runs.append([inst.values, slot, slot + 1])
    return [tuple(r) for r in runs]


def _check_out_is_no_fmu(system: System, out) -> None:
    """Refuse an ``out`` whose CSV or JSON is (through a link, say) the FMU of a component:
    the result replaced the FMU it was run from, and every later run failed on it."""
    if out is None or not isinstance(out, (str, os.PathLike)):
        return                            # no file, or one the scaffold refuses by its type
    fmus = {os.path.realpath(c.fmu): c.name for c in system.components if c.fmu is not None}
    for path in (out, sidecar_path(Path(out))):
        name = fmus.get(os.path.realpath(path))
        if name is not None:
            raise InputError(f"out={str(out)!r}: not written: {path} is the FMU of component {name!r}")


def simulate(system: System, step_size: float = DEFAULT_STEP_SIZE, stop_time: float | None = None, *,
             start_values: dict | None = None, algorithm: str = "jacobi", output_interval: float | None = None,
             progress: bool = False, out=None, meta: dict | None = None, workdir=None,
             extract_cache=None, max_steps: int = MAX_STEPS) -> Result:
    """Run a co-simulation of FMUs, the SSP system ``system``, on fmpy.

    Parameters
    ----------
    system : System
        Components with their FMUs, connections and the outputs to record.
    step_size : float
        Base communication step h [s].
    stop_time : float, optional
        End of the run [s]; the system's default experiment's by default.
    start_values : dict, optional
        ``{"component.parameter": value}`` bound on top of the system's, checked against
        each modelDescription (as ``fmpy.simulate_fmu`` takes ``start_values``). Unlike
        fmpy's, they stay bound in ``system`` (:meth:`System.with_start_values`), so a later
        run or ``write_ssp`` of it has them; bind them on ``copy.deepcopy(system)`` to keep
        the system as it was.
    algorithm : {"jacobi", "gauss-seidel"}
        The master algorithm.
    output_interval, progress, out, max_steps
        As for :class:`~sysdesc.run.scaffold.RunScaffold` (the JSON beside ``out`` gets
        ``meta`` too).
    meta : dict, optional
        Added to the result's metadata.
    workdir : path-like, optional
        Where to unpack the FMUs (a new temporary folder, removed afterwards, by default).
        A folder whose path a file URI escapes (é, +, @) is passed over for the temporary
        folder, then /tmp: PythonFMU 0.7's FMUs cannot be loaded from it.
    extract_cache : path-like, optional
        Unpack each FMU once and for all into this folder, where later runs find it (not one
        whose path a file URI escapes, as ``workdir``).

    Returns
    -------
    Result
        A column ``component.variable`` per output, and what ran.

    Raises
    ------
    InputError
        For a step that is not positive, an unknown algorithm, a bad start value.
    SystemDescriptionError
        For a connection or output that names a variable that does not exist, or joins
        different types; a component whose FMU cannot be read.
    ComponentFailure
        When an FMU call fails: which component, which call, at what time, and what it logged.
    """
    if not isinstance(system, System):
        raise InputError(f"simulate needs a System (sysdesc.teleop_system, or a Package's system), "
                         f"not {type(system).__name__}")
    check_system(system)
    if algorithm not in ALGORITHMS:
        raise InputError(f"algorithm must be one of {', '.join(ALGORITHMS)}, not {shown(algorithm)}")
    current_folder()                # fmpy loads each library from its folder and comes back
    if workdir is not None and not as_path(workdir, "workdir").is_dir():
        raise InputError(f"workdir {shown(str(workdir))} is not a folder")
    if extract_cache is not None:
        # absolute: fmpy's instantiate takes the folder as a file URI, which a relative path is not
        extract_cache = as_path(extract_cache, "extract_cache").resolve()
        if not _uri_plain(extract_cache):
            extract_cache = None        # unpacked into the work folder instead
    _check_meta(meta)
    _check_out_is_no_fmu(system, out)
    # the system's own settings are checked together whether or not start values change them:
    # an archive's bindings can ask for what the physics refuses, or would ignore
    complete_remedies(system.with_start_values(start_values))
    stop = system.stop_time if stop_time is None else stop_time
    names = ("time",) + tuple(system.outputs)
    logs = _Logs()
    work, work_lock = work_folder(workdir)
    instances, held = [], []
    try:
        with DeferredSignals() as signals, RunScaffold(
                names, step_size=step_size, start_time=system.start_time, stop_time=stop,
                output_interval=output_interval, progress=progress, out=out, max_steps=max_steps) as run:
            check_work(system, run.h, run.n, run.max_steps)
            instances, digests = _load(system, work, extract_cache, logs, held)
            links, columns, exchanged = _wire(system, instances, run.h, run.n)
            _initialize(instances, run.t0, exchanged, logs)
            signals.check()
            loop = _Loop(run, instances, links, columns, algorithm == "gauss-seidel", signals)
            run.start()
            try:
                loop()
            except Exception as e:
                signals.check()         # a failure that an interrupt caused is the interrupt
                if loop.call is None:
                    raise
                raise loop.inst.failure(loop.call, loop.t, e) from None
            end = run.time(run.n)
            for inst in instances:
                _call(inst, "terminate", end, inst.fmu.terminate)
            record = run_record(system, engine=ENGINE, algorithm=algorithm, h=run.h,
                                fmus=digests,
                                step_multiples={i.name: i.multiple for i in instances})
            return run.finish({**record, **(meta or {})})
    finally:
        _free(instances)
        for fd in held:
            os.close(fd)
        logs.close()
        release_folder(work, work_lock)
