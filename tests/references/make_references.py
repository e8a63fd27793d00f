"""Make the reference results of the four scenarios: the in-process engine at a step four
times finer than the default (0.25 ms, the same 0.2 s delay = 800 steps), recorded every
2 ms. Run from the repository root:

    python tests/references/make_references.py
"""

from pathlib import Path

from sysdesc import run_python
from sysdesc import write_result
from sysdesc import SCENARIOS

HERE = Path(__file__).parent


def reference(name: str, folder: Path = HERE) -> Path:
    """Run scenario ``name`` as its reference is made and write it into ``folder``."""
    result = run_python(name, step_size=2.5e-4, output_interval=0.002)
    result.meta["purpose"] = "reference: in-process engine at h = 0.25 ms, every 2 ms"
    write_result(folder / f"{name}.csv", result)
    return folder / f"{name}.csv"


if __name__ == "__main__":
    for name in SCENARIOS:
        print(f"{name}: {reference(name)}")
