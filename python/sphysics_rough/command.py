"""The console command ``sphysics-rough`` (and ``python -m sphysics_rough``): one entry point
with a subcommand per job. Each subcommand is its module's own command line, so
``sphysics-rough report RUN`` and ``python -m sphysics_rough.instruments.report RUN`` are the same.

    sphysics-rough run condition8 [--dim 3] [--until 20] ...   (the case runner; `run` may be left out)
    sphysics-rough sweep ...        parameter sweeps on Dask
    sphysics-rough ensembles ...    compare round-off ensembles (sweeps run with --members N)
    sphysics-rough calibrate ...    calibration on Table 3.1 conditions
    sphysics-rough tradeoff ...     the speed/accuracy study
    sphysics-rough stability ...    the stability edges and their table
    sphysics-rough report RUN       instrument figures and the measured-vs-simulated table
    sphysics-rough export RUN       XDMF / VTK for ParaView
    sphysics-rough warmstarts       the packaged developed states (--warm-start)
    sphysics-rough describe [KEY]   the case keys: type, unit, default, range, meaning

The parser is argparse's: one subparser per subcommand, filled by its module's
``build_parser`` (so ``sphysics-rough run --help`` says ``usage: sphysics-rough run ...``), and
only for the subcommand given: ``--version`` and ``--help`` import nothing beyond this module and
the version (no numpy, pandas or Fortran core: the package's names load on first use).
``sphysics-rough completion bash`` prints a completion script made from the whole tree.

A first word that is neither a subcommand, an option, a packaged case nor a case file (a typo:
``swep``) is answered with the nearest names, exit status 2, instead of being run as a case; an
optional extra that a subcommand needs and does not find is one line naming its ``pip install``.
"""
from __future__ import annotations

import argparse
import difflib
import importlib
import sys
from pathlib import Path

from . import cli
from .version import __version__

#: subcommand -> (module, one line)
SUBCOMMANDS = {
    "run": ("case", "run a case (a Table 3.1 condition, a TOML file, a named case); --list shows them"),
    "sweep": ("studies.sweep", "sweep case parameters (Dask: local or a scheduler)"),
    "ensembles": ("studies.ensembles", "compare round-off ensembles (sweeps run with --members N)"),
    "calibrate": ("studies.calibrate", "calibrate a parameter on some conditions and predict the others"),
    "tradeoff": ("studies.tradeoff", "measure the speed/accuracy trade of resolution, kernel and time step"),
    "stability": ("studies.stability", "run the stability edges (extreme parameters) and tabulate the outcomes"),
    "report": ("instruments.report", "instrument figures and the measured-vs-simulated table of a run"),
    "export": ("core.export", "write a run's snapshots for ParaView/VisIt (XDMF, VTK)"),
    "warmstarts": ("model.warmstart", "list the packaged developed states that --warm-start starts from"),
    "describe": ("describe", "what a case key means: type, unit, default, range (--json-schema: for editors)"),
    "completion": ("completion", "print a shell completion script (bash, zsh): subcommands, options, case names"),
}


def parser(load=()) -> argparse.ArgumentParser:
    """The command's parser: a subparser per subcommand; those named in ``load`` (or all, for
    ``load="all"``) filled with their module's options (importing the module), the others bare."""
    ap = cli.Parser(prog=cli.PROG, description="sphysics_rough: SPH of turbulent open-channel flow "
                                 "over a rough bed.", epilog=f"`{cli.PROG} SUBCOMMAND --help` shows its options; "
                                 f"`{cli.PROG} CASE ...` is `run CASE ...`.")
    ap.add_argument("--version", action="version", version=f"{cli.PROG} {__version__}")
    sub = ap.add_subparsers(dest="subcommand", metavar="SUBCOMMAND", title="subcommands")
    ap.subcommands = {}   # name -> its subparser
    for name, (module, text) in SUBCOMMANDS.items():
        child = ap.subcommands[name] = sub.add_parser(name, help=text, description=text)
        if load == "all" or name in load:
            importlib.import_module(f".{module}", __package__).build_parser(child)
    return ap


def _is_case(word: str) -> bool:
    """Whether `word` is what `run` takes as its case: a packaged case's name or a case file."""
    if word.endswith(".toml") or "/" in word or Path(word).is_file():
        return True   # (a missing file is the case runner's to report)
    from .model.cases import available_cases
    return word in available_cases()


def unknown_word(word: str) -> str:
    """The answer to a first word that is no subcommand and no case: the nearest names and all."""
    from .model.cases import available_cases
    cases = list(available_cases())
    names = list(SUBCOMMANDS) + cases
    near = difflib.get_close_matches(word, names, n=3, cutoff=0.6)
    if near:   # the best and those as near as it (conditon8: condition8, not condition7 too)
        ratio = {n: difflib.SequenceMatcher(None, word, n).ratio() for n in near}
        near = [n for n in near if ratio[n] >= ratio[near[0]] - 0.05]
    hint = f"did you mean {' or '.join(repr(n) for n in near)}? " if near else ""
    return (f"sphysics-rough: {word!r} is neither a subcommand nor a case: {hint}"
            f"the subcommands are {', '.join(SUBCOMMANDS)}; the cases are {', '.join(cases)}, "
            f"or a path to a case .toml (`sphysics-rough --help`, `sphysics-rough run --list`)")


def main(argv: list[str] | None = None) -> int:
    as_program = argv is None
    try:
        return _dispatch(sys.argv[1:] if argv is None else list(argv))
    finally:
        if as_program:
            cli.ignore_interrupts_at_exit(True)


def _dispatch(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help", "--version"):
        try:
            parser().parse_args(argv or ["--help"])
        except SystemExit as exc:   # (help and version print and exit: here they return)
            return int(exc.code or 0)
    if argv[0] in SUBCOMMANDS:
        name, rest = argv[0], argv[1:]
    elif argv[0].startswith("-") or _is_case(argv[0]):
        name, rest = "run", argv   # `sphysics-rough condition8 ...` is `run condition8 ...`
    else:
        print(unknown_word(argv[0]), file=sys.stderr)
        return 2
    module = importlib.import_module(f".{SUBCOMMANDS[name][0]}", __package__)
    try:   # the subcommand's own subparser (prog "sphysics-rough NAME"), filled by its module
        return int(module.main(rest, parser=parser().subcommands[name]) or 0)
    except ImportError as exc:
        from . import extras
        hint = extras.hint_for(exc)
        if hint is None:
            raise
        print(f"{cli.PROG} {name}: {hint}", file=sys.stderr)
        return 2
