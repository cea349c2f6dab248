"""Scenario schema: the paper's cases as data, validation, TOML round trips."""

import tomllib

import numpy as np
import pytest

from slungload.params import ParameterError, SystemParams
from slungload.sim.scenario import (
    InitialState,
    Reference,
    ReferenceSegment,
    Scenario,
    list_cases,
    load_scenario,
)

SENSORS_SEC_4_3 = dict(
    sigma_attitude_deg=0.018, sigma_rate_deg_s=0.095, sigma_acc_m_s2=0.015,
    bias_acc1_m_s2=(0.015, -0.01, 0.002), bias_acc2_m_s2=(-0.004, 0.007, -0.02),
    sigma_pos_xy_m=0.074, sigma_vel_xy_m_s=0.009, sigma_pos_z_m=0.034, sigma_vel_z_m_s=0.005,
    rate_hz=100.0, delay_s=0.04,
)  # fmt: skip


def test_packaged_cases_are_listed():
    assert list_cases() == ["case1", "case2", "case3", "lab-quad"]


@pytest.mark.parametrize("name", ["case1", "case2", "case3"])
def test_common_numbers_of_every_case(name):
    s = load_scenario(name)
    assert s.name == name
    assert s.system == SystemParams(
        environment=s.system.environment, formation=s.system.formation
    )  # Table 1 otherwise
    assert s.system.payload.mass_kg == 100.0
    assert s.system.sampling.dt_s == 0.01 and s.system.sampling.delay_s == 0.04
    assert s.system.formation.gamma_bar_m == s.formation.gamma_bar_m
    assert s.sensors.enabled
    for field, value in SENSORS_SEC_4_3.items():
        assert getattr(s.sensors, field) == value, field
    assert s.sensors.delay_samples == 4
    assert s.formation.k_a_m2_s2 == 0.05
    assert (s.payload_control.k_p_m_rad_s2, s.payload_control.k_d_m_rad_s) == (9.0, 2.0)
    e = s.estimation
    assert (e.beta, e.r_star_rad2, e.e_minus0, e.x0) == (0.998, 1.95e-5, (8e-8, 9e-8), (0, 0))
    assert (e.mass_lowpass_tau_s, e.mass_average_last_s) == (0.5, 10.0)
    assert s.reference.yaw_setpoint_deg == (0.0, 0.0)
    assert s.initial.v1_ned_m_s == s.initial.v2_ned_m_s == (0.0, 0.0, 0.0)
    assert s.initial.zeta_dot_deg_s == 0.0
    assert (s.stop.zeta_threshold_deg, s.stop.hold_s) == (0.5, 5.0)
    assert s.seed == 0


def test_case1_numbers():
    s = load_scenario("case1")
    assert s.duration_s == 60.0
    assert s.system.environment.wind_ned_m_s == (-2.0, 1.5, 0.0)
    assert s.initial.r1_ned_m == (2.0, 5.2, -18.0) and s.initial.r2_ned_m == (-4.0, -5.2, -18.0)
    assert s.initial.eta1_deg == (8.89, -5.19, 0.0)
    assert np.array_equal(s.initial.eta2_deg, -np.array(s.initial.eta1_deg))
    assert s.initial.zeta_deg == 3.6
    assert np.array_equal(
        s.reference.position(np.array([0.0, 30.0, 60.0])), np.tile([0.0, 0.0, -20.0], (3, 1))
    )
    assert s.formation.gamma_bar_m == (0.0, 10.0, 0.0) and s.formation.r_sph_m == 2.0
    assert not s.payload_control.enabled
    assert s.estimation.payload_mass_kg is None  # estimated (Theorem 1)
    assert s.disturbances == ()
    assert (s.stop.kind, s.stop.threshold) == ("formation", 0.2)


