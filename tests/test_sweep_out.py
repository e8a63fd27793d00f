"""A sweep's --out is checked before the first run: what stands in its place and cannot be
replaced is refused at once, and leaves nothing behind (it used to be found after every run)."""

import pytest

import sysdesc.tools.sweep as sweep
from sysdesc import SpecError, run_sweep

SPEC = """scenario = "free_space"
engine = "python"
stop_time = 0.01
[parameters]
T = ["channel.delay"]
[grid]
T = [0.01, 0.02]
"""


@pytest.fixture
def no_runs(monkeypatch):
    """Every way a sweep could start running fails the test."""
    def refuse(*args, **kwargs):
        raise AssertionError("a run started")
    monkeypatch.setattr(sweep, "_run_on_dask", refuse)


@pytest.mark.parametrize("what,make,words", [
    ("a folder", lambda p: p.mkdir(), "is a folder, not a file"),
    ("junk", lambda p: p.write_text("junk"), "not a table of results"),
    ("a table of something else", lambda p: p.write_text("a,b\n"), "no column 'id'"),
])
def test_an_out_that_cannot_be_replaced_is_refused_before_any_run(tmp_path, no_runs, what, make, words):
    (tmp_path / "s.toml").write_text(SPEC)
    out = tmp_path / ("r.csv" if "something" in what else "r.parquet")
    make(out)
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(SpecError, match=words):
        run_sweep(tmp_path / "s.toml", out, workers=1, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == before        # no .parts, no lock
    if out.is_file():
        assert out.read_text() in ("junk", "a,b\n")
