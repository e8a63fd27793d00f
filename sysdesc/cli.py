"""The ``teleop`` command's entry point: :func:`main`.

It imports nothing heavy itself, and the package's ``__init__`` imports lazily, so that a
Ctrl-C while the library is still being imported (numpy, fmpy, lxml: the first half second)
is the same one line as one during a run, not a traceback. The commands are in
:mod:`sysdesc.commands`.
"""

import sys


def main(argv: list[str] | None = None) -> int:
    """Run the command line (:func:`sysdesc.commands.main`); 130 when interrupted while the
    library is being imported (the Ctrl-C is taken once the import is done)."""
    import signal

    from .errors import restore_signals, take_signals
    came = []

    # noted while the library is imported, and raised once it is: raised inside an
    # extension's initialisation, the KeyboardInterrupt was swallowed (lxml.etree's, inside
    # the abc.register it calls: the run went on to its end) or became another error and
    # its traceback (numpy's ImportError, a dataclass's RuntimeError)
    saved = take_signals((signal.SIGINT,), lambda signum, frame: came.append(signum))
    try:
        try:
            from .commands import main as run
        finally:
            restore_signals(saved)      # from here on a Ctrl-C is the command's
        if came:
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        try:
            print("teleop: interrupted", file=sys.stderr)
        except (OSError, ValueError, AttributeError):
            pass
        return 130
    return run(argv)


if __name__ == "__main__":
    sys.exit(main())
