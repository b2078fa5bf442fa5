"""The randomised reliability campaign (issue 31, items 3-4): random inputs built from the option
schema, and a fault injector on tiny runs; bounded for CI (about a minute on 2 cores).

Inputs (hypothesis, in process): values for every case parameter (the dataclass fields of
model/config.py with their types, ranges and choices, the core options of
model/core_options.toml for [core]) and values of the wrong type, beyond the range, unknown and
misspelt keys, inline tables, unicode, huge and tiny numbers, applied three ways: as the content
of a case file (CaseConfig.from_toml), as ``--set KEY=VALUE`` text through the command line's
parser (cli.parse_overrides, then CaseConfig.with_overrides) and as Python values (from_dict,
with_overrides). Each must be accepted (the case then validates, its case.toml reads back to the
same case, and the value given is the value held) or refused with one exception of ConfigError /
ValueError / TypeError whose one-line message names the key (a case file's error names the file
too); never another exception.

Faults (tests/campaign_worker.py forks the runs): SIGINT, SIGTERM and SIGKILL at random wall
times and at random points inside the checkpoint, snapshot, diagnostics, case.toml and probe
writes, and random file-size limits (RLIMIT_FSIZE) on tiny runs with probes (the quick still
water tank and the quick condition 8, 0.2-0.3 s simulated). After each: every .h5 in the folder
opens with plain h5py, probes.h5 with xarray, the package's readers read every output; a write
failure ends with exit code 1 and one line, never a signal; an interrupted run ends with its
exit code (130, 143) or the signal's (SIGKILL) and no traceback; and a --resume of the folder
ends with outputs equal bitwise to the uninterrupted run's (every snapshot, the diagnostics, the
probe record).

Replay: the seed is printed with every failure; SPHYSICS_ROUGH_CAMPAIGN_SEED=N replays it
(SPHYSICS_ROUGH_CAMPAIGN_ONLY=3,17 runs only those injections). SPHYSICS_ROUGH_CAMPAIGN_INPUTS and
SPHYSICS_ROUGH_CAMPAIGN_FAULTS set the sizes (default 600 input cases, 100 injections), and
SPHYSICS_ROUGH_CAMPAIGN_STATS=FILE.json appends the figures (tools/reliability_campaign.py
writes them into docs/reliability.md).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
import warnings
from collections import Counter
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

from sphysics_rough import cli  # noqa: E402
from sphysics_rough.case import load_case  # noqa: E402
from sphysics_rough.errors import ConfigError  # noqa: E402
from sphysics_rough.model import core_schema  # noqa: E402
from sphysics_rough.model.config import CaseConfig  # noqa: E402

try:
    import tomllib
except ModuleNotFoundError:   # Python 3.10
    import tomli as tomllib

pytestmark = pytest.mark.campaign

REPO = Path(__file__).resolve().parents[1]
SEED = int(os.environ.get("SPHYSICS_ROUGH_CAMPAIGN_SEED") or random.SystemRandom().randrange(2 ** 32))
N_INPUTS = int(os.environ.get("SPHYSICS_ROUGH_CAMPAIGN_INPUTS", "600"))
N_FAULTS = int(os.environ.get("SPHYSICS_ROUGH_CAMPAIGN_FAULTS", "100"))
ONLY = {int(x) for x in os.environ.get("SPHYSICS_ROUGH_CAMPAIGN_ONLY", "").split(",") if x.strip()}
STATS_FILE = os.environ.get("SPHYSICS_ROUGH_CAMPAIGN_STATS")
REPLAY = f"(replay: SPHYSICS_ROUGH_CAMPAIGN_SEED={SEED})"
#: the exceptions a refused input may raise (ConfigError is a ValueError)
REFUSALS = (ConfigError, ValueError, TypeError)


def _record(section: str, data: dict) -> None:
    if STATS_FILE:
        with open(STATS_FILE, "a") as fh:
            fh.write(json.dumps({"section": section, "seed": SEED, **data}) + "\n")


@pytest.fixture(scope="module", autouse=True)
def _print_seed():
    print(f"reliability campaign seed {SEED} {REPLAY}")
    yield


# == inputs ========================================================================================
SECTIONS = ("geometry", "physics", "time", "bed", "flow", "probes")


def _schema() -> dict[str, tuple]:
    """Every case parameter: dotted name -> (default, metadata with lo, hi, choices)."""
    cfg = CaseConfig()
    out = {"name": ("case", {}), "description": ("", {}), "dim": (2, {"choices": (2, 3)})}
    for section in SECTIONS:
        for f in dataclasses.fields(getattr(cfg, section)):
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            out[f"{section}.{f.name}"] = (default, dict(f.metadata))
    return out


SCHEMA = _schema()
CORE = core_schema.OPTIONS
#: the packaged cases the inputs are applied to (parsed once)
BASE_NAMES = ("still_water", "dambreak", "condition8", "still_water3d", "poiseuille3d")
BASES = {name: load_case(name) for name in BASE_NAMES}
BASE_FILES = {name: tomllib.loads((REPO / "cases" / f"{name}.toml").read_text()) for name in BASE_NAMES}

_huge = st.sampled_from([1e308, -1e308, 1.7976931348623157e308, 1e300, 2.0 ** 63, 2.0 ** 64, 1e30])
_tiny = st.sampled_from([5e-324, -5e-324, 2.2250738585072014e-308, 1e-300, 1e-30, 0.0, -0.0])
_special = st.sampled_from([math.inf, -math.inf, math.nan])
_big_ints = st.sampled_from([2 ** 31, 2 ** 31 - 1, -2 ** 31, 2 ** 63 - 1, 2 ** 63, -2 ** 63, 2 ** 64, 10 ** 30, -1, 0])
_text = st.text(max_size=12) | st.sampled_from(["", " ", "é", "水", "\u200b", "a\nb", '"', "\\", "'", "\x7f", "🌊",
                                               "wendland ", "WENDLAND", "true", "0.01", "nan", "{}", "[]"])
_scalars = (st.booleans() | st.integers(-10 ** 6, 10 ** 6) | _big_ints | st.floats() | _huge | _tiny | _special
            | _text)


def _any_value(depth: int = 2):
    """Values of every TOML kind, nested lists and inline tables included."""
    if depth == 0:
        return _scalars
    inner = _any_value(depth - 1)
    return _scalars | st.lists(inner, max_size=4) | st.dictionaries(_text, inner, max_size=3)


ANY = _any_value()


def _near(lo, hi, integer: bool):
    """Numbers in, at and just beyond a range."""
    lo_f = -1e3 if lo is None or isinstance(lo, str) else float(lo)
    hi_f = 1e3 if hi is None or isinstance(hi, str) else float(hi)
    if integer:
        a, b = int(max(lo_f, -10 ** 6)), int(min(hi_f, 10 ** 6))
        return st.integers(a - 2, b + 2) | st.sampled_from([a, b, a - 1, b + 1])
    edges = [lo_f, hi_f, lo_f - abs(lo_f) * 1e-9 - 1e-300, hi_f + abs(hi_f) * 1e-9 + 1e-300, 0.5 * (lo_f + hi_f)]
    return st.floats(lo_f, hi_f) | st.sampled_from(edges) | st.floats(lo_f - 1.0, hi_f + 1.0)


def _values_for(key: str):
    """Values for a known case parameter: of its type and range mostly, any kind sometimes."""
    if key.startswith("core."):
        opt = CORE[key.split(".", 1)[1]]
        if opt.type == "choice":
            one = st.sampled_from(sorted(opt.choices.values())) | st.integers(-2, 10)
        elif opt.type == "flag":
            one = st.sampled_from([0, 1, 2, -1])
        elif opt.type == "int":
            one = _near(opt.lo, opt.hi, True) | _big_ints
        else:
            one = _near(opt.lo, opt.hi, False) | _huge | _tiny | _special
        typed = st.lists(one, min_size=0, max_size=4) if opt.size else one
        return typed | ANY
    default, meta = SCHEMA[key]
    if meta.get("choices"):
        typed = st.sampled_from(list(meta["choices"]))
    elif isinstance(default, bool):
        typed = st.booleans()
    elif isinstance(default, int):
        typed = _near(meta.get("lo"), meta.get("hi"), True) | _big_ints
    elif isinstance(default, float):
        typed = _near(meta.get("lo"), meta.get("hi"), False) | _huge | _tiny | _special
    elif isinstance(default, list):   # gravity, probe positions
        number = st.floats(-1e3, 1e3) | _huge | _tiny | _special | st.integers(-5, 5)
        typed = st.lists(number, max_size=4) | st.lists(st.lists(number, max_size=4), max_size=3)
    else:   # name, description, flow.warm_start
        typed = _text | st.from_regex(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,20}", fullmatch=True)
    return typed | typed | typed | ANY


def _typo(key: str):
    """A misspelt key: a character dropped, doubled, swapped or changed, or its case changed."""
    return st.tuples(st.integers(0, max(0, len(key) - 1)), st.sampled_from(["drop", "double", "swap", "upper", "é"])
                     ).map(lambda t: _misspell(key, *t))


def _misspell(key: str, i: int, how: str) -> str:
    if how == "drop":
        return key[:i] + key[i + 1:]
    if how == "double":
        return key[:i] + key[i] + key[i:]
    if how == "swap" and i + 1 < len(key):
        return key[:i] + key[i + 1] + key[i] + key[i + 2:]
    if how == "upper":
        return key.upper()
    return key[:i] + "é" + key[i + 1:]


KNOWN_KEYS = sorted(SCHEMA)
CORE_KEYS = sorted(f"core.{name}" for name in CORE)


def _applicable(base: CaseConfig) -> list[str]:
    """The parameters a case uses (its own value given back is accepted): most draws take one of
    these, so that the values reach the range and cross-parameter checks."""
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for key in KNOWN_KEYS:
            holder = base if "." not in key else getattr(base, key.split(".")[0])
            try:
                base.with_overrides({key: getattr(holder, key.split(".")[-1])})
            except ValueError:
                continue
            out.append(key)
    return out


APPLICABLE = {name: _applicable(cfg) for name, cfg in BASES.items()}


@st.composite
def assignments(draw, base: str | None = None):
    """(key, value) of one override: a known parameter with a value for it (mostly one that the
    case ``base`` uses), a whole section as an inline table, a [core] option, or an unknown /
    misspelt key."""
    kind = draw(st.sampled_from(["known"] * 6 + ["section", "core", "typo", "unknown"]))
    if kind == "known":
        pool = APPLICABLE[base] if base and draw(st.integers(0, 3)) else KNOWN_KEYS
        key = draw(st.sampled_from(pool))
        return key, draw(_values_for(key))
    if kind == "section":
        section = draw(st.sampled_from(SECTIONS))
        names = [k.split(".", 1)[1] for k in KNOWN_KEYS if k.startswith(section + ".")]
        table = draw(st.dictionaries(st.sampled_from(names) | _text, st.just(None), max_size=3))
        table = {k: draw(_values_for(f"{section}.{k}")) if f"{section}.{k}" in SCHEMA else draw(ANY) for k in table}
        return section, draw(st.just(table) | ANY)
    if kind == "core":
        key = draw(st.sampled_from(CORE_KEYS))
        return key, draw(_values_for(key))
    if kind == "typo":
        key = draw(st.sampled_from(KNOWN_KEYS + CORE_KEYS))
        return draw(_typo(key)), draw(ANY)
    section = draw(st.sampled_from(list(SECTIONS) + ["core", "quick", "presets", ""]))
    return draw(st.builds(lambda s, t: f"{s}.{t}" if s else t, st.just(section), _text)), draw(ANY)


@st.composite
def case_and_assignment(draw):
    base = draw(st.sampled_from(BASE_NAMES))
    return (base, *draw(assignments(base)))


# -- TOML text of any value (the test's own writer; checked by reading it back) -----------------------
def _toml_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else _toml_string(key)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML for {v!r}")


def toml_document(data: dict) -> str:
    lines = [f"{_toml_key(k)} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"[{_toml_key(k)}]")
            lines += [f"{_toml_key(str(name))} = {toml_value(x)}" for name, x in v.items()]
    return "\n".join(lines) + "\n"


def _same(a, b) -> bool:
    """Equal, NaN equal to NaN, a tuple to its list (what TOML keeps of a value)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


