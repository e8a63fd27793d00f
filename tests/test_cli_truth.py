"""The command line tells the truth about what ran, refuses what makes no sense, and can be
found out from itself (issue 11)."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from sysdesc.cli import main


@pytest.fixture(autouse=True)
def fmu_cache(fmus, monkeypatch, tmp_path):
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(fmus["MasterSide"].parent))
    monkeypatch.chdir(tmp_path)


def run(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def meta_of(path):
    return json.loads(open(path.replace(".csv", ".json")).read())


@pytest.mark.parametrize("engine", ["python", "fmu"])
def test_the_sidecar_says_what_ran(engine, capsys):
    code, _, err = run(["run", "bolt", "--engine", engine, "--set", "channel.delay=0.05", "--stop-time", "0.3",
                        "--out", "a.csv"], capsys)
    assert code == 0, err
    m = meta_of("a.csv")
    assert m["channel"]["kind"] == "constant" and m["channel"]["delay"] == 0.05
    assert m["end_to_end_delay"]["to_slave_seconds"] == 0.05 and m["parameters"]["channel"]["delay"] == 0.05
    assert m["algorithm"] == "jacobi" and m["engine"] == engine
    assert m["versions"]["numpy"] and ("fmpy" in m["versions"]) == ("pythonfmu" in m["versions"]) == (engine == "fmu")
    code, _, err = run(["run", "bolt", "--engine", engine, "--jitter", "0.01", "--seed", "4", "--stop-time", "0.5",
                        "--out", "j.csv"], capsys)
    assert code == 0, err
    m = meta_of("j.csv")
    assert m["channel"]["kind"] == "jitter" and m["channel"]["jitter"] == 0.01 and m["channel"]["seed"] == 4
    data = np.genfromtxt("j.csv", delimiter=",", names=True, deletechars="")
    seen = data["channel.delay_to_slave"][1:]
    e2e = m["end_to_end_delay"]
    assert e2e["varying"] and e2e["to_slave_seconds"]["min"] == seen.min() and e2e["to_slave_seconds"]["max"] == seen.max()
    assert e2e["to_slave_seconds"]["mean"] == pytest.approx(seen.mean(), rel=1e-12)
    assert e2e["over_rows"] == len(seen) == m["rows"] - 1


def test_the_delays_of_a_coarser_record_say_over_how_many_rows_they_are(tmp_path, monkeypatch, capsys):
    """The same jittered run recorded every step and every 0.25 s: the second's figures are
    over its 4 rows after the first (its extremes may be another), and it says so."""
    monkeypatch.chdir(tmp_path)
    stats = {}
    for interval in ("0.001", "0.25"):
        code, _, err = run(["run", "handle", "--engine", "python", "--jitter", "0.02", "--seed", "5", "--stop-time",
                            "1", "--output-interval", interval, "--out", f"j{interval}.csv"], capsys)
        assert code == 0, err
        e2e = meta_of(f"j{interval}.csv")["end_to_end_delay"]
        seen = np.genfromtxt(f"j{interval}.csv", delimiter=",", names=True, deletechars="")["channel.delay_to_slave"]
        assert e2e["over_rows"] == len(seen) - 1 and e2e["to_slave_seconds"]["max"] == seen[1:].max()
        stats[interval] = e2e["over_rows"]
    assert stats == {"0.001": 1000, "0.25": 4}


@pytest.mark.parametrize("engine", ["python", "fmu"])
def test_a_trace_whose_first_packets_are_lost_gives_no_delay_of_zero(engine, capsys):
    """Until a packet that is not lost is on its way the network knows no delay, and its delay
    column holds 0; the sidecar's figures are of the delays the waves had (at least a step,
    here about the trace's 0.15 s), over the rows that had one."""
    Path("tr.csv").write_text("send_time,delay\n0.0,\n0.01,nan\n0.02,0.15\n0.3,0.15\n")
    code, _, err = run(["run", "obstacle", "--engine", engine, "--trace", "tr.csv", "--stop-time", "0.4",
                        "--out", "t.csv"], capsys)
    assert code == 0, err
    data = np.genfromtxt("t.csv", delimiter=",", names=True, deletechars="")
    e2e = meta_of("t.csv")["end_to_end_delay"]
    for way in ("slave", "master"):
        seen = data[f"channel.delay_to_{way}"][1:]
        assert 10 <= (seen == 0).sum() <= 30 and (seen[seen > 0] >= 0.15).all()
        stats = e2e[f"to_{way}_seconds"]
        assert stats["min"] == seen[seen > 0].min() >= 0.15 and stats["max"] == seen.max()
        assert stats["mean"] == pytest.approx(seen[seen > 0].mean(), rel=1e-12)


