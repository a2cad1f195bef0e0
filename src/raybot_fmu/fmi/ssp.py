"""SSP 1.0 writing and reading: SystemStructure.ssd, the .ssv parameter set, the .ssp archive.

Connections are derived from the ports, not written by hand: an input is connected to the one
output of another component that has the same name (`disc.F[1]` out of hydro -> `disc.F[1]`
into dynamics). An input without a producer keeps its start value; two producers are an error.
An input without a producer is not listed as a connector: fmpy's `simulate_ssp` sets every input
connector to its connector value (0.0 when unconnected) before every step, which would overwrite
the start value (measured: the controller's references became 0 and the tail stopped beating).
Parameters go into one .ssv bound at system level with hierarchical names `element.port`
(SSP 1.0 hierarchical naming); each component also carries an inline binding with its own
values under bare names, because libcosim reads component-level bindings only.
XML prefixes are the conventional ssd/ssc/ssv/osp: libcosim matches tag names literally.
"""

from __future__ import annotations

import math
import re
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence
from xml.etree import ElementTree as ET

from ..errors import RaybotError, finite_number
from .ports import Port, unit_exponents

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

SSD_NAME = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
SSV_TYPE = "application/x-ssp-parameter-set"
# libcosim's fixed-step algorithm steps the components on a pool of worker threads (one per core unless the
# SSD's numWorkerThreads says otherwise); with 0 it steps them in the calling thread. The components' steps take
# microseconds, less than a thread hand-off: raybot_full's native SSP runs ~1.5x faster with 0 (docs/performance.md).
LIBCOSIM_WORKER_THREADS = 0


class SspError(RaybotError):
    """An SSP file (or a parameter set) is unusable: names the file and what is wrong."""


def _tag(qualified: str) -> str:
    prefix, _, local = qualified.partition(":")
    return f"{{{NS[prefix]}}}{local}"


def _sub(parent: ET.Element, qualified: str, **attrib: str) -> ET.Element:
    return ET.SubElement(parent, _tag(qualified), {k: v for k, v in attrib.items() if v is not None})


def _number(value: float) -> str:
    return repr(float(value))


@dataclass(frozen=True)
class Element:
    """One FMU component of the system: SSD element name, FMU path inside the .ssp, its ports."""

    name: str
    source: str  # e.g. "resources/RigidBodyDynamics.fmu"
    ports: tuple[Port, ...]


@dataclass(frozen=True)
class Connection:
    start_element: str
    start_connector: str
    end_element: str
    end_connector: str


def derive_connections(elements: Sequence[Element]) -> tuple[Connection, ...]:
    """Connect every input to the unique same-named output of another element."""
    producers: dict[str, list[str]] = {}
    for e in elements:
        for p in e.ports:
            if p.causality == "output":
                producers.setdefault(p.name, []).append(e.name)
    connections = []
    for e in elements:
        for p in e.ports:
            if p.causality != "input":
                continue
            sources = [s for s in producers.get(p.name, []) if s != e.name]
            if len(sources) > 1:
                raise SspError(f"input '{e.name}.{p.name}' has several producers: {', '.join(sources)}; "
                               "rename the outputs so each input has one")
            if sources:
                connections.append(Connection(sources[0], p.name, e.name, p.name))
    return tuple(connections)


def _parameter_set(parent: ET.Element, name: str, parameters: Sequence[tuple[str, float, str | None]]) -> ET.Element:
    """ssv:ParameterSet of (name, value, unit or None) Reals under parent."""
    ps = _sub(parent, "ssv:ParameterSet", version="1.0", name=name)
    values = _sub(ps, "ssv:Parameters")
    for label, value, unit in parameters:
        _sub(_sub(values, "ssv:Parameter", name=label), "ssv:Real", value=_number(value), unit=unit)
    return ps


