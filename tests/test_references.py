"""The reference results do not move: made again as tests/references/make_references.py
makes them, each CSV is the committed file byte for byte (issue 13: faster physics, the
same numbers). A change of the order of a sum shows here, in the last digit of a column."""

import importlib.util
from pathlib import Path

import pytest

import sysdesc

HERE = Path(__file__).parent / "references"
spec = importlib.util.spec_from_file_location("make_references", HERE / "make_references.py")
make = importlib.util.module_from_spec(spec)
spec.loader.exec_module(make)


@pytest.mark.parametrize("name", list(sysdesc.SCENARIOS))
def test_a_reference_made_again_is_the_committed_file(name, tmp_path):
    made = make.reference(name, tmp_path)
    assert made.read_bytes() == (HERE / f"{name}.csv").read_bytes()
