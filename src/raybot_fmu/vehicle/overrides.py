"""A vehicle file as content, and dotted-key overrides of it (parameter studies).

`read_document` reads a vehicle file (a derived file merged onto its bases) into a `VehicleDocument`: the
TOML content as plain data, its source and name, and a content hash (SHA-256 of the canonical JSON of the
merged document: equal for equal content, whatever the path). The document, not the path, is what a study
ships to its workers. `override` sets dotted keys on a copy: the first part names a section (`controller`,
`initial`, `environment`, `solver`, `actuator`, `vehicle`) or a body, joint or payload by its name, the
rest the keys inside it (`tail_root.stiffness`, `controller.speed.enabled`, `disc.hydro.lift_area`).
`spec_of` loads the result through the loader's checks (unknown keys named with a did-you-mean).
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import dataclass
from typing import Any

from ..errors import RaybotError, VehicleFileError
from ..spec import VehicleSpec
from ..tables import did_you_mean
from .loader import _document, _spec

SECTIONS = ("vehicle", "initial", "environment", "solver", "actuator", "controller")
NAMED = ("body", "joint", "payload")  # arrays of tables whose items are addressed by their name


class OverrideError(RaybotError):
    """A dotted key that names nothing in the vehicle file (or a value it cannot take)."""


@dataclass(frozen=True)
class VehicleDocument:
    data: dict
    source: str
    stem: str
    content_hash: str

    @property
    def name(self) -> str:
        return self.data.get("vehicle", {}).get("name", self.stem)


def read_document(name_or_path) -> VehicleDocument:
    """The merged TOML document of a vehicle file (a shipped name or a path), checked as a vehicle once."""
    data, source, stem = _document(name_or_path, ())
    _spec(copy.deepcopy(data), source, stem)
    digest = hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()
    return VehicleDocument(data, source, stem, digest[:16])


def _item(data: dict, head: str, key: str) -> dict:
    """The table a key's first part names: a section (created if absent) or a named body/joint/payload."""
    if head in SECTIONS:
        return data.setdefault(head, {})
    for array in NAMED:
        for item in data.get(array, []):
            if isinstance(item, dict) and item.get("name") == head:
                return item
    names = [str(i.get("name")) for a in NAMED for i in data.get(a, []) if isinstance(i, dict)]
    raise OverrideError(f"'{key}': '{head}' is neither a section ({', '.join(SECTIONS)}) nor a body, joint or "
                        f"payload of the vehicle{did_you_mean(head, [*SECTIONS, *names])}")


def override(document: VehicleDocument, overrides: dict[str, Any]) -> dict:
    """A copy of the document's data with each dotted key set to its value."""
    data = copy.deepcopy(document.data)
    for key, value in overrides.items():
        parts = key.split(".")
        if len(parts) < 2 or not all(parts):
            raise OverrideError(f"'{key}': a vehicle-file key has a section, body, joint or payload name, a dot and "
                                "a key (e.g. tail_root.stiffness, controller.frequency)")
        table = _item(data, parts[0], key)
        for part in parts[1:-1]:
            table = table.setdefault(part, {})
            if not isinstance(table, dict):
                raise OverrideError(f"'{key}': '{part}' is a value, not a table")
        table[parts[-1]] = value
    return data


def spec_of(document: VehicleDocument, overrides: dict[str, Any]) -> VehicleSpec:
    """The vehicle of the document with the overrides, through the loader's checks."""
    return _spec(override(document, overrides), document.source, document.stem)


def check_keys(document: VehicleDocument, overrides: dict[str, Any]) -> None:
    """Refuse a key the vehicle file does not know (one line, with a did-you-mean); a key it knows with a value
    it refuses passes here (that run fails alone, as a row of the study)."""
    for key, value in overrides.items():
        try:
            spec_of(document, {key: value})
        except VehicleFileError as error:
            if error.message.startswith("unknown key"):
                raise OverrideError(f"'{key}': {error}") from None
