"""Air, gravity and atmospheric turbulence at the flight site.

Units: SI throughout (m, s, K, Pa, kg/m^3, m/s^2, rad); feet appear only inside the
Dryden scale-length formulas, which MIL-F-8785C writes in ft, and are converted there.

Frames and altitudes:

- Positions are in the Earth NED frame whose origin sits ``ground_altitude_m`` above the
  WGS84 ellipsoid (:class:`slungload.params.EnvironmentParams`), so a point at NED down
  coordinate ``r_down_m`` has ellipsoidal height ``ground_altitude_m - r_down_m``
  (:func:`altitude_above_ellipsoid_m`). The geoid undulation is neglected: ellipsoidal
  height is used as the geometric altitude of the standard atmosphere.
- :func:`isa` takes the *geopotential* altitude H; :func:`geopotential_altitude_m` maps
  geometric altitude h to H (US Standard Atmosphere 1976, r0 = 6356766 m).
- :func:`wgs84_gravity_m_s2` is the magnitude of WGS84 normal gravity (Somigliana with the
  second-order height correction); it points along NED +z to within the deflection of
  the normal, which is neglected.
- :class:`DrydenTurbulence` generates gust velocities (velocity of the air, m/s) in the
  wind-aligned frame (x along the horizontal mean wind, z down, y = z x x) and returns
  them rotated into NED. Its altitude is the height above *ground*, not the ellipsoid.

The three air/gravity functions accept Python floats, numpy arrays and CasADi SX/MX/DM
expressions alike (the compiled plant calls them with symbolic altitude): they use
arithmetic operators and a dispatch helper for sin/sqrt, and return floats for scalar
numeric input.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import casadi as ca
import numpy as np
from scipy.linalg import expm, solve_discrete_lyapunov
from scipy.signal import lfilter

from slungload.params import EnvironmentParams

__all__ = [
    "wind_series",
    "EARTH_RADIUS_GEOPOTENTIAL_M",
    "G0_M_S2",
    "GAS_CONSTANT_J_KMOL_K",
    "MOLAR_MASS_AIR_KG_MOL",
    "LAPSE_RATE_K_M",
    "SEA_LEVEL_TEMPERATURE_K",
    "SEA_LEVEL_PRESSURE_PA",
    "ISA_TROPOSPHERE_MIN_M",
    "ISA_TROPOSPHERE_MAX_M",
    "WGS84_A_M",
    "WGS84_F",
    "WGS84_M",
    "MIN_AIRSPEED_M_S",
    "IsaAir",
    "geopotential_altitude_m",
    "isa",
    "isa_density_kg_m3",
    "wgs84_gravity_m_s2",
    "altitude_above_ellipsoid_m",
    "DrydenTurbulence",
]

# --- US Standard Atmosphere 1976 (troposphere) -------------------------------------------
EARTH_RADIUS_GEOPOTENTIAL_M = 6356766.0  # r0
G0_M_S2 = 9.80665
GAS_CONSTANT_J_KMOL_K = 8.31432  # R*, J/(mol K) (the 1976 value)
MOLAR_MASS_AIR_KG_MOL = 0.0289644
LAPSE_RATE_K_M = 0.0065
SEA_LEVEL_TEMPERATURE_K = 288.15
SEA_LEVEL_PRESSURE_PA = 101325.0
ISA_TROPOSPHERE_MIN_M = -610.0  # geopotential validity range of the troposphere layer
ISA_TROPOSPHERE_MAX_M = 11000.0
_PRESSURE_EXPONENT = G0_M_S2 * MOLAR_MASS_AIR_KG_MOL / (GAS_CONSTANT_J_KMOL_K * LAPSE_RATE_K_M)
_DENSITY_FACTOR = MOLAR_MASS_AIR_KG_MOL / GAS_CONSTANT_J_KMOL_K  # rho = p * this / T

# --- WGS84 normal gravity ----------------------------------------------------------------
WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_M = 0.00344978650684  # omega^2 a^2 b / GM
_GAMMA_E = 9.7803253359  # normal gravity at the equator, m/s^2
_SOMIGLIANA_K = 0.00193185265241
_E2 = 0.00669437999014  # first eccentricity squared

# --- Dryden (MIL-F-8785C / MIL-HDBK-1797) ------------------------------------------------
_FT = 0.3048  # m per ft, exact
_LOW_ALT_MAX_FT = 1000.0
_MEDIUM_ALT_MIN_FT = 2000.0
_MEDIUM_ALT_SCALE_FT = 1750.0
_MIN_HEIGHT_FT = 10.0  # the specification's lower bound on h (3.048 m)
MIN_AIRSPEED_M_S = 1.0
# The Dryden forms are normalised for white noise of unit one-sided PSD over omega in
# [0, inf); as a continuous white noise n(t) that is E[n(t) n(t + tau)] = pi delta(tau).
_NOISE_INTENSITY = math.pi


def _is_casadi(x: Any) -> bool:
    return isinstance(x, ca.SX | ca.MX | ca.DM)


def _sin(x: Any) -> Any:
    return ca.sin(x) if _is_casadi(x) else np.sin(x)


def _sqrt(x: Any) -> Any:
    return ca.sqrt(x) if _is_casadi(x) else np.sqrt(x)


def _pow(x: Any, y: float) -> Any:
    return ca.power(x, y) if _is_casadi(x) else np.power(x, y)


def _numeric(x: Any) -> Any:
    """Promote int/float/list input to float numpy; leave CasADi types as they are."""
    return x if _is_casadi(x) else np.asarray(x, dtype=float)


def _out(result: Any, like: Any) -> Any:
    """Float for scalar numeric input, ndarray for array input, CasADi as is."""
    if _is_casadi(result):
        return result
    return float(result) if np.ndim(like) == 0 else np.asarray(result)


def geopotential_altitude_m(h_geometric_m: Any) -> Any:
    """Geopotential altitude H = r0 h / (r0 + h), m (r0 = 6356766 m, US Std. Atm. 1976)."""
    h = _numeric(h_geometric_m)
    r0 = EARTH_RADIUS_GEOPOTENTIAL_M
    return _out(r0 * h / (r0 + h), h_geometric_m)


class IsaAir(NamedTuple):
    """ISA state: temperature K, pressure Pa, density kg/m^3."""

    temperature_k: Any
    pressure_pa: Any
    density_kg_m3: Any


def isa(h_geopotential_m: Any) -> IsaAir:
    """ISA troposphere at geopotential altitude H (m), valid for -610 <= H <= 11000 m.

    T = 288.15 - 0.0065 H, p = 101325 (T / 288.15)^(g0 M / (R* L)), rho = p M / (R* T).
    The range is not enforced (symbolic input cannot be checked); outside it the formulas
    extrapolate the troposphere's lapse rate.
    """
    hh = _numeric(h_geopotential_m)
    t = SEA_LEVEL_TEMPERATURE_K - LAPSE_RATE_K_M * hh
    p = SEA_LEVEL_PRESSURE_PA * _pow(t / SEA_LEVEL_TEMPERATURE_K, _PRESSURE_EXPONENT)
    rho = p * _DENSITY_FACTOR / t
    like = h_geopotential_m
    return IsaAir(_out(t, like), _out(p, like), _out(rho, like))


def isa_density_kg_m3(h_geopotential_m: Any) -> Any:
    """ISA troposphere air density, kg/m^3, at geopotential altitude H (m)."""
    return isa(h_geopotential_m).density_kg_m3


def wgs84_gravity_m_s2(latitude_rad: Any, height_m: Any) -> Any:
    """WGS84 normal gravity, m/s^2, at geodetic latitude (rad) and ellipsoidal height (m).

    Somigliana: g(phi) = 9.7803253359 (1 + 0.00193185265241 s2) / sqrt(1 - 0.00669437999014
    s2), s2 = sin^2 phi; height: g(phi, h) = g(phi) [1 - 2 h/a (1 + f + m - 2 f s2) +
    3 h^2/a^2] (NIMA TR8350.2, Eq. 4-3).
    """
    lat = _numeric(latitude_rad)
    h = _numeric(height_m)
    s = _sin(lat)
    s2 = s * s
    g_surface = _GAMMA_E * (1.0 + _SOMIGLIANA_K * s2) / _sqrt(1.0 - _E2 * s2)
    a = WGS84_A_M
    factor = (
        1.0 - 2.0 * h / a * (1.0 + WGS84_F + WGS84_M - 2.0 * WGS84_F * s2) + 3.0 * h * h / (a * a)
    )
    g = g_surface * factor
    if _is_casadi(g):
        return g
    return float(g) if np.ndim(latitude_rad) == 0 and np.ndim(height_m) == 0 else np.asarray(g)


def altitude_above_ellipsoid_m(r_down_m: Any, ground_altitude_m: Any) -> Any:
    """Height above the WGS84 ellipsoid, m, of a point at NED down coordinate ``r_down_m``."""
    return ground_altitude_m - r_down_m


# --- Dryden turbulence -------------------------------------------------------------------


def _dryden_scales(height_m: float, sigma_horizontal: float) -> tuple[np.ndarray, np.ndarray]:
    """(sigma_u, sigma_v, sigma_w) m/s and (L_u, L_v, L_w) m at height above ground h.

    Low altitude (h <= 1000 ft): L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 (h, L
    in ft), sigma_w = sigma_u (0.177 + 0.000823 h)^0.4. Medium/high altitude (h >= 2000
    ft): isotropic, L = 1750 ft. In between: linear interpolation of the scale lengths
    and intensities between the two models at 1000 and 2000 ft (MIL-HDBK-1797).
    """
    h_ft = max(height_m / _FT, _MIN_HEIGHT_FT)

    def low(hf: float) -> tuple[float, float, float]:
        c = 0.177 + 0.000823 * hf
        return hf / c**1.2, hf, c**0.4  # L_uv ft, L_w ft, sigma_w / sigma_u

    if h_ft <= _LOW_ALT_MAX_FT:
        l_uv, l_w, ratio = low(h_ft)
    else:
        l_uv0, l_w0, ratio0 = low(_LOW_ALT_MAX_FT)
        s = min((h_ft - _LOW_ALT_MAX_FT) / (_MEDIUM_ALT_MIN_FT - _LOW_ALT_MAX_FT), 1.0)
        l_uv = l_uv0 + s * (_MEDIUM_ALT_SCALE_FT - l_uv0)
        l_w = l_w0 + s * (_MEDIUM_ALT_SCALE_FT - l_w0)
        ratio = ratio0 + s * (1.0 - ratio0)
    sig = sigma_horizontal * np.array([1.0, 1.0, ratio])
    return sig, np.array([l_uv, l_uv, l_w]) * _FT


def _van_loan(a: np.ndarray, g: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of x' = A x + w, E[w w^T] = G delta: (A_d, Q_d)."""
    n = a.shape[0]
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -a
    m[:n, n:] = g
    m[n:, n:] = a.T
    e = expm(m * dt)
    ad = e[n:, n:].T
    qd = ad @ e[:n, n:]
    return ad, 0.5 * (qd + qd.T)


