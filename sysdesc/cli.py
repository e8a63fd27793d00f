"""The ``teleop`` command's entry point: :func:`main`.

It imports nothing heavy itself, and the package's ``__init__`` imports lazily, so that a
Ctrl-C while the library is still being imported (numpy, fmpy, lxml: the first half second)
is the same one line as one during a run, not a traceback. The commands are in
:mod:`sysdesc.commands`.
"""

import sys


def main(argv: list[str] | None = None) -> int:
    """Run the command line (:func:`sysdesc.commands.main`); 128 + the signal's number
    when interrupted while the library is being imported (the signal is taken once the
    import is done), 1 when the library cannot be imported."""
    import signal

    from .errors import Interrupted, first_line, interruption, restore_signals, say, take_signals
    came = []

    # noted while the library is imported, and raised once it is: raised inside an
    # extension's initialisation, the KeyboardInterrupt was swallowed (lxml.etree's, inside
    # the abc.register it calls: the run went on to its end) or became another error and
    # its traceback (numpy's ImportError, a dataclass's RuntimeError); SIGTERM and SIGHUP,
    # not yet the command's, killed it without a word
    saved = take_signals((signal.SIGINT, signal.SIGTERM, signal.SIGHUP), lambda signum, frame: came.append(signum))
    try:
        try:
            from .commands import main as run
        finally:
            restore_signals(saved)      # from here on a signal is the command's
        if came:
            raise KeyboardInterrupt if came[0] == signal.SIGINT else Interrupted(came[0])
    except KeyboardInterrupt as e:
        line, status = interruption(e)
        say(line)
        return status
    except Exception as e:
        # an install that cannot load (a missing extension, no memory left to map one)
        say(f"teleop: error: the library could not be loaded: {type(e).__name__}: {first_line(e)}")
        return 1
    return run(argv)


if __name__ == "__main__":
    sys.exit(main())
