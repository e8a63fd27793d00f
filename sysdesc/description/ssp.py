"""SSP 1.0 system descriptions: SystemStructure.ssd and .ssp archives, read and written.

Written files validate against the SSP 1.0 schemas that fmpy ships, and run unchanged in
libcosim (which needs the literal prefixes ssd:, ssc:, ssv: and takes its step from an OSP
annotation) and in fmpy.ssp.simulate_ssp (which ignores inline parameter bindings: pass it
the archive's ``resources/parameters.ssv``; and which miswires input connectors that have
no connection, so only connected inputs are declared).

What SSP cannot say lives in annotations of type ``org.ipc-teleop`` that other engines
ignore: a connection's transport delay, a component's step multiple, the base step and the
result columns.
"""

from __future__ import annotations

import errno
import math
import numbers
import os
import posixpath
import re
import weakref
import zipfile
import zlib
from pathlib import Path, PurePosixPath
from typing import Iterable
from urllib.parse import unquote

from lxml import etree

from ..errors import InputError, SSPError, first_line
from ..files import as_path, atomic_files, held_folder, input_file, output_path, release_folder
from .system import DEFAULT_STEP_SIZE, Component, Connection, System, check_sides, check_step, check_system

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
      "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
      "teleop": "urn:ipc-teleop:ssp:1"}
ANNOTATION = "org.ipc-teleop"
SSD_NAME = "SystemStructure.ssd"
SSV_NAME = "resources/parameters.ssv"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSV_TYPE = "application/x-ssp-parameter-set"      # a ParameterBinding's default type


def _q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


def _schema(name):
    import fmpy.ssp
    return etree.XMLSchema(file=str(Path(fmpy.ssp.__file__).parent / "schema" / name))


def validate(root: etree._Element, schema: str = "SystemStructureDescription.xsd", where: str = SSD_NAME) -> None:
    """Raise SSPError with the first schema violation of ``root``."""
    xsd = _schema(schema)
    if not xsd.validate(root):
        e = xsd.error_log[0]
        raise SSPError(f"{where}: line {e.line}: does not follow the SSP 1.0 schema: {e.message}")


# -- limits -----------------------------------------------------------------------------------
# Shared by the reader and the writer: an archive the writer accepts, the reader reads.

MAX_STEP_MULTIPLE = 10 ** 6       # a component stepping less often than this never steps in a run
MAX_ENTRY_BYTES = 1 << 30         # an entry larger than this when extracted is refused
MAX_TOTAL_BYTES = 2 << 30         # so is a run whose extracted entries (the FMUs' own included) add up to more
MAX_RATIO = 200                   # and an entry of over 1 MiB that compresses better than this
MAX_ENTRIES = 10_000              # entries of one zip (the archive, an FMU): each would be a file
MAX_NAME_CHARACTERS = 1024        # entry names: longer, or deeper, or with a longer part, are refused
MAX_NAME_DEPTH = 32
MAX_PART_BYTES = 255
MAX_XML_BYTES = 32 << 20          # an ssd or .ssv: parsing costs several times its size in memory
# libxml2 (lxml without huge_tree) refuses a start tag longer than XML_MAX_TEXT_LENGTH,
# 10 000 000 bytes as written (escapes count), measured on its input buffer, so what
# precedes the tag moves the bound by up to some 1300 bytes either way (libxml2 2.14:
# 9 999 922 to 10 001 255). The writer keeps 1000 bytes clear, and parses what it wrote.
MAX_TAG_BYTES = 10_000_000 - 1000
# every component is unpacked, instantiated and stepped (~150 kB and a share of each step):
# three make a teleoperator, a few more a system with extra models in the loop
MAX_COMPONENTS = 16
MAX_CONNECTIONS = 1024
MAX_CONNECTORS = 1024             # declared in all components together
MAX_PARAMETERS = 4096             # parameter values bound, inline and from .ssv files together
# the compression methods zipfile decompresses in this Python (bzip2 and LZMA when it has them)
READABLE_METHODS = {zipfile.ZIP_STORED: "stored", zipfile.ZIP_DEFLATED: "deflate",
                    **({zipfile.ZIP_BZIP2: "bzip2"} if zipfile.bz2 else {}),
                    **({zipfile.ZIP_LZMA: "LZMA"} if zipfile.lzma else {})}
MAX_COLUMNS = 1024                # result columns: each is 8 bytes in every row of a block
# a result column goes between double quotes in the CSV header, which fmpy's reader splits
# on commas; the results annotation separates items by white space and column from target by "="
COLUMN_FORBIDDEN = '",='


def column_problem(name: str) -> str | None:
    """Why ``name`` cannot be a result column (None when it can): the CSV writer quotes
    names without escaping, and its reader splits the header on commas."""
    if not name:
        return "is empty"
    if name == "time":
        return "is the name of the time column"
    bad = next((ch for ch in name if ch in COLUMN_FORBIDDEN or ch.isspace() or not ch.isprintable()), None)
    if bad is not None:
        return f"holds {bad!r}, which a result CSV header cannot"
    return None


def _too_many(what: str, count: int, bound: int) -> SSPError:
    return SSPError(f"{SSD_NAME}: {count} {what}; a system may have at most {bound}")


def check_counts(root) -> None:
    """Refuse a description with more components, connections, connectors or parameter
    values than the bounds above, before anything is extracted or instantiated."""
    for tag, what, bound in ((_q("ssd", "Component"), "components", MAX_COMPONENTS),
                             (_q("ssd", "Connection"), "connections", MAX_CONNECTIONS),
                             (_q("ssd", "Connector"), "connectors", MAX_CONNECTORS),
                             (_q("ssv", "Parameter"), "parameter values", MAX_PARAMETERS)):
        count = sum(1 for _ in root.iter(tag))
        if count > bound:
            raise _too_many(what, count, bound)


# -- writing ----------------------------------------------------------------------------------

def _value_element(parent, value):
    if isinstance(value, bool):
        etree.SubElement(parent, _q("ssv", "Boolean"), value=str(value).lower())
    elif isinstance(value, int):
        etree.SubElement(parent, _q("ssv", "Integer"), value=str(value))
    elif isinstance(value, str):
        etree.SubElement(parent, _q("ssv", "String"), value=value)
    else:
        etree.SubElement(parent, _q("ssv", "Real"), value=repr(float(value)))


def _parameter_set(parent, name, parameters, prefix=""):
    ps = etree.SubElement(parent, _q("ssv", "ParameterSet"), version="1.0", name=name)
    params = etree.SubElement(ps, _q("ssv", "Parameters"))
    for key, value in parameters.items():
        p = etree.SubElement(params, _q("ssv", "Parameter"), name=prefix + key)
        _value_element(p, value)
    return ps


def _annotation(parent, prefix, **attrs):
    anns = etree.SubElement(parent, _q(prefix, "Annotations"))
    ann = etree.SubElement(anns, _q("ssc", "Annotation"), type=ANNOTATION)
    etree.SubElement(ann, _q("teleop", "Settings"), {k: str(v) for k, v in attrs.items()})
    return anns


