"""Every key of a case file, with what the schema knows of it: type, unit, default, allowed values,
meaning and the geometries and dimensions it applies to.

Read from the one place that declares them: the configuration's dataclass fields
(sphysics_rough.model.config, each with its range or choices and doc line) and the core's option
table (core_options.toml, the ``[core]`` overrides). The case reference (docs/reference/), the JSON
Schema for editors (sphysics_rough.model.case_json_schema) and ``sphysics-rough describe`` are
made from these entries (tools/gen_case_reference.py writes the files).

Units: a doc line names its unit in brackets, SI ("particle spacing [m]"); ``[D]`` is a length in
sphere diameters. A number without one is dimensionless and listed in DIMENSIONLESS, so that a new
key with neither fails the suite (tests/test_case_reference.py).
"""
from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from typing import Any

from . import config, core_schema, key_names

#: the sections of a case file with their dataclass, in the order of a case file
SECTIONS = {"geometry": config.GeometryConfig, "physics": config.PhysicsConfig, "time": config.TimeConfig,
            "bed": config.BedConfig, "flow": config.FlowConfig, "probes": config.ProbesConfig}

#: numeric keys whose doc line names no unit because they have none (coefficients, ratios, counts)
DIMENSIONLESS = frozenset({
    "dim", "geometry.boundary_layers",
    "physics.h_coefficient", "physics.alpha", "physics.sound_speed_coefficient", "physics.slope",
    "physics.xsph_eps", "physics.density_diffusion", "physics.shifting", "physics.sps_cs", "physics.sps_ci",
    "physics.sps_blend", "physics.sps_wake", "physics.sps_nonlinear", "physics.sps_canopy",
    "time.cfl", "time.shepard_every", "time.boundary_update_interval", "time.rho_min_ratio", "time.rho_max_ratio",
    "time.mls_every", "time.verlet_euler_every",
    "bed.layers", "bed.drag_cd", "bed.drag_fraction", "bed.wall_drag_cd",
    "flow.condition", "flow.realisation",
    "probes.surface_threshold",
})

_UNIT = re.compile(r"\[([A-Za-z][A-Za-z0-9/^ ]*)\]")

#: the top-level keys besides the sections
_TOP = {
    "name": ("case", "the case's name; it names the run folder (1-100 letters, digits and _ . + -)"),
    "description": ("", "one line on what the case is"),
    "dim": (2, "spatial dimension: 2 (the x-z plane) or 3"),
}


@dataclass(frozen=True)
class KeyEntry:
    """One key of a case file."""

    name: str                      # dotted: "geometry.dx", "core.h", "dim"
    type: str                      # string | number | integer | boolean | list | table
    default: Any
    doc: str
    unit: str = ""                 # "m", "m/s", ...; "1": dimensionless; "": not a quantity
    allowed: str = ""              # "in [0, 10]", "one of 'cubic', 'wendland'", ""
    choices: tuple | None = None
    lo: Any = None
    hi: Any = None
    lo_open: bool = False
    hi_open: bool = False
    geometries: tuple = config.GEOMETRIES
    dims: tuple = (2, 3)

    @property
    def section(self) -> str:
        return self.name.rpartition(".")[0]

    @property
    def applies(self) -> str:
        """Where the key takes effect, in words."""
        where = "all geometries" if set(self.geometries) == set(config.GEOMETRIES) else \
            "geometry.type " + " or ".join(repr(g) for g in self.geometries)
        return where + (", 3D only" if self.dims == (3,) else ", 2D and 3D")

    def line(self) -> str:
        """One line: name, type [unit], default."""
        unit = f" [{self.unit}]" if self.unit not in ("", "1") else ""
        return f"{self.name}  {self.type}{unit} = {_shown(self.default)}"

    def text(self) -> str:
        """The full entry, as ``sphysics-rough describe KEY`` prints it."""
        rows = [self.name, f"  meaning:    {self.doc}", f"  type:       {self.type}",
                f"  unit:       {_unit_words(self.unit)}", f"  default:    {_shown(self.default)}"]
        if self.allowed:
            rows.append(f"  allowed:    {self.allowed}")
        rows.append(f"  applies to: {self.applies}")
        return "\n".join(rows)


def _shown(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value) if value else "'' (empty)"
    return repr(value)


def _unit_words(unit: str) -> str:
    return {"": "-", "1": "1 (dimensionless)", "D": "D (sphere diameters)"}.get(unit, unit)


def unit_of(name: str, doc: str) -> str:
    """The unit of a key: the first bracketed unit of its doc line, "1" for a dimensionless
    number (DIMENSIONLESS), else "" (a string, a switch; a number left so is a missing unit)."""
    found = _UNIT.search(doc)
    if found:
        return found.group(1)
    return "1" if name in DIMENSIONLESS else ""


def _type_name(value, choices) -> str:
    if choices is not None or isinstance(value, str):
        return "string"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "number"
    if isinstance(value, list):
        return "list"
    return "table"