def test_case2_numbers():
    s = load_scenario("case2")
    assert s.duration_s >= 71.2 + 5
    assert s.system.environment.wind_ned_m_s == (0.0, 0.0, 0.0)
    assert s.initial.r1_ned_m == (0.0, 5.0, -20.0) and s.initial.r2_ned_m == (0.0, -5.0, -20.0)
    assert s.initial.eta1_deg == (8.38, 0.0, 0.0) and s.initial.eta2_deg == (-8.38, 0.0, 0.0)
    assert s.initial.zeta_deg is None  # payload at rest (trimmed)
    assert np.array_equal(s.reference.position(12.3), [20.0, 0.0, -20.0])
    assert np.array_equal(s.reference.velocity(12.3), [0.0, 0.0, 0.0])
    assert s.formation.gamma_bar_m == (0.0, 10.0, 0.0) and s.formation.r_sph_m == 2.0
    assert s.payload_control.enabled
    assert s.estimation.payload_mass_kg == 99.76
    assert s.disturbances == ()
    assert (s.stop.kind, s.stop.threshold) == ("formation", 0.2)
    assert np.array_equal(s.setpoint_ned_m(1, 0.0), [20.0, 5.0, -20.0])
    assert np.array_equal(s.setpoint_ned_m(2, 0.0), [20.0, -5.0, -20.0])


def test_case3_numbers():
    s = load_scenario("case3")
    assert s.duration_s >= 60.4 + 5
    assert s.system.environment.wind_ned_m_s == (-0.5, 2.0, -1.0)
    assert s.initial.r1_ned_m == (2.0, 0.0, -20.0) and s.initial.r2_ned_m == (-2.0, 0.0, -20.0)
    assert s.initial.eta1_deg is None and s.initial.eta2_deg is None  # trimmed hover
    assert s.initial.zeta_deg is None
    assert s.formation.gamma_bar_m == (4.0, 0.0, 0.0) and s.formation.r_sph_m == 1.0
    assert s.system.formation.gamma_bar_m == (4.0, 0.0, 0.0)
    assert s.payload_control.enabled and s.estimation.payload_mass_kg == 99.76
    (d,) = s.disturbances
    assert (d.agent, d.t_start_s, d.t_end_s, d.a_ned_m_s2) == (1, 30.0, 31.0, (-3.0, 0.0, 0.0))
    assert (s.stop.kind, s.stop.threshold) == ("speed", 0.02)
    assert s.reference.switch_times_s == (20.0,)


def test_case3_reference_at_sample_times():
    ref = load_scenario("case3").reference
    t = np.array([0.0, 10.0, 19.99, 20.0, 25.0, 100.0])
    want = np.array([[0, 2, -20], [10, 2, -20], [19.99, 2, -20],
                     [20, 0, -20], [30, 0, -20], [180, 0, -20]], dtype=float)  # fmt: skip
    assert np.allclose(ref.position(t), want, rtol=0, atol=1e-12)
    assert np.allclose(ref.velocity(t), [[1, 0, 0]] * 3 + [[2, 0, 0]] * 3, rtol=0, atol=0)
    assert ref.position(19.99).shape == (3,) and ref.velocity(20.0).tolist() == [2, 0, 0]
    assert ref.position(np.zeros((2, 4))).shape == (2, 4, 3)


def test_case3_disturbance_window_is_closed():
    s = load_scenario("case3")
    t = np.array([29.99, 30.0, 30.5, 31.0, 31.01])
    a1 = s.disturbance_ned_m_s2(1, t)
    assert a1[:, 0].tolist() == [0.0, -3.0, -3.0, -3.0, 0.0]
    assert not s.disturbance_ned_m_s2(2, t).any()


@pytest.mark.parametrize("name", ["case1", "case2", "case3"])
def test_toml_round_trip_and_stable_hash(name, tmp_path):
    s = load_scenario(name)
    path = tmp_path / f"{name}.toml"
    s.to_toml(path)
    again = load_scenario(path)
    assert again == s
    assert again.scenario_hash() == s.scenario_hash() == load_scenario(name).scenario_hash()
    assert again.to_toml() == path.read_text()
    data = tomllib.loads(path.read_text())
    assert "formation" not in data["system"] and "sampling" not in data["system"]  # derived


def test_hashes_differ_between_cases_and_with_a_change():
    hashes = {load_scenario(n).scenario_hash() for n in list_cases()}
    assert len(hashes) == len(list_cases())
    s = load_scenario("case2")
    assert s.updated({"payload_control.enabled": False}).scenario_hash() != s.scenario_hash()
    assert len(s.scenario_hash()) == 64


def test_user_copy_with_a_changed_field_loads_from_a_path(tmp_path):
    text = load_scenario("case3").to_toml().replace('name = "case3"', 'name = "mine"')
    text = text.replace("r_sph_m = 1.0", "r_sph_m = 1.5")
    path = tmp_path / "mine.toml"
    path.write_text(text)
    s = load_scenario(path)
    assert s.name == "mine" and s.formation.r_sph_m == 1.5
    assert load_scenario(str(path)) == s


