"""ISA air, WGS84 normal gravity and Dryden turbulence (slungload.model.environment)."""

import math

import casadi as ca
import numpy as np
import pytest

from slungload.model.environment import (
    WGS84_F,
    DrydenTurbulence,
    altitude_above_ellipsoid_m,
    geopotential_altitude_m,
    isa,
    isa_density_kg_m3,
    wgs84_gravity_m_s2,
)
from slungload.params import EnvironmentParams

# US Standard Atmosphere 1976 at geopotential altitude H: (H m, T K, p Pa, rho kg/m^3).
ISA_TABLE = [
    (0.0, 288.15, 101325.0, 1.225),
    (1000.0, 281.65, 89874.6, 1.11164),
    (5000.0, 255.65, 54019.9, 0.736116),
    (11000.0, 216.65, 22632.1, 0.363918),
]


@pytest.mark.parametrize(("h", "t", "p", "rho"), ISA_TABLE)
def test_isa_matches_standard_table(h, t, p, rho):
    air = isa(h)
    assert air.temperature_k == pytest.approx(t, rel=1e-9)
    assert air.pressure_pa == pytest.approx(p, rel=1e-5)
    assert air.density_kg_m3 == pytest.approx(rho, rel=1e-5)
    assert isa_density_kg_m3(h) == air.density_kg_m3
    assert isinstance(air.density_kg_m3, float)


def test_isa_geometric_altitude_via_geopotential():
    # 1976 table at geometric Z = 5000 m: H = 4996.1 m, T = 255.676 K, p = 5.4048e4 Pa.
    h = geopotential_altitude_m(5000.0)
    assert h == pytest.approx(6356766.0 * 5000.0 / (6356766.0 + 5000.0), rel=1e-15)
    assert h == pytest.approx(4996.07, abs=0.01)
    air = isa(h)
    assert air.temperature_k == pytest.approx(255.676, abs=1e-3)
    assert air.pressure_pa == pytest.approx(54048.3, rel=1e-5)
    assert air.density_kg_m3 == pytest.approx(0.736429, rel=1e-5)


def test_isa_agrees_with_design_density_formula():
    h = np.linspace(-610.0, 11000.0, 200)
    design = 1.225 * (1.0 - 2.25577e-5 * h) ** 4.255877
    np.testing.assert_allclose(isa_density_kg_m3(h), design, rtol=1e-6)
    assert isinstance(isa_density_kg_m3(h), np.ndarray)


def test_wgs84_normal_gravity_reference_values():
    g = wgs84_gravity_m_s2
    assert g(0.0, 0.0) == pytest.approx(9.7803253359, abs=1e-10)  # gamma_e
    assert g(math.pi / 2, 0.0) == pytest.approx(9.8321849378, abs=1e-10)  # gamma_p
    assert g(-math.pi / 2, 0.0) == pytest.approx(9.8321849378, abs=1e-10)
    # 45 deg with the WGS84 (TR8350.2, 3rd ed.) constants. The often quoted 9.8061992026
    # is GRS80 (gamma_e = 9.7803267715): 1.4e-6 m/s^2 higher, the difference of gamma_e.
    assert g(math.pi / 4, 0.0) == pytest.approx(9.8061977694, abs=1e-10)
    # Somigliana's k = b gamma_p / (a gamma_e) - 1 is consistent with the tabulated gammas.
    assert (1.0 - WGS84_F) * 9.8321849378 / 9.7803253359 - 1.0 == pytest.approx(
        0.00193185265241, rel=1e-8
    )
    assert isinstance(g(0.7, 30.0), float)


def test_wgs84_height_correction_is_the_free_air_gradient():
    lat = math.pi / 4
    gradient = (wgs84_gravity_m_s2(lat, 100.0) - wgs84_gravity_m_s2(lat, 0.0)) / 100.0
    assert gradient == pytest.approx(-3.086e-6, rel=1e-3)
    # second-order term: +3 g h^2 / a^2 at 10 km is 2.3e-5 m/s^2 above the linear part
    h = 10000.0
    g0 = wgs84_gravity_m_s2(0.0, 0.0)
    linear = g0 * (1.0 - 2.0 * h / 6378137.0 * (1.0 + WGS84_F + 0.00344978650684))
    assert wgs84_gravity_m_s2(0.0, h) - linear == pytest.approx(3.0 * g0 * h**2 / 6378137.0**2)


def test_default_site_values():
    env = EnvironmentParams()
    h = altitude_above_ellipsoid_m(-20.0, env.ground_altitude_m)
    assert h == 50.0
    g = wgs84_gravity_m_s2(math.radians(env.latitude_deg), h)
    assert g == pytest.approx(9.80534, abs=1e-5)  # Forli, 44.22 deg N, 50 m
    assert isa_density_kg_m3(geopotential_altitude_m(h)) == pytest.approx(1.2191, abs=1e-4)


