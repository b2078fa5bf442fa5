"""Case configuration: validated dataclasses loaded from TOML files in ``cases/``.

Every field declares its allowed range or choices once (``_field``); ``validate`` checks
them all and raises ``ValueError`` naming the parameter, the value and the allowed range,
before any computation starts.

Axis convention (stated once, used everywhere): x is streamwise; the last axis is
vertical (z) with gravity along -z when the bed is level; in 3D the middle axis is
spanwise (y). A 2D run is the (x, z) plane.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

from . import core_schema, key_names
from ..errors import ConfigError, shown_name
from .axes import AXIS_NAMES
from .constants import C_ROUGH, KAPPA
from .probe_kinds import PROBE_KINDS

GRAVITY = 9.81
#: the largest run the validation accepts (fluid particles; memory is about 1 kB per particle in 3D)
MAX_PARTICLES = 5e7
#: the largest CFL number of the synchronised Verlet step (stability edges, docs/performance.md)
VERLET_SYNC_MAX_CFL = 0.25
#: c0 must be at least this multiple of the largest initial speed of a rough channel (Mach <= 0.1)
MACH_FACTOR = 10.0

# the choices that are core options come from the option table (core_options.toml)
KERNELS = tuple(core_schema.codes("kernel"))
VISCOSITIES = tuple(core_schema.codes("viscosity"))
INTEGRATORS = tuple(core_schema.codes("integrator"))
PROFILES = ("default", "sphysics-2.2")
GEOMETRIES = ("box_tank", "dambreak", "periodic_channel", "rough_channel")
BEDS = ("flat", "drag", "spheres", "spheres+drag")
INITIAL = ("rest", "log_law")
LATTICES = ("sc", "bcc")


def _field(default, *, lo=None, hi=None, lo_open=False, hi_open=False, choices=None, doc=""):
    """A dataclass field with its allowed range (lo/hi) or allowed choices."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "choices": choices, "doc": doc}
    if isinstance(default, list):
        return field(default_factory=lambda d=default: list(d), metadata=meta)
    return field(default=default, metadata=meta)


def _core_field(path: str, default, doc: str | None = None):
    """A case parameter that is a core option: its range or choices and its doc line come from
    the option table (core_options.toml), so that the configuration and the core allow the same
    values; ``default`` is the case's default."""
    meta = core_schema.config_meta(path)
    if doc is not None:
        meta["doc"] = doc
    return _field(default, **meta)


def _rule(meta) -> str:
    if meta["choices"] is not None:
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta["lo"], meta["hi"]
    left = "(" if meta["lo_open"] else "["
    right = ")" if meta["hi_open"] else "]"
    def show(v):   # an integer bound as an integer (2147483647, not 2.14748e+09)
        return str(v) if isinstance(v, int) and not isinstance(v, bool) else f"{v:g}"
    lo_s = "-inf" if lo is None else show(lo)
    hi_s = "inf" if hi is None else show(hi)
    if lo is None:
        left = "("
    if hi is None:
        right = ")"
    return f"in {left}{lo_s}, {hi_s}{right}"


def rule_text(meta: dict) -> str:
    """The allowed values of a field (its metadata) in words, as the error messages give them:
    "in [0, 10]", "in (0, 1000]", "one of 'cubic', 'wendland'"."""
    return _rule(meta)


def _check_value(name: str, value, meta) -> None:
    rule = _rule(meta)
    if meta["choices"] is not None:
        if value not in meta["choices"]:
            raise ConfigError(f"{name} = {value!r} is not allowed: must be {rule}")
        return
    values = value if isinstance(value, (list, tuple)) else [value]
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{name} = {value!r} must be a number {rule}")
        if not math.isfinite(v):
            raise ConfigError(f"{name} = {value!r} must be finite, {rule}")
        lo, hi = meta["lo"], meta["hi"]
        bad = (lo is not None and (v < lo or (meta["lo_open"] and v == lo))) or (
            hi is not None and (v > hi or (meta["hi_open"] and v == hi)))
        if bad:
            raise ConfigError(f"{name} = {value!r} is out of range: must be {rule}")


def _check_type(name: str, value, default) -> None:
    """A value of the kind of the field's default: TOML's true/false for a switch (not "false"),
    an integer for a count (not 2.0 or [2]), a number, a string, a list."""
    if isinstance(default, bool):
        ok, want = isinstance(value, bool), "true or false (a TOML boolean, without quotes)"
    elif isinstance(default, int):
        ok, want = isinstance(value, int) and not isinstance(value, bool), "an integer"
    elif isinstance(default, float):
        ok, want = isinstance(value, (int, float)) and not isinstance(value, bool), "a number"
    elif isinstance(default, str):
        ok, want = isinstance(value, str), "a string"
    elif isinstance(default, list):
        ok, want = isinstance(value, list), "a list"
    else:
        ok, want = True, ""
    if not ok:
        raise ConfigError(f"{name} = {value!r} must be {want}")


