"""The one option table (core_options.toml): the generated Fortran options type, the core's own
checks, the configuration's ranges and the resolved option values all follow from it."""
import dataclasses
import sys
from pathlib import Path

import pytest

import sphysics_rough as sr
from sphysics_rough.model import config as config_mod
from sphysics_rough.model import core_schema, geometry
from sphysics_rough.core._binding import CoreSolver
from sphysics_rough.case import load_case
from sphysics_rough.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
OPTIONS = core_schema.OPTIONS


def _fresh_core(cfg, values):
    ps = geometry.generate(cfg)
    core = CoreSolver()
    core.resize(cfg.dim, ps.n)
    core_schema.apply(core.options, values)
    core.view("pos")[...] = ps.pos.T
    core.view("vel")[...] = ps.vel.T
    core.view("rho")[...] = ps.rho
    core.view("mass")[...] = ps.mass
    core.view("kind")[...] = ps.kind
    return core


@pytest.fixture(scope="module")
def dambreak():
    cfg = load_case("dambreak", quick=True)
    return cfg, cfg.core_options(geometry.generate(cfg))


def test_the_core_type_has_exactly_the_table_options_with_their_defaults():
    solver = CoreSolver()        # (kept: the options object is a view into the solver)
    opts = solver.options
    fields = {name for name in dir(opts) if not name.startswith("_") and not callable(getattr(opts, name))}
    assert fields == set(OPTIONS)
    for name, opt in OPTIONS.items():
        got = getattr(opts, name)
        got = [v.item() for v in got] if opt.size else got
        assert got == opt.core_default, name


def _beyond(opt, bound, values):
    """A value just outside a numeric bound of the option (None when the bound is open-ended)."""
    b = opt.bound(bound, values)
    if b is None:
        return None
    if opt.type == "int":
        return int(b) - 1 if bound == "lo" else int(b) + 1
    step = max(abs(b) * 1e-3, 1e-12)
    edge_open = opt.lo_open if bound == "lo" else opt.hi_open
    if edge_open:
        return b
    return b - step if bound == "lo" else b + step


CASES = [(name, bound) for name, opt in OPTIONS.items() if opt.type in ("int", "real")
         for bound in ("lo", "hi") if (opt.lo if bound == "lo" else opt.hi) is not None]


@pytest.mark.parametrize("name, bound", CASES, ids=[f"{n}-{b}" for n, b in CASES])
def test_the_core_refuses_each_value_beyond_its_declared_range(dambreak, name, bound):
    """The generated Fortran check of every ranged option: the case's own values pass, a value
    just beyond each declared bound is refused with the option's name (and Python refuses it too,
    before the core)."""
    cfg, values = dambreak
    opt = OPTIONS[name]
    bad = _beyond(opt, bound, values)
    trial = dict(values)
    trial[name] = [bad] * opt.size if opt.size else bad
    core = _fresh_core(cfg, trial)
    with pytest.raises(ConfigError, match=rf"invalid option {name} ="):
        core.setup()
    with pytest.raises(ConfigError, match=name):
        opt.check(trial[name], trial, f"core.{name}")


@pytest.mark.parametrize("name", [n for n, o in OPTIONS.items() if o.type in ("flag", "choice")])
def test_the_core_refuses_a_code_outside_the_choices(dambreak, name):
    cfg, values = dambreak
    opt = OPTIONS[name]
    bad = 7 if opt.type == "flag" else max(opt.choices.values()) + 1
    trial = dict(values)
    trial[name] = [bad] * opt.size if opt.size else bad
    with pytest.raises(ConfigError, match=rf"invalid option {name} ="):
        _fresh_core(cfg, trial).setup()


def test_the_resolved_values_of_a_case_pass_the_core(dambreak):
    cfg, values = dambreak
    _fresh_core(cfg, values).setup()


def test_every_case_parameter_that_is_a_core_option_takes_the_table_range():
    sections = {"geometry": config_mod.GeometryConfig, "physics": config_mod.PhysicsConfig,
                "time": config_mod.TimeConfig, "bed": config_mod.BedConfig}
    assert len(core_schema.BY_FIELD) >= 30
    for path, opt in core_schema.BY_FIELD.items():
        section, key = path.split(".")
        meta = next(f for f in dataclasses.fields(sections[section]) if f.name == key).metadata
        if opt.type == "choice":
            assert meta["choices"] == tuple(opt.choices), path
        elif opt.type != "flag":
            assert (meta["lo"], meta["hi"], meta["lo_open"], meta["hi_open"]) == (
                opt.lo, opt.hi, opt.lo_open, opt.hi_open), path
        assert meta["doc"] == opt.doc, path
    assert config_mod.KERNELS == tuple(core_schema.codes("kernel"))


def test_the_configuration_refuses_just_above_a_table_bound():
    cfg = load_case("dambreak", quick=True)
    hi = OPTIONS["cfl"].hi
    cfg.with_overrides({"time.cfl": hi})
    with pytest.raises(ConfigError, match=r"time.cfl .* must be in \(0, 0.5\]"):
        cfg.with_overrides({"time.cfl": hi * 1.01})