def _oms_annotation(step):
    """OMSimulator's system annotation: a weakly coupled system of fixed step [s]."""
    ann = etree.Element(_q("ssc", "Annotation"), type="org.openmodelica")
    info = etree.SubElement(etree.SubElement(ann, _q("oms", "Annotations")), _q("oms", "SimulationInformation"))
    etree.SubElement(info, _q("oms", "FixedStepMaster"), description="oms-ma", stepSize=repr(float(step)))
    return ann


def ssd_tree(system: System, sources: dict[str, str], step: float, kinds: dict | None = None) -> etree._Element:
    """The SystemStructure.ssd of ``system``; ``sources`` maps component names to their
    FMU's path inside the archive; ``step`` is the base communication step [s]; ``kinds``
    gives a recorded variable's kind {(component, variable): kind}, "output" by default."""
    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap={k: NS[k] for k in NS},
                         name=system.name, version="1.0")
    sysel = etree.SubElement(root, _q("ssd", "System"), name=system.name)
    elements = etree.SubElement(sysel, _q("ssd", "Elements"))
    inputs = {}
    outputs = {}
    for c in system.connections:
        inputs.setdefault(c.end, []).append(c.end_var)
        outputs.setdefault(c.start, []).append(c.start_var)
    for comp, var in system.outputs.values():
        if var not in inputs.get(comp, ()):      # a connected input recorded: declared as the input it is
            outputs.setdefault(comp, []).append(var)
    for comp in system.components:
        el = etree.SubElement(elements, _q("ssd", "Component"), name=comp.name,
                              source=sources[comp.name], type=FMU_TYPE)
        conns = etree.SubElement(el, _q("ssd", "Connectors"))
        # only connected inputs: fmpy.ssp wires an unconnected input to a wrong source
        declared = [("input", name) for name in inputs.get(comp.name, [])] + [
            ((kinds or {}).get((comp.name, name), "output"), name) for name in outputs.get(comp.name, [])]
        for kind, name in dict.fromkeys(declared):
            c = etree.SubElement(conns, _q("ssd", "Connector"), name=name, kind=kind)
            etree.SubElement(c, _q("ssc", "Real"))
        if comp.parameters:
            binds = etree.SubElement(el, _q("ssd", "ParameterBindings"))
            bind = etree.SubElement(binds, _q("ssd", "ParameterBinding"))
            values = etree.SubElement(bind, _q("ssd", "ParameterValues"))
            _parameter_set(values, comp.name, comp.parameters)
        if comp.step_multiple != 1:
            _annotation(el, "ssd", stepMultiple=int(comp.step_multiple))
    # SSP 1.0: Connections, when there, holds at least one
    connections = etree.SubElement(sysel, _q("ssd", "Connections")) if system.connections else None
    for c in system.connections:
        el = etree.SubElement(connections, _q("ssd", "Connection"), startElement=c.start,
                              startConnector=c.start_var, endElement=c.end, endConnector=c.end_var)
        if c.delay:
            _annotation(el, "ssd", transportDelay=repr(float(c.delay)))
    anns = _annotation(sysel, "ssd", results=" ".join(f"{k}={comp}.{var}" for k, (comp, var) in system.outputs.items()))
    # OMSimulator takes the system's type from the first annotation only and aborts without it
    anns.insert(0, _oms_annotation(step))
    exp = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(float(system.start_time)),
                           stopTime=repr(float(system.stop_time)))
    anns = _annotation(exp, "ssd", step=repr(float(step)))
    osp = etree.SubElement(anns, _q("ssc", "Annotation"), type="com.opensimulationplatform")
    alg = etree.SubElement(osp, _q("osp", "Algorithm"))
    etree.SubElement(alg, _q("osp", "FixedStepAlgorithm"), baseStepSize=repr(float(step)))
    validate(root)
    return root


def parameters_ssv(system: System) -> etree._Element:
    """All parameter values in one set, named ``component.parameter``: what
    fmpy.ssp.simulate_ssp takes as ``parameter_set`` (it supports no String values)."""
    flat = {f"{c.name}.{k}": v for c in system.components for k, v in c.parameters.items()
            if not isinstance(v, str)}
    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": NS["ssv"]}, version="1.0", name=system.name)
    params = etree.SubElement(root, _q("ssv", "Parameters"))
    for key, value in flat.items():
        _value_element(etree.SubElement(params, _q("ssv", "Parameter"), name=key), value)
    validate(root, "SystemStructureParameterValues.xsd", SSV_NAME)
    return root


def _described(el) -> str:
    """What an element of an ssd is, for an error: a component's parameter, an annotation."""
    parameter = component = None
    for e in (el, *el.iterancestors()):
        local = etree.QName(e).localname
        if local == "Parameter" and parameter is None:
            parameter = e.get("name")
        elif local == "Component" and component is None:
            component = e.get("name")
    if parameter is not None:
        return (f"component {component!r}: " if component else "") + f"parameter {parameter!r}"
    if el.get("results") is not None:
        return "the results annotation"
    return (f"component {component!r}: " if component else "") + f"the {etree.QName(el).localname} element"


def _check_tags(root) -> None:
    """Refuse an element whose start tag, as written, is longer than the reader parses."""
    for el in root.iter(etree.Element):
        # escaping makes a character at most 6 bytes (&quot;): only long tags need measuring
        if 6 * sum(len(k) + len(v) + 4 for k, v in el.attrib.items()) < MAX_TAG_BYTES:
            continue
        size = len(etree.tostring(etree.Element(el.tag, el.attrib), encoding="UTF-8"))
        if size > MAX_TAG_BYTES:
            raise SSPError(f"{_described(el)} takes {size} bytes as written, more than the {MAX_TAG_BYTES} that "
                           "the archive's reader takes in one XML element; shorten it")


def _check_written(system: System, root) -> None:
    """What the reader would refuse in the ssd ``root``, refused before it is written."""
    check_counts(root)
    _check_tags(root)
    sysel = root.find("ssd:System", NS)
    got = _read_outputs(sysel, None, [c.name for c in system.components], SSD_NAME)
    for column, target in system.outputs.items():
        if got.get(column) != tuple(target):
            raise SSPError(f"result column {column!r} of {'.'.join(target)} would not read back from the results "
                           "annotation (white space in a name, or a '.' in a component's name)")


def _zip_method(data: bytes) -> int:
    """Deflate, unless it compresses so well that the reader would take it for a zip bomb."""
    import zlib
    if len(data) > 1 << 20 and len(data) > MAX_RATIO * len(zlib.compress(data, 6)):
        return zipfile.ZIP_STORED
    return zipfile.ZIP_DEFLATED