# -- the rules ------------------------------------------------------------------------------------
INPUT_TALLY: Counter = Counter()


def _names(message: str, key: str, strip: bool = False) -> bool:
    """The message names ``key``: as given when it is plain text (or as repr() writes its
    characters), quoted as repr() writes it when it is empty or odd (whitespace around it,
    control characters). ``strip``: the key of a --set, which the parser strips."""
    if strip:
        key = key.strip()
    if not key:
        return "''" in message or "key before '=' is empty" in message
    if key.isprintable() and key.strip() == key:
        return key in message or repr(key)[1:-1] in message
    return repr(key) in message


def _outcome(mode: str, exc: BaseException | None) -> str:
    if exc is None:
        label = "accepted"
    else:
        words = re.search(r"(unknown (top-level )?parameter|is out of range|must be|is not allowed|not valid TOML|"
                          r"applies only to|empty table|is too|puts fluid|violates|needs|expects KEY=VALUE|"
                          r"not a valid TOML value|no such core option|no \[geometry\] table|the value is empty|"
                          r"key before '=' is empty|must be a table)", str(exc))
        label = f"refused ({type(exc).__name__}: {words.group(1) if words else 'other'})"
    INPUT_TALLY[(mode, label)] += 1
    return label


def _check_refusal(exc: BaseException, key: str, what: str, extra: str = "", strip: bool = False) -> None:
    msg = str(exc)
    assert isinstance(exc, REFUSALS), f"{what}: {type(exc).__name__}: {msg} {REPLAY}"
    assert "\n" not in msg, f"{what}: the message is not one line: {msg!r} {REPLAY}"
    assert _names(msg, key, strip), f"{what}: the message does not name {key!r}: {msg} {REPLAY}"
    if extra:
        assert extra in msg, f"{what}: the message does not name {extra}: {msg} {REPLAY}"


