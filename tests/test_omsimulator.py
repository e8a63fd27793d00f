"""Archives and FMUs in tools no one here wrote: OMSimulator (OpenModelica's SSP co-simulation
tool) runs ``teleop ssp`` archives as they are, and the FMU Compliance Checker passes each FMU.
Both are C/C++ hosts, so libpython is preloaded. They come from ../shared/tools; without them
these tests skip."""

import os
import re
import subprocess
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from fmpy.util import read_csv
from lxml import etree

from sysdesc.cli import main
from sysdesc import Package
from sysdesc.description.ssp import NS

TOOLS = Path(__file__).resolve().parents[1].parent / "shared" / "tools"
TARBALLS = sorted(TOOLS.glob("omsimulator-*.tar.xz"))
FMUCHECK = TOOLS / "fmuCheck.linux64"
STEP = 1e-3


def libpython():
    """The shared libpython PythonFMU's binary calls into, or None."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    lib = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    return lib if lib.is_file() else None


def host_env():
    """The environment of a C/C++ host: libpython preloaded, and no venv or PYTHON* settings,
    since the FMUs need nothing beyond the standard library."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env["LD_PRELOAD"] = str(libpython())
    return env


needs_libpython = pytest.mark.skipif(libpython() is None, reason="needs a shared libpython")


@pytest.fixture(autouse=True)
def fmu_cache(fmus, monkeypatch):
    """``teleop ssp`` takes the session's FMU build: nothing is rebuilt."""
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(fmus["MasterSide"].parent))


@pytest.fixture(scope="session")
def omsimulator(tmp_path_factory):
    """OMSimulator extracted once per session; returns the executable."""
    if not TARBALLS:
        pytest.skip(f"no omsimulator-*.tar.xz in {TOOLS}")
    root = tmp_path_factory.mktemp("omsimulator")
    with tarfile.open(TARBALLS[-1]) as tar:
        tar.extractall(root, filter="data")
    # OMSimulator looks for its schemas beside its executable (tools README)
    (root / "bin" / "schema").symlink_to("../lib/x86_64-linux-gnu/OMSimulator/schema")
    return root / "bin" / "OMSimulator"


def read_dsres(path):
    """An OpenModelica result file (dsres layout) as {name: values}. The char matrices
    ``name`` and the matrices ``dataInfo``, ``data_2`` are stored transposed: one column per
    variable. dataInfo row 0 names the matrix (1: parameters, 2: time series, 0: the
    abscissa, time), row 1 the column, 1-based and negative for a negated alias."""
    mat = scipy.io.loadmat(str(path), chars_as_strings=False)
    names = ["".join(col).rstrip("\x00 ") for col in mat["name"].T]
    out = {}
    for name, (which, col) in zip(names, mat["dataInfo"][:2].T):
        data = mat["data_1"] if which == 1 else mat["data_2"]
        out[name] = np.sign(col) * data[abs(col) - 1]
    return out


def test_the_ssd_carries_the_annotation_omsimulator_needs_first(tmp_path):
    """OMSimulator (Model::getSystemType) reads only the first ssc:Annotation of the system,
    by its literal names; the project's own annotation after it still reads back."""
    path = tmp_path / "obstacle.ssp"
    assert main(["ssp", "obstacle", "--out", str(path)]) == 0
    root = etree.fromstring(zipfile.ZipFile(path).read("SystemStructure.ssd"))
    first = root.find("ssd:System/ssd:Annotations", NS)[0]
    assert etree.QName(first).localname == "Annotation" and first.prefix == "ssc"
    assert first.get("type") == "org.openmodelica"
    fixed = first.find("oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", NS)
    assert fixed.prefix == "oms" and fixed.get("description") and float(fixed.get("stepSize")) == STEP
    with Package(path) as pkg:
        assert pkg.step == STEP and "channel.energy" in pkg.system.outputs


def run_and_compare(omsimulator, folder, name, options, argv=(), run_argv=(), remnant=False):
    """Write ``name``'s archive (``teleop ssp`` with ``argv``), run it in OMSimulator with
    ``options`` and check its .mat (full doubles, unlike its .csv) against ``teleop run
    --engine python`` with the same ``argv`` (and ``run_argv``), column by column at the same
    points t_k. ``remnant``: OMSimulator's summed time misses the stop time, and its last row
    is after a step of less than a nanosecond, in which no output may change."""
    ssp = folder / f"{name}.ssp"
    assert main(["ssp", name, "--out", str(ssp), *argv]) == 0
    ref_csv = folder / "ref.csv"
    assert main(["run", name, "--engine", "python", "--out", str(ref_csv), *argv, *run_argv]) == 0
    ref = read_csv(str(ref_csv))
    # without --emitEvents=false each time is written twice
    proc = subprocess.run([str(omsimulator), f"--stopTime={float(ref['time'][-1])!r}", "--emitEvents=false",
                           *options, "--resultFile=r.mat", ssp.name], cwd=folder, env=host_env(),
                          capture_output=True, text=True, timeout=300)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-3000:]
    assert not [line for line in log.splitlines() if line.startswith("error")], log[-3000:]
    result = read_dsres(folder / "r.mat")
    # names are model.system.component.variable; the model and the system are the ssd's
    got = {k.split(".", 2)[2]: v for k, v in result.items() if k.count(".") >= 2}
    t = result["time"]
    if remnant:
        assert 0.0 < t[-1] - t[-2] < 1e-9, t[-3:]
        for column in ref.dtype.names[1:]:             # outputs (an input takes the exchange after it)
            assert got[column][-1] == got[column][-2], column
        t, got = t[:-1], {k: v[:-1] for k, v in got.items()}
    assert len(t) == len(ref["time"]) and np.all(np.diff(t) > 0)
    np.testing.assert_allclose(t, ref["time"], rtol=0, atol=1e-9)
    for column in ref.dtype.names[1:]:
        assert column in got, f"OMSimulator recorded no {column}"
        np.testing.assert_allclose(got[column], ref[column], rtol=0, atol=1e-9, err_msg=column)


