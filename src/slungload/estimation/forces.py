"""Input-force reconstruction of Sec. 4.3, with the equilibrium force fed forward.

With the equilibrium force fed forward into the thrust set point, the cascade's thrust
set point is f_sp = m a_sp + u_ff and T~ = |f_sp|; the velocity integral holds what the
model does not, the disturbance: f_d~ = -m a_VC|_I. The control force is the thrust along
the MEASURED body z axis, f_c~ = T_BE^T(eta~) [0, 0, -T~], and the input of Eq. 38 and of
the FGDF is u^_i = f_c~ + f_d~ (NED, N), computed on board by
:func:`reconstruction_component`.
"""

from __future__ import annotations

import casadi as ca

from slungload.core.component import Component
from slungload.core.layout import Layout
from slungload.model.rotation import euler_to_dcm

__all__ = ["reconstruction_component"]


def _body(_s, u, p):
    f_d = -p["mass_kg"] * u["a_vc_i_m_s2"]
    u_hat = euler_to_dcm(u["eta_rad"]) @ ca.vertcat(0, 0, -u["thrust_n"]) + f_d
    return {}, {"u_hat_ned_n": u_hat, "f_d_ned_n": f_d}


def reconstruction_component() -> Component:
    """u^_i and f_d~ from the measured attitude ``eta_rad``, the thrust set point
    ``thrust_n`` and the velocity integral's ``a_vc_i_m_s2``; parameter ``mass_kg``."""
    return Component.define(
        "force_reconstruction", state=Layout(),
        inputs=Layout.of(("eta_rad", 3), ("thrust_n", 1), ("a_vc_i_m_s2", 3)),
        outputs=Layout.of(("u_hat_ned_n", 3), ("f_d_ned_n", 3)),
        params=Layout.of(("mass_kg", 1)), body=_body)  # fmt: skip
