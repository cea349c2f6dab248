"""What a worker reuses between runs gives the same numbers as computing it afresh."""

import numpy as np
import pytest

from slungload.model.linear import linearize
from slungload.params import Formation, PointMassParams
from slungload.sim.context import onboard_linearization
from slungload.sim.scenario import load_scenario
from slungload.sim.sensors import NOISE_KINDS, SensorNoise, draw_sensor_noise, noise_vectors


def test_noise_is_the_scaled_unit_draw_in_the_loop_layout():
    """Sec. 4.3's noise from one tick-major unit draw, written out kind by kind."""
    spec = load_scenario("case2").sensors
    n, seed = 777, 31
    unit = np.random.default_rng(seed).standard_normal((n, 5, 2, 3))
    xyz = np.array([1.0, 1.0, 0.0])
    acc = unit[:, 2] * spec.sigma_acc_m_s2
    acc += np.array([spec.bias_acc1_m_s2, spec.bias_acc2_m_s2])[None, :, :]
    expected = {
        "attitude_rad": unit[:, 0] * np.radians(spec.sigma_attitude_deg),
        "rate_rad_s": unit[:, 1] * np.radians(spec.sigma_rate_deg_s),
        "acc_m_s2": acc,
        "position_m": unit[:, 3] * (xyz * spec.sigma_pos_xy_m + (1 - xyz) * spec.sigma_pos_z_m),
        "velocity_m_s": unit[:, 4] * (xyz * spec.sigma_vel_xy_m_s
                                      + (1 - xyz) * spec.sigma_vel_z_m_s),
    }  # fmt: skip
    noise = draw_sensor_noise(spec, n, seed)
    for kind in NOISE_KINDS:
        assert np.array_equal(getattr(noise, kind), expected[kind]), kind
    # the loop's vectors: the same numbers as stacking the five arrays
    stacked = noise_vectors(SensorNoise(*(getattr(noise, k).copy() for k in NOISE_KINDS)))
    assert np.array_equal(noise_vectors(noise), stacked)
    assert noise_vectors(noise).flags.c_contiguous and noise_vectors(noise).shape == (n, 30)
    # a longer draw starts with the shorter one
    assert np.array_equal(noise_vectors(draw_sensor_noise(spec, 2 * n, seed))[:n], stacked)
    off = draw_sensor_noise(spec.model_copy(update={"enabled": False}), n, seed)
    assert not noise_vectors(off).any() and noise_vectors(off).shape == (n, 30)


def test_the_memoised_linearisation_is_the_fresh_one_and_read_only():
    args = (40.0, 99.76, 15.0, 9.80665, (12.0, 0.0, 0.0), 0.01)
    a = onboard_linearization(*args)
    assert onboard_linearization(*args) is a
    fresh = linearize(PointMassParams(vehicle_mass_kg=40.0, payload_mass_kg=99.76,
                                      cable_length_m=15.0, g_m_s2=9.80665),
                      Formation(gamma_bar_m=(12.0, 0.0, 0.0)), 0.01)  # fmt: skip
    for name in ("y_bar", "u_bar", "A", "B", "A_zeta", "B_zeta", "Phi", "Psi"):
        assert np.array_equal(getattr(a, name), getattr(fresh, name)), name
    with pytest.raises(ValueError):
        a.Phi[0, 0] = 0.0
    assert onboard_linearization(40.0, 99.0, *args[2:]) is not a
