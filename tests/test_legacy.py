"""Upstream SPHysics 2D file formats (sphysics_rough.legacy): INDAT / IPART reading and
writing, and starting a run from upstream's particles."""
from __future__ import annotations

import lzma
from pathlib import Path

import numpy as np
import pytest

from sphysics_rough import legacy
from sphysics_rough.case import load_case
from sphysics_rough.model.geometry import generate

DATA = Path(__file__).resolve().parent / "regression" / "data"


def test_indat_fields():
    p = legacy.read_indat(DATA / "A" / "INDAT")
    assert (p["i_kernel"], p["i_algorithm"], p["i_viscos"], p["iBC"]) == (5, 1, 1, 2)
    assert (p["np"], p["nb"], p["nbf"]) == (5123, 801, 801)
    assert p["h"] == pytest.approx(0.0390322953, rel=1e-9)
    assert p["B"] == pytest.approx(280285.719, rel=1e-9)
    assert p["ndt_DBCPerform"] == 1


def test_ipart_round_trips_byte_for_byte(tmp_path):
    """Upstream's 7e16.8 lines are reproduced exactly by the writer."""
    text = lzma.decompress((DATA / "A" / "IPART.xz").read_bytes()).decode()
    (tmp_path / "IPART").write_text(text)
    parts = legacy.read_ipart(tmp_path / "IPART", precision="double")
    legacy.write_ipart(tmp_path / "IPART.out", parts)
    assert (tmp_path / "IPART.out").read_text() == text


def test_single_precision_reading_rounds_to_float32():
    parts = legacy.read_ipart(DATA / "A" / "IPART.xz", precision="single")
    for v in parts.values():
        assert np.array_equal(v, v.astype(np.float32).astype(np.float64))
    assert len(parts["x"]) == 5123


def test_fortran_e_format():
    assert legacy.fortran_e(1000.0) == "  0.10000000E+04"
    assert legacy.fortran_e(-9.99999975e-05) == " -0.99999998E-04"
    assert legacy.fortran_e(0.0) == "  0.00000000E+00"


def test_case_written_here_reads_back(tmp_path):
    cfg = load_case("dambreak").quick_variant()
    ps = generate(cfg)
    legacy.write_case(tmp_path, cfg, ps)
    case = legacy.read_case(tmp_path, precision="double")
    nb = int(np.count_nonzero(ps.kind == 1))
    assert case.params["nb"] == nb and case.params["np"] == ps.n
    assert case.params["h"] == pytest.approx(cfg.h, rel=1e-15)
    order = np.argsort(ps.kind != 1, kind="stable")
    # 8 significant digits in IPART
    assert np.allclose(case.particles["x"], ps.pos[order, 0], rtol=1e-7, atol=1e-9)
    assert np.allclose(case.particles["rho"], ps.rho[order], rtol=1e-7)
    sim = legacy.simulation(case, profile="default")
    sim.advance(1e30, 2)
    assert sim.step == 2


def test_unsupported_upstream_option_is_named(tmp_path):
    text = (DATA / "A" / "INDAT").read_text().splitlines()
    text[0] = "           1"          # Gaussian kernel
    (tmp_path / "INDAT").write_text("\n".join(text) + "\n")
    (tmp_path / "IPART.xz").write_bytes((DATA / "A" / "IPART.xz").read_bytes())
    with pytest.raises(ValueError, match="i_kernel = 1"):
        legacy.simulation(tmp_path)


def test_truncated_ipart_is_an_error(tmp_path):
    (tmp_path / "IPART").write_text("  0.1E+00  0.2E+00\n")
    with pytest.raises(ValueError, match="7 values per particle"):
        legacy.read_ipart(tmp_path / "IPART")
