"""The optional extras (pyproject.toml [project.optional-dependencies]) and the one-line answer
when a feature's extra is missing: which ``pip install`` fixes it, instead of an ImportError
traceback from deep inside a library.

    extras.require("sweep", "sphysics-rough sweep")   # MissingExtra if dask, distributed or pyarrow is missing

Every optional import of the package goes through :func:`require` or :func:`module` (the suite
checks that no other module imports an extra's modules at the top).
"""
from __future__ import annotations

import importlib

from .errors import MissingExtra

#: extra -> the modules it provides (the import names) and what needs it
EXTRAS = {
    "sweep": (("dask", "distributed", "pyarrow"), "parameter sweeps, calibration and ensembles (Dask, Parquet tables)"),
    "xarray": (("xarray", "h5netcdf"), "labelled datasets (xarray over the HDF5 files)"),
    "vtk": (("meshio",), "VTU files for ParaView (export --vtk)"),
    "mpi": (("mpi4py",), "one run over several processes (mpirun)"),
    "docs": (("mkdocs", "mkdocstrings"), "the doc site (mkdocs build)"),
}


def install_hint(extra: str) -> str:
    """The command that installs an extra."""
    return f"pip install 'sphysics_rough[{extra}]'"


def missing(extra: str) -> list[str]:
    """The modules of ``extra`` that cannot be imported here."""
    names, _ = EXTRAS[extra]
    out = []
    for name in names:
        try:
            importlib.import_module(name)
        except ImportError:
            out.append(name)
    return out


def message(extra: str, what: str, modules: list[str]) -> str:
    """The one line: what needs which missing modules of which extra, and the pip install."""
    return (f"{what} needs {', '.join(modules)} from the optional [{extra}] extra, which is not installed: "
            f"{install_hint(extra)}")


def require(extra: str, what: str) -> None:
    """MissingExtra (one line) unless every module of ``extra`` can be imported; ``what`` names
    the feature ("sphysics-rough sweep", "Run.probe_dataset")."""
    gone = missing(extra)
    if gone:
        raise MissingExtra(message(extra, what, gone), name=gone[0])


def module(name: str, extra: str, what: str):
    """``import name`` (a module of ``extra``), or MissingExtra naming the pip install."""
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        if exc.name is not None and exc.name.split(".")[0] != name.split(".")[0]:
            raise   # (the module is there but broken: its own error)
        raise MissingExtra(message(extra, what, [name]), name=name) from None


def hint_for(exc: BaseException) -> str | None:
    """The one-line answer to an ImportError of an extra's module raised anywhere, None for any
    other error (a command's last guard)."""
    if isinstance(exc, MissingExtra):
        return str(exc)
    if not isinstance(exc, ImportError) or not exc.name:
        return None
    top = exc.name.split(".")[0]
    for extra, (names, what) in EXTRAS.items():
        if top in names:
            return message(extra, what, [top])
    return None


__all__ = ["EXTRAS", "MissingExtra", "hint_for", "install_hint", "missing", "module", "require"]
