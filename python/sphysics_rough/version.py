"""The package version (one place; the build's version is meson.build's) and, when run from a
checkout, the git commit (provenance in every file the package writes)."""
import functools
import subprocess
from pathlib import Path

__version__ = "0.1.0"


@functools.lru_cache(maxsize=1)
def commit() -> str:
    """The git commit of the package's source tree (with "-dirty" for local edits), or "" when
    the package is not run from a checkout (an installed wheel)."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "describe", "--always", "--dirty", "--abbrev=12"],
                             capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""