def _section_entries(section: str, cls) -> list[KeyEntry]:
    out = []
    instance = cls()
    for f in dataclasses.fields(cls):
        name, meta = f"{section}.{f.name}", f.metadata
        default = getattr(instance, f.name)
        if f.name == "gravity":
            default = [0.0, -config.GRAVITY]   # (3D: [0, 0, -9.81])
        ranged = meta.get("choices") is not None or meta.get("lo") is not None or meta.get("hi") is not None
        geometries, dims = config.applies_to(section, f.name)
        out.append(KeyEntry(
            name=name, type=_type_name(default, meta.get("choices")), default=default, doc=meta.get("doc", ""),
            unit=unit_of(name, meta.get("doc", "")), allowed=config.rule_text(meta) if ranged else "",
            choices=meta.get("choices"), lo=meta.get("lo"), hi=meta.get("hi"), lo_open=meta.get("lo_open", False),
            hi_open=meta.get("hi_open", False), geometries=geometries, dims=dims))
    return out


def _core_choices(opt) -> tuple | None:
    """The values a [core] override of a choice or flag takes: the codes, 0 and 1."""
    if opt.type == "choice":
        return tuple(opt.choices.values())
    return (0, 1) if opt.type == "flag" and not opt.size else None


def _core_entries() -> list[KeyEntry]:
    out = []
    for opt in core_schema.OPTIONS.values():
        name = f"core.{opt.name}"
        source = (f" (the case key {opt.field})" if opt.field else
                  f" (set from {opt.value})" if opt.value else " (set only by a numerics profile or here)")
        doc = f"core option, set after the numerics profile{source}: {opt.doc}"
        default = opt.core_default   # (a choice's code, +-huge as the largest float)
        kind = "number" if opt.type == "real" else "integer"
        if opt.size:
            kind = "list"
        if opt.type == "choice":
            kind = "integer"   # (a [core] override gives the choice's code)
            allowed = "one of the codes " + ", ".join(f"{code} ({c})" for c, code in opt.choices.items())
        elif opt.type == "flag":
            allowed = "0 or 1"
        else:
            lo = "-inf" if opt.lo is None else opt.lo
            hi = "inf" if opt.hi is None else opt.hi
            left = "(" if opt.lo_open or opt.lo is None else "["
            right = ")" if opt.hi_open or opt.hi is None else "]"
            allowed = f"in {left}{lo}, {hi}{right}" + (" (each component)" if opt.size else "")
        unit = opt.unit or ("1" if opt.type in ("int", "real") else "")
        out.append(KeyEntry(name=name, type=kind, default=default, doc=doc, unit=unit, allowed=allowed,
                            choices=_core_choices(opt), lo=opt.lo if isinstance(opt.lo, (int, float)) else None,
                            hi=opt.hi if isinstance(opt.hi, (int, float)) else None,
                            lo_open=opt.lo_open, hi_open=opt.hi_open))
    return out


def case_keys() -> list[KeyEntry]:
    """Every key of a case file, in the order of a case file: the top-level keys, the sections'
    keys, then the [core] options."""
    out = []
    for key, (default, doc) in _TOP.items():
        allowed = "2 or 3" if key == "dim" else ""
        out.append(KeyEntry(name=key, type=_type_name(default, None), default=default, doc=doc,
                            unit=unit_of(key, doc), allowed=allowed,
                            choices=(2, 3) if key == "dim" else None))
    for section, cls in SECTIONS.items():
        out += _section_entries(section, cls)
    return out + _core_entries()


#: the tables of a case file that hold variants rather than keys
VARIANT_TABLES = {
    "quick": "the quick (coarse, short) variant: a table of overrides, e.g. geometry = { dx = 0.01 } "
             "(`sphysics-rough run CASE --quick`)",
    "presets": "named variants, [presets.NAME], each a table of overrides as [quick] "
               "(`sphysics-rough run CASE --preset NAME`; a preset named 3d is `--dim 3`)",
}

SECTION_DOCS = {"": "The case's name, description and dimension.", "core": (
    "Overrides of the core's run options, applied after the numerics profile (an upstream case's exact h): "
    "an expert's table, the case keys set these options already.")}


def section_doc(section: str) -> str:
    """The one-line description of a section (its dataclass's first docstring line)."""
    if section in SECTION_DOCS:
        return SECTION_DOCS[section]
    return " ".join((SECTIONS[section].__doc__ or "").split("\n\n")[0].split())


def find(name: str) -> KeyEntry | None:
    """The entry of a dotted key name (or of an alias's parameter), None if there is none."""
    name = key_names.canonical(name)
    return next((e for e in case_keys() if e.name == name), None)


def nearest(name: str, n: int = 3) -> list[str]:
    """The key names nearest to ``name`` (a typo: bed.drag_c -> bed.drag_cd), best first; a bare
    key name (drag_cd) finds the dotted one (model/key_names.py)."""
    names = [e.name for e in case_keys()] + list(SECTIONS) + list(VARIANT_TABLES) + ["core"]
    return key_names.nearest(name, names, n)


__all__ = ["KeyEntry", "case_keys", "find", "nearest", "section_doc", "unit_of", "SECTIONS", "DIMENSIONLESS",
           "VARIANT_TABLES"]
