"""``sphysics-rough describe [KEY]``: what a case key means, from the schema.

    sphysics-rough describe                  every section and key, one line each
    sphysics-rough describe geometry.dx      one key: meaning, type, unit, default, range, geometries
    sphysics-rough describe bed              one section's keys
    sphysics-rough describe --json-schema    the JSON Schema of a case file, for editors

An unknown key is answered with one line naming the nearest keys, exit status 2. The entries are
sphysics_rough.model.case_keys'; docs/reference/case-keys.md is the same as a page.
"""
from __future__ import annotations

import argparse
import os
import sys

from . import cli
from .model import case_keys
from .model.case_json_schema import schema_text

PROG = "sphysics-rough describe"


def listing(section: str | None = None) -> str:
    """Every key (or one section's), one line each, under a line per section."""
    keys = case_keys.case_keys()
    order = [""] + list(case_keys.SECTIONS) + ["core"]
    lines = []
    for sec in order if section is None else [section]:
        title = "(top level)" if sec == "" else f"[{sec}]"
        lines.append(f"{title}  {case_keys.section_doc(sec)}")
        lines += ["  " + e.line() for e in keys if e.section == sec]
    if section is None:
        lines += [f"[{name}]  {text}" for name, text in case_keys.VARIANT_TABLES.items()]
        lines.append(f"`{PROG} KEY` prints a key's entry; `{PROG} --json-schema` the JSON Schema for editors")
    return "\n".join(lines)


def unknown(name: str) -> str:
    near = case_keys.nearest(name)
    hint = f"did you mean {' or '.join(near)}? " if near else ""
    return f"{PROG}: no case key {name!r}: {hint}(`{PROG}` lists every key)"


def build_parser(ap: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The command line (``ap``: the subparser of ``sphysics-rough describe`` to fill)."""
    ap = cli.parser(ap, "python -m sphysics_rough.describe", "What a case key means: type, unit, default, allowed "
                    "values and the geometries it applies to (from the schema).")
    cli.add_version(ap)
    ap.add_argument("key", nargs="?", help="a dotted key (geometry.dx), a section (bed) or nothing: all keys")
    ap.add_argument("--json-schema", action="store_true", help="print the JSON Schema of a case file and exit")
    return ap


def main(argv: list[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    try:
        return _main(argv, build_parser(parser))
    except BrokenPipeError:   # (`describe | head`: the reader has what it wanted)
        sys.stdout = open(os.devnull, "w")
        return 0


def _main(argv: list[str] | None, ap: argparse.ArgumentParser) -> int:
    args = ap.parse_args(argv)
    if args.json_schema:
        if args.key:
            ap.error("--json-schema takes no KEY")
        sys.stdout.write(schema_text())
        return 0
    if args.key is None:
        print(listing())
        return 0
    key = args.key.strip()
    if key in case_keys.SECTIONS or key == "core":
        print(listing(key))
        return 0
    if key in case_keys.VARIANT_TABLES:
        print(f"[{key}]  {case_keys.VARIANT_TABLES[key]}")
        return 0
    entry = case_keys.find(key)
    if entry is None:
        print(unknown(key), file=sys.stderr)
        return 2
    if entry.name != key:
        print(f"({key} is another name of {entry.name})")
    print(entry.text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