def _check_accepted(cfg: CaseConfig, what: str, key: str | None = None, value=None) -> None:
    """An accepted case validates, reads back from its case.toml text as the same case, and holds
    the value given (nothing silently dropped)."""
    cfg.validate()
    text = cfg.to_toml()
    again = CaseConfig.from_dict(tomllib.loads(text))
    assert again.to_toml() == text, f"{what}: case.toml does not read back to the same case {REPLAY}"
    if key is None:
        return
    key = key.strip()
    flat = {f"{key}.{k}": v for k, v in value.items()} if isinstance(value, dict) and key in SECTIONS + ("core",) \
        else {key: value}
    for name, given in flat.items():
        holder, attr = (cfg, name) if "." not in name else (getattr(cfg, name.split(".")[0]), name.split(".", 1)[1])
        held = holder.get(attr) if isinstance(holder, dict) else getattr(holder, attr, _MISSING)
        assert held is not _MISSING and _same(_plain(held), _plain(given)) or (
            isinstance(given, int) and not isinstance(given, bool) and isinstance(held, float) and held == given), \
            f"{what}: {name} = {given!r} was accepted but the case holds {held!r} {REPLAY}"


_MISSING = object()


def _plain(v):
    return [_plain(x) for x in v] if isinstance(v, (list, tuple)) else v