def _factor(q: np.ndarray) -> np.ndarray:
    """A square root S of a PSD matrix, S S^T = Q (Cholesky, eigen fallback if singular)."""
    try:
        return np.linalg.cholesky(q)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(q)
        return v * np.sqrt(np.clip(w, 0.0, None))


class _Channel:
    """One Dryden component as a cascade of first-order lags, T = L / V.

    x1' = (n - x1) / T; for the second-order forms also x2' = (x1 - x2) / T. Output
    y = K x1 (u: K = sigma sqrt(2 L / (pi V)), H = K / (1 + T s)) or
    y = K (sqrt3 x1 + (1 - sqrt3) x2) (v, w: K = sigma sqrt(L / (pi V)),
    H = K (1 + sqrt3 T s) / (1 + T s)^2). The state matrix is lower triangular, so the
    discrete recursion runs as scalar first-order filters.
    """

    def __init__(self, sigma: float, length_m: float, airspeed: float, dt: float, order: int):
        t = length_m / airspeed
        if order == 1:
            a = np.array([[-1.0 / t]])
            b = np.array([1.0 / t])
            gain = sigma * math.sqrt(2.0 * length_m / (math.pi * airspeed))
            c = gain * np.array([1.0])
        else:
            a = np.array([[-1.0 / t, 0.0], [1.0 / t, -1.0 / t]])
            b = np.array([1.0 / t, 0.0])
            gain = sigma * math.sqrt(length_m / (math.pi * airspeed))
            r3 = math.sqrt(3.0)
            c = gain * np.array([r3, 1.0 - r3])
        self.order = order
        self.time_constant_s = t
        self.ad, self.qd = _van_loan(a, _NOISE_INTENSITY * np.outer(b, b), dt)
        self.qd_sqrt = _factor(self.qd)
        self.c = c
        self.p = solve_discrete_lyapunov(self.ad, self.qd)  # stationary state covariance
        self.p = 0.5 * (self.p + self.p.T)
        self.p_sqrt = _factor(self.p)
        self.x = np.zeros(order)

    def stationary_variance(self) -> float:
        return float(self.c @ self.p @ self.c)

    def reset(self, normals: np.ndarray) -> None:
        self.x = self.p_sqrt @ normals

    def run(self, normals: np.ndarray) -> np.ndarray:
        """Output at the current and the next n-1 steps; advances the state n steps."""
        w = normals @ self.qd_sqrt.T  # (n, order), w_k ~ N(0, Q_d)
        a11 = self.ad[0, 0]
        x1 = np.empty(len(w) + 1)
        x1[0] = self.x[0]
        x1[1:] = lfilter([1.0], [1.0, -a11], w[:, 0], zi=[a11 * self.x[0]])[0]
        if self.order == 1:
            self.x = x1[-1:].copy()
            return self.c[0] * x1[:-1]
        a21, a22 = self.ad[1, 0], self.ad[1, 1]
        forcing = a21 * x1[:-1] + w[:, 1]
        x2 = np.empty(len(w) + 1)
        x2[0] = self.x[1]
        x2[1:] = lfilter([1.0], [1.0, -a22], forcing, zi=[a22 * self.x[1]])[0]
        self.x = np.array([x1[-1], x2[-1]])
        return self.c[0] * x1[:-1] + self.c[1] * x2[:-1]


