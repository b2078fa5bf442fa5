"""Shared helpers for the test-suite."""
from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CASES = REPO / "cases"


@pytest.fixture(scope="session")
def cases_dir() -> Path:
    return CASES


# The layers of the suite: `pytest -m "not slow"` runs the unit layer (kernels, binding, config,
# analysis, readers; about a minute), the README's test command and CI run everything. A test
# is slow when it runs physics for seconds: the modules below, and any test marked slow itself.
SLOW_MODULES = {
    "test_3d", "test_checkpoint", "test_conservation", "test_dambreak", "test_density_relaxation",
    "test_ecosystem", "test_extremes", "test_poiseuille", "test_pressure_forms", "test_rough_channel",
    "test_still_water", "test_sweep", "test_threads", "test_tradeoff", "test_upstream_options",
    "test_global_5000", "test_periodic_channel", "test_trajectories",
}
SLOW_TESTS = {"test_disk_full_ends_the_run_cleanly", "test_disk_full_on_a_small_tmpfs",
              "test_reader_report_on_a_truncated_probe_file_does_not_hang", "test_api_second_run_into_a_locked_folder",
              "test_report_command_writes_figures_and_table", "test_probe_file_survives_a_killed_run"}


def pytest_collection_modifyitems(config, items):
    slow = pytest.mark.slow
    for item in items:
        module = item.module.__name__.rsplit(".", 1)[-1] if item.module else ""
        if module in SLOW_MODULES or item.originalname in SLOW_TESTS:
            item.add_marker(slow)