CAMPAIGN_SETTINGS = dict(deadline=None, database=None, derandomize=False, print_blob=True,
                         suppress_health_check=list(HealthCheck))


@hypothesis.seed(SEED)
@settings(max_examples=max(1, N_INPUTS // 3), **CAMPAIGN_SETTINGS)
@given(drawn=case_and_assignment(), raw=st.sampled_from([False, False, False, True]), text=_text)
def test_set_values_from_the_command_line(drawn, raw, text):
    """``--set KEY=VALUE``: the value written as TOML, or as any text (a bare word is a string)."""
    base, key, value = drawn
    if isinstance(key, str) and "=" in key:
        key = key.replace("=", "")
    try:
        value_text = text if raw and not isinstance(value, dict) else toml_value(value)
    except TypeError:
        value_text = text
    argument = f"{key}={value_text}"
    what = f"--set {argument!r} on {base}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            overrides = cli.parse_overrides([argument])
        except BaseException as exc:
            _outcome("--set", exc)
            _check_refusal(exc, key, what, strip=True)
            return
        try:
            cfg = BASES[base].with_overrides(overrides)
        except BaseException as exc:
            _outcome("--set", exc)
            _check_refusal(exc, key, what, strip=True)
            return
        _outcome("--set", None)
        (parsed_key, parsed), = overrides.items()
        _check_accepted(cfg, what, parsed_key, parsed)


@hypothesis.seed(SEED + 1)
@settings(max_examples=max(1, N_INPUTS // 3), **CAMPAIGN_SETTINGS)
@given(drawn=case_and_assignment(), api=st.sampled_from(["with_overrides", "from_dict"]),
       odd=st.sampled_from([None, (), (0.1, 0.2), b"x", object]), use_odd=st.sampled_from([False, False, False, True]))
def test_python_values_through_the_api(drawn, api, odd, use_odd):
    """CaseConfig.with_overrides / from_dict with Python values (None, tuples and bytes too)."""
    base, key, value = drawn
    if use_odd:
        value = odd
    what = f"{api}({key!r}: {value!r}) on {base}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            if api == "with_overrides":
                cfg = BASES[base].with_overrides({key: value})
            else:
                data = BASES[base].to_dict()
                _put(data, key, value)
                cfg = CaseConfig.from_dict(data)
        except BaseException as exc:
            _outcome(api, exc)
            _check_refusal(exc, _data_key(key) if api == "from_dict" else key, what)
            return
        _outcome(api, None)
        if api == "with_overrides":
            _check_accepted(cfg, what, key, value)
        else:
            _check_accepted(cfg, what)


def _data_key(key: str) -> str:
    """What an error about ``key`` put into a case's tables names: section.parameter (a deeper
    key made the parameter a table), or the top-level name."""
    parts = key.split(".")
    return ".".join(parts[:2]) if parts[0] in SECTIONS + ("core",) and len(parts) >= 2 else parts[0]


def _put(data: dict, key: str, value) -> None:
    """data[a][b] = value for key "a.b" (the tables on the way created where missing or not a table)."""
    parts = key.split(".")
    target = data
    for p in parts[:-1]:
        if not isinstance(target.get(p), dict):
            target[p] = {}
        target = target[p]
    target[parts[-1]] = value


@hypothesis.seed(SEED + 2)
@settings(max_examples=max(1, N_INPUTS - 2 * (N_INPUTS // 3)), **CAMPAIGN_SETTINGS)
@given(drawn=case_and_assignment(), how=st.sampled_from(["set"] * 6 + ["quick", "delete", "garbage"]),
       where=st.floats(0, 1), junk=_text)
def test_case_file_contents(tmp_path_factory, drawn, how, where, junk):
    """A packaged case's file with one change: a value set (as the schema allows or not), in its
    [quick] table, a key deleted, or text inserted anywhere."""
    base, key, value = drawn
    data = json.loads(json.dumps(BASE_FILES[base]))
    named = _data_key(key)
    if how == "set":
        _put(data, key, value)
    elif how == "quick":
        if not isinstance(data.get("quick"), dict):
            data["quick"] = {}
        _put(data["quick"], key, value)
    elif how == "delete":
        section = key.split(".")[0]
        if section in data and isinstance(data[section], dict) and "." in key:
            data[section].pop(key.split(".", 1)[1], None)
        else:
            data.pop(section, None)
        named = section
    text = toml_document(data)
    if how != "garbage":
        back = tomllib.loads(text)
        assert _same(back, data), f"the test's TOML writer is wrong for {data!r}"
    else:
        cut = int(where * len(text))
        text = text[:cut] + junk + text[cut:]
        named = ""
    path = tmp_path_factory.getbasetemp() / f"campaign_{base}.toml"
    path.write_text(text, encoding="utf-8")
    what = f"case file {base} with {how} {key!r} = {value!r}" if how != "garbage" else \
        f"case file {base} with {junk!r} inserted at {cut}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            cfg = CaseConfig.from_toml(path)
            cfg.validate()
        except BaseException as exc:
            _outcome("case file", exc)
            _check_refusal(exc, named or str(path), what, extra=str(path))
            return
        _outcome("case file", None)
        _check_accepted(cfg, what)


def test_input_campaign_figures():
    """The input campaign's tally (runs after the three tests above): at least 500 cases."""
    total = sum(INPUT_TALLY.values())
    if not total:
        pytest.skip("the input tests did not run in this session")
    by_mode = Counter()
    for (mode, _), n in INPUT_TALLY.items():
        by_mode[mode] += n
    _record("inputs", {"total": total, "by_mode": dict(by_mode),
                       "outcomes": [[mode, label, n] for (mode, label), n in sorted(INPUT_TALLY.items())]})
    print(f"input campaign: {total} cases; " + ", ".join(f"{m} {n}" for m, n in sorted(by_mode.items())))
    if N_INPUTS >= 500:
        assert total >= 500, f"only {total} input cases {REPLAY}"


# == faults ========================================================================================
WORKER = Path(__file__).resolve().parent / "campaign_worker.py"
#: the tiny runs: the quick still water tank (velocity and wave probes every 5 ms) and the quick
#: condition 8 (its own probes of every kind), checkpoints at every output
RUNS = {
    "still_water": ["still_water", "--quick", "--until", "0.3", "--output-every", "0.05", "--checkpoint-every", "0",
                    "--threads", "1", "--no-progress", "--set", "probes.wave=[0.3,0.7]",
                    "--set", "probes.velocity=[[0.5,0.3]]", "--set", "probes.interval=0.005"],
    "condition8": ["condition8", "--quick", "--until", "0.2", "--output-every", "0.04", "--checkpoint-every", "0",
                   "--threads", "1", "--no-progress"],
}
SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM, "SIGKILL": signal.SIGKILL}
KILL_POINTS = [("checkpoint", "data"), ("checkpoint", "rename"), ("snapshot", "data"), ("snapshot", "rename"),
               ("diagnostics", "data"), ("diagnostics", "rename"), ("case", "data"), ("case", "rename"),
               ("probes", "rows"), ("probes", "link"), ("probes", "replace"), ("export", "data"), ("export", "rename")]
WORKERS = max(1, min(int(os.environ.get("SPHYSICS_ROUGH_CAMPAIGN_WORKERS", "0")) or (os.cpu_count() or 1), 4))


class Worker:
    """One tests/campaign_worker.py process: sends it a job, waits for its reply."""

    def __init__(self) -> None:
        env = dict(os.environ, OMP_NUM_THREADS="1", MPLBACKEND="Agg")
        env.pop("SPHYSICS_ROUGH_DEBUG", None)
        self.proc = subprocess.Popen([sys.executable, str(WORKER)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, env=env, cwd=str(REPO))

    def do(self, job: dict) -> dict:
        self.proc.stdin.write(json.dumps(job) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the campaign worker died: {self.proc.stderr.read()[-2000:]}")
        return json.loads(line)

    def close(self) -> None:
        try:
            self.proc.stdin.close()
            self.proc.wait(timeout=30)
        except Exception:
            self.proc.kill()


def _pool(jobs: list, do, warm: list | None = None) -> list:
    """do(worker, job) for every job on WORKERS workers in parallel; results in job order. ``warm``:
    run folders each worker reads once first (see campaign_worker.warm)."""
    results = [None] * len(jobs)
    queue = list(enumerate(jobs))
    lock = threading.Lock()
    errors = []

    def loop():
        worker = Worker()
        try:
            if warm:
                worker.do({"kind": "warm", "paths": [str(p) for p in warm]})
            while True:
                with lock:
                    if not queue or errors:
                        return
                    i, job = queue.pop(0)
                try:
                    results[i] = do(worker, job)
                except BaseException as exc:   # (reported below, with the job)
                    errors.append((job, exc))
        finally:
            worker.close()

    threads = [threading.Thread(target=loop) for _ in range(min(WORKERS, len(jobs)))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        job, exc = errors[0]
        raise AssertionError(f"campaign job {job} failed: {type(exc).__name__}: {exc} {REPLAY}") from exc
    return results


def _run(worker: Worker, folder: Path, name: str, argv: list, **options) -> dict:
    """A run job: its exit code, wall time, and stderr."""
    folder.mkdir(parents=True, exist_ok=True)
    job = {"kind": "run", "argv": argv, "stdout": str(folder / f"{name}.out"), "stderr": str(folder / f"{name}.err"),
           **options}
    reply = worker.do(job)
    reply["stderr"] = Path(job["stderr"]).read_text(errors="replace")
    return reply


def _verify(worker: Worker, out: Path, reference: Path | None, result: Path, readers: bool = True,
            temporaries: bool = True) -> dict:
    reply = worker.do({"kind": "verify", "out": str(out), "reference": str(reference) if reference else None,
                       "result": str(result), "readers": readers, "temporaries": temporaries})
    if reply["exit"] != 0 or not result.is_file():
        return {"problems": [f"the verification process ended with {reply['exit']}"], "files": 0}
    return json.loads(result.read_text())


def _plan(rng: random.Random, refs: dict, n: int) -> list[dict]:
    """n injections: signals at random wall times, signals at random points inside the writes,
    and random file-size limits, on the tiny runs in turn."""
    plan = []
    for i in range(n):
        run = list(RUNS)[i % len(RUNS)]
        ref = refs[run]
        kind = rng.choices(["time", "point", "fsize", "fills"], weights=[4, 4, 2, 2])[0]
        item = {"index": i, "run": run, "kind": kind}
        reached = [(f, p) for f, p in KILL_POINTS if ref["counts"].get(f"{f}:{p}", 0) > 0]
        # (limits up to where every write fits: a probe append leaves 64 KiB to spare)
        limit = int(math.exp(rng.uniform(math.log(32 * 1024), math.log(2 * ref["largest"] + 2 ** 17))))
        if kind == "time":
            item["signal"] = rng.choice(list(SIGNALS))
            item["at"] = round(rng.uniform(0.02, 1.1) * ref["wall"], 4)
        elif kind in ("point", "fills"):
            f, p = rng.choice(reached)
            item["point"] = {"file": f, "phase": p, "index": rng.randrange(ref["counts"][f"{f}:{p}"])}
            if kind == "point":
                item["signal"] = rng.choice(list(SIGNALS))
            else:   # the limit from a random write on: a disk that fills mid-run
                item["point"]["fsize"] = limit
        else:
            item["fsize"] = limit
        plan.append(item)
    return plan


def _inject(worker: Worker, item: dict, root: Path, refs: dict) -> dict:
    """One injection and every check after it; returns the item with its outcome and problems."""
    out = root / f"run{item['index']:03d}"
    logs = root / "logs"
    argv = RUNS[item["run"]] + ["--out", str(out)]
    options = {}
    if item["kind"] == "time":
        options["signal_at"] = [int(SIGNALS[item["signal"]]), item["at"]]
    elif item["kind"] == "point":
        options["kill_point"] = dict(item["point"], signal=int(SIGNALS[item["signal"]]))
    elif item["kind"] == "fills":
        options["kill_point"] = dict(item["point"])
    else:
        options["fsize"] = item["fsize"]
    clock = {"start": time.monotonic()}
    first = _run(worker, logs, f"{item['index']:03d}-run", argv, **options)
    clock["run"] = time.monotonic()
    code, err = first["exit"], first["stderr"]
    lines = [line for line in err.strip().splitlines() if line.strip()]
    problems = []
    # Ctrl-C while the command line builds the case or exports after the run (case.py, outside
    # Simulation.run, whose signal handling starts with the run's first file): exit 130, one line
    outside = (item["kind"] in ("time", "point") and item["signal"] == "SIGINT" and code == 128 + signal.SIGINT
               and "interrupted outside the run" in err)
    if "Traceback" in err or "internal error" in err:
        problems.append(f"a traceback or internal error: {err[-1500:]}")
    if outside:
        outcome = "SIGINT outside the run (case set-up or export): exit 130, one line"
        if len(lines) != 1:
            problems.append(f"an interruption outside the run must be one line: {err[-1500:]!r}")
    elif item["kind"] in ("fsize", "fills"):
        if code == 1:
            outcome = "write failure: exit 1, one line"
            if len(lines) != 1 or "cannot write its outputs" not in err:
                problems.append(f"a write failure must be one line naming it: {err[-1500:]!r}")
        elif code == 0:
            outcome = "finished under the limit"
        else:
            outcome = f"exit {code}"
            problems.append(f"a write failure ended with {code} (a signal or another code), not 1: {err[-1500:]}")
    else:
        sig = SIGNALS[item["signal"]]
        if outside:
            pass
        elif code == 0:
            outcome = "finished before the signal"
        elif code == 128 + sig:
            outcome = f"{item['signal']}: checkpointed and stopped ({code})"
            if not (len(lines) == 2 and lines[0].startswith("run interrupted") and "--resume" in lines[1]):
                problems.append(f"an interrupted run says where to resume, in two lines: {err[-1500:]!r}")
        elif code == -sig:
            outcome = f"{item['signal']}: killed ({code})"
        else:
            outcome = f"exit {code}"
            problems.append(f"{item['signal']} ended the run with {code}: {err[-1500:]}")
    # every reader opens what the fault left (a finished run: checked with its comparison below)
    finished = code == 0
    check = _verify(worker, out, refs[item["run"]]["out"] if finished else None,
                    logs / f"{item['index']:03d}-verify.json")
    problems += check["problems"]
    clock["verify"] = time.monotonic()
    # continue it: a resume must end where the uninterrupted run ended, bitwise
    if code != 0 and out.is_dir():
        second = _run(worker, logs, f"{item['index']:03d}-resume", ["--resume", str(out), "--threads", "1",
                                                                     "--no-progress"])
        if (out / "checkpoint.h5").is_file() or second["exit"] == 0:
            said = (logs / f"{item['index']:03d}-resume.out").read_text(errors="replace")
            # (killed after its last checkpoint: --resume finds the run complete and touches nothing,
            # so a temporary file of the write the kill cut short stays, beside complete outputs)
            resumed = "resumed" if "the run is complete" not in said else "already complete"
            if second["exit"] != 0 or "Traceback" in second["stderr"] or "internal error" in second["stderr"]:
                problems.append(f"--resume ended with {second['exit']}: {second['stderr'][-1500:]}")
        else:
            resumed = "nothing to resume (no checkpoint yet)"
            if second["exit"] != 2 or len(second["stderr"].strip().splitlines()) != 1 \
                    or "no checkpoint" not in second["stderr"]:
                problems.append(f"--resume without a checkpoint must be refused in one line: {second['stderr'][-800:]!r}")
    elif code != 0:
        resumed = "nothing to resume (no folder yet)"
    else:
        resumed = "finished"
    clock["resume"] = time.monotonic()
    if resumed in ("resumed", "already complete") and not problems:   # (read by the package's readers)
        problems += _verify(worker, out, refs[item["run"]]["out"], logs / f"{item['index']:03d}-compare.json",
                            readers=False, temporaries=resumed == "resumed")["problems"]
    clock["compare"] = time.monotonic()
    phases = {k: round(clock[k] - clock[prev], 3) for prev, k in zip(list(clock)[:-1], list(clock)[1:])}
    return dict(item, exit=code, outcome=outcome, resumed=resumed, files=check["files"], problems=problems,
                wall=round(first["wall"], 3), phases=phases)


@pytest.mark.slow
def test_fault_injection_campaign(tmp_path):
    """N_FAULTS injections (SIGINT/SIGTERM/SIGKILL at random wall times and inside the writes,
    random file-size limits) on the tiny runs; each leaves a folder every reader opens, ends as
    its fault must, and resumes to the uninterrupted run's outputs bitwise."""
    import resource
    t0 = time.monotonic()
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    rng = random.Random(SEED)

    def reference(worker, run):
        out = tmp_path / f"reference-{run}"
        counts = tmp_path / f"reference-{run}.counts.json"
        reply = _run(worker, tmp_path / "logs", f"reference-{run}", RUNS[run] + ["--out", str(out)],
                     counts=str(counts))
        assert reply["exit"] == 0, f"the reference run {run} failed: {reply['stderr'][-2000:]} {REPLAY}"
        largest = max(p.stat().st_size for p in out.rglob("*.h5"))
        return {"out": out, "wall": reply["wall"], "counts": json.loads(counts.read_text()), "largest": largest}

    refs = dict(zip(RUNS, _pool(list(RUNS), reference)))
    plan = _plan(rng, refs, N_FAULTS)
    if ONLY:
        plan = [item for item in plan if item["index"] in ONLY]
    results = _pool(plan, lambda worker, item: _inject(worker, item, tmp_path, refs),
                    warm=[ref["out"] for ref in refs.values()])
    wall = time.monotonic() - t0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)   # (the workers and their runs)
    (tmp_path / "results.json").write_text(json.dumps(results, indent=1, default=str))
    failed = [r for r in results if r["problems"]]
    outcomes = Counter((r["kind"], r["outcome"], r["resumed"]) for r in results)
    _record("faults", {"total": len(results), "wall_s": round(wall, 1), "cpu_s": round(cpu, 1), "workers": WORKERS,
                       "references": {run: {"wall_s": round(ref["wall"], 2), "largest_file": ref["largest"],
                                            "write_points": ref["counts"]} for run, ref in refs.items()},
                       "outcomes": [[k, o, r, n] for (k, o, r), n in sorted(outcomes.items())],
                       "failed": len(failed), "files_opened": sum(r["files"] for r in results)})
    print(f"fault campaign: {len(results)} injections in {wall:.0f} s on {WORKERS} workers ({cpu:.0f} CPU s)")
    for phase in ("run", "verify", "resume", "compare"):
        print(f"  {phase}: {sum(r['phases'][phase] for r in results):.1f} s in all")
    for (kind, outcome, resumed), n in sorted(outcomes.items()):
        print(f"  {n:4d}  {kind:6s} {outcome} -> {resumed}")
    report = "\n".join(f"injection {r['index']} ({r['run']}, {r['kind']}: "
                       f"{r.get('signal', '')} {r.get('at', r.get('point', r.get('fsize', '')))}) ended "
                       f"{r['exit']}: " + "; ".join(r["problems"]) for r in failed[:10])
    assert not failed, (f"{len(failed)} of {len(results)} injections failed {REPLAY} "
                        f"(one alone: SPHYSICS_ROUGH_CAMPAIGN_ONLY=<index>):\n{report}")
    if N_FAULTS >= 100 and not ONLY:
        assert len(results) >= 100