@pytest.mark.parametrize("varying", [["--delay-profile", "flat.csv"], ["--delay", "0.05", "--loss", "1e-9"]])
def test_a_varying_delay_under_gauss_seidel_records_the_end_to_end_delay(tmp_path, monkeypatch, capsys, varying):
    """A profile that stays at 0.05 s, and a network that loses nothing, deliver every wave as
    a constant delay of 0.05 s does: their end-to-end delays are the constant delay's, which
    Gauss–Seidel makes two steps shorter to the slave. They were recorded as the channel
    counts them (0.05 s), and the metrics' delay_used too."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "flat.csv").write_text("0,0.05\n1,0.05\n")
    out = {}
    for name, extra in (("constant", ["--delay", "0.05"]), ("varying", varying)):
        code, _, err = run(["run", "obstacle", "--engine", "python", "--algorithm", "gauss-seidel", "--step", "0.005",
                            "--stop-time", "0.3", *extra, "--out", f"{name}.csv"], capsys)
        assert code == 0, err
        out[name] = meta_of(f"{name}.csv")["end_to_end_delay"]
    constant, seen = out["constant"], out["varying"]
    assert constant["to_slave_seconds"] == pytest.approx(0.04) and constant["to_master_seconds"] == pytest.approx(0.05)
    # after the first wave (before it the profile's delay is the channel's own count)
    for way in ("slave", "master"):
        assert seen[f"to_{way}_seconds"]["max"] == pytest.approx(constant[f"to_{way}_seconds"], abs=1e-15)
    import sysdesc
    r = sysdesc.read_result("varying.csv")
    assert sysdesc.metrics(r)["delay_used"] == pytest.approx(0.04, abs=1e-15)
    assert "; Gauss–Seidel: 0.01 s less to the slave end to end (engine" in sysdesc.plot_result(r)._suptitle.get_text()


CONFLICTS = [
    (["run", "free_space", "--delay", "0.1", "--delay-profile", "p.csv"], "give one"),
    (["run", "free_space", "--seed", "3"], "needs --jitter"),
    (["run", "free_space", "--set", "channel.delay=0.05", "--delay", "0.1"], "both set channel.delay"),
    # a constant delay and a profile are one choice; the network options make every network parameter
    (["run", "free_space", "--set", "channel.delay_profile=0 0.1; 1 0.3", "--delay", "0.05"],
     "--set channel.delay_profile and --delay both set"),
    (["run", "free_space", "--set", "channel.send_period=3", "--send-period", "2"], "both set channel.send_period"),
    (["run", "free_space", "--set", "channel.loss_probability=0.5", "--loss", "0.1"],
     "both set channel.loss_probability"),
    (["run", "free_space", "--set", "channel.in_order=0", "--in-order"], "both set channel.in_order"),
    (["run", "free_space", "--set", "channel.playout_delay=0.5", "--playout", "0.3"], "both set channel.playout_delay"),
    (["run", "free_space", "--set", "channel.correlation_time=0.5", "--jitter", "0.01", "--jitter-model", "ar1",
      "--correlation-time", "0.3"], "the network options (--jitter-model, --correlation-time) both set"),
    (["run", "free_space", "--output-interval", "0.0015"], "nearest that are: 0.001 s or 0.002 s"),
    (["run", "free_space", "--engine", "python", "--output-interval", "0.0015"], "not a whole number of steps"),
    (["run", "free_space", "--delay-profile", "three.csv"], "expected two numbers"),
    (["plot", "a.csv", "--out", "fig.xyz"], "must end in .png"),
    (["run", "free_space", "--fmu-dir", "nowhere"], "does not exist"),
    (["run", ""], "'' names no scenario or file"),          # was "'.' is a folder"
    # an --fmu-dir nothing reads was passed over in silence
    (["run", "free_space", "--engine", "python", "--fmu-dir", "."], "--fmu-dir: the in-process engine runs no FMUs"),
    (["run", "free_space", "--step", "1e-9", "--stop-time", "1"], "more than the limit"),
    (["compare", "a.csv", "a.csv", "--tolerance", "nothing=1"], "not a column"),
    (["compare", "a.csv", "a.csv", "--tolerance", "=1"], "--tolerance '=1': names no column before '='"),
    (["compare", "a.csv", "a.csv", "--columns", "time"], "column 'time' is the axis every column is compared over"),
    # an archive that `teleop run` would refuse is not written
    (["ssp", "obstacle", "--out", "o.ssp", "--step", "1e308"], "needs inf RK4 substeps"),
    # each step allowed, but `teleop run o.ssp` would refuse the 6 s of them
    (["ssp", "obstacle", "--out", "o.ssp", "--set", "master.max_internal_step=1e-8"],
     "master: 6000 steps of 100000 RK4 substeps each: 6e+08 substeps, more than the limit of 1e+08"),
    (["ssp", "obstacle", "--out", "o.ssp", "--step", "1e-9"], "6e+09 steps of 1e-09 s to reach 6 s"),
    # at three digits the count just past the limit read as the limit: "needs 1e+06 … the limit is 1e+06"
    (["run", "free_space", "--step", "1000.5"], "a step of 1000.5 s needs 1000500 RK4 substeps of at most 0.001 s"),
    (["ssp", "obstacle", "--out", "o.ssp", "--set", "master.max_internal_step=1e-300"], "needs 1e+297 RK4 substeps"),
    (["build", "--out", ""], "--out '' names no folder"),
    (["run", "free_space", "--max-steps", "0"], "must be a positive whole number, not 0"),
    # the count, not the 2⁶³ it stops counting at
    (["run", "free_space", "--step", "1e-300", "--stop-time", "1"], "1e+300 steps of 1e-300 s"),
    # the last of two would win, silently
    (["run", "free_space", "--set", "slave.b=5", "--set", "slave.b=6"], "--set slave.b is given twice (5 and 6)"),
    (["compare", "a.csv", "a.csv", "--tolerance", "1e-3", "--tolerance", "1e-4"], "for every column is given twice"),
    (["run", "free_space", "--trace", "three.csv", "--delay", "0.1"], "--delay would go unused"),
    (["run", "free_space", "--trace", "three.csv", "--delay-back", "0.1"], "--delay-back would go unused"),
    (["run", "free_space", "--delay-back", "0.1", "--delay-profile", "p.csv"], "the profile gives both directions"),
    (["ssp", "obstacle", "--out", "o.ssp", "--delay-back", "0.1", "--delay-profile", "p.csv"],
     "--delay-back and --delay-profile"),
    (["run", "free_space", "--delay-back", "0.1", "--set", "channel.delay_back=0.2"], "both set channel.delay_back"),
    (["ssp", "obstacle", "--out", "o.ssp", "--set", "channel.delay_back=0.1", "--set", "channel.delay_profile=0 0.1"],
     "the profile gives both directions"),
    # in the options' words, not NetworkConfig's
    (["run", "free_space", "--trace", "three.csv", "--jitter", "0.01"], "--jitter would go unused"),
    (["run", "free_space", "--max-steps", "1.5e0"], "'1.5e0' is not a whole number"),
    (["run", "free_space", "--max-steps", "inf"], "'inf' is not a whole number"),
    # argparse takes "-1e-3" and "-inf" for options of their own: the option's own refusal, not
    # "expected one argument"
    (["run", "free_space", "--delay-back", "-1e-3"], "--delay-back must be a non-negative number of seconds, not -0.001"),
    (["ssp", "obstacle", "--out", "o.ssp", "--delay", "-inf"], "--delay must be a non-negative number of seconds, not -inf"),
    (["run", "free_space", "--stop-time", "-1E2"], "--stop-time must be a non-negative number of seconds, not -100.0"),
    (["sweep-plot", "a.csv", "--x", "T", "--y", "b", "--metric", "pos_rmse"], "is drawn by `teleop plot`)\n"),
    # pandas' "Grouper for 'T' not 1-dimensional", exit 1
    (["sweep-plot", "a.csv", "--x", "T", "--y", "b", "--metric", "T"], "--metric 'T' is also --x"),
    # a whole number past 2⁶³: its repr in the message raised, "Exceeds the limit (4300 digits)", exit 1
    (["run", "free_space", "--send-period", "1e5000"], "argument --send-period: '1e5000' is out of range: at most "
                                                       "9223372036854775807 (2**63 - 1) in magnitude"),
    (["run", "free_space", "--jitter", "0.001", "--seed", "1e5000"], "argument --seed: '1e5000' is out of range"),
    (["run", "free_space", "--max-steps", "-1e30"], "'-1e30' is out of range"),
    # each in range, together no finite start: the FMU engine failed at its initialisation, exit 1,
    # and teleop ssp wrote an archive no run could start
    (["run", "free_space", "--set", "master.b=1e-320"], "the master side's s_out_x at the start is nan"),
    (["ssp", "free_space", "--out", "x.ssp", "--set", "slave.b=1e-320"], "the slave side's s_out_x at the start is nan"),
    # '' was taken for no --out: the default file was written
    (["sweep", "s.toml", "--out", ""], "--out '' names no file"),
    (["run", "free_space", "--engine", "python", "--out", "o.csv/"], "--out 'o.csv/' ends in '/'"),  # wrote o.csv
    (["compare", "", "a.csv"], "'' names no file"),                           # "'' is a folder"
    (["sweep", ""], "the specification '' names no file"),                    # "'.' is a folder"
]


@pytest.mark.parametrize("argv,words", CONFLICTS, ids=[" ".join(a[1:]) for a, _ in CONFLICTS])
def test_refused_with_one_line(argv, words, capsys, tmp_path):
    (tmp_path / "p.csv").write_text("0,0.1\n1,0.2\n")
    (tmp_path / "three.csv").write_text("0,0.1,5\n1,0.2,5\n")
    assert main(["run", "free_space", "--engine", "python", "--stop-time", "0.01", "--out", "a.csv"]) == 0
    capsys.readouterr()
    before = sorted(p.name for p in tmp_path.iterdir())
    code, _, err = run(argv, capsys)
    assert code == 2 and err.count("\n") == 1 and words in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.skipif(not Path("/proc/self/mem").exists(), reason="Linux's /proc")
@pytest.mark.parametrize("argv", [["run", "free_space", "--engine", "python", "--delay-profile", "/proc/self/mem"],
                                  ["run", "free_space", "--engine", "python", "--trace", "/proc/self/mem"],
                                  ["compare", "a.csv", "/proc/self/mem"], ["plot", "/proc/self/mem"]],
                         ids=["--delay-profile", "--trace", "compare", "plot"])
def test_a_file_whose_reading_fails_is_named(argv, capsys, tmp_path):
    """/proc/self/mem is a regular file whose reading fails at offset 0 (EIO): the error
    was "[Errno 5] Input/output error", naming no file, exit 1."""
    assert main(["run", "free_space", "--engine", "python", "--stop-time", "0.01", "--out", "a.csv"]) == 0
    capsys.readouterr()
    code, _, err = run(argv, capsys)
    assert code == 2 and err.count("\n") == 1 and "/proc/self/mem: cannot be read (Input/output error)" in err, err


def test_a_whole_number_of_a_million_digits_is_refused_at_once(tmp_path):
    """int() of 1e1000000 took minutes, in C, where SIGTERM waits: the run hung."""
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, "-m", "sysdesc.cli", "run", "free_space", "--engine", "python",
                           "--max-steps", "1e1000000"], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "'1e1000000' is out of range" in proc.stderr, proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_discoverable(capsys):
    code, out, err = run([], capsys)
    assert code == 2 and "run" in err and "scenarios" in err and "examples:" in err
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("teleop (ipc-teleop) ")
    code, out, _ = run(["scenarios"], capsys)
    assert code == 0 and [line.split()[0] for line in out.splitlines()] == ["free_space", "obstacle", "bolt", "handle"]
    code, out, _ = run(["params", "channel"], capsys)
    assert code == 0 and "delay" in out and "jitter" in out and "seed" in out
    rows = {line.split()[0]: line for line in out.splitlines()[1:]}
    assert "any text" in rows["delay_profile"] and "[0, 1]" in rows["network"]
    code, out, _ = run(["params", "master"], capsys)           # the range each parameter is checked against
    rows = {line.split()[0]: line for line in out.splitlines()[1:]}
    assert "(0, inf)" in rows["ipc_mass"] and "(-inf, inf)" in rows["arm_lc1"]
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert "examples:" in capsys.readouterr().out



@pytest.mark.parametrize("component", ["master", "slave", "channel"])
def test_params_lists_each_range_once_in_one_column(component, capsys):
    """`teleop params` printed each range twice, in its column ("[0.0, inf)") and again at the
    end of the description ("[0, inf)"), and an 18-digit start value pushed its row's columns
    out of line. Each row now holds the range once, read from the modelDescription's min and
    max as fmpy reads them, and every row's range starts in the same column."""
    from fmpy import read_model_description
    from fmus.build import build_fmus
    from sysdesc.description.system import FMU_NAMES
    md = read_model_description(str(build_fmus()[FMU_NAMES[component]]))
    declared = {v.name: v for v in md.modelVariables if v.causality == "parameter"}
    code, out, _ = run(["params", component], capsys)
    rows = out.splitlines()[1:]
    assert code == 0 and [r.split()[0] for r in rows] == list(declared)
    starts = set()
    interval = re.compile(r"([\[(])(\S+), (\S+)([\])])")
    for row in rows:
        v = declared[row.split()[0]]
        found = list(interval.finditer(row))
        if v.type == "String":
            assert not found and row.count("any text") == 1, row
            starts.add(row.index("any text"))
            continue
        assert len(found) == 1, row           # in its column, not again in the description
        left, low, high, right = found[0].groups()
        # FMI's min is inclusive; the smallest positive double stands for "above 0"
        assert (left, float(low)) == (("(", -math.inf) if v.min is None else
                                      ("(", 0.0) if float(v.min) == 5e-324 else ("[", float(v.min))), row
        assert (float(high), right) == ((math.inf, ")") if v.max is None else (float(v.max), "]")), row
        starts.add(found[0].start())
    assert len(starts) == 1


