"""Writes the specialised loop routines of the core from fortran/specialisations.toml.

usage: gen_specialisations.py TABLE OUTDIR OUTPUT [OUTPUT ...] [--options OPTION_TABLE]

For each family of the table: OUTDIR/<parent>_specialised.f90, a submodule of the parent
module holding one routine per combination of the family's axes (its body file inlined, with
the `include` lines of the body expanded, and the axis values declared as compile-time
constants) and the dispatcher, an if-chain over the run-time values whose last branch runs the
family's on_missing statement. A family's optional direct_reads rule (when = "axis = value")
rewrites the body for the matching routines: the loop between the @slots-gather markers is
dropped and each slot read n_<field>(k) becomes the rule's expression for it (see the rates
family). Run by meson (custom_target), which passes every body as an input so that an edit to
one regenerates the sources and recompiles them.

A family with terms (the rates family) has a frame for a body: the generator fuses into it, at
its `!@hook` lines and in table order, the sections of the term files (fortran/terms/) that the
table switches on for each combination, by axis value (`when`) or at run time (`flag`), and
writes the declarations and the OpenMP clauses; `--probe FAMILY` writes instead the family's
probe module for the unit tests: the frame with a named list of terms only (the table's
[family.X.probe]). `--depfile` lists every file read (the terms included) for the build tool.
"""
from __future__ import annotations

import itertools
import re
import sys
import textwrap
from pathlib import Path

try:
    import tomllib
except ImportError:   # Python 3.10
    import tomli as tomllib

from gen_options import wrap_fortran as _wrap  # noqa: E402  (one line-continuation rule for the generated Fortran)

INCLUDE = re.compile(r"^(\s*)include\s+'([^']+)'\s*$", re.IGNORECASE)


_read: set[Path] = set()   # every source read, for --depfile


def expand(path: Path, indent: str = "", src_dir: Path | None = None) -> list[str]:
    """The lines of a Fortran source with its include lines replaced by the included text (an
    included file is looked for beside the includer, then in src_dir)."""
    _read.add(path)
    lines = []
    for line in path.read_text(encoding="utf-8").splitlines():
        m = INCLUDE.match(line)
        if m:
            inc = path.parent / m.group(2)
            if not inc.is_file() and src_dir is not None:
                inc = src_dir / m.group(2)
            lines += expand(inc, indent + m.group(1), src_dir)
        else:
            lines.append(indent + line if line.strip() else "")
    return lines


SECTION = re.compile(r"^\s*!@ (\w+)\s*$")
HOOK = re.compile(r"^(\s*)!@hook (\w+)\s*$")
OMP = re.compile(r"^(\s*)!@omp\s*$")
HEADER_LIST = re.compile(r"^!\s*(reads|sets|adds|writes):\s*(.*)$")
# the sections a term may have, by the frame hook they go to; a term switched by a run-time flag
# has none in the pair pass (it stays branch-free): its pair work is a loop of its own (slots)
PAIR_PASS = ("coef", "pair")
DECLS = ("locals", "shared")


def split_sections(path: Path, src_dir: Path) -> tuple[list[str], dict[str, list[str]]]:
    """A frame or term file: its header (the comment lines before the first `!@ name` marker) and
    its sections, each with its include lines expanded."""
    _read.add(path)
    header, sections, current = [], {}, None
    for line in expand(path, "", src_dir):
        m = SECTION.match(line)
        if m:
            current = m.group(1)
            sections[current] = []
        elif current is None:
            header.append(line)
        else:
            sections[current].append(line)
    return header, sections


def header_lists(header: list[str]) -> dict[str, list[str]]:
    """The header's `! reads:` / `! sets:` / `! adds:` / `! writes:` lists (names before any '(')."""
    out = {"reads": [], "sets": [], "adds": [], "writes": []}
    for line in header:
        m = HEADER_LIST.match(line.strip())
        if m:
            out[m.group(1)] += [w.split("(")[0].strip() for w in m.group(2).split(",") if w.strip()]
    return out


