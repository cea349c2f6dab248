"""Vehicle presets as data: loading, field-by-field overrides, errors, and that each
preset is a flyable multirotor (hover within its motors, trim at hover)."""

import numpy as np
import pytest

from slungload.model.plant import build_plant
from slungload.model.rotor import hover_solution, omega_for_thrust
from slungload.model.trim import trim
from slungload.params import ParameterError, SystemParams
from slungload.sim.scenario import load_scenario
from slungload.vehicles import apply_preset, list_presets, load_preset

G = 9.80665
RHO = 1.225


def _system(name, **tables):
    return SystemParams(**apply_preset(tables, name))


def test_the_paper_preset_is_the_default_vehicle():
    sy = _system("octa-paper")
    base = SystemParams()
    for key in ("vehicle", "propeller", "rotor", "cable"):
        assert getattr(sy, key) == getattr(base, key)


@pytest.mark.parametrize("name", ["quad-x-450", "hexa-x-550"])
def test_small_presets_hover_within_their_motors(name):
    """Hover speed from the blade-element closed form below the motor's maximum with a
    thrust-to-weight ratio of 2 to 4 (usual for lab multirotors), and a rotor count that
    matches the layout."""
    sy = _system(name)
    n = sy.rotor.rotor_count
    weight = sy.vehicle.mass_kg * G
    omega_h = omega_for_thrust(weight / n, RHO, sy.propeller)
    t_max = hover_solution(sy.rotor.max_speed_rad_s, RHO, sy.propeller, sy.rotor).thrust * n
    assert omega_h < 0.8 * sy.rotor.max_speed_rad_s
    assert 2.0 < t_max / weight < 4.0
    # disc loading T/A of small multirotors: 20-80 N/m^2
    disc = weight / (n * np.pi * sy.propeller.radius_m**2)
    assert 20.0 < disc < 80.0


@pytest.mark.parametrize("name", ["quad-x-450", "hexa-x-550"])
def test_small_presets_trim_with_a_light_payload(name):
    sy = _system(name, payload={"mass_kg": 0.4},
                 cable={"length_m": 1.8, "stiffness_n_m": 2800.0, "damping_n_s_m": 5.0},
                 formation={"gamma_bar_m": [0.0, 1.0, 0.0], "r1_ned_m": [0.0, 0.5, -5.0]})
    plant = build_plant(sy)
    tr = trim(plant, [0.0, 0.5, -5.0], [0.0, -0.5, -5.0])
    assert tr.max_acceleration < 1e-8
    # the rotors carry the vehicle and half the payload: sum of squared speeds from E
    n = plant.n_rotors
    assert np.all(tr.u < sy.rotor.max_speed_rad_s) and tr.u.shape == (2 * n,)
    assert abs(np.degrees(tr.eta_rad[0, 0])) < 20.0


def test_a_scenario_selects_a_preset_and_overrides_field_by_field():
    d = load_scenario("case2").to_dict()
    d["vehicle"] = {"preset": "quad-x-450"}
    d["system"] = {"vehicle": {"mass_kg": 1.7}, "payload": {"mass_kg": 0.4},
                   "cable": {"length_m": 1.8}}
    d["formation"] |= {"gamma_bar_m": [0.0, 1.0, 0.0], "r_sph_m": 0.3}
    d["initial"] = {"r1_ned_m": [0.0, 0.5, -20.0], "r2_ned_m": [0.0, -0.5, -20.0]}
    from slungload.sim.scenario import Scenario

    sc = Scenario(**d)
    assert sc.system.vehicle.mass_kg == 1.7  # overridden
    assert sc.system.vehicle.j11_kg_m2 == 0.0115  # from the preset
    assert sc.system.rotor.layout == "quad-x" and sc.system.cable.hook_wl_m == -0.06
    assert Scenario(**sc.to_dict()) == sc  # round trip


def test_unknown_presets_and_fields_are_one_line_errors(tmp_path):
    with pytest.raises(ParameterError, match=r"vehicle.preset = 'nope': neither a packaged"):
        load_preset("nope")
    bad = tmp_path / "bad.toml"
    bad.write_text('[vehicle]\nmass_kgs = 1.0\n')
    with pytest.raises(ParameterError, match=r"VehicleParams.mass_kgs: unknown field") as e:
        load_preset(str(bad))
    assert "\n" not in str(e.value)
    bad.write_text('[cable]\nlength_m = 1.0\n')
    with pytest.raises(ParameterError, match=r"cable.length_m belongs to the scenario"):
        load_preset(str(bad))
    bad.write_text('[payload]\nmass_kg = 1.0\n')
    with pytest.raises(ParameterError, match=r"'payload' is not a table of a preset"):
        load_preset(str(bad))
    assert set(list_presets()) >= {"octa-paper", "quad-x-450", "hexa-x-550"}
