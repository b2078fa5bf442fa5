"""The doc site (mkdocs.yml, docs/): it builds with warnings as errors (mkdocs --strict) and holds
the case reference and the API reference; the tutorial's commands and Python names exist."""
from __future__ import annotations

import ast
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import sphysics_rough as sr
from sphysics_rough import command

REPO = Path(__file__).resolve().parents[1]
TUTORIAL = REPO / "docs" / "tutorial.md"
DOC_TOOLS = ("mkdocs", "mkdocstrings", "mkdocstrings_handlers.python", "material")


def _missing_doc_tools() -> list[str]:
    out = []
    for name in DOC_TOOLS:
        try:
            found = importlib.util.find_spec(name) is not None
        except ModuleNotFoundError:
            found = False
        if not found:
            out.append(name)
    return out


@pytest.mark.skipif(bool(_missing_doc_tools()), reason=f"doc tools not installed ({', '.join(_missing_doc_tools())}): "
                    "pip install 'sphysics_rough[docs]'")
def test_doc_site_builds_without_warnings(tmp_path):
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(REPO / "mkdocs.yml"),
                           "-d", str(site)], capture_output=True, text=True, cwd=REPO, env=env, timeout=300)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-3000:]
    assert not [ln for ln in log.splitlines() if ln.startswith(("WARNING", "ERROR"))], log[-3000:]
    for page in ("index.html", "tutorial/index.html", "reference/case-keys/index.html", "reference/api/index.html",
                 "roughness/index.html", "reference/case.schema.json"):
        assert (site / page).is_file(), page
    api = (site / "reference" / "api" / "index.html").read_text()
    for name in ("sphysics_rough.model.cases.load_case", "sphysics_rough.core.simulation.Simulation.run",
                 "sphysics_rough.instruments.run_folder.Run.profile", "sphysics_rough.core.io.read_snapshot"):
        assert f'id="{name}"' in api, name
    assert "geometry.dx" in (site / "reference" / "case-keys" / "index.html").read_text() or \
        "particle spacing" in (site / "reference" / "case-keys" / "index.html").read_text()


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", TUTORIAL.read_text(), flags=re.S)


def test_tutorial_commands_exist_with_their_options():
    lines = [ln.split("#")[0].split() for block in _blocks("bash") for ln in block.splitlines()]
    lines = [ln for ln in lines if ln and ln[0] == "sphysics-rough"]
    assert len(lines) >= 5
    helps = {}
    for words in lines:
        sub = words[1] if words[1] in command.SUBCOMMANDS else "run"
        if sub not in helps:
            proc = subprocess.run([sys.executable, "-m", "sphysics_rough", sub, "--help"], capture_output=True,
                                  text=True, timeout=120)
            assert proc.returncode == 0, proc.stderr[-500:]
            helps[sub] = proc.stdout
        for flag in (w.split("=")[0] for w in words if w.startswith("--")):
            assert re.search(rf"{re.escape(flag)}\b", helps[sub]), (" ".join(words), flag)


def test_tutorial_python_uses_names_that_exist():
    code = "\n".join(_blocks("python"))
    tree = ast.parse(code)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "sr":
            assert hasattr(sr, node.attr), f"sr.{node.attr}"
        if isinstance(node, ast.ImportFrom) and node.module.startswith("sphysics_rough"):
            module = __import__(node.module, fromlist=["_"])
            for alias in node.names:
                assert hasattr(module, alias.name), f"{node.module}.{alias.name}"
    for method in re.findall(r"\brun\.(\w+)\(", code):
        assert hasattr(sr.Run, method), f"Run.{method}"