def declared_names(lines: list[str]) -> list[str]:
    """The variables that declaration lines declare (named constants are not variables)."""
    joined, out = [], []
    for line in lines:
        code = line.split("!")[0].rstrip()
        if joined and joined[-1].endswith("&"):
            joined[-1] = joined[-1][:-1] + " " + code.strip().lstrip("&")
        elif code.strip():
            joined.append(code)
    for decl in joined:
        if "::" not in decl or "parameter" in decl.split("::")[0]:
            continue
        depth, name, names = 0, "", []
        for ch in decl.split("::", 1)[1] + ",":
            depth += (ch == "(") - (ch == ")")
            if ch == "," and depth == 0:
                names.append(re.match(r"\s*(\w+)", name).group(1))
                name = ""
            else:
                name += ch
        out += names
    return out


def omp_clause(indent: str, kind: str, names: list[str], width: int = 100) -> list[str]:
    """`!$omp   kind(a, b, ...) &` lines of at most about `width` characters."""
    lines, chunk = [], []
    for name in names:
        if chunk and len(", ".join(chunk + [name])) > width:
            lines.append(chunk)
            chunk = []
        chunk.append(name)
    if chunk:
        lines.append(chunk)
    return [f"{indent}!$omp   {kind}({', '.join(c)}) &" for c in lines]


def term_is_on(term: dict, combo: dict, axes: dict) -> bool:
    """Whether the table switches the term on for this combination of axis values (by name)."""
    for axis, names in term.get("when", {}).items():
        names = [names] if isinstance(names, str) else names
        unknown = [v for v in names if v not in axes[axis]["names"]]
        if unknown:
            sys.exit(f"gen_specialisations: term {term['name']}: {axis} has no value {', '.join(unknown)}; "
                     f"valid: {', '.join(axes[axis]['names'])}")
        if combo[axis] not in names:
            return False
    return True


def fused_body(fam: dict, combo: dict, axes: dict, src_dir: Path, only: list[str] | None = None) -> list[str]:
    """The family's frame with the terms that are on for `combo` (axis -> value name) fused in,
    in table order, at the frame's hooks; with `only`, just those terms (the unit tests' probes).
    Writes the declarations (the frame's, the terms' locals and shared values, a named trait
    with_<term> per term and a logical on_<term> per run-time flag) and the OpenMP clauses."""
    _, frame = split_sections(src_dir / fam["body"], src_dir)
    terms = []
    for term in fam["term"]:
        if (term["name"] in only) if only is not None else term_is_on(term, combo, axes):
            header, sec = split_sections(src_dir / fam["terms"] / f"{term['name']}.inc", src_dir)
            terms.append((term, header_lists(header), sec))
    for term, lists, sec in terms:
        if "flag" in term and any(s in sec for s in PAIR_PASS):
            sys.exit(f"gen_specialisations: term {term['name']} has a run-time flag and a pair-pass section")
        used = set(re.findall(r"\bn_\w+", "\n".join(sum(sec.values(), []))))
        if used - set(lists["reads"]):
            sys.exit(f"gen_specialisations: term {term['name']} reads {', '.join(sorted(used - set(lists['reads'])))} "
                     f"without listing it in its header's reads")
    reads = set(sum((lists["reads"] for _, lists, _ in terms), []))
    flags = [(f"on_{t['name']}", t["flag"]) for t, _, _ in terms if "flag" in t]
    included = {t["name"] for t, _, _ in terms}

    def decl_lines(section: str) -> list[str]:
        seen, out = set(), []
        for _, _, sec in terms:
            for line in sec.get(section, []):
                if line not in seen:
                    seen.add(line)
                    out.append(line)
        return out

    locals_, shared = frame["locals"] + decl_lines("locals"), frame["shared"] + decl_lines("shared")
    if flags:
        shared.append("logical :: " + ", ".join(v for v, _ in flags))
    for kind, lines in (("locals", locals_), ("shared", shared)):
        names = declared_names(lines)
        twice = sorted({v for v in names if names.count(v) > 1})
        if twice:
            sys.exit(f"gen_specialisations: {', '.join(twice)} declared twice (in the {kind} of the frame or the terms)")

    def hook(name: str, indent: str) -> list[str]:
        out = []
        if name == "setup":
            out += [f"{v} = {expr}" for v, expr in flags]
        if name == "gather":
            out += [f"n_{f}(k) = pf(2 * ndim + {pf}, j)" for f, pf in fam["gather"].items() if f"n_{f}" in reads]
        if name == "coef":
            # a pair-pass accumulator that no included term sets first starts from zero
            for slot, zero in fam["pair_slots"].items():
                first = next((lists for _, lists, _ in terms if slot in lists["sets"] + lists["adds"]), None)
                if first is None or slot not in first["sets"]:
                    out.append(zero)
        for term, _, sec in terms:
            body = sec.get(name, [])
            if body and "flag" in term and name not in ("setup",):
                body = [f"if (on_{term['name']}) then"] + ["  " + ln if ln else ln for ln in body] + ["end if"]
            out += body
        return [indent + ln if ln else ln for ln in out]

    code = []
    for line in frame["code"]:
        m, o = HOOK.match(line), OMP.match(line)
        if m:
            code += hook(m.group(2), m.group(1))
        elif o:
            dummies = [d.strip() for d in fam["dummies"].split(",")]
            code += [f"{o.group(1)}!$omp parallel do default(none) schedule(static, 32) &"]
            code += omp_clause(o.group(1), "shared", dummies + declared_names(shared))
            code += omp_clause(o.group(1), "private", declared_names(locals_))
            code[-1] = code[-1][:-2]
        else:
            code.append(line)
    text = "\n".join(code)
    traits = [f"logical, parameter :: with_{t['name']} = {'.true.' if t['name'] in included else '.false.'}"
              for t in fam["term"] if re.search(rf"\bwith_{t['name']}\b", text)]
    listing = textwrap.wrap(", ".join(t["name"] for t, _, _ in terms), 96, initial_indent="! terms: ",
                            subsequent_indent="!   ")
    return listing + frame["dummies"] + traits + shared + locals_ + code


