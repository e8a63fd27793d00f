"""What an .ssp archive may demand, read and written: the zip limits applied to the FMUs
inside it, the bounds on components, connections, connectors, parameter values and result
columns, result column names a result CSV can hold, errors that name the archive and its
entry, and a writer that writes nothing its own reader refuses.

The bounds are the README's numbers (Limits), written out here rather than imported."""

import io
import tempfile
import zipfile

import pytest

import sysdesc
from sysdesc import Component, Package, write_ssp
from sysdesc.description import ssp

from test_cli_fmu import obstacle_ssp, rewrite, run  # noqa: F401  (obstacle_ssp: a fixture)

MASTER_FMU = "resources/MasterSide.fmu"


@pytest.fixture(autouse=True)
def fmu_cache(fmus, monkeypatch):
    monkeypatch.setenv("TELEOP_FMU_CACHE", str(fmus["MasterSide"].parent))


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    """An empty folder that every temporary file and folder of the run goes into."""
    d = tmp_path / "tmp"
    d.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(d))
    return d


def refused(argv, capsys, scratch, out):
    """Run ``teleop``; the error line, after checking it is one line, exit 2, and that the
    run left nothing behind (no result, nothing unpacked)."""
    code, _, err = run(argv + ["--out", str(out)], capsys)
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert not out.exists() and not out.with_suffix(".json").exists()
    assert list(scratch.iterdir()) == [], list(scratch.iterdir())
    return err


def with_fmu_entry(src, dst, name, size, method, data=None):
    """A copy of ``src`` whose MasterSide.fmu holds an extra entry of ``size`` zero bytes
    (or ``data``), the FMU stored in the archive uncompressed (its bytes are what the
    archive's own limits see)."""
    with zipfile.ZipFile(src) as z:
        fmu = z.read(MASTER_FMU)
    buf = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(fmu)) as zin, zipfile.ZipFile(buf, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item.filename))
        zout.writestr(name, bytes(size) if data is None else data, method)
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename == MASTER_FMU:
                zout.writestr(MASTER_FMU, buf.getvalue(), zipfile.ZIP_STORED)
            else:
                zout.writestr(item, zin.read(item.filename))
    return dst


# -- the archive limits reach into the FMUs ----------------------------------------------------

def test_a_zip_bomb_inside_an_fmu_is_refused_before_anything_unpacks_it(obstacle_ssp, tmp_path, capsys, scratch):
    p = with_fmu_entry(obstacle_ssp, tmp_path / "bomb.ssp", "resources/zeros.bin", 4 << 20, zipfile.ZIP_DEFLATED)
    info = zipfile.ZipFile(p).getinfo(MASTER_FMU)
    assert info.compress_type == zipfile.ZIP_STORED and info.file_size < 2 << 20   # the archive sees no bomb
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: {MASTER_FMU}: entry 'resources/zeros.bin'" in err and "zip bomb" in err, err


def test_an_fmu_entry_too_large_is_refused(obstacle_ssp, tmp_path, capsys, scratch, monkeypatch):
    """A 3 MiB entry that deflates some 6 times (one bit a byte): the FMU holding it is
    under the lowered limit of 2 MiB, the entry over it, and no zip bomb."""
    import random
    data = bytes(random.Random(1).choices(b"\x00\x01", k=3 << 20))
    p = with_fmu_entry(obstacle_ssp, tmp_path / "big.ssp", "resources/big.bin", 0, zipfile.ZIP_DEFLATED, data)
    assert zipfile.ZipFile(p).getinfo(MASTER_FMU).file_size < 2 << 20
    monkeypatch.setattr(ssp, "MAX_ENTRY_BYTES", 2 << 20)
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: {MASTER_FMU}: entry 'resources/big.bin' would take 3 MiB" in err and "at most 2 MiB" in err, err


