"""What SSP 1.0 lets an archive say, as the standard means it, or refused (from an audit of
hand-edited archives): a binding's prefix is prepended to the names of its parameter source,
bindings on the system are refused rather than ignored, a component asking for its
ModelExchange implementation is refused, a source is a URI (percent-encoded), a String the
.ssv copy holds is compared with the ssd's, and this project's own settings are refused when
misspelt, misplaced, or naming a column no output connector declares.

Each expectation is the standard's text (the schemas fmpy ships, quoted) or, for a value, the
same system run by other means (``--set``)."""

import json
import re

import pytest
from lxml import etree

import sysdesc
from test_cli_fmu import obstacle_ssp, rewrite, run  # noqa: F401  (obstacle_ssp: a fixture)
from test_ssp_limits import fmu_cache, refused, scratch  # noqa: F401  (fixtures)

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "teleop": "urn:ipc-teleop:ssp:1"}
SSV = "resources/parameters.ssv"


def q(tag):
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def on_tree(change):
    """An edit of the ssd's text that applies ``change`` to its parsed tree."""
    def edit(text):
        root = etree.fromstring(text.encode())
        change(root)
        return etree.tostring(root, xml_declaration=True, encoding="UTF-8").decode()
    return edit


def component(root, name):
    return root.find(f"ssd:System/ssd:Elements/ssd:Component[@name='{name}']", NS)


def inline_binding(parent, values, **attrs):
    """A ParameterBinding of inline Real ``values`` {name: value} under ``parent``'s
    ParameterBindings (made when missing)."""
    bindings = parent.find("ssd:ParameterBindings", NS)
    if bindings is None:
        bindings = etree.Element(q("ssd:ParameterBindings"))
        parent.insert(0 if parent.tag == q("ssd:System") else len(parent), bindings)
    binding = etree.SubElement(bindings, q("ssd:ParameterBinding"), attrs)
    pset = etree.SubElement(etree.SubElement(binding, q("ssd:ParameterValues")), q("ssv:ParameterSet"),
                            version="1.0", name="added")
    params = etree.SubElement(pset, q("ssv:Parameters"))
    for name, value in values.items():
        etree.SubElement(etree.SubElement(params, q("ssv:Parameter"), name=name), q("ssv:Real"), value=repr(value))
    return binding


def settings(element, **attrs):
    """This project's settings annotation on ``element``, before any annotation it has."""
    annotations = element.find("ssd:Annotations", NS)
    if annotations is None:
        annotations = etree.SubElement(element, q("ssd:Annotations"))
    annotation = etree.Element(q("ssc:Annotation"), type="org.ipc-teleop")
    etree.SubElement(annotation, q("teleop:Settings"), attrs)
    annotations.insert(0, annotation)


def ran(archive, out, capsys, *options, stop="0.3"):
    code, _, err = run(["run", str(archive), "--stop-time", stop, "--out", str(out), *options], capsys)
    assert code == 0, err
    return sysdesc.read_result(out)


def test_a_bindings_prefix_is_prepended_to_the_names_of_its_source(obstacle_ssp, tmp_path, capsys):
    """SystemStructureDescription.xsd: "the specified prefix is prepended to all names in
    the parameter source". A slave binding of prefix 'wall_' and a parameter 'k' of 5000 sets
    wall_k, as `--set slave.wall_k=5000` does; the reader stripped the prefix instead, and
    refused 'k' as no variable of the slave."""
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", drop=(SSV,),
                edit=on_tree(lambda r: inline_binding(component(r, "slave"), {"k": 5000.0}, prefix="wall_")))
    # past the contact, at about 1.1 s
    prefixed = ran(p, tmp_path / "a.csv", capsys, stop="1.5")
    by_set = ran(obstacle_ssp, tmp_path / "b.csv", capsys, "--set", "slave.wall_k=5000", stop="1.5")
    plain = ran(obstacle_ssp, tmp_path / "c.csv", capsys, stop="1.5")
    assert json.loads((tmp_path / "a.json").read_text())["parameters"]["slave"]["wall_k"] == 5000.0
    assert all((prefixed[c] == by_set[c]).all() for c in by_set.names)
    assert not (prefixed["slave.env_fx"] == plain["slave.env_fx"]).all()     # the edit changed the run


