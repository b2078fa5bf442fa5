"""Writes the core's sph_options module from the option table.

usage: gen_options.py TABLE RELATIONS OUTPUT

TABLE is python/sphysics_rough/model/core_options.toml (one [[option]] per options_t field: type,
default, range or choices, doc); RELATIONS is fortran/sph_options_relations.inc, the hand-written
checks between options, inlined into the module. The module holds options_t with its defaults,
one named constant per choice (<prefix>_<name>), options_check_fields (every option's own range,
generated) and options_validate (the fields, then the relations). Run by meson through
tools/gen_core.py with the loop specialisations: one build step.
"""
from __future__ import annotations

import re
import sys
import textwrap
from pathlib import Path

try:
    import tomllib
except ImportError:   # Python 3.10
    import tomli as tomllib

#: a bound relative to another option: "<number>*<option>" or "<option>"
RELATIVE = re.compile(r"^\s*(?:([0-9.eE+-]+)\s*\*\s*)?([a-z_][a-z0-9_]*)\s*$")


def load(path: Path) -> list[dict]:
    return tomllib.loads(Path(path).read_text(encoding="utf-8"))["option"]


def _real(v) -> str:
    """A Fortran real literal of kind wp."""
    if v == "huge":
        return "huge(1.0_wp)"
    if v == "-huge":
        return "-huge(1.0_wp)"
    text = repr(float(v))
    if "e" in text:
        mant, exp = text.split("e")
        if "." not in mant:
            mant += ".0"
        return f"{mant}e{int(exp)}_wp"
    return f"{text}_wp"


def _bound(opt: dict, v, real: bool) -> tuple[str, str]:
    """The Fortran expression of a bound and its text in the message."""
    if isinstance(v, str):
        m = RELATIVE.match(v)
        if not m:
            raise SystemExit(f"gen_options: option {opt['name']}: bound {v!r} is not '<number>*<option>' or '<option>'")
        factor, other = m.groups()
        expr = f"opt%{other}" if factor is None else f"{_real(factor)} * opt%{other}"
        return expr, (other if factor is None else f"{float(factor):g} {other}")
    if real:
        return _real(v), f"{float(v):g}"
    return str(int(v)), str(int(v))


def _rule_text(opt: dict) -> tuple[str, str]:
    """(Fortran condition that is true for an allowed value x, message) of a ranged option."""
    real = opt["type"] == "real"
    lo, hi = opt.get("lo"), opt.get("hi")
    lo_open, hi_open = opt.get("lo_open", False), opt.get("hi_open", False)
    conds, unit = [], f" {opt['unit']}" if opt.get("unit") else ""
    if lo is not None:
        e, t = _bound(opt, lo, real)
        conds.append(f"x {'>' if lo_open else '>='} {e}")
        lo_t = t
    if hi is not None:
        e, t = _bound(opt, hi, real)
        conds.append(f"x {'<' if hi_open else '<='} {e}")
        hi_t = t
    if lo is not None and hi is not None:
        msg = f"must lie in {'(' if lo_open else '['}{lo_t}, {hi_t}{')' if hi_open else ']'}{unit}"
    elif lo is not None:
        msg = f"must be {'>' if lo_open else '>='} {lo_t}{unit}"
    else:
        msg = f"must be {'<' if hi_open else '<='} {hi_t}{unit}"
    return " .and. ".join(conds), msg


def _check(opt: dict) -> list[str]:
    """The lines of one option's check inside options_check_fields (x stands for its value)."""
    name, kind = opt["name"], opt["type"]
    size = opt.get("size")
    if kind == "choice":
        codes = opt["choices"]
        ok = " .or. ".join(f"x == {opt['prefix']}_{c}" for c in codes)
        listed = [f"{code} ({c})" for c, code in codes.items()]
        msg = "must be " + (", ".join(listed[:-1]) + " or " + listed[-1] if len(listed) > 1 else listed[0])
        fail = "fail_int"
    elif kind == "flag":
        ok, msg, fail = "x == 0 .or. x == 1", "must be 0 or 1", "fail_int"
    elif opt.get("lo") is None and opt.get("hi") is None:
        if kind != "real":
            return []
        ok, msg, fail = "x == x", "must be a number (not NaN)", "fail_real"   # (-fno-fast-math keeps NaN /= NaN)
    else:
        ok, msg = _rule_text(opt)
        fail = "fail_real" if kind == "real" else "fail_int"
    if size is None:
        cond = re.sub(r"\bx\b", f"opt%{name}", ok)
        return [f"    if (.not. ({cond})) then",
                f"      call {fail}(ierr, errmsg, '{name}', opt%{name}, '{msg}'); return",
                "    end if"]
    n = "max_dim" if size == "max_dim" else str(int(size))
    cond = re.sub(r"\bx\b", f"opt%{name}(k)", ok)
    return [f"    do k = 1, {n}",
            f"      if (.not. ({cond})) then",
            f"        call {fail}(ierr, errmsg, '{name}', opt%{name}(k), '{msg}'); return",
            "      end if",
            "    end do"]


def _declaration(opt: dict) -> str:
    name, kind = opt["name"], opt["type"]
    size = opt.get("size")
    dims = "" if size is None else f"({'max_dim' if size == 'max_dim' else int(size)})"
    default = opt["default"]
    if kind == "choice":
        ftype, value = "integer", f"{opt['prefix']}_{default}"
    elif kind in ("int", "flag"):
        ftype, value = "integer", str(int(default))
    else:
        ftype, value = "real(wp)", _real(default)
    doc = [f"    !> {line}" for line in textwrap.wrap(opt.get("doc", ""), 110)]
    return "\n".join(doc + [f"    {ftype} :: {name}{dims} = {value}"])


