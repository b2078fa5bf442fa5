"""Packaging without building a wheel: wheels are portable by default (the meson option `native`
is off unless asked; the local editable build of tools/setup.sh asks), and the commit is baked in
at configure time (sphysics_rough/_build_info.py), which version.commit() reads where the package
is no checkout (an installed wheel)."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from sphysics_rough import version

REPO = Path(__file__).resolve().parents[1]


def test_wheels_are_portable_unless_native_is_asked_for():
    options = (REPO / "meson.options").read_text()
    native = re.search(r"option\('native',\s*type:\s*'boolean',\s*value:\s*(\w+)", options)
    assert native and native.group(1) == "false"
    build = (REPO / "meson.build").read_text()
    guarded = re.search(r"if get_option\('native'\)\n(.*?)\nendif", build, re.S).group(1)
    assert "-march=native" in guarded and build.count("-march=native") == 1   # (only there)
    assert "-Csetup-args=-Dnative=true" in (REPO / "tools" / "setup.sh").read_text()   # the local build's flags


def test_the_commit_is_baked_in_at_configure_time():
    build = (REPO / "meson.build").read_text()
    assert "configure_file(input: 'python/sphysics_rough/_build_info.py.in', output: '_build_info.py'" in build
    from sphysics_rough import _build_info   # (generated into the build folder by this install)
    described = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                               text=True)
    if described.returncode == 0 and _build_info.COMMIT:
        assert re.fullmatch(r"[0-9a-f]{12}(-dirty)?", _build_info.COMMIT)


def test_commit_falls_back_to_the_baked_value(monkeypatch):
    import sphysics_rough._build_info as info
    monkeypatch.setattr(version, "source_checkout", lambda: None)
    monkeypatch.setattr(info, "COMMIT", "0123456789ab")
    assert version.commit.__wrapped__() == "0123456789ab"
    monkeypatch.setitem(sys.modules, "sphysics_rough._build_info", None)   # (built without one)
    assert version.commit.__wrapped__() == ""


def test_an_installed_package_inside_another_git_repo_reports_its_own_commit(tmp_path):
    """A wheel installed in a venv inside someone's project: not that project's commit, the baked one."""
    if shutil.which("git") is None:
        pytest.skip("no git")
    repo = tmp_path / "their_project"
    site = repo / ".venv" / "lib" / "site-packages"
    pkg = site / "sphysics_rough"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    shutil.copy(version.__file__, pkg / "version.py")
    (pkg / "_build_info.py").write_text('COMMIT = "feedfacecafe"\n')
    env = {"GIT_AUTHOR_NAME": "x", "GIT_AUTHOR_EMAIL": "x@x", "GIT_COMMITTER_NAME": "x",
           "GIT_COMMITTER_EMAIL": "x@x", "PATH": "/usr/bin:/bin"}
    subprocess.run(["git", "init", "-q", str(repo)], check=True, env=env)
    subprocess.run(["git", "-C", str(repo), "commit", "-q", "--allow-empty", "-m", "theirs"], check=True, env=env)
    out = subprocess.run([sys.executable, "-S", "-c", f"import sys; sys.path.insert(0, {str(site)!r}); "
                          "from sphysics_rough import version; print(version.commit())"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "feedfacecafe"


def test_from_the_checkout_the_commit_is_the_live_one():
    if version.source_checkout() is None:
        pytest.skip("not run from the checkout")
    live = subprocess.run(["git", "-C", str(REPO), "describe", "--always", "--dirty", "--abbrev=12"],
                          capture_output=True, text=True)
    if live.returncode == 0:
        assert version.commit.__wrapped__() == live.stdout.strip()