SELECT = re.compile(r"^\s*select case \((\w+)\)", re.IGNORECASE)
CASE = re.compile(r"^\s*case\s*(default|\((.*)\))", re.IGNORECASE)
END_SELECT = re.compile(r"^\s*end\s*select", re.IGNORECASE)


def check_axis_selects(lines: list[str], axes: dict, where: str) -> None:
    """A select over an axis (select case (kernel_kind)) must name every value of the axis and have
    no case default: a new value without its case is a build error that names it, not a silent
    fall-through into another value's branch."""
    stack = []   # per open select: the axis or None, the labels seen
    for line in lines:
        code = line.split("!")[0]
        m = SELECT.match(code)
        if m:
            stack.append((m.group(1) if m.group(1) in axes else None, set()))
        elif stack and CASE.match(code):
            axis, labels = stack[-1]
            c = CASE.match(code)
            if axis and c.group(1).lower() == "default":
                sys.exit(f"gen_specialisations: {where}: the select over {axis} has a case default; "
                         f"name each of its values ({', '.join(axes[axis]['values'])}) instead")
            if axis and c.group(2):
                labels.update(v.strip() for v in c.group(2).split(","))
        elif stack and END_SELECT.match(code):
            axis, labels = stack.pop()
            missing = [v for v in axes[axis]["values"] if v not in labels] if axis else []
            if missing:
                sys.exit(f"gen_specialisations: {where}: the select over {axis} has no case for {', '.join(missing)}")


def indented(lines: list[str], indent: str = "    ") -> list[str]:
    return [indent + ln if ln.strip() else "" for ln in lines]


