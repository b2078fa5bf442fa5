"""The core's run options, read from the one table that also generates the Fortran options type.

``core_options.toml`` (next to this module) declares every field of the core's ``options_t``:
type, default, range or choices, unit, doc line, and where its value comes from. The build step
(tools/gen_core.py) writes the Fortran module from it; this module gives Python the same facts:

- the choice codes the binding passes (``codes("kernel")``);
- the range, choices and doc line of each case parameter that is a core option
  (``config_meta("physics.alpha")``, used by sphysics_rough.model.config);
- the resolved option values of a case (``resolve``): each option from its case parameter or its
  rule, then the numerics profile's values, then the case's ``[core]`` overrides, every value
  checked against its declared range before the core sees it.

No import of sphysics_rough.model.config at module level: the configuration imports this module.
"""
from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

from ..errors import ConfigError

KAPPA = 0.41    # von Karman's constant, as in the core (sph_turbulence)

TABLE = Path(__file__).resolve().parent / "core_options.toml"
#: the core's array length of per-axis options (sph_kinds max_dim)
MAX_DIM = 3
_RELATIVE = re.compile(r"^\s*(?:([0-9.eE+-]+)\s*\*\s*)?([a-z_][a-z0-9_]*)\s*$")
_HUGE = sys.float_info.max


@dataclass(frozen=True)
class CoreOption:
    """One field of the core's options_t, as declared in core_options.toml."""

    name: str
    type: str                      # int | real | flag | choice
    default: Any
    size: int | None = None        # arrays: the number of components
    lo: Any = None                 # a number, or "<number>*<option>" / "<option>"
    hi: Any = None
    lo_open: bool = False
    hi_open: bool = False
    choices: dict | None = None    # choice: name -> code
    prefix: str = ""
    field: str | None = None       # the case parameter that is this option
    value: str | None = None       # a CaseConfig attribute path or a DERIVED rule
    unit: str = ""
    doc: str = ""

    @property
    def core_default(self):
        """The default as the core holds it (a choice's code, +-huge as floats)."""
        d = self.default
        if self.type == "choice":
            d = self.choices[d]
        elif d == "huge":
            d = _HUGE
        elif d == "-huge":
            d = -_HUGE
        return [d] * self.size if self.size else d

    def bound(self, which: str, values: dict) -> float | None:
        """The lower or upper bound, a relative one evaluated with the other options' ``values``."""
        b = self.lo if which == "lo" else self.hi
        if isinstance(b, str):
            factor, other = _RELATIVE.match(b).groups()
            return (1.0 if factor is None else float(factor)) * float(values[other])
        return b

    def rule(self, values: dict) -> str:
        """The allowed values in words, as the error messages give them (relative bounds evaluated
        with the other options' ``values``)."""
        if self.type == "choice":
            return "one of " + ", ".join(f"{c} ({code})" for c, code in self.choices.items())
        if self.type == "flag":
            return "0 or 1"
        lo, hi = self.bound("lo", values), self.bound("hi", values)
        left = "(" if self.lo_open or lo is None else "["
        right = ")" if self.hi_open or hi is None else "]"
        text = f"in {left}{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}{right}"
        return text + (f" {self.unit}" if self.unit else "")

    def check_type(self, value, where: str, *, partial: bool = False) -> None:
        """ConfigError naming ``where`` unless ``value`` is of the option's kind: an integer (int,
        flag, choice) or a number, and for an array a list of ``size`` of them (``partial``: 1 to
        ``size``, the first axes of an override)."""
        if self.size:
            n_ok = isinstance(value, (list, tuple)) and (1 <= len(value) <= self.size if partial
                                                          else len(value) == self.size)
            if not n_ok:
                count = f"1 to {self.size}" if partial else f"{self.size}"
                raise ConfigError(f"{where} = {value!r} must be a list of {count} numbers"
                                  + (" (one per axis; the missing ones take the default)" if partial else ""))
        integral = self.type in ("int", "flag", "choice")
        for v in (value if self.size else [value]):
            if isinstance(v, bool) or not (isinstance(v, int) if integral else isinstance(v, (int, float))):
                raise ConfigError(f"{where} = {value!r} must be {'an integer' if integral else 'a number'}")

    def check(self, value, values: dict, where: str) -> None:
        """ConfigError naming ``where`` unless ``value`` is allowed (each component of an array)."""
        self.check_type(value, where)
        for v in (value if self.size else [value]):
            if self.type == "choice":
                ok = v in self.choices.values()
            elif self.type == "flag":
                ok = v in (0, 1)
            else:
                lo, hi = self.bound("lo", values), self.bound("hi", values)
                ok = not (isinstance(v, float) and math.isnan(v))
                ok = ok and (lo is None or (v > lo if self.lo_open else v >= lo))
                ok = ok and (hi is None or (v < hi if self.hi_open else v <= hi))
            if not ok:
                raise ConfigError(f"{where} = {value!r} is out of range: must be {self.rule(values)}")

    def padded(self, value):
        """A per-axis value given for the first axes only (a 2D domain, [1, 0] in a [core] table):
        the other axes take the default."""
        if self.size and isinstance(value, (list, tuple)) and len(value) < self.size:
            return list(value) + self.core_default[len(value):]
        return value