def write_ssp(system: System, path: str | os.PathLike, step: float = DEFAULT_STEP_SIZE) -> Path:
    """Write a self-contained .ssp archive: the ssd, every FMU under resources/, and
    resources/parameters.ssv. Written to a temporary file, read back as :class:`Package`
    reads it, and renamed into place.

    Raises
    ------
    SSPError
        For a system that :class:`Package` would refuse to read back (a limit, a result
        column, an FMU, a step that is not a positive number of seconds), one every run
        would refuse (a step of too many RK4 substeps, a side with no finite start), a
        component without an FMU, or a recorded input that no connection feeds (the archive
        declares only connected inputs); nothing is written.
    """
    if not isinstance(system, System):
        raise SSPError(f"write_ssp needs a System (sysdesc.teleop_system), not {type(system).__name__}")
    try:
        path = output_path(path, "write_ssp: the path")
    except InputError as e:
        raise SSPError(str(e)) from None
    try:
        check_system(system)
    except InputError as e:
        raise SSPError(f"{path}: not written: {e}") from None
    if isinstance(step, bool) or not isinstance(step, numbers.Real) or not (math.isfinite(step) and step > 0):
        raise SSPError(f"{path}: not written: the step must be a positive number of seconds, not {step!r}")
    try:
        # what every run of the archive would refuse (1e308 s: inf RK4 substeps; b = 1e-320)
        check_step(system, step)
        check_sides(system, step)
    except InputError as e:
        raise SSPError(f"{path}: not written: {e}") from None
    sources, seen = {}, {}
    for comp in system.components:
        if comp.fmu is None:
            # a system made for the in-process engine alone: an archive carries FMUs
            raise SSPError(f"{path}: not written: component {comp.name!r} has no FMU (give teleop_system the "
                           "FMUs: fmus.build.build_fmus())")
        key = str(Path(comp.fmu).resolve())
        if key not in seen:
            seen[key] = f"resources/{Path(comp.fmu).name}"
        sources[comp.name] = seen[key]
    if os.path.realpath(path) in seen:
        # through a link to a component's FMU: the archive would replace what it packs
        raise SSPError(f"{path}: not written: it is {os.path.realpath(path)}, the FMU of a component it packs")
    try:
        root = ssd_tree(system, sources, step, _recorded_kinds(system, seen))
        _check_written(system, root)
        ssd = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
        if len(ssd) > MAX_XML_BYTES:
            raise SSPError(f"{SSD_NAME} would be {len(ssd) / 2**20:.0f} MiB (at most {MAX_XML_BYTES >> 20} MiB)")
        # the reader's own parser: what it refuses is not written
        _parse(ssd, SSD_NAME)
        ssv = etree.tostring(parameters_ssv(system), xml_declaration=True, encoding="UTF-8", pretty_print=True)
    except SSPError as e:
        raise SSPError(f"{path}: not written: {e}") from None
    except ValueError as e:            # lxml's: a name with a control character, which XML cannot hold
        raise SSPError(f"{path}: not written: {first_line(e)}") from None
    with atomic_files(path) as (tmp,):
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr(SSD_NAME, ssd, _zip_method(ssd))
            z.writestr(SSV_NAME, ssv, _zip_method(ssv))
            for fmu, arcname in seen.items():
                z.write(fmu, arcname)
        with zipfile.ZipFile(tmp) as z:
            # an FMU file that deflates too well: the reader would take it for a zip bomb
            _check_sizes(f"{path}: not written", z.infolist())
        _read_back(tmp, path)
    return path


def _recorded_kinds(system: System, fmus: dict) -> dict:
    """{(component, variable): the connector kind} of each recorded variable that is no
    connected input, its causality in the FMU, once every FMU of ``fmus`` (path to its name
    in the archive) is checked (:func:`check_fmu`); SSPError for one an archive cannot record."""
    causalities = {}
    for fmu, arcname in fmus.items():
        causalities[fmu] = {v.name: v.causality for v in check_fmu(fmu, arcname)[1].modelVariables}
    fed = {(c.end, c.end_var) for c in system.connections}
    by_name, kinds = {c.name: c for c in system.components}, {}
    for column, (comp, var) in system.outputs.items():
        if (comp, var) in fed or comp not in by_name:
            continue                             # an input as it is, and a component refused elsewhere
        causality = causalities[str(Path(by_name[comp].fmu).resolve())].get(var)
        if causality is None:
            raise SSPError(f"result column {column!r}: the FMU of component {comp!r} has no variable {var!r}")
        if causality == "input":
            # as ssd_tree declares them: fmpy.ssp wires an unconnected input to a wrong source
            raise SSPError(f"result column {column!r} records {comp}.{var}, an input that no connection feeds; an "
                           "archive declares only the inputs that connections feed")
        if causality not in ("output", "parameter", "calculatedParameter"):
            raise SSPError(f"result column {column!r} records {comp}.{var}, {_article(causality)} {causality} "
                           "variable, which SSP declares no connector of")
        kinds[(comp, var)] = causality
    return kinds


def _read_back(tmp: str, path: Path) -> None:
    """Read the archive just written to ``tmp`` as :class:`Package` would, so that one it
    would refuse is not renamed onto ``path``: a System changed by hand after
    :func:`teleop_system` (a stop before the start, a String bound to a Real) wrote an
    archive that no run could read."""
    try:
        Package(tmp).close()
    except SSPError as e:
        text = str(e).removeprefix(f"{tmp}: ")
        raise SSPError(f"{path}: not written: {text}") from None


# -- reading ----------------------------------------------------------------------------------

def _check_entry_name(archive, name: str, target: Path) -> None:
    """Refuse a name that would land outside ``target`` (zip slip) or that no file system
    takes (too long, too deep)."""
    parts = PurePosixPath(name.replace("\\", "/")).parts
    if (len(name) > MAX_NAME_CHARACTERS or len(parts) > MAX_NAME_DEPTH
            or any(len(part.encode("utf-8", "replace")) > MAX_PART_BYTES for part in parts)):
        raise SSPError(f"{archive}: entry {name[:60]!r}… has too long or too deep a name")
    if name.startswith(("/", "\\")) or ".." in parts or (parts and ":" in parts[0]):
        raise SSPError(f"{archive}: entry {name!r} would be extracted outside the archive's folder")
    dest = (target / name).resolve()
    if not (dest == target or target in dest.parents):
        raise SSPError(f"{archive}: entry {name!r} would be extracted outside the archive's folder")


def _check_count(archive, infos) -> None:
    if len(infos) > MAX_ENTRIES:
        raise SSPError(f"{archive}: {len(infos)} entries (at most {MAX_ENTRIES})")


def _named_entries(zf: zipfile.ZipFile, where, target: Path) -> list:
    """The entries of an open zip, refused (naming ``where``) when there are too many or a
    name would land outside ``target`` or no file system takes it."""
    infos = zf.infolist()
    _check_count(where, infos)
    seen = set()
    for info in infos:
        _check_entry_name(where, info.filename, target)
        name = entry_name(info.filename)
        if name in seen:
            # zipfile reads the last of them, another tool the first: which one would run?
            raise SSPError(f"{where}: entry {name!r} is in the archive twice")
        seen.add(name)
        if info.flag_bits & 0x1:
            raise SSPError(f"{where}: entry {info.filename!r} is encrypted; an archive's entries must not be")
        if info.compress_type not in READABLE_METHODS:
            raise SSPError(f"{where}: entry {info.filename!r} is compressed by method {info.compress_type}, "
                           f"which cannot be read here ({', '.join(READABLE_METHODS.values())} can)")
    return infos