def test_fmu_dir_runs_the_fmus_it_names(fmus, capsys):
    code, _, err = run(["run", "bolt", "--fmu-dir", str(fmus["MasterSide"].parent), "--stop-time", "0.1",
                        "--out", "b.csv"], capsys)
    assert code == 0, err
    assert set(meta_of("b.csv")["fmus"]) == {"MasterSide.fmu", "SlaveSide.fmu", "Channel.fmu"}


def test_fmu_dir_with_another_fmu_under_a_name_is_refused(fmus, capsys, tmp_path):
    """SlaveSide.fmu copied in as MasterSide.fmu was listed by `teleop params master` as the
    master's parameters; each FMU of --fmu-dir must be the one its name says."""
    import shutil
    folder = tmp_path / "mixed"
    folder.mkdir()
    for name in ("SlaveSide", "Channel"):
        shutil.copy(fmus[name], folder / f"{name}.fmu")
    shutil.copy(fmus["SlaveSide"], folder / "MasterSide.fmu")
    for argv in (["params", "master"], ["run", "bolt", "--stop-time", "0.1"]):
        code, _, err = run([*argv, "--fmu-dir", str(folder)], capsys)
        assert code == 2 and err.count("\n") == 1 and "MasterSide.fmu is the FMU of 'SlaveSide', not of 'MasterSide'" in err
    (folder / "MasterSide.fmu").write_text("no zip")
    code, _, err = run(["params", "master", "--fmu-dir", str(folder)], capsys)
    assert code == 2 and "MasterSide.fmu is not an FMU that can be read" in err