def family_source(name: str, fam: dict, axes: dict, src_dir: Path) -> str:
    body = None if "term" in fam else expand(src_dir / fam["body"], "    ")
    pure = "pure " if fam.get("pure", False) else ""
    combos = list(itertools.product(*[range(len(axes[a]["values"])) for a in fam["axes"]]))
    out = [f"! Generated by tools/gen_specialisations.py from fortran/specialisations.toml (family {name}):",
           f"! do not edit; edit {fam['body']} or the table.",
           f"submodule ({fam['parent']}) {fam['parent']}_specialised",
           "  implicit none",
           "contains",
           "",
           f"  !> Calls the {fam['routine']} routine specialised for the run-time option values.",
           f"  module procedure {fam['dispatcher']}"]
    if "ierr" in fam["on_missing"]:
        out.append("    ierr = 0")
    for k, combo in enumerate(combos):
        cond = " .and. ".join(f"{sel} == {axes[a]['values'][c]}"
                              for sel, a, c in zip(fam["select"], fam["axes"], combo))
        routine = "_".join([fam["routine"]] + [axes[a]["names"][c] for a, c in zip(fam["axes"], combo)])
        out.append(f"    {'if' if k == 0 else 'else if'} ({cond}) then")
        out.append(f"      call {routine}({fam['call']})")
    out += ["    else", f"      {fam['on_missing']}", "    end if", f"  end procedure {fam['dispatcher']}"]
    for combo in combos:
        routine = "_".join([fam["routine"]] + [axes[a]["names"][c] for a, c in zip(fam["axes"], combo)])
        consts = ", ".join(f"{a} = {axes[a]['values'][c]}" for a, c in zip(fam["axes"], combo))
        out += ["", f"  {pure}subroutine {routine}({fam['dummies']})", f"    integer, parameter :: {consts}"]
        if "term" in fam:
            body = indented(fused_body(fam, {a: axes[a]["names"][c] for a, c in zip(fam["axes"], combo)}, axes, src_dir))
        check_axis_selects(body, axes, routine)
        rule = fam.get("direct_reads")
        out += direct_reads(body, rule) if rule and rule["when"].replace(" ", "") in consts.replace(" ", "").split(",") \
            else body
        out.append(f"  end subroutine {routine}")
    out += ["", f"end submodule {fam['parent']}_specialised", ""]
    return "\n".join(_wrap(line) for line in out)


def direct_reads(body: list[str], rule: dict) -> list[str]:
    """The body with its gather loop (between the @slots-gather markers) dropped and every read of a
    slot field replaced by the rule's expression for it ({k}: the slot index)."""
    out, skipping = [], False
    slot_names = "|".join(list(rule["fields"]) + list(rule["vectors"]))
    for line in body:
        if "@slots-gather-begin" in line:
            skipping = True
        if skipping:
            skipping = "@slots-gather-end" not in line
            continue
        # the padding's slot assignments have nothing left to set
        if re.match(rf"\s*({slot_names})\(k(, :)?\) = ", line):
            continue
        for name, template in rule["fields"].items():
            line = re.sub(rf"\b{name}\((k0 \+ l|k)\)", lambda m, t=template: t.replace("{k}", m.group(1)), line)
        for name, template in rule["vectors"].items():
            line = re.sub(rf"\b{name}\((k0 \+ l|k), a\)", lambda m, t=template: t.replace("{k}", m.group(1)), line)
        out.append(line)
    return out


def probe_source(name: str, fam: dict, axes: dict, src_dir: Path) -> str:
    """The family's probe module (its table's probe): one routine per named list of terms, the frame
    with those terms only, at the probe's axis values, and rates_probe(term_list, ...) that calls
    the one named (ierr = 1 for a name it does not know). The unit tests drive single terms with it."""
    probe = fam["probe"]
    dispatch_dummies = ", ".join(["probe_name"] + probe["dummies"].split(", ") + ["ierr"])
    out = [f"! Generated by tools/gen_specialisations.py from fortran/specialisations.toml (family {name}, probe):",
           "! do not edit. For the unit tests only (ftest/), not part of the core library.",
           f"module {probe['module']}"] + [f"  use {u}" for u in probe["uses"]] + [
           "  implicit none", "  private", f"  public :: {probe['routine']}", "", "contains", "",
           f"  !> Runs the {fam['routine']} frame with the terms of the probe named probe_name only; ierr = 1 for",
           "  !> a name the table does not list.",
           f"  subroutine {probe['routine']}({dispatch_dummies})",
           "    character(len=*), intent(in) :: probe_name"] + [f"    {d}" for d in probe["declare"]] + [
           "    integer, intent(out) :: ierr", "    ierr = 0", "    select case (probe_name)"]
    for probe_name in probe["terms"]:
        out += [f"    case ('{probe_name}')", f"      call {fam['routine']}_probe_{probe_name}({fam['call']})"]
    out += ["    case default", "      ierr = 1", "    end select", f"  end subroutine {probe['routine']}"]
    for probe_name, term_names in probe["terms"].items():
        unknown = [t for t in term_names if t not in [term["name"] for term in fam["term"]]]
        if unknown:
            sys.exit(f"gen_specialisations: probe {probe_name}: no term {', '.join(unknown)} in family {name}")
        combo = dict(probe["axes"])
        for axis in fam["axes"]:
            if axis not in combo:
                # the first value for which every term of the probe is on
                terms = [t for t in fam["term"] if t["name"] in term_names]
                combo[axis] = next(v for v in axes[axis]["names"]
                                   if all(term_is_on(t, {**combo, axis: v}, axes) for t in terms
                                          if set(t.get("when", {})) <= set(combo) | {axis}))
        consts = ", ".join(f"{a} = {axes[a]['values'][axes[a]['names'].index(combo[a])]}" for a in fam["axes"])
        body = indented(fused_body(fam, combo, axes, src_dir, only=term_names))
        check_axis_selects(body, axes, f"probe {probe_name}")
        rule = fam.get("direct_reads")
        if rule and rule["when"].replace(" ", "") in consts.replace(" ", "").split(","):
            body = direct_reads(body, rule)
        out += ["", f"  subroutine {fam['routine']}_probe_{probe_name}({fam['dummies']})",
                f"    integer, parameter :: {consts}"] + body + [f"  end subroutine {fam['routine']}_probe_{probe_name}"]
    out += ["", f"end module {probe['module']}", ""]
    return "\n".join(_wrap(line) for line in out)


