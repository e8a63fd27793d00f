"""An archive runs what it says, or is refused in one line that names it: its own settings
are checked together with or without --set, what the SSP standard lets it say and this
reader does not apply (unit conversion, parameter mappings, transformations on
connections, nested systems) is refused rather than ignored, SSP's types and XML Schema's
number forms hold, nothing is given twice, and damaged entries and FMUs without a binary for
this platform are named."""

import io
import os
import zipfile

import pytest

import sysdesc
from sysdesc import Package
from sysdesc.errors import InputError, SystemDescriptionError
from sysdesc.run.scaffold import RunScaffold

from test_cli_fmu import obstacle_ssp, rewrite, run  # noqa: F401  (obstacle_ssp: a fixture)
from test_ssp_limits import fmu_cache, refused, scratch  # noqa: F401  (fixtures)

SEED = '<ssv:Parameter name="seed">'
SSV = "resources/parameters.ssv"
CHANNEL_FMU = "resources/Channel.fmu"


def edited(src, dst, *pairs, keep_ssv=False):
    """A copy of the archive whose ssd has each (old, new) replaced once (old must be there),
    without the .ssv copy of the bindings unless ``keep_ssv`` (that copy must agree with the
    ssd, and is checked first)."""
    def edit(text):
        for old, new in pairs:
            assert old in text, old
            text = text.replace(old, new, 1)
        return text
    return rewrite(src, dst, edit=edit, drop=() if keep_ssv else (SSV,))


def channel_bindings(src, dst, xml):
    """The archive with more Channel parameters bound (before its seed)."""
    return edited(src, dst, (SEED, xml + SEED))


# -- the archive's own settings, checked whether or not --set is given -------------------------

@pytest.mark.parametrize("bound,words", [
    ('<ssv:Parameter name="loss_model"><ssv:Integer value="1"/></ssv:Parameter>',
     "channel.loss_model = 1 is a setting of the packet network, and channel.network is 0"),
    ('<ssv:Parameter name="trace"><ssv:String value="0 0.1; 1 0.1"/></ssv:Parameter>',
     "channel.trace = '0 0.1; 1 0.1' is a setting of the packet network"),
    ('<ssv:Parameter name="delay_profile"><ssv:String value="garbage"/></ssv:Parameter>',
     "row 'garbage' needs a time and a delay"),
])
def test_the_archives_own_channel_settings_are_checked_without_set(obstacle_ssp, tmp_path, capsys, scratch,
                                                                     bound, words):
    """Until now only a run with --set checked them: without it a loss model on the delay
    lines was ignored (exit 0) and a bad profile failed inside the FMU (exit 1)."""
    p = channel_bindings(obstacle_ssp, tmp_path / "x.ssp", bound)
    alone = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "a.csv")
    with_set = refused(["run", str(p), "--stop-time", "0.01", "--set", "master.kc_t=800"], capsys, scratch,
                       tmp_path / "b.csv")
    assert alone == with_set and f"{p}: " in alone and words in alone, alone


# -- what the standard lets an archive say, and this reader would not apply ------------------

MAPPING = ('<ssm:ParameterMapping xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping" '
           'version="1.0"><ssm:MappingEntry source="wall_x" target="wall_x"/></ssm:ParameterMapping>')
FIRST_CONNECTION = ('<ssd:Connection startElement="master" startConnector="s_out_x" endElement="channel" '
                    'endConnector="s_in_master_x"/>')