def _check_sizes(archive, infos) -> int:
    """The bytes ``infos`` take when extracted; SSPError for an entry too large or
    compressed too well, or all of them together too large."""
    total = 0
    for info in infos:
        if info.file_size > MAX_ENTRY_BYTES:
            raise SSPError(f"{archive}: entry {info.filename!r} would take {info.file_size / 2**20:.0f} MiB "
                           f"when extracted (at most {MAX_ENTRY_BYTES >> 20} MiB)")
        if info.file_size > 1 << 20 and info.file_size > MAX_RATIO * max(1, info.compress_size):
            raise SSPError(f"{archive}: entry {info.filename!r} expands {info.file_size // max(1, info.compress_size)}"
                           f" times (at most {MAX_RATIO}): refusing what looks like a zip bomb")
        total += info.file_size
    if total > MAX_TOTAL_BYTES:
        raise SSPError(f"{archive}: the entries would take {total / 2**20:.0f} MiB when extracted "
                       f"(at most {MAX_TOTAL_BYTES >> 20} MiB)")
    return total


def entry_name(name: str) -> str:
    """An archive-relative path as the zip names it: ``./resources/x.fmu`` → ``resources/x.fmu``."""
    return PurePosixPath(*[p for p in PurePosixPath(name.replace("\\", "/")).parts if p != "."]).as_posix()


def safe_extract(archive: str | os.PathLike, target: str | os.PathLike, only: Iterable[str] | None = None) -> Path:
    """Extract a zip archive into ``target``, refusing, before anything is written, any
    entry that would land outside it (absolute paths, ``..``, drive letters: zip slip), any
    name no file system takes, and entries whose size or compression ratio is out of bounds.

    Parameters
    ----------
    archive, target : path-like
    only : iterable of str, optional
        Extract only these entries (archive-relative names); all by default.

    Raises
    ------
    SSPError
        For a file that is not a zip archive, or any of the entries above.
    """
    target = Path(target).resolve()
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as e:
        raise SSPError(f"{archive}: not a zip archive (an .ssp file is one): {e}") from None
    with zf:
        infos = _named_entries(zf, archive, target)
        if only is not None:
            wanted = {entry_name(n) for n in only}
            infos = [i for i in infos if entry_name(i.filename) in wanted]
        _check_sizes(archive, infos)
        for info in infos:
            try:
                zf.extract(info, target)
            except (zipfile.BadZipFile, OSError, EOFError, zlib.error, RuntimeError, NotImplementedError) as e:
                if isinstance(e, OSError) and e.errno in UNWRITABLE:    # the archive is fine: where it unpacks is not
                    raise SSPError(f"{archive}: entry {info.filename!r} cannot be unpacked into {target} "
                                   f"({e.strerror})") from None
                raise SSPError(f"{archive}: entry {info.filename!r} cannot be extracted (damaged?): {e}") from None
    return target


# the errors of writing, not of reading: a file-size limit, a full or read-only disk
UNWRITABLE = (errno.EFBIG, errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES)


def check_fmu(path: str | os.PathLike, where: str, component: str | None = None):
    """Check an FMU before anything unpacks it, as :func:`safe_extract` checks an archive
    (fmpy's ``extract`` checks no size): its entries' names, count, sizes and compression
    ratios, its modelDescription and that it is for co-simulation.

    Parameters
    ----------
    path : path-like
        The FMU file.
    where : str
        How errors name it: its entry in the archive (``resources/MasterSide.fmu``).
    component : str, optional
        A component it is the FMU of, for the errors that say it is no FMU.

    Returns
    -------
    (int, fmpy.model_description.ModelDescription)
        The bytes its entries take when unpacked, and its model description.

    Raises
    ------
    SSPError
        One line naming ``where``.
    """
    of = f"component {component!r}: " if component else ""
    try:
        input_file(path)                   # a FIFO held the zip reader, /dev/zero filled the memory
    except InputError as e:
        raise SSPError(f"{where} is not a readable FMU ({of}{e})") from None
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as e:
        raise SSPError(f"{where} is not a readable FMU ({of}not a zip archive: {e})") from None
    with zf:
        # where it will be unpacked is not known yet: the names are checked against a stand-in
        infos = _named_entries(zf, where, Path(path).resolve().parent / ".unpacked")
        for info in infos:
            if "\\" in info.filename or ":" in info.filename:
                raise SSPError(f"{where}: entry {info.filename!r} holds a backslash or a colon, "
                               "which FMU entry names may not")
        total = _check_sizes(where, infos)
        if "modelDescription.xml" not in zf.namelist():
            raise SSPError(f"{where} is not a readable FMU ({of}it has no modelDescription.xml)")
    from fmpy import read_model_description
    try:
        md = read_model_description(str(path))
    except Exception as e:
        raise SSPError(f"{where} is not a readable FMU ({of}{' '.join(str(e).split())})") from None
    if md.coSimulation is None:
        raise SSPError(f"{where} is not a co-simulation FMU ({of}it is for model exchange only)")
    return total, md


def _referenced(ssd_root) -> set[str]:
    """The archive entries a system description refers to: FMUs and parameter files."""
    names = set()
    for el in ssd_root.iter(_q("ssd", "Component"), _q("ssd", "ParameterBinding")):
        if el.get("source"):
            names |= {_source_entry(el.get("source")), _source_entry(unquote(el.get("source")))}   # see _inside
    return names


def _read_xml(path: Path, where: str):
    """Parse an extracted XML file, refusing one whose tree would not fit in reason."""
    size = path.stat().st_size
    if size > MAX_XML_BYTES:
        raise SSPError(f"{where}: {size / 2**20:.0f} MiB of XML (at most {MAX_XML_BYTES >> 20} MiB)")
    return _parse(path.read_bytes(), where)


def _parse(data: bytes, where: str):
    try:
        return etree.fromstring(data)
    except etree.XMLSyntaxError as e:
        raise SSPError(f"{where}: not well-formed XML: {e}") from None


SETTINGS = {"Component": "stepMultiple", "Connection": "transportDelay", "System": "results",
            "DefaultExperiment": "step"}      # the one setting of this project's annotation on each element


def _settings(element):
    found = element.findall("ssd:Annotations/ssc:Annotation[@type='org.ipc-teleop']/teleop:Settings", NS)
    named = " ".join(filter(None, (etree.QName(element).localname, element.get("name"))))
    if len(found) > 1:
        raise SSPError(f"{SSD_NAME}: {named} has {len(found)} {ANNOTATION} settings; which one would hold?")
    settings = dict(found[0].attrib) if found else {}
    known = SETTINGS[etree.QName(element).localname]
    for name in settings:
        if name != known:
            # a misspelt stepMultiple ran at a multiple of 1
            raise SSPError(f"{SSD_NAME}: {named}: the {ANNOTATION} setting {name!r} is not one this project "
                           f"reads; on a {etree.QName(element).localname} it reads {known!r}")
    return settings


