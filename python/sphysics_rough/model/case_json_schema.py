"""The JSON Schema (draft-07) of a case file, for editors: completion, hover text and checks of
every key's type, range and choices while a case is written (VS Code's Even Better TOML, taplo,
or any JSON Schema validator on the parsed TOML).

Made from the case keys (sphysics_rough.model.case_keys); docs/reference/case.schema.json is its
committed copy (tools/gen_case_reference.py), also installed in the package and printed by
``sphysics-rough describe --json-schema``. The schema checks each key alone; the checks that relate
keys (a rough channel needs a slope, a 3D case a width, the acoustic time step) are the case
runner's (sphysics_rough.model.config).
"""
from __future__ import annotations

import json

from .case_keys import SECTIONS, VARIANT_TABLES, KeyEntry, case_keys, section_doc

DRAFT = "http://json-schema.org/draft-07/schema#"


def _description(e: KeyEntry) -> str:
    unit = f" [{e.unit}]" if e.unit not in ("", "1") and f"[{e.unit}]" not in e.doc else ""
    text = e.doc + unit
    parts = [text if text.endswith(".") else text + "."]
    if e.allowed:
        parts.append(f"Allowed: {e.allowed}.")
    parts.append(f"Applies to: {e.applies}.")
    return " ".join(parts)


def _number(e: KeyEntry, kind: str) -> dict:
    out = {"type": kind}
    if e.lo is not None:
        out["exclusiveMinimum" if e.lo_open else "minimum"] = e.lo
    if e.hi is not None:
        out["exclusiveMaximum" if e.hi_open else "maximum"] = e.hi
    return out


def _property(e: KeyEntry) -> dict:
    out: dict = {"description": _description(e)}
    if e.unit:
        out["x-unit"] = e.unit
    if e.choices is not None:
        out["enum"] = list(e.choices)
    elif e.type in ("number", "integer"):
        out.update(_number(e, e.type))
    elif e.type == "boolean":
        out["type"] = "boolean"
    elif e.type == "string":
        out["type"] = "string"
    elif e.name.startswith("probes."):   # positions: [x, z] / [x, y, z], or a bare x
        out.update({"type": "array", "items": {"anyOf": [{"type": "number"},
                                                          {"type": "array", "items": {"type": "number"},
                                                           "minItems": 1, "maxItems": 3}]}})
    elif e.type == "list":   # a vector of numbers (gravity; a core option per axis)
        item = _number(e, "integer" if all(isinstance(v, int) for v in e.default) and e.default else "number")
        if e.allowed == "0 or 1":
            item = {"enum": [0, 1]}
        n = len(e.default)
        out.update({"type": "array", "items": item, "minItems": 1 if e.name.startswith("core.") else 2,
                    "maxItems": max(n, 3)})
    out["default"] = e.default
    return out


def _section(name: str, entries: list[KeyEntry]) -> dict:
    return {"type": "object", "description": section_doc(name), "additionalProperties": False,
            "properties": {e.name.rpartition(".")[2]: _property(e) for e in entries}}


def case_json_schema() -> dict:
    """The schema as a dict (json.dumps of it is the file)."""
    keys = case_keys()
    top = {e.name: _property(e) for e in keys if "." not in e.name}
    definitions = {s: _section(s, [e for e in keys if e.section == s]) for s in list(SECTIONS) + ["core"]}
    sections = {s: {"$ref": f"#/definitions/{s}"} for s in definitions}
    definitions["variant"] = {
        "type": "object", "additionalProperties": False,
        "description": "a table of overrides: any top-level key and any section's keys",
        "properties": {**top, **sections}}
    properties = {**top, **sections}
    properties["geometry"] = {"allOf": [{"$ref": "#/definitions/geometry"}, {"required": ["type"]}]}
    properties["quick"] = {"$ref": "#/definitions/variant", "description": VARIANT_TABLES["quick"]}
    properties["presets"] = {"type": "object", "description": VARIANT_TABLES["presets"],
                             "additionalProperties": {"$ref": "#/definitions/variant"}}
    return {"$schema": DRAFT, "title": "sphysics_rough case file",
            "description": "A case of sphysics_rough (cases/*.toml): `sphysics-rough describe KEY` explains "
                           "a key; docs/reference/case-keys.md lists them all.",
            "type": "object", "required": ["geometry"], "additionalProperties": False,
            "properties": properties, "definitions": definitions}


def schema_text() -> str:
    """The schema file's text (two-space indent, a final newline)."""
    return json.dumps(case_json_schema(), indent=2, allow_nan=False) + "\n"


__all__ = ["case_json_schema", "schema_text", "DRAFT"]