def resolve_axes(axes: dict, options_table: Path | None) -> dict:
    """The axes with those declared by a core option (option = "kernel") given that option's
    choices: values are its Fortran constants (<prefix>_<choice>), names the choice names. So a
    new kernel is one choice in the option table, not a second list here."""
    out = {}
    for name, axis in axes.items():
        if "option" in axis:
            if options_table is None:
                sys.exit(f"gen_specialisations: axis {name} is declared by option {axis['option']!r}: pass --options")
            options = {o["name"]: o for o in tomllib.loads(options_table.read_text(encoding="utf-8"))["option"]}
            opt = options[axis["option"]]
            axis = {"values": [f"{opt['prefix']}_{c}" for c in opt["choices"]], "names": list(opt["choices"])}
        out[name] = axis
    return out


def main() -> None:
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("table", type=Path, help="the specialisation table (fortran/specialisations.toml)")
    ap.add_argument("outdir", type=Path, help="folder for the generated *_specialised.f90 files")
    ap.add_argument("outputs", nargs="*", help="the file names meson expects (checked against the table)")
    ap.add_argument("--options", type=Path, default=None,
                    help="the option table (python/sphysics_rough/model/core_options.toml) for axes declared by an option")
    ap.add_argument("--probe", default=None, metavar="FAMILY",
                    help="write only the probe module of FAMILY (the unit tests' single-term loops)")
    ap.add_argument("--depfile", type=Path, default=None, help="write the files read, as a Makefile rule")
    args = ap.parse_args()
    table_path, outdir, outputs = args.table, args.outdir, args.outputs
    table = tomllib.loads(table_path.read_text(encoding="utf-8"))
    axes, families = resolve_axes(table["axes"], args.options), table["family"]
    written = set()
    if args.probe:
        fam = families[args.probe]
        todo = [(outdir / f"{fam['probe']['module']}.f90", lambda: probe_source(args.probe, fam, axes, table_path.parent))]
    else:
        todo = [(outdir / f"{fam['parent']}_specialised.f90", lambda n=name, f=fam: family_source(n, f, axes, table_path.parent))
                for name, fam in families.items()]
    for target, source in todo:
        text = source()
        if not target.is_file() or target.read_text(encoding="utf-8") != text:
            target.write_text(text, encoding="utf-8")
        written.add(target.name)
    missing = [o for o in outputs if Path(o).name not in written]
    if missing:
        sys.exit(f"gen_specialisations: the table has no family for {', '.join(missing)}")
    if args.depfile:
        write_depfile(args.depfile, [outdir / w for w in sorted(written)])


def write_depfile(depfile: Path, targets: list[Path]) -> None:
    """A Makefile rule: the targets depend on every source read (so that the build tool reruns the
    generator when a term file changes, without a list of them in meson.build)."""
    deps = " ".join(str(p).replace(" ", "\\ ") for p in sorted(_read))
    depfile.write_text(f"{' '.join(str(t) for t in targets)}: {deps}\n", encoding="utf-8")


if __name__ == "__main__":
    main()