@pytest.mark.parametrize("source", [False, True], ids=["inline", "a parameter file"])
def test_bindings_on_the_system_are_refused_not_ignored(obstacle_ssp, tmp_path, capsys, scratch, source):
    """A ParameterBinding on the System (which TSystem allows, "bindings at a system level take
    precedence") ran as if it were not there, and one naming parameters.ssv switched off the
    check of that copy against the ssd."""
    def change(root):
        system = root.find("ssd:System", NS)
        if source:
            bindings = etree.Element(q("ssd:ParameterBindings"))
            etree.SubElement(bindings, q("ssd:ParameterBinding"), source=SSV)
            system.insert(0, bindings)
        else:
            inline_binding(system, {"slave.wall_x": 1.5})
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=on_tree(change))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: SystemStructure.ssd: the system 'obstacle' has parameter bindings of its own, which are not " \
           "applied here" in err, err


@pytest.mark.parametrize("implementation,runs", [("ModelExchange", False), ("CoSimulation", True), ("any", True)])
def test_a_component_asking_for_model_exchange_is_refused(obstacle_ssp, tmp_path, capsys, scratch, implementation,
                                                          runs):
    """SystemStructureDescription.xsd: for CoSimulation or ModelExchange "the corresponding FMU
    implementation must be used"; these FMUs are co-simulation ones, and the attribute was
    not read."""
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp",
                edit=on_tree(lambda r: component(r, "master").set("implementation", implementation)))
    if runs:
        a, b = ran(p, tmp_path / "a.csv", capsys), ran(obstacle_ssp, tmp_path / "b.csv", capsys)
        assert all((a[c] == b[c]).all() for c in a.names)
    else:
        err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
        assert "component 'master' asks for its 'ModelExchange' implementation" in err, err


def test_a_source_is_a_uri_and_its_percent_encoding_is_decoded(obstacle_ssp, tmp_path, capsys):
    """SSP's source is an xs:anyURI (RFC 3986): 'Master%20Side.fmu' names the entry
    'Master Side.fmu', and was refused as not in the archive."""
    import zipfile
    with zipfile.ZipFile(obstacle_ssp) as z:
        fmu = z.read("resources/MasterSide.fmu")
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", drop=("resources/MasterSide.fmu",),
                add=(("resources/Master Side.fmu", fmu),),
                edit=on_tree(lambda r: component(r, "master").set("source", "resources/Master%20Side.fmu")))
    a, b = ran(p, tmp_path / "a.csv", capsys), ran(obstacle_ssp, tmp_path / "b.csv", capsys)
    assert all((a[c] == b[c]).all() for c in a.names)


PROFILE = "0.0 0.1; 1.0 0.2"


def _with_profile_in_the_copy(text, value):
    entry = (f'<ssv:Parameter name="channel.delay_profile"><ssv:String value="{value}"/></ssv:Parameter>'
             '</ssv:Parameters>')
    return text.replace("</ssv:Parameters>", entry, 1)


@pytest.mark.parametrize("copied,runs", [(PROFILE, True), ("0.0 0.3", False)], ids=["alike", "another"])
def test_a_string_the_copy_holds_is_compared_with_the_ssd(tmp_path, capsys, scratch, copied, runs):
    """The README: edit the ssd and the .ssv "alike". A delay profile added to the .ssv, equal
    to the ssd's, was refused as "SystemStructure.ssd binds nothing"; one that differs is
    refused, naming both values."""
    (tmp_path / "p.csv").write_text(PROFILE.replace("; ", "\n").replace(" ", ",") + "\n")
    archive = tmp_path / "prof.ssp"
    code, _, err = run(["ssp", "obstacle", "--delay-profile", str(tmp_path / "p.csv"), "--out", str(archive)], capsys)
    assert code == 0, err
    p = rewrite(archive, tmp_path / "x.ssp", edit_ssv=lambda t: _with_profile_in_the_copy(t, copied))
    if runs:
        a, b = ran(p, tmp_path / "a.csv", capsys), ran(archive, tmp_path / "b.csv", capsys)
        assert all((a[c] == b[c]).all() for c in a.names)
    else:
        err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
        assert "sets channel.delay_profile to '0.0 0.3' and SystemStructure.ssd binds '0.0 0.1; 1.0 0.2'" in err, err


