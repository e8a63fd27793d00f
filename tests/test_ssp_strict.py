"""What an archive says that the reader ignored or misread (from an audit of the SSP reader
and writer): inline parameter values that are no well-formed ssv:ParameterSet, this
project's annotation holding something other than its settings, unit definitions other
than the FMU's, connectors declared partly, a connector without a type, a recorded
parameter the writer declared an output, a source with dot segments, and a stop time the
archive does not give.

Each expectation is the standard's text (the schemas fmpy ships, quoted), or the same
system run by other means."""

import pytest
from lxml import etree

from test_cli_fmu import obstacle_ssp, rewrite  # noqa: F401  (obstacle_ssp: a fixture)
from test_ssp_limits import fmu_cache, refused, scratch  # noqa: F401  (fixtures)
from test_ssp_meaning import NS, SSV, component, on_tree, q, ran
from conftest import build_slave

SSV_NS = NS["ssv"]


def _slave_set(root):
    return component(root, "slave").find("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                                         "ssv:ParameterSet", NS)


def _renamespaced(root):
    # <ssv:ParameterSet xmlns:ssv="urn:typo">: every element of the set in another namespace
    for el in _slave_set(root).iter(etree.Element):
        el.tag = f"{{urn:typo}}{etree.QName(el).localname}"


def _unwrapped(root):
    parameters = _slave_set(root).find("ssv:Parameters", NS)
    parameters.getparent().extend(list(parameters))
    parameters.getparent().remove(parameters)


def _foreign(root):
    pset = _slave_set(root)
    values = pset.getparent()
    values.remove(pset)
    etree.SubElement(values, "{urn:x}Params")


def _two_values(root):
    etree.SubElement(_slave_set(root).find("ssv:Parameters/ssv:Parameter[@name='wall_k']", NS), q("ssv:Real"),
                     value="1.0")


def _nameless(root):
    del _slave_set(root).find("ssv:Parameters/ssv:Parameter[@name='wall_k']", NS).attrib["name"]


HOLDS = "component 'slave': a parameter binding's ParameterValues holds element "
SCHEMA = "component 'slave': its inline parameter set: line "


@pytest.mark.parametrize("change,words", [
    (_renamespaced, HOLDS + "'ParameterSet' of namespace 'urn:typo'; SSP 1.0 has it hold one ssv:ParameterSet"),
    (_foreign, HOLDS + "'Params' of namespace 'urn:x'"),
    (_unwrapped, SCHEMA),
    (_two_values, SCHEMA),
    (_nameless, SCHEMA),
], ids=["another namespace", "another element", "no Parameters", "two values", "no name"])
@pytest.mark.parametrize("copy", [False, True], ids=["without the .ssv", "with the .ssv"])
def test_inline_values_that_are_no_parameter_set_are_refused(obstacle_ssp, tmp_path, capsys, scratch, change, words,
                                                              copy):
    """SystemStructureDescription.xsd on ParameterValues: "The contents must be an
    ssv:ParameterSet element" for a binding of type application/x-ssp-parameter-set. Its
    schema takes any content there (xs:any, lax), so the slave ran without its wall; a
    nameless parameter ended in a TypeError, and beside the .ssv copy the archive was
    refused as one whose ssd "binds nothing"."""
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=on_tree(change), drop=() if copy else (SSV,))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: SystemStructure.ssd: {words}" in err, err
    if words == SCHEMA:
        assert "does not follow the SSP 1.0 schema" in err, err


def _annotated(owner, child, kind="org.ipc-teleop"):
    """An edit that gives ``owner(root)`` an annotation of type ``kind`` holding ``child``."""
    def change(root):
        element = owner(root)
        annotations = element.find("ssd:Annotations", NS)
        if annotations is None:
            annotations = etree.SubElement(element, q("ssd:Annotations"))
        etree.SubElement(annotations, q("ssc:Annotation"), type=kind).append(child)
    return change