def parameter_set_xml(name: str, parameters: Sequence[tuple[str, float, str | None]]) -> bytes:
    """An .ssv document of (name, value, unit or None) Reals: hierarchical names `element.variable` for a user
    parameter set applied after an .ssp's own."""
    root = ET.Element("root")
    ps = _parameter_set(root, name, parameters)
    ET.indent(ps)
    return ET.tostring(ps, encoding="UTF-8", xml_declaration=True)


def ssv_xml(name: str, elements: Sequence[Element]) -> bytes:
    """The parameter set: every parameter port as `element.port` with its start value and unit."""
    return parameter_set_xml(name, [(f"{e.name}.{p.name}", p.start, p.unit) for e in elements for p in e.ports
                                    if p.causality == "parameter"])


def ssd_xml(name: str, elements: Sequence[Element], connections: Sequence[Connection], parameter_file: str,
            start_time: float, stop_time: float, step_size: float) -> bytes:
    """SystemStructure.ssd: components with connectors, connections, bindings, units, DefaultExperiment."""
    root = ET.Element(_tag("ssd:SystemStructureDescription"), {"version": "1.0", "name": name})
    system = _sub(root, "ssd:System", name=name)
    bindings = _sub(system, "ssd:ParameterBindings")
    _sub(bindings, "ssd:ParameterBinding", type=SSV_TYPE, source=parameter_file)
    children = _sub(system, "ssd:Elements")
    fed = {(c.end_element, c.end_connector) for c in connections}
    for e in elements:
        component = _sub(children, "ssd:Component", name=e.name, type=FMU_TYPE, source=e.source)
        connectors = _sub(component, "ssd:Connectors")
        for p in e.ports:
            if p.causality == "input" and (e.name, p.name) not in fed:
                continue  # see the module docstring: an unconnected input is no connector
            _sub(_sub(connectors, "ssd:Connector", name=p.name, kind=p.causality), "ssc:Real", unit=p.unit)
        parameters = [(p.name, p.start, p.unit) for p in e.ports if p.causality == "parameter"]
        if parameters:
            inline = _sub(_sub(component, "ssd:ParameterBindings"), "ssd:ParameterBinding", type=SSV_TYPE)
            _parameter_set(_sub(inline, "ssd:ParameterValues"), e.name, parameters)
    wires = _sub(system, "ssd:Connections")
    for c in connections:
        _sub(wires, "ssd:Connection", startElement=c.start_element, startConnector=c.start_connector,
             endElement=c.end_element, endConnector=c.end_connector)
    units = _sub(root, "ssd:Units")
    for unit in sorted({p.unit for e in elements for p in e.ports}):
        _sub(_sub(units, "ssc:Unit", name=unit), "ssc:BaseUnit",
             **{base: str(power) for base, power in unit_exponents(unit).items()})
    experiment = _sub(root, "ssd:DefaultExperiment", startTime=_number(start_time), stopTime=_number(stop_time))
    annotation = _sub(_sub(experiment, "ssd:Annotations"), "ssc:Annotation", type="com.opensimulationplatform")
    _sub(_sub(annotation, "osp:Algorithm"), "osp:FixedStepAlgorithm", baseStepSize=_number(step_size),
         numWorkerThreads=str(LIBCOSIM_WORKER_THREADS))
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def ssp_documents(name: str, elements: Sequence[Element], *, start_time: float = 0.0, stop_time: float,
                  step_size: float) -> dict[str, bytes]:
    """The readable files of the .ssp: {SystemStructure.ssd: ..., resources/<name>.ssv: ...}."""
    parameter_file = f"resources/{name}.ssv"
    connections = derive_connections(elements)
    return {SSD_NAME: ssd_xml(name, elements, connections, parameter_file, start_time, stop_time, step_size),
            parameter_file: ssv_xml(name, elements)}


