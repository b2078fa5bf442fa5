"""The packaged cases (cases/*.toml, installed beside the package) and loading one by name,
with its quick variant, a preset, another dimension or overrides."""
from __future__ import annotations

from pathlib import Path

from .config import CaseConfig


def cases_dir() -> Path:
    """The folder of packaged cases (installed beside the package, or the checkout's cases/)."""
    here = Path(__file__).resolve().parents[1]   # the package folder
    for candidate in (here / "cases", here.parents[1] / "cases"):
        if candidate.is_dir() and any(candidate.glob("*.toml")):
            return candidate
    raise FileNotFoundError(f"no cases folder found next to {here}")


def available_cases() -> dict[str, Path]:
    return {p.stem: p for p in sorted(cases_dir().glob("*.toml"))}


def load_case(name: str, quick: bool = False, overrides: dict | None = None, preset: str | None = None,
              dim: int | None = None) -> CaseConfig:
    """A case by name (from cases/) or by path to a TOML file, optionally its quick variant."""
    path = Path(name)
    if not (path.suffix == ".toml" and path.is_file()):
        cases = available_cases()
        if name not in cases:
            raise ValueError(f"unknown case {name!r}: available cases are {', '.join(cases)} "
                             f"(or give a path to a .toml file)")
        path = cases[name]
    cfg = CaseConfig.from_toml(path)
    if dim is not None and dim != cfg.dim:
        # a case offers another dimension through its preset of that name ("3d")
        key = f"{dim}d"
        if key not in cfg.presets:
            raise ValueError(f"dim = {dim} is not offered by case {cfg.name!r}: its presets are "
                             f"{', '.join(cfg.presets) or 'none'}")
        cfg = cfg.preset(key)
    if preset:
        cfg = cfg.preset(preset)
    if quick:
        cfg = cfg.quick_variant()
    if overrides:
        cfg = cfg.with_overrides(overrides)
    return cfg


__all__ = ["available_cases", "cases_dir", "load_case"]