class _Section:
    """Common validation of the declared ranges of a config section."""

    _section = ""

    def validate_fields(self) -> None:
        for f in dataclasses.fields(self):
            name, value = f"{self._section}.{f.name}", getattr(self, f.name)
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            if f.metadata.get("choices") is None:   # (a choice names its allowed values itself)
                _check_type(name, value, default)
            if f.metadata.get("lo") is None and f.metadata.get("hi") is None and f.metadata.get("choices") is None:
                continue
            _check_value(name, value, f.metadata)

    @classmethod
    def from_dict(cls, data: dict, where: str):
        if not isinstance(data, dict):
            raise ConfigError(f"[{where}] must be a table, got {data!r}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted((k for k in data if k not in names), key=str)
        if unknown:
            hint = key_names.did_you_mean(f"{where}.{unknown[0]}", [f"{where}.{n}" for n in names]) \
                if len(unknown) == 1 and isinstance(unknown[0], str) else ""
            raise ConfigError(f"unknown parameter(s) {', '.join(shown_name(f'{where}.{u}') for u in unknown)}: "
                             f"{hint}valid names in [{where}] are {', '.join(sorted(names))}")
        return cls(**data)


@dataclass
class GeometryConfig(_Section):
    """The scene: which generator, its sizes [m] and the particle spacing."""

    _section = "geometry"
    type: str = _field("dambreak", choices=GEOMETRIES, doc="generator")
    dx: float = _core_field("geometry.dx", 0.03)
    lattice: str = _field("sc", choices=LATTICES, doc="sc: simple cubic; bcc: body-centred (as upstream Case1)")
    boundary_layers: int = _field(3, lo=1, hi=10, doc="layers of dynamic boundary particles")
    length: float = _field(4.0, lo=0.0, hi=1e3, lo_open=True, doc="tank or reach length along x [m]")
    width: float = _field(0.0, lo=0.0, hi=1e3, doc="tank or channel width along y (3D only) [m]")
    height: float = _field(4.0, lo=0.0, hi=1e3, lo_open=True, doc="height of the tank walls [m]")
    fill_depth: float = _field(2.0, lo=0.0, hi=1e3, lo_open=True, doc="still-water depth / column height [m]")
    column_length: float = _field(1.0, lo=0.0, hi=1e3, lo_open=True, doc="dam-break column length [m]")
    column_width: float = _field(0.0, lo=0.0, hi=1e3, doc="dam-break column width along y (3D) [m]")
    top_wall: bool = _field(False, doc="periodic channel: a wall at z = fill_depth (closed duct)")
    periodic_y: bool = _field(False, doc="periodic channel (3D): periodic along y instead of side walls")
    symmetry_y: bool = _field(False, doc="periodic channel (3D): half width, symmetry plane at y = width/2")
    headroom: float = _field(0.0, lo=0.0, hi=1e3, doc="extra domain height above the walls [m]")


@dataclass
class PhysicsConfig(_Section):
    """Kernel, equation of state, viscosity and body force."""

    _section = "physics"
    kernel: str = _core_field("physics.kernel", "wendland")
    # below 0.7 a 2D lattice has 4 neighbours and the kernel gradient sum is off by > 3 % (docs/stability.md)
    h_coefficient: float = _field(0.92, lo=0.7, hi=1.5, doc="h = coefficient * sqrt(dim) * dx (upstream)")
    viscosity: str = _core_field("physics.viscosity", "artificial")
    alpha: float = _core_field("physics.alpha", 0.3)
    nu0: float = _core_field("physics.nu0", 1.0e-6)
    rho0: float = _core_field("physics.rho0", 1000.0)
    sound_speed_coefficient: float = _field(10.0, lo=2.0, hi=500.0,
                                            doc="c0 = coefficient * sqrt(g * h_swl)")
    c0: float = _field(0.0, lo=0.0, hi=1e5, doc="speed of sound [m/s]; 0: from the coefficient")
    h_swl: float = _field(0.0, lo=0.0, hi=1e3, doc="depth for c0 [m]; 0: the fill depth")
    gravity: list = _field([0.0, -GRAVITY], lo=-1e3, hi=1e3, doc="body force per unit mass [m/s2]")
    slope: float = _field(0.0, lo=0.0, hi=0.5, doc="bed slope S: gravity tilted by atan(S) along +x")
    xsph_eps: float = _core_field("physics.xsph_eps", 0.5)
    density_diffusion: float = _core_field("physics.density_diffusion", 0.0)
    shifting: float = _core_field("physics.shifting", 0.0)
    density_relaxation: float = _core_field("physics.density_relaxation", 0.0)
    pressure_gradient: str = _core_field("physics.pressure_gradient", "symmetric")
    pressure_split: bool = _core_field("physics.pressure_split", False)
    sps_form: str = _core_field("physics.sps_form", "stress")
    sps_pair_mean: str = _core_field("physics.sps_pair_mean", "arithmetic")
    pair_precision: str = _core_field("physics.pair_precision", "double")
    sps_cs: float = _core_field("physics.sps_cs", 0.12)
    sps_ci: float = _core_field("physics.sps_ci", 0.0066)
    sps_blend: float = _core_field("physics.sps_blend", 1.0)
    sps_wake: float = _core_field("physics.sps_wake", 0.2)
    sps_nonlinear: float = _core_field("physics.sps_nonlinear", 0.0)
    sps_resolved_time: float = _core_field("physics.sps_resolved_time", 0.0)
    sps_canopy: float = _field(0.0, lo=0.0, hi=10.0, doc="modified SPS: mixing length in the roughness layer, in "
                               "kappa (z_crest - z_datum) (Nikora et al. 2004); 0: none below the datum")
    sps_canopy_depth: float = _field(0.5, lo=0.0, hi=2.0, doc="modified SPS: how deep below the crest the roughness "
                                     "layer's mixing length reaches [D] (in sphere diameters)")
    sps_side_walls: bool = _field(True, doc="modified SPS in 3D: the mixing length is at most kappa x the distance "
                                            "to the nearer side wall (docs/three-d.md)")
    tensile_correction: bool = _field(False, doc="Monaghan (2000) tensile correction, W(dx); the sphysics-2.2 "
                                      "profile applies upstream's rule instead (cubic only, dp = 2h/3)")
    profile: str = _field("default", choices=PROFILES, doc="numerics profile: default (corrected) or "
                          "sphysics-2.2 (upstream SPHysics 2D v2.2 quirks, docs/upstream-differences.md)")


@dataclass
class TimeConfig(_Section):
    """Time stepping, output cadence and filters."""

    _section = "time"
    integrator: str = _core_field("time.integrator", "predictor_corrector")
    dt: float = _core_field("time.dt", 1.0e-4)
    variable_dt: bool = _core_field("time.variable_dt", False)
    # CFL 1 blows up a rough channel within a second; 0.5 holds (docs/stability.md)
    cfl: float = _core_field("time.cfl", 0.2)
    end_time: float = _field(1.0, lo=0.0, hi=1e6, lo_open=True, doc="simulated time [s]")
    output_every: float = _field(0.05, lo=0.0, hi=1e6, lo_open=True, doc="snapshot interval [s]")
    shepard_every: int = _core_field("time.shepard_every", 0)
    boundary_update_interval: int = _core_field("time.boundary_update_interval", 1)
    boundary_density_clip: bool = _core_field("time.boundary_density_clip", True)
    wall_no_slip: bool = _core_field("time.wall_no_slip", True)
    rho_min_ratio: float = _core_field("time.rho_min_ratio", 0.8)
    rho_max_ratio: float = _core_field("time.rho_max_ratio", 1.25)
    mls_every: int = _core_field("time.mls_every", 0)
    verlet_euler_every: int = _core_field("time.verlet_euler_every", 40)
    verlet_sync: bool = _core_field("time.verlet_sync", False)
    checkpoint_every: float = _field(300.0, lo=0.0, hi=1e6, doc="wall-clock seconds between checkpoints [s] "
                                     "of a run with an output folder (0: at every output)")


@dataclass
class BedConfig(_Section):
    """The rough bed of a rough_channel: two layers of hexagonally packed spheres, resolved
    as boundary particles and/or represented by a drag force (sphysics_rough.model.roughness)."""

    _section = "bed"
    type: str = _field("spheres+drag", choices=BEDS, doc="flat: smooth floor; drag: flat floor + drag "
                       "layer; spheres: resolved spheres; spheres+drag: both")
    sphere_diameter: float = _field(0.025, lo=1e-4, hi=1.0, doc="D [m]")
    layers: int = _field(2, lo=2, hi=2, doc="sphere layers (the flume has 2)")
    datum_below_crest: float = _field(0.25, lo=0.0, hi=1.0, doc="zero datum below the crest [D] (in sphere diameters)")
    drag_cd: float = _core_field("bed.drag_cd", 0.76)
    drag_fraction: float = _field(1.0, lo=0.0, hi=1.0, doc="share of the packing's frontal area in the drag")
    wall_drag_cd: float = _core_field("bed.wall_drag_cd", 0.0)
    wall_drag_thickness: float = _core_field("bed.wall_drag_thickness", 0.0)
    side_walls: str = _field("no_slip", choices=("no_slip", "free_slip"), doc="3D channel side walls for the "
                             "viscous terms: no_slip (the ghost velocity), or free_slip, their shear from the "
                             "friction law wall_drag_cd only (a wall function for smooth walls, docs/three-d.md)")


@dataclass
class FlowConfig(_Section):
    """Initial state of a rough channel and the measured values it is compared with."""

    _section = "flow"
    initial: str = _field("log_law", choices=INITIAL, doc="rest, or the rough log law with u_star, ks")
    u_star: float = _field(0.0, lo=0.0, hi=1.0, doc="shear velocity for the initial profile [m/s]; 0: sqrt(g h S)")
    ks: float = _field(0.022, lo=1e-5, hi=1.0, doc="equivalent roughness for the initial profile [m]")
    measured_u: float = _field(0.0, lo=0.0, hi=10.0, doc="reported bulk velocity U [m/s] (Table 3.1)")
    measured_u_star: float = _field(0.0, lo=0.0, hi=1.0, doc="reported u* [m/s]")
    measured_ks: float = _field(0.0, lo=0.0, hi=1.0, doc="reported ks [m]")
    measured_q: float = _field(0.0, lo=0.0, hi=10.0, doc="reported discharge Q [m3/s]")
    condition: int = _field(0, lo=0, hi=8, doc="Table 3.1 condition number (0: none)")
    realisation: int = _field(0, lo=0, hi=2**31 - 1,
                              doc="member of a round-off ensemble: 0 the initial state as built; k >= 1 adds a "
                                  "seeded (seed k) velocity perturbation of 1e-9 m/s to the fluid, which a "
                                  "turbulent flow grows into another realisation (docs/ensembles.md)")
    warm_start: str = _field("", doc="start from a developed state of the same particles instead of the lattice: "
                                     "'' (none), 'library' (the packaged state of this case, dim and dx; 'auto': that "
                                     "state where the library has one, else the lattice; "
                                     "`sphysics-rough warmstarts` lists them) or the path of a warm-start .h5 "
                                     "(tools/make_warm_start.py; model.warmstart)")


@dataclass
class _ProbeSettings(_Section):
    """Virtual instruments sampled during the run (sphysics_rough.core.probes): one list of positions
    per probe kind (sphysics_rough.model.probe_kinds: velocity probes, ADV-like sampling volumes; wave
    probes, the free-surface elevation; pressure probes) and the settings they share. No probes:
    none sampled."""

    _section = "probes"
    interval: float = _field(0.01, lo=1e-5, hi=100.0, doc="sampling interval [s] (0.01: 100 Hz, as the ADV)")
    start: float = _field(0.0, lo=0.0, hi=1e6, doc="first sample time [s]")
    volume_diameter: float = _field(0.006, lo=0.0, hi=0.1, doc="sampling volume diameter [m] (ADV: 6 mm)")
    volume_height: float = _field(0.006, lo=0.0, hi=0.1, doc="sampling volume height [m] (ADV: 6 mm)")
    lowpass_hz: float = _field(10.0, lo=0.0, hi=1e4, doc="wave probe low-pass cut-off [Hz] (0: off; "
                               "the flume's probes: 10 Hz)")
    surface_threshold: float = _field(1.5, lo=0.5, hi=2.9, doc="div r below this flags a free-surface particle "
                                      "(1.2-1.5 in 2D in the literature; interior: dim)")

    @property
    def defined(self) -> bool:
        return any(getattr(self, kind) for kind in PROBE_KINDS)

    def points(self, kind: str, dim: int) -> list[list[float]]:
        """The positions of the probes of one kind, checked: dim coordinates each (dim - 1 for a
        kind placed by its horizontal position)."""
        axes = AXIS_NAMES[dim][:PROBE_KINDS[kind].coords(dim)]
        return [_probe_point(f"probes.{kind}[{k}]", p, axes) for k, p in enumerate(getattr(self, kind))]

    def velocity_points(self, dim: int) -> list[list[float]]:
        return self.points("velocity", dim)

    def wave_points(self, dim: int) -> list[list[float]]:
        return self.points("wave", dim)

    def validate_probes(self, dim: int) -> None:
        for name in PROBE_KINDS:
            if not isinstance(getattr(self, name), list):
                raise ConfigError(f"probes.{name} = {getattr(self, name)!r} must be a list of positions")
            self.points(name, dim)
        if self.lowpass_hz > 0 and not self.lowpass_hz < 0.5 / self.interval:
            raise ConfigError(f"probes.lowpass_hz = {self.lowpass_hz!r} is out of range: must be 0 (off) or below the "
                             f"Nyquist frequency 0.5 / probes.interval = {0.5 / self.interval:g} Hz")
        if not self.surface_threshold < dim:
            raise ConfigError(f"probes.surface_threshold = {self.surface_threshold!r} is out of range: must be below "
                             f"dim = {dim} (div r of an interior particle)")


# one list of positions per declared probe kind (a new kind needs no edit here)
ProbesConfig = dataclasses.make_dataclass(
    "ProbesConfig", [(kind.name, list, _field([], doc=kind.doc)) for kind in PROBE_KINDS.values()],
    bases=(_ProbeSettings,))
ProbesConfig.__module__ = __name__   # (pickled configurations, e.g. a Dask sweep's, find the class)
ProbesConfig.__doc__ = _ProbeSettings.__doc__


def _probe_point(name: str, point, axes: tuple[str, ...]) -> list[float]:
    """A probe position: one finite number per axis of ``axes`` (a bare number for one axis)."""
    n = len(axes)
    values = [point] if n == 1 and not isinstance(point, (list, tuple)) else point
    if not isinstance(values, (list, tuple)) or len(values) != n or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in values):
        form = axes[0] if n == 1 else "[" + ", ".join(axes) + "]"
        raise ConfigError(f"{name} = {point!r} must be {n} finite number(s) ({form} in this dimension)")
    return [float(v) for v in values]