@pytest.mark.parametrize("sym", [ca.SX, ca.MX])
def test_functions_accept_casadi_symbols(sym):
    h = sym.sym("h")
    lat = sym.sym("lat")
    air = isa(h)
    f = ca.Function(
        "env",
        [h, lat],
        [
            air.temperature_k,
            air.pressure_pa,
            air.density_kg_m3,
            geopotential_altitude_m(h),
            wgs84_gravity_m_s2(lat, h),
            altitude_above_ellipsoid_m(-h, 30.0),
        ],
    )
    for hv, lv in zip(np.linspace(-610, 11000, 31), np.linspace(-1.5, 1.5, 31), strict=True):
        got = [float(v) for v in f(hv, lv)]
        ref = [
            *isa(float(hv)),
            geopotential_altitude_m(float(hv)),
            wgs84_gravity_m_s2(float(lv), float(hv)),
            30.0 + hv,
        ]
        np.testing.assert_allclose(got, ref, rtol=1e-15, atol=1e-12)


# --- Dryden ------------------------------------------------------------------------------

V, H = 20.0, 50.0  # m/s, m above ground: L_u = 202.3 m, T_u = 10.1 s, L_w = 50 m
ENV = EnvironmentParams(turbulence=True, turbulence_intensity_m_s=1.5, turbulence_seed=7)


def _dt() -> float:
    """Sample time with T_u = L_u / V exactly 40 samples (T does not depend on dt)."""
    return DrydenTurbulence(ENV, V, H, 1.0).time_constants_s[0] / 40.0


@pytest.fixture(scope="module")
def long_run():
    gen = DrydenTurbulence(ENV, V, H, _dt())
    # 1e6 samples = 25000 T_u: the relative std of a sample variance is about
    # sqrt(2 T / (N dt)) = 0.9 %, so 5 % is > 5 sigma.
    return gen, gen.sample_wind_axes(1_000_000)


def _autocorr(x: np.ndarray, lag: int) -> float:
    x = x - x.mean()
    return float(np.dot(x[:-lag], x[lag:]) / len(x) / x.var())


def test_dryden_scales_low_altitude():
    gen = DrydenTurbulence(ENV, V, H, 0.01)
    h_ft = H / 0.3048
    c = 0.177 + 0.000823 * h_ft
    np.testing.assert_allclose(gen.length_scale_m, [h_ft / c**1.2 * 0.3048] * 2 + [H])
    np.testing.assert_allclose(gen.sigma_m_s, [1.5, 1.5, 1.5 * c**0.4])
    # 1000 ft: the low-altitude model becomes isotropic with L = h = 1000 ft ...
    at_1000 = DrydenTurbulence(ENV, V, 304.8, 0.01)
    np.testing.assert_allclose(at_1000.length_scale_m, [304.8] * 3, rtol=1e-12)
    np.testing.assert_allclose(at_1000.sigma_m_s, [1.5] * 3, rtol=1e-12)
    # ... and from 2000 ft on L = 1750 ft (medium/high altitude), interpolated in between
    np.testing.assert_allclose(DrydenTurbulence(ENV, V, 900.0, 0.01).length_scale_m, 533.4)
    mid = DrydenTurbulence(ENV, V, 1500 * 0.3048, 0.01).length_scale_m
    np.testing.assert_allclose(mid, (304.8 + 533.4) / 2)


def test_dryden_floors_airspeed_and_height():
    """Below 1 m/s and 10 ft the generator flies the floors: MIL-F-8785C's low-altitude
    scales at h = 10 ft (L_u = L_v = h / (0.177 + 0.000823 h)^1.2, L_w = h, sigma_w =
    sigma_u (0.177 + 0.000823 h)^0.4), time constants L / (1 m/s), and a sample's u
    correlation over one step exp(-dt / T_u) (dt = 2 s, 50,000 steps: about 4,300
    correlation times, so the estimate's std is sqrt((1 - rho^2) / N) = 0.002; 0.01 is a
    5-sigma band)."""
    gen = DrydenTurbulence(ENV, 0.0, -5.0, 2.0)
    assert gen.airspeed_m_s == 1.0
    assert gen.altitude_m == pytest.approx(3.048)
    c = 0.177 + 0.000823 * 10.0
    np.testing.assert_allclose(gen.length_scale_m,
                               [10.0 / c**1.2 * 0.3048] * 2 + [3.048], rtol=1e-12)
    np.testing.assert_allclose(gen.sigma_m_s, [1.5, 1.5, 1.5 * c**0.4], rtol=1e-12)
    np.testing.assert_allclose(gen.time_constants_s, gen.length_scale_m / 1.0, rtol=1e-12)
    u = gen.sample(50_000)[:, 0]
    assert _autocorr(u, 1) == pytest.approx(math.exp(-2.0 / gen.time_constants_s[0]),
                                            abs=0.01)


def test_dryden_discretisation_has_exact_stationary_variance():
    for dt in (0.001, 0.01, 0.5, 20.0):
        gen = DrydenTurbulence(ENV, V, H, dt)
        np.testing.assert_allclose(gen.stationary_std_m_s(), gen.sigma_m_s, rtol=1e-9)


