"""The benchmarks still run what they claim to measure (a benchmark nobody runs rots: the
FMI-floor measurement broke once when the channel's step took payloads). Tiny runs, no
timing asserted."""

import importlib.util
import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def load(name):
    spec = importlib.util.spec_from_file_location(f"benchmark_{name}", ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_fmi_floor_is_measured_once_per_communication_step():
    """The trivial calls made among the physics: one round of 9 a step, through the
    in-process loop, with the physics running or held."""
    cosim = load("cosim_speed")
    for held in (False, True):
        made = []
        cosim.in_process_loop(lambda: made.append(1), stop=0.05, held=held)
        assert len(made) == 50
    cosim.c_calls()()                        # the 9 foreign calls of the C library run


def test_the_floor_makes_the_calls_the_orchestrator_makes(fmus):
    """Per component, values read (exchanged plus recorded) and set, as the model's columns
    give them: the master reads its 3 waves and its 10 recorded outputs (pose, operator
    wrench, 4 energies), the channel its 6 waves, energy and 2 delays; the channel takes 6
    waves, each side 3."""
    cosim = load("cosim_speed")
    assert cosim.call_sizes(fmus) == [(13, 3), (9, 6), (13, 3)]
    cosim.fmu_loop(fmus, None, stop=0.02)
    cosim.fmu_loop(fmus, None, stop=0.02, held=True)      # the FMUs' physics held, as measured


def test_the_sweep_benchmark_runs_its_engines():
    sweep = load("sweep_speed")
    runs, steps = sweep.batch_rate(0.01, 3)
    assert runs > 0 and steps == pytest.approx(runs * 10)
    assert sweep.scalar_rate(0.01, 1)[0] > 0
    assert [c["channel.delay"] for c in sweep.cases(3)] == pytest.approx([0.01, 0.105, 0.2])
    for extra in sweep.FEATURES.values():
        scalar, batch = sweep.feature_rates(0.01, 2, 1, extra)
        assert scalar > 0 and batch > 0
    assert sweep.memory_per_case(0.01, 2, sweep.FEATURES["network, 10 % loss, compensation"]) > 0
    small = sweep.small_batches(0.005, 1)
    assert set(small) == {(label, n) for label in ("plain", "network") for n in sweep.SMALL_BATCHES}
    assert all(ratio > 0 for ratio in small.values())


def test_the_engine_benchmark_times_both_sides_and_the_channel():
    engine = load("engine_speed")
    times = engine.side_times(1)
    channel = times.pop("channel")
    assert set(times) == {"master", "slave"} and all(t > 0 for three in times.values() for t in three)
    assert channel > 0


def test_the_batch_floor_counts_the_sines_and_cosines_of_the_rk4_step():
    """Each of RK4's four stages takes 14: sin and cos of the three absolute link angles (the
    pose, 6), cos and sin of q2, q2 + q3 and q3 (mass matrix and Coriolis terms, 6), and the
    sines of the orientation springs k_c and k_v (2); the wave sent at the end takes one
    more, its k_v spring's."""
    floor, trig, ops, t_trig, t_op = load("sweep_speed").numpy_floor(2, repeat=10)
    assert trig == 4 * 14 + 1
    assert ops > 0 and t_trig > 0 and t_op > 0
    assert floor == pytest.approx((trig * t_trig + ops * t_op) / 2)


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_instruction_counts_grow_with_the_work_done():
    """callgrind's count of a process that also sums 2·10⁵ integers exceeds that of one that
    does not by at least four instructions an integer (load, add, count, branch)."""
    count = load("instructions").instructions
    assert count("total = sum(range(200_000))") - count("total = 0") >= 4 * 200_000


def test_the_sweep_benchmark_times_an_older_scalar_engine(tmp_path):
    """--against REV: the scalar engine of this tree and of 82202c1 (whose run_python takes a
    ChannelConfig, not start values) each run in a process of their own."""
    have = subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", "82202c1^{commit}"], capture_output=True)
    if have.returncode != 0:
        pytest.skip("82202c1 is not in this clone's history")
    sweep, revision_env = load("sweep_speed"), load("engine_speed").revision_env
    folder = tmp_path / "rev"
    folder.mkdir()
    for env in (dict(os.environ, PYTHONPATH=str(ROOT)), revision_env("82202c1", str(folder))):
        assert sweep.revision_rate(env, 0.01, 1, tmp_path) > 0
