"""examples/run_in_libcosim.py: an archive of ``teleop ssp`` in libcosim gives the result
``teleop run --engine python`` writes, the same columns in the same layout and the same
numbers."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from sysdesc.cli import main

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "run_in_libcosim.py"


def test_example_runs_free_space_like_the_in_process_engine(fmus, tmp_path, monkeypatch):
    pytest.importorskip("libcosimpy")
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(fmus["MasterSide"].parent))
    ssp = tmp_path / "free_space.ssp"
    assert main(["ssp", "free_space", "--out", str(ssp)]) == 0
    ref_csv = tmp_path / "ref.csv"
    assert main(["run", "free_space", "--engine", "python", "--stop-time", "1", "--out", str(ref_csv)]) == 0
    proc = subprocess.run([sys.executable, str(EXAMPLE), ssp.name, "--stop-time", "1", "--out", "libcosim.csv"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got_csv = tmp_path / "libcosim.csv"
    assert got_csv.read_text().splitlines()[0] == ref_csv.read_text().splitlines()[0]   # the header
    got, ref = read_csv(str(got_csv)), read_csv(str(ref_csv))
    assert got.dtype.names == ref.dtype.names and len(got) == len(ref) == 1001
    for column in ref.dtype.names:
        np.testing.assert_allclose(got[column], ref[column], rtol=0, atol=1e-9, err_msg=column)


@pytest.mark.parametrize("args,words", [
    # the archive itself as --out: the run wrote its CSV over the archive
    (["--out", "free_space.ssp"], "--out 'free_space.ssp' must end in .csv"),
    (["--out", "no/such/folder/r.csv"], "--out 'no/such/folder/r.csv': no folder 'no/such/folder'"),
    # libcosim steps in whole nanoseconds: it ran 333 333 ns and the times said k·0.00033333333333 s
    (["--step", "0.00033333333333"], "a step of 0.00033333333333 s is not a whole number of nanoseconds"),
    (["--step", "1e-12"], "a step of 1e-12 s is not a whole number of nanoseconds"),
])
def test_what_the_example_cannot_do_is_refused_before_it_runs(fmus, tmp_path, monkeypatch, args, words):
    pytest.importorskip("libcosimpy")
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(fmus["MasterSide"].parent))
    ssp = tmp_path / "free_space.ssp"
    assert main(["ssp", "free_space", "--out", str(ssp)]) == 0
    before = ssp.read_bytes()
    proc = subprocess.run([sys.executable, str(EXAMPLE), ssp.name, "--stop-time", "0.01", *args],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stderr.splitlines()[-1] == f"run_in_libcosim.py: error: {words}" \
        + ("" if "nanoseconds" not in words else ", which libcosim steps in"), proc.stderr
    assert ssp.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["free_space.ssp"]