@dataclass
class CaseConfig:
    """A complete case: name, dimension and the three sections."""

    name: str = "case"
    description: str = ""
    dim: int = 2
    geometry: GeometryConfig = field(default_factory=GeometryConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    time: TimeConfig = field(default_factory=TimeConfig)
    bed: BedConfig = field(default_factory=BedConfig)
    flow: FlowConfig = field(default_factory=FlowConfig)
    probes: ProbesConfig = field(default_factory=ProbesConfig)
    #: core option values set after the profile (e.g. an upstream case's exact h, sphysics_rough.legacy);
    #: names and ranges from the option table (core_options.toml); stored in every run's case.toml
    core: dict = field(default_factory=dict)
    quick: dict = field(default_factory=dict)
    presets: dict = field(default_factory=dict)

    def __post_init__(self):
        self.validate()

    # -- derived quantities -------------------------------------------------------------
    @property
    def h(self) -> float:
        """Smoothing length, upstream's rule h = coefficient * sqrt(dim) * dx."""
        return self.physics.h_coefficient * math.sqrt(self.dim) * self.geometry.dx

    @property
    def gravity_vector(self) -> list[float]:
        """The body force, tilted by the bed slope (a sloped channel is tilted gravity)."""
        g = list(self.physics.gravity)
        if self.physics.slope > 0.0:
            theta = math.atan(self.physics.slope)
            gmag = math.sqrt(sum(c * c for c in g))
            g = [0.0] * self.dim
            g[0] = gmag * math.sin(theta)
            g[-1] = -gmag * math.cos(theta)
        return g

    @property
    def datum(self) -> float:
        """z of the zero datum: the brief's datum in a sphere bed, else the floor z = 0."""
        if self.geometry.type != "rough_channel" or self.bed.type == "flat":
            return 0.0
        from .roughness import datum_z
        return datum_z(self.bed.sphere_diameter, self.bed.layers, self.bed.datum_below_crest)

    @property
    def crest(self) -> float:
        """z of the roughness crest (the top of the spheres); the datum where there are none."""
        if self.geometry.type != "rough_channel" or self.bed.type == "flat":
            return self.datum
        from .roughness import crest_z
        return crest_z(self.bed.sphere_diameter, self.bed.layers)

    @property
    def surface(self) -> float:
        """z of the still free surface: the datum plus the flow depth."""
        return self.datum + self.geometry.fill_depth

    @property
    def h_swl(self) -> float:
        return self.physics.h_swl if self.physics.h_swl > 0 else self.surface

    @property
    def c0(self) -> float:
        """Speed of sound: explicit, or coefficient * sqrt(|g| h_swl) as upstream."""
        if self.physics.c0 > 0:
            return self.physics.c0
        gmag = math.sqrt(sum(c * c for c in self.gravity_vector))
        return self.physics.sound_speed_coefficient * math.sqrt(max(gmag, 1e-12) * self.h_swl)

    @property
    def initial_shear_velocity(self) -> float:
        """u* of the initial profile: flow.u_star, or sqrt(g h S) of uniform flow."""
        if self.flow.u_star > 0:
            return self.flow.u_star
        gmag = math.sqrt(sum(c * c for c in self.gravity_vector))
        return math.sqrt(gmag * self.geometry.fill_depth * self.physics.slope)

    def log_law_velocity(self, z):
        """The initial profile, the rough-bed log law u = u*/kappa ln(y/ks) + C u*, y = z - datum
        (kappa, C: constants.KAPPA, constants.C_ROUGH); clipped at 0 (no back-flow at the bottom of the
        log layer, at rest in the pores)."""
        import numpy as np
        y = np.asarray(z, dtype=float) - self.datum
        ustar, ks = self.initial_shear_velocity, self.flow.ks
        u = ustar / KAPPA * np.log(np.maximum(y, 1e-12) / ks) + C_ROUGH * ustar
        return np.where(y > 0, np.maximum(u, 0.0), 0.0)

    def core_options(self, particles) -> dict[str, Any]:
        """Every core option's value for this case (derived values, the numerics profile and the
        [core] overrides included), checked against the option table; ``particles``: the case's
        ParticleSet (geometry.generate), which fixes the domain and the periodic axes."""
        from .core_resolver import resolve   # (the resolver reads the configuration: imported when called)
        return resolve(self, particles)

    # -- validation -----------------------------------------------------------------------
    def validate(self) -> None:
        if isinstance(self.dim, bool) or not isinstance(self.dim, int) or self.dim not in (2, 3):
            raise ConfigError(f"dim = {self.dim!r} is not allowed: must be 2 or 3")
        for key in ("name", "description"):
            if not isinstance(getattr(self, key), str):
                raise ConfigError(f"{key} = {getattr(self, key)!r} must be a string")
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,99}", self.name):
            raise ConfigError(f"name = {self.name!r} is not allowed: 1-100 letters, digits and _ . + - , starting "
                             f"with a letter or digit (it names the run folder)")
        for section in (self.geometry, self.physics, self.time, self.bed, self.flow, self.probes):
            section.validate_fields()
        self.probes.validate_probes(self.dim)
        core_schema.check_overrides(self.core)
        g, ph, t = self.geometry, self.physics, self.time
        if t.integrator == "verlet" and t.verlet_sync and t.cfl > VERLET_SYNC_MAX_CFL:
            raise ConfigError(f"time.cfl = {t.cfl!r} is out of range for the synchronised Verlet step "
                             f"(time.integrator = 'verlet' with time.verlet_sync): must be <= {VERLET_SYNC_MAX_CFL} "
                             f"(measured: blow-up from 0.3 "
                             f"on); the predictor-corrector takes up to 0.5")
        if len(ph.gravity) != self.dim:
            raise ConfigError(f"physics.gravity = {ph.gravity!r} must have dim = {self.dim} components")
        if ph.slope > 0 and any(abs(c) > 0 for c in ph.gravity[:-1]):
            raise ConfigError(f"physics.slope = {ph.slope} needs physics.gravity vertical (only the last "
                             f"component non-zero), got {ph.gravity!r}")
        if self.dim == 3 and not g.width > 0:
            raise ConfigError(f"geometry.width = {g.width!r} is out of range: must be > 0 in 3D (dim = 3)")
        across = ["length", "fill_depth"] + (["width"] if self.dim == 3 else [])
        if g.type == "dambreak":
            across += ["column_length"] + (["column_width"] if self.dim == 3 and g.column_width > 0 else [])
        for name in across:
            size = getattr(g, name)
            if size / g.dx < 4:
                raise ConfigError(f"geometry.dx = {g.dx!r} is too coarse for geometry.{name} = {size!r}: "
                                 f"must have at least 4 particles across (geometry.dx <= {size / 4:g})")
        if g.type in ("box_tank", "dambreak") and g.fill_depth > g.height:
            raise ConfigError(f"geometry.fill_depth = {g.fill_depth!r} puts fluid outside the tank: "
                             f"must be <= geometry.height = {g.height!r}")
        if g.type == "dambreak":
            if g.column_length > g.length:
                raise ConfigError(f"geometry.column_length = {g.column_length!r} puts fluid outside the "
                                 f"tank: must be <= geometry.length = {g.length!r}")
            if self.dim == 3 and g.column_width > g.width:
                raise ConfigError(f"geometry.column_width = {g.column_width!r} puts fluid outside the "
                                 f"tank: must be <= geometry.width = {g.width!r}")
        if g.symmetry_y and (self.dim != 3 or g.type not in ("periodic_channel", "rough_channel") or g.periodic_y):
            raise ConfigError(f"geometry.symmetry_y = true must be used with dim = 3, geometry.type = "
                             f"'periodic_channel' or 'rough_channel' and geometry.periodic_y = false (got dim = "
                             f"{self.dim}, geometry.type = {g.type!r}, geometry.periodic_y = {_toml_value(g.periodic_y)})")
        if g.periodic_y and g.width < 6 * self.h:
            raise ConfigError(f"geometry.width = {g.width!r} is too narrow for a periodic y axis "
                             f"(geometry.periodic_y): must be >= 6 h = {6 * self.h:g} m (three neighbour cells; "
                             f"{self._h_source()})")
        if g.type == "periodic_channel" and g.length < 6 * self.h:
            raise ConfigError(f"geometry.length = {g.length!r} is too short for a periodic reach "
                             f"(geometry.type = 'periodic_channel'): must be >= 6 h = {6 * self.h:g} m (three neighbour "
                             f"cells; {self._h_source()})")
        if g.boundary_layers * g.dx < 0.5 * self.h:
            raise ConfigError(f"geometry.boundary_layers = {g.boundary_layers} is too thin for h = {self.h:g} m "
                             f"({self._h_source()}): need geometry.boundary_layers >= {math.ceil(0.5 * self.h / g.dx)}")
        if g.type == "rough_channel":
            if self.physics.slope <= 0:
                raise ConfigError(f"physics.slope = {self.physics.slope!r} is out of range: a rough channel "
                                 f"(geometry.type = 'rough_channel') is driven by its slope, must be in (0, 0.5]")
            if self.bed.type != "flat":
                from .roughness import crest_z
                above = self.surface - crest_z(self.bed.sphere_diameter, self.bed.layers)
                if above < 2 * g.dx:
                    raise ConfigError(f"geometry.fill_depth = {g.fill_depth!r} puts the surface {above:.4g} m above "
                                     f"the sphere crests (bed.sphere_diameter, bed.layers, bed.datum_below_crest): must "
                                     f"be at least 2 geometry.dx = {2 * g.dx:g} m above them "
                                     f"(geometry.fill_depth >= {g.fill_depth - above + 2 * g.dx:.4g} m)")
                periods = g.length / self.bed.sphere_diameter
                if abs(periods - round(periods)) > 1e-6:
                    raise ConfigError(f"geometry.length = {g.length!r} must be a whole number of "
                                     f"bed.sphere_diameter = {self.bed.sphere_diameter!r} (the periodic sphere bed of a "
                                     f"rough channel, bed.type = {self.bed.type!r})")
        if ph.pressure_gradient == "corrected_difference" and ph.shifting == 0 and self.geometry.type in (
                "periodic_channel", "rough_channel"):
            warnings.warn("physics.pressure_gradient = 'corrected_difference' without particle shifting "
                          "(physics.shifting = 0) is unstable in sheared flow: the difference form has no "
                          "background-pressure repulsion; set physics.shifting (e.g. 4)", stacklevel=2)
        if ph.sps_nonlinear > 0 and ph.viscosity not in ("sps", "sps_modified"):
            raise ConfigError(f"physics.sps_nonlinear = {ph.sps_nonlinear!r} needs an SPS closure: "
                             f"physics.viscosity = {ph.viscosity!r} must be 'sps' or 'sps_modified' (or set "
                             f"physics.sps_nonlinear = 0)")
        # every closure but the artificial viscosity has a physical nu0
        if ph.viscosity != "artificial" and not ph.nu0 > 0:
            raise ConfigError(f"physics.nu0 = {ph.nu0!r} is out of range: must be > 0 for laminar viscosity "
                             f"(physics.viscosity = {ph.viscosity!r})")
        if t.mls_every > 0 and t.shepard_every > 0:
            raise ConfigError(f"time.mls_every = {t.mls_every} and time.shepard_every = {t.shepard_every}: "
                             f"choose one density filter (set the other to 0)")
        if t.output_every > t.end_time:
            raise ConfigError(f"time.output_every = {t.output_every!r} is out of range: must be <= "
                             f"time.end_time = {t.end_time!r}")
        self._validate_resolution_and_sound_speed()
        c0 = self.c0
        if not t.variable_dt and t.dt > 0.5 * self.h / c0:
            raise ConfigError(f"time.dt = {t.dt!r} violates the acoustic limit: must be <= h/(2 c0) = "
                             f"{0.5 * self.h / c0:.3g} s (h = {self.h:.3g} m from geometry.dx and "
                             f"physics.h_coefficient, c0 = {c0:.3g} m/s {self._c0_source()}): lower time.dt "
                             f"or set time.variable_dt = true")

    def _h_source(self) -> str:
        return f"h = physics.h_coefficient x sqrt(dim) x geometry.dx = {self.h:g} m"

    def _c0_source(self) -> str:
        """Where the speed of sound comes from, in parameter names (for the messages it is in)."""
        if self.physics.c0 > 0:
            return "from physics.c0"
        depth = "physics.h_swl" if self.physics.h_swl > 0 else "geometry.fill_depth"
        return f"from physics.sound_speed_coefficient, physics.gravity and {depth}"

    def _validate_resolution_and_sound_speed(self) -> None:
        """Limits found by the extreme-parameter sweep (sphysics_rough.studies.stability)."""
        g = self.geometry
        depth = self.surface if g.type == "rough_channel" else g.fill_depth
        volume = g.length * depth * (g.width if self.dim == 3 else 1.0)
        n_est = volume / g.dx ** self.dim
        if n_est > MAX_PARTICLES:
            dx_min = (volume / MAX_PARTICLES) ** (1.0 / self.dim)
            sizes = ", ".join(["geometry.length", "geometry.fill_depth"] + (["geometry.width"] if self.dim == 3 else []))
            raise ConfigError(f"geometry.dx = {g.dx!r} gives about {n_est:.3g} fluid particles: at most "
                             f"{MAX_PARTICLES:.0e} are allowed (geometry.dx >= {dx_min:.3g} m for this geometry: "
                             f"{sizes} in {self.dim}D)")
        if g.type == "rough_channel" and self.flow.initial == "log_law":
            # weak compressibility needs a Mach number <= 0.1 for the fastest initial particle
            u_max = float(self.log_law_velocity([self.surface])[0])
            if self.c0 < MACH_FACTOR * u_max:
                raise ConfigError(f"physics.c0 = {self.c0:.4g} m/s ({self._c0_source()}) is too small for the "
                                 f"initial flow: must be >= {MACH_FACTOR:g} x the largest initial speed {u_max:.3g} m/s "
                                 f"= {MACH_FACTOR * u_max:.3g} m/s (Mach number <= 0.1; the log law of flow.u_star or "
                                 f"physics.slope, flow.ks and geometry.fill_depth)")

    # -- loading and variants ---------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "CaseConfig":
        data = copy.deepcopy(data)
        try:   # ([roughness] cd is [bed] drag_cd: model/key_names.py)
            data = key_names.resolve_table_aliases(data)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        top = {"name", "description", "dim", "geometry", "physics", "time", "bed", "flow", "quick", "presets",
               "probes", "core"}
        unknown = sorted((k for k in data if k not in top), key=str)
        if unknown:
            raise ConfigError(f"unknown top-level parameter(s) {', '.join(shown_name(u) for u in unknown)}: valid are "
                             f"{', '.join(sorted(top))}")
        dim = data.get("dim", 2)
        if isinstance(dim, bool) or not isinstance(dim, int) or dim not in (2, 3):
            raise ConfigError(f"dim = {dim!r} is not allowed: must be 2 or 3 (an integer)")
        if not isinstance(data.get("physics", {}), dict):
            raise ConfigError(f"[physics] must be a table, got {data['physics']!r}")
        physics = dict(data.get("physics", {}))
        if "gravity" not in physics and dim in (2, 3):
            physics["gravity"] = [0.0] * (dim - 1) + [-GRAVITY]
        return cls(
            name=data.get("name", "case"),
            description=data.get("description", ""),
            dim=dim,
            geometry=GeometryConfig.from_dict(data.get("geometry", {}), "geometry"),
            physics=PhysicsConfig.from_dict(physics, "physics"),
            time=TimeConfig.from_dict(data.get("time", {}), "time"),
            bed=BedConfig.from_dict(data.get("bed", {}), "bed"),
            flow=FlowConfig.from_dict(data.get("flow", {}), "flow"),
            probes=ProbesConfig.from_dict(data.get("probes", {}), "probes"),
            core=data.get("core", {}),
            quick=data.get("quick", {}),
            presets=data.get("presets", {}),
        )

    @classmethod
    def from_toml(cls, path: str | Path, resolved: bool = False) -> "CaseConfig":
        """A case file, checked as a whole: it must parse, hold a [geometry] table with its type,
        use only keys that apply to its geometry and dimension (or to a preset's dimension), and
        its [quick] and [presets] tables must apply cleanly. Every error names the file.
        ``resolved``: the case.toml of a run (every parameter listed, those that do not apply
        included), read without the applicability check."""
        path = Path(path)
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except FileNotFoundError:
            raise ConfigError(f"case file {path} does not exist") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"case file {path} is not valid TOML: {exc}") from None
        except OSError as exc:
            raise ConfigError(f"case file {path} cannot be read: {exc.strerror or exc}") from None
        try:
            if not data:
                raise ConfigError("the file is empty: a case needs at least name and a [geometry] table with type")
            geom = data.get("geometry")
            if not isinstance(geom, dict) or "type" not in geom:
                raise ConfigError("no [geometry] table with type = "
                                 f"{' / '.join(repr(g) for g in GEOMETRIES)}: every case needs one")
            # a resolved case (case.toml of a run, written by to_toml) lists every parameter, those that
            # do not apply included; only files written by hand are held to what applies
            resolved = resolved or set(geom) == {f.name for f in dataclasses.fields(GeometryConfig)}
            if not resolved:
                _check_applicable(data)
            cfg = cls.from_dict(data)
            for name, table in [("quick", cfg.quick)] + [(f"presets.{k}", v) for k, v in cfg.presets.items()]:
                if not isinstance(table, dict):
                    raise ConfigError(f"[{shown_name(name)}] must be a table of overrides, got {table!r}")
                try:
                    cfg._apply_table(table)
                except ValueError as exc:
                    raise ConfigError(f"[{name}]: {exc}") from None
            return cfg
        except ValueError as exc:
            raise ConfigError(f"case file {path}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def with_overrides(self, overrides: dict[str, Any], *, applicable: bool = True) -> "CaseConfig":
        """A copy with dotted overrides applied, e.g. {"geometry.dx": 0.06}; re-validated. An
        inline table ({"geometry": {"dx": 0.06}}) is merged key by key, never put in place of the
        whole section. ``applicable``: refuse a key that the resulting case's geometry or dimension
        ignores (off for [quick] and [presets], which from_toml checked as a whole)."""
        data = self.to_dict()
        try:   # (an inline table of an alias: roughness = {cd = 0.5})
            overrides = key_names.resolve_table_aliases(overrides)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        overrides = _canonical_overrides(_flatten_overrides(overrides, data))
        for key, value in overrides.items():
            parts = key.split(".")
            target = data
            for p in parts[:-1]:
                if p not in target or not isinstance(target[p], dict):
                    raise ConfigError(_unknown_override(key, data))
                target = target[p]
            if parts[-1] not in target and parts[:-1] != ["core"]:   # (a [core] override may be new)
                raise ConfigError(_unknown_override(key, data))
            target[parts[-1]] = value
        if applicable:   # (before from_dict: its range checks would name a key the user did not give)
            check_overrides_apply(data.get("geometry", {}).get("type"), data.get("dim"), overrides)
        return CaseConfig.from_dict(data)

    def quick_variant(self) -> "CaseConfig":
        """The coarse variant declared in the case's [quick] table."""
        return self._apply_table(self.quick)

    def preset(self, name: str) -> "CaseConfig":
        """A named variant from the case's [presets.NAME] table (e.g. "accurate", "3d")."""
        if name not in self.presets:
            raise ConfigError(f"preset = {name!r} is not defined for case {self.name!r}: "
                             f"available presets are {', '.join(self.presets) or 'none'}")
        return self._apply_table(self.presets[name])

    def _apply_table(self, table: dict) -> "CaseConfig":
        flat = {}
        for section, values in table.items():
            if isinstance(values, dict):
                for k, v in values.items():
                    flat[f"{section}.{k}"] = v
            else:
                flat[section] = values
        return self.with_overrides(flat, applicable=False)

    def to_toml(self) -> str:
        """TOML text of this configuration (stored with every run)."""
        lines = [f"name = {_toml_value(self.name)}", f"description = {_toml_value(self.description)}",
                 f"dim = {self.dim}"]
        for sec in ("geometry", "physics", "time", "bed", "flow"):
            lines.append(f"\n[{sec}]")
            for k, v in dataclasses.asdict(getattr(self, sec)).items():
                lines.append(f"{k} = {_toml_value(v)}")
        if self.probes.defined:
            lines.append("\n[probes]")
            for k, v in dataclasses.asdict(self.probes).items():
                lines.append(f"{k} = {_toml_value(v)}")
        if self.core:
            lines.append("\n[core]")
            for k, v in self.core.items():
                lines.append(f"{k} = {_toml_value(v)}")
        return "\n".join(lines) + "\n"


# keys of a case file that mean something only for some geometries or in 3D
_ONLY_3D = {"geometry": ("width", "column_width", "periodic_y", "symmetry_y")}
_ONLY_FOR = {
    ("geometry", "column_length"): ("dambreak",), ("geometry", "column_width"): ("dambreak",),
    ("geometry", "top_wall"): ("periodic_channel",), ("physics", "slope"): ("periodic_channel", "rough_channel"),
    ("geometry", "periodic_y"): ("periodic_channel", "rough_channel"),
    ("geometry", "symmetry_y"): ("periodic_channel", "rough_channel"),
    ("geometry", "height"): ("box_tank", "dambreak"),   # (a channel's top is its surface or top wall)
}
_SECTIONS_ONLY_FOR = {"bed": ("rough_channel",), "flow": ("periodic_channel", "rough_channel")}


# [flow] keys that geometry.generate uses for every geometry (an ensemble member, a warm start):
# an override may set them on any case (sweep --members, --warm-start)
_ANY_GEOMETRY = {("flow", "realisation"), ("flow", "warm_start")}


def _flatten_overrides(overrides: dict, data: dict, prefix: str = "") -> dict:
    """Dotted overrides with inline tables spread into their keys: {"geometry": {"dx": 0.05}} is
    {"geometry.dx": 0.05}, so that a table given on the command line changes only what it names
    (put in place whole, it would reset the section's other keys to their defaults)."""
    flat = {}
    for key, value in overrides.items():
        name = f"{prefix}{key}"
        target = data
        for p in name.split("."):
            target = target.get(p) if isinstance(target, dict) else None
        if isinstance(target, dict) and not isinstance(value, dict):
            raise ConfigError(f"{name} = {value!r} must be a table: give its keys ({name}.KEY=VALUE) or an "
                             f"inline table ({name}={{KEY = VALUE}})")
        if isinstance(target, dict):
            if not value:
                raise ConfigError(f"{name} = {{}} is an empty table: it sets nothing; give {name}.KEY=VALUE")
            flat.update(_flatten_overrides(value, data, f"{name}."))
        else:
            flat[name] = value
    return flat


def _canonical_overrides(flat: dict) -> dict:
    """Dotted overrides with the aliases resolved (roughness.cd -> bed.drag_cd); an alias and its
    parameter both given is an error."""
    out = {}
    for key, value in flat.items():
        name = key_names.canonical(key) if isinstance(key, str) else key
        if name in out:
            raise ConfigError(f"{name} is given twice ({key} is another name of {name}): give one")
        out[name] = value
    return out


def _dotted_names(data: dict, prefix: str = "") -> list[str]:
    """Every dotted key of a case's dict (its sections' keys; [quick] and [presets] left out)."""
    out = []
    for key, value in data.items():
        if key in ("quick", "presets") and not prefix:
            continue
        if isinstance(value, dict):
            out += _dotted_names(value, f"{prefix}{key}.")
        else:
            out.append(f"{prefix}{key}")
    return out


def _unknown_override(key, data: dict) -> str:
    """The one-line answer to an override of no parameter: the nearest names, where to see all."""
    hint = key_names.did_you_mean(key, _dotted_names(data)) if isinstance(key, str) else ""
    return f"unknown parameter {key!r}: {hint}`sphysics-rough describe` lists the parameters"


def check_overrides_apply(gtype, dim, keys) -> None:
    """Overridden keys (dotted) that a case of geometry ``gtype`` in ``dim`` D ignores are errors,
    as in a case file (_check_applicable): a value the model leaves out must not be recorded in
    case.toml as if it had been used. (An invalid type or dim is left to from_dict to report.)"""
    if gtype not in GEOMETRIES or isinstance(dim, bool) or dim not in (2, 3):
        return
    for key in keys:
        section, _, name = key.partition(".")
        if name in _ONLY_3D.get(section, ()) and dim != 3:
            raise ConfigError(f"{key} applies only to 3D cases (dim = 3), and this case is {dim}D: "
                             f"remove it (or add dim=3)")
        types = _ONLY_FOR.get((section, name))
        if types and gtype not in types:
            raise ConfigError(f"{key} applies only to geometry.type = {' or '.join(repr(t) for t in types)}, "
                             f"not {gtype!r}: remove it")
        types = _SECTIONS_ONLY_FOR.get(section)
        if name and types and gtype not in types and (section, name) not in _ANY_GEOMETRY:
            raise ConfigError(f"{key}: [{section}] applies only to geometry.type = "
                             f"{' or '.join(repr(t) for t in types)}, not {gtype!r}: remove it")


def applies_to(section: str, name: str) -> tuple[tuple[str, ...], tuple[int, ...]]:
    """The geometries and dimensions in which the case key ``section.name`` takes effect, as the
    case-file check (_check_applicable) and the override check hold them: a key outside them is
    refused. Top-level keys (``section`` "") apply everywhere."""
    dims = (3,) if name in _ONLY_3D.get(section, ()) else (2, 3)
    types = _ONLY_FOR.get((section, name))
    if types is None and (section, name) not in _ANY_GEOMETRY:
        types = _SECTIONS_ONLY_FOR.get(section)
    return tuple(types or GEOMETRIES), dims


def _check_applicable(data: dict) -> None:
    """Keys in a case file that its geometry or dimension would ignore are errors: a parameter
    the model silently leaves out is a result the user did not ask for. A 3D-only key is allowed
    in a 2D case when one of its presets (or [quick]) makes it 3D."""
    gtype = data["geometry"]["type"]
    presets = data.get("presets") or {}
    if not isinstance(presets, dict):
        raise ConfigError(f"[presets] must be a table of named variants, got {presets!r}")
    variants = [data.get("quick", {})] + list(presets.values())
    dim_values = [data.get("dim", 2)] + [v["dim"] for v in variants if isinstance(v, dict) and "dim" in v]
    for d in dim_values:
        if isinstance(d, bool) or not isinstance(d, int) or d not in (2, 3):
            raise ConfigError(f"dim = {d!r} is not allowed: must be 2 or 3 (an integer)")
    dims = set(dim_values)

    def tables(section):
        yield "", data.get(section)
        for v in variants:
            if isinstance(v, dict):
                yield " (in a preset)", v.get(section)

    for section, keys in _ONLY_3D.items():
        for where, table in tables(section):
            for key in keys:
                if isinstance(table, dict) and key in table and 3 not in dims:
                    raise ConfigError(f"{section}.{key}{where} applies only to 3D cases (dim = 3), and this case "
                                     f"and its presets are 2D: remove it")
    for (section, key), types in _ONLY_FOR.items():
        for where, table in tables(section):
            if isinstance(table, dict) and key in table and gtype not in types:
                raise ConfigError(f"{section}.{key}{where} applies only to geometry.type = "
                                 f"{' or '.join(repr(t) for t in types)}, not {gtype!r}: remove it")
    for section, types in _SECTIONS_ONLY_FOR.items():
        for where, table in tables(section):
            if table and gtype not in types:
                keys = ", ".join(shown_name(f"{section}.{k}") for k in table) if isinstance(table, dict) else section
                raise ConfigError(f"[{section}]{where} applies only to geometry.type = "
                                 f"{' or '.join(repr(t) for t in types)}, not {gtype!r}: remove it ({keys})")


def _toml_string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped, so that any name
    or description reads back as it was."""
    out = []
    for ch in text:
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, (list, tuple)):   # (a tuple given through the API is a TOML array too)
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)
