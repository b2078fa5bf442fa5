"""Every invalid configuration raises ValueError naming the parameter, before computing."""
import pytest

import sphysics_rough as sr
from sphysics_rough.case import load_case


def base():
    return sr.CaseConfig.from_toml(sr.case.cases_dir() / "dambreak.toml").quick_variant()


BAD = [
    ({"physics.kernel": "gaussian"}, "physics.kernel"),
    ({"geometry.dx": -0.01}, "geometry.dx"),
    ({"geometry.dx": 0.0}, "geometry.dx"),
    ({"geometry.column_length": 5.0}, "column_length"),          # fluid outside the tank
    ({"geometry.fill_depth": 4.5}, "fill_depth"),                # fluid above the walls
    ({"geometry.dx": 0.3}, "geometry.dx"),                       # too few particles across
    ({"time.cfl": 1.5}, "time.cfl"),
    ({"time.cfl": 0.0}, "time.cfl"),
    ({"physics.h_coefficient": 0.2}, "physics.h_coefficient"),   # too few neighbours per cell
    ({"physics.viscosity": "smagorinsky"}, "physics.viscosity"),
    ({"time.integrator": "euler"}, "time.integrator"),
    ({"time.dt": 0.01}, "time.dt"),                              # acoustic limit
    ({"physics.alpha": -1.0}, "physics.alpha"),
    ({"geometry.lattice": "hex"}, "geometry.lattice"),
    ({"geometry.boundary_layers": 0}, "geometry.boundary_layers"),
    ({"time.output_every": 5.0}, "time.output_every"),
    ({"physics.gravity": [0.0, -9.81, 0.0]}, "physics.gravity"),
    ({"time.rho_max_ratio": 0.9}, "time.rho_max_ratio"),
    ({"physics.sound_speed_coefficient": 1.0}, "sound_speed_coefficient"),
    ({"physics.nu0": float("nan")}, "physics.nu0"),
]


@pytest.mark.parametrize("overrides,name", BAD, ids=[b[1] + "-" + str(i) for i, b in enumerate(BAD)])
def test_invalid_option_raises_value_error_naming_it(overrides, name):
    with pytest.raises(ValueError) as err:
        base().with_overrides(overrides)
    msg = str(err.value)
    assert name in msg
    assert "must" in msg   # states the allowed range or rule


def test_unknown_parameter_is_rejected_with_valid_names():
    with pytest.raises(ValueError, match="unknown parameter.*valid names"):
        sr.CaseConfig.from_dict({"dim": 2, "geometry": {"dxx": 0.1}})
    with pytest.raises(ValueError, match="unknown parameter"):
        base().with_overrides({"time.not_there": 1})


def test_dimension_must_be_2_or_3():
    with pytest.raises(ValueError, match="dim"):
        sr.CaseConfig.from_dict({"dim": 4})


def test_unknown_case_name_lists_the_cases():
    with pytest.raises(ValueError, match="available cases are .*dambreak"):
        load_case("no_such_case")


def test_periodic_reach_too_short():
    cfg = load_case("poiseuille")
    with pytest.raises(ValueError, match="geometry.length"):
        cfg.with_overrides({"geometry.length": 0.02})
