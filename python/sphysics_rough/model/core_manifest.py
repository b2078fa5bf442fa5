"""The core manifest (core_manifest.toml, beside the option table): the facts of the Fortran core
that Python reads too, declared once. tools/gen_manifest.py writes the Fortran module
sph_manifest from the same file at build time.

- DIAGNOSTICS: the diagnostics row of the core (api_diagnostics), in its order: name, unit
  (UDUNITS, "{w}" = " m-1" in 2D), long name;
- ERRORS: the core's error codes -> (name, exception class name, doc);
- PROBE_CODES: probe kind name -> the core's code (model/probe_kinds.py declares the rest);
- PARTICLE_ARRAYS: the per-particle arrays of a run's state: name, shape per particle, type,
  checkpoint ("required" / "optional");
- CONSTANTS: physical constants both languages use (kappa).

This module imports nothing of the package.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:   # Python 3.10
    import tomli as tomllib

MANIFEST_FILE = Path(__file__).with_name("core_manifest.toml")
_ROWS = tomllib.loads(MANIFEST_FILE.read_text(encoding="utf-8"))


@dataclass(frozen=True)
class Diagnostic:
    name: str
    unit: str
    long_name: str


@dataclass(frozen=True)
class CoreError:
    code: int
    name: str
    exception: str
    doc: str


@dataclass(frozen=True)
class ParticleArray:
    name: str
    shape: str           # per particle: "1", "dim", "dim*dim", "2*dim+1", "3"
    type: str = "real"   # or "integer"
    checkpoint: str = "required"

    def width(self, dim: int) -> int:
        """Values per particle in dimension dim."""
        return {"1": 1, "dim": dim, "dim*dim": dim * dim, "2*dim+1": 2 * dim + 1, "3": 3}[self.shape]


DIAGNOSTICS: tuple[Diagnostic, ...] = tuple(Diagnostic(**row) for row in _ROWS["diagnostic"])
DIAGNOSTIC_NAMES: tuple[str, ...] = tuple(d.name for d in DIAGNOSTICS)
ERRORS: dict[int, CoreError] = {row["code"]: CoreError(**row) for row in _ROWS["error"]}
PROBE_CODES: dict[str, int] = {row["name"]: row["code"] for row in _ROWS["probe_kind"]}
PARTICLE_ARRAYS: tuple[ParticleArray, ...] = tuple(ParticleArray(**row) for row in _ROWS["particle_array"])
CONSTANTS: dict[str, float] = dict(_ROWS["constants"])

__all__ = ["DIAGNOSTICS", "DIAGNOSTIC_NAMES", "ERRORS", "PROBE_CODES", "PARTICLE_ARRAYS", "CONSTANTS",
           "Diagnostic", "CoreError", "ParticleArray", "MANIFEST_FILE"]
