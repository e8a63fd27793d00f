"""``teleop run`` on the FMUs and on .ssp files, ``teleop ssp``, ``compare``, ``plot``, and
every kind of bad input the co-simulation can meet."""

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from sysdesc.cli import main

REFERENCES = Path(__file__).parent / "references"


@pytest.fixture(autouse=True)
def fmu_cache(fmus, monkeypatch):
    """The engine's FMU cache is the session's build: nothing is rebuilt."""
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(fmus["MasterSide"].parent))


@pytest.fixture(scope="module")
def obstacle_ssp(tmp_path_factory, fmus):
    path = tmp_path_factory.mktemp("cli") / "obstacle.ssp"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TELEOP_FMU_CACHE", str(fmus["MasterSide"].parent))
        assert main(["ssp", "obstacle", "--out", str(path)]) == 0
    return path


def run(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("name", ["free_space", "obstacle", "bolt", "handle"])
def test_fmu_run_passes_the_reference(tmp_path, capsys, name):
    """The default engine, the FMUs at h = 1 ms, against the in-process engine at 0.25 ms."""
    out = tmp_path / f"{name}.csv"
    code, stdout, err = run(["run", name, "--out", str(out)], capsys)
    assert code == 0, err
    assert stdout.count("\n") == 1 and "real time" in stdout and "engine fmu" in stdout
    assert err == ""                                   # no progress bar off a terminal
    code, table, _ = run(["compare", str(out), str(REFERENCES / f"{name}.csv")], capsys)
    assert code == 0, table
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["engine"] == "fmu" and meta["scenario"] == name
    assert meta["channel"]["delay_steps"] == 200 and meta["versions"]["fmpy"]
    assert meta["parameters"]["channel"]["delay"] == 0.2
    e2e = meta["end_to_end_delay"]
    assert (e2e["to_slave_steps"], e2e["to_master_steps"]) == (200, 200)


def test_gauss_seidel_metadata_tells_the_shorter_path(tmp_path):
    out = tmp_path / "gs.csv"
    assert main(["run", "free_space", "--algorithm", "gauss-seidel", "--stop-time", "0.3", "--out", str(out)]) == 0
    e2e = json.loads(out.with_suffix(".json").read_text())["end_to_end_delay"]
    assert (e2e["channel_steps"], e2e["to_slave_steps"], e2e["to_master_steps"]) == (200, 198, 200)
    x = read_csv(out)["slave.ee_x"]
    # a wave sent at t_1 held from t_{1+198}: the slave moves first in the step from t_199
    assert np.all(x[:200] == x[0]) and x[200] != x[0]


def test_compare_fails_a_different_delay(tmp_path, capsys):
    out = tmp_path / "late.csv"
    assert main(["run", "free_space", "--delay", "0.35", "--out", str(out)]) == 0
    ref = str(REFERENCES / "free_space.csv")
    code, table, _ = run(["compare", str(out), ref], capsys)
    assert code == 1 and "FAIL" in table              # the energy in transit leaves the band
    # fmpy's band is 10 % of a signal's range wide: x late by 0.15 s stays in it, but not
    # within a tolerance of 1 cm
    code, table, _ = run(["compare", str(out), ref, "--columns", "slave.ee_x"], capsys)
    assert code == 0
    code, table, _ = run(["compare", str(out), ref, "--columns", "slave.ee_x", "--tolerance", "0.01"], capsys)
    assert code == 1 and "0 of 1 columns pass" in table


def test_ssp_file_runs_and_matches_the_scenario(obstacle_ssp, tmp_path, capsys):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["run", str(obstacle_ssp), "--out", str(a), "--stop-time", "1"]) == 0
    assert main(["run", "obstacle", "--engine", "python", "--out", str(b), "--stop-time", "1"]) == 0
    ra, rb = read_csv(a), read_csv(b)
    for name in rb.dtype.names:
        np.testing.assert_allclose(ra[name], rb[name], rtol=0, atol=1e-9, err_msg=name)
    assert json.loads(a.with_suffix(".json").read_text())["source"] == str(obstacle_ssp)


WALL_K_SSD = '<ssv:Parameter name="wall_k">\n                    <ssv:Real value="10000.0"/>'
WALL_K_SSV = '<ssv:Parameter name="slave.wall_k">\n      <ssv:Real value="10000.0"/>'


