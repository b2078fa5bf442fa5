"""The pair terms (fortran/terms/) and the generator that fuses them into the rates frame
(tools/gen_specialisations.py, fortran/specialisations.toml): the table and the files agree, every
term says what it reads, and the generator refuses a table it cannot honour, by name. (Each term's
numbers: ftest/test_terms.f90 against brute-force pair sums, through tests/test_fortran_units.py.)"""
import copy
import re
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FORTRAN = REPO / "fortran"
OPTIONS = REPO / "python" / "sphysics_rough" / "model" / "core_options.toml"
sys.path.insert(0, str(REPO / "tools"))
import gen_specialisations as gen  # noqa: E402
sys.path.pop(0)

try:
    import tomllib
except ImportError:   # Python 3.10
    import tomli as tomllib


@pytest.fixture(scope="module")
def table():
    t = tomllib.loads((FORTRAN / "specialisations.toml").read_text())
    return t, gen.resolve_axes(t["axes"], OPTIONS)


def test_every_term_file_has_its_row_and_every_row_its_file(table):
    t, _ = table
    rows = [term["name"] for term in t["family"]["rates"]["term"]]
    files = sorted(p.stem for p in (FORTRAN / "terms").glob("*.inc"))
    assert sorted(rows) == files
    assert len(set(rows)) == len(rows)


def test_every_term_states_its_formula_inputs_and_slots():
    for path in sorted((FORTRAN / "terms").glob("*.inc")):
        header, sections = gen.split_sections(path, FORTRAN)
        lists = gen.header_lists(header)
        assert len(header) >= 3, path.name            # what, formula, reference
        assert lists["reads"], path.name
        assert lists["sets"] + lists["adds"] + lists["writes"], path.name
        assert set(sections) <= {"locals", "shared", "setup", "start", "image", "coef", "pair", "slots", "sums",
                                 "finish", "finish_boundary", "store", "boundary"}, path.name


def test_no_ordinal_tests_of_the_pair_physics_or_the_viscosity_codes():
    """The codes are names: a new value must not fall into a `>=` range by accident."""
    sources = [FORTRAN / "sph_rates_body.inc", *sorted((FORTRAN / "terms").glob("*.inc")),
               FORTRAN / "sph_solver.f90", FORTRAN / "sph_forces.f90"]
    for path in sources:
        text = path.read_text()
        assert not re.search(r"(pair_kind|viscosity|visc)\s*[<>]=?\s*\w", text), path.name


def test_each_specialisation_fuses_the_terms_its_axis_values_switch_on(table):
    t, axes = table
    fam = t["family"]["rates"]
    body = "\n".join(gen.fused_body(fam, {"ndim": "3d", "kernel_kind": "wendland", "pair_kind": "artificial",
                                          "pair_real": "double"}, axes, FORTRAN))
    assert "! terms: continuity, pressure_symmetric, viscosity_artificial," in body
    assert "tau_i" not in body and "velocity_gradient" not in body.split("\n")[0]
    # the gather copies what the included terms read: the sound speed, no eddy viscosity
    assert "n_sound(k) = pf(" in body and "n_nu_t(k) = pf(" not in body
    # a run-time switch is a shared logical, set once before the loop
    assert "on_tensile = prm%tensile" in body and re.search(r"shared\([^)]*on_tensile", body)


def test_a_probe_starts_the_slots_no_term_of_it_sets_from_zero(table):
    t, axes = table
    fam = t["family"]["rates"]
    body = "\n".join(gen.fused_body(fam, {"ndim": "2d", "kernel_kind": "wendland", "pair_kind": "laminar",
                                          "pair_real": "double"}, axes, FORTRAN, only=["viscosity_laminar"]))
    for zero in ("t_acc(k, :) = 0.0_rk", "t_drho(k) = 0.0_rk", "t_xsph(k, :) = 0.0_rk", "t_vmax(k) = 0.0_rk"):
        assert zero in body


def test_the_generator_refuses_an_unknown_axis_value_naming_the_valid_ones(table):
    t, axes = table
    fam = copy.deepcopy(t["family"]["rates"])
    fam["term"][2]["when"] = {"pair_kind": ["artifical"]}
    with pytest.raises(SystemExit, match="pair_kind has no value artifical; valid: artificial, laminar"):
        gen.fused_body(fam, {"ndim": "2d", "kernel_kind": "wendland", "pair_kind": "laminar", "pair_real": "double"},
                       axes, FORTRAN)


def test_the_generator_refuses_a_switched_term_in_the_pair_pass_and_unlisted_reads(table, tmp_path):
    t, axes = table
    combo = {"ndim": "2d", "kernel_kind": "wendland", "pair_kind": "laminar", "pair_real": "double"}
    fam = copy.deepcopy(t["family"]["rates"])
    next(term for term in fam["term"] if term["name"] == "xsph")["flag"] = "prm%tensile"
    with pytest.raises(SystemExit, match="xsph has a run-time flag and a pair-pass section"):
        gen.fused_body(fam, combo, axes, FORTRAN)
    # a term that reads a neighbour field its header does not list
    terms = tmp_path / "terms"
    terms.mkdir()
    (terms / "sneaky.inc").write_text("! A term.\n! formula\n! reference\n! reads: n_mass\n! adds: t_drho\n"
                                      "!@ pair\nt_drho(k) = t_drho(k) + n_mass(k) * n_rho(k)\n")
    fam = copy.deepcopy(t["family"]["rates"])
    fam["terms"], fam["body"] = str(terms), str(FORTRAN / "sph_rates_body.inc")
    fam["term"] = [{"name": "sneaky"}]
    with pytest.raises(SystemExit, match="sneaky reads n_rho without listing it"):
        gen.fused_body(fam, combo, axes, FORTRAN)


def test_morris_viscosity_is_one_option_value_with_its_checks():
    """A new term is a term file, a table row and a choice: the case schema offers it, and a bad
    value or a missing nu0 is refused naming the parameter and what is allowed."""
    import sphysics_rough as sr
    from sphysics_rough.model import core_schema
    assert "laminar_morris" in core_schema.codes("viscosity")
    base = sr.CaseConfig.from_toml(sr.case.cases_dir() / "poiseuille.toml").quick_variant()
    assert base.with_overrides({"physics.viscosity": "laminar_morris"}).physics.viscosity == "laminar_morris"
    with pytest.raises(ValueError, match=r"physics\.viscosity.*laminar_morris"):
        base.with_overrides({"physics.viscosity": "morris"})
    with pytest.raises(ValueError, match=r"physics\.nu0.*must be > 0.*laminar_morris"):
        base.with_overrides({"physics.viscosity": "laminar_morris", "physics.nu0": 0.0})


def test_a_select_over_an_axis_must_name_every_value_without_a_default(table):
    """The kernel select (sph_kernel_eval.inc) names each kernel: a new kernel choice without its
    case stops the build with its name instead of falling into another kernel's branch."""
    _, axes = table
    body = gen.expand(FORTRAN / "sph_kernel_eval.inc")
    gen.check_axis_selects(body, axes, "sph_kernel_eval.inc")
    more = copy.deepcopy(axes)
    more["kernel_kind"]["values"].append("kernel_quintic")
    with pytest.raises(SystemExit, match="no case for kernel_quintic"):
        gen.check_axis_selects(body, more, "sph_kernel_eval.inc")
    with pytest.raises(SystemExit, match="case default"):
        gen.check_axis_selects(["select case (kernel_kind)", "case (kernel_wendland)", "case default", "end select"],
                               axes, "a body")