def test_dryden_sample_variance(long_run):
    gen, g = long_run
    np.testing.assert_allclose(g.var(axis=0), gen.sigma_m_s**2, rtol=0.05)
    np.testing.assert_allclose(g.mean(axis=0), 0.0, atol=0.05)
    # stationary from the first sample: the first and last 10 % have the same variance
    head, tail = g[:100_000].var(axis=0), g[-100_000:].var(axis=0)
    np.testing.assert_allclose(head, tail, rtol=0.15)


def test_dryden_autocorrelation(long_run):
    """rho_u(tau) = exp(-V tau / L_u); rho_v,w = exp(-xi) (1 - xi / 2), xi = V tau / L.

    With M = N dt / T = 25000 correlation times, Bartlett's formula for an AR(1) gives the
    std of the lag-T estimate as sqrt((1 - 3 e^-2) / M) = 0.005 (8 seeds measured 0.005,
    0.004 and 0.001 for u, v, w), so 0.025 is a 5-sigma band.
    """
    gen, g = long_run
    dt = gen.dt_s
    assert _autocorr(g[:, 0], 40) == pytest.approx(math.exp(-1.0), abs=0.025)
    assert _autocorr(g[:, 1], 40) == pytest.approx(0.5 * math.exp(-1.0), abs=0.025)
    lag_w = round(gen.time_constants_s[2] / dt)
    xi = lag_w * dt / gen.time_constants_s[2]
    assert _autocorr(g[:, 2], lag_w) == pytest.approx(math.exp(-xi) * (1 - xi / 2), abs=0.025)
    # and at a short lag the u correlation is exactly exp(-dt/T) up to statistics
    assert _autocorr(g[:, 0], 1) == pytest.approx(math.exp(-1 / 40), abs=0.002)


def test_dryden_seed_reproducibility():
    a = DrydenTurbulence(ENV, V, H, 0.01).sample(5000)
    b = DrydenTurbulence(ENV, V, H, 0.01).sample(5000)
    c = DrydenTurbulence(ENV, V, H, 0.01, seed=8).sample(5000)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)
    gen = DrydenTurbulence(ENV, V, H, 0.01)
    chunks = np.vstack([gen.sample(1234), gen.sample(3766)])
    assert np.array_equal(chunks, a)  # successive calls continue one series
    gen.reset()
    assert np.array_equal(gen.sample(5000), a)


def test_dryden_rotates_into_ned():
    north = DrydenTurbulence(ENV, V, H, 0.01)  # zero mean wind: x = North
    np.testing.assert_array_equal(north.wind_to_ned, np.eye(3))
    east = DrydenTurbulence(ENV, V, H, 0.01, mean_wind_ned_m_s=(0.0, 3.0, -1.0))
    w_axes = east.sample_wind_axes(200)
    east.reset()
    ned = east.sample(200)
    np.testing.assert_allclose(ned[:, 1], w_axes[:, 0], atol=1e-15)  # u along the wind (E)
    np.testing.assert_allclose(ned[:, 0], -w_axes[:, 1], atol=1e-15)  # v to its right (S)
    np.testing.assert_array_equal(ned[:, 2], w_axes[:, 2])
    env = EnvironmentParams(turbulence=True, wind_ned_m_s=(-2.0, 1.5, 0.0))
    r = DrydenTurbulence(env, V, H, 0.01).wind_to_ned
    np.testing.assert_allclose(r[:, 0], [-0.8, 0.6, 0.0], atol=1e-15)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-15)
    assert np.linalg.det(r) == pytest.approx(1.0)


@pytest.mark.parametrize(
    "env",
    [
        EnvironmentParams(turbulence=False, turbulence_intensity_m_s=2.0),
        EnvironmentParams(turbulence=True, turbulence_intensity_m_s=0.0),
    ],
)
def test_dryden_off_gives_zeros(env):
    gen = DrydenTurbulence(env, V, H, 0.01)
    assert not gen.enabled
    out = gen.sample(300)
    assert out.shape == (300, 3)
    assert not out.any()
    assert gen.sample(0).shape == (0, 3)


def test_dryden_rejects_bad_sample_time():
    with pytest.raises(ValueError, match="dt_s"):
        DrydenTurbulence(ENV, V, H, 0.0)


def test_wind_series_constant_plus_switchable_gusts():
    from slungload.model.environment import wind_series
    from slungload.params import EnvironmentParams

    calm = EnvironmentParams(wind_ned_m_s=(-2.0, 1.5, 0.0))
    w = wind_series(calm, 100, 0.01, 3.0, 20.0)
    assert w.shape == (100, 3) and np.all(w == [-2.0, 1.5, 0.0])
    gusty = EnvironmentParams(wind_ned_m_s=(-2.0, 1.5, 0.0), turbulence=True,
                              turbulence_intensity_m_s=1.0, turbulence_seed=7)
    g1 = wind_series(gusty, 2000, 0.01, 3.0, 20.0)
    g2 = wind_series(gusty, 2000, 0.01, 3.0, 20.0)
    assert np.array_equal(g1, g2) and np.std(g1 - w[0]) > 0.01
