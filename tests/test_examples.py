"""The example scripts as a user runs them (from an audit): run_and_plot.py writes only into
its OUT_FOLDER and says what the result holds, each script's --help is help, and a folder
that cannot be one is one line, exit 2. (run_in_libcosim.py: tests/test_libcosim_example.py.)"""

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

import sysdesc

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def script(name, *args, cwd, env=None, timeout=300):
    return subprocess.run([sys.executable, str(EXAMPLES / name), *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, env=env)


def test_run_and_plot_writes_only_its_three_files_and_reports_the_result(fmus, tmp_path, monkeypatch):
    """Run from a folder of the user's, it wrote the FMUs into OUT_FOLDER/fmus (the source
    tree's fmus/ package, run from the clone's root); they go where `teleop run` keeps them.
    The peak force it prints is the CSV's largest push of the wall, read back here."""
    import os
    env = {**os.environ, "TELEOP_FMU_CACHE": str(fmus["MasterSide"].parent)}
    (tmp_path / "work").mkdir()
    proc = script("run_and_plot.py", "out", cwd=tmp_path / "work", env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert sorted(p.name for p in (tmp_path / "work").iterdir()) == ["out"]
    assert sorted(p.name for p in (tmp_path / "work" / "out").iterdir()) == ["obstacle.csv", "obstacle.json",
                                                                            "obstacle.png"]
    result = sysdesc.read_result(tmp_path / "work" / "out" / "obstacle.csv")
    assert f"peak {-result['slave.env_fx'].min():.1f} N at impact" in proc.stdout
    assert "largest difference 0.0e+00 (equal to 1e-9)" in proc.stdout


@pytest.mark.parametrize("name", ["run_and_plot.py", "network_study.py", "network_study_maps.py",
                                  "run_in_libcosim.py"])
def test_help_is_help_and_runs_nothing(tmp_path, name):
    """--help made a folder named '--help' and ran the whole job (run_and_plot.py), or ran
    the whole study (network_study.py, a minute of CPU)."""
    proc = script(name, "--help", cwd=tmp_path, timeout=60)
    assert proc.returncode == 0 and proc.stdout.startswith("usage: "), proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_folder_that_cannot_be_one_is_one_line(tmp_path):
    """Both scripts ended in a traceback of mkdir (exit 1)."""
    (tmp_path / "afile").write_text("")
    proc = script("run_and_plot.py", "afile", cwd=tmp_path, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.splitlines()[-1].startswith("run_and_plot.py: error: OUT_FOLDER 'afile' cannot be a folder")
    rows = [{"id": str(i), "drift": 0.1, "pos_rmse": 0.01, "force_rmse": 1.0, "jitter": j, "loss": 0.0,
             "receiver": 0, "compensation": 0, "error": ""} for i, j in enumerate((0.0, 0.01))]
    pd.DataFrame(rows).to_csv(tmp_path / "r.csv", index=False)
    proc = script("network_study_maps.py", "r.csv", "afile", cwd=tmp_path, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.splitlines()[-1].startswith("network_study_maps.py: error: folder 'afile' cannot be made")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "r.csv"]