def _check_settings_placed(root) -> None:
    """SSPError for an annotation of type org.ipc-teleop holding anything but this project's
    settings (a misspelt teleop:Setting ran as if absent), for settings in an annotation of
    another type, and for settings where they are not read (a stepMultiple on a connection
    ran at a multiple of 1): each belongs to an element of :data:`SETTINGS`."""
    for annotation in root.iter(_q("ssc", "Annotation")):
        for el in annotation.iterchildren(etree.Element) if annotation.get("type") == ANNOTATION else ():
            if el.tag != _q("teleop", "Settings"):
                raise SSPError(f"{SSD_NAME}: {_owner(annotation)}: its {ANNOTATION} annotation holds "
                               f"{_element_named(el)}; it holds this project's settings, element 'Settings' "
                               f"of namespace {NS['teleop']!r}")
    for el in root.iter(_q("teleop", "Settings")):
        annotation = el.getparent()
        if etree.QName(annotation).localname != "Annotation" or annotation.get("type") != ANNOTATION:
            outer = next(el.iterancestors(_q("ssc", "Annotation")), None)
            inside = (f"inside an annotation of type {outer.get('type')!r}, not {ANNOTATION!r}," if outer is not None
                      else "outside any annotation")
            raise SSPError(f"{SSD_NAME}: {_owner(outer if outer is not None else el)}: {ANNOTATION} settings "
                           f"{inside} are not read here; they go alone in an annotation of type {ANNOTATION!r}")
        owner = annotation.getparent().getparent() if annotation.getparent() is not None else None
        where = etree.QName(owner).localname if owner is not None else "the document"
        if owner is None or where not in SETTINGS:
            raise SSPError(f"{SSD_NAME}: {ANNOTATION} settings on {_article(where)} {where} are not read here; "
                           f"they go on a {', a '.join(SETTINGS)}")


def _owner(el) -> str:
    """The ssd element that an annotation (or what holds it) is of, as errors name it: its kind
    and name, a connection by its ends."""
    owner = next((e for e in el.iterancestors() if etree.QName(e).localname != "Annotations"
                  and etree.QName(e).namespace == NS["ssd"]), el)
    kind = etree.QName(owner).localname
    if kind == "Connection":
        return (f"connection {owner.get('startElement')}.{owner.get('startConnector')} -> "
                f"{owner.get('endElement')}.{owner.get('endConnector')}")
    return " ".join(filter(None, (kind, owner.get("name"))))


def _read_parameter_set(ps, where, details=None):
    """{name: value} of an ssv:ParameterSet, each typed as its element says; ``details``, when
    given, gets {name: (element, unit or None, the unit's ssc:Unit or None)}."""
    out = {}
    for p in ps.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        value = next(p.iterchildren(etree.Element), None)          # not a comment
        if value is None:
            raise SSPError(f"{where}: parameter {name!r} has no value")
        if name in out:
            raise SSPError(f"{where}: parameter {name!r} is given twice in one parameter set")
        kind, text = etree.QName(value).localname, value.get("value")
        try:
            # an Enumeration's value is the name of its item (SSV 1.0), not a number
            out[name] = (_double(text) if kind == "Real" else _int(text) if kind == "Integer"
                         else text.lower() in ("true", "1") if kind == "Boolean" else text)
        except (TypeError, ValueError):
            raise SSPError(f"{where}: parameter {name!r}: {text!r} is not {_article(kind)} {kind}") from None
        if details is not None:
            details[name] = (kind, value.get("unit"), _unit_defined(ps, value.get("unit")))
    return out


# the lexical forms of XML Schema's double and int (Python's float and int also take "1_000")
_DOUBLE = re.compile(r"\s*([+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?|[+-]?INF|NaN)\s*")
_INT = re.compile(r"\s*[+-]?\d+\s*")


def _double(text) -> float:
    if not isinstance(text, str) or not _DOUBLE.fullmatch(text):
        raise ValueError(text)
    return float(text.replace("INF", "inf"))


def _int(text) -> int:
    if not isinstance(text, str) or not _INT.fullmatch(text):
        raise ValueError(text)
    return int(text)


def _number(text, what, where):
    try:
        v = _double(text)
    except (TypeError, ValueError):
        raise SSPError(f"{where}: {what} {text!r} is not a number") from None
    if not math.isfinite(v):
        raise SSPError(f"{where}: {what} {text!r} is not finite")
    return v


class Package:
    """An .ssp archive extracted into a temporary folder, removed by :meth:`close` (or, for
    one never closed, when it is collected or at the interpreter's exit).

    Attributes
    ----------
    system : System
        The archive's system as :func:`read_ssd` reads it; its components' FMUs are files
        in the extracted folder, there until :meth:`close`.
    step : float or None
        The base communication step [s] the archive gives, None when it gives none.
    stop_time_given : bool
        Whether the archive gives its stop time; without one the system stops at 1 s, as
        fmpy.ssp takes it (SSP gives no default).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = as_path(path, "an archive")
        try:
            input_file(self.path)
        except InputError as e:
            raise SSPError(str(e)) from None          # a folder, a FIFO: not "no such file"
        folder, fd = held_folder("teleop_ssp_")
        self.folder = Path(folder)
        # a Package made without `with` and dropped kept its copy of every FMU on the disk
        self._remove = weakref.finalize(self, release_folder, folder, fd)
        try:
            # the description first: only what it refers to is extracted after it
            safe_extract(self.path, self.folder, only=[SSD_NAME])
            ssd, copy, root = self.folder / SSD_NAME, None, None
            if ssd.is_file():
                root = _read_xml(ssd, SSD_NAME)
                check_counts(root)
                validate(root)
                referenced = _referenced(root)
                safe_extract(self.path, self.folder, only=referenced | {SSV_NAME})
                copy = self.folder / SSV_NAME if entry_name(SSV_NAME) not in map(entry_name, referenced) else None
            self.system, self.step = read_ssd(self.folder, root)
            self.stop_time_given = root.find("ssd:DefaultExperiment[@stopTime]", NS) is not None
            del root                                   # a 32 MiB ssd takes twenty times that parsed
            if copy is not None and copy.is_file():
                check_ssv_copy(copy, self.system)
        except SSPError as e:
            self.close()
            text = str(e)
            raise SSPError(text if text.startswith(str(self.path)) else f"{self.path}: {text}") from None
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Remove the extracted folder (again: nothing)."""
        self._remove()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def check_ssv_copy(path: Path, system: System) -> None:
    """Refuse an archive whose unreferenced ``resources/parameters.ssv`` (the copy of the
    bindings written for fmpy, :func:`parameters_ssv`) disagrees with the ssd's bindings.

    This project and libcosim run the bindings, fmpy the copy: an archive edited in one
    place only would run differently in each, so it runs nowhere until both agree. A String
    the copy leaves out (fmpy reads none) is not compared; one it holds is.

    Raises
    ------
    SSPError
        Naming the first parameter whose values differ, or that only one of the two sets.
    """
    root = _read_xml(path, SSV_NAME)
    if etree.QName(root).localname != "ParameterSet":
        return                                         # not a copy of the bindings: none of ours
    validate(root, "SystemStructureParameterValues.xsd", SSV_NAME)
    copy = _read_parameter_set(root, SSV_NAME)
    bound = {f"{c.name}.{k}": v for c in system.components for k, v in c.parameters.items()}
    for name in sorted(set(copy) | set(bound)):
        if name in bound and name in copy and _same_value(bound[name], copy[name]):
            continue
        if name not in copy and isinstance(bound[name], str):
            continue                                   # left out of the copy: fmpy reads no String
        ssd = repr(bound[name]) if name in bound else "nothing"
        ssv = repr(copy[name]) if name in copy else "nothing"
        raise SSPError(f"{SSV_NAME} sets {name} to {ssv} and {SSD_NAME} binds {ssd}: this project runs "
                       f"the ssd's bindings, fmpy the .ssv; edit both alike, or write the archive again "
                       f"with teleop ssp")


