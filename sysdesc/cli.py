"""The ``teleop`` command's entry point: :func:`main`.

It imports nothing heavy itself, and the package's ``__init__`` imports lazily, so that a
Ctrl-C while the library is still being imported (numpy, fmpy: the first half second) is
the same one line as one during a run, not a traceback. The commands are in
:mod:`sysdesc.commands`.
"""

import sys


def main(argv: list[str] | None = None) -> int:
    """Run the command line (:func:`sysdesc.commands.main`); 130 when interrupted while the
    library is being imported."""
    try:
        from .commands import main as run
    except KeyboardInterrupt:
        try:
            print("teleop: interrupted", file=sys.stderr)
        except (OSError, ValueError, AttributeError):
            pass
        return 130
    return run(argv)


if __name__ == "__main__":
    sys.exit(main())
