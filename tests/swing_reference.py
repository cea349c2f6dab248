"""Reference values the tests compare against, each with where it comes from.

CASE2_SWING_*: the closed loop's swing mode in Case 2's configuration (gamma_bar =
[0, 10, 0] m, 100 kg payload, 15 m cables, default cascade gains, payload control off).
Measured on the nonlinear compiled tick, not on its linearisation: iterating the tick
from a 1 deg swing, zeta's peaks come 8.52 s apart and decay at Re s = -0.0426 1/s
(tests/test_closed_loop.py::test_linear_swing_matches_the_nonlinear_tick checks the
nonlinear iteration against these numbers), so w_n = sqrt((2 pi / T_d)^2 + Re s^2) =
0.739 rad/s and zeta = -Re s / w_n = 0.058. The free-vehicle pendulum of the point-mass
model (Eqs. 30-32) would swing at 1.09 rad/s; the cascade holds the vehicles
compliantly, so the swing is slower even than the pinned pendulum (0.8327 rad/s,
sqrt(g / sqrt(L^2 - |gamma_bar|^2 / 4))).
"""

CASE2_SWING_PERIOD_S = 8.52
CASE2_SWING_DECAY_1_S = -0.0426
CASE2_SWING_RAD_S = 0.739
CASE2_SWING_DAMPING = 0.058