def options_source(options: list[dict], relations: str) -> str:
    names = [o["name"] for o in options]
    if len(set(names)) != len(names):
        raise SystemExit("gen_options: an option is declared twice")
    consts = []
    for o in options:
        if o["type"] == "choice":
            consts.append(f"  !> {o['name']}: {o.get('doc', '')}".rstrip())
            consts.append("  integer, parameter :: " + ", ".join(f"{o['prefix']}_{c} = {v}"
                                                                for c, v in o["choices"].items()))
    public_consts = [f"{o['prefix']}_{c}" for o in options if o["type"] == "choice" for c in o["choices"]]
    out = ["! Generated by tools/gen_options.py from python/sphysics_rough/model/core_options.toml: do not edit;",
           "! edit the table (every option, its default, range, choices and doc) or",
           "! fortran/sph_options_relations.inc (the checks between options).",
           "!",
           "!> Run options of the solver: one flat record of scalars, filled from Python, validated once.",
           "!>",
           "!> Axis convention: x (index 1) streamwise; in 2D index 2 is vertical (z);",
           "!> in 3D index 2 is spanwise (y) and index 3 vertical (z).",
           "module sph_options",
           "  use sph_kinds, only: wp, max_dim, errmsg_len",
           "  implicit none",
           "  private",
           "  public :: options_t, options_validate, options_check_fields, options_check_relations"]
    for k in range(0, len(public_consts), 4):
        out.append("  public :: " + ", ".join(public_consts[k:k + 4]))
    out += [""] + consts + [
        "",
        "  !> Every option of a run. Integers stand for logicals (0/1) to keep the binding simple.",
        "  type options_t"]
    out += [_declaration(o) for o in options]
    out += ["  end type options_t",
            "",
            "contains",
            "",
            "  !> Checks every option, then the rules between them; ierr /= 0 and a message naming the first bad one.",
            "  subroutine options_validate(opt, ierr, errmsg)",
            "    type(options_t), intent(in) :: opt",
            "    integer, intent(out) :: ierr",
            "    character(len=errmsg_len), intent(out) :: errmsg",
            "    call options_check_fields(opt, ierr, errmsg)",
            "    if (ierr /= 0) return",
            "    call options_check_relations(opt, ierr, errmsg)",
            "  end subroutine options_validate",
            "",
            "  !> Each option against its own range or choices (from the table).",
            "  subroutine options_check_fields(opt, ierr, errmsg)",
            "    type(options_t), intent(in) :: opt",
            "    integer, intent(out) :: ierr",
            "    character(len=errmsg_len), intent(out) :: errmsg",
            "    integer :: k",
            "",
            "    ierr = 0",
            "    errmsg = ''"]
    for o in options:
        out += _check(o)
    out += ["  end subroutine options_check_fields",
            "",
            relations.rstrip("\n"),
            "",
            "  subroutine fail_int(ierr, errmsg, name, value, rule)",
            "    integer, intent(out) :: ierr",
            "    character(len=errmsg_len), intent(out) :: errmsg",
            "    character(len=*), intent(in) :: name, rule",
            "    integer, intent(in) :: value",
            "    ierr = 1",
            "    write (errmsg, '(a,a,a,i0,a,a)') 'invalid option ', name, ' = ', value, ': ', rule",
            "  end subroutine fail_int",
            "",
            "  subroutine fail_real(ierr, errmsg, name, value, rule)",
            "    integer, intent(out) :: ierr",
            "    character(len=errmsg_len), intent(out) :: errmsg",
            "    character(len=*), intent(in) :: name, rule",
            "    real(wp), intent(in) :: value",
            "    ierr = 1",
            "    write (errmsg, '(a,a,a,es12.5,a,a)') 'invalid option ', name, ' = ', value, ': ', rule",
            "  end subroutine fail_real",
            "",
            "end module sph_options",
            ""]
    return "\n".join(wrap_fortran(line) for line in out)


def wrap_fortran(line: str, width: int = 130) -> str:
    """Fortran free form: continue a long generated line with '&', cut after the last comma or space
    before the width that lies outside a string literal (also used by gen_specialisations)."""
    if len(line) <= width or line.lstrip().startswith("!"):
        return line
    # cut after the last comma or space before the width that is outside a string literal
    quote, cut = False, -1
    indent = len(line) - len(line.lstrip())
    for k, ch in enumerate(line[:width - 2]):
        if ch == "'":
            quote = not quote
        elif ch in ", " and not quote and k > indent:
            cut = k
    if cut < 0:
        return line
    return line[:cut + 1].rstrip() + " &\n" + wrap_fortran(" " * (indent + 2) + line[cut + 1:].lstrip(), width)


def write(table: Path, relations: Path, output: Path) -> None:
    text = options_source(load(table), Path(relations).read_text(encoding="utf-8"))
    output = Path(output)
    if not output.is_file() or output.read_text(encoding="utf-8") != text:
        output.write_text(text, encoding="utf-8")


def main() -> None:
    if len(sys.argv) != 4:
        sys.exit(__doc__.split("\n\n")[1])
    write(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]))


if __name__ == "__main__":
    main()