def test_compare_says_which_test_failed_and_takes_per_column_tolerances(capsys):
    assert main(["run", "obstacle", "--engine", "python", "--stop-time", "2", "--output-interval", "0.002",
                 "--out", "j.csv"]) == 0
    assert main(["run", "obstacle", "--engine", "python", "--stop-time", "2", "--output-interval", "0.002",
                 "--algorithm", "gauss-seidel", "--out", "g.csv"]) == 0
    capsys.readouterr()
    code, out, _ = run(["compare", "g.csv", "j.csv"], capsys)
    env = [line for line in out.splitlines() if line.startswith("slave.env_fx")][0]
    # fmpy's band alone passes Gauss-Seidel against Jacobi although the impact differs by tens of N
    assert "pass" in env and float(env.split()[1]) > 5.0
    code, out, _ = run(["compare", "g.csv", "j.csv", "--tolerance", "slave.env_fx=0.5"], capsys)
    env = [line for line in out.splitlines() if line.startswith("slave.env_fx")][0]
    assert code == 1 and "FAIL (tolerance)" in env
    assert all("pass" in line for line in out.splitlines() if line.startswith("master.ee_x"))


def test_network_options_run_what_the_library_runs(capsys, tmp_path):
    """The command line's network options are the library's NetworkConfig, field by field."""
    import sysdesc
    from channel import NetworkConfig
    code, _, err = run(["run", "free_space", "--engine", "python", "--stop-time", "1", "--jitter", "0.03",
                        "--jitter-model", "ar1", "--correlation-time", "0.05", "--in-order",
                        "--gilbert-elliott", "0.025", "0.225", "0", "1", "--seed", "7",
                        "--wave-sampling", "average", "--drift-compensation", "--out", "n.csv"], capsys)
    assert code == 0, err
    ref = sysdesc.run_python("free_space", stop_time=1.0, wave_sampling="average", drift_compensation=True,
                             network=NetworkConfig(jitter="ar1", jitter_std=0.03, correlation_time=0.05, in_order=True,
                                                   loss="gilbert_elliott", p_good_bad=0.025, p_bad_good=0.225,
                                                   loss_good=0.0, loss_bad=1.0, seed=7))
    data = np.genfromtxt("n.csv", delimiter=",", names=True, deletechars="")
    assert list(data.dtype.names) == list(ref.names)
    np.testing.assert_array_equal(data["slave.ee_x"], ref["slave.ee_x"])
    np.testing.assert_array_equal(data["channel.lost_to_slave"], ref["channel.lost_to_slave"])
    assert data["channel.lost_to_slave"][-1] > 0 and meta_of("n.csv")["channel"]["kind"] == "network"