@pytest.mark.slow
@needs_libpython
@pytest.mark.parametrize("name", ["obstacle", "free_space"])
def test_omsimulator_runs_the_archive_like_the_in_process_engine(omsimulator, tmp_path, name):
    run_and_compare(omsimulator, tmp_path, name, [f"--stepSize={STEP!r}"])


@pytest.mark.slow
@needs_libpython
def test_omsimulator_runs_a_packet_network_archive_without_an_error(omsimulator, tmp_path):
    """The archive bound the network's empty delay_profile and trace, Strings that OMSimulator
    cannot take: it logged two errors for each network archive ("Unknown ParameterBinding-type")
    although it then ran the defaults those bindings were."""
    run_and_compare(omsimulator, tmp_path, "free_space", [f"--stepSize={STEP!r}"],
                    ["--loss", "0.1", "--jitter", "0.02", "--jitter-model", "ar1", "--seed", "3"])


@pytest.mark.slow
@needs_libpython
def test_omsimulator_runs_a_delay_each_way_like_the_in_process_engine(omsimulator, tmp_path):
    run_and_compare(omsimulator, tmp_path, "obstacle", [f"--stepSize={STEP!r}"],
                    argv=["--delay", "0.05", "--delay-back", "0.15"], run_argv=["--stop-time", "2"],
                    remnant=True)       # 2000 summed steps of 1 ms fall short of 2 s


@pytest.mark.slow
@needs_libpython
def test_omsimulator_takes_the_step_from_the_archive(omsimulator, tmp_path):
    """An archive written at h = 2 ms runs at 2 ms whatever --stepSize says: OMSimulator reads
    the step of the org.openmodelica annotation."""
    run_and_compare(omsimulator, tmp_path, "free_space", ["--stepSize=0.001"], ["--step", "0.002"], ["--stop-time", "1"])


@pytest.mark.slow
@needs_libpython
@pytest.mark.skipif(not FMUCHECK.is_file(), reason=f"no {FMUCHECK}")
@pytest.mark.parametrize("fmu", ["MasterSide", "SlaveSide", "Channel"])
def test_fmu_compliance_checker_finds_no_error(fmus, tmp_path, fmu):
    proc = subprocess.run([str(FMUCHECK), "-k", "cs", "-h", "0.001", "-s", "6", "-o", "out.csv", str(fmus[fmu])],
                          cwd=tmp_path, env=host_env(), capture_output=True, text=True, timeout=300)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-3000:]
    checker = re.search(r"Checker reported:\s*(\d+) Warning\(s\)\s*(\d+) Error\(s\)", log)
    reported = re.search(r"FMU reported:\s*(\d+) warning\(s\) and error\(s\)", log)
    assert checker and reported, log[-3000:]
    assert int(checker.group(2)) == 0, log[-3000:]
    assert int(reported.group(1)) == 0, log[-3000:]
    assert "Simulation finished successfully" in log


@pytest.mark.slow
@needs_libpython
def test_omsimulator_lands_on_a_stop_time_its_summed_steps_miss(omsimulator, tmp_path):
    """OMSimulator adds up its steps: 1700 of 1 ms end 7.6e-14 s short of 1.7 s, and it
    steps that remnant. The FMUs take it as done (they refused it as a change of step)."""
    run_and_compare(omsimulator, tmp_path, "free_space", [f"--stepSize={STEP!r}"], [], ["--stop-time", "1.7"],
                    remnant=True)


@pytest.mark.slow
@needs_libpython
@pytest.mark.skipif(not FMUCHECK.is_file(), reason=f"no {FMUCHECK}")
def test_the_compliance_checkers_summed_time_is_followed_over_a_long_run(fmus, tmp_path):
    """The checker's time is t += h: at h = 0.1 ms it is 1e-10 s off t0 + k·h by t = 36.9 s,
    where the Channel used to refuse its currentCommunicationPoint."""
    proc = subprocess.run([str(FMUCHECK), "-k", "cs", "-h", "0.0001", "-s", "40", "-o", "out.csv",
                           str(fmus["Channel"])], cwd=tmp_path, env=host_env(), capture_output=True, text=True,
                          timeout=300)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "Simulation finished successfully" in log, log[-3000:]
    assert "refused" not in log, log[-3000:]
    assert float(read_csv(str(tmp_path / "out.csv"))["time"][-1]) == pytest.approx(40.0, abs=1e-9)
