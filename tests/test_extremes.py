"""Numbers at the ends of the floats: steps, stops, delays and intervals of 1e308 s or of
5e-324 s, and steps that need more RK4 substeps than a run should take. Each is either run
as the rules say or refused in one line naming it, on every engine; none overflows."""

import math

import pytest

from channel import DelayLine, delay_steps
from channel.delay import ConstantDelay
from master_slave.side import MAX_SUBSTEPS, substeps_of
from sysdesc import InputError, run_python
from sysdesc.cli import main
from sysdesc.run.batch import run_batch
from sysdesc.run.scaffold import MAX_STEPS, number_of_steps


@pytest.fixture(autouse=True)
def fmu_cache(fmus, monkeypatch):
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(fmus["MasterSide"].parent))


def test_a_step_longer_than_the_run_takes_one_step_not_none():
    """The last point is the first t_k ≥ stop: with h = 1e10 s and a stop of 6 s that is t_1."""
    assert number_of_steps(6.0, 1e10) == 1
    assert number_of_steps(6.0, 1e308) == 1
    assert number_of_steps(0.0, 1e-3) == 0
    assert number_of_steps(0.3, 0.1) == 3              # 2.9999999999999996 within the tolerance


def test_a_count_of_steps_beyond_any_float_is_refused_by_the_limit():
    """6 s / 5e-324 s overflows a float: it is counted as more steps than the limit allows."""
    assert number_of_steps(6.0, 5e-324) > MAX_STEPS
    assert number_of_steps(1e308, 1e-3) > MAX_STEPS
    with pytest.raises(InputError, match="more than the limit"):
        run_python("free_space", step_size=5e-324)


def test_substeps_are_counted_or_refused():
    assert substeps_of(1e-3, 1e-3) == 1
    assert substeps_of(2.5e-3, 1e-3) == 3
    assert substeps_of(1e10, math.inf) == 1           # the channel: no internal step
    assert substeps_of(MAX_SUBSTEPS * 1e-3, 1e-3) == MAX_SUBSTEPS
    for h, step in ((1e6, 1e-3), (1e-3, 1e-12), (1e308, 1e-3)):
        with pytest.raises(ValueError, match="RK4 substeps"):
            substeps_of(h, step)


@pytest.mark.parametrize("argv", [["--step", "1e6"], ["--set", "master.max_internal_step=1e-12"]])
@pytest.mark.parametrize("engine", ["python", "fmu"])
def test_a_step_of_a_billion_substeps_is_refused_not_run(tmp_path, monkeypatch, capsys, argv, engine):
    """The in-process engine ran these for hours; the FMU refused them at its first doStep.
    Both refuse them before the run now, as bad input (exit 2), in one line, the same
    line, and write nothing."""
    monkeypatch.chdir(tmp_path)
    code = main(["run", "free_space", "--engine", engine, "--stop-time", "0.2", *argv])
    err = capsys.readouterr().err
    assert code == 2 and err == ("teleop: error: a step of 1e+06 s needs 1e+09 RK4 substeps of at most 0.001 s; "
                                 "the limit is 1e+06\n" if argv[0] == "--step" else
                                 "teleop: error: a step of 0.001 s needs 1e+09 RK4 substeps of at most 1e-12 s; "
                                 "the limit is 1e+06\n"), err
    assert list(tmp_path.iterdir()) == []


def test_a_delay_beyond_any_run_delivers_nothing():
    """A delay of 1e308 s counts as 2⁶² steps (it used to overflow): nothing arrives within a
    run, so the line hands out zeros and keeps every sample's energy in transit."""
    assert delay_steps(1e308, 1e-3) == 2 ** 62
    assert delay_steps(1e308, 5e-324) == 2 ** 62
    assert delay_steps(0.0105, 1e-3) == 11              # halves up, as before
    line = DelayLine(ConstantDelay(1e308), 1e-3)
    for _ in range(100):
        assert line.advance((1.0, 2.0, 3.0)) == (0.0, 0.0, 0.0)
    assert line.energy == pytest.approx(100 * 0.5 * 1e-3 * 14.0)