class DrydenTurbulence:
    """Dryden gust generator, MIL-F-8785C low-altitude form (also MIL-HDBK-1797).

    ``env.turbulence_intensity_m_s`` is taken as the *horizontal* intensity
    sigma_u = sigma_v (as the record documents); the vertical one follows from the
    low-altitude relation sigma_w = sigma_u (0.177 + 0.000823 h)^0.4 (h in ft), i.e.
    sigma_w < sigma_u near the ground. (The specification starts from sigma_w = 0.1 W20;
    to set sigma_w instead, pass sigma_u = sigma_w / (0.177 + 0.000823 h)^0.4.) Scale
    lengths: L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 (ft), see ``_dryden_scales``.

    Shaping filters (T = L / V), driven by unit white noise of the specification's
    normalisation: H_u = sigma_u sqrt(2 L_u/(pi V)) / (1 + T_u s),
    H_v,w = sigma sqrt(L/(pi V)) (1 + sqrt3 T s) / (1 + T s)^2. They are discretised
    exactly for a stochastic input (Van Loan: x_{k+1} = A_d x_k + w_k, w_k ~ N(0, Q_d)),
    so the samples have exactly the continuous process's autocovariance at lags k dt for
    any dt (e.g. rho_u(k dt) = exp(-k dt V / L_u)); the state starts from its stationary
    distribution, so the series is stationary from the first sample.

    Args:
        env: site record; ``turbulence`` False or zero intensity gives zero gusts.
        airspeed_m_s: mean airspeed V (m/s), floored at 1 m/s (hover would make T = L/V
            infinite; the frozen-turbulence hypothesis is poor there anyway).
        altitude_m: height above ground h (m), floored at 10 ft = 3.048 m (the
            specification's lower bound).
        dt_s: sample time, s.
        mean_wind_ned_m_s: mean wind that sets the wind-aligned frame (x along its
            horizontal part, z down); default ``env.wind_ned_m_s``. Zero horizontal wind:
            x points North.
        seed: seed of ``numpy.random.default_rng``; default ``env.turbulence_seed``.

    ``sample(n)`` returns the next n samples as (n, 3) NED m/s and advances the generator;
    successive calls continue one series (``sample(a)`` then ``sample(b)`` equals
    ``sample(a + b)``). ``reset()`` restarts it from the seed. Same seed, same series.
    """

    def __init__(
        self,
        env: EnvironmentParams,
        airspeed_m_s: float,
        altitude_m: float,
        dt_s: float,
        *,
        mean_wind_ned_m_s: tuple[float, float, float] | np.ndarray | None = None,
        seed: int | None = None,
    ) -> None:
        if not dt_s > 0.0 or not math.isfinite(dt_s):
            raise ValueError(f"dt_s = {dt_s!r}: must be a positive finite number")
        for name, value in (("airspeed_m_s", airspeed_m_s), ("altitude_m", altitude_m)):
            if not math.isfinite(value):
                raise ValueError(f"{name} = {value!r}: must be finite")
        self.dt_s = float(dt_s)
        self.airspeed_m_s = max(abs(float(airspeed_m_s)), MIN_AIRSPEED_M_S)
        self.altitude_m = max(float(altitude_m), _MIN_HEIGHT_FT * _FT)
        self.seed = env.turbulence_seed if seed is None else int(seed)
        wind = np.asarray(env.wind_ned_m_s if mean_wind_ned_m_s is None else mean_wind_ned_m_s)
        if wind.shape != (3,):
            raise ValueError(f"mean_wind_ned_m_s = {wind!r}: must have 3 components")
        horizontal = math.hypot(wind[0], wind[1])
        psi = math.atan2(wind[1], wind[0]) if horizontal > 0.0 else 0.0
        c, s = math.cos(psi), math.sin(psi)
        #: columns: wind-frame x, y, z axes in NED; v_ned = wind_to_ned @ v_wind
        self.wind_to_ned = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        sigma, length = _dryden_scales(self.altitude_m, env.turbulence_intensity_m_s)
        self.sigma_m_s = sigma  # u, v, w
        self.length_scale_m = length  # L_u, L_v, L_w
        self.enabled = bool(env.turbulence) and env.turbulence_intensity_m_s > 0.0
        self._channels: list[_Channel] = []
        if self.enabled:
            self._channels = [
                _Channel(sigma[k], length[k], self.airspeed_m_s, self.dt_s, 1 if k == 0 else 2)
                for k in range(3)
            ]
        self.reset()

    @property
    def time_constants_s(self) -> np.ndarray:
        """T_k = L_k / V for u, v, w, s."""
        return self.length_scale_m / self.airspeed_m_s

    def stationary_std_m_s(self) -> np.ndarray:
        """Standard deviation of the discrete u, v, w processes (equals ``sigma_m_s``)."""
        if not self.enabled:
            return np.zeros(3)
        return np.sqrt([ch.stationary_variance() for ch in self._channels])

    def reset(self) -> None:
        """Restart the series from the seed (a fresh stationary initial state)."""
        self._rng = np.random.default_rng(self.seed)
        if self.enabled:
            x0 = self._rng.standard_normal(5)
            self._channels[0].reset(x0[:1])
            self._channels[1].reset(x0[1:3])
            self._channels[2].reset(x0[3:5])

    def sample_wind_axes(self, n_steps: int) -> np.ndarray:
        """Next ``n_steps`` gust samples (n, 3) in the wind-aligned frame, m/s."""
        n = int(n_steps)
        if n < 0:
            raise ValueError(f"n_steps = {n_steps!r}: must be >= 0")
        if not self.enabled:
            return np.zeros((n, 3))
        e = self._rng.standard_normal((n, 5))
        out = np.empty((n, 3))
        out[:, 0] = self._channels[0].run(e[:, :1])
        out[:, 1] = self._channels[1].run(e[:, 1:3])
        out[:, 2] = self._channels[2].run(e[:, 3:5])
        return out

    def sample(self, n_steps: int) -> np.ndarray:
        """Next ``n_steps`` gust velocity samples (n, 3) in NED, m/s, spaced ``dt_s``."""
        return self.sample_wind_axes(n_steps) @ self.wind_to_ned.T


def wind_series(
    env: EnvironmentParams, n_ticks: int, dt_s: float, airspeed_m_s: float, altitude_m: float
) -> np.ndarray:
    """Wind for each of ``n_ticks`` ticks, (n, 3) NED m/s: the constant ``env.wind_ned_m_s``
    plus, when ``env.turbulence`` is on, Dryden gusts (:class:`DrydenTurbulence`, seeded
    by ``env.turbulence_seed``) at the given mean airspeed and height above ground."""
    wind = np.tile(np.asarray(env.wind_ned_m_s, dtype=float), (n_ticks, 1))
    if env.turbulence:
        wind += DrydenTurbulence(env, airspeed_m_s, altitude_m, dt_s).sample(n_ticks)
    return wind