@pytest.mark.parametrize("pairs,words", [
    ([('<ssv:Real value="1.3"/>', '<ssv:Real value="1300" unit="mm"/>')],
     "component 'slave': parameter 'wall_x' is in 'mm' here and in 'm' in its FMU; units are not converted"),
    ([('<ssd:Connector name="s_out_x" kind="output">\n            <ssc:Real/>',
       '<ssd:Connector name="s_out_x" kind="output"><ssc:Real unit="W"/>')],
     "component 'master': connector 's_out_x' is in 'W' here and in 'sqrt(W)' in its FMU"),
    ([(FIRST_CONNECTION, FIRST_CONNECTION[:-2] + '><ssc:LinearTransformation factor="0" offset="5"/>'
       '</ssd:Connection>')],
     "connection master.s_out_x -> channel.s_in_master_x has a LinearTransformation, which is not applied"),
    ([("</ssd:ParameterValues>", f'</ssd:ParameterValues><ssd:ParameterMapping>{MAPPING}</ssd:ParameterMapping>')],
     "component 'master': a parameter mapping is not applied here"),
    ([("</ssd:Elements>", '<ssd:System name="sub"><ssd:Elements><ssd:Component name="x" '
                          f'source="{CHANNEL_FMU}"/></ssd:Elements></ssd:System></ssd:Elements>')],
     "element 'sub' is a System; only FMU components run here"),
    ([("<ssd:ParameterBinding>", f'<ssd:ParameterBinding source="{SSV}" sourceBase="component">')],
     "component 'master': a parameter file relative to the component (sourceBase 'component') is not read"),
], ids=["parameter unit", "connector unit", "transformation", "mapping", "nested system", "sourceBase"])
def test_what_would_change_values_unseen_is_refused(obstacle_ssp, tmp_path, capsys, scratch, pairs, words):
    p = edited(obstacle_ssp, tmp_path / "x.ssp", *pairs, keep_ssv=any("sourceBase" in n for _, n in pairs))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: SystemStructure.ssd: {words}" in err, err


def test_a_unit_that_is_the_fmus_own_runs_as_without_one(obstacle_ssp, tmp_path, capsys):
    """wall_x in m, the slave FMU's unit, and a wave connector in sqrt(W): nothing to convert."""
    p = edited(obstacle_ssp, tmp_path / "x.ssp", ('<ssv:Real value="1.3"/>', '<ssv:Real value="1.3" unit="m"/>'),
               ('<ssd:Connector name="s_out_x" kind="output">\n            <ssc:Real/>',
                '<ssd:Connector name="s_out_x" kind="output"><ssc:Real unit="sqrt(W)"/>'))
    for archive, out in ((obstacle_ssp, tmp_path / "a.csv"), (p, tmp_path / "b.csv")):
        code, _, err = run(["run", str(archive), "--stop-time", "0.3", "--out", str(out)], capsys)
        assert code == 0, err
    a, b = sysdesc.read_result(tmp_path / "a.csv"), sysdesc.read_result(tmp_path / "b.csv")
    assert a.names == b.names and all((a[c] == b[c]).all() for c in a.names)


@pytest.mark.parametrize("pairs,words", [
    ([('<ssv:Real value="10000.0"/>', '<ssv:String value="5"/>')],
     "component 'slave': parameter 'wall_k' is a String here and a Real in its FMU; SSP types must match"),
    ([('<ssv:Real value="10000.0"/>', '<ssv:Integer value="10000"/>')],
     "parameter 'wall_k' is an Integer here and a Real in its FMU"),
    ([('<ssd:Connector name="s_out_x" kind="output">\n            <ssc:Real/>',
       '<ssd:Connector name="s_out_x" kind="output"><ssc:Integer/>')],
     "component 'master': connector 's_out_x' is an Integer here and a Real in its FMU"),
    # XML Schema's double has no digit separators (Python's float takes them); the SSV schema
    # says so of an inline set as of an .ssv file
    ([('<ssv:Real value="1.3"/>', '<ssv:Real value="1_3"/>')],
     "attribute 'value': '1_3' is not a valid value of the atomic type 'xs:double'"),
    ([('<ssv:Real value="1.3"/>', '<ssv:Real value="0x1"/>')],
     "attribute 'value': '0x1' is not a valid value of the atomic type 'xs:double'"),
    ([('<ssv:Parameter name="wall_x">', '<ssv:Parameter name="wall_x"><ssv:Real value="99"/></ssv:Parameter>'
       '<ssv:Parameter name="wall_x">')], "parameter 'wall_x' is given twice in one parameter set"),
    ([("    </ssd:Annotations>\n  </ssd:DefaultExperiment>",
       '<ssc:Annotation type="org.ipc-teleop"><teleop:Settings xmlns:teleop="urn:ipc-teleop:ssp:1" '
       'step="0.5"/></ssc:Annotation></ssd:Annotations></ssd:DefaultExperiment>')],
     "DefaultExperiment has 2 org.ipc-teleop settings"),
], ids=["String for Real", "Integer for Real", "Integer connector", "digit separator", "hexadecimal",
        "given twice", "two settings"])
