"""Froude similarity of the point-mass model: lengths scaled by s and times by sqrt(s)
(masses, forces, accelerations and angles unchanged, the swing damping d by s^1.5) give
the same dimensionless trajectory, so no hidden constant ties the model to one scale;
and the rigid plant's uniform-gravity mode uses SystemParams.g_m_s2."""

import math

import numpy as np
import pytest

from slungload.model.linear import equilibrium_force
from slungload.model.plant import PlantOptions, build_plant
from slungload.model.pointmass import simulate
from slungload.params import Formation, PointMassParams, SystemParams


def _dimensionless(traj, s):
    """Positions / s, velocities / sqrt(s), zeta, zeta_dot x sqrt(s), on t / sqrt(s)."""
    y = traj.y.copy()
    y[:, 0:6] /= s
    y[:, 7:13] /= math.sqrt(s)
    y[:, 13] *= math.sqrt(s)
    return traj.t_s / math.sqrt(s), y


@pytest.mark.parametrize("s", [0.12, 3.0])
@pytest.mark.parametrize("drag", [0.0, 40.0])
def test_froude_scaled_trajectories_coincide(s, drag):
    base = PointMassParams(vehicle_mass_kg=70.0, payload_mass_kg=100.0, cable_length_m=15.0,
                           payload_drag_n_m_s_rad=drag)  # fmt: skip
    scaled = base.model_copy(update={"cable_length_m": 15.0 * s,
                                     "payload_drag_n_m_s_rad": drag * s**1.5})
    gamma = np.array([0.0, 10.0, 0.0])
    u = equilibrium_force(base, Formation(gamma_bar_m=tuple(gamma)).gamma_bar) + np.array(
        [30.0, -10.0, 5.0, -20.0, 15.0, 0.0])  # a force step off the equilibrium, N
    y0 = np.array([0.0, 5.0, -20.0, 0.0, -5.0, -20.0, 0.1,
                   0.5, 0.0, 0.0, 0.3, -0.2, 0.0, 0.05])  # fmt: skip
    y0s = y0.copy()
    y0s[0:6] *= s
    y0s[7:13] *= math.sqrt(s)
    y0s[13] /= math.sqrt(s)
    t_a, ya = _dimensionless(simulate(y0, u, base, 20.0, 0.01), 1.0)
    t_b, yb = _dimensionless(simulate(y0s, u, scaled, 20.0 * math.sqrt(s),
                                      0.01 * math.sqrt(s)), s)  # fmt: skip
    np.testing.assert_allclose(t_b, t_a, rtol=1e-12)
    assert np.ptp(ya[:, 6]) > 0.05  # the swing moved
    np.testing.assert_allclose(yb, ya, rtol=1e-8, atol=1e-9)


def test_plant_gravity_from_the_system_when_asked():
    sy = SystemParams(g_m_s2=3.72)
    plant = build_plant(sy, PlantOptions(gravity="system"))
    x = np.zeros(plant.state_size)
    for i in (1, 2):
        x[plant.vehicle_slices(i)["q"]] = [1, 0, 0, 0]
    y = plant.output_dict(np.array(plant.outputs(x, np.zeros(plant.input_size), np.zeros(3),
                                                 [100.0, 15.0, 9e4, 0.0])).ravel())
    assert float(y["gravity_1"][0]) == 3.72
    default = build_plant(sy)  # WGS84 at the site unless asked
    y0 = default.output_dict(np.array(default.outputs(x, np.zeros(default.input_size),
                                                      np.zeros(3), [100.0, 15.0, 9e4, 0.0]))
                             .ravel())  # fmt: skip
    assert abs(float(y0["gravity_1"][0]) - 9.80) < 0.01
