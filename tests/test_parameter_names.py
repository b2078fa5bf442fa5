"""Parameter names as a user gives them (sphysics_rough.model.key_names): an alias
(``roughness.cd``) means its parameter everywhere a parameter is named (run --set, sweep and
calibrate, a sweep's fixed values, the Python API, a case file's tables, describe), and a name
that is no parameter is answered in one line with the nearest names."""
from __future__ import annotations

import pytest

import sphysics_rough as sr
from sphysics_rough import command
from sphysics_rough.model import key_names
from sphysics_rough.model.cases import load_case
from sphysics_rough.studies import sweep


def test_an_alias_means_its_parameter_in_the_api_and_in_case_tables():
    base = load_case("condition8")
    assert base.with_overrides({"roughness.cd": 0.42}).bed.drag_cd == 0.42           # CaseConfig API
    assert load_case("condition8", overrides={"bed.cd": 0.43}).bed.drag_cd == 0.43    # load_case API
    data = base.to_dict()
    data["bed"].pop("drag_cd")
    data["roughness"] = {"cd": 0.44}                                                  # a case file's table
    cfg = sr.CaseConfig.from_dict(data)
    assert cfg.bed.drag_cd == 0.44 and "roughness" not in cfg.to_toml() and "drag_cd = 0.44" in cfg.to_toml()
    assert base.with_overrides({"roughness": {"cd": 0.45}}).bed.drag_cd == 0.45      # an inline table


def test_an_alias_means_its_parameter_in_sweeps_with_the_same_hash():
    by_alias = sweep.plan("condition8", {"roughness.cd": [0.3]}, {})
    by_name = sweep.plan("condition8", {"bed.drag_cd": [0.3]}, {})
    assert by_alias[0].hash == by_name[0].hash and by_alias[0].params == {"bed.drag_cd": 0.3}
    fixed = sweep.plan("condition8", {"geometry.dx": [0.01]}, {"roughness.cd": 0.31})
    assert fixed[0].config["bed"]["drag_cd"] == 0.31
    assert sweep.resolve_name("roughness.cd") == "bed.drag_cd"


def test_an_alias_on_the_run_command_line_and_in_describe(capsys, monkeypatch):
    seen = {}

    def fake_load_case(name, **kw):   # (the run's configuration, without building the particles)
        seen["cfg"] = load_case(name, **kw)
        raise ValueError("stop here")
    from sphysics_rough import case
    monkeypatch.setattr(case, "load_case", fake_load_case)
    assert command.main(["run", "condition8", "--set", "roughness.cd=0.47"]) == 2
    assert seen["cfg"].bed.drag_cd == 0.47
    capsys.readouterr()
    assert command.main(["describe", "roughness.cd"]) == 0
    out = capsys.readouterr().out
    assert "another name of bed.drag_cd" in out and "bed drag coefficient" in out


def test_an_alias_and_its_parameter_both_given_are_refused():
    with pytest.raises(ValueError, match="bed.drag_cd is given twice"):
        load_case("condition8", overrides={"bed.drag_cd": 0.3, "roughness.cd": 0.5})
    data = load_case("condition8").to_dict()
    data["roughness"] = {"cd": 0.5}
    with pytest.raises(ValueError, match="both given"):
        sr.CaseConfig.from_dict(data)


@pytest.mark.parametrize("given, nearest", [("bed.drag_c", "bed.drag_cd"), ("geomtry.dx", "geometry.dx"),
                                            ("drag_cd", "bed.drag_cd"), ("time.dtt", "time.dt"),
                                            ("physics.sps_blnd", "physics.sps_blend")])
def test_an_unknown_parameter_is_answered_with_the_nearest_names(given, nearest):
    with pytest.raises(ValueError) as err:
        load_case("condition8", overrides={given: 1.0})
    msg = str(err.value)
    assert f"unknown parameter {given!r}: did you mean {nearest!r}" in msg and "\n" not in msg
    if "." in given and given.split(".")[0] in sweep.SECTIONS:
        with pytest.raises(ValueError, match=f"did you mean {nearest!r}"):
            sweep.resolve_name(given)


def test_the_nearest_names_are_only_the_near_ones():
    names = ["bed.drag_cd", "bed.wall_drag_cd", "bed.drag_fraction", "geometry.dx"]
    assert key_names.nearest("bed.drag_c", names) == ["bed.drag_cd"]
    assert key_names.nearest("xyzzy", names) == []
    assert key_names.did_you_mean("xyzzy", names) == ""


def test_the_command_line_names_the_nearest_parameter_and_option(capsys):
    assert command.main(["run", "condition8", "--set", "bed.drag_c=1"]) == 2
    err = capsys.readouterr().err
    assert "unknown parameter 'bed.drag_c': did you mean 'bed.drag_cd'?" in err and err.count("\n") == 1
    with pytest.raises(SystemExit) as exc:
        command.main(["run", "condition8", "--untl", "3"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: sphysics-rough run ") and "did you mean --until?" in err