@pytest.mark.parametrize("change,words", [
    # a typo: the component ran at a step multiple of 1
    (lambda r: settings(component(r, "slave"), stepmultiple="2"),
     "Component slave: the org.ipc-teleop setting 'stepmultiple' is not one this project reads; on a Component "
     "it reads 'stepMultiple'"),
    (lambda r: r.find("ssd:DefaultExperiment//teleop:Settings", NS).set("algorithm", "gauss-seidel"),
     "the org.ipc-teleop setting 'algorithm' is not one this project reads"),
    # where it is not read: on a connector it was ignored
    (lambda r: settings(component(r, "slave").find("ssd:Connectors/ssd:Connector", NS), stepMultiple="3"),
     "org.ipc-teleop settings on a Connector are not read here"),
    # a results annotation naming a variable the ssd declares no output connector for
    (lambda r: [c.getparent().remove(c) for c in component(r, "master").findall(
        "ssd:Connectors/ssd:Connector[@name='ee_x']", NS)],
     "the results annotation: column 'master.ee_x': component 'master' declares no connector 'ee_x'"),
], ids=["misspelt", "unknown", "misplaced", "undeclared column"])
def test_this_projects_settings_are_read_as_written_or_refused(obstacle_ssp, tmp_path, capsys, scratch, change,
                                                                 words):
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=on_tree(change))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: SystemStructure.ssd: " in err and words in err, err


@pytest.mark.parametrize("attrs,words", [
    # "if ... inline, the source attribute must be empty" (SystemStructureDescription.xsd)
    ({"source": SSV}, "a parameter binding gives both a source, 'resources/parameters.ssv', and values of its own"),
    ({"type": "application/x-something-else"}, "a parameter binding of type 'application/x-something-else' is not "
                                                "read here"),
], ids=["source and inline values", "another type"])
def test_a_binding_the_standard_does_not_allow_or_this_reader_cannot_read_is_refused(obstacle_ssp, tmp_path, capsys,
                                                                                     scratch, attrs, words):
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp",
                edit=on_tree(lambda r: inline_binding(component(r, "slave"), {"wall_x": 1.3}, **attrs)))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert re.search(rf"component 'slave': {re.escape(words)}", err), err


def _declared_as(root, name, kind):
    component(root, "master").find(f"ssd:Connectors/ssd:Connector[@name='{name}']", NS).set("kind", kind)


def _extra_output(root):
    connector = etree.SubElement(component(root, "master").find("ssd:Connectors", NS), q("ssd:Connector"),
                                 name="ext_fx", kind="output")
    etree.SubElement(connector, q("ssc:Real"))


def _enumeration(root):
    value = component(root, "master").find(".//ssv:Parameter[@name='operator_model']/ssv:Integer", NS)
    value.tag = q("ssv:Enumeration")
    value.set("value", "wrench")


@pytest.mark.parametrize("change,words", [
    # ext_fx is an input of the MasterSide FMU (`teleop params master`); the run said
    # "master.ext_fx is input, not output", naming neither the ssd nor a connector
    (_extra_output, "component 'master': connector 'ext_fx' is declared an output here and is an input in its FMU"),
    (lambda r: _declared_as(r, "s_in_x", "output"),
     "component 'master': connector 's_in_x' is declared an output here and is an input in its FMU"),
    # an SSV Enumeration's value is an item's name: "'wrench' is not a Enumeration" said the
    # wrong thing (and in the wrong grammar); the FMU's variable is an Integer
    (_enumeration, "component 'master': parameter 'operator_model' is an Enumeration here and an Integer in its FMU"),
], ids=["undeclared output", "input as output", "enumeration"])
def test_a_connector_or_value_of_another_kind_than_its_fmus_is_named_as_such(obstacle_ssp, tmp_path, capsys,
                                                                              scratch, change, words):
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", edit=on_tree(change), drop=(SSV,))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert f"{p}: SystemStructure.ssd: {words}" in err, err


def test_an_archives_bad_delay_profile_names_the_parameter(obstacle_ssp, tmp_path, capsys, scratch):
    """It said only "row '6.0' needs a time and a delay"; `--set` names the parameter."""
    p = rewrite(obstacle_ssp, tmp_path / "x.ssp", drop=(SSV,), edit=lambda t: t.replace(
        '<ssv:Parameter name="seed">',
        '<ssv:Parameter name="delay_profile"><ssv:String value="6.0"/></ssv:Parameter><ssv:Parameter name="seed">', 1))
    err = refused(["run", str(p), "--stop-time", "0.01"], capsys, scratch, tmp_path / "r.csv")
    assert err == (f"teleop: error: {p}: channel.delay_profile = '6.0' is not a delay profile 't0 d0; t1 d1; …' [s]: "
                   "row '6.0' needs a time and a delay\n")