def test_types_and_number_forms_hold_and_nothing_is_given_twice(obstacle_ssp, tmp_path, capsys, scratch, pairs,
                                                                words):
    p = edited(obstacle_ssp, tmp_path / "x.ssp", *pairs)
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: SystemStructure.ssd: " in err and words in err, err


# -- damaged entries, and FMUs this platform cannot run ----------------------------------------

def damaged(src, dst, kind):
    """A copy of the archive whose ssd entry is encrypted (its flag set), deflated with a
    corrupt stream, said to use Deflate64 (method 9), or in the archive twice."""
    raw = bytearray(src.read_bytes())
    info = zipfile.ZipFile(src).getinfo("SystemStructure.ssd")
    central = raw.find(b"PK\x01\x02")                 # the entry's header in the central directory
    while raw[central + 46:central + 46 + len(info.filename)] != info.filename.encode():
        central = raw.find(b"PK\x01\x02", central + 4)
    if kind == "encrypted":
        raw[info.header_offset + 6] |= 1
        raw[central + 8] |= 1
    elif kind == "corrupt":
        start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 100
        raw[start:start + 20] = bytes(b ^ 0xFF for b in raw[start:start + 20])
    elif kind == "deflate64":
        raw[info.header_offset + 8] = raw[central + 10] = 9
    dst.write_bytes(raw)
    if kind == "twice":
        with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
            for item in zin.infolist():
                zout.writestr(item, zin.read(item.filename))
            with pytest.warns(UserWarning, match="Duplicate name"):
                zout.writestr("SystemStructure.ssd", zin.read("SystemStructure.ssd"))
    return dst


@pytest.mark.parametrize("kind,words", [
    ("encrypted", "entry 'SystemStructure.ssd' is encrypted"),
    ("corrupt", "entry 'SystemStructure.ssd' cannot be extracted (damaged?)"),
    ("deflate64", "entry 'SystemStructure.ssd' is compressed by method 9, which cannot be read here"),
    ("twice", "entry 'SystemStructure.ssd' is in the archive twice"),
])
def test_a_damaged_entry_is_named(obstacle_ssp, tmp_path, capsys, scratch, kind, words):
    p = damaged(obstacle_ssp, tmp_path / "x.ssp", kind)
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: {words}" in err, err


def with_channel_binary(src, dst, data):
    """The archive with the Channel FMU's linux64 library replaced by ``data`` (None: removed)."""
    with zipfile.ZipFile(src) as z:
        fmu = z.read(CHANNEL_FMU)
    buf = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(fmu)) as zin, zipfile.ZipFile(buf, "w") as zout:
        for item in zin.infolist():
            if item.filename.startswith("binaries/linux64/"):
                if data is not None:
                    zout.writestr(item, data)
            else:
                zout.writestr(item, zin.read(item.filename))
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, buf.getvalue() if item.filename == CHANNEL_FMU else zin.read(item.filename))
    return dst


@pytest.mark.parametrize("data,words", [
    (None, "component 'channel': Channel.fmu has no binaries/linux64/Channel.so, the binary this platform runs"),
    (b"junk", "component 'channel': the binary of Channel.fmu cannot be loaded: file too short"),
], ids=["no binary", "not a library"])
def test_an_fmu_without_a_binary_this_platform_loads_is_named(obstacle_ssp, tmp_path, capsys, scratch, data,
                                                              words):
    p = with_channel_binary(obstacle_ssp, tmp_path / "x.ssp", data)
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: {words}" in err, err