@pytest.mark.parametrize("argv,words", [
    (["--loss", "1.5"], "loss_probability = 1.5 is outside its range [0, 1]"),
    (["--loss", "-0.1"], "outside its range"),
    (["--send-period", "0"], "send_period = 0"),
    (["--send-period", "1.5"], "not a whole number"),
    (["--trace", "unsorted.csv"], "unsorted.csv:3"),
    (["--trace", "negative.csv"], "negative.csv:1: send time -0.001 must be finite and ≥ 0"),
    (["--loss", "0.1", "--gilbert-elliott", "0.1", "0.2", "0", "1"], "give one"),
    # a line longer than any row (a line of 10⁸ commas took 9 times its size), and bytes
    # that are no UTF-8: exit 1 before
    (["--trace", "long.csv"], "long.csv: not a CSV table (line 1 has more than 4096 characters"),
    (["--delay-profile", "commas.csv"], "commas.csv: not a CSV table (line 2 has more than 4096 characters"),
    # an empty name is no file: one ran with no trace, the other failed with a KeyError (exit 1)
    (["--trace", ""], "--trace '' names no file"),
    (["--delay-profile", " "], "--delay-profile ' ' names no file"),
    (["--trace", "trace.csv", "--set", "channel.delay=0.3"], "delay = 0.3 would go unused"),
    (["--trace", "big.csv", "--set", "channel.delay_back=0.1"], "characters) gives every packet's delay"),
    (["--jitter", "1e308", "--jitter-model", "ar1"], "jitter_std = 1e+308 is outside its range [0, 1e+300]"),
    (["--send-period", "1e400"], "argument --send-period: '1e400' is out of range"),   # 401 digits, not read into one
    (["--trace", "binary.csv"], "binary.csv: not a text file in UTF-8 (byte 0xa5 at 0)"),
    (["--delay-profile", "binary.csv"], "binary.csv: not a text file in UTF-8 (byte 0xa5 at 0)"),
])
def test_bad_network_options(argv, words, capsys, tmp_path):
    (tmp_path / "unsorted.csv").write_text("0,0.1\n0.002,0.1\n0.001,0.1\n")
    (tmp_path / "negative.csv").write_text("-0.001,0.1\n0.002,0.1\n")
    (tmp_path / "long.csv").write_text("0," + "1" * 200_000 + "\n")
    (tmp_path / "commas.csv").write_text("0,0.1\n" + "," * 10_000 + "\n")
    (tmp_path / "trace.csv").write_text("0,0.1\n")
    (tmp_path / "big.csv").write_text("".join(f"{i / 1000},0.1\n" for i in range(10_000)))
    (tmp_path / "binary.csv").write_bytes(bytes([0xa5, 0x10, 0x00]) * 10)
    code, _, err = run(["run", "free_space", "--engine", "python", "--stop-time", "0.1", *argv], capsys)
    assert code == 2 and err.count("\n") == 1 and words in err, err
    assert len(err) < 400, err          # a value shown is cut short: the trace was the whole line
    assert not (tmp_path / "free_space.csv").exists()


def test_a_lossless_network_still_takes_a_seed_for_its_jitter(capsys):
    """--loss 0 is a loss model (Bernoulli with p = 0): --seed with it was refused as needing
    --loss, which it had."""
    code, _, err = run(["run", "free_space", "--engine", "python", "--stop-time", "0.05", "--loss", "0",
                        "--seed", "3", "--out", "z.csv"], capsys)
    assert code == 0, err
    assert meta_of("z.csv")["parameters"]["channel"]["seed"] == 3


def test_a_trace_run_records_the_trace_not_the_delay_it_replaces(capsys, tmp_path):
    """The sidecar said trace null and the default delay of 0.2 s, which no packet had."""
    from sysdesc.tools.plot import _delay_label
    (tmp_path / "t.csv").write_text("0.0,0.1\n0.05,\n0.1,0.12\n0.2,0.15\n")
    for engine in ("python", "fmu"):
        code, _, err = run(["run", "obstacle", "--engine", engine, "--stop-time", "0.3", "--trace", str(tmp_path / "t.csv"),
                            "--send-period", "5", "--out", f"{engine}.csv"], capsys)
        assert code == 0, err
        channel = meta_of(f"{engine}.csv")["channel"]
        assert channel["trace"] == {"rows": 4, "lost": 1, "send_times": [0.0, 0.2]} and "delay" not in channel
        assert _delay_label(meta_of(f"{engine}.csv")) == " — network: delays of a trace, a packet every 5 steps"
    assert main(["plot", "fmu.csv", "--out", "t.png"]) == 0


def test_set_means_the_same_on_both_engines(capsys):
    """--set reaches the physics on both engines: the two results are identical, and differ
    from the run without it."""
    args = ["--set", "master.kc_t=800", "--set", "slave.wall_k=2e4", "--stop-time", "1.5"]
    assert main(["run", "obstacle", "--engine", "python", *args, "--out", "p.csv"]) == 0
    assert main(["run", "obstacle", "--engine", "fmu", *args, "--out", "f.csv"]) == 0
    assert main(["run", "obstacle", "--engine", "python", "--stop-time", "1.5", "--out", "d.csv"]) == 0
    p, f, d = (open(n).read() for n in ("p.csv", "f.csv", "d.csv"))
    assert p == f and p != d
    assert meta_of("p.csv")["parameters"] == meta_of("f.csv")["parameters"]
    assert meta_of("p.csv")["parameters"]["master"]["kc_t"] == 800.0


