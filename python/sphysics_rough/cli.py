"""What the package's command lines share: ``--version``, values of ``--set`` read as TOML, and
the options that pick a case variant (``--quick``, ``--preset``, ``--dim``, ``--set``).

Values are TOML, as in a case file: ``0.02``, ``true``, ``[0.0, -9.81]``, ``"a string"``,
``[[0.2, 0.05], [0.2, 0.06]]``; a word that is not TOML (``wendland``) is taken as a string, so
the quotes may be left out where nothing else could be meant.
"""
from __future__ import annotations

import argparse
import difflib
import math
import re
import signal

try:
    import tomllib
except ModuleNotFoundError:   # Python 3.10
    import tomli as tomllib


#: the console command; hints that name a command give it in this form (``sphysics-rough run ...``)
PROG = "sphysics-rough"


def command_line(subcommand: str, *args: str) -> str:
    """A command as a hint prints it: ``sphysics-rough SUBCOMMAND ARGS``."""
    return " ".join([PROG, subcommand, *map(str, args)])


class Parser(argparse.ArgumentParser):
    """argparse's parser, whose answer to an unknown option names the nearest ones
    (``--untl``: did you mean --until?); its subparsers are of this class too."""

    def error(self, message: str):
        found = re.match(r"unrecognized arguments: (.*)", message)
        if found:
            known = [o for a in self._actions for o in a.option_strings if o.startswith("--")]
            words = [w.split("=", 1)[0] for w in found.group(1).split() if w.startswith("-")]
            near = [m for w in words for m in difflib.get_close_matches(w, known, n=1, cutoff=0.7)]
            if near:
                message += f" (did you mean {' or '.join(near)}?)"
        super().error(message)


def parser(ap: argparse.ArgumentParser | None, prog: str, description: str, **kwargs) -> argparse.ArgumentParser:
    """A subcommand's parser: ``ap`` (its subparser of ``sphysics-rough``, whose usage line says
    ``sphysics-rough NAME``) given the description, or a new one named ``prog`` (the module's own
    command line, ``python -m sphysics_rough.MODULE``)."""
    if ap is None:
        return Parser(prog=prog, description=description, **kwargs)
    ap.description = description
    if "formatter_class" in kwargs:
        ap.formatter_class = kwargs["formatter_class"]
    return ap


def ignore_interrupts_at_exit(as_program: bool) -> None:
    """Called as a command's work ends: a Ctrl-C that lands while the interpreter shuts down
    (nothing left to interrupt) would print an "Exception ignored ... KeyboardInterrupt"
    traceback after a finished run; as the program (not a library call) it is ignored from here."""
    if as_program:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def version_text() -> str:
    from .version import __version__, commit
    return f"sphysics_rough {__version__} ({commit() or 'installed package'})"


def add_version(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``--version``: the package version and, when run from a checkout, the git commit."""
    ap.add_argument("--version", action="version", version=version_text())
    return ap


def parse_value(text: str):
    """One value as TOML; a bare word (not TOML) is a string. ``True``/``False`` as booleans too."""
    text = text.strip()
    if not text:
        raise ValueError("the value is empty: give one after '=' (a string as \"\" if an empty one is meant)")
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    for number in (int, float):   # also the forms TOML refuses: .5, 5., 007
        try:
            value = number(text)
            if number is int or math.isfinite(value) or text.lower() in ("inf", "+inf", "-inf", "nan"):
                return value
        except ValueError:
            pass
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        if text[:1] in "[{\"'":
            raise ValueError(f"{text!r} is not a valid TOML value (lists as [1, 2], strings as \"text\")") from None
        return text


def parse_values(text: str) -> list:
    """A comma-separated list of values for a sweep (``0.3,0.5,[0,-9.81]``, ``"a,b",c``): read as
    the items of one TOML array; commas inside brackets or quotes do not split."""
    text = text.strip()
    if not text or text.endswith(",") or text.startswith(",") or ",," in text.replace(" ", ""):
        raise ValueError(f"empty value in {text!r}: give values separated by commas, e.g. 0.3,0.5,0.76")
    try:
        return list(tomllib.loads(f"value = [{text}]")["value"])
    except tomllib.TOMLDecodeError:
        pass
    parts, depth, quote, cur = [], 0, "", ""
    for ch in text:   # bare words among the values (wendland,cubic): split outside brackets and quotes
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        else:
            depth += (ch == "[") - (ch == "]")
        if ch == "," and depth == 0 and not quote:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    return [parse_value(p) for p in parts]


def parse_assignment(item: str, flag: str = "--set") -> tuple[str, str]:
    """``KEY=VALUE`` -> (key, value text); a ValueError naming the flag otherwise."""
    if "=" not in item:
        raise ValueError(f"{flag} expects KEY=VALUE, got {item!r}")
    key, value = item.split("=", 1)
    if not key.strip():
        raise ValueError(f"{flag} {item!r}: the key before '=' is empty")
    return key.strip(), value


def parse_overrides(items: list[str], flag: str = "--set") -> dict:
    """Repeated ``--set KEY=VALUE`` as a dict of parsed values."""
    out = {}
    for item in items:
        key, value = parse_assignment(item, flag)
        try:
            out[key] = parse_value(value)
        except ValueError as exc:   # (the value's own words, and which --set it was)
            from .errors import shown_name
            raise ValueError(f"{flag} {shown_name(key)}: {exc}") from None
    return out


def add_variant_options(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options that pick a variant of a case: --quick, --preset, --dim."""
    ap.add_argument("--quick", action="store_true", default=None, help="the coarse, short variant of the case")
    ap.add_argument("--preset", default=None, help="a named variant of the case (see --list), e.g. accurate, 3d")
    ap.add_argument("--dim", type=int, default=None, choices=(2, 3), help="the case's 2D or 3D variant")
    return ap


def add_set_option(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Repeatable ``--set KEY=VALUE`` overrides of case parameters (values as TOML)."""
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a case parameter, the value as TOML, e.g. --set geometry.dx=0.02 or "
                         "--set 'physics.gravity=[0.0, -9.81]' (repeatable)")
    return ap
