import math

import pytest
from pydantic import ValidationError

from slungload.params import (
    CableParams,
    Formation,
    ParameterError,
    PayloadParams,
    PointMassParams,
    SamplingParams,
    SystemParams,
    VehicleParams,
    load_params,
)


def test_defaults_are_table_1():
    sp = SystemParams()
    assert sp.vehicle.mass_kg == 70.0 and sp.vehicle.cg_wl_m == -0.15
    assert (sp.vehicle.j11_kg_m2, sp.vehicle.j22_kg_m2, sp.vehicle.j33_kg_m2) == (
        10.61, 10.31, 19.74)
    assert sp.vehicle.cp_wl_m == -0.125 and sp.vehicle.drag_area_z_m2 == 1.03
    assert sp.propeller.radius_m == 0.5 and sp.propeller.twist_rad == -0.6981
    assert sp.payload.mass_kg == 100.0 and sp.payload.reference_area_m2 == 0.785
    assert math.isclose(sp.payload.reference_area_m2, math.pi * 0.5**2, rel_tol=1e-3)
    assert sp.cable.stiffness_n_m == 90950.0 and sp.cable.damping_n_s_m == 215.0
    assert sp.cable.hook_wl_m == -0.2 and sp.vehicle.computer_wl_m == -0.1
    assert sp.sampling.dt_s == 0.01 and sp.sampling.delay_s == 0.04
    assert sp.formation.gamma_bar_m == (0.0, 10.0, 0.0)


def test_inertia_tensor_is_symmetric_with_aerospace_products():
    j = VehicleParams().inertia_body_kg_m2()
    assert (j == j.T).all()
    assert j[0, 1] == -0.037 and j[0, 2] == 0.043 and j[1, 2] == 0.003


@pytest.mark.parametrize(
    "make, field, value",
    [
        (lambda: PointMassParams(vehicle_mass_kg=0.0), "vehicle_mass_kg", "0.0"),
        (lambda: PointMassParams(payload_mass_kg=-3.0), "payload_mass_kg", "-3.0"),
        (lambda: CableParams(length_m=-1.0), "length_m", "-1.0"),
        (lambda: PointMassParams(cable_length_m=0.0), "cable_length_m", "0.0"),
        (lambda: PayloadParams(mass_kg=float("nan")), "mass_kg", "nan"),
        (lambda: SamplingParams(dt_s=0.0), "dt_s", "0.0"),
        (lambda: SamplingParams(dt_s=-0.01), "dt_s", "-0.01"),
    ],
)
def test_bad_values_name_field_value_and_range(make, field, value):
    with pytest.raises(ParameterError) as err:
        make()
    msg = str(err.value)
    assert field in msg and value in msg
    assert "greater than 0" in msg or "finite" in msg


def test_a_field_bounded_at_both_ends_names_its_whole_range():
    """Pydantic's message names the end a value fails; a field bounded at both ends also
    gets its whole allowed range, with open and closed ends as declared, and nested
    records keep their paths."""
    from slungload.optimal.nmpc_spec import NMPCSpec
    from slungload.sim.scenario import load_scenario

    with pytest.raises(ParameterError, match=r"horizon_s = 0\.5: .*equal to 1 \(allowed "
                       r"\[1, 30\]\)"):  # fmt: skip
        NMPCSpec(horizon_s=0.5)
    with pytest.raises(ParameterError, match=r"swing_fraction = 0: .*\(allowed \(0, 1\]\)"):
        NMPCSpec(swing_fraction=0)
    with pytest.raises(ParameterError, match=r"^Scenario\.nmpc\.horizon_s = 40: .*\(allowed "
                       r"\[1, 30\]\)$"):  # fmt: skip
        load_scenario("case2").updated({"nmpc.horizon_s": 40})
    with pytest.raises(ParameterError) as one_sided:  # one end: pydantic's message says it
        NMPCSpec(position_scale_m=-1.0)
    assert "allowed" not in str(one_sided.value) and "greater than 0" in str(one_sided.value)


def test_formation_must_be_horizontal_and_apart():
    with pytest.raises(ParameterError, match=r"horizontal.*gamma_z must be 0, got 0.5"):
        Formation(gamma_bar_m=(0.0, 10.0, 0.5))
    with pytest.raises(ParameterError, match=r"\|gamma_bar\| >= 0.01 m"):
        Formation(gamma_bar_m=(0.0, 0.0, 0.0))


def test_formation_must_fit_the_cables():
    with pytest.raises(ParameterError, match=r"gamma_bar_m.*30 m must be below 2 L = 30 m"):
        SystemParams(formation=Formation(gamma_bar_m=(0.0, 30.0, 0.0)))
    SystemParams(formation=Formation(gamma_bar_m=(0.0, 29.9, 0.0)))


def test_unknown_fields_are_errors():
    with pytest.raises(ParameterError, match="masss_kg: unknown field"):
        PayloadParams(masss_kg=3.0)


def test_toml_round_trip(tmp_path):
    sp = SystemParams(payload=PayloadParams(mass_kg=120.0),
                      formation=Formation(gamma_bar_m=(4.0, 0.0, 0.0), r1_ned_m=(2, 0, -20)))
    path = tmp_path / "p.toml"
    sp.to_toml(path)
    back = load_params(path)
    assert back == sp
    assert back.pointmass().payload_mass_kg == 120.0


def test_toml_bad_value_and_partial_file(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("[cable]\nlength_m = -2.0\n")
    with pytest.raises(ParameterError, match=r"^SystemParams.cable.length_m = -2.0: .*greater"):
        load_params(path)
    path.write_text("[payload]\nmass_kg = 50.0\n")
    assert load_params(path).payload.mass_kg == 50.0
    assert load_params(path).cable.length_m == 15.0
    path.write_text("[payload\n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_params(path)


def test_records_are_frozen():
    p = PointMassParams()
    with pytest.raises(ValidationError, match="frozen"):
        p.payload_mass_kg = 3.0
    assert p.vector().tolist() == [70.0, 100.0, 15.0, 9.80665, 0.0]