def test_network_options_mean_the_same_on_both_engines(capsys):
    args = ["run", "obstacle", "--stop-time", "1", "--jitter", "0.03", "--jitter-model", "ar1", "--in-order",
            "--gilbert-elliott", "0.025", "0.225", "0", "1", "--drift-compensation", "--playout", "0.3"]
    assert main(args + ["--engine", "python", "--out", "p.csv"]) == 0
    assert main(args + ["--engine", "fmu", "--out", "f.csv"]) == 0
    assert open("p.csv").read() == open("f.csv").read()
    assert meta_of("f.csv")["parameters"]["channel"]["receiver"] == 1        # playout
    # an archive carries its remedies: written by `teleop ssp`, refused as options of `teleop run`
    assert main(["ssp", "obstacle", "--loss", "0.1", "--out", "o.ssp"]) == 0
    capsys.readouterr()
    code, _, err = run(["run", "o.ssp", "--loss", "0.2", "--out", "s.csv"], capsys)
    assert code == 2 and "an archive carries" in err


@pytest.mark.parametrize("engine", ["python", "fmu", "batch"])
def test_the_lines_jitter_on_the_packet_network_is_refused_not_ignored(engine, fmus):
    """channel.jitter is the delay lines' jitter; with network 1 nothing draws from it, so a
    run with it would record a jitter it never had: each engine refuses it, naming it."""
    import sysdesc
    values = {"channel.network": 1, "channel.jitter": 0.05}
    with pytest.raises((sysdesc.TeleopError, ValueError), match="Channel.jitter = 0.05 is the delay lines' jitter"):
        if engine == "python":
            sysdesc.run_python("free_space", stop_time=0.05, start_values=values)
        elif engine == "batch":
            sysdesc.run_batch("free_space", [values], stop_time=0.05)
        else:
            sysdesc.simulate(sysdesc.teleop_system("free_space", fmus, start_values=values), stop_time=0.05)


@pytest.mark.parametrize("model,drawn,unused", [("gaussian", "jitter_std", "jitter_mean"),
                                                 ("ar1", "jitter_std", "jitter_mean"),
                                                 ("exponential", "jitter_mean", "jitter_std")])
def test_jitter_on_the_network_is_the_models_own_parameter(model, drawn, unused, capsys):
    """--jitter with a network option sets the one parameter the jitter model draws from,
    not the lines' jitter, nor the other model's parameter (left at its default)."""
    from fmus.parameters import PARAMETERS
    default = {row.name: row.default for row in PARAMETERS["Channel"]}
    code, _, err = run(["run", "free_space", "--engine", "python", "--stop-time", "0.05", "--loss", "0.1",
                        "--jitter", "0.02", "--jitter-model", model, "--out", "j.csv"], capsys)
    assert code == 0, err
    p = meta_of("j.csv")["parameters"]["channel"]
    assert p["jitter"] == 0.0 and p[drawn] == 0.02 and p[unused] == default[unused]


@pytest.mark.parametrize("option, name, out", [("--delay-profile", "p.csv", "p.csv"), ("--trace", "t.csv", "t.csv"),
                                               ("--trace", "r.json", "r.csv")])     # the result's sidecar
def test_the_output_never_replaces_an_input(option, name, out, capsys, tmp_path):
    (tmp_path / name).write_text("0,0.1\n1,0.1\n")
    code, _, err = run(["run", "free_space", "--engine", "python", "--stop-time", "0.05", option, name,
                        "--out", out], capsys)
    assert code == 2 and err.count("\n") == 1 and f"would write over {option} {name}" in err
    assert (tmp_path / name).read_text() == "0,0.1\n1,0.1\n"


@pytest.mark.parametrize("option", ["--delay-profile", "--trace"])
def test_an_archive_never_replaces_what_it_reads(option, capsys, tmp_path):
    """teleop ssp wrote its archive over the profile or trace it was given (exit 0)."""
    (tmp_path / "in.ssp").write_text("0,0.1\n1,0.1\n")
    code, _, err = run(["ssp", "free_space", option, "in.ssp", "--out", "in.ssp"], capsys)
    assert code == 2 and err.count("\n") == 1 and f"would write over {option} in.ssp" in err
    assert (tmp_path / "in.ssp").read_text() == "0,0.1\n1,0.1\n"


def test_an_archive_written_through_a_link_to_its_own_fmu_is_refused(fmus, tmp_path):
    """A link to the cache's MasterSide.fmu as --out made the cached FMU the archive."""
    import hashlib

    import sysdesc
    link = tmp_path / "m.ssp"
    link.symlink_to(fmus["MasterSide"])
    before = hashlib.sha256(Path(fmus["MasterSide"]).read_bytes()).hexdigest()
    with pytest.raises(sysdesc.InputError, match="the FMU of a component it packs"):
        sysdesc.write_ssp(sysdesc.teleop_system("free_space", fmus), link)
    assert hashlib.sha256(Path(fmus["MasterSide"]).read_bytes()).hexdigest() == before


def test_an_empty_out_is_refused_not_taken_for_the_default(capsys, tmp_path):
    code, _, err = run(["run", "free_space", "--engine", "python", "--stop-time", "0.05", "--out", ""], capsys)
    assert code == 2 and "--out '' names no file" in err and not (tmp_path / "free_space.csv").exists()