def _slave(root):
    return component(root, "slave")


def _first_connection(root):
    return root.find("ssd:System/ssd:Connections/ssd:Connection", NS)


HELD = "its org.ipc-teleop annotation holds element "


@pytest.mark.parametrize("change,words", [
    (_annotated(_first_connection, etree.Element(q("teleop:Setting"), transportDelay="0.05")),
     "connection master.s_out_x -> channel.s_in_master_x: " + HELD + "'Setting' of namespace 'urn:ipc-teleop:ssp:1'"),
    (_annotated(_slave, etree.Element("Settings", stepMultiple="2")),
     "Component slave: " + HELD + "'Settings' of no namespace"),
    (_annotated(_slave, etree.Element("{urn:ipc-teleop:ssp:2}Settings", stepMultiple="2")),
     "Component slave: " + HELD + "'Settings' of namespace 'urn:ipc-teleop:ssp:2'"),
    (_annotated(_slave, etree.Element(q("teleop:settings"), stepMultiple="2")),
     "Component slave: " + HELD + "'settings' of namespace 'urn:ipc-teleop:ssp:1'"),
], ids=["misspelt element", "no namespace", "another namespace", "lower case"])
def test_this_projects_annotation_holds_its_settings_or_is_refused(obstacle_ssp, tmp_path, capsys, scratch, change,
                                                                    words):
    """The README: this project's settings are "read as written or refused". In an annotation
    of type org.ipc-teleop, a Setting (misspelt), a Settings of no namespace or of another
    one, and a settings of lower case ran as if not there: no transport delay, a step
    multiple of 1."""
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=on_tree(change))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: SystemStructure.ssd: {words}; it holds this project's settings, element 'Settings' of " \
           "namespace 'urn:ipc-teleop:ssp:1'" in err, err


def _system_annotation_typed(kind):
    def change(root):
        root.find("ssd:System/ssd:Annotations/ssc:Annotation[@type='org.ipc-teleop']", NS).set("type", kind)
    return change


@pytest.mark.parametrize("kind", ["org.ipc-teleop ", "com.example"], ids=["a trailing space", "another tool's"])
def test_settings_in_an_annotation_of_another_type_are_named_as_such(obstacle_ssp, tmp_path, capsys, scratch, kind):
    """ssc:Annotation's type is an xs:normalizedString, which keeps a trailing space: the
    annotation is not of type org.ipc-teleop. The error said settings "on a System are not
    read here; they go on … a System"."""
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=on_tree(_system_annotation_typed(kind)))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert err == (f"teleop: error: {p}: SystemStructure.ssd: System obstacle: org.ipc-teleop settings inside an "
                   f"annotation of type {kind!r}, not 'org.ipc-teleop', are not read here; they go alone in an "
                   "annotation of type 'org.ipc-teleop'\n"), err


def _unit(holder, tag, name, **base):
    units = etree.SubElement(holder, q(tag))
    etree.SubElement(etree.SubElement(units, q("ssc:Unit"), name=name), q("ssc:BaseUnit"), base)
    return units


def _wall_k_in(factor):
    """wall_k in 'N/m', which the slave's set defines as ``factor`` kg·s⁻²."""
    def change(root):
        pset = _slave_set(root)
        pset.find("ssv:Parameters/ssv:Parameter[@name='wall_k']/ssv:Real", NS).set("unit", "N/m")
        _unit(pset, "ssv:Units", "N/m", kg="1", s="-2", factor=factor)
    return change


def _millimetre_called_m(root):
    """The ssd's Units define 'm' as 10⁻³ m, and master.ee_x is declared in it."""
    root.find("ssd:DefaultExperiment", NS).addprevious(_unit(etree.Element("scratch"), "ssd:Units", "m", m="1",
                                                             factor="0.001"))
    component(root, "master").find("ssd:Connectors/ssd:Connector[@name='ee_x']/ssc:Real", NS).set("unit", "m")