def _stiffer(text, anchor):
    assert text.count(anchor) == 1
    return text.replace(anchor, anchor.replace("10000.0", "20000.0"))


def _unbound(text, anchor):
    start = text.index(anchor)
    end = text.index("</ssv:Parameter>", start) + len("</ssv:Parameter>")
    return text[:start] + text[end:]


@pytest.mark.parametrize("edit, edit_ssv, words", [
    (None, lambda s: _stiffer(s, WALL_K_SSV), "sets slave.wall_k to 20000.0 and SystemStructure.ssd binds 10000.0"),
    (lambda s: _stiffer(s, WALL_K_SSD), None, "sets slave.wall_k to 10000.0 and SystemStructure.ssd binds 20000.0"),
    (None, lambda s: _unbound(s, WALL_K_SSV), "sets slave.wall_k to nothing and SystemStructure.ssd binds 10000.0"),
    (lambda s: _unbound(s, WALL_K_SSD), None, "sets slave.wall_k to 10000.0 and SystemStructure.ssd binds nothing"),
], ids=["ssv edited", "ssd edited", "dropped from the ssv", "dropped from the ssd"])
def test_archive_edited_in_one_place_is_refused(obstacle_ssp, tmp_path, capsys, edit, edit_ssv, words):
    """fmpy runs the .ssv, this project and libcosim the ssd's bindings: an archive whose two
    disagree would give each tool another wall, so it is refused before anything runs."""
    p = rewrite(obstacle_ssp, tmp_path / "edited.ssp", edit=edit, edit_ssv=edit_ssv)
    code, _, err = run(["run", str(p), "--stop-time", "0.1", "--out", str(tmp_path / "r.csv")], capsys)
    assert code == 2 and err.count("\n") == 1 and words in err and "Traceback" not in err
    assert sorted(f.name for f in tmp_path.iterdir()) == ["edited.ssp"]


def test_archive_edited_alike_runs_the_edit(obstacle_ssp, tmp_path, capsys):
    """The same wall stiffness edited in both places is the run of --set slave.wall_k."""
    p = rewrite(obstacle_ssp, tmp_path / "edited.ssp", edit=lambda s: _stiffer(s, WALL_K_SSD),
                edit_ssv=lambda s: _stiffer(s, WALL_K_SSV))
    a, b, c = tmp_path / "a.csv", tmp_path / "b.csv", tmp_path / "c.csv"
    assert main(["run", str(p), "--stop-time", "3", "--out", str(a)]) == 0
    assert main(["run", "obstacle", "--engine", "python", "--set", "slave.wall_k=2e4", "--stop-time", "3",
                 "--out", str(b)]) == 0
    assert main(["run", "obstacle", "--engine", "python", "--stop-time", "3", "--out", str(c)]) == 0
    ra, rb, rc = read_csv(a), read_csv(b), read_csv(c)
    for name in rb.dtype.names:
        np.testing.assert_allclose(ra[name], rb[name], rtol=0, atol=1e-9, err_msg=name)
    # and the edit took: the stiffer wall lets the slave less far in
    assert rb["slave.ee_x"].max() < rc["slave.ee_x"].max()


STEP_COPIES = {"teleop": 'step="0.001"', "osp": 'baseStepSize="0.001"', "oms": 'stepSize="0.001"'}


@pytest.mark.parametrize("edited", list(STEP_COPIES))
def test_an_archive_whose_copies_of_the_step_differ_is_refused(obstacle_ssp, tmp_path, capsys, edited):
    """This project reads its own step annotation, libcosim the OSP one, OMSimulator its own:
    one edited alone would give each tool another step, so the archive is refused."""
    old = STEP_COPIES[edited]
    p = rewrite(obstacle_ssp, tmp_path / "s.ssp", edit=lambda s: s.replace(old, old.replace("0.001", "0.002"), 1))
    code, _, err = run(["run", str(p), "--stop-time", "0.1", "--out", str(tmp_path / "r.csv")], capsys)
    assert code == 2 and "the base step is written 3 times and they differ" in err and "0.002 s" in err
    assert not (tmp_path / "r.csv").exists()