@pytest.mark.parametrize("name", ["channel.delay", "channel.playout_delay"])
def test_a_delay_of_1e308_runs_alike_on_every_engine(name):
    """The slave hears nothing: its port takes no energy; the engines agree to the bit."""
    values = {name: 1e308, "channel.network": 1} if "playout" in name else {name: 1e308}
    if "playout" in name:
        values["channel.receiver"] = 1
    scalar = run_python("free_space", stop_time=0.2, start_values=values)
    assert float(scalar["slave.energy_port"][-1]) == 0.0
    [batch] = run_batch("free_space", [values], stop_time=0.2)
    assert batch.names == scalar.names
    assert (batch.data == scalar.data).all()


@pytest.mark.parametrize("interval", [1.0, 1e300, 1e308])
def test_an_output_interval_longer_than_the_run_records_the_first_and_last_point(interval):
    """1e300 s was refused as no whole number of steps, the nearest named 1e+300 s."""
    r = run_python("free_space", stop_time=0.05, output_interval=interval)
    assert [float(t) for t in r["time"]] == [0.0, 0.05]


def test_a_network_setting_beyond_the_fmus_types_is_refused_by_the_in_process_engine_too():
    """The FMU refuses a send period beyond a 32-bit Integer; run_python used to run it."""
    from channel import NetworkConfig
    with pytest.raises(InputError, match="channel.send_period is a 32-bit Integer"):
        run_python("free_space", stop_time=0.01, network=NetworkConfig(send_period=2 ** 40))


@pytest.mark.parametrize("engine", ["python", "fmu", "batch"])
def test_a_grip_handle_around_the_end_effector_is_refused_with_its_reason(tmp_path, monkeypatch, capsys, engine):
    """The SlaveSide's defaults put the end effector at (1, −1.1e-16): 4.6e-16 m from the
    default crank centre (1, 0), where the crank's angle is undefined and M/ρ is about 1e18 N
    (it used to run away at the second step, "no longer finite"). Each engine names the cause."""
    monkeypatch.chdir(tmp_path)
    words = "from the grip handle's centre (1, 0), where the crank's angle is undefined"
    if engine == "batch":
        with pytest.raises(InputError, match="grip handle's centre"):
            run_batch("free_space", [{"slave.environment_model": 3}], stop_time=0.1)
        return
    code = main(["run", "free_space", "--engine", engine, "--stop-time", "0.1", "--set", "slave.environment_model=3"])
    err = capsys.readouterr().err
    assert code != 0 and words in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []
    # the handle task itself starts on the circle, and runs
    assert main(["run", "handle", "--engine", engine, "--stop-time", "0.05"]) == 0


@pytest.mark.parametrize("values,words", [
    ({"master.b": 5e-324}, "the master side's s_out_x at the start is nan"),     # the declared min: b > 0
    ({"slave.arm_a1": 1e300}, "the slave side's energy_stored at the start is nan"),
])
def test_parameters_the_arithmetic_cannot_carry_are_refused_at_the_start(fmus, values, words, monkeypatch):
    """Each value in its declared range, together beyond doubles: the FMU sent NaN from its
    initialization with status OK and refused only its first step; the in-process engine
    wrote a first row of NaN. Each engine now refuses before the first step, saying why:
    the FMU engine as bad input before it loads an FMU, and the FMU itself, past that
    check, at its initialization."""
    import sysdesc
    with pytest.raises(InputError, match=words):
        run_python("free_space", stop_time=0.01, start_values=values)
    with pytest.raises(sysdesc.ParameterError, match=words):
        sysdesc.simulate(sysdesc.teleop_system("free_space", fmus), stop_time=0.01, start_values=values)
    monkeypatch.setattr(sysdesc.run.scaffold, "check_sides", lambda system, h: None)
    with pytest.raises(sysdesc.ComponentFailure) as failure:
        sysdesc.simulate(sysdesc.teleop_system("free_space", fmus), stop_time=0.01, start_values=values)
    assert failure.value.call == "exitInitializationMode" and words in str(failure.value)
    with pytest.raises(sysdesc.ParameterError, match=words):
        run_batch("free_space", [values], stop_time=0.01)