def test_derived_values_follow_the_case():
    cfg = load_case("condition8", quick=True)
    v = cfg.core_options(geometry.generate(cfg))
    assert v["h"] == cfg.h and v["c0"] == cfg.c0 and v["sps_datum"] == cfg.datum
    assert v["viscosity"] == core_schema.codes("viscosity")[cfg.physics.viscosity]
    assert v["drag_cd"] == cfg.bed.drag_cd > 0
    assert v["gravity"][:2] == cfg.gravity_vector and v["gravity"][2] == 0.0
    assert v["periodic"] == [1, 0, 0]
    flat = cfg.with_overrides({"bed.type": "spheres"})
    assert flat.core_options(geometry.generate(flat))["drag_cd"] == 0.0       # no drag layer: no drag, whatever bed.drag_cd says
    assert v["sps_wall_y_lo"] == -sys.float_info.max   # 2D: no side walls


def test_a_profile_sets_its_options_and_the_core_table_overrides_them():
    cfg = load_case("dambreak", quick=True).with_overrides({"physics.profile": "sphysics-2.2"})
    v = cfg.core_options(geometry.generate(cfg))
    assert v["kernel_upstream_constants"] == 1 and v["wall_no_slip"] == 0
    over = cfg.with_overrides({"core.wall_no_slip": 1, "core.h": 1.2 * cfg.h})
    v2 = over.core_options(geometry.generate(over))
    assert v2["wall_no_slip"] == 1 and v2["h"] == 1.2 * cfg.h and v2["kernel_upstream_constants"] == 1


def test_core_overrides_are_checked_and_named():
    cfg = load_case("dambreak", quick=True)
    with pytest.raises(ConfigError, match="core.hh: no such core option"):
        cfg.with_overrides({"core.hh": 0.1})
    with pytest.raises(ConfigError, match="core.shepard_interval = 2.5 must be an integer"):
        cfg.with_overrides({"core.shepard_interval": 2.5})
    with pytest.raises(ConfigError, match=r"core.h = .* out of range: must be in \[0.5 dx, 3 dx\]|"
                                          r"core.h = .* out of range: must be in \[[0-9.e-]+, [0-9.e-]+\] m"):
        (bad := cfg.with_overrides({"core.h": 10 * cfg.geometry.dx})).core_options(geometry.generate(bad))


def test_core_overrides_are_stored_in_the_case_toml_and_read_back(tmp_path):
    cfg = load_case("dambreak", quick=True)
    sim = sr.Simulation(cfg, threads=1, core_options={"h": 1.1 * cfg.h})
    assert sim.config.core == {"h": 1.1 * cfg.h}
    path = tmp_path / "case.toml"
    path.write_text(sim.config.to_toml())
    back = config_mod.CaseConfig.from_toml(path)
    assert back.core == sim.config.core
    assert back.core_options(geometry.generate(back))["h"] == 1.1 * cfg.h


def test_the_kernel_axis_of_the_specialisations_is_the_kernel_option():
    sys.path.insert(0, str(REPO / "tools"))
    try:
        import gen_specialisations
        import tomllib
        table = tomllib.loads((REPO / "fortran" / "specialisations.toml").read_text())
        axes = gen_specialisations.resolve_axes(table["axes"], core_schema.TABLE)
    finally:
        sys.path.pop(0)
    assert axes["kernel_kind"]["names"] == list(core_schema.codes("kernel"))
    assert axes["kernel_kind"]["values"] == [f"kernel_{k}" for k in core_schema.codes("kernel")]


def test_the_compiled_options_module_is_the_one_the_table_generates(tmp_path):
    """The build step regenerates the Fortran module whenever the table changes: the copy in the
    build tree is the generator's output for the table as it is now."""
    built = sorted((REPO / "build").glob("*/sph_options.f90")) if (REPO / "build").is_dir() else []
    if not built:
        pytest.skip("no meson build tree (not an editable install)")
    sys.path.insert(0, str(REPO / "tools"))
    try:
        import gen_options
    finally:
        sys.path.pop(0)
    out = tmp_path / "sph_options.f90"
    gen_options.write(core_schema.TABLE, REPO / "fortran" / "sph_options_relations.inc", out)
    assert out.read_text() == built[0].read_text()
    for name in OPTIONS:
        assert f":: {name}" in out.read_text(), name


def test_a_per_axis_override_may_name_the_first_axes_only():
    cfg = load_case("dambreak", quick=True).with_overrides({"core.gravity": [0.0, -9.0]})
    v = cfg.core_options(geometry.generate(cfg))
    assert v["gravity"] == [0.0, -9.0, 0.0]
    with pytest.raises(ConfigError, match="must be a list of 1 to 3 numbers"):
        cfg.with_overrides({"core.gravity": [0.0, 0.0, -9.0, 1.0]})


def test_a_probe_position_error_names_the_axes_of_the_dimension():
    with pytest.raises(ConfigError, match=r"\[x, z\] in this dimension"):
        load_case("still_water", quick=True, overrides={"probes.pressure": [[0.1]]})
    with pytest.raises(ConfigError, match=r"\[x, y\] in this dimension"):
        load_case("condition8", quick=True, dim=3, overrides={"probes.wave": [[0.1, 0.2, 0.3]]})
