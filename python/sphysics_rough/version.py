"""The package version (one place; the build's version is meson.build's) and the git commit
(provenance in every file the package writes): the checkout's own when run from one, else the one
meson baked in when the package was built (sphysics_rough/_build_info.py, an installed wheel)."""
import functools
import importlib
import subprocess
from pathlib import Path

__version__ = "0.1.0"


def source_checkout() -> Path | None:
    """The project's checkout when the package runs from its source tree (python/sphysics_rough
    beside meson.build), else None (an installed package, even inside someone else's git repo)."""
    here = Path(__file__).resolve().parent
    root = here.parents[1]
    return root if here.parent.name == "python" and (root / "meson.build").is_file() else None


def built_commit() -> str:
    """The commit meson baked in at build time ("" without one: built from an sdist, or an old build)."""
    try:
        _build_info = importlib.import_module(f"{__package__}._build_info")
    except ImportError:
        return ""
    return str(getattr(_build_info, "COMMIT", "") or "")


@functools.lru_cache(maxsize=1)
def commit() -> str:
    """The git commit of the package: its checkout's (with "-dirty" for local edits) when run
    from one, else the one baked in at build time, else ""."""
    root = source_checkout()
    return (_git_describe(root) if root is not None else "") or built_commit()


def _git_describe(here: Path) -> str:
    try:
        out = subprocess.run(["git", "-C", str(here), "describe", "--always", "--dirty", "--abbrev=12"],
                             capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""
