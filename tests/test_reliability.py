"""The bad-input and fault suite: every case a user can cause, with the exact outcome expected.

Each parametrised id reads GROUP:CASE; tools/reliability_table.py runs this file (and the
signal tests of tests/test_checkpoint.py) and writes the table docs/reliability.md. Groups:
case-file, set, set-range (one out-of-range value for every bounded parameter, from the
schema), cli, resume, reader, api, sweep, disk, folder. An error a user causes is a ValueError
(exit code 2 on the command line) naming the file or the parameter, its value and what is
allowed; a failed run exits with 1; nothing prints a traceback.
"""
from __future__ import annotations

import contextlib
import dataclasses
import gc
import io as stdio
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

try:
    import tomllib
except ModuleNotFoundError:   # Python 3.10
    import tomli as tomllib

import sphysics_rough as sr
from sphysics_rough.core import checkpoint, io, probes
from sphysics_rough import cli, legacy
from sphysics_rough.instruments import report
from sphysics_rough.studies import sweep
from sphysics_rough.case import load_case, main as case_main
from sphysics_rough.model.config import CaseConfig

pytestmark = pytest.mark.reliability

BASE_DAMBREAK = 'name = "t"\n[geometry]\ntype = "dambreak"\n'

# -- case files: the text of a .toml, the words of the error ------------------------------------
CASE_FILES = [
    ("empty", "", "the file is empty"),
    ("no-geometry", 'name = "x"\n[physics]\nkernel = "wendland"\n', "no [geometry] table"),
    ("geometry-without-type", 'name = "x"\n[geometry]\ndx = 0.01\n', "no [geometry] table with type"),
    ("geometry-not-a-table", 'name = "x"\ngeometry = 3\n', "no [geometry] table"),
    ("unterminated-string", 'name = "x\n', "is not valid TOML"),
    ("binary", "\x00\x01\x02", "is not valid TOML"),
    ("unknown-top-level-key", 'name="x"\nfoo=1\n[geometry]\ntype="dambreak"\n', "unknown top-level parameter(s) foo"),
    ("misspelt-key", 'name="x"\n[geometry]\ntype="dambreak"\nlenght=2.0\n', "unknown parameter(s) geometry.lenght"),
    ("unknown-geometry", 'name="x"\n[geometry]\ntype="pipe"\n', "geometry.type = 'pipe' is not allowed"),
    ("dim-float", 'name="x"\ndim=2.0\n' + '[geometry]\ntype="dambreak"\n', "dim = 2.0 is not allowed"),
    ("dim-4", 'name="x"\ndim=4\n[geometry]\ntype="dambreak"\n', "dim = 4 is not allowed"),
    ("dim-string", 'name="x"\ndim="3"\n[geometry]\ntype="dambreak"\n', "dim = '3' is not allowed"),
    ("bool-as-string", 'name="x"\n[geometry]\ntype="periodic_channel"\ntop_wall="false"\n',
     "geometry.top_wall = 'false' must be true or false"),
    ("integer-as-fraction", BASE_DAMBREAK + "boundary_layers=2.5\n", "geometry.boundary_layers = 2.5 must be an integer"),
    ("integer-as-list", BASE_DAMBREAK + "boundary_layers=[2]\n", "geometry.boundary_layers = [2] must be an integer"),
    ("number-as-string", BASE_DAMBREAK + 'dx="0.01"\n', "geometry.dx = '0.01' must be a number"),
    ("negative-dx", BASE_DAMBREAK + "dx=-0.01\n", "geometry.dx = -0.01 is out of range"),
    ("nan-dx", BASE_DAMBREAK + "dx=nan\n", "geometry.dx = nan must be finite"),
    ("inf-length", BASE_DAMBREAK + "length=inf\n", "geometry.length = inf must be finite"),
    ("unknown-kernel", BASE_DAMBREAK + '[physics]\nkernel="gauss"\n', "physics.kernel = 'gauss' is not allowed"),
    ("gravity-components", BASE_DAMBREAK + "[physics]\ngravity=[0.0,0.0,-9.81]\n", "must have dim = 2 components"),
    ("3d-key-in-2d", BASE_DAMBREAK + "width=1.0\n", "geometry.width applies only to 3D cases"),
    ("symmetry-in-2d", 'name="x"\n[geometry]\ntype="periodic_channel"\nsymmetry_y=true\n',
     "geometry.symmetry_y applies only to 3D cases"),
    ("symmetry-and-periodic", 'name="x"\ndim=3\n[geometry]\ntype="periodic_channel"\nwidth=0.2\nsymmetry_y=true\n'
                              'periodic_y=true\n', "geometry.symmetry_y = true must be used with"),
    ("bed-on-a-dam-break", BASE_DAMBREAK + "[bed]\ndrag_cd=1.0\n", "[bed] applies only to geometry.type = 'rough_channel'"),
    ("slope-on-a-dam-break", BASE_DAMBREAK + "[physics]\nslope=0.01\n", "physics.slope applies only to"),
    ("top-wall-on-a-tank", 'name="x"\n[geometry]\ntype="box_tank"\ntop_wall=true\n', "geometry.top_wall applies only to"),
    ("column-on-a-channel", 'name="x"\n[geometry]\ntype="periodic_channel"\ncolumn_length=0.5\n',
     "geometry.column_length applies only to"),
    ("flow-on-a-tank", 'name="x"\n[geometry]\ntype="box_tank"\n[flow]\nks=0.01\n', "[flow] applies only to"),
    ("column-outside-tank", BASE_DAMBREAK + "length=1.0\ncolumn_length=2.0\n", "puts fluid outside the tank"),
    ("water-above-walls", BASE_DAMBREAK + "height=1.0\nfill_depth=2.0\n", "puts fluid outside the tank"),
    ("empty-name", 'name=""\n[geometry]\ntype="dambreak"\n', "name = '' is not allowed"),
    ("name-with-slash", 'name="a/b"\n[geometry]\ntype="dambreak"\n', "name = 'a/b' is not allowed"),
    ("name-not-a-string", 'name=3\n[geometry]\ntype="dambreak"\n', "name = 3 must be a string"),
    ("end-time-zero", BASE_DAMBREAK + "[time]\nend_time=0.0\n", "time.end_time = 0.0 is out of range"),
    ("output-after-end", BASE_DAMBREAK + "[time]\nend_time=1.0\noutput_every=2.0\n", "must be <= time.end_time"),
    ("unknown-integrator", BASE_DAMBREAK + '[time]\nintegrator="rk4"\n', "time.integrator = 'rk4' is not allowed"),
    ("verlet-sync-cfl", BASE_DAMBREAK + '[time]\nintegrator="verlet"\nverlet_sync=true\ncfl=0.4\n',
     "out of range for the synchronised Verlet step"),
    ("probes-not-a-list", BASE_DAMBREAK + '[probes]\nvelocity="here"\n', "probes.velocity = 'here' must be a list"),
    ("probe-point-size", BASE_DAMBREAK + "[probes]\nvelocity=[[0.5, 0.1, 0.2]]\n", "probes.velocity"),
    ("lowpass-above-nyquist", BASE_DAMBREAK + "[probes]\nwave=[0.5]\ninterval=0.01\nlowpass_hz=80.0\n",
     "below the Nyquist frequency"),
    ("quick-not-a-table", 'name="x"\nquick=3\n[geometry]\ntype="dambreak"\n', "[quick] must be a table"),
    ("preset-typo", BASE_DAMBREAK + '[presets.a]\ngeometry={lenght=1}\n', "[presets.a]: unknown parameter 'geometry.lenght'"),
    ("preset-out-of-range", BASE_DAMBREAK + '[presets.a]\ngeometry={dx=5.0}\n', "geometry.dx = 5.0 is out of range"),
    ("laminar-without-viscosity", BASE_DAMBREAK + '[physics]\nviscosity="laminar"\nnu0=0.0\n', "physics.nu0 = 0.0"),
    ("bed-type", 'name="x"\n[geometry]\ntype="rough_channel"\n[bed]\ntype="gravel"\n', "bed.type = 'gravel' is not allowed"),
    ("height-on-a-channel", 'name="x"\n[geometry]\ntype="periodic_channel"\nheight=1.0\n', "geometry.height applies only to"),
    # found by the randomised campaign (tests/test_reliability_campaign.py)
    ("physics-not-a-table", 'name="x"\nphysics=false\n[geometry]\ntype="dambreak"\n', "[physics] must be a table"),
    ("bed-key-named", BASE_DAMBREAK + "[bed]\ndatum_below_crest=0.0\n", "remove it (bed.datum_below_crest)"),
    ("newline-in-a-key", BASE_DAMBREAK + '"a\\nb"=1\n', "unknown parameter(s) 'geometry.a\\nb'"),
    ("empty-key", 'name="x"\n""=1\n[geometry]\ntype="dambreak"\n', "unknown top-level parameter(s) '':"),
]