@pytest.mark.parametrize("change,words", [
    (_wall_k_in("1000"), "component 'slave': parameter 'wall_k' is in 'N/m', which the archive defines as kg=1 s=-2 "
                         "factor=1000 and its FMU as kg=1 s=-2"),
    (_millimetre_called_m, "component 'master': connector 'ee_x' is in 'm', which the archive defines as m=1 "
                           "factor=0.001 and its FMU as m=1"),
], ids=["parameter set's", "ssd's"])
def test_a_unit_defined_otherwise_than_in_its_fmu_is_refused(obstacle_ssp, tmp_path, capsys, scratch, change, words):
    """SystemStructureCommon.xsd: a unit is its BaseUnit, SI exponents with a factor and an
    offset; a value's unit "must reference one of the unit definitions provided in the Units
    element of the enclosing file". wall_k = 10000 in an 'N/m' of factor 1000 is 10⁷ kg·s⁻²,
    and ran as 10⁴ in the FMU's N/m (kg·s⁻²): units were compared by name only. The FMU's own
    N/m, written as SSP writes it (factor 1.0), runs as the archive does without it."""
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=on_tree(change), drop=(SSV,))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: SystemStructure.ssd: {words}; units are not converted here" in err, err
    same = rewrite(obstacle_ssp, tmp_path / "same.ssp", edit=on_tree(_wall_k_in("1.0")), drop=(SSV,))
    a, b = ran(same, tmp_path / "a.csv", capsys), ran(obstacle_ssp, tmp_path / "b.csv", capsys)
    assert all((a[c] == b[c]).all() for c in a.names)


def _untyped(root):
    """master.ee_x (recorded) with a geometry, master.s_out_x (connected) with annotations,
    each without its type."""
    for name, tag, attrs in (("ee_x", "ssd:ConnectorGeometry", {"x": "0.5", "y": "0.5"}),
                             ("s_out_x", "ssd:Annotations", {})):
        connector = component(root, "master").find(f"ssd:Connectors/ssd:Connector[@name='{name}']", NS)
        connector.remove(connector.find("ssc:Real", NS))
        added = etree.SubElement(connector, q(tag), attrs)
        if tag == "ssd:Annotations":
            etree.SubElement(added, q("ssc:Annotation"), type="com.example")


def test_a_connector_without_a_type_takes_its_variables(obstacle_ssp, tmp_path, capsys):
    """SystemStructureDescription.xsd: a connector's type (GTypeChoice) has minOccurs 0, and
    without it "the type of the underlying variable would be used". Followed by a geometry or
    annotations, the first child was taken for the type: "connector 'ee_x' is a
    ConnectorGeometry here and a Real in its FMU"."""
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=on_tree(_untyped), drop=(SSV,))
    a, b = ran(p, tmp_path / "a.csv", capsys), ran(obstacle_ssp, tmp_path / "b.csv", capsys)
    assert a.names == b.names and all((a[c] == b[c]).all() for c in a.names)


def _connector(root, owner, name, kind):
    connector = etree.SubElement(component(root, owner).find("ssd:Connectors", NS), q("ssd:Connector"), name=name,
                                 kind=kind)
    etree.SubElement(connector, q("ssc:Real"))


def _declared_kind(name, kind):
    def change(root):
        component(root, "master").find(f"ssd:Connectors/ssd:Connector[@name='{name}']", NS).set("kind", kind)
    return change