@pytest.mark.skipif(not __import__("pathlib").Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_build_into_a_folder_that_cannot_be_written_is_refused_with_one_line(capsys):
    """/proc takes no new folder: the build says so with exit 2, as run, ssp and plot do."""
    code, _, err = run(["build", "--out", "/proc/fmus"], capsys)
    assert code == 2 and err.count("\n") == 1 and "'/proc/fmus' cannot be written" in err


def test_the_top_level_compare_example_runs_as_written(capsys):
    """`teleop --help` shows it: the default 1 ms run against the 0.25 ms reference, the wall
    force within 1 N (it is 0.86 N off at the contact's first peak), every other column in
    fmpy's band."""
    from pathlib import Path
    from sysdesc.commands import EXAMPLES
    line = next(x for x in EXAMPLES.splitlines() if "teleop compare" in x).split()
    reference = Path(__file__).parent / "references" / "obstacle.csv"
    assert run(["run", "obstacle", "--out", "obstacle.csv"], capsys)[0] == 0
    code, out, err = run([str(reference) if a == "tests/references/obstacle.csv" else a for a in line[1:]], capsys)
    assert code == 0 and "slave.env_fx" in out, out + err


def test_numbers_as_help_prints_them_and_the_seed_of_a_loss(capsys):
    """--max-steps takes the "1e+08" its --help prints; --seed seeds a lossy network's draws
    too (two seeds, two patterns of loss), where it used to be refused without --jitter."""
    code, _, err = run(["run", "free_space", "--engine", "python", "--max-steps", "1e+08", "--stop-time", "0.01",
                        "--out", "m.csv"], capsys)
    assert code == 0, err
    lost = {}
    for seed in (3, 4):
        code, _, err = run(["run", "free_space", "--engine", "python", "--loss", "0.3", "--seed", str(seed),
                            "--stop-time", "0.2", "--out", f"s{seed}.csv"], capsys)
        assert code == 0, err
        assert meta_of(f"s{seed}.csv")["parameters"]["channel"]["seed"] == seed
        data = np.genfromtxt(f"s{seed}.csv", delimiter=",", names=True, deletechars="")
        lost[seed] = data["channel.lost_to_slave"]
    assert lost[3][-1] > 0 and not np.array_equal(lost[3], lost[4])


@pytest.mark.parametrize("engine", ["python", "fmu"])
def test_a_delay_each_way(engine, capsys):
    """--delay-back sets T₂ apart from T₁: the delay columns, the sidecar and the engines agree."""
    code, _, err = run(["run", "obstacle", "--engine", engine, "--delay", "0.05", "--delay-back", "0.12",
                        "--stop-time", "0.4", "--out", f"{engine}.csv"], capsys)
    assert code == 0, err
    m = meta_of(f"{engine}.csv")
    assert m["parameters"]["channel"]["delay_back"] == 0.12 and m["channel"]["delay_back_steps"] == 120
    assert (m["end_to_end_delay"]["to_slave_steps"], m["end_to_end_delay"]["to_master_steps"]) == (50, 120)
    data = np.genfromtxt(f"{engine}.csv", delimiter=",", names=True, deletechars="")
    assert data["channel.delay_to_master"].max() == pytest.approx(0.12)
    assert data["channel.delay_to_slave"].max() == pytest.approx(0.05)


def test_an_archives_channel_takes_the_other_choice_from_the_options(capsys, tmp_path):
    """On an archive, --delay replaces the profile it holds and --delay-profile its delay back,
    as the two replace each other on a scenario: each run is the scenario's with the option."""
    (tmp_path / "p.csv").write_text("0,0.1\n1,0.2\n")
    for written, option, plain in ((["--delay-profile", "p.csv"], ["--delay", "0.05"], ["--delay", "0.05"]),
                                   (["--delay", "0.05", "--delay-back", "0.15"], ["--delay-profile", "p.csv"],
                                    ["--delay-profile", "p.csv"])):
        assert run(["ssp", "free_space", *written, "--out", "a.ssp"], capsys)[0] == 0
        assert run(["run", "a.ssp", *option, "--stop-time", "0.3", "--out", "a.csv"], capsys)[0] == 0
        assert run(["run", "free_space", "--engine", "python", *plain, "--stop-time", "0.3", "--out", "b.csv"],
                   capsys)[0] == 0
        assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_an_archive_of_a_channel_without_delay_back_takes_a_profile(capsys, tmp_path):
    """An archive of a Channel FMU that has no delay_back (one written before T₂ was its
    parameter) runs with --delay-profile as the scenario does: nothing asks it to reset a
    delay back it neither has nor binds."""
    (tmp_path / "p.csv").write_text("0,0.1\n1,0.2\n")
    assert run(["ssp", "free_space", "--delay", "0.05", "--out", "a.ssp"], capsys)[0] == 0
    without_delay_back(tmp_path / "a.ssp", tmp_path / "old.ssp")
    code, _, err = run(["run", "old.ssp", "--delay-profile", "p.csv", "--stop-time", "0.3", "--out", "a.csv"], capsys)
    assert code == 0, err
    assert run(["run", "free_space", "--delay-profile", "p.csv", "--stop-time", "0.3", "--out", "b.csv"],
               capsys)[0] == 0
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def without_delay_back(archive, out):
    """A copy of ``archive`` whose Channel FMU declares no ``delay_back``: the variable is
    renamed in its modelDescription.xml (which keeps every index the file refers to)."""
    import zipfile
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "resources/Channel.fmu":
                data = _renamed(data, b'name="delay_back"', b'name="former_delay_back"')
            dst.writestr(item, data)
    assert b"delay_back" not in zipfile.ZipFile(out).read("resources/parameters.ssv")


def _renamed(fmu: bytes, old: bytes, new: bytes) -> bytes:
    import io
    import zipfile
    buffer = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(fmu)) as src, zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                assert data.count(old) == 1
                data = data.replace(old, new)
            dst.writestr(item, data)
    return buffer.getvalue()