def test_an_archive_with_every_copy_of_the_step_edited_runs_at_it(obstacle_ssp, tmp_path, capsys):
    def edit(text):
        for old in STEP_COPIES.values():
            text = text.replace(old, old.replace("0.001", "0.002"), 1)
        return text
    p = rewrite(obstacle_ssp, tmp_path / "s.ssp", edit=edit)
    assert main(["run", str(p), "--stop-time", "0.1", "--out", str(tmp_path / "r.csv")]) == 0
    assert json.loads((tmp_path / "r.json").read_text())["step"] == 0.002
    assert len(read_csv(tmp_path / "r.csv")) == 51                        # 0.1 s in steps of 2 ms, and t = 0


def test_set_delay_and_profile_and_jitter(tmp_path, capsys):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["run", "bolt", "--set", "channel.delay=0.1", "--stop-time", "0.5", "--out", str(a)]) == 0
    assert main(["run", "bolt", "--delay", "0.1", "--stop-time", "0.5", "--out", str(b)]) == 0
    assert read_csv(a).tolist() == read_csv(b).tolist()
    assert read_csv(a)["channel.delay_to_slave"][-1] == pytest.approx(0.1)
    profile = tmp_path / "profile.csv"
    profile.write_text("time,delay\n0,0.05\n0.3,0.2\n")
    c = tmp_path / "c.csv"
    assert main(["run", "obstacle", "--delay-profile", str(profile), "--jitter", "0.01", "--seed", "5",
                 "--stop-time", "0.6", "--out", str(c), "--output-interval", "0.01"]) == 0
    r = read_csv(c)
    assert len(r) == 61 and len(set(r["channel.delay_to_slave"])) > 5
    meta = json.loads(c.with_suffix(".json").read_text())
    assert meta["channel"]["jitter"] == 0.01 and meta["channel"]["profile"] == [[0.0, 0.05], [0.3, 0.2]]
    assert meta["parameters"]["channel"]["seed"] == 5


