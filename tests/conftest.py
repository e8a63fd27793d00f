import signal
import tempfile

import pytest


def pytest_configure(config):
    """SIGINT as a terminal gives it, to this process and the ones it starts. A suite started
    in a shell's background job (``pytest … &`` in a script) inherits SIGINT ignored, and so
    would every ``teleop`` the tests start, which keeps a signal it was started ignoring
    ignored: the tests of Ctrl-C saw none, and 9 of them failed after waiting out their time."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session", autouse=True)
def _session_tmpdir(tmp_path_factory):
    """TMPDIR, for this process and the ones it starts, is a folder of the session's, which
    pytest prunes after three sessions: fmpy's ``extract`` with no target and the scripts run
    in subprocesses unpack into the temporary folder and leave it there, about 20 FMU copies a
    run of the suite, which would pile up in /tmp."""
    folder = str(tmp_path_factory.mktemp("tmpdir"))
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TMPDIR", folder)
        mp.setattr(tempfile, "tempdir", None)         # gettempdir() reads TMPDIR again
        assert tempfile.gettempdir() == folder
        yield folder


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """The three FMUs, built once per test session into a temporary folder."""
    from fmus.build import build_fmus
    return build_fmus(tmp_path_factory.mktemp("fmus"))


def build_slave(folder, class_name: str, source: str):
    """Build a PythonFMU slave of ``class_name`` from ``source`` into ``folder``; its path."""
    from pythonfmu import FmuBuilder
    script = folder / f"{class_name.lower()}.py"
    script.write_text(source)
    FmuBuilder.build_FMU(script, dest=folder)
    return folder / f"{class_name}.fmu"