def _load() -> dict[str, CoreOption]:
    with open(TABLE, "rb") as fh:
        rows = tomllib.load(fh)["option"]
    out = {}
    for row in rows:
        row = dict(row)
        size = row.pop("size", None)
        opt = CoreOption(size=MAX_DIM if size == "max_dim" else size, **row)
        out[opt.name] = opt
    return out


#: every core option, in the table's (and options_t's) order
OPTIONS: dict[str, CoreOption] = _load()
#: the core option that each case parameter is
BY_FIELD: dict[str, CoreOption] = {o.field: o for o in OPTIONS.values() if o.field}


def codes(name: str) -> dict[str, int]:
    """The codes of a choice option, e.g. codes("kernel") = {"cubic": 1, "wendland": 2}."""
    return dict(OPTIONS[name].choices)


def config_meta(path: str) -> dict:
    """What the case parameter ``path`` (e.g. "physics.alpha") takes from its core option: the
    range (lo, hi, lo_open, hi_open) or the choice names, and the doc line."""
    opt = BY_FIELD[path]
    if opt.type == "choice":
        return {"choices": tuple(opt.choices), "doc": opt.doc}
    if opt.type == "flag":
        return {"doc": opt.doc}
    return {"lo": opt.lo, "hi": opt.hi, "lo_open": opt.lo_open, "hi_open": opt.hi_open, "doc": opt.doc}


# -- the rules of the derived options (core_options.toml: value = "<rule>") ------------------------
def _plain(values) -> list:
    """Python numbers (a ParticleSet holds numpy ones)."""
    return [v.item() if hasattr(v, "item") else v for v in values]


def _channel_3d(cfg) -> bool:
    """A 3D channel with side walls (not periodic across)."""
    g = cfg.geometry
    return cfg.dim == 3 and g.type in ("periodic_channel", "rough_channel") and not g.periodic_y


def _side_walls(cfg) -> bool:
    return _channel_3d(cfg) and cfg.physics.sps_side_walls


def _side_wall_faces(cfg) -> list[float]:
    """y of a 3D channel's side-wall faces; a symmetry plane is no wall (1e300)."""
    return [0.0, 1e300 if cfg.geometry.symmetry_y else cfg.geometry.width]


def _free_slip_walls(cfg) -> bool:
    return _channel_3d(cfg) and cfg.bed.side_walls == "free_slip"


def _bed_drag(cfg) -> bool:
    return cfg.geometry.type == "rough_channel" and cfg.bed.type in ("drag", "spheres+drag") and cfg.bed.drag_cd > 0


def canopy_mixing(cfg) -> tuple[float, float, float] | None:
    """The roughness layer's mixing length of case ``cfg`` (Nikora et al. 2004): (l_c, z_lo, z_hi),
    l_c = physics.sps_canopy kappa (z_crest - z_datum) from sps_canopy_depth diameters below the
    crest up to the crest; None where the case has none."""
    ph = cfg.physics
    if not (ph.viscosity == "sps_modified" and ph.sps_canopy > 0 and cfg.geometry.type == "rough_channel"
            and cfg.crest > cfg.datum):
        return None
    return (ph.sps_canopy * KAPPA * (cfg.crest - cfg.datum),
            cfg.crest - ph.sps_canopy_depth * cfg.bed.sphere_diameter, cfg.crest)


def _wall_drag(cfg) -> bool:
    return cfg.geometry.type == "rough_channel" and cfg.dim == 3 and cfg.bed.wall_drag_cd > 0


