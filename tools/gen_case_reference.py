"""Writes the case reference from the configuration schema: docs/reference/case-keys.md (the page)
and docs/reference/case.schema.json (the JSON Schema for editors, installed in the package and
printed by `sphysics-rough describe --json-schema`).

    python tools/gen_case_reference.py           # rewrite both files
    python tools/gen_case_reference.py --check   # exit 1 if either is out of date (the suite's check)

Run it after adding or changing a case key (python/sphysics_rough/model/config.py) or a core
option (core_options.toml); tests/test_case_reference.py fails until the files are regenerated.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PAGE = REPO / "docs" / "reference" / "case-keys.md"
SCHEMA = REPO / "docs" / "reference" / "case.schema.json"


def outputs() -> dict[Path, str]:
    """Each generated file and the text it must hold."""
    from sphysics_rough.model.case_json_schema import schema_text
    from sphysics_rough.model.case_keys_page import page_text
    return {PAGE: page_text(), SCHEMA: schema_text()}


def stale() -> list[Path]:
    """The generated files whose committed text differs from the schema's."""
    return [p for p, text in outputs().items() if not p.is_file() or p.read_text() != text]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Write (or --check) the case reference page and JSON Schema.")
    ap.add_argument("--check", action="store_true", help="only check: exit 1 if a file is out of date")
    args = ap.parse_args(argv)
    if args.check:
        old = stale()
        for p in old:
            print(f"{p.relative_to(REPO)} is out of date: run python tools/gen_case_reference.py", file=sys.stderr)
        return 1 if old else 0
    for path, text in outputs().items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        print(f"wrote {path.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