def test_packaged_file_edited_by_a_user_loads(tmp_path):
    from importlib import resources

    text = resources.files("slungload").joinpath("data", "case1.toml").read_text()
    path = tmp_path / "c.toml"
    path.write_text(text.replace("duration_s = 60.0", "duration_s = 80.0"))
    assert load_scenario(path).duration_s == 80.0


def test_unknown_key_is_an_error_naming_it(tmp_path):
    text = load_scenario("case1").to_toml().replace("[formation]\n", "[formation]\nr_sphere = 2\n")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ParameterError, match=r"Scenario\.formation\.r_sphere: unknown field"):
        load_scenario(path)
    with pytest.raises(ParameterError, match=r"Scenario\.colour: unknown field"):
        load_scenario("case1").updated({"colour": "red"})


@pytest.mark.parametrize(
    "changes, pattern",
    [
        ({"duration_s": -5.0}, r"Scenario\.duration_s = -5\.0: .*greater than 0"),
        ({"duration_s": 0.0}, r"Scenario\.duration_s = 0\.0: .*greater than 0"),
        (
            {"formation.r_sph_m": 6.0},
            r"Scenario\.formation\.r_sph_m = 6\.0: must be below \|gamma_bar\|/2 = 2 m",
        ),
        ({"formation.r_sph_m": 2.0}, r"Scenario\.formation\.r_sph_m = 2\.0: must be below"),
        (
            {"formation.gamma_bar_m": [0.0, 10.0, 1.0]},
            r"Scenario\.formation\.gamma_bar_m = \[0\.0, 10\.0, 1\.0\]: .*horizontal",
        ),
        (
            {"formation.gamma_bar_m": [0.0, 30.0, 0.0]},
            r"Scenario\.formation\.gamma_bar_m = \[0\.0, 30\.0, 0\.0\]: .*below 2 L = 30 m",
        ),
        (
            {"system.cable.length_m": 1.9},
            r"Scenario\.formation\.gamma_bar_m = .*below 2 L = 3\.8 m",
        ),
        (
            {"disturbances.0.t_end_s": 130.0},
            r"Scenario\.disturbances\.0\.t_end_s = 130\.0: must be within the run",
        ),
        (
            {"disturbances.0.t_end_s": 29.0},
            r"Scenario\.disturbances\.0\.t_end_s = 29\.0: must be after t_start_s = 30\.0",
        ),
        ({"disturbances.0.t_start_s": -1.0}, r"Scenario\.disturbances\.0\.t_start_s = -1\.0"),
        ({"disturbances.0.agent": 3}, r"Scenario\.disturbances\.0\.agent = 3: .*1 or 2"),
        (
            {"reference.segments.1.t_start_s": 0.0},
            r"Scenario\.reference\.segments\.1\.t_start_s = 0\.0: must be after segments\.0",
        ),
        (
            {"reference.segments.0.t_start_s": 1.0},
            r"Scenario\.reference\.segments\.0\.t_start_s = 1\.0: .*start at 0 s",
        ),
        ({"reference.segments": []}, r"Scenario\.reference\.segments = \[\]"),
        (
            {"sensors.sigma_acc_m_s2": -0.1},
            r"Scenario\.sensors\.sigma_acc_m_s2 = -0\.1: .*greater than or equal to 0",
        ),
        ({"sensors.delay_s": 0.045}, r"Scenario\.sensors\.delay_s = 0\.045: .*whole number"),
        ({"initial.zeta_deg": 90.0}, r"Scenario\.initial\.zeta_deg = 90\.0: .*less than 90"),
        ({"initial.zeta_deg": -95.0}, r"Scenario\.initial\.zeta_deg = -95\.0"),
        (
            {"initial.eta1_deg": [8.0, 0.0, 0.0]},
            r"Scenario\.initial\.eta2_deg = None: give both attitudes or neither",
        ),
        (
            {"initial.r2_ned_m": [1.5, 0.0, -20.0]},
            r"Scenario\.initial\.r2_ned_m = \[1\.5, 0\.0, -20\.0\]: .*exceed formation\.r_sph_m",
        ),
        (
            {"initial.r2_ned_m": [2.0, 0.0, -10.0]},
            r"Scenario\.initial\.r2_ned_m = .*apart horizontally",
        ),
        (
            {"payload_control.enabled": True, "estimation.payload_mass_kg": None},
            r"Scenario\.estimation\.payload_mass_kg = None: payload control needs",
        ),
        ({"estimation.beta": 0.0}, r"Scenario\.estimation\.beta = 0\.0"),
        ({"stop.kind": "time"}, r"Scenario\.stop\.kind = 'time'"),
        ({"stop.hold_s": 500.0}, r"Scenario\.stop\.hold_s = 500\.0: must not exceed"),
        ({"name": "my case"}, r"Scenario\.name = 'my case'"),
        ({"seed": -1}, r"Scenario\.seed = -1"),
        (
            {"system.formation": {"gamma_bar_m": [0.0, 10.0, 0.0]}},
            r"Scenario\.system\.formation\.gamma_bar_m = \[0\.0, 10\.0, 0\.0\]: must equal "
            r"\[4\.0, 0\.0, 0\.0\].*leave system\.formation out",
        ),
        (
            {"system.sampling": {"dt_s": 0.02}},
            r"Scenario\.system\.sampling\.dt_s = 0\.02: must equal 0\.01",
        ),
    ],
)
def test_bad_values_name_the_field(changes, pattern):
    with pytest.raises(ParameterError, match=pattern):
        load_scenario("case3").updated(changes)


