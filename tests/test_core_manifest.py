"""The core manifest (python/sphysics_rough/model/core_manifest.toml): every fact the Fortran core
and Python share is declared there once. The Fortran side is generated from it (sph_manifest);
these tests check that each row means what the core computes, and that neither language restates
a fact by hand."""
from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import sphysics_rough as sr
from sphysics_rough import errors
from sphysics_rough.case import load_case
from sphysics_rough.model import core_manifest
from sphysics_rough.model.probe_kinds import PROBE_KINDS

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "python" / "sphysics_rough"
sys.path.insert(0, str(ROOT / "tools"))
import gen_manifest  # noqa: E402


def _generated() -> str:
    return gen_manifest.fortran(gen_manifest.tomllib.loads(core_manifest.MANIFEST_FILE.read_text()))


def test_the_generated_module_holds_every_row():
    text = _generated()
    for k, d in enumerate(core_manifest.DIAGNOSTICS, start=1):
        assert re.search(rf"diag_{d.name} = {k}\b", text), d.name
    assert f"n_diagnostics = {len(core_manifest.DIAGNOSTICS)}" in text
    for code, e in core_manifest.ERRORS.items():
        assert re.search(rf"err_{e.name} = {code}\b", text), e.name
    for name, code in core_manifest.PROBE_CODES.items():
        assert re.search(rf"probe_{name} = {code}\b", text), name


def test_the_hand_written_core_restates_no_manifest_fact():
    """No hand-written Fortran file defines an error code, a probe code, the diagnostics count or
    a manifest constant: they come from sph_manifest."""
    names = ([f"err_{e.name}" for e in core_manifest.ERRORS.values()]
             + [f"probe_{n}" for n in core_manifest.PROBE_CODES] + ["n_diagnostics"]
             + list(core_manifest.CONSTANTS))
    pattern = re.compile(r"parameter[^:]*::[^!\n]*\b(" + "|".join(names) + r")\s*=", re.I)
    found = {p.name: pattern.findall(p.read_text()) for p in (ROOT / "fortran").glob("*.f90")}
    assert not {k: v for k, v in found.items() if v}


def test_python_restates_no_list_of_core_facts():
    """No Python module writes out the diagnostics row or the particle arrays as a literal
    list (they are read from the manifest); a list of a few of them for a purpose of its own (what
    a snapshot holds) is not a copy of the row."""
    facts = {"diagnostics": set(core_manifest.DIAGNOSTIC_NAMES),
             "particle arrays": {a.name for a in core_manifest.PARTICLE_ARRAYS}}
    bad = []
    for path in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
                words = {e.value for e in node.elts if isinstance(e, ast.Constant) and isinstance(e.value, str)}
                for what, names in facts.items():
                    if len(words & names) >= 0.75 * len(names):
                        bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: {what}")
    assert not bad, bad


def test_the_diagnostics_row_is_what_the_core_computes(tmp_path):
    """Each diagnostic at its manifest position equals the same quantity computed here from the
    particles (2D and 3D)."""
    for case, dim in (("still_water", None), ("condition8", 3)):
        cfg = load_case(case, quick=True, dim=dim)
        sim = sr.Simulation(cfg, threads=1)
        sim.advance(1e30, 3)
        d = sim._core.diagnostics()
        assert list(d) == list(core_manifest.DIAGNOSTIC_NAMES)
        a = sim.core_arrays(["pos", "vel", "rho", "mass", "kind", "acc"])
        fluid = a["kind"] == 0
        m, v = a["mass"][fluid], a["vel"][:, fluid]
        speed = np.sqrt((v ** 2).sum(axis=0))
        assert d["mass"] == pytest.approx(m.sum(), rel=1e-12)
        assert d["boundary_mass"] == pytest.approx(a["mass"][~fluid].sum(), rel=1e-12)
        assert d["kinetic_energy"] == pytest.approx((0.5 * m * speed ** 2).sum(), rel=1e-10)
        assert d["momentum_x"] == pytest.approx((m * v[0]).sum(), rel=1e-9, abs=1e-12)
        assert d["max_speed"] == speed.max()
        assert d["rho_min"] == a["rho"][fluid].min() and d["rho_max"] == a["rho"][fluid].max()
        assert d["n_fluid"] == fluid.sum()
        assert d["max_acceleration"] == np.sqrt((a["acc"][:, fluid] ** 2).sum(axis=0)).max()


def test_the_particle_arrays_have_the_manifest_shapes():
    for case, dim in (("still_water", None), ("condition8", 3)):
        cfg = load_case(case, quick=True, dim=dim)
        sim = sr.Simulation(cfg, threads=1)
        arrays = sim.core_arrays([a.name for a in core_manifest.PARTICLE_ARRAYS])
        for a in core_manifest.PARTICLE_ARRAYS:
            got = arrays[a.name]
            width = 1 if got.ndim == 1 else got.shape[0]
            assert width == a.width(cfg.dim), a.name
            assert got.shape[-1] == sim.n_particles
            assert (got.dtype.kind == "i") == (a.type == "integer"), a.name


def test_error_codes_map_to_the_named_exceptions():
    assert set(errors.CODES) == set(core_manifest.ERRORS)
    for code, row in core_manifest.ERRORS.items():
        assert errors.CODES[code] is getattr(errors, row.exception)
    # the culprit comes from the core's field, not from the message text
    exc = errors.from_core(3, "density of some particle is off", step=1, time=0.1, particle=17)
    assert isinstance(exc, errors.DensityOutOfWindow) and exc.particle == 17
    assert errors.from_core(3, "particle 5 is off", particle=-1).particle is None


def test_a_failed_check_names_its_particle_through_the_solver(tmp_path):
    cfg = load_case("dambreak", quick=True).with_overrides({"time.rho_max_ratio": 1.0005})
    sim = sr.Simulation(cfg)
    with pytest.raises(sr.DensityOutOfWindow) as err:
        sim.run(until=0.5, output_every=0.005, output_dir=tmp_path, progress=False)
    assert err.value.particle is not None and err.value.particle >= 0
    assert f"particle {err.value.particle}" in str(err.value)


def test_probe_kinds_take_their_codes_from_the_manifest():
    assert {k: v.code for k, v in PROBE_KINDS.items()} == core_manifest.PROBE_CODES
