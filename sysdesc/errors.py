"""Every exception the library raises on purpose, in one module.

Each is a :class:`TeleopError`, a ``ValueError``, whose message is one line naming what is
wrong and where (the file, the component, the time). The command line prints that line and
exits 2 for bad input (an :class:`InputError`), 1 for a :class:`RunFailure` (a run that
failed).
"""

from __future__ import annotations


class TeleopError(ValueError):
    """Base of every error of ipc-teleop: one line, naming what is wrong and where."""


class InputError(TeleopError):
    """A value, option or file given by the user that cannot be used (a step that is not
    positive, a profile that does not parse, a folder that does not exist)."""


class ParameterError(InputError):
    """A parameter that a component does not have, or a value of the wrong type or range."""


class NotBatchable(ParameterError):
    """What the batched engine cannot run yet and the scalar engines can (a model without
    an equation on arrays): a sweep hands such a case to the FMU engine."""


class SSPError(InputError):
    """A system description (.ssd, .ssv, .ssp) that cannot be read."""


class SystemDescriptionError(InputError):
    """A system that cannot be run as described: a variable that does not exist, a
    connection between different types, a component without an FMU."""


class CompareError(InputError):
    """A file that cannot be compared with another."""


class SpecError(InputError):
    """A sweep specification that cannot be run."""


class RunFailure(TeleopError):
    """A run that failed on the way: a side's state that is no longer finite (the same
    reason on every engine), an FMU call that failed (:class:`ComponentFailure`)."""


class ComponentFailure(RunFailure):
    """An FMU call failed, as fmpy's ``FMICallException`` reports it.

    Attributes
    ----------
    component : str
        The instance name of the component.
    call : str
        The FMI call that failed (``doStep``, ``exitInitializationMode``, …).
    time : float
        The communication point at which it failed [s].
    status : int or None
        The FMI status returned (``fmi2Discard`` = 2, ``fmi2Error`` = 3, ``fmi2Fatal`` = 4),
        None when the call raised before returning one.
    reason : str
        Why, in one line: the first line of the last error the component logged (PythonFMU's
        "Fatal py exception encountered" skipped), or the exception's text when it logged none.
    """

    def __init__(self, component: str, call: str, time: float, status: int | None, reason: str):
        self.component, self.call, self.time, self.status, self.reason = component, call, time, status, reason
        super().__init__(f"component {component!r} failed in {call} at t = {time:.6g} s: {reason}")


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal (SIGINT, SIGTERM, SIGHUP): a KeyboardInterrupt, so that
    nothing catches it as an error, carrying the signal's number; what was being written is
    removed on the way out. The command line exits 128 + the signal's number."""

    def __init__(self, signum: int):
        import signal
        self.signum = int(signum)
        super().__init__(f"interrupted by {signal.Signals(self.signum).name}")


def interruption(e: KeyboardInterrupt) -> tuple[str, int]:
    """The command line's line and exit status for an interrupt: "teleop: interrupted by
    SIGTERM" and 128 + its number; a plain KeyboardInterrupt is Python's SIGINT."""
    import signal
    signum = e.signum if isinstance(e, Interrupted) else signal.SIGINT
    return f"teleop: interrupted by {signal.Signals(signum).name}", 128 + signum


def take_signals(signals, handler) -> dict:
    """Install ``handler`` for each of ``signals`` that the process does not ignore, in the
    main thread only (elsewhere Python cannot); return the handlers it replaced, for
    :func:`restore_signals`.

    A signal the process was started ignoring stays ignored: SIGHUP under ``nohup``, SIGINT
    in a shell script's background job (``teleop run … &``). Taken, they stopped the run the
    user had asked to outlive them.
    """
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, handler) for s in signals if signal.getsignal(s) is not signal.SIG_IGN}


def restore_signals(saved: dict) -> None:
    """Put back the handlers :func:`take_signals` replaced (one set outside Python, which
    Python cannot name, is left as it is)."""
    import signal
    for s, handler in saved.items():
        if handler is not None:
            signal.signal(s, handler)
    saved.clear()


def first_line(e: BaseException) -> str:
    """The first line of an error's message, or its type's name when it has none: what
    ``teleop`` prints of it."""
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def say(text: str) -> None:
    """One line on stderr, when there is a stderr to write to."""
    import sys
    try:
        if sys.stderr is not None:
            print(text, file=sys.stderr)
            sys.stderr.flush()
    except (OSError, ValueError):
        pass