def write_ssp(path: Path, name: str, elements: Sequence[Element], fmus: dict[str, Path], *,
              start_time: float = 0.0, stop_time: float, step_size: float) -> Path:
    """Write the .ssp archive: SystemStructure.ssd, resources/<name>.ssv and the FMUs."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for member, data in ssp_documents(name, elements, start_time=start_time, stop_time=stop_time,
                                          step_size=step_size).items():
            z.writestr(member, data)
        for e in elements:
            z.write(fmus[e.name], e.source)
    return path


# --- reading (for our master) ---------------------------------------------------------------------
# Every problem is one SspError line "<file>: <element>: <what>". Sources are confined to the archive:
# a relative path of plain parts (no '..', '.', empty part, backslash, drive, scheme or leading '/'),
# present in the archive; nothing is extracted while reading.

# element names start hierarchical parameter names ('dynamics.bob.mass'): no dots, slashes or spaces
ELEMENT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")
ELEMENT_NAME_TEXT = "a letter or '_', then letters, digits, '_' or '-'"


@dataclass(frozen=True)
class System:
    """What our master needs from an .ssd: components, connections, parameters, default experiment."""

    name: str
    components: tuple[tuple[str, str], ...]  # (element name, source: an archive member)
    connections: tuple[Connection, ...]
    parameters: dict[str, float]  # hierarchical name -> value, from all bindings
    start_time: float
    stop_time: float | None
    step_size: float | None


def archive_member(source: str) -> str | None:
    """The archive member a `source` names, or None when it could point outside the archive."""
    if not source or "\\" in source or ":" in source or source.startswith("/"):
        return None
    parts = source.split("/")
    if any(part in ("", ".", "..") for part in parts):
        return None
    return "/".join(parts)


def _parse_xml(data: bytes, source: str, element: str) -> ET.Element:
    try:
        return ET.fromstring(data)
    except ET.ParseError as error:
        raise SspError(f"{source}: {element}: not well-formed XML ({error})") from None


def read_parameter_set(data: bytes, source: str) -> dict[str, float]:
    """The Real parameters of an .ssv document, name -> value (finite)."""
    root = _parse_xml(data, source, "ssv:ParameterSet")
    ps = root if root.tag == _tag("ssv:ParameterSet") else root.find(".//ssv:ParameterSet", NS)
    if ps is None:
        raise SspError(f"{source}: ssv:ParameterSet: missing")
    values = {}
    for p in ps.iterfind("ssv:Parameters/ssv:Parameter", NS):
        name, real = p.get("name"), p.find("ssv:Real", NS)
        where = f"{source}: parameter '{name}'"
        if not name:
            raise SspError(f"{source}: ssv:Parameter: no name")
        if real is None:
            raise SspError(f"{where}: not a Real")
        try:
            value = float(real.get("value"))
        except (TypeError, ValueError):
            raise SspError(f"{where}: value {real.get('value')!r} is not a number") from None
        if not math.isfinite(value):
            raise SspError(f"{where}: value {value} is not finite")
        values[name] = value
    return values


def _member(z: zipfile.ZipFile, path: Path, where: str, source: str | None) -> str:
    """The archive member `source` names (confined, present), for the SSD element `where`."""
    member = archive_member(source or "")
    if member is None:
        raise SspError(f"{path}: {where}: source {source!r} is not a relative path inside the archive "
                       "(no '..', no absolute path, no drive or URI scheme)")
    if member not in z.namelist():
        raise SspError(f"{path}: {where}: source '{source}' is not in the archive")
    return member


def _read_member(z: zipfile.ZipFile, path: Path, where: str, source: str | None) -> bytes:
    member = _member(z, path, where, source)
    try:
        return z.read(member)
    except (OSError, zipfile.BadZipFile, zlib.error) as error:
        raise SspError(f"{path}: {where}: source '{source}' is unreadable ({error})") from None


def _bindings(z: zipfile.ZipFile, path: Path, element: ET.Element, scope: str, where: str) -> dict[str, float]:
    """Parameters of an element's ParameterBindings (file or inline), as hierarchical names."""
    found: dict[str, float] = {}
    for b in element.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        if b.get("source") is not None:
            source = b.get("source")
            values = read_parameter_set(_read_member(z, path, f"{where} ssd:ParameterBinding", source),
                                        f"{path}:{source}")
        else:
            inline = b.find("ssd:ParameterValues", NS)
            if inline is None:
                raise SspError(f"{path}: {where} ssd:ParameterBinding: neither a source nor ssd:ParameterValues")
            values = read_parameter_set(ET.tostring(inline), f"{path}: {where}")
        found.update({scope + b.get("prefix", "") + k: v for k, v in values.items()})
    return found


