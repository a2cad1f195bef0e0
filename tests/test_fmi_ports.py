"""Port declarations, units, port tables and connection derivation (no FMU binaries loaded)."""

from __future__ import annotations


import pytest

import fmi_toy
from raybot_fmu.compiled import matrix_names
from raybot_fmu.fmi.build import port_docs
from raybot_fmu.fmi.component import ComponentSpec
from raybot_fmu.fmi.ports import Port, fingerprint, markdown_table, unit_exponents, vector
from raybot_fmu.fmi.ssp import Element, SspError, derive_connections


def test_units_reduce_to_si_base_exponents():
    assert unit_exponents("N.m") == {"kg": 1, "m": 2, "s": -2}
    assert unit_exponents("N.m") == unit_exponents("kg.m2/s2") == unit_exponents("J")
    assert unit_exponents("rad/s") == {"rad": 1, "s": -1} and unit_exponents("1") == {}
    with pytest.raises(ValueError, match="unknown factor 'furlong'"):
        unit_exponents("furlong/s")


def test_port_validation():
    with pytest.raises(ValueError, match="structured name"):
        Port("disc F", "input", "N", "body:disc", "force")
    with pytest.raises(ValueError, match="causality"):
        Port("x", "state", "m", "-", "x")
    with pytest.raises(ValueError, match="finite"):
        Port("x", "parameter", "m", "-", "x", float("nan"))
    assert Port("tail1.tau", "input", "N.m", "joint:tail1", "torque").variability == "continuous"


def test_vector_ports_and_table_collapse():
    ports = vector("disc.F", "input", "N", "body:disc", "force", [0, 0, 0]) + (
        Port("disc.m", "parameter", "kg", "-", "mass", 2.5),)
    assert [p.name for p in ports[:3]] == ["disc.F[1]", "disc.F[2]", "disc.F[3]"]
    table = markdown_table(ports)
    assert "| `disc.F[1..3]` | input | N | body:disc | 0, 0, 0 | force |" in table
    assert "| `disc.m` | parameter | kg | - | 2.5 | mass |" in table
    assert fingerprint(ports) != fingerprint(ports[::-1])


def test_matrix_ports_have_structured_names_and_collapse_to_one_row():
    names = matrix_names("disc.I")
    assert names == ("disc.I[1,1]", "disc.I[1,2]", "disc.I[1,3]", "disc.I[2,1]", "disc.I[2,2]", "disc.I[2,3]",
                     "disc.I[3,1]", "disc.I[3,2]", "disc.I[3,3]")
    ports = tuple(Port(n, "parameter", "kg.m2", "body:disc", "inertia", float(k)) for k, n in enumerate(names))
    assert "| `disc.I[1..3,1..3]` | parameter | kg.m2 | body:disc | 0, 1, 2, 3, 4, 5, 6, 7, 8 | inertia |" \
        in markdown_table(ports)
    gappy = markdown_table(ports[:4] + ports[5:])  # not a whole grid: one row per entry
    assert "`disc.I[2,1]`" in gappy and "`disc.I[2,3]`" in gappy and "1..3" not in gappy
    with pytest.raises(ValueError, match="structured name"):
        Port("disc.I[1,]", "parameter", "kg.m2", "body:disc", "inertia")


def test_connections_by_name_and_ambiguity():
    a = Element("a", "resources/A.fmu", (Port("y", "output", "m", "-", "y"),))
    b = Element("b", "resources/B.fmu", (Port("y", "input", "m", "-", "y"), Port("u", "input", "N", "-", "u")))
    (c,) = derive_connections([a, b])
    assert (c.start_element, c.start_connector, c.end_element, c.end_connector) == ("a", "y", "b", "y")
    with pytest.raises(SspError, match="several producers"):
        derive_connections([a, b, Element("c", "resources/C.fmu", a.ports)])


def test_port_docs_come_from_the_component(tmp_path):
    vehicle = tmp_path / "toy.toml"
    vehicle.write_text(fmi_toy.TOY_VEHICLE)
    docs = port_docs(vehicle, [ComponentSpec("plant", "ToyPlant", "fmi_toy:Plant")])
    assert "### plant (ToyPlant.fmu)" in docs and "| `mass` | parameter | kg | - | 2 |" in docs
    vehicle.write_text(fmi_toy.TOY_VEHICLE.replace("[plant]\n", "[plant]\nbogus = 1\n"))
    with pytest.raises(Exception, match="bogus.*unknown key"):
        port_docs(vehicle, [ComponentSpec("plant", "ToyPlant", "fmi_toy:Plant")])
