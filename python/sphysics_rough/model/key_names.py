"""The names of case parameters as a user may give them: the aliases (the literature's names for
the case file's) and the nearest names to one that is no parameter (a typo).

An alias is accepted wherever a parameter is named: a dotted name (``--set roughness.cd=0.5``
in run, sweep and calibrate, a sweep file's [grid] and [set], ``CaseConfig.with_overrides`` and
``load_case(overrides=...)`` in Python, ``sphysics-rough describe roughness.cd``) and a case file's
table (``[roughness] cd = 0.5``); it always means its parameter, which is the name every file the
package writes uses (case.toml, the sweep tables).
"""
from __future__ import annotations

import difflib

#: alias -> the case file's dotted name (names used in the issue tracker and the literature)
ALIASES = {"roughness.cd": "bed.drag_cd", "bed.cd": "bed.drag_cd"}


def canonical(name: str) -> str:
    """The case file's dotted name for ``name`` (an alias resolved; any other name as given)."""
    return ALIASES.get(name, name)


def resolve_table_aliases(data: dict) -> dict:
    """A case's nested tables with aliased keys moved to their parameter ([roughness] cd ->
    [bed] drag_cd; a table left empty is dropped); ValueError when both names are given."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for alias, name in ALIASES.items():
        a_sec, a_key = alias.split(".")
        sec, key = name.split(".")
        table = out.get(a_sec)
        if not isinstance(table, dict) or a_key not in table:
            continue
        target = out.setdefault(sec, {})
        if not isinstance(target, dict):
            continue   # (the section's own check names it)
        if key in target:
            raise ValueError(f"{alias} and {name} are both given: {alias} is another name of {name}, give one")
        target[key] = table.pop(a_key)
        if not table and a_sec != sec:
            del out[a_sec]
    return out


def nearest(name: str, names, n: int = 3) -> list[str]:
    """The names nearest to ``name``, best first, and only those about as near as the best
    (bed.drag_c: bed.drag_cd, not bed.wall_drag_cd too); a bare key name finds its dotted names
    (drag_cd -> bed.drag_cd); the aliases are candidates too, shown as their parameter."""
    names = list(dict.fromkeys(list(names) + list(ALIASES)))
    tail = name.rpartition(".")[2]
    score = {}
    for candidate in names:
        c_tail = candidate.rpartition(".")[2]
        s = 1.0 if c_tail == name else max(difflib.SequenceMatcher(None, name, candidate).ratio(),
                                           difflib.SequenceMatcher(None, tail, c_tail).ratio() - 0.05)
        shown = canonical(candidate)
        if shown != name and s >= 0.6:
            score[shown] = max(score.get(shown, 0.0), s)
    ranked = sorted(score, key=lambda c: -score[c])
    return [c for c in ranked if score[c] >= score[ranked[0]] - 0.05][:n] if ranked else []


def did_you_mean(name: str, names) -> str:
    """``"did you mean 'bed.drag_cd'? "`` for a name that is not one of ``names``, or ""."""
    near = nearest(name, names)
    return f"did you mean {' or '.join(repr(c) for c in near)}? " if near else ""


__all__ = ["ALIASES", "canonical", "resolve_table_aliases", "nearest", "did_you_mean"]