def test_plot_writes_a_picture(tmp_path, capsys):
    out = tmp_path / "h.csv"
    assert main(["run", "handle", "--engine", "python", "--stop-time", "1", "--out", str(out)]) == 0
    assert main(["plot", str(out)]) == 0
    png = out.with_suffix(".png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000


# -- bad input ------------------------------------------------------------------------------------

def rewrite(src, dst, edit=None, drop=(), add=(), edit_ssv=None):
    """Copy an archive, editing its ssd text (and its .ssv's) and dropping or adding entries."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if item.filename in drop:
                continue
            data = zin.read(item.filename)
            if item.filename == "SystemStructure.ssd" and edit:
                data = edit(data.decode()).encode()
            if item.filename == "resources/parameters.ssv" and edit_ssv:
                data = edit_ssv(data.decode()).encode()
            zout.writestr(item, data)
        for name, data in add:
            zout.writestr(name, data)
    return dst


def broken(kind, src, tmp):
    p = tmp / f"{kind}.ssp"
    if kind == "not a zip":
        p.write_text("this is no archive")
    elif kind == "malformed":
        rewrite(src, p, edit=lambda s: s[: len(s) // 2])
    elif kind == "schema":
        rewrite(src, p, edit=lambda s: s.replace('kind="input"', 'kind="sideways"', 1))
    elif kind == "fmu missing":
        rewrite(src, p, drop=("resources/SlaveSide.fmu",))
    elif kind == "no connector":
        rewrite(src, p, edit=lambda s: s.replace('endConnector="s_in_master_x"', 'endConnector="s_in_master_q"', 1))
    elif kind == "no variable":
        rewrite(src, p, edit=lambda s: s.replace('name="s_in_x" kind="input"', 'name="s_in_q" kind="input"', 1)
                .replace('endElement="master" endConnector="s_in_x"', 'endElement="master" endConnector="s_in_q"', 1))
    elif kind == "type mismatch":
        rewrite(src, p, edit=lambda s: s.replace('<ssd:Connector name="s_in_x" kind="input">\n            <ssc:Real/>',
                                                 '<ssd:Connector name="s_in_x" kind="input">\n            <ssc:Integer/>', 1))
    elif kind == "reversed":
        rewrite(src, p, edit=lambda s: s.replace(
            'startElement="master" startConnector="s_out_x" endElement="channel" endConnector="s_in_master_x"',
            'startElement="channel" startConnector="s_in_master_x" endElement="master" endConnector="s_out_x"', 1))
    elif kind == "zip slip":
        rewrite(src, p, add=(("../../escaped.txt", b"gotcha"),))
    return p


ARCHIVE_ERRORS = [("not a zip", "not a zip archive"), ("malformed", "not well-formed XML"),
                  ("schema", "SSP 1.0 schema"), ("fmu missing", "is not in the archive"),
                  ("no connector", "declares no connector 's_in_master_q'"),
                  ("no variable", "component 'master': connector 's_in_q' names no variable of its FMU"),
                  ("type mismatch", "connector 's_in_x' is an Integer here and a Real in its FMU"),
                  ("reversed", "must run from an output to an input"),
                  ("zip slip", "outside the archive")]


@pytest.mark.parametrize("kind,words", ARCHIVE_ERRORS, ids=[k for k, _ in ARCHIVE_ERRORS])
def test_bad_archive(obstacle_ssp, tmp_path, monkeypatch, capsys, kind, words):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    path = broken(kind, obstacle_ssp, tmp_path)
    code, _, err = run(["run", str(path)], capsys)
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("teleop: error:") and words in err, err
    assert f"teleop: error: {path}" in err                        # the line names the archive
    assert "Traceback" not in err
    assert list(work.iterdir()) == []
    assert not (tmp_path / "escaped.txt").exists() and not (work.parent.parent.parent / "escaped.txt").exists()


BAD_RUNS = [
    (["run", "nowhere.ssp"], "no such file"),
    (["run", "free_space", "--set", "master.nothing=1"], "has no parameter 'nothing'"),
    (["run", "free_space", "--set", "arm.kc_t=1"], "no component 'arm'"),
    (["run", "free_space", "--set", "master.kc_t"], "COMPONENT.PARAMETER=VALUE"),
    (["run", "free_space", "--set", "master.kc_t=soft"], "is a finite Real"),
    (["run", "free_space", "--delay-profile", "missing.csv"], "no such file"),
    (["run", "free_space", "--jitter", "-1"], "--jitter"),
    (["run", "free_space", "--output-interval", "0"], "--output-interval"),
    (["ssp", "nothing", "--out", "x.ssp"], "unknown scenario"),
    (["ssp", "free_space", "--out", "no/such/dir/x.ssp"], "does not exist"),
    (["compare", "a.csv", "b.csv"], "no such file"),
]


@pytest.mark.parametrize("argv,words", BAD_RUNS, ids=[" ".join(a) for a, _ in BAD_RUNS])
def test_bad_run(tmp_path, monkeypatch, capsys, argv, words):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(argv, capsys)
    assert code == 2 and err.count("\n") == 1 and words in err, err
    assert list(tmp_path.iterdir()) == []


def test_bad_delay_profile_rows(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "p.csv").write_text("time,delay\n0,0.1\n0,0.2\n")
    code, _, err = run(["run", "free_space", "--delay-profile", "p.csv"], capsys)
    assert code == 2 and "increase" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.csv"]


def test_component_failing_in_a_step_says_which_and_when(tmp_path, monkeypatch, capsys):
    """A virtual mass of 1e-9 kg makes the master side's RK4 unstable within a few steps:
    the run stops with exit 1, names the component and the time, and writes nothing."""
    monkeypatch.chdir(tmp_path)
    code, _, err = run(["run", "obstacle", "--set", "master.ipc_mass=1e-9"], capsys)
    assert code == 1 and err.count("\n") == 1
    assert "component 'master' failed in doStep at t = " in err and "no longer finite" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("options", [["--step", "0.0015", "--output-interval", "0.002"], ["--set", "master.b=nan"],
                                     ["--stop-time", "1", "--max-steps", "10"]])
def test_an_error_of_the_options_on_an_archive_reads_as_on_a_scenario(obstacle_ssp, capsys, options):
    """On an archive every error read "o.ssp: …", also one of --output-interval, --set or
    --max-steps, which on a scenario give the same words with no file named: the archive
    took the blame for the options. They are checked before its run now, as on a scenario."""
    code, out, err = run(["run", str(obstacle_ssp), *options, "--out", "x.csv"], capsys)
    assert code == 2 and out == ""
    assert run(["run", "obstacle", *options, "--engine", "python", "--out", "x.csv"], capsys) == (2, "", err), err
    assert err.count("\n") == 1 and str(obstacle_ssp) not in err