@pytest.mark.parametrize("change,words", [
    (lambda r: _connector(r, "master", "no_such", "output"), "connector 'no_such' names no variable of its FMU"),
    (lambda r: _connector(r, "master", "ee_x", "output"), "connector 'ee_x' is declared twice"),
    (_declared_kind("ee_y", "calculatedParameter"),
     "connector 'ee_y' is declared a calculatedParameter here and is an output in its FMU"),
    (_declared_kind("s_out_x", "inout"), "connector 's_out_x' is declared an inout here and is an output in its FMU"),
], ids=["no variable", "twice", "calculatedParameter for an output", "inout for an output"])
def test_a_connector_is_one_variable_of_its_fmu_of_its_causality(obstacle_ssp, tmp_path, capsys, scratch, change,
                                                                 words):
    """SystemStructureDescription.xsd: a connector's name "shall be unique within the
    component … and, for components, must match the name of a relevant variable", and for
    FMI 2.0 "the causality of the variable must match the kind of the connector". Each of
    these ran."""
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=on_tree(change))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: SystemStructure.ssd: component 'master': {words}" in err, err


CALCULATED = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

from fmus.pythonfmu07 import finalize_at_exit


class Calculated(Fmi2Slave):
    """An input u, an output y, and c, a parameter it calculates."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        finalize_at_exit(kwargs.get("resources"))
        self.u = self.y = self.c = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("c", causality=Fmi2Causality.calculatedParameter,
                                    variability=Fmi2Variability.fixed))

    def do_step(self, current_time, step_size):
        self.y = self.u
        return True
'''


@pytest.fixture(scope="module")
def calculated(tmp_path_factory):
    return build_slave(tmp_path_factory.mktemp("calculated"), "Calculated", CALCULATED)


def test_a_connection_runs_from_an_output_to_an_input(calculated, tmp_path):
    """A connection from A.c, a calculated parameter declared as one, to B.u was read, and
    the run then refused it for want of an output; none of this project's components has a
    calculated parameter, and the orchestrator connects outputs to inputs."""
    import sysdesc
    from sysdesc import Component, Connection, System
    system = System([Component("A", calculated, {}, 1), Component("B", calculated, {}, 1)],
                    [Connection("A", "y", "B", "u", 0.0)], {"B.y": ("B", "y")}, 0.0, 0.01, "ab")
    archive = sysdesc.write_ssp(system, tmp_path / "ab.ssp")

    def change(root):
        _connector(root, "A", "c", "calculatedParameter")
        root.find("ssd:System/ssd:Connections/ssd:Connection", NS).set("startConnector", "c")
    p = rewrite(archive, tmp_path / "x.ssp", edit=on_tree(change))
    with pytest.raises(sysdesc.SSPError) as e:
        sysdesc.Package(p)
    assert str(e.value) == (f"{p}: SystemStructure.ssd: connection A.c -> B.u runs from a calculatedParameter to an "
                            "input; it must run from an output to an input")


def test_a_recorded_parameter_is_written_as_the_parameter_it_is(fmus, tmp_path):
    """Recording slave.wall_k, which simulate runs, was refused by write_ssp as an ssd
    nobody wrote ("connector 'wall_k' is declared an output here and is a parameter in its
    FMU"). SSP 1.0: a connector's kind is its variable's causality. The archive records the
    column simulate does, bit for bit: the wall's stiffness, constant."""
    import numpy as np

    import sysdesc
    system = sysdesc.teleop_system("obstacle", fmus)
    system.outputs["slave.wall_k"] = ("slave", "wall_k")
    direct = sysdesc.simulate(system, 1e-3, stop_time=0.05)
    archive = sysdesc.write_ssp(system, tmp_path / "k.ssp")
    with sysdesc.Package(archive) as pkg:
        read = sysdesc.simulate(pkg.system, 1e-3, stop_time=0.05)
    assert read.names == direct.names and all(np.array_equal(read[c], direct[c]) for c in direct.names)
    assert (direct["slave.wall_k"] == system.component("slave").parameters["wall_k"]).all()
    import zipfile
    with zipfile.ZipFile(archive) as z:
        root = etree.fromstring(z.read("SystemStructure.ssd"))
    assert component(root, "slave").find("ssd:Connectors/ssd:Connector[@name='wall_k']", NS).get("kind") == "parameter"


def test_recording_an_input_no_connection_feeds_is_refused_in_write_ssps_words(fmus, tmp_path):
    """slave.ext_fx, an input no connection feeds: an archive declares only the inputs
    connections feed (fmpy.ssp wires another to a wrong source), and the refusal named an ssd
    that was never written."""
    import sysdesc
    system = sysdesc.teleop_system("obstacle", fmus)
    system.outputs["slave.ext_fx"] = ("slave", "ext_fx")
    out = tmp_path / "x.ssp"
    with pytest.raises(sysdesc.SSPError) as e:
        sysdesc.write_ssp(system, out)
    assert str(e.value) == (f"{out}: not written: result column 'slave.ext_fx' records slave.ext_fx, an input that no "
                            "connection feeds; an archive declares only the inputs that connections feed")
    assert not out.exists()


def _bound_from_file(src, dst, source):
    """A copy of ``src`` whose slave values are in resources/p.ssv, bound by ``source``."""
    import zipfile
    with zipfile.ZipFile(src) as z:
        pset = _slave_set(etree.fromstring(z.read("SystemStructure.ssd")))
    ssv = etree.tostring(etree.fromstring(etree.tostring(pset)), xml_declaration=True, encoding="UTF-8")

    def change(root):
        binding = _slave_set(root).getparent().getparent()
        binding.remove(binding.find("ssd:ParameterValues", NS))
        binding.set("source", source)
    return rewrite(src, dst, edit=on_tree(change), drop=(SSV,), add=(("resources/p.ssv", ssv),))


def test_a_source_with_dot_segments_names_the_entry_they_resolve_to(obstacle_ssp, tmp_path, capsys, scratch):
    """RFC 3986 §5.2.4 removes dot segments: './resources/sub/../p.ssv' is resources/p.ssv,
    and was refused as not in the archive. A source that leaves the archive still names
    nothing in it."""
    plain = ran(_bound_from_file(obstacle_ssp, tmp_path / "p.ssp", "resources/p.ssv"), tmp_path / "a.csv", capsys)
    dotted = ran(_bound_from_file(obstacle_ssp, tmp_path / "d.ssp", "./resources/sub/../p.ssv"), tmp_path / "b.csv",
                 capsys)
    assert all((plain[c] == dotted[c]).all() for c in plain.names)
    for source in ("resources/../../p.ssv", "/resources/p.ssv"):
        p = _bound_from_file(obstacle_ssp, tmp_path / "out.ssp", source)
        err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
        assert f"component 'slave': parameter file {source!r} is not in the archive" in err, err


@pytest.mark.parametrize("change", [
    lambda r: r.find("ssd:DefaultExperiment", NS).attrib.pop("stopTime"),
    lambda r: r.remove(r.find("ssd:DefaultExperiment", NS)),
], ids=["no stopTime", "no DefaultExperiment"])
def test_a_run_says_when_its_stop_time_is_the_default(obstacle_ssp, tmp_path, capsys, change):
    """SystemStructureDescription.xsd gives DefaultExperiment's stopTime no default: an
    archive without one ran 0–1 s (as fmpy.ssp does) and said nothing of where the 1 s came
    from."""
    import json

    from test_cli_fmu import run
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=on_tree(change))
    code, out, err = run(["run", str(p), "--out", str(tmp_path / "a.csv")], capsys)
    assert code == 0 and out.count("\n") == 1, err
    assert f"{p.name}: 1 s simulated to the default stop time (the archive gives none) in " in out, out
    assert json.loads((tmp_path / "a.json").read_text())["stop_time_from"] == "default"
    code, out, err = run(["run", str(p), "--stop-time", "0.01", "--out", str(tmp_path / "b.csv")], capsys)
    assert code == 0 and "default" not in out, out
    assert json.loads((tmp_path / "b.json").read_text())["stop_time_from"] == "--stop-time"