def test_fmus_of_a_channel_without_delay_back_run_the_packet_network(fmus, capsys, tmp_path):
    """--fmu-dir with a Channel FMU that has no delay_back runs a network with no T₂ given:
    the unset delay back is not written to it, as it is not on the delay lines."""
    import shutil
    folder = tmp_path / "old"
    folder.mkdir()
    for name in ("MasterSide", "SlaveSide"):
        shutil.copy(fmus[name], folder / f"{name}.fmu")
    (folder / "Channel.fmu").write_bytes(_renamed(fmus["Channel"].read_bytes(), b'name="delay_back"',
                                                  b'name="former_delay_back"'))
    code, _, err = run(["run", "free_space", "--fmu-dir", str(folder), "--loss", "0.1", "--stop-time", "0.3",
                        "--out", "a.csv"], capsys)
    assert code == 0, err
    assert run(["run", "free_space", "--loss", "0.1", "--stop-time", "0.3", "--out", "b.csv"], capsys)[0] == 0
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_a_delay_back_on_an_archive_of_a_profile_is_refused_in_the_options_words(capsys, tmp_path):
    (tmp_path / "p.csv").write_text("0,0.1\n1,0.2\n")
    assert run(["ssp", "free_space", "--delay-profile", "p.csv", "--out", "a.ssp"], capsys)[0] == 0
    code, _, err = run(["run", "a.ssp", "--delay-back", "0.1", "--stop-time", "0.1", "--out", "a.csv"], capsys)
    assert code == 2 and err.count("\n") == 1 and "give --delay too" in err
    assert not (tmp_path / "a.csv").exists() and not (tmp_path / "a.json").exists()
    # with --delay, which replaces the profile, it is a delay each way
    assert run(["run", "a.ssp", "--delay", "0.05", "--delay-back", "0.1", "--stop-time", "0.2", "--out", "a.csv"],
               capsys)[0] == 0
    e2e = meta_of("a.csv")["end_to_end_delay"]
    assert (e2e["to_slave_steps"], e2e["to_master_steps"]) == (50, 100)


def test_teleop_ssp_warns_that_fmpy_and_omsimulator_read_no_string_parameter(tmp_path, capsys):
    """OMSimulator ran an archive of a delay profile on the constant delay, exit 0 (fmpy too,
    documented): the archive is written, and the one warning names the parameter."""
    (tmp_path / "p.csv").write_text("0,0.05\n1,0.3\n")
    code, out, err = run(["ssp", "obstacle", "--delay-profile", "p.csv", "--out", "e.ssp"], capsys)
    assert code == 0 and "wrote e.ssp" in out and (tmp_path / "e.ssp").is_file()
    assert err.count("\n") == 1 and "warning: channel.delay_profile is a String parameter" in err, err
    code, _, err = run(["ssp", "obstacle", "--out", "plain.ssp"], capsys)
    assert code == 0 and err == ""


def test_the_delay_figures_leave_out_the_steps_that_got_zero_on_every_engine(fmus, tmp_path):
    """Under missing = zero a step without a fresh sample delivers zero, and the delay column
    holds the last sample's age there, longer than any delay the link has: the sidecar's
    figures are of the waves delivered, a constant 0.05 s, whether the rows were streamed in
    blocks (5001 rows: two of them), kept in memory, or run by the FMUs or the batch."""
    import sysdesc
    from sysdesc.run.batch import run_batch
    values = {"channel.network": 1, "channel.delay": 0.05, "channel.loss_model": 1,
              "channel.loss_probability": 0.2, "channel.missing": 1}
    streamed = sysdesc.run_python("obstacle", stop_time=5.0, start_values=values, out=tmp_path / "s.csv")
    fmu = sysdesc.simulate(sysdesc.teleop_system("obstacle", fmus), stop_time=5.0, start_values=values)
    batch = run_batch("obstacle", [values], stop_time=5.0)[0]
    data = np.genfromtxt(tmp_path / "s.csv", delimiter=",", names=True, deletechars="")
    for way in ("slave", "master"):
        assert data[f"channel.delay_to_{way}"].max() > 0.05 + 1e-9       # the ages
        for result in (streamed, fmu, batch):
            stats = result.meta["end_to_end_delay"][f"to_{way}_seconds"]
            assert stats["min"] == pytest.approx(0.05) and stats["max"] == pytest.approx(0.05), (way, stats)


def test_an_archive_starting_before_zero_takes_a_stop_time_before_zero(fmus, tmp_path, capsys):
    """An archive may start at −5 s; `--stop-time -1` on it was refused as "must be
    non-negative", though [−5, −1] s is 4 s of run: 4000 steps of 1 ms, 4001 rows. A stop
    before its start is refused, naming both."""
    import sysdesc
    system = sysdesc.teleop_system("free_space", fmus)
    system.start_time = -5.0
    archive = sysdesc.write_ssp(system, tmp_path / "early.ssp")
    out = tmp_path / "r.csv"
    assert main(["run", str(archive), "--stop-time", "-1", "--out", str(out)]) == 0
    times = sysdesc.read_result(out)["time"]
    assert (len(times), times[0], times[-1]) == (4001, -5.0, pytest.approx(-1.0, abs=1e-12))
    capsys.readouterr()
    assert main(["run", str(archive), "--stop-time", "-6", "--out", str(tmp_path / "s.csv")]) == 2
    assert capsys.readouterr().err == f"teleop: error: --stop-time -6 is before {archive}'s start time, -5 s\n"
    assert not (tmp_path / "s.csv").exists()
