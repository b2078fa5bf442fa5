"""Fixtures of the regression suite against upstream SPHysics 2D v2.2 (data/: compact copies
of the reference runs, made by tools/make_regression_data.py; README.md there).

Every test here is marked ``regression`` (``pytest -m regression`` runs them alone). Tests
marked ``long`` (1000 steps of most configurations, 5000-step global quantities, about 6
minutes on one core) are skipped in the default run unless SPHYSICS_REGRESSION_LONG=1 is set
or the marker expression names ``long`` (``pytest -m long``).
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    here = Path(__file__).resolve().parent
    run_long = os.environ.get("SPHYSICS_REGRESSION_LONG") == "1" or "long" in (config.option.markexpr or "")
    skip = pytest.mark.skip(reason="long regression run: set SPHYSICS_REGRESSION_LONG=1 or use -m long")
    for item in items:
        if here not in Path(str(item.fspath)).resolve().parents:
            continue
        if "long" in item.keywords and not run_long:
            item.add_marker(skip)


@pytest.fixture(scope="session", autouse=True)
def _one_thread():
    from sphysics_rough.core._binding import set_num_threads
    set_num_threads(1)