def _same_value(a, b) -> bool:
    """Whether two parameter values read from SSP agree (a Real 1.0 and an Integer 1 do)."""
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    return float(a) == float(b) or (math.isnan(float(a)) and math.isnan(float(b)))


def read_ssd(folder: str | os.PathLike, root=None) -> tuple[System, float | None]:
    """Read ``SystemStructure.ssd`` of an extracted archive.

    Parameters
    ----------
    folder : str or os.PathLike
        The folder the archive was extracted into.
    root : lxml element, optional
        The file's tree, when the caller has parsed, counted and validated it already.

    Returns
    -------
    (System, float or None)
        The system and its base step [s] (None when the file gives none).

    Raises
    ------
    SSPError
        For a file that breaks the schema, a component whose FMU is not in the archive or
        is no FMU, a connection that does not join declared connectors of matching types,
        result columns that a result CSV cannot hold, more than the limits allow (module
        constants ``MAX_*``).
    """
    folder = Path(folder)
    ssd_file = folder / SSD_NAME
    if not ssd_file.is_file():
        raise SSPError(f"the archive has no {SSD_NAME} at its root")
    if root is None:
        root = _read_xml(ssd_file, SSD_NAME)
        check_counts(root)
        validate(root)
    sysel = root.find("ssd:System", NS)
    _check_supported(sysel)
    _check_settings_placed(root)
    components, connectors, read = [], {}, _Reading(folder)
    for el in sysel.findall("ssd:Elements/ssd:Component", NS):
        comp, declared = _read_component(el, read, SSD_NAME)
        components.append(comp)
        connectors.update(declared)
    read.check_total()
    names = [c.name for c in components]
    if len(set(names)) != len(names):
        raise SSPError(f"{SSD_NAME}: two components share a name")
    connections = [_read_connection(el, names, connectors, SSD_NAME)
                   for el in sysel.findall("ssd:Connections/ssd:Connection", NS)]
    _check_one_source_per_input(connections, SSD_NAME)
    outputs = _read_outputs(sysel, connectors, names, SSD_NAME)
    start, stop, step = _read_experiment(root.find("ssd:DefaultExperiment", NS), SSD_NAME, sysel)
    return System(components, connections, outputs, start, stop, sysel.get("name") or root.get("name")), step


def _check_supported(sysel) -> None:
    """SSPError for what the SSP standard lets a system say and this reader would otherwise
    ignore, running other values than the archive means: elements other than FMU components
    (a nested system, a signal dictionary), a connection's transformation of its value."""
    if sysel.find("ssd:ParameterBindings/ssd:ParameterBinding", NS) is not None:
        raise SSPError(f"{SSD_NAME}: the system {sysel.get('name')!r} has parameter bindings of its own, which are "
                       "not applied here; bind the values on each component")
    for el in sysel.findall("ssd:Elements/*", NS):
        if etree.QName(el).localname != "Component":
            raise SSPError(f"{SSD_NAME}: element {el.get('name')!r} is a {etree.QName(el).localname}; only FMU "
                           "components run here (no nested systems or signal dictionaries)")
    for el in sysel.findall("ssd:Connections/ssd:Connection", NS):
        for t in el.iterchildren(etree.Element):
            if etree.QName(t).namespace == NS["ssc"]:
                raise SSPError(f"{SSD_NAME}: connection {el.get('startElement')}.{el.get('startConnector')} -> "
                               f"{el.get('endElement')}.{el.get('endConnector')} has a "
                               f"{etree.QName(t).localname}, which is not applied here")


class _Reading:
    """What reading one description has looked at so far: each distinct file once (an FMU
    checked, an .ssv parsed), the bytes they take unpacked, the parameter values read."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.fmus, self.ssvs, self.units = {}, {}, {}
        self.bytes = 0
        self.parameters = 0

    def fmu(self, path: Path, source: str, component: str) -> dict:
        """The FMU's variables by name, once it is checked (:func:`check_fmu`)."""
        if path not in self.fmus:
            unpacked, md = check_fmu(path, entry_name(source), component)
            self.fmus[path] = {v.name: v for v in md.modelVariables}
            self.units[path] = {u.name: u.baseUnit for u in md.unitDefinitions}
            # the FMU's file, and its own entries once the orchestrator unpacks it
            self.bytes += path.stat().st_size + unpacked
        return self.fmus[path]

    def ssv(self, path: Path, source: str):
        if path not in self.ssvs:
            root = _read_xml(path, source)
            validate(root, "SystemStructureParameterValues.xsd", source)
            self.ssvs[path] = root
            self.bytes += path.stat().st_size
        return self.ssvs[path]

    def count_parameters(self, n: int) -> None:
        self.parameters += n
        if self.parameters > MAX_PARAMETERS:
            raise SSPError(f"{SSD_NAME}: more than {MAX_PARAMETERS} parameter values bound, inline and "
                           f"from parameter files together; a system may have at most {MAX_PARAMETERS}")

    def check_total(self) -> None:
        if self.bytes > MAX_TOTAL_BYTES:
            raise SSPError(f"the FMUs and parameter files, the FMUs' own entries unpacked, would take "
                           f"{self.bytes / 2**20:.0f} MiB (at most {MAX_TOTAL_BYTES >> 20} MiB)")


CONNECTOR_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")     # ssc:GTypeChoice


def _read_component(el, read: _Reading, where: str):
    """A Component and its declared connectors {(component, connector): (kind, type)}."""
    name, source = el.get("name"), el.get("source")
    if el.get("type", FMU_TYPE) != FMU_TYPE:
        raise SSPError(f"{where}: component {name!r} is of type {el.get('type')!r}; only FMUs run here")
    if el.get("implementation", "any") not in ("any", "CoSimulation"):
        raise SSPError(f"{where}: component {name!r} asks for its {el.get('implementation')!r} implementation; "
                       "the FMUs run here as co-simulation (implementation 'any' or 'CoSimulation')")
    fmu = _inside(read.folder, source, where, f"component {name!r}: {source!r} is not in the archive")
    variables = read.fmu(fmu, source, name)
    params, given = {}, {}
    for binding in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        params.update(_read_binding(binding, read, name, where, given))
    for param, (kind, unit, defined) in given.items():
        _check_typed(variables.get(param), kind, unit, f"{where}: component {name!r}: parameter {param!r}")
        _check_unit(defined, read.units[fmu].get(unit), f"{where}: component {name!r}: parameter {param!r}")
    multiple = _number(_settings(el).get("stepMultiple", "1"), "stepMultiple", where)
    if not (1 <= multiple <= MAX_STEP_MULTIPLE and float(multiple).is_integer()):
        raise SSPError(f"{where}: component {name!r}: stepMultiple must be a whole number from 1 to "
                       f"{MAX_STEP_MULTIPLE}, not {multiple!r}")
    connectors = _read_connectors(el, variables, read.units[fmu], where)
    return Component(name, fmu, params, int(multiple)), connectors