def test_collision_sphere_of_the_wide_formation():
    s = load_scenario("case2")
    with pytest.raises(ParameterError) as err:
        s.updated({"formation.r_sph_m": 6.0})
    assert str(err.value) == ("Scenario.formation.r_sph_m = 6.0: must be below "
                              "|gamma_bar|/2 = 5 m (Eq. 44)")  # fmt: skip
    assert err.value.issues == [("formation.r_sph_m", " = 6.0: must be below |gamma_bar|/2 = 5 m "
                                 "(Eq. 44)")]  # fmt: skip
    assert s.updated({"formation.r_sph_m": 4.9}).formation.r_sph_m == 4.9


def test_unsorted_reference_from_a_file(tmp_path):
    text = load_scenario("case3").to_toml().replace("t_start_s = 20.0", "t_start_s = 0.0")
    path = tmp_path / "unsorted.toml"
    path.write_text(text)
    with pytest.raises(ParameterError, match=r"reference\.segments\.1\.t_start_s = 0\.0"):
        load_scenario(path)


def test_mass_averaging_window_must_fit_when_mass_is_estimated():
    s = load_scenario("case1")
    with pytest.raises(ParameterError, match=r"estimation\.mass_average_last_s = 10\.0"):
        s.updated({"duration_s": 8.0, "stop.hold_s": 1.0})
    assert s.updated({"estimation.payload_mass_kg": 99.76, "duration_s": 8.0,
                      "stop.hold_s": 1.0}).duration_s == 8.0  # fmt: skip


def test_given_system_sections_equal_to_the_derived_ones_are_accepted():
    s = load_scenario("case3")
    same = s.updated({"system.formation": {"gamma_bar_m": [4.0, 0.0, 0.0],
                                           "r1_ned_m": [2.0, 2.0, -20.0]},
                      "system.sampling": {"dt_s": 0.01, "delay_s": 0.04}})  # fmt: skip
    assert same == s


def test_built_in_python_with_a_system_record():
    s = Scenario(
        name="py",
        duration_s=10.0,
        system=SystemParams(),  # its default formation is replaced by the derived one
        initial=InitialState(r1_ned_m=(2.0, 0.0, -20.0), r2_ned_m=(-2.0, 0.0, -20.0)),
        reference=Reference(segments=[ReferenceSegment(r0_ned_m=(0.0, 0.0, -20.0))]),
        formation={"gamma_bar_m": (4.0, 0.0, 0.0), "r_sph_m": 1.0},
    )
    assert s.system.formation.gamma_bar_m == (4.0, 0.0, 0.0)
    assert s.system.formation.r1_ned_m == (2.0, 0.0, -20.0)
    assert Scenario(**tomllib.loads(s.to_toml())) == s


def test_unknown_case_name_or_missing_file():
    with pytest.raises(ParameterError, match=r"'case4'.*case1, case2, case3"):
        load_scenario("case4")


def test_scenario_is_immutable():
    s = load_scenario("case1")
    with pytest.raises(Exception):  # noqa: B017 - pydantic's frozen-instance error
        s.duration_s = 10.0