def test_a_library_that_does_not_load_leaves_the_working_folder_as_it_was(obstacle_ssp, tmp_path):
    """fmpy changes into the FMU's binaries folder to load it and, when the loader fails,
    stays there: in a folder the run then removes."""
    p = with_channel_binary(obstacle_ssp, tmp_path / "x.ssp", b"junk")
    before = os.getcwd()
    with Package(p) as pkg, pytest.raises(SystemDescriptionError, match="cannot be loaded"):
        sysdesc.simulate(pkg.system, stop_time=0.01)
    assert os.getcwd() == before


# -- times a double cannot tell apart ----------------------------------------------------------

def test_a_start_time_too_far_from_zero_for_the_step_is_refused():
    """A double holds 1e16 s only to 2 s (its ulp), which no step of 1 ms can be told apart
    in; Unix time, 1.7e9 s, is held to 2.4e-7 s, under a thousandth of 1 ms."""
    with pytest.raises(InputError, match="a time of 1e[+]16 s is held only to 2 s"):
        RunScaffold(["time"], step_size=1e-3, start_time=1e16, stop_time=1e16 + 4)
    run = RunScaffold(["time"], step_size=1e-3, start_time=1.7e9, stop_time=1.7e9 + 0.01)
    assert len({run.time(k) for k in range(run.n + 1)}) == run.n + 1 == 11


def test_an_archives_experiment_the_run_refuses_names_the_archive(obstacle_ssp, tmp_path, capsys, scratch):
    p = edited(obstacle_ssp, tmp_path / "x.ssp", ('step="0.001"', 'step="1e-300"'),
               ('baseStepSize="0.001"', 'baseStepSize="1e-300"'), ('stepSize="0.001"', 'stepSize="1e-300"'),
               keep_ssv=True)
    err = refused(["run", str(p)], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: 6e+300 steps of 1e-300 s to reach 6 s: more than the limit" in err, err


def test_comments_in_the_description_are_only_comments(obstacle_ssp, tmp_path, capsys):
    """A comment before a connector's type, a parameter's value or inside a connection was
    taken for that element: exit 1 with lxml's 'Invalid input tag'."""
    p = edited(obstacle_ssp, tmp_path / "x.ssp",
               ('<ssd:Connector name="s_out_x" kind="output">', '<ssd:Connector name="s_out_x" kind="output"><!-- a -->'),
               ('<ssv:Parameter name="wall_x">', '<ssv:Parameter name="wall_x"><!-- b -->'),
               (FIRST_CONNECTION, FIRST_CONNECTION[:-2] + '><!-- c --></ssd:Connection>'))
    for archive, out in ((obstacle_ssp, tmp_path / "a.csv"), (p, tmp_path / "b.csv")):
        code, _, err = run(["run", str(archive), "--stop-time", "0.2", "--out", str(out)], capsys)
        assert code == 0, err
    a, b = sysdesc.read_result(tmp_path / "a.csv"), sysdesc.read_result(tmp_path / "b.csv")
    assert a.names == b.names and all((a[c] == b[c]).all() for c in a.names)


def test_a_sides_binding_out_of_range_is_named_with_its_component(obstacle_ssp, tmp_path, capsys, scratch):
    """An archive's environment_model of 7 (four environments: 0 to 3) was refused as
    "environment_model = 7 …", the component left out; `--set slave.environment_model=7` names
    it, and so does the archive now."""
    import re

    def edit(text):
        new, n = re.subn(r'(<ssv:Parameter name="environment_model">\s*<ssv:Integer value=")1(")', r"\g<1>7\2", text)
        assert n == 1
        return new
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=edit, drop=(SSV,))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert err.startswith(f"teleop: error: {p}: slave.environment_model = 7 is out of range [0, 3]"), err