def test_the_fmus_unpacked_count_toward_the_total(obstacle_ssp, tmp_path, capsys, scratch, monkeypatch):
    """The archive's referenced entries (≈ 2.7 MB) fit in 4 MiB; with what the FMUs unpack
    into (≈ 2.7 MB more) they do not."""
    with zipfile.ZipFile(obstacle_ssp) as z:
        outer = sum(i.file_size for i in z.infolist())
        inner = sum(i.file_size for n in z.namelist() if n.endswith(".fmu")
                    for i in zipfile.ZipFile(io.BytesIO(z.read(n))).infolist())
    assert outer < 4 << 20 < outer + inner
    monkeypatch.setattr(ssp, "MAX_TOTAL_BYTES", 4 << 20)
    err = refused(["run", str(obstacle_ssp), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert str(obstacle_ssp) in err and "FMUs' own entries" in err and "at most 4 MiB" in err, err


def test_an_fmu_with_too_many_entries_is_refused(obstacle_ssp, tmp_path, capsys, scratch, monkeypatch):
    n = len(zipfile.ZipFile(io.BytesIO(zipfile.ZipFile(obstacle_ssp).read(MASTER_FMU))).infolist())
    assert len(zipfile.ZipFile(obstacle_ssp).infolist()) < 20 < n
    monkeypatch.setattr(ssp, "MAX_ENTRIES", 20)
    err = refused(["run", str(obstacle_ssp), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{obstacle_ssp}: {MASTER_FMU}: {n} entries (at most 20)" in err, err


def test_the_documented_limits_are_the_module_constants():
    assert (ssp.MAX_ENTRY_BYTES, ssp.MAX_TOTAL_BYTES, ssp.MAX_RATIO, ssp.MAX_ENTRIES) == (1 << 30, 2 << 30, 200, 10_000)
    assert (ssp.MAX_COMPONENTS, ssp.MAX_CONNECTIONS, ssp.MAX_CONNECTORS, ssp.MAX_PARAMETERS,
            ssp.MAX_COLUMNS) == (16, 1024, 1024, 4096, 1024)


# -- errors name the archive and its entry, never a temporary path ------------------------------

@pytest.mark.parametrize("kind", ["junk", "the ssd", "no modelDescription"])
def test_an_entry_that_is_no_fmu_is_named_in_the_archive(obstacle_ssp, tmp_path, capsys, scratch, kind):
    p = tmp_path / "x.ssp"
    if kind == "the ssd":
        rewrite(obstacle_ssp, p, edit=lambda s: s.replace(f'source="{MASTER_FMU}"', 'source="SystemStructure.ssd"'))
        entry, words = "SystemStructure.ssd", "not a zip archive"
    else:
        data = b"junk"
        if kind == "no modelDescription":
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w") as z:
                z.writestr("binaries/readme.txt", "no model here")
            data = buf.getvalue()
        with zipfile.ZipFile(obstacle_ssp) as zin, zipfile.ZipFile(p, "w") as zout:
            for item in zin.infolist():
                zout.writestr(item, data if item.filename == MASTER_FMU else zin.read(item.filename))
        entry, words = MASTER_FMU, "not a zip archive" if kind == "junk" else "it has no modelDescription.xml"
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: {entry} is not a readable FMU (component 'master': {words}" in err, err
    assert "teleop_ssp_" not in err and tempfile.gettempdir() not in err, err


# -- bounds on what a description holds --------------------------------------------------------

def extra_components(n):
    extra = "".join(f'<ssd:Component name="extra{i}" source="resources/Channel.fmu" '
                    'type="application/x-fmu-sharedlibrary"/>' for i in range(n))
    return lambda s: s.replace("</ssd:Elements>", extra + "</ssd:Elements>", 1)


def test_sixteen_components_run_and_seventeen_are_refused(obstacle_ssp, tmp_path, capsys, scratch):
    """Components beyond the teleoperator's three are unpacked, instantiated and stepped
    (a model in the loop): up to 16 run."""
    ok = rewrite(obstacle_ssp, tmp_path / "sixteen.ssp", edit=extra_components(13))
    code, _, err = run(["run", str(ok), "--stop-time", "0.01", "--out", str(tmp_path / "ok.csv")], capsys)
    assert code == 0, err
    assert sysdesc.read_result(tmp_path / "ok.csv").meta["step_multiples"].keys() >= {"extra0", "extra12"}
    bad = rewrite(obstacle_ssp, tmp_path / "seventeen.ssp", edit=extra_components(14))
    err = refused(["run", str(bad), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{bad}: SystemStructure.ssd: 17 components; a system may have at most 16" in err, err


def test_ten_thousand_components_are_refused_at_once(obstacle_ssp, tmp_path, capsys, scratch, monkeypatch):
    """Refused as the ssd is read, before any FMU is unpacked or loaded."""
    import sysdesc.description.ssp as ssp
    p = rewrite(obstacle_ssp, tmp_path / "many.ssp", edit=extra_components(10_000))
    real = ssp.zipfile.ZipFile.extract

    def extract(self, member, *args, **kwargs):
        name = getattr(member, "filename", member)
        assert not name.endswith(".fmu"), f"{name} was unpacked"
        return real(self, member, *args, **kwargs)
    monkeypatch.setattr(ssp.zipfile.ZipFile, "extract", extract)
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert "10003 components" in err, err


def many_connections(n):
    c = '<ssd:Connection startElement="master" startConnector="s_out_x" endElement="channel" endConnector="s_in_master_x"/>'
    return lambda s: s.replace("</ssd:Connections>", c * n + "</ssd:Connections>", 1)


def many_connectors(n):
    c = '<ssd:Connector name="c{}" kind="output"><ssc:Real/></ssd:Connector>'
    return lambda s: s.replace("</ssd:Connectors>", "".join(c.format(i) for i in range(n)) + "</ssd:Connectors>", 1)


def many_parameters(n):
    p = '<ssv:Parameter name="p{}"><ssv:Real value="1.0"/></ssv:Parameter>'
    return lambda s: s.replace("</ssv:Parameters>", "".join(p.format(i) for i in range(n)) + "</ssv:Parameters>", 1)


@pytest.mark.parametrize("edit,words", [
    (many_connections(1013), "1025 connections; a system may have at most 1024"),     # 12 + 1013
    (many_connectors(1024 - 47 + 1), "1025 connectors; a system may have at most 1024"),
    (many_parameters(4097), "parameter values; a system may have at most 4096"),
], ids=["connections", "connectors", "parameters"])
def test_more_than_the_bound_is_refused_before_anything_runs(obstacle_ssp, tmp_path, capsys, scratch, edit, words):
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=edit)
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: SystemStructure.ssd: " in err and words in err, err


def test_parameters_from_a_parameter_file_count_too(obstacle_ssp, tmp_path, capsys, scratch):
    values = "".join(f'<ssv:Parameter name="p{i}"><ssv:Real value="1.0"/></ssv:Parameter>' for i in range(4097))
    ssv = ('<?xml version="1.0" encoding="UTF-8"?><ssv:ParameterSet version="1.0" name="many" '
           f'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"><ssv:Parameters>{values}'
           '</ssv:Parameters></ssv:ParameterSet>')
    binding = '<ssd:ParameterBindings><ssd:ParameterBinding source="resources/many.ssv"/></ssd:ParameterBindings>'

    def edit(s):
        at = s.index('<ssd:Component name="channel"')
        at = s.index("</ssd:Connectors>", at) + len("</ssd:Connectors>")
        return s[:at] + binding + s[at:].replace("<ssd:ParameterBindings>", "<!--", 1).replace(
            "</ssd:ParameterBindings>", "-->", 1)
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=edit, add=(("resources/many.ssv", ssv.encode()),))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: SystemStructure.ssd: more than 4096 parameter values" in err, err


def test_more_result_columns_than_the_bound_are_refused(obstacle_ssp, tmp_path, capsys, scratch):
    items = " ".join(f"c{i}=master.ee_x" for i in range(1025))
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=lambda s: s.replace('results="', f'results="{items} ', 1))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert "the results annotation names 1048 columns; at most 1024 are recorded" in err, err


# -- result column names ------------------------------------------------------------------------

@pytest.mark.parametrize("name,shown", [("time", "'time'"), ("a&quot;b", "'a\"b'"), ("", "''"), ("a,b", "'a,b'"),
                                        ("master.ee_y", "'master.ee_y'")],
                         ids=["time", "quote", "empty", "comma", "twice"])
def test_result_columns_a_csv_cannot_hold_are_refused(obstacle_ssp, tmp_path, capsys, scratch, name, shown):
    # the first column renamed; "master.ee_y" is the second's name already
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=lambda s: s.replace('results="master.ee_x=', f'results="{name}=', 1))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: SystemStructure.ssd: the results annotation: column {shown}" in err, err


def test_an_output_connector_that_makes_a_bad_column_is_refused(obstacle_ssp, tmp_path, capsys, scratch):
    """Without a results annotation every output connector is a column, named from it and its
    component (a connector names a variable of its FMU: the component's name is the archive's)."""
    import re

    def edit(s):
        s = re.sub(r' results="[^"]*"', "", s, count=1)
        return s.replace('name="master"', 'name="mas,ter"').replace('Element="master"', 'Element="mas,ter"')
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=edit)
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert "output connector 's_out_x' of component 'mas,ter' would make result column 'mas,ter.s_out_x'" in err, err


def test_a_column_the_csv_holds_reads_back(obstacle_ssp, tmp_path, capsys):
    """The rule refuses only what breaks the file: an unusual name that the CSV can hold
    is written and read back under that name."""
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=lambda s: s.replace('results="master.ee_x=', 'results="x:ä(1)=', 1))
    code, _, err = run(["run", str(p), "--stop-time", "0.01", "--out", str(tmp_path / "r.csv")], capsys)
    assert code == 0, err
    assert sysdesc.read_result(tmp_path / "r.csv").names[:2] == ("time", "x:ä(1)")


# -- the writer writes nothing its reader refuses -----------------------------------------------

def system_with(fmus, **parameters):
    """The obstacle system, the channel given ``parameters`` on top (a String ``note`` is
    no parameter of the Channel FMU, but reading an archive does not run it)."""
    system = sysdesc.teleop_system("obstacle", fmus)
    system.component("channel").parameters.update(parameters)
    return system


def test_a_value_longer_than_the_reader_parses_is_not_written(fmus, tmp_path, monkeypatch):
    """libxml2 (lxml without huge_tree) refuses an XML start tag of some 10 000 000 bytes
    (XML_MAX_TEXT_LENGTH; a few hundred bytes more or less, depending on what precedes it)."""
    p = tmp_path / "long.ssp"
    system = system_with(fmus, note="a" * 10_010_000)
    with pytest.raises(sysdesc.SSPError, match=r"long\.ssp: not written: component 'channel': parameter 'note' takes "
                                               r"\d+ bytes as written"):
        write_ssp(system, p)
    assert list(tmp_path.iterdir()) == []
    # written regardless, the reader indeed refuses it
    with monkeypatch.context() as m:
        m.setattr(ssp, "_check_tags", lambda root: None)
        m.setattr(ssp, "_parse", lambda data, where: None)
        m.setattr(ssp, "_read_back", lambda tmp, path: None)
        write_ssp(system, p)
    with pytest.raises(sysdesc.SSPError, match="not well-formed XML"):
        Package(p)


def test_a_value_the_reader_parses_is_written_and_read_back(fmus, tmp_path):
    value = "a" * (10_000_000 - 2000)
    p = write_ssp(system_with(fmus, note=value), tmp_path / "long.ssp")
    with Package(p) as pkg:
        assert pkg.system.component("channel").parameters["note"] == value


def test_escapes_count_as_written(fmus, tmp_path):
    """'"' is 6 bytes in the file (&quot;): 2 000 000 of them are over the limit."""
    with pytest.raises(sysdesc.SSPError, match="parameter 'note'"):
        write_ssp(system_with(fmus, note='"' * 2_000_000), tmp_path / "q.ssp")
    assert not (tmp_path / "q.ssp").exists()


def add_component(system, name):
    """Another Channel, one output recorded (a component declares at least one connector)."""
    system.components.append(Component(name, system.component("channel").fmu))
    system.outputs[f"{name}.energy"] = (name, "energy")


@pytest.mark.parametrize("change,words", [
    (lambda s: s.outputs.update({"time": ("channel", "energy")}), "column 'time' is the name of the time column"),
    (lambda s: [add_component(s, f"c{i}") for i in range(14)],
     "17 components; a system may have at most 16"),
    (lambda s: s.outputs.update({"a b": ("channel", "energy")}), "the results annotation: 'a' is not COLUMN=COMPONENT.VARIABLE"),
], ids=["time column", "components", "space"])
def test_the_writer_refuses_what_the_reader_refuses(fmus, tmp_path, change, words):
    system = system_with(fmus)
    change(system)
    with pytest.raises(sysdesc.SSPError, match=words):
        write_ssp(system, tmp_path / "x.ssp")
    assert not (tmp_path / "x.ssp").exists()


# a System changed by hand after teleop_system, in what check_system lets by and only
# reading the archive back refuses (check_system's own refusals: tests/test_api_inputs.py)
@pytest.mark.parametrize("change,words", [
    (lambda s: setattr(s, "stop_time", s.start_time - 1), "stopTime -1 is before startTime 0"),
    (lambda s: s.component("master").parameters.update(kc_t=True),
     "component 'master': parameter 'kc_t' is a Boolean here and a Real in its FMU"),
], ids=["stop before start", "a Boolean for a Real"])
def test_an_archive_its_reader_refuses_is_not_written(fmus, tmp_path, scratch, monkeypatch, change, words):
    system = system_with(fmus)
    change(system)
    out = tmp_path / "x.ssp"
    with pytest.raises(sysdesc.SSPError, match=rf"x\.ssp: not written: SystemStructure\.ssd: .*{words}"):
        write_ssp(system, out)
    assert not out.exists() and list(scratch.iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tmp"]      # no temporary archive either
    # written without the reading back, it is indeed an archive nothing reads
    monkeypatch.setattr(ssp, "_read_back", lambda tmp, path: None)
    write_ssp(system, out)
    with pytest.raises(sysdesc.SSPError, match=words):
        Package(out)


def test_a_package_never_closed_removes_its_folder_when_dropped(obstacle_ssp, scratch):
    import gc
    pkg = Package(obstacle_ssp)
    folder = pkg.folder
    assert any(folder.rglob("*.fmu"))
    del pkg
    gc.collect()
    assert not folder.exists() and list(scratch.iterdir()) == []


def test_a_profile_at_the_row_bound_round_trips(fmus, tmp_path):
    """The channel's longest delay profile (the row bound of another check) fits in what
    the reader parses."""
    from sysdesc import ChannelConfig, teleop_system
    rows = 200_000                        # the README's bound on a profile's rows
    profile = tuple(((i + 1) * 1.2345678901234567e-05, 0.12345678901234567 + i * 1e-17) for i in range(rows))
    system = teleop_system("obstacle", fmus, ChannelConfig(profile=profile))
    p = write_ssp(system, tmp_path / "p.ssp")
    with Package(p) as pkg:
        assert pkg.system.component("channel").parameters["delay_profile"]