DERIVED: dict[str, Callable[[Any, Any], Any]] = {
    # (per-axis rules give dim components; the other axes take the default)
    "gravity": lambda cfg, ps: list(cfg.gravity_vector),
    "periodic": lambda cfg, ps: [int(p) for p in _plain(ps.periodic)],
    "symmetry_axis": lambda cfg, ps: int(ps.symmetry_axis),
    "domain_min": lambda cfg, ps: [float(v) for v in _plain(ps.domain_min)],
    "domain_max": lambda cfg, ps: [float(v) for v in _plain(ps.domain_max)],
    "dt_min": lambda cfg, ps: min(1e-9, 0.5 * cfg.time.dt),
    # the modified SPS's mixing length is limited by the side walls' faces at y = 0 and y = width;
    # a symmetry plane is no wall
    "sps_wall_y_lo": lambda cfg, ps: 0.0 if _side_walls(cfg) else -_HUGE,
    "sps_wall_y_hi": lambda cfg, ps: _side_wall_faces(cfg)[1] if _side_walls(cfg) else _HUGE,
    "sps_canopy_length": lambda cfg, ps: canopy_mixing(cfg)[0] if canopy_mixing(cfg) else 0.0,
    "sps_canopy_z": lambda cfg, ps: list(canopy_mixing(cfg)[1:]) if canopy_mixing(cfg) else [0.0, 0.0],
    "side_wall_slip": lambda cfg, ps: int(_free_slip_walls(cfg)),
    "side_wall_y": lambda cfg, ps: _side_wall_faces(cfg) if _free_slip_walls(cfg) else [0.0, 0.0],
    "drag_cd": lambda cfg, ps: cfg.bed.drag_cd if _bed_drag(cfg) else 0.0,
    "wall_drag_cd": lambda cfg, ps: cfg.bed.wall_drag_cd if _wall_drag(cfg) else 0.0,
    # 0: one particle spacing
    "wall_drag_thickness": lambda cfg, ps: (cfg.bed.wall_drag_thickness or cfg.geometry.dx) if _wall_drag(cfg) else 0.0,
    # hi <= lo: the lower wall only (a symmetry plane at the other side)
    "wall_drag_y": lambda cfg, ps: ([0.0, -1.0 if cfg.geometry.symmetry_y else cfg.geometry.width]
                                    if _wall_drag(cfg) else [0.0, 0.0]),
    "tensile_dp_ratio": lambda cfg, ps: cfg.geometry.dx / cfg.h if cfg.physics.tensile_correction else 0.0,
}


def _attribute(cfg, path: str):
    obj = cfg
    for part in path.split("."):
        obj = getattr(obj, part)
    return obj


def _from_case(opt: CoreOption, cfg, ps):
    """An option's value from the case: its rule, its attribute path or its case parameter."""
    if opt.value is not None:
        v = DERIVED[opt.value](cfg, ps) if opt.value in DERIVED else _attribute(cfg, opt.value)
    elif opt.field is not None:
        v = _attribute(cfg, opt.field)
    else:
        return opt.core_default
    if opt.size:
        return opt.padded(v)
    if opt.type == "choice":
        return opt.choices[v]
    if opt.type == "flag":
        return int(v)
    if opt.type == "real":
        return float(v)
    return v


def resolve(cfg, particles) -> dict[str, Any]:
    """Every core option's value for case ``cfg`` (a CaseConfig): from the case, then its numerics
    profile (sphysics_rough.model.profiles), then its [core] overrides; each value checked against
    the table. ``particles``: the case's ParticleSet (the domain and periodic axes come from it)."""
    from .profiles import profile_options

    values = {name: _from_case(opt, cfg, particles) for name, opt in OPTIONS.items()}
    profile = profile_options(cfg)
    for key in profile:   # (the [core] table's names were checked with the configuration)
        if key not in OPTIONS:
            raise ConfigError(f"physics.profile = {cfg.physics.profile!r} sets core option {key!r}, which does not exist")
    values.update(profile)
    values.update({k: OPTIONS[k].padded(v) for k, v in cfg.core.items()})
    where = {key: f"core option {key}" for key in OPTIONS}
    where.update({key: f"core option {key} (set by physics.profile = {cfg.physics.profile!r})" for key in profile})
    where.update({key: f"core.{key}" for key in cfg.core})
    for key in list(cfg.core) + [k for k in OPTIONS if k not in cfg.core]:   # the user's overrides first
        OPTIONS[key].check(values[key], values, where[key])
    return values


def check_overrides(overrides: dict) -> None:
    """The [core] table of a case: known option names and values of the option's type (the ranges
    are checked with the resolved values, in resolve)."""
    if not isinstance(overrides, dict):
        raise ConfigError(f"[core] must be a table of core option values, got {overrides!r}")
    for key, value in overrides.items():
        if key not in OPTIONS:
            raise ConfigError(f"core.{key}: no such core option: valid names are {', '.join(OPTIONS)}")
        OPTIONS[key].check_type(value, f"core.{key}", partial=True)


def apply(options, values: dict[str, Any]) -> None:
    """Sets resolved values on the binding's options object (arrays component by component)."""
    for key, value in values.items():
        if OPTIONS[key].size:
            getattr(options, key)[:] = value
        else:
            setattr(options, key, value)


__all__ = ["CoreOption", "OPTIONS", "BY_FIELD", "DERIVED", "codes", "config_meta", "resolve", "check_overrides",
           "apply", "MAX_DIM"]