def _time(element: ET.Element | None, attribute: str, path: Path, where: str) -> float | None:
    """A finite time attribute of an SSD element, None when absent."""
    text = None if element is None else element.get(attribute)
    if text is None:
        return None
    return finite_number(text, lambda why: SspError(f"{path}: {where}: {attribute} {text!r} {why}"))


def read_ssp(path: Path) -> System:
    """Parse and check an .ssp archive's SystemStructure.ssd and all its parameter bindings."""
    path = Path(path)
    try:
        z = zipfile.ZipFile(path)
    except FileNotFoundError:
        raise SspError(f"{path}: file: no such file") from None
    except (OSError, zipfile.BadZipFile) as error:
        raise SspError(f"{path}: archive: not a readable zip archive ({error})") from None
    with z:
        root = _parse_xml(_read_member(z, path, "archive", SSD_NAME), str(path), SSD_NAME)
        if root.tag != _tag("ssd:SystemStructureDescription"):
            raise SspError(f"{path}: {SSD_NAME}: the root element is {root.tag}, not ssd:SystemStructureDescription")
        system = root.find("ssd:System", NS)
        if system is None:
            raise SspError(f"{path}: {SSD_NAME}: no ssd:System element")
        components: dict[str, str] = {}
        parameters: dict[str, float] = {}
        # SSP precedence: component-level bindings first, the system level overrides them
        for i, c in enumerate(system.iterfind("ssd:Elements/ssd:Component", NS)):
            name, source = c.get("name"), c.get("source")
            where = f"component '{name}'" if name else f"component #{i + 1}"
            if not name:
                raise SspError(f"{path}: {where}: no name")
            if not ELEMENT_NAME.fullmatch(name):
                raise SspError(f"{path}: {where}: not an element name ({ELEMENT_NAME_TEXT})")
            if name in components:
                raise SspError(f"{path}: {where}: duplicate element name")
            if source is None:
                raise SspError(f"{path}: {where}: no source")
            components[name] = _member(z, path, where, source)
            parameters.update(_bindings(z, path, c, f"{name}.", where))
        if not components:
            raise SspError(f"{path}: ssd:System: no ssd:Component in ssd:Elements")
        parameters.update(_bindings(z, path, system, "", "ssd:System"))
    connections, fed = [], {}
    for c in system.iterfind("ssd:Connections/ssd:Connection", NS):
        ends = tuple(c.get(k) for k in ("startElement", "startConnector", "endElement", "endConnector"))
        where = f"connection {ends[0]}.{ends[1]} -> {ends[2]}.{ends[3]}"
        if not all(ends):
            raise SspError(f"{path}: {where}: startElement, startConnector, endElement and endConnector are required")
        for element in (ends[0], ends[2]):
            if element not in components:
                raise SspError(f"{path}: {where}: unknown element '{element}' (elements: {', '.join(components)})")
        if (ends[2], ends[3]) in fed:
            raise SspError(f"{path}: {where}: input '{ends[2]}.{ends[3]}' is already fed by {fed[ends[2], ends[3]]}")
        fed[ends[2], ends[3]] = f"{ends[0]}.{ends[1]}"
        connections.append(Connection(*ends))
    experiment = root.find("ssd:DefaultExperiment", NS)
    start = _time(experiment, "startTime", path, "ssd:DefaultExperiment")
    return System(root.get("name") or path.stem, tuple(components.items()), tuple(connections), parameters,
                  0.0 if start is None else start, _time(experiment, "stopTime", path, "ssd:DefaultExperiment"),
                  _time(root.find(".//osp:FixedStepAlgorithm", NS), "baseStepSize", path, "osp:FixedStepAlgorithm"))