@pytest.mark.parametrize("text, words", [c[1:] for c in CASE_FILES], ids=[f"case-file:{c[0]}" for c in CASE_FILES])
def test_case_file(text, words, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_bytes(text.encode("latin1"))
    with pytest.raises(ValueError) as exc:
        CaseConfig.from_toml(path).validate()
    assert words in str(exc.value), str(exc.value)
    assert str(path) in str(exc.value)   # the file is named


def test_case_file_missing(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        CaseConfig.from_toml(tmp_path / "nope.toml")


# -- --set / overrides on a packaged case ---------------------------------------------------------
SETS = [
    ("unknown-key", "dambreak", "geometry.lenght", 1.0, "unknown parameter 'geometry.lenght'"),
    ("unknown-section", "dambreak", "geomtry.dx", 0.01, "unknown parameter 'geomtry.dx'"),
    ("bool-for-number", "dambreak", "geometry.dx", True, "geometry.dx = True must be a number"),
    ("string-for-number", "dambreak", "physics.alpha", "lots", "physics.alpha = 'lots' must be a number"),
    ("list-for-number", "dambreak", "physics.alpha", [0.1], "physics.alpha = [0.1] must be a number"),
    ("string-for-bool", "condition8", "time.verlet_sync", "yes", "time.verlet_sync = 'yes' must be true or false"),
    ("number-for-choice", "dambreak", "physics.kernel", 2, "physics.kernel = 2 is not allowed"),
    ("float-for-integer", "dambreak", "time.shepard_every", 2.5, "time.shepard_every = 2.5 must be an integer"),
    ("dim-1", "dambreak", "dim", 1, "dim = 1 is not allowed"),
    ("gravity-scalar", "dambreak", "physics.gravity", -9.81, "physics.gravity = -9.81 must be a list"),
    ("gravity-wrong-length", "dambreak", "physics.gravity", [0.0, 0.0, -9.81], "must have dim = 2 components"),
    ("mach-too-high", "condition8", "physics.c0", 1.0, "physics.c0 = 1 m/s"),
    ("dx-too-fine", "condition8", "geometry.dx", 1e-5, "at most 5e+07 are allowed"),
    ("probe-outside", "condition8", "probes.velocity", [[0.2, 5.0]], "outside"),
    ("symmetry-in-2d", "condition8", "geometry.symmetry_y", True, "geometry.symmetry_y applies only to 3D cases"),
    ("cfl-verlet-sync", "condition8", "time.cfl", 0.3, "out of range for the synchronised Verlet step"),
    ("table-as-number", "still_water", "geometry", 3, "geometry = 3 must be a table"),
    ("empty-inline-table", "still_water", "geometry", {}, "geometry = {} is an empty table"),
    ("inline-table-unknown-key", "still_water", "geometry", {"lenght": 1.0}, "unknown parameter 'geometry.lenght'"),
    ("top-wall-on-a-3d-tank", "still_water3d", "geometry.top_wall", True,
     "geometry.top_wall applies only to geometry.type = 'periodic_channel', not 'box_tank'"),
    ("periodic-y-on-a-3d-tank", "still_water3d", "geometry.periodic_y", True,
     "geometry.periodic_y applies only to geometry.type = 'periodic_channel' or 'rough_channel', not 'box_tank'"),
    ("inline-top-wall-on-a-3d-tank", "still_water3d", "geometry", {"top_wall": False}, "geometry.top_wall applies only to"),
    ("width-in-2d", "dambreak", "geometry.width", 1.0, "geometry.width applies only to 3D cases"),
    ("bed-on-a-tank", "still_water", "bed.drag_cd", 1.0, "bed.drag_cd: [bed] applies only to geometry.type = 'rough_channel'"),
    ("height-on-a-channel", "condition8", "geometry.height", 1.0, "geometry.height applies only to"),
]


@pytest.mark.parametrize("case, key, value, words", [c[1:] for c in SETS], ids=[f"set:{c[0]}" for c in SETS])
def test_set(case, key, value, words):
    with pytest.raises(ValueError) as exc:
        cfg = load_case(case, overrides={key: value})
        cfg.validate()
        sr.Simulation(cfg, threads=1)   # (the probe positions are checked against the domain here)
    assert words in str(exc.value), str(exc.value)


@pytest.mark.parametrize("case, text", [("still_water", "geometry={dx=0.05}"), ("still_water3d", "geometry={dx=0.05}"),
                                        ("condition8", "physics={alpha=0.2, kernel='cubic'}")],
                         ids=["set:inline-table-merges-2d", "set:inline-table-merges-3d", "set:inline-table-merges-physics"])
def test_set_inline_table_changes_only_its_keys(case, text):
    # an inline table is merged key by key: the rest of the section stays the case's, not the defaults
    table = cli.parse_overrides([text])
    section, values = next(iter(table.items()))
    dotted = {f"{section}.{k}": v for k, v in values.items()}
    got = load_case(case, overrides=table)
    assert got.to_toml() == load_case(case, overrides=dotted).to_toml()
    assert got.geometry.type == load_case(case).geometry.type and got.name == load_case(case).name


def test_set_key_that_does_not_apply_on_the_command_line(tmp_path, capsys):
    got, text = _cli(["still_water3d", "--quick", "--out", str(tmp_path / "run"), "--set", "geometry.periodic_y=true"],
                     capsys)
    assert got == 2 and "geometry.periodic_y applies only to geometry.type" in text, text
    assert not (tmp_path / "run").exists()


def test_sweep_point_with_a_key_that_does_not_apply():
    runs = sweep.plan("still_water", {"geometry.top_wall": [True]}, quick=True)
    assert "geometry.top_wall applies only to geometry.type = 'periodic_channel'" in runs[0].error


def _bounded_fields():
    """Every parameter with a declared range, and a value beyond it."""
    out = []
    cfg = CaseConfig()
    for section in ("geometry", "physics", "time", "bed", "flow", "probes"):
        for f in dataclasses.fields(getattr(cfg, section)):
            meta = f.metadata
            if meta.get("choices") is not None or (meta.get("lo") is None and meta.get("hi") is None):
                continue
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            if isinstance(default, list) or isinstance(default, bool):
                continue
            bad = meta["hi"] * 2 + 1 if meta.get("hi") is not None else meta["lo"] - 1
            out.append((f"{section}.{f.name}", int(bad) if isinstance(default, int) else float(bad)))
    return out


BOUNDED = _bounded_fields()


def _case_where_it_applies(key):
    """A packaged case (and overrides) whose geometry uses ``key``: elsewhere the key is refused
    for not applying, before its range is looked at."""
    if key.split(".")[0] in ("bed", "flow") or key == "physics.slope":
        return "condition8", {}
    if key in ("geometry.width", "geometry.column_width"):
        return "dambreak", {"dim": 3}
    return "dambreak", {}


@pytest.mark.parametrize("key, value", BOUNDED, ids=[f"set-range:{k}" for k, _ in BOUNDED])
def test_every_bounded_parameter_refuses_a_value_beyond_its_range(key, value):
    case, extra = _case_where_it_applies(key)
    with pytest.raises(ValueError) as exc:
        load_case(case, overrides={**extra, key: value}).validate()
    assert f"{key} = {value!r} is out of range: must be in" in str(exc.value), str(exc.value)


# -- command line (in process: argparse errors are SystemExit(2)) --------------------------------
def _cli(argv, capsys):
    try:
        code = case_main(argv)
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    assert "Traceback" not in out.err
    return code, out.out + out.err


CLI = [
    ("until-inf", ["--until", "inf"], 2, "--until inf is out of range"),
    ("until-negative", ["--until", "-1"], 2, "--until -1.0 is out of range"),
    ("until-not-a-number", ["--until", "soon"], 2, "invalid float value: 'soon'"),
    ("output-every-zero", ["--output-every", "0"], 2, "--output-every 0.0 is out of range"),
    ("threads-zero", ["--threads", "0"], 2, "--threads 0 is out of range"),
    ("threads-far-above-the-cores", ["--threads", "100000"], 2, "--threads 100000 is out of range: must be an integer in [1, "),
    ("checkpoint-every-negative", ["--checkpoint-every", "-5"], 2, "--checkpoint-every -5.0 is out of range"),
    ("dim-4", ["--dim", "4"], 2, "invalid choice: 4"),
    ("unknown-preset", ["--preset", "nosuch"], 2, "preset = 'nosuch' is not defined"),
    ("set-without-equals", ["--set", "geometry.dx"], 2, "--set expects KEY=VALUE"),
    ("set-bad-toml", ["--set", "physics.gravity=[0.0, -9.81"], 2,
     "--set physics.gravity: '[0.0, -9.81' is not a valid TOML value"),
    ("set-empty-value", ["--set", "physics.alpha="], 2, "--set physics.alpha: the value is empty"),
    ("set-empty-key", ["--set", "=3"], 2, "the key before '=' is empty"),
    ("set-unknown-key", ["--set", "geometry.lenght=2"], 2, "unknown parameter 'geometry.lenght'"),
    ("set-out-of-range", ["--set", "geometry.dx=-1"], 2, "geometry.dx = -1 is out of range"),
]


@pytest.mark.parametrize("flags, code, words", [c[1:] for c in CLI], ids=[f"cli:{c[0]}" for c in CLI])
def test_cli(flags, code, words, tmp_path, capsys):
    got, text = _cli(["still_water", "--quick", "--out", str(tmp_path / "run"), *flags], capsys)
    assert got == code and words in text, text
    assert not (tmp_path / "run").exists()


def test_cli_unknown_case(tmp_path, capsys):
    got, text = _cli(["nosuchcase", "--out", str(tmp_path / "r")], capsys)
    assert got == 2 and "nosuchcase" in text


def test_cli_no_case_name(capsys):
    got, text = _cli([], capsys)
    assert got == 2 and "a case name is required" in text


def test_folder_out_is_a_file(tmp_path, capsys):
    target = tmp_path / "afile"
    target.write_text("x")
    got, text = _cli(["still_water", "--quick", "--out", str(target)], capsys)
    assert got == 2 and "is a file, not a folder" in text
    assert target.read_text() == "x"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_folder_out_read_only(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        got, text = _cli(["still_water", "--quick", "--out", str(ro / "run")], capsys)
    finally:
        ro.chmod(0o755)
    assert got == 2 and "is not writable" in text


def test_folder_out_under_a_file(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    got, text = _cli(["still_water", "--quick", "--out", str(tmp_path / "f" / "run")], capsys)
    assert got == 2 and "not writable" in text


# -- resume --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("short") / "run"
    with contextlib.redirect_stdout(stdio.StringIO()), contextlib.redirect_stderr(stdio.StringIO()):
        assert case_main(["still_water", "--quick", "--until", "0.02", "--output-every", "0.01", "--out", str(run),
                          "--no-progress", "--threads", "1"]) == 0
    return run


def _copy(run, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(run, dst)
    return dst


def _listing(run):
    return sorted((p.relative_to(run).as_posix(), p.stat().st_size, p.stat().st_mtime_ns) for p in run.rglob("*")
                  if p.is_file() and p.name != io.LOCK_NAME)


def test_resume_wrong_case_touches_nothing(short_run, tmp_path, capsys):
    run = _copy(short_run, tmp_path)
    before = _listing(run)
    got, text = _cli(["dambreak", "--resume", str(run), "--until", "0.04"], capsys)
    assert got == 2 and "still_water" in text
    assert _listing(run) == before


def test_resume_finished_run(short_run, tmp_path, capsys):
    run = _copy(short_run, tmp_path)
    got, text = _cli(["--resume", str(run)], capsys)
    assert got == 0 and "the run is complete" in text


def test_resume_without_checkpoint(tmp_path, capsys):
    got, text = _cli(["--resume", str(tmp_path)], capsys)
    assert got == 2 and "no checkpoint at" in text


def test_resume_refuses_set(short_run, tmp_path, capsys):
    got, text = _cli(["--resume", str(short_run), "--set", "geometry.dx=0.05"], capsys)
    assert got == 2 and "cannot be used with --resume" in text


def test_resume_until_inf(short_run, tmp_path, capsys):
    got, text = _cli(["--resume", str(short_run), "--until", "inf"], capsys)
    assert got == 2 and "--until inf is out of range" in text


def _flip_byte_in(path: Path, dataset: str):
    with h5py.File(path, "r") as fh:
        offset = fh[dataset].id.get_offset()
    with open(path, "r+b") as raw:
        raw.seek(offset + 3)
        b = raw.read(1)
        raw.seek(offset + 3)
        raw.write(bytes([b[0] ^ 0x10]))


def test_resume_detects_a_flipped_byte(short_run, tmp_path, capsys):
    run = _copy(short_run, tmp_path)
    _flip_byte_in(run / checkpoint.CHECKPOINT_NAME, "particles/vel")
    before = _listing(run)
    got, text = _cli(["--resume", str(run), "--until", "0.04"], capsys)
    assert got == 2 and "fails its SHA-256 check" in text
    assert _listing(run) == before


@pytest.mark.parametrize("strip", ["datasets", "attrs", "all"])
def test_resume_refuses_a_checkpoint_stripped_of_its_hashes(short_run, tmp_path, capsys, strip):
    # removing the sha256 attributes must not switch the check off (a format-3 file always has them)
    run = _copy(short_run, tmp_path)
    path = run / checkpoint.CHECKPOINT_NAME
    _flip_byte_in(path, "particles/pos")
    with h5py.File(path, "r+") as fh:
        if strip in ("attrs", "all"):
            del fh.attrs["attrs_sha256"]
        if strip in ("datasets", "all"):
            fh.visititems(lambda name, obj: obj.attrs.__delitem__("sha256")
                          if isinstance(obj, h5py.Dataset) and "sha256" in obj.attrs else None)
    before = _listing(run)
    got, text = _cli(["--resume", str(run), "--until", "0.04"], capsys)
    assert got == 2 and ("has no SHA-256 attribute" in text or "has no attrs_sha256 attribute" in text), text
    assert str(path) in text and "format_version 3" in text
    assert _listing(run) == before
    with pytest.raises(ValueError, match="the file was altered"):
        checkpoint.read_checkpoint(path)


def test_resume_truncated_checkpoint(short_run, tmp_path, capsys):
    run = _copy(short_run, tmp_path)
    path = run / checkpoint.CHECKPOINT_NAME
    path.write_bytes(path.read_bytes()[:2000])
    got, text = _cli(["--resume", str(run), "--until", "0.04"], capsys)
    assert got == 2 and "cannot be read" in text and str(path) in text


def test_resume_future_format_version(short_run, tmp_path, capsys):
    run = _copy(short_run, tmp_path)
    with h5py.File(run / checkpoint.CHECKPOINT_NAME, "r+") as fh:
        fh.attrs["format_version"] = 99
    got, text = _cli(["--resume", str(run), "--until", "0.04"], capsys)
    assert got == 2 and "format_version = 99" in text


def test_resume_edited_clock(short_run, tmp_path, capsys):
    run = _copy(short_run, tmp_path)
    with h5py.File(run / checkpoint.CHECKPOINT_NAME, "r+") as fh:
        fh.attrs["time"] = 0.5
    got, text = _cli(["--resume", str(run), "--until", "0.6"], capsys)
    assert got == 2 and "attributes (time, step, case, ...) fail their SHA-256 check" in text


# -- readers -------------------------------------------------------------------------------------
def test_reader_snapshot_not_hdf5(tmp_path):
    bad = tmp_path / "snap_00000001.h5"
    bad.write_text("not hdf5")
    with pytest.raises(ValueError, match="cannot be read as a snapshot file") as exc:
        io.read_snapshot(bad)
    assert str(bad) in str(exc.value)


def test_reader_snapshot_other_hdf5(tmp_path):
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as fh:
        fh["x"] = [1, 2]
    with pytest.raises(ValueError, match="not a sphysics_rough snapshot"):
        io.read_snapshot(other)


def test_reader_snapshot_missing(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such snapshot file"):
        io.read_snapshot(tmp_path / "none.h5")


def test_reader_diagnostics_missing(tmp_path):
    with pytest.raises(FileNotFoundError, match="diagnostics.h5: no such diagnostics file"):
        io.read_diagnostics(tmp_path)


def test_reader_diagnostics_wrong_layout(tmp_path):
    with h5py.File(tmp_path / "diagnostics.h5", "w") as fh:
        fh["x"] = [1]
    with pytest.raises(ValueError, match="not a sphysics_rough diagnostics file"):
        io.read_diagnostics(tmp_path)


def test_reader_probes_missing(tmp_path):
    with pytest.raises(FileNotFoundError, match="no probe file"):
        probes.read_probes(tmp_path)


def test_reader_report_on_a_truncated_probe_file_does_not_hang(tmp_path):
    run = tmp_path / "c8"
    with contextlib.redirect_stdout(stdio.StringIO()), contextlib.redirect_stderr(stdio.StringIO()):
        assert case_main(["condition8", "--quick", "--until", "0.2", "--output-every", "0.1", "--out", str(run),
                          "--no-progress", "--threads", "1"]) == 0
    data = (run / "probes.h5").read_bytes()
    (run / "probes.h5").write_bytes(data[: len(data) // 2])
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "sphysics_rough.instruments.report", str(run)], capture_output=True, text=True,
                          timeout=120)
    assert time.perf_counter() - t0 < 60
    assert proc.returncode == 2 and "probes.h5" in proc.stderr and "Traceback" not in proc.stderr


@pytest.fixture(scope="module")
def probe_run(tmp_path_factory):
    """A rough channel with probes (0.2 s, 21 samples) and a copy without diagnostics.h5 (the
    report then judges steadiness on the probe profile alone)."""
    run = tmp_path_factory.mktemp("probes") / "c8"
    with contextlib.redirect_stdout(stdio.StringIO()), contextlib.redirect_stderr(stdio.StringIO()):
        assert case_main(["condition8", "--quick", "--until", "0.2", "--output-every", "0.1", "--out", str(run),
                          "--no-progress", "--threads", "1"]) == 0
    alone = run.parent / "probes_alone"
    shutil.copytree(run, alone)
    (alone / "diagnostics.h5").unlink()
    return {"diagnostics": run, "probes-alone": alone}


@pytest.mark.parametrize("which", ["diagnostics", "probes-alone"])
def test_reader_report_window_of_one_sample_is_refused(probe_run, which, tmp_path, capsys):
    run = probe_run[which]
    last = float(probes.read_probes(run).time[-1])
    assert report.main([str(run), "--from", f"{last - 1e-6:.9g}", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "leaves 1 probe sample(s) in the averaging window" in err and "--from" in err, err
    assert "must be <= " in err and "probes.h5" in err
    assert not (tmp_path / "report.json").exists()


@pytest.mark.parametrize("which", ["diagnostics", "probes-alone"])
def test_reader_report_window_shorter_than_the_steadiness_window_is_not_called_steady(probe_run, which, tmp_path):
    run = probe_run[which]
    times = probes.read_probes(run).time
    out, _ = report.analyse(run, t_from=float(times[-3]))
    assert out["samples"] == 3 and out["steady"] is False
    assert out["verdict"].startswith("steadiness not judged") and "shorter than 2 s" in out["verdict"], out["verdict"]


def test_reader_report_window_of_two_samples_is_not_judged(probe_run, monkeypatch):
    # a window long enough in seconds but with too few samples for a trend
    from sphysics_rough.instruments import uniform_flow
    monkeypatch.setattr(uniform_flow, "MIN_WINDOW", 1e-3)
    run = probe_run["probes-alone"]
    out, _ = report.analyse(run, t_from=float(probes.read_probes(run).time[-2]))
    assert out["samples"] == 2 and out["steady"] is False
    assert "holds 2 samples, too few for a trend" in out["verdict"], out["verdict"]


def test_reader_legacy_indat_garbage(tmp_path):
    (tmp_path / "INDAT").write_text("1 2 three\n")
    with pytest.raises(ValueError) as exc:
        legacy.read_indat(tmp_path / "INDAT")
    assert "INDAT" in str(exc.value)


def test_reader_legacy_missing_ipart(tmp_path):
    src = Path(__file__).parent / "regression" / "data"
    case = next(p for p in sorted(src.iterdir()) if (p / "INDAT").is_file())
    shutil.copy(case / "INDAT", tmp_path / "INDAT")
    with pytest.raises((ValueError, FileNotFoundError)) as exc:
        legacy.read_case(tmp_path)
    assert "IPART" in str(exc.value)


def _legacy_copy(tmp_path, indat=None, ipart=None, gravity=None, indat_xz=None):
    """Upstream case A in tmp_path, with one INDAT value, one IPART line or a GRAVITY_OVERRIDE
    changed: indat = (field, text), ipart = (line, column, text)."""
    import lzma
    src = Path(__file__).parent / "regression" / "data" / "A"
    lines = (src / "INDAT").read_text().splitlines()
    if indat is not None:
        lines[legacy.INDAT_FIELDS.index(indat[0])] = f"  {indat[1]}"
    if indat_xz is not None:
        (tmp_path / "INDAT.xz").write_bytes(indat_xz)
    else:
        (tmp_path / "INDAT").write_text("\n".join(lines) + "\n")
    rows = lzma.decompress((src / "IPART.xz").read_bytes()).decode().splitlines()
    if ipart is not None:
        line, col, text = ipart
        values = rows[line - 1].split()
        values[col] = text
        rows[line - 1] = "".join(f"{v:>16}" for v in values)
    (tmp_path / "IPART").write_text("\n".join(rows) + "\n")
    if gravity is not None:
        (tmp_path / "GRAVITY_OVERRIDE").write_text(gravity)
    return tmp_path


LEGACY_FAULTS = [
    ("indat-not-a-number", dict(indat=("dx", "abc")), "INDAT", "INDAT value 22 (dx) = 'abc' must be a number"),
    ("indat-integer-as-fraction", dict(indat=("nb", "80.5")), "INDAT", "INDAT value 27 (nb) = '80.5' must be an integer"),
    ("indat-nan", dict(indat=("h", "NaN")), "INDAT", "INDAT value 25 (h) = 'NaN' must be finite"),
    ("indat-nb-above-np", dict(indat=("nb", "6000")), "INDAT", "INDAT nb = 6000 is out of range: must be in [0, np = 5123]"),
    ("indat-zero-dx", dict(indat=("dx", "0.0")), "INDAT", "INDAT dx = 0.0 is out of range: must be > 0"),
    ("indat-xz-corrupt", dict(indat_xz=b"\xfd7zXZ\x00 not really xz"), "INDAT.xz", "archive is damaged"),
    ("ipart-not-a-number", dict(ipart=(900, 2, "fast")), "IPART", "line 900, column 3 (u) = 'fast' must be a number"),
    ("ipart-far-away", dict(ipart=(5123, 0, "0.1E+31")), "IPART", "particle 5123 (line 5123) has x = 1e+30: outside"),
    ("ipart-nan-density", dict(ipart=(900, 4, "NaN")), "IPART", "particle 900 (line 900) has rho = nan: must be finite"),
    ("ipart-zero-mass", dict(ipart=(900, 6, "0.0")), "IPART", "particle 900 (line 900) has m = 0: must be > 0"),
    ("gravity-short", dict(gravity="0.0\n"), "GRAVITY_OVERRIDE", "GRAVITY_OVERRIDE = '0.0' must be two finite numbers"),
    ("gravity-not-a-number", dict(gravity="0.0 down\n"), "GRAVITY_OVERRIDE", "must be two finite numbers"),
]


@pytest.mark.parametrize("change, name, words", [c[1:] for c in LEGACY_FAULTS],
                         ids=[f"reader:legacy-{c[0]}" for c in LEGACY_FAULTS])
def test_reader_legacy_fault_is_one_error_naming_file_and_field(change, name, words, tmp_path):
    folder = _legacy_copy(tmp_path, **change)
    with pytest.raises(ValueError) as exc:
        legacy.simulation(folder, threads=1)
    assert words in str(exc.value), str(exc.value)
    assert str(folder / name) in str(exc.value), str(exc.value)


def test_reader_export_without_snapshots(tmp_path, capsys):
    from sphysics_rough.core import export
    assert export.main([str(tmp_path)]) == 2
    assert "has no snapshots" in capsys.readouterr().err


# -- the Python API ------------------------------------------------------------------------------
def test_api_run_until_inf():
    sim = sr.Simulation(load_case("still_water", quick=True), threads=1)
    with pytest.raises(ValueError, match="until = inf is out of range"):
        sim.run(until=float("inf"), progress=False)


def test_api_run_output_every_zero():
    sim = sr.Simulation(load_case("still_water", quick=True), threads=1)
    with pytest.raises(ValueError, match="output_every = 0.0 is out of range"):
        sim.run(until=0.01, output_every=0.0, progress=False)


def test_api_unvalidated_config_is_refused():
    cfg = load_case("still_water", quick=True)
    cfg.geometry.dx = -1.0
    with pytest.raises(ValueError, match="geometry.dx = -1.0 is out of range"):
        sr.Simulation(cfg, threads=1)


def test_api_threads_zero():
    with pytest.raises(ValueError, match="threads"):
        sr.Simulation(load_case("still_water", quick=True), threads=0)


def test_api_memory_estimate_refuses_before_allocating():
    cfg = load_case("dambreak", overrides={"geometry.length": 1000.0, "geometry.height": 1000.0,
                                           "geometry.fill_depth": 0.1, "geometry.column_length": 0.1,
                                           "geometry.dx": 0.01})
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="GiB available"):
        sr.Simulation(cfg, threads=1)
    assert time.perf_counter() - t0 < 5   # refused from the estimate, nothing generated


def test_api_view_outlives_its_simulation():
    sim = sr.Simulation(load_case("still_water", quick=True), threads=1)
    view = sim.view("rho")
    values = view.copy()
    del sim
    gc.collect()
    other = sr.Simulation(load_case("dambreak", quick=True), threads=1)
    rho_other = other.state()["rho"].copy()
    assert np.array_equal(view, values)   # still the first simulation's memory
    view[:] = -1.0
    assert np.array_equal(other.state()["rho"], rho_other)


def test_api_second_run_into_a_locked_folder(tmp_path):
    run = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from sphysics_rough.core import io\n"
                               f"with io.run_lock({str(run)!r}):\n    print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        sim = sr.Simulation(load_case("still_water", quick=True), threads=1)
        with pytest.raises(ValueError, match="is in use by another run"):
            sim.run(until=0.01, output_dir=run, progress=False)
        proc = subprocess.run([sys.executable, "-m", "sphysics_rough.case", "still_water", "--quick", "--out", str(run),
                               "--overwrite", "--until", "0.01"], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2 and "is in use by another run" in proc.stderr
    finally:
        holder.kill()
        holder.wait()


def test_api_config_not_a_case_config():
    with pytest.raises(TypeError, match=r"config = 'still_water' must be a CaseConfig \(a case by name: "
                                        r"sphysics_rough.model.cases.load_case\('still_water'\)\), got str"):
        sr.Simulation("still_water")


def test_api_particles_not_a_particle_set():
    with pytest.raises(TypeError, match="particles must be a sphysics_rough.model.geometry.ParticleSet .* got ndarray"):
        sr.Simulation(load_case("still_water", quick=True), particles=np.zeros((10, 2)), threads=1)


@pytest.mark.parametrize("kwargs, words", [({"until": "abc"}, "until = 'abc' must be a number of seconds"),
                                           ({"until": 0.01, "output_every": True}, "output_every = True must be a number"),
                                           ({"until": 0.01, "output_dir": 3}, "output_dir = 3 must be a folder path")],
                         ids=["api:until-a-string", "api:output-every-a-bool", "api:output-dir-a-number"])
def test_api_run_argument_of_the_wrong_type(kwargs, words):
    sim = sr.Simulation(load_case("still_water", quick=True), threads=1)
    with pytest.raises(TypeError) as exc:
        sim.run(progress=False, **kwargs)
    assert words in str(exc.value), str(exc.value)
    assert sim.step == 0


def test_api_list_snapshots_of_a_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such run folder") as exc:
        io.list_snapshots(tmp_path / "nosuchrun")
    assert str(tmp_path / "nosuchrun") in str(exc.value)
    assert io.list_snapshots(tmp_path).empty   # a folder without snapshots is still an empty table


def test_api_second_run_into_a_folder_of_another_run(tmp_path):
    run = tmp_path / "run"
    first = sr.Simulation(load_case("still_water", quick=True), threads=1)
    first.run(until=0.01, output_every=0.01, output_dir=run, progress=False)
    first.run(until=0.02, output_every=0.01, output_dir=run, progress=False)   # the same run, continued
    before = _listing(run)
    second = sr.Simulation(load_case("dambreak", quick=True), threads=1)
    with pytest.raises(ValueError, match=r"already holds 3 snapshots of an earlier run: .* overwrite=True"):
        second.run(until=0.01, output_every=0.01, output_dir=run, progress=False)
    assert _listing(run) == before and second.step == 0
    second.run(until=0.01, output_every=0.01, output_dir=run, progress=False, overwrite=True)
    assert len(io.list_snapshots(run)) == 2 and io.list_snapshots(run).time.max() < 0.015
    assert CaseConfig.from_toml(run / "case.toml", resolved=True).name == "dambreak"


def test_api_threads_far_above_the_cores_refused_a_few_above_warned(monkeypatch):
    from sphysics_rough.core import resources
    monkeypatch.setattr(resources, "usable_cores", lambda: 2)
    monkeypatch.setattr(resources, "_WARNED", set())
    cfg = load_case("still_water", quick=True)
    with pytest.raises(ValueError, match=r"threads = 1000 is out of range: must be an integer in \[1, 8\] "
                                         r"\(4 x the 2 CPU cores"):
        sr.Simulation(cfg, threads=1000)
    with pytest.warns(RuntimeWarning, match=r"threads = 3 is more than the 2 CPU cores .* \(a warning; above 8 it "
                                            r"is refused\)"):
        sr.Simulation(cfg, threads=3)
    sr.set_num_threads(1)


def test_api_overrides_unknown_key():
    with pytest.raises(ValueError, match="unknown parameter 'time.dtt'"):
        load_case("dambreak").with_overrides({"time.dtt": 1e-4})


@pytest.mark.parametrize("key, value, words", [
    ("physics.c0", 196.0, "c0 = 196 m/s from physics.c0"),                      # the acoustic limit of time.dt
    ("physics.sound_speed_coefficient", 400.0, "from physics.sound_speed_coefficient"),
    ("physics.h_coefficient", 1.5, "physics.h_coefficient"),                    # boundary layers too thin for h
], ids=["api:cross-parameter-names-c0", "api:cross-parameter-names-coefficient", "api:cross-parameter-names-h"])
def test_api_a_cross_parameter_refusal_names_the_parameter_changed(key, value, words):
    # found by the randomised campaign: these refusals named time.dt or the boundary layers only
    with pytest.raises(ValueError) as exc:
        load_case("dambreak").with_overrides({key: value, **({"geometry.boundary_layers": 1}
                                                             if key == "physics.h_coefficient" else {})})
    assert words in str(exc.value) and key in str(exc.value), str(exc.value)


def test_api_a_tuple_in_core_reads_back_from_case_toml():
    # found by the randomised campaign: an accepted tuple was written as "(0.1, 0.2)", not TOML
    cfg = load_case("still_water").with_overrides({"core.sps_canopy_z": (0.1, 0.2)})
    assert CaseConfig.from_dict(tomllib.loads(cfg.to_toml())).to_toml() == cfg.to_toml()


# -- sweeps --------------------------------------------------------------------------------------
SWEEP_FILES = [
    ("quick-as-string", 'case = "still_water"\nquick = "no"\n[grid]\n"geometry.dx" = [0.05]\n', "quick = 'no' must be true"),
    ("threads-zero", 'case = "still_water"\nthreads = 0\n[grid]\n"geometry.dx" = [0.05]\n', "threads = 0 is out of range"),
    ("dim-float", 'case = "still_water"\ndim = 3.0\n[grid]\n"geometry.dx" = [0.05]\n', "dim = 3.0 must be"),
    ("until-negative", 'case = "still_water"\nuntil = -1\n[grid]\n"geometry.dx" = [0.05]\n', "until = -1 is out of range"),
    ("unknown-key", 'case = "still_water"\nspeed = 1\n', "unknown key(s) speed"),
    ("grid-not-a-table", 'case = "still_water"\ngrid = 3\n', "[grid] must be a table"),
    ("average-fraction", 'case = "still_water"\naverage_fraction = 1.5\n[grid]\n"geometry.dx" = [0.05]\n',
     "average_fraction = 1.5 is out of range"),
]


@pytest.mark.parametrize("text, words", [c[1:] for c in SWEEP_FILES], ids=[f"sweep:{c[0]}" for c in SWEEP_FILES])
def test_sweep_file(text, words, tmp_path):
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    with pytest.raises(ValueError) as exc:
        sweep.load_sweep_file(path)
    assert words in str(exc.value) and str(path) in str(exc.value), str(exc.value)


@pytest.mark.parametrize("argv, words", [
    (["still_water", "--set", "geometry.dx=0.05", "--threads", "0"], "--threads 0 is out of range"),
    (["still_water", "--set", "geometry.dx=0.05", "--threads", "100000"],
     "--threads 100000 is out of range: must be an integer in [1, "),
    (["still_water", "--set", "geometry.dx=0.3,,0.5"], "empty value"),
    (["still_water"], "nothing to sweep"),
], ids=["sweep:cli-threads-zero", "sweep:cli-threads-far-above-the-cores", "sweep:cli-empty-value",
        "sweep:cli-no-grid"])
def test_sweep_cli(argv, words, tmp_path, capsys):
    try:
        code = sweep.main([*argv, "--out", str(tmp_path / "sw")])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and words in err and "Traceback" not in err


def _no_study(*args, **kwargs):
    raise AssertionError("the sweep started its runs")


def test_sweep_refresh_metrics_into_a_wrong_folder_runs_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sweep.studies, "run_study", _no_study)
    wrong = tmp_path / "WRONG_FOLDER"
    code = sweep.main(["still_water", "--quick", "--set", "geometry.dx=0.05,0.06", "--refresh-metrics",
                       "--out", str(wrong), "--no-progress", "--no-figures"])
    err = capsys.readouterr().err
    assert code == 2 and "--refresh-metrics" in err and str(wrong) in err and "Traceback" not in err, err
    assert not wrong.exists()


def test_sweep_refresh_metrics_of_another_grid_runs_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sweep.studies, "run_study", _no_study)
    # a folder of another sweep (none of this grid's runs recorded there) is refused too
    other = tmp_path / "sw"
    (other / "runs" / "0123456789abcdef").mkdir(parents=True)
    code = sweep.main(["still_water", "--quick", "--set", "geometry.dx=0.05,0.06", "--refresh-metrics",
                       "--out", str(other), "--no-progress", "--no-figures"])
    err = capsys.readouterr().err
    assert code == 2 and "none of the 2 runs of this grid is recorded" in err, err
    assert sorted(p.name for p in (other / "runs").iterdir()) == ["0123456789abcdef"]
    assert not any(other.glob("results.*"))


def test_disk_full_under_a_sweep_is_one_line(tmp_path, capsys, monkeypatch):
    import errno

    def full(path, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(sweep.io, "atomic_bytes", full)   # the table writer's first write
    monkeypatch.setattr(sweep.studies, "run_study", _no_study)
    code = sweep.main(["still_water", "--quick", "--set", "geometry.dx=0.05", "--out", str(tmp_path / "sw"),
                       "--no-progress", "--no-figures"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "sweep stopped: cannot write its outputs (No space left on device: " in err and "results.parquet" in err


# -- disk full (a file-size limit, and a small tmpfs where one can be mounted) ---------------------
_FSIZE_CHILD = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)      # a write beyond the limit fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
from sphysics_rough.case import main
sys.exit(main(["condition8", "--quick", "--until", "0.3", "--output-every", "0.05", "--out", {out!r},
               "--no-progress", "--threads", "1"]))
"""


def test_disk_full_ends_the_run_cleanly(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-c", _FSIZE_CHILD.format(limit=150_000, out=str(out))],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, (proc.returncode, proc.stderr[-2000:])   # not a segfault (-11)
    assert "cannot write its outputs" in proc.stderr and "Traceback" not in proc.stderr
    for snap in io.list_snapshots(out).path:   # every file left is complete
        io.read_snapshot(snap)
    assert not list(out.rglob("*.tmp"))


def test_disk_full_on_a_small_tmpfs(tmp_path):
    mnt = tmp_path / "small"
    mnt.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=400k", "tmpfs", str(mnt)], capture_output=True)
    if mounted.returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs privileges)")
    try:
        proc = subprocess.run([sys.executable, "-m", "sphysics_rough.case", "condition8", "--quick", "--until", "0.3",
                               "--output-every", "0.05", "--out", str(mnt / "run"), "--no-progress"],
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 1 and "cannot write its outputs" in proc.stderr, proc.stderr[-1500:]
        assert "No space left on device" in proc.stderr
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


def _every_file_opens(run):
    """Every HDF5 file of a run folder opens with plain h5py (no SWMR flag left set) and probes.h5
    with xarray too; no temporary file is left."""
    import xarray
    assert not list(run.rglob("*.tmp"))
    for path in run.rglob("*.h5"):
        with h5py.File(path, "r") as fh:
            assert len(fh.keys()) > 0, path
    if (run / "probes.h5").is_file():
        for group in ("velocity", "wave"):
            xarray.open_dataset(run / "probes.h5", engine="h5netcdf", group=group).close()


def _small_tmpfs(mnt, size):
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (needs privileges)")


@pytest.mark.slow
@pytest.mark.parametrize("limit", ["fsize-250000", "tmpfs-300k", "tmpfs-600k", "tmpfs-900k"])
def test_disk_full_with_probes_ends_cleanly_and_leaves_readable_files(limit, tmp_path):
    # the sizes at which the checkpoint, a probe append or a snapshot is the write that fails:
    # once a segfault (HDF5 closing a file whose write failed) and probes.h5 left open-for-write
    kind, size = limit.split("-")
    if kind == "fsize":
        out = tmp_path / "run"
        argv = [sys.executable, "-c", _FSIZE_CHILD.format(limit=int(size), out=str(out))]
    else:
        _small_tmpfs(tmp_path / "small", size)
        out = tmp_path / "small" / "run"
        argv = [sys.executable, "-m", "sphysics_rough.case", "condition8", "--quick", "--until", "0.3",
                "--output-every", "0.05", "--out", str(out), "--no-progress", "--threads", "1"]
    try:
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 1, (proc.returncode, proc.stderr[-2000:])   # not a segfault (-11 / 139)
        assert "cannot write its outputs" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr[-2000:]
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr[-2000:]
        _every_file_opens(out)
    finally:
        if kind == "tmpfs":
            subprocess.run(["umount", str(tmp_path / "small")], capture_output=True)


_PROBE_WRITE_FAILS_CHILD = """
import os, resource, sys
from sphysics_rough.core import probes
from sphysics_rough.case import main
real = probes._append_rows
def fills(fh, rows, n0, held):   # the disk fills between the room check and HDF5's write
    size = os.path.getsize(fh.filename)
    resource.setrlimit(resource.RLIMIT_FSIZE, (size + 1000, size + 1000))
    return real(fh, rows, n0, held)
probes._append_rows = fills
sys.exit(main(["condition8", "--quick", "--until", "0.05", "--output-every", "0.025", "--out", {out!r},
               "--no-progress", "--threads", "1"]))
"""


def test_disk_full_inside_a_probe_append_is_one_line_and_leaves_readable_files(tmp_path):
    # found by the randomised campaign: HDF5's failed write inside the twin of probes.h5 printed
    # screens of h5py __dealloc__ tracebacks (the datasets it had open were closed on the way out)
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-c", _PROBE_WRITE_FAILS_CHILD.format(out=str(out))],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, (proc.returncode, proc.stderr[-2000:])
    assert len(proc.stderr.strip().splitlines()) == 1 and "cannot write its outputs" in proc.stderr, proc.stderr[-2000:]
    _every_file_opens(out)


_EXPORT_FSIZE_CHILD = """
import resource, sys
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
from sphysics_rough.core.export import main
sys.exit(main([{run!r}]))
"""


def test_disk_full_during_the_paraview_export_is_one_line_naming_the_file(short_run, tmp_path):
    # the 2D plane files of the XDMF were written inside HDF5: a full disk there crashed the
    # process at exit (exit -11) after an error that named no file
    run = _copy(short_run, tmp_path)
    shutil.rmtree(run / "xdmf", ignore_errors=True)
    proc = subprocess.run([sys.executable, "-c", _EXPORT_FSIZE_CHILD.format(limit=6000, run=str(run))],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])   # not a segfault (-11)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "File too large" in lines[0] and "xdmf" in lines[0], proc.stderr[-2000:]
    assert not list(run.rglob("*.tmp"))


# -- hangs ---------------------------------------------------------------------------------------
def test_hang_output_interval_far_below_dt():
    cfg = load_case("still_water", quick=True)
    sim = sr.Simulation(cfg, threads=1)
    diag = sim.run(until=20 * cfg.time.dt, output_every=1e-12, progress=False)
    assert sim.step >= 5
    assert not diag.time.duplicated().any()
    assert len(diag) == sim.step + 1   # the start and every step


def test_resume_extends_a_finished_run(short_run, tmp_path, capsys):
    run = _copy(short_run, tmp_path)
    got, text = _cli(["--resume", str(run), "--until", "0.03", "--no-progress"], capsys)
    assert got == 0, text
    assert io.list_snapshots(run).time.max() >= 0.03 - 1e-9


def test_cli_internal_error_is_one_line_unless_debug(tmp_path, capsys, monkeypatch):
    from sphysics_rough import case as case_module

    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(case_module, "make_figures", broken)
    argv = ["still_water", "--quick", "--until", "0.005", "--no-progress", "--threads", "1"]
    got, text = _cli([*argv, "--out", str(tmp_path / "a")], capsys)
    assert got == 1 and "internal error: RuntimeError: boom" in text and "--debug" in text
    with pytest.raises(RuntimeError, match="boom"):
        case_main([*argv, "--out", str(tmp_path / "b"), "--debug"])


def test_ctrl_c_outside_the_run_is_one_line_and_exit_130(monkeypatch, capsys):
    """Ctrl-C while the command line builds the case or exports after the run (outside
    Simulation.run and its checkpointing signal handling): one line, exit 130, no traceback."""
    from sphysics_rough import case

    def interrupted(*args):   # (argv, parser)
        raise KeyboardInterrupt
    monkeypatch.setattr(case, "_main", interrupted)
    assert case.main(["condition8"]) == 130
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and "interrupted outside the run" in err


@pytest.mark.parametrize("entry", ["sphysics_rough.case", "sphysics_rough.command"])
def test_ctrl_c_while_the_program_shuts_down_is_silent(entry):
    """Ctrl-C after the command's work is done (the interpreter shutting down: a finished run's
    last moment) prints nothing and keeps the exit code: as the program, the entries ignore it
    from their end on. (A library call of main() leaves the caller's Ctrl-C alone.)"""
    import subprocess
    code = ("import os, signal, sys, time, importlib\n"
            f"m = importlib.import_module({entry!r})\n"
            "sys.argv = ['x', '--version'] if m.__name__.endswith('command') else ['x', '--list']\n"
            "status = m.main()\n"
            "os.kill(os.getpid(), signal.SIGINT); time.sleep(0.2)\n"
            "lib = m.main(['--version'] if m.__name__.endswith('command') else ['--list'])\n"
            "sys.exit(status)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "Traceback" not in done.stderr and "KeyboardInterrupt" not in done.stderr, \
        done.stderr


def test_a_full_disk_in_the_export_after_the_run_is_one_line(monkeypatch, tmp_path, capsys):
    """The ParaView export that follows a finished run fails (ENOSPC): exit 1, one line naming the
    folder, the run's files complete."""
    import errno
    from sphysics_rough import case
    from sphysics_rough.core import export

    def full(run_dir, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(run_dir / "particles.xdmf"))
    monkeypatch.setattr(export, "write_xdmf", full)
    out = tmp_path / "run"
    code = case.main(["still_water", "--quick", "--until", "0.002", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1
    assert err.strip().count("\n") == 0 and "cannot write its outputs" in err and "No space left" in err
    assert (out / "checkpoint.h5").is_file() and (out / "diagnostics.h5").is_file()
