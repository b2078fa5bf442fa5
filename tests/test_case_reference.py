"""The case reference made from the schema: every key with type, unit, default, range and the
geometries it applies to; the committed page and JSON Schema up to date with the schema (a key
added without rerunning tools/gen_case_reference.py fails here); the packaged cases valid against
the JSON Schema; `sphysics-rough describe`."""
from __future__ import annotations

import dataclasses
import importlib.util
import json
from pathlib import Path

import pytest

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

from sphysics_rough import command
from sphysics_rough.model import case_keys, config, core_schema
from sphysics_rough.model.case_json_schema import case_json_schema, schema_text
from sphysics_rough.model.cases import available_cases

REPO = Path(__file__).resolve().parents[1]


def _generator():
    spec = importlib.util.spec_from_file_location("gen_case_reference", REPO / "tools" / "gen_case_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_reference_page_and_schema_are_up_to_date():
    stale = _generator().stale()
    assert not stale, (f"{[str(p.relative_to(REPO)) for p in stale]} differ from the schema: "
                       f"run python tools/gen_case_reference.py and commit the result")


def test_every_key_is_listed_once_with_type_unit_default_range_and_meaning():
    entries = case_keys.case_keys()
    names = [e.name for e in entries]
    assert len(names) == len(set(names))
    fields = {f"{s}.{f.name}" for s, cls in case_keys.SECTIONS.items() for f in dataclasses.fields(cls)}
    fields |= {f"core.{o}" for o in core_schema.OPTIONS} | {"name", "description", "dim"}
    assert set(names) == fields
    for e in entries:
        assert e.doc and e.type in ("string", "number", "integer", "boolean", "list"), e.name
        numeric = e.choices is None and (e.type in ("number", "integer")   # (not a choice's code, a switch)
                                         or (e.type == "list" and e.name != "core.periodic"))
        if numeric:   # a quantity names its unit, a dimensionless number is declared so
            assert e.unit, f"{e.name}: no unit in its doc line and not in case_keys.DIMENSIONLESS"
        if numeric and not e.name.startswith("probes."):
            assert e.allowed, f"{e.name}: no range"
        if e.type == "string" and e.name not in ("name", "description", "flow.warm_start"):
            assert e.choices, e.name
    # the dimensionless list names only real keys, and none whose doc line names a unit
    for name in case_keys.DIMENSIONLESS:
        e = case_keys.find(name)
        assert e is not None and e.unit == "1", name


def test_units_are_read_from_the_doc_lines_and_geometries_from_the_applicability_check():
    assert case_keys.find("geometry.dx").unit == "m"
    assert case_keys.find("physics.nu0").unit == "m2/s"
    assert case_keys.find("flow.u_star").unit == "m/s"
    assert case_keys.find("time.checkpoint_every").unit == "s"
    assert case_keys.find("bed.datum_below_crest").unit == "D"
    width = case_keys.find("geometry.width")
    assert width.dims == (3,) and set(width.geometries) == set(config.GEOMETRIES)
    assert case_keys.find("geometry.column_length").geometries == ("dambreak",)
    assert case_keys.find("bed.drag_cd").geometries == ("rough_channel",)
    assert set(case_keys.find("flow.realisation").geometries) == set(config.GEOMETRIES)   # any geometry
    assert case_keys.find("physics.kernel").choices == ("cubic", "wendland")


def test_packaged_cases_validate_against_the_json_schema():
    jsonschema = pytest.importorskip("jsonschema")
    schema = case_json_schema()
    jsonschema.Draft7Validator.check_schema(schema)
    validator = jsonschema.Draft7Validator(schema)
    cases = available_cases()
    assert len(cases) >= 10
    for name, path in cases.items():
        with open(path, "rb") as fh:
            errors = [f"{'/'.join(map(str, e.path))}: {e.message}" for e in validator.iter_errors(tomllib.load(fh))]
        assert not errors, (name, errors[:3])
    # and it refuses what the configuration refuses: a value out of range, an unknown choice, a typo
    bad = {"geometry": {"type": "rough_channel", "dx": 5.0}, "physics": {"kernel": "gauss"},
           "bed": {"drag_c": 1.0}, "presets": {"x": {"time": {"cfl": 0.9}}}}
    found = {"/".join(map(str, e.path)) or e.validator for e in validator.iter_errors(bad)}
    assert {"geometry/dx", "physics/kernel", "bed", "presets/x/time/cfl"} <= found
    assert list(validator.iter_errors({"name": "x"}))   # no [geometry]


def test_schema_ranges_are_the_configurations():
    jsonschema = pytest.importorskip("jsonschema")
    validator = jsonschema.Draft7Validator(case_json_schema())
    for e in case_keys.case_keys():
        section, _, key = e.name.rpartition(".")
        if section not in case_keys.SECTIONS or e.type != "number" or e.hi is None:
            continue
        above = {"geometry": {"type": "rough_channel"}}
        above.setdefault(section, {})[key] = e.hi * 2 + 1
        assert [err.path[-1] for err in validator.iter_errors(above)] == [key], e.name
        with pytest.raises(ValueError, match=e.name.replace(".", r"\.")):
            config.CaseConfig.from_dict({"geometry": {"type": "dambreak"}, section: {key: e.hi * 2 + 1}})


def _describe(capsys, *args):
    rc = command.main(["describe", *args])
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_describe_a_key_prints_its_full_entry(capsys):
    rc, out, _ = _describe(capsys, "geometry.dx")
    assert rc == 0
    for text in ("particle spacing", "type:       number", "unit:       m", "default:    0.03",
                 "allowed:    in [1e-05, 1]", "applies to: all geometries"):
        assert text in out, text
    rc, out, _ = _describe(capsys, "geometry.column_width")
    assert "applies to: geometry.type 'dambreak', 3D only" in out


def test_describe_lists_every_key_one_line_each(capsys):
    rc, out, _ = _describe(capsys)
    lines = out.splitlines()
    assert rc == 0
    keys = [ln.split()[0] for ln in lines if ln.startswith("  ")]
    assert keys == [e.name for e in case_keys.case_keys()]
    assert any(ln.startswith("[bed]") for ln in lines) and any(ln.startswith("[presets]") for ln in lines)
    rc, out, _ = _describe(capsys, "bed")
    assert rc == 0 and all(ln.split()[0].startswith("bed.") for ln in out.splitlines()[1:])


def test_describe_an_unknown_key_names_the_nearest_in_one_line(capsys):
    rc, out, err = _describe(capsys, "bed.drag_c")
    assert rc == 2 and not out
    assert len(err.strip().splitlines()) == 1 and "'bed.drag_c'" in err and "bed.drag_cd" in err
    rc, _, err = _describe(capsys, "drag_cd")   # a bare name finds the dotted key
    assert rc == 2 and "did you mean bed.drag_cd" in err


def test_describe_json_schema_is_the_committed_and_installed_file(capsys):
    rc, out, _ = _describe(capsys, "--json-schema")
    assert rc == 0 and out == schema_text()
    assert json.loads(out)["properties"]["geometry"]
    assert (REPO / "docs" / "reference" / "case.schema.json").read_text() == out
    with pytest.raises(SystemExit) as exc:   # (argparse's usage error)
        command.main(["describe", "geometry.dx", "--json-schema"])
    assert exc.value.code == 2