def _read_connectors(el, variables: dict, units: dict, where: str) -> dict:
    """The connectors that component ``el`` declares {(component, connector): (kind, type)}:
    each a variable of its FMU (``variables``, with its ``units``) of the kind its causality
    is, of its type and unit, declared once."""
    name, connectors = el.get("name"), {}
    for c in el.findall("ssd:Connectors/ssd:Connector", NS):
        what = f"{where}: component {name!r}: connector {c.get('name')!r}"
        variable, kind = variables.get(c.get("name")), c.get("kind")
        if variable is None:
            raise SSPError(f"{what} names no variable of its FMU")
        if (name, c.get("name")) in connectors:
            raise SSPError(f"{what} is declared twice")
        # the type is optional (GTypeChoice, minOccurs 0), before a geometry and annotations
        t = next((e for e in c.iterchildren(etree.Element)
                  if etree.QName(e).namespace == NS["ssc"] and etree.QName(e).localname in CONNECTOR_TYPES), None)
        if t is not None:
            _check_typed(variable, etree.QName(t).localname, t.get("unit"), what)
            _check_unit(_unit_defined(el, t.get("unit")), units.get(t.get("unit")), what)
        # SSP 1.0: "For FMI 2.0 this means that the causality of the variable must match the kind"
        if variable.causality != kind:
            # the writer declared a recorded input that nothing feeds an output, before it refused it
            hint = " (an archive records outputs, parameters, and the inputs a connection feeds)" \
                if (kind, variable.causality) == ("output", "input") else ""
            raise SSPError(f"{what} is declared {_article(kind)} {kind} here and is "
                           f"{_article(variable.causality)} {variable.causality} in its FMU{hint}")
        connectors[(name, c.get("name"))] = (kind, variable.type)
    return connectors


def _check_typed(variable, kind: str, unit: str | None, what: str) -> None:
    """SSPError when a value or connector of SSP type ``kind`` in ``unit`` is not of the FMU
    variable's type, or in another unit than the variable's: this reader converts neither."""
    if variable is None:
        return                                   # an unknown name is refused where it is used
    if kind != variable.type:
        raise SSPError(f"{what} is {_article(kind)} {kind} here and {_article(variable.type)} {variable.type} in "
                       "its FMU; SSP types must match")
    declared = variable.unit or (variable.declaredType.unit if variable.declaredType is not None else None)
    if unit is not None and unit != declared:
        raise SSPError(f"{what} is in {unit!r} here and in {declared or 'no unit'!r} in its FMU; units are not "
                       "converted here: use the FMU's unit, or none")


BASE_UNIT = (("kg", 0), ("m", 0), ("s", 0), ("A", 0), ("K", 0), ("mol", 0), ("cd", 0), ("rad", 0),
             ("factor", 1), ("offset", 0))          # SSP's and FMI's, with their defaults


def _unit_defined(el, unit: str | None):
    """The ssc:Unit that defines ``unit`` for ``el``: its parameter set's Units, then the
    ssd's (for an element of the ssd); None when neither defines it."""
    if unit is None:
        return None
    root = el.getroottree().getroot()
    holders = [el] if etree.QName(el).localname == "ParameterSet" else []
    for holder in holders + ([root] if root.tag == _q("ssd", "SystemStructureDescription") else []):
        for defined in holder.iterfind("*/ssc:Unit", NS):
            if etree.QName(defined.getparent()).localname == "Units" and defined.get("name") == unit:
                return defined
    return None


def _check_unit(defined, base, what: str) -> None:
    """SSPError when the archive's definition ``defined`` (an ssc:Unit) of a unit is not its
    FMU's, ``base`` (fmpy's BaseUnit; None, as for a unit the FMU gives no base unit, is not
    compared): a value is in the unit the archive defines, and this reader converts none."""
    if defined is None or base is None:
        return
    element = defined.find("ssc:BaseUnit", NS)
    ours = tuple(float(element.get(k, default)) for k, default in BASE_UNIT)
    theirs = tuple(float(getattr(base, k)) for k, _ in BASE_UNIT)
    if ours != theirs:
        def shown(values):
            return " ".join(f"{k}={v:g}" for (k, default), v in zip(BASE_UNIT, values) if v != default) or "1"
        raise SSPError(f"{what} is in {defined.get('name')!r}, which the archive defines as {shown(ours)} and its "
                       f"FMU as {shown(theirs)}; units are not converted here: define it as the FMU does, or "
                       "leave the definition out")


def _inside(folder: Path, relative: str, where: str, message: str) -> Path:
    """The file ``relative`` names inside ``folder``; SSPError(message) when it is not there.

    ``relative`` is a URI (SSP's ``source``, RFC 3986): ``Master%20Side.fmu`` names the entry
    ``Master Side.fmu``, and its dot segments are removed (§5.2.4): ``resources/sub/../p.ssv``
    names ``resources/p.ssv``. The name as written is tried first, as fmpy, libcosim and
    OMSimulator take it, so an archive they run is read alike. A name that leaves the
    archive (``../p.ssv``, ``/p.ssv``) names nothing in it."""
    for name in dict.fromkeys((relative or "", unquote(relative or ""))):
        name = _source_entry(name)
        if name.startswith(("/", "../")) or name in ("..", "."):
            continue
        path = (folder / name).resolve()
        if folder.resolve() in path.parents and path.is_file():
            return path
    raise SSPError(f"{where}: {message}")


def _source_entry(source: str) -> str:
    """The archive entry that a ``source`` names, its dot segments removed: ``./a/b/../c`` →
    ``a/c`` (``../c`` stays, outside the archive)."""
    return posixpath.normpath(source) if source else source


def _read_binding(binding, read: _Reading, component: str, where: str, given: dict) -> dict:
    """The parameter values of one ParameterBinding: inline sets, then a referenced .ssv;
    ``given`` gets each one's SSP type and unit."""
    of = f"{where}: component {component!r}"
    if binding.find("ssd:ParameterMapping", NS) is not None:
        raise SSPError(f"{of}: a parameter mapping is not applied here; bind the values as the FMU names them")
    if binding.get("source") and binding.get("sourceBase", "SSD") != "SSD":
        raise SSPError(f"{of}: a parameter file relative to the component (sourceBase "
                       f"{binding.get('sourceBase')!r}) is not read here; give its path in the archive")
    prefix = binding.get("prefix", "")
    source = binding.get("source")
    if source and binding.find("ssd:ParameterValues", NS) is not None:
        raise SSPError(f"{of}: a parameter binding gives both a source, {source!r}, and values of its own; "
                       "SSP 1.0 leaves the source empty where the values are inline")
    if binding.get("type", SSV_TYPE) != SSV_TYPE:
        raise SSPError(f"{of}: a parameter binding of type {binding.get('type')!r} is not read here; only "
                       f"{SSV_TYPE!r} (an .ssv) is")
    sets = _inline_sets(binding, of)
    if source:
        ssv = _inside(read.folder, source, where,
                      f"component {component!r}: parameter file {source!r} is not in the archive")
        sets.append(read.ssv(ssv, source))
    params = {}
    for ps in sets:
        read.count_parameters(len(ps.findall("ssv:Parameters/ssv:Parameter", NS)))
        details = {}
        for k, v in _read_parameter_set(ps, where, details).items():
            name = prefix + k      # "prepended to all names in the parameter source" (SSP 1.0)
            params[name], given[name] = v, details[k]
    return params


def _inline_sets(binding, of: str) -> list:
    """The ssv:ParameterSet that a binding's ParameterValues holds, valid by the SSV schema
    ([] without ParameterValues); SSPError naming ``of`` for any other content."""
    values = binding.find("ssd:ParameterValues", NS)
    if values is None:
        return []
    held = list(values.iterchildren(etree.Element))
    # the ssd's schema takes any content here (xs:any, lax), so it checked none of it
    if len(held) != 1 or held[0].tag != _q("ssv", "ParameterSet"):
        found = _element_named(held[0]) if len(held) == 1 else f"{len(held) or 'no'} elements"
        raise SSPError(f"{of}: a parameter binding's ParameterValues holds {found}; SSP 1.0 has it hold one "
                       f"ssv:ParameterSet element (namespace {NS['ssv']!r})")
    validate(held[0], "SystemStructureParameterValues.xsd", f"{of}: its inline parameter set")
    return held


def _element_named(el) -> str:
    """An element as an error names it: by local name and namespace, as a prefix may mislead."""
    name = etree.QName(el)
    return f"element {name.localname!r} " + (f"of namespace {name.namespace!r}" if name.namespace
                                              else "of no namespace")


def _read_connection(el, names, connectors, where: str) -> Connection:
    a = (el.get("startElement"), el.get("startConnector"))
    b = (el.get("endElement"), el.get("endConnector"))
    label = f"{where}: connection {a[0]}.{a[1]} -> {b[0]}.{b[1]}"
    for end in (a, b):
        if end[0] is None:
            raise SSPError(f"{where}: connection {a[1]} -> {b[1]}: connections to the system's own "
                           "connectors are not supported")
        if end[0] not in names:
            raise SSPError(f"{label}: no component {end[0]!r}")
        if end not in connectors:
            raise SSPError(f"{label}: component {end[0]!r} declares no connector {end[1]!r}")
    (ka, ta), (kb, tb) = connectors[a], connectors[b]
    if ka != "output" or kb != "input":                 # no component here has a calculated parameter
        raise SSPError(f"{label} runs from {_article(ka)} {ka} to {_article(kb)} {kb}; "
                       "it must run from an output to an input")
    if ta and tb and ta != tb:
        raise SSPError(f"{label} joins {ta} to {tb}")
    delay = _number(_settings(el).get("transportDelay", "0"), "transportDelay", where)
    if delay < 0:
        raise SSPError(f"{label}: negative transport delay")
    return Connection(a[0], a[1], b[0], b[1], delay)


def _check_one_source_per_input(connections, where: str) -> None:
    fed = {}
    for c in connections:
        key = (c.end, c.end_var)
        if key in fed:
            raise SSPError(f"{where}: input {c.end}.{c.end_var} is fed twice, by {fed[key]} and by "
                           f"{c.start}.{c.start_var}")
        fed[key] = f"{c.start}.{c.start_var}"


def _article(word) -> str:
    return "an" if word and word[0].lower() in "aeiou" else "a"


def _read_outputs(sysel, connectors, names, where: str) -> dict:
    """Result column → (component, variable): the annotation's list, each a declared output
    connector (not checked for ``connectors`` None: the writer's own tree), or every output;
    each column one the result CSV can hold (:func:`column_problem`), none twice."""
    results = _settings(sysel).get("results")
    outputs = {}
    if not results:
        for (comp, var), (kind, _) in (connectors or {}).items():
            if kind == "output":
                column = f"{comp}.{var}"
                problem = column_problem(column) or ("appears twice" if column in outputs else None)
                if problem:
                    raise SSPError(f"{where}: output connector {var!r} of component {comp!r} would make "
                                   f"result column {column!r}, which {problem}")
                outputs[column] = (comp, var)
        if len(outputs) > MAX_COLUMNS:
            raise SSPError(f"{where}: {len(outputs)} output connectors, each a result column; at most "
                           f"{MAX_COLUMNS} are recorded")
        return outputs
    items = results.split()
    if len(items) > MAX_COLUMNS:
        raise SSPError(f"{where}: the results annotation names {len(items)} columns; at most {MAX_COLUMNS} are recorded")
    for item in items:
        column, eq, target = item.partition("=")
        comp, dot, var = target.partition(".")
        problem = column_problem(column) or ("appears twice" if column in outputs else None)
        if problem:
            raise SSPError(f"{where}: the results annotation: column {column!r} {problem}")
        if not (eq and dot and comp and var):
            raise SSPError(f"{where}: the results annotation: {item!r} is not COLUMN=COMPONENT.VARIABLE")
        if comp not in names:
            raise SSPError(f"{where}: the results annotation: column {column!r}: no component {comp!r}")
        if connectors is not None and (comp, var) not in connectors:
            # the ssd declares what it records: a connector removed by hand was still a column
            raise SSPError(f"{where}: the results annotation: column {column!r}: component {comp!r} declares no "
                           f"connector {var!r}")
        outputs[column] = (comp, var)
    return outputs


def _read_experiment(exp, where: str, sysel=None) -> tuple[float, float, float | None]:
    """Start and stop time and base step [s] of the DefaultExperiment (0, 1, None without one).

    The step is this project's annotation, else the OSP one libcosim reads; OMSimulator reads
    its own on the system. Where more than one is written they must agree, or each tool
    would run another step: SSPError naming them."""
    oms = sysel.find("ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/oms:Annotations/"
                     "oms:SimulationInformation/oms:FixedStepMaster", NS) if sysel is not None else None
    osp = exp.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS) if exp is not None \
        else None
    copies = {"the org.ipc-teleop step": _settings(exp).get("step") if exp is not None else None,
              "the OSP baseStepSize": osp.get("baseStepSize") if osp is not None else None,
              "the OMSimulator stepSize": oms.get("stepSize") if oms is not None else None}
    steps = {name: _number(text, name, where) for name, text in copies.items() if text is not None}
    if len(set(steps.values())) > 1:
        raise SSPError(f"{where}: the base step is written {len(steps)} times and they differ ("
                       + ", ".join(f"{name} {v:g} s" for name, v in steps.items())
                       + "): each tool would run another step; make them agree")
    step = next(iter(steps.values()), None)
    if step is not None and step <= 0:
        raise SSPError(f"{where}: the base step must be positive, not {step!r}")
    if exp is None:
        return 0.0, 1.0, step
    start = _number(exp.get("startTime", "0"), "startTime", where)
    stop = _number(exp.get("stopTime", "1"), "stopTime", where)
    if stop < start:
        raise SSPError(f"{where}: stopTime {stop:g} is before startTime {start:g}")
    return start, stop, step
